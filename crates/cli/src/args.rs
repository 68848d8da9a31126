use std::path::PathBuf;

use accel_grid::{AccelConfig, AccelKind};
use clap::{Args, Parser, Subcommand};
use shading::output::Aov;
use shading::pipeline::{Method, RenderJob};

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
    #[arg(long)]
    pub width: Option<u32>,
    #[arg(long)]
    pub height: Option<u32>,
    /// Samples per pixel (stratified).
    #[arg(long)]
    pub spp: Option<u32>,
    /// Maximum mirror-reflection depth.
    #[arg(long)]
    pub max_depth: Option<u32>,
    /// Visibility method.
    #[arg(long, value_enum, default_value_t = MethodArg::Rt)]
    pub method: MethodArg,
    /// Ray-casting accelerator: brute, grid or nested.
    #[arg(long, default_value = "nested")]
    pub accel: String,
    /// First-level grid resolution, e.g. 81 or 81,40,81 (default: automatic).
    #[arg(long, value_parser = parse_resolution)]
    pub grid_res: Option<[u32; 3]>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Print the summary as JSON on stdout.
    #[arg(long)]
    pub json: bool,
}

#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum MethodArg {
    /// Ray tracing with hard shadows.
    Rt,
}

#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum AovArg {
    Color,
    Visibility,
}

impl RenderArgs {
    pub fn to_job(&self) -> anyhow::Result<RenderJob> {
        let accel: AccelKind = self.accel.parse()?;
        let mut job = RenderJob::new(&self.scene);
        job.out = Some(self.out.clone());
        job.aov = match self.aov {
            AovArg::Color => Aov::Color,
            AovArg::Visibility => Aov::Visibility,
        };
        job.width = self.width;
        job.height = self.height;
        job.spp = self.spp;
        job.max_depth = self.max_depth;
        job.method = match self.method {
            MethodArg::Rt => Method::Rt,
        };
        job.accel = accel;
        job.accel_config = AccelConfig {
            resolution: self.grid_res,
            ..AccelConfig::default()
        };
        Ok(job)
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
