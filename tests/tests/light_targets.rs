//! The renderer gives the accelerator its lights as targets, so that a
//! shadow ray's walk can end once nothing lies between it and its light.
//! That must change no pixel: every image is rendered again with the
//! targets taken away and compared bit for bit.

use geometry::Vec3;
use lightmesh_core::{LmmParams, LocalVisibility};
use lightmesh_tests::{box_mesh, box_over_ground_camera, box_over_ground_parts, Part};
use shading::effects::ShadowMode;
use shading::pipeline::{
    make_visibility, prepare_scene, render_prepared, Method, NoProgress, RenderJob,
};
use shading::Scene;

/// A ground slab, a floating box and three posts, lit by three lights, the
/// first left hard so that the soft lights' target indices are 1 and 2,
/// not 0 and 1.
fn scene() -> Scene {
    let mut parts = box_over_ground_parts();
    for (i, x) in [-3.0f32, -1.5, 2.5].into_iter().enumerate() {
        let lo = Vec3::new(x, 0.0, -2.5 + i as f32);
        parts.push(Part::new(
            "post",
            box_mesh(lo, lo + Vec3::new(0.6, 1.5, 0.6)),
        ));
    }
    let lights = [
        (Vec3::new(-3.0, 3.0, 2.0), Vec3::splat(6.0)),
        (Vec3::new(0.5, 4.0, 0.3), Vec3::splat(16.0)),
        (Vec3::new(3.5, 5.0, -1.0), Vec3::splat(10.0)),
    ];
    let mut s = lightmesh_tests::scene(parts, &lights, box_over_ground_camera(), (48, 40));
    s.lights[0].shadow = ShadowMode::Hard;
    s
}

fn render_both_ways(method: Method) -> usize {
    let mut job = RenderJob::new("light-targets-test");
    // A first level of at least the 256 cells that get tables.
    job.accel_config.resolution = Some([12, 4, 12]);
    let mut prepared = prepare_scene(scene(), &job).expect("prepare");
    assert_eq!(prepared.accel.stats().target_tables, 3);
    let vis = make_visibility(method, &prepared).expect("visibility");
    let (with, _) = render_prepared(&prepared, &vis, &NoProgress);
    drop(vis);
    prepared.accel.set_targets(&[]);
    assert_eq!(prepared.accel.stats().target_tables, 0);
    let vis = make_visibility(method, &prepared).expect("visibility");
    let (without, _) = render_prepared(&prepared, &vis, &NoProgress);
    let differ = with
        .pixels
        .iter()
        .zip(&without.pixels)
        .filter(|(a, b)| a.to_array().map(f32::to_bits) != b.to_array().map(f32::to_bits))
        .count();
    assert_eq!(differ, 0, "{method:?}: {differ} pixels differ");
    // Not vacuous: the image has shadows.
    with.visibility.iter().filter(|&&v| v < 0.5).count()
}

#[test]
fn rt_images_are_the_same_with_and_without_light_targets() {
    assert!(render_both_ways(Method::Rt) > 50);
}

#[test]
fn lmm_images_are_the_same_with_and_without_light_targets() {
    for local_vis in [LocalVisibility::Ct, LocalVisibility::Ot] {
        let method = Method::Lmm(LmmParams {
            cc: 40,
            ki: 2.0,
            local_vis,
            ..LmmParams::default()
        });
        assert!(render_both_ways(method) > 50);
    }
}
