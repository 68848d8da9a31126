//! Ray hard cases with analytic answers, for every accelerator kind and
//! several grid resolutions: rays exactly through shared edges and vertices,
//! grazing rays in a triangle's plane, axis-parallel rays with -0.0
//! components, and origins exactly on cell boundaries, on the grid box's
//! faces and outside it.
//!
//! `accel_harness.rs` and accel-grid's own tests compare the grids with
//! brute force; here the reference is a closed-form plane intersection in
//! f64, so brute force is checked too.

use accel_grid::{build_accelerator, AccelConfig, AccelKind, Accelerator};
use geometry::{Ray, Triangles, Vec3};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

/// Planes z = 0..=N, each the square [0, N]^2 cut into unit quads, so that
/// quad edges and vertices lie on integer coordinates, where an aligned grid
/// has its cell boundaries.
const N: u32 = 4;
const TRIS_PER_PLANE: u32 = 2 * N * N;

fn plane_stack() -> Triangles {
    let mut tris = Vec::new();
    for k in 0..=N {
        let z = k as f32;
        for i in 0..N {
            for j in 0..N {
                let (x0, y0) = (i as f32, j as f32);
                let p = |dx: f32, dy: f32| Vec3::new(x0 + dx, y0 + dy, z);
                // Alternate the diagonal so that both kinds of vertex fans
                // (four and eight triangles) occur.
                if (i + j) % 2 == 0 {
                    tris.push([p(0.0, 0.0), p(1.0, 0.0), p(1.0, 1.0)]);
                    tris.push([p(0.0, 0.0), p(1.0, 1.0), p(0.0, 1.0)]);
                } else {
                    tris.push([p(0.0, 0.0), p(1.0, 0.0), p(0.0, 1.0)]);
                    tris.push([p(1.0, 0.0), p(1.0, 1.0), p(0.0, 1.0)]);
                }
            }
        }
    }
    Triangles::new(tris)
}

/// Every kind, with automatic, aligned and misaligned grids, and a nested
/// grid forced to subdivide.
fn accelerators(tris: &Triangles) -> Vec<(String, Box<dyn Accelerator>)> {
    let configs = [
        ("auto", AccelConfig::default()),
        (
            "aligned",
            AccelConfig {
                resolution: Some([N, N, N]),
                ..AccelConfig::default()
            },
        ),
        (
            "misaligned",
            AccelConfig {
                resolution: Some([3, 5, 7]),
                ..AccelConfig::default()
            },
        ),
        (
            "coarse-subdivided",
            AccelConfig {
                resolution: Some([2, 2, 2]),
                max_prims_per_cell: Some(2),
            },
        ),
    ];
    let mut out = Vec::new();
    for kind in AccelKind::ALL {
        for (name, config) in &configs {
            if kind == AccelKind::Brute && *name != "auto" {
                continue;
            }
            let a = build_accelerator(kind, tris.clone(), config).expect("builds");
            out.push((format!("{kind}/{name}"), a));
        }
    }
    out
}

/// What the plane stack must answer for a query, in closed form.
#[derive(Debug)]
struct Analytic {
    /// Nearest plane hit: its index and t.
    nearest: Option<(u32, f64)>,
    crossings: u32,
}

/// Hit points closer than this to the squares' outer rim are ambiguous
/// (an open boundary edge) and the query is not used.
const RIM: f64 = 1e-3;

/// The plane stack's answer on `(t0, t1)`, or `None` when a hit point is on
/// or next to the outer rim, or a crossing lies at a range end.
fn analytic(ray: &Ray, t0: f32, t1: f32) -> Option<Analytic> {
    let o = ray.origin.as_dvec3();
    let d = ray.dir.as_dvec3();
    let (t0, t1) = (f64::from(t0), f64::from(t1));
    let mut nearest: Option<(u32, f64)> = None;
    let mut crossings = 0;
    if d.z == 0.0 {
        // Parallel to every plane (in one of them or between): no hit.
        return Some(Analytic {
            nearest: None,
            crossings: 0,
        });
    }
    for k in 0..=N {
        let t = (f64::from(k) - o.z) / d.z;
        let x = o.x + t * d.x;
        let y = o.y + t * d.y;
        // An origin exactly on a plane gives exactly t = 0, which the open
        // range excludes, only when z is the ray's dominant axis (the
        // watertight test's shear is then exact on that plane); otherwise,
        // and for a crossing merely close to a range end, rounding decides.
        let exact_zero = t == 0.0 && d.z.abs() >= d.x.abs().max(d.y.abs());
        let near = |end: f64| !exact_zero && (t - end).abs() < 1e-9 * t.abs().max(1.0);
        if near(t0) || near(t1) {
            return None;
        }
        if !(t > t0 && t < t1) {
            continue;
        }
        let inside = |c: f64| c > RIM && c < f64::from(N) - RIM;
        let outside = |c: f64| c < -RIM || c > f64::from(N) + RIM;
        if inside(x) && inside(y) {
            crossings += 1;
            if nearest.is_none_or(|(_, tn)| t < tn) {
                nearest = Some((k, t));
            }
        } else if !(outside(x) || outside(y)) {
            return None;
        }
    }
    Some(Analytic { nearest, crossings })
}

fn close(got: f32, want: f64) -> bool {
    (f64::from(got) - want).abs() <= 2e-6 * want.abs().max(1.0)
}

/// Checks one query on every accelerator; returns the failures.
fn check(accels: &[(String, Box<dyn Accelerator>)], ray: &Ray, t0: f32, t1: f32) -> Vec<String> {
    let Some(want) = analytic(ray, t0, t1) else {
        return Vec::new();
    };
    let mut failures = Vec::new();
    for (name, a) in accels {
        let hit = a.intersect(ray, t0, t1);
        let ok = match (hit, want.nearest) {
            (None, None) => true,
            (Some(h), Some((k, t))) => h.prim / TRIS_PER_PLANE == k && close(h.t, t),
            _ => false,
        };
        if !ok {
            failures.push(format!(
                "{name}: intersect {ray:?} ({t0}, {t1}): got {hit:?}, want plane/t {:?}",
                want.nearest
            ));
        }
        if a.occluded(ray, t0, t1) != want.nearest.is_some() {
            failures.push(format!("{name}: occluded {ray:?} ({t0}, {t1}) wrong"));
        }
        let k = a.count_crossings(ray, t0, t1);
        if k != want.crossings {
            failures.push(format!(
                "{name}: {k} crossings on {ray:?} ({t0}, {t1}), want {}",
                want.crossings
            ));
        }
    }
    failures
}

fn assert_none(failures: &[String], used: usize) {
    assert!(
        failures.is_empty(),
        "{} failures over {used} queries:\n{}",
        failures.len(),
        failures[..failures.len().min(20)].join("\n")
    );
}

/// Points on the squares' shared edges and vertices (never on the rim):
/// interior grid vertices, interior edge midpoints, quad diagonal midpoints.
fn shared_points() -> Vec<(f32, f32)> {
    let mut pts = Vec::new();
    for i in 0..=2 * N {
        for j in 0..=2 * N {
            let (x, y) = (i as f32 * 0.5, j as f32 * 0.5);
            if x == 0.0 || y == 0.0 || x == N as f32 || y == N as f32 {
                continue;
            }
            pts.push((x, y));
        }
    }
    pts
}

/// Axis-parallel rays and segments along z through every shared edge and
/// vertex, with both signs of zero on x and y, starting outside the grid
/// box, on its faces (z = 0, z = N, both also planes) and on interior cell
/// boundaries (z = 2): each plane ahead is hit exactly once, at t = the
/// distance to it.
#[test]
fn axis_rays_through_shared_edges_and_vertices_hit_each_plane_once() {
    let tris = plane_stack();
    let accels = accelerators(&tris);
    let mut failures = Vec::new();
    let mut used = 0;
    for (x, y) in shared_points() {
        for zx in [0.0f32, -0.0] {
            for zy in [0.0f32, -0.0] {
                for (oz, dz) in [
                    (-0.5f32, 1.0f32),
                    (0.0, 1.0),
                    (2.0, 1.0),
                    (2.0, -1.0),
                    (N as f32, -1.0),
                    (N as f32 + 0.5, -1.0),
                    (N as f32 + 3.0, 1.0),
                ] {
                    let ray = Ray::new(Vec3::new(x, y, oz), Vec3::new(zx, zy, dz));
                    failures.extend(check(&accels, &ray, 0.0, f32::INFINITY));
                    // A segment ending between planes.
                    failures.extend(check(&accels, &ray, 0.0, 2.25));
                    used += 2;
                }
            }
        }
    }
    assert_none(&failures, used);
}

/// Rays in the plane of a triangle (z = k, direction with zero z of either
/// sign), including ones running exactly along shared edges: no hit, no
/// crossing. Rays parallel to the planes between them: no hit either.
#[test]
fn grazing_rays_in_a_triangle_plane_hit_nothing() {
    let tris = plane_stack();
    let accels = accelerators(&tris);
    let mut failures = Vec::new();
    let mut used = 0;
    let dirs = [
        Vec3::new(1.0, 0.0, 0.0),
        Vec3::new(-1.0, -0.0, -0.0),
        Vec3::new(0.0, 1.0, -0.0),
        Vec3::new(1.0, 1.0, 0.0),
        Vec3::new(-1.0, 1.0, -0.0),
        Vec3::new(0.3, -0.7, 0.0),
    ];
    for k in 0..=2 * N {
        let z = k as f32 * 0.5;
        for (x, y) in [
            (-1.0, 1.0),
            (1.0, 1.0),
            (2.0, 0.5),
            (0.0, 0.0),
            (-1.0, -1.0),
        ] {
            for d in dirs {
                let ray = Ray::new(Vec3::new(x, y, z), d);
                failures.extend(check(&accels, &ray, 0.0, f32::INFINITY));
                used += 1;
            }
        }
    }
    assert_none(&failures, used);
}

fn unit(r: &mut Pcg64) -> f32 {
    r.gen_range(-1.0f32..1.0)
}

/// A random direction with, often, one or two components exactly zero of
/// either sign.
fn direction(r: &mut Pcg64) -> Vec3 {
    let mut d = Vec3::new(unit(r), unit(r), unit(r));
    for k in 0..3 {
        if r.gen_bool(0.2) {
            d[k] = if r.gen_bool(0.5) { 0.0 } else { -0.0 };
        }
    }
    if d.z == 0.0 && r.gen_bool(0.5) {
        d.z = 1.0;
    }
    d
}

/// An origin exactly on cell boundaries of the aligned grid (integer or
/// half-integer coordinates, which are also boundaries of the subdivided
/// and the misaligned grids' neighbours), on the grid box's faces, or
/// outside the box.
fn origin(r: &mut Pcg64) -> Vec3 {
    let n = N as f32;
    let lattice = |r: &mut Pcg64| r.gen_range(0..=2 * N) as f32 * 0.5;
    let free = |r: &mut Pcg64| r.gen_range(-0.5 * n..1.5 * n);
    let mut o = Vec3::new(free(r), free(r), free(r));
    match r.gen_range(0..4) {
        // One, two or three coordinates on cell boundaries.
        0 => {
            for k in 0..3 {
                if r.gen_bool(0.6) {
                    o[k] = lattice(r);
                }
            }
        }
        // On a face of the grid box, inside its rectangle.
        1 => {
            o = Vec3::new(
                r.gen_range(0.0..n),
                r.gen_range(0.0..n),
                r.gen_range(0.0..n),
            );
            let k = r.gen_range(0..3);
            o[k] = if r.gen_bool(0.5) { 0.0 } else { n };
        }
        // On an edge or corner of the grid box.
        2 => {
            o = Vec3::new(
                if r.gen_bool(0.5) { 0.0 } else { n },
                if r.gen_bool(0.5) { 0.0 } else { n },
                lattice(r),
            );
        }
        // Outside the box (free may also land inside: fine).
        _ => {}
    }
    o
}

/// Random rays and segments from the origins above, aimed at random or at
/// shared edges and vertices: hit, occlusion and crossing count as the
/// closed form says.
#[test]
fn rays_from_cell_boundaries_box_faces_and_outside_match_the_closed_form() {
    let tris = plane_stack();
    let accels = accelerators(&tris);
    let mut r = Pcg64::seed_from_u64(0x5eed);
    let shared = shared_points();
    let mut failures = Vec::new();
    let (mut used, mut hits) = (0, 0);
    for i in 0..3000 {
        let o = origin(&mut r);
        let ray = if i % 3 == 0 {
            let (x, y) = shared[r.gen_range(0..shared.len())];
            let target = Vec3::new(x, y, r.gen_range(0..=N) as f32);
            Ray::new(o, target - o)
        } else {
            Ray::new(o, direction(&mut r))
        };
        let (t0, t1) = match i % 4 {
            0 => (0.0, f32::INFINITY),
            1 => (0.0, r.gen_range(0.1..3.0)),
            2 => (r.gen_range(0.0..1.0), f32::INFINITY),
            _ => (0.0, 1.0),
        };
        if let Some(a) = analytic(&ray, t0, t1) {
            used += 1;
            hits += usize::from(a.nearest.is_some());
        }
        failures.extend(check(&accels, &ray, t0, t1));
    }
    assert_none(&failures, used);
    assert!(used > 2000, "only {used} queries were unambiguous");
    assert!(hits * 3 > used, "only {hits} of {used} queries hit");
}

/// A closed box whose faces are cut into unit quads. Axis-parallel lines
/// through shared edges and vertices of two opposite faces cross exactly
/// twice; lines lying in a face's plane (grazing, along its edges) cross an
/// even number of times, so the parity of a segment with both ends outside
/// stays even.
#[test]
fn lines_through_and_along_a_closed_box_keep_even_parity() {
    let n = N as f32;
    let mut tris = Vec::new();
    let corner = |a: usize, u: f32, v: f32, w: f32| {
        let mut p = Vec3::ZERO;
        p[a] = w;
        p[(a + 1) % 3] = u;
        p[(a + 2) % 3] = v;
        p
    };
    for a in 0..3 {
        for (w, outward) in [(0.0, false), (n, true)] {
            for i in 0..N {
                for j in 0..N {
                    let (u, v) = (i as f32, j as f32);
                    let q = [
                        corner(a, u, v, w),
                        corner(a, u + 1.0, v, w),
                        corner(a, u + 1.0, v + 1.0, w),
                        corner(a, u, v + 1.0, w),
                    ];
                    let (t1, t2) = ([q[0], q[1], q[2]], [q[0], q[2], q[3]]);
                    // (e_{a+1} x e_{a+2}) = e_a: counter-clockwise faces +a.
                    if outward {
                        tris.extend([t1, t2]);
                    } else {
                        tris.extend([[t1[0], t1[2], t1[1]], [t2[0], t2[2], t2[1]]]);
                    }
                }
            }
        }
    }
    assert!(geometry::check_closed(&tris).is_closed());
    let tris = Triangles::new(tris);
    let accels = accelerators(&tris);
    let mut failures = Vec::new();
    for (name, a) in &accels {
        for axis in 0..3 {
            for i in 0..=2 * N {
                for j in 0..=2 * N {
                    let (u, v) = (i as f32 * 0.5, j as f32 * 0.5);
                    for sign in [1.0f32, -1.0] {
                        let mut from = corner(axis, u, v, -1.0);
                        let mut to = corner(axis, u, v, n + 1.0);
                        if sign < 0.0 {
                            std::mem::swap(&mut from, &mut to);
                        }
                        let k = a.count_crossings(&Ray::segment(from, to), 0.0, 1.0);
                        let on_side = u == 0.0 || v == 0.0 || u == n || v == n;
                        let ok = if on_side { k % 2 == 0 } else { k == 2 };
                        if !ok {
                            failures.push(format!("{name}: {k} crossings from {from:?} to {to:?}"));
                        }
                        if !on_side {
                            let hit = a.intersect(&Ray::segment(from, to), 0.0, 1.0);
                            let want = 1.0 / (n + 2.0);
                            if !hit.is_some_and(|h| close(h.t, f64::from(want))) {
                                failures.push(format!(
                                    "{name}: first hit {hit:?} from {from:?}, want t = {want}"
                                ));
                            }
                        }
                    }
                }
            }
        }
    }
    assert_none(&failures, accels.len() * 3 * 81 * 2);
}
