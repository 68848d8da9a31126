//! Textured images against values computed independently: the texel a
//! pixel's hit point lands in, by ray-plane intersection, and the mean of
//! a texture seen from far away.

use std::sync::Arc;

use geometry::{Camera, Triangles, Vec3};
use glam::Vec2;
use lightmesh_tests::render_rt;
use shading::effects::{plan_effects, EffectsOverride, EffectsPlan, SoftReach};
use shading::output::linear_to_srgb8;
use shading::render::Frame;
use shading::texture::{Filter, Texture, TextureMap};
use shading::{Material, Object, PointLight, RenderSettings, Scene};

/// The sRGB decoding of an 8-bit value, written out (not the renderer's
/// table).
fn srgb_to_linear(v: u8) -> f32 {
    let c = f32::from(v) / 255.0;
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// A square of side 2 `half` in the plane z = 0 facing +z, with texture
/// coordinates (0, 0) at its top-left corner (-half, half) and (`reps`,
/// `reps`) at its bottom right, lit by one light.
fn quad(half: f32, reps: f32, kd: Vec3, map: TextureMap, light: Vec3) -> Scene {
    let p = [
        Vec3::new(-half, half, 0.0),
        Vec3::new(half, half, 0.0),
        Vec3::new(half, -half, 0.0),
        Vec3::new(-half, -half, 0.0),
    ];
    let uv = [
        Vec2::new(0.0, 0.0),
        Vec2::new(reps, 0.0),
        Vec2::new(reps, reps),
        Vec2::new(0.0, reps),
    ];
    let tris = vec![[p[0], p[3], p[2]], [p[0], p[2], p[1]]];
    Scene {
        source: "textured-quad".into(),
        triangles: Triangles::new(tris.clone()),
        normals: None,
        uvs: Some(vec![[uv[0], uv[3], uv[2]], [uv[0], uv[2], uv[1]]]),
        colors: None,
        material_of: vec![0, 0],
        object_of: vec![0, 0],
        materials: vec![Material {
            kd,
            kd_map: Some(map),
            ..Material::default()
        }],
        objects: vec![Object {
            name: "quad".into(),
            triangles: 0..2,
            closed: geometry::check_closed(&tris),
        }],
        lights: vec![PointLight {
            name: "key".into(),
            position: light,
            intensity: Vec3::splat(40.0),
            emission: lightmesh_core::Emission::EVERYWHERE,
            shadow: shading::effects::ShadowMode::Auto,
        }],
        camera: None,
        ambient: Vec3::splat(0.05),
        settings: RenderSettings::default(),
        warnings: vec![],
    }
}

fn render(scene: &Scene, camera: Camera, forced: &EffectsOverride) -> (Frame, EffectsPlan) {
    render_rt(scene, camera, 1, Vec3::ZERO, forced)
}

/// Formula (1) at `p` on the quad for diffuse reflectance `kd`.
fn expected(scene: &Scene, p: Vec3, kd: Vec3) -> Vec3 {
    let light = &scene.lights[0];
    let to_l = light.position - p;
    let d2 = to_l.length_squared();
    let cos = (to_l.z / d2.sqrt()).max(0.0);
    scene.ambient * kd + light.intensity / d2 * kd * cos
}

/// Where the camera ray of pixel (x, y) meets the plane z = 0.
fn hit(camera: &Camera, x: u32, y: u32) -> Vec3 {
    let ray = camera.ray(x as f32 + 0.5, y as f32 + 0.5);
    let t = -ray.origin.z / ray.dir.z;
    ray.origin + t * ray.dir
}

fn assert_close_srgb(got: Vec3, want: Vec3, what: &str) {
    for k in 0..3 {
        let (a, b) = (linear_to_srgb8(got[k]), linear_to_srgb8(want[k]));
        assert!(
            a.abs_diff(b) <= 1,
            "{what} channel {k}: got {a}, expected {b}"
        );
    }
}

/// Four texels of different colours, magnified with `nearest`: each pixel
/// is formula (1) with k_d times the texel its hit point lies in, found
/// from the hit point alone. With `--effects textures=off` the same scene
/// renders its plain k_d.
#[test]
fn a_magnified_texture_gives_each_pixel_the_texel_it_lands_in() {
    let texels = [
        [255, 0, 0, 255],
        [0, 255, 0, 255],
        [0, 0, 255, 255],
        [200, 200, 40, 255],
    ];
    let texture = Texture::from_rgba8("quad", 2, 2, texels.to_vec()).expect("texture");
    let map = TextureMap {
        magnify: Filter::Nearest,
        ..TextureMap::new(Arc::new(texture))
    };
    let kd = Vec3::new(0.9, 0.8, 0.7);
    let scene = quad(1.0, 1.0, kd, map, Vec3::new(0.5, 0.3, 3.0));
    let (w, h) = (48, 40);
    let camera = Camera::look_at(Vec3::new(0.2, -0.1, 3.0), Vec3::ZERO, Vec3::Y, 50.0, w, h)
        .expect("camera");
    let (frame, plan) = render(&scene, camera, &EffectsOverride::default());
    assert!(plan.textures_sampled);
    assert_eq!(plan.textures, 1);
    let (plain, off) = render(
        &scene,
        camera,
        &EffectsOverride {
            textures: Some(false),
            ..EffectsOverride::default()
        },
    );
    assert!(!off.textures_sampled);
    let mut checked = [0; 4];
    for y in 0..h {
        for x in 0..w {
            let p = hit(&camera, x, y);
            let k = (y * w + x) as usize;
            if p.x.abs() >= 1.0 || p.y.abs() >= 1.0 {
                assert_eq!(frame.pixels[k], Vec3::ZERO, "({x},{y}) misses the quad");
                continue;
            }
            // u along +x, v down from the top edge; skip pixels at a
            // texel edge, where rounding decides.
            let (u, v) = ((p.x + 1.0) / 2.0, (1.0 - p.y) / 2.0);
            if (u - 0.5).abs() < 0.01 || (v - 0.5).abs() < 0.01 {
                continue;
            }
            let i = usize::from(u >= 0.5) + 2 * usize::from(v >= 0.5);
            let texel = Vec3::from_array(
                texels[i][..3]
                    .try_into()
                    .map(|c: [u8; 3]| c.map(srgb_to_linear))
                    .expect("rgb"),
            );
            assert_close_srgb(
                frame.pixels[k],
                expected(&scene, p, kd * texel),
                &format!("({x},{y})"),
            );
            assert_close_srgb(
                plain.pixels[k],
                expected(&scene, p, kd),
                &format!("plain ({x},{y})"),
            );
            checked[i] += 1;
        }
    }
    assert!(
        checked.iter().all(|&n| n > 50),
        "every texel seen: {checked:?}"
    );
}

/// A checkerboard of single black and white texels, repeated 8 times over
/// a quad seen from so far that a pixel covers dozens of texels: each
/// pixel is the board's mean (half of white in linear light), within a
/// few percent. Without mip levels the same pixels alias to black or
/// white, so the cone's footprint is what makes the difference.
#[test]
fn a_distant_checkerboard_renders_as_its_mean() {
    let n = 64;
    let texels = (0..n * n)
        .map(|i| {
            let v = if (i % n + i / n) % 2 == 0 { 0 } else { 255 };
            [v, v, v, 255]
        })
        .collect();
    let texture = Arc::new(Texture::from_rgba8("checker", n, n, texels).expect("texture"));
    let kd = Vec3::ONE;
    let eye = Vec3::new(0.0, 0.0, 12.0);
    let camera = Camera::look_at(eye, Vec3::ZERO, Vec3::Y, 30.0, 32, 32).expect("camera");
    let mut aliased = 0;
    let mut inside = 0;
    for mipmaps in [true, false] {
        let map = TextureMap {
            mipmaps,
            minify: Filter::Nearest,
            ..TextureMap::new(texture.clone())
        };
        let scene = quad(2.0, 8.0, kd, map, eye);
        let (frame, _) = render(&scene, camera, &EffectsOverride::default());
        for y in 0..32 {
            for x in 0..32 {
                let p = hit(&camera, x, y);
                if p.x.abs() >= 1.9 || p.y.abs() >= 1.9 {
                    continue;
                }
                let got = frame.pixels[(y * 32 + x) as usize].x;
                let mean = expected(&scene, p, Vec3::splat(0.5)).x;
                if mipmaps {
                    inside += 1;
                    assert!(
                        (got / mean - 1.0).abs() < 0.05,
                        "({x},{y}): {got} against mean {mean}"
                    );
                } else if (got / mean - 1.0).abs() > 0.5 {
                    aliased += 1;
                }
            }
        }
    }
    assert!(inside > 200, "{inside} pixels on the board");
    assert!(
        aliased > inside / 2,
        "only {aliased} of {inside} aliased without mip levels"
    );
}

/// The plan's "textures" line: how many are read and their memory, or why
/// none is.
#[test]
fn the_plan_says_which_textures_are_read_or_why_none_is() {
    let texture = Texture::from_rgba8("t", 4, 4, vec![[9, 9, 9, 255]; 16]).expect("texture");
    let map = TextureMap::new(Arc::new(texture));
    let scene = quad(1.0, 1.0, Vec3::ONE, map, Vec3::Z);
    let line = |scene: &Scene, forced: &EffectsOverride| {
        let plan = plan_effects(scene, Vec3::Z, &[], false, SoftReach::Within(0.0), forced);
        let lines = plan.describe(scene, None);
        lines
            .into_iter()
            .find(|l| l.starts_with("textures:"))
            .expect("a textures line")
    };
    let none = EffectsOverride::default();
    // 4x4, 2x2 and 1x1 levels of 4 bytes.
    assert_eq!(
        line(&scene, &none),
        "textures: 1 sampled (84 bytes with their mip levels)"
    );
    let off = EffectsOverride {
        textures: Some(false),
        ..none
    };
    assert_eq!(line(&scene, &off), "textures: none sampled (textures=off)");
    let bare = Scene {
        uvs: None,
        ..scene.clone()
    };
    assert_eq!(
        line(&bare, &none),
        "textures: none sampled (no textured triangle has texture coordinates)"
    );
    let mut plain = scene.clone();
    plain.materials[0].kd_map = None;
    assert_eq!(
        line(&plain, &none),
        "textures: none sampled (no material has one)"
    );
}

/// Vertex colours multiply k_d, interpolated over each triangle: with
/// colours that are an affine function of position, every pixel is
/// formula (1) with k_d times that function at its hit point, whichever
/// triangle it lands in. They combine with a texture by multiplying too.
#[test]
fn vertex_colours_interpolate_over_the_surface() {
    let colour = |p: Vec3| Vec3::new(0.5 + 0.4 * p.x, 0.5 + 0.4 * p.y, 0.3);
    let white = Texture::from_rgba8("white", 1, 1, vec![[255, 255, 255, 255]]).expect("texture");
    let grey = Texture::from_rgba8("grey", 1, 1, vec![[128, 128, 128, 255]]).expect("texture");
    let (w, h) = (40, 40);
    let camera =
        Camera::look_at(Vec3::new(0.1, 0.2, 3.0), Vec3::ZERO, Vec3::Y, 50.0, w, h).expect("camera");
    for (texture, scale) in [(white, 1.0), (grey, srgb_to_linear(128))] {
        let kd = Vec3::new(0.9, 0.8, 0.7);
        let mut scene = quad(
            1.0,
            1.0,
            kd,
            TextureMap::new(Arc::new(texture)),
            Vec3::new(0.5, 0.3, 3.0),
        );
        let tris = scene.triangles.as_slice().to_vec();
        scene.colors = Some(tris.iter().map(|t| t.map(colour)).collect());
        let (frame, plan) = render(&scene, camera, &EffectsOverride::default());
        assert_eq!(plan.coloured_triangles, 2);
        let mut checked = 0;
        for y in 0..h {
            for x in 0..w {
                let p = hit(&camera, x, y);
                if p.x.abs() >= 0.99 || p.y.abs() >= 0.99 {
                    continue;
                }
                let got = frame.pixels[(y * w + x) as usize];
                let want = expected(&scene, p, kd * colour(p) * scale);
                assert_close_srgb(got, want, &format!("({x},{y}) scale {scale}"));
                checked += 1;
            }
        }
        assert!(checked > 400, "{checked} pixels on the quad");
    }
}
