//! The effects plan: work is done only for the effects a scene calls for,
//! proved with the render counters.

use geometry::Vec3;
use lightmesh_core::{Counters, LmmParams, LocalVisibility, ShadePoint, Visibility};
use lightmesh_tests::robust::render_with;
use lightmesh_tests::{
    box_mesh, box_over_ground, box_over_ground_camera, box_over_ground_parts, scene, Part,
};
use shading::effects::ShadowMode;
use shading::pipeline::{
    make_visibility, prepare_scene, render_prepared, Method, NoProgress, RenderJob,
};
use shading::render::{Frame, RenderCounters};
use shading::{CameraSpec, Scene};

struct Rendered {
    frame: Frame,
    counters: RenderCounters,
    soft_lights: usize,
    points_initialised: Option<u64>,
}

fn render(scene: Scene, method: Method) -> Rendered {
    let mut job = RenderJob::new("effects-test");
    job.method = method;
    let prepared = prepare_scene(scene, &job).expect("prepare");
    let vis = make_visibility(method, &prepared).expect("visibility");
    let (frame, counters) = render_prepared(&prepared, &vis, &NoProgress);
    Rendered {
        frame,
        counters,
        soft_lights: vis.soft_light_count(),
        points_initialised: vis.light_mesh_stats().map(|s| s.points_initialised),
    }
}

/// Without templates: the plan does not depend on how a set is formed,
/// and a template would be generated and written for the test.
fn lmm() -> Method {
    Method::Lmm(LmmParams {
        cc: 40,
        ki: 2.0,
        local_vis: LocalVisibility::Ct,
        templates: false,
        ..LmmParams::default()
    })
}

#[test]
fn a_diffuse_scene_casts_no_reflection_ray_and_a_mirror_turns_them_on() {
    let diffuse = render(box_over_ground((32, 32)), Method::Rt);
    assert_eq!(diffuse.counters.reflection_rays, 0);
    let mut s = box_over_ground((32, 32));
    s.materials[0].kr = Vec3::splat(0.5);
    let mirror = render(s, Method::Rt);
    assert!(
        mirror.counters.reflection_rays > 100,
        "{:?}",
        mirror.counters
    );
}

/// The plan says why reflection is off: nothing reflects, the depth is 0,
/// or `--effects reflections=off` turned it off (it said "no material
/// reflects" for all three).
#[test]
fn the_plan_says_why_reflection_is_off() {
    let reason = |mirror: bool, max_depth: Option<u32>, off: bool| {
        let mut s = box_over_ground((16, 16));
        if mirror {
            s.materials[0].kr = Vec3::splat(0.5);
        }
        let mut job = RenderJob::new("effects-test");
        job.max_depth = max_depth;
        job.effects.reflections = off.then_some(false);
        let prepared = prepare_scene(s.clone(), &job).expect("prepare");
        let lines = prepared.plan.describe(&prepared.scene, None);
        lines
            .into_iter()
            .find(|l| l.starts_with("reflection:"))
            .expect("a reflection line")
    };
    assert_eq!(
        reason(false, None, false),
        "reflection: off (no material reflects)"
    );
    assert_eq!(
        reason(true, Some(0), false),
        "reflection: off (max depth 0)"
    );
    assert_eq!(
        reason(true, None, true),
        "reflection: off (reflections=off)"
    );
    assert!(reason(true, None, false).starts_with("reflection: depth "));
}

/// A lone closed box of half side `half` around the origin, one light,
/// and a camera at `eye` looking at `target` (45 degrees).
fn lone_box(half: f32, light: (Vec3, Vec3), eye: Vec3, target: Vec3, size: u32) -> Scene {
    scene(
        vec![Part::new(
            "box",
            box_mesh(Vec3::splat(-half), Vec3::splat(half)),
        )],
        &[light],
        CameraSpec {
            eye,
            target,
            up: Vec3::Y,
            vfov_deg: 45.0,
        },
        (size, size),
    )
}

/// One closed convex object and one light: it cannot shadow its own lit
/// side and nothing else exists, so no shadow ray is cast and the light
/// mesh is not even built.
#[test]
fn a_single_convex_object_needs_no_shadow_ray_and_no_light_point() {
    let light = (Vec3::new(2.0, 4.0, 3.0), Vec3::splat(20.0));
    let one_box = || lone_box(1.0, light, Vec3::new(3.0, 3.0, 5.0), Vec3::ZERO, 32);
    // Without the proof the same scene costs shadow rays, and RT's exact
    // shadow rays find every lit face unblocked: the image the proof must
    // give, for LMM too (the proof skips its approximation altogether).
    let (reference, counters) = render_with(one_box(), Method::Rt, |_| {});
    assert!(counters.visibility.shadow_rays > 0);
    let lit = reference.visibility.iter().filter(|&&v| v == 1.0).count();
    assert!(lit > 100, "{lit} lit pixels");
    for method in [Method::Rt, lmm()] {
        let r = render(one_box(), method);
        assert_eq!(r.counters.visibility.shadow_rays, 0, "{}", method.name());
        assert_eq!(r.points_initialised.unwrap_or(0), 0, "{}", method.name());
        assert!(r.counters.lights_unoccludable > 0);
        assert_eq!(
            r.frame.visibility,
            reference.visibility,
            "{}",
            method.name()
        );
        assert_eq!(r.frame.pixels, reference.pixels, "{}", method.name());
    }
}

/// A camera inside a closed convex box (a room) with the light outside:
/// surfaces are two-sided, so the inner side of the far wall faces the
/// light, and the near wall shadows it. The room is convex and alone, yet
/// the plan must not prove it unoccluded, or the whole room is lit through
/// its walls. Checked against the render without the proof, pixel for
/// pixel, and against the ambient term alone.
#[test]
fn a_camera_inside_a_closed_convex_room_sees_it_dark_from_a_light_outside() {
    let light = (Vec3::new(0.0, 0.0, 6.0), Vec3::splat(40.0));
    let room = |eye| lone_box(2.0, light, eye, Vec3::new(0.0, 0.0, -2.0), 16);
    let inside = Vec3::new(0.0, 0.0, 1.5);
    let ambient = {
        let s = room(inside);
        s.ambient * s.materials[0].kd
    };
    for method in [Method::Rt, lmm()] {
        let seen = render(room(inside), method);
        let (reference, _) = render_with(room(inside), method, |_| {});
        assert_eq!(seen.frame.pixels, reference.pixels, "{}", method.name());
        for p in &seen.frame.pixels {
            assert!(
                (*p - ambient).abs().max_element() < 1e-6,
                "{}: {p} lit through the walls (ambient {ambient})",
                method.name()
            );
        }
    }
    // The same room seen from outside keeps the proof: no shadow ray.
    let outside = room(Vec3::new(1.0, 1.0, 5.0));
    assert_eq!(
        render(outside, Method::Rt).counters.visibility.shadow_rays,
        0
    );
}

/// A soft light's visibility reads the scene around the shaded point, not
/// just on its segment to the light: LMM's set and lmm-limit's half-ball
/// within r, an area light's whole sphere. A unit cube with a thin bar
/// 0.05 beside its top edge (neither box meets the box the other spans
/// with the light, whose sphere of radius 1.5 under mc-area reaches past
/// the bar): the plan may skip only what the method would find unblocked,
/// so every soft method gives the same image with the proof as without
/// it. Before the proof grew the object's box by the reach, `ct` differed
/// by 0.2 along the edge, `none` by 0.5 and lmm-limit by 0.11 (and
/// mc-area by 0.41 on a face its light grazed, when samples below the
/// horizon still counted as blocked).
#[test]
fn the_occluder_proof_covers_what_soft_shadows_read_around_a_point() {
    let bar = box_mesh(Vec3::new(1.05, 1.03, 0.0), Vec3::new(1.1, 2.0, 1.0));
    let cube = box_mesh(Vec3::ZERO, Vec3::ONE);
    let camera = |eye, target| CameraSpec {
        eye,
        target,
        up: Vec3::Y,
        vfov_deg: 40.0,
    };
    let beside_a_bar = || {
        scene(
            vec![
                Part::new("cube", cube.clone()),
                Part::new("bar", bar.clone()),
            ],
            &[(Vec3::new(0.5, 5.0, 0.5), Vec3::splat(25.0))],
            camera(Vec3::new(0.5, 3.0, -1.5), Vec3::new(0.7, 1.0, 0.5)),
            (24, 24),
        )
    };
    let lmm = |local_vis| {
        Method::Lmm(LmmParams {
            cc: 11,
            ki: 2.0,
            local_vis,
            templates: false,
            ..LmmParams::default()
        })
    };
    let methods = [
        (lmm(LocalVisibility::Ct), beside_a_bar()),
        (lmm(LocalVisibility::None), beside_a_bar()),
        (
            Method::LmmLimit {
                cc: 11,
                ki: 2.0,
                samples: 64,
            },
            beside_a_bar(),
        ),
        (
            Method::McArea {
                radius: 1.5,
                samples: 64,
            },
            beside_a_bar(),
        ),
    ];
    for (method, s) in methods {
        let planned = render(s.clone(), method);
        let (reference, _) = render_with(s, method, |_| {});
        let partial = reference
            .visibility
            .iter()
            .filter(|&&v| v > 0.0 && v < 1.0)
            .count();
        assert!(partial > 0, "{}: no soft shadow to test", method.name());
        assert_eq!(
            planned.frame.visibility,
            reference.visibility,
            "{}",
            method.name()
        );
    }
}

fn two_lights(modes: [ShadowMode; 2]) -> Scene {
    let mut s = box_over_ground((32, 32));
    s.lights.push(shading::PointLight {
        name: "second".into(),
        position: Vec3::new(-2.0, 3.5, 1.0),
        intensity: Vec3::splat(10.0),
        emission: lightmesh_core::Emission::EVERYWHERE,
        shadow: ShadowMode::Auto,
    });
    for (l, m) in s.lights.iter_mut().zip(modes) {
        l.shadow = m;
    }
    s
}

/// Soft shadows from one light and hard from the other: the light mesh
/// holds the soft light only, and the hard light is exactly RT's.
#[test]
fn per_light_shadow_modes_are_honoured() {
    let mixed = render(two_lights([ShadowMode::Soft, ShadowMode::Hard]), lmm());
    assert_eq!(mixed.soft_lights, 1);
    assert!(mixed.points_initialised.unwrap_or(0) > 0);

    // With the soft light silenced (no shadows), LMM's image is RT's.
    let lmm_hard = render(two_lights([ShadowMode::None, ShadowMode::Hard]), lmm());
    let rt_hard = render(two_lights([ShadowMode::None, ShadowMode::Hard]), Method::Rt);
    assert_eq!(lmm_hard.soft_lights, 0);
    assert_eq!(
        lmm_hard.points_initialised, None,
        "no light mesh without a soft light"
    );
    assert_eq!(lmm_hard.frame.pixels, rt_hard.frame.pixels);

    // A light without shadows costs no shadow ray at all, and the plan
    // says so rather than on how many objects it "may be occluded".
    let none = render(two_lights([ShadowMode::None, ShadowMode::None]), Method::Rt);
    assert_eq!(none.counters.visibility.shadow_rays, 0);
    assert!(rt_hard.counters.visibility.shadow_rays > 0);
    let s = two_lights([ShadowMode::None, ShadowMode::Hard]);
    let mut job = RenderJob::new("effects-test");
    job.method = lmm();
    let lines = prepare_scene(s.clone(), &job)
        .expect("prepare")
        .plan
        .describe(&s, Some("lmm"));
    assert_eq!(lines[0], "light 'light0': no shadows, never tested");
    assert!(
        lines[1].starts_with("light 'second': hard shadows, may be occluded on"),
        "{lines:?}"
    );
}

/// The plan names the soft visibility the method builds: a light mesh (and
/// where `ct` falls back) only under `lmm`; the references build none, so
/// their plan said "light mesh: needed" for a mesh that was never built.
#[test]
fn the_plan_names_the_soft_visibility_the_method_builds() {
    let s = two_lights([ShadowMode::Auto, ShadowMode::Auto]);
    let methods = [
        (lmm(), Some("light mesh: needed")),
        (
            Method::LmmLimit {
                cc: 20,
                ki: 2.0,
                samples: 16,
            },
            Some("soft visibility (lmm-limit): needed"),
        ),
        (
            Method::McArea {
                radius: 0.1,
                samples: 16,
            },
            Some("soft visibility (mc-area): needed"),
        ),
        (Method::Rt, None),
    ];
    for (method, want) in methods {
        let mut job = RenderJob::new("effects-test");
        job.method = method;
        let prepared = prepare_scene(s.clone(), &job).expect("prepare");
        let plan = prepared.plan.describe(&s, method.soft_name());
        let soft: Vec<&str> = plan
            .iter()
            .map(String::as_str)
            .filter(|l| l.contains("light mesh") || l.contains("soft visibility"))
            .collect();
        assert_eq!(
            soft,
            want.into_iter().collect::<Vec<_>>(),
            "{}",
            method.name()
        );
        let local = plan.iter().any(|l| l.starts_with("local visibility"));
        assert_eq!(local, method == lmm(), "{}: {plan:?}", method.name());
        let vis = make_visibility(method, &prepared).expect("visibility");
        assert_eq!(
            vis.light_mesh_stats().is_some(),
            method == lmm(),
            "{}",
            method.name()
        );
    }
}

/// With every light soft, the routing hands the interpolation set's values
/// through and sets the lights the plan proved unoccluded to 1: the same
/// as asking for each light alone, which takes the general route.
#[test]
fn all_soft_lights_at_once_equal_each_light_alone() {
    let mut job = RenderJob::new("effects-test");
    job.method = lmm();
    // A small floating block beside the box: the box may lie between it
    // and the second light, nothing between it and the first, so the plan
    // proves the first light unoccluded there and not the second. It
    // floats more than r = 0.4 above the ground, which the sets of its
    // points would otherwise reach.
    let mut parts = box_over_ground_parts();
    parts.push(Part::new(
        "post",
        box_mesh(Vec3::new(2.0, 0.5, -0.2), Vec3::new(2.3, 0.8, 0.1)),
    ));
    let lights = [
        (Vec3::new(4.0, 4.0, 0.0), Vec3::splat(16.0)),
        (Vec3::new(-2.0, 3.5, 1.0), Vec3::splat(10.0)),
    ];
    let mut s = scene(parts, &lights, box_over_ground_camera(), (32, 32));
    for l in &mut s.lights {
        l.shadow = ShadowMode::Soft;
    }
    let prepared = prepare_scene(s, &job).expect("prepare");
    assert_eq!(prepared.plan.soft_lights(), vec![0, 1]);
    assert_eq!(prepared.plan.may_be_shadowed[2], [false, true]);
    let vis = make_visibility(job.method, &prepared).expect("visibility");
    let tris = prepared.accel.triangles();
    let mut c = Counters::default();
    let (mut checked, mut one) = (0, 0);
    for (t, &[a, b, cc]) in tris.as_slice().iter().enumerate() {
        let n = (b - a).cross(cc - a).normalize_or_zero();
        let weights = [
            [1.0, 1.0, 1.0],
            [4.0, 1.0, 1.0],
            [1.0, 4.0, 1.0],
            [1.0, 1.0, 4.0],
        ];
        // Both facings: a point facing away from a light gets 0 from the
        // set, but 1 where the plan proved the light unoccluded.
        for (w, n) in weights.iter().flat_map(|w| [(w, n), (w, -n)]) {
            let p = (w[0] * a + w[1] * b + w[2] * cc) / (w[0] + w[1] + w[2]);
            let sp = ShadePoint {
                p,
                n,
                prim: t as u32,
            };
            let mut both = [f32::NAN; 2];
            vis.visibility_all(&sp, &mut both, &mut c);
            let alone = [0, 1].map(|i| vis.visibility(&sp, i, &mut c));
            assert_eq!(both.map(f32::to_bits), alone.map(f32::to_bits), "{sp:?}");
            checked += 1;
            one += both.iter().filter(|&&v| v == 1.0).count();
        }
    }
    assert!(
        checked > 40 && one > 0,
        "{checked} points, {one} values of 1"
    );
}
