use glam::{DVec2, Vec3, Vec4, Vec4Swizzles};

use std::sync::Arc;

use crate::{Aabb, Cutouts, Ray};

/// A triangle soup stored for intersection: three vertex positions per
/// triangle, in the order the scene gave them. Primitive ids used everywhere
/// in the project are indices into this list.
#[derive(Clone, Debug, Default)]
pub struct Triangles {
    verts: Vec<[Vec3; 3]>,
    /// The holes of masked triangles; `None` when no triangle has a mask,
    /// so that a scene without any pays one branch per hit.
    cutouts: Option<Arc<Cutouts>>,
}

impl Triangles {
    pub fn new(verts: Vec<[Vec3; 3]>) -> Self {
        Triangles {
            verts,
            cutouts: None,
        }
    }

    /// These triangles with the holes of `cutouts` (made for as many
    /// triangles; otherwise, or when it masks none, without holes).
    pub fn with_cutouts(mut self, cutouts: Cutouts) -> Self {
        let fits = cutouts.len() == self.verts.len() && cutouts.masked() > 0;
        self.cutouts = fits.then(|| Arc::new(cutouts));
        self
    }

    /// The holes, if any triangle has a mask.
    #[inline(always)]
    pub fn cutouts(&self) -> Option<&Cutouts> {
        self.cutouts.as_deref()
    }

    /// [`Self::cutouts`], shared, for a structure that keeps packed copies
    /// of the triangles instead of these.
    pub fn shared_cutouts(&self) -> Option<Arc<Cutouts>> {
        self.cutouts.clone()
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

    /// Unit geometric normal, `None` for a triangle without area (see
    /// [`unit_direction`]).
    pub fn unit_normal(&self, prim: u32) -> Option<Vec3> {
        unit_direction(self.geometric_normal(prim))
    }

    /// Unnormalised geometric normal `(v1 - v0) x (v2 - v0)`.
    pub fn geometric_normal(&self, prim: u32) -> Vec3 {
        let [a, b, c] = *self.get(prim);
        (b - a).cross(c - a)
    }
}

/// `v` scaled to unit length, or `None` when it is zero or not finite.
/// Brought near 1 first by the power of two of its largest component: the
/// squared length of a small triangle's cross product underflows f32
/// (edges under about 1e-11 units), and a plain normalisation would give
/// no normal at all. A power of two scales exactly, so wherever the plain
/// one works this gives its result bit for bit.
pub fn unit_direction(v: Vec3) -> Option<Vec3> {
    // The plain path where the squared length is a normal f32: the scaled
    // one below gives the same bits there, and this runs once per hit.
    let l2 = v.length_squared();
    if l2 >= f32::MIN_POSITIVE && l2.is_finite() {
        return Some(v / l2.sqrt());
    }
    let m = v.abs().max_element();
    if !(m > 0.0 && v.is_finite()) {
        return None;
    }
    // 2^(127 - E) for m's biased exponent E, kept a normal f32 (E = 0 is
    // a subnormal m, E = 254 the largest binade).
    let exponent = (m.to_bits() >> 23) & 0xff;
    let scale = f32::from_bits(254u32.saturating_sub(exponent).clamp(1, 254) << 23);
    let u = v * scale;
    Some(u / u.length())
}

/// A hit on one triangle: ray parameter and barycentric weights of
/// vertices 1 and 2 (vertex 0 has `1 - u - v`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TriHit {
    pub t: f32,
    pub u: f32,
    pub v: f32,
}

/// Which side of a triangle a ray crosses it from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Side {
    /// Against the triangle's winding normal `(v1 - v0) x (v2 - v0)`: into
    /// a closed surface whose triangles face out.
    Front,
    /// Along the winding normal: out of such a surface.
    Back,
}

/// A ray's crossing of one triangle: its ray parameter and the side it
/// crosses from. Along a segment, the crossings of a closed, consistently
/// oriented surface counted +1 from the front and -1 from the back sum to
/// the change of the surface's winding number between the ends.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Crossing {
    pub t: f32,
    pub side: Side,
}

/// A triangle laid out for [`WatertightRay::intersect_packed`]: lane i of
/// `axis[k]` is coordinate k of vertex i (lane 3 is zero), so that one SIMD
/// operation handles a coordinate of all three vertices, and the ray picks
/// its axes by indexing memory rather than registers.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PackedTriangle {
    axis: [Vec4; 3],
}

impl PackedTriangle {
    pub fn new(tri: &[Vec3; 3]) -> Self {
        let [a, b, c] = *tri;
        PackedTriangle {
            axis: [0, 1, 2].map(|k| Vec4::new(a[k], b[k], c[k], 0.0)),
        }
    }
}

impl Triangles {
    /// Every triangle in the layout of the vectorised test, in id order.
    pub fn packed(&self) -> Vec<PackedTriangle> {
        self.verts.iter().map(PackedTriangle::new).collect()
    }
}

/// A ray prepared for the watertight test of Woop, Benthin and Wald,
/// "Watertight Ray/Triangle Intersection", JCGT 2(1), 2013.
///
/// The vertices are sheared into a frame where the ray runs along +z from the
/// origin; the 2D edge functions there decide the hit. Two choices go beyond
/// the paper:
/// - the edge functions are first evaluated in f32, as in the paper: rounding
///   is monotone, so a nonzero f32 value has the sign of the exact one, and
///   two nonzero values of opposite signs prove a miss. Only when no such
///   proof exists (a candidate hit, or a zero or NaN value) are they
///   recomputed in f64, where the products of the f32 sheared coordinates
///   are exact, so their signs are exact and a shared edge gives exactly
///   opposite values in its two triangles; t and the barycentrics always
///   come from the f64 values;
/// - an edge function that is exactly zero (the ray passes through an edge or
///   a vertex) is resolved by a half-open rule: the point counts as inside iff
///   moving it by a fixed infinitesimal offset moves it inside. So a ray
///   that crosses a closed mesh through a shared edge or vertex hits
///   exactly one of the triangles around it (one that only grazes a fold
///   of the surface hits both sides of the fold or neither, which cancel),
///   keeping images free of pinholes and the signed crossings of LMM's
///   inside test exact.
///
/// The per-ray constants are stored splatted over the four lanes, and the
/// axes as a three-valued type: the test runs some ten times per ray, and
/// each run would otherwise splat them again and bounds-check the axes.
#[derive(Clone, Copy, Debug)]
pub struct WatertightRay {
    /// `(kx, ky, kz)`: kz is the dominant axis of the direction, and kx, ky
    /// are swapped when it points down kz so that projected windings are
    /// kept.
    k: [Dim; 3],
    /// The origin's coordinates on `k`.
    org_k: [Vec4; 3],
    sx: Vec4,
    sy: Vec4,
    sz: Vec4,
}

/// A coordinate axis, as an index the compiler knows to be below three.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
enum Dim {
    X = 0,
    Y = 1,
    Z = 2,
}

impl Dim {
    const ALL: [Dim; 3] = [Dim::X, Dim::Y, Dim::Z];
}

/// The three vertices in the ray's sheared frame, lane i vertex i: f32 2D
/// positions `x`, `y` and the f32 depths `z = sz * v[kz]` (not yet divided
/// out). Whole vectors, not a struct per vertex: the caller holds them in
/// registers, and per-lane stores reloaded as wider loads stalled the call
/// (store forwarding fails), a third of `exact_hit`'s time.
#[derive(Clone, Copy, Debug)]
struct Sheared {
    x: Vec4,
    y: Vec4,
    z: Vec4,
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
        let org = ray.origin;
        WatertightRay {
            k: [Dim::ALL[kx], Dim::ALL[ky], Dim::ALL[kz]],
            org_k: [org[kx], org[ky], org[kz]].map(Vec4::splat),
            sx: Vec4::splat(d[kx] / dz),
            sy: Vec4::splat(d[ky] / dz),
            // A non-finite ray hits nothing (`exact` tests sz): with an
            // infinite direction 1 / dz is 0 and every hit would be at
            // t = 0, which the accelerators, refusing such rays before
            // any test, would not find.
            sz: Vec4::splat(if d.is_finite() && org.is_finite() {
                1.0 / dz
            } else {
                f32::NAN
            }),
        }
    }

    /// The hit with `t_min < t < t_max`, if any. A ray with zero direction
    /// never hits.
    #[inline]
    pub fn intersect(&self, tri: &[Vec3; 3], t_min: f32, t_max: f32) -> Option<TriHit> {
        self.intersect_packed(&PackedTriangle::new(tri), t_min, t_max)
    }

    /// [`Self::intersect`] on a triangle already in the packed layout: what
    /// the accelerators call, with each triangle packed once.
    #[inline(always)]
    pub fn intersect_packed(&self, tri: &PackedTriangle, t_min: f32, t_max: f32) -> Option<TriHit> {
        self.exact::<false>(tri, t_min, t_max)
            .map(ExactHit::tri_hit)
    }

    /// Whether [`Self::intersect_packed`] finds a hit (shadow rays). It
    /// first tries to prove in f32 that t is out of range, which spares
    /// the exact test for the triangles a shadow ray meets behind its
    /// origin; for a nearest-hit query, whose candidates are mostly real
    /// hits, the attempt costs more than it saves.
    #[inline(always)]
    pub fn hits_packed(&self, tri: &PackedTriangle, t_min: f32, t_max: f32) -> bool {
        self.exact::<true>(tri, t_min, t_max).is_some()
    }

    /// Whether the ray is stopped by `tri`, triangle `prim` of triangles
    /// with the holes `cut`: [`Self::hits_packed`], and for a masked
    /// triangle the full test too, whose barycentrics find the mask's
    /// texel. Unmasked triangles pay one branch per hit, not per test.
    #[inline(always)]
    pub fn blocks(
        &self,
        tri: &PackedTriangle,
        prim: u32,
        cut: Option<&Cutouts>,
        t_min: f32,
        t_max: f32,
    ) -> bool {
        if !self.hits_packed(tri, t_min, t_max) {
            return false;
        }
        match cut {
            Some(c) if c.is_masked(prim) => self
                .intersect_packed(tri, t_min, t_max)
                .is_some_and(|h| c.keeps(prim, h.u, h.v)),
            _ => true,
        }
    }

    /// [`Self::intersect_packed`]'s decision with the side the ray comes
    /// from instead of the barycentrics: the sign of the same exact edge
    /// functions that decided the hit, so the side is as watertight as the
    /// hit (a crossing through a shared edge is counted once, from the one
    /// triangle that owns it).
    #[inline(always)]
    pub fn crossing_packed(
        &self,
        tri: &PackedTriangle,
        t_min: f32,
        t_max: f32,
    ) -> Option<Crossing> {
        self.exact::<false>(tri, t_min, t_max)
            .map(ExactHit::crossing)
    }

    /// [`Self::crossing_packed`] on an unpacked triangle.
    #[inline]
    pub fn crossing(&self, tri: &[Vec3; 3], t_min: f32, t_max: f32) -> Option<Crossing> {
        self.crossing_packed(&PackedTriangle::new(tri), t_min, t_max)
    }

    #[inline(always)]
    fn exact<const QUICK_T: bool>(
        &self,
        tri: &PackedTriangle,
        t_min: f32,
        t_max: f32,
    ) -> Option<ExactHit> {
        if !self.sz.x.is_finite() {
            return None;
        }
        let [kx, ky, kz] = self.k;
        let ax = tri.axis[kx as usize] - self.org_k[0];
        let ay = tri.axis[ky as usize] - self.org_k[1];
        let az = tri.axis[kz as usize] - self.org_k[2];
        let px = ax - self.sx * az;
        let py = ay - self.sy * az;
        // Lane i: the edge function of the edge opposite vertex i, from
        // vertices i + 1 and i + 2: (u, v, w, 0).
        let (p1, p2) = (px.zxyw() * py.yzxw(), py.zxyw() * px.yzxw());
        let e = p1 - p2;
        let neg = e.cmplt(Vec4::ZERO).bitmask() & 0b111;
        let pos = e.cmpgt(Vec4::ZERO).bitmask() & 0b111;
        if neg != 0 && pos != 0 {
            return None;
        }
        let z = self.sz * az;
        if QUICK_T
            && neg | pos == 0b111
            && t_surely_outside(e, p1.abs() + p2.abs(), z, t_min, t_max)
        {
            return None;
        }
        // The caller divides out the barycentrics (`ExactHit::tri_hit`),
        // inlined, so that one that only asks whether there is a hit, or
        // for the side, does not pay for them.
        exact_hit(&Sheared { x: px, y: py, z }, t_min, t_max)
    }
}

/// Whether the t of [`exact_hit`] certainly falls outside `(t_min, t_max)`,
/// decided in f32 for a triangle whose f32 edge functions `e` (lanes 0 to
/// 2) are all nonzero, so of one sign. `mag` is the sum of the magnitudes
/// of the two products in each edge function, which bounds its rounding
/// error; `z` holds the vertex depths.
///
/// With weights `|e_i|`, t lies below `t_min` iff `M = sum |e_i| (z_i -
/// t_min)` is negative. The f32 value of M is off from the exact one by
/// less than 2^-22 of the magnitudes summed in `err` (rounding of the edge
/// functions, the products and the sums); taking 2^-20 of them also covers
/// the f64 rounding of `exact_hit`'s t, so a true answer is certain and the
/// exact test is skipped, and a false one proves nothing. Likewise above
/// `t_max`. A shadow ray meets about two such triangles behind its origin
/// (the surface it leaves and the far side of the same object).
#[inline(always)]
fn t_surely_outside(e: Vec4, mag: Vec4, z: Vec4, t_min: f32, t_max: f32) -> bool {
    const REL: f32 = 1.0 / 1_048_576.0;
    let w = e.abs();
    let weight = w + mag;
    let sum3 = |v: Vec4| v.x + v.y + v.z;
    let bound = |t: f32| {
        let zt = z - Vec4::splat(t);
        let m = sum3(w * zt);
        let err = (sum3(weight * zt.abs()) + t.abs() * sum3(w)) * REL + f32::MIN_POSITIVE;
        (m, err)
    };
    let (below, err_below) = bound(t_min);
    if below + err_below < 0.0 {
        return true;
    }
    if t_max == f32::INFINITY {
        return false;
    }
    let (above, err_above) = bound(t_max);
    above - err_above > 0.0
}

/// A hit from [`exact_hit`]: t, and the edge functions of vertices 1 and 2
/// with their sum `det`, for the barycentrics.
#[derive(Clone, Copy, Debug)]
struct ExactHit {
    t: f32,
    v: f64,
    w: f64,
    det: f64,
}

impl ExactHit {
    #[inline(always)]
    fn tri_hit(self) -> TriHit {
        TriHit {
            t: self.t,
            u: (self.v / self.det) as f32,
            v: (self.w / self.det) as f32,
        }
    }

    /// The sheared frame keeps the winding of the projected triangle (the
    /// swap in [`WatertightRay::new`]), so the edge functions' common sign
    /// is the side: positive where the ray runs against the winding
    /// normal.
    #[inline(always)]
    fn crossing(self) -> Crossing {
        Crossing {
            t: self.t,
            side: if self.det > 0.0 {
                Side::Front
            } else {
                Side::Back
            },
        }
    }
}

/// The decision and the hit from f64 edge functions, exact for the f32
/// sheared coordinates.
// Out of line: it runs only on a candidate hit, and inlined it would
// crowd the grids' loops.
#[inline(never)]
fn exact_hit(s: &Sheared, t_min: f32, t_max: f32) -> Option<ExactHit> {
    let vertex = |i: usize| DVec2::new(f64::from(s.x[i]), f64::from(s.y[i]));
    let (pa, pb, pc) = (vertex(0), vertex(1), vertex(2));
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
    let z = |i: usize| f64::from(s.z[i]);
    let t = ((u * z(0) + v * z(1) + w * z(2)) / det) as f32;
    if !(t > t_min && t < t_max) {
        return None;
    }
    Some(ExactHit { t, v, w, det })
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

    /// A ray with an infinite or NaN direction or origin hits nothing, as
    /// every accelerator answers it (an infinite direction gave brute force
    /// a hit at t = 0).
    #[test]
    fn non_finite_rays_hit_nothing() {
        let tri = [
            Vec3::new(0.0, 1.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
            Vec3::new(0.0, 1.0, 1.0),
        ];
        let o = Vec3::new(0.25, 0.0, 0.25);
        for (o, d) in [
            (o, Vec3::new(0.0, f32::INFINITY, 0.0)),
            (o, Vec3::new(0.0, f32::NAN, 0.0)),
            (Vec3::new(0.25, f32::NEG_INFINITY, 0.25), Vec3::Y),
            (Vec3::new(f32::NAN, 0.0, 0.25), Vec3::Y),
        ] {
            let w = WatertightRay::new(&Ray::new(o, d));
            assert_eq!(w.intersect(&tri, -1.0, 1.0), None, "{o} {d}");
            assert_eq!(
                w.crossing(&tri, f32::NEG_INFINITY, f32::INFINITY),
                None,
                "{o} {d}"
            );
        }
        // The finite ray along the same line does hit.
        let w = WatertightRay::new(&Ray::new(o, Vec3::Y));
        assert!(w.intersect(&tri, 0.0, 2.0).is_some());
    }

    #[test]
    fn unit_direction_survives_tiny_vectors_and_refuses_no_direction() {
        for v in [Vec3::new(3e-25, -4e-25, 0.0), Vec3::new(3e30, -4e30, 0.0)] {
            let u = unit_direction(v).expect("a direction");
            assert!((u - Vec3::new(0.6, -0.8, 0.0)).length() < 1e-6, "{u}");
        }
        for v in [
            Vec3::ZERO,
            Vec3::new(f32::NAN, 1.0, 0.0),
            Vec3::splat(f32::INFINITY),
        ] {
            assert_eq!(unit_direction(v), None, "{v}");
        }
        // Where a plain normalisation works, the same bits.
        for v in [
            Vec3::new(0.3, -7.0, 2.5),
            Vec3::new(1e-9, 3e-9, -2e-9),
            Vec3::splat(1e15),
        ] {
            assert_eq!(unit_direction(v), Some(v / v.length()), "{v}");
        }
        assert_eq!(unit_direction(Vec3::new(1e-44, 0.0, 0.0)), Some(Vec3::X));
        // The scaled path (squared length below f32's normal range) gives
        // the plain path's bits for the same vector scaled by a power of two.
        for v in [
            Vec3::new(0.3, -7.0, 2.5),
            Vec3::new(1.0, 1.0, 1.0),
            Vec3::new(-3.0, 0.1, 9.0),
        ] {
            for k in [-70, -90, -120] {
                assert_eq!(
                    unit_direction(v * 2f32.powi(k)),
                    unit_direction(v),
                    "{v} at 2^{k}"
                );
            }
        }
    }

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

    /// The test as it was before the f32 fast path: every edge function in
    /// f64, with the same tie rule. The fast path must never change a result.
    fn reference(ray: &Ray, tri: &[Vec3; 3], t_min: f32, t_max: f32) -> Option<TriHit> {
        let d = ray.dir;
        let m = d.abs();
        let kz = if m.x >= m.y && m.x >= m.z {
            0
        } else if m.y >= m.z {
            1
        } else {
            2
        };
        let (mut kx, mut ky) = ((kz + 1) % 3, (kz + 2) % 3);
        if d[kz] < 0.0 {
            std::mem::swap(&mut kx, &mut ky);
        }
        let (sx, sy, sz) = (d[kx] / d[kz], d[ky] / d[kz], 1.0 / d[kz]);
        if !sz.is_finite() {
            return None;
        }
        let rel = tri.map(|v| v - ray.origin);
        let p = rel.map(|a| DVec2::new((a[kx] - sx * a[kz]) as f64, (a[ky] - sy * a[kz]) as f64));
        let z = rel.map(|a| (sz * a[kz]) as f64);
        let e = [
            p[2].x * p[1].y - p[2].y * p[1].x,
            p[0].x * p[2].y - p[0].y * p[2].x,
            p[1].x * p[0].y - p[1].y * p[0].x,
        ];
        if e.iter().any(|&x| x < 0.0) && e.iter().any(|&x| x > 0.0) {
            return None;
        }
        let det = e[0] + e[1] + e[2];
        if det == 0.0 {
            return None;
        }
        for (k, (from, to)) in [(1, 2), (2, 0), (0, 1)].into_iter().enumerate() {
            if e[k] == 0.0 && !owns_edge(p[from], p[to], det) {
                return None;
            }
        }
        let t = ((e[0] * z[0] + e[1] * z[1] + e[2] * z[2]) / det) as f32;
        (t > t_min && t < t_max).then(|| TriHit {
            t,
            u: (e[1] / det) as f32,
            v: (e[2] / det) as f32,
        })
    }

    #[test]
    fn f32_edge_functions_give_the_f64_results() {
        use rand::{Rng, SeedableRng};
        let mut r = rand_pcg::Pcg64::seed_from_u64(7);
        let mut hits = 0;
        for i in 0..60_000 {
            // Coordinates on a coarse lattice far from the origin make f32
            // products round to equal values, and rays aimed at vertices and
            // edge points make exact zeros: both must take the exact path.
            let scale = [1.0, 1e-3, 1e4][i % 3];
            let offset = Vec3::splat([0.0, 1e3, -7e4][i % 3]);
            let mut q = || {
                let v = Vec3::new(
                    r.gen_range(-8..8) as f32,
                    r.gen_range(-8..8) as f32,
                    r.gen_range(-8..8) as f32,
                );
                offset + scale * v
            };
            let tri = [q(), q(), q()];
            let origin = q() + Vec3::splat(scale * 0.5 * (i % 2) as f32);
            let target = match i % 4 {
                0 => tri[i % 3],
                1 => 0.5 * (tri[0] + tri[1]),
                2 => (tri[0] + tri[1] + tri[2]) / 3.0,
                _ => q(),
            };
            let ray = Ray::new(origin, target - origin);
            let w = WatertightRay::new(&ray);
            let got = w.intersect(&tri, 0.0, f32::INFINITY);
            let want = reference(&ray, &tri, 0.0, f32::INFINITY);
            assert_eq!(got, want, "case {i}: tri {tri:?} ray {ray:?}");
            hits += usize::from(got.is_some());
        }
        // Both answers occur often enough for the comparison to mean something.
        assert!((5_000..55_000).contains(&hits), "{hits} hits");
    }

    /// The neighbouring f32 of a finite nonzero `t`, towards +inf when `up`.
    fn step(t: f32, up: bool) -> f32 {
        let b = t.to_bits();
        f32::from_bits(if (t > 0.0) == up { b + 1 } else { b - 1 })
    }

    #[test]
    fn shadow_test_range_proof_never_drops_or_adds_a_hit() {
        use rand::{Rng, SeedableRng};
        let mut r = rand_pcg::Pcg64::seed_from_u64(8);
        let (mut kept, mut dropped) = (0, 0);
        for i in 0..40_000 {
            let scale = [1.0, 1e-3, 1e3][i % 3];
            let offset = Vec3::splat([0.0, 40.0, -2e3][i % 3]);
            let q = |r: &mut rand_pcg::Pcg64| offset + scale * Vec3::new(r.gen(), r.gen(), r.gen());
            let tri = [q(&mut r), q(&mut r), q(&mut r)];
            // As for shadow rays: from a point just off the triangle (on
            // either side), or from anywhere, towards a random point.
            let (b1, b2): (f32, f32) = (r.gen_range(0.0..0.5), r.gen_range(0.0..0.5));
            let on = tri[0] + b1 * (tri[1] - tri[0]) + b2 * (tri[2] - tri[0]);
            let n = (tri[1] - tri[0]).cross(tri[2] - tri[0]).normalize_or_zero();
            let origin = match i % 3 {
                0 => on + n * scale * r.gen_range(-1e-5..1e-5),
                1 => on,
                _ => q(&mut r),
            };
            let ray = Ray::new(origin, q(&mut r) - origin);
            let w = WatertightRay::new(&ray);
            let packed = PackedTriangle::new(&tri);
            let mut ranges = vec![(0.0, 1.0), (0.0, f32::INFINITY), (-1.0, 0.0)];
            if let Some(h) = reference(&ray, &tri, f32::NEG_INFINITY, f32::INFINITY) {
                if h.t != 0.0 && h.t.is_finite() {
                    ranges.extend([
                        (step(h.t, false), f32::INFINITY),
                        (h.t, f32::INFINITY),
                        (f32::NEG_INFINITY, h.t),
                        (f32::NEG_INFINITY, step(h.t, true)),
                    ]);
                }
            }
            for (t0, t1) in ranges {
                let want = reference(&ray, &tri, t0, t1).is_some();
                let got = w.hits_packed(&packed, t0, t1);
                assert_eq!(got, want, "case {i} ({t0}, {t1}): tri {tri:?} ray {ray:?}");
                if want {
                    kept += 1;
                } else {
                    dropped += 1;
                }
            }
        }
        assert!(
            kept > 20_000 && dropped > 20_000,
            "{kept} kept, {dropped} dropped"
        );
    }

    /// The side is the sign of the winding normal against the direction,
    /// wherever that sign is clear in f64, for rays along every axis in
    /// both senses (the sheared frame's axes and its swap); the hit and t
    /// are `intersect`'s.
    #[test]
    fn crossing_side_is_the_winding_normal_against_the_ray() {
        use rand::{Rng, SeedableRng};
        let mut r = rand_pcg::Pcg64::seed_from_u64(9);
        let (mut front, mut back) = (0, 0);
        for i in 0..20_000 {
            let q = |r: &mut rand_pcg::Pcg64| Vec3::new(r.gen(), r.gen(), r.gen()) * 2.0 - 1.0;
            let tri = [q(&mut r), q(&mut r), q(&mut r)];
            let mut dir = q(&mut r);
            // A dominant axis in either sense picks each sheared frame.
            dir[i % 3] += if i % 2 == 0 { 4.0 } else { -4.0 };
            let ray = Ray::new(-dir, dir);
            let w = WatertightRay::new(&ray);
            let got = w.crossing(&tri, 0.0, f32::INFINITY);
            let hit = w.intersect(&tri, 0.0, f32::INFINITY);
            assert_eq!(got.map(|c| c.t), hit.map(|h| h.t), "case {i}");
            let Some(c) = got else { continue };
            let [a, b, cc] = tri.map(|v| v.as_dvec3());
            let facing = (b - a).cross(cc - a).dot(dir.as_dvec3());
            if facing.abs() < 1e-9 {
                continue;
            }
            let want = if facing < 0.0 {
                Side::Front
            } else {
                Side::Back
            };
            assert_eq!(c.side, want, "case {i}: tri {tri:?} dir {dir}");
            front += usize::from(c.side == Side::Front);
            back += usize::from(c.side == Side::Back);
        }
        assert!(front > 1000 && back > 1000, "{front} front, {back} back");
    }

    /// Through a shared edge, the one triangle that reports the crossing
    /// gives the same side as its neighbour would: the two are oriented
    /// alike, so a segment's signed count does not depend on which owns it.
    #[test]
    fn crossing_through_a_shared_edge_counts_once_with_its_side() {
        let tris = quad();
        for dir in [
            Vec3::Z,
            -Vec3::Z,
            Vec3::new(0.3, -0.2, 1.0),
            Vec3::new(-0.3, 0.2, -1.0),
        ] {
            for i in 1..10 {
                let s = i as f32 / 10.0;
                let ray = Ray::new(Vec3::new(s, s, 0.0) - 2.0 * dir, dir);
                let w = WatertightRay::new(&ray);
                let sides: Vec<Side> = tris
                    .iter()
                    .filter_map(|t| w.crossing(t, 0.0, f32::INFINITY))
                    .map(|c| c.side)
                    .collect();
                let want = if dir.z < 0.0 { Side::Front } else { Side::Back };
                assert_eq!(sides, [want], "s={s} dir={dir:?}");
            }
        }
    }

    /// A closed octahedron and a cube cut into quads: a whole line through
    /// it (through vertices, along edges' planes, grazing its folds at a
    /// vertex or an edge) has signed crossings summing to 0, and a
    /// segment from outside to the centre sums to +1 (one front crossing
    /// net), whichever triangles own the edges and vertices it passes.
    #[test]
    fn signed_crossings_of_closed_meshes_sum_to_the_winding_change() {
        let p = [Vec3::X, -Vec3::X, Vec3::Y, -Vec3::Y, Vec3::Z, -Vec3::Z];
        let mut octahedron = Vec::new();
        for &x in &p[..2] {
            for &y in &p[2..4] {
                for &z in &p[4..] {
                    let t = [x, y, z];
                    let n = (t[1] - t[0]).cross(t[2] - t[0]);
                    octahedron.push(if n.dot(x + y + z) > 0.0 { t } else { [x, z, y] });
                }
            }
        }
        let cube = crate::Aabb::new(Vec3::splat(-1.0), Vec3::ONE)
            .surface_triangles()
            .to_vec();
        let sum = |tris: &[[Vec3; 3]], from: Vec3, to: Vec3, t_max: f32| -> i32 {
            let w = WatertightRay::new(&Ray::new(from, to - from));
            tris.iter()
                .filter_map(|t| w.crossing(t, f32::NEG_INFINITY, t_max))
                .map(|c| if c.side == Side::Front { 1 } else { -1 })
                .sum()
        };
        let mut targets: Vec<Vec3> = Vec::new();
        for tris in [&octahedron, &cube] {
            for t in tris.iter() {
                targets.extend(t);
                targets.extend([
                    0.5 * (t[0] + t[1]),
                    0.5 * (t[1] + t[2]),
                    (t[0] + t[1] + t[2]) / 3.0,
                ]);
            }
        }
        let (mut lines, mut entries) = (0, 0);
        for (tris, name) in [(&octahedron, "octahedron"), (&cube, "cube")] {
            for &target in &targets {
                for from in [
                    Vec3::new(3.0, 0.0, 0.0),
                    Vec3::new(0.0, 3.0, 0.0),
                    Vec3::new(2.0, 2.0, 0.0),
                    Vec3::new(3.0, 2.0, 1.0),
                    Vec3::new(-2.5, 1.5, 3.0),
                    target + Vec3::new(1.0, 0.0, 0.0),
                    target + Vec3::new(1.0, 1.0, 0.0),
                ] {
                    if from == target {
                        continue;
                    }
                    assert_eq!(
                        sum(tris, from, target, f32::INFINITY),
                        0,
                        "{name}: line {from} -> {target}"
                    );
                    lines += 1;
                }
            }
            for from in [
                Vec3::new(3.0, 0.0, 0.0),
                Vec3::new(2.0, 2.0, 2.0),
                Vec3::new(-3.0, 1.0, 0.5),
            ] {
                assert_eq!(
                    sum(tris, from, Vec3::ZERO, 1.0),
                    1,
                    "{name}: {from} -> centre"
                );
                entries += 1;
            }
        }
        assert!(lines > 1000 && entries == 6, "{lines} lines");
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
