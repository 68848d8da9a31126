//! The Whitted-style integrator of formulas (1) and (2): primary rays,
//! local illumination per light scaled by a pluggable visibility factor,
//! mirror reflection to a bounded depth; tiles rendered in parallel.

use std::ops::{Add, Mul};

use accel_grid::{Accelerator, Hit, TileBins, TileGrid};
use geometry::{offset_ray_origin, Camera, Ray, Vec3};
use lightmesh_core::{Counters, ShadePoint, Visibility};
use rayon::prelude::*;

use crate::effects::EffectsPlan;
use crate::{Material, Scene};

/// Side of the square tiles the image is cut into for parallel rendering.
pub const TILE: u32 = 16;

/// Side of the squares the camera rays' triangles are binned by
/// ([`TileBins`]): smaller bins hold fewer triangles per ray, at more
/// references per triangle.
pub const BIN_TILE: u32 = 8;

/// Lights whose visibility fits in a stack buffer per shaded point.
const STACK_LIGHTS: usize = 32;

/// What the integrator needs beyond the scene.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderOptions {
    pub spp: u32,
    /// Mirror-reflection depth (the effects plan sets 0 when nothing reflects).
    pub max_depth: u32,
    pub background: Vec3,
    /// The pixels to render, in full-image coordinates.
    pub region: Region,
    pub primary: PrimaryRays,
    /// Keep every light's visibility per pixel ([`Frame::light_visibility`]):
    /// the penumbra of a scene with several lights is per light, which the
    /// mean over lights cannot tell (one light lit and one shadowed reads
    /// 0.5). Off by default: it costs a float per pixel and light.
    pub light_visibility: bool,
}

/// How camera rays find their first hit. Both give the same hits, bit for
/// bit; `Accelerator` is kept for measuring the other against.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum PrimaryRays {
    /// Through the triangles binned by image tile ([`TileBins`]).
    #[default]
    TileBins,
    /// Through the scene's accelerator, like every other ray.
    Accelerator,
}

/// A half-open rectangle of pixels `[x0, x1) x [y0, y1)` of the full image.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Region {
    pub x0: u32,
    pub y0: u32,
    pub x1: u32,
    pub y1: u32,
}

impl Region {
    pub fn full(width: u32, height: u32) -> Self {
        Region {
            x0: 0,
            y0: 0,
            x1: width,
            y1: height,
        }
    }

    pub fn width(&self) -> u32 {
        self.x1 - self.x0
    }

    pub fn height(&self) -> u32 {
        self.y1 - self.y0
    }

    /// Whether the region is non-empty and inside a `width` x `height` image.
    pub fn fits(&self, width: u32, height: u32) -> bool {
        self.x0 < self.x1 && self.y0 < self.y1 && self.x1 <= width && self.y1 <= height
    }
}

/// A linear-RGB image, row-major, top row first. For a region render it
/// holds only the region's pixels.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    pub width: u32,
    pub height: u32,
    /// Where the pixels sit in the full image, and its size.
    pub region: Region,
    pub full_width: u32,
    pub full_height: u32,
    pub pixels: Vec<Vec3>,
    /// Per pixel, the visibility factor averaged over all lights (a light
    /// behind the surface, or not reaching it, counts as 0) at the first hit
    /// (the average over samples), for the `visibility` AOV.
    pub visibility: Vec<f32>,
    /// The scene's light count, when `light_visibility` is kept.
    pub lights: usize,
    /// With [`RenderOptions::light_visibility`]: per pixel, each light's
    /// visibility at the first hit (0 for a light behind the surface or
    /// not reaching it),
    /// averaged over samples, `lights` values a pixel (pixel `k`, light `i`
    /// at `k * lights + i`); their mean is `visibility`. Else empty.
    pub light_visibility: Vec<f32>,
}

impl Frame {
    /// A whole image (not a region of one) of `pixels`, with `visibility`
    /// per pixel.
    pub fn full(width: u32, height: u32, pixels: Vec<Vec3>, visibility: Vec<f32>) -> Frame {
        Frame {
            width,
            height,
            region: Region::full(width, height),
            full_width: width,
            full_height: height,
            pixels,
            visibility,
            lights: 0,
            light_visibility: Vec::new(),
        }
    }
}

/// Rays and events counted during a render.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RenderCounters {
    pub primary_rays: u64,
    pub reflection_rays: u64,
    /// Light evaluations skipped because the light was behind the surface
    /// or does not reach the point (outside a spot's cone, past a range).
    pub lights_culled: u64,
    /// Light evaluations the effects plan proved unoccluded (no test made).
    pub lights_unoccludable: u64,
    pub visibility: Counters,
}

impl std::ops::AddAssign for RenderCounters {
    fn add_assign(&mut self, o: Self) {
        self.primary_rays += o.primary_rays;
        self.reflection_rays += o.reflection_rays;
        self.lights_culled += o.lights_culled;
        self.lights_unoccludable += o.lights_unoccludable;
        self.visibility += o.visibility;
    }
}

/// The pieces one render shares across threads.
#[derive(Debug)]
pub struct Integrator<'a> {
    pub scene: &'a Scene,
    /// Built from `scene.triangles`, in their order.
    pub accel: &'a dyn Accelerator,
    pub vis: &'a dyn Visibility,
    pub plan: &'a EffectsPlan,
    pub camera: Camera,
    pub options: RenderOptions,
}

impl Integrator<'_> {
    /// Renders the whole image. `progress` is told how many pixels each
    /// finished tile held. The result does not depend on the thread count:
    /// every pixel is computed from its own coordinates only.
    pub fn render(&self, progress: &(dyn Fn(u64) + Sync)) -> (Frame, RenderCounters) {
        let r = self.options.region;
        let bins = (self.options.primary == PrimaryRays::TileBins).then(|| {
            let grid = TileGrid {
                x0: r.x0,
                y0: r.y0,
                x1: r.x1,
                y1: r.y1,
                tile: BIN_TILE,
            };
            TileBins::build(self.accel.triangles(), &self.camera, grid)
        });
        let bins = bins.flatten();
        let bins = bins.as_ref();
        let tiles: Vec<Region> = (r.y0..r.y1)
            .step_by(TILE as usize)
            .flat_map(|y0| {
                (r.x0..r.x1).step_by(TILE as usize).map(move |x0| Region {
                    x0,
                    y0,
                    x1: (x0 + TILE).min(r.x1),
                    y1: (y0 + TILE).min(r.y1),
                })
            })
            .collect();
        // Tiles run on rayon's workers, where no span is current: name the
        // caller's span (`render`) as their parent so a trace nests them
        // under it instead of beside it.
        let parent = tracing::Span::current();
        let results: Vec<_> = tiles
            .par_iter()
            .map(|tile| {
                let out = self.render_tile(tile, bins, &parent);
                progress(out.0.len() as u64);
                out
            })
            .collect();
        let (w, h) = (r.width(), r.height());
        let lights = self.kept_lights();
        let mut frame = Frame {
            width: w,
            height: h,
            region: r,
            full_width: self.camera.width(),
            full_height: self.camera.height(),
            pixels: vec![Vec3::ZERO; (w * h) as usize],
            visibility: vec![0.0; (w * h) as usize],
            lights,
            light_visibility: vec![0.0; (w * h) as usize * lights],
        };
        let mut counters = RenderCounters::default();
        for (tile, (px, vis, lv, c)) in tiles.iter().zip(results) {
            counters += c;
            let tw = tile.width();
            for (i, (p, v)) in px.into_iter().zip(vis).enumerate() {
                let x = tile.x0 - r.x0 + i as u32 % tw;
                let y = tile.y0 - r.y0 + i as u32 / tw;
                let k = (y * w + x) as usize;
                frame.pixels[k] = p;
                frame.visibility[k] = v;
                frame.light_visibility[k * lights..(k + 1) * lights]
                    .copy_from_slice(&lv[i * lights..(i + 1) * lights]);
            }
        }
        (frame, counters)
    }

    /// Values per pixel of the per-light visibility: the light count when
    /// it is kept, else 0 (no buffer).
    fn kept_lights(&self) -> usize {
        if self.options.light_visibility {
            self.scene.lights.len()
        } else {
            0
        }
    }

    // Never inlined: its inclusive count is the render stage's per-pixel
    // work in callgrind (bench/lmm_instructions.sh).
    #[inline(never)]
    fn render_tile(
        &self,
        tile: &Region,
        bins: Option<&TileBins>,
        parent: &tracing::Span,
    ) -> (Vec<Vec3>, Vec<f32>, Vec<f32>, RenderCounters) {
        let _span =
            tracing::trace_span!(parent: parent, "render_tile", x = tile.x0, y = tile.y0).entered();
        let n = (tile.width() * tile.height()) as usize;
        let lights = self.kept_lights();
        let mut px = Vec::with_capacity(n);
        let mut vis = Vec::with_capacity(n);
        let mut lv = vec![0.0; n * lights];
        let mut c = RenderCounters::default();
        let mut k = 0;
        for y in tile.y0..tile.y1 {
            for x in tile.x0..tile.x1 {
                // No slicing (and its bounds checks) when nothing is kept.
                let per_light = match lights {
                    0 => &mut [][..],
                    _ => &mut lv[k * lights..(k + 1) * lights],
                };
                let (p, v) = self.pixel(x, y, bins, &mut c, per_light);
                px.push(p);
                vis.push(v);
                k += 1;
            }
        }
        (px, vis, lv, c)
    }

    /// One pixel: `spp` samples, one in each cell of a `strata` grid,
    /// jittered by a hash of (pixel, sample) so the image is reproducible;
    /// a single sample is the pixel's centre. `per_light` (empty, or one
    /// value per light, zeroed) gets each light's visibility averaged over
    /// the samples.
    fn pixel(
        &self,
        x: u32,
        y: u32,
        bins: Option<&TileBins>,
        c: &mut RenderCounters,
        per_light: &mut [f32],
    ) -> (Vec3, f32) {
        let spp = self.options.spp.max(1);
        let (cols, rows) = strata(spp);
        let mut sum = Vec3::ZERO;
        let mut vis_sum = 0.0;
        for s in 0..spp {
            let (jx, jy) = if spp == 1 {
                (0.5, 0.5)
            } else {
                let (sx, sy) = (s % cols, s / cols);
                let r = hash2(x, y, s);
                (
                    (sx as f32 + unit(r)) / cols as f32,
                    (sy as f32 + unit(r >> 32)) / rows as f32,
                )
            };
            let (px, py) = (x as f32 + jx, y as f32 + jy);
            let ray = self.camera.ray(px, py);
            c.primary_rays += 1;
            let hit = bins
                .and_then(|b| b.nearest(px, py, &ray))
                .unwrap_or_else(|| self.accel.intersect(&ray, 0.0, f32::INFINITY));
            let (l, v) = self.shade_first(&ray, hit, 0, 0.0, c, per_light);
            sum += l;
            vis_sum += v;
        }
        for v in per_light.iter_mut() {
            *v /= spp as f32;
        }
        (sum / spp as f32, vis_sum / spp as f32)
    }

    /// Radiance along `ray`, and the light visibility averaged over lights at its hit.
    fn trace(&self, ray: &Ray, depth: u32, cone_width: f32, c: &mut RenderCounters) -> (Vec3, f32) {
        let hit = self.accel.intersect(ray, 0.0, f32::INFINITY);
        self.shade_first(ray, hit, depth, cone_width, c, &mut [])
    }

    /// Radiance along `ray` whose first hit is `hit`; each light's
    /// visibility there is added to `per_light` (when not empty).
    /// `cone_width` is the width of the sample's ray cone where `ray`
    /// starts (0 at the eye), which only textures read.
    fn shade_first(
        &self,
        ray: &Ray,
        hit: Option<Hit>,
        depth: u32,
        cone_width: f32,
        c: &mut RenderCounters,
        per_light: &mut [f32],
    ) -> (Vec3, f32) {
        match hit {
            Some(hit) => self.shade(ray, &hit, depth, cone_width, c, per_light),
            None => (self.options.background, 0.0),
        }
    }

    fn shade(
        &self,
        ray: &Ray,
        hit: &Hit,
        depth: u32,
        cone_width: f32,
        c: &mut RenderCounters,
        per_light: &mut [f32],
    ) -> (Vec3, f32) {
        let scene = self.scene;
        // The point from barycentrics, not ray.at(t): its error is relative
        // to its own coordinates, which is what the origin offset of
        // secondary rays assumes (ray.at(t) errs relative to the ray length
        // and can land behind the surface: shadow acne, wrong parity).
        // The scene's triangles, which the accelerator was built from in
        // the same order (the material and object tables index them too):
        // no call through the accelerator per hit.
        let tris = &scene.triangles;
        let [v0, v1, v2] = *tris.get(hit.prim);
        let p = at_hit(hit, [v0, v1, v2]);
        let Some(mut ng) = tris.unit_normal(hit.prim) else {
            return (self.options.background, 0.0);
        };
        // Surfaces are two-sided: face the normal towards the incoming ray.
        if ng.dot(ray.dir) > 0.0 {
            ng = -ng;
        }
        let ns = shading_normal(scene, hit, ng);
        let mat = &scene.materials[scene.material_of[hit.prim as usize] as usize];
        let view = -ray.dir.normalize();
        let kd = if self.plan.kd_varies() {
            self.diffuse(mat, hit, &[v0, v1, v2], cone_width, ray)
        } else {
            mat.kd
        };
        let sp = ShadePoint {
            p,
            n: ng,
            prim: hit.prim,
        };

        let mut l = scene.ambient * kd;
        let n_lights = scene.lights.len();
        let mut stack = [0.0f32; STACK_LIGHTS];
        let mut heap = Vec::new();
        let vis = if n_lights <= STACK_LIGHTS {
            &mut stack[..n_lights]
        } else {
            // Scenes with very many lights take one allocation per point.
            heap.resize(n_lights, 0.0);
            &mut heap[..]
        };
        self.vis.visibility_all(&sp, vis, &mut c.visibility);
        let object = scene.object_of[hit.prim as usize] as usize;
        let tested = self.plan.tested_mask(object);
        let mut vis_total = 0.0;
        for (i, light) in scene.lights.iter().enumerate() {
            let (to_light, d2, wi) = light.incidence(p);
            // Lights behind the (geometric) surface contribute nothing; the
            // visibility did no shadow work for them either.
            if ng.dot(wi).is_nan() || ng.dot(wi) <= 0.0 {
                c.lights_culled += 1;
                continue;
            }
            let needs_test = match tested {
                Some(mask) => mask >> i & 1 != 0,
                None => self.plan.needs_test(object, i),
            };
            if !needs_test {
                c.lights_unoccludable += 1;
            }
            // A light (almost) on the surface: I / d^2 overflows. The point
            // is a singularity of the point-light model; it gets no light
            // rather than an infinite pixel.
            let mut irradiance = light.intensity / d2;
            // Outside a spot's cone or past a range: no light, and the
            // visibility did no shadow work for it (the same factor).
            if !light.emission.is_everywhere() {
                let emitted = light.emission.factor(-to_light);
                if emitted <= 0.0 {
                    c.lights_culled += 1;
                    continue;
                }
                irradiance *= emitted;
            }
            if !irradiance.is_finite() {
                c.lights_culled += 1;
                continue;
            }
            let v = vis[i];
            vis_total += v;
            if let Some(kept) = per_light.get_mut(i) {
                *kept += v;
            }
            if v <= 0.0 {
                continue;
            }
            let cos = ns.dot(wi).max(0.0);
            let half = (wi + view).normalize_or_zero();
            // No highlight past the shading normal's terminator, where the
            // diffuse term is already 0 (the geometric normal may still face
            // the light on a coarse mesh with smooth normals).
            let spec = if mat.ks == Vec3::ZERO || cos == 0.0 {
                0.0
            } else {
                ns.dot(half).max(0.0).powf(mat.shininess)
            };
            l += v * irradiance * (kd * cos + mat.ks * spec);
        }
        if depth < self.options.max_depth && mat.kr != Vec3::ZERO {
            let dir = ray.dir - 2.0 * ray.dir.dot(ns) * ns;
            let dir = if dir.dot(ng) > 0.0 {
                dir
            } else {
                ray.dir - 2.0 * ray.dir.dot(ng) * ng
            };
            let r = Ray::new(offset_ray_origin(p, ng, &[v0, v1, v2]), dir);
            c.reflection_rays += 1;
            // A mirror keeps the cone's spread (it is flat at this scale);
            // only textures read its width.
            let width = if self.plan.textures_sampled {
                self.cone_width_at(cone_width, hit.t * ray.dir.length())
            } else {
                0.0
            };
            l += mat.kr * self.trace(&r, depth + 1, width, c).0;
        }
        debug_assert!(l.is_finite(), "non-finite radiance at {p:?}");
        (l, vis_total / n_lights.max(1) as f32)
    }
}

impl Integrator<'_> {
    /// The width of a sample's ray cone (Akenine-Möller et al., Ray
    /// Tracing Gems ch. 20) `distance` along a ray where it was `width`:
    /// it widens by the angle between neighbouring pixels' rays, narrowed
    /// by the root of the samples per pixel (a sample covers 1/spp of the
    /// pixel).
    fn cone_width_at(&self, width: f32, distance: f32) -> f32 {
        let spread = self.camera.pixel_angle() / (self.options.spp.max(1) as f32).sqrt();
        width + spread * distance
    }

    /// k_d at the hit of `ray` on `tri`: the material's, times its texture
    /// read for the footprint of the ray's cone (`cone_width` where the
    /// ray starts) there, times the interpolated vertex colour. Called
    /// only when the plan says k_d varies; out
    /// of line, so that `shade` keeps its registers for untextured scenes
    /// (inlined, the untextured render took 0.2 % more instructions).
    #[inline(never)]
    fn diffuse(
        &self,
        mat: &Material,
        hit: &Hit,
        tri: &[Vec3; 3],
        cone_width: f32,
        ray: &Ray,
    ) -> Vec3 {
        let mut kd = mat.kd;
        if let Some(colours) = &self.scene.colors {
            kd *= at_hit(hit, colours[hit.prim as usize]);
        }
        let (Some(map), Some(uvs), true) =
            (&mat.kd_map, &self.scene.uvs, self.plan.textures_sampled)
        else {
            return kd;
        };
        let corners = uvs[hit.prim as usize];
        let uv = at_hit(hit, corners);
        let cross = (tri[1] - tri[0]).cross(tri[2] - tri[0]);
        let len = ray.dir.length();
        let cos = cross.dot(ray.dir) / (cross.length() * len);
        let width = self.cone_width_at(cone_width, hit.t * len);
        let texels = map.footprint(corners, 0.5 * cross.length(), width, cos);
        kd * map.sample(uv, texels)
    }
}

/// The value at `hit` of what the triangle's corners hold (position,
/// normal, texture coordinates, colour): barycentric interpolation.
#[inline]
fn at_hit<T>(hit: &Hit, corners: [T; 3]) -> T
where
    T: Copy + Add<Output = T>,
    f32: Mul<T, Output = T>,
{
    (1.0 - hit.u - hit.v) * corners[0] + hit.u * corners[1] + hit.v * corners[2]
}

/// The interpolated vertex normal turned to the side of `ng`, or `ng` when
/// the scene has none or the interpolation degenerates.
fn shading_normal(scene: &Scene, hit: &Hit, ng: Vec3) -> Vec3 {
    let Some(normals) = &scene.normals else {
        return ng;
    };
    let [n0, n1, n2] = normals[hit.prim as usize];
    let n = at_hit(hit, [n0, n1, n2]).normalize_or_zero();
    if n == Vec3::ZERO {
        return ng;
    }
    if n.dot(ng) < 0.0 {
        -n
    } else {
        n
    }
}

/// A 64-bit hash of (pixel, sample) (SplitMix64 finaliser): deterministic
/// jitter with no RNG state shared between threads. The three are packed
/// without overlap (pixel coordinates are below 2^16,
/// `RenderSettings::MAX_SIDE`), so no two (pixel, sample) pairs share an
/// input, whatever the sample count.
fn hash2(x: u32, y: u32, s: u32) -> u64 {
    debug_assert!(x < 1 << 16 && y < 1 << 16);
    let mut z = (u64::from(x) << 48) | (u64::from(y) << 32) | u64::from(s);
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The `cols x rows` cells of a pixel, one sample each: exactly `spp` of
/// them, as square as `spp`'s divisors allow (a prime count gets strips).
/// A grid of `ceil(sqrt(spp))` a side would leave its last cells unsampled
/// and shift the pixel's samples off its centre.
fn strata(spp: u32) -> (u32, u32) {
    let rows = (1..=spp.isqrt()).rev().find(|r| spp % r == 0).unwrap_or(1);
    (spp / rows, rows)
}

fn unit(r: u64) -> f32 {
    ((r & 0xFF_FFFF) as f32) / (1u32 << 24) as f32
}

#[cfg(test)]
mod tests {
    use super::{hash2, strata};

    /// Every sample count fills its cells exactly, one sample per cell, so
    /// the cell centres average to the pixel's centre on both axes.
    #[test]
    fn strata_cover_the_pixel_once_for_every_sample_count() {
        for spp in 1..=200u32 {
            let (cols, rows) = strata(spp);
            assert_eq!(cols * rows, spp, "{spp}");
            assert!(rows <= cols, "{spp}: {cols} x {rows}");
            let mean = |n: u32, k: fn(u32, u32) -> u32| {
                (0..spp)
                    .map(|s| (k(s, cols) as f64 + 0.5) / n as f64)
                    .sum::<f64>()
                    / spp as f64
            };
            assert!((mean(cols, |s, c| s % c) - 0.5).abs() < 1e-12, "{spp}");
            assert!((mean(rows, |s, c| s / c) - 0.5).abs() < 1e-12, "{spp}");
        }
        assert_eq!(strata(12), (4, 3));
        assert_eq!(strata(7), (7, 1));
    }

    /// Rows and samples never alias: sample 65536 of a row is not sample 0
    /// of the next (the old packing XORed `y << 16` into the sample).
    #[test]
    fn jitter_hashes_of_distinct_pixel_samples_differ() {
        let mut seen = std::collections::HashSet::new();
        for (x, y, s) in [
            (0, 1, 0),
            (0, 0, 1 << 16),
            (1, 0, 0),
            (0, 0, 1 << 24),
            (0, 0, 0),
        ] {
            assert!(seen.insert(hash2(x, y, s)), "({x}, {y}, {s}) collides");
        }
        for y in 0..64 {
            for s in (0..1 << 20).step_by(4099) {
                assert!(seen.insert(hash2(7, y, s)), "(7, {y}, {s}) collides");
            }
        }
    }
}
