//! Byte-mutation fuzzing of the scene loaders (OBJ, MTL, glTF, GLB, the
//! TOML scene file) and the template reader, driven by proptest on stable
//! Rust.
//!
//! Each target starts from seed files (the shipped scenes, the shared test
//! data when present, and small inline files), applies a few random
//! mutations (bit flips, byte edits, deletions, truncation, duplicated or
//! dropped lines, and tokens such as `nan`, `-0`, huge indices and stray
//! keywords), and loads the result. The property: the loader returns `Ok`
//! or an error naming the file, never panics; a scene that loads renders a
//! tiny image with RT and with LMM (`ct`, templates on) without a panic and
//! with finite pixels.
//!
//! `LIGHTMESH_FUZZ_CASES` sets the number of cases per target (default
//! 500); docs/robustness.md records the long runs. Inputs that once failed
//! live in `tests/data/fuzz/` and are replayed by
//! `regression_inputs_load_or_fail_cleanly`.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use lightmesh_core::templates::{Params, Template};
use lightmesh_core::{LmmParams, LocalVisibility};
use lightmesh_tests::{shared_scenes, TempDir};
use proptest::prelude::*;
use proptest::sample::Index;
use proptest::test_runner::{Config, TestRunner};
use shading::pipeline::{
    make_visibility, prepare_scene, render_prepared, Method, NoProgress, RenderJob,
};
use shading::{load_scene, Scene};

// ------------------------------------------------------------ plumbing

fn cases() -> u32 {
    std::env::var("LIGHTMESH_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(500)
}

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn runner() -> TestRunner {
    TestRunner::new(Config {
        cases: cases(),
        // Crashing inputs are kept by hand in tests/data/fuzz/.
        failure_persistence: None,
        ..Config::default()
    })
}

// ----------------------------------------------------------- mutations

/// Tokens that sit at the edges of the formats' number and index grammars,
/// plus keywords and punctuation of all of them.
const TOKENS: &[&str] = &[
    "nan",
    "-nan",
    "NaN",
    "inf",
    "-inf",
    "infinity",
    "1e309",
    "-0",
    "-0.0",
    "0",
    "1",
    "-1",
    "2",
    "1e38",
    "-1e38",
    "3.4028236e38",
    "1e-45",
    "1e-300",
    "65535",
    "65536",
    "4294967295",
    "4294967296",
    "-2147483649",
    "9223372036854775807",
    "-9223372036854775808",
    "99999999999999999999999",
    "0x10",
    "1.#IND",
    "1//",
    "//1",
    "/",
    "1/2/3/4",
    " ",
    "\t",
    "\n",
    "\r\n",
    "\r",
    "\\\n",
    "#",
    "\0",
    "\u{feff}",
    "é",
    "\u{10ffff}",
    "f 1 2 3\n",
    "f 1 1 1\n",
    "f -1 -2 -3\n",
    "f 1 2 3 4 5 6 7 8\n",
    "v 0 0 0\n",
    "v 1e30 1e30 1e30\n",
    "vn 0 0 0\n",
    "l 1 2\n",
    "p 1\n",
    "o\n",
    "g \n",
    "usemtl\n",
    "usemtl x\n",
    "mtllib\n",
    "mtllib nowhere.mtl\n",
    "newmtl\n",
    "newmtl m\n",
    "Kd -1 -1 -1\n",
    "Ns 1e30\n",
    "d 2\n",
    "illum 99\n",
    "map_Kd x.png\n",
    "{",
    "}",
    "[",
    "]",
    "[]",
    "{}",
    "\"",
    ",",
    ":",
    "null",
    "true",
    "false",
    "\"uri\"",
    "\"data:application/octet-stream;base64,AAAA\"",
    "\"extensionsRequired\": [\"KHR_x\"],",
    "\"byteOffset\": 4294967295,",
    "\"count\": 4294967295,",
    "\"componentType\": 5121,",
    "\"mode\": 1,",
    "\"matrix\": [0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0],",
    "\"scale\": [0, 0, 0],",
    "=",
    "[[mesh]]\n",
    "[[light]]\n",
    "[[material]]\n",
    "[render]\n",
    "[camera]\n",
    "file = \"\"\n",
    "scale = 0\n",
    "scale = -1\n",
    "translate = [1e38, 0, 0]\n",
    "width = 0\n",
    "spp = 0\n",
    "vfov = 0\n",
    "up = [0, 0, 0]\n",
    "'",
    "'''",
    "\"\"\"",
];

/// Numbers that keep JSON and TOML syntax (mostly) valid: limits of the
/// integer widths, glTF enum values, zeros of both signs, float extremes;
/// TOML also reads `nan` and `inf`.
const NUMBERS: &[&str] = &[
    "0",
    "-0",
    "-0.0",
    "1",
    "-1",
    "2",
    "3",
    "4",
    "0.5",
    "255",
    "256",
    "65535",
    "65536",
    "4294967295",
    "4294967296",
    "2147483648",
    "-2147483648",
    "9007199254740993",
    "1e38",
    "-1e38",
    "1e39",
    "1e-45",
    "1e-39",
    "3.5e38",
    "5120",
    "5121",
    "5122",
    "5123",
    "5125",
    "5126",
    "34962",
    "34963",
    "nan",
    "inf",
    "-inf",
    "180",
    "1e-7",
];

/// Strings for quoted values and keys of JSON and TOML.
const STRINGS: &[&str] = &[
    "\"POSITION\"",
    "\"NORMAL\"",
    "\"TEXCOORD_0\"",
    "\"indices\"",
    "\"VEC3\"",
    "\"VEC2\"",
    "\"SCALAR\"",
    "\"MAT4\"",
    "\"\"",
    "\"soft\"",
    "\"hard\"",
    "\"none\"",
    "\"auto\"",
    "\"tri.obj\"",
    "\"inline.gltf\"",
    "\"paper/gazebo.obj\"",
    "\"data:,\"",
    "\"point\"",
    "\"spot\"",
    "\"directional\"",
    "\"range\"",
    "\"innerConeAngle\"",
    "\"outerConeAngle\"",
    "\"perspective\"",
    "\"orthographic\"",
    "\"KHR_lights_punctual\"",
    "\"KHR_draco_mesh_compression\"",
    "\"KHR_mesh_quantization\"",
    "\"uri\"",
    "\"children\"",
    "\"mesh\"",
    "\"../fuzz.gltf\"",
];

#[derive(Clone, Debug)]
enum Op {
    /// Replaces the k-th number of the text with one of [`NUMBERS`].
    Number(Index, Index),
    /// Replaces the k-th quoted string with one of [`STRINGS`].
    Quote(Index, Index),
    Flip(Index, u8),
    Set(Index, u8),
    Delete(Index, u8),
    Insert(Index, Index),
    Truncate(Index),
    DuplicateLine(Index),
    DeleteLine(Index),
    /// Copies up to 64 bytes from one place to another.
    Splice(Index, Index, u8),
}

fn op() -> impl Strategy<Value = Op> {
    prop_oneof![
        4 => (any::<Index>(), any::<Index>()).prop_map(|(i, t)| Op::Number(i, t)),
        2 => (any::<Index>(), any::<Index>()).prop_map(|(i, t)| Op::Quote(i, t)),
        1 => (any::<Index>(), 0u8..8).prop_map(|(i, b)| Op::Flip(i, b)),
        1 => (any::<Index>(), any::<u8>()).prop_map(|(i, b)| Op::Set(i, b)),
        1 => (any::<Index>(), 1u8..32).prop_map(|(i, n)| Op::Delete(i, n)),
        3 => (any::<Index>(), any::<Index>()).prop_map(|(i, t)| Op::Insert(i, t)),
        1 => any::<Index>().prop_map(Op::Truncate),
        1 => any::<Index>().prop_map(Op::DuplicateLine),
        1 => any::<Index>().prop_map(Op::DeleteLine),
        1 => (any::<Index>(), any::<Index>(), 1u8..64).prop_map(|(a, b, n)| Op::Splice(a, b, n)),
    ]
}

fn ops() -> impl Strategy<Value = Vec<Op>> {
    prop::collection::vec(op(), 1..4)
}

/// For JSON and TOML, whose parsers reject almost any stray byte: mostly
/// value edits, which keep the syntax and reach the loaders' own checks.
fn structured_op() -> impl Strategy<Value = Op> {
    prop_oneof![
        6 => (any::<Index>(), any::<Index>()).prop_map(|(i, t)| Op::Number(i, t)),
        3 => (any::<Index>(), any::<Index>()).prop_map(|(i, t)| Op::Quote(i, t)),
        1 => any::<Index>().prop_map(Op::DuplicateLine),
        1 => any::<Index>().prop_map(Op::DeleteLine),
        2 => op(),
    ]
}

fn structured_ops() -> BoxedStrategy<Vec<Op>> {
    prop::collection::vec(structured_op(), 1..4).boxed()
}

/// Start offsets of the lines of `b`.
fn line_starts(b: &[u8]) -> Vec<usize> {
    let mut starts = vec![0];
    starts.extend(
        b.iter()
            .enumerate()
            .filter(|(i, &c)| c == b'\n' && i + 1 < b.len())
            .map(|(i, _)| i + 1),
    );
    starts
}

fn line_range(b: &[u8], which: &Index) -> std::ops::Range<usize> {
    let starts = line_starts(b);
    let k = which.index(starts.len());
    let end = starts.get(k + 1).copied().unwrap_or(b.len());
    starts[k]..end
}

/// Byte ranges of the numbers in `b`: maximal runs of digits, signs, dots
/// and exponents that start with a digit, a sign or a dot.
fn numbers(b: &[u8]) -> Vec<std::ops::Range<usize>> {
    let part = |c: u8| c.is_ascii_digit() || matches!(c, b'.' | b'-' | b'+' | b'e' | b'E');
    let mut out = Vec::new();
    let mut i = 0;
    while i < b.len() {
        let starts = b[i].is_ascii_digit() || matches!(b[i], b'.' | b'-' | b'+');
        let after_word = i > 0 && (b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'_');
        if starts && !after_word {
            let start = i;
            while i < b.len() && part(b[i]) {
                i += 1;
            }
            if b[start..i].iter().any(u8::is_ascii_digit) {
                out.push(start..i);
            }
        } else {
            i += 1;
        }
    }
    out
}

/// Byte ranges of the double-quoted strings in `b` (quotes included).
fn quoted(b: &[u8]) -> Vec<std::ops::Range<usize>> {
    let mut out = Vec::new();
    let mut open = None;
    for (i, &c) in b.iter().enumerate() {
        if c != b'"' || (i > 0 && b[i - 1] == b'\\') {
            continue;
        }
        match open.take() {
            None => open = Some(i),
            Some(start) => out.push(start..i + 1),
        }
    }
    out
}

/// Replaces the `which`-th of `ranges` in `b` with `with`.
fn replace(b: &mut Vec<u8>, ranges: &[std::ops::Range<usize>], which: &Index, with: &str) {
    if ranges.is_empty() {
        return;
    }
    let r = ranges[which.index(ranges.len())].clone();
    b.splice(r, with.bytes());
}

fn apply(ops: &[Op], mut b: Vec<u8>) -> Vec<u8> {
    for op in ops {
        if b.is_empty() {
            if let Op::Insert(_, t) = op {
                b.extend(TOKENS[t.index(TOKENS.len())].as_bytes());
            }
            continue;
        }
        match op {
            Op::Number(k, t) => {
                let ranges = numbers(&b);
                replace(&mut b, &ranges, k, NUMBERS[t.index(NUMBERS.len())]);
            }
            Op::Quote(k, t) => {
                let ranges = quoted(&b);
                replace(&mut b, &ranges, k, STRINGS[t.index(STRINGS.len())]);
            }
            Op::Flip(i, bit) => {
                let i = i.index(b.len());
                b[i] ^= 1 << bit;
            }
            Op::Set(i, v) => {
                let i = i.index(b.len());
                b[i] = *v;
            }
            Op::Delete(i, n) => {
                let i = i.index(b.len());
                let end = (i + *n as usize).min(b.len());
                b.drain(i..end);
            }
            Op::Insert(i, t) => {
                let i = i.index(b.len() + 1);
                let tok = TOKENS[t.index(TOKENS.len())].as_bytes();
                b.splice(i..i, tok.iter().copied());
            }
            Op::Truncate(i) => b.truncate(i.index(b.len())),
            Op::DuplicateLine(l) => {
                let r = line_range(&b, l);
                let line = b[r.clone()].to_vec();
                b.splice(r.start..r.start, line);
            }
            Op::DeleteLine(l) => {
                let r = line_range(&b, l);
                b.drain(r);
            }
            Op::Splice(from, to, n) => {
                let from = from.index(b.len());
                let end = (from + *n as usize).min(b.len());
                let chunk = b[from..end].to_vec();
                let to = to.index(b.len() + 1);
                b.splice(to..to, chunk);
            }
        }
    }
    b
}

// -------------------------------------------------------------- property

/// How many cases loaded and how many rendered (a fuzzer whose inputs all
/// fail at the first check tests little).
#[derive(Debug, Default)]
struct Tally {
    loaded: AtomicUsize,
    rendered: AtomicUsize,
}

/// Loads `path`: an error must name the file; a scene that loads must
/// render.
fn check_load(path: &Path, templates_dir: &Path, tally: &Tally) -> Result<(), TestCaseError> {
    match load_scene(path) {
        Ok(scene) => {
            tally.loaded.fetch_add(1, Ordering::Relaxed);
            exercise(scene, templates_dir, tally)
        }
        Err(e) => {
            let msg = e.to_string();
            if std::env::var_os("LIGHTMESH_FUZZ_VERBOSE").is_some() {
                eprintln!("fuzz error: {msg}");
            }
            let name = path.file_name().expect("name").to_string_lossy();
            prop_assert!(msg.contains(&*name), "error does not name the file: {msg}");
            Ok(())
        }
    }
}

/// Renders 8 x 6 pixels with RT and with LMM (`ct`, templates on). Errors
/// (a camera that cannot be built, a scene too large for the light mesh)
/// are fine; panics and non-finite pixels are not.
fn exercise(scene: Scene, templates_dir: &Path, tally: &Tally) -> Result<(), TestCaseError> {
    let lmm = Method::Lmm(LmmParams {
        cc: 8,
        ki: 1.5,
        local_vis: LocalVisibility::Ct,
        ns: 4,
        ..LmmParams::default()
    });
    for method in [Method::Rt, lmm] {
        let mut job = RenderJob::new(scene.source.clone());
        job.width = Some(8);
        job.height = Some(6);
        job.spp = Some(1);
        job.max_depth = Some(2);
        job.method = method;
        job.templates_dir = templates_dir.to_path_buf();
        let Ok(prepared) = prepare_scene(scene.clone(), &job) else {
            continue;
        };
        let Ok(vis) = make_visibility(method, &prepared) else {
            continue;
        };
        let (frame, _) = render_prepared(&prepared, &vis, &NoProgress);
        tally.rendered.fetch_add(1, Ordering::Relaxed);
        prop_assert!(frame.pixels.iter().all(|p| p.is_finite()));
        prop_assert!(frame.visibility.iter().all(|v| (0.0..=1.0).contains(v)));
    }
    Ok(())
}

/// Runs `case` for the configured number of cases, then reports how many
/// loaded and rendered; some must have, or the properties "renders when it
/// loads" and "every set can be read" were never checked.
fn fuzz<S: Strategy>(
    name: &str,
    strategy: &S,
    case: impl Fn(S::Value, &Tally) -> Result<(), TestCaseError>,
) {
    let tally = Tally::default();
    let start = std::time::Instant::now();
    runner()
        .run(strategy, |v| case(v, &tally))
        .unwrap_or_else(|e| panic!("{name} fuzzing failed: {e}"));
    let (loaded, rendered) = (
        tally.loaded.load(Ordering::Relaxed),
        tally.rendered.load(Ordering::Relaxed),
    );
    eprintln!(
        "{name}: {} cases in {:.1?}, {loaded} loaded, {rendered} renders",
        cases(),
        start.elapsed(),
    );
    assert!(
        loaded > 0 && rendered > 0,
        "{name}: no case loaded and rendered ({loaded} loaded, {rendered} renders)"
    );
}

/// Runs the loader property over mutations of `seeds`, each written to
/// `dir/<seed's directory>/fuzz.<ext>` so that relative references resolve.
fn fuzz_files(tmp: &TempDir, seeds: &[(String, Vec<u8>)], ext: &str) {
    assert!(!seeds.is_empty());
    let templates = tmp.path("templates");
    let ops = match ext {
        "gltf" | "toml" => structured_ops(),
        _ => ops().boxed(),
    };
    fuzz(ext, &(any::<Index>(), ops), |(seed, ops), tally| {
        let (rel, bytes) = &seeds[seed.index(seeds.len())];
        let dir = Path::new(rel)
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_default();
        let rel = dir.join(format!("fuzz.{ext}"));
        let path = tmp.write(&rel.to_string_lossy(), apply(&ops, bytes.clone()));
        check_load(&path, &templates, tally)
    });
}

// ----------------------------------------------------------------- seeds

/// Files under `root/dir` with extension `ext`, smaller than `max` bytes,
/// as (path relative to `root`, contents).
fn files(root: &Path, dir: &str, ext: &str, max: u64) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![root.join(dir)];
    while let Some(d) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&d) else {
            continue;
        };
        let mut entries: Vec<PathBuf> = entries.filter_map(|e| e.ok().map(|e| e.path())).collect();
        entries.sort();
        for p in entries {
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|e| e == ext)
                && p.metadata().is_ok_and(|m| m.len() < max)
            {
                let rel = p.strip_prefix(root).expect("under root");
                out.push((
                    rel.to_string_lossy().into_owned(),
                    std::fs::read(&p).expect("read"),
                ));
            }
        }
    }
    out
}

/// Copies the small files of `src/dir` (any extension) into `tmp` at the
/// same relative paths, so that mutated files find their neighbours
/// (material libraries, buffers, meshes).
fn mirror(tmp: &TempDir, src: &Path, dir: &str, max: u64) {
    for ext in ["obj", "mtl", "bin", "gltf", "glb", "png", "toml"] {
        for (rel, bytes) in files(src, dir, ext, max) {
            tmp.write(&rel, bytes);
        }
    }
}

const SMALL: u64 = 16 * 1024;

const INLINE_OBJ: &[&str] = &[
    "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 3//1 4//1\n",
    "o concave\nv 0 0 0\nv 4 0 0\nv 4 4 0\nv 2 1 0\nv 0 4 0\nf 1 2 3 4 5\n\
     g bow\nv 0 0 1\nv 2 2 1\nv 2 0 1\nv 0 2 1\nf -4 -3 -2 -1\n",
    "mtllib m.mtl\nusemtl red\nv 0 0 0 1\nv 1 0 0 0.5\nv 0 1 0 1 0.2 0.3 0.4\n\
     vt 0 0\nf 1/1 2/1 3/1\nl 1 2\np 3\ns off\n",
];

const INLINE_MTL: &str = "newmtl red\nKd 0.8 0.1 0.1\nKs 0.5 0.5 0.5\nNs 50\nKr 0.2 0.2 0.2\n\
                          illum 3\nmap_Kd tex.png\nnewmtl blue\nKd 0.1 0.1 0.8\nd 0.5\n";

/// One triangle with an embedded base64 buffer (positions then u16
/// indices), a camera and a point light: no external files needed.
fn inline_gltf() -> String {
    let mut bin = Vec::new();
    for c in [0.0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0] {
        bin.extend(c.to_le_bytes());
    }
    for i in [0u16, 1, 2, 0] {
        bin.extend(i.to_le_bytes());
    }
    format!(
        r#"{{"asset": {{"version": "2.0"}},
 "extensionsUsed": ["KHR_lights_punctual"],
 "extensions": {{"KHR_lights_punctual": {{"lights": [{{"type": "point", "intensity": 5, "color": [1, 1, 1]}},
   {{"type": "spot", "intensity": 3, "range": 9, "spot": {{"innerConeAngle": 0.2, "outerConeAngle": 0.6}}}}]}}}},
 "buffers": [{{"byteLength": {len}, "uri": "data:application/octet-stream;base64,{data}"}}],
 "bufferViews": [{{"buffer": 0, "byteLength": 36}}, {{"buffer": 0, "byteOffset": 36, "byteLength": 6}}],
 "accessors": [
  {{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 0]}},
  {{"bufferView": 1, "componentType": 5123, "count": 3, "type": "SCALAR"}}],
 "materials": [{{"pbrMetallicRoughness": {{"baseColorFactor": [0.8, 0.5, 0.2, 1]}}}}],
 "meshes": [{{"primitives": [{{"attributes": {{"POSITION": 0}}, "indices": 1, "material": 0}}]}}],
 "cameras": [{{"type": "perspective", "perspective": {{"yfov": 0.8, "znear": 0.1}}}}],
 "nodes": [{{"mesh": 0, "children": [1, 2, 3]}}, {{"camera": 0, "translation": [0, 0, 3]}},
           {{"translation": [0, 2, 2], "rotation": [0, 0, 0, 1], "scale": [1, 1, 1], "extensions": {{"KHR_lights_punctual": {{"light": 0}}}}}},
           {{"translation": [0, 3, 0], "rotation": [-0.7071068, 0, 0, 0.7071068], "extensions": {{"KHR_lights_punctual": {{"light": 1}}}}}}],
 "scenes": [{{"nodes": [0]}}], "scene": 0}}"#,
        len = bin.len(),
        data = base64(&bin),
    )
}

fn base64(bytes: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::new();
    for c in bytes.chunks(3) {
        let n = (u32::from(c[0]) << 16)
            | (u32::from(*c.get(1).unwrap_or(&0)) << 8)
            | u32::from(*c.get(2).unwrap_or(&0));
        for k in 0..4 {
            if k <= c.len() {
                out.push(A[(n >> (18 - 6 * k) & 63) as usize] as char);
            } else {
                out.push('=');
            }
        }
    }
    out
}

/// A GLB container around `json` and `bin` (both padded to 4 bytes).
fn glb(json: &[u8], bin: Option<&[u8]>) -> Vec<u8> {
    let pad = |b: &[u8], fill: u8| {
        let mut v = b.to_vec();
        while v.len() % 4 != 0 {
            v.push(fill);
        }
        v
    };
    let json = pad(json, b' ');
    let bin = bin.map(|b| pad(b, 0));
    let total = 12 + 8 + json.len() + bin.as_ref().map_or(0, |b| 8 + b.len());
    let mut out = Vec::with_capacity(total);
    out.extend(b"glTF");
    out.extend(2u32.to_le_bytes());
    out.extend((total as u32).to_le_bytes());
    out.extend((json.len() as u32).to_le_bytes());
    out.extend(b"JSON");
    out.extend(&json);
    if let Some(b) = bin {
        out.extend((b.len() as u32).to_le_bytes());
        out.extend(b"BIN\0");
        out.extend(b);
    }
    out
}

/// The JSON and BIN chunks of a well-formed GLB.
fn glb_chunks(bytes: &[u8]) -> Option<(Vec<u8>, Option<Vec<u8>>)> {
    let word = |at: usize| -> Option<usize> {
        let b = bytes.get(at..at + 4)?;
        Some(u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize)
    };
    let json_len = word(12)?;
    let json = bytes.get(20..20 + json_len)?.to_vec();
    let at = 20 + json_len;
    let bin = word(at)
        .and_then(|n| bytes.get(at + 8..at + 8 + n))
        .map(<[u8]>::to_vec);
    Some((json, bin))
}

// ---------------------------------------------------------------- targets

#[test]
fn fuzz_obj() {
    let tmp = TempDir::new("obj");
    let scenes = workspace().join("scenes");
    let mut seeds = files(&scenes, "cornell_box", "obj", SMALL);
    seeds.extend(files(&scenes, "paper", "obj", SMALL));
    seeds.extend(files(&scenes, "spot", "obj", SMALL));
    mirror(&tmp, &scenes, "cornell_box", SMALL);
    mirror(&tmp, &scenes, "paper", SMALL);
    if let Some(shared) = shared_scenes("fuzzing from shipped and inline seeds only") {
        for dir in ["obj/edge_cases", "obj/malformed"] {
            seeds.extend(files(&shared, dir, "obj", SMALL));
            mirror(&tmp, &shared, dir, SMALL);
        }
    }
    tmp.write("m.mtl", INLINE_MTL);
    for (i, text) in INLINE_OBJ.iter().enumerate() {
        seeds.push((format!("inline{i}.obj"), text.as_bytes().to_vec()));
    }
    fuzz_files(&tmp, &seeds, "obj");
}

#[test]
fn fuzz_mtl() {
    let tmp = TempDir::new("mtl");
    let scenes = workspace().join("scenes");
    let mut seeds = files(&scenes, "cornell_box", "mtl", SMALL);
    seeds.extend(files(&scenes, "paper", "mtl", SMALL));
    if let Some(shared) = shared_scenes("fuzzing from shipped and inline seeds only") {
        seeds.extend(files(&shared, "obj/edge_cases", "mtl", SMALL));
    }
    seeds.push(("inline.mtl".into(), INLINE_MTL.as_bytes().to_vec()));
    // Every seed lands in `tmp/fuzz.mtl`, used by one OBJ that asks for
    // the materials the seeds define.
    let seeds: Vec<(String, Vec<u8>)> = seeds
        .into_iter()
        .map(|(_, b)| ("fuzz.mtl".to_string(), b))
        .collect();
    let obj = tmp.write(
        "uses.obj",
        "mtllib fuzz.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nusemtl red\nf 1 2 3\n\
         usemtl white\nf 2 4 3\nusemtl m\nf 1 3 2\n",
    );
    let templates = tmp.path("templates");
    fuzz("mtl", &(any::<Index>(), ops()), |(seed, ops), tally| {
        let bytes = &seeds[seed.index(seeds.len())].1;
        tmp.write("fuzz.mtl", apply(&ops, bytes.clone()));
        check_load(&obj, &templates, tally)
    });
}

#[test]
fn fuzz_gltf() {
    let tmp = TempDir::new("gltf");
    let mut seeds = vec![("inline.gltf".to_string(), inline_gltf().into_bytes())];
    if let Some(shared) = shared_scenes("fuzzing from shipped and inline seeds only") {
        for dir in [
            "gltf/Box",
            "gltf/SimpleMeshes",
            "gltf/SimpleSparseAccessor",
            "gltf/TriangleWithoutIndices",
            "gltf/MultipleScenes",
            "gltf/malformed",
        ] {
            seeds.extend(files(&shared, dir, "gltf", SMALL));
            mirror(&tmp, &shared, dir, SMALL);
        }
    }
    fuzz_files(&tmp, &seeds, "gltf");
}

#[test]
fn fuzz_glb() {
    let tmp = TempDir::new("glb");
    let scenes = workspace().join("scenes");
    let mut seeds = files(&scenes, "box", "glb", SMALL);
    if let Some(shared) = shared_scenes("fuzzing from shipped and inline seeds only") {
        seeds.extend(files(&shared, "gltf", "glb", SMALL));
    }
    seeds.push(("inline.glb".into(), glb(inline_gltf().as_bytes(), None)));
    // Raw byte mutations mostly stop at the container checks; mutating the
    // JSON chunk and re-wrapping it reaches the glTF parser and the mesh
    // reader with a valid container and binary chunk.
    let valid: Vec<(Vec<u8>, Option<Vec<u8>>)> =
        seeds.iter().filter_map(|(_, b)| glb_chunks(b)).collect();
    let path = tmp.path("fuzz.glb");
    let templates = tmp.path("templates");
    fuzz(
        "glb",
        &(any::<Index>(), ops(), structured_ops(), any::<bool>()),
        |(seed, ops, json_ops, rewrap), tally| {
            let bytes = if rewrap && !valid.is_empty() {
                let (json, bin) = &valid[seed.index(valid.len())];
                glb(&apply(&json_ops, json.clone()), bin.as_deref())
            } else {
                apply(&ops, seeds[seed.index(seeds.len())].1.clone())
            };
            let _ = std::fs::remove_file(&path);
            std::fs::write(&path, bytes).expect("write");
            check_load(&path, &templates, tally)
        },
    );
}

#[test]
fn fuzz_scene_file() {
    let tmp = TempDir::new("toml");
    let scenes = workspace().join("scenes");
    let mut seeds = files(&scenes, "", "toml", SMALL);
    seeds.retain(|(rel, _)| !rel.starts_with("generated"));
    for dir in ["cornell_box", "paper", "box"] {
        mirror(&tmp, &scenes, dir, SMALL);
    }
    // The cow is 330 kB; a small stand-in keeps each case fast (the scene
    // file is what is fuzzed here).
    tmp.write(
        "spot/spot_triangulated.obj",
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n",
    );
    mirror(&tmp, &scenes, "spot", 1024);
    // And the cow's 78 kB texture, a 2x2 one.
    let mut png = Vec::new();
    image::RgbaImage::from_pixel(2, 2, image::Rgba([200, 180, 160, 255]))
        .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .expect("encode a png");
    tmp.write("spot/spot_texture.png", &png);
    tmp.write("inline.gltf", inline_gltf());
    seeds.push((
        "inline.toml".into(),
        br#"ambient = 0.1
[render]
width = 16
height = 12
spp = 2
max_depth = 3
background = [0.1, 0.2, 0.3]
[camera]
eye = [0, 1, 4]
target = [0, 0, 0]
up = [0, 1, 0]
vfov = 50
[[light]]
name = "a"
position = [1, 3, 1]
intensity = [5, 5, 5]
shadow = "soft"
[[light]]
position = [-1, 3, 1]
intensity = 2
shadow = "hard"
target = [0, 0, 0]
inner_angle = 10
outer_angle = 30
range = 8
[[material]]
name = "mirror"
kd = 0.2
ks = [0.5, 0.5, 0.5]
shininess = 30
kr = 0.6
[[mesh]]
file = "inline.gltf"
translate = [0, 0.5, 0]
rotate = { axis = [0, 1, 0], angle = 30 }
scale = [1, 2, 1]
material = "mirror"
[[mesh]]
file = "paper/gazebo.obj"
rotate = [10, 20, 30]
scale = 0.5
"#
        .to_vec(),
    ));
    fuzz_files(&tmp, &seeds, "toml");
}

/// CRC-32 (IEEE), bit by bit: lets a mutated template keep a valid checksum
/// so that the checks behind it are reached.
fn crc32(bytes: &[u8]) -> u32 {
    let mut crc = !0u32;
    for &b in bytes {
        crc ^= u32::from(b);
        for _ in 0..8 {
            crc = if crc & 1 != 0 {
                (crc >> 1) ^ 0xedb8_8320
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

/// Edits that know the template layout (docs/templates.md): a header or
/// entry word set to an edge value, two offsets swapped, two entries
/// swapped; combined with the generic byte edits.
#[derive(Clone, Debug)]
enum TemplateOp {
    Word(Index, Index),
    SwapOffsets(Index, Index),
    SwapEntries(Index, Index),
    Bytes(Op),
}

const HEADER: usize = 28;

fn template_op() -> impl Strategy<Value = TemplateOp> {
    prop_oneof![
        2 => (any::<Index>(), any::<Index>()).prop_map(|(a, b)| TemplateOp::Word(a, b)),
        1 => (any::<Index>(), any::<Index>()).prop_map(|(a, b)| TemplateOp::SwapOffsets(a, b)),
        1 => (any::<Index>(), any::<Index>()).prop_map(|(a, b)| TemplateOp::SwapEntries(a, b)),
        1 => op().prop_map(TemplateOp::Bytes),
    ]
}

fn apply_template(ops: &[TemplateOp], mut b: Vec<u8>, ns: u32) -> Vec<u8> {
    let n = (ns * ns * ns) as usize;
    let body = HEADER + 8 * n;
    for op in ops {
        // Byte edits may have changed the length.
        let offsets = b.len().saturating_sub(body + 4) / 3;
        let values = [
            0,
            1,
            2,
            3,
            7,
            ns,
            n as u32,
            n as u32 + 1,
            offsets as u32,
            u32::MAX,
            1 << 31,
        ];
        match op {
            TemplateOp::Word(at, v) => {
                let at = 8 + 4 * at.index((body - 8) / 4);
                if at + 4 <= b.len() {
                    let v = values[v.index(values.len())];
                    b[at..at + 4].copy_from_slice(&v.to_le_bytes());
                }
            }
            TemplateOp::SwapOffsets(x, y) if offsets > 0 => {
                let (x, y) = (body + 3 * x.index(offsets), body + 3 * y.index(offsets));
                for k in 0..3 {
                    b.swap(x + k, y + k);
                }
            }
            TemplateOp::SwapEntries(x, y) if b.len() >= body => {
                let (x, y) = (HEADER + 8 * x.index(n), HEADER + 8 * y.index(n));
                for k in 0..8 {
                    b.swap(x + k, y + k);
                }
            }
            TemplateOp::Bytes(op) => b = apply(std::slice::from_ref(op), b),
            _ => {}
        }
    }
    b
}

/// The template reader: a mutated file (its checksum recomputed in most
/// cases, so that the checks behind it are reached) is refused, or yields a
/// template whose every set can be read and that the light mesh can use.
#[test]
fn fuzz_template_reader() {
    let params = [(1u32, 1.1f32), (2, 1.2), (3, 2.0), (4, 0.5)]
        .map(|(ns, ki)| Params::new(ns, ki).expect("valid"));
    let files: Vec<Vec<u8>> = params
        .iter()
        .map(|&p| Template::generate(p).to_bytes())
        .collect();
    assert_eq!(crc32(b"123456789"), 0xcbf4_3926, "CRC-32 check value");
    let ground = lightmesh_tests::box_mesh(
        glam::Vec3::new(-1.0, -0.2, -1.0),
        glam::Vec3::new(1.0, 0.0, 1.0),
    );
    let accel = accel_grid::BruteForce::new(geometry::Triangles::new(ground));
    let strategy = (
        any::<Index>(),
        any::<Index>(),
        prop::collection::vec(template_op(), 1..4),
        0u8..4,
    );
    fuzz(
        "templates",
        &strategy,
        |(which, expect, ops, reseal), tally| {
            let k = which.index(files.len());
            let mut bytes = apply_template(&ops, files[k].clone(), params[k].ns());
            if reseal > 0 && bytes.len() >= 4 {
                let end = bytes.len() - 4;
                let crc = crc32(&bytes[..end]);
                bytes[end..].copy_from_slice(&crc.to_le_bytes());
            }
            // Usually the parameters the file was made for, sometimes others.
            let expected = if expect.index(4) == 0 {
                params[expect.index(params.len())]
            } else {
                params[k]
            };
            let Ok(t) = Template::from_bytes(&bytes, expected) else {
                return Ok(());
            };
            tally.loaded.fetch_add(1, Ordering::Relaxed);
            let ns = t.ns();
            let (lo, hi) = expected.offset_bounds();
            for c in 0..ns {
                for b in 0..ns {
                    for a in 0..ns {
                        let set = t.set_for(a, b, c);
                        prop_assert!(set.is_some(), "no set for subgrid point {a} {b} {c}");
                        let set = set.expect("checked");
                        prop_assert_eq!(set.len(), set.boundary().len() + set.interior().len());
                        for o in set.all() {
                            prop_assert!(o.iter().all(|d| (lo..=hi).contains(d)));
                        }
                    }
                }
            }
            let lmm = LmmParams {
                cc: 6,
                ki: expected.ki(),
                ns: expected.ns(),
                local_vis: LocalVisibility::Ot,
                ..LmmParams::default()
            };
            let vis = lightmesh_core::LmmVisibility::new(
                &accel,
                vec![glam::Vec3::new(0.3, 2.0, 0.1)],
                accel_grid::Accelerator::triangles(&accel).bounds(),
                lmm,
                &[lightmesh_core::ObjectSpan::closed(0..12)],
                Some(std::sync::Arc::new(t)),
            );
            prop_assert!(vis.is_ok(), "{:?}", vis.err());
            let vis = vis.expect("checked");
            let mut c = lightmesh_core::Counters::default();
            for i in 0..25 {
                let p = glam::Vec3::new(-1.0 + 0.083 * i as f32, 0.0, 0.9 - 0.075 * i as f32);
                let sp = lightmesh_core::ShadePoint {
                    p,
                    n: glam::Vec3::Y,
                    prim: 0,
                };
                let v = lightmesh_core::Visibility::visibility(&vis, &sp, 0, &mut c);
                prop_assert!((0.0..=1.0).contains(&v));
            }
            tally.rendered.fetch_add(1, Ordering::Relaxed);
            Ok(())
        },
    );
}

/// Inputs that broke a loader once: each loads or fails with a message
/// naming it, and renders when it loads.
#[test]
fn regression_inputs_load_or_fail_cleanly() {
    let dir = workspace().join("tests/data/fuzz");
    let entries = std::fs::read_dir(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    let tmp = TempDir::new("regressions");
    let templates = tmp.path("templates");
    let tally = Tally::default();
    let mut checked = 0;
    for e in entries {
        let p = e.expect("entry").path();
        if matches!(
            p.extension().and_then(|e| e.to_str()),
            Some("obj" | "gltf" | "glb" | "toml")
        ) {
            check_load(&p, &templates, &tally).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            checked += 1;
        }
    }
    assert!(checked >= 8, "{checked} regression inputs checked");
}
