//! `cargo xtask flamegraph SCENE [render options]`: renders with
//! `--trace`, then draws the folded span stacks as an SVG with inferno.
//!
//! The folded values are span wall time in nanoseconds (tracing-flame), not
//! sampled stacks: a frame's width is the time spent inside that stage,
//! summed over threads, so parallel stages (tiles) can be wider than the
//! wall time of the run.

use std::path::PathBuf;
use std::process::Command;

use anyhow::{bail, Context};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Scene to render.
    pub scene: PathBuf,
    /// Where to write the SVG.
    #[arg(long, default_value = "flamegraph.svg")]
    pub svg: PathBuf,
    /// Further `lmm-cli render` options, after `--`.
    #[arg(last = true)]
    pub render: Vec<String>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let folded = args.svg.with_extension("folded");
    let image = args.svg.with_extension("png");
    let status = Command::new(env!("CARGO"))
        .args(["run", "--release", "--quiet", "-p", "cli", "--", "render"])
        .arg(&args.scene)
        .arg("--out")
        .arg(&image)
        .arg("--trace")
        .arg(&folded)
        .args(&args.render)
        .status()
        .context("cannot run cargo")?;
    if !status.success() {
        bail!("lmm-cli render failed ({status})");
    }
    let input = std::fs::File::open(&folded)
        .with_context(|| format!("{}: cannot read the trace", folded.display()))?;
    let output = std::fs::File::create(&args.svg)
        .with_context(|| format!("{}: cannot write", args.svg.display()))?;
    let mut options = inferno::flamegraph::Options::default();
    options.title = format!("lightmesh: {}", args.scene.display());
    options.count_name = "ns".to_string();
    inferno::flamegraph::from_reader(&mut options, std::io::BufReader::new(input), output)
        .context("inferno could not draw the flamegraph")?;
    println!(
        "wrote {} (from {}; widths are span wall time in ns summed over threads)",
        args.svg.display(),
        folded.display()
    );
    Ok(())
}
