//! Light points that the shaded point cannot see: inside a closed box next
//! to it, or behind a wall thinner than the sphere.

use geometry::Vec3;
use lightmesh_core::{Counters, LocalVisibility};

use crate::common::*;

fn ground() -> Vec<[Vec3; 3]> {
    cuboid(Vec3::new(-2.0, -0.2, -2.0), Vec3::new(2.0, 0.0, 2.0))
}

/// Ground points just left of the face x = 0, at several lattice phases.
fn probes() -> Vec<Vec3> {
    [0.01f32, 0.03, 0.05, 0.07]
        .iter()
        .flat_map(|&g| [0.0f32, 0.017, 0.041].map(|z| Vec3::new(-g, 0.0, z)))
        .collect()
}

const BOUND: f32 = 0.1;

#[test]
fn points_inside_a_closed_box_leak_shadow_without_local_visibility() {
    // A closed box standing on the ground at x >= 0; the light is up and to
    // the left, so the probes and everything locally visible from them are
    // lit, while light points inside the box are dark.
    let scene = Scene::default()
        .closed(ground())
        .closed(cuboid(Vec3::new(0.0, 0.0, -0.5), Vec3::new(1.0, 1.0, 0.5)));
    let accel = scene.accel();
    let light = Vec3::new(-1.5, 3.0, 0.2);
    let run = |mode| {
        let vis = lmm(
            &accel,
            &scene,
            &[light],
            scene.bounds(),
            params(80, 2.0, mode),
        );
        let r = vis.lattice().r();
        let mut c = Counters::default();
        let v: Vec<f32> = probes()
            .iter()
            .map(|&p| all(&vis, &sp(p, UP), 1, &mut c)[0])
            .collect();
        (v, r, c)
    };
    let (none, r, _) = run(LocalVisibility::None);
    let (ct, _, ct_c) = run(LocalVisibility::Ct);
    let (ot, _, _) = run(LocalVisibility::Ot);
    let mut worst_none = 0.0f32;
    for (k, &p) in probes().iter().enumerate() {
        let reference = local_reference(&accel, p, r, light, k);
        assert!(
            (ct[k] - reference).abs() <= BOUND,
            "ct at {p:?}: {} vs {reference}",
            ct[k]
        );
        assert!(
            (ot[k] - reference).abs() <= BOUND,
            "ot at {p:?}: {} vs {reference}",
            ot[k]
        );
        worst_none = worst_none.max((none[k] - reference).abs());
    }
    assert!(
        worst_none > BOUND,
        "none should leak: worst error {worst_none}"
    );
    assert!(ct_c.parity_segments > 0);
    assert_eq!(ct_c.open_fallbacks, 0);
}

#[test]
fn ct_leaks_through_a_closed_wall_thinner_than_r_and_ot_does_not() {
    // The paper's stated limit of ct: a light point behind a thin wall is
    // outside every object, so parity keeps it. ot's short ray stops it.
    let scene = Scene::default()
        .closed(ground())
        .closed(cuboid(Vec3::new(0.0, 0.0, -1.0), Vec3::new(0.02, 1.0, 1.0)));
    let accel = scene.accel();
    let light = Vec3::new(2.0, 3.0, 0.0);
    let mut c = Counters::default();
    let mut leaked = 0;
    for mode in [LocalVisibility::Ct, LocalVisibility::Ot] {
        let vis = lmm(
            &accel,
            &scene,
            &[light],
            scene.bounds(),
            params(80, 2.0, mode),
        );
        let r = vis.lattice().r();
        for (k, &p) in probes().iter().enumerate() {
            let v = all(&vis, &sp(p, UP), 1, &mut c)[0];
            let reference = local_reference(&accel, p, r, light, k);
            assert!(reference < 1e-3, "the wall shadows all P sees: {reference}");
            match mode {
                LocalVisibility::Ot => assert_eq!(v, 0.0, "ot at {p:?}"),
                _ => leaked += usize::from(v > BOUND),
            }
        }
    }
    assert!(leaked > 0, "ct was expected to leak through the thin wall");
}
