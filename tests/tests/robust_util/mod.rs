//! Helpers shared by the `robust_*` test binaries: in-process renders and
//! a scene whose hard shadow is known in closed form. Each binary uses a
//! subset.
#![allow(dead_code)]

use geometry::{Camera, Vec3};
use glam::DVec3;
use lightmesh_core::{LmmParams, LocalVisibility};
pub use lightmesh_tests::TempDir;
use lightmesh_tests::{box_mesh, scene, Part};
use shading::pipeline::{
    make_visibility, prepare_scene, render_prepared, Method, NoProgress, RenderJob,
};
use shading::render::{Frame, RenderCounters};
use shading::{CameraSpec, Scene};

/// Renders `scene` in process with every light tested on every object
/// (no occluder proof), after `tweak` has adjusted the job.
pub fn render_with(
    scene: Scene,
    method: Method,
    tweak: impl FnOnce(&mut RenderJob),
) -> (Frame, RenderCounters) {
    let mut job = RenderJob::new("robust-test-scene");
    job.method = method;
    job.effects.no_occluder_proof = true;
    tweak(&mut job);
    let prepared = prepare_scene(scene, &job).expect("prepare");
    let vis = make_visibility(method, &prepared).expect("visibility");
    render_prepared(&prepared, &vis, &NoProgress)
}

pub fn render(scene: Scene, method: Method) -> (Frame, RenderCounters) {
    render_with(scene, method, |_| {})
}

/// LMM without templates (the plain method).
pub fn lmm(cc: u32, ki: f32, local_vis: LocalVisibility) -> Method {
    Method::Lmm(LmmParams {
        cc,
        ki,
        local_vis,
        templates: false,
        ..LmmParams::default()
    })
}

/// LMM with templates at `ns` (generated in memory by the pipeline when
/// the job's template directory has no file).
pub fn lmm_t(cc: u32, ki: f32, local_vis: LocalVisibility, ns: u32) -> Method {
    Method::Lmm(LmmParams {
        cc,
        ki,
        local_vis,
        ns,
        ..LmmParams::default()
    })
}

// ------------------------------------------------------ analytic shadow

/// A ground slab, a floating box above it and one point light high above:
/// the box's shadow on the ground is known in closed form. Every
/// coordinate is `offset + scale * p` of a base layout 40 units wide (so
/// that at an offset of 1e5, where f32 steps are 0.008, the scene is still
/// 5000 steps across); the light's intensity follows `scale^2`, so the
/// image does not depend on the scale.
#[derive(Clone, Copy, Debug)]
pub struct ShadowScene {
    pub scale: f32,
    pub offset: Vec3,
    /// The light in base units.
    pub light: Vec3,
}

pub const GROUND: (Vec3, Vec3) = (Vec3::new(-20.0, -2.0, -20.0), Vec3::new(20.0, 0.0, 20.0));
pub const OCCLUDER: (Vec3, Vec3) = (Vec3::new(-5.0, 6.0, -5.0), Vec3::new(5.0, 8.0, 5.0));

/// What a pixel of a [`ShadowScene`] sees, from an f64 ray cast of our own.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Seen {
    /// The ground's top face, at least the margin away from the shadow
    /// boundary, lit or not.
    Ground { lit: bool },
    /// The occluder's top face, at least the margin from its edges.
    OccluderTop,
    /// Anything else, or too close to an edge to say.
    Other,
}

impl ShadowScene {
    pub fn new(scale: f32, offset: Vec3, light: Vec3) -> Self {
        ShadowScene {
            scale,
            offset,
            light,
        }
    }

    fn place(&self, p: Vec3) -> Vec3 {
        self.offset + self.scale * p
    }

    pub fn scene(&self, size: (u32, u32)) -> Scene {
        let b = |(lo, hi): (Vec3, Vec3)| box_mesh(self.place(lo), self.place(hi));
        let d2 = self.light.length_squared();
        scene(
            vec![
                Part::new("ground", b(GROUND)),
                Part::new("occluder", b(OCCLUDER)),
            ],
            &[(
                self.place(self.light),
                Vec3::splat(1.2 * d2 * self.scale * self.scale),
            )],
            self.camera(),
            size,
        )
    }

    pub fn camera(&self) -> CameraSpec {
        CameraSpec {
            eye: self.place(Vec3::new(2.0, 44.0, 16.0)),
            target: self.place(Vec3::new(4.0, 0.0, 1.0)),
            up: Vec3::Y,
            vfov_deg: 50.0,
        }
    }

    /// What pixel `(x, y)`'s centre ray sees, with `margin` (base units)
    /// kept from the shadow boundary and from face edges.
    pub fn seen(&self, camera: &Camera, x: u32, y: u32, margin: f64) -> Seen {
        let ray = camera.ray(x as f32 + 0.5, y as f32 + 0.5);
        // Back to base units, in f64.
        let s = f64::from(self.scale);
        let o = (ray.origin.as_dvec3() - self.offset.as_dvec3()) / s;
        let d = ray.dir.as_dvec3();
        let (olo, ohi) = (OCCLUDER.0.as_dvec3(), OCCLUDER.1.as_dvec3());
        let t_ground = -o.y / d.y;
        let t_occ = slab(o, d, olo, ohi);
        if let Some((t_in, axis)) = t_occ {
            if t_in < t_ground {
                let p = o + t_in * d;
                let inner = p.x > olo.x + margin
                    && p.x < ohi.x - margin
                    && p.z > olo.z + margin
                    && p.z < ohi.z - margin;
                return if axis == 1 && inner {
                    Seen::OccluderTop
                } else {
                    Seen::Other
                };
            }
        }
        if t_ground.is_nan() || t_ground <= 0.0 {
            return Seen::Other;
        }
        let g = o + t_ground * d;
        let (glo, ghi) = (GROUND.0.as_dvec3(), GROUND.1.as_dvec3());
        if g.x < glo.x + margin
            || g.x > ghi.x - margin
            || g.z < glo.z + margin
            || g.z > ghi.z - margin
        {
            return Seen::Other;
        }
        // The shadow status of the whole disc of radius `margin` (sampled
        // on its rim; the shadow is convex).
        let lit = self.ground_lit(g);
        let uniform = (0..24).all(|k| {
            let a = k as f64 * std::f64::consts::TAU / 24.0;
            let q = g + 1.05 * margin * DVec3::new(a.cos(), 0.0, a.sin());
            self.ground_lit(q) == lit
        });
        if uniform {
            Seen::Ground { lit }
        } else {
            Seen::Other
        }
    }

    /// Whether the segment from ground point `g` to the light misses the
    /// occluder (base units, f64).
    pub fn ground_lit(&self, g: DVec3) -> bool {
        let l = self.light.as_dvec3();
        !slab(g, l - g, OCCLUDER.0.as_dvec3(), OCCLUDER.1.as_dvec3()).is_some_and(|(t, _)| t < 1.0)
    }
}

/// Entry t (>= 0) of the ray into the box and the axis of the face it
/// enters through, if it enters.
fn slab(o: DVec3, d: DVec3, lo: DVec3, hi: DVec3) -> Option<(f64, usize)> {
    let (mut t0, mut t1, mut axis) = (0.0f64, f64::INFINITY, 0);
    for k in 0..3 {
        let inv = 1.0 / d[k];
        let (mut a, mut b) = ((lo[k] - o[k]) * inv, (hi[k] - o[k]) * inv);
        if a > b {
            std::mem::swap(&mut a, &mut b);
        }
        if a > t0 {
            t0 = a;
            axis = k;
        }
        t1 = t1.min(b);
    }
    (t0 <= t1).then_some((t0, axis))
}

/// Checks a frame of a [`ShadowScene`] against the closed form: ground
/// pixels far from the shadow boundary are exactly lit or dark, the
/// occluder's top is lit. Returns (acne, leaks, checked pixels).
pub fn shadow_errors(s: &ShadowScene, frame: &Frame, margin: f64) -> (usize, usize, usize) {
    let cam = s.camera();
    let camera = Camera::look_at(
        cam.eye,
        cam.target,
        cam.up,
        cam.vfov_deg,
        frame.width,
        frame.height,
    )
    .expect("camera");
    let (mut acne, mut leaks, mut checked) = (0, 0, 0);
    for y in 0..frame.height {
        for x in 0..frame.width {
            let v = frame.visibility[(y * frame.width + x) as usize];
            match s.seen(&camera, x, y, margin) {
                Seen::Ground { lit: true } | Seen::OccluderTop => {
                    checked += 1;
                    acne += usize::from(v != 1.0);
                }
                Seen::Ground { lit: false } => {
                    checked += 1;
                    leaks += usize::from(v != 0.0);
                }
                Seen::Other => {}
            }
        }
    }
    (acne, leaks, checked)
}
