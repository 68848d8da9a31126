//! LMM hard cases through the whole renderer: shaded points on light-mesh
//! node planes and on subgrid ties, the inside bit of light points next to
//! edges, corners and thin features, lights inside, on and far outside the
//! scene, and extreme kI and CC. Each expected value comes from a closed
//! form or a brute-force scan written here.

use std::collections::HashMap;

use accel_grid::{build_accelerator, AccelConfig, AccelKind, Accelerator, BruteForce};
use geometry::{Aabb, Camera, Ray, Triangles, Vec3};
use glam::DVec3;
use lightmesh_core::{
    Counters, Lattice, LightMesh, LmmParams, LmmVisibility, LocalClass, LocalVisibility,
    ObjectSpan, ShadePoint, Visibility,
};
use lightmesh_tests::robust::{
    lmm, lmm_t, render, render_with, shadow_errors, ShadowScene, TempDir,
};
use lightmesh_tests::{bow_tie_tube, box_mesh, quad, scene, Part};
use shading::pipeline::Method;
use shading::{CameraSpec, Scene};

// ------------------------------------------ points on node planes and ties

const CC: u32 = 16;
const KI: f32 = 1.5;
const NS: u32 = 4;

/// The scene box is fixed by a ground slab and a floating box; shelves and a
/// post placed inside it do not change the lattice, so they can be put
/// exactly on its planes: shelf A on a node plane (shaded points on cell
/// faces), shelves B and C half a subgrid step off one (the snap to the
/// nearest subgrid point is a tie, the second one across the cell's upper
/// face), and a post whose four sides lie on node planes.
fn plane_scene() -> (Scene, Lattice, Vec3) {
    let bounds = Aabb::new(Vec3::new(-2.0, -0.3, -2.0), Vec3::new(2.0, 1.2, 2.0));
    let l = Lattice::new(bounds, CC, KI).expect("lattice");
    let (o, h) = (l.origin(), l.h());
    // The node coordinate nearest to `c` on `axis`, as the lattice computes it.
    let node = |axis: usize, c: f32| {
        let i = ((c - o[axis]) / h).round() as u32;
        let mut idx = [0; 3];
        idx[axis] = i;
        l.point(idx)[axis]
    };
    let ya = node(1, 0.45);
    let yb = node(1, 0.3) + h * (0.5 / NS as f32);
    let yc = node(1, 0.6) + h * (1.0 - 0.5 / NS as f32);
    let shelf = |x0: f32, x1: f32, z0: f32, z1: f32, y: f32| {
        quad(
            Vec3::new(x0, y, z0),
            Vec3::new(x0, y, z1),
            Vec3::new(x1, y, z1),
            Vec3::new(x1, y, z0),
        )
    };
    let post = box_mesh(
        Vec3::new(node(0, 0.7), 0.0, node(2, -1.3)),
        Vec3::new(node(0, 1.2), 0.25, node(2, -0.8)),
    );
    let light = Vec3::new(0.3, 3.0, 0.2);
    let s = scene(
        vec![
            Part::new("ground", box_mesh(bounds.min, Vec3::new(2.0, 0.0, 2.0))),
            Part::new(
                "occluder",
                box_mesh(Vec3::new(-0.6, 0.9, -0.5), Vec3::new(0.5, 1.2, 0.6)),
            ),
            Part::new("shelf a", shelf(-1.8, -0.2, -1.8, 1.8, ya)),
            Part::new("shelf b", shelf(0.2, 1.8, -1.8, -0.2, yb)),
            Part::new("shelf c", shelf(0.2, 1.8, 0.2, 1.8, yc)),
            Part::new("post", post),
        ],
        &[(light, Vec3::splat(9.0))],
        CameraSpec {
            eye: Vec3::new(0.3, 4.0, 4.5),
            target: Vec3::new(0.0, 0.3, 0.0),
            up: Vec3::Y,
            vfov_deg: 50.0,
        },
        (64, 48),
    );
    assert_eq!(
        s.bounds(),
        bounds,
        "the extra parts must not move the lattice"
    );
    (s, l, light)
}

/// The interpolation set of one candidate sphere centre, counted by a scan
/// of the cube around it: members that see the light, members that do not,
/// and nodes on the sphere or the half-space boundary (within rounding),
/// which either count or not.
#[derive(Clone, Copy, Debug, Default)]
struct BruteSet {
    lit: u32,
    dark: u32,
    maybe_lit: u32,
    maybe_dark: u32,
}

impl BruteSet {
    /// Whether `v` is the set's lit fraction for some choice of the
    /// boundary nodes.
    fn admits(&self, v: f32) -> bool {
        (0..=self.maybe_lit).any(|a| {
            (0..=self.maybe_dark).any(|b| {
                let m = self.lit + self.dark + a + b;
                m > 0 && ((self.lit + a) as f32 / m as f32 - v).abs() < 1e-6
            })
        })
    }
}

/// Brute-force sets for shaded point `p` (normal `n`): one for the sphere
/// around `p`, or with templates one per nearest subgrid point (two on an
/// axis where the snap is a tie). Membership is decided in lattice units,
/// independently of the lattice's candidate loop and of the template.
fn brute_sets(
    l: &Lattice,
    p: Vec3,
    n: Vec3,
    ns: Option<u32>,
    lit: &mut impl FnMut([u32; 3]) -> bool,
) -> (Vec<BruteSet>, bool) {
    let (o, h, ki) = (l.origin().as_dvec3(), f64::from(l.h()), f64::from(KI));
    let q = (p.as_dvec3() - o) / h;
    // Candidate centres per axis, in lattice units.
    let mut axes: Vec<Vec<f64>> = Vec::new();
    let mut tie = false;
    for k in 0..3 {
        match ns {
            None => axes.push(vec![q[k]]),
            Some(ns) => {
                let ns = f64::from(ns);
                let g = q[k] * ns + 0.5;
                let f = g.floor();
                let mut c = vec![f / ns];
                if g - f < 1e-6 {
                    c.push((f - 1.0) / ns);
                    tie = true;
                } else if f + 1.0 - g < 1e-6 {
                    c.push((f + 1.0) / ns);
                    tie = true;
                }
                axes.push(c);
            }
        }
    }
    let mut out = Vec::new();
    for &cx in &axes[0] {
        for &cy in &axes[1] {
            for &cz in &axes[2] {
                let c = DVec3::new(cx, cy, cz);
                out.push(scan(l, c, p, n, ki, h, lit));
            }
        }
    }
    (out, tie)
}

fn scan(
    l: &Lattice,
    c: DVec3,
    p: Vec3,
    n: Vec3,
    ki: f64,
    h: f64,
    lit: &mut impl FnMut([u32; 3]) -> bool,
) -> BruteSet {
    let dims = l.dims();
    let range = |k: usize| {
        let lo = (c[k] - ki - 1.0).floor().max(0.0) as u32;
        let hi = ((c[k] + ki + 1.0).ceil() as u32).min(dims[k] - 1);
        lo..=hi
    };
    let mut set = BruteSet::default();
    for k in range(2) {
        for j in range(1) {
            for i in range(0) {
                let d = DVec3::new(f64::from(i), f64::from(j), f64::from(k)) - c;
                let d2 = d.length_squared();
                let x = l.point([i, j, k]);
                let front = n.as_dvec3().dot(x.as_dvec3() - p.as_dvec3());
                let sphere_edge = (d2 - ki * ki).abs() < 1e-5 * ki * ki;
                let plane_edge = front.abs() < 1e-5 * h;
                if (d2 >= ki * ki && !sphere_edge) || (front < 0.0 && !plane_edge) {
                    continue;
                }
                let seen = lit([i, j, k]);
                match (sphere_edge || plane_edge, seen) {
                    (false, true) => set.lit += 1,
                    (false, false) => set.dark += 1,
                    (true, true) => set.maybe_lit += 1,
                    (true, false) => set.maybe_dark += 1,
                }
            }
        }
    }
    set
}

/// Renders `plane_scene` and compares every pixel's visibility with the
/// brute-force set of the point its centre ray hits.
fn check_plane_scene(method: Method, ns: Option<u32>) {
    let (s, l, light) = plane_scene();
    let tris = s.triangles.clone();
    let cam = s.camera.expect("camera");
    let (w, hgt) = (s.settings.width, s.settings.height);
    let tmp = TempDir::new("plane-templates");
    let (frame, _) = render_with(s, method, |job| {
        job.templates_dir = tmp.root().to_path_buf()
    });
    let brute = BruteForce::new(tris.clone());
    let camera =
        Camera::look_at(cam.eye, cam.target, cam.up, cam.vfov_deg, w, hgt).expect("camera");
    let mut node_lit: HashMap<[u32; 3], bool> = HashMap::new();
    let mut lit = |idx: [u32; 3]| {
        *node_lit
            .entry(idx)
            .or_insert_with(|| !brute.occluded(&Ray::segment(l.point(idx), light), 0.0, 1.0 - 1e-5))
    };
    let (mut checked, mut on_planes, mut ties, mut failures) = (0, 0, 0, Vec::new());
    for y in 0..hgt {
        for x in 0..w {
            let ray = camera.ray(x as f32 + 0.5, y as f32 + 0.5);
            let Some(hit) = brute.intersect(&ray, 0.0, f32::INFINITY) else {
                continue;
            };
            let [v0, v1, v2] = *tris.get(hit.prim);
            let p = (1.0 - hit.u - hit.v) * v0 + hit.u * v1 + hit.v * v2;
            let mut n = tris.geometric_normal(hit.prim).normalize();
            if n.dot(ray.dir) > 0.0 {
                n = -n;
            }
            if n.dot(light - p) <= 0.0 {
                continue;
            }
            let q = (p - l.origin()) / l.h();
            on_planes += usize::from((0..3).any(|k| (q[k] - q[k].round()).abs() < 1e-4));
            let (sets, tie) = brute_sets(&l, p, n, ns, &mut lit);
            ties += usize::from(tie);
            let v = frame.visibility[(y * w + x) as usize];
            checked += 1;
            if !sets.iter().any(|b| b.admits(v)) {
                failures.push(format!(
                    "pixel ({x}, {y}) at {p:?}: got {v}, brute-force sets {sets:?}"
                ));
            }
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {checked} pixels differ:\n{}",
        failures.len(),
        failures[..failures.len().min(10)].join("\n")
    );
    eprintln!("{checked} pixels checked, {on_planes} on node planes, {ties} tied snaps");
    assert!(
        checked > 800 && on_planes > 200,
        "{checked} checked, {on_planes} on node planes"
    );
    if ns.is_some() {
        assert!(ties > 50, "only {ties} shaded points with a tied snap");
    }
}

#[test]
fn points_on_node_planes_get_the_brute_force_set() {
    check_plane_scene(lmm(CC, KI, LocalVisibility::None), None);
}

#[test]
fn points_whose_snap_is_a_tie_get_a_neighbouring_subgrid_points_set() {
    check_plane_scene(lmm_t(CC, KI, LocalVisibility::None, NS), Some(NS));
}

// -------------------------------------------------------------- parity

/// A closed convex solid and its outward face planes.
/// A solid: its closed surface, and convex pieces whose union it is
/// (the closed form of its inside).
struct Solid {
    name: &'static str,
    tris: Vec<[Vec3; 3]>,
    pieces: Vec<Vec<[Vec3; 3]>>,
}

impl Solid {
    /// A convex solid: its surface is its one piece.
    fn convex(name: &'static str, tris: Vec<[Vec3; 3]>) -> Self {
        Solid {
            name,
            pieces: vec![tris.clone()],
            tris,
        }
    }

    /// Signed distance to the solid's boundary: negative inside (f64, exact
    /// up to rounding of the face normals), from its pieces' (where they
    /// overlap, the sign is right and the magnitude a bound).
    fn signed_distance(&self, x: Vec3) -> f64 {
        self.pieces
            .iter()
            .map(|p| convex_signed_distance(p, x))
            .fold(f64::INFINITY, f64::min)
    }

    /// How many of its pieces hold `x`.
    fn pieces_holding(&self, x: Vec3) -> usize {
        self.pieces
            .iter()
            .filter(|p| convex_signed_distance(p, x) < 0.0)
            .count()
    }
}

/// Signed distance to a convex solid's boundary from its outward faces.
fn convex_signed_distance(tris: &[[Vec3; 3]], x: Vec3) -> f64 {
    let x = x.as_dvec3();
    tris.iter()
        .map(|t| {
            let [a, b, c] = t.map(|v| v.as_dvec3());
            let n = (b - a).cross(c - a).normalize();
            n.dot(x - a)
        })
        .fold(f64::NEG_INFINITY, f64::max)
}

/// Outward-facing triangles of the convex hull of `corners` given as a box
/// (`box_mesh` corner order) mapped by `f`.
fn mapped_box(lo: Vec3, hi: Vec3, f: impl Fn(Vec3) -> Vec3) -> Vec<[Vec3; 3]> {
    box_mesh(lo, hi).into_iter().map(|t| t.map(&f)).collect()
}

fn tetrahedron(v: [Vec3; 4]) -> Vec<[Vec3; 3]> {
    let centre = (v[0] + v[1] + v[2] + v[3]) / 4.0;
    [[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]]
        .map(|[a, b, c]| {
            let t = [v[a], v[b], v[c]];
            let n = (t[1] - t[0]).cross(t[2] - t[0]);
            if n.dot(t[0] - centre) > 0.0 {
                t
            } else {
                [t[0], t[2], t[1]]
            }
        })
        .to_vec()
}

/// Ground, a box standing on it with its sides and top on node planes, a
/// slab a third of a step thick around a node plane just above the ground,
/// a box tilted about two axes (edges off
/// every lattice direction) and a sharp tetrahedron.
fn solids(l: &Lattice) -> Vec<Solid> {
    let (o, h) = (l.origin(), l.h());
    let node = |axis: usize, c: f32| {
        let i = ((c - o[axis]) / h).round() as u32;
        let mut idx = [0; 3];
        idx[axis] = i;
        l.point(idx)[axis]
    };
    let tilt = glam::Quat::from_rotation_y(0.52) * glam::Quat::from_rotation_x(0.35);
    let centre = Vec3::new(0.9, 0.75, 0.9);
    vec![
        Solid::convex(
            "ground",
            box_mesh(Vec3::new(-2.0, -0.3, -2.0), Vec3::new(2.0, 0.0, 2.0)),
        ),
        Solid::convex(
            "standing box",
            box_mesh(
                Vec3::new(node(0, 0.3), 0.0, node(2, -1.2)),
                Vec3::new(node(0, 1.0), node(1, 0.6), node(2, -0.5)),
            ),
        ),
        Solid::convex(
            "thin slab",
            box_mesh(
                Vec3::new(-1.5, node(1, 0.15) - 0.15 * h, -1.5),
                Vec3::new(-0.3, node(1, 0.15) + 0.15 * h, -0.3),
            ),
        ),
        Solid::convex(
            "tilted box",
            mapped_box(
                Vec3::new(-0.35, -0.2, -0.3),
                Vec3::new(0.35, 0.2, 0.3),
                |v| centre + tilt * v,
            ),
        ),
        Solid::convex(
            "tetrahedron",
            tetrahedron([
                Vec3::new(-1.3, 0.3, 0.8),
                Vec3::new(-0.7, 0.3, 0.8),
                Vec3::new(-1.0, 0.3, 1.4),
                Vec3::new(-1.0, 1.0, 1.0),
            ]),
        ),
    ]
}

/// Shading points on every face of `t`: its corners, points along its
/// edges, points a hair inside them, and its centroid, with the face's
/// outward normal.
fn face_points(prim: usize, t: &[Vec3; 3]) -> Vec<ShadePoint> {
    let n = (t[1] - t[0]).cross(t[2] - t[0]).normalize();
    let mut weights = vec![[1.0, 0.0, 0.0], [1.0 / 3.0; 3]];
    for f in [0.5f32, 0.125, 0.875, 0.01] {
        weights.push([1.0 - f, f, 0.0]);
        weights.push([0.0, 1.0 - f, f]);
        weights.push([f, 0.0, 1.0 - f]);
        weights.push([1.0 - f - 1e-3, f, 1e-3]);
    }
    weights
        .iter()
        .map(|w| ShadePoint {
            p: w[0] * t[0] + w[1] * t[1] + w[2] * t[2],
            n,
            prim: prim as u32,
        })
        .collect()
}

/// `ct` without templates at kI 2 over `bounds`, every triangle closed,
/// one light above the scenes of the parity tests.
fn ct_light_mesh(accel: &dyn Accelerator, bounds: Aabb, cc: u32) -> LmmVisibility<'_> {
    let params = LmmParams {
        cc,
        ki: 2.0,
        local_vis: LocalVisibility::Ct,
        templates: false,
        ..LmmParams::default()
    };
    let objects = [ObjectSpan::closed(0..accel.triangles().len() as u32)];
    // A light beyond every face: a shaded point with every light behind
    // it forms no set, and each face's points are to reach the light
    // points around them.
    let lights = [
        Vec3::new(0.4, 4.0, 0.3),
        Vec3::new(0.4, -4.0, 0.3),
        Vec3::new(5.0, 0.5, 0.3),
        Vec3::new(-5.0, 0.5, 0.3),
        Vec3::new(0.4, 0.5, 5.0),
        Vec3::new(0.4, 0.5, -5.0),
    ];
    LmmVisibility::new(accel, lights.to_vec(), bounds, params, &objects, None).expect("light mesh")
}

/// A light mesh under `ct` over [`solids`], fed the shaded points that
/// `keep` accepts (by the signed distance of their offset origin to the
/// nearest other solid); returns the audit of every light point it
/// classified and the number of shaded points used.
fn classify(
    make: fn(&Lattice) -> Vec<Solid>,
    keep: impl Fn(f64) -> bool,
    extra: &dyn Fn(&[Solid]) -> Vec<ShadePoint>,
    eye: Option<Vec3>,
) -> (Audit, usize, Counters) {
    let bounds = Aabb::new(Vec3::new(-2.0, -0.3, -2.0), Vec3::new(2.0, 1.3, 2.0));
    let l = Lattice::new(bounds, 20, 2.0).expect("lattice");
    let solids = make(&l);
    let tris: Vec<[Vec3; 3]> = solids.iter().flat_map(|s| s.tris.clone()).collect();
    for s in &solids {
        assert!(
            geometry::check_closed(&s.tris).is_closed(),
            "{} is not closed",
            s.name
        );
    }
    let all = Triangles::new(tris.clone());
    assert!(all.bounds().min.cmpge(bounds.min).all() && all.bounds().max.cmple(bounds.max).all());
    let accel = build_accelerator(AccelKind::Nested, all, &AccelConfig::default()).expect("accel");
    let vis = ct_light_mesh(accel.as_ref(), bounds, 20);
    let vis = match eye {
        Some(eye) => vis.with_viewpoint(eye),
        None => vis,
    };
    assert_eq!(*vis.lattice(), l);
    // The solids' own faces, and the ground around and under each solid
    // (within r of it), where light points inside the solid are in reach.
    // The extra points first: they are the first to reach the light points
    // around them.
    let mut points = extra(&solids);
    points.extend(tris.iter().enumerate().flat_map(|(k, t)| face_points(k, t)));
    for s in &solids[1..] {
        let b = Aabb::from_points(s.tris.iter().flatten().copied()).padded(l.r());
        let step = 0.25 * l.h();
        let (nx, nz) = ((b.extent().x / step) as u32, (b.extent().z / step) as u32);
        for i in 0..=nx {
            for k in 0..=nz {
                let p = Vec3::new(b.min.x + i as f32 * step, 0.0, b.min.z + k as f32 * step);
                points.push(ShadePoint {
                    p,
                    n: Vec3::Y,
                    prim: 0,
                });
            }
        }
    }
    let mut c = Counters::default();
    let mut shaded = 0;
    for sp in points {
        let origin = sp.ray_origin(accel.triangles());
        let d = solids
            .iter()
            .map(|s| s.signed_distance(origin))
            .fold(f64::INFINITY, f64::min);
        if !keep(d) {
            continue;
        }
        shaded += 1;
        let mut out = [0.0f32; 6];
        vis.visibility_all(&sp, &mut out, &mut c);
        assert!(out.iter().all(|v| (0.0..=1.0).contains(v)), "{out:?}");
    }
    (audit(vis.mesh(), &solids), shaded, c)
}

fn assert_no_misclassified(failures: &[String]) {
    assert!(
        failures.is_empty(),
        "{} light points misclassified:\n{}",
        failures.len(),
        failures[..failures.len().min(10)].join("\n")
    );
}

/// Every light point `ct` classified (inside a solid or not) agrees with
/// the closed form, for shaded points at the solids' corners and along
/// their edges and on the ground around them. Shaded points whose offset
/// origin lies inside or on a solid (hidden, e.g. under the standing box)
/// are not used.
#[test]
fn inside_bit_near_edges_corners_and_thin_features_is_right() {
    // By parity segments only, and with the eye, by classes from the light.
    for eye in [None, Some(Vec3::new(0.5, 3.0, 2.5))] {
        let (audit, shaded, c) = classify(solids, |d| d > 1e-8, &|_| Vec::new(), eye);
        let (inside, outside, failures) = (audit.inside, audit.outside, audit.failures);
        assert_no_misclassified(&failures);
        eprintln!("{shaded} shaded points, {inside} inside, {outside} outside, {c:?}");
        let decided = c.parity_segments + c.lit_classes;
        assert!(shaded > 500 && decided > 1000, "{shaded} points, {c:?}");
        assert_eq!(eye.is_some(), c.lit_classes > c.parity_segments, "{c:?}");
        assert!(
            inside > 100 && outside > 1000,
            "{inside} inside, {outside} outside"
        );
    }
}

/// Shaded points on the ground exactly along the standing box's base edges
/// and corners: the offset origin of their parity segments lies exactly on
/// the box's side faces. They are the first to reach the light points
/// around them, so a parity decided from there would be cached for every
/// later shaded point.
#[test]
fn inside_bit_from_shaded_points_in_contact_with_another_solid() {
    let contact = |solids: &[Solid]| {
        let b = Aabb::from_points(solids[1].tris.iter().flatten().copied());
        let mut pts = Vec::new();
        for k in 0..=64 {
            let f = k as f32 / 64.0;
            let x = b.min.x + f * b.extent().x;
            let z = b.min.z + f * b.extent().z;
            for p in [
                Vec3::new(b.min.x, 0.0, z),
                Vec3::new(b.max.x, 0.0, z),
                Vec3::new(x, 0.0, b.min.z),
                Vec3::new(x, 0.0, b.max.z),
            ] {
                pts.push(ShadePoint {
                    p,
                    n: Vec3::Y,
                    prim: 0,
                });
            }
        }
        pts
    };
    let (audit, shaded, c) = classify(solids, |d| d >= -1e-6, &contact, None);
    let (inside, outside, failures) = (audit.inside, audit.outside, audit.failures);
    eprintln!("{shaded} shaded points, {inside} inside, {outside} outside, {c:?}");
    assert_no_misclassified(&failures);
    assert!(c.ambiguous_parity > 50, "{c:?}");
    assert!(
        inside > 100 && outside > 1000,
        "{inside} inside, {outside} outside"
    );
}

/// The ground and a box leaning on one of its edges, which lies on the
/// ground: its faces meet the floor at 30 and 60 degrees.
fn leaning_solids(_: &Lattice) -> Vec<Solid> {
    let (s, c) = (0.5f32, 0.75f32.sqrt());
    let lean = move |v: Vec3| Vec3::new(0.2 + c * v.x - s * v.y, s * v.x + c * v.y, 0.3 + v.z);
    vec![
        Solid::convex(
            "ground",
            box_mesh(Vec3::new(-2.0, -0.3, -2.0), Vec3::new(2.0, 0.0, 2.0)),
        ),
        Solid::convex(
            "leaning box",
            mapped_box(Vec3::new(0.0, 0.0, -0.5), Vec3::new(0.6, 0.4, 0.5), lean),
        ),
    ]
}

/// Floor points in the wedges under a leaning box, 2e-7 to 2e-5 from
/// the edge it rests on: their offset origins lie inside the box, farther
/// from its faces than the origin's rounding gap, so only the step from
/// the point to its origin tells. Every light point classified from them
/// must still be right (they are visible: the wedge is open to the side).
#[test]
fn inside_bit_from_shaded_points_whose_offset_origin_is_inside_a_leaning_box() {
    let wedge = |_: &[Solid]| {
        let mut pts = Vec::new();
        for k in 0..=16 {
            let z = -0.1 + 0.05 * k as f32;
            for d in [2e-7f32, 5e-7, 1e-6, 3e-6, 5e-6, 8e-6, 1.2e-5, 1.6e-5, 2e-5] {
                for x in [0.2 + d, 0.2 - d] {
                    pts.push(ShadePoint {
                        p: Vec3::new(x, 0.0, z),
                        n: Vec3::Y,
                        prim: 0,
                    });
                }
            }
        }
        pts
    };
    let (audit, shaded, c) = classify(leaning_solids, |_| true, &wedge, None);
    let (inside, outside, failures) = (audit.inside, audit.outside, audit.failures);
    eprintln!("{shaded} shaded points, {inside} inside, {outside} outside, {c:?}");
    assert_no_misclassified(&failures);
    assert!(c.ambiguous_parity > 20, "{c:?}");
    assert!(
        inside > 20 && outside > 500,
        "{inside} inside, {outside} outside"
    );
}

/// Solids sunk into each other, as models built from overlapping parts
/// are: a cross of two beams on the ground (one tilted about the vertical),
/// and a post through the ground slab. Light points in an overlap are
/// inside two closed surfaces, so their parity over all closed triangles
/// is even; ground points next to the cross reach them.
fn interpenetrating_solids(_: &Lattice) -> Vec<Solid> {
    let turn = glam::Quat::from_rotation_y(0.4);
    let centre = Vec3::new(-0.8, 0.0, -0.8);
    vec![
        Solid::convex(
            "ground",
            box_mesh(Vec3::new(-2.0, -0.3, -2.0), Vec3::new(2.0, 0.0, 2.0)),
        ),
        Solid::convex(
            "beam along x",
            box_mesh(Vec3::new(-1.5, 0.0, -1.05), Vec3::new(-0.1, 0.7, -0.55)),
        ),
        Solid::convex(
            "beam along z, turned",
            mapped_box(
                Vec3::new(-0.25, 0.0, -0.7),
                Vec3::new(0.25, 0.7, 0.7),
                |v| centre + turn * v,
            ),
        ),
        Solid::convex(
            "post through the ground",
            box_mesh(Vec3::new(0.6, -0.25, 0.6), Vec3::new(1.0, 0.8, 1.0)),
        ),
    ]
}

/// Every light point `ct` classifies among interpenetrating solids agrees
/// with the closed form (inside when inside any solid), those inside two
/// solids included: parity is taken per closed shell. Over all closed
/// triangles at once they came out outside, and the ground next to the
/// cross took dark points from inside it into its sets.
#[test]
fn inside_bit_among_interpenetrating_solids_is_right() {
    for eye in [None, Some(Vec3::new(0.5, 3.0, 2.5))] {
        let (a, shaded, c) = classify(interpenetrating_solids, |d| d > 1e-8, &|_| Vec::new(), eye);
        eprintln!(
            "{shaded} shaded points, {} inside ({} in two), {c:?}",
            a.inside, a.in_two
        );
        assert_no_misclassified(&a.failures);
        assert!(
            a.in_two > 10,
            "{} classified points inside two solids",
            a.in_two
        );
        assert!(a.outside > 1000, "{} outside", a.outside);
    }
}

/// The ground and the square tube of [`bow_tie_tube`]: one connected
/// closed surface whose diagonals pass through each other, so the column
/// where they cross is wound twice. Its pieces are the segments' convex
/// prisms.
fn self_crossing_tube(_: &Lattice) -> Vec<Solid> {
    let (tube, pieces) = bow_tie_tube();
    vec![
        Solid::convex(
            "ground",
            box_mesh(Vec3::new(-2.0, -0.3, -2.0), Vec3::new(2.0, 0.0, 2.0)),
        ),
        Solid {
            name: "self-crossing tube",
            tris: tube,
            pieces,
        },
    ]
}

/// Every light point `ct` classifies around a closed surface that passes
/// through itself agrees with the closed form, those the surface winds
/// around twice included: the crossings are signed, so the winding number
/// there is 2, where parity was even and called them outside.
#[test]
fn inside_bit_where_one_surface_passes_through_itself_is_right() {
    assert_eq!(
        geometry::shells(&bow_tie_tube().0).iter().max(),
        Some(&0),
        "the tube is one shell"
    );
    for eye in [None, Some(Vec3::new(0.5, 3.0, 2.5))] {
        let (a, shaded, c) = classify(self_crossing_tube, |d| d > 1e-8, &|_| Vec::new(), eye);
        eprintln!(
            "{shaded} shaded points, {} inside ({} in two), {c:?}",
            a.inside, a.in_two
        );
        assert_no_misclassified(&a.failures);
        assert!(a.in_two > 10, "{} classified points wound twice", a.in_two);
        assert!(a.outside > 1000, "{} outside", a.outside);
    }
}

/// A small box resting on a large tilted slab near the origin: shaded
/// points on the box's faces a hair above the slab start their parity
/// segments closer to the slab than a segment from there can be told to
/// cross it or not (that rounding follows the slab's 100-unit corners, not
/// the small box's own offset), so they must take their classes from the
/// viewpoint. Every light point classified must agree with the closed form.
#[test]
fn inside_bit_from_small_objects_touching_a_large_tilted_slab() {
    let tilt = glam::Quat::from_rotation_z(0.3);
    let slab = Solid::convex(
        "slab",
        mapped_box(
            Vec3::new(-100.0, -1.0, -100.0),
            Vec3::new(100.0, 0.0, 100.0),
            |v| tilt * v,
        ),
    );
    // The box's base on the slab's top plane, its sides upright in the
    // slab's frame.
    let small = Solid::convex(
        "small box",
        mapped_box(
            Vec3::new(-0.05, 0.0, -0.05),
            Vec3::new(0.05, 0.1, 0.05),
            |v| tilt * v,
        ),
    );
    let tris: Vec<[Vec3; 3]> = slab.tris.iter().chain(&small.tris).copied().collect();
    let accel = build_accelerator(
        AccelKind::Nested,
        Triangles::new(tris.clone()),
        &AccelConfig::default(),
    )
    .expect("accel");
    let bounds = Aabb::new(Vec3::splat(-0.3), Vec3::splat(0.3));
    let vis = ct_light_mesh(accel.as_ref(), bounds, 60);
    // Points on the box's four side faces, 1e-7 to 1e-4 above the slab
    // (in the slab's frame), each with its own triangle.
    let first_small = slab.tris.len();
    let mut points = Vec::new();
    for (k, t) in small.tris.iter().enumerate() {
        let n = (t[1] - t[0]).cross(t[2] - t[0]).normalize();
        let up = tilt * Vec3::Y;
        if n.dot(up).abs() > 0.5 {
            continue;
        }
        for f in [0.1f32, 0.5, 0.9] {
            for h in [1e-7f32, 3e-7, 1e-6, 3e-6, 1e-5, 3e-5, 1e-4] {
                // A point of the face at height h in the slab's frame.
                let local = t.map(|v| tilt.inverse() * v);
                let (lo, hi) = local
                    .iter()
                    .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(a, b), &v| {
                        (a.min(v), b.max(v))
                    });
                let q = lo + (hi - lo) * Vec3::new(f, 0.0, f);
                let q = Vec3::new(q.x, h, q.z);
                points.push(ShadePoint {
                    p: tilt * q,
                    n,
                    prim: (first_small + k) as u32,
                });
            }
        }
    }
    assert!(points.len() > 50, "{}", points.len());
    let mut c = Counters::default();
    for sp in &points {
        let mut out = [0.0f32; 6];
        vis.visibility_all(sp, &mut out, &mut c);
        assert!(out.iter().all(|v| (0.0..=1.0).contains(v)), "{out:?}");
    }
    let audit = audit(vis.mesh(), &[slab, small]);
    let (inside, outside, failures) = (audit.inside, audit.outside, audit.failures);
    eprintln!("{inside} inside, {outside} outside, {c:?}");
    assert_no_misclassified(&failures);
    assert!(
        inside > 50 && outside > 50,
        "{inside} inside, {outside} outside"
    );
}

/// The classified light points of a light mesh against the solids.
struct Audit {
    inside: usize,
    outside: usize,
    /// Inside points that lie inside two or more solids.
    in_two: usize,
    /// The disagreements.
    failures: Vec<String>,
}

/// Compares every classified light point with the solids.
fn audit(mesh: &LightMesh, solids: &[Solid]) -> Audit {
    let l = mesh.lattice();
    let [nx, ny, nz] = l.dims();
    let (mut inside, mut outside, mut in_two, mut failures) = (0, 0, 0, Vec::new());
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                let class = mesh.point_state([i, j, k]).class;
                let want_inside = match class {
                    LocalClass::Inside => true,
                    LocalClass::Outside => false,
                    _ => continue,
                };
                let x = l.point([i, j, k]);
                let (d, name) = solids
                    .iter()
                    .map(|s| (s.signed_distance(x), s.name))
                    .fold((f64::INFINITY, ""), |a, b| if b.0 < a.0 { b } else { a });
                if want_inside {
                    inside += 1;
                    let within: usize = solids.iter().map(|s| s.pieces_holding(x)).sum();
                    in_two += usize::from(within >= 2);
                } else {
                    outside += 1;
                }
                if (d < 0.0) != want_inside {
                    failures.push(format!(
                        "light point {:?} at {x:?}: ct says {class:?}, signed distance {d:e} to {name}",
                        [i, j, k]
                    ));
                }
            }
        }
    }
    Audit {
        inside,
        outside,
        in_two,
        failures,
    }
}

// -------------------------------------------------------------- lights

const MARGIN_STEPS: f64 = 2.5;
/// h = 1/3 of a unit: the margin (2.5 r) leaves the inside of the 10-unit
/// occluder's shadow and most of the ground to check.
const SHADOW_CC: u32 = 120;
const SHADOW_SIZE: (u32, u32) = (80, 60);

/// A light about 60 units from the scene, in the direction of the far one.
const NEAR_LIGHT: Vec3 = Vec3::new(-40.0, 40.0, -12.0);

fn lmm_methods(cc: u32, ki: f32) -> Vec<(&'static str, Method)> {
    vec![
        ("rt", Method::Rt),
        ("lmm ct", lmm(cc, ki, LocalVisibility::Ct)),
        ("lmm ot", lmm(cc, ki, LocalVisibility::Ot)),
        ("lmm ct templates", lmm_t(cc, ki, LocalVisibility::Ct, 8)),
    ]
}

/// The margin from the shadow boundary beyond which LMM must equal the
/// hard shadow: a little over two radii (base units; the scene is 40 wide).
fn margin(cc: u32, ki: f32) -> f64 {
    MARGIN_STEPS * f64::from(ki.max(1.0)) * 40.0 / f64::from(cc)
}

/// A light a few hundred scene sizes away, far outside the lattice: the
/// shadow is still exact away from its boundary, for RT and every LMM mode.
#[test]
fn a_light_far_outside_the_lattice_casts_the_closed_form_shadow() {
    let s = ShadowScene::new(1.0, Vec3::ZERO, Vec3::new(-5000.0, 5000.0, -1500.0));
    let tmp = TempDir::new("far-light");
    for (name, method) in lmm_methods(SHADOW_CC, 2.0) {
        let (frame, _) = render_with(s.scene(SHADOW_SIZE), method, |j| {
            j.templates_dir = tmp.root().to_path_buf()
        });
        let (acne, leaks, checked) = shadow_errors(&s, &frame, margin(SHADOW_CC, 2.0));
        assert!(checked > 1500, "{name}: {checked}");
        assert_eq!(
            (acne, leaks),
            (0, 0),
            "{name}: acne and leaks over {checked} pixels"
        );
    }
}

/// A light inside a closed box: nothing outside the box is lit, by any
/// method (`ct` drops the light points inside the box, which see the light).
#[test]
fn a_light_inside_a_closed_box_lights_nothing_outside() {
    let make = || {
        scene(
            vec![
                Part::new(
                    "ground",
                    box_mesh(Vec3::new(-4.0, -0.3, -4.0), Vec3::new(4.0, 0.0, 4.0)),
                ),
                Part::new(
                    "lantern",
                    box_mesh(Vec3::new(-1.0, 0.5, -1.0), Vec3::new(1.0, 1.5, 1.0)),
                ),
            ],
            &[(Vec3::new(0.1, 1.0, -0.2), Vec3::splat(10.0))],
            CameraSpec {
                eye: Vec3::new(0.0, 6.0, 7.0),
                target: Vec3::new(0.0, 0.5, 0.0),
                up: Vec3::Y,
                vfov_deg: 50.0,
            },
            (48, 36),
        )
    };
    let tmp = TempDir::new("lantern");
    for (name, method) in lmm_methods(32, 2.0) {
        let (frame, _) = render_with(make(), method, |j| {
            j.templates_dir = tmp.root().to_path_buf()
        });
        let lit = frame.visibility.iter().filter(|&&v| v != 0.0).count();
        assert_eq!(lit, 0, "{name}: {lit} pixels see a light shut in a box");
        assert!(frame.pixels.iter().all(|p| p.is_finite()));
    }
}

/// A light exactly on the ground's top face: the ground is lit edge-on
/// (not at all); the occluder's faces that see it are lit; nothing is NaN.
#[test]
fn a_light_exactly_on_a_surface_lights_it_edge_on_only() {
    let s = ShadowScene::new(1.0, Vec3::ZERO, Vec3::new(12.0, 0.0, 9.0));
    let tmp = TempDir::new("light-on-surface");
    for (name, method) in lmm_methods(40, 2.0) {
        let scene = s.scene((64, 48));
        let cam = s.camera();
        let (frame, _) = render_with(scene, method, |j| {
            j.templates_dir = tmp.root().to_path_buf()
        });
        let camera =
            Camera::look_at(cam.eye, cam.target, cam.up, cam.vfov_deg, 64, 48).expect("camera");
        let mut ground = 0;
        for y in 0..48 {
            for x in 0..64 {
                let k = (y * 64 + x) as usize;
                assert!(frame.pixels[k].is_finite(), "{name}: pixel ({x}, {y})");
                if matches!(
                    s.seen(&camera, x, y, 0.01),
                    lightmesh_tests::robust::Seen::Ground { .. }
                ) {
                    ground += 1;
                    assert_eq!(
                        frame.visibility[k], 0.0,
                        "{name}: ground pixel ({x}, {y}) lit"
                    );
                }
            }
        }
        assert!(ground > 1000, "{name}: {ground}");
        // The occluder's +z side faces both the camera and the light.
        let lit = frame.visibility.iter().filter(|&&v| v > 0.5).count();
        assert!(
            lit > 5,
            "{name}: only {lit} pixels lit by the light on the ground"
        );
    }
}

/// A light 1e-20 above a surface point that the centre pixel sees: d^2 is
/// a subnormal, not 0, and I / d^2 overflows; the pixel must stay finite.
#[test]
fn a_light_touching_a_surface_gives_finite_pixels() {
    // Ground vertices at the origin; the centre pixel of an odd-sized image
    // looking straight down hits (0, 0, 0) exactly.
    let ground = vec![
        [
            Vec3::ZERO,
            Vec3::new(0.0, 0.0, 2.0),
            Vec3::new(2.0, 0.0, 0.0),
        ],
        [
            Vec3::ZERO,
            Vec3::new(2.0, 0.0, 0.0),
            Vec3::new(0.0, 0.0, -2.0),
        ],
        [
            Vec3::ZERO,
            Vec3::new(0.0, 0.0, -2.0),
            Vec3::new(-2.0, 0.0, 0.0),
        ],
        [
            Vec3::ZERO,
            Vec3::new(-2.0, 0.0, 0.0),
            Vec3::new(0.0, 0.0, 2.0),
        ],
    ];
    let s = scene(
        vec![Part::new("ground", ground)],
        &[(Vec3::new(0.0, 1e-20, 0.0), Vec3::splat(1.0))],
        CameraSpec {
            eye: Vec3::new(0.0, 3.0, 0.0),
            target: Vec3::ZERO,
            up: Vec3::Z,
            vfov_deg: 40.0,
        },
        (5, 5),
    );
    let (frame, _) = render(s, Method::Rt);
    assert!(
        frame.pixels.iter().all(|p| p.is_finite()),
        "{:?}",
        frame.pixels[12]
    );
}

// ------------------------------------------------------ extreme kI and CC

/// kI = 0.4: most spheres hold no light point and fall back to an exact
/// ray; the shadow is still exact away from its boundary.
#[test]
fn ki_below_one_falls_back_to_exact_rays_and_stays_exact() {
    let s = ShadowScene::new(1.0, Vec3::ZERO, NEAR_LIGHT);
    let tmp = TempDir::new("small-ki");
    for (name, method) in lmm_methods(SHADOW_CC, 0.4).into_iter().skip(1) {
        let (frame, counts) = render_with(s.scene(SHADOW_SIZE), method, |j| {
            j.templates_dir = tmp.root().to_path_buf()
        });
        assert!(
            counts.visibility.empty_set_fallbacks > 100,
            "{name}: {counts:?}"
        );
        let (acne, leaks, checked) = shadow_errors(&s, &frame, margin(SHADOW_CC, 0.4));
        assert!(checked > 1500, "{name}: {checked}");
        assert_eq!((acne, leaks), (0, 0), "{name}");
    }
}

fn ground_only() -> Scene {
    scene(
        vec![Part::new(
            "ground",
            box_mesh(Vec3::new(-20.0, -2.0, -20.0), Vec3::new(20.0, 0.0, 20.0)),
        )],
        &[(Vec3::new(3.0, 30.0, 2.0), Vec3::splat(1000.0))],
        ShadowScene::new(1.0, Vec3::ZERO, Vec3::ZERO).camera(),
        (32, 24),
    )
}

/// kI = 16 (the largest accepted: the sphere spans the whole scene) and
/// CC = 1 (one step across the scene): an unoccluded ground is lit exactly
/// everywhere, with and without templates (the same visibility as RT, pixel
/// for pixel: 1 on the ground, 0 on the background); with an occluder every
/// value is a fraction in [0, 1]. (`ot` at kI = 16 would cast ~8000
/// scene-long short rays per pixel; it is left out there.)
#[test]
fn extreme_ki_and_cc_keep_an_unoccluded_ground_fully_lit() {
    let tmp = TempDir::new("extreme");
    let modes = |big: bool| {
        if big {
            vec![LocalVisibility::None, LocalVisibility::Ct]
        } else {
            LocalVisibility::ALL.to_vec()
        }
    };
    let (exact, _) = render(ground_only(), Method::Rt);
    let lit = exact.visibility.iter().filter(|&&v| v == 1.0).count();
    assert!(lit > 200, "{lit} ground pixels");
    for (cc, ki) in [(8, lightmesh_core::MAX_KI), (2, 16.0), (1, 2.0), (1, 0.5)] {
        for mode in modes(ki > 4.0) {
            for method in [lmm(cc, ki, mode), lmm_t(cc, ki, mode, 4)] {
                let (frame, _) = render_with(ground_only(), method, |j| {
                    j.templates_dir = tmp.root().to_path_buf()
                });
                let wrong = frame
                    .visibility
                    .iter()
                    .zip(&exact.visibility)
                    .filter(|(a, b)| a != b)
                    .count();
                assert_eq!(
                    wrong, 0,
                    "cc {cc} ki {ki} {mode}: {wrong} pixels differ from RT"
                );
                let s = ShadowScene::new(1.0, Vec3::ZERO, NEAR_LIGHT);
                let (frame, _) = render_with(s.scene((32, 24)), method, |j| {
                    j.templates_dir = tmp.root().to_path_buf()
                });
                assert!(frame.visibility.iter().all(|v| (0.0..=1.0).contains(v)));
                assert!(frame.pixels.iter().all(|p| p.is_finite()));
            }
        }
    }
}

/// A prism whose sloped face is the plane y = x, at round coordinates on a
/// ground slab, seen face on, every pixel more than r from the face's
/// edges and lit by the one light. One lattice shift for all three axes
/// cancels along x - y, so a whole plane of light points lay on that face
/// (within 4e-8), their own face shadowed some of them by rounding, and
/// the face came out striped (visibility down to 0.73 under `ct` and `ot`,
/// found by a review). With a shift per axis no light point lies on it,
/// and every mode gives exactly RT's 1 there. The occluder proof is off:
/// it would prove the convex prism unoccluded and hide the face's sets.
#[test]
fn a_45_degree_ramp_at_round_coordinates_is_lit_evenly() {
    let tmp = TempDir::new("ramp");
    let prism = {
        let [a, b, c] = [
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
        ];
        let (n, f) = (Vec3::new(0.0, 0.0, -1.0), Vec3::new(0.0, 0.0, 1.0));
        let mut t = vec![[a + n, c + n, b + n], [a + f, b + f, c + f]];
        t.extend(quad(a + n, b + n, b + f, a + f));
        t.extend(quad(b + n, c + n, c + f, b + f));
        t.extend(quad(a + n, a + f, c + f, c + n));
        t
    };
    let ramp = || {
        scene(
            vec![
                Part::new(
                    "ground",
                    box_mesh(Vec3::new(-5.0, -0.5, -5.0), Vec3::new(5.0, 0.0, 5.0)),
                ),
                Part::new("prism", prism.clone()),
            ],
            &[(Vec3::new(-2.0, 5.0, 1.0), Vec3::splat(10.0))],
            CameraSpec {
                eye: Vec3::new(-1.5, 2.5, 0.0),
                target: Vec3::new(0.5, 0.5, 0.0),
                up: Vec3::Y,
                vfov_deg: 12.0,
            },
            (32, 32),
        )
    };
    assert!(ramp().objects.iter().all(|o| o.closed.is_closed()));
    let (exact, _) = render(ramp(), Method::Rt);
    assert!(
        exact.visibility.iter().all(|&v| v == 1.0),
        "RT: the face is lit"
    );
    for mode in LocalVisibility::ALL {
        for boundary_first in [false, true] {
            let Method::Lmm(mut p) = lmm_t(100, 2.0, mode, 16) else {
                unreachable!("lmm_t makes LMM")
            };
            p.boundary_first = boundary_first;
            let (frame, _) = render_with(ramp(), Method::Lmm(p), |j| {
                j.templates_dir = tmp.root().to_path_buf();
                j.effects.no_occluder_proof = true;
            });
            let darkest = frame.visibility.iter().copied().fold(1.0f32, f32::min);
            assert_eq!(darkest, 1.0, "{mode}, boundary-first {boundary_first}");
        }
    }
}
