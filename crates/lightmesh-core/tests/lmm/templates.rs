//! Accelerations T (templates) and B (boundary first): agreement with the
//! plain method, the cost of snapping, exactness on large occluders, and
//! the error of the hard case of method.md section 4.

use std::sync::Arc;

use accel_grid::BruteForce;
use geometry::Vec3;
use lightmesh_core::templates::{ParamError, Params as TemplateParams, Template};
use lightmesh_core::{Counters, LmmError, LmmParams, LmmVisibility, LocalVisibility, Visibility};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

use crate::common::*;

/// A box floating over a ground slab: a penumbra on the ground.
fn floating_box() -> Scene {
    Scene::default()
        .closed(cuboid(
            Vec3::new(-2.0, -0.2, -2.0),
            Vec3::new(2.0, 0.0, 2.0),
        ))
        .closed(cuboid(Vec3::new(-0.5, 1.0, -0.5), Vec3::new(0.5, 1.2, 0.5)))
}

/// A random point on a random triangle and that triangle's outward normal.
fn surface_point(tris: &[[Vec3; 3]], rng: &mut Pcg64) -> (Vec3, Vec3) {
    let t = tris[rng.gen_range(0..tris.len())];
    let (mut u, mut v) = (rng.gen::<f32>(), rng.gen::<f32>());
    if u + v > 1.0 {
        (u, v) = (1.0 - u, 1.0 - v);
    }
    let p = t[0] + u * (t[1] - t[0]) + v * (t[2] - t[0]);
    (p, (t[1] - t[0]).cross(t[2] - t[0]).normalize())
}

/// Ground points around the floating box's shadow edge (x in -1.3..1.3),
/// and random points on every surface.
fn penumbra_probes(scene: &Scene, n: usize) -> Vec<(Vec3, Vec3)> {
    let mut rng = Pcg64::seed_from_u64(5);
    let mut out: Vec<_> = (0..n)
        .map(|_| {
            let p = Vec3::new(rng.gen_range(-1.3..1.3), 0.0, rng.gen_range(-1.3..1.3));
            (p, UP)
        })
        .collect();
    out.extend((0..n / 4).map(|_| surface_point(&scene.tris, &mut rng)));
    out
}

/// Mean and largest |a - b| over the probes, for one light.
fn differences(a: &dyn Visibility, b: &dyn Visibility, probes: &[(Vec3, Vec3)]) -> (f32, f32) {
    let mut c = Counters::default();
    let (mut sum, mut max) = (0.0f32, 0.0f32);
    for &(p, n) in probes {
        let s = sp(p, n);
        let d = (all(a, &s, 1, &mut c)[0] - all(b, &s, 1, &mut c)[0]).abs();
        sum += d;
        max = max.max(d);
    }
    (sum / probes.len() as f32, max)
}

/// Snapping moves P by at most 0.87 h / ns, so the template set differs
/// from the exact one only in a shell that thin at the sphere's surface;
/// at ns = 16 values stay close to the plain method's, at ns = 1 (P
/// snapped to a light point) they measurably do not.
#[test]
fn templates_agree_with_the_direct_loop_at_fine_ns_and_snapping_shows_at_ns_1() {
    let scene = floating_box();
    let accel = scene.accel();
    let light = [Vec3::new(0.3, 3.0, 0.2)];
    let probes = penumbra_probes(&scene, 1600);
    let mode = LocalVisibility::Ct;
    let make = |p: LmmParams| lmm(&accel, &scene, &light, scene.bounds(), p);
    // h = 0.1, r = 0.2 (kI = 2), the paper's middle kI.
    let direct = make(params(40, 2.0, mode));
    let mut means = Vec::new();
    for ns in [1, 2, 4, 16] {
        let (mean, max) = differences(&make(params_t(40, 2.0, mode, ns)), &direct, &probes);
        eprintln!("templates vs direct: ns {ns}: mean {mean:.5}, max {max:.4}");
        means.push((ns, mean, max));
    }
    let (_, mean16, max16) = means[3];
    assert!(mean16 < 0.004 && max16 < 0.15, "ns 16: {means:?}");
    let (_, mean1, _) = means[0];
    assert!(
        mean1 > 0.01 && mean1 > 4.0 * mean16,
        "ns 1 vs 16: {means:?}"
    );
    for w in means.windows(2) {
        assert!(w[1].1 < w[0].1, "error must fall as ns grows: {means:?}");
    }
}

/// Away from shadow edges snapping changes nothing: points more than
/// r + 0.87 h / ns from the penumbra see exactly what RT sees.
#[test]
fn templates_are_exact_far_from_shadow_edges() {
    let scene = floating_box();
    let accel = scene.accel();
    let light = Vec3::new(0.0, 3.0, 0.0);
    let vis = lmm(
        &accel,
        &scene,
        &[light],
        scene.bounds(),
        params_t(40, 2.0, LocalVisibility::Ot, 4),
    );
    let edge = 0.5 * 3.0 / 1.8;
    let reach = vis.lattice().r() + 0.87 * vis.lattice().h() / 4.0;
    let mut c = Counters::default();
    let mut checked = 0;
    for k in 0..200 {
        let x = -1.8 + 3.6 * k as f32 / 199.0;
        if (x.abs() - edge).abs() <= reach {
            continue;
        }
        let s = sp(Vec3::new(x, 0.0, 0.13), UP);
        assert_eq!(
            all(&vis, &s, 1, &mut c)[0],
            rt(&accel, &s, light),
            "x = {x}"
        );
        checked += 1;
    }
    assert!(checked > 100);
}

/// Ground, a box standing on it, a floating slab and a wall: every
/// occluder much larger than h, so boundary-first must give `ot`'s values
/// exactly while skipping most of its short rays.
fn large_occluders() -> Scene {
    Scene::default()
        .closed(cuboid(
            Vec3::new(-2.0, -0.2, -2.0),
            Vec3::new(2.0, 0.0, 2.0),
        ))
        .closed(cuboid(Vec3::new(0.3, 0.0, -0.6), Vec3::new(1.3, 0.8, 0.6)))
        .closed(cuboid(
            Vec3::new(-1.2, 0.9, -0.8),
            Vec3::new(-0.2, 1.1, 0.4),
        ))
        .closed(cuboid(Vec3::new(-1.6, 0.0, 0.9), Vec3::new(1.0, 1.2, 1.2)))
}

/// Exact on large occluders under both rules. Savings: at kI = 2 the
/// interior of a half-ball on an axis-aligned face is only its first
/// layer, which the cut rule tests too, so there it saves nothing
/// (measured on these probes: 17 % of ot's short rays saved by the plain
/// rule, 0 by the cut rule; at kI = 3, 30 % and 12 %).
#[test]
fn boundary_first_equals_ot_on_large_occluders() {
    let scene = large_occluders();
    let accel = scene.accel();
    let lights = [Vec3::new(0.4, 3.0, -0.3), Vec3::new(-2.2, 1.8, -1.5)];
    let mut rng = Pcg64::seed_from_u64(8);
    let probes: Vec<_> = (0..600)
        .map(|_| surface_point(&scene.tris, &mut rng))
        .collect();
    for ki in [2.0, 3.0] {
        let make = |boundary_first, boundary_cut| {
            let p = LmmParams {
                boundary_first,
                boundary_cut,
                ..params_t(40, ki, LocalVisibility::Ot, 16)
            };
            lmm(&accel, &scene, &lights, scene.bounds(), p)
        };
        let ot = make(false, false);
        for cut in [false, true] {
            let bf = make(true, cut);
            let (mut oc, mut bc) = (Counters::default(), Counters::default());
            let mut partial = 0;
            for &(p, n) in &probes {
                let s = sp(p, n);
                let want = all(&ot, &s, 2, &mut oc);
                assert_eq!(
                    all(&bf, &s, 2, &mut bc),
                    want,
                    "kI {ki} cut {cut} at {p:?} n {n:?}"
                );
                partial += want.iter().filter(|&&v| v > 0.0 && v < 1.0).count();
            }
            assert!(partial > 20, "the probes must reach penumbrae");
            assert_eq!(bc.set_size_sum, oc.set_size_sum);
            assert_eq!(oc.bf_shortcuts + oc.bf_tests_saved, 0, "off means off");
            // Every test boundary-first skipped is one ot made.
            assert_eq!(bc.short_rays + bc.bf_tests_saved, oc.short_rays);
            let saved = bc.bf_tests_saved as f64 / oc.short_rays as f64;
            eprintln!(
                "large occluders, kI {ki} cut {cut}: shortcuts in {} of {} sets, {:.1} % of short rays saved",
                bc.bf_shortcuts,
                bc.sets,
                100.0 * saved
            );
            if !(cut && ki == 2.0) {
                assert!(saved > 0.1, "kI {ki} cut {cut}: {bc:?}");
            }
        }
    }
}

/// Per probe: |bf - ot|, the fraction k / m of bf's set that ot rejects.
fn bf_errors(bf: &LmmVisibility<'_>, ot: &LmmVisibility<'_>, probes: &[Vec3]) -> Vec<(f32, f32)> {
    probes
        .iter()
        .map(|&p| {
            let s = sp(p, UP);
            let (mut bc, mut oc) = (Counters::default(), Counters::default());
            let e = (all(bf, &s, 1, &mut bc)[0] - all(ot, &s, 1, &mut oc)[0]).abs();
            let k = bc.set_size_sum - oc.set_size_sum;
            (e, k as f32 / bc.set_size_sum.max(1) as f32)
        })
        .collect()
}

/// Ground probes on a 0.02 grid over the disk of radius `reach` around
/// `centre`.
fn disk_probes(centre: Vec3, reach: f32) -> Vec<Vec3> {
    let n = (reach / 0.02) as i32;
    let mut out = Vec::new();
    for i in -n..=n {
        for k in -n..=n {
            let d = Vec3::new(i as f32 * 0.02, 0.0, k as f32 * 0.02);
            if d.length() <= reach {
                out.push(Vec3::new(centre.x, 0.0, centre.z) + d);
            }
        }
    }
    out
}

const H: f32 = 0.1;

fn ground() -> Vec<[Vec3; 3]> {
    cuboid(Vec3::new(-2.0, -0.2, -2.0), Vec3::new(2.0, 0.0, 2.0))
}

/// The light point nearest the origin at height `layer` (0: the first
/// layer above the ground, 1: the second) of the mesh that CC = 40 puts
/// over `ground()`; small objects are later placed around it (they do not
/// change the scene box, so the lattice stays the same).
fn light_point(layer: u32) -> Vec3 {
    let scene = Scene::default().closed(ground());
    let accel = scene.accel();
    let vis = lmm(
        &accel,
        &scene,
        &[Vec3::Y],
        scene.bounds(),
        params(40, 2.0, LocalVisibility::Ot),
    );
    let l = vis.lattice();
    let q = ((Vec3::ZERO - l.origin()) / l.h()).round();
    let mut x = l.point([q.x as u32, q.y as u32, q.z as u32]);
    while x.y < 0.0 {
        x.y += l.h();
    }
    x + Vec3::new(0.0, layer as f32 * l.h(), 0.0)
}

/// |bf - ot| and k / m per probe within r + 0.05 of `x`, at `ki`, for a
/// ground with `object` and a light above.
fn small_object_errors(object: Vec<[Vec3; 3]>, x: Vec3, ki: f32, cut: bool) -> Vec<(f32, f32)> {
    let scene = Scene::default().closed(ground()).closed(object);
    let accel = scene.accel();
    let light = [Vec3::new(0.3, 3.0, 0.2)];
    let make = |boundary_first| {
        let p = LmmParams {
            boundary_first,
            boundary_cut: cut,
            ..params_t(40, ki, LocalVisibility::Ot, 16)
        };
        lmm(&accel, &scene, &light, scene.bounds(), p)
    };
    let (bf, ot) = (make(true), make(false));
    bf_errors(&bf, &ot, &disk_probes(x, ot.lattice().r() + 0.05))
}

fn worst_and_mean(errors: &[(f32, f32)]) -> (f32, f32) {
    let worst = errors.iter().map(|e| e.0).fold(0.0, f32::max);
    (
        worst,
        errors.iter().map(|e| e.0).sum::<f32>() / errors.len() as f32,
    )
}

/// The hard case of method.md section 4: a cube of 0.4 h floating around
/// a light point of the second layer above the ground hides it (and keeps
/// it dark) while every boundary point of the spheres around stays
/// visible. At kI = 3 that point is interior and not next to the cut, so
/// boundary-first accepts it under either rule. With k hidden points
/// accepted into a set of m,
/// v_bf - v_ot = (k / m) (mean light visibility of the hidden points - v_ot),
/// so the error is at most k / m; here k = 1 and m is about 53.
/// Measured: worst 0.019, mean 0.0024, 128 of 973 probes off.
#[test]
fn a_cube_smaller_than_h_fools_boundary_first_within_one_point_of_the_set() {
    let x = light_point(1);
    let cube = cuboid(x - Vec3::splat(0.2 * H), x + Vec3::splat(0.2 * H));
    for cut in [false, true] {
        let errors = small_object_errors(cube.clone(), x, 3.0, cut);
        let (worst, mean) = worst_and_mean(&errors);
        let wrong = errors.iter().filter(|e| e.0 > 0.0).count();
        eprintln!(
            "small cube, cut {cut}: worst error {worst:.4}, mean {mean:.5}, {wrong} of {} probes off",
            errors.len()
        );
        for &(e, k_over_m) in &errors {
            assert!(e <= k_over_m + 1e-6, "error {e} above k/m = {k_over_m}");
        }
        assert!(worst > 0.0, "the hard case must actually fool the shortcut");
        assert!(
            worst <= 0.02 && mean <= 0.003,
            "cut {cut}: worst {worst}, mean {mean}"
        );
    }
}

/// A pebble lying on the ground (or a cube floating in the first layer)
/// holds a light point of the first layer: interior for the template,
/// but next to the half-space cut. The plain rule accepts it; counting
/// the cut layer as boundary tests it first and stays exact.
/// Measured at kI = 2: plain rule worst 0.0625 (pebble), 0.0714 (cube).
#[test]
fn the_cut_layer_catches_small_objects_on_the_surface() {
    let x = light_point(0);
    let half = Vec3::new(0.2 * H, 0.0, 0.2 * H);
    let pebble = cuboid(
        Vec3::new(x.x, 0.0, x.z) - half,
        x + half + Vec3::new(0.0, 0.3 * H, 0.0),
    );
    let cube = cuboid(x - Vec3::splat(0.2 * H), x + Vec3::splat(0.2 * H));
    for (name, object) in [("pebble", pebble), ("cube", cube)] {
        for ki in [2.0, 3.0] {
            let (plain, _) = worst_and_mean(&small_object_errors(object.clone(), x, ki, false));
            let (cut, _) = worst_and_mean(&small_object_errors(object.clone(), x, ki, true));
            eprintln!("{name} kI {ki}: worst error plain {plain:.4}, with cut {cut:.4}");
            assert!(plain > 0.0, "{name} kI {ki}: the plain rule must be fooled");
            assert_eq!(cut, 0.0, "{name} kI {ki}: the cut layer must catch it");
        }
    }
}

#[test]
fn boundary_first_only_acts_with_templates_and_ot() {
    let scene = large_occluders();
    let accel = scene.accel();
    let light = [Vec3::new(0.4, 3.0, -0.3)];
    let mut rng = Pcg64::seed_from_u64(4);
    let probes: Vec<_> = (0..100)
        .map(|_| surface_point(&scene.tris, &mut rng))
        .collect();
    for (templates, mode) in [
        (false, LocalVisibility::Ot),
        (true, LocalVisibility::Ct),
        (true, LocalVisibility::None),
    ] {
        let p = LmmParams {
            templates,
            boundary_first: true,
            ..params_t(40, 2.0, mode, 8)
        };
        assert!(!p.boundary_first_active());
        let vis = lmm(&accel, &scene, &light, scene.bounds(), p);
        let mut c = Counters::default();
        for &(p, n) in &probes {
            all(&vis, &sp(p, n), 1, &mut c);
        }
        assert_eq!(
            (c.bf_shortcuts, c.bf_tests_saved),
            (0, 0),
            "{templates} {mode}"
        );
    }
}

#[test]
fn template_parameters_and_the_template_itself_are_checked() {
    let scene = floating_box();
    let accel = scene.accel();
    let make = |p: LmmParams, t: Option<Arc<Template>>| {
        LmmVisibility::new(&accel, vec![Vec3::Y], scene.bounds(), p, &scene.objects, t).map(|_| ())
    };
    let p = params_t(40, 2.0, LocalVisibility::Ct, 8);
    assert_eq!(
        make(p, None),
        Err(LmmError::TemplateMissing { ns: 8, ki: 2.0 })
    );
    let other = Template::generate(TemplateParams::new(4, 2.0).expect("valid"));
    assert!(matches!(
        make(p, Some(Arc::new(other))),
        Err(LmmError::TemplateMismatch {
            ns: 8,
            got_ns: 4,
            ..
        })
    ));
    for ns in [0, 65] {
        let bad = LmmParams { ns, ..p };
        assert_eq!(
            bad.validate(),
            Err(LmmError::TemplateParams(ParamError::NsOutOfRange(ns)))
        );
        // ns means nothing without templates.
        let off = LmmParams {
            templates: false,
            ..bad
        };
        assert_eq!(off.validate(), Ok(()));
        assert_eq!(make(off, None), Ok(()));
    }
    let too_big = LmmParams {
        ns: 64,
        ki: 8.0,
        ..p
    };
    assert!(matches!(
        too_big.validate(),
        Err(LmmError::TemplateParams(ParamError::TooLarge { .. }))
    ));
}

#[test]
fn non_finite_points_get_no_light_and_far_ones_exact_rays_with_templates() {
    let scene = floating_box();
    let accel = scene.accel();
    let light = Vec3::new(0.0, 3.0, 0.0);
    let vis = lmm(
        &accel,
        &scene,
        &[light],
        scene.bounds(),
        params_t(40, 2.0, LocalVisibility::Ot, 16),
    );
    let mut c = Counters::default();
    // A NaN point faces no light: 0, with no set and no ray.
    let v = all(&vis, &sp(Vec3::splat(f32::NAN), UP), 1, &mut c)[0];
    assert_eq!(v, 0.0);
    assert_eq!((c.sets, c.shadow_rays), (0, 0));
    let far = sp(Vec3::new(1e6, 0.0, 0.0), UP);
    assert_eq!(all(&vis, &far, 1, &mut c)[0], rt(&accel, &far, light));
    assert_eq!(c.empty_set_fallbacks, 1);
}

/// Closed solids (light points inside them), an open wall (light points
/// near it take exact short rays) and a ground: every kind of light point
/// a set can hold.
fn mixed_solids() -> Scene {
    Scene::default()
        .closed(cuboid(
            Vec3::new(-2.0, -0.2, -2.0),
            Vec3::new(2.0, 0.0, 2.0),
        ))
        .closed(cuboid(
            Vec3::new(-0.9, 0.0, -0.7),
            Vec3::new(-0.1, 0.6, 0.3),
        ))
        .closed(cuboid(Vec3::new(0.4, 0.5, -0.3), Vec3::new(1.1, 0.8, 0.9)))
        .open(quad(
            Vec3::new(0.2, 0.0, -1.5),
            Vec3::new(0.2, 0.0, -0.9),
            Vec3::new(0.2, 1.0, -0.9),
            Vec3::new(0.2, 1.0, -1.5),
        ))
}

/// Formula (2) over the template set of `s`, computed here from the
/// template and the light points' final states: the set is the template's
/// offsets at the snapped cell whose half-space value, summed in the order
/// the renderer documents, is not negative; `none` keeps all of them, `ct`
/// keeps the outside ones and, near open or closed surfaces, those an
/// exact short segment reaches. `None` for an empty set.
fn formula_2(
    vis: &LmmVisibility<'_>,
    template: &Template,
    accel: &accel_grid::BruteForce,
    lights: &[Vec3],
    s: &lightmesh_core::ShadePoint,
) -> Option<Vec<f32>> {
    use lightmesh_core::{segment_blocked, LocalClass};
    // Every light behind the surface: each gets 0, and no set is formed.
    if lights.iter().all(|&light| s.n.dot(light - s.p) <= 0.0) {
        return Some(vec![0.0; lights.len()]);
    }
    let l = vis.lattice();
    let (o, h) = (l.origin(), f64::from(l.h()));
    let q = [0, 1, 2].map(|k| (f64::from(s.p[k]) - f64::from(o[k])) / h);
    let snap = template.snap(q)?;
    let set = template.set_at(&snap)?;
    let base = snap
        .base
        .map(|v| u32::try_from(v).expect("scene points are inside"));
    let c0 = s.n.dot(l.point(base) - s.p);
    let nh = s.n * l.h();
    let (mut m, mut seen) = (0u32, vec![0u32; lights.len()]);
    for d in set.all() {
        let [x, y, z] = d.map(f32::from);
        if ((c0 + nh.x * x) + nh.y * y) + nh.z * z < 0.0 {
            continue;
        }
        let idx = [0, 1, 2].map(|k| base[k].wrapping_add_signed(i32::from(d[k])));
        let state = vis.mesh().point_state(idx);
        let keep = match (vis.params().local_vis, state.class) {
            (LocalVisibility::None, _) | (_, LocalClass::Outside) => true,
            (_, LocalClass::Inside) => false,
            (_, LocalClass::OpenNear | LocalClass::SurfaceNear) => {
                !segment_blocked(accel, s, l.point(idx))
            }
            (_, LocalClass::Unknown) => panic!("light point {idx:?} of a set left undecided"),
        };
        if !keep {
            continue;
        }
        let sees = state
            .visibility
            .expect("a kept light point has its visibility");
        m += 1;
        for (n, &v) in seen.iter_mut().zip(&sees) {
            *n += u32::from(v);
        }
    }
    (m > 0).then(|| {
        lights
            .iter()
            .zip(&seen)
            .map(|(&light, &n)| {
                if s.n.dot(light - s.p) > 0.0 {
                    n as f32 / m as f32
                } else {
                    0.0
                }
            })
            .collect()
    })
}

/// Runs of `len` close points on one surface, as an image's pixels come
/// (about a mesh cell long at CC 30): most sets then share their cell with
/// sets before them.
fn probe_runs(scene: &Scene, seed: u64, runs: usize, len: usize) -> Vec<(Vec3, Vec3)> {
    let mut rng = Pcg64::seed_from_u64(seed);
    (0..runs)
        .flat_map(|_| {
            let (p, n) = surface_point(&scene.tris, &mut rng);
            let along = n.any_orthonormal_vector();
            (0..len).map(move |k| (p + 0.015 * k as f32 * along, n))
        })
        .collect()
}

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// Every light's visibility at each probe, twice over, as bits. Run one
/// light mesh at a time: a thread keeps the masks of one light mesh, and
/// another's queries would clear them.
fn two_passes(
    vis: &LmmVisibility<'_>,
    probes: &[(Vec3, Vec3)],
    n_lights: usize,
    c: &mut Counters,
) -> Vec<Vec<u32>> {
    (0..2)
        .flat_map(|_| probes)
        .map(|&(p, n)| bits(&all(vis, &sp(p, n), n_lights, c)))
        .collect()
}

/// The same parameters with the cell masks off.
fn without_masks(p: LmmParams) -> LmmParams {
    LmmParams {
        cell_masks: false,
        ..p
    }
}

/// Two passes over `probes` with `p`, once with the cell masks and once
/// without, which must give the same values (`what` names the case): the
/// values, the visibility without masks and both runs' counters.
fn masks_on_and_off<'a>(
    accel: &'a BruteForce,
    scene: &Scene,
    lights: &[Vec3],
    p: LmmParams,
    probes: &[(Vec3, Vec3)],
    what: &str,
) -> (Vec<Vec<u32>>, LmmVisibility<'a>, Counters, Counters) {
    let on = lmm(accel, scene, lights, scene.bounds(), p);
    let off = lmm(accel, scene, lights, scene.bounds(), without_masks(p));
    let (mut c_on, mut c_off) = (Counters::default(), Counters::default());
    let a = two_passes(&on, probes, lights.len(), &mut c_on);
    let b = two_passes(&off, probes, lights.len(), &mut c_off);
    assert!(a == b, "{what}: the cell masks changed a value");
    (b, off, c_on, c_off)
}

/// The sets as bit masks over the template's offset box, and the counts
/// taken from the masks a thread recorded per cell, give formula (2) over
/// the template set exactly, for boxes of one word (kI 2), of five (kI 3)
/// and eight (kI 4), and of rows longer than one test (kI 4.5, too large
/// to remember),
/// under `none` and `ct`: the same bits with the cell masks on and off,
/// the same counters, and over a third of the sets counted from the masks.
#[test]
fn box_sets_and_cell_masks_give_formula_2_over_the_template_set() {
    let scene = mixed_solids();
    let accel = scene.accel();
    let lights = [
        Vec3::new(0.3, 3.0, 0.2),
        Vec3::new(-2.5, 1.5, 1.0),
        Vec3::new(1.5, 0.4, -1.8),
    ];
    let probes = probe_runs(&scene, 23, 60, 8);
    for mode in [LocalVisibility::None, LocalVisibility::Ct] {
        for ki in [2.0, 3.0, 4.0, 4.5] {
            let p = params_t(30, ki, mode, 4);
            let template = p
                .generate_template()
                .expect("valid parameters")
                .expect("templates are on");
            let what = format!("{mode:?} ki {ki}");
            let (b, off, mut c_on, c_off) =
                masks_on_and_off(&accel, &scene, &lights, p, &probes, &what);
            let mut checked = 0;
            for (&(p, n), got) in probes.iter().zip(&b) {
                if let Some(want) = formula_2(&off, &template, &accel, &lights, &sp(p, n)) {
                    assert_eq!(got, &bits(&want), "{mode:?} ki {ki} at {p} n {n}");
                    checked += 1;
                }
            }
            assert!(checked > 420, "{mode:?} ki {ki}: {checked} sets checked");
            assert_eq!(c_off.sets_from_masks, 0);
            // kI 4.5's box (19 words a mask) is too large to remember. A
            // set holding a light point near the open quad is never
            // counted from the masks (its filter is a short ray from each
            // P): under `ct` at kI 4, 342 of this scene's 688 sets are.
            let remembered = c_on.sets_from_masks * 3 > c_on.sets;
            assert!(
                remembered == (ki <= 4.0) && (remembered || c_on.sets_from_masks == 0),
                "{mode:?} ki {ki}: {} of {} sets from masks",
                c_on.sets_from_masks,
                c_on.sets
            );
            if mode == LocalVisibility::Ct {
                assert!(c_off.open_fallbacks > 0, "{c_off:?}");
            }
            c_on.sets_from_masks = 0;
            assert_eq!(c_on, c_off, "{mode:?} ki {ki}");
        }
    }
}

/// The cell masks keep every light the flag word holds (27): with 27
/// lights the entries are kept and count each light right, with 28 the
/// lights' bits spill into a second word and no entry is kept.
#[test]
fn cell_masks_hold_up_to_the_flag_words_27_lights() {
    let scene = mixed_solids();
    let accel = scene.accel();
    let probes = probe_runs(&scene, 29, 20, 6);
    for n_lights in [27usize, 28] {
        let lights: Vec<Vec3> = (0..n_lights)
            .map(|i| {
                let a = i as f32 * 0.7;
                Vec3::new(2.5 * a.cos(), 0.3 + 0.1 * i as f32, 2.5 * a.sin())
            })
            .collect();
        let p = params_t(30, 2.0, LocalVisibility::Ct, 4);
        let what = format!("{n_lights} lights");
        let (_, _, c_on, _) = masks_on_and_off(&accel, &scene, &lights, p, &probes, &what);
        let remembered = c_on.sets_from_masks * 2 > c_on.sets;
        assert_eq!(remembered, n_lights == 27, "{n_lights} lights: {c_on:?}");
    }
}
