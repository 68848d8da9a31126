//! glTF 2.0 (`.gltf` with external or embedded buffers, and `.glb`).
//!
//! The gltf crate parses and validates the JSON and loads the buffers;
//! images are decoded here, and only those a material's base colour
//! texture uses (the renderer reads no other texture). Everything the
//! crate trusts is checked here before use, because a panic would abort
//! the renderer: the GLB container layout, required extensions, buffer
//! files, every accessor's byte range (read by [`super::accessor`]), every
//! vertex and joint index, finite positions, and that the nodes form
//! strict trees. A texture that cannot be used (a missing or corrupt
//! image, an index out of range) is a warning, not an error: the material
//! keeps its base colour factor.
//!
//! The scene is the default one (`scene`), else scene 0. Each node that
//! references a mesh adds that mesh's triangles transformed to world space
//! as one object, so a mesh used by two nodes appears twice. The mesh is
//! drawn as its default pose shows it: morph targets at their default
//! weights, and a skinned mesh placed by its joints.

use std::borrow::Cow;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use glam::{Affine2, Mat2, Mat3, Mat4, Vec2, Vec3, Vec4};
use gltf::khr_lights_punctual::Kind;
use gltf::material::AlphaMode;
use gltf::mesh::{Mode, Semantic};
use lightmesh_core::{Emission, EmissionError, Spot};
use rayon::prelude::*;

use super::accessor::{
    read_colors, read_indices, read_joints, read_mat4, read_vec2, read_vec3, read_weights,
    AccessorError,
};
use super::builder::{Corners, SceneBuilder};
use super::images::ImageFiles;
use crate::cutout::{Channel, Cutout};
use crate::texture::{Filter, Texture, TextureMap, Wrap};
use crate::{CameraSpec, Material, PointLight, Scene, SceneError};

/// Extensions a file may require, all implemented (KHR_texture_transform
/// for base colour textures, the only ones read; specular-glossiness
/// through [`specular_glossiness_to_material`]; KHR_mesh_quantization
/// through the accessor readers, which take its integer attribute types).
const SUPPORTED_REQUIRED: &[&str] = &[
    "KHR_lights_punctual",
    "KHR_materials_pbrSpecularGlossiness",
    "KHR_mesh_quantization",
    "KHR_texture_transform",
];

pub(crate) fn load(path: &Path, files: &mut ImageFiles) -> Result<Scene, SceneError> {
    let _span = tracing::info_span!("load_gltf", path = %path.display()).entered();
    let bytes = std::fs::read(path).map_err(|source| SceneError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let mut b = SceneBuilder::new(path);
    let is_glb = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("glb"));
    if is_glb || bytes.starts_with(b"glTF") {
        check_glb(&bytes).map_err(|m| b.invalid(m))?;
    }
    let gltf::Gltf { document, blob } = gltf::Gltf::from_slice_without_validation(&bytes)
        .map_err(|e| b.invalid(format!("not valid glTF: {e}")))?;
    check_required_extensions(&document).map_err(|m| b.invalid(m))?;
    let mut json = document.into_json();
    // The gltf crate's validation refuses a required extension it does
    // not know; this one lives in our accessor readers, checked above.
    json.extensions_required
        .retain(|e| e != "KHR_mesh_quantization");
    check_unvalidated(&json).map_err(|m| b.invalid(m))?;
    let file = path.file_name().map_or_else(
        || path.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    let (texture_warnings, broken_images) = tidy_textures(&mut json, &file);
    for w in texture_warnings {
        b.warn(w);
    }
    for w in tidy_transforms(&mut json).map_err(|m| b.invalid(m))? {
        b.warn(w);
    }
    let positionless = drop_positionless(&mut json);
    let document = gltf::Document::from_json(json).map_err(|e| b.invalid(e.to_string()))?;
    let dir = path.parent().unwrap_or(Path::new(""));
    check_buffer_files(&document, dir).map_err(|m| b.invalid(m))?;
    let buffers = gltf::import_buffers(&document, Some(dir), blob)
        .map_err(|e| b.invalid(format!("cannot load buffers: {e}")))?;
    let buffers: Vec<&[u8]> = buffers.iter().map(|d| d.0.as_slice()).collect();
    let world = world_transforms(&document).map_err(|m| b.invalid(m))?;

    let Some(scene) = document
        .default_scene()
        .or_else(|| document.scenes().next())
    else {
        b.warn("the file has no scene: nothing to render");
        return b.finish();
    };
    let mut walk = Walk {
        b: &mut b,
        buffers: &buffers,
        world: &world,
        materials: HashMap::new(),
        images: Images {
            json: document.as_json(),
            buffers: &buffers,
            dir,
            file,
            broken: broken_images,
            decoded: HashMap::new(),
            prefetched: HashMap::new(),
            files,
        },
        notes: Notes {
            no_positions: positionless,
            ..Notes::default()
        },
    };
    walk.images.prefetch(diffuse_images(&document));
    walk.scene(&scene)?;
    let notes = std::mem::take(&mut walk.notes);
    notes.report(&mut b);
    warn_ignored_material_features(&mut b, &document);
    b.finish()
}

/// Checks the GLB container (header, chunk headers, lengths) so that no
/// truncated or inconsistent file reaches the gltf crate.
fn check_glb(bytes: &[u8]) -> Result<(), String> {
    let word = |at: usize| -> Option<u32> {
        let b = bytes.get(at..at + 4)?;
        Some(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    };
    if bytes.len() < 12 {
        return Err(format!(
            "truncated GLB: {} bytes, the header alone needs 12",
            bytes.len()
        ));
    }
    if &bytes[..4] != b"glTF" {
        return Err("not a GLB file: the magic number is not `glTF`".to_string());
    }
    let version = word(4).unwrap_or(0);
    if version != 2 {
        return Err(format!("unsupported GLB version {version} (expected 2)"));
    }
    let length = word(8).unwrap_or(0) as usize;
    if length != bytes.len() {
        let what = if length > bytes.len() {
            "truncated GLB"
        } else {
            "inconsistent GLB"
        };
        return Err(format!(
            "{what}: the header says {length} bytes, the file has {}",
            bytes.len()
        ));
    }
    let mut at = 12;
    let mut chunk = 0;
    while at < bytes.len() {
        let (Some(len), Some(kind)) = (word(at), word(at + 4)) else {
            return Err(format!(
                "truncated GLB: chunk {chunk} header at byte {at} is incomplete"
            ));
        };
        let len = len as usize;
        if len % 4 != 0 {
            return Err(format!(
                "GLB chunk {chunk} length {len} is not a multiple of 4"
            ));
        }
        let remaining = bytes.len() - (at + 8);
        if len > remaining {
            return Err(format!(
                "truncated GLB: chunk {chunk} claims {len} bytes, {remaining} remain in the file"
            ));
        }
        if chunk == 0 && kind != u32::from_le_bytes(*b"JSON") {
            return Err("GLB: the first chunk is not the JSON chunk".to_string());
        }
        at += 8 + len;
        chunk += 1;
    }
    if chunk == 0 {
        return Err("truncated GLB: no JSON chunk".to_string());
    }
    Ok(())
}

fn check_required_extensions(doc: &gltf::Document) -> Result<(), String> {
    let unsupported: Vec<&str> = doc
        .extensions_required()
        .filter(|e| !SUPPORTED_REQUIRED.contains(e))
        .collect();
    if unsupported.is_empty() {
        Ok(())
    } else {
        Err(format!(
            "requires unsupported glTF extension(s): {} (supported: {})",
            unsupported.join(", "),
            SUPPORTED_REQUIRED.join(", ")
        ))
    }
}

/// Checks what the gltf crate trusts without checking: its validation
/// (gltf 1.4) does not bound a primitive attribute's accessor index before
/// reading that accessor, nor require the `perspective` or `orthographic`
/// object of a camera of that type, and the crate then indexes or unwraps
/// them: a panic. Found by fuzzing
/// (tests/data/fuzz/position-accessor-out-of-range.gltf,
/// camera-without-projection.gltf).
fn check_unvalidated(root: &gltf::json::Root) -> Result<(), String> {
    use gltf::json::validation::Checked;
    let n = root.accessors.len();
    for (m, mesh) in root.meshes.iter().enumerate() {
        for (p, prim) in mesh.primitives.iter().enumerate() {
            for (semantic, index) in &prim.attributes {
                if index.value() >= n {
                    return Err(format!(
                        "meshes[{m}].primitives[{p}].attributes.{}: accessor {} is out of bounds (the file has {n})",
                        semantic.to_string(),
                        index.value()
                    ));
                }
            }
        }
    }
    for (i, c) in root.cameras.iter().enumerate() {
        use gltf::json::camera::Type;
        let ok = match c.type_ {
            Checked::Valid(Type::Perspective) => c.perspective.is_some(),
            Checked::Valid(Type::Orthographic) => c.orthographic.is_some(),
            Checked::Invalid => false,
        };
        if !ok {
            return Err(format!(
                "cameras[{i}]: the type is unknown or its `perspective`/`orthographic` object is missing"
            ));
        }
    }
    Ok(())
}

/// Removes the primitives without a POSITION attribute, which glTF 2.0
/// (3.7.2.1) says a client should skip but the gltf crate's validation
/// rejects, failing the whole file; returns how many (they are reported
/// with the other skipped primitives). Later primitives' indices in
/// messages then count without them.
fn drop_positionless(root: &mut gltf::json::Root) -> usize {
    use gltf::json::mesh::Semantic;
    use gltf::json::validation::Checked;
    let mut dropped = 0;
    for mesh in &mut root.meshes {
        let before = mesh.primitives.len();
        mesh.primitives.retain(|p| {
            p.attributes
                .contains_key(&Checked::Valid(Semantic::Positions))
        });
        dropped += before - mesh.primitives.len();
    }
    dropped
}

/// Makes harmless the texture references that the gltf crate's validation
/// would refuse the whole file for, so that a broken texture costs only
/// the texture: a material's texture index out of range is dropped, and a
/// texture's sampler out of range falls back to the default sampler (each
/// with a returned warning); a texture whose image is out of range (or
/// missing, as when only an extension such as EXT_texture_webp gives one)
/// is pointed at an empty image appended for it, and an image whose
/// bufferView is out of range is emptied. The second value says why each
/// such image cannot be read, for the warning [`Images::get`] gives if a
/// material uses it. `file` names the glTF in those messages.
fn tidy_textures(root: &mut gltf::json::Root, file: &str) -> (Vec<String>, HashMap<usize, String>) {
    let mut warnings = Vec::new();
    let mut broken = HashMap::new();
    let n_textures = root.textures.len();
    for (m, mat) in root.materials.iter_mut().enumerate() {
        let pbr = &mut mat.pbr_metallic_roughness;
        let bad = [
            (
                "baseColorTexture",
                take_if(&mut pbr.base_color_texture, |t| t.index.value(), n_textures),
            ),
            (
                "metallicRoughnessTexture",
                take_if(
                    &mut pbr.metallic_roughness_texture,
                    |t| t.index.value(),
                    n_textures,
                ),
            ),
            (
                "normalTexture",
                take_if(&mut mat.normal_texture, |t| t.index.value(), n_textures),
            ),
            (
                "occlusionTexture",
                take_if(&mut mat.occlusion_texture, |t| t.index.value(), n_textures),
            ),
            (
                "emissiveTexture",
                take_if(&mut mat.emissive_texture, |t| t.index.value(), n_textures),
            ),
        ];
        for (slot, t) in bad {
            if let Some(t) = t {
                warnings.push(format!(
                    "material {m} {slot}: texture {t} is out of range (the file has {n_textures}): ignored"
                ));
            }
        }
    }
    let n_samplers = root.samplers.len();
    let n_images = root.images.len();
    for (t, texture) in root.textures.iter_mut().enumerate() {
        if let Some(s) = texture.sampler.filter(|s| s.value() >= n_samplers) {
            texture.sampler = None;
            warnings.push(format!(
                "texture {t}: sampler {} is out of range (the file has {n_samplers}): the default sampler is used",
                s.value()
            ));
        }
        let source = texture.source.value();
        if source < n_images {
            continue;
        }
        // The gltf crate marks a missing `source` with u32::MAX.
        let why = if source == u32::MAX as usize {
            format!("{file} texture {t} has no image (extensions that give one, such as EXT_texture_webp, are not read)")
        } else {
            format!("{file} texture {t}: image {source} is out of range (the file has {n_images})")
        };
        broken.insert(root.images.len(), why);
        texture.source = gltf::json::Index::push(&mut root.images, empty_image());
    }
    let n_views = root.buffer_views.len();
    for (i, image) in root.images.iter_mut().enumerate().take(n_images) {
        let Some(v) = image.buffer_view.filter(|v| v.value() >= n_views) else {
            continue;
        };
        broken.insert(
            i,
            format!(
                "{file} image {i}: bufferView {} is out of range (the file has {n_views})",
                v.value()
            ),
        );
        *image = empty_image();
    }
    (warnings, broken)
}

/// Takes the value out of `slot` when its `index` is `n` or more; returns
/// that index.
fn take_if<T>(slot: &mut Option<T>, index: impl Fn(&T) -> usize, n: usize) -> Option<usize> {
    let i = slot.as_ref().map(index).filter(|&i| i >= n)?;
    *slot = None;
    Some(i)
}

/// An image with no data, which validation accepts and [`Images::get`]
/// never reads (its index is among the broken ones).
fn empty_image() -> gltf::json::Image {
    gltf::json::Image {
        buffer_view: None,
        mime_type: None,
        name: None,
        uri: None,
        extensions: None,
        extras: Default::default(),
    }
}

/// Checks that each external buffer file exists, so the error names it
/// (the gltf crate reports only the OS error), and that its URI decodes
/// (the gltf crate panics on a percent-encoding that is not UTF-8).
fn check_buffer_files(doc: &gltf::Document, dir: &Path) -> Result<(), String> {
    for buffer in doc.buffers() {
        let gltf::buffer::Source::Uri(uri) = buffer.source() else {
            continue;
        };
        if uri.contains(':') {
            continue;
        }
        let i = buffer.index();
        let decoded = percent_decode(uri)
            .ok_or_else(|| format!("buffer {i}: URI `{uri}` is not valid UTF-8 once decoded"))?;
        let file = dir.join(&decoded);
        std::fs::metadata(&file)
            .map_err(|e| format!("buffer {i}: cannot read `{}`: {e}", file.display()))?;
    }
    Ok(())
}

/// Decodes `%XX` escapes; malformed escapes stay as they are. `None` when
/// the result is not UTF-8.
fn percent_decode(s: &str) -> Option<String> {
    let bytes = s.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        // Exactly two hex digits, as the gltf crate's decoder reads them
        // (`from_str_radix` alone would take "+F" too).
        let hex = bytes
            .get(i + 1..i + 3)
            .filter(|h| h.iter().all(u8::is_ascii_hexdigit))
            .and_then(|h| std::str::from_utf8(h).ok())
            .and_then(|h| u8::from_str_radix(h, 16).ok());
        match (bytes[i], hex) {
            (b'%', Some(v)) => {
                out.push(v);
                i += 3;
            }
            (c, _) => {
                out.push(c);
                i += 1;
            }
        }
    }
    String::from_utf8(out).ok()
}

/// Normalises non-unit node rotations (glTF requires unit quaternions; a
/// longer one would also scale the mesh), refuses zero ones (the gltf
/// crate would make them the identity), and names nodes that give both a
/// matrix and TRS properties, which glTF forbids (the matrix is used, as
/// the gltf crate does). Returns the warnings.
fn tidy_transforms(root: &mut gltf::json::Root) -> Result<Vec<String>, String> {
    let mut warnings = Vec::new();
    let mut rescaled = Vec::new();
    for (i, node) in root.nodes.iter_mut().enumerate() {
        if node.matrix.is_some()
            && (node.translation.is_some() || node.rotation.is_some() || node.scale.is_some())
        {
            warnings.push(format!(
                "node {i} has both a matrix and translation/rotation/scale, which glTF forbids: the matrix is used"
            ));
        }
        let Some(q) = node.rotation.as_mut() else {
            continue;
        };
        let v = Vec4::from_array(q.0);
        // Scaled by its largest component first, so that a tiny one keeps
        // its direction. A zero or non-finite one has no rotation to give.
        let m = v.abs().max_element();
        if !(m > 0.0 && v.is_finite()) {
            return Err(format!("node {i}: rotation {:?} is not a rotation", q.0));
        }
        let u = v / m;
        if (v.length() - 1.0).abs() > 1e-3 {
            q.0 = (u / u.length()).to_array();
            rescaled.push(i.to_string());
        }
    }
    if !rescaled.is_empty() {
        warnings.push(format!(
            "rotations of nodes {} are not unit quaternions: normalised",
            rescaled.join(", ")
        ));
    }
    Ok(warnings)
}

/// Every node's world transform, after checking that the nodes form
/// strict trees and that each scene lists roots once (glTF 2.0, 3.5.2).
/// A node under two parents would be drawn once per path: 20 levels of
/// doubly listed children make 2^20 instances of the leaf's mesh from a
/// 52 KB file, more memory than any machine has. A skin's joints may lie
/// outside the drawn subtree, so every node gets its transform.
fn world_transforms(doc: &gltf::Document) -> Result<Vec<Mat4>, String> {
    let n = doc.nodes().len();
    let mut parent: Vec<Option<usize>> = vec![None; n];
    for node in doc.nodes() {
        let p = node.index();
        for c in node.children().map(|c| c.index()) {
            match parent[c] {
                Some(q) if q == p => {
                    return Err(format!("node {c} is listed twice among node {p}'s children"))
                }
                Some(q) => {
                    return Err(format!(
                        "node {c} is a child of both node {q} and node {p}: glTF nodes must form strict trees"
                    ))
                }
                None => parent[c] = Some(p),
            }
        }
    }
    // With one parent each, the roots' trees hold every node not on a
    // cycle; one left unreached is on one.
    let mut world: Vec<Option<Mat4>> = vec![None; n];
    let mut stack: Vec<(gltf::Node, Mat4)> = doc
        .nodes()
        .filter(|node| parent[node.index()].is_none())
        .map(|node| (node, Mat4::IDENTITY))
        .collect();
    while let Some((node, up)) = stack.pop() {
        let local = Mat4::from_cols_array_2d(&node.transform().matrix());
        if !local.is_finite() {
            return Err(format!("node {} has a non-finite transform", node.index()));
        }
        let w = up * local;
        world[node.index()] = Some(w);
        stack.extend(node.children().map(|c| (c, w)));
    }
    if let Some(i) = world.iter().position(Option::is_none) {
        return Err(format!(
            "node {i} is its own ancestor: the node graph has a cycle"
        ));
    }
    for scene in doc.scenes() {
        let mut listed = vec![false; n];
        for r in scene.nodes().map(|r| r.index()) {
            if let Some(p) = parent[r] {
                return Err(format!(
                    "scene {} lists node {r} as a root, but it is a child of node {p}",
                    scene.index()
                ));
            }
            if std::mem::replace(&mut listed[r], true) {
                return Err(format!("scene {} lists node {r} twice", scene.index()));
            }
        }
    }
    Ok(world.into_iter().flatten().collect())
}

/// Counts of things skipped or approximated, reported once per file.
#[derive(Debug, Default)]
struct Notes {
    skipped_modes: Vec<(&'static str, usize)>,
    /// Spot lights with an impossible cone or direction, lights with an
    /// impossible range: what was done about each.
    bad_lights: Vec<String>,
    extra_cameras: usize,
    orthographic: usize,
    bad_normals: Vec<String>,
    no_positions: usize,
    /// Primitives of a textured material without the TEXCOORD set its
    /// texture reads.
    no_texcoords: usize,
    bad_attributes: Vec<String>,
}

impl Notes {
    fn skip_mode(&mut self, mode: &'static str) {
        match self.skipped_modes.iter_mut().find(|(m, _)| *m == mode) {
            Some((_, n)) => *n += 1,
            None => self.skipped_modes.push((mode, 1)),
        }
    }

    fn report(self, b: &mut SceneBuilder) {
        for (mode, n) in self.skipped_modes {
            b.warn(format!(
                "{n} {mode} primitives skipped: only triangles are surfaces"
            ));
        }
        for w in self.bad_lights {
            b.warn(w);
        }
        if self.orthographic > 0 {
            b.warn(format!(
                "{} orthographic cameras ignored",
                self.orthographic
            ));
        }
        if self.extra_cameras > 0 {
            b.warn(format!(
                "{} more cameras ignored: the first in the scene graph is used",
                self.extra_cameras
            ));
        }
        for w in self.bad_normals {
            b.warn(w);
        }
        if self.no_positions > 0 {
            b.warn(format!(
                "{} primitives without POSITION skipped",
                self.no_positions
            ));
        }
        if self.no_texcoords > 0 {
            b.warn(format!(
                "{} primitives have a material with a base colour texture but not the TEXCOORD set it reads: they have no texture coordinates",
                self.no_texcoords
            ));
        }
        for w in self.bad_attributes {
            b.warn(w);
        }
    }
}

struct Walk<'s, 'b> {
    b: &'s mut SceneBuilder,
    buffers: &'s [&'b [u8]],
    /// Every node's world transform.
    world: &'s [Mat4],
    /// glTF material index -> scene material index, and the TEXCOORD set
    /// its base colour texture reads (`None`: it has no usable texture).
    materials: HashMap<usize, (u32, Option<u32>)>,
    images: Images<'s>,
    notes: Notes,
}

impl Walk<'_, '_> {
    /// Depth first over the scene's node trees, in file order. An explicit
    /// stack keeps deep hierarchies off the call stack.
    fn scene(&mut self, scene: &gltf::Scene) -> Result<(), SceneError> {
        let mut stack: Vec<gltf::Node> = scene.nodes().collect();
        // Popped from the end: reversed, so nodes are visited in file order.
        stack.reverse();
        while let Some(node) = stack.pop() {
            self.node(&node)?;
            let first_child = stack.len();
            stack.extend(node.children());
            stack[first_child..].reverse();
        }
        Ok(())
    }

    fn node(&mut self, node: &gltf::Node) -> Result<(), SceneError> {
        let world = self.world[node.index()];
        if let Some(camera) = node.camera() {
            self.camera(&camera, &world);
        }
        if let Some(light) = node.light() {
            self.light(&light, node, &world);
        }
        let Some(mesh) = node.mesh() else {
            return Ok(());
        };
        let name = node
            .name()
            .or(mesh.name())
            .map_or_else(|| format!("node {}", node.index()), str::to_string);
        self.b.begin_object(&name);
        let pose = Pose {
            weights: self.morph_weights(node, &mesh)?,
            joints: node
                .skin()
                .map(|skin| self.joint_matrices(&skin))
                .transpose()?,
            rigid: Xform::new(world),
        };
        for prim in mesh.primitives() {
            self.primitive(&prim, mesh.index(), &pose)?;
        }
        Ok(())
    }

    /// The default morph weights (glTF 2.0, 3.7.2.2): the node's, else
    /// the mesh's, else none (every target at 0).
    fn morph_weights<'a>(
        &self,
        node: &gltf::Node<'a>,
        mesh: &gltf::Mesh<'a>,
    ) -> Result<&'a [f32], SceneError> {
        let weights = node.weights().or(mesh.weights()).unwrap_or(&[]);
        if let Some(k) = weights.iter().position(|w| !w.is_finite()) {
            return Err(self.b.invalid(format!(
                "node {}: morph weight {k} is not finite ({})",
                node.index(),
                weights[k]
            )));
        }
        for prim in mesh.primitives() {
            let targets = prim.morph_targets().count();
            if !weights.is_empty() && targets != weights.len() {
                return Err(self.b.invalid(format!(
                    "mesh {} primitive {}: {targets} morph targets for {} weights",
                    mesh.index(),
                    prim.index(),
                    weights.len()
                )));
            }
        }
        Ok(weights)
    }

    /// Each joint's world transform times its inverse bind matrix (glTF
    /// 2.0, 3.7.3.1; identity when the skin gives none).
    fn joint_matrices(&self, skin: &gltf::Skin) -> Result<Vec<Mat4>, SceneError> {
        let joints: Vec<usize> = skin.joints().map(|j| j.index()).collect();
        let what = |m: String| self.b.invalid(format!("skin {}: {m}", skin.index()));
        let bind = match skin.inverse_bind_matrices() {
            Some(acc) => read_mat4(&acc, self.buffers)
                .map_err(|e| what(format!("inverse bind matrices: {e}")))?,
            None => vec![Mat4::IDENTITY; joints.len()],
        };
        if bind.len() < joints.len() {
            return Err(what(format!(
                "{} inverse bind matrices for {} joints",
                bind.len(),
                joints.len()
            )));
        }
        let m: Vec<Mat4> = joints
            .iter()
            .zip(&bind)
            .map(|(&j, b)| self.world[j] * *b)
            .collect();
        match m.iter().position(|m| !m.is_finite()) {
            Some(k) => Err(what(format!("joint {k}'s matrix is not finite"))),
            None => Ok(m),
        }
    }

    fn camera(&mut self, camera: &gltf::Camera, world: &Mat4) {
        let gltf::camera::Projection::Perspective(p) = camera.projection() else {
            self.notes.orthographic += 1;
            return;
        };
        if self.b.camera.is_some() {
            self.notes.extra_cameras += 1;
            return;
        }
        let eye = world.transform_point3(Vec3::ZERO);
        let forward = world.transform_vector3(Vec3::NEG_Z).normalize_or_zero();
        let up = world.transform_vector3(Vec3::Y).normalize_or_zero();
        let vfov_deg = p.yfov().to_degrees();
        if forward == Vec3::ZERO || up == Vec3::ZERO || !(vfov_deg > 0.0 && vfov_deg < 180.0) {
            self.b.warn(format!(
                "camera {} has a degenerate view: ignored",
                camera.index()
            ));
            return;
        }
        // A target as far off as the eye's own magnitude: a unit step from
        // an eye at 1e6 would round to 1/16 and turn the view by a degree.
        let reach = eye.abs().max_element().max(1.0);
        self.b.camera = Some(CameraSpec {
            eye,
            target: eye + forward * reach,
            up,
            vfov_deg,
        });
    }

    /// KHR_lights_punctual intensity is in candela for point and spot
    /// lights; ours is radiant intensity per channel, so it is taken as
    /// `color * intensity` (docs/scene-format.md); a directional light's
    /// lux are its irradiance. Spot and directional lights shine down the
    /// node's -Z axis; `range` is not scaled by the node (the extension's
    /// rule) and a directional light has none.
    fn light(&mut self, light: &gltf::khr_lights_punctual::Light, node: &gltf::Node, world: &Mat4) {
        let name = light
            .name()
            .or(node.name())
            .map_or_else(|| format!("light {}", light.index()), str::to_string);
        let mut emission = Emission::EVERYWHERE;
        match light.kind() {
            Kind::Directional => {
                match Emission::directional(world.transform_vector3(Vec3::NEG_Z)) {
                    Ok(sun) => emission = sun,
                    Err(e) => {
                        self.notes
                            .bad_lights
                            .push(format!("light `{name}`: {e}: the light is skipped"));
                        return;
                    }
                }
            }
            Kind::Spot {
                inner_cone_angle,
                outer_cone_angle,
            } => {
                let axis = world.transform_vector3(Vec3::NEG_Z);
                match spot_cone(axis, inner_cone_angle, outer_cone_angle) {
                    Ok((spot, fixed)) => {
                        if let Some(fixed) = fixed {
                            self.notes
                                .bad_lights
                                .push(format!("light `{name}`: {fixed}"));
                        }
                        emission = emission.with_spot(spot);
                    }
                    Err(e) => {
                        self.notes
                            .bad_lights
                            .push(format!("light `{name}`: {e}: the light is skipped"));
                        return;
                    }
                }
            }
            Kind::Point => {}
        }
        if let Some(range) = light.range() {
            match emission.with_range(range) {
                Ok(ranged) => emission = ranged,
                Err(e) => self
                    .notes
                    .bad_lights
                    .push(format!("light `{name}`: {e}: it is ignored")),
            }
        }
        let intensity = Vec3::from(light.color()).max(Vec3::ZERO) * light.intensity().max(0.0);
        self.b.lights.push(PointLight {
            name,
            position: world.transform_point3(Vec3::ZERO),
            intensity,
            emission,
            shadow: crate::effects::ShadowMode::Auto,
        });
    }

    fn primitive(
        &mut self,
        prim: &gltf::Primitive,
        mesh: usize,
        pose: &Pose,
    ) -> Result<(), SceneError> {
        let what = |attr: &str| format!("mesh {mesh} primitive {} {attr}", prim.index());
        let mode = prim.mode();
        let skipped = match mode {
            Mode::Points => Some("POINTS"),
            Mode::Lines => Some("LINES"),
            Mode::LineLoop => Some("LINE_LOOP"),
            Mode::LineStrip => Some("LINE_STRIP"),
            Mode::Triangles | Mode::TriangleStrip | Mode::TriangleFan => None,
        };
        if let Some(name) = skipped {
            self.notes.skip_mode(name);
            return Ok(());
        }
        let Some(pos_acc) = prim.get(&Semantic::Positions) else {
            self.notes.no_positions += 1;
            return Ok(());
        };
        let err = |b: &SceneBuilder, attr: &str, e: AccessorError| {
            b.invalid(format!("{}: {e}", what(attr)))
        };
        let mut positions =
            read_vec3(&pos_acc, self.buffers).map_err(|e| err(self.b, "POSITION", e))?;
        self.morph(
            prim,
            pose.weights,
            &mut positions,
            |t| t.positions(),
            &what("POSITION target"),
        )?;
        if let Some(k) = positions.iter().position(|p| !p.is_finite()) {
            return Err(self.b.invalid(format!(
                "{}: vertex {k} is not finite ({:?})",
                what("POSITION"),
                positions[k]
            )));
        }
        let indices = match prim.indices() {
            Some(acc) => {
                let idx =
                    read_indices(&acc, self.buffers).map_err(|e| err(self.b, "indices", e))?;
                if let Some(k) = idx.iter().position(|&i| i as usize >= positions.len()) {
                    return Err(self.b.invalid(format!(
                        "{}: index {} at position {k} is out of range ({} vertices)",
                        what("indices"),
                        idx[k],
                        positions.len()
                    )));
                }
                idx
            }
            None => (0..positions.len() as u32).collect(),
        };
        let mut normals = self.normals(prim, positions.len(), &what("NORMAL"));
        if let Some(ns) = normals.as_mut() {
            self.morph(
                prim,
                pose.weights,
                ns,
                |t| t.normals(),
                &what("NORMAL target"),
            )?;
        }
        let skinned = match &pose.joints {
            Some(joints) => Some(self.skinned(prim, joints, positions.len(), &what)?),
            None => None,
        };
        let xf_of = |i: u32| skinned.as_ref().map_or(&pose.rigid, |v| &v[i as usize]);
        let (material, uv_set) = self.material(prim);
        // Read only for a texture that will use them.
        let uvs = uv_set.and_then(|set| self.texcoords(prim, set, positions.len(), &what));
        let colors = self.colors(prim, positions.len(), &what);
        let triangles = assemble(mode, &indices);
        self.b.ensure_room(triangles.len())?;
        for t in triangles {
            let mut p = t.map(|i| xf_of(i).world.transform_point3(positions[i as usize]));
            let mut corners = Corners {
                normals: normals
                    .as_ref()
                    .map(|ns| t.map(|i| xf_of(i).normal_matrix * ns[i as usize])),
                uv: uvs.as_ref().map(|uv| t.map(|i| uv[i as usize])),
                color: colors.as_ref().map(|c| t.map(|i| c[i as usize])),
            };
            // A skin may mirror some vertices and not others: the majority
            // decides, so the triangles around one vertex keep one winding.
            if t.iter().filter(|&&i| xf_of(i).flip).count() >= 2 {
                p.swap(1, 2);
                corners = corners.swapped();
            }
            self.b.push(p, corners, material);
        }
        Ok(())
    }

    /// Adds the morph targets' displacements of one attribute (`attr`) to
    /// `base` at their weights (glTF 2.0, 3.7.2.2).
    fn morph<'a>(
        &self,
        prim: &gltf::Primitive<'a>,
        weights: &[f32],
        base: &mut [Vec3],
        attr: impl Fn(&gltf::mesh::MorphTarget<'a>) -> Option<gltf::Accessor<'a>>,
        what: &str,
    ) -> Result<(), SceneError> {
        for (&w, target) in weights.iter().zip(prim.morph_targets()) {
            let Some(acc) = attr(&target).filter(|_| w != 0.0) else {
                continue;
            };
            let d = read_vec3(&acc, self.buffers)
                .map_err(|e| self.b.invalid(format!("{what}: {e}")))?;
            if d.len() != base.len() {
                return Err(self.b.invalid(format!(
                    "{what}: {} displacements for {} vertices",
                    d.len(),
                    base.len()
                )));
            }
            for (b, d) in base.iter_mut().zip(d) {
                *b += w * d;
            }
        }
        Ok(())
    }

    /// Each vertex's transform under a skin: its joints' matrices blended
    /// by its weights, over every `JOINTS_n`/`WEIGHTS_n` pair (glTF 2.0,
    /// 3.7.3.3). The skinned node's own transform does not apply.
    fn skinned(
        &self,
        prim: &gltf::Primitive,
        joints: &[Mat4],
        n_vertices: usize,
        what: &dyn Fn(&str) -> String,
    ) -> Result<Vec<Xform>, SceneError> {
        let bad = |attr: &str, m: String| self.b.invalid(format!("{}: {m}", what(attr)));
        let mut blend = vec![Mat4::ZERO; n_vertices];
        let mut total = vec![0.0f32; n_vertices];
        let mut set = 0;
        while let (Some(j_acc), Some(w_acc)) = (
            prim.get(&Semantic::Joints(set)),
            prim.get(&Semantic::Weights(set)),
        ) {
            let (j_name, w_name) = (format!("JOINTS_{set}"), format!("WEIGHTS_{set}"));
            let js = read_joints(&j_acc, self.buffers).map_err(|e| bad(&j_name, e.to_string()))?;
            let ws = read_weights(&w_acc, self.buffers).map_err(|e| bad(&w_name, e.to_string()))?;
            if js.len() != n_vertices || ws.len() != n_vertices {
                return Err(bad(
                    &j_name,
                    format!(
                        "{} joints and {} weights for {n_vertices} vertices",
                        js.len(),
                        ws.len()
                    ),
                ));
            }
            for (k, (j, w)) in js.iter().zip(&ws).enumerate() {
                for (&j, &w) in j.iter().zip(w).filter(|(_, &w)| w != 0.0) {
                    let Some(m) = joints.get(usize::from(j)) else {
                        return Err(bad(
                            &j_name,
                            format!("joint {j} is out of range (the skin has {})", joints.len()),
                        ));
                    };
                    if !(w > 0.0 && w.is_finite()) {
                        return Err(bad(
                            &w_name,
                            format!("vertex {k} has weight {w}: weights must be finite and not negative"),
                        ));
                    }
                    blend[k] += *m * w;
                    total[k] += w;
                }
            }
            set += 1;
        }
        // Weights should sum to 1; quantised ones often sum to 254/255,
        // which would pull every vertex towards the origin: each vertex is
        // divided by its sum.
        if let Some(k) = total.iter().position(|&t| t == 0.0) {
            return Err(bad(
                "WEIGHTS_0",
                format!("vertex {k} has no weight on any joint"),
            ));
        }
        for (m, t) in blend.iter_mut().zip(&total) {
            *m *= 1.0 / t;
        }
        if set == 0 {
            return Err(bad(
                "JOINTS_0",
                "the node has a skin but the primitive has no JOINTS_0 and WEIGHTS_0".into(),
            ));
        }
        Ok(blend.into_iter().map(Xform::new).collect())
    }

    /// The primitive's normals, or `None` (geometric normals) when absent
    /// or unusable: a zero, non-finite or unreadable normal drops them all.
    fn normals(
        &mut self,
        prim: &gltf::Primitive,
        n_vertices: usize,
        what: &str,
    ) -> Option<Vec<Vec3>> {
        let acc = prim.get(&Semantic::Normals)?;
        let problem = match read_vec3(&acc, self.buffers) {
            Err(e) => e.to_string(),
            Ok(ns) if ns.len() != n_vertices => {
                format!("{} normals for {n_vertices} vertices", ns.len())
            }
            Ok(ns) => match ns
                .iter()
                .filter(|n| !(n.is_finite() && n.length_squared() > 0.0))
                .count()
            {
                0 => return Some(ns),
                bad => format!("{bad} of {} normals are zero or not finite", ns.len()),
            },
        };
        self.notes
            .bad_normals
            .push(format!("{what}: {problem}: geometric normals used"));
        None
    }

    /// The primitive's `COLOR_0` (glTF multiplies the base colour by it),
    /// or `None` when absent or unusable (warned of: white is used).
    fn colors(
        &mut self,
        prim: &gltf::Primitive,
        n_vertices: usize,
        what: &dyn Fn(&str) -> String,
    ) -> Option<Vec<Vec3>> {
        let acc = prim.get(&Semantic::Colors(0))?;
        let problem = match read_colors(&acc, self.buffers) {
            Err(e) => e.to_string(),
            Ok(c) if c.len() != n_vertices => {
                format!("{} colours for {n_vertices} vertices", c.len())
            }
            Ok(c) => return Some(c),
        };
        self.notes
            .bad_attributes
            .push(format!("{}: {problem}: white used", what("COLOR_0")));
        None
    }

    /// The primitive's texture coordinates in set `set`, or `None` when
    /// absent or unusable (counted or warned of): the texture is then not
    /// read on this primitive, which otherwise loads.
    fn texcoords(
        &mut self,
        prim: &gltf::Primitive,
        set: u32,
        n_vertices: usize,
        what: &dyn Fn(&str) -> String,
    ) -> Option<Vec<Vec2>> {
        let Some(acc) = prim.get(&Semantic::TexCoords(set)) else {
            self.notes.no_texcoords += 1;
            return None;
        };
        let problem = match read_vec2(&acc, self.buffers) {
            Err(e) => e.to_string(),
            Ok(uv) if uv.len() != n_vertices => {
                format!("{} texture coordinates for {n_vertices} vertices", uv.len())
            }
            Ok(uv) => return Some(uv),
        };
        self.notes.bad_attributes.push(format!(
            "{}: {problem}: the texture is not read there",
            what(&format!("TEXCOORD_{set}"))
        ));
        None
    }

    /// The scene material of the primitive's, made the first time one is
    /// met, and the TEXCOORD set its base colour texture reads.
    fn material(&mut self, prim: &gltf::Primitive) -> (u32, Option<u32>) {
        let m = prim.material();
        let Some(i) = m.index() else {
            return (self.b.default_material(), None);
        };
        if let Some(&known) = self.materials.get(&i) {
            return known;
        }
        let (kd_map, set) = match self.base_colour_map(&m) {
            Some((map, set)) => (Some(map), Some(set)),
            None => (None, None),
        };
        let id = self.b.add_material(pbr_to_material(&m, i, kd_map));
        self.materials.insert(i, (id, set));
        (id, set)
    }

    /// The material's base colour texture as the renderer reads it, with
    /// the TEXCOORD set it reads (KHR_texture_transform's `texCoord`
    /// overrides the texture info's); `None`, after a warning, when its
    /// image cannot be used.
    fn base_colour_map(&mut self, m: &gltf::Material) -> Option<(TextureMap, u32)> {
        let info = diffuse_texture(m)?;
        let texture = info.texture();
        // In range: `tidy_textures` made it so, and validation checked.
        let image = match self.images.get(texture.source().index()) {
            Ok(image) => image?,
            Err(why) => {
                self.b.warn(format!(
                    "{why}: its materials keep their base colour factor (a masked one is cut by the factor's alpha alone)"
                ));
                return None;
            }
        };
        let mut map = sampled(image, &texture.sampler());
        let mut set = info.tex_coord();
        if let Some(xf) = info.texture_transform() {
            set = xf.tex_coord().unwrap_or(set);
            let affine = uv_transform(&xf);
            if affine.is_finite() {
                map.transform = affine;
            } else {
                self.b.warn(format!(
                    "material {}: KHR_texture_transform is not finite: ignored",
                    m.index().unwrap_or_default()
                ));
            }
        }
        Some((map, set))
    }
}

/// One glTF image before decoding: its name for messages, the type it
/// declares (as a message suffix) and where its bytes are.
struct Image<'b> {
    name: String,
    declared: String,
    source: ImageSource<'b>,
}

enum ImageSource<'b> {
    /// In a bufferView or a data URI.
    Bytes(Cow<'b, [u8]>),
    /// A file, read through [`ImageFiles`].
    File(PathBuf),
}

impl Image<'_> {
    fn decode(&self, bytes: &[u8]) -> Result<Arc<Texture>, String> {
        Texture::decode(self.name.clone(), bytes, None)
            .map(Arc::new)
            .map_err(|e| {
                format!(
                    "{}: cannot decode texture ({e}{})",
                    self.name, self.declared
                )
            })
    }
}

/// The glTF's images, each decoded the first time a material uses it and
/// shared after, by image index (image files also by path, through
/// [`ImageFiles`]). One that cannot be used is a warning, once.
struct Images<'a> {
    json: &'a gltf::json::Root,
    buffers: &'a [&'a [u8]],
    /// The glTF's directory, which image file URIs are relative to.
    dir: &'a Path,
    /// The glTF's file name, which names its images in messages.
    file: String,
    /// Why an image cannot be read, found before validation (by
    /// [`tidy_textures`]).
    broken: HashMap<usize, String>,
    decoded: HashMap<usize, Option<Arc<Texture>>>,
    /// Decoded ahead by [`Self::prefetch`], not yet asked for.
    prefetched: HashMap<usize, Result<Arc<Texture>, String>>,
    files: &'a mut ImageFiles,
}

impl<'a> Images<'a> {
    /// Image `i`'s texture, or the message (naming the glTF and the
    /// image, or the image file) of why it cannot be used: `Err` only the
    /// first time, `Ok(None)` after, so each failure is warned of once.
    fn get(&mut self, i: usize) -> Result<Option<Arc<Texture>>, String> {
        if let Some(known) = self.decoded.get(&i) {
            return Ok(known.clone());
        }
        let result = self.read(i);
        self.decoded
            .insert(i, result.as_ref().ok().cloned().flatten());
        result
    }

    fn read(&mut self, i: usize) -> Result<Option<Arc<Texture>>, String> {
        if let Some(done) = self.prefetched.remove(&i) {
            return done.map(Some);
        }
        let image = self.source(i)?;
        match &image.source {
            ImageSource::File(path) => self
                .files
                .get(path)
                .map_err(|e| format!("{}: {e}", image.name)),
            ImageSource::Bytes(bytes) => image.decode(bytes).map(Some),
        }
    }

    /// Decodes the images `indices` name that are not decoded yet, in
    /// parallel: a model's textures are often a dozen 4k images. Failures
    /// are kept for [`Self::get`] to report, as it would have.
    fn prefetch(&mut self, indices: impl IntoIterator<Item = usize>) {
        let mut files = Vec::new();
        let mut embedded = Vec::new();
        for i in indices {
            if self.decoded.contains_key(&i)
                || self.prefetched.contains_key(&i)
                || embedded.iter().any(|(k, _)| *k == i)
            {
                continue;
            }
            // A source that cannot be found is reported when `get` asks.
            let Ok(image) = self.source(i) else { continue };
            match &image.source {
                ImageSource::File(path) => files.push(path.clone()),
                ImageSource::Bytes(_) => embedded.push((i, image)),
            }
        }
        self.files.prefetch(files.iter().map(PathBuf::as_path));
        let decoded: Vec<_> = embedded
            .into_par_iter()
            .filter_map(|(i, image)| match &image.source {
                ImageSource::Bytes(bytes) => Some((i, image.decode(bytes))),
                ImageSource::File(_) => None,
            })
            .collect();
        self.prefetched.extend(decoded);
    }

    /// Where image `i`'s bytes are, or why they cannot be had.
    fn source(&self, i: usize) -> Result<Image<'a>, String> {
        if let Some(why) = self.broken.get(&i) {
            return Err(why.clone());
        }
        let name = format!("{} image {i}", self.file);
        // Validation bounds the textures' image indices; checked anyway,
        // as everything indexed here is.
        let Some(image) = self.json.images.get(i) else {
            return Err(format!("{name} is out of range"));
        };
        // Decoded by content whatever type it declares: `image/jpg` for a
        // JPEG is a common slip, and the content is what counts. A type
        // is named only when the content cannot be read.
        let declared = image
            .mime_type
            .as_ref()
            .map_or(String::new(), |t| format!("; declared `{}`", t.0));
        // The gltf crate's `Image::source` unwraps what is missing here;
        // the JSON is read instead.
        let source = match (image.buffer_view, image.uri.as_deref()) {
            (Some(v), _) => ImageSource::Bytes(Cow::Borrowed(
                self.view_bytes(v.value())
                    .map_err(|e| format!("{name}: {e}"))?,
            )),
            // The crate's own decoder for data URIs, as for buffers; with
            // no base directory it reads no file. It pads the bytes with
            // zeros to a multiple of 4, which PNG and JPEG decoders never
            // read: both formats end with an end marker.
            (None, Some(uri)) if uri.starts_with("data:") => ImageSource::Bytes(Cow::Owned(
                gltf::buffer::Data::from_source(gltf::buffer::Source::Uri(uri), None)
                    .map_err(|e| format!("{name}: cannot decode its data URI ({e})"))?
                    .0,
            )),
            (None, Some(uri)) if uri.contains(':') => {
                return Err(format!(
                    "{name}: URI `{uri}` is neither a data URI nor a relative path"
                ))
            }
            (None, Some(uri)) => {
                let rel = percent_decode(uri).ok_or_else(|| {
                    format!("{name}: URI `{uri}` is not valid UTF-8 once decoded")
                })?;
                ImageSource::File(self.dir.join(rel))
            }
            (None, None) => return Err(format!("{name} has neither a uri nor a bufferView")),
        };
        Ok(Image {
            name,
            declared,
            source,
        })
    }

    /// The bytes of bufferView `v`, checked against its buffer (the gltf
    /// crate slices without checking).
    fn view_bytes(&self, v: usize) -> Result<&'a [u8], String> {
        let Some(view) = self.json.buffer_views.get(v) else {
            return Err(format!("bufferView {v} is out of range"));
        };
        let b = view.buffer.value();
        let Some(data) = self.buffers.get(b) else {
            return Err(format!("bufferView {v}: buffer {b} is missing"));
        };
        let start = view.byte_offset.map_or(0, |o| o.0);
        let end = start.checked_add(view.byte_length.0);
        let range = usize::try_from(start)
            .ok()
            .zip(end.and_then(|e| usize::try_from(e).ok()));
        match range.and_then(|(s, e)| data.get(s..e)) {
            Some(bytes) => Ok(bytes),
            None => Err(format!(
                "bufferView {v} (bytes {start}..{}) lies outside buffer {b} ({} bytes)",
                end.unwrap_or(u64::MAX),
                data.len()
            )),
        }
    }
}

/// A texture read as `sampler` says (glTF 2.0, 3.8.4): wrap modes (the
/// default repeats), the magnification filter (default linear), and the
/// minification filter within a level and whether it uses the mip chain
/// (default: linear, mip-mapped). The two `*_MIPMAP_*` variants of one
/// filter both blend two levels: the texture has no nearest-level mode.
fn sampled(texture: Arc<Texture>, sampler: &gltf::texture::Sampler) -> TextureMap {
    use gltf::texture::{MagFilter, MinFilter, WrappingMode};
    let wrap = |w: WrappingMode| match w {
        WrappingMode::Repeat => Wrap::Repeat,
        WrappingMode::ClampToEdge => Wrap::ClampToEdge,
        WrappingMode::MirroredRepeat => Wrap::MirroredRepeat,
    };
    let (minify, mipmaps) = match sampler.min_filter() {
        None => (Filter::Linear, true),
        Some(MinFilter::Nearest) => (Filter::Nearest, false),
        Some(MinFilter::Linear) => (Filter::Linear, false),
        Some(MinFilter::NearestMipmapNearest | MinFilter::NearestMipmapLinear) => {
            (Filter::Nearest, true)
        }
        Some(MinFilter::LinearMipmapNearest | MinFilter::LinearMipmapLinear) => {
            (Filter::Linear, true)
        }
    };
    TextureMap {
        wrap: [wrap(sampler.wrap_s()), wrap(sampler.wrap_t())],
        magnify: match sampler.mag_filter() {
            Some(MagFilter::Nearest) => Filter::Nearest,
            Some(MagFilter::Linear) | None => Filter::Linear,
        },
        minify,
        mipmaps,
        ..TextureMap::new(texture)
    }
}

/// A spot light's cone from the file's half-angles (radians). The
/// extension asks for 0 <= inner < outer <= pi/2; angles outside that are
/// brought into it (a NaN outer angle takes the default pi/4), and the
/// second value says how. A direction that the node's transform
/// collapsed, or an outer angle <= 0, is an error: there is no cone to
/// draw.
fn spot_cone(axis: Vec3, inner: f32, outer: f32) -> Result<(Spot, Option<String>), EmissionError> {
    if let Ok(spot) = Spot::new(axis, inner, outer) {
        return Ok((spot, None));
    }
    let right = std::f32::consts::FRAC_PI_2;
    // A cone of no angle lights nothing: no light to mend.
    if outer <= 0.0 {
        return Err(EmissionError::Angles { inner, outer });
    }
    // NaN takes the extension's default; anything wider, a right angle.
    let fixed_outer = if outer.is_nan() {
        std::f32::consts::FRAC_PI_4
    } else {
        outer.min(right)
    };
    let fixed_inner = if inner.is_finite() {
        inner.clamp(0.0, fixed_outer)
    } else {
        0.0
    };
    let spot = Spot::new(axis, fixed_inner, fixed_outer)?;
    let how = format!(
        "spot cone angles inner {inner} and outer {outer} (radians) are outside 0 <= inner <= outer <= pi/2: \
         used as {fixed_inner} and {fixed_outer}"
    );
    Ok((spot, Some(how)))
}

/// KHR_texture_transform's matrix T * R * S: scale, then rotate, then
/// offset. R is [[cos, sin], [-sin, cos]] (row-major), as the extension's
/// example (rotation pi/2, scale 0.5, offset (0, 1) reads the lower left
/// quadrant) and the implementations it lists have it; the GLSL listing
/// in its README, read column-major as GLSL is, has the opposite sign
/// (KhronosGroup/glTF issue 1563).
fn uv_transform(xf: &gltf::texture::TextureTransform) -> Affine2 {
    let [sx, sy] = xf.scale();
    let (sin, cos) = xf.rotation().sin_cos();
    let r_s = Mat2::from_cols(Vec2::new(cos, -sin) * sx, Vec2::new(sin, cos) * sy);
    Affine2::from_mat2_translation(r_s, Vec2::from_array(xf.offset()))
}

/// How a mesh instance is posed: its morph weights, and either one rigid
/// transform or its skin's joint matrices.
struct Pose<'a> {
    weights: &'a [f32],
    joints: Option<Vec<Mat4>>,
    rigid: Xform,
}

struct Xform {
    world: Mat4,
    normal_matrix: Mat3,
    flip: bool,
}

impl Xform {
    /// Normals transform by the inverse transpose; a singular transform
    /// flattens the mesh, and the builder drops its zero-area triangles.
    fn new(world: Mat4) -> Self {
        let linear = Mat3::from_mat4(world);
        let det = linear.determinant();
        Xform {
            world,
            normal_matrix: if det != 0.0 {
                linear.inverse().transpose()
            } else {
                Mat3::IDENTITY
            },
            flip: det < 0.0,
        }
    }
}

/// Vertex index triples of a triangle primitive (glTF 2.0 section 3.7.2.1).
fn assemble(mode: Mode, idx: &[u32]) -> Vec<[u32; 3]> {
    match mode {
        Mode::TriangleStrip => (0..idx.len().saturating_sub(2))
            .map(|i| {
                if i % 2 == 0 {
                    [idx[i], idx[i + 1], idx[i + 2]]
                } else {
                    [idx[i + 1], idx[i], idx[i + 2]]
                }
            })
            .collect(),
        Mode::TriangleFan => (1..idx.len().saturating_sub(1))
            .map(|i| [idx[i], idx[i + 1], idx[0]])
            .collect(),
        _ => idx.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
    }
}

/// Metallic-roughness to formula (1), as documented in
/// docs/scene-format.md: metals lose their diffuse part and tint their
/// highlight; the highlight's exponent is the Blinn-Phong equivalent of the
/// GGX roughness (2/alpha^2 - 2 with alpha = roughness^2); only smooth
/// metals get a mirror term.
fn pbr_to_material(m: &gltf::Material, index: usize, kd_map: Option<TextureMap>) -> Material {
    let name = m
        .name()
        .map_or_else(|| format!("material {index}"), str::to_string);
    let cutout = cutout(m, kd_map.as_ref());
    if let Some(sg) = m.pbr_specular_glossiness() {
        return Material {
            cutout,
            ..specular_glossiness_to_material(&sg, name, kd_map)
        };
    }
    let pbr = m.pbr_metallic_roughness();
    let [r, g, b, _] = pbr.base_color_factor();
    let base = Vec3::new(r, g, b).clamp(Vec3::ZERO, Vec3::ONE);
    let metal = pbr.metallic_factor().clamp(0.0, 1.0);
    let rough = pbr.roughness_factor().clamp(0.0, 1.0);
    Material {
        name,
        kd: base * (1.0 - metal),
        kd_map,
        cutout,
        ks: Vec3::splat(0.04).lerp(base, metal),
        shininess: blinn_phong_exponent(rough),
        kr: base * metal * (1.0 - rough) * (1.0 - rough),
    }
}

/// The cut-out of a material whose `alphaMode` is MASK (at its
/// `alphaCutoff`, 0.5 by default) or BLEND with a diffuse texture (at 0.5:
/// no partial transparency, which the loader warns of): coverage is the
/// diffuse texture's alpha (`kd_map`, the one k_d reads, with its sampler
/// and transform) times the factor's. An OPAQUE material ignores alpha, as
/// the specification says; a BLEND one without a texture (a glass pane)
/// has no shape to cut, and renders opaque, with the loader's warning.
fn cutout(m: &gltf::Material, kd_map: Option<&TextureMap>) -> Option<Cutout> {
    let cutoff = match m.alpha_mode() {
        AlphaMode::Opaque => return None,
        AlphaMode::Mask => m.alpha_cutoff().unwrap_or(Cutout::DEFAULT_CUTOFF),
        AlphaMode::Blend if kd_map.is_none() => return None,
        AlphaMode::Blend => Cutout::DEFAULT_CUTOFF,
    };
    let factor = match m.pbr_specular_glossiness() {
        Some(sg) => sg.diffuse_factor()[3],
        None => m.pbr_metallic_roughness().base_color_factor()[3],
    };
    Some(Cutout {
        map: kd_map.cloned(),
        channel: Channel::Alpha,
        factor,
        cutoff,
    })
}

/// The Blinn-Phong exponent equivalent to a GGX lobe of roughness `rough`
/// (alpha = rough^2): 2 / alpha^2 - 2, clamped to [1, 10000].
fn blinn_phong_exponent(rough: f32) -> f32 {
    let alpha2 = rough.clamp(0.0, 1.0).powi(4);
    let shininess = if alpha2 > 0.0 {
        2.0 / alpha2 - 2.0
    } else {
        f32::MAX
    };
    shininess.clamp(1.0, 10_000.0)
}

/// KHR_materials_pbrSpecularGlossiness to formula (1): the diffuse factor
/// (and texture) is k_d, the specular factor k_s, the roughness
/// 1 - glossiness; no mirror term (the model has no metalness to tell a
/// mirror from a glossy dielectric).
fn specular_glossiness_to_material(
    sg: &gltf::material::PbrSpecularGlossiness,
    name: String,
    kd_map: Option<TextureMap>,
) -> Material {
    let [r, g, b, _] = sg.diffuse_factor();
    Material {
        name,
        kd: Vec3::new(r, g, b).clamp(Vec3::ZERO, Vec3::ONE),
        kd_map,
        cutout: None,
        ks: Vec3::from_array(sg.specular_factor()).clamp(Vec3::ZERO, Vec3::ONE),
        shininess: blinn_phong_exponent(1.0 - sg.glossiness_factor()),
        kr: Vec3::ZERO,
    }
}

/// The texture k_d is read from: the base colour texture, or for a
/// specular-glossiness material (the archived extension many older
/// Sketchfab exports use) its `diffuseTexture`.
fn diffuse_texture<'a>(m: &gltf::Material<'a>) -> Option<gltf::texture::Info<'a>> {
    match m.pbr_specular_glossiness() {
        Some(sg) => sg.diffuse_texture(),
        None => m.pbr_metallic_roughness().base_color_texture(),
    }
}

/// The images of the diffuse (base colour) textures of the materials some
/// primitive uses: the ones the renderer reads.
fn diffuse_images(doc: &gltf::Document) -> Vec<usize> {
    let mut images: Vec<usize> = doc
        .meshes()
        .flat_map(|m| m.primitives())
        .filter_map(|p| {
            let m = p.material();
            m.index()?;
            Some(diffuse_texture(&m)?.texture().source().index())
        })
        .collect();
    images.sort_unstable();
    images.dedup();
    images
}

/// The kinds of texture a glTF material may have that the renderer does
/// not read.
const UNREAD_TEXTURES: [&str; 4] = ["metallic-roughness", "normal", "occlusion", "emissive"];

/// Which of [`UNREAD_TEXTURES`] `m` has.
fn unread_textures(m: &gltf::Material) -> [bool; 4] {
    [
        m.pbr_metallic_roughness()
            .metallic_roughness_texture()
            .is_some(),
        m.normal_texture().is_some(),
        m.occlusion_texture().is_some(),
        m.emissive_texture().is_some(),
    ]
}

/// Warns of what the materials ask for that formula (1) has no term for:
/// textures other than base colour (their factors are used), blending
/// (rendered as a cut-out) and emission.
fn warn_ignored_material_features(b: &mut SceneBuilder, doc: &gltf::Document) {
    let mut seen = [false; 4];
    let mut unused = 0;
    for m in doc.materials() {
        let has = unread_textures(&m);
        unused += usize::from(has.contains(&true));
        for (s, h) in seen.iter_mut().zip(has) {
            *s |= h;
        }
    }
    if unused > 0 {
        let named: Vec<&str> = UNREAD_TEXTURES
            .iter()
            .zip(seen)
            .filter(|(_, s)| *s)
            .map(|(kind, _)| *kind)
            .collect();
        b.warn(format!(
            "{unused} materials have {} textures: ignored, their factors used (only base colour textures are read)",
            named.join(", ")
        ));
    }
    let blend = |textured: bool| {
        doc.materials()
            .filter(|m| {
                m.alpha_mode() == AlphaMode::Blend && diffuse_texture(m).is_some() == textured
            })
            .count()
    };
    let (cut, glass) = (blend(true), blend(false));
    if cut > 0 {
        b.warn(format!(
            "{cut} materials have alphaMode BLEND with a texture: rendered as cut-outs at alpha 0.5 (no partial transparency)"
        ));
    }
    let emissive = doc
        .materials()
        .filter(|m| m.emissive_factor().iter().any(|&e| e > 0.0))
        .count();
    b.warn_unrendered(glass, emissive);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn strips_and_fans_follow_the_specification() {
        let idx = [0, 1, 2, 3, 4];
        assert_eq!(
            assemble(Mode::TriangleStrip, &idx),
            vec![[0, 1, 2], [2, 1, 3], [2, 3, 4]]
        );
        assert_eq!(
            assemble(Mode::TriangleFan, &idx),
            vec![[1, 2, 0], [2, 3, 0], [3, 4, 0]]
        );
        assert_eq!(assemble(Mode::Triangles, &idx), vec![[0, 1, 2]]);
        assert!(assemble(Mode::TriangleStrip, &idx[..2]).is_empty());
    }

    /// Each extension the pre-check lets a file require must also pass the
    /// gltf crate's own validation, which accepts only the extensions its
    /// enabled features name (`KHR_texture_transform` was listed here but
    /// refused there).
    #[test]
    fn every_extension_a_file_may_require_loads() {
        let dir = crate::load::obj::tests::TestDir::new("gltf-required");
        for ext in SUPPORTED_REQUIRED {
            let json = format!(
                r#"{{"asset": {{"version": "2.0"}}, "extensionsUsed": ["{ext}"],
                    "extensionsRequired": ["{ext}"], "scenes": [{{"nodes": []}}]}}"#
            );
            let path = dir.write(&format!("{ext}.gltf"), &json);
            if let Err(e) = load(&path, &mut ImageFiles::default()) {
                panic!("{ext}: {e}");
            }
        }
    }

    fn err_of(r: Result<(), String>) -> String {
        r.err().unwrap_or_default()
    }

    #[test]
    fn glb_container_errors_are_caught() {
        let mut glb = b"glTF".to_vec();
        glb.extend(2u32.to_le_bytes());
        glb.extend(28u32.to_le_bytes());
        glb.extend(8u32.to_le_bytes());
        glb.extend(b"JSON");
        glb.extend(b"{}      ");
        assert_eq!(check_glb(&glb), Ok(()));
        assert!(err_of(check_glb(&glb[..27])).contains("truncated"));
        assert!(err_of(check_glb(&glb[..5])).contains("truncated"));
        let mut bad = glb.clone();
        bad[12] = 9;
        assert!(err_of(check_glb(&bad)).contains("multiple of 4"));
        bad[12] = 12;
        assert!(err_of(check_glb(&bad)).contains("claims 12 bytes"));
    }

    #[test]
    fn percent_decoding() {
        assert_eq!(percent_decode("a%20b.bin").as_deref(), Some("a b.bin"));
        assert_eq!(percent_decode("100%").as_deref(), Some("100%"));
        assert_eq!(percent_decode("%FF"), None);
        // Two hex digits or nothing, as the gltf crate decodes.
        assert_eq!(percent_decode("a%+F.bin").as_deref(), Some("a%+F.bin"));
        assert_eq!(percent_decode("a%4.bin").as_deref(), Some("a%4.bin"));
    }
}
