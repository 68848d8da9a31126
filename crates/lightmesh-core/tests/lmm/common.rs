//! Scene building blocks and helpers shared by the LMM tests.

use accel_grid::{Accelerator, BruteForce};
use geometry::{check_closed, Aabb, Triangles, Vec3};
use lightmesh_core::{
    Counters, HardShadows, LmmParams, LmmVisibility, LocalClass, LocalVisibility, ObjectSpan,
    ShadePoint, Visibility,
};

/// A triangle soup in objects, each closed or open.
#[derive(Default)]
pub struct Scene {
    pub tris: Vec<[Vec3; 3]>,
    pub objects: Vec<ObjectSpan>,
}

impl Scene {
    pub fn closed(self, tris: Vec<[Vec3; 3]>) -> Self {
        assert!(check_closed(&tris).is_closed(), "test object is not closed");
        self.object(tris, true)
    }

    pub fn open(self, tris: Vec<[Vec3; 3]>) -> Self {
        self.object(tris, false)
    }

    fn object(mut self, tris: Vec<[Vec3; 3]>, closed: bool) -> Self {
        let start = self.tris.len() as u32;
        self.tris.extend(tris);
        let triangles = start..self.tris.len() as u32;
        self.objects.push(ObjectSpan { triangles, closed });
        self
    }

    pub fn accel(&self) -> BruteForce {
        BruteForce::new(Triangles::new(self.tris.clone()))
    }

    pub fn bounds(&self) -> Aabb {
        Aabb::from_points(self.tris.iter().flatten().copied())
    }
}

/// Two triangles a-b-c, a-c-d.
pub fn quad(a: Vec3, b: Vec3, c: Vec3, d: Vec3) -> Vec<[Vec3; 3]> {
    vec![[a, b, c], [a, c, d]]
}

/// A closed box with outward-facing triangles, its corners mapped by
/// `place` (identity for an axis-aligned box; a rotation keeps it convex).
pub fn cuboid_with(min: Vec3, max: Vec3, place: impl Fn(Vec3) -> Vec3) -> Vec<[Vec3; 3]> {
    let corner = |i: u32| {
        Vec3::new(
            if i & 1 == 0 { min.x } else { max.x },
            if i & 2 == 0 { min.y } else { max.y },
            if i & 4 == 0 { min.z } else { max.z },
        )
    };
    // Each face as a corner cycle; orientation fixed up below.
    let faces = [
        [0, 2, 6, 4],
        [1, 5, 7, 3],
        [0, 4, 5, 1],
        [2, 3, 7, 6],
        [0, 1, 3, 2],
        [4, 6, 7, 5],
    ];
    let centre = 0.5 * (min + max);
    let mut out = Vec::new();
    for f in faces {
        let [a, b, c, d] = f.map(corner);
        let n = (b - a).cross(c - a);
        let q = if n.dot(a - centre) > 0.0 {
            [a, b, c, d]
        } else {
            [a, d, c, b]
        };
        out.extend(quad(q[0], q[1], q[2], q[3]));
    }
    out.into_iter().map(|t| t.map(&place)).collect()
}

pub fn cuboid(min: Vec3, max: Vec3) -> Vec<[Vec3; 3]> {
    cuboid_with(min, max, |v| v)
}

/// Parameters of the plain method (no templates): the tests written for it
/// check the method itself; `templates.rs` checks the accelerations.
pub fn params(cc: u32, ki: f32, mode: LocalVisibility) -> LmmParams {
    LmmParams {
        templates: false,
        ..LmmParams::new(cc, ki, mode).expect("valid parameters")
    }
}

/// Parameters with templates at `ns`, boundary-first off.
pub fn params_t(cc: u32, ki: f32, mode: LocalVisibility, ns: u32) -> LmmParams {
    LmmParams {
        ns,
        boundary_first: false,
        ..LmmParams::new(cc, ki, mode).expect("valid parameters")
    }
}

pub fn lmm<'a>(
    accel: &'a BruteForce,
    scene: &Scene,
    lights: &[Vec3],
    bounds: Aabb,
    p: LmmParams,
) -> LmmVisibility<'a> {
    let template = p.generate_template().expect("valid template parameters");
    LmmVisibility::new(accel, lights.to_vec(), bounds, p, &scene.objects, template)
        .expect("valid light mesh")
}

pub fn sp(p: Vec3, n: Vec3) -> ShadePoint {
    ShadePoint { p, n, prim: 0 }
}

/// Visibility of every light at `s`.
pub fn all(vis: &dyn Visibility, s: &ShadePoint, n_lights: usize, c: &mut Counters) -> Vec<f32> {
    let mut out = vec![f32::NAN; n_lights];
    vis.visibility_all(s, &mut out, c);
    out
}

/// Exact (RT) visibility of `light` at `s`.
pub fn rt(accel: &BruteForce, s: &ShadePoint, light: Vec3) -> f32 {
    HardShadows::new(accel, vec![light]).visibility(s, 0, &mut Counters::default())
}

pub const UP: Vec3 = Vec3::Y;

/// The fraction of the front half-ball of radius `r` over the ground
/// point `p` that is locally visible from it and sees `light`: the
/// reference `ct` and `ot` must match (20,000 samples, seed `k`).
pub fn local_reference(accel: &dyn Accelerator, p: Vec3, r: f32, light: Vec3, k: usize) -> f32 {
    lightmesh_core::reference::reference_half_ball_visibility(
        accel,
        &sp(p, UP),
        r,
        light,
        true,
        20_000,
        k as u64,
    )
}

/// The class of every light point, in the lattice's x-fastest order.
pub fn classes(vis: &LmmVisibility<'_>) -> Vec<LocalClass> {
    let [nx, ny, nz] = vis.lattice().dims();
    let mut out = Vec::new();
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                out.push(vis.mesh().point_state([i, j, k]).class);
            }
        }
    }
    out
}

/// How many positions of `a` and `b` hold different values.
pub fn count_differing<T: PartialEq>(a: &[T], b: &[T]) -> usize {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).filter(|(x, y)| x != y).count()
}

/// Shades `points` for `n_lights` lights with `make(true)` (classes from
/// seen lights) and `make(false)` (parity segments only) and asserts that
/// both give the same class at every light point and the same values at
/// every shaded point, and that every class the second run decided by a
/// segment the first decided by a segment or a light. Returns the first
/// run's visibility and counters.
pub fn assert_class_routes_agree<'a>(
    make: impl Fn(bool) -> LmmVisibility<'a>,
    points: &[ShadePoint],
    n_lights: usize,
    what: &str,
) -> (LmmVisibility<'a>, Counters) {
    let run = |lit| {
        let vis = make(lit);
        let mut c = Counters::default();
        let values: Vec<Vec<f32>> = points
            .iter()
            .map(|p| all(&vis, p, n_lights, &mut c))
            .collect();
        (values, vis, c)
    };
    let (lit_values, lit_vis, lit) = run(true);
    let (values, parity_vis, parity) = run(false);
    let differ = count_differing(&classes(&lit_vis), &classes(&parity_vis));
    assert_eq!(differ, 0, "{what}: classes differ at {differ} light points");
    let off = count_differing(&lit_values, &values);
    assert_eq!(off, 0, "{what}: {off} shaded points differ");
    assert_eq!(
        lit.lit_classes + lit.parity_segments,
        parity.parity_segments,
        "{what}: {lit:?}"
    );
    (lit_vis, lit)
}
