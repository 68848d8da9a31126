//! Triangulation of one polygon face (OBJ `f` records with more than three
//! corners).
//!
//! Triangles and convex quads are split directly; a concave quad is split
//! along the only diagonal that stays inside it (the one from its reflex
//! corner). Everything else goes through a constrained Delaunay
//! triangulation (spade) in the polygon's best-fit plane (Newell normal),
//! with the polygon's edges as constraints; a triangle of the CDT is kept
//! when the polygon winds around it (non-zero rule), so a concave polygon,
//! or one whose boundary visits a hole through a doubled "bridge" edge,
//! keeps its area and shape. Self-intersecting boundaries have their
//! crossing edges split at the crossing points (the new points are returned
//! as extra vertices) and are reported, never a panic.

use glam::{DVec2, DVec3, Vec3};
use spade::handles::{FaceHandle, FixedFaceHandle, FixedVertexHandle, InnerTag};
use spade::{CdtEdge, ConstrainedDelaunayTriangulation, HasPosition, Point2, Triangulation};

/// What happened to one polygon.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Outcome {
    /// Triangulated as given.
    Clean,
    /// Fewer than three distinct corners, or all corners on one line: no
    /// triangles.
    Degenerate,
    /// The boundary crosses itself; triangulated under the non-zero rule
    /// with the crossing points added as extra vertices.
    SelfIntersecting,
    /// The CDT refused the coordinates (too large or too small for its
    /// exact predicates); fan-triangulated instead.
    FanFallback,
}

/// Triangulates polygons, reusing its buffers between calls.
#[derive(Debug, Default)]
pub(crate) struct Triangulator {
    ring: Vec<u32>,
    flat: Vec<DVec2>,
    seen: Vec<bool>,
    stack: Vec<FixedFaceHandle<InnerTag>>,
}

/// The result of [`Triangulator::triangulate`]: triangles as indices into
/// the input corners, where an index `>= corners.len()` names
/// `extra[index - corners.len()]`, a point the triangulation added.
#[derive(Debug, Default)]
pub(crate) struct Triangles {
    pub tris: Vec<[u32; 3]>,
    pub extra: Vec<Vec3>,
}

impl Triangles {
    fn clear(&mut self) {
        self.tris.clear();
        self.extra.clear();
    }
}

/// A CDT vertex: its plane coordinates and the polygon corner it came
/// from (`NEW` for points created where two edges cross).
#[derive(Clone, Copy, Debug)]
struct PlaneVertex {
    pos: Point2<f64>,
    corner: u32,
}

const NEW: u32 = u32::MAX;

impl HasPosition for PlaneVertex {
    type Scalar = f64;
    fn position(&self) -> Point2<f64> {
        self.pos
    }
}

type Cdt = ConstrainedDelaunayTriangulation<PlaneVertex>;
type Face<'a> = FaceHandle<'a, InnerTag, PlaneVertex, (), CdtEdge<()>, ()>;

/// The polygon's plane: a point on it and an orthonormal frame with
/// `e1 x e2 = normal`, where `normal` follows the corners' winding.
struct Plane {
    origin: DVec3,
    e1: DVec3,
    e2: DVec3,
}

impl Plane {
    fn project(&self, p: Vec3) -> DVec2 {
        let d = p.as_dvec3() - self.origin;
        DVec2::new(d.dot(self.e1), d.dot(self.e2))
    }

    fn unproject(&self, q: DVec2) -> Vec3 {
        (self.origin + q.x * self.e1 + q.y * self.e2).as_vec3()
    }
}

impl Triangulator {
    /// Triangulates the polygon with the given corners, in order. Triangles
    /// keep the polygon's winding (they face the way its Newell normal
    /// does). Corners that repeat their predecessor are dropped.
    pub(crate) fn triangulate(&mut self, corners: &[Vec3], out: &mut Triangles) -> Outcome {
        out.clear();
        self.collect_ring(corners);
        let ring = &self.ring;
        if ring.len() < 3 {
            return Outcome::Degenerate;
        }
        let Some(plane) = best_fit_plane(corners, ring) else {
            return Outcome::Degenerate;
        };
        if ring.len() == 3 {
            out.tris.push([ring[0], ring[1], ring[2]]);
            return Outcome::Clean;
        }
        if ring.len() == 4 {
            if let Some(k) = quad_diagonal_start(corners, ring, &plane) {
                let r = |i: usize| ring[(k + i) % 4];
                out.tris.push([r(0), r(1), r(2)]);
                out.tris.push([r(0), r(2), r(3)]);
                return Outcome::Clean;
            }
        }
        self.triangulate_cdt(corners, &plane, out)
    }

    /// Corner indices with consecutive duplicates (including last == first)
    /// removed.
    fn collect_ring(&mut self, corners: &[Vec3]) {
        self.ring.clear();
        for (i, p) in corners.iter().enumerate() {
            if self.ring.last().is_some_and(|&j| corners[j as usize] == *p) {
                continue;
            }
            self.ring.push(i as u32);
        }
        while self.ring.len() > 1 {
            let (first, last) = (self.ring[0], self.ring[self.ring.len() - 1]);
            if corners[first as usize] != corners[last as usize] {
                break;
            }
            self.ring.pop();
        }
    }

    fn triangulate_cdt(&mut self, corners: &[Vec3], plane: &Plane, out: &mut Triangles) -> Outcome {
        self.flat.clear();
        self.flat.extend(
            self.ring
                .iter()
                .map(|&i| plane.project(corners[i as usize])),
        );
        let Some(built) = build_cdt(&self.ring, &self.flat) else {
            fan(&self.ring, out);
            return Outcome::FanFallback;
        };
        self.keep_wound_faces(&built, corners.len() as u32, plane, out);
        if out.tris.is_empty() {
            return Outcome::Degenerate;
        }
        if built.crossed {
            Outcome::SelfIntersecting
        } else {
            Outcome::Clean
        }
    }

    /// Groups the CDT's triangles into regions bounded by constraint edges,
    /// finds each region's winding number once, and emits the triangles of
    /// regions the polygon winds around (reversed where it winds
    /// clockwise). Regions reachable from the outside without crossing the
    /// boundary need no test: their winding number is zero.
    ///
    /// When the boundary is incomplete (a piece could not be made a
    /// constraint), a region may hold several winding numbers, so each
    /// triangle is tested at its own centroid instead.
    fn keep_wound_faces(
        &mut self,
        built: &Built,
        n_corners: u32,
        plane: &Plane,
        out: &mut Triangles,
    ) {
        let cdt = &built.cdt;
        self.seen.clear();
        self.seen.resize(cdt.num_all_faces(), false);
        let mut extra_of: Vec<(FixedVertexHandle, u32)> = Vec::new();
        for seed in cdt.inner_faces() {
            if self.seen[seed.fix().index()] {
                continue;
            }
            let members = if built.complete {
                let (members, touches_outside) = self.flood_region(cdt, seed);
                if touches_outside {
                    continue;
                }
                members
            } else {
                self.seen[seed.fix().index()] = true;
                vec![seed.fix()]
            };
            let w = winding_number(&self.flat, centroid(&seed));
            if w == 0 {
                continue;
            }
            for &f in &members {
                let face = cdt.face(f);
                let mut tri = face.vertices().map(|v| {
                    let corner = v.data().corner;
                    if corner != NEW {
                        return corner;
                    }
                    if let Some(&(_, id)) = extra_of.iter().find(|(h, _)| *h == v.fix()) {
                        return id;
                    }
                    let id = n_corners + out.extra.len() as u32;
                    let p = v.position();
                    out.extra.push(plane.unproject(DVec2::new(p.x, p.y)));
                    extra_of.push((v.fix(), id));
                    id
                });
                if w < 0 {
                    tri.swap(1, 2);
                }
                out.tris.push(tri);
            }
        }
    }

    /// Marks every face connected to `seed` without crossing a constraint
    /// edge; returns them and whether the region borders the outer face
    /// through a non-constraint (convex hull) edge.
    fn flood_region(
        &mut self,
        cdt: &Cdt,
        seed: Face<'_>,
    ) -> (Vec<FixedFaceHandle<InnerTag>>, bool) {
        let mut members = Vec::new();
        let mut touches_outside = false;
        self.stack.clear();
        self.stack.push(seed.fix());
        self.seen[seed.fix().index()] = true;
        while let Some(f) = self.stack.pop() {
            members.push(f);
            for edge in cdt.face(f).adjacent_edges() {
                if edge.is_constraint_edge() {
                    continue;
                }
                match edge.rev().face().as_inner() {
                    None => touches_outside = true,
                    Some(next) => {
                        let idx = next.fix().index();
                        if !self.seen[idx] {
                            self.seen[idx] = true;
                            self.stack.push(next.fix());
                        }
                    }
                }
            }
        }
        (members, touches_outside)
    }
}

/// The Newell normal's plane through the corners' centroid, or `None` when
/// the polygon has (numerically) no area.
fn best_fit_plane(corners: &[Vec3], ring: &[u32]) -> Option<Plane> {
    let pts = || ring.iter().map(|&i| corners[i as usize].as_dvec3());
    let origin = pts().sum::<DVec3>() / ring.len() as f64;
    let mut normal = DVec3::ZERO;
    let mut extent = 0.0f64;
    let mut prev = corners[ring[ring.len() - 1] as usize].as_dvec3() - origin;
    for p in pts() {
        let cur = p - origin;
        normal += prev.cross(cur);
        extent = extent.max(cur.length_squared());
        prev = cur;
    }
    let normal = if is_significant(normal, extent) {
        normal
    } else {
        // No net area: either collinear, or lobes of opposite winding that
        // cancel (a bow-tie). The corners' turn vectors, aligned to the
        // largest one, still find the plane of the latter.
        let turns = ring_turns(corners, ring);
        let largest = turns
            .iter()
            .copied()
            .max_by(|a, b| a.length_squared().total_cmp(&b.length_squared()))?;
        let aligned: DVec3 = turns
            .iter()
            .map(|&t| if t.dot(largest) < 0.0 { -t } else { t })
            .sum();
        if !is_significant(aligned, extent) {
            return None;
        }
        aligned
    };
    let normal = normal.normalize();
    let (e1, _) = normal.any_orthonormal_pair();
    let e2 = normal.cross(e1);
    Some(Plane { origin, e1, e2 })
}

/// Twice an area against the square of the polygon's size: below this the
/// corners are collinear up to rounding.
fn is_significant(area_vector: DVec3, extent_sq: f64) -> bool {
    let len = area_vector.length();
    len.is_finite() && len > 1e-10 * extent_sq
}

/// At each ring corner, the cross product of the incoming and outgoing edge.
fn ring_turns(corners: &[Vec3], ring: &[u32]) -> Vec<DVec3> {
    let p = |k: usize| corners[ring[k % ring.len()] as usize].as_dvec3();
    (0..ring.len())
        .map(|k| {
            let (a, b, c) = (p(k + ring.len() - 1), p(k), p(k + 1));
            (b - a).cross(c - b)
        })
        .collect()
}

/// For a quad (four ring corners): the corner from which the diagonal
/// splits it into two triangles inside it, or `None` when no single
/// diagonal works (the quad crosses itself or has two straight corners).
/// A convex quad splits from corner 0; a concave one from its reflex (or
/// straight) corner, the only diagonal inside it.
fn quad_diagonal_start(corners: &[Vec3], ring: &[u32], plane: &Plane) -> Option<usize> {
    let q: [DVec2; 4] = std::array::from_fn(|i| plane.project(corners[ring[i] as usize]));
    let turn = |k: usize| {
        let (a, b, c) = (q[(k + 3) % 4], q[k], q[(k + 1) % 4]);
        (b - a).perp_dot(c - b)
    };
    let turns: [f64; 4] = std::array::from_fn(turn);
    let not_left: Vec<usize> = (0..4).filter(|&k| turns[k] <= 0.0).collect();
    match not_left.as_slice() {
        [] => Some(0),
        [k] => Some(*k),
        _ => None,
    }
}

/// The CDT of the ring's plane points with its edges as constraints, and
/// how the boundary was handled.
struct Built {
    cdt: Cdt,
    /// Some edges crossed and were split at their crossing points.
    crossed: bool,
    /// Every boundary piece is a constraint edge. When rounding leaves a
    /// piece that still crosses a constraint, it is left out, and regions
    /// bounded by constraints no longer have one winding number each.
    complete: bool,
}

/// Rings with more corners than this are not searched for crossings
/// (quadratic in the corners); a crossing left in them makes the boundary
/// incomplete, which is handled, only slower.
const MAX_CROSSING_SEARCH: usize = 4096;

/// Builds the CDT of the ring's plane points with its edges as constraints,
/// or `None` when spade rejects a coordinate.
///
/// Crossing edges are split here, at crossing points computed in f64, and
/// only pieces that `can_add_constraint` accepts are added. Spade's own
/// `add_constraint_and_split` was used before; it panics on an internal
/// assertion for some nearly degenerate crossings (found by fuzzing,
/// tests/data/fuzz/spade-split-assertion.obj), and a panic aborts the
/// renderer.
fn build_cdt(ring: &[u32], flat: &[DVec2]) -> Option<Built> {
    let mut cdt = Cdt::new();
    let mut handles = Vec::with_capacity(ring.len());
    for (&corner, q) in ring.iter().zip(flat) {
        let v = PlaneVertex {
            pos: Point2::new(q.x, q.y),
            corner,
        };
        handles.push(cdt.insert(v).ok()?);
    }
    let splits = edge_crossings(flat);
    let crossed = splits.iter().any(|s| !s.is_empty());
    let mut complete = true;
    let mut chain = Vec::new();
    for (i, cuts) in splits.iter().enumerate() {
        chain.clear();
        chain.push(handles[i]);
        for &(_, q) in cuts {
            chain.push(vertex_at(&mut cdt, q)?);
        }
        chain.push(handles[(i + 1) % handles.len()]);
        for w in chain.windows(2) {
            let (a, b) = (w[0], w[1]);
            if a == b || cdt.exists_constraint(a, b) {
                continue;
            }
            if cdt.can_add_constraint(a, b) {
                cdt.add_constraint(a, b);
            } else {
                complete = false;
            }
        }
    }
    Some(Built {
        cdt,
        crossed: crossed || !complete,
        complete,
    })
}

/// The CDT vertex at `q`: an existing one there, or a new one (a point
/// where two edges cross).
fn vertex_at(cdt: &mut Cdt, q: DVec2) -> Option<FixedVertexHandle> {
    let pos = Point2::new(q.x, q.y);
    if let spade::PositionInTriangulation::OnVertex(v) = cdt.locate(pos) {
        return Some(v);
    }
    cdt.insert(PlaneVertex { pos, corner: NEW }).ok()
}

/// Per ring edge, the points where other edges cross it properly (both
/// edges strictly on both sides of each other), ordered along the edge,
/// with their parameter along it.
fn edge_crossings(flat: &[DVec2]) -> Vec<Vec<(f64, DVec2)>> {
    let n = flat.len();
    let mut cuts: Vec<Vec<(f64, DVec2)>> = vec![Vec::new(); n];
    if !(4..=MAX_CROSSING_SEARCH).contains(&n) {
        return cuts;
    }
    let edge = |i: usize| (flat[i], flat[(i + 1) % n]);
    for i in 0..n {
        let (a, b) = edge(i);
        for j in i + 2..n {
            if i == 0 && j == n - 1 {
                continue;
            }
            let (c, d) = edge(j);
            let (d1, d2) = ((b - a).perp_dot(c - a), (b - a).perp_dot(d - a));
            let (d3, d4) = ((d - c).perp_dot(a - c), (d - c).perp_dot(b - c));
            if !(d1 * d2 < 0.0 && d3 * d4 < 0.0) {
                continue;
            }
            let t = d3 / (d3 - d4);
            let u = d1 / (d1 - d2);
            let q = a + t * (b - a);
            if q.is_finite() {
                cuts[i].push((t, q));
                cuts[j].push((u, q));
            }
        }
    }
    for c in &mut cuts {
        c.sort_by(|x, y| x.0.total_cmp(&y.0));
    }
    cuts
}

fn centroid(face: &Face<'_>) -> DVec2 {
    let [a, b, c] = face.positions();
    DVec2::new(a.x + b.x + c.x, a.y + b.y + c.y) / 3.0
}

/// How many times the closed polyline winds counter-clockwise around `p`.
fn winding_number(poly: &[DVec2], p: DVec2) -> i32 {
    let mut w = 0;
    for i in 0..poly.len() {
        let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
        let side = (b - a).perp_dot(p - a);
        if a.y <= p.y {
            if b.y > p.y && side > 0.0 {
                w += 1;
            }
        } else if b.y <= p.y && side < 0.0 {
            w -= 1;
        }
    }
    w
}

fn fan(ring: &[u32], out: &mut Triangles) {
    for k in 1..ring.len() - 1 {
        out.tris.push([ring[0], ring[k], ring[k + 1]]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v2(x: f32, y: f32) -> Vec3 {
        Vec3::new(x, y, 0.0)
    }

    fn point(corners: &[Vec3], out: &Triangles, i: u32) -> Vec3 {
        let n = corners.len() as u32;
        if i < n {
            corners[i as usize]
        } else {
            out.extra[(i - n) as usize]
        }
    }

    /// Signed area (along +z) of the triangles.
    fn signed_area(corners: &[Vec3], out: &Triangles) -> f64 {
        out.tris
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| point(corners, out, i).as_dvec3());
                (b - a).cross(c - a).z * 0.5
            })
            .sum()
    }

    /// Shoelace area of the polygon in the xy plane, independent of the
    /// code under test.
    fn shoelace(poly: &[Vec3]) -> f64 {
        let n = poly.len();
        (0..n)
            .map(|i| {
                let (a, b) = (poly[i].as_dvec3(), poly[(i + 1) % n].as_dvec3());
                a.x * b.y - b.x * a.y
            })
            .sum::<f64>()
            * 0.5
    }

    /// Even-odd point-in-polygon test by ray casting, for checking that
    /// every triangle lies inside a simple polygon.
    fn inside(poly: &[Vec3], p: DVec2) -> bool {
        let mut inside = false;
        for i in 0..poly.len() {
            let (a, b) = (poly[i].as_dvec3(), poly[(i + 1) % poly.len()].as_dvec3());
            if (a.y > p.y) != (b.y > p.y) {
                let x = a.x + (p.y - a.y) / (b.y - a.y) * (b.x - a.x);
                if p.x < x {
                    inside = !inside;
                }
            }
        }
        inside
    }

    fn run(corners: &[Vec3]) -> (Outcome, Triangles) {
        let mut t = Triangulator::default();
        let mut out = Triangles::default();
        let outcome = t.triangulate(corners, &mut out);
        (outcome, out)
    }

    fn assert_simple_polygon_covered(poly: &[Vec3]) {
        let (outcome, out) = run(poly);
        assert_eq!(outcome, Outcome::Clean);
        assert_eq!(out.tris.len(), poly.len() - 2);
        let area = signed_area(poly, &out);
        let expected = shoelace(poly);
        assert!(
            (area - expected).abs() < 1e-9 * expected.abs(),
            "{area} vs {expected}"
        );
        for t in &out.tris {
            let c = t
                .iter()
                .map(|&i| point(poly, &out, i).as_dvec3())
                .sum::<DVec3>()
                / 3.0;
            assert!(
                inside(poly, c.truncate()),
                "triangle {t:?} outside the polygon"
            );
        }
    }

    #[test]
    fn square_gives_two_triangles_of_its_area() {
        assert_simple_polygon_covered(&[v2(0., 0.), v2(1., 0.), v2(1., 1.), v2(0., 1.)]);
    }

    #[test]
    fn concave_quad_is_split_through_its_reflex_corner() {
        // Arrow head: corner 2 is reflex; the 0-2 split is the only one inside.
        let q = [v2(0., 0.), v2(2., 1.), v2(0.5, 0.5), v2(1., 2.)];
        let (_, out) = run(&q);
        assert!(out.tris.iter().all(|t| t.contains(&2)));
        assert_simple_polygon_covered(&q);
        // The same with the reflex corner first.
        assert_simple_polygon_covered(&[q[2], q[3], q[0], q[1]]);
    }

    #[test]
    fn l_shape_keeps_its_area() {
        let l = [
            v2(0., 0.),
            v2(2., 0.),
            v2(2., 1.),
            v2(1., 1.),
            v2(1., 2.),
            v2(0., 2.),
        ];
        assert_simple_polygon_covered(&l);
        assert!((shoelace(&l) - 3.0).abs() < 1e-12);
    }

    #[test]
    fn star_keeps_its_area_and_stays_inside() {
        let star: Vec<Vec3> = (0..10)
            .map(|i| {
                let r = if i % 2 == 0 { 1.0 } else { 0.38 };
                let a = std::f32::consts::TAU * i as f32 / 10.0;
                v2(r * a.cos(), r * a.sin())
            })
            .collect();
        assert_simple_polygon_covered(&star);
        // Clockwise input: triangles wind clockwise too.
        let cw: Vec<Vec3> = star.iter().rev().copied().collect();
        let (_, out) = run(&cw);
        assert!((signed_area(&cw, &out) - shoelace(&cw)).abs() < 1e-6);
        assert!(shoelace(&cw) < 0.0);
    }

    #[test]
    fn tilted_polygon_is_triangulated_in_its_own_plane() {
        // The L shape rotated out of the xy plane; the area is preserved.
        let rot = glam::Quat::from_euler(glam::EulerRot::XYZ, 0.7, -0.4, 1.1);
        let l = [
            v2(0., 0.),
            v2(2., 0.),
            v2(2., 1.),
            v2(1., 1.),
            v2(1., 2.),
            v2(0., 2.),
        ];
        let tilted: Vec<Vec3> = l
            .iter()
            .map(|&p| rot * p + Vec3::new(5.0, -3.0, 8000.0))
            .collect();
        let (outcome, out) = run(&tilted);
        assert_eq!(outcome, Outcome::Clean);
        let area: f64 = out
            .tris
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| tilted[i as usize].as_dvec3());
                (b - a).cross(c - a).length() * 0.5
            })
            .sum();
        assert!((area - 3.0).abs() < 1e-3, "{area}");
    }

    #[test]
    fn collinear_points_are_degenerate() {
        let line = [v2(0., 0.), v2(1., 1.), v2(2., 2.), v2(3., 3.), v2(1.5, 1.5)];
        assert_eq!(run(&line).0, Outcome::Degenerate);
        assert_eq!(run(&line[..3]).0, Outcome::Degenerate);
        assert_eq!(run(&line[..2]).0, Outcome::Degenerate);
    }

    #[test]
    fn straight_corner_on_an_edge_is_kept() {
        // A triangle with an extra corner in the middle of its base.
        let t = [v2(0., 0.), v2(1., 0.), v2(2., 0.), v2(1., 1.)];
        assert_simple_polygon_covered(&t);
        let pent = [v2(0., 0.), v2(1., 0.), v2(2., 0.), v2(2., 1.), v2(0., 1.)];
        assert_simple_polygon_covered(&pent);
    }

    #[test]
    fn duplicate_points_are_dropped() {
        let sq = [
            v2(0., 0.),
            v2(0., 0.),
            v2(1., 0.),
            v2(1., 1.),
            v2(1., 1.),
            v2(0., 1.),
            v2(0., 0.),
        ];
        let (outcome, out) = run(&sq);
        assert_eq!(outcome, Outcome::Clean);
        assert_eq!(out.tris.len(), 2);
        assert!((signed_area(&sq, &out) - 1.0).abs() < 1e-12);
        assert_eq!(run(&[v2(1., 1.); 5]).0, Outcome::Degenerate);
    }

    #[test]
    fn polygon_with_a_bridged_hole_keeps_its_area() {
        // Outer square 4x4, inner square 2x2 visited through the doubled
        // edge (0,0)-(1,1), as in concave_polygon.obj.
        let poly = [
            v2(0., 0.),
            v2(4., 0.),
            v2(4., 4.),
            v2(0., 4.),
            v2(0., 0.),
            v2(1., 1.),
            v2(1., 3.),
            v2(3., 3.),
            v2(3., 1.),
            v2(1., 1.),
        ];
        let (outcome, out) = run(&poly);
        assert_eq!(outcome, Outcome::Clean);
        assert!((signed_area(&poly, &out) - 12.0).abs() < 1e-9);
        assert_eq!(out.tris.len(), 8);
    }

    #[test]
    fn bow_tie_is_split_at_its_crossing() {
        let bow = [v2(0., 0.), v2(2., 2.), v2(2., 0.), v2(0., 2.)];
        let (outcome, out) = run(&bow);
        assert_eq!(outcome, Outcome::SelfIntersecting);
        assert_eq!(out.extra.len(), 1);
        assert!(out.extra[0].distance(v2(1., 1.)) < 1e-6);
        assert_eq!(out.tris.len(), 2);
        // Two lobes of area 1 each with opposite windings; each triangle
        // follows its lobe's winding, so the total signed area is zero.
        let abs: f64 = out
            .tris
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| point(&bow, &out, i).as_dvec3());
                (b - a).cross(c - a).z.abs() * 0.5
            })
            .sum();
        assert!((abs - 2.0).abs() < 1e-9);
        assert!(signed_area(&bow, &out).abs() < 1e-9);
    }

    #[test]
    fn self_intersecting_pentagram_fills_by_nonzero_rule() {
        // A pentagram drawn in one stroke: its centre pentagon is wound twice,
        // so the non-zero rule keeps the whole star.
        let star: Vec<Vec3> = (0..5)
            .map(|i| {
                let a = std::f32::consts::TAU * (2 * i) as f32 / 5.0 + std::f32::consts::FRAC_PI_2;
                v2(a.cos(), a.sin())
            })
            .collect();
        let (outcome, out) = run(&star);
        assert_eq!(outcome, Outcome::SelfIntersecting);
        assert_eq!(out.extra.len(), 5);
        // Area of a unit-circumradius pentagram's outline:
        // the 10-gon alternating radius 1 and r = cos(72)/cos(36).
        let r = (72f64.to_radians().cos()) / (36f64.to_radians().cos());
        let outline = 10.0 * 0.5 * r * (36f64.to_radians()).sin();
        let area = signed_area(&star, &out);
        assert!((area - outline).abs() < 1e-6, "{area} vs {outline}");
    }

    #[test]
    fn huge_polygons_do_not_blow_up() {
        // A comb with many teeth: many concave pockets.
        let teeth = 2000;
        let mut poly = Vec::new();
        for i in 0..teeth {
            let x = i as f32;
            poly.push(v2(x, 0.0));
            poly.push(v2(x + 0.5, 10.0));
        }
        poly.push(v2(teeth as f32, 0.0));
        poly.push(v2(teeth as f32, -1.0));
        poly.push(v2(0.0, -1.0));
        let (outcome, out) = run(&poly);
        assert_eq!(outcome, Outcome::Clean);
        assert_eq!(out.tris.len(), poly.len() - 2);
        let expected = shoelace(&poly);
        assert!((signed_area(&poly, &out) - expected).abs() < 1e-6 * expected.abs());
    }
}
