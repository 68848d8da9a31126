//! LMM through the whole renderer: `ct` against the exact `ot`, thread
//! determinism, and open geometry under `ct`.

use geometry::Vec3;
use lightmesh_core::LocalVisibility;
use lightmesh_tests::robust::lmm;
use lightmesh_tests::{bow_tie_tube, box_mesh, quad, scene, Part};
use shading::output::linear_to_srgb8;
use shading::pipeline::{
    make_visibility, prepare_scene, render_prepared, Method, NoProgress, RenderJob,
};
use shading::render::{Frame, RenderCounters};
use shading::{CameraSpec, Scene};

fn render(scene: Scene, method: Method) -> (Frame, RenderCounters) {
    let mut job = RenderJob::new("lmm-test-scene");
    job.method = method;
    let prepared = prepare_scene(scene, &job).expect("prepare");
    let vis = make_visibility(method, &prepared).expect("visibility");
    render_prepared(&prepared, &vis, &NoProgress)
}

fn camera() -> CameraSpec {
    CameraSpec {
        eye: Vec3::new(0.0, 7.0, 9.0),
        target: Vec3::new(0.0, 0.5, 0.0),
        up: Vec3::Y,
        vfov_deg: 50.0,
    }
}

/// Closed convex boxes floating apart, far more than 2r from each other and
/// from the ground, over a ground slab: no segment shorter than r from a
/// surface point to a light point outside every object crosses a surface.
fn convex_apart() -> Scene {
    let b = |x: f32, z: f32| {
        box_mesh(
            Vec3::new(x - 0.6, 1.5, z - 0.6),
            Vec3::new(x + 0.6, 2.4, z + 0.6),
        )
    };
    scene(
        vec![
            Part::new(
                "ground",
                box_mesh(Vec3::new(-6.0, -0.3, -6.0), Vec3::new(6.0, 0.0, 6.0)),
            ),
            Part::new("a", b(-2.5, 0.0)),
            Part::new("b", b(2.5, -1.0)),
            Part::new("c", b(0.0, 2.5)),
        ],
        &[
            (Vec3::new(1.0, 6.0, 1.0), Vec3::splat(30.0)),
            (Vec3::new(-3.0, 5.0, -2.0), Vec3::splat(20.0)),
        ],
        camera(),
        (64, 48),
    )
}

#[test]
fn ct_equals_ot_pixel_for_pixel_on_convex_objects_apart() {
    // h = 12 / 60 = 0.2, r = 2h = 0.4: the boxes are 0.9 apart vertically
    // from the ground's top and several units from each other.
    let (ct, ct_counts) = render(convex_apart(), lmm(60, 2.0, LocalVisibility::Ct));
    let (ot, ot_counts) = render(convex_apart(), lmm(60, 2.0, LocalVisibility::Ot));
    assert!(ct_counts.visibility.parity_segments > 0);
    assert_eq!(
        ct_counts.visibility.short_rays, 0,
        "closed solids only: no ot fallback"
    );
    assert_eq!(ct_counts.visibility.open_fallbacks, 0);
    assert!(ot_counts.visibility.short_rays > 0);
    let mut soft = 0;
    for (k, (a, b)) in ct.pixels.iter().zip(&ot.pixels).enumerate() {
        for c in 0..3 {
            let (x, y) = (linear_to_srgb8(a[c]), linear_to_srgb8(b[c]));
            assert!(x.abs_diff(y) <= 1, "pixel {k} channel {c}: ct {x}, ot {y}");
        }
        // The AOV is the mean over the two lights: a hard-shadow pixel is a
        // multiple of 1/2, a penumbra pixel is not.
        let v = 2.0 * ct.visibility[k];
        if v.fract() != 0.0 {
            soft += 1;
        }
    }
    assert!(
        soft > 10,
        "the scene must have penumbra pixels for the test to mean anything"
    );
}

#[test]
fn lmm_image_is_bit_identical_for_one_and_two_threads() {
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("pool");
        pool.install(|| {
            let mut s = convex_apart();
            // Walls close to the boxes: ct's classification races between
            // threads that reach the same light points from different P.
            s = with_wall(s);
            render(s, lmm(60, 2.0, LocalVisibility::Ct))
        })
    };
    let (one, c1) = run(1);
    let (two, c2) = run(2);
    assert_eq!(one.pixels.len(), two.pixels.len());
    for (k, (a, b)) in one.pixels.iter().zip(&two.pixels).enumerate() {
        assert_eq!(
            a.to_array().map(f32::to_bits),
            b.to_array().map(f32::to_bits),
            "pixel {k}"
        );
    }
    assert_eq!(one.visibility, two.visibility);
    assert_eq!(c1.visibility.sets, c2.visibility.sets);
}

fn with_wall(mut s: Scene) -> Scene {
    let wall = quad(
        Vec3::new(-1.0, 0.0, -3.0),
        Vec3::new(-1.0, 0.0, 3.0),
        Vec3::new(-1.0, 3.0, 3.0),
        Vec3::new(-1.0, 3.0, -3.0),
    );
    let mut tris = s.triangles.as_slice().to_vec();
    let start = tris.len() as u32;
    tris.extend(wall.iter().copied());
    s.triangles = geometry::Triangles::new(tris);
    s.material_of.extend([0, 0]);
    s.object_of.extend([s.objects.len() as u32; 2]);
    s.objects.push(shading::Object {
        name: "wall".into(),
        triangles: start..start + 2,
        closed: geometry::check_closed(&wall),
    });
    s
}

/// A single-sided vertical quad (open geometry) between a light and the
/// ground: under `ct` no light leaks through to the ground behind it, which
/// `none` does; the open-geometry fallback is taken.
#[test]
fn open_wall_does_not_leak_under_ct() {
    let make = || {
        scene(
            vec![
                Part::new(
                    "ground",
                    box_mesh(Vec3::new(-6.0, -0.3, -6.0), Vec3::new(6.0, 0.0, 6.0)),
                ),
                Part::new(
                    "wall",
                    quad(
                        Vec3::new(0.0, 0.0, -6.0),
                        Vec3::new(0.0, 0.0, 6.0),
                        Vec3::new(0.0, 4.0, 6.0),
                        Vec3::new(0.0, 4.0, -6.0),
                    ),
                ),
            ],
            &[(Vec3::new(3.0, 3.0, 0.0), Vec3::splat(20.0))],
            CameraSpec {
                eye: Vec3::new(-8.0, 8.0, 0.5),
                target: Vec3::new(-1.0, 0.0, 0.0),
                up: Vec3::Y,
                vfov_deg: 40.0,
            },
            (48, 48),
        )
    };
    let (ct, counts) = render(make(), lmm(40, 2.0, LocalVisibility::Ct));
    let (ot, _) = render(make(), lmm(40, 2.0, LocalVisibility::Ot));
    let (none, _) = render(make(), lmm(40, 2.0, LocalVisibility::None));
    let (rt, _) = render(make(), Method::Rt);
    assert!(counts.visibility.open_fallbacks > 0, "{counts:?}");
    // Pixels that RT sees in full shadow behind the wall.
    let shadowed: Vec<usize> = (0..rt.visibility.len())
        .filter(|&k| rt.visibility[k] == 0.0)
        .collect();
    assert!(shadowed.len() > 100);
    let leak = |f: &Frame| shadowed.iter().filter(|&&k| f.visibility[k] > 0.0).count();
    assert_eq!(
        leak(&ct),
        leak(&ot),
        "ct must filter like the exact ot near the wall"
    );
    assert!(
        leak(&none) > leak(&ct) + 10,
        "none should leak: {} vs {}",
        leak(&none),
        leak(&ct)
    );
    for &k in &shadowed {
        assert!(
            (ct.visibility[k] - ot.visibility[k]).abs() < 1e-6,
            "pixel {k}"
        );
    }
}

/// A cross of two beams standing on the ground, with `ground` and a
/// light that reaches the cross's four inner corners: as one object of two
/// overlapping shells (a model built from parts), or as the same solid cut
/// into a beam and two half beams that only touch it.
fn cross(overlapping: bool) -> Scene {
    let beam_x = box_mesh(Vec3::new(-1.5, 0.0, -0.3), Vec3::new(1.5, 0.8, 0.3));
    let mut parts = vec![Part::new(
        "ground",
        box_mesh(Vec3::new(-3.0, -0.3, -3.0), Vec3::new(3.0, 0.0, 3.0)),
    )];
    if overlapping {
        let beam_z = box_mesh(Vec3::new(-0.3, 0.0, -1.5), Vec3::new(0.3, 0.8, 1.5));
        parts.push(Part::new("cross", [beam_x, beam_z].concat()));
    } else {
        parts.push(Part::new("beam x", beam_x));
        for (z0, z1, name) in [(-1.5, -0.3, "half z-"), (0.3, 1.5, "half z+")] {
            let half = box_mesh(Vec3::new(-0.3, 0.0, z0), Vec3::new(0.3, 0.8, z1));
            parts.push(Part::new(name, half));
        }
    }
    scene(
        parts,
        &[(Vec3::new(0.4, 6.0, 0.7), Vec3::splat(30.0))],
        CameraSpec {
            eye: Vec3::new(0.5, 5.0, 3.5),
            target: Vec3::ZERO,
            up: Vec3::Y,
            vfov_deg: 45.0,
        },
        (64, 64),
    )
}

/// The ground and the bow-tie tube, as one object (one shell passing
/// through itself) or as its four prisms, each an object of its own.
fn bow_tie(one_shell: bool) -> Scene {
    let (tube, prisms) = bow_tie_tube();
    let mut parts = vec![Part::new(
        "ground",
        box_mesh(Vec3::new(-2.0, -0.3, -2.0), Vec3::new(2.0, 0.0, 2.0)),
    )];
    if one_shell {
        parts.push(Part::new("tube", tube));
    } else {
        let names = ["prism 0", "prism 1", "prism 2", "prism 3"];
        parts.extend(names.iter().zip(prisms).map(|(&n, p)| Part::new(n, p)));
    }
    scene(
        parts,
        &[(Vec3::new(0.4, 6.0, 0.7), Vec3::splat(30.0))],
        CameraSpec {
            eye: Vec3::new(0.5, 4.0, 3.0),
            target: Vec3::ZERO,
            up: Vec3::Y,
            vfov_deg: 50.0,
        },
        (64, 64),
    )
}

/// A surface that passes through itself shades like the same solid made
/// of overlapping pieces under `ct`: the crossings are signed, so the
/// column the tube winds around twice is inside. With parity per shell it
/// was outside, unlit, and the tube's top around the crossing came out
/// darker.
#[test]
fn a_self_crossing_surface_shades_like_its_pieces_under_ct() {
    // h = 4 / 20 = 0.2, r = 0.4: the tube's top (0.85) reaches the
    // lattice layer inside the crossing column (y = 0.5 and 0.7).
    let method = lmm(20, 2.0, LocalVisibility::Ct);
    assert_same_visibility(bow_tie(true), bow_tie(false), method);
}

/// Overlapping solids shade like their union under `ct`: parity is taken
/// per closed shell, so the light points inside both beams are inside.
/// With one parity over all closed triangles they counted as outside,
/// unlit, and the ground at the cross's inner corners came out darker.
#[test]
fn interpenetrating_solids_shade_like_their_union_under_ct() {
    // h = 6 / 30 = 0.2, r = 0.4: the inner corners' ground points reach
    // into the 0.6-wide column where the beams overlap.
    let method = lmm(30, 2.0, LocalVisibility::Ct);
    assert_same_visibility(cross(true), cross(false), method);
}

/// Two scenes of the same solid, made differently, render the same
/// visibility AOV under `method`, all but a few pixels by more than 1e-3
/// (surface-near light points of faces inside the solid), and take no
/// open-geometry fallback.
fn assert_same_visibility(a: Scene, b: Scene, method: Method) {
    let (a, ac) = render(a, method);
    let (b, bc) = render(b, method);
    assert_eq!(
        ac.visibility.open_fallbacks + bc.visibility.open_fallbacks,
        0
    );
    let diff: Vec<f32> = a
        .visibility
        .iter()
        .zip(&b.visibility)
        .map(|(a, b)| (a - b).abs())
        .collect();
    let worst = diff.iter().copied().fold(0.0, f32::max);
    let off = diff.iter().filter(|&&d| d > 1e-3).count();
    eprintln!("worst {worst}, {off} pixels off by more than 1e-3");
    assert!(worst < 0.02 && off <= 4, "worst {worst}, {off} pixels");
}
