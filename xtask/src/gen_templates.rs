//! `cargo xtask gen-templates`: writes one template file per (ns, kI).

use std::path::{Path, PathBuf};

use anyhow::Context;
use templates_gen::{Params, Template, DEFAULT_KI, DEFAULT_NS, DEFAULT_TEMPLATES_DIR};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Subgrid divisions per light-mesh cell edge, comma-separated.
    #[arg(long, value_delimiter = ',', default_values_t = DEFAULT_NS)]
    ns: Vec<u32>,
    /// Interpolation-sphere radius factors kI, comma-separated.
    #[arg(long, value_delimiter = ',', default_values_t = DEFAULT_KI)]
    ki: Vec<f32>,
    /// Output directory [default: `templates` in the workspace root].
    #[arg(long)]
    out: Option<PathBuf>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let out = args
        .out
        .unwrap_or_else(|| workspace_root().join(DEFAULT_TEMPLATES_DIR));
    // Validate every pair before writing anything.
    let mut all = Vec::new();
    for &ns in &args.ns {
        for &ki in &args.ki {
            let params = Params::new(ns, ki).with_context(|| format!("ns={ns} kI={ki}"))?;
            // `--ns 4,4` names one file twice: write it once.
            if !all.contains(&params) {
                all.push(params);
            }
        }
    }
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    println!(
        "| file | bytes | subgrid points | offsets | set size min / mean / max | boundary mean |"
    );
    println!("|---|---|---|---|---|---|");
    let mut total = 0u64;
    for &params in &all {
        total += write_one(&out, params)?;
    }
    println!(
        "wrote {} files, {total} bytes in total, to {}",
        all.len(),
        out.display()
    );
    Ok(())
}

/// Writes one file, prints its table row and returns its size.
fn write_one(out: &Path, params: Params) -> anyhow::Result<u64> {
    let t = Template::generate(params);
    let path = out.join(Template::file_name(params));
    t.write_to(&path)?;
    let size = std::fs::metadata(&path)
        .with_context(|| format!("reading size of {}", path.display()))?
        .len();
    let ns = params.ns();
    let sets: Vec<_> = (0..ns)
        .flat_map(|c| (0..ns).flat_map(move |b| (0..ns).map(move |a| (a, b, c))))
        .filter_map(|(a, b, c)| t.set_for(a, b, c))
        .collect();
    let n = sets.len().max(1) as f64;
    let min = sets.iter().map(|s| s.len()).min().unwrap_or(0);
    let boundary: usize = sets.iter().map(|s| s.boundary().len()).sum();
    println!(
        "| `{}` | {size} | {} | {} | {min} / {:.1} / {} | {:.1} |",
        Template::file_name(params),
        sets.len(),
        t.total_offsets(),
        t.total_offsets() as f64 / n,
        t.max_set_len(),
        boundary as f64 / n,
    );
    Ok(size)
}

fn workspace_root() -> PathBuf {
    // xtask lives one level below the workspace root.
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."))
}
