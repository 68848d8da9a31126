use glam::Vec3;

/// A ray `origin + t * dir`. `dir` need not be normalised; every t-range in
/// the project is expressed in units of `dir`, so a segment a -> b is the ray
/// `(a, b - a)` with t in `[0, 1]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    pub origin: Vec3,
    pub dir: Vec3,
}

impl Ray {
    pub fn new(origin: Vec3, dir: Vec3) -> Self {
        Ray { origin, dir }
    }

    /// The segment from `a` to `b`, with t in `[0, 1]`.
    pub fn segment(a: Vec3, b: Vec3) -> Self {
        Ray {
            origin: a,
            dir: b - a,
        }
    }

    pub fn at(&self, t: f32) -> Vec3 {
        self.origin + t * self.dir
    }
}

// After Waechter and Binder, "A Fast and Robust Method for Avoiding
// Self-Intersection", Ray Tracing Gems (2019), ch. 6: a number of ulps of
// the coordinate magnitude away from 0, a fixed 2^-16 near it. They use 256
// ulps; measured here (tests/tests/analytic.rs, a wall at x = 0 in a
// 550-unit scene) 1 ulp gives acne and 4 do not, while 16 already lift
// shadow rays over a 0.8-unit wall at a 1e5 offset
// (tests/tests/robust_scale.rs): 8 ulps keeps a factor 2 each way.
const REL: f32 = 8.0 * f32::EPSILON / 2.0;
const ABS: f32 = 1.0 / 65536.0;

/// The largest distance [`offset_ray_origin`] moves a point whose
/// coordinates are at most `magnitude` in absolute value.
pub fn ray_offset_bound(magnitude: f32) -> f32 {
    (REL * magnitude).max(ABS)
}

/// Moves a surface point `p` off the surface along the geometric normal `n`
/// (unit, pointing to the side the new ray leaves towards) by an amount that
/// grows with the magnitude of `p`'s coordinates, so that secondary rays do
/// not hit the surface they start on, at any scene scale and offset.
///
/// Unlike the per-axis offset of Waechter and Binder, the step follows the
/// largest coordinate of `p` on every axis: the intersection's rounding
/// error on one axis grows with the other axes' magnitudes too (the shear of
/// the watertight test mixes them), so a wall at x = 0 in a scene 500 units
/// wide needs an offset of the order of ulp(500), not of ulp(0).
pub fn offset_ray_origin(p: Vec3, n: Vec3) -> Vec3 {
    p + n * ray_offset_bound(p.abs().max_element())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn offset_moves_to_the_normal_side_at_every_scale() {
        let n = Vec3::new(0.0, 1.0, 0.0);
        for &s in &[1e-4f32, 1e-3, 1.0, 1e3, 1e5, -1e5] {
            let p = Vec3::new(s, s, s);
            let q = offset_ray_origin(p, n);
            assert!(q.y > p.y, "scale {s}: {q:?} not above {p:?}");
            assert_eq!(q.x, p.x);
            // The move is tiny relative to the coordinate.
            assert!((q.y - p.y).abs() <= 1e-3 * p.y.abs().max(1.0));
        }
        // A plane at y = 0 far from the origin on the other axes moves by
        // the other axes' magnitude, not by ulp(0).
        let q = offset_ray_origin(Vec3::new(500.0, 0.0, 500.0), n);
        assert!(q.y >= REL * 500.0);
        assert!(q.y <= ray_offset_bound(500.0));
        let q = offset_ray_origin(Vec3::ZERO, -n);
        assert!(q.y < 0.0);
    }
}
