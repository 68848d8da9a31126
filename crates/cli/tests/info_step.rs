//! `lmm-cli info --step H`: the CC it suggests is the one render would be
//! given, the step and the lattice it prints are the ones that CC gives,
//! and a step whose CC render refuses is refused here too.

use std::path::Path;
use std::process::{Command, Output};

fn lmm(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_lmm-cli"))
        .args(args)
        .output()
        .expect("run lmm-cli")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// A quad 2 units wide in x, its corner at `offset` on every axis.
fn quad(dir: &Path, offset: f32) -> String {
    let path = dir.join(format!("quad{offset}.obj"));
    let v = |x: f32, y: f32| format!("v {} {} {offset}\n", offset + x, offset + y);
    let obj = [v(0.0, 0.0), v(2.0, 0.0), v(2.0, 1.0), v(0.0, 1.0)].concat() + "f 1 2 3 4\n";
    std::fs::write(&path, obj).expect("write quad");
    path.to_str().expect("utf8").to_string()
}

fn info_json(scene: &str, extra: &[&str]) -> serde_json::Value {
    let o = lmm(&[&["info", scene, "--json"][..], extra].concat());
    assert!(o.status.success(), "{extra:?}: {}", text(&o.stderr));
    serde_json::from_slice(&o.stdout).expect("json")
}

#[test]
fn the_step_printed_is_the_one_the_suggested_cc_gives() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let scene = quad(tmp.path(), 0.0);
    // A step longer than the scene: one light point's step, the x extent.
    let v = info_json(&scene, &["--step", "10"]);
    assert_eq!(
        (v["suggested_cc"].as_u64(), v["step"].as_f64()),
        (Some(1), Some(2.0)),
        "{v}"
    );
    // 2 / 0.3 = 6.7 steps: CC = 7, h = 2 / 7.
    let v = info_json(&scene, &["--step", "0.3"]);
    assert_eq!(v["suggested_cc"], 7, "{v}");
    let h = v["step"].as_f64().expect("step");
    assert!((h - 2.0 / 7.0).abs() < 1e-6, "{v}");
    let o = lmm(&["info", &scene, "--step", "10"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let out = text(&o.stdout);
    assert!(
        out.contains("light mesh: CC = 1 gives step h = 2\n"),
        "{out}"
    );
}

/// At 1e6 from the origin a step of 1e-4 is lost in f32 rounding: render
/// refuses CC = 20000 there, and so does `info --step 1e-4`, saying why.
#[test]
fn a_step_whose_cc_render_refuses_is_an_error() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let scene = quad(tmp.path(), 1e6);
    let o = lmm(&["info", &scene, "--step", "1e-4"]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o.stdout));
    let e = text(&o.stderr);
    for needle in [
        scene.as_str(),
        "--step 0.0001 gives CC = 20000, which render refuses",
        "too small for coordinates of magnitude",
    ] {
        assert!(e.contains(needle), "no {needle}: {e}");
    }
    let out = tmp.path().join("far.png");
    let o = lmm(&[
        "render",
        &scene,
        "--method",
        "lmm",
        "--cc",
        "20000",
        "--out",
        out.to_str().expect("utf8"),
    ]);
    assert!(!o.status.success());
    assert!(text(&o.stderr).contains("too small for coordinates of magnitude"));
    // Without --step, info still describes the scene and says that
    // render's default CC would be refused.
    let far = quad(tmp.path(), 1e7);
    let v = info_json(&far, &[]);
    assert_eq!(
        (v["suggested_cc"].as_u64(), v["step"].as_f64()),
        (Some(100), None),
        "{v}"
    );
    let why = v["light_mesh_refused"].as_str().expect("refused");
    assert!(
        why.contains("too small for coordinates of magnitude"),
        "{why}"
    );
}

/// `render --method lmm --cc CC --json` of `scene` at 8x8, its templates
/// and image in `dir`, with `extra` arguments.
fn render_json(scene: &str, cc: &str, dir: &Path, extra: &[&str]) -> serde_json::Value {
    let templates = dir.join("templates");
    let out = dir.join("p.png");
    let args = [
        "render",
        scene,
        "--method",
        "lmm",
        "--cc",
        cc,
        "--width",
        "8",
        "--height",
        "8",
        "--templates-dir",
        templates.to_str().expect("utf8"),
        "--out",
        out.to_str().expect("utf8"),
        "--json",
    ];
    let o = lmm(&[&args[..], extra].concat());
    assert!(o.status.success(), "{}", text(&o.stderr));
    serde_json::from_slice(&o.stdout).expect("json")
}

/// A closed box as an OBJ object of 12 triangles (geometry's own closed
/// box mesh), its vertices numbered from `first`.
fn box_obj(name: &str, min: [f32; 3], max: [f32; 3], first: usize) -> String {
    let b = geometry::Aabb::new(min.into(), max.into());
    let mut s = format!("o {name}\n");
    for (k, t) in b.surface_triangles().iter().enumerate() {
        for v in t {
            s += &format!("v {} {} {}\n", v.x, v.y, v.z);
        }
        let i = first + 3 * k;
        s += &format!("f {} {} {}\n", i, i + 1, i + 2);
    }
    s
}

/// The occluder proof covers what the light mesh reads within r of a
/// point, so the plan depends on the CC: `info --step` must plan at the CC
/// it prints, as `render --method lmm --cc` that CC plans. A unit cube
/// with a bar 0.05 beside it: at CC 11 (r + h = 0.3) each may shadow the
/// other, at CC 1099 neither.
#[test]
fn info_plans_at_the_cc_it_prints() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let obj = box_obj("cube", [0.0; 3], [1.0; 3], 1)
        + &box_obj("bar", [1.05, 1.03, 0.0], [1.1, 2.0, 1.0], 37);
    std::fs::write(tmp.path().join("pair.obj"), obj).expect("write obj");
    let scene = tmp.path().join("pair.toml");
    std::fs::write(
        &scene,
        "[[light]]\nposition = [0.5, 5.0, 0.5]\nintensity = 25\n[[mesh]]\nfile = \"pair.obj\"\n",
    )
    .expect("write scene");
    let scene = scene.to_str().expect("utf8");
    let mut plans = Vec::new();
    for (step, cc) in [("0.1001", 11), ("0.001001", 1099)] {
        let info = info_json(scene, &["--step", step]);
        assert_eq!(info["suggested_cc"], cc, "{info}");
        let render = render_json(scene, &cc.to_string(), tmp.path(), &[]);
        assert_eq!(info["plan"], render["plan"], "CC {cc}");
        plans.push(info["plan"][0].clone());
    }
    assert!(
        plans[0].as_str().is_some_and(|l| l.contains("on 2 of 2")),
        "{plans:?}"
    );
    assert!(
        plans[1].as_str().is_some_and(|l| l.contains("on 0 of 2")),
        "{plans:?}"
    );
}

/// The lattice `info` describes is the one render builds (the same total
/// of light points), and a scene far longer along Z than along X, where CC
/// counts the steps, is told so; a cube is not.
#[test]
fn info_describes_renders_lattice_and_notes_a_scene_thin_in_x() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let mut notes = Vec::new();
    for (name, max) in [("cube", [1.0, 1.0, 1.0]), ("plank", [0.1, 0.5, 3.0])] {
        std::fs::write(
            tmp.path().join(format!("{name}.obj")),
            box_obj(name, [0.0; 3], max, 1),
        )
        .expect("write obj");
        let scene = tmp.path().join(format!("{name}.toml"));
        std::fs::write(
            &scene,
            format!(
                "[[light]]\nposition = [0.5, 5.0, 0.5]\nintensity = 25\n\
                 [[mesh]]\nfile = \"{name}.obj\"\n"
            ),
        )
        .expect("write scene");
        let scene = scene.to_str().expect("utf8");
        let info = info_json(scene, &["--step", "0.05"]);
        // A lone convex box cannot shadow itself: without the proof the
        // light mesh is still built.
        let extra = ["--effects", "occluder-proof=off"];
        let cc = info["suggested_cc"].to_string();
        let render = render_json(scene, &cc, tmp.path(), &extra);
        assert_eq!(
            info["lattice_points"], render["light_mesh"]["points_total"],
            "{name}: {info} {render}"
        );
        let dims = info["lattice_dims"].as_array().expect("dims").clone();
        let product: u64 = dims.iter().map(|d| d.as_u64().expect("dim")).product();
        assert_eq!(info["lattice_points"], product, "{name}");
        notes.push(info["notes"].to_string());
    }
    assert!(!notes[0].contains("as long along"), "cube: {}", notes[0]);
    assert!(
        notes[1].contains("30x as long along Z as along X"),
        "plank: {}",
        notes[1]
    );
}

/// A model whose bounds are so large that a default camera or light would
/// sit at infinity is refused by `info` and `render` alike, with a message
/// that says so (info printed a light at `[-inf, inf, NaN]`, and render
/// blamed a camera the user never gave).
#[test]
fn bounds_too_large_for_default_camera_and_light_are_refused() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let path = tmp.path().join("huge.obj");
    std::fs::write(&path, "v 1e38 0 0\nv 0 1e38 0\nv 0 0 1e38\nf 1 2 3\n").expect("write");
    let scene = path.to_str().expect("utf8");
    let out = tmp.path().join("huge.png");
    for args in [
        vec!["info", scene],
        vec![
            "render", scene, "--width", "8", "--height", "8", "-q", "--out",
        ],
    ] {
        let mut args = args;
        let out = out.to_str().expect("utf8");
        if args[0] == "render" {
            args.push(out);
        }
        let o = lmm(&args);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {}", text(&o.stdout));
        let err = text(&o.stderr);
        assert!(
            err.contains("huge.obj") && err.contains("too large for a default camera"),
            "{args:?}: {err}"
        );
    }
}
