//! The TOML scene file: meshes (OBJ or glTF, each optionally transformed
//! and given a material), camera, point lights, ambient light, material
//! definitions and render settings. docs/scene-format.md is the reference.
//!
//! Every table denies unknown keys, so a typo is an error naming the key.
//! To add a table: give [`SceneFile`] a field holding the table's own struct
//! (with `#[serde(deny_unknown_fields)]`), check its values in a
//! `validate_*` function that names the key, apply it in [`load`], and
//! document it in docs/scene-format.md.

use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::rc::Rc;

use glam::{DVec3, Mat3, Mat4, Quat, Vec3};
use serde::Deserialize;

use super::builder::{Corners, SceneBuilder, DEFAULT_AMBIENT, MAX_TRIANGLES, NO_TRIANGLES};
use super::images::ImageFiles;
use crate::cutout::{Channel, Cutout};
use crate::effects::ShadowMode;
use crate::texture::TextureMap;
use crate::{CameraSpec, Material, PointLight, RenderSettings, Scene, SceneError};
use lightmesh_core::{Emission, EmissionError, Spot};

const MAX_IMAGE_SIDE: u32 = RenderSettings::MAX_SIDE;
const MAX_DEPTH: u32 = RenderSettings::MAX_DEPTH;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SceneFile {
    #[serde(default)]
    mesh: Vec<MeshEntry>,
    camera: Option<CameraTable>,
    #[serde(default)]
    light: Vec<LightEntry>,
    #[serde(default)]
    material: Vec<MaterialEntry>,
    ambient: Option<Colour>,
    #[serde(default)]
    render: RenderTable,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct MeshEntry {
    file: PathBuf,
    name: Option<String>,
    #[serde(default, deserialize_with = "some_triple")]
    translate: Option<[f32; 3]>,
    rotate: Option<Rotate>,
    scale: Option<Scale>,
    material: Option<String>,
}

/// Degrees about the fixed X, then Y, then Z axes, or an axis and an angle.
#[derive(Debug)]
enum Rotate {
    Euler([f32; 3]),
    AxisAngle(AxisAngle),
}

/// By hand rather than `untagged`: an untagged enum reports every failure
/// of its variants as one generic message, hiding an unknown key of the
/// table (`angel`) or a missing `angle`. Here the value's shape picks the
/// variant and that variant's own error is kept.
impl<'de> Deserialize<'de> for Rotate {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_any(RotateVisitor)
    }
}

struct RotateVisitor;

impl<'de> serde::de::Visitor<'de> for RotateVisitor {
    type Value = Rotate;

    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str("three angles in degrees [x, y, z], or { axis = [x, y, z], angle = degrees }")
    }

    fn visit_seq<A: serde::de::SeqAccess<'de>>(self, mut seq: A) -> Result<Rotate, A::Error> {
        let mut angles = Vec::with_capacity(3);
        while let Some(a) = seq.next_element::<f32>()? {
            angles.push(a);
        }
        <[f32; 3]>::try_from(angles.as_slice())
            .map(Rotate::Euler)
            .map_err(|_| {
                serde::de::Error::invalid_length(angles.len(), &"three angles in degrees [x, y, z]")
            })
    }

    fn visit_map<A: serde::de::MapAccess<'de>>(self, map: A) -> Result<Rotate, A::Error> {
        let de = serde::de::value::MapAccessDeserializer::new(map);
        AxisAngle::deserialize(de).map(Rotate::AxisAngle)
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct AxisAngle {
    #[serde(deserialize_with = "triple")]
    axis: [f32; 3],
    angle: f32,
}

#[derive(Debug, Deserialize)]
#[serde(untagged, expecting = "one number, or three numbers [x, y, z]")]
enum Scale {
    Uniform(f32),
    PerAxis(#[serde(deserialize_with = "triple")] [f32; 3]),
}

/// An RGB triple, or one number for grey.
#[derive(Clone, Copy, Debug, Deserialize)]
#[serde(untagged, expecting = "one number (grey), or three numbers [r, g, b]")]
enum Colour {
    Grey(f32),
    Rgb(#[serde(deserialize_with = "triple")] [f32; 3]),
}

impl Colour {
    fn vec(self) -> Vec3 {
        match self {
            Colour::Grey(g) => Vec3::splat(g),
            Colour::Rgb(c) => Vec3::from(c),
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct CameraTable {
    #[serde(deserialize_with = "triple")]
    eye: [f32; 3],
    #[serde(deserialize_with = "triple")]
    target: [f32; 3],
    #[serde(default = "default_up", deserialize_with = "triple")]
    up: [f32; 3],
    #[serde(default = "default_vfov")]
    vfov: f32,
}

/// Exactly three numbers. serde's array reader takes the first three and
/// TOML lets the rest go, so `[1, 0, 0, 5]` would read as `[1, 0, 0]`.
fn triple<'de, D: serde::Deserializer<'de>>(d: D) -> Result<[f32; 3], D::Error> {
    let v = Vec::<f32>::deserialize(d)?;
    <[f32; 3]>::try_from(v.as_slice())
        .map_err(|_| serde::de::Error::invalid_length(v.len(), &"three numbers [x, y, z]"))
}

/// [`triple`] for an optional key.
fn some_triple<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<[f32; 3]>, D::Error> {
    triple(d).map(Some)
}

fn default_up() -> [f32; 3] {
    [0.0, 1.0, 0.0]
}

fn default_vfov() -> f32 {
    40.0
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct LightEntry {
    name: Option<String>,
    /// Absent for a directional light (`direction` alone).
    #[serde(default, deserialize_with = "some_triple")]
    position: Option<[f32; 3]>,
    intensity: Colour,
    /// "auto" (default), "soft", "hard" or "none".
    #[serde(default)]
    shadow: Option<String>,
    /// A spot light: the axis it shines along, or a point it aims at.
    #[serde(default, deserialize_with = "some_triple")]
    direction: Option<[f32; 3]>,
    #[serde(default, deserialize_with = "some_triple")]
    target: Option<[f32; 3]>,
    /// A spot's half-angles in degrees: full intensity within the inner,
    /// none past the outer (default 0 and 45, as glTF's).
    inner_angle: Option<f32>,
    outer_angle: Option<f32>,
    /// A distance past which the light gives nothing.
    range: Option<f32>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct MaterialEntry {
    name: String,
    kd: Option<Colour>,
    /// An image file k_d is multiplied by, relative to the scene file.
    kd_texture: Option<PathBuf>,
    /// `kd_texture`, read (by [`load_textures`]).
    #[serde(skip)]
    kd_map: Option<TextureMap>,
    /// An image whose channel cuts holes where it is below
    /// `alpha_cutoff`, relative to the scene file.
    cutout_texture: Option<PathBuf>,
    /// "alpha", "luminance", "red", "green" or "blue"; by default alpha if
    /// the image has any, else luminance.
    cutout_channel: Option<String>,
    /// The coverage below which there is a hole (default 0.5).
    alpha_cutoff: Option<f32>,
    /// `cutout_texture`, read.
    #[serde(skip)]
    cutout: Option<Cutout>,
    ks: Option<Colour>,
    shininess: Option<f32>,
    kr: Option<Colour>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RenderTable {
    width: Option<u32>,
    height: Option<u32>,
    spp: Option<u32>,
    max_depth: Option<u32>,
    background: Option<Colour>,
}

pub(crate) fn load(path: &Path, images: &mut ImageFiles) -> Result<Scene, SceneError> {
    let _span = tracing::info_span!("load_scene_file", path = %path.display()).entered();
    let text = std::fs::read_to_string(path).map_err(|source| SceneError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let mut b = SceneBuilder::new(path);
    let syntax = |e: toml::de::Error| b.invalid(e.to_string().trim_end().to_string());
    // Typed first, so that an unknown key or a wrong type is named as
    // such; the typed numbers have already been rounded to f32 by then.
    let mut file: SceneFile = toml::from_str(&text).map_err(syntax)?;
    let value: toml::Value = toml::from_str(&text).map_err(syntax)?;
    check_f32_range("", &value).map_err(|m| b.invalid(m))?;
    validate(&file).map_err(|m| b.invalid(m))?;

    let dir = path.parent().unwrap_or(Path::new(""));
    load_textures(dir, &mut file.material, images).map_err(|m| b.invalid(m))?;
    // A file listed under many entries (a forest of one tree) is read once.
    let mut files: HashMap<PathBuf, Rc<Scene>> = HashMap::new();
    let mut meshes = Vec::with_capacity(file.mesh.len());
    let mut placed = 0usize;
    for (i, entry) in file.mesh.iter().enumerate() {
        let scene = read_mesh(dir, i, entry, &mut files, images).map_err(|msg| b.invalid(msg))?;
        // Before any instance is placed or copied: a few lines listing a
        // large mesh many times would otherwise run out of memory, which
        // aborts without naming the file.
        placed = placed.saturating_add(scene.triangles.len());
        if placed > MAX_TRIANGLES {
            return Err(b.invalid(format!(
                "mesh[{i}]: another {} triangles of `{}` bring the scene to {placed}, more than \
                 the {MAX_TRIANGLES} the renderer takes",
                scene.triangles.len(),
                entry.file.display()
            )));
        }
        let xf = Xform::new(entry);
        check_placement(i, entry, &scene, &xf).map_err(|msg| b.invalid(msg))?;
        meshes.push((scene, xf));
    }

    let mut used_defs = vec![false; file.material.len()];
    let mut forced_ids: HashMap<&str, u32> = HashMap::new();
    // Per file, not per entry: the ids of its own materials, so that its
    // instances share them (and its warnings are said once).
    let mut own_ids: HashMap<*const Scene, Vec<u32>> = HashMap::new();
    let mut warned = HashSet::new();
    let (mut mesh_lights, mut mesh_camera) = (Vec::new(), None);
    for (i, (entry, (scene, xf))) in file.mesh.iter().zip(&meshes).enumerate() {
        let forced = match entry.material.as_deref() {
            Some(name) => match forced_ids.get(name) {
                Some(&id) => Some(id),
                None => {
                    let id = resolve_material(&mut b, name, &file.material, &meshes, &mut used_defs).ok_or_else(|| {
                        b.invalid(format!(
                            "mesh[{i}].material: `{name}` names no [[material]] and no material of the meshes"
                        ))
                    })?;
                    forced_ids.insert(name, id);
                    Some(id)
                }
            },
            None => None,
        };
        let file_id = Rc::as_ptr(scene);
        if warned.insert(file_id) {
            for w in &scene.warnings {
                // The scene's own note follows if nothing else adds a
                // triangle; this one says which mesh is empty.
                let w = if w == NO_TRIANGLES {
                    "the mesh has no triangles"
                } else {
                    w
                };
                b.warn(format!("{}: {w}", entry.file.display()));
            }
        }
        let ids = match forced {
            Some(id) => &vec![id; scene.materials.len()],
            None => own_ids
                .entry(file_id)
                .or_insert_with(|| own_materials(&mut b, scene, &file.material, &mut used_defs)),
        };
        add_mesh(&mut b, entry, scene, xf, ids);
        mesh_lights.extend(scene.lights.iter().map(|l| xf.light(l)));
        if mesh_camera.is_none() {
            mesh_camera = scene.camera.map(|c| xf.camera(c));
        }
    }
    for (def, used) in file.material.iter().zip(&used_defs) {
        if !used {
            b.warn(format!(
                "[[material]] `{}` matches no material of the meshes and no mesh uses it",
                def.name
            ));
        }
    }

    b.lights = if file.light.is_empty() {
        mesh_lights
    } else {
        file.light
            .iter()
            .enumerate()
            .map(|(i, l)| light(i, l))
            .collect()
    };
    b.camera = file.camera.as_ref().map(camera).or(mesh_camera);
    b.ambient = file
        .ambient
        .map_or(Vec3::splat(DEFAULT_AMBIENT), Colour::vec);
    b.settings = settings(&file.render);
    b.finish()
}

/// Checks every value against what the renderer can use; the message names
/// the key.
fn validate(file: &SceneFile) -> Result<(), String> {
    if file.mesh.is_empty() {
        return Err("no [[mesh]] entries: a scene needs at least one mesh file".to_string());
    }
    for (i, m) in file.mesh.iter().enumerate() {
        validate_mesh(i, m)?;
    }
    if let Some(c) = &file.camera {
        validate_camera(c)?;
    }
    for (i, l) in file.light.iter().enumerate() {
        if let Some(p) = l.position {
            finite3(&format!("light[{i}].position"), p)?;
        }
        colour(&format!("light[{i}].intensity"), l.intensity)?;
        shadow_mode(i, l)?;
        emission(i, l)?;
    }
    for (i, m) in file.material.iter().enumerate() {
        validate_material(i, m)?;
    }
    if let Some(a) = file.ambient {
        colour("ambient", a)?;
    }
    validate_render(&file.render)
}

fn validate_mesh(i: usize, m: &MeshEntry) -> Result<(), String> {
    if let Some(t) = m.translate {
        finite3(&format!("mesh[{i}].translate"), t)?;
    }
    match &m.rotate {
        Some(Rotate::Euler(r)) => finite3(&format!("mesh[{i}].rotate"), *r)?,
        Some(Rotate::AxisAngle(a)) => {
            let key = format!("mesh[{i}].rotate.axis");
            finite3(&key, a.axis)?;
            // Per component: a product or a squared length in f32 would
            // call [1e-23, 0, 0] zero.
            if a.axis.iter().all(|&c| c == 0.0) {
                return Err(format!("{key} must not be zero"));
            }
            finite(&format!("mesh[{i}].rotate.angle"), a.angle)?;
        }
        None => {}
    }
    if let Some(s) = &m.scale {
        let key = format!("mesh[{i}].scale");
        let s = scale_vec(s);
        finite3(&key, s.into())?;
        if let Some(axis) = (0..3).find(|&k| s[k] == 0.0) {
            return Err(format!(
                "{key} must not be zero on any axis, got 0 on {}",
                ["x", "y", "z"][axis]
            ));
        }
    }
    Ok(())
}

fn validate_camera(c: &CameraTable) -> Result<(), String> {
    finite3("camera.eye", c.eye)?;
    finite3("camera.target", c.target)?;
    finite3("camera.up", c.up)?;
    let view = Vec3::from(c.target) - Vec3::from(c.eye);
    if view == Vec3::ZERO {
        return Err("camera.target equals camera.eye: the camera looks nowhere".to_string());
    }
    if view.normalize().cross(Vec3::from(c.up)).length() < 1e-6 {
        return Err("camera.up is zero or parallel to the view direction".to_string());
    }
    if !(c.vfov > 0.0 && c.vfov < 180.0) {
        return Err(format!(
            "camera.vfov must be between 0 and 180 degrees (exclusive), got {}",
            c.vfov
        ));
    }
    Ok(())
}

fn validate_material(i: usize, m: &MaterialEntry) -> Result<(), String> {
    if m.name.is_empty() {
        return Err(format!("material[{i}].name must not be empty"));
    }
    for (key, file) in [
        ("kd_texture", &m.kd_texture),
        ("cutout_texture", &m.cutout_texture),
    ] {
        if file.as_ref().is_some_and(|f| f.as_os_str().is_empty()) {
            return Err(format!("material[{i}].{key} must not be empty"));
        }
    }
    if m.cutout_texture.is_none() && (m.cutout_channel.is_some() || m.alpha_cutoff.is_some()) {
        return Err(format!(
            "material[{i}]: cutout_channel and alpha_cutoff need a cutout_texture"
        ));
    }
    if let Some(c) = &m.cutout_channel {
        cutout_channel(c).map_err(|e| format!("material[{i}].cutout_channel: {e}"))?;
    }
    if let Some(c) = m.alpha_cutoff {
        if !(0.0..=1.0).contains(&c) {
            return Err(format!(
                "material[{i}].alpha_cutoff must be between 0 and 1, got {c}"
            ));
        }
    }
    for (key, value) in [("kd", m.kd), ("ks", m.ks), ("kr", m.kr)] {
        if let Some(v) = value {
            colour(&format!("material[{i}].{key}"), v)?;
        }
    }
    if let Some(s) = m.shininess {
        if !(s.is_finite() && s >= 0.0) {
            return Err(format!(
                "material[{i}].shininess must be a finite number >= 0, got {s}"
            ));
        }
    }
    Ok(())
}

fn validate_render(r: &RenderTable) -> Result<(), String> {
    for (key, value) in [("width", r.width), ("height", r.height)] {
        if let Some(v) = value {
            if v == 0 || v > MAX_IMAGE_SIDE {
                return Err(format!(
                    "render.{key} must be between 1 and {MAX_IMAGE_SIDE}, got {v}"
                ));
            }
        }
    }
    if r.spp == Some(0) {
        return Err("render.spp must be at least 1".to_string());
    }
    if let Some(d) = r.max_depth.filter(|&d| d > MAX_DEPTH) {
        return Err(format!(
            "render.max_depth must be at most {MAX_DEPTH}, got {d}"
        ));
    }
    if let Some(bg) = r.background {
        colour("render.background", bg)?;
    }
    Ok(())
}

/// Every number is read into an f32: one that rounds to 0 or to infinity
/// there (a scale of 1e-300, a light at 1e300) is refused with the value
/// the file gave, rather than reported later as the 0 or inf it became.
fn check_f32_range(key: &str, v: &toml::Value) -> Result<(), String> {
    let at = |k: &str| {
        if key.is_empty() {
            k.to_string()
        } else {
            format!("{key}.{k}")
        }
    };
    match v {
        toml::Value::Float(f) => {
            let g = *f as f32;
            if f.is_finite() && (!g.is_finite() || (g == 0.0 && *f != 0.0)) {
                return Err(format!(
                    "{key}: {f:e} is outside the range of f32, which lightmesh computes in \
                     (magnitudes from about 1.4e-45 to 3.4e38)"
                ));
            }
            Ok(())
        }
        toml::Value::Array(items) => items
            .iter()
            .enumerate()
            .try_for_each(|(i, item)| check_f32_range(&format!("{key}[{i}]"), item)),
        toml::Value::Table(t) => t
            .iter()
            .try_for_each(|(k, item)| check_f32_range(&at(k), item)),
        _ => Ok(()),
    }
}

fn finite(key: &str, v: f32) -> Result<(), String> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(format!("{key} must be a finite number, got {v}"))
    }
}

fn finite3(key: &str, v: [f32; 3]) -> Result<(), String> {
    v.iter().try_for_each(|&x| finite(key, x))
}

fn colour(key: &str, c: Colour) -> Result<(), String> {
    let v = c.vec();
    if v.is_finite() && v.min_element() >= 0.0 {
        Ok(())
    } else {
        Err(format!(
            "{key} must be finite and not negative, got {:?}",
            v.to_array()
        ))
    }
}

fn scale_vec(s: &Scale) -> Vec3 {
    match s {
        Scale::Uniform(k) => Vec3::splat(*k),
        Scale::PerAxis(v) => Vec3::from(*v),
    }
}

/// A mesh entry's placement: scale, then rotate, then translate.
#[derive(Debug)]
struct Xform {
    m: Mat4,
    normal: Mat3,
    flip: bool,
    /// The geometric mean of the scale's magnitudes.
    size: f32,
}

impl Xform {
    fn new(e: &MeshEntry) -> Self {
        let scale = e.scale.as_ref().map_or(Vec3::ONE, scale_vec);
        let rotation = match &e.rotate {
            None => Quat::IDENTITY,
            Some(Rotate::Euler([x, y, z])) => {
                Quat::from_rotation_z(z.to_radians())
                    * Quat::from_rotation_y(y.to_radians())
                    * Quat::from_rotation_x(x.to_radians())
            }
            Some(Rotate::AxisAngle(a)) => {
                // In f64: the squared length of [1e-23, 0, 0] is 0 in f32.
                let axis = Vec3::from(a.axis).as_dvec3();
                Quat::from_axis_angle((axis / axis.length()).as_vec3(), a.angle.to_radians())
            }
        };
        let m = Mat4::from_scale_rotation_translation(
            scale,
            rotation,
            e.translate.map_or(Vec3::ZERO, Vec3::from),
        );
        Xform {
            m,
            normal: normal_matrix(rotation, scale),
            // The rotation keeps orientation, so only the scale's signs
            // can mirror; the determinant itself underflows f32 for a
            // scale of 1e-13 per axis and would lose the sign.
            flip: scale.x.signum() * scale.y.signum() * scale.z.signum() < 0.0,
            // In f64: the product of three tiny scales underflows f32.
            size: scale.abs().as_dvec3().element_product().cbrt() as f32,
        }
    }

    fn point(&self, p: Vec3) -> Vec3 {
        self.m.transform_point3(p)
    }

    /// A mesh file's light placed with the mesh: its position, its spot's
    /// axis, and its range scaled by the mean of the scale's magnitudes
    /// (exact for a uniform scale, which is what a change of units is).
    fn light(&self, l: &PointLight) -> PointLight {
        let mut e = Emission::EVERYWHERE;
        if let Some(toward) = l.emission.toward() {
            let travel = self.m.transform_vector3(-toward);
            e = Emission::directional(travel).unwrap_or(l.emission);
        }
        if let Some(spot) = l.emission.spot() {
            let (inner, outer) = spot.angles();
            // The linear part of a valid placement keeps a unit axis
            // nonzero; if rounding ever collapsed it, the old axis stands.
            let axis = self.m.transform_vector3(spot.axis());
            e = e.with_spot(Spot::new(axis, inner, outer).unwrap_or(*spot));
        }
        if let Some(range) = l.emission.range() {
            // A range scaled below f32's smallest stays the smallest (it
            // still lights nothing); one scaled past f32's largest is no
            // range at all, which is what it was in effect.
            let scaled = (range * self.size).max(f32::MIN_POSITIVE);
            e = e.with_range(scaled).unwrap_or(e);
        }
        PointLight {
            position: self.point(l.position),
            emission: e,
            ..l.clone()
        }
    }

    fn camera(&self, c: CameraSpec) -> CameraSpec {
        CameraSpec {
            eye: self.point(c.eye),
            target: self.point(c.target),
            up: self.m.transform_vector3(c.up).normalize_or(c.up),
            vfov_deg: c.vfov_deg,
        }
    }
}

/// The map of normals under `rotation * scale`: its inverse transpose,
/// rotation * diag(1 / scale), divided by its largest entry. Normals are
/// normalised after the map, so the factor changes nothing but keeps the
/// map finite: in f32, `inverse()` of a scale of 1e-16 per axis divides by
/// an underflowed determinant, and 1 / 1e-39 overflows.
fn normal_matrix(rotation: Quat, scale: Vec3) -> Mat3 {
    let inverse = DVec3::ONE / scale.as_dvec3();
    let relative = inverse / inverse.abs().max_element();
    Mat3::from_quat(rotation) * Mat3::from_diagonal(relative.as_vec3())
}

/// The mesh file of entry `i`, read on its first use.
fn read_mesh(
    dir: &Path,
    i: usize,
    e: &MeshEntry,
    files: &mut HashMap<PathBuf, Rc<Scene>>,
    images: &mut ImageFiles,
) -> Result<Rc<Scene>, String> {
    let file = dir.join(&e.file);
    if let Some(scene) = files.get(&file) {
        return Ok(Rc::clone(scene));
    }
    let ext = file
        .extension()
        .and_then(|x| x.to_str())
        .map(str::to_ascii_lowercase);
    if !matches!(ext.as_deref(), Some("obj" | "gltf" | "glb")) {
        return Err(format!(
            "mesh[{i}].file `{}` must be an .obj, .gltf or .glb file",
            e.file.display()
        ));
    }
    if !file.is_file() {
        return Err(format!(
            "mesh[{i}].file `{}`: mesh file {} not found",
            e.file.display(),
            file.display()
        ));
    }
    let scene = super::load_with(&file, images)
        .map_err(|err| format!("mesh[{i}].file `{}`: {err}", e.file.display()))?;
    let scene = Rc::new(scene);
    files.insert(file, Rc::clone(&scene));
    Ok(scene)
}

/// Refuses a placement that leaves triangles whose normal length, from
/// the edges' cross product in f32, is 0 or infinite: a scale of 1e-16
/// (edges below about 1e-11 units) or a huge one. The renderer's own unit
/// normal scales before normalising and shades smaller triangles than
/// this (the power-of-two scale test reaches 2^-44), so the bound is
/// conservative; no test yet pins where ray-triangle hits give out below
/// it. Triangles already so in the mesh file are not the placement's doing
/// and are left to the loaders.
fn check_placement(i: usize, e: &MeshEntry, scene: &Scene, xf: &Xform) -> Result<(), String> {
    let normal_length = |t: [Vec3; 3]| (t[1] - t[0]).cross(t[2] - t[0]).length();
    let shadeable = |len: f32| len > 0.0 && len.is_finite();
    let tris = scene.triangles.as_slice();
    let lost: Vec<(usize, f32)> = tris
        .iter()
        .enumerate()
        .filter(|(_, t)| shadeable(normal_length(**t)))
        .map(|(k, t)| (k, normal_length(t.map(|v| xf.point(v)))))
        .filter(|&(_, len)| !shadeable(len))
        .collect();
    let Some(&(first, len)) = lost.first() else {
        return Ok(());
    };
    let keys: Vec<&str> = [
        ("scale", e.scale.is_some()),
        ("rotate", e.rotate.is_some()),
        ("translate", e.translate.is_some()),
    ]
    .iter()
    .filter_map(|&(key, set)| set.then_some(key))
    .collect();
    let (size, flow) = if len == 0.0 {
        ("small", "underflows")
    } else {
        ("large", "overflows")
    };
    Err(format!(
        "mesh[{i}]: placed by its {}, {} of the {} triangles of `{}` become too {size} for f32 \
         (the first is triangle {first}): the length of their normal {flow}, so they could not \
         be shaded",
        keys.join(", "),
        lost.len(),
        tris.len(),
        e.file.display()
    ))
}

/// `cutout_channel`'s value.
fn cutout_channel(name: &str) -> Result<Channel, String> {
    Ok(match name {
        "alpha" => Channel::Alpha,
        "luminance" => Channel::Luminance,
        "red" => Channel::Red,
        "green" => Channel::Green,
        "blue" => Channel::Blue,
        _ => {
            return Err(format!(
                "`{name}` is not one of alpha, luminance, red, green, blue"
            ))
        }
    })
}

/// Reads the `kd_texture` and `cutout_texture` of every `[[material]]`,
/// each file once. The scene file names them itself, so one that cannot be
/// read is an error (as a missing mesh file is), where a mesh's own texture
/// costs a warning.
fn load_textures(
    dir: &Path,
    defs: &mut [MaterialEntry],
    images: &mut ImageFiles,
) -> Result<(), String> {
    for (i, def) in defs.iter_mut().enumerate() {
        // A file that failed once has already returned its error, so
        // `None` (failed before) is not met here.
        let mut read = |key: &str, file: &Option<PathBuf>| -> Result<_, String> {
            let Some(file) = file else { return Ok(None) };
            images
                .get(&dir.join(file))
                .map_err(|e| format!("material[{i}].{key}: {e}"))
        };
        def.kd_map = read("kd_texture", &def.kd_texture)?.map(TextureMap::new);
        let Some(texture) = read("cutout_texture", &def.cutout_texture)? else {
            continue;
        };
        let channel = match &def.cutout_channel {
            Some(c) => cutout_channel(c)?,
            None => Cutout::channel_of(&texture),
        };
        def.cutout = Some(Cutout {
            map: Some(TextureMap::new(texture)),
            channel,
            factor: 1.0,
            cutoff: def.alpha_cutoff.unwrap_or(Cutout::DEFAULT_CUTOFF),
        });
    }
    Ok(())
}

fn apply_def(m: &mut Material, def: &MaterialEntry) {
    if let Some(kd) = def.kd {
        m.kd = kd.vec();
    }
    if let Some(map) = &def.kd_map {
        m.kd_map = Some(map.clone());
    }
    if let Some(cutout) = &def.cutout {
        m.cutout = Some(cutout.clone());
    }
    if let Some(ks) = def.ks {
        m.ks = ks.vec();
    }
    if let Some(s) = def.shininess {
        m.shininess = s;
    }
    if let Some(kr) = def.kr {
        m.kr = kr.vec();
    }
}

/// Applies the `[[material]]` entries named like `m`, marking them used.
fn apply_defs(m: &mut Material, defs: &[MaterialEntry], used: &mut [bool]) {
    for (d, u) in defs.iter().zip(used.iter_mut()) {
        if d.name == m.name {
            apply_def(m, d);
            *u = true;
        }
    }
}

/// The scene material for a mesh's `material = name`: a `[[material]]` of
/// that name (its unset fields take the defaults), else the first material
/// of that name in the meshes (with any `[[material]]` override applied).
fn resolve_material(
    b: &mut SceneBuilder,
    name: &str,
    defs: &[MaterialEntry],
    meshes: &[(Rc<Scene>, Xform)],
    used: &mut [bool],
) -> Option<u32> {
    let base = meshes
        .iter()
        .flat_map(|(s, _)| &s.materials)
        .find(|m| m.name == name)
        .cloned()
        .or_else(|| defs.iter().any(|d| d.name == name).then(Material::default))?;
    let mut m = Material {
        name: name.to_string(),
        ..base
    };
    apply_defs(&mut m, defs, used);
    Some(b.add_material(m))
}

/// The file's own materials, with the [[material]] tables laid over them.
fn own_materials(
    b: &mut SceneBuilder,
    scene: &Scene,
    defs: &[MaterialEntry],
    used: &mut [bool],
) -> Vec<u32> {
    scene
        .materials
        .iter()
        .map(|m| {
            let mut m = m.clone();
            apply_defs(&mut m, defs, used);
            b.add_material(m)
        })
        .collect()
}

fn add_mesh(b: &mut SceneBuilder, entry: &MeshEntry, scene: &Scene, xf: &Xform, ids: &[u32]) {
    let tris = scene.triangles.as_slice();
    for o in &scene.objects {
        let name = match (&entry.name, scene.objects.len()) {
            (Some(n), 1) => n.clone(),
            (Some(n), _) => format!("{n}/{}", o.name),
            (None, _) => o.name.clone(),
        };
        b.begin_object(&name);
        for t in o.triangles.start as usize..o.triangles.end as usize {
            let mut p = tris[t].map(|v| xf.point(v));
            let mut corners = Corners {
                normals: scene
                    .normals
                    .as_ref()
                    .map(|ns| ns[t].map(|v| xf.normal * v)),
                uv: scene.uvs.as_ref().map(|uvs| uvs[t]),
                color: scene.colors.as_ref().map(|cs| cs[t]),
            };
            if xf.flip {
                p.swap(1, 2);
                corners = corners.swapped();
            }
            b.push(p, corners, ids[scene.material_of[t] as usize]);
        }
    }
}

fn light(i: usize, l: &LightEntry) -> PointLight {
    PointLight {
        name: l.name.clone().unwrap_or_else(|| format!("light {i}")),
        // A directional light has no position; it is never read.
        position: l.position.map_or(Vec3::ZERO, Vec3::from),
        intensity: l.intensity.vec(),
        // Both checked by `validate`.
        emission: emission(i, l).unwrap_or_default(),
        shadow: shadow_mode(i, l).unwrap_or_default(),
    }
}

/// A light's cone and range, or that it is directional; the errors name
/// the key.
fn emission(i: usize, l: &LightEntry) -> Result<Emission, String> {
    let key = |k: &str| format!("light[{i}].{k}");
    let Some(position) = l.position else {
        return directional(i, l);
    };
    let mut e = Emission::EVERYWHERE;
    let axis = match (l.direction, l.target) {
        (Some(_), Some(_)) => {
            return Err(format!(
                "light[{i}]: give a spot's `direction` or its `target`, not both"
            ))
        }
        (Some(d), None) => {
            finite3(&key("direction"), d)?;
            Some((Vec3::from(d), "direction"))
        }
        (None, Some(t)) => {
            finite3(&key("target"), t)?;
            // In f64: far-apart points overflow an f32 difference.
            let axis = Vec3::from(t).as_dvec3() - Vec3::from(position).as_dvec3();
            Some(((axis / axis.length()).as_vec3(), "target"))
        }
        (None, None) => None,
    };
    match axis {
        Some((axis, from)) => {
            let (inner, outer) = (l.inner_angle.unwrap_or(0.0), l.outer_angle.unwrap_or(45.0));
            finite(&key("inner_angle"), inner)?;
            finite(&key("outer_angle"), outer)?;
            let spot = Spot::new(axis, inner.to_radians(), outer.to_radians()).map_err(|err| match err {
                EmissionError::Direction(_) if from == "target" => {
                    format!("{}: the target is the light's own position", key("target"))
                }
                EmissionError::Direction(_) => format!("{}: the direction is zero", key("direction")),
                _ => format!(
                    "light[{i}]: the spot's angles must satisfy 0 <= inner_angle <= outer_angle <= 90 \
                     degrees with outer_angle > 0, got inner_angle {inner} and outer_angle {outer}"
                ),
            })?;
            e = e.with_spot(spot);
        }
        None => {
            for (k, v) in [
                ("inner_angle", l.inner_angle),
                ("outer_angle", l.outer_angle),
            ] {
                if v.is_some() {
                    return Err(format!(
                        "{}: a spot's cone needs its `direction` or `target`",
                        key(k)
                    ));
                }
            }
        }
    }
    if let Some(r) = l.range {
        e = e.with_range(r).map_err(|_| {
            format!(
                "{} must be a positive finite distance, got {r}",
                key("range")
            )
        })?;
    }
    Ok(e)
}

/// A light without a position: directional, its light travelling along
/// `direction`; nothing else of a spot applies.
fn directional(i: usize, l: &LightEntry) -> Result<Emission, String> {
    let Some(d) = l.direction else {
        return Err(format!(
            "light[{i}]: a light needs a `position` (a point or spot light), or only a \
             `direction` (a directional light)"
        ));
    };
    finite3(&format!("light[{i}].direction"), d)?;
    let extra = [
        ("target", l.target.is_some()),
        ("inner_angle", l.inner_angle.is_some()),
        ("outer_angle", l.outer_angle.is_some()),
        ("range", l.range.is_some()),
    ];
    if let Some((k, _)) = extra.iter().find(|(_, set)| *set) {
        return Err(format!(
            "light[{i}].{k}: a directional light (a `direction` without a `position`) has no cone, \
             target or range"
        ));
    }
    Emission::directional(Vec3::from(d))
        .map_err(|_| format!("light[{i}].direction: the direction is zero"))
}

fn shadow_mode(i: usize, l: &LightEntry) -> Result<ShadowMode, String> {
    match &l.shadow {
        None => Ok(ShadowMode::Auto),
        Some(s) => s
            .parse::<ShadowMode>()
            .map_err(|e| format!("light[{i}].shadow: {e}")),
    }
}

fn camera(c: &CameraTable) -> CameraSpec {
    CameraSpec {
        eye: Vec3::from(c.eye),
        target: Vec3::from(c.target),
        up: Vec3::from(c.up),
        vfov_deg: c.vfov,
    }
}

fn settings(r: &RenderTable) -> RenderSettings {
    let d = RenderSettings::default();
    RenderSettings {
        width: r.width.unwrap_or(d.width),
        height: r.height.unwrap_or(d.height),
        spp: r.spp.unwrap_or(d.spp),
        max_depth: r.max_depth.unwrap_or(d.max_depth),
        background: r.background.map_or(d.background, Colour::vec),
    }
}

#[cfg(test)]
mod tests {
    use super::super::obj::tests::TestDir;
    use super::*;

    /// A unit quad in z = 0 facing +z, with a vertex normal, and a material.
    const QUAD: &str = "mtllib red.mtl\nv -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nvn 0 0 1\n\
                        usemtl red\nf 1//1 2//1 3//1 4//1\n";
    const RED: &str = "newmtl red\nKd 1 0 0\nKs 1 1 1\nNs 2\n";

    /// Loads a scene of the quad with `text` (TOML) after its `[[mesh]]`
    /// `file` key.
    fn load_quad(dir: &TestDir, text: &str) -> Result<Scene, String> {
        dir.write("quad.obj", QUAD);
        dir.write("red.mtl", RED);
        let scene = dir.write(
            "scene.toml",
            &format!("[[mesh]]\nfile = \"quad.obj\"\n{text}\n"),
        );
        load(&scene, &mut ImageFiles::default()).map_err(|e| e.to_string())
    }

    #[test]
    fn a_wrong_or_missing_key_of_rotate_is_named() {
        let dir = TestDir::new("rotate-keys");
        for (rotate, needle) in [
            ("{ axis = [0, 1, 0], angel = 90 }", "unknown field `angel`"),
            (
                "{ axis = [0, 1, 0], angle = 90, angel = 3 }",
                "unknown field `angel`",
            ),
            ("{ axis = [0, 1, 0] }", "missing field `angle`"),
            ("{ angle = 90 }", "missing field `axis`"),
            (
                "[0, 90]",
                "invalid length 2, expected three angles in degrees [x, y, z]",
            ),
            ("\"y\"", "three angles in degrees [x, y, z], or { axis"),
        ] {
            let e = load_quad(&dir, &format!("rotate = {rotate}")).expect_err(rotate);
            assert!(
                e.contains("scene.toml") && e.contains(needle),
                "{rotate}: {e}"
            );
        }
        for rotate in ["[0, 90, 0]", "{ axis = [0, 1, 0], angle = 90 }"] {
            load_quad(&dir, &format!("rotate = {rotate}")).expect(rotate);
        }
    }

    /// No component is zero, so none is refused as zero. Where the placed
    /// quad can be shaded it keeps finite normals facing where it was
    /// turned, and a mirroring scale still reverses the winding (each of
    /// these scales underflows f32 as a product); where it cannot, the
    /// error says so.
    #[test]
    fn tiny_scales_and_axes_are_not_zero() {
        let dir = TestDir::new("tiny-scale");
        for (text, facing) in [
            ("scale = [1e-10, 1e-10, 1e-30]", Vec3::Z),
            ("scale = [-1e-10, 1e-10, 1e-30]", Vec3::Z),
            ("rotate = { axis = [1e-23, 0, 0], angle = 90 }", Vec3::NEG_Y),
        ] {
            let s = load_quad(&dir, text).expect(text);
            assert_eq!(s.triangles.len(), 2, "{text}: {:?}", s.warnings);
            assert!(s.warnings.is_empty(), "{text}: {:?}", s.warnings);
            let normals = s.normals.as_ref().expect("vertex normals");
            for (t, n) in s.triangles.as_slice().iter().zip(normals) {
                let [a, b, c] = t.map(|p| p.as_dvec3());
                let winding = (b - a).cross(c - a).normalize().as_vec3();
                assert!(winding.distance(facing) < 1e-5, "{text}: {winding}");
                assert!(n.iter().all(|v| v.distance(facing) < 1e-5), "{text}: {n:?}");
            }
        }
        for text in ["scale = [1e-20, 1e-20, 1e-20]", "scale = 1e-16"] {
            let e = load_quad(&dir, text).expect_err(text);
            let want = "mesh[0]: placed by its scale, 2 of the 2 triangles of `quad.obj` become \
                        too small for f32 (the first is triangle 0): the length of their normal \
                        underflows";
            assert!(e.contains(want), "{text}: {e}");
        }
        let e = load_quad(&dir, "scale = [1, 0, 1]").expect_err("zero scale");
        assert!(
            e.contains("mesh[0].scale must not be zero on any axis, got 0 on y"),
            "{e}"
        );
        let e = load_quad(&dir, "rotate = { axis = [0, 0, 0], angle = 9 }").expect_err("no axis");
        assert!(e.contains("mesh[0].rotate.axis must not be zero"), "{e}");
    }

    /// `[[mesh]] material = "red"` with both a mesh material `red` and a
    /// `[[material]]` `red`: the table's fields are laid over the mesh's
    /// material, the fields it does not set stay the mesh's; a name only a
    /// table defines takes the defaults for the fields it does not set.
    #[test]
    fn a_forced_material_lays_the_table_over_the_meshs_own() {
        let dir = TestDir::new("forced-material");
        let table = |name: &str| {
            format!("material = \"{name}\"\n[[material]]\nname = \"{name}\"\nkd = [0, 0, 1]\n")
        };
        let s = load_quad(&dir, &table("red")).expect("red");
        let red = &s.materials[s.material_of[0] as usize];
        assert_eq!(red.name, "red");
        assert_eq!((red.kd, red.ks, red.shininess), (Vec3::Z, Vec3::ONE, 2.0));
        let s = load_quad(&dir, &table("blue")).expect("blue");
        let blue = &s.materials[s.material_of[0] as usize];
        let d = Material::default();
        assert_eq!(blue.name, "blue");
        assert_eq!(
            (blue.kd, blue.ks, blue.shininess, blue.kr),
            (Vec3::Z, d.ks, d.shininess, d.kr)
        );
    }

    /// `cutout_texture` with its channel and cutoff becomes the material's
    /// cut-out (by default alpha for an image with any, luminance for one
    /// without); impossible values are errors naming the key.
    #[test]
    fn cutout_texture_makes_a_cut_out_and_bad_values_are_errors() {
        let dir = TestDir::new("cutout-texture");
        image::GrayImage::from_pixel(4, 2, image::Luma([90]))
            .save(dir.path("mask.png"))
            .expect("png");
        image::RgbaImage::from_pixel(2, 2, image::Rgba([9, 9, 9, 100]))
            .save(dir.path("leaf.png"))
            .expect("png");
        let cut = |body: &str| {
            let text = format!("[[material]]\nname = \"red\"\n{body}\n");
            load_quad(&dir, &text).map(|s| s.materials[s.material_of[0] as usize].cutout.clone())
        };
        let c = cut("cutout_texture = \"mask.png\"")
            .expect("loads")
            .expect("cut");
        assert_eq!(
            (c.channel, c.cutoff, c.factor),
            (Channel::Luminance, 0.5, 1.0)
        );
        assert_eq!(c.map.expect("map").texture.size(), (4, 2));
        let c = cut("cutout_texture = \"leaf.png\"\nalpha_cutoff = 0.25").expect("loads");
        assert_eq!(
            c.map(|c| (c.channel, c.cutoff)),
            Some((Channel::Alpha, 0.25))
        );
        let c = cut("cutout_texture = \"leaf.png\"\ncutout_channel = \"green\"").expect("loads");
        assert_eq!(c.map(|c| c.channel), Some(Channel::Green));
        for (body, want) in [
            (
                "cutout_texture = \"\"",
                "material[0].cutout_texture must not be empty",
            ),
            (
                "alpha_cutoff = 0.5",
                "material[0]: cutout_channel and alpha_cutoff need a cutout_texture",
            ),
            (
                "cutout_texture = \"leaf.png\"\nalpha_cutoff = 1.5",
                "material[0].alpha_cutoff must be between 0 and 1, got 1.5",
            ),
            (
                "cutout_texture = \"leaf.png\"\ncutout_channel = \"matte\"",
                "material[0].cutout_channel: `matte` is not one of",
            ),
            (
                "cutout_texture = \"gone.png\"",
                "material[0].cutout_texture",
            ),
        ] {
            let e = cut(body).expect_err(body);
            assert!(e.contains(want), "{body}: {e}");
        }
    }

    /// `kd_texture` is read relative to the scene file and shared by the
    /// materials that name it; one that cannot be read is an error naming
    /// the key and the file (the user wrote it, unlike a mesh's own maps).
    #[test]
    fn kd_texture_is_read_beside_the_scene_file_and_a_missing_one_is_an_error() {
        let dir = TestDir::new("kd-texture");
        image::RgbaImage::from_pixel(5, 3, image::Rgba([10, 20, 30, 255]))
            .save(dir.path("red.png"))
            .expect("png");
        let s = load_quad(
            &dir,
            "[[material]]\nname = \"red\"\nkd_texture = \"red.png\"\n",
        )
        .expect("loads");
        let map = s.materials[s.material_of[0] as usize]
            .kd_map
            .as_ref()
            .expect("the texture");
        assert_eq!(map.texture.size(), (5, 3));
        let e = load_quad(
            &dir,
            "[[material]]\nname = \"red\"\nkd_texture = \"nope.png\"\n",
        )
        .expect_err("missing");
        assert!(
            e.contains("material[0].kd_texture")
                && e.contains("nope.png")
                && e.contains("scene.toml"),
            "{e}"
        );
        let e = load_quad(&dir, "[[material]]\nname = \"red\"\nkd_texture = \"\"\n")
            .expect_err("empty");
        assert!(
            e.contains("material[0].kd_texture must not be empty"),
            "{e}"
        );
    }

    /// Two mesh files naming one image share one decoded texture (a forest
    /// of tree files with one bark texture would otherwise hold it once a
    /// file).
    #[test]
    fn mesh_files_naming_one_image_share_its_texture() {
        let dir = TestDir::new("shared-texture");
        image::RgbaImage::from_pixel(4, 4, image::Rgba([10, 200, 30, 255]))
            .save(dir.path("bark.png"))
            .expect("png");
        dir.write("a.mtl", "newmtl bark\nmap_Kd bark.png\n");
        for name in ["a", "b"] {
            dir.write(
                &format!("{name}.obj"),
                "mtllib a.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nusemtl bark\nf 1/1 2/1 3/1\n",
            );
        }
        let scene = dir.write(
            "forest.toml",
            "[[mesh]]\nfile = \"a.obj\"\n[[mesh]]\nfile = \"b.obj\"\ntranslate = [3, 0, 0]\n",
        );
        let s = load(&scene, &mut ImageFiles::default()).expect("loads");
        let maps: Vec<_> = s
            .material_of
            .iter()
            .map(|&m| s.materials[m as usize].kd_map.as_ref().expect("textured"))
            .collect();
        assert_eq!(maps.len(), 2);
        assert!(std::sync::Arc::ptr_eq(&maps[0].texture, &maps[1].texture));
    }

    fn light_of(dir: &TestDir, keys: &str) -> Result<PointLight, String> {
        let s = load_quad(
            dir,
            &format!("[[light]]\nposition = [0, 0, 4]\nintensity = 1\n{keys}"),
        )?;
        Ok(s.lights[0].clone())
    }

    #[test]
    fn spot_keys_make_a_cone_and_a_range() {
        let dir = TestDir::new("spot-keys");
        let l = light_of(
            &dir,
            "direction = [0, 0, -2]\ninner_angle = 10\nouter_angle = 30\nrange = 9",
        )
        .expect("spot");
        let spot = l.emission.spot().expect("a spot");
        assert!((spot.axis() - Vec3::NEG_Z).length() < 1e-6);
        let (inner, outer) = spot.angles();
        assert!(
            (inner.to_degrees() - 10.0).abs() < 1e-4 && (outer.to_degrees() - 30.0).abs() < 1e-4
        );
        assert_eq!(l.emission.range(), Some(9.0));
        // A target aims it; the outer angle defaults to glTF's 45 degrees.
        let l = light_of(&dir, "target = [4, 0, 0]").expect("aimed");
        let spot = l.emission.spot().expect("a spot");
        assert!((spot.axis() - Vec3::new(1.0, 0.0, -1.0).normalize()).length() < 1e-6);
        assert_eq!(spot.angles(), (0.0, 45f32.to_radians()));
        let l = light_of(&dir, "range = 3").expect("ranged");
        assert!(l.emission.spot().is_none());
        assert_eq!(l.emission.range(), Some(3.0));
        assert!(light_of(&dir, "").expect("plain").emission.is_everywhere());
    }

    #[test]
    fn impossible_spot_keys_are_errors_naming_the_key() {
        let dir = TestDir::new("spot-errors");
        for (keys, needle) in [
            (
                "direction = [0, 0, -1]\ntarget = [0, 0, 0]",
                "light[0]: give a spot's `direction` or its `target`, not both",
            ),
            (
                "direction = [0, 0, 0]",
                "light[0].direction: the direction is zero",
            ),
            (
                "target = [0, 0, 4]",
                "light[0].target: the target is the light's own position",
            ),
            (
                "direction = [0, 0, -1]\ninner_angle = 40\nouter_angle = 30",
                "inner_angle 40 and outer_angle 30",
            ),
            (
                "direction = [0, 0, -1]\nouter_angle = 95",
                "outer_angle <= 90",
            ),
            ("direction = [0, 0, -1]\nouter_angle = 0", "outer_angle > 0"),
            (
                "direction = [0, 0, -1]\ninner_angle = -5",
                "0 <= inner_angle",
            ),
            (
                "outer_angle = 30",
                "light[0].outer_angle: a spot's cone needs its `direction` or `target`",
            ),
            (
                "inner_angle = 3",
                "light[0].inner_angle: a spot's cone needs",
            ),
            (
                "range = 0",
                "light[0].range must be a positive finite distance, got 0",
            ),
            (
                "range = -2",
                "light[0].range must be a positive finite distance",
            ),
            (
                "direction = [0, 0, -1]\nouter_angle = nan",
                "light[0].outer_angle",
            ),
            ("directon = [0, 0, -1]", "unknown field `directon`"),
        ] {
            let e = light_of(&dir, keys).expect_err(keys);
            assert!(e.contains(needle), "{keys}: {e}");
        }
    }

    fn sun_of(dir: &TestDir, keys: &str) -> Result<PointLight, String> {
        let s = load_quad(dir, &format!("[[light]]\nintensity = 1\n{keys}"))?;
        Ok(s.lights[0].clone())
    }

    #[test]
    fn a_direction_without_a_position_is_a_directional_light() {
        let dir = TestDir::new("sun-keys");
        let l = sun_of(&dir, "direction = [0, -2, 0]").expect("a sun");
        assert_eq!(l.emission.toward(), Some(Vec3::Y));
        assert!(l.emission.spot().is_none() && l.emission.range().is_none());
        for (keys, needle) in [
            ("", "light[0]: a light needs a `position` (a point or spot light), or only a `direction`"),
            ("direction = [0, 0, 0]", "light[0].direction: the direction is zero"),
            ("direction = [0, -1, 0]\nrange = 3", "light[0].range: a directional light"),
            ("direction = [0, -1, 0]\nouter_angle = 30", "light[0].outer_angle: a directional light"),
            ("direction = [0, -1, 0]\ntarget = [0, 0, 0]", "light[0].target: a directional light"),
            ("direction = [0, -1, inf]", "light[0].direction"),
        ] {
            let e = sun_of(&dir, keys).expect_err(keys);
            assert!(e.contains(needle), "{keys}: {e}");
        }
    }

    #[test]
    fn a_far_target_is_aimed_at_not_mistaken_for_the_position() {
        let dir = TestDir::new("far-target");
        // 4e38 apart: the difference overflows f32.
        let s = load_quad(
            &dir,
            "[[light]]\nposition = [2e38, 0, 0]\nintensity = 1\ntarget = [-2e38, 0, 0]",
        )
        .expect("aimed far away");
        let l = &s.lights[0];
        let axis = l.emission.spot().expect("a spot").axis();
        assert!((axis - Vec3::NEG_X).length() < 1e-6, "{axis:?}");
    }

    #[test]
    fn three_number_keys_take_exactly_three() {
        let dir = TestDir::new("triples");
        for (text, needle) in [
            (
                "[[light]]\nposition = [0, 0, 4, 9]\nintensity = 1",
                "invalid length 4, expected three numbers",
            ),
            (
                "[[light]]\nposition = [0, 0]\nintensity = 1",
                "invalid length 2, expected three numbers",
            ),
            (
                "[[light]]\nposition = [0, 0, 4]\nintensity = 1\ndirection = [0, -1, 0, 0]",
                "invalid length 4",
            ),
            (
                "[[light]]\nposition = [0, 0, 4]\nintensity = [1, 1, 1, 1]",
                "one number (grey), or three numbers",
            ),
            (
                "[camera]\neye = [0, 0, 4, 1]\ntarget = [0, 0, 0]",
                "invalid length 4",
            ),
            (
                "[camera]\neye = [0, 0, 4]\ntarget = [0, 0, 0]\nup = [0, 1]",
                "invalid length 2",
            ),
        ] {
            let e = load_quad(&dir, text).expect_err(text);
            assert!(e.contains(needle), "{text}: {e}");
        }
        let e = load_quad(&dir, "translate = [1, 2, 3, 4]").expect_err("translate");
        assert!(e.contains("invalid length 4"), "{e}");
        let e = load_quad(&dir, "scale = [1, 2, 3, 4]").expect_err("scale");
        assert!(e.contains("one number, or three numbers"), "{e}");
        assert!(load_quad(&dir, "translate = [1, 2, 3]\nscale = [1, 2, 3]").is_ok());
    }
}
