//! One render, wired stage after stage: load the scene, build the
//! accelerator, set up visibility, render, write. Each stage is a tracing
//! span and is timed for the summary.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use accel_grid::{
    build_accelerator, AccelConfig, AccelError, AccelKind, AccelStats, Accelerator, Binning,
    WithLightBins, WorkProgress,
};
use geometry::{Aabb, Camera, CameraError, Vec3};
use lightmesh_core::templates::{
    load_or_generate, Origin, Template, TemplateError, DEFAULT_TEMPLATES_DIR,
};
use lightmesh_core::{
    AreaLightMc, Counters, HardShadows, Lattice, LightMeshStats, Lights, LmmError, LmmLimit,
    LmmParams, LmmVisibility, ObjectSpan, ReferenceError, ShadePoint, Visibility,
};

use crate::cutout::ray_triangles;
use crate::effects::{plan_effects, EffectsOverride, EffectsPlan, ShadowMode, SoftReach};
use crate::output::{
    check_destination, check_light_channels, write_frame, Aov, OutputError, PartInfo,
};
use crate::render::{Frame, Integrator, PrimaryRays, Region, RenderCounters, RenderOptions};
use crate::{load_scene, RenderSettings, Scene, SceneError};

/// How visibility is computed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Method {
    /// Hard shadows by one shadow ray per light (the paper's RT).
    Rt,
    /// Soft shadows by the Light Meshes Method, formula (2).
    Lmm(LmmParams),
    /// LMM's continuous limit at the same r = kI * h: the fraction of the
    /// locally visible front half-ball that sees the light, by `samples`
    /// stratified samples per shaded point (the reference for LMM's error).
    LmmLimit { cc: u32, ki: f32, samples: u32 },
    /// Spherical area lights of `radius` at the point lights, `samples`
    /// stratified shadow rays per light per shaded point (what a Monte
    /// Carlo renderer does for soft shadows).
    McArea { radius: f32, samples: u32 },
}

impl Method {
    pub fn name(&self) -> &'static str {
        match self {
            Method::Rt => "rt",
            Method::Lmm(_) => "lmm",
            Method::LmmLimit { .. } => "lmm-limit",
            Method::McArea { .. } => "mc-area",
        }
    }

    /// Whether the method makes soft shadows (lights in `auto` mode follow).
    pub fn is_soft(&self) -> bool {
        !matches!(self, Method::Rt)
    }

    /// The method's name if it makes soft shadows, as the plan's
    /// description takes it.
    pub fn soft_name(&self) -> Option<&'static str> {
        self.is_soft().then(|| self.name())
    }

    /// How far from a shaded point its soft visibility reads the scene
    /// (the occluder proof must cover it), for a scene of box `bounds`.
    /// LMM's set lies within r of P snapped to the template's subgrid, so
    /// within r plus the snap's reach (`LmmParams::snap_bound`, tested in
    /// templates-gen: `candidates_lie_within_ki_plus_the_snap_of_the_unsnapped_point`);
    /// a lattice that cannot be built makes its error later, and no proof
    /// is made.
    pub fn soft_reach(&self, bounds: Aabb) -> SoftReach {
        // LMM's snap moves P (`snap_bound` is 0 without templates);
        // lmm-limit's half-ball is centred on P itself.
        let within = |cc: u32, ki: f32, lmm: Option<&LmmParams>| match Lattice::new(bounds, cc, ki)
        {
            Ok(l) => SoftReach::Within(l.r() + lmm.map_or(0.0, |p| p.snap_bound(l.h()))),
            Err(_) => SoftReach::Unbounded,
        };
        match self {
            Method::Rt => SoftReach::Within(0.0),
            Method::Lmm(p) => within(p.cc, p.ki, Some(p)),
            Method::LmmLimit { cc, ki, .. } => within(*cc, *ki, None),
            Method::McArea { .. } => SoftReach::Unbounded,
        }
    }
}

/// How shadow rays towards the point lights are answered. Both give the
/// same answers, bit for bit; `Accelerator` is kept for measuring the
/// other against.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ShadowRays {
    /// Through the triangles binned by the tiles of each light's cube
    /// faces ([`WithLightBins`]) when enough rays will be cast to pay for
    /// the binning (for soft lights: once that many have been cast), else
    /// through the accelerator.
    #[default]
    LightBins,
    /// Through the scene's accelerator (and its light tables).
    Accelerator,
}

/// Face tiles a side of each light's cube faces, at most: on the child
/// park at 1024², 64 and 256 cost 2 % and 1 % more instructions than 128,
/// binning included (docs/perf-notes-rays.md). Fewer rays get fewer
/// tiles, about one tile a face per 24 rays.
pub const LIGHT_FACE_TILES: u32 = 128;

/// A light is binned when at least this many shadow rays per triangle
/// are expected towards it (one per sample): on the child park (27 k
/// triangles, 2 lights) the bins cost 5 % more instructions at 256² (2.5
/// rays per triangle) and save 11 % at 512² (9.8), binning included
/// (docs/perf-notes-rays.md).
const LIGHT_BIN_RAYS_PER_TRIANGLE: u64 = 4;

/// A soft light's bins are considered once its light points have cast
/// this many rays per triangle towards it, and built if at least
/// [`LIGHT_POINT_RAYS_AHEAD`] more per triangle are foreseen from the
/// pixels rendered so far (else considered again after as many more).
/// Their number is unknown until the render touches them: on the child
/// park (2 lights, 1024²) a light point's ray costs 2,330 (CC 200) to
/// 2,860 (CC 400) instructions through the nested grid and 950 through
/// the bins, and binning a light costs 2,400 per triangle at 128 face
/// tiles, so the bins pay for themselves after 1.3 to 1.8 more rays per
/// triangle (docs/perf-notes-rays.md, "Light points' rays").
const LIGHT_POINT_RAYS_PER_TRIANGLE: u64 = 1;
/// See [`LIGHT_POINT_RAYS_PER_TRIANGLE`].
const LIGHT_POINT_RAYS_AHEAD: u64 = 2;

/// When each light gets cube-face bins. Hard-shadowed lights (one ray
/// per shaded point) are binned before the render when it casts enough
/// camera rays to pay for the binning. Soft lights' rays come from LMM's
/// light points, whose number is known only as the render touches them
/// (about 15 k a light on the child park at CC 100 and 1024², 262 k on
/// the gazebo at CC 400 and 512²): they are binned during the render,
/// after [`LIGHT_POINT_RAYS_PER_TRIANGLE`]. A soft light's rays that do
/// not end at it (area samples) never count. A light the plan proved
/// unoccluded on every object is never asked, so never binned.
fn lights_to_bin(
    job: &RenderJob,
    plan: &EffectsPlan,
    targets: &[Vec3],
    rays: u64,
    tris: usize,
) -> Vec<Binning> {
    let bins = job.shadow_rays == ShadowRays::LightBins;
    let tris = tris as u64;
    let objects = plan.may_be_shadowed.len();
    plan.shadows
        .iter()
        .enumerate()
        .map(|(i, &mode)| match mode {
            _ if !(0..objects).any(|o| plan.needs_test(o, i)) => Binning::Never,
            // Bins hold segments to a point: a light with no point (NaN,
            // a directional light) gets none.
            _ if !targets[i].is_finite() => Binning::Never,
            ShadowMode::Hard if bins && rays >= LIGHT_BIN_RAYS_PER_TRIANGLE * tris => Binning::Now,
            ShadowMode::Soft if bins => Binning::After {
                asked: LIGHT_POINT_RAYS_PER_TRIANGLE * tris,
                more: LIGHT_POINT_RAYS_AHEAD * tris,
            },
            _ => Binning::Never,
        })
        .collect()
}

/// Everything a render needs besides the scene file's own contents. `None`
/// fields keep the scene's value.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderJob {
    pub scene: PathBuf,
    pub out: Option<PathBuf>,
    pub aov: Aov,
    pub width: Option<u32>,
    pub height: Option<u32>,
    pub spp: Option<u32>,
    pub max_depth: Option<u32>,
    pub method: Method,
    pub accel: AccelKind,
    pub accel_config: AccelConfig,
    /// How camera rays find their first hit (the same hits either way).
    pub primary: PrimaryRays,
    /// How shadow rays towards the lights are answered (the same answers
    /// either way).
    pub shadow_rays: ShadowRays,
    /// Render only this part of the image (full-image pixel coordinates).
    pub region: Option<Region>,
    pub effects: EffectsOverride,
    /// Where LMM's interpolation-sphere templates are read from, and
    /// written to when missing (default `templates/` in the working
    /// directory).
    pub templates_dir: PathBuf,
    /// Keep every light's visibility per pixel in the frame
    /// ([`Frame::light_visibility`]), for per-light penumbra masks; the
    /// `light-visibility` AOV keeps it whatever this says.
    pub light_visibility: bool,
}

impl RenderJob {
    pub fn new(scene: impl Into<PathBuf>) -> Self {
        RenderJob {
            scene: scene.into(),
            out: None,
            aov: Aov::Color,
            width: None,
            height: None,
            spp: None,
            max_depth: None,
            method: Method::Rt,
            accel: AccelKind::Nested,
            accel_config: AccelConfig::default(),
            primary: PrimaryRays::default(),
            shadow_rays: ShadowRays::default(),
            region: None,
            effects: EffectsOverride::default(),
            templates_dir: PathBuf::from(DEFAULT_TEMPLATES_DIR),
            light_visibility: false,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    #[error(transparent)]
    Scene(#[from] SceneError),
    #[error("{path}: {source}")]
    Accel {
        path: PathBuf,
        #[source]
        source: AccelError,
    },
    #[error("{path}: {source}")]
    Camera {
        path: PathBuf,
        #[source]
        source: CameraError,
    },
    #[error("{path}: {message}")]
    Settings { path: PathBuf, message: String },
    #[error("{path}: {source}")]
    Lmm {
        path: PathBuf,
        #[source]
        source: LmmError,
    },
    #[error("{path}: {source}")]
    Reference {
        path: PathBuf,
        #[source]
        source: ReferenceError,
    },
    #[error(transparent)]
    Output(#[from] OutputError),
    /// A template file that cannot be read, written or validated (the
    /// message names it).
    #[error(transparent)]
    Template(#[from] TemplateError),
}

/// Wall time of each stage.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StageTimes {
    pub load: Duration,
    pub build: Duration,
    pub setup: Duration,
    pub render: Duration,
    pub write: Duration,
}

/// What a render did, for the summary and `--json`.
#[derive(Clone, Debug)]
pub struct RenderReport {
    pub scene: PathBuf,
    pub out: Option<PathBuf>,
    pub width: u32,
    pub height: u32,
    pub spp: u32,
    pub method: &'static str,
    pub triangles: usize,
    pub objects: usize,
    pub closed_objects: usize,
    pub lights: usize,
    /// Things made up or skipped: default camera or light, loader warnings.
    pub notes: Vec<String>,
    pub plan: Vec<String>,
    pub accel: AccelStats,
    pub times: StageTimes,
    pub counters: RenderCounters,
    /// The light mesh's figures, for LMM renders.
    pub light_mesh: Option<LightMeshStats>,
    /// The template file of an LMM render with templates, loaded or
    /// generated.
    pub template: Option<Origin>,
    pub threads: usize,
    pub peak_memory_bytes: Option<u64>,
}

/// Told about progress while the image renders.
pub trait Progress: Sync {
    fn start(&self, total_pixels: u64);
    fn advance(&self, pixels: u64);
    fn finish(&self);
}

/// Progress that goes unreported: tests, benchmarks, library callers.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoProgress;

impl Progress for NoProgress {
    fn start(&self, _: u64) {}
    fn advance(&self, _: u64) {}
    fn finish(&self) {}
}

/// A scene ready to render: loaded, completed with defaults, accelerated.
#[derive(Debug)]
pub struct Prepared {
    pub scene: Scene,
    pub accel: Box<dyn Accelerator>,
    pub camera: Camera,
    pub options: RenderOptions,
    pub plan: EffectsPlan,
    pub notes: Vec<String>,
    pub times: StageTimes,
    /// The interpolation-sphere template, for LMM with templates on.
    pub template: Option<LoadedTemplate>,
    /// The pixels rendered so far, from which soft lights' bins foresee
    /// their light points' rays (`lights_to_bin`).
    pub work: Arc<WorkProgress>,
}

/// An interpolation-sphere template and the file it came from.
#[derive(Clone, Debug)]
pub struct LoadedTemplate {
    pub template: Arc<Template>,
    pub origin: Origin,
}

/// Loads the scene, applies the job's overrides and defaults, and builds
/// the accelerator.
pub fn prepare(job: &RenderJob) -> Result<Prepared, PipelineError> {
    let t = Instant::now();
    let scene = load_scene(&job.scene)?;
    let load = t.elapsed();
    let mut prepared = prepare_scene(scene, job)?;
    prepared.times.load = load;
    Ok(prepared)
}

/// [`prepare`] for a scene already in memory (`job.scene` names it in
/// messages only).
pub fn prepare_scene(mut scene: Scene, job: &RenderJob) -> Result<Prepared, PipelineError> {
    // Before any work, and before a template file is generated and written
    // for parameters that cannot render.
    if let Method::Lmm(params) = job.method {
        params.validate().map_err(|source| PipelineError::Lmm {
            path: job.scene.clone(),
            source,
        })?;
    }
    let mut times = StageTimes::default();
    apply_overrides(&mut scene, job)?;
    check_region(job, &scene.settings)?;
    let mut notes = complete_scene(&mut scene)?;
    let camera = make_camera(&scene, &job.scene)?;
    let requested = scene.shadow_modes();
    let plan = plan_effects(
        &scene,
        camera.eye,
        &requested,
        job.method.is_soft(),
        job.method.soft_reach(scene.bounds()),
        &job.effects,
    );
    let t = Instant::now();
    // The holes are the accelerator's to see: every ray goes through it.
    let triangles = ray_triangles(&scene, &plan);
    let mut accel =
        build_accelerator(job.accel, triangles, &job.accel_config).map_err(|source| {
            PipelineError::Accel {
                path: job.scene.clone(),
                source,
            }
        })?;
    // Every shadow ray ends at a light; the visibility code names it by
    // its index in this order. A directional light's rays end at no point:
    // its place holds NaN, for which no accelerator builds a table.
    let lights: Vec<Vec3> = scene
        .lights
        .iter()
        .map(|l| match l.emission.toward() {
            Some(_) => Vec3::NAN,
            None => l.position,
        })
        .collect();
    let region = job
        .region
        .unwrap_or(Region::full(scene.settings.width, scene.settings.height));
    let rays =
        u64::from(region.width()) * u64::from(region.height()) * u64::from(scene.settings.spp);
    let binned = lights_to_bin(job, &plan, &lights, rays, scene.triangles.len());
    let work = Arc::new(WorkProgress::default());
    if binned.iter().any(|&b| b != Binning::Never) {
        let tiles = (((rays / 24) as f64).sqrt() as u32).clamp(8, LIGHT_FACE_TILES);
        let with =
            WithLightBins::new(accel, &lights, &binned, tiles).with_progress(Arc::clone(&work));
        accel = if with.bins().lights_binned_or_due() > 0 {
            Box::new(with)
        } else {
            with.into_inner()
        };
    } else {
        accel.set_targets(&lights);
    }
    times.build = t.elapsed();
    let t = Instant::now();
    let template = load_template(job, &plan, &mut notes)?;
    times.setup = t.elapsed();
    let options = RenderOptions {
        spp: scene.settings.spp,
        max_depth: plan.reflection_depth,
        background: scene.settings.background,
        region,
        primary: job.primary,
        light_visibility: job.light_visibility || job.aov == Aov::LightVisibility,
    };
    Ok(Prepared {
        scene,
        accel,
        camera,
        options,
        plan,
        notes,
        times,
        template,
        work,
    })
}

/// The template an LMM render with templates needs (none for other
/// renders, or when no light gets soft shadows): loaded from
/// `job.templates_dir`, or generated and written there when the file is
/// missing, which is announced in `notes`. A corrupt file is an error.
fn load_template(
    job: &RenderJob,
    plan: &EffectsPlan,
    notes: &mut Vec<String>,
) -> Result<Option<LoadedTemplate>, PipelineError> {
    let Method::Lmm(params) = job.method else {
        return Ok(None);
    };
    if !params.templates || !plan.soft_visibility {
        return Ok(None);
    }
    let tp = params
        .template_params()
        .map_err(|source| PipelineError::Lmm {
            path: job.scene.clone(),
            source,
        })?;
    let dir = &job.templates_dir;
    let _span = tracing::info_span!(
        "load_template",
        dir = %dir.display(),
        ns = tp.ns(),
        ki = tp.ki()
    )
    .entered();
    let (template, origin) = load_or_generate(dir, tp)?;
    match &origin {
        Origin::Loaded { .. } => {}
        Origin::Generated { written } => {
            // Expected on first use (the README's quick start), not a
            // fault: info, and the summary's note says it.
            tracing::info!(path = %written.display(), "template file missing: generated and written");
            notes.push(format!(
                "template file {} was missing: generated it ({tp}) and wrote it there",
                written.display()
            ));
        }
        Origin::Unwritten { path, error } => {
            // The render is the same; only the next one pays again.
            tracing::warn!(path = %path.display(), %error, "template generated but not written");
            notes.push(format!(
                "template file {} was missing: generated it ({tp}) for this render, but could not write it ({error}); every render will generate it again until it can",
                path.display()
            ));
        }
    }
    Ok(Some(LoadedTemplate {
        template: Arc::new(template),
        origin,
    }))
}

/// Fills in what the scene lacks (a camera framing its bounds, a key
/// light) and returns the loader's warnings plus a note for each default.
/// Bounds so large that a default placed around them overflows f32 are an
/// error, not a camera or light at infinity.
pub fn complete_scene(scene: &mut Scene) -> Result<Vec<String>, SceneError> {
    let mut notes = std::mem::take(&mut scene.warnings);
    if scene.camera.is_none() {
        let camera = scene.default_camera();
        if !(camera.eye.is_finite() && camera.target.is_finite()) {
            return Err(too_large_for_defaults(scene, "camera"));
        }
        scene.camera = Some(camera);
        notes.push("no camera in the scene: using a default camera framing its bounds".into());
    }
    if scene.lights.is_empty() {
        let light = scene.default_light();
        if !(light.position.is_finite() && light.intensity.is_finite()) {
            return Err(too_large_for_defaults(scene, "key light"));
        }
        notes.push(format!(
            "no lights in the scene: using a default key light at {}",
            light.position
        ));
        scene.lights.push(light);
    }
    Ok(notes)
}

fn too_large_for_defaults(scene: &Scene, what: &str) -> SceneError {
    let b = scene.bounds();
    SceneError::Invalid {
        path: scene.source.clone(),
        message: format!(
            "the scene's bounds {:?} .. {:?} are too large for a default {what} (its \
             position overflows f32): give the scene a camera and lights in a scene file, \
             or scale the model down",
            b.min.to_array(),
            b.max.to_array()
        ),
    }
}

fn apply_overrides(scene: &mut Scene, job: &RenderJob) -> Result<(), PipelineError> {
    let s = &mut scene.settings;
    s.width = job.width.unwrap_or(s.width);
    s.height = job.height.unwrap_or(s.height);
    s.spp = job.spp.unwrap_or(s.spp);
    s.max_depth = job.max_depth.unwrap_or(s.max_depth);
    if s.spp == 0 {
        return Err(PipelineError::Settings {
            path: job.scene.clone(),
            message: "samples per pixel must be at least 1".into(),
        });
    }
    let max = RenderSettings::MAX_SIDE;
    if s.width > max || s.height > max {
        return Err(PipelineError::Settings {
            path: job.scene.clone(),
            message: format!(
                "image size {}x{} is larger than {max} on a side",
                s.width, s.height
            ),
        });
    }
    if s.max_depth > RenderSettings::MAX_DEPTH {
        return Err(PipelineError::Settings {
            path: job.scene.clone(),
            message: format!(
                "reflection depth {} is more than {}",
                s.max_depth,
                RenderSettings::MAX_DEPTH
            ),
        });
    }
    Ok(())
}

/// Before any work: the region must be a non-empty part of the image.
fn check_region(job: &RenderJob, s: &RenderSettings) -> Result<(), PipelineError> {
    let Some(r) = job.region else {
        return Ok(());
    };
    if r.fits(s.width, s.height) {
        return Ok(());
    }
    Err(PipelineError::Settings {
        path: job.scene.clone(),
        message: format!(
            "region {},{},{},{} is empty or outside the {}x{} image",
            r.x0, r.y0, r.x1, r.y1, s.width, s.height
        ),
    })
}

fn make_camera(scene: &Scene, path: &Path) -> Result<Camera, PipelineError> {
    let spec = scene.camera.unwrap_or_else(|| scene.default_camera());
    Camera::look_at(
        spec.eye,
        spec.target,
        spec.up,
        spec.vfov_deg,
        scene.settings.width,
        scene.settings.height,
    )
    .map_err(|source| PipelineError::Camera {
        path: path.to_path_buf(),
        source,
    })
}

/// Builds the visibility the plan asks for: soft lights go to the method's
/// soft-shadow visibility, hard lights to shadow rays, and lights the plan
/// proved unoccluded on an object cost nothing there.
pub fn make_visibility<'a>(
    method: Method,
    prepared: &'a Prepared,
) -> Result<RoutedVisibility<'a>, PipelineError> {
    let scene = &prepared.scene;
    let light_set = |which: &[usize]| {
        let of = |i: &usize| &scene.lights[*i];
        Lights::new(which.iter().map(|i| of(i).position).collect())
            .with_emission(which.iter().map(|i| of(i).emission).collect())
    };
    let n_lights = scene.lights.len();
    let accel = prepared.accel.as_ref();
    let soft_lights = prepared.plan.soft_lights();
    // The accelerator's targets are all the scene's lights, in order.
    let positions = light_set(&soft_lights).with_targets(soft_lights.clone());
    let err = |source: LmmError| PipelineError::Lmm {
        path: scene.source.clone(),
        source,
    };
    let reference_err = |source: ReferenceError| PipelineError::Reference {
        path: scene.source.clone(),
        source,
    };
    let soft = match method {
        _ if !prepared.plan.soft_visibility => None,
        Method::Rt => None,
        Method::Lmm(params) => {
            let objects: Vec<ObjectSpan> = scene
                .objects
                .iter()
                .zip(&prepared.plan.closed)
                .map(|(o, &closed)| ObjectSpan {
                    triangles: o.triangles.clone(),
                    closed,
                })
                .collect();
            let template = prepared.template.as_ref().map(|t| Arc::clone(&t.template));
            let bounds = scene.bounds();
            let lmm = LmmVisibility::new(accel, positions, bounds, params, &objects, template)
                .map_err(err)?
                .with_viewpoint(prepared.camera.eye);
            Some(SoftVisibility::Lmm(lmm))
        }
        Method::LmmLimit { cc, ki, samples } => Some(SoftVisibility::Limit(
            LmmLimit::new(accel, positions, scene.bounds(), cc, ki, samples)
                .map_err(reference_err)?,
        )),
        Method::McArea { radius, samples } => Some(SoftVisibility::Area(
            AreaLightMc::new(accel, positions, radius, samples).map_err(reference_err)?,
        )),
    };
    let mut soft_index = vec![None; n_lights];
    if soft.is_some() {
        for (j, &i) in soft_lights.iter().enumerate() {
            soft_index[i] = Some(j);
        }
    }
    let n_soft = soft_lights.len();
    let all_soft = soft.is_some() && soft_lights.iter().copied().eq(0..n_lights);
    let plan = &prepared.plan;
    Ok(RoutedVisibility {
        hard: HardShadows::new(accel, light_set(&(0..n_lights).collect::<Vec<_>>())),
        soft,
        soft_index,
        n_soft,
        all_soft,
        object_of: &scene.object_of,
        plan,
    })
}

/// Lights handled with a stack buffer; more lights take a heap buffer per
/// shaded point (a rare, slower path).
const STACK_LIGHTS: usize = 32;

/// The soft-shadow visibilities, dispatched statically.
#[derive(Debug)]
enum SoftVisibility<'a> {
    Lmm(LmmVisibility<'a>),
    Limit(LmmLimit<'a>),
    Area(AreaLightMc<'a>),
}

/// One `match` per call instead of a `&dyn`: each method's
/// `visibility_all` is a direct call, inlined into the routing.
macro_rules! soft_dispatch {
    ($soft:expr, $v:ident => $call:expr) => {
        match $soft {
            SoftVisibility::Lmm($v) => $call,
            SoftVisibility::Limit($v) => $call,
            SoftVisibility::Area($v) => $call,
        }
    };
}

impl Visibility for SoftVisibility<'_> {
    #[inline]
    fn visibility(&self, sp: &ShadePoint, light: usize, counters: &mut Counters) -> f32 {
        soft_dispatch!(self, v => v.visibility(sp, light, counters))
    }

    #[inline]
    fn visibility_all(&self, sp: &ShadePoint, out: &mut [f32], counters: &mut Counters) {
        soft_dispatch!(self, v => v.visibility_all(sp, out, counters))
    }

    fn name(&self) -> &'static str {
        soft_dispatch!(self, v => v.name())
    }
}

/// Sends each light to the visibility its shadow mode needs.
#[derive(Debug)]
pub struct RoutedVisibility<'a> {
    hard: HardShadows<'a>,
    soft: Option<SoftVisibility<'a>>,
    /// Per scene light: its index among the soft visibility's lights.
    soft_index: Vec<Option<usize>>,
    n_soft: usize,
    /// Every light is soft, in scene order: the soft visibility's results
    /// are the answer as they are, with no routing buffer.
    all_soft: bool,
    object_of: &'a [u32],
    plan: &'a EffectsPlan,
}

impl RoutedVisibility<'_> {
    /// How many lights the soft-shadow visibility handles (0 without one).
    pub fn soft_light_count(&self) -> usize {
        if self.soft.is_some() {
            self.n_soft
        } else {
            0
        }
    }

    /// The Light Meshes Method's visibility, when the render uses it.
    pub fn lmm(&self) -> Option<&LmmVisibility<'_>> {
        match self.soft.as_ref()? {
            SoftVisibility::Lmm(lmm) => Some(lmm),
            SoftVisibility::Limit(_) | SoftVisibility::Area(_) => None,
        }
    }

    /// The light mesh's figures, when the render used one.
    pub fn light_mesh_stats(&self) -> Option<LightMeshStats> {
        self.lmm().map(LmmVisibility::stats)
    }

    /// Whether light `i` needs a visibility test on the object `sp` lies on.
    #[inline]
    fn needs_test(&self, sp: &ShadePoint, i: usize) -> bool {
        let object = self.object_of[sp.prim as usize] as usize;
        match self.plan.tested_mask(object) {
            Some(mask) => mask >> i & 1 != 0,
            None => self.plan.needs_test(object, i),
        }
    }
}

impl Visibility for RoutedVisibility<'_> {
    fn visibility(&self, sp: &ShadePoint, light: usize, counters: &mut Counters) -> f32 {
        if !self.needs_test(sp, light) {
            return 1.0;
        }
        match (&self.soft, self.soft_index[light]) {
            (Some(soft), Some(j)) => soft.visibility(sp, j, counters),
            _ => self.hard.visibility(sp, light, counters),
        }
    }

    /// One interpolation set for all soft lights of the point, one shadow
    /// ray per hard light in front of it, nothing for the rest.
    fn visibility_all(&self, sp: &ShadePoint, out: &mut [f32], counters: &mut Counters) {
        let object = self.object_of[sp.prim as usize] as usize;
        // Up to 64 lights: which ones to test is one word.
        let tested = self.plan.tested_mask(object);
        // Shadows off, or an object no light's shadow can fall on: no work.
        if tested == Some(0) {
            out.fill(1.0);
            return;
        }
        let needs_test = |i: usize| match tested {
            Some(t) => t >> i & 1 != 0,
            None => self.plan.needs_test(object, i),
        };
        if let Some(soft) = self.soft.as_ref().filter(|_| self.all_soft) {
            let all = u64::MAX >> (64 - out.len().clamp(1, 64));
            if tested.is_none() && !(0..out.len()).any(needs_test) {
                out.fill(1.0);
                return;
            }
            soft.visibility_all(sp, out, counters);
            if tested.is_none_or(|t| t & all != all) {
                for (i, v) in out.iter_mut().enumerate() {
                    if !needs_test(i) {
                        *v = 1.0;
                    }
                }
            }
            return;
        }
        let mut soft_needed = false;
        // One origin for all the point's hard shadow rays.
        let mut origin = None;
        for (i, v) in out.iter_mut().enumerate() {
            *v = 1.0;
            if !needs_test(i) {
                continue;
            }
            match self.soft_index.get(i).copied().flatten() {
                Some(_) if self.soft.is_some() => soft_needed = true,
                _ if self.hard.shines_on(i, sp) => {
                    let origin = *origin.get_or_insert_with(|| self.hard.origin(sp));
                    *v = self.hard.visibility_from(origin, i, counters);
                }
                _ => *v = 0.0,
            }
        }
        let Some(soft) = self.soft.as_ref().filter(|_| soft_needed) else {
            return;
        };
        let mut stack = [0.0f32; STACK_LIGHTS];
        let mut heap = Vec::new();
        let buf = if self.n_soft <= STACK_LIGHTS {
            &mut stack[..self.n_soft]
        } else {
            heap.resize(self.n_soft, 0.0);
            &mut heap[..]
        };
        soft.visibility_all(sp, buf, counters);
        for (i, v) in out.iter_mut().enumerate() {
            if let Some(j) = self.soft_index[i] {
                if needs_test(i) {
                    *v = buf[j];
                }
            }
        }
    }

    fn name(&self) -> &'static str {
        self.soft.as_ref().map_or(self.hard.name(), |s| s.name())
    }
}

/// Renders a prepared scene to a frame.
pub fn render_prepared(
    prepared: &Prepared,
    vis: &dyn Visibility,
    progress: &dyn Progress,
) -> (Frame, RenderCounters) {
    let _span = tracing::info_span!(
        "render",
        width = prepared.camera.width(),
        height = prepared.camera.height(),
        method = vis.name()
    )
    .entered();
    let integrator = Integrator {
        scene: &prepared.scene,
        accel: prepared.accel.as_ref(),
        vis,
        plan: &prepared.plan,
        camera: prepared.camera,
        options: prepared.options,
    };
    let r = prepared.options.region;
    let pixels = r.width() as u64 * r.height() as u64;
    progress.start(pixels);
    prepared.work.start(pixels);
    let out = integrator.render(&|n| {
        prepared.work.advance(n);
        progress.advance(n);
    });
    progress.finish();
    out
}

/// The whole render: prepare, set up visibility, render, write.
pub fn run(
    job: &RenderJob,
    progress: &dyn Progress,
) -> Result<(RenderReport, Frame), PipelineError> {
    // A typo in the output's name or directory fails now, not after the
    // render.
    if let Some(out) = &job.out {
        check_destination(out)?;
    }
    let mut prepared = prepare(job)?;
    if let (Some(out), Aov::LightVisibility) = (&job.out, job.aov) {
        // Before the render, not after it.
        check_light_channels(prepared.scene.lights.len(), out)?;
    }
    let t = Instant::now();
    let vis = make_visibility(job.method, &prepared)?;
    let setup = t.elapsed();
    let t = Instant::now();
    let (frame, counters) = render_prepared(&prepared, &vis, progress);
    let render = t.elapsed();
    let light_mesh = vis.light_mesh_stats();
    drop(vis);
    let t = Instant::now();
    if let Some(out) = &job.out {
        write_frame(&frame, job.aov, out)?;
        if job.region.is_some() {
            let info = PartInfo {
                region: frame.region,
                full_width: frame.full_width,
                full_height: frame.full_height,
            };
            info.write(out)?;
        } else {
            PartInfo::remove_stale(out)?;
        }
    }
    // Template loading in `prepare` counts as setup too.
    prepared.times.setup += setup;
    prepared.times.render = render;
    prepared.times.write = t.elapsed();
    let scene = &prepared.scene;
    let report = RenderReport {
        scene: job.scene.clone(),
        out: job.out.clone(),
        width: frame.width,
        height: frame.height,
        spp: prepared.options.spp,
        method: job.method.name(),
        triangles: scene.triangles.len(),
        objects: scene.objects.len(),
        closed_objects: prepared.plan.closed.iter().filter(|&&c| c).count(),
        lights: scene.lights.len(),
        notes: [prepared.notes.clone(), degraded_paths(&counters.visibility)].concat(),
        plan: prepared.plan.describe(scene, job.method.soft_name()),
        accel: prepared.accel.stats(),
        times: prepared.times,
        counters,
        light_mesh,
        template: prepared.template.as_ref().map(|t| t.origin.clone()),
        threads: rayon::current_num_threads(),
        peak_memory_bytes: peak_memory_bytes(),
    };
    Ok((report, frame))
}

/// Interpolation sets may come out empty now and then (a shaded point in a
/// crevice); more often than this fraction of shaded points means kI is
/// too small for the mesh and LMM has quietly become RT.
const EMPTY_SET_WARNING: f64 = 0.01;

/// A warning, logged and returned as a summary note, for each slower or
/// less faithful path the render took.
fn degraded_paths(v: &Counters) -> Vec<String> {
    let mut notes = Vec::new();
    if v.open_fallbacks > 0 {
        notes.push(format!(
            "open geometry under ct: {} light-point tests fell back to exact short rays (ot) near open objects",
            v.open_fallbacks
        ));
    }
    let empty = v.empty_set_fallbacks as f64 / v.sets.max(1) as f64;
    if empty > EMPTY_SET_WARNING {
        notes.push(format!(
            "{:.1} % of shaded points had an empty interpolation set and took an exact shadow ray: raise kI or CC",
            100.0 * empty
        ));
    }
    for n in &notes {
        tracing::warn!("{n}");
    }
    notes
}

/// Peak resident memory of this process (Linux `VmHWM`), if known.
pub fn peak_memory_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}
