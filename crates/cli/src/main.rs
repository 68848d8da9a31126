//! `lmm-cli`: the command-line front end of lightmesh.
//!
//! Thin by design: it parses arguments into a `shading::pipeline::RenderJob`,
//! runs it, and prints the summary. No rendering logic lives here; this is
//! the only crate that touches clap, indicatif and tracing-subscriber.

mod args;
mod progress;
mod summary;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let args = args::Cli::parse();
    init_logging(&args);
    match run(args) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(1)
        }
    }
}

fn init_logging(args: &args::Cli) {
    use tracing_subscriber::EnvFilter;
    let default = match (args.quiet, args.verbose) {
        (true, _) => "error",
        (false, 0) => "warn",
        (false, 1) => "info",
        (false, 2) => "debug",
        _ => "trace",
    };
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new(default));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .init();
}

fn run(args: args::Cli) -> anyhow::Result<ExitCode> {
    match args.command {
        args::Command::Render(r) => {
            if let Some(n) = r.threads {
                rayon::ThreadPoolBuilder::new().num_threads(n).build_global()?;
            }
            let job = r.to_job()?;
            let bar = progress::Bar::new(args.quiet || r.json);
            let (report, _frame) = shading::pipeline::run(&job, &bar)?;
            if r.json {
                println!("{}", serde_json::to_string_pretty(&summary::json(&report))?);
            } else if !args.quiet {
                summary::print(&report);
            }
            Ok(ExitCode::SUCCESS)
        }
    }
}
