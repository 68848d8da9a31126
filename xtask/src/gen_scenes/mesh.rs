//! Closed triangle meshes built from primitives.
//!
//! Every constructor returns one closed, outward-oriented shell (a 2-manifold
//! whose edges are each shared by two triangles in opposite directions), so
//! LMM's crossing-parity inside test works on everything generated. Meshes
//! are indexed: a vertex shared by several triangles is stored once, which
//! keeps shared positions bit-identical after writing and reading the OBJ.

use std::f32::consts::TAU;
use std::ops::Range;

use glam::{Affine3A, Quat, Vec2, Vec3};

/// Indexed triangles made of one or more closed shells.
#[derive(Clone, Debug, Default)]
pub struct Mesh {
    pub verts: Vec<Vec3>,
    pub tris: Vec<[u32; 3]>,
    /// Triangle ranges of the closed shells, in order.
    pub shells: Vec<Range<u32>>,
}

impl Mesh {
    fn single_shell(verts: Vec<Vec3>, tris: Vec<[u32; 3]>) -> Mesh {
        let n = tris.len() as u32;
        Mesh {
            verts,
            tris,
            shells: std::iter::once(0..n).collect(),
        }
    }

    /// Adds `other`'s shells to this mesh.
    pub fn append(&mut self, other: Mesh) {
        let v0 = self.verts.len() as u32;
        let t0 = self.tris.len() as u32;
        self.verts.extend(other.verts);
        self.tris
            .extend(other.tris.iter().map(|t| [t[0] + v0, t[1] + v0, t[2] + v0]));
        self.shells
            .extend(other.shells.iter().map(|s| s.start + t0..s.end + t0));
    }

    /// The mesh moved by `m`. A mirroring transform would turn the shells
    /// inside out, so the winding is reversed to keep them outward.
    pub fn transformed(mut self, m: Affine3A) -> Mesh {
        for v in &mut self.verts {
            *v = m.transform_point3(*v);
        }
        if m.matrix3.determinant() < 0.0 {
            for t in &mut self.tris {
                t.swap(1, 2);
            }
        }
        self
    }

    pub fn translated(self, d: Vec3) -> Mesh {
        self.transformed(Affine3A::from_translation(d))
    }

    /// Rotated by `rot` about the origin, then moved by `d`.
    pub fn placed(self, rot: Quat, d: Vec3) -> Mesh {
        self.transformed(Affine3A::from_rotation_translation(rot, d))
    }

    pub fn triangle(&self, t: &[u32; 3]) -> [Vec3; 3] {
        [
            self.verts[t[0] as usize],
            self.verts[t[1] as usize],
            self.verts[t[2] as usize],
        ]
    }

    pub fn triangles(&self) -> Vec<[Vec3; 3]> {
        self.tris.iter().map(|t| self.triangle(t)).collect()
    }

    /// Axis-aligned bounds (min, max); an empty mesh gives (+inf, -inf).
    pub fn bounds(&self) -> (Vec3, Vec3) {
        self.verts
            .iter()
            .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), &v| {
                (lo.min(v), hi.max(v))
            })
    }

    /// Snaps every vertex to a 0.1 mm grid. The files then print short
    /// decimals, and tiny libm differences between machines do not change
    /// the bytes written.
    pub fn quantize(&mut self) {
        for v in &mut self.verts {
            *v = Vec3::new(snap(v.x), snap(v.y), snap(v.z));
        }
    }
}

fn snap(x: f32) -> f32 {
    let s = (x * 1.0e4).round() / 1.0e4;
    // Fold -0.0 into 0.0 so the file never prints "-0".
    if s == 0.0 {
        0.0
    } else {
        s
    }
}

/// Axis-aligned box.
pub fn cuboid(min: Vec3, max: Vec3) -> Mesh {
    let c = |i: usize| {
        Vec3::new(
            if i & 1 == 0 { min.x } else { max.x },
            if i & 2 == 0 { min.y } else { max.y },
            if i & 4 == 0 { min.z } else { max.z },
        )
    };
    let verts = (0..8).map(c).collect();
    // Each face's corners run counter-clockwise seen from outside.
    let quads: [[u32; 4]; 6] = [
        [0, 4, 6, 2], // -x
        [1, 3, 7, 5], // +x
        [0, 1, 5, 4], // -y
        [2, 6, 7, 3], // +y
        [0, 2, 3, 1], // -z
        [4, 5, 7, 6], // +z
    ];
    let tris = quads
        .iter()
        .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
        .collect();
    Mesh::single_shell(verts, tris)
}

/// Box of size `size` whose bottom face is centred on the origin.
pub fn block(size: Vec3) -> Mesh {
    let h = Vec3::new(size.x * 0.5, 0.0, size.z * 0.5);
    cuboid(-h, h + Vec3::new(0.0, size.y, 0.0))
}

/// Solid of revolution about +y. `profile` lists (radius, height) points
/// from the bottom of the axis outwards, up and back to the top of the axis;
/// both ends must have radius 0 (they become the poles or cap centres).
pub fn lathe(profile: &[(f32, f32)], segments: u32) -> Mesh {
    let mut verts = Vec::new();
    // First vertex index of each profile ring; poles are a single vertex.
    let mut ring_start = Vec::with_capacity(profile.len());
    for &(r, y) in profile {
        ring_start.push(verts.len() as u32);
        if r == 0.0 {
            verts.push(Vec3::new(0.0, y, 0.0));
        } else {
            for j in 0..segments {
                let a = TAU * j as f32 / segments as f32;
                verts.push(Vec3::new(r * a.cos(), y, r * a.sin()));
            }
        }
    }
    let at = |ring: usize, j: u32| {
        if profile[ring].0 == 0.0 {
            ring_start[ring]
        } else {
            ring_start[ring] + j % segments
        }
    };
    let mut tris = Vec::new();
    for i in 0..profile.len() - 1 {
        let (lower_pole, upper_pole) = (profile[i].0 == 0.0, profile[i + 1].0 == 0.0);
        for j in 0..segments {
            let (a0, a1) = (at(i, j), at(i, j + 1));
            let (b0, b1) = (at(i + 1, j), at(i + 1, j + 1));
            if !upper_pole {
                tris.push([a0, b0, b1]);
            }
            if !lower_pole {
                tris.push([a0, b1, a1]);
            }
        }
    }
    Mesh::single_shell(verts, tris)
}

/// Capped cylinder standing on the origin.
pub fn cylinder(r: f32, h: f32, segments: u32) -> Mesh {
    lathe(&[(0.0, 0.0), (r, 0.0), (r, h), (0.0, h)], segments)
}

/// Capped cone frustum standing on the origin (`r1` may be 0 for a cone).
pub fn frustum(r0: f32, r1: f32, h: f32, segments: u32) -> Mesh {
    if r1 == 0.0 {
        lathe(&[(0.0, 0.0), (r0, 0.0), (0.0, h)], segments)
    } else {
        lathe(&[(0.0, 0.0), (r0, 0.0), (r1, h), (0.0, h)], segments)
    }
}

/// Capped cylinder of radius `r` from `a` to `b`.
pub fn rod(a: Vec3, b: Vec3, r: f32, segments: u32) -> Mesh {
    let d = b - a;
    let rot = Quat::from_rotation_arc(Vec3::Y, d.normalize());
    cylinder(r, d.length(), segments).placed(rot, a)
}

/// Sphere of radius `r` about the origin, an icosahedron subdivided
/// `subdiv` times (20 * 4^subdiv triangles).
pub fn icosphere(r: f32, subdiv: u32) -> Mesh {
    let p = (1.0 + 5f32.sqrt()) * 0.5;
    let mut verts: Vec<Vec3> = [
        (-1.0, p, 0.0),
        (1.0, p, 0.0),
        (-1.0, -p, 0.0),
        (1.0, -p, 0.0),
        (0.0, -1.0, p),
        (0.0, 1.0, p),
        (0.0, -1.0, -p),
        (0.0, 1.0, -p),
        (p, 0.0, -1.0),
        (p, 0.0, 1.0),
        (-p, 0.0, -1.0),
        (-p, 0.0, 1.0),
    ]
    .iter()
    .map(|&(x, y, z)| Vec3::new(x, y, z).normalize())
    .collect();
    let mut tris: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..subdiv {
        let mut mid = std::collections::HashMap::new();
        let mut midpoint = |a: u32, b: u32, verts: &mut Vec<Vec3>| -> u32 {
            *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
                verts.push(((verts[a as usize] + verts[b as usize]) * 0.5).normalize());
                verts.len() as u32 - 1
            })
        };
        let mut next = Vec::with_capacity(tris.len() * 4);
        for &[a, b, c] in &tris {
            let ab = midpoint(a, b, &mut verts);
            let bc = midpoint(b, c, &mut verts);
            let ca = midpoint(c, a, &mut verts);
            next.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        tris = next;
    }
    for v in &mut verts {
        *v *= r;
    }
    Mesh::single_shell(verts, tris)
}

/// Torus about +y through the origin: tube radius `minor` around a circle
/// of radius `major` in the xz plane.
pub fn torus(major: f32, minor: f32, major_segments: u32, minor_segments: u32) -> Mesh {
    let mut verts = Vec::with_capacity((major_segments * minor_segments) as usize);
    for i in 0..major_segments {
        let t = TAU * i as f32 / major_segments as f32;
        for j in 0..minor_segments {
            let f = TAU * j as f32 / minor_segments as f32;
            let w = major + minor * f.cos();
            verts.push(Vec3::new(w * t.cos(), minor * f.sin(), w * t.sin()));
        }
    }
    let at = |i: u32, j: u32| (i % major_segments) * minor_segments + j % minor_segments;
    let mut tris = Vec::with_capacity(verts.len() * 2);
    for i in 0..major_segments {
        for j in 0..minor_segments {
            let (p, q) = (at(i, j), at(i, j + 1));
            let (r, s) = (at(i + 1, j + 1), at(i + 1, j));
            tris.push([p, q, r]);
            tris.push([p, r, s]);
        }
    }
    Mesh::single_shell(verts, tris)
}

/// Double pyramid with half-extents `h` along its local axes: a leaf or a
/// petal when flattened (8 triangles).
pub fn octahedron(h: Vec3) -> Mesh {
    let verts = vec![
        Vec3::new(h.x, 0.0, 0.0),
        Vec3::new(-h.x, 0.0, 0.0),
        Vec3::new(0.0, h.y, 0.0),
        Vec3::new(0.0, -h.y, 0.0),
        Vec3::new(0.0, 0.0, h.z),
        Vec3::new(0.0, 0.0, -h.z),
    ];
    let tris = vec![
        [0, 2, 4],
        [2, 1, 4],
        [1, 3, 4],
        [3, 0, 4],
        [2, 0, 5],
        [1, 2, 5],
        [3, 1, 5],
        [0, 3, 5],
    ];
    Mesh::single_shell(verts, tris)
}

/// A convex cross-section swept along a path, with flat end caps.
///
/// `section` is counter-clockwise in (across, up) coordinates, where
/// `across` is the fixed direction `side` and `up = side x tangent`; the
/// path must stay perpendicular to `side` (a path in one vertical plane).
pub fn sweep(section: &[Vec2], path: &[Vec3], side: Vec3) -> Mesh {
    let across = side.normalize();
    let n = section.len() as u32;
    let mut verts = Vec::with_capacity(section.len() * path.len());
    for (k, &p) in path.iter().enumerate() {
        // Mitred tangent: the mean of the neighbouring segment directions.
        let prev = path[k.saturating_sub(1)];
        let next = path[(k + 1).min(path.len() - 1)];
        let tangent = (next - prev).normalize();
        let up = across.cross(tangent);
        verts.extend(section.iter().map(|s| p + across * s.x + up * s.y));
    }
    // In the right-handed frame (up, across, tangent) the section runs
    // clockwise, so the quads below are wound with that in mind.
    let at = |k: u32, j: u32| k * n + j % n;
    let mut tris = Vec::new();
    for k in 0..path.len() as u32 - 1 {
        for j in 0..n {
            let (a0, a1) = (at(k, j), at(k, j + 1));
            let (b0, b1) = (at(k + 1, j), at(k + 1, j + 1));
            tris.push([a0, b1, a1]);
            tris.push([a0, b0, b1]);
        }
    }
    let last = path.len() as u32 - 1;
    for j in 1..n - 1 {
        tris.push([at(0, 0), at(0, j), at(0, j + 1)]);
        tris.push([at(last, 0), at(last, j + 1), at(last, j)]);
    }
    Mesh::single_shell(verts, tris)
}

#[cfg(test)]
pub mod tests {
    use super::*;

    /// Signed volume by the divergence theorem: positive iff the closed
    /// shell's triangles face outwards.
    pub fn signed_volume(tris: &[[Vec3; 3]]) -> f64 {
        tris.iter()
            .map(|[a, b, c]| a.as_dvec3().dot(b.as_dvec3().cross(c.as_dvec3())) / 6.0)
            .sum()
    }

    fn assert_closed_outward(m: &Mesh, volume: f64, what: &str) {
        let tris = m.triangles();
        let report = geometry::check_closed(&tris);
        assert!(report.is_closed(), "{what}: {report:?}");
        assert_eq!(report.degenerate, 0, "{what}");
        let v = signed_volume(&tris);
        assert!(
            (v - volume).abs() <= 0.03 * volume,
            "{what}: volume {v}, expected about {volume}"
        );
    }

    #[test]
    fn primitives_are_closed_outward_and_have_their_analytic_volume() {
        use std::f64::consts::PI;
        let box_m = cuboid(Vec3::new(-1.0, 0.0, 2.0), Vec3::new(1.0, 3.0, 2.5));
        assert_closed_outward(&box_m, 2.0 * 3.0 * 0.5, "box");
        // Polygonal solids are slightly smaller than the round ones; the
        // segment counts keep that under the 3 % tolerance.
        assert_closed_outward(&cylinder(0.5, 2.0, 64), PI * 0.25 * 2.0, "cylinder");
        assert_closed_outward(&frustum(1.0, 0.0, 3.0, 64), PI / 3.0 * 3.0, "cone");
        assert_closed_outward(
            &frustum(1.0, 0.5, 1.0, 64),
            PI / 3.0 * (1.0 + 0.5 + 0.25),
            "frustum",
        );
        assert_closed_outward(&icosphere(2.0, 3), 4.0 / 3.0 * PI * 8.0, "icosphere");
        assert_closed_outward(
            &torus(2.0, 0.5, 64, 32),
            2.0 * PI * PI * 2.0 * 0.25,
            "torus",
        );
        assert_closed_outward(&octahedron(Vec3::new(1.0, 2.0, 3.0)), 8.0, "octahedron");
        let rod_m = rod(
            Vec3::new(1.0, 2.0, 3.0),
            Vec3::new(-2.0, 6.0, 3.0),
            0.25,
            64,
        );
        assert_closed_outward(&rod_m, PI * 0.0625 * 5.0, "rod");
    }

    #[test]
    fn sweep_along_a_bent_path_is_closed_outward() {
        let section = [
            Vec2::new(-0.5, 0.0),
            Vec2::new(0.5, 0.0),
            Vec2::new(0.5, 0.1),
            Vec2::new(-0.5, 0.1),
        ];
        // A straight path first: the volume is exactly the prism's.
        let straight = sweep(&section, &[Vec3::ZERO, Vec3::new(2.0, -1.0, 0.0)], Vec3::Z);
        assert_closed_outward(&straight, 0.1 * 5f64.sqrt(), "straight sweep");
        let bent: Vec<Vec3> = (0..=16)
            .map(|i| {
                let x = i as f32 / 8.0;
                Vec3::new(x, 2.0 - x * x * 0.5, 0.0)
            })
            .collect();
        let m = sweep(&section, &bent, Vec3::Z);
        let tris = m.triangles();
        assert!(geometry::check_closed(&tris).is_closed());
        assert!(signed_volume(&tris) > 0.0);
    }

    #[test]
    fn mirroring_keeps_shells_outward() {
        let m = icosphere(1.0, 1).transformed(Affine3A::from_scale(Vec3::new(-1.0, 1.0, 1.0)));
        assert!(signed_volume(&m.triangles()) > 0.0);
    }
}
