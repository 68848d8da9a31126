//! `cargo xtask flamegraph SCENE [render options]`: renders with
//! `--trace`, then draws the folded span stacks as an SVG with inferno.
//! The xtask sets `--out` (the SVG's path with `.png`) and `--trace` (with
//! `.folded`) itself: they are reserved, not to be passed after `--`.
//!
//! The folded values are span wall time in nanoseconds (tracing-flame), not
//! sampled stacks: a frame's width is the time spent inside that stage,
//! summed over threads, so parallel stages (tiles) can be wider than the
//! wall time of the run.

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{bail, Context};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Scene to render.
    pub scene: PathBuf,
    /// Where to write the SVG.
    #[arg(long, default_value = "flamegraph.svg")]
    pub svg: PathBuf,
    /// Further `lmm-cli render` options, after `--`. Not `--out`/`-o` or
    /// `--trace`: the xtask sets them itself (the image to the SVG's path
    /// with .png, the trace with .folded), and lmm-cli rejects an option
    /// given twice.
    #[arg(last = true)]
    pub render: Vec<String>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let folded = args.svg.with_extension("folded");
    let image = args.svg.with_extension("png");
    trace_render(&args.scene, &image, &folded, &args.render)?;
    folded_to_svg(
        &folded,
        &args.svg,
        &format!("lightmesh: {}", args.scene.display()),
    )?;
    println!(
        "wrote {} (from {}; widths are span wall time in ns summed over threads)",
        args.svg.display(),
        folded.display()
    );
    Ok(())
}

/// Runs `lmm-cli render SCENE --out IMAGE --trace FOLDED [render]` through
/// cargo, in release (a profile of a debug build would mislead).
fn trace_render(
    scene: &Path,
    image: &Path,
    folded: &Path,
    render: &[String],
) -> anyhow::Result<()> {
    let status = Command::new(env!("CARGO"))
        .args(["run", "--release", "--quiet", "-p", "cli", "--", "render"])
        .arg(scene)
        .arg("--out")
        .arg(image)
        .arg("--trace")
        .arg(folded)
        .args(render)
        .status()
        .context("cannot run cargo")?;
    if !status.success() {
        bail!("lmm-cli render failed ({status})");
    }
    Ok(())
}

/// Draws a tracing-flame folded file as a flamegraph SVG.
pub fn folded_to_svg(folded: &Path, svg: &Path, title: &str) -> anyhow::Result<()> {
    let text = std::fs::read_to_string(folded)
        .with_context(|| format!("{}: cannot read the trace", folded.display()))?;
    let output =
        std::fs::File::create(svg).with_context(|| format!("{}: cannot write", svg.display()))?;
    // tracing-flame separates frames by "; ", inferno by ";": the space
    // would start every frame name (and break searching for "shading::").
    let lines: Vec<String> = text.lines().map(|l| l.replace("; ", ";")).collect();
    let mut options = inferno::flamegraph::Options::default();
    options.title = title.to_string();
    options.count_name = "ns".to_string();
    // A render has a few dozen distinct span stacks, so nothing needs
    // pruning; inferno's default drops frames under 0.1 px, which would hide
    // short stages (plan_effects, read_template) from the SVG's search.
    options.min_width = 0.0;
    inferno::flamegraph::from_lines(&mut options, lines.iter().map(String::as_str), output)
        .context("inferno could not draw the flamegraph")?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Folded stacks as `lmm-cli render --trace` writes them (frames joined
    /// by "; ", one tiny stage among long ones) become an SVG in which
    /// every stage is a frame of its own name, without the separator's
    /// space, and the tiny stage is not pruned. That the CLI writes these
    /// stacks for every stage, tiles under `render`, is tested in
    /// `crates/cli/tests/render.rs` (`a_traced_lmm_render_records_every_stage`).
    #[test]
    fn folded_span_stacks_become_named_frames() {
        let dir = tempfile::tempdir().expect("temp dir");
        let (folded, svg) = (dir.path().join("c.folded"), dir.path().join("c.svg"));
        let stacks = "all-threads 148403\n\
            all-threads; shading::load::load_scene 7065\n\
            all-threads; shading::effects::plan_effects 3\n\
            all-threads; shading::pipeline::render 9000000\n\
            all-threads; shading::pipeline::render; shading::render::render_tile 80000000\n";
        std::fs::write(&folded, stacks).expect("write folded");
        folded_to_svg(&folded, &svg, "test").expect("svg");
        let text = std::fs::read_to_string(&svg).expect("read svg");
        for stage in [
            "shading::load::load_scene",
            "shading::effects::plan_effects",
            "shading::pipeline::render",
            "shading::render::render_tile",
        ] {
            assert!(
                text.contains(&format!("<title>{stage} (")),
                "the flamegraph lacks the {stage} frame"
            );
        }
        assert!(
            !text.contains("<title> "),
            "a frame name starts with a space"
        );
    }
}
