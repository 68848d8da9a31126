//! Writing frames: 8-bit sRGB PNG, or linear OpenEXR for HDR work.

use std::path::{Path, PathBuf};

use geometry::Vec3;

use crate::render::Frame;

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
}

/// Which buffer of a frame to write.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Aov {
    /// The shaded image.
    Color,
    /// The visibility factor summed over lights, as grey.
    Visibility,
}

/// Writes `frame` to `path`; the extension picks the format.
pub fn write_frame(frame: &Frame, aov: Aov, path: &Path) -> Result<(), OutputError> {
    let _span = tracing::info_span!("write_image", path = %path.display()).entered();
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let pixels: Vec<Vec3> = match aov {
        Aov::Color => frame.pixels.clone(),
        Aov::Visibility => frame.visibility.iter().map(|&v| Vec3::splat(v)).collect(),
    };
    let err = |source| OutputError::Write {
        path: path.to_path_buf(),
        source,
    };
    match ext.as_deref() {
        Some("png") => {
            let bytes: Vec<u8> = pixels
                .iter()
                .flat_map(|p| p.to_array().map(linear_to_srgb8))
                .collect();
            image::save_buffer(path, &bytes, frame.width, frame.height, image::ColorType::Rgb8)
                .map_err(err)
        }
        Some("exr") => {
            let floats: Vec<f32> = pixels.iter().flat_map(|p| p.to_array()).collect();
            let img = image::Rgb32FImage::from_raw(frame.width, frame.height, floats)
                .expect("frame holds width * height pixels");
            img.save(path).map_err(err)
        }
        _ => Err(OutputError::UnknownExtension {
            path: path.to_path_buf(),
        }),
    }
}

/// The sRGB transfer function, rounded to 8 bits; values outside [0, 1]
/// are clamped (no tone mapping).
pub fn linear_to_srgb8(x: f32) -> u8 {
    let x = if x.is_nan() { 0.0 } else { x.clamp(0.0, 1.0) };
    let s = if x <= 0.003_130_8 {
        12.92 * x
    } else {
        1.055 * x.powf(1.0 / 2.4) - 0.055
    };
    (s * 255.0 + 0.5) as u8
}

/// Inverse of the sRGB transfer function for an 8-bit value.
pub fn srgb8_to_linear(v: u8) -> f32 {
    let s = v as f32 / 255.0;
    if s <= 0.040_45 {
        s / 12.92
    } else {
        ((s + 0.055) / 1.055).powf(2.4)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn srgb_round_trips_every_byte() {
        for v in 0..=255u8 {
            assert_eq!(linear_to_srgb8(srgb8_to_linear(v)), v);
        }
        assert_eq!(linear_to_srgb8(f32::NAN), 0);
        assert_eq!(linear_to_srgb8(7.0), 255);
    }
}
