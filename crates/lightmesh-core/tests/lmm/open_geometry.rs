//! Open (non-closed) geometry: parity cannot be trusted next to it, so ct
//! falls back to exact short rays there and does not leak.

use geometry::Vec3;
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
            let reference = local_reference(&accel, p, r, light, k);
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

/// With templates a candidate can lie up to sqrt(3)/2 h / ns farther from
/// P than r (P is snapped to a subgrid point), so the segment P -> x can
/// cross an open wall that is more than r from x. Such an x must still be
/// filtered by a short ray. On a ground with one open wall and the light
/// low on P's side, `ct` equals `ot` at every shaded point before the
/// wall. With ns = 1 and kI = 2.3 a candidate two steps from the snapped
/// point lies up to 2.5 h from P; before the open radius counted the snap,
/// 56 of the 700 points next to the wall at x = 0.9 differed (ct 0.76,
/// ot 1).
#[test]
fn ct_filters_points_an_open_wall_hides_beyond_r_with_templates() {
    let light = [Vec3::new(-6.0, 1.5, 0.0)];
    for w in [0.1f32, 0.3, 0.5, 0.7, 0.9] {
        let scene = Scene::default()
            .closed(cuboid(
                Vec3::new(-10.0, -1.0, -10.0),
                Vec3::new(10.0, 0.0, 10.0),
            ))
            .open(quad(
                Vec3::new(w, 0.0, -6.0),
                Vec3::new(w, 0.0, 6.0),
                Vec3::new(w, 3.0, 6.0),
                Vec3::new(w, 3.0, -6.0),
            ));
        let accel = scene.accel();
        for (ns, ki) in [(1, 2.3), (2, 2.3), (1, 3.4), (16, 2.0)] {
            let make = |mode| {
                lmm(
                    &accel,
                    &scene,
                    &light,
                    scene.bounds(),
                    params_t(20, ki, mode, ns),
                )
            };
            let (ct, ot) = (make(LocalVisibility::Ct), make(LocalVisibility::Ot));
            let mut differ = Vec::new();
            for i in 0..100 {
                for k in 0..7 {
                    let p = Vec3::new(w - 0.01 * (i + 1) as f32, 0.0, -1.0 + 0.31 * k as f32);
                    let s = sp(p, UP);
                    let (a, b) = (
                        all(&ct, &s, 1, &mut Counters::default()),
                        all(&ot, &s, 1, &mut Counters::default()),
                    );
                    if a != b {
                        differ.push((p, a[0], b[0]));
                    }
                }
            }
            assert!(
                differ.is_empty(),
                "wall at {w}, ns {ns}, kI {ki}: ct and ot differ at {} of 700 points, e.g. {:?}",
                differ.len(),
                &differ[..differ.len().min(3)]
            );
        }
    }
}
