//! Scene loaders: OBJ + MTL (tobj, polygons triangulated by spade), glTF 2.0
//! (gltf) and the TOML scene file. Each returns a [`Scene`] whose invariants
//! hold, or a [`SceneError`] naming the file and the problem.

use std::path::Path;

use crate::{Scene, SceneError};

mod builder;
mod mtl;
mod obj;
mod triangulate;

/// Loads a scene file, choosing the loader by extension.
pub fn load_scene(path: &Path) -> Result<Scene, SceneError> {
    let _span = tracing::info_span!("load_scene", path = %path.display()).entered();
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("obj") => obj::load(path),
        _ => Err(SceneError::UnknownFormat {
            path: path.to_path_buf(),
        }),
    }
}
