//! The in-memory scene every loader produces and the renderer consumes.

use std::path::PathBuf;

use geometry::{Aabb, ClosedReport, Triangles, Vec3};
use glam::Vec2;

use lightmesh_core::Emission;

use crate::cutout::Cutout;
use crate::effects::ShadowMode;
use crate::texture::TextureMap;

/// A surface material in the terms of the paper's formula (1).
#[derive(Clone, Debug, PartialEq)]
pub struct Material {
    pub name: String,
    /// Diffuse reflectance k_d, linear RGB.
    pub kd: Vec3,
    /// A texture k_d is multiplied by, read at the triangle's texture
    /// coordinates (glTF's base colour texture, MTL's `map_Kd`). In a
    /// scene without any coordinates it is not read; a triangle without
    /// them in a scene with some reads it at (0, 0).
    pub kd_map: Option<TextureMap>,
    /// Where the surface is not there (an alpha mask): a hole every ray
    /// passes through.
    pub cutout: Option<Cutout>,
    /// Specular highlight coefficient k_s (Blinn-Phong lobe), linear RGB.
    pub ks: Vec3,
    /// Blinn-Phong exponent of the highlight.
    pub shininess: f32,
    /// Mirror reflectance: weight of the reflected ray's radiance I_r.
    /// Zero means no reflection ray is ever cast from this material.
    pub kr: Vec3,
}

impl Default for Material {
    fn default() -> Self {
        Material {
            name: "default".to_string(),
            kd: Vec3::splat(0.7),
            kd_map: None,
            cutout: None,
            ks: Vec3::ZERO,
            shininess: 32.0,
            kr: Vec3::ZERO,
        }
    }
}

/// A named piece of the scene: a contiguous range of triangles.
#[derive(Clone, Debug, PartialEq)]
pub struct Object {
    pub name: String,
    /// First triangle and one past the last.
    pub triangles: std::ops::Range<u32>,
    pub closed: ClosedReport,
}

/// A point light. `intensity` is radiant intensity per colour channel; the
/// irradiance at distance d is `intensity / d^2`, scaled by `emission`'s
/// factor (a spot light's cone, a range; documented in docs/).
#[derive(Clone, Debug, PartialEq)]
pub struct PointLight {
    pub name: String,
    pub position: Vec3,
    pub intensity: Vec3,
    /// Where the light shines: everywhere, or in a cone and/or a range.
    pub emission: Emission,
    /// How this light's shadows are made (`auto`: as the render method
    /// makes them).
    pub shadow: ShadowMode,
}

impl PointLight {
    /// The offset from `p` to the light, its squared length and the unit
    /// direction to it. A directional light arrives along its one
    /// direction with no falloff: its offset is that unit vector, its
    /// squared length 1.
    #[inline]
    pub fn incidence(&self, p: Vec3) -> (Vec3, f32, Vec3) {
        if !self.emission.is_everywhere() {
            if let Some(toward) = self.emission.toward() {
                return (toward, 1.0, toward);
            }
        }
        let to_light = self.position - p;
        let d2 = to_light.length_squared();
        (to_light, d2, to_light / d2.sqrt())
    }

    /// Where the light shines, in words ("spot along [0, -1, 0], full
    /// within 15 deg, none past 25 deg; range 10"), or `None` for a light
    /// that shines everywhere.
    pub fn reach(&self) -> Option<String> {
        if let Some(toward) = self.emission.toward() {
            return Some(format!(
                "directional, its light travelling along {:.3}",
                -toward
            ));
        }
        let spot = self.emission.spot().map(|s| {
            let (inner, outer) = s.angles();
            format!(
                "spot along {:.3}, full within {} deg, none past {} deg",
                s.axis(),
                round_deg(inner),
                round_deg(outer)
            )
        });
        let range = self
            .emission
            .range()
            .map(|r| format!("range {}", short_number(r)));
        match (spot, range) {
            (None, None) => None,
            (Some(s), None) => Some(s),
            (None, Some(r)) => Some(r),
            (Some(s), Some(r)) => Some(format!("{s}; {r}")),
        }
    }
}

/// A distance as a file would give it: 8 as `8`, 3.4e38 as `3.4e38`.
fn short_number(x: f32) -> String {
    if x != 0.0 && !(1e-3..1e6).contains(&x.abs()) {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}

/// Degrees to 0.01, so that the 25 deg a file gave reads back as 25.
fn round_deg(radians: f32) -> f64 {
    (f64::from(radians).to_degrees() * 100.0).round() / 100.0
}

/// Where the camera is. The image size comes from [`RenderSettings`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraSpec {
    pub eye: Vec3,
    pub target: Vec3,
    pub up: Vec3,
    pub vfov_deg: f32,
}

/// Render settings a scene file can carry; the CLI can override each.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderSettings {
    pub width: u32,
    pub height: u32,
    /// Samples per pixel (stratified supersampling).
    pub spp: u32,
    /// Maximum depth of mirror reflection.
    pub max_depth: u32,
    /// Background radiance, linear RGB.
    pub background: Vec3,
}

impl RenderSettings {
    /// The largest image side, from a scene file, the CLI or a part's
    /// sidecar: a frame of that square is 2^30 pixels, 16 GiB of radiance
    /// and visibility, and its pixel indices still fit in u32.
    pub const MAX_SIDE: u32 = 1 << 15;
    /// The deepest mirror recursion: each level is a stack frame of the
    /// recursive tracer on a worker thread.
    pub const MAX_DEPTH: u32 = 64;
}

impl Default for RenderSettings {
    fn default() -> Self {
        RenderSettings {
            width: 512,
            height: 512,
            spp: 1,
            max_depth: 4,
            background: Vec3::splat(0.05),
        }
    }
}

/// A loaded scene.
///
/// Invariants (checked by the loaders): every coordinate is finite, every
/// per-triangle array has `triangles.len()` entries, every material index is
/// valid, and objects partition the triangle list in order.
#[derive(Clone, Debug)]
pub struct Scene {
    /// Where it came from (for messages).
    pub source: PathBuf,
    pub triangles: Triangles,
    /// Shading normals at the three corners of each triangle, normalised.
    /// `None`: use the geometric normal.
    pub normals: Option<Vec<[Vec3; 3]>>,
    /// Texture coordinates at the three corners of each triangle (top-left
    /// origin, v down, as glTF has them). `None` when no triangle has any;
    /// a triangle without them has all three zero, so a textured material
    /// reads it one colour, the texture's at (0, 0), as glTF viewers do.
    pub uvs: Option<Vec<[Vec2; 3]>>,
    /// Vertex colours at the three corners of each triangle, linear RGB,
    /// multiplying k_d (glTF's `COLOR_0`, OBJ's `v x y z r g b`). `None`
    /// when no triangle has any; a triangle without them has white.
    pub colors: Option<Vec<[Vec3; 3]>>,
    /// Material index per triangle.
    pub material_of: Vec<u32>,
    /// Object index per triangle.
    pub object_of: Vec<u32>,
    pub materials: Vec<Material>,
    pub objects: Vec<Object>,
    pub lights: Vec<PointLight>,
    /// `None` when the file has no camera: the renderer frames the bounds.
    pub camera: Option<CameraSpec>,
    /// Ambient (scattered) light A of formula (1), linear RGB.
    pub ambient: Vec3,
    pub settings: RenderSettings,
    /// Things the loader skipped or replaced; shown in the summary.
    pub warnings: Vec<String>,
}

impl Scene {
    pub fn bounds(&self) -> Aabb {
        self.triangles.bounds()
    }

    /// Each light's shadow mode as the scene file asks for it: what the
    /// effects plan starts from, for `render` and `info` alike.
    pub fn shadow_modes(&self) -> Vec<ShadowMode> {
        self.lights.iter().map(|l| l.shadow).collect()
    }

    pub fn all_closed(&self) -> bool {
        self.objects.iter().all(|o| o.closed.is_closed())
    }

    /// A camera looking at the bounds' centre from the front-right and above,
    /// far enough for the bounding sphere to fit the narrower of the two
    /// fields of view of the image (`settings`: the horizontal one of a
    /// portrait image).
    pub fn default_camera(&self) -> CameraSpec {
        let b = self.bounds();
        let (center, radius) = if b.is_empty() {
            (Vec3::ZERO, 1.0)
        } else {
            (b.center(), (b.extent().length() * 0.5).max(1e-6))
        };
        let vfov_deg: f32 = 40.0;
        let half_v = vfov_deg.to_radians() * 0.5;
        let aspect = self.settings.width.max(1) as f32 / self.settings.height.max(1) as f32;
        let half_h = (half_v.tan() * aspect).atan();
        let dist = radius / half_v.min(half_h).sin();
        let dir = Vec3::new(0.35, 0.35, 1.0).normalize();
        CameraSpec {
            eye: center + dir * dist,
            target: center,
            up: Vec3::Y,
            vfov_deg,
        }
    }

    /// A white key light beside the eye of the scene's camera (or the
    /// default camera), raised along +y, bright enough to light the bounds'
    /// centre with unit irradiance. It lies on the eye's side of every
    /// axis plane through the centre that the eye is off, so a flat model
    /// in such a plane is lit on the side the camera sees.
    pub fn default_light(&self) -> PointLight {
        let cam = self.camera.unwrap_or_else(|| self.default_camera());
        let b = self.bounds();
        let (center, radius) = if b.is_empty() {
            (Vec3::ZERO, 1.0)
        } else {
            (b.center(), (b.extent().length() * 0.5).max(1e-6))
        };
        let toward_eye = (cam.eye - center).normalize_or_zero();
        // Each component of the offset has the sign of the eye's offset
        // from the centre (signum: +1 for +0), so it never pulls the light
        // across a plane the eye is off.
        let lift = Vec3::new(0.5, 1.5, 0.0) * toward_eye.signum();
        let position = center + (toward_eye + lift).normalize() * radius * 2.5;
        let d2 = (position - center).length_squared();
        PointLight {
            name: "default key light".to_string(),
            position,
            intensity: Vec3::splat(d2),
            emission: Emission::EVERYWHERE,
            shadow: ShadowMode::Auto,
        }
    }
}

/// Why a scene could not be loaded. Every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Invalid { path: PathBuf, message: String },
    #[error("{path}: unsupported file type (expected .obj, .gltf, .glb or .toml)")]
    UnknownFormat { path: PathBuf },
}

#[cfg(test)]
mod tests {
    use geometry::Camera;

    use super::*;

    fn box_scene(width: u32, height: u32) -> Scene {
        let (lo, hi) = (Vec3::new(-1.0, 0.0, -0.5), Vec3::new(3.0, 1.0, 0.5));
        Scene {
            source: "box".into(),
            triangles: Triangles::new(vec![[lo, Vec3::new(hi.x, lo.y, lo.z), hi]]),
            normals: None,
            uvs: None,
            colors: None,
            material_of: vec![0],
            object_of: vec![0],
            materials: vec![Material::default()],
            objects: Vec::new(),
            lights: Vec::new(),
            camera: None,
            ambient: Vec3::ZERO,
            settings: RenderSettings {
                width,
                height,
                ..RenderSettings::default()
            },
            warnings: Vec::new(),
        }
    }

    /// A flat model in a plane x, y or z = const, either way up, is lit by
    /// the default light on the side the default camera sees.
    #[test]
    fn the_default_light_is_on_the_cameras_side_of_a_flat_model() {
        for axis in 0..3 {
            let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
            let corner = |a: f32, b: f32| {
                let mut p = Vec3::splat(0.25);
                p[u] = a;
                p[v] = b;
                p
            };
            let tri = [corner(0.0, 0.0), corner(1.0, 0.0), corner(0.0, 1.0)];
            let mut s = box_scene(256, 256);
            s.triangles = Triangles::new(vec![tri]);
            let eye = s.default_camera().eye;
            let light = s.default_light().position;
            let side = |p: Vec3| (p[axis] - 0.25).signum();
            assert_eq!(
                side(eye),
                side(light),
                "plane {axis}: eye {eye}, light {light}"
            );
            assert!(
                side(light) != 0.0,
                "plane {axis}: light {light} in the plane"
            );
        }
    }

    /// The default camera sees every corner of the bounds, in landscape
    /// and in portrait images alike (a portrait's horizontal field of view
    /// is the narrower one).
    #[test]
    fn the_default_camera_frames_the_bounds_at_any_aspect() {
        for (w, h) in [(512, 512), (1024, 256), (256, 1024), (64, 640)] {
            let s = box_scene(w, h);
            let spec = s.default_camera();
            let cam = Camera::look_at(spec.eye, spec.target, spec.up, spec.vfov_deg, w, h)
                .expect("camera");
            let (right, up, forward) = cam.frame();
            let (sx0, sy0) = cam.slopes(0.0, 0.0);
            let b = s.bounds();
            for k in 0..8 {
                let pick = |bit: usize, lo: f32, hi: f32| if k >> bit & 1 == 0 { lo } else { hi };
                let corner = Vec3::new(
                    pick(0, b.min.x, b.max.x),
                    pick(1, b.min.y, b.max.y),
                    pick(2, b.min.z, b.max.z),
                );
                let d = corner - spec.eye;
                let depth = d.dot(forward);
                let (sx, sy) = (d.dot(right) / depth, d.dot(up) / depth);
                assert!(
                    sx.abs() <= sx0.abs() && sy.abs() <= sy0.abs(),
                    "{w}x{h}: corner {corner} at slopes ({sx}, {sy}), image ({sx0}, {sy0})"
                );
            }
        }
    }
}
