//! `cargo xtask accuracy`: the time-versus-error study of every LMM
//! approximation (the mesh step, templates at each ns, boundary-first, `ct`
//! against `ot`, no local visibility) and of Monte Carlo area lights, each
//! against its own reference: LMM's continuous limit at the same CC and kI,
//! and a converged Monte Carlo render. Writes `runs.csv`, `runs.json`, SVG
//! plots, PNG images and heat maps into the output directory, and the
//! report `docs/accuracy.md` generated from the data.

mod data;
mod doc;
mod measure;
mod plot;
mod study;
#[cfg(test)]
mod tests;

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use lightmesh_core::Lattice;
use shading::output::{write_frame, write_srgb8, Aov};
use shading::pipeline::{prepare, Method, RenderJob};
use shading::render::Frame;

use data::Row;
use measure::{errors, measure, measure_all, visibility_heatmap, Measured, RefRender};
use study::{config_id, default_params, specs, Kind, Reference, Spec, Study};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Scene files. The generated ones need `cargo xtask gen-scenes` first.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "scenes/paper/gazebo.toml,scenes/generated/childpark_2l.toml"
    )]
    pub scenes: Vec<PathBuf>,
    /// Tiny images and a handful of configurations, one run each.
    #[arg(long)]
    pub quick: bool,
    /// Output directory [default: docs/accuracy, or target/accuracy-quick
    /// with --quick].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The report [default: docs/accuracy.md, or OUT/accuracy.md with
    /// --quick or --out].
    #[arg(long)]
    pub doc: Option<PathBuf>,
    /// Image width and height [default: 256, or 64 with --quick].
    #[arg(long)]
    pub size: Option<u32>,
    /// Where LMM's template files are read from (missing ones are generated).
    #[arg(long, default_value = "templates")]
    pub templates_dir: PathBuf,
}

/// Everything measured on one scene.
#[derive(Debug)]
pub struct SceneResult {
    pub path: PathBuf,
    /// File stem, for file names and headings.
    pub name: String,
    pub rows: Vec<Row>,
    pub references: Vec<RefSummary>,
    pub convergence: Vec<Convergence>,
    pub calibration: Calibration,
    /// Penumbra visibility RMSE of the MC reference against the default
    /// `lmm-limit`: how far apart the two soft-shadow models are.
    pub model_gap: f64,
    pub images: Images,
}

/// A reference render's cost.
#[derive(Clone, Debug)]
pub struct RefSummary {
    pub id: String,
    pub time_s: f64,
    pub shadow_rays: u64,
    pub short_rays: u64,
    pub penumbra_pixels: usize,
}

/// Error between a reference render at N samples and at 4N.
#[derive(Clone, Debug)]
pub struct Convergence {
    pub coarse: String,
    pub fine: String,
    pub vis_pen_rmse: f64,
    pub vis_whole_rmse: f64,
    pub vis_pen_max: f64,
    /// Which of the two the study judges runs against.
    pub reference_is_coarse: bool,
    /// err(N) / err(4N) assumed for this kind of reference.
    pub rho: f64,
}

impl Convergence {
    /// The reference's own penumbra error, from the N-against-4N figure
    /// D = sqrt(err(N)^2 + err(4N)^2) (independent samples) and rho.
    pub fn reference_error(&self) -> f64 {
        let rho2 = self.rho * self.rho;
        if self.reference_is_coarse {
            self.vis_pen_rmse / (1.0 + 1.0 / rho2).sqrt()
        } else {
            self.vis_pen_rmse / (1.0 + rho2).sqrt()
        }
    }
}

/// err(N) / err(4N) of stratified sampling of an indicator (N^(-2/3) for
/// `lmm-limit`'s 3D ball, N^(-3/4) for `mc-area`'s 2D cone; measured in
/// `docs/references.md`).
pub fn limit_rho() -> f64 {
    4f64.powf(2.0 / 3.0)
}

/// See [`limit_rho`].
pub fn mc_rho() -> f64 {
    4f64.powf(0.75)
}

/// How the Monte Carlo light radius R was chosen.
#[derive(Clone, Debug)]
pub struct Calibration {
    /// LMM's interpolation radius r at the default CC and kI.
    pub r: f32,
    /// (R, penumbra visibility RMSE against the default `lmm-limit`).
    pub trials: Vec<(f32, f64)>,
    pub radius: f32,
}

/// Image files written for the report, relative to the output directory.
#[derive(Clone, Debug, Default)]
pub struct Images {
    /// Visibility buffers of the same view, side by side: (caption, file).
    pub shapes: Vec<(String, String)>,
    pub worst: Vec<WorstCase>,
    pub heat_scale: f32,
}

#[derive(Clone, Debug)]
pub struct WorstCase {
    pub label: String,
    pub config: String,
    pub vis_pen_rmse: f64,
    pub visibility: String,
    pub reference: String,
    pub heatmap: String,
}

/// Visibility error that the heat maps show as their top colour.
const HEAT_SCALE: f32 = 0.25;

pub fn run(args: Args) -> anyhow::Result<()> {
    let mut study = if args.quick {
        Study::quick()
    } else {
        Study::full()
    };
    if let Some(size) = args.size {
        anyhow::ensure!(
            (16..=4096).contains(&size),
            "--size must be in 16..=4096 (got {size})"
        );
        study.size = size;
    }
    let out = args.out.clone().unwrap_or_else(|| {
        PathBuf::from(if args.quick {
            "target/accuracy-quick"
        } else {
            "docs/accuracy"
        })
    });
    let doc_path = args.doc.clone().unwrap_or_else(|| {
        if args.quick || args.out.is_some() {
            out.join("accuracy.md")
        } else {
            PathBuf::from("docs/accuracy.md")
        }
    });
    for scene in &args.scenes {
        check_scene(scene)?;
    }
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let started = Instant::now();
    let load_start = doc::load_average();
    let mut results = Vec::new();
    for scene in &args.scenes {
        results.push(study_scene(&study, scene, &args, &out)?);
    }
    let rows: Vec<Row> = results.iter().flat_map(|s| s.rows.clone()).collect();
    data::write_runs(&out, &rows)?;
    let plots = plot::write_plots(&out, &results)?;
    let info = doc::RunInfo {
        command: command_line(&args),
        threads: std::thread::available_parallelism().map_or(1, |n| n.get()),
        elapsed_s: started.elapsed().as_secs_f64(),
        date: doc::utc_date(std::time::SystemTime::now()),
        load_start,
        load_end: doc::load_average(),
    };
    doc::write(&doc_path, &out, &study, &results, &plots, &info)?;
    eprintln!(
        "accuracy: {} runs in {:.0} s; wrote {} and {}",
        rows.len(),
        info.elapsed_s,
        out.display(),
        doc_path.display()
    );
    Ok(())
}

fn check_scene(scene: &Path) -> anyhow::Result<()> {
    if scene.exists() {
        return Ok(());
    }
    let generated = scene.components().any(|c| c.as_os_str() == "generated");
    if generated {
        anyhow::bail!(
            "{} not found: generated scenes are not committed; run `cargo xtask gen-scenes` first",
            scene.display()
        );
    }
    anyhow::bail!("{} not found", scene.display())
}

fn command_line(args: &Args) -> String {
    let mut s = String::from("cargo xtask accuracy");
    if args.quick {
        s.push_str(" --quick");
    }
    let default_scenes = [
        PathBuf::from("scenes/paper/gazebo.toml"),
        PathBuf::from("scenes/generated/childpark_2l.toml"),
    ];
    if args.scenes != default_scenes {
        let names: Vec<String> = args
            .scenes
            .iter()
            .map(|p| p.display().to_string())
            .collect();
        s.push_str(&format!(" --scenes {}", names.join(",")));
    }
    if let Some(size) = args.size {
        s.push_str(&format!(" --size {size}"));
    }
    if let Some(out) = &args.out {
        s.push_str(&format!(" --out {}", out.display()));
    }
    if let Some(doc) = &args.doc {
        s.push_str(&format!(" --doc {}", doc.display()));
    }
    if args.templates_dir != Path::new("templates") {
        s.push_str(&format!(
            " --templates-dir {}",
            args.templates_dir.display()
        ));
    }
    s
}

/// The `shading::pipeline` method of a reference.
fn reference_method(r: &Reference) -> Method {
    match *r {
        Reference::Limit { cc, ki, samples } => Method::LmmLimit { cc, ki, samples },
        Reference::Mc { radius, samples } => Method::McArea { radius, samples },
    }
}

/// Reference renders of one scene, each made once.
struct Refs {
    /// The scene's job, keeping each light's visibility for the per-light
    /// penumbra mask (only references need it; the timed runs do not pay
    /// for it).
    job: RenderJob,
    cache: HashMap<String, RefRender>,
    order: Vec<String>,
}

impl Refs {
    fn new(job: &RenderJob) -> Self {
        Refs {
            job: RenderJob {
                light_visibility: true,
                ..job.clone()
            },
            cache: HashMap::new(),
            order: Vec::new(),
        }
    }

    fn get(&mut self, r: Reference) -> anyhow::Result<&RefRender> {
        let id = r.id();
        if !self.cache.contains_key(&id) {
            let t = Instant::now();
            let m = measure(&self.job, reference_method(&r), 1)?;
            eprintln!("  reference {id}: {:.1} s", t.elapsed().as_secs_f64());
            self.cache
                .insert(id.clone(), RefRender::new(id.clone(), m)?);
            self.order.push(id.clone());
        }
        Ok(&self.cache[&id])
    }

    fn summaries(&self) -> Vec<RefSummary> {
        self.order
            .iter()
            .map(|id| {
                let r = &self.cache[id];
                let v = r.measured.counters.visibility;
                RefSummary {
                    id: id.clone(),
                    time_s: r.measured.time_s(),
                    shadow_rays: v.shadow_rays,
                    short_rays: v.short_rays,
                    penumbra_pixels: r.penumbra_pixels(),
                }
            })
            .collect()
    }
}

fn study_scene(study: &Study, path: &Path, args: &Args, out: &Path) -> anyhow::Result<SceneResult> {
    let name = path
        .file_stem()
        .map_or_else(|| "scene".into(), |s| s.to_string_lossy().into_owned());
    eprintln!("accuracy: {} at {s}x{s}", path.display(), s = study.size);
    let job = scene_job(study, path, &args.templates_dir);
    let bounds = prepare(&job)
        .with_context(|| format!("{}", path.display()))?
        .scene
        .bounds();
    let radius_of =
        |cc: u32, ki: f32| -> anyhow::Result<f32> { Ok(Lattice::new(bounds, cc, ki)?.r()) };
    let d = default_params();
    let limit = |cc, ki| Reference::Limit {
        cc,
        ki,
        samples: study.limit_samples,
    };
    let mut refs = Refs::new(&job);
    let mut convergence = Vec::new();
    let default_ref = limit(d.cc, d.ki);
    convergence.push(converge(
        &mut refs,
        default_ref,
        Reference::Limit {
            cc: d.cc,
            ki: d.ki,
            samples: study.limit_samples * 4,
        },
    )?);
    let calibration = calibrate(study, &job, &mut refs, default_ref, radius_of(d.cc, d.ki)?)?;
    let mc_ref = Reference::Mc {
        radius: calibration.radius,
        samples: study.mc_ref_samples,
    };
    convergence.push(converge(
        &mut refs,
        Reference::Mc {
            radius: calibration.radius,
            samples: study.mc_ref_samples / 4,
        },
        mc_ref,
    )?);
    let mc_frame = refs.get(mc_ref)?.frame().clone();
    let model_gap = errors(&mc_frame, refs.get(default_ref)?)?.vis_penumbra_rmse();
    let all = specs(study);
    let mut unique: Vec<(String, Method)> = Vec::new();
    for spec in &all {
        let id = config_id(&spec.kind);
        if !unique.iter().any(|(u, _)| *u == id) {
            unique.push((id, method_of(&spec.kind, calibration.radius)));
        }
    }
    let t = Instant::now();
    let measured: HashMap<String, Measured> = measure_all(&job, &unique, study.runs)?;
    eprintln!(
        "  {} configurations x {} interleaved passes: {:.1} s",
        unique.len(),
        study.runs,
        t.elapsed().as_secs_f64()
    );
    let mut rows = Vec::new();
    for spec in all {
        let id = config_id(&spec.kind);
        let m = measured[&id].clone();
        let (reference, radius) = match spec.kind {
            // Same r, same limit: the fixed-radius sweep shares the default's.
            Kind::Lmm(p) if spec.sweep == study::FIXED_R => {
                (default_ref, Some(radius_of(p.cc, p.ki)?))
            }
            Kind::Lmm(p) => (limit(p.cc, p.ki), Some(radius_of(p.cc, p.ki)?)),
            Kind::Mc { .. } => (mc_ref, Some(calibration.radius)),
            Kind::Rt => (default_ref, None),
        };
        rows.push(judge(
            &name,
            &spec,
            radius,
            m,
            &mut refs,
            reference,
            mc_ref,
            default_ref,
        )?);
    }
    let images = write_images(out, &name, &rows, &refs, default_ref, mc_ref)?;
    Ok(SceneResult {
        path: path.to_path_buf(),
        name,
        rows,
        references: refs.summaries(),
        convergence,
        calibration,
        model_gap,
        images,
    })
}

/// The job every render of a scene starts from.
fn scene_job(study: &Study, path: &Path, templates_dir: &Path) -> RenderJob {
    let mut job = RenderJob::new(path);
    job.width = Some(study.size);
    job.height = Some(study.size);
    // Not the scene file's: at more than one sample a pixel on a
    // silhouette averages lit and shadowed samples, and its intermediate
    // visibility would count as penumbra.
    job.spp = Some(study.spp);
    job.templates_dir = templates_dir.to_path_buf();
    job
}

fn method_of(kind: &Kind, mc_radius: f32) -> Method {
    match *kind {
        Kind::Rt => Method::Rt,
        Kind::Lmm(p) => Method::Lmm(p),
        Kind::Mc { samples } => Method::McArea {
            radius: mc_radius,
            samples,
        },
    }
}

/// A row: the run against its reference, and MC and RT also against the
/// other model's reference.
#[allow(clippy::too_many_arguments)]
fn judge(
    scene: &str,
    spec: &Spec,
    radius: Option<f32>,
    m: Measured,
    refs: &mut Refs,
    reference: Reference,
    mc_ref: Reference,
    default_ref: Reference,
) -> anyhow::Result<Row> {
    let rf = refs.get(reference)?;
    let e = errors(&m.frame, rf)?;
    let (ref_id, pixels) = (rf.id.clone(), rf.penumbra_pixels());
    let alt_refs = match spec.kind {
        Kind::Mc { .. } => vec![default_ref],
        Kind::Rt => vec![mc_ref],
        Kind::Lmm(_) => vec![],
    };
    let mut alt = Vec::new();
    for a in alt_refs {
        let rf = refs.get(a)?;
        alt.push((rf.id.clone(), errors(&m.frame, rf)?.vis_penumbra_rmse()));
    }
    let mut row = Row::new(scene, spec, radius, m, ref_id, pixels, e);
    row.alt = alt;
    Ok(row)
}

/// Error of the `coarse` reference against the `fine` one (4x the
/// samples). `lmm-limit` runs are judged against the coarse render (the
/// fine one exists only for this), `mc-area` runs against the fine one.
fn converge(refs: &mut Refs, coarse: Reference, fine: Reference) -> anyhow::Result<Convergence> {
    let coarse_frame = refs.get(coarse)?.frame().clone();
    let f = refs.get(fine)?;
    let e = errors(&coarse_frame, f)?;
    let (reference_is_coarse, rho) = match coarse {
        Reference::Limit { .. } => (true, limit_rho()),
        Reference::Mc { .. } => (false, mc_rho()),
    };
    Ok(Convergence {
        coarse: coarse.id(),
        fine: fine.id(),
        vis_pen_rmse: e.vis_penumbra_rmse(),
        vis_whole_rmse: e.vis_whole.rmse,
        vis_pen_max: e.vis_penumbra.map_or(f64::NAN, |m| m.max_abs),
        reference_is_coarse,
        rho,
    })
}

/// Picks the light radius R whose Monte Carlo penumbrae best match LMM's
/// limit at the default CC and kI: the penumbra visibility RMSE is computed
/// for R = f * r over the study's factors, and the minimum is refined by a
/// parabola through it and its two neighbours in log R.
fn calibrate(
    study: &Study,
    job: &RenderJob,
    refs: &mut Refs,
    target: Reference,
    r: f32,
) -> anyhow::Result<Calibration> {
    let mut trials = Vec::new();
    for &f in &study.calib_factors {
        let radius = f * r;
        let m = measure(
            job,
            Method::McArea {
                radius,
                samples: study.calib_samples,
            },
            1,
        )?;
        let e = errors(&m.frame, refs.get(target)?)?.vis_penumbra_rmse();
        trials.push((radius, e));
    }
    let radius = refine_minimum(&trials).unwrap_or(r);
    eprintln!("  calibrated R = {radius:.4} (r = {r:.4})");
    Ok(Calibration { r, trials, radius })
}

/// The minimum of sampled (x, y) pairs, refined by a parabola in ln x
/// through the best sample and its neighbours; the best sample itself when
/// it lies at an end or the parabola does not open upwards.
fn refine_minimum(trials: &[(f32, f64)]) -> Option<f32> {
    let best = (0..trials.len()).min_by(|&a, &b| trials[a].1.total_cmp(&trials[b].1))?;
    let (xb, _) = trials[best];
    if best == 0 || best + 1 == trials.len() {
        return Some(xb);
    }
    let p = |i: usize| (f64::from(trials[i].0).ln(), trials[i].1);
    let ((x0, y0), (x1, y1), (x2, y2)) = (p(best - 1), p(best), p(best + 1));
    let denom = (x0 - x1) * (x0 - x2) * (x1 - x2);
    let a = (x2 * (y1 - y0) + x1 * (y0 - y2) + x0 * (y2 - y1)) / denom;
    let b = (x2 * x2 * (y0 - y1) + x1 * x1 * (y2 - y0) + x0 * x0 * (y1 - y2)) / denom;
    if a.is_nan() || a <= 0.0 {
        return Some(xb);
    }
    let x = (-b / (2.0 * a)).clamp(x0, x2);
    Some(x.exp() as f32)
}

/// Writes the visibility buffers compared side by side and the heat maps
/// of the worst LMM configurations (and the default).
fn write_images(
    out: &Path,
    scene: &str,
    rows: &[Row],
    refs: &Refs,
    default_ref: Reference,
    mc_ref: Reference,
) -> anyhow::Result<Images> {
    let mut images = Images {
        heat_scale: HEAT_SCALE,
        ..Images::default()
    };
    let vis_png = |file: String, frame: &Frame| -> anyhow::Result<String> {
        write_frame(frame, Aov::Visibility, &out.join(&file))
            .with_context(|| format!("{}", out.join(&file).display()))?;
        Ok(file)
    };
    let default_id = config_id(&Kind::Lmm(default_params()));
    let find = |id: &str| rows.iter().find(|r| r.config == id);
    let lref = &refs.cache[&default_ref.id()];
    let mref = &refs.cache[&mc_ref.id()];
    if let Some(row) = find(&default_id) {
        let f = vis_png(format!("{scene}-lmm-default-vis.png"), &row.measured.frame)?;
        images.shapes.push((format!("LMM, {}", row.label), f));
    }
    let f = vis_png(format!("{scene}-lmm-limit-vis.png"), lref.frame())?;
    images.shapes.push(("lmm-limit reference".into(), f));
    let f = vis_png(format!("{scene}-mc-ref-vis.png"), mref.frame())?;
    images.shapes.push(("MC reference".into(), f));
    if let Some(row) = matched_mc(rows, &default_id) {
        let f = vis_png(
            format!("{scene}-{}-vis.png", row.config),
            &row.measured.frame,
        )?;
        images.shapes.push((row.label.clone(), f));
    }
    if let Some(row) = find("rt") {
        let f = vis_png(format!("{scene}-rt-vis.png"), &row.measured.frame)?;
        images.shapes.push(("RT".into(), f));
    }
    let mut lmm: Vec<&Row> = rows
        .iter()
        .filter(|r| {
            matches!(r.kind, Kind::Lmm(_)) && r.config != default_id && !r.vis_pen_rmse().is_nan()
        })
        .collect();
    lmm.sort_by(|a, b| b.vis_pen_rmse().total_cmp(&a.vis_pen_rmse()));
    lmm.dedup_by(|a, b| a.config == b.config);
    let mut chosen: Vec<&Row> = find(&default_id).into_iter().collect();
    chosen.extend(lmm.into_iter().take(3));
    for row in chosen {
        let rf = &refs.cache[&row.reference];
        let heat = visibility_heatmap(&row.measured.frame, rf.frame(), HEAT_SCALE)?;
        let heat_file = format!("{scene}-{}-heat.png", row.config);
        let heat_path = out.join(&heat_file);
        write_srgb8(
            &heat,
            row.measured.frame.width,
            row.measured.frame.height,
            &heat_path,
        )
        .with_context(|| format!("{}", heat_path.display()))?;
        let visibility = vis_png(
            format!("{scene}-{}-vis.png", row.config),
            &row.measured.frame,
        )?;
        let reference = vis_png(format!("{scene}-{}-vis.png", row.reference), rf.frame())?;
        images.worst.push(WorstCase {
            label: row.label.clone(),
            config: row.config.clone(),
            vis_pen_rmse: row.vis_pen_rmse(),
            visibility,
            reference,
            heatmap: heat_file,
        });
    }
    Ok(images)
}

/// The MC run whose noise is nearest to LMM's error at the default, from
/// above or below (the side-by-side image at matched noise).
fn matched_mc<'r>(rows: &'r [Row], default_id: &str) -> Option<&'r Row> {
    let target = rows.iter().find(|r| r.config == default_id)?.vis_pen_rmse();
    rows.iter()
        .filter(|r| matches!(r.kind, Kind::Mc { .. }))
        .min_by(|a, b| {
            let d = |r: &Row| (r.vis_pen_rmse().max(1e-12) / target.max(1e-12)).ln().abs();
            d(a).total_cmp(&d(b))
        })
}
