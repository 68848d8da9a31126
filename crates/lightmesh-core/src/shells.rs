//! Which closed surface each triangle lies on, for `ct`'s inside test.
//!
//! A segment's crossing parity over all closed triangles says whether its
//! end is inside a solid only while no two solids overlap and no surface
//! passes through itself: a point inside two interpenetrating boxes (a
//! table leg sunk into a floor slab, a model built from overlapping
//! parts) crosses two surfaces and would count as outside, and so would a
//! point that one self-intersecting surface wraps twice (an arm passing
//! through a torso of the same mesh). The test is therefore taken per
//! shell, a connected closed surface (`geometry::shells`), and with signed
//! crossings: a closed object's surface is consistently oriented (every
//! edge shared by two triangles of opposite orientation), so the
//! crossings of a segment counted +1 from a triangle's front and -1 from
//! its back sum to the change of the shell's winding number between its
//! ends. A point is inside when some shell winds around it a nonzero
//! number of times, relative to the eye.
//!
//! Rather than a count per shell, each shell gets a fixed pseudo-random
//! odd 64-bit key, and a segment's [`Winding`] is the wrapping sum of the
//! keys of the closed triangles it crosses, signed by side: the sum over
//! shells of each winding change times its key. It is 0 when every
//! shell's winding is unchanged; one changed shell can never give 0 (an
//! odd key is invertible modulo 2^64 and windings are small), and several
//! give 0 only if their multiples of the keys cancel (for well-mixed keys,
//! about 2^-64 for a given set). Windings of segments compose by addition
//! (a route through a third point, a light's class) as single parity bits
//! composed by XOR.

use std::ops::{Add, Range, Sub};

use geometry::{Side, Vec3};
use rayon::prelude::*;

use crate::LmmError;

/// One object of the scene as `ct` needs it: a range of the accelerator's
/// triangles, and whether the object's surface is closed (every edge
/// shared by two triangles of opposite orientation, as
/// `geometry::check_closed` says). `ct` relies on it: the crossings of a
/// surface called closed are summed as winding numbers, which a surface
/// with a hole or inconsistently oriented faces does not have (debug
/// builds check it).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ObjectSpan {
    pub triangles: Range<u32>,
    pub closed: bool,
}

impl ObjectSpan {
    pub fn closed(triangles: Range<u32>) -> Self {
        ObjectSpan {
            triangles,
            closed: true,
        }
    }

    pub fn open(triangles: Range<u32>) -> Self {
        ObjectSpan {
            triangles,
            closed: false,
        }
    }
}

/// Checks that `objects` cover triangles `0..n` in order, each once.
pub(crate) fn spans_cover(objects: &[ObjectSpan], n: usize) -> Result<(), LmmError> {
    let mut next = 0u32;
    for (span, o) in objects.iter().enumerate() {
        if o.triangles.start != next || o.triangles.end < o.triangles.start {
            return Err(LmmError::ObjectSpanOutOfOrder { span });
        }
        next = o.triangles.end;
    }
    if next as usize != n {
        return Err(LmmError::ObjectSpansCover {
            covered: next as usize,
            triangles: n,
        });
    }
    Ok(())
}

/// Per triangle, the key of its shell; 0 for a triangle of an open
/// object, which parity ignores.
#[derive(Debug)]
pub(crate) struct ShellKeys(Vec<u64>);

impl ShellKeys {
    /// `objects` must cover `tris` ([`spans_cover`]). Shells are found
    /// per closed object: two objects touching along an edge stay two.
    pub(crate) fn new(tris: &[[Vec3; 3]], objects: &[ObjectSpan]) -> Self {
        let range = |o: &ObjectSpan| o.triangles.start as usize..o.triangles.end as usize;
        // Objects in parallel (the garden's 150 take 150 M instructions),
        // numbered in order after.
        let closed: Vec<&ObjectSpan> = objects.iter().filter(|o| o.closed).collect();
        debug_assert!(
            closed
                .iter()
                .all(|o| geometry::check_closed(&tris[range(o)]).is_closed()),
            "an object span called closed is not"
        );
        let shells: Vec<Vec<u32>> = closed
            .par_iter()
            .map(|o| geometry::shells(&tris[range(o)]))
            .collect();
        let mut keys = vec![0; tris.len()];
        let mut first = 0u64;
        for (o, shells) in closed.iter().zip(&shells) {
            for (key, &s) in keys[range(o)].iter_mut().zip(shells) {
                *key = shell_key(first + u64::from(s));
            }
            first += shells.iter().max().map_or(0, |&m| u64::from(m) + 1);
        }
        ShellKeys(keys)
    }

    /// The winding change of crossing triangle `t` from `side` (zero for
    /// an open triangle).
    #[inline]
    pub(crate) fn crossing(&self, t: usize, side: Side) -> Winding {
        let key = self.0[t];
        Winding(match side {
            Side::Front => key,
            Side::Back => key.wrapping_neg(),
        })
    }

    pub(crate) fn is_open(&self, t: usize) -> bool {
        self.0[t] == 0
    }
}

/// The windings of the closed shells a segment changes, each times its
/// shell's key (module docs); zero when it changes none.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(crate) struct Winding(u64);

impl Winding {
    pub(crate) fn is_zero(self) -> bool {
        self.0 == 0
    }

    /// `n` times this winding, by multiplication (the tests' reference
    /// for sums of `n` crossings).
    #[cfg(test)]
    pub(crate) fn times(self, n: i64) -> Winding {
        Winding(self.0.wrapping_mul(n as u64))
    }
}

impl Add for Winding {
    type Output = Winding;
    fn add(self, o: Winding) -> Winding {
        Winding(self.0.wrapping_add(o.0))
    }
}

impl Sub for Winding {
    type Output = Winding;
    fn sub(self, o: Winding) -> Winding {
        Winding(self.0.wrapping_sub(o.0))
    }
}

/// The key of shell `s`: the SplitMix64 finaliser (a bijection of u64
/// that mixes every input bit into every output bit; a five-line mix is
/// all this needs, hence no crate), made odd so that no multiple of a
/// key by a small nonzero winding is 0.
fn shell_key(s: u64) -> u64 {
    let mut z = s.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    (z ^ (z >> 31)) | 1
}

#[cfg(test)]
mod tests {
    use geometry::Aabb;

    use super::*;

    #[test]
    fn spans_must_cover_the_triangles_in_order() {
        let s = |r: Range<u32>| ObjectSpan::closed(r);
        let order = |span| Err(LmmError::ObjectSpanOutOfOrder { span });
        let cover = |covered, triangles| Err(LmmError::ObjectSpansCover { covered, triangles });
        assert_eq!(spans_cover(&[s(0..3), ObjectSpan::open(3..5)], 5), Ok(()));
        assert_eq!(spans_cover(&[], 0), Ok(()));
        assert_eq!(spans_cover(&[s(0..3)], 5), cover(3, 5));
        assert_eq!(spans_cover(&[s(0..3), s(2..5)], 5), order(1));
        assert_eq!(spans_cover(&[s(3..5), s(0..3)], 5), order(0));
        assert_eq!(spans_cover(&[s(0..6)], 5), cover(6, 5));
        #[allow(clippy::reversed_empty_ranges)]
        let backwards = s(3..1);
        assert_eq!(spans_cover(&[s(0..3), backwards], 1), order(1));
    }

    /// Each closed object's shells get their own keys, open triangles 0,
    /// and two objects never share a key even when their shells are
    /// numbered alike within each.
    #[test]
    fn keys_per_shell_of_each_closed_object() {
        let cube = |at: f32| Aabb::new(Vec3::splat(at), Vec3::splat(at + 1.0)).surface_triangles();
        let two: Vec<_> = cube(0.0).into_iter().chain(cube(0.5)).collect();
        let tris: Vec<_> = two
            .iter()
            .copied()
            .chain(cube(3.0))
            .chain(cube(6.0))
            .collect();
        let objects = [
            ObjectSpan::closed(0..24),
            ObjectSpan::open(24..36),
            ObjectSpan::closed(36..48),
        ];
        let keys = ShellKeys::new(&tris, &objects);
        let distinct = |r: Range<usize>| {
            let mut k: Vec<u64> = r.map(|t| keys.0[t]).collect();
            k.sort_unstable();
            k.dedup();
            k
        };
        assert_eq!(distinct(0..12).len(), 1);
        assert_eq!(distinct(12..24).len(), 1);
        assert_eq!(distinct(24..36), [0]);
        assert!((24..36).all(|t| keys.is_open(t)));
        let all = distinct(0..48);
        assert_eq!(all.len(), 4, "three shells and the open object's 0");
        assert!(all.iter().all(|&k| k == 0 || k % 2 == 1));
    }

    /// Crossing a shell in and out again cancels, in twice does not (a
    /// surface wound twice), nor does in through one shell and out
    /// through another; routes compose by addition.
    #[test]
    fn windings_sum_signed_crossings_per_shell() {
        let tris: Vec<_> = [0.0, 3.0]
            .iter()
            .flat_map(|&at| Aabb::new(Vec3::splat(at), Vec3::splat(at + 1.0)).surface_triangles())
            .collect();
        let keys = ShellKeys::new(&tris, &[ObjectSpan::closed(0..24)]);
        let (a_in, a_out) = (keys.crossing(0, Side::Front), keys.crossing(5, Side::Back));
        let (b_in, b_out) = (
            keys.crossing(12, Side::Front),
            keys.crossing(20, Side::Back),
        );
        assert!((a_in + a_out).is_zero());
        assert!((b_in + b_out + a_in + a_out).is_zero());
        assert!(!(a_in + a_in).is_zero());
        assert!(!(a_in + b_out).is_zero());
        assert!(!a_in.is_zero() && !b_out.is_zero());
        assert_eq!((a_in + b_in) - b_in, a_in);
        assert!(keys.crossing(0, Side::Back) == Winding::default() - a_in);
    }
}
