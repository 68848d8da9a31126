//! Spot lights and light ranges (glTF `KHR_lights_punctual`, scene-file
//! `direction`/`target`/`inner_angle`/`outer_angle`/`range`) through the
//! whole renderer: the image against glTF's falloffs written out here in
//! f64, the shadow work against the points the light reaches, LMM's
//! visibility against the same light without a cone, and the loaders.

use std::path::PathBuf;

use geometry::{Camera, Vec3};
use glam::DVec3;
use lightmesh_core::{Emission, LocalVisibility, Spot};
use lightmesh_tests::robust::{lmm, render_with};
use lightmesh_tests::{box_over_ground, quad, scene, Part, TempDir};
use shading::load::load_scene;
use shading::pipeline::Method;
use shading::render::Frame;
use shading::{CameraSpec, Material, Scene};

const KD: f32 = 0.8;
const INTENSITY: f32 = 6.0;

/// glTF's recommended falloffs, independently of `Emission`: the cone's
/// `saturate((cos - cos_outer) / (cos_inner - cos_outer))^2` and the
/// range's `saturate(1 - (d / range)^4)`.
fn gltf_factor(light: DVec3, axis: DVec3, inner: f64, outer: f64, range: f64, p: DVec3) -> f64 {
    let to = p - light;
    let d = to.length();
    let cos = axis.normalize().dot(to / d);
    let t = ((cos - outer.cos()) / (inner.cos() - outer.cos())).clamp(0.0, 1.0);
    let window = (1.0 - (d / range).powi(4)).clamp(0.0, 1.0);
    t * t * window
}

/// A wide ground plane at y = 0 seen from above, lit by `light` alone.
fn ground_scene(position: Vec3, emission: Emission, size: (u32, u32)) -> Scene {
    let h = 40.0;
    let ground = quad(
        Vec3::new(-h, 0.0, -h),
        Vec3::new(-h, 0.0, h),
        Vec3::new(h, 0.0, h),
        Vec3::new(h, 0.0, -h),
    );
    let part = Part {
        material: Material {
            name: "ground".into(),
            kd: Vec3::splat(KD),
            ..Material::default()
        },
        ..Part::new("ground", ground)
    };
    let mut s = scene(
        vec![part],
        &[(position, Vec3::splat(INTENSITY))],
        CameraSpec {
            eye: Vec3::new(1.0, 7.0, 3.0),
            target: AIM,
            up: Vec3::Y,
            vfov_deg: 35.0,
        },
        size,
    );
    s.lights[0].emission = emission;
    s
}

const LIGHT: Vec3 = Vec3::new(0.4, 3.0, -0.3);
const AIM: Vec3 = Vec3::new(1.4, 0.0, 0.8);
const INNER_DEG: f32 = 18.0;
const OUTER_DEG: f32 = 32.0;
const RANGE: f32 = 4.2;

fn the_spot() -> Emission {
    let spot = Spot::new(AIM - LIGHT, INNER_DEG.to_radians(), OUTER_DEG.to_radians());
    Emission::EVERYWHERE
        .with_spot(spot.expect("valid cone"))
        .with_range(RANGE)
        .expect("valid range")
}

/// Checks every pixel of `frame` (one sample at each pixel's centre)
/// against formula (1) with glTF's falloffs; returns how many pixels the
/// light surely reaches and how many it may reach (within 1e-3 radians
/// of the cone's edge or 1e-4 of the range).
fn check_against_formula(frame: &Frame, camera: &Camera, ambient: f32) -> (usize, usize) {
    let (l, axis) = (LIGHT.as_dvec3(), (AIM - LIGHT).as_dvec3());
    let (inner, outer) = (
        f64::from(INNER_DEG).to_radians(),
        f64::from(OUTER_DEG).to_radians(),
    );
    let (mut sure, mut maybe) = (0, 0);
    for y in 0..frame.height {
        for x in 0..frame.width {
            let ray = camera.ray(x as f32 + 0.5, y as f32 + 0.5);
            let (o, d) = (ray.origin.as_dvec3(), ray.dir.as_dvec3());
            let t = -o.y / d.y;
            assert!(t > 0.0, "pixel ({x},{y}) misses the ground");
            let p = o + d * t;
            let f = gltf_factor(l, axis, inner, outer, f64::from(RANGE), p);
            let to_l = l - p;
            let d2 = to_l.length_squared();
            let cos = to_l.y / d2.sqrt();
            let kd = f64::from(KD);
            let want = f64::from(ambient) * kd + f64::from(INTENSITY) * f * kd * cos / d2;
            let got = f64::from(frame.pixels[(y * frame.width + x) as usize].x);
            assert!(
                (got - want).abs() <= 2e-4 + 1e-4 * want,
                "pixel ({x},{y}) at {p:?}: got {got}, expected {want} (factor {f})"
            );
            let angle = axis
                .normalize()
                .dot(-to_l / d2.sqrt())
                .clamp(-1.0, 1.0)
                .acos();
            let dist = d2.sqrt();
            sure += usize::from(angle < outer - 1e-3 && dist < f64::from(RANGE) * (1.0 - 1e-4));
            maybe += usize::from(angle < outer + 1e-3 && dist < f64::from(RANGE) * (1.0 + 1e-4));
        }
    }
    (sure, maybe)
}

fn camera_of(s: &Scene) -> Camera {
    let c = s.camera.expect("camera");
    let (w, h) = (s.settings.width, s.settings.height);
    Camera::look_at(c.eye, c.target, c.up, c.vfov_deg, w, h).expect("camera")
}

/// RT under a spot light with a range: every pixel is formula (1) with
/// glTF's cone and range falloffs, and a shadow ray is cast exactly where
/// the light arrives (the cone's and the range's edges aside).
#[test]
fn a_spot_with_a_range_lights_the_ground_as_gltf_says_and_rays_go_only_where_it_shines() {
    let s = ground_scene(LIGHT, the_spot(), (64, 48));
    let camera = camera_of(&s);
    let ambient = s.ambient.x;
    let (frame, c) = render_with(s, Method::Rt, |_| {});
    let (sure, maybe) = check_against_formula(&frame, &camera, ambient);
    let pixels = (frame.width * frame.height) as usize;
    assert!(
        sure > pixels / 10 && maybe < pixels * 9 / 10,
        "{sure} / {maybe} of {pixels}: the cone should cover part of the view"
    );
    let rays = c.visibility.shadow_rays as usize;
    assert!(
        (sure..=maybe).contains(&rays),
        "{rays} shadow rays for {sure} to {maybe} reached pixels"
    );
    assert_eq!(c.lights_culled as usize, pixels - rays);
}

/// LMM on the box over the ground, its light made a spot, beside a second
/// light that shines everywhere: the spot's visibility is the point
/// light's where the spot shines, exactly (the same sets), and 0
/// elsewhere; the other light's is unchanged; and the light points cast
/// no ray towards the spot where it cannot be read.
#[test]
fn lmm_under_a_spot_is_the_point_lights_visibility_where_it_shines() {
    let render = |emission: Emission| {
        let mut s = box_over_ground((48, 48));
        s.lights[0].emission = emission;
        let mut other = s.lights[0].clone();
        other.position = Vec3::new(-1.5, 3.5, 1.0);
        other.emission = Emission::EVERYWHERE;
        s.lights.push(other);
        render_with(s, lmm(40, 2.0, LocalVisibility::Ct), |job| {
            job.light_visibility = true
        })
    };
    let light = Vec3::new(0.5, 4.0, 0.3);
    // Aimed at the occluder's shadow edge, so the cone holds penumbra.
    let spot = Spot::new(
        Vec3::new(1.2, 0.0, 0.3) - light,
        8f32.to_radians(),
        22f32.to_radians(),
    );
    let (point, pc) = render(Emission::EVERYWHERE);
    let (cone, cc) = render(Emission::EVERYWHERE.with_spot(spot.expect("valid")));
    let (mut inside, mut outside, mut penumbra) = (0, 0, 0);
    let pairs = cone
        .light_visibility
        .chunks_exact(2)
        .zip(point.light_visibility.chunks_exact(2));
    for (k, (v, w)) in pairs.enumerate() {
        assert_eq!(
            v[1], w[1],
            "pixel {k}: the other light's visibility changed"
        );
        let (v, w) = (v[0], w[0]);
        if v == 0.0 && w > 0.0 {
            outside += 1;
            continue;
        }
        assert_eq!(
            v, w,
            "pixel {k}: {v} under the spot, {w} under the point light"
        );
        inside += usize::from(v > 0.0);
        penumbra += usize::from(v > 0.0 && v < 1.0);
    }
    assert!(
        inside > 100 && outside > 100 && penumbra > 10,
        "{inside} lit, {outside} outside, {penumbra} in penumbra"
    );
    // Nearly the same sets (the other light needs all those it faces) ...
    assert!(cc.visibility.sets <= pc.visibility.sets);
    // ... but fewer rays: none from light points the spot cannot reach.
    let (spot_rays, point_rays) = (cc.visibility.shadow_rays, pc.visibility.shadow_rays);
    assert!(
        spot_rays * 10 < point_rays * 9,
        "{spot_rays} shadow rays under the spot, {point_rays} without"
    );
}

/// A glTF file with a ground mesh and a spot light on a rotated node: the
/// node's -Z is the axis, and the render is formula (1) with the cone.
fn write_spot_gltf(tmp: &TempDir, light_json: &str, node_extra: &str) -> PathBuf {
    let h = 40.0f32;
    let mut bin = Vec::new();
    for c in [-h, 0.0, -h, -h, 0.0, h, h, 0.0, h, h, 0.0, -h] {
        bin.extend(c.to_le_bytes());
    }
    for i in [0u16, 1, 2, 0, 2, 3] {
        bin.extend(i.to_le_bytes());
    }
    tmp.write("spot.bin", &bin);
    // The node's rotation takes -Z to the spot's axis; its translation is
    // the light's position.
    let axis = (AIM - LIGHT).normalize();
    let q = glam::Quat::from_rotation_arc(Vec3::NEG_Z, axis);
    let json = format!(
        r#"{{
  "asset": {{"version": "2.0"}},
  "extensionsUsed": ["KHR_lights_punctual"],
  "extensions": {{"KHR_lights_punctual": {{"lights": [{light_json}]}}}},
  "buffers": [{{"uri": "spot.bin", "byteLength": 60}}],
  "bufferViews": [
    {{"buffer": 0, "byteOffset": 0, "byteLength": 48}},
    {{"buffer": 0, "byteOffset": 48, "byteLength": 12}}
  ],
  "accessors": [
    {{"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3", "min": [-40, 0, -40], "max": [40, 0, 40]}},
    {{"bufferView": 1, "componentType": 5123, "count": 6, "type": "SCALAR"}}
  ],
  "materials": [{{"pbrMetallicRoughness": {{"baseColorFactor": [{KD}, {KD}, {KD}, 1], "metallicFactor": 0}}}}],
  "meshes": [{{"primitives": [{{"attributes": {{"POSITION": 0}}, "indices": 1, "material": 0}}]}}],
  "nodes": [
    {{"mesh": 0}},
    {{"name": "lamp", "translation": [{}, {}, {}], "rotation": [{}, {}, {}, {}]{node_extra},
      "extensions": {{"KHR_lights_punctual": {{"light": 0}}}}}}
  ],
  "scenes": [{{"nodes": [0, 1]}}]
}}"#,
        LIGHT.x, LIGHT.y, LIGHT.z, q.x, q.y, q.z, q.w
    );
    tmp.write("spot.gltf", json)
}

fn spot_json(inner: f32, outer: f32, range: &str) -> String {
    format!(
        r#"{{"type": "spot", "color": [1, 1, 1], "intensity": {INTENSITY}{range},
            "spot": {{"innerConeAngle": {inner}, "outerConeAngle": {outer}}}}}"#
    )
}

#[test]
fn a_gltf_spot_light_shines_down_its_nodes_minus_z_with_its_range() {
    let tmp = TempDir::new("gltf-spot");
    let light = spot_json(
        INNER_DEG.to_radians(),
        OUTER_DEG.to_radians(),
        &format!(r#", "range": {RANGE}"#),
    );
    let path = write_spot_gltf(&tmp, &light, "");
    let mut s = load_scene(&path).expect("loads");
    assert!(
        s.warnings.iter().all(|w| !w.contains("spot")),
        "{:?}",
        s.warnings
    );
    let e = s.lights[0].emission;
    let spot = e.spot().expect("a spot");
    assert!(
        (spot.axis() - (AIM - LIGHT).normalize()).length() < 1e-5,
        "{:?}",
        spot.axis()
    );
    assert_eq!(e.range(), Some(RANGE));
    // Rendered as the scene-file test's spot: the camera of that test.
    let reference = ground_scene(LIGHT, the_spot(), (48, 36));
    s.camera = reference.camera;
    s.settings = reference.settings.clone();
    s.ambient = reference.ambient;
    // glTF's dielectric highlight (ks 0.04) set aside: formula (1) here
    // is the diffuse term alone.
    for m in &mut s.materials {
        m.ks = Vec3::ZERO;
    }
    let camera = camera_of(&s);
    let ambient = s.ambient.x;
    let (frame, _) = render_with(s, Method::Rt, |_| {});
    check_against_formula(&frame, &camera, ambient);
}

#[test]
fn impossible_gltf_spots_and_ranges_are_mended_or_skipped_with_a_warning() {
    let tmp = TempDir::new("gltf-spot-bad");
    let warned = |light: &str, node: &str| {
        let s = load_scene(&write_spot_gltf(&tmp, light, node)).expect("loads");
        (s.lights.clone(), s.warnings.join("\n"))
    };
    // Inner past outer: brought into order, and said.
    let (lights, w) = warned(&spot_json(0.9, 0.5, ""), "");
    assert_eq!(
        lights[0].emission.spot().expect("spot").angles(),
        (0.5, 0.5)
    );
    assert!(
        w.contains("light `lamp`: spot cone angles inner 0.9 and outer 0.5"),
        "{w}"
    );
    // Outer past a right angle: clamped to it.
    let (lights, w) = warned(&spot_json(0.2, 2.0, ""), "");
    let (_, outer) = lights[0].emission.spot().expect("spot").angles();
    assert_eq!(outer, std::f32::consts::FRAC_PI_2);
    assert!(w.contains("used as 0.2 and 1.5707"), "{w}");
    // An outer angle past f32 (JSON's 1e39) is a right angle too.
    let huge =
        spot_json(0.2, 0.5, "").replace("\"outerConeAngle\": 0.5", "\"outerConeAngle\": 1e39");
    let (lights, _) = warned(&huge, "");
    let (_, outer) = lights[0].emission.spot().expect("spot").angles();
    assert_eq!(outer, std::f32::consts::FRAC_PI_2);
    // A cone of no angle lights nothing: skipped, and said.
    let (lights, w) = warned(&spot_json(0.0, 0.0, ""), "");
    assert!(lights.iter().all(|l| l.name != "lamp"), "{lights:?}");
    assert!(
        w.contains("light `lamp`: the spot cone's angles") && w.contains("the light is skipped"),
        "{w}"
    );
    // A node scaled to nothing has no axis: the spot is skipped.
    let (lights, w) = warned(&spot_json(0.1, 0.5, ""), r#", "scale": [0, 0, 0]"#);
    assert!(lights.iter().all(|l| l.name != "lamp"), "{lights:?}");
    assert!(
        w.contains("light `lamp`: the spot direction") && w.contains("the light is skipped"),
        "{w}"
    );
    // A range of 0: ignored, and said.
    let (lights, w) = warned(&spot_json(0.1, 0.5, r#", "range": 0"#), "");
    assert_eq!(lights[0].emission.range(), None);
    assert!(
        w.contains("light `lamp`: the range 0 is not a positive finite distance: it is ignored"),
        "{w}"
    );
}

/// A scene file that places a glTF file holding a spot: the spot turns
/// with the mesh, and its range scales with it.
#[test]
fn a_placed_mesh_files_spot_turns_and_its_range_scales_with_it() {
    let tmp = TempDir::new("placed-spot");
    let light = spot_json(0.1, 0.5, r#", "range": 2"#);
    write_spot_gltf(&tmp, &light, "");
    let p = tmp.write(
        "placed.toml",
        "[[mesh]]\nfile = \"spot.gltf\"\nrotate = [0, 90, 0]\nscale = 3\n",
    );
    let s = load_scene(&p).expect("loads");
    let spot = s.lights[0].emission.spot().expect("spot");
    let want = glam::Quat::from_rotation_y(90f32.to_radians()) * (AIM - LIGHT).normalize();
    assert!(
        (spot.axis() - want).length() < 1e-5,
        "{:?} vs {want:?}",
        spot.axis()
    );
    assert_eq!(spot.angles(), (0.1, 0.5));
    let range = s.lights[0].emission.range().expect("range");
    assert!((range - 6.0).abs() < 1e-5, "{range}");
}
