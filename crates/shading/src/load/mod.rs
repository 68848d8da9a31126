//! Scene loaders: OBJ + MTL (tobj, polygons triangulated by spade), glTF 2.0
//! (gltf) and the TOML scene file. Each returns a [`Scene`] whose invariants
//! hold, or a [`SceneError`] naming the file and the problem.

use std::path::Path;

use crate::{Scene, SceneError};
use images::ImageFiles;

mod accessor;
mod builder;
mod gltf_scene;
mod images;
mod mtl;
mod obj;
mod scene_file;
mod triangulate;

/// Loads a scene file, choosing the loader by extension.
pub fn load_scene(path: &Path) -> Result<Scene, SceneError> {
    load_with(path, &mut ImageFiles::default())
}

/// [`load_scene`] reading image files through `images`: a scene file's
/// meshes share one, so an image that several mesh files name is decoded
/// once.
fn load_with(path: &Path, images: &mut ImageFiles) -> Result<Scene, SceneError> {
    let _span = tracing::info_span!("load_scene", path = %path.display()).entered();
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("obj") => obj::load(path, images),
        Some("gltf" | "glb") => gltf_scene::load(path, images),
        Some("toml") => scene_file::load(path, images),
        _ => Err(SceneError::UnknownFormat {
            path: path.to_path_buf(),
        }),
    }
}
