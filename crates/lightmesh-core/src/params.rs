use std::fmt;
use std::str::FromStr;

/// Largest accepted kI. A sphere of radius kI * h holds about 4 kI^3 light
/// points, so beyond this one shaded point would cost tens of thousands of
/// lookups; the paper works with 1.1 to 3.
pub const MAX_KI: f32 = 16.0;

/// How an interpolation set is cleared of light points that the shaded point
/// cannot see (the paper's "local visibility", Tables 3-4).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum LocalVisibility {
    /// No filter: light leaks through thin walls and from inside objects.
    None,
    /// The light-mesh function: a light point inside a closed object is
    /// dropped; decided once per light point by crossing parity.
    Ct,
    /// An exact short ray from the shaded point to every light point.
    Ot,
}

impl LocalVisibility {
    pub const ALL: [LocalVisibility; 3] = [
        LocalVisibility::None,
        LocalVisibility::Ct,
        LocalVisibility::Ot,
    ];

    pub fn name(self) -> &'static str {
        match self {
            LocalVisibility::None => "none",
            LocalVisibility::Ct => "ct",
            LocalVisibility::Ot => "ot",
        }
    }
}

impl fmt::Display for LocalVisibility {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for LocalVisibility {
    type Err = LmmError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        LocalVisibility::ALL
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| LmmError::UnknownLocalVisibility(s.to_string()))
    }
}

/// Parameters of the Light Meshes Method.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LmmParams {
    /// Light points along the scene's X extent: h = extent_x / cc.
    pub cc: u32,
    /// Interpolation radius in mesh steps: r = ki * h.
    pub ki: f32,
    pub local_vis: LocalVisibility,
}

impl Default for LmmParams {
    /// The paper's middle setting: CC = 100, kI = 2, with `ct`.
    fn default() -> Self {
        LmmParams {
            cc: 100,
            ki: 2.0,
            local_vis: LocalVisibility::Ct,
        }
    }
}

impl LmmParams {
    /// Validated parameters.
    pub fn new(cc: u32, ki: f32, local_vis: LocalVisibility) -> Result<Self, LmmError> {
        let p = LmmParams { cc, ki, local_vis };
        p.validate()?;
        Ok(p)
    }

    /// `cc >= 1` and `0 < ki <= MAX_KI`.
    pub fn validate(&self) -> Result<(), LmmError> {
        if self.cc == 0 {
            return Err(LmmError::BadCc(self.cc));
        }
        if !(self.ki > 0.0 && self.ki <= MAX_KI) {
            return Err(LmmError::BadKi(self.ki));
        }
        Ok(())
    }
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum LmmError {
    #[error("CC must be at least 1 (got {0})")]
    BadCc(u32),
    #[error("kI must be a finite number in (0, {MAX_KI}] (got {0})")]
    BadKi(f32),
    #[error("unknown local visibility mode '{0}' (known: none, ct, ot)")]
    UnknownLocalVisibility(String),
    #[error("the scene bounds are not finite: {min:?} .. {max:?}")]
    NonFiniteBounds { min: [f32; 3], max: [f32; 3] },
    #[error("light {0} has a non-finite position")]
    NonFiniteLight(usize),
    #[error("open_prims has {got} entries but the accelerator holds {expected} triangles")]
    OpenPrimsLength { got: usize, expected: usize },
    #[error(
        "mesh step h = {h} is too small for coordinates of magnitude {magnitude}: \
         light points would collapse in f32; lower CC"
    )]
    StepTooSmall { h: f32, magnitude: f32 },
    #[error("a light mesh of {dims:?} points is too large; lower CC")]
    LatticeTooLarge { dims: [u64; 3] },
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn modes_round_trip_through_their_names() {
        for m in LocalVisibility::ALL {
            assert_eq!(m.name().parse::<LocalVisibility>(), Ok(m));
            assert_eq!(m.to_string(), m.name());
        }
        assert_eq!(
            "CT".parse::<LocalVisibility>(),
            Err(LmmError::UnknownLocalVisibility("CT".into()))
        );
    }

    #[test]
    fn params_reject_zero_cc_and_bad_ki() {
        let ct = LocalVisibility::Ct;
        assert!(LmmParams::new(1, 0.5, ct).is_ok());
        assert!(LmmParams::new(400, MAX_KI, ct).is_ok());
        assert_eq!(LmmParams::new(0, 2.0, ct), Err(LmmError::BadCc(0)));
        for ki in [0.0, -1.0, f32::NAN, f32::INFINITY, MAX_KI * 1.01] {
            assert!(
                matches!(LmmParams::new(100, ki, ct), Err(LmmError::BadKi(_))),
                "ki = {ki}"
            );
        }
    }
}
