//! The renderer gives the accelerator its lights as targets, so that a
//! shadow ray's walk can end once nothing lies between it and its light.
//! That must change no pixel: every image is rendered again with the
//! targets taken away and compared bit for bit. And every shadow ray towards
//! a light must name that light's target, or it misses the tables (the
//! answer is the same, so only a spy on the accelerator can tell).
//! Likewise `ct` is given the camera's eye, the point its contact-line
//! parity segments end at.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

use accel_grid::{AccelStats, Accelerator, Hit};
use geometry::{Crossing, Ray, Triangles, Vec3};
use lightmesh_core::{LmmParams, LocalVisibility};
use lightmesh_tests::{box_mesh, box_over_ground_camera, box_over_ground_parts, Part, TempDir};
use shading::effects::ShadowMode;
use shading::pipeline::{
    make_visibility, prepare_scene, render_prepared, Method, NoProgress, Prepared, RenderJob,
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

/// The scene prepared for `method`, its soft lights checked: a soft-shadow
/// method must see lights 1 and 2 as its lights 0 and 1.
fn prepared_for(method: Method, job: &mut RenderJob) -> Prepared {
    job.method = method;
    let prepared = prepare_scene(scene(), job).expect("prepare");
    let soft = if method == Method::Rt {
        vec![]
    } else {
        vec![1, 2]
    };
    assert_eq!(prepared.plan.soft_lights(), soft, "{method:?}");
    prepared
}

fn render_both_ways(method: Method) -> usize {
    let mut job = RenderJob::new("light-targets-test");
    // A first level of at least the 256 cells that get tables.
    job.accel_config.resolution = Some([12, 4, 12]);
    let mut prepared = prepared_for(method, &mut job);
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
            templates: false,
            ..LmmParams::default()
        });
        assert!(render_both_ways(method) > 50);
    }
}

/// Passes every query on, and checks each `occluded_towards` against the
/// targets: the segment must end at the target it names.
#[derive(Debug)]
struct TargetSpy {
    inner: Box<dyn Accelerator>,
    targets: Vec<Vec3>,
    counts: Arc<Counts>,
}

/// `occluded_towards` calls by what they named.
#[derive(Debug, Default)]
struct Counts {
    right: AtomicUsize,
    wrong: AtomicUsize,
    /// No target at all: a plain walk.
    unnamed: AtomicUsize,
}

impl Accelerator for TargetSpy {
    fn triangles(&self) -> &Triangles {
        self.inner.triangles()
    }

    fn intersect(&self, ray: &Ray, t_min: f32, t_max: f32) -> Option<Hit> {
        self.inner.intersect(ray, t_min, t_max)
    }

    fn occluded(&self, ray: &Ray, t_min: f32, t_max: f32) -> bool {
        self.inner.occluded(ray, t_min, t_max)
    }

    fn occluded_towards(&self, ray: &Ray, t_min: f32, t_max: f32, target: usize) -> bool {
        let end = ray.origin + ray.dir;
        let c = &self.counts;
        let counter = match self.targets.get(target) {
            None => &c.unnamed,
            Some(t) if (end - *t).length() <= 1e-5 * t.length().max(1.0) => &c.right,
            Some(_) => &c.wrong,
        };
        counter.fetch_add(1, Ordering::Relaxed);
        self.inner.occluded_towards(ray, t_min, t_max, target)
    }

    fn crossings(&self, ray: &Ray, t_min: f32, t_max: f32, visit: &mut dyn FnMut(u32, Crossing)) {
        self.inner.crossings(ray, t_min, t_max, visit)
    }

    fn stats(&self) -> AccelStats {
        self.inner.stats()
    }
}

/// Every method's shadow rays towards lights name the right target. The
/// scene's first light is hard, so the soft lights are targets 1 and 2 but
/// a soft-shadow method's lights 0 and 1.
#[test]
fn every_method_names_the_light_it_casts_towards() {
    let mut job = RenderJob::new("light-targets-test");
    let methods = [
        Method::Rt,
        Method::Lmm(LmmParams {
            cc: 24,
            templates: false,
            ..LmmParams::default()
        }),
        Method::LmmLimit {
            cc: 24,
            ki: 2.0,
            samples: 4,
        },
        Method::McArea {
            radius: 0.0,
            samples: 1,
        },
    ];
    for method in methods {
        let mut prepared = prepared_for(method, &mut job);
        let targets: Vec<Vec3> = prepared.scene.lights.iter().map(|l| l.position).collect();
        let inner = std::mem::replace(
            &mut prepared.accel,
            Box::new(accel_grid::BruteForce::new(Triangles::default())),
        );
        let counts = Arc::new(Counts::default());
        prepared.accel = Box::new(TargetSpy {
            inner,
            targets,
            counts: Arc::clone(&counts),
        });
        let vis = make_visibility(method, &prepared).expect("visibility");
        render_prepared(&prepared, &vis, &NoProgress);
        let count = |c: &AtomicUsize| c.load(Ordering::Relaxed);
        assert!(count(&counts.right) > 100, "{method:?}: {counts:?}");
        assert_eq!(count(&counts.wrong), 0, "{method:?}: {counts:?}");
        assert_eq!(count(&counts.unnamed), 0, "{method:?}: {counts:?}");
    }
}

#[test]
fn ct_is_given_the_cameras_eye() {
    let method = Method::Lmm(LmmParams {
        local_vis: LocalVisibility::Ct,
        ..LmmParams::default()
    });
    // The default template, generated into this test's own directory.
    let tmp = TempDir::new("viewpoint");
    let mut job = RenderJob::new("viewpoint-test");
    job.templates_dir = tmp.root().to_path_buf();
    let prepared = prepared_for(method, &mut job);
    let vis = make_visibility(method, &prepared).expect("visibility");
    let lmm = vis.lmm().expect("a light mesh");
    assert_eq!(lmm.viewpoint(), Some(prepared.camera.eye));
}
