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
// the coordinate magnitude. They use 256 ulps; measured here
// (tests/tests/analytic.rs, a wall at x = 0 in a 550-unit scene) 1 ulp
// gives acne and 4 do not, while 16 already lift shadow rays over a
// 0.8-unit wall at a 1e5 offset (tests/tests/robust_scale.rs): 4 eps of
// the magnitude (4 to 8 ulps, as the magnitude lies high or low in its
// binade) keeps a factor 2 each way.
const REL: f32 = 8.0 * f32::EPSILON / 2.0;

/// The largest distance [`offset_ray_origin`] moves a point when the point
/// and its triangle have coordinates at most `magnitude` in absolute value.
///
/// No absolute floor (Waechter and Binder's 2^-16 near 0): the magnitude
/// includes the triangle's vertices, which is never 0 for a real triangle,
/// and a fixed length is a large part of a small scene (40 % of the
/// 40-unit test scene scaled by 2^-20, whose hard shadows then changed on
/// 6 % of the pixels; 3 % of a Cornell box so scaled). Without it the
/// offset scales with the scene, so a scene scaled by a power of two
/// renders the same image (tests/tests/robust_scale.rs).
#[inline]
pub fn ray_offset_bound(magnitude: f32) -> f32 {
    (REL * magnitude).max(f32::MIN_POSITIVE)
}

/// How far [`offset_ray_origin`] moves `p`, a point of triangle `tri`.
#[inline]
pub fn ray_offset(p: Vec3, tri: &[Vec3; 3]) -> f32 {
    let magnitude = tri
        .iter()
        .fold(p.abs().max_element(), |m, v| m.max(v.abs().max_element()));
    ray_offset_bound(magnitude)
}

/// Moves a surface point `p` of triangle `tri` off the surface along the
/// geometric normal `n` (unit, pointing to the side the new ray leaves
/// towards) by an amount that grows with the magnitude of the coordinates,
/// so that secondary rays do not hit the surface they start on, at any
/// scene scale and offset.
///
/// Unlike the per-axis offset of Waechter and Binder, the step follows the
/// largest coordinate of `p` and of the triangle's vertices on every axis:
/// the intersection's rounding error on one axis grows with the other axes'
/// magnitudes too (the shear of the watertight test mixes them), and the
/// point itself was interpolated from the vertices, so a wall at x = 0 in a
/// scene 500 units wide needs an offset of the order of ulp(500), not of
/// ulp(0), even at its corner nearest the origin.
#[inline]
pub fn offset_ray_origin(p: Vec3, n: Vec3, tri: &[Vec3; 3]) -> Vec3 {
    p + n * ray_offset(p, tri)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small triangle around `p`.
    fn around(p: Vec3) -> [Vec3; 3] {
        let d = 1e-3 * p.abs().max_element().max(1e-30);
        [p, p + Vec3::new(d, 0.0, 0.0), p + Vec3::new(0.0, 0.0, d)]
    }

    #[test]
    fn offset_moves_to_the_normal_side_at_every_scale() {
        let n = Vec3::new(0.0, 1.0, 0.0);
        for &s in &[1e-20f32, 1e-4, 1e-3, 1.0, 1e3, 1e5, -1e5] {
            let p = Vec3::new(s, s, s);
            let q = offset_ray_origin(p, n, &around(p));
            assert!(q.y > p.y, "scale {s}: {q:?} not above {p:?}");
            assert_eq!(q.x, p.x);
            // The move is tiny relative to the coordinate.
            assert!((q.y - p.y).abs() <= 1e-5 * p.y.abs(), "scale {s}");
        }
        // A plane at y = 0 far from the origin on the other axes moves by
        // the other axes' magnitude, not by ulp(0).
        let p = Vec3::new(500.0, 0.0, 500.0);
        let q = offset_ray_origin(p, n, &around(p));
        assert!(q.y >= REL * 500.0);
        assert!(q.y <= ray_offset_bound(501.0));
        // So does a point at the origin of a triangle reaching 500 away.
        let tri = [
            Vec3::ZERO,
            Vec3::new(500.0, 0.0, 0.0),
            Vec3::new(0.0, 0.0, 500.0),
        ];
        let q = offset_ray_origin(Vec3::ZERO, -n, &tri);
        assert_eq!(q.y, -REL * 500.0);
    }

    /// Scaling the point and its triangle by a power of two scales the
    /// offset by the same power exactly.
    #[test]
    fn the_offset_scales_with_the_scene() {
        let p = Vec3::new(0.3, -1.7, 2.9);
        let tri = [p, Vec3::new(4.0, -1.0, 2.0), Vec3::new(0.1, 0.2, 0.3)];
        let base = ray_offset(p, &tri);
        for k in [-60i32, -20, -1, 1, 20, 60] {
            let s = 2f32.powi(k);
            let scaled = ray_offset(s * p, &tri.map(|v| s * v));
            assert_eq!(scaled, s * base, "2^{k}");
        }
    }
}
