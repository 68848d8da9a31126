//! Writing frames: 8-bit sRGB PNG, or linear OpenEXR for HDR work.

use std::path::{Path, PathBuf};

use geometry::Vec3;

use crate::render::{Frame, Region};
use crate::RenderSettings;

#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error("{path}: cannot write image: {source}")]
    Write {
        path: PathBuf,
        #[source]
        source: image::ImageError,
    },
    #[error("{path}: unknown image extension (expected .png or .exr)")]
    UnknownExtension { path: PathBuf },
    #[error("{path}: cannot read image: {source}")]
    Read {
        path: PathBuf,
        #[source]
        source: image::ImageError,
    },
    #[error("{path}: {message}")]
    Part { path: PathBuf, message: String },
    #[error(
        "{path}: the image has transparent pixels, and only colour is read: \
         flatten it onto its background first"
    )]
    Transparent { path: PathBuf },
    #[error("{path}: the image has a non-finite alpha value {value} at pixel ({x}, {y})")]
    NonFiniteAlpha {
        path: PathBuf,
        value: f32,
        x: u32,
        y: u32,
    },
    #[error(
        "{path}: the light-visibility AOV holds one light a channel, at most \
         {LIGHT_CHANNELS}, but the scene has {lights} lights: render a scene \
         file with fewer lights"
    )]
    TooManyLights { path: PathBuf, lights: usize },
    #[error(
        "{path}: the frame has no per-light visibility to write (render with \
         RenderJob::light_visibility or the light-visibility AOV)"
    )]
    NoLightVisibility { path: PathBuf },
    #[error("{path}: cannot write image: {dir} is not an existing directory")]
    NoDirectory { path: PathBuf, dir: PathBuf },
}

/// A linear-RGB image read back from a file.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    pub width: u32,
    pub height: u32,
    pub pixels: Vec<Vec3>,
}

/// Reads a PNG (8- or 16-bit sRGB, converted to linear at full precision)
/// or EXR (linear) image. An alpha channel must be opaque everywhere:
/// colour over a transparent pixel is not what anyone sees, and
/// compositing it onto a guessed background would make the numbers up.
pub fn read_image(path: &Path) -> Result<Image, OutputError> {
    // The image crate's own message quotes the extension oddly and lists
    // formats lightmesh does not write.
    ImageFormat::of(path)?;
    let err = |source| OutputError::Read {
        path: path.to_path_buf(),
        source,
    };
    let img = image::open(path).map_err(err)?;
    let (width, height) = (img.width(), img.height());
    let color = img.color();
    if color.has_alpha() {
        // A NaN compares false with 1.0: it must be refused before the
        // opacity test, or it would pass for opaque.
        let rgba = img.to_rgba32f();
        if let Some((x, y, p)) = rgba
            .enumerate_pixels()
            .find(|(_, _, p)| !p.0[3].is_finite())
        {
            return Err(OutputError::NonFiniteAlpha {
                path: path.to_path_buf(),
                value: p.0[3],
                x,
                y,
            });
        }
        if rgba.pixels().any(|p| p.0[3] < 1.0) {
            return Err(OutputError::Transparent {
                path: path.to_path_buf(),
            });
        }
    }
    let is_exr = path
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("exr"));
    let bits = color.bits_per_pixel() / u16::from(color.channel_count());
    let pixels = if is_exr {
        img.into_rgb32f()
            .pixels()
            .map(|p| Vec3::from_array(p.0))
            .collect()
    } else if bits > 8 {
        img.into_rgb16()
            .pixels()
            .map(|p| Vec3::from_array(p.0.map(|v| srgb_to_linear(f32::from(v) / 65535.0))))
            .collect()
    } else {
        img.into_rgb8()
            .pixels()
            .map(|p| Vec3::from_array(p.0.map(srgb8_to_linear)))
            .collect()
    };
    Ok(Image {
        width,
        height,
        pixels,
    })
}

/// Where a region render sits in the full image, kept next to the part's
/// image as `PART.part` (four numbers and the full size, one line) so that
/// `lmm-cli assemble` can put the parts together.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PartInfo {
    pub region: Region,
    pub full_width: u32,
    pub full_height: u32,
}

impl PartInfo {
    pub fn sidecar(image: &Path) -> PathBuf {
        let mut s = image.as_os_str().to_owned();
        s.push(".part");
        PathBuf::from(s)
    }

    pub fn write(&self, image: &Path) -> Result<(), OutputError> {
        let path = Self::sidecar(image);
        let r = self.region;
        let text = format!(
            "region {} {} {} {} of {} {}\n",
            r.x0, r.y0, r.x1, r.y1, self.full_width, self.full_height
        );
        std::fs::write(&path, text).map_err(|e| OutputError::Part {
            path,
            message: format!("cannot write: {e}"),
        })
    }

    /// Removes the sidecar of an earlier region render to `image`, which a
    /// whole image written there makes stale: assembled with other parts
    /// it would place the new image by the old region.
    pub fn remove_stale(image: &Path) -> Result<(), OutputError> {
        let path = Self::sidecar(image);
        match std::fs::remove_file(&path) {
            Ok(()) => Ok(()),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
            Err(e) => Err(OutputError::Part {
                path,
                message: format!("stale, and cannot be removed: {e}"),
            }),
        }
    }

    pub fn read(image: &Path) -> Result<PartInfo, OutputError> {
        let path = Self::sidecar(image);
        let bad = |message: String| OutputError::Part {
            path: path.clone(),
            message,
        };
        let text = std::fs::read_to_string(&path).map_err(|e| bad(format!("cannot read: {e}")))?;
        let words: Vec<&str> = text.split_whitespace().collect();
        let n: Vec<u32> = match words.as_slice() {
            ["region", a, b, c, d, "of", w, h] => [a, b, c, d, w, h]
                .iter()
                .map(|v| v.parse::<u32>())
                .collect::<Result<_, _>>()
                .map_err(|e| bad(format!("bad number: {e}")))?,
            _ => return Err(bad("expected 'region X0 Y0 X1 Y1 of W H'".into())),
        };
        let info = PartInfo {
            region: Region {
                x0: n[0],
                y0: n[1],
                x1: n[2],
                y1: n[3],
            },
            full_width: n[4],
            full_height: n[5],
        };
        let max = RenderSettings::MAX_SIDE;
        if info.full_width > max || info.full_height > max {
            return Err(bad(format!(
                "full image {}x{} is larger than {max} on a side",
                info.full_width, info.full_height
            )));
        }
        if !info.region.fits(info.full_width, info.full_height) {
            return Err(bad("region lies outside the full image".into()));
        }
        Ok(info)
    }
}

/// Joins region renders into the full image at `out`. Every pixel must be
/// covered exactly once and the parts must agree on the full size.
pub fn assemble(parts: &[PathBuf], out: &Path) -> Result<(), OutputError> {
    let _span = tracing::info_span!("assemble", parts = parts.len()).entered();
    let mut full: Option<(u32, u32, Vec<Vec3>, Vec<u8>)> = None;
    for part in parts {
        let info = PartInfo::read(part)?;
        let img = read_image(part)?;
        let bad = |message: String| OutputError::Part {
            path: part.clone(),
            message,
        };
        let r = info.region;
        if (img.width, img.height) != (r.width(), r.height()) {
            return Err(bad(format!(
                "image is {}x{} but its region is {}x{}",
                img.width,
                img.height,
                r.width(),
                r.height()
            )));
        }
        let (w, h, pixels, covered) = full.get_or_insert_with(|| {
            // Both at most 2^15 (`PartInfo::read`): no overflow.
            let n = info.full_width as usize * info.full_height as usize;
            (
                info.full_width,
                info.full_height,
                vec![Vec3::ZERO; n],
                vec![0u8; n],
            )
        });
        if (*w, *h) != (info.full_width, info.full_height) {
            return Err(bad(format!(
                "full image is {}x{} here but {}x{} in the first part",
                info.full_width, info.full_height, w, h
            )));
        }
        for y in 0..r.height() {
            for x in 0..r.width() {
                let k = (r.y0 + y) as usize * *w as usize + (r.x0 + x) as usize;
                if covered[k] != 0 {
                    return Err(bad(format!(
                        "pixel ({}, {}) is covered by two parts",
                        r.x0 + x,
                        r.y0 + y
                    )));
                }
                covered[k] = 1;
                pixels[k] = img.pixels[(y * r.width() + x) as usize];
            }
        }
    }
    let Some((w, h, pixels, covered)) = full else {
        return Err(OutputError::Part {
            path: out.to_path_buf(),
            message: "no parts given".into(),
        });
    };
    if let Some(k) = covered.iter().position(|&c| c == 0) {
        return Err(OutputError::Part {
            path: out.to_path_buf(),
            message: format!(
                "pixel ({}, {}) is not covered by any part",
                k as u32 % w,
                k as u32 / w
            ),
        });
    }
    let visibility = vec![0.0; pixels.len()];
    write_frame(&Frame::full(w, h, pixels, visibility), Aov::Color, out)
}

/// Which buffer of a frame to write.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Aov {
    /// The shaded image.
    Color,
    /// The visibility factor averaged over lights, as grey in [0, 1].
    Visibility,
    /// Each light's visibility in a channel of its own (light 0 red,
    /// 1 green, 2 blue; channels past the light count 0), for scenes of up
    /// to [`LIGHT_CHANNELS`] lights: the penumbra is per light, and the
    /// mean over lights reads a pixel lit by one light of two as 0.5.
    LightVisibility,
}

/// Lights the light-visibility AOV holds: one per colour channel.
pub const LIGHT_CHANNELS: usize = 3;

/// Whether a frame of a scene with `lights` lights can be written to `path`
/// as the light-visibility AOV.
pub fn check_light_channels(lights: usize, path: &Path) -> Result<(), OutputError> {
    if lights > LIGHT_CHANNELS {
        return Err(OutputError::TooManyLights {
            path: path.to_path_buf(),
            lights,
        });
    }
    Ok(())
}

/// The image formats [`write_frame`] writes, by the path's extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ImageFormat {
    Png,
    Exr,
}

impl ImageFormat {
    /// The format `path` names, or the error `write_frame` would give.
    pub fn of(path: &Path) -> Result<ImageFormat, OutputError> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        match ext.as_deref() {
            Some("png") => Ok(ImageFormat::Png),
            Some("exr") => Ok(ImageFormat::Exr),
            _ => Err(OutputError::UnknownExtension {
                path: path.to_path_buf(),
            }),
        }
    }
}

/// Whether [`write_frame`] can write `path`, as far as can be known
/// before the render: a known extension, in a directory that exists.
pub fn check_destination(path: &Path) -> Result<ImageFormat, OutputError> {
    let format = ImageFormat::of(path)?;
    // "spot.png" has the empty parent: the working directory.
    match path.parent() {
        Some(dir) if !dir.as_os_str().is_empty() && !dir.is_dir() => {
            Err(OutputError::NoDirectory {
                path: path.to_path_buf(),
                dir: dir.to_path_buf(),
            })
        }
        _ => Ok(format),
    }
}

/// Writes `frame` to `path`; the extension picks the format.
pub fn write_frame(frame: &Frame, aov: Aov, path: &Path) -> Result<(), OutputError> {
    let _span = tracing::info_span!("write_image", path = %path.display()).entered();
    let format = ImageFormat::of(path)?;
    let pixels: Vec<Vec3> = match aov {
        Aov::Color => frame.pixels.clone(),
        Aov::Visibility => frame.visibility.iter().map(|&v| Vec3::splat(v)).collect(),
        Aov::LightVisibility => light_channels(frame, path)?,
    };
    let err = |source| OutputError::Write {
        path: path.to_path_buf(),
        source,
    };
    match format {
        ImageFormat::Png => {
            let bytes: Vec<u8> = pixels
                .iter()
                .flat_map(|p| p.to_array().map(linear_to_srgb8))
                .collect();
            image::save_buffer(
                path,
                &bytes,
                frame.width,
                frame.height,
                image::ColorType::Rgb8,
            )
            .map_err(err)
        }
        ImageFormat::Exr => {
            let floats: Vec<f32> = pixels.iter().flat_map(|p| p.to_array()).collect();
            let img = image::Rgb32FImage::from_raw(frame.width, frame.height, floats)
                .expect("frame holds width * height pixels");
            img.save(path).map_err(err)
        }
    }
}

/// The frame's per-light visibility as colour channels.
fn light_channels(frame: &Frame, path: &Path) -> Result<Vec<Vec3>, OutputError> {
    check_light_channels(frame.lights, path)?;
    let n = frame.lights;
    let pixels = frame.visibility.len();
    if n == 0 || frame.light_visibility.len() != pixels * n {
        return Err(OutputError::NoLightVisibility {
            path: path.to_path_buf(),
        });
    }
    Ok(frame
        .light_visibility
        .chunks_exact(n)
        .map(|v| {
            let mut c = [0.0; LIGHT_CHANNELS];
            c[..n].copy_from_slice(v);
            Vec3::from_array(c)
        })
        .collect())
}

/// The sRGB transfer function, rounded to 8 bits; values outside [0, 1]
/// are clamped (no tone mapping).
///
/// Exactly `srgb8_by_formula`, read from a table of where each byte
/// starts instead of a `powf` per channel: a 1024x1024 image has 3 M
/// channels, and the `powf`s took about as long as compressing the PNG.
pub fn linear_to_srgb8(x: f32) -> u8 {
    let x = if x.is_nan() { 0.0 } else { x.clamp(0.0, 1.0) };
    let table = Srgb8Table::get();
    // x * BUCKETS truncates to a bucket whose start lies at or below x.
    let mut byte = table.bucket_start[(x * SRGB8_BUCKETS as f32) as usize];
    while byte < 255 && x >= table.byte_start[usize::from(byte)] {
        byte += 1;
    }
    byte
}

/// The sRGB transfer function by its formula, rounded to 8 bits.
fn srgb8_by_formula(x: f32) -> u8 {
    let x = if x.is_nan() { 0.0 } else { x.clamp(0.0, 1.0) };
    let s = if x <= 0.003_130_8 {
        12.92 * x
    } else {
        1.055 * x.powf(1.0 / 2.4) - 0.055
    };
    (s * 255.0 + 0.5) as u8
}

/// Buckets of [0, 1] in the table's first lookup: with the curve's
/// steepest slope (12.92 * 255 bytes per unit at 0) a bucket spans under
/// one byte, so the search after it takes a step or two.
const SRGB8_BUCKETS: usize = 4096;

struct Srgb8Table {
    /// `byte_start[k]`: the smallest value that encodes to byte k + 1.
    byte_start: [f32; 255],
    /// The byte of the largest value below bucket i's lower end (a byte
    /// no larger than that of any value in the bucket, whatever the
    /// rounding of `x * SRGB8_BUCKETS`).
    bucket_start: Box<[u8]>,
}

impl Srgb8Table {
    fn get() -> &'static Srgb8Table {
        static TABLE: std::sync::OnceLock<Srgb8Table> = std::sync::OnceLock::new();
        TABLE.get_or_init(|| {
            // Bisection over the bit patterns of [0, 1], which sort as the
            // values do; the formula is monotone there (a test checks).
            let byte_start = std::array::from_fn(|k| {
                let want = k as u8 + 1;
                let (mut lo, mut hi) = (0u32, 1.0f32.to_bits());
                while hi - lo > 1 {
                    let mid = lo + (hi - lo) / 2;
                    if srgb8_by_formula(f32::from_bits(mid)) >= want {
                        hi = mid;
                    } else {
                        lo = mid;
                    }
                }
                f32::from_bits(hi)
            });
            let bucket_start = (0..=SRGB8_BUCKETS)
                .map(|i| {
                    let below = (i.saturating_sub(1)) as f32 / SRGB8_BUCKETS as f32;
                    srgb8_by_formula(below)
                })
                .collect();
            Srgb8Table {
                byte_start,
                bucket_start,
            }
        })
    }
}

/// Writes an image given as sRGB bytes (a heat map) through
/// [`write_frame`], which takes linear values: decoding each byte to linear
/// and re-encoding it is exact (`srgb_round_trips_every_byte`), so the file
/// holds exactly these bytes.
pub fn write_srgb8(
    map: &[[u8; 3]],
    width: u32,
    height: u32,
    path: &Path,
) -> Result<(), OutputError> {
    let pixels: Vec<Vec3> = map
        .iter()
        .map(|c| Vec3::from_array(c.map(srgb8_to_linear)))
        .collect();
    let visibility = vec![0.0; pixels.len()];
    write_frame(
        &Frame::full(width, height, pixels, visibility),
        Aov::Color,
        path,
    )
}

/// Inverse of the sRGB transfer function for an 8-bit value.
pub fn srgb8_to_linear(v: u8) -> f32 {
    srgb_to_linear(f32::from(v) / 255.0)
}

/// Inverse of the sRGB transfer function, for `s` in [0, 1].
pub fn srgb_to_linear(s: f32) -> f32 {
    if s <= 0.040_45 {
        s / 12.92
    } else {
        ((s + 0.055) / 1.055).powf(2.4)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The table gives the formula's byte for every value: around every
    /// byte boundary, ulp by ulp, and on a fine comb over [0, 1] (which
    /// also checks that the formula is monotone there, as the table's
    /// bisection assumes), plus the clamped and NaN inputs.
    #[test]
    fn table_encoding_equals_the_formula() {
        let table = Srgb8Table::get();
        for &start in &table.byte_start {
            let bits = start.to_bits();
            for b in bits.saturating_sub(8)..=bits + 8 {
                let x = f32::from_bits(b);
                assert_eq!(linear_to_srgb8(x), srgb8_by_formula(x), "{x:e}");
            }
        }
        let mut last = 0;
        for b in (0..=1.0f32.to_bits()).step_by(4099) {
            let x = f32::from_bits(b);
            let byte = srgb8_by_formula(x);
            assert!(byte >= last, "formula not monotone at {x:e}");
            last = byte;
            assert_eq!(linear_to_srgb8(x), byte, "{x:e}");
        }
        for x in [
            -1.0,
            -0.0,
            0.0,
            1.0,
            1.5,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
        ] {
            assert_eq!(linear_to_srgb8(x), srgb8_by_formula(x), "{x}");
        }
    }

    #[test]
    fn srgb_round_trips_every_byte() {
        for v in 0..=255u8 {
            assert_eq!(linear_to_srgb8(srgb8_to_linear(v)), v);
        }
        assert_eq!(linear_to_srgb8(f32::NAN), 0);
        assert_eq!(linear_to_srgb8(7.0), 255);
    }
}
