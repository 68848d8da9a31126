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
}

/// Whether the segment from surface point `p` (normal `n`, facing the side
/// the segment leaves towards) to `target` is blocked. The origin is offset
/// off the surface; the far end stops just short of the target so that a
/// light lying on a surface does not shadow itself.
pub fn segment_blocked(accel: &dyn Accelerator, p: Vec3, n: Vec3, target: Vec3) -> bool {
    let o = offset_ray_origin(p, n);
    let ray = Ray::segment(o, target);
    accel.occluded(&ray, 0.0, 1.0 - 1e-5)
}

impl Visibility for HardShadows<'_> {
    fn visibility(&self, sp: &ShadePoint, light: usize, counters: &mut Counters) -> f32 {
        counters.shadow_rays += 1;
        if segment_blocked(self.accel, sp.p, sp.n, self.lights[light]) {
            0.0
        } else {
            1.0
        }
    }

    fn name(&self) -> &'static str {
        "rt"
    }
}
