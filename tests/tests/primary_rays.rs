//! Camera rays through the tile bins give the accelerator's first hits, so
//! the image is the same bit for bit: on the shipped scenes
//! (RT and LMM, one and four samples per pixel, a region), and on the
//! shared scene files when they are there.

use std::path::{Path, PathBuf};

use shading::pipeline::{make_visibility, prepare, render_prepared, Method, NoProgress, RenderJob};
use shading::render::{Frame, PrimaryRays, Region, RenderCounters};

fn workspace(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(rel)
}

fn render(job: &RenderJob, primary: PrimaryRays) -> (Frame, RenderCounters) {
    let mut job = job.clone();
    job.primary = primary;
    let prepared = prepare(&job).unwrap_or_else(|e| panic!("{}: {e}", job.scene.display()));
    let vis = make_visibility(job.method, &prepared).expect("visibility");
    render_prepared(&prepared, &vis, &NoProgress)
}

fn assert_same_image(job: &RenderJob) {
    let (bins, cb) = render(job, PrimaryRays::TileBins);
    let (accel, ca) = render(job, PrimaryRays::Accelerator);
    let lit = bins.pixels.iter().filter(|p| p.max_element() > 0.0).count();
    assert!(
        lit > 0,
        "{}: a black image proves nothing",
        job.scene.display()
    );
    assert!(
        bins == accel,
        "{}: the tile bins changed the image",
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
    assert_eq!(per_pixel(&cb), per_pixel(&ca), "{name}: and the counters");
    if job.method == Method::Rt {
        assert_eq!(cb, ca, "{name}: and every counter");
    }
}

fn job(scene: PathBuf, size: (u32, u32)) -> RenderJob {
    let mut job = RenderJob::new(scene);
    job.width = Some(size.0);
    job.height = Some(size.1);
    job
}

#[test]
fn the_shipped_scenes_render_the_same_through_the_tile_bins() {
    for scene in [
        "scenes/cornell.toml",
        "scenes/spot.toml",
        "scenes/paper/gazebo.toml",
        "scenes/box/Box.glb",
    ] {
        assert_same_image(&job(workspace(scene), (72, 54)));
    }
}

#[test]
fn supersampled_region_and_lmm_renders_are_the_same_through_the_tile_bins() {
    let dir = lightmesh_tests::TempDir::new("primary-rays");
    let mut j = job(workspace("scenes/paper/gazebo.toml"), (61, 47));
    j.spp = Some(4);
    assert_same_image(&j);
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
    assert_same_image(&j);
}

/// Real files: obj and glTF, open meshes, cameras inside rooms.
#[test]
fn the_shared_scenes_render_the_same_through_the_tile_bins() {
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
