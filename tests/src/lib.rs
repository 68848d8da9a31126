//! Cross-crate integration tests for lightmesh live in `tests/*.rs`; this
//! library holds the small scene builders they share, so each test states
//! its geometry in a line instead of repeating mesh code, the file
//! helpers ([`TempDir`], [`shared_scenes`]), and [`robust`]'s in-process
//! renders and closed-form shadow scene.

pub mod robust;

use accel_grid::BruteForce;
use geometry::{check_closed, Camera, Triangles, Vec3};
use lightmesh_core::HardShadows;
use shading::effects::{plan_effects, EffectsOverride, EffectsPlan, SoftReach};
use shading::render::{Frame, Integrator, PrimaryRays, Region, RenderOptions};
use shading::{CameraSpec, Material, Object, PointLight, RenderSettings, Scene};

/// The 12 outward-facing triangles of the box `[min, max]` (a closed solid).
pub fn box_mesh(min: Vec3, max: Vec3) -> Vec<[Vec3; 3]> {
    let v = |x: bool, y: bool, z: bool| {
        Vec3::new(
            if x { max.x } else { min.x },
            if y { max.y } else { min.y },
            if z { max.z } else { min.z },
        )
    };
    let quad = |a: Vec3, b: Vec3, c: Vec3, d: Vec3| [[a, b, c], [a, c, d]];
    let (f, t) = (false, true);
    [
        quad(v(f, f, f), v(f, t, f), v(t, t, f), v(t, f, f)), // -z
        quad(v(f, f, t), v(t, f, t), v(t, t, t), v(f, t, t)), // +z
        quad(v(f, f, f), v(t, f, f), v(t, f, t), v(f, f, t)), // -y
        quad(v(f, t, f), v(f, t, t), v(t, t, t), v(t, t, f)), // +y
        quad(v(f, f, f), v(f, f, t), v(f, t, t), v(f, t, f)), // -x
        quad(v(t, f, f), v(t, t, f), v(t, t, t), v(t, f, t)), // +x
    ]
    .concat()
}

/// Two triangles of the quad `a, b, c, d` (a planar ring of corners),
/// wound so that they face away from `centre`.
fn quad_facing_out(a: Vec3, b: Vec3, c: Vec3, d: Vec3, centre: Vec3) -> [[Vec3; 3]; 2] {
    let n = (b - a).cross(c - a);
    if n.dot(a - centre) > 0.0 {
        [[a, b, c], [a, c, d]]
    } else {
        [[a, c, b], [a, d, c]]
    }
}

/// A square tube (0.7 wide, from y = 0.15 to 0.85) along the closed path
/// of a bow tie over [-1, 1]^2 in x and z (two diagonals and two sides),
/// mitred at its corners: one connected closed surface, consistently
/// oriented, whose diagonals pass through each other at the origin.
/// Returns the tube and the four segments' convex prisms (the tube's
/// faces plus mitre caps), whose union it bounds.
pub fn bow_tie_tube() -> (Vec<[Vec3; 3]>, Vec<Vec<[Vec3; 3]>>) {
    let joints =
        [(-1.0, -1.0), (1.0, 1.0), (1.0, -1.0), (-1.0, 1.0)].map(|(x, z)| Vec3::new(x, 0.0, z));
    let (half_width, y0, y1) = (0.35, 0.15, 0.85);
    let n = joints.len();
    // Left normals of the segments in the ground plane, and the mitre
    // offsets at the joints (half a width from both segments' sides).
    let normals: Vec<Vec3> = (0..n)
        .map(|i| {
            let d = (joints[(i + 1) % n] - joints[i]).normalize();
            Vec3::new(-d.z, 0.0, d.x)
        })
        .collect();
    let mitre: Vec<Vec3> = (0..n)
        .map(|i| {
            let (a, b) = (normals[(i + n - 1) % n], normals[i]);
            (a + b) * (half_width / (1.0 + a.dot(b)))
        })
        .collect();
    let up = |v: Vec3, y: f32| Vec3::new(v.x, y, v.z);
    let (mut tube, mut pieces) = (Vec::new(), Vec::new());
    for i in 0..n {
        let j = (i + 1) % n;
        let (l0, r0) = (joints[i] + mitre[i], joints[i] - mitre[i]);
        let (l1, r1) = (joints[j] + mitre[j], joints[j] - mitre[j]);
        let centre = up((joints[i] + joints[j]) * 0.5, 0.5 * (y0 + y1));
        let q = |a: Vec3, b: Vec3, c: Vec3, d: Vec3| quad_facing_out(a, b, c, d, centre);
        let sides = [
            q(up(l0, y0), up(l1, y0), up(l1, y1), up(l0, y1)),
            q(up(r0, y0), up(r1, y0), up(r1, y1), up(r0, y1)),
            q(up(l0, y0), up(l1, y0), up(r1, y0), up(r0, y0)),
            q(up(l0, y1), up(l1, y1), up(r1, y1), up(r0, y1)),
        ];
        let ends = [
            q(up(l0, y0), up(r0, y0), up(r0, y1), up(l0, y1)),
            q(up(l1, y0), up(r1, y0), up(r1, y1), up(l1, y1)),
        ];
        tube.extend(sides.iter().flatten());
        pieces.push(sides.iter().chain(&ends).flatten().copied().collect());
    }
    (tube, pieces)
}

/// A single-sided quad (an open object) with corners `a, b, c, d` in order.
pub fn quad(a: Vec3, b: Vec3, c: Vec3, d: Vec3) -> Vec<[Vec3; 3]> {
    vec![[a, b, c], [a, c, d]]
}

/// One piece of a test scene.
#[derive(Clone, Debug)]
pub struct Part {
    pub name: &'static str,
    pub triangles: Vec<[Vec3; 3]>,
    pub material: Material,
}

impl Part {
    pub fn new(name: &'static str, triangles: Vec<[Vec3; 3]>) -> Self {
        Part {
            name,
            triangles,
            material: Material::default(),
        }
    }
}

/// A scene from parts (each its own object and material, closedness
/// checked as the loaders do), point lights and a camera.
pub fn scene(
    parts: Vec<Part>,
    lights: &[(Vec3, Vec3)],
    camera: CameraSpec,
    size: (u32, u32),
) -> Scene {
    let mut tris = Vec::new();
    let mut material_of = Vec::new();
    let mut object_of = Vec::new();
    let mut materials = Vec::new();
    let mut objects = Vec::new();
    for (k, part) in parts.into_iter().enumerate() {
        let start = tris.len() as u32;
        material_of.extend(std::iter::repeat_n(k as u32, part.triangles.len()));
        object_of.extend(std::iter::repeat_n(k as u32, part.triangles.len()));
        objects.push(Object {
            name: part.name.to_string(),
            triangles: start..start + part.triangles.len() as u32,
            closed: check_closed(&part.triangles),
        });
        tris.extend(part.triangles);
        materials.push(part.material);
    }
    Scene {
        source: "test-scene".into(),
        triangles: Triangles::new(tris),
        normals: None,
        uvs: None,
        colors: None,
        material_of,
        object_of,
        materials,
        objects,
        lights: lights
            .iter()
            .enumerate()
            .map(|(i, &(position, intensity))| PointLight {
                name: format!("light{i}"),
                position,
                intensity,
                emission: lightmesh_core::Emission::EVERYWHERE,
                shadow: shading::effects::ShadowMode::Auto,
            })
            .collect(),
        camera: Some(camera),
        ambient: Vec3::splat(0.02),
        settings: RenderSettings {
            width: size.0,
            height: size.1,
            ..RenderSettings::default()
        },
        warnings: vec![],
    }
}

/// A ground slab with a box floating above it and a light above both: a
/// large occluder casting a clear shadow, seen from the front and above.
pub fn box_over_ground(size: (u32, u32)) -> Scene {
    scene(
        box_over_ground_parts(),
        &[(Vec3::new(0.5, 4.0, 0.3), Vec3::splat(16.0))],
        box_over_ground_camera(),
        size,
    )
}

/// The ground slab and the floating box of [`box_over_ground`], for tests
/// that add to them.
pub fn box_over_ground_parts() -> Vec<Part> {
    vec![
        Part::new(
            "ground",
            box_mesh(Vec3::new(-4.0, -0.2, -4.0), Vec3::new(4.0, 0.0, 4.0)),
        ),
        Part::new(
            "occluder",
            box_mesh(Vec3::new(-1.0, 1.0, -1.0), Vec3::new(1.0, 1.4, 1.0)),
        ),
    ]
}

/// The camera of [`box_over_ground`]: in front and above.
pub fn box_over_ground_camera() -> CameraSpec {
    CameraSpec {
        eye: Vec3::new(0.0, 6.0, 7.0),
        target: Vec3::new(0.0, 0.3, 0.0),
        up: Vec3::Y,
        vfov_deg: 45.0,
    }
}

/// The shared scene data (`LIGHTMESH_SHARED_SCENES`, else `shared/scenes`
/// beside the workspace), or `None` with `note` printed when it is not
/// there: tests that need it skip, the rest of a test file still runs.
/// With `LIGHTMESH_REQUIRE_SHARED_SCENES` set, missing data fails the test
/// instead, for a machine that has the data and must not lose that
/// coverage quietly.
pub fn shared_scenes(note: &str) -> Option<std::path::PathBuf> {
    let dir = std::env::var_os("LIGHTMESH_SHARED_SCENES")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| {
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/scenes")
        });
    if dir.is_dir() {
        return Some(dir);
    }
    assert!(
        std::env::var_os("LIGHTMESH_REQUIRE_SHARED_SCENES").is_none(),
        "shared scenes not found at {} (LIGHTMESH_REQUIRE_SHARED_SCENES is set): {note}",
        dir.display()
    );
    eprintln!("note: shared scenes not found at {}: {note}", dir.display());
    None
}

/// A fresh directory for one test's files, removed on drop (also when the
/// test panics, which is why tests use this rather than a fixed path).
#[derive(Debug)]
pub struct TempDir(tempfile::TempDir);

impl TempDir {
    /// Unique per call (tests of one binary run in parallel); `name` makes
    /// a directory left by a killed run easy to trace to its test.
    pub fn new(name: &str) -> Self {
        let dir = tempfile::Builder::new()
            .prefix(&format!("lightmesh-test-{name}-"))
            .tempdir()
            .expect("temp dir");
        TempDir(dir)
    }

    /// The directory itself.
    pub fn root(&self) -> &std::path::Path {
        self.0.path()
    }

    pub fn path(&self, rel: &str) -> std::path::PathBuf {
        self.root().join(rel)
    }

    /// Writes a new file at `rel`, creating its directories. An existing
    /// file is removed first: overwriting in place makes ext4 flush the
    /// truncated file, about 2 ms a write, which adds up in fuzzing.
    pub fn write(&self, rel: &str, contents: impl AsRef<[u8]>) -> std::path::PathBuf {
        let p = self.path(rel);
        if let Some(dir) = p.parent() {
            std::fs::create_dir_all(dir).expect("dir");
        }
        let _ = std::fs::remove_file(&p);
        std::fs::write(&p, contents).expect("write");
        p
    }
}

/// `scene` through `camera` by RT with hard shadows, over brute force (the
/// reference accelerator), `spp` samples a pixel, reflection to the depth
/// the plan sets, `background` where rays miss; the frame and the plan.
pub fn render_rt(
    scene: &Scene,
    camera: Camera,
    spp: u32,
    background: Vec3,
    forced: &EffectsOverride,
) -> (Frame, EffectsPlan) {
    let plan = plan_effects(
        scene,
        camera.eye,
        &[],
        false,
        SoftReach::Within(0.0),
        forced,
    );
    let accel = BruteForce::new(shading::cutout::ray_triangles(scene, &plan));
    let lights: Vec<Vec3> = scene.lights.iter().map(|l| l.position).collect();
    let vis = HardShadows::new(&accel, lights);
    let integrator = Integrator {
        scene,
        accel: &accel,
        vis: &vis,
        plan: &plan,
        camera,
        options: RenderOptions {
            spp,
            max_depth: plan.reflection_depth,
            background,
            region: Region::full(camera.width(), camera.height()),
            primary: PrimaryRays::default(),
            light_visibility: false,
        },
    };
    let frame = integrator.render(&|_| {}).0;
    (frame, plan)
}
