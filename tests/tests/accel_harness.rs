//! One harness for every accelerator: each `AccelKind::ALL`, built through
//! `build_accelerator`, must answer `intersect`, `occluded` and `crossings`
//! exactly as `BruteForce` does, on procedural scenes chosen to stress grids
//! and on the shared scene files; plus watertightness on closed meshes.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use accel_grid::{
    build_accelerator, AccelConfig, AccelKind, Accelerator, Binning, BruteForce, NestedGrid,
    UniformGrid, WithLightBins,
};
use std::sync::Arc;

use accel_grid::{TileBins, TileGrid};
use geometry::{AlphaImage, Crossing, CutoutMap, Cutouts, Ray, Triangles, Vec3, Wrap};
use glam::Vec2;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

type Query = (Ray, f32, f32);

fn rng(seed: u64) -> Pcg64 {
    Pcg64::seed_from_u64(seed)
}

fn unit_point(r: &mut Pcg64) -> Vec3 {
    Vec3::new(r.gen(), r.gen(), r.gen())
}

fn direction(r: &mut Pcg64) -> Vec3 {
    loop {
        let d = unit_point(r) * 2.0 - Vec3::ONE;
        if d.length_squared() > 1e-4 {
            return d;
        }
    }
}

// ---------------------------------------------------------------- meshes

/// Indexed mesh: shared vertices have bit-identical coordinates, which is
/// what makes a mesh closed for the watertight test.
struct Mesh {
    verts: Vec<Vec3>,
    faces: Vec<[u32; 3]>,
}

impl Mesh {
    fn triangles(&self) -> Vec<[Vec3; 3]> {
        self.faces
            .iter()
            .map(|f| f.map(|i| self.verts[i as usize]))
            .collect()
    }

    /// Every edge used by exactly two faces.
    fn is_closed(&self) -> bool {
        let mut uses: HashMap<(u32, u32), u32> = HashMap::new();
        for f in &self.faces {
            for k in 0..3 {
                let (a, b) = (f[k], f[(k + 1) % 3]);
                *uses.entry((a.min(b), a.max(b))).or_default() += 1;
            }
        }
        uses.values().all(|&n| n == 2)
    }

    fn edge_midpoints(&self) -> Vec<Vec3> {
        self.faces
            .iter()
            .flat_map(|f| (0..3).map(move |k| (f[k], f[(k + 1) % 3])))
            .map(|(a, b)| 0.5 * (self.verts[a as usize] + self.verts[b as usize]))
            .collect()
    }
}

/// Icosahedron subdivided `levels` times, projected onto the sphere.
fn icosphere(center: Vec3, radius: f32, levels: u32) -> Mesh {
    let t = (1.0 + 5f32.sqrt()) / 2.0;
    let mut verts: Vec<Vec3> = [
        (-1.0, t, 0.0),
        (1.0, t, 0.0),
        (-1.0, -t, 0.0),
        (1.0, -t, 0.0),
        (0.0, -1.0, t),
        (0.0, 1.0, t),
        (0.0, -1.0, -t),
        (0.0, 1.0, -t),
        (t, 0.0, -1.0),
        (t, 0.0, 1.0),
        (-t, 0.0, -1.0),
        (-t, 0.0, 1.0),
    ]
    .iter()
    .map(|&(x, y, z)| Vec3::new(x, y, z).normalize())
    .collect();
    let mut faces: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..levels {
        let mut mid: HashMap<(u32, u32), u32> = HashMap::new();
        let mut split = |a: u32, b: u32, verts: &mut Vec<Vec3>| {
            *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
                verts.push((verts[a as usize] + verts[b as usize]).normalize());
                verts.len() as u32 - 1
            })
        };
        faces = faces
            .iter()
            .flat_map(|&[a, b, c]| {
                let ab = split(a, b, &mut verts);
                let bc = split(b, c, &mut verts);
                let ca = split(c, a, &mut verts);
                [[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]
            })
            .collect();
    }
    Mesh {
        verts: verts.iter().map(|&v| center + v * radius).collect(),
        faces,
    }
}

/// An axis-aligned box whose faces are cut into `k` x `k` quads.
fn tessellated_box(lo: Vec3, hi: Vec3, k: u32) -> Mesh {
    let mut index: HashMap<[u32; 3], u32> = HashMap::new();
    let mut verts = Vec::new();
    let mut vert = |c: [u32; 3], verts: &mut Vec<Vec3>| {
        *index.entry(c).or_insert_with(|| {
            let f = Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32) / k as f32;
            verts.push(lo + (hi - lo) * f);
            verts.len() as u32 - 1
        })
    };
    let mut faces = Vec::new();
    for axis in 0..3 {
        let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
        for side in [0, k] {
            for i in 0..k {
                for j in 0..k {
                    let at = |di: u32, dj: u32| {
                        let mut c = [0; 3];
                        c[axis] = side;
                        c[u] = i + di;
                        c[v] = j + dj;
                        c
                    };
                    let q = [at(0, 0), at(1, 0), at(1, 1), at(0, 1)].map(|c| vert(c, &mut verts));
                    let (a, b) = if side == 0 {
                        (q[3], q[1])
                    } else {
                        (q[1], q[3])
                    };
                    faces.push([q[0], a, q[2]]);
                    faces.push([q[0], q[2], b]);
                }
            }
        }
    }
    Mesh { verts, faces }
}

/// A torus around the y axis: closed but not convex.
fn torus(center: Vec3, big: f32, small: f32, nu: u32, nv: u32) -> Mesh {
    let mut verts = Vec::new();
    for i in 0..nu {
        for j in 0..nv {
            let a = i as f32 / nu as f32 * std::f32::consts::TAU;
            let b = j as f32 / nv as f32 * std::f32::consts::TAU;
            let r = big + small * b.cos();
            verts.push(center + Vec3::new(r * a.cos(), small * b.sin(), r * a.sin()));
        }
    }
    let id = |i: u32, j: u32| (i % nu) * nv + (j % nv);
    let mut faces = Vec::new();
    for i in 0..nu {
        for j in 0..nv {
            faces.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            faces.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    Mesh { verts, faces }
}

// ---------------------------------------------------------------- scenes

fn soup(seed: u64, n: usize, size: f32) -> Vec<[Vec3; 3]> {
    let mut r = rng(seed);
    (0..n)
        .map(|_| {
            let c = unit_point(&mut r) * 10.0;
            let mut v = || c + (unit_point(&mut r) * 2.0 - Vec3::ONE) * size;
            [v(), v(), v()]
        })
        .collect()
}

/// Long thin triangles from wall to wall, among small ones.
fn slivers(seed: u64, n: usize) -> Vec<[Vec3; 3]> {
    let mut r = rng(seed);
    let mut tris = soup(seed + 1, n / 2, 0.3);
    for _ in 0..n / 2 {
        let a = unit_point(&mut r) * 10.0;
        let b = unit_point(&mut r) * 10.0;
        tris.push([a, b, b + (unit_point(&mut r) - Vec3::splat(0.5)) * 0.05]);
    }
    tris
}

/// Dense clusters of tiny triangles in a large, mostly empty box.
fn clusters(seed: u64, clusters: usize, per: usize) -> Vec<[Vec3; 3]> {
    let mut r = rng(seed);
    let mut tris = tessellated_box(Vec3::ZERO, Vec3::splat(100.0), 2).triangles();
    for _ in 0..clusters {
        let c = unit_point(&mut r) * 100.0;
        for _ in 0..per {
            let a = c + (unit_point(&mut r) - Vec3::splat(0.5)) * 0.5;
            let mut v = || a + (unit_point(&mut r) - Vec3::splat(0.5)) * 0.1;
            tris.push([v(), v(), v()]);
        }
    }
    tris
}

/// Triangles in the plane y = 1: the grid's box has zero extent on y.
fn flat(seed: u64, n: usize) -> Vec<[Vec3; 3]> {
    soup(seed, n, 0.4)
        .into_iter()
        .map(|t| t.map(|p| Vec3::new(p.x, 1.0, p.z)))
        .collect()
}

/// How the test cuts a triangle: which of [`cutout_maps`] it reads, at
/// which corner coordinates; `None` keeps it solid.
type Cut = Option<(usize, [Vec2; 3])>;

/// The masks of the cut-out scenes: a 4x4 checker read by nearest texel
/// (repeat), 8x8 noise read bilinearly (mirrored along u, clamped along v),
/// and a constant that cuts everything.
fn cutout_maps(r: &mut Pcg64) -> Vec<CutoutMap> {
    let checker: Vec<u8> = (0..16)
        .map(|i| if (i % 4 + i / 4) % 2 == 0 { 255 } else { 0 })
        .collect();
    let noise: Vec<u8> = (0..64).map(|_| r.gen()).collect();
    let image = |w, h, v| Arc::new(AlphaImage::new(w, h, v).expect("filled"));
    vec![
        CutoutMap {
            image: image(4, 4, checker),
            wrap: [Wrap::Repeat; 2],
            nearest: true,
            threshold: 128.0,
        },
        CutoutMap {
            image: image(8, 8, noise),
            wrap: [Wrap::MirroredRepeat, Wrap::ClampToEdge],
            nearest: false,
            threshold: 100.0,
        },
        CutoutMap {
            image: Arc::new(AlphaImage::constant(0)),
            wrap: [Wrap::Repeat; 2],
            nearest: true,
            threshold: 1.0,
        },
    ]
}

/// `tris` with about three in four triangles cut by one of the masks,
/// with coordinates that wrap a few times over each; the cuts as made.
fn cut_out(tris: Vec<[Vec3; 3]>, seed: u64) -> (Triangles, Vec<Cut>) {
    let mut r = rng(seed);
    let maps = cutout_maps(&mut r);
    let mut c = Cutouts::new(tris.len());
    let ids: Vec<u32> = maps.into_iter().map(|m| c.add_map(m)).collect();
    let cuts: Vec<Cut> = (0..tris.len())
        .map(|t| {
            let map = match r.gen_range(0..8) {
                0 | 1 => return None,
                2..=4 => 0,
                5 | 6 => 1,
                _ => 2,
            };
            let uv = [(); 3].map(|_| Vec2::new(r.gen_range(-1.5..2.5), r.gen_range(-1.5..2.5)));
            c.cut(t as u32, uv, ids[map]);
            Some((map, uv))
        })
        .collect();
    (Triangles::new(tris).with_cutouts(c), cuts)
}

fn procedural_scenes() -> Vec<(String, Triangles)> {
    let mut closed = icosphere(Vec3::splat(5.0), 3.0, 2).triangles();
    closed.extend(
        tessellated_box(Vec3::new(9.0, 1.0, 1.0), Vec3::new(12.0, 3.0, 9.0), 4).triangles(),
    );
    closed.extend(torus(Vec3::new(5.0, -2.0, 5.0), 3.0, 0.7, 16, 8).triangles());
    // Sizes keep brute force, the reference, affordable in a debug-profile
    // test; the grids' own tests and the bench cover larger scenes.
    vec![
        ("random soup".into(), Triangles::new(soup(1, 600, 0.8))),
        ("closed meshes".into(), Triangles::new(closed)),
        ("long slivers".into(), Triangles::new(slivers(2, 600))),
        ("dense clusters".into(), Triangles::new(clusters(3, 4, 150))),
        ("flat".into(), Triangles::new(flat(4, 600))),
        ("cut-out soup".into(), cut_out(soup(5, 600, 0.8), 6).0),
        ("cut-out flat".into(), cut_out(flat(7, 600), 8).0),
    ]
}

// ------------------------------------------------------------------ rays

fn vertex_or_midpoint(r: &mut Pcg64, tris: &Triangles) -> Vec3 {
    let t = tris.get(r.gen_range(0..tris.len() as u32));
    let (i, j) = (r.gen_range(0..3), r.gen_range(0..3));
    if i == j {
        t[i]
    } else {
        0.5 * (t[i] + t[j])
    }
}

/// Nearest-hit rays from random origins inside and outside the scene,
/// segments between random points, axis-parallel rays (with negative
/// zeros), and rays and segments aimed exactly at vertices and edge
/// midpoints.
fn random_queries(tris: &Triangles, seed: u64, n: usize) -> Vec<Query> {
    let mut r = rng(seed);
    let b = tris.bounds();
    let ext = b.extent().max(Vec3::splat(1e-3 * b.extent().max_element()));
    let around =
        |r: &mut Pcg64, grow: f32| b.min - ext * grow + unit_point(r) * ext * (1.0 + 2.0 * grow);
    let inf = f32::INFINITY;
    (0..n)
        .map(|i| match i % 10 {
            0..=2 => (Ray::new(around(&mut r, 0.5), direction(&mut r)), 0.0, inf),
            3..=5 => (
                Ray::segment(around(&mut r, 0.1), around(&mut r, 0.1)),
                0.0,
                1.0,
            ),
            6 => {
                let mut d = Vec3::new(-0.0, 0.0, -0.0);
                d[r.gen_range(0..3)] = if r.gen_bool(0.5) { 1.0 } else { -1.0 };
                (Ray::new(around(&mut r, 0.2), d), 0.0, inf)
            }
            7 | 8 => {
                let target = vertex_or_midpoint(&mut r, tris);
                let o = around(&mut r, 0.5);
                (Ray::new(o, target - o), 0.0, inf)
            }
            _ => {
                let target = vertex_or_midpoint(&mut r, tris);
                let o = around(&mut r, 0.5);
                (Ray::segment(o, 2.0 * target - o), 0.0, 1.0)
            }
        })
        .collect()
}

// ------------------------------------------------------------ comparison

#[derive(Default)]
struct Tally {
    queries: usize,
    hits: usize,
    crossings: usize,
    failures: Vec<String>,
}

fn close(a: f32, b: f32) -> bool {
    (a - b).abs() <= 1e-5 * a.abs().max(b.abs()).max(1.0)
}

fn sorted_crossings(a: &dyn Accelerator, q: &Query) -> Vec<(u32, Crossing)> {
    let mut v = Vec::new();
    a.crossings(&q.0, q.1, q.2, &mut |p, c| v.push((p, c)));
    v.sort_by_key(|c| c.0);
    v
}

/// Brute force's answers to one query, computed once for all kinds.
struct Expected {
    hit: Option<accel_grid::Hit>,
    occluded: bool,
    crossings: Vec<(u32, Crossing)>,
}

impl Expected {
    fn new(brute: &BruteForce, q: &Query) -> Self {
        Expected {
            hit: brute.intersect(&q.0, q.1, q.2),
            occluded: brute.occluded(&q.0, q.1, q.2),
            crossings: sorted_crossings(brute, q),
        }
    }
}

fn compare_one(kind: AccelKind, a: &dyn Accelerator, want: &Expected, q: &Query) -> Option<String> {
    let (ray, t0, t1) = (&q.0, q.1, q.2);
    let got = a.intersect(ray, t0, t1);
    let same_hit = match (got, want.hit) {
        (None, None) => true,
        (Some(g), Some(w)) => g.prim == w.prim && close(g.t, w.t),
        _ => false,
    };
    if !same_hit {
        return Some(format!(
            "{kind} intersect: got {got:?}, brute force {:?}",
            want.hit
        ));
    }
    let got = a.occluded(ray, t0, t1);
    if got != want.occluded {
        return Some(format!(
            "{kind} occluded: got {got}, brute force {}",
            want.occluded
        ));
    }
    let got = sorted_crossings(a, q);
    let same = got.len() == want.crossings.len()
        && got
            .iter()
            .zip(&want.crossings)
            .all(|(g, w)| g.0 == w.0 && g.1.side == w.1.side && close(g.1.t, w.1.t));
    if !same {
        return Some(format!(
            "{kind} crossings: got {got:?}, brute force {:?}",
            want.crossings
        ));
    }
    None
}

/// Runs every kind against brute force on `queries`; also builds the two
/// grids directly to run their own consistency checks.
fn check_scene(name: &str, tris: &Triangles, queries: &[Query], tally: &mut Tally) {
    let config = AccelConfig::default();
    let grid = UniformGrid::new(tris.clone(), &config).expect("uniform grid builds");
    if let Err(e) = grid.validate() {
        tally
            .failures
            .push(format!("{name}: uniform grid invalid: {e}"));
    }
    let nested = NestedGrid::new(tris.clone(), &config).expect("nested grid builds");
    if let Err(e) = nested.validate() {
        tally
            .failures
            .push(format!("{name}: nested grid invalid: {e}"));
    }
    let brute = BruteForce::new(tris.clone());
    let accels: Vec<(AccelKind, Box<dyn Accelerator>)> = AccelKind::ALL
        .iter()
        .map(|&k| {
            (
                k,
                build_accelerator(k, tris.clone(), &config).expect("builds"),
            )
        })
        .collect();
    for (i, q) in queries.iter().enumerate() {
        let want = Expected::new(&brute, q);
        tally.queries += 1;
        tally.hits += usize::from(want.occluded);
        tally.crossings += want.crossings.len();
        for (kind, a) in &accels {
            // The brute kind is the reference's own code: a sample suffices.
            if *kind == AccelKind::Brute && i % 16 != 0 {
                continue;
            }
            if let Some(msg) = compare_one(*kind, a.as_ref(), &want, q) {
                if tally.failures.len() < 20 {
                    let (o, d) = (q.0.origin, q.0.dir);
                    tally.failures.push(format!(
                        "{name}: {msg}\n  ray origin {:?} dir {:?} bits {:x?} {:x?} range ({}, {})",
                        o,
                        d,
                        o.to_array().map(f32::to_bits),
                        d.to_array().map(f32::to_bits),
                        q.1,
                        q.2
                    ));
                }
            }
        }
    }
    let s = nested.stats();
    eprintln!(
        "{name}: {} triangles, {} queries; grid {:?}, nested {:?} with {} subgrids",
        tris.len(),
        queries.len(),
        grid.resolution(),
        s.resolution,
        s.subgrids
    );
}

fn assert_clean(tally: &Tally) {
    assert!(
        tally.failures.is_empty(),
        "{} mismatches:\n{}",
        tally.failures.len(),
        tally.failures.join("\n")
    );
}

#[test]
fn every_accelerator_matches_brute_force_on_procedural_scenes() {
    let mut tally = Tally::default();
    for (i, (name, tris)) in procedural_scenes().iter().enumerate() {
        let queries = random_queries(tris, 100 + i as u64, 21_000);
        check_scene(name, tris, &queries, &mut tally);
    }
    assert_clean(&tally);
    // Not vacuous: a good share of rays hit, and crossings are plenty.
    assert!(tally.hits * 4 > tally.queries, "{} hits", tally.hits);
    assert!(
        tally.crossings * 2 > tally.queries,
        "{} crossings",
        tally.crossings
    );
}

/// Brute force with cut-outs against hits found without them: the nearest
/// hit whose point a mask keeps, by this test's own reading of the masks
/// (texel lookup for the checker, all or nothing for the constant; the
/// bilinear noise is left out of this comparison and out of the scene).
#[test]
fn brute_force_skips_exactly_the_hits_in_holes() {
    let tris = soup(11, 400, 0.8);
    let (masked, cuts) = cut_out(tris.clone(), 12);
    let cuts: Vec<Cut> = cuts
        .into_iter()
        .map(|c| c.filter(|(map, _)| *map != 1))
        .collect();
    // The same cuts without the noise mask.
    let mut c = Cutouts::new(tris.len());
    let ids: Vec<u32> = cutout_maps(&mut rng(0))
        .into_iter()
        .map(|m| c.add_map(m))
        .collect();
    for (t, cut) in cuts.iter().enumerate() {
        if let Some((map, uv)) = cut {
            c.cut(t as u32, *uv, ids[*map]);
        }
    }
    drop(masked);
    let brute = BruteForce::new(Triangles::new(tris.clone()).with_cutouts(c));
    let kept = |t: usize, u: f32, v: f32| match cuts[t] {
        None => true,
        Some((2, _)) => false,
        Some((_, uv)) => {
            let at = uv[0] * (1.0 - u - v) + uv[1] * u + uv[2] * v;
            let (x, y) = ((at.x * 4.0).floor() as i64, (at.y * 4.0).floor() as i64);
            (x.rem_euclid(4) + y.rem_euclid(4)) % 2 == 0
        }
    };
    let (mut hits, mut holes) = (0, 0);
    for (ray, t0, t1) in random_queries(brute.triangles(), 13, 6000) {
        let w = geometry::WatertightRay::new(&ray);
        let mut want: Option<(f32, u32)> = None;
        for (t, tri) in tris.iter().enumerate() {
            let Some(h) = w.intersect(tri, t0, t1) else {
                continue;
            };
            if !kept(t, h.u, h.v) {
                holes += 1;
                continue;
            }
            if want.is_none_or(|(bt, _)| h.t < bt) {
                want = Some((h.t, t as u32));
            }
        }
        let got = brute.intersect(&ray, t0, t1).map(|h| (h.t, h.prim));
        assert_eq!(got, want, "ray {ray:?} ({t0}, {t1})");
        assert_eq!(brute.occluded(&ray, t0, t1), want.is_some());
        hits += usize::from(want.is_some());
    }
    // Not vacuous: rays meet holes, and hits remain.
    assert!(holes > 500 && hits > 500, "{holes} holes, {hits} hits");
}

/// Camera rays through the tile bins see the holes as `intersect` does.
#[test]
fn camera_bins_see_cutouts_as_brute_force() {
    let (tris, _) = cut_out(soup(21, 500, 0.8), 22);
    let brute = BruteForce::new(tris.clone());
    let camera = geometry::Camera::look_at(
        Vec3::new(5.0, 6.0, -9.0),
        Vec3::splat(5.0),
        Vec3::Y,
        45.0,
        96,
        72,
    )
    .expect("camera");
    let grid = TileGrid {
        x0: 0,
        y0: 0,
        x1: 96,
        y1: 72,
        tile: 8,
    };
    let bins = TileBins::build(&tris, &camera, grid).expect("bins");
    let mut hits = 0;
    for (x, y) in grid.pixels() {
        let (x, y) = (x as f32 + 0.5, y as f32 + 0.5);
        let ray = camera.ray(x, y);
        let want = brute.intersect(&ray, 0.0, f32::INFINITY);
        let got = bins.nearest(x, y, &ray).expect("inside the grid");
        assert_eq!(got, want, "pixel ({x}, {y})");
        hits += usize::from(want.is_some());
    }
    assert!(hits > 1000, "{hits} hits");
}

#[test]
fn dense_cluster_scene_builds_nested_subgrids() {
    let tris = Triangles::new(clusters(3, 4, 150));
    let nested = NestedGrid::new(tris, &AccelConfig::default()).expect("builds");
    let s = nested.stats();
    assert!(s.subgrids >= 4, "{s:?}");
    assert!(s.cells > (s.resolution.iter().product::<u32>()) as usize);
}

fn scene_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    let mut paths: Vec<PathBuf> = entries.filter_map(|e| e.ok().map(|e| e.path())).collect();
    paths.sort();
    for p in paths {
        if p.is_dir() {
            scene_files(&p, out);
        } else if p.extension().is_some_and(|e| e.eq_ignore_ascii_case("obj")) {
            out.push(p);
        }
    }
}

#[test]
fn every_accelerator_matches_brute_force_on_shared_obj_files() {
    let Some(dir) = lightmesh_tests::shared_scenes("skipped") else {
        return;
    };
    let mut files = Vec::new();
    scene_files(&dir.join("obj"), &mut files);
    let mut tally = Tally::default();
    let mut loaded = 0;
    for (i, path) in files.iter().enumerate() {
        let scene = match shading::load_scene(path) {
            Ok(s) => s,
            // Malformed files are the loader tests' business.
            Err(e) => {
                eprintln!("not used: {e}");
                continue;
            }
        };
        if scene.triangles.is_empty() {
            continue;
        }
        loaded += 1;
        // Brute force costs n per query: fewer queries on big meshes.
        let n = (4_000_000 / scene.triangles.len()).clamp(100, 4_000);
        let queries = random_queries(&scene.triangles, 500 + i as u64, n);
        let name = path
            .strip_prefix(&dir)
            .unwrap_or(path)
            .display()
            .to_string();
        check_scene(&name, &scene.triangles, &queries, &mut tally);
    }
    assert_clean(&tally);
    assert!(
        loaded > 0,
        "no shared OBJ file loaded from {}",
        dir.display()
    );
}

// ------------------------------------------------- segments to targets

/// A ground slab with solids standing on it and floating above it, the
/// shape of the generated scenes, where most first-level cells see a light
/// above through empty space.
fn ground_scene() -> Triangles {
    let mut tris =
        tessellated_box(Vec3::new(-10.0, -0.5, -10.0), Vec3::new(10.0, 0.0, 10.0), 6).triangles();
    let mut r = rng(77);
    for _ in 0..12 {
        let c = Vec3::new(r.gen_range(-8.0..8.0), 0.0, r.gen_range(-8.0..8.0));
        let h = r.gen_range(0.5..3.0);
        tris.extend(
            tessellated_box(c - Vec3::new(0.5, 0.0, 0.5), c + Vec3::new(0.5, h, 0.5), 2)
                .triangles(),
        );
        let s = Vec3::new(
            r.gen_range(-8.0..8.0),
            r.gen_range(1.0..5.0),
            r.gen_range(-8.0..8.0),
        );
        tris.extend(icosphere(s, r.gen_range(0.3..1.2), 1).triangles());
    }
    Triangles::new(tris)
}

/// Target points: above the scene, among the triangles, on the bounds'
/// centre planes (where grid cell faces often lie), on a vertex, just
/// outside the bounds, and far away (where no table is made).
fn targets(tris: &Triangles, r: &mut Pcg64) -> Vec<Vec3> {
    let b = tris.bounds();
    let (c, e) = (0.5 * (b.min + b.max), b.extent());
    vec![
        c + Vec3::new(0.13, 0.9, -0.21) * e,
        b.min + unit_point(r) * e,
        c,
        Vec3::new(c.x, b.max.y + 0.25 * e.y, c.z),
        tris.get(r.gen_range(0..tris.len() as u32))[0],
        b.max + Vec3::splat(1e-3) * e,
        c + Vec3::new(40.0, 30.0, -35.0) * e.max_element(),
    ]
}

/// Shadow-ray-like segments towards each target: from random points in and
/// around the scene and from points just off the triangles, with the
/// renderer's far end (and the full segment); also segments whose end is
/// not their named target, which must get the plain query's answer.
fn segments_to_targets(
    tris: &Triangles,
    targets: &[Vec3],
    r: &mut Pcg64,
    n: usize,
) -> Vec<(Query, usize)> {
    let b = tris.bounds();
    let ext = b.extent().max(Vec3::splat(1e-3 * b.extent().max_element()));
    let mut out = Vec::new();
    for (i, &p) in targets.iter().enumerate() {
        for k in 0..n {
            let o = match k % 3 {
                0 => b.min - 0.1 * ext + unit_point(r) * ext * 1.2,
                1 => {
                    let t = tris.get(r.gen_range(0..tris.len() as u32));
                    let (u, v) = (r.gen::<f32>(), r.gen::<f32>());
                    let (u, v) = if u + v > 1.0 {
                        (1.0 - u, 1.0 - v)
                    } else {
                        (u, v)
                    };
                    let q = t[0] + u * (t[1] - t[0]) + v * (t[2] - t[0]);
                    geometry::offset_ray_origin(
                        q,
                        (t[1] - t[0]).cross(t[2] - t[0]).normalize_or_zero(),
                        t,
                    )
                }
                _ => vertex_or_midpoint(r, tris),
            };
            let t_max = if k % 5 == 0 { 1.0 } else { 1.0 - 1e-5 };
            out.push(((Ray::segment(o, p), 0.0, t_max), i));
            if k % 7 == 0 {
                // Named after another target than the one it ends at.
                out.push(((Ray::segment(o, p), 0.0, t_max), (i + 1) % targets.len()));
            }
        }
    }
    out
}

#[test]
fn segments_towards_targets_match_brute_force() {
    let mut scenes = procedural_scenes();
    scenes.push(("ground with solids".into(), ground_scene()));
    let mut failures = Vec::new();
    let (mut queries, mut blocked) = (0, 0);
    for (s, (name, tris)) in scenes.iter().enumerate() {
        let mut r = rng(900 + s as u64);
        let points = targets(tris, &mut r);
        let brute = BruteForce::new(tris.clone());
        let segments = segments_to_targets(tris, &points, &mut r, 700);
        // A first level of at least the 256 cells that get tables.
        let config = AccelConfig {
            resolution: Some([12, 4, 12]),
            ..AccelConfig::default()
        };
        // Every kind, and every kind behind the lights' cube-face bins.
        for (kind, binned) in AccelKind::ALL
            .into_iter()
            .flat_map(|k| [(k, false), (k, true)])
        {
            let mut a = build_accelerator(kind, tris.clone(), &config).expect("builds");
            if binned {
                let all = vec![Binning::Now; points.len()];
                let with = WithLightBins::new(a, &points, &all, 16);
                // Not vacuous: the bins answer most segments named after
                // the target they end at.
                let named = segments.iter().filter(|((r, _, _), i)| {
                    let end = r.origin + r.dir;
                    (end - points[*i]).length() <= 1e-6 * points[*i].length().max(1.0)
                });
                let (total, answered) = named.fold((0, 0), |(n, k), ((r, t0, t1), i)| {
                    (
                        n + 1,
                        k + usize::from(with.bins().occluded(*i, r, *t0, *t1).is_some()),
                    )
                });
                assert!(
                    answered * 10 >= total * 8,
                    "{name}: {answered} of {total} answered"
                );
                a = Box::new(with);
            } else {
                a.set_targets(&points);
            }
            if kind == AccelKind::Nested {
                // Every target but the far one gets a table.
                assert_eq!(a.stats().target_tables, points.len() - 1, "{name}");
            }
            for ((ray, t0, t1), target) in &segments {
                let want = brute.occluded(ray, *t0, *t1);
                if kind == AccelKind::Nested && !binned {
                    queries += 1;
                    blocked += usize::from(want);
                }
                let got = a.occluded_towards(ray, *t0, *t1, *target);
                if got != want && failures.len() < 20 {
                    failures.push(format!(
                        "{name}, {kind} (light bins {binned}): occluded_towards {got}, \
                         brute force {want}; origin {:?} dir {:?} t_max {t1} target {target}",
                        ray.origin, ray.dir
                    ));
                }
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    // Not vacuous: both answers are common.
    assert!(
        blocked * 10 > queries && blocked * 10 < queries * 9,
        "{blocked} of {queries}"
    );
}

// -------------------------------------------------------- watertightness

/// A closed test mesh, points known to be inside it, and for a surface
/// point the interior point it faces away from (so that a ray from
/// outside along that line meets the surface head-on, never tangentially).
struct ClosedCase {
    name: &'static str,
    mesh: Mesh,
    inside: Vec<Vec3>,
    convex: bool,
    core: Box<dyn Fn(Vec3) -> Vec3>,
}

fn closed_meshes() -> Vec<ClosedCase> {
    let c = Vec3::new(1.0, 2.0, 3.0);
    let (lo, hi) = (Vec3::new(-1.0, -2.0, 0.5), Vec3::new(3.0, 0.0, 4.5));
    let ring_core: Vec<Vec3> = (0..16)
        .map(|i| {
            let a = i as f32 * 0.39 + 0.1;
            c + Vec3::new(3.0 * a.cos(), 0.1, 3.0 * a.sin())
        })
        .collect();
    vec![
        ClosedCase {
            name: "sphere",
            mesh: icosphere(c, 2.0, 3),
            inside: vec![c, c + Vec3::new(0.5, -0.3, 0.2)],
            convex: true,
            core: Box::new(move |_| c),
        },
        ClosedCase {
            name: "box",
            mesh: tessellated_box(lo, hi, 5),
            inside: vec![Vec3::new(1.0, -1.0, 2.5), Vec3::new(0.1, -0.2, 1.0)],
            convex: true,
            core: Box::new(move |_| 0.5 * (lo + hi)),
        },
        ClosedCase {
            name: "torus",
            mesh: torus(c, 3.0, 1.0, 32, 16),
            inside: ring_core,
            convex: false,
            // The nearest point of the tube's core circle.
            core: Box::new(move |p| {
                let d = Vec3::new(p.x - c.x, 0.0, p.z - c.z);
                c + d.normalize_or_zero() * 3.0
            }),
        },
    ]
}

/// A point outside `tris`' bounds, so outside every closed mesh in it.
fn outside_point(r: &mut Pcg64, tris: &Triangles) -> Vec3 {
    let b = tris.bounds();
    let e = b.extent().max_element();
    loop {
        let p = b.center() + direction(r).normalize() * e * (1.0 + r.gen::<f32>());
        if !b.padded(0.01 * e).contains(p) {
            return p;
        }
    }
}

#[test]
fn closed_meshes_are_watertight_for_every_accelerator() {
    let mut r = rng(7);
    for case in closed_meshes() {
        let name = case.name;
        assert!(case.mesh.is_closed(), "{name} is not closed");
        let mut targets = case.mesh.verts.clone();
        targets.extend(case.mesh.edge_midpoints());
        let tris = Triangles::new(case.mesh.triangles());
        // Three extents from a point of the bounds is outside them.
        let away = 3.0 * tris.bounds().extent().max_element();
        for kind in AccelKind::ALL {
            let a = build_accelerator(kind, tris.clone(), &AccelConfig::default()).expect("builds");
            for (i, &target) in targets.iter().enumerate() {
                let normal = (target - (case.core)(target)).normalize();
                let n = (normal + 0.05 * direction(&mut r).normalize()).normalize();
                // Aimed from outside exactly at a vertex or edge: never a miss.
                let o = target + n * away;
                let hit = a.intersect(&Ray::new(o, target - o), 0.0, f32::INFINITY);
                assert!(
                    hit.is_some_and(|h| h.t <= 1.0 + 1e-4),
                    "{name} {kind}: ray at target {i} {target:?} from {o:?} missed ({hit:?})"
                );
                // Through it, both ends outside: an even number of crossings.
                let k = a.count_crossings(&Ray::segment(o, target - n * away), 0.0, 1.0);
                assert!(
                    k % 2 == 0,
                    "{name} {kind}: {k} crossings from outside to outside through {target:?}"
                );
                // From inside through it to outside: odd (one for a convex mesh).
                let p = case.inside[i % case.inside.len()];
                let out = p + (target - p).normalize() * away;
                let k = a.count_crossings(&Ray::segment(p, out), 0.0, 1.0);
                assert!(
                    k % 2 == 1 && (k == 1 || !case.convex),
                    "{name} {kind}: {k} crossings from inside {p:?} through {target:?}"
                );
            }
            // Random segments with both ends outside: even.
            for _ in 0..2000 {
                let seg = Ray::segment(outside_point(&mut r, &tris), outside_point(&mut r, &tris));
                let k = a.count_crossings(&seg, 0.0, 1.0);
                assert!(k % 2 == 0, "{name} {kind}: {k} crossings on {seg:?}");
            }
        }
    }
}
