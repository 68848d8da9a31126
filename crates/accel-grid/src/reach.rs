//! Which first-level cells reach a fixed target point (a point light)
//! through empty cells only, so that an occlusion walk towards that point
//! can end in such a cell.
//!
//! A renderer casts most of its occlusion segments towards a few fixed
//! points. Nine in ten of them are unblocked and, on a grid, spend most of
//! their walk in the empty cells after the last occupied one (docs/
//! perf-notes-rays.md). For a cell `c` and target `L`, every segment that
//! starts in `c` and ends at `L` lies in the convex hull of `c` and `L`. If
//! no occupied cell other than `c` meets that hull, a walk towards `L` that
//! has finished `c` has nothing left to test. The hull is bounded slab by
//! slab along one axis (its section by a slab is bounded by a box) and each
//! box is tested with a summed-volume table of occupied cells.
//!
//! Exactness: see [`HullCells`]. The tables are built only for targets
//! near the grid, and a query uses them only when its segment ends at the
//! target to within a quarter of the grid's epsilon.

use geometry::Vec3;
use rayon::prelude::*;

use crate::lattice::Lattice;

/// At most this many bytes of reach tables per grid; targets beyond it are
/// answered by the plain walk. One byte per first-level cell and target,
/// and the build time grows alike: the garden's 21,870 cells take about
/// 5 ms of one core per target, so this budget (about 380 targets there,
/// 3,000 on the child park) bounds the tables at about two seconds of one
/// core.
const MAX_TABLE_BYTES: usize = 8 << 20;
/// A first level of fewer cells gets no tables: its walks are a few cells
/// long already, and on the gazebo scene (4 x 2 x 4 cells) the tables made
/// shadow rays 1 to 3 % slower.
const MIN_CELLS: usize = 256;
/// At most this many slab tests per target (cells times slabs): a larger
/// grid gets no tables rather than a slow build.
const MAX_SLAB_TESTS: usize = 400_000_000;

/// Counts of occupied cells in boxes of cells, by a summed-volume table.
#[derive(Clone, Debug)]
pub(crate) struct Occupancy {
    /// `sums[x + sx * (y + sy * z)]`: occupied cells with every index below
    /// `(x, y, z)`, over a table one larger than the lattice on each axis.
    sums: Vec<u32>,
    sx: usize,
    sy: usize,
}

impl Occupancy {
    /// `occupied(c)` tells whether cell `c` (linear index) holds anything.
    pub fn new(l: &Lattice, occupied: impl Fn(usize) -> bool) -> Self {
        let [rx, ry, rz] = l.res.map(|r| r as usize);
        let (sx, sy) = (rx + 1, ry + 1);
        let mut sums = vec![0u32; sx * sy * (rz + 1)];
        let at = |x: usize, y: usize, z: usize| x + sx * (y + sy * z);
        for z in 1..=rz {
            for y in 1..=ry {
                for x in 1..=rx {
                    let own =
                        u32::from(occupied(l.linear(x as u32 - 1, y as u32 - 1, z as u32 - 1)));
                    sums[at(x, y, z)] =
                        own + sums[at(x - 1, y, z)] + sums[at(x, y - 1, z)] + sums[at(x, y, z - 1)]
                            - sums[at(x - 1, y - 1, z)]
                            - sums[at(x - 1, y, z - 1)]
                            - sums[at(x, y - 1, z - 1)]
                            + sums[at(x - 1, y - 1, z - 1)];
                }
            }
        }
        Occupancy { sums, sx, sy }
    }

    /// Occupied cells with `lo[k] <= index[k] <= hi[k]` on every axis.
    pub fn count(&self, lo: [u32; 3], hi: [u32; 3]) -> u32 {
        let at = |x: u32, y: u32, z: u32| {
            self.sums[x as usize + self.sx * (y as usize + self.sy * z as usize)]
        };
        let [x0, y0, z0] = lo;
        let [x1, y1, z1] = hi.map(|h| h + 1);
        // Wrapping: the inclusion-exclusion sum is exact modulo 2^32 and
        // its intermediate values may pass through negative numbers.
        at(x1, y1, z1)
            .wrapping_sub(at(x0, y1, z1))
            .wrapping_sub(at(x1, y0, z1))
            .wrapping_sub(at(x1, y1, z0))
            .wrapping_add(at(x0, y0, z1))
            .wrapping_add(at(x0, y1, z0))
            .wrapping_add(at(x1, y0, z0))
            .wrapping_sub(at(x0, y0, z0))
    }
}

/// For one target point, per first-level cell: whether a walk towards the
/// point may end once it has finished that cell.
#[derive(Clone, Debug)]
pub(crate) struct TargetReach {
    point: Vec3,
    /// A segment counts as ending at `point` when its end is within this
    /// distance on every axis: a quarter of the grid's epsilon.
    tolerance: f32,
    /// Per first-level cell: 1 where the walk may end after the cell.
    done_after: Vec<u8>,
}

impl TargetReach {
    /// The reach tables of `targets` over first-level lattice `top` of a
    /// grid with epsilon `eps`, within the byte and work budgets. A target
    /// that does not fit, or lies farther than [`MAX_TARGET_DISTANCE`] grid
    /// extents from the grid (where the rounding of a walk's ray points
    /// grows past the epsilon), gets `None`.
    ///
    /// Subgrid cells get no tables of their own: on the child-park shadow
    /// rays they saved 0.8 % of the instructions of a query (callgrind) and
    /// quadrupled the time to make the tables.
    pub fn for_targets(
        top: &Lattice,
        occupancy: &Occupancy,
        targets: &[Vec3],
        eps: f32,
    ) -> Vec<Option<TargetReach>> {
        let cells = top.cell_count();
        let slabs = top.res.iter().copied().max().unwrap_or(1) as usize;
        let fits = cells >= MIN_CELLS && cells.saturating_mul(slabs) <= MAX_SLAB_TESTS;
        let extent = top.cell * Vec3::new(top.res[0] as f32, top.res[1] as f32, top.res[2] as f32);
        let near = |p: Vec3| {
            let reach = MAX_TARGET_DISTANCE * extent.max_element();
            p.cmpge(top.min - reach).all() && p.cmple(top.min + extent + reach).all()
        };
        // One table per target, in parallel: the garden's eight take 43 ms
        // of one core.
        targets
            .par_iter()
            .enumerate()
            .map(|(i, &p)| {
                let in_budget = fits && (i + 1).saturating_mul(cells) <= MAX_TABLE_BYTES;
                (in_budget && p.is_finite() && near(p)).then(|| TargetReach {
                    point: p,
                    tolerance: 0.25 * eps,
                    done_after: clear_cells(top, occupancy, p, eps),
                })
            })
            .collect()
    }

    /// Whether the part `t <= t_max` of the ray lies on a segment that ends
    /// at the target, so that the reach tables apply to it.
    #[inline]
    pub fn applies(&self, origin: Vec3, dir: Vec3, t_max: f32) -> bool {
        let end = origin + dir;
        // NaN-safe: a NaN end or t_max fails the comparisons.
        t_max <= 1.0 && (end - self.point).abs().max_element() <= self.tolerance
    }

    /// Clears the cells for which `divided` holds: a cell split into a
    /// subgrid tests only the subcells its ray passes, so a triangle just
    /// outside its face, over a subcell the ray did not pass, was not
    /// tested there (a ray grazing the face towards a target just beyond
    /// its plane meets it after the cell, in the shell the hull bounds
    /// leave out).
    pub fn keep_walking_after(&mut self, divided: impl Fn(usize) -> bool) {
        for (c, done) in self.done_after.iter_mut().enumerate() {
            if divided(c) {
                *done = 0;
            }
        }
    }

    /// Per first-level cell: nonzero where the walk may end after the cell.
    #[inline]
    pub fn done_after(&self) -> &[u8] {
        &self.done_after
    }

    pub fn memory_bytes(&self) -> usize {
        self.done_after.capacity()
    }
}

/// Per cell of `l`: 1 where the hull of the cell and `point` meets no
/// occupied cell away from the cell (see [`HullCells`]).
fn clear_cells(l: &Lattice, occupancy: &Occupancy, point: Vec3, eps: f32) -> Vec<u8> {
    let hull = HullCells::new(l, point, eps);
    let mut clear = vec![0u8; l.cell_count()];
    for z in 0..l.res[2] {
        for y in 0..l.res[1] {
            for x in 0..l.res[0] {
                let (lo, hi) = hull.cell_box([x, y, z]);
                // Quick accept: the hull lies in the box around the cell and
                // the target (the sky above a scene, mostly).
                let own = occupancy.count([x, y, z], [x, y, z]);
                let mut empty = hull
                    .around(lo, hi)
                    .is_some_and(|(blo, bhi)| occupancy.count(blo, bhi) == own);
                if !empty {
                    empty = true;
                    hull.for_boxes(lo, hi, |lo, hi| {
                        empty = occupancy.count(lo, hi) == 0;
                        empty
                    });
                }
                clear[l.linear(x, y, z)] = u8::from(empty);
            }
        }
    }
    clear
}

/// Targets farther than this many grid extents from the grid's box get no
/// table.
pub(crate) const MAX_TARGET_DISTANCE: f32 = 8.0;

/// Bounds, slab by slab, of the cells that the hull of a cell and the
/// target point meets away from the cell, in f64 so that the grid's
/// epsilon dominates rounding.
///
/// Why "away from the cell" is enough: the rest of a walk that has finished
/// cell `c` lies within `eps / 4` (the DDA's rounding, the segment's end
/// against the target) of the hull of `c` and the target. A triangle it
/// hits within `3 eps / 4` of `c` is stored in `c` (cells hold every
/// triangle within `eps`) and was tested there, provided `c` holds them in
/// one list (see [`TargetReach::keep_walking_after`]); any other lies within
/// `eps / 4` of a cell that the hull meets outside `c` grown by `eps / 2`,
/// so it is stored in one of the cells counted here.
struct HullCells {
    min: [f64; 3],
    cell: [f64; 3],
    res: [u32; 3],
    point: [f64; 3],
    /// Half the grid's epsilon: the shell around the cell left out.
    shell: f64,
}

impl HullCells {
    fn new(l: &Lattice, point: Vec3, eps: f32) -> Self {
        HullCells {
            min: l.min.to_array().map(f64::from),
            cell: l.cell.to_array().map(f64::from),
            res: l.res,
            point: point.to_array().map(f64::from),
            shell: 0.5 * f64::from(eps),
        }
    }

    /// Index range of the cells meeting `[a, b]` on axis `k`, or `None`
    /// when that range is empty or misses the grid.
    fn index_range(&self, k: usize, a: f64, b: f64) -> Option<(u32, u32)> {
        let lo = (a - self.min[k]) / self.cell[k];
        let hi = (b - self.min[k]) / self.cell[k];
        let last = self.res[k] - 1;
        // NaN-safe: NaN fails the test.
        if !(a <= b && hi >= 0.0 && lo < f64::from(self.res[k])) {
            return None;
        }
        // Truncation is the floor for the non-negative values kept, and
        // needs no libm call (f64::floor is one without SSE 4.1).
        let index = |v: f64| (v.max(0.0) as u32).min(last);
        Some((index(lo), index(hi)))
    }

    /// The box of cell `c`.
    fn cell_box(&self, c: [u32; 3]) -> ([f64; 3], [f64; 3]) {
        (
            std::array::from_fn(|k| self.min[k] + self.cell[k] * f64::from(c[k])),
            std::array::from_fn(|k| self.min[k] + self.cell[k] * f64::from(c[k] + 1)),
        )
    }

    /// The cells meeting the box around `lo..hi` and the target, clipped
    /// to the grid: they hold the hull.
    fn around(&self, lo: [f64; 3], hi: [f64; 3]) -> Option<([u32; 3], [u32; 3])> {
        let p = self.point;
        corners(std::array::from_fn(|k| {
            self.index_range(k, lo[k].min(p[k]), hi[k].max(p[k]))
        }))
    }

    /// Calls `f(lo, hi)` on boxes of cells (inclusive index ranges) that
    /// together hold every cell the hull of cell box `lo..hi` and the
    /// target meets outside that box grown by the shell, nearest slabs
    /// first; stops when `f` returns false.
    fn for_boxes(&self, lo: [f64; 3], hi: [f64; 3], mut f: impl FnMut([u32; 3], [u32; 3]) -> bool) {
        let p = self.point;
        // Slice along the axis on which the target is farthest from the
        // cell, in cells: the most slabs, so the tightest bounds.
        let gap = |k: usize| (lo[k] - p[k]).max(p[k] - hi[k]).max(0.0) / self.cell[k];
        let a = (0..3).fold(0, |best, k| if gap(k) > gap(best) { k } else { best });
        if gap(a) <= 0.0 {
            // The target is in the cell: so is the hull.
            return;
        }
        let (a_lo, a_hi) = (lo[a].min(p[a]), hi[a].max(p[a]));
        let Some((j0, j1)) = self.index_range(a, a_lo, a_hi) else {
            return;
        };
        let towards_hi = p[a] > hi[a];
        // Slabs in groups, nearest first: three single slabs, then groups
        // of doubling size, whose looser bounds cost little where the hull
        // has already passed everything near the cell, and keep the work per
        // cell logarithmic in the resolution.
        let mut next = 0u32;
        let mut size = 1u32;
        while next <= j1 - j0 {
            let count = size.min(j1 - j0 + 1 - next);
            let (ja, jb) = if towards_hi {
                (j0 + next, j0 + next + count - 1)
            } else {
                (j1 - next - (count - 1), j1 - next)
            };
            next += count;
            if next >= 3 {
                size *= 2;
            }
            let s0 = (self.min[a] + self.cell[a] * f64::from(ja)).max(a_lo);
            let s1 = (self.min[a] + self.cell[a] * f64::from(jb + 1)).min(a_hi);
            // A hull point with coordinate s on axis a is p + t (x - p) for
            // a point x of the cell and t = (s - p_a) / (x_a - p_a) in
            // [0, 1]; x_a - p_a keeps one sign because the gap is positive,
            // so the extremes of t and of the other coordinates are at
            // corners.
            let (t0, t1) = extremes(
                [s0, s1]
                    .into_iter()
                    .flat_map(|s| [lo[a], hi[a]].map(move |x| (s - p[a]) / (x - p[a]))),
            );
            // No NaN can arise: every input is finite (the target is
            // checked) and each divisor is at least the gap.
            let (t0, t1) = (t0.max(0.0), t1.min(1.0));
            if t0 > t1 {
                continue;
            }
            let mut section = [(s0, s1); 3];
            for k in (0..3).filter(|&k| k != a) {
                section[k] = extremes(
                    [t0, t1]
                        .into_iter()
                        .flat_map(|t| [lo[k], hi[k]].map(move |x| p[k] + t * (x - p[k]))),
                );
            }
            // A section wholly beyond the shell on some axis is tested
            // whole; otherwise its parts beyond the shell, one per side of
            // the cell (parts that overlap are counted twice, which is
            // harmless for an emptiness test).
            let beyond = (0..3)
                .any(|k| section[k].1 < lo[k] - self.shell || section[k].0 > hi[k] + self.shell);
            // On the slicing axis the group's slabs bound the range: a
            // section touching the next slab's face is that slab's business.
            let range = |i: usize, (u, v): (f64, f64)| {
                let r = self.index_range(i, u, v)?;
                if i != a {
                    return Some(r);
                }
                let r = (r.0.max(ja), r.1.min(jb));
                (r.0 <= r.1).then_some(r)
            };
            let cells =
                |part: &[(f64, f64); 3]| corners(std::array::from_fn(|i| range(i, part[i])));
            if beyond {
                if let Some((blo, bhi)) = cells(&section) {
                    if !f(blo, bhi) {
                        return;
                    }
                }
                continue;
            }
            for k in 0..3 {
                let below = (section[k].0, section[k].1.min(lo[k] - self.shell));
                let above = (section[k].0.max(hi[k] + self.shell), section[k].1);
                for side in [below, above] {
                    let mut part = section;
                    part[k] = side;
                    let Some((blo, bhi)) = cells(&part) else {
                        continue;
                    };
                    if !f(blo, bhi) {
                        return;
                    }
                }
            }
        }
    }
}

/// The box of cells with the given index range on each axis, or `None`
/// when one axis has none.
fn corners(ranges: [Option<(u32, u32)>; 3]) -> Option<([u32; 3], [u32; 3])> {
    let [Some(x), Some(y), Some(z)] = ranges else {
        return None;
    };
    Some(([x.0, y.0, z.0], [x.1, y.1, z.1]))
}

/// The smallest and largest of some values.
fn extremes(values: impl Iterator<Item = f64>) -> (f64, f64) {
    values.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    })
}

#[cfg(test)]
mod tests {
    use geometry::Aabb;
    use rand::{Rng, SeedableRng};
    use rand_pcg::Pcg64;

    use super::*;

    fn lattice() -> Lattice {
        Lattice::new(Aabb::new(Vec3::ZERO, Vec3::new(8.0, 4.0, 6.0)), [8, 4, 6])
    }

    #[test]
    fn occupancy_counts_boxes_like_a_loop() {
        let l = lattice();
        let mut rng = Pcg64::seed_from_u64(1);
        let occupied: Vec<bool> = (0..l.cell_count()).map(|_| rng.gen_bool(0.3)).collect();
        let occ = Occupancy::new(&l, |c| occupied[c]);
        for _ in 0..500 {
            let mut lo = [0u32; 3];
            let mut hi = [0u32; 3];
            for k in 0..3 {
                let a = rng.gen_range(0..l.res[k]);
                let b = rng.gen_range(0..l.res[k]);
                (lo[k], hi[k]) = (a.min(b), a.max(b));
            }
            let mut want = 0;
            for z in lo[2]..=hi[2] {
                for y in lo[1]..=hi[1] {
                    for x in lo[0]..=hi[0] {
                        want += u32::from(occupied[l.linear(x, y, z)]);
                    }
                }
            }
            assert_eq!(occ.count(lo, hi), want, "{lo:?} {hi:?}");
        }
    }

    /// The part of segment a -> b inside the closed box, as a t-range.
    fn clip(a: Vec3, b: Vec3, bx: &Aabb) -> Option<(f32, f32)> {
        let d = b - a;
        let (mut t0, mut t1) = (0.0f32, 1.0f32);
        for k in 0..3 {
            if d[k] == 0.0 {
                if a[k] < bx.min[k] || a[k] > bx.max[k] {
                    return None;
                }
                continue;
            }
            let (u, v) = ((bx.min[k] - a[k]) / d[k], (bx.max[k] - a[k]) / d[k]);
            t0 = t0.max(u.min(v));
            t1 = t1.min(u.max(v));
        }
        (t0 <= t1).then_some((t0, t1))
    }

    const EPS: f32 = 1e-3;

    /// Brute force: where the table says a walk may end after a cell, no
    /// segment from a point of that cell (its corners included) to the
    /// target meets another occupied cell outside the cell's shell. The
    /// contents of an occupied cell are taken to keep off its boundary (a
    /// triangle on a boundary is stored on both sides of it).
    fn check_against_segments(point: Vec3, seed: u64, density: f64) -> usize {
        let l = lattice();
        let mut rng = Pcg64::seed_from_u64(seed);
        let occupied: Vec<bool> = (0..l.cell_count()).map(|_| rng.gen_bool(density)).collect();
        let occ = Occupancy::new(&l, |c| occupied[c]);
        let reach = clear_cells(&l, &occ, point, EPS);
        let boxes: Vec<(usize, Aabb)> = (0..l.cell_count())
            .filter(|&o| occupied[o])
            .map(|o| {
                let [x, y, z] = [o as u32 % 8, o as u32 / 8 % 4, o as u32 / 32];
                (o, l.cell_box(x, y, z).padded(-1e-5))
            })
            .collect();
        let mut done = 0;
        for z in 0..l.res[2] {
            for y in 0..l.res[1] {
                for x in 0..l.res[0] {
                    let c = l.linear(x, y, z);
                    if reach[c] == 0 {
                        continue;
                    }
                    done += 1;
                    let b = l.cell_box(x, y, z);
                    let shell = b.padded(0.5 * EPS);
                    for i in 0..200 {
                        let from = if i < 8 {
                            let pick = |bit: usize, k: usize| {
                                if i & bit == 0 {
                                    b.min[k]
                                } else {
                                    b.max[k]
                                }
                            };
                            Vec3::new(pick(1, 0), pick(2, 1), pick(4, 2))
                        } else {
                            b.min + (b.max - b.min) * Vec3::new(rng.gen(), rng.gen(), rng.gen())
                        };
                        for (o, ob) in boxes.iter().filter(|(o, _)| *o != c) {
                            let Some((t0, t1)) = clip(from, point, ob) else {
                                continue;
                            };
                            let at = |t: f32| from + t * (point - from);
                            let in_shell =
                                |q: Vec3| q.cmpge(shell.min).all() && q.cmple(shell.max).all();
                            assert!(
                                in_shell(at(t0)) && in_shell(at(t1)),
                                "cell {c} marked done, but {from} -> {point} meets occupied cell {o}"
                            );
                        }
                    }
                }
            }
        }
        done
    }

    #[test]
    fn cells_marked_done_see_the_target_through_empty_cells() {
        let targets = [
            Vec3::new(3.3, 9.0, 2.7),    // above the grid
            Vec3::new(4.0, 2.0, 3.0),    // on a corner of eight cells
            Vec3::new(4.0, 2.5, 3.5),    // on a face
            Vec3::new(-5.0, -1.0, 20.0), // outside, below
            Vec3::new(5.5, 1.5, 2.5),    // at a cell's centre
        ];
        for (i, &p) in targets.iter().enumerate() {
            for density in [0.05, 0.2] {
                let done = check_against_segments(p, 10 + i as u64, density);
                assert!(done > 0, "no cell marked done for {p} at density {density}");
            }
        }
    }

    #[test]
    fn an_empty_grid_is_done_everywhere_and_a_full_one_only_next_to_the_target() {
        let l = lattice();
        let empty = Occupancy::new(&l, |_| false);
        let p = Vec3::new(3.5, 10.0, 2.5);
        let reach = clear_cells(&l, &empty, p, EPS);
        assert!(reach.iter().all(|&d| d == 1));
        let full = Occupancy::new(&l, |_| true);
        let reach = clear_cells(&l, &full, p, EPS);
        // Only the top layer's cell under the target reaches it directly.
        let done: Vec<usize> = (0..l.cell_count()).filter(|&c| reach[c] == 1).collect();
        assert_eq!(done, vec![l.linear(3, 3, 2)]);
    }

    #[test]
    fn small_or_far_grids_get_no_table() {
        let l = lattice();
        let occ = Occupancy::new(&l, |_| false);
        let near = Vec3::new(3.5, 10.0, 2.5);
        assert!(TargetReach::for_targets(&l, &occ, &[near], EPS)[0].is_none());
        let big = Lattice::new(Aabb::new(Vec3::ZERO, Vec3::splat(8.0)), [8, 8, 8]);
        let occ = Occupancy::new(&big, |_| false);
        let far = Vec3::new(3.5, 100.0, 2.5);
        let tables = TargetReach::for_targets(&big, &occ, &[near, far, Vec3::NAN], EPS);
        assert!(tables[0].is_some());
        assert!(tables[1].is_none() && tables[2].is_none());
    }

    #[test]
    fn the_table_applies_only_to_segments_ending_at_the_target() {
        let l = lattice();
        let occ = Occupancy::new(&l, |_| false);
        let p = Vec3::new(3.5, 10.0, 2.5);
        let reach = TargetReach {
            point: p,
            tolerance: 0.25 * EPS,
            done_after: clear_cells(&l, &occ, p, EPS),
        };
        let o = Vec3::new(1.0, 1.0, 1.0);
        assert!(reach.applies(o, p - o, 1.0 - 1e-5));
        assert!(!reach.applies(o, p - o, 1.5));
        assert!(reach.applies(o, p - o + Vec3::X * 0.2 * EPS, 1.0));
        assert!(!reach.applies(o, p - o + Vec3::X * 0.3 * EPS, 1.0));
        assert!(!reach.applies(o, Vec3::NAN, 1.0));
        assert!(!reach.applies(o, p - o, f32::NAN));
    }
}
