//! Scenes and probes shared by the reference tests.

use accel_grid::BruteForce;
use geometry::{Aabb, Triangles, Vec3};
use lightmesh_core::{Counters, HardShadows, ShadePoint, Visibility};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

pub const UP: Vec3 = Vec3::Y;

/// The triangles of an axis-aligned box (12).
pub fn cuboid(min: Vec3, max: Vec3) -> Vec<[Vec3; 3]> {
    Aabb::new(min, max).surface_triangles().to_vec()
}

pub fn accel(boxes: &[(Vec3, Vec3)]) -> BruteForce {
    let tris = boxes.iter().flat_map(|&(a, b)| cuboid(a, b)).collect();
    BruteForce::new(Triangles::new(tris))
}

/// A huge ground y <= 0 and a huge thin slab x <= 0, 1 <= y <= 1.01. Seen
/// from the ground, the slab's blocking boundary is its lower front edge,
/// the line x = 0, y = 1: a direction from P = (px, 0, z) going up towards
/// x > 0 passes it exactly when it lies on the +m side of the plane through
/// P and the edge, m = (1, px, 0) (normalised).
pub fn edge_scene() -> BruteForce {
    accel(&[
        (
            Vec3::new(-100.0, -1.0, -100.0),
            Vec3::new(100.0, 0.0, 100.0),
        ),
        (Vec3::new(-100.0, 1.0, -100.0), Vec3::new(0.0, 1.01, 100.0)),
    ])
}

/// The light of the edge scene: on the ground its shadow line is x = -0.5.
pub const EDGE_LIGHT: Vec3 = Vec3::new(1.0, 3.0, 0.0);

/// Boxes on a ground, for tests without a closed form.
pub fn box_scene() -> BruteForce {
    accel(&[
        (Vec3::new(-3.0, -0.2, -3.0), Vec3::new(3.0, 0.0, 3.0)),
        (Vec3::new(-1.0, 0.0, -1.0), Vec3::new(-0.3, 0.6, -0.2)),
        (Vec3::new(0.2, 0.5, 0.2), Vec3::new(0.9, 0.8, 1.1)),
        (Vec3::new(0.4, 0.0, -1.2), Vec3::new(0.45, 1.0, -0.1)),
    ])
}

pub fn box_lights() -> Vec<Vec3> {
    vec![
        Vec3::new(0.5, 3.0, 0.3),
        Vec3::new(-2.0, 1.5, 1.0),
        Vec3::new(2.5, 0.8, -2.0),
    ]
}

/// Random points of the box scene's ground (normal up) and of the top of
/// its floating box.
pub fn box_probes(n: usize, seed: u64) -> Vec<ShadePoint> {
    let mut rng = Pcg64::seed_from_u64(seed);
    (0..n)
        .map(|k| {
            let p = if k % 5 == 4 {
                Vec3::new(rng.gen_range(0.2..0.9), 0.8, rng.gen_range(0.2..1.1))
            } else {
                Vec3::new(rng.gen_range(-2.0..2.0), 0.0, rng.gen_range(-2.0..2.0))
            };
            sp(p, UP)
        })
        .collect()
}

pub fn sp(p: Vec3, n: Vec3) -> ShadePoint {
    ShadePoint { p, n, prim: 0 }
}

/// Visibility of every light at `s`.
pub fn all(vis: &dyn Visibility, s: &ShadePoint, n_lights: usize, c: &mut Counters) -> Vec<f32> {
    let mut out = vec![f32::NAN; n_lights];
    vis.visibility_all(s, &mut out, c);
    out
}

/// Exact (RT) visibility of `light` at `s`.
pub fn rt(accel: &BruteForce, s: &ShadePoint, light: Vec3) -> f32 {
    HardShadows::new(accel, vec![light]).visibility(s, 0, &mut Counters::default())
}

/// Root mean square of a list of errors.
pub fn rms(errors: &[f64]) -> f64 {
    (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt()
}

/// Simpson's rule over [a, b] with `n` (even) intervals.
pub fn simpson(f: impl Fn(f64) -> f64, a: f64, b: f64, n: usize) -> f64 {
    let dx = (b - a) / n as f64;
    let mut sum = f(a) + f(b);
    for i in 1..n {
        sum += if i % 2 == 1 { 4.0 } else { 2.0 } * f(a + i as f64 * dx);
    }
    sum * dx / 3.0
}

/// Prints RMS errors per sample count as a Markdown table, with the ratio
/// err(N / 4) / err(N) (2 for plain Monte Carlo).
pub fn print_table(what: &str, counts: &[u32], columns: &[(String, Vec<f64>)]) {
    eprintln!("{what}: RMS error, and in parentheses err(N/4) / err(N)");
    let head: Vec<&str> = columns.iter().map(|(name, _)| name.as_str()).collect();
    eprintln!("| N | {} |", head.join(" | "));
    eprintln!("|---|{}", "---|".repeat(columns.len()));
    for (k, n) in counts.iter().enumerate() {
        let cells: Vec<String> = columns
            .iter()
            .map(|(_, e)| match k {
                0 => format!("{:.5}", e[0]),
                _ => format!("{:.5} ({:.2})", e[k], e[k - 1] / e[k]),
            })
            .collect();
        eprintln!("| {n} | {} |", cells.join(" | "));
    }
}
