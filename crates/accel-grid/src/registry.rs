use std::fmt;
use std::str::FromStr;

use geometry::Triangles;

use crate::{Accelerator, BruteForce};

/// The accelerators that can be chosen at run time.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum AccelKind {
    Brute,
    Grid,
    Nested,
}

impl AccelKind {
    pub const ALL: [AccelKind; 3] = [AccelKind::Brute, AccelKind::Grid, AccelKind::Nested];

    pub fn name(self) -> &'static str {
        match self {
            AccelKind::Brute => "brute",
            AccelKind::Grid => "grid",
            AccelKind::Nested => "nested",
        }
    }
}

impl fmt::Display for AccelKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for AccelKind {
    type Err = AccelError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        AccelKind::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| AccelError::UnknownKind(s.to_string()))
    }
}

/// Build parameters; `None` means chosen automatically.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct AccelConfig {
    /// First-level resolution per axis.
    pub resolution: Option<[u32; 3]>,
    /// Nested grid: a first-level cell holding more primitives than this is
    /// subdivided (the paper used 63).
    pub max_prims_per_cell: Option<u32>,
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum AccelError {
    #[error("unknown accelerator '{0}' (known: brute, grid, nested)")]
    UnknownKind(String),
    #[error("grid resolution {0:?} has a zero or too large axis (1 ..= 4096)")]
    BadResolution([u32; 3]),
    #[error("triangle {0} has a non-finite vertex")]
    NonFinite(u32),
}

/// The one selection point: builds the accelerator of `kind` over `tris`.
pub fn build_accelerator(
    kind: AccelKind,
    tris: Triangles,
    config: &AccelConfig,
) -> Result<Box<dyn Accelerator>, AccelError> {
    let _span =
        tracing::info_span!("build_accelerator", kind = kind.name(), n_tris = tris.len()).entered();
    if let Some(i) = tris
        .as_slice()
        .iter()
        .position(|t| !t.iter().all(|v| v.is_finite()))
    {
        return Err(AccelError::NonFinite(i as u32));
    }
    if let Some(r) = config.resolution {
        if r.iter().any(|&n| n == 0 || n > 4096) {
            return Err(AccelError::BadResolution(r));
        }
    }
    Ok(match kind {
        AccelKind::Brute => Box::new(BruteForce::new(tris)),
        AccelKind::Grid => todo!("UniformGrid"),
        AccelKind::Nested => todo!("NestedGrid"),
    })
}
