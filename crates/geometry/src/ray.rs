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

// Constants from Waechter and Binder, "A Fast and Robust Method for Avoiding
// Self-Intersection", Ray Tracing Gems (2019), ch. 6.
const ORIGIN: f32 = 1.0 / 32.0;
const FLOAT_SCALE: f32 = 1.0 / 65536.0;
const INT_SCALE: f32 = 256.0;

/// Moves a surface point `p` off the surface along the geometric normal `n`
/// (pointing to the side the new ray leaves towards) by an amount that grows
/// with the magnitude of `p`'s coordinates, so that secondary rays do not hit
/// the surface they start on, at any scene scale and offset.
///
/// Works on the integer representation of the floats: a fixed number of ulps
/// away from the origin, and a small absolute offset close to it where ulps
/// become too small.
pub fn offset_ray_origin(p: Vec3, n: Vec3) -> Vec3 {
    let of_i = [
        (INT_SCALE * n.x) as i32,
        (INT_SCALE * n.y) as i32,
        (INT_SCALE * n.z) as i32,
    ];
    let pa = p.to_array();
    let na = n.to_array();
    let mut out = [0.0f32; 3];
    for k in 0..3 {
        let bits = pa[k].to_bits() as i32;
        let moved = if pa[k] < 0.0 {
            bits.wrapping_sub(of_i[k])
        } else {
            bits.wrapping_add(of_i[k])
        };
        let p_i = f32::from_bits(moved as u32);
        out[k] = if pa[k].abs() < ORIGIN {
            pa[k] + FLOAT_SCALE * na[k]
        } else {
            p_i
        };
    }
    Vec3::from_array(out)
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
        let q = offset_ray_origin(Vec3::ZERO, -n);
        assert!(q.y < 0.0);
    }
}
