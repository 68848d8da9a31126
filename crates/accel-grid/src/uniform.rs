use geometry::{Aabb, PackedTriangle, Ray, Triangles, WatertightRay};

use crate::cells::{
    check_cell_count, check_input, for_cells_that_must_hold, grid_bounds, CellRef, Cells,
    GridDefect,
};
use crate::lattice::{auto_resolution, Lattice, RayData, Span};
use crate::query::{AnyHit, CellVisitor, Crossings, Nearest, Query};
use crate::{with_holes, AccelConfig, AccelError, AccelStats, Accelerator, Crossing, Hit};

/// Cells per triangle of the automatic resolution. Two to four is the usual
/// range for uniform grids over triangles; three measured best on the
/// bench scene.
pub(crate) const UNIFORM_DENSITY: f64 = 3.0;
/// Largest automatic resolution per axis.
pub(crate) const MAX_AUTO_AXIS: u32 = 512;

/// A uniform grid: the scene's box cut into equal cells, each listing the
/// triangles that overlap it, walked by 3D-DDA.
#[derive(Debug)]
pub struct UniformGrid {
    tris: Triangles,
    /// `tris` in the layout of the vectorised ray-triangle test.
    packed: Vec<PackedTriangle>,
    bounds: Aabb,
    eps: f32,
    lattice: Lattice,
    cells: Cells,
}

impl UniformGrid {
    /// Builds the grid; `config.resolution` overrides the automatic one
    /// (about three cells per triangle, cells as cubic as the box allows).
    pub fn new(tris: Triangles, config: &AccelConfig) -> Result<Self, AccelError> {
        check_input(&tris, config.resolution)?;
        let (bounds, eps) = grid_bounds(&tris)?;
        let res = match config.resolution {
            Some(r) => r,
            None => auto_resolution(
                bounds.extent(),
                bounds.extent().max_element(),
                UNIFORM_DENSITY * tris.len() as f64,
                1,
                MAX_AUTO_AXIS,
            ),
        };
        check_cell_count(res)?;
        let lattice = Lattice::new(bounds, res);
        let cells = Cells::build(tris.as_slice(), 0..tris.len() as u32, &lattice, eps)?;
        let grid = UniformGrid {
            packed: tris.packed(),
            tris,
            bounds,
            eps,
            lattice,
            cells,
        };
        // As for the nested grid: debug builds check what they built.
        #[cfg(debug_assertions)]
        if let Err(defect) = grid.validate() {
            panic!("uniform grid built wrong: {defect}");
        }
        Ok(grid)
    }

    pub fn resolution(&self) -> [u32; 3] {
        self.lattice.res
    }

    /// Checks the built grid: the CSR arrays are well formed, every stored
    /// triangle overlaps its cell, and every cell a triangle overlaps stores
    /// it.
    pub fn validate(&self) -> Result<(), GridDefect> {
        let tris = self.tris.as_slice();
        self.cells.check_offsets(self.lattice.cell_count())?;
        self.cells
            .check_contents(0, tris, &self.lattice, self.eps, None)?;
        for (prim, tri) in tris.iter().enumerate() {
            let prim = prim as u32;
            for_cells_that_must_hold(tri, &self.lattice, self.eps, |c| {
                if self.cells.get(c).binary_search(&prim).is_ok() {
                    Ok(())
                } else {
                    Err(GridDefect::Missing {
                        at: CellRef {
                            subgrid: None,
                            cell: c as u32,
                        },
                        prim,
                    })
                }
            })?;
        }
        Ok(())
    }

    /// Walks the cells the ray meets for `t_min < t < t_max`, in order.
    #[inline]
    fn walk<V: CellVisitor>(&self, ray: &Ray, t_min: f32, t_max: f32, v: &mut V) {
        let rd = RayData::new(ray);
        let Some(span) = first_span(&self.tris, &self.bounds, ray, &rd, t_min, t_max) else {
            return;
        };
        let _ = self
            .lattice
            .walk(&rd, span, |c, s| v.visit(self.cells.get(c), s));
    }
}

/// The span of the whole walk: the ray clipped to the grid's box, labelled
/// with the query's range (see [`Span`]). `None` when nothing can be hit.
#[inline]
pub(crate) fn first_span(
    tris: &Triangles,
    bounds: &Aabb,
    ray: &Ray,
    rd: &RayData,
    t_min: f32,
    t_max: f32,
) -> Option<Span> {
    // NaN-safe: a NaN bound makes the range empty.
    let non_empty = t_min < t_max;
    if tris.is_empty() || !non_empty || !ray.origin.is_finite() || !ray.dir.is_finite() {
        return None;
    }
    let (enter, exit) = bounds.clip_with_inverse(ray, rd.inv_raw, t_min, t_max)?;
    Some(Span {
        enter,
        exit,
        lo: t_min,
        hi: t_max,
    })
}

impl Accelerator for UniformGrid {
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

    fn crossings(&self, ray: &Ray, t_min: f32, t_max: f32, visit: &mut dyn FnMut(u32, Crossing)) {
        let mut q = Crossings::new(WatertightRay::new(ray), &self.packed, t_min, t_max, visit);
        self.walk(ray, t_min, t_max, &mut q);
    }

    fn stats(&self) -> AccelStats {
        AccelStats {
            kind: "grid",
            triangles: self.tris.len(),
            resolution: self.lattice.res,
            cells: self.lattice.cell_count(),
            subgrids: 0,
            nodes: 0,
            references: self.cells.prims.len(),
            target_tables: 0,
            light_bin_references: 0,
            memory_bytes: self.cells.memory_bytes()
                + self.tris.len() * std::mem::size_of::<[geometry::Vec3; 3]>()
                + self.packed.capacity() * std::mem::size_of::<PackedTriangle>(),
        }
    }
}

#[cfg(test)]
mod tests {
    use std::ops::ControlFlow;

    use geometry::Vec3;
    use proptest::prelude::*;

    use super::*;
    use crate::testutil::*;

    fn grid(tris: Triangles, resolution: Option<[u32; 3]>) -> UniformGrid {
        let config = AccelConfig {
            resolution,
            ..AccelConfig::default()
        };
        let g = UniformGrid::new(tris, &config).expect("builds");
        g.validate().expect("valid grid");
        g
    }

    fn check(g: &UniformGrid, seed: u64, n: usize) {
        assert_all_agree(g, &trap_rays(g.triangles(), &[g.lattice], seed, n));
    }

    #[test]
    fn matches_brute_force_on_random_soup() {
        for (i, res) in [None, Some([7, 5, 9]), Some([1, 1, 1]), Some([40, 2, 13])]
            .into_iter()
            .enumerate()
        {
            check(&grid(soup(i as u64, 300, 0.15), res), 10 + i as u64, 4000);
        }
    }

    #[test]
    fn matches_brute_force_on_long_slivers() {
        check(&grid(slivers(3, 200), None), 4, 4000);
    }

    #[test]
    fn matches_brute_force_on_closed_boxes_sharing_edges() {
        let mut tris = Vec::new();
        for i in 0..4 {
            for j in 0..4 {
                let lo = Vec3::new(i as f32, j as f32, 0.0) * 0.25;
                tris.extend(closed_box(lo, lo + Vec3::splat(0.25)));
            }
        }
        check(&grid(Triangles::new(tris.clone()), None), 5, 4000);
        check(&grid(Triangles::new(tris), Some([8, 8, 2])), 6, 4000);
    }

    #[test]
    fn flat_scene_gets_one_cell_across_and_matches() {
        let g = grid(flat(7, 300), None);
        assert_eq!(g.resolution()[2], 1);
        assert!(g.resolution()[0] > 10 && g.resolution()[1] > 10);
        check(&g, 8, 4000);
        check(&grid(flat(7, 300), Some([9, 9, 3])), 9, 2000);
    }

    #[test]
    fn single_triangle() {
        let tri = Triangles::new(vec![[Vec3::ZERO, Vec3::X, Vec3::Y]]);
        let g = grid(tri.clone(), None);
        assert_eq!(g.resolution()[2], 1);
        check(&g, 11, 2000);
        check(&grid(tri, Some([5, 5, 5])), 12, 2000);
    }

    #[test]
    fn empty_scene_misses_everything() {
        let g = grid(Triangles::default(), None);
        let ray = Ray::new(Vec3::splat(0.5), Vec3::X);
        assert!(g.intersect(&ray, 0.0, f32::INFINITY).is_none());
        assert!(!g.occluded(&ray, 0.0, f32::INFINITY));
        assert_eq!(g.count_crossings(&ray, 0.0, f32::INFINITY), 0);
        assert_eq!(g.stats().references, 0);
    }

    #[test]
    fn non_finite_rays_and_empty_ranges_miss_without_panicking() {
        let g = grid(soup(13, 50, 0.2), None);
        for ray in [
            Ray::new(Vec3::splat(f32::NAN), Vec3::X),
            Ray::new(Vec3::splat(0.5), Vec3::new(f32::INFINITY, 0.0, 1.0)),
            Ray::new(Vec3::splat(0.5), Vec3::ZERO),
        ] {
            assert!(g.intersect(&ray, 0.0, f32::INFINITY).is_none());
            assert!(!g.occluded(&ray, 0.0, f32::INFINITY));
        }
        let ray = Ray::new(Vec3::new(0.5, 0.5, -1.0), Vec3::Z);
        assert!(g.intersect(&ray, 2.0, 1.0).is_none());
    }

    struct CountCells(usize);

    impl CellVisitor for CountCells {
        fn visit(&mut self, _: &[u32], _: &Span) -> ControlFlow<()> {
            self.0 += 1;
            ControlFlow::Continue(())
        }
    }

    #[test]
    fn walk_cost_grows_with_segment_length() {
        let g = grid(soup(14, 2000, 0.02), Some([64, 64, 64]));
        let cells = |a: Vec3, b: Vec3| {
            let mut c = CountCells(0);
            g.walk(&Ray::segment(a, b), 0.0, 1.0, &mut c);
            c.0
        };
        let cell = g.lattice.cell.max_element();
        let a = Vec3::new(0.3, 0.4, 0.5);
        let short = cells(a, a + Vec3::new(2.0, 1.0, 1.5) * cell);
        let long = cells(Vec3::ZERO, Vec3::ONE);
        assert!(
            short <= 2 + 1 + 2 + 1,
            "short segment visited {short} cells"
        );
        assert!(long >= 64, "diagonal visited {long} cells");
    }

    #[test]
    fn validate_finds_a_missing_reference() {
        let mut g = grid(soup(15, 100, 0.2), Some([4, 4, 4]));
        let (c, _) = (0..g.lattice.cell_count())
            .map(|c| (c, g.cells.len_of(c)))
            .find(|&(_, n)| n > 0)
            .expect("a non-empty cell");
        g.cells.retain_cells(|k| k != c);
        assert!(matches!(g.validate(), Err(GridDefect::Missing { .. })));
    }

    #[test]
    fn automatic_resolution_is_about_three_cells_per_triangle() {
        let g = grid(soup(16, 3000, 0.05), None);
        let cells = g.stats().cells as f64;
        assert!((cells / 9000.0 - 1.0).abs() < 0.25, "{cells} cells");
        let s = g.stats();
        assert_eq!((s.kind, s.triangles, s.subgrids), ("grid", 3000, 0));
        assert!(s.references >= 3000 && s.memory_bytes > 4 * s.references);
    }

    #[test]
    fn rejects_bad_input() {
        let bad = Triangles::new(vec![[Vec3::ZERO, Vec3::X, Vec3::splat(f32::NAN)]]);
        assert_eq!(
            UniformGrid::new(bad, &AccelConfig::default()).err(),
            Some(AccelError::NonFinite(0))
        );
        let config = AccelConfig {
            resolution: Some([4096, 4096, 4096]),
            ..AccelConfig::default()
        };
        assert!(matches!(
            UniformGrid::new(soup(1, 3, 0.1), &config).err(),
            Some(AccelError::TooManyCells { .. })
        ));
        let huge = Triangles::new(vec![[Vec3::splat(-3e38), Vec3::X, Vec3::splat(3e38)]]);
        assert_eq!(
            UniformGrid::new(huge, &AccelConfig::default()).err(),
            Some(AccelError::BoundsOverflow)
        );
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]

        #[test]
        fn random_scenes_and_rays_match_brute_force(
            seed in 0u64..1_000_000,
            n in 1usize..200,
            size in 0.01f32..0.6,
            res in proptest::option::of((1u32..12, 1u32..12, 1u32..12)),
        ) {
            let g = grid(soup(seed, n, size), res.map(|(x, y, z)| [x, y, z]));
            check(&g, seed ^ 0x5eed, 300);
        }
    }
}
