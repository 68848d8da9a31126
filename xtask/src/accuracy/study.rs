//! What the study measures: the sweeps around the default LMM settings, the
//! Monte Carlo area-light sweep and the references each run is judged by.
//!
//! Design: one knob at a time around the default (the full Cartesian product
//! of CC, kI, ns, templates and local visibility is thousands of renders,
//! most of them answering no question), plus the CC x kI grid with `ct`,
//! which is the softness/density plane the paper's tables walk. A
//! configuration that belongs to several sweeps is measured once and listed
//! in each.

use lightmesh_core::{LmmParams, LocalVisibility};

/// The knobs and sample counts of one study.
#[derive(Clone, Debug)]
pub struct Study {
    /// Image width and height (square images).
    pub size: u32,
    /// Samples per pixel of every render, whatever the scene file says.
    pub spp: u32,
    /// Timed renders per configuration; the median is reported.
    pub runs: usize,
    pub grid_cc: Vec<u32>,
    pub grid_ki: Vec<f32>,
    /// CC values of the fixed-radius sweep: kI scales with CC so that
    /// r = kI * h stays the default's, and all share one reference.
    pub fixed_r_cc: Vec<u32>,
    pub ns: Vec<u32>,
    /// Also run `ot` + boundary-first with the other boundary rule than
    /// the shipped default's (the half-space cut layer counted as boundary
    /// or not).
    pub boundary_cut_both: bool,
    pub mc_samples: Vec<u32>,
    /// Samples per shaded point of every `lmm-limit` reference.
    pub limit_samples: u32,
    /// Samples per light per shaded point of the `mc-area` reference.
    pub mc_ref_samples: u32,
    /// Calibration of the light radius R: multiples of r tried, and the
    /// samples per light of each trial.
    pub calib_factors: Vec<f32>,
    pub calib_samples: u32,
}

impl Study {
    /// The full study (`cargo xtask accuracy`).
    pub fn full() -> Self {
        Study {
            size: 256,
            spp: 1,
            runs: 3,
            grid_cc: vec![50, 100, 200, 400],
            grid_ki: vec![1.1, 2.0, 3.0],
            fixed_r_cc: vec![50, 200, 400],
            ns: vec![1, 2, 4, 8, 16],
            boundary_cut_both: true,
            mc_samples: vec![1, 4, 16, 64, 256],
            limit_samples: 1024,
            mc_ref_samples: 4096,
            // r * 2^(k/2), k = -2 ..= 10: 0.5 r to 32 r.
            calib_factors: (-2..=10).map(|k| 2f32.powf(k as f32 / 2.0)).collect(),
            calib_samples: 128,
        }
    }

    /// A few configurations on tiny images, one run each: the smoke test.
    pub fn quick() -> Self {
        Study {
            size: 64,
            spp: 1,
            runs: 1,
            grid_cc: vec![50, 100],
            grid_ki: vec![2.0],
            fixed_r_cc: vec![],
            ns: vec![1, 4, 16],
            boundary_cut_both: false,
            mc_samples: vec![4, 16, 64],
            limit_samples: 256,
            mc_ref_samples: 1024,
            calib_factors: vec![1.0, 2.0, 4.0, 8.0, 16.0],
            calib_samples: 32,
        }
    }
}

/// The shipped defaults every sweep moves one knob away from.
pub fn default_params() -> LmmParams {
    LmmParams::default()
}

/// How a run's visibility is computed. MC runs get their light radius from
/// the calibration, so it is not part of the spec.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Kind {
    Rt,
    Lmm(LmmParams),
    Mc { samples: u32 },
}

/// One configuration of one sweep.
#[derive(Clone, Debug)]
pub struct Spec {
    pub sweep: &'static str,
    pub label: String,
    pub kind: Kind,
}

/// Sweep names, as they appear in the data and the plots.
pub const GRID: &str = "cc-ki";
pub const FIXED_R: &str = "fixed-r";
pub const NS: &str = "ns";
pub const LOCAL_VIS: &str = "local-vis";
pub const MC: &str = "mc";
pub const RT: &str = "rt";

/// Every configuration of the study, sweep by sweep.
pub fn specs(study: &Study) -> Vec<Spec> {
    let d = default_params();
    let mut out = Vec::new();
    for &ki in &study.grid_ki {
        for &cc in &study.grid_cc {
            let p = LmmParams { cc, ki, ..d };
            out.push(lmm(GRID, format!("CC {cc}, kI {ki}"), p));
        }
    }
    for &cc in &study.fixed_r_cc {
        let ki = d.ki * cc as f32 / d.cc as f32;
        let p = LmmParams { cc, ki, ..d };
        out.push(lmm(FIXED_R, format!("CC {cc}, kI {ki}"), p));
    }
    out.push(lmm(
        FIXED_R,
        format!("CC {}, kI {}", d.cc, d.ki),
        LmmParams { ..d },
    ));
    out.push(lmm(
        NS,
        "templates off".into(),
        LmmParams {
            templates: false,
            ..d
        },
    ));
    for &ns in &study.ns {
        out.push(lmm(NS, format!("ns {ns}"), LmmParams { ns, ..d }));
    }
    out.extend(local_vis_specs(study, d));
    for &samples in &study.mc_samples {
        out.push(Spec {
            sweep: MC,
            // Samples per light per shaded point, not per pixel.
            label: format!("MC {samples} per light"),
            kind: Kind::Mc { samples },
        });
    }
    out.push(Spec {
        sweep: RT,
        label: "RT (hard shadows)".into(),
        kind: Kind::Rt,
    });
    out
}

fn local_vis_specs(study: &Study, d: LmmParams) -> Vec<Spec> {
    let with = |local_vis, boundary_first, boundary_cut| LmmParams {
        local_vis,
        boundary_first,
        boundary_cut,
        ..d
    };
    let mut out = vec![
        lmm(
            LOCAL_VIS,
            "none".into(),
            with(LocalVisibility::None, false, d.boundary_cut),
        ),
        lmm(LOCAL_VIS, "ct".into(), d),
        lmm(
            LOCAL_VIS,
            "ot".into(),
            with(LocalVisibility::Ot, false, d.boundary_cut),
        ),
        lmm(
            LOCAL_VIS,
            format!("ot+b, {} (default)", boundary_rule(d.boundary_cut)),
            with(LocalVisibility::Ot, true, d.boundary_cut),
        ),
    ];
    if study.boundary_cut_both {
        out.push(lmm(
            LOCAL_VIS,
            format!("ot+b, {}", boundary_rule(!d.boundary_cut)),
            with(LocalVisibility::Ot, true, !d.boundary_cut),
        ));
    }
    out
}

/// What boundary-first tests first, for labels.
pub fn boundary_rule(cut: bool) -> &'static str {
    if cut {
        "with the cut layer"
    } else {
        "outer layer only"
    }
}

fn lmm(sweep: &'static str, label: String, p: LmmParams) -> Spec {
    Spec {
        sweep,
        label,
        kind: Kind::Lmm(p),
    }
}

/// A stable identifier of a configuration (file names, the `config`
/// column); equal for equal configurations in different sweeps.
pub fn config_id(kind: &Kind) -> String {
    match kind {
        Kind::Rt => "rt".into(),
        Kind::Mc { samples } => format!("mc-n{samples}"),
        Kind::Lmm(p) => {
            let t = if p.templates {
                format!("ns{}", p.ns)
            } else {
                "notpl".into()
            };
            let b = match (p.boundary_first_active(), p.boundary_cut) {
                (false, _) => "",
                (true, true) => "-b",
                (true, false) => "-bouter",
            };
            format!("lmm-cc{}-ki{}-{}-{t}{b}", p.cc, p.ki, p.local_vis)
        }
    }
}

/// The reference a run is judged by.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Reference {
    /// LMM's continuous limit at this CC and kI (same r).
    Limit { cc: u32, ki: f32, samples: u32 },
    /// Monte Carlo sphere lights of this radius.
    Mc { radius: f32, samples: u32 },
}

impl Reference {
    pub fn id(&self) -> String {
        match self {
            Reference::Limit { cc, ki, samples } => format!("limit-cc{cc}-ki{ki}-n{samples}"),
            Reference::Mc { radius, samples } => format!("mc-R{radius:.4}-n{samples}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_are_unique_per_configuration_and_shared_across_sweeps() {
        let specs = specs(&Study::full());
        let mut seen = std::collections::HashMap::new();
        for s in &specs {
            let id = config_id(&s.kind);
            if let Some(prev) = seen.insert(id.clone(), s.kind) {
                assert_eq!(prev, s.kind, "{id} names two configurations");
            }
        }
        // The default appears in the grid, the fixed-r, ns and local-vis sweeps.
        let d = config_id(&Kind::Lmm(default_params()));
        let n = specs.iter().filter(|s| config_id(&s.kind) == d).count();
        assert_eq!(n, 4);
    }

    #[test]
    fn the_fixed_radius_sweep_keeps_r() {
        let d = default_params();
        for s in specs(&Study::full()).iter().filter(|s| s.sweep == FIXED_R) {
            let Kind::Lmm(p) = s.kind else {
                panic!("fixed-r holds LMM runs only")
            };
            let r = p.ki / p.cc as f32;
            assert!((r - d.ki / d.cc as f32).abs() < 1e-6, "{}", s.label);
        }
    }
}
