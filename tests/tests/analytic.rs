//! Images whose expected value is known in closed form.

use accel_grid::BruteForce;
use geometry::{Camera, Triangles, Vec3};
use lightmesh_core::HardShadows;
use shading::effects::{plan_effects, EffectsOverride, SoftReach};
use shading::output::linear_to_srgb8;
use shading::render::{Frame, Integrator, PrimaryRays, Region, RenderCounters, RenderOptions};
use shading::{Material, Object, PointLight, RenderSettings, Scene};

fn plane_scene(half: f32, light: Vec3, intensity: Vec3, kd: Vec3, ambient: Vec3) -> Scene {
    let p = [
        Vec3::new(-half, 0.0, -half),
        Vec3::new(half, 0.0, -half),
        Vec3::new(half, 0.0, half),
        Vec3::new(-half, 0.0, half),
    ];
    let tris = vec![[p[0], p[2], p[1]], [p[0], p[3], p[2]]];
    Scene {
        source: "analytic-plane".into(),
        triangles: Triangles::new(tris.clone()),
        normals: None,
        uvs: None,
        colors: None,
        material_of: vec![0, 0],
        object_of: vec![0, 0],
        materials: vec![Material {
            kd,
            ..Material::default()
        }],
        objects: vec![Object {
            name: "plane".into(),
            triangles: 0..2,
            closed: geometry::check_closed(&tris),
        }],
        lights: vec![PointLight {
            name: "key".into(),
            position: light,
            intensity,
            emission: lightmesh_core::Emission::EVERYWHERE,
            shadow: shading::effects::ShadowMode::Auto,
        }],
        camera: None,
        ambient,
        settings: RenderSettings::default(),
        warnings: vec![],
    }
}

/// A plane lit by one point light with no occluder: every pixel equals
/// formula (1), A * kd + I / d^2 * kd * cos(theta), within 1/255 after
/// sRGB encoding.
#[test]
fn lit_plane_matches_formula_one_per_pixel() {
    let light = Vec3::new(0.3, 2.0, -0.2);
    let intensity = Vec3::new(3.0, 2.5, 2.0);
    let kd = Vec3::new(0.8, 0.6, 0.4);
    let ambient = Vec3::splat(0.03);
    let scene = plane_scene(4.0, light, intensity, kd, ambient);
    let background = Vec3::new(0.1, 0.2, 0.3);
    let (w, h) = (64, 48);
    let camera =
        Camera::look_at(Vec3::new(0.0, 3.0, 3.0), Vec3::ZERO, Vec3::Y, 60.0, w, h).expect("camera");
    let accel = BruteForce::new(scene.triangles.clone());
    let vis = HardShadows::new(&accel, vec![light]);
    let integrator = Integrator {
        scene: &scene,
        accel: &accel,
        vis: &vis,
        plan: &plan_effects(
            &scene,
            camera.eye,
            &[],
            false,
            SoftReach::Within(0.0),
            &EffectsOverride::default(),
        ),
        camera,
        options: RenderOptions {
            spp: 1,
            max_depth: 0,
            background,
            region: Region::full(w, h),
            primary: PrimaryRays::default(),
            light_visibility: false,
        },
    };
    let (frame, counters) = integrator.render(&|_| {});
    assert_eq!(counters.primary_rays, (w * h) as u64);
    let mut lit = 0;
    for y in 0..h {
        for x in 0..w {
            let ray = camera.ray(x as f32 + 0.5, y as f32 + 0.5);
            // Independent ray-plane intersection, y = 0.
            let t = -ray.origin.y / ray.dir.y;
            let p = ray.origin + t * ray.dir;
            let expected = if t > 0.0 && p.x.abs() < 4.0 && p.z.abs() < 4.0 {
                lit += 1;
                let to_l = light - p;
                let d2 = to_l.length_squared();
                let cos = (to_l.y / d2.sqrt()).max(0.0);
                ambient * kd + intensity / d2 * kd * cos
            } else {
                background
            };
            let got = frame.pixels[(y * w + x) as usize];
            for k in 0..3 {
                let (a, b) = (linear_to_srgb8(got[k]), linear_to_srgb8(expected[k]));
                assert!(
                    a.abs_diff(b) <= 1,
                    "pixel ({x},{y}) channel {k}: got {a}, expected {b}"
                );
            }
        }
    }
    assert!(lit > w * h / 2, "the plane should fill most of the frame");
}

/// `scene` by RT with hard shadows from `light`, 16x16 pixels through
/// `camera`, on a black background.
fn render_16(scene: &Scene, light: Vec3, camera: Camera) -> (Frame, RenderCounters) {
    let accel = BruteForce::new(scene.triangles.clone());
    let vis = HardShadows::new(&accel, vec![light]);
    let integrator = Integrator {
        scene,
        accel: &accel,
        vis: &vis,
        plan: &plan_effects(
            scene,
            camera.eye,
            &[],
            false,
            SoftReach::Within(0.0),
            &EffectsOverride::default(),
        ),
        camera,
        options: RenderOptions {
            spp: 1,
            max_depth: 0,
            background: Vec3::ZERO,
            region: Region::full(16, 16),
            primary: PrimaryRays::default(),
            light_visibility: false,
        },
    };
    integrator.render(&|_| {})
}

/// The same plane with a light below it: no light reaches the top side and
/// no shadow ray is cast for it.
#[test]
fn light_behind_the_surface_costs_no_shadow_ray() {
    let light = Vec3::new(0.0, -1.0, 0.0);
    let scene = plane_scene(4.0, light, Vec3::ONE, Vec3::ONE, Vec3::ZERO);
    let camera = Camera::look_at(Vec3::new(0.0, 3.0, 0.1), Vec3::ZERO, Vec3::Y, 40.0, 16, 16)
        .expect("camera");
    let (frame, counters) = render_16(&scene, light, camera);
    assert_eq!(counters.visibility.shadow_rays, 0);
    assert!(counters.lights_culled > 0);
    assert!(frame.pixels.iter().all(|p| *p == Vec3::ZERO));
}

/// The plane with smooth normals tilted away from a grazing light: the
/// geometric normal faces the light, the shading normal does not. A purely
/// specular material then gets no light at all: no diffuse term (clamped
/// by the shading normal) and no highlight past its terminator.
#[test]
fn no_highlight_past_the_shading_normals_terminator() {
    let light = Vec3::new(-40.0, 1.0, 0.0);
    let mut scene = plane_scene(4.0, light, Vec3::splat(1e3), Vec3::ZERO, Vec3::ZERO);
    // Tilted 30 degrees towards +x: a light low in -x is behind it.
    let tilted = Vec3::new(0.5, 0.75f32.sqrt(), 0.0);
    scene.normals = Some(vec![[tilted; 3]; 2]);
    scene.materials[0].ks = Vec3::ONE;
    scene.materials[0].shininess = 1.0;
    let camera = Camera::look_at(Vec3::new(2.0, 3.0, 0.1), Vec3::ZERO, Vec3::Y, 40.0, 16, 16)
        .expect("camera");
    let (frame, counters) = render_16(&scene, light, camera);
    assert_eq!(
        counters.lights_culled, 0,
        "the geometric normal faces the light"
    );
    assert!(
        frame.pixels.iter().all(|p| *p == Vec3::ZERO),
        "{:?}",
        &frame.pixels[..4]
    );
}

/// A wall on the plane x = 0 in a scene 550 units wide, lit from the front
/// with nothing in between: every pixel on the wall is fully lit. Self-hits
/// of shadow rays (acne) would darken some; the origin offset must follow
/// the coordinates' magnitude on every axis, not ulp(0) on the x axis.
#[test]
fn a_wall_at_zero_in_a_large_scene_has_no_shadow_acne() {
    use lightmesh_tests::{quad, scene, Part};
    use shading::pipeline::{
        make_visibility, prepare_scene, render_prepared, NoProgress, RenderJob,
    };

    for offset in [0.0f32, 1e4] {
        let o = Vec3::new(0.0, offset, offset);
        let wall = quad(
            o + Vec3::new(0.0, 0.0, 0.0),
            o + Vec3::new(0.0, 550.0, 0.0),
            o + Vec3::new(0.0, 550.0, 550.0),
            o + Vec3::new(0.0, 0.0, 550.0),
        );
        let s = scene(
            vec![Part::new("wall", wall)],
            &[(o + Vec3::new(300.0, 520.0, 250.0), Vec3::splat(1e5))],
            shading::CameraSpec {
                eye: o + Vec3::new(900.0, 275.0, 275.0),
                target: o + Vec3::new(0.0, 275.0, 275.0),
                up: Vec3::Y,
                vfov_deg: 30.0,
            },
            (96, 96),
        );
        let mut job = RenderJob::new("wall-at-zero");
        job.effects.no_occluder_proof = true;
        let prepared = prepare_scene(s, &job).expect("prepare");
        let vis = make_visibility(job.method, &prepared).expect("visibility");
        let (frame, counters) = render_prepared(&prepared, &vis, &NoProgress);
        assert!(counters.visibility.shadow_rays > 5000, "{counters:?}");
        let dark = frame.visibility.iter().filter(|&&v| v < 1.0).count();
        assert_eq!(dark, 0, "offset {offset}: {dark} pixels with shadow acne");
    }
}
