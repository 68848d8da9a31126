//! "Garden": the paper's largest scene (234,568 triangles, 6-10 point
//! lights). Broadleaf trees and bushes whose foliage is thousands of small
//! closed leaves, clipped hedges covered in leaves, raised flower beds, a
//! pond with a mirroring surface and stepping stones.

use std::f32::consts::TAU;

use glam::{Quat, Vec2, Vec3};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

use super::layout::{fibonacci_sphere, random_rotation, Footprints, SpacedPoints};
use super::mesh::{cuboid, cylinder, frustum, icosphere, lathe, octahedron, torus, Mesh};
use super::model::{ground_samples, CameraDef, Light, MaterialDef, SceneModel};

pub const SEED: u64 = 0x09a2_de11;

const GROUND_HALF: Vec2 = Vec2::new(18.0, 15.0);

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
        mat("grass", [0.24, 0.46, 0.17], 0.0, 1.0),
        mat("bark", [0.33, 0.23, 0.15], 0.0, 1.0),
        mat("leaf_light", [0.35, 0.6, 0.18], 0.08, 16.0),
        mat("leaf_dark", [0.15, 0.4, 0.12], 0.08, 16.0),
        mat("hedge", [0.1, 0.3, 0.1], 0.05, 10.0),
        mat("brick", [0.6, 0.3, 0.22], 0.02, 8.0),
        mat("soil", [0.3, 0.2, 0.13], 0.0, 1.0),
        mat("stem", [0.2, 0.45, 0.15], 0.0, 1.0),
        mat("petal_red", [0.85, 0.12, 0.15], 0.1, 30.0),
        mat("petal_yellow", [0.95, 0.8, 0.15], 0.1, 30.0),
        mat("petal_violet", [0.55, 0.25, 0.8], 0.1, 30.0),
        mat("flower_heart", [0.95, 0.7, 0.2], 0.05, 20.0),
        mat("stone", [0.55, 0.54, 0.52], 0.05, 20.0),
        // The pond's surface: the mirroring material of this scene.
        MaterialDef {
            name: "water",
            kd: [0.05, 0.1, 0.12],
            ks: [0.5, 0.5, 0.5],
            ns: 200.0,
            mirror: true,
        },
    ]
}

/// A leaf: a flat closed double pyramid; `half` is its half length.
struct LeafShape {
    half: Vec3,
}

impl LeafShape {
    /// Leaves whose centres are this far apart cannot touch.
    fn spacing(&self) -> f32 {
        2.0 * self.half.max_element() + 0.01
    }

    fn at(&self, rng: &mut Pcg64, p: Vec3) -> Mesh {
        octahedron(self.half).placed(random_rotation(rng), p)
    }
}

const TREE_LEAF: LeafShape = LeafShape {
    half: Vec3::new(0.11, 0.01, 0.065),
};
const SMALL_LEAF: LeafShape = LeafShape {
    half: Vec3::new(0.09, 0.01, 0.05),
};

pub fn build() -> SceneModel {
    let mut s = SceneModel::new("garden", SEED, materials());
    let mut rng = Pcg64::seed_from_u64(SEED);
    let mut free = Footprints::default();
    s.add_ground("grass", GROUND_HALF);

    free.add(Vec2::ZERO, 2.6);
    add_pond(&mut s);
    add_stepping_stones(&mut s, &mut free);
    for (k, (c, len, along_x)) in [
        (Vec2::new(0.0, -13.0), 22.0, true),
        (Vec2::new(-16.0, -2.0), 16.0, false),
        (Vec2::new(16.0, -2.0), 16.0, false),
    ]
    .into_iter()
    .enumerate()
    {
        let size = if along_x {
            Vec2::new(len, 0.8)
        } else {
            Vec2::new(0.8, len)
        };
        // Footprints of a long hedge: a row of discs covering it.
        let n = (len / 0.8).ceil() as usize;
        for i in 0..=n {
            let t = i as f32 / n as f32 - 0.5;
            let d = if along_x {
                Vec2::new(t * len, 0.0)
            } else {
                Vec2::new(0.0, t * len)
            };
            free.add(c + d, 0.8);
        }
        add_hedge(&mut s, &mut rng, &format!("hedge_{k}"), c, size);
    }
    let petals = ["petal_red", "petal_yellow", "petal_violet", "petal_red"];
    for (k, c) in [
        Vec2::new(-6.5, -5.0),
        Vec2::new(6.5, -5.0),
        Vec2::new(-6.5, 5.0),
        Vec2::new(6.5, 5.0),
    ]
    .into_iter()
    .enumerate()
    {
        free.add(c, 2.3);
        add_flower_bed(&mut s, &mut rng, k, c, petals[k]);
    }
    let lo = -GROUND_HALF + 0.1;
    let hi = GROUND_HALF - 0.1;
    // Trees keep out of the front, so the camera sees the beds and pond.
    for k in 0..17 {
        let scale = rng.gen_range(0.85..1.15);
        let reach = 2.05 * scale;
        if let Some(at) = free.place(&mut rng, lo, hi, reach, |c| c.y < 7.0) {
            add_tree(&mut s, &mut rng, k, at, scale);
        }
    }
    for k in 0..44 {
        let scale = rng.gen_range(0.8..1.2);
        let reach = 0.95 * scale;
        if let Some(at) = free.place(&mut rng, lo, hi, reach, |_| true) {
            add_bush(&mut s, &mut rng, k, at, scale);
        }
    }

    s.camera = CameraDef {
        eye: Vec3::new(8.0, 11.0, 25.0),
        target: Vec3::new(0.0, 0.5, -2.0),
        vfov_deg: 48.0,
    };
    s.ambient = Vec3::splat(0.12);
    s.lights = [
        (-11.0, 9.5, 9.0),
        (11.0, 9.0, 8.0),
        (0.0, 11.0, -6.0),
        (-12.0, 10.0, -8.0),
        (12.0, 10.5, -9.0),
        (0.0, 9.0, 12.0),
        (-4.0, 12.0, 1.0),
        (5.0, 12.0, 0.0),
    ]
    .iter()
    .enumerate()
    .map(|(k, &(x, y, z))| Light {
        name: format!("light_{k}"),
        position: Vec3::new(x, y, z),
        intensity: if k % 2 == 0 {
            Vec3::new(1.0, 0.95, 0.85)
        } else {
            Vec3::new(0.85, 0.9, 1.0)
        },
    })
    .collect();
    let samples = ground_samples(Vec2::ZERO, GROUND_HALF - 2.0, 11);
    s.add_variant("garden", 8, &samples, 1.0);
    s
}

/// A stone rim (a torus lying on the ground) around a thin water disc.
fn add_pond(s: &mut SceneModel) {
    let rim = torus(2.2, 0.15, 32, 8).translated(Vec3::new(0.0, 0.151, 0.0));
    s.add("pond_rim", "stone", rim);
    let water = lathe(&[(0.0, 0.0), (2.0, 0.0), (2.0, 0.04), (0.0, 0.04)], 24);
    s.add("pond_water", "water", water);
}

/// Flat round stones leading from the front edge to the pond.
fn add_stepping_stones(s: &mut SceneModel, free: &mut Footprints) {
    let mut stones = Mesh::default();
    for k in 0..12 {
        let z = 3.2 + 0.95 * k as f32;
        let x = 0.6 * (k as f32 * 0.7).sin();
        stones.append(cylinder(0.32, 0.05, 12).translated(Vec3::new(x, 0.0, z)));
        free.add(Vec2::new(x, z), 0.4);
    }
    s.add("stepping_stones", "stone", stones);
}

/// A clipped hedge: a dark core box with leaves over its top, sides and
/// ends, each leaf just clear of the core and of its neighbours.
fn add_hedge(s: &mut SceneModel, rng: &mut Pcg64, name: &str, c: Vec2, size: Vec2) {
    let height = 1.2;
    let lo = Vec3::new(c.x - size.x * 0.5, 0.0, c.y - size.y * 0.5);
    let hi = Vec3::new(c.x + size.x * 0.5, height, c.y + size.y * 0.5);
    s.add(format!("{name}_core"), "hedge", cuboid(lo, hi));
    let leaf = &SMALL_LEAF;
    let clear = leaf.half.max_element() + 0.005;
    let mut taken = SpacedPoints::new(leaf.spacing());
    let mut leaves = Mesh::default();
    // Wide enough that the +-1 cm jitter never brings neighbours too close.
    let step = leaf.spacing() + 0.025;
    let mut try_leaf = |p: Vec3, rng: &mut Pcg64, leaves: &mut Mesh| {
        if p.y >= clear + 0.005 && taken.try_insert(p) {
            leaves.append(leaf.at(rng, p));
        }
    };
    // Each face: a lattice in the face's plane, pushed out by `clear`.
    let faces = [
        (Vec3::Y, hi.y),
        (Vec3::X, hi.x),
        (Vec3::NEG_X, -lo.x),
        (Vec3::Z, hi.z),
        (Vec3::NEG_Z, -lo.z),
    ];
    for (n, _) in faces {
        let (u, v) = if n.y != 0.0 {
            (Vec3::X, Vec3::Z)
        } else if n.x != 0.0 {
            (Vec3::Z, Vec3::Y)
        } else {
            (Vec3::X, Vec3::Y)
        };
        let extent = hi - lo;
        let (nu, nv) = (
            (u.dot(extent) / step).floor() as i32,
            (v.dot(extent) / step).floor() as i32,
        );
        let face_point = (lo + hi) * 0.5 + n * (n.abs().dot(extent) * 0.5 + clear);
        for i in 0..=nu {
            for j in 0..=nv {
                let du = (i as f32 / nu.max(1) as f32 - 0.5) * u.dot(extent);
                let dv = (j as f32 / nv.max(1) as f32 - 0.5) * v.dot(extent);
                let jitter = Vec2::new(rng.gen_range(-0.01..0.01), rng.gen_range(-0.01..0.01));
                let p = face_point + u * (du + jitter.x) + v * (dv + jitter.y);
                try_leaf(p, rng, &mut leaves);
            }
        }
    }
    s.add(format!("{name}_leaves"), "leaf_dark", leaves);
}

/// A raised bed: four brick boards with 3 mm gaps around a soil slab, and
/// a jittered grid of flowers (stem, heart, five petals) on the soil.
fn add_flower_bed(s: &mut SceneModel, rng: &mut Pcg64, k: usize, c: Vec2, petal: &'static str) {
    let (hx, hz, t, g, h) = (2.0f32, 0.8f32, 0.12f32, 0.003f32, 0.25f32);
    let at = Vec3::new(c.x, 0.0, c.y);
    let board = |x0: f32, x1: f32, z0: f32, z1: f32| {
        cuboid(Vec3::new(x0, 0.0, z0) + at, Vec3::new(x1, h, z1) + at)
    };
    let (ix, iz) = (hx - t, hz - t);
    let mut frame = board(-hx, ix - g, -hz, -iz);
    frame.append(board(ix, hx, -hz, iz - g));
    frame.append(board(-ix + g, hx, iz, hz));
    frame.append(board(-hx, -ix, -iz + g, hz));
    s.add(format!("bed_{k}_frame"), "brick", frame);
    let soil_top = 0.18;
    let soil = cuboid(
        Vec3::new(-ix + g, 0.0, -iz + g) + at,
        Vec3::new(ix - g, soil_top, iz - g) + at,
    );
    s.add(format!("bed_{k}_soil"), "soil", soil);

    let (mut stems, mut hearts, mut petals) = (Mesh::default(), Mesh::default(), Mesh::default());
    let pitch = 0.3;
    let (nx, nz) = ((2.0 * ix / pitch) as i32, (2.0 * iz / pitch) as i32);
    for i in 0..nx {
        for j in 0..nz {
            let x = -ix + pitch * (i as f32 + 0.5) + rng.gen_range(-0.01..0.01);
            let z = -iz + pitch * (j as f32 + 0.5) + rng.gen_range(-0.01..0.01);
            let base = at + Vec3::new(x, soil_top, z);
            let stem_h = rng.gen_range(0.25..0.5);
            stems.append(cylinder(0.012, stem_h, 6).translated(base));
            let heart = icosphere(0.035, 0);
            let centre = base + Vec3::new(0.0, stem_h + 0.003 - heart.bounds().0.y, 0.0);
            hearts.append(heart.translated(centre));
            let turn = rng.gen_range(0.0..TAU);
            for p in 0..5 {
                let a = turn + TAU * p as f32 / 5.0;
                let d = Vec3::new(a.cos(), 0.0, a.sin()) * (0.035 + 0.004 + 0.045);
                let petal_m = octahedron(Vec3::new(0.045, 0.008, 0.022));
                petals.append(petal_m.placed(Quat::from_rotation_y(-a), centre + d));
            }
        }
    }
    s.add(format!("bed_{k}_stems"), "stem", stems);
    s.add(format!("bed_{k}_hearts"), "flower_heart", hearts);
    s.add(format!("bed_{k}_petals"), petal, petals);
}

/// Points on nested ellipsoid shells (Fibonacci lattices, lightly
/// jittered): `count` points on the outer shell, fewer on inner ones in
/// proportion to their area.
fn crown_points(
    rng: &mut Pcg64,
    centre: Vec3,
    radii: Vec3,
    count: usize,
    shells: &[f32],
) -> Vec<Vec3> {
    let mut out = Vec::new();
    for &f in shells {
        let n = (count as f32 * f * f).round() as usize;
        for d in fibonacci_sphere(n) {
            let jitter = Vec3::new(
                rng.gen_range(-0.03..0.03),
                rng.gen_range(-0.03..0.03),
                rng.gen_range(-0.03..0.03),
            );
            out.push(centre + d * radii * f + jitter);
        }
    }
    out
}

/// A trunk up into an ellipsoid crown of leaves; leaves keep clear of the
/// trunk, the ground and each other.
fn add_tree(s: &mut SceneModel, rng: &mut Pcg64, k: usize, at: Vec2, scale: f32) {
    let crown_y = 3.6 * scale;
    let radii = Vec3::new(2.0, 1.6, 2.0) * scale;
    let (r0, r1) = (0.25 * scale, 0.15 * scale);
    let base = Vec3::new(at.x, 0.0, at.y);
    s.add(
        format!("tree_{k}_trunk"),
        "bark",
        frustum(r0, r1, crown_y, 12).translated(base),
    );
    let leaf = &TREE_LEAF;
    let clear = leaf.half.max_element() + 0.01;
    let mut taken = SpacedPoints::new(leaf.spacing());
    let mut leaves = Mesh::default();
    let centre = base + Vec3::new(0.0, crown_y, 0.0);
    for p in crown_points(rng, centre, radii, 950, &[1.0, 0.8, 0.6, 0.4]) {
        let off_axis = Vec2::new(p.x - at.x, p.z - at.y).length();
        let near_trunk = p.y - clear < crown_y && off_axis < r0 + clear;
        if !near_trunk && p.y > clear && taken.try_insert(p) {
            leaves.append(leaf.at(rng, p));
        }
    }
    let material = if k % 2 == 0 {
        "leaf_light"
    } else {
        "leaf_dark"
    };
    s.add(format!("tree_{k}_leaves"), material, leaves);
}

/// A dense dark-green core (the shaded inner foliage) floating inside a
/// ball of leaves above the lawn.
fn add_bush(s: &mut SceneModel, rng: &mut Pcg64, k: usize, at: Vec2, scale: f32) {
    let radii = Vec3::new(0.8, 0.6, 0.8) * scale;
    let centre = Vec3::new(at.x, 0.62 * scale, at.y);
    let core_r = 0.3 * scale;
    s.add(
        format!("bush_{k}_core"),
        "hedge",
        icosphere(core_r, 1).translated(centre),
    );
    let leaf = &SMALL_LEAF;
    let clear = leaf.half.max_element() + 0.01;
    let mut taken = SpacedPoints::new(leaf.spacing());
    let mut leaves = Mesh::default();
    for p in crown_points(rng, centre, radii, 230, &[1.0, 0.72]) {
        if p.y > clear && p.distance(centre) > core_r + clear && taken.try_insert(p) {
            leaves.append(leaf.at(rng, p));
        }
    }
    let material = if k % 3 == 0 {
        "leaf_dark"
    } else {
        "leaf_light"
    };
    s.add(format!("bush_{k}_leaves"), material, leaves);
}
