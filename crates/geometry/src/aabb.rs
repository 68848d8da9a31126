use glam::Vec3;

use crate::Ray;

/// An axis-aligned box. An empty box has `min > max` on every axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    pub min: Vec3,
    pub max: Vec3,
}

impl Default for Aabb {
    fn default() -> Self {
        Self::EMPTY
    }
}

impl Aabb {
    pub const EMPTY: Aabb = Aabb {
        min: Vec3::splat(f32::INFINITY),
        max: Vec3::splat(f32::NEG_INFINITY),
    };

    pub fn new(min: Vec3, max: Vec3) -> Self {
        Aabb { min, max }
    }

    pub fn from_points(points: impl IntoIterator<Item = Vec3>) -> Self {
        points.into_iter().fold(Self::EMPTY, |b, p| b.grow(p))
    }

    pub fn is_empty(&self) -> bool {
        self.min.x > self.max.x || self.min.y > self.max.y || self.min.z > self.max.z
    }

    #[must_use]
    pub fn grow(self, p: Vec3) -> Self {
        Aabb {
            min: self.min.min(p),
            max: self.max.max(p),
        }
    }

    #[must_use]
    pub fn union(self, o: Aabb) -> Self {
        Aabb {
            min: self.min.min(o.min),
            max: self.max.max(o.max),
        }
    }

    pub fn extent(&self) -> Vec3 {
        if self.is_empty() {
            Vec3::ZERO
        } else {
            self.max - self.min
        }
    }

    pub fn center(&self) -> Vec3 {
        0.5 * (self.min + self.max)
    }

    /// The box grown by `d` on every side.
    #[must_use]
    pub fn padded(self, d: f32) -> Self {
        Aabb {
            min: self.min - Vec3::splat(d),
            max: self.max + Vec3::splat(d),
        }
    }

    /// The box's surface as 12 triangles, two per face, wound so that
    /// their normals point out of the box: a closed mesh (the grids' tests
    /// and the benchmarks build their scenes from it).
    pub fn surface_triangles(&self) -> [[Vec3; 3]; 12] {
        let (lo, hi) = (self.min, self.max);
        let c = |i: usize| {
            Vec3::new(
                if i & 1 == 0 { lo.x } else { hi.x },
                if i & 2 == 0 { lo.y } else { hi.y },
                if i & 4 == 0 { lo.z } else { hi.z },
            )
        };
        const QUADS: [[usize; 4]; 6] = [
            [0, 2, 3, 1],
            [4, 5, 7, 6],
            [0, 1, 5, 4],
            [2, 6, 7, 3],
            [0, 4, 6, 2],
            [1, 3, 7, 5],
        ];
        let mut out = [[Vec3::ZERO; 3]; 12];
        for (k, q) in QUADS.iter().enumerate() {
            out[2 * k] = [c(q[0]), c(q[1]), c(q[2])];
            out[2 * k + 1] = [c(q[0]), c(q[2]), c(q[3])];
        }
        out
    }

    pub fn contains(&self, p: Vec3) -> bool {
        p.cmpge(self.min).all() && p.cmple(self.max).all()
    }

    /// Slab test: the parametric interval of `ray` inside the box, clipped to
    /// `[t_min, t_max]`, or `None` when they do not overlap. Zero direction
    /// components (either sign) are handled: the ray is inside the slab for
    /// every t or for none.
    pub fn clip(&self, ray: &Ray, t_min: f32, t_max: f32) -> Option<(f32, f32)> {
        self.clip_with_inverse(ray, Vec3::ONE / ray.dir, t_min, t_max)
    }

    /// [`Self::clip`] for a caller that already has `inv_dir`, the
    /// componentwise `1 / ray.dir`.
    #[inline]
    pub fn clip_with_inverse(
        &self,
        ray: &Ray,
        inv_dir: Vec3,
        t_min: f32,
        t_max: f32,
    ) -> Option<(f32, f32)> {
        let mut t0 = t_min;
        let mut t1 = t_max;
        for k in 0..3 {
            let o = ray.origin[k];
            let d = ray.dir[k];
            if d == 0.0 {
                if o < self.min[k] || o > self.max[k] {
                    return None;
                }
                continue;
            }
            let inv = inv_dir[k];
            let (mut a, mut b) = ((self.min[k] - o) * inv, (self.max[k] - o) * inv);
            if a > b {
                std::mem::swap(&mut a, &mut b);
            }
            // Widen by a few ulps so that rounding never drops a ray that
            // grazes a face (the robust slab test of Ize, JCGT 2013).
            b *= 1.0 + 2.0 * gamma3();
            t0 = t0.max(a);
            t1 = t1.min(b);
            if t0 > t1 {
                return None;
            }
        }
        Some((t0, t1))
    }
}

fn gamma3() -> f32 {
    let e = f32::EPSILON * 0.5;
    3.0 * e / (1.0 - 3.0 * e)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Closed, every normal pointing away from the centre, and the triangles
    /// cover the six faces exactly (area).
    #[test]
    fn surface_triangles_are_a_closed_outward_mesh() {
        let b = Aabb::new(Vec3::new(-1.0, 0.5, 2.0), Vec3::new(3.0, 1.5, 2.25));
        let tris = b.surface_triangles();
        assert!(crate::check_closed(&tris).is_closed());
        let mut area = 0.0;
        for t in &tris {
            let n = (t[1] - t[0]).cross(t[2] - t[0]);
            let centroid = (t[0] + t[1] + t[2]) / 3.0;
            assert!(n.dot(centroid - b.center()) > 0.0, "{t:?}");
            area += 0.5 * n.length();
        }
        let e = b.extent();
        let want = 2.0 * (e.x * e.y + e.y * e.z + e.z * e.x);
        assert!((area - want).abs() < 1e-5 * want, "{area} vs {want}");
    }

    #[test]
    fn clip_handles_zero_and_negative_zero_directions() {
        let b = Aabb::new(Vec3::ZERO, Vec3::ONE);
        let r = Ray::new(Vec3::new(0.5, 0.5, -1.0), Vec3::new(0.0, -0.0, 1.0));
        let (t0, t1) = b.clip(&r, 0.0, f32::INFINITY).expect("hits");
        assert!((t0 - 1.0).abs() < 1e-6 && (t1 - 2.0).abs() < 1e-5);
        let miss = Ray::new(Vec3::new(1.5, 0.5, -1.0), Vec3::new(-0.0, 0.0, 1.0));
        assert!(b.clip(&miss, 0.0, f32::INFINITY).is_none());
        // A ray lying in a face plane is inside (closed box).
        let face = Ray::new(Vec3::new(1.0, 0.5, -1.0), Vec3::new(0.0, 0.0, 1.0));
        assert!(b.clip(&face, 0.0, f32::INFINITY).is_some());
    }
}
