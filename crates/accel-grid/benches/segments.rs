//! Occlusion cost against segment length, camera rays through the nested
//! grid and through the tile bins, shadow rays to a light through the
//! nested grid's light tables and through the light bins, and build times,
//! on a procedural scene
//! shaped like the paper's: ~30k triangles of small closed objects
//! scattered on a ground plane.
//!
//! Short segments are a few first-level cells of the nested grid long (LMM's
//! local visibility); long ones cross the scene to a light (shadow rays).
//! Camera rays are a 256x256 image's, cast tile by tile as the renderer
//! does. Throughput is reported in rays per second.
//!
//! Run: `cargo bench -p accel-grid --bench segments` (`-- camera_rays` or
//! `-- light_rays` for those alone)

use std::time::Duration;

use accel_grid::{
    AccelConfig, Accelerator, Binning, BruteForce, NestedGrid, TileBins, TileGrid, UniformGrid,
    WithLightBins,
};
use criterion::{black_box, criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use geometry::{Aabb, Camera, Ray, Triangles, Vec3};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

const SCENE_SIZE: f32 = 100.0;
const RAYS: usize = 2_000;
/// Brute force is too slow for the full batch; it runs this many.
const BRUTE_RAYS: usize = 40;

/// A UV sphere: `nu` x `nv` quads, poles as fans.
fn sphere(c: Vec3, r: f32, nu: u32, nv: u32, out: &mut Vec<[Vec3; 3]>) {
    let p = |i: u32, j: u32| {
        let a = i as f32 / nu as f32 * std::f32::consts::TAU;
        let b = j as f32 / nv as f32 * std::f32::consts::PI;
        c + r * Vec3::new(b.sin() * a.cos(), b.cos(), b.sin() * a.sin())
    };
    for i in 0..nu {
        for j in 0..nv {
            let (a, b, cc, d) = (p(i, j), p(i + 1, j), p(i + 1, j + 1), p(i, j + 1));
            if j > 0 {
                out.push([a, b, cc]);
            }
            if j + 1 < nv {
                out.push([a, cc, d]);
            }
        }
    }
}

/// A tessellated ground plane (y = 0) with spheres and boxes on it;
/// about `target` triangles.
fn park(seed: u64, target: usize) -> Triangles {
    let mut r = Pcg64::seed_from_u64(seed);
    let mut tris = Vec::new();
    let n = 40;
    let step = SCENE_SIZE / n as f32;
    for i in 0..n {
        for j in 0..n {
            let a = Vec3::new(i as f32 * step, 0.0, j as f32 * step);
            let (b, c, d) = (
                a + Vec3::X * step,
                a + Vec3::new(step, 0.0, step),
                a + Vec3::Z * step,
            );
            tris.push([a, c, b]);
            tris.push([a, d, c]);
        }
    }
    while tris.len() < target {
        let x = r.gen_range(2.0..SCENE_SIZE - 2.0);
        let z = r.gen_range(2.0..SCENE_SIZE - 2.0);
        let s = r.gen_range(0.4..2.0);
        if r.gen_bool(0.6) {
            sphere(
                Vec3::new(x, s + r.gen_range(0.0..3.0), z),
                s,
                10,
                6,
                &mut tris,
            );
        } else {
            let lo = Vec3::new(x - s, 0.0, z - s);
            let hi = lo + Vec3::new(2.0 * s, r.gen_range(0.5..8.0), 2.0 * s);
            tris.extend(Aabb::new(lo, hi).surface_triangles());
        }
    }
    Triangles::new(tris)
}

/// A random point in the layer where the objects are.
fn scene_point(r: &mut Pcg64) -> Vec3 {
    Vec3::new(
        r.gen_range(0.0..SCENE_SIZE),
        r.gen_range(0.05..6.0),
        r.gen_range(0.0..SCENE_SIZE),
    )
}

fn short_segments(seed: u64, len: f32, n: usize) -> Vec<Ray> {
    let mut r = Pcg64::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let a = scene_point(&mut r);
            let d = Vec3::new(
                r.gen_range(-1.0..1.0),
                r.gen_range(-1.0..1.0),
                r.gen_range(-1.0..1.0),
            );
            Ray::segment(a, a + d.normalize_or_zero() * len)
        })
        .collect()
}

/// The light the shadow rays end at, beyond the scene's far corner.
const LIGHT: Vec3 = Vec3::new(1.1 * SCENE_SIZE, 0.3 * SCENE_SIZE, 1.1 * SCENE_SIZE);

/// From points among the objects to [`LIGHT`].
fn shadow_rays(seed: u64, n: usize) -> Vec<Ray> {
    let mut r = Pcg64::seed_from_u64(seed);
    let light = LIGHT;
    (0..n)
        .map(|_| {
            let a = Vec3::new(
                r.gen_range(0.0..0.3 * SCENE_SIZE),
                r.gen_range(0.05..3.0),
                r.gen_range(0.0..0.3 * SCENE_SIZE),
            );
            Ray::segment(a, light)
        })
        .collect()
}

fn occluded_all(a: &dyn Accelerator, rays: &[Ray]) -> usize {
    rays.iter()
        .filter(|ray| a.occluded(ray, 0.0, 1.0 - 1e-5))
        .count()
}

fn camera_benches(c: &mut Criterion, tris: &Triangles, nested: &NestedGrid) {
    const SIDE: u32 = 256;
    let eye = Vec3::new(-0.1 * SCENE_SIZE, 0.15 * SCENE_SIZE, -0.1 * SCENE_SIZE);
    let target = Vec3::new(0.5 * SCENE_SIZE, 0.0, 0.5 * SCENE_SIZE);
    let camera = Camera::look_at(eye, target, Vec3::Y, 50.0, SIDE, SIDE).expect("camera");
    let grid = TileGrid {
        x0: 0,
        y0: 0,
        x1: SIDE,
        y1: SIDE,
        tile: 8,
    };
    let bins = TileBins::build(tris, &camera, grid).expect("within the budget");
    let rays: Vec<(f32, f32, Ray)> = grid
        .pixels()
        .map(|(x, y)| (x as f32 + 0.5, y as f32 + 0.5))
        .map(|(x, y)| (x, y, camera.ray(x, y)))
        .collect();
    let through_bins = |rays: &[(f32, f32, Ray)]| {
        rays.iter()
            .filter(|(x, y, r)| bins.nearest(*x, *y, r).flatten().is_some())
            .count()
    };
    let through_grid = |rays: &[(f32, f32, Ray)]| {
        rays.iter()
            .filter(|(_, _, r)| nested.intersect(r, 0.0, f32::INFINITY).is_some())
            .count()
    };
    assert_eq!(
        through_bins(&rays),
        through_grid(&rays),
        "the bins and the grid disagree"
    );

    let mut g = c.benchmark_group("camera_rays");
    g.throughput(Throughput::Elements(rays.len() as u64));
    g.bench_function("nested", |bch| bch.iter(|| through_grid(black_box(&rays))));
    g.bench_function("tile_bins", |bch| {
        bch.iter(|| through_bins(black_box(&rays)))
    });
    g.finish();
    c.bench_function("build/tile_bins", |bch| {
        bch.iter(|| TileBins::build(black_box(tris), &camera, grid))
    });
}

/// The shadow rays as the renderer casts them (`occluded_towards` its
/// light): through the nested grid's light tables and through the light
/// bins in front of it, checked to agree.
fn light_benches(c: &mut Criterion, tris: &Triangles, rays: &[Ray]) {
    let build = || -> Box<dyn Accelerator> {
        Box::new(NestedGrid::new(tris.clone(), &AccelConfig::default()).expect("nested builds"))
    };
    let mut tables = build();
    tables.set_targets(&[LIGHT]);
    let bins = WithLightBins::new(build(), &[LIGHT], &[Binning::Now], 128);
    let towards = |a: &dyn Accelerator, rays: &[Ray]| {
        rays.iter()
            .filter(|r| a.occluded_towards(r, 0.0, 1.0 - 1e-5, 0))
            .count()
    };
    assert_eq!(
        towards(tables.as_ref(), rays),
        towards(&bins, rays),
        "the bins and the grid disagree"
    );
    let mut g = c.benchmark_group("light_rays");
    g.throughput(Throughput::Elements(rays.len() as u64));
    g.bench_function("nested_tables", |bch| {
        bch.iter(|| towards(tables.as_ref(), black_box(rays)))
    });
    g.bench_function("light_bins", |bch| {
        bch.iter(|| towards(&bins, black_box(rays)))
    });
    g.finish();
    c.bench_function("build/light_bins", |bch| {
        bch.iter(|| accel_grid::LightBins::build(black_box(tris), &[LIGHT], &[true], 128))
    });
}

fn benches(c: &mut Criterion) {
    let tris = park(1, 30_000);
    let config = AccelConfig::default();
    let grid = UniformGrid::new(tris.clone(), &config).expect("grid builds");
    let nested = NestedGrid::new(tris.clone(), &config).expect("nested builds");
    let brute = BruteForce::new(tris.clone());
    let s = nested.stats();
    let b = tris.bounds();
    let cell = (b.extent()
        / Vec3::new(
            s.resolution[0] as f32,
            s.resolution[1] as f32,
            s.resolution[2] as f32,
        ))
    .max_element();
    let short_len = 3.0 * cell;
    let short = short_segments(2, short_len, RAYS);
    let long = shadow_rays(3, RAYS);
    eprintln!(
        "scene: {} triangles; grid {:?} ({} refs); nested {:?}, {} subgrids, {} cells, {} refs; \
         short segments {short_len:.2} long, shadow rays ~{:.0} long; occluded short {} / long {}",
        tris.len(),
        grid.stats().resolution,
        grid.stats().references,
        s.resolution,
        s.subgrids,
        s.cells,
        s.references,
        long.iter().map(|r| r.dir.length()).sum::<f32>() / RAYS as f32,
        occluded_all(&nested, &short),
        occluded_all(&nested, &long),
    );

    let mut g = c.benchmark_group("build");
    g.bench_function("grid", |bch| {
        bch.iter(|| UniformGrid::new(black_box(tris.clone()), &config).expect("builds"))
    });
    g.bench_function("nested", |bch| {
        bch.iter(|| NestedGrid::new(black_box(tris.clone()), &config).expect("builds"))
    });
    g.finish();

    for (name, rays) in [("occluded_short", &short), ("occluded_long", &long)] {
        let mut g = c.benchmark_group(name);
        g.throughput(Throughput::Elements(RAYS as u64));
        for (kind, a) in [("grid", &grid as &dyn Accelerator), ("nested", &nested)] {
            g.bench_with_input(BenchmarkId::new(kind, RAYS), rays, |bch, rays| {
                bch.iter(|| occluded_all(a, rays))
            });
        }
        g.throughput(Throughput::Elements(BRUTE_RAYS as u64));
        g.bench_with_input(
            BenchmarkId::new("brute", BRUTE_RAYS),
            &rays[..BRUTE_RAYS],
            |bch, rays| bch.iter(|| occluded_all(&brute, rays)),
        );
        g.finish();
    }
    camera_benches(c, &tris, &nested);
    light_benches(c, &tris, &long);
}

criterion_group! {
    name = segments;
    config = Criterion::default()
        .sample_size(10)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2));
    targets = benches
}
criterion_main!(segments);
