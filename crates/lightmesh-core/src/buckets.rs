//! Range queries over a subset of triangles: "does any triangle come within
//! distance d of point x?".
//!
//! `ct` needs this to decide, once per light point and independently of the
//! shaded point, whether parity can be trusted (no open triangle within r,
//! no closed triangle within a rounding margin), and, for the shaded point
//! that decides a class, whether its ray origin is clear of other
//! surfaces. The ray accelerators
//! answer ray queries only, so this is a separate bucket grid of the
//! selected triangles, with an exact point-triangle distance.
//!
//! The grid has two levels, like the nested ray grid: a uniform top grid at
//! about eight cells per triangle, and a finer grid inside each top cell that
//! holds many triangles (a detailed object in a sparse scene). The origin
//! check has a radius far below a cell, so without the second level it
//! scans every triangle of a dense cell.

use geometry::{Aabb, Vec3};
use glam::{DVec3, DVec4, Vec3A};

/// Cells per axis at most.
const MAX_AXIS_CELLS: f32 = 128.0;
/// Top cells per triangle the grid aims at. Large triangles cross many
/// cells, so at one cell per triangle a light point's tiny-radius query
/// scanned some 12 references: on the gazebo (328 triangles) at CC 400,
/// 8 cells per triangle cut the range queries' instructions from 136 M to
/// 63 M, and 27 or 64 to 59 M and 57 M; on the garden (231 k triangles)
/// the 8 cost 5 MB (docs/lmm.md, "Range queries for `ct`").
const CELLS_PER_TRIANGLE: f32 = 8.0;
/// A top cell with more references than this gets a finer grid.
const SPLIT_REFS: usize = 32;
/// The finer grid aims at this many references per cell...
const SUB_TARGET_REFS: f32 = 2.0;
/// ... with at most this many cells per axis.
const MAX_SUB_AXIS: f32 = 8.0;
/// `split` of a top cell without a finer grid.
const NO_SPLIT: u32 = u32::MAX;

/// The geometry of one uniform grid: where a point's cell is.
#[derive(Clone, Copy, Debug)]
struct CellLattice {
    origin: Vec3,
    cell: Vec3,
    /// `1 / cell` and the far corner, for `range`, which runs once per
    /// shaded point under `ct`.
    inv_cell: Vec3,
    top: Vec3,
    dims: [u32; 3],
    /// `dims` as floats, for `single_cell`.
    dims_f: Vec3A,
}

impl CellLattice {
    fn new(origin: Vec3, cell: Vec3, dims: [u32; 3]) -> Self {
        let n = Vec3::new(dims[0] as f32, dims[1] as f32, dims[2] as f32);
        CellLattice {
            origin,
            cell,
            inv_cell: cell.recip(),
            top: origin + cell * n,
            dims,
            dims_f: n.into(),
        }
    }

    fn cells(&self) -> usize {
        self.dims.iter().map(|&d| d as usize).product()
    }

    fn cell_id(&self, c: [u32; 3]) -> usize {
        let [nx, ny, _] = self.dims.map(|d| d as usize);
        c[0] as usize + nx * (c[1] as usize + ny * c[2] as usize)
    }

    /// The one cell that `clamped_range` gives for the box [lo, hi], or
    /// `None`: the box straddles cells, leaves the grid or is not finite.
    /// The cell map is monotone (both roundings are), so every point of the
    /// box maps to that cell. Four vector compares, for the queries of tiny
    /// radius.
    #[inline(always)]
    fn single_cell(&self, lo: Vec3A, hi: Vec3A) -> Option<usize> {
        let (origin, inv) = (Vec3A::from(self.origin), Vec3A::from(self.inv_cell));
        let (a, b) = ((lo - origin) * inv, (hi - origin) * inv);
        let i = a.floor();
        let inside = b.cmplt(i + Vec3A::ONE) & i.cmpge(Vec3A::ZERO) & i.cmplt(self.dims_f);
        if !inside.all() {
            return None;
        }
        // The id in f32 is exact (integers below 2^24: at most 128^3
        // cells) and needs one conversion instead of three.
        let [nx, ny, _] = self.dims_f.to_array();
        Some((i.x + nx * (i.y + ny * i.z)) as usize)
    }

    /// Whether `f` holds for some cell id in the box of cells `lo..=hi`;
    /// stops at the first.
    #[inline(always)]
    fn any_cell(&self, (lo, hi): ([u32; 3], [u32; 3]), mut f: impl FnMut(usize) -> bool) -> bool {
        for k in lo[2]..=hi[2] {
            for j in lo[1]..=hi[1] {
                for i in lo[0]..=hi[0] {
                    if f(self.cell_id([i, j, k])) {
                        return true;
                    }
                }
            }
        }
        false
    }

    /// Cells covering the box [lo, hi], clamped to the grid; `None` when the
    /// box misses the grid.
    #[inline]
    fn range(&self, lo: Vec3, hi: Vec3) -> Option<([u32; 3], [u32; 3])> {
        if !(hi.cmpge(self.origin).all() && lo.cmple(self.top).all()) {
            return None;
        }
        Some(self.clamped_range(lo, hi))
    }

    /// Cells covering the box [lo, hi], clamped to the grid even when the
    /// box misses it. A sub-grid uses this: its box is its top cell's box
    /// up to rounding, and a triangle or query that the top grid put in
    /// that cell belongs to its nearest sub-cells even if rounding puts it
    /// a hair outside.
    #[inline]
    fn clamped_range(&self, lo: Vec3, hi: Vec3) -> ([u32; 3], [u32; 3]) {
        // Truncation instead of floor (a libm call without SSE4.1): they
        // differ only below 0, which clamps to cell 0 either way. Insertion
        // and queries share this monotone map, so a triangle's cells always
        // contain the cell of every point of its box.
        let index = |q: Vec3| {
            let t = ((q - self.origin) * self.inv_cell).max(Vec3::ZERO);
            [0, 1, 2].map(|k| (t[k] as u32).min(self.dims[k] - 1))
        };
        (index(lo), index(hi))
    }

    /// Calls `push(cell)` for every cell in `lo..=hi` that the triangle may
    /// touch: those whose (slightly grown) box meets the triangle's plane.
    fn cells_of_triangle(
        &self,
        tri: &[Vec3; 3],
        (lo, hi): ([u32; 3], [u32; 3]),
        mut push: impl FnMut(usize),
    ) {
        let n = (tri[1] - tri[0]).cross(tri[2] - tri[0]);
        let plane_test = n.length_squared() > 0.0 && n.is_finite();
        // The relative growth covers a cell's size; the absolute one the
        // rounding of the centre and of the plane distance, which follows
        // the coordinates' magnitude and matters for the small sub-cells.
        let magnitude = self.origin.abs().max(self.top.abs()).max_element()
            + tri
                .iter()
                .map(|v| v.abs().max_element())
                .fold(0.0, f32::max);
        let half = 0.5 * self.cell * (1.0 + 1e-3) + Vec3::splat(16.0 * f32::EPSILON * magnitude);
        for k in lo[2]..=hi[2] {
            for j in lo[1]..=hi[1] {
                for i in lo[0]..=hi[0] {
                    let centre =
                        self.origin + self.cell * (Vec3::new(i as f32, j as f32, k as f32) + 0.5);
                    if plane_test && n.dot(centre - tri[0]).abs() > n.abs().dot(half) {
                        continue;
                    }
                    push(self.cell_id([i, j, k]));
                }
            }
        }
    }
}

/// Triangle references per cell of one lattice, in CSR form.
struct Level {
    lattice: CellLattice,
    /// Members of cell c are `refs[start[c]..start[c + 1]]`.
    start: Vec<u32>,
    refs: Vec<u32>,
}

impl Level {
    /// The level of `lattice` holding members `(cell, member)` of `pairs`.
    fn new(lattice: CellLattice, pairs: Vec<(u32, u32)>) -> Self {
        let mut start = vec![0u32; lattice.cells() + 1];
        for &(c, _) in &pairs {
            start[c as usize + 1] += 1;
        }
        for c in 0..lattice.cells() {
            start[c + 1] += start[c];
        }
        // A counting sort by cell, linear where sorting the pairs was most
        // of a range grid's build (213 M of the garden's instructions).
        // Members arrive in ascending order from both callers; a cell that
        // did not is sorted, so the cells hold what a full sort gives.
        let mut next = start.clone();
        let mut refs = vec![0u32; pairs.len()];
        for &(c, m) in &pairs {
            let k = &mut next[c as usize];
            refs[*k as usize] = m;
            *k += 1;
        }
        for c in 0..lattice.cells() {
            let cell = &mut refs[start[c] as usize..start[c + 1] as usize];
            if !cell.is_sorted() {
                cell.sort_unstable();
            }
        }
        Level {
            lattice,
            start,
            refs,
        }
    }

    #[inline(always)]
    fn cell(&self, c: usize) -> &[u32] {
        &self.refs[self.start[c] as usize..self.start[c + 1] as usize]
    }

    fn memory_bytes(&self) -> usize {
        4 * (self.start.len() + self.refs.len())
    }
}

/// Up to `N` distinct values, for the walks that offer a triangle once per
/// cell it lies in: a linear scan of a few values beats any set.
pub(crate) struct FewDistinct<T, const N: usize> {
    pub(crate) items: [T; N],
    pub(crate) len: usize,
}

impl<T: Copy + Default + PartialEq, const N: usize> FewDistinct<T, N> {
    pub(crate) fn new() -> Self {
        FewDistinct {
            items: [T::default(); N],
            len: 0,
        }
    }

    /// Adds `v` unless it is there; false when it is new and there is no
    /// room.
    pub(crate) fn insert(&mut self, v: T) -> bool {
        if self.items[..self.len].contains(&v) {
            return true;
        }
        if self.len == N {
            return false;
        }
        self.items[self.len] = v;
        self.len += 1;
        true
    }
}

/// A triangle's box in SIMD lanes: the box test is two aligned loads and
/// two vector compares.
#[derive(Clone, Copy, Debug)]
struct LaneBox {
    min: Vec3A,
    max: Vec3A,
}

/// One range query: a point and its distance.
struct Query {
    x: Vec3,
    d: f32,
}

pub(crate) struct TriangleBuckets {
    top: Level,
    /// Per top cell, the index of its finer grid in `subs`, or `NO_SPLIT`.
    split: Vec<u32>,
    subs: Vec<Level>,
    /// The selected triangles (indices into the caller's triangles).
    members: Vec<u32>,
    /// Per member: its triangle's bounding box, which rejects nearly every
    /// triangle of a cell before the exact f64 distance (most queries have
    /// a tiny radius). Per member, not per reference beside `refs`: that
    /// read a cell's boxes in sequence but took 28 bytes per reference, and
    /// a triangle has several references (8.5 per triangle in a scene of
    /// boxes larger than the cells).
    boxes: Vec<LaneBox>,
    /// Per member: unit normal and offset of its plane in f64 (zero for a
    /// degenerate triangle), so a query rejects a large triangle by one
    /// dot product.
    planes: Vec<DVec4>,
    /// Rounding allowance of the plane test: 1e-12 times the members'
    /// coordinate magnitude (see `within`).
    plane_slack: f64,
    /// The largest distance [`Self::any_within_rounding`] may count a
    /// member at: half the ray offset of the members' largest coordinate.
    max_rounding_gap: f32,
}

impl std::fmt::Debug for TriangleBuckets {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TriangleBuckets")
            .field("dims", &self.top.lattice.dims)
            .field("refs", &self.top.refs.len())
            .field("split_cells", &self.subs.len())
            .finish_non_exhaustive()
    }
}

impl TriangleBuckets {
    /// Buckets of the triangles `i` of `tris` with `select(i)`.
    pub(crate) fn new(tris: &[[Vec3; 3]], select: impl Fn(usize) -> bool) -> Self {
        let chosen: Vec<usize> = (0..tris.len()).filter(|&i| select(i)).collect();
        let bounds = Aabb::from_points(chosen.iter().flat_map(|&i| tris[i]));
        if chosen.is_empty() || !(bounds.min.is_finite() && bounds.max.is_finite()) {
            let lattice = CellLattice::new(Vec3::ZERO, Vec3::ONE, [1, 1, 1]);
            return TriangleBuckets {
                top: Level::new(lattice, Vec::new()),
                boxes: Vec::new(),
                split: vec![NO_SPLIT],
                subs: Vec::new(),
                members: Vec::new(),
                planes: Vec::new(),
                plane_slack: 0.0,
                max_rounding_gap: 0.0,
            };
        }
        let ext = bounds.extent();
        // Flat sets (a floor) still get cubical-ish cells.
        let ext = ext.max(Vec3::splat(
            (ext.max_element() * 1e-3).max(f32::MIN_POSITIVE),
        ));
        let side = (ext.x * ext.y * ext.z / (CELLS_PER_TRIANGLE * chosen.len() as f32)).cbrt();
        let dims = [0, 1, 2].map(|k| (ext[k] / side).ceil().clamp(1.0, MAX_AXIS_CELLS) as u32);
        let cell = ext / Vec3::new(dims[0] as f32, dims[1] as f32, dims[2] as f32);
        let mut lattice = CellLattice::new(bounds.min, cell, dims);
        // origin + cell * dims can round below the bounds' maximum; a
        // triangle lying in that face (a box's top) would then miss the
        // grid, and so would a query at it.
        lattice.top = lattice.top.max(bounds.max);
        let member_tris: Vec<&[Vec3; 3]> = chosen.iter().map(|&t| &tris[t]).collect();
        let boxes: Vec<Aabb> = member_tris
            .iter()
            .map(|t| Aabb::from_points(t.iter().copied()))
            .collect();
        let mut pairs: Vec<(u32, u32)> = Vec::new();
        for (m, tri) in member_tris.iter().enumerate() {
            // Every member lies in the bounds: clamped, a triangle on the
            // top faces lands in the last cells.
            let range = lattice.clamped_range(boxes[m].min, boxes[m].max);
            lattice.cells_of_triangle(tri, range, |c| pairs.push((c as u32, m as u32)));
        }
        let top = Level::new(lattice, pairs);
        let mut split = vec![NO_SPLIT; lattice.cells()];
        let mut subs = Vec::new();
        for (c, slot) in split.iter_mut().enumerate() {
            let refs = top.cell(c);
            if refs.len() <= SPLIT_REFS {
                continue;
            }
            *slot = subs.len() as u32;
            subs.push(sub_level(&lattice, c, refs, &member_tris, &boxes));
        }
        TriangleBuckets {
            top,
            boxes: boxes
                .iter()
                .map(|b| LaneBox {
                    min: b.min.into(),
                    max: b.max.into(),
                })
                .collect(),
            split,
            subs,
            members: chosen.iter().map(|&t| t as u32).collect(),
            planes: member_tris.iter().map(|t| plane(t)).collect(),
            plane_slack: 1e-12 * f64::from(bounds.min.abs().max(bounds.max.abs()).max_element()),
            max_rounding_gap: 0.5
                * geometry::ray_offset_bound(bounds.min.abs().max(bounds.max.abs()).max_element()),
        }
    }

    /// Whether `hit(t)` holds for some selected triangle `t` whose box
    /// meets the box [lo, hi]; stops at the first. Every triangle with a
    /// point in the box is offered (some more than once, and some whose box
    /// only comes near it): a segment's test against them equals its test
    /// against all triangles, when the box holds the segment with a margin
    /// above its hit points' rounding.
    pub(crate) fn any_in_box(
        &self,
        lo: Vec3,
        hi: Vec3,
        mut hit: impl FnMut(usize) -> bool,
    ) -> bool {
        let pad = lo.abs().max(hi.abs()).max_element() * (4.0 * f32::EPSILON) + f32::MIN_POSITIVE;
        let (lo, hi) = (Vec3A::from(lo) - pad, Vec3A::from(hi) + pad);
        self.any_member(lo, hi, |m| hit(self.members[m] as usize))
    }

    /// The shortest side of a top cell.
    pub(crate) fn cell_side(&self) -> f32 {
        self.top.lattice.cell.min_element()
    }

    pub(crate) fn memory_bytes(&self) -> usize {
        self.top.memory_bytes()
            + self.subs.iter().map(Level::memory_bytes).sum::<usize>()
            + 4 * (self.split.len() + self.members.len())
            + std::mem::size_of_val(&*self.boxes)
            + std::mem::size_of_val(&*self.planes)
    }

    /// Whether some selected triangle has a point at distance <= `d` from
    /// `x` (exact, in f64; deterministic for given inputs).
    /// Whether a member lies within `d` of `x`, or within half the ray
    /// offset a point of it would get ([`geometry::ray_offset`] of `x` and
    /// its vertices): how far a segment from `x` may be from it and still
    /// cross it or not by rounding, which grows with the member's size as
    /// well as with `x`'s coordinates (a small object's point next to a
    /// large slab).
    pub(crate) fn any_within_rounding(&self, tris: &[[Vec3; 3]], x: Vec3, d: f32) -> bool {
        let reach = d.max(
            self.max_rounding_gap
                .max(0.5 * geometry::ray_offset_bound(x.abs().max_element())),
        );
        let (lo, hi) = padded(x, x, reach);
        self.any_member(lo, hi, |m| {
            let tri = &tris[self.members[m] as usize];
            let q = Query {
                x,
                d: d.max(0.5 * geometry::ray_offset(x, tri)),
            };
            self.near(tris, m, &q)
        })
    }

    pub(crate) fn any_within(&self, tris: &[[Vec3; 3]], x: Vec3, d: f32) -> bool {
        let q = Query { x, d };
        let (lo, hi) = padded(x, x, d);
        self.any_member(lo, hi, |m| self.near(tris, m, &q))
    }

    /// The members that may come within `d` of some point of the box
    /// [lo, hi], for [`Self::any_within_listed`] at points of that box:
    /// every member [`Self::any_within`] could find there, by the same
    /// walk, kept when its plane passes within `d` and the box's half
    /// diagonal of the box's centre. `None` past `N` of them.
    pub(crate) fn near_box<const N: usize>(
        &self,
        lo: Vec3,
        hi: Vec3,
        d: f32,
    ) -> Option<([u32; N], usize)> {
        let (lo, hi) = padded(lo, hi, d);
        let centre = (0.5 * Vec3::from(lo + hi)).as_dvec3();
        let half = 0.5 * Vec3::from(hi - lo).as_dvec3().length();
        let reach = f64::from(d)
            + half * (1.0 + 1e-9)
            + 1e-12 * centre.abs().element_sum()
            + 3.0 * self.plane_slack;
        let mut list = FewDistinct::<u32, N>::new();
        let over = self.any_member(lo, hi, |m| {
            let plane = self.planes[m];
            (plane.truncate().dot(centre) - plane.w).abs() <= reach && !list.insert(m as u32)
        });
        (!over).then_some((list.items, list.len))
    }

    /// [`Self::near_box`] as triangle ids, for tests made outside the grid.
    pub(crate) fn near_box_triangles<const N: usize>(
        &self,
        lo: Vec3,
        hi: Vec3,
        d: f32,
    ) -> Option<([u32; N], usize)> {
        let (mut list, n) = self.near_box::<N>(lo, hi, d)?;
        for m in &mut list[..n] {
            *m = self.members[*m as usize];
        }
        Some((list, n))
    }

    /// [`Self::any_within`] for a point of a box whose [`Self::near_box`]
    /// list is `members`: the same answer, from the same tests.
    pub(crate) fn any_within_listed(
        &self,
        tris: &[[Vec3; 3]],
        members: &[u32],
        x: Vec3,
        d: f32,
    ) -> bool {
        let q = Query { x, d };
        let (lo, hi) = padded(x, x, d);
        self.refs_any(members, lo, hi, &mut |m| self.near(tris, m, &q))
    }

    /// Whether `test(m)` holds for some member `m` whose box meets the
    /// (padded) box [lo, hi]; stops at the first. The walk both queries
    /// share.
    #[inline(always)]
    fn any_member(&self, lo: Vec3A, hi: Vec3A, mut test: impl FnMut(usize) -> bool) -> bool {
        if self.members.is_empty() {
            return false;
        }
        let lattice = &self.top.lattice;
        // Nearly every range query has a radius far below a cell (the
        // origin check and the surface margin): that path stays small.
        if let Some(c) = lattice.single_cell(lo, hi) {
            return self.cell_any(c, lo, hi, &mut test);
        }
        let Some(range) = lattice.range(lo.into(), hi.into()) else {
            return false;
        };
        self.cells_any(range, lo, hi, &mut test)
    }

    #[inline(never)]
    fn cells_any(
        &self,
        range: ([u32; 3], [u32; 3]),
        lo: Vec3A,
        hi: Vec3A,
        test: &mut impl FnMut(usize) -> bool,
    ) -> bool {
        let lattice = &self.top.lattice;
        lattice.any_cell(range, |c| self.cell_any(c, lo, hi, test))
    }

    /// [`Self::any_member`] in top cell `c`: through its finer grid when
    /// the box is no larger than a sub-cell (larger boxes would meet a
    /// triangle in many sub-cells).
    #[inline(always)]
    fn cell_any(
        &self,
        c: usize,
        lo: Vec3A,
        hi: Vec3A,
        test: &mut impl FnMut(usize) -> bool,
    ) -> bool {
        let split = self.split[c];
        if split != NO_SPLIT {
            let sub = &self.subs[split as usize];
            if (hi - lo).cmple(sub.lattice.cell.into()).all() {
                return self.sub_any(sub, lo, hi, test);
            }
        }
        self.refs_any(self.top.cell(c), lo, hi, test)
    }

    #[inline(never)]
    fn sub_any(
        &self,
        sub: &Level,
        lo: Vec3A,
        hi: Vec3A,
        test: &mut impl FnMut(usize) -> bool,
    ) -> bool {
        let range = sub.lattice.clamped_range(lo.into(), hi.into());
        sub.lattice
            .any_cell(range, |c| self.refs_any(sub.cell(c), lo, hi, test))
    }

    /// The box test on every reference, `test` on those it keeps.
    #[inline(always)]
    fn refs_any(
        &self,
        refs: &[u32],
        lo: Vec3A,
        hi: Vec3A,
        test: &mut impl FnMut(usize) -> bool,
    ) -> bool {
        refs.iter().any(|&m| {
            let b = &self.boxes[m as usize];
            (b.min.cmple(hi) & b.max.cmpge(lo)).all() && test(m as usize)
        })
    }

    /// The exact test of member `m`, behind a plane test that rejects a
    /// large triangle by one dot product.
    #[inline(never)]
    fn near(&self, tris: &[[Vec3; 3]], m: usize, q: &Query) -> bool {
        let xd = q.x.as_dvec3();
        let d = f64::from(q.d);
        // |n . x - w| errs by far less than 1e-12 (|x|_1 + 3 M) for a unit
        // f64 normal of f32 vertices of magnitude <= M: the test never
        // rejects a triangle the exact distance would keep.
        let reach = d + 1e-12 * xd.abs().element_sum() + 3.0 * self.plane_slack;
        let plane = self.planes[m];
        (plane.truncate().dot(xd) - plane.w).abs() <= reach
            && point_triangle_distance2(xd, &tris[self.members[m] as usize]) <= d * d
    }
}

/// The box [lo, hi] grown by `d` and a few ulps of its coordinates: the box
/// tests run in f32 and must never reject a triangle the exact f64 test
/// would accept. `near_box` relies on every point's box lying inside its
/// block's.
fn padded(lo: Vec3, hi: Vec3, d: f32) -> (Vec3A, Vec3A) {
    let pad = d + (lo.abs().max(hi.abs()).max_element() + d) * (4.0 * f32::EPSILON);
    (
        (lo - Vec3::splat(pad)).into(),
        (hi + Vec3::splat(pad)).into(),
    )
}

/// The finer grid of top cell `c`, holding its references `refs`.
fn sub_level(
    top: &CellLattice,
    c: usize,
    refs: &[u32],
    tris: &[&[Vec3; 3]],
    boxes: &[Aabb],
) -> Level {
    let [nx, ny, _] = top.dims.map(|d| d as usize);
    let at = [c % nx, (c / nx) % ny, c / (nx * ny)].map(|v| v as f32);
    let origin = top.origin + top.cell * Vec3::from(at);
    let per_axis = (refs.len() as f32 / SUB_TARGET_REFS)
        .cbrt()
        .ceil()
        .clamp(2.0, MAX_SUB_AXIS);
    let dims = [per_axis as u32; 3];
    let lattice = CellLattice::new(origin, top.cell / per_axis, dims);
    let mut pairs = Vec::new();
    for &m in refs {
        let b = &boxes[m as usize];
        let range = lattice.clamped_range(b.min, b.max);
        lattice.cells_of_triangle(tris[m as usize], range, |s| pairs.push((s as u32, m)));
    }
    Level::new(lattice, pairs)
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

    /// The reference `any_within`: every selected triangle's exact distance.
    /// `n` triangles with vertices within `spread` of centres in [0, hi].
    fn random_soup(rng: &mut Pcg64, n: usize, hi: Vec3, spread: f32) -> Vec<[Vec3; 3]> {
        let mut at = |lo: f32, hi: f32| rng.gen_range(lo..hi);
        (0..n)
            .map(|_| {
                let c = Vec3::new(at(0.0, hi.x), at(0.0, hi.y), at(0.0, hi.z));
                let mut e = || {
                    Vec3::new(
                        at(-spread, spread),
                        at(-spread, spread),
                        at(-spread, spread),
                    )
                };
                [c + e(), c + e(), c + e()]
            })
            .collect()
    }

    fn scan_within(tris: &[[Vec3; 3]], select: impl Fn(usize) -> bool, x: Vec3, d: f32) -> bool {
        (0..tris.len())
            .filter(|&i| select(i))
            .any(|i| point_triangle_distance2(x.as_dvec3(), &tris[i]) <= f64::from(d * d))
    }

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

    /// A level's cells hold what sorting the pairs gives, for pairs in
    /// member order (as the grids push them) and shuffled.
    #[test]
    fn a_level_holds_each_cells_members_in_order() {
        let mut rng = Pcg64::seed_from_u64(5);
        let lattice = CellLattice::new(Vec3::ZERO, Vec3::ONE, [4, 3, 2]);
        let mut pairs: Vec<(u32, u32)> = (0..500u32)
            .flat_map(|m| [(m * 7 % 24, m), (m * 11 % 24, m)])
            .collect();
        pairs.dedup();
        for shuffled in [false, true] {
            if shuffled {
                for i in (1..pairs.len()).rev() {
                    pairs.swap(i, rng.gen_range(0..=i));
                }
            }
            let level = Level::new(lattice, pairs.clone());
            let mut sorted = pairs.clone();
            sorted.sort_unstable();
            for c in 0..lattice.cells() {
                let want: Vec<u32> = sorted
                    .iter()
                    .filter(|p| p.0 as usize == c)
                    .map(|p| p.1)
                    .collect();
                assert_eq!(level.cell(c), want, "cell {c}, shuffled {shuffled}");
            }
        }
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

    /// A box whose top corner the grid's f32 arithmetic rounds below
    /// (origin + cell * dims gave z = 1.0999999 for a top face at 1.1):
    /// the triangles of its max faces are found too, by `any_within` and
    /// `any_in_box`, at every face's centre.
    #[test]
    fn triangles_on_the_grids_max_faces_are_found() {
        let b = Aabb::new(Vec3::new(-2.0, 0.0, -1.0), Vec3::new(2.5, 0.8, 1.1));
        let tris = b.surface_triangles().to_vec();
        let grid = TriangleBuckets::new(&tris, |_| true);
        let c = b.center();
        for k in 0..3 {
            for end in [b.min[k], b.max[k]] {
                let mut x = c;
                x[k] = end;
                assert!(grid.any_within(&tris, x, 1e-6), "face at {x:?}");
                assert!(grid.any_in_box(x, x, |_| true), "face at {x:?}");
            }
        }
    }

    #[test]
    fn any_within_agrees_with_a_scan_of_all_triangles() {
        let mut rng = Pcg64::seed_from_u64(11);
        let mut tris = random_soup(&mut rng, 400, Vec3::new(10.0, 2.0, 10.0), 0.3);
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
            let want = scan_within(&tris, select, x, d);
            assert_eq!(grid.any_within(&tris, x, d), want, "x = {x:?}, d = {d}");
        }
        let empty = TriangleBuckets::new(&tris, |_| false);
        assert!(!empty.any_within(&tris, Vec3::ONE, 100.0));
    }

    /// A block's list answers as the whole query at every point of the
    /// block: lattice points of 4^3 blocks over random triangles, a floor
    /// through a layer of them and a box with faces in lattice planes,
    /// at a margin below a step and at one of several steps; blocks with
    /// too many triangles say so.
    #[test]
    fn block_lists_answer_as_the_whole_query() {
        let mut rng = Pcg64::seed_from_u64(12);
        let h = 0.05f32;
        let origin = Vec3::new(-0.3, -0.2, -0.3);
        let point = |i: [u32; 3]| origin + h * Vec3::new(i[0] as f32, i[1] as f32, i[2] as f32);
        let mut tris = random_soup(&mut rng, 300, Vec3::new(4.0, 1.0, 4.0), 0.2);
        // Through the lattice points of layer y = 6.
        let y = point([0, 6, 0]).y;
        tris.push([
            Vec3::new(-1.0, y, -1.0),
            Vec3::new(9.0, y, -1.0),
            Vec3::new(-1.0, y, 9.0),
        ]);
        let (a, b) = (point([10, 3, 10]), point([30, 15, 22]));
        tris.extend(Aabb::new(a, b).surface_triangles());
        // Through the lattice points with i + j + k = 60: some blocks meet
        // it only at a corner, a half diagonal from their centre.
        tris.push([point([60, 0, 0]), point([0, 60, 0]), point([0, 0, 60])]);
        // A detailed object: more triangles near one block than a list holds.
        let c = point([42, 6, 42]);
        for _ in 0..40 {
            let mut e = || {
                Vec3::new(
                    rng.gen_range(-0.1..0.1),
                    rng.gen_range(-0.1..0.1),
                    rng.gen_range(-0.1..0.1),
                )
            };
            tris.push([c + e(), c + e(), c + e()]);
        }
        let grid = TriangleBuckets::new(&tris, |_| true);
        let (mut listed, mut over, mut near) = (0, 0, 0);
        for (k, d) in [(0, 1e-4f32), (1, 0.4 * h), (2, 3.0 * h)] {
            for j in 0..60 {
                let first = match j {
                    0 => [40, 4, 40],
                    _ => [0, 1, 2].map(|_| 4 * rng.gen_range(0..22u32)),
                };
                let (lo, hi) = (point(first), point(first.map(|v| v + 3)));
                let Some((list, n)) = grid.near_box::<8>(lo, hi, d) else {
                    over += 1;
                    continue;
                };
                listed += 1;
                for i in 0..64u32 {
                    let x = point([first[0] + i % 4, first[1] + i / 4 % 4, first[2] + i / 16]);
                    // In f64 as the query: at 3 steps, lattice points lie
                    // at the margin from the floor and the box.
                    let d2 = f64::from(d).powi(2);
                    let want = tris
                        .iter()
                        .any(|t| point_triangle_distance2(x.as_dvec3(), t) <= d2);
                    assert_eq!(grid.any_within(&tris, x, d), want, "x = {x:?}, d = {d}");
                    assert_eq!(
                        grid.any_within_listed(&tris, &list[..n], x, d),
                        want,
                        "x = {x:?}, d = {d}, margin {k}"
                    );
                    near += usize::from(want);
                }
            }
        }
        assert!(
            listed > 100 && over > 0,
            "{listed} blocks listed, {over} over"
        );
        assert!(
            near > 200,
            "{near} points near a triangle: the test proves little"
        );
    }

    /// Triangles lying exactly in the planes between cells, queried at
    /// points on and just off them with radii below the rounding of the
    /// cell map: the one-cell shortcut must not pick a cell that misses a
    /// triangle the map put in its neighbour.
    #[test]
    fn queries_on_cell_boundaries_agree_with_a_scan_of_all_triangles() {
        let mut rng = Pcg64::seed_from_u64(31);
        let mut tris: Vec<[Vec3; 3]> = (0..300)
            .map(|_| {
                let c = Vec3::new(
                    rng.gen_range(0.0..10.0),
                    rng.gen_range(0.0..10.0),
                    rng.gen_range(0.0..10.0),
                );
                [c, c + Vec3::X * 0.2, c + Vec3::Y * 0.2]
            })
            .collect();
        // Big triangles in the boundary planes x = origin + k cell of the
        // grid that holds them (found by iterating: adding them changes
        // the triangle count the cells are sized by).
        let boundary_planes = |lattice: &CellLattice| {
            let mut planes = Vec::new();
            let mut extra = Vec::new();
            for axis in 0..3 {
                for k in 1..lattice.dims[axis] {
                    let at = lattice.origin[axis] + lattice.cell[axis] * k as f32;
                    // On the boundary and two ulps to either side of it, so
                    // that some lie in each of the two cells.
                    for ulps in [-2, 0, 2] {
                        let at = f32::from_bits(at.to_bits().wrapping_add_signed(ulps));
                        let corner = |u: f32, v: f32| {
                            let mut p = [0.0; 3];
                            p[axis] = at;
                            p[(axis + 1) % 3] = u;
                            p[(axis + 2) % 3] = v;
                            Vec3::from_array(p)
                        };
                        extra.push([corner(1.0, 1.0), corner(9.0, 1.0), corner(1.0, 9.0)]);
                    }
                    planes.push((axis, at));
                }
            }
            (planes, extra)
        };
        let random = tris.clone();
        let mut lattice = TriangleBuckets::new(&tris, |_| true).top.lattice;
        let (grid, planes) = loop {
            let (planes, extra) = boundary_planes(&lattice);
            tris = random.iter().chain(&extra).copied().collect();
            let grid = TriangleBuckets::new(&tris, |_| true);
            let same = grid.top.lattice.dims == lattice.dims
                && grid.top.lattice.origin == lattice.origin
                && grid.top.lattice.cell == lattice.cell;
            if same {
                break (grid, planes);
            }
            lattice = grid.top.lattice;
        };
        let mut found = [0u32; 2];
        for q in 0..20_000 {
            let (axis, at) = planes[q % planes.len()];
            let mut p = [0.0f32; 3];
            p[(axis + 1) % 3] = rng.gen_range(1.0..5.0);
            p[(axis + 2) % 3] = rng.gen_range(1.0..5.0);
            p[axis] = f32::from_bits(at.to_bits().wrapping_add_signed(rng.gen_range(-4..=4)));
            let x = Vec3::from_array(p);
            let d = [0.0f32, 1e-7, 4e-7][q % 3];
            let want = scan_within(&tris, |_| true, x, d);
            found[usize::from(want)] += 1;
            assert_eq!(grid.any_within(&tris, x, d), want, "x = {x:?}, d = {d}");
        }
        assert!(found.iter().all(|&n| n > 2000), "{found:?}");
    }

    /// A dense object in a sparse scene: its top cells get finer grids,
    /// and queries with radii below and above a sub-cell (the origin check
    /// and the light point tests) must agree with a scan of all triangles,
    /// at points on, near and between the surfaces.
    #[test]
    fn split_cells_agree_with_a_scan_of_all_triangles() {
        let mut rng = Pcg64::seed_from_u64(23);
        let mut tris = Vec::new();
        // 3000 small triangles in a unit cube at (5, 1, 5), some meeting
        // along edges as a mesh does.
        for _ in 0..3000 {
            let c = Vec3::new(5.0, 1.0, 5.0) + Vec3::new(rng.gen(), rng.gen(), rng.gen());
            let mut e = || {
                Vec3::new(
                    rng.gen_range(-0.03..0.03),
                    rng.gen_range(-0.03..0.03),
                    rng.gen_range(-0.03..0.03),
                )
            };
            let (a, b) = (c + e(), c + e());
            tris.push([c, a, b]);
            tris.push([a, b, a + e()]);
        }
        tris.push([
            Vec3::new(-1.0, 0.0, -1.0),
            Vec3::new(30.0, 0.0, -1.0),
            Vec3::new(-1.0, 0.0, 30.0),
        ]);
        for _ in 0..100 {
            let c = Vec3::new(
                rng.gen_range(0.0..20.0),
                rng.gen_range(0.0..3.0),
                rng.gen_range(0.0..20.0),
            );
            tris.push([c, c + Vec3::X * 0.5, c + Vec3::Z * 0.5]);
        }
        let select = |i: usize| i % 5 != 1;
        let grid = TriangleBuckets::new(&tris, select);
        assert!(!grid.subs.is_empty(), "{grid:?}");
        let mut found = [0u32; 2];
        for q in 0..20_000 {
            // Half the queries start on a triangle, moved off it by a
            // little, as a shaded point's origin is.
            let x = if q % 2 == 0 {
                let t = &tris[rng.gen_range(0..tris.len())];
                let (u, v): (f32, f32) = (rng.gen(), rng.gen());
                let (u, v) = if u + v > 1.0 {
                    (1.0 - u, 1.0 - v)
                } else {
                    (u, v)
                };
                t[0] + u * (t[1] - t[0])
                    + v * (t[2] - t[0])
                    + Vec3::new(rng.gen(), rng.gen(), rng.gen()) * 2e-4
            } else {
                Vec3::new(5.0, 1.0, 5.0)
                    + Vec3::new(
                        rng.gen_range(-0.2..1.2),
                        rng.gen_range(-0.2..1.2),
                        rng.gen_range(-0.2..1.2),
                    )
            };
            let d = [1e-5f32, 1e-4, 3e-3, 0.05][q % 4];
            let want = scan_within(&tris, select, x, d);
            found[usize::from(want)] += 1;
            assert_eq!(grid.any_within(&tris, x, d), want, "x = {x:?}, d = {d}");
        }
        assert!(found.iter().all(|&n| n > 2000), "{found:?}");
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
            let want = scan_within(&tris, |_| true, x, d);
            decided[usize::from(want)] += 1;
            assert_eq!(grid.any_within(&tris, x, d), want, "x = {x:?}");
        }
        assert!(decided.iter().all(|&n| n > 1000), "{decided:?}");
    }
}
