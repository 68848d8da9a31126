//! Shaded points on the contact line of a box standing on the ground: their
//! offset origin lies on the box's side face, so which side of that face it
//! is on is a matter of rounding. `ct` must not let their own segments
//! decide a light point's class (the segment to the viewpoint does), and
//! the classes (and every result) must not depend on whether they come
//! first.

use accel_grid::BruteForce;
use geometry::{Aabb, Vec3};
use lightmesh_core::{
    Counters, Lattice, LmmParams, LmmVisibility, LocalClass, LocalVisibility, ShadePoint,
};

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
    contact_scene_at(Vec3::ZERO)
}

/// The scene moved by `shift` along x and z (the ground's top stays at
/// y = 0, where the contact points are).
fn contact_scene_at(shift: Vec3) -> Contact {
    let bounds = Aabb::new(
        shift + Vec3::new(-2.0, -0.3, -2.0),
        shift + Vec3::new(2.0, 1.3, 2.0),
    );
    let l = Lattice::new(bounds, CC, KI).expect("lattice");
    let node = |k: f32| l.origin() + k * l.h() * Vec3::ONE;
    let (lo, hi) = (node(8.0), node(12.0));
    let b = Aabb::new(Vec3::new(lo.x, 0.0, lo.z), Vec3::new(hi.x, 0.55, hi.z));
    let ground = Aabb::new(
        shift + Vec3::new(-2.0, -0.3, -2.0),
        shift + Vec3::new(2.0, 0.0, 2.0),
    );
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

/// The scene's `ct` visibility for `lights`, every class by a parity
/// segment (these tests are about where that segment starts).
fn ct_vis<'a>(accel: &'a BruteForce, s: &Contact, lights: &[Vec3]) -> LmmVisibility<'a> {
    ct_vis_with(accel, s, lights, false)
}

/// The same with classes taken from a seen light where one decides
/// (`LmmParams::lit_classes`).
fn ct_vis_with<'a>(
    accel: &'a BruteForce,
    s: &Contact,
    lights: &[Vec3],
    lit_classes: bool,
) -> LmmVisibility<'a> {
    let p = LmmParams {
        lit_classes,
        ..params(CC, KI, LocalVisibility::Ct)
    };
    lmm(accel, &s.scene, lights, s.bounds, p)
}

/// Visibility of `n_lights` lights at every point, in order; the counters.
fn shade(vis: &LmmVisibility<'_>, points: &[ShadePoint], n_lights: usize) -> Counters {
    let mut c = Counters::default();
    for p in points {
        all(vis, p, n_lights, &mut c);
    }
    c
}

fn strictly_inside(b: Aabb, x: Vec3) -> bool {
    x.cmpgt(b.min).all() && x.cmplt(b.max).all()
}

/// Checks every decided class against the closed form (inside the ground
/// slab or the box); returns the inside and outside counts.
fn audit(l: &Lattice, classes: &[LocalClass], s: &Contact) -> (usize, usize) {
    let [nx, ny, _] = l.dims();
    let (mut inside, mut outside) = (0, 0);
    for (n, class) in classes.iter().enumerate() {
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
    (inside, outside)
}

/// A contact point's own parity segments start on the box's face, so the
/// light points it meets first take their parity from the segment to the
/// viewpoint, and come out right.
#[test]
fn contact_line_points_take_parity_from_the_viewpoint() {
    let s = contact_scene();
    let accel = s.scene.accel();
    let lights = [Vec3::new(0.4, 4.0, 0.3), Vec3::new(-3.0, 2.0, 1.0)];
    let ct = ct_vis(&accel, &s, &lights);
    let c = shade(&ct, &contact_points(s.b), 2);
    assert!(c.parity_segments > 50, "{c:?}");
    assert_eq!(c.ambiguous_parity, c.parity_segments, "{c:?}");
    assert_eq!(c.short_rays, c.surface_fallbacks, "{c:?}");
    let (inside, outside) = audit(ct.lattice(), &classes(&ct), &s);
    assert!(
        inside >= 10 && outside >= 40,
        "{inside} inside, {outside} outside"
    );
}

/// Far from the origin the margins grow with the coordinates' ulps, and
/// the segments to the viewpoint still give the closed form's classes.
#[test]
fn contact_line_parity_from_the_viewpoint_far_from_the_origin() {
    let shift = Vec3::new(3000.0, 0.0, -3000.0);
    let s = contact_scene_at(shift);
    let accel = s.scene.accel();
    let lights = [shift + Vec3::new(0.4, 4.0, 0.3)];
    let ct = ct_vis(&accel, &s, &lights).with_viewpoint(shift + Vec3::new(0.5, 2.0, 1.9));
    assert_eq!(ct.viewpoint(), Some(shift + Vec3::new(0.5, 2.0, 1.9)));
    let c = shade(&ct, &contact_points(s.b), 1);
    assert!(c.ambiguous_parity > 20, "{c:?}");
    let (inside, outside) = audit(ct.lattice(), &classes(&ct), &s);
    assert!(
        inside >= 5 && outside >= 20,
        "{inside} inside, {outside} outside"
    );
}

/// The same scene inside a closed room with the eye in it: the shaded
/// points' parity class is the room's inside, so the segments from light
/// points must go to the eye, not out of the scene (which would cross the
/// room's walls and call all of its air inside).
#[test]
fn contact_line_parity_goes_to_the_eye_inside_a_closed_room() {
    let mut s = contact_scene();
    s.scene = s.scene.closed(cuboid(
        Vec3::new(-3.0, -1.0, -3.0),
        Vec3::new(3.0, 3.0, 3.0),
    ));
    let accel = s.scene.accel();
    let lights = [Vec3::new(0.4, 2.5, 0.3)];
    let eye = Vec3::new(1.5, 1.1, 2.4);
    let contact = contact_points(s.b);

    let ct = ct_vis(&accel, &s, &lights).with_viewpoint(eye);
    let c = shade(&ct, &contact, 1);
    assert!(c.ambiguous_parity > 50, "{c:?}");
    let (inside, outside) = audit(ct.lattice(), &classes(&ct), &s);
    assert!(
        inside >= 10 && outside >= 40,
        "{inside} inside, {outside} outside"
    );

    // Without the eye the room's air is taken for the inside of an object:
    // every outside class comes out flipped. (The insides of the solids in
    // the room stay inside: parity is per shell, and they lie inside the
    // room's shell and their own.)
    let blind = ct_vis(&accel, &s, &lights);
    shade(&blind, &contact, 1);
    let flipped = count_differing(&classes(&blind), &classes(&ct));
    assert_eq!(flipped, outside);
}

/// An eye on a closed surface cannot say which side it is on; it is not
/// used, and the default (outside every object) stays.
#[test]
fn an_eye_on_a_closed_surface_is_not_used() {
    let s = contact_scene();
    let accel = s.scene.accel();
    let lights = [Vec3::new(0.4, 4.0, 0.3)];
    let default = ct_vis(&accel, &s, &lights)
        .viewpoint()
        .expect("ct has a viewpoint");
    let on_face = Vec3::new(s.b.max.x, 0.3, 0.5 * (s.b.min.z + s.b.max.z));
    assert_eq!(
        ct_vis(&accel, &s, &lights)
            .with_viewpoint(on_face)
            .viewpoint(),
        Some(default)
    );
    assert_eq!(
        ct_vis(&accel, &s, &lights)
            .with_viewpoint(Vec3::NAN)
            .viewpoint(),
        Some(default)
    );
    let clear = Vec3::new(0.5, 2.0, 1.9);
    assert_eq!(
        ct_vis(&accel, &s, &lights)
            .with_viewpoint(clear)
            .viewpoint(),
        Some(clear)
    );
}

/// Contact points first or last: the same value at every shaded point and
/// the same class at every light point, by parity segments and with
/// classes from the light, and each class agrees with the closed form
/// (inside the ground slab or the box).
#[test]
fn contact_line_points_do_not_change_classes_or_results() {
    let s = contact_scene();
    let accel = s.scene.accel();
    let lights = [Vec3::new(0.4, 4.0, 0.3)];
    let contact = contact_points(s.b);
    let others = other_points(s.b, ct_vis(&accel, &s, &lights).lattice().r());
    let run = |order: &[&[ShadePoint]]| {
        let vis = ct_vis(&accel, &s, &lights);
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

    let (inside, outside) = audit(ct_vis(&accel, &s, &lights).lattice(), &classes_first, &s);
    let lit_order = |order: &[&[ShadePoint]]| {
        let vis = ct_vis_with(&accel, &s, &lights, true).with_viewpoint(EYE);
        let values: Vec<Vec<Vec<f32>>> = order
            .iter()
            .map(|part| {
                part.iter()
                    .map(|p| all(&vis, p, 1, &mut Counters::default()))
                    .collect()
            })
            .collect();
        (values, classes(&vis))
    };
    // With classes from the light, contact points first or last still
    // give the same values and classes, and those of the parity route.
    let (lit_first, lit_classes_first) = lit_order(&[&contact, &others]);
    let (lit_last, lit_classes_last) = lit_order(&[&others, &contact]);
    assert_eq!(lit_first[0], lit_last[1], "contact points, lit");
    assert_eq!(lit_first[1], lit_last[0], "other points, lit");
    assert!(lit_classes_first == lit_classes_last && lit_classes_first == classes_first);
    assert!(
        inside > 20 && outside > 200,
        "{inside} inside, {outside} outside"
    );
}

/// Shades the contact and other points with classes from seen lights and
/// with parity segments only: the same classes at every light point, the
/// same values bit for bit, and the light route decides most classes.
fn lit_and_parity_agree(s: &Contact, lights: &[Vec3], eye: Vec3) -> Counters {
    let accel = s.scene.accel();
    let r = ct_vis(&accel, s, lights).lattice().r();
    let points: Vec<ShadePoint> = contact_points(s.b)
        .into_iter()
        .chain(other_points(s.b, r))
        .collect();
    let (_, lit) = assert_class_routes_agree(
        |lit| ct_vis_with(&accel, s, lights, lit).with_viewpoint(eye),
        &points,
        lights.len(),
        "contact scene",
    );
    let decided = lit.lit_classes + lit.parity_segments;
    assert!(lit.parity_segments * 4 < decided, "{lit:?}");
    lit
}

const EYE: Vec3 = Vec3::new(0.5, 2.0, 1.9);

#[test]
fn classes_from_seen_lights_equal_the_parity_classes() {
    let s = contact_scene();
    let lights = [Vec3::new(0.4, 4.0, 0.3), Vec3::new(-3.0, 2.0, 1.0)];
    lit_and_parity_agree(&s, &lights, EYE);
    let accel = s.scene.accel();
    let lit = ct_vis_with(&accel, &s, &lights, true).with_viewpoint(EYE);
    shade(&lit, &contact_points(s.b), 2);
    let (inside, outside) = audit(lit.lattice(), &classes(&lit), &s);
    assert!(
        inside >= 10 && outside >= 40,
        "{inside} inside, {outside} outside"
    );
}

/// In a closed room with the eye inside, a light in the room is in the
/// eye's class: the points that see it are outside, as by parity to the
/// eye. Without the eye no light decides a class: against the default
/// viewpoint outside the room, the light and all it sees would be
/// "inside".
#[test]
fn classes_from_seen_lights_follow_the_eye_inside_a_closed_room() {
    let mut s = contact_scene();
    s.scene = s.scene.closed(cuboid(
        Vec3::new(-3.0, -1.0, -3.0),
        Vec3::new(3.0, 3.0, 3.0),
    ));
    let lights = [Vec3::new(0.4, 2.5, 0.3)];
    let eye = Vec3::new(1.5, 1.1, 2.4);
    lit_and_parity_agree(&s, &lights, eye);
    let accel = s.scene.accel();
    let blind = ct_vis_with(&accel, &s, &lights, true);
    let c = shade(&blind, &other_points(s.b, blind.lattice().r()), 1);
    assert_eq!(c.lit_classes, 0, "{c:?}");
    assert!(c.parity_segments > 100, "{c:?}");
}

/// A light in a closed lantern box beside the standing box: light points
/// inside the lantern see it and take its class, inside, with no parity
/// segment; the ground next to the lantern stays dark.
#[test]
fn a_light_shut_in_a_closed_box_gives_its_points_the_inside_class() {
    let mut s = contact_scene();
    let lantern = Aabb::new(Vec3::new(-1.6, 0.0, -1.6), Vec3::new(-0.7, 0.8, -0.7));
    s.scene = s.scene.closed(cuboid(lantern.min, lantern.max));
    let lights = [Vec3::new(-1.1, 0.45, -1.2)];
    let accel = s.scene.accel();
    let lit = ct_vis_with(&accel, &s, &lights, true).with_viewpoint(EYE);
    let mut ground = Vec::new();
    for i in 0..12 {
        for k in 0..12 {
            let p = Vec3::new(-1.95 + 0.1 * i as f32, 0.0, -1.95 + 0.1 * k as f32);
            if !(p.x > lantern.min.x - 1e-3 && p.z > lantern.min.z - 1e-3) {
                ground.push(sp(p, UP));
            }
        }
    }
    let mut c = Counters::default();
    for p in &ground {
        assert_eq!(all(&lit, p, 1, &mut c), vec![0.0], "{:?}", p.p);
    }
    let l = lit.lattice();
    let [nx, ny, _] = l.dims();
    let mut in_lantern = 0;
    for (n, class) in classes(&lit).iter().enumerate() {
        let n = n as u32;
        let x = l.point([n % nx, (n / nx) % ny, n / (nx * ny)]);
        if strictly_inside(lantern, x) && *class != LocalClass::Unknown {
            assert!(
                matches!(class, LocalClass::Inside | LocalClass::SurfaceNear),
                "{x:?}: {class:?}"
            );
            in_lantern += usize::from(*class == LocalClass::Inside);
        }
    }
    assert!(in_lantern >= 5 && c.lit_classes >= 5, "{in_lantern}, {c:?}");
}

/// A light on the ground's top face, or a hair above it, is closer to the
/// face than the untested last stretch of a shadow segment: a light point
/// inside the ground would see it. It decides no class.
#[test]
fn a_light_on_a_closed_surface_decides_no_class() {
    let s = contact_scene();
    let accel = s.scene.accel();
    for y in [0.0, 1e-6] {
        let lights = [Vec3::new(1.7, y, 1.6)];
        let lit = ct_vis_with(&accel, &s, &lights, true).with_viewpoint(EYE);
        let c = shade(&lit, &other_points(s.b, lit.lattice().r()), 1);
        assert_eq!(c.lit_classes, 0, "light at y = {y}: {c:?}");
        // In the ground's plane the light is behind every ground point,
        // which then forms no set; the box's faces still classify.
        let segments = if y > 0.0 { 100 } else { 30 };
        assert!(c.parity_segments > segments, "{c:?}");
    }
}
