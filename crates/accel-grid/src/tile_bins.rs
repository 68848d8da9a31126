//! First hits of a pinhole camera's rays, from the triangles binned by the
//! image tile whose view frustum they may enter.
//!
//! Camera rays are the one query whose rays are known before the render:
//! all leave the eye, and a tile's rays fill one narrow frustum. Binning
//! every triangle into the tiles it may cover, nearest first, lets a ray
//! test its tile's triangles in order and stop at the first triangle that
//! starts beyond its best hit, instead of walking the grid from the eye.
//! The answers are [`crate::Accelerator::intersect`]'s exactly (same
//! watertight test, same range, same tie rule), so an image does not change
//! by a bit; `tests/` checks that against brute force.
//!
//! Written here because it must reproduce this crate's test and tie rule
//! bit for bit, which no rasteriser or ray-tracing crate does.

use std::sync::Arc;

use geometry::{Aabb, Camera, Cutouts, PackedTriangle, Ray, Triangles, WatertightRay};
use glam::DVec3;
use rayon::prelude::*;

use crate::{Hit, Holes, Solid};

/// The tiles of a render: `[x0, x1) x [y0, y1)` in full-image pixels, cut
/// into squares of side `tile` from `(x0, y0)` (the last row and column
/// may be narrower).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TileGrid {
    pub x0: u32,
    pub y0: u32,
    pub x1: u32,
    pub y1: u32,
    pub tile: u32,
}

impl TileGrid {
    /// Its pixels tile by tile, row-major within a tile (the order a
    /// renderer of these tiles casts them in).
    pub fn pixels(&self) -> impl Iterator<Item = (u32, u32)> + '_ {
        let t = self.tile as usize;
        (self.y0..self.y1).step_by(t).flat_map(move |ty| {
            (self.x0..self.x1).step_by(t).flat_map(move |tx| {
                (ty..(ty + self.tile).min(self.y1))
                    .flat_map(move |y| (tx..(tx + self.tile).min(self.x1)).map(move |x| (x, y)))
            })
        })
    }

    fn cols(&self) -> u32 {
        (self.x1 - self.x0).div_ceil(self.tile)
    }

    fn rows(&self) -> u32 {
        (self.y1 - self.y0).div_ceil(self.tile)
    }
}

/// One triangle of a tile's bin: `lb` is at most the distance from the eye
/// of any point of it a ray from the eye can hit, and no ray through a pixel
/// point outside `[x_lo, x_hi] x [y_lo, y_hi]` (pixel coordinates, margin
/// included) hits it.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Entry {
    pub lb: f32,
    pub prim: u32,
    x_lo: f32,
    x_hi: f32,
    y_lo: f32,
    y_hi: f32,
}

impl Entry {
    /// Whether the ray through pixel point `(x, y)` may hit it.
    #[inline(always)]
    pub(crate) fn may_contain(&self, x: f32, y: f32) -> bool {
        x >= self.x_lo && x <= self.x_hi && y >= self.y_lo && y <= self.y_hi
    }
}

/// Triangles binned by the tiles of a [`TileGrid`] of one view whose
/// frusta they may enter, each bin sorted by distance from the eye: the
/// part the camera's [`TileBins`] and the lights' cube faces
/// ([`crate::LightBins`]) share.
#[derive(Debug)]
pub(crate) struct Bins {
    grid: TileGrid,
    cols: u32,
    /// Bin k is `entries[offsets[k]..offsets[k + 1]]`, tiles row-major.
    offsets: Vec<u32>,
    entries: Vec<Entry>,
}

/// The scene's triangles binned by the tiles of a [`TileGrid`] they may be
/// seen in, each bin sorted by distance from the eye.
#[derive(Debug)]
pub struct TileBins {
    bins: Bins,
    tris: Vec<PackedTriangle>,
    cutouts: Option<Arc<Cutouts>>,
}

/// The largest tile side [`TileBins::build`] coarsens to.
pub const MAX_TILE: u32 = 128;

/// The tile columns or rows a triangle may be seen in.
#[derive(Clone, Debug)]
enum Lanes {
    /// `lo..hi`.
    Range(u32, u32),
    /// Those of a triangle that reaches behind the eye (rare).
    List(Vec<u32>),
}

impl Lanes {
    fn len(&self) -> u64 {
        match self {
            Lanes::Range(lo, hi) => u64::from(hi - lo),
            Lanes::List(v) => v.len() as u64,
        }
    }

    fn for_each(&self, mut f: impl FnMut(u32)) {
        match self {
            Lanes::Range(lo, hi) => (*lo..*hi).for_each(f),
            Lanes::List(v) => v.iter().for_each(|&k| f(k)),
        }
    }
}

/// Where one triangle is binned: its entry, in every tile of `rows` x `cols`.
#[derive(Clone, Debug)]
struct Footprint {
    entry: Entry,
    cols: Lanes,
    rows: Lanes,
}

impl Footprint {
    fn tiles(&self) -> u64 {
        self.cols.len() * self.rows.len()
    }

    /// Calls `f` with the row-major index of each of its tiles.
    fn for_each_tile(&self, n_cols: u32, mut f: impl FnMut(usize)) {
        self.rows
            .for_each(|r| self.cols.for_each(|c| f((r * n_cols + c) as usize)));
    }
}

/// Fills the entry array before the counting sort writes every slot.
const PLACEHOLDER: Entry = Entry {
    lb: 0.0,
    prim: 0,
    x_lo: 0.0,
    x_hi: 0.0,
    y_lo: 0.0,
    y_hi: 0.0,
};

/// Frustum margin in pixels on every side of a tile: covers the f32
/// rounding of the rays' directions, which is far below a pixel while a
/// pixel spans at least [`MIN_PIXEL_SLOPE`].
pub(crate) const MARGIN_PX: f64 = 1.0;

/// The narrowest pixel, in slope (tangent) units, the camera's tile bins
/// accept. A unit direction in f32 is rounded by some 6e-8 in each
/// component, which moves a ray by up to about 1e-7 in slope; this keeps
/// that under a tenth of the margin. Narrower pixels (a field of view of
/// 0.05 degrees over 1024 rows) leave camera rays to the accelerator.
pub(crate) const MIN_PIXEL_SLOPE: f32 = 1e-6;

/// Relative slack of the distance bound: above the rounding of the
/// watertight test's t (a few ulps of the vertices' distance) and of the
/// rays' unit length.
const LB_SLACK: f64 = 2e-5;

impl TileBins {
    /// Bins `tris` for the rays of `camera` through the pixels of `grid`.
    /// Tiles are `grid.tile` pixels wide unless the bins would then hold
    /// more references than their budget (half a reference per pixel plus
    /// four per triangle; large triangles over a large image): the tiles
    /// double until they fit, up to
    /// 128 pixels (`MAX_TILE`). `None` if even those do not fit: the camera
    /// rays then go through the accelerator, which needs no more memory.
    /// Also `None` for a camera whose pixels are narrower than f32 ray
    /// directions resolve (`MIN_PIXEL_SLOPE`): the rounding of a ray's
    /// direction would then reach past the bins' one-pixel margin.
    #[inline(never)]
    pub fn build(tris: &Triangles, camera: &Camera, grid: TileGrid) -> Option<TileBins> {
        let _span = tracing::info_span!("tile_bins", triangles = tris.len()).entered();
        let pixel_slope = {
            let (x0, y0) = camera.slopes(0.0, 0.0);
            let (x1, y1) = camera.slopes(1.0, 1.0);
            (x1 - x0).abs().min((y1 - y0).abs())
        };
        // `!(>=)` also refuses NaN.
        let resolved = pixel_slope >= MIN_PIXEL_SLOPE;
        if !resolved {
            tracing::warn!(
                "camera rays go through the accelerator: a pixel spans {pixel_slope:.1e} \
                 in slope, finer than f32 ray directions resolve for the tile bins"
            );
            return None;
        }
        let order = distance_order(camera.eye.as_dvec3(), tris);
        let budget = Self::reference_budget(grid, tris.len());
        let Some(bins) = Bins::build(tris, &order, grid, budget, |g| View::new(camera, g)) else {
            tracing::warn!(
                "camera rays go through the accelerator: binning {} triangles would take \
                 more than {budget} references even at {MAX_TILE}-pixel tiles",
                tris.len()
            );
            return None;
        };
        Some(TileBins {
            bins,
            tris: tris.packed(),
            cutouts: tris.shared_cutouts(),
        })
    }

    /// The references the bins may hold: half a reference per pixel plus
    /// four per triangle, some ten times what the scenes shipped here need
    /// at 8-pixel tiles.
    fn reference_budget(grid: TileGrid, triangles: usize) -> u64 {
        let pixels = u64::from(grid.x1 - grid.x0) * u64::from(grid.y1 - grid.y0);
        pixels / 2 + 4 * triangles as u64
    }

    /// The side of the tiles, in pixels (the grid's, or coarser: see
    /// [`Self::build`]).
    pub fn tile(&self) -> u32 {
        self.bins.tile()
    }

    /// The nearest hit with `0 < t` of `ray`, which must be the camera's
    /// ray through image point `(x, y)` (pixels, `Camera::ray`); `None`
    /// when the point is outside the grid (the caller asks the accelerator
    /// instead). A triangle is tested only if its pixel box holds the
    /// point itself: a box around the pixel's whole square would also take
    /// the triangles that only its neighbours' rays can hit.
    #[inline]
    pub fn nearest(&self, x: f32, y: f32, ray: &Ray) -> Option<Option<Hit>> {
        if !(x >= 0.0 && y >= 0.0) {
            return None;
        }
        // Truncation is floor for these non-negative points; a point
        // rounded onto the next pixel's edge takes that pixel's tile,
        // whose bin holds every triangle its rays may hit.
        let bin = self.bins.bin(x as u32, y as u32)?;
        // Holes out of line, and before the ray's setup: tested in this
        // loop, even never, or with the setup passed on by reference, they
        // cost 30 to 50 instructions a camera ray (callgrind, child park),
        // the setup then kept in memory rather than in registers.
        if let Some(c) = self.cutouts.as_deref() {
            return Some(self.nearest_cut(bin, ray, x, y, c));
        }
        Some(self.walk(bin, ray, x, y, Solid))
    }

    /// [`Self::nearest`] for triangles with holes `cut` (cold: so that the
    /// plain walk is laid out as the likely path).
    #[cold]
    #[inline(never)]
    fn nearest_cut(&self, bin: &[Entry], ray: &Ray, x: f32, y: f32, cut: &Cutouts) -> Option<Hit> {
        self.walk(bin, ray, x, y, cut)
    }

    /// The nearest hit of `bin` for the camera ray `ray` through `(x, y)`
    /// that `holes` keeps.
    #[inline(always)]
    fn walk<H: Holes>(&self, bin: &[Entry], ray: &Ray, x: f32, y: f32, holes: H) -> Option<Hit> {
        let w = WatertightRay::new(ray);
        let mut best: Option<Hit> = None;
        for e in bin {
            // A triangle starting beyond the best hit cannot beat it or tie.
            if best.is_some_and(|b| e.lb > b.t) {
                break;
            }
            if !e.may_contain(x, y) {
                continue;
            }
            let hit = w.intersect_packed(&self.tris[e.prim as usize], 0.0, f32::INFINITY);
            if let Some(h) = hit.filter(|h| holes.keeps(e.prim, h)) {
                Hit::keep_nearest(&mut best, h, e.prim);
            }
        }
        best
    }

    /// Triangle references over all bins.
    pub fn references(&self) -> usize {
        self.bins.references()
    }
}

impl Bins {
    /// Bins the triangles of `order` (`(distance bound, prim)`, ascending)
    /// for the view `view(grid)`, doubling the tiles of `grid` while the
    /// bins would hold more than `budget` references, up to [`MAX_TILE`];
    /// `None` if even those do not fit.
    pub(crate) fn build(
        tris: &Triangles,
        order: &[(f32, u32)],
        grid: TileGrid,
        budget: u64,
        view: impl Fn(TileGrid) -> View,
    ) -> Option<Bins> {
        let mut grid = grid;
        loop {
            let view = view(grid);
            let prints: Vec<Footprint> = order
                .par_iter()
                .filter_map(|&(lb, prim)| view.footprint(lb, prim, tris.get(prim)))
                .collect();
            let refs: u64 = prints.iter().map(Footprint::tiles).sum();
            if refs <= budget {
                return Some(Self::fill(grid, view.cols, view.rows, &prints));
            }
            // Past one tile for the whole grid, coarser tiles change nothing.
            let whole = (grid.x1 - grid.x0).max(grid.y1 - grid.y0);
            if grid.tile >= MAX_TILE || grid.tile >= whole {
                return None;
            }
            grid.tile *= 2;
        }
    }

    /// The bins of `prints` (in distance order), by a counting sort on the
    /// tile that keeps each bin in distance order.
    fn fill(grid: TileGrid, cols: u32, rows: u32, prints: &[Footprint]) -> Self {
        let n_tiles = (cols * rows) as usize;
        let mut offsets = vec![0u32; n_tiles + 1];
        for p in prints {
            p.for_each_tile(cols, |t| offsets[t + 1] += 1);
        }
        for k in 0..n_tiles {
            offsets[k + 1] += offsets[k];
        }
        let mut fill = offsets.clone();
        let mut entries = vec![PLACEHOLDER; offsets[n_tiles] as usize];
        for p in prints {
            p.for_each_tile(cols, |t| {
                entries[fill[t] as usize] = p.entry;
                fill[t] += 1;
            });
        }
        Bins {
            grid,
            cols,
            offsets,
            entries,
        }
    }

    /// The bin of pixel `(px, py)`, `None` outside the grid.
    #[inline(always)]
    pub(crate) fn bin(&self, px: u32, py: u32) -> Option<&[Entry]> {
        let g = &self.grid;
        if !(g.x0..g.x1).contains(&px) || !(g.y0..g.y1).contains(&py) {
            return None;
        }
        let tile = ((py - g.y0) / g.tile * self.cols + (px - g.x0) / g.tile) as usize;
        Some(&self.entries[self.offsets[tile] as usize..self.offsets[tile + 1] as usize])
    }

    pub(crate) fn references(&self) -> usize {
        self.entries.len()
    }

    pub(crate) fn memory_bytes(&self) -> usize {
        self.entries.len() * std::mem::size_of::<Entry>()
            + self.offsets.len() * std::mem::size_of::<u32>()
    }

    pub(crate) fn tile(&self) -> u32 {
        self.grid.tile
    }
}

/// `(distance bound, prim)` of every triangle with finite vertices,
/// nearest to `eye` first (ties by id, so the order is reproducible).
pub(crate) fn distance_order(eye: DVec3, tris: &Triangles) -> Vec<(f32, u32)> {
    let mut order: Vec<(f32, u32)> = (0..tris.len() as u32)
        .into_par_iter()
        .filter_map(|prim| Some((distance_bound(eye, tris.get(prim))?, prim)))
        .collect();
    // The bounds are at least 0, where an f32's bits order as it does.
    order.par_sort_unstable_by_key(|&(lb, prim)| (u64::from(lb.to_bits()) << 32) | u64::from(prim));
    order
}

/// A lower bound on the distance from `eye` to the triangle (its box's
/// distance, less the slack); `None` for a triangle with a non-finite
/// vertex, which no ray hits.
#[inline(never)]
fn distance_bound(eye: DVec3, tri: &[glam::Vec3; 3]) -> Option<f32> {
    let b = Aabb::from_points(tri.iter().copied());
    let (lo, hi) = (b.min.as_dvec3(), b.max.as_dvec3());
    if !(lo.is_finite() && hi.is_finite()) {
        return None;
    }
    let gap = (lo - eye).max(eye - hi).max(DVec3::ZERO).length();
    let far = tri
        .iter()
        .map(|v| (v.as_dvec3() - eye).length())
        .fold(0.0, f64::max);
    Some((gap - LB_SLACK * far).max(0.0) as f32)
}

/// A pinhole view's frame in f64 and the slopes of the tile boundaries.
pub(crate) struct View {
    eye: DVec3,
    right: DVec3,
    up: DVec3,
    forward: DVec3,
    /// `sx(x) = (2 x / width - 1) * half_x`, `sy(y) = (1 - 2 y / height) * half_y`.
    half_x: f64,
    half_y: f64,
    width: f64,
    height: f64,
    grid: TileGrid,
    cols: u32,
    rows: u32,
}

/// A vertex in the camera frame: `c` across the axis being binned, `z` along
/// the view direction.
#[derive(Clone, Copy)]
struct Axial {
    c: f64,
    z: f64,
}

impl View {
    fn new(camera: &Camera, grid: TileGrid) -> View {
        let (right, up, forward) = camera.frame();
        let (sx0, sy0) = camera.slopes(0.0, 0.0);
        View {
            eye: camera.eye.as_dvec3(),
            right: right.as_dvec3(),
            up: up.as_dvec3(),
            forward: forward.as_dvec3(),
            half_x: -f64::from(sx0),
            half_y: f64::from(sy0),
            width: f64::from(camera.width()),
            height: f64::from(camera.height()),
            grid,
            cols: grid.cols(),
            rows: grid.rows(),
        }
    }

    /// A square view of `size` pixels a side with a 90-degree field of
    /// view from `eye` along `forward` (a light's cube face): the pixel
    /// point of slopes `(sx, sy)` is `((sx + 1) size / 2, (1 - sy) size / 2)`.
    pub(crate) fn face(
        eye: DVec3,
        [right, up, forward]: [DVec3; 3],
        size: u32,
        grid: TileGrid,
    ) -> View {
        View {
            eye,
            right,
            up,
            forward,
            half_x: 1.0,
            half_y: 1.0,
            width: f64::from(size),
            height: f64::from(size),
            grid,
            cols: grid.cols(),
            rows: grid.rows(),
        }
    }

    fn sx(&self, x: f64) -> f64 {
        (2.0 * x / self.width - 1.0) * self.half_x
    }

    fn sy(&self, y: f64) -> f64 {
        (1.0 - 2.0 * y / self.height) * self.half_y
    }

    /// Where the triangle `prim` (at distance at least `lb`) is binned:
    /// the tile columns and rows whose frusta it may enter, and the pixel
    /// box it may be seen in; `None` if it enters no tile.
    // Never inlined, like `distance_bound`: they run on the pool's threads,
    // where bench/lmm_instructions.sh finds them by name.
    #[inline(never)]
    fn footprint(&self, lb: f32, prim: u32, tri: &[glam::Vec3; 3]) -> Option<Footprint> {
        let rel = tri.map(|v| v.as_dvec3() - self.eye);
        let z = rel.map(|r| r.dot(self.forward));
        let tol = rel.map(|r| 1e-6 * r.length());
        // Camera rays only reach points in front of the eye.
        if (0..3).all(|i| z[i] < -tol[i]) {
            return None;
        }
        let in_front = (0..3).all(|i| z[i] > tol[i]);
        let g = self.grid;
        let xs = rel.map(|r| r.dot(self.right));
        let ys = rel.map(|r| r.dot(self.up));
        let ax = |c: [f64; 3]| [0, 1, 2].map(|i| Axial { c: c[i], z: z[i] });
        let (cols, rows, [x_lo, x_hi, y_lo, y_hi]) = if in_front {
            let (x_lo, x_hi) =
                projected_range(ax(xs), |s| (s / self.half_x + 1.0) * 0.5 * self.width);
            // sy falls with y: the largest slope is the smallest y.
            let (y_lo, y_hi) =
                projected_range(ax(ys), |s| (1.0 - s / self.half_y) * 0.5 * self.height);
            (
                range_tiles(x_lo, x_hi, g.x0, g.tile, self.cols)?,
                range_tiles(y_lo, y_hi, g.y0, g.tile, self.rows)?,
                [x_lo, x_hi, y_lo, y_hi],
            )
        } else {
            // Triangles reaching behind the eye project without bound.
            let cols = wedge_tiles(ax(xs), g.x0, g.x1, g.tile, |x| self.sx(x));
            let rows = wedge_tiles(ax(ys), g.y0, g.y1, g.tile, |y| self.sy(y));
            if cols.is_empty() || rows.is_empty() {
                return None;
            }
            let all = f64::INFINITY;
            (Lanes::List(cols), Lanes::List(rows), [-all, all, -all, all])
        };
        let entry = Entry {
            lb,
            prim,
            x_lo: x_lo as f32,
            x_hi: x_hi as f32,
            y_lo: y_lo as f32,
            y_hi: y_hi as f32,
        };
        Some(Footprint { entry, cols, rows })
    }
}

/// The pixel range `[lo, hi]` (margin included) covered by a triangle wholly
/// in front of the eye, on one axis: `to_px` maps a slope to pixels.
fn projected_range(v: [Axial; 3], to_px: impl Fn(f64) -> f64) -> (f64, f64) {
    let px = v.map(|a| to_px(a.c / a.z));
    let lo = px.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = px.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    (lo - MARGIN_PX, hi + MARGIN_PX)
}

/// The tiles of side `tile` from `origin` (`n` of them) that meet pixel
/// range `[lo, hi]`; `None` if none does.
fn range_tiles(lo: f64, hi: f64, origin: u32, tile: u32, n: u32) -> Option<Lanes> {
    let to_tile = |p: f64| ((p - f64::from(origin)) / f64::from(tile)).floor();
    let (a, b) = (to_tile(lo), to_tile(hi));
    if !(b >= 0.0 && a < f64::from(n)) {
        return None;
    }
    Some(Lanes::Range(
        a.max(0.0) as u32,
        b.min(f64::from(n - 1)) as u32 + 1,
    ))
}

/// The tiles of side `tile` over pixels `origin..end` of one axis whose
/// wedge of rays (margin included) a triangle may enter; `slope` maps a
/// pixel coordinate to the rays' slope on that axis, rising or falling.
fn wedge_tiles(
    v: [Axial; 3],
    origin: u32,
    end: u32,
    tile: u32,
    slope: impl Fn(f64) -> f64,
) -> Vec<u32> {
    let edge = |k: u32| f64::from(origin + k * tile).min(f64::from(end));
    (0..(end - origin).div_ceil(tile))
        .filter(|&k| {
            let (a, b) = (slope(edge(k) - MARGIN_PX), slope(edge(k + 1) + MARGIN_PX));
            may_enter(v, a.min(b), a.max(b))
        })
        .collect()
}

/// Whether a triangle may meet the wedge of rays with slopes in `[lo, hi]`
/// on one axis: it cannot when all its vertices lie beyond one of the
/// wedge's two planes through the eye (a point at `(c, z)` is below slope
/// s when `c < s z`). Right for vertices behind the eye too.
fn may_enter(v: [Axial; 3], lo: f64, hi: f64) -> bool {
    let below = v.iter().all(|a| a.c - lo * a.z < 0.0);
    let above = v.iter().all(|a| a.c - hi * a.z > 0.0);
    !below && !above
}

#[cfg(test)]
mod tests {
    use geometry::{Camera, Triangles, Vec3};
    use rand::Rng;

    use super::{TileBins, TileGrid};
    use crate::testutil::{closed_box, point, rng, soup};
    use crate::{Accelerator, BruteForce};

    /// Every pixel's centre and `extra` jittered samples per pixel through
    /// the bins against brute force: the same hit, bit for bit.
    fn assert_bins_agree(tris: Triangles, camera: &Camera, grid: TileGrid, seed: u64, extra: u32) {
        let brute = BruteForce::new(tris.clone());
        let bins = TileBins::build(&tris, camera, grid).expect("within the budget");
        let mut r = rng(seed);
        let mut hits = 0;
        for py in grid.y0..grid.y1 {
            for px in grid.x0..grid.x1 {
                let mut at = vec![(0.5, 0.5), (0.0, 0.0), (1.0, 1.0)];
                at.extend((0..extra).map(|_| (r.gen_range(0.0..1.0), r.gen_range(0.0..1.0))));
                for (jx, jy) in at {
                    let ray = camera.ray(px as f32 + jx, py as f32 + jy);
                    let want = brute.intersect(&ray, 0.0, f32::INFINITY);
                    let (x, y) = (px as f32 + jx, py as f32 + jy);
                    let Some(got) = bins.nearest(x, y, &ray) else {
                        // Only a corner sample on the grid's far edge lies
                        // outside it (the renderer's jitter stays below 1).
                        assert!(x >= grid.x1 as f32 || y >= grid.y1 as f32, "({x}, {y})");
                        continue;
                    };
                    assert_eq!(got, want, "pixel ({px}, {py}) + ({jx}, {jy})");
                    hits += usize::from(want.is_some());
                }
            }
        }
        assert!(hits > 0, "the camera sees nothing: the test proves nothing");
        assert!(bins
            .nearest(
                grid.x1 as f32 + 0.5,
                grid.y0 as f32 + 0.5,
                &camera.ray(0.5, 0.5)
            )
            .is_none());
    }

    fn full(camera: &Camera, tile: u32) -> TileGrid {
        TileGrid {
            x0: 0,
            y0: 0,
            x1: camera.width(),
            y1: camera.height(),
            tile,
        }
    }

    #[test]
    fn a_soup_seen_from_outside_gives_brute_forces_hits() {
        let tris = soup(11, 400, 0.2);
        let cam = Camera::look_at(
            Vec3::new(2.5, 1.8, 3.0),
            Vec3::splat(0.5),
            Vec3::Y,
            45.0,
            40,
            30,
        )
        .expect("camera");
        assert_bins_agree(tris, &cam, full(&cam, 8), 1, 2);
    }

    /// The eye inside the soup: triangles behind it, beside it and through
    /// its plane, which project without bound.
    #[test]
    fn a_soup_around_the_eye_gives_brute_forces_hits() {
        for (seed, fov) in [(2, 30.0), (3, 90.0), (4, 150.0)] {
            let tris = soup(seed, 600, 0.5);
            let cam = Camera::look_at(
                Vec3::splat(0.5),
                Vec3::new(0.9, 0.4, 0.2),
                Vec3::Y,
                fov,
                33,
                27,
            )
            .expect("camera");
            assert_bins_agree(tris, &cam, full(&cam, 5), seed, 2);
        }
    }

    /// Huge ground triangles under the camera reaching far behind it, boxes
    /// with shared edges and vertices (ties between triangles), and the eye
    /// exactly in the plane of a box face.
    #[test]
    fn a_ground_with_boxes_gives_brute_forces_hits_on_shared_edges() {
        let mut tris = vec![
            [
                Vec3::new(-1e3, 0.0, -1e3),
                Vec3::new(1e3, 0.0, -1e3),
                Vec3::new(-1e3, 0.0, 1e3),
            ],
            [
                Vec3::new(1e3, 0.0, -1e3),
                Vec3::new(1e3, 0.0, 1e3),
                Vec3::new(-1e3, 0.0, 1e3),
            ],
        ];
        let mut r = rng(5);
        for _ in 0..30 {
            let lo = point(&mut r, -4.0, 4.0) * Vec3::new(1.0, 0.0, 1.0);
            tris.extend(closed_box(lo, lo + Vec3::new(0.5, 1.0, 0.5)));
        }
        tris.extend(closed_box(
            Vec3::new(-1.0, 0.0, 5.0),
            Vec3::new(1.0, 2.0, 6.0),
        ));
        let tris = Triangles::new(tris);
        for (eye, target) in [
            (Vec3::new(0.0, 2.0, 9.0), Vec3::ZERO),
            // In the plane y = 2 of the last box's top, looking along it.
            (Vec3::new(0.0, 2.0, 7.0), Vec3::new(0.0, 2.0, 0.0)),
            (Vec3::new(0.3, 0.5, 0.2), Vec3::new(3.0, 0.2, -3.0)),
        ] {
            let cam = Camera::look_at(eye, target, Vec3::Y, 60.0, 48, 36).expect("camera");
            assert_bins_agree(tris.clone(), &cam, full(&cam, 8), 6, 1);
        }
    }

    /// Large triangles that each cover most of the image would put a
    /// reference in nearly every small tile: the tiles coarsen until the
    /// bins fit the budget, and the hits stay brute force's.
    #[test]
    fn large_overlapping_triangles_coarsen_the_tiles() {
        let mut r = rng(9);
        let tris: Vec<[Vec3; 3]> = (0..200)
            .map(|_| {
                let z = -r.gen_range(1.0..5.0);
                let o = point(&mut r, -0.2, 0.2);
                [
                    Vec3::new(-9.0, -9.0, z) + o,
                    Vec3::new(9.0, -9.0, z + 0.5) + o,
                    Vec3::new(0.0, 9.0, z - 0.5) + o,
                ]
            })
            .collect();
        let tris = Triangles::new(tris);
        let cam = Camera::look_at(Vec3::ZERO, -Vec3::Z, Vec3::Y, 60.0, 64, 48).expect("camera");
        let grid = full(&cam, 2);
        let bins = TileBins::build(&tris, &cam, grid).expect("within the budget");
        assert!(bins.tile() > 2, "tiles were not coarsened");
        let budget = TileBins::reference_budget(grid, tris.len()) as usize;
        assert!(bins.references() <= budget);
        assert_bins_agree(tris, &cam, grid, 10, 1);
    }

    /// A telescope's pixels are narrower than f32 directions resolve: no
    /// bins, and the camera rays go to the accelerator.
    #[test]
    fn pixels_finer_than_f32_directions_get_no_bins() {
        let tris = soup(3, 200, 0.2);
        let at = |vfov: f32| {
            let cam = Camera::look_at(
                Vec3::new(0.5, 0.5, 40.0),
                Vec3::splat(0.5),
                Vec3::Y,
                vfov,
                1024,
                1024,
            )
            .expect("camera");
            TileBins::build(&tris, &cam, full(&cam, 8)).is_some()
        };
        assert!(at(1.0));
        assert!(!at(0.001));
    }

    /// So many image-filling triangles that even the coarsest tiles would
    /// exceed the budget: no bins (the renderer then asks the accelerator).
    #[test]
    fn bins_over_budget_at_the_coarsest_tiles_are_not_built() {
        let big = |z: f32| {
            [
                Vec3::new(-90.0, -90.0, z),
                Vec3::new(90.0, -90.0, z),
                Vec3::new(0.0, 90.0, z),
            ]
        };
        let cam = Camera::look_at(Vec3::ZERO, -Vec3::Z, Vec3::Y, 60.0, 512, 512).expect("camera");
        let grid = full(&cam, 8);
        // 16 tiles of 128 pixels each: 16 references per triangle.
        let few = Triangles::new((0..1_000).map(|i| big(-1.0 - i as f32 * 1e-3)).collect());
        assert!(TileBins::build(&few, &cam, grid).is_some());
        let many = Triangles::new((0..20_000).map(|i| big(-1.0 - i as f32 * 1e-4)).collect());
        assert!(TileBins::build(&many, &cam, grid).is_none());
    }

    #[test]
    fn a_grids_pixels_come_once_each_tile_by_tile() {
        let g = TileGrid {
            x0: 3,
            y0: 2,
            x1: 13,
            y1: 9,
            tile: 4,
        };
        let px: Vec<(u32, u32)> = g.pixels().collect();
        let mut sorted = px.clone();
        sorted.sort_by_key(|&(x, y)| (y, x));
        let want: Vec<(u32, u32)> = (2..9).flat_map(|y| (3..13).map(move |x| (x, y))).collect();
        assert_eq!(sorted, want);
        // The first tile's 16 pixels, row by row, then the next tile's.
        assert_eq!(&px[..5], &[(3, 2), (4, 2), (5, 2), (6, 2), (3, 3)]);
        assert_eq!(px[16], (7, 2));
    }

    /// A grid that covers only part of the image, with tiles that do not
    /// divide it, bins for its own pixels only.
    #[test]
    fn a_region_grid_gives_brute_forces_hits() {
        let tris = soup(7, 300, 0.3);
        let cam = Camera::look_at(
            Vec3::new(0.5, 0.5, 2.5),
            Vec3::splat(0.5),
            Vec3::Y,
            50.0,
            64,
            48,
        )
        .expect("camera");
        let grid = TileGrid {
            x0: 13,
            y0: 7,
            x1: 50,
            y1: 31,
            tile: 6,
        };
        assert_bins_agree(tris, &cam, grid, 8, 2);
    }
}
