//! The TOML scene file: meshes (OBJ or glTF, each optionally transformed
//! and given a material), camera, point lights, ambient light, material
//! definitions and render settings. docs/scene-format.md is the reference.
//!
//! Every table denies unknown keys, so a typo is an error naming the key.
//! To add a table: give [`SceneFile`] a field holding the table's own struct
//! (with `#[serde(deny_unknown_fields)]`), check its values in a
//! `validate_*` function that names the key, apply it in [`load`], and
//! document it in docs/scene-format.md.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use glam::{Mat3, Mat4, Quat, Vec3};
use serde::Deserialize;

use super::builder::{SceneBuilder, DEFAULT_AMBIENT};
use crate::effects::ShadowMode;
use crate::{CameraSpec, Material, PointLight, RenderSettings, Scene, SceneError};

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
    translate: Option<[f32; 3]>,
    rotate: Option<Rotate>,
    scale: Option<Scale>,
    material: Option<String>,
}

/// Degrees about the fixed X, then Y, then Z axes, or an axis and an angle.
#[derive(Debug, Deserialize)]
#[serde(
    untagged,
    expecting = "three angles in degrees [x, y, z], or { axis = [x, y, z], angle = degrees }"
)]
enum Rotate {
    Euler([f32; 3]),
    AxisAngle(AxisAngle),
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct AxisAngle {
    axis: [f32; 3],
    angle: f32,
}

#[derive(Debug, Deserialize)]
#[serde(untagged, expecting = "one number, or three numbers [x, y, z]")]
enum Scale {
    Uniform(f32),
    PerAxis([f32; 3]),
}

/// An RGB triple, or one number for grey.
#[derive(Clone, Copy, Debug, Deserialize)]
#[serde(untagged, expecting = "one number (grey), or three numbers [r, g, b]")]
enum Colour {
    Grey(f32),
    Rgb([f32; 3]),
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
    eye: [f32; 3],
    target: [f32; 3],
    #[serde(default = "default_up")]
    up: [f32; 3],
    #[serde(default = "default_vfov")]
    vfov: f32,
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
    position: [f32; 3],
    intensity: Colour,
    /// "auto" (default), "soft", "hard" or "none".
    #[serde(default)]
    shadow: Option<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct MaterialEntry {
    name: String,
    kd: Option<Colour>,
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

pub(crate) fn load(path: &Path) -> Result<Scene, SceneError> {
    let _span = tracing::info_span!("load_scene_file", path = %path.display()).entered();
    let text = std::fs::read_to_string(path).map_err(|source| SceneError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let mut b = SceneBuilder::new(path);
    let file: SceneFile =
        toml::from_str(&text).map_err(|e| b.invalid(e.to_string().trim_end().to_string()))?;
    validate(&file).map_err(|m| b.invalid(m))?;

    let dir = path.parent().unwrap_or(Path::new(""));
    let meshes = file
        .mesh
        .iter()
        .enumerate()
        .map(|(i, m)| load_mesh(dir, i, m).map_err(|msg| b.invalid(msg)))
        .collect::<Result<Vec<_>, _>>()?;

    let mut used_defs = vec![false; file.material.len()];
    let mut forced_ids: HashMap<&str, u32> = HashMap::new();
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
        add_mesh(
            &mut b,
            entry,
            scene,
            xf,
            forced,
            &file.material,
            &mut used_defs,
        );
        mesh_lights.extend(scene.lights.iter().map(|l| PointLight {
            position: xf.point(l.position),
            ..l.clone()
        }));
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
        finite3(&format!("light[{i}].position"), l.position)?;
        colour(&format!("light[{i}].intensity"), l.intensity)?;
        shadow_mode(i, l)?;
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
            if Vec3::from(a.axis).length_squared() == 0.0 {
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
        if s.x * s.y * s.z == 0.0 {
            return Err(format!("{key} must not be zero on any axis"));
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
                Quat::from_axis_angle(Vec3::from(a.axis).normalize(), a.angle.to_radians())
            }
        };
        let m = Mat4::from_scale_rotation_translation(
            scale,
            rotation,
            e.translate.map_or(Vec3::ZERO, Vec3::from),
        );
        let linear = Mat3::from_mat4(m);
        Xform {
            m,
            normal: linear.inverse().transpose(),
            flip: linear.determinant() < 0.0,
        }
    }

    fn point(&self, p: Vec3) -> Vec3 {
        self.m.transform_point3(p)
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

fn load_mesh(dir: &Path, i: usize, e: &MeshEntry) -> Result<(Scene, Xform), String> {
    let file = dir.join(&e.file);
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
    let scene = super::load_scene(&file)
        .map_err(|err| format!("mesh[{i}].file `{}`: {err}", e.file.display()))?;
    Ok((scene, Xform::new(e)))
}

fn apply_def(m: &mut Material, def: &MaterialEntry) {
    if let Some(kd) = def.kd {
        m.kd = kd.vec();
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
    meshes: &[(Scene, Xform)],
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

fn add_mesh(
    b: &mut SceneBuilder,
    entry: &MeshEntry,
    scene: &Scene,
    xf: &Xform,
    forced: Option<u32>,
    defs: &[MaterialEntry],
    used: &mut [bool],
) {
    let label = entry.file.display().to_string();
    for w in &scene.warnings {
        b.warn(format!("{label}: {w}"));
    }
    let ids: Vec<u32> = match forced {
        Some(id) => vec![id; scene.materials.len()],
        None => scene
            .materials
            .iter()
            .map(|m| {
                let mut m = m.clone();
                apply_defs(&mut m, defs, used);
                b.add_material(m)
            })
            .collect(),
    };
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
            let mut n = scene
                .normals
                .as_ref()
                .map(|ns| ns[t].map(|v| xf.normal * v));
            if xf.flip {
                p.swap(1, 2);
                if let Some(n) = n.as_mut() {
                    n.swap(1, 2);
                }
            }
            b.push(p, n, ids[scene.material_of[t] as usize]);
        }
    }
}

fn light(i: usize, l: &LightEntry) -> PointLight {
    PointLight {
        name: l.name.clone().unwrap_or_else(|| format!("light {i}")),
        position: Vec3::from(l.position),
        intensity: l.intensity.vec(),
        // Checked by `validate`.
        shadow: shadow_mode(i, l).unwrap_or_default(),
    }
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
