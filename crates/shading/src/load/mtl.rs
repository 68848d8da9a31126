//! MTL material libraries.
//!
//! Parsed here rather than by tobj: tobj panics on a colour statement with
//! fewer than three numbers (`Kd 0.5`, which the MTL format allows), and a
//! broken statement should cost a warning, not the file. The mapping to
//! [`Material`] is documented in docs/scene-format.md.

use std::path::PathBuf;

use glam::{Vec2, Vec3};

use super::obj::records;
use crate::Material;

/// One `newmtl` block, with the statements this project uses.
#[derive(Clone, Debug, Default, PartialEq)]
pub(crate) struct MtlMaterial {
    pub name: String,
    pub kd: Option<Vec3>,
    pub ks: Option<Vec3>,
    pub ns: Option<f32>,
    pub illum: Option<u32>,
    /// Lines of the `Ks` and `illum` statements in use, for messages.
    pub ks_line: u32,
    pub illum_line: u32,
    /// The `map_Kd` statement: the diffuse texture.
    pub kd_map: Option<MapStatement>,
    /// The `map_d` statement: the dissolve (coverage) mask, a cut-out.
    pub d_map: Option<MapStatement>,
    /// Texture maps other than `map_Kd` and `map_d` (bump, specular, ...):
    /// not used.
    pub other_maps: bool,
    /// `d` below 1 or `Tr` above 0: rendered opaque all the same.
    pub transparent: bool,
    /// A nonzero `Ke`: emission is not rendered.
    pub emissive: bool,
}

/// A `map_Kd [options] file` or `map_d [options] file` statement, with
/// the options that change what is read: `-o` and `-s` (offset and scale
/// of the coordinates), `-clamp` and `-imfchan` (the channel a scalar map
/// reads). The others (`-bm`, `-mm`, `-blendu`, ...) are skipped with
/// their arguments.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct MapStatement {
    /// As written; the loader resolves it against the library's folder
    /// (`obj::texture_path`).
    pub file: PathBuf,
    pub offset: Vec2,
    pub scale: Vec2,
    pub clamp: bool,
    /// `-imfchan`'s letter (`r`, `g`, `b`, `m` for matte, `l`, `z`).
    pub channel: Option<char>,
    pub line: u32,
    /// The library it is in (set by the loader): `file` is found from its
    /// folder, and messages name it.
    pub library: PathBuf,
}

/// The materials of an MTL file and a message for every statement that
/// could not be used (with its line number).
pub(crate) fn parse_mtl(text: &str) -> (Vec<MtlMaterial>, Vec<String>) {
    let mut materials: Vec<MtlMaterial> = Vec::new();
    let mut problems = Vec::new();
    for (no, line) in records(text) {
        let line: &str = &line;
        let mut words = line.split_whitespace();
        let Some(key) = words.next() else {
            continue;
        };
        let rest: Vec<&str> = words.collect();
        if key == "newmtl" {
            let name = line["newmtl".len()..].trim();
            if name.is_empty() {
                problems.push(format!("line {no}: newmtl without a name"));
            }
            materials.push(MtlMaterial {
                name: name.to_string(),
                ..MtlMaterial::default()
            });
            continue;
        }
        let Some(m) = materials.last_mut() else {
            if !key.starts_with("map_") && !matches!(key, "bump" | "disp" | "decal" | "refl") {
                problems.push(format!("line {no}: `{key}` before any newmtl"));
            }
            continue;
        };
        if key == "map_Kd" || key == "map_d" {
            match parse_map(line, &rest, key == "map_d") {
                Ok(map) => {
                    let map = Some(MapStatement { line: no, ..map });
                    if key == "map_Kd" {
                        m.kd_map = map;
                    } else {
                        m.d_map = map;
                    }
                }
                Err(e) => problems.push(format!("line {no}: {key}: {e}")),
            }
            continue;
        }
        match apply_statement(m, key, &rest) {
            Ok(()) if key == "Ks" => m.ks_line = no,
            Ok(()) if key == "illum" => m.illum_line = no,
            Ok(()) => {}
            Err(e) => problems.push(format!("line {no}: {e}")),
        }
    }
    (materials, problems)
}

fn apply_statement(m: &mut MtlMaterial, key: &str, args: &[&str]) -> Result<(), String> {
    match key {
        "Kd" => m.kd = Some(parse_colour(key, args)?),
        "Ks" => m.ks = Some(parse_colour(key, args)?),
        "Ns" => m.ns = Some(parse_number(key, args.first().copied())?),
        "illum" => {
            let word = args.first().copied().unwrap_or("");
            m.illum = Some(
                word.parse()
                    .map_err(|_| format!("illum `{word}` is not a small integer"))?,
            );
        }
        k if k.starts_with("map_") || matches!(k, "bump" | "disp" | "decal" | "refl") => {
            m.other_maps = true
        }
        // Neither has a place in formula (1); the loader says so.
        "d" => m.transparent |= parse_number(key, args.first().copied())? < 1.0,
        "Tr" => m.transparent |= parse_number(key, args.first().copied())? > 0.0,
        "Ke" => m.emissive |= parse_colour(key, args)?.max_element() > 0.0,
        // Ambient and optics have no place in formula (1) either; other
        // statements are unknown to us.
        _ => {}
    }
    Ok(())
}

/// Arguments that each option of a texture map statement takes (the MTL
/// specification's list); `-o`, `-s` and `-t` take one to three numbers.
fn option_arity(option: &str) -> Option<std::ops::RangeInclusive<usize>> {
    match option {
        "-blendu" | "-blendv" | "-cc" | "-clamp" | "-imfchan" | "-bm" | "-boost" | "-texres" => {
            Some(1..=1)
        }
        "-mm" => Some(2..=2),
        "-o" | "-s" | "-t" => Some(1..=3),
        _ => None,
    }
}

/// The file and options of a map statement's arguments (its line and
/// library left for the caller). Options come first; the rest of the
/// statement is the file name, spaces included. `-imfchan` is read for a
/// `scalar` map (`map_d`) and skipped for a colour one, as the others are.
fn parse_map(line: &str, args: &[&str], scalar: bool) -> Result<MapStatement, String> {
    let (mut offset, mut scale, mut clamp) = (Vec2::ZERO, Vec2::ONE, false);
    let mut channel = None;
    let mut i = 0;
    while let Some(arity) = args.get(i).and_then(|a| option_arity(a)) {
        let option = args[i];
        let mut values = Vec::new();
        while values.len() < *arity.end() {
            let Some(&w) = args.get(i + 1 + values.len()) else {
                break;
            };
            // Numbers for the numeric options, one word for the others;
            // the file name follows.
            if *arity.end() == 3 && w.parse::<f32>().is_err() {
                break;
            }
            values.push(w);
        }
        if values.len() < *arity.start() {
            return Err(format!("option {option} without its value"));
        }
        match option {
            "-o" | "-s" => {
                let n: Vec<f32> = values
                    .iter()
                    .map(|w| parse_number(option, Some(w)))
                    .collect::<Result<_, _>>()?;
                let uv = Vec2::new(
                    n[0],
                    n.get(1)
                        .copied()
                        .unwrap_or(if option == "-s" { 1.0 } else { 0.0 }),
                );
                if option == "-o" {
                    offset = uv;
                } else {
                    scale = uv;
                }
            }
            "-clamp" => clamp = values[0] == "on",
            "-imfchan" if scalar => match values[0] {
                c @ ("r" | "g" | "b" | "m" | "l" | "z") => channel = c.chars().next(),
                c => return Err(format!("-imfchan `{c}` is not one of r, g, b, m, l, z")),
            },
            _ => {}
        }
        i += 1 + values.len();
    }
    let Some(first) = args.get(i) else {
        return Err("no file name".to_string());
    };
    // The rest of the statement as written, so that runs of spaces or
    // tabs inside the name survive: `first` is a slice of `line`.
    let start = first.as_ptr() as usize - line.as_ptr() as usize;
    let file = line[start..].trim_end();
    Ok(MapStatement {
        file: PathBuf::from(file),
        offset,
        scale,
        clamp,
        channel,
        line: 0,
        library: PathBuf::new(),
    })
}

/// `K r [g b]`: one number means grey. `spectral` and `xyz` forms are not
/// supported.
fn parse_colour(key: &str, args: &[&str]) -> Result<Vec3, String> {
    let nums: Vec<f32> = args
        .iter()
        .map(|w| parse_number(key, Some(w)))
        .collect::<Result<_, _>>()?;
    match nums.as_slice() {
        [g] => Ok(Vec3::splat(*g)),
        [r, g, b] => Ok(Vec3::new(*r, *g, *b)),
        _ => Err(format!("{key} needs 1 or 3 numbers, got {}", nums.len())),
    }
}

fn parse_number(key: &str, word: Option<&str>) -> Result<f32, String> {
    let word = word.ok_or_else(|| format!("{key} without a value"))?;
    match word.parse::<f32>() {
        Ok(x) if x.is_finite() => Ok(x),
        _ => Err(format!("{key}: `{word}` is not a finite number")),
    }
}

/// `illum` models whose formula includes a ray-traced mirror term
/// (3 to 7 in the MTL specification; 4 and 6 add transparency, which we
/// do not simulate).
fn illum_reflects(illum: u32) -> bool {
    (3..=7).contains(&illum)
}

impl MtlMaterial {
    /// Kd -> kd; Ks -> ks unless illum is 0 or 1 (no highlight); Ks -> kr
    /// when illum includes ray-traced reflection, clamped to at most 1 (see
    /// [`Self::mirror_clamp_note`]); Ns -> shininess, clamped to [1, 10000].
    /// Colours are clamped to be non-negative.
    pub(crate) fn to_material(&self) -> Material {
        let d = Material::default();
        let ks = self.ks.unwrap_or(Vec3::ZERO).max(Vec3::ZERO);
        let illum = self.illum.unwrap_or(2);
        Material {
            name: self.name.clone(),
            kd: self.kd.map_or(d.kd, |k| k.max(Vec3::ZERO)),
            kd_map: None,
            cutout: None,
            ks: if illum >= 2 { ks } else { Vec3::ZERO },
            shininess: self.ns.map_or(d.shininess, |n| n.clamp(1.0, 10_000.0)),
            kr: if illum_reflects(illum) {
                ks.min(Vec3::ONE)
            } else {
                Vec3::ZERO
            },
        }
    }

    /// Why [`Self::to_material`] clamped the mirror term, if it did. A `Ks`
    /// above 1 is legal MTL (a bright highlight), but the renderer's mirror
    /// term kr must stay at most 1, or each bounce would add light; the
    /// user wrote no kr, so the clamp is a warning rather than an error.
    pub(crate) fn mirror_clamp_note(&self) -> Option<String> {
        let illum = self.illum.filter(|&i| illum_reflects(i))?;
        let ks = self.ks.filter(|k| k.max_element() > 1.0)?;
        Some(format!(
            "material `{}`: `Ks {} {} {}` (line {}) with `illum {illum}` (line {}) asks for a \
             mirror reflecting more light than it receives: its reflectance is clamped to \
             at most 1 per channel (the highlight keeps Ks)",
            self.name, ks.x, ks.y, ks.z, self.ks_line, self.illum_line
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn statements_map_to_materials() {
        let text = "newmtl a\nKd 0.5\nKs 0.1 0.2 0.3 # comment\nNs 0\nillum 3\nmap_Kd t.png\n\
                    newmtl b\n Kd 1 0 0\nillum 1\nKs 1 1 1\n";
        let (mats, problems) = parse_mtl(text);
        assert!(problems.is_empty(), "{problems:?}");
        let a = mats[0].to_material();
        assert_eq!(a.kd, Vec3::splat(0.5));
        assert_eq!(a.ks, Vec3::new(0.1, 0.2, 0.3));
        assert_eq!(a.kr, a.ks);
        assert_eq!(a.shininess, 1.0);
        let map = mats[0].kd_map.as_ref().expect("map_Kd");
        assert_eq!((map.file.to_str(), map.line), (Some("t.png"), 6));
        assert!(!mats[0].other_maps);
        let b = mats[1].to_material();
        assert_eq!(b.kd, Vec3::X);
        assert_eq!(b.ks, Vec3::ZERO);
        assert_eq!(b.kr, Vec3::ZERO);
    }

    /// A `#` inside a word is part of it, as in the OBJ's `usemtl wood#2`;
    /// one after white space starts a comment.
    #[test]
    fn a_hash_inside_a_name_is_kept() {
        let (mats, problems) = parse_mtl("newmtl wood#2 # oak\nKd 1 0 0#red\n");
        assert_eq!(mats[0].name, "wood#2");
        assert_eq!(problems.len(), 1, "0#red is a bad number: {problems:?}");
        let (mats, _) = parse_mtl("newmtl pine\nKd 0 1 0 # green\n");
        assert_eq!((mats[0].name.as_str(), mats[0].kd), ("pine", Some(Vec3::Y)));
    }

    #[test]
    fn transparency_and_emission_are_noted() {
        let (mats, problems) = parse_mtl(
            "newmtl glass\nd 0.2\nnewmtl veil\nTr 0.5\nnewmtl lamp\nKe 1 1 0.5\n\
             newmtl solid\nd 1\nTr 0\nKe 0 0 0\n",
        );
        assert!(problems.is_empty(), "{problems:?}");
        let flags: Vec<_> = mats.iter().map(|m| (m.transparent, m.emissive)).collect();
        assert_eq!(
            flags,
            [(true, false), (true, false), (false, true), (false, false)]
        );
    }

    #[test]
    fn broken_statements_are_reported_with_their_line() {
        let (mats, problems) = parse_mtl("Kd 1 1 1\nnewmtl a\nKd 1 2\nNs nan\nillum x\nKs 0.5\n");
        assert_eq!(mats.len(), 1);
        assert_eq!(mats[0].ks, Some(Vec3::splat(0.5)));
        assert_eq!(mats[0].kd, None);
        assert_eq!(problems.len(), 4, "{problems:?}");
        assert!(problems[0].starts_with("line 1:"));
        assert!(problems[1].starts_with("line 3:"));
        assert!(problems[2].contains("nan"));
    }

    #[test]
    fn a_mirror_term_above_one_is_clamped_and_noted() {
        let (mats, problems) = parse_mtl(
            "newmtl shiny\nKs 1.5 0.5 2\nillum 3\nnewmtl gloss\nKs 1.5\nnewmtl dull\nKs 0.5\nillum 5\n",
        );
        assert!(problems.is_empty(), "{problems:?}");
        let shiny = mats[0].to_material();
        assert_eq!(shiny.ks, Vec3::new(1.5, 0.5, 2.0));
        assert_eq!(shiny.kr, Vec3::new(1.0, 0.5, 1.0));
        let note = mats[0].mirror_clamp_note().expect("a note");
        for needle in ["`shiny`", "`Ks 1.5 0.5 2` (line 2)", "`illum 3` (line 3)"] {
            assert!(note.contains(needle), "no {needle}: {note}");
        }
        // No mirror (illum 2 by default), or a mirror within 1: no note.
        assert_eq!(mats[1].to_material().kr, Vec3::ZERO);
        assert_eq!(mats[1].mirror_clamp_note(), None);
        assert_eq!(mats[2].to_material().kr, Vec3::splat(0.5));
        assert_eq!(mats[2].mirror_clamp_note(), None);
    }

    /// `map_d` is read as `map_Kd` is, with `-imfchan`; a bad channel is
    /// a problem of its line, and `map_d` is not counted among the unused
    /// maps.
    #[test]
    fn map_d_takes_the_map_options_and_imfchan() {
        let (mats, problems) = parse_mtl(
            "newmtl a\nmap_d -imfchan g -clamp on leaf mask.png\n             newmtl b\nmap_d -imfchan q x.png\n",
        );
        let d = mats[0].d_map.as_ref().expect("map_d");
        assert_eq!(
            (d.file.to_str(), d.channel, d.clamp, d.line),
            (Some("leaf mask.png"), Some('g'), true, 2)
        );
        assert!(!mats[0].other_maps && mats[0].kd_map.is_none());
        assert!(mats[1].d_map.is_none());
        assert_eq!(
            problems,
            ["line 4: map_d: -imfchan `q` is not one of r, g, b, m, l, z"]
        );
        // A colour map skips it, whatever its value, as the other options.
        let (mats, problems) = parse_mtl("newmtl a\nmap_Kd -imfchan R leaf.png\n");
        assert!(problems.is_empty(), "{problems:?}");
        let kd = mats[0].kd_map.as_ref().expect("map_Kd kept");
        assert_eq!((kd.file.to_str(), kd.channel), (Some("leaf.png"), None));
    }

    #[test]
    fn map_kd_takes_options_and_a_file_name_with_spaces() {
        let (mats, problems) = parse_mtl(
            "newmtl a\nmap_Kd -o 0.5 0.25 -s 2 -clamp on -bm 0.3 my  wood\t1.png\n\
             newmtl b\nmap_Kd -s 3 tex.jpg\nmap_Ks spec.png\n\
             newmtl c\nmap_Kd -o\nnewmtl d\nmap_Kd -clamp on\n",
        );
        let a = mats[0].kd_map.as_ref().expect("a's map");
        assert_eq!(a.file, PathBuf::from("my  wood\t1.png"));
        assert_eq!(
            (a.offset, a.scale, a.clamp),
            (Vec2::new(0.5, 0.25), Vec2::new(2.0, 1.0), true)
        );
        let b = mats[1].kd_map.as_ref().expect("b's map");
        assert_eq!(
            (b.file.to_str(), b.scale, b.clamp),
            (Some("tex.jpg"), Vec2::new(3.0, 1.0), false)
        );
        assert!(mats[1].other_maps);
        assert_eq!(mats[2].kd_map, None);
        assert_eq!(mats[3].kd_map, None);
        assert_eq!(
            problems,
            [
                "line 7: map_Kd: option -o without its value",
                "line 9: map_Kd: no file name"
            ]
        );
    }

    #[test]
    fn statements_end_at_a_lone_carriage_return_and_continue_after_a_backslash() {
        let (mats, problems) = parse_mtl("newmtl a\rKd 1 \\\r0 0\rNs x\r");
        assert_eq!(mats[0].kd, Some(Vec3::X));
        assert_eq!(problems, ["line 4: Ns: `x` is not a finite number"]);
    }
}
