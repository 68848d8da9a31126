//! `lmm-cli` end to end as a user runs it: a shipped scene renders to a PNG
//! with a summary, errors name the file and exit 1, usage errors exit 2,
//! `--json` is machine-readable, region parts assemble, `info` describes.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn lmm(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_lmm-cli"))
        .current_dir(workspace())
        .args(args)
        .output()
        .expect("run lmm-cli")
}

/// A fresh directory, removed when the returned guard drops (also when
/// the test panics).
fn temp(name: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("lightmesh-cli-{name}-"))
        .tempdir()
        .expect("temp dir")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

#[test]
fn the_cornell_box_renders_with_a_summary() {
    let tmp = temp("render");
    let dir = tmp.path();
    let out = dir.join("cornell.png");
    let o = lmm(&[
        "render",
        "scenes/cornell.toml",
        "--width",
        "48",
        "--height",
        "48",
        "--spp",
        "1",
        "--out",
        out.to_str().expect("utf8"),
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let s = text(&o.stdout);
    for key in ["wrote", "triangles", "accel", "time", "rays", "plan"] {
        assert!(s.contains(key), "summary lacks '{key}':\n{s}");
    }
    let img = shading::output::read_image(&out).expect("png written");
    assert_eq!((img.width, img.height), (48, 48));
    // The same job through the library, written by the same PNG writer:
    // the CLI passed the scene, size and samples through unchanged.
    let mut job = shading::pipeline::RenderJob::new(workspace().join("scenes/cornell.toml"));
    (job.width, job.height, job.spp) = (Some(48), Some(48), Some(1));
    let (_, frame) = shading::pipeline::run(&job, &shading::pipeline::NoProgress).expect("render");
    let direct = dir.join("direct.png");
    shading::output::write_frame(&frame, shading::output::Aov::Color, &direct).expect("write");
    let want = shading::output::read_image(&direct).expect("read");
    assert!(
        img.pixels == want.pixels,
        "the CLI's image differs from the library's"
    );
    assert!(
        img.pixels.iter().any(|p| p.x > 0.05),
        "the image is not black"
    );
}

/// `--trace` writes folded span stacks with every stage of an LMM render,
/// and the tiles, rendered on worker threads, nest under `render` (what
/// `cargo xtask flamegraph` draws; its SVG step is tested in xtask).
#[test]
fn a_traced_lmm_render_records_every_stage() {
    let tmp = temp("trace");
    let dir = tmp.path();
    let (image, folded) = (dir.join("c.png"), dir.join("c.folded"));
    let templates = dir.join("templates");
    let o = lmm(&[
        "render",
        "scenes/cornell.toml",
        "--width",
        "48",
        "--height",
        "48",
        "--method",
        "lmm",
        "--cc",
        "20",
        "-q",
        "--templates-dir",
        templates.to_str().expect("utf8"),
        "--out",
        image.to_str().expect("utf8"),
        "--trace",
        folded.to_str().expect("utf8"),
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let stacks = std::fs::read_to_string(&folded).expect("read folded");
    for stage in [
        "shading::load::load_scene",
        "shading::load::scene_file::load_scene_file",
        "shading::load::obj::load_obj",
        "accel_grid::registry::build_accelerator",
        "shading::effects::plan_effects",
        "shading::pipeline::load_template",
        "lightmesh_core::lmm::light_mesh",
        "shading::pipeline::render",
        "shading::pipeline::render; accel_grid::tile_bins::tile_bins",
        "shading::render::render_tile",
        "shading::output::write_image",
    ] {
        assert!(stacks.contains(stage), "the trace lacks the {stage} span");
    }
    let tiles: Vec<&str> = stacks
        .lines()
        .filter(|l| l.contains("render_tile"))
        .collect();
    assert!(tiles.len() >= 9, "{} tile stacks", tiles.len());
    assert!(
        tiles
            .iter()
            .all(|l| l.contains("shading::pipeline::render; shading::render::render_tile")),
        "a tile span outside render: {tiles:?}"
    );
}

/// The gazebo at 40x40 by LMM (CC 50, kI 2, `ct`) with `extra` options,
/// its template in `dir/templates`, written to `out`: the `--json`
/// summary.
fn gazebo_ct_json(dir: &Path, out: &Path, extra: &[&str]) -> serde_json::Value {
    gazebo_ct_json_at(dir, out, "40", "50", extra)
}

/// [`gazebo_ct_json`] at `size` x `size` pixels and CC `cc`.
fn gazebo_ct_json_at(
    dir: &Path,
    out: &Path,
    size: &str,
    cc: &str,
    extra: &[&str],
) -> serde_json::Value {
    let templates = dir.join("templates");
    let args = vec![
        "render",
        "scenes/paper/gazebo.toml",
        "--width",
        size,
        "--height",
        size,
        "--method",
        "lmm",
        "--cc",
        cc,
        "--ki",
        "2",
        "--local-vis",
        "ct",
        "--templates-dir",
        templates.to_str().expect("utf8"),
        "--out",
        out.to_str().expect("utf8"),
    ];
    json_render(args, extra)
}

/// Runs `lmm-cli` with `args`, `extra` and `--json`, which must succeed:
/// the summary.
fn json_render<'a>(mut args: Vec<&'a str>, extra: &[&'a str]) -> serde_json::Value {
    args.extend_from_slice(extra);
    args.push("--json");
    let o = lmm(&args);
    assert!(o.status.success(), "{}", text(&o.stderr));
    serde_json::from_slice(&o.stdout).expect("json on stdout")
}

#[test]
fn lmm_json_summary_has_the_light_mesh_figures() {
    let tmp = temp("json");
    let v = gazebo_ct_json(tmp.path(), &tmp.path().join("g.png"), &[]);
    assert_eq!(v["method"], "lmm");
    let mesh = &v["light_mesh"];
    let total = mesh["points_total"].as_u64().expect("points_total");
    let init = mesh["points_initialised"]
        .as_u64()
        .expect("points_initialised");
    assert!(init > 0 && init < total, "{mesh}");
    assert_eq!(
        v["open_fallbacks"], 0,
        "the gazebo is made of closed solids"
    );
    assert!(v["rays"]["parity_segments"].as_u64().expect("parity") > 0);
    assert_eq!(
        v["accel"]["light_tables"], 0,
        "the gazebo's first level (32 cells) is too small for light tables"
    );
}

/// `--lit-classes off` casts a parity segment for every class `on` takes
/// from a seen light; the image is the same byte for byte.
#[test]
fn lit_classes_off_casts_the_segments_and_changes_no_pixel() {
    let tmp = temp("lit");
    let dir = tmp.path();
    let run = |lit: &str| {
        let out = dir.join(format!("g-{lit}.png"));
        // One thread: two threads racing on a light point may both
        // classify it, and the counts would not add up exactly.
        let v = gazebo_ct_json(dir, &out, &["--lit-classes", lit, "--threads", "1"]);
        let count = |x: &serde_json::Value| x.as_u64().expect("a count");
        (
            std::fs::read(&out).expect("image"),
            count(&v["rays"]["parity_segments"]),
            count(&v["lit_classes"]),
        )
    };
    let (on, segments_on, lit_on) = run("on");
    let (off, segments_off, lit_off) = run("off");
    assert_eq!(lit_off, 0);
    assert!(lit_on > segments_on, "{lit_on} lit, {segments_on} segments");
    assert_eq!(segments_on + lit_on, segments_off);
    assert!(on == off, "the images differ");
}

/// `--cell-masks off` reads every light point of every set; `on` counts
/// most sets from the masks of what it already met in their cells. The
/// image and every other count are the same, on two threads too.
#[test]
fn cell_masks_off_reads_every_set_and_changes_no_pixel() {
    let tmp = temp("masks");
    let dir = tmp.path();
    let run = |masks: &str| {
        let out = dir.join(format!("g-{masks}.png"));
        // CC 20: cells of the mesh hold a few pixels each at 64x64.
        let extra = ["--cell-masks", masks, "--threads", "2"];
        let v = gazebo_ct_json_at(dir, &out, "64", "20", &extra);
        let count = |x: &serde_json::Value| x.as_u64().expect("a count");
        (
            std::fs::read(&out).expect("image"),
            count(&v["sets_from_masks"]),
            count(&v["sets"]),
            v["mean_set_size"].clone(),
        )
    };
    let (on, masks_on, sets_on, mean_on) = run("on");
    let (off, masks_off, sets_off, mean_off) = run("off");
    assert_eq!(masks_off, 0);
    assert!(
        4 * masks_on > sets_on,
        "{masks_on} of {sets_on} sets from masks"
    );
    assert_eq!((sets_on, mean_on), (sets_off, mean_off));
    assert!(on == off, "the images differ");
}

/// A render by `render` (given the image path and extra arguments, it
/// returns the `--json` summary) with `flag value` and a trace: the image's
/// bytes, the summary and the folded trace.
fn traced(
    dir: &Path,
    flag: &str,
    value: &str,
    render: impl Fn(&Path, &[&str]) -> serde_json::Value,
) -> (Vec<u8>, serde_json::Value, String) {
    let out = dir.join(format!("g-{value}.png"));
    let folded = dir.join(format!("g-{value}.folded"));
    let v = render(
        &out,
        &[flag, value, "--trace", folded.to_str().expect("utf8")],
    );
    let trace = std::fs::read_to_string(&folded).expect("trace");
    (std::fs::read(&out).expect("image"), v, trace)
}

/// The gazebo by RT at 64x48, `--json`.
fn gazebo_rt_json(out: &Path, extra: &[&str]) -> serde_json::Value {
    let args = vec![
        "render",
        "scenes/paper/gazebo.toml",
        "--width",
        "64",
        "--height",
        "48",
        "--out",
        out.to_str().expect("utf8"),
    ];
    json_render(args, extra)
}

fn count(v: &serde_json::Value, group: &str, key: &str) -> u64 {
    v[group][key].as_u64().expect("a count")
}

/// Two renders of one scene by two paths: the same image bytes and the
/// same, non-zero count of `rays`.
fn assert_same_render(
    (a, va): (&[u8], &serde_json::Value),
    (b, vb): (&[u8], &serde_json::Value),
    rays: &str,
) {
    assert!(count(va, "rays", rays) > 0);
    assert_eq!(count(va, "rays", rays), count(vb, "rays", rays));
    assert!(a == b, "the images differ");
}

/// `--primary accel` sends camera rays through the accelerator instead of
/// the tile bins (no binning span in the trace): the same image byte for
/// byte, the same primary rays.
#[test]
fn primary_accel_changes_no_pixel() {
    let tmp = temp("primary");
    let dir = tmp.path();
    let run = |v: &str| {
        traced(dir, "--primary", v, |out, extra| {
            gazebo_ct_json(dir, out, extra)
        })
    };
    let (bins, v_bins, trace_bins) = run("tile-bins");
    let (accel, v_accel, trace_accel) = run("accel");
    let span = "tile_bins::tile_bins";
    assert!(
        trace_bins.contains(span) && !trace_accel.contains(span),
        "--primary did not choose the path"
    );
    assert_same_render((&bins, &v_bins), (&accel, &v_accel), "primary");
}

/// `--shadow-rays accel` casts RT's shadow rays through the accelerator
/// instead of the lights' bins: the same bytes, the same ray counts, and
/// no binning span in the trace.
#[test]
fn shadow_rays_accel_changes_no_pixel() {
    let tmp = temp("shadow-rays");
    let dir = tmp.path();
    let run = |v: &str| traced(dir, "--shadow-rays", v, gazebo_rt_json);
    let (bins, v_bins, trace_bins) = run("light-bins");
    let (accel, v_accel, trace_accel) = run("accel");
    let span = "light_bins::light_bins";
    assert!(
        trace_bins.contains(span) && count(&v_bins, "accel", "light_bin_references") > 0,
        "the light bins were not built"
    );
    assert!(
        !trace_accel.contains(span) && count(&v_accel, "accel", "light_bin_references") == 0,
        "--shadow-rays accel built them"
    );
    assert_same_render((&bins, &v_bins), (&accel, &v_accel), "shadow");
}

#[test]
fn a_missing_scene_is_an_error_naming_it() {
    let tmp = temp("missing");
    let out = tmp.path().join("never.png");
    let o = lmm(&[
        "render",
        "scenes/no-such-scene.toml",
        "--out",
        out.to_str().expect("utf8"),
    ]);
    assert_eq!(o.status.code(), Some(1));
    let e = text(&o.stderr);
    assert!(e.contains("error: scenes/no-such-scene.toml"), "{e}");
    assert!(!out.exists());
}

#[test]
fn usage_errors_exit_with_code_two() {
    for args in [
        &["render", "scenes/cornell.toml", "--accel", "octree"][..],
        &["render", "scenes/cornell.toml", "--region", "5,5,2,9"][..],
        &[
            "render",
            "scenes/cornell.toml",
            "--effects",
            "shadows=fuzzy",
        ][..],
        &["render"][..],
    ] {
        let o = lmm(args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", text(&o.stderr));
    }
}

/// Renders the Cornell box with `args` into `image` (a name in a fresh
/// directory, with LMM's templates beside it) and checks the render is
/// refused before any work: exit code 1, no image written, no template
/// generated. Returns the error output and the image's path.
fn refused_before_any_work(image: &str, args: &[&str]) -> (String, String) {
    let tmp = temp("refused");
    let out = tmp.path().join(image);
    let out = out.to_str().expect("utf8").to_string();
    let templates = tmp.path().join("templates");
    let templates = templates.to_str().expect("utf8");
    let scene = ["render", "scenes/cornell.toml", "--out", &out];
    let o = lmm(&[&scene[..], &["--templates-dir", templates], args].concat());
    let e = text(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{args:?}: {e}");
    assert!(!Path::new(&out).exists(), "{args:?} wrote an image");
    assert!(
        !Path::new(templates).exists(),
        "{args:?} generated a template: it prepared the render first"
    );
    (e, out)
}

/// Each impossible parameter is refused before any work, with a message
/// naming the scene and the problem. (Into a `.png` path: an unwritable
/// output would fail these runs on its own.)
#[test]
fn impossible_parameters_are_errors_not_panics() {
    for (args, says) in [
        (
            &["--method", "lmm", "--cc", "0"][..],
            "CC must be at least 1",
        ),
        (
            &["--method", "lmm", "--ki", "0"][..],
            "kI must be a finite number",
        ),
        (&["--width", "0"][..], "has a zero side"),
        (&["--width", "40000"][..], "larger than 32768 on a side"),
        (&["--spp", "0"][..], "samples per pixel must be at least 1"),
        (
            &["--method", "lmm", "--region", "0,0,9999,10"][..],
            "is empty or outside the 512x512 image",
        ),
        // Deeper recursion than a worker's stack holds between two mirrors.
        (
            &["--max-depth", "100000"][..],
            "reflection depth 100000 is more than 64",
        ),
    ] {
        let (e, _) = refused_before_any_work("never.png", args);
        assert!(e.contains("error: scenes/cornell.toml: "), "{args:?}: {e}");
        assert!(e.contains(says), "{args:?}: {e}");
    }
}

/// An output path the renderer cannot write is refused before any work
/// (here, before LMM generates its template), named in the message.
#[test]
fn an_unknown_output_extension_fails_before_the_render() {
    let (e, out) = refused_before_any_work("frame.bmp", &["--method", "lmm"]);
    assert!(
        e.contains(&out) && e.contains("unknown image extension"),
        "{e}"
    );
}

/// So is an output in a directory that does not exist (it used to fail
/// only when the finished image was written).
#[test]
fn an_output_in_a_missing_directory_fails_before_the_render() {
    let (e, out) = refused_before_any_work("no-such-dir/frame.png", &["--method", "lmm"]);
    assert!(
        e.contains(&out) && e.contains("is not an existing directory"),
        "{e}"
    );
}

/// A trace file that cannot be created is an error naming it, exit 1 (the
/// Chrome trace writer panicked on it: exit 134).
#[test]
fn an_unwritable_trace_file_is_an_error_not_a_panic() {
    let tmp = temp("trace");
    for name in ["trace.json", "trace.folded"] {
        let trace = tmp.path().join("no-such-dir").join(name);
        let trace = trace.to_str().expect("utf8");
        let out = tmp.path().join("frame.png");
        let out = out.to_str().expect("utf8");
        let o = lmm(&[
            "render",
            "scenes/cornell.toml",
            "--out",
            out,
            "--trace",
            trace,
        ]);
        let e = text(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{name}: {e}");
        assert!(
            e.contains(trace) && e.contains("cannot write the trace"),
            "{e}"
        );
        assert!(!e.contains("panicked"), "{e}");
        assert!(!Path::new(out).exists(), "{name}: rendered anyway");
    }
}

/// A reader that stops early is no error: `lmm-cli info --json | head -1`
/// exits 0 with nothing on stderr (println! panicked on the closed pipe).
#[test]
fn a_reader_closing_stdout_early_is_not_an_error() {
    use std::process::Stdio;
    for args in [
        &["info", "scenes/cornell.toml", "--json"][..],
        &["info", "scenes/cornell.toml"][..],
    ] {
        let mut child = Command::new(env!("CARGO_BIN_EXE_lmm-cli"))
            .current_dir(workspace())
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("run lmm-cli");
        // Closed before lmm-cli writes a byte: its first write fails.
        drop(child.stdout.take());
        let o = child.wait_with_output().expect("wait");
        let e = text(&o.stderr);
        assert_eq!(o.status.code(), Some(0), "{args:?}: {e}");
        assert!(e.is_empty(), "{args:?}: {e}");
    }
}

#[test]
fn region_parts_assemble_into_the_full_render() {
    let tmp = temp("parts");
    let dir = tmp.path();
    let p = |n: &str| dir.join(n).to_str().expect("utf8").to_string();
    let base = [
        "render",
        "scenes/paper/gazebo.toml",
        "--width",
        "40",
        "--height",
        "30",
        "-q",
    ];
    let run = |extra: &[&str]| {
        let mut a: Vec<&str> = base.to_vec();
        a.extend_from_slice(extra);
        let o = lmm(&a);
        assert!(o.status.success(), "{}", text(&o.stderr));
    };
    let (full, top, bottom, joined) = (
        p("full.png"),
        p("top.png"),
        p("bottom.png"),
        p("joined.png"),
    );
    run(&["--out", &full]);
    run(&["--region", "0,0,40,13", "--out", &top]);
    run(&["--region", "0,13,40,30", "--out", &bottom]);
    let o = lmm(&["assemble", &top, &bottom, "--out", &joined]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let read = |f: &str| shading::output::read_image(Path::new(f)).expect("read");
    assert_eq!(read(&joined), read(&full));
    // A whole image rendered over a part takes the part's sidecar with
    // it: assembling the stale pair had put a 40x13 image where its old
    // region said, silently.
    let o = lmm(&[
        "render",
        "scenes/paper/gazebo.toml",
        "--width",
        "40",
        "--height",
        "13",
        "-q",
        "--out",
        &top,
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(!Path::new(&format!("{top}.part")).exists());
    let o = lmm(&["assemble", &top, &bottom, "--out", &joined]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        text(&o.stderr).contains("top.png.part"),
        "{}",
        text(&o.stderr)
    );
}

#[test]
fn info_lists_objects_closedness_and_the_plan() {
    let o = lmm(&["info", "scenes/paper/gazebo.toml", "--json"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    let objects = v["objects"].as_array().expect("objects");
    // Against the scene as the library loads it, each object's closedness
    // found again from its triangles.
    let scene = shading::load_scene(&workspace().join("scenes/paper/gazebo.toml")).expect("scene");
    assert_eq!(objects.len(), scene.objects.len());
    assert!(objects.len() > 1);
    for (o, want) in objects.iter().zip(&scene.objects) {
        let range = want.triangles.start as usize..want.triangles.end as usize;
        let closed = geometry::check_closed(&scene.triangles.as_slice()[range.clone()]).is_closed();
        assert_eq!(o["name"], want.name.as_str());
        assert_eq!(o["triangles"], range.len());
        assert_eq!(o["closed"], closed, "{}", want.name);
    }
    assert_eq!(v["triangles"], scene.triangles.len());
    // The suggested CC of the default step (1/100 of the X extent) is the
    // paper's 100.
    assert_eq!(v["suggested_cc"], 100);
    assert!(!v["plan"].as_array().expect("plan").is_empty());
}

/// `info` plans each light by its own `shadow` setting, as `render` does:
/// a `none` and a `hard` light need no light mesh (it used to plan both
/// as `auto`, so soft, with the light mesh needed).
#[test]
fn info_plans_each_light_by_its_shadow_mode_as_render_does() {
    let tmp = temp("info-modes");
    let root = workspace().canonicalize().expect("workspace");
    let spot = std::fs::read_to_string(root.join("scenes/spot.toml")).expect("spot.toml");
    // Mesh and texture files, relative to the scene, made absolute.
    let beside = format!("= \"{}/", root.join("scenes/spot").display());
    let spot = spot
        .replacen("name = \"key\"", "name = \"key\"\nshadow = \"none\"", 1)
        .replacen("name = \"fill\"", "name = \"fill\"\nshadow = \"hard\"", 1)
        .replace("= \"spot/", &beside);
    let scene = tmp.path().join("spot.toml");
    std::fs::write(&scene, spot).expect("write scene");
    let scene = scene.to_str().expect("utf8");
    let o = lmm(&["info", scene, "--json"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let info: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    let out = tmp.path().join("spot.png");
    let tpl = tmp.path().join("templates");
    let tpl = tpl.to_str().expect("utf8");
    let rendered = json_render(
        vec![
            "render",
            scene,
            "--method",
            "lmm",
            "--out",
            out.to_str().expect("utf8"),
        ],
        &[
            "--width",
            "16",
            "--height",
            "16",
            "--spp",
            "1",
            "--templates-dir",
            tpl,
        ],
    );
    let plan = info["plan"].as_array().expect("plan");
    assert_eq!(plan, rendered["plan"].as_array().expect("render plan"));
    let lines = plan
        .iter()
        .filter_map(|l| l.as_str())
        .collect::<Vec<_>>()
        .join("\n");
    assert!(lines.contains("not needed"), "{lines}");
}

/// A scene flat in x (a wall in the YZ plane): the renderer divides its
/// largest extent into CC steps, and `info` suggests by the same rule
/// rather than failing on a zero x extent.
#[test]
fn info_on_a_wall_flat_in_x_follows_the_renderers_step_rule() {
    let tmp = temp("flat-info");
    let wall = tmp.path().join("wall.obj");
    std::fs::write(&wall, "v 0 0 0\nv 0 2 0\nv 0 2 1\nv 0 0 1\nf 1 2 3 4\n").expect("write wall");
    let wall = wall.to_str().expect("utf8");
    let info = |extra: &[&str]| {
        let o = lmm(&[&["info", wall, "--json"][..], extra].concat());
        assert!(o.status.success(), "{extra:?}: {}", text(&o.stderr));
        serde_json::from_slice::<serde_json::Value>(&o.stdout).expect("json")
    };
    let v = info(&[]);
    assert_eq!(v["suggested_cc"], 100, "{v}");
    let step = v["step"].as_f64().expect("step");
    assert!((step - 0.02).abs() < 1e-6, "{step}");
    assert_eq!(info(&["--step", "0.5"])["suggested_cc"], 4);
}

#[test]
fn degraded_paths_are_announced() {
    let tmp = temp("degraded");
    let dir = tmp.path();
    let out = dir.join("c.png");
    let templates = dir.join("templates");
    let o = lmm(&[
        "render",
        "scenes/cornell.toml",
        "--width",
        "32",
        "--height",
        "32",
        "--spp",
        "1",
        "--method",
        "lmm",
        "--ki",
        "0.6",
        "--templates-dir",
        templates.to_str().expect("utf8"),
        "--out",
        out.to_str().expect("utf8"),
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let s = text(&o.stdout);
    // The Cornell box's walls are open quads, and kI = 0.6 leaves most
    // spheres without a light point.
    assert!(s.contains("open geometry under ct"), "{s}");
    assert!(s.contains("empty interpolation set"), "{s}");
    assert!(s.contains("was missing: generated it"), "{s}");
}

/// An option the chosen method does not read is a warning naming the
/// methods that do: `--cc 400` without `--method lmm` renders RT. Options
/// the method reads, and defaults never given, warn of nothing. Piped,
/// stderr carries no terminal colour codes.
#[test]
fn options_the_method_does_not_read_are_warned_about() {
    let tmp = temp("unused-options");
    let out = tmp.path().join("x.png");
    let out = out.to_str().expect("utf8");
    let tpl = tmp.path().join("templates");
    let tpl = tpl.to_str().expect("utf8");
    let small = ["--width", "8", "--height", "8", "--spp", "1", "--out", out];
    let warnings = |args: &[&str]| {
        let o = lmm(&[&["render", "scenes/cornell.toml"][..], args, &small].concat());
        assert!(o.status.success(), "{}", text(&o.stderr));
        assert!(!text(&o.stderr).contains('\u{1b}'), "{}", text(&o.stderr));
        text(&o.stderr)
            .lines()
            .filter(|l| l.contains("has no effect"))
            .map(|l| l.split(" WARN ").last().unwrap_or(l).trim().to_string())
            .collect::<Vec<_>>()
    };
    assert_eq!(
        warnings(&["--cc", "400", "--samples", "8"]),
        [
            "--cc has no effect under --method rt (it applies to --method lmm and lmm-limit)",
            "--samples has no effect under --method rt (it applies to --method lmm-limit and mc-area)",
        ]
    );
    assert_eq!(
        warnings(&[
            "--method",
            "mc-area",
            "--light-radius",
            "1",
            "--samples",
            "4",
            "--ns",
            "4"
        ]),
        ["--ns has no effect under --method mc-area (it applies to --method lmm)"]
    );
    let none: [&str; 0] = [];
    assert_eq!(
        warnings(&[
            "--method",
            "lmm",
            "--cc",
            "20",
            "--ns",
            "4",
            "--templates-dir",
            tpl
        ]),
        none
    );
    assert_eq!(warnings(&[]), none);
}

/// Output that cannot be written says where it was going: a full
/// standard output (it said only "No space left on device"), a compare
/// input of an extension lightmesh does not read, and a template
/// directory that is a file (it said "File exists").
#[test]
fn unwritable_or_unreadable_places_are_named() {
    if let Ok(full) = std::fs::File::create("/dev/full") {
        let o = Command::new(env!("CARGO_BIN_EXE_lmm-cli"))
            .current_dir(workspace())
            .args(["info", "scenes/spot.toml"])
            .stdout(full)
            .output()
            .expect("run lmm-cli");
        assert_eq!(o.status.code(), Some(1));
        assert!(
            text(&o.stderr).contains("writing to standard output"),
            "{}",
            text(&o.stderr)
        );
    }
    let o = lmm(&["compare", "scenes/spot.toml", "scenes/spot.toml"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        text(&o.stderr).contains("spot.toml: unknown image extension"),
        "{}",
        text(&o.stderr)
    );
    let tmp = temp("template-file");
    let file = tmp.path().join("not-a-dir");
    std::fs::write(&file, "x").expect("write");
    let out = tmp.path().join("out.png");
    let o = lmm(&[
        "render",
        "scenes/spot.toml",
        "--method",
        "lmm",
        "--width",
        "16",
        "--height",
        "16",
        "--templates-dir",
        file.to_str().expect("utf8"),
        "--ns",
        "2",
        "--out",
        out.to_str().expect("utf8"),
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(
        text(&o.stdout).contains("it exists and is not a directory"),
        "{}",
        text(&o.stdout)
    );
}

/// A cut-out object is open in `info`, whatever its mesh, and says why;
/// the plan counts its masked triangles.
#[test]
fn info_names_cut_out_objects_open() {
    let o = lmm(&["info", "scenes/foliage.toml"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let out = text(&o.stdout);
    assert!(out.contains("objects  1 (0 closed)"), "{out}");
    assert!(out.contains("with cut-outs (alpha-masked holes)"), "{out}");
    assert!(
        out.contains("plan     cut-outs: 600 triangles of 1 masked materials, 4.0 KiB of masks"),
        "{out}"
    );
    let o = lmm(&["info", "scenes/foliage.toml", "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    assert_eq!(v["objects"][0]["cut_out"], true);
    assert_eq!(v["objects"][0]["closed"], false);
}

/// A spot light's cone and range are shown by `info` (text and JSON) and
/// in the render's plan.
#[test]
fn info_and_the_plan_show_a_spot_lights_cone_and_range() {
    let o = lmm(&["info", "scenes/stage.toml"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let out = text(&o.stdout);
    assert!(
        out.contains("full within 18 deg, none past 28 deg; range 8"),
        "{out}"
    );
    let o = lmm(&["info", "scenes/stage.toml", "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    let spot = &v["lights"][0]["spot"];
    assert!(
        (spot["outer_deg"].as_f64().expect("outer") - 28.0).abs() < 1e-4,
        "{spot}"
    );
    assert!(
        (spot["inner_deg"].as_f64().expect("inner") - 18.0).abs() < 1e-4,
        "{spot}"
    );
    assert_eq!(v["lights"][0]["range"], 8.0);
    assert!(v["lights"][1]["spot"].is_null() && v["lights"][1]["range"].is_null());
}

/// A directional light is shown by its direction, with no position.
#[test]
fn info_shows_a_directional_light_by_its_direction() {
    let o = lmm(&["info", "scenes/sunlit.toml"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let out = text(&o.stdout);
    let sun = out
        .lines()
        .find(|l| l.starts_with("light    sun:"))
        .expect("the sun's line");
    assert!(!sun.contains("position"), "{sun}");
    assert!(
        sun.contains("directional, its light travelling along [0.391, -0.869, 0.304]"),
        "{sun}"
    );
    let o = lmm(&["info", "scenes/sunlit.toml", "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    assert!(v["lights"][0]["position"].is_null());
    let d = v["lights"][0]["directional"]
        .as_array()
        .expect("a direction");
    assert!((d[1].as_f64().expect("y") + 0.869).abs() < 1e-3, "{d:?}");
    assert!(v["lights"][1]["directional"].is_null() && v["lights"][1]["position"].is_array());
}
