//! Interpolation sets as bit masks over the box of a template's offsets,
//! and what each thread has learnt about the light points of a cell's box.
//!
//! Every template set of a snapped cell lies in the same box of offsets
//! (`lo..=hi` on each axis), so a set, the half-space in front of a shaded
//! point and the light points known to pass or fail the local filter are
//! all bit masks over that box. Formula (2) is then a few popcounts: the
//! set size is the kept points known to pass, and light i's count is those
//! that also see it. That needs every kept point's state, which shaded
//! points of the same cell met before: a thread records the decided states
//! of the points it visits per cell, and a later set whose every point is
//! recorded is counted from the masks, without reading a light point.
//!
//! The counts are the exact integers the point-by-point sum gives (f32
//! holds them exactly), and a light point's decided state never changes
//! (its bits are only ever set, `mesh.rs`), so an image does not depend on
//! what a thread happened to record first: the same for any thread count.

use std::cell::RefCell;

use glam::Vec4;
use templates_gen::Template;

use crate::mesh::FLAG_BITS;

/// Offsets per chunk: one `Vec4` of the half-space test, four mask bits.
const LANES: usize = 4;

/// Cells remembered per thread (direct-mapped).
const MEMO_CELLS: usize = 1024;

/// The largest memo entry, in words: 1024 of them are then 512 KiB per
/// thread. kI = 2 with two lights takes 8 words; kI = 3 takes 5 words per
/// mask, so up to 9 lights fit.
const MEMO_ENTRY_WORDS: usize = 64;

/// Words of an entry's last half-space test: the three f32 of h n, and the
/// interval of c0 over which its mask holds.
const PLANE_WORDS: usize = 3;

/// The box of template offsets as bits: x rows in chunks of four, so that a
/// chunk's test result (`movmskps`) is four consecutive bits that never
/// straddle a word.
#[derive(Debug)]
pub(crate) struct OffsetBox {
    lo: i32,
    side: usize,
    chunks: usize,
    words: usize,
    /// Per chunk of a row, the four dx values.
    dx: Box<[Vec4]>,
    /// Each bit's offset; a padding bit (beyond `hi` in x) is in no set.
    offsets: Box<[[i8; 3]]>,
    /// Each bit's linear lattice offset, for the dense light-mesh layout.
    linear: Option<Box<[i32]>>,
    /// Per subgrid point, in the template's entry order, its set's words.
    sets: Box<[u64]>,
    /// The union of all sets.
    any_set: Box<[u64]>,
}

impl OffsetBox {
    /// The box of `template`, whose offsets lie in `lo..=hi`.
    pub(crate) fn new(template: &Template, lo: i8, hi: i8) -> Self {
        let side = (i32::from(hi) - i32::from(lo) + 1) as usize;
        let chunks = side.div_ceil(LANES);
        let bits = LANES * chunks * side * side;
        let words = bits.div_ceil(64);
        let lo = i32::from(lo);
        let dx = (0..chunks)
            .map(|k| Vec4::from_array([0, 1, 2, 3].map(|l| (lo + (LANES * k + l) as i32) as f32)))
            .collect();
        let mut offsets = vec![[0i8; 3]; words * 64];
        for jz in 0..side {
            for jy in 0..side {
                for jx in 0..side {
                    let d = [jx, jy, jz].map(|j| (lo + j as i32) as i8);
                    offsets[bit_of(lo, side, chunks, d)] = d;
                }
            }
        }
        let ns = template.ns();
        let mut sets = vec![0u64; words * (ns * ns * ns) as usize];
        let mut at = 0;
        for c in 0..ns {
            for b in 0..ns {
                for a in 0..ns {
                    let set = template.set_for(a, b, c).map_or(&[][..], |s| s.all());
                    for &d in set {
                        let bit = bit_of(lo, side, chunks, d);
                        sets[at + bit / 64] |= 1 << (bit % 64);
                    }
                    at += words;
                }
            }
        }
        OffsetBox {
            lo,
            side,
            chunks,
            words,
            dx,
            offsets: offsets.into(),
            linear: None,
            any_set: sets
                .chunks_exact(words)
                .fold(vec![0; words], |mut all, set| {
                    all.iter_mut().zip(set).for_each(|(a, &b)| *a |= b);
                    all
                })
                .into(),
            sets: sets.into(),
        }
    }

    /// With each bit's linear offset in a dense lattice of `dims`.
    pub(crate) fn with_linear(mut self, dims: [u32; 3]) -> Self {
        let [nx, ny, _] = dims.map(i64::from);
        self.linear = Some(
            self.offsets
                .iter()
                .map(|d| {
                    let [x, y, z] = d.map(i64::from);
                    // A dense lattice has under 2^22 points, so this fits.
                    (x + nx * (y + ny * z)) as i32
                })
                .collect(),
        );
        self
    }

    pub(crate) fn words(&self) -> usize {
        self.words
    }

    pub(crate) fn offset(&self, bit: usize) -> [i8; 3] {
        self.offsets[bit]
    }

    pub(crate) fn linear(&self) -> Option<&[i32]> {
        self.linear.as_deref()
    }

    /// The union of every subgrid point's set.
    pub(crate) fn any_set(&self) -> &[u64] {
        &self.any_set
    }

    /// The set of subgrid point `index` (the template's entry order).
    pub(crate) fn set(&self, index: usize) -> &[u64] {
        &self.sets[index * self.words..(index + 1) * self.words]
    }

    /// `out` = the offsets d with `c0 + nh . d >= 0`, the half-space test
    /// n . (x - P) >= 0 for x = base + h d with c0 = n . (base - P) and
    /// nh = h n. The sum is taken as ((c0 + nh.x dx) + nh.y dy) + nh.z dz,
    /// in f32, for every offset alike, so a light point's side of the
    /// tangent plane does not depend on which set it is tested in.
    pub(crate) fn half_space(&self, c0: f32, nh: [f32; 3], out: &mut [u64]) {
        if self.side == LANES {
            out[0] = self.half_space_word(c0, nh);
            return;
        }
        // The y and z terms of every row, once per call; side <= 32.
        let mut terms = [0.0f32; 64];
        let (ty, tz) = terms.split_at_mut(32);
        for j in 0..self.side {
            let d = (self.lo + j as i32) as f32;
            ty[j] = nh[1] * d;
            tz[j] = nh[2] * d;
        }
        let (ty, tz) = (&ty[..self.side], &tz[..self.side]);
        let mut rows = [Vec4::ZERO; 8];
        let rows = &mut rows[..self.chunks];
        for (r, &dx) in rows.iter_mut().zip(self.dx.iter()) {
            *r = Vec4::splat(c0) + Vec4::splat(nh[0]) * dx;
        }
        let (mut word, mut shift, mut at) = (0u64, 0, 0);
        for &z in tz {
            let z = Vec4::splat(z);
            for &y in ty {
                let y = Vec4::splat(y);
                for &r in rows.iter() {
                    let t = (r + y) + z;
                    word |= u64::from(t.cmpge(Vec4::ZERO).bitmask()) << shift;
                    shift += LANES;
                    if shift == 64 {
                        out[at] = word;
                        (word, shift, at) = (0, 0, at + 1);
                    }
                }
            }
        }
        if shift > 0 {
            out[at] = word;
        }
    }

    /// [`Self::half_space`] of a box of side 4 (kI <= 2: two of the
    /// paper's three settings): one word of 16 rows, unrolled.
    #[inline]
    fn half_space_word(&self, c0: f32, nh: [f32; 3]) -> u64 {
        let r = Vec4::splat(c0) + Vec4::splat(nh[0]) * self.dx[0];
        let d: [f32; LANES] = [0, 1, 2, 3].map(|j| (self.lo + j) as f32);
        let ty = d.map(|d| Vec4::splat(nh[1] * d));
        let tz = d.map(|d| Vec4::splat(nh[2] * d));
        let mut word = 0u64;
        for (jz, &z) in tz.iter().enumerate() {
            for (jy, &y) in ty.iter().enumerate() {
                let t = (r + y) + z;
                let bits = u64::from(t.cmpge(Vec4::ZERO).bitmask());
                word |= bits << (LANES * (jy + LANES * jz));
            }
        }
        word
    }
}

/// Bit of offset `d` in the box: x in chunks of four, then y, then z.
fn bit_of(lo: i32, side: usize, chunks: usize, d: [i8; 3]) -> usize {
    let [jx, jy, jz] = d.map(|v| (i32::from(v) - lo) as usize);
    LANES * (jx / LANES + chunks * (jy + side * jz)) + jx % LANES
}

/// Per thread: the masks of recently met cells, and the scratch words of
/// a set formed without them.
pub(crate) struct CellMemo {
    /// The [`crate::LmmVisibility`] the entries belong to.
    owner: u64,
    words: usize,
    lights: usize,
    /// Whether entries are kept at all (else only `kept` is used).
    enabled: bool,
    /// Per entry, its cell's linear lattice index plus one (0: empty).
    keys: Vec<u64>,
    /// Per entry: known-kept, known-dropped and the last half-space mask,
    /// one mask per light, and the plane of that half-space test (see
    /// [`CellEntry::half_space`]).
    masks: Vec<u64>,
    kept: Vec<u64>,
}

thread_local! {
    static MEMO: RefCell<CellMemo> = const { RefCell::new(CellMemo::empty()) };
}

/// Box sizes whose entries are kept: one word (kI <= 2), five (kI <= 3)
/// and eight (kI <= 4); a larger box's masks would not fit an entry.
/// `LmmVisibility::gather_box` has one instance of its loop for each.
const REMEMBERED_WORDS: [usize; 3] = [1, 5, 8];

impl CellMemo {
    const fn empty() -> Self {
        CellMemo {
            owner: u64::MAX,
            words: 0,
            lights: 0,
            enabled: false,
            keys: Vec::new(),
            masks: Vec::new(),
            kept: Vec::new(),
        }
    }

    /// Runs `f` with this thread's memo for `owner`, cleared first if it
    /// held another owner's entries. Entries are kept only when `remember`
    /// and the lights' masks fit in [`MEMO_ENTRY_WORDS`]. A thread keeps
    /// one owner's entries at a time: queries alternating between two
    /// light meshes clear them each time (correct, without their gain).
    pub(crate) fn with<R>(
        owner: u64,
        words: usize,
        lights: usize,
        remember: bool,
        f: impl FnOnce(&mut CellMemo) -> R,
    ) -> R {
        MEMO.with(|cell| match cell.try_borrow_mut() {
            Ok(mut memo) => {
                memo.claim(owner, words, lights, remember);
                f(&mut memo)
            }
            // Only reachable by re-entry from inside an accelerator call:
            // correct, just not allocation-free.
            Err(_) => {
                let mut memo = CellMemo::empty();
                memo.claim(owner, words, lights, false);
                f(&mut memo)
            }
        })
    }

    #[inline]
    fn claim(&mut self, owner: u64, words: usize, lights: usize, remember: bool) {
        if self.owner != owner || self.words != words || self.lights != lights {
            self.reset(owner, words, lights, remember);
        }
    }

    #[cold]
    fn reset(&mut self, owner: u64, words: usize, lights: usize, remember: bool) {
        self.owner = owner;
        self.words = words;
        self.lights = lights;
        self.enabled = remember
            // The flag word holds the light bits of up to 27 lights.
            && lights <= 32 - FLAG_BITS
            && REMEMBERED_WORDS.contains(&words)
            && self.stride() <= MEMO_ENTRY_WORDS;
        self.kept = vec![0; words];
        self.keys = vec![0; if self.enabled { MEMO_CELLS } else { 0 }];
        self.masks = vec![0; self.keys.len() * self.stride()];
    }

    fn stride(&self) -> usize {
        self.words * (3 + self.lights) + PLANE_WORDS
    }

    /// Whether entries are kept (with `W` = the box's words, one of
    /// [`REMEMBERED_WORDS`]).
    pub(crate) fn remembers(&self) -> bool {
        self.enabled
    }

    /// Scratch words for a set formed without entries.
    pub(crate) fn kept(&mut self) -> &mut [u64] {
        &mut self.kept
    }

    /// The entry of the cell with linear index `cell`, emptied if it held
    /// another; `None` unless entries are kept for boxes of `W` words.
    #[inline]
    pub(crate) fn entry<const W: usize>(&mut self, cell: u64) -> Option<CellEntry<'_, W>> {
        if !self.enabled || self.words != W {
            return None;
        }
        // Fibonacci hashing: neighbouring cells land far apart.
        let slot = (cell.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 54) as usize % MEMO_CELLS;
        let stride = self.stride();
        let all = self.masks.get_mut(slot * stride..(slot + 1) * stride)?;
        let (head, plane) = all.split_at_mut(stride - PLANE_WORDS);
        let (pass, rest) = head.split_first_chunk_mut::<W>()?;
        let (fail, rest) = rest.split_first_chunk_mut::<W>()?;
        let (half, sees) = rest.split_first_chunk_mut::<W>()?;
        let mut entry = CellEntry {
            pass,
            fail,
            half,
            sees,
            plane: plane.try_into().ok()?,
        };
        if self.keys[slot] != cell + 1 {
            self.keys[slot] = cell + 1;
            entry.clear();
        }
        Some(entry)
    }
}

/// Where the points of a set formed one by one report what they showed.
pub(crate) trait Recorder {
    /// The point at `bit` passes the filter, with flag word `flags`.
    fn pass(&mut self, bit: usize, flags: u32);
    /// The point at `bit` fails the filter.
    fn fail(&mut self, bit: usize);
}

/// No entry: nothing recorded.
impl Recorder for () {
    fn pass(&mut self, _: usize, _: u32) {}
    fn fail(&mut self, _: usize) {}
}

/// What a thread knows of one cell's box of light points (`W` words a
/// mask).
pub(crate) struct CellEntry<'m, const W: usize> {
    pass: &'m mut [u64; W],
    fail: &'m mut [u64; W],
    half: &'m mut [u64; W],
    /// Per light, `W` words: the recorded passing points that see it.
    sees: &'m mut [u64],
    /// h n's x and y bits, its z bits and the interval's low end, its high
    /// end.
    plane: &'m mut [u64; PLANE_WORDS],
}

impl<const W: usize> CellEntry<'_, W> {
    fn clear(&mut self) {
        *self.pass = [0; W];
        *self.fail = [0; W];
        *self.half = [0; W];
        self.sees.fill(0);
        // An empty interval, c0 in [1, 0]: no test is reused from it.
        *self.plane = [0, u64::from(1.0f32.to_bits()), 0];
    }

    /// [`OffsetBox::half_space`] into `out`, reusing this cell's last test
    /// when `nh` is the same and `c0` lies in the interval over which that
    /// test's mask was found: every bit of the mask is a monotone function
    /// of c0 (the sign of c0 plus fixed terms, and rounded addition is
    /// monotone), so a mask found at both ends of an interval holds inside
    /// it. On a surface of one normal the shaded points of a cell differ
    /// in c0 by rounding only.
    #[inline]
    pub(crate) fn half_space(&mut self, bx: &OffsetBox, c0: f32, nh: [f32; 3], out: &mut [u64; W]) {
        let [xy, z_lo, hi] = *self.plane;
        let (lo, hi) = (f32::from_bits(z_lo as u32), f32::from_bits(hi as u32));
        let nxy = u64::from(nh[0].to_bits()) << 32 | u64::from(nh[1].to_bits());
        let nz = u64::from(nh[2].to_bits()) << 32;
        // An empty entry's interval is [1, 0]: never the same plane.
        let same_plane = lo <= hi && xy == nxy && z_lo >> 32 << 32 == nz;
        if same_plane && lo <= c0 && c0 <= hi {
            *out = *self.half;
            return;
        }
        bx.half_space(c0, nh, out);
        let (lo, hi) = if same_plane && *out == *self.half {
            (lo.min(c0), hi.max(c0))
        } else {
            *self.half = *out;
            (c0, c0)
        };
        *self.plane = [nxy, nz | u64::from(lo.to_bits()), u64::from(hi.to_bits())];
    }

    /// The points of `within` in front of the last half-space test that
    /// are not recorded yet.
    #[inline]
    pub(crate) fn unrecorded(&self, within: &[u64]) -> [u64; W] {
        std::array::from_fn(|i| within[i] & self.half[i] & !(self.pass[i] | self.fail[i]))
    }

    /// Whether every point of `kept` is known to pass or fail the filter.
    #[inline]
    pub(crate) fn covers(&self, kept: &[u64; W]) -> bool {
        (0..W).all(|i| kept[i] & !(self.pass[i] | self.fail[i]) == 0)
    }

    /// Formula (2)'s sums for a set it [`covers`](Self::covers): writes to
    /// `out[i]` how many points of `kept` that pass see light `first + i`,
    /// and returns how many pass.
    #[inline]
    pub(crate) fn counts(&self, kept: &[u64; W], first: usize, out: &mut [f32]) -> u32 {
        let ones = |mask: &[u64]| -> u32 {
            kept.iter()
                .zip(mask)
                .map(|(&k, &m)| (k & m).count_ones())
                .sum()
        };
        let sees = self.sees.get(first * W..).unwrap_or_default();
        for (v, sees) in out.iter_mut().zip(sees.chunks_exact(W)) {
            *v = ones(sees) as f32;
        }
        ones(self.pass)
    }
}

impl<const W: usize> Recorder for CellEntry<'_, W> {
    #[inline]
    fn pass(&mut self, bit: usize, flags: u32) {
        let (word, b) = (bit / 64, 1u64 << (bit % 64));
        self.pass[word] |= b;
        let lights = self.sees.len() / W;
        let mut sees = (flags >> FLAG_BITS) & ((1u32 << lights) - 1);
        while sees != 0 {
            let light = sees.trailing_zeros() as usize;
            sees &= sees - 1;
            self.sees[light * W + word] |= b;
        }
    }

    #[inline]
    fn fail(&mut self, bit: usize) {
        self.fail[bit / 64] |= 1u64 << (bit % 64);
    }
}

#[cfg(test)]
mod tests {
    use templates_gen::Params;

    use super::*;

    fn template(ki: f32) -> (Template, i8, i8) {
        let params = Params::new(4, ki).expect("valid parameters");
        let (lo, hi) = params.offset_bounds();
        (Template::generate(params), lo, hi)
    }

    #[test]
    fn every_set_offset_has_its_own_bit_and_the_set_masks_hold_exactly_the_sets() {
        for ki in [1.1, 2.0, 3.0, 4.5] {
            let (t, lo, hi) = template(ki);
            let bx = OffsetBox::new(&t, lo, hi);
            let mut seen = std::collections::HashSet::new();
            for (i, &d) in bx.offsets.iter().enumerate() {
                let inside = d.iter().all(|&v| (lo..=hi).contains(&v));
                assert!(inside, "ki {ki}: bit {i} has {d:?}");
                seen.insert(d);
            }
            let side = (hi - lo + 1) as usize;
            assert_eq!(seen.len(), side * side * side, "ki {ki}");
            for (index, (a, b, c)) in (0..4)
                .flat_map(|c| (0..4).flat_map(move |b| (0..4).map(move |a| (a, b, c))))
                .enumerate()
            {
                let want: std::collections::BTreeSet<_> = t
                    .set_for(a, b, c)
                    .expect("in range")
                    .all()
                    .iter()
                    .copied()
                    .collect();
                let words = bx.set(index);
                let got: std::collections::BTreeSet<_> = (0..words.len() * 64)
                    .filter(|&bit| words[bit / 64] >> (bit % 64) & 1 == 1)
                    .map(|bit| bx.offset(bit))
                    .collect();
                assert_eq!(got, want, "ki {ki}, subgrid point {index}");
            }
        }
    }

    #[test]
    fn half_space_bits_match_the_scalar_test_of_each_offset() {
        let (t, lo, hi) = template(3.0);
        let bx = OffsetBox::new(&t, lo, hi);
        let mut out = vec![0; bx.words()];
        for (c0, nh) in [
            (0.3f32, [0.0f32, 1.0, 0.0]),
            (-0.7, [0.6, -0.48, 0.64]),
            (0.0, [-0.2, 0.1, 0.97]),
        ] {
            bx.half_space(c0, nh, &mut out);
            for jz in lo..=hi {
                for jy in lo..=hi {
                    for jx in lo..=hi {
                        let d = [jx, jy, jz];
                        let bit = bit_of(i32::from(lo), bx.side, bx.chunks, d);
                        let [x, y, z] = d.map(f32::from);
                        let t = ((c0 + nh[0] * x) + nh[1] * y) + nh[2] * z;
                        let set = out[bit / 64] >> (bit % 64) & 1 == 1;
                        assert_eq!(set, t >= 0.0, "c0 {c0}, nh {nh:?}, d {d:?}");
                    }
                }
            }
        }
    }

    #[test]
    fn an_entry_counts_only_what_it_recorded() {
        let mut memo = CellMemo::empty();
        memo.claim(7, 1, 2, true);
        let sees_first = 1 << FLAG_BITS;
        {
            let mut entry = memo.entry::<1>(42).expect("entries are kept");
            entry.pass(3, sees_first);
            entry.pass(5, sees_first | (2 << FLAG_BITS));
            entry.fail(9);
            assert!(entry.covers(&[1 << 3 | 1 << 5 | 1 << 9]));
            assert!(!entry.covers(&[1 << 3 | 1 << 4]));
            let mut n = [0.0; 2];
            let m = entry.counts(&[1 << 3 | 1 << 5 | 1 << 9], 0, &mut n);
            assert_eq!((m, n), (2, [2.0, 1.0]));
            let mut second = [0.0];
            assert_eq!(entry.counts(&[1 << 5], 1, &mut second), 1);
            assert_eq!(second, [1.0]);
        }
        assert!(
            memo.entry::<5>(42).is_none(),
            "a one-word memo has no 5-word entries"
        );
        // The same cell keeps what it learnt; another owner starts empty.
        assert!(memo.entry::<1>(42).expect("kept").covers(&[1 << 3]));
        memo.claim(8, 1, 2, true);
        assert!(!memo.entry::<1>(42).expect("kept").covers(&[1 << 3]));
    }

    #[test]
    fn a_reused_half_space_test_is_the_one_computed() {
        let (t, lo, hi) = template(2.0);
        let bx = OffsetBox::new(&t, lo, hi);
        let mut memo = CellMemo::empty();
        memo.claim(1, 1, 1, true);
        let mut rng = 0x2545_F491_4F6C_DD1Du64;
        let mut next = || {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            (rng >> 40) as f32 / (1u64 << 24) as f32 - 0.5
        };
        // Runs of shaded points on one of a few planes, their c0 close
        // together, the runs in a mixed order, some c0 far apart: whatever
        // the entry reuses must equal a fresh test.
        let planes = [
            [0.0f32, 0.3, 0.0],
            [0.1, -0.2, 0.25],
            [0.1, -0.2, -0.25],
            [0.0; 3],
        ];
        let (mut widened, mut fresh) = (0, [0u64]);
        for run in 0..300 {
            let nh = planes[run % 7 % 4];
            let start = next();
            for k in 0..10 {
                let c0 = if run % 5 == 0 {
                    next()
                } else {
                    start + 1e-7 * k as f32
                };
                let mut entry = memo.entry::<1>(5).expect("kept");
                let mut out = [0u64];
                entry.half_space(&bx, c0, nh, &mut out);
                bx.half_space(c0, nh, &mut fresh);
                assert_eq!(out, fresh, "nh {nh:?}, c0 {c0}");
            }
            let plane = *memo.entry::<1>(5).expect("kept").plane;
            let (lo, hi) = (
                f32::from_bits(plane[1] as u32),
                f32::from_bits(plane[2] as u32),
            );
            widened += usize::from(lo < hi);
        }
        assert!(widened > 100, "{widened} of 300 runs widened the interval");
        // Two planes that differ in z alone, met at the same c0.
        let (a, b) = (planes[1], planes[2]);
        let mut out = [0u64];
        for (nh, c0) in [(a, 0.05), (a, 0.050_001), (b, 0.050_000_5), (a, 0.05)] {
            memo.entry::<1>(6)
                .expect("kept")
                .half_space(&bx, c0, nh, &mut out);
            bx.half_space(c0, nh, &mut fresh);
            assert_eq!(out, fresh, "nh {nh:?}, c0 {c0}");
        }
    }
}
