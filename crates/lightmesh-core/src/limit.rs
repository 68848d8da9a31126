//! LMM's continuous limit as a renderer: the soft shadow LMM converges to as
//! the mesh step h goes to zero at a fixed interpolation radius r
//! (`method.md` section 7, `docs/references.md`).
//!
//! Also home of what both reference renderers share: the error type, the
//! jittered strata and the per-point seed.

use accel_grid::Accelerator;
use geometry::{Aabb, Vec3};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg32;

use crate::hard::{blocked_from, Lights};
use crate::{Counters, Lattice, LmmError, ShadePoint, Visibility, MAX_KI};

/// Largest accepted sample count per shaded point (per light for
/// [`crate::AreaLightMc`]). Counts are accumulated in `f32` slots of the
/// caller's output, which are exact integers up to 2^24.
pub const MAX_SAMPLES: u32 = 1 << 24;

/// Invalid parameters of a reference renderer.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ReferenceError {
    #[error("samples per point must be in 1..={MAX_SAMPLES} (got {0})")]
    BadSamples(u32),
    #[error("the area light radius must be finite and >= 0 (got {0})")]
    BadRadius(f32),
    #[error("light {0} has a non-finite position")]
    NonFiniteLight(usize),
    #[error(
        "light {0} is directional: mc-area models spherical lights around point lights \
         (give the light a position, or use another method)"
    )]
    Directional(usize),
    #[error(transparent)]
    Lmm(#[from] LmmError),
}

/// V_i(P) as the limit of LMM with exact local visibility (`ot`): the
/// fraction of the front half-ball {|y - P| < r, n . (y - P) >= 0} that is
/// locally visible from P and sees light i, among the locally visible part.
///
/// Estimated per shaded point by N jittered-stratified samples uniform in
/// the half-ball's volume, seeded from P's bits: the same point gives the
/// same value whatever the thread count or evaluation order.
#[derive(Debug)]
pub struct LmmLimit<'a> {
    accel: &'a dyn Accelerator,
    lights: Lights,
    r: f32,
    strata: Strata<3>,
}

/// Salt of the limit's per-point seed (decorrelates it from the area
/// renderer's samples at the same point).
const LIMIT_SALT: u64 = 0x4c4d_4d2d_6c69_6d69;

impl<'a> LmmLimit<'a> {
    /// The limit for LMM with `cc` light points along X of `bounds` and
    /// radius `ki * h`: r is taken from the same [`Lattice`] LMM builds, so
    /// both use the same f32 radius.
    pub fn new(
        accel: &'a dyn Accelerator,
        lights: impl Into<Lights>,
        bounds: Aabb,
        cc: u32,
        ki: f32,
        samples: u32,
    ) -> Result<Self, ReferenceError> {
        check_cc_ki(cc, ki)?;
        let lights = lights.into();
        check_lights(lights.positions())?;
        let strata = Strata::new(samples)?;
        let r = Lattice::new(bounds, cc, ki)?.r();
        Ok(LmmLimit {
            accel,
            lights,
            r,
            strata,
        })
    }

    /// The half-ball radius r = kI * h.
    pub fn radius(&self) -> f32 {
        self.r
    }

    /// Samples per shaded point.
    pub fn samples(&self) -> u32 {
        self.strata.samples()
    }

    /// Walks the samples of `sp`'s half-ball, calls `on_visible` with each
    /// one locally visible from P, and returns how many there were. Every
    /// caller draws the same samples for the same point, so one light or
    /// all lights at once give the same values.
    fn for_each_visible(
        &self,
        sp: &ShadePoint,
        counters: &mut Counters,
        mut on_visible: impl FnMut(Vec3, &mut Counters),
    ) -> u32 {
        let origin = sp.ray_origin(self.accel.triangles());
        let (t, b) = sp.n.any_orthonormal_pair();
        let mut rng = Pcg32::seed_from_u64(point_seed(sp.p, LIMIT_SALT));
        let mut visible = 0;
        for k in 0..self.strata.samples() {
            let y = ball_point(sp.p, sp.n, t, b, self.r, self.strata.sample(k, &mut rng));
            counters.short_rays += 1;
            if blocked_from(self.accel, origin, y) {
                continue;
            }
            visible += 1;
            on_visible(y, counters);
        }
        counters.sets += 1;
        counters.set_size_sum += u64::from(visible);
        visible
    }
}

impl Visibility for LmmLimit<'_> {
    fn visibility(&self, sp: &ShadePoint, light: usize, counters: &mut Counters) -> f32 {
        let mut lit = 0u32;
        let visible = self.for_each_visible(sp, counters, |y, c| {
            c.shadow_rays += 1;
            lit += u32::from(!self.lights.blocked_from(self.accel, y, light));
        });
        if visible == 0 {
            counters.empty_set_fallbacks += 1;
            // The exact visibility, as LMM's empty-set fallback.
            return self.lights.lit(self.accel, sp, light, counters);
        }
        lit as f32 / visible as f32
    }

    /// One set of samples and local tests for all lights; lights behind the
    /// surface or not reaching it get 0 and no rays.
    fn visibility_all(&self, sp: &ShadePoint, out: &mut [f32], counters: &mut Counters) {
        let n = out.len().min(self.lights.len());
        let (head, tail) = out.split_at_mut(n);
        tail.fill(0.0);
        head.fill(0.0);
        let front = |i: usize| self.lights.shines_on(i, sp);
        if !(0..n).any(front) {
            return;
        }
        // `head` holds lit counts until the division (exact: N <= 2^24).
        let visible = self.for_each_visible(sp, counters, |y, c| {
            for (i, v) in head.iter_mut().enumerate() {
                if front(i) {
                    c.shadow_rays += 1;
                    *v += f32::from(u8::from(!self.lights.blocked_from(self.accel, y, i)));
                }
            }
        });
        if visible == 0 {
            counters.empty_set_fallbacks += 1;
            for (i, v) in head.iter_mut().enumerate() {
                if front(i) {
                    *v = self.lights.lit(self.accel, sp, i, counters);
                }
            }
            return;
        }
        for v in head {
            *v /= visible as f32;
        }
    }

    fn name(&self) -> &'static str {
        "lmm-limit"
    }
}

/// LMM's own bounds on CC and kI (not `LmmParams::validate`, which also
/// checks template settings the limit has no use for).
fn check_cc_ki(cc: u32, ki: f32) -> Result<(), LmmError> {
    if cc == 0 {
        return Err(LmmError::BadCc(cc));
    }
    if !(ki > 0.0 && ki <= MAX_KI) {
        return Err(LmmError::BadKi(ki));
    }
    Ok(())
}

pub(crate) fn check_lights(lights: &[Vec3]) -> Result<(), ReferenceError> {
    match lights.iter().position(|l| !l.is_finite()) {
        Some(i) => Err(ReferenceError::NonFiniteLight(i)),
        None => Ok(()),
    }
}

/// The point of the front half-ball (centre `p`, unit normal `n`, tangents
/// `t`, `b`, radius `r`) for `u` in [0, 1)^3. The map preserves volume:
/// rho^3 is uniform (u[0]), cos theta is uniform (u[1]: Archimedes' map is
/// area-preserving on the hemisphere), and so is phi (u[2]), so equal strata
/// of `u` are equal-volume cells of the half-ball.
fn ball_point(p: Vec3, n: Vec3, t: Vec3, b: Vec3, r: f32, u: [f32; 3]) -> Vec3 {
    let rho = r * u[0].cbrt();
    let cos = u[1];
    let sin = (1.0 - cos * cos).max(0.0).sqrt();
    let (sp, cp) = (std::f32::consts::TAU * u[2]).sin_cos();
    p + rho * (cos * n + sin * (cp * t + sp * b))
}

/// Jittered stratification of [0, 1)^D for any sample count N: the N
/// samples are split into successive grids, each of d_0 x ... x d_{D-1}
/// cells as close to a cube as integers allow (the last axis gets the
/// largest count), one jittered sample per cell. The first grid takes as
/// many samples as fit, the next as many of the rest, and so on (1024 in 3D
/// is 10 x 10 x 10, then 2 x 3 x 4), so no sample is left unstratified.
///
/// Every sample has the same weight 1/N: each grid tiles the domain, so the
/// sum over one grid has the domain's mean as its expectation, and the sum
/// over all grids stays unbiased. What one grid leaves of n samples is
/// below n^(2/3) (sqrt(n) in 2D), so a few grids cover any N up to
/// [`MAX_SAMPLES`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Strata<const D: usize> {
    grids: [Grid<D>; MAX_GRIDS],
    used: usize,
    n: u32,
}

/// One grid of [`Strata`]: `dims` cells per axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Grid<const D: usize> {
    dims: [u32; D],
    cells: u32,
}

/// Enough grids for N <= 2^24 (about 9 in 3D, 6 in 2D). The last slot is
/// never reached; if it were, its samples would be uniform (one 1 x 1 cell
/// sampled repeatedly), still unbiased.
const MAX_GRIDS: usize = 16;

/// Just below 1: keeps a jittered coordinate in [0, 1) after rounding.
const BELOW_ONE: f32 = 1.0 - f32::EPSILON / 2.0;

impl<const D: usize> Strata<D> {
    pub(crate) fn new(n: u32) -> Result<Self, ReferenceError> {
        if n == 0 || n > MAX_SAMPLES {
            return Err(ReferenceError::BadSamples(n));
        }
        let empty = Grid {
            dims: [1; D],
            cells: 0,
        };
        let mut grids = [empty; MAX_GRIDS];
        let mut used = 0;
        let mut left = n;
        while left > 0 {
            let grid = if used + 1 == MAX_GRIDS {
                Grid {
                    dims: [1; D],
                    cells: left,
                }
            } else {
                Grid::largest_within(left)
            };
            left -= grid.cells;
            grids[used] = grid;
            used += 1;
        }
        Ok(Strata { grids, used, n })
    }

    pub(crate) fn samples(&self) -> u32 {
        self.n
    }

    /// Sample `k` (0 <= k < N): grid after grid, cells in x-fastest order.
    #[inline]
    pub(crate) fn sample(&self, k: u32, rng: &mut impl Rng) -> [f32; D] {
        let mut k = k;
        let mut grid = &self.grids[0];
        for g in &self.grids[..self.used] {
            grid = g;
            if k < g.cells {
                break;
            }
            k -= g.cells;
        }
        let mut rest = k;
        let mut u = [0.0f32; D];
        for (x, &d) in u.iter_mut().zip(&grid.dims) {
            let cell = rest % d;
            rest /= d;
            *x = ((cell as f32 + rng.gen::<f32>()) / d as f32).min(BELOW_ONE);
        }
        u
    }
}

impl<const D: usize> Grid<D> {
    /// The near-cubic grid with the most cells, at most `n` (n >= 1).
    fn largest_within(n: u32) -> Self {
        let mut dims = [1u32; D];
        let mut left = n;
        for (k, d) in dims.iter_mut().enumerate() {
            *d = int_root(left, (D - k) as u32);
            left /= *d;
        }
        Grid {
            dims,
            cells: dims.iter().product(),
        }
    }
}

/// The largest d with d^k <= x (x >= 1, k >= 1).
fn int_root(x: u32, k: u32) -> u32 {
    let fits = |d: u32| {
        u64::from(d)
            .checked_pow(k)
            .is_some_and(|p| p <= u64::from(x))
    };
    let mut d = (f64::from(x).powf(1.0 / f64::from(k)).round() as u32).max(1);
    while !fits(d) {
        d -= 1;
    }
    while d.checked_add(1).is_some_and(fits) {
        d += 1;
    }
    d
}

/// A seed from the bits of a shaded point (and a salt naming the use), so
/// that a point's samples depend on nothing but the point (splitmix64's
/// finaliser over the coordinates).
pub(crate) fn point_seed(p: Vec3, salt: u64) -> u64 {
    let mix = |mut z: u64| {
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    };
    let mut h = mix(salt);
    for c in p.to_array() {
        h = mix(h ^ u64::from(c.to_bits()).wrapping_add(0x9e37_79b9_7f4a_7c15));
    }
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Sample `k`'s grid and the flat index of its cell there.
    fn cell_of<const D: usize>(s: &Strata<D>, k: u32, u: [f32; D]) -> (usize, u32) {
        let mut k = k;
        for (i, g) in s.grids[..s.used].iter().enumerate() {
            if k < g.cells {
                let mut flat = 0;
                for a in (0..D).rev() {
                    flat = flat * g.dims[a] + (u[a] * g.dims[a] as f32) as u32;
                }
                return (i, flat);
            }
            k -= g.cells;
        }
        unreachable!("sample index beyond the grids")
    }

    fn check_tiling<const D: usize>(n: u32) {
        let s = Strata::<D>::new(n).expect("valid count");
        assert_eq!(s.grids[..s.used].iter().map(|g| g.cells).sum::<u32>(), n);
        for g in &s.grids[..s.used] {
            assert_eq!(g.dims.iter().product::<u32>(), g.cells, "n {n}: {g:?}");
        }
        let mut hits: Vec<Vec<u32>> = s.grids[..s.used]
            .iter()
            .map(|g| vec![0; g.cells as usize])
            .collect();
        let mut rng = Pcg32::seed_from_u64(u64::from(n));
        for k in 0..n {
            let u = s.sample(k, &mut rng);
            assert!(u.iter().all(|x| (0.0..1.0).contains(x)), "{u:?}");
            let (g, cell) = cell_of(&s, k, u);
            hits[g][cell as usize] += 1;
        }
        assert!(
            hits.iter().flatten().all(|&h| h == 1),
            "n {n}: a cell missed or hit twice"
        );
    }

    #[test]
    fn every_grid_of_the_strata_is_sampled_once_per_cell() {
        for n in [
            1u32, 2, 3, 7, 8, 10, 27, 63, 64, 100, 256, 1000, 1021, 1024, 4097,
        ] {
            check_tiling::<2>(n);
            check_tiling::<3>(n);
        }
    }

    #[test]
    fn a_few_grids_cover_every_count() {
        let worst = |n| {
            (
                Strata::<3>::new(n).expect("valid").used,
                Strata::<2>::new(n).expect("valid").used,
            )
        };
        let mut most = (0, 0);
        for n in (1..20_000).chain([MAX_SAMPLES - 1, MAX_SAMPLES]) {
            let (a, b) = worst(n);
            most = (most.0.max(a), most.1.max(b));
        }
        assert!(most.0 < MAX_GRIDS && most.1 < MAX_GRIDS, "{most:?}");
        let s = Strata::<3>::new(1024).expect("valid");
        assert_eq!(
            s.grids[..s.used].iter().map(|g| g.dims).collect::<Vec<_>>(),
            [[10, 10, 10], [2, 3, 4]]
        );
    }

    #[test]
    fn square_counts_give_a_square_grid() {
        for m in [1u32, 2, 5, 16, 64] {
            let s = Strata::<2>::new(m * m).expect("valid count");
            assert_eq!((s.used, s.grids[0].dims), (1, [m, m]));
        }
        let s = Strata::<2>::new(10).expect("valid");
        assert_eq!(
            s.grids[..s.used].iter().map(|g| g.dims).collect::<Vec<_>>(),
            [[3, 3], [1, 1]]
        );
    }

    #[test]
    fn bad_sample_counts_are_rejected() {
        assert_eq!(Strata::<3>::new(0), Err(ReferenceError::BadSamples(0)));
        let big = MAX_SAMPLES + 1;
        assert_eq!(Strata::<2>::new(big), Err(ReferenceError::BadSamples(big)));
    }

    #[test]
    fn int_root_is_the_floor_of_the_root() {
        for x in 1u32..5000 {
            for k in 1..4 {
                let d = int_root(x, k);
                assert!(d.pow(k) <= x && (d + 1).pow(k) > x, "x {x} k {k}: {d}");
            }
        }
        assert_eq!(int_root(u32::MAX, 1), u32::MAX);
    }

    #[test]
    fn ball_points_fill_the_front_half_ball_uniformly() {
        let (p, n, r) = (Vec3::new(1.0, 2.0, 3.0), Vec3::new(0.0, 0.6, 0.8), 0.5);
        let (t, b) = n.any_orthonormal_pair();
        let s = Strata::<3>::new(4096).expect("valid count");
        let mut rng = Pcg32::seed_from_u64(1);
        // Volume fractions of independent regions: the inner ball of half
        // the radius (1/8), the slab below height r/2 (11/16), one side of a
        // plane through the axis (1/2).
        let (mut inner, mut low, mut side) = (0.0, 0.0, 0.0);
        for k in 0..s.n {
            let d = ball_point(p, n, t, b, r, s.sample(k, &mut rng)) - p;
            assert!(d.length() <= r * (1.0 + 1e-6) && d.dot(n) >= -1e-6);
            inner += f64::from(u8::from(d.length() < 0.5 * r));
            low += f64::from(u8::from(d.dot(n) < 0.5 * r));
            side += f64::from(u8::from(d.dot(t + b) > 0.0));
        }
        let m = f64::from(s.n);
        for (got, want) in [(inner / m, 0.125), (low / m, 11.0 / 16.0), (side / m, 0.5)] {
            assert!((got - want).abs() < 0.02, "{got} vs {want}");
        }
    }

    #[test]
    fn seeds_depend_on_every_coordinate_bit() {
        let p = Vec3::new(0.25, -1.5, 3.0);
        let s = point_seed(p, 1);
        assert_eq!(s, point_seed(p, 1));
        assert_ne!(s, point_seed(p, 2));
        for k in 0..3 {
            let mut a = p.to_array();
            a[k] = f32::from_bits(a[k].to_bits() ^ 1);
            assert_ne!(s, point_seed(Vec3::from_array(a), 1), "axis {k}");
        }
    }
}
