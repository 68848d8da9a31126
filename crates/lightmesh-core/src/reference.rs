//! The continuous limit of LMM, for measuring its error: the fraction of
//! the front half-ball of radius r around P that sees the light
//! (`method.md` section 7).

use accel_grid::Accelerator;
use geometry::Vec3;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

use crate::hard::blocked_from;
use crate::ShadePoint;

/// The fraction of the front half-ball {y : |y - p| < r, n . (y - p) >= 0}
/// of shaded point `sp` (p, n) whose points see `light` (the segment
/// y -> light is unblocked, the test light points use). With `local`, only
/// the samples locally visible from `p` count (segment from `p`'s offset
/// origin, as LMM's, to y unblocked), which is the limit of LMM with exact
/// local visibility (`ot`).
///
/// Samples are uniform in volume and Latin-hypercube stratified in
/// (radius^3, cos theta, phi), from a fixed `seed`: the same arguments give
/// the same value. When no sample counts (or `samples` is 0), the exact
/// visibility of `light` from `p` is returned, as LMM does for an empty set.
#[allow(clippy::too_many_arguments)]
pub fn reference_half_ball_visibility(
    accel: &dyn Accelerator,
    sp: &ShadePoint,
    r: f32,
    light: Vec3,
    local: bool,
    samples: u32,
    seed: u64,
) -> f32 {
    let (p, n) = (sp.p, sp.n);
    let origin = sp.ray_origin(accel.triangles());
    let (tx, ty) = tangent_frame(n);
    let mut rng = Pcg64::seed_from_u64(seed);
    let mut strata: [Vec<u32>; 3] = std::array::from_fn(|_| (0..samples).collect());
    for s in &mut strata {
        s.shuffle(&mut rng);
    }
    let [s0, s1, s2] = &strata;
    let mut counted = 0u32;
    let mut lit = 0u32;
    for ((&a, &b), &c) in s0.iter().zip(s1).zip(s2) {
        let u = [a, b, c].map(|k| (k as f32 + rng.gen::<f32>()) / samples as f32);
        let rho = r * u[0].cbrt();
        let cos = u[1];
        let sin = (1.0 - cos * cos).max(0.0).sqrt();
        let (sp, cp) = (std::f32::consts::TAU * u[2]).sin_cos();
        let y = p + rho * (cos * n + sin * (cp * tx + sp * ty));
        if local && blocked_from(accel, origin, y) {
            continue;
        }
        counted += 1;
        if !blocked_from(accel, y, light) {
            lit += 1;
        }
    }
    if counted == 0 {
        return if blocked_from(accel, origin, light) {
            0.0
        } else {
            1.0
        };
    }
    lit as f32 / counted as f32
}

/// Two unit vectors completing `n` (unit) to an orthonormal basis
/// (Duff et al., "Building an Orthonormal Basis, Revisited", 2017).
fn tangent_frame(n: Vec3) -> (Vec3, Vec3) {
    let s = 1.0f32.copysign(n.z);
    let a = -1.0 / (s + n.z);
    let b = n.x * n.y * a;
    (
        Vec3::new(1.0 + s * n.x * n.x * a, s * b, -s * n.x),
        Vec3::new(b, s + n.y * n.y * a, -n.y),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tangent_frame_is_orthonormal() {
        for n in [
            Vec3::X,
            -Vec3::Y,
            Vec3::Z,
            -Vec3::Z,
            Vec3::new(1.0, -2.0, 0.5).normalize(),
        ] {
            let (t, b) = tangent_frame(n);
            for (u, v) in [(t, b), (t, n), (b, n)] {
                assert!(u.dot(v).abs() < 1e-6);
            }
            assert!((t.length() - 1.0).abs() < 1e-6 && (b.length() - 1.0).abs() < 1e-6);
        }
    }
}
