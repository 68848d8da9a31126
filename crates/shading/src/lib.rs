//! Scenes, shading and the renderer of lightmesh: from a scene file to a
//! written image and its report.
//!
//! Main types:
//! - [`Scene`] (triangles with materials (their diffuse
//!   [`texture::TextureMap`]s included), objects with their closedness,
//!   point lights, camera, ambient term and [`RenderSettings`]) and its
//!   loaders ([`load_scene`] for OBJ, glTF/GLB and the TOML scene file);
//! - [`effects::EffectsPlan`], what the scene calls for (shadow mode per
//!   light, where no occluder can exist, reflection depth, whether a light
//!   mesh is needed), decided before the render;
//! - [`render::Integrator`], the Whitted integrator over image tiles, and
//!   the [`render::Frame`] it fills;
//! - [`pipeline::RenderJob`] and [`pipeline::run`], the one entry point
//!   the CLI calls: load, plan, build, set up visibility, render, write,
//!   and the [`pipeline::RenderReport`] of counters and stage times;
//! - [`output`] (PNG/EXR, region parts and their assembly) and
//!   [`metrics`] (image comparison against a reference).
//!
//! Architecture invariant: shading decides what light reaches the eye; it
//! never decides *how* visibility is computed (that is a
//! `lightmesh_core::Visibility`) nor how rays are cast (an
//! `accel_grid::Accelerator`, and `accel_grid::TileBins` for the camera's
//! rays; the integrator only picks which of the two answers them). It
//! parses no command line and prints nothing: the CLI does both.

pub mod cutout;
pub mod effects;
pub mod load;
pub mod metrics;
pub mod output;
pub mod pipeline;
pub mod render;
pub mod scene;
pub mod texture;

pub use load::load_scene;
pub use scene::{CameraSpec, Material, Object, PointLight, RenderSettings, Scene, SceneError};
