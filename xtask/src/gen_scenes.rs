//! `cargo xtask gen-scenes`: procedural scenes shaped like the paper's
//! Gazebo, Child park and Garden (see docs/paper-scenes.md).
//!
//! Every object is made of closed, outward-oriented shells, stands on a
//! ground slab and is its own `o` block in the OBJ. Each scene has a fixed
//! seed, so the same command writes byte-identical files.

mod childpark;
mod garden;
mod gazebo;
mod layout;
mod mesh;
mod model;
#[cfg(test)]
mod tests;

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;

use model::SceneModel;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Which scene to write.
    #[arg(long, value_enum, default_value_t = Which::All)]
    scene: Which,
    /// Output directory (created if missing).
    #[arg(long, default_value = "scenes/generated")]
    out: PathBuf,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum Which {
    Gazebo,
    Childpark,
    Garden,
    All,
}

/// The scene builders, by name.
const SCENES: [(Which, fn() -> SceneModel); 3] = [
    (Which::Gazebo, gazebo::build),
    (Which::Childpark, childpark::build),
    (Which::Garden, garden::build),
];

pub fn run(args: Args) -> anyhow::Result<()> {
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    for (which, build) in SCENES {
        if args.scene == which || args.scene == Which::All {
            let start = Instant::now();
            let scene = build();
            check_closed(&scene)?;
            let written = write_scene(&scene, &args.out)?;
            println!(
                "{}: {} objects, {} triangles, {} lights ({:.2} s)",
                scene.name,
                scene.objects.len(),
                scene.triangle_count(),
                scene.lights.len(),
                start.elapsed().as_secs_f64()
            );
            for path in written {
                println!("  wrote {}", path.display());
            }
        }
    }
    Ok(())
}

/// Refuses to write a scene with an open object: LMM's inside test and the
/// `ct` mode depend on every object being a closed solid.
fn check_closed(scene: &SceneModel) -> anyhow::Result<()> {
    for o in &scene.objects {
        let report = geometry::check_closed(&o.mesh.triangles());
        anyhow::ensure!(
            report.is_closed() && report.degenerate == 0,
            "{}/{} is not closed: {report:?}",
            scene.name,
            o.name
        );
    }
    Ok(())
}

/// Writes the scene's files into `dir`; returns the paths.
fn write_scene(scene: &SceneModel, dir: &Path) -> anyhow::Result<Vec<PathBuf>> {
    let mut written = Vec::new();
    for (name, text) in scene_files(scene) {
        let path = dir.join(name);
        std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))?;
        written.push(path);
    }
    Ok(written)
}

/// NAME.obj, NAME.mtl and one TOML file per variant: file names and texts.
fn scene_files(scene: &SceneModel) -> Vec<(String, String)> {
    let obj_name = format!("{}.obj", scene.name);
    let mtl_name = format!("{}.mtl", scene.name);
    let mut files = vec![
        (obj_name.clone(), scene.obj_text(&mtl_name)),
        (mtl_name, scene.mtl_text()),
    ];
    for v in &scene.variants {
        files.push((format!("{}.toml", v.stem), scene.toml_text(&obj_name, v)));
    }
    files
}
