//! Camera rays through the tile bins give the accelerator's first hits,
//! and shadow rays through the lights' cube-face bins its answers, so the
//! image is the same bit for bit with either path taken away: on the
//! shipped scenes (RT and LMM, one and four samples per pixel, a region),
//! and on the shared scene files when they are there.

use std::path::{Path, PathBuf};

use shading::pipeline::{
    make_visibility, prepare, render_prepared, Method, NoProgress, RenderJob, ShadowRays,
};
use shading::render::{Frame, PrimaryRays, Region, RenderCounters};

fn workspace(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(rel)
}

/// The render, and whether some light's shadow rays went through bins.
fn render(
    job: &RenderJob,
    primary: PrimaryRays,
    shadow: ShadowRays,
) -> (Frame, RenderCounters, bool) {
    let mut job = job.clone();
    job.primary = primary;
    job.shadow_rays = shadow;
    let prepared = prepare(&job).unwrap_or_else(|e| panic!("{}: {e}", job.scene.display()));
    let vis = make_visibility(job.method, &prepared).expect("visibility");
    let (frame, counters) = render_prepared(&prepared, &vis, &NoProgress);
    // After the render: soft lights are binned during it.
    let light_binned = prepared.accel.stats().light_bin_references > 0;
    (frame, counters, light_binned)
}

/// Renders `job` with both kinds of bins, and with each taken away in
/// turn; returns whether the shadow rays went through light bins.
fn assert_same_image(job: &RenderJob) -> bool {
    let (bins, cb, light_binned) = render(job, PrimaryRays::TileBins, ShadowRays::LightBins);
    let lit = bins.pixels.iter().filter(|p| p.max_element() > 0.0).count();
    assert!(
        lit > 0,
        "{}: a black image proves nothing",
        job.scene.display()
    );
    for (primary, shadow, what) in [
        (
            PrimaryRays::Accelerator,
            ShadowRays::LightBins,
            "the tile bins",
        ),
        (
            PrimaryRays::TileBins,
            ShadowRays::Accelerator,
            "the light bins",
        ),
    ] {
        let (accel, ca, _) = render(job, primary, shadow);
        assert_same_render(job, (&bins, &cb), (&accel, &ca), what);
    }
    light_binned
}

fn assert_same_render(
    job: &RenderJob,
    (bins, cb): (&Frame, &RenderCounters),
    (accel, ca): (&Frame, &RenderCounters),
    what: &str,
) {
    assert!(
        bins == accel,
        "{}: {what} changed the image",
        job.scene.display()
    );
    // LMM's light-point counts move by a ray or two where threads race to
    // one light point; the per-pixel counts do not.
    let per_pixel = |c: &RenderCounters| {
        let v = &c.visibility;
        (
            c.primary_rays,
            c.reflection_rays,
            c.lights_culled,
            v.sets,
            v.set_size_sum,
        )
    };
    let name = job.scene.display();
    assert_eq!(
        per_pixel(cb),
        per_pixel(ca),
        "{name}: {what} changed the counters"
    );
    if job.method == Method::Rt {
        assert_eq!(cb, ca, "{name}: {what} changed a counter");
    }
}

fn job(scene: PathBuf, size: (u32, u32)) -> RenderJob {
    let mut job = RenderJob::new(scene);
    job.width = Some(size.0);
    job.height = Some(size.1);
    job
}

#[test]
fn the_shipped_scenes_render_the_same_through_the_bins() {
    let mut light_binned = 0;
    for scene in [
        "scenes/cornell.toml",
        "scenes/spot.toml",
        "scenes/stage.toml",
        "scenes/sunlit.toml",
        "scenes/paper/gazebo.toml",
        "scenes/box/Box.glb",
        "scenes/foliage.toml",
    ] {
        light_binned += usize::from(assert_same_image(&job(workspace(scene), (72, 54))));
    }
    // The cow (three times: under plain, spot and directional lights; a
    // directional light is never binned) has too many triangles
    // for so few pixels to pay for bins,
    // and nothing can shadow the box (the plan proves its light
    // unoccluded), so neither gets them; the foliage's cut-out leaves go
    // through them with their holes.
    assert_eq!(
        light_binned, 3,
        "the light bins were not built exactly where they pay"
    );
}

#[test]
fn supersampled_region_and_lmm_renders_are_the_same_through_the_bins() {
    let dir = lightmesh_tests::TempDir::new("primary-rays");
    let mut j = job(workspace("scenes/paper/gazebo.toml"), (61, 47));
    j.spp = Some(4);
    assert!(assert_same_image(&j));
    j.spp = Some(1);
    j.region = Some(Region {
        x0: 9,
        y0: 5,
        x1: 50,
        y1: 40,
    });
    assert_same_image(&j);
    j.region = None;
    j.templates_dir = dir.path("templates");
    j.method = Method::Lmm(Default::default());
    assert!(
        assert_same_image(&j),
        "the light points' rays towards LMM's soft lights were not binned during the render"
    );
}

/// Real files: obj and glTF, open meshes, cameras inside rooms.
#[test]
fn the_shared_scenes_render_the_same_through_the_bins() {
    let Some(dir) = lightmesh_tests::shared_scenes("skipping the shared-scene comparison") else {
        return;
    };
    let mut checked = 0;
    for name in [
        "obj/cornell_box/cornell_box.obj",
        "obj/lowpoly_city/lowpoly_city.obj",
        "obj/stanford_bunny/stanford-bunny.obj",
        "obj/utah_teapot/teapot.obj",
        "gltf/Box/glTF-Binary/Box.glb",
    ] {
        let path = dir.join(name);
        if path.is_file() {
            assert_same_image(&job(path, (48, 36)));
            checked += 1;
        }
    }
    assert!(
        checked > 0,
        "none of the shared scenes named here exists in {}",
        dir.display()
    );
}
