//! Colour textures for the diffuse term k_d: decoded images with their mip
//! chains ([`Texture`]) and how a material samples one ([`TextureMap`]:
//! wrap modes, filters, a uv transform).
//!
//! A texture scales k_d, and its alpha can cut holes (`crate::cutout`,
//! which the accelerators read as geometry); visibility never reads its
//! colour.
//!
//! Texels are stored as 8-bit sRGB with linear alpha, 4 bytes each, as
//! images come: a 4096x4096 texture with its mip chain takes 85 MiB, where
//! linear f32 RGB would take three times that. They are decoded through a
//! 256-entry table and filtered in linear light.
//!
//! Level of detail follows ray cones (Akenine-Möller et al., "Texture
//! Level of Detail Strategies for Real-Time Ray Tracing", Ray Tracing Gems
//! ch. 20): the cone of a pixel meets the triangle in a footprint whose
//! width, in level-0 texels, picks two mip levels to blend. The caller
//! (the integrator) knows the cone; [`TextureMap::footprint`] turns it into
//! texels with the triangle's uv and world areas.

use std::fmt;
use std::sync::{Arc, LazyLock};

use glam::{Affine2, Vec2, Vec3, Vec4};

pub use geometry::Wrap;
use geometry::{nearest_texel, AlphaImage, Bilinear};

use crate::cutout::Channel;
use crate::output::srgb8_to_linear;

/// Largest side of a texture, in texels: a larger image is refused by the
/// loaders with its file named (its texels alone would take 1 GiB).
pub const MAX_TEXTURE_SIDE: u32 = 16_384;

/// Most memory the image decoder may take for one image: a
/// [`MAX_TEXTURE_SIDE`] square of 8-bit RGBA (a 16-bit image of that size
/// is refused, saying why).
const MAX_DECODE_BYTES: u64 = 4 * (MAX_TEXTURE_SIDE as u64).pow(2);

fn check_size(width: u32, height: u32) -> Result<(), String> {
    if width > MAX_TEXTURE_SIDE || height > MAX_TEXTURE_SIDE {
        return Err(format!(
            "the image is {width}x{height}, larger than the {MAX_TEXTURE_SIDE} texels a side a texture may have"
        ));
    }
    Ok(())
}

/// A decoder's message on one line (some span several, which would split
/// a warning in the summary).
fn one_line(e: impl fmt::Display) -> String {
    e.to_string()
        .split_whitespace()
        .collect::<Vec<_>>()
        .join(" ")
}

/// A decoded image and its mip chain, level 0 first, each level half the
/// size of the one before (rounded down, at least 1), down to 1x1.
#[derive(Clone, PartialEq)]
pub struct Texture {
    /// Where it came from (a file, or a glTF image's index), for messages.
    pub source: String,
    levels: Vec<Level>,
}

#[derive(Clone, PartialEq)]
struct Level {
    width: u32,
    height: u32,
    /// Row-major from the top row, 4 bytes a texel: sRGB red, green,
    /// blue, linear alpha (flat, as the image decoder hands them over, so
    /// a decoded image is not copied).
    texels: Vec<u8>,
}

impl fmt::Debug for Texture {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (w, h) = self.size();
        write!(
            f,
            "Texture({}, {w}x{h}, {} levels)",
            self.source,
            self.levels.len()
        )
    }
}

impl Texture {
    /// A texture from the RGBA texels of a `width` x `height` image, top
    /// row first, colour in sRGB. Errors (a message without the source)
    /// for an empty image, one larger than [`MAX_TEXTURE_SIDE`], or texels
    /// that do not fill it.
    pub fn from_rgba8(
        source: impl Into<String>,
        width: u32,
        height: u32,
        texels: Vec<[u8; 4]>,
    ) -> Result<Texture, String> {
        Texture::from_raw(source.into(), width, height, texels.into_flattened())
    }

    /// As [`Self::from_rgba8`], from 4 bytes a texel.
    fn from_raw(
        source: String,
        width: u32,
        height: u32,
        texels: Vec<u8>,
    ) -> Result<Texture, String> {
        if width == 0 || height == 0 {
            return Err(format!("the image is empty ({width}x{height})"));
        }
        check_size(width, height)?;
        if texels.len() != 4 * width as usize * height as usize {
            return Err(format!(
                "{} texels for a {width}x{height} image",
                texels.len() / 4
            ));
        }
        let mut levels = vec![Level {
            width,
            height,
            texels,
        }];
        while let Some(next) = levels.last().and_then(Level::halved) {
            levels.push(next);
        }
        Ok(Texture { source, levels })
    }

    /// Decodes an image file's bytes: PNG, JPEG or BMP by their content,
    /// TGA (which has no signature) when `extension` says so; 8-bit sRGB
    /// formats all (an EXR's linear values would be misread as sRGB). The
    /// message says what is wrong, on one line.
    pub fn decode(
        source: impl Into<String>,
        bytes: &[u8],
        extension: Option<&str>,
    ) -> Result<Texture, String> {
        use image::ImageFormat;
        let reader = |bytes| {
            let mut r = image::ImageReader::new(std::io::Cursor::new(bytes))
                .with_guessed_format()
                .map_err(one_line)?;
            if r.format().is_none() && extension.is_some_and(|e| e.eq_ignore_ascii_case("tga")) {
                r.set_format(ImageFormat::Tga);
            }
            let mut limits = image::Limits::default();
            limits.max_alloc = Some(MAX_DECODE_BYTES);
            r.limits(limits);
            Ok::<_, String>(r)
        };
        let format = reader(bytes)?.format();
        match format {
            Some(ImageFormat::Png | ImageFormat::Jpeg | ImageFormat::Bmp | ImageFormat::Tga) => {}
            Some(other) => {
                return Err(format!(
                    "a {other:?} image: textures are PNG, JPEG, BMP or TGA (8-bit sRGB)"
                ))
            }
            None => return Err("not a PNG, JPEG, BMP or TGA image".to_string()),
        }
        // A JPEG cut short decodes without complaint, grey below the cut:
        // its end-of-image marker (which entropy-coded data never holds)
        // must be there.
        if format == Some(ImageFormat::Jpeg) && !bytes.windows(2).rev().any(|w| w == [0xFF, 0xD9]) {
            return Err("the JPEG ends before its end-of-image marker (truncated?)".to_string());
        }
        let (w, h) = reader(bytes)?.into_dimensions().map_err(one_line)?;
        check_size(w, h)?;
        let img = reader(bytes)?.decode().map_err(|e| match e {
            image::ImageError::Limits(_) => format!(
                "decoding the {w}x{h} image needs more than {} MiB",
                MAX_DECODE_BYTES >> 20
            ),
            e => one_line(e),
        })?;
        let rgba = img.into_rgba8();
        let (w, h) = rgba.dimensions();
        Texture::from_raw(source.into(), w, h, rgba.into_raw())
    }

    /// Width and height of level 0.
    pub fn size(&self) -> (u32, u32) {
        (self.levels[0].width, self.levels[0].height)
    }

    /// Number of mip levels (1 for a 1x1 texture).
    pub fn levels(&self) -> usize {
        self.levels.len()
    }

    /// Bytes the texels take, every level included.
    pub fn bytes(&self) -> usize {
        self.levels.iter().map(|l| l.texels.len()).sum()
    }

    /// Whether any texel's alpha is below opaque.
    pub fn has_alpha(&self) -> bool {
        self.levels[0].texels.chunks_exact(4).any(|t| t[3] < 255)
    }

    /// One channel of level 0 as stored, a byte a texel: what a cut-out
    /// compares with its cutoff (coverage is data, not colour: no sRGB
    /// decoding, the luminance too is of the stored bytes).
    pub fn channel(&self, channel: Channel) -> AlphaImage {
        let l = &self.levels[0];
        let pick = |t: &[u8]| match channel {
            Channel::Red => t[0],
            Channel::Green => t[1],
            Channel::Blue => t[2],
            Channel::Alpha => t[3],
            Channel::Luminance => {
                let y =
                    0.2126 * f32::from(t[0]) + 0.7152 * f32::from(t[1]) + 0.0722 * f32::from(t[2]);
                y.round().clamp(0.0, 255.0) as u8
            }
        };
        let values = l.texels.chunks_exact(4).map(pick).collect();
        // A level always fills its size (checked when it was made).
        AlphaImage::new(l.width, l.height, values).unwrap_or_else(|| AlphaImage::constant(255))
    }
}

/// The sRGB transfer function's inverse for every 8-bit value: a table,
/// because `powf` per texel would cost more than the rest of a lookup.
static SRGB_TO_LINEAR: LazyLock<[f32; 256]> =
    LazyLock::new(|| std::array::from_fn(|i| srgb8_to_linear(i as u8)));

/// Linear RGB and alpha of a texel, through `lut` (the caller derefs the
/// table once for all the texels it reads).
#[inline]
fn decode_with(lut: &[f32; 256], t: [u8; 4]) -> Vec4 {
    Vec4::new(
        lut[t[0] as usize],
        lut[t[1] as usize],
        lut[t[2] as usize],
        t[3] as f32 / 255.0,
    )
}

fn decode(t: [u8; 4]) -> Vec4 {
    decode_with(&SRGB_TO_LINEAR, t)
}

/// The 8-bit sRGB value whose linear value is nearest to `x` (clamped to
/// [0, 1]): a binary search of the decoding table, which the mip chain's
/// million texels take instead of a `powf` each.
fn encode_srgb(x: f32) -> u8 {
    let lut = &*SRGB_TO_LINEAR;
    let x = x.clamp(0.0, 1.0);
    let above = lut.partition_point(|&l| l < x).min(255);
    if above > 0 && x - lut[above - 1] <= lut[above] - x {
        (above - 1) as u8
    } else {
        above as u8
    }
}

impl Level {
    /// The next mip level: each texel the mean, in linear light, of the
    /// 2x2 texels above it (a side of 1 stays 1; an odd side's last row or
    /// column joins the block before it, so no texel is left out). `None`
    /// past 1x1.
    fn halved(&self) -> Option<Level> {
        if self.width == 1 && self.height == 1 {
            return None;
        }
        let (w, h) = ((self.width / 2).max(1), (self.height / 2).max(1));
        let span = |i: u32, half: u32, full: u32| {
            let lo = (i * full) / half;
            let hi = ((i + 1) * full) / half;
            lo..hi.max(lo + 1)
        };
        let mut texels = Vec::with_capacity(4 * w as usize * h as usize);
        for y in 0..h {
            let rows = span(y, h, self.height);
            for x in 0..w {
                let cols = span(x, w, self.width);
                let mut sum = Vec4::ZERO;
                let mut n = 0.0;
                for sy in rows.clone() {
                    for sx in cols.clone() {
                        sum += decode(self.at(sx, sy));
                        n += 1.0;
                    }
                }
                let m = sum / n;
                texels.extend([
                    encode_srgb(m.x),
                    encode_srgb(m.y),
                    encode_srgb(m.z),
                    (m.w.clamp(0.0, 1.0) * 255.0).round() as u8,
                ]);
            }
        }
        Some(Level {
            width: w,
            height: h,
            texels,
        })
    }

    /// The texel at column `x`, row `y`, both already wrapped.
    #[inline]
    fn at(&self, x: u32, y: u32) -> [u8; 4] {
        let i = 4 * (y * self.width + x) as usize;
        let t = &self.texels[i..i + 4];
        [t[0], t[1], t[2], t[3]]
    }

    /// The texel whose square holds `uv`.
    fn nearest(&self, uv: Vec2, wrap: [Wrap; 2]) -> Vec4 {
        let (x, y) = nearest_texel(uv, (self.width, self.height), wrap);
        decode(self.at(x, y))
    }

    /// The bilinear blend of the four texel centres around `uv`.
    fn bilinear(&self, uv: Vec2, wrap: [Wrap; 2]) -> Vec4 {
        let Bilinear { x, y, fx, fy } = Bilinear::at(uv, (self.width, self.height), wrap);
        let lut = &*SRGB_TO_LINEAR;
        let texel = |x, y| decode_with(lut, self.at(x, y));
        let top = texel(x[0], y[0]).lerp(texel(x[1], y[0]), fx);
        let bottom = texel(x[0], y[1]).lerp(texel(x[1], y[1]), fx);
        top.lerp(bottom, fy)
    }

    fn filtered(&self, uv: Vec2, filter: Filter, wrap: [Wrap; 2]) -> Vec4 {
        match filter {
            Filter::Nearest => self.nearest(uv, wrap),
            Filter::Linear => self.bilinear(uv, wrap),
        }
    }
}

/// How texels are blended within one mip level.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Filter {
    Nearest,
    #[default]
    Linear,
}

/// A material's diffuse texture: the image and how it is read.
#[derive(Clone, Debug, PartialEq)]
pub struct TextureMap {
    pub texture: Arc<Texture>,
    /// From the triangle's texture coordinates (top-left origin, v down,
    /// as glTF has them) to the coordinates the image is read at.
    pub transform: Affine2,
    /// Wrap modes along u and v.
    pub wrap: [Wrap; 2],
    /// Filter where the footprint is at most one texel (magnification).
    pub magnify: Filter,
    /// Filter within a level where it is larger (minification).
    pub minify: Filter,
    /// Whether minification blends mip levels; without, level 0 is read
    /// with `minify` (glTF's `LINEAR`/`NEAREST` minification filters).
    pub mipmaps: bool,
}

impl TextureMap {
    /// A map reading `texture` as it is: repeated, bilinear, mip-mapped.
    pub fn new(texture: Arc<Texture>) -> TextureMap {
        TextureMap {
            texture,
            transform: Affine2::IDENTITY,
            wrap: [Wrap::Repeat; 2],
            magnify: Filter::Linear,
            minify: Filter::Linear,
            mipmaps: true,
        }
    }

    /// The footprint's width in level-0 texels, for a ray cone of width
    /// `width` meeting the triangle with corners' coordinates `uv` and area
    /// `world_area` at cosine `cos` between the ray and the normal: the
    /// cone's width stretched by 1/cos along the surface, times the texels
    /// per unit length the triangle maps to (the root of its areas'
    /// ratio). 0 for a triangle whose coordinates have no area.
    pub fn footprint(&self, uv: [Vec2; 3], world_area: f32, width: f32, cos: f32) -> f32 {
        let (w, h) = self.texture.size();
        let uv_area = 0.5 * (uv[1] - uv[0]).perp_dot(uv[2] - uv[0]).abs();
        let texel_area = uv_area * self.transform.matrix2.determinant().abs() * w as f32 * h as f32;
        let stretch = width / cos.abs().max(1e-3);
        let texels = stretch * (texel_area / world_area).sqrt();
        // A footprint that cannot be measured (a degenerate triangle, a
        // huge transform) reads the coarsest level: never an aliased one.
        if texels.is_nan() {
            f32::INFINITY
        } else {
            texels
        }
    }

    /// Linear RGB at coordinates `uv` (before the transform) for a
    /// footprint `texels` wide: one level read with `magnify` at or below
    /// a texel, else the two levels around log2 of it blended (or level 0
    /// with `minify`, without mipmaps).
    pub fn sample(&self, uv: Vec2, texels: f32) -> Vec3 {
        let uv = self.transform.transform_point2(uv);
        let levels = &self.texture.levels;
        if !uv.is_finite() {
            return decode(levels[0].at(0, 0)).truncate();
        }
        // Into [0, 1] first, so that texel indices stay small however far
        // out the coordinates are (1e30 would overflow them).
        let uv = Vec2::new(self.wrap[0].fold(uv.x), self.wrap[1].fold(uv.y));
        if texels <= 1.0 {
            return levels[0].filtered(uv, self.magnify, self.wrap).truncate();
        }
        if !self.mipmaps {
            return levels[0].filtered(uv, self.minify, self.wrap).truncate();
        }
        let lod = texels.log2().min((levels.len() - 1) as f32);
        let lo = lod.floor() as usize;
        let near = levels[lo].filtered(uv, self.minify, self.wrap);
        let Some(next) = levels.get(lo + 1) else {
            return near.truncate();
        };
        let far = next.filtered(uv, self.minify, self.wrap);
        near.lerp(far, lod - lo as f32).truncate()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn texture(w: u32, h: u32, f: impl Fn(u32, u32) -> [u8; 4]) -> Arc<Texture> {
        let texels = (0..h)
            .flat_map(|y| (0..w).map(move |x| (x, y)))
            .map(|(x, y)| f(x, y))
            .collect();
        Arc::new(Texture::from_rgba8("test", w, h, texels).expect("a texture"))
    }

    fn grey(v: u8) -> [u8; 4] {
        [v, v, v, 255]
    }

    fn close(a: Vec3, b: Vec3, tol: f32) -> bool {
        (a - b).abs().max_element() <= tol
    }

    /// The table against the sRGB formula at its two pieces' ends.
    #[test]
    fn srgb_values_decode_to_linear_light_and_back() {
        assert_eq!(decode(grey(0)).x, 0.0);
        assert_eq!(decode(grey(255)).x, 1.0);
        // 10/255 lies on the linear piece, 128/255 on the power piece.
        assert!((decode(grey(10)).x - 10.0 / 255.0 / 12.92).abs() < 1e-7);
        assert!((decode(grey(128)).x - 0.215_861).abs() < 1e-5);
        for v in 0..=255u8 {
            assert_eq!(encode_srgb(decode(grey(v)).x), v, "round trip of {v}");
        }
    }

    /// A 2x1 image of black and white: at texel centres bilinear gives the
    /// texels; half way between them the mean in linear light (not the
    /// mean of the sRGB values); repeat wraps the blend across the edge.
    #[test]
    fn bilinear_blends_texel_centres_in_linear_light() {
        let map = TextureMap::new(texture(2, 1, |x, _| grey(if x == 0 { 0 } else { 255 })));
        assert_eq!(map.sample(Vec2::new(0.25, 0.5), 0.5), Vec3::ZERO);
        assert_eq!(map.sample(Vec2::new(0.75, 0.5), 0.5), Vec3::ONE);
        assert!(close(
            map.sample(Vec2::new(0.5, 0.5), 0.5),
            Vec3::splat(0.5),
            1e-6
        ));
        assert!(close(
            map.sample(Vec2::new(0.0, 0.5), 0.5),
            Vec3::splat(0.5),
            1e-6
        ));
        let clamped = TextureMap {
            wrap: [Wrap::ClampToEdge; 2],
            ..map.clone()
        };
        assert_eq!(clamped.sample(Vec2::new(0.0, 0.5), 0.5), Vec3::ZERO);
        let nearest = TextureMap {
            magnify: Filter::Nearest,
            ..map
        };
        assert_eq!(nearest.sample(Vec2::new(0.49, 0.5), 0.5), Vec3::ZERO);
        assert_eq!(nearest.sample(Vec2::new(0.51, 0.5), 0.5), Vec3::ONE);
    }

    /// A checkerboard seen from afar reads its mean: the mip chain ends in
    /// one texel holding the mean of all, and a footprint of the whole
    /// image reads it wherever it lands.
    #[test]
    fn a_large_footprint_reads_the_mean_of_the_texels_it_covers() {
        let tex = texture(8, 4, |x, y| grey(if (x + y) % 2 == 0 { 0 } else { 255 }));
        assert_eq!(tex.levels(), 4, "8x4, 4x2, 2x1, 1x1");
        assert_eq!(tex.bytes(), (32 + 8 + 2 + 1) * 4);
        let map = TextureMap::new(tex);
        let mean = decode(grey(encode_srgb(0.5))).truncate();
        for uv in [
            Vec2::new(0.1, 0.2),
            Vec2::new(0.7, 0.9),
            Vec2::new(-3.3, 12.5),
        ] {
            assert!(close(map.sample(uv, 64.0), mean, 1e-6), "{uv}");
            // Two texels wide: level 1, where every texel is already the mean.
            assert!(close(map.sample(uv, 2.0), mean, 1e-6), "{uv}");
        }
        // Without mipmaps the same footprint reads level 0: black or white.
        let flat = TextureMap {
            mipmaps: false,
            minify: Filter::Nearest,
            ..map
        };
        let v = flat.sample(Vec2::new(0.01, 0.01), 64.0);
        assert!(v == Vec3::ZERO || v == Vec3::ONE, "{v}");
    }

    /// Odd sides: a 3x3 image halves to 1x1 holding the mean of all nine
    /// texels (the last row and column are not dropped).
    #[test]
    fn odd_sides_keep_every_texel_in_the_next_level() {
        let tex = texture(3, 3, |x, y| grey(if (x, y) == (2, 2) { 255 } else { 0 }));
        let top = &tex.levels[1];
        assert_eq!((top.width, top.height), (1, 1));
        let mean = decode(top.at(0, 0)).x;
        assert!((mean - 1.0 / 9.0).abs() < 2e-3, "{mean}");
    }

    /// The footprint scales with the cone and the texture's density on the
    /// triangle, and grows at grazing angles.
    #[test]
    fn footprints_count_texels_under_the_cone() {
        let map = TextureMap::new(texture(64, 64, |_, _| grey(128)));
        // A unit right triangle mapped to half of the image: 64 texels a unit.
        let uv = [Vec2::ZERO, Vec2::X, Vec2::Y];
        let f = map.footprint(uv, 0.5, 0.01, 1.0);
        assert!((f - 0.64).abs() < 1e-5, "{f}");
        assert!((map.footprint(uv, 0.5, 0.01, 0.5) - 1.28).abs() < 1e-5);
        let scaled = TextureMap {
            transform: Affine2::from_scale(Vec2::splat(4.0)),
            ..map.clone()
        };
        assert!((scaled.footprint(uv, 0.5, 0.01, 1.0) - 2.56).abs() < 1e-5);
        assert_eq!(map.footprint([Vec2::ZERO; 3], 0.5, 0.01, 1.0), 0.0);
    }

    #[test]
    fn the_transform_moves_the_lookup() {
        let map = TextureMap {
            transform: Affine2::from_translation(Vec2::new(0.5, 0.0)),
            magnify: Filter::Nearest,
            ..TextureMap::new(texture(2, 1, |x, _| grey(if x == 0 { 0 } else { 255 })))
        };
        assert_eq!(map.sample(Vec2::new(0.25, 0.5), 0.5), Vec3::ONE);
        assert_eq!(map.sample(Vec2::new(f32::NAN, 0.5), 0.5), Vec3::ZERO);
    }

    #[test]
    fn bad_images_are_refused_with_a_reason() {
        assert!(Texture::from_rgba8("t", 0, 4, vec![]).is_err());
        assert!(Texture::from_rgba8("t", 2, 2, vec![grey(0); 3]).is_err());
        let e = Texture::decode("t", b"not an image at all", None).expect_err("garbage");
        assert!(e.contains("not a PNG, JPEG, BMP or TGA image"), "{e}");
        let encode = |format| {
            let mut out = Vec::new();
            image::DynamicImage::ImageRgb8(image::RgbImage::from_fn(24, 16, |x, y| {
                image::Rgb([x as u8 * 10, y as u8 * 15, 200])
            }))
            .write_to(&mut std::io::Cursor::new(&mut out), format)
            .expect("encode");
            out
        };
        let png = encode(image::ImageFormat::Png);
        let t = Texture::decode("t", &png, None).expect("decodes");
        assert_eq!(t.size(), (24, 16));
        let e = Texture::decode("t", &png[..png.len() / 2], None).expect_err("truncated");
        assert!(!e.contains('\n'), "one line: {e}");
        // A JPEG cut short would decode, grey below the cut.
        let jpeg = encode(image::ImageFormat::Jpeg);
        assert!(Texture::decode("t", &jpeg, None).is_ok());
        let e = Texture::decode("t", &jpeg[..jpeg.len() * 2 / 3], None).expect_err("cut");
        assert!(e.contains("end-of-image marker"), "{e}");
        // BMP by its signature; TGA, which has none, by its extension.
        assert!(Texture::decode("t", &encode(image::ImageFormat::Bmp), None).is_ok());
        let tga = encode(image::ImageFormat::Tga);
        assert!(Texture::decode("t", &tga, None).is_err());
        assert_eq!(
            Texture::decode("t", &tga, Some("TGA")).map(|t| t.size()),
            Ok((24, 16))
        );
        // An EXR holds linear values, which sRGB decoding would darken.
        let exr = {
            let mut out = Vec::new();
            image::DynamicImage::ImageRgb32F(image::Rgb32FImage::from_pixel(
                2,
                2,
                image::Rgb([0.5; 3]),
            ))
            .write_to(
                &mut std::io::Cursor::new(&mut out),
                image::ImageFormat::OpenExr,
            )
            .expect("encode exr");
            out
        };
        let e = Texture::decode("t", &exr, None).expect_err("exr");
        assert!(
            e.contains("OpenExr image: textures are PNG, JPEG, BMP or TGA"),
            "{e}"
        );
    }

    /// Coordinates far outside [0, 1], up to f32's largest, fold back into
    /// the image before texel indices are formed (1e30 overflowed them),
    /// and read what the wrap mode says.
    #[test]
    fn far_out_coordinates_fold_into_the_image() {
        let tex = texture(4, 1, |x, _| grey(x as u8 * 80));
        for wrap in [Wrap::Repeat, Wrap::ClampToEdge, Wrap::MirroredRepeat] {
            let map = TextureMap {
                wrap: [wrap; 2],
                ..TextureMap::new(tex.clone())
            };
            for u in [1e30, -1e30, f32::MAX, f32::MIN, 3e38, 1e7 + 0.3] {
                for texels in [0.5, 3.0] {
                    let v = map.sample(Vec2::new(u, 0.5), texels);
                    assert!(
                        v.is_finite() && v.cmpge(Vec3::ZERO).all(),
                        "{wrap:?} {u}: {v}"
                    );
                }
            }
        }
        // The same texel as the unfolded coordinate would have read.
        let map = TextureMap {
            magnify: Filter::Nearest,
            ..TextureMap::new(tex)
        };
        assert_eq!(
            map.sample(Vec2::new(5.6, 0.5), 0.5),
            map.sample(Vec2::new(0.6, 0.5), 0.5)
        );
    }
}
