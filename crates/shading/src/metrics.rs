//! Error metrics between an image and its reference, over the whole image or
//! inside a mask (the penumbra region), and an error heat map.
//!
//! Conventions (see `docs/metrics.md`):
//! - Images are linear. RGB is compared per channel: RMSE, mean, max and p99
//!   run over every channel value of the pixels counted, so an RGB pixel adds
//!   three samples. SSIM runs on one grey plane: the value itself for grey
//!   buffers, the Rec. 709 luminance `0.2126 R + 0.7152 G + 0.0722 B` for RGB.
//! - PSNR uses the peak [`PSNR_PEAK`] = 1.0 for every buffer: linear white
//!   and a fully visible light are both 1.0, and a fixed peak keeps numbers
//!   comparable between images (the reference's maximum would let one
//!   highlight move every PSNR). Identical images have infinite PSNR,
//!   serialised as the string `"inf"` (JSON has no infinity, and `null`
//!   already means "not computed", as for SSIM).
//! - p99 is the nearest-rank 99th percentile of the absolute errors.
//! - SSIM is Wang et al. (2004): an 11x11 Gaussian window with sigma 1.5,
//!   K1 = 0.01, K2 = 0.03, dynamic range L = [`PSNR_PEAK`], averaged over the
//!   window centres whose window lies inside the image.

use geometry::Vec3;
use serde::Serialize;

/// Peak signal of PSNR and dynamic range of SSIM, for every buffer.
pub const PSNR_PEAK: f64 = 1.0;

/// Side of the SSIM window, in pixels.
pub const SSIM_WINDOW: usize = 11;
const SSIM_SIGMA: f64 = 1.5;
const SSIM_K1: f64 = 0.01;
const SSIM_K2: f64 = 0.03;

/// Top colours of the heat map: matplotlib's "inferno" (perceptually
/// uniform, black for no error) sampled at 17 evenly spaced points in sRGB
/// bytes; values between two entries are interpolated linearly.
const INFERNO: [[u8; 3]; 17] = [
    [0, 0, 4],
    [11, 7, 36],
    [33, 12, 74],
    [61, 9, 101],
    [87, 16, 110],
    [113, 25, 110],
    [138, 34, 106],
    [163, 44, 97],
    [188, 55, 84],
    [208, 69, 69],
    [227, 89, 51],
    [241, 113, 31],
    [249, 140, 10],
    [252, 170, 15],
    [249, 201, 50],
    [242, 232, 101],
    [252, 255, 164],
];

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum MetricsError {
    #[error("size mismatch: the image is {image} but the reference is {reference}")]
    SizeMismatch { image: Size, reference: Size },
    #[error("a {size} buffer needs {expected} values, got {got}")]
    BadLength {
        size: Size,
        expected: usize,
        got: usize,
    },
    #[error("the mask has {mask} entries but the images have {pixels} pixels")]
    MaskLength { mask: usize, pixels: usize },
    #[error("the {side} has a non-finite value {value} at pixel ({x}, {y})")]
    NonFinite {
        side: &'static str,
        value: f32,
        x: usize,
        y: usize,
    },
    #[error("{values} per-light visibility values do not divide among {pixels} pixels")]
    LightLength { values: usize, pixels: usize },
    #[error("the heat-map scale must be positive and finite, got {0}")]
    BadScale(f32),
    #[error("the image is empty ({0})")]
    Empty(Size),
}

/// Values per pixel of a [`Plane`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Channels {
    Grey,
    Rgb,
}

impl Channels {
    pub fn count(self) -> usize {
        match self {
            Channels::Grey => 1,
            Channels::Rgb => 3,
        }
    }
}

/// The shape of a buffer, for error messages.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Size {
    pub width: usize,
    pub height: usize,
    pub channels: Channels,
}

impl std::fmt::Display for Size {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let c = match self.channels {
            Channels::Grey => "grey",
            Channels::Rgb => "RGB",
        };
        write!(f, "{}x{} {c}", self.width, self.height)
    }
}

/// A borrowed image: row-major pixels, each `channels` consecutive values.
#[derive(Clone, Copy, Debug)]
pub struct Plane<'a> {
    size: Size,
    values: &'a [f32],
}

impl<'a> Plane<'a> {
    pub fn new(
        width: usize,
        height: usize,
        channels: Channels,
        values: &'a [f32],
    ) -> Result<Self, MetricsError> {
        let size = Size {
            width,
            height,
            channels,
        };
        if width == 0 || height == 0 {
            return Err(MetricsError::Empty(size));
        }
        let expected = width * height * channels.count();
        if values.len() != expected {
            return Err(MetricsError::BadLength {
                size,
                expected,
                got: values.len(),
            });
        }
        Ok(Plane { size, values })
    }

    pub fn grey(width: usize, height: usize, values: &'a [f32]) -> Result<Self, MetricsError> {
        Self::new(width, height, Channels::Grey, values)
    }

    /// `values` as laid out by [`rgb_values`].
    pub fn rgb(width: usize, height: usize, values: &'a [f32]) -> Result<Self, MetricsError> {
        Self::new(width, height, Channels::Rgb, values)
    }

    pub fn size(&self) -> Size {
        self.size
    }

    pub fn pixels(&self) -> usize {
        self.size.width * self.size.height
    }

    fn pixel(&self, k: usize) -> &[f32] {
        let c = self.size.channels.count();
        &self.values[k * c..(k + 1) * c]
    }

    /// The grey plane SSIM works on.
    fn grey_values(&self) -> Vec<f64> {
        match self.size.channels {
            Channels::Grey => self.values.iter().map(|&v| f64::from(v)).collect(),
            Channels::Rgb => self
                .values
                .chunks_exact(3)
                .map(|p| {
                    0.2126 * f64::from(p[0]) + 0.7152 * f64::from(p[1]) + 0.0722 * f64::from(p[2])
                })
                .collect(),
        }
    }

    fn check_finite(&self, side: &'static str) -> Result<(), MetricsError> {
        let c = self.size.channels.count();
        match self.values.iter().position(|v| !v.is_finite()) {
            None => Ok(()),
            Some(i) => Err(MetricsError::NonFinite {
                side,
                value: self.values[i],
                x: (i / c) % self.size.width,
                y: (i / c) / self.size.width,
            }),
        }
    }
}

/// Flattens RGB pixels to the channel values a [`Plane::rgb`] borrows.
pub fn rgb_values(pixels: &[Vec3]) -> Vec<f32> {
    pixels.iter().flat_map(|p| p.to_array()).collect()
}

/// Error of an image against its reference over a set of pixels.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Metrics {
    /// Root of the mean squared difference over channel values.
    pub rmse: f64,
    /// `20 log10(PSNR_PEAK / rmse)`; infinite (JSON `"inf"`) when rmse is 0.
    #[serde(serialize_with = "finite_or_inf")]
    pub psnr_db: f64,
    /// Largest absolute difference of a channel value.
    pub max_abs: f64,
    /// Nearest-rank 99th percentile of the absolute differences.
    pub p99_abs: f64,
    /// Mean absolute difference.
    pub mean_abs: f64,
    /// Mean SSIM over the window centres among the pixels counted; `None`
    /// when the image is smaller than the window or no centre is counted.
    pub ssim: Option<f64>,
    /// Pixels counted (not channel values).
    pub pixels: usize,
}

/// A number as itself, or a non-finite one as its name (`"inf"`): serde_json
/// would write `null`, which reads as "no value".
fn finite_or_inf<S: serde::Serializer>(x: &f64, s: S) -> Result<S::Ok, S::Error> {
    if x.is_finite() {
        s.serialize_f64(*x)
    } else {
        s.collect_str(x)
    }
}

/// Metrics over the whole image.
pub fn compare(image: &Plane, reference: &Plane) -> Result<Metrics, MetricsError> {
    let all = vec![true; image.pixels()];
    // A plane is never empty, so a full mask always yields metrics.
    compare_masked(image, reference, &all)?.ok_or(MetricsError::Empty(image.size))
}

/// Metrics over the pixels where `mask` is true; `None` when it selects none.
pub fn compare_masked(
    image: &Plane,
    reference: &Plane,
    mask: &[bool],
) -> Result<Option<Metrics>, MetricsError> {
    let _span = tracing::debug_span!("compare_images", pixels = image.pixels()).entered();
    check_pair(image, reference)?;
    if mask.len() != image.pixels() {
        return Err(MetricsError::MaskLength {
            mask: mask.len(),
            pixels: image.pixels(),
        });
    }
    let mut errors: Vec<f32> = Vec::new();
    let mut sum_sq = 0.0f64;
    let mut sum_abs = 0.0f64;
    let mut pixels = 0usize;
    for k in (0..mask.len()).filter(|&k| mask[k]) {
        pixels += 1;
        for (&a, &b) in image.pixel(k).iter().zip(reference.pixel(k)) {
            let d = f64::from(a) - f64::from(b);
            sum_sq += d * d;
            sum_abs += d.abs();
            errors.push((a - b).abs());
        }
    }
    if pixels == 0 {
        return Ok(None);
    }
    let n = errors.len() as f64;
    let rmse = (sum_sq / n).sqrt();
    let max_abs = errors.iter().copied().fold(0.0f32, f32::max);
    Ok(Some(Metrics {
        rmse,
        psnr_db: psnr_db(rmse),
        max_abs: f64::from(max_abs),
        p99_abs: f64::from(percentile_nearest_rank(&mut errors, 99)),
        mean_abs: sum_abs / n,
        ssim: mean_ssim(image, reference, mask),
        pixels,
    }))
}

/// PSNR in decibels for an RMSE, with peak [`PSNR_PEAK`].
pub fn psnr_db(rmse: f64) -> f64 {
    if rmse == 0.0 {
        f64::INFINITY
    } else {
        20.0 * (PSNR_PEAK / rmse).log10()
    }
}

/// The penumbra region of a reference visibility buffer: pixels whose
/// visibility lies strictly between `lo` and `hi` (neither fully lit nor
/// fully shadowed).
pub fn penumbra_mask(reference_visibility: &[f32], lo: f32, hi: f32) -> Vec<bool> {
    reference_visibility
        .iter()
        .map(|&v| lo < v && v < hi)
        .collect()
}

/// The penumbra region of a scene with several lights: pixels where some
/// light's visibility lies strictly between `lo` and `hi`. `per_light`
/// holds the same number of values for each of `pixels` pixels (one per
/// light, as in `Frame::light_visibility`, or the channels of a
/// light-visibility image); a light behind the surface reads 0 and is
/// never penumbra there. The mean over lights would not do: a pixel lit by
/// one light and shadowed from the other reads 0.5, a hard edge.
pub fn penumbra_mask_per_light(
    per_light: &[f32],
    pixels: usize,
    lo: f32,
    hi: f32,
) -> Result<Vec<bool>, MetricsError> {
    let bad = || MetricsError::LightLength {
        values: per_light.len(),
        pixels,
    };
    if pixels == 0 {
        return if per_light.is_empty() {
            Ok(Vec::new())
        } else {
            Err(bad())
        };
    }
    if per_light.len() % pixels != 0 {
        return Err(bad());
    }
    let lights = per_light.len() / pixels;
    if lights == 0 {
        return Ok(vec![false; pixels]);
    }
    Ok(per_light
        .chunks_exact(lights)
        .map(|v| v.iter().any(|&v| lo < v && v < hi))
        .collect())
}

/// Heat map of the absolute error per pixel (the largest over channels),
/// mapped through inferno: 0 is black-violet, `scale` and above the top
/// (pale yellow) colour. Row-major sRGB bytes, for a PNG.
pub fn error_heatmap(
    image: &Plane,
    reference: &Plane,
    scale: f32,
) -> Result<Vec<[u8; 3]>, MetricsError> {
    if !(scale.is_finite() && scale > 0.0) {
        return Err(MetricsError::BadScale(scale));
    }
    check_pair(image, reference)?;
    Ok((0..image.pixels())
        .map(|k| {
            let e = image
                .pixel(k)
                .iter()
                .zip(reference.pixel(k))
                .map(|(a, b)| (a - b).abs())
                .fold(0.0f32, f32::max);
            inferno(e / scale)
        })
        .collect())
}

/// The colour map at `t` in [0, 1] (clamped).
fn inferno(t: f32) -> [u8; 3] {
    let x = t.clamp(0.0, 1.0) * (INFERNO.len() - 1) as f32;
    let i = (x as usize).min(INFERNO.len() - 2);
    let f = x - i as f32;
    let (a, b) = (INFERNO[i], INFERNO[i + 1]);
    std::array::from_fn(|c| {
        (f32::from(a[c]) + f * (f32::from(b[c]) - f32::from(a[c]))).round() as u8
    })
}

fn check_pair(image: &Plane, reference: &Plane) -> Result<(), MetricsError> {
    if image.size != reference.size {
        return Err(MetricsError::SizeMismatch {
            image: image.size,
            reference: reference.size,
        });
    }
    image.check_finite("image")?;
    reference.check_finite("reference")
}

/// The nearest-rank percentile: the smallest value with at least `p`% of
/// the values at or below it. `values` must be non-empty; it is reordered.
fn percentile_nearest_rank(values: &mut [f32], p: usize) -> f32 {
    let rank = (p * values.len()).div_ceil(100).max(1);
    let (_, v, _) = values.select_nth_unstable_by(rank - 1, f32::total_cmp);
    *v
}

/// Mean of the SSIM map over the masked window centres.
fn mean_ssim(image: &Plane, reference: &Plane, mask: &[bool]) -> Option<f64> {
    let Size { width, height, .. } = image.size;
    let map = ssim_map(
        &image.grey_values(),
        &reference.grey_values(),
        width,
        height,
    )?;
    let r = SSIM_WINDOW / 2;
    let inner_w = width - 2 * r;
    let (sum, count) = map
        .iter()
        .enumerate()
        .filter(|(i, _)| mask[(i / inner_w + r) * width + i % inner_w + r])
        .fold((0.0, 0usize), |(s, n), (_, &v)| (s + v, n + 1));
    (count > 0).then(|| sum / count as f64)
}

/// SSIM at every centre whose window lies inside the image, row-major over
/// the `(width - 10) x (height - 10)` centres; `None` if there is none.
fn ssim_map(a: &[f64], b: &[f64], width: usize, height: usize) -> Option<Vec<f64>> {
    if width < SSIM_WINDOW || height < SSIM_WINDOW {
        return None;
    }
    let g = gaussian_window();
    let products: [Vec<f64>; 5] = [
        a.to_vec(),
        b.to_vec(),
        a.iter().map(|x| x * x).collect(),
        b.iter().map(|x| x * x).collect(),
        a.iter().zip(b).map(|(x, y)| x * y).collect(),
    ];
    let [mu_a, mu_b, aa, bb, ab] = products.map(|p| filter_valid(&p, width, height, &g));
    let c1 = (SSIM_K1 * PSNR_PEAK).powi(2);
    let c2 = (SSIM_K2 * PSNR_PEAK).powi(2);
    Some(
        (0..mu_a.len())
            .map(|i| {
                let (ma, mb) = (mu_a[i], mu_b[i]);
                let var_a = aa[i] - ma * ma;
                let var_b = bb[i] - mb * mb;
                let cov = ab[i] - ma * mb;
                ((2.0 * ma * mb + c1) * (2.0 * cov + c2))
                    / ((ma * ma + mb * mb + c1) * (var_a + var_b + c2))
            })
            .collect(),
    )
}

/// The normalised 1D Gaussian whose outer product is the SSIM window.
fn gaussian_window() -> [f64; SSIM_WINDOW] {
    let r = (SSIM_WINDOW / 2) as f64;
    let mut g: [f64; SSIM_WINDOW] = std::array::from_fn(|i| {
        (-((i as f64 - r).powi(2)) / (2.0 * SSIM_SIGMA * SSIM_SIGMA)).exp()
    });
    let sum: f64 = g.iter().sum();
    g.iter_mut().for_each(|v| *v /= sum);
    g
}

/// Separable filtering of `p` by `g` x `g`, keeping only positions where the
/// window fits.
fn filter_valid(p: &[f64], width: usize, height: usize, g: &[f64]) -> Vec<f64> {
    let n = g.len();
    let (w, h) = (width + 1 - n, height + 1 - n);
    let mut rows = vec![0.0; w * height];
    for y in 0..height {
        let line = &p[y * width..(y + 1) * width];
        for x in 0..w {
            rows[y * w + x] = line[x..x + n].iter().zip(g).map(|(v, k)| v * k).sum();
        }
    }
    let mut out = vec![0.0; w * h];
    for y in 0..h {
        for x in 0..w {
            out[y * w + x] = (0..n).map(|k| rows[(y + k) * w + x] * g[k]).sum();
        }
    }
    out
}

#[cfg(test)]
#[allow(clippy::unwrap_used)] // Tests may unwrap: a panic is a failure.
mod tests {
    use super::*;

    fn grey(w: usize, h: usize, v: &[f32]) -> Plane<'_> {
        Plane::grey(w, h, v).unwrap()
    }

    /// A deterministic pseudo-random sequence in [0, 1) (an LCG), so the
    /// tests need no random crate state.
    fn noise(n: usize, seed: u64) -> Vec<f32> {
        let mut s = seed;
        (0..n)
            .map(|_| {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (s >> 40) as f32 / (1u64 << 24) as f32
            })
            .collect()
    }

    #[test]
    fn one_unit_error_in_four_pixels() {
        let a = [0.0, 0.0, 0.0, 1.0];
        let b = [0.0; 4];
        let m = compare(&grey(2, 2, &a), &grey(2, 2, &b)).unwrap();
        assert_eq!(m.rmse, 0.5);
        assert!((m.psnr_db - 20.0 * 2.0f64.log10()).abs() < 1e-12);
        assert!((m.psnr_db - 6.0206).abs() < 1e-4);
        assert_eq!(m.max_abs, 1.0);
        assert_eq!(m.mean_abs, 0.25);
        // Nearest rank ceil(0.99 * 4) = 4: the largest error.
        assert_eq!(m.p99_abs, 1.0);
        assert_eq!(m.pixels, 4);
        assert_eq!(m.ssim, None, "2x2 is smaller than the SSIM window");
    }

    #[test]
    fn rgb_counts_every_channel() {
        // Two pixels, one channel off by 0.3: 1 of 6 samples.
        let a = rgb_values(&[Vec3::new(0.5, 0.5, 0.5), Vec3::new(0.2, 0.5, 0.1)]);
        let b = rgb_values(&[Vec3::new(0.5, 0.5, 0.5), Vec3::new(0.2, 0.8, 0.1)]);
        let m = compare(
            &Plane::rgb(2, 1, &a).unwrap(),
            &Plane::rgb(2, 1, &b).unwrap(),
        )
        .unwrap();
        let d = f64::from(0.5f32) - f64::from(0.8f32);
        assert!((m.rmse - (d * d / 6.0).sqrt()).abs() < 1e-12);
        assert!((m.mean_abs - d.abs() / 6.0).abs() < 1e-12);
        assert_eq!(m.pixels, 2);
    }

    #[test]
    fn identical_images_have_infinite_psnr() {
        let a = noise(16, 1);
        let m = compare(&grey(4, 4, &a), &grey(4, 4, &a)).unwrap();
        assert_eq!(m.rmse, 0.0);
        assert_eq!(m.psnr_db, f64::INFINITY);
        assert_eq!(m.max_abs, 0.0);
        assert_eq!(m.p99_abs, 0.0);
    }

    #[test]
    fn p99_is_the_nearest_rank() {
        let mut v: Vec<f32> = (1..=100).rev().map(|i| i as f32).collect();
        assert_eq!(percentile_nearest_rank(&mut v, 99), 99.0);
        let mut v: Vec<f32> = (1..=1000).map(|i| i as f32).collect();
        assert_eq!(percentile_nearest_rank(&mut v, 99), 990.0);
        let mut v = vec![7.0f32];
        assert_eq!(percentile_nearest_rank(&mut v, 99), 7.0);
        // Through compare: errors 1..=100 against zeros.
        let a: Vec<f32> = (1..=100).map(|i| i as f32 / 100.0).collect();
        let m = compare(&grey(10, 10, &a), &grey(10, 10, &[0.0; 100])).unwrap();
        assert_eq!(m.p99_abs, f64::from(0.99f32));
        assert_eq!(m.max_abs, 1.0);
    }

    #[test]
    fn penumbra_mask_is_strict() {
        let v = [0.0, 0.02, 0.03, 0.5, 0.97, 0.98, 1.0, 2.0];
        assert_eq!(
            penumbra_mask(&v, 0.02, 0.98),
            [false, false, true, true, true, false, false, false]
        );
    }

    /// Two lights: lit by one and shadowed from the other (0.5 on average)
    /// is no penumbra; a soft edge of either light is.
    #[test]
    fn the_per_light_mask_asks_each_light() {
        let v = [1.0, 0.0, 0.0, 1.0, 1.0, 0.5, 0.01, 1.0, 0.0, 0.0];
        assert_eq!(
            penumbra_mask_per_light(&v, 5, 0.02, 0.98),
            Ok(vec![false, false, true, false, false])
        );
        assert_eq!(
            penumbra_mask_per_light(&[], 3, 0.02, 0.98),
            Ok(vec![false; 3])
        );
        assert_eq!(
            penumbra_mask_per_light(&[0.5; 7], 3, 0.02, 0.98),
            Err(MetricsError::LightLength {
                values: 7,
                pixels: 3
            })
        );
    }

    #[test]
    fn masked_metrics_count_only_masked_pixels() {
        let a = [0.0, 1.0, 0.0, 0.5];
        let b = [0.0; 4];
        let mask = [true, false, true, true];
        let m = compare_masked(&grey(4, 1, &a), &grey(4, 1, &b), &mask)
            .unwrap()
            .unwrap();
        assert_eq!(m.pixels, 3);
        assert!((m.rmse - (0.25f64 / 3.0).sqrt()).abs() < 1e-12);
        assert_eq!(m.max_abs, 0.5);
        assert!((m.mean_abs - 0.5 / 3.0).abs() < 1e-12);
    }

    #[test]
    fn empty_mask_gives_none_not_nan() {
        let a = [0.3; 4];
        let m = compare_masked(&grey(2, 2, &a), &grey(2, 2, &[0.0; 4]), &[false; 4]).unwrap();
        assert_eq!(m, None);
    }

    #[test]
    fn mismatches_are_typed_errors_naming_both_sizes() {
        let a = [0.0; 6];
        let b = [0.0; 4];
        let err = compare(&grey(3, 2, &a), &grey(2, 2, &b)).unwrap_err();
        let msg = err.to_string();
        assert!(
            msg.contains("3x2 grey") && msg.contains("2x2 grey"),
            "{msg}"
        );
        let rgb = [0.0; 12];
        let err = compare(&grey(2, 2, &b), &Plane::rgb(2, 2, &rgb).unwrap()).unwrap_err();
        assert!(matches!(err, MetricsError::SizeMismatch { .. }), "{err}");
        assert!(matches!(
            Plane::grey(2, 2, &a),
            Err(MetricsError::BadLength {
                expected: 4,
                got: 6,
                ..
            })
        ));
        assert!(matches!(
            Plane::grey(0, 2, &[]),
            Err(MetricsError::Empty(_))
        ));
        assert_eq!(
            compare_masked(&grey(2, 2, &b), &grey(2, 2, &b), &[true; 3]),
            Err(MetricsError::MaskLength { mask: 3, pixels: 4 })
        );
        let nan = [0.0, 0.0, 0.0, f32::NAN];
        let err = compare(&grey(2, 2, &b), &grey(2, 2, &nan)).unwrap_err();
        assert!(matches!(
            err,
            MetricsError::NonFinite {
                side: "reference",
                x: 1,
                y: 1,
                ..
            }
        ));
    }

    #[test]
    fn ssim_of_an_image_with_itself_is_one() {
        let a = noise(40 * 30, 7);
        let m = compare(&grey(40, 30, &a), &grey(40, 30, &a)).unwrap();
        let s = m.ssim.unwrap();
        assert!((s - 1.0).abs() < 1e-12, "{s}");
    }

    #[test]
    fn ssim_decreases_as_noise_grows() {
        let (w, h) = (48, 40);
        let base: Vec<f32> = (0..w * h)
            .map(|k| 0.5 + 0.4 * ((k % w) as f32 / w as f32 - 0.5))
            .collect();
        let n = noise(w * h, 3);
        let mut last = 1.0;
        for amp in [0.01f32, 0.05, 0.1, 0.3] {
            let noisy: Vec<f32> = base
                .iter()
                .zip(&n)
                .map(|(b, r)| b + amp * (r - 0.5))
                .collect();
            let s = compare(&grey(w, h, &noisy), &grey(w, h, &base))
                .unwrap()
                .ssim
                .unwrap();
            assert!(s < last, "amplitude {amp}: ssim {s} not below {last}");
            last = s;
        }
        assert!(last < 0.5, "{last}");
    }

    #[test]
    fn ssim_of_two_constant_images_is_the_luminance_term() {
        // Zero variances leave (2 a b + C1) / (a^2 + b^2 + C1).
        let (a, b) = (0.2f32, 0.7f32);
        let (x, y) = (f64::from(a), f64::from(b));
        let c1 = (0.01f64).powi(2);
        let expected = (2.0 * x * y + c1) / (x * x + y * y + c1);
        let m = compare(&grey(12, 11, &[a; 132]), &grey(12, 11, &[b; 132])).unwrap();
        assert!((m.ssim.unwrap() - expected).abs() < 1e-9);
    }

    #[test]
    fn ssim_matches_a_direct_2d_window_sum() {
        let (w, h) = (14, 13);
        let a: Vec<f64> = noise(w * h, 11).into_iter().map(f64::from).collect();
        let b: Vec<f64> = noise(w * h, 12).into_iter().map(f64::from).collect();
        let map = ssim_map(&a, &b, w, h).unwrap();
        // Direct evaluation at every centre with the 2D window written out.
        let sigma2 = 2.0 * 1.5f64 * 1.5;
        let mut weights = [[0.0f64; 11]; 11];
        for (i, row) in weights.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                let (di, dj) = (i as f64 - 5.0, j as f64 - 5.0);
                *v = (-(di * di + dj * dj) / sigma2).exp();
            }
        }
        let total: f64 = weights.iter().flatten().sum();
        let (c1, c2) = (1e-4, 9e-4);
        for cy in 5..h - 5 {
            for cx in 5..w - 5 {
                let mut s = [0.0f64; 5];
                for (i, row) in weights.iter().enumerate() {
                    for (j, &weight) in row.iter().enumerate() {
                        let k = (cy + i - 5) * w + cx + j - 5;
                        let wt = weight / total;
                        s[0] += wt * a[k];
                        s[1] += wt * b[k];
                        s[2] += wt * a[k] * a[k];
                        s[3] += wt * b[k] * b[k];
                        s[4] += wt * a[k] * b[k];
                    }
                }
                let (ma, mb) = (s[0], s[1]);
                let expected = ((2.0 * ma * mb + c1) * (2.0 * (s[4] - ma * mb) + c2))
                    / ((ma * ma + mb * mb + c1) * (s[2] - ma * ma + s[3] - mb * mb + c2));
                let got = map[(cy - 5) * (w - 10) + cx - 5];
                assert!(
                    (got - expected).abs() < 1e-12,
                    "({cx}, {cy}): {got} vs {expected}"
                );
            }
        }
    }

    #[test]
    fn masked_ssim_averages_only_masked_centres() {
        // Left half identical, right half different: a mask over the left
        // centres far from the seam sees SSIM 1.
        let (w, h) = (40, 12);
        let a = noise(w * h, 5);
        let mut b = a.clone();
        for y in 0..h {
            for x in w / 2..w {
                b[y * w + x] = 1.0 - b[y * w + x];
            }
        }
        let mask: Vec<bool> = (0..w * h).map(|k| k % w < w / 2 - 5).collect();
        let m = compare_masked(&grey(w, h, &a), &grey(w, h, &b), &mask)
            .unwrap()
            .unwrap();
        assert!((m.ssim.unwrap() - 1.0).abs() < 1e-12);
        let whole = compare(&grey(w, h, &a), &grey(w, h, &b)).unwrap();
        assert!(whole.ssim.unwrap() < 0.9);
    }

    #[test]
    fn heatmap_ends_are_inferno_ends() {
        let a = [0.0, 0.25, 0.5, 0.9];
        let b = [0.0; 4];
        let map = error_heatmap(&grey(4, 1, &a), &grey(4, 1, &b), 0.5).unwrap();
        // inferno(0) = #000004, inferno(0.5) = #BC3754, inferno(1) = #FCFFA4.
        assert_eq!(map[0], [0x00, 0x00, 0x04]);
        assert_eq!(map[1], [0xBC, 0x37, 0x54]);
        assert_eq!(map[2], [0xFC, 0xFF, 0xA4]);
        assert_eq!(
            map[3],
            [0xFC, 0xFF, 0xA4],
            "errors above scale clamp to the top"
        );
        assert_eq!(
            error_heatmap(&grey(4, 1, &a), &grey(4, 1, &b), 0.0),
            Err(MetricsError::BadScale(0.0))
        );
    }

    #[test]
    fn heatmap_uses_the_largest_channel_error() {
        let a = rgb_values(&[Vec3::new(0.0, 1.0, 0.0)]);
        let b = rgb_values(&[Vec3::ZERO]);
        let map = error_heatmap(
            &Plane::rgb(1, 1, &a).unwrap(),
            &Plane::rgb(1, 1, &b).unwrap(),
            1.0,
        )
        .unwrap();
        // Inferno's top colour, #FCFFA4, written out rather than read
        // from the table under test.
        assert_eq!(map[0], [0xFC, 0xFF, 0xA4]);
    }

    #[test]
    fn inferno_brightens_monotonically() {
        // A perceptual map must rise in lightness; the sum of bytes is a
        // crude but sufficient proxy for inferno.
        let mut last = -1i32;
        for i in 0..=64 {
            let c = inferno(i as f32 / 64.0);
            let l = c.iter().map(|&v| i32::from(v)).sum::<i32>();
            assert!(l >= last, "t = {}: {l} < {last}", i as f32 / 64.0);
            last = l;
        }
    }
}
