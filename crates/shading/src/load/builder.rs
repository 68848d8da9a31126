//! Accumulates triangles, materials and objects and hands out a [`Scene`]
//! whose invariants hold. Every loader goes through it, so the checks live
//! in one place: degenerate triangles are dropped (and counted), missing or
//! broken shading normals are replaced by geometric ones, every object's
//! closedness is computed, and every coordinate is checked finite.

use std::path::{Path, PathBuf};

use geometry::{check_closed, ClosedReport, Triangles, Vec3};
use glam::Vec2;
use rayon::prelude::*;

use crate::{CameraSpec, Material, Object, PointLight, RenderSettings, Scene, SceneError};

/// The note of a scene without triangles.
pub(crate) const NO_TRIANGLES: &str = "the scene has no triangles";
/// Triangles a scene may hold, instances included: about 5 GiB for the
/// triangles, normals and tables alone, before any accelerator.
pub(crate) const MAX_TRIANGLES: usize = 1 << 26;

/// Ambient light A of a scene file that names none (a bare OBJ or glTF):
/// enough to see shadowed surfaces, small against a default key light.
pub(crate) const DEFAULT_AMBIENT: f32 = 0.03;

/// Largest light intensity (per channel) and ambient term a scene may have.
/// Formula (1) adds I / d^2 * (kd + ks) per light: with I and the
/// coefficients bounded like this, a pixel stays finite in f32 unless a
/// light sits within about 1e-8 units of the surface it lights, while
/// scenes with coordinates up to 1e9 (where I ~ d^2) still fit.
pub(crate) const MAX_INTENSITY: f32 = 1e20;
/// Largest diffuse and highlight coefficient.
pub(crate) const MAX_COEFFICIENT: f32 = 1e3;

/// Checks that the numbers formula (1) multiplies stay finite: light
/// positions finite; intensities, ambient and material coefficients finite,
/// non-negative and bounded; mirror reflectance at most 1, because the
/// reflected radiance is multiplied by it once per bounce (a file with
/// kr = 2 and 64 bounces would overflow). Found by fuzzing: a glTF light
/// intensity of 1e39 parses to infinity and made pixels infinite.
fn check_radiometry(
    lights: &[PointLight],
    materials: &[Material],
    ambient: Vec3,
) -> Result<(), String> {
    let within = |v: Vec3, max: f32| {
        v.is_finite() && v.cmpge(Vec3::ZERO).all() && v.cmple(Vec3::splat(max)).all()
    };
    for l in lights {
        if !l.position.is_finite() {
            return Err(format!(
                "light `{}`: position {} is not finite",
                l.name, l.position
            ));
        }
        if !within(l.intensity, MAX_INTENSITY) {
            return Err(format!(
                "light `{}`: intensity {} must be finite, >= 0 and at most {MAX_INTENSITY:e}",
                l.name, l.intensity
            ));
        }
    }
    if !within(ambient, MAX_INTENSITY) {
        return Err(format!(
            "ambient {ambient} must be finite, >= 0 and at most {MAX_INTENSITY:e}"
        ));
    }
    for m in materials {
        for (key, v, max) in [
            ("kd", m.kd, MAX_COEFFICIENT),
            ("ks", m.ks, MAX_COEFFICIENT),
            ("kr", m.kr, 1.0),
        ] {
            if !within(v, max) {
                return Err(format!(
                    "material `{}`: {key} {v} must be finite, >= 0 and at most {max}",
                    m.name
                ));
            }
        }
        if !(m.shininess.is_finite() && m.shininess >= 0.0) {
            return Err(format!(
                "material `{}`: shininess {} must be finite and >= 0",
                m.name, m.shininess
            ));
        }
    }
    Ok(())
}

/// What a triangle carries at its corners besides positions (each `None`
/// where the file gives none).
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Corners {
    pub normals: Option<[Vec3; 3]>,
    pub uv: Option<[Vec2; 3]>,
    pub color: Option<[Vec3; 3]>,
}

impl Corners {
    /// The same with corners 1 and 2 swapped, for a triangle whose winding
    /// a mirroring transform reversed.
    pub(crate) fn swapped(self) -> Corners {
        fn swap<T>(mut a: [T; 3]) -> [T; 3] {
            a.swap(1, 2);
            a
        }
        Corners {
            normals: self.normals.map(swap),
            uv: self.uv.map(swap),
            color: self.color.map(swap),
        }
    }
}

/// `corners` when given and all `valid` (noted in `any`), else `none` at
/// all three (counted in `bad` when they were given).
fn valid_or<T: Copy>(
    corners: Option<[T; 3]>,
    valid: impl Fn(&T) -> bool,
    none: T,
    any: &mut bool,
    bad: &mut usize,
) -> [T; 3] {
    match corners {
        Some(c) if c.iter().all(valid) => {
            *any = true;
            c
        }
        Some(_) => {
            *bad += 1;
            [none; 3]
        }
        None => [none; 3],
    }
}

#[derive(Debug)]
pub(crate) struct SceneBuilder {
    source: PathBuf,
    tris: Vec<[Vec3; 3]>,
    normals: Vec<[Vec3; 3]>,
    any_normals: bool,
    uvs: Vec<[Vec2; 3]>,
    any_uvs: bool,
    bad_uvs: usize,
    colors: Vec<[Vec3; 3]>,
    any_colors: bool,
    bad_colors: usize,
    material_of: Vec<u32>,
    object_of: Vec<u32>,
    materials: Vec<Material>,
    default_material: Option<u32>,
    objects: Vec<Object>,
    open_object: Option<(String, u32)>,
    degenerate: usize,
    bad_normals: usize,
    pub lights: Vec<PointLight>,
    pub camera: Option<CameraSpec>,
    pub ambient: Vec3,
    pub settings: RenderSettings,
    pub warnings: Vec<String>,
}

impl SceneBuilder {
    pub(crate) fn new(source: &Path) -> Self {
        SceneBuilder {
            source: source.to_path_buf(),
            tris: Vec::new(),
            normals: Vec::new(),
            any_normals: false,
            uvs: Vec::new(),
            any_uvs: false,
            bad_uvs: 0,
            colors: Vec::new(),
            any_colors: false,
            bad_colors: 0,
            material_of: Vec::new(),
            object_of: Vec::new(),
            materials: Vec::new(),
            default_material: None,
            objects: Vec::new(),
            open_object: None,
            degenerate: 0,
            bad_normals: 0,
            lights: Vec::new(),
            camera: None,
            ambient: Vec3::splat(DEFAULT_AMBIENT),
            settings: RenderSettings::default(),
            warnings: Vec::new(),
        }
    }

    /// Refuses `more` triangles past [`MAX_TRIANGLES`]: a glTF file can
    /// instance one mesh under any number of nodes, and running out of
    /// memory aborts instead of naming the file.
    pub(crate) fn ensure_room(&self, more: usize) -> Result<(), SceneError> {
        let total = self.tris.len().saturating_add(more);
        if total > MAX_TRIANGLES {
            return Err(self.invalid(format!(
                "the scene would hold {total} triangles (mesh instances included), more than the {MAX_TRIANGLES} the renderer takes"
            )));
        }
        Ok(())
    }

    pub(crate) fn reserve(&mut self, triangles: usize) {
        self.tris.reserve(triangles);
        self.normals.reserve(triangles);
        self.uvs.reserve(triangles);
        self.colors.reserve(triangles);
        self.material_of.reserve(triangles);
        self.object_of.reserve(triangles);
    }

    pub(crate) fn add_material(&mut self, m: Material) -> u32 {
        self.materials.push(m);
        (self.materials.len() - 1) as u32
    }

    pub(crate) fn material_count(&self) -> u32 {
        self.materials.len() as u32
    }

    /// The index of [`Material::default`], added on first use.
    pub(crate) fn default_material(&mut self) -> u32 {
        if let Some(i) = self.default_material {
            return i;
        }
        let i = self.add_material(Material::default());
        self.default_material = Some(i);
        i
    }

    /// Starts a new object; the previous one ends. Objects left without
    /// triangles are dropped.
    pub(crate) fn begin_object(&mut self, name: &str) {
        self.end_object();
        self.open_object = Some((name.to_string(), self.tris.len() as u32));
    }

    fn end_object(&mut self) {
        let Some((name, start)) = self.open_object.take() else {
            return;
        };
        let end = self.tris.len() as u32;
        if start == end {
            return;
        }
        // Closedness is found for all objects at once, in `finish`.
        self.objects.push(Object {
            name,
            triangles: start..end,
            closed: ClosedReport::default(),
        });
    }

    /// Adds a triangle to the open object (starting an unnamed one if none
    /// is open). A triangle with no area is dropped and counted; shading
    /// normals that are zero or not finite are replaced by the geometric
    /// normal; texture coordinates and colours that are not finite are
    /// dropped (and counted), negative colour components clamped to 0.
    /// Positions must be finite (the loaders check them with a better
    /// message; [`finish`](Self::finish) re-checks).
    pub(crate) fn push(&mut self, tri: [Vec3; 3], corners: Corners, material: u32) {
        let Corners { normals, uv, color } = corners;
        let cross = (tri[1] - tri[0]).cross(tri[2] - tri[0]);
        if cross == Vec3::ZERO {
            self.degenerate += 1;
            return;
        }
        if self.open_object.is_none() {
            self.begin_object("unnamed");
        }
        let geometric = geometry::unit_direction(cross).unwrap_or(Vec3::ZERO);
        let normals = match normals.map(|n| n.map(Vec3::normalize_or_zero)) {
            Some(n) if n.iter().all(|v| *v != Vec3::ZERO) => {
                self.any_normals = true;
                n
            }
            Some(_) => {
                self.bad_normals += 1;
                [geometric; 3]
            }
            None => [geometric; 3],
        };
        let uv = valid_or(
            uv,
            |c| c.is_finite(),
            Vec2::ZERO,
            &mut self.any_uvs,
            &mut self.bad_uvs,
        );
        let color = valid_or(
            color,
            |c| c.is_finite(),
            Vec3::ONE,
            &mut self.any_colors,
            &mut self.bad_colors,
        )
        .map(|c| c.max(Vec3::ZERO));
        debug_assert!((material as usize) < self.materials.len());
        self.tris.push(tri);
        self.colors.push(color);
        self.normals.push(normals);
        self.uvs.push(uv);
        self.material_of.push(material);
        self.object_of.push(self.objects.len() as u32);
    }

    /// Warns of the materials whose transparency or emission the renderer
    /// ignores (each loader counts them in its own terms).
    pub(crate) fn warn_unrendered(&mut self, transparent: usize, emissive: usize) {
        if transparent > 0 {
            self.warn(format!(
                "{transparent} materials are transparent: rendered opaque, casting full shadows"
            ));
        }
        if emissive > 0 {
            self.warn(format!(
                "{emissive} materials are emissive: emission is not rendered (only point lights light the scene)"
            ));
        }
    }

    pub(crate) fn warn(&mut self, message: impl Into<String>) {
        self.warnings.push(message.into());
    }

    /// The scene, after checking its invariants.
    pub(crate) fn finish(mut self) -> Result<Scene, SceneError> {
        self.end_object();
        if self.degenerate > 0 {
            let n = self.degenerate;
            self.warn(format!("{n} triangles with zero area skipped"));
        }
        if self.bad_normals > 0 {
            let n = self.bad_normals;
            self.warn(format!(
                "{n} triangles had zero or non-finite shading normals: geometric normals used"
            ));
        }
        if self.bad_uvs > 0 {
            let n = self.bad_uvs;
            self.warn(format!(
                "{n} triangles had non-finite texture coordinates: their textures are not read"
            ));
        }
        if self.bad_colors > 0 {
            let n = self.bad_colors;
            self.warn(format!(
                "{n} triangles had non-finite vertex colours: white used"
            ));
        }
        if let Some(i) = self
            .tris
            .iter()
            .position(|t| !t.iter().all(|p| p.is_finite()))
        {
            return Err(self.invalid(format!(
                "triangle {i} has a non-finite coordinate after transformation"
            )));
        }
        if self.tris.is_empty() {
            self.warn(NO_TRIANGLES);
        }
        // Objects in parallel: on the garden (150 objects, 231,672
        // triangles) this is 300 M instructions, a sixth of the load.
        let tris = &self.tris;
        self.objects.par_iter_mut().for_each(|o| {
            o.closed = check_closed(&tris[o.triangles.start as usize..o.triangles.end as usize]);
        });
        let materials = if self.materials.is_empty() {
            vec![Material::default()]
        } else {
            std::mem::take(&mut self.materials)
        };
        if let Err(message) = check_radiometry(&self.lights, &materials, self.ambient) {
            return Err(self.invalid(message));
        }
        debug_assert!(self
            .material_of
            .iter()
            .all(|&m| (m as usize) < materials.len()));
        Ok(Scene {
            source: self.source,
            triangles: Triangles::new(self.tris),
            normals: self.any_normals.then_some(self.normals),
            uvs: self.any_uvs.then_some(self.uvs),
            colors: self.any_colors.then_some(self.colors),
            material_of: self.material_of,
            object_of: self.object_of,
            materials,
            objects: self.objects,
            lights: self.lights,
            camera: self.camera,
            ambient: self.ambient,
            settings: self.settings,
            warnings: self.warnings,
        })
    }

    pub(crate) fn invalid(&self, message: impl Into<String>) -> SceneError {
        SceneError::Invalid {
            path: self.source.clone(),
            message: message.into(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn triangles_past_the_limit_are_refused_naming_the_file() {
        let mut b = SceneBuilder::new(Path::new("many.gltf"));
        let m = b.default_material();
        b.push([Vec3::ZERO, Vec3::X, Vec3::Y], Corners::default(), m);
        assert!(b.ensure_room(MAX_TRIANGLES - 1).is_ok());
        let e = b.ensure_room(MAX_TRIANGLES).expect_err("one too many");
        let text = e.to_string();
        assert!(
            text.contains("many.gltf") && text.contains(&(MAX_TRIANGLES + 1).to_string()),
            "{text}"
        );
    }
}
