//! The template itself: generation, lookup and snapping.

use crate::params::Params;

/// Where one subgrid point's offsets live in [`Template`]'s flat array.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Entry {
    pub(crate) start: u32,
    pub(crate) len: u32,
    pub(crate) boundary_len: u32,
}

/// Interpolation-sphere templates for one (ns, kI).
///
/// Subgrid point `(a, b, c)`, each in `0..ns`, is the point
/// `LM0 + (a, b, c) * h / ns` of the cell whose lower corner is the light
/// point `LM0`. Its set is the offsets `(di, dj, dk)` of the light points
/// `LM0 + (di, dj, dk) * h` strictly inside the sphere of radius `kI * h`
/// around it, boundary points first, then interior points, each group in
/// `(dk, dj, di)` lexicographic order (di varies fastest). A point of the set
/// is on the boundary when at least one of its 6 axis neighbours is not in
/// the set.
///
/// All sets are stored back to back in one flat offset array so that the
/// renderer's hot loop walks contiguous memory.
#[derive(Debug, Clone, PartialEq)]
pub struct Template {
    pub(crate) params: Params,
    pub(crate) entries: Vec<Entry>,
    pub(crate) offsets: Vec<[i8; 3]>,
}

/// The set of one subgrid point: boundary offsets first, then interior.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SubgridSet<'a> {
    offsets: &'a [[i8; 3]],
    boundary_len: usize,
}

impl<'a> SubgridSet<'a> {
    /// Every offset of the set, boundary first.
    pub fn all(&self) -> &'a [[i8; 3]] {
        self.offsets
    }

    /// The boundary offsets (outer layer of the set).
    pub fn boundary(&self) -> &'a [[i8; 3]] {
        &self.offsets[..self.boundary_len]
    }

    /// The interior offsets: all 6 axis neighbours are in the set.
    pub fn interior(&self) -> &'a [[i8; 3]] {
        &self.offsets[self.boundary_len..]
    }

    pub fn len(&self) -> usize {
        self.offsets.len()
    }

    pub fn is_empty(&self) -> bool {
        self.offsets.is_empty()
    }
}

/// A point snapped to its nearest subgrid point.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Snap {
    /// Light-mesh index of the lower corner `LM0` of the cell that holds the
    /// subgrid point; offsets are relative to it.
    pub base: [i64; 3],
    /// Subgrid coordinates `(a, b, c)` of the point within that cell, each in
    /// `0..ns`.
    pub sub: [u32; 3],
}

impl Template {
    /// Builds the templates for `params`.
    pub fn generate(params: Params) -> Self {
        let _span =
            tracing::debug_span!("generate_template", ns = params.ns(), ki = params.ki()).entered();
        let ns = params.ns();
        let mut entries = Vec::with_capacity(params.subgrid_points());
        let mut offsets = Vec::new();
        for c in 0..ns {
            for b in 0..ns {
                for a in 0..ns {
                    let start = offsets.len();
                    let boundary_len = push_set(&params, [a, b, c], &mut offsets);
                    entries.push(Entry {
                        start: to_u32(start),
                        len: to_u32(offsets.len() - start),
                        boundary_len: to_u32(boundary_len),
                    });
                }
            }
        }
        tracing::debug!(offsets = offsets.len(), "template generated");
        Self {
            params,
            entries,
            offsets,
        }
    }

    pub fn params(&self) -> Params {
        self.params
    }

    pub fn ns(&self) -> u32 {
        self.params.ns()
    }

    pub fn ki(&self) -> f32 {
        self.params.ki()
    }

    /// Total number of offsets over all subgrid points.
    pub fn total_offsets(&self) -> usize {
        self.offsets.len()
    }

    /// Every set's offsets, concatenated in subgrid-point order.
    pub fn offsets(&self) -> &[[i8; 3]] {
        &self.offsets
    }

    /// Largest set size over all subgrid points (for sizing scratch buffers).
    pub fn max_set_len(&self) -> usize {
        self.entries
            .iter()
            .map(|e| e.len as usize)
            .max()
            .unwrap_or(0)
    }

    /// The set of subgrid point `(a, b, c)`, or `None` unless all three are
    /// below `ns`.
    pub fn set_for(&self, a: u32, b: u32, c: u32) -> Option<SubgridSet<'_>> {
        let ns = self.ns();
        if a >= ns || b >= ns || c >= ns {
            return None;
        }
        let index = ((c * ns + b) * ns + a) as usize;
        let e = self.entries.get(index)?;
        let start = e.start as usize;
        Some(SubgridSet {
            offsets: &self.offsets[start..start + e.len as usize],
            boundary_len: e.boundary_len as usize,
        })
    }

    /// Snaps a point given in light-mesh index units (`(P - origin) / h`, so
    /// light point `(i, j, k)` is at `(i, j, k)`) to its nearest subgrid
    /// point, rounding halves up on each axis. `None` for a non-finite point
    /// or one too far out for `i64` indices.
    ///
    /// The nearest subgrid point may lie on the far face of P's cell; it then
    /// belongs to the next cell with subgrid coordinate 0, which is why the
    /// snapped `base` can be one more than `floor(p)`.
    pub fn snap(&self, p: [f64; 3]) -> Option<Snap> {
        let ns = i64::from(self.ns());
        let mut base = [0i64; 3];
        let mut sub = [0u32; 3];
        // A power-of-two ns (the default 16) splits by shift and mask,
        // which are floor division and remainder for negative g too: an
        // integer division per axis takes some 40 cycles, a fifth of a
        // whole interpolation set's time.
        let shift = self
            .ns()
            .is_power_of_two()
            .then(|| self.ns().trailing_zeros());
        for axis in 0..3 {
            let g = floor_i64(p[axis] * ns as f64 + 0.5)?;
            (base[axis], sub[axis]) = match shift {
                Some(k) => (g >> k, (g & (ns - 1)) as u32),
                None => (g.div_euclid(ns), g.rem_euclid(ns) as u32),
            };
        }
        Some(Snap { base, sub })
    }

    /// The set of a snapped point.
    pub fn set_at(&self, snap: &Snap) -> Option<SubgridSet<'_>> {
        self.set_for(snap.sub[0], snap.sub[1], snap.sub[2])
    }
}

/// `floor(v)` as an integer, `None` for NaN and beyond +-9e18 (i64 covers
/// |v| < 2^63, far beyond any mesh). No libm call: baseline x86-64 has no
/// rounding instruction, and this runs per axis per shaded point. The cast
/// truncates towards zero, so a negative fraction takes one off; exact,
/// since beyond 2^52 every f64 is an integer and there `t as f64 == v`.
#[inline]
fn floor_i64(v: f64) -> Option<i64> {
    // One compare, false for NaN too.
    let in_range = v.abs() < 9.0e18;
    if !in_range {
        return None;
    }
    let t = v as i64;
    Some(t - i64::from((t as f64) > v))
}

/// Lossless: `Params` bounds the total offset count by
/// [`crate::MAX_CANDIDATES`] (2^28).
fn to_u32(n: usize) -> u32 {
    n as u32
}

/// Appends the set of subgrid point `sub`, boundary first, and returns the
/// boundary length.
fn push_set(params: &Params, sub: [u32; 3], out: &mut Vec<[i8; 3]>) -> usize {
    let ns = i64::from(params.ns());
    let sub = sub.map(i64::from);
    let radius = params.radius();
    let inside = |d: [i64; 3]| {
        let s: i64 = (0..3).map(|i| (d[i] * ns - sub[i]).pow(2)).sum();
        radius.contains(s.unsigned_abs())
    };
    let (lo, hi) = params.offset_bounds();
    let mut interior = Vec::new();
    let boundary_start = out.len();
    for dk in lo..=hi {
        for dj in lo..=hi {
            for di in lo..=hi {
                let d = [di, dj, dk].map(i64::from);
                if !inside(d) {
                    continue;
                }
                let on_boundary = (0..3).any(|axis| {
                    [-1, 1].iter().any(|step| {
                        let mut n = d;
                        n[axis] += step;
                        !inside(n)
                    })
                });
                if on_boundary {
                    out.push([di, dj, dk]);
                } else {
                    interior.push([di, dj, dk]);
                }
            }
        }
    }
    let boundary_len = out.len() - boundary_start;
    out.extend_from_slice(&interior);
    boundary_len
}

#[cfg(test)]
#[allow(clippy::unwrap_used)] // Tests may unwrap: a panic is a failure.
mod tests {
    use std::collections::HashSet;

    use super::*;
    use crate::{DEFAULT_KI, DEFAULT_NS};

    /// Brute force in f64 over a cube wider than any template. For dyadic
    /// ns every quantity is exact in f64; for other ns, points within 1e-9
    /// of the sphere are skipped (rounding could flip them).
    fn brute_force_members(ns: u32, ki: f32, sub: [u32; 3]) -> Option<HashSet<[i32; 3]>> {
        let centre = sub.map(|s| f64::from(s) / f64::from(ns));
        let r2 = f64::from(ki) * f64::from(ki);
        let reach = ki.ceil() as i32 + 3;
        let mut set = HashSet::new();
        for dk in -reach..=reach {
            for dj in -reach..=reach {
                for di in -reach..=reach {
                    let d = [di, dj, dk];
                    let d2: f64 = (0..3).map(|i| (f64::from(d[i]) - centre[i]).powi(2)).sum();
                    if !ns.is_power_of_two() && (d2 - r2).abs() < 1e-9 {
                        return None;
                    }
                    if d2 < r2 {
                        set.insert(d);
                    }
                }
            }
        }
        Some(set)
    }

    fn brute_force_boundary(members: &HashSet<[i32; 3]>) -> HashSet<[i32; 3]> {
        let neighbours = [
            [1, 0, 0],
            [-1, 0, 0],
            [0, 1, 0],
            [0, -1, 0],
            [0, 0, 1],
            [0, 0, -1],
        ];
        members
            .iter()
            .filter(|p| {
                neighbours
                    .iter()
                    .any(|n| !members.contains(&[p[0] + n[0], p[1] + n[1], p[2] + n[2]]))
            })
            .copied()
            .collect()
    }

    fn widen(v: &[[i8; 3]]) -> Vec<[i32; 3]> {
        v.iter().map(|o| o.map(i32::from)).collect()
    }

    fn is_sorted_dk_dj_di(v: &[[i32; 3]]) -> bool {
        v.windows(2)
            .all(|w| [w[0][2], w[0][1], w[0][0]] < [w[1][2], w[1][1], w[1][0]])
    }

    fn check_against_brute_force(ns: u32, ki: f32) {
        let t = Template::generate(Params::new(ns, ki).unwrap());
        let mut checked = 0;
        for c in 0..ns {
            for b in 0..ns {
                for a in 0..ns {
                    let Some(expected) = brute_force_members(ns, ki, [a, b, c]) else {
                        continue;
                    };
                    let set = t.set_for(a, b, c).unwrap();
                    let all = widen(set.all());
                    let got: HashSet<_> = all.iter().copied().collect();
                    assert_eq!(got.len(), all.len(), "duplicates ns={ns} ki={ki}");
                    assert_eq!(got, expected, "members ns={ns} ki={ki} sub={a},{b},{c}");
                    let boundary = widen(set.boundary());
                    let interior = widen(set.interior());
                    assert_eq!(
                        boundary.iter().copied().collect::<HashSet<_>>(),
                        brute_force_boundary(&expected),
                        "boundary ns={ns} ki={ki} sub={a},{b},{c}"
                    );
                    assert!(is_sorted_dk_dj_di(&boundary) && is_sorted_dk_dj_di(&interior));
                    checked += 1;
                }
            }
        }
        assert!(checked > 0);
    }

    #[test]
    fn every_default_template_equals_brute_force_membership_and_boundary() {
        for ns in DEFAULT_NS {
            for ki in DEFAULT_KI {
                check_against_brute_force(ns, ki);
            }
        }
    }

    #[test]
    fn non_dyadic_ns_and_extreme_ki_equal_brute_force() {
        for (ns, ki) in [
            (3, 2.5),
            (5, 1.7),
            (7, 1.0),
            (1, 16.0),
            (64, 0.4),
            (2, 0.01),
        ] {
            check_against_brute_force(ns, ki);
        }
    }

    #[test]
    fn sphere_is_strict_at_exact_ties() {
        // ns = 1, kI = 2: the set is the lattice points with |d|² < 4; the
        // six points at distance exactly 2 are outside.
        let t = Template::generate(Params::new(1, 2.0).unwrap());
        let set = t.set_for(0, 0, 0).unwrap();
        let expected = brute_force_members(1, 2.0, [0, 0, 0]).unwrap();
        assert_eq!(set.len(), expected.len());
        // |d|² in {0, 1, 2, 3}: 1 + 6 + 12 + 8 = 27 points.
        assert_eq!(set.len(), 27);
        assert!(!set.all().contains(&[2, 0, 0]));
        // Only the centre has all six neighbours inside.
        assert_eq!(set.interior(), &[[0, 0, 0]]);
    }

    #[test]
    fn offsets_stay_within_documented_bounds() {
        for (ns, ki) in [(2, 16.0), (64, 1.1), (16, 3.0), (3, 2.5)] {
            let p = Params::new(ns, ki).unwrap();
            let (lo, hi) = p.offset_bounds();
            let t = Template::generate(p);
            assert!(t.offsets.iter().flatten().all(|&d| (lo..=hi).contains(&d)));
        }
    }

    /// Every candidate of a snapped point lies within kI + sqrt(3) / (2 ns)
    /// of the point before the snap (in mesh steps), the reach the
    /// renderer's occluder proof grows objects by (`LmmParams::snap_bound`);
    /// and some lie beyond kI, so that term is needed.
    #[test]
    fn candidates_lie_within_ki_plus_the_snap_of_the_unsnapped_point() {
        for (ns, ki) in [(1, 2.0f32), (2, 1.1), (3, 2.5), (16, 2.0)] {
            let t = Template::generate(Params::new(ns, ki).unwrap());
            let bound = f64::from(ki) + 0.5 * 3f64.sqrt() / f64::from(ns);
            let (mut farthest, mut beyond) = (0.0f64, 0);
            for k in 0..3000u32 {
                // A low-discrepancy walk through a few cells, signs included.
                let u = |a: f64| (f64::from(k) * a).fract() * 6.0 - 3.0;
                let p = [u(0.618_034), u(0.754_878), u(0.569_840)];
                let s = t.snap(p).unwrap();
                for d in t.set_at(&s).unwrap().all() {
                    let dist = (0..3)
                        .map(|i| (s.base[i] as f64 + f64::from(d[i]) - p[i]).powi(2))
                        .sum::<f64>()
                        .sqrt();
                    farthest = farthest.max(dist);
                    beyond += usize::from(dist >= f64::from(ki));
                }
            }
            assert!(
                farthest < bound + 1e-9,
                "ns {ns} kI {ki}: {farthest} > {bound}"
            );
            assert!(beyond > 0, "ns {ns} kI {ki}: no candidate beyond kI");
        }
    }

    #[test]
    fn set_for_rejects_out_of_range_subgrid_points() {
        let t = Template::generate(Params::new(4, 2.0).unwrap());
        assert!(t.set_for(3, 3, 3).is_some());
        assert!(t.set_for(4, 0, 0).is_none());
        assert!(t.set_for(0, 0, 4).is_none());
    }

    /// `floor_i64` against `f64::floor`: fractions, their ulp neighbours,
    /// integers and powers of two of both signs; NaN and out-of-range values
    /// have none.
    #[test]
    fn floor_i64_is_floor() {
        let mut vals = vec![
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.0,
            -1.0,
            2.0f64.powi(52) + 1.0,
            -8.9e18,
        ];
        for k in -2000..2000 {
            let v = k as f64 / 7.0;
            vals.extend([
                v,
                v.next_up(),
                v.next_down(),
                k as f64,
                (k as f64).next_down(),
            ]);
        }
        for e in 0..62 {
            let v = 2.0f64.powi(e);
            vals.extend([
                v,
                -v,
                v.next_down(),
                -v.next_down(),
                v.next_up(),
                -v.next_up(),
            ]);
        }
        for v in vals {
            assert_eq!(floor_i64(v), Some(v.floor() as i64), "{v:e}");
        }
        for v in [f64::NAN, f64::INFINITY, -f64::INFINITY, 9.0e18, -1e30] {
            assert_eq!(floor_i64(v), None, "{v:e}");
        }
    }

    /// The shift-and-mask split of a power-of-two ns and the division of
    /// any other agree with Euclidean division, below zero too.
    #[test]
    fn snap_splits_like_euclidean_division_for_every_ns() {
        for ns in 1..=16u32 {
            let t = Template::generate(Params::new(ns, 1.1).unwrap());
            let n = i64::from(ns);
            for k in -200..200 {
                let v = k as f64 * 0.37 - 0.11;
                let s = t.snap([v, -v, 0.5 * v]).unwrap();
                for (axis, c) in [v, -v, 0.5 * v].into_iter().enumerate() {
                    let g = (c * f64::from(ns) + 0.5).floor() as i64;
                    assert_eq!(s.base[axis], g.div_euclid(n), "ns {ns} at {c}");
                    assert_eq!(i64::from(s.sub[axis]), g.rem_euclid(n), "ns {ns} at {c}");
                }
            }
        }
    }

    /// The snapped point is the nearest subgrid point: compare with a search
    /// over the two subgrid coordinates around p on each axis, the upper one
    /// listed first so that `min_by` (which keeps the first of equals)
    /// resolves a tie upwards as documented.
    #[test]
    fn snap_finds_the_nearest_subgrid_point() {
        let t = Template::generate(Params::new(4, 1.1).unwrap());
        let ns = 4.0;
        let samples = [
            [0.0, 0.0, 0.0],
            [0.99, 0.01, 0.5],
            [-0.1, -3.9, 7.126],
            [12.374, 5.626, -0.124],
            [0.875, 0.874, 2.0],
        ];
        for p in samples {
            let s = t.snap(p).unwrap();
            for axis in 0..3 {
                let snapped = s.base[axis] as f64 + f64::from(s.sub[axis]) / ns;
                let g = (p[axis] * ns).floor();
                let best = [(g + 1.0) / ns, g / ns]
                    .into_iter()
                    .min_by(|x, y| (x - p[axis]).abs().total_cmp(&(y - p[axis]).abs()))
                    .unwrap();
                assert!(
                    (snapped - best).abs() < 1e-12,
                    "p={p:?} axis {axis}: {snapped} vs {best}"
                );
                assert!(s.sub[axis] < 4);
            }
            assert!(t.set_at(&s).is_some());
        }
        assert!(t.snap([f64::NAN, 0.0, 0.0]).is_none());
        assert!(t.snap([1e30, 0.0, 0.0]).is_none());
    }
}
