//! "Gazebo": the paper's smallest scene (326 triangles, 2 point lights). An
//! octagonal gazebo on a lawn: floor slab, eight posts, a low wall on seven
//! sides, two benches inside and a pyramid roof with an eave.

use std::f32::consts::{FRAC_PI_2, FRAC_PI_8, PI};

use glam::{Quat, Vec2, Vec3};

use super::mesh::{block, lathe};
use super::model::{ground_samples, CameraDef, Light, MaterialDef, SceneModel};

pub const SEED: u64 = 0x006a_7eb0;

const FLOOR_R: f32 = 2.8;
const FLOOR_TOP: f32 = 0.25;
const POST_R: f32 = 2.45;
const POST_TOP: f32 = 2.65;

fn materials() -> Vec<MaterialDef> {
    vec![
        MaterialDef {
            name: "grass",
            kd: [0.25, 0.5, 0.18],
            ks: [0.0, 0.0, 0.0],
            ns: 1.0,
            mirror: false,
        },
        // Polished stone: the one slightly mirroring material here.
        MaterialDef {
            name: "stone",
            kd: [0.6, 0.58, 0.55],
            ks: [0.12, 0.12, 0.12],
            ns: 80.0,
            mirror: true,
        },
        MaterialDef {
            name: "wood",
            kd: [0.55, 0.36, 0.2],
            ks: [0.05, 0.05, 0.05],
            ns: 20.0,
            mirror: false,
        },
        MaterialDef {
            name: "paint",
            kd: [0.85, 0.84, 0.8],
            ks: [0.1, 0.1, 0.1],
            ns: 40.0,
            mirror: false,
        },
        MaterialDef {
            name: "roof",
            kd: [0.6, 0.2, 0.15],
            ks: [0.08, 0.08, 0.08],
            ns: 30.0,
            mirror: false,
        },
    ]
}

/// Rotation about +y that turns local +x into the tangent of the octagon
/// at angle `a` (measured from +x towards +z, as `lathe` does).
fn facing_tangent(a: f32) -> Quat {
    Quat::from_rotation_y(-(a + FRAC_PI_2))
}

fn on_circle(r: f32, a: f32, y: f32) -> Vec3 {
    Vec3::new(r * a.cos(), y, r * a.sin())
}

pub fn build() -> SceneModel {
    let mut s = SceneModel::new("gazebo", SEED, materials());
    s.add_ground("grass", Vec2::new(5.0, 5.5));
    let floor = lathe(
        &[
            (0.0, 0.0),
            (FLOOR_R, 0.0),
            (FLOOR_R, FLOOR_TOP),
            (0.0, FLOOR_TOP),
        ],
        8,
    );
    s.add("floor", "stone", floor);
    let step = PI / 4.0;
    for j in 0..8 {
        let a = j as f32 * step;
        let post = block(Vec3::new(0.2, POST_TOP - FLOOR_TOP, 0.2));
        s.add(
            format!("post_{j}"),
            "paint",
            post.placed(facing_tangent(a), on_circle(POST_R, a, FLOOR_TOP)),
        );
    }
    // A low wall between neighbouring posts, leaving the side facing the
    // camera (between posts 0 and 1) open as the entrance.
    let edge = 2.0 * POST_R * FRAC_PI_8.sin();
    for j in 1..8 {
        let a = (j as f32 + 0.5) * step;
        let wall = block(Vec3::new(edge - 0.4, 0.9, 0.08));
        let centre = on_circle(POST_R * FRAC_PI_8.cos(), a, FLOOR_TOP);
        s.add(
            format!("wall_{j}"),
            "paint",
            wall.placed(facing_tangent(a), centre),
        );
    }
    for (k, j) in [4.5f32, 6.5].into_iter().enumerate() {
        let a = j * step;
        let rot = facing_tangent(a);
        let centre = on_circle(POST_R * FRAC_PI_8.cos() - 0.29, a, FLOOR_TOP);
        let mut bench = block(Vec3::new(1.1, 0.05, 0.38)).translated(Vec3::new(0.0, 0.42, 0.0));
        for x in [-0.45, 0.45] {
            bench.append(block(Vec3::new(0.05, 0.42, 0.32)).translated(Vec3::new(x, 0.0, 0.0)));
        }
        s.add(format!("bench_{k}"), "wood", bench.placed(rot, centre));
    }
    let roof = lathe(
        &[
            (0.0, POST_TOP),
            (3.1, POST_TOP),
            (3.1, POST_TOP + 0.15),
            (0.0, 4.3),
        ],
        8,
    );
    s.add("roof", "roof", roof);

    s.camera = CameraDef {
        eye: Vec3::new(7.0, 3.4, 8.6),
        target: Vec3::new(0.0, 1.4, 0.0),
        vfov_deg: 42.0,
    };
    s.ambient = Vec3::splat(0.12);
    // A warm key light from the left, low enough to shine under the eave,
    // so posts and walls throw shadows across the floor and the lawn
    // towards the right; a cooler, weaker fill from near the camera.
    s.lights = vec![
        Light {
            name: "key".into(),
            position: Vec3::new(-6.5, 5.0, -2.0),
            intensity: Vec3::new(1.0, 0.95, 0.85),
        },
        Light {
            name: "fill".into(),
            position: Vec3::new(4.5, 7.0, 6.5),
            intensity: Vec3::new(0.3, 0.33, 0.4),
        },
    ];
    let samples = ground_samples(Vec2::ZERO, Vec2::new(4.5, 5.0), 9);
    s.add_variant("gazebo", 2, &samples, 0.9);
    s
}
