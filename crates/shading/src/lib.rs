//! Scenes, shading and the renderer of lightmesh.
//!
//! Main types: [`Scene`] (triangles with materials, objects with their
//! closedness, point lights, camera, ambient term and render settings) and
//! its loaders ([`load_scene`] for OBJ, glTF/GLB and the TOML scene file).
//!
//! Architecture invariant: shading decides what light reaches the eye; it
//! never decides *how* visibility is computed (that is a
//! `lightmesh_core::Visibility`) nor how rays are cast (an
//! `accel_grid::Accelerator`, and `accel_grid::TileBins` for the camera's
//! rays; the integrator only picks which of the two answers them).

pub mod effects;
pub mod load;
pub mod metrics;
pub mod scene;

pub use load::load_scene;

pub use scene::{CameraSpec, Material, Object, PointLight, RenderSettings, Scene, SceneError};
pub mod output;
pub mod pipeline;
pub mod render;
