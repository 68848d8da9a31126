//! Error metrics through the image files the renderer writes: EXR round
//! trips exactly, so the numbers must equal hand-computed ones; and the
//! penumbra region exposes a hard shadow that the whole-image PSNR hides,
//! and is per light on a scene with several.

use std::path::Path;

use glam::Vec3;
use lightmesh_tests::TempDir;
use shading::metrics::{self, Plane};
use shading::output::{read_image, write_frame, Aov};
use shading::pipeline::{
    make_visibility, prepare_scene, render_prepared, Method, NoProgress, RenderJob,
};
use shading::render::Frame;

fn write_rgb(path: &Path, width: u32, height: u32, pixels: Vec<Vec3>) {
    let n = pixels.len();
    write_frame(
        &Frame::full(width, height, pixels, vec![0.0; n]),
        Aov::Color,
        path,
    )
    .expect("write");
}

fn write_visibility(path: &Path, width: u32, height: u32, visibility: Vec<f32>) {
    let n = visibility.len();
    write_frame(
        &Frame::full(width, height, vec![Vec3::ZERO; n], visibility),
        Aov::Visibility,
        path,
    )
    .expect("write");
}

/// Grey values of a visibility image read back (all channels are equal).
fn grey_of(path: &Path) -> (usize, usize, Vec<f32>) {
    let img = read_image(path).expect("read");
    for p in &img.pixels {
        assert!(p.x == p.y && p.y == p.z, "visibility is grey");
    }
    let v = img.pixels.iter().map(|p| p.x).collect();
    (img.width as usize, img.height as usize, v)
}

#[test]
fn exr_round_trip_gives_hand_computed_metrics() {
    let tmp = TempDir::new("metrics-round-trip");
    let dir = tmp.root();
    let (w, h) = (4u32, 4u32);
    let reference: Vec<Vec3> = (0..16).map(|k| Vec3::splat(k as f32 / 16.0)).collect();
    let mut image = reference.clone();
    // Two channel errors, both exact in binary: +0.5 in red, -0.25 in blue.
    image[5].x += 0.5;
    image[10].z -= 0.25;
    let (a_path, b_path) = (dir.join("a.exr"), dir.join("b.exr"));
    write_rgb(&a_path, w, h, image.clone());
    write_rgb(&b_path, w, h, reference.clone());
    let a = read_image(&a_path).expect("read a");
    let b = read_image(&b_path).expect("read b");
    assert_eq!(a.pixels, image, "EXR round trip is exact");
    assert_eq!(b.pixels, reference);
    let (av, bv) = (
        metrics::rgb_values(&a.pixels),
        metrics::rgb_values(&b.pixels),
    );
    let m = metrics::compare(
        &Plane::rgb(4, 4, &av).expect("plane"),
        &Plane::rgb(4, 4, &bv).expect("plane"),
    )
    .expect("metrics");
    // 16 pixels x 3 channels = 48 samples, two of them wrong.
    let samples = 48.0f64;
    let rmse = ((0.5f64 * 0.5 + 0.25 * 0.25) / samples).sqrt();
    assert!((m.rmse - rmse).abs() < 1e-12, "{} vs {rmse}", m.rmse);
    assert!((m.psnr_db - (-20.0 * rmse.log10())).abs() < 1e-9);
    assert!((m.mean_abs - 0.75 / samples).abs() < 1e-12);
    assert_eq!(m.max_abs, 0.5);
    // Nearest rank ceil(0.99 * 48) = 48: the largest error.
    assert_eq!(m.p99_abs, 0.5);
    assert_eq!(m.pixels, 16);
    assert_eq!(m.ssim, None, "4x4 is smaller than the 11x11 SSIM window");
}

#[test]
fn hard_shadow_passes_whole_image_psnr_but_fails_in_the_penumbra() {
    let tmp = TempDir::new("metrics-penumbra");
    let dir = tmp.root();
    let (w, h) = (256usize, 256usize);
    // Soft reference: visibility rises linearly over the 8 columns 124..132
    // (pixel centres at (i + 0.5) / 8); the hard shadow steps at column 128.
    let soft = |x: usize| ((x as f32 - 124.0 + 0.5) / 8.0).clamp(0.0, 1.0);
    let hard = |x: usize| if x >= 128 { 1.0 } else { 0.0 };
    let reference: Vec<f32> = (0..w * h).map(|k| soft(k % w)).collect();
    let image: Vec<f32> = (0..w * h).map(|k| hard(k % w)).collect();
    let (ref_path, img_path) = (dir.join("soft.exr"), dir.join("hard.exr"));
    write_visibility(&ref_path, w as u32, h as u32, reference);
    write_visibility(&img_path, w as u32, h as u32, image);
    let (_, _, reference) = grey_of(&ref_path);
    let (_, _, image) = grey_of(&img_path);

    let mask = metrics::penumbra_mask(&reference, 0.02, 0.98);
    assert_eq!(
        mask.iter().filter(|&&m| m).count(),
        8 * h,
        "the ramp columns"
    );
    let (a, b) = (
        Plane::grey(w, h, &image).expect("plane"),
        Plane::grey(w, h, &reference).expect("plane"),
    );
    let whole = metrics::compare(&a, &b).expect("whole");
    let penumbra = metrics::compare_masked(&a, &b, &mask)
        .expect("penumbra")
        .expect("a non-empty mask");

    // Errors per ramp column: 1/16, 3/16, 5/16, 7/16, each twice.
    let sum_sq: f64 = [1.0f64, 3.0, 5.0, 7.0]
        .iter()
        .map(|e| 2.0 * (e / 16.0).powi(2))
        .sum();
    let whole_mse = sum_sq * h as f64 / (w * h) as f64;
    let penumbra_mse = sum_sq / 8.0;
    assert!((whole.rmse - whole_mse.sqrt()).abs() < 1e-12);
    assert!((penumbra.rmse - penumbra_mse.sqrt()).abs() < 1e-12);
    assert!((whole.psnr_db - 10.0 * (1.0 / whole_mse).log10()).abs() < 1e-9);
    assert!((penumbra.psnr_db - 10.0 * (1.0 / penumbra_mse).log10()).abs() < 1e-9);
    assert_eq!(penumbra.max_abs, 7.0 / 16.0);
    assert_eq!(penumbra.pixels, 8 * h);
    assert!(
        penumbra.psnr_db < whole.psnr_db - 10.0,
        "penumbra {:.2} dB vs whole {:.2} dB",
        penumbra.psnr_db,
        whole.psnr_db
    );
    let (ws, ps) = (whole.ssim.expect("ssim"), penumbra.ssim.expect("ssim"));
    assert!(
        ps < ws,
        "SSIM inside the penumbra {ps} below the whole {ws}"
    );
}

/// A 16-bit PNG is decoded at its full precision (it was cut to 8 bits
/// first: every value below 1/510 read as black), and an alpha channel
/// that is not opaque everywhere is refused, naming the file.
#[test]
fn sixteen_bit_pngs_keep_their_precision_and_transparency_is_refused() {
    let tmp = TempDir::new("metrics-png16");
    let dir = tmp.root();
    let values: [u16; 4] = [0, 100, 40_000, 65_535];
    let rgb: Vec<u16> = values
        .iter()
        .flat_map(|&v| [v, v / 2, 65_535 - v])
        .collect();
    let path = dir.join("deep.png");
    image::ImageBuffer::<image::Rgb<u16>, _>::from_raw(2, 2, rgb.clone())
        .expect("buffer")
        .save(&path)
        .expect("write 16-bit png");
    let img = read_image(&path).expect("read 16-bit png");
    // The sRGB decode, by its formula in f64: an independent reference.
    let decode = |v: u16| {
        let s = f64::from(v) / 65_535.0;
        if s <= 0.040_45 {
            s / 12.92
        } else {
            ((s + 0.055) / 1.055).powf(2.4)
        }
    };
    let got: Vec<f32> = img.pixels.iter().flat_map(|p| p.to_array()).collect();
    for (g, &v) in got.iter().zip(&rgb) {
        assert!((f64::from(*g) - decode(v)).abs() <= 1e-6, "{v}: {g}");
    }
    assert!(got[3] > 0.0, "100/65535 is not black");

    let rgba = |alpha: u8| -> Vec<u8> { (0..4).flat_map(|k| [40 * k, 80, 120, alpha]).collect() };
    let opaque = dir.join("opaque.png");
    image::RgbaImage::from_raw(2, 2, rgba(255))
        .expect("buffer")
        .save(&opaque)
        .expect("write");
    let img = read_image(&opaque).expect("an opaque alpha channel is fine");
    assert_eq!(
        img.pixels[1],
        Vec3::from_array([40, 80, 120].map(shading::output::srgb8_to_linear))
    );
    let clear = dir.join("clear.png");
    image::RgbaImage::from_raw(2, 2, rgba(128))
        .expect("buffer")
        .save(&clear)
        .expect("write");
    let e = read_image(&clear)
        .expect_err("transparent pixels")
        .to_string();
    assert!(e.contains("clear.png") && e.contains("transparent"), "{e}");
}

/// Two lights over the box: the ground sees one, the other or both, so
/// the mean over lights takes 0.5 on whole regions that are no penumbra.
fn two_light_render(method: Method) -> Frame {
    let mut scene = lightmesh_tests::box_over_ground((48, 36));
    let first = scene.lights[0].clone();
    scene.lights.push(shading::PointLight {
        name: "second".into(),
        position: Vec3::new(-2.5, 3.5, 0.5),
        ..first
    });
    let mut job = RenderJob::new("two-lights");
    job.method = method;
    job.light_visibility = true;
    let prepared = prepare_scene(scene, &job).expect("prepare");
    let vis = make_visibility(method, &prepared).expect("visibility");
    render_prepared(&prepared, &vis, &NoProgress).0
}

fn penumbra_pixels(frame: &Frame) -> (usize, usize) {
    let count = |m: Vec<bool>| m.iter().filter(|&&p| p).count();
    let per_light = metrics::penumbra_mask_per_light(
        &frame.light_visibility,
        frame.visibility.len(),
        0.02,
        0.98,
    )
    .expect("one value per light and pixel");
    let mean = metrics::penumbra_mask(&frame.visibility, 0.02, 0.98);
    (count(per_light), count(mean))
}

/// The penumbra is per light: hard shadows from two lights have none,
/// though their mean visibility is 0.5 wherever one light is blocked;
/// soft shadows from the same lights do.
#[test]
fn hard_shadows_of_two_lights_have_no_penumbra_and_soft_ones_do() {
    let hard = two_light_render(Method::Rt);
    assert_eq!(hard.lights, 2);
    // Each light's value is one shadow ray's answer: 0 or 1, and their
    // mean is the visibility buffer.
    for (k, v) in hard.light_visibility.chunks_exact(2).enumerate() {
        assert!(v.iter().all(|&v| v == 0.0 || v == 1.0), "pixel {k}: {v:?}");
        assert_eq!((v[0] + v[1]) / 2.0, hard.visibility[k], "pixel {k}");
    }
    let (per_light, mean) = penumbra_pixels(&hard);
    assert_eq!(per_light, 0, "hard shadows have no penumbra");
    assert!(
        mean > 100,
        "the mean reads one lit light of two as 0.5 ({mean} pixels)"
    );

    let soft = two_light_render(Method::LmmLimit {
        cc: 40,
        ki: 2.0,
        samples: 64,
    });
    let (per_light, _) = penumbra_pixels(&soft);
    assert!(
        per_light > 20,
        "soft shadows have penumbrae ({per_light} pixels)"
    );
    for (k, v) in soft.light_visibility.chunks_exact(2).enumerate() {
        assert!(((v[0] + v[1]) / 2.0 - soft.visibility[k]).abs() < 1e-6);
    }
}

/// NaN is below nothing, so an opacity test `alpha < 1` lets it through:
/// an EXR with a NaN alpha is refused, naming the file.
#[test]
fn a_nan_alpha_is_refused_naming_the_file() {
    let tmp = TempDir::new("metrics-nan-alpha");
    let dir = tmp.root();
    let write = |name: &str, alpha: f32| {
        let path = dir.join(name);
        let data: Vec<f32> = (0..4)
            .flat_map(|k| [0.1 * k as f32, 0.2, 0.3, alpha])
            .collect();
        image::Rgba32FImage::from_raw(2, 2, data)
            .expect("buffer")
            .save(&path)
            .expect("write rgba exr");
        path
    };
    let fine = write("opaque.exr", 1.0);
    assert!(read_image(&fine).is_ok(), "an opaque alpha is fine");
    let bad = write("nan-alpha.exr", f32::NAN);
    let e = read_image(&bad).expect_err("NaN alpha").to_string();
    assert!(e.contains("nan-alpha.exr") && e.contains("alpha"), "{e}");
}
