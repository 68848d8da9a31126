//! Placement helpers: points kept apart by a minimum distance, so that
//! solids whose bounding spheres fit in half that distance never touch.

use std::collections::HashMap;

use glam::{IVec3, Quat, Vec3};
use rand::Rng;
use rand_pcg::Pcg64;

/// Accepted points in a hash grid whose cell is the minimum distance, so a
/// proximity query looks at 27 cells only.
#[derive(Debug)]
pub struct SpacedPoints {
    min_dist: f32,
    cells: HashMap<IVec3, Vec<Vec3>>,
}

impl SpacedPoints {
    pub fn new(min_dist: f32) -> Self {
        SpacedPoints {
            min_dist,
            cells: HashMap::new(),
        }
    }

    fn cell(&self, p: Vec3) -> IVec3 {
        (p / self.min_dist).floor().as_ivec3()
    }

    /// Accepts `p` if no accepted point is closer than the minimum distance.
    pub fn try_insert(&mut self, p: Vec3) -> bool {
        let c = self.cell(p);
        let d2 = self.min_dist * self.min_dist;
        for dz in -1..=1 {
            for dy in -1..=1 {
                for dx in -1..=1 {
                    if let Some(pts) = self.cells.get(&(c + IVec3::new(dx, dy, dz))) {
                        if pts.iter().any(|q| q.distance_squared(p) < d2) {
                            return false;
                        }
                    }
                }
            }
        }
        self.cells.entry(c).or_default().push(p);
        true
    }
}

/// A uniformly random rotation (Shoemake's method).
pub fn random_rotation(rng: &mut Pcg64) -> Quat {
    let (u1, u2, u3): (f32, f32, f32) = (rng.gen(), rng.gen(), rng.gen());
    let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
    let tau = std::f32::consts::TAU;
    Quat::from_xyzw(
        a * (tau * u2).sin(),
        a * (tau * u2).cos(),
        b * (tau * u3).sin(),
        b * (tau * u3).cos(),
    )
    .normalize()
}

/// `n` roughly even directions on the unit sphere (Fibonacci lattice).
pub fn fibonacci_sphere(n: usize) -> impl Iterator<Item = Vec3> {
    let golden = std::f32::consts::PI * (3.0 - 5f32.sqrt());
    (0..n).map(move |i| {
        let y = 1.0 - 2.0 * (i as f32 + 0.5) / n as f32;
        let r = (1.0 - y * y).max(0.0).sqrt();
        let a = golden * i as f32;
        Vec3::new(r * a.cos(), y, r * a.sin())
    })
}

/// Ground footprints as discs; a new item is accepted where its disc meets
/// none of the others, so items placed this way never touch.
#[derive(Debug, Default)]
pub struct Footprints {
    discs: Vec<(glam::Vec2, f32)>,
}

impl Footprints {
    pub fn add(&mut self, c: glam::Vec2, r: f32) {
        self.discs.push((c, r));
    }

    pub fn is_free(&self, c: glam::Vec2, r: f32) -> bool {
        self.discs.iter().all(|&(q, s)| q.distance(c) >= r + s)
    }

    /// Draws discs inside `[lo, hi]` until `accept(centre)` holds and the
    /// disc is free, up to a fixed number of tries; records and returns it.
    pub fn place(
        &mut self,
        rng: &mut Pcg64,
        lo: glam::Vec2,
        hi: glam::Vec2,
        r: f32,
        accept: impl Fn(glam::Vec2) -> bool,
    ) -> Option<glam::Vec2> {
        for _ in 0..2000 {
            let c = glam::Vec2::new(
                rng.gen_range(lo.x + r..hi.x - r),
                rng.gen_range(lo.y + r..hi.y - r),
            );
            if accept(c) && self.is_free(c, r) {
                self.add(c, r);
                return Some(c);
            }
        }
        None
    }
}
