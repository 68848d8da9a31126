//! Validated template parameters and the exact sphere-membership test.

use std::fmt;

use thiserror::Error;

/// Smallest and largest number of subgrid divisions per cell edge.
pub const NS_RANGE: std::ops::RangeInclusive<u32> = 1..=64;

/// Largest radius factor. With `kI <= 16` every offset lies in
/// `-15..=16` (see [`Params::offset_bounds`]), so it fits an `i8`.
pub const KI_MAX: f32 = 16.0;

/// Why a pair (ns, kI) was refused.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum ParamError {
    #[error("ns = {0} is out of range: ns must be in 1..=64")]
    NsOutOfRange(u32),
    #[error("kI = {0} is invalid: kI must be finite and in (0, 16]")]
    KiInvalid(f32),
    #[error(
        "ns = {ns} with kI = {ki} is too large: up to {candidates} candidate offsets, \
         the limit is {MAX_CANDIDATES}"
    )]
    TooLarge { ns: u32, ki: f32, candidates: u64 },
}

/// Upper limit on `ns³ * (2 ceil(kI))³`, the number of candidate offsets
/// generation tests; it bounds a template to about 140 M offsets (420 MB),
/// keeps every index within `u32`, and refuses e.g. ns = 64 with kI = 8.
pub const MAX_CANDIDATES: u64 = 1 << 28;

/// A validated pair of template parameters: `ns` subgrid divisions per
/// light-mesh cell edge and the radius factor `kI` (sphere radius `kI * h`).
///
/// `kI` is kept as the `f32` the caller gave; its bits go into the file
/// header and every membership decision is exact for that `f32` value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Params {
    ns: u32,
    ki: f32,
}

impl Params {
    pub fn new(ns: u32, ki: f32) -> Result<Self, ParamError> {
        if !NS_RANGE.contains(&ns) {
            return Err(ParamError::NsOutOfRange(ns));
        }
        if !(ki.is_finite() && ki > 0.0 && ki <= KI_MAX) {
            return Err(ParamError::KiInvalid(ki));
        }
        let params = Self { ns, ki };
        let candidates = params.candidates();
        if candidates > MAX_CANDIDATES {
            return Err(ParamError::TooLarge { ns, ki, candidates });
        }
        Ok(params)
    }

    /// `ns³ * (2 ceil(kI))³`: the offsets generation tests, so an upper
    /// bound on the offsets a template of these parameters holds.
    pub fn candidates(&self) -> u64 {
        (2 * u64::from(self.ns) * self.ki.ceil() as u64).pow(3)
    }

    pub fn ns(&self) -> u32 {
        self.ns
    }

    pub fn ki(&self) -> f32 {
        self.ki
    }

    /// Number of subgrid points of one cell: `ns³`.
    pub fn subgrid_points(&self) -> usize {
        let ns = self.ns as usize;
        ns * ns * ns
    }

    /// Inclusive range that every offset component lies in:
    /// `1 - ceil(kI) ..= ceil(kI)`. A light point at integer `d` is in the
    /// sphere of a subgrid point at `a/ns` (in `[0, 1)`) only if
    /// `|d - a/ns| < kI`, so `d > -kI` and `d < 1 + kI`.
    pub fn offset_bounds(&self) -> (i8, i8) {
        // kI <= 16, so ceil(kI) is in 1..=16 and both bounds fit an i8.
        let c = self.ki.ceil() as i8;
        (1 - c, c)
    }

    /// The canonical text of kI used in file names: the shortest decimal
    /// that reads back as the same `f32` (so two different values never
    /// share a name), with `.0` added to whole numbers.
    pub fn ki_text(&self) -> String {
        let s = format!("{}", self.ki);
        if s.contains('.') {
            s
        } else {
            format!("{s}.0")
        }
    }

    pub(crate) fn radius(&self) -> ExactRadius {
        ExactRadius::new(self.ki, self.ns)
    }
}

impl fmt::Display for Params {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "ns={} kI={}", self.ns, self.ki_text())
    }
}

/// The test `S < (kI * ns)²` for an integer `S`, done exactly.
///
/// In units of `h / ns` a subgrid point sits at the integer `a` and a light
/// point at `d * ns`, so `|x - P|² < (kI h)²` becomes
/// `Σ (d * ns - a)² < (kI * ns)²` with an integer left side. The `f32` kI is
/// exactly `m * 2^e` (integer `m < 2^24`), hence the right side is
/// `(m * ns)² * 2^(2e)` and the comparison needs only integers: no rounding
/// anywhere, the same answer on every machine and compiler.
#[derive(Debug, Clone, Copy)]
pub(crate) struct ExactRadius {
    /// `(m * ns)²`, below 2^60.
    q: u128,
    /// `2e`.
    exp2: i32,
}

impl ExactRadius {
    fn new(ki: f32, ns: u32) -> Self {
        let bits = ki.to_bits();
        let biased = ((bits >> 23) & 0xff) as i32;
        let frac = bits & 0x7f_ffff;
        let (m, e) = if biased == 0 {
            (frac, -149)
        } else {
            (frac | 0x80_0000, biased - 150)
        };
        let mn = u128::from(m) * u128::from(ns);
        Self {
            q: mn * mn,
            exp2: 2 * e,
        }
    }

    /// Is `s < (kI * ns)²`?
    pub(crate) fn contains(&self, s: u64) -> bool {
        let s = u128::from(s);
        if self.exp2 >= 0 {
            // Unreachable for kI <= 16 (e < 0), kept exact for completeness.
            return match self.q.checked_shl(self.exp2 as u32) {
                Some(rhs) if rhs >> self.exp2 == self.q => s < rhs,
                _ => true,
            };
        }
        if s == 0 {
            return self.q > 0;
        }
        let k = (-self.exp2) as u32;
        // s >= 1 and q < 2^60: once s * 2^k >= 2^64 it exceeds q.
        if k >= 64 {
            return false;
        }
        (s << k) < self.q
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)] // Tests may unwrap: a panic is a failure.
mod tests {
    use super::*;

    #[test]
    fn params_reject_out_of_range_values() {
        assert_eq!(Params::new(0, 2.0), Err(ParamError::NsOutOfRange(0)));
        assert_eq!(Params::new(65, 2.0), Err(ParamError::NsOutOfRange(65)));
        for bad in [0.0, -1.0, 16.5, f32::NAN, f32::INFINITY, -0.0] {
            assert!(
                matches!(Params::new(4, bad), Err(ParamError::KiInvalid(_))),
                "kI = {bad} accepted"
            );
        }
        assert!(Params::new(1, 16.0).is_ok());
        assert!(Params::new(16, 16.0).is_ok());
        assert!(Params::new(64, 3.0).is_ok());
        assert!(matches!(
            Params::new(64, 8.0),
            Err(ParamError::TooLarge { .. })
        ));
        assert!(Params::new(64, f32::MIN_POSITIVE).is_ok());
    }

    #[test]
    fn ki_text_is_canonical_and_injective() {
        let t = |ki: f32| Params::new(1, ki).unwrap().ki_text();
        assert_eq!(t(2.0), "2.0");
        assert_eq!(t(1.1), "1.1");
        assert_eq!(t(3.0), "3.0");
        // The next f32 after 1.1 must get a different name.
        let next = f32::from_bits(1.1f32.to_bits() + 1);
        assert_ne!(t(1.1), t(next));
        assert_eq!(t(next).parse::<f32>().unwrap(), next);
    }

    /// Against rational arithmetic done another way: kI = p / 2^k exactly
    /// for dyadic kI, so `S < (kI ns)²` is `S * 4^k < (p ns)²`.
    #[test]
    fn exact_radius_matches_dyadic_reference() {
        for (p, k) in [(2u64, 0u32), (3, 1), (5, 2), (11, 3), (1, 4), (16, 0)] {
            let ki = p as f32 / (1u32 << k) as f32;
            for ns in [1u32, 2, 3, 7, 64] {
                let r = ExactRadius::new(ki, ns);
                let rhs = (p * u64::from(ns)).pow(2);
                for s in 0..2000u64 {
                    let expected = s * 4u64.pow(k) < rhs;
                    assert_eq!(r.contains(s), expected, "ki={ki} ns={ns} s={s}");
                }
            }
        }
    }

    #[test]
    fn exact_radius_handles_non_dyadic_and_tiny_ki() {
        // 1.1f32 is slightly above 1.1, so S = 121 (= (1.1 * 10)²) is inside
        // for ns = 10; 1.0999999f32 is below and excludes it.
        assert!(ExactRadius::new(1.1, 10).contains(121));
        assert!(!ExactRadius::new(1.099_999_9, 10).contains(121));
        let tiny = ExactRadius::new(f32::from_bits(1), 1);
        assert!(tiny.contains(0));
        assert!(!tiny.contains(1));
    }
}
