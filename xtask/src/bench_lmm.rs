//! `cargo xtask bench-lmm`: the paper's Tables 3 and 4 on our scenes
//! (`--table 34`: render time of LMM with each local-visibility mode,
//! `none`, `ct`, `ot`, against RT, over CC, kI and image size) and its
//! Tables 1 and 2 (`--table 12`: the nested grid alone, then with templates,
//! then with boundary-first too, against RT). Medians of several runs, every
//! configuration measured in one process so the ratios share the machine's
//! load. Times are process CPU time (all threads) of the render stage: on a
//! shared machine the wall clock also counts the time threads wait for a
//! core. Prints a markdown table (and writes it with `--out`).

use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::Context;
use cpu_time::ProcessTime;
use lightmesh_core::{Counters, LmmParams, LocalVisibility};
use shading::effects::ShadowMode;
use shading::pipeline::{make_visibility, prepare, render_prepared, Method, NoProgress, RenderJob};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Scene files (2 lights each, as in the paper's Tables 3 and 4).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "scenes/paper/gazebo.toml,scenes/generated/childpark_2l.toml"
    )]
    pub scenes: Vec<PathBuf>,
    #[arg(long, value_delimiter = ',', default_value = "512,1024")]
    pub sizes: Vec<u32>,
    #[arg(long, value_delimiter = ',', default_value = "100,200,400")]
    pub cc: Vec<u32>,
    #[arg(long, value_delimiter = ',', default_value = "1.1,2,3")]
    pub ki: Vec<f32>,
    /// Runs per configuration; the median is reported.
    #[arg(long, default_value_t = 3)]
    pub runs: usize,
    /// Write the markdown here as well as printing it.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Which of the paper's tables: 34 (local visibility) or 12
    /// (templates and boundary-first). Table 12 defaults to the child park
    /// with 4 lights and the garden, CC 100 and 200, kI 1.2, 2 and 3.
    #[arg(long, default_value_t = 34)]
    pub table: u32,
}

struct Run {
    /// Process CPU time of the render (the median's key).
    time: Duration,
    wall: Duration,
    counters: Counters,
    initialised: u64,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let mut md = String::new();
    writeln!(
        md,
        "Produced by `cargo xtask bench-lmm{}` on {} threads; times are the median of {} runs of the render stage, in CPU seconds summed over the threads (process CPU time; the machine is shared, so wall clock also counts waiting for a core).\n",
        if args.runs == 3 { String::new() } else { format!(" --runs {}", args.runs) },
        rayon::current_num_threads(),
        args.runs
    )?;
    for scene in &args.scenes {
        for &size in &args.sizes {
            match args.table {
                12 => bench_templates(&args, scene, size, &mut md)?,
                _ => bench_scene(&args, scene, size, &mut md)?,
            }
        }
    }
    print!("{md}");
    if let Some(out) = &args.out {
        std::fs::write(out, &md).with_context(|| format!("{}", out.display()))?;
    }
    Ok(())
}

fn bench_scene(args: &Args, scene: &PathBuf, size: u32, md: &mut String) -> anyhow::Result<()> {
    let mut job = RenderJob::new(scene);
    job.width = Some(size);
    job.height = Some(size);
    let rt = measure(args.runs, &job, Method::Rt)?;
    // The same render with no shadow work at all: what every shadow method
    // pays for primary rays, shading and reflections.
    let mut unshadowed = job.clone();
    unshadowed.effects.shadows = Some(ShadowMode::None);
    let floor = measure(args.runs, &unshadowed, Method::Rt)?;
    let (t_rt, t_floor) = (rt.time.as_secs_f64(), floor.time.as_secs_f64());
    writeln!(
        md,
        "### {} at {size}x{size}\n\nRT: {t_rt:.3} s CPU, {:.3} s wall ({} shadow rays). \
         Without shadows: {t_floor:.3} s, so no shadow method can go below {:.2} x RT here; \
         \"vis/RT\" compares the shadow work alone, (ct - that) / (RT - that).\n",
        scene.display(),
        rt.wall.as_secs_f64(),
        rt.counters.shadow_rays,
        t_floor / t_rt,
    )?;
    writeln!(
        md,
        "| CC | kI | none (s) | ct (s) | ot (s) | ct/none | ot/ct | ct/RT | vis/RT | light points init. | short rays (ot) | parity segments (ct) | mean set (ct) |"
    )?;
    writeln!(
        md,
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
    )?;
    for &cc in &args.cc {
        for &ki in &args.ki {
            let lmm = |mode| -> anyhow::Result<Run> {
                let params = LmmParams::new(cc, ki, mode)?;
                measure(args.runs, &job, Method::Lmm(params))
            };
            let none = lmm(LocalVisibility::None)?;
            let ct = lmm(LocalVisibility::Ct)?;
            let ot = lmm(LocalVisibility::Ot)?;
            let s = |r: &Run| r.time.as_secs_f64();
            writeln!(
                md,
                "| {cc} | {ki} | {:.3} | {:.3} | {:.3} | {:.2} | {:.2} | {:.2} | {:.2} | {} | {} | {} | {:.1} |",
                s(&none),
                s(&ct),
                s(&ot),
                s(&ct) / s(&none),
                s(&ot) / s(&ct),
                s(&ct) / t_rt,
                (s(&ct) - t_floor) / (t_rt - t_floor),
                ct.initialised,
                ot.counters.short_rays,
                ct.counters.parity_segments,
                ct.counters.set_size_sum as f64 / ct.counters.sets.max(1) as f64,
            )?;
            eprintln!("{} {size} cc {cc} ki {ki}: done", scene.display());
        }
    }
    writeln!(md)?;
    Ok(())
}

/// Tables 1 and 2: Grid (the nested grid, no templates, `ot` as in the
/// paper), +T (templates), +B (templates and boundary-first), and RT.
fn bench_templates(args: &Args, scene: &PathBuf, size: u32, md: &mut String) -> anyhow::Result<()> {
    let mut job = RenderJob::new(scene);
    job.width = Some(size);
    job.height = Some(size);
    let rt = measure(args.runs, &job, Method::Rt)?;
    writeln!(
        md,
        "### {} at {size}x{size} (ot; ns = {})\n\nRT: {:.3} s CPU.\n",
        scene.display(),
        LmmParams::default().ns,
        rt.time.as_secs_f64()
    )?;
    writeln!(md, "| CC | kI | Grid (s) | +T (s) | +B (s) | T saves | B saves more | +B/RT | short rays Grid | short rays +B | B shortcuts |")?;
    writeln!(
        md,
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
    )?;
    for &cc in &args.cc {
        for &ki in &args.ki {
            let run = |templates: bool, boundary_first: bool| -> anyhow::Result<Run> {
                let params = LmmParams {
                    cc,
                    ki,
                    local_vis: LocalVisibility::Ot,
                    templates,
                    boundary_first,
                    ..LmmParams::default()
                };
                params.validate()?;
                measure(args.runs, &job, Method::Lmm(params))
            };
            let grid = run(false, false)?;
            let t = run(true, false)?;
            let b = run(true, true)?;
            let s = |r: &Run| r.time.as_secs_f64();
            writeln!(
                md,
                "| {cc} | {ki} | {:.3} | {:.3} | {:.3} | {:.0} % | {:.0} % | {:.2} | {} | {} | {} |",
                s(&grid),
                s(&t),
                s(&b),
                100.0 * (1.0 - s(&t) / s(&grid)),
                100.0 * (s(&t) - s(&b)) / s(&grid),
                s(&b) / s(&rt),
                grid.counters.short_rays,
                b.counters.short_rays,
                b.counters.bf_shortcuts,
            )?;
            eprintln!("{} {size} cc {cc} ki {ki}: done", scene.display());
        }
    }
    writeln!(md)?;
    Ok(())
}

/// Median render time of `runs` renders, each with a fresh light mesh (the
/// mesh is lazily filled during the render, so reusing it would hide cost).
fn measure(runs: usize, job: &RenderJob, method: Method) -> anyhow::Result<Run> {
    let mut job = job.clone();
    job.method = method;
    let prepared = prepare(&job).with_context(|| format!("{}", job.scene.display()))?;
    let mut samples = Vec::new();
    for _ in 0..runs.max(1) {
        let vis = make_visibility(method, &prepared)?;
        let (t, cpu) = (Instant::now(), ProcessTime::now());
        let (_, counters) = render_prepared(&prepared, &vis, &NoProgress);
        let (wall, time) = (t.elapsed(), cpu.elapsed());
        let initialised = vis.light_mesh_stats().map_or(0, |s| s.points_initialised);
        samples.push(Run {
            time,
            wall,
            counters: counters.visibility,
            initialised,
        });
    }
    samples.sort_by_key(|r| r.time);
    let mid = samples.len() / 2;
    Ok(samples.swap_remove(mid))
}
