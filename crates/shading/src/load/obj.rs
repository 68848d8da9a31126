//! Wavefront OBJ + MTL.
//!
//! The file is read in three steps:
//! 1. a pre-scan of our own checks every record tobj would trust or trip
//!    over (unparsable or non-finite numbers, index 0, indices out of range,
//!    normal indices without normals), so errors name the line; it also
//!    counts the `l` and `p` records, which are not surfaces;
//! 2. tobj parses a filtered copy of the text (positions, normals, faces,
//!    `o`/`g`/`usemtl` grouping) without triangulating, so every face keeps
//!    its corners; material libraries are parsed by [`super::mtl`];
//! 3. each face is triangulated by [`Triangulator`]. tobj keeps the faces in
//!    file order, so face k of its output is the k-th `f` record of the
//!    pre-scan, which gives warnings their line numbers.

use std::borrow::Cow;
use std::cell::RefCell;
use std::path::{Path, PathBuf};

use glam::{Affine2, Vec2, Vec3};

use super::builder::{Corners, SceneBuilder};
use super::images::ImageFiles;
use super::mtl::{parse_mtl, MapStatement, MtlMaterial};
use super::triangulate::{Outcome, Triangles, Triangulator};
use crate::cutout::{Channel, Cutout};
use crate::output::srgb_to_linear;
use crate::texture::{TextureMap, Wrap};
use crate::{Scene, SceneError};

pub(crate) fn load(path: &Path, images: &mut ImageFiles) -> Result<Scene, SceneError> {
    let _span = tracing::info_span!("load_obj", path = %path.display()).entered();
    let bytes = std::fs::read(path).map_err(|source| SceneError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    // NUL padding after the text (a preallocated or truncated file) is
    // dropped; a NUL inside it never occurs in text: a binary file (a GLB
    // or an image renamed) or UTF-16, whose lossy text could parse as an
    // empty scene.
    let end = bytes.iter().rposition(|&b| b != 0).map_or(0, |i| i + 1);
    let bytes = &bytes[..end];
    if let Some(at) = bytes.iter().position(|&b| b == 0) {
        return Err(SceneError::Invalid {
            path: path.to_path_buf(),
            message: format!(
                "not an OBJ text file: byte {at} is NUL (a binary file, or text in UTF-16?)"
            ),
        });
    }
    let text = String::from_utf8_lossy(bytes);
    // A UTF-8 byte order mark (some Windows tools write one) is not part
    // of the first statement.
    load_text(path, text.strip_prefix('\u{feff}').unwrap_or(&text), images)
}

/// The scene of the OBJ `text` of the file `path`, which messages name and
/// material libraries are found beside.
fn load_text(path: &Path, text: &str, images: &mut ImageFiles) -> Result<Scene, SceneError> {
    let mut b = SceneBuilder::new(path);
    let scan = prescan(text).map_err(|message| b.invalid(message))?;
    let filtered = &scan.filtered;

    let libs = MaterialLibs {
        dir: path.parent().map(Path::to_path_buf).unwrap_or_default(),
        ..MaterialLibs::default()
    };
    let options = tobj::LoadOptions {
        single_index: false,
        triangulate: false,
        ignore_points: false,
        ignore_lines: false,
    };
    let (models, _) = tobj::load_obj_buf(&mut filtered.as_bytes(), &options, |p| libs.load(p))
        .map_err(|e| b.invalid(format!("OBJ rejected by tobj: {e}")))?;

    for w in scan.warnings {
        b.warn(w);
    }
    let first_material = add_materials(&mut b, &libs, &scan.usemtl, images);
    build_triangles(&mut b, &models, &scan.faces, first_material)?;
    b.finish()
}

/// One `f` record: where it is and whether every corner names a normal
/// and a texture coordinate.
#[derive(Clone, Copy, Debug)]
struct FaceInfo {
    line: u32,
    has_normals: bool,
    has_uvs: bool,
}

#[derive(Debug, Default)]
struct Prescan {
    faces: Vec<FaceInfo>,
    /// Distinct `usemtl` names with the line of first use.
    usemtl: Vec<(String, u32)>,
    warnings: Vec<String>,
    /// The records tobj needs, cleaned up (see [`Filtered`]).
    filtered: String,
}

/// The records tobj is given, built in the same pass as the checks:
/// lines, points, smoothing groups and comments are dropped (we use none
/// of them, and tobj turns `l` records into faces); normals and texture
/// coordinates are dropped when they cannot be trusted; texture
/// coordinates are written as `vt u v` (tobj needs two numbers, the
/// format allows one to three); vertex colours are kept only when every
/// vertex has one (tobj rejects a file where only some do);
/// `usemtl`/`mtllib` get a single space after the keyword, which tobj's
/// name split needs.
struct Filtered {
    /// The `mtllib` records. tobj looks a `usemtl` name up when it reads
    /// the statement, so they all go first: a file that names its library
    /// after its first `usemtl` (legal OBJ) would otherwise lose that
    /// material silently.
    libs: String,
    body: String,
    /// `v` records, and how many of them carry a colour.
    vertices: usize,
    coloured: usize,
}

/// Which optional records [`Filtered::finish`] keeps.
#[derive(Clone, Copy, Debug)]
struct Keep {
    /// Normals are used unless a face refers to one that does not exist.
    normals: bool,
    /// Likewise texture coordinates.
    uvs: bool,
    /// Vertex colours are used when every vertex has one.
    colours: bool,
}

impl Filtered {
    fn with_capacity(n: usize) -> Self {
        Filtered {
            libs: String::new(),
            body: String::with_capacity(n),
            vertices: 0,
            coloured: 0,
        }
    }

    /// Whether every vertex has a colour (and there are vertices).
    fn all_coloured(&self) -> bool {
        self.coloured > 0 && self.coloured == self.vertices
    }

    fn line(&mut self, line: &str) {
        self.body.push_str(line);
        self.body.push('\n');
    }

    /// A vertex record, its colour included if it has one.
    fn vertex(&mut self, line: &str, coloured: bool) {
        self.vertices += 1;
        self.coloured += usize::from(coloured);
        self.line(line);
    }

    /// `vt u v` of a texture coordinate record of one to three numbers.
    fn texcoord(&mut self, uv: [f32; 2]) {
        use std::fmt::Write;
        // Shortest round-trip form: tobj reads back the same f32.
        let _ = writeln!(self.body, "vt {} {}", uv[0], uv[1]);
    }

    /// The text for tobj; `vn` records dropped unless `keep.normals`, `vt`
    /// unless `keep.uvs`, vertex colours cut off unless `keep.colours`
    /// (known only at the end of the file, so they are cut out then).
    fn finish(self, keep: Keep) -> String {
        let mut out = self.libs;
        let colours_to_cut = self.coloured > 0 && !keep.colours;
        if keep.normals && keep.uvs && !colours_to_cut {
            out.push_str(&self.body);
            return out;
        }
        for line in self.body.lines() {
            match keyword(line) {
                "vn" if !keep.normals => continue,
                "vt" if !keep.uvs => continue,
                // `v x y z r g b`: the only form with six numbers.
                "v" if colours_to_cut && line.split_whitespace().count() == 7 => {
                    out.push('v');
                    for w in line.split_whitespace().skip(1).take(3) {
                        out.push(' ');
                        out.push_str(w);
                    }
                }
                _ => out.push_str(line),
            }
            out.push('\n');
        }
        out
    }
}

/// Running counts of the records seen so far: what an index, absolute or
/// relative, may name at a face.
#[derive(Clone, Copy, Debug, Default)]
struct Counts {
    v: usize,
    vt: usize,
    vn: usize,
}

/// The statements of an OBJ or MTL text, each with the number of its first
/// line, without comments, trimmed. A `#` starts a comment at the start of
/// a line or after white space, so `1.#IND` stays a (bad) number rather
/// than becoming `1.`. A `\` at the end of a line continues the statement
/// on the next (the OBJ specification); the comment is cut first, so a
/// `\` inside a comment continues nothing.
pub(super) fn records(text: &str) -> Records<'_> {
    Records {
        rest: text,
        line: 0,
    }
}

/// See [`records`].
pub(super) struct Records<'a> {
    /// The text not read yet.
    rest: &'a str,
    /// The number of the last line read.
    line: u32,
}

impl<'a> Records<'a> {
    /// The next line without its end. `\n`, `\r\n` and a lone `\r` (classic
    /// Mac OS) all end one, so a file from any platform has the same lines.
    fn next_line(&mut self) -> Option<&'a str> {
        if self.rest.is_empty() {
            return None;
        }
        // A byte search: both ends are ASCII, which never occurs inside a
        // multi-byte UTF-8 sequence (a `char` pattern decoded every
        // character and took most of the load time).
        let end = self
            .rest
            .bytes()
            .position(|b| b == b'\n' || b == b'\r')
            .unwrap_or(self.rest.len());
        let (line, tail) = self.rest.split_at(end);
        let eol = if tail.starts_with("\r\n") {
            2
        } else {
            tail.len().min(1)
        };
        self.rest = &tail[eol..];
        self.line += 1;
        Some(line)
    }
}

impl<'a> Iterator for Records<'a> {
    type Item = (u32, Cow<'a, str>);

    fn next(&mut self) -> Option<Self::Item> {
        let line = strip_comment(self.next_line()?).trim();
        let first = self.line;
        let Some(head) = line.strip_suffix('\\') else {
            return Some((first, Cow::Borrowed(line)));
        };
        // One buffer for the whole statement: copying it again for each
        // continued line was quadratic (100,000 of them took 15 s).
        let mut joined = head.to_owned();
        while let Some(next) = self.next_line() {
            let next = strip_comment(next).trim();
            joined.push(' ');
            match next.strip_suffix('\\') {
                Some(more) => joined.push_str(more),
                None => {
                    joined.push_str(next);
                    break;
                }
            }
        }
        Some((first, Cow::Owned(joined.trim().to_owned())))
    }
}

/// `line` up to its comment: the OBJ and MTL rule, so that a material
/// named `wood#2` is the same name in both files.
pub(super) fn strip_comment(line: &str) -> &str {
    let bytes = line.as_bytes();
    let mut from = 0;
    while let Some(k) = bytes[from..].iter().position(|&b| b == b'#') {
        let i = from + k;
        if i == 0 || bytes[i - 1].is_ascii_whitespace() {
            return &line[..i];
        }
        from = i + 1;
    }
    line
}

fn keyword(line: &str) -> &str {
    line.split_whitespace().next().unwrap_or("")
}

/// Checks the records and filters them for tobj, in one pass; an `Err`
/// is the message for [`SceneError::Invalid`].
fn prescan(text: &str) -> Result<Prescan, String> {
    let mut seen = Counts::default();
    let mut scan = Prescan::default();
    let mut bad_normal: Option<String> = None;
    let mut bad_uv: Option<String> = None;
    let (mut lines_skipped, mut points_skipped, mut empty_usemtl) = (0usize, 0usize, 0usize);
    let mut unknown = Unknown::default();
    let mut statements = 0usize;
    let mut out = Filtered::with_capacity(text.len());
    for (no, line) in records(text) {
        let line: &str = &line;
        let at = |msg: String| format!("line {no}: {msg}");
        let mut words = line.split_whitespace();
        let key = words.next().unwrap_or("");
        statements += usize::from(!key.is_empty());
        match key {
            "v" => {
                let coloured = check_position(words).map_err(at)?;
                seen.v += 1;
                out.vertex(line, coloured);
            }
            "vn" => {
                if let Err(e) = check_numbers(words, 3, "normal") {
                    bad_normal.get_or_insert(at(e));
                }
                seen.vn += 1;
                out.line(line);
            }
            "vt" => {
                match parse_texcoord(words) {
                    // `vt u v` as tobj reads it: copied, not reformatted.
                    Ok((_, 2)) => out.line(line),
                    Ok((uv, _)) => out.texcoord(uv),
                    Err(e) => {
                        bad_uv.get_or_insert(at(e));
                        out.texcoord([0.0; 2]);
                    }
                }
                seen.vt += 1;
            }
            "f" => {
                let mut bad = BadRefs {
                    normal: &mut bad_normal,
                    uv: &mut bad_uv,
                };
                let (has_uvs, has_normals) = check_face(words, seen, &mut bad, no).map_err(at)?;
                scan.faces.push(FaceInfo {
                    line: no,
                    has_normals,
                    has_uvs,
                });
                out.line(line);
            }
            "o" | "g" => out.line(line),
            "l" => lines_skipped += 1,
            "p" => points_skipped += 1,
            "usemtl" => {
                let name = line["usemtl".len()..].trim();
                if name.is_empty() {
                    empty_usemtl += 1;
                } else if !scan.usemtl.iter().any(|(n, _)| n == name) {
                    scan.usemtl.push((name.to_string(), no));
                }
                push_named(&mut out.body, "usemtl", line);
            }
            "mtllib" => push_named(&mut out.libs, "mtllib", line),
            "" => {}
            k if IGNORED.contains(&k) => {}
            k => unknown.add(k, no),
        }
    }
    if statements > 0 && unknown.count == statements {
        return Err(format!(
            "no OBJ statement in the file (line {}: `{}` is not one): is it an OBJ file?",
            unknown.first_line, unknown.names[0]
        ));
    }
    if let Some(w) = unknown.warning() {
        scan.warnings.push(w);
    }
    let keep = Keep {
        normals: bad_normal.is_none(),
        uvs: bad_uv.is_none(),
        colours: out.all_coloured(),
    };
    if out.coloured > 0 && !keep.colours {
        scan.warnings.push(format!(
            "vertex colours ignored: only {} of {} vertices have one",
            out.coloured, out.vertices
        ));
    }
    scan.filtered = out.finish(keep);
    if let Some(why) = bad_normal {
        scan.warnings.push(format!(
            "vertex normals ignored ({why}): geometric normals used"
        ));
    }
    if let Some(why) = bad_uv {
        scan.warnings.push(format!(
            "texture coordinates ignored ({why}): no texture is read"
        ));
    }
    if lines_skipped > 0 {
        scan.warnings.push(format!(
            "{lines_skipped} line records skipped: lines are not surfaces"
        ));
    }
    if points_skipped > 0 {
        scan.warnings.push(format!(
            "{points_skipped} point records skipped: points are not surfaces"
        ));
    }
    if empty_usemtl > 0 {
        scan.warnings.push(format!(
            "{empty_usemtl} usemtl records without a name ignored"
        ));
    }
    Ok(scan)
}

/// Statements of the OBJ specification that carry nothing we draw
/// (parameter-space vertices, smoothing and merging groups, display and
/// rendering attributes) and are skipped without a word. Free-form
/// geometry (`cstype`, `curv`, `surf`, ...) is not among them: a file of
/// curves and surfaces renders without them, so it is reported.
const IGNORED: &[&str] = &[
    "vp",
    "s",
    "mg",
    "lod",
    "usemap",
    "maplib",
    "shadow_obj",
    "trace_obj",
    "bevel",
    "c_interp",
    "d_interp",
];

/// Statements of unknown kinds: how many, the first few names, and the
/// line of the first.
#[derive(Debug, Default)]
struct Unknown {
    count: usize,
    names: Vec<String>,
    first_line: u32,
}

impl Unknown {
    /// Names listed in the warning.
    const LISTED: usize = 5;

    fn add(&mut self, keyword: &str, line: u32) {
        if self.count == 0 {
            self.first_line = line;
        }
        self.count += 1;
        if self.names.len() < Self::LISTED && !self.names.iter().any(|n| n == keyword) {
            // A binary or foreign file's "keywords" can be long: cut them.
            self.names.push(keyword.chars().take(16).collect());
        }
    }

    fn warning(&self) -> Option<String> {
        if self.count == 0 {
            return None;
        }
        let names: Vec<String> = self.names.iter().map(|n| format!("`{n}`")).collect();
        let s = if self.count == 1 { "" } else { "s" };
        Some(format!(
            "{} statement{s} of unknown or unsupported kinds skipped, the first on line {} ({})",
            self.count,
            self.first_line,
            names.join(", ")
        ))
    }
}

/// `v x y z`, `v x y z w` or `v x y z r g b` (the colour is ignored): the
/// forms of the OBJ specification and of the vertex-colour extension that
/// tobj reads. Anything else (a fifth number, a word) is an error, not
/// silently dropped: it is a broken or misread file. Returns whether the
/// record carries a colour (which the text for tobj leaves out).
fn check_position<'a>(words: impl Iterator<Item = &'a str>) -> Result<bool, String> {
    // The first seven words (the longest form and one more) and the
    // count: no allocation for the records that make up most files.
    let mut w = [""; 7];
    let mut n = 0;
    for word in words {
        if let Some(slot) = w.get_mut(n) {
            *slot = word;
        }
        n += 1;
    }
    if n < 3 {
        return Err(format!("vertex record needs 3 coordinates, got {n}"));
    }
    let xyz = parse_numbers::<3>(&w[..3], "vertex coordinate")?;
    match &w[3..n.min(7)] {
        _ if n > 7 => Err(format!(
            "vertex record has {} values after its coordinates: expected none, \
             a weight w, or a colour r g b",
            n - 3
        )),
        [] => Ok(false),
        [weight] => {
            let [w] = parse_numbers::<1>(&[weight], "vertex weight")?;
            if w == 0.0 || xyz.iter().any(|c| !(c / w).is_finite()) {
                return Err(format!("vertex weight {w} gives a non-finite position"));
            }
            Ok(false)
        }
        rgb @ [_, _, _] => parse_numbers::<3>(rgb, "vertex colour").map(|_| true),
        extra => Err(format!(
            "vertex record has {} values after its coordinates (`{}`): expected none, \
             a weight w, or a colour r g b",
            extra.len(),
            extra.join(" ")
        )),
    }
}

fn check_numbers<'a>(
    words: impl Iterator<Item = &'a str>,
    n: usize,
    what: &str,
) -> Result<(), String> {
    let mut got = 0;
    for w in words.take(n) {
        parse_numbers::<1>(&[w], what)?;
        got += 1;
    }
    if got < n {
        return Err(format!("{what} record needs {n} numbers, got {got}"));
    }
    Ok(())
}

/// The `N` numbers of `words` (which has `N` entries), each finite.
fn parse_numbers<const N: usize>(words: &[&str], what: &str) -> Result<[f32; N], String> {
    let mut out = [0.0; N];
    for (x, w) in out.iter_mut().zip(words) {
        *x = match w.parse::<f32>() {
            Ok(x) if x.is_finite() => x,
            Ok(_) => return Err(format!("{what} `{w}` is not a finite number")),
            Err(_) => return Err(format!("cannot parse {what} `{w}`")),
        };
    }
    Ok(out)
}

/// `vt u [v [w]]`: u and v (v is 0 when left out, w is not used), each
/// finite, and how many numbers the record has. No allocation: a file has
/// as many of these records as vertices.
fn parse_texcoord<'a>(words: impl Iterator<Item = &'a str>) -> Result<([f32; 2], usize), String> {
    let mut uv = [0.0; 2];
    let mut n = 0;
    for w in words {
        let x = parse_numbers::<1>(&[w], "texture coordinate")?[0];
        if let Some(slot) = uv.get_mut(n) {
            *slot = x;
        }
        n += 1;
    }
    if !(1..=3).contains(&n) {
        return Err(format!(
            "texture coordinate record needs 1 to 3 numbers, got {n}"
        ));
    }
    Ok((uv, n))
}

/// Where [`check_face`] records the first reference to a normal or a
/// texture coordinate that does not exist, which turns that kind off for
/// the file.
struct BadRefs<'a> {
    normal: &'a mut Option<String>,
    uv: &'a mut Option<String>,
}

/// Checks the corners `v`, `v/vt`, `v//vn`, `v/vt/vn` of a face. Vertex
/// index errors are fatal; a normal or texture index that names nothing
/// turns the file's normals or texture coordinates off (recorded in `bad`).
/// Returns whether every corner names a texture coordinate, and whether
/// every corner names a normal.
fn check_face<'a>(
    corners: impl Iterator<Item = &'a str>,
    seen: Counts,
    bad: &mut BadRefs,
    line: u32,
) -> Result<(bool, bool), String> {
    let (mut all_uvs, mut all_normals) = (true, true);
    for corner in corners {
        let mut split = corner.split('/');
        let parts = [split.next(), split.next(), split.next()].map(Option::unwrap_or_default);
        let given = 1 + corner.bytes().filter(|&b| b == b'/').count();
        if given > 3 {
            return Err(format!(
                "face corner `{corner}` has more than three indices"
            ));
        }
        let index = |s: &str| {
            s.parse::<i64>()
                .map_err(|_| format!("cannot parse index `{s}` in face corner `{corner}`"))
        };
        let v = index(parts[0])?;
        resolve(v, seen.v).map_err(|e| format!("vertex {e} in face corner `{corner}`"))?;
        match parts.get(1).filter(|s| !s.is_empty()) {
            Some(vt) => {
                let vt = index(vt)?;
                if let Err(e) = resolve(vt, seen.vt) {
                    bad.uv
                        .get_or_insert(format!("line {line}: texture coordinate {e}"));
                }
            }
            None => all_uvs = false,
        }
        match parts.get(2).filter(|s| !s.is_empty()) {
            Some(vn) => {
                let vn = index(vn)?;
                if let Err(e) = resolve(vn, seen.vn) {
                    bad.normal.get_or_insert(format!("line {line}: normal {e}"));
                }
            }
            None => all_normals = false,
        }
    }
    Ok((all_uvs, all_normals))
}

/// Checks a 1-based OBJ index against the `seen` records before the face:
/// positive ones count from the file's first record, negative ones back
/// from the latest. A record defined after the face is not allowed (tobj
/// would resolve it only if it came before the face's group ended, and
/// fail without a line otherwise).
fn resolve(index: i64, seen: usize) -> Result<(), String> {
    if index == 0 {
        return Err("index 0 is invalid (OBJ indices start at 1)".to_string());
    }
    if index > 0 {
        if index as u64 > seen as u64 {
            return Err(format!(
                "index {index} is out of range (only {seen} defined before this face)"
            ));
        }
    } else if index.unsigned_abs() > seen as u64 {
        return Err(format!(
            "relative index {index} reaches before the first (only {seen} defined so far)"
        ));
    }
    Ok(())
}

/// `kw name` and a newline for the record `line` of keyword `kw`, with one
/// space, which tobj's name split needs; nothing when it names nothing.
fn push_named(out: &mut String, kw: &str, line: &str) {
    let name = line[kw.len()..].trim();
    if name.is_empty() {
        return;
    }
    out.push_str(kw);
    out.push(' ');
    out.push_str(name);
    out.push('\n');
}

/// Material libraries loaded for tobj: tobj gets only the names (to map
/// `usemtl` to indices), the materials themselves come from [`parse_mtl`]
/// in the same order.
#[derive(Debug, Default)]
struct MaterialLibs {
    dir: PathBuf,
    materials: RefCell<Vec<MtlMaterial>>,
    warnings: RefCell<Vec<String>>,
}

impl MaterialLibs {
    /// Loads the library tobj names. `mtllib a.mtl b.mtl` names two
    /// libraries, which tobj passes on as one name; it is split at white
    /// space unless a file has the whole name.
    fn load(&self, name: &Path) -> tobj::MTLLoadResult {
        let whole = name.to_string_lossy();
        if self.dir.join(name).is_file() || !whole.contains(char::is_whitespace) {
            return self.load_one(name);
        }
        let (mut names, mut map) = (Vec::new(), Vec::new());
        for part in whole.split_whitespace() {
            let (n, m) = self.load_one(Path::new(part))?;
            let offset = names.len();
            map.extend(m.into_iter().map(|(k, i)| (k, i + offset)));
            names.extend(n);
        }
        Ok((names, map.into_iter().collect()))
    }

    fn load_one(&self, name: &Path) -> tobj::MTLLoadResult {
        let path = self.dir.join(name);
        let text = match std::fs::read(&path) {
            Ok(bytes) => String::from_utf8_lossy(&bytes).into_owned(),
            Err(e) => {
                self.warnings.borrow_mut().push(format!(
                    "{}: cannot read material library ({e}): its materials fall back to the default",
                    path.display()
                ));
                return Ok((Vec::new(), Default::default()));
            }
        };
        let (mut mats, problems) = parse_mtl(&text);
        for m in &mut mats {
            for map in [&mut m.kd_map, &mut m.d_map].into_iter().flatten() {
                map.library = path.clone();
            }
        }
        let mut warnings = self.warnings.borrow_mut();
        for p in problems {
            warnings.push(format!("{}: {p} (statement ignored)", path.display()));
        }
        for note in mats.iter().filter_map(MtlMaterial::mirror_clamp_note) {
            warnings.push(format!("{}: {note}", path.display()));
        }
        drop(warnings);
        // Later definitions of a name win, as in tobj.
        let map = mats
            .iter()
            .enumerate()
            .map(|(i, m)| (m.name.clone(), i))
            .collect();
        let names = mats
            .iter()
            .map(|m| tobj::Material {
                name: m.name.clone(),
                ..tobj::Material::default()
            })
            .collect();
        self.materials.borrow_mut().extend(mats);
        Ok((names, map))
    }
}

/// A texture file named in a library in `dir`. Tried in turn, the first
/// that exists wins: the name relative to `dir` (or absolute); with
/// backslashes as slashes (Windows tools write `textures\wood.png`); its
/// last component beside the library and in `textures/` there (a model
/// moved off the machine that wrote `C:\Users\me\wood.png`); and each of
/// those spelt with other letter case (`Wood.PNG` for `wood.png`, as
/// Windows' file systems do not tell apart). None exists: the name as
/// given, whose error names it.
fn texture_path(dir: &Path, name: &Path) -> PathBuf {
    let given = dir.join(name);
    let text = name.to_string_lossy().replace('\\', "/");
    let slashed = dir.join(&text);
    let base = text.rsplit('/').next().unwrap_or_default();
    let candidates = [
        given.clone(),
        slashed,
        dir.join(base),
        dir.join("textures").join(base),
    ];
    if let Some(found) = candidates.iter().find(|p| p.is_file()) {
        return found.clone();
    }
    candidates
        .iter()
        .find_map(|p| with_other_case(p))
        .unwrap_or(given)
}

/// A file in `path`'s folder whose name equals `path`'s but for letter
/// case.
fn with_other_case(path: &Path) -> Option<PathBuf> {
    let name = path.file_name()?.to_str()?;
    std::fs::read_dir(path.parent()?)
        .ok()?
        .filter_map(Result::ok)
        .map(|e| e.path())
        .find(|p| {
            p.is_file()
                && p.file_name()
                    .and_then(|n| n.to_str())
                    .is_some_and(|n| n.eq_ignore_ascii_case(name))
        })
}

/// Adds every library material to the scene in tobj's order and warns
/// about `usemtl` names no library defines. Returns the scene index of
/// tobj's material 0.
fn add_materials(
    b: &mut SceneBuilder,
    libs: &MaterialLibs,
    usemtl: &[(String, u32)],
    images: &mut ImageFiles,
) -> u32 {
    for w in libs.warnings.borrow_mut().drain(..) {
        b.warn(w);
    }
    let mats = libs.materials.borrow();
    let first = b.material_count();
    let count = |f: fn(&MtlMaterial) -> bool| mats.iter().filter(|m| f(m)).count();
    let (other_maps, transparent, emissive) = (
        count(|m| m.other_maps),
        count(|m| m.transparent),
        count(|m| m.emissive),
    );
    // Only the materials the OBJ uses find and read their textures: a
    // library shared by many models can name hundreds, and looking for a
    // missing file lists folders.
    let used = |m: &MtlMaterial| usemtl.iter().any(|(name, _)| *name == m.name);
    let file = |m: &MtlMaterial, map: &Option<MapStatement>| {
        let map = map.as_ref().filter(|_| used(m))?;
        let dir = map.library.parent().unwrap_or(Path::new(""));
        Some(texture_path(dir, &map.file))
    };
    let files: Vec<[Option<PathBuf>; 2]> = mats
        .iter()
        .map(|m| [file(m, &m.kd_map), file(m, &m.d_map)])
        .collect();
    images.prefetch(files.iter().flatten().flatten().map(PathBuf::as_path));
    for (m, [kd_file, d_file]) in mats.iter().zip(&files) {
        let mut material = m.to_material();
        if let (Some(map), Some(file)) = (&m.kd_map, kd_file) {
            material.kd_map = texture_map(b, images, map, file, &m.name, MapUse::Colour);
        }
        if let (Some(map), Some(file)) = (&m.d_map, d_file) {
            material.cutout = texture_map(b, images, map, file, &m.name, MapUse::Cutout)
                .map(|tm| dissolve_cutout(map, tm));
        }
        b.add_material(material);
    }
    if other_maps > 0 {
        b.warn(format!(
            "{other_maps} materials have texture maps other than map_Kd (bump, specular, ...): those are ignored"
        ));
    }
    b.warn_unrendered(transparent, emissive);
    let unknown: Vec<String> = usemtl
        .iter()
        .filter(|(name, _)| !mats.iter().any(|m| &m.name == name))
        .map(|(name, line)| format!("`{name}` (line {line})"))
        .collect();
    if !unknown.is_empty() {
        b.warn(format!(
            "usemtl names materials no material library defines: {}; the default material is used",
            unknown.join(", ")
        ));
    }
    first
}

/// What a map statement gives its material.
#[derive(Clone, Copy, PartialEq)]
enum MapUse {
    /// `map_Kd`: the colour.
    Colour,
    /// `map_d`: the cut-out.
    Cutout,
}

impl MapUse {
    /// What the material does without it.
    fn fallback(self) -> &'static str {
        match self {
            MapUse::Colour => "keeps its plain Kd",
            MapUse::Cutout => "stays solid (its map_d cut-out is lost)",
        }
    }
}

/// The cut-out of a `map_d` statement read as `tm`: kept where the
/// channel `-imfchan` names (`m`atte is alpha; `z`, depth, has no meaning
/// here and reads as luminance), or else the image's alpha if it has any
/// and its luminance if not, is at least 0.5. The scalar `d` does not
/// scale it: exporters write `d 0` for opaque as often as for invisible.
fn dissolve_cutout(map: &MapStatement, tm: TextureMap) -> Cutout {
    let channel = match map.channel {
        Some('r') => Channel::Red,
        Some('g') => Channel::Green,
        Some('b') => Channel::Blue,
        Some('m') => Channel::Alpha,
        Some(_) => Channel::Luminance,
        None => Cutout::channel_of(&tm.texture),
    };
    Cutout {
        map: Some(tm),
        channel,
        factor: 1.0,
        cutoff: Cutout::DEFAULT_CUTOFF,
    }
}

/// The texture of a `map_Kd` or `map_d` statement, read from `file` (its
/// name resolved by [`texture_path`]), or `None` with a warning ending in
/// what the material does without it when the image cannot be used. The coordinates' `-o` and `-s` apply in the OBJ's own frame (v
/// up), which the loader has flipped: u' = s u + o, and v' = 1 - (s (1 - v) + o).
fn texture_map(
    b: &mut SceneBuilder,
    images: &mut ImageFiles,
    map: &MapStatement,
    file: &Path,
    material: &str,
    role: MapUse,
) -> Option<TextureMap> {
    let fallback = role.fallback();
    let at = |map: &MapStatement| format!("(line {} of {})", map.line, map.library.display());
    let texture = match images.get(file) {
        Ok(Some(t)) => t,
        // Said once for the file; a lost cut-out changes the geometry, so
        // each material that loses one says so too.
        Ok(None) if role == MapUse::Cutout => {
            b.warn(format!(
                "{}: cannot be read (see above): material `{material}` {} {fallback}",
                file.display(),
                at(map)
            ));
            return None;
        }
        Ok(None) => return None,
        Err(e) => {
            b.warn(format!("{e}: material `{material}` {} {fallback}", at(map)));
            return None;
        }
    };
    let (o, s) = (map.offset, map.scale);
    Some(TextureMap {
        transform: Affine2::from_scale_angle_translation(s, 0.0, Vec2::new(o.x, 1.0 - s.y - o.y)),
        wrap: [if map.clamp {
            Wrap::ClampToEdge
        } else {
            Wrap::Repeat
        }; 2],
        ..TextureMap::new(texture)
    })
}

/// How often a kind of polygon problem occurred, and its first line.
#[derive(Debug, Default)]
struct Tally {
    count: usize,
    first_line: u32,
}

impl Tally {
    fn add(&mut self, line: u32) {
        if self.count == 0 {
            self.first_line = line;
        }
        self.count += 1;
    }

    fn report(&self, b: &mut SceneBuilder, what: &str) {
        if self.count > 0 {
            b.warn(format!(
                "{} {what} (first at line {})",
                self.count, self.first_line
            ));
        }
    }
}

fn build_triangles(
    b: &mut SceneBuilder,
    models: &[tobj::Model],
    faces: &[FaceInfo],
    first_material: u32,
) -> Result<(), SceneError> {
    let _span = tracing::info_span!("triangulate", faces = faces.len()).entered();
    let mut emit = FaceEmitter::default();
    let mut face_no = 0usize;
    let mut current_name: Option<&str> = None;
    b.reserve(faces.len());
    for model in models {
        let mesh = &model.mesh;
        if current_name != Some(model.name.as_str()) {
            b.begin_object(&model.name);
            current_name = Some(&model.name);
        }
        let material = match mesh.material_id {
            Some(id) => first_material + id as u32,
            None => b.default_material(),
        };
        // tobj leaves `face_arities` empty when every face is a triangle.
        let n_faces = if mesh.face_arities.is_empty() {
            mesh.indices.len() / 3
        } else {
            mesh.face_arities.len()
        };
        let mut offset = 0usize;
        for k in 0..n_faces {
            let arity = mesh.face_arities.get(k).map_or(3, |&a| a as usize);
            let info = faces.get(face_no).copied();
            face_no += 1;
            emit.face(b, mesh, offset..offset + arity, info, material)?;
            offset += arity;
        }
    }
    debug_assert_eq!(
        face_no,
        faces.len(),
        "tobj's faces do not match the f records"
    );
    emit.report(b);
    Ok(())
}

/// Triangulates faces into the builder, reusing its buffers, and counts
/// the faces that needed care.
#[derive(Debug, Default)]
struct FaceEmitter {
    triangulator: Triangulator,
    out: Triangles,
    corners: Vec<Vec3>,
    normals: Vec<Vec3>,
    uvs: Vec<Vec2>,
    colours: Vec<Vec3>,
    degenerate: Tally,
    crossing: Tally,
    fan: Tally,
}

impl FaceEmitter {
    /// Adds the face whose corners are `mesh.indices[range]`.
    fn face(
        &mut self,
        b: &mut SceneBuilder,
        mesh: &tobj::Mesh,
        range: std::ops::Range<usize>,
        info: Option<FaceInfo>,
        material: u32,
    ) -> Result<(), SceneError> {
        self.corners.clear();
        self.colours.clear();
        for &i in mesh.indices.get(range.clone()).unwrap_or(&[]) {
            let p = vec3_at(&mesh.positions, i)
                .ok_or_else(|| b.invalid("tobj returned a corner without a position"))?;
            self.corners.push(p);
            // OBJ vertex colours are display values, as MeshLab and
            // Blender write and read them: sRGB, decoded to the linear
            // light k_d is in.
            self.colours
                .extend(vec3_at(&mesh.vertex_color, i).map(|c| c.map(srgb_to_linear)));
        }
        self.uvs.clear();
        if info.is_some_and(|f| f.has_uvs) && !mesh.texcoords.is_empty() {
            for &i in mesh.texcoord_indices.get(range.clone()).unwrap_or(&[]) {
                let (u, v) = (
                    mesh.texcoords.get(2 * i as usize),
                    mesh.texcoords.get(2 * i as usize + 1),
                );
                if let (Some(&u), Some(&v)) = (u, v) {
                    // OBJ's v points up the image, ours down from its top.
                    self.uvs.push(Vec2::new(u, 1.0 - v));
                }
            }
        }
        self.normals.clear();
        if info.is_some_and(|f| f.has_normals) && !mesh.normals.is_empty() {
            for &i in mesh.normal_indices.get(range).unwrap_or(&[]) {
                self.normals.extend(vec3_at(&mesh.normals, i));
            }
        }
        let line = info.map_or(0, |f| f.line);
        match self.triangulator.triangulate(&self.corners, &mut self.out) {
            Outcome::Clean => {}
            Outcome::Degenerate => self.degenerate.add(line),
            Outcome::SelfIntersecting => self.crossing.add(line),
            Outcome::FanFallback => self.fan.add(line),
        }
        let (corners, extra) = (&self.corners, &self.out.extra);
        let point = |i: u32| {
            corners
                .get(i as usize)
                .or_else(|| extra.get(i as usize - corners.len()))
                .copied()
        };
        // Points added where a face crosses itself get the face's normal.
        let face_normal = if extra.is_empty() {
            Vec3::ZERO
        } else {
            polygon_normal(corners)
        };
        let normal = |i: u32| self.normals.get(i as usize).copied().unwrap_or(face_normal);
        let with_normals = !corners.is_empty() && self.normals.len() == corners.len();
        // Points added where a face crosses itself have no coordinates:
        // such a face reads no texture.
        let with_uvs = extra.is_empty() && !corners.is_empty() && self.uvs.len() == corners.len();
        let uv = |i: u32| self.uvs[i as usize];
        // Nor colours: such a face is white.
        let with_colours =
            extra.is_empty() && !corners.is_empty() && self.colours.len() == corners.len();
        let colour = |i: u32| self.colours[i as usize];
        for t in &self.out.tris {
            if let (Some(p0), Some(p1), Some(p2)) = (point(t[0]), point(t[1]), point(t[2])) {
                let corners = Corners {
                    normals: with_normals.then(|| t.map(normal)),
                    uv: with_uvs.then(|| t.map(uv)),
                    color: with_colours.then(|| t.map(colour)),
                };
                b.push([p0, p1, p2], corners, material);
            }
        }
        Ok(())
    }

    fn report(&self, b: &mut SceneBuilder) {
        self.degenerate.report(
            b,
            "faces with fewer than three distinct corners or no area skipped",
        );
        self.crossing.report(
            b,
            "self-intersecting faces triangulated by the non-zero winding rule",
        );
        self.fan.report(
            b,
            "faces the triangulator could not handle were fan-triangulated",
        );
    }
}

fn vec3_at(data: &[f32], i: u32) -> Option<Vec3> {
    let i = i as usize * 3;
    data.get(i..i + 3).map(Vec3::from_slice)
}

/// Newell normal of the corners: the shading normal of points the
/// triangulator adds where a face crosses itself.
fn polygon_normal(corners: &[Vec3]) -> Vec3 {
    let n = corners.len();
    (0..n)
        .map(|i| corners[i].cross(corners[(i + 1) % n]))
        .sum::<Vec3>()
        .normalize_or_zero()
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;

    /// A fresh directory (tempfile's, removed on drop, also when the test
    /// panics): for tests that need files beside each other (an OBJ and
    /// its library, a scene file and its meshes).
    pub(in crate::load) struct TestDir(tempfile::TempDir);

    impl TestDir {
        pub(in crate::load) fn new(name: &str) -> Self {
            let dir = tempfile::Builder::new()
                .prefix(&format!("lightmesh-shading-{name}-"))
                .tempdir()
                .expect("create the test directory");
            TestDir(dir)
        }

        pub(in crate::load) fn path(&self, name: &str) -> PathBuf {
            self.0.path().join(name)
        }

        pub(in crate::load) fn write(&self, name: &str, text: &str) -> PathBuf {
            let path = self.0.path().join(name);
            std::fs::write(&path, text).expect("write a test file");
            path
        }
    }

    fn load_str(text: &str) -> Result<Scene, SceneError> {
        load_text(Path::new("test.obj"), text, &mut ImageFiles::default())
    }

    fn load(path: &Path) -> Result<Scene, SceneError> {
        super::load(path, &mut ImageFiles::default())
    }

    fn error_of(text: &str) -> String {
        match load_str(text) {
            Ok(_) => panic!("loaded: {text:?}"),
            Err(e) => e.to_string(),
        }
    }

    #[test]
    fn a_lone_carriage_return_ends_a_line() {
        let s = load_str("v 0 0 0\rv 1 0 0\rv 1 1 0\rf 1 2 3\r").expect("CR-only OBJ");
        assert_eq!(s.triangles.len(), 1, "{:?}", s.warnings);
        assert!(s.warnings.is_empty(), "{:?}", s.warnings);
        let lines: Vec<_> = records("a\rb\r\nc\n\rd\r\r\ne")
            .map(|(no, l)| (no, l.into_owned()))
            .collect();
        let want = [
            (1, "a"),
            (2, "b"),
            (3, "c"),
            (4, ""),
            (5, "d"),
            (6, ""),
            (7, "e"),
        ];
        assert_eq!(lines, want.map(|(n, l)| (n, l.to_string())));
    }

    #[test]
    fn a_backslash_continues_a_statement_on_the_next_line() {
        let quad = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 \\\n 3 4\n";
        let s = load_str(quad).expect("continued face");
        assert_eq!(s.triangles.len(), 2, "{:?}", s.warnings);
        let s = load_str("v 0 0 \\\n 0\nv 1 0 0\nv 1 1 0\nf 1 2 3\n").expect("continued vertex");
        assert_eq!(s.triangles.len(), 1, "{:?}", s.warnings);
        // Messages give the statement's first line; a `\` in a comment
        // continues nothing.
        let e = error_of("# two \\\nv 0 0 0\nf 1 \\\n1 \\\n 1 9\nv 1 1 1\n");
        assert!(e.contains("line 3:") && e.contains("index 9"), "{e}");
        let lines: Vec<_> = records("a \\\nb\\\r\nc\nd").map(|(no, _)| no).collect();
        assert_eq!(lines, [1, 4]);
    }

    #[test]
    fn a_vertex_takes_a_weight_or_a_colour_and_nothing_else() {
        let tri = "f 1 2 3\n";
        for vs in [
            "v 0 0 0\nv 1 0 0\nv 1 1 0\n",
            "v 0 0 0 1\nv 1 0 0 2\nv 1 1 0 0.5\n",
            "v 0 0 0 1 0 0\nv 1 0 0 0 1 0\nv 1 1 0 0 0 1\n",
        ] {
            let s = load_str(&format!("{vs}{tri}")).expect(vs);
            assert_eq!(s.triangles.len(), 1, "{vs}");
        }
        for (v, needle) in [
            ("v 1 1 0 junk", "cannot parse vertex weight `junk`"),
            ("v 1 1 0 1 2", "2 values after its coordinates (`1 2`)"),
            ("v 1 1 0 1 0 0 extra", "4 values after its coordinates"),
            ("v 1 1 0 red green blue", "cannot parse vertex colour `red`"),
        ] {
            let e = error_of(&format!("v 0 0 0\nv 1 0 0\n{v}\n{tri}"));
            assert!(e.contains("test.obj") && e.contains("line 3:"), "{v}: {e}");
            assert!(e.contains(needle), "{v}: {e}");
        }
    }

    /// `Ks 1.5` is a legal highlight; under `illum 3` the mirror term it
    /// also gives is clamped to 1 with a warning, not an error about a kr
    /// the file never wrote.
    #[test]
    fn a_mirror_with_ks_above_one_loads_with_its_reflectance_clamped() {
        let dir = TestDir::new("bright-mirror");
        dir.write(
            "bright.mtl",
            "newmtl shiny\nKd 0.2 0.2 0.2\nKs 1.5 1.5 1.5\nNs 50\nillum 3\n",
        );
        let obj = dir.write(
            "bright.obj",
            "mtllib bright.mtl\nv -1 -1 0\nv 1 -1 0\nv 1 1 0\nusemtl shiny\nf 1 2 3\n",
        );
        let s = load(&obj).expect("a bright mirror loads");
        let m = s
            .materials
            .iter()
            .find(|m| m.name == "shiny")
            .expect("shiny");
        assert_eq!((m.ks, m.kr), (Vec3::splat(1.5), Vec3::ONE));
        let w = s.warnings.join("\n");
        for needle in [
            "bright.mtl",
            "`shiny`",
            "`Ks 1.5 1.5 1.5` (line 3)",
            "`illum 3` (line 5)",
        ] {
            assert!(w.contains(needle), "no {needle}: {w}");
        }
    }

    fn write_png(dir: &TestDir, name: &str, w: u32, h: u32) -> PathBuf {
        let path = dir.path(name);
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent).expect("texture folder");
        }
        image::RgbaImage::from_fn(w, h, |x, y| {
            image::Rgba([x as u8 * 40, y as u8 * 40, 0, 255])
        })
        .save(&path)
        .expect("write a png");
        path
    }

    /// `vt` records reach the triangles with v flipped (OBJ's v points up
    /// the image), `vt u` alone means v = 0, and `map_Kd` with `-s`/`-o`
    /// finds its file beside the library, in a folder named with a
    /// backslash as Windows tools write it.
    #[test]
    fn texture_coordinates_and_map_kd_reach_the_scene() {
        let dir = TestDir::new("textured");
        write_png(&dir, "tex/wood.png", 4, 2);
        dir.write(
            "t.mtl",
            "newmtl wood\nKd 1 1 1\nmap_Kd -s 2 1 -o 0.5 0 tex\\wood.png\n",
        );
        let obj = dir.write(
            "t.obj",
            "mtllib t.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0.25 0\nvt 1\nvt 0 1\n\
             usemtl wood\nf 1/1 2/2 3/3\nf 1 3 4\n",
        );
        let s = load(&obj).expect("loads");
        assert!(s.warnings.is_empty(), "{:?}", s.warnings);
        let uvs = s.uvs.as_ref().expect("texture coordinates");
        assert_eq!(
            uvs[0],
            [
                Vec2::new(0.0, 1.0),
                Vec2::new(1.0, 0.75),
                Vec2::new(1.0, 1.0)
            ]
        );
        assert_eq!(uvs[1], [Vec2::ZERO; 3], "a face without vt has none");
        let m = &s.materials[s.material_of[0] as usize];
        let map = m.kd_map.as_ref().expect("map_Kd read");
        assert_eq!(map.texture.size(), (4, 2));
        // (u, v) in the OBJ's frame maps to (2u + 0.5, 1 - (v + 0)) in ours.
        let at = map.transform.transform_point2(Vec2::new(0.25, 1.0 - 0.3));
        assert!((at - Vec2::new(1.0, 0.7)).length() < 1e-6, "{at}");
    }

    #[test]
    fn bad_texture_references_cost_warnings_not_the_file() {
        let dir = TestDir::new("bad-textures");
        std::fs::write(dir.path("broken.png"), b"\x89PNG\r\n\x1a\nnot really").expect("write");
        dir.write(
            "b.mtl",
            "newmtl gone\nmap_Kd missing.png\nnewmtl broken\nmap_Kd broken.png\n",
        );
        let obj = dir.write(
            "b.obj",
            "mtllib b.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nvt 0 0\nusemtl gone\nf 1/1 2/1 3/1\n\
             usemtl broken\nf 1/1 2/1 3/9\n",
        );
        let s = load(&obj).expect("loads");
        let w = s.warnings.join("\n");
        for needle in [
            "missing.png: cannot read texture",
            "material `gone` (line 2 of ",
            "b.mtl) keeps its plain Kd",
            "broken.png: cannot decode texture",
            "texture coordinates ignored (line 9: texture coordinate index 9 is out of range",
        ] {
            assert!(w.contains(needle), "no {needle}: {w}");
        }
        assert!(s.uvs.is_none());
        assert!(s.materials.iter().all(|m| m.kd_map.is_none()));
        let e = load_str("v 0 0 0\nvt 0 nan\nf 1/1 1/1 1/1\n")
            .expect("loads")
            .warnings
            .join("\n");
        assert!(e.contains("texture coordinates ignored (line 2"), "{e}");
    }

    /// `v x y z r g b` colours reach the triangles decoded from sRGB when
    /// every vertex has one; when only some do, none is used and a warning
    /// counts them.
    #[test]
    fn vertex_colours_are_kept_when_every_vertex_has_one() {
        let s =
            load_str("v 0 0 0 1 0 0\nv 1 0 0 0 0.5 0\nv 1 1 0 0 0 1\nf 1 2 3\n").expect("loads");
        assert!(s.warnings.is_empty(), "{:?}", s.warnings);
        let c = s.colors.as_ref().expect("colours")[0];
        assert_eq!(c[0], Vec3::X);
        assert!((c[1].y - 0.214_041).abs() < 1e-5, "{}", c[1]);
        assert_eq!(c[2], Vec3::Z);
        let s = load_str("v 0 0 0 1 0 0\nv 1 0 0\nv 1 1 0 0 0 1\nf 1 2 3\n").expect("loads");
        assert!(s.colors.is_none());
        let w = s.warnings.join("\n");
        assert!(
            w.contains("vertex colours ignored: only 2 of 3 vertices have one"),
            "{w}"
        );
        assert_eq!(s.triangles.len(), 1);
    }

    /// Texture names as exporters leave them: a Windows absolute path of
    /// the machine that wrote the file, a name in other letter case than
    /// the file, a bare name for a file in `textures/`.
    #[test]
    fn texture_names_from_other_machines_are_found() {
        let dir = TestDir::new("texture-paths");
        write_png(&dir, "Wood.PNG", 2, 2);
        write_png(&dir, "textures/bark.png", 3, 3);
        write_png(&dir, "stone.png", 5, 5);
        dir.write(
            "m.mtl",
            "newmtl a\nmap_Kd C:\\Users\\me\\Desktop\\stone.png\nnewmtl b\nmap_Kd wood.png\n\
             newmtl c\nmap_Kd bark.png\nnewmtl d\nmap_Kd gone.png\n",
        );
        let obj = dir.write(
            "m.obj",
            "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\n\
             usemtl a\nf 1/1 2/1 3/1\nusemtl b\nf 1/1 2/1 3/1\nusemtl c\nf 1/1 2/1 3/1\n\
             usemtl d\nf 1/1 2/1 3/1\n",
        );
        let s = load(&obj).expect("loads");
        let size = |name: &str| {
            let m = s
                .materials
                .iter()
                .find(|m| m.name == name)
                .expect("material");
            m.kd_map.as_ref().map(|map| map.texture.size())
        };
        assert_eq!(size("a"), Some((5, 5)));
        assert_eq!(size("b"), Some((2, 2)));
        assert_eq!(size("c"), Some((3, 3)));
        assert_eq!(size("d"), None);
        let w = s.warnings.join("\n");
        assert!(w.contains("gone.png: cannot read texture"), "{w}");
    }
}
