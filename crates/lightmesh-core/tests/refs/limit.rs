//! `LmmLimit`: the fraction of the locally visible front half-ball that
//! sees the light.

use geometry::{Aabb, Vec3};
use lightmesh_core::reference::reference_half_ball_visibility;
use lightmesh_core::{
    Counters, LmmError, LmmLimit, ReferenceError, ShadePoint, Visibility, MAX_SAMPLES,
};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

use crate::common::*;

/// X extent 2: with CC = 20 and kI = 2, h = 0.1 and r = 0.2.
fn probe_bounds() -> Aabb {
    Aabb::new(Vec3::new(-1.5, -0.2, -1.0), Vec3::new(0.5, 0.5, 1.0))
}

fn edge_limit(accel: &dyn accel_grid::Accelerator, samples: u32) -> LmmLimit<'_> {
    LmmLimit::new(accel, vec![EDGE_LIGHT], probe_bounds(), 20, 2.0, samples)
        .expect("valid parameters")
}

/// Lit fraction of the upper half-ball of radius r around (px, 0, z) in the
/// edge scene: below the slab the lit region is y < 2x + 1 (the plane
/// through the light and the slab's lower front edge), so a slice at height
/// y is a disk of radius sqrt(r^2 - y^2) cut by the line
/// x - px > (y - 1) / 2 - px; circular-segment areas integrated over y.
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
    simpson(area, 0.0, r, 4000) / (2.0 / 3.0 * std::f64::consts::PI * r.powi(3))
}

/// Ground points across the edge scene's shadow line, within r of it.
fn edge_probes(n: usize, r: f32, seed: u64) -> Vec<ShadePoint> {
    let mut rng = Pcg64::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let x = -0.5 + r * rng.gen_range(-1.1f32..1.1);
            sp(Vec3::new(x, 0.0, rng.gen_range(-0.5..0.5)), UP)
        })
        .collect()
}

#[test]
fn the_radius_is_lmms_lattice_radius() {
    let accel = edge_scene();
    let vis = edge_limit(&accel, 1);
    let lattice = lightmesh_core::Lattice::new(probe_bounds(), 20, 2.0).expect("valid lattice");
    assert_eq!(vis.radius(), lattice.r());
    assert!((vis.radius() - 0.2).abs() < 1e-6);
    assert_eq!(vis.name(), "lmm-limit");
}

#[test]
fn the_limit_matches_the_analytic_half_ball_at_a_straight_edge() {
    let accel = edge_scene();
    let n = 4096;
    let vis = edge_limit(&accel, n);
    let r = vis.radius();
    // Plain Monte Carlo of a fraction has sigma <= 0.5 / sqrt(N); the
    // strata only lower it. Three sigma per probe.
    let tol = 3.0 * 0.5 / f64::from(n).sqrt();
    let mut c = Counters::default();
    for s in edge_probes(40, r, 1) {
        let want = analytic_fraction(f64::from(s.p.x), f64::from(r));
        let got = f64::from(all(&vis, &s, 1, &mut c)[0]);
        assert!(
            (got - want).abs() < tol,
            "x {}: limit {got}, analytic {want}",
            s.p.x
        );
    }
    // Nothing blocks inside the balls: every sample was counted.
    assert_eq!(c.set_size_sum, 40 * u64::from(n));
    assert_eq!(c.empty_set_fallbacks, 0);
    assert_eq!(c.short_rays, 40 * u64::from(n));
    assert_eq!(c.shadow_rays, 40 * u64::from(n));
}

/// RMS error of `vis` against `want[k]` at `probes[k]` (one light).
fn rms_against(vis: &LmmLimit<'_>, probes: &[ShadePoint], want: &[f64]) -> f64 {
    let mut c = Counters::default();
    let errors: Vec<f64> = probes
        .iter()
        .zip(want)
        .map(|(s, w)| f64::from(all(vis, s, 1, &mut c)[0]) - w)
        .collect();
    rms(&errors)
}

#[test]
fn the_limit_error_falls_with_the_sample_count() {
    let counts = [64u32, 256, 1024, 4096];
    let mut columns: Vec<(String, Vec<f64>)> = Vec::new();
    // Straight edge, against the closed form, at two radii.
    let accel = edge_scene();
    for ki in [2.0f32, 4.0] {
        let limit = |n| {
            LmmLimit::new(&accel, vec![EDGE_LIGHT], probe_bounds(), 20, ki, n)
                .expect("valid parameters")
        };
        let r = limit(1).radius();
        let probes = edge_probes(120, r, 2);
        let want: Vec<f64> = probes
            .iter()
            .map(|s| analytic_fraction(f64::from(s.p.x), f64::from(r)))
            .collect();
        let errors = counts
            .iter()
            .map(|&n| rms_against(&limit(n), &probes, &want))
            .collect();
        columns.push((format!("edge, r = {r:.2}"), errors));
    }
    // Boxes and a thin wall, where local visibility cuts the balls, against
    // the same estimator at 4 times the largest count.
    let boxes = box_scene();
    let light = box_lights()[0];
    let limit =
        |n| LmmLimit::new(&boxes, vec![light], box_bounds(), 24, 3.0, n).expect("valid parameters");
    let dense = limit(16_384);
    let probes = near_the_wall(40);
    let mut c = Counters::default();
    let want: Vec<f64> = probes
        .iter()
        .map(|s| f64::from(all(&dense, s, 1, &mut c)[0]))
        .collect();
    let errors = counts
        .iter()
        .map(|&n| rms_against(&limit(n), &probes, &want))
        .collect();
    columns.push((format!("wall, r = {:.2}", dense.radius()), errors));
    print_table("lmm-limit", &counts, &columns);
    for (name, errs) in &columns {
        for w in errs.windows(2) {
            assert!(
                w[1] < w[0],
                "{name}: RMS error did not fall from N to 4N: {errs:?}"
            );
        }
        // Never worse than unstratified sampling of a fraction.
        for (&e, &n) in errs.iter().zip(&counts) {
            assert!(e < 0.5 / f64::from(n).sqrt(), "{name}: {errs:?}");
        }
    }
}

/// The box scene's box, X extent 6.
fn box_bounds() -> Aabb {
    Aabb::new(Vec3::new(-3.0, -0.2, -3.0), Vec3::new(3.0, 1.1, 3.0))
}

/// Ground points beside the thin wall (0.4 <= x <= 0.45, z in [-1.2, -0.1])
/// and the floating box's shadow.
fn near_the_wall(n: usize) -> Vec<ShadePoint> {
    let mut rng = Pcg64::seed_from_u64(9);
    (0..n)
        .map(|k| {
            let x = if k % 2 == 0 {
                rng.gen_range(0.2..0.4)
            } else {
                rng.gen_range(0.45..0.7)
            };
            sp(Vec3::new(x, 0.0, rng.gen_range(-1.0..-0.2)), UP)
        })
        .collect()
}

#[test]
fn the_limit_agrees_with_the_latin_hypercube_reference_where_walls_cut_the_ball() {
    let accel = box_scene();
    let lights = box_lights();
    let n = 4096;
    let vis =
        LmmLimit::new(&accel, lights.clone(), box_bounds(), 24, 3.0, n).expect("valid parameters");
    let r = vis.radius();
    let (m, mut c) = (10_000, Counters::default());
    // Two independent estimators: three sigma of their difference.
    let tol = 3.0 * 0.5 * (1.0 / f64::from(n) + 1.0 / f64::from(m)).sqrt();
    for (k, s) in near_the_wall(20).into_iter().enumerate() {
        let got = all(&vis, &s, lights.len(), &mut c);
        for (i, &l) in lights.iter().enumerate() {
            let want = reference_half_ball_visibility(&accel, &s, r, l, true, m, k as u64);
            assert!(
                (f64::from(got[i]) - f64::from(want)).abs() < tol,
                "{:?} light {i}: limit {}, reference {want}",
                s.p,
                got[i]
            );
        }
    }
    assert!(
        c.set_size_sum < 20 * u64::from(n),
        "the wall never cut a ball"
    );
}

#[test]
fn samples_behind_a_wall_are_excluded() {
    // A thin wall at 0 <= x <= 0.01, the light beyond it: every sample on
    // P's side is shadowed by the wall, every sample beyond it sees the
    // light but is hidden from P.
    let accel = accel(&[
        (Vec3::new(-5.0, -1.0, -5.0), Vec3::new(5.0, 0.0, 5.0)),
        (Vec3::new(0.0, 0.0, -5.0), Vec3::new(0.01, 2.0, 5.0)),
    ]);
    let light = Vec3::new(1.0, 1.0, 0.0);
    let bounds = Aabb::new(Vec3::new(-1.0, 0.0, -1.0), Vec3::new(1.0, 1.0, 1.0));
    let vis = LmmLimit::new(&accel, vec![light], bounds, 20, 2.0, 1024).expect("valid");
    let s = sp(Vec3::new(-0.05, 0.0, 0.0), UP);
    let mut c = Counters::default();
    assert_eq!(all(&vis, &s, 1, &mut c)[0], 0.0);
    assert_eq!(rt(&accel, &s, light), 0.0);
    // Without the local filter the far side leaks light in.
    let leak = reference_half_ball_visibility(&accel, &s, vis.radius(), light, false, 4096, 0);
    assert!(leak > 0.1, "leak {leak}");
}

#[test]
fn an_empty_half_ball_falls_back_to_exact_rays() {
    // A ceiling 1e-3 over the ground, r = 0.5: a sample lands in the gap
    // with probability about 1.5e-3 / 0.5 per sample. Light 0 is above the
    // ceiling (RT 0), light 1 low in the gap beyond it (RT 1), so the values
    // are the same whether or not a rare sample lands in the gap; only the
    // fallback count tells.
    let gap = 1e-3;
    let accel = accel(&[
        (Vec3::new(-5.0, -1.0, -5.0), Vec3::new(5.0, 0.0, 5.0)),
        (Vec3::new(-5.0, gap, -5.0), Vec3::new(1.0, 0.1, 5.0)),
    ]);
    let lights = vec![Vec3::new(0.0, 3.0, 0.0), Vec3::new(3.0, 0.5 * gap, 0.0)];
    let bounds = Aabb::new(Vec3::new(-1.0, 0.0, -1.0), Vec3::new(1.0, 1.0, 1.0));
    let vis = LmmLimit::new(&accel, lights.clone(), bounds, 8, 2.0, 4).expect("valid");
    assert!((vis.radius() - 0.5).abs() < 1e-6);
    let mut rng = Pcg64::seed_from_u64(4);
    let mut fallbacks = 0;
    for _ in 0..20 {
        let s = sp(
            Vec3::new(rng.gen_range(-0.5..0.5), 0.0, rng.gen_range(-0.5..0.5)),
            UP,
        );
        let want: Vec<f32> = lights.iter().map(|&l| rt(&accel, &s, l)).collect();
        assert_eq!(want, [0.0, 1.0]);
        let mut c = Counters::default();
        assert_eq!(all(&vis, &s, 2, &mut c), want);
        if c.empty_set_fallbacks == 1 {
            fallbacks += 1;
            assert_eq!(c.set_size_sum, 0);
            // 4 samples x 2 lights would be 8; the fallback casts 2.
            assert_eq!(c.shadow_rays, 2);
            assert_eq!(vis.visibility(&s, 1, &mut c), 1.0);
        }
    }
    assert!(fallbacks >= 18, "only {fallbacks} of 20 fell back");
}

#[test]
fn all_lights_at_once_equal_one_light_at_a_time_and_share_local_rays() {
    let accel = box_scene();
    let mut lights = box_lights();
    // Under the ground: behind every probe's surface.
    lights.push(Vec3::new(0.0, -2.0, 0.0));
    let n = 64;
    let vis = LmmLimit::new(&accel, lights.clone(), box_bounds(), 24, 3.0, n).expect("valid");
    for s in box_probes(50, 3) {
        let mut together = Counters::default();
        let got = all(&vis, &s, lights.len(), &mut together);
        assert_eq!(got[3], 0.0);
        let mut apart = Counters::default();
        let mut front = 0;
        for (i, (&v, &l)) in got.iter().zip(&lights).enumerate() {
            if s.n.dot(l - s.p) > 0.0 {
                front += 1;
                assert_eq!(
                    v,
                    vis.visibility(&s, i, &mut apart),
                    "light {i} at {:?}",
                    s.p
                );
            } else {
                assert_eq!(v, 0.0, "light {i} is behind {:?}", s.p);
            }
        }
        assert_eq!(together.short_rays, u64::from(n));
        assert_eq!(apart.short_rays, front * u64::from(n));
        assert_eq!(together.shadow_rays, apart.shadow_rays);
    }
}

#[test]
fn values_do_not_depend_on_order_or_threads() {
    let accel = box_scene();
    let lights = box_lights();
    let vis = LmmLimit::new(&accel, lights.clone(), box_bounds(), 24, 3.0, 32).expect("valid");
    let probes = box_probes(60, 5);
    let eval = |ps: &[ShadePoint]| -> Vec<Vec<f32>> {
        let mut c = Counters::default();
        ps.iter()
            .map(|s| all(&vis, s, lights.len(), &mut c))
            .collect()
    };
    let forward = eval(&probes);
    let mut reversed = probes.clone();
    reversed.reverse();
    let mut backward = eval(&reversed);
    backward.reverse();
    assert_eq!(forward, backward);
    let (a, b) = probes.split_at(probes.len() / 2);
    let threaded = std::thread::scope(|scope| {
        let ha = scope.spawn(|| eval(a));
        let hb = scope.spawn(|| eval(b));
        let mut v = hb.join().expect("thread");
        let mut first = ha.join().expect("thread");
        first.append(&mut v);
        first
    });
    assert_eq!(forward, threaded);
}

#[test]
fn bad_parameters_are_rejected() {
    let accel = box_scene();
    let b = box_bounds();
    let l = box_lights();
    let new = |lights: Vec<Vec3>, cc, ki, n| LmmLimit::new(&accel, lights, b, cc, ki, n).err();
    assert_eq!(
        new(l.clone(), 24, 3.0, 0),
        Some(ReferenceError::BadSamples(0))
    );
    assert_eq!(
        new(l.clone(), 24, 3.0, MAX_SAMPLES + 1),
        Some(ReferenceError::BadSamples(MAX_SAMPLES + 1))
    );
    assert_eq!(
        new(l.clone(), 0, 3.0, 16),
        Some(ReferenceError::Lmm(LmmError::BadCc(0)))
    );
    assert!(matches!(
        new(l.clone(), 24, f32::NAN, 16),
        Some(ReferenceError::Lmm(LmmError::BadKi(_)))
    ));
    assert_eq!(
        new(l.clone(), 24, -1.0, 16),
        Some(ReferenceError::Lmm(LmmError::BadKi(-1.0)))
    );
    let mut bad = l;
    bad[1].y = f32::INFINITY;
    assert_eq!(
        new(bad, 24, 3.0, 16),
        Some(ReferenceError::NonFiniteLight(1))
    );
}
