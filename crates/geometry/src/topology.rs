// foldhash: these maps hash every vertex and edge of a scene at load, where
// std's SipHash took most of the time; no key here comes from an adversary.
use foldhash::{HashMap, HashMapExt, HashSet, HashSetExt};
use glam::Vec3;

/// What [`check_closed`] found about one object's triangles.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ClosedReport {
    /// Edges used by one triangle only (holes).
    pub boundary_edges: usize,
    /// Edges used by more than two triangles, or by two with the same
    /// orientation (inconsistent winding).
    pub bad_edges: usize,
    /// Triangles with a repeated vertex, left out of the check.
    pub degenerate: usize,
    /// Triangles on the same three vertices as an earlier one, in either
    /// winding: a "double-sided" sheet exported as a face and its reverse,
    /// or a face two solids of one object share. Their edges pair up as a
    /// closed surface's do, yet a segment through them crosses twice at
    /// one place, so crossings say nothing about being inside.
    pub doubled_faces: usize,
}

impl ClosedReport {
    /// Closed: every edge is shared by exactly two triangles of opposite
    /// orientation and no face is doubled, so the object bounds a solid,
    /// consistently oriented, and signed crossings along a segment sum to
    /// the change of its winding number.
    pub fn is_closed(&self) -> bool {
        self.boundary_edges == 0 && self.bad_edges == 0 && self.doubled_faces == 0
    }
}

/// Checks whether triangles form a closed, consistently oriented surface.
/// Vertices are matched by exact position, so UV or normal seams in the
/// source file do not open the mesh.
pub fn check_closed(tris: &[[Vec3; 3]]) -> ClosedReport {
    let mut ids = VertexIds::for_triangles(tris.len());
    let mut id = |p: Vec3| ids.id(p);
    // Directed edge (a, b) with a < b -> (count a->b, count b->a).
    let mut edges: HashMap<(u32, u32), (u32, u32)> = HashMap::with_capacity(tris.len() * 3 / 2);
    let mut faces: HashSet<[u32; 3]> = HashSet::with_capacity(tris.len());
    let mut report = ClosedReport::default();
    for t in tris {
        let v = [id(t[0]), id(t[1]), id(t[2])];
        if v[0] == v[1] || v[1] == v[2] || v[0] == v[2] {
            report.degenerate += 1;
            continue;
        }
        let mut key = v;
        key.sort_unstable();
        if !faces.insert(key) {
            report.doubled_faces += 1;
        }
        for k in 0..3 {
            let (a, b) = (v[k], v[(k + 1) % 3]);
            let e = edges.entry((a.min(b), a.max(b))).or_default();
            if a < b {
                e.0 += 1;
            } else {
                e.1 += 1;
            }
        }
    }
    for &(fwd, back) in edges.values() {
        match (fwd, back) {
            (1, 1) => {}
            (1, 0) | (0, 1) => report.boundary_edges += 1,
            _ => report.bad_edges += 1,
        }
    }
    report
}

/// The shell of each triangle: triangles joined through shared edges
/// (vertices matched by exact position, as in [`check_closed`]) share a
/// shell, numbered from 0 in order of first appearance. In a closed
/// object each shell is a closed surface of its own, so the inside test
/// can be taken per shell: a point inside two interpenetrating solids of
/// one object is inside each shell, where the crossings over both sum to
/// an even number.
pub fn shells(tris: &[[Vec3; 3]]) -> Vec<u32> {
    let mut ids = VertexIds::for_triangles(tris.len());
    let mut first_with_edge: HashMap<(u32, u32), u32> = HashMap::with_capacity(tris.len() * 3 / 2);
    let mut parent: Vec<u32> = (0..tris.len() as u32).collect();
    for (t, tri) in tris.iter().enumerate() {
        let v = tri.map(|p| ids.id(p));
        for k in 0..3 {
            let (a, b) = (v[k], v[(k + 1) % 3]);
            if a == b {
                continue;
            }
            let other = *first_with_edge
                .entry((a.min(b), a.max(b)))
                .or_insert(t as u32);
            union(&mut parent, t as u32, other);
        }
    }
    let (mut number, mut shells) = (vec![u32::MAX; tris.len()], 0);
    (0..tris.len() as u32)
        .map(|t| {
            let root = find(&mut parent, t) as usize;
            if number[root] == u32::MAX {
                number[root] = shells;
                shells += 1;
            }
            number[root]
        })
        .collect()
}

/// Union-find over triangle indices (by path halving; the smaller root
/// wins, so roots do not depend on the order of unions).
fn find(parent: &mut [u32], mut x: u32) -> u32 {
    while parent[x as usize] != x {
        let up = parent[parent[x as usize] as usize];
        parent[x as usize] = up;
        x = up;
    }
    x
}

fn union(parent: &mut [u32], a: u32, b: u32) {
    let (ra, rb) = (find(parent, a), find(parent, b));
    parent[ra.max(rb) as usize] = ra.min(rb);
}

/// Numbers distinct vertex positions in order of first appearance.
struct VertexIds(HashMap<[u32; 3], u32>);

impl VertexIds {
    /// A closed triangle mesh has about half as many vertices as triangles.
    fn for_triangles(n: usize) -> Self {
        VertexIds(HashMap::with_capacity(n / 2 + 3))
    }

    fn id(&mut self, p: Vec3) -> u32 {
        let key = [norm_bits(p.x), norm_bits(p.y), norm_bits(p.z)];
        let n = self.0.len() as u32;
        *self.0.entry(key).or_insert(n)
    }
}

/// Bits of a float with -0.0 folded into +0.0, so both match.
fn norm_bits(x: f32) -> u32 {
    if x == 0.0 {
        0
    } else {
        x.to_bits()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cube() -> Vec<[Vec3; 3]> {
        let p = |x: f32, y: f32, z: f32| Vec3::new(x, y, z);
        let quads = [
            [p(0., 0., 0.), p(0., 1., 0.), p(1., 1., 0.), p(1., 0., 0.)],
            [p(0., 0., 1.), p(1., 0., 1.), p(1., 1., 1.), p(0., 1., 1.)],
            [p(0., 0., 0.), p(1., 0., 0.), p(1., 0., 1.), p(0., 0., 1.)],
            [p(0., 1., 0.), p(0., 1., 1.), p(1., 1., 1.), p(1., 1., 0.)],
            [p(0., 0., 0.), p(0., 0., 1.), p(0., 1., 1.), p(0., 1., 0.)],
            [p(1., 0., 0.), p(1., 1., 0.), p(1., 1., 1.), p(1., 0., 1.)],
        ];
        quads
            .iter()
            .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
            .collect()
    }

    #[test]
    fn cube_is_closed_and_open_or_flipped_cube_is_not() {
        let c = cube();
        assert!(check_closed(&c).is_closed());
        let open = &c[..10];
        let r = check_closed(open);
        assert!(!r.is_closed());
        assert_eq!(r.boundary_edges, 4);
        let mut flipped = c.clone();
        flipped[0].swap(1, 2);
        assert!(check_closed(&flipped).bad_edges > 0);
    }

    /// A triangle and its reverse pair every edge (1, 1) like a closed
    /// surface but enclose nothing (a larger sheet also has edges of four
    /// triangles); two cubes of one object sharing a face, given once per
    /// cube, hold the face twice.
    #[test]
    fn double_sided_sheets_and_shared_faces_are_not_closed() {
        let q = [Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0), Vec3::Y];
        let t = [q[0], q[1], q[2]];
        let r = check_closed(&[t, [t[0], t[2], t[1]]]);
        assert_eq!((r.boundary_edges, r.bad_edges, r.doubled_faces), (0, 0, 1));
        assert!(!r.is_closed());
        let front = [[q[0], q[1], q[2]], [q[0], q[2], q[3]]];
        let back = front.map(|[a, b, c]| [a, c, b]);
        let sheet: Vec<_> = front.iter().chain(&back).copied().collect();
        assert_eq!(check_closed(&sheet).doubled_faces, 2);
        let shifted: Vec<_> = cube().into_iter().map(|t| t.map(|v| v + Vec3::X)).collect();
        let two: Vec<_> = cube().into_iter().chain(shifted).collect();
        assert!(check_closed(&two).doubled_faces == 2 && !check_closed(&two).is_closed());
    }

    /// Two interpenetrating cubes of one object are two shells; a cube
    /// whose triangles come interleaved with another's, one shell each.
    #[test]
    fn shells_are_the_edge_connected_surfaces() {
        let moved = |d: Vec3| -> Vec<_> { cube().into_iter().map(|t| t.map(|v| v + d)).collect() };
        let overlapping: Vec<_> = cube().into_iter().chain(moved(Vec3::splat(0.5))).collect();
        assert!(check_closed(&overlapping).is_closed());
        let s = shells(&overlapping);
        assert_eq!(s, [vec![0; 12], vec![1; 12]].concat());
        let far = moved(Vec3::splat(5.0));
        let interleaved: Vec<_> = cube()
            .into_iter()
            .zip(far)
            .flat_map(|(a, b)| [b, a])
            .collect();
        let s = shells(&interleaved);
        assert!(
            s.iter().step_by(2).all(|&k| k == 0) && s.iter().skip(1).step_by(2).all(|&k| k == 1)
        );
        // Touching at one corner only: still two surfaces.
        let corner: Vec<_> = cube().into_iter().chain(moved(Vec3::ONE)).collect();
        assert_eq!(shells(&corner).iter().max(), Some(&1));
    }
}
