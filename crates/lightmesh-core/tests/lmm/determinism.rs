//! Results and stored light-point states do not depend on the number of
//! threads or the order in which shaded points are evaluated.

use geometry::Vec3;
use lightmesh_core::{Counters, LightMeshStats, LmmVisibility, LocalVisibility, ShadePoint};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

use crate::common::*;

/// Closed boxes, an open wall and an open sheet over a ground: every code
/// path of ct (parity, open-near, surface-near) is taken.
fn mixed_scene() -> Scene {
    Scene::default()
        .closed(cuboid(
            Vec3::new(-2.0, -0.2, -2.0),
            Vec3::new(2.0, 0.0, 2.0),
        ))
        .closed(cuboid(
            Vec3::new(-1.0, 0.0, -1.0),
            Vec3::new(-0.3, 0.6, -0.2),
        ))
        .closed(cuboid(Vec3::new(0.2, 0.5, 0.2), Vec3::new(0.9, 0.8, 1.1)))
        .open(quad(
            Vec3::new(0.0, 0.0, -1.5),
            Vec3::new(0.0, 0.0, -0.3),
            Vec3::new(0.0, 1.0, -0.3),
            Vec3::new(0.0, 1.0, -1.5),
        ))
        .open(quad(
            Vec3::new(-1.5, 1.2, 0.5),
            Vec3::new(-0.5, 1.2, 0.5),
            Vec3::new(-0.5, 1.2, 1.5),
            Vec3::new(-1.5, 1.2, 1.5),
        ))
}

fn probes() -> Vec<ShadePoint> {
    let mut rng = Pcg64::seed_from_u64(5);
    (0..1200)
        .map(|_| Vec3::new(rng.gen_range(-1.9..1.9), 0.0, rng.gen_range(-1.9..1.9)))
        // Not under the box that stands on the ground.
        .filter(|p| !(p.x > -1.0 && p.x < -0.3 && p.z > -1.0 && p.z < -0.2))
        .map(|p| sp(p, UP))
        .collect()
}

type Outcome = (Vec<Vec<f32>>, Vec<([u32; 3], Vec<u32>)>, LightMeshStats);

/// Evaluates every probe with `threads` workers, worker w taking probes
/// w, w + threads, ... in the order given by `order`.
fn evaluate(
    vis: &LmmVisibility<'_>,
    probes: &[ShadePoint],
    order: &[usize],
    threads: usize,
) -> Outcome {
    let n_lights = vis.mesh().n_lights();
    let mut results = vec![Vec::new(); probes.len()];
    std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads)
            .map(|w| {
                s.spawn(move || {
                    let mut c = Counters::default();
                    order
                        .iter()
                        .skip(w)
                        .step_by(threads)
                        .map(|&k| (k, all(vis, &probes[k], n_lights, &mut c)))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        for h in handles {
            for (k, v) in h.join().expect("worker") {
                results[k] = v;
            }
        }
    });
    (results, vis.mesh().snapshot(), vis.stats())
}

#[test]
fn any_thread_count_and_order_gives_identical_results_and_states() {
    let scene = mixed_scene();
    let accel = scene.accel();
    let lights = [
        Vec3::new(0.5, 3.0, 0.3),
        Vec3::new(-2.5, 1.5, 2.0),
        Vec3::new(2.5, 2.0, -2.5),
    ];
    let probes = probes();
    let forward: Vec<usize> = (0..probes.len()).collect();
    let backward: Vec<usize> = forward.iter().rev().copied().collect();
    let mut shuffled = forward.clone();
    shuffled.shuffle(&mut Pcg64::seed_from_u64(9));
    // The plain method, and templates with the cell masks (which a thread
    // fills from the light points it met).
    let plain = LocalVisibility::ALL.map(|mode| params(60, 2.5, mode));
    let masked = LocalVisibility::ALL.map(|mode| params_t(60, 2.5, mode, 4));
    for p in plain.into_iter().chain(masked) {
        let mode = p.local_vis;
        // With the eye, `ct` also takes classes from the lights.
        let fresh = || {
            lmm(&accel, &scene, &lights, scene.bounds(), p).with_viewpoint(Vec3::new(0.4, 4.0, 5.0))
        };
        let (a, b, c, d) = (fresh(), fresh(), fresh(), fresh());
        let seq = evaluate(&a, &probes, &forward, 1);
        let runs = [
            evaluate(&b, &probes, &backward, 4),
            evaluate(&c, &probes, &shuffled, 3),
            evaluate(&d, &probes, &forward, 2),
        ];
        for (k, run) in runs.iter().enumerate() {
            assert!(run.0 == seq.0, "{mode} run {k}: visibility differs");
            assert!(run.1 == seq.1, "{mode} run {k}: stored states differ");
            assert_eq!(run.2, seq.2, "{mode} run {k}: stats differ");
        }
        assert!(seq.2.points_initialised > 0);
    }
}
