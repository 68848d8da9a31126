//! Region renders: parts of the image rendered separately assemble into
//! exactly the full image, in memory and through files.

use std::path::PathBuf;

use lightmesh_core::{LmmParams, LocalVisibility};
use lightmesh_tests::{box_over_ground, TempDir};
use shading::output::{assemble, read_image, write_frame, Aov, PartInfo};
use shading::pipeline::{
    make_visibility, prepare_scene, render_prepared, Method, NoProgress, RenderJob,
};
use shading::render::{Frame, Region};

fn render(region: Option<Region>) -> Frame {
    render_by(Method::Rt, region)
}

fn render_by(method: Method, region: Option<Region>) -> Frame {
    // LMM's default template, generated into this render's own directory.
    let tmp = TempDir::new("region-templates");
    let mut job = RenderJob::new("box-over-ground");
    job.method = method;
    job.region = region;
    job.templates_dir = tmp.root().to_path_buf();
    let prepared = prepare_scene(box_over_ground((37, 29)), &job).expect("prepare");
    let vis = make_visibility(job.method, &prepared).expect("visibility");
    render_prepared(&prepared, &vis, &NoProgress).0
}

/// Uneven parts that do not line up with the 16-pixel tiles.
fn parts() -> Vec<Region> {
    vec![
        Region {
            x0: 0,
            y0: 0,
            x1: 37,
            y1: 5,
        },
        Region {
            x0: 0,
            y0: 5,
            x1: 20,
            y1: 29,
        },
        Region {
            x0: 20,
            y0: 5,
            x1: 37,
            y1: 29,
        },
    ]
}

/// By RT and by LMM: a part's light mesh holds only the light points its
/// own pixels touched, yet each light point's state, and so each pixel,
/// is the one the full render computes.
#[test]
fn parts_hold_exactly_the_pixels_of_the_full_image() {
    let lmm = Method::Lmm(LmmParams {
        cc: 40,
        local_vis: LocalVisibility::Ct,
        ..LmmParams::default()
    });
    for method in [Method::Rt, lmm] {
        let full = render_by(method, None);
        for r in parts() {
            let part = render_by(method, Some(r));
            assert_eq!((part.width, part.height), (r.width(), r.height()));
            for y in 0..r.height() {
                for x in 0..r.width() {
                    let a = part.pixels[(y * r.width() + x) as usize];
                    let b = full.pixels[((r.y0 + y) * full.width + r.x0 + x) as usize];
                    assert_eq!(
                        a.to_array().map(f32::to_bits),
                        b.to_array().map(f32::to_bits),
                        "{}: pixel ({}, {})",
                        method.name(),
                        r.x0 + x,
                        r.y0 + y
                    );
                }
            }
        }
    }
}

fn write_part(dir: &std::path::Path, i: usize, r: Region) -> PathBuf {
    let frame = render(Some(r));
    let path = dir.join(format!("part{i}.png"));
    write_frame(&frame, Aov::Color, &path).expect("write part");
    PartInfo {
        region: r,
        full_width: 37,
        full_height: 29,
    }
    .write(&path)
    .expect("sidecar");
    path
}

#[test]
fn assembled_png_equals_the_full_png() {
    let tmp = TempDir::new("region-assemble");
    let dir = tmp.root();
    let full_path = dir.join("full.png");
    write_frame(&render(None), Aov::Color, &full_path).expect("write full");
    let part_paths: Vec<PathBuf> = parts()
        .into_iter()
        .enumerate()
        .map(|(i, r)| write_part(dir, i, r))
        .collect();
    let out = dir.join("assembled.png");
    assemble(&part_paths, &out).expect("assemble");
    assert_eq!(
        read_image(&out).expect("read"),
        read_image(&full_path).expect("read")
    );
}

#[test]
fn overlapping_or_missing_parts_are_errors() {
    let tmp = TempDir::new("region-bad");
    let dir = tmp.root();
    let p = parts();
    let a = write_part(dir, 0, p[0]);
    let b = write_part(dir, 1, p[1]);
    let out = dir.join("out.png");
    let missing = assemble(&[a.clone(), b.clone()], &out).expect_err("a part is missing");
    assert!(missing.to_string().contains("not covered"), "{missing}");
    let twice = assemble(&[a.clone(), b, a], &out).expect_err("a part is given twice");
    assert!(
        twice.to_string().contains("covered by two parts"),
        "{twice}"
    );
    let no_sidecar = dir.join("lonely.png");
    std::fs::copy(dir.join("part0.png"), &no_sidecar).expect("copy");
    let err = assemble(&[no_sidecar], &out).expect_err("no sidecar");
    assert!(err.to_string().contains("lonely.png.part"), "{err}");
}

/// A sidecar's sizes are the user's file: a crafted one must give an error
/// naming it, not an overflow, an out-of-bounds index or a huge allocation.
#[test]
fn a_crafted_sidecar_is_an_error_naming_it() {
    let tmp = TempDir::new("region-crafted");
    let dir = tmp.root();
    let part = write_part(dir, 0, parts()[0]);
    let out = dir.join("out.png");
    for (sidecar, says) in [
        (
            "region 0 1 1 2 of 65536 65537\n",
            "larger than 32768 on a side",
        ),
        (
            "region 0 0 37 5 of 40000 40000\n",
            "larger than 32768 on a side",
        ),
        ("region 0 0 37 5 of 20 29\n", "outside the full image"),
        ("region 0 0 37 five of 37 29\n", "bad number"),
    ] {
        std::fs::write(PartInfo::sidecar(&part), sidecar).expect("write sidecar");
        let err = assemble(std::slice::from_ref(&part), &out).expect_err(sidecar);
        let e = err.to_string();
        assert!(
            e.contains("part0.png.part") && e.contains(says),
            "{sidecar}: {e}"
        );
    }
    assert!(!out.exists());
}
