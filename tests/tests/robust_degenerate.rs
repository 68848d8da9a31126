//! Degenerate geometry through the whole renderer: zero-area and collinear
//! triangles, duplicate vertices and triangles, coplanar overlapping
//! triangles, flat scenes (zero extent along an axis), a single triangle
//! and an empty scene.

use geometry::{Camera, Vec3};
use glam::DVec3;
use lightmesh_core::LocalVisibility;
use lightmesh_tests::robust::{lmm, lmm_t, render_with, TempDir};
use lightmesh_tests::{box_over_ground, quad, scene, Part};
use shading::output::linear_to_srgb8;
use shading::pipeline::Method;
use shading::render::Frame;
use shading::{load_scene, CameraSpec, Material, Scene};

fn methods() -> Vec<(&'static str, Method)> {
    vec![
        ("rt", Method::Rt),
        ("lmm none", lmm(40, 2.0, LocalVisibility::None)),
        ("lmm ct", lmm(40, 2.0, LocalVisibility::Ct)),
        ("lmm ot", lmm(40, 2.0, LocalVisibility::Ot)),
        ("lmm ct templates", lmm_t(40, 2.0, LocalVisibility::Ct, 8)),
    ]
}

fn render_all(make: &dyn Fn() -> Scene) -> Vec<(&'static str, Frame)> {
    let tmp = TempDir::new("degenerate");
    methods()
        .into_iter()
        .map(|(name, m)| {
            let (frame, _) = render_with(make(), m, |j| j.templates_dir = tmp.root().to_path_buf());
            assert!(frame.pixels.iter().all(|p| p.is_finite()), "{name}");
            (name, frame)
        })
        .collect()
}

/// Appends `extra` to `s` as its own object with the default material.
fn with_part(mut s: Scene, name: &str, extra: Vec<[Vec3; 3]>) -> Scene {
    let mut tris = s.triangles.as_slice().to_vec();
    let start = tris.len() as u32;
    let closed = geometry::check_closed(&extra);
    let n = extra.len();
    tris.extend(extra);
    s.triangles = geometry::Triangles::new(tris);
    s.materials.push(Material::default());
    let m = (s.materials.len() - 1) as u32;
    s.material_of.extend(std::iter::repeat_n(m, n));
    s.object_of
        .extend(std::iter::repeat_n(s.objects.len() as u32, n));
    s.objects.push(shading::Object {
        name: name.into(),
        triangles: start..start + n as u32,
        closed,
    });
    s
}

/// Zero-area triangles (a repeated vertex, three collinear vertices, all
/// three the same) inside the scene box add no pixel: every method gives
/// the image without them, bit for bit.
#[test]
fn zero_area_and_collinear_triangles_change_no_pixel() {
    let base = || box_over_ground((48, 36));
    let a = Vec3::new(0.3, 0.0, 0.2);
    let b = Vec3::new(-1.0, 1.0, -1.0);
    let junk = vec![
        [a, a, Vec3::new(1.0, 2.0, 0.5)],
        [
            Vec3::new(-2.0, 0.0, 0.0),
            Vec3::ZERO,
            Vec3::new(2.0, 0.0, 0.0),
        ],
        [
            Vec3::new(-1.0, 0.5, -1.0),
            Vec3::new(0.0, 1.0, 0.0),
            Vec3::new(1.0, 1.5, 1.0),
        ],
        [b, b, b],
        [
            Vec3::new(0.0, 3.0, 0.0),
            Vec3::new(0.0, 3.0, 0.0),
            Vec3::new(0.5, 3.0, 0.5),
        ],
    ];
    let plain = render_all(&base);
    let junky = render_all(&|| with_part(base(), "junk", junk.clone()));
    for ((name, p), (_, j)) in plain.iter().zip(&junky) {
        assert_eq!(p.pixels, j.pixels, "{name}");
        assert_eq!(p.visibility, j.visibility, "{name}");
    }
}

/// Every triangle of the occluder given twice (duplicate vertices and
/// faces, exactly coplanar and overlapping), as the same closed object, and
/// a second, overlapping ground quad half a unit off, coplanar with the
/// ground's top: the images match the scene without them to 1/255.
#[test]
fn duplicate_and_coplanar_overlapping_triangles_render_like_one() {
    let base = || box_over_ground((48, 36));
    let doubled = || {
        let mut s = base();
        let occ = &s.objects[1];
        let range = occ.triangles.start as usize..occ.triangles.end as usize;
        let twice: Vec<[Vec3; 3]> = s.triangles.as_slice()[range].to_vec();
        s = with_part(s, "occluder copy", twice);
        with_part(
            s,
            "overlapping floor",
            quad(
                Vec3::new(-3.5, 0.0, -3.5),
                Vec3::new(-3.5, 0.0, 4.0),
                Vec3::new(4.0, 0.0, 4.0),
                Vec3::new(4.0, 0.0, -3.5),
            ),
        )
    };
    let plain = render_all(&base);
    let twice = render_all(&doubled);
    for ((name, p), (_, t)) in plain.iter().zip(&twice) {
        let bad = p
            .pixels
            .iter()
            .zip(&t.pixels)
            .filter(|(a, b)| {
                (0..3).any(|c| linear_to_srgb8(a[c]).abs_diff(linear_to_srgb8(b[c])) > 1)
            })
            .count();
        assert_eq!(bad, 0, "{name}: {bad} pixels differ");
    }
}

/// Formula (1) at pixel `(x, y)` for a lit, unoccluded plane through the
/// origin with normal `n` (closed form, f64), or `None` where the ray
/// misses the part of the plane that `inside` accepts.
fn lit_plane(
    camera: &Camera,
    (x, y): (u32, u32),
    n: Vec3,
    inside: &dyn Fn(DVec3) -> bool,
    light: Vec3,
    intensity: f32,
    ambient: f32,
) -> Option<f64> {
    let ray = camera.ray(x as f32 + 0.5, y as f32 + 0.5);
    let (o, d, n) = (ray.origin.as_dvec3(), ray.dir.as_dvec3(), n.as_dvec3());
    let t = -o.dot(n) / d.dot(n);
    let p = o + t * d;
    if t.is_nan() || t <= 0.0 || !inside(p) {
        return None;
    }
    let to_l = light.as_dvec3() - p;
    let d2 = to_l.length_squared();
    let cos = (to_l.dot(n) / d2.sqrt()).abs();
    let kd = 0.7;
    Some(f64::from(ambient) * kd + f64::from(intensity) / d2 * kd * cos)
}

/// A scene with no extent along one axis (one quad in the plane y = 0, or
/// one in x = 0, where CC counts along a zero extent and h comes from the
/// largest one) and a single triangle: nothing occludes, so every pixel is
/// formula (1) and every light point sees the light, for every method.
#[test]
fn flat_scenes_and_a_single_triangle_render_formula_one() {
    let h = 2.0;
    let floor = quad(
        Vec3::new(-h, 0.0, -h),
        Vec3::new(-h, 0.0, h),
        Vec3::new(h, 0.0, h),
        Vec3::new(h, 0.0, -h),
    );
    let wall = quad(
        Vec3::new(0.0, -h, -h),
        Vec3::new(0.0, h, -h),
        Vec3::new(0.0, h, h),
        Vec3::new(0.0, -h, h),
    );
    let triangle = vec![[
        Vec3::new(-h, 0.0, -h),
        Vec3::new(-h, 0.0, h),
        Vec3::new(h, 0.0, 0.0),
    ]];
    let m = 0.999 * f64::from(h);
    let square = move |p: DVec3| p.abs().max_element() < m;
    // The triangle's corners in (x, z): (-2, -2), (-2, 2), (2, 0).
    let in_triangle = |p: DVec3| p.x > -1.99 && p.z < 0.999 - p.x / 2.0 && p.z > -0.999 + p.x / 2.0;
    let cases: [(&str, _, _, &dyn Fn(DVec3) -> bool); 3] = [
        ("floor", floor, Vec3::Y, &square),
        ("wall", wall, Vec3::X, &square),
        ("triangle", triangle, Vec3::Y, &in_triangle),
    ];
    for (name, tris, n, inside) in cases {
        let light = 3.0 * n + Vec3::new(0.2, 0.3, -0.1);
        let cam = CameraSpec {
            eye: 5.0 * n + Vec3::new(0.5, 0.7, 1.5),
            target: Vec3::ZERO,
            up: if n == Vec3::Y { Vec3::Z } else { Vec3::Y },
            vfov_deg: 60.0,
        };
        let make = || {
            scene(
                vec![Part::new("flat", tris.clone())],
                &[(light, Vec3::splat(4.0))],
                cam,
                (40, 30),
            )
        };
        let camera =
            Camera::look_at(cam.eye, cam.target, cam.up, cam.vfov_deg, 40, 30).expect("camera");
        let ambient = 0.02;
        for (method, frame) in render_all(&make) {
            let mut checked = 0;
            for y in 0..30 {
                for x in 0..40 {
                    let k = (y * 40 + x) as usize;
                    let Some(want) = lit_plane(&camera, (x, y), n, inside, light, 4.0, ambient)
                    else {
                        continue;
                    };
                    checked += 1;
                    assert_eq!(
                        frame.visibility[k], 1.0,
                        "{name} {method}: pixel ({x}, {y})"
                    );
                    let got = frame.pixels[k];
                    for c in 0..3 {
                        let (a, b) = (linear_to_srgb8(got[c]), linear_to_srgb8(want as f32));
                        assert!(a.abs_diff(b) <= 1, "{name} {method} ({x}, {y}): {a} vs {b}");
                    }
                }
            }
            assert!(checked > 100, "{name} {method}: {checked}");
        }
    }
}

/// A scene with no triangles at all: every method renders the background
/// (default camera and light), through an in-memory scene and through an
/// OBJ file without faces.
#[test]
fn an_empty_scene_renders_the_background() {
    let tmp = TempDir::new("empty");
    let path = tmp.write("empty.obj", "# nothing\nv 0 0 0\n");
    let loaded = load_scene(&path).expect("an OBJ without faces loads");
    assert_eq!(loaded.triangles.len(), 0);
    let in_memory = || {
        let mut s = scene(
            vec![],
            &[],
            CameraSpec {
                eye: Vec3::new(0.0, 1.0, 3.0),
                target: Vec3::ZERO,
                up: Vec3::Y,
                vfov_deg: 45.0,
            },
            (16, 12),
        );
        s.settings.background = Vec3::new(0.1, 0.2, 0.3);
        s
    };
    for make in [&in_memory as &dyn Fn() -> Scene, &|| loaded.clone()] {
        let background = make().settings.background;
        for (name, frame) in render_all(make) {
            assert!(frame.pixels.iter().all(|&p| p == background), "{name}");
            assert!(frame.visibility.iter().all(|&v| v == 0.0), "{name}");
        }
    }
}

/// Faces that collapse in an OBJ file (collinear corners, a repeated
/// vertex, a corner given twice) are dropped with a warning, duplicate
/// vertex records and a face given twice are kept, and the scene renders.
#[test]
fn degenerate_obj_faces_are_dropped_and_the_rest_renders() {
    let tmp = TempDir::new("degenerate-obj");
    let text = "v 0 0 0\nv 1 0 0\nv 2 0 0\nv 0 0 1\nv 0 0 0\nv 1 0 1\n\
                f 1 2 3\nf 1 1 4\nf 1 5 4\nf 1 4 2\nf 1 4 2\nf 2 4 6\n";
    let path = tmp.write("degenerate.obj", text);
    let s = load_scene(&path).expect("loads");
    assert_eq!(s.triangles.len(), 3, "{:?}", s.warnings);
    assert!(
        s.warnings
            .iter()
            .any(|w| w.contains("fewer than three distinct corners or no area")),
        "{:?}",
        s.warnings
    );
    for (name, frame) in render_all(&|| s.clone()) {
        assert!(
            frame.visibility.iter().any(|&v| v > 0.0),
            "{name}: nothing lit"
        );
    }
}
