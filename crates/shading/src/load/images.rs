//! Texture image files, read once per file however many materials name
//! them. A texture that cannot be read is not an error: the material keeps
//! its plain k_d and the scene's warnings say which file failed and why
//! (as a missing material library does), so a model whose images were not
//! copied along still renders.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use rayon::prelude::*;

use crate::texture::Texture;

/// Textures by the path they were read from; failures are remembered too,
/// so a missing file is reported once.
#[derive(Debug, Default)]
pub(crate) struct ImageFiles {
    read: HashMap<PathBuf, Entry>,
}

/// A file read: its texture, or why it cannot be one and whether that was
/// said yet.
#[derive(Debug)]
enum Entry {
    Read(Arc<Texture>),
    Failed { why: String, said: bool },
}

impl Entry {
    fn new(result: Result<Arc<Texture>, String>) -> Entry {
        match result {
            Ok(t) => Entry::Read(t),
            Err(why) => Entry::Failed { why, said: false },
        }
    }
}

impl ImageFiles {
    /// The texture of the image file at `path`, or the message (naming the
    /// file) of why it cannot be used; `Err` only the first time a path
    /// fails, `Ok(None)` after, so each failure is warned of once.
    pub(crate) fn get(&mut self, path: &Path) -> Result<Option<Arc<Texture>>, String> {
        let entry = self
            .read
            .entry(key(path))
            .or_insert_with(|| Entry::new(read(path)));
        match entry {
            Entry::Read(t) => Ok(Some(Arc::clone(t))),
            Entry::Failed { said: true, .. } => Ok(None),
            Entry::Failed { why, said } => {
                *said = true;
                Err(why.clone())
            }
        }
    }

    /// Reads the files of `paths` not read yet, in parallel: a model's
    /// textures are often a dozen 4k images, each a fraction of a second
    /// to decode. [`Self::get`] then finds them, and reports a failure
    /// as it would have.
    pub(crate) fn prefetch<'p>(&mut self, paths: impl IntoIterator<Item = &'p Path>) {
        let mut todo: Vec<(PathBuf, &Path)> = Vec::new();
        for path in paths {
            let key = key(path);
            if !self.read.contains_key(&key) && !todo.iter().any(|(k, _)| *k == key) {
                todo.push((key, path));
            }
        }
        let read: Vec<_> = todo
            .into_par_iter()
            .map(|(key, path)| (key, Entry::new(read(path))))
            .collect();
        self.read.extend(read);
    }
}

/// `a/../t.png` and `t.png` are one file.
fn key(path: &Path) -> PathBuf {
    std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf())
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
        // Prefetched or not, a failure is reported once, by `get`.
        files.prefetch([bad.as_path(), png.as_path()]);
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
