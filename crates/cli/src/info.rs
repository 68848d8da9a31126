use std::io::Write;

use geometry::Aabb;
use lightmesh_core::{Lattice, LmmError, LmmParams};
use serde_json::json;
use shading::effects::{plan_effects, EffectsOverride};
use shading::pipeline::{complete_scene, Method};

use crate::args::InfoArgs;

pub fn run(args: &InfoArgs, out: &mut impl Write) -> anyhow::Result<()> {
    let mut scene = shading::load_scene(&args.scene)?;
    let mut notes = complete_scene(&mut scene)?;
    let b = scene.bounds();
    let mesh =
        suggest(b, args.step).map_err(|e| anyhow::anyhow!("{}: {e}", args.scene.display()))?;
    if let Ok(lattice) = &mesh.lattice {
        notes.extend(elongation_note(b, lattice));
    }
    let requested = scene.shadow_modes();
    let camera = scene.camera.unwrap_or_else(|| scene.default_camera());
    // Planned as `render --method lmm --cc <the CC printed>` plans it: the
    // occluder proof covers the light mesh's radius.
    let lmm = LmmParams {
        cc: mesh.cc,
        ..LmmParams::default()
    };
    let plan = plan_effects(
        &scene,
        camera.eye,
        &requested,
        true,
        Method::Lmm(lmm).soft_reach(b),
        &EffectsOverride::default(),
    );
    let (closed, cut_out) = (plan.closed.clone(), plan.cut_objects.clone());
    let plan = plan.describe(&scene, Method::Lmm(lmm).soft_name());
    if args.json {
        // No triangles, no bounds and no light mesh, as in the text.
        let lattice = mesh.lattice.as_ref().ok().filter(|_| !b.is_empty());
        let objects: Vec<_> = scene
            .objects
            .iter()
            .enumerate()
            .map(|(k, o)| {
                json!({
                    "name": o.name,
                    "triangles": o.triangles.end - o.triangles.start,
                    "closed": closed[k],
                    "cut_out": cut_out[k],
                    "boundary_edges": o.closed.boundary_edges,
                    "bad_edges": o.closed.bad_edges,
                    "doubled_faces": o.closed.doubled_faces,
                })
            })
            .collect();
        let lights: Vec<_> = scene
            .lights
            .iter()
            .map(|l| {
                let spot = l.emission.spot().map(|s| {
                    let (inner, outer) = s.angles();
                    json!({"direction": s.axis().to_array(), "inner_deg": inner.to_degrees(), "outer_deg": outer.to_degrees()})
                });
                json!({"name": l.name, "position": l.emission.toward().is_none().then(|| l.position.to_array()), "intensity": l.intensity.to_array(), "spot": spot, "range": l.emission.range(), "directional": l.emission.toward().map(|t| (-t).to_array())})
            })
            .collect();
        let v = json!({
            "scene": args.scene,
            "triangles": scene.triangles.len(),
            "objects": objects,
            "lights": lights,
            "camera": {"eye": camera.eye.to_array(), "target": camera.target.to_array(), "up": camera.up.to_array(), "vfov_deg": camera.vfov_deg},
            "bounds": (!b.is_empty()).then(|| json!({"min": b.min.to_array(), "max": b.max.to_array()})),
            "suggested_cc": mesh.cc,
            "step": lattice.map(Lattice::h),
            "lattice_dims": lattice.map(Lattice::dims),
            "lattice_points": lattice.map(Lattice::points_total),
            "light_mesh_refused": mesh.lattice.as_ref().err().map(ToString::to_string),
            "plan": plan,
            "notes": notes,
        });
        writeln!(out, "{}", serde_json::to_string_pretty(&v)?)?;
        return Ok(());
    }
    writeln!(out, "scene    {}", args.scene.display())?;
    writeln!(out, "triangles {}", scene.triangles.len())?;
    let n_closed = closed.iter().filter(|&&c| c).count();
    writeln!(out, "objects  {} ({n_closed} closed)", scene.objects.len())?;
    for (k, o) in scene.objects.iter().enumerate() {
        let holes = if cut_out[k] {
            ", with cut-outs (alpha-masked holes)"
        } else {
            ""
        };
        let state = if closed[k] {
            "closed".to_string()
        } else if o.closed.is_closed() {
            format!("open: watertight{holes}")
        } else {
            format!(
                "open: {} boundary edges, {} bad edges, {} doubled faces{holes}",
                o.closed.boundary_edges, o.closed.bad_edges, o.closed.doubled_faces
            )
        };
        writeln!(
            out,
            "  {:<24} {:>8} triangles  {state}",
            o.name,
            o.triangles.end - o.triangles.start
        )?;
    }
    for l in &scene.lights {
        let reach = l.reach().map_or_else(String::new, |r| format!(", {r}"));
        // A directional light's position is never read: not shown.
        let at = if l.emission.toward().is_some() {
            String::new()
        } else {
            format!("position {}, ", l.position)
        };
        writeln!(
            out,
            "light    {}: {at}intensity {}{reach}",
            l.name, l.intensity
        )?;
    }
    writeln!(
        out,
        "camera   eye {} target {} up {} vfov {}",
        camera.eye, camera.target, camera.up, camera.vfov_deg
    )?;
    // No triangles, no bounds: and no light mesh to describe.
    if b.is_empty() {
        writeln!(out, "bounds   none (no triangles)")?;
    } else {
        writeln!(
            out,
            "bounds   {} .. {} (extent {})",
            b.min,
            b.max,
            b.extent()
        )?;
        describe_mesh(out, &mesh)?;
    }
    for line in plan {
        writeln!(out, "plan     {line}")?;
    }
    for n in notes {
        writeln!(out, "note     {n}")?;
    }
    Ok(())
}

fn describe_mesh(out: &mut impl Write, mesh: &MeshSuggestion) -> std::io::Result<()> {
    match &mesh.lattice {
        Ok(l) => {
            writeln!(out, "light mesh: CC = {} gives step h = {}", mesh.cc, l.h())?;
            let [nx, ny, nz] = l.dims();
            writeln!(
                out,
                "light mesh: {nx} x {ny} x {nz} light points, {} in all (render computes \
                 only those its shaded points need)",
                l.points_total()
            )?;
        }
        Err(e) => writeln!(
            out,
            "light mesh: CC = {} is refused by render: {e}",
            mesh.cc
        )?,
    }
    Ok(())
}

/// The light mesh `info` describes: the CC for the asked step (render's
/// default CC without one) and the lattice that CC gives, or why render
/// would refuse that CC.
struct MeshSuggestion {
    cc: u32,
    lattice: Result<Lattice, LmmError>,
}

/// Sides longer than this many times the side CC counts along get a note.
const ELONGATED: f32 = 10.0;

/// A note when the scene is far longer along Y or Z than along X, where CC
/// counts the lattice's steps (the paper's definition): a scene thin in X
/// gets a fine step for its size, and the light points a render computes
/// grow with its surfaces' area over h^2.
fn elongation_note(b: Aabb, lattice: &Lattice) -> Option<String> {
    let (ext, span) = (b.extent(), Lattice::cc_span(b));
    let axis = if ext.z > ext.y { 2 } else { 1 };
    let ratio = ext[axis] / span;
    let name = ["X", "Y", "Z"][axis];
    (ratio > ELONGATED).then(|| {
        format!(
            "the scene is {ratio:.0}x as long along {name} as along X, where CC counts the light \
         mesh's steps: {} steps along {name}; the light points a render computes grow with \
         the surfaces' area over h^2, so a lower --cc (or a longer --step) keeps it small",
            lattice.dims()[axis]
        )
    })
}

/// A `--step` whose CC render would refuse is an error; the default CC is
/// only reported as refused, since `info` still describes the scene.
fn suggest(b: Aabb, step: Option<f32>) -> Result<MeshSuggestion, String> {
    // The lattice as render makes it, through the same checks: the
    // parameters' own, then the lattice's (a step lost in f32 rounding, a
    // lattice too large), with render's default kI.
    let lattice_of = |cc: u32| {
        let params = LmmParams {
            cc,
            ..LmmParams::default()
        };
        params.validate()?;
        Lattice::new(b, cc, params.ki)
    };
    let Some(asked) = step else {
        let cc = LmmParams::default().cc;
        return Ok(MeshSuggestion {
            cc,
            lattice: lattice_of(cc),
        });
    };
    let cc = cc_for_step(Lattice::cc_span(b), asked)?;
    match lattice_of(cc) {
        Ok(l) => Ok(MeshSuggestion { cc, lattice: Ok(l) }),
        Err(e) => Err(format!(
            "--step {asked} gives CC = {cc}, which render refuses: {e}"
        )),
    }
}

/// The smallest CC whose step span / CC is at most `step`.
fn cc_for_step(span: f32, step: f32) -> Result<u32, String> {
    if !(step.is_finite() && step > 0.0) {
        return Err(format!("--step must be a positive length, got {step}"));
    }
    // A step written as span / CC divides back to a hair above CC in f32;
    // without the slack it would ask for CC + 1.
    let cc = (f64::from(span) / f64::from(step) * (1.0 - 1e-6))
        .ceil()
        .max(1.0);
    if cc > f64::from(u32::MAX) {
        return Err(format!(
            "--step {step} is too fine for this scene: it gives {cc:e} light points along \
             its {span} extent, beyond what --cc takes"
        ));
    }
    Ok(cc as u32)
}
