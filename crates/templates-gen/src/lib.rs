//! Interpolation-sphere templates for the Light Meshes Method (method.md,
//! sections 3 and 4).
//!
//! A light-mesh cell with lower corner `LM0` and edge `h` is split into a
//! subgrid of `ns³` points `LM0 + (a, b, c) * h / ns`, `a, b, c` in `0..ns`.
//! A shaded point P is snapped to its nearest subgrid point ([`Template::snap`]);
//! the [`Template`] then lists, for that subgrid point, the integer offsets
//! of the light points strictly inside the sphere of radius `kI * h`, with
//! the boundary points (a neighbour along some axis is outside the set)
//! first, so the renderer can test them first and skip the interior.
//!
//! Templates are written once per (ns, kI) to a versioned, checksummed
//! binary file ([`Template::to_bytes`], [`Template::write_to`]) and loaded
//! with full validation ([`Template::from_bytes`], [`Template::read_from`],
//! [`load_or_generate`]). The byte layout is in `docs/templates.md`.
//!
//! Architecture invariant: depends on nothing renderer-side; the same
//! parameters give a byte-identical file, because membership is decided in
//! exact integer arithmetic (see [`Params`]).

mod files;
mod format;
mod params;
mod template;

pub use files::{load_or_generate, Origin, TemplateError};
pub use format::{FormatError, FORMAT_VERSION, MAGIC};
pub use params::{ParamError, Params, KI_MAX, MAX_CANDIDATES, NS_RANGE};
pub use template::{Snap, SubgridSet, Template};

/// The ns values the docs and benchmarks use; `cargo xtask gen-templates`
/// writes these by default.
pub const DEFAULT_NS: [u32; 5] = [1, 2, 4, 8, 16];

/// The kI values the docs and benchmarks use (the paper's 1.1, 1.2, 2, 3).
pub const DEFAULT_KI: [f32; 4] = [1.1, 1.2, 2.0, 3.0];

/// Default template directory, relative to the workspace root (for the
/// xtask) or the working directory (for the renderer's `--templates-dir`).
pub const DEFAULT_TEMPLATES_DIR: &str = "templates";
