use std::fmt;
use std::str::FromStr;

use geometry::Triangles;

use crate::cells::check_input;
use crate::{Accelerator, BruteForce, Bvh, NestedGrid, UniformGrid};

/// The accelerators that can be chosen at run time.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum AccelKind {
    Brute,
    Grid,
    Nested,
    Bvh,
}

impl AccelKind {
    pub const ALL: [AccelKind; 4] = [
        AccelKind::Brute,
        AccelKind::Grid,
        AccelKind::Nested,
        AccelKind::Bvh,
    ];

    pub fn name(self) -> &'static str {
        match self {
            AccelKind::Brute => "brute",
            AccelKind::Grid => "grid",
            AccelKind::Nested => "nested",
            AccelKind::Bvh => "bvh",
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
    /// subdivided (default [`crate::DEFAULT_MAX_PRIMS_PER_CELL`]; the paper
    /// used [`crate::PAPER_MAX_PRIMS_PER_CELL`]).
    pub max_prims_per_cell: Option<u32>,
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum AccelError {
    #[error("unknown accelerator '{0}' (known: brute, grid, nested, bvh)")]
    UnknownKind(String),
    #[error("grid resolution {0:?} has a zero or too large axis (1 ..= 4096)")]
    BadResolution([u32; 3]),
    #[error("triangle {0} has a non-finite vertex")]
    NonFinite(u32),
    #[error("grid resolution {resolution:?} needs more than {limit} cells")]
    TooManyCells { resolution: [u32; 3], limit: usize },
    #[error(
        "the grid would store more than {limit} triangle references; use a coarser resolution"
    )]
    TooManyReferences { limit: usize },
    #[error("the scene's coordinates are too large for a grid (its extent overflows f32)")]
    BoundsOverflow,
}

/// The one selection point: builds the accelerator of `kind` over `tris`.
pub fn build_accelerator(
    kind: AccelKind,
    tris: Triangles,
    config: &AccelConfig,
) -> Result<Box<dyn Accelerator>, AccelError> {
    let _span =
        tracing::info_span!("build_accelerator", kind = kind.name(), n_tris = tris.len()).entered();
    check_input(&tris, config.resolution)?;
    report_unused(kind, config);
    Ok(match kind {
        AccelKind::Brute => Box::new(BruteForce::new(tris)),
        AccelKind::Grid => Box::new(UniformGrid::new(tris, config)?),
        AccelKind::Nested => Box::new(NestedGrid::new(tris, config)?),
        AccelKind::Bvh => Box::new(Bvh::new(tris)?),
    })
}

/// Parameters the chosen kind ignores are reported, not silently dropped.
fn report_unused(kind: AccelKind, config: &AccelConfig) {
    if matches!(kind, AccelKind::Brute | AccelKind::Bvh) && config.resolution.is_some() {
        tracing::warn!("{kind} ignores the grid resolution");
    }
    if kind != AccelKind::Nested && config.max_prims_per_cell.is_some() {
        tracing::warn!("{kind} ignores max_prims_per_cell (nested grid only)");
    }
}

#[cfg(test)]
mod tests {
    use geometry::{Ray, Vec3};

    use super::*;
    use crate::testutil::soup;

    #[test]
    fn every_kind_builds_and_reports_its_name() {
        let tris = soup(1, 50, 0.2);
        for kind in AccelKind::ALL {
            let a = build_accelerator(kind, tris.clone(), &AccelConfig::default()).expect("builds");
            assert_eq!(a.stats().kind, kind.name());
            assert_eq!(a.stats().triangles, 50);
            assert_eq!(kind.name().parse::<AccelKind>(), Ok(kind));
            let empty = build_accelerator(kind, Triangles::default(), &AccelConfig::default())
                .expect("empty builds");
            assert!(empty
                .intersect(&Ray::new(Vec3::ZERO, Vec3::X), 0.0, f32::INFINITY)
                .is_none());
        }
    }

    #[test]
    fn bad_names_and_parameters_are_errors() {
        assert_eq!(
            "kd-tree".parse::<AccelKind>(),
            Err(AccelError::UnknownKind("kd-tree".into()))
        );
        let config = AccelConfig {
            resolution: Some([0, 4, 4]),
            ..AccelConfig::default()
        };
        for kind in AccelKind::ALL {
            assert_eq!(
                build_accelerator(kind, soup(2, 5, 0.1), &config).err(),
                Some(AccelError::BadResolution([0, 4, 4]))
            );
        }
    }
}
