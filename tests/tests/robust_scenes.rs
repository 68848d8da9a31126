//! No NaN or infinity reaches a pixel of any shipped scene: every scene
//! file under `scenes/` (the TOML scenes, and every bare OBJ, glTF and GLB
//! file, each loaded on its own with the default camera and light)
//! renders at a small size with RT and with LMM (`ct`, templates on), with
//! finite pixels and visibility in [0, 1]. In the test profile the shading
//! path's `debug_assert!` on finite radiance is active too, so a non-finite
//! value fails at the pixel that made it.
//!
//! `scenes/generated` (written by `cargo xtask gen-scenes`, not in git) is
//! included when present.

use std::path::{Path, PathBuf};

use lightmesh_core::LocalVisibility;
use lightmesh_tests::robust::{lmm_t, TempDir};
use shading::load_scene;
use shading::pipeline::NoProgress;
use shading::pipeline::{make_visibility, prepare_scene, render_prepared, Method, RenderJob};

fn scene_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.expect("entry").path())
        .collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            scene_files(&p, out);
        } else if matches!(
            p.extension().and_then(|e| e.to_str()),
            Some("toml" | "obj" | "gltf" | "glb")
        ) {
            out.push(p);
        }
    }
}

#[test]
fn every_shipped_scene_renders_finite_pixels_with_rt_and_lmm() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes");
    let mut files = Vec::new();
    scene_files(&root, &mut files);
    assert!(files.len() >= 8, "{files:?}");
    let tmp = TempDir::new("scenes");
    let methods = [
        Method::Rt,
        lmm_t(100, 2.0, LocalVisibility::Ct, lightmesh_core::DEFAULT_NS),
    ];
    for path in &files {
        let scene = load_scene(path).unwrap_or_else(|e| panic!("{e}"));
        for method in methods {
            let t = std::time::Instant::now();
            let mut job = RenderJob::new(path);
            job.method = method;
            job.width = Some(24);
            job.height = Some(18);
            job.spp = Some(1);
            job.templates_dir = tmp.root().to_path_buf();
            let prepared = prepare_scene(scene.clone(), &job).unwrap_or_else(|e| panic!("{e}"));
            let vis = make_visibility(method, &prepared).unwrap_or_else(|e| panic!("{e}"));
            let (frame, counters) = render_prepared(&prepared, &vis, &NoProgress);
            let name = path.strip_prefix(&root).expect("under scenes").display();
            assert!(
                frame.pixels.iter().all(|p| p.is_finite()),
                "{name} {}: non-finite pixel",
                method.name()
            );
            assert!(frame.visibility.iter().all(|v| (0.0..=1.0).contains(v)));
            assert_eq!(counters.primary_rays, 24 * 18);
            eprintln!("{name} {}: {:.2?}", method.name(), t.elapsed());
        }
    }
}
