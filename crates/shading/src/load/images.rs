//! Texture image files, read once per file however many materials name
//! them. A texture that cannot be read is not an error: the material keeps
//! its plain k_d and the scene's warnings say which file failed and why
//! (as a missing material library does), so a model whose images were not
//! copied along still renders.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::texture::Texture;

/// Textures by the path they were read from; failures are remembered too,
/// so a missing file is reported once.
#[derive(Debug, Default)]
pub(crate) struct ImageFiles {
    read: HashMap<PathBuf, Result<Arc<Texture>, String>>,
}

impl ImageFiles {
    /// The texture of the image file at `path`, or the message (naming the
    /// file) of why it cannot be used; `Err` only the first time a path
    /// fails, `Ok(None)` after, so each failure is warned of once.
    pub(crate) fn get(&mut self, path: &Path) -> Result<Option<Arc<Texture>>, String> {
        // `a/../t.png` and `t.png` are one file.
        let key = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf());
        if let Some(known) = self.read.get(&key) {
            return Ok(known.as_ref().ok().cloned());
        }
        let result = read(path);
        self.read.insert(key, result.clone());
        result.map(Some)
    }
}

/// Decodes an image file into a texture; the message names the file.
fn read(path: &Path) -> Result<Arc<Texture>, String> {
    let name = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| format!("{name}: cannot read texture ({e})"))?;
    let extension = path.extension().and_then(|e| e.to_str());
    Texture::decode(name.clone(), &bytes, extension)
        .map(Arc::new)
        .map_err(|e| format!("{name}: cannot decode texture ({e})"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_file_is_read_once_and_a_failure_reported_once() {
        let dir = std::env::temp_dir().join(format!("lightmesh-images-{}", std::process::id()));
        std::fs::create_dir_all(dir.join("sub")).expect("temp dir");
        let png = dir.join("red.png");
        image::RgbaImage::from_pixel(2, 2, image::Rgba([255, 0, 0, 255]))
            .save(&png)
            .expect("write png");
        let bad = dir.join("bad.png");
        std::fs::write(&bad, b"\x89PNG\r\n\x1a\n garbage").expect("write");
        let mut files = ImageFiles::default();
        let a = files.get(&png).expect("readable").expect("a texture");
        let b = files
            .get(&dir.join("sub/../red.png"))
            .expect("readable")
            .expect("a texture");
        assert!(Arc::ptr_eq(&a, &b), "one texture for both");
        let e = files.get(&bad).expect_err("corrupt");
        assert!(e.contains("bad.png") && e.contains("cannot decode"), "{e}");
        assert_eq!(files.get(&bad), Ok(None), "said once");
        let e = files.get(&dir.join("missing.png")).expect_err("missing");
        assert!(
            e.contains("missing.png") && e.contains("cannot read"),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).ok();
    }
}
