//! Shaded points on the contact line of a box standing on the ground: their
//! offset origin lies on the box's side face, so which side of that face it
//! is on is a matter of rounding. `ct` must not let them decide a light
//! point's class, and the classes (and every result) must not depend on
//! whether they come first.

use geometry::{Aabb, Vec3};
use lightmesh_core::{Counters, Lattice, LmmVisibility, LocalClass, LocalVisibility, ShadePoint};

use crate::common::*;

const CC: u32 = 20;
const KI: f32 = 2.0;

struct Contact {
    scene: Scene,
    bounds: Aabb,
    /// The standing box, its sides on node planes of the lattice.
    b: Aabb,
    ground: Aabb,
}

fn contact_scene() -> Contact {
    let bounds = Aabb::new(Vec3::new(-2.0, -0.3, -2.0), Vec3::new(2.0, 1.3, 2.0));
    let l = Lattice::new(bounds, CC, KI).expect("lattice");
    let node = |k: f32| l.origin() + k * l.h() * Vec3::ONE;
    let (lo, hi) = (node(8.0), node(12.0));
    let b = Aabb::new(Vec3::new(lo.x, 0.0, lo.z), Vec3::new(hi.x, 0.55, hi.z));
    let ground = Aabb::new(Vec3::new(-2.0, -0.3, -2.0), Vec3::new(2.0, 0.0, 2.0));
    let scene = Scene::default()
        .closed(cuboid(ground.min, ground.max))
        .closed(cuboid(b.min, b.max));
    Contact {
        scene,
        bounds,
        b,
        ground,
    }
}

/// Ground points exactly on the box's base edges and corners.
fn contact_points(b: Aabb) -> Vec<ShadePoint> {
    let mut pts = Vec::new();
    for k in 0..=32 {
        let f = k as f32 / 32.0;
        let x = b.min.x + f * b.extent().x;
        let z = b.min.z + f * b.extent().z;
        for p in [
            Vec3::new(b.min.x, 0.0, z),
            Vec3::new(b.max.x, 0.0, z),
            Vec3::new(x, 0.0, b.min.z),
            Vec3::new(x, 0.0, b.max.z),
        ] {
            pts.push(sp(p, UP));
        }
    }
    pts
}

/// Ground points around the box (not touching it) and points on its top
/// and on two of its sides.
fn other_points(b: Aabb, r: f32) -> Vec<ShadePoint> {
    let mut pts = Vec::new();
    let step = 0.37 * r;
    for i in -3..=14 {
        for k in -3..=14 {
            let p = Vec3::new(b.min.x + i as f32 * step, 0.0, b.min.z + k as f32 * step);
            let off_box = p.x < b.min.x - 1e-3
                || p.x > b.max.x + 1e-3
                || p.z < b.min.z - 1e-3
                || p.z > b.max.z + 1e-3;
            if off_box {
                pts.push(sp(p, UP));
            }
        }
    }
    for k in 1..8 {
        for j in 1..8 {
            let (u, v) = (k as f32 / 8.0, j as f32 / 8.0);
            let e = b.extent();
            pts.push(sp(b.min + Vec3::new(u * e.x, e.y, v * e.z), UP));
            pts.push(sp(b.min + Vec3::new(0.0, u * e.y, v * e.z), -Vec3::X));
            pts.push(sp(b.min + Vec3::new(u * e.x, v * e.y, e.z), Vec3::Z));
        }
    }
    pts
}

fn classes(vis: &LmmVisibility<'_>) -> Vec<LocalClass> {
    let [nx, ny, nz] = vis.lattice().dims();
    let mut out = Vec::new();
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                out.push(vis.mesh().point_state([i, j, k]).class);
            }
        }
    }
    out
}

fn strictly_inside(b: Aabb, x: Vec3) -> bool {
    x.cmpgt(b.min).all() && x.cmplt(b.max).all()
}

/// Every pair of a contact point is filtered by an exact short ray, so its
/// results equal `ot`'s, and none of them decides a class.
#[test]
fn contact_line_points_filter_like_ot_and_decide_no_class() {
    let s = contact_scene();
    let accel = s.scene.accel();
    let lights = [Vec3::new(0.4, 4.0, 0.3), Vec3::new(-3.0, 2.0, 1.0)];
    let make = |mode| lmm(&accel, &s.scene, &lights, s.bounds, params(CC, KI, mode));
    let (ct, ot) = (make(LocalVisibility::Ct), make(LocalVisibility::Ot));
    let (mut cc, mut oc) = (Counters::default(), Counters::default());
    for p in contact_points(s.b) {
        assert_eq!(all(&ct, &p, 2, &mut cc), all(&ot, &p, 2, &mut oc), "{p:?}");
    }
    assert!(cc.ambiguous_parity > 1000, "{cc:?}");
    assert_eq!(cc.parity_segments, 0, "{cc:?}");
    assert_eq!(cc.short_rays, oc.short_rays);
    assert!(classes(&ct).iter().all(|&c| c == LocalClass::Unknown));
}

/// Contact points first or last: the same value at every shaded point and
/// the same class at every light point, and each class agrees with the
/// closed form (inside the ground slab or the box).
#[test]
fn contact_line_points_do_not_change_classes_or_results() {
    let s = contact_scene();
    let accel = s.scene.accel();
    let lights = [Vec3::new(0.4, 4.0, 0.3)];
    let contact = contact_points(s.b);
    let make = || {
        lmm(
            &accel,
            &s.scene,
            &lights,
            s.bounds,
            params(CC, KI, LocalVisibility::Ct),
        )
    };
    let others = other_points(s.b, make().lattice().r());
    let run = |order: &[&[ShadePoint]]| {
        let vis = make();
        let mut c = Counters::default();
        let mut values: Vec<Vec<Vec<f32>>> = Vec::new();
        for part in order {
            values.push(part.iter().map(|p| all(&vis, p, 1, &mut c)).collect());
        }
        (values, classes(&vis), c)
    };
    let (first, classes_first, c) = run(&[&contact, &others]);
    let (last, classes_last, _) = run(&[&others, &contact]);
    assert_eq!(first[0], last[1], "contact points");
    assert_eq!(first[1], last[0], "other points");
    assert_eq!(classes_first, classes_last);
    assert!(c.parity_segments > 500, "{c:?}");

    let l = *make().lattice();
    let [nx, ny, _] = l.dims();
    let (mut inside, mut outside) = (0, 0);
    for (n, class) in classes_first.iter().enumerate() {
        let n = n as u32;
        let idx = [n % nx, (n / nx) % ny, n / (nx * ny)];
        let x = l.point(idx);
        let want = strictly_inside(s.ground, x) || strictly_inside(s.b, x);
        match class {
            LocalClass::Inside => {
                assert!(want, "{idx:?} at {x:?} classified inside");
                inside += 1;
            }
            LocalClass::Outside => {
                assert!(!want, "{idx:?} at {x:?} classified outside");
                outside += 1;
            }
            _ => {}
        }
    }
    assert!(
        inside > 20 && outside > 200,
        "{inside} inside, {outside} outside"
    );
}
