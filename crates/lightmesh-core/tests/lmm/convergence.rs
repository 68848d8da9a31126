//! LMM converges to RT away from shadow boundaries as the sphere shrinks.

use geometry::Vec3;
use lightmesh_core::{Counters, LocalVisibility};

use crate::common::*;

/// A 1 x 0.2 x 1 box floating at height 1 over a ground box, light above:
/// the shadow on the ground is the square |x|, |z| <= 0.5 * 3 / 1.8.
fn floating_box() -> (Scene, Vec3, f32) {
    let scene = Scene::default()
        .closed(cuboid(
            Vec3::new(-2.0, -0.2, -2.0),
            Vec3::new(2.0, 0.0, 2.0),
        ))
        .closed(cuboid(Vec3::new(-0.5, 1.0, -0.5), Vec3::new(0.5, 1.2, 0.5)));
    (scene, Vec3::new(0.0, 3.0, 0.0), 0.5 * 3.0 / 1.8)
}

/// Ground points along z = 0.1 at signed distances from the shadow edge
/// (negative: shadowed).
const OFFSETS: [f32; 10] = [-0.8, -0.6, -0.3, -0.15, -0.05, 0.05, 0.15, 0.3, 0.6, 0.9];

#[test]
fn lmm_equals_rt_two_radii_from_the_shadow_boundary_and_converges() {
    let (scene, light, edge) = floating_box();
    let accel = scene.accel();
    // (CC, kI) from coarse to fine: r = 4 kI / CC.
    let settings = [(10, 3.0), (20, 2.0), (50, 2.0), (100, 1.5), (200, 1.2)];
    for mode in LocalVisibility::ALL {
        let mut max_errors = Vec::new();
        let mut wrong = Vec::new();
        for &(cc, ki) in &settings {
            let vis = lmm(
                &accel,
                &scene,
                &[light],
                scene.bounds(),
                params(cc, ki, mode),
            );
            let r = vis.lattice().r();
            let mut c = Counters::default();
            let mut max_err = 0.0f32;
            let mut n_wrong = 0;
            for d in OFFSETS {
                let s = sp(Vec3::new(edge + d, 0.0, 0.1), UP);
                let v = all(&vis, &s, 1, &mut c)[0];
                let err = (v - rt(&accel, &s, light)).abs();
                if d.abs() >= 2.0 * r {
                    assert_eq!(
                        err, 0.0,
                        "{mode} cc {cc} ki {ki}: d = {d}, r = {r}, v = {v}"
                    );
                }
                max_err = max_err.max(err);
                n_wrong += usize::from(err > 0.0);
            }
            assert_eq!(c.open_fallbacks, 0, "closed-only scene never falls back");
            max_errors.push(max_err);
            wrong.push(n_wrong);
        }
        // The coarse mesh is visibly wrong near the boundary (the test can
        // fail), the finest is exact at every probe (all are >= 2r away).
        assert!(max_errors[0] > 0.2, "{mode}: {max_errors:?}");
        assert_eq!(
            *max_errors.last().expect("settings"),
            0.0,
            "{mode}: {max_errors:?}"
        );
        // Fewer probes are off as r shrinks (the worst error of one probe
        // need not fall monotonically: it depends on the lattice phase).
        for w in wrong.windows(2) {
            assert!(
                w[1] <= w[0],
                "{mode}: wrong probes {wrong:?}, max errors {max_errors:?}"
            );
        }
    }
}
