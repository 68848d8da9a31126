//! Formula (2) alone: the cost of one interpolation set per shaded point,
//! by local-visibility mode and kI, on a warm light mesh (every light point
//! the points need already computed), without primary rays or shading.
//!
//! The scene is a ground slab with a field of closed boxes, lit by two
//! lights; the shaded points lie on the ground and on the boxes' tops and
//! sides, as a camera above would see them. This is where `ct` and `none`
//! differ only by the class test, and where a change to set forming shows
//! without the rest of a render around it. Throughput is shaded points per
//! second.
//!
//! The points come in random order, about two to a mesh cell, which leaves
//! the cell masks (a set counted from what the thread already met in its
//! cell) almost nothing to reuse; the `image-order` cases shade a grid of
//! ground points 2 cm apart in rows, as an image's pixels come (about 100
//! to a cell), with the cell masks on and off.
//!
//! Run: `cargo bench -p lightmesh-core --bench interpolation`

use std::time::Duration;

use accel_grid::{AccelConfig, Accelerator, NestedGrid};
use criterion::{black_box, criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use geometry::{Aabb, Triangles, Vec3};
use lightmesh_core::{
    Counters, LmmParams, LmmVisibility, LocalVisibility, ObjectSpan, ShadePoint, Visibility,
};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

const POINTS: usize = 20_000;
const LIGHTS: [Vec3; 2] = [Vec3::new(-9.0, 9.0, 7.0), Vec3::new(9.5, 8.0, 3.0)];

/// The ground slab (top at y = 0) and the boxes standing on it.
fn scene() -> (Vec<[Vec3; 3]>, Vec<Aabb>) {
    let mut tris = Vec::new();
    let ground = Aabb::new(Vec3::new(-10.0, -0.5, -10.0), Vec3::new(10.0, 0.0, 10.0));
    tris.extend(ground.surface_triangles());
    let mut boxes = Vec::new();
    let mut r = Pcg64::seed_from_u64(7);
    for i in 0..8 {
        for k in 0..8 {
            let at = Vec3::new(-8.5 + 2.2 * i as f32, 0.0, -8.5 + 2.2 * k as f32);
            let size = Vec3::new(
                r.gen_range(0.3..1.2),
                r.gen_range(0.3..2.0),
                r.gen_range(0.3..1.2),
            );
            let b = Aabb::new(at, at + size);
            tris.extend(b.surface_triangles());
            boxes.push(b);
        }
    }
    (tris, boxes)
}

/// Points on the ground between the boxes, and on the boxes' tops and two
/// of their sides, with their outward normals.
fn shade_points(boxes: &[Aabb]) -> Vec<ShadePoint> {
    let mut r = Pcg64::seed_from_u64(11);
    let inside_any = |p: Vec3| boxes.iter().any(|b| b.contains(p));
    let mut out = Vec::with_capacity(POINTS);
    while out.len() < POINTS {
        let (p, n) = match out.len() % 4 {
            0 | 1 => {
                let p = Vec3::new(r.gen_range(-9.5..9.5), 0.0, r.gen_range(-9.5..9.5));
                if inside_any(p) {
                    continue;
                }
                (p, Vec3::Y)
            }
            2 => {
                let b = boxes[r.gen_range(0..boxes.len())];
                let (u, v) = (r.gen::<f32>(), r.gen::<f32>());
                let e = b.extent();
                (b.min + Vec3::new(u * e.x, e.y, v * e.z), Vec3::Y)
            }
            _ => {
                let b = boxes[r.gen_range(0..boxes.len())];
                let (u, v) = (r.gen::<f32>(), r.gen::<f32>());
                let e = b.extent();
                (b.min + Vec3::new(0.0, u * e.y, v * e.z), -Vec3::X)
            }
        };
        out.push(ShadePoint { p, n, prim: 0 });
    }
    out
}

/// Ground points on a grid 2 cm apart, row after row, over a patch of the
/// field with boxes in it (points inside a box left out): the order and
/// density of an image's pixels, about 100 to a mesh cell at CC 100.
fn image_rows(boxes: &[Aabb]) -> Vec<ShadePoint> {
    let side = (POINTS as f64).sqrt() as usize;
    (0..side * side)
        .map(|i| {
            let (x, z) = ((i % side) as f32, (i / side) as f32);
            Vec3::new(-6.0 + 0.02 * x, 0.0, -6.0 + 0.02 * z)
        })
        .filter(|&p| !boxes.iter().any(|b| b.contains(p)))
        .map(|p| ShadePoint {
            p,
            n: Vec3::Y,
            prim: 0,
        })
        .collect()
}

fn interpolation(c: &mut Criterion) {
    let (tris, boxes) = scene();
    let bounds = Aabb::from_points(tris.iter().flatten().copied());
    let n_tris = tris.len();
    let mut accel =
        NestedGrid::new(Triangles::new(tris), &AccelConfig::default()).expect("nested builds");
    accel.set_targets(&LIGHTS);
    let points = shade_points(&boxes);
    let mut group = c.benchmark_group("interpolation");
    group
        .throughput(Throughput::Elements(points.len() as u64))
        .measurement_time(Duration::from_secs(4))
        .sample_size(20);
    let rows = image_rows(&boxes);
    let cases = [2.0f32, 3.0].into_iter().flat_map(|ki| {
        let modes = LocalVisibility::ALL.map(|mode| (ki, mode, false, true));
        let ordered = [true, false].map(|masks| (ki, LocalVisibility::Ct, true, masks));
        modes.into_iter().chain(ordered)
    });
    for (ki, mode, image_order, cell_masks) in cases {
        let params = LmmParams {
            ki,
            local_vis: mode,
            cell_masks,
            ..LmmParams::default()
        };
        let points = if image_order { &rows } else { &points };
        let template = params.generate_template().expect("valid template");
        let vis = LmmVisibility::new(
            &accel,
            LIGHTS.to_vec(),
            bounds,
            params,
            &[ObjectSpan::closed(0..n_tris as u32)],
            template,
        )
        .expect("valid light mesh")
        // A camera above the field, as for the renderer.
        .with_viewpoint(Vec3::new(0.0, 12.0, 14.0));
        let run = |vis: &LmmVisibility<'_>| {
            let mut counters = Counters::default();
            let mut out = [0.0f32; 2];
            let mut sum = 0.0;
            for sp in points {
                vis.visibility_all(sp, &mut out, &mut counters);
                sum += out[0] + out[1];
            }
            sum
        };
        // Warm: every light point the points need is computed once here.
        run(&vis);
        let name = match (image_order, cell_masks) {
            (false, _) => format!("{}-ki{ki}", mode.name()),
            (true, true) => format!("{}-ki{ki}-image-order", mode.name()),
            (true, false) => format!("{}-ki{ki}-image-order-no-masks", mode.name()),
        };
        let id = BenchmarkId::new(name, points.len());
        group.bench_with_input(id, &vis, |bch, vis| bch.iter(|| black_box(run(vis))));
    }
    group.finish();
}

criterion_group!(benches, interpolation);
criterion_main!(benches);
