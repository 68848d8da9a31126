//! Developer tasks for lightmesh, run as `cargo xtask <task>` (alias in
//! `.cargo/config.toml`). Each task lives in its own module with a clap
//! `Args` struct and a `run(args) -> anyhow::Result<()>`.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod accuracy;
mod bench_lmm;
mod bench_rays;
mod bench_tracing;
mod flamegraph;
mod gen_scenes;
mod gen_templates;
mod stats;

#[derive(Debug, Parser)]
#[command(name = "xtask", about = "lightmesh developer tasks")]
struct Cli {
    #[command(subcommand)]
    task: Task,
}

#[derive(Debug, Subcommand)]
enum Task {
    /// Write the procedural paper-like scenes (gazebo, child park, garden).
    GenScenes(gen_scenes::Args),
    /// Write the interpolation-sphere template files.
    GenTemplates(gen_templates::Args),
    /// The paper's Tables 3 and 4: LMM none/ct/ot against RT.
    BenchLmm(bench_lmm::Args),
    /// Ray throughput of every accelerator, build times, RT render times.
    BenchRays(bench_rays::Args),
    /// What the tracing spans cost: lmm-cli with and without them, and
    /// recording them.
    BenchTracing(bench_tracing::Args),
    /// Render with tracing spans and draw them as a flamegraph SVG.
    Flamegraph(flamegraph::Args),
    /// The time-versus-error study of every LMM approximation.
    Accuracy(accuracy::Args),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.task {
        Task::GenScenes(a) => gen_scenes::run(a),
        Task::GenTemplates(a) => gen_templates::run(a),
        Task::Flamegraph(a) => flamegraph::run(a),
        Task::BenchRays(a) => bench_rays::run(a),
        Task::BenchLmm(a) => bench_lmm::run(a),
        Task::BenchTracing(a) => bench_tracing::run(a),
        Task::Accuracy(a) => accuracy::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
