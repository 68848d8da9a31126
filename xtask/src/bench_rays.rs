//! `cargo xtask bench-rays SCENE`: ray throughput of every accelerator on
//! one scene (primary rays from the scene's camera, shadow rays from their
//! hits to every light), build times, and the RT render time at the given
//! sizes. Shadow rays are timed twice: through `occluded`, as any segment,
//! and through `occluded_towards`, the query the renderer uses, which knows
//! the light each one ends at (both must give the same answers; the run
//! checks it); the RT render likewise with and without the lights as the
//! accelerator's targets. Medians of several runs, in one process; the RT
//! render with and without targets takes turns run by run, so that ratio
//! shares the machine's load, while the other measurements run one after
//! another and a change of load between them shows in their ratios. Each throughput is given by wall
//! clock and by CPU time (the thread CPU time of the rayon pool's threads,
//! summed): on a shared, loaded machine the wall clock also counts the time
//! the threads waited for a core, the CPU time does not.
//!
//! `--dump DIR` also writes the triangles and the rays as little-endian f32
//! files for `bench/embree_side_by_side.py`, which times Intel Embree on
//! exactly the same rays.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use crate::stats::median_duration;
use accel_grid::{
    build_accelerator, AccelConfig, AccelKind, Accelerator, Binning, TileBins, TileGrid,
    WithLightBins,
};
use anyhow::Context;
use cpu_time::ThreadTime;
use geometry::{offset_ray_origin, Ray, Vec3};
use rayon::prelude::*;
use shading::pipeline::{
    make_visibility, prepare, render_prepared, Method, NoProgress, RenderJob, LIGHT_FACE_TILES,
};
use shading::render::BIN_TILE;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Scene file (the child-park-like scene: `cargo xtask gen-scenes`).
    #[arg(default_value = "scenes/generated/childpark.toml")]
    pub scene: PathBuf,
    /// Image side for the ray sets.
    #[arg(long, default_value_t = 512)]
    pub size: u32,
    /// Runs per measurement; the median is reported.
    #[arg(long, default_value_t = 3, value_parser = crate::stats::runs)]
    pub runs: usize,
    /// Image sides for the RT render times.
    #[arg(long, value_delimiter = ',', default_value = "512,1024")]
    pub render_sizes: Vec<u32>,
    /// Brute force casts only this many rays of each kind (it is slow).
    #[arg(long, default_value_t = 2048)]
    pub brute_rays: usize,
    /// Write triangles and rays here for the Embree side-by-side script.
    #[arg(long)]
    pub dump: Option<PathBuf>,
}

struct RaySet {
    primary: Vec<Ray>,
    /// Shadow segments: origin and end point (t in (0, 1)).
    shadow: Vec<Ray>,
    /// The light each shadow segment ends at.
    light: Vec<usize>,
    /// The primary ray (pixel) each shadow segment starts from.
    pixel: Vec<usize>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let mut job = RenderJob::new(&args.scene);
    job.width = Some(args.size);
    job.height = Some(args.size);
    job.accel = AccelKind::Nested;
    let prepared = prepare(&job).with_context(|| format!("{}", args.scene.display()))?;
    let scene = &prepared.scene;
    let rays = ray_set(&prepared.camera, prepared.accel.as_ref(), scene);
    println!(
        "scene {}: {} triangles, {} lights; {} primary rays, {} shadow rays; {} threads",
        args.scene.display(),
        scene.triangles.len(),
        scene.lights.len(),
        rays.primary.len(),
        rays.shadow.len(),
        rayon::current_num_threads()
    );
    if let Some(dir) = &args.dump {
        dump(dir, scene.triangles.as_slice(), &rays)?;
    }
    println!(
        "| accel | build (ms) | targets (ms) | primary wall (Mrays/s) | primary CPU (Mrays/s) \
         | shadow wall (Mrays/s) | shadow CPU (Mrays/s) \
         | to-light wall (Mrays/s) | to-light CPU (Mrays/s) |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|");
    let lights: Vec<Vec3> = scene.lights.iter().map(|l| l.position).collect();
    for kind in AccelKind::ALL {
        let mut builds = Vec::new();
        let mut accel = None;
        for _ in 0..args.runs {
            let t = Instant::now();
            accel = Some(build_accelerator(
                kind,
                scene.triangles.clone(),
                &AccelConfig::default(),
            )?);
            builds.push(t.elapsed());
        }
        let mut accel = accel.context("no run")?;
        let mut targets = Vec::new();
        for _ in 0..args.runs {
            let t = Instant::now();
            accel.set_targets(&lights);
            targets.push(t.elapsed());
        }
        let n = if kind == AccelKind::Brute {
            args.brute_rays
        } else {
            usize::MAX
        };
        let primary = &rays.primary[..rays.primary.len().min(n)];
        let shadow = &rays.shadow[..rays.shadow.len().min(n)];
        let light = &rays.light[..shadow.len()];
        let tp = median(args.runs, || cast_primary(accel.as_ref(), primary))?;
        let ts = median(args.runs, || cast_shadow(accel.as_ref(), shadow))?;
        let tl = median(args.runs, || cast_to_lights(accel.as_ref(), shadow, light))?;
        check_same_answers(accel.as_ref(), shadow, light)?;
        let mrays = |n: usize, d: Duration| n as f64 / d.as_secs_f64() / 1e6;
        println!(
            "| {} | {:.1} | {:.1} | {:.4} | {:.4} | {:.4} | {:.4} | {:.4} | {:.4} |",
            kind.name(),
            ms(median_duration(&builds)),
            ms(median_duration(&targets)),
            mrays(primary.len(), tp.wall),
            mrays(primary.len(), tp.cpu),
            mrays(shadow.len(), ts.wall),
            mrays(shadow.len(), ts.cpu),
            mrays(shadow.len(), tl.wall),
            mrays(shadow.len(), tl.cpu),
        );
    }
    tile_bins_row(
        &args,
        &prepared.camera,
        prepared.accel.as_ref(),
        &rays.primary,
    )?;
    light_bins_row(&args, scene, &prepared.camera, &lights, &rays)?;
    println!();
    println!(
        "| RT render | wall time (s), nested, median of {} | CPU time (s) \
         | CPU time without light targets (no light tables or bins) (s) |",
        args.runs
    );
    println!("|---|---:|---:|---:|");
    for &size in &args.render_sizes {
        let mut job = job.clone();
        job.width = Some(size);
        job.height = Some(size);
        job.method = Method::Rt;
        // One scene; its tables are taken away and given back between
        // renders (outside the timing) rather than loading it twice.
        let mut p = prepare(&job)?;
        let render = |p: &shading::pipeline::Prepared| {
            let vis = make_visibility(Method::Rt, p)?;
            timed(|| {
                render_prepared(p, &vis, &NoProgress);
            })
        };
        // Interleaved, so that both see the same machine load.
        let (mut a, mut b) = (Vec::new(), Vec::new());
        for _ in 0..args.runs {
            p.accel.set_targets(&lights);
            a.push(render(&p)?);
            p.accel.set_targets(&[]);
            b.push(render(&p)?);
        }
        let wall = median_duration(&a.iter().map(|t| t.wall).collect::<Vec<_>>());
        let cpu = median_duration(&a.iter().map(|t| t.cpu).collect::<Vec<_>>());
        let cpu_without = median_duration(&b.iter().map(|t| t.cpu).collect::<Vec<_>>());
        println!(
            "| {size}x{size} | {:.3} | {:.3} | {:.3} |",
            wall.as_secs_f64(),
            cpu.as_secs_f64(),
            cpu_without.as_secs_f64()
        );
    }
    Ok(())
}

/// The shadow rays through the nested grid behind [`WithLightBins`] (what
/// the renderer casts hard shadow rays with), checked answer for answer
/// against the nested grid alone; at the renderer's largest face tiles.
/// In image rows (the dump's order, as for every other row) and in the
/// renderer's order, tile by tile, where the rays of one tile share the
/// bins' cache lines; the nested grid in tile order too, for the ratio.
fn light_bins_row(
    args: &Args,
    scene: &shading::Scene,
    camera: &geometry::Camera,
    lights: &[Vec3],
    rays: &RaySet,
) -> anyhow::Result<()> {
    let grid = || {
        build_accelerator(
            AccelKind::Nested,
            scene.triangles.clone(),
            &AccelConfig::default(),
        )
    };
    let mut builds = Vec::new();
    let mut accel = None;
    let binned = vec![Binning::Now; lights.len()];
    for _ in 0..args.runs {
        let inner = grid()?;
        let t = Instant::now();
        accel = Some(WithLightBins::new(inner, lights, &binned, LIGHT_FACE_TILES));
        builds.push(t.elapsed());
    }
    let accel = accel.context("no run")?;
    // `occluded` goes to the nested grid, `occluded_towards` to the bins.
    check_same_answers(&accel, &rays.shadow, &rays.light)?;
    let (shadow, light) = in_tile_order(camera, rays);
    let mut plain = grid()?;
    plain.set_targets(lights);
    let rows = median(args.runs, || {
        cast_to_lights(&accel, &rays.shadow, &rays.light)
    })?;
    let tiles = median(args.runs, || cast_to_lights(&accel, &shadow, &light))?;
    let nested_tiles = median(args.runs, || {
        cast_to_lights(plain.as_ref(), &shadow, &light)
    })?;
    let mrays = |d: Duration| rays.shadow.len() as f64 / d.as_secs_f64() / 1e6;
    let refs = accel.bins().references();
    let build = format!("{:.1}", ms(median_duration(&builds)));
    for (what, t, build) in [
        (
            format!("nested + light bins (to-light only, image rows; {refs} references)"),
            rows,
            build.as_str(),
        ),
        (
            "nested + light bins (to-light only, tile by tile)".to_string(),
            tiles,
            "",
        ),
        (
            "nested (to-light only, tile by tile)".to_string(),
            nested_tiles,
            "",
        ),
    ] {
        println!(
            "| {what} | | {build} | | | | | {:.4} | {:.4} |",
            mrays(t.wall),
            mrays(t.cpu),
        );
    }
    Ok(())
}

/// The shadow rays and their lights in the renderer's order: by pixel,
/// render tile by render tile.
fn in_tile_order(camera: &geometry::Camera, rays: &RaySet) -> (Vec<Ray>, Vec<usize>) {
    let tiles = TileGrid {
        x0: 0,
        y0: 0,
        x1: camera.width(),
        y1: camera.height(),
        tile: shading::render::TILE,
    };
    let w = camera.width() as usize;
    let mut rank = vec![0usize; rays.primary.len()];
    for (k, (x, y)) in tiles.pixels().enumerate() {
        rank[y as usize * w + x as usize] = k;
    }
    let mut order: Vec<usize> = (0..rays.shadow.len()).collect();
    order.sort_by_key(|&i| rank[rays.pixel[i]]);
    (
        order.iter().map(|&i| rays.shadow[i]).collect(),
        order.iter().map(|&i| rays.light[i]).collect(),
    )
}

/// The camera rays through [`TileBins`] (what the renderer casts them
/// with), checked hit for hit against `accel`.
fn tile_bins_row(
    args: &Args,
    camera: &geometry::Camera,
    accel: &dyn Accelerator,
    primary: &[Ray],
) -> anyhow::Result<()> {
    let grid = TileGrid {
        x0: 0,
        y0: 0,
        x1: camera.width(),
        y1: camera.height(),
        tile: BIN_TILE,
    };
    let mut builds = Vec::new();
    let mut bins = None;
    for _ in 0..args.runs {
        let t = Instant::now();
        bins = TileBins::build(accel.triangles(), camera, grid);
        builds.push(t.elapsed());
    }
    let bins = bins.context("the scene's camera rays exceed the tile bins' budget")?;
    let w = camera.width() as usize;
    // The camera rays of `ray_set`, through the pixel centres.
    let centre = |i: usize| ((i % w) as f32 + 0.5, (i / w) as f32 + 0.5);
    let nearest = |i: usize, r: &Ray| {
        let (x, y) = centre(i);
        bins.nearest(x, y, r).flatten()
    };
    // In the renderer's order, tile by tile: rays of one tile share a bin.
    let order: Vec<usize> = grid
        .pixels()
        .map(|(x, y)| y as usize * w + x as usize)
        .collect();
    let tp = median(args.runs, || {
        timed(|| {
            let hits: usize = order
                .par_iter()
                .with_min_len(256)
                .filter(|&&i| nearest(i, &primary[i]).is_some())
                .count();
            std::hint::black_box(hits);
        })
    })?;
    if let Some(i) = (0..primary.len())
        .find(|&i| nearest(i, &primary[i]) != accel.intersect(&primary[i], 0.0, f32::INFINITY))
    {
        anyhow::bail!("tile bins and the accelerator disagree on camera ray {i}");
    }
    let mrays = |d: Duration| primary.len() as f64 / d.as_secs_f64() / 1e6;
    println!(
        "| tile bins (camera rays only, in tile order; {} references) | {:.1} | | {:.4} | {:.4} | | | | |",
        bins.references(),
        ms(median_duration(&builds)),
        mrays(tp.wall),
        mrays(tp.cpu),
    );
    Ok(())
}

fn ray_set(camera: &geometry::Camera, accel: &dyn Accelerator, scene: &shading::Scene) -> RaySet {
    let (w, h) = (camera.width(), camera.height());
    let primary: Vec<Ray> = (0..h)
        .flat_map(|y| (0..w).map(move |x| camera.ray(x as f32 + 0.5, y as f32 + 0.5)))
        .collect();
    let (shadow, (light, pixel)): (Vec<Ray>, (Vec<usize>, Vec<usize>)) = primary
        .par_iter()
        .enumerate()
        .flat_map_iter(|(px, ray)| {
            let hit = accel.intersect(ray, 0.0, f32::INFINITY);
            let mut out = Vec::new();
            if let Some(hit) = hit {
                let p = ray.at(hit.t);
                let mut n = accel
                    .triangles()
                    .geometric_normal(hit.prim)
                    .normalize_or_zero();
                if n.dot(ray.dir) > 0.0 {
                    n = -n;
                }
                for (i, l) in scene.lights.iter().enumerate() {
                    if n.dot(l.position - p) > 0.0 {
                        let tri = accel.triangles().get(hit.prim);
                        out.push((
                            Ray::segment(offset_ray_origin(p, n, tri), l.position),
                            (i, px),
                        ));
                    }
                }
            }
            out
        })
        .unzip();
    RaySet {
        primary,
        shadow,
        light,
        pixel,
    }
}

/// Wall-clock and CPU time of one measurement.
#[derive(Clone, Copy, Debug)]
struct Timing {
    wall: Duration,
    cpu: Duration,
}

/// The CPU time consumed so far by the threads of the rayon pool, summed.
/// The calling thread only waits for the pool, so it is left out.
fn pool_cpu_time() -> anyhow::Result<Duration> {
    rayon::broadcast(|_| ThreadTime::try_now().map(|t| t.as_duration()))
        .into_iter()
        .try_fold(Duration::ZERO, |sum, t| Ok(sum + t?))
}

/// Times `f`, which must do its work on the rayon pool.
fn timed(f: impl FnOnce()) -> anyhow::Result<Timing> {
    let cpu = pool_cpu_time().context("thread CPU time")?;
    let start = Instant::now();
    f();
    let wall = start.elapsed();
    let cpu = pool_cpu_time()
        .context("thread CPU time")?
        .saturating_sub(cpu);
    Ok(Timing { wall, cpu })
}

fn cast_primary(accel: &dyn Accelerator, rays: &[Ray]) -> anyhow::Result<Timing> {
    timed(|| {
        let hits: usize = rays
            .par_iter()
            .with_min_len(256)
            .filter(|r| accel.intersect(r, 0.0, f32::INFINITY).is_some())
            .count();
        std::hint::black_box(hits);
    })
}

fn cast_shadow(accel: &dyn Accelerator, rays: &[Ray]) -> anyhow::Result<Timing> {
    timed(|| {
        let blocked: usize = rays
            .par_iter()
            .with_min_len(256)
            .filter(|r| accel.occluded(r, 0.0, 1.0 - 1e-5))
            .count();
        std::hint::black_box(blocked);
    })
}

/// Shadow rays through the query that knows where they end.
fn cast_to_lights(
    accel: &dyn Accelerator,
    rays: &[Ray],
    light: &[usize],
) -> anyhow::Result<Timing> {
    timed(|| {
        let blocked: usize = rays
            .par_iter()
            .zip(light)
            .with_min_len(256)
            .filter(|(r, &l)| accel.occluded_towards(r, 0.0, 1.0 - 1e-5, l))
            .count();
        std::hint::black_box(blocked);
    })
}

/// The two shadow queries must agree on every ray; a benchmark of a wrong
/// answer would be worthless.
fn check_same_answers(
    accel: &dyn Accelerator,
    rays: &[Ray],
    light: &[usize],
) -> anyhow::Result<()> {
    let differ = rays
        .par_iter()
        .zip(light)
        .filter(|(r, &l)| {
            accel.occluded(r, 0.0, 1.0 - 1e-5) != accel.occluded_towards(r, 0.0, 1.0 - 1e-5, l)
        })
        .count();
    anyhow::ensure!(
        differ == 0,
        "occluded_towards differs from occluded on {differ} rays"
    );
    Ok(())
}

/// Medians of the wall and of the CPU times of `runs` measurements, each
/// taken on its own.
fn median(runs: usize, mut f: impl FnMut() -> anyhow::Result<Timing>) -> anyhow::Result<Timing> {
    let times = (0..runs).map(|_| f()).collect::<anyhow::Result<Vec<_>>>()?;
    Ok(Timing {
        wall: median_duration(&times.iter().map(|t| t.wall).collect::<Vec<_>>()),
        cpu: median_duration(&times.iter().map(|t| t.cpu).collect::<Vec<_>>()),
    })
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

/// `triangles.f32` (9 floats each), `primary.f32` and `shadow.f32` (origin
/// and direction, 6 floats each; shadow rays hit only for t in (0, 1)).
fn dump(dir: &Path, tris: &[[Vec3; 3]], rays: &RaySet) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("{}", dir.display()))?;
    let write = |name: &str, floats: &mut dyn Iterator<Item = f32>| -> anyhow::Result<()> {
        let path = dir.join(name);
        let mut f = std::io::BufWriter::new(
            std::fs::File::create(&path).with_context(|| format!("{}", path.display()))?,
        );
        for x in floats {
            f.write_all(&x.to_le_bytes())?;
        }
        Ok(())
    };
    write(
        "triangles.f32",
        &mut tris
            .iter()
            .flat_map(|t| t.iter().flat_map(|v| v.to_array())),
    )?;
    let ray_floats = |r: &Ray| [r.origin.to_array(), r.dir.to_array()].concat();
    write("primary.f32", &mut rays.primary.iter().flat_map(ray_floats))?;
    write("shadow.f32", &mut rays.shadow.iter().flat_map(ray_floats))?;
    println!("dumped triangles and rays to {}", dir.display());
    Ok(())
}
