//! A point light and a straight occluding edge: the continuous half-ball
//! fraction is known in closed form (up to a 1D quadrature), and LMM must
//! approach it as the mesh gets finer at a fixed radius.

use geometry::{Aabb, Vec3};
use lightmesh_core::reference::reference_half_ball_visibility;
use lightmesh_core::{Counters, LocalVisibility};

use crate::common::*;

const LIGHT: Vec3 = Vec3::new(1.0, 3.0, 0.0);

/// A huge thin slab x <= 0, 1 <= y <= 1.01 over a huge ground. Below the
/// slab the lit region is 2x - y + 1 > 0: the plane through the light and
/// the slab's lower front edge (x = 0, y = 1). On the ground the shadow line
/// is x = -0.5.
fn edge_scene() -> Scene {
    Scene::default()
        .closed(cuboid(
            Vec3::new(-100.0, -1.0, -100.0),
            Vec3::new(100.0, 0.0, 100.0),
        ))
        .closed(cuboid(
            Vec3::new(-100.0, 1.0, -100.0),
            Vec3::new(0.0, 1.01, 100.0),
        ))
}

/// The lattice only needs to cover the probed region (with its spheres).
fn probe_bounds() -> Aabb {
    Aabb::new(Vec3::new(-1.5, -0.2, -1.0), Vec3::new(0.5, 0.5, 1.0))
}

/// Lit fraction of the upper half-ball of radius r around (px, 0, z):
/// slices at height y are disks of radius sqrt(r^2 - y^2) cut by the line
/// x > (y - 1) / 2 - px; circular-segment areas integrated by Simpson's rule.
fn analytic_fraction(px: f64, r: f64) -> f64 {
    let area = |y: f64| {
        let rr = (r * r - y * y).max(0.0).sqrt();
        let a = (y - 1.0) / 2.0 - px;
        if a >= rr {
            0.0
        } else if a <= -rr {
            std::f64::consts::PI * rr * rr
        } else {
            rr * rr * (a / rr).acos() - a * (rr * rr - a * a).sqrt()
        }
    };
    let n = 4000;
    let dy = r / n as f64;
    let mut sum = area(0.0) + area(r);
    for i in 1..n {
        sum += if i % 2 == 1 { 4.0 } else { 2.0 } * area(i as f64 * dy);
    }
    let vol = sum * dy / 3.0;
    vol / (2.0 / 3.0 * std::f64::consts::PI * r * r * r)
}

/// Probe points on the ground around the shadow line, in units of r.
const OFFSETS: [f32; 9] = [-0.9, -0.6, -0.35, -0.15, 0.0, 0.2, 0.4, 0.7, 0.95];
/// Lattice phases along the line.
const ZS: [f32; 3] = [0.0, 0.0137, 0.0311];

#[test]
fn the_reference_sampler_matches_the_analytic_fraction() {
    let scene = edge_scene();
    let accel = scene.accel();
    let r = 0.2;
    for (k, d) in OFFSETS.iter().enumerate() {
        let px = -0.5 + d * r;
        let want = analytic_fraction(f64::from(px), f64::from(r));
        for local in [false, true] {
            let p = Vec3::new(px, 0.0, 0.02);
            let got = reference_half_ball_visibility(
                &accel,
                &sp(p, UP),
                r,
                LIGHT,
                local,
                20_000,
                k as u64,
            );
            assert!(
                (f64::from(got) - want).abs() < 0.01,
                "d = {d}: sampled {got}, analytic {want}"
            );
        }
    }
}

#[test]
fn lmm_error_at_a_straight_edge_shrinks_with_h_at_fixed_radius() {
    let scene = edge_scene();
    let accel = scene.accel();
    let r = 0.2f32;
    let extent_x = probe_bounds().extent().x;
    let mut mean_errors = Vec::new();
    // h = 0.1, 0.05, 0.025, 0.0125 with r fixed: kI = r / h.
    for cc in [20u32, 40, 80, 160] {
        let h = extent_x / cc as f32;
        let ki = r / h;
        let vis = lmm(
            &accel,
            &scene,
            &[LIGHT],
            probe_bounds(),
            params(cc, ki, LocalVisibility::Ct),
        );
        let mut c = Counters::default();
        let (mut sum, mut max, mut n) = (0.0f64, 0.0f64, 0);
        for d in OFFSETS {
            for z in ZS {
                let px = -0.5 + d * r;
                let v = all(&vis, &sp(Vec3::new(px, 0.0, z), UP), 1, &mut c)[0];
                let err = (f64::from(v) - analytic_fraction(f64::from(px), f64::from(r))).abs();
                sum += err;
                max = max.max(err);
                n += 1;
            }
        }
        let mean = sum / n as f64;
        eprintln!(
            "edge: cc {cc} h/r {:.4} mean error {mean:.4} max error {max:.4}",
            h / r
        );
        // The bound of docs/lmm.md: counting lattice points in a half-ball
        // of radius kI steps misplaces at most a boundary layer of points,
        // and the observed error stays below 0.5 h / r at the worst probe.
        let bound = 0.5 * f64::from(h / r);
        assert!(
            max < bound,
            "cc {cc}: max error {max} >= {bound} (mean {mean})"
        );
        mean_errors.push(mean);
    }
    for w in mean_errors.windows(2) {
        assert!(
            w[1] < w[0],
            "mean error did not shrink with h: {mean_errors:?}"
        );
    }
}
