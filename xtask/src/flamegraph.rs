//! `cargo xtask flamegraph SCENE [render options]`: renders with
//! `--trace`, then draws the folded span stacks as an SVG with inferno.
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
    /// Further `lmm-cli render` options, after `--`.
    #[arg(last = true)]
    pub render: Vec<String>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let folded = args.svg.with_extension("folded");
    let image = args.svg.with_extension("png");
    trace_render(&["--release"], &args.scene, &image, &folded, &args.render)?;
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
/// cargo with the given build options (`--release` for real profiles).
fn trace_render(
    build: &[&str],
    scene: &Path,
    image: &Path,
    folded: &Path,
    render: &[String],
) -> anyhow::Result<()> {
    let status = Command::new(env!("CARGO"))
        .arg("run")
        .args(build)
        .args(["--quiet", "-p", "cli", "--", "render"])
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

    /// The whole task on a small LMM render (9 tiles), with a test-profile
    /// `lmm-cli` (cargo builds it if `cargo test --workspace` has not
    /// already): every stage span of the pipeline reaches the SVG by name,
    /// and the tiles, rendered on worker threads, nest under `render`.
    #[test]
    fn a_traced_lmm_render_draws_every_stage() {
        let dir = tempfile::tempdir().expect("temp dir");
        let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/cornell.toml");
        let (image, folded, svg) = (
            dir.path().join("c.png"),
            dir.path().join("c.folded"),
            dir.path().join("c.svg"),
        );
        let templates = dir.path().join("templates");
        let render: Vec<String> = [
            "--width",
            "48",
            "--height",
            "48",
            "--spp",
            "1",
            "--method",
            "lmm",
            "--cc",
            "20",
            "--ki",
            "2",
            "-q",
            "--templates-dir",
        ]
        .iter()
        .map(|s| s.to_string())
        .chain([templates.display().to_string()])
        .collect();
        // The test profile: `cargo test --workspace` has built lmm-cli with
        // it already (for the cli crate's integration tests), so this does
        // not compile the workspace a second time in the dev profile.
        trace_render(&["--profile", "test"], &scene, &image, &folded, &render)
            .expect("traced render");
        folded_to_svg(&folded, &svg, "test").expect("svg");
        let text = std::fs::read_to_string(&svg).expect("read svg");
        for stage in [
            "shading::load::load_scene",
            "shading::load::scene_file::load_scene_file",
            "shading::load::obj::load_obj",
            "accel_grid::registry::build_accelerator",
            "shading::effects::plan_effects",
            "shading::pipeline::load_template",
            "lightmesh_core::lmm::light_mesh",
            "shading::pipeline::render",
            "shading::render::render_tile",
            "shading::output::write_image",
        ] {
            assert!(
                text.contains(&format!("<title>{stage} (")),
                "the flamegraph lacks the {stage} span"
            );
        }
        let stacks = std::fs::read_to_string(&folded).expect("read folded");
        let tiles: Vec<&str> = stacks
            .lines()
            .filter(|l| l.contains("render_tile"))
            .collect();
        assert!(tiles.len() >= 9, "{} tile spans", tiles.len());
        assert!(
            tiles
                .iter()
                .all(|l| l.contains("shading::pipeline::render; shading::render::render_tile")),
            "a tile span outside render: {tiles:?}"
        );
    }
}
