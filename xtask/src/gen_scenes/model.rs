//! A generated scene and its three files: OBJ geometry, MTL materials and
//! the TOML scene file that ties them to a camera, lights and settings.

use std::fmt::Write;

use glam::{Vec2, Vec3};

use super::mesh::{cuboid, Mesh};

/// An MTL material. `mirror` writes `illum 3`, whose Ks the loader reads
/// as the mirror reflectance k_r as well as the highlight.
#[derive(Clone, Copy, Debug)]
pub struct MaterialDef {
    pub name: &'static str,
    pub kd: [f32; 3],
    pub ks: [f32; 3],
    pub ns: f32,
    pub mirror: bool,
}

/// One `o` block of the OBJ: closed shells with one material.
#[derive(Clone, Debug)]
pub struct SceneObject {
    pub name: String,
    pub material: &'static str,
    pub mesh: Mesh,
}

#[derive(Clone, Debug)]
pub struct Light {
    pub name: String,
    pub position: Vec3,
    pub intensity: Vec3,
}

#[derive(Clone, Copy, Debug)]
pub struct CameraDef {
    pub eye: Vec3,
    pub target: Vec3,
    pub vfov_deg: f32,
}

/// A TOML file to write: its stem and its lights (a subset of the scene's,
/// rescaled for the subset's brightness).
#[derive(Clone, Debug)]
pub struct Variant {
    pub stem: &'static str,
    pub lights: Vec<Light>,
}

#[derive(Clone, Debug)]
pub struct SceneModel {
    pub name: &'static str,
    pub seed: u64,
    pub materials: Vec<MaterialDef>,
    pub objects: Vec<SceneObject>,
    pub lights: Vec<Light>,
    pub camera: CameraDef,
    pub ambient: Vec3,
    pub background: Vec3,
    pub variants: Vec<Variant>,
}

/// Top of the ground slab; every other object stands on or above it.
pub const GROUND_TOP: f32 = 0.0;

impl SceneModel {
    pub fn new(name: &'static str, seed: u64, materials: Vec<MaterialDef>) -> Self {
        SceneModel {
            name,
            seed,
            materials,
            objects: Vec::new(),
            lights: Vec::new(),
            camera: CameraDef {
                eye: Vec3::new(0.0, 1.0, 5.0),
                target: Vec3::ZERO,
                vfov_deg: 45.0,
            },
            ambient: Vec3::splat(0.1),
            background: Vec3::new(0.35, 0.5, 0.75),
            variants: Vec::new(),
        }
    }

    /// Adds an object; its vertices are snapped to the file's grid here so
    /// that what the tests check is exactly what gets written.
    pub fn add(&mut self, name: impl Into<String>, material: &'static str, mut mesh: Mesh) {
        debug_assert!(self.materials.iter().any(|m| m.name == material));
        mesh.quantize();
        self.objects.push(SceneObject {
            name: name.into(),
            material,
            mesh,
        });
    }

    /// The ground: a closed slab 0.2 m thick whose top is at `GROUND_TOP`.
    pub fn add_ground(&mut self, material: &'static str, half: Vec2) {
        let slab = cuboid(
            Vec3::new(-half.x, GROUND_TOP - 0.2, -half.y),
            Vec3::new(half.x, GROUND_TOP, half.y),
        );
        self.add("ground", material, slab);
    }

    pub fn triangle_count(&self) -> usize {
        self.objects.iter().map(|o| o.mesh.tris.len()).sum()
    }

    pub fn obj_text(&self, mtl_file: &str) -> String {
        let mut s = String::with_capacity(self.triangle_count() * 48);
        self.header(&mut s);
        let _ = writeln!(s, "mtllib {mtl_file}");
        let mut base = 1u32;
        for o in &self.objects {
            let _ = writeln!(s, "o {}", o.name);
            let _ = writeln!(s, "usemtl {}", o.material);
            for v in &o.mesh.verts {
                let _ = writeln!(s, "v {} {} {}", v.x, v.y, v.z);
            }
            for t in &o.mesh.tris {
                let _ = writeln!(s, "f {} {} {}", t[0] + base, t[1] + base, t[2] + base);
            }
            base += o.mesh.verts.len() as u32;
        }
        s
    }

    pub fn mtl_text(&self) -> String {
        let mut s = String::new();
        self.header(&mut s);
        for m in &self.materials {
            let _ = writeln!(s, "newmtl {}", m.name);
            let _ = writeln!(s, "Kd {} {} {}", m.kd[0], m.kd[1], m.kd[2]);
            let _ = writeln!(s, "Ks {} {} {}", m.ks[0], m.ks[1], m.ks[2]);
            let _ = writeln!(s, "Ns {}", m.ns);
            let _ = writeln!(s, "illum {}\n", if m.mirror { 3 } else { 2 });
        }
        s
    }

    /// Adds a TOML variant with the first `n` lights, scaled together so
    /// that the mean irradiance over `samples` is `target`.
    pub fn add_variant(&mut self, stem: &'static str, n: usize, samples: &[Vec3], target: f32) {
        let lights = normalised(&self.lights[..n.min(self.lights.len())], samples, target);
        self.variants.push(Variant { stem, lights });
    }

    pub fn toml_text(&self, obj_file: &str, variant: &Variant) -> String {
        let mut s = String::new();
        self.header(&mut s);
        let _ = writeln!(
            s,
            "# {} of the scene's {} point lights.\n",
            variant.lights.len(),
            self.lights.len()
        );
        let _ = writeln!(s, "ambient = {}\n", vec3(self.ambient));
        let _ = writeln!(s, "[[mesh]]\nfile = \"{obj_file}\"\n");
        let c = &self.camera;
        let _ = writeln!(s, "[camera]");
        let _ = writeln!(s, "eye = {}", vec3(c.eye));
        let _ = writeln!(s, "target = {}", vec3(c.target));
        let _ = writeln!(s, "up = [0.0, 1.0, 0.0]");
        let _ = writeln!(s, "vfov = {:?}\n", c.vfov_deg);
        for l in &variant.lights {
            let _ = writeln!(s, "[[light]]");
            let _ = writeln!(s, "name = \"{}\"", l.name);
            let _ = writeln!(s, "position = {}", vec3(l.position));
            let _ = writeln!(s, "intensity = {}\n", vec3(l.intensity));
        }
        let _ = writeln!(s, "[render]");
        let _ = writeln!(s, "width = 512\nheight = 512\nspp = 1\nmax_depth = 4");
        let _ = writeln!(s, "background = {}", vec3(self.background));
        s
    }

    fn header(&self, s: &mut String) {
        let _ = writeln!(
            s,
            "# Generated by `cargo xtask gen-scenes --scene {}` (seed {}); do not edit.",
            self.name, self.seed
        );
        let _ = writeln!(
            s,
            "# {} objects, {} triangles.",
            self.objects.len(),
            self.triangle_count()
        );
    }
}

/// `lights` scaled by one factor so that the mean irradiance over `samples`
/// (upward-facing points, shadows ignored, irradiance = intensity cos / d^2)
/// is `target`; relative strengths and colours are kept.
pub fn normalised(lights: &[Light], samples: &[Vec3], target: f32) -> Vec<Light> {
    let irradiance = |p: Vec3| -> f32 {
        lights
            .iter()
            .map(|l| {
                let d = l.position - p;
                let d2 = d.length_squared();
                let cos = (d.y / d2.sqrt()).max(0.0);
                l.intensity.dot(Vec3::splat(1.0 / 3.0)) * cos / d2
            })
            .sum()
    };
    let mean = samples.iter().map(|&p| irradiance(p)).sum::<f32>() / samples.len().max(1) as f32;
    let k = if mean > 0.0 { target / mean } else { 1.0 };
    lights
        .iter()
        .map(|l| Light {
            name: l.name.clone(),
            position: l.position,
            intensity: round_to(l.intensity * k, 3),
        })
        .collect()
}

/// An n x n grid of points on the ground covering +-half around `centre`.
pub fn ground_samples(centre: Vec2, half: Vec2, n: usize) -> Vec<Vec3> {
    let t = |i: usize| i as f32 / (n - 1) as f32 * 2.0 - 1.0;
    (0..n)
        .flat_map(|i| {
            (0..n).map(move |k| {
                Vec3::new(
                    centre.x + half.x * t(i),
                    GROUND_TOP,
                    centre.y + half.y * t(k),
                )
            })
        })
        .collect()
}

fn round_to(v: Vec3, decimals: i32) -> Vec3 {
    let k = 10f32.powi(decimals);
    (v * k).round() / k
}

/// A TOML array; `{:?}` keeps a decimal point on whole numbers so the
/// values parse as floats.
fn vec3(v: Vec3) -> String {
    let v = round_to(v, 3);
    format!("[{:?}, {:?}, {:?}]", v.x + 0.0, v.y + 0.0, v.z + 0.0)
}
