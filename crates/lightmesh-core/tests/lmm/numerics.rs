//! Edge cases of the lattice: shaded points on nodes, faces and the
//! lattice's far corner; radii below one step; a single step; flat scenes.

use accel_grid::Accelerator;
use geometry::{Aabb, Ray, Vec3};
use lightmesh_core::{
    Counters, Lattice, LmmError, LmmVisibility, LocalVisibility, ObjectSpan, ShadePoint,
};

use crate::common::*;

fn lit_ground() -> Scene {
    Scene::default().closed(cuboid(
        Vec3::new(-1.0, -0.2, -1.0),
        Vec3::new(1.0, 0.0, 1.0),
    ))
}

/// Light points with |x - P| < r and n . (x - P) >= 0, by scanning the whole
/// lattice.
fn brute_set(l: &Lattice, s: &ShadePoint) -> Vec<Vec3> {
    let [nx, ny, nz] = l.dims();
    let mut out = Vec::new();
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                let x = l.point([i, j, k]);
                if (x - s.p).length_squared() < l.r() * l.r() && s.n.dot(x - s.p) >= 0.0 {
                    out.push(x);
                }
            }
        }
    }
    out
}

#[test]
fn points_on_nodes_faces_and_the_far_corner_get_the_full_set() {
    let scene = lit_ground();
    let accel = scene.accel();
    // One light in front of each case's surface (a point with every light
    // behind it forms no set), the other behind some of them.
    let lights = [Vec3::new(0.2, 5.0, 0.1), Vec3::new(-5.0, -5.0, 0.1)];
    let vis = lmm(
        &accel,
        &scene,
        &lights,
        scene.bounds(),
        params(12, 1.7, LocalVisibility::None),
    );
    let l = *vis.lattice();
    let node = [6, 4, 5];
    let far = l.dims().map(|d| d - 1);
    let h = l.h();
    let cases = [
        sp(l.point(node), UP),
        sp(l.point(node) + Vec3::new(0.0, 0.3 * h, 0.7 * h), UP),
        sp(l.point(node) + Vec3::new(0.5 * h, 0.5 * h, 0.0), -Vec3::X),
        sp(l.point(far), UP),
        sp(l.point(far), -UP),
        sp(l.point([0, 0, 0]), Vec3::new(1.0, 1.0, 1.0).normalize()),
    ];
    for s in cases {
        let mut c = Counters::default();
        let vs = all(&vis, &s, 2, &mut c);
        let set = brute_set(&l, &s);
        assert_eq!(c.set_size_sum, set.len() as u64, "set size at {s:?}");
        assert!(!set.is_empty());
        for (&v, &light) in vs.iter().zip(&lights) {
            let lit = set
                .iter()
                .filter(|&&x| !accel.occluded(&Ray::segment(x, light), 0.0, 1.0 - 1e-5))
                .count();
            if s.n.dot(light - s.p) > 0.0 {
                assert_eq!(v, lit as f32 / set.len() as f32, "at {s:?}");
            } else {
                assert_eq!(v, 0.0, "light behind the surface");
            }
        }
    }
}

#[test]
fn a_radius_below_one_step_falls_back_to_exact_rays_when_the_set_is_empty() {
    // A floating box shadows part of the ground.
    let scene = lit_ground().closed(cuboid(Vec3::new(-0.3, 0.5, -0.3), Vec3::new(0.3, 0.6, 0.3)));
    let accel = scene.accel();
    let light = Vec3::new(0.1, 2.0, 0.0);
    let vis = lmm(
        &accel,
        &scene,
        &[light],
        scene.bounds(),
        params(10, 0.4, LocalVisibility::Ct),
    );
    let l = *vis.lattice();
    let mut c = Counters::default();
    let mut shadowed = 0;
    let mut probes = 0;
    for i in 2..l.dims()[0] - 3 {
        for k in 2..l.dims()[2] - 3 {
            // Cell centres are 0.87 h from every node: beyond r = 0.4 h.
            let centre = l.point([i, 0, k]) + Vec3::splat(0.5 * l.h());
            let s = sp(Vec3::new(centre.x, 0.0, centre.z), UP);
            let before = c.empty_set_fallbacks;
            let v = all(&vis, &s, 1, &mut c)[0];
            if c.empty_set_fallbacks > before {
                assert_eq!(v, rt(&accel, &s, light), "fallback at {s:?} is exact");
                shadowed += usize::from(v == 0.0);
            }
            probes += 1;
        }
    }
    assert!(c.empty_set_fallbacks > 0 && c.empty_set_fallbacks <= probes);
    assert!(shadowed > 0, "some fallbacks should land in the shadow");
}

#[test]
fn one_step_and_flat_scenes_work() {
    let scene = lit_ground();
    let accel = scene.accel();
    let light = Vec3::new(0.0, 4.0, 0.0);
    let vis = lmm(
        &accel,
        &scene,
        &[light],
        scene.bounds(),
        params(1, 1.0, LocalVisibility::Ct),
    );
    let mut c = Counters::default();
    for p in [
        Vec3::ZERO,
        Vec3::new(0.9, 0.0, -0.9),
        Vec3::new(-1.0, 0.0, 1.0),
    ] {
        assert_eq!(all(&vis, &sp(p, UP), 1, &mut c)[0], 1.0, "at {p:?}");
    }
    // A single open quad in the plane y = 0 (flat box) and one in x = 0
    // (zero X extent: h comes from the largest extent).
    let floor = Scene::default().open(quad(
        Vec3::new(-1.0, 0.0, -1.0),
        Vec3::new(1.0, 0.0, -1.0),
        Vec3::new(1.0, 0.0, 1.0),
        Vec3::new(-1.0, 0.0, 1.0),
    ));
    let wall = Scene::default().open(quad(
        Vec3::new(0.0, -1.0, -1.0),
        Vec3::new(0.0, 1.0, -1.0),
        Vec3::new(0.0, 1.0, 1.0),
        Vec3::new(0.0, -1.0, 1.0),
    ));
    for (scene, n) in [(floor, UP), (wall, Vec3::X)] {
        let accel = scene.accel();
        let light = 3.0 * n + Vec3::new(0.1, 0.1, 0.1);
        for mode in LocalVisibility::ALL {
            let vis = lmm(
                &accel,
                &scene,
                &[light],
                scene.bounds(),
                params(20, 2.0, mode),
            );
            assert!((vis.lattice().h() - 0.1).abs() < 1e-6);
            let mut c = Counters::default();
            assert_eq!(
                all(&vis, &sp(Vec3::new(0.0, 0.0, 0.3), n), 1, &mut c)[0],
                1.0,
                "{mode}"
            );
        }
    }
}

#[test]
fn bad_inputs_are_errors_and_nan_points_do_not_panic() {
    let scene = lit_ground();
    let accel = scene.accel();
    let p = params(10, 2.0, LocalVisibility::Ct);
    let bounds = scene.bounds();
    let error = |lights: Vec<Vec3>, bounds: Aabb, objects: &[ObjectSpan]| {
        LmmVisibility::new(&accel, lights, bounds, p, objects, None).expect_err("a bad input")
    };
    let tris = accel.triangles().len();
    let n = tris as u32;
    let cover = |covered| LmmError::ObjectSpansCover {
        covered,
        triangles: tris,
    };
    let order = |span| LmmError::ObjectSpanOutOfOrder { span };
    for (objects, want) in [
        (vec![ObjectSpan::closed(0..3)], cover(3)),
        (
            vec![ObjectSpan::closed(0..n), ObjectSpan::open(n..n + 1)],
            cover(tris + 1),
        ),
        (vec![ObjectSpan::closed(1..n)], order(0)),
        (
            vec![ObjectSpan::open(0..2), ObjectSpan::closed(1..n)],
            order(1),
        ),
    ] {
        assert_eq!(error(vec![Vec3::Y], bounds, &objects), want, "{objects:?}");
    }
    let nan_light = vec![Vec3::Y, Vec3::new(f32::NAN, 1.0, 0.0)];
    assert_eq!(
        error(nan_light, bounds, &scene.objects),
        LmmError::NonFiniteLight(1)
    );
    let bad_bounds = Aabb::new(Vec3::ZERO, Vec3::splat(f32::INFINITY));
    assert_eq!(
        error(vec![Vec3::Y], bad_bounds, &scene.objects),
        LmmError::NonFiniteBounds {
            min: [0.0; 3],
            max: [f32::INFINITY; 3]
        }
    );
    let vis = lmm(&accel, &scene, &[Vec3::new(0.0, 3.0, 0.0)], bounds, p);
    let mut c = Counters::default();
    // A NaN point faces no light: 0, with no set and no ray.
    let v = all(&vis, &sp(Vec3::splat(f32::NAN), UP), 1, &mut c)[0];
    assert_eq!(v, 0.0);
    assert_eq!((c.sets, c.shadow_rays), (0, 0));
    // Far outside the lattice: an empty set, answered exactly.
    let far = sp(Vec3::new(1e6, 0.0, 0.0), UP);
    let v = all(&vis, &far, 1, &mut c)[0];
    assert_eq!(v, rt(&accel, &far, Vec3::new(0.0, 3.0, 0.0)));
    assert_eq!(c.empty_set_fallbacks, 1);
}
