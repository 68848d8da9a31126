//! Light-mesh memory and time on a synthetic garden-sized scene: a ground
//! slab with thousands of closed boxes (about 12 triangles each), seen by a
//! pinhole camera; LMM is evaluated at every primary hit on all cores.
//!
//! `cargo run --release -p lightmesh-core --example lmm_memory -- CC KI MODE W H BOXES`
//! (defaults: 1600 2 ct 1024 600 19000). Prints the light-mesh statistics
//! and the process's peak resident memory (Linux `VmHWM`). `LMM_THREADS`
//! sets the thread count; the printed digests of the visibility image and
//! of the stored light-point states must not depend on it.

use std::collections::hash_map::DefaultHasher;
use std::hash::{Hash, Hasher};
use std::time::Instant;

use accel_grid::{build_accelerator, AccelConfig, AccelKind};
use geometry::{Camera, Triangles, Vec3};
use lightmesh_core::{
    Counters, LmmParams, LmmVisibility, LocalVisibility, ObjectSpan, ShadePoint, Visibility,
};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

fn cuboid(min: Vec3, max: Vec3, out: &mut Vec<[Vec3; 3]>) {
    let c = |i: u32| {
        Vec3::new(
            if i & 1 == 0 { min.x } else { max.x },
            if i & 2 == 0 { min.y } else { max.y },
            if i & 4 == 0 { min.z } else { max.z },
        )
    };
    let faces = [
        [0, 2, 6, 4],
        [1, 5, 7, 3],
        [0, 4, 5, 1],
        [2, 3, 7, 6],
        [0, 1, 3, 2],
        [4, 6, 7, 5],
    ];
    for f in faces {
        let [a, b, cc, d] = f.map(c);
        out.push([a, b, cc]);
        out.push([a, cc, d]);
    }
}

fn peak_rss_mib() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok())
        })
        .map_or(f64::NAN, |kib| kib / 1024.0)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let arg = |i: usize, d: &str| args.get(i).cloned().unwrap_or_else(|| d.to_string());
    let cc: u32 = arg(0, "1600").parse()?;
    let ki: f32 = arg(1, "2").parse()?;
    let mode: LocalVisibility = arg(2, "ct").parse()?;
    let (w, h): (u32, u32) = (arg(3, "1024").parse()?, arg(4, "600").parse()?);
    let boxes: usize = arg(5, "19000").parse()?;

    let mut rng = Pcg64::seed_from_u64(1);
    let mut tris = Vec::new();
    cuboid(
        Vec3::new(-80.0, -1.0, -80.0),
        Vec3::new(80.0, 0.0, 80.0),
        &mut tris,
    );
    for _ in 0..boxes {
        let c = Vec3::new(rng.gen_range(-78.0..78.0), 0.0, rng.gen_range(-78.0..78.0));
        let s = Vec3::new(
            rng.gen_range(0.2..1.5),
            rng.gen_range(0.3..12.0),
            rng.gen_range(0.2..1.5),
        );
        let lift = if rng.gen_bool(0.3) {
            rng.gen_range(2.0..25.0)
        } else {
            0.0
        };
        cuboid(
            c + Vec3::new(-s.x, lift, -s.z),
            c + Vec3::new(s.x, lift + s.y, s.z),
            &mut tris,
        );
    }
    let n_tris = tris.len();
    let triangles = Triangles::new(tris);
    let bounds = triangles.bounds();
    let t = Instant::now();
    let accel = build_accelerator(AccelKind::Nested, triangles, &AccelConfig::default())?;
    println!(
        "{n_tris} triangles, nested grid in {:.2} s, peak RSS {:.0} MiB",
        t.elapsed().as_secs_f64(),
        peak_rss_mib()
    );

    let lights = vec![Vec3::new(30.0, 80.0, 10.0), Vec3::new(-60.0, 50.0, -40.0)];
    let params = LmmParams::new(cc, ki, mode)?;
    let template = params.generate_template()?;
    let vis = LmmVisibility::new(
        accel.as_ref(),
        lights,
        bounds,
        params,
        &[ObjectSpan::closed(0..n_tris as u32)],
        template,
    )?;
    println!(
        "lattice {:?}, h = {:.4}, r = {:.4}",
        vis.lattice().dims(),
        vis.lattice().h(),
        vis.lattice().r()
    );
    let camera = Camera::look_at(
        Vec3::new(-90.0, 40.0, -90.0),
        Vec3::new(10.0, 0.0, 10.0),
        Vec3::Y,
        50.0,
        w,
        h,
    )?;
    // As the renderer does: `ct` takes contact-line parity and the lights'
    // classes against the eye.
    let vis = vis.with_viewpoint(camera.eye);

    let threads = match std::env::var("LMM_THREADS") {
        Ok(v) => v.parse()?,
        Err(_) => std::thread::available_parallelism().map_or(2, |n| n.get()),
    };
    let t = Instant::now();
    let mut total = Counters::default();
    let mut image = vec![Vec::new(); h as usize];
    std::thread::scope(|s| {
        let workers: Vec<_> = (0..threads)
            .map(|k| {
                let (vis, accel, camera) = (&vis, accel.as_ref(), &camera);
                s.spawn(move || {
                    let mut c = Counters::default();
                    let mut out = [0.0f32; 2];
                    let mut rows = Vec::new();
                    for y in (k as u32..h).step_by(threads) {
                        let mut row = vec![[f32::NAN; 2]; w as usize];
                        for x in 0..w {
                            let ray = camera.ray(x as f32 + 0.5, y as f32 + 0.5);
                            let Some(hit) = accel.intersect(&ray, 0.0, f32::INFINITY) else {
                                continue;
                            };
                            let mut n = accel.triangles().geometric_normal(hit.prim).normalize();
                            if n.dot(ray.dir) > 0.0 {
                                n = -n;
                            }
                            // From barycentrics, not ray.at(t): the offset origin
                            // assumes an error relative to the vertices, while
                            // origin + t * dir errs relative to the ray length
                            // and can land inside the object.
                            let [a, b, cc] = *accel.triangles().get(hit.prim);
                            let p = (1.0 - hit.u - hit.v) * a + hit.u * b + hit.v * cc;
                            let sp = ShadePoint {
                                p,
                                n,
                                prim: hit.prim,
                            };
                            vis.visibility_all(&sp, &mut out, &mut c);
                            row[x as usize] = out;
                        }
                        rows.push((y, row));
                    }
                    (c, rows)
                })
            })
            .collect();
        for wk in workers {
            if let Ok((c, rows)) = wk.join() {
                total += c;
                for (y, row) in rows {
                    image[y as usize] = row;
                }
            }
        }
    });
    let secs = t.elapsed().as_secs_f64();
    let st = vis.stats();
    println!("{w}x{h} {mode} cc {cc} ki {ki}: {secs:.2} s on {threads} threads");
    println!("{st:?}");
    println!("{total:?}");
    println!(
        "light mesh {:.1} MiB, {:.1} bytes per initialised point; mean set {:.1}; peak RSS {:.0} MiB (before the digests)",
        st.memory_bytes as f64 / (1 << 20) as f64,
        st.memory_bytes as f64 / st.points_initialised.max(1) as f64,
        total.set_size_sum as f64 / total.sets.max(1) as f64,
        peak_rss_mib()
    );
    // Digests of the visibility image (pixel order) and of the stored
    // states: equal for any LMM_THREADS if the results are deterministic.
    let mut hasher = DefaultHasher::new();
    for v in image.iter().flatten().flatten() {
        v.to_bits().hash(&mut hasher);
    }
    let image_digest = hasher.finish();
    let mut hasher = DefaultHasher::new();
    vis.mesh().snapshot().hash(&mut hasher);
    println!(
        "digests: image {image_digest:016x} states {:016x}",
        hasher.finish()
    );
    Ok(())
}
