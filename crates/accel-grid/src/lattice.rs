//! The geometry shared by every grid level: a box cut into `res` equal cells
//! per axis, its automatic resolution, and the 3D-DDA walk of Amanatides and
//! Woo ("A Fast Voxel Traversal Algorithm for Ray Tracing", 1987).

use std::ops::ControlFlow;

use geometry::{Aabb, Ray, Vec3};

/// Relative extent below which an axis counts as flat and gets one cell:
/// cutting a sheet of paper into slices buys nothing.
const FLAT_REL: f32 = 1e-4;

/// A box cut into `res[k]` equal cells along axis k. Cell `(x, y, z)` has the
/// linear index `x + res[0] * (y + res[1] * z)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Lattice {
    pub min: Vec3,
    pub cell: Vec3,
    pub inv_cell: Vec3,
    pub res: [u32; 3],
}

/// A ray with the per-ray data every DDA step needs, computed once per query.
#[derive(Clone, Copy, Debug)]
pub(crate) struct RayData {
    pub org: Vec3,
    pub dir: Vec3,
    /// `1 / dir`, or zero on an axis where that is not finite (a zero, negative
    /// zero or subnormal component): the walk never steps along such an axis,
    /// and no `0 * inf` can turn into NaN.
    pub inv: Vec3,
    /// `1 / dir` as it is, for the box clip.
    pub inv_raw: Vec3,
}

impl RayData {
    #[inline]
    pub fn new(ray: &Ray) -> Self {
        let inv = Vec3::ONE / ray.dir;
        let keep = |v: f32| if v.is_finite() { v } else { 0.0 };
        RayData {
            org: ray.origin,
            dir: ray.dir,
            inv: Vec3::new(keep(inv.x), keep(inv.y), keep(inv.z)),
            inv_raw: inv,
        }
    }
}

/// The part of a ray's t-range that belongs to one cell.
///
/// `enter..exit` is where the DDA computed that the ray is inside the cell.
/// `lo..hi` is the same range except that the first cell of a walk starts at
/// the walk's `lo` and the last ends at its `hi`: consecutive cells share
/// their boundary value exactly, so the `lo..hi` ranges of one walk partition
/// the walk's range with neither gaps nor overlaps. A hit is owned by the one
/// cell whose `lo <= t < hi`; that is how `crossings` reports every triangle
/// once.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Span {
    pub enter: f32,
    pub exit: f32,
    pub lo: f32,
    pub hi: f32,
}

impl Lattice {
    pub fn new(bounds: Aabb, res: [u32; 3]) -> Self {
        let ext = bounds.extent();
        let n = Vec3::new(res[0] as f32, res[1] as f32, res[2] as f32);
        let cell = ext / n;
        Lattice {
            min: bounds.min,
            cell,
            inv_cell: n / ext,
            res,
        }
    }

    pub fn cell_count(&self) -> usize {
        self.res.iter().map(|&r| r as usize).product()
    }

    pub fn linear(&self, x: u32, y: u32, z: u32) -> usize {
        x as usize + self.res[0] as usize * (y as usize + self.res[1] as usize * z as usize)
    }

    pub fn cell_box(&self, x: u32, y: u32, z: u32) -> Aabb {
        let lo = self.min + self.cell * Vec3::new(x as f32, y as f32, z as f32);
        let hi = self.min + self.cell * Vec3::new((x + 1) as f32, (y + 1) as f32, (z + 1) as f32);
        Aabb::new(lo, hi)
    }

    /// The index of the cell holding `p` on each axis, clamped into the grid
    /// (points rounded just outside belong to the border cell).
    #[inline]
    pub fn clamp_index(&self, p: Vec3) -> [u32; 3] {
        let f = (p - self.min) * self.inv_cell;
        // Truncation is the floor for the non-negative values kept (and
        // needs no libm call); NaN becomes 0 like a negative value.
        let one = |v: f32, r: u32| (v.max(0.0) as u32).min(r - 1);
        [
            one(f.x, self.res[0]),
            one(f.y, self.res[1]),
            one(f.z, self.res[2]),
        ]
    }

    /// Inclusive cell index ranges on each axis of the cells meeting `b`.
    pub fn index_range(&self, b: &Aabb) -> [(u32, u32); 3] {
        let lo = self.clamp_index(b.min);
        let hi = self.clamp_index(b.max);
        [(lo[0], hi[0]), (lo[1], hi[1]), (lo[2], hi[2])]
    }

    /// Walks the cells the ray passes through for t in `enter..exit`, in
    /// order, calling `f(cell, span)` on each until it breaks. The first
    /// cell's span starts at `lo`, the last one's ends at `hi` (see [`Span`]).
    ///
    /// Every step moves one axis index one cell in the direction of travel,
    /// so the walk ends after at most `res[0] + res[1] + res[2]` cells
    /// whatever the rounding.
    #[inline]
    pub fn walk<F>(&self, ray: &RayData, outer: Span, mut f: F) -> ControlFlow<()>
    where
        F: FnMut(usize, &Span) -> ControlFlow<()>,
    {
        let start = ray.org + outer.enter * ray.dir;
        let idx = self.clamp_index(start);
        // Three named axes rather than an array indexed by the stepping
        // axis, so that the state stays in registers.
        let strides = [
            1,
            self.res[0] as isize,
            (self.res[0] * self.res[1]) as isize,
        ];
        let mut ax = Axis::new(self, ray, 0, idx[0], strides[0]);
        let mut ay = Axis::new(self, ray, 1, idx[1], strides[1]);
        let mut az = Axis::new(self, ray, 2, idx[2], strides[2]);
        let mut cell = self.linear(idx[0], idx[1], idx[2]) as isize;
        let mut span = outer;
        loop {
            let k = if ax.t_next <= ay.t_next && ax.t_next <= az.t_next {
                0
            } else if ay.t_next <= az.t_next {
                1
            } else {
                2
            };
            let (t_next, can_step) = match k {
                0 => (ax.t_next, ax.can_step()),
                1 => (ay.t_next, ay.can_step()),
                _ => (az.t_next, az.can_step()),
            };
            // NaN-safe: a NaN exit ends the walk.
            let before_exit = t_next < outer.exit;
            let last = !before_exit || !can_step;
            if last {
                span.exit = outer.exit;
                span.hi = outer.hi;
            } else {
                span.exit = t_next;
                span.hi = t_next;
            }
            f(cell as usize, &span)?;
            if last {
                return ControlFlow::Continue(());
            }
            cell += match k {
                0 => ax.advance(),
                1 => ay.advance(),
                _ => az.advance(),
            };
            // Rounding can put a boundary behind the one before it; the
            // running maximum keeps the spans ordered and contiguous.
            let t = if span.hi > span.lo { span.hi } else { span.lo };
            span.enter = t;
            span.lo = t;
        }
    }
}

/// DDA state along one axis: the next face's t, and the constants that give
/// the t of any face of this axis, so that a step touches nothing else.
#[derive(Clone, Copy, Debug)]
struct Axis {
    /// t at which the ray leaves the current cell along this axis.
    t_next: f32,
    /// Index of the face at `t_next`, as an f32 (exact: indices are far
    /// below 2^24).
    face: f32,
    /// -1, 0 (the ray does not move along this axis) or +1.
    step: f32,
    /// Face n lies at t = `t0 + n * dt`.
    t0: f32,
    dt: f32,
    /// Steps left before the last index on this axis.
    left: u32,
    /// Change of the linear cell index for one step.
    stride: isize,
}

impl Axis {
    #[inline]
    fn new(l: &Lattice, ray: &RayData, k: usize, idx: u32, stride: isize) -> Self {
        let inv = ray.inv[k];
        // The stride is signed here, not by converting `step`: a float to
        // integer conversion saturates, which costs a dozen instructions
        // per axis and subgrid.
        let (step, left, face, stride) = if inv > 0.0 {
            (1.0, l.res[k] - 1 - idx, idx + 1, stride)
        } else if inv < 0.0 {
            (-1.0, idx, idx, -stride)
        } else {
            (0.0, 0, idx, 0)
        };
        // Faces are min + n * cell; this form of their t rounds
        // differently from the cell boxes' faces by a few ulps, far inside
        // the grid's epsilon.
        let mut a = Axis {
            t_next: f32::INFINITY,
            face: face as f32,
            step,
            t0: (l.min[k] - ray.org[k]) * inv,
            dt: l.cell[k] * inv,
            left,
            stride,
        };
        if step != 0.0 {
            a.t_next = a.t0 + a.face * a.dt;
        }
        a
    }

    #[inline]
    fn can_step(&self) -> bool {
        self.left != 0
    }

    /// Moves to the next cell; returns the change of the linear cell index.
    /// Only called on an axis that moves: the others have an infinite
    /// `t_next` and are never the nearest unless all are, which ends the
    /// walk. Boundaries are recomputed from the face index each time, not
    /// accumulated, so the error does not grow along the walk.
    #[inline]
    fn advance(&mut self) -> isize {
        self.left -= 1;
        self.face += self.step;
        self.t_next = self.t0 + self.face * self.dt;
        self.stride
    }
}

/// Cells per axis for about `target` cells in a box of extent `ext`, each
/// axis proportional to its extent and within `min_axis..=max_axis`. A flat
/// axis (extent below `FLAT_REL` of `scale_ref`, the scene's largest extent)
/// gets one cell; the cell budget goes to the other axes.
pub(crate) fn auto_resolution(
    ext: Vec3,
    scale_ref: f32,
    target: f64,
    min_axis: u32,
    max_axis: u32,
) -> [u32; 3] {
    let flat = ext
        .to_array()
        .map(|e| e.is_nan() || e <= scale_ref * FLAT_REL);
    if flat.iter().all(|&f| f) || target.is_nan() || target < 1.0 {
        return [1, 1, 1];
    }
    let dims = flat.iter().filter(|&&f| !f).count() as i32;
    let volume: f64 = ext
        .to_array()
        .iter()
        .zip(flat)
        .filter(|(_, f)| !f)
        .map(|(&e, _)| e as f64)
        .product();
    let scale = (target / volume).powf(1.0 / dims as f64);
    let mut res = [1u32; 3];
    for k in 0..3 {
        if !flat[k] {
            let n = (ext[k] as f64 * scale).round();
            res[k] = n.clamp(min_axis as f64, max_axis as f64) as u32;
        }
    }
    res
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cells_walked(l: &Lattice, ray: &Ray, t0: f32, t1: f32) -> Vec<(usize, Span)> {
        let mut out = Vec::new();
        let span = Span {
            enter: t0,
            exit: t1,
            lo: t0,
            hi: t1,
        };
        let _ = l.walk(&RayData::new(ray), span, |c, s| {
            out.push((c, *s));
            ControlFlow::Continue(())
        });
        out
    }

    fn unit_lattice(n: u32) -> Lattice {
        Lattice::new(Aabb::new(Vec3::ZERO, Vec3::splat(n as f32)), [n; 3])
    }

    #[test]
    fn axis_ray_visits_cells_in_order_with_contiguous_spans() {
        let l = unit_lattice(4);
        let ray = Ray::new(Vec3::new(0.0, 0.5, 0.5), Vec3::X);
        let cells = cells_walked(&l, &ray, 0.0, 4.0);
        let ids: Vec<usize> = cells.iter().map(|c| c.0).collect();
        assert_eq!(ids, vec![0, 1, 2, 3]);
        for w in cells.windows(2) {
            assert_eq!(w[0].1.hi, w[1].1.lo);
        }
        assert_eq!(cells[0].1.lo, 0.0);
        assert_eq!(cells[3].1.hi, 4.0);
        assert!((cells[1].1.lo - 1.0).abs() < 1e-6);
    }

    #[test]
    fn negative_and_negative_zero_directions() {
        let l = unit_lattice(4);
        let ray = Ray::new(Vec3::new(3.5, 0.5, 4.0), Vec3::new(-0.0, 0.0, -1.0));
        let ids: Vec<usize> = cells_walked(&l, &ray, 0.0, 4.0)
            .iter()
            .map(|c| c.0)
            .collect();
        // x = 3, y = 0, z from 3 down to 0.
        assert_eq!(ids, vec![3 + 48, 3 + 32, 3 + 16, 3]);
    }

    #[test]
    fn diagonal_through_corners_visits_a_connected_path() {
        let l = unit_lattice(3);
        let ray = Ray::new(Vec3::ZERO, Vec3::ONE);
        let cells = cells_walked(&l, &ray, 0.0, 3.0);
        assert_eq!(cells.first().map(|c| c.0), Some(0));
        assert_eq!(cells.last().map(|c| c.0), Some(26));
        assert!(cells.len() <= 3 * 3 + 1);
    }

    #[test]
    fn zero_direction_visits_one_cell() {
        let l = unit_lattice(2);
        let ray = Ray::new(Vec3::splat(1.5), Vec3::ZERO);
        let cells = cells_walked(&l, &ray, 0.0, f32::INFINITY);
        assert_eq!(cells.len(), 1);
        assert_eq!(cells[0].0, l.linear(1, 1, 1));
    }

    #[test]
    fn auto_resolution_follows_shape_and_count() {
        let auto =
            |e: Vec3, target: f64, min: u32| auto_resolution(e, e.max_element(), target, min, 512);
        assert_eq!(auto(Vec3::ONE, 1000.0, 1), [10, 10, 10]);
        assert_eq!(auto(Vec3::new(4.0, 1.0, 1.0), 4000.0, 1), [40, 10, 10]);
        assert_eq!(auto(Vec3::new(1.0, 1.0, 0.0), 100.0, 1), [10, 10, 1]);
        assert_eq!(auto(Vec3::new(1.0, 1.0, 1e-6), 100.0, 1), [10, 10, 1]);
        assert_eq!(auto(Vec3::ONE, 1e12, 1), [512, 512, 512]);
        assert_eq!(auto(Vec3::ZERO, 100.0, 1), [1, 1, 1]);
        assert_eq!(auto(Vec3::ONE, 1.0, 2), [2, 2, 2]);
        // A sliver of a flat scene stays flat in a subgrid.
        assert_eq!(
            auto_resolution(Vec3::new(0.1, 0.1, 2e-5), 1.0, 1000.0, 2, 512),
            [32, 32, 1]
        );
    }
}
