//! glTF base colour textures: images embedded as data URIs, in a GLB's
//! buffer or in files beside the glTF, their samplers, KHR_texture_transform,
//! texture coordinates of every allowed component type, and broken
//! textures, which cost only the texture (a warning naming it; the
//! material keeps its base colour factor).
//!
//! The files are written here, with images of known texels, so the
//! expectations come from the test's own data and the glTF 2.0 and
//! KHR_texture_transform specifications rather than from the loader.

use std::f32::consts::FRAC_PI_2;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use glam::{Vec2, Vec3};
use lightmesh_tests::{shared_scenes, TempDir};
use shading::texture::{Filter, TextureMap, Wrap};
use shading::{load_scene, Scene};

/// Base64 (RFC 4648, with padding), for data URIs.
fn base64(data: &[u8]) -> String {
    const ALPHABET: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::new();
    for c in data.chunks(3) {
        let byte = |k: usize| u32::from(c.get(k).copied().unwrap_or(0));
        let n = (byte(0) << 16) | (byte(1) << 8) | byte(2);
        for k in 0..4 {
            if k <= c.len() {
                out.push(char::from(ALPHABET[(n >> (18 - 6 * k)) as usize & 63]));
            } else {
                out.push('=');
            }
        }
    }
    out
}

#[test]
fn the_test_encoder_gives_rfc_4648_base64() {
    for (plain, coded) in [
        ("", ""),
        ("f", "Zg=="),
        ("fo", "Zm8="),
        ("foo", "Zm9v"),
        ("foob", "Zm9vYg=="),
        ("foobar", "Zm9vYmFy"),
    ] {
        assert_eq!(base64(plain.as_bytes()), coded, "{plain}");
    }
}

/// sRGB texels of the 2x2 test image, top row first: red, green / blue,
/// white. 0 and 255 are 0 and 1 in linear light too.
const TEXELS: [[u8; 4]; 4] = [
    [255, 0, 0, 255],
    [0, 255, 0, 255],
    [0, 0, 255, 255],
    [255, 255, 255, 255],
];

fn png(w: u32, h: u32, texels: &[[u8; 4]]) -> Vec<u8> {
    let img = image::RgbaImage::from_raw(w, h, texels.concat()).expect("texels fill the image");
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png)
        .expect("encode png");
    out.into_inner()
}

fn test_png() -> Vec<u8> {
    png(2, 2, &TEXELS)
}

/// A binary buffer under construction, with its bufferViews.
#[derive(Default)]
struct Bin {
    bytes: Vec<u8>,
    views: Vec<String>,
}

impl Bin {
    /// Appends `data` at a 4-byte boundary as a new bufferView (with
    /// `extra` JSON members, e.g. a byteStride); returns its index.
    fn view(&mut self, data: &[u8], extra: &str) -> usize {
        while self.bytes.len() % 4 != 0 {
            self.bytes.push(0);
        }
        self.views.push(format!(
            r#"{{"buffer": 0, "byteOffset": {}, "byteLength": {}{extra}}}"#,
            self.bytes.len(),
            data.len()
        ));
        self.bytes.extend_from_slice(data);
        self.views.len() - 1
    }
}

fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|c| c.to_le_bytes()).collect()
}

/// The quad's corners, counter-clockwise from the origin in z = 0, and
/// their texture coordinates in glTF's convention (v down): the image
/// appears upright seen from +z.
const CORNERS: [[f32; 3]; 4] = [
    [0.0, 0.0, 0.0],
    [1.0, 0.0, 0.0],
    [1.0, 1.0, 0.0],
    [0.0, 1.0, 0.0],
];
const QUAD_UV: [[f32; 2]; 4] = [[0.0, 1.0], [1.0, 1.0], [1.0, 0.0], [0.0, 0.0]];
const QUAD_INDICES: [u16; 6] = [0, 1, 2, 0, 2, 3];

/// Corner texture coordinates of the quad's two triangles for the
/// per-vertex coordinates `uv`, as the scene must hold them.
fn per_triangle(uv: [[f32; 2]; 4]) -> Vec<[Vec2; 3]> {
    QUAD_INDICES
        .chunks(3)
        .map(|t| std::array::from_fn(|k| Vec2::from_array(uv[usize::from(t[k])])))
        .collect()
}

/// A quad in a buffer: accessor 0 its positions, 1 its indices, 2 its
/// float TEXCOORD_0 (`QUAD_UV`).
fn quad() -> (Bin, Vec<String>) {
    let mut bin = Bin::default();
    let pos = bin.view(&f32_bytes(&CORNERS.concat()), "");
    let idx_bytes: Vec<u8> = QUAD_INDICES.iter().flat_map(|i| i.to_le_bytes()).collect();
    let idx = bin.view(&idx_bytes, "");
    let uv = bin.view(&f32_bytes(&QUAD_UV.concat()), "");
    let accessors = vec![
        format!(
            r#"{{"bufferView": {pos}, "componentType": 5126, "count": 4, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 0]}}"#
        ),
        format!(r#"{{"bufferView": {idx}, "componentType": 5123, "count": 6, "type": "SCALAR"}}"#),
        format!(r#"{{"bufferView": {uv}, "componentType": 5126, "count": 4, "type": "VEC2"}}"#),
    ];
    (bin, accessors)
}

/// The glTF JSON for `bin` and `accessors` (the buffer at `uri`, or the
/// GLB's own without one) and `rest`, the other top-level members.
fn json(bin: &Bin, accessors: &[String], uri: Option<&str>, rest: &str) -> String {
    let uri = uri.map_or(String::new(), |u| format!(r#""uri": "{u}", "#));
    format!(
        r#"{{
  "asset": {{"version": "2.0"}},
  "buffers": [{{{uri}"byteLength": {}}}],
  "bufferViews": [{}],
  "accessors": [{}],
  "nodes": [{{"mesh": 0}}],
  "scenes": [{{"nodes": [0]}}],
{rest}
}}"#,
        bin.bytes.len(),
        bin.views.join(",\n    "),
        accessors.join(",\n    ")
    )
}

/// Writes `STEM.gltf` with its buffer in `STEM.bin`.
fn write_gltf(tmp: &TempDir, stem: &str, bin: &Bin, accessors: &[String], rest: &str) -> PathBuf {
    let bin_name = format!("{stem}.bin");
    tmp.write(&bin_name, &bin.bytes);
    tmp.write(
        &format!("{stem}.gltf"),
        json(bin, accessors, Some(&bin_name), rest),
    )
}

/// Writes `STEM.glb`: the JSON chunk, then `bin` as the BIN chunk.
fn write_glb(tmp: &TempDir, stem: &str, bin: &Bin, accessors: &[String], rest: &str) -> PathBuf {
    let mut json = json(bin, accessors, None, rest).into_bytes();
    while json.len() % 4 != 0 {
        json.push(b' ');
    }
    let mut data = bin.bytes.clone();
    while data.len() % 4 != 0 {
        data.push(0);
    }
    let total = 12 + 8 + json.len() + 8 + data.len();
    let mut glb = b"glTF".to_vec();
    for word in [2, total as u32, json.len() as u32] {
        glb.extend(word.to_le_bytes());
    }
    glb.extend(b"JSON");
    glb.extend(&json);
    glb.extend((data.len() as u32).to_le_bytes());
    glb.extend(b"BIN\0");
    glb.extend(&data);
    tmp.write(&format!("{stem}.glb"), glb)
}

fn load(path: &Path) -> Scene {
    load_scene(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn warnings(s: &Scene) -> String {
    s.warnings.join("\n")
}

/// The texture map of the material of triangle `tri`.
fn map_of(s: &Scene, tri: usize) -> Option<&TextureMap> {
    s.materials[s.material_of[tri] as usize].kd_map.as_ref()
}

fn assert_close(a: Vec3, b: Vec3, what: &str) {
    assert!((a - b).abs().max_element() < 1e-5, "{what}: {a} != {b}");
}

fn assert_close2(a: Vec2, b: Vec2, what: &str) {
    assert!((a - b).abs().max_element() < 1e-5, "{what}: {a} != {b}");
}

/// A material reading texture `t` (no other member).
fn textured(t: usize) -> String {
    format!(
        r#"{{"pbrMetallicRoughness": {{"baseColorTexture": {{"index": {t}}}, "metallicFactor": 0}}}}"#
    )
}

/// A data-URI PNG on a quad: the scene holds its texels (checked by
/// reading them back through the map), the quad's texture coordinates,
/// and the sampler's wrap modes and filters; a second material naming the
/// same image shares one decoded texture; a primitive whose material has
/// no texture reads no coordinates (its TEXCOORD_0 is deliberately
/// unreadable and goes unreported).
#[test]
fn a_data_uri_png_textures_a_quad_with_its_sampler() {
    let tmp = TempDir::new("gltf-data-uri");
    let (bin, mut accessors) = quad();
    // Four elements claimed from a 32-byte view at offset 24: it overruns.
    accessors.push(
        r#"{"bufferView": 2, "byteOffset": 24, "componentType": 5126, "count": 4, "type": "VEC2"}"#
            .to_string(),
    );
    let rest = format!(
        r#"  "meshes": [{{"primitives": [
    {{"attributes": {{"POSITION": 0, "TEXCOORD_0": 2}}, "indices": 1, "material": 0}},
    {{"attributes": {{"POSITION": 0, "TEXCOORD_0": 2}}, "indices": 1, "material": 1}},
    {{"attributes": {{"POSITION": 0, "TEXCOORD_0": 3}}, "indices": 1, "material": 2}}
  ]}}],
  "materials": [{m0}, {m1}, {{"pbrMetallicRoughness": {{"baseColorFactor": [0.5, 0.5, 0.5, 1]}}}}],
  "textures": [{{"source": 0, "sampler": 0}}, {{"source": 0}}],
  "samplers": [{{"wrapS": 33071, "wrapT": 33648, "magFilter": 9728, "minFilter": 9985}}],
  "images": [{{"uri": "data:image/png;base64,{png}"}}]"#,
        m0 = textured(0),
        m1 = textured(1),
        png = base64(&test_png())
    );
    let s = load(&write_gltf(&tmp, "quad", &bin, &accessors, &rest));
    assert_eq!(s.triangles.len(), 6, "{}", warnings(&s));
    assert!(s.warnings.is_empty(), "{}", warnings(&s));

    let map = map_of(&s, 0).expect("material 0 is textured");
    assert_eq!(map.texture.size(), (2, 2));
    assert_eq!(map.texture.source, "quad.gltf image 0");
    assert_eq!(map.wrap, [Wrap::ClampToEdge, Wrap::MirroredRepeat]);
    assert_eq!(map.magnify, Filter::Nearest);
    assert_eq!(map.minify, Filter::Linear);
    assert!(map.mipmaps, "LINEAR_MIPMAP_NEAREST uses the mip chain");
    // Texel centres, nearest, at level 0: row 0 is the image's top.
    for (uv, texel) in [(0.25, 0.25), (0.75, 0.25), (0.25, 0.75), (0.75, 0.75)]
        .into_iter()
        .zip(TEXELS)
    {
        let want = Vec3::new(texel[0].into(), texel[1].into(), texel[2].into()) / 255.0;
        assert_close(
            map.sample(uv.into(), 0.0),
            want,
            &format!("texel at {uv:?}"),
        );
    }
    // The base colour factor is 1 and the material not metallic: k_d = 1.
    assert_close(s.materials[s.material_of[0] as usize].kd, Vec3::ONE, "k_d");

    let other = map_of(&s, 2).expect("material 1 is textured");
    assert!(
        Arc::ptr_eq(&map.texture, &other.texture),
        "one decoded image"
    );
    // Texture 1 has no sampler: repeat, linear, mip-mapped (glTF 3.8.4).
    assert_eq!(other.wrap, [Wrap::Repeat; 2]);
    assert_eq!(
        (other.magnify, other.minify, other.mipmaps),
        (Filter::Linear, Filter::Linear, true)
    );

    assert!(map_of(&s, 4).is_none(), "material 2 has no texture");
    let uvs = s.uvs.as_ref().expect("texture coordinates");
    let quad_uvs = per_triangle(QUAD_UV);
    assert_eq!(&uvs[0..2], &quad_uvs[..]);
    assert_eq!(&uvs[2..4], &quad_uvs[..]);
    assert_eq!(&uvs[4..6], &[[Vec2::ZERO; 3]; 2], "not read");
}

/// Each minification filter (glTF 2.0 3.8.4.2), and no filter at all,
/// selects the filter within a level and whether mip levels are used;
/// the magnification filter is nearest only when NEAREST is asked for.
#[test]
fn sampler_filters_map_to_level_filters_and_mipmaps() {
    let tmp = TempDir::new("gltf-filters");
    let (bin, accessors) = quad();
    let cases = [
        (Some(9728), Filter::Nearest, false),
        (Some(9729), Filter::Linear, false),
        (Some(9984), Filter::Nearest, true),
        (Some(9985), Filter::Linear, true),
        (Some(9986), Filter::Nearest, true),
        (Some(9987), Filter::Linear, true),
        (None, Filter::Linear, true),
    ];
    let samplers: Vec<String> = cases
        .iter()
        .enumerate()
        .map(|(k, (min, _, _))| {
            let mag = if k % 2 == 0 { 9728 } else { 9729 };
            match min {
                Some(min) => format!(r#"{{"magFilter": {mag}, "minFilter": {min}}}"#),
                None => format!(r#"{{"magFilter": {mag}}}"#),
            }
        })
        .collect();
    let n = cases.len();
    let prims: Vec<String> = (0..n)
        .map(|k| format!(r#"{{"attributes": {{"POSITION": 0, "TEXCOORD_0": 2}}, "indices": 1, "material": {k}}}"#))
        .collect();
    let rest = format!(
        r#"  "meshes": [{{"primitives": [{}]}}],
  "materials": [{}],
  "textures": [{}],
  "samplers": [{}],
  "images": [{{"uri": "t%20x.png"}}]"#,
        prims.join(", "),
        (0..n).map(textured).collect::<Vec<_>>().join(", "),
        (0..n)
            .map(|k| format!(r#"{{"source": 0, "sampler": {k}}}"#))
            .collect::<Vec<_>>()
            .join(", "),
        samplers.join(", ")
    );
    // The URI is percent-encoded (glTF 2.0 3.3).
    tmp.write("t x.png", test_png());
    let s = load(&write_gltf(&tmp, "filters", &bin, &accessors, &rest));
    assert!(s.warnings.is_empty(), "{}", warnings(&s));
    for (k, (min, minify, mipmaps)) in cases.into_iter().enumerate() {
        let map = map_of(&s, 2 * k).expect("textured");
        assert_eq!(
            (map.minify, map.mipmaps),
            (minify, mipmaps),
            "minFilter {min:?}"
        );
        let magnify = if k % 2 == 0 {
            Filter::Nearest
        } else {
            Filter::Linear
        };
        assert_eq!(map.magnify, magnify, "sampler {k}");
        // The file's image is read once, however many textures name it.
        let first = map_of(&s, 0).expect("textured");
        assert!(Arc::ptr_eq(&map.texture, &first.texture));
    }
}

/// An image in a bufferView of a GLB's binary chunk.
#[test]
fn a_glb_image_in_a_buffer_view_is_read() {
    let tmp = TempDir::new("gltf-glb-image");
    let (mut bin, accessors) = quad();
    let image = png(
        3,
        1,
        &[[10, 20, 30, 255], [40, 50, 60, 255], [70, 80, 90, 255]],
    );
    let view = bin.view(&image, "");
    let rest = format!(
        r#"  "meshes": [{{"primitives": [{{"attributes": {{"POSITION": 0, "TEXCOORD_0": 2}}, "indices": 1, "material": 0}}]}}],
  "materials": [{}],
  "textures": [{{"source": 0}}],
  "images": [{{"bufferView": {view}, "mimeType": "image/png"}}]"#,
        textured(0)
    );
    for path in [
        write_glb(&tmp, "boxed", &bin, &accessors, &rest),
        // The same bufferView from a .gltf's external buffer.
        write_gltf(&tmp, "boxed", &bin, &accessors, &rest),
    ] {
        let s = load(&path);
        assert!(
            s.warnings.is_empty(),
            "{}: {}",
            path.display(),
            warnings(&s)
        );
        let map = map_of(&s, 0).expect("textured");
        assert_eq!(map.texture.size(), (3, 1), "{}", path.display());
        let name = path.file_name().expect("name").to_string_lossy();
        assert_eq!(map.texture.source, format!("{name} image 0"));
        assert_eq!(s.uvs.as_deref(), Some(&per_triangle(QUAD_UV)[..]));
    }
}

/// KHR_texture_transform: T * R * S with R = [[cos, sin], [-sin, cos]]
/// (row-major), and its texCoord replacing the texture info's.
#[test]
fn khr_texture_transform_maps_coordinates_and_picks_the_set() {
    let tmp = TempDir::new("gltf-transform");
    let (mut bin, mut accessors) = quad();
    let uv1 = [[0.1, 0.2], [0.3, 0.4], [0.5, 0.6], [0.7, 0.8]];
    let v = bin.view(&f32_bytes(&uv1.concat()), "");
    accessors.push(format!(
        r#"{{"bufferView": {v}, "componentType": 5126, "count": 4, "type": "VEC2"}}"#
    ));
    let material = |ext: &str| {
        format!(
            r#"{{"pbrMetallicRoughness": {{"baseColorTexture": {{"index": 0, "texCoord": 0, "extensions": {{"KHR_texture_transform": {ext}}}}}}}}}"#
        )
    };
    let rest = format!(
        r#"  "extensionsUsed": ["KHR_texture_transform"],
  "meshes": [{{"primitives": [
    {{"attributes": {{"POSITION": 0, "TEXCOORD_0": 2, "TEXCOORD_1": 3}}, "indices": 1, "material": 0}},
    {{"attributes": {{"POSITION": 0, "TEXCOORD_0": 2, "TEXCOORD_1": 3}}, "indices": 1, "material": 1}}
  ]}}],
  "materials": [{}, {}],
  "textures": [{{"source": 0}}],
  "images": [{{"uri": "data:image/png;base64,{}"}}]"#,
        material(&format!(
            r#"{{"offset": [0.5, 0.25], "rotation": {FRAC_PI_2}, "scale": [2, 3], "texCoord": 1}}"#
        )),
        // The extension's README example: the lower left quadrant of the
        // image, rotated clockwise 90 degrees.
        material(&format!(
            r#"{{"offset": [0, 1], "rotation": {FRAC_PI_2}, "scale": [0.5, 0.5]}}"#
        )),
        base64(&test_png())
    );
    let s = load(&write_gltf(&tmp, "xf", &bin, &accessors, &rest));
    assert!(s.warnings.is_empty(), "{}", warnings(&s));
    let uvs = s.uvs.as_ref().expect("texture coordinates");
    assert_eq!(
        &uvs[0..2],
        &per_triangle(uv1)[..],
        "TEXCOORD_1, as texCoord says"
    );
    assert_eq!(&uvs[2..4], &per_triangle(QUAD_UV)[..], "TEXCOORD_0");

    // Scale (2, 3), then a quarter turn (u, v) -> (v, -u), then the offset.
    let xf = map_of(&s, 0).expect("textured").transform;
    for (uv, want) in [
        ([0.0, 0.0], [0.5, 0.25]),
        ([1.0, 0.0], [0.5, -1.75]),
        ([0.0, 1.0], [3.5, 0.25]),
        ([1.0, 1.0], [3.5, -1.75]),
    ] {
        assert_close2(
            xf.transform_point2(uv.into()),
            want.into(),
            &format!("{uv:?}"),
        );
    }
    let xf = map_of(&s, 2).expect("textured").transform;
    for (uv, want) in [
        ([0.0, 0.0], [0.0, 1.0]),
        ([1.0, 0.0], [0.0, 0.5]),
        ([0.0, 1.0], [0.5, 1.0]),
        ([1.0, 1.0], [0.5, 0.5]),
    ] {
        assert_close2(
            xf.transform_point2(uv.into()),
            want.into(),
            &format!("{uv:?}"),
        );
    }
}

/// TEXCOORD_n may be normalized unsigned bytes or shorts (glTF 2.0
/// 3.7.2.1), read as value / 255 or / 65535, and sparse, as positions.
#[test]
fn texcoords_may_be_normalized_integers_or_sparse() {
    let tmp = TempDir::new("gltf-texcoord-types");
    let (mut bin, mut accessors) = quad();
    // Bytes, each element padded to 4 bytes as vertex attributes must be.
    let bytes = bin.view(
        &[0, 255, 0, 0, 255, 255, 0, 0, 255, 0, 0, 0, 0, 51, 0, 0],
        r#", "byteStride": 4"#,
    );
    let shorts: Vec<u8> = [0u16, 65535, 65535, 65535, 65535, 0, 0, 13107]
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    let shorts = bin.view(&shorts, "");
    let sparse_idx = bin.view(&[1, 3], "");
    let sparse_val = bin.view(&f32_bytes(&[1.0, 1.0, 0.5, 0.25]), "");
    accessors.extend([
        format!(r#"{{"bufferView": {bytes}, "componentType": 5121, "normalized": true, "count": 4, "type": "VEC2"}}"#),
        format!(r#"{{"bufferView": {shorts}, "componentType": 5123, "normalized": true, "count": 4, "type": "VEC2"}}"#),
        format!(
            r#"{{"componentType": 5126, "count": 4, "type": "VEC2", "sparse": {{"count": 2,
                "indices": {{"bufferView": {sparse_idx}, "componentType": 5121}},
                "values": {{"bufferView": {sparse_val}}}}}}}"#
        ),
    ]);
    let rest = format!(
        r#"  "meshes": [{{"primitives": [
    {{"attributes": {{"POSITION": 0, "TEXCOORD_0": 3}}, "indices": 1, "material": 0}},
    {{"attributes": {{"POSITION": 0, "TEXCOORD_0": 4}}, "indices": 1, "material": 0}},
    {{"attributes": {{"POSITION": 0, "TEXCOORD_0": 5}}, "indices": 1, "material": 0}}
  ]}}],
  "materials": [{}],
  "textures": [{{"source": 0}}],
  "images": [{{"uri": "data:image/png;base64,{}"}}]"#,
        textured(0),
        base64(&test_png())
    );
    let s = load(&write_gltf(&tmp, "types", &bin, &accessors, &rest));
    assert!(s.warnings.is_empty(), "{}", warnings(&s));
    let uvs = s.uvs.as_ref().expect("texture coordinates");
    let integers = per_triangle([[0.0, 1.0], [1.0, 1.0], [1.0, 0.0], [0.0, 0.2]]);
    for (k, what) in [(0, "UNSIGNED_BYTE"), (2, "UNSIGNED_SHORT")] {
        for (got, want) in uvs[k..k + 2]
            .iter()
            .flatten()
            .zip(integers.iter().flatten())
        {
            assert_close2(*got, *want, what);
        }
    }
    assert_eq!(
        &uvs[4..6],
        &per_triangle([[0.0, 0.0], [1.0, 1.0], [0.0, 0.0], [0.5, 0.25]])[..],
        "sparse"
    );
}

fn uri(u: &str) -> String {
    format!(r#"{{"uri": "{u}"}}"#)
}

/// Broken textures cost only themselves: the file loads, the material
/// keeps its plain base colour (no map, so no coordinates are read), and
/// a warning names the glTF's image or texture, or the image file.
#[test]
fn unusable_images_are_warned_about_and_the_scene_still_loads() {
    let tmp = TempDir::new("gltf-bad-images");
    tmp.write("bad.png", b"\x89PNG\r\n\x1a\n not really");
    let garbage = base64(b"\x89PNG\r\n\x1a\n not really either");
    let data_uri = format!("data:image/png;base64,{garbage}");
    // (file stem, texture, image, what the warning must say)
    let cases: [(&str, &str, String, &[&str]); 9] = [
        (
            "missing",
            r#"{"source": 0}"#,
            uri("missing.png"),
            &["missing.png", "image 0", "cannot read"],
        ),
        (
            "corrupt",
            r#"{"source": 0}"#,
            uri("bad.png"),
            &["bad.png", "image 0", "cannot decode"],
        ),
        (
            "corrupt-data",
            r#"{"source": 0}"#,
            uri(&data_uri),
            &["corrupt-data.gltf image 0", "cannot decode"],
        ),
        (
            "bad-base64",
            r#"{"source": 0}"#,
            uri("data:image/png;base64,#!?"),
            &["bad-base64.gltf image 0", "data URI"],
        ),
        (
            "image-range",
            r#"{"source": 3}"#,
            uri("bad.png"),
            &["image-range.gltf texture 0", "image 3 is out of range"],
        ),
        (
            "no-source",
            "{}",
            uri("bad.png"),
            &["no-source.gltf texture 0", "no image"],
        ),
        (
            "view-range",
            r#"{"source": 0}"#,
            r#"{"bufferView": 9, "mimeType": "image/png"}"#.into(),
            &["view-range.gltf image 0", "bufferView 9 is out of range"],
        ),
        (
            "webp",
            r#"{"source": 0}"#,
            r#"{"bufferView": 0, "mimeType": "image/webp"}"#.into(),
            &["webp.gltf image 0", "image/webp"],
        ),
        (
            "remote",
            r#"{"source": 0}"#,
            uri("https://example.com/t.png"),
            &["remote.gltf image 0", "https://example.com/t.png"],
        ),
    ];
    let (bin, accessors) = quad();
    for (stem, texture, image, needles) in cases {
        let rest = format!(
            r#"  "meshes": [{{"primitives": [{{"attributes": {{"POSITION": 0, "TEXCOORD_0": 2}}, "indices": 1, "material": 0}}]}}],
  "materials": [{{"pbrMetallicRoughness": {{"baseColorTexture": {{"index": 0}}, "baseColorFactor": [0.2, 0.4, 0.6, 1], "metallicFactor": 0}}}}],
  "textures": [{texture}],
  "images": [{image}]"#
        );
        let s = load(&write_gltf(&tmp, stem, &bin, &accessors, &rest));
        let w = warnings(&s);
        assert_eq!(s.triangles.len(), 2, "{stem}: {w}");
        let m = &s.materials[s.material_of[0] as usize];
        assert!(m.kd_map.is_none(), "{stem}");
        assert_close(m.kd, Vec3::new(0.2, 0.4, 0.6), stem);
        assert!(s.uvs.is_none(), "{stem}: coordinates read for no texture");
        for n in needles {
            assert!(w.contains(n), "{stem}: no `{n}` in {w}");
        }
    }
}

/// References out of range that the gltf crate's validation would refuse
/// the file for: a material's texture index is dropped and a texture's
/// sampler index replaced by the default sampler, each with a warning.
#[test]
fn texture_and_sampler_indices_out_of_range_are_warned_about() {
    let tmp = TempDir::new("gltf-bad-indices");
    let (bin, accessors) = quad();
    let rest = format!(
        r#"  "meshes": [{{"primitives": [
    {{"attributes": {{"POSITION": 0, "TEXCOORD_0": 2}}, "indices": 1, "material": 0}},
    {{"attributes": {{"POSITION": 0, "TEXCOORD_0": 2}}, "indices": 1, "material": 1}}
  ]}}],
  "materials": [{}, {{"normalTexture": {{"index": 8}}}}],
  "textures": [{{"source": 0, "sampler": 4}}],
  "images": [{{"uri": "data:image/png;base64,{}"}}]"#,
        textured(0),
        base64(&test_png())
    );
    let s = load(&write_gltf(&tmp, "indices", &bin, &accessors, &rest));
    let w = warnings(&s);
    assert!(w.contains("texture 0: sampler 4 is out of range"), "{w}");
    assert!(
        w.contains("material 1 normalTexture: texture 8 is out of range"),
        "{w}"
    );
    let map = map_of(&s, 0).expect("still textured");
    assert_eq!(map.wrap, [Wrap::Repeat; 2], "default sampler");
    assert!(map_of(&s, 2).is_none());
}

/// A textured material on a primitive without the TEXCOORD set it reads:
/// one warning counting such primitives; the material keeps its map.
#[test]
fn primitives_without_the_texcoord_set_are_counted_in_one_warning() {
    let tmp = TempDir::new("gltf-no-texcoord");
    let (bin, accessors) = quad();
    let rest = format!(
        r#"  "meshes": [{{"primitives": [
    {{"attributes": {{"POSITION": 0}}, "indices": 1, "material": 0}},
    {{"attributes": {{"POSITION": 0, "TEXCOORD_0": 2}}, "indices": 1, "material": 1}}
  ]}}],
  "materials": [{}, {{"pbrMetallicRoughness": {{"baseColorTexture": {{"index": 0, "texCoord": 1}}}}}}],
  "textures": [{{"source": 0}}],
  "images": [{{"uri": "data:image/png;base64,{}"}}]"#,
        textured(0),
        base64(&test_png())
    );
    let s = load(&write_gltf(&tmp, "no-uv", &bin, &accessors, &rest));
    let w = warnings(&s);
    assert!(
        w.contains("2 primitives have a material with a base colour texture but not the TEXCOORD set it reads"),
        "{w}"
    );
    assert!(map_of(&s, 0).is_some() && map_of(&s, 2).is_some());
    assert!(s.uvs.is_none(), "no triangle has coordinates");
}

/// Textures the renderer does not read are still warned about; a MASK
/// material's base colour texture becomes its cut-out, without a warning.
#[test]
fn other_textures_are_warned_about_and_masked_alpha_cuts() {
    let tmp = TempDir::new("gltf-unused-textures");
    let (bin, accessors) = quad();
    let rest = format!(
        r#"  "meshes": [{{"primitives": [{{"attributes": {{"POSITION": 0, "TEXCOORD_0": 2}}, "indices": 1, "material": 0}}]}}],
  "materials": [{{"alphaMode": "MASK", "normalTexture": {{"index": 0}}, "occlusionTexture": {{"index": 0}},
    "pbrMetallicRoughness": {{"baseColorTexture": {{"index": 0}}}}}}],
  "textures": [{{"source": 0}}],
  "images": [{{"uri": "data:image/png;base64,{}"}}]"#,
        base64(&test_png())
    );
    let s = load(&write_gltf(&tmp, "unused", &bin, &accessors, &rest));
    let w = warnings(&s);
    assert!(
        w.contains("1 materials have normal, occlusion textures: ignored"),
        "{w}"
    );
    assert!(!w.contains("alpha"), "{w}");
    let cut = s.materials[0].cutout.as_ref().expect("a cut-out");
    assert_eq!((cut.cutoff, cut.factor), (0.5, 1.0));
    assert_eq!(cut.map.as_ref(), map_of(&s, 0));
    assert!(!w.contains("base colour textures are ignored"), "{w}");
    assert!(map_of(&s, 0).is_some());
}

/// The width and height in a PNG's IHDR chunk, read without a decoder.
fn png_size(bytes: &[u8]) -> (u32, u32) {
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "a PNG");
    assert_eq!(&bytes[12..16], b"IHDR");
    let word =
        |at: usize| u32::from_be_bytes([bytes[at], bytes[at + 1], bytes[at + 2], bytes[at + 3]]);
    (word(16), word(20))
}

/// The shared BoxTextured sample, with its PNG beside the .gltf and
/// inside the .glb: every triangle has coordinates within the TEXCOORD_0
/// accessor's min and max ([0, 6] x [0, 1]), and the material the
/// texture at the PNG's own size, read with its sampler (REPEAT, LINEAR,
/// NEAREST_MIPMAP_LINEAR).
#[test]
fn the_shared_box_textured_loads_its_texture() {
    let Some(root) = shared_scenes("skipped") else {
        return;
    };
    let dir = root.join("gltf/BoxTextured");
    let png = std::fs::read(dir.join("glTF/CesiumLogoFlat.png")).expect("the sample's PNG");
    let size = png_size(&png);
    for rel in ["glTF/BoxTextured.gltf", "glTF-Binary/BoxTextured.glb"] {
        let s = load(&dir.join(rel));
        let w = warnings(&s);
        assert_eq!(s.triangles.len(), 12, "{rel}: {w}");
        assert!(!w.contains("texture"), "{rel}: {w}");
        let map = map_of(&s, 0).expect("textured");
        assert_eq!(map.texture.size(), size, "{rel}");
        assert_eq!(map.wrap, [Wrap::Repeat; 2]);
        assert_eq!(
            (map.magnify, map.minify, map.mipmaps),
            (Filter::Linear, Filter::Nearest, true)
        );
        let uvs = s.uvs.as_ref().expect("texture coordinates");
        assert_eq!(uvs.len(), 12);
        for (k, tri) in uvs.iter().enumerate() {
            assert!(
                tri.iter()
                    .all(|c| (0.0..=6.0).contains(&c.x) && (0.0..=1.0).contains(&c.y)),
                "{rel}: triangle {k}: {tri:?}"
            );
            let area = (tri[1] - tri[0]).perp_dot(tri[2] - tri[0]);
            assert!(
                area.abs() > 0.0,
                "{rel}: triangle {k} has degenerate coordinates"
            );
        }
    }
}

/// `COLOR_0` multiplies the base colour (glTF 2.0, 3.7.2.1): float VEC4
/// (alpha dropped) and normalized unsigned byte VEC3 give the same linear
/// colours at the corners, which the scene holds per triangle; a COLOR_0
/// of the wrong type is a warning naming the primitive, and white.
#[test]
fn vertex_colours_are_read_as_linear_rgb() {
    let tmp = TempDir::new("gltf-colours");
    let colours: [[f32; 3]; 4] = [
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
        [1.0, 1.0, 1.0],
    ];
    let rest = r#"  "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "COLOR_0": 3}, "indices": 1}]}]"#;
    let expected: Vec<[Vec3; 3]> = QUAD_INDICES
        .chunks(3)
        .map(|t| std::array::from_fn(|k| Vec3::from_array(colours[usize::from(t[k])])))
        .collect();
    for (stem, bytes, ty) in [
        (
            "float4",
            f32_bytes(
                &colours
                    .iter()
                    .flat_map(|c| [c[0], c[1], c[2], 0.5])
                    .collect::<Vec<_>>(),
            ),
            r#""componentType": 5126, "type": "VEC4""#,
        ),
        (
            "byte3",
            colours
                .iter()
                .flat_map(|c| c.map(|v| (v * 255.0) as u8))
                .collect(),
            r#""componentType": 5121, "normalized": true, "type": "VEC3""#,
        ),
    ] {
        let (mut bin, mut accessors) = quad();
        let view = bin.view(&bytes, "");
        accessors.push(format!(r#"{{"bufferView": {view}, {ty}, "count": 4}}"#));
        let s = load(&write_gltf(&tmp, stem, &bin, &accessors, rest));
        assert!(s.warnings.is_empty(), "{stem}: {}", warnings(&s));
        let got = s
            .colors
            .as_ref()
            .unwrap_or_else(|| panic!("{stem}: colours"));
        for (t, (g, e)) in got.iter().zip(&expected).enumerate() {
            for k in 0..3 {
                assert_close(g[k], e[k], &format!("{stem} triangle {t} corner {k}"));
            }
        }
    }
    let (mut bin, mut accessors) = quad();
    let view = bin.view(&[0u8; 16], "");
    accessors.push(format!(
        r#"{{"bufferView": {view}, "componentType": 5121, "type": "VEC4", "count": 4}}"#
    ));
    let s = load(&write_gltf(&tmp, "unnormalized", &bin, &accessors, rest));
    let w = warnings(&s);
    assert!(
        w.contains("mesh 0 primitive 0 COLOR_0") && w.contains("white used"),
        "{w}"
    );
    assert!(s.colors.is_none());
}

/// KHR_materials_pbrSpecularGlossiness (archived, but in many older
/// exports, and allowed as required): its diffuse factor and texture give
/// k_d and its texture map, its specular factor k_s; glossiness 1 is the
/// sharpest highlight. A JPEG declared as `image/jpg` (a common slip) is
/// read by its content.
#[test]
fn specular_glossiness_materials_keep_their_diffuse_texture() {
    let tmp = TempDir::new("gltf-specgloss");
    let (bin, accessors) = quad();
    let mut jpeg = std::io::Cursor::new(Vec::new());
    image::RgbImage::from_pixel(4, 2, image::Rgb([200, 100, 50]))
        .write_to(&mut jpeg, image::ImageFormat::Jpeg)
        .expect("encode jpeg");
    let rest = format!(
        r#"  "extensionsUsed": ["KHR_materials_pbrSpecularGlossiness"],
  "extensionsRequired": ["KHR_materials_pbrSpecularGlossiness"],
  "meshes": [{{"primitives": [{{"attributes": {{"POSITION": 0, "TEXCOORD_0": 2}}, "indices": 1, "material": 0}}]}}],
  "materials": [{{"extensions": {{"KHR_materials_pbrSpecularGlossiness": {{
    "diffuseFactor": [0.5, 0.25, 1, 1], "diffuseTexture": {{"index": 0}},
    "specularFactor": [0.1, 0.2, 0.3], "glossinessFactor": 1}}}}}}],
  "textures": [{{"source": 0}}],
  "images": [{{"uri": "data:image/jpg;base64,{jpeg}"}}]"#,
        jpeg = base64(&jpeg.into_inner())
    );
    let s = load(&write_gltf(&tmp, "sg", &bin, &accessors, &rest));
    assert!(s.warnings.is_empty(), "{}", warnings(&s));
    let m = &s.materials[s.material_of[0] as usize];
    assert_close(m.kd, Vec3::new(0.5, 0.25, 1.0), "kd");
    assert_close(m.ks, Vec3::new(0.1, 0.2, 0.3), "ks");
    assert_eq!((m.shininess, m.kr), (10_000.0, Vec3::ZERO));
    let map = m.kd_map.as_ref().expect("the diffuse texture");
    assert_eq!(map.texture.size(), (4, 2));
    assert!(s.uvs.is_some());
}

/// alphaMode MASK through the renderer: coverage is the base colour
/// texture's alpha times the factor's, kept at or above alphaCutoff. With
/// a factor of 0.8 and a cutoff of 0.3, alphas 255 and 100 (0.8 x 100 /
/// 255 = 0.31) are kept and 50 and 0 are holes: the top half of the quad
/// stays. BLEND cuts at 0.5 (0.8 x 100 / 255 < 0.5 too: the top left
/// only), and OPAQUE ignores alpha.
#[test]
fn alpha_mask_cuts_the_quad_at_its_cutoff_times_the_factor() {
    let tmp = TempDir::new("gltf-mask");
    let (bin, accessors) = quad();
    let alpha = [255u8, 100, 50, 0];
    let texels: Vec<[u8; 4]> = (0..64)
        .map(|i| alpha[usize::from(i % 8 >= 4) + 2 * usize::from(i / 8 >= 4)])
        .map(|a| [255, 255, 255, a])
        .collect();
    let image = base64(&png(8, 8, &texels));
    tmp.write(
        "s.toml",
        "[render]\nwidth = 40\nheight = 40\nbackground = [0.0, 0.0, 0.0]\n\
         [camera]\neye = [0.5, 0.5, 2.0]\ntarget = [0.5, 0.5, 0.0]\nvfov = 40.0\n\
         [[light]]\nposition = [0.5, 0.5, 2.0]\nintensity = [5.0, 5.0, 5.0]\n\
         [[mesh]]\nfile = \"mask.gltf\"\n",
    );
    for (mode, kept) in [
        (
            r#""alphaMode": "MASK", "alphaCutoff": 0.3"#,
            [[true, true], [false, false]],
        ),
        (r#""alphaMode": "BLEND""#, [[true, false], [false, false]]),
        (r#""alphaMode": "OPAQUE""#, [[true, true], [true, true]]),
    ] {
        let rest = format!(
            r#"  "meshes": [{{"primitives": [{{"attributes": {{"POSITION": 0, "TEXCOORD_0": 2}}, "indices": 1, "material": 0}}]}}],
  "materials": [{{{mode}, "pbrMetallicRoughness": {{"baseColorFactor": [1, 1, 1, 0.8], "baseColorTexture": {{"index": 0}}}}}}],
  "textures": [{{"source": 0}}],
  "images": [{{"uri": "data:image/png;base64,{image}"}}]"#
        );
        write_gltf(&tmp, "mask", &bin, &accessors, &rest);
        let (frame, camera) = lightmesh_tests::robust::render_file(&tmp.path("s.toml"));
        lightmesh_tests::robust::assert_cut_quadrants(&frame, &camera, (0.0, 1.0), kept, mode);
    }
}
