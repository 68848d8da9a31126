//! Properties every generated scene must have: closed outward solids that
//! do not interpenetrate, on the ground, with paper-like triangle counts,
//! written deterministically.

use glam::{DVec3, Vec3};

use super::mesh::tests::signed_volume;
use super::mesh::Mesh;
use super::model::{SceneModel, GROUND_TOP};
use super::{childpark, garden, gazebo, scene_files, write_scene};

fn scenes() -> Vec<SceneModel> {
    vec![gazebo::build(), childpark::build(), garden::build()]
}

#[test]
fn every_object_and_every_shell_is_closed_and_faces_outwards() {
    for s in scenes() {
        for o in &s.objects {
            let report = geometry::check_closed(&o.mesh.triangles());
            assert!(report.is_closed(), "{}/{}: {report:?}", s.name, o.name);
            assert_eq!(report.degenerate, 0, "{}/{}", s.name, o.name);
            for shell in &o.mesh.shells {
                let tris: Vec<[Vec3; 3]> = o.mesh.tris[shell.start as usize..shell.end as usize]
                    .iter()
                    .map(|t| o.mesh.triangle(t))
                    .collect();
                assert!(
                    geometry::check_closed(&tris).is_closed(),
                    "{}/{}",
                    s.name,
                    o.name
                );
                assert!(
                    signed_volume(&tris) > 0.0,
                    "{}/{} has an inverted shell",
                    s.name,
                    o.name
                );
            }
        }
    }
}

#[test]
fn triangle_counts_are_within_15_percent_of_the_papers_scenes() {
    // Gazebo: Tables 3-4; Child park: Table 1; Garden: Table 2.
    for (s, paper) in scenes().iter().zip([326usize, 27_296, 234_568]) {
        let n = s.triangle_count();
        let ratio = n as f64 / paper as f64;
        assert!(
            (0.85..=1.15).contains(&ratio),
            "{}: {n} triangles vs {paper}",
            s.name
        );
    }
}

#[test]
fn light_counts_follow_the_paper() {
    let [g, c, garden] = [gazebo::build(), childpark::build(), garden::build()];
    assert_eq!(g.lights.len(), 2);
    assert_eq!(c.lights.len(), 4);
    assert!((6..=10).contains(&garden.lights.len()));
    let counts: Vec<usize> = c.variants.iter().map(|v| v.lights.len()).collect();
    assert_eq!(counts, [4, 2]);
    // The 2-light variant keeps the first two lights' positions.
    for (a, b) in c.variants[1].lights.iter().zip(&c.lights) {
        assert_eq!(a.position, b.position);
    }
}

#[test]
fn coordinates_are_finite_and_objects_stand_on_the_ground_slab() {
    for s in scenes() {
        let ground = s
            .objects
            .iter()
            .find(|o| o.name == "ground")
            .expect("ground");
        let (glo, ghi) = ground.mesh.bounds();
        assert_eq!(ghi.y, GROUND_TOP);
        for o in s.objects.iter().filter(|o| o.name != "ground") {
            assert!(
                o.mesh.verts.iter().all(|v| v.is_finite()),
                "{}/{}",
                s.name,
                o.name
            );
            let (lo, hi) = o.mesh.bounds();
            assert!(
                lo.y >= GROUND_TOP,
                "{}/{} dips below the ground",
                s.name,
                o.name
            );
            assert!(
                lo.x >= glo.x && lo.z >= glo.z && hi.x <= ghi.x && hi.z <= ghi.z,
                "{}/{} overhangs the ground slab",
                s.name,
                o.name
            );
        }
    }
}

#[test]
fn lights_and_camera_are_outside_every_object() {
    for s in scenes() {
        let points = s.lights.iter().map(|l| l.position).chain([s.camera.eye]);
        for p in points {
            for o in &s.objects {
                let (lo, hi) = o.mesh.bounds();
                let inside = p.cmpge(lo).all() && p.cmple(hi).all();
                assert!(!inside, "{}: {p} is in the box of {}", s.name, o.name);
            }
        }
    }
}

#[test]
fn variant_lights_give_the_requested_mean_irradiance() {
    let s = childpark::build();
    let samples = super::model::ground_samples(glam::Vec2::ZERO, glam::Vec2::new(14.0, 11.0), 11);
    for v in &s.variants {
        // Direct sum of I cos / d^2 over the lights, in f64.
        let mean: f64 = samples
            .iter()
            .map(|p| {
                v.lights
                    .iter()
                    .map(|l| {
                        let d = (l.position - *p).as_dvec3();
                        let i = l.intensity.as_dvec3().dot(DVec3::splat(1.0 / 3.0));
                        i * (d.y / d.length()).max(0.0) / d.length_squared()
                    })
                    .sum::<f64>()
            })
            .sum::<f64>()
            / samples.len() as f64;
        assert!(
            (mean - 1.0).abs() < 0.01,
            "{}: mean irradiance {mean}",
            v.stem
        );
    }
}

#[test]
fn generation_is_deterministic_to_the_byte() {
    let dir_a = tempfile::tempdir().expect("temp dir");
    let dir_b = tempfile::tempdir().expect("temp dir");
    for (a, b) in scenes().iter().zip(scenes().iter()) {
        let files_a = write_scene(a, dir_a.path()).expect("write");
        let files_b = write_scene(b, dir_b.path()).expect("write");
        assert_eq!(files_a.len(), files_b.len());
        for (fa, fb) in files_a.iter().zip(&files_b) {
            assert_eq!(fa.file_name(), fb.file_name());
            let (ba, bb) = (
                std::fs::read(fa).expect("read"),
                std::fs::read(fb).expect("read"),
            );
            assert!(ba == bb, "{} differs between two runs", fa.display());
        }
    }
}

/// Objects read back from OBJ text: name and triangles.
fn parse_obj(text: &str) -> Vec<(String, Vec<[Vec3; 3]>)> {
    let mut verts: Vec<Vec3> = Vec::new();
    let mut objects: Vec<(String, Vec<[Vec3; 3]>)> = Vec::new();
    for line in text.lines() {
        let mut it = line.split_whitespace();
        match it.next() {
            Some("o") => objects.push((it.next().expect("name").to_string(), Vec::new())),
            Some("v") => {
                let c: Vec<f32> = it.map(|x| x.parse().expect("float")).collect();
                verts.push(Vec3::new(c[0], c[1], c[2]));
            }
            Some("f") => {
                let i: Vec<usize> = it.map(|x| x.parse::<usize>().expect("index") - 1).collect();
                assert_eq!(i.len(), 3, "only triangles are written");
                let tri = [verts[i[0]], verts[i[1]], verts[i[2]]];
                objects.last_mut().expect("f before o").1.push(tri);
            }
            _ => {}
        }
    }
    objects
}

#[test]
fn written_obj_reads_back_as_the_same_closed_objects() {
    for s in [gazebo::build(), childpark::build()] {
        let parsed = parse_obj(&s.obj_text("x.mtl"));
        assert_eq!(parsed.len(), s.objects.len());
        for ((name, tris), o) in parsed.iter().zip(&s.objects) {
            assert_eq!(name, &o.name);
            assert_eq!(
                tris,
                &o.mesh.triangles(),
                "{name}: positions changed in the file"
            );
            assert!(
                geometry::check_closed(tris).is_closed(),
                "{}/{name}",
                s.name
            );
        }
    }
}

#[test]
fn toml_files_parse_and_reference_the_obj() {
    for s in scenes() {
        for v in &s.variants {
            let text = s.toml_text("scene.obj", v);
            let doc: toml::Table = text.parse().unwrap_or_else(|e| panic!("{}: {e}", v.stem));
            let mesh = doc["mesh"].as_array().expect("[[mesh]]");
            assert_eq!(mesh[0]["file"].as_str(), Some("scene.obj"));
            assert_eq!(doc["light"].as_array().map(Vec::len), Some(v.lights.len()));
            assert_eq!(doc["render"]["width"].as_integer(), Some(512));
        }
    }
}

/// Whether two triangles cross: an edge of one passes through the other's
/// interior, clear of its edges, with its ends clearly on both sides. Contact (shared planes,
/// touching edges) and overlaps of up to 0.5 mm, which snapping tilted
/// contacts to the 0.1 mm vertex grid can cause, do not count.
fn triangles_cross(a: &[Vec3; 3], b: &[Vec3; 3]) -> bool {
    edge_pierces(a, b) || edge_pierces(b, a)
}

fn edge_pierces(edges_of: &[Vec3; 3], tri: &[Vec3; 3]) -> bool {
    let [p0, p1, p2] = tri.map(|v| v.as_dvec3());
    let n = (p1 - p0).cross(p2 - p0);
    let len = n.length();
    if len == 0.0 {
        return false;
    }
    let n = n / len;
    let tol = 5e-4;
    for k in 0..3 {
        let (p, q) = (edges_of[k].as_dvec3(), edges_of[(k + 1) % 3].as_dvec3());
        let (dp, dq) = (n.dot(p - p0), n.dot(q - p0));
        if (dp > tol && dq < -tol) || (dp < -tol && dq > tol) {
            let x = p + (q - p) * (dp / (dp - dq));
            let inside = [(p0, p1), (p1, p2), (p2, p0)]
                .iter()
                .all(|&(u, v)| n.dot((v - u).cross(x - u)) > tol * (v - u).length());
            if inside {
                return true;
            }
        }
    }
    false
}

struct Shell<'a> {
    object: &'a str,
    mesh: &'a Mesh,
    tris: std::ops::Range<u32>,
    lo: Vec3,
    hi: Vec3,
}

/// All shells of all objects, each with its bounds.
fn shells(s: &SceneModel) -> Vec<Shell<'_>> {
    let mut out = Vec::new();
    for o in &s.objects {
        for r in &o.mesh.shells {
            let (mut lo, mut hi) = (Vec3::INFINITY, Vec3::NEG_INFINITY);
            for t in &o.mesh.tris[r.start as usize..r.end as usize] {
                for v in o.mesh.triangle(t) {
                    lo = lo.min(v);
                    hi = hi.max(v);
                }
            }
            out.push(Shell {
                object: &o.name,
                mesh: &o.mesh,
                tris: r.clone(),
                lo,
                hi,
            });
        }
    }
    out
}

fn interpenetrating_pairs(s: &SceneModel) -> Vec<(String, String)> {
    let mut sh = shells(s);
    sh.sort_by(|a, b| a.lo.x.total_cmp(&b.lo.x));
    let mut found = Vec::new();
    for i in 0..sh.len() {
        for j in i + 1..sh.len() {
            if sh[j].lo.x >= sh[i].hi.x {
                break;
            }
            let (a, b) = (&sh[i], &sh[j]);
            if a.lo.cmplt(b.hi).all() && b.lo.cmplt(a.hi).all() && shells_cross(a, b) {
                found.push((a.object.to_string(), b.object.to_string()));
            }
        }
    }
    found
}

fn shells_cross(a: &Shell, b: &Shell) -> bool {
    let tris = |s: &Shell| -> Vec<[Vec3; 3]> {
        s.mesh.tris[s.tris.start as usize..s.tris.end as usize]
            .iter()
            .map(|t| s.mesh.triangle(t))
            .collect()
    };
    let (ta, tb) = (tris(a), tris(b));
    ta.iter().any(|x| tb.iter().any(|y| triangles_cross(x, y)))
}

#[test]
fn the_crossing_test_sees_overlapping_boxes_but_not_touching_ones() {
    use super::mesh::cuboid;
    let a = cuboid(Vec3::ZERO, Vec3::ONE).triangles();
    let overlapping = cuboid(Vec3::new(0.3, 0.45, 0.6), Vec3::new(1.7, 1.6, 1.5)).triangles();
    let touching = cuboid(Vec3::new(1.0, 0.2, 0.2), Vec3::new(2.0, 0.8, 0.8)).triangles();
    let cross = |p: &[[Vec3; 3]], q: &[[Vec3; 3]]| {
        p.iter().any(|x| q.iter().any(|y| triangles_cross(x, y)))
    };
    assert!(cross(&a, &overlapping));
    assert!(!cross(&a, &touching));
}

#[test]
fn no_two_shells_interpenetrate() {
    for s in scenes() {
        let pairs = interpenetrating_pairs(&s);
        assert!(
            pairs.is_empty(),
            "{}: {} crossing pairs, e.g. {:?}",
            s.name,
            pairs.len(),
            &pairs[..pairs.len().min(5)]
        );
    }
}

#[test]
fn generated_files_load_with_the_renderers_loader() {
    let dir = tempfile::tempdir().expect("temp dir");
    for s in scenes() {
        write_scene(&s, dir.path()).expect("write");
        for v in &s.variants {
            let path = dir.path().join(format!("{}.toml", v.stem));
            let loaded = shading::load_scene(&path).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(loaded.triangles.len(), s.triangle_count(), "{}", v.stem);
            assert_eq!(loaded.objects.len(), s.objects.len(), "{}", v.stem);
            assert!(
                loaded.all_closed(),
                "{}: the loader finds an open object",
                v.stem
            );
            assert_eq!(loaded.lights.len(), v.lights.len(), "{}", v.stem);
            assert!(loaded.camera.is_some(), "{}", v.stem);
            assert_eq!(loaded.warnings, Vec::<String>::new(), "{}", v.stem);
            // The one mirroring material of each scene reflects, the rest do not.
            let mirrors = loaded
                .materials
                .iter()
                .filter(|m| m.kr != Vec3::ZERO)
                .count();
            assert_eq!(mirrors, 1, "{}", v.stem);
        }
    }
}

/// `scenes/paper/` ships the gazebo as the generator writes it ("do not
/// edit"): the committed files are what `cargo xtask gen-scenes` makes
/// today, byte for byte.
#[test]
fn the_committed_gazebo_is_what_the_generator_writes() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/paper");
    let files = scene_files(&gazebo::build());
    assert_eq!(
        files.len(),
        3,
        "{:?}",
        files.iter().map(|f| &f.0).collect::<Vec<_>>()
    );
    for (name, text) in files {
        let committed = std::fs::read_to_string(dir.join(&name)).expect("committed file");
        assert!(
            committed == text,
            "scenes/paper/{name} differs from the generator's output: rerun \
             `cargo xtask gen-scenes --scene gazebo --out scenes/paper`"
        );
    }
}
