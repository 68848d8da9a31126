//! `AreaLightMc`: the cosine-weighted unoccluded fraction of a sphere
//! light's cone.

use geometry::Vec3;
use lightmesh_core::{AreaLightMc, Counters, HardShadows, ReferenceError, ShadePoint, Visibility};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

use crate::common::*;

/// The solid-angle fraction of the cone (unit `axis`, half-angle `alpha`)
/// on the side m . d > 0 of the plane through its apex with unit normal
/// `m`. Uniform solid angle is uniform in cos theta about the axis; at each
/// theta the circle of directions is cut where cos phi = -tan(beta) / tan(theta),
/// beta the axis' elevation over the plane, and Simpson's rule integrates
/// the cut fraction over cos theta.
fn cone_fraction_above(axis: Vec3, alpha: f64, m: Vec3) -> f64 {
    let sin_b = f64::from(axis.dot(m)).clamp(-1.0, 1.0);
    let cos_b = (1.0 - sin_b * sin_b).sqrt();
    let ring = |c: f64| {
        let s = (1.0 - c * c).max(0.0).sqrt();
        if s * cos_b < 1e-12 {
            return if c * sin_b > 0.0 { 1.0 } else { 0.0 };
        }
        let x = -c * sin_b / (s * cos_b);
        if x <= -1.0 {
            1.0
        } else if x >= 1.0 {
            0.0
        } else {
            x.acos() / std::f64::consts::PI
        }
    };
    let lo = alpha.cos();
    simpson(ring, lo, 1.0, 20_000) / (1.0 - lo)
}

/// The cosine-weighted fraction of the same cut cone, for a surface of
/// unit normal `n` that sees the whole cone above its horizon: the
/// integral of n . d over the directions d with m . d > 0, over its
/// integral over the cone. With t the unit part of `m` across the axis
/// and b = axis x t, a ring at cos theta = c keeps phi in (-phi_m, phi_m)
/// (the same cut as above), over which n . d = c n.axis + s (cos phi n.t +
/// sin phi n.b) integrates in closed form to 2 phi_m c n.axis +
/// 2 sin(phi_m) s n.t; Simpson's rule integrates that over c.
fn cone_cos_fraction_above(axis: Vec3, alpha: f64, m: Vec3, n: Vec3) -> f64 {
    let axis = axis.as_dvec3();
    let (m, n) = (m.as_dvec3(), n.as_dvec3());
    let n_axis = n.dot(axis);
    assert!(n_axis > alpha.sin(), "the horizon cuts the cone");
    let sin_b = m.dot(axis).clamp(-1.0, 1.0);
    let across = m - sin_b * axis;
    let cos_b = across.length();
    let lo = alpha.cos();
    let whole = n_axis * (1.0 - lo * lo) / 2.0 * std::f64::consts::TAU;
    if cos_b < 1e-12 {
        return if sin_b > 0.0 { 1.0 } else { 0.0 };
    }
    let n_t = n.dot(across / cos_b);
    let ring = |c: f64| {
        let s = (1.0 - c * c).max(0.0).sqrt();
        let phi_m = if s < 1e-12 {
            if c * sin_b > 0.0 {
                std::f64::consts::PI
            } else {
                0.0
            }
        } else {
            (-c * sin_b / (s * cos_b)).clamp(-1.0, 1.0).acos()
        };
        2.0 * phi_m * c * n_axis + 2.0 * phi_m.sin() * s * n_t
    };
    simpson(ring, lo, 1.0, 20_000) / whole
}

/// The edge scene's sphere light radius for single-setting tests.
const R: f32 = 0.5;

/// The cosine-weighted unoccluded fraction of the sphere of `radius`
/// around `EDGE_LIGHT` (entirely above the slab for radius < 1.99) from
/// ground point `p` of the edge scene: the cone cut by the plane through P
/// and the slab's edge.
fn edge_fraction(p: Vec3, radius: f32) -> f64 {
    let to = EDGE_LIGHT - p;
    let alpha = f64::from(radius / to.length()).asin();
    let cut = Vec3::new(1.0, p.x, 0.0).normalize();
    cone_cos_fraction_above(to.normalize(), alpha, cut, UP)
}

/// The same without the cosine: the share of the cone's solid angle.
fn edge_solid_angle_fraction(p: Vec3, radius: f32) -> f64 {
    let to = EDGE_LIGHT - p;
    let alpha = f64::from(radius / to.length()).asin();
    cone_fraction_above(to.normalize(), alpha, Vec3::new(1.0, p.x, 0.0).normalize())
}

/// Ground points across the penumbra (about x in [-0.8, -0.2]).
fn penumbra_probes(n: usize, seed: u64) -> Vec<ShadePoint> {
    let mut rng = Pcg64::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            sp(
                Vec3::new(rng.gen_range(-0.85..-0.15), 0.0, rng.gen_range(-0.5..0.5)),
                UP,
            )
        })
        .collect()
}

fn rms_error(vis: &AreaLightMc<'_>, probes: &[ShadePoint]) -> f64 {
    let mut c = Counters::default();
    let errors: Vec<f64> = probes
        .iter()
        .map(|s| f64::from(all(vis, s, 1, &mut c)[0]) - edge_fraction(s.p, vis.radius()))
        .collect();
    rms(&errors)
}

#[test]
fn zero_radius_is_hard_shadows_bit_for_bit() {
    let accel = box_scene();
    let lights = box_lights();
    let area = AreaLightMc::new(&accel, lights.clone(), 0.0, 16).expect("valid");
    let hard = HardShadows::new(&accel, lights.clone());
    assert_eq!(area.name(), "mc-area");
    let (mut ca, mut ch) = (Counters::default(), Counters::default());
    for s in box_probes(300, 11) {
        assert_eq!(
            all(&area, &s, lights.len(), &mut ca),
            all(&hard, &s, lights.len(), &mut ch),
            "{:?}",
            s.p
        );
        for i in 0..lights.len() {
            assert_eq!(
                area.visibility(&s, i, &mut ca),
                hard.visibility(&s, i, &mut ch)
            );
        }
    }
    assert_eq!(ca, ch, "one shadow ray per light, as RT");
}

#[test]
fn a_tiny_sphere_is_hard_shadows_away_from_the_edge() {
    let accel = edge_scene();
    let area = AreaLightMc::new(&accel, vec![EDGE_LIGHT], 1e-4, 16).expect("valid");
    let mut rng = Pcg64::seed_from_u64(12);
    let mut c = Counters::default();
    let mut tested = 0;
    for _ in 0..400 {
        let s = sp(
            Vec3::new(rng.gen_range(-1.5..0.5), 0.0, rng.gen_range(-1.0..1.0)),
            UP,
        );
        // The penumbra of a 1e-4 sphere is about 1e-4 wide around x = -0.5.
        if (s.p.x + 0.5).abs() < 1e-3 {
            continue;
        }
        tested += 1;
        assert_eq!(
            all(&area, &s, 1, &mut c)[0],
            rt(&accel, &s, EDGE_LIGHT),
            "{:?}",
            s.p
        );
    }
    assert!(tested > 390);
}

#[test]
fn the_cone_quadrature_is_right_where_the_answer_is_known() {
    let axis = Vec3::new(0.3, 0.4, -0.2).normalize();
    // A plane through the axis halves the cone (up to the rule's error at
    // the axis, where the cut fraction jumps); a plane clear of the cone
    // keeps all or nothing of it.
    let through = axis.cross(Vec3::X).normalize();
    assert!((cone_fraction_above(axis, 0.3, through) - 0.5).abs() < 1e-4);
    assert!((cone_fraction_above(axis, 0.3, axis) - 1.0).abs() < 1e-12);
    assert!(cone_fraction_above(axis, 0.3, -axis).abs() < 1e-12);
    // A thin cone: the cut disk's segment area, with tilt b the plane's
    // offset from the axis in units of the cone's radius.
    let alpha = 1e-3f64;
    for b in [-0.8f64, -0.3, 0.0, 0.5] {
        let m = (through + axis * (b * alpha) as f32).normalize();
        // m . d > 0 on the disk of radius alpha: x > -b alpha (x along m).
        let want = ((-b).acos() - (-b) * (1.0 - b * b).sqrt()) / std::f64::consts::PI;
        let got = cone_fraction_above(axis, alpha, m);
        assert!((got - want).abs() < 1e-3, "b {b}: {got} vs {want}");
    }
}

#[test]
fn a_sphere_behind_a_straight_edge_matches_the_cone_quadrature() {
    let accel = edge_scene();
    let n = 1024;
    let area = AreaLightMc::new(&accel, vec![EDGE_LIGHT], R, n).expect("valid");
    let tol = 3.0 * 0.5 / f64::from(n).sqrt();
    let mut c = Counters::default();
    let probes = penumbra_probes(40, 13);
    let mut partial = 0;
    for s in &probes {
        let want = edge_fraction(s.p, R);
        let got = f64::from(all(&area, s, 1, &mut c)[0]);
        assert!((got - want).abs() < tol, "{:?}: {got} vs {want}", s.p);
        partial += usize::from(want > 0.05 && want < 0.95);
    }
    assert!(partial > 20, "probes missed the penumbra");
    assert_eq!(c.shadow_rays, 40 * u64::from(n));
}

#[test]
fn area_noise_falls_with_the_sample_count() {
    let accel = edge_scene();
    let probes = penumbra_probes(120, 14);
    let counts = [16u32, 64, 256, 1024, 4096];
    let columns: Vec<(String, Vec<f64>)> = [0.25f32, 0.5, 1.0]
        .into_iter()
        .map(|radius| {
            let errors = counts
                .iter()
                .map(|&n| {
                    let area =
                        AreaLightMc::new(&accel, vec![EDGE_LIGHT], radius, n).expect("valid");
                    rms_error(&area, &probes)
                })
                .collect();
            (format!("edge, R = {radius}"), errors)
        })
        .collect();
    print_table("mc-area", &counts, &columns);
    for (name, errs) in &columns {
        for w in errs.windows(2) {
            assert!(
                w[1] < w[0],
                "{name}: RMS error did not fall from N to 4N: {errs:?}"
            );
        }
        for (&e, &n) in errs.iter().zip(&counts) {
            assert!(e < 0.5 / f64::from(n).sqrt(), "{name}: {errs:?}");
        }
    }
}

/// pbrt's estimate of a sphere light's irradiance weighs each direction by
/// its cosine to the normal, so the part of the cone an edge leaves open
/// counts by where it lies: a large sphere seen obliquely, where the
/// weighted and the solid-angle fractions differ by more than 0.03, and
/// the renderer's value must be the weighted one within 0.01.
#[test]
fn a_sphere_behind_an_edge_is_weighted_by_the_cosine() {
    let accel = edge_scene();
    let radius = 1.2;
    let area = AreaLightMc::new(&accel, vec![EDGE_LIGHT], radius, 4096).expect("valid");
    let mut c = Counters::default();
    let mut apart = 0;
    for x in [-1.4f32, -1.2, -1.0, -0.8, -0.6, -0.4] {
        let s = sp(Vec3::new(x, 0.0, 0.1), UP);
        let (want, unweighted) = (
            edge_fraction(s.p, radius),
            edge_solid_angle_fraction(s.p, radius),
        );
        let got = f64::from(all(&area, &s, 1, &mut c)[0]);
        assert!(
            (got - want).abs() < 0.01,
            "x {x}: {got} vs {want} (unweighted {unweighted})"
        );
        apart += usize::from((want - unweighted).abs() > 0.03);
    }
    assert!(apart >= 2, "the probes cannot tell the weighting apart");
}

/// Where P's tangent plane cuts the cone, samples below it add no light
/// and cast no ray; with nothing in the way the light is fully visible
/// (the shading term's cosine carries the falloff), and behind a wall it
/// is dark.
#[test]
fn a_cone_the_horizon_cuts_is_lit_by_its_part_above() {
    let open = accel(&[(Vec3::splat(50.0), Vec3::splat(51.0))]);
    let walled = accel(&[(Vec3::new(0.5, -1.0, -5.0), Vec3::new(0.6, 5.0, 5.0))]);
    let s = sp(Vec3::ZERO, UP);
    for y in [0.05f32, 0.2, 0.4] {
        let light = Vec3::new(2.0, y, 0.5);
        let mut c = Counters::default();
        let lit = AreaLightMc::new(&open, vec![light], 0.5, 1024).expect("valid");
        assert_eq!(lit.visibility(&s, 0, &mut c), 1.0, "y {y}");
        assert!(c.shadow_rays < 1024, "y {y}: rays below the horizon");
        let dark = AreaLightMc::new(&walled, vec![light], 0.5, 1024).expect("valid");
        assert_eq!(dark.visibility(&s, 0, &mut c), 0.0, "y {y}");
    }
}

#[test]
fn a_point_inside_a_light_sphere_is_fully_lit() {
    let accel = box_scene();
    // Inside the sphere around a light that the floating box hides.
    let light = Vec3::new(0.5, 0.4, 0.6);
    let area = AreaLightMc::new(&accel, vec![light], 0.3, 64).expect("valid");
    let s = sp(Vec3::new(0.5, 0.2, 0.6), UP);
    let mut c = Counters::default();
    assert_eq!(all(&area, &s, 1, &mut c), [1.0]);
    assert_eq!(c.shadow_rays, 0);
}

#[test]
fn values_are_deterministic_whatever_the_order() {
    let accel = box_scene();
    let lights = box_lights();
    let area = AreaLightMc::new(&accel, lights.clone(), 0.3, 10).expect("valid");
    let probes = box_probes(80, 15);
    let mut c = Counters::default();
    let forward: Vec<Vec<f32>> = probes
        .iter()
        .map(|s| all(&area, s, lights.len(), &mut c))
        .collect();
    // Backwards, one light at a time, lights in reverse.
    for (s, want) in probes.iter().zip(&forward).rev() {
        for i in (0..lights.len()).rev() {
            let v = if s.n.dot(lights[i] - s.p) > 0.0 {
                area.visibility(s, i, &mut c)
            } else {
                0.0
            };
            assert_eq!(v, want[i], "{:?} light {i}", s.p);
        }
    }
    // Some probes are in penumbrae, so the test can see a seed change.
    assert!(forward.iter().flatten().any(|&v| v > 0.0 && v < 1.0));
}

#[test]
fn bad_parameters_are_rejected() {
    let accel = box_scene();
    let l = box_lights();
    let new = |lights: Vec<Vec3>, r, n| AreaLightMc::new(&accel, lights, r, n).err();
    assert_eq!(new(l.clone(), 0.1, 0), Some(ReferenceError::BadSamples(0)));
    assert_eq!(
        new(l.clone(), -0.1, 4),
        Some(ReferenceError::BadRadius(-0.1))
    );
    assert!(matches!(
        new(l.clone(), f32::NAN, 4),
        Some(ReferenceError::BadRadius(_))
    ));
    assert_eq!(
        new(l.clone(), f32::INFINITY, 4),
        Some(ReferenceError::BadRadius(f32::INFINITY))
    );
    let mut bad = l;
    bad[2].x = f32::NAN;
    assert_eq!(new(bad, 0.1, 4), Some(ReferenceError::NonFiniteLight(2)));
}
