use glam::{DVec2, Vec3};

use crate::{Aabb, Ray};

/// A triangle soup stored for intersection: three vertex positions per
/// triangle, in the order the scene gave them. Primitive ids used everywhere
/// in the project are indices into this list.
#[derive(Clone, Debug, Default)]
pub struct Triangles {
    verts: Vec<[Vec3; 3]>,
}

impl Triangles {
    pub fn new(verts: Vec<[Vec3; 3]>) -> Self {
        Triangles { verts }
    }

    pub fn len(&self) -> usize {
        self.verts.len()
    }

    pub fn is_empty(&self) -> bool {
        self.verts.is_empty()
    }

    pub fn get(&self, prim: u32) -> &[Vec3; 3] {
        &self.verts[prim as usize]
    }

    pub fn as_slice(&self) -> &[[Vec3; 3]] {
        &self.verts
    }

    pub fn bounds(&self) -> Aabb {
        Aabb::from_points(self.verts.iter().flatten().copied())
    }

    pub fn prim_bounds(&self, prim: u32) -> Aabb {
        Aabb::from_points(self.get(prim).iter().copied())
    }

    /// Unnormalised geometric normal `(v1 - v0) x (v2 - v0)`.
    pub fn geometric_normal(&self, prim: u32) -> Vec3 {
        let [a, b, c] = *self.get(prim);
        (b - a).cross(c - a)
    }
}

/// A hit on one triangle: ray parameter and barycentric weights of
/// vertices 1 and 2 (vertex 0 has `1 - u - v`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TriHit {
    pub t: f32,
    pub u: f32,
    pub v: f32,
}

/// A ray prepared for the watertight test of Woop, Benthin and Wald,
/// "Watertight Ray/Triangle Intersection", JCGT 2(1), 2013.
///
/// The vertices are sheared into a frame where the ray runs along +z from the
/// origin; the 2D edge functions there decide the hit. Two choices go beyond
/// the paper:
/// - the edge functions are always evaluated in f64, where the products of
///   the f32 sheared coordinates are exact, so their signs are exact and a
///   shared edge gives exactly opposite values in its two triangles;
/// - an edge function that is exactly zero (the ray passes through an edge or
///   a vertex) is resolved by a half-open rule: the point counts as inside iff
///   moving it by a fixed infinitesimal offset moves it inside. So a ray
///   through a shared edge or vertex of a closed mesh hits exactly one of the
///   triangles around it, which keeps images free of pinholes and keeps
///   crossing parity right for LMM's inside test.
#[derive(Clone, Copy, Debug)]
pub struct WatertightRay {
    org: Vec3,
    kx: usize,
    ky: usize,
    kz: usize,
    sx: f32,
    sy: f32,
    sz: f32,
}

impl WatertightRay {
    pub fn new(ray: &Ray) -> Self {
        let d = ray.dir;
        let a = d.abs();
        let kz = if a.x >= a.y && a.x >= a.z {
            0
        } else if a.y >= a.z {
            1
        } else {
            2
        };
        let mut kx = (kz + 1) % 3;
        let mut ky = (kx + 1) % 3;
        // Swapping keeps the winding of the projected triangles.
        if d[kz] < 0.0 {
            std::mem::swap(&mut kx, &mut ky);
        }
        let dz = d[kz];
        WatertightRay {
            org: ray.origin,
            kx,
            ky,
            kz,
            sx: d[kx] / dz,
            sy: d[ky] / dz,
            sz: 1.0 / dz,
        }
    }

    /// The hit with `t_min < t < t_max`, if any. A ray with zero direction
    /// never hits.
    #[inline]
    pub fn intersect(&self, tri: &[Vec3; 3], t_min: f32, t_max: f32) -> Option<TriHit> {
        if !self.sz.is_finite() {
            return None;
        }
        let a = tri[0] - self.org;
        let b = tri[1] - self.org;
        let c = tri[2] - self.org;
        let (kx, ky, kz) = (self.kx, self.ky, self.kz);
        let pa = DVec2::new(
            (a[kx] - self.sx * a[kz]) as f64,
            (a[ky] - self.sy * a[kz]) as f64,
        );
        let pb = DVec2::new(
            (b[kx] - self.sx * b[kz]) as f64,
            (b[ky] - self.sy * b[kz]) as f64,
        );
        let pc = DVec2::new(
            (c[kx] - self.sx * c[kz]) as f64,
            (c[ky] - self.sy * c[kz]) as f64,
        );
        let u = pc.x * pb.y - pc.y * pb.x;
        let v = pa.x * pc.y - pa.y * pc.x;
        let w = pb.x * pa.y - pb.y * pa.x;
        if (u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0) {
            return None;
        }
        let det = u + v + w;
        if det == 0.0 {
            return None;
        }
        // Edge order: u belongs to b->c, v to c->a, w to a->b.
        if (u == 0.0 && !owns_edge(pb, pc, det))
            || (v == 0.0 && !owns_edge(pc, pa, det))
            || (w == 0.0 && !owns_edge(pa, pb, det))
        {
            return None;
        }
        let az = (self.sz * a[kz]) as f64;
        let bz = (self.sz * b[kz]) as f64;
        let cz = (self.sz * c[kz]) as f64;
        let t = ((u * az + v * bz + w * cz) / det) as f32;
        if !(t > t_min && t < t_max) {
            return None;
        }
        Some(TriHit {
            t,
            u: (v / det) as f32,
            v: (w / det) as f32,
        })
    }
}

/// Half-open rule for a point lying exactly on the edge `p -> q` (winding
/// order). With `det > 0` the interior lies to the right of `p -> q`; we
/// orient the edge so that it lies to the left, then include the point iff a
/// displacement by `(e, -e^2)`, e -> 0+, moves it inside. The rule gives
/// opposite answers for the two triangles sharing an edge, whatever their
/// winding, because for them the interior-on-the-left orientations are
/// opposite.
#[inline]
fn owns_edge(p: DVec2, q: DVec2, det: f64) -> bool {
    let d = if det > 0.0 { p - q } else { q - p };
    d.y < 0.0 || (d.y == 0.0 && d.x < 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quad() -> Vec<[Vec3; 3]> {
        // Unit square in z = 0 split along its diagonal.
        let p = [
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        ];
        vec![[p[0], p[1], p[2]], [p[0], p[2], p[3]]]
    }

    fn hits(ray: &Ray, tris: &[[Vec3; 3]]) -> usize {
        let w = WatertightRay::new(ray);
        tris.iter()
            .filter(|t| w.intersect(t, 0.0, f32::INFINITY).is_some())
            .count()
    }

    #[test]
    fn ray_through_shared_diagonal_hits_exactly_one() {
        let tris = quad();
        for i in 1..10 {
            let s = i as f32 / 10.0;
            for dir in [Vec3::Z, -Vec3::Z, Vec3::new(0.3, -0.2, 1.0)] {
                let target = Vec3::new(s, s, 0.0);
                let ray = Ray::new(target - 2.0 * dir, dir);
                assert_eq!(hits(&ray, &tris), 1, "s={s} dir={dir:?}");
            }
        }
    }

    #[test]
    fn ray_through_shared_vertex_hits_exactly_one() {
        let tris = quad();
        for dir in [Vec3::Z, -Vec3::Z, Vec3::new(0.1, 0.2, 1.0)] {
            for target in [Vec3::ZERO, Vec3::new(1.0, 1.0, 0.0)] {
                let ray = Ray::new(target - dir, dir);
                // Corner vertices of an open quad: at most one.
                assert!(hits(&ray, &tris) <= 1);
            }
        }
        // Centre vertex of a fan of four triangles covering a square.
        let c = Vec3::new(0.5, 0.5, 0.0);
        let ring = [
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        ];
        let fan: Vec<_> = (0..4).map(|i| [c, ring[i], ring[(i + 1) % 4]]).collect();
        for dir in [
            Vec3::Z,
            -Vec3::Z,
            Vec3::new(0.1, 0.2, 1.0),
            Vec3::new(-0.7, 0.0, 0.2),
        ] {
            let ray = Ray::new(c - dir, dir);
            assert_eq!(hits(&ray, &fan), 1, "dir={dir:?}");
        }
    }

    #[test]
    fn barycentrics_and_t() {
        let tri = [Vec3::ZERO, Vec3::X, Vec3::Y];
        let ray = Ray::new(Vec3::new(0.25, 0.5, 2.0), -Vec3::Z);
        let h = WatertightRay::new(&ray)
            .intersect(&tri, 0.0, 10.0)
            .expect("hit");
        assert!((h.t - 2.0).abs() < 1e-6);
        assert!((h.u - 0.25).abs() < 1e-6 && (h.v - 0.5).abs() < 1e-6);
        assert!(WatertightRay::new(&ray).intersect(&tri, 0.0, 1.5).is_none());
    }

    #[test]
    fn degenerate_triangle_and_zero_direction_never_hit() {
        let flat = [Vec3::ZERO, Vec3::X, Vec3::X * 2.0];
        let ray = Ray::new(Vec3::new(0.5, 0.0, 1.0), -Vec3::Z);
        assert!(WatertightRay::new(&ray)
            .intersect(&flat, 0.0, 10.0)
            .is_none());
        let zero = Ray::new(Vec3::ZERO, Vec3::ZERO);
        let tri = [Vec3::ZERO, Vec3::X, Vec3::Y];
        assert!(WatertightRay::new(&zero)
            .intersect(&tri, 0.0, 10.0)
            .is_none());
    }
}
