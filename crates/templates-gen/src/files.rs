//! Template files on disk: naming, atomic writes, loading.

use std::fs;
use std::io::{self, Read, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use thiserror::Error;

use crate::format::{declared_len, FormatError, HEADER_LEN};
use crate::params::Params;
use crate::template::Template;

/// A failure reading or writing a template file; every variant names it.
#[derive(Debug, Error)]
pub enum TemplateError {
    #[error("template file {}: {source}", path.display())]
    Io { path: PathBuf, source: io::Error },
    #[error("template file {} is corrupt or does not match: {kind}", path.display())]
    Format { path: PathBuf, kind: FormatError },
    #[error("template file {}: writing it through {}: {source}", path.display(), tmp.display())]
    Write {
        path: PathBuf,
        tmp: PathBuf,
        source: io::Error,
    },
    #[error("template directory {}: {source}", path.display())]
    Dir { path: PathBuf, source: io::Error },
}

/// How [`load_or_generate`] obtained its template.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Origin {
    Loaded {
        path: PathBuf,
    },
    Generated {
        written: PathBuf,
    },
    /// Generated, but the file could not be written (a read-only or
    /// missing directory): the template is used from memory.
    Unwritten {
        path: PathBuf,
        error: String,
    },
}

impl Template {
    /// `lmm-template-ns{ns}-ki{kI}.bin`, kI as in [`Params::ki_text`]
    /// (e.g. `lmm-template-ns8-ki1.1.bin`, `lmm-template-ns16-ki2.0.bin`).
    pub fn file_name(params: Params) -> String {
        format!("lmm-template-ns{}-ki{}.bin", params.ns(), params.ki_text())
    }

    /// Writes the file atomically: to a temporary file in the same
    /// directory, flushed to disk, then renamed over `path`, so a reader
    /// never sees a half-written template.
    pub fn write_to(&self, path: &Path) -> Result<(), TemplateError> {
        let _span = tracing::debug_span!("write_template", path = %path.display()).entered();
        let io_err = |source| TemplateError::Io {
            path: path.to_path_buf(),
            source,
        };
        let name = path.file_name().ok_or_else(|| {
            io_err(io::Error::new(
                io::ErrorKind::InvalidInput,
                "path has no file name",
            ))
        })?;
        let mut tmp_name = std::ffi::OsString::from(".");
        tmp_name.push(name);
        // Process id and a counter keep concurrent writers (other processes
        // or threads) off each other's temporary files.
        static NEXT: AtomicU64 = AtomicU64::new(0);
        let n = NEXT.fetch_add(1, Ordering::Relaxed);
        tmp_name.push(format!(".tmp{}-{n}", std::process::id()));
        let tmp = path.with_file_name(tmp_name);
        if let Err(source) = write_synced(&tmp, &self.to_bytes()) {
            // Best effort: the temporary file is ours and useless now.
            let _ = fs::remove_file(&tmp);
            return Err(TemplateError::Write {
                path: path.to_path_buf(),
                tmp,
                source,
            });
        }
        if let Err(e) = fs::rename(&tmp, path) {
            let _ = fs::remove_file(&tmp);
            return Err(io_err(e));
        }
        Ok(())
    }

    /// Reads and validates the file at `path` written for `expected`. The
    /// header is checked before the body is read, and no more is read
    /// than it declares (plus a byte, to see trailing data): a large
    /// stray file or a device such as `/dev/zero` under the template's
    /// name is an error, not an unbounded read.
    pub fn read_from(path: &Path, expected: Params) -> Result<Self, TemplateError> {
        let _span = tracing::debug_span!("read_template", path = %path.display()).entered();
        let io_err = |source| TemplateError::Io {
            path: path.to_path_buf(),
            source,
        };
        let format_err = |kind| TemplateError::Format {
            path: path.to_path_buf(),
            kind,
        };
        let mut file = fs::File::open(path).map_err(io_err)?;
        let mut bytes = Vec::with_capacity(HEADER_LEN);
        (&mut file)
            .take(HEADER_LEN as u64)
            .read_to_end(&mut bytes)
            .map_err(io_err)?;
        let needed = declared_len(&bytes, expected).map_err(format_err)?;
        let on_disk = file.metadata().map_err(io_err)?;
        if on_disk.is_file() && on_disk.len() > needed {
            return Err(format_err(FormatError::Inconsistent(format!(
                "{} bytes after the checksum",
                on_disk.len() - needed
            ))));
        }
        let rest = (needed + 1).saturating_sub(bytes.len() as u64);
        file.take(rest).read_to_end(&mut bytes).map_err(io_err)?;
        Template::from_bytes(&bytes, expected).map_err(format_err)
    }
}

fn write_synced(path: &Path, bytes: &[u8]) -> io::Result<()> {
    let mut f = fs::File::create(path)?;
    f.write_all(bytes)?;
    f.sync_all()
}

/// Loads `dir/`[`Template::file_name`]`(params)`; when the file does not
/// exist, generates the template, creates `dir` if needed and writes the
/// file. A file that exists but fails validation is an error naming it and
/// is left as it is: it is never silently replaced. A file that cannot be
/// written is no reason to refuse the template just generated: it comes
/// back as [`Origin::Unwritten`] with the reason, for the caller to say.
pub fn load_or_generate(dir: &Path, params: Params) -> Result<(Template, Origin), TemplateError> {
    let path = dir.join(Template::file_name(params));
    match Template::read_from(&path, params) {
        Ok(t) => Ok((t, Origin::Loaded { path })),
        // No file there: also when a component of `dir` is a file.
        Err(TemplateError::Io { source, .. })
            if matches!(
                source.kind(),
                io::ErrorKind::NotFound | io::ErrorKind::NotADirectory
            ) =>
        {
            tracing::info!(path = %path.display(), "template file missing, generating it");
            let t = Template::generate(params);
            let written = fs::create_dir_all(dir)
                .map_err(|source| TemplateError::Dir {
                    path: dir.to_path_buf(),
                    // "File exists" would say the opposite of the problem.
                    source: if source.kind() == io::ErrorKind::AlreadyExists {
                        io::Error::new(
                            io::ErrorKind::NotADirectory,
                            "it exists and is not a directory",
                        )
                    } else {
                        source
                    },
                })
                .and_then(|()| t.write_to(&path));
            let origin = match written {
                Ok(()) => Origin::Generated { written: path },
                Err(e) => Origin::Unwritten {
                    path,
                    error: e.to_string(),
                },
            };
            Ok((t, origin))
        }
        Err(e) => Err(e),
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)] // Tests may unwrap: a panic is a failure.
mod tests {
    use super::*;

    fn params(ns: u32, ki: f32) -> Params {
        Params::new(ns, ki).unwrap()
    }

    #[test]
    fn file_names_follow_the_convention() {
        assert_eq!(
            Template::file_name(params(8, 1.1)),
            "lmm-template-ns8-ki1.1.bin"
        );
        assert_eq!(
            Template::file_name(params(16, 2.0)),
            "lmm-template-ns16-ki2.0.bin"
        );
    }

    #[test]
    fn file_round_trip_leaves_no_temporary_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = params(4, 2.0);
        let t = Template::generate(p);
        let path = dir.path().join(Template::file_name(p));
        t.write_to(&path).unwrap();
        assert_eq!(Template::read_from(&path, p).unwrap(), t);
        assert_eq!(fs::read(&path).unwrap(), t.to_bytes());
        let names: Vec<_> = fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, [std::ffi::OsString::from(Template::file_name(p))]);
    }

    #[test]
    fn load_or_generate_writes_a_missing_file_then_loads_it() {
        let dir = tempfile::tempdir().unwrap();
        let sub = dir.path().join("nested").join("templates");
        let p = params(2, 3.0);
        let (t, origin) = load_or_generate(&sub, p).unwrap();
        let path = sub.join(Template::file_name(p));
        assert_eq!(
            origin,
            Origin::Generated {
                written: path.clone()
            }
        );
        assert_eq!(t, Template::generate(p));
        let (again, origin) = load_or_generate(&sub, p).unwrap();
        assert_eq!(origin, Origin::Loaded { path });
        assert_eq!(again, t);
    }

    #[test]
    fn load_or_generate_refuses_a_corrupt_file_and_leaves_it() {
        let dir = tempfile::tempdir().unwrap();
        let p = params(2, 1.2);
        let path = dir.path().join(Template::file_name(p));
        let mut bytes = Template::generate(p).to_bytes();
        let mid = bytes.len() / 2;
        bytes[mid] ^= 0xff;
        fs::write(&path, &bytes).unwrap();
        let err = load_or_generate(dir.path(), p).unwrap_err();
        assert!(
            matches!(&err, TemplateError::Format { kind: FormatError::ChecksumMismatch { .. }, path: q } if *q == path),
            "{err}"
        );
        assert!(err.to_string().contains(&Template::file_name(p)), "{err}");
        assert_eq!(fs::read(&path).unwrap(), bytes);
    }

    /// Every corruption read from disk gives its own variant, and the
    /// message names the file.
    #[test]
    fn read_from_errors_name_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = params(2, 1.2);
        let good = Template::generate(p).to_bytes();
        let path = dir.path().join("t.bin");
        type Case = (&'static str, Vec<u8>, Params, fn(&FormatError) -> bool);
        let cases: Vec<Case> = vec![
            ("truncated", good[..good.len() / 3].to_vec(), p, |k| {
                matches!(k, FormatError::Truncated { .. })
            }),
            ("magic", [b"XX".as_slice(), &good[2..]].concat(), p, |k| {
                matches!(k, FormatError::BadMagic { .. })
            }),
            (
                "version",
                [&good[..8], &7u32.to_le_bytes(), &good[12..]].concat(),
                p,
                |k| matches!(k, FormatError::UnsupportedVersion { found: 7 }),
            ),
            ("ns", good.clone(), params(3, 1.2), |k| {
                matches!(k, FormatError::ParamsMismatch { found_ns: 2, .. })
            }),
            (
                "ki",
                good.clone(),
                params(2, 2.0),
                |k| matches!(k, FormatError::ParamsMismatch { found_ki, .. } if *found_ki == 1.2),
            ),
            (
                "checksum",
                {
                    let mut b = good.clone();
                    let last = b.len() - 5;
                    b[last] ^= 1;
                    b
                },
                p,
                |k| matches!(k, FormatError::ChecksumMismatch { .. }),
            ),
            (
                "offset count",
                [&good[..24], &u32::MAX.to_le_bytes(), &good[28..]].concat(),
                p,
                |k| matches!(k, FormatError::Inconsistent(m) if m.contains("offsets declared")),
            ),
            (
                "trailing",
                [good.as_slice(), &[0u8; 5]].concat(),
                p,
                |k| matches!(k, FormatError::Inconsistent(m) if m.starts_with("5 bytes after")),
            ),
        ];
        for (what, bytes, expected, is_kind) in cases {
            fs::write(&path, &bytes).unwrap();
            let err = Template::read_from(&path, expected).unwrap_err();
            match &err {
                TemplateError::Format { path: q, kind } => {
                    assert_eq!(q, &path);
                    assert!(is_kind(kind), "{what}: {err}");
                }
                _ => panic!("{what}: {err}"),
            }
            assert!(err.to_string().contains("t.bin"), "{what}: {err}");
        }
        let missing = Template::read_from(&dir.path().join("none.bin"), p).unwrap_err();
        assert!(matches!(missing, TemplateError::Io { .. }));
        assert!(missing.to_string().contains("none.bin"));
    }

    /// A directory that cannot be made, or a file that cannot be written:
    /// the template is still generated and returned, with the reason
    /// naming the directory or the temporary file that failed.
    #[test]
    fn an_unwritable_directory_still_gives_the_template() {
        let dir = tempfile::tempdir().unwrap();
        let p = params(2, 2.0);
        let blocker = dir.path().join("not-a-dir");
        fs::write(&blocker, b"").unwrap();
        let (t, origin) = load_or_generate(&blocker.join("templates"), p).unwrap();
        assert_eq!(t, Template::generate(p));
        match origin {
            Origin::Unwritten { path, error } => {
                assert_eq!(path, blocker.join("templates").join(Template::file_name(p)));
                assert!(error.starts_with("template directory "), "{error}");
                assert!(error.contains("not-a-dir"), "{error}");
            }
            o => panic!("{o:?}"),
        }
        let err = t.write_to(&blocker.join("t.bin")).unwrap_err();
        assert!(
            matches!(&err, TemplateError::Write { tmp, .. } if tmp.to_string_lossy().contains(".t.bin.tmp")),
            "{err}"
        );
    }

    /// An endless file under the template's name is refused from its
    /// header; reading it whole had run out of memory.
    #[cfg(unix)]
    #[test]
    fn an_endless_file_is_refused_without_reading_it_whole() {
        let zero = Path::new("/dev/zero");
        if !zero.exists() {
            return;
        }
        let dir = tempfile::tempdir().unwrap();
        let p = params(16, 2.0);
        let path = dir.path().join(Template::file_name(p));
        std::os::unix::fs::symlink(zero, &path).unwrap();
        let err = load_or_generate(dir.path(), p).unwrap_err();
        assert!(
            matches!(
                &err,
                TemplateError::Format {
                    kind: FormatError::BadMagic { .. },
                    ..
                }
            ),
            "{err}"
        );
    }
}
