//! Ray casting accelerators for lightmesh, behind one trait.
//!
//! Main types: the [`Accelerator`] trait (nearest hit, any-hit occlusion on a
//! segment, and the surface crossings of a segment for LMM's parity test),
//! [`BruteForce`] (the reference every other implementation is tested
//! against), [`UniformGrid`], the paper's two-level [`NestedGrid`] and a
//! 4-wide [`Bvh`], and [`build_accelerator`], the single place where an
//! [`AccelKind`] chosen at run time becomes an implementation.
//!
//! The grids cost roughly in proportion to the length of the segment they
//! walk (3D-DDA with early exit), which is what the Light Meshes Method needs
//! for its many short local-visibility rays. They store their cells in flat
//! CSR arrays, put a triangle in every cell it overlaps (exact triangle-box
//! test against cells grown by a small epsilon, so rounding never drops
//! one), and give brute force's answers exactly; `validate()` checks a built
//! grid's invariants and reports a [`GridDefect`].
//!
//! Shadow rays end at a few fixed points. [`Accelerator::set_targets`]
//! takes those points (the renderer gives it the lights) and
//! [`Accelerator::occluded_towards`] answers a segment that ends at one of
//! them: the nested grid keeps, per target, which first-level cells see it
//! through empty cells only, and ends such a walk there (the `reach`
//! module). Same answers as `occluded`, in fewer steps.
//!
//! Camera rays are answered apart: [`TileBins`] bins the triangles by the
//! image tiles whose view frusta they may enter, nearest first, and a
//! camera ray tests only its tile's bin, stopping at the first triangle
//! that starts beyond its best hit. Its answers are `intersect`'s exactly.
//! [`WithLightBins`] does the same from each target point for the
//! segments of `occluded_towards`, on the tiles of six cube faces, in front
//! of any accelerator ([`LightBins`]).
//!
//! Exactness holds for ray origins within about a hundred scene sizes of
//! the scene: farther away, the rounding of the triangle test itself exceeds
//! the cell epsilon.
//!
//! Architecture invariant: this crate knows triangles, rays and the pinhole
//! camera's rays only; it knows nothing of lights, materials, light meshes
//! or file formats.

mod brute;
mod bvh;
mod cells;
mod lattice;
mod light_bins;
mod nested;
mod query;
mod reach;
mod registry;
mod sat;
#[cfg(test)]
mod testutil;
mod tile_bins;
mod uniform;

pub use brute::BruteForce;
pub use bvh::Bvh;
pub use cells::{CellRef, GridDefect};
pub use light_bins::{Binning, LightBins, WithLightBins, WorkProgress};
pub use nested::{NestedGrid, DEFAULT_MAX_PRIMS_PER_CELL, PAPER_MAX_PRIMS_PER_CELL};
pub use registry::{build_accelerator, AccelConfig, AccelError, AccelKind};
pub use tile_bins::{TileBins, TileGrid};
pub use uniform::UniformGrid;

pub use geometry::{Crossing, Side};

use geometry::{Cutouts, PackedTriangle, Ray, TriHit, Triangles, Vec3, WatertightRay};

/// The nearest hit found on a ray.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    pub t: f32,
    /// Index of the triangle in the accelerator's [`Triangles`].
    pub prim: u32,
    /// Barycentric weight of the triangle's vertex 1.
    pub u: f32,
    /// Barycentric weight of the triangle's vertex 2.
    pub v: f32,
}

impl Hit {
    /// Keeps in `best` the nearer of it and the hit `h` on triangle `prim`:
    /// the smaller t, and between equal t the smaller id, as brute force
    /// (which tests in id order) decides.
    #[inline(always)]
    pub(crate) fn keep_nearest(best: &mut Option<Hit>, h: geometry::TriHit, prim: u32) {
        let nearer = match *best {
            None => true,
            Some(b) => h.t < b.t || (h.t == b.t && prim < b.prim),
        };
        if nearer {
            *best = Some(Hit {
                t: h.t,
                prim,
                u: h.u,
                v: h.v,
            });
        }
    }
}

/// The hole test of a query, as a type: [`Solid`] for triangles without
/// holes, so that their loops are compiled as if holes did not exist (a
/// test of an `Option` in the grids' loops, never taken, cost 2 to 4 % of
/// a render), and `&Cutouts` for the others. [`with_holes!`] picks one.
pub(crate) trait Holes: Copy {
    fn keeps(self, prim: u32, h: &TriHit) -> bool;
    fn blocks(self, w: &WatertightRay, tri: &PackedTriangle, prim: u32, t0: f32, t1: f32) -> bool;
}

/// No triangle has a hole.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Solid;

impl Holes for Solid {
    #[inline(always)]
    fn keeps(self, _: u32, _: &TriHit) -> bool {
        true
    }

    #[inline(always)]
    fn blocks(self, w: &WatertightRay, tri: &PackedTriangle, _: u32, t0: f32, t1: f32) -> bool {
        w.hits_packed(tri, t0, t1)
    }
}

impl Holes for &Cutouts {
    #[inline(always)]
    fn keeps(self, prim: u32, h: &TriHit) -> bool {
        Cutouts::keeps(self, prim, h.u, h.v)
    }

    /// A masked triangle takes the full test at once, for the
    /// barycentrics its mask needs, where `WatertightRay::blocks` takes
    /// the quick one first and the full one after a hit: 3 % fewer RT
    /// instructions on `scenes/foliage.toml`. (Asked before each test in
    /// LMM's short rays, which pass an `Option`, the same order cost 4 %.)
    #[inline(always)]
    fn blocks(self, w: &WatertightRay, tri: &PackedTriangle, prim: u32, t0: f32, t1: f32) -> bool {
        if !self.is_masked(prim) {
            return w.hits_packed(tri, t0, t1);
        }
        w.intersect_packed(tri, t0, t1)
            .is_some_and(|h| Cutouts::keeps(self, prim, h.u, h.v))
    }
}

/// `$body` with `$h` bound to the hole test of `$cut` (an
/// `Option<&Cutouts>`): the body is compiled once for each.
macro_rules! with_holes {
    ($cut:expr, |$h:ident| $body:expr) => {
        match $cut {
            None => {
                let $h = $crate::Solid;
                $body
            }
            Some(c) => {
                let $h = c;
                $body
            }
        }
    };
}
pub(crate) use with_holes;

/// Build-time figures reported in the render summary.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct AccelStats {
    pub kind: &'static str,
    pub triangles: usize,
    /// First-level cells (per axis).
    pub resolution: [u32; 3],
    /// Cells of all levels.
    pub cells: usize,
    /// Cells that were subdivided into a subgrid (nested grid only).
    pub subgrids: usize,
    /// Nodes of a hierarchy (BVH only; each has up to four children).
    pub nodes: usize,
    /// Primitive references stored in cells, over all levels.
    pub references: usize,
    /// Targets of `set_targets` with a table of the cells that see them
    /// through empty space (nested grid only).
    pub target_tables: usize,
    /// Triangle references in the lights' cube-face bins
    /// ([`WithLightBins`] only).
    pub light_bin_references: usize,
    pub memory_bytes: usize,
}

/// A ray caster over a fixed set of triangles.
///
/// Every query takes an open t-range `(t_min, t_max)` in units of the ray's
/// direction; a segment a -> b is `Ray::segment(a, b)` with `(0, 1)`.
/// Implementations must agree with [`BruteForce`]: same hit or miss, same
/// primitive (ties between equal t broken towards the smaller id), same t.
/// A hit in a hole of the triangles' [`Cutouts`] is no hit, for
/// `intersect` and `occluded` alike; `crossings` reports every crossing of
/// the surface as modelled, holes or not (it serves inside tests, which
/// treat masked objects as open).
pub trait Accelerator: Send + Sync + std::fmt::Debug {
    fn triangles(&self) -> &Triangles;

    /// The nearest hit with `t_min < t < t_max`.
    fn intersect(&self, ray: &Ray, t_min: f32, t_max: f32) -> Option<Hit>;

    /// Whether any triangle is hit with `t_min < t < t_max` (shadow rays).
    fn occluded(&self, ray: &Ray, t_min: f32, t_max: f32) -> bool {
        self.intersect(ray, t_min, t_max).is_some()
    }

    /// Points that many occlusion segments will end at (point lights),
    /// given once after the build so that an implementation can prepare
    /// for them; replaces the points given before. The nested grid records
    /// which of its cells see each point through empty cells only.
    fn set_targets(&mut self, _targets: &[Vec3]) {}

    /// [`Accelerator::occluded`] for a segment towards target `target`
    /// (an index into the points of the last `set_targets`): `ray` is
    /// `Ray::segment(origin, target point)` and `t_max <= 1`. The answer is
    /// always `occluded`'s; a query that does not keep to this contract is
    /// answered by `occluded` itself.
    fn occluded_towards(&self, ray: &Ray, t_min: f32, t_max: f32, _target: usize) -> bool {
        self.occluded(ray, t_min, t_max)
    }

    /// Calls `visit(prim, crossing)` once for every triangle the ray
    /// crosses with `t_min < t < t_max`, in no particular order, with the
    /// side it crosses from (the watertight test's own). Used for inside
    /// tests (signed crossings sum to a winding number) and for finding
    /// which objects a segment crosses.
    fn crossings(&self, ray: &Ray, t_min: f32, t_max: f32, visit: &mut dyn FnMut(u32, Crossing));

    /// The number of crossings with `t_min < t < t_max`.
    fn count_crossings(&self, ray: &Ray, t_min: f32, t_max: f32) -> u32 {
        let mut n = 0;
        self.crossings(ray, t_min, t_max, &mut |_, _| n += 1);
        n
    }

    fn stats(&self) -> AccelStats;
}
