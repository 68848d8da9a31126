//! Where a light shines, and how strongly: everywhere for a plain
//! point light, inside a cone for a spot light, within a distance for a
//! light with a range, and along one direction from infinitely far for a
//! directional light (a sun). Visibility needs this only to skip the points no
//! light reaches (no shadow ray, no interpolation set for them); shading
//! takes the same factor into Q(i, P), so the two can never disagree about
//! which points are dark.
//!
//! The falloffs are the ones the glTF `KHR_lights_punctual` extension
//! recommends, so that a file renders as its authoring tool meant.

use geometry::Vec3;

/// Why a spot cone or a range cannot be used.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum EmissionError {
    #[error("the spot direction {0:?} is zero or not finite")]
    Direction(Vec3),
    #[error(
        "the spot cone's angles (inner {inner}, outer {outer} radians) must satisfy \
         0 <= inner <= outer <= pi/2, with outer > 0"
    )]
    Angles { inner: f32, outer: f32 },
    #[error("the range {0} is not a positive finite distance")]
    Range(f32),
    #[error("the direction {0:?} of a directional light is zero or not finite")]
    Parallel(Vec3),
}

/// A spot light's cone: full intensity within `inner` of the axis, none
/// past `outer`, and the glTF falloff between.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Spot {
    axis: Vec3,
    inner: f32,
    outer: f32,
    /// The falloff `saturate(cos * scale + offset)^2`, precomputed.
    scale: f32,
    offset: f32,
}

impl Spot {
    /// A cone about `direction` (any length) with half-angles `inner` and
    /// `outer` in radians.
    pub fn new(direction: Vec3, inner: f32, outer: f32) -> Result<Spot, EmissionError> {
        // In f64: the squared length of a tiny but valid vector underflows f32.
        let d = direction.as_dvec3();
        let len = d.length();
        if !(len.is_finite() && len > 0.0) {
            return Err(EmissionError::Direction(direction));
        }
        let right = std::f32::consts::FRAC_PI_2;
        if !(inner >= 0.0 && inner <= outer && outer > 0.0 && outer <= right) {
            return Err(EmissionError::Angles { inner, outer });
        }
        let (cos_inner, cos_outer) = (inner.cos(), outer.cos());
        // glTF's guard: equal angles make a hard edge, not a division by 0.
        let scale = 1.0 / (cos_inner - cos_outer).max(1e-3);
        Ok(Spot {
            axis: (d / len).as_vec3(),
            inner,
            outer,
            scale,
            offset: -cos_outer * scale,
        })
    }

    /// The unit axis the light points along.
    pub fn axis(&self) -> Vec3 {
        self.axis
    }

    /// The half-angles in radians: full intensity within the first, none
    /// past the second.
    pub fn angles(&self) -> (f32, f32) {
        (self.inner, self.outer)
    }

    /// The factor in [0, 1] towards unit direction `dir` from the light.
    #[inline]
    fn factor(&self, dir: Vec3) -> f32 {
        let t = (self.axis.dot(dir) * self.scale + self.offset).clamp(0.0, 1.0);
        t * t
    }
}

/// How a light's intensity is scaled towards each point of space.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Emission {
    spot: Option<Spot>,
    range: Option<f32>,
    /// A directional light: the unit vector from the scene towards it.
    /// Its light arrives along it everywhere, with no falloff, and its
    /// shadow rays run to infinity. Never with a spot or a range.
    toward: Option<Vec3>,
    /// `spot`, `range` or `toward` is set: one flag for the hot loops to test.
    bounded: bool,
}

impl Emission {
    /// A plain point light: the same intensity in every direction, at
    /// every distance (before the inverse square).
    pub const EVERYWHERE: Emission = Emission {
        spot: None,
        range: None,
        toward: None,
        bounded: false,
    };

    /// A directional light whose light travels along `travel` (any
    /// length): glTF's -Z of the light's node. Its intensity is the
    /// irradiance on a surface facing it.
    pub fn directional(travel: Vec3) -> Result<Emission, EmissionError> {
        let d = travel.as_dvec3();
        let len = d.length();
        if !(len.is_finite() && len > 0.0) {
            return Err(EmissionError::Parallel(travel));
        }
        Ok(Emission {
            toward: Some((-d / len).as_vec3()),
            bounded: true,
            ..Emission::EVERYWHERE
        })
    }

    /// A directional light's unit vector towards it.
    #[inline]
    pub fn toward(&self) -> Option<Vec3> {
        self.toward
    }

    /// A cone for a light at a position (a directional light keeps none).
    pub fn with_spot(self, spot: Spot) -> Emission {
        if self.toward.is_some() {
            return self;
        }
        Emission {
            spot: Some(spot),
            bounded: true,
            ..self
        }
    }

    /// A distance past which the light gives nothing, reached smoothly by
    /// glTF's window `saturate(1 - (d / range)^4)`.
    pub fn with_range(self, range: f32) -> Result<Emission, EmissionError> {
        if !(range.is_finite() && range > 0.0) {
            return Err(EmissionError::Range(range));
        }
        // No distance to a directional light: glTF gives it no range.
        if self.toward.is_some() {
            return Ok(self);
        }
        Ok(Emission {
            range: Some(range),
            bounded: true,
            ..self
        })
    }

    pub fn spot(&self) -> Option<&Spot> {
        self.spot.as_ref()
    }

    pub fn range(&self) -> Option<f32> {
        self.range
    }

    /// Whether the light is a plain point light: no cone, no range, not
    /// directional.
    #[inline]
    pub fn is_everywhere(&self) -> bool {
        !self.bounded
    }

    /// The factor in [0, 1] of the light's intensity at offset `to_point`
    /// (the point minus the light's position): exactly 1 for a plain point
    /// light and a directional one, 0 at the light itself for a spot or a
    /// ranged light.
    #[inline]
    pub fn factor(&self, to_point: Vec3) -> f32 {
        if self.is_everywhere() || self.toward.is_some() {
            return 1.0;
        }
        let d = to_point.length();
        if !(d > 0.0 && d.is_finite()) {
            return 0.0;
        }
        let mut f = 1.0;
        if let Some(spot) = &self.spot {
            f = spot.factor(to_point / d);
        }
        if let Some(range) = self.range {
            let q = d / range;
            let q2 = q * q;
            f *= (1.0 - q2 * q2).clamp(0.0, 1.0);
        }
        f
    }

    /// Whether the light may reach some point within `radius` of the
    /// point at offset `to_centre` (the centre minus the light). `false`
    /// only when no such point gets any: the cone widened by the ball's
    /// angular radius, and the range by its radius, each with a margin
    /// for rounding.
    pub fn may_reach_ball(&self, to_centre: Vec3, radius: f32) -> bool {
        if self.is_everywhere() || self.toward.is_some() {
            return true;
        }
        let d = to_centre.length();
        let slack = radius * 1.01 + 1e-5 * d;
        if !(d.is_finite() && d > slack) {
            return true;
        }
        if self.range.is_some_and(|range| d - slack >= range) {
            return false;
        }
        let Some(spot) = &self.spot else {
            return true;
        };
        let angle = (spot.axis.dot(to_centre) / d).clamp(-1.0, 1.0).acos();
        angle <= spot.outer + (slack / d).asin() + 1e-3
    }

    /// Whether any light reaches the point at offset `to_point`:
    /// [`Self::factor`] > 0, computed the same way.
    #[inline]
    pub fn reaches(&self, to_point: Vec3) -> bool {
        self.factor(to_point) > 0.0
    }
}

#[cfg(test)]
mod tests {
    use rand::{Rng, SeedableRng};
    use rand_pcg::Pcg64;
    use std::f32::consts::FRAC_PI_4;

    use super::*;

    fn spot(inner_deg: f32, outer_deg: f32) -> Emission {
        let s = Spot::new(Vec3::NEG_Y, inner_deg.to_radians(), outer_deg.to_radians());
        Emission::EVERYWHERE.with_spot(s.expect("valid cone"))
    }

    /// The point at `deg` from the downward axis, at distance `d`.
    fn at(deg: f32, d: f32) -> Vec3 {
        let a = deg.to_radians();
        Vec3::new(a.sin(), -a.cos(), 0.0) * d
    }

    #[test]
    fn a_point_light_is_exactly_one_everywhere() {
        let e = Emission::EVERYWHERE;
        for p in [Vec3::X, -Vec3::Y * 1e30, Vec3::ZERO, Vec3::splat(f32::NAN)] {
            assert_eq!(e.factor(p), 1.0);
        }
    }

    #[test]
    fn the_cone_is_full_inside_dark_outside_and_smooth_between() {
        let e = spot(20.0, 40.0);
        assert_eq!(e.factor(at(0.0, 3.0)), 1.0);
        assert_eq!(e.factor(at(19.0, 3.0)), 1.0);
        assert_eq!(e.factor(at(41.0, 3.0)), 0.0);
        assert_eq!(e.factor(at(120.0, 3.0)), 0.0);
        assert!(!e.reaches(at(41.0, 3.0)));
        // glTF's formula, written out independently in f64.
        let (ci, co) = (20f64.to_radians().cos(), 40f64.to_radians().cos());
        for deg in [22.0f32, 30.0, 38.0] {
            let t = ((f64::from(deg).to_radians().cos() - co) / (ci - co)).clamp(0.0, 1.0);
            let f = e.factor(at(deg, 2.0));
            assert!(
                (f64::from(f) - t * t).abs() < 1e-5,
                "{deg} deg: {f} vs {}",
                t * t
            );
        }
        // Falls monotonically across the edge.
        let fs: Vec<f32> = (20..=40).map(|d| e.factor(at(d as f32, 1.0))).collect();
        assert!(fs.windows(2).all(|w| w[1] <= w[0]), "{fs:?}");
    }

    #[test]
    fn equal_angles_make_a_hard_edge() {
        let e = spot(30.0, 30.0);
        assert_eq!(e.factor(at(29.5, 1.0)), 1.0);
        assert_eq!(e.factor(at(30.5, 1.0)), 0.0);
    }

    #[test]
    fn the_range_window_falls_to_zero_at_the_range() {
        let e = Emission::EVERYWHERE.with_range(10.0).expect("valid");
        assert_eq!(e.factor(Vec3::X * 10.0), 0.0);
        assert_eq!(e.factor(Vec3::X * 11.0), 0.0);
        assert!((e.factor(Vec3::X * 5.0) - (1.0 - 0.0625)).abs() < 1e-6);
        assert!(e.factor(Vec3::X * 1e-3) > 0.999_999);
        // The light's own position and non-finite offsets get nothing.
        assert_eq!(e.factor(Vec3::ZERO), 0.0);
        assert_eq!(e.factor(Vec3::splat(f32::NAN)), 0.0);
        // Cone and range multiply.
        let both = spot(20.0, 40.0).with_range(10.0).expect("valid");
        let p = at(30.0, 5.0);
        let want = spot(20.0, 40.0).factor(p) * e.factor(Vec3::X * 5.0);
        assert!((both.factor(p) - want).abs() < 1e-6);
    }

    #[test]
    fn a_ball_is_reached_if_any_of_its_points_is() {
        let e = spot(20.0, 40.0).with_range(10.0).expect("valid");
        let mut rng = Pcg64::seed_from_u64(25);
        let mut unit = || rng.gen::<f32>();
        let (mut refused, mut lit) = (0, 0);
        for _ in 0..2000 {
            let centre = Vec3::new(unit() - 0.5, -unit(), unit() - 0.5) * 24.0;
            let radius = unit() * 2.0;
            let may = e.may_reach_ball(centre, radius);
            refused += usize::from(!may);
            // Dense samples of the ball: none may be lit where it is refused.
            for _ in 0..64 {
                let q = Vec3::new(unit() - 0.5, unit() - 0.5, unit() - 0.5) * 2.0;
                if q.length() <= 1.0 && e.reaches(centre + q * radius) {
                    lit += 1;
                    assert!(may, "{centre:?} r {radius}: refused, yet {q:?} is lit");
                }
            }
        }
        assert!(
            refused > 200 && lit > 200,
            "{refused} refused, {lit} lit samples"
        );
        assert!(Emission::EVERYWHERE.may_reach_ball(Vec3::X * 1e30, 1.0));
    }

    #[test]
    fn impossible_cones_and_ranges_are_refused() {
        let ok = |d: Vec3, i: f32, o: f32| Spot::new(d, i, o).is_ok();
        assert!(ok(Vec3::Y * 1e-30, 0.0, FRAC_PI_4));
        assert!(!ok(Vec3::ZERO, 0.0, FRAC_PI_4));
        assert!(!ok(Vec3::new(f32::NAN, 1.0, 0.0), 0.0, FRAC_PI_4));
        assert!(!ok(Vec3::Y, 0.5, 0.4));
        assert!(!ok(Vec3::Y, -0.1, 0.4));
        assert!(!ok(Vec3::Y, 0.0, 0.0));
        assert!(!ok(Vec3::Y, 0.0, 1.6));
        assert!(!ok(Vec3::Y, 0.0, f32::NAN));
        for r in [0.0, -1.0, f32::INFINITY, f32::NAN] {
            assert!(Emission::EVERYWHERE.with_range(r).is_err(), "{r}");
        }
    }
}
