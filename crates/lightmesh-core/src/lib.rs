//! Visibility of point lights from shaded points: hard shadows by shadow
//! rays (the paper's RT) and, in later modules, the Light Meshes Method.
//!
//! Main types: the [`Visibility`] trait that shading calls for the factor
//! V(L_i, P) of formulas (1) and (2), the [`ShadePoint`] it is asked about,
//! [`Counters`] (per-thread ray and event counts, summed at the end), and
//! [`HardShadows`], one shadow ray per light per point.
//!
//! Architecture invariant: this crate knows lights only as positions and
//! knows nothing of materials, colours, images or file formats.

mod hard;

pub use hard::{segment_blocked, HardShadows};

use geometry::Vec3;

/// A surface point being shaded.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShadePoint {
    /// The hit position on the surface.
    pub p: Vec3,
    /// Unit geometric normal, turned to face the side the eye ray came from.
    pub n: Vec3,
    /// The triangle hit.
    pub prim: u32,
}

/// Per-thread counters. Each worker owns one and they are summed at the end,
/// so counting costs no atomics in the hot loop.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counters {
    /// Long occlusion queries towards a light (from shaded or light points).
    pub shadow_rays: u64,
    /// Short occlusion queries inside an interpolation sphere (`ot`).
    pub short_rays: u64,
    /// Parity segments cast to decide a light point's inside bit (`ct`).
    pub parity_segments: u64,
    /// Shade points whose interpolation set was empty (exact ray instead).
    pub empty_set_fallbacks: u64,
    /// Light points whose parity crossed open geometry (exact test instead).
    pub open_fallbacks: u64,
    /// Sum of interpolation-set sizes, and how many sets were formed.
    pub set_size_sum: u64,
    pub sets: u64,
}

impl std::ops::AddAssign for Counters {
    fn add_assign(&mut self, o: Counters) {
        self.shadow_rays += o.shadow_rays;
        self.short_rays += o.short_rays;
        self.parity_segments += o.parity_segments;
        self.empty_set_fallbacks += o.empty_set_fallbacks;
        self.open_fallbacks += o.open_fallbacks;
        self.set_size_sum += o.set_size_sum;
        self.sets += o.sets;
    }
}

/// The light-visibility factor of formulas (1) and (2).
pub trait Visibility: Send + Sync + std::fmt::Debug {
    /// The fraction in `[0, 1]` of light `light` that reaches `sp`.
    /// The caller has already checked that the light is in front of the
    /// surface (n . l > 0).
    fn visibility(&self, sp: &ShadePoint, light: usize, counters: &mut Counters) -> f32;

    /// Short name for summaries ("rt", "lmm", ...).
    fn name(&self) -> &'static str;
}
