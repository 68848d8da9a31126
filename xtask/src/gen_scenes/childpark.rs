//! "Child park": the paper's middle scene (27,296 triangles, 4 point
//! lights; 2 lights in its local-visibility tables). A playground on a lawn:
//! swings with link chains, two slides, a climbing frame, a sandbox, a
//! merry-go-round, a seesaw, benches, balls, and trees around it.

use std::f32::consts::{FRAC_PI_2, PI};

use glam::{Quat, Vec2, Vec3};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

use super::layout::Footprints;
use super::mesh::{block, cuboid, cylinder, frustum, icosphere, lathe, rod, sweep, torus, Mesh};
use super::model::{ground_samples, CameraDef, Light, MaterialDef, SceneModel};

pub const SEED: u64 = 0xc41d_9a2c;

const GROUND_HALF: Vec2 = Vec2::new(16.0, 13.0);

fn mat(name: &'static str, kd: [f32; 3], ks: f32, ns: f32) -> MaterialDef {
    MaterialDef {
        name,
        kd,
        ks: [ks; 3],
        ns,
        mirror: false,
    }
}

fn materials() -> Vec<MaterialDef> {
    vec![
        mat("grass", [0.22, 0.45, 0.16], 0.0, 1.0),
        mat("wood", [0.55, 0.36, 0.2], 0.05, 20.0),
        mat("red", [0.75, 0.12, 0.1], 0.2, 60.0),
        mat("blue", [0.12, 0.25, 0.7], 0.2, 60.0),
        mat("yellow", [0.85, 0.7, 0.1], 0.2, 60.0),
        mat("iron", [0.3, 0.3, 0.32], 0.3, 80.0),
        mat("sand", [0.85, 0.75, 0.5], 0.0, 1.0),
        mat("bark", [0.35, 0.24, 0.15], 0.0, 1.0),
        mat("leaves", [0.2, 0.5, 0.15], 0.05, 10.0),
        mat("fir", [0.1, 0.32, 0.14], 0.05, 10.0),
        // Polished steel slide chutes: the slightly mirroring material.
        MaterialDef {
            name: "steel",
            kd: [0.45, 0.46, 0.48],
            ks: [0.35, 0.35, 0.35],
            ns: 120.0,
            mirror: true,
        },
    ]
}

/// Places `mesh`, built around the origin, at ground position `at`
/// turned by `yaw` about +y.
fn put(mesh: Mesh, at: Vec2, yaw: f32) -> Mesh {
    mesh.placed(Quat::from_rotation_y(yaw), Vec3::new(at.x, 0.0, at.y))
}

pub fn build() -> SceneModel {
    let mut s = SceneModel::new("childpark", SEED, materials());
    let mut rng = Pcg64::seed_from_u64(SEED);
    let mut free = Footprints::default();
    s.add_ground("grass", GROUND_HALF);

    let swings_at = Vec2::new(0.0, -6.0);
    free.add(swings_at, 2.8);
    add_swings(&mut s, swings_at);
    for (name, at, yaw) in [
        ("slide_a", Vec2::new(-8.5, 1.5), 0.0),
        ("slide_b", Vec2::new(7.0, 5.5), PI * 0.75),
    ] {
        free.add(at + Vec2::from_angle(-yaw) * 1.5, 2.6);
        add_slide(&mut s, name, at, yaw);
    }
    let climb_at = Vec2::new(7.5, -5.0);
    free.add(climb_at, 1.9);
    add_climbing_frame(&mut s, climb_at);
    let sand_at = Vec2::new(-7.5, -5.5);
    free.add(sand_at, 2.2);
    add_sandbox(&mut s, sand_at);
    let merry_at = Vec2::new(0.0, 2.5);
    free.add(merry_at, 1.6);
    add_merry_go_round(&mut s, merry_at);
    let seesaw_at = Vec2::new(-2.5, 8.0);
    free.add(seesaw_at, 1.7);
    add_seesaw(&mut s, seesaw_at);
    for (k, (at, yaw)) in [
        (Vec2::new(-4.0, -9.5), 0.0),
        (Vec2::new(4.0, -9.5), 0.0),
        (Vec2::new(-12.0, 5.5), FRAC_PI_2),
        (Vec2::new(12.0, -1.0), -FRAC_PI_2),
    ]
    .into_iter()
    .enumerate()
    {
        free.add(at, 1.0);
        s.add(format!("bench_{k}"), "wood", put(bench(), at, yaw));
    }
    let play = (-GROUND_HALF + 0.5, GROUND_HALF - 0.5);
    for k in 0..6 {
        let r = rng.gen_range(0.15..0.3);
        if let Some(at) = free.place(&mut rng, play.0, play.1, r + 0.3, |_| true) {
            let ball = icosphere(r, 2);
            let lift = -ball.bounds().0.y + 0.001;
            let material = ["red", "blue", "yellow"][k % 3];
            s.add(
                format!("ball_{k}"),
                material,
                ball.translated(Vec3::new(at.x, lift, at.y)),
            );
        }
    }
    add_trees(&mut s, &mut rng, &mut free);

    s.camera = CameraDef {
        eye: Vec3::new(5.0, 8.0, 17.5),
        target: Vec3::new(0.0, 0.8, -2.0),
        vfov_deg: 55.0,
    };
    s.ambient = Vec3::splat(0.12);
    s.lights = vec![
        light("key", Vec3::new(-9.0, 9.0, 7.0), [1.0, 0.95, 0.85]),
        light("right", Vec3::new(9.5, 8.0, 3.0), [0.8, 0.85, 0.95]),
        light("back_right", Vec3::new(6.0, 10.0, -9.0), [0.7, 0.7, 0.7]),
        light("back_left", Vec3::new(-9.0, 7.5, -7.5), [0.7, 0.7, 0.75]),
    ];
    let samples = ground_samples(Vec2::ZERO, GROUND_HALF - 2.0, 11);
    s.add_variant("childpark", 4, &samples, 1.0);
    s.add_variant("childpark_2l", 2, &samples, 1.0);
    s
}

fn light(name: &str, position: Vec3, rgb: [f32; 3]) -> Light {
    Light {
        name: name.into(),
        position,
        intensity: Vec3::from_array(rgb),
    }
}

/// A swing frame along x: two A-frames of tilted legs under brackets, a
/// top bar, and two seats each hanging from two chains of torus links.
fn add_swings(s: &mut SceneModel, at: Vec2) {
    let place = |m: Mesh| put(m, at, 0.0);
    let mut frame = Mesh::default();
    for x in [-2.2f32, 2.2] {
        for z in [-1.1f32, 1.1] {
            // The leg's tilted caps stay below the bracket and above the
            // ground: the cap radius times sin(tilt) is under 2 cm.
            let foot = Vec3::new(x, 0.022, z);
            let top = Vec3::new(x, 2.275, z.signum() * 0.07);
            frame.append(rod(foot, top, 0.045, 12));
        }
        frame.append(cuboid(
            Vec3::new(x - 0.07, 2.3, -0.15),
            Vec3::new(x + 0.07, 2.42, 0.15),
        ));
    }
    s.add("swings_frame", "iron", place(frame));
    let bar_r = 0.05;
    let bar_y = 2.42 + bar_r + 0.002;
    s.add(
        "swings_bar",
        "iron",
        place(rod(
            Vec3::new(-2.45, bar_y, 0.0),
            Vec3::new(2.45, bar_y, 0.0),
            bar_r,
            12,
        )),
    );
    let seat_top = 0.59;
    for (k, seat_x) in [-0.8f32, 0.8].into_iter().enumerate() {
        s.add(
            format!("swing_seat_{k}"),
            "red",
            place(cuboid(
                Vec3::new(seat_x - 0.25, seat_top - 0.04, -0.1),
                Vec3::new(seat_x + 0.25, seat_top, 0.1),
            )),
        );
        for (c, dx) in [-0.2f32, 0.2].into_iter().enumerate() {
            let chain = chain(bar_y - bar_r - 0.005, seat_top + 0.005, seat_x + dx);
            s.add(format!("swing_chain_{k}_{c}"), "iron", place(chain));
        }
    }
}

/// Interlocked torus links hanging in the plane x = `x` from `top` down to
/// no lower than `bottom`. Consecutive links are at right angles; the pitch
/// 2R - 3r keeps each link's tube inside its neighbour's hole with a
/// clearance of about r, so no two links touch.
fn chain(top: f32, bottom: f32, x: f32) -> Mesh {
    let (major, minor) = (0.04f32, 0.007f32);
    let pitch = 2.0 * major - 3.0 * minor;
    let across_z = Quat::from_rotation_z(-FRAC_PI_2);
    let across_x = Quat::from_rotation_x(FRAC_PI_2);
    let mut m = Mesh::default();
    let mut centre = top - major - minor;
    let mut k = 0;
    while centre - major - minor >= bottom {
        let rot = if k % 2 == 0 { across_z } else { across_x };
        m.append(torus(major, minor, 8, 5).placed(rot, Vec3::new(x, centre, 0.0)));
        centre -= pitch;
        k += 1;
    }
    m
}

/// A slide with its chute towards local +x: a tower with a platform, a
/// ladder at -x and a swept steel chute with side walls.
fn add_slide(s: &mut SceneModel, name: &str, at: Vec2, yaw: f32) {
    let place = |m: Mesh| put(m, at, yaw);
    let mut tower = block(Vec3::new(1.2, 0.08, 1.2)).translated(Vec3::new(0.0, 1.8, 0.0));
    for (x, z) in [(-0.45, -0.45), (0.45, -0.45), (-0.45, 0.45), (0.45, 0.45)] {
        tower.append(block(Vec3::new(0.1, 1.8, 0.1)).translated(Vec3::new(x, 0.0, z)));
    }
    for z in [-0.55, 0.55] {
        tower.append(block(Vec3::new(1.1, 0.45, 0.04)).translated(Vec3::new(0.0, 1.88, z)));
    }
    // The chute's end rests just above this support.
    tower.append(block(Vec3::new(0.1, 0.285, 0.5)).translated(Vec3::new(3.6, 0.0, 0.0)));
    s.add(format!("{name}_tower"), "red", place(tower));

    let mut ladder = Mesh::default();
    for z in [-0.25, 0.25] {
        ladder.append(block(Vec3::new(0.05, 1.88, 0.05)).translated(Vec3::new(-0.68, 0.0, z)));
    }
    for k in 1..=6 {
        let y = 0.3 * k as f32;
        ladder.append(rod(
            Vec3::new(-0.68, y, -0.225),
            Vec3::new(-0.68, y, 0.225),
            0.018,
            8,
        ));
    }
    s.add(format!("{name}_ladder"), "wood", place(ladder));

    let (x0, x1, y0, y1) = (0.615f32, 3.815f32, 1.83f32, 0.28f32);
    let path: Vec<Vec3> = (0..24)
        .map(|i| {
            let t = i as f32 / 23.0;
            Vec3::new(
                x0 + (x1 - x0) * t,
                y1 + (y0 - y1) * (1.0 + (PI * t).cos()) * 0.5,
                0.0,
            )
        })
        .collect();
    let rect = |u0: f32, u1: f32, v0: f32, v1: f32| {
        [
            Vec2::new(u0, v0),
            Vec2::new(u1, v0),
            Vec2::new(u1, v1),
            Vec2::new(u0, v1),
        ]
    };
    let mut chute = sweep(&rect(-0.3, 0.3, 0.0, 0.05), &path, Vec3::Z);
    chute.append(sweep(&rect(0.255, 0.295, 0.05, 0.2), &path, Vec3::Z));
    chute.append(sweep(&rect(-0.295, -0.255, 0.05, 0.2), &path, Vec3::Z));
    s.add(format!("{name}_chute"), "steel", place(chute));
}

/// A jungle gym: cube nodes on a 4 x 3 x 4 lattice joined by bars whose
/// caps rest on the nodes' faces.
fn add_climbing_frame(s: &mut SceneModel, at: Vec2) {
    let (step, half) = (0.8f32, 0.05f32);
    let node = |i: usize, j: usize, k: usize| {
        Vec3::new(
            (i as f32 - 1.5) * step,
            half + j as f32 * step,
            (k as f32 - 1.5) * step,
        )
    };
    let mut nodes = Mesh::default();
    let mut bars = Mesh::default();
    for i in 0..4 {
        for j in 0..3 {
            for k in 0..4 {
                let c = node(i, j, k);
                nodes.append(cuboid(c - half, c + half));
                let mut bar_to =
                    |d: Vec3| bars.append(rod(c + d * half, c + d * (step - half), 0.022, 8));
                if i < 3 {
                    bar_to(Vec3::X);
                }
                if j < 2 {
                    bar_to(Vec3::Y);
                }
                if k < 3 {
                    bar_to(Vec3::Z);
                }
            }
        }
    }
    s.add("climbing_nodes", "yellow", put(nodes, at, 0.3));
    s.add("climbing_bars", "blue", put(bars, at, 0.3));
}

/// A wooden frame of four boards with 3 mm gaps, sand inside, a bucket and
/// a stepped sand castle.
fn add_sandbox(s: &mut SceneModel, at: Vec2) {
    let (o, i, g, h) = (1.5f32, 1.35f32, 0.003f32, 0.3f32);
    let board =
        |x0: f32, x1: f32, z0: f32, z1: f32| cuboid(Vec3::new(x0, 0.0, z0), Vec3::new(x1, h, z1));
    let mut frame = board(-o, i - g, -o, -i);
    frame.append(board(i, o, -o, i - g));
    frame.append(board(-i + g, o, i, o));
    frame.append(board(-o, -i, -i + g, o));
    s.add("sandbox_frame", "wood", put(frame, at, 0.0));
    let sand_half = i - g;
    let sand_top = 0.2;
    s.add(
        "sandbox_sand",
        "sand",
        put(
            cuboid(
                Vec3::new(-sand_half, 0.0, -sand_half),
                Vec3::new(sand_half, sand_top, sand_half),
            ),
            at,
            0.0,
        ),
    );
    let bucket = frustum(0.1, 0.13, 0.15, 12).translated(Vec3::new(0.5, sand_top, 0.4));
    s.add("sandbox_bucket", "blue", put(bucket, at, 0.0));
    let castle = lathe(
        &[
            (0.0, 0.0),
            (0.35, 0.0),
            (0.3, 0.15),
            (0.2, 0.15),
            (0.17, 0.3),
            (0.08, 0.3),
            (0.0, 0.45),
        ],
        10,
    );
    s.add(
        "sandbox_castle",
        "sand",
        put(castle.translated(Vec3::new(-0.4, sand_top, -0.3)), at, 0.0),
    );
}

/// A turntable on a short pillar, with a hand ring on four posts.
fn add_merry_go_round(s: &mut SceneModel, at: Vec2) {
    let mut base = cylinder(0.15, 0.15, 12);
    base.append(lathe(
        &[(0.0, 0.15), (1.4, 0.15), (1.4, 0.27), (0.0, 0.27)],
        24,
    ));
    s.add("merry_go_round", "blue", put(base, at, 0.0));
    let mut handles = Mesh::default();
    for k in 0..4 {
        let a = PI * (0.25 + 0.5 * k as f32);
        handles.append(cylinder(0.025, 0.63, 8).translated(Vec3::new(
            0.6 * a.cos(),
            0.27,
            0.6 * a.sin(),
        )));
    }
    handles.append(torus(0.6, 0.025, 24, 6).translated(Vec3::new(0.0, 0.9 + 0.025 + 0.003, 0.0)));
    s.add("merry_go_round_handles", "yellow", put(handles, at, 0.0));
}

/// A tilted plank with two handles over a pivot block it does not touch.
fn add_seesaw(s: &mut SceneModel, at: Vec2) {
    s.add(
        "seesaw_pivot",
        "iron",
        put(block(Vec3::new(0.25, 0.45, 0.3)), at, 0.0),
    );
    let mut plank = block(Vec3::new(3.0, 0.05, 0.25));
    for x in [-1.2, 1.2] {
        plank.append(cylinder(0.02, 0.3, 12).translated(Vec3::new(x, 0.05, 0.0)));
    }
    let tilted = plank.placed(
        Quat::from_rotation_z(8f32.to_radians()),
        Vec3::new(0.0, 0.47, 0.0),
    );
    s.add("seesaw_plank", "yellow", put(tilted, at, 0.0));
}

/// A bench along local x: seat on two legs, backrest standing on the seat.
fn bench() -> Mesh {
    let mut b = block(Vec3::new(1.6, 0.05, 0.4)).translated(Vec3::new(0.0, 0.42, 0.0));
    for x in [-0.65, 0.65] {
        b.append(block(Vec3::new(0.06, 0.42, 0.36)).translated(Vec3::new(x, 0.0, 0.0)));
    }
    b.append(block(Vec3::new(1.56, 0.4, 0.04)).translated(Vec3::new(0.0, 0.47, -0.17)));
    b
}

/// Broadleaf trees (a trunk under an ellipsoid crown resting on it) and
/// firs (one stepped solid of revolution) on the sides and at the back,
/// leaving the front open towards the camera.
fn add_trees(s: &mut SceneModel, rng: &mut Pcg64, free: &mut Footprints) {
    let lo = -GROUND_HALF + 0.1;
    let hi = GROUND_HALF - 0.1;
    let border = |c: Vec2| c.x.abs() > 10.5 || c.y < -9.0;
    for k in 0..16 {
        let scale = rng.gen_range(0.8..1.2);
        let Some(at) = free.place(rng, lo, hi, 1.45 * scale, border) else {
            continue;
        };
        let trunk_h = 2.2 * scale;
        let trunk = frustum(0.18 * scale, 0.12 * scale, trunk_h, 10);
        s.add(
            format!("tree_{k}_trunk"),
            "bark",
            trunk.translated(Vec3::new(at.x, 0.0, at.y)),
        );
        let crown = icosphere(1.0, 2)
            .transformed(glam::Affine3A::from_scale(Vec3::new(1.4, 1.2, 1.4) * scale));
        let lift = trunk_h + 0.005 - crown.bounds().0.y;
        s.add(
            format!("tree_{k}_crown"),
            "leaves",
            crown.translated(Vec3::new(at.x, lift, at.y)),
        );
    }
    for k in 0..17 {
        let scale = rng.gen_range(0.8..1.3);
        let Some(at) = free.place(rng, lo, hi, 1.25 * scale, border) else {
            continue;
        };
        let profile: Vec<(f32, f32)> = [
            (0.0, 0.0),
            (0.15, 0.0),
            (0.15, 1.0),
            (1.2, 1.0),
            (0.35, 2.3),
            (0.9, 2.3),
            (0.25, 3.4),
            (0.6, 3.4),
            (0.0, 4.6),
        ]
        .iter()
        .map(|&(r, y)| (r * scale, y * scale))
        .collect();
        s.add(
            format!("fir_{k}"),
            "fir",
            lathe(&profile, 12).translated(Vec3::new(at.x, 0.0, at.y)),
        );
    }
}
