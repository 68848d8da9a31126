//! `cargo xtask bench-tracing`: what the tracing spans cost a render.
//!
//! Builds `lmm-cli` in release twice, as shipped and with `--features
//! no-spans` (every info/debug/trace span compiled out), each into its own
//! target directory so neither build evicts the other, then renders the
//! same scene alternately with both, and with the first one under
//! `--trace` (a subscriber that records every span). Times are the render
//! stage from `--json` (`times_s.render`), so scene loading and image
//! writing do not dilute the difference; the process's wall time is
//! reported beside it. Prints a markdown table (and writes it with `--out`).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use anyhow::{bail, Context};

use crate::stats::median;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Scene to render (`cargo xtask gen-scenes` writes the default).
    #[arg(long, default_value = "scenes/generated/childpark_2l.toml")]
    pub scene: PathBuf,
    /// Image width and height.
    #[arg(long, default_value_t = 512)]
    pub size: u32,
    /// Measured runs of each build per method, interleaved; the median is
    /// reported.
    #[arg(long, default_value_t = 7, value_parser = crate::stats::runs)]
    pub runs: usize,
    /// Write the markdown here as well as printing it.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// The methods measured, as `lmm-cli render` options.
const METHODS: [(&str, &[&str]); 2] = [
    ("rt", &["--method", "rt"]),
    (
        "lmm cc 100 ki 2 ct",
        &[
            "--method",
            "lmm",
            "--cc",
            "100",
            "--ki",
            "2",
            "--local-vis",
            "ct",
        ],
    ),
];

/// One way of running a render: which build, and whether `--trace`
/// records the spans.
struct Variant {
    name: &'static str,
    exe: PathBuf,
    trace: bool,
}

/// Render and process wall times of one variant's runs, in seconds.
#[derive(Default)]
struct Times {
    render: Vec<f64>,
    wall: Vec<f64>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if !args.scene.exists() {
        bail!(
            "{}: no such scene (the default is written by `cargo xtask gen-scenes`)",
            args.scene.display()
        );
    }
    let base = target_dir().join("bench-tracing");
    let spans = build(&base.join("spans"), None)?;
    let no_spans = build(&base.join("no-spans"), Some("no-spans"))?;
    let variants = [
        Variant {
            name: "spans compiled in, not recorded",
            exe: spans.clone(),
            trace: false,
        },
        Variant {
            name: "`--features no-spans`",
            exe: no_spans,
            trace: false,
        },
        Variant {
            name: "spans recorded (`--trace FILE.folded`)",
            exe: spans,
            trace: true,
        },
    ];
    let load_before = load_average();
    let mut md = String::new();
    writeln!(
        md,
        "Produced by `cargo xtask bench-tracing{}` on {}, {}x{}, {} threads; times are medians of {} interleaved rounds (seconds): render is `times_s.render` of `--json`, wall is the whole process; a round runs each build once, and its ratio is that round's render time over the no-spans build's.\n",
        if args.runs == 7 { String::new() } else { format!(" --runs {}", args.runs) },
        args.scene.display(),
        args.size,
        args.size,
        std::thread::available_parallelism().map_or(0, |n| n.get()),
        args.runs
    )?;
    writeln!(
        md,
        "| method | build | render (s) | render, fastest (s) | wall (s) | render / no-spans | per-round ratio, median |"
    )?;
    writeln!(md, "|---|---|---:|---:|---:|---:|---:|")?;
    for (method, options) in METHODS {
        let mut times: Vec<Times> = variants.iter().map(|_| Times::default()).collect();
        // The first run of each variant is not counted: it generates the
        // template file (LMM) and brings the scene into the page cache.
        for round in 0..=args.runs {
            // Alternate the order so that no variant always runs right
            // after the same one (load that drifts during a round, turbo).
            let order: Vec<usize> = if round % 2 == 0 {
                (0..variants.len()).collect()
            } else {
                (0..variants.len()).rev().collect()
            };
            for i in order {
                let (render, wall) = render_once(&args, &base, &variants[i], options)?;
                if round > 0 {
                    times[i].render.push(render);
                    times[i].wall.push(wall);
                }
            }
        }
        let baseline = &times[1].render;
        for (v, t) in variants.iter().zip(&times) {
            let ratios: Vec<f64> = t.render.iter().zip(baseline).map(|(a, b)| a / b).collect();
            writeln!(
                md,
                "| {method} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} |",
                v.name,
                median(&t.render),
                t.render.iter().copied().fold(f64::INFINITY, f64::min),
                median(&t.wall),
                median(&t.render) / median(baseline),
                median(&ratios)
            )?;
        }
        eprintln!("{method}: done");
    }
    writeln!(
        md,
        "\nLoad average (1, 5, 15 min) before: {load_before}; after: {}.",
        load_average()
    )?;
    print!("{md}");
    if let Some(out) = &args.out {
        std::fs::write(out, &md).with_context(|| format!("{}", out.display()))?;
    }
    Ok(())
}

/// Where cargo puts builds: `CARGO_TARGET_DIR`, else the workspace's
/// `target/`.
fn target_dir() -> PathBuf {
    std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../target"))
}

/// Builds `lmm-cli` in release into `dir`; returns the binary.
fn build(dir: &Path, features: Option<&str>) -> anyhow::Result<PathBuf> {
    eprintln!(
        "building lmm-cli (release{}) into {}",
        features.map_or(String::new(), |f| format!(", --features {f}")),
        dir.display()
    );
    let mut cargo = Command::new(env!("CARGO"));
    cargo
        .args(["build", "--release", "--quiet", "-p", "cli", "--target-dir"])
        .arg(dir);
    if let Some(f) = features {
        cargo.args(["--features", f]);
    }
    let status = cargo.status().context("cannot run cargo")?;
    if !status.success() {
        bail!("cargo build failed ({status})");
    }
    Ok(dir.join("release").join("lmm-cli"))
}

/// One render; returns its render-stage time and the process's wall time.
fn render_once(
    args: &Args,
    base: &Path,
    v: &Variant,
    options: &[&str],
) -> anyhow::Result<(f64, f64)> {
    let size = args.size.to_string();
    let mut cmd = Command::new(&v.exe);
    // The CLI's own default (warn) is the case measured, whatever the
    // caller's shell sets.
    cmd.env_remove("RUST_LOG")
        .arg("render")
        .arg(&args.scene)
        .args(["--width", &size, "--height", &size, "--json"])
        .arg("--out")
        .arg(base.join("out.png"))
        .arg("--templates-dir")
        .arg(base.join("templates"))
        .args(options);
    if v.trace {
        cmd.arg("--trace").arg(base.join("trace.folded"));
    }
    let start = Instant::now();
    let out = cmd
        .output()
        .with_context(|| format!("cannot run {}", v.exe.display()))?;
    let wall = start.elapsed().as_secs_f64();
    if !out.status.success() {
        bail!(
            "{} failed ({}): {}",
            v.exe.display(),
            out.status,
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let summary: serde_json::Value =
        serde_json::from_slice(&out.stdout).context("lmm-cli --json printed no JSON")?;
    let render = summary["times_s"]["render"]
        .as_f64()
        .context("the JSON summary has no times_s.render")?;
    Ok((render, wall))
}

/// The 1, 5 and 15 minute load averages, as `uptime` shows them (Linux).
fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "unknown".into())
}
