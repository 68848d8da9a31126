//! Shared by the unit tests: small scenes and the comparison against
//! brute force.

use geometry::{Aabb, Ray, Triangles, Vec3};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

use crate::lattice::Lattice;
use crate::{Accelerator, BruteForce, Crossing};

pub fn rng(seed: u64) -> Pcg64 {
    Pcg64::seed_from_u64(seed)
}

pub fn point(r: &mut Pcg64, lo: f32, hi: f32) -> Vec3 {
    Vec3::new(
        r.gen_range(lo..hi),
        r.gen_range(lo..hi),
        r.gen_range(lo..hi),
    )
}

pub fn direction(r: &mut Pcg64) -> Vec3 {
    loop {
        let d = point(r, -1.0, 1.0);
        if d.length_squared() > 1e-4 {
            return d;
        }
    }
}

/// `n` random triangles of size up to `size` in the cube `[0, 1]^3`.
pub fn soup(seed: u64, n: usize, size: f32) -> Triangles {
    let mut r = rng(seed);
    let tris = (0..n)
        .map(|_| {
            let c = point(&mut r, 0.0, 1.0);
            [
                c,
                c + point(&mut r, -size, size),
                c + point(&mut r, -size, size),
            ]
        })
        .collect();
    Triangles::new(tris)
}

/// A closed axis-aligned box of 12 triangles, outward winding.
pub fn closed_box(lo: Vec3, hi: Vec3) -> Vec<[Vec3; 3]> {
    Aabb::new(lo, hi).surface_triangles().to_vec()
}

fn close(a: f32, b: f32) -> bool {
    (a - b).abs() <= 1e-5 * a.abs().max(b.abs()).max(1.0)
}

/// Asserts that `accel` answers all three queries as brute force does.
pub fn assert_agrees(accel: &dyn Accelerator, brute: &BruteForce, ray: &Ray, t0: f32, t1: f32) {
    let (a, b) = (accel.intersect(ray, t0, t1), brute.intersect(ray, t0, t1));
    match (a, b) {
        (None, None) => {}
        (Some(a), Some(b)) => {
            assert!(
                a.prim == b.prim && close(a.t, b.t),
                "{ray:?} ({t0}, {t1}): got {a:?}, brute force {b:?}"
            );
        }
        _ => panic!("{ray:?} ({t0}, {t1}): got {a:?}, brute force {b:?}"),
    }
    assert_eq!(
        accel.occluded(ray, t0, t1),
        brute.occluded(ray, t0, t1),
        "occluded {ray:?} ({t0}, {t1})"
    );
    let mut got = collect_crossings(accel, ray, t0, t1);
    let mut want = collect_crossings(brute, ray, t0, t1);
    got.sort_by_key(|c| c.0);
    want.sort_by_key(|c| c.0);
    let ids = |v: &[(u32, Crossing)]| v.iter().map(|c| (c.0, c.1.side)).collect::<Vec<_>>();
    assert_eq!(ids(&got), ids(&want), "crossings {ray:?} ({t0}, {t1})");
    for (g, w) in got.iter().zip(&want) {
        assert!(close(g.1.t, w.1.t), "crossing t {g:?} vs {w:?}");
    }
}

pub fn collect_crossings(a: &dyn Accelerator, ray: &Ray, t0: f32, t1: f32) -> Vec<(u32, Crossing)> {
    let mut v = Vec::new();
    a.crossings(ray, t0, t1, &mut |p, c| v.push((p, c)));
    v
}

/// A query: ray and open t-range.
pub type Query = (Ray, f32, f32);

/// Rays that probe the known traps of grid traversal, over scene `tris` and
/// grid levels `lattices` (the first one is the first level):
/// random rays inside and outside, axis-parallel rays with zero and negative
/// zero components, origins exactly on cell boundaries and on the grid's
/// faces, rays aimed at vertices, edge midpoints and triangle interiors, rays along edges and in
/// triangle planes, segments, and finite t-ranges.
pub fn trap_rays(tris: &Triangles, lattices: &[Lattice], seed: u64, n: usize) -> Vec<Query> {
    let mut r = rng(seed);
    let b = if tris.is_empty() {
        geometry::Aabb::new(Vec3::ZERO, Vec3::ONE)
    } else {
        tris.bounds()
    };
    let ext = b.extent().max(Vec3::splat(1e-3));
    let around = |r: &mut Pcg64, grow: f32| {
        let u = point(r, 0.0, 1.0);
        b.min - ext * grow + u * ext * (1.0 + 2.0 * grow)
    };
    let inf = f32::INFINITY;
    (0..n)
        .map(|i| match i % 9 {
            0 => (Ray::new(around(&mut r, 0.5), direction(&mut r)), 0.0, inf),
            1 => (Ray::new(around(&mut r, 0.2), axis_dir(&mut r)), 0.0, inf),
            2 => {
                let l = lattices[r.gen_range(0..lattices.len())];
                let o = on_boundary(&mut r, &l);
                let d = if r.gen_bool(0.5) {
                    axis_dir(&mut r)
                } else {
                    direction(&mut r)
                };
                (Ray::new(o, d), 0.0, inf)
            }
            3 => {
                let l = &lattices[0];
                let hi =
                    l.min + l.cell * Vec3::new(l.res[0] as f32, l.res[1] as f32, l.res[2] as f32);
                let mut o = l.min + (hi - l.min) * point(&mut r, 0.0, 1.0);
                let k = r.gen_range(0..3);
                o[k] = if r.gen_bool(0.5) { l.min[k] } else { hi[k] };
                (Ray::new(o, direction(&mut r)), 0.0, inf)
            }
            4 if !tris.is_empty() => {
                let target = vertex_or_midpoint(&mut r, tris);
                let o = around(&mut r, 0.5);
                if r.gen_bool(0.5) {
                    (Ray::new(o, target - o), 0.0, inf)
                } else {
                    (Ray::segment(o, 2.0 * target - o), 0.0, 1.0)
                }
            }
            5 => (
                Ray::segment(around(&mut r, 0.1), around(&mut r, 0.1)),
                0.0,
                1.0,
            ),
            6 if !tris.is_empty() => {
                // Along an edge, or inside the plane of a triangle.
                let t = *tris.get(r.gen_range(0..tris.len() as u32));
                let (a, c) = (t[r.gen_range(0..3)], t[r.gen_range(0..3)]);
                let e = c - a;
                if r.gen_bool(0.5) {
                    (Ray::new(a - e, e), 0.0, inf)
                } else {
                    let in_plane = (t[1] - t[0]) * r.gen_range(-1.0..1.0)
                        + (t[2] - t[0]) * r.gen_range(-1.0..1.0);
                    (Ray::new(t[0] - in_plane, in_plane), 0.0, inf)
                }
            }
            // Aimed inside a triangle: these hit (unless the triangle has no
            // area), so a sparse scene is never tested by misses alone.
            8 if !tris.is_empty() => {
                let t = tris.get(r.gen_range(0..tris.len() as u32));
                let (u, v) = (r.gen_range(0.1..0.45), r.gen_range(0.1..0.45));
                let target = t[0] + (t[1] - t[0]) * u + (t[2] - t[0]) * v;
                let o = around(&mut r, 0.5);
                (Ray::new(o, target - o), 0.0, inf)
            }
            _ => {
                let t0 = r.gen_range(0.0..0.5);
                (
                    Ray::new(around(&mut r, 0.3), direction(&mut r)),
                    t0,
                    t0 + r.gen_range(0.0..1.0),
                )
            }
        })
        .collect()
}

/// An axis direction with random signs, including negative zeros.
fn axis_dir(r: &mut Pcg64) -> Vec3 {
    let zero = |r: &mut Pcg64| if r.gen_bool(0.5) { 0.0 } else { -0.0 };
    let mut d = Vec3::new(zero(r), zero(r), zero(r));
    d[r.gen_range(0..3)] = if r.gen_bool(0.5) { 1.0 } else { -1.0 };
    d
}

/// A point with one, two or three coordinates exactly on cell faces of `l`.
fn on_boundary(r: &mut Pcg64, l: &Lattice) -> Vec3 {
    let cell = [0, 1, 2].map(|k| r.gen_range(0..=l.res[k]));
    let corner = l.min + l.cell * Vec3::new(cell[0] as f32, cell[1] as f32, cell[2] as f32);
    let mut p = corner;
    for k in 0..3 {
        if r.gen_bool(0.4) {
            p[k] += l.cell[k] * r.gen_range(0.0..1.0);
        }
    }
    p
}

pub fn vertex_or_midpoint(r: &mut Pcg64, tris: &Triangles) -> Vec3 {
    let t = tris.get(r.gen_range(0..tris.len() as u32));
    let (i, j) = (r.gen_range(0..3), r.gen_range(0..3));
    if i == j {
        t[i]
    } else {
        0.5 * (t[i] + t[j])
    }
}

/// Runs every query of `rays` on `accel` and brute force. Fails when a
/// non-empty scene is hit by fewer than 2.5 % of the rays, which would make
/// the comparison vacuous.
pub fn assert_all_agree(accel: &dyn Accelerator, rays: &[Query]) {
    let brute = BruteForce::new(accel.triangles().clone());
    let mut hits = 0;
    for (ray, t0, t1) in rays {
        assert_agrees(accel, &brute, ray, *t0, *t1);
        hits += usize::from(brute.occluded(ray, *t0, *t1));
    }
    if !accel.triangles().is_empty() {
        assert!(
            hits * 40 >= rays.len(),
            "only {hits} of {} rays hit",
            rays.len()
        );
    }
}

/// Long thin triangles crossing the whole scene, mixed with small ones.
pub fn slivers(seed: u64, n: usize) -> Triangles {
    let mut r = rng(seed);
    let mut tris = soup(seed + 1, n, 0.05).as_slice().to_vec();
    for _ in 0..n / 4 {
        let a = point(&mut r, 0.0, 1.0);
        let b = point(&mut r, 0.0, 1.0);
        tris.push([a, b, b + point(&mut r, -0.01, 0.01)]);
    }
    Triangles::new(tris)
}

/// A flat scene: random triangles in the plane z = 0.25.
pub fn flat(seed: u64, n: usize) -> Triangles {
    let tris = soup(seed, n, 0.1)
        .as_slice()
        .iter()
        .map(|t| t.map(|p| Vec3::new(p.x, p.y, 0.25)))
        .collect();
    Triangles::new(tris)
}

/// `clusters` tiny dense clusters of `per` triangles in a large box with a
/// few large triangles: forces subgrids in a nested grid.
pub fn clustered(seed: u64, clusters: usize, per: usize) -> Triangles {
    let mut r = rng(seed);
    let mut tris = Vec::new();
    for _ in 0..clusters {
        let c = point(&mut r, 0.0, 10.0);
        for _ in 0..per {
            let a = c + point(&mut r, -0.05, 0.05);
            tris.push([
                a,
                a + point(&mut r, -0.02, 0.02),
                a + point(&mut r, -0.02, 0.02),
            ]);
        }
    }
    tris.extend(closed_box(Vec3::ZERO, Vec3::splat(10.0)));
    Triangles::new(tris)
}
