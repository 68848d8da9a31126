use std::path::PathBuf;

use accel_grid::{AccelConfig, AccelKind};
use clap::{Args, Parser, Subcommand};
use lightmesh_core::templates::DEFAULT_TEMPLATES_DIR;
use lightmesh_core::{LmmParams, LocalVisibility, DEFAULT_NS};
use shading::effects::{EffectsOverride, ShadowMode};
use shading::output::Aov;
use shading::pipeline::{Method, RenderJob, ShadowRays};
use shading::render::{PrimaryRays, Region};

/// Soft shadows from point lights by the Light Meshes Method.
#[derive(Debug, Parser)]
#[command(name = "lmm-cli", version, about)]
pub struct Cli {
    /// More log output (-v info, -vv debug, -vvv trace); RUST_LOG overrides.
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    pub verbose: u8,
    /// Only errors.
    #[arg(short, long, global = true)]
    pub quiet: bool,
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Render a scene (.toml scene file, .obj or .gltf/.glb) to an image.
    Render(RenderArgs),
    /// Describe a scene: triangles, objects and their closedness, lights,
    /// camera, bounds, a suggested light-mesh density, the effects plan.
    Info(InfoArgs),
    /// Join region renders (`render --region`) into the full image.
    Assemble(AssembleArgs),
    /// Error metrics of image A against reference B (whole image and inside
    /// the penumbrae), optionally an error heat map.
    Compare(CompareArgs),
}

#[derive(Debug, Args)]
pub struct CompareArgs {
    /// The image to judge (.exr linear, or .png).
    pub image: PathBuf,
    /// The reference (.exr linear, or .png).
    pub reference: PathBuf,
    /// The reference's visibility buffer (`render --aov visibility`, .exr):
    /// pixels where it lies strictly inside (lo, hi) form the penumbra
    /// region. Grey: a file whose channels differ is refused, unless
    /// --per-light says it is a light-visibility AOV.
    #[arg(long)]
    pub reference_visibility: Option<PathBuf>,
    /// The --reference-visibility file is `render --aov light-visibility`
    /// (one light a channel, up to 3 lights): a pixel is penumbra when some
    /// light's visibility lies inside (lo, hi). Exact with several lights,
    /// where the grey mean reads "lit by one light of two" as 0.5.
    #[arg(long, requires = "reference_visibility")]
    pub per_light: bool,
    /// Lower penumbra bound on the reference visibility (exclusive; below
    /// 0 takes in the umbra).
    #[arg(long, default_value_t = 0.02, requires = "reference_visibility")]
    pub penumbra_lo: f32,
    /// Upper penumbra bound on the reference visibility (exclusive; above
    /// 1 takes in the lit pixels).
    #[arg(long, default_value_t = 0.98, requires = "reference_visibility")]
    pub penumbra_hi: f32,
    /// Write an error heat map PNG here.
    #[arg(long)]
    pub heatmap: Option<PathBuf>,
    /// Print as JSON.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct InfoArgs {
    /// Scene file: .toml, .obj, .gltf or .glb.
    pub scene: PathBuf,
    /// Target light-mesh step h in scene units, for the suggested CC
    /// (CC = extent_x / h, by the renderer's rule: the largest extent for
    /// a scene flat in X). Default: 1/100 of that extent, the paper's
    /// CC = 100.
    #[arg(long)]
    pub step: Option<f32>,
    /// Print as JSON.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct AssembleArgs {
    /// The part images; each has its `IMAGE.part` file beside it.
    #[arg(required = true)]
    pub parts: Vec<PathBuf>,
    /// The full image to write (.png or .exr).
    #[arg(short, long)]
    pub out: PathBuf,
}

#[derive(Debug, Args)]
pub struct RenderArgs {
    /// Scene file: .toml, .obj, .gltf or .glb.
    pub scene: PathBuf,
    /// Output image: .png (8-bit sRGB) or .exr (linear).
    #[arg(short, long, default_value = "out.png")]
    pub out: PathBuf,
    /// Which buffer to write.
    #[arg(long, value_enum, default_value_t = AovArg::Color)]
    pub aov: AovArg,
    /// Image width in pixels [default: the scene file's `[render] width`, else 512].
    #[arg(long)]
    pub width: Option<u32>,
    /// Image height in pixels [default: the scene file's `[render] height`, else 512].
    #[arg(long)]
    pub height: Option<u32>,
    /// Samples per pixel (stratified).
    #[arg(long)]
    pub spp: Option<u32>,
    /// Maximum mirror-reflection depth.
    #[arg(long)]
    pub max_depth: Option<u32>,
    /// Visibility method: rt (hard shadows, one shadow ray per light), lmm
    /// (soft shadows by the Light Meshes Method, formula (2)), or a
    /// reference: lmm-limit (LMM's continuous limit at the same CC and kI)
    /// or mc-area (Monte Carlo spherical area lights of --light-radius).
    #[arg(long, value_enum, default_value_t = MethodArg::Rt)]
    pub method: MethodArg,
    /// lmm-limit and mc-area: stratified samples per shaded point (per
    /// light for mc-area). References use 1024 or more.
    #[arg(long, default_value_t = 256)]
    pub samples: u32,
    /// mc-area: radius R of the spherical lights centred at the point
    /// lights, in scene units (same total power as the point light).
    #[arg(long, required_if_eq("method", "mc-area"))]
    pub light_radius: Option<f32>,
    /// LMM: light points along the scene's X extent (the paper's CC); the
    /// mesh step is h = extent_x / CC. 100 to 400 are typical.
    #[arg(long, default_value_t = 100)]
    pub cc: u32,
    /// LMM: interpolation-sphere radius in mesh steps (the paper's kI):
    /// r = kI * h. Larger is softer and slower; 1.1 to 3 are typical.
    #[arg(long, default_value_t = 2.0)]
    pub ki: f32,
    /// LMM: local visibility of light points from the shaded point. none: no
    /// test (light leaks through thin walls); ot: a short ray per light
    /// point per shaded point (the original method, exact); ct: each light
    /// point's inside-an-object bit, found once, from a light it sees or by
    /// crossing parity (fast; falls back to ot near open geometry).
    #[arg(long, value_enum, default_value_t = LocalVisArg::Ct)]
    pub local_vis: LocalVisArg,
    /// LMM: interpolation-sphere templates (the paper's acceleration T). on:
    /// the shaded point P is snapped to the nearest point of a subgrid of
    /// step h/ns and its sphere of kI*h is read as a list of light-point
    /// offsets from a precomputed template; off: a loop over the cube
    /// around the sphere with a distance test per light point (exact P).
    #[arg(long, value_enum, default_value_t = OnOff::On)]
    pub templates: OnOff,
    /// LMM with templates: subgrid divisions per mesh-cell edge (the paper's
    /// ns, 1 to 64). Snapping moves P by at most 0.87 h/ns; the template has
    /// ns^3 entries of about 4.2 kI^3 offsets each.
    #[arg(long, default_value_t = DEFAULT_NS)]
    pub ns: u32,
    /// LMM with templates and --local-vis ot: test the short rays to the
    /// template's boundary light points first; if all are visible, accept
    /// the interior light points of the sphere untested (the paper's
    /// acceleration B). Exact for occluders large against the mesh step
    /// h = extent_x / CC; a primitive smaller than h inside the sphere can
    /// be missed. No effect with none or ct.
    #[arg(long, value_enum, default_value_t = OnOff::On)]
    pub boundary_first: OnOff,
    /// With --boundary-first: also count as boundary (test first) the light
    /// points next to the flat face that the surface's half-space n.(x-P) >= 0
    /// cuts off the sphere. Catches small objects lying on the surface, but
    /// at kI <= 2 that layer is the whole interior of the half-ball, so
    /// little is saved (docs/templates.md).
    #[arg(long, value_enum, default_value_t = OnOff::Off)]
    pub boundary_cut: OnOff,
    /// LMM with --local-vis ct: a light point that sees a light takes that
    /// light's side of every closed surface (inside or outside) instead of
    /// casting its own parity segment. Same classes and images; off
    /// measures what it saves (docs/lmm.md).
    #[arg(long, value_enum, default_value_t = OnOff::On)]
    pub lit_classes: OnOff,
    /// LMM with templates: count an interpolation set from bit masks of the
    /// light points already met in the shaded point's cell when they hold
    /// all of it, instead of reading each point. Same counts and images;
    /// off measures what it saves (docs/lmm.md).
    #[arg(long, value_enum, default_value_t = OnOff::On)]
    pub cell_masks: OnOff,
    /// Directory of template files (lmm-template-ns{ns}-ki{kI}.bin),
    /// relative to the working directory. A missing file is generated and
    /// written there (and announced); a corrupt one is an error.
    #[arg(long, value_name = "DIR", default_value = DEFAULT_TEMPLATES_DIR)]
    pub templates_dir: PathBuf,
    /// Ray-casting accelerator: brute (reference), grid (uniform), nested
    /// (the paper's two-level grid) or bvh (a 4-wide bounding volume
    /// hierarchy: faster on large scenes, docs/results.md).
    #[arg(long, default_value = "nested", value_parser = parse_accel)]
    pub accel: AccelKind,
    /// How camera rays find their first hit: tile-bins (the triangles
    /// binned by image tile, nearest first) or accel (through the
    /// accelerator, like every other ray). The same hits, bit for bit;
    /// accel measures what the bins save (docs/results.md).
    #[arg(long, value_enum, default_value_t = PrimaryArg::TileBins)]
    pub primary: PrimaryArg,
    /// How shadow rays towards the lights are answered: light-bins (the
    /// triangles binned by the tiles of each light's cube faces, when
    /// enough rays are cast to pay for it) or accel (through the
    /// accelerator). The same answers, bit for bit.
    #[arg(long, value_enum, default_value_t = ShadowArg::LightBins)]
    pub shadow_rays: ShadowArg,
    /// First-level grid resolution, e.g. 81 or 81,40,81 (default: automatic).
    #[arg(long, value_parser = parse_resolution)]
    pub grid_res: Option<[u32; 3]>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Print the summary as JSON on stdout.
    #[arg(long)]
    pub json: bool,
    /// Render only the pixels x0 <= x < x1, y0 <= y < y1 of the full image;
    /// a `OUT.part` file records where the part goes (`lmm-cli assemble`).
    #[arg(long, value_name = "X0,Y0,X1,Y1", value_parser = parse_region)]
    pub region: Option<Region>,
    /// Force effects on or off for experiments, e.g.
    /// `shadows=hard,reflections=off,occluder-proof=off`. shadows takes
    /// auto|soft|hard|none; reflections on|off; occluder-proof off makes
    /// every light test every surface; textures off renders every material
    /// with its plain diffuse colour.
    #[arg(long, value_name = "LIST", value_parser = parse_effects)]
    pub effects: Option<EffectsOverride>,
    /// Write every tracing span to FILE: folded stacks for a flamegraph
    /// (inferno, `cargo xtask flamegraph`), or a Chrome trace if FILE ends
    /// in .json. Folded values are span wall time in nanoseconds, not samples.
    #[arg(long, value_name = "FILE")]
    pub trace: Option<PathBuf>,
}

impl Cli {
    pub fn trace_file(&self) -> Option<&std::path::Path> {
        match &self.command {
            Command::Render(r) => r.trace.as_deref(),
            Command::Info(_) | Command::Assemble(_) | Command::Compare(_) => None,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum MethodArg {
    /// Ray tracing with hard shadows.
    Rt,
    /// The Light Meshes Method: soft shadows from point lights.
    Lmm,
    /// LMM's continuous limit (reference for LMM's error).
    LmmLimit,
    /// Monte Carlo spherical area lights (what pbrt or Cycles would do).
    McArea,
}

#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum LocalVisArg {
    None,
    Ct,
    Ot,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum OnOff {
    On,
    Off,
}

impl OnOff {
    fn on(self) -> bool {
        self == OnOff::On
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ShadowArg {
    LightBins,
    Accel,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum PrimaryArg {
    TileBins,
    Accel,
}

#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum AovArg {
    Color,
    Visibility,
    /// Each light's visibility in a channel of its own (scenes of up to 3
    /// lights), for `compare --reference-visibility` on several lights.
    LightVisibility,
}

/// Render options and the methods that read them (clap's ids: the field
/// names).
const METHOD_OPTIONS: &[(&str, &str, &[MethodArg])] = {
    use MethodArg::{Lmm, LmmLimit, McArea};
    &[
        ("cc", "--cc", &[Lmm, LmmLimit]),
        ("ki", "--ki", &[Lmm, LmmLimit]),
        ("local_vis", "--local-vis", &[Lmm]),
        ("templates", "--templates", &[Lmm]),
        ("ns", "--ns", &[Lmm]),
        ("boundary_first", "--boundary-first", &[Lmm]),
        ("boundary_cut", "--boundary-cut", &[Lmm]),
        ("lit_classes", "--lit-classes", &[Lmm]),
        ("cell_masks", "--cell-masks", &[Lmm]),
        ("templates_dir", "--templates-dir", &[Lmm]),
        ("samples", "--samples", &[LmmLimit, McArea]),
        ("light_radius", "--light-radius", &[McArea]),
    ]
};

impl RenderArgs {
    /// A warning for each option `given` on the command line that the
    /// chosen method does not read: `--cc 400` without `--method lmm`
    /// renders RT, and should say so.
    pub fn unused_options(&self, given: impl Fn(&str) -> bool) -> Vec<String> {
        METHOD_OPTIONS
            .iter()
            .filter(|(id, _, users)| given(id) && !users.contains(&self.method))
            .map(|(_, flag, users)| {
                let names: Vec<String> = users.iter().map(|m| method_name(*m)).collect();
                format!(
                    "{flag} has no effect under --method {} (it applies to --method {})",
                    method_name(self.method),
                    names.join(" and ")
                )
            })
            .collect()
    }

    pub fn to_job(&self) -> RenderJob {
        let mut job = RenderJob::new(&self.scene);
        job.out = Some(self.out.clone());
        job.aov = match self.aov {
            AovArg::Color => Aov::Color,
            AovArg::Visibility => Aov::Visibility,
            AovArg::LightVisibility => Aov::LightVisibility,
        };
        job.width = self.width;
        job.height = self.height;
        job.spp = self.spp;
        job.max_depth = self.max_depth;
        let local_vis = match self.local_vis {
            LocalVisArg::None => LocalVisibility::None,
            LocalVisArg::Ct => LocalVisibility::Ct,
            LocalVisArg::Ot => LocalVisibility::Ot,
        };
        job.method = match self.method {
            MethodArg::Rt => Method::Rt,
            MethodArg::Lmm => Method::Lmm(LmmParams {
                cc: self.cc,
                ki: self.ki,
                local_vis,
                templates: self.templates.on(),
                ns: self.ns,
                boundary_first: self.boundary_first.on(),
                boundary_cut: self.boundary_cut.on(),
                lit_classes: self.lit_classes.on(),
                cell_masks: self.cell_masks.on(),
            }),
            MethodArg::LmmLimit => Method::LmmLimit {
                cc: self.cc,
                ki: self.ki,
                samples: self.samples,
            },
            MethodArg::McArea => Method::McArea {
                radius: self.light_radius.unwrap_or(0.0),
                samples: self.samples,
            },
        };
        job.templates_dir = self.templates_dir.clone();
        job.accel = self.accel;
        job.primary = match self.primary {
            PrimaryArg::TileBins => PrimaryRays::TileBins,
            PrimaryArg::Accel => PrimaryRays::Accelerator,
        };
        job.shadow_rays = match self.shadow_rays {
            ShadowArg::LightBins => ShadowRays::LightBins,
            ShadowArg::Accel => ShadowRays::Accelerator,
        };
        job.region = self.region;
        job.effects = self.effects.unwrap_or_default();
        job.accel_config = AccelConfig {
            resolution: self.grid_res,
            ..AccelConfig::default()
        };
        job
    }
}

fn parse_resolution(s: &str) -> Result<[u32; 3], String> {
    let parts: Vec<u32> = s
        .split(',')
        .map(|p| p.trim().parse::<u32>().map_err(|e| format!("'{p}': {e}")))
        .collect::<Result<_, _>>()?;
    match parts.as_slice() {
        [n] => Ok([*n; 3]),
        [x, y, z] => Ok([*x, *y, *z]),
        _ => Err("expected N or NX,NY,NZ".into()),
    }
}

fn parse_region(s: &str) -> Result<Region, String> {
    let n: Vec<u32> = s
        .split(',')
        .map(|p| p.trim().parse::<u32>().map_err(|e| format!("'{p}': {e}")))
        .collect::<Result<_, _>>()?;
    let [x0, y0, x1, y1] = n.as_slice() else {
        return Err("expected X0,Y0,X1,Y1".into());
    };
    if x0 >= x1 || y0 >= y1 {
        return Err("the region is empty: need x0 < x1 and y0 < y1".into());
    }
    Ok(Region {
        x0: *x0,
        y0: *y0,
        x1: *x1,
        y1: *y1,
    })
}

fn parse_effects(s: &str) -> Result<EffectsOverride, String> {
    let mut e = EffectsOverride::default();
    for item in s.split(',').map(str::trim).filter(|i| !i.is_empty()) {
        let (key, value) = item
            .split_once('=')
            .ok_or_else(|| format!("'{item}': expected KEY=VALUE"))?;
        let on_off = |v: &str| match v {
            "on" => Ok(true),
            "off" => Ok(false),
            _ => Err(format!("'{key}': expected on or off, got '{v}'")),
        };
        match key {
            "shadows" => e.shadows = Some(value.parse::<ShadowMode>()?),
            "reflections" => e.reflections = Some(on_off(value)?),
            "occluder-proof" => e.no_occluder_proof = !on_off(value)?,
            "textures" => e.textures = Some(on_off(value)?),
            "cutouts" => e.cutouts = Some(on_off(value)?),
            _ => {
                return Err(format!(
                    "unknown effect '{key}' (known: shadows, reflections, occluder-proof, textures, cutouts)"
                ))
            }
        }
    }
    Ok(e)
}

fn parse_accel(s: &str) -> Result<AccelKind, String> {
    s.parse::<AccelKind>().map_err(|e| e.to_string())
}

/// The method's name as `--method` takes it (clap's own, so the two
/// cannot drift apart).
fn method_name(m: MethodArg) -> String {
    clap::ValueEnum::to_possible_value(&m)
        .map(|v| v.get_name().to_owned())
        .unwrap_or_default()
}
