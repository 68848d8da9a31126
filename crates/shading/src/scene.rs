//! The in-memory scene every loader produces and the renderer consumes.

use std::path::PathBuf;

use geometry::{Aabb, ClosedReport, Triangles, Vec3};

use crate::effects::ShadowMode;

/// A surface material in the terms of the paper's formula (1).
#[derive(Clone, Debug, PartialEq)]
pub struct Material {
    pub name: String,
    /// Diffuse reflectance k_d, linear RGB.
    pub kd: Vec3,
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
/// irradiance at distance d is `intensity / d^2` (documented in docs/).
#[derive(Clone, Debug, PartialEq)]
pub struct PointLight {
    pub name: String,
    pub position: Vec3,
    pub intensity: Vec3,
    /// How this light's shadows are made (`auto`: as the render method
    /// makes them).
    pub shadow: ShadowMode,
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

    pub fn all_closed(&self) -> bool {
        self.objects.iter().all(|o| o.closed.is_closed())
    }

    /// A camera looking at the bounds' centre from the front-right and above,
    /// far enough for the bounding sphere to fit the vertical field of view.
    pub fn default_camera(&self) -> CameraSpec {
        let b = self.bounds();
        let (center, radius) = if b.is_empty() {
            (Vec3::ZERO, 1.0)
        } else {
            (b.center(), (b.extent().length() * 0.5).max(1e-6))
        };
        let vfov_deg: f32 = 40.0;
        let dist = radius / (vfov_deg.to_radians() * 0.5).sin();
        let dir = Vec3::new(0.35, 0.35, 1.0).normalize();
        CameraSpec {
            eye: center + dir * dist,
            target: center,
            up: Vec3::Y,
            vfov_deg,
        }
    }

    /// A white key light above and in front of the scene, bright enough to
    /// light the bounds' centre with unit irradiance.
    pub fn default_light(&self) -> PointLight {
        let cam = self.default_camera();
        let b = self.bounds();
        let (center, radius) = if b.is_empty() {
            (Vec3::ZERO, 1.0)
        } else {
            (b.center(), (b.extent().length() * 0.5).max(1e-6))
        };
        let toward_eye = (cam.eye - center).normalize_or_zero();
        let position = center + (toward_eye + Vec3::new(-0.5, 1.5, 0.0)).normalize() * radius * 2.5;
        let d2 = (position - center).length_squared();
        PointLight {
            name: "default key light".to_string(),
            position,
            intensity: Vec3::splat(d2),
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
