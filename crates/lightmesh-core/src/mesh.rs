//! Sparse, lock-free storage of light-point states.
//!
//! A light point's state s = <f, V_0 .. V_{nL-1}, l> lives in `words`
//! consecutive `AtomicU32`s: word 0 holds the flag bits below, then the
//! visibility bit of light i sits at bit `FLAG_BITS + i` of the
//! concatenated words. Points are grouped into bricks of 4^3 points (one
//! allocation each), bricks into chunks of 8^3 bricks; the dense top table
//! has one `OnceLock` per chunk. A chunk or brick is allocated the first time
//! one of its points is written, so memory follows the touched points.
//!
//! Bits are only ever set (`fetch_or`), never cleared, and every value
//! written is a deterministic function of the light point (see `lmm.rs`), so
//! two threads racing on a point write identical bits and the stored state
//! does not depend on scheduling.

use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::OnceLock;

use crate::lattice::{Lattice, LatticeIndex};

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

type Brick = Box<[AtomicU32]>;
type Chunk = Box<[OnceLock<Brick>]>;

/// The light mesh: lattice geometry plus the lazily filled point states.
pub struct LightMesh {
    lattice: Lattice,
    n_lights: usize,
    words: usize,
    chunk_dims: [u32; 3],
    chunks: Box<[OnceLock<Chunk>]>,
}

impl std::fmt::Debug for LightMesh {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LightMesh")
            .field("lattice", &self.lattice)
            .field("n_lights", &self.n_lights)
            .field("words_per_point", &self.words)
            .field("chunk_dims", &self.chunk_dims)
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
    /// Bytes held by the top table, the allocated chunks and bricks.
    pub memory_bytes: u64,
    /// Bytes of the triangle range grids built for `ct` (0 otherwise).
    pub ct_grid_bytes: u64,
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
        let end = first + out.len();
        let mut add = |base: usize, mut bits: u32| {
            while bits != 0 {
                let b = bits.trailing_zeros() as usize;
                bits &= bits - 1;
                let light = base + b;
                if light >= first && light < end {
                    out[light - first] += 1.0;
                }
            }
        };
        add(0, flags >> FLAG_BITS);
        for (w, word) in self.words.iter().enumerate().skip(1) {
            // Ordered by the Acquire load of the flag word.
            add(32 * w - FLAG_BITS, word.load(Ordering::Relaxed));
        }
    }
}

impl LightMesh {
    pub fn new(lattice: Lattice, n_lights: usize) -> Self {
        let words = (FLAG_BITS + n_lights).div_ceil(32);
        let chunk_dims = lattice.dims().map(|d| d.div_ceil(CHUNK_POINTS));
        let n_chunks = chunk_dims.iter().map(|&d| d as usize).product();
        LightMesh {
            lattice,
            n_lights,
            words,
            chunk_dims,
            chunks: (0..n_chunks).map(|_| OnceLock::new()).collect(),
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
    fn locate(&self, idx: LatticeIndex) -> (usize, usize, usize) {
        let bmask = (1u32 << BRICK_SHIFT) - 1;
        let cmask = (1u32 << CHUNK_SHIFT) - 1;
        let cs = BRICK_SHIFT + CHUNK_SHIFT;
        let [cx, cy, cz] = self.chunk_dims.map(|d| d as usize);
        let chunk =
            (idx[0] >> cs) as usize + cx * ((idx[1] >> cs) as usize + cy * (idx[2] >> cs) as usize);
        debug_assert!(chunk < cx * cy * cz);
        let b = idx.map(|v| (v >> BRICK_SHIFT) & cmask);
        let brick = (b[0] | (b[1] << CHUNK_SHIFT) | (b[2] << (2 * CHUNK_SHIFT))) as usize;
        let p = idx.map(|v| v & bmask);
        let point = (p[0] | (p[1] << BRICK_SHIFT) | (p[2] << (2 * BRICK_SHIFT))) as usize;
        (chunk, brick, point)
    }

    /// The point's words, allocating its chunk and brick on first touch.
    /// `idx` must lie inside the lattice.
    #[inline]
    pub(crate) fn slot(&self, idx: LatticeIndex) -> PointSlot<'_> {
        let (c, b, p) = self.locate(idx);
        let chunk =
            self.chunks[c].get_or_init(|| (0..CHUNK_BRICKS).map(|_| OnceLock::new()).collect());
        let words = self.words;
        let brick = chunk[b].get_or_init(|| {
            (0..BRICK_POINTS * words)
                .map(|_| AtomicU32::new(0))
                .collect()
        });
        PointSlot {
            words: &brick[p * words..(p + 1) * words],
        }
    }

    /// The point's words if its brick exists.
    fn peek(&self, idx: LatticeIndex) -> Option<PointSlot<'_>> {
        let (c, b, p) = self.locate(idx);
        let brick = self.chunks.get(c)?.get()?.get(b)?.get()?;
        Some(PointSlot {
            words: &brick[p * self.words..(p + 1) * self.words],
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
        let [cx, cy, _] = self.chunk_dims;
        let cmask = (1u32 << CHUNK_SHIFT) - 1;
        let bmask = (1u32 << BRICK_SHIFT) - 1;
        for (c, chunk) in self.chunks.iter().enumerate() {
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
        for chunk in self.chunks.iter().filter_map(OnceLock::get) {
            s.chunks_allocated += 1;
            s.bricks_allocated += chunk.iter().filter(|b| b.get().is_some()).count() as u64;
        }
        self.for_each_touched(|_, words| {
            let f = words[0].load(Ordering::Acquire);
            s.points_initialised += u64::from(f & VIS_INIT != 0);
            s.points_classified += u64::from(f & CLASS_KNOWN != 0);
        });
        let table = std::mem::size_of_val(&*self.chunks) as u64;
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

    fn mesh(n_lights: usize) -> LightMesh {
        let b = Aabb::new(Vec3::ZERO, Vec3::new(4.0, 1.0, 3.0));
        LightMesh::new(Lattice::new(b, 100, 2.0).expect("valid"), n_lights)
    }

    #[test]
    fn locate_is_a_bijection_over_a_chunk_corner() {
        let m = mesh(1);
        let mut seen = std::collections::HashSet::new();
        for k in 30..36 {
            for j in 0..5 {
                for i in 60..70 {
                    assert!(seen.insert(m.locate([i, j, k])), "{i} {j} {k}");
                }
            }
        }
    }

    #[test]
    fn visibility_bits_round_trip_for_many_lights() {
        for n in [0, 1, 27, 28, 40, 100] {
            let m = mesh(n);
            let idx = [70, 3, 33];
            let sees = |i: usize| i % 3 == 0 || i == n.saturating_sub(1);
            m.slot(idx).publish_visibility(n, sees);
            let want: Vec<bool> = (0..n).map(sees).collect();
            assert_eq!(m.point_state(idx).visibility, Some(want), "{n} lights");
            assert_eq!(m.point_state([70, 3, 34]).visibility, None);
            let s = m.stats();
            assert_eq!(
                (s.points_initialised, s.bricks_allocated, s.chunks_allocated),
                (1, 1, 1)
            );
            let snap = m.snapshot();
            assert_eq!(snap.len(), 1);
            assert_eq!(snap[0].0, idx);
        }
    }

    #[test]
    fn untouched_and_out_of_range_points_are_unknown() {
        let m = mesh(2);
        let far = m.lattice().dims();
        assert_eq!(m.point_state(far).class, LocalClass::Unknown);
        assert_eq!(
            m.stats().memory_bytes,
            std::mem::size_of_val(&*m.chunks) as u64
        );
    }
}
