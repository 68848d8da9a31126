use std::ops::ControlFlow;

use geometry::{Aabb, PackedTriangle, Ray, Triangles, Vec3, WatertightRay};

use crate::cells::{
    check_cell_count, check_input, for_cells_that_must_hold, grid_bounds, CellRef, Cells,
    GridDefect,
};
use crate::lattice::{auto_resolution, Lattice, RayData, Span};
use crate::query::{AnyHit, CellVisitor, Crossings, Nearest, Query};
use crate::reach::{Occupancy, TargetReach};
use crate::uniform::{first_span, MAX_AUTO_AXIS};
use crate::{with_holes, AccelConfig, AccelError, AccelStats, Accelerator, Crossing, Hit};

/// Cells per triangle of the automatic first level: much coarser than the
/// uniform grid, since dense cells get their own subgrid, so that a ray
/// crosses empty space in few steps. On the child-park scene (27k
/// triangles, primary and shadow rays) 0.05 to 0.1 measured fastest, about
/// 1.5x the speed of 2.0; 0.2 and 0.03 are 3-8 % slower.
const NESTED_DENSITY: f64 = 0.1;
/// The paper's critical number of primitives per first-level cell.
pub const PAPER_MAX_PRIMS_PER_CELL: u32 = 63;
/// Our default threshold: with the coarse first level, subdividing cells
/// of more than 16 triangles measured 6 % faster than the paper's 63 on
/// the child-park rays (8 is 2 % behind 16); the paper's value stays
/// available through [`AccelConfig::max_prims_per_cell`].
pub const DEFAULT_MAX_PRIMS_PER_CELL: u32 = 16;
/// Marks a first-level cell without a subgrid.
const NO_SUBGRID: u32 = u32::MAX;
/// First word of the walk descriptor of a cell that has a subgrid.
const SUBGRID: u32 = u32::MAX;

/// One subgrid: a lattice over a first-level cell's box, whose cells are
/// `base ..` in the shared subgrid cell arrays.
#[derive(Clone, Copy, Debug)]
struct SubGrid {
    lattice: Lattice,
    base: u32,
}

/// The paper's two-level grid: a coarse uniform first level (about one cell
/// per ten triangles) whose cells holding more than `max_prims_per_cell`
/// triangles are each cut into a subgrid of about one cell per triangle
/// (cbrt(n) per axis).
///
/// All subgrids live in shared flat arrays; a first-level cell either lists
/// its triangles or names its subgrid.
#[derive(Debug)]
pub struct NestedGrid {
    tris: Triangles,
    /// `tris` in the layout of the vectorised ray-triangle test.
    packed: Vec<PackedTriangle>,
    bounds: Aabb,
    eps: f32,
    max_prims: u32,
    top: Lattice,
    /// First-level contents; a subdivided cell is empty here.
    top_cells: Cells,
    /// Per first-level cell: index into `subs`, or `NO_SUBGRID`.
    sub_of: Vec<u32>,
    subs: Vec<SubGrid>,
    /// The cells of every subgrid, one after the other.
    sub_cells: Cells,
    /// Per first-level cell, what the walk needs from one load: the range
    /// `[begin, end)` of the cell's triangles in `top_cells.prims` (empty
    /// when equal), or `[SUBGRID, s]` for a cell with subgrid `s`.
    walk_desc: Vec<[u32; 2]>,
    /// Per target of `set_targets`: after which first-level cells a walk
    /// towards it may end (`None`: a plain walk).
    reach: Vec<Option<TargetReach>>,
}

impl NestedGrid {
    /// Builds both levels; `config.resolution` overrides the automatic
    /// first level, `config.max_prims_per_cell` the subdivision threshold.
    pub fn new(tris: Triangles, config: &AccelConfig) -> Result<Self, AccelError> {
        check_input(&tris, config.resolution)?;
        let (bounds, eps) = grid_bounds(&tris)?;
        let scene_extent = bounds.extent().max_element();
        let res = match config.resolution {
            Some(r) => r,
            None => auto_resolution(
                bounds.extent(),
                scene_extent,
                NESTED_DENSITY * tris.len() as f64,
                1,
                MAX_AUTO_AXIS,
            ),
        };
        check_cell_count(res)?;
        let max_prims = config
            .max_prims_per_cell
            .unwrap_or(DEFAULT_MAX_PRIMS_PER_CELL);
        let top = Lattice::new(bounds, res);
        let mut top_cells = Cells::build(tris.as_slice(), 0..tris.len() as u32, &top, eps)?;

        let mut sub_of = vec![NO_SUBGRID; top.cell_count()];
        let mut subs = Vec::new();
        let mut sub_cells = Cells {
            offsets: vec![0],
            prims: Vec::new(),
        };
        for z in 0..res[2] {
            for y in 0..res[1] {
                for x in 0..res[0] {
                    let c = top.linear(x, y, z);
                    let n = top_cells.len_of(c);
                    if n <= max_prims as usize {
                        continue;
                    }
                    let cell_box = top.cell_box(x, y, z);
                    let sub_res = auto_resolution(
                        cell_box.extent(),
                        scene_extent,
                        n as f64,
                        2,
                        MAX_AUTO_AXIS,
                    );
                    let lattice = Lattice::new(cell_box, sub_res);
                    let base = sub_cells.offsets.len() - 1;
                    if base + lattice.cell_count() > crate::cells::MAX_CELLS {
                        return Err(AccelError::TooManyCells {
                            resolution: sub_res,
                            limit: crate::cells::MAX_CELLS,
                        });
                    }
                    let cells = Cells::build(
                        tris.as_slice(),
                        top_cells.get(c).iter().copied(),
                        &lattice,
                        eps,
                    )?;
                    sub_cells.append(&cells);
                    if sub_cells.prims.len() > crate::cells::MAX_REFERENCES {
                        return Err(AccelError::TooManyReferences {
                            limit: crate::cells::MAX_REFERENCES,
                        });
                    }
                    sub_of[c] = subs.len() as u32;
                    subs.push(SubGrid {
                        lattice,
                        base: base as u32,
                    });
                }
            }
        }
        top_cells.retain_cells(|c| sub_of[c] == NO_SUBGRID);
        let walk_desc = walk_descriptors(&top_cells, &sub_of);
        let grid = NestedGrid {
            packed: tris.packed(),
            tris,
            bounds,
            eps,
            max_prims,
            top,
            top_cells,
            sub_of,
            subs,
            sub_cells,
            walk_desc,
            reach: Vec::new(),
        };
        // Every debug build (the tests) checks what it built: a defect is
        // this crate's bug, whatever the triangles were.
        #[cfg(debug_assertions)]
        if let Err(defect) = grid.validate() {
            panic!("nested grid built wrong: {defect}");
        }
        Ok(grid)
    }

    pub fn resolution(&self) -> [u32; 3] {
        self.top.res
    }

    /// Number of first-level cells that have a subgrid.
    pub fn subgrid_count(&self) -> usize {
        self.subs.len()
    }

    /// Checks the built grid: CSR arrays well formed at both levels, no
    /// first-level cell over the limit without a subgrid, each subgrid
    /// covering exactly its cell, every stored triangle overlapping its cell,
    /// and every cell (of either level) a triangle overlaps storing it.
    pub fn validate(&self) -> Result<(), GridDefect> {
        let tris = self.tris.as_slice();
        self.check_levels()?;
        for (prim, tri) in tris.iter().enumerate() {
            let prim = prim as u32;
            for_cells_that_must_hold(tri, &self.top, self.eps, |c| {
                let at = CellRef {
                    subgrid: None,
                    cell: c as u32,
                };
                let Some(sub) = self.subgrid_of(c) else {
                    return holds(self.top_cells.get(c), prim, at);
                };
                for_cells_that_must_hold(tri, &sub.lattice, self.eps, |sc| {
                    let at = CellRef {
                        subgrid: Some(self.sub_of[c]),
                        cell: sc as u32,
                    };
                    holds(self.sub_cells.get(sub.base as usize + sc), prim, at)
                })
            })?;
        }
        Ok(())
    }

    fn check_levels(&self) -> Result<(), GridDefect> {
        let tris = self.tris.as_slice();
        self.top_cells.check_offsets(self.top.cell_count())?;
        self.top_cells
            .check_contents(0, tris, &self.top, self.eps, None)?;
        let want = walk_descriptors(&self.top_cells, &self.sub_of);
        if let Some(c) = (0..want.len()).find(|&c| self.walk_desc.get(c) != Some(&want[c])) {
            return Err(GridDefect::BadSubgrid {
                at: CellRef {
                    subgrid: None,
                    cell: c as u32,
                },
            });
        }
        let total: usize = self.subs.iter().map(|s| s.lattice.cell_count()).sum();
        self.sub_cells.check_offsets(total)?;
        let mut next_base = 0;
        let mut owner = vec![false; self.subs.len()];
        for z in 0..self.top.res[2] {
            for y in 0..self.top.res[1] {
                for x in 0..self.top.res[0] {
                    let c = self.top.linear(x, y, z);
                    let at = CellRef {
                        subgrid: None,
                        cell: c as u32,
                    };
                    let s = self.sub_of[c];
                    if s == NO_SUBGRID {
                        let count = self.top_cells.len_of(c);
                        if count > self.max_prims as usize {
                            return Err(GridDefect::Overfull { at, count });
                        }
                        continue;
                    }
                    let sub = self
                        .subs
                        .get(s as usize)
                        .ok_or(GridDefect::BadSubgrid { at })?;
                    let covers = Lattice::new(self.top.cell_box(x, y, z), sub.lattice.res);
                    if owner[s as usize]
                        || self.top_cells.len_of(c) != 0
                        || sub.lattice != covers
                        || sub.base as usize != next_base
                    {
                        return Err(GridDefect::BadSubgrid { at });
                    }
                    owner[s as usize] = true;
                    next_base += sub.lattice.cell_count();
                    self.sub_cells.check_contents(
                        sub.base as usize,
                        tris,
                        &sub.lattice,
                        self.eps,
                        Some(s),
                    )?;
                }
            }
        }
        Ok(())
    }

    #[inline]
    fn subgrid_of(&self, c: usize) -> Option<&SubGrid> {
        self.subs.get(self.sub_of[c] as usize)
    }

    /// Walks the first-level cells the ray meets for `t_min < t < t_max`,
    /// descending into the subgrid of a subdivided cell for that cell's span.
    #[inline]
    fn walk<V: CellVisitor>(&self, ray: &Ray, t_min: f32, t_max: f32, v: &mut V) {
        self.walk_until(ray, t_min, t_max, v, |_| false);
    }

    /// [`NestedGrid::walk`] that also ends after a first-level cell `c`
    /// for which `done_after(c)` holds.
    #[inline]
    fn walk_until<V: CellVisitor>(
        &self,
        ray: &Ray,
        t_min: f32,
        t_max: f32,
        v: &mut V,
        done_after: impl Fn(usize) -> bool,
    ) {
        let rd = RayData::new(ray);
        let Some(span) = first_span(&self.tris, &self.bounds, ray, &rd, t_min, t_max) else {
            return;
        };
        let _ = self.top.walk(&rd, span, |c, s| {
            let [begin, end] = self.walk_desc[c];
            if begin != end {
                if begin != SUBGRID {
                    v.visit(&self.top_cells.prims[begin as usize..end as usize], s)?;
                } else {
                    self.walk_subgrid(end, &rd, s, v)?;
                }
            }
            if done_after(c) {
                ControlFlow::Break(())
            } else {
                ControlFlow::Continue(())
            }
        });
    }

    /// Out of line so that the first level's walk keeps its state in
    /// registers; a ray enters about one subgrid.
    #[inline(never)]
    fn walk_subgrid<V: CellVisitor>(
        &self,
        s: u32,
        rd: &RayData,
        span: &Span,
        v: &mut V,
    ) -> ControlFlow<()> {
        let sub = &self.subs[s as usize];
        sub.lattice.walk(rd, *span, |sc, ss| {
            // Most subgrid cells are empty: no call for them.
            let prims = self.sub_cells.get(sub.base as usize + sc);
            if prims.is_empty() {
                return ControlFlow::Continue(());
            }
            v.visit(prims, ss)
        })
    }
}

fn walk_descriptors(top_cells: &Cells, sub_of: &[u32]) -> Vec<[u32; 2]> {
    sub_of
        .iter()
        .enumerate()
        .map(|(c, &s)| {
            if s == NO_SUBGRID {
                [top_cells.offsets[c], top_cells.offsets[c + 1]]
            } else {
                [SUBGRID, s]
            }
        })
        .collect()
}

fn holds(cell: &[u32], prim: u32, at: CellRef) -> Result<(), GridDefect> {
    if cell.binary_search(&prim).is_ok() {
        Ok(())
    } else {
        Err(GridDefect::Missing { at, prim })
    }
}

impl Accelerator for NestedGrid {
    fn triangles(&self) -> &Triangles {
        &self.tris
    }

    fn intersect(&self, ray: &Ray, t_min: f32, t_max: f32) -> Option<Hit> {
        with_holes!(self.tris.cutouts(), |holes| {
            let mut q = Nearest::new(Query::new(ray, &self.packed, holes, t_min, t_max));
            self.walk(ray, t_min, t_max, &mut q);
            q.best
        })
    }

    fn occluded(&self, ray: &Ray, t_min: f32, t_max: f32) -> bool {
        with_holes!(self.tris.cutouts(), |holes| {
            let mut q = AnyHit::new(Query::new(ray, &self.packed, holes, t_min, t_max));
            self.walk(ray, t_min, t_max, &mut q);
            q.found
        })
    }

    fn set_targets(&mut self, targets: &[Vec3]) {
        let _span = tracing::info_span!("target_reach", targets = targets.len()).entered();
        let occupancy = Occupancy::new(&self.top, |c| {
            let [begin, end] = self.walk_desc[c];
            begin != end
        });
        self.reach = TargetReach::for_targets(&self.top, &occupancy, targets, self.eps);
        for reach in self.reach.iter_mut().flatten() {
            reach.keep_walking_after(|c| self.walk_desc[c][0] == SUBGRID);
        }
    }

    fn occluded_towards(&self, ray: &Ray, t_min: f32, t_max: f32, target: usize) -> bool {
        let reach = self.reach.get(target).and_then(Option::as_ref);
        let Some(reach) = reach.filter(|r| r.applies(ray.origin, ray.dir, t_max)) else {
            return self.occluded(ray, t_min, t_max);
        };
        let done = reach.done_after();
        with_holes!(self.tris.cutouts(), |holes| {
            let mut q = AnyHit::new(Query::new(ray, &self.packed, holes, t_min, t_max));
            self.walk_until(ray, t_min, t_max, &mut q, |c| done[c] != 0);
            q.found
        })
    }

    fn crossings(&self, ray: &Ray, t_min: f32, t_max: f32, visit: &mut dyn FnMut(u32, Crossing)) {
        let mut q = Crossings::new(WatertightRay::new(ray), &self.packed, t_min, t_max, visit);
        self.walk(ray, t_min, t_max, &mut q);
    }

    fn stats(&self) -> AccelStats {
        let sub_cells: usize = self.subs.iter().map(|s| s.lattice.cell_count()).sum();
        AccelStats {
            kind: "nested",
            triangles: self.tris.len(),
            resolution: self.top.res,
            cells: self.top.cell_count() + sub_cells,
            subgrids: self.subs.len(),
            nodes: 0,
            references: self.top_cells.prims.len() + self.sub_cells.prims.len(),
            target_tables: self.reach.iter().flatten().count(),
            light_bin_references: 0,
            memory_bytes: self.top_cells.memory_bytes()
                + self.sub_cells.memory_bytes()
                + self.sub_of.capacity() * std::mem::size_of::<u32>()
                + self.walk_desc.capacity() * std::mem::size_of::<[u32; 2]>()
                + self
                    .reach
                    .iter()
                    .flatten()
                    .map(TargetReach::memory_bytes)
                    .sum::<usize>()
                + self.subs.capacity() * std::mem::size_of::<SubGrid>()
                + self.tris.len() * std::mem::size_of::<[geometry::Vec3; 3]>()
                + self.packed.capacity() * std::mem::size_of::<PackedTriangle>(),
        }
    }
}

#[cfg(test)]
mod tests {
    use geometry::Vec3;
    use proptest::prelude::*;
    use rand::Rng;

    use super::*;
    use crate::testutil::*;
    use crate::BruteForce;

    fn grid(tris: Triangles, resolution: Option<[u32; 3]>, max_prims: Option<u32>) -> NestedGrid {
        let config = AccelConfig {
            resolution,
            max_prims_per_cell: max_prims,
        };
        let g = NestedGrid::new(tris, &config).expect("builds");
        g.validate().expect("valid grid");
        g
    }

    fn check(g: &NestedGrid, seed: u64, n: usize) {
        let mut lattices = vec![g.top];
        lattices.extend(g.subs.iter().map(|s| s.lattice));
        assert_all_agree(g, &trap_rays(g.triangles(), &lattices, seed, n));
    }

    #[test]
    fn dense_clusters_get_subgrids_and_match_brute_force() {
        let g = grid(clustered(1, 6, 400), None, None);
        let s = g.stats();
        assert!(s.subgrids >= 6, "{s:?}");
        assert!(s.cells > g.top.cell_count());
        check(&g, 2, 6000);
    }

    #[test]
    fn many_small_subgrids_match_brute_force() {
        for (i, (res, max)) in [
            (None, Some(2)),
            (Some([3, 4, 5]), Some(8)),
            (Some([1, 1, 1]), None),
        ]
        .into_iter()
        .enumerate()
        {
            let g = grid(soup(20 + i as u64, 300, 0.15), res, max);
            assert!(g.subgrid_count() > 0);
            check(&g, 30 + i as u64, 4000);
        }
    }

    #[test]
    fn long_slivers_match_brute_force() {
        let g = grid(slivers(5, 300), Some([4, 4, 4]), Some(16));
        assert!(g.subgrid_count() > 0);
        check(&g, 6, 4000);
    }

    #[test]
    fn flat_scene_subgrids_stay_flat() {
        let g = grid(flat(7, 600), Some([3, 3, 1]), None);
        assert!(g.subgrid_count() > 0);
        assert!(g.subs.iter().all(|s| s.lattice.res[2] == 1));
        check(&g, 8, 4000);
    }

    #[test]
    fn closed_box_with_subdivided_cells() {
        let mut tris = closed_box(Vec3::ZERO, Vec3::ONE);
        for i in 0..10 {
            let lo = Vec3::splat(0.3 + 0.03 * i as f32);
            tris.extend(closed_box(lo, lo + Vec3::splat(0.02)));
        }
        let g = grid(Triangles::new(tris), Some([2, 2, 2]), Some(20));
        assert!(g.subgrid_count() > 0);
        check(&g, 9, 4000);
    }

    #[test]
    fn single_triangle_and_empty_scene() {
        let tri = Triangles::new(vec![[Vec3::ZERO, Vec3::X, Vec3::Y]]);
        check(&grid(tri.clone(), None, Some(0)), 10, 2000);
        let g = grid(Triangles::default(), None, None);
        let ray = Ray::new(Vec3::splat(0.5), -Vec3::Y);
        assert!(g.intersect(&ray, 0.0, f32::INFINITY).is_none());
        assert!(!g.occluded(&ray, 0.0, f32::INFINITY));
        assert_eq!(g.count_crossings(&ray, 0.0, f32::INFINITY), 0);
    }

    #[test]
    fn subgrid_resolution_follows_cell_count() {
        let g = grid(soup(11, 4000, 0.01), Some([1, 1, 1]), None);
        assert_eq!(g.subgrid_count(), 1);
        let res = g.subs[0].lattice.res;
        // About cbrt(4000) = 15.9 cells per axis.
        assert!(res.iter().all(|&r| (14..=18).contains(&r)), "{res:?}");
        let s = g.stats();
        assert_eq!(s.cells, 1 + g.subs[0].lattice.cell_count());
        assert_eq!(s.references, g.sub_cells.prims.len());
    }

    #[test]
    fn validate_finds_a_walk_descriptor_out_of_step() {
        let mut g = grid(soup(13, 300, 0.1), Some([2, 2, 2]), Some(10));
        let c = (0..g.walk_desc.len())
            .find(|&c| g.walk_desc[c][0] == SUBGRID)
            .expect("a subdivided cell");
        g.walk_desc[c] = [0, 0];
        assert!(matches!(
            g.validate(),
            Err(GridDefect::BadSubgrid { at }) if at.cell == c as u32
        ));
    }

    #[test]
    fn validate_finds_a_missing_subgrid_reference() {
        let mut g = grid(soup(12, 300, 0.1), Some([2, 2, 2]), Some(10));
        let c = (0..g.sub_cells.offsets.len() - 1)
            .find(|&c| g.sub_cells.len_of(c) > 0)
            .expect("a non-empty subgrid cell");
        g.sub_cells.retain_cells(|k| k != c);
        assert!(matches!(g.validate(), Err(GridDefect::Missing { .. })));
    }

    /// A shadow ray that leaves a subdivided cell through its top face,
    /// grazing it towards a light just above that face's plane, and meets
    /// a wall standing in the cell and reaching just above it, over
    /// subcells the ray never passed. The light's table must not end the
    /// walk after the cell: the wall is stored there and in the cell above,
    /// which the hull of the cell and the light meets only within the
    /// grid's epsilon of the cell.
    #[test]
    fn a_ray_grazing_out_of_a_subdivided_cell_towards_a_target_meets_what_lies_above_it() {
        let res = [8, 8, 4];
        let c = [2, 2, 1];
        let mut tris = vec![
            [
                Vec3::ZERO,
                Vec3::new(0.1, 0.0, 0.0),
                Vec3::new(0.0, 0.1, 0.0),
            ],
            [
                Vec3::new(8.0, 8.0, 4.0),
                Vec3::new(7.9, 8.0, 4.0),
                Vec3::new(8.0, 7.9, 4.0),
            ],
        ];
        // The bounds above fix the grid's cells, whatever lies inside.
        let probe = grid(Triangles::new(tris.clone()), Some(res), None);
        let (cell, eps) = (probe.top.cell_box(c[0], c[1], c[2]), probe.eps);
        let (lo, hi, w) = (cell.min, cell.max, cell.extent());
        let mut r = rng(41);
        for _ in 0..300 {
            let at = lo
                + w * Vec3::new(
                    r.gen_range(0.2..0.8),
                    r.gen_range(0.1..0.3),
                    r.gen_range(0.2..0.8),
                );
            tris.push([
                at,
                at + 0.02 * direction(&mut r),
                at + 0.02 * direction(&mut r),
            ]);
        }
        let (x, z) = (lo.x + 0.8 * w.x, lo.z + 0.5 * w.z);
        let (bottom, top) = (hi.y - 0.1 * w.y, hi.y + 0.25 * eps);
        let wall = [
            Vec3::new(x, bottom, z - 0.1),
            Vec3::new(x, bottom, z + 0.1),
            Vec3::new(x, top, z + 0.1),
            Vec3::new(x, top, z - 0.1),
        ];
        tris.push([wall[0], wall[1], wall[2]]);
        tris.push([wall[0], wall[2], wall[3]]);
        let tris = Triangles::new(tris);
        let mut g = grid(tris.clone(), Some(res), Some(8));
        let divided = g.top.linear(c[0], c[1], c[2]);
        assert_eq!(g.walk_desc[divided][0], SUBGRID, "the cell is subdivided");
        let light = Vec3::new(lo.x + 5.5 * w.x, hi.y + 0.125 * eps, z);
        g.set_targets(&[light]);
        assert_eq!(g.stats().target_tables, 1);
        let brute = BruteForce::new(tris);
        for i in 0..8 {
            // Just inside the top face, a few ulps down.
            let below = hi.y - (2 + i) as f32 * f32::EPSILON * hi.y;
            let origin = Vec3::new(lo.x + (0.02 + 0.03 * i as f32) * w.x, below, z);
            let ray = Ray::segment(origin, light);
            for t_max in [1.0, 1.0 - 1e-5] {
                assert!(brute.occluded(&ray, 0.0, t_max), "origin {origin:?}");
                assert!(g.occluded(&ray, 0.0, t_max), "origin {origin:?}");
                assert!(g.occluded_towards(&ray, 0.0, t_max, 0), "origin {origin:?}");
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(48))]

        #[test]
        fn random_scenes_and_rays_match_brute_force(
            seed in 0u64..1_000_000,
            n in 1usize..300,
            size in 0.01f32..0.6,
            res in proptest::option::of((1u32..6, 1u32..6, 1u32..6)),
            max_prims in proptest::option::of(0u32..40),
        ) {
            let g = grid(soup(seed, n, size), res.map(|(x, y, z)| [x, y, z]), max_prims);
            check(&g, seed ^ 0xfeed, 300);
        }
    }
}
