//! Broken inputs give an error that names the file and the problem, or load
//! with a warning; never a panic.
//!
//! Covers every file in the shared `gltf/malformed` and `obj/malformed`
//! folders (listed at run time: a file without an entry fails the test),
//! each a specific trap described in the shared LICENSES.md, and inputs
//! generated here into a temporary directory.

use std::path::{Path, PathBuf};

use lightmesh_tests::{shared_scenes, TempDir};
use shading::{load_scene, Scene, SceneError};

/// Loads `path` and expects an error whose message names the file and
/// contains every needle.
fn assert_fails(path: &Path, needles: &[&str]) -> SceneError {
    let err = match load_scene(path) {
        Ok(s) => panic!(
            "{} loaded ({} triangles), expected an error",
            path.display(),
            s.triangles.len()
        ),
        Err(e) => e,
    };
    let msg = err.to_string();
    let name = path.file_name().expect("file name").to_string_lossy();
    assert!(
        msg.contains(&*name),
        "message does not name the file: {msg}"
    );
    for n in needles {
        assert!(msg.contains(n), "message lacks `{n}`: {msg}");
    }
    err
}

fn assert_loads(path: &Path, triangles: usize, warnings: &[&str]) -> Scene {
    let s = load_scene(path).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(
        s.triangles.len(),
        triangles,
        "{}: {:?}",
        path.display(),
        s.warnings
    );
    for w in warnings {
        assert!(
            s.warnings.iter().any(|x| x.contains(w)),
            "{}: no warning with `{w}` in {:?}",
            path.display(),
            s.warnings
        );
    }
    s
}

enum Outcome {
    Fails(&'static [&'static str]),
    Loads(usize, &'static [&'static str]),
}
use Outcome::{Fails, Loads};

/// What each shared malformed file must give (LICENSES.md says which trap
/// each one sets).
const SHARED: &[(&str, Outcome)] = &[
    (
        "gltf/malformed/validator_glb/truncated_chunk_data.glb",
        Fails(&["truncated GLB"]),
    ),
    (
        "gltf/malformed/validator_glb/truncated_chunk_header.glb",
        Fails(&["truncated GLB", "chunk 0 header"]),
    ),
    (
        "gltf/malformed/validator_glb/length_mismatch.glb",
        Fails(&["header says 49 bytes", "48"]),
    ),
    (
        "gltf/malformed/validator_glb/chunk_too_big.glb",
        Fails(&["header says", "bytes"]),
    ),
    (
        "gltf/malformed/validator_glb/unaligned_chunk.glb",
        Fails(&["not a multiple of 4"]),
    ),
    (
        "gltf/malformed/validator_glb/invalid_magic.glb",
        Fails(&["magic"]),
    ),
    (
        "gltf/malformed/validator_glb/invalid_version.glb",
        Fails(&["GLB version 0"]),
    ),
    (
        "gltf/malformed/validator_glb/empty_file.glb",
        Fails(&["truncated GLB", "0 bytes"]),
    ),
    (
        "gltf/malformed/validator_glb/no_header.glb",
        Fails(&["truncated GLB", "1 bytes"]),
    ),
    (
        "gltf/malformed/validator_mesh_data/index_buffer_oob.gltf",
        Fails(&["bufferView"]),
    ),
    (
        "gltf/malformed/validator_mesh_data/index_buffer_degenerate_triangle.gltf",
        Fails(&["bufferView"]),
    ),
    (
        "gltf/malformed/assimp/IndexOutOfRange/IndexOutOfRange.gltf",
        Fails(&["index 255", "out of range", "24 vertices"]),
    ),
    // The trap is infinite positions; the accessor also lacks the min/max
    // that POSITION requires, and that is caught first.
    (
        "gltf/malformed/assimp/BoxWithInfinites-glTF-Binary/BoxWithInfinites.glb",
        Fails(&["POSITION", "min"]),
    ),
    (
        "gltf/malformed/assimp/BoxBadNormals-glTF-Binary/BoxBadNormals.glb",
        Loads(12, &["NORMAL", "geometric normals used"]),
    ),
    (
        "gltf/malformed/assimp/RecursiveNodes/RecursiveNodes.gltf",
        Fails(&["cycle"]),
    ),
    (
        "gltf/malformed/assimp/MissingBin/BoxTextured.gltf",
        Fails(&["BoxTextured0.bin"]),
    ),
    (
        "gltf/malformed/assimp/TestNoRootNode/NoScene.gltf",
        Fails(&["scene"]),
    ),
    (
        "gltf/malformed/assimp/TestNoRootNode/SceneWithoutNodes.gltf",
        Fails(&["nodes"]),
    ),
    (
        "gltf/malformed/tinygltf_BoundsChecking/integer-out-of-bounds.gltf",
        Fails(&["1e+300"]),
    ),
    (
        "gltf/malformed/tinygltf_BoundsChecking/invalid-buffer-index.gltf",
        Fails(&["buffer", "out of bounds"]),
    ),
    (
        "gltf/malformed/tinygltf_BoundsChecking/invalid-buffer-view-index.gltf",
        Fails(&["bufferView", "out of bounds"]),
    ),
    (
        "gltf/malformed/tinygltf_BoundsChecking/invalid-primitive-indices.gltf",
        Fails(&["indices", "out of bounds"]),
    ),
    (
        "obj/malformed/test-nan.obj",
        Fails(&["line 12", "nan", "not a finite number"]),
    ),
    (
        "obj/malformed/invalid_index.obj",
        Fails(&["line 12", "index 7 is out of range"]),
    ),
    (
        "obj/malformed/invalid-relative-vertex-index.obj",
        Fails(&["line 1", "relative index -4"]),
    ),
    (
        "obj/malformed/malformed.obj",
        Fails(&["line 23", "index 12 is out of range"]),
    ),
    // The empty `f` is skipped; 5 quads remain.
    (
        "obj/malformed/malformed2.obj",
        Loads(10, &["DefaultDoesNotExist", "line 23"]),
    ),
    (
        "obj/malformed/invalid-face-definition.obj",
        Loads(0, &["2 faces with fewer than three distinct corners"]),
    ),
    (
        "obj/malformed/smoothing-group-two-squares.obj",
        Loads(3, &["vertex normals ignored", "line 21"]),
    ),
    ("obj/malformed/empty.obj", Loads(0, &["no triangles"])),
];

fn list_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())) {
        let p = entry.expect("entry").path();
        if p.is_dir() {
            list_files(&p, out);
        } else if matches!(
            p.extension().and_then(|e| e.to_str()),
            Some("obj" | "gltf" | "glb")
        ) {
            out.push(p);
        }
    }
}

#[test]
fn every_shared_malformed_file_fails_cleanly_or_loads_with_a_warning() {
    let Some(root) = shared_scenes("skipped") else {
        return;
    };
    let mut files = Vec::new();
    list_files(&root.join("gltf/malformed"), &mut files);
    list_files(&root.join("obj/malformed"), &mut files);
    for f in &files {
        let rel = f
            .strip_prefix(&root)
            .expect("under root")
            .to_string_lossy()
            .replace('\\', "/");
        assert!(
            SHARED.iter().any(|(p, _)| *p == rel),
            "{rel} has no entry in SHARED"
        );
    }
    for (rel, outcome) in SHARED {
        let path = root.join(rel);
        match outcome {
            Fails(needles) => {
                assert_fails(&path, needles);
            }
            Loads(n, warnings) => {
                let s = assert_loads(&path, *n, warnings);
                assert!(s.normals.is_none(), "{rel}: broken normals must be dropped");
            }
        }
    }
}

#[test]
fn truncated_glb_is_an_error() {
    let Some(root) = shared_scenes("skipped") else {
        return;
    };
    let tmp = TempDir::new("glb");
    let glb = std::fs::read(root.join("gltf/Box/glTF-Binary/Box.glb")).expect("Box.glb");
    for cut in [glb.len() - 1, glb.len() / 2, 20, 11] {
        let p = tmp.write(&format!("cut{cut}.glb"), &glb[..cut]);
        assert_fails(&p, &["truncated GLB"]);
    }
}

#[test]
fn missing_files_are_io_errors_naming_the_file() {
    let tmp = TempDir::new("missing");
    for name in ["nothing.obj", "nothing.gltf", "nothing.glb", "nothing.toml"] {
        let e = assert_fails(&tmp.root().join(name), &[]);
        assert!(matches!(e, SceneError::Io { .. }), "{e}");
    }
    let e = assert_fails(&tmp.write("mesh.ply", "ply"), &["unsupported file type"]);
    assert!(matches!(e, SceneError::UnknownFormat { .. }));
}

const TRIANGLE_OBJ: &str = "v 0 0 0\nv 1 0 0\nv 0 1 0\n";

#[test]
fn broken_obj_records_name_the_line() {
    let tmp = TempDir::new("obj");
    let cases: &[(&str, &str, &[&str])] = &[
        (
            "range.obj",
            "f 1 2 4\n",
            &[
                "line 4",
                "index 4 is out of range (only 3 defined before this face)",
            ],
        ),
        // Defined only after the face's group ended: tobj failed with no
        // line.
        (
            "forward.obj",
            "o A\nf 1 2 4\no B\nv 0 0 1\n",
            &[
                "line 5",
                "index 4 is out of range (only 3 defined before this face)",
            ],
        ),
        ("zero.obj", "f 0 1 2\n", &["line 4", "index 0 is invalid"]),
        (
            "relative.obj",
            "f -1 -2 -4\n",
            &["line 4", "relative index -4"],
        ),
        (
            "text.obj",
            "f 1 2 x\n",
            &["line 4", "cannot parse index `x`"],
        ),
        (
            "slashes.obj",
            "f 1/1/1/1 2 3\n",
            &["line 4", "more than three indices"],
        ),
        (
            "nan.obj",
            "v nan 0 0\nf 1 2 3\n",
            &["line 4", "`nan` is not a finite number"],
        ),
        (
            "inf.obj",
            "v 0 inf 0\nf 1 2 3\n",
            &["line 4", "`inf` is not a finite number"],
        ),
        (
            "garbage.obj",
            "v 0 1.#IND 0\nf 1 2 3\n",
            &["line 4", "cannot parse vertex coordinate `1.#IND`"],
        ),
        (
            "short.obj",
            "v 0 1\nf 1 2 3\n",
            &["line 4", "needs 3 coordinates"],
        ),
        ("weight.obj", "v 1 1 1 0\nf 1 2 3\n", &["line 4", "weight"]),
    ];
    for (name, tail, needles) in cases {
        let p = tmp.write(name, format!("{TRIANGLE_OBJ}{tail}"));
        assert_fails(&p, needles);
    }
}

#[test]
fn awkward_obj_faces_load_with_warnings() {
    let tmp = TempDir::new("awkward");
    // A bow-tie quad, a collinear pentagon, a face with one repeated corner
    // only, a normal index with no normals, an unknown material and a
    // missing material library.
    let text = "mtllib nowhere.mtl\nv 0 0 0\nv 2 2 0\nv 2 0 0\nv 0 2 0\nv 3 3 0\nv 4 4 0\n\
                usemtl ghost\nf 1 2 3 4\nf 1 2 5 6 2\nf 1 1 1\nf 1//1 3//1 2//1\n";
    let p = tmp.write("awkward.obj", text);
    let s = assert_loads(
        &p,
        3,
        &[
            "1 self-intersecting faces",
            "line 9",
            "2 faces with fewer than three distinct corners or no area skipped (first at line 10)",
            "nowhere.mtl",
            "`ghost` (line 8)",
            "vertex normals ignored",
        ],
    );
    assert!(s.normals.is_none());
    // A broken MTL: bad statements are skipped with their line, the rest kept.
    tmp.write(
        "broken.mtl",
        "newmtl m\nKd 0.1 0.2\nKs x\nKd 0.5 0.25 0.125\n",
    );
    let p = tmp.write(
        "uses_broken.obj",
        format!("mtllib broken.mtl\nusemtl m\n{TRIANGLE_OBJ}f 1 2 3\n"),
    );
    let s = assert_loads(&p, 1, &["broken.mtl: line 2", "broken.mtl: line 3"]);
    assert_eq!(
        s.materials[s.material_of[0] as usize].kd,
        glam::Vec3::new(0.5, 0.25, 0.125)
    );
    // Two libraries on one mtllib line, and comments after records.
    tmp.write(
        "other.mtl",
        "newmtl n # the second library\nKd 0.25 # grey\n",
    );
    let p = tmp.write(
        "two_libs.obj",
        format!(
            "mtllib broken.mtl other.mtl # two files\nusemtl n\n{TRIANGLE_OBJ}f 1 2 3 # one face\n"
        ),
    );
    let s = assert_loads(&p, 1, &[]);
    assert_eq!(
        s.materials[s.material_of[0] as usize].kd,
        glam::Vec3::splat(0.25)
    );
}

/// A file that is not OBJ text is an error, not an empty scene: a binary
/// file (a GLB renamed, random bytes) and a text of no OBJ statement.
/// Statements of unknown kinds in a real OBJ are counted in a warning
/// instead of dropped silently.
#[test]
fn files_that_are_not_obj_are_errors_and_unknown_statements_a_warning() {
    let tmp = TempDir::new("not_obj");
    let mut binary = b"glTF\x02\x00\x00\x00".to_vec();
    binary.extend((0..4096u32).map(|i| (i.wrapping_mul(2_654_435_761) >> 24) as u8));
    let p = tmp.write("renamed.obj", binary);
    assert_fails(&p, &["not an OBJ text file", "byte 5 is NUL"]);
    let p = tmp.write("words.obj", "vv 1 1 1\nface 1 2 3\n");
    assert_fails(&p, &["no OBJ statement", "line 1", "`vv`"]);
    let p = tmp.write(
        "typos.obj",
        format!("{TRIANGLE_OBJ}vv 1 1 1\nface 1 2 3\nF 1 2 3\nf 1 2 3\nvt 0 0\ns off\n"),
    );
    let s = assert_loads(
        &p,
        1,
        &["3 statements of unknown or unsupported kinds skipped, the first on line 4 (`vv`, `face`, `F`)"],
    );
    assert_eq!(s.warnings.len(), 1, "{:?}", s.warnings);
    // Only comments, or nothing: a valid, empty OBJ, not an error.
    let p = tmp.write("comments.obj", "# nothing here\n\n");
    assert_loads(&p, 0, &[]);
    // NUL padding after the text and a UTF-8 byte order mark are not
    // part of the OBJ: the triangle loads, without a warning.
    let mut padded = format!("\u{feff}{TRIANGLE_OBJ}f 1 2 3\n").into_bytes();
    padded.extend([0u8; 16]);
    let p = tmp.write("padded.obj", padded);
    let s = assert_loads(&p, 1, &[]);
    assert!(s.warnings.is_empty(), "{:?}", s.warnings);
}

/// A glTF with one triangle mesh whose positions and indices are given,
/// buffers in a separate `.bin`; `extra` adds top-level JSON members.
fn write_gltf(
    tmp: &TempDir,
    name: &str,
    positions: &[[f32; 3]],
    indices: &[u32],
    extra: &str,
) -> PathBuf {
    let mut bin = Vec::new();
    for p in positions {
        for c in p {
            bin.extend(c.to_le_bytes());
        }
    }
    let pos_len = bin.len();
    for i in indices {
        bin.extend(i.to_le_bytes());
    }
    let bin_name = format!("{name}.bin");
    tmp.write(&bin_name, &bin);
    let json = format!(
        r#"{{
  "asset": {{"version": "2.0"}},
  "buffers": [{{"uri": "{bin_name}", "byteLength": {total}}}],
  "bufferViews": [
    {{"buffer": 0, "byteOffset": 0, "byteLength": {pos_len}}},
    {{"buffer": 0, "byteOffset": {pos_len}, "byteLength": {idx_len}}}
  ],
  "accessors": [
    {{"bufferView": 0, "componentType": 5126, "count": {n}, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 1]}},
    {{"bufferView": 1, "componentType": 5125, "count": {m}, "type": "SCALAR"}}
  ],
  "meshes": [{{"primitives": [{{"attributes": {{"POSITION": 0}}, "indices": 1}}]}}],
  "nodes": [{{"mesh": 0}}],
  "scenes": [{{"nodes": [0]}}],
  "scene": 0{extra}
}}"#,
        total = bin.len(),
        idx_len = bin.len() - pos_len,
        n = positions.len(),
        m = indices.len(),
    );
    tmp.write(&format!("{name}.gltf"), json)
}

const TRI: [[f32; 3]; 3] = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];

#[test]
fn broken_gltf_data_is_an_error() {
    let tmp = TempDir::new("gltf");
    assert!(load_scene(&write_gltf(&tmp, "fine", &TRI, &[0, 1, 2], "")).is_ok());
    assert_fails(
        &write_gltf(&tmp, "range", &TRI, &[0, 1, 3], ""),
        &["index 3 at position 2 is out of range (3 vertices)"],
    );
    let nan = [[0.0, 0.0, 0.0], [f32::NAN, 0.0, 0.0], [0.0, 1.0, 0.0]];
    assert_fails(
        &write_gltf(&tmp, "nan", &nan, &[0, 1, 2], ""),
        &["POSITION", "vertex 1 is not finite"],
    );
    let inf = [[0.0, 0.0, 0.0], [1.0, f32::INFINITY, 0.0], [0.0, 1.0, 0.0]];
    assert_fails(
        &write_gltf(&tmp, "inf", &inf, &[0, 1, 2], ""),
        &["vertex 1 is not finite"],
    );
    assert_fails(
        &write_gltf(
            &tmp,
            "draco",
            &TRI,
            &[0, 1, 2],
            r#", "extensionsUsed": ["KHR_draco_mesh_compression"], "extensionsRequired": ["KHR_draco_mesh_compression"]"#,
        ),
        &["unsupported glTF extension", "KHR_draco_mesh_compression"],
    );
    // A buffer shorter than its views claim.
    let p = write_gltf(&tmp, "short", &TRI, &[0, 1, 2], "");
    std::fs::write(tmp.root().join("short.bin"), [0u8; 8]).expect("write");
    assert_fails(&p, &["buffer"]);
}

/// A scene file in `tmp`: `body`, then a mesh entry using a triangle OBJ.
fn write_toml(tmp: &TempDir, name: &str, body: &str) -> PathBuf {
    tmp.write("tri.obj", format!("{TRIANGLE_OBJ}f 1 2 3\n"));
    tmp.write(name, format!("{body}\n[[mesh]]\nfile = \"tri.obj\"\n"))
}

#[test]
fn scene_file_errors_name_the_key() {
    let tmp = TempDir::new("toml");
    assert!(load_scene(&write_toml(&tmp, "fine.toml", "")).is_ok());
    let cases: &[(&str, &[&str])] = &[
        ("[render]\nwidht = 3\n", &["unknown field `widht`"]),
        ("colour = 1\n", &["unknown field `colour`"]),
        (
            "[[light]]\nposition = [0, 0, 0]\nintensity = 1\nradius = 2\n",
            &["unknown field `radius`"],
        ),
        ("[render]\nwidth = \"big\"\n", &["width"]),
        ("[render]\nspp = -1\n", &["spp"]),
        (
            "[render]\nwidth = 0\n",
            &["render.width must be between 1 and"],
        ),
        ("[render]\nspp = 0\n", &["render.spp must be at least 1"]),
        ("[render]\nmax_depth = 1000\n", &["render.max_depth"]),
        (
            "[camera]\neye = [1, 2, 3]\ntarget = [1, 2, 3]\n",
            &["camera.target equals camera.eye"],
        ),
        (
            "[camera]\neye = [0, 0, 0]\ntarget = [0, 1, 0]\n",
            &["camera.up is zero or parallel"],
        ),
        (
            "[camera]\neye = [0, 0, 0]\ntarget = [0, 0, 1]\nvfov = 180\n",
            &["camera.vfov must be between 0 and 180"],
        ),
        (
            "[camera]\neye = [nan, 0, 0]\ntarget = [0, 0, 1]\n",
            &["camera.eye must be a finite number"],
        ),
        ("[camera]\neye = [0, 0, 0]\n", &["missing field `target`"]),
        (
            "[[light]]\nposition = [0, 0, 0]\nintensity = [1, -1, 1]\n",
            &["light[0].intensity must be finite and not negative"],
        ),
        ("ambient = [0, 0, inf]\n", &["ambient must be finite"]),
        (
            "[[material]]\nname = \"m\"\nshininess = -1\n",
            &["material[0].shininess"],
        ),
        (
            "[[mesh]]\nfile = \"tri.obj\"\nscale = [1, 0, 1]\n",
            &["mesh[0].scale must not be zero"],
        ),
        (
            "[[mesh]]\nfile = \"tri.obj\"\nrotate = { axis = [0, 0, 0], angle = 3 }\n",
            &["mesh[0].rotate.axis must not be zero"],
        ),
        // Values f32 cannot hold are named as written, not as the 0 or inf
        // they would round to.
        (
            "[[mesh]]\nfile = \"tri.obj\"\nscale = [1e-300, 1, 1]\n",
            &["mesh[0].scale[0]: 1e-300 is outside the range of f32"],
        ),
        (
            "[[mesh]]\nfile = \"tri.obj\"\nrotate = { axis = [1e-300, 0, 0], angle = 90 }\n",
            &["mesh[0].rotate.axis[0]: 1e-300 is outside"],
        ),
        (
            "[[light]]\nposition = [1e300, 0, 0]\nintensity = 1\n",
            &["light[0].position[0]: 1e300 is outside"],
        ),
        (
            "[camera]\neye = [0, 0, 0]\ntarget = [0, 0, 1]\nvfov = 1e-300\n",
            &["camera.vfov: 1e-300 is outside"],
        ),
        (
            "[[mesh]]\nfile = \"tri.obj\"\nmaterial = \"nope\"\n",
            &["mesh[0].material: `nope` names no [[material]]"],
        ),
        (
            "[[mesh]]\nfile = \"notes.txt\"\n",
            &["mesh[0].file `notes.txt` must be an .obj, .gltf or .glb file"],
        ),
        (
            "[[mesh]]\nfile = \"tri.obj\"\nrotate = [1, 2]\n",
            &["rotate", "three angles in degrees"],
        ),
        (
            "[[mesh]]\nfile = \"tri.obj\"\nscale = \"big\"\n",
            &["scale", "one number, or three numbers"],
        ),
        (
            "ambient = [1, 2]\n",
            &["ambient", "one number (grey), or three numbers"],
        ),
    ];
    for (i, (body, needles)) in cases.iter().enumerate() {
        let p = write_toml(&tmp, &format!("case{i}.toml"), body);
        assert_fails(&p, needles);
    }
    let p = tmp.write("empty.toml", "ambient = 0.1\n");
    assert_fails(&p, &["no [[mesh]] entries"]);
}

#[test]
fn scene_file_mesh_errors_name_both_files() {
    let tmp = TempDir::new("toml-mesh");
    let p = tmp.write("scene.toml", "[[mesh]]\nfile = \"missing.obj\"\n");
    assert_fails(&p, &["missing.obj", "not found"]);
    tmp.write("bad.obj", format!("{TRIANGLE_OBJ}f 1 2 9\n"));
    let p = tmp.write("scene2.toml", "[[mesh]]\nfile = \"bad.obj\"\n");
    assert_fails(
        &p,
        &[
            "scene2.toml",
            "bad.obj",
            "line 4",
            "index 9 is out of range",
        ],
    );
}
