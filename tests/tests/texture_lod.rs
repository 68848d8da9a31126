//! The scale of texture level of detail, pinned by geometry alone.
//!
//! A quad of vertical stripes is seen from a distance chosen so that a
//! pixel's footprint is known in advance: the camera's pixel angle
//! (2 tan(vfov / 2) / height, from the camera's definition), times the
//! distance, times the texels per world unit the quad's texture
//! coordinates give it. Mip levels blend between log2 of that footprint's
//! two neighbouring integers, and the stripes are made so that the levels
//! read very differently: a few keep full contrast and the next is flat
//! grey. So the contrast across the image says which levels were read, and
//! a level of detail off by two levels (a cone 4 times too wide or too
//! narrow) changes it from about half to all or nothing.
//!
//! The stripe texture is 8x8 texels, columns 0..4 black and 4..8 white.
//! Its box-filtered mip chain (2x2 means in linear light, worked out by
//! hand): level 1 is 4 texels wide, black black white white; level 2 is 2
//! texels wide, black white; level 3 is one texel, the mean of black and
//! white (0.5 in linear light, stored as the nearest 8-bit sRGB value, so
//! within 0.01 of it). Levels 0 to 2 reach 0 and 1 at texel centres, and
//! level 3 is flat: a footprint of 2^2.5 texels blends level 2 and level 3
//! half and half, so it reads 0.5 * (bilinear level 2) + 0.5 * 0.5, a
//! triangle wave between 0.25 and 0.75.
//!
//! The scenes are lit by ambient light alone (A = 1, no point light, k_d's
//! material factor 1), so formula (1) makes every pixel the texture's value
//! there: what the texture reads is measured directly, with no light
//! falloff or cosine to divide out.

use std::sync::Arc;

use geometry::{Camera, Triangles, Vec3};
use glam::Vec2;
use lightmesh_tests::render_rt;
use shading::effects::EffectsOverride;
use shading::render::Frame;
use shading::texture::{Texture, TextureMap};
use shading::{Material, Object, RenderSettings, Scene};

/// Vertical field of view: narrow, so every ray meets the facing quad
/// almost square on (cos > 0.99) and its distance to it is within 1 % of
/// the quad's distance.
const VFOV_DEG: f64 = 10.0;
/// Image side in pixels: 64 columns give 64 phases of the stripes (and 64
/// rows 4096 jittered pixels at 4 samples), so the image's extremes are
/// near the texture's.
const SIDE: u32 = 64;
/// Half the side of the striped quad, in world units.
const HALF: f32 = 1.0;
/// Repetitions of the 8-texel texture across the quad's side.
const REPS: f32 = 48.0;
/// Texels of level 0 a world unit: 8 texels per repetition, `REPS`
/// repetitions over the side `2 * HALF`.
const TEXELS_PER_UNIT: f64 = 8.0 * REPS as f64 / (2.0 * HALF as f64);

/// The angle between neighbouring pixels' rays at the image centre, from
/// the pinhole camera's definition (an image plane at distance 1 spans
/// 2 tan(vfov / 2) over the image's height).
fn pixel_angle() -> f64 {
    2.0 * (0.5 * VFOV_DEG.to_radians()).tan() / f64::from(SIDE)
}

/// The distance at which a pixel's cone (one sample a pixel) is `2^lod`
/// level-0 texels wide on a quad facing the camera.
fn distance_for_lod(lod: f64) -> f32 {
    (lod.exp2() / (pixel_angle() * TEXELS_PER_UNIT)) as f32
}

/// The 8x8 stripe texture: columns 0..4 black, 4..8 white.
fn stripes() -> Arc<Texture> {
    let texels = (0..64)
        .map(|i| {
            let v = if i % 8 < 4 { 0 } else { 255 };
            [v, v, v, 255]
        })
        .collect();
    Arc::new(Texture::from_rgba8("stripes", 8, 8, texels).expect("texture"))
}

/// The striped quad's corners: top left, top right, bottom right, bottom
/// left of the square of side `2 * HALF` in the plane z = 0, facing +z,
/// its texture coordinates (0, 0) at the top left and (`REPS`, `REPS`) at
/// the bottom right (the stripes run along y).
fn quad_corners() -> [Vec3; 4] {
    [
        Vec3::new(-HALF, HALF, 0.0),
        Vec3::new(HALF, HALF, 0.0),
        Vec3::new(HALF, -HALF, 0.0),
        Vec3::new(-HALF, -HALF, 0.0),
    ]
}

/// A scene of the striped quad with corners `p` (in [`quad_corners`]'
/// order, possibly moved), and optionally a second quad `mirror` (corners
/// in order around it) of a perfect mirror: k_r = 1, k_d = 0. Ambient
/// light 1, no point light.
fn scene(p: [Vec3; 4], mirror: Option<[Vec3; 4]>) -> Scene {
    let uv = [
        Vec2::new(0.0, 0.0),
        Vec2::new(REPS, 0.0),
        Vec2::new(REPS, REPS),
        Vec2::new(0.0, REPS),
    ];
    let quad = vec![[p[0], p[3], p[2]], [p[0], p[2], p[1]]];
    let mut tris = quad.clone();
    let mut uvs = vec![[uv[0], uv[3], uv[2]], [uv[0], uv[2], uv[1]]];
    let mut material_of = vec![0, 0];
    let mut object_of = vec![0, 0];
    let mut objects = vec![Object {
        name: "stripes".into(),
        triangles: 0..2,
        closed: geometry::check_closed(&quad),
    }];
    if let Some(m) = mirror {
        let glass = vec![[m[0], m[1], m[2]], [m[0], m[2], m[3]]];
        tris.extend_from_slice(&glass);
        uvs.extend([[Vec2::ZERO; 3]; 2]);
        material_of.extend([1, 1]);
        object_of.extend([1, 1]);
        objects.push(Object {
            name: "mirror".into(),
            triangles: 2..4,
            closed: geometry::check_closed(&glass),
        });
    }
    Scene {
        source: "striped-quad".into(),
        triangles: Triangles::new(tris),
        normals: None,
        uvs: Some(uvs),
        colors: None,
        material_of,
        object_of,
        materials: vec![
            Material {
                kd: Vec3::ONE,
                kd_map: Some(TextureMap::new(stripes())),
                ..Material::default()
            },
            Material {
                name: "mirror".into(),
                kd: Vec3::ZERO,
                kr: Vec3::ONE,
                ..Material::default()
            },
        ],
        objects,
        lights: vec![],
        camera: None,
        ambient: Vec3::ONE,
        settings: RenderSettings::default(),
        warnings: vec![],
    }
}

/// The camera at `eye` looking down -z, `SIDE` x `SIDE` pixels.
fn camera(eye: Vec3) -> Camera {
    Camera::look_at(eye, eye - Vec3::Z, Vec3::Y, VFOV_DEG as f32, SIDE, SIDE).expect("camera")
}

/// `scene` by RT with hard shadows, `spp` samples a pixel, reflection to
/// the depth the plan sets.
fn render(scene: &Scene, camera: Camera, spp: u32) -> Frame {
    let (frame, plan) = render_rt(
        scene,
        camera,
        spp,
        Vec3::splat(-1.0),
        &EffectsOverride::default(),
    );
    assert!(plan.textures_sampled);
    frame
}

/// What the texture read in each pixel (k_d, with A = 1 and no light),
/// after checking that every pixel saw the stripes (not the background,
/// which is -1) in grey.
fn kd_values(frame: &Frame) -> Vec<f32> {
    frame
        .pixels
        .iter()
        .enumerate()
        .map(|(k, p)| {
            let (x, y) = (k as u32 % SIDE, k as u32 / SIDE);
            assert!(
                p.x >= 0.0 && (p.x - p.y).abs() < 1e-6 && (p.x - p.z).abs() < 1e-6,
                "({x},{y}) is not on the stripes: {p}"
            );
            p.x
        })
        .collect()
}

/// Smallest, largest and mean value.
fn spread(values: &[f32]) -> (f32, f32, f32) {
    let min = values.iter().copied().fold(f32::INFINITY, f32::min);
    let max = values.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let mean = values.iter().sum::<f32>() / values.len() as f32;
    (min, max, mean)
}

/// The eye of the direct view: on the quad's axis, at the distance where
/// a one-sample pixel's cone is 2^2.5 level-0 texels wide.
fn direct_eye() -> Vec3 {
    Vec3::new(0.0, 0.0, distance_for_lod(2.5))
}

/// The band of contrast (max - min of k_d over the image) that a level of
/// detail of 2.5 gives, and no level two away from it does: at lod 2.5,
/// half level 2 (0 to 1 at its texel centres) and half level 3 (flat), so
/// values in [0.25, 0.75], and the 64 columns sample the stripes at 64
/// phases (a pixel is 2^2.5 / 4 = 1.41 level-2 texels wide, an irrational
/// step, so the phases spread over the texel), which reach within a few
/// hundredths of both ends: about 0.49. At lod 0.5 (levels 0 and 1, both
/// wide stripes) the contrast is 1; at 4.5 (past level 3, the last) it is
/// 0. Even one level away is outside: 1.5 gives about 0.99, 3.5 gives 0.
/// Between levels 2 and 3 the contrast is about 3 - lod, so the band takes
/// lod 2.25 to 2.75: a cone within a factor 2^0.25 = 1.19 of the right one
/// (the off-axis rays' longer paths and slant add 1.5 % at the corners).
const HALF_CONTRAST: std::ops::RangeInclusive<f32> = 0.25..=0.75;

/// The texture module's mip levels are what the module doc says: level 2
/// (a footprint of 4 texels) still reaches black and white at its texel
/// centres, level 3 (8 texels) is the mean everywhere, 2^2.5 texels the
/// half-and-half blend. The other tests' expectations rest on this.
#[test]
fn stripe_levels_keep_their_contrast_down_to_level_2_and_level_3_is_flat() {
    let map = TextureMap::new(stripes());
    // Level 2 has texel centres at u = 0.25 (black) and 0.75 (white).
    let at = |u: f32, texels: f32| map.sample(Vec2::new(u, 0.3), texels).x;
    assert_eq!(at(0.25, 4.0), 0.0);
    assert_eq!(at(0.75, 4.0), 1.0);
    for u in [0.0, 0.1, 0.25, 0.5, 0.75, 0.9] {
        assert!((at(u, 8.0) - 0.5).abs() < 0.01, "level 3 at {u}");
        assert!((at(u, 64.0) - 0.5).abs() < 0.01, "past level 3 at {u}");
    }
    let blend = 2.5f32.exp2();
    assert!((at(0.25, blend) - 0.25).abs() < 0.01);
    assert!((at(0.75, blend) - 0.75).abs() < 0.01);
}

/// The quad faces the camera at the distance D where the pixel angle
/// (2 tan 5 deg / 64) times D times the 192 texels a unit the quad's
/// coordinates give it is 2^2.5 texels: the level of detail is 2.5 and the
/// image's contrast is about half (see [`HALF_CONTRAST`]). The expectation
/// comes from the camera's definition and the quad's size and coordinates,
/// not from the renderer's cone code; a cone 4 times too wide (lod 4.5,
/// flat) or too narrow (lod 0.5, full contrast) falls outside the band.
#[test]
fn a_facing_quad_reads_the_mip_levels_its_distance_and_pixel_angle_give() {
    let eye = direct_eye();
    let frame = render(&scene(quad_corners(), None), camera(eye), 1);
    let (min, max, mean) = spread(&kd_values(&frame));
    assert!(
        HALF_CONTRAST.contains(&(max - min)),
        "contrast {} (min {min}, max {max}) at distance {}: about 0.49 expected \
         for lod 2.5; 1 would be lod <= 2, 0 lod >= 3",
        max - min,
        eye.z
    );
    // The stripes' mean: the values are the texture's, not scaled.
    assert!((mean - 0.5).abs() < 0.05, "mean {mean}");
}

/// Four samples a pixel in the same view: a sample's cone is half a
/// pixel's width (the pixel angle over sqrt(4)), so its footprint is
/// 2^1.5 texels, lod 1.5: levels 1 and 2, whose samples range over the
/// full 0 to 1. Without that narrowing the samples stay at lod >= 2.5,
/// where every sample lies in [0.25, 0.75] (the half-and-half blend of a
/// level of 0..1 and the flat 0.5, or flatter), so no average of them,
/// however the samples are jittered, leaves that range. With it, some of
/// the 4096 pixels have all four samples near black or near white (about
/// 6 % of them fall outside [0.2, 0.8], by simulating uniform jitter in
/// each of the 2x2 strata against the level values above; 280 in this
/// render, with a contrast of 0.90). So the test asks for a contrast
/// beyond 0.6 and for at least 1 % of the pixels outside [0.2, 0.8], both
/// impossible without narrowing. A cone 4 times too wide (lod 3.5, flat)
/// fails too; 4 times too narrow (lod -0.5, level 0) is not told apart
/// here from the right one (the 4-sample average gives both a contrast
/// near 1), but the one-sample test catches it.
#[test]
fn four_samples_a_pixel_narrow_each_samples_footprint_by_half() {
    let frame = render(&scene(quad_corners(), None), camera(direct_eye()), 4);
    let values = kd_values(&frame);
    let (min, max, mean) = spread(&values);
    let outside = values
        .iter()
        .filter(|&&v| !(0.2..=0.8).contains(&v))
        .count();
    assert!(
        max - min > 0.6,
        "contrast {} (min {min}, max {max}): at most 0.5 without narrowing",
        max - min
    );
    assert!(
        outside >= values.len() / 100,
        "{outside} of {} pixels outside [0.2, 0.8]: none without narrowing, about 6 % with",
        values.len()
    );
    assert!((mean - 0.5).abs() < 0.05, "mean {mean}");
}

/// The direct view's quad seen in a flat mirror: the eye stays where it
/// was, a mirror at 45 degrees half way to the quad's old place (the plane
/// x + z = D / 2) turns the rays towards +x, and the quad is moved to its
/// mirror image (x = D / 2, facing the mirror), so the camera sees the
/// same virtual quad through the mirror as it saw directly, every ray's
/// path (eye to mirror plus mirror to quad) as long as before. The mirror
/// hands its cone on, so the cone's width at the quad is the same as in
/// the direct view and so must be the contrast (lod 2.5, about half). A
/// mirror that started a new cone (width 0 at the mirror) would give lod
/// 1.5 (half the path, full contrast); one 4 times too wide or narrow fails
/// as in the direct view. Each pixel also matches the direct view's.
#[test]
fn a_mirror_hands_its_cone_on_to_the_texture_it_reflects() {
    let eye = direct_eye();
    let d = eye.z;
    // The mirror plane: through (0, 0, d/2), normal (1, 0, 1) / sqrt(2).
    let reflect = |p: Vec3| Vec3::new(0.5 * d - p.z, p.y, 0.5 * d - p.x);
    let moved = quad_corners().map(reflect);
    // The mirror: 3 x 3 around its centre, in its plane (the view meets
    // it within 0.75 of the centre along the slope, 0.55 along y).
    let (c, t, s) = (
        Vec3::new(0.0, 0.0, 0.5 * d),
        Vec3::new(1.0, 0.0, -1.0).normalize(),
        Vec3::Y,
    );
    let mirror = [
        c - 1.5 * t + 1.5 * s,
        c + 1.5 * t + 1.5 * s,
        c + 1.5 * t - 1.5 * s,
        c - 1.5 * t - 1.5 * s,
    ];
    // The moved quad stands in the plane x = D / 2, out of the direct
    // view (which stays within |x| < 0.6 this side of the mirror).
    assert!(moved.iter().all(|p| (p.x - 0.5 * d).abs() < 1e-6));
    let mirrored = render(&scene(moved, Some(mirror)), camera(eye), 1);
    let values = kd_values(&mirrored);
    let (min, max, mean) = spread(&values);
    assert!(
        HALF_CONTRAST.contains(&(max - min)),
        "contrast {} (min {min}, max {max}) in the mirror: about 0.49 expected \
         for lod 2.5; near 1 if the mirror restarted the cone",
        max - min
    );
    assert!((mean - 0.5).abs() < 0.05, "mean {mean}");
    let direct = kd_values(&render(&scene(quad_corners(), None), camera(eye), 1));
    let worst = values
        .iter()
        .zip(&direct)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f32::max);
    assert!(
        worst < 0.02,
        "a pixel differs from the direct view by {worst}"
    );
}
