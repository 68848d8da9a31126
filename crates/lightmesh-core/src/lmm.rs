//! Visibility by the Light Meshes Method: formula (2) of `method.md` with the
//! three local visibility modes.

use std::cell::RefCell;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use accel_grid::Accelerator;
use geometry::{ray_offset_bound, Aabb, PackedTriangle, Ray, Triangles, Vec3, WatertightRay};
use templates_gen::{SubgridSet, Template};

use crate::buckets::{FewDistinct, TriangleBuckets};
use crate::cell_masks::{CellEntry, CellMemo, OffsetBox, Recorder};
use crate::hard::{blocked_from, Lights, SEGMENT_END};
use crate::lattice::{block_key, Lattice, LatticeIndex};
use crate::mesh::{
    add_bits, BrickCursor, LightMesh, LightMeshStats, PointSlot, CLASS_KNOWN, FLAG_BITS, INSIDE,
    OPEN_NEAR, SURFACE_NEAR, VIS_INIT,
};
use crate::shells::{spans_cover, ObjectSpan, ShellKeys, Winding};
use crate::{Counters, LmmError, LmmParams, LocalVisibility, ShadePoint, Visibility};

thread_local! {
    /// Per-thread buffers of the current shaded point: reused, so the hot
    /// loop does not allocate.
    static SCRATCH: RefCell<Scratch> = const { RefCell::new(Scratch::new()) };
    /// Per-thread lists of the closed triangles near blocks of light
    /// points, for `ct`'s surface-margin test (see [`BlockLists`]).
    static MARGIN: RefCell<BlockLists<MARGIN_LIST>> = const { RefCell::new(BlockLists::new()) };
    /// Per-thread lists of the triangles within reach of the short rays to
    /// blocks of light points, for `ct`'s exact fallbacks.
    static NEAR: RefCell<BlockLists<NEAR_LIST>> = const { RefCell::new(BlockLists::new()) };
}

/// Light points per block axis of [`BlockLists`], as a shift.
const MARGIN_BLOCK_SHIFT: u32 = 2;
/// Triangles a block's margin list holds at most; a block with more takes
/// the whole query for each of its points.
const MARGIN_LIST: usize = 8;
/// Triangles a block's short-ray list holds at most (open and closed).
const NEAR_LIST: usize = 16;
/// Blocks remembered per thread (direct-mapped; a power of two).
const MARGIN_BLOCKS: usize = 256;

/// Lists of the triangles near blocks of 4^3 light points, for the
/// blocks recently met on this thread: the closed triangles that may come
/// within the surface margin of one of its points (every light point is
/// tested once when classified; a query through the range grid scans some
/// ten references of its cell on the gazebo at CC 400, while the
/// triangles near a block of four light-mesh steps are one or two), or
/// every triangle a short ray to one of its points may meet (`ct`'s exact
/// fallbacks, many per light point next to open geometry). Each list
/// holds what the range grids would offer, so the answers are theirs
/// exactly, and what is remembered, and on which thread, changes nothing.
struct BlockLists<const L: usize> {
    /// The `LmmVisibility::id` the blocks belong to.
    owner: u64,
    /// Packed block coordinates (`u64::MAX`: empty), the list's length
    /// (`u8::MAX`: too many, use the full query) and the list.
    blocks: [(u64, u8, [u32; L]); MARGIN_BLOCKS],
}

impl<const L: usize> BlockLists<L> {
    const fn new() -> Self {
        BlockLists {
            owner: u64::MAX,
            blocks: [(u64::MAX, 0, [0; L]); MARGIN_BLOCKS],
        }
    }

    /// The list of the block of light point `idx` for instance `owner`,
    /// made by `make` from the block's first and last light points when
    /// not remembered; `None` when it has too many triangles.
    fn get(
        &mut self,
        owner: u64,
        idx: LatticeIndex,
        make: impl FnOnce(LatticeIndex, LatticeIndex) -> Option<([u32; L], usize)>,
    ) -> Option<&[u32]> {
        if self.owner != owner {
            *self = Self::new();
            self.owner = owner;
        }
        let key = block_key(idx, MARGIN_BLOCK_SHIFT);
        // Fibonacci hashing: the top bits of the product mix all three
        // coordinates.
        let slot = key.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> (64 - MARGIN_BLOCKS.ilog2());
        let entry = &mut self.blocks[slot as usize];
        if entry.0 != key {
            let side = (1 << MARGIN_BLOCK_SHIFT) - 1;
            let first = idx.map(|v| v >> MARGIN_BLOCK_SHIFT << MARGIN_BLOCK_SHIFT);
            *entry = match make(first, first.map(|v| v + side)) {
                Some((list, n)) => (key, n as u8, list),
                None => (key, u8::MAX, [0; L]),
            };
        }
        (entry.1 != u8::MAX).then(|| &entry.2[..usize::from(entry.1)])
    }
}

struct Scratch {
    /// Candidate light points of the direct (template-free) path.
    candidates: Vec<LatticeIndex>,
}

impl Scratch {
    const fn new() -> Self {
        Scratch {
            candidates: Vec::new(),
        }
    }
}

/// The local visibility filter, with what it needs.
#[derive(Debug)]
enum Filter {
    None,
    Ot,
    Ct(Box<CtSupport>),
}

/// What `ct` needs besides the light mesh: which closed shell each
/// triangle lies on (none for open objects), and range grids to decide
/// per light point whether its crossings can be trusted.
#[derive(Debug)]
struct CtSupport {
    shells: ShellKeys,
    open: TriangleBuckets,
    closed: TriangleBuckets,
    /// A light point with an open triangle this close is `OPEN_NEAR`.
    open_radius: f32,
    /// A light point with a closed triangle this close is `SURFACE_NEAR`.
    surface_eps: f32,
    /// Whether the surface margin is tested through [`MarginBlocks`]: a
    /// block of light points fits in a cell of the closed range grid.
    /// Where it does not (coarse light meshes), a block's list meets
    /// several cells' triangles for the few light points of a block that
    /// a render classifies, and costs more than it saves.
    margin_blocks: bool,
    /// A point in the class of every shaded point's origin (the
    /// eye, from which primary and reflection rays reach them without
    /// crossing a surface), clear of closed triangles by `surface_eps`.
    /// Light points first met by a shaded point whose own origin is
    /// ambiguous take their winding on the segment to it.
    viewpoint: Vec3,
    /// Two points beyond the box of all triangles (outside every object),
    /// on opposite corners: second and third routes for a light's class.
    far: [Vec3; 2],
    /// Flag-word bits (`FLAG_BITS + i`) of the lights whose class is
    /// known, outside resp. inside the viewpoint's class: a light
    /// point that sees such a light shares its class (see
    /// [`LmmVisibility::class_by_light`]). Both are 0 until
    /// `with_viewpoint` is given an eye: the default viewpoint is a guess
    /// (wrong for a camera inside a closed room), and a light classed
    /// against it would pass that guess to every light point it reaches.
    lit_outside: u32,
    lit_inside: u32,
}

/// Gives each [`LmmVisibility`] its own id, so that a thread's
/// [`CellMemo`] never carries one light mesh's states into another's.
static NEXT_ID: AtomicU64 = AtomicU64::new(0);

/// A loaded template and its offset reach.
#[derive(Debug)]
struct Templates {
    template: Arc<Template>,
    /// Every offset component lies in `lo..=hi` (`Params::offset_bounds`).
    lo: i64,
    hi: i64,
    /// The sets as bit masks over the box `lo..=hi` of offsets.
    boxed: OffsetBox,
}

/// A template set placed at a shaded point's snapped cell.
struct Placed<'t> {
    base: [i64; 3],
    set: SubgridSet<'t>,
    /// The subgrid point's index in the template's entry order.
    sub_index: usize,
    /// The lattice's size, when the template's reach crosses its edge and
    /// each index must be checked (never for a point of the scene box: the
    /// lattice is padded for it).
    clip: Option<[i64; 3]>,
}

impl Templates {
    /// With the dense light-mesh layout, each box offset's linear lattice
    /// offset: a candidate's slot is then one add from the placed base's.
    fn with_linear_offsets(mut self, mesh: &LightMesh) -> Self {
        if mesh.dense().is_some() {
            self.boxed = self.boxed.with_linear(mesh.lattice().dims());
        }
        self
    }

    /// Snaps `p` to its nearest subgrid point and fetches that point's set.
    #[inline]
    fn place(&self, lattice: &Lattice, p: Vec3) -> Option<Placed<'_>> {
        let o = lattice.origin();
        let h = f64::from(lattice.h());
        let q = [0, 1, 2].map(|k| (f64::from(p[k]) - f64::from(o[k])) / h);
        let snap = self.template.snap(q)?;
        let set = self.template.set_at(&snap)?;
        let dims = lattice.dims().map(i64::from);
        // Without branches: every point of the scene box is inside.
        let inside = (0..3).fold(true, |all, k| {
            all & (snap.base[k] + self.lo >= 0) & (snap.base[k] + self.hi < dims[k])
        });
        let ns = self.template.ns() as usize;
        let [a, b, c] = snap.sub.map(|v| v as usize);
        Some(Placed {
            base: snap.base,
            set,
            sub_index: (c * ns + b) * ns + a,
            clip: (!inside).then_some(dims),
        })
    }
}

impl Placed<'_> {
    /// The lattice index at offset `d`, or `None` outside the lattice.
    #[inline]
    fn index(&self, d: [i8; 3]) -> Option<LatticeIndex> {
        let i = [0, 1, 2].map(|k| self.base[k] + i64::from(d[k]));
        if let Some(dims) = self.clip {
            if (0..3).any(|k| i[k] < 0 || i[k] >= dims[k]) {
                return None;
            }
        }
        Some(i.map(|v| v as u32))
    }
}

/// A template set placed at a cell of the light mesh, as box masks.
struct BoxAt<'t> {
    bx: &'t OffsetBox,
    /// The set's mask.
    set: &'t [u64],
    base: LatticeIndex,
    /// `base`'s linear lattice index (the memo's key).
    linear: u64,
    /// n . (base - P) and h n: the half-space test's terms.
    c0: f32,
    nh: [f32; 3],
}

impl BoxAt<'_> {
    /// `kept` (a half-space mask) cut to the set's offsets.
    #[inline(always)]
    fn cut_to_set(&self, kept: &mut [u64]) {
        for (k, &s) in kept.iter_mut().zip(self.set) {
            *k &= s;
        }
    }

    /// The lattice index of the box's bit `bit`.
    #[inline]
    fn index(&self, bit: usize) -> LatticeIndex {
        let d = self.bx.offset(bit);
        [0, 1, 2].map(|k| self.base[k].wrapping_add_signed(i32::from(d[k])))
    }
}

/// Where a shaded point's segments start.
#[derive(Clone, Copy)]
struct Origin {
    at: Vec3,
    /// The shaded point and its triangle: the step from one to `at` must
    /// cross no other closed surface for `at` to be on P's side of it.
    from: Vec3,
    own: u32,
    /// A closed triangle within this distance of `at` makes which side of
    /// it `at` lies on a matter of rounding (docs/lmm.md, "Rounding at the
    /// segment's start"): half the offset, as P's own surface lies a full
    /// offset behind `at`. Only tested when a class is to be decided.
    gap: f32,
}

/// The running sums of formula (2) for lights `first .. first + out.len()`.
///
/// Most light points of a set see the same lights (all of the set lit, or
/// all in one shadow), so the visibility bits of the flag word are counted
/// as runs of equal words and added to `out` when the word changes: a
/// compare and an increment per light point instead of a loop over its
/// bits. Counts stay below 2^24, so the f32 sums are exact either way.
struct Sums<'o> {
    first: usize,
    out: &'o mut [f32],
    /// Light points in the set so far.
    m: u32,
    /// The flag-word visibility bits of the current run, and its length.
    run_bits: u32,
    run: u32,
}

impl<'o> Sums<'o> {
    fn new(first: usize, out: &'o mut [f32]) -> Self {
        Sums {
            first,
            out,
            m: 0,
            run_bits: 0,
            run: 0,
        }
    }

    #[inline(always)]
    fn add(&mut self, slot: PointSlot<'_>, flags: u32) {
        let bits = flags >> FLAG_BITS;
        if bits != self.run_bits {
            self.flush();
            self.run_bits = bits;
        }
        self.run += 1;
        slot.accumulate_extra(self.first, self.out);
        self.m += 1;
    }

    fn flush(&mut self) {
        add_bits(0, self.run_bits, self.run as f32, self.first, self.out);
        self.run = 0;
    }

    /// The sums and the set size, with the last run added.
    fn finish(mut self) -> (&'o mut [f32], u32) {
        self.flush();
        (self.out, self.m)
    }
}

/// Formula (2)'s counts of a set formed point by point by `gather`, written
/// to `out`; returns the set's size.
#[inline(always)]
fn summed(first: usize, out: &mut [f32], gather: impl FnOnce(&mut Sums<'_>)) -> u32 {
    out.fill(0.0);
    let mut sums = Sums::new(first, out);
    gather(&mut sums);
    sums.finish().1
}

/// V(L_i, P) by the Light Meshes Method.
///
/// Light points are computed lazily and shared by all threads; the result
/// for a shaded point never depends on which thread got to a light point
/// first (see `docs/lmm.md`).
#[derive(Debug)]
pub struct LmmVisibility<'a> {
    accel: &'a dyn Accelerator,
    lights: Lights,
    params: LmmParams,
    mesh: LightMesh,
    filter: Filter,
    templates: Option<Templates>,
    /// This instance's [`CellMemo`] owner id.
    id: u64,
}

impl<'a> LmmVisibility<'a> {
    /// The light mesh over `bounds` (the scene box) for `lights`.
    /// `objects` are the scene's objects in order, covering the triangles
    /// of `accel`, each closed or open; only `ct` uses them (its winding
    /// numbers are taken per closed shell, which must be consistently
    /// oriented, as `geometry::check_closed` requires), but their cover is
    /// checked always.
    /// `template` is required when `params.templates` is on and must have
    /// the parameters' (ns, kI); it is ignored otherwise.
    pub fn new(
        accel: &'a dyn Accelerator,
        lights: impl Into<Lights>,
        bounds: Aabb,
        params: LmmParams,
        objects: &[ObjectSpan],
        template: Option<Arc<Template>>,
    ) -> Result<Self, LmmError> {
        params.validate()?;
        let templates = if params.templates {
            Some(checked_template(&params, template)?)
        } else {
            None
        };
        let lights = lights.into();
        if let Some(i) = lights.positions().iter().position(|l| !l.is_finite()) {
            return Err(LmmError::NonFiniteLight(i));
        }
        let tris = accel.triangles();
        spans_cover(objects, tris.len())?;
        let lattice = Lattice::new(bounds, params.cc, params.ki)?;
        let _span = tracing::info_span!(
            "light_mesh",
            cc = params.cc,
            ki = params.ki,
            local_vis = params.local_vis.name(),
            templates = params.templates,
            ns = params.ns,
            boundary_first = params.boundary_first_active(),
            dims = ?lattice.dims(),
            points = lattice.points_total()
        )
        .entered();
        let filter = match params.local_vis {
            LocalVisibility::None => Filter::None,
            LocalVisibility::Ot => Filter::Ot,
            LocalVisibility::Ct => Filter::Ct(Box::new(ct_support(
                tris.as_slice(),
                ShellKeys::new(tris.as_slice(), objects),
                &lattice,
                bounds,
                params.snap_bound(lattice.h()),
            ))),
        };
        let mesh = LightMesh::new(lattice, lights.len());
        let templates = templates.map(|t| t.with_linear_offsets(&mesh));
        Ok(LmmVisibility {
            accel,
            mesh,
            lights,
            params,
            filter,
            templates,
            id: NEXT_ID.fetch_add(1, Ordering::Relaxed),
        })
    }

    /// Where the shaded points are seen from (the camera's eye), for `ct`:
    /// a light point first met by a shaded point on another solid's surface
    /// (a contact line) takes its inside bit from the crossings of the segment
    /// to `eye` instead. Without it the eye is taken to be outside every
    /// closed object. The eye also gives each light its class, so that
    /// light points that see a light can take that class
    /// (`LmmParams::lit_classes`). An eye that is not finite or lies within
    /// the rounding margin of a closed surface is not used (with a
    /// warning): its own side of that surface is a guess; the default
    /// viewpoint stays and no light decides a class.
    ///
    /// Call it before the first query: classes decided earlier were taken
    /// against the previous viewpoint.
    pub fn with_viewpoint(mut self, eye: Vec3) -> Self {
        if let Filter::Ct(ct) = &mut self.filter {
            let tris = self.accel.triangles().as_slice();
            (ct.lit_outside, ct.lit_inside) = (0, 0);
            if eye.is_finite() && !ct.closed.any_within(tris, eye, ct.surface_eps) {
                ct.viewpoint = eye;
                if self.params.lit_classes {
                    (ct.lit_outside, ct.lit_inside) =
                        light_classes(self.accel, ct, &self.lights, self.mesh.lattice());
                }
            } else {
                ct.viewpoint = ct.far[0];
                tracing::warn!(
                    ?eye,
                    "ct: the eye is not finite or lies on a closed surface; contact-line inside tests assume an eye outside every object, and no light decides a class"
                );
            }
        }
        self
    }

    /// The point `ct`'s contact-line parity segments end at (`None` for
    /// the other modes).
    pub fn viewpoint(&self) -> Option<Vec3> {
        match &self.filter {
            Filter::Ct(ct) => Some(ct.viewpoint),
            _ => None,
        }
    }

    pub fn params(&self) -> &LmmParams {
        &self.params
    }

    pub fn lattice(&self) -> &Lattice {
        self.mesh.lattice()
    }

    /// The light mesh with its point states (for inspection and tests).
    pub fn mesh(&self) -> &LightMesh {
        &self.mesh
    }

    /// Light mesh figures, exact once rendering has finished.
    pub fn stats(&self) -> LightMeshStats {
        let mut s = self.mesh.stats();
        if let Filter::Ct(ct) = &self.filter {
            s.ct_grid_bytes = (ct.open.memory_bytes() + ct.closed.memory_bytes()) as u64;
        }
        s
    }

    /// The shaded point's offset origin.
    fn origin(&self, sp: &ShadePoint) -> Origin {
        let offset = sp.ray_offset(self.accel.triangles());
        Origin {
            at: sp.p + sp.n * offset,
            gap: 0.5 * offset,
            from: sp.p,
            own: sp.prim,
        }
    }

    /// Formula (2) for lights `first .. first + out.len()`, written to
    /// `out`. Lights behind the surface, or not reaching it, get 0.
    fn interpolate(&self, sp: &ShadePoint, first: usize, out: &mut [f32], c: &mut Counters) {
        let lights = &self.lights.positions()[first..first + out.len()];
        let shines = |i: usize, light: Vec3| self.lights.shines_from(first + i, light, sp);
        // Every light behind the surface or out of reach: all get 0 below,
        // so no set (its light points would be initialised for nothing).
        if !lights
            .iter()
            .enumerate()
            .any(|(i, &light)| shines(i, light))
        {
            out.fill(0.0);
            return;
        }
        let m = match &self.templates {
            Some(t) => self.gather_template(t, sp, first, out, c),
            None => summed(first, out, |sums| {
                self.with_scratch(|scratch| {
                    let origin = self.origin(sp);
                    let cands = &mut scratch.candidates;
                    self.mesh.lattice().sphere_candidates(sp.p, cands);
                    let mut cursor = BrickCursor::default();
                    for &idx in cands.iter() {
                        self.consider(idx, sp, origin, sums, c, &mut cursor);
                    }
                });
            }),
        };
        c.sets += 1;
        c.set_size_sum += u64::from(m);
        if m == 0 {
            c.empty_set_fallbacks += 1;
            let origin = self.origin(sp);
            for (i, (v, &light)) in out.iter_mut().zip(lights).enumerate() {
                if shines(i, light) {
                    *v = self.lights.lit_from(self.accel, origin.at, first + i, c);
                }
            }
            return;
        }
        let m = m as f32;
        for (i, (v, &light)) in out.iter_mut().zip(lights).enumerate() {
            *v = if shines(i, light) { *v / m } else { 0.0 };
        }
    }

    /// Candidate `idx` of the sphere joins the set if it is in front of
    /// the surface and passes the local visibility filter.
    #[inline(always)]
    fn consider<'m>(
        &'m self,
        idx: LatticeIndex,
        sp: &ShadePoint,
        origin: Origin,
        sums: &mut Sums<'_>,
        c: &mut Counters,
        cursor: &mut BrickCursor<'m>,
    ) {
        let x = self.mesh.lattice().point(idx);
        if sp.n.dot(x - sp.p) < 0.0 {
            return;
        }
        self.filter_and_add(self.mesh.slot_via(idx, cursor), idx, origin, sums, c);
    }

    /// Adds light point `idx`, stored in `slot` (in front of the surface),
    /// to the set if the local filter lets it through; returns whether it
    /// did. Its position is computed only on the paths that cast a ray.
    #[inline(always)]
    fn filter_and_add(
        &self,
        slot: PointSlot<'_>,
        idx: LatticeIndex,
        origin: Origin,
        sums: &mut Sums<'_>,
        c: &mut Counters,
    ) -> bool {
        match self.decided(slot, sums) {
            Some(kept) => kept,
            None => self.filter_and_add_slow(slot, idx, origin, sums, c),
        }
    }

    /// The common case in one load and compare, without the light point's
    /// index: under `none` a point with known visibility is added
    /// (`Some(true)`); under `ct` so is one whose class and visibility are
    /// both known and that is not near a surface, and one known to be
    /// inside is dropped (`Some(false)`). Anything else is `None`, for
    /// [`Self::filter_and_add_slow`] (which would decide the same).
    #[inline(always)]
    fn decided(&self, slot: PointSlot<'_>, sums: &mut Sums<'_>) -> Option<bool> {
        let flags = slot.flags();
        let kept = self.fast_decision(flags)?;
        if kept {
            sums.add(slot, flags);
        }
        Some(kept)
    }

    /// [`Self::decided`]'s answer from a flag word alone. A state it
    /// decides is final: bits are only ever set.
    #[inline(always)]
    fn fast_decision(&self, flags: u32) -> Option<bool> {
        match self.filter {
            Filter::None => (flags & VIS_INIT != 0).then_some(true),
            Filter::Ot => None,
            Filter::Ct(_) => {
                const KEY: u32 = VIS_INIT | CLASS_KNOWN | INSIDE | OPEN_NEAR | SURFACE_NEAR;
                if flags & KEY == VIS_INIT | CLASS_KNOWN {
                    Some(true)
                } else if flags & (KEY & !VIS_INIT) == CLASS_KNOWN | INSIDE {
                    Some(false)
                } else {
                    None
                }
            }
        }
    }

    #[inline(never)]
    fn filter_and_add_slow(
        &self,
        slot: PointSlot<'_>,
        idx: LatticeIndex,
        origin: Origin,
        sums: &mut Sums<'_>,
        c: &mut Counters,
    ) -> bool {
        if !self.locally_visible(slot, idx, origin, c) {
            return false;
        }
        self.add(slot, idx, sums, c);
        true
    }

    #[inline(always)]
    fn add(&self, slot: PointSlot<'_>, idx: LatticeIndex, sums: &mut Sums<'_>, c: &mut Counters) {
        let flags = self.ensure_visibility(slot, idx, c);
        sums.add(slot, flags);
    }

    /// The set read from the template (acceleration T): P snapped to its
    /// nearest subgrid point, candidates at integer offsets from the
    /// snapped cell, no distance test. Writes formula (2)'s counts to `out`
    /// and returns the set's size.
    fn gather_template(
        &self,
        t: &Templates,
        sp: &ShadePoint,
        first: usize,
        out: &mut [f32],
        c: &mut Counters,
    ) -> u32 {
        // Only a non-finite or absurdly distant P has no subgrid point;
        // its set is empty, as on the direct path.
        let Some(placed) = t.place(self.mesh.lattice(), sp.p) else {
            out.fill(0.0);
            return 0;
        };
        if self.params.boundary_first_active() {
            let origin = self.origin(sp);
            return summed(first, out, |sums| {
                self.gather_boundary_first(&placed, sp, origin, sums, c);
            });
        }
        if placed.clip.is_none() {
            return self.gather_box(t, &placed, sp, first, out, c);
        }
        let origin = self.origin(sp);
        summed(first, out, |sums| {
            let mut cursor = BrickCursor::default();
            for &d in placed.set.all() {
                if let Some(idx) = placed.index(d) {
                    self.consider(idx, sp, origin, sums, c, &mut cursor);
                }
            }
        })
    }

    /// The template set of a shaded point whose whole template lies in the
    /// lattice (every point of the scene box), as a bit mask over the
    /// template's offset box: the set's mask, cut by the half-space test
    /// (four offsets at a time, without a branch). When this thread has
    /// already met every kept light point in the same cell, formula (2) is
    /// counted from its masks ([`CellEntry`]); otherwise the kept light
    /// points are read one by one, and what they show is recorded.
    fn gather_box(
        &self,
        t: &Templates,
        placed: &Placed<'_>,
        sp: &ShadePoint,
        first: usize,
        out: &mut [f32],
        c: &mut Counters,
    ) -> u32 {
        let lattice = self.mesh.lattice();
        let base = placed.base.map(|v| v as u32);
        // n . (x - P) for x = base + h d, split as n . (base - P) + h n . d:
        // equal to the direct path's n . (x - P) up to rounding, which can
        // only move light points within about 1e-7 h of the tangent plane.
        let at = BoxAt {
            bx: &t.boxed,
            set: t.boxed.set(placed.sub_index),
            base,
            linear: lattice.linear(base),
            c0: sp.n.dot(lattice.point(base) - sp.p),
            nh: (sp.n * lattice.h()).to_array(),
        };
        let remember = self.params.cell_masks && !matches!(self.filter, Filter::Ot);
        let words = at.bx.words();
        CellMemo::with(self.id, words, self.lights.len(), remember, |memo| {
            if memo.remembers() {
                let linear = at.linear;
                let m = match words {
                    1 => memo
                        .entry::<1>(linear)
                        .map(|e| self.gather_remembered(e, &at, sp, first, out, c)),
                    5 => memo
                        .entry::<5>(linear)
                        .map(|e| self.gather_remembered(e, &at, sp, first, out, c)),
                    8 => memo
                        .entry::<8>(linear)
                        .map(|e| self.gather_remembered(e, &at, sp, first, out, c)),
                    _ => None,
                };
                // Without an entry the set is still formed, below.
                if let Some(m) = m {
                    return m;
                }
            }
            let kept = memo.kept();
            at.bx.half_space(at.c0, at.nh, kept);
            at.cut_to_set(kept);
            summed(first, out, |sums| {
                self.read_points(kept, &mut (), &at, sp, sums, c)
            })
        })
    }

    /// [`Self::gather_box`] with this thread's entry for the cell.
    #[inline(always)]
    fn gather_remembered<const W: usize>(
        &self,
        mut entry: CellEntry<'_, W>,
        at: &BoxAt<'_>,
        sp: &ShadePoint,
        first: usize,
        out: &mut [f32],
        c: &mut Counters,
    ) -> u32 {
        let mut kept = [0u64; W];
        entry.half_space(at.bx, at.c0, at.nh, &mut kept);
        at.cut_to_set(&mut kept);
        if entry.covers(&kept) {
            c.sets_from_masks += 1;
            return entry.counts(&kept, first, out);
        }
        let m = summed(first, out, |sums| {
            self.read_points(&kept, &mut entry, at, sp, sums, c);
        });
        // The cell's other decided points in front of the surface, which
        // later sets of the cell may hold: recorded now, they need not be
        // read by a set of their own. Child park, 1024², callgrind:
        // kI 3 sets from the masks 87 % -> 95 %, -8 % instructions; at
        // kI 2 (one word) +2 %, so not there.
        if W > 1 {
            let others = entry.unrecorded(at.bx.any_set());
            self.record_decided(&others, &mut entry, at);
        }
        m
    }

    /// Adds the light points of `kept` that pass the filter, one by one,
    /// and tells `rec` those whose state is now decided.
    #[inline(always)]
    fn read_points(
        &self,
        kept: &[u64],
        rec: &mut impl Recorder,
        at: &BoxAt<'_>,
        sp: &ShadePoint,
        sums: &mut Sums<'_>,
        c: &mut Counters,
    ) {
        // One loop per layout, so that the dense one has no match.
        match at.bx.linear().zip(self.mesh.dense()) {
            Some((linear, slots)) => {
                let base = at.linear as usize;
                self.read_bits(kept, rec, at, sp, sums, c, |bit| {
                    slots.slot(base.wrapping_add_signed(linear[bit] as isize))
                });
            }
            None => {
                let mut cursor = BrickCursor::default();
                self.read_bits(kept, rec, at, sp, sums, c, |bit| {
                    self.mesh.slot_via(at.index(bit), &mut cursor)
                });
            }
        }
    }

    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn read_bits<'m>(
        &'m self,
        kept: &[u64],
        rec: &mut impl Recorder,
        at: &BoxAt<'_>,
        sp: &ShadePoint,
        sums: &mut Sums<'_>,
        c: &mut Counters,
        mut slot_of: impl FnMut(usize) -> PointSlot<'m>,
    ) {
        for (word, &bits) in kept.iter().enumerate() {
            let mut bits = bits;
            while bits != 0 {
                let bit = 64 * word + bits.trailing_zeros() as usize;
                bits &= bits - 1;
                let slot = slot_of(bit);
                let mut flags = slot.flags();
                let mut decision = self.fast_decision(flags);
                match decision {
                    Some(true) => sums.add(slot, flags),
                    Some(false) => {}
                    None => {
                        self.filter_and_add_slow(slot, at.index(bit), self.origin(sp), sums, c);
                        flags = slot.flags();
                        decision = self.fast_decision(flags);
                    }
                }
                match decision {
                    Some(true) => rec.pass(bit, flags),
                    Some(false) => rec.fail(bit),
                    None => {}
                }
            }
        }
    }

    /// Tells `rec` the states of the light points of `bits` that are
    /// already decided, computing nothing: what a later set of the cell
    /// may hold.
    fn record_decided(&self, bits: &[u64], rec: &mut impl Recorder, at: &BoxAt<'_>) {
        let dense = at.bx.linear().zip(self.mesh.dense());
        let mut cursor = BrickCursor::default();
        for (word, &w) in bits.iter().enumerate() {
            let mut w = w;
            while w != 0 {
                let bit = 64 * word + w.trailing_zeros() as usize;
                w &= w - 1;
                let slot = match dense {
                    Some((linear, slots)) => {
                        slots.slot((at.linear as usize).wrapping_add_signed(linear[bit] as isize))
                    }
                    None => self.mesh.slot_via(at.index(bit), &mut cursor),
                };
                let flags = slot.flags();
                match self.fast_decision(flags) {
                    Some(true) => rec.pass(bit, flags),
                    Some(false) => rec.fail(bit),
                    None => {}
                }
            }
        }
    }

    /// Acceleration B: the boundary points (and, with `boundary_cut`, the
    /// interior points next to the half-space cut) are tested first; if
    /// every one in front of the surface is visible, the rest of the
    /// interior is accepted without a test.
    fn gather_boundary_first(
        &self,
        placed: &Placed<'_>,
        sp: &ShadePoint,
        origin: Origin,
        sums: &mut Sums<'_>,
        c: &mut Counters,
    ) {
        let lattice = self.mesh.lattice();
        // n . (x - P) < h max|n_k| exactly when an axis neighbour of x
        // fails the half-space test (docs/templates.md); 0 turns the cut
        // layer off, as t < 0 is culled anyway.
        let cut = if self.params.boundary_cut {
            lattice.h() * sp.n.abs().max_element()
        } else {
            0.0
        };
        let front = |d: [i8; 3]| {
            let idx = placed.index(d)?;
            let x = lattice.point(idx);
            let t = sp.n.dot(x - sp.p);
            (t >= 0.0).then_some((idx, t))
        };
        let mut cursor = BrickCursor::default();
        let mut all_visible = true;
        for &d in placed.set.boundary() {
            if let Some((idx, _)) = front(d) {
                let slot = self.mesh.slot_via(idx, &mut cursor);
                all_visible &= self.filter_and_add(slot, idx, origin, sums, c);
            }
        }
        let interior = placed.set.interior();
        if cut > 0.0 {
            for &d in interior {
                if let Some((idx, _)) = front(d).filter(|&(_, t)| t < cut) {
                    let slot = self.mesh.slot_via(idx, &mut cursor);
                    all_visible &= self.filter_and_add(slot, idx, origin, sums, c);
                }
            }
        }
        let mut accepted = 0u64;
        for &d in interior {
            let Some((idx, _)) = front(d).filter(|&(_, t)| t >= cut) else {
                continue;
            };
            let slot = self.mesh.slot_via(idx, &mut cursor);
            if all_visible {
                self.add(slot, idx, sums, c);
                accepted += 1;
            } else {
                self.filter_and_add(slot, idx, origin, sums, c);
            }
        }
        if all_visible && accepted > 0 {
            c.bf_shortcuts += 1;
            c.bf_tests_saved += accepted;
        }
    }

    /// The local visibility filter for candidate `idx` of the shaded point
    /// whose offset origin is `origin`.
    #[inline(always)]
    fn locally_visible(
        &self,
        slot: PointSlot<'_>,
        idx: LatticeIndex,
        origin: Origin,
        c: &mut Counters,
    ) -> bool {
        match &self.filter {
            Filter::None => true,
            Filter::Ot => self.short_ray_clear(origin, idx, c),
            Filter::Ct(ct) => {
                let flags = self.ensure_class(ct, slot, idx, origin, c);
                if flags & (OPEN_NEAR | SURFACE_NEAR) == 0 {
                    return flags & INSIDE == 0;
                }
                if flags & OPEN_NEAR != 0 {
                    c.open_fallbacks += 1;
                } else {
                    c.surface_fallbacks += 1;
                }
                self.local_ray_clear(ct, origin, idx, c)
            }
        }
    }

    /// `ot`'s test: the short segment from P's offset origin to light
    /// point `idx` is not blocked.
    fn short_ray_clear(&self, origin: Origin, idx: LatticeIndex, c: &mut Counters) -> bool {
        c.short_rays += 1;
        !blocked_from(self.accel, origin.at, self.mesh.lattice().point(idx))
    }

    /// [`Self::short_ray_clear`] tested against only the triangles near
    /// the segment, found in `ct`'s range grids, with the accelerators'
    /// watertight test and range: the same answer (every triangle the
    /// test could report is offered), without a walk through the whole
    /// accelerator's cells. A short segment next to open geometry meets a
    /// few triangles, where the walk sets up and steps a DDA in two levels.
    /// The triangles come from this thread's list for the light point's
    /// block ([`near_triangles`]) when it has one: every light point of a
    /// block takes these rays from many shaded points, and the list spares
    /// each of them the two range-grid queries (Cornell box: 18 % of the
    /// whole run's instructions).
    fn local_ray_clear(
        &self,
        ct: &CtSupport,
        origin: Origin,
        idx: LatticeIndex,
        c: &mut Counters,
    ) -> bool {
        c.short_rays += 1;
        let lattice = self.mesh.lattice();
        let (tris, x) = (self.accel.triangles(), lattice.point(idx));
        NEAR.with(|cell| {
            let Ok(mut blocks) = cell.try_borrow_mut() else {
                return !blocked_near(ct, tris, origin.at, x);
            };
            let list = blocks.get(self.id, idx, |first, last| {
                near_triangles(ct, lattice.point(first), lattice.point(last))
            });
            match list {
                Some(list) => !blocked_listed(tris, list, origin.at, x),
                None => !blocked_near(ct, tris, origin.at, x),
            }
        })
    }

    /// The light point's class bits, deciding them on first use.
    #[inline(always)]
    fn ensure_class(
        &self,
        ct: &CtSupport,
        slot: PointSlot<'_>,
        idx: LatticeIndex,
        origin: Origin,
        c: &mut Counters,
    ) -> u32 {
        let flags = slot.flags();
        if flags & CLASS_KNOWN != 0 {
            return flags;
        }
        self.classify(ct, slot, idx, origin, c)
    }

    /// Decides and publishes the class bits of a light point seen for the
    /// first time.
    ///
    /// The decision must not depend on `origin` (which shaded point came
    /// first): the open-near and surface-near tests look at `x` only; a
    /// light that `x` sees gives its class, a function of `x` and the
    /// viewpoint alone; else the winding is taken on the segment from `origin`
    /// when it is clear of closed surfaces, where it is the same for every
    /// shaded point, and otherwise on the segment from `x` to the
    /// viewpoint, which every shaded point's origin shares a class
    /// with (docs/lmm.md, "Why parity from the first P is safe").
    #[cold]
    #[inline(never)]
    fn classify(
        &self,
        ct: &CtSupport,
        slot: PointSlot<'_>,
        idx: LatticeIndex,
        origin: Origin,
        c: &mut Counters,
    ) -> u32 {
        let x = self.mesh.lattice().point(idx);
        let tris = self.accel.triangles().as_slice();
        let class = if ct.open.any_within(tris, x, ct.open_radius) {
            OPEN_NEAR
        } else if self.near_closed_surface(ct, tris, idx, x) {
            SURFACE_NEAR
        } else if self.inside(ct, slot, idx, x, origin, c) {
            INSIDE
        } else {
            0
        };
        slot.publish_flags(CLASS_KNOWN | class)
    }

    /// Whether a closed triangle lies within the surface margin of light
    /// point `idx` at `x`: `ct.closed.any_within(x, surface_eps)`, from
    /// the list of its block when this thread has it.
    fn near_closed_surface(
        &self,
        ct: &CtSupport,
        tris: &[[Vec3; 3]],
        idx: LatticeIndex,
        x: Vec3,
    ) -> bool {
        let d = ct.surface_eps;
        if !ct.margin_blocks {
            return ct.closed.any_within(tris, x, d);
        }
        MARGIN.with(|cell| {
            let Ok(mut blocks) = cell.try_borrow_mut() else {
                return ct.closed.any_within(tris, x, d);
            };
            let lattice = self.mesh.lattice();
            let list = blocks.get(self.id, idx, |first, last| {
                ct.closed
                    .near_box::<MARGIN_LIST>(lattice.point(first), lattice.point(last), d)
            });
            match list {
                Some(list) => ct.closed.any_within_listed(tris, list, x, d),
                None => ct.closed.any_within(tris, x, d),
            }
        })
    }

    /// Whether light point `idx` at `x`, clear of every surface by the
    /// margins, is inside a closed object: from a light it sees if one
    /// decides, else by the winding of a segment.
    fn inside(
        &self,
        ct: &CtSupport,
        slot: PointSlot<'_>,
        idx: LatticeIndex,
        x: Vec3,
        origin: Origin,
        c: &mut Counters,
    ) -> bool {
        if let Some(inside) = self.class_by_light(ct, slot, idx, c) {
            c.lit_classes += 1;
            return inside;
        }
        c.parity_segments += 1;
        let tris = self.accel.triangles().as_slice();
        if ct.closed.any_within_rounding(tris, origin.at, origin.gap)
            || offset_crosses(ct, tris, &origin)
        {
            c.ambiguous_parity += 1;
            !closed_winding(self.accel, ct, x, ct.viewpoint).is_zero()
        } else {
            !closed_winding_near(ct, tris, origin.at, x)
                .unwrap_or_else(|| closed_winding(self.accel, ct, origin.at, x))
                .is_zero()
        }
    }

    /// The class of light point `idx` (clear of every surface by the
    /// margins) from its own visibility bits, computed here if they are
    /// not yet: a clear shadow segment crosses no triangle, so the light
    /// point is in the class of a light it sees. `None` when it sees
    /// no light of known class, or lights of both classes (possible only
    /// through a degenerate segment).
    ///
    /// Most light points of a scene see some light, so this saves most
    /// parity segments; the visibility bits are needed anyway by every
    /// light point that is outside, and the rays of one inside a solid end
    /// at its surface.
    fn class_by_light(
        &self,
        ct: &CtSupport,
        slot: PointSlot<'_>,
        idx: LatticeIndex,
        c: &mut Counters,
    ) -> Option<bool> {
        // Both masks stay 0 without an eye or with `lit_classes` off.
        if ct.lit_outside | ct.lit_inside == 0 {
            return None;
        }
        let flags = self.ensure_visibility(slot, idx, c);
        match (flags & ct.lit_outside != 0, flags & ct.lit_inside != 0) {
            (true, false) => Some(false),
            (false, true) => Some(true),
            _ => None,
        }
    }

    /// The light point's flag word with its visibility bits, casting one
    /// shadow ray per light on first use.
    #[inline(always)]
    fn ensure_visibility(&self, slot: PointSlot<'_>, idx: LatticeIndex, c: &mut Counters) -> u32 {
        let flags = slot.flags();
        if flags & VIS_INIT != 0 {
            return flags;
        }
        self.init_visibility(slot, idx, c)
    }

    #[cold]
    #[inline(never)]
    fn init_visibility(&self, slot: PointSlot<'_>, idx: LatticeIndex, c: &mut Counters) -> u32 {
        let x = self.mesh.lattice().point(idx);
        // A set holds light points within r of its (snapped) shaded point,
        // so a light that reaches nothing within r + h of this one is
        // never read from it: its bit stays 0, without a ray.
        let l = self.mesh.lattice();
        let near = (!self.lights.shine_everywhere()).then(|| l.r() + l.h());
        slot.publish_visibility(self.lights.len(), |i| {
            if near.is_some_and(|d| !self.lights.may_shine_near(i, x, d)) {
                return false;
            }
            c.shadow_rays += 1;
            !self.lights.blocked_from(self.accel, x, i)
        })
    }

    fn with_scratch(&self, f: impl FnOnce(&mut Scratch)) {
        SCRATCH.with(|cell| match cell.try_borrow_mut() {
            Ok(mut buf) => f(&mut buf),
            // Only reachable by re-entry from inside an accelerator call;
            // correct, just not allocation-free.
            Err(_) => f(&mut Scratch::new()),
        });
    }
}

fn checked_template(
    params: &LmmParams,
    template: Option<Arc<Template>>,
) -> Result<Templates, LmmError> {
    let want = params.template_params()?;
    let template = template.ok_or(LmmError::TemplateMissing {
        ns: params.ns,
        ki: params.ki,
    })?;
    let got = template.params();
    if got != want {
        return Err(LmmError::TemplateMismatch {
            ns: want.ns(),
            ki: want.ki(),
            got_ns: got.ns(),
            got_ki: got.ki(),
        });
    }
    let (lo, hi) = want.offset_bounds();
    Ok(Templates {
        boxed: OffsetBox::new(&template, lo, hi),
        template,
        lo: i64::from(lo),
        hi: i64::from(hi),
    })
}

/// The winding changes of the closed shells along the segment from `a` to
/// `b`: the keyed sum of its closed crossings signed by side, zero when it
/// changes no shell's winding number (`shells.rs`).
fn closed_winding(accel: &dyn Accelerator, ct: &CtSupport, a: Vec3, b: Vec3) -> Winding {
    let mut winding = Winding::default();
    accel.crossings(&Ray::segment(a, b), 0.0, 1.0, &mut |prim, c| {
        winding = winding + ct.shells.crossing(prim as usize, c.side);
    });
    winding
}

/// Whether a closed surface other than the shaded point's own triangle
/// crosses the step from the point to its offset origin, or passes through
/// the point itself: the origin may then lie inside another solid (a floor
/// point in the wedge under a leaning box, within an offset of the edge it
/// rests on; a point of the box's face on that edge, offset into the
/// floor), where no surface need come within `Origin::gap` of it, and a
/// winding counted from it would be wrong. The step is tested from as far
/// behind P as the origin is in front, so that a surface through P itself
/// is met inside the segment, not at its end.
fn offset_crosses(ct: &CtSupport, tris: &[[Vec3; 3]], o: &Origin) -> bool {
    let behind = 2.0 * o.from - o.at;
    let w = WatertightRay::new(&Ray::segment(behind, o.at));
    ct.closed
        .any_in_box(behind.min(o.at), behind.max(o.at), |t| {
            t != o.own as usize && w.hits_packed(&PackedTriangle::new(&tris[t]), 0.0, 1.0)
        })
}

/// Most crossings a segment may have for [`closed_winding_near`] to count
/// them; more send it to the accelerator.
const NEAR_CROSSINGS: usize = 8;

/// [`closed_winding`] from the closed triangles of `ct`'s range grid near
/// the segment, with the accelerators' watertight test and range: every
/// triangle that test could report is offered (some more than once,
/// which the list of the hits found so far absorbs), so the sum is the
/// accelerator's. A parity segment from a shaded point is at most a few
/// light-mesh steps long: a cell or two of the range grid, where the
/// accelerator's walk sets up a DDA in two levels. `None` past
/// [`NEAR_CROSSINGS`] distinct crossings.
fn closed_winding_near(ct: &CtSupport, tris: &[[Vec3; 3]], a: Vec3, b: Vec3) -> Option<Winding> {
    let w = WatertightRay::new(&Ray::segment(a, b));
    let mut hits = FewDistinct::<(usize, Winding), NEAR_CROSSINGS>::new();
    let overflow = ct.closed.any_in_box(a.min(b), a.max(b), |t| {
        w.crossing_packed(&PackedTriangle::new(&tris[t]), 0.0, 1.0)
            .is_some_and(|c| !hits.insert((t, ct.shells.crossing(t, c.side))))
    });
    let winding = || {
        hits.items[..hits.len]
            .iter()
            .fold(Winding::default(), |sum, &(_, w)| sum + w)
    };
    (!overflow).then(winding)
}

/// The `lit_outside` and `lit_inside` masks of [`CtSupport`]. A light's
/// class is its winding relative to the viewpoint, taken on three routes
/// (directly, and through each far point) that must agree; a light whose
/// routes disagree, or that a closed surface passes close to, decides
/// nothing. The margin around the light covers the part of a light
/// point's shadow segment that is not tested (the last `1 - SEGMENT_END`
/// of its length, up to the farthest light point) and the rounding there.
/// Only lights whose bit is in the flag word (the first `32 - FLAG_BITS`)
/// take part. A directional light is at infinity: its class is that of
/// the far points (beyond every triangle) relative to the viewpoint, which
/// is "outside" only when the eye is outside every closed object (an eye
/// in a closed room sees light points outside it as inside).
fn light_classes(
    accel: &dyn Accelerator,
    ct: &CtSupport,
    lights: &Lights,
    lattice: &Lattice,
) -> (u32, u32) {
    let tris = accel.triangles().as_slice();
    let [nx, ny, nz] = lattice.dims();
    let (lo, hi) = (lattice.origin(), lattice.point([nx - 1, ny - 1, nz - 1]));
    let v = ct.viewpoint;
    let (mut outside, mut inside) = (0, 0);
    // A directional light lies beyond every triangle, as the far points
    // do: its class is theirs, decided when both routes agree (and only
    // cast when the scene has such a light).
    let directional = (0..lights.len()).any(|i| lights.toward(i).is_some());
    let far_class = directional
        .then(|| {
            let [a, b] = ct.far;
            let direct = closed_winding(accel, ct, a, v);
            (closed_winding(accel, ct, b, v) == direct).then_some(direct)
        })
        .flatten();
    for (i, &light) in lights.positions().iter().enumerate().take(32 - FLAG_BITS) {
        if lights.toward(i).is_some() {
            let bit = 1 << (FLAG_BITS + i);
            match far_class {
                Some(w) if w.is_zero() => outside |= bit,
                Some(_) => inside |= bit,
                None => {}
            }
            continue;
        }
        let reach = (light - lo).abs().max((light - hi).abs()).length();
        let margin = 2.0 * (1.0 - SEGMENT_END) * reach + ct.surface_eps;
        if ct.closed.any_within(tris, light, margin) {
            continue;
        }
        let direct = closed_winding(accel, ct, light, v);
        let agree = ct.far.iter().all(|&f| {
            closed_winding(accel, ct, light, f) - closed_winding(accel, ct, v, f) == direct
        });
        if !agree {
            continue;
        }
        let bit = 1 << (FLAG_BITS + i);
        if !direct.is_zero() {
            inside |= bit;
        } else {
            outside |= bit;
        }
    }
    (outside, inside)
}

/// Every triangle, open or closed, that a segment from a point within
/// `ct.open_radius` of a light point in the box [lo, hi] to that light
/// point may meet: those of `ct`'s range grids that come within that
/// distance of the box (the segment lies within it, and a triangle it
/// crosses has a point on it), as triangle ids. `None` past [`NEAR_LIST`]
/// of them. (Testing each one's box against the segment's first, as the
/// grids do, cost more than it saved: 5 % more instructions on the
/// Cornell box, whose walls' boxes meet most segments.)
fn near_triangles(ct: &CtSupport, lo: Vec3, hi: Vec3) -> Option<([u32; NEAR_LIST], usize)> {
    let d = ct.open_radius;
    let (mut list, n_open) = ct.open.near_box_triangles::<NEAR_LIST>(lo, hi, d)?;
    let (closed, n_closed) = ct.closed.near_box_triangles::<NEAR_LIST>(lo, hi, d)?;
    let n = n_open + n_closed;
    if n > NEAR_LIST {
        return None;
    }
    list[n_open..n].copy_from_slice(&closed[..n_closed]);
    Some((list, n))
}

/// [`blocked_near`] from a [`near_triangles`] list that holds every
/// triangle the segment `a` -> `b` may meet: the same test on them.
fn blocked_listed(tris: &Triangles, list: &[u32], a: Vec3, b: Vec3) -> bool {
    let w = WatertightRay::new(&Ray::segment(a, b));
    list.iter().any(|&t| short_ray_hits(&w, tris, t))
}

/// Whether the short segment `w` hits `tri`, by the test and range of
/// [`blocked_from`]: the one test of [`blocked_near`] and
/// [`blocked_listed`], so that the two answer alike (a hit in a cut-out's
/// hole does not block, as in the accelerators).
#[inline(always)]
fn short_ray_hits(w: &WatertightRay, tris: &Triangles, t: u32) -> bool {
    w.blocks(
        &PackedTriangle::new(tris.get(t)),
        t,
        tris.cutouts(),
        0.0,
        SEGMENT_END,
    )
}

/// [`blocked_from`]'s answer for the segment `a` -> `b`, from the triangles
/// of `ct`'s range grids near it (see `LmmVisibility::local_ray_clear`).
fn blocked_near(ct: &CtSupport, tris: &Triangles, a: Vec3, b: Vec3) -> bool {
    let w = WatertightRay::new(&Ray::segment(a, b));
    let hit = |t: usize| short_ray_hits(&w, tris, t as u32);
    let (lo, hi) = (a.min(b), a.max(b));
    ct.open.any_in_box(lo, hi, hit) || ct.closed.any_in_box(lo, hi, hit)
}

/// `snap` is how far the template snap can move a shaded point (0 without
/// templates): a candidate can lie that much farther than r from it.
fn ct_support(
    tris: &[[Vec3; 3]],
    shells: ShellKeys,
    lattice: &Lattice,
    bounds: Aabb,
    snap: f32,
) -> CtSupport {
    let _span = tracing::info_span!("ct_range_grids", n_tris = tris.len()).entered();
    let open = TriangleBuckets::new(tris, |t| shells.is_open(t));
    let closed = TriangleBuckets::new(tris, |t| !shells.is_open(t));
    let (h, r) = (lattice.h(), lattice.r());
    let margin_blocks = (1u32 << MARGIN_BLOCK_SHIFT) as f32 * h < closed.cell_side();
    // Triangles may reach far beyond the box the lattice covers, and the
    // rounding of a crossing grows with the triangle's size.
    let all = Aabb::from_points(tris.iter().flatten().copied()).union(bounds);
    let magnitude = if all.is_empty() {
        0.0
    } else {
        all.min.abs().max(all.max.abs()).max_element() + all.extent().max_element()
    };
    // The segment from the offset origin may be longer than r by the
    // template snap, the origin's offset (`geometry::ray_offset_bound`) and
    // a hair of rounding.
    let open_radius = (r + snap) * (1.0 + 1e-3) + 2.0 * ray_offset_bound(magnitude);
    // Far above the rounding of a crossing's t near the segment's end
    // (ulps of the coordinates and of triangle sizes up to the scene
    // extent), and above the 1e-5 end gap of `ot`'s short rays, so that
    // crossings and `ot` agree on every point outside this margin.
    let surface_eps = 1e-3 * h + 1e-4 * r + 64.0 * f32::EPSILON * magnitude;
    // Until `with_viewpoint` says otherwise, the eye is taken to be outside
    // every closed object: beyond the box of all triangles.
    let far = if all.is_empty() {
        [Vec3::ZERO; 2]
    } else {
        let beyond = Vec3::splat(all.extent().max_element().max(1.0));
        [all.max + beyond, all.min - beyond]
    };
    let viewpoint = far[0];
    CtSupport {
        shells,
        open,
        closed,
        open_radius,
        surface_eps,
        margin_blocks,
        viewpoint,
        far,
        lit_outside: 0,
        lit_inside: 0,
    }
}

impl Visibility for LmmVisibility<'_> {
    fn visibility(&self, sp: &ShadePoint, light: usize, counters: &mut Counters) -> f32 {
        if light >= self.lights.len() {
            return 0.0;
        }
        let mut v = [0.0f32];
        self.interpolate(sp, light, &mut v, counters);
        v[0]
    }

    /// All lights from one interpolation set; lights behind the surface
    /// get 0. `out` beyond the number of lights is left at 0.
    fn visibility_all(&self, sp: &ShadePoint, out: &mut [f32], counters: &mut Counters) {
        let n = out.len().min(self.lights.len());
        let (head, tail) = out.split_at_mut(n);
        tail.fill(0.0);
        self.interpolate(sp, 0, head, counters);
    }

    fn name(&self) -> &'static str {
        "lmm"
    }
}

#[cfg(test)]
mod tests {
    use rand::{Rng, SeedableRng};
    use rand_pcg::Pcg64;

    use super::*;
    use crate::LocalVisibility;
    use geometry::Side;

    fn one_closed_object(tris: &[[Vec3; 3]]) -> [ObjectSpan; 1] {
        [ObjectSpan::closed(0..tris.len() as u32)]
    }

    fn setup(cc: u32, ki: f32, ns: u32) -> (Lattice, Templates) {
        let bounds = Aabb::new(Vec3::new(-1.0, 0.0, -0.5), Vec3::new(1.0, 0.7, 1.5));
        let params = LmmParams {
            ns,
            ..LmmParams::new(cc, ki, LocalVisibility::Ot).expect("valid")
        };
        let lattice = Lattice::new(bounds, cc, ki).expect("valid");
        let t = checked_template(&params, params.generate_template().expect("valid"))
            .expect("matching template");
        (lattice, t)
    }

    /// The template's candidate indices around `p`, sorted.
    fn template_set(t: &Templates, l: &Lattice, p: Vec3) -> Vec<LatticeIndex> {
        let placed = t.place(l, p).expect("finite point");
        let mut v: Vec<_> = placed
            .set
            .all()
            .iter()
            .filter_map(|&d| placed.index(d))
            .collect();
        v.sort_by_key(|&i| l.linear(i));
        v
    }

    /// Whether a light point lies within a relative 1e-4 of the sphere
    /// around `p` (f32 positions make such ties undecidable).
    fn near_tie(l: &Lattice, p: Vec3) -> bool {
        let r2 = f64::from(l.r()).powi(2);
        let q = (p - l.origin()) / l.h();
        let reach = l.r() / l.h() + 2.0;
        let lo = (q - Vec3::splat(reach)).floor();
        let hi = (q + Vec3::splat(reach)).ceil();
        let mut tie = false;
        for k in lo.z as i64..=hi.z as i64 {
            for j in lo.y as i64..=hi.y as i64 {
                for i in lo.x as i64..=hi.x as i64 {
                    let x = l.origin().as_dvec3()
                        + f64::from(l.h()) * glam::DVec3::new(i as f64, j as f64, k as f64);
                    let d2 = (x - p.as_dvec3()).length_squared();
                    tie |= (d2 - r2).abs() < 1e-4 * r2;
                }
            }
        }
        tie
    }

    /// Every kind of accelerator over `tris`.
    fn every_accelerator(tris: &[[Vec3; 3]]) -> Vec<Box<dyn Accelerator>> {
        accel_grid::AccelKind::ALL
            .iter()
            .map(|&k| {
                let tris = geometry::Triangles::new(tris.to_vec());
                accel_grid::build_accelerator(k, tris, &accel_grid::AccelConfig::default())
                    .expect("builds")
            })
            .collect()
    }

    /// A closed tube of triangular section along a jittered figure of
    /// eight: one oriented shell that passes through itself where the path
    /// crosses, and wherever a sharp turn folds its inner side.
    fn random_tube(rng: &mut Pcg64, joints: usize, radius: f32) -> Vec<[Vec3; 3]> {
        let path: Vec<Vec3> = (0..joints)
            .map(|i| {
                // A figure of eight that passes within 0.2 of itself at its
                // middle, jittered.
                let a = std::f32::consts::TAU * i as f32 / joints as f32;
                Vec3::new(a.cos(), 0.1 * a.sin(), 0.5 * (2.0 * a).sin())
                    + 0.1 * Vec3::new(rng.gen(), rng.gen(), rng.gen())
            })
            .collect();
        let ring: Vec<[Vec3; 3]> = (0..joints)
            .map(|i| {
                let d = path[(i + 1) % joints] - path[(i + joints - 1) % joints];
                let u = d.cross(Vec3::Y).normalize();
                let v = u.cross(d).normalize();
                [0.0f32, 1.0, 2.0].map(|k| {
                    let a = std::f32::consts::TAU * k / 3.0;
                    path[i] + radius * (a.cos() * u + a.sin() * v)
                })
            })
            .collect();
        let mut tris = Vec::new();
        for i in 0..joints {
            let (a, b) = (ring[i], ring[(i + 1) % joints]);
            for k in 0..3 {
                let l = (k + 1) % 3;
                tris.push([a[k], a[l], b[l]]);
                tris.push([a[k], b[l], b[k]]);
            }
        }
        tris
    }

    /// The generalised winding number of the closed mesh `tris` around
    /// `x`: its triangles' signed solid angles (Van Oosterom and
    /// Strackee) over 4 pi, in f64, computed without a ray.
    fn solid_angle_winding(tris: &[[Vec3; 3]], x: Vec3) -> f64 {
        let x = x.as_dvec3();
        let omega: f64 = tris
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|v| v.as_dvec3() - x);
                let (la, lb, lc) = (a.length(), b.length(), c.length());
                let num = a.dot(b.cross(c));
                let den = la * lb * lc + a.dot(b) * lc + b.dot(c) * la + c.dot(a) * lb;
                2.0 * num.atan2(den)
            })
            .sum();
        omega / (4.0 * std::f64::consts::PI)
    }

    /// The distance from `x` to triangle `t` (f64, by the closest point).
    fn distance_to_triangle(t: &[Vec3; 3], x: Vec3) -> f64 {
        let [a, b, c] = t.map(|v| v.as_dvec3());
        let p = x.as_dvec3();
        let n = (b - a).cross(c - a);
        let inside = [(a, b), (b, c), (c, a)]
            .iter()
            .all(|&(u, v)| (v - u).cross(p - u).dot(n) >= 0.0);
        if inside {
            return (p - a).dot(n).abs() / n.length();
        }
        [(a, b), (b, c), (c, a)]
            .iter()
            .map(|&(u, v)| {
                let e = v - u;
                let s = ((p - u).dot(e) / e.length_squared()).clamp(0.0, 1.0);
                (p - (u + s * e)).length()
            })
            .fold(f64::INFINITY, f64::min)
    }

    /// On random self-crossing tubes, the keyed winding of a segment from a
    /// point outside everything to x is the shell's key times the winding
    /// number the solid angles give at x (0, or +-1 and +-2 where the tube
    /// winds once or twice, the sign its orientation's), through every
    /// accelerator; and the
    /// range grids' sum equals it on short segments between such points.
    #[test]
    fn windings_of_self_crossing_tubes_match_the_solid_angles() {
        let mut rng = Pcg64::seed_from_u64(33);
        let mut seen = std::collections::BTreeMap::new();
        for _ in 0..4 {
            let tris = random_tube(&mut rng, 16, 0.25);
            let objects = one_closed_object(&tris);
            assert!(geometry::check_closed(&tris).is_closed());
            let bounds = Aabb::from_points(tris.iter().flatten().copied()).padded(0.1);
            let lattice = Lattice::new(bounds, 20, 2.0).expect("valid");
            let shells = ShellKeys::new(&tris, &objects);
            let unit = shells.crossing(0, Side::Front);
            let ct = ct_support(&tris, shells, &lattice, bounds, 0.0);
            let accels = every_accelerator(&tris);
            let far = bounds.max + Vec3::splat(3.0);
            let mut last: Option<(Vec3, i64)> = None;
            for _ in 0..400 {
                // Half of them around the path's crossing.
                let (lo, extent) = if rng.gen::<bool>() {
                    (Vec3::splat(-0.35), Vec3::splat(0.7))
                } else {
                    (bounds.min, bounds.extent())
                };
                let x = lo + extent * Vec3::new(rng.gen(), rng.gen(), rng.gen());
                if tris.iter().any(|t| distance_to_triangle(t, x) < 1e-3) {
                    continue;
                }
                let w = solid_angle_winding(&tris, x);
                let n = w.round() as i64;
                assert!((w - n as f64).abs() < 1e-6, "winding {w} at {x}");
                let want = unit.times(n);
                assert_eq!(want.is_zero(), n == 0);
                for a in &accels {
                    assert_eq!(closed_winding(a.as_ref(), &ct, far, x), want, "{x}: {n}");
                }
                if let Some((y, m)) = last.filter(|(y, _)| (*y - x).length() < 0.5) {
                    if let Some(near) = closed_winding_near(&ct, &tris, y, x) {
                        assert_eq!(near, unit.times(n - m), "{y} -> {x}");
                    }
                }
                last = Some((x, n));
                *seen.entry(n).or_insert(0) += 1;
            }
        }
        eprintln!("windings seen: {seen:?}");
        assert!(seen.get(&0).is_some_and(|&c| c > 200), "{seen:?}");
        assert!(
            seen.keys().any(|&n| n.abs() >= 2),
            "no point wound twice: {seen:?}"
        );
        assert!(seen.keys().any(|&n| n.abs() == 1), "{seen:?}");
    }

    /// The range-grid short test of `ct`'s fallbacks gives the answer of
    /// every accelerator's `occluded` (and of brute force), and the
    /// range-grid winding the accelerators', nonzero exactly where a box's
    /// winding number changes (its signed crossings, which between points
    /// clear of its faces are whether the end is inside less whether the
    /// start is), on segments
    /// among open quads, closed boxes and a random soup: random ones, ones
    /// from and to triangle vertices and edge midpoints (where rounding
    /// decides), and ones lying in a face's plane.
    #[test]
    fn range_grid_short_rays_and_parity_equal_the_accelerators() {
        let mut rng = Pcg64::seed_from_u64(21);
        let mut tris: Vec<[Vec3; 3]> = Vec::new();
        let mut objects = Vec::new();
        // The box each closed triangle bounds.
        let mut box_of: Vec<Option<usize>> = Vec::new();
        for pair in 0..3 {
            let mut boxes = Vec::new();
            for i in [2 * pair, 2 * pair + 1] {
                let at = Vec3::new(-2.0 + 0.8 * i as f32, 0.0, -1.0 + 0.3 * i as f32);
                let (a, c) = (at + Vec3::new(0.0, 0.0, 1.0), at + Vec3::new(0.7, 0.9, 1.0));
                let (q0, q1, q2, q3) = (a, Vec3::new(c.x, a.y, a.z), c, Vec3::new(a.x, c.y, a.z));
                let start = tris.len() as u32;
                tris.extend([[q0, q1, q2], [q0, q2, q3]]);
                objects.push(ObjectSpan::open(start..start + 2));
                box_of.extend([None; 2]);
                // The second box of a pair sinks into the first: points
                // inside both have even parity over all closed triangles.
                let sink = if i % 2 == 1 { -0.6 } else { 0.0 };
                let b = Aabb::new(
                    at + Vec3::new(sink, 0.0, 0.0),
                    at + Vec3::new(0.5, 0.3 + 0.1 * i as f32, 0.6),
                );
                boxes.push((i, b.surface_triangles()));
            }
            // The first pair as two objects, the others as one object of
            // two shells.
            let mut start = tris.len() as u32;
            for (i, b) in boxes {
                tris.extend(b);
                box_of.extend([Some(i); 12]);
                if pair == 0 {
                    objects.push(ObjectSpan::closed(start..tris.len() as u32));
                    start = tris.len() as u32;
                }
            }
            if pair > 0 {
                objects.push(ObjectSpan::closed(start..tris.len() as u32));
            }
        }
        for _ in 0..200 {
            let p = Vec3::new(
                rng.gen_range(-2.5..2.5),
                rng.gen_range(0.0..1.5),
                rng.gen_range(-1.5..2.5),
            );
            let mut e = || {
                Vec3::new(
                    rng.gen_range(-0.3..0.3),
                    rng.gen_range(-0.3..0.3),
                    rng.gen_range(-0.3..0.3),
                )
            };
            let start = tris.len() as u32;
            tris.push([p, p + e(), p + e()]);
            objects.push(ObjectSpan::open(start..start + 1));
            box_of.push(None);
        }
        assert_eq!(spans_cover(&objects, tris.len()), Ok(()));
        let bounds = Aabb::from_points(tris.iter().flatten().copied());
        let lattice = Lattice::new(bounds, 20, 2.0).expect("valid");
        let shells = ShellKeys::new(&tris, &objects);
        let ct = ct_support(&tris, shells, &lattice, bounds, 0.0);
        let brute = accel_grid::BruteForce::new(geometry::Triangles::new(tris.clone()));
        let accels = every_accelerator(&tris);
        let corners: Vec<Vec3> = tris
            .iter()
            .flat_map(|t| [t[0], t[1], 0.5 * (t[1] + t[2])])
            .collect();
        let boxes: Vec<Aabb> = (0..6)
            .map(|k| {
                let first = box_of.iter().position(|&b| b == Some(k)).expect("each box");
                Aabb::from_points(tris[first..first + 12].iter().flatten().copied())
            })
            .collect();
        let clear = |p: Vec3, b: &Aabb| {
            let d = (p - b.min).abs().min((p - b.max).abs()).min_element();
            d > 1e-4
        };
        let (mut blocked, mut odd, mut even_total, mut checked) = (0, 0, 0, 0);
        for n in 0..20_000 {
            let pick = |rng: &mut Pcg64| -> Vec3 {
                if n % 3 == 0 {
                    corners[rng.gen_range(0..corners.len())]
                } else {
                    bounds.min + bounds.extent() * Vec3::new(rng.gen(), rng.gen(), rng.gen())
                }
            };
            let a = pick(&mut rng);
            let b = if n % 5 == 0 {
                // In the plane of a box face: y stays on a box top.
                Vec3::new(
                    a.x + rng.gen_range(-0.4..0.4),
                    a.y,
                    a.z + rng.gen_range(-0.4..0.4),
                )
            } else {
                a + Vec3::new(
                    rng.gen_range(-0.6..0.6),
                    rng.gen_range(-0.6..0.6),
                    rng.gen_range(-0.6..0.6),
                )
            };
            let want = brute.occluded(&Ray::segment(a, b), 0.0, SEGMENT_END);
            assert_eq!(
                blocked_near(&ct, brute.triangles(), a, b),
                want,
                "segment {a:?} -> {b:?}"
            );
            for accel in &accels {
                assert_eq!(accel.occluded(&Ray::segment(a, b), 0.0, SEGMENT_END), want);
            }
            blocked += usize::from(want);
            // Per shell: crossings counted, and signed, by the box each
            // closed triangle bounds.
            let (mut per_box, mut signed) = ([0u32; 6], [0i32; 6]);
            brute.crossings(&Ray::segment(a, b), 0.0, 1.0, &mut |p, c| {
                if let Some(k) = box_of[p as usize] {
                    per_box[k] += 1;
                    signed[k] += if c.side == Side::Front { 1 } else { -1 };
                }
            });
            for (k, bx) in boxes.iter().enumerate() {
                if clear(a, bx) && clear(b, bx) {
                    let want = i32::from(bx.contains(b)) - i32::from(bx.contains(a));
                    assert_eq!(signed[k], want, "box {k}: {a:?} -> {b:?}");
                    checked += 1;
                }
            }
            let want_odd = per_box.iter().any(|&n| n % 2 == 1);
            assert_eq!(signed.iter().any(|&w| w != 0), want_odd, "{a:?} -> {b:?}");
            let near = closed_winding_near(&ct, &tris, a, b).expect("a few crossings");
            assert_eq!(!near.is_zero(), want_odd, "winding of {a:?} -> {b:?}");
            for accel in &accels {
                assert_eq!(closed_winding(accel.as_ref(), &ct, a, b), near);
            }
            odd += usize::from(want_odd);
            even_total += usize::from(want_odd && per_box.iter().sum::<u32>() % 2 == 0);
        }
        assert!(
            blocked > 2000 && blocked < 18_000,
            "{blocked} of 20000 blocked"
        );
        assert!(odd > 300 && odd < 10_000, "{odd} of 20000 odd");
        assert!(even_total > 20, "{even_total} odd per box but even in all");
        assert!(checked > 50_000, "{checked} ends clear of a box");
    }

    /// A block's list of the triangles near it answers every short ray
    /// of `ct`'s fallbacks to its light points as the range grids and
    /// brute force do: segments from random points within the fallbacks'
    /// reach (`open_radius`) of random light points, among boxes, open
    /// quads and a random soup, and from points on the reach's sphere.
    #[test]
    fn block_lists_answer_short_rays_as_the_range_grids() {
        let mut rng = Pcg64::seed_from_u64(8);
        let mut tris: Vec<[Vec3; 3]> = Vec::new();
        let mut objects = Vec::new();
        for i in 0..5 {
            let at = Vec3::new(-2.0 + 0.9 * i as f32, 0.1 * i as f32, -1.0 + 0.4 * i as f32);
            let start = tris.len() as u32;
            tris.extend(Aabb::new(at, at + Vec3::new(0.5, 0.4, 0.6)).surface_triangles());
            objects.push(ObjectSpan::closed(start..tris.len() as u32));
            let (a, c) = (at + Vec3::new(0.0, 0.0, 0.8), at + Vec3::new(0.7, 0.9, 0.8));
            let (q0, q1, q2, q3) = (a, Vec3::new(c.x, a.y, a.z), c, Vec3::new(a.x, c.y, a.z));
            tris.extend([[q0, q1, q2], [q0, q2, q3]]);
            objects.push(ObjectSpan::open(start + 12..start + 14));
        }
        let start = tris.len() as u32;
        for _ in 0..60 {
            let p = Vec3::new(
                rng.gen_range(-2.5..2.5),
                rng.gen_range(0.0..1.5),
                rng.gen_range(-1.5..2.0),
            );
            let mut e = || Vec3::new(rng.gen(), rng.gen(), rng.gen()) * 0.3;
            tris.push([p, p + e(), p + e()]);
        }
        objects.push(ObjectSpan::open(start..tris.len() as u32));
        let bounds = Aabb::from_points(tris.iter().flatten().copied());
        let lattice = Lattice::new(bounds, 40, 2.0).expect("valid");
        let ct = ct_support(
            &tris,
            ShellKeys::new(&tris, &objects),
            &lattice,
            bounds,
            0.0,
        );
        let brute = accel_grid::BruteForce::new(geometry::Triangles::new(tris.clone()));
        let dims = lattice.dims();
        let (mut listed, mut blocked, mut overflow) = (0, 0, 0);
        let (o, h) = (lattice.origin(), lattice.h());
        for n in 0..20_000 {
            // The light point nearest a random point of a random triangle.
            let t = tris[rng.gen_range(0..tris.len())];
            let (u, v) = (rng.gen::<f32>(), rng.gen::<f32>());
            let (u, v) = if u + v > 1.0 {
                (1.0 - u, 1.0 - v)
            } else {
                (u, v)
            };
            let on = t[0] + u * (t[1] - t[0]) + v * (t[2] - t[0]);
            let idx =
                [0, 1, 2].map(|k| (((on[k] - o[k]) / h).round().max(0.0) as u32).min(dims[k] - 1));
            let x = lattice.point(idx);
            let first = idx.map(|v| v >> MARGIN_BLOCK_SHIFT << MARGIN_BLOCK_SHIFT);
            let last = first.map(|v| v + (1 << MARGIN_BLOCK_SHIFT) - 1);
            let Some((list, len)) = near_triangles(&ct, lattice.point(first), lattice.point(last))
            else {
                overflow += 1;
                continue;
            };
            let dir = Vec3::new(rng.gen(), rng.gen(), rng.gen()) * 2.0 - 1.0;
            let dir = dir.normalize_or(Vec3::Y);
            let reach = if n % 4 == 0 { 1.0 } else { rng.gen::<f32>() };
            let from = x + dir * (reach * ct.open_radius);
            let want = brute.occluded(&Ray::segment(from, x), 0.0, SEGMENT_END);
            assert_eq!(blocked_near(&ct, brute.triangles(), from, x), want);
            assert_eq!(
                blocked_listed(brute.triangles(), &list[..len], from, x),
                want,
                "{from:?} -> {x:?}"
            );
            listed += 1;
            blocked += usize::from(want);
        }
        assert!(listed > 15_000, "{listed} listed, {overflow} too many");
        assert!(blocked > 3_000, "{blocked} of {listed} blocked");
    }

    /// The surface-margin test through a thread's block lists answers as
    /// the range grid at every light point of a fine light mesh over
    /// boxes, slivers and a floor, blocks met in any order and again
    /// after others took their slots; and the lists are in use there.
    #[test]
    fn margin_blocks_answer_as_the_range_grid() {
        let mut rng = Pcg64::seed_from_u64(23);
        let mut tris: Vec<[Vec3; 3]> = Vec::new();
        for i in 0..5 {
            let at = Vec3::new(-1.0 + 0.45 * i as f32, 0.0, -0.8 + 0.3 * i as f32);
            tris.extend(
                Aabb::new(at, at + Vec3::new(0.3, 0.2 + 0.1 * i as f32, 0.4)).surface_triangles(),
            );
        }
        tris.extend(
            Aabb::new(Vec3::new(-1.5, -0.1, -1.5), Vec3::new(1.5, 0.0, 1.5)).surface_triangles(),
        );
        let bounds = Aabb::from_points(tris.iter().flatten().copied());
        let accel = accel_grid::BruteForce::new(geometry::Triangles::new(tris.clone()));
        let params = LmmParams {
            templates: false,
            ..LmmParams::new(120, 2.0, LocalVisibility::Ct).expect("valid")
        };
        let vis = LmmVisibility::new(
            &accel,
            vec![Vec3::new(0.0, 3.0, 0.0)],
            bounds,
            params,
            &one_closed_object(&tris),
            None,
        )
        .expect("builds");
        // The support on the same lattice, its surface margin made wide
        // so that many light points are near.
        let lattice = vis.mesh.lattice();
        let mut ct = ct_support(
            &tris,
            ShellKeys::new(&tris, &one_closed_object(&tris)),
            lattice,
            bounds,
            0.0,
        );
        ct.surface_eps = 0.6 * lattice.h();
        assert!(
            ct.margin_blocks,
            "blocks are not in use: the test proves nothing"
        );
        let dims = lattice.dims();
        let mut near = 0;
        for _ in 0..20_000 {
            let idx = [0, 1, 2].map(|k| rng.gen_range(0..dims[k]));
            let x = lattice.point(idx);
            let want = ct.closed.any_within(&tris, x, ct.surface_eps);
            assert_eq!(vis.near_closed_surface(&ct, &tris, idx, x), want, "{idx:?}");
            near += usize::from(want);
        }
        assert!(near > 100, "{near} light points near a surface");
    }

    /// The margin around a light covers the untested end of a light
    /// point's shadow segment, 1e-5 of its length, up to the farthest light
    /// point: with the rounding margin eps set to 0, a light a hair above
    /// the ground (closer than 2e-5 times that distance) decides nothing,
    /// and one clear of it, or shut inside the ground slab, does.
    #[test]
    fn a_light_closer_to_a_surface_than_the_untested_end_decides_nothing() {
        let ground = Aabb::new(Vec3::new(-2.0, -0.3, -2.0), Vec3::new(2.0, 0.0, 2.0));
        let tris = ground.surface_triangles().to_vec();
        let accel = accel_grid::BruteForce::new(geometry::Triangles::new(tris.clone()));
        let bounds = ground.union(Aabb::new(Vec3::splat(-2.0), Vec3::splat(2.0)));
        let lattice = Lattice::new(bounds, 20, 2.0).expect("valid");
        let mut ct = ct_support(
            &tris,
            ShellKeys::new(&tris, &one_closed_object(&tris)),
            &lattice,
            bounds,
            0.0,
        );
        ct.surface_eps = 0.0;
        ct.viewpoint = Vec3::new(0.5, 2.0, 1.9);
        // The farthest light point from (1.7, y, 1.6) is the corner
        // (-2, -2, -2): 2e-5 of that distance is about 1.2e-4.
        let lights = [
            Vec3::new(1.7, 5e-5, 1.6),
            Vec3::new(1.7, 1e-3, 1.6),
            Vec3::new(0.3, -0.15, 0.2),
        ];
        let (outside, inside) = light_classes(&accel, &ct, &Lights::new(lights.to_vec()), &lattice);
        let bit = |i: usize| 1u32 << (FLAG_BITS + i);
        assert_eq!(outside, bit(1), "{outside:#b}");
        assert_eq!(inside, bit(2), "{inside:#b}");
        // The same three as directional lights: all in the far points'
        // class, outside from this eye, whatever their nominal positions
        // (one lies inside the slab).
        let suns = Lights::new(lights.to_vec()).with_emission(vec![
            crate::Emission::directional(
                Vec3::NEG_Y
            )
            .expect("a direction");
            3
        ]);
        let (outside, inside) = light_classes(&accel, &ct, &suns, &lattice);
        assert_eq!((outside, inside), (bit(0) | bit(1) | bit(2), 0));

        // 30 lights clear above the ground: the 27 whose bits are in the
        // flag word are classed, the rest not.
        let many: Vec<Vec3> = (0..30)
            .map(|i| Vec3::new(-1.5 + 0.1 * i as f32, 2.0, 0.3))
            .collect();
        let (outside, inside) = light_classes(&accel, &ct, &Lights::new(many), &lattice);
        assert_eq!(outside, !0 << FLAG_BITS, "{outside:#b}");
        assert_eq!(inside, 0);
    }

    /// At subgrid points the snap moves nothing, so the template set must be
    /// exactly the light points the direct distance loop finds, including
    /// near and beyond the lattice's edge where both clip.
    #[test]
    fn template_sets_equal_direct_sets_at_subgrid_points() {
        let mut rng = Pcg64::seed_from_u64(11);
        for (cc, ki, ns) in [(20, 2.0, 4), (16, 1.1, 8), (24, 3.0, 16), (10, 1.7, 5)] {
            let (l, t) = setup(cc, ki, ns);
            let dims = l.dims().map(|d| d as i64);
            let (mut checked, mut clipped) = (0, 0);
            for _ in 0..300 {
                // Subgrid coordinates over the lattice and 3 steps beyond.
                let g = [0, 1, 2].map(|k| rng.gen_range(-3 * ns as i64..(dims[k] + 3) * ns as i64));
                let q = Vec3::from_array(g.map(|v| v as f32 / ns as f32));
                let p = l.origin() + l.h() * q;
                if near_tie(&l, p) {
                    continue;
                }
                let placed = t.place(&l, p).expect("finite point");
                let snapped = [0, 1, 2].map(|k| placed.base[k] * ns as i64);
                assert!(
                    (0..3).all(|k| (snapped[k] - g[k]).abs() < ns as i64),
                    "snap moved a subgrid point to another cell"
                );
                clipped += usize::from(placed.clip.is_some());
                let mut direct = Vec::new();
                l.sphere_candidates(p, &mut direct);
                direct.sort_by_key(|&i| l.linear(i));
                assert_eq!(
                    template_set(&t, &l, p),
                    direct,
                    "cc {cc} ki {ki} ns {ns} g {g:?}"
                );
                checked += 1;
            }
            assert!(
                checked > 200 && clipped > 10,
                "{checked} checked, {clipped} clipped"
            );
        }
    }

    /// Every point of the scene box (and a hair outside, as rounding may put
    /// a hit) has the template's whole reach inside the lattice, so the hot
    /// loop needs no per-candidate bounds check there.
    #[test]
    fn templates_at_scene_box_points_never_leave_the_lattice() {
        for (cc, ki, ns) in [
            (20, 2.0, 4),
            (16, 1.1, 16),
            (24, 3.0, 16),
            (7, 0.4, 3),
            (9, 16.0, 1),
        ] {
            let (l, t) = setup(cc, ki, ns);
            let b = Aabb::new(Vec3::new(-1.0, 0.0, -0.5), Vec3::new(1.0, 0.7, 1.5));
            let e = 1e-5 * l.h();
            let mut rng = Pcg64::seed_from_u64(u64::from(cc));
            for c in 0..2000u32 {
                // Corners and edges of the box, or random points on it.
                let pick = |bit: u32, lo: f32, hi: f32, u: f32| match (c / 8) % 3 {
                    0 if c & bit == 0 => lo - e,
                    0 => hi + e,
                    _ if c & bit == 0 => lo + u * (hi - lo),
                    _ if c & (bit << 3) == 0 => lo - e,
                    _ => hi + e,
                };
                let p = Vec3::new(
                    pick(1, b.min.x, b.max.x, rng.gen()),
                    pick(2, b.min.y, b.max.y, rng.gen()),
                    pick(4, b.min.z, b.max.z, rng.gen()),
                );
                let placed = t.place(&l, p).expect("finite point");
                assert!(placed.clip.is_none(), "cc {cc} ki {ki} ns {ns} at {p:?}");
                // And independently of the template's own reach: every
                // point of the set lies in the lattice.
                let dims = l.dims().map(i64::from);
                for d in placed.set.all() {
                    let idx: [i64; 3] = std::array::from_fn(|k| placed.base[k] + i64::from(d[k]));
                    assert!(
                        (0..3).all(|k| (0..dims[k]).contains(&idx[k])),
                        "cc {cc} ki {ki} ns {ns} at {p:?}: {idx:?} outside {dims:?}"
                    );
                }
            }
        }
    }

    #[test]
    fn non_finite_points_have_no_placement() {
        let (l, t) = setup(20, 2.0, 4);
        assert!(t.place(&l, Vec3::new(f32::NAN, 0.0, 0.0)).is_none());
        assert!(t.place(&l, Vec3::new(0.0, f32::INFINITY, 0.0)).is_none());
    }
}
