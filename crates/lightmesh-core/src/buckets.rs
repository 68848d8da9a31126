//! Range queries over a subset of triangles: "does any triangle come within
//! distance d of point x?".
//!
//! `ct` needs this to decide, once per light point and independently of the
//! shaded point, whether parity can be trusted (no open triangle within r,
//! no closed triangle within a rounding margin). The ray accelerators answer
//! ray queries only, so this is a separate uniform bucket grid of the
//! selected triangles, with an exact point-triangle distance.

use geometry::{Aabb, Vec3};
use glam::{DVec3, DVec4};

/// Cells per axis at most; the grid aims at about one cell per triangle.
const MAX_AXIS_CELLS: f32 = 128.0;

pub(crate) struct TriangleBuckets {
    origin: Vec3,
    cell: Vec3,
    /// `1 / cell` and the far corner, for `cell_range`, which runs once
    /// per shaded point under `ct`.
    inv_cell: Vec3,
    top: Vec3,
    dims: [u32; 3],
    /// The selected triangles (indices into the caller's triangles).
    members: Vec<u32>,
    /// Per member: unit normal and offset of its plane in f64 (zero for a
    /// degenerate triangle), so a query rejects a large triangle by one
    /// dot product.
    planes: Vec<DVec4>,
    /// Rounding allowance of the plane test: 1e-12 times the members'
    /// coordinate magnitude (see `within`).
    plane_slack: f64,
    /// CSR: members of cell c are `refs[start[c]..start[c + 1]]`.
    start: Vec<u32>,
    refs: Vec<u32>,
    /// The bounding box of each reference's triangle, stored beside `refs`
    /// so that a query reads one cell's boxes sequentially: most queries
    /// have a tiny radius (the shaded point's origin check runs once per
    /// pixel) and the box rejects nearly every triangle before the exact
    /// f64 distance.
    boxes: Vec<Aabb>,
}

impl std::fmt::Debug for TriangleBuckets {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TriangleBuckets")
            .field("dims", &self.dims)
            .field("refs", &self.refs.len())
            .finish_non_exhaustive()
    }
}

impl TriangleBuckets {
    /// Buckets of the triangles `i` of `tris` with `select(i)`.
    pub(crate) fn new(tris: &[[Vec3; 3]], select: impl Fn(usize) -> bool) -> Self {
        let chosen: Vec<usize> = (0..tris.len()).filter(|&i| select(i)).collect();
        let bounds = Aabb::from_points(chosen.iter().flat_map(|&i| tris[i]));
        if chosen.is_empty() || !(bounds.min.is_finite() && bounds.max.is_finite()) {
            return TriangleBuckets {
                origin: Vec3::ZERO,
                cell: Vec3::ONE,
                inv_cell: Vec3::ONE,
                top: Vec3::ONE,
                dims: [1, 1, 1],
                members: Vec::new(),
                planes: Vec::new(),
                plane_slack: 0.0,
                start: vec![0, 0],
                refs: Vec::new(),
                boxes: Vec::new(),
            };
        }
        let ext = bounds.extent();
        // Flat sets (a floor) still get cubical-ish cells.
        let ext = ext.max(Vec3::splat(
            (ext.max_element() * 1e-3).max(f32::MIN_POSITIVE),
        ));
        let side = (ext.x * ext.y * ext.z / chosen.len() as f32).cbrt();
        let dims = [0, 1, 2].map(|k| (ext[k] / side).ceil().clamp(1.0, MAX_AXIS_CELLS) as u32);
        let cell = ext / Vec3::new(dims[0] as f32, dims[1] as f32, dims[2] as f32);
        let mut grid = TriangleBuckets {
            origin: bounds.min,
            cell,
            inv_cell: cell.recip(),
            top: bounds.min + cell * Vec3::new(dims[0] as f32, dims[1] as f32, dims[2] as f32),
            dims,
            members: chosen.iter().map(|&t| t as u32).collect(),
            planes: chosen.iter().map(|&t| plane(&tris[t])).collect(),
            plane_slack: 1e-12 * f64::from(bounds.min.abs().max(bounds.max.abs()).max_element()),
            start: Vec::new(),
            refs: Vec::new(),
            boxes: Vec::new(),
        };
        let mut pairs: Vec<(u32, u32)> = Vec::new();
        for (m, &t) in chosen.iter().enumerate() {
            grid.cells_of_triangle(&tris[t], |c| pairs.push((c, m as u32)));
        }
        pairs.sort_unstable();
        let n_cells = dims.iter().map(|&d| d as usize).product::<usize>();
        let mut start = vec![0u32; n_cells + 1];
        for &(c, _) in &pairs {
            start[c as usize + 1] += 1;
        }
        for c in 0..n_cells {
            start[c + 1] += start[c];
        }
        grid.start = start;
        grid.refs = pairs.into_iter().map(|(_, t)| t).collect();
        grid.boxes = grid
            .refs
            .iter()
            .map(|&m| Aabb::from_points(tris[chosen[m as usize]].iter().copied()))
            .collect();
        grid
    }

    pub(crate) fn memory_bytes(&self) -> usize {
        4 * (self.start.len() + self.refs.len() + self.members.len())
            + std::mem::size_of_val(&*self.boxes)
            + std::mem::size_of_val(&*self.planes)
    }

    /// Whether some selected triangle has a point at distance <= `d` from
    /// `x` (exact, in f64; deterministic for given inputs).
    pub(crate) fn any_within(&self, tris: &[[Vec3; 3]], x: Vec3, d: f32) -> bool {
        if self.refs.is_empty() {
            return false;
        }
        let Some((lo, hi)) = self.cell_range(x - Vec3::splat(d), x + Vec3::splat(d)) else {
            return false;
        };
        let xd = x.as_dvec3();
        let d2 = f64::from(d) * f64::from(d);
        // |n . x - w| errs by far less than 1e-12 (|x|_1 + 3 M) for a unit
        // f64 normal of f32 vertices of magnitude <= M: the test never
        // rejects a triangle the exact distance would keep.
        let reach = f64::from(d) + 1e-12 * xd.abs().element_sum() + 3.0 * self.plane_slack;
        // The box test runs in f32: pad it by a few ulps of the operands so
        // that it never rejects a triangle the exact test would accept.
        let pad = d + (x.abs().max_element() + d) * (4.0 * f32::EPSILON);
        let (qlo, qhi) = (x - Vec3::splat(pad), x + Vec3::splat(pad));
        for k in lo[2]..=hi[2] {
            for j in lo[1]..=hi[1] {
                for i in lo[0]..=hi[0] {
                    let c = self.cell_id([i, j, k]);
                    let range = self.start[c] as usize..self.start[c + 1] as usize;
                    let near =
                        self.refs[range.clone()]
                            .iter()
                            .zip(&self.boxes[range])
                            .any(|(&m, b)| {
                                let m = m as usize;
                                let plane = self.planes[m];
                                b.min.cmple(qhi).all()
                                    && b.max.cmpge(qlo).all()
                                    && (plane.truncate().dot(xd) - plane.w).abs() <= reach
                                    && point_triangle_distance2(xd, &tris[self.members[m] as usize])
                                        <= d2
                            });
                    if near {
                        return true;
                    }
                }
            }
        }
        false
    }

    fn cell_id(&self, c: [u32; 3]) -> usize {
        let [nx, ny, _] = self.dims.map(|d| d as usize);
        c[0] as usize + nx * (c[1] as usize + ny * c[2] as usize)
    }

    /// Cells covering the box [lo, hi], clamped to the grid; `None` when the
    /// box misses the grid.
    #[inline]
    fn cell_range(&self, lo: Vec3, hi: Vec3) -> Option<([u32; 3], [u32; 3])> {
        if !(hi.cmpge(self.origin).all() && lo.cmple(self.top).all()) {
            return None;
        }
        // Truncation instead of floor (a libm call without SSE4.1): they
        // differ only below 0, which clamps to cell 0 either way. Insertion
        // and queries share this monotone map, so a triangle's cells always
        // contain the cell of every point of its box.
        let index = |q: Vec3| {
            let t = ((q - self.origin) * self.inv_cell).max(Vec3::ZERO);
            [0, 1, 2].map(|k| (t[k] as u32).min(self.dims[k] - 1))
        };
        Some((index(lo), index(hi)))
    }

    /// Calls `push(cell)` for every cell the triangle may touch: the cells
    /// of its box whose (slightly grown) box meets the triangle's plane.
    fn cells_of_triangle(&self, tri: &[Vec3; 3], mut push: impl FnMut(u32)) {
        let b = Aabb::from_points(tri.iter().copied());
        let Some((lo, hi)) = self.cell_range(b.min, b.max) else {
            return;
        };
        let n = (tri[1] - tri[0]).cross(tri[2] - tri[0]);
        let plane_test = n.length_squared() > 0.0 && n.is_finite();
        let half = 0.5 * self.cell * (1.0 + 1e-3);
        for k in lo[2]..=hi[2] {
            for j in lo[1]..=hi[1] {
                for i in lo[0]..=hi[0] {
                    let centre =
                        self.origin + self.cell * (Vec3::new(i as f32, j as f32, k as f32) + 0.5);
                    if plane_test && n.dot(centre - tri[0]).abs() > n.abs().dot(half) {
                        continue;
                    }
                    push(self.cell_id([i, j, k]) as u32);
                }
            }
        }
    }
}

/// The unit normal and offset of the triangle's plane in f64, or zero
/// (which passes every plane test) for a degenerate or sliver triangle.
/// The normal's direction errs by about 1e-16 |ab| |ac| / |ab x ac|; with
/// that factor at most 1e3, a point's plane distance errs by less than
/// 1e-13 of the coordinates, well inside the query's allowance.
fn plane(tri: &[Vec3; 3]) -> DVec4 {
    let [a, b, c] = tri.map(|v| v.as_dvec3());
    let (ab, ac) = (b - a, c - a);
    let n = ab.cross(ac);
    let conditioning = ab.length() * ac.length() / n.length();
    // NaN (a degenerate triangle) fails the comparison too.
    if conditioning.is_nan() || conditioning > 1e3 {
        return DVec4::ZERO;
    }
    let n = n.normalize();
    n.extend(n.dot(a))
}

/// Squared distance from `p` to a triangle (Ericson, Real-Time Collision
/// Detection, 5.1.5), with degenerate triangles reduced to their edges.
pub(crate) fn point_triangle_distance2(p: DVec3, tri: &[Vec3; 3]) -> f64 {
    let [a, b, c] = tri.map(|v| v.as_dvec3());
    let ab = b - a;
    let ac = c - a;
    if ab.cross(ac).length_squared() <= f64::EPSILON * ab.length_squared() * ac.length_squared() {
        return segment_distance2(p, a, b)
            .min(segment_distance2(p, b, c))
            .min(segment_distance2(p, a, c));
    }
    let ap = p - a;
    let d1 = ab.dot(ap);
    let d2 = ac.dot(ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return ap.length_squared();
    }
    let bp = p - b;
    let d3 = ab.dot(bp);
    let d4 = ac.dot(bp);
    if d3 >= 0.0 && d4 <= d3 {
        return bp.length_squared();
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return (p - (a + v * ab)).length_squared();
    }
    let cp = p - c;
    let d5 = ab.dot(cp);
    let d6 = ac.dot(cp);
    if d6 >= 0.0 && d5 <= d6 {
        return cp.length_squared();
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return (p - (a + w * ac)).length_squared();
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return (p - (b + w * (c - b))).length_squared();
    }
    let denom = 1.0 / (va + vb + vc);
    let v = vb * denom;
    let w = vc * denom;
    (p - (a + ab * v + ac * w)).length_squared()
}

fn segment_distance2(p: DVec3, a: DVec3, b: DVec3) -> f64 {
    let ab = b - a;
    let len2 = ab.length_squared();
    let t = if len2 > 0.0 {
        ((p - a).dot(ab) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p - (a + t * ab)).length_squared()
}

#[cfg(test)]
mod tests {
    use rand::{Rng, SeedableRng};
    use rand_pcg::Pcg64;

    use super::*;

    /// Distance by dense sampling of the triangle (independent of Ericson's
    /// case analysis); an upper bound that converges from above.
    fn sampled_distance(p: Vec3, t: &[Vec3; 3]) -> f32 {
        let n = 300;
        let mut best = f32::INFINITY;
        for i in 0..=n {
            for j in 0..=(n - i) {
                let (u, v) = (i as f32 / n as f32, j as f32 / n as f32);
                let q = t[0] + u * (t[1] - t[0]) + v * (t[2] - t[0]);
                best = best.min((q - p).length());
            }
        }
        best
    }

    #[test]
    fn point_triangle_distance_matches_sampling() {
        let mut rng = Pcg64::seed_from_u64(7);
        let mut v = || {
            Vec3::new(
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
            )
        };
        for _ in 0..60 {
            let t = [v(), v(), v()];
            let p = 2.0 * v();
            let exact = point_triangle_distance2(p.as_dvec3(), &t).sqrt() as f32;
            let sampled = sampled_distance(p, &t);
            assert!(exact <= sampled + 1e-5, "{exact} > {sampled}");
            assert!(sampled - exact < 0.02, "{exact} vs {sampled}");
        }
        let line = [Vec3::ZERO, Vec3::X, Vec3::splat(2.0) * Vec3::X];
        let d = point_triangle_distance2(DVec3::new(0.5, 1.0, 0.0), &line);
        assert!((d - 1.0).abs() < 1e-12);
    }

    #[test]
    fn any_within_agrees_with_a_scan_of_all_triangles() {
        let mut rng = Pcg64::seed_from_u64(11);
        let mut tris = Vec::new();
        for _ in 0..400 {
            let c = Vec3::new(
                rng.gen_range(0.0..10.0),
                rng.gen_range(0.0..2.0),
                rng.gen_range(0.0..10.0),
            );
            let mut e = || {
                Vec3::new(
                    rng.gen_range(-0.3..0.3),
                    rng.gen_range(-0.3..0.3),
                    rng.gen_range(-0.3..0.3),
                )
            };
            tris.push([c + e(), c + e(), c + e()]);
        }
        // One big floor triangle crossing many cells.
        tris.push([
            Vec3::new(-1.0, 0.0, -1.0),
            Vec3::new(30.0, 0.0, -1.0),
            Vec3::new(-1.0, 0.0, 30.0),
        ]);
        let select = |i: usize| i % 3 != 0;
        let grid = TriangleBuckets::new(&tris, select);
        for q in 0..3000 {
            let x = Vec3::new(
                rng.gen_range(-1.0..11.0),
                rng.gen_range(-1.0..3.0),
                rng.gen_range(-1.0..11.0),
            );
            let d = if q % 2 == 0 { 0.05 } else { 0.4 };
            let want = (0..tris.len())
                .filter(|&i| select(i))
                .any(|i| point_triangle_distance2(x.as_dvec3(), &tris[i]) <= f64::from(d * d));
            assert_eq!(grid.any_within(&tris, x, d), want, "x = {x:?}, d = {d}");
        }
        let empty = TriangleBuckets::new(&tris, |_| false);
        assert!(!empty.any_within(&tris, Vec3::ONE, 100.0));
    }

    /// The box and plane prefilters must not reject a triangle at the
    /// threshold: a large floor and slivers (whose f64 normals are poorly
    /// conditioned), queried just inside and outside the distance.
    #[test]
    fn prefilters_keep_triangles_at_the_threshold() {
        let tris = vec![
            [
                Vec3::new(-1000.0, 3.0, -1000.0),
                Vec3::new(3000.0, 3.0, -1000.0),
                Vec3::new(-1000.0, 3.0, 3000.0),
            ],
            [
                Vec3::new(0.0, 0.0, 0.0),
                Vec3::new(10.0, 0.0, 0.0),
                Vec3::new(10.0, 1e-6, 1e-7),
            ],
            [
                Vec3::new(0.0, 5.0, 0.0),
                Vec3::new(5.0, 5.0, 0.0),
                Vec3::new(10.0, 5.0 + 1e-6, 0.0),
            ],
        ];
        let grid = TriangleBuckets::new(&tris, |_| true);
        let mut rng = Pcg64::seed_from_u64(5);
        let mut decided = [0u32; 2];
        for _ in 0..20_000 {
            let x = Vec3::new(
                rng.gen_range(-1.0..11.0),
                rng.gen_range(-0.01..5.01),
                rng.gen_range(-0.01..0.01),
            );
            let x = if rng.gen_bool(0.3) {
                Vec3::new(
                    rng.gen_range(-900.0..2900.0),
                    3.0,
                    rng.gen_range(-900.0..2900.0),
                ) + Vec3::Y * rng.gen_range(-2e-3..2e-3)
            } else {
                x
            };
            let d = 1e-3f32;
            let want = tris
                .iter()
                .any(|t| point_triangle_distance2(x.as_dvec3(), t) <= f64::from(d * d));
            decided[usize::from(want)] += 1;
            assert_eq!(grid.any_within(&tris, x, d), want, "x = {x:?}");
        }
        assert!(decided.iter().all(|&n| n > 1000), "{decided:?}");
    }
}
