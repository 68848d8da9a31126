//! Lock-free storage of light-point states: dense for small lattices,
//! sparse bricks for large ones.
//!
//! A light point's state s = <f, V_0 .. V_{nL-1}, l> lives in `words`
//! consecutive `AtomicU32`s: word 0 holds the flag bits below, then the
//! visibility bit of light i sits at bit `FLAG_BITS + i` of the
//! concatenated words. Points are grouped into bricks of 4^3 points (one
//! allocation each), bricks into chunks of 8^3 bricks; the dense top table
//! has one `OnceLock` per chunk. A chunk or brick is allocated the first time
//! one of its points is written, so memory follows the touched points.
//! A lattice whose every point fits in [`DENSE_MAX_BYTES`] is instead one
//! flat array: it costs less than the tables would, and a lookup is one
//! multiply-add instead of two table loads (the lookup runs for every
//! candidate of every interpolation set).
//!
//! Bits are only ever set (`fetch_or`), never cleared, and every value
//! written is a deterministic function of the light point (see `lmm.rs`), so
//! two threads racing on a point write identical bits and the stored state
//! does not depend on scheduling.

use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::OnceLock;

use crate::lattice::{block_key, block_parity, Lattice, LatticeIndex};

/// Visibility bits are valid.
pub(crate) const VIS_INIT: u32 = 1 << 0;
/// The local class (inside / open-near / surface-near) has been decided.
pub(crate) const CLASS_KNOWN: u32 = 1 << 1;
/// Inside a closed object (by crossing parity).
pub(crate) const INSIDE: u32 = 1 << 2;
/// An open triangle comes within r: parity is not trusted, `ot` is used.
pub(crate) const OPEN_NEAR: u32 = 1 << 3;
/// A closed triangle comes within a rounding margin: parity could depend
/// on which shaded point computed it, so `ot` is used.
pub(crate) const SURFACE_NEAR: u32 = 1 << 4;
pub(crate) const FLAG_BITS: usize = 5;

const BRICK_SHIFT: u32 = 2;
const BRICK_POINTS: usize = 1 << (3 * BRICK_SHIFT);
const CHUNK_SHIFT: u32 = 3;
const CHUNK_BRICKS: usize = 1 << (3 * CHUNK_SHIFT);
/// Light points per axis of one chunk.
pub(crate) const CHUNK_POINTS: u32 = 1 << (BRICK_SHIFT + CHUNK_SHIFT);
/// Cap on the top table (24 bytes per entry): 2^22 entries is 96 MiB.
pub(crate) const MAX_CHUNKS: u64 = 1 << 22;
/// The largest lattice stored densely: far below the memory bounds the
/// sparse layout exists for (issue 3: 512 MiB at CC = 400), so the dense
/// layout never decides whether a render fits.
pub const DENSE_MAX_BYTES: u64 = 16 << 20;

type Brick = Box<[AtomicU32]>;
type Chunk = Box<[OnceLock<Brick>]>;

/// The light mesh: lattice geometry plus the lazily filled point states.
pub struct LightMesh {
    lattice: Lattice,
    n_lights: usize,
    words: usize,
    storage: Storage,
}

enum Storage {
    /// `words` per point, in the lattice's x-fastest linear order.
    Dense(Box<[AtomicU32]>),
    Sparse {
        chunk_dims: [u32; 3],
        chunks: Box<[OnceLock<Chunk>]>,
    },
}

/// How a [`LightMesh`] stores its points.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Layout {
    /// Dense when the whole lattice fits in [`DENSE_MAX_BYTES`].
    Auto,
    Sparse,
}

impl std::fmt::Debug for LightMesh {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LightMesh")
            .field("lattice", &self.lattice)
            .field("n_lights", &self.n_lights)
            .field("words_per_point", &self.words)
            .field("dense", &matches!(self.storage, Storage::Dense(_)))
            .finish_non_exhaustive()
    }
}

/// What is known about a light point's position relative to the geometry
/// (the `ct` mode's l bit and the two reasons to distrust it).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LocalClass {
    /// Not decided yet (only `ct` decides it).
    Unknown,
    Outside,
    Inside,
    /// An open triangle lies within r: filtered by exact short rays.
    OpenNear,
    /// A closed triangle lies within the rounding margin: filtered by exact
    /// short rays.
    SurfaceNear,
}

/// The decoded state of one light point.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PointState {
    /// Per light, whether the light point sees it; `None` until computed.
    pub visibility: Option<Vec<bool>>,
    pub class: LocalClass,
}

/// Figures for the render summary.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LightMeshStats {
    /// Light points of the whole lattice.
    pub points_total: u64,
    /// Light points whose visibility bits were computed.
    pub points_initialised: u64,
    /// Light points whose local class was decided (`ct` only).
    pub points_classified: u64,
    pub bricks_allocated: u64,
    pub chunks_allocated: u64,
    /// Bytes held by the top table, the allocated chunks and bricks (or
    /// the dense array).
    pub memory_bytes: u64,
    /// Bytes of the triangle range grids built for `ct` (0 otherwise).
    pub ct_grid_bytes: u64,
    /// Whether the lattice is stored as one flat array (no bricks).
    pub dense: bool,
}

/// The dense layout's point words, indexed by linear lattice index: lets a
/// caller that precomputed linear offsets skip the per-point index
/// arithmetic of [`LightMesh::slot_via`].
#[derive(Clone, Copy)]
pub(crate) struct DenseSlots<'m> {
    all: &'m [AtomicU32],
    words: usize,
}

impl<'m> DenseSlots<'m> {
    #[inline(always)]
    pub(crate) fn slot(&self, linear: usize) -> PointSlot<'m> {
        let at = linear * self.words;
        PointSlot {
            words: &self.all[at..at + self.words],
        }
    }
}

/// The bricks of recent lookups (see [`LightMesh::slot_via`]): one slot
/// per parity of the brick's three coordinates, so that the up to eight
/// bricks one interpolation set spans (4-point bricks, a set about 5
/// points across at kI 2) stay remembered together.
pub(crate) struct BrickCursor<'m> {
    /// Per slot: the brick's coordinates, packed (`u64::MAX`: empty), and
    /// its words.
    slots: [(u64, &'m [AtomicU32]); 8],
}

impl Default for BrickCursor<'_> {
    fn default() -> Self {
        BrickCursor {
            slots: [(u64::MAX, &[]); 8],
        }
    }
}

/// The words of one light point.
#[derive(Clone, Copy)]
pub(crate) struct PointSlot<'a> {
    words: &'a [AtomicU32],
}

impl<'a> PointSlot<'a> {
    /// Flag word, with Acquire so that bits published before a flag are
    /// visible once the flag is.
    #[inline]
    pub(crate) fn flags(&self) -> u32 {
        self.words[0].load(Ordering::Acquire)
    }

    /// Sets flag bits; returns the word after the update.
    pub(crate) fn publish_flags(&self, bits: u32) -> u32 {
        self.words[0].fetch_or(bits, Ordering::AcqRel) | bits
    }

    /// Writes the visibility bits (`sees(i)` for each light, computed
    /// here), then `VIS_INIT` with Release, so a reader that sees
    /// `VIS_INIT` also sees every light's bit. Returns the flag word.
    pub(crate) fn publish_visibility(
        &self,
        n_lights: usize,
        mut sees: impl FnMut(usize) -> bool,
    ) -> u32 {
        let mut word0 = VIS_INIT;
        for w in (0..self.words.len()).rev() {
            let mut bits = 0u32;
            for b in 0..32 {
                let pos = 32 * w + b;
                if pos >= FLAG_BITS && pos - FLAG_BITS < n_lights && sees(pos - FLAG_BITS) {
                    bits |= 1 << b;
                }
            }
            if w == 0 {
                word0 |= bits;
            } else if bits != 0 {
                self.words[w].fetch_or(bits, Ordering::Release);
            }
        }
        self.publish_flags(word0)
    }

    /// Adds 1 to `out[k]` for every light `first + k` this point sees.
    /// `flags` must be a flag word with `VIS_INIT`, read by [`Self::flags`].
    #[inline]
    pub(crate) fn accumulate(&self, flags: u32, first: usize, out: &mut [f32]) {
        add_bits(0, flags >> FLAG_BITS, 1.0, first, out);
        self.accumulate_extra(first, out);
    }

    /// The part of [`Self::accumulate`] beyond the flag word (lights from
    /// `32 - FLAG_BITS` on).
    #[inline]
    pub(crate) fn accumulate_extra(&self, first: usize, out: &mut [f32]) {
        // Up to 27 lights there is no extra word; the test keeps the loop's
        // setup out of the hot path.
        if self.words.len() < 2 {
            return;
        }
        for (w, word) in self.words.iter().enumerate().skip(1) {
            // Ordered by the Acquire load of the flag word.
            add_bits(
                32 * w - FLAG_BITS,
                word.load(Ordering::Relaxed),
                1.0,
                first,
                out,
            );
        }
    }
}

/// Adds `weight` to `out[k]` for every set bit `b` of `bits` with
/// `base + b = first + k`.
#[inline]
pub(crate) fn add_bits(base: usize, mut bits: u32, weight: f32, first: usize, out: &mut [f32]) {
    let end = first + out.len();
    while bits != 0 {
        let b = bits.trailing_zeros() as usize;
        bits &= bits - 1;
        let light = base + b;
        if light >= first && light < end {
            out[light - first] += weight;
        }
    }
}

impl LightMesh {
    pub fn new(lattice: Lattice, n_lights: usize) -> Self {
        Self::with_layout(lattice, n_lights, Layout::Auto)
    }

    pub fn with_layout(lattice: Lattice, n_lights: usize, layout: Layout) -> Self {
        let words = (FLAG_BITS + n_lights).div_ceil(32);
        let dense_bytes = lattice.points_total().saturating_mul(4 * words as u64);
        let storage = if layout == Layout::Auto && dense_bytes <= DENSE_MAX_BYTES {
            let n = lattice.points_total() as usize * words;
            Storage::Dense((0..n).map(|_| AtomicU32::new(0)).collect())
        } else {
            let chunk_dims = lattice.dims().map(|d| d.div_ceil(CHUNK_POINTS));
            let n_chunks = chunk_dims.iter().map(|&d| d as usize).product();
            Storage::Sparse {
                chunk_dims,
                chunks: (0..n_chunks).map(|_| OnceLock::new()).collect(),
            }
        };
        LightMesh {
            lattice,
            n_lights,
            words,
            storage,
        }
    }

    pub fn lattice(&self) -> &Lattice {
        &self.lattice
    }

    pub fn n_lights(&self) -> usize {
        self.n_lights
    }

    /// (chunk, brick in chunk, point in brick) of a lattice index.
    #[inline]
    fn locate(chunk_dims: [u32; 3], idx: LatticeIndex) -> (usize, usize, usize) {
        let bmask = (1u32 << BRICK_SHIFT) - 1;
        let cmask = (1u32 << CHUNK_SHIFT) - 1;
        let cs = BRICK_SHIFT + CHUNK_SHIFT;
        let [cx, cy, cz] = chunk_dims.map(|d| d as usize);
        let chunk =
            (idx[0] >> cs) as usize + cx * ((idx[1] >> cs) as usize + cy * (idx[2] >> cs) as usize);
        debug_assert!(chunk < cx * cy * cz);
        let b = idx.map(|v| (v >> BRICK_SHIFT) & cmask);
        let brick = (b[0] | (b[1] << CHUNK_SHIFT) | (b[2] << (2 * CHUNK_SHIFT))) as usize;
        let p = idx.map(|v| v & bmask);
        let point = (p[0] | (p[1] << BRICK_SHIFT) | (p[2] << (2 * BRICK_SHIFT))) as usize;
        (chunk, brick, point)
    }

    /// The point's words, allocating its chunk and brick on first touch
    /// (sparse layout). `idx` must lie inside the lattice. The brick is
    /// remembered in `cursor`: the candidates of one interpolation set lie
    /// in a few bricks and come in x-fastest order, so most lookups hit the
    /// remembered brick and skip the chunk table.
    #[inline(always)]
    pub(crate) fn slot_via<'m>(
        &'m self,
        idx: LatticeIndex,
        cursor: &mut BrickCursor<'m>,
    ) -> PointSlot<'m> {
        let words = self.words;
        let (chunk_dims, chunks) = match &self.storage {
            Storage::Dense(all) => {
                let i = self.lattice.linear(idx) as usize;
                return PointSlot {
                    words: &all[i * words..(i + 1) * words],
                };
            }
            Storage::Sparse { chunk_dims, chunks } => (*chunk_dims, chunks),
        };
        let key = block_key(idx, BRICK_SHIFT);
        let slot = &mut cursor.slots[block_parity(key)];
        if slot.0 != key {
            let (c, b, _) = Self::locate(chunk_dims, idx);
            *slot = (key, self.brick(&chunks[c], b));
        }
        let bmask = (1u32 << BRICK_SHIFT) - 1;
        let [px, py, pz] = idx.map(|v| v & bmask);
        let p = (px | py << BRICK_SHIFT | pz << (2 * BRICK_SHIFT)) as usize;
        PointSlot {
            words: &slot.1[p * words..(p + 1) * words],
        }
    }

    /// The point words of the dense layout (`None` when sparse).
    pub(crate) fn dense(&self) -> Option<DenseSlots<'_>> {
        match &self.storage {
            Storage::Dense(all) => Some(DenseSlots {
                all,
                words: self.words,
            }),
            Storage::Sparse { .. } => None,
        }
    }

    #[inline(never)]
    fn brick<'m>(&self, chunk: &'m OnceLock<Chunk>, b: usize) -> &'m [AtomicU32] {
        let chunk = chunk.get_or_init(|| (0..CHUNK_BRICKS).map(|_| OnceLock::new()).collect());
        let words = self.words;
        chunk[b].get_or_init(|| {
            (0..BRICK_POINTS * words)
                .map(|_| AtomicU32::new(0))
                .collect()
        })
    }

    fn peek(&self, idx: LatticeIndex) -> Option<PointSlot<'_>> {
        let w = self.words;
        let (words, p) = match &self.storage {
            Storage::Dense(all) => (&all[..], self.lattice.linear(idx) as usize),
            Storage::Sparse { chunk_dims, chunks } => {
                let (c, b, p) = Self::locate(*chunk_dims, idx);
                (&chunks.get(c)?.get()?.get(b)?.get()?[..], p)
            }
        };
        Some(PointSlot {
            words: words.get(p * w..(p + 1) * w)?,
        })
    }

    /// The decoded state of one light point (all unknown if never touched
    /// or outside the lattice).
    pub fn point_state(&self, idx: LatticeIndex) -> PointState {
        let inside = idx.iter().zip(self.lattice.dims()).all(|(&i, d)| i < d);
        let Some(slot) = inside.then(|| self.peek(idx)).flatten() else {
            return PointState {
                visibility: None,
                class: LocalClass::Unknown,
            };
        };
        let flags = slot.flags();
        let visibility = (flags & VIS_INIT != 0).then(|| {
            let mut seen = vec![0.0f32; self.n_lights];
            slot.accumulate(flags, 0, &mut seen);
            seen.iter().map(|&v| v > 0.0).collect()
        });
        let class = if flags & CLASS_KNOWN == 0 {
            LocalClass::Unknown
        } else if flags & OPEN_NEAR != 0 {
            LocalClass::OpenNear
        } else if flags & SURFACE_NEAR != 0 {
            LocalClass::SurfaceNear
        } else if flags & INSIDE != 0 {
            LocalClass::Inside
        } else {
            LocalClass::Outside
        };
        PointState { visibility, class }
    }

    /// Calls `visit(lattice index, raw words)` for every light point with
    /// any bit set, in no particular order.
    fn for_each_touched(&self, mut visit: impl FnMut(LatticeIndex, &[AtomicU32])) {
        let (chunk_dims, chunks) = match &self.storage {
            Storage::Dense(all) => {
                let [nx, ny, _] = self.lattice.dims();
                for (i, words) in all.chunks_exact(self.words).enumerate() {
                    if words[0].load(Ordering::Acquire) != 0 {
                        let i = i as u32;
                        visit([i % nx, (i / nx) % ny, i / (nx * ny)], words);
                    }
                }
                return;
            }
            Storage::Sparse { chunk_dims, chunks } => (chunk_dims, chunks),
        };
        let [cx, cy, _] = *chunk_dims;
        let cmask = (1u32 << CHUNK_SHIFT) - 1;
        let bmask = (1u32 << BRICK_SHIFT) - 1;
        for (c, chunk) in chunks.iter().enumerate() {
            let Some(chunk) = chunk.get() else { continue };
            let c = c as u32;
            let corner =
                [c % cx, (c / cx) % cy, c / (cx * cy)].map(|v| v << (BRICK_SHIFT + CHUNK_SHIFT));
            for (b, brick) in chunk.iter().enumerate() {
                let Some(brick) = brick.get() else { continue };
                let b = b as u32;
                let bc = [
                    b & cmask,
                    (b >> CHUNK_SHIFT) & cmask,
                    b >> (2 * CHUNK_SHIFT),
                ];
                for (p, words) in brick.chunks_exact(self.words).enumerate() {
                    if words[0].load(Ordering::Acquire) == 0 {
                        continue;
                    }
                    let p = p as u32;
                    let pc = [
                        p & bmask,
                        (p >> BRICK_SHIFT) & bmask,
                        p >> (2 * BRICK_SHIFT),
                    ];
                    let idx = [0, 1, 2].map(|k| corner[k] + (bc[k] << BRICK_SHIFT) + pc[k]);
                    visit(idx, words);
                }
            }
        }
    }

    /// Every touched light point and its raw state words, in lattice order.
    /// Two meshes filled by the same queries in any order and on any number
    /// of threads give equal snapshots.
    pub fn snapshot(&self) -> Vec<(LatticeIndex, Vec<u32>)> {
        let mut out = Vec::new();
        self.for_each_touched(|idx, words| {
            out.push((
                idx,
                words.iter().map(|w| w.load(Ordering::Relaxed)).collect(),
            ));
        });
        out.sort_by_key(|(idx, _)| self.lattice.linear(*idx));
        out
    }

    /// Exact counts, by scanning the allocated bricks (call it when the
    /// render is done; it does not stop other threads).
    pub fn stats(&self) -> LightMeshStats {
        let mut s = LightMeshStats {
            points_total: self.lattice.points_total(),
            ..LightMeshStats::default()
        };
        self.for_each_touched(|_, words| {
            let f = words[0].load(Ordering::Acquire);
            s.points_initialised += u64::from(f & VIS_INIT != 0);
            s.points_classified += u64::from(f & CLASS_KNOWN != 0);
        });
        let chunks = match &self.storage {
            Storage::Dense(all) => {
                s.dense = true;
                s.memory_bytes = std::mem::size_of_val(&**all) as u64;
                return s;
            }
            Storage::Sparse { chunks, .. } => chunks,
        };
        for chunk in chunks.iter().filter_map(OnceLock::get) {
            s.chunks_allocated += 1;
            s.bricks_allocated += chunk.iter().filter(|b| b.get().is_some()).count() as u64;
        }
        let table = std::mem::size_of_val(&**chunks) as u64;
        let chunk_bytes = (CHUNK_BRICKS * std::mem::size_of::<OnceLock<Brick>>()) as u64;
        let brick_bytes = (BRICK_POINTS * self.words * std::mem::size_of::<AtomicU32>()) as u64;
        s.memory_bytes =
            table + s.chunks_allocated * chunk_bytes + s.bricks_allocated * brick_bytes;
        s
    }
}

#[cfg(test)]
mod tests {
    use geometry::{Aabb, Vec3};

    use super::*;

    fn mesh(n_lights: usize, layout: Layout) -> LightMesh {
        let b = Aabb::new(Vec3::ZERO, Vec3::new(4.0, 1.0, 3.0));
        LightMesh::with_layout(Lattice::new(b, 100, 2.0).expect("valid"), n_lights, layout)
    }

    #[test]
    fn small_lattices_are_dense_and_sparse_on_request() {
        assert!(mesh(1, Layout::Auto).stats().dense);
        assert!(!mesh(1, Layout::Sparse).stats().dense);
        let b = Aabb::new(Vec3::ZERO, Vec3::new(100.0, 10.0, 100.0));
        let big = LightMesh::new(Lattice::new(b, 1000, 2.0).expect("valid"), 1);
        assert!(!big.stats().dense, "10^8 points stay sparse");
    }

    #[test]
    fn locate_is_a_bijection_over_a_chunk_corner() {
        let m = mesh(1, Layout::Sparse);
        let Storage::Sparse { chunk_dims, .. } = m.storage else {
            panic!("sparse requested");
        };
        let mut seen = std::collections::HashSet::new();
        for k in 30..36 {
            for j in 0..5 {
                for i in 60..70 {
                    let at = LightMesh::locate(chunk_dims, [i, j, k]);
                    assert!(seen.insert(at), "{i} {j} {k}");
                }
            }
        }
    }

    #[test]
    fn visibility_bits_round_trip_for_many_lights() {
        for layout in [Layout::Auto, Layout::Sparse] {
            for n in [0, 1, 27, 28, 40, 100] {
                let m = mesh(n, layout);
                let idx = [70, 3, 33];
                let sees = |i: usize| i % 3 == 0 || i == n.saturating_sub(1);
                m.slot_via(idx, &mut BrickCursor::default())
                    .publish_visibility(n, sees);
                let want: Vec<bool> = (0..n).map(sees).collect();
                assert_eq!(m.point_state(idx).visibility, Some(want), "{n} lights");
                assert_eq!(m.point_state([70, 3, 34]).visibility, None);
                let s = m.stats();
                let allocated = if s.dense { (0, 0) } else { (1, 1) };
                assert_eq!(
                    (s.points_initialised, s.bricks_allocated, s.chunks_allocated),
                    (1, allocated.0, allocated.1)
                );
                let snap = m.snapshot();
                assert_eq!(snap.len(), 1);
                assert_eq!(snap[0].0, idx);
            }
        }
    }

    #[test]
    fn dense_and_sparse_hold_the_same_states() {
        let (dense, sparse) = (mesh(3, Layout::Auto), mesh(3, Layout::Sparse));
        let dims = dense.lattice().dims();
        // A deterministic scatter over the whole lattice, with a cursor
        // reused across bricks as the interpolation loop does.
        let points: Vec<LatticeIndex> = (0..5000u32)
            .map(|i| {
                let h = i.wrapping_mul(2_654_435_761);
                [h % dims[0], (h >> 8) % dims[1], (h >> 16) % dims[2]]
            })
            .collect();
        for m in [&dense, &sparse] {
            let mut cursor = BrickCursor::default();
            for (i, &idx) in points.iter().enumerate() {
                let slot = m.slot_via(idx, &mut cursor);
                if i % 3 == 0 {
                    slot.publish_flags(CLASS_KNOWN | INSIDE);
                } else {
                    slot.publish_visibility(3, |l| (i + l) % 2 == 0);
                }
            }
        }
        assert_eq!(dense.snapshot(), sparse.snapshot());
        for &idx in &points {
            assert_eq!(dense.point_state(idx), sparse.point_state(idx));
        }
        let (d, s) = (dense.stats(), sparse.stats());
        assert_eq!(
            (d.points_initialised, d.points_classified),
            (s.points_initialised, s.points_classified)
        );
    }

    #[test]
    fn untouched_and_out_of_range_points_are_unknown() {
        for layout in [Layout::Auto, Layout::Sparse] {
            let m = mesh(2, layout);
            let far = m.lattice().dims();
            assert_eq!(m.point_state(far).class, LocalClass::Unknown);
            let empty = match &m.storage {
                Storage::Dense(all) => std::mem::size_of_val(&**all),
                Storage::Sparse { chunks, .. } => std::mem::size_of_val(&**chunks),
            };
            assert_eq!(m.stats().memory_bytes, empty as u64);
        }
    }
}
