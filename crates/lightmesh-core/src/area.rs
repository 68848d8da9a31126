//! Soft shadows the usual way, for comparison with LMM: Monte Carlo
//! visibility of spherical area lights centred at the point lights, as
//! pbrt, Mitsuba or Cycles sample a sphere light for direct lighting
//! (`method.md` section 7, `docs/references.md`).

use accel_grid::Accelerator;
use geometry::Vec3;
use rand::SeedableRng;
use rand_pcg::Pcg32;

use crate::hard::{blocked_from, Lights};
use crate::limit::{check_lights, point_seed, ReferenceError, Strata};
use crate::{Counters, ShadePoint, Visibility};

/// Salt of the per-(point, light) seed.
const AREA_SALT: u64 = 0x6d63_2d61_7265_6100;

/// V_i(P) = the cosine-weighted fraction of the sphere of radius R around
/// light i, as seen from P, that is unoccluded:
/// sum_k unblocked(P -> y_k) cos+_k / sum_k cos_k, with y_k uniform in
/// solid angle over the cone the sphere subtends at P (pbrt's
/// `Sphere::Sample(ref)`), jittered-stratified in (cos theta, phi) on a
/// near-square grid, and cos_k the cosine between P's normal and the
/// direction to y_k.
///
/// Shading keeps the point light's I / d^2 and its centre direction: a
/// uniformly emitting sphere of the same total power gives a point outside
/// it the same unoccluded irradiance (L times the integral of cos over the
/// cone), so V times the point light's irradiance is the sphere's
/// irradiance, the integral of L V cos, which pbrt estimates
/// (`docs/references.md`). An unweighted fraction of the cone would not
/// be: half a cone blocked at 60 degrees incidence with R / d = 0.3 gives
/// 0.613, not 0.5. The ratio of sums makes a fully lit point exactly 1.
/// Samples below P's tangent plane add no light, without a ray; where the
/// horizon cuts the cone V is at most 1; a point inside a light sphere is
/// fully lit.
#[derive(Debug)]
pub struct AreaLightMc<'a> {
    accel: &'a dyn Accelerator,
    lights: Lights,
    radius: f32,
    strata: Strata<2>,
}

impl<'a> AreaLightMc<'a> {
    /// Spheres of `radius` (finite, >= 0; 0 is exactly [`crate::HardShadows`])
    /// at `lights`, `samples` shadow rays per light per shaded point.
    pub fn new(
        accel: &'a dyn Accelerator,
        lights: impl Into<Lights>,
        radius: f32,
        samples: u32,
    ) -> Result<Self, ReferenceError> {
        if !(radius.is_finite() && radius >= 0.0) {
            return Err(ReferenceError::BadRadius(radius));
        }
        let lights = lights.into();
        check_lights(lights.positions())?;
        // A sphere around a light at infinity has no size to sample.
        if let Some(i) = (0..lights.len()).find(|&i| lights.toward(i).is_some()) {
            return Err(ReferenceError::Directional(i));
        }
        let strata = Strata::new(samples)?;
        Ok(AreaLightMc {
            accel,
            lights,
            radius,
            strata,
        })
    }

    /// The light spheres' radius R.
    pub fn radius(&self) -> f32 {
        self.radius
    }

    /// Shadow samples per light per shaded point.
    pub fn samples(&self) -> u32 {
        self.strata.samples()
    }
}

impl Visibility for AreaLightMc<'_> {
    fn visibility(&self, sp: &ShadePoint, light: usize, counters: &mut Counters) -> f32 {
        let c = self.lights.positions()[light];
        if self.radius == 0.0 {
            // The one direction there is: the point light's own ray.
            return self.lights.lit(self.accel, sp, light, counters);
        }
        let Some(cone) = Cone::new(sp.p, c, self.radius) else {
            return 1.0;
        };
        let origin = sp.ray_origin(self.accel.triangles());
        let seed = point_seed(sp.p, AREA_SALT ^ light as u64);
        let mut rng = Pcg32::seed_from_u64(seed);
        let (mut lit, mut all) = (0.0f32, 0.0f32);
        for k in 0..self.strata.samples() {
            let (w, y) = cone.sample(self.strata.sample(k, &mut rng));
            let cos = sp.n.dot(w);
            all += cos;
            if cos <= 0.0 {
                continue;
            }
            counters.shadow_rays += 1;
            if !blocked_from(self.accel, origin, y) {
                lit += cos;
            }
        }
        // A cone mostly below the horizon (its centre barely above): the
        // shading term there is about 0 whatever V is.
        if all <= 0.0 {
            return 0.0;
        }
        (lit / all).min(1.0)
    }

    /// Lights whose centre is behind the surface, or that do not reach the
    /// point, get 0 and no rays (their shading term is 0).
    fn visibility_all(&self, sp: &ShadePoint, out: &mut [f32], counters: &mut Counters) {
        for (i, v) in out.iter_mut().enumerate() {
            *v = if i < self.lights.len() && self.lights.shines_on(i, sp) {
                self.visibility(sp, i, counters)
            } else {
                0.0
            };
        }
    }

    fn name(&self) -> &'static str {
        "mc-area"
    }
}

/// The cone of directions from `p` towards a sphere, and how to sample it.
#[derive(Clone, Copy, Debug)]
struct Cone {
    p: Vec3,
    /// Unit axis towards the centre, with its tangent pair.
    axis: Vec3,
    t: Vec3,
    b: Vec3,
    /// Distance to the centre and sphere radius.
    d: f32,
    radius: f32,
    /// 1 - cos(theta_max), computed as sin^2 / (1 + cos) because the
    /// direct difference cancels for a small or distant sphere.
    one_minus_cos_max: f32,
}

impl Cone {
    /// None when `p` is inside the sphere (or on it): no cone.
    fn new(p: Vec3, centre: Vec3, radius: f32) -> Option<Cone> {
        let to = centre - p;
        let d2 = to.length_squared();
        let r2 = radius * radius;
        if d2 <= r2 {
            return None;
        }
        let d = d2.sqrt();
        let axis = to / d;
        let (t, b) = axis.any_orthonormal_pair();
        let sin2 = r2 / d2;
        let cos_max = (1.0 - sin2).max(0.0).sqrt();
        Some(Cone {
            p,
            axis,
            t,
            b,
            d,
            radius,
            one_minus_cos_max: sin2 / (1.0 + cos_max),
        })
    }

    /// The unit direction `u` of [0, 1)^2 stands for, and the point of the
    /// near sphere surface along it: cos theta uniform in
    /// [cos theta_max, 1] (u[0]) and phi uniform (u[1]) make the directions
    /// uniform in solid angle over the cone.
    fn sample(&self, u: [f32; 2]) -> (Vec3, Vec3) {
        let z = u[0] * self.one_minus_cos_max;
        let cos = 1.0 - z;
        let sin = (z * (2.0 - z)).max(0.0).sqrt();
        let (sp, cp) = (std::f32::consts::TAU * u[1]).sin_cos();
        let w = cos * self.axis + sin * (cp * self.t + sp * self.b);
        let reach = self.radius * self.radius - self.d * self.d * sin * sin;
        let dist = self.d * cos - reach.max(0.0).sqrt();
        (w, self.p + dist * w)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    #[test]
    fn cone_points_lie_on_the_near_side_of_the_sphere() {
        let (p, c, r) = (Vec3::new(0.3, -0.2, 0.1), Vec3::new(2.0, 3.0, -1.0), 0.7);
        let cone = Cone::new(p, c, r).expect("outside");
        let mut rng = Pcg32::seed_from_u64(3);
        for _ in 0..1000 {
            let (_, y) = cone.sample([rng.gen(), rng.gen()]);
            assert!(((y - c).length() - r).abs() < 1e-4, "off the sphere");
            // Near side: the surface faces P.
            assert!((y - c).dot(p - y) >= -1e-4, "far side");
        }
    }

    #[test]
    fn cone_directions_are_uniform_in_solid_angle() {
        // Half the cone's solid angle lies inside cos theta = (1 + cos_max) / 2.
        let (p, c, r) = (Vec3::ZERO, Vec3::new(0.0, 0.0, 2.0), 1.2);
        let cone = Cone::new(p, c, r).expect("outside");
        let cos_max = (1.0f32 - (r / 2.0) * (r / 2.0)).sqrt();
        let s = Strata::<2>::new(10_000).expect("valid count");
        let mut rng = Pcg32::seed_from_u64(4);
        let mut inner = 0u32;
        let mut right = 0u32;
        for k in 0..s.samples() {
            let (w, y) = cone.sample(s.sample(k, &mut rng));
            assert!(((y - p).normalize() - w).length() < 1e-5);
            inner += u32::from(w.z > 0.5 * (1.0 + cos_max));
            right += u32::from(w.x > 0.0);
        }
        for got in [inner, right] {
            assert!((f64::from(got) / 1e4 - 0.5).abs() < 0.01, "{got}");
        }
    }

    #[test]
    fn a_point_on_or_inside_the_sphere_has_no_cone() {
        assert!(Cone::new(Vec3::ZERO, Vec3::X, 1.0).is_none());
        assert!(Cone::new(Vec3::ZERO, Vec3::X, 2.0).is_none());
        assert!(Cone::new(Vec3::ZERO, Vec3::X, 0.5).is_some());
    }
}
