//! One row per (scene, sweep, configuration): what was run, what it cost and
//! how far it is from its reference; written as CSV and JSON from one list
//! of fields so the two files never disagree.

use std::path::Path;

use anyhow::Context;
use serde_json::{json, Map, Value};
use shading::metrics::Metrics;

use super::measure::{Errors, Measured};
use super::study::{config_id, Kind, Spec};

/// A measured configuration, as written to `runs.csv` / `runs.json`.
#[derive(Clone, Debug)]
pub struct Row {
    pub scene: String,
    pub sweep: &'static str,
    pub config: String,
    pub label: String,
    pub kind: Kind,
    /// The interpolation radius r (LMM) or light radius R (MC), scene units.
    pub radius: Option<f32>,
    pub measured: Measured,
    pub reference: String,
    pub penumbra_pixels: usize,
    pub errors: Errors,
    /// A second reference (MC and RT against the `lmm-limit` default, RT
    /// also against the MC reference): id and penumbra visibility RMSE.
    pub alt: Vec<(String, f64)>,
}

impl Row {
    pub fn new(
        scene: &str,
        spec: &Spec,
        radius: Option<f32>,
        measured: Measured,
        reference: String,
        penumbra_pixels: usize,
        errors: Errors,
    ) -> Self {
        Row {
            scene: scene.to_string(),
            sweep: spec.sweep,
            config: config_id(&spec.kind),
            label: spec.label.clone(),
            kind: spec.kind,
            radius,
            measured,
            reference,
            penumbra_pixels,
            errors,
            alt: Vec::new(),
        }
    }

    pub fn time_s(&self) -> f64 {
        self.measured.time_s()
    }

    pub fn vis_pen_rmse(&self) -> f64 {
        self.errors.vis_penumbra_rmse()
    }

    pub fn light_mesh_bytes(&self) -> Option<u64> {
        self.measured.light_mesh.map(|s| s.memory_bytes)
    }

    /// Every field in column order.
    pub fn fields(&self) -> Vec<(String, Value)> {
        let m = &self.measured;
        let c = &m.counters;
        let v = &c.visibility;
        let mut f: Vec<(String, Value)> = Vec::new();
        let mut put = |k: &str, val: Value| f.push((k.to_string(), val));
        put("scene", json!(self.scene));
        put("sweep", json!(self.sweep));
        put("config", json!(self.config));
        put("label", json!(self.label));
        for (k, val) in kind_fields(&self.kind) {
            put(k, val);
        }
        put("radius", json!(self.radius));
        put("width", json!(m.frame.width));
        put("height", json!(m.frame.height));
        put("runs", json!(m.times_s.len()));
        put("time_s", json!(m.time_s()));
        put("time_min_s", json!(m.times_s.first()));
        put("time_max_s", json!(m.times_s.last()));
        put("load_s", json!(m.load_s));
        put("build_s", json!(m.build_s));
        put("template_s", json!(m.template_s));
        put("vis_setup_s", json!(m.vis_setup_s));
        put("render_s", json!(m.render_s));
        put("primary_rays", json!(c.primary_rays));
        put("reflection_rays", json!(c.reflection_rays));
        put("shadow_rays", json!(v.shadow_rays));
        put("short_rays", json!(v.short_rays));
        put("parity_segments", json!(v.parity_segments));
        put("empty_set_fallbacks", json!(v.empty_set_fallbacks));
        put("open_fallbacks", json!(v.open_fallbacks));
        put("surface_fallbacks", json!(v.surface_fallbacks));
        put("sets", json!(v.sets));
        put("set_size_sum", json!(v.set_size_sum));
        put("bf_tests_saved", json!(v.bf_tests_saved));
        put("bf_shortcuts", json!(v.bf_shortcuts));
        let lm = m.light_mesh;
        put("light_points_total", json!(lm.map(|s| s.points_total)));
        put(
            "light_points_initialised",
            json!(lm.map(|s| s.points_initialised)),
        );
        put("light_mesh_bytes", json!(lm.map(|s| s.memory_bytes)));
        put("ct_grid_bytes", json!(lm.map(|s| s.ct_grid_bytes)));
        put("process_peak_rss_bytes", json!(m.peak_rss_bytes));
        put("reference", json!(self.reference));
        put("penumbra_pixels", json!(self.penumbra_pixels));
        let e = &self.errors;
        metric_fields(&mut f, "vis_whole", Some(&e.vis_whole));
        metric_fields(&mut f, "vis_penumbra", e.vis_penumbra.as_ref());
        metric_fields(&mut f, "img_whole", Some(&e.img_whole));
        metric_fields(&mut f, "img_penumbra", e.img_penumbra.as_ref());
        for (i, (id, rmse)) in self.alt.iter().enumerate() {
            f.push((format!("alt{i}_reference"), json!(id)));
            f.push((format!("alt{i}_vis_penumbra_rmse"), json!(rmse)));
        }
        f
    }
}

fn kind_fields(kind: &Kind) -> Vec<(&'static str, Value)> {
    let (method, p, samples) = match kind {
        Kind::Rt => ("rt", None, None),
        Kind::Lmm(p) => ("lmm", Some(p), None),
        Kind::Mc { samples } => ("mc-area", None, Some(*samples)),
    };
    vec![
        ("method", json!(method)),
        ("cc", json!(p.map(|p| p.cc))),
        ("ki", json!(p.map(|p| p.ki))),
        ("local_vis", json!(p.map(|p| p.local_vis.name()))),
        ("templates", json!(p.map(|p| p.templates))),
        ("ns", json!(p.filter(|p| p.templates).map(|p| p.ns))),
        (
            "boundary_first",
            json!(p.map(|p| p.boundary_first_active())),
        ),
        (
            "boundary_cut",
            json!(p
                .filter(|p| p.boundary_first_active())
                .map(|p| p.boundary_cut)),
        ),
        ("samples", json!(samples)),
    ]
}

fn metric_fields(f: &mut Vec<(String, Value)>, prefix: &str, m: Option<&Metrics>) {
    let get = |g: fn(&Metrics) -> f64| m.map(g).map_or(Value::Null, finite_or_string);
    f.push((format!("{prefix}_rmse"), get(|m| m.rmse)));
    f.push((format!("{prefix}_psnr_db"), get(|m| m.psnr_db)));
    f.push((format!("{prefix}_max"), get(|m| m.max_abs)));
    f.push((format!("{prefix}_p99"), get(|m| m.p99_abs)));
    f.push((format!("{prefix}_mean"), get(|m| m.mean_abs)));
    f.push((format!("{prefix}_ssim"), json!(m.and_then(|m| m.ssim))));
}

/// JSON has no infinity: an identical pair's PSNR is written as "inf".
fn finite_or_string(x: f64) -> Value {
    if x.is_finite() {
        json!(x)
    } else {
        json!(format!("{x}"))
    }
}

/// Writes `runs.csv` and `runs.json` into `dir`.
pub fn write_runs(dir: &Path, rows: &[Row]) -> anyhow::Result<()> {
    let mut csv = String::new();
    let header: Vec<String> = rows
        .iter()
        .map(|r| r.fields())
        .max_by_key(|f| f.len())
        .map(|f| f.into_iter().map(|(k, _)| k).collect())
        .unwrap_or_default();
    csv.push_str(&header.join(","));
    csv.push('\n');
    let mut objects = Vec::new();
    for r in rows {
        let fields = r.fields();
        let map: Map<String, Value> = fields.iter().cloned().collect();
        let cells: Vec<String> = header
            .iter()
            .map(|k| map.get(k).map_or(String::new(), csv_cell))
            .collect();
        csv.push_str(&cells.join(","));
        csv.push('\n');
        objects.push(Value::Object(map));
    }
    let csv_path = dir.join("runs.csv");
    std::fs::write(&csv_path, csv).with_context(|| format!("{}", csv_path.display()))?;
    let json_path = dir.join("runs.json");
    let text = serde_json::to_string_pretty(&Value::Array(objects))?;
    std::fs::write(&json_path, text).with_context(|| format!("{}", json_path.display()))?;
    Ok(())
}

fn csv_cell(v: &Value) -> String {
    match v {
        Value::Null => String::new(),
        Value::String(s) if s.contains([',', '"', '\n']) => {
            format!("\"{}\"", s.replace('"', "\"\""))
        }
        Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}
