//! Shadow rays towards point lights, answered from the triangles binned by
//! the tiles of each light's six cube faces.
//!
//! All the shadow rays of a point light meet at the light, as all camera
//! rays meet at the eye: seen from the light, a segment is one direction,
//! and only the triangles binned for that direction's tile, nearer to the
//! light than the segment's far end, can block it. [`WithLightBins`] puts
//! this in front of any accelerator for the segments of
//! [`Accelerator::occluded_towards`]; every other query goes to the
//! accelerator.
//!
//! The answers are the accelerator's exactly: the same watertight test on
//! the same ray and range, offered every triangle that test could report.
//! A triangle hit at X lies, seen from the light, within a rounding of the
//! segment's own direction, as the segment's line passes within a rounding
//! of the light: [`MISS`] of the segment's length at most, or the
//! accelerator answers. The bins' one-pixel margin holds that (at most
//! 0.31 pixel) and the watertight test's own f32 slack (a fraction of a
//! pixel) whenever X is at least a multiple of the miss away from the
//! light; the triangles nearer than that to the light, in a short list
//! nearest first, are tested too.
//!
//! A light's bins are built with the wrapper, or during the render once
//! it has been asked enough segments towards that light to pay for them
//! ([`Binning::After`]): the renderer knows how many rays a hard shadow
//! casts, but not how many light points LMM will touch. Since the
//! answers are the accelerator's, when the bins arrive changes nothing.
//!
//! Written here for the reason [`crate::TileBins`] is: it must reproduce
//! this crate's test bit for bit.

use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, OnceLock};

use geometry::{Cutouts, PackedTriangle, Ray, Triangles, Vec3, WatertightRay};
use glam::DVec3;
use rayon::prelude::*;

use crate::tile_bins::{distance_order, Bins, TileGrid, View, MARGIN_PX};
use crate::{with_holes, AccelStats, Accelerator, Crossing, Hit, Holes};

/// Face pixels per tile side: as the camera's bins, the pixel boxes of the
/// entries then prefilter within a tile.
const FACE_TILE: u32 = 8;

/// How far a segment's line may pass from the light, relative to the
/// segment's length: twice what `Ray::segment` leaves (half an ulp of the
/// direction per coordinate, 1.03e-7 of the length).
const MISS: f64 = 2e-7;

/// A point seen off a segment's direction by `MISS` length / distance
/// radians moves by sqrt(6) / 2 face pixels per radian and pixel of face
/// (the slopes' derivatives at a face's corner): triangles nearer to the
/// light than `near_factor = sqrt(6) / 2 size MISS / NEAR_SHIFT` times
/// the segment's length (some 8e-4 at 1,024 pixels) could move by more
/// than this part of a pixel and are tested from the near list.
const NEAR_SHIFT: f64 = 0.31;

/// A light with more triangles within the near distance of its longest
/// segment (a light inside a finely meshed lamp, or a large ground that
/// makes every segment long) is not binned: short segments still test
/// only their own near triangles, but the list would have no bound.
const MAX_NEAR: usize = 4096;

/// The bytes all lights' bins may hold together: past it, further lights
/// are not binned and their shadow rays go to the accelerator.
pub const MAX_BYTES: usize = 200 << 20;

/// The largest face tiles a side [`LightBins::build`] takes (a face's tile
/// count must stay far inside `u32`).
pub const MAX_FACE_TILES: u32 = 1024;

/// When a target of [`WithLightBins`] gets its bins.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Binning {
    /// Never: its segments go to the accelerator.
    Never,
    /// When the wrapper is built.
    Now,
    /// Once `asked` of its segments have been asked, for targets whose
    /// number of segments is not known in advance: those first segments
    /// go to the accelerator, and the one that completes the count builds
    /// the bins while other threads go on through the accelerator. With a
    /// [`WorkProgress`] ([`WithLightBins::with_progress`]), only if at
    /// least `more` further segments are expected at the rate so far;
    /// else the count starts again. The answers are the same either way,
    /// so when the bins arrive changes no result.
    After { asked: u64, more: u64 },
}

/// How much of the work that asks the segments is done, in any unit (a
/// renderer's pixels): lets a light binned late ([`Binning::After`])
/// foresee how many segments are still to come.
#[derive(Debug, Default)]
pub struct WorkProgress {
    done: AtomicU64,
    total: AtomicU64,
}

impl WorkProgress {
    /// Starts over with `total` units to do.
    pub fn start(&self, total: u64) {
        self.done.store(0, Ordering::Relaxed);
        self.total.store(total, Ordering::Relaxed);
    }

    pub fn advance(&self, units: u64) {
        self.done.fetch_add(units, Ordering::Relaxed);
    }

    /// Whether at least `more` segments are expected after `asked` at the
    /// rate so far; yes while nothing is done (the first units are under
    /// way, and asked so many already).
    fn expects(&self, asked: u64, more: u64) -> bool {
        let (done, total) = (
            self.done.load(Ordering::Relaxed),
            self.total.load(Ordering::Relaxed),
        );
        if done == 0 {
            return true;
        }
        let left = total.saturating_sub(done);
        u128::from(asked) * u128::from(left) >= u128::from(more) * u128::from(done)
    }
}

/// The lights' bins: per binned light (an accelerator target), six faces
/// of `face_tiles` x `face_tiles` tiles.
#[derive(Debug)]
pub struct LightBins {
    lights: Vec<LightSlot>,
    tris: Vec<PackedTriangle>,
    cutouts: Option<Arc<Cutouts>>,
    face_tiles: u32,
    /// When each target is binned (by index; missing ones are not).
    plan: Vec<Binning>,
    /// The bytes of all lights' bins so far, and the most they may hold:
    /// a light binned late is built only while the total is under it.
    bytes: AtomicUsize,
    cap: usize,
    progress: Option<Arc<WorkProgress>>,
}

/// One light's bins, built at most once (`None` inside: it was not
/// binned), and the count of segments still to come before they are.
#[derive(Debug)]
struct LightSlot {
    faces: OnceLock<Option<LightFaces>>,
    countdown: AtomicU64,
    /// Segments asked and not answered by bins.
    asked: AtomicU64,
    at: Vec3,
}

impl LightSlot {
    fn done(faces: Option<LightFaces>, at: Vec3) -> Self {
        LightSlot {
            faces: OnceLock::from(faces),
            countdown: AtomicU64::new(0),
            asked: AtomicU64::new(0),
            at,
        }
    }

    /// Considered for its bins at the `segments`-th unanswered segment
    /// (the first for 0).
    fn after(segments: u64, at: Vec3) -> Self {
        LightSlot {
            faces: OnceLock::new(),
            countdown: AtomicU64::new(segments.max(1)),
            asked: AtomicU64::new(0),
            at,
        }
    }

    fn built(&self) -> Option<&LightFaces> {
        self.faces.get()?.as_ref()
    }
}

#[derive(Debug)]
struct LightFaces {
    at: DVec3,
    /// Face `2 axis + (direction < 0)`; `None` when its bins would exceed
    /// the budget (its segments go to the accelerator).
    faces: [Option<Bins>; 6],
    /// The triangles within `near_factor` times the light's reach,
    /// `(distance bound, prim)` nearest first: a segment tests those
    /// within `near_factor` times its own length, which the faces' margin
    /// may miss.
    near: Vec<(f32, u32)>,
    near_factor: f32,
    /// How far `near` reaches: a segment whose own near distance is
    /// farther (one from beyond the scene's box, as light points in the
    /// lattice's padding may be) is the accelerator's.
    near_radius: f32,
    /// Face pixels per side.
    size: u32,
}

impl LightBins {
    /// Bins `tris` for segments towards each light `i` of `targets` with
    /// `binned[i]`: six faces of `face_tiles` tiles a side per light (the
    /// tiles coarsen per face when its references would exceed four per
    /// triangle plus two per tile), until all lights' bins reach
    /// 200 MiB (`MAX_BYTES`).
    pub fn build(
        tris: &Triangles,
        targets: &[Vec3],
        binned: &[bool],
        face_tiles: u32,
    ) -> LightBins {
        let plan: Vec<Binning> = binned
            .iter()
            .map(|&b| if b { Binning::Now } else { Binning::Never })
            .collect();
        Self::planned(tris, targets, &plan, face_tiles)
    }

    /// [`Self::build`] with each target's [`Binning`]: targets binned
    /// later are built by [`Self::count_unanswered`].
    fn planned(tris: &Triangles, targets: &[Vec3], plan: &[Binning], face_tiles: u32) -> Self {
        let threads = rayon::current_num_threads();
        Self::build_capped(tris, targets, plan, face_tiles, MAX_BYTES, threads)
    }

    /// [`Self::planned`] with a budget of `cap` bytes, at most `threads`
    /// lights at a time (tests fix both).
    fn build_capped(
        tris: &Triangles,
        targets: &[Vec3],
        plan: &[Binning],
        face_tiles: u32,
        cap: usize,
        threads: usize,
    ) -> LightBins {
        let _span = tracing::info_span!("light_bins", lights = targets.len()).entered();
        let face_tiles = face_tiles.clamp(1, MAX_FACE_TILES);
        let when = |i: usize| plan.get(i).copied().unwrap_or(Binning::Never);
        let wanted = |i: usize| when(i) == Binning::Now;
        let (mut total, mut largest) = (0usize, 0usize);
        let mut lights: Vec<Option<LightFaces>> = Vec::with_capacity(targets.len());
        // Several lights at a time: each light's sort and fills run on one
        // thread, so lights side by side keep the pool busy. A batch is at
        // most what the budget left holds of the largest light so far
        // (one light while none is known), so that it passes the budget by
        // at most one light's bins.
        let mut next = 0;
        while next < targets.len() {
            let room = cap.saturating_sub(total);
            let batch = match largest {
                0 => 1,
                l => (room / l).clamp(1, threads.max(1)),
            };
            let end = (next + batch).min(targets.len());
            let over = total >= cap;
            let built: Vec<Option<LightFaces>> = (next..end)
                .into_par_iter()
                .map(|i| {
                    let build = wanted(i) && !over;
                    build
                        .then(|| LightFaces::build(tris, targets[i].as_dvec3(), face_tiles, i))
                        .flatten()
                })
                .collect();
            for i in (next..end).filter(|&i| over && wanted(i)) {
                warn_over_budget(i, cap);
            }
            for l in built.iter().flatten() {
                total += l.memory_bytes();
                largest = largest.max(l.memory_bytes());
            }
            lights.extend(built);
            next = end;
        }
        let lights = lights
            .into_iter()
            .zip(targets)
            .enumerate()
            .map(|(i, (faces, &at))| match when(i) {
                Binning::After { asked, .. } => LightSlot::after(asked, at),
                Binning::Now | Binning::Never => LightSlot::done(faces, at),
            })
            .collect();
        LightBins {
            lights,
            tris: tris.packed(),
            cutouts: tris.shared_cutouts(),
            face_tiles,
            plan: plan.to_vec(),
            bytes: AtomicUsize::new(total),
            cap,
            progress: None,
        }
    }

    /// Lights with bins.
    pub fn lights_binned(&self) -> usize {
        self.lights.iter().filter_map(LightSlot::built).count()
    }

    /// Lights with bins or still to get them ([`Binning::After`]): while
    /// there are none, the wrapper only costs a copy of the triangles.
    pub fn lights_binned_or_due(&self) -> usize {
        let due = |s: &&LightSlot| s.faces.get().is_none_or(Option::is_some);
        self.lights.iter().filter(due).count()
    }

    /// Counts a segment towards `light` that the bins did not answer; the
    /// one that completes a [`Binning::After`] count builds that light's
    /// bins from `tris`, the triangles of the build. Only the thread that
    /// completes the count builds (others find the bins missing, not
    /// locked), so the build never waits on itself.
    #[cold]
    #[inline(never)]
    fn count_unanswered(&self, light: usize, tris: &Triangles) {
        let Some(slot) = self.lights.get(light) else {
            return;
        };
        if slot.faces.get().is_some() {
            return;
        }
        let asked = slot.asked.fetch_add(1, Ordering::Relaxed) + 1;
        // Past 1 the count wraps below zero and never completes again.
        if slot.countdown.fetch_sub(1, Ordering::Relaxed) != 1 {
            return;
        }
        if let (Some(work), Some(&Binning::After { asked: n, more })) =
            (&self.progress, self.plan.get(light))
        {
            if !work.expects(asked, more) {
                slot.countdown.store(n.max(1), Ordering::Relaxed);
                return;
            }
        }
        slot.faces.get_or_init(|| {
            let _span = tracing::info_span!("light_bins_late", light).entered();
            if self.bytes.load(Ordering::Relaxed) >= self.cap {
                warn_over_budget(light, self.cap);
                return None;
            }
            let faces = LightFaces::build(tris, slot.at.as_dvec3(), self.face_tiles, light)?;
            self.bytes
                .fetch_add(faces.memory_bytes(), Ordering::Relaxed);
            Some(faces)
        });
    }

    /// Whether the segment `ray` with `t_min < t < t_max` towards light
    /// `light` is blocked, `None` when it is not one these bins answer
    /// (unknown light, a range beyond the segment, a line that misses the
    /// light, a face without bins): the accelerator answers it then.
    #[inline]
    pub fn occluded(&self, light: usize, ray: &Ray, t_min: f32, t_max: f32) -> Option<bool> {
        let l = self.lights.get(light)?.built()?;
        if !(t_min >= 0.0 && t_max <= 1.0) {
            return None;
        }
        let dir = ray.dir.as_dvec3();
        let miss = ray.origin.as_dvec3() + dir - l.at;
        // Squared, both sides: no root. A NaN miss is not within it either.
        let within = miss.length_squared() <= MISS * MISS * dir.length_squared();
        if !within {
            return None;
        }
        let len = ray.dir.length();
        let near = l.near_factor * len;
        if near > l.near_radius {
            return None;
        }
        let (face, x, y) = l.project(-ray.dir)?;
        let bins = l.faces[face].as_ref()?;
        // On the face's edge (a slope of exactly 1) the point is in the
        // last tile, which holds what lies beyond the edge; the pixel box
        // test keeps the point itself.
        let last = l.size - 1;
        let bin = bins.bin((x as u32).min(last), (y as u32).min(last))?;
        let w = WatertightRay::new(ray);
        // A hit lies within the segment's length (plus the line's miss) of
        // the light; triangles starting beyond cannot block it.
        let reach = len * (1.0 + 1e-5 + MISS as f32);
        let blocked = with_holes!(self.cutouts.as_deref(), |holes| {
            let hits = |p: u32| holes.blocks(&w, &self.tris[p as usize], p, t_min, t_max);
            let mut close = l.near.iter().take_while(|&&(lb, _)| lb < near);
            close.any(|&(_, p)| hits(p))
                || bin
                    .iter()
                    .take_while(|e| e.lb <= reach)
                    .any(|e| e.may_contain(x, y) && hits(e.prim))
        });
        Some(blocked)
    }

    /// Triangle references over all lights' faces.
    pub fn references(&self) -> usize {
        self.lights
            .iter()
            .filter_map(LightSlot::built)
            .map(LightFaces::references)
            .sum()
    }

    /// Faces (over all lights) that were not binned, over budget.
    #[cfg(test)]
    fn faces_unbinned(&self) -> usize {
        let faces = self.lights.iter().filter_map(LightSlot::built);
        faces
            .map(|l| l.faces.iter().filter(|f| f.is_none()).count())
            .sum()
    }

    /// Bytes held: the lights' bins and the packed triangles.
    pub fn memory_bytes(&self) -> usize {
        let lights: usize = self
            .lights
            .iter()
            .filter_map(LightSlot::built)
            .map(LightFaces::memory_bytes)
            .sum();
        lights + self.tris.len() * std::mem::size_of::<PackedTriangle>()
    }
}

impl LightFaces {
    fn references(&self) -> usize {
        let binned: usize = self.faces.iter().flatten().map(Bins::references).sum();
        binned + self.near.len()
    }

    fn memory_bytes(&self) -> usize {
        let binned: usize = self.faces.iter().flatten().map(Bins::memory_bytes).sum();
        binned + self.near.len() * std::mem::size_of::<(f32, u32)>()
    }

    /// The faces of light `light` at `at`; `None` for a light or scene
    /// that is not finite, or one with more than [`MAX_NEAR`] near
    /// triangles (said in a warning).
    fn build(tris: &Triangles, at: DVec3, face_tiles: u32, light: usize) -> Option<LightFaces> {
        if !at.is_finite() {
            return None;
        }
        let b = tris.bounds();
        let (lo, hi) = (b.min.as_dvec3(), b.max.as_dvec3());
        let reach = (lo - at).abs().max((hi - at).abs()).length();
        if !reach.is_finite() {
            return None;
        }
        let size = face_tiles * FACE_TILE;
        let near_factor = 0.5 * 6f64.sqrt() * f64::from(size) * MISS / NEAR_SHIFT;
        // Every segment from the scene is at most `reach` long; the slack
        // covers the offset origins just outside its box.
        let near_radius = 1.01 * near_factor * reach;
        let order = distance_order(at, tris);
        let near = &order[..order.partition_point(|&(lb, _)| f64::from(lb) < near_radius)];
        if near.len() > MAX_NEAR {
            tracing::warn!(
                "light {light}'s shadow rays go through the accelerator: {} triangles lie \
                 within {near_radius:.3e} of it (binned lights allow {MAX_NEAR})",
                near.len()
            );
            return None;
        }
        let grid = TileGrid {
            x0: 0,
            y0: 0,
            x1: size,
            y1: size,
            tile: FACE_TILE,
        };
        let budget = 4 * order.len() as u64 + 2 * u64::from(face_tiles).pow(2);
        // Cone planes tilted out by two pixels at the face's edge: past
        // the margin of the bins and the line tolerance of the queries.
        let slope = 1.0 + 4.0 * MARGIN_PX / f64::from(size);
        let faces = std::array::from_fn(|face| {
            let frame = face_frame(face);
            let seen: Vec<(f32, u32)> = order
                .par_iter()
                .copied()
                .filter(|&(_, p)| may_touch_face(frame, tris.get(p), at, slope))
                .collect();
            Bins::build(tris, &seen, grid, budget, |g| {
                View::face(at, frame, size, g)
            })
        });
        Some(LightFaces {
            at,
            faces,
            near: near.to_vec(),
            near_factor: near_factor as f32,
            near_radius: near_radius as f32,
            size,
        })
    }

    /// The face and the face pixel point that direction `d` (from the
    /// light) passes through; `None` for a zero or non-finite `d`.
    #[inline(always)]
    fn project(&self, d: Vec3) -> Option<(usize, f32, f32)> {
        let a = d.abs();
        let axis = if a.x >= a.y && a.x >= a.z {
            0
        } else if a.y >= a.z {
            1
        } else {
            2
        };
        let along = a[axis];
        if !(along > 0.0 && along < f32::INFINITY) {
            return None;
        }
        let face = 2 * axis + usize::from(d[axis] < 0.0);
        let half = 0.5 * self.size as f32;
        let (sx, sy) = (d[(axis + 1) % 3] / along, d[(axis + 2) % 3] / along);
        Some((face, (sx + 1.0) * half, (1.0 - sy) * half))
    }
}

fn warn_over_budget(light: usize, cap: usize) {
    tracing::warn!(
        "light {light}'s shadow rays go through the accelerator: the lights binned before it \
         fill the light bins' budget of {cap} bytes"
    );
}

/// Whether a triangle may reach into the cone of directions from `at` of
/// the face with frame `[right, up, forward]`, widened to slopes up to
/// `slope`: it cannot when all its vertices lie beyond one of the cone's
/// four planes through `at` (right for vertices behind the light too).
/// Spares most triangles the full footprint on the faces they are not
/// seen on.
fn may_touch_face(
    [right, up, forward]: [DVec3; 3],
    tri: &[Vec3; 3],
    at: DVec3,
    slope: f64,
) -> bool {
    let rel = tri.map(|v| v.as_dvec3() - at);
    let z = rel.map(|r| slope * r.dot(forward));
    [right, up].into_iter().all(|across| {
        let c = rel.map(|r| r.dot(across));
        let above = (0..3).all(|i| c[i] > z[i]);
        let below = (0..3).all(|i| c[i] < -z[i]);
        !above && !below
    })
}

/// Face `2 axis + (direction < 0)`: right, up and forward, where right and
/// up are the next two axes (a face need not be right-handed; the query
/// projects with the same frame).
fn face_frame(face: usize) -> [DVec3; 3] {
    let axis = face / 2;
    let unit = |k: usize| DVec3::from_array(std::array::from_fn(|i| f64::from(u8::from(i == k))));
    let sign = if face % 2 == 0 { 1.0 } else { -1.0 };
    [
        unit((axis + 1) % 3),
        unit((axis + 2) % 3),
        sign * unit(axis),
    ]
}

/// An accelerator whose segments towards its targets go through
/// [`LightBins`] (built for the targets given to `set_targets`); every
/// other query, and every segment the bins do not answer, goes to `inner`.
#[derive(Debug)]
pub struct WithLightBins {
    inner: Box<dyn Accelerator>,
    bins: LightBins,
}

impl WithLightBins {
    /// `inner` with bins of `face_tiles` tiles a face side for each target
    /// `i` when `plan[i]` says; `inner` is given all of `targets`. A later
    /// `set_targets` bins the new targets of the same indices by the same
    /// plan.
    pub fn new(
        mut inner: Box<dyn Accelerator>,
        targets: &[Vec3],
        plan: &[Binning],
        face_tiles: u32,
    ) -> Self {
        inner.set_targets(targets);
        let bins = LightBins::planned(inner.triangles(), targets, plan, face_tiles);
        WithLightBins { inner, bins }
    }

    pub fn bins(&self) -> &LightBins {
        &self.bins
    }

    /// Lets lights binned late foresee their segments from `progress`
    /// ([`Binning::After`]).
    pub fn with_progress(mut self, progress: Arc<WorkProgress>) -> Self {
        self.bins.progress = Some(progress);
        self
    }

    /// The wrapped accelerator, with its targets (when no light could be
    /// binned, the wrapper only costs the triangles' copy).
    pub fn into_inner(self) -> Box<dyn Accelerator> {
        self.inner
    }
}

impl Accelerator for WithLightBins {
    fn triangles(&self) -> &Triangles {
        self.inner.triangles()
    }

    fn intersect(&self, ray: &Ray, t_min: f32, t_max: f32) -> Option<Hit> {
        self.inner.intersect(ray, t_min, t_max)
    }

    fn occluded(&self, ray: &Ray, t_min: f32, t_max: f32) -> bool {
        self.inner.occluded(ray, t_min, t_max)
    }

    fn set_targets(&mut self, targets: &[Vec3]) {
        self.inner.set_targets(targets);
        let (plan, tiles) = (std::mem::take(&mut self.bins.plan), self.bins.face_tiles);
        let progress = self.bins.progress.take();
        self.bins = LightBins::planned(self.inner.triangles(), targets, &plan, tiles);
        self.bins.progress = progress;
    }

    #[inline]
    fn occluded_towards(&self, ray: &Ray, t_min: f32, t_max: f32, target: usize) -> bool {
        if let Some(blocked) = self.bins.occluded(target, ray, t_min, t_max) {
            return blocked;
        }
        self.bins.count_unanswered(target, self.inner.triangles());
        self.inner.occluded_towards(ray, t_min, t_max, target)
    }

    fn crossings(&self, ray: &Ray, t_min: f32, t_max: f32, visit: &mut dyn FnMut(u32, Crossing)) {
        self.inner.crossings(ray, t_min, t_max, visit);
    }

    fn count_crossings(&self, ray: &Ray, t_min: f32, t_max: f32) -> u32 {
        self.inner.count_crossings(ray, t_min, t_max)
    }

    fn stats(&self) -> AccelStats {
        let mut s = self.inner.stats();
        s.light_bin_references = self.bins.references();
        s.memory_bytes += self.bins.memory_bytes();
        s
    }
}

#[cfg(test)]
mod tests {
    use geometry::{Ray, Triangles, Vec3};
    use rand::Rng;
    use rayon::prelude::*;

    use std::sync::Arc;

    use super::{Binning, LightBins, WithLightBins, WorkProgress};
    use crate::testutil::{closed_box, point, rng, soup, vertex_or_midpoint};
    use crate::{build_accelerator, AccelConfig, AccelKind, Accelerator, BruteForce};

    /// The far end of the renderer's shadow segments.
    const END: f32 = 1.0 - 1e-5;

    /// Segments towards each light from random points, scene vertices and
    /// edge midpoints, and points on the face edges' diagonal directions,
    /// over three ranges: the bins' answer, when they give one, is brute
    /// force's; they give one for nearly all, and both answers occur.
    fn assert_segments_agree(tris: &Triangles, lights: &[Vec3], face_tiles: u32, seed: u64) {
        let brute = BruteForce::new(tris.clone());
        let bins = LightBins::build(tris, lights, &vec![true; lights.len()], face_tiles);
        let mut r = rng(seed);
        let (mut asked, mut answered, mut blocked) = (0, 0, 0);
        for (i, &light) in lights.iter().enumerate() {
            for k in 0..600 {
                let origin = match k % 3 {
                    0 => point(&mut r, -0.2, 1.2),
                    1 => vertex_or_midpoint(&mut r, tris),
                    // Directions from the light with two equal components:
                    // on the edge between two faces.
                    _ => {
                        let s = r.gen_range(-0.7f32..0.7);
                        let z = r.gen_range(-0.7f32..0.7);
                        let v = [Vec3::new(s, s, z), Vec3::new(z, s, -s), Vec3::new(s, z, s)];
                        light + v[k % 9 / 3]
                    }
                };
                let ray = Ray::segment(origin, light);
                for (t0, t1) in [(0.0, END), (0.0, 1.0), (0.4, 0.9)] {
                    let want = brute.occluded(&ray, t0, t1);
                    asked += 1;
                    if let Some(got) = bins.occluded(i, &ray, t0, t1) {
                        assert_eq!(got, want, "light {i} from {origin:?}, t in ({t0}, {t1})");
                        answered += 1;
                        blocked += usize::from(got);
                    }
                }
            }
        }
        assert!(
            answered * 100 >= asked * 95,
            "{answered} of {asked} answered"
        );
        assert!(
            blocked > 0 && blocked < answered,
            "{blocked} of {answered} blocked"
        );
    }

    #[test]
    fn segments_towards_lights_in_and_around_a_soup_are_brute_forces() {
        let tris = soup(21, 500, 0.25);
        let lights = [
            Vec3::new(0.5, 0.5, 0.5),
            Vec3::new(0.13, 0.9, 0.31),
            Vec3::new(2.0, 3.0, -1.5),
        ];
        for (face_tiles, seed) in [(1, 1), (6, 2), (32, 3)] {
            assert_segments_agree(&tris, &lights, face_tiles, seed);
        }
    }

    /// Segments from beyond the scene's box (light points in the lattice's
    /// padding, at coarse meshes several times the light's reach): the
    /// near list does not reach as far as their near distance, so the bins
    /// leave them to the accelerator rather than answer without it.
    #[test]
    fn segments_from_far_outside_the_scene_go_to_the_accelerator() {
        let tris = soup(5, 200, 0.25);
        let light = Vec3::new(0.5, 0.5, 0.5);
        let bins = LightBins::build(&tris, &[light], &[true], 4);
        let brute = BruteForce::new(tris.clone());
        for far in [Vec3::new(-4.0, 0.5, 0.5), Vec3::new(0.5, 6.0, -3.0)] {
            let ray = Ray::segment(far, light);
            assert_eq!(bins.occluded(0, &ray, 0.0, END), None, "{far}");
        }
        // Just outside the box they still answer, and as brute force does.
        let near = Ray::segment(Vec3::new(1.001, 0.5, 0.5), light);
        assert_eq!(
            bins.occluded(0, &near, 0.0, END),
            Some(brute.occluded(&near, 0.0, END))
        );
    }

    /// A ground reaching far beyond the lights, closed boxes with shared
    /// edges, a light exactly on a box's top (its triangles are near the
    /// light) and one in the plane of a box face.
    #[test]
    fn segments_over_a_ground_with_boxes_are_brute_forces() {
        let mut tris = vec![
            [
                Vec3::new(-1e2, 0.0, -1e2),
                Vec3::new(1e2, 0.0, -1e2),
                Vec3::new(-1e2, 0.0, 1e2),
            ],
            [
                Vec3::new(1e2, 0.0, -1e2),
                Vec3::new(1e2, 0.0, 1e2),
                Vec3::new(-1e2, 0.0, 1e2),
            ],
        ];
        let mut r = rng(4);
        for _ in 0..40 {
            let lo = point(&mut r, 0.0, 1.0) * Vec3::new(1.0, 0.0, 1.0);
            tris.extend(closed_box(lo, lo + Vec3::new(0.1, 0.3, 0.1)));
        }
        tris.extend(closed_box(
            Vec3::new(0.4, 0.0, 0.4),
            Vec3::new(0.6, 0.5, 0.6),
        ));
        let tris = Triangles::new(tris);
        let lights = [
            Vec3::new(0.5, 1.5, 0.5),
            Vec3::new(0.5, 0.5, 0.5),
            Vec3::new(0.6, 0.25, 0.9),
        ];
        let bins = LightBins::build(&tris, &lights, &[true; 3], 16);
        assert!(
            !bins.lights[1].built().expect("binned").near.is_empty(),
            "the light on the box has no near triangles: the test misses that path"
        );
        assert_segments_agree(&tris, &lights, 16, 5);
    }

    /// Segments whose far end misses the light by up to [`super::MISS`]
    /// of their length (the worst the bins accept), from points in every
    /// direction and on
    /// the faces' edges and corners (two or three equal components): still
    /// brute force's answers.
    #[test]
    fn segments_missing_the_light_by_the_tolerance_are_brute_forces() {
        let tris = soup(50, 800, 0.15);
        let light = Vec3::new(0.45, 0.55, 0.5);
        let bins = LightBins::build(&tris, &[light], &[true], 32);
        let brute = BruteForce::new(tris.clone());
        let mut r = rng(51);
        let (mut answered, mut blocked) = (0, 0);
        for k in 0..6000 {
            let s = r.gen_range(-0.6f32..0.6);
            let t = r.gen_range(-0.6f32..0.6);
            let d = match k % 4 {
                0 => point(&mut r, -0.6, 0.6),
                1 => Vec3::new(s, s, t),
                2 => Vec3::new(s, -s, s),
                _ => Vec3::splat(s),
            };
            let miss = crate::testutil::direction(&mut r).normalize();
            let miss = miss * 0.99 * super::MISS as f32 * d.length();
            let ray = Ray::segment(light + d, light + miss);
            if let Some(got) = bins.occluded(0, &ray, 0.0, END) {
                assert_eq!(
                    got,
                    brute.occluded(&ray, 0.0, END),
                    "from {d:?}, miss {miss:?}"
                );
                answered += 1;
                blocked += usize::from(got);
            }
        }
        // The rounding of the end point itself refuses some of them.
        assert!(answered > 2000, "{answered} answered");
        assert!(
            blocked > 0 && blocked < answered,
            "{blocked} of {answered} blocked"
        );
    }

    /// A sliver just beside the light, crossed by segments whose lines
    /// miss the light by nearly [`super::MISS`]: seen from the light, the
    /// crossing lies pixels away from the segment's own direction, outside
    /// the sliver's margin. Only the near list finds it.
    #[test]
    fn slivers_beside_the_light_are_found_by_the_near_list() {
        // A box away from the segments gives the scene its reach.
        let mut tris = closed_box(Vec3::splat(-1.0), Vec3::splat(-0.9));
        // In the plane x = 1e-5, thin along y, long along z.
        let (dx, hy, hz) = (1e-5f32, 7e-8f32, 1e-6f32);
        tris.push([
            Vec3::new(dx, -hy, -hz),
            Vec3::new(dx, hy, -hz),
            Vec3::new(dx, 0.0, hz),
        ]);
        let tris = Triangles::new(tris);
        let light = Vec3::ZERO;
        let bins = LightBins::build(&tris, &[light], &[true], 128);
        let brute = BruteForce::new(tris.clone());
        let mut r = rng(61);
        let mut blocked = 0;
        for _ in 0..2000 {
            let w = Vec3::new(0.0, r.gen_range(1.2e-7f32..1.8e-7), 0.0);
            let x = Vec3::new(dx, r.gen_range(-hy..hy), r.gen_range(-0.5 * hz..0.0));
            let origin = w + (x - w).normalize();
            let ray = Ray::segment(origin, w);
            let want = brute.occluded(&ray, 0.0, END);
            if let Some(got) = bins.occluded(0, &ray, 0.0, END) {
                assert_eq!(got, want, "from {origin:?} to {w:?}");
                blocked += usize::from(got);
            }
        }
        assert!(blocked > 10, "{blocked} blocked: the test proves nothing");
    }

    /// A segment that does not end at the light is not the bins' to
    /// answer, and neither is a range beyond the segment.
    #[test]
    fn segments_that_break_the_contract_are_left_to_the_accelerator() {
        let tris = soup(8, 100, 0.2);
        let light = Vec3::new(0.5, 0.5, 0.5);
        let bins = LightBins::build(&tris, &[light, light], &[true, false], 8);
        let origin = Vec3::new(0.1, 0.2, 0.9);
        let ray = Ray::segment(origin, light);
        assert!(bins.occluded(0, &ray, 0.0, END).is_some());
        let off = Ray::segment(origin, light + Vec3::new(0.0, 1e-3, 0.0));
        assert_eq!(bins.occluded(0, &off, 0.0, END), None);
        assert_eq!(bins.occluded(0, &ray, 0.0, 1.5), None);
        assert_eq!(bins.occluded(0, &ray, -0.1, END), None);
        assert_eq!(bins.occluded(1, &ray, 0.0, END), None);
        let nan = Ray::segment(Vec3::new(f32::NAN, 0.0, 0.0), light);
        assert_eq!(bins.occluded(0, &nan, 0.0, END), None);
    }

    /// Triangles filling a light's view would overflow every face's budget
    /// at the coarsest tiles: those faces are not binned, and the wrapper's
    /// answers stay brute force's through the accelerator.
    #[test]
    fn faces_over_budget_fall_back_to_the_accelerator() {
        let mut r = rng(12);
        let mut tris: Vec<[Vec3; 3]> = (0..1500)
            .map(|_| {
                let y = r.gen_range(1.0..3.0);
                [
                    Vec3::new(-50.0, y, -50.0),
                    Vec3::new(50.0, y + 0.1, -50.0),
                    Vec3::new(0.0, y - 0.1, 50.0),
                ]
            })
            .collect();
        tris.extend(closed_box(Vec3::splat(-0.5), Vec3::splat(0.5)));
        let tris = Triangles::new(tris);
        let lights = [Vec3::ZERO, Vec3::new(0.0, 0.7, 0.0)];
        let inner = Box::new(BruteForce::new(tris.clone()));
        let accel = WithLightBins::new(inner, &lights, &[Binning::Now; 2], 64);
        assert!(
            accel.bins().faces_unbinned() > 0,
            "every face fit: the test proves nothing"
        );
        let brute = BruteForce::new(tris);
        let mut r = rng(13);
        for (i, &light) in lights.iter().enumerate() {
            for _ in 0..300 {
                let ray = Ray::segment(point(&mut r, -3.0, 3.0), light);
                assert_eq!(
                    accel.occluded_towards(&ray, 0.0, END, i),
                    brute.occluded(&ray, 0.0, END)
                );
            }
        }
    }

    /// Past the budget, further lights are not binned (their segments go
    /// to the accelerator); the first light always is.
    #[test]
    fn lights_past_the_reference_budget_are_not_binned() {
        let tris = soup(40, 200, 0.2);
        let lights: Vec<Vec3> = (0..6)
            .map(|i| Vec3::new(0.1 + 0.15 * i as f32, 0.5, 0.5))
            .collect();
        let bins = LightBins::build_capped(&tris, &lights, &[Binning::Now; 6], 8, 1, 4);
        // The first light alone (no size is known before it), then none.
        assert_eq!(bins.lights_binned(), 1);
        assert!(bins.lights[0].built().is_some());
        let ray = Ray::segment(Vec3::new(0.5, 0.9, 0.2), lights[5]);
        assert_eq!(bins.occluded(5, &ray, 0.0, END), None);
        let all = LightBins::build(&tris, &lights, &[true; 6], 8);
        assert_eq!(all.lights_binned(), 6);
    }

    /// A light wrapped in many tiny triangles (a finely meshed lamp) would
    /// make every segment test them all: it is left to the accelerator.
    #[test]
    fn a_light_in_a_fine_mesh_is_not_binned() {
        let mut tris: Vec<[Vec3; 3]> = soup(41, 50, 0.2).as_slice().to_vec();
        let light = Vec3::splat(0.5);
        let mut r = rng(42);
        // Within 1e-4 of the light, inside the near distance (8e-4 of the
        // reach, about 1.2, at 128 face tiles).
        for _ in 0..super::MAX_NEAR + 10 {
            let c = light + 1e-4 * crate::testutil::direction(&mut r).normalize();
            tris.push([
                c,
                c + Vec3::new(1e-5, 0.0, 0.0),
                c + Vec3::new(0.0, 1e-5, 0.0),
            ]);
        }
        let tris = Triangles::new(tris);
        let bins = LightBins::build(&tris, &[light, Vec3::new(0.1, 0.9, 0.1)], &[true; 2], 128);
        assert!(bins.lights[0].built().is_none() && bins.lights[1].built().is_some());
    }

    /// A light binned after `n` segments gets its bins from the segment
    /// that completes the count, from threads racing to it too, and only
    /// then; one never binned stays so. Every answer, before and after,
    /// is brute force's.
    #[test]
    fn lights_binned_late_get_their_bins_at_the_count() {
        let tris = soup(32, 300, 0.2);
        let lights = [Vec3::splat(0.5), Vec3::new(0.2, 0.8, 0.3), Vec3::splat(1.5)];
        let plan = [
            Binning::After {
                asked: 40,
                more: 40,
            },
            Binning::Never,
            Binning::Now,
        ];
        let brute = BruteForce::new(tris.clone());
        let mut r = rng(33);
        let segments: Vec<Ray> = (0..400)
            .map(|k| Ray::segment(point(&mut r, -0.5, 1.5), lights[k % 3]))
            .collect();
        let want: Vec<bool> = segments
            .iter()
            .map(|ray| brute.occluded(ray, 0.0, END))
            .collect();
        let inner = || Box::new(BruteForce::new(tris.clone()));
        let accel = WithLightBins::new(inner(), &lights, &plan, 16);
        assert_eq!(
            (
                accel.bins().lights_binned(),
                accel.bins().lights_binned_or_due()
            ),
            (1, 2)
        );
        // Segments from farther than the scene box's farthest corner go to
        // the accelerator even once the light is binned.
        let b = tris.bounds();
        let reach = (b.min - lights[0])
            .abs()
            .max((b.max - lights[0]).abs())
            .length();
        for (k, (ray, &want)) in segments.iter().zip(&want).enumerate() {
            let light = k % 3;
            if light == 0 {
                let asked = k / 3 + 1;
                let answered = accel.bins().occluded(0, ray, 0.0, END).is_some();
                if asked <= 40 || ray.dir.length() <= reach {
                    assert_eq!(
                        answered,
                        asked > 40,
                        "segment {asked} towards the late light"
                    );
                }
            }
            assert_eq!(accel.occluded_towards(ray, 0.0, END, light), want);
        }
        assert_eq!(accel.bins().lights_binned(), 2);
        assert!(accel.bins().lights[1].built().is_none());
        assert_eq!(
            accel.stats().light_bin_references,
            accel.bins().references()
        );
        // Threads racing to the count: one of them builds, and every answer
        // stays the same.
        let raced = WithLightBins::new(inner(), &lights, &plan, 16);
        let got: Vec<bool> = segments
            .par_iter()
            .enumerate()
            .map(|(k, ray)| raced.occluded_towards(ray, 0.0, END, k % 3))
            .collect();
        assert_eq!(got, want);
        assert_eq!(raced.bins().lights_binned(), 2);
    }

    /// With a progress, a light binned late is binned only when as many
    /// more segments are foreseen as its plan asks: not near the end of
    /// the work, and at the next count once the rate says so.
    #[test]
    fn lights_binned_late_wait_for_enough_work_left() {
        let tris = soup(34, 200, 0.2);
        let light = Vec3::splat(0.5);
        let plan = [Binning::After {
            asked: 40,
            more: 100,
        }];
        let work = Arc::new(WorkProgress::default());
        let accel = WithLightBins::new(Box::new(BruteForce::new(tris.clone())), &[light], &plan, 8)
            .with_progress(Arc::clone(&work));
        let brute = BruteForce::new(tris);
        let mut r = rng(35);
        // 90 % done: 40 segments foresee 4 more, 80 foresee 9.
        work.start(100);
        work.advance(90);
        let mut cast = |n: usize| {
            for _ in 0..n {
                let ray = Ray::segment(point(&mut r, -0.5, 1.5), light);
                assert_eq!(
                    accel.occluded_towards(&ray, 0.0, END, 0),
                    brute.occluded(&ray, 0.0, END)
                );
            }
            accel.bins().lights_binned()
        };
        assert_eq!(cast(80), 0, "binned with little work left");
        // The work starts over: at 120 segments, 10 % done foresees 1,080.
        work.start(100);
        work.advance(10);
        assert_eq!(cast(39), 0, "binned before the count");
        assert_eq!(cast(1), 1, "not binned at the count");
    }

    /// The wrapper answers every query as brute force does, before and
    /// after its targets change.
    #[test]
    fn the_wrapper_answers_every_query_as_brute_force() {
        let tris = soup(30, 400, 0.2);
        let inner = build_accelerator(AccelKind::Grid, tris.clone(), &AccelConfig::default())
            .expect("builds");
        let mut accel = WithLightBins::new(inner, &[Vec3::splat(0.5)], &[Binning::Now; 2], 16);
        let brute = BruteForce::new(tris.clone());
        let mut r = rng(31);
        for round in 0..2 {
            let lights = [point(&mut r, 0.0, 1.0), point(&mut r, -1.0, 2.0)];
            accel.set_targets(&lights);
            assert_eq!(
                accel.stats().light_bin_references,
                accel.bins().references()
            );
            for (i, &light) in lights.iter().enumerate() {
                for _ in 0..300 {
                    let o = if round == 0 {
                        point(&mut r, -0.5, 1.5)
                    } else {
                        vertex_or_midpoint(&mut r, &tris)
                    };
                    let ray = Ray::segment(o, light);
                    assert_eq!(
                        accel.occluded_towards(&ray, 0.0, END, i),
                        brute.occluded(&ray, 0.0, END)
                    );
                    assert_eq!(
                        accel.intersect(&ray, 0.0, 1.0),
                        brute.intersect(&ray, 0.0, 1.0)
                    );
                    assert_eq!(
                        accel.count_crossings(&ray, 0.0, 1.0),
                        brute.count_crossings(&ray, 0.0, 1.0)
                    );
                }
            }
        }
    }
}
