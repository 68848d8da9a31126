//! Cut-outs (alpha-masked surfaces) through the whole renderer, against
//! values computed independently: a leaf quad with a checker mask over a
//! ground plane, whose view and hard shadow follow from ray-plane
//! intersections and the mask's texels; LMM's soft shadow through the
//! holes against the same leaf with its holes modelled as missing
//! triangles; and the effects plan's treatment of a cut-out solid.

use std::sync::Arc;

use accel_grid::AccelKind;
use geometry::{Camera, Vec3};
use glam::Vec2;
use lightmesh_core::LocalVisibility;
use lightmesh_tests::robust::{lmm, render_with};
use lightmesh_tests::{box_mesh, quad, render_rt, scene, Part};
use shading::cutout::{Channel, Cutout};
use shading::effects::{EffectsOverride, ShadowMode};
use shading::pipeline::Method;
use shading::render::Frame;
use shading::texture::{Filter, Texture, TextureMap, Wrap};
use shading::{CameraSpec, Material, Scene};

/// Half the side of the ground the camera's view needs.
const WIDE: f32 = 30.0;
/// The leaf's side in texels of its checker mask.
const N: u32 = 4;
const LIGHT: Vec3 = Vec3::new(0.3, 5.0, 0.2);
const LEAF_KD: Vec3 = Vec3::new(0.2, 0.8, 0.2);
const GROUND_KD: Vec3 = Vec3::splat(0.7);

/// Whether the mask keeps texel (x, y): a checker with (0, 0) kept.
fn checker_keeps(x: i64, y: i64) -> bool {
    (x + y).rem_euclid(2) == 0
}

/// An N x N alpha checker read by nearest texel.
fn checker_cutout() -> Cutout {
    let texels = (0..N * N)
        .map(|i| {
            let a = if checker_keeps(i64::from(i % N), i64::from(i / N)) {
                255
            } else {
                0
            };
            [255, 255, 255, a]
        })
        .collect();
    let texture = Texture::from_rgba8("checker", N, N, texels).expect("texture");
    Cutout {
        map: Some(TextureMap {
            magnify: Filter::Nearest,
            wrap: [Wrap::ClampToEdge; 2],
            ..TextureMap::new(Arc::new(texture))
        }),
        channel: Channel::Alpha,
        factor: 1.0,
        cutoff: 0.5,
    }
}

/// A square cut by the checker: texel (x, y) spans `origin + eu * [x, x
/// + 1] / N + ev * [y, y + 1] / N`.
#[derive(Clone, Copy)]
struct Sheet {
    origin: Vec3,
    eu: Vec3,
    ev: Vec3,
}

/// The leaf, in the plane y = 1 facing up: u along x, v along z.
const LEAF: Sheet = Sheet {
    origin: Vec3::new(-1.0, 1.0, -1.0),
    eu: Vec3::new(2.0, 0.0, 0.0),
    ev: Vec3::new(0.0, 0.0, 2.0),
};

/// A fence standing on the ground in the plane x = 0: u along z, v up.
const FENCE: Sheet = Sheet {
    origin: Vec3::new(0.0, 0.0, -1.0),
    eu: Vec3::new(0.0, 0.0, 2.0),
    ev: Vec3::new(0.0, 1.0, 0.0),
};

impl Sheet {
    fn at(&self, u: f32, v: f32) -> Vec3 {
        self.origin + self.eu * u + self.ev * v
    }

    /// The whole square, its mask coordinates at the corners.
    fn cut(&self, name: &'static str, kd: Vec3) -> (Part, Vec<[Vec2; 3]>) {
        let c = [(0.0, 0.0), (0.0, 1.0), (1.0, 1.0), (1.0, 0.0)];
        let [a, b, cc, d] = c.map(|(u, v)| self.at(u, v));
        let [ta, tb, tc, td] = c.map(|(u, v)| Vec2::new(u, v));
        let part = Part {
            material: Material {
                name: name.into(),
                kd,
                cutout: Some(checker_cutout()),
                ..Material::default()
            },
            // `quad` makes (a, b, c) and (a, c, d).
            ..Part::new(name, quad(a, b, cc, d))
        };
        (part, vec![[ta, tb, tc], [ta, tc, td]])
    }

    /// Only its kept texels, each a quad of its own, in one plain material.
    fn modelled(&self, name: &'static str, kd: Vec3) -> Part {
        let mut tris = Vec::new();
        let t = 1.0 / N as f32;
        for y in 0..N {
            for x in 0..N {
                if checker_keeps(i64::from(x), i64::from(y)) {
                    let (u, v) = (x as f32 * t, y as f32 * t);
                    let c = |du: f32, dv: f32| self.at(u + du * t, v + dv * t);
                    tris.extend(quad(c(0.0, 0.0), c(0.0, 1.0), c(1.0, 1.0), c(1.0, 0.0)));
                }
            }
        }
        Part {
            material: Material {
                name: name.into(),
                kd,
                ..Material::default()
            },
            ..Part::new(name, tris)
        }
    }

    /// Whether point `q` of its plane is on the surface: inside the
    /// square and on a kept texel. `None` within `margin` texels of a
    /// texel's or the square's edge, where rounding decides.
    fn keeps(&self, q: Vec3, margin: f32) -> Option<bool> {
        let d = q - self.origin;
        let u = d.dot(self.eu) / self.eu.length_squared() * N as f32;
        let v = d.dot(self.ev) / self.ev.length_squared() * N as f32;
        let near = |t: f32| (t - t.round()).abs() < margin;
        if near(u) || near(v) {
            return None;
        }
        let inside = (0.0..N as f32).contains(&u) && (0.0..N as f32).contains(&v);
        Some(inside && checker_keeps(u.floor() as i64, v.floor() as i64))
    }

    /// Where `ray` meets its plane, if in front of the origin.
    fn meet(&self, ray: &geometry::Ray) -> Option<Vec3> {
        let n = self.eu.cross(self.ev);
        let t = (self.origin - ray.origin).dot(n) / ray.dir.dot(n);
        (t > 0.0).then(|| ray.origin + ray.dir * t)
    }
}

fn camera_spec() -> CameraSpec {
    CameraSpec {
        eye: Vec3::new(0.4, 5.0, -3.5),
        target: Vec3::new(0.0, 0.0, 0.3),
        up: Vec3::Y,
        vfov_deg: 50.0,
    }
}

const SIZE: (u32, u32) = (64, 56);

fn camera() -> Camera {
    let c = camera_spec();
    Camera::look_at(c.eye, c.target, c.up, c.vfov_deg, SIZE.0, SIZE.1).expect("camera")
}

/// A ground quad of half side `half` at y = 0.
fn ground(half: f32) -> Part {
    Part {
        material: Material {
            name: "ground".into(),
            kd: GROUND_KD,
            ..Material::default()
        },
        ..Part::new(
            "ground",
            quad(
                Vec3::new(-half, 0.0, -half),
                Vec3::new(-half, 0.0, half),
                Vec3::new(half, 0.0, half),
                Vec3::new(half, 0.0, -half),
            ),
        )
    }
}

/// The ground (half side `half`) and `sheet` cut by the checker (or with
/// its holes modelled as missing triangles), lit from above.
fn sheet_scene(half: f32, sheet: Sheet, light: Vec3, modelled: bool) -> Scene {
    let (part, uv) = if modelled {
        (sheet.modelled("sheet", LEAF_KD), None)
    } else {
        let (part, uv) = sheet.cut("sheet", LEAF_KD);
        (part, Some(uv))
    };
    let mut s = scene(
        vec![ground(half), part],
        &[(light, Vec3::splat(40.0))],
        camera_spec(),
        SIZE,
    );
    s.uvs = uv.map(|uv| [vec![[Vec2::ZERO; 3]; 2], uv].concat());
    s
}

fn leaf_scene(half: f32) -> Scene {
    sheet_scene(half, LEAF, LIGHT, false)
}

/// Formula (1) at `p` on an upward face of diffuse reflectance `kd`, lit
/// or not.
fn formula(s: &Scene, p: Vec3, kd: Vec3, lit: bool) -> Vec3 {
    let l = &s.lights[0];
    let to_l = l.position - p;
    let d2 = to_l.length_squared();
    let direct = l.intensity / d2 * kd * (to_l.y / d2.sqrt()).max(0.0);
    s.ambient * kd + if lit { direct } else { Vec3::ZERO }
}

/// What pixel (x, y) should show, by this test's own ray casting: the
/// leaf where the camera ray meets a kept texel, else the ground, in the
/// leaf's shadow where the segment to the light meets one. `None` at
/// texel edges, in the camera or the shadow ray.
fn reference(s: &Scene, camera: &Camera, x: u32, y: u32) -> Option<(Vec3, bool)> {
    let ray = camera.ray(x as f32 + 0.5, y as f32 + 0.5);
    let at = |height: f32| ray.origin + ray.dir * ((height - ray.origin.y) / ray.dir.y);
    let leaf = at(1.0);
    if LEAF.keeps(leaf, 0.03)? {
        return Some((formula(s, leaf, LEAF_KD, true), true));
    }
    let g = at(0.0);
    assert!(
        g.x.abs() < WIDE && g.z.abs() < WIDE,
        "the ground fills the view"
    );
    let through = g + (LIGHT - g) * (1.0 / LIGHT.y);
    let shadowed = LEAF.keeps(through, 0.03)?;
    Some((formula(s, g, GROUND_KD, !shadowed), false))
}

/// Every pixel away from a texel edge equals the reference, and every
/// case (kept and cut texels seen, lit and shadowed ground) occurs.
fn assert_matches_reference(s: &Scene, frame: &Frame, what: &str) {
    let camera = camera();
    let (mut leaf, mut lit, mut shadowed, mut skipped) = (0, 0, 0, 0);
    for y in 0..SIZE.1 {
        for x in 0..SIZE.0 {
            let Some((want, on_leaf)) = reference(s, &camera, x, y) else {
                skipped += 1;
                continue;
            };
            let got = frame.pixels[(y * SIZE.0 + x) as usize];
            assert!(
                (got - want).abs().max_element() <= 1e-4 * want.max_element().max(1.0),
                "{what}: pixel ({x}, {y}) is {got}, the reference {want}"
            );
            match (on_leaf, want.x > 0.1) {
                (true, _) => leaf += 1,
                (false, true) => lit += 1,
                (false, false) => shadowed += 1,
            }
        }
    }
    assert!(
        leaf > 100 && lit > 100 && shadowed > 100 && skipped < 1500,
        "{what}: {leaf} leaf, {lit} lit and {shadowed} shadowed ground pixels, {skipped} skipped"
    );
}

/// RT's image of the cut leaf: the ground shows through its holes, and its
/// hard shadow is its mask, pixel for pixel (brute force, and every
/// accelerator behind the full pipeline with its camera and light bins).
#[test]
fn the_view_and_hard_shadow_of_a_cut_out_leaf_are_its_mask() {
    let s = leaf_scene(WIDE);
    let (frame, plan) = render_rt(&s, camera(), 1, Vec3::ZERO, &EffectsOverride::default());
    assert!(plan.cutouts);
    assert_eq!((plan.cutout_triangles, plan.cutout_materials), (2, 1));
    assert_matches_reference(&s, &frame, "brute force");
    for accel in AccelKind::ALL {
        let (frame, _) = render_with(leaf_scene(WIDE), Method::Rt, |job| job.accel = accel);
        assert_matches_reference(&s, &frame, &format!("pipeline, {accel}"));
    }
}

/// With `--effects cutouts=off` the leaf is solid again: the ground under
/// it is in shadow wherever the whole quad covers the light.
#[test]
fn cutouts_off_renders_the_leaf_solid() {
    let s = leaf_scene(WIDE);
    let off = EffectsOverride {
        cutouts: Some(false),
        ..EffectsOverride::default()
    };
    let (frame, plan) = render_rt(&s, camera(), 1, Vec3::ZERO, &off);
    assert!(!plan.cutouts);
    assert_eq!(plan.cutout_triangles, 2, "the plan still counts them");
    let camera = camera();
    let mut solid = 0;
    for y in 0..SIZE.1 {
        for x in 0..SIZE.0 {
            let ray = camera.ray(x as f32 + 0.5, y as f32 + 0.5);
            let leaf = ray.origin + ray.dir * ((1.0 - ray.origin.y) / ray.dir.y);
            if leaf.x.abs() < 0.95 && leaf.z.abs() < 0.95 {
                let got = frame.pixels[(y * SIZE.0 + x) as usize];
                let want = formula(&s, leaf, LEAF_KD, true);
                assert!((got - want).abs().max_element() < 1e-4, "({x}, {y})");
                solid += 1;
            }
        }
    }
    assert!(solid > 200, "{solid}");
}

/// The per-pixel visibility LMM gives the ground next to a cut sheet is
/// the one it gives next to the same sheet with the holes modelled as
/// missing triangles: the light points see the light through the holes
/// exactly as through empty space, and so do the short rays `ct` casts
/// next to the sheet (open geometry), from the ground at the fence's foot
/// to light points behind it. Both scenes have the same bounds, so the
/// same lattice. And `ct` equals `ot` there.
#[test]
fn lmm_sees_through_holes_as_through_missing_triangles() {
    // A step of 0.05, a fifth of a fence texel (r = 0.1).
    let run = |s: Scene, vis| render_with(s, lmm(120, 2.0, vis), |_| {});
    let camera = camera();
    // The fence's light low at its side, so that it casts its mask.
    let side = Vec3::new(2.5, 1.5, 0.3);
    for (name, sheet, light) in [("leaf", LEAF, LIGHT), ("fence", FENCE, side)] {
        let make = |modelled| sheet_scene(3.0, sheet, light, modelled);
        let (cut, counters) = run(make(false), LocalVisibility::Ct);
        let (modelled, _) = run(make(true), LocalVisibility::Ct);
        let (cut_ot, _) = run(make(false), LocalVisibility::Ot);
        assert!(counters.visibility.short_rays > 1000, "{name}");
        let (mut compared, mut soft) = (0, 0);
        for y in 0..SIZE.1 {
            for x in 0..SIZE.0 {
                let k = (y * SIZE.0 + x) as usize;
                let ray = camera.ray(x as f32 + 0.5, y as f32 + 0.5);
                // Ground pixels only: where the camera ray meets the sheet
                // outside it or through a hole, well away from an edge.
                let ground = ray.origin.y / -ray.dir.y;
                let seen = sheet
                    .meet(&ray)
                    .filter(|q| (*q - ray.origin).length() < ground * ray.dir.length());
                if seen.is_some_and(|q| sheet.keeps(q, 0.1) != Some(false)) {
                    continue;
                }
                let (a, b, c) = (
                    cut.visibility[k],
                    modelled.visibility[k],
                    cut_ot.visibility[k],
                );
                assert!(
                    (a - b).abs() < 1e-6,
                    "{name} ({x}, {y}): cut {a}, modelled {b}"
                );
                assert!(
                    (a - c).abs() <= 1.0 / 255.0,
                    "{name} ({x}, {y}): ct {a}, ot {c}"
                );
                compared += 1;
                soft += usize::from(a > 0.05 && a < 0.95);
            }
        }
        assert!(
            compared > 1500 && soft > 40,
            "{name}: {compared} compared, {soft} soft"
        );
    }
}

/// A closed box cut by a mask is open: for `ct` (it falls back to exact
/// short rays near it) and for the occluder proof. With the cut-outs off
/// it is closed again, and a scene of closed solids takes no fallback.
#[test]
fn a_cut_out_solid_is_open_and_closed_again_with_cutouts_off() {
    let make = || {
        let mut cage = Part::new(
            "cage",
            box_mesh(Vec3::new(-1.0, 0.5, -1.0), Vec3::new(1.0, 1.5, 1.0)),
        );
        cage.material.cutout = Some(checker_cutout());
        let slab = Part::new(
            "slab",
            box_mesh(Vec3::new(-4.0, -0.3, -4.0), Vec3::new(4.0, 0.0, 4.0)),
        );
        let mut s = scene(
            vec![slab, cage],
            &[(LIGHT, Vec3::splat(40.0))],
            camera_spec(),
            SIZE,
        );
        // Each face's two triangles over the whole mask.
        let uv = [
            [Vec2::ZERO, Vec2::X, Vec2::ONE],
            [Vec2::ZERO, Vec2::ONE, Vec2::Y],
        ];
        s.uvs = Some((0..s.triangles.len()).map(|t| uv[t % 2]).collect());
        s.lights[0].shadow = ShadowMode::Soft;
        s
    };
    let s = make();
    assert!(s.objects.iter().all(|o| o.closed.is_closed()), "watertight");
    let method = lmm(40, 2.0, LocalVisibility::Ct);
    let (_, on) = render_with(make(), method, |_| {});
    let (_, off) = render_with(make(), method, |job| job.effects.cutouts = Some(false));
    assert!(on.visibility.open_fallbacks > 0, "{:?}", on.visibility);
    assert_eq!(off.visibility.open_fallbacks, 0, "{:?}", off.visibility);
    let plan = |cutouts| {
        shading::effects::plan_effects(
            &s,
            camera_spec().eye,
            &[],
            true,
            shading::effects::SoftReach::Within(0.1),
            &EffectsOverride {
                cutouts,
                ..EffectsOverride::default()
            },
        )
    };
    let (cut, solid) = (plan(None), plan(Some(false)));
    assert_eq!(cut.closed, vec![true, false]);
    assert_eq!(cut.open_objects, vec!["cage".to_string()]);
    assert_eq!(solid.closed, vec![true, true]);
    assert!(cut.describe(&s, Some("lmm")).iter().any(
        |l| l == "cut-outs: 12 triangles of 1 masked materials, 16 bytes of masks (every ray passes their holes)"
    ));
}

/// A scene file looking at the square [-1, 1]^2 of the plane z = 0 from
/// +z, lit from the eye, over a black background; the mesh is `mesh`.
fn file_scene(mesh: &str) -> String {
    format!(
        "[render]\nwidth = 40\nheight = 40\nbackground = [0.0, 0.0, 0.0]\n\
         [camera]\neye = [0.0, 0.0, 4.0]\ntarget = [0.0, 0.0, 0.0]\nvfov = 40.0\n\
         [[light]]\nposition = [0.0, 0.0, 4.0]\nintensity = [20.0, 20.0, 20.0]\n\
         [[mesh]]\nfile = \"{mesh}\"\n"
    )
}

/// An 8x8 image whose 4x4 quadrants have the texels `quadrants` (top
/// left, top right, bottom left, bottom right): bilinear reads blur a
/// quadrant only within half a texel of its edge.
fn quadrant_texels<T: Copy>(quadrants: [T; 4]) -> Vec<T> {
    (0..64)
        .map(|i| quadrants[usize::from(i % 8 >= 4) + 2 * usize::from(i / 8 >= 4)])
        .collect()
}

fn png(quadrants: [[u8; 4]; 4]) -> Vec<u8> {
    let texels = quadrant_texels(quadrants).concat();
    let img = image::RgbaImage::from_raw(8, 8, texels).expect("8x8");
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png)
        .expect("png");
    out.into_inner()
}

fn grey_png(quadrants: [u8; 4]) -> Vec<u8> {
    let img = image::GrayImage::from_raw(8, 8, quadrant_texels(quadrants)).expect("8x8");
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png)
        .expect("png");
    out.into_inner()
}

/// MTL's `map_d` through the loader, the renderer and the image: a grey
/// mask reads its brightness, an RGBA one its alpha, and `-imfchan` names
/// a channel. The OBJ's coordinates have v up, so the image's top row is
/// the square's top: a mask that keeps its top-left texel shows the
/// top-left quadrant only.
#[test]
fn mtl_map_d_cuts_by_brightness_alpha_or_the_channel_named() {
    let tmp = lightmesh_tests::TempDir::new("map-d");
    tmp.write(
        "sq.obj",
        "mtllib sq.mtl\nv -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\n\
         vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nusemtl m\nf 1/1 2/2 3/3 4/4\n",
    );
    tmp.write("grey.png", grey_png([255, 0, 0, 0]));
    let w = [255, 255, 255];
    let a = |alpha: u8| [w[0], w[1], w[2], alpha];
    tmp.write("alpha.png", png([a(255), a(0), a(0), a(0)]));
    // Green keeps the top right; red, which -imfchan does not name, the
    // bottom left.
    tmp.write(
        "rgb.png",
        png([
            [0, 0, 0, 255],
            [0, 255, 0, 255],
            [255, 0, 0, 255],
            [0, 0, 0, 255],
        ]),
    );
    let top_left = [[true, false], [false, false]];
    for (statement, kept, channel) in [
        ("map_d grey.png", top_left, Channel::Luminance),
        ("map_d alpha.png", top_left, Channel::Alpha),
        (
            "map_d -imfchan g rgb.png",
            [[false, true], [false, false]],
            Channel::Green,
        ),
    ] {
        tmp.write("sq.mtl", format!("newmtl m\nKd 0.8 0.8 0.8\n{statement}\n"));
        let path = tmp.write("s.toml", file_scene("sq.obj"));
        let s = shading::load_scene(&path).expect("loads");
        let cut = s.materials[s.material_of[0] as usize]
            .cutout
            .as_ref()
            .expect("cut");
        assert_eq!((cut.channel, cut.cutoff), (channel, 0.5), "{statement}");
        let (frame, camera) = lightmesh_tests::robust::render_file(&path);
        lightmesh_tests::robust::assert_cut_quadrants(
            &frame,
            &camera,
            (-1.0, 1.0),
            kept,
            statement,
        );
    }
}

/// Where a mask cannot be read, or the mesh has no texture coordinates to
/// read it at, the surface stays solid, and the loss of a mask is said for
/// each material that loses it: a sprite whose corner texel is
/// transparent must not remove a whole object that has no coordinates.
#[test]
fn without_coordinates_or_a_readable_mask_the_surface_stays_solid() {
    let tmp = lightmesh_tests::TempDir::new("map-d-solid");
    tmp.write(
        "sq.obj",
        "mtllib sq.mtl\nv -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nusemtl m\nf 1 2 3 4\n",
    );
    let a = |alpha: u8| [255, 255, 255, alpha];
    tmp.write("sprite.png", png([a(0), a(255), a(255), a(255)]));
    tmp.write(
        "sq.mtl",
        "newmtl m\nKd 0.8 0.8 0.8\nmap_Kd sprite.png\nmap_d sprite.png\n",
    );
    let path = tmp.write("s.toml", file_scene("sq.obj"));
    let s = shading::load_scene(&path).expect("loads");
    assert!(s.uvs.is_none());
    let (frame, camera) = lightmesh_tests::robust::render_file(&path);
    let all = [[true, true], [true, true]];
    lightmesh_tests::robust::assert_cut_quadrants(&frame, &camera, (-1.0, 1.0), all, "no vt");
    // A mask file that is not there: one warning for the file's colour
    // map, one for the cut-out it loses.
    tmp.write("sq.mtl", "newmtl m\nmap_Kd gone.png\nmap_d gone.png\n");
    let s = shading::load_scene(&path).expect("loads");
    let w = s.warnings.join("\n");
    assert!(w.contains("keeps its plain Kd"), "{w}");
    assert!(
        w.contains("gone.png: cannot be read (see above): material `m` (line 3 of"),
        "{w}"
    );
    assert!(w.contains("stays solid (its map_d cut-out is lost)"), "{w}");
    assert!(s.materials.iter().all(|m| m.cutout.is_none()));
}
