//! The effects plan: before rendering, the scene is analysed to find which
//! effects it actually calls for, so the renderer does no work for effects
//! the scene does not use (no reflection rays without a reflective
//! material, no shadow rays where no occluder can exist, no light mesh when
//! no light casts soft shadows).

use std::fmt;
use std::str::FromStr;

use geometry::{Aabb, Vec3};
use rayon::prelude::*;

use crate::Scene;

/// How one light's shadows are made.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum ShadowMode {
    /// Whatever the render method makes: soft under `lmm`, hard under `rt`.
    #[default]
    Auto,
    /// Soft shadows by the Light Meshes Method.
    Soft,
    /// Hard shadows by one shadow ray per shaded point.
    Hard,
    /// The light casts no shadows at all.
    None,
}

impl ShadowMode {
    pub fn name(self) -> &'static str {
        match self {
            ShadowMode::Auto => "auto",
            ShadowMode::Soft => "soft",
            ShadowMode::Hard => "hard",
            ShadowMode::None => "none",
        }
    }
}

impl fmt::Display for ShadowMode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for ShadowMode {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        [
            ShadowMode::Auto,
            ShadowMode::Soft,
            ShadowMode::Hard,
            ShadowMode::None,
        ]
        .into_iter()
        .find(|m| m.name() == s)
        .ok_or_else(|| format!("unknown shadow mode '{s}' (known: auto, soft, hard, none)"))
    }
}

/// Forced settings for experiments (`--effects`); `None` keeps the analysis.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EffectsOverride {
    /// Every light's shadow mode.
    pub shadows: Option<ShadowMode>,
    /// Reflection on (`Some(true)`: the scene's depth even if the analysis
    /// found nothing reflective) or off.
    pub reflections: Option<bool>,
    /// Disable the proof that lets a light skip shadow tests on an object.
    pub no_occluder_proof: bool,
    /// Textures read (`Some(true)` changes nothing where none is used) or
    /// not (every material its plain k_d).
    pub textures: Option<bool>,
    /// Cut-outs' holes cut (`Some(true)` changes nothing) or not (every
    /// masked surface solid).
    pub cutouts: Option<bool>,
}

/// How far from a shaded point a soft light's visibility reads the scene:
/// what the occluder proof must cover for that light.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SoftReach {
    /// Points within this distance of the shaded point, each with its own
    /// segment to the light (LMM's light points, `lmm-limit`'s half-ball).
    Within(f32),
    /// Anything: no proof for soft lights. An area light is cut by the
    /// tangent plane near a convex solid's terminator, and can be hidden by
    /// objects outside the box spanned with its centre.
    Unbounded,
}

/// What the renderer will simulate, decided before it starts.
#[derive(Clone, Debug, PartialEq)]
pub struct EffectsPlan {
    /// Per light: the resolved mode (never `Auto`).
    pub shadows: Vec<ShadowMode>,
    /// Per object, per light: whether some occluder could lie between the
    /// object's surface and the light. `false` means visibility is exactly 1
    /// there and no shadow test is made.
    pub may_be_shadowed: Vec<Vec<bool>>,
    /// Per object, bit `i` for each light `i` that needs a test there
    /// ([`Self::needs_test`] as one word, read once per shaded point);
    /// empty for scenes of more than 64 lights.
    pub tested: Vec<u64>,
    /// Mirror-reflection depth actually used (0 when nothing reflects).
    pub reflection_depth: u32,
    /// Materials with k_r > 0.
    pub reflective_materials: usize,
    /// Whether any soft visibility is needed at all (some soft light may be
    /// occluded somewhere): under `lmm`, whether the light mesh is built.
    pub soft_visibility: bool,
    /// Per object: whether it is closed for LMM's `ct` and the occluder
    /// proof, its surface whole (no cut-out's holes) as well as watertight.
    pub closed: Vec<bool>,
    /// Objects that are not closed: near them `ct` falls back to `ot`.
    pub open_objects: Vec<String>,
    /// Whether rays pass through cut-outs' holes: some triangle's material
    /// has a cut-out that removes something, and `cutouts=off` is not set.
    pub cutouts: bool,
    /// Per object: whether rays pass holes in it (it has a masked
    /// triangle, and the cut-outs are on).
    pub cut_objects: Vec<bool>,
    /// Triangles whose material has such a cut-out, those materials, and
    /// the bytes of the distinct mask channels they read.
    pub cutout_triangles: usize,
    pub cutout_materials: usize,
    pub cutout_mask_bytes: usize,
    /// Whether any triangle reads a texture: a material of its has one
    /// and the triangle has texture coordinates.
    pub textures_sampled: bool,
    /// Distinct textures that triangles read, and the bytes they take.
    pub textures: usize,
    pub texture_bytes: usize,
    /// Triangles with vertex colours (which multiply k_d).
    pub coloured_triangles: usize,
}

impl EffectsPlan {
    /// Whether k_d varies over a triangle (a texture or vertex colours), so
    /// the integrator forms it per hit instead of taking the material's.
    #[inline]
    pub fn kd_varies(&self) -> bool {
        self.textures_sampled || self.coloured_triangles > 0
    }

    /// Indices of the lights whose shadows are soft.
    pub fn soft_lights(&self) -> Vec<usize> {
        self.lights_with(ShadowMode::Soft)
    }

    /// Whether light `light` needs a visibility test on object `object`:
    /// it casts shadows, and some occluder may lie between them.
    pub fn needs_test(&self, object: usize, light: usize) -> bool {
        self.shadows[light] != ShadowMode::None && self.may_be_shadowed[object][light]
    }

    /// The lights that need a test on `object`, as bits (see `tested`);
    /// `None` for scenes of more than 64 lights.
    #[inline]
    pub fn tested_mask(&self, object: usize) -> Option<u64> {
        self.tested.get(object).copied()
    }

    pub fn lights_with(&self, mode: ShadowMode) -> Vec<usize> {
        (0..self.shadows.len())
            .filter(|&i| self.shadows[i] == mode)
            .collect()
    }

    /// Where LMM's `ct` takes exact winding numbers and where it falls back to `ot`.
    fn describe_local_visibility(&self) -> String {
        if self.open_objects.is_empty() {
            return "local visibility: every object closed, ct takes exact winding numbers everywhere".into();
        }
        format!(
            "local visibility: {} open objects ({}), ct falls back to ot near them",
            self.open_objects.len(),
            abbreviate(&self.open_objects, 4)
        )
    }

    /// A multi-line description for the summary; `soft_method` names the
    /// method that makes the soft shadows (`None` for hard-shadow methods).
    pub fn describe(&self, scene: &Scene, soft_method: Option<&str>) -> Vec<String> {
        let mut lines = Vec::new();
        for (i, light) in scene.lights.iter().enumerate() {
            if self.shadows[i] == ShadowMode::None {
                lines.push(format!("light '{}': no shadows, never tested", light.name));
                continue;
            }
            let objects = self.may_be_shadowed.len();
            let shadowed = self.may_be_shadowed.iter().filter(|o| o[i]).count();
            let reach = match light.reach() {
                None => String::new(),
                Some(r) if light.emission.toward().is_some() => format!(" ({r})"),
                Some(r) => format!(" ({r}: no shadow work outside)"),
            };
            lines.push(format!(
                "light '{}': {} shadows, may be occluded on {shadowed} of {objects} objects{reach}",
                light.name, self.shadows[i]
            ));
        }
        lines.push(if self.reflection_depth == 0 {
            let why = if self.reflective_materials == 0 {
                "no material reflects"
            } else if scene.settings.max_depth == 0 {
                "max depth 0"
            } else {
                "reflections=off"
            };
            format!("reflection: off ({why})")
        } else {
            format!(
                "reflection: depth {} ({} reflective materials)",
                self.reflection_depth, self.reflective_materials
            )
        });
        let needed = if self.soft_visibility {
            "needed"
        } else {
            "not needed"
        };
        match soft_method {
            None => {}
            Some("lmm") => {
                lines.push(format!("light mesh: {needed}"));
                lines.push(self.describe_local_visibility());
            }
            Some(method) => lines.push(format!("soft visibility ({method}): {needed}")),
        }
        lines.push(self.describe_textures(scene));
        if self.cutout_triangles > 0 {
            let state = if self.cutouts {
                "every ray passes their holes"
            } else {
                "cutouts=off, rendered solid"
            };
            lines.push(format!(
                "cut-outs: {} triangles of {} masked materials, {} of masks ({state})",
                self.cutout_triangles,
                self.cutout_materials,
                byte_size(self.cutout_mask_bytes)
            ));
        }
        if self.coloured_triangles > 0 {
            lines.push(format!(
                "vertex colours: on {} of {} triangles",
                self.coloured_triangles,
                scene.triangles.len()
            ));
        }
        lines
    }

    fn describe_textures(&self, scene: &Scene) -> String {
        if self.textures_sampled {
            return format!(
                "textures: {} sampled ({} with their mip levels)",
                self.textures,
                byte_size(self.texture_bytes)
            );
        }
        let why = if self.textures > 0 {
            "textures=off"
        } else if scene.materials.iter().any(|m| m.kd_map.is_some()) {
            "no textured triangle has texture coordinates"
        } else {
            "no material has one"
        };
        format!("textures: none sampled ({why})")
    }
}

/// A palette texture takes bytes or KiB, a photograph MiBs.
fn byte_size(bytes: usize) -> String {
    match bytes {
        0..1024 => format!("{bytes} bytes"),
        1024..1_048_576 => format!("{:.1} KiB", bytes as f64 / 1024.0),
        _ => format!("{:.1} MiB", bytes as f64 / 1_048_576.0),
    }
}

fn abbreviate(names: &[String], n: usize) -> String {
    let mut s = names.iter().take(n).cloned().collect::<Vec<_>>().join(", ");
    if names.len() > n {
        s.push_str(&format!(", and {} more", names.len() - n));
    }
    s
}

/// Analyses `scene`, seen from `eye` (where every camera ray starts), into
/// a plan. `requested` is each light's mode as the scene asks (`Auto`
/// where it says nothing), `method_soft` whether the render method makes
/// soft shadows (so `Auto` becomes `Soft`), `soft_reach` how far from a
/// shaded point its soft visibility looks.
pub fn plan_effects(
    scene: &Scene,
    eye: Vec3,
    requested: &[ShadowMode],
    method_soft: bool,
    soft_reach: SoftReach,
    forced: &EffectsOverride,
) -> EffectsPlan {
    let _span = tracing::info_span!("plan_effects", objects = scene.objects.len()).entered();
    let shadows: Vec<ShadowMode> = (0..scene.lights.len())
        .map(|i| {
            let asked = forced
                .shadows
                .unwrap_or(requested.get(i).copied().unwrap_or_default());
            resolve(asked, method_soft)
        })
        .collect();
    let cut = cutout_use(scene);
    let cutouts = cut.triangles > 0 && forced.cutouts != Some(false);
    let cut_objects: Vec<bool> = cut.objects.iter().map(|&c| c && cutouts).collect();
    let closed: Vec<bool> = scene
        .objects
        .iter()
        .zip(&cut_objects)
        .map(|(o, &cut)| o.closed.is_closed() && !cut)
        .collect();
    let may_be_shadowed = if forced.no_occluder_proof {
        vec![vec![true; scene.lights.len()]; scene.objects.len()]
    } else {
        let reach: Vec<Option<f32>> = shadows
            .iter()
            .map(|&m| match (m, soft_reach) {
                (ShadowMode::Soft, SoftReach::Within(d)) => Some(d),
                (ShadowMode::Soft, SoftReach::Unbounded) => None,
                _ => Some(0.0),
            })
            .collect();
        occluder_proof(scene, &closed, eye, &reach)
    };
    let reflective_materials = scene
        .materials
        .iter()
        .filter(|m| m.kr.max_element() > 0.0)
        .count();
    let reflects = forced.reflections.unwrap_or(reflective_materials > 0);
    let (textures, texture_bytes) = textures_read(scene);
    let soft_visibility = (0..scene.lights.len())
        .any(|i| shadows[i] == ShadowMode::Soft && may_be_shadowed.iter().any(|o| o[i]));
    let tested = if shadows.len() <= 64 {
        may_be_shadowed
            .iter()
            .map(|object| {
                (0..shadows.len())
                    .filter(|&i| shadows[i] != ShadowMode::None && object[i])
                    .fold(0, |m, i| m | 1 << i)
            })
            .collect()
    } else {
        Vec::new()
    };
    EffectsPlan {
        shadows,
        may_be_shadowed,
        tested,
        reflection_depth: if reflects {
            scene.settings.max_depth
        } else {
            0
        },
        reflective_materials,
        soft_visibility,
        open_objects: scene
            .objects
            .iter()
            .zip(&closed)
            .filter(|(_, &c)| !c)
            .map(|(o, _)| o.name.clone())
            .collect(),
        closed,
        cut_objects,
        cutouts,
        cutout_triangles: cut.triangles,
        cutout_materials: cut.materials,
        cutout_mask_bytes: cut.mask_bytes,
        textures_sampled: textures > 0 && forced.textures != Some(false),
        textures,
        texture_bytes,
        coloured_triangles: coloured_triangles(scene),
    }
}

/// What the scene's cut-outs that remove something amount to.
struct CutoutUse {
    triangles: usize,
    /// Per object: whether it has such a triangle.
    objects: Vec<bool>,
    materials: usize,
    /// The distinct mask channels they read, a byte a texel.
    mask_bytes: usize,
}

fn cutout_use(scene: &Scene) -> CutoutUse {
    let textured = scene.uvs.is_some();
    let cutout = |m| crate::cutout::cutting(m, textured);
    let cuts: Vec<bool> = scene
        .materials
        .iter()
        .map(|m| cutout(m).is_some())
        .collect();
    let cut = |t: u32| cuts[scene.material_of[t as usize] as usize];
    let triangles = (0..scene.triangles.len() as u32)
        .filter(|&t| cut(t))
        .count();
    let objects = scene
        .objects
        .iter()
        .map(|o| o.triangles.clone().any(cut))
        .collect();
    let mut used = vec![false; cuts.len()];
    for &m in &scene.material_of {
        used[m as usize] |= cuts[m as usize];
    }
    let mut masks = Vec::new();
    for (m, _) in scene.materials.iter().zip(&used).filter(|(_, &u)| u) {
        if let Some(mask) = cutout(m).and_then(|c| c.mask_read(textured)) {
            if !masks.contains(&mask) {
                masks.push(mask);
            }
        }
    }
    CutoutUse {
        triangles,
        objects,
        materials: used.iter().filter(|&&u| u).count(),
        mask_bytes: masks.iter().map(|m| m.2).sum(),
    }
}

/// Triangles whose vertex colours are not all white (white changes
/// nothing: it is what the loaders give a triangle without colours).
fn coloured_triangles(scene: &Scene) -> usize {
    scene.colors.as_ref().map_or(0, |colours| {
        colours
            .iter()
            .filter(|c| c.iter().any(|&v| v != Vec3::ONE))
            .count()
    })
}

/// The distinct textures of the materials some triangle uses, in a scene
/// with texture coordinates, and their bytes.
fn textures_read(scene: &Scene) -> (usize, usize) {
    if scene.uvs.is_none() {
        return (0, 0);
    }
    let mut used = vec![false; scene.materials.len()];
    for &m in &scene.material_of {
        used[m as usize] = true;
    }
    let mut seen: Vec<*const crate::texture::Texture> = Vec::new();
    let mut bytes = 0;
    for (m, _) in scene.materials.iter().zip(&used).filter(|(_, &u)| u) {
        let Some(map) = &m.kd_map else { continue };
        let ptr = std::sync::Arc::as_ptr(&map.texture);
        if !seen.contains(&ptr) {
            seen.push(ptr);
            bytes += map.texture.bytes();
        }
    }
    (seen.len(), bytes)
}

fn resolve(mode: ShadowMode, method_soft: bool) -> ShadowMode {
    match (mode, method_soft) {
        (ShadowMode::Auto, true) => ShadowMode::Soft,
        // The RT baseline makes hard shadows only.
        (ShadowMode::Auto | ShadowMode::Soft, false) => ShadowMode::Hard,
        (m, _) => m,
    }
}

/// For each object and light, whether an occluder may lie between the
/// object and the light. The proof that none can: the object is a closed
/// (`closed`: watertight and without cut-outs) convex solid (so it cannot shadow its own lit side), no other object's
/// box meets the box spanned by the object and the light (every segment
/// from the object to the light lies in that box), and `eye` lies outside
/// the object's box.
///
/// `reach[i]` is how far from a shaded point light `i`'s visibility reads
/// the scene (0 for a shadow ray from the point itself), and the object's
/// box is grown by it first; `None`: no proof for that light. A point
/// read within the reach lies on the lit side of the shaded point's face
/// plane (formula (2) and the half-ball keep only those), as does the
/// light, so its segment cannot cross the convex object either.
///
/// The last condition is what makes "its own lit side" the side a ray
/// hits: surfaces are two-sided, so a camera inside a closed box (a room)
/// sees the inner side of the far wall facing a light outside, and the
/// near wall stands between them. A ray from an eye outside the solid can
/// only reach its inside through its surface, where it stops (and a
/// mirror's ray from a point outside is again outside), so every hit on
/// the object is then on its outer side.
fn occluder_proof(
    scene: &Scene,
    closed: &[bool],
    eye: Vec3,
    reach: &[Option<f32>],
) -> Vec<Vec<bool>> {
    let tris = scene.triangles.as_slice();
    let boxes: Vec<Aabb> = scene
        .objects
        .iter()
        .map(|o| {
            Aabb::from_points(
                tris[o.triangles.start as usize..o.triangles.end as usize]
                    .iter()
                    .flatten()
                    .copied(),
            )
        })
        .collect();
    // How far a directional light's rays may run inside the scene.
    let world = 2.0 * scene.bounds().extent().length();
    // In parallel: the convexity test is quadratic in an object's size.
    scene
        .objects
        .par_iter()
        .enumerate()
        .map(|(k, o)| {
            let own = &tris[o.triangles.start as usize..o.triangles.end as usize];
            let convex = closed[k] && !contains(&boxes[k], eye) && is_convex(own);
            scene
                .lights
                .iter()
                .zip(reach)
                .map(|(l, &reach)| {
                    let Some(d) = reach.filter(|_| convex) else {
                        return true;
                    };
                    let padded = boxes[k].padded(d);
                    let span = match l.emission.toward() {
                        // To infinity: the box swept towards the light
                        // until past every object.
                        Some(toward) => {
                            let far = toward * (world + padded.extent().length());
                            padded.grow(padded.min + far).grow(padded.max + far)
                        }
                        None => padded.grow(l.position),
                    };
                    boxes
                        .iter()
                        .enumerate()
                        .any(|(j, b)| j != k && overlaps(&span, b))
                })
                .collect()
        })
        .collect()
}

/// Whether `p` lies in `b` or within a rounding tolerance of it (an eye on
/// the surface sees either side).
fn contains(b: &Aabb, p: Vec3) -> bool {
    let tol = 1e-5 * b.extent().max_element().max(p.abs().max_element());
    !b.is_empty() && (b.min - tol).cmple(p).all() && p.cmple(b.max + tol).all()
}

fn overlaps(a: &Aabb, b: &Aabb) -> bool {
    !a.is_empty() && !b.is_empty() && a.min.cmple(b.max).all() && b.min.cmple(a.max).all()
}

/// Objects larger than this are not tested for convexity (the test is
/// quadratic) and are treated as possibly self-shadowing.
const CONVEXITY_TEST_LIMIT: usize = 4096;

/// Whether every vertex lies on the inner side of every face plane, up to a
/// tolerance relative to the object's size.
fn is_convex(tris: &[[Vec3; 3]]) -> bool {
    if tris.is_empty() || tris.len() > CONVEXITY_TEST_LIMIT {
        return false;
    }
    let b = Aabb::from_points(tris.iter().flatten().copied());
    let tol = 1e-5 * b.extent().max_element().max(f32::MIN_POSITIVE);
    let mut verts: Vec<Vec3> = tris.iter().flatten().copied().collect();
    // The dedup only saves work: order and ties do not change the answer.
    verts.sort_unstable_by(|a, b| {
        (a.x.total_cmp(&b.x))
            .then(a.y.total_cmp(&b.y))
            .then(a.z.total_cmp(&b.z))
    });
    verts.dedup();
    // Faces without a normal (no area) say nothing; an object made only
    // of them is not proved convex.
    let mut faces = 0;
    let convex = tris.iter().all(|t| {
        let Some(n) = geometry::unit_direction((t[1] - t[0]).cross(t[2] - t[0])) else {
            return true;
        };
        faces += 1;
        verts.iter().all(|&v| n.dot(v - t[0]) <= tol)
    });
    convex && faces > 0
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cube(c: Vec3, s: f32) -> Vec<[Vec3; 3]> {
        let v = |x: f32, y: f32, z: f32| c + s * Vec3::new(x, y, z);
        let q = |a: Vec3, b: Vec3, cc: Vec3, d: Vec3| [[a, b, cc], [a, cc, d]];
        let (p000, p100, p110, p010) = (v(0., 0., 0.), v(1., 0., 0.), v(1., 1., 0.), v(0., 1., 0.));
        let (p001, p101, p111, p011) = (v(0., 0., 1.), v(1., 0., 1.), v(1., 1., 1.), v(0., 1., 1.));
        [
            q(p000, p010, p110, p100),
            q(p001, p101, p111, p011),
            q(p000, p100, p101, p001),
            q(p010, p011, p111, p110),
            q(p000, p001, p011, p010),
            q(p100, p110, p111, p101),
        ]
        .concat()
    }

    #[test]
    fn a_cube_is_convex_and_an_l_shape_is_not() {
        assert!(is_convex(&cube(Vec3::ZERO, 1.0)));
        let mut l = cube(Vec3::ZERO, 1.0);
        l.extend(cube(Vec3::new(1.0, 0.0, 0.0), 1.0));
        l.extend(cube(Vec3::new(0.0, 1.0, 0.0), 1.0));
        assert!(!is_convex(&l));
        // At 2^-40 the faces' squared normal lengths underflow f32: the
        // test must still see the L's concave faces.
        let tiny = |tris: &[[Vec3; 3]]| -> Vec<[Vec3; 3]> {
            tris.iter().map(|t| t.map(|v| v * 2f32.powi(-40))).collect()
        };
        assert!(is_convex(&tiny(&cube(Vec3::ZERO, 1.0))));
        assert!(!is_convex(&tiny(&l)));
    }

    #[test]
    fn auto_follows_the_method_and_rt_never_makes_soft_shadows() {
        assert_eq!(resolve(ShadowMode::Auto, true), ShadowMode::Soft);
        assert_eq!(resolve(ShadowMode::Auto, false), ShadowMode::Hard);
        assert_eq!(resolve(ShadowMode::Soft, false), ShadowMode::Hard);
        assert_eq!(resolve(ShadowMode::None, true), ShadowMode::None);
        assert_eq!(resolve(ShadowMode::Hard, true), ShadowMode::Hard);
    }
}
