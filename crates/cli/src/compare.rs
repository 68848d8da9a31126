//! `lmm-cli compare`: error metrics of an image against a reference, over
//! the whole image and inside the reference's penumbrae (docs/metrics.md).

use std::io::Write;
use std::path::Path;

use anyhow::Context;
use serde_json::json;
use shading::metrics::{self, Metrics, Plane};
use shading::output::{self, Image, ImageFormat};

use crate::args::CompareArgs;

/// The penumbra region and the metrics inside it.
struct Penumbra {
    pixels: usize,
    fraction: f64,
    metrics: Option<Metrics>,
}

pub fn run(args: &CompareArgs, out: &mut impl Write) -> anyhow::Result<()> {
    let (lo, hi) = (args.penumbra_lo, args.penumbra_hi);
    // Bounds outside [0, 1] are allowed: the region is open, so a bound
    // below 0 or above 1 is how the umbra or the lit pixels are taken in.
    anyhow::ensure!(
        lo.is_finite() && hi.is_finite() && lo < hi,
        "--penumbra-lo {lo} must be below --penumbra-hi {hi}, both finite"
    );
    // Before the work: a heat map that could not be written is found now.
    if let Some(path) = &args.heatmap {
        output::check_destination(path)?;
    }
    let image = output::read_image(&args.image)?;
    let reference = output::read_image(&args.reference)?;
    same_size(&image, &args.image, &reference, &args.reference)?;
    if let Some(w) = format_mismatch(&args.image, &args.reference) {
        tracing::warn!("{w}");
    }
    let (w, h) = (image.width as usize, image.height as usize);
    let a = metrics::rgb_values(&image.pixels);
    let b = metrics::rgb_values(&reference.pixels);
    let (pa, pb) = (Plane::rgb(w, h, &a)?, Plane::rgb(w, h, &b)?);
    // The metrics say "the image" or "the reference"; this names the files.
    let files = || {
        format!(
            "comparing {} (the image) with {} (the reference)",
            args.image.display(),
            args.reference.display()
        )
    };
    let whole = metrics::compare(&pa, &pb).with_context(files)?;
    let penumbra = match &args.reference_visibility {
        Some(path) => {
            let vis = output::read_image(path)?;
            same_size(&vis, path, &reference, &args.reference)?;
            let mask = if args.per_light {
                let v = metrics::rgb_values(&vis.pixels);
                metrics::penumbra_mask_per_light(&v, vis.pixels.len(), lo, hi)?
            } else {
                // Reading one channel of a colour image would make up a
                // region without a word.
                if let Some(k) = vis.pixels.iter().position(|p| p.x != p.y || p.x != p.z) {
                    anyhow::bail!(
                        "{}: not a grey visibility buffer: its channels differ at pixel \
                         ({}, {}); for `render --aov light-visibility` add --per-light",
                        path.display(),
                        k as u32 % vis.width,
                        k as u32 / vis.width
                    );
                }
                let v: Vec<f32> = vis.pixels.iter().map(|p| p.x).collect();
                metrics::penumbra_mask(&v, lo, hi)
            };
            let pixels = mask.iter().filter(|&&m| m).count();
            Some(Penumbra {
                pixels,
                fraction: pixels as f64 / mask.len() as f64,
                metrics: metrics::compare_masked(&pa, &pb, &mask).with_context(files)?,
            })
        }
        None => None,
    };
    // The top colour is the largest error, so the whole range is visible;
    // identical images get scale 1 (all black).
    let scale = if whole.max_abs > 0.0 {
        whole.max_abs as f32
    } else {
        1.0
    };
    if let Some(path) = &args.heatmap {
        let map = metrics::error_heatmap(&pa, &pb, scale)?;
        output::write_srgb8(&map, image.width, image.height, path)
            .with_context(|| format!("writing the heat map {}", path.display()))?;
    }
    if args.json {
        print_json(out, args, &image, &whole, penumbra.as_ref(), scale)
    } else {
        print_table(out, args, &image, &whole, penumbra.as_ref(), scale)?;
        Ok(())
    }
}

/// A warning when one file is PNG and the other EXR: the two hold
/// different things, so their difference is partly the format's.
fn format_mismatch(image: &Path, reference: &Path) -> Option<String> {
    let (a, b) = (
        ImageFormat::of(image).ok()?,
        ImageFormat::of(reference).ok()?,
    );
    if a == b {
        return None;
    }
    let name = |f| match f {
        ImageFormat::Png => "PNG",
        ImageFormat::Exr => "EXR",
    };
    Some(format!(
        "{} is {} but {} is {}: a PNG holds sRGB clamped to [0, 1] and rounded to \
         8 or 16 bits, an EXR the linear values as rendered (above 1 too), so the \
         numbers include the PNG's clamping and rounding; compare two EXRs",
        image.display(),
        name(a),
        reference.display(),
        name(b)
    ))
}

fn same_size(a: &Image, a_path: &Path, b: &Image, b_path: &Path) -> anyhow::Result<()> {
    anyhow::ensure!(
        (a.width, a.height) == (b.width, b.height),
        "size mismatch: {} is {}x{} but {} is {}x{}",
        a_path.display(),
        a.width,
        a.height,
        b_path.display(),
        b.width,
        b.height
    );
    Ok(())
}

fn print_json(
    out: &mut dyn Write,
    args: &CompareArgs,
    image: &Image,
    whole: &Metrics,
    penumbra: Option<&Penumbra>,
    scale: f32,
) -> anyhow::Result<()> {
    let penumbra = match (penumbra, &args.reference_visibility) {
        (Some(p), Some(path)) => json!({
            "visibility": path,
            "per_light": args.per_light,
            "lo": args.penumbra_lo,
            "hi": args.penumbra_hi,
            "pixels": p.pixels,
            "fraction": p.fraction,
            "metrics": p.metrics,
        }),
        _ => serde_json::Value::Null,
    };
    let heatmap = match &args.heatmap {
        Some(path) => json!({"path": path, "scale": scale, "colormap": "inferno"}),
        None => serde_json::Value::Null,
    };
    let v = json!({
        "image": args.image,
        "reference": args.reference,
        "width": image.width,
        "height": image.height,
        "psnr_peak": metrics::PSNR_PEAK,
        "whole": whole,
        "penumbra": penumbra,
        "heatmap": heatmap,
    });
    writeln!(out, "{}", serde_json::to_string_pretty(&v)?)?;
    Ok(())
}

fn print_table(
    out: &mut dyn Write,
    args: &CompareArgs,
    image: &Image,
    whole: &Metrics,
    penumbra: Option<&Penumbra>,
    scale: f32,
) -> std::io::Result<()> {
    writeln!(out, "image      {}", args.image.display())?;
    writeln!(
        out,
        "reference  {} ({}x{})",
        args.reference.display(),
        image.width,
        image.height
    )?;
    let mut columns: Vec<(&str, Option<&Metrics>)> = vec![("whole", Some(whole))];
    if let (Some(p), Some(path)) = (penumbra, &args.reference_visibility) {
        writeln!(
            out,
            "penumbra   {:.2}% of pixels ({} of {}): {} < visibility{} < {} in {}",
            100.0 * p.fraction,
            p.pixels,
            whole.pixels,
            args.penumbra_lo,
            if args.per_light { " of some light" } else { "" },
            args.penumbra_hi,
            path.display()
        )?;
        columns.push(("penumbra", p.metrics.as_ref()));
    }
    let titles: Vec<String> = columns.iter().map(|(t, _)| format!("{t:>10}")).collect();
    writeln!(out, "{:<10} {}", "", titles.join(" "))?;
    let mut row = |name: &str, f: &dyn Fn(&Metrics) -> String| {
        let cells: Vec<String> = columns
            .iter()
            .map(|(_, m)| format!("{:>10}", m.map_or("-".into(), f)))
            .collect();
        writeln!(out, "{name:<10} {}", cells.join(" "))
    };
    row("RMSE", &|m| format!("{:.6}", m.rmse))?;
    row("PSNR dB", &|m| format_psnr(m.psnr_db))?;
    row("max", &|m| format!("{:.6}", m.max_abs))?;
    row("p99", &|m| format!("{:.6}", m.p99_abs))?;
    row("mean", &|m| format!("{:.6}", m.mean_abs))?;
    row("SSIM", &|m| {
        m.ssim.map_or("-".into(), |s| format!("{s:.4}"))
    })?;
    if let Some(path) = &args.heatmap {
        if whole.max_abs > 0.0 {
            writeln!(
                out,
                "heat map   {}: inferno, black = 0 to pale yellow = {scale:.6} (the largest error)",
                path.display()
            )?;
        } else {
            writeln!(
                out,
                "heat map   {}: all black (the images are identical)",
                path.display()
            )?;
        }
    }
    Ok(())
}

fn format_psnr(db: f64) -> String {
    if db.is_infinite() {
        "inf".into()
    } else {
        format!("{db:.2}")
    }
}
