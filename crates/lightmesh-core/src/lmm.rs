//! Visibility by the Light Meshes Method: formula (2) of `method.md` with the
//! three local visibility modes.

use std::cell::RefCell;

use accel_grid::Accelerator;
use geometry::{offset_ray_origin, Aabb, Ray, Vec3};

use crate::buckets::TriangleBuckets;
use crate::hard::{blocked_from, SEGMENT_END};
use crate::lattice::{Lattice, LatticeIndex};
use crate::mesh::{
    LightMesh, LightMeshStats, PointSlot, CLASS_KNOWN, INSIDE, OPEN_NEAR, SURFACE_NEAR, VIS_INIT,
};
use crate::{Counters, LmmError, LmmParams, LocalVisibility, ShadePoint, Visibility};

thread_local! {
    /// Candidate light points of the current shaded point: reused, so the
    /// hot loop does not allocate.
    static CANDIDATES: RefCell<Vec<LatticeIndex>> = const { RefCell::new(Vec::new()) };
}

/// The local visibility filter, with what it needs.
#[derive(Debug)]
enum Filter {
    None,
    Ot,
    Ct(Box<CtSupport>),
}

/// What `ct` needs besides the light mesh: which triangles are open, and
/// range grids to decide per light point whether parity can be trusted.
#[derive(Debug)]
struct CtSupport {
    open_prims: Vec<bool>,
    open: TriangleBuckets,
    closed: TriangleBuckets,
    /// A light point with an open triangle this close is `OPEN_NEAR`.
    open_radius: f32,
    /// A light point with a closed triangle this close is `SURFACE_NEAR`.
    surface_eps: f32,
}

/// V(L_i, P) by the Light Meshes Method.
///
/// Light points are computed lazily and shared by all threads; the result
/// for a shaded point never depends on which thread got to a light point
/// first (see `docs/lmm.md`).
#[derive(Debug)]
pub struct LmmVisibility<'a> {
    accel: &'a dyn Accelerator,
    lights: Vec<Vec3>,
    params: LmmParams,
    mesh: LightMesh,
    filter: Filter,
}

impl<'a> LmmVisibility<'a> {
    /// The light mesh over `bounds` (the scene box) for `lights`.
    /// `open_prims[t]` says triangle `t` of `accel` belongs to an object that
    /// is not closed; only `ct` uses it, but its length is checked always.
    pub fn new(
        accel: &'a dyn Accelerator,
        lights: Vec<Vec3>,
        bounds: Aabb,
        params: LmmParams,
        open_prims: Vec<bool>,
    ) -> Result<Self, LmmError> {
        params.validate()?;
        if let Some(i) = lights.iter().position(|l| !l.is_finite()) {
            return Err(LmmError::NonFiniteLight(i));
        }
        let tris = accel.triangles();
        if open_prims.len() != tris.len() {
            return Err(LmmError::OpenPrimsLength {
                got: open_prims.len(),
                expected: tris.len(),
            });
        }
        let lattice = Lattice::new(bounds, params.cc, params.ki)?;
        let _span = tracing::info_span!(
            "light_mesh",
            cc = params.cc,
            ki = params.ki,
            local_vis = params.local_vis.name(),
            dims = ?lattice.dims(),
            points = lattice.points_total()
        )
        .entered();
        let filter = match params.local_vis {
            LocalVisibility::None => Filter::None,
            LocalVisibility::Ot => Filter::Ot,
            LocalVisibility::Ct => Filter::Ct(Box::new(ct_support(
                tris.as_slice(),
                open_prims,
                &lattice,
                bounds,
            ))),
        };
        Ok(LmmVisibility {
            accel,
            mesh: LightMesh::new(lattice, lights.len()),
            lights,
            params,
            filter,
        })
    }

    pub fn params(&self) -> &LmmParams {
        &self.params
    }

    pub fn lattice(&self) -> &Lattice {
        self.mesh.lattice()
    }

    /// The light mesh with its point states (for inspection and tests).
    pub fn mesh(&self) -> &LightMesh {
        &self.mesh
    }

    /// Light mesh figures, exact once rendering has finished.
    pub fn stats(&self) -> LightMeshStats {
        let mut s = self.mesh.stats();
        if let Filter::Ct(ct) = &self.filter {
            s.ct_grid_bytes = (ct.open.memory_bytes() + ct.closed.memory_bytes()) as u64;
        }
        s
    }

    /// Formula (2) for lights `first .. first + out.len()`, written to
    /// `out`. Lights behind the surface get 0.
    fn interpolate(
        &self,
        sp: &ShadePoint,
        candidates: &mut Vec<LatticeIndex>,
        first: usize,
        out: &mut [f32],
        c: &mut Counters,
    ) {
        out.fill(0.0);
        let lattice = self.mesh.lattice();
        lattice.sphere_candidates(sp.p, candidates);
        let origin = offset_ray_origin(sp.p, sp.n);
        let mut m = 0u32;
        for &idx in candidates.iter() {
            let x = lattice.point(idx);
            if sp.n.dot(x - sp.p) < 0.0 {
                continue;
            }
            let slot = self.mesh.slot(idx);
            if !self.locally_visible(slot, x, origin, c) {
                continue;
            }
            let flags = self.ensure_visibility(slot, x, c);
            slot.accumulate(flags, first, out);
            m += 1;
        }
        c.sets += 1;
        c.set_size_sum += u64::from(m);
        let lights = &self.lights[first..first + out.len()];
        if m == 0 {
            c.empty_set_fallbacks += 1;
            for (v, &light) in out.iter_mut().zip(lights) {
                if sp.n.dot(light - sp.p) > 0.0 {
                    c.shadow_rays += 1;
                    *v = if blocked_from(self.accel, origin, light) {
                        0.0
                    } else {
                        1.0
                    };
                }
            }
            return;
        }
        let m = m as f32;
        for (v, &light) in out.iter_mut().zip(lights) {
            *v = if sp.n.dot(light - sp.p) > 0.0 {
                *v / m
            } else {
                0.0
            };
        }
    }

    /// The local visibility filter for candidate `x` of the shaded point
    /// whose offset origin is `origin`.
    #[inline]
    fn locally_visible(
        &self,
        slot: PointSlot<'_>,
        x: Vec3,
        origin: Vec3,
        c: &mut Counters,
    ) -> bool {
        match &self.filter {
            Filter::None => true,
            Filter::Ot => {
                c.short_rays += 1;
                !blocked_from(self.accel, origin, x)
            }
            Filter::Ct(ct) => {
                let flags = self.ensure_class(ct, slot, x, origin, c);
                if flags & (OPEN_NEAR | SURFACE_NEAR) == 0 {
                    return flags & INSIDE == 0;
                }
                if flags & OPEN_NEAR != 0 {
                    c.open_fallbacks += 1;
                } else {
                    c.surface_fallbacks += 1;
                }
                c.short_rays += 1;
                !blocked_from(self.accel, origin, x)
            }
        }
    }

    /// The light point's class bits, deciding them on first use.
    ///
    /// The decision must not depend on `origin` (which shaded point came
    /// first): the open-near and surface-near tests look at `x` only, and
    /// parity is used only when both fail, where it is the same for every
    /// shaded point (docs/lmm.md, "Determinism").
    fn ensure_class(
        &self,
        ct: &CtSupport,
        slot: PointSlot<'_>,
        x: Vec3,
        origin: Vec3,
        c: &mut Counters,
    ) -> u32 {
        let flags = slot.flags();
        if flags & CLASS_KNOWN != 0 {
            return flags;
        }
        let tris = self.accel.triangles().as_slice();
        let class = if ct.open.any_within(tris, x, ct.open_radius) {
            OPEN_NEAR
        } else if ct.closed.any_within(tris, x, ct.surface_eps) {
            SURFACE_NEAR
        } else {
            c.parity_segments += 1;
            let mut odd = false;
            let ray = Ray::segment(origin, x);
            self.accel.crossings(&ray, 0.0, 1.0, &mut |prim, _| {
                if !ct.open_prims[prim as usize] {
                    odd = !odd;
                }
            });
            if odd {
                INSIDE
            } else {
                0
            }
        };
        slot.publish_flags(CLASS_KNOWN | class)
    }

    /// The light point's flag word with its visibility bits, casting one
    /// shadow ray per light on first use.
    #[inline]
    fn ensure_visibility(&self, slot: PointSlot<'_>, x: Vec3, c: &mut Counters) -> u32 {
        let flags = slot.flags();
        if flags & VIS_INIT != 0 {
            return flags;
        }
        slot.publish_visibility(self.lights.len(), |i| {
            c.shadow_rays += 1;
            !self
                .accel
                .occluded(&Ray::segment(x, self.lights[i]), 0.0, SEGMENT_END)
        })
    }

    fn with_candidates(&self, f: impl FnOnce(&mut Vec<LatticeIndex>)) {
        CANDIDATES.with(|cell| match cell.try_borrow_mut() {
            Ok(mut buf) => f(&mut buf),
            // Only reachable by re-entry from inside an accelerator call;
            // correct, just not allocation-free.
            Err(_) => f(&mut Vec::new()),
        });
    }
}

fn ct_support(
    tris: &[[Vec3; 3]],
    open_prims: Vec<bool>,
    lattice: &Lattice,
    bounds: Aabb,
) -> CtSupport {
    let _span = tracing::info_span!("ct_range_grids", n_tris = tris.len()).entered();
    let open = TriangleBuckets::new(tris, |t| open_prims[t]);
    let closed = TriangleBuckets::new(tris, |t| !open_prims[t]);
    let (h, r) = (lattice.h(), lattice.r());
    // Triangles may reach far beyond the box the lattice covers, and the
    // rounding of a crossing grows with the triangle's size.
    let all = Aabb::from_points(tris.iter().flatten().copied()).union(bounds);
    let magnitude = if all.is_empty() {
        0.0
    } else {
        all.min.abs().max(all.max.abs()).max_element() + all.extent().max_element()
    };
    // The segment from the offset origin may be a hair longer than r: by
    // ulps far from 0, by up to sqrt(3) / 65536 near it (the absolute step
    // of `offset_ray_origin`).
    let open_radius = r * (1.0 + 1e-3) + 3e-5;
    // Far above the rounding of a crossing's t near the segment's end
    // (ulps of the coordinates and of triangle sizes up to the scene
    // extent), and above the 1e-5 end gap of `ot`'s short rays, so that
    // parity and `ot` agree on every point outside this margin.
    let surface_eps = 1e-3 * h + 1e-4 * r + 64.0 * f32::EPSILON * magnitude;
    CtSupport {
        open_prims,
        open,
        closed,
        open_radius,
        surface_eps,
    }
}

impl Visibility for LmmVisibility<'_> {
    fn visibility(&self, sp: &ShadePoint, light: usize, counters: &mut Counters) -> f32 {
        if light >= self.lights.len() {
            return 0.0;
        }
        let mut v = [0.0f32];
        self.with_candidates(|cands| self.interpolate(sp, cands, light, &mut v, counters));
        v[0]
    }

    /// All lights from one interpolation set; lights behind the surface
    /// get 0. `out` beyond the number of lights is left at 0.
    fn visibility_all(&self, sp: &ShadePoint, out: &mut [f32], counters: &mut Counters) {
        let n = out.len().min(self.lights.len());
        let (head, tail) = out.split_at_mut(n);
        tail.fill(0.0);
        self.with_candidates(|cands| self.interpolate(sp, cands, 0, head, counters));
    }

    fn name(&self) -> &'static str {
        "lmm"
    }
}
