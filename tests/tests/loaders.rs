//! Every model file of the shared test data loads, with the triangle count,
//! bounding box and closedness its LICENSES.md lists.
//!
//! The directory is listed at run time, so a model file added there without
//! an entry in `EXPECTED` fails the test. `gltf/malformed` and `obj/malformed`
//! are covered by malformed.rs.

use std::path::{Path, PathBuf};

use geometry::{check_closed, Vec3};
use glam::Mat4;
use lightmesh_tests::{shared_scenes, TempDir};
use shading::{load_scene, Scene};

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
    let Some(root) = shared_scenes("skipped") else {
        return;
    };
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
    let Some(root) = shared_scenes("skipped") else {
        return;
    };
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
    let Some(root) = shared_scenes("skipped") else {
        return;
    };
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

fn unit_normal(t: &[Vec3; 3]) -> Vec3 {
    (t[1] - t[0]).cross(t[2] - t[0]).normalize()
}

fn close(a: Vec3, b: Vec3) -> bool {
    (a - b).abs().max_element() < 1e-5
}

/// One triangle mesh used by three nodes of the default scene (scene 1):
/// under a translated parent with TRS scale, with a mirroring matrix, and
/// none in scene 0; plus a camera, point, spot and directional lights.
fn write_node_graph_gltf(tmp: &TempDir) -> PathBuf {
    let mut bin = Vec::new();
    for c in [0.0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0] {
        bin.extend(c.to_le_bytes());
    }
    for i in [0u32, 1, 2] {
        bin.extend(i.to_le_bytes());
    }
    tmp.write("graph.bin", &bin);
    let json = r#"{
  "asset": {"version": "2.0"},
  "extensionsUsed": ["KHR_lights_punctual"],
  "extensions": {"KHR_lights_punctual": {"lights": [
    {"type": "point", "color": [1.0, 0.5, 0.25], "intensity": 8.0},
    {"type": "spot", "intensity": 2.0, "spot": {}},
    {"type": "directional", "intensity": 3.0}
  ]}},
  "buffers": [{"uri": "graph.bin", "byteLength": 48}],
  "bufferViews": [
    {"buffer": 0, "byteOffset": 0, "byteLength": 36},
    {"buffer": 0, "byteOffset": 36, "byteLength": 12}
  ],
  "accessors": [
    {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 0]},
    {"bufferView": 1, "componentType": 5125, "count": 3, "type": "SCALAR"}
  ],
  "meshes": [{"name": "tri", "primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
  "cameras": [{"type": "perspective", "perspective": {"yfov": 0.5, "znear": 0.1}}],
  "nodes": [
    {"name": "parent", "translation": [10, 0, 0], "children": [1]},
    {"name": "scaled", "scale": [2, 2, 2], "mesh": 0},
    {"name": "mirrored", "matrix": [-1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 5, 1], "mesh": 0},
    {"name": "cam", "translation": [0, 0, 10], "rotation": [0, 0.70710678, 0, 0.70710678], "camera": 0},
    {"name": "lamp", "translation": [1, 2, 3], "extensions": {"KHR_lights_punctual": {"light": 0}}},
    {"name": "cone", "translation": [0, 5, 0], "extensions": {"KHR_lights_punctual": {"light": 1}}},
    {"name": "sun", "extensions": {"KHR_lights_punctual": {"light": 2}}},
    {"name": "elsewhere", "translation": [100, 100, 100], "mesh": 0}
  ],
  "scenes": [{"nodes": [7]}, {"nodes": [0, 2, 3, 4, 5, 6]}],
  "scene": 1
}"#;
    tmp.write("graph.gltf", json)
}

#[test]
fn gltf_node_graph_transforms_instances_camera_and_lights() {
    let tmp = TempDir::new("graph");
    let s = load_scene(&write_node_graph_gltf(&tmp)).expect("loads");
    check_invariants(&s);
    let names: Vec<&str> = s.objects.iter().map(|o| o.name.as_str()).collect();
    assert_eq!(
        names,
        ["scaled", "mirrored"],
        "default scene 1, one object per node instance"
    );
    let t = s.triangles.as_slice();
    assert_eq!(t.len(), 2);
    // Parent translation after the child's scale.
    assert!(close(t[0][0], Vec3::new(10.0, 0.0, 0.0)) && close(t[0][1], Vec3::new(12.0, 0.0, 0.0)));
    assert!(close(t[0][2], Vec3::new(10.0, 2.0, 0.0)));
    // The mirror keeps the vertices' places but reverses the winding, so
    // the face still points along +z like the source triangle.
    for p in [
        Vec3::new(0.0, 0.0, 5.0),
        Vec3::new(-1.0, 0.0, 5.0),
        Vec3::new(0.0, 1.0, 5.0),
    ] {
        assert!(
            t[1].iter().any(|&q| close(p, q)),
            "{p:?} missing from {:?}",
            t[1]
        );
    }
    assert!(close(unit_normal(&t[0]), Vec3::Z) && close(unit_normal(&t[1]), Vec3::Z));

    // Camera: node origin, looking down its -Z (turned 90 degrees about +Y).
    let cam = s.camera.expect("camera");
    assert!(close(cam.eye, Vec3::new(0.0, 0.0, 10.0)));
    assert!(close((cam.target - cam.eye).normalize(), Vec3::NEG_X));
    assert!(close(cam.up, Vec3::Y));
    assert!((cam.vfov_deg - 0.5f32.to_degrees()).abs() < 1e-4);

    // Point light: color * intensity; the spot down its node's -Z with
    // the extension's default cone (0 to pi/4); the sun's light travels
    // down its node's -Z too, so it lies towards +Z.
    assert_eq!(s.lights.len(), 3);
    assert!(close(s.lights[0].position, Vec3::new(1.0, 2.0, 3.0)));
    assert!(close(s.lights[0].intensity, Vec3::new(8.0, 4.0, 2.0)));
    assert!(s.lights[0].emission.is_everywhere());
    assert!(close(s.lights[1].position, Vec3::new(0.0, 5.0, 0.0)));
    assert!(close(s.lights[1].intensity, Vec3::splat(2.0)));
    let spot = s.lights[1].emission.spot().expect("a spot");
    assert!(close(spot.axis(), Vec3::NEG_Z));
    assert_eq!(spot.angles(), (0.0, std::f32::consts::FRAC_PI_4));
    assert!(
        s.warnings.iter().all(|w| !w.contains("spot")),
        "{:?}",
        s.warnings
    );
    assert!(close(s.lights[2].intensity, Vec3::splat(3.0)));
    assert!(close(
        s.lights[2].emission.toward().expect("directional"),
        Vec3::Z
    ));
    assert!(
        s.warnings.iter().all(|w| !w.contains("light")),
        "{:?}",
        s.warnings
    );

    // Through a scene file: the mesh's camera and lights move with it,
    // unless the scene file has its own.
    let p = tmp.write(
        "use.toml",
        "[[mesh]]\nfile = \"graph.gltf\"\ntranslate = [0, 0, 1]\n",
    );
    let s = load_scene(&p).expect("loads");
    assert!(close(
        s.camera.expect("camera").eye,
        Vec3::new(0.0, 0.0, 11.0)
    ));
    assert!(close(s.lights[0].position, Vec3::new(1.0, 2.0, 4.0)));
    assert!(
        s.warnings.iter().all(|w| w.starts_with("graph.gltf: ")),
        "{:?}",
        s.warnings
    );
    let p = tmp.write(
        "own.toml",
        "[camera]\neye = [0, 0, -3]\ntarget = [0, 0, 0]\n[[light]]\nposition = [9, 9, 9]\nintensity = 1\n\
         [[mesh]]\nfile = \"graph.gltf\"\n",
    );
    let s = load_scene(&p).expect("loads");
    assert!(close(
        s.camera.expect("camera").eye,
        Vec3::new(0.0, 0.0, -3.0)
    ));
    assert_eq!(s.lights.len(), 1);
    assert!(close(s.lights[0].position, Vec3::splat(9.0)));
}

const CUBE_OBJ: &str = "mtllib cube.mtl\no cube\nusemtl m1\n\
    v 0 0 0\nv 1 0 0\nv 1 0 1\nv 0 0 1\nv 0 1 0\nv 1 1 0\nv 1 1 1\nv 0 1 1\n\
    f 5 8 7 6\nf 1 2 3 4\nf 4 3 7 8\nf 2 1 5 6\nf 3 2 6 7\nf 1 4 8 5\n";

fn object<'a>(s: &'a Scene, name: &str) -> &'a shading::Object {
    s.objects
        .iter()
        .find(|o| o.name == name)
        .unwrap_or_else(|| panic!("no object {name}"))
}

fn object_bounds(s: &Scene, name: &str) -> (Vec3, Vec3) {
    let o = object(s, name);
    let pts = s.triangles.as_slice()[o.triangles.start as usize..o.triangles.end as usize]
        .iter()
        .flatten();
    pts.fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), &p| {
        (lo.min(p), hi.max(p))
    })
}

#[test]
fn scene_file_places_meshes_and_applies_materials_and_settings() {
    let tmp = TempDir::new("toml");
    tmp.write("cube.obj", CUBE_OBJ);
    tmp.write("cube.mtl", "newmtl m1\nKd 1 1 1\nKs 0.5 0.5 0.5\nNs 20\n");
    let p = tmp.write(
        "scene.toml",
        r#"
ambient = 0.25

[render]
width = 64
height = 32
spp = 2
max_depth = 2
background = [0.1, 0.2, 0.3]

[camera]
eye = [0, 0, 10]
target = [0, 0, 0]

[[light]]
position = [0, 5, 0]
intensity = [1, 2, 3]

[[mesh]]
file = "cube.obj"
name = "a"
scale = [2, 1, 1]
rotate = [0, 90, 0]
translate = [10, 0, 0]

[[mesh]]
file = "cube.obj"
name = "b"
scale = [-1, 1, 1]
material = "gold"

[[mesh]]
file = "cube.obj"
rotate = { axis = [0, 0, 1], angle = 90 }
translate = [0, -5, 0]

[[material]]
name = "m1"
kd = [0.1, 0.2, 0.3]

[[material]]
name = "gold"
kd = [0.8, 0.6, 0.2]
kr = 0.5
"#,
    );
    let s = load_scene(&p).expect("loads");
    check_invariants(&s);
    // Scale, then rotate (+90 degrees about Y maps x to -z), then translate.
    let (lo, hi) = object_bounds(&s, "a");
    assert!(
        close(lo, Vec3::new(10.0, 0.0, -2.0)) && close(hi, Vec3::new(11.0, 1.0, 0.0)),
        "{lo} {hi}"
    );
    let (lo, hi) = object_bounds(&s, "b");
    assert!(
        close(lo, Vec3::new(-1.0, 0.0, 0.0)) && close(hi, Vec3::new(0.0, 1.0, 1.0)),
        "{lo} {hi}"
    );
    // +90 degrees about Z maps x to y and y to -x.
    let (lo, hi) = object_bounds(&s, "cube");
    assert!(
        close(lo, Vec3::new(-1.0, -5.0, 0.0)) && close(hi, Vec3::new(0.0, -4.0, 1.0)),
        "{lo} {hi}"
    );
    // Every placement keeps the cube closed and facing outwards, the mirror
    // included.
    for o in &s.objects {
        assert!(o.closed.is_closed(), "{}: {:?}", o.name, o.closed);
        let tris = &s.triangles.as_slice()[o.triangles.start as usize..o.triangles.end as usize];
        let centre = tris.iter().flatten().copied().sum::<Vec3>() / (tris.len() * 3) as f32;
        for t in tris {
            let c = (t[0] + t[1] + t[2]) / 3.0;
            assert!(
                unit_normal(t).dot(c - centre) > 0.0,
                "{}: inward triangle {t:?}",
                o.name
            );
        }
    }
    let mat_of = |name: &str| {
        &s.materials[s.material_of[object(&s, name).triangles.start as usize] as usize]
    };
    let m1 = mat_of("a");
    assert_eq!(
        (m1.name.as_str(), m1.kd, m1.ks, m1.shininess),
        ("m1", Vec3::new(0.1, 0.2, 0.3), Vec3::splat(0.5), 20.0)
    );
    let gold = mat_of("b");
    assert_eq!(
        (gold.name.as_str(), gold.kd, gold.ks, gold.kr),
        (
            "gold",
            Vec3::new(0.8, 0.6, 0.2),
            Vec3::ZERO,
            Vec3::splat(0.5)
        )
    );
    assert_eq!(mat_of("cube").name, "m1");

    assert_eq!(
        (
            s.settings.width,
            s.settings.height,
            s.settings.spp,
            s.settings.max_depth
        ),
        (64, 32, 2, 2)
    );
    assert_eq!(s.settings.background, Vec3::new(0.1, 0.2, 0.3));
    assert_eq!(s.ambient, Vec3::splat(0.25));
    assert_eq!(s.lights[0].intensity, Vec3::new(1.0, 2.0, 3.0));
    assert_eq!(s.camera.expect("camera").eye, Vec3::new(0.0, 0.0, 10.0));
}

#[test]
fn shipped_scene_files_load() {
    let scenes = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes");
    for name in ["cornell.toml", "spot.toml", "box/Box.glb"] {
        let s = load_scene(&scenes.join(name)).unwrap_or_else(|e| panic!("{e}"));
        check_invariants(&s);
        assert!(!s.triangles.is_empty(), "{name}");
    }
    let cornell = load_scene(&scenes.join("cornell.toml")).expect("loads");
    assert_eq!(cornell.triangles.len(), 36);
    assert_eq!(cornell.lights.len(), 2);
    let spot = load_scene(&scenes.join("spot.toml")).expect("loads");
    assert!(spot.all_closed(), "the cow and its ground slab are solids");
    assert!(spot.bounds().min.y > -0.1 - 1e-4);
}

/// A glTF `STEM.gltf` whose buffer `STEM.bin` holds one triangle's three
/// f32 positions, `(0,0,0) (1,0,0) (0,1,0)`, as accessor 0; `rest` is the
/// rest of the top-level object (meshes, nodes, scenes, ...).
fn write_triangle_gltf(tmp: &TempDir, stem: &str, rest: &str) -> PathBuf {
    let bin: Vec<u8> = [0.0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]
        .iter()
        .flat_map(|c| c.to_le_bytes())
        .collect();
    tmp.write(&format!("{stem}.bin"), &bin);
    let json = format!(
        r#"{{
  "asset": {{"version": "2.0"}},
  "buffers": [{{"uri": "{stem}.bin", "byteLength": 36}}],
  "bufferViews": [{{"buffer": 0, "byteOffset": 0, "byteLength": 36}}],
  "accessors": [{{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 0]}}],
{rest}
}}"#
    );
    tmp.write(&format!("{stem}.gltf"), json)
}

/// A glTF camera far from the origin keeps its direction: its target is
/// not a unit step from an eye at 1e6, which f32 would round to 1/16.
#[test]
fn a_gltf_camera_far_from_the_origin_looks_where_its_node_points() {
    let tmp = TempDir::new("far-camera");
    // Rotated about y so that the camera's -z looks along (0.6, 0, -0.8).
    let half = (-0.6f64).asin() * -0.5;
    let rest = format!(
        r#"  "meshes": [{{"primitives": [{{"attributes": {{"POSITION": 0}}}}]}}],
  "cameras": [{{"type": "perspective", "perspective": {{"yfov": 0.5, "znear": 0.1}}}}],
  "nodes": [
    {{"mesh": 0}},
    {{"translation": [1e6, 0, 1e6], "rotation": [0, {s}, 0, {c}], "camera": 0}}
  ],
  "scenes": [{{"nodes": [0, 1]}}]"#,
        s = -half.sin(),
        c = half.cos()
    );
    let s = load_scene(&write_triangle_gltf(&tmp, "far", &rest)).expect("loads");
    let cam = s.camera.expect("camera");
    let dir = (cam.target - cam.eye).normalize();
    assert!(
        (dir - Vec3::new(0.6, 0.0, -0.8)).length() < 1e-4,
        "{dir} from {}",
        cam.eye
    );
}

/// OBJ allows `mtllib` after the first `usemtl`; the material still
/// applies (tobj resolves a `usemtl` when it reads it).
#[test]
fn an_obj_naming_its_library_after_its_first_usemtl_keeps_the_material() {
    let tmp = TempDir::new("late-mtllib");
    tmp.write("m.mtl", "newmtl red\nKd 1 0 0\n");
    for obj in [
        "usemtl red\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nmtllib m.mtl\n",
        "mtllib m.mtl\nusemtl red\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
    ] {
        let s = load_scene(&tmp.write("late.obj", obj)).expect("loads");
        let kd = s.materials[s.material_of[0] as usize].kd;
        assert_eq!(kd, Vec3::X, "{obj:?}: {:?}", s.warnings);
        assert!(s.warnings.is_empty(), "{obj:?}: {:?}", s.warnings);
    }
}

/// Glass and lamps render as opaque, unlit surfaces; the loaders say so
/// (glTF BLEND without a texture and emission, MTL `d`, `Tr` and `Ke`).
#[test]
fn transparent_and_emissive_materials_are_warned_about() {
    let tmp = TempDir::new("unrendered");
    let gltf = r#"  "materials": [
    {"alphaMode": "BLEND", "pbrMetallicRoughness": {"baseColorFactor": [1, 1, 1, 0.1]}},
    {"emissiveFactor": [1, 0.5, 0]},
    {}
  ],
  "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "material": 0}]}],
  "nodes": [{"mesh": 0}],
  "scenes": [{"nodes": [0]}]"#;
    tmp.write("m.mtl", "newmtl glass\nd 0.2\nnewmtl lamp\nKe 1 1 1\n");
    let obj = tmp.write(
        "m.obj",
        "mtllib m.mtl\nusemtl glass\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
    );
    // A BLEND material without a texture (glass) has no shape to cut out:
    // it renders opaque, as MTL's `d` does.
    for path in [write_triangle_gltf(&tmp, "m", gltf), obj] {
        let s = load_scene(&path).expect("loads");
        assert!(s.materials.iter().all(|m| m.cutout.is_none()));
        let w = s.warnings.join("\n");
        assert!(
            w.contains("1 materials are transparent"),
            "{}: {w}",
            path.display()
        );
        assert!(
            w.contains("1 materials are emissive"),
            "{}: {w}",
            path.display()
        );
    }
}

/// glTF 2.0 (3.7.2.1): a primitive without POSITION is skipped, with a
/// warning, and the file's other primitives load; a mesh of only such
/// primitives loads as nothing.
#[test]
fn gltf_primitives_without_positions_are_skipped() {
    let tmp = TempDir::new("no-position");
    let gltf = r#"  "meshes": [
    {"primitives": [{"attributes": {"NORMAL": 0}}, {"attributes": {"POSITION": 0}}]},
    {"primitives": [{"attributes": {"NORMAL": 0}}]}
  ],
  "nodes": [{"mesh": 0}, {"mesh": 1}],
  "scenes": [{"nodes": [0, 1]}]"#;
    let s = load_scene(&write_triangle_gltf(&tmp, "p", gltf)).expect("loads");
    assert_eq!(s.triangles.len(), 1);
    let w = s.warnings.join("\n");
    assert!(w.contains("2 primitives without POSITION skipped"), "{w}");
}

/// `STEM.gltf` with buffer `STEM.bin` holding `bin`; `rest` is the rest
/// of the top-level object (bufferViews, accessors, meshes, nodes, ...).
fn write_gltf(tmp: &TempDir, stem: &str, bin: &[u8], rest: &str) -> PathBuf {
    tmp.write(&format!("{stem}.bin"), bin);
    let json = format!(
        r#"{{
  "asset": {{"version": "2.0"}},
  "buffers": [{{"uri": "{stem}.bin", "byteLength": {}}}],
{rest}
}}"#,
        bin.len()
    );
    tmp.write(&format!("{stem}.gltf"), json)
}

fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|c| c.to_le_bytes()).collect()
}

/// A mesh is drawn in its default pose (glTF 2.0, 3.7.2.2 and 3.7.3):
/// a morph target at the node's default weight (which overrides the
/// mesh's), and a skinned mesh placed by its joints, blended by the
/// vertex weights, with the skinned node's own transform ignored. Both
/// were once drawn undeformed and by the node's transform, silently.
#[test]
fn gltf_meshes_take_their_default_pose_from_morph_weights_and_skins() {
    let tmp = TempDir::new("pose");
    let mut bin = f32_bytes(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]); // 0..36
    bin.extend(f32_bytes(&[10.0, 0.0, 0.0].repeat(3))); // 36..72: displacement
    bin.extend([0u8, 1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0]); // 72..84: joints
    bin.extend(f32_bytes(&[
        1.0, 0.0, 0.0, 0.0, 0.5, 0.5, 0.0, 0.0, 0.5, 0.5, 0.0, 0.0,
    ])); // 84..132
    bin.extend(f32_bytes(&Mat4::IDENTITY.to_cols_array().repeat(2))); // 132..260
    let rest = r#"  "bufferViews": [
    {"buffer": 0, "byteOffset": 0, "byteLength": 36},
    {"buffer": 0, "byteOffset": 36, "byteLength": 36},
    {"buffer": 0, "byteOffset": 72, "byteLength": 12},
    {"buffer": 0, "byteOffset": 84, "byteLength": 48},
    {"buffer": 0, "byteOffset": 132, "byteLength": 128}
  ],
  "accessors": [
    {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 0]},
    {"bufferView": 1, "componentType": 5126, "count": 3, "type": "VEC3", "min": [10, 0, 0], "max": [10, 0, 0]},
    {"bufferView": 2, "componentType": 5121, "count": 3, "type": "VEC4"},
    {"bufferView": 3, "componentType": 5126, "count": 3, "type": "VEC4"},
    {"bufferView": 4, "componentType": 5126, "count": 2, "type": "MAT4"}
  ],
  "meshes": [
    {"primitives": [{"attributes": {"POSITION": 0}, "targets": [{"POSITION": 1}]}], "weights": [0.25]},
    {"primitives": [{"attributes": {"POSITION": 0, "JOINTS_0": 2, "WEIGHTS_0": 3}}]}
  ],
  "skins": [{"joints": [2, 3], "inverseBindMatrices": 4}],
  "nodes": [
    {"name": "morphed", "mesh": 0, "weights": [0.5]},
    {"name": "skinned", "mesh": 1, "skin": 0, "translation": [100, 0, 0]},
    {"name": "j0", "translation": [0, 0, 5]},
    {"name": "j1", "translation": [0, 2, 0]}
  ],
  "scenes": [{"nodes": [0, 1, 2, 3]}]"#;
    let s = load_scene(&write_gltf(&tmp, "pose", &bin, rest)).expect("loads");
    let t = s.triangles.as_slice();
    assert_eq!(t.len(), 2);
    let expect = |tri: &[Vec3; 3], want: [Vec3; 3]| {
        for w in want {
            assert!(tri.iter().any(|&q| close(w, q)), "{w} missing from {tri:?}");
        }
    };
    // Morphed: +10 x at the node's weight 0.5 (the mesh says 0.25).
    expect(
        &t[0],
        [
            Vec3::new(5.0, 0.0, 0.0),
            Vec3::new(6.0, 0.0, 0.0),
            Vec3::new(5.0, 1.0, 0.0),
        ],
    );
    // Skinned: vertex 0 on joint 0 alone; vertices 1 and 2 half on each.
    expect(
        &t[1],
        [
            Vec3::new(0.0, 0.0, 5.0),
            Vec3::new(1.0, 1.0, 2.5),
            Vec3::new(0.0, 2.0, 2.5),
        ],
    );

    // Weights are divided by their sum (quantised ones often sum to less
    // than 1): vertex 0 at half weight on joint 0 lands where it did.
    let mut half = bin.clone();
    half[84..88].copy_from_slice(&0.5f32.to_le_bytes());
    let s = load_scene(&write_gltf(&tmp, "half", &half, rest)).expect("loads");
    expect(
        &s.triangles.as_slice()[1],
        [
            Vec3::new(0.0, 0.0, 5.0),
            Vec3::new(1.0, 1.0, 2.5),
            Vec3::new(0.0, 2.0, 2.5),
        ],
    );
    // A negative weight, and a vertex weighing nothing, are errors.
    let mut negative = bin.clone();
    negative[100..104].copy_from_slice(&(-0.5f32).to_le_bytes());
    let e = load_scene(&write_gltf(&tmp, "negative", &negative, rest)).expect_err("negative");
    assert!(e.to_string().contains("vertex 1 has weight -0.5"), "{e}");
    let mut weightless = bin.clone();
    weightless[84..88].copy_from_slice(&0.0f32.to_le_bytes());
    let e = load_scene(&write_gltf(&tmp, "weightless", &weightless, rest)).expect_err("no weight");
    assert!(e.to_string().contains("vertex 0 has no weight"), "{e}");
    // A vertex naming a joint the skin does not have is an error.
    let mut bad = bin.clone();
    bad[77] = 7;
    let e = load_scene(&write_gltf(&tmp, "badjoint", &bad, rest)).expect_err("joint 7");
    assert!(e.to_string().contains("joint 7 is out of range"), "{e}");
    // Weights for a different number of targets are an error.
    let e = load_scene(&write_gltf(
        &tmp,
        "badweights",
        &bin,
        &rest.replace(r#""weights": [0.5]"#, r#""weights": [0.5, 1]"#),
    ))
    .expect_err("two weights for one target");
    assert!(
        e.to_string().contains("1 morph targets for 2 weights"),
        "{e}"
    );
}

/// glTF nodes form strict trees (2.0, 3.5.2): a node under two parents,
/// a child listed twice or a scene root that is someone's child would be
/// drawn once per path (20 levels of doubled children made 2^20 instances
/// from a 52 KB file: out of memory, an abort). Each is an error naming
/// the nodes. A non-unit rotation is normalised and a node with both a
/// matrix and TRS uses the matrix, each with a warning.
#[test]
fn gltf_node_graphs_must_be_trees_and_transforms_are_tidied() {
    let tmp = TempDir::new("trees");
    let cases = [
        (
            r#"{"children": [2]}, {"children": [2]}, {"mesh": 0}"#,
            "[0, 1]",
            "child of both node 0 and node 1",
        ),
        (
            r#"{"children": [1, 1]}, {"mesh": 0}, {}"#,
            "[0]",
            "node 1 is listed twice among node 0's children",
        ),
        (
            r#"{"children": [1]}, {"mesh": 0}, {}"#,
            "[0, 1]",
            "lists node 1 as a root, but it is a child of node 0",
        ),
        (
            r#"{"children": [1]}, {"children": [0]}, {"mesh": 0}"#,
            "[2]",
            "cycle",
        ),
    ];
    for (k, (nodes, roots, message)) in cases.into_iter().enumerate() {
        let rest = format!(
            r#"  "meshes": [{{"primitives": [{{"attributes": {{"POSITION": 0}}}}]}}],
  "nodes": [{nodes}],
  "scenes": [{{"nodes": {roots}}}]"#
        );
        let e =
            load_scene(&write_triangle_gltf(&tmp, &format!("case{k}"), &rest)).expect_err(message);
        assert!(e.to_string().contains(message), "{e}");
    }
    let rest = r#"  "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
  "nodes": [
    {"name": "long", "rotation": [0, 0, 3, 4], "mesh": 0},
    {"name": "both", "matrix": [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 7, 1], "translation": [9, 9, 9], "mesh": 0}
  ],
  "scenes": [{"nodes": [0, 1]}]"#;
    let s = load_scene(&write_triangle_gltf(&tmp, "tidy", rest)).expect("loads");
    let t = s.triangles.as_slice();
    // (0, 0, 0.6, 0.8) turns x by 2 atan(0.75) about z, without scaling.
    let c = 2.0 * 0.75f32.atan();
    assert!(
        close(t[0][1], Vec3::new(c.cos(), c.sin(), 0.0)),
        "{:?}",
        t[0]
    );
    assert!(t[1].iter().all(|p| p.z == 7.0), "{:?}", t[1]);
    assert!(
        has_warning(&s, "nodes 0 are not unit quaternions"),
        "{:?}",
        s.warnings
    );
    assert!(
        has_warning(&s, "node 1 has both a matrix and"),
        "{:?}",
        s.warnings
    );
    // A zero rotation is none (the gltf crate would make it the identity);
    // a tiny one keeps its direction.
    let zero = rest.replace("[0, 0, 3, 4]", "[0, 0, 0, 0]");
    let e = load_scene(&write_triangle_gltf(&tmp, "zero", &zero)).expect_err("zero rotation");
    assert!(e.to_string().contains("node 0: rotation"), "{e}");
    let tiny = rest.replace("[0, 0, 3, 4]", "[0, 0, 3e-25, 4e-25]");
    let s = load_scene(&write_triangle_gltf(&tmp, "tiny", &tiny)).expect("loads");
    let t = s.triangles.as_slice();
    assert!(
        close(t[0][1], Vec3::new(c.cos(), c.sin(), 0.0)),
        "{:?}",
        t[0]
    );
}

/// A skin that mirrors one vertex of a closed mesh (a joint scaled by -1
/// on x, holding a vertex at the origin, which stays put): the winding of
/// each triangle follows the majority of its vertices, so the mesh stays
/// closed. By its first vertex alone, three faces turned inside out and
/// the mesh came out open.
#[test]
fn a_skin_mirroring_one_vertex_keeps_a_closed_mesh_closed() {
    let tmp = TempDir::new("mirror-skin");
    let mut bin = f32_bytes(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]);
    for i in [0u16, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3] {
        bin.extend(i.to_le_bytes());
    }
    bin.extend([1u8, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]);
    bin.extend(f32_bytes(&[1.0, 0.0, 0.0, 0.0].repeat(4)));
    let rest = r#"  "bufferViews": [
    {"buffer": 0, "byteOffset": 0, "byteLength": 48},
    {"buffer": 0, "byteOffset": 48, "byteLength": 24},
    {"buffer": 0, "byteOffset": 72, "byteLength": 16},
    {"buffer": 0, "byteOffset": 88, "byteLength": 64}
  ],
  "accessors": [
    {"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 1]},
    {"bufferView": 1, "componentType": 5123, "count": 12, "type": "SCALAR"},
    {"bufferView": 2, "componentType": 5121, "count": 4, "type": "VEC4"},
    {"bufferView": 3, "componentType": 5126, "count": 4, "type": "VEC4"}
  ],
  "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "JOINTS_0": 2, "WEIGHTS_0": 3}, "indices": 1}]}],
  "skins": [{"joints": [1, 2]}],
  "nodes": [
    {"name": "tetra", "mesh": 0, "skin": 0},
    {"name": "plain"},
    {"name": "mirror", "scale": [-1, 1, 1]}
  ],
  "scenes": [{"nodes": [0, 1, 2]}]"#;
    let s = load_scene(&write_gltf(&tmp, "tetra", &bin, rest)).expect("loads");
    check_invariants(&s);
    assert_eq!(s.triangles.len(), 4);
    assert!(s.objects[0].closed.is_closed(), "{:?}", s.objects[0].closed);
}

/// A scene file may list one mesh file under any number of entries (a
/// forest of one tree). The instances are placed apart and share the
/// file's materials; its warnings are said once, not once per entry.
#[test]
fn a_mesh_file_listed_many_times_is_placed_each_time_and_warned_about_once() {
    let tmp = TempDir::new("instances");
    tmp.write("m.mtl", "newmtl glass\nKd 1 0 0\nd 0.2\n");
    tmp.write(
        "tri.obj",
        "mtllib m.mtl\nusemtl glass\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
    );
    let entries: String = (0..3)
        .map(|k| {
            format!(
                "[[mesh]]\nfile = \"tri.obj\"\ntranslate = [{}, 0, 0]\n",
                2 * k
            )
        })
        .collect();
    let s = load_scene(&tmp.write("forest.toml", &entries)).expect("loads");
    assert_eq!(s.triangles.len(), 3);
    let xs: Vec<f32> = s.triangles.as_slice().iter().map(|t| t[0].x).collect();
    assert_eq!(xs, [0.0, 2.0, 4.0]);
    assert_eq!(s.materials.len(), 1, "{:?}", s.materials);
    assert!(s
        .material_of
        .iter()
        .all(|&m| s.materials[m as usize].kd == Vec3::X));
    let said = s
        .warnings
        .iter()
        .filter(|w| w.contains("transparent"))
        .count();
    assert_eq!(said, 1, "{:?}", s.warnings);
}

/// A few lines listing a large mesh many times must not run the loader
/// out of memory (which aborts the process without naming anything): past
/// the renderer's triangle cap (2^26) the error names the scene file and
/// the entry that crosses it.
#[test]
fn a_scene_file_placing_more_triangles_than_the_cap_is_refused_by_entry() {
    let tmp = TempDir::new("too-many");
    // 2^16 triangles: a grid of 128 x 256 quads.
    let (nx, ny) = (128, 256);
    let mut obj = String::new();
    for j in 0..=ny {
        for i in 0..=nx {
            obj.push_str(&format!("v {i} {j} 0\n"));
        }
    }
    let at = |i: usize, j: usize| j * (nx + 1) + i + 1;
    for j in 0..ny {
        for i in 0..nx {
            let (a, b, c, d) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
            obj.push_str(&format!("f {a} {b} {c} {d}\n"));
        }
    }
    tmp.write("grid.obj", &obj);
    // 1,024 instances fill the cap exactly; the 1,025th crosses it.
    let entries: String = (0..1025)
        .map(|k| format!("[[mesh]]\nfile = \"grid.obj\"\ntranslate = [0, 0, {k}]\n"))
        .collect();
    let path = tmp.write("forest.toml", &entries);
    let err = load_scene(&path).expect_err("over the cap").to_string();
    assert!(
        err.contains("forest.toml") && err.contains("mesh[1024]") && err.contains("67174400"),
        "{err}"
    );
}

/// A quad whose attributes are stored as KHR_mesh_quantization allows
/// (positions as normalized shorts scaled by the node, normals as
/// normalized bytes padded to 4, texture coordinates as plain shorts),
/// written beside its float twin: both load to the same scene.
fn write_quantized_quad(tmp: &TempDir, quantized: bool) -> PathBuf {
    // Corners in [-1, 1]; -32768 and -128 are -1 too (glTF's clamp).
    let corners: [[i16; 3]; 4] = [
        [-32768, -32767, 0],
        [32767, -32767, 0],
        [32767, 32767, 0],
        [-32767, 32767, 0],
    ];
    let normals: [[i8; 3]; 4] = [[0, 0, 127], [0, 0, 127], [0, 90, 90], [-128, 0, 0]];
    let uvs: [[u16; 2]; 4] = [[0, 0], [3, 0], [3, 2], [0, 2]];
    let mut bin = Vec::new();
    let f = |c: i16| (f32::from(c) / 32767.0).max(-1.0);
    let g = |c: i8| (f32::from(c) / 127.0).max(-1.0);
    let views_and_accessors = if quantized {
        for c in corners {
            c.iter().for_each(|v| bin.extend(v.to_le_bytes()));
            bin.extend([0u8; 2]);
        }
        for n in normals {
            n.iter().for_each(|v| bin.push(*v as u8));
            bin.push(0);
        }
        for t in uvs {
            t.iter().for_each(|v| bin.extend(v.to_le_bytes()));
        }
        (
            r#"{"buffer": 0, "byteOffset": 0, "byteLength": 32, "byteStride": 8},
               {"buffer": 0, "byteOffset": 32, "byteLength": 16, "byteStride": 4},
               {"buffer": 0, "byteOffset": 48, "byteLength": 16}"#,
            r#"{"bufferView": 0, "componentType": 5122, "normalized": true, "count": 4, "type": "VEC3", "min": [-32767, -32767, 0], "max": [32767, 32767, 0]},
               {"bufferView": 1, "componentType": 5120, "normalized": true, "count": 4, "type": "VEC3"},
               {"bufferView": 2, "componentType": 5123, "count": 4, "type": "VEC2"}"#,
        )
    } else {
        for c in corners {
            c.iter().for_each(|&v| bin.extend(f(v).to_le_bytes()));
        }
        for n in normals {
            n.iter().for_each(|&v| bin.extend(g(v).to_le_bytes()));
        }
        for t in uvs {
            t.iter()
                .for_each(|&v| bin.extend(f32::from(v).to_le_bytes()));
        }
        (
            r#"{"buffer": 0, "byteOffset": 0, "byteLength": 48},
               {"buffer": 0, "byteOffset": 48, "byteLength": 48},
               {"buffer": 0, "byteOffset": 96, "byteLength": 32}"#,
            r#"{"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3", "min": [-1, -1, 0], "max": [1, 1, 0]},
               {"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC3"},
               {"bufferView": 2, "componentType": 5126, "count": 4, "type": "VEC2"}"#,
        )
    };
    let index_at = bin.len();
    for i in [0u16, 1, 2, 0, 2, 3] {
        bin.extend(i.to_le_bytes());
    }
    let stem = if quantized { "quantized" } else { "float" };
    tmp.write(&format!("{stem}.bin"), &bin);
    // A texture, so that the texture coordinates are read.
    image::RgbaImage::from_pixel(2, 2, image::Rgba([200, 100, 50, 255]))
        .save(tmp.path("texel.png"))
        .expect("png");
    let (views, accessors) = views_and_accessors;
    let json = format!(
        r#"{{
  "asset": {{"version": "2.0"}},
  "extensionsUsed": ["KHR_mesh_quantization"],
  "extensionsRequired": ["KHR_mesh_quantization"],
  "buffers": [{{"uri": "{stem}.bin", "byteLength": {len}}}],
  "bufferViews": [{views}, {{"buffer": 0, "byteOffset": {index_at}, "byteLength": 12}}],
  "accessors": [{accessors}, {{"bufferView": 3, "componentType": 5123, "count": 6, "type": "SCALAR"}}],
  "images": [{{"uri": "texel.png"}}],
  "textures": [{{"source": 0}}],
  "materials": [{{"pbrMetallicRoughness": {{"baseColorTexture": {{"index": 0}}}}}}],
  "meshes": [{{"primitives": [{{"attributes": {{"POSITION": 0, "NORMAL": 1, "TEXCOORD_0": 2}}, "indices": 3, "material": 0}}]}}],
  "nodes": [{{"mesh": 0, "scale": [2, 2, 2], "translation": [1, 0, 0]}}],
  "scenes": [{{"nodes": [0]}}]
}}"#,
        len = bin.len()
    );
    tmp.write(&format!("{stem}.gltf"), json)
}

#[test]
fn quantized_attributes_load_as_their_float_twins() {
    let tmp = TempDir::new("quantized");
    let q = load_scene(&write_quantized_quad(&tmp, true)).expect("the quantized file loads");
    let f = load_scene(&write_quantized_quad(&tmp, false)).expect("the float file loads");
    check_invariants(&q);
    assert!(q.warnings.is_empty(), "{:?}", q.warnings);
    let (tq, tf) = (q.triangles.as_slice(), f.triangles.as_slice());
    assert_eq!(tq.len(), 2);
    for (a, b) in tq.iter().flatten().zip(tf.iter().flatten()) {
        assert!(close(*a, *b), "{a:?} vs {b:?}");
    }
    // The node's scale and offset apply to the dequantized corners.
    assert!(
        close(tq[0][0], Vec3::new(-1.0, -2.0, 0.0)) && close(tq[0][1], Vec3::new(3.0, -2.0, 0.0))
    );
    let (nq, nf) = (
        q.normals.as_ref().expect("normals"),
        f.normals.as_ref().expect("normals"),
    );
    for (a, b) in nq.iter().flatten().zip(nf.iter().flatten()) {
        assert!(close(*a, *b), "{a:?} vs {b:?}");
    }
    assert!(
        close(nq[1][1], Vec3::new(0.0, 1.0, 1.0).normalize()),
        "{:?}",
        nq[1]
    );
    assert_eq!(q.uvs, f.uvs);
    let uv = q.uvs.as_ref().expect("uvs");
    assert_eq!(
        uv[0][1],
        glam::Vec2::new(3.0, 0.0),
        "plain shorts keep their integer values"
    );
}
