//! Renders in-process, times them, and measures their error against a
//! reference: the visibility buffer and the linear image, whole image and
//! penumbra.

use std::time::{Duration, Instant};

use anyhow::Context;
use lightmesh_core::LightMeshStats;
use shading::metrics::{self, compare, compare_masked, penumbra_mask, Metrics, Plane};
use shading::pipeline::{
    make_visibility, peak_memory_bytes, prepare, render_prepared, Method, Progress, RenderJob,
};
use shading::render::{Frame, RenderCounters};

/// Penumbra bounds on the reference visibility (docs/metrics.md).
pub const PENUMBRA_LO: f32 = 0.02;
pub const PENUMBRA_HI: f32 = 0.98;

#[derive(Debug)]
struct NoProgress;

impl Progress for NoProgress {
    fn start(&self, _: u64) {}
    fn advance(&self, _: u64) {}
    fn finish(&self) {}
}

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

/// Renders `method` `runs` times (each with a fresh light mesh: the mesh
/// fills lazily during the render, so reusing it would hide its cost) and
/// keeps the median run.
pub fn measure(job: &RenderJob, method: Method, runs: usize) -> anyhow::Result<Measured> {
    let mut job = job.clone();
    job.method = method;
    let prepared = prepare(&job).with_context(|| format!("{}", job.scene.display()))?;
    let mut all = Vec::new();
    for _ in 0..runs.max(1) {
        let t = Instant::now();
        let vis = make_visibility(method, &prepared)
            .with_context(|| format!("{}: {method:?}", job.scene.display()))?;
        let setup = t.elapsed();
        let t = Instant::now();
        let (frame, counters) = render_prepared(&prepared, &vis, &NoProgress);
        let render = t.elapsed();
        all.push(RunOnce {
            frame,
            setup,
            render,
            counters,
            light_mesh: vis.light_mesh_stats(),
        });
    }
    all.sort_by_key(|r| r.setup + r.render);
    let times_s = all
        .iter()
        .map(|r| (r.setup + r.render).as_secs_f64())
        .collect();
    let mid = all.len() / 2;
    let median = all.swap_remove(mid);
    Ok(Measured {
        frame: median.frame,
        times_s,
        load_s: prepared.times.load.as_secs_f64(),
        build_s: prepared.times.build.as_secs_f64(),
        template_s: prepared.times.setup.as_secs_f64(),
        vis_setup_s: median.setup.as_secs_f64(),
        render_s: median.render.as_secs_f64(),
        counters: median.counters,
        light_mesh: median.light_mesh,
        peak_rss_bytes: peak_memory_bytes(),
    })
}

/// A reference render and its penumbra region.
#[derive(Debug)]
pub struct RefRender {
    pub id: String,
    pub measured: Measured,
    pub mask: Vec<bool>,
}

impl RefRender {
    pub fn new(id: String, measured: Measured) -> Self {
        let mask = penumbra_mask(&measured.frame.visibility, PENUMBRA_LO, PENUMBRA_HI);
        RefRender { id, measured, mask }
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
    /// The headline number: visibility RMSE in the penumbra (0 when the
    /// reference has no penumbra, where every method is exact).
    pub fn vis_penumbra_rmse(&self) -> f64 {
        self.vis_penumbra.map_or(0.0, |m| m.rmse)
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
