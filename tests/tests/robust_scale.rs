//! Scale and offset: the same scene scaled by 1e-3 and 1e3, and translated
//! by 1e5 on every axis, renders the image of the untouched scene within a
//! stated tolerance, with no shadow acne and no light leaks.
//!
//! The scene (`lightmesh_tests::robust::ShadowScene`) is 40 units wide, so at an
//! offset of 1e5, where f32 coordinates step by 2^-7 = 0.0078, it is 5000
//! steps across and its light mesh (h = 1, CC = 40) still passes the
//! renderer's own step check (h > 64 ulps of the coordinates, 0.76 here).

use geometry::Vec3;
use lightmesh_core::LocalVisibility;
use lightmesh_tests::robust::{lmm, lmm_t, render_with, shadow_errors, ShadowScene, TempDir};
use shading::output::linear_to_srgb8;
use shading::pipeline::Method;
use shading::render::Frame;

const SIZE: (u32, u32) = (80, 60);
const CC: u32 = 40;
const KI: f32 = 1.5;
const LIGHT: Vec3 = Vec3::new(-40.0, 40.0, -12.0);

fn variants() -> Vec<(&'static str, ShadowScene)> {
    vec![
        ("scaled 1e-3", ShadowScene::new(1e-3, Vec3::ZERO, LIGHT)),
        ("scaled 1e3", ShadowScene::new(1e3, Vec3::ZERO, LIGHT)),
        (
            "translated 1e5",
            ShadowScene::new(1.0, Vec3::splat(1e5), LIGHT),
        ),
    ]
}

fn methods() -> Vec<(&'static str, Method)> {
    vec![
        ("rt", Method::Rt),
        ("lmm ct", lmm(CC, KI, LocalVisibility::Ct)),
        ("lmm ot", lmm(CC, KI, LocalVisibility::Ot)),
        ("lmm ct templates", lmm_t(CC, KI, LocalVisibility::Ct, 8)),
    ]
}

/// How two frames differ: pixels with a colour channel more than 2/255
/// apart (8-bit sRGB), the largest and the mean visibility difference.
#[derive(Debug)]
struct Diff {
    colour: usize,
    vis_max: f32,
    vis_mean: f32,
}

fn diff(a: &Frame, b: &Frame) -> Diff {
    let colour = a
        .pixels
        .iter()
        .zip(&b.pixels)
        .filter(|(p, q)| (0..3).any(|c| linear_to_srgb8(p[c]).abs_diff(linear_to_srgb8(q[c])) > 2))
        .count();
    let d: Vec<f32> = a
        .visibility
        .iter()
        .zip(&b.visibility)
        .map(|(x, y)| (x - y).abs())
        .collect();
    Diff {
        colour,
        vis_max: d.iter().copied().fold(0.0, f32::max),
        vis_mean: d.iter().sum::<f32>() / d.len() as f32,
    }
}

/// Margin from the shadow boundary (base units) beyond which every method
/// must give the exact hard shadow: 2.5 interpolation radii.
const MARGIN: f64 = 2.5 * KI as f64 * 40.0 / CC as f64;

/// Tolerances: pixels (of 4800) allowed a colour difference above 2/255,
/// and the allowed mean visibility difference. Measured values (see
/// docs/robustness.md) are 0 for the scaled scenes, and at most 4 pixels
/// and 6.3e-4 translated by 1e5 (there a hit point
/// moves by up to one f32 step, 0.0078, and RT's shadow rays start 8 ulps
/// of the coordinates off the surface, 0.05 units); the bounds leave
/// slack of about a factor 2.
fn tolerance(variant: &str) -> (usize, f32) {
    match variant {
        "translated 1e5" => (16, 1.5e-3),
        _ => (4, 5e-4),
    }
}

#[test]
fn scaled_and_translated_scenes_render_the_same_image_without_acne_or_leaks() {
    let tmp = TempDir::new("scale");
    let base = ShadowScene::new(1.0, Vec3::ZERO, LIGHT);
    let mut report = Vec::new();
    for (mname, method) in methods() {
        let render = |s: &ShadowScene| {
            render_with(s.scene(SIZE), method, |j| {
                j.templates_dir = tmp.root().to_path_buf()
            })
            .0
        };
        let reference = render(&base);
        let (acne, leaks, checked) = shadow_errors(&base, &reference, MARGIN);
        assert!(checked > 1000, "{mname}: {checked}");
        assert_eq!((acne, leaks), (0, 0), "{mname} base scene");
        for (vname, s) in variants() {
            let frame = render(&s);
            assert!(frame.pixels.iter().all(|p| p.is_finite()));
            let (acne, leaks, checked) = shadow_errors(&s, &frame, MARGIN);
            assert_eq!(
                (acne, leaks),
                (0, 0),
                "{mname} {vname}: acne and leaks over {checked} pixels"
            );
            let d = diff(&reference, &frame);
            report.push(format!("{mname:>17} {vname:>15}: {d:?}"));
            let (max_colour, max_mean) = tolerance(vname);
            assert!(
                d.colour <= max_colour && d.vis_mean <= max_mean,
                "{mname} {vname}: {d:?}"
            );
            // RT's hard boundary may flip a pixel from 0 to 1. LMM's soft
            // values move by about one light point of their set: at 1e5 a
            // hit point moves by up to 0.004, which can move it to another
            // light point's sphere, or with templates to another subgrid
            // point (steps of 1/8). Measured: at most 0.14 without
            // templates, and with them one pixel of 4800 by 1/3 (a set of
            // 3 on the occluder's edge) and every other by at most 0.14.
            if mname != "rt" {
                let large = reference
                    .visibility
                    .iter()
                    .zip(&frame.visibility)
                    .filter(|(x, y)| (*x - *y).abs() > 0.2)
                    .count();
                assert!(
                    d.vis_max <= 0.34 && large <= 2,
                    "{mname} {vname}: {d:?}, {large} pixels moved by more than 0.2"
                );
            }
        }
    }
    eprintln!("{}", report.join("\n"));
}

/// A wall 0.8 units high on the ground, lit from a low angle: ground points
/// behind it are in its shadow, analytically, and those farther out are
/// lit. The shadow ray's origin is lifted 8 ulps of the largest coordinate
/// (about 0.05 units at a 1e5 offset); with Waechter and Binder's 256 ulps
/// it was 1.5 units, above the wall, and the shadow vanished. Checked
/// through `segment_blocked`, the shadow ray RT and LMM's empty-set
/// fallback both use, at the origin (8 ulps of the ground's 20-unit corners) and 1e5 from it.
#[test]
fn low_occluders_keep_their_shadow_at_a_1e5_offset() {
    check_low_wall(Vec3::ZERO);
    check_low_wall(Vec3::splat(1e5));
}

fn check_low_wall(offset: Vec3) {
    use accel_grid::{build_accelerator, AccelConfig, AccelKind};
    let (height, half) = (0.8f32, 0.25f32);
    let mut tris = lightmesh_tests::box_mesh(
        offset + Vec3::new(-20.0, -2.0, -20.0),
        offset + Vec3::new(20.0, 0.0, 20.0),
    );
    tris.extend(lightmesh_tests::box_mesh(
        offset + Vec3::new(-half, 0.0, -10.0),
        offset + Vec3::new(half, height, 10.0),
    ));
    let accel = build_accelerator(
        AccelKind::Nested,
        geometry::Triangles::new(tris),
        &AccelConfig::default(),
    )
    .expect("accel");
    let light = Vec3::new(-30.0, 17.0, 0.0);
    let (mut shadowed, mut leaks, mut clear, mut acne) = (0, 0, 0, 0);
    for i in 0..80 {
        for k in 0..20 {
            let p = Vec3::new(half + 0.05 + 0.04 * i as f32, 0.0, -5.0 + 0.5 * k as f32);
            // Height of the segment to the light where it crosses the wall's
            // far face, in f64.
            let t = (f64::from(half) - f64::from(p.x)) / f64::from(light.x - p.x);
            let y = t * f64::from(light.y);
            // The ground's top face under p: the triangle its offset follows.
            let down = geometry::Ray::new(offset + p + Vec3::Y, -Vec3::Y);
            let hit = accel.intersect(&down, 0.0, 2.0).expect("the ground");
            let sp = lightmesh_core::ShadePoint {
                p: offset + p,
                n: Vec3::Y,
                prim: hit.prim,
            };
            let blocked = || lightmesh_core::segment_blocked(accel.as_ref(), &sp, offset + light);
            // The segment rises towards the light, so clearing the far
            // face's top clears the wall.
            if y > f64::from(height) + 0.05 {
                clear += 1;
                acne += usize::from(blocked());
            } else if y < f64::from(height) - 0.05 {
                shadowed += 1;
                leaks += usize::from(!blocked());
            }
        }
    }
    assert!(
        shadowed > 300 && clear > 300,
        "{shadowed} shadowed, {clear} clear"
    );
    assert_eq!(
        (leaks, acne),
        (0, 0),
        "offset {offset:?}: {leaks} of {shadowed} shadowed ground points lit, {acne} of {clear} lit ones shadowed"
    );
}

/// Scaled by a power of two, every coordinate and every rounding scales
/// exactly, so the image must not change at all: no length in the renderer
/// may be absolute. The ray offset's old 2^-16 floor was one: at 2^-20 it
/// was 40 % of the scene's width (8 times the occluder's thickness) and
/// changed RT's hard shadows on 303 of the 4800
/// pixels (LMM ot's on 17). From about 2^-37 the squared length of a
/// triangle's cross product underflowed, and every surface was drawn as
/// background.
#[test]
fn power_of_two_scales_render_the_same_image_bit_for_bit() {
    let tmp = TempDir::new("scale-pow2");
    let base = ShadowScene::new(1.0, Vec3::ZERO, LIGHT);
    for (mname, method) in methods() {
        let render = |s: &ShadowScene| {
            render_with(s.scene(SIZE), method, |j| {
                j.templates_dir = tmp.root().to_path_buf()
            })
            .0
        };
        let reference = render(&base);
        for k in [-44i32, -40, -30, -20, -10, 10, 20] {
            let frame = render(&ShadowScene::new(2f32.powi(k), Vec3::ZERO, LIGHT));
            let differ = (reference.visibility.iter())
                .zip(&frame.visibility)
                .filter(|(a, b)| a != b)
                .count();
            assert_eq!(
                differ,
                0,
                "{mname} at 2^{k}: {:?}",
                diff(&reference, &frame)
            );
            assert_eq!(frame.pixels, reference.pixels, "{mname} at 2^{k}");
        }
    }
}
