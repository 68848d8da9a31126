//! `ct` classes from a seen light against classes from parity segments
//! alone, on random scenes: boxes turned about the vertical, standing on a
//! ground slab (contact lines) or floating, lights above them, shut inside
//! one of them and lying on a face, and shaded points found by rays from
//! the eye, as a renderer finds them. The two routes must give the same
//! class at every light point and the same value at every shaded point.

use accel_grid::{Accelerator, BruteForce};
use geometry::{Aabb, Ray, Vec3};
use lightmesh_core::{Counters, LmmParams, LocalClass, LocalVisibility, ShadePoint};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

use crate::common::*;

/// The light shut inside one of the boxes.
const LANTERN: usize = 2;

struct RandomScene {
    scene: Scene,
    bounds: Aabb,
    lights: Vec<Vec3>,
    eye: Vec3,
}

/// A box of random size and turn at `at` (its base centre), as triangles.
fn turned_box(at: Vec3, half: Vec3, turn: f32) -> Vec<[Vec3; 3]> {
    let (s, c) = turn.sin_cos();
    cuboid_with(
        Vec3::new(-half.x, 0.0, -half.z),
        Vec3::new(half.x, 2.0 * half.y, half.z),
        |v| at + Vec3::new(c * v.x - s * v.z, v.y, s * v.x + c * v.z),
    )
}

fn random_scene(seed: u64) -> RandomScene {
    let mut rng = Pcg64::seed_from_u64(seed);
    let mut scene = Scene::default().closed(cuboid(
        Vec3::new(-3.0, -0.4, -3.0),
        Vec3::new(3.0, 0.0, 3.0),
    ));
    // Boxes on a jittered 3 x 3 layout, so that none overlaps another;
    // every other one floats.
    let mut centres = Vec::new();
    for i in 0..3 {
        for k in 0..3 {
            let at = Vec3::new(
                -2.0 + 2.0 * i as f32 + rng.gen_range(-0.25..0.25),
                if (i + k) % 2 == 0 {
                    0.0
                } else {
                    rng.gen_range(0.2..0.8)
                },
                -2.0 + 2.0 * k as f32 + rng.gen_range(-0.25..0.25),
            );
            let half = Vec3::new(
                rng.gen_range(0.2..0.5),
                rng.gen_range(0.15..0.6),
                rng.gen_range(0.2..0.5),
            );
            scene = scene.closed(turned_box(at, half, rng.gen_range(0.0..1.5)));
            centres.push((at, half));
        }
    }
    let (lantern, half) = centres[rng.gen_range(0..centres.len())];
    let face = scene.tris[rng.gen_range(12..scene.tris.len())];
    let lights = vec![
        Vec3::new(rng.gen_range(-2.0..2.0), 4.0, rng.gen_range(-2.0..2.0)),
        Vec3::new(-4.0, rng.gen_range(1.5..3.0), rng.gen_range(-1.0..1.0)),
        lantern + Vec3::new(0.0, half.y, 0.0), // LANTERN
        (face[0] + face[1] + face[2]) / 3.0,
    ];
    let bounds = scene.bounds();
    RandomScene {
        scene,
        bounds,
        lights,
        eye: Vec3::new(rng.gen_range(-1.0..1.0), 5.0, 6.0),
    }
}

/// Points where rays from the eye hit the scene, from barycentrics, with
/// the geometric normal turned to the eye (the renderer's rule).
fn seen_points(s: &RandomScene, accel: &BruteForce, n: usize, seed: u64) -> Vec<ShadePoint> {
    let mut rng = Pcg64::seed_from_u64(seed);
    let mut out = Vec::new();
    while out.len() < n {
        let target = Vec3::new(
            rng.gen_range(-3.0..3.0),
            rng.gen_range(0.0..1.5),
            rng.gen_range(-3.0..3.0),
        );
        let ray = Ray::new(s.eye, target - s.eye);
        let Some(hit) = accel.intersect(&ray, 0.0, f32::INFINITY) else {
            continue;
        };
        let [a, b, c] = s.scene.tris[hit.prim as usize];
        let p = (1.0 - hit.u - hit.v) * a + hit.u * b + hit.v * c;
        let mut normal = (b - a).cross(c - a).normalize();
        if normal.dot(ray.dir) > 0.0 {
            normal = -normal;
        }
        out.push(sp(p, normal));
    }
    out
}

/// Shades `points` with classes from seen lights and with parity segments
/// only; asserts the same classes and values. Returns the first run's
/// counters and how many light points inside a box see its lantern.
fn compare_routes(s: &RandomScene, points: &[ShadePoint], what: &str) -> (Counters, usize) {
    let accel = s.scene.accel();
    let make = |lit_classes| {
        let p = LmmParams {
            lit_classes,
            ..params(40, 2.0, LocalVisibility::Ct)
        };
        lmm(&accel, &s.scene, &s.lights, s.bounds, p).with_viewpoint(s.eye)
    };
    let (vis, lit) = assert_class_routes_agree(make, points, s.lights.len(), what);
    let [nx, ny, _] = vis.lattice().dims();
    let in_lantern = (0..vis.lattice().points_total() as u32)
        .filter(|&n| {
            let state = vis
                .mesh()
                .point_state([n % nx, (n / nx) % ny, n / (nx * ny)]);
            state.class == LocalClass::Inside && state.visibility.is_some_and(|v| v[LANTERN])
        })
        .count();
    (lit, in_lantern)
}

#[test]
fn classes_from_seen_lights_equal_parity_classes_on_random_scenes() {
    let mut total = Counters::default();
    let mut lantern_points = 0;
    for seed in 0..6 {
        let s = random_scene(seed);
        let points = seen_points(&s, &s.scene.accel(), 600, 100 + seed);
        let (lit, in_lantern) = compare_routes(&s, &points, &format!("seed {seed}"));
        total += lit;
        lantern_points += in_lantern;
    }
    assert!(
        total.lit_classes > 4 * total.parity_segments,
        "the light route should decide most classes: {total:?}"
    );
    assert!(
        lantern_points > 0,
        "no light point inside a box saw its lantern"
    );
}

/// 30 lights: only the first 27 have their bits in the flag word and may
/// decide classes; the last three (bits in the next word) take no part.
/// One light at a time sees the scene, the other 29 are shut in a closed
/// box far outside the lattice, where no light point sees them: light 26
/// alone decides classes, light 27 alone decides none.
#[test]
fn lights_past_the_flag_word_decide_no_class() {
    let one_visible = |visible: usize| {
        let mut s = random_scene(0);
        let sky = s.lights[0];
        let shut = Vec3::new(100.0, 0.0, 0.0);
        // The lattice keeps the scene's own bounds.
        s.scene = s.scene.closed(cuboid(shut - Vec3::ONE, shut + Vec3::ONE));
        s.lights = (0..30)
            .map(|i| if i == visible { sky } else { shut })
            .collect();
        let points = seen_points(&s, &s.scene.accel(), 200, 7);
        compare_routes(&s, &points, &format!("light {visible} of 30")).0
    };
    let last_in_word = one_visible(26);
    assert!(last_in_word.lit_classes > 0, "{last_in_word:?}");
    let first_past = one_visible(27);
    assert_eq!(first_past.lit_classes, 0, "{first_past:?}");
    assert!(first_past.parity_segments > 0, "{first_past:?}");
}
