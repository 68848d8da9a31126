//! Templates through the renderer: the pipeline loads a template file,
//! generates and announces a missing one, refuses a corrupt one without
//! touching it, and images with templates match those without.

use std::path::{Path, PathBuf};

use lightmesh_core::templates::{Origin, Params, Template};
use lightmesh_core::{LmmParams, LocalVisibility};
use lightmesh_tests::{box_over_ground, TempDir};
use shading::pipeline::{
    make_visibility, prepare_scene, render_prepared, Method, NoProgress, Prepared, RenderJob,
};
use shading::render::Frame;

fn lmm(templates: bool, ns: u32) -> Method {
    Method::Lmm(LmmParams {
        cc: 40,
        ki: 2.0,
        local_vis: LocalVisibility::Ot,
        templates,
        ns,
        ..LmmParams::default()
    })
}

fn prepare(method: Method, dir: &Path) -> Result<Prepared, shading::pipeline::PipelineError> {
    let mut job = RenderJob::new("templates-test-scene");
    job.method = method;
    job.templates_dir = dir.to_path_buf();
    prepare_scene(box_over_ground((48, 36)), &job)
}

fn render(prepared: &Prepared, method: Method) -> Frame {
    let vis = make_visibility(method, prepared).expect("visibility");
    render_prepared(prepared, &vis, &NoProgress).0
}

fn file_for(dir: &Path, ns: u32) -> PathBuf {
    dir.join(Template::file_name(Params::new(ns, 2.0).expect("valid")))
}

#[test]
fn a_missing_template_is_generated_announced_and_then_loaded() {
    let dir = TempDir::new("missing");
    let file = file_for(dir.root(), 8);
    let first = prepare(lmm(true, 8), dir.root()).expect("prepare");
    let loaded = first
        .template
        .as_ref()
        .expect("a template for lmm with templates");
    assert_eq!(
        loaded.origin,
        Origin::Generated {
            written: file.clone()
        }
    );
    let note = first
        .notes
        .iter()
        .find(|n| n.contains(&file.display().to_string()))
        .unwrap_or_else(|| panic!("no note names {}: {:?}", file.display(), first.notes));
    assert!(note.contains("generated"), "{note}");
    // The written file is the generator's output, byte for byte.
    let want = Template::generate(Params::new(8, 2.0).expect("valid")).to_bytes();
    assert_eq!(std::fs::read(&file).expect("written"), want);
    let second = prepare(lmm(true, 8), dir.root()).expect("prepare");
    let loaded = second.template.as_ref().expect("template");
    assert_eq!(loaded.origin, Origin::Loaded { path: file });
    assert!(
        second.notes.iter().all(|n| !n.contains("template")),
        "{:?}",
        second.notes
    );
    // The loaded template gives the image the generated one gave.
    assert_eq!(
        render(&second, lmm(true, 8)).visibility,
        render(&first, lmm(true, 8)).visibility
    );
}

#[test]
fn a_corrupt_template_is_an_error_naming_it_and_is_left_alone() {
    let dir = TempDir::new("corrupt");
    let file = file_for(dir.root(), 4);
    let mut bytes = Template::generate(Params::new(4, 2.0).expect("valid")).to_bytes();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x5a;
    std::fs::write(&file, &bytes).expect("write");
    let err = prepare(lmm(true, 4), dir.root()).expect_err("a corrupt file must fail");
    let msg = err.to_string();
    assert!(msg.contains(&file.display().to_string()), "{msg}");
    assert_eq!(
        std::fs::read(&file).expect("still there"),
        bytes,
        "file changed"
    );
    let truncated = &bytes[..20];
    std::fs::write(&file, truncated).expect("write");
    let msg = prepare(lmm(true, 4), dir.root())
        .expect_err("truncated")
        .to_string();
    assert!(msg.contains(&file.display().to_string()), "{msg}");
    assert_eq!(std::fs::read(&file).expect("still there"), truncated);
}

#[test]
fn no_template_is_touched_without_templates_or_without_lmm() {
    let dir = TempDir::new("untouched");
    for method in [Method::Rt, lmm(false, 8)] {
        let prepared = prepare(method, dir.root()).expect("prepare");
        assert!(prepared.template.is_none());
        render(&prepared, method);
    }
    let entries = std::fs::read_dir(dir.root()).expect("dir").count();
    assert_eq!(entries, 0, "nothing may be written");
}

/// Visibility buffers with and without templates: at ns = 16 the mean
/// difference over the image is below 0.002 and no pixel is off by more
/// than 0.15; at ns = 1 the mean difference is clearly larger.
#[test]
fn images_with_templates_match_the_direct_loop_at_fine_ns() {
    let dir = TempDir::new("images");
    let direct = render(
        &prepare(lmm(false, 16), dir.root()).expect("prepare"),
        lmm(false, 16),
    );
    let diff = |ns: u32| {
        let prepared = prepare(lmm(true, ns), dir.root()).expect("prepare");
        let f = render(&prepared, lmm(true, ns));
        let d: Vec<f32> = f
            .visibility
            .iter()
            .zip(&direct.visibility)
            .map(|(a, b)| (a - b).abs())
            .collect();
        let mean = d.iter().sum::<f32>() / d.len() as f32;
        (mean, d.iter().copied().fold(0.0, f32::max))
    };
    let soft = direct
        .visibility
        .iter()
        .filter(|&&v| v > 0.0 && v < 1.0)
        .count();
    assert!(soft > 20, "the image must show penumbrae");
    let (mean16, max16) = diff(16);
    let (mean1, _) = diff(1);
    eprintln!(
        "templates vs direct image: ns 16 mean {mean16:.5} max {max16:.4}; ns 1 mean {mean1:.5}"
    );
    assert!(
        mean16 < 0.002 && max16 < 0.15,
        "ns 16: mean {mean16}, max {max16}"
    );
    assert!(mean1 > 2.0 * mean16, "ns 1: mean {mean1} vs ns 16 {mean16}");
}
