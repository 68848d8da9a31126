//! The reference methods through the renderer: `mc-area` with a zero radius
//! is RT exactly, and LMM approaches `lmm-limit` as its mesh gets denser at
//! a fixed radius.

use lightmesh_core::{LmmParams, LocalVisibility};
use lightmesh_tests::box_over_ground;
use shading::pipeline::{
    make_visibility, prepare_scene, render_prepared, Method, NoProgress, RenderJob,
};
use shading::render::Frame;

fn render(method: Method) -> Frame {
    let mut job = RenderJob::new("references-test");
    job.method = method;
    let prepared = prepare_scene(box_over_ground((48, 36)), &job).expect("prepare");
    let vis = make_visibility(method, &prepared).expect("visibility");
    render_prepared(&prepared, &vis, &NoProgress).0
}

#[test]
fn mc_area_with_zero_radius_is_rt_bit_for_bit() {
    let rt = render(Method::Rt);
    let mc = render(Method::McArea {
        radius: 0.0,
        samples: 16,
    });
    assert_eq!(rt.pixels, mc.pixels);
    let soft = render(Method::McArea {
        radius: 0.5,
        samples: 16,
    });
    let differ = rt
        .visibility
        .iter()
        .zip(&soft.visibility)
        .filter(|(a, b)| (*a - *b).abs() > 0.05)
        .count();
    assert!(
        differ > 10,
        "a sphere light must soften the shadow ({differ} pixels)"
    );
}

/// At a fixed radius r = kI * h, a denser mesh (larger CC, larger kI in
/// proportion) brings LMM's visibility closer to its continuous limit.
#[test]
fn lmm_converges_to_its_limit_at_fixed_radius() {
    let limit = render(Method::LmmLimit {
        cc: 40,
        ki: 2.0,
        samples: 1024,
    });
    let err = |cc: u32, ki: f32| {
        let f = render(Method::Lmm(LmmParams {
            cc,
            ki,
            local_vis: LocalVisibility::Ct,
            templates: false,
            ..LmmParams::default()
        }));
        let n = f.visibility.len() as f32;
        (f.visibility
            .iter()
            .zip(&limit.visibility)
            .map(|(a, b)| (a - b) * (a - b))
            .sum::<f32>()
            / n)
            .sqrt()
    };
    let coarse = err(40, 2.0);
    let fine = err(160, 8.0);
    assert!(fine < 0.7 * coarse, "coarse {coarse}, fine {fine}");
    assert!(fine < 0.03, "fine {fine}");
}
