//! Exact triangle-box overlap by the separating axis theorem (Akenine-Moller,
//! "Fast 3D Triangle-Box Overlap Testing", JGT 2001): the 3 box normals, the
//! triangle normal and the 9 cross products of box and triangle edges.
//!
//! Evaluated in f64 so that the answer for a box inflated by the grid's
//! epsilon is never flipped by rounding of the f32 inputs.

use geometry::{Aabb, Vec3};
use glam::DVec3;

/// Whether triangle `tri` meets the closed box `b`. A degenerate triangle
/// (a segment or a point) is tested as that segment or point.
pub(crate) fn tri_overlaps_box(tri: &[Vec3; 3], b: &Aabb) -> bool {
    // A vertex in the box answers at once: of the garden's 829 k tests
    // (cells within a triangle's bounds, at build), 549 k have one, and
    // the axes below cost some 1,400 instructions a test there. It is the
    // axes' answer wherever their f64 box centre is exact; where that
    // rounds (box bounds some 2^29 apart in magnitude) it keeps a cell
    // the rounding would have dropped, which is the right answer.
    tri.iter().any(|&v| b.contains(v)) || separated_on_no_axis(tri, b)
}

/// The separating axis test proper.
fn separated_on_no_axis(tri: &[Vec3; 3], b: &Aabb) -> bool {
    let c = (b.min.as_dvec3() + b.max.as_dvec3()) * 0.5;
    let h = (b.max.as_dvec3() - b.min.as_dvec3()) * 0.5;
    let v = [
        tri[0].as_dvec3() - c,
        tri[1].as_dvec3() - c,
        tri[2].as_dvec3() - c,
    ];
    // Box normals: the triangle's bounding box against the box.
    let lo = v[0].min(v[1]).min(v[2]);
    let hi = v[0].max(v[1]).max(v[2]);
    if lo.cmpgt(h).any() || hi.cmplt(-h).any() {
        return false;
    }
    let e = [v[1] - v[0], v[2] - v[1], v[0] - v[2]];
    for edge in e {
        for axis in [DVec3::X, DVec3::Y, DVec3::Z] {
            if separates(axis.cross(edge), &v, h) {
                return false;
            }
        }
    }
    !separates(e[0].cross(e[1]), &v, h)
}

/// Whether `axis` separates the triangle `v` from the box of half size `h`
/// centred at the origin. A zero axis (parallel edges, degenerate triangle)
/// separates nothing.
#[inline]
fn separates(axis: DVec3, v: &[DVec3; 3], h: DVec3) -> bool {
    let p = [axis.dot(v[0]), axis.dot(v[1]), axis.dot(v[2])];
    let r = h.dot(axis.abs());
    let lo = p[0].min(p[1]).min(p[2]);
    let hi = p[0].max(p[1]).max(p[2]);
    lo > r || hi < -r
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn unit() -> Aabb {
        Aabb::new(Vec3::ZERO, Vec3::ONE)
    }

    #[test]
    fn inside_outside_and_touching() {
        let inside = [
            Vec3::splat(0.2),
            Vec3::new(0.8, 0.2, 0.5),
            Vec3::new(0.5, 0.8, 0.5),
        ];
        assert!(tri_overlaps_box(&inside, &unit()));
        let outside = inside.map(|p| p + Vec3::X * 2.0);
        assert!(!tri_overlaps_box(&outside, &unit()));
        // Touching the face x = 1 counts (closed box).
        let touching = [
            Vec3::new(1.0, 0.5, 0.5),
            Vec3::new(2.0, 0.0, 0.0),
            Vec3::new(2.0, 1.0, 1.0),
        ];
        assert!(tri_overlaps_box(&touching, &unit()));
    }

    #[test]
    fn bbox_overlap_without_triangle_overlap_is_rejected() {
        // Passes the corner (1, 1, z) diagonally: its bounding box overlaps
        // the box, the triangle does not (edge-cross-axis separation).
        let corner = [
            Vec3::new(0.9, 1.3, 0.5),
            Vec3::new(1.3, 0.9, 0.5),
            Vec3::new(2.0, 2.0, 0.5),
        ];
        assert!(!tri_overlaps_box(&corner, &unit()));
        // A large triangle in the plane x + y + z = 3.2, just past the corner
        // (1, 1, 1) (plane-normal separation).
        let plane = [
            Vec3::new(13.2, -5.0, -5.0),
            Vec3::new(-5.0, 13.2, -5.0),
            Vec3::new(-5.0, -5.0, 13.2),
        ];
        assert!(!tri_overlaps_box(&plane, &unit()));
        let through = plane.map(|p| p - Vec3::splat(0.1));
        assert!(tri_overlaps_box(&through, &unit()));
    }

    #[test]
    fn degenerate_triangles() {
        let point = [Vec3::splat(0.5); 3];
        assert!(tri_overlaps_box(&point, &unit()));
        let seg = [
            Vec3::new(-1.0, 0.5, 0.5),
            Vec3::new(2.0, 0.5, 0.5),
            Vec3::new(0.5, 0.5, 0.5),
        ];
        assert!(tri_overlaps_box(&seg, &unit()));
        // On the line x + y = 0.5, which passes the box's corner (0.2, 0.2).
        let seg_out = [
            Vec3::new(0.6, -0.1, 0.1),
            Vec3::new(-0.1, 0.6, 0.1),
            Vec3::new(0.25, 0.25, 0.1),
        ];
        assert!(!tri_overlaps_box(
            &seg_out,
            &Aabb::new(Vec3::ZERO, Vec3::splat(0.2))
        ));
    }

    fn v3() -> impl Strategy<Value = Vec3> {
        (-2.0f32..3.0, -2.0f32..3.0, -2.0f32..3.0).prop_map(|(x, y, z)| Vec3::new(x, y, z))
    }

    /// The vertex shortcut gives the axes' answer: every triangle with a
    /// vertex in the box (on its faces and corners included, at scales
    /// and offsets a grid meets, far from the origin too) is one no axis
    /// separates.
    #[test]
    fn a_vertex_in_the_box_is_what_the_axes_say() {
        use rand::{Rng, SeedableRng};
        let mut r = rand_pcg::Pcg64::seed_from_u64(3);
        let mut with_vertex = 0;
        for i in 0..20_000 {
            let (scale, offset) = [(1.0, 0.0), (1e-3, 40.0), (1e3, -7e4)][i % 3];
            let lo = Vec3::splat(offset);
            let b = Aabb::new(lo, lo + Vec3::splat(scale));
            let q = |r: &mut rand_pcg::Pcg64| {
                let snap = |x: f32| {
                    if i % 2 == 0 {
                        (x * 4.0).round() / 4.0
                    } else {
                        x
                    }
                };
                lo + scale
                    * Vec3::new(
                        r.gen_range(-0.5..1.5),
                        r.gen_range(-0.5..1.5),
                        r.gen_range(-0.5..1.5),
                    )
                    .map(snap)
            };
            let tri = [q(&mut r), q(&mut r), q(&mut r)];
            if tri.iter().any(|&v| b.contains(v)) {
                with_vertex += 1;
                assert!(separated_on_no_axis(&tri, &b), "case {i}: {tri:?} in {b:?}");
            }
            assert_eq!(
                tri_overlaps_box(&tri, &b),
                separated_on_no_axis(&tri, &b),
                "case {i}: {tri:?} and {b:?}"
            );
        }
        assert!(with_vertex > 5_000, "{with_vertex} with a vertex inside");
    }

    proptest! {
        /// Against sampling: a sample point of the triangle inside the box
        /// implies overlap; overlap implies a sample inside a slightly larger
        /// box (the sampling is fine enough for these sizes).
        #[test]
        fn agrees_with_dense_sampling(a in v3(), b in v3(), c in v3()) {
            let tri = [a, b, c];
            let n = 60;
            let mut inside = false;
            let mut near = false;
            let grown = unit().padded(0.2);
            for i in 0..=n {
                for j in 0..=(n - i) {
                    let (u, v) = (i as f32 / n as f32, j as f32 / n as f32);
                    let p = a + (b - a) * u + (c - a) * v;
                    inside |= unit().contains(p);
                    near |= grown.contains(p);
                }
            }
            let sat = tri_overlaps_box(&tri, &unit());
            if inside {
                prop_assert!(sat);
            }
            if sat {
                prop_assert!(near);
            }
        }
    }
}
