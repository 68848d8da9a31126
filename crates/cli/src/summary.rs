use std::io::Write;
use std::time::Duration;

use lightmesh_core::templates::Origin;
use serde_json::{json, Value};
use shading::pipeline::RenderReport;

fn secs(d: Duration) -> f64 {
    d.as_secs_f64()
}

pub fn print(out: &mut dyn Write, r: &RenderReport) -> std::io::Result<()> {
    let c = &r.counters;
    let v = &c.visibility;
    let t = &r.times;
    if let Some(path) = &r.out {
        writeln!(
            out,
            "wrote {} ({}x{}, {} spp, method {})",
            path.display(),
            r.width,
            r.height,
            r.spp,
            r.method
        )?;
    }
    writeln!(
        out,
        "scene    {}: {} triangles, {} objects ({} closed), {} lights",
        r.scene.display(),
        r.triangles,
        r.objects,
        r.closed_objects,
        r.lights
    )?;
    for note in &r.notes {
        writeln!(out, "note     {note}")?;
    }
    for line in &r.plan {
        writeln!(out, "plan     {line}")?;
    }
    let structure = if r.accel.kind == "bvh" {
        format!("{} nodes", r.accel.nodes)
    } else {
        format!(
            "{:?}: {} cells, {} subgrids",
            r.accel.resolution, r.accel.cells, r.accel.subgrids
        )
    };
    writeln!(
        out,
        "accel    {} {structure}, {} refs, {} light tables, {} light-bin refs, {:.1} MiB",
        r.accel.kind,
        r.accel.references,
        r.accel.target_tables,
        r.accel.light_bin_references,
        r.accel.memory_bytes as f64 / (1 << 20) as f64
    )?;
    writeln!(
        out,
        "time     load {:.3}s  build {:.3}s  setup {:.3}s  render {:.3}s  write {:.3}s  ({} threads)",
        secs(t.load),
        secs(t.build),
        secs(t.setup),
        secs(t.render),
        secs(t.write),
        r.threads
    )?;
    let render_s = secs(t.render).max(1e-9);
    writeln!(
        out,
        "rays     primary {}  shadow {}  reflection {}  ({:.2} M queries/s of the render{})",
        c.primary_rays,
        v.shadow_rays,
        c.reflection_rays,
        (c.primary_rays + v.shadow_rays + c.reflection_rays + v.short_rays + v.parity_segments)
            as f64
            / render_s
            / 1e6,
        if v.short_rays + v.parity_segments > 0 {
            ", with LMM's short rays and parity segments"
        } else {
            ""
        }
    )?;
    if v.short_rays + v.parity_segments + v.lit_classes + v.sets > 0 {
        writeln!(
        out,
            "lmm      short rays {}  parity segments {}  classes by a seen light {}  empty-set fallbacks {}  open fallbacks {}  surface fallbacks {}  ambiguous parity {}  mean set size {:.2}",
            v.short_rays,
            v.parity_segments,
            v.lit_classes,
            v.empty_set_fallbacks,
            v.open_fallbacks,
            v.surface_fallbacks,
            v.ambiguous_parity,
            mean_set(v)
        )?;
    }
    if let Some(origin) = &r.template {
        let (how, path) = match origin {
            Origin::Loaded { path } => ("loaded", path),
            Origin::Generated { written } => ("generated", written),
            Origin::Unwritten { path, .. } => ("generated in memory, not written to", path),
        };
        writeln!(
        out,
            "template {how} {}; boundary-first shortcuts {} (of {} sets), tests saved {}; sets from cell masks {}",
            path.display(),
            v.bf_shortcuts,
            v.sets,
            v.bf_tests_saved,
            v.sets_from_masks
        )?;
    }
    if let Some(m) = &r.light_mesh {
        writeln!(
            out,
            "mesh     light points {} total, {} initialised ({:.3} %), {} classified; {:.1} MiB {}",
            m.points_total,
            m.points_initialised,
            100.0 * m.points_initialised as f64 / m.points_total.max(1) as f64,
            m.points_classified,
            (m.memory_bytes + m.ct_grid_bytes) as f64 / (1 << 20) as f64,
            if m.dense {
                "dense".to_string()
            } else {
                format!("in {} bricks", m.bricks_allocated)
            }
        )?;
    }
    if let Some(m) = r.peak_memory_bytes {
        writeln!(out, "memory   peak {:.1} MiB", m as f64 / (1 << 20) as f64)?;
    }
    Ok(())
}

fn mean_set(v: &lightmesh_core::Counters) -> f64 {
    v.set_size_sum as f64 / v.sets.max(1) as f64
}

pub fn json(r: &RenderReport) -> Value {
    let c = &r.counters;
    let v = &c.visibility;
    let t = &r.times;
    json!({
        "scene": r.scene,
        "out": r.out,
        "width": r.width,
        "height": r.height,
        "spp": r.spp,
        "method": r.method,
        "triangles": r.triangles,
        "objects": r.objects,
        "closed_objects": r.closed_objects,
        "lights": r.lights,
        "notes": r.notes,
        "accel": {
            "kind": r.accel.kind,
            "resolution": r.accel.resolution,
            "cells": r.accel.cells,
            "subgrids": r.accel.subgrids,
            "nodes": r.accel.nodes,
            "references": r.accel.references,
            "light_tables": r.accel.target_tables,
            "light_bin_references": r.accel.light_bin_references,
            "memory_bytes": r.accel.memory_bytes,
        },
        "times_s": {
            "load": secs(t.load),
            "build": secs(t.build),
            "setup": secs(t.setup),
            "render": secs(t.render),
            "write": secs(t.write),
        },
        "rays": {
            "primary": c.primary_rays,
            "shadow": v.shadow_rays,
            "reflection": c.reflection_rays,
            "short": v.short_rays,
            "parity_segments": v.parity_segments,
        },
        "lights_culled": c.lights_culled,
        "lights_unoccludable": c.lights_unoccludable,
        "plan": r.plan,
        "empty_set_fallbacks": v.empty_set_fallbacks,
        "open_fallbacks": v.open_fallbacks,
        "surface_fallbacks": v.surface_fallbacks,
        "ambiguous_parity": v.ambiguous_parity,
        "lit_classes": v.lit_classes,
        "mean_set_size": mean_set(v),
        "sets": v.sets,
        "bf_shortcuts": v.bf_shortcuts,
        "bf_tests_saved": v.bf_tests_saved,
        "sets_from_masks": v.sets_from_masks,
        "template": r.template.as_ref().map(|o| match o {
            Origin::Loaded { path } => json!({ "file": path, "generated": false }),
            Origin::Generated { written } => json!({ "file": written, "generated": true }),
            Origin::Unwritten { path, error } => {
                json!({ "file": path, "generated": true, "written": false, "error": error })
            }
        }),
        "light_mesh": r.light_mesh.map(|m| json!({
            "points_total": m.points_total,
            "points_initialised": m.points_initialised,
            "points_classified": m.points_classified,
            "bricks_allocated": m.bricks_allocated,
            "dense": m.dense,
            "memory_bytes": m.memory_bytes,
            "ct_grid_bytes": m.ct_grid_bytes,
        })),
        "threads": r.threads,
        "peak_memory_bytes": r.peak_memory_bytes,
    })
}
