//! `lmm-cli compare` end to end: EXR files in, numbers out (JSON and table),
//! a heat map PNG, and errors that name the files.

use std::path::Path;
use std::process::{Command, Output};

use glam::Vec3;
use shading::output::{linear_to_srgb8, read_image, write_frame, Aov};
use shading::render::Frame;

/// A fresh directory, removed when the returned guard drops (also when
/// the test panics).
fn temp_dir(name: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("lightmesh-compare-{name}-"))
        .tempdir()
        .expect("temp dir")
}

fn write_exr(path: &Path, width: u32, height: u32, pixels: Vec<Vec3>) {
    let visibility = vec![0.0; pixels.len()];
    write_frame(
        &Frame::full(width, height, pixels, visibility),
        Aov::Color,
        path,
    )
    .expect("write");
}

fn lmm(args: &[&Path]) -> Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_lmm-cli"));
    cmd.arg("compare").args(args);
    cmd.output().expect("run lmm-cli")
}

fn stdout(out: &Output) -> String {
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// A 32x24 soft shadow edge (visibility ramp over 8 columns) and its hard
/// version, as grey colour images.
fn soft_and_hard() -> (u32, u32, Vec<Vec3>, Vec<Vec3>) {
    let (w, h) = (32u32, 24u32);
    let soft = |x: u32| ((x as f32 - 12.0 + 0.5) / 8.0).clamp(0.0, 1.0);
    let hard = |x: u32| if x >= 16 { 1.0 } else { 0.0 };
    let n = w * h;
    let s = (0..n).map(|k| Vec3::splat(soft(k % w))).collect();
    let d = (0..n).map(|k| Vec3::splat(hard(k % w))).collect();
    (w, h, s, d)
}

#[test]
fn json_reports_whole_and_penumbra_metrics_and_writes_the_heat_map() {
    let tmp = temp_dir("json");
    let dir = tmp.path();
    let (w, h, soft, hard) = soft_and_hard();
    let (img, reference, heat) = (
        dir.join("hard.exr"),
        dir.join("soft.exr"),
        dir.join("heat.png"),
    );
    write_exr(&img, w, h, hard.clone());
    write_exr(&reference, w, h, soft.clone());
    let out = lmm(&[
        &img,
        &reference,
        Path::new("--reference-visibility"),
        &reference,
        Path::new("--heatmap"),
        &heat,
        Path::new("--json"),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let v: serde_json::Value = serde_json::from_str(&stdout(&out)).expect("JSON");

    // Independent sums over the pixels (all three channels are equal).
    let err: Vec<f64> = hard
        .iter()
        .zip(&soft)
        .map(|(a, b)| f64::from((a.x - b.x).abs()))
        .collect();
    let whole_rmse = (err.iter().map(|e| e * e).sum::<f64>() / err.len() as f64).sqrt();
    let in_penumbra: Vec<f64> = soft
        .iter()
        .zip(&err)
        .filter(|(s, _)| 0.02 < s.x && s.x < 0.98)
        .map(|(_, e)| *e)
        .collect();
    let pen_rmse =
        (in_penumbra.iter().map(|e| e * e).sum::<f64>() / in_penumbra.len() as f64).sqrt();
    let max = err.iter().copied().fold(0.0, f64::max);

    let num = |p: &str| v.pointer(p).and_then(|x| x.as_f64()).expect(p);
    assert!((num("/whole/rmse") - whole_rmse).abs() < 1e-9);
    assert!((num("/penumbra/metrics/rmse") - pen_rmse).abs() < 1e-9);
    assert_eq!(num("/penumbra/pixels") as usize, in_penumbra.len());
    assert!((num("/penumbra/fraction") - 8.0 / 32.0).abs() < 1e-12);
    assert_eq!(num("/whole/max_abs"), max);
    assert_eq!(num("/heatmap/scale"), max);
    assert_eq!(num("/psnr_peak"), 1.0);
    assert!(num("/penumbra/metrics/psnr_db") < num("/whole/psnr_db"));
    assert!(v.pointer("/whole/ssim").is_some_and(|s| s.is_f64()));

    // The heat map: the size of the images, the top colour where the error
    // is largest, the bottom colour where there is none.
    let map = read_image(&heat).expect("heat map");
    assert_eq!((map.width, map.height), (w, h));
    let bytes = |k: usize| map.pixels[k].to_array().map(linear_to_srgb8);
    let worst = err.iter().position(|&e| e == max).expect("max");
    let exact = err.iter().position(|&e| e == 0.0).expect("zero");
    assert_eq!(bytes(worst), [252, 255, 164]);
    assert_eq!(bytes(exact), [0, 0, 4]);
}

#[test]
fn identical_images_have_infinite_psnr_in_table_and_json() {
    let tmp = temp_dir("identical");
    let dir = tmp.path();
    let (w, h, soft, _) = soft_and_hard();
    let (a, b) = (dir.join("a.exr"), dir.join("b.exr"));
    write_exr(&a, w, h, soft.clone());
    write_exr(&b, w, h, soft);
    let out = lmm(&[&a, &b]);
    assert!(out.status.success(), "{}", stderr(&out));
    let table = stdout(&out);
    let psnr = table
        .lines()
        .find(|l| l.starts_with("PSNR"))
        .expect("PSNR row");
    assert!(psnr.contains("inf"), "{table}");
    assert!(
        !table.contains("penumbra"),
        "no visibility, no penumbra column"
    );
    let out = lmm(&[&a, &b, Path::new("--json")]);
    let v: serde_json::Value = serde_json::from_str(&stdout(&out)).expect("JSON");
    // As in the accuracy study's runs.json: `null` means "not computed".
    assert_eq!(v["whole"]["psnr_db"], "inf");
    assert_eq!(v["whole"]["rmse"], 0.0);
    assert!(v["penumbra"].is_null());
}

#[test]
fn table_has_a_penumbra_column_and_dashes_when_it_is_empty() {
    let tmp = temp_dir("table");
    let dir = tmp.path();
    let (w, h, soft, hard) = soft_and_hard();
    let (img, reference) = (dir.join("hard.exr"), dir.join("soft.exr"));
    write_exr(&img, w, h, hard.clone());
    write_exr(&reference, w, h, soft);
    let out = lmm(&[
        &img,
        &reference,
        Path::new("--reference-visibility"),
        &reference,
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let table = stdout(&out);
    assert!(table.contains("25.00% of pixels (192 of 768)"), "{table}");
    // A fully lit or fully shadowed visibility buffer has no penumbra.
    let vis = dir.join("hard-vis.exr");
    write_exr(&vis, w, h, hard);
    let out = lmm(&[&img, &reference, Path::new("--reference-visibility"), &vis]);
    assert!(out.status.success(), "{}", stderr(&out));
    let table = stdout(&out);
    let rmse = table
        .lines()
        .find(|l| l.starts_with("RMSE"))
        .expect("RMSE row");
    assert!(rmse.trim_end().ends_with('-'), "{table}");
}

#[test]
fn size_mismatch_names_both_files_and_sizes() {
    let tmp = temp_dir("mismatch");
    let dir = tmp.path();
    let (a, b) = (dir.join("small.exr"), dir.join("big.exr"));
    write_exr(&a, 4, 3, vec![Vec3::ZERO; 12]);
    write_exr(&b, 5, 3, vec![Vec3::ZERO; 15]);
    let out = lmm(&[&a, &b]);
    assert!(!out.status.success());
    let err = stderr(&out);
    assert!(err.contains("small.exr is 4x3"), "{err}");
    assert!(err.contains("big.exr is 5x3"), "{err}");
}

/// Penumbra bounds must be finite and ordered; outside [0, 1] they take in
/// the umbra or the lit pixels (the region is open). Bounds without a
/// reference visibility, which nothing would read, are a usage error
/// instead of silently ignored.
#[test]
fn penumbra_bounds_are_checked_and_need_a_reference_visibility() {
    let tmp = temp_dir("bounds");
    let dir = tmp.path();
    let (a, v) = (dir.join("a.exr"), dir.join("v.exr"));
    write_exr(&a, 4, 3, vec![Vec3::ZERO; 12]);
    write_exr(&v, 4, 3, vec![Vec3::splat(0.5); 12]);
    let run = |extra: &[&str]| {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_lmm-cli"));
        cmd.arg("compare").arg(&a).arg(&a).args(extra);
        cmd.output().expect("run lmm-cli")
    };
    let vis = v.to_str().expect("utf8");
    let out = run(&["--reference-visibility", vis, "--penumbra-hi", "inf"]);
    assert_eq!(out.status.code(), Some(1), "{}", stdout(&out));
    assert!(stderr(&out).contains("both finite"), "{}", stderr(&out));
    let out = run(&[
        "--reference-visibility",
        vis,
        "--penumbra-lo=-0.01",
        "--penumbra-hi",
        "1.01",
        "--json",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
    assert_eq!(penumbra_pixels(&v), 12, "{v}");
    let out = run(&["--penumbra-lo", "0.1"]);
    assert_eq!(out.status.code(), Some(2), "{}", stdout(&out));
    assert!(
        stderr(&out).contains("--reference-visibility"),
        "{}",
        stderr(&out)
    );
    let out = run(&["--reference-visibility", vis, "--penumbra-lo", "0.1"]);
    assert!(out.status.success(), "{}", stderr(&out));
}

#[test]
fn a_missing_file_is_named() {
    let tmp = temp_dir("missing");
    let dir = tmp.path();
    let a = dir.join("a.exr");
    write_exr(&a, 4, 3, vec![Vec3::ZERO; 12]);
    let missing = dir.join("no-such-image.exr");
    let out = lmm(&[&a, &missing]);
    assert!(!out.status.success());
    assert!(
        stderr(&out).contains("no-such-image.exr"),
        "{}",
        stderr(&out)
    );
}

/// A NaN in an EXR is the file's fault: the message names it.
#[test]
fn a_non_finite_pixel_names_its_file() {
    let tmp = temp_dir("nan");
    let dir = tmp.path();
    let (a, b) = (dir.join("fine.exr"), dir.join("broken.exr"));
    write_exr(&a, 4, 3, vec![Vec3::ZERO; 12]);
    let mut bad = vec![Vec3::ZERO; 12];
    bad[5] = Vec3::new(f32::NAN, 0.0, 0.0);
    write_exr(&b, 4, 3, bad);
    let out = lmm(&[&a, &b]);
    assert!(!out.status.success());
    let err = stderr(&out);
    assert!(err.contains("broken.exr (the reference)"), "{err}");
    assert!(
        err.contains("the reference has a non-finite value"),
        "{err}"
    );
}

fn render(args: &[&str]) {
    let out = Command::new(env!("CARGO_BIN_EXE_lmm-cli"))
        .current_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join("../.."))
        .arg("render")
        .args(args)
        .output()
        .expect("run lmm-cli");
    assert!(out.status.success(), "{}", stderr(&out));
}

fn penumbra_pixels(v: &serde_json::Value) -> u64 {
    v.pointer("/penumbra/pixels")
        .and_then(|p| p.as_u64())
        .expect("penumbra pixels")
}

/// The gazebo has two lights: with hard shadows (RT) every light is 0 or
/// 1 at every pixel, so there is no penumbra, yet the grey mean reads 0.5
/// wherever one light is blocked. The light-visibility AOV with
/// --per-light finds none; the grey file, many; a file whose channels
/// differ is refused as grey.
#[test]
fn per_light_visibility_finds_no_penumbra_in_hard_shadows_of_two_lights() {
    let tmp = temp_dir("per-light");
    let dir = tmp.path();
    let (grey, per_light) = (dir.join("v.exr"), dir.join("lv.exr"));
    for (aov, path) in [("visibility", &grey), ("light-visibility", &per_light)] {
        render(&[
            "scenes/paper/gazebo.toml",
            "--width",
            "48",
            "--height",
            "48",
            "--method",
            "rt",
            "--aov",
            aov,
            "--out",
            path.to_str().expect("utf8"),
        ]);
    }
    let json = |extra: &[&Path]| {
        let mut args: Vec<&Path> = vec![&grey, &grey, Path::new("--json")];
        args.extend_from_slice(extra);
        let out = lmm(&args);
        assert!(out.status.success(), "{}", stderr(&out));
        serde_json::from_str::<serde_json::Value>(&stdout(&out)).expect("JSON")
    };
    let v = json(&[
        Path::new("--reference-visibility"),
        &per_light,
        Path::new("--per-light"),
    ]);
    assert_eq!(penumbra_pixels(&v), 0, "{v}");
    assert_eq!(v["penumbra"]["per_light"], true);
    let v = json(&[Path::new("--reference-visibility"), &grey]);
    assert!(penumbra_pixels(&v) > 100, "the mean over lights: {v}");

    // Each channel of the AOV is one light's 0 or 1, the third empty.
    let img = read_image(&per_light).expect("light visibility");
    let mean = read_image(&grey).expect("visibility");
    for (p, m) in img.pixels.iter().zip(&mean.pixels) {
        assert!([p.x, p.y].iter().all(|&v| v == 0.0 || v == 1.0), "{p}");
        assert_eq!(p.z, 0.0);
        assert_eq!((p.x + p.y) / 2.0, m.x);
    }

    let out = lmm(&[
        &grey,
        &grey,
        Path::new("--reference-visibility"),
        &per_light,
    ]);
    assert!(!out.status.success());
    let err = stderr(&out);
    assert!(
        err.contains("lv.exr") && err.contains("--per-light"),
        "{err}"
    );
}

/// A PNG holds clamped, rounded sRGB and an EXR linear HDR values: their
/// difference is mostly the format's, and compare says so.
#[test]
fn a_png_against_an_exr_is_warned_about() {
    let tmp = temp_dir("formats");
    let dir = tmp.path();
    let (w, h, soft, _) = soft_and_hard();
    let (png, exr, exr2) = (dir.join("a.png"), dir.join("b.exr"), dir.join("c.exr"));
    write_exr(&exr, w, h, soft.clone());
    write_exr(&exr2, w, h, soft.clone());
    write_frame(
        &Frame::full(w, h, soft, vec![0.0; (w * h) as usize]),
        Aov::Color,
        &png,
    )
    .expect("write png");
    let out = lmm(&[&png, &exr]);
    assert!(out.status.success(), "{}", stderr(&out));
    let err = stderr(&out);
    assert!(
        err.contains("a.png is PNG but") && err.contains("is EXR"),
        "{err}"
    );
    let out = lmm(&[&exr2, &exr]);
    assert!(!stderr(&out).contains("PNG"), "{}", stderr(&out));
}
