use accel_grid::Accelerator;
use geometry::{offset_ray_origin, Ray, Vec3};

use crate::{Counters, ShadePoint, Visibility};

/// Hard shadows: one shadow ray from the point to each light (the RT of the
/// paper's formula (1)).
#[derive(Debug)]
pub struct HardShadows<'a> {
    accel: &'a dyn Accelerator,
    lights: Vec<Vec3>,
}

impl<'a> HardShadows<'a> {
    pub fn new(accel: &'a dyn Accelerator, lights: Vec<Vec3>) -> Self {
        HardShadows { accel, lights }
    }

    /// The position of light `i`.
    pub fn light(&self, i: usize) -> Vec3 {
        self.lights[i]
    }
}

/// Whether the segment from surface point `p` (normal `n`, facing the side
/// the segment leaves towards) to `target` is blocked. The origin is offset
/// off the surface; the far end stops just short of the target so that a
/// light lying on a surface does not shadow itself.
pub fn segment_blocked(accel: &dyn Accelerator, p: Vec3, n: Vec3, target: Vec3) -> bool {
    blocked_from(accel, offset_ray_origin(p, n), target)
}

/// The far end of every occlusion segment, in units of the segment.
pub(crate) const SEGMENT_END: f32 = 1.0 - 1e-5;

/// Whether the segment from `origin` (already off any surface) to `target`
/// is blocked, with the same far-end rule as [`segment_blocked`].
#[inline]
pub(crate) fn blocked_from(accel: &dyn Accelerator, origin: Vec3, target: Vec3) -> bool {
    accel.occluded(&Ray::segment(origin, target), 0.0, SEGMENT_END)
}

/// [`segment_blocked`] towards light `index` at `light`: the accelerator
/// has the scene's lights as its targets (`Accelerator::set_targets`, in
/// the scene's order) and may answer faster; with other targets, or none,
/// it gives the same answer the plain query does.
pub fn light_blocked(accel: &dyn Accelerator, p: Vec3, n: Vec3, light: Vec3, index: usize) -> bool {
    light_blocked_from(accel, offset_ray_origin(p, n), light, index)
}

/// [`blocked_from`] towards light `index` at `light` (see [`light_blocked`]).
#[inline]
pub(crate) fn light_blocked_from(
    accel: &dyn Accelerator,
    origin: Vec3,
    light: Vec3,
    index: usize,
) -> bool {
    accel.occluded_towards(&Ray::segment(origin, light), 0.0, SEGMENT_END, index)
}

impl Visibility for HardShadows<'_> {
    fn visibility(&self, sp: &ShadePoint, light: usize, counters: &mut Counters) -> f32 {
        counters.shadow_rays += 1;
        if light_blocked(self.accel, sp.p, sp.n, self.lights[light], light) {
            0.0
        } else {
            1.0
        }
    }

    /// One shadow ray per light in front of the surface; lights behind it
    /// get 0 without a ray.
    fn visibility_all(&self, sp: &ShadePoint, out: &mut [f32], counters: &mut Counters) {
        for (i, (v, &light)) in out.iter_mut().zip(&self.lights).enumerate() {
            *v = if sp.n.dot(light - sp.p) > 0.0 {
                counters.shadow_rays += 1;
                if light_blocked(self.accel, sp.p, sp.n, light, i) {
                    0.0
                } else {
                    1.0
                }
            } else {
                0.0
            };
        }
    }

    fn name(&self) -> &'static str {
        "rt"
    }
}
