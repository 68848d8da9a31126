//! Directional lights (glTF `directional`, a scene-file `[[light]]` with a
//! `direction` and no `position`) through the whole renderer: RT's hard
//! shadow of a box against slab tests along the light written out here,
//! through every accelerator and with the effects plan's occluder proof;
//! LMM's visibility where the whole interpolation half-ball is on one
//! side of the shadow; and the references' treatment.

use accel_grid::AccelKind;
use geometry::{Camera, Vec3};
use glam::DVec3;
use lightmesh_core::{Emission, LocalVisibility};
use lightmesh_tests::robust::{lmm, render_with};
use lightmesh_tests::{box_mesh, scene, Part};
use shading::pipeline::{make_visibility, prepare_scene, Method, RenderJob};
use shading::{CameraSpec, Material, Scene};

const KD: f32 = 0.7;
const SUN: f32 = 1.5;
/// The sun's light travels along this (not normalised).
const TRAVEL: Vec3 = Vec3::new(0.35, -1.0, 0.2);
const BOX_MIN: Vec3 = Vec3::new(-0.6, 0.8, -0.5);
const BOX_MAX: Vec3 = Vec3::new(0.6, 1.4, 0.5);

/// A box floating over a ground slab, lit by the sun alone.
fn sun_scene(size: (u32, u32)) -> Scene {
    let grey = |name: &'static str, tris| Part {
        material: Material {
            name: name.into(),
            kd: Vec3::splat(KD),
            ..Material::default()
        },
        ..Part::new(name, tris)
    };
    let mut s = scene(
        vec![
            grey(
                "ground",
                box_mesh(Vec3::new(-30.0, -0.2, -30.0), Vec3::new(30.0, 0.0, 30.0)),
            ),
            grey("box", box_mesh(BOX_MIN, BOX_MAX)),
        ],
        &[(Vec3::new(100.0, 100.0, 100.0), Vec3::splat(SUN))],
        CameraSpec {
            eye: Vec3::new(-0.5, 4.5, 3.5),
            target: Vec3::new(0.4, 0.0, 0.25),
            up: Vec3::Y,
            vfov_deg: 40.0,
        },
        size,
    );
    s.lights[0].emission = Emission::directional(TRAVEL).expect("a direction");
    s
}

fn toward() -> DVec3 {
    -TRAVEL.as_dvec3().normalize()
}

/// How far along `d` from `o` the ray stays inside the box: `None` if it
/// misses; the slab test, in f64.
fn box_hit(o: DVec3, d: DVec3) -> Option<(f64, f64)> {
    let (lo, hi) = (BOX_MIN.as_dvec3(), BOX_MAX.as_dvec3());
    let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
    for k in 0..3 {
        let (a, b) = ((lo[k] - o[k]) / d[k], (hi[k] - o[k]) / d[k]);
        t0 = t0.max(a.min(b));
        t1 = t1.min(a.max(b));
    }
    (t0 < t1).then_some((t0, t1))
}

/// Whether ground point `g` sees the sun, or `None` within `margin` of the
/// shadow's edge (the box grown and shrunk by it disagree).
fn ground_sees_sun(g: DVec3, margin: f64) -> Option<bool> {
    let d = toward();
    let grow = DVec3::splat(margin);
    let hit = |lo: DVec3, hi: DVec3| {
        let (l, h) = (lo.min(hi), lo.max(hi));
        let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
        for k in 0..3 {
            let (a, b) = ((l[k] - g[k]) / d[k], (h[k] - g[k]) / d[k]);
            t0 = t0.max(a.min(b));
            t1 = t1.min(a.max(b));
        }
        t0 < t1
    };
    let (lo, hi) = (BOX_MIN.as_dvec3(), BOX_MAX.as_dvec3());
    let (big, small) = (hit(lo - grow, hi + grow), hit(lo + grow, hi - grow));
    (big == small).then_some(!big)
}

/// The ground point a pixel's centre sees, if it sees the ground's top
/// (not the box).
fn ground_at(camera: &Camera, x: u32, y: u32) -> Option<DVec3> {
    let ray = camera.ray(x as f32 + 0.5, y as f32 + 0.5);
    let (o, d) = (ray.origin.as_dvec3(), ray.dir.as_dvec3());
    let t = -o.y / d.y;
    if t <= 0.0 || box_hit(o, d).is_some_and(|(t0, _)| t0 < t) {
        return None;
    }
    Some(o + d * t)
}

fn camera_of(s: &Scene) -> Camera {
    let c = s.camera.expect("camera");
    Camera::look_at(
        c.eye,
        c.target,
        c.up,
        c.vfov_deg,
        s.settings.width,
        s.settings.height,
    )
    .expect("camera")
}

/// RT under the sun: every ground pixel is lit (ambient plus E kd cos,
/// no falloff) or in the box's shadow as slab tests along the sun say,
/// through every accelerator, with and without the effects plan's proof.
#[test]
fn rt_under_a_sun_casts_the_boxs_parallel_shadow_through_every_accelerator() {
    let s = sun_scene((64, 48));
    let camera = camera_of(&s);
    let ambient = f64::from(s.ambient.x);
    let cos = toward().y;
    for accel in AccelKind::ALL {
        for proof in [false, true] {
            let (frame, c) = render_with(s.clone(), Method::Rt, |job| {
                job.accel = accel;
                job.effects.no_occluder_proof = !proof;
            });
            let (mut lit, mut dark) = (0, 0);
            for y in 0..frame.height {
                for x in 0..frame.width {
                    let Some(g) = ground_at(&camera, x, y) else {
                        continue;
                    };
                    let Some(sees) = ground_sees_sun(g, 1e-3) else {
                        continue;
                    };
                    let kd = f64::from(KD);
                    let want = ambient * kd + if sees { f64::from(SUN) * kd * cos } else { 0.0 };
                    let got = f64::from(frame.pixels[(y * frame.width + x) as usize].x);
                    assert!(
                        (got - want).abs() < 1e-4,
                        "{accel:?}, proof {proof}: pixel ({x},{y}) at {g:?}: got {got}, expected {want}"
                    );
                    lit += usize::from(sees);
                    dark += usize::from(!sees);
                }
            }
            assert!(
                lit > 500 && dark > 100,
                "{accel:?}: {lit} lit, {dark} shadowed ground pixels"
            );
            assert!(c.visibility.shadow_rays > 0);
        }
    }
}

/// LMM under the sun: where every point of a shaded point's interpolation
/// half-ball is on the same side of the shadow (checked by slab tests on
/// dense samples of it), LMM's visibility is that side's, 0 or 1 exactly;
/// between, it is soft.
#[test]
fn lmm_under_a_sun_is_exact_away_from_the_shadow_edge_and_soft_across_it() {
    let s = sun_scene((48, 36));
    let camera = camera_of(&s);
    let (cc, ki) = (240, 2.0);
    let r = f64::from(ki) * f64::from(s.bounds().extent().x) / f64::from(cc);
    let (frame, c) = render_with(s, lmm(cc, ki, LocalVisibility::Ct), |_| {});
    let (mut sure, mut soft) = (0, 0);
    for y in 0..frame.height {
        for x in 0..frame.width {
            let Some(g) = ground_at(&camera, x, y) else {
                continue;
            };
            let v = frame.visibility[(y * frame.width + x) as usize];
            // The half-ball above the ground, on a 7^3 grid of the cube
            // around it (the lattice's own points lie anywhere in it), and
            // a step of slack for the lattice's placement.
            let reach = r * 1.2 + 0.1;
            let mut sides = [false; 2];
            for i in 0..7 {
                for j in 0..4 {
                    for k in 0..7 {
                        let q = DVec3::new(
                            f64::from(i) / 3.0 - 1.0,
                            f64::from(j) / 3.0,
                            f64::from(k) / 3.0 - 1.0,
                        );
                        if q.length() <= 1.0 {
                            let p = g + q * reach;
                            let lit = box_hit(p, toward()).is_none();
                            sides[usize::from(lit)] = true;
                        }
                    }
                }
            }
            match sides {
                [false, true] => {
                    assert_eq!(v, 1.0, "pixel ({x},{y}) at {g:?}: lit all round, got {v}");
                    sure += 1;
                }
                [true, false] => {
                    assert_eq!(
                        v, 0.0,
                        "pixel ({x},{y}) at {g:?}: shadowed all round, got {v}"
                    );
                    sure += 1;
                }
                _ => soft += usize::from(v > 0.0 && v < 1.0),
            }
        }
    }
    assert!(
        sure > 300 && soft > 10,
        "{sure} decided pixels, {soft} soft ones"
    );
    assert!(
        c.visibility.lit_classes > 0,
        "no light point took its class from the sun"
    );
}

/// `mc-area` models spheres around point lights: a sun is refused with a
/// message naming it; `lmm-limit` renders it.
#[test]
fn the_area_light_reference_refuses_a_sun_and_the_limit_takes_it() {
    let area = Method::McArea {
        radius: 0.1,
        samples: 4,
    };
    let mut job = RenderJob::new("sun-scene");
    job.method = area;
    let prepared = prepare_scene(sun_scene((8, 6)), &job).expect("prepare");
    let e = make_visibility(area, &prepared).expect_err("mc-area with a sun");
    assert!(e.to_string().contains("light 0 is directional"), "{e}");
    let limit = Method::LmmLimit {
        cc: 20,
        ki: 2.0,
        samples: 8,
    };
    let (frame, _) = render_with(sun_scene((8, 6)), limit, |_| {});
    assert!(frame.visibility.iter().all(|v| (0.0..=1.0).contains(v)));
}

/// A closed room with the camera inside and the sun outside: no sunlight
/// inside under any method. (`ct` once classed every light point that sees
/// a sun as outside the eye's solids, which an eye inside the room is not:
/// light points just outside the walls joined the sets along the room's
/// edges.)
#[test]
fn a_sun_outside_a_closed_room_does_not_light_it_from_inside() {
    let room = || {
        let mut s = scene(
            vec![
                Part::new(
                    "room",
                    box_mesh(Vec3::new(-2.0, 0.0, -2.0), Vec3::new(2.0, 3.0, 2.0)),
                ),
                Part::new(
                    "cube",
                    box_mesh(Vec3::new(-0.5, 0.0, -0.5), Vec3::new(0.5, 1.0, 0.5)),
                ),
            ],
            &[(Vec3::ZERO, Vec3::splat(3.0))],
            CameraSpec {
                eye: Vec3::new(0.3, 1.5, 1.7),
                target: Vec3::new(0.0, 1.0, -1.0),
                up: Vec3::Y,
                vfov_deg: 70.0,
            },
            (40, 30),
        );
        s.lights[0].emission =
            Emission::directional(Vec3::new(0.3, -1.0, 0.2)).expect("a direction");
        s
    };
    for local in [LocalVisibility::Ct, LocalVisibility::Ot] {
        for ki in [2.0, 3.0] {
            let (frame, _) = render_with(room(), lmm(40, ki, local), |_| {});
            let lit = frame.visibility.iter().filter(|&&v| v > 0.0).count();
            assert_eq!(
                lit, 0,
                "{local:?} kI {ki}: {lit} pixels see the sun through the walls"
            );
        }
    }
    let (frame, _) = render_with(room(), Method::Rt, |_| {});
    assert!(frame.visibility.iter().all(|&v| v == 0.0));
}
