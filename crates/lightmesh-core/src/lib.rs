//! Visibility of point lights from shaded points: hard shadows by shadow
//! rays (the paper's RT) and the Light Meshes Method (LMM).
//!
//! Main types: the [`Visibility`] trait that shading calls for the factor
//! V(L_i, P) of formulas (1) and (2), the [`ShadePoint`] it is asked about,
//! [`Counters`] (per-thread ray and event counts, summed at the end),
//! [`Lights`] (positions, where each light shines as an [`Emission`], and
//! each light's index among the accelerator's targets, through which
//! every method casts its shadow rays),
//! [`HardShadows`], one shadow ray per light per point, and
//! [`LmmVisibility`], formula (2) over a lazily computed [`LightMesh`] (dense
//! for small lattices, sparse bricks for large ones)
//! with the local visibility modes of [`LocalVisibility`] (`ct` told
//! which triangles form closed objects by [`ObjectSpan`]s) and the
//! template accelerations of `docs/templates.md` ([`templates`]), with the
//! sets as bit masks over the template's offset box and a per-thread memo
//! of each cell's light points (`cell_masks.rs`). [`LmmLimit`] (LMM's
//! continuous limit) and [`AreaLightMc`] (Monte Carlo spherical area
//! lights) render the references of the error measurements; the
//! [`mod@reference`] module holds the per-point half-ball estimate the
//! tests check them against.
//! `docs/lmm.md` describes the method as implemented.
//!
//! Architecture invariant: this crate knows lights only as positions, the
//! region each one shines on (so that no method works for a point no light
//! reaches) and which accelerator target each one is, and knows nothing of materials,
//! colours, images or scene files. The one file it touches is a template,
//! and only through [`templates`]: the caller chooses where templates are
//! read and written (`load_or_generate`), this crate never opens a path.

mod area;
mod buckets;
mod cell_masks;
mod emission;
mod hard;
mod lattice;
mod limit;
mod lmm;
mod mesh;
mod params;
pub mod reference;
mod shells;

pub use area::AreaLightMc;
pub use emission::{Emission, EmissionError, Spot};
pub use hard::{segment_blocked, HardShadows, Lights};
pub use lattice::{Lattice, LatticeIndex};
pub use limit::{LmmLimit, ReferenceError, MAX_SAMPLES};
pub use lmm::LmmVisibility;
pub use mesh::{Layout, LightMesh, LightMeshStats, LocalClass, PointState, DENSE_MAX_BYTES};
pub use params::{LmmError, LmmParams, LocalVisibility, DEFAULT_NS, MAX_KI};
pub use shells::ObjectSpan;
/// The template crate, re-exported so that renderers reach the template
/// types (and `load_or_generate`) through the crate that uses them.
pub use templates_gen as templates;

use geometry::{ray_offset, ray_offset_bound, Triangles, Vec3};

/// A surface point being shaded.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShadePoint {
    /// The hit position on the surface, computed from the hit's
    /// barycentric coordinates. (`ray.at(t)` errs in proportion to the ray's
    /// length and can land behind the surface, beyond what the origin
    /// offset corrects: shadow acne for RT, and for LMM's `ct` a shaded
    /// point inside an object, whose parity test then misclassifies light
    /// points depending on which thread got there first.)
    pub p: Vec3,
    /// Unit geometric normal, turned to face the side the eye ray came from.
    pub n: Vec3,
    /// The triangle hit, an index into the accelerator's triangles: the
    /// offset of the point's rays follows its vertices' coordinates
    /// ([`ShadePoint::ray_offset`]), and `ct` leaves it out of the step
    /// from P to its offset origin.
    pub prim: u32,
}

impl ShadePoint {
    /// How far this point's rays start off its surface
    /// ([`geometry::ray_offset`] with its triangle in `tris`; a `prim`
    /// outside `tris` counts as a triangle at the point itself).
    #[inline]
    pub fn ray_offset(&self, tris: &Triangles) -> f32 {
        match tris.as_slice().get(self.prim as usize) {
            Some(tri) => ray_offset(self.p, tri),
            None => ray_offset_bound(self.p.abs().max_element()),
        }
    }

    /// Where this point's rays start: off the surface along `n` by
    /// [`Self::ray_offset`].
    #[inline]
    pub fn ray_origin(&self, tris: &Triangles) -> Vec3 {
        self.p + self.n * self.ray_offset(tris)
    }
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
    /// `ct`: (shaded point, light point) pairs filtered by an exact short
    /// ray because an open triangle lies within r of the light point.
    pub open_fallbacks: u64,
    /// `ct`: pairs filtered by an exact short ray because a closed surface
    /// passes within a rounding margin of the light point.
    pub surface_fallbacks: u64,
    /// `ct`: parity segments taken from the light point to the viewpoint
    /// (included in `parity_segments`) because a closed surface passes
    /// within half the origin offset of the first shaded point's offset
    /// origin, so its own segment could not decide the class.
    pub ambiguous_parity: u64,
    /// `ct`: light points whose class was decided by a light they see
    /// (in that light's parity class) instead of a parity segment.
    pub lit_classes: u64,
    /// Sum of interpolation-set sizes after the local visibility filter,
    /// and how many sets were formed (one per shaded point, empty included).
    pub set_size_sum: u64,
    pub sets: u64,
    /// Boundary-first: local visibility tests not made because every
    /// boundary point of the set was visible (interior points accepted).
    pub bf_tests_saved: u64,
    /// Boundary-first: sets in which interior points were accepted
    /// untested.
    pub bf_shortcuts: u64,
    /// Sets counted from the cell masks (`LmmParams::cell_masks`) without
    /// reading a light point (included in `sets`).
    pub sets_from_masks: u64,
}

impl std::ops::AddAssign for Counters {
    fn add_assign(&mut self, o: Counters) {
        self.shadow_rays += o.shadow_rays;
        self.short_rays += o.short_rays;
        self.parity_segments += o.parity_segments;
        self.empty_set_fallbacks += o.empty_set_fallbacks;
        self.open_fallbacks += o.open_fallbacks;
        self.surface_fallbacks += o.surface_fallbacks;
        self.ambiguous_parity += o.ambiguous_parity;
        self.lit_classes += o.lit_classes;
        self.set_size_sum += o.set_size_sum;
        self.sets += o.sets;
        self.bf_tests_saved += o.bf_tests_saved;
        self.bf_shortcuts += o.bf_shortcuts;
        self.sets_from_masks += o.sets_from_masks;
    }
}

/// The light-visibility factor of formulas (1) and (2).
pub trait Visibility: Send + Sync + std::fmt::Debug {
    /// The fraction in `[0, 1]` of light `light` that reaches `sp`.
    /// The caller has already checked that the light shines on the point
    /// ([`Lights::shines_on`]: in front of the surface, inside its cone
    /// and range); what a method answers otherwise is unspecified.
    fn visibility(&self, sp: &ShadePoint, light: usize, counters: &mut Counters) -> f32;

    /// `out[i]` = the visibility of light `i` for every light at once
    /// (`out.len()` = the number of lights). Implementations that share
    /// work between lights (LMM forms one interpolation set per point)
    /// override it. Callers still cull lights that do not shine on the
    /// point ([`Lights::shines_on`]: behind the surface, outside a cone or
    /// range): implementations report 0 for them without doing any work.
    fn visibility_all(&self, sp: &ShadePoint, out: &mut [f32], counters: &mut Counters) {
        for (i, v) in out.iter_mut().enumerate() {
            *v = self.visibility(sp, i, counters);
        }
    }

    /// Short name for summaries ("rt", "lmm", ...).
    fn name(&self) -> &'static str;
}
