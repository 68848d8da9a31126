use geometry::{PackedTriangle, Ray, Triangles, WatertightRay};

use crate::{with_holes, AccelStats, Accelerator, Crossing, Hit, Holes};

/// Tests every triangle: the slow, obviously right reference.
#[derive(Debug)]
pub struct BruteForce {
    tris: Triangles,
}

impl BruteForce {
    pub fn new(tris: Triangles) -> Self {
        BruteForce { tris }
    }
}

impl BruteForce {
    /// [`Accelerator::intersect`] with the hole test `holes`.
    fn nearest<H: Holes>(&self, ray: &Ray, t_min: f32, t_max: f32, holes: H) -> Option<Hit> {
        let w = WatertightRay::new(ray);
        let mut best: Option<Hit> = None;
        let mut t_best = t_max;
        for (i, tri) in self.tris.as_slice().iter().enumerate() {
            let hit = w.intersect(tri, t_min, t_best);
            if let Some(h) = hit.filter(|h| holes.keeps(i as u32, h)) {
                t_best = h.t;
                best = Some(Hit {
                    t: h.t,
                    prim: i as u32,
                    u: h.u,
                    v: h.v,
                });
            }
        }
        best
    }
}

impl Accelerator for BruteForce {
    fn triangles(&self) -> &Triangles {
        &self.tris
    }

    fn intersect(&self, ray: &Ray, t_min: f32, t_max: f32) -> Option<Hit> {
        with_holes!(self.tris.cutouts(), |holes| self
            .nearest(ray, t_min, t_max, holes))
    }

    fn occluded(&self, ray: &Ray, t_min: f32, t_max: f32) -> bool {
        let w = WatertightRay::new(ray);
        with_holes!(self.tris.cutouts(), |holes| {
            self.tris
                .as_slice()
                .iter()
                .enumerate()
                .any(|(i, tri)| holes.blocks(&w, &PackedTriangle::new(tri), i as u32, t_min, t_max))
        })
    }

    fn crossings(&self, ray: &Ray, t_min: f32, t_max: f32, visit: &mut dyn FnMut(u32, Crossing)) {
        let w = WatertightRay::new(ray);
        for (i, tri) in self.tris.as_slice().iter().enumerate() {
            if let Some(c) = w.crossing(tri, t_min, t_max) {
                visit(i as u32, c);
            }
        }
    }

    fn stats(&self) -> AccelStats {
        AccelStats {
            kind: "brute",
            triangles: self.tris.len(),
            memory_bytes: self.tris.len() * std::mem::size_of::<[geometry::Vec3; 3]>(),
            ..AccelStats::default()
        }
    }
}
