//! Open (non-closed) geometry: parity cannot be trusted next to it, so ct
//! falls back to exact short rays there and does not leak.

use geometry::Vec3;
use lightmesh_core::reference::reference_half_ball_visibility;
use lightmesh_core::{Counters, LocalVisibility};

use crate::common::*;

#[test]
fn ct_does_not_leak_through_a_single_sided_wall() {
    // A one-quad wall (open) on the ground at x = 0; the light is to its
    // right, the probes just left of it are in its shadow.
    let scene = Scene::default()
        .closed(cuboid(
            Vec3::new(-2.0, -0.2, -2.0),
            Vec3::new(2.0, 0.0, 2.0),
        ))
        .open(quad(
            Vec3::new(0.0, 0.0, -1.0),
            Vec3::new(0.0, 0.0, 1.0),
            Vec3::new(0.0, 1.0, 1.0),
            Vec3::new(0.0, 1.0, -1.0),
        ));
    let accel = scene.accel();
    let light = Vec3::new(2.0, 3.0, 0.1);
    let probes: Vec<Vec3> = [0.01f32, 0.03, 0.06]
        .iter()
        .flat_map(|&g| [0.0f32, 0.023].map(|z| Vec3::new(-g, 0.0, z)))
        .collect();
    let mut values = Vec::new();
    let mut counters = Vec::new();
    for mode in LocalVisibility::ALL {
        let vis = lmm(
            &accel,
            &scene,
            &[light],
            scene.bounds(),
            params(80, 2.0, mode),
        );
        let r = vis.lattice().r();
        let mut c = Counters::default();
        let v: Vec<f32> = probes
            .iter()
            .map(|&p| all(&vis, &sp(p, UP), 1, &mut c)[0])
            .collect();
        for (k, &p) in probes.iter().enumerate() {
            let reference =
                reference_half_ball_visibility(&accel, p, UP, r, light, true, 20_000, k as u64);
            // Not exactly 0: a sample within 1e-5 |y - P| behind the wall
            // passes the short ray's end gap (the `segment_blocked` rule).
            assert!(reference < 1e-3, "the wall shadows all P sees: {reference}");
            if mode != LocalVisibility::None {
                assert!(v[k] <= 0.05, "{mode} leaks at {p:?}: {}", v[k]);
            }
        }
        values.push(v);
        counters.push(c);
    }
    let [none, ct, ot] = [&values[0], &values[1], &values[2]];
    assert!(none.iter().any(|&v| v > 0.1), "none should leak: {none:?}");
    assert_eq!(ct, ot, "ct falls back to ot next to the wall");
    assert!(counters[1].open_fallbacks > 0);
    assert_eq!(counters[0].open_fallbacks + counters[2].open_fallbacks, 0);
}
