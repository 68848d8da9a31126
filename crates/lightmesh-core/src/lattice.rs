use geometry::{Aabb, Vec3};

use crate::LmmError;

/// Lattice indices (i, j, k) of a light point.
pub type LatticeIndex = [u32; 3];

/// A scene extent along X below this fraction of the largest extent counts
/// as zero, and h is taken from the largest extent instead (a scene that is a
/// wall in the YZ plane would otherwise get an absurdly fine mesh).
const FLAT_X: f32 = 1e-4;

/// Fractions of h by which the lattice is shifted off the padded box
/// corner, per axis: e - 2, e/pi - 1/2, pi/4. Scenes often have faces at round
/// coordinates, such as a floor at the box's lower face; irrational shifts
/// keep light points off them, where a point's shadow ray would be decided
/// by rounding (its own face shadowing it). They differ by axis because one
/// shift for all three cancels along every plane whose normal sums to zero:
/// a 45 degree ramp x - y = 0 held a whole plane of light points and came
/// out striped (found by a review). They are transcendental because
/// algebraic ones recur in geometry: sqrt(2) - 1 on X put layers of light
/// points on the child park's 45 degree features (surface fallbacks 122 ->
/// 4382). No a sx + b sy + c sz over integers |a|, |b|, |c| <= 8, not all
/// 0, lies within 6.7e-4 of an integer (tested), so no plane of small
/// integer normal through round coordinates comes within 6.7e-4 h / |n| of
/// a light point. Of the triples of such constants with that margin, this
/// one met the fewest faces over the shipped scenes (`docs/lmm.md`).
const SHIFT: [f32; 3] = {
    use std::f32::consts::{E, FRAC_PI_4, PI};
    [E - 2.0, E / PI - 0.5, FRAC_PI_4]
};

/// The step must stay this many ulps of the largest coordinate, or light
/// points would collapse onto the same f32 positions.
const MIN_STEP_ULPS: f32 = 64.0;

/// Largest light-point count per axis: keeps `i as f32` exact and every
/// index product inside u64.
const AXIS_BITS: u32 = 21;
const MAX_AXIS_POINTS: u64 = 1 << AXIS_BITS;

/// The block of `1 << shift` light points a side that holds `idx`, as one
/// key: the block's coordinates packed [`AXIS_BITS`] bits each (every axis
/// of a lattice fits them). Bit `AXIS_BITS * k` is the parity of the
/// block's coordinate `k`.
pub(crate) fn block_key(idx: LatticeIndex, shift: u32) -> u64 {
    let [x, y, z] = idx.map(|v| u64::from(v >> shift));
    x | y << AXIS_BITS | z << (2 * AXIS_BITS)
}

/// The parities of the three coordinates of a [`block_key`]'s block, as a
/// number below 8: neighbouring blocks differ in it.
pub(crate) fn block_parity(key: u64) -> usize {
    (key & 1 | (key >> AXIS_BITS & 1) << 1 | (key >> (2 * AXIS_BITS) & 1) << 2) as usize
}

/// The uniform lattice of light points and the interpolation radius.
///
/// The lattice covers the scene box padded by `(ceil(kI) + 1) h` (r
/// rounded up to whole steps, plus one step) plus the shift on every side,
/// so the whole interpolation sphere of every point of the scene box lies
/// inside it, with at least one spare layer, and so does the reach of every
/// template placed at such a point (see `docs/templates.md`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lattice {
    origin: Vec3,
    h: f32,
    r: f32,
    dims: [u32; 3],
}

impl Lattice {
    /// The length the CC light points divide, h = span / CC: the box's x
    /// extent; the largest extent when the box is flat in x (a wall in the
    /// YZ plane, where x would give h = 0); 1 for a box with no extent.
    pub fn cc_span(bounds: Aabb) -> f32 {
        let ext = bounds.extent();
        let largest = ext.max_element();
        if ext.x > FLAT_X * largest {
            ext.x
        } else if largest > 0.0 {
            largest
        } else {
            1.0
        }
    }

    /// The lattice for `bounds` (the scene's box) with `cc` points along X
    /// and radius `ki * h`. An empty box is treated as the single point at
    /// the origin; a box with no extent at all gets h = 1 / cc.
    pub fn new(bounds: Aabb, cc: u32, ki: f32) -> Result<Self, LmmError> {
        let bounds = if bounds.is_empty() {
            Aabb::new(Vec3::ZERO, Vec3::ZERO)
        } else {
            bounds
        };
        if !(bounds.min.is_finite() && bounds.max.is_finite()) {
            return Err(LmmError::NonFiniteBounds {
                min: bounds.min.to_array(),
                max: bounds.max.to_array(),
            });
        }
        let ext = bounds.extent();
        let h = Self::cc_span(bounds) / cc.max(1) as f32;
        let magnitude = bounds.min.abs().max(bounds.max.abs()).max_element();
        if !h.is_normal() || h <= MIN_STEP_ULPS * f32::EPSILON * magnitude {
            return Err(LmmError::StepTooSmall { h, magnitude });
        }
        let r = ki * h;
        // Whole steps beyond r, so that the shift off the box's faces is
        // SHIFT for every kI: with r itself, kI = 1.618034 put a layer of
        // light points exactly on the box's lower faces (a floor).
        let pad = Vec3::from(SHIFT.map(|s| (ki.ceil() + 1.0 + s) * h));
        let mut dims64 = [0u64; 3];
        for (k, d) in dims64.iter_mut().enumerate() {
            let span = (f64::from(ext[k]) + 2.0 * f64::from(pad[k])) / f64::from(h);
            *d = span.ceil() as u64 + 1;
        }
        let chunks: u64 = dims64
            .iter()
            .map(|&d| d.div_ceil(u64::from(crate::mesh::CHUNK_POINTS)))
            .product();
        if dims64.iter().any(|&d| d > MAX_AXIS_POINTS) || chunks > crate::mesh::MAX_CHUNKS {
            return Err(LmmError::LatticeTooLarge { dims: dims64 });
        }
        Ok(Lattice {
            origin: bounds.min - pad,
            h,
            r,
            dims: dims64.map(|d| d as u32),
        })
    }

    /// The mesh step.
    pub fn h(&self) -> f32 {
        self.h
    }

    /// The interpolation radius r = kI * h.
    pub fn r(&self) -> f32 {
        self.r
    }

    /// Position of light point (0, 0, 0).
    pub fn origin(&self) -> Vec3 {
        self.origin
    }

    /// Light points per axis.
    pub fn dims(&self) -> [u32; 3] {
        self.dims
    }

    pub fn points_total(&self) -> u64 {
        self.dims.iter().map(|&d| u64::from(d)).product()
    }

    /// Position of a light point. Every use of a light point's position
    /// goes through here, so it is the same f32 value everywhere.
    #[inline]
    pub fn point(&self, idx: LatticeIndex) -> Vec3 {
        self.origin + self.h * Vec3::new(idx[0] as f32, idx[1] as f32, idx[2] as f32)
    }

    /// Linear index in x-fastest order (for reports and snapshots).
    pub fn linear(&self, idx: LatticeIndex) -> u64 {
        let [nx, ny, _] = self.dims.map(u64::from);
        u64::from(idx[0]) + nx * (u64::from(idx[1]) + ny * u64::from(idx[2]))
    }

    /// Replaces `out` with the indices of the light points strictly inside
    /// the sphere of radius r around `p`, in lattice order.
    ///
    /// This is the paper's triple loop over the cube around the sphere,
    /// used with templates off; templates replace exactly this function.
    pub(crate) fn sphere_candidates(&self, p: Vec3, out: &mut Vec<LatticeIndex>) {
        out.clear();
        let r2 = self.r * self.r;
        // floor/ceil: the index box only has to contain the sphere; the
        // distance test decides.
        let lo = self.axis_range(p - Vec3::splat(self.r), floor_i64);
        let hi = self.axis_range(p + Vec3::splat(self.r), ceil_i64);
        // A row is skipped only when it is clearly outside; the margin
        // absorbs the different rounding of the full distance below.
        let skip = r2 * (1.0 + 1e-4);
        for k in lo[2]..=hi[2] {
            for j in lo[1]..=hi[1] {
                let d = self.point([lo[0], j, k]) - p;
                let dyz = d.y * d.y + d.z * d.z;
                if dyz >= skip {
                    continue;
                }
                // The row's chord, widened by one step on each side.
                let half = (r2 - dyz).max(0.0).sqrt();
                let t0 = (p.x - half - self.origin.x) / self.h;
                let t1 = (p.x + half - self.origin.x) / self.h;
                let i0 = (floor_i64(t0) - 1).clamp(i64::from(lo[0]), i64::from(hi[0])) as u32;
                let i1 = (ceil_i64(t1) + 1).clamp(i64::from(lo[0]), i64::from(hi[0])) as u32;
                for i in i0..=i1 {
                    let idx = [i, j, k];
                    if (self.point(idx) - p).length_squared() < r2 {
                        out.push(idx);
                    }
                }
            }
        }
    }

    /// Lattice coordinates of `q`, rounded by `round` and clamped to the
    /// lattice (NaN lands on 0 and is then rejected by the distance test).
    fn axis_range(&self, q: Vec3, round: fn(f32) -> i64) -> [u32; 3] {
        let t = (q - self.origin) / self.h;
        [0, 1, 2].map(|k| {
            let top = i64::from(self.dims[k]) - 1;
            round(t[k]).clamp(0, top) as u32
        })
    }
}

// `f32::floor` is a libm call on targets without SSE4.1, and these run per
// row of every sphere. Casts saturate (NaN gives 0); the callers clamp.
#[inline]
fn floor_i64(x: f32) -> i64 {
    let t = x as i64;
    t - i64::from((t as f32) > x)
}

#[inline]
fn ceil_i64(x: f32) -> i64 {
    let t = x as i64;
    t + i64::from((t as f32) < x)
}

#[cfg(test)]
mod tests {
    use rand::{Rng, SeedableRng};
    use rand_pcg::Pcg64;

    use super::*;

    fn unit_box() -> Aabb {
        Aabb::new(Vec3::ZERO, Vec3::new(1.0, 0.5, 2.0))
    }

    #[test]
    fn integer_floor_and_ceil_agree_with_std() {
        for x in [
            -2.5f32,
            -2.0,
            -0.3,
            -0.0,
            0.0,
            0.7,
            3.0,
            1e6 + 0.5,
            12345.678,
        ] {
            assert_eq!(floor_i64(x), x.floor() as i64, "{x}");
            assert_eq!(ceil_i64(x), x.ceil() as i64, "{x}");
        }
        assert_eq!(floor_i64(f32::NAN), 0);
    }

    #[test]
    fn padding_holds_every_sphere_of_the_scene_box() {
        let l = Lattice::new(unit_box(), 10, 2.0).expect("valid");
        assert!((l.h() - 0.1).abs() < 1e-7);
        assert!((l.r() - 0.2).abs() < 1e-7);
        let max = l.point(l.dims().map(|d| d - 1));
        let b = unit_box();
        assert!(l.origin().cmple(b.min - Vec3::splat(l.r() + l.h())).all());
        assert!(max.cmpge(b.max + Vec3::splat(l.r() + l.h())).all());
    }

    #[test]
    fn candidates_match_a_brute_force_scan() {
        let mut rng = Pcg64::seed_from_u64(2);
        for (cc, ki) in [(7, 2.3), (5, 0.4), (9, 1.0), (3, 3.7)] {
            check_candidates(&Lattice::new(unit_box(), cc, ki).expect("valid"), &mut rng);
        }
    }

    fn check_candidates(l: &Lattice, rng: &mut Pcg64) {
        let mut out = Vec::new();
        let mut probes = vec![
            Vec3::new(0.3, 0.2, 0.9),
            l.point([3, 3, 3]),
            Vec3::new(l.point([2, 2, 2]).x, 0.11, 1.7),
            l.point(l.dims().map(|d| d - 1)),
            l.point([0, 0, 0]),
            Vec3::new(-50.0, 0.2, 0.3),
            // Exactly r from a node along one axis.
            l.point([2, 3, 4]) + Vec3::new(l.r(), 0.0, 0.0),
        ];
        for _ in 0..40 {
            let t = Vec3::new(rng.gen(), rng.gen(), rng.gen());
            probes.push(l.origin() + t * (l.point(l.dims().map(|d| d - 1)) - l.origin()));
        }
        for p in probes {
            l.sphere_candidates(p, &mut out);
            let mut want = Vec::new();
            for k in 0..l.dims()[2] {
                for j in 0..l.dims()[1] {
                    for i in 0..l.dims()[0] {
                        if (l.point([i, j, k]) - p).length_squared() < l.r() * l.r() {
                            want.push([i, j, k]);
                        }
                    }
                }
            }
            assert_eq!(out, want, "probe {p:?}");
        }
    }

    /// The light points nearest the box's lower faces lie their axis's SHIFT
    /// h outside them whatever kI is, never on them (where a floor would decide their
    /// shadow rays by rounding).
    #[test]
    fn light_points_stay_off_the_boxs_lower_faces_for_every_ki() {
        let b = Aabb::new(Vec3::new(-3.0, 0.0, -2.0), Vec3::new(7.0, 4.0, 1.0));
        for ki in [0.4f32, 1.0, 1.1, 1.618_034, 2.0, 2.618_034, 3.7] {
            let l = Lattice::new(b, 10, ki).expect("valid");
            for (axis, &shift) in SHIFT.iter().enumerate() {
                let steps = f64::from(b.min[axis] - l.origin()[axis]) / f64::from(l.h());
                let frac = steps - steps.floor();
                assert!(
                    (frac - f64::from(shift)).abs() < 1e-4,
                    "kI {ki}, axis {axis}: the nearest light point is {frac} h off the face"
                );
            }
        }
    }

    /// What `SHIFT`'s comment promises: no plane of small integer normal
    /// through lattice-round coordinates comes near a whole layer of light
    /// points.
    #[test]
    fn no_small_integer_combination_of_the_shifts_is_near_an_integer() {
        let s = SHIFT.map(f64::from);
        let mut nearest = f64::INFINITY;
        for a in -8i32..=8 {
            for b in -8i32..=8 {
                for c in -8i32..=8 {
                    if (a, b, c) == (0, 0, 0) {
                        continue;
                    }
                    let v = f64::from(a) * s[0] + f64::from(b) * s[1] + f64::from(c) * s[2];
                    nearest = nearest.min((v - v.round()).abs());
                }
            }
        }
        assert!(
            nearest > 6.7e-4,
            "a combination lies {nearest} from an integer"
        );
    }

    #[test]
    fn flat_and_degenerate_boxes_get_a_positive_step() {
        let wall = Aabb::new(Vec3::ZERO, Vec3::new(0.0, 3.0, 4.0));
        let l = Lattice::new(wall, 8, 2.0).expect("valid");
        assert!((l.h() - 0.5).abs() < 1e-7, "h from the largest extent");
        let point = Aabb::new(Vec3::splat(2.0), Vec3::splat(2.0));
        let l = Lattice::new(point, 4, 1.5).expect("valid");
        assert_eq!(l.h(), 0.25);
        let l = Lattice::new(Aabb::EMPTY, 1, 1.0).expect("valid");
        assert_eq!(l.h(), 1.0);
        assert!(l.points_total() > 0);
    }

    #[test]
    fn bad_boxes_are_typed_errors() {
        let inf = Aabb::new(Vec3::ZERO, Vec3::new(f32::INFINITY, 1.0, 1.0));
        assert!(matches!(
            Lattice::new(inf, 10, 2.0),
            Err(LmmError::NonFiniteBounds { .. })
        ));
        let far = Aabb::new(Vec3::splat(1e7), Vec3::splat(1e7 + 1.0));
        assert!(matches!(
            Lattice::new(far, 1000, 2.0),
            Err(LmmError::StepTooSmall { .. })
        ));
        assert!(matches!(
            Lattice::new(unit_box(), u32::MAX, 2.0),
            Err(LmmError::LatticeTooLarge { .. }) | Err(LmmError::StepTooSmall { .. })
        ));
        let cube = Aabb::new(Vec3::ZERO, Vec3::ONE);
        assert!(matches!(
            Lattice::new(cube, 8000, 2.0),
            Err(LmmError::LatticeTooLarge { .. })
        ));
    }
}
