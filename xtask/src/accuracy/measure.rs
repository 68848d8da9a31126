//! Renders in-process, times them, and measures their error against a
//! reference: the visibility buffer and the linear image, whole image and
//! penumbra.

use std::collections::HashMap;
use std::time::{Duration, Instant};

use anyhow::Context;
use lightmesh_core::LightMeshStats;
use shading::metrics::{self, compare, compare_masked, penumbra_mask_per_light, Metrics, Plane};
use shading::pipeline::{
    make_visibility, peak_memory_bytes, prepare, render_prepared, Method, NoProgress, Prepared,
    RenderJob,
};
use shading::render::{Frame, RenderCounters};

/// Penumbra bounds on the reference visibility (docs/metrics.md).
pub const PENUMBRA_LO: f32 = 0.02;
pub const PENUMBRA_HI: f32 = 0.98;

/// What one configuration's renders gave.
#[derive(Clone, Debug)]
pub struct Measured {
    pub frame: Frame,
    /// Visibility setup + render of every run, seconds, ascending.
    pub times_s: Vec<f64>,
    pub load_s: f64,
    pub build_s: f64,
    /// Template load (or generation) in `prepare`: one-off file work.
    pub template_s: f64,
    /// Visibility setup (`make_visibility`) of the median run.
    pub vis_setup_s: f64,
    /// Render stage of the median run.
    pub render_s: f64,
    pub counters: RenderCounters,
    pub light_mesh: Option<LightMeshStats>,
    /// Process-wide VmHWM after the runs (monotone over the whole study).
    pub peak_rss_bytes: Option<u64>,
}

impl Measured {
    /// The median of the timed runs.
    pub fn time_s(&self) -> f64 {
        self.times_s[self.times_s.len() / 2]
    }
}

struct RunOnce {
    frame: Frame,
    setup: Duration,
    render: Duration,
    counters: RenderCounters,
    light_mesh: Option<LightMeshStats>,
}

/// Renders `method` `runs` times (each from a fresh preparation and with a
/// fresh light mesh: the mesh and the accelerator's soft-light bins fill
/// lazily during the render, so reusing them would hide their cost) and
/// keeps the median run.
pub fn measure(job: &RenderJob, method: Method, runs: usize) -> anyhow::Result<Measured> {
    let methods = [(String::new(), method)];
    let mut all = measure_all(job, &methods, runs)?;
    all.remove("").context("the measured configuration")
}

/// Measures every (id, method) `runs` times in interleaved passes (each
/// pass renders every configuration once), so a burst of load from other
/// work on the machine slows one run of many configurations rather than
/// every run of one. Each pass prepares the scene afresh (untimed), for the
/// reason given at [`measure`]. Each configuration keeps its median run;
/// the frame and the load and build times are the first pass's (renders
/// are deterministic).
pub fn measure_all(
    job: &RenderJob,
    methods: &[(String, Method)],
    runs: usize,
) -> anyhow::Result<HashMap<String, Measured>> {
    let prepare_for = |method: Method| {
        let mut job = job.clone();
        job.method = method;
        prepare(&job).with_context(|| format!("{}", job.scene.display()))
    };
    let mut prepared = Vec::new();
    let mut done: Vec<Vec<RunOnce>> = methods.iter().map(|_| Vec::new()).collect();
    for pass in 0..runs.max(1) {
        for (k, (_, method)) in methods.iter().enumerate() {
            let p = prepare_for(*method)?;
            let mut run = run_once(&p, *method, job)?;
            if pass == 0 {
                prepared.push(p);
            } else {
                // Keep one frame per configuration, not one per run.
                run.frame.pixels = Vec::new();
                run.frame.visibility = Vec::new();
                run.frame.light_visibility = Vec::new();
            }
            done[k].push(run);
        }
    }
    let mut out = HashMap::new();
    for (k, mut runs) in done.into_iter().enumerate() {
        let frame = std::mem::replace(&mut runs[0].frame, empty_frame());
        runs.sort_by_key(|r| r.setup + r.render);
        let times_s = runs
            .iter()
            .map(|r| (r.setup + r.render).as_secs_f64())
            .collect();
        let median = runs.swap_remove(runs.len() / 2);
        let p = &prepared[k];
        out.insert(
            methods[k].0.clone(),
            Measured {
                frame,
                times_s,
                load_s: p.times.load.as_secs_f64(),
                build_s: p.times.build.as_secs_f64(),
                template_s: p.times.setup.as_secs_f64(),
                vis_setup_s: median.setup.as_secs_f64(),
                render_s: median.render.as_secs_f64(),
                counters: median.counters,
                light_mesh: median.light_mesh,
                peak_rss_bytes: peak_memory_bytes(),
            },
        );
    }
    Ok(out)
}

fn run_once(prepared: &Prepared, method: Method, job: &RenderJob) -> anyhow::Result<RunOnce> {
    let t = Instant::now();
    let vis = make_visibility(method, prepared)
        .with_context(|| format!("{}: {method:?}", job.scene.display()))?;
    let setup = t.elapsed();
    let t = Instant::now();
    let (frame, counters) = render_prepared(prepared, &vis, &NoProgress);
    let render = t.elapsed();
    Ok(RunOnce {
        frame,
        setup,
        render,
        counters,
        light_mesh: vis.light_mesh_stats(),
    })
}

fn empty_frame() -> Frame {
    Frame::full(0, 0, Vec::new(), Vec::new())
}

/// A reference render and its penumbra region.
#[derive(Debug)]
pub struct RefRender {
    pub id: String,
    pub measured: Measured,
    pub mask: Vec<bool>,
}

impl RefRender {
    /// The penumbra is per light: the frame must keep every light's
    /// visibility (`RenderJob::light_visibility`).
    pub fn new(id: String, measured: Measured) -> anyhow::Result<Self> {
        let f = &measured.frame;
        anyhow::ensure!(
            f.lights > 0,
            "reference {id}: rendered without per-light visibility"
        );
        let mask = penumbra_mask_per_light(
            &f.light_visibility,
            f.visibility.len(),
            PENUMBRA_LO,
            PENUMBRA_HI,
        )?;
        Ok(RefRender { id, measured, mask })
    }

    pub fn frame(&self) -> &Frame {
        &self.measured.frame
    }

    pub fn penumbra_pixels(&self) -> usize {
        self.mask.iter().filter(|&&m| m).count()
    }
}

/// Error of a frame against a reference.
#[derive(Clone, Copy, Debug)]
pub struct Errors {
    pub vis_whole: Metrics,
    pub vis_penumbra: Option<Metrics>,
    pub img_whole: Metrics,
    pub img_penumbra: Option<Metrics>,
}

impl Errors {
    /// The headline number: visibility RMSE in the penumbra; NaN when the
    /// reference has no penumbra, where there is nothing to measure (not
    /// 0: a soft method is not exact just because its reference is hard).
    pub fn vis_penumbra_rmse(&self) -> f64 {
        self.vis_penumbra.map_or(f64::NAN, |m| m.rmse)
    }
}

pub fn errors(frame: &Frame, reference: &RefRender) -> anyhow::Result<Errors> {
    let rf = reference.frame();
    let (w, h) = (frame.width as usize, frame.height as usize);
    let va = Plane::grey(w, h, &frame.visibility)?;
    let vb = Plane::grey(rf.width as usize, rf.height as usize, &rf.visibility)?;
    let ia_values = metrics::rgb_values(&frame.pixels);
    let ib_values = metrics::rgb_values(&rf.pixels);
    let ia = Plane::rgb(w, h, &ia_values)?;
    let ib = Plane::rgb(rf.width as usize, rf.height as usize, &ib_values)?;
    Ok(Errors {
        vis_whole: compare(&va, &vb)?,
        vis_penumbra: compare_masked(&va, &vb, &reference.mask)?,
        img_whole: compare(&ia, &ib)?,
        img_penumbra: compare_masked(&ia, &ib, &reference.mask)?,
    })
}

/// Heat map of the visibility error, inferno from 0 to `scale`.
pub fn visibility_heatmap(
    frame: &Frame,
    reference: &Frame,
    scale: f32,
) -> anyhow::Result<Vec<[u8; 3]>> {
    let (w, h) = (frame.width as usize, frame.height as usize);
    let a = Plane::grey(w, h, &frame.visibility)?;
    let b = Plane::grey(w, h, &reference.visibility)?;
    Ok(metrics::error_heatmap(&a, &b, scale)?)
}
