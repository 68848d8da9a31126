//! Every model file of the shared test data loads, with the triangle count,
//! bounding box and closedness its LICENSES.md lists.
//!
//! The directory is listed at run time, so a model file added there without
//! an entry in `EXPECTED` fails the test. `gltf/malformed` and `obj/malformed`
//! are covered by malformed.rs.

use std::path::{Path, PathBuf};

use geometry::{check_closed, Vec3};
use shading::{load_scene, Scene};

/// The shared scene data, or `None` (with a note) when it is not there.
fn shared_scenes() -> Option<PathBuf> {
    let dir = std::env::var_os("LIGHTMESH_SHARED_SCENES")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/scenes"));
    if dir.is_dir() {
        Some(dir)
    } else {
        eprintln!("skipped: shared scenes not found at {}", dir.display());
        None
    }
}

struct Expect {
    path: &'static str,
    triangles: usize,
    /// Whole file watertight (LICENSES.md "Closed"), where it has triangles.
    closed: Option<bool>,
    /// Min and max over the vertices faces use.
    bbox: Option<([f32; 3], [f32; 3])>,
}

const fn e(
    path: &'static str,
    triangles: usize,
    closed: Option<bool>,
    bbox: Option<([f32; 3], [f32; 3])>,
) -> Expect {
    Expect {
        path,
        triangles,
        closed,
        bbox,
    }
}

const CORNELL_BOX: ([f32; 3], [f32; 3]) = ([0.0, 0.0, 0.0], [556.0, 548.8, 559.2]);
const SPOT_BOX: ([f32; 3], [f32; 3]) = ([-0.4716, -0.7368, -0.6689], [0.4716, 0.9536, 1.049]);
const UNIT_BOX: ([f32; 3], [f32; 3]) = ([-0.5; 3], [0.5; 3]);

/// Triangle counts, closedness and the model bounding boxes are LICENSES.md's.
/// The edge cases' bounding boxes are not listed there; they were computed
/// from the files' `v` and `f` records by a separate script.
const EXPECTED: &[Expect] = &[
    e(
        "obj/cornell_box/cornell_box.obj",
        36,
        Some(false),
        Some(CORNELL_BOX),
    ),
    e(
        "obj/spot/spot_triangulated.obj",
        5856,
        Some(true),
        Some(SPOT_BOX),
    ),
    e(
        "obj/spot/spot_quadrangulated.obj",
        5856,
        Some(true),
        Some(SPOT_BOX),
    ),
    e(
        "obj/stanford_bunny/stanford-bunny.obj",
        69451,
        Some(false),
        Some(([-0.09469, 0.03299, -0.06187], [0.06101, 0.1873, 0.0588])),
    ),
    e(
        "obj/utah_teapot/teapot.obj",
        6320,
        Some(false),
        Some(([-3.0, 0.0, -2.0], [3.434, 3.15, 2.0])),
    ),
    e(
        "obj/lowpoly_city/lowpoly_city.obj",
        16636,
        Some(false),
        Some(([-61.5, 0.0, -60.5], [61.5, 83.0, 60.5])),
    ),
    e(
        "obj/edge_cases/quad.obj",
        5,
        Some(false),
        Some(([0.0; 3], [1.0, 1.0, 0.0])),
    ),
    e("obj/edge_cases/lines.obj", 0, None, None),
    e(
        "obj/edge_cases/missing_material_file.obj",
        36,
        Some(false),
        Some(CORNELL_BOX),
    ),
    e(
        "obj/edge_cases/no_material.obj",
        36,
        Some(false),
        Some(CORNELL_BOX),
    ),
    // LICENSES.md counts 14 by fanning; the 5-gon repeats a corner
    // (vertices 19 and 20 coincide), so it is a quad: 2 triangles, not 3.
    e(
        "obj/edge_cases/issue-319-002.obj",
        13,
        Some(false),
        Some(([8210.714, 6376.385, 9.139], [8233.45, 6406.934, 55.852])),
    ),
    e(
        "obj/edge_cases/concave_polygon.obj",
        64,
        Some(false),
        Some(([-1.146, 1.6575, 1.6055], [-1.146, 3.1425, 3.0905])),
    ),
    e(
        "obj/edge_cases/issue-295-trianguation-failure.obj",
        28,
        Some(true),
        Some(([14678.0, 0.0, 9605.0], [14679.0, 1.0, 9608.0])),
    ),
    e(
        "obj/edge_cases/catmark_torus_creases0.obj",
        64,
        Some(true),
        Some((
            [-1.25052, -1.25052, -0.353553],
            [1.25052, 1.25052, 0.353553],
        )),
    ),
    e(
        "obj/edge_cases/issue-162-smoothing-group.obj",
        12,
        Some(true),
        Some(UNIT_BOX),
    ),
    e(
        "obj/edge_cases/issue-161-inconsistent-f.obj",
        12,
        Some(true),
        Some(UNIT_BOX),
    ),
    e(
        "obj/edge_cases/cube-vertexcol.obj",
        12,
        Some(true),
        Some(([0.0; 3], [2.0; 3])),
    ),
    e("obj/edge_cases/points-prim.obj", 0, None, None),
    e("obj/edge_cases/line-prim.obj", 0, None, None),
    e(
        "obj/edge_cases/testmixed.obj",
        12,
        Some(true),
        Some(UNIT_BOX),
    ),
    e(
        "obj/edge_cases/box_without_lineending.obj",
        12,
        Some(true),
        Some(UNIT_BOX),
    ),
    e("gltf/Box/glTF/Box.gltf", 12, Some(true), Some(UNIT_BOX)),
    e(
        "gltf/Box/glTF-Binary/Box.glb",
        12,
        Some(true),
        Some(UNIT_BOX),
    ),
    e(
        "gltf/Box/glTF-Embedded/Box.gltf",
        12,
        Some(true),
        Some(UNIT_BOX),
    ),
    e(
        "gltf/BoxTextured/glTF/BoxTextured.gltf",
        12,
        Some(true),
        Some(UNIT_BOX),
    ),
    e(
        "gltf/BoxTextured/glTF-Binary/BoxTextured.glb",
        12,
        Some(true),
        Some(UNIT_BOX),
    ),
    e(
        "gltf/SimpleMeshes/glTF/SimpleMeshes.gltf",
        2,
        Some(false),
        Some(([0.0; 3], [2.0, 1.0, 0.0])),
    ),
    e(
        "gltf/SimpleMeshes/glTF-Embedded/SimpleMeshes.gltf",
        2,
        Some(false),
        Some(([0.0; 3], [2.0, 1.0, 0.0])),
    ),
    e(
        "gltf/SimpleSparseAccessor/glTF/SimpleSparseAccessor.gltf",
        12,
        Some(false),
        Some(([0.0; 3], [6.0, 4.0, 0.0])),
    ),
    e(
        "gltf/SimpleSparseAccessor/glTF-Embedded/SimpleSparseAccessor.gltf",
        12,
        Some(false),
        Some(([0.0; 3], [6.0, 4.0, 0.0])),
    ),
    e(
        "gltf/MeshPrimitiveModes/glTF/MeshPrimitiveModes.gltf",
        16,
        Some(false),
        Some(([-2.866, -4.0, 0.0], [2.866, -2.0, 0.0])),
    ),
    e(
        "gltf/MultipleScenes/glTF/MultipleScenes.gltf",
        2,
        Some(false),
        Some(([0.0; 3], [1.0, 1.0, 0.0])),
    ),
    e(
        "gltf/TriangleWithoutIndices/glTF/TriangleWithoutIndices.gltf",
        1,
        Some(false),
        Some(([0.0; 3], [1.0, 1.0, 0.0])),
    ),
];

fn is_model(p: &Path) -> bool {
    matches!(
        p.extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase)
            .as_deref(),
        Some("obj" | "gltf" | "glb")
    )
}

/// Model files under `dir`, relative to `root`, with `/` separators.
fn list_models(root: &Path, dir: &Path, out: &mut Vec<String>) {
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.expect("directory entry").path())
        .collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            if p.file_name().is_some_and(|n| n == "malformed") {
                continue;
            }
            list_models(root, &p, out);
        } else if is_model(&p) {
            let rel = p.strip_prefix(root).expect("under root");
            out.push(
                rel.components()
                    .map(|c| c.as_os_str().to_string_lossy())
                    .collect::<Vec<_>>()
                    .join("/"),
            );
        }
    }
}

/// The invariants `Scene` promises.
fn check_invariants(s: &Scene) {
    let n = s.triangles.len();
    assert!(
        s.triangles
            .as_slice()
            .iter()
            .flatten()
            .all(|p| p.is_finite()),
        "non-finite coordinate"
    );
    assert_eq!(s.material_of.len(), n);
    assert_eq!(s.object_of.len(), n);
    assert!(s
        .material_of
        .iter()
        .all(|&m| (m as usize) < s.materials.len()));
    if let Some(normals) = &s.normals {
        assert_eq!(normals.len(), n);
        assert!(normals
            .iter()
            .flatten()
            .all(|v| v.is_finite() && (v.length() - 1.0).abs() < 1e-3));
    }
    let mut next = 0;
    for (i, o) in s.objects.iter().enumerate() {
        assert_eq!(
            o.triangles.start, next,
            "objects must partition the triangles in order"
        );
        assert!(
            o.triangles.end > o.triangles.start,
            "empty object {}",
            o.name
        );
        assert!(
            s.object_of[o.triangles.start as usize..o.triangles.end as usize]
                .iter()
                .all(|&k| k as usize == i)
        );
        assert_eq!(
            o.closed,
            check_closed(
                &s.triangles.as_slice()[o.triangles.start as usize..o.triangles.end as usize]
            )
        );
        next = o.triangles.end;
    }
    assert_eq!(next as usize, n);
}

fn assert_bbox(path: &str, s: &Scene, (min, max): ([f32; 3], [f32; 3])) {
    let b = s.bounds();
    let (min, max) = (Vec3::from(min), Vec3::from(max));
    // LICENSES.md gives four significant digits.
    let tol =
        (max - min).max_element().max(1.0) * 2e-4 + max.abs().max(min.abs()).max_element() * 1e-4;
    assert!(
        (b.min - min).abs().max_element() <= tol && (b.max - max).abs().max_element() <= tol,
        "{path}: bounds {:?}..{:?}, expected {min:?}..{max:?}",
        b.min,
        b.max
    );
}

#[test]
fn every_shared_model_loads_with_the_listed_counts_bounds_and_closedness() {
    let Some(root) = shared_scenes() else { return };
    let mut files = Vec::new();
    for top in ["obj", "gltf"] {
        list_models(&root, &root.join(top), &mut files);
    }
    let missing: Vec<&String> = files
        .iter()
        .filter(|f| !EXPECTED.iter().any(|x| x.path == f.as_str()))
        .collect();
    assert!(
        missing.is_empty(),
        "model files without an entry in EXPECTED: {missing:?}"
    );
    let stale: Vec<&str> = EXPECTED
        .iter()
        .map(|x| x.path)
        .filter(|p| !files.iter().any(|f| f == p))
        .collect();
    assert!(
        stale.is_empty(),
        "EXPECTED names files that are not there: {stale:?}"
    );

    for x in EXPECTED {
        let scene = load_scene(&root.join(x.path)).unwrap_or_else(|e| panic!("{}: {e}", x.path));
        check_invariants(&scene);
        assert_eq!(
            scene.triangles.len(),
            x.triangles,
            "{}: triangle count ({:?})",
            x.path,
            scene.warnings
        );
        if let Some(bbox) = x.bbox {
            assert_bbox(x.path, &scene, bbox);
        }
        if let Some(closed) = x.closed {
            let whole = check_closed(scene.triangles.as_slice());
            assert_eq!(whole.is_closed(), closed, "{}: closed {whole:?}", x.path);
        }
    }
}

fn load_shared(root: &Path, rel: &str) -> Scene {
    load_scene(&root.join(rel)).unwrap_or_else(|e| panic!("{rel}: {e}"))
}

fn has_warning(s: &Scene, needle: &str) -> bool {
    s.warnings.iter().any(|w| w.contains(needle))
}

/// Reads the one polygon of concave_polygon.obj with a parser of its own.
fn concave_polygon(path: &Path) -> Vec<Vec3> {
    let text = std::fs::read_to_string(path).expect("readable");
    let mut v = Vec::new();
    let mut face = Vec::new();
    let num = |s: &str| s.parse::<f32>().expect("a number");
    let index = |c: &str| {
        c.split('/')
            .next()
            .and_then(|s| s.parse::<usize>().ok())
            .expect("an index")
    };
    for line in text.lines() {
        let w: Vec<&str> = line.split_whitespace().collect();
        match w.first() {
            Some(&"v") => v.push(Vec3::new(num(w[1]), num(w[2]), num(w[3]))),
            Some(&"f") if w.len() > 10 => face = w[1..].iter().map(|c| index(c) - 1).collect(),
            _ => {}
        }
    }
    face.iter().map(|&i| v[i]).collect()
}

/// Fan triangulation of this face overlaps itself and covers area outside
/// it; ours must cover exactly the polygon: its vector area (the shoelace
/// formula in its plane) and the unsigned sum agree.
#[test]
fn concave_polygon_keeps_its_area() {
    let Some(root) = shared_scenes() else { return };
    let path = root.join("obj/edge_cases/concave_polygon.obj");
    let poly = concave_polygon(&path);
    assert_eq!(poly.len(), 66);
    let n = poly.len();
    let vector_area = (0..n)
        .map(|i| poly[i].as_dvec3().cross(poly[(i + 1) % n].as_dvec3()))
        .sum::<glam::DVec3>()
        * 0.5;
    let expected = vector_area.length();
    let scene = load_scene(&path).expect("loads");
    // The polygon is the file's only face with more than four corners; the
    // triangles inside its plane x = -1.146 are its triangulation.
    let tris: Vec<&[Vec3; 3]> = scene
        .triangles
        .as_slice()
        .iter()
        .filter(|t| t.iter().all(|p| (p.x - poly[0].x).abs() < 1e-6))
        .collect();
    assert_eq!(tris.len(), 64);
    let unsigned: f64 = tris
        .iter()
        .map(|t| {
            (t[1].as_dvec3() - t[0].as_dvec3())
                .cross(t[2].as_dvec3() - t[0].as_dvec3())
                .length()
                * 0.5
        })
        .sum();
    let signed: glam::DVec3 = tris
        .iter()
        .map(|t| (t[1].as_dvec3() - t[0].as_dvec3()).cross(t[2].as_dvec3() - t[0].as_dvec3()) * 0.5)
        .sum();
    assert!(
        (unsigned - expected).abs() < 1e-4 * expected,
        "area {unsigned}, polygon {expected}"
    );
    assert!(
        (signed - vector_area).length() < 1e-4 * expected,
        "triangles keep the face's winding"
    );
}

#[test]
fn obj_details_objects_materials_and_warnings() {
    let Some(root) = shared_scenes() else { return };
    let cornell = load_shared(&root, "obj/cornell_box/cornell_box.obj");
    let names: Vec<&str> = cornell.objects.iter().map(|o| o.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "floor",
            "light",
            "ceiling",
            "back_wall",
            "green_wall",
            "red_wall",
            "short_block",
            "tall_block"
        ]
    );
    let mat = |s: &Scene, obj: &str| {
        let o = s.objects.iter().find(|o| o.name == obj).expect("object");
        s.materials[s.material_of[o.triangles.start as usize] as usize].clone()
    };
    assert_eq!(mat(&cornell, "red_wall").kd, Vec3::new(1.0, 0.0, 0.0));
    assert_eq!(mat(&cornell, "green_wall").name, "green");

    let missing = load_shared(&root, "obj/edge_cases/missing_material_file.obj");
    assert!(
        has_warning(&missing, "no material library defines"),
        "{:?}",
        missing.warnings
    );
    assert!(missing
        .material_of
        .iter()
        .all(|&m| missing.materials[m as usize].name == "default"));

    let lines = load_shared(&root, "obj/edge_cases/lines.obj");
    assert!(
        has_warning(&lines, "3 line records skipped"),
        "{:?}",
        lines.warnings
    );
    let mixed = load_shared(&root, "obj/edge_cases/testmixed.obj");
    assert!(
        has_warning(&mixed, "6 line records skipped"),
        "{:?}",
        mixed.warnings
    );
    assert!(
        has_warning(&mixed, "6 point records skipped"),
        "{:?}",
        mixed.warnings
    );

    // Normals present: kept and unit length; absent: None.
    assert!(
        load_shared(&root, "obj/edge_cases/issue-162-smoothing-group.obj")
            .normals
            .is_some()
    );
    assert!(load_shared(&root, "obj/spot/spot_triangulated.obj")
        .normals
        .is_none());
    let dup = load_shared(&root, "obj/edge_cases/issue-319-002.obj");
    assert!(dup.warnings.is_empty(), "{:?}", dup.warnings);
}
