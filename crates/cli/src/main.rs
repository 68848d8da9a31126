//! `lmm-cli`: the command-line front end of lightmesh.
//!
//! Thin by design: it parses arguments into a `shading::pipeline::RenderJob`,
//! runs it, and prints the summary. No rendering logic lives here; this is
//! the only renderer crate that touches clap (`xtask` also parses its own
//! arguments with it), indicatif and tracing-subscriber.

mod args;
mod compare;
mod info;
mod progress;
mod summary;

use std::io::Write;
use std::process::ExitCode;

use anyhow::Context;
use clap::{CommandFactory, FromArgMatches};

fn main() -> ExitCode {
    let matches = args::Cli::command().get_matches();
    let args = args::Cli::from_arg_matches(&matches).unwrap_or_else(|e| e.exit());
    let guard = match init_logging(&args) {
        Ok(g) => g,
        Err(e) => {
            eprintln!("error: {}", error_chain(&e));
            return ExitCode::from(1);
        }
    };
    if let (args::Command::Render(r), Some(m)) =
        (&args.command, matches.subcommand_matches("render"))
    {
        let given = |id: &str| m.value_source(id) == Some(clap::parser::ValueSource::CommandLine);
        for w in r.unused_options(given) {
            tracing::warn!("{w}");
        }
    }
    let code = match run(args) {
        Ok(code) => code,
        // A reader that stops early (`lmm-cli info --json | head`) is not
        // an error of ours: whatever it read was written whole.
        Err(e) if is_broken_pipe(&e) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", error_chain(&e));
            ExitCode::from(1)
        }
    };
    drop(guard);
    code
}

fn is_broken_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<std::io::Error>()
            .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
    })
}

/// The error and its causes, each cause shown only when the message before
/// it does not already include it (library errors often embed their
/// source's text next to the file name).
fn error_chain(e: &anyhow::Error) -> String {
    let mut out = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if out.contains(&text) {
            continue;
        }
        if !out.is_empty() {
            out.push_str(": ");
        }
        out.push_str(&text);
    }
    out
}

/// Keeps a trace file's writer alive until the process ends; dropping it
/// flushes the file.
type TraceGuard = Option<Box<dyn std::any::Any>>;

/// Log lines to stderr at the `-v`/`-q` level (or `RUST_LOG`), and, with
/// `--trace FILE`, every span to a folded-stack file (or a Chrome trace when
/// FILE ends in `.json`) whatever the log level.
fn init_logging(args: &args::Cli) -> anyhow::Result<TraceGuard> {
    use tracing_subscriber::prelude::*;
    use tracing_subscriber::EnvFilter;
    let default = match (args.quiet, args.verbose) {
        (true, _) => "error",
        (false, 0) => "warn",
        (false, 1) => "info",
        (false, 2) => "debug",
        _ => "trace",
    };
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new(default));
    // Colours only on a terminal: a log file or a pipe gets plain text.
    let fmt = tracing_subscriber::fmt::layer()
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_target(false)
        .with_filter(filter);
    let registry = tracing_subscriber::registry().with(fmt);
    let Some(path) = args.trace_file() else {
        registry.init();
        return Ok(None);
    };
    if path.extension().is_some_and(|e| e == "json") {
        // tracing-chrome opens its file on its own thread and panics when
        // it cannot: open it here, so that the error names the file.
        let file = std::fs::File::create(path).map_err(|e| cannot_write_trace(path, e))?;
        let (layer, guard) = tracing_chrome::ChromeLayerBuilder::new()
            .writer(file)
            .include_args(true)
            .build();
        registry.with(layer).init();
        return Ok(Some(Box::new(guard)));
    }
    let (layer, guard) =
        tracing_flame::FlameLayer::with_file(path).map_err(|e| cannot_write_trace(path, e))?;
    // Frames named module::span only: file and line would triple their
    // length and say nothing the span name does not.
    registry
        .with(layer.with_threads_collapsed(true).with_file_and_line(false))
        .init();
    Ok(Some(Box::new(guard)))
}

fn cannot_write_trace(path: &std::path::Path, e: impl std::fmt::Display) -> anyhow::Error {
    anyhow::anyhow!("{}: cannot write the trace: {e}", path.display())
}

fn run(args: args::Cli) -> anyhow::Result<ExitCode> {
    // Everything for stdout is gathered first, so that a failure to write
    // it (a full disk, a closed pipe) is one error that says where.
    let mut out = Vec::new();
    match args.command {
        args::Command::Render(r) => {
            if let Some(n) = r.threads {
                rayon::ThreadPoolBuilder::new()
                    .num_threads(n)
                    .build_global()?;
            }
            let job = r.to_job();
            let bar = progress::Bar::new(args.quiet || r.json);
            let (report, _frame) = shading::pipeline::run(&job, &bar)?;
            if r.json {
                writeln!(
                    out,
                    "{}",
                    serde_json::to_string_pretty(&summary::json(&report))?
                )?;
            } else if !args.quiet {
                summary::print(&mut out, &report)?;
            }
        }
        args::Command::Info(i) => info::run(&i, &mut out)?,
        args::Command::Compare(c) => compare::run(&c, &mut out)?,
        args::Command::Assemble(a) => {
            shading::output::assemble(&a.parts, &a.out)?;
            if !args.quiet {
                writeln!(
                    out,
                    "wrote {} from {} parts",
                    a.out.display(),
                    a.parts.len()
                )?;
            }
        }
    }
    let mut stdout = std::io::stdout().lock();
    stdout
        .write_all(&out)
        .and_then(|()| stdout.flush())
        .context("writing to standard output")?;
    Ok(ExitCode::SUCCESS)
}
