use accel_grid::Accelerator;
use geometry::{Ray, Triangles, Vec3};

use crate::{Counters, Emission, ShadePoint, Visibility};

/// Point lights as the accelerator's light tables know them: positions,
/// where each shines ([`Emission`]: a spot's cone, a range), and per light
/// its index among the accelerator's targets
/// (`Accelerator::set_targets`, which the renderer gives all of a scene's
/// lights). The soft lights of a scene with some hard lights are not its
/// targets in order; a shadow ray named after the wrong target is still
/// exact, but misses the tables.
#[derive(Clone, Debug, PartialEq)]
pub struct Lights {
    positions: Vec<Vec3>,
    targets: Vec<usize>,
    /// Where each light shines; empty when every light shines everywhere,
    /// so that the test for it is one length check per point.
    emission: Vec<Emission>,
}

impl Lights {
    /// Lights that are the accelerator's targets in this order.
    pub fn new(positions: Vec<Vec3>) -> Self {
        let targets = (0..positions.len()).collect();
        Lights {
            positions,
            targets,
            emission: Vec::new(),
        }
    }

    /// Light `j` shines as `emission[j]` says (a missing entry: everywhere).
    pub fn with_emission(mut self, emission: Vec<Emission>) -> Self {
        self.emission = if emission.iter().all(Emission::is_everywhere) {
            Vec::new()
        } else {
            emission
        };
        self
    }

    /// Light `j` is the accelerator's target `targets[j]`; a light without
    /// an entry is cast as a plain shadow ray.
    pub fn with_targets(mut self, targets: Vec<usize>) -> Self {
        self.targets = targets;
        self
    }

    pub fn positions(&self) -> &[Vec3] {
        &self.positions
    }

    pub fn len(&self) -> usize {
        self.positions.len()
    }

    /// Whether light `i` can light `sp`: it lies in front of the surface
    /// and `sp` is inside its cone and range. Every method gives a light
    /// that does not 0 without any work (its Q(i, P) is 0 too).
    #[inline]
    pub fn shines_on(&self, i: usize, sp: &ShadePoint) -> bool {
        self.shines_from(i, self.positions[i], sp)
    }

    /// Whether every light shines everywhere (no cone, no range).
    #[inline]
    pub fn shine_everywhere(&self) -> bool {
        self.emission.is_empty()
    }

    /// Whether light `i` may shine on some point within `radius` of `x`
    /// ([`Emission::may_reach_ball`]; `true` for a light that shines
    /// everywhere).
    #[inline]
    pub(crate) fn may_shine_near(&self, i: usize, x: Vec3, radius: f32) -> bool {
        self.emission
            .get(i)
            .is_none_or(|e| e.may_reach_ball(x - self.positions[i], radius))
    }

    /// [`Self::shines_on`] for light `i` at `position` (the caller's copy
    /// of `positions()[i]`, which loops over the lights already hold).
    #[inline]
    pub(crate) fn shines_from(&self, i: usize, position: Vec3, sp: &ShadePoint) -> bool {
        if self.emission.is_empty() {
            return sp.n.dot(position - sp.p) > 0.0;
        }
        self.shines_from_special(i, position, sp)
    }

    /// [`Self::shines_from`] for a scene with a spot, ranged or
    /// directional light, out of line: the common loop stays as small as
    /// it was before those lights existed (inlined, this cost LMM 1.5 %).
    #[inline(never)]
    fn shines_from_special(&self, i: usize, position: Vec3, sp: &ShadePoint) -> bool {
        match self.emission.get(i) {
            None => sp.n.dot(position - sp.p) > 0.0,
            Some(e) => match e.toward() {
                Some(toward) => sp.n.dot(toward) > 0.0,
                None => sp.n.dot(position - sp.p) > 0.0 && e.reaches(sp.p - position),
            },
        }
    }

    /// Light `i`'s unit vector towards it when it is directional.
    #[inline]
    pub fn toward(&self, i: usize) -> Option<Vec3> {
        self.emission.get(i).and_then(Emission::toward)
    }

    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    /// Whether the segment from `origin` (already off any surface) to
    /// light `i` is blocked, with the far-end rule of [`segment_blocked`]
    /// (for a directional light, the ray from `origin` towards it).
    /// The accelerator may answer faster through the light's tables; with
    /// another target, or none, it gives the plain query's answer.
    #[inline]
    pub(crate) fn blocked_from(&self, accel: &dyn Accelerator, origin: Vec3, i: usize) -> bool {
        // A directional light: a ray to infinity, which no light table
        // (made for a segment to a point) answers.
        if !self.emission.is_empty() {
            if let Some(toward) = self.toward(i) {
                return blocked_towards(accel, origin, toward);
            }
        }
        let target = self.targets.get(i).copied().unwrap_or(usize::MAX);
        let ray = Ray::segment(origin, self.positions[i]);
        accel.occluded_towards(&ray, 0.0, SEGMENT_END, target)
    }

    /// One shadow ray from `origin` to light `i`, counted: 1 if it is
    /// clear, 0 if blocked.
    #[inline]
    pub(crate) fn lit_from(
        &self,
        accel: &dyn Accelerator,
        origin: Vec3,
        i: usize,
        counters: &mut Counters,
    ) -> f32 {
        counters.shadow_rays += 1;
        if self.blocked_from(accel, origin, i) {
            0.0
        } else {
            1.0
        }
    }

    /// [`Self::lit_from`] the offset origin of shaded point `sp`.
    #[inline]
    pub(crate) fn lit(
        &self,
        accel: &dyn Accelerator,
        sp: &ShadePoint,
        i: usize,
        counters: &mut Counters,
    ) -> f32 {
        self.lit_from(accel, sp.ray_origin(accel.triangles()), i, counters)
    }
}

impl From<Vec<Vec3>> for Lights {
    fn from(positions: Vec<Vec3>) -> Self {
        Lights::new(positions)
    }
}

/// Hard shadows: one shadow ray from the point to each light (the RT of the
/// paper's formula (1)).
#[derive(Debug)]
pub struct HardShadows<'a> {
    accel: &'a dyn Accelerator,
    /// The accelerator's triangles, held so that a shaded point's origin
    /// costs no call through the accelerator.
    tris: &'a Triangles,
    lights: Lights,
}

impl<'a> HardShadows<'a> {
    pub fn new(accel: &'a dyn Accelerator, lights: impl Into<Lights>) -> Self {
        HardShadows {
            accel,
            tris: accel.triangles(),
            lights: lights.into(),
        }
    }

    /// Where the shadow rays of `sp` start ([`ShadePoint::ray_origin`]):
    /// computed once per point, for all its lights.
    #[inline]
    pub fn origin(&self, sp: &ShadePoint) -> Vec3 {
        sp.ray_origin(self.tris)
    }

    /// The visibility of light `light` from `origin`, a point's
    /// [`Self::origin`]: 1 or 0, by one shadow ray.
    #[inline]
    pub fn visibility_from(&self, origin: Vec3, light: usize, counters: &mut Counters) -> f32 {
        self.lights.lit_from(self.accel, origin, light, counters)
    }

    /// Whether light `i` can light `sp` ([`Lights::shines_on`]).
    #[inline]
    pub fn shines_on(&self, i: usize, sp: &ShadePoint) -> bool {
        self.lights.shines_on(i, sp)
    }
}

/// Whether the segment from shaded point `sp` (its normal facing the side
/// the segment leaves towards) to `target` is blocked. The origin is offset
/// off the surface ([`ShadePoint::ray_origin`]); the far end stops just
/// short of the target so that a light lying on a surface does not shadow
/// itself.
pub fn segment_blocked(accel: &dyn Accelerator, sp: &ShadePoint, target: Vec3) -> bool {
    blocked_from(accel, sp.ray_origin(accel.triangles()), target)
}

/// The far end of every occlusion segment, in units of the segment.
pub(crate) const SEGMENT_END: f32 = 1.0 - 1e-5;

/// Whether the ray from `origin` towards a directional light is blocked,
/// out of line and cold so that the point lights' shadow rays keep the
/// code they had before directional lights existed.
#[cold]
#[inline(never)]
fn blocked_towards(accel: &dyn Accelerator, origin: Vec3, toward: Vec3) -> bool {
    accel.occluded(&Ray::new(origin, toward), 0.0, f32::INFINITY)
}

/// Whether the segment from `origin` (already off any surface) to `target`
/// is blocked, with the same far-end rule as [`segment_blocked`].
#[inline]
pub(crate) fn blocked_from(accel: &dyn Accelerator, origin: Vec3, target: Vec3) -> bool {
    accel.occluded(&Ray::segment(origin, target), 0.0, SEGMENT_END)
}

impl Visibility for HardShadows<'_> {
    fn visibility(&self, sp: &ShadePoint, light: usize, counters: &mut Counters) -> f32 {
        self.visibility_from(self.origin(sp), light, counters)
    }

    /// One shadow ray per light in front of the surface; lights behind it
    /// get 0 without a ray.
    fn visibility_all(&self, sp: &ShadePoint, out: &mut [f32], counters: &mut Counters) {
        let mut origin = None;
        for (i, (v, &light)) in out.iter_mut().zip(self.lights.positions()).enumerate() {
            *v = if self.lights.shines_from(i, light, sp) {
                let origin = *origin.get_or_insert_with(|| self.origin(sp));
                self.visibility_from(origin, i, counters)
            } else {
                0.0
            };
        }
    }

    fn name(&self) -> &'static str {
        "rt"
    }
}
