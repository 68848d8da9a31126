//! On closed convex objects set apart (no segment shorter than r reaches a
//! second object), a light point in front of the surface is inside an
//! object exactly when a short ray to it is blocked, so ct and ot agree to
//! the bit.

use geometry::Vec3;
use lightmesh_core::{Counters, LocalVisibility, Visibility};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

use crate::common::*;

/// A random point on a random triangle and that triangle's outward normal.
fn surface_point(tris: &[[Vec3; 3]], rng: &mut Pcg64) -> (Vec3, Vec3) {
    let t = tris[rng.gen_range(0..tris.len())];
    let (mut u, mut v) = (rng.gen::<f32>(), rng.gen::<f32>());
    if u + v > 1.0 {
        (u, v) = (1.0 - u, 1.0 - v);
    }
    let p = t[0] + u * (t[1] - t[0]) + v * (t[2] - t[0]);
    (p, (t[1] - t[0]).cross(t[2] - t[0]).normalize())
}

#[test]
fn ct_equals_ot_bit_for_bit_on_separated_convex_solids() {
    let spin = |v: Vec3| {
        let (s, c) = 0.6f32.sin_cos();
        let q = v - Vec3::new(1.0, 1.2, -0.6);
        Vec3::new(1.0 + c * q.x - s * q.z, 1.2 + q.y, -0.6 + s * q.x + c * q.z)
    };
    let objects = [
        cuboid(Vec3::new(-2.0, -0.3, -2.0), Vec3::new(2.0, 0.0, 2.0)),
        cuboid(Vec3::new(-1.2, 0.4, -1.0), Vec3::new(-0.2, 0.9, 0.2)),
        cuboid(Vec3::new(-1.0, 1.5, 0.8), Vec3::new(0.1, 1.9, 1.6)),
        cuboid_with(Vec3::new(0.6, 0.8, -1.0), Vec3::new(1.4, 1.6, -0.2), spin),
    ];
    let mut scene = Scene::default();
    for o in &objects {
        scene = scene.closed(o.clone());
    }
    let accel = scene.accel();
    let lights = [Vec3::new(0.3, 3.0, 0.2), Vec3::new(-2.5, 2.0, 1.5)];
    // r = 0.1: every gap between objects is wider.
    let make = |mode| {
        lmm(
            &accel,
            &scene,
            &lights,
            scene.bounds(),
            params(80, 2.0, mode),
        )
    };
    let (ct, ot) = (make(LocalVisibility::Ct), make(LocalVisibility::Ot));
    assert!((ct.lattice().r() - 0.1).abs() < 1e-6);
    let mut rng = Pcg64::seed_from_u64(3);
    let (mut cc, mut oc) = (Counters::default(), Counters::default());
    let mut partial = 0;
    for _ in 0..400 {
        let (p, n) = surface_point(&scene.tris, &mut rng);
        let s = sp(p, n);
        let a = all(&ct, &s, 2, &mut cc);
        let b = all(&ot, &s, 2, &mut oc);
        assert_eq!(a, b, "at {p:?} n {n:?}");
        for (i, &v) in a.iter().enumerate() {
            assert_eq!(
                v,
                ct.visibility(&s, i, &mut Counters::default()),
                "one light at a time"
            );
        }
        partial += a.iter().filter(|&&v| v > 0.0 && v < 1.0).count();
    }
    assert!(partial > 0, "some probes should sit in penumbrae");
    assert!(
        cc.short_rays < oc.short_rays / 10,
        "ct should spare most short rays"
    );
    assert_eq!(cc.open_fallbacks, 0);
}
