//! The three queries, written once for every grid: a grid walks the cells a
//! ray passes through and hands each cell's primitives to a [`CellVisitor`].

use std::ops::ControlFlow;

use geometry::{PackedTriangle, Ray, WatertightRay};

use crate::lattice::Span;
use crate::{Crossing, Hit, Holes};

/// What a query does with the primitives of each cell the ray visits, in
/// order along the ray.
pub(crate) trait CellVisitor {
    fn visit(&mut self, prims: &[u32], span: &Span) -> ControlFlow<()>;
}

/// Slots of the per-query mailbox. A direct-mapped cache is enough: a
/// primitive spanning many cells is met in consecutive cells, so it is
/// still in its slot when met again.
const MAILBOX_SLOTS: usize = 16;

/// Remembers the last primitives tested by a query so that a triangle
/// spanning many cells is intersected once.
#[derive(Clone, Copy, Debug)]
struct Mailbox {
    prim: [u32; MAILBOX_SLOTS],
}

impl Mailbox {
    fn new() -> Self {
        Mailbox {
            prim: [u32::MAX; MAILBOX_SLOTS],
        }
    }

    /// Whether `p` was already tested; marks it tested otherwise.
    #[inline]
    fn seen(&mut self, p: u32) -> bool {
        let slot = &mut self.prim[p as usize % MAILBOX_SLOTS];
        let hit = *slot == p;
        *slot = p;
        hit
    }
}

/// A mailbox that also keeps each tested primitive's crossing (`None`:
/// no hit), for `crossings`, which may need a triangle's crossing again in
/// a later cell (reported in the cell that holds its t).
#[derive(Clone, Copy, Debug)]
struct HitMailbox {
    prim: [u32; MAILBOX_SLOTS],
    hit: [Option<Crossing>; MAILBOX_SLOTS],
}

impl HitMailbox {
    fn new() -> Self {
        HitMailbox {
            prim: [u32::MAX; MAILBOX_SLOTS],
            hit: [None; MAILBOX_SLOTS],
        }
    }

    /// The crossing of `p`, computing and caching it when `p` is not
    /// cached.
    #[inline]
    fn crossing_of(&mut self, p: u32, test: impl FnOnce() -> Option<Crossing>) -> Option<Crossing> {
        let i = p as usize % MAILBOX_SLOTS;
        if self.prim[i] != p {
            self.prim[i] = p;
            self.hit[i] = test();
        }
        self.hit[i]
    }
}

/// What the hit queries carry: the ray's setup, the triangles, the hole
/// test, the open t-range and the mailbox.
#[derive(Debug)]
pub(crate) struct Query<'a, H> {
    w: WatertightRay,
    tris: &'a [PackedTriangle],
    holes: H,
    t_min: f32,
    t_max: f32,
    mailbox: Mailbox,
}

impl<'a, H: Holes> Query<'a, H> {
    #[inline(always)]
    pub fn new(ray: &Ray, tris: &'a [PackedTriangle], holes: H, t_min: f32, t_max: f32) -> Self {
        Query {
            w: WatertightRay::new(ray),
            tris,
            holes,
            t_min,
            t_max,
            mailbox: Mailbox::new(),
        }
    }
}

/// Nearest hit. Keeps the best hit over all cells visited so far and stops
/// once it lies before the current cell's end: any closer triangle would
/// have its hit in a cell already visited.
#[derive(Debug)]
pub(crate) struct Nearest<'a, H> {
    q: Query<'a, H>,
    pub best: Option<Hit>,
}

impl<'a, H: Holes> Nearest<'a, H> {
    pub fn new(q: Query<'a, H>) -> Self {
        Nearest { q, best: None }
    }
}

impl<H: Holes> CellVisitor for Nearest<'_, H> {
    #[inline]
    fn visit(&mut self, prims: &[u32], span: &Span) -> ControlFlow<()> {
        for &p in prims {
            let q = &mut self.q;
            if q.mailbox.seen(p) {
                continue;
            }
            // The full range, not the best t so far: an equal t with a
            // smaller id must still win, as it does in brute force.
            let hit = q.w.intersect_packed(&q.tris[p as usize], q.t_min, q.t_max);
            if let Some(h) = hit.filter(|h| q.holes.keeps(p, h)) {
                Hit::keep_nearest(&mut self.best, h, p);
            }
        }
        match self.best {
            // Strict: a hit exactly on the boundary may have a tie with a
            // smaller id owned by the next cell.
            Some(b) if b.t < span.hi => ControlFlow::Break(()),
            _ => ControlFlow::Continue(()),
        }
    }
}

/// Any hit in range (shadow rays): the first one found ends the walk.
#[derive(Debug)]
pub(crate) struct AnyHit<'a, H> {
    q: Query<'a, H>,
    pub found: bool,
}

impl<'a, H: Holes> AnyHit<'a, H> {
    pub fn new(q: Query<'a, H>) -> Self {
        AnyHit { q, found: false }
    }
}

impl<H: Holes> CellVisitor for AnyHit<'_, H> {
    #[inline]
    fn visit(&mut self, prims: &[u32], _span: &Span) -> ControlFlow<()> {
        for &p in prims {
            let q = &mut self.q;
            if q.mailbox.seen(p) {
                continue;
            }
            if q.holes
                .blocks(&q.w, &q.tris[p as usize], p, q.t_min, q.t_max)
            {
                self.found = true;
                return ControlFlow::Break(());
            }
        }
        ControlFlow::Continue(())
    }
}

/// Every crossing, each reported once: by the cell whose span owns its t
/// (the spans of a walk partition the t-range exactly).
pub(crate) struct Crossings<'a, 'v> {
    w: WatertightRay,
    tris: &'a [PackedTriangle],
    t_min: f32,
    t_max: f32,
    visit: &'v mut dyn FnMut(u32, Crossing),
    mailbox: HitMailbox,
}

impl std::fmt::Debug for Crossings<'_, '_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Crossings")
            .field("t_min", &self.t_min)
            .field("t_max", &self.t_max)
            .finish_non_exhaustive()
    }
}

impl<'a, 'v> Crossings<'a, 'v> {
    pub fn new(
        w: WatertightRay,
        tris: &'a [PackedTriangle],
        t_min: f32,
        t_max: f32,
        visit: &'v mut dyn FnMut(u32, Crossing),
    ) -> Self {
        Crossings {
            w,
            tris,
            t_min,
            t_max,
            visit,
            mailbox: HitMailbox::new(),
        }
    }
}

impl CellVisitor for Crossings<'_, '_> {
    #[inline]
    fn visit(&mut self, prims: &[u32], span: &Span) -> ControlFlow<()> {
        for &p in prims {
            let (w, tri, t_min, t_max) = (&self.w, &self.tris[p as usize], self.t_min, self.t_max);
            let hit = self
                .mailbox
                .crossing_of(p, || w.crossing_packed(tri, t_min, t_max));
            if let Some(c) = hit.filter(|c| c.t >= span.lo && c.t < span.hi) {
                (self.visit)(p, c);
            }
        }
        ControlFlow::Continue(())
    }
}
