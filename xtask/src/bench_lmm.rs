//! `cargo xtask bench-lmm`: the paper's Tables 3 and 4 on our scenes
//! (`--table 34`: render time of LMM with each local-visibility mode,
//! `none`, `ct`, `ot`, against RT, over CC, kI and image size) and its
//! Tables 1 and 2 (`--table 12`: the nested grid alone, then with templates,
//! then with boundary-first too, against RT). Medians of several runs; the
//! configurations of a table row (RT among them) are rendered in turn, run
//! after run, so that the ratios of a row share the machine's load even
//! when it changes. Times are process CPU time (all threads) of the render stage: on a
//! shared machine the wall clock also counts the time threads wait for a
//! core. Prints a markdown table (and writes it with `--out`).

use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use cpu_time::ProcessTime;
use lightmesh_core::{Counters, LmmParams, LocalVisibility};
use shading::effects::ShadowMode;
use shading::pipeline::{make_visibility, prepare, render_prepared, Method, NoProgress, RenderJob};

use crate::stats::median_duration;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Scene files. Default: the gazebo and the child park with 2 lights
    /// (Tables 3 and 4, as in the paper); with `--table 12` the child park
    /// with its 4 lights and the garden.
    #[arg(long, value_delimiter = ',')]
    pub scenes: Vec<PathBuf>,
    /// Image sides. Default: 512,1024 (Tables 3 and 4); 512 (`--table 12`).
    #[arg(long, value_delimiter = ',')]
    pub sizes: Vec<u32>,
    /// Default: 100,200,400 (Tables 3 and 4); 100,200 (`--table 12`).
    #[arg(long, value_delimiter = ',')]
    pub cc: Vec<u32>,
    /// Default: 1.1,2,3 (Tables 3 and 4); 1.2,2,3 (`--table 12`).
    #[arg(long, value_delimiter = ',')]
    pub ki: Vec<f32>,
    /// Runs per configuration; the median is reported.
    #[arg(long, default_value_t = 3, value_parser = crate::stats::runs)]
    pub runs: usize,
    /// Write the markdown here as well as printing it.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Which of the paper's tables: 34 (local visibility) or 12
    /// (templates and boundary-first).
    #[arg(long, default_value_t = 34)]
    pub table: u32,
}

impl Args {
    /// Fills every list left empty with the chosen table's default.
    fn with_defaults(mut self) -> Self {
        let t12 = self.table == 12;
        if self.scenes.is_empty() {
            self.scenes = if t12 {
                vec![
                    "scenes/generated/childpark.toml".into(),
                    "scenes/generated/garden.toml".into(),
                ]
            } else {
                vec![
                    "scenes/paper/gazebo.toml".into(),
                    "scenes/generated/childpark_2l.toml".into(),
                ]
            };
        }
        if self.sizes.is_empty() {
            self.sizes = if t12 { vec![512] } else { vec![512, 1024] };
        }
        if self.cc.is_empty() {
            self.cc = if t12 {
                vec![100, 200]
            } else {
                vec![100, 200, 400]
            };
        }
        if self.ki.is_empty() {
            self.ki = if t12 {
                vec![1.2, 2.0, 3.0]
            } else {
                vec![1.1, 2.0, 3.0]
            };
        }
        self
    }
}

/// The command as given, for the table's header: every option that was
/// set, defaults left out.
fn command_line(args: &Args) -> String {
    fn list<T: std::fmt::Display>(v: &[T]) -> String {
        v.iter().map(T::to_string).collect::<Vec<_>>().join(",")
    }
    let mut s = String::from("cargo xtask bench-lmm");
    if args.table != 34 {
        s += &format!(" --table {}", args.table);
    }
    let scenes: Vec<_> = args.scenes.iter().map(|p| p.display()).collect();
    for (flag, given) in [
        ("scenes", list(&scenes)),
        ("sizes", list(&args.sizes)),
        ("cc", list(&args.cc)),
        ("ki", list(&args.ki)),
    ] {
        if !given.is_empty() {
            s += &format!(" --{flag} {given}");
        }
    }
    if args.runs != 3 {
        s += &format!(" --runs {}", args.runs);
    }
    if let Some(out) = &args.out {
        s += &format!(" --out {}", out.display());
    }
    s
}

struct Run {
    /// Process CPU time of the render (the median's key).
    time: Duration,
    counters: Counters,
    initialised: u64,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let command = command_line(&args);
    let args = args.with_defaults();
    if !matches!(args.table, 12 | 34) {
        anyhow::bail!("--table {}: the tables are 34 and 12", args.table);
    }
    let mut md = String::new();
    writeln!(
        md,
        "Produced by `{command}` on {} threads; times are the median of {} runs of the render stage, each from a fresh preparation, in CPU seconds summed over the threads (process CPU time; the machine is shared, so wall clock also counts waiting for a core).\n",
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
    // The same render with no shadow work at all: what every shadow method
    // pays for primary rays, shading and reflections.
    let mut unshadowed = job.clone();
    unshadowed.effects.shadows = Some(ShadowMode::None);
    writeln!(
        md,
        "### {} at {size}x{size}\n\n\"no shadows\" is RT with shadows off: no shadow method can go \
         below it. \"vis/RT\" compares the shadow work alone, (ct - no shadows) / (RT - no shadows).\n",
        scene.display(),
    )?;
    writeln!(
        md,
        "| CC | kI | RT (s) | no shadows (s) | none (s) | ct (s) | ot (s) | ct/none | ot/ct | ct/RT | vis/RT | light points init. | short rays (ot) | parity segments (ct) | classes by a seen light (ct) | mean set (ct) |"
    )?;
    writeln!(
        md,
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
    )?;
    for &cc in &args.cc {
        for &ki in &args.ki {
            let lmm =
                |mode| -> anyhow::Result<Method> { Ok(Method::Lmm(LmmParams::new(cc, ki, mode)?)) };
            let runs = measure_interleaved(
                args.runs,
                &[
                    (&job, Method::Rt),
                    (&unshadowed, Method::Rt),
                    (&job, lmm(LocalVisibility::None)?),
                    (&job, lmm(LocalVisibility::Ct)?),
                    (&job, lmm(LocalVisibility::Ot)?),
                ],
            )?;
            let [rt, floor, none, ct, ot] = &runs[..] else {
                unreachable!("five configurations")
            };
            let s = |r: &Run| r.time.as_secs_f64();
            writeln!(
                md,
                "| {cc} | {ki} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.2} | {:.2} | {:.2} | {:.2} | {} | {} | {} | {} | {:.1} |",
                s(rt),
                s(floor),
                s(none),
                s(ct),
                s(ot),
                s(ct) / s(none),
                s(ot) / s(ct),
                s(ct) / s(rt),
                (s(ct) - s(floor)) / (s(rt) - s(floor)),
                ct.initialised,
                ot.counters.short_rays,
                ct.counters.parity_segments,
                ct.counters.lit_classes,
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
    writeln!(
        md,
        "### {} at {size}x{size} (ot; ns = {})\n",
        scene.display(),
        LmmParams::default().ns,
    )?;
    writeln!(md, "| CC | kI | RT (s) | Grid (s) | +T (s) | +B (s) | T saves | B saves more | +B/RT | short rays Grid | short rays +B | B shortcuts |")?;
    writeln!(
        md,
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
    )?;
    for &cc in &args.cc {
        for &ki in &args.ki {
            let method = |templates: bool, boundary_first: bool| -> anyhow::Result<Method> {
                let params = LmmParams {
                    cc,
                    ki,
                    local_vis: LocalVisibility::Ot,
                    templates,
                    boundary_first,
                    ..LmmParams::default()
                };
                params.validate()?;
                Ok(Method::Lmm(params))
            };
            let runs = measure_interleaved(
                args.runs,
                &[
                    (&job, Method::Rt),
                    (&job, method(false, false)?),
                    (&job, method(true, false)?),
                    (&job, method(true, true)?),
                ],
            )?;
            let [rt, grid, t, b] = &runs[..] else {
                unreachable!("four configurations")
            };
            let s = |r: &Run| r.time.as_secs_f64();
            writeln!(
                md,
                "| {cc} | {ki} | {:.3} | {:.3} | {:.3} | {:.3} | {:.0} % | {:.0} % | {:.2} | {} | {} | {} |",
                s(rt),
                s(grid),
                s(t),
                s(b),
                100.0 * (1.0 - s(t) / s(grid)),
                100.0 * (s(t) - s(b)) / s(grid),
                s(b) / s(rt),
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

/// Per configuration, the median render time of `runs` renders, each from
/// a fresh preparation (untimed) and a fresh light mesh: both fill lazily
/// during a render (the light mesh its points, the accelerator the soft
/// lights' bins), so reusing either would make later runs faster than any
/// user's render. The configurations take turns, run after run. The
/// counters are those of the median run (they are the same in every run).
fn measure_interleaved(runs: usize, configs: &[(&RenderJob, Method)]) -> anyhow::Result<Vec<Run>> {
    let jobs: Vec<RenderJob> = configs
        .iter()
        .map(|(job, method)| {
            let mut job = (*job).clone();
            job.method = *method;
            job
        })
        .collect();
    let mut samples: Vec<Vec<Run>> = jobs.iter().map(|_| Vec::new()).collect();
    for _ in 0..runs {
        for (job, out) in jobs.iter().zip(&mut samples) {
            let p = prepare(job).with_context(|| format!("{}", job.scene.display()))?;
            let vis = make_visibility(job.method, &p)?;
            let cpu = ProcessTime::now();
            let (_, counters) = render_prepared(&p, &vis, &NoProgress);
            let time = cpu.elapsed();
            let initialised = vis.light_mesh_stats().map_or(0, |s| s.points_initialised);
            out.push(Run {
                time,
                counters: counters.visibility,
                initialised,
            });
        }
    }
    Ok(samples
        .into_iter()
        .map(|mut v| {
            let time = median_duration(&v.iter().map(|r| r.time).collect::<Vec<_>>());
            v.sort_by_key(|r| r.time);
            let mut run = v.swap_remove(v.len() / 2);
            run.time = time;
            run
        })
        .collect())
}
