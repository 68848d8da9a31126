//! SVG plots of the study (plotters, SVG backend only): time against
//! penumbra error with one curve per knob and the Pareto front, and Monte
//! Carlo noise against samples beside LMM's error.

use std::path::Path;

use plotters::prelude::*;

use super::data::Row;
use super::study::{Kind, FIXED_R, GRID, LOCAL_VIS, MC, NS, RT};
use super::SceneResult;

/// A written plot, relative to the output directory.
#[derive(Clone, Debug)]
pub struct Plot {
    pub scene: String,
    pub title: String,
    pub file: String,
}

/// Tableau 20: ten hues, each dark then light, so up to 20 series get
/// distinct colours.
const COLOURS: [RGBColor; 20] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
    RGBColor(174, 199, 232),
    RGBColor(255, 187, 120),
    RGBColor(152, 223, 138),
    RGBColor(255, 152, 150),
    RGBColor(197, 176, 213),
    RGBColor(196, 156, 148),
    RGBColor(247, 182, 210),
    RGBColor(199, 199, 199),
    RGBColor(219, 219, 141),
    RGBColor(158, 218, 229),
];

/// The log axes' light grid lines are drawn in the background colour: at
/// every mantissa they crowd the plot into grey bands.
const LIGHT_LINE: RGBColor = WHITE;

/// Tick labels at mantissas 1, 2 and 5 only (log axes tick every mantissa),
/// with as many decimals as the value needs and no float noise.
fn tick(v: &f64) -> String {
    let exp = v.abs().log10().floor();
    let mantissa = v.abs() / 10f64.powf(exp);
    if ![1.0, 2.0, 5.0].iter().any(|m| (mantissa - m).abs() < 1e-6) {
        return String::new();
    }
    let digits = (-exp).clamp(0.0, 6.0) as usize;
    format!("{v:.digits$}")
}

/// Errors of exactly 0 cannot sit on a log axis: they are drawn here.
const FLOOR: f64 = 1e-4;

struct Series {
    name: String,
    /// Joined by a line (ordered knob values) or points only.
    line: bool,
    points: Vec<(f64, f64)>,
}

pub fn write_plots(out: &Path, scenes: &[SceneResult]) -> anyhow::Result<Vec<Plot>> {
    let mut plots = Vec::new();
    for s in scenes {
        let file = format!("{}-time-vs-error.svg", s.name);
        let title = format!("{}: render time vs penumbra visibility RMSE", s.name);
        time_vs_error(&out.join(&file), &title, &s.rows)?;
        plots.push(Plot {
            scene: s.name.clone(),
            title,
            file,
        });
        let file = format!("{}-mc-noise.svg", s.name);
        let title = format!("{}: MC noise vs samples, and LMM's error", s.name);
        mc_noise(&out.join(&file), &title, &s.rows)?;
        plots.push(Plot {
            scene: s.name.clone(),
            title,
            file,
        });
    }
    Ok(plots)
}

fn point(r: &Row) -> (f64, f64) {
    (r.time_s().max(1e-6), r.vis_pen_rmse().max(FLOOR))
}

fn sweep_series(rows: &[Row]) -> Vec<Series> {
    let mut out = Vec::new();
    let in_sweep = |name: &'static str| rows.iter().filter(move |r| r.sweep == name);
    let mut kis: Vec<f32> = in_sweep(GRID)
        .filter_map(|r| match r.kind {
            Kind::Lmm(p) => Some(p.ki),
            _ => None,
        })
        .collect();
    kis.sort_by(f32::total_cmp);
    kis.dedup();
    for ki in kis {
        let mut pts: Vec<(u32, (f64, f64))> = in_sweep(GRID)
            .filter_map(|r| match r.kind {
                Kind::Lmm(p) if p.ki == ki => Some((p.cc, point(r))),
                _ => None,
            })
            .collect();
        pts.sort_by_key(|p| p.0);
        out.push(Series {
            name: format!("CC 50..400, kI {ki} (ct)"),
            line: true,
            points: pts.into_iter().map(|p| p.1).collect(),
        });
    }
    let ordered = |sweep: &'static str, key: fn(&Row) -> Option<u32>| -> Vec<(f64, f64)> {
        let mut pts: Vec<(u32, (f64, f64))> = in_sweep(sweep)
            .filter_map(|r| key(r).map(|k| (k, point(r))))
            .collect();
        pts.sort_by_key(|p| p.0);
        pts.into_iter().map(|p| p.1).collect()
    };
    let cc = |r: &Row| match r.kind {
        Kind::Lmm(p) => Some(p.cc),
        _ => None,
    };
    let ns = |r: &Row| match r.kind {
        Kind::Lmm(p) if p.templates => Some(p.ns),
        _ => None,
    };
    let spp = |r: &Row| match r.kind {
        Kind::Mc { samples } => Some(samples),
        _ => None,
    };
    out.push(Series {
        name: "CC at the default r (kI = 2 CC/100)".into(),
        line: true,
        points: ordered(FIXED_R, cc),
    });
    out.push(Series {
        name: "ns 1..16 (default otherwise)".into(),
        line: true,
        points: ordered(NS, ns),
    });
    out.push(Series {
        name: "templates off".into(),
        line: false,
        points: in_sweep(NS)
            .filter(|r| matches!(r.kind, Kind::Lmm(p) if !p.templates))
            .map(point)
            .collect(),
    });
    for r in in_sweep(LOCAL_VIS) {
        out.push(Series {
            name: format!("local vis {}", r.label),
            line: false,
            points: vec![point(r)],
        });
    }
    out.push(Series {
        name: "MC area lights, spp 1..256 (vs MC ref)".into(),
        line: true,
        points: ordered(MC, spp),
    });
    out.push(Series {
        name: "RT (vs lmm-limit)".into(),
        line: false,
        points: in_sweep(RT).map(point).collect(),
    });
    out.retain(|s| !s.points.is_empty());
    out
}

/// The points no other point beats in both time and error, by time.
pub fn pareto(points: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let mut sorted = points.to_vec();
    sorted.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    let mut front: Vec<(f64, f64)> = Vec::new();
    for p in sorted {
        if front.last().is_none_or(|q| p.1 < q.1) {
            front.push(p);
        }
    }
    front
}

fn range(values: impl Iterator<Item = f64>) -> std::ops::Range<f64> {
    let (lo, hi) = values.fold((f64::INFINITY, 0.0f64), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    if !lo.is_finite() {
        return 0.1..1.0;
    }
    (lo / 1.5)..(hi * 1.5).max(lo * 2.0)
}

fn time_vs_error(path: &Path, title: &str, rows: &[Row]) -> anyhow::Result<()> {
    let series = sweep_series(rows);
    let all: Vec<(f64, f64)> = series.iter().flat_map(|s| s.points.clone()).collect();
    let xr = range(all.iter().map(|p| p.0));
    let yr = range(all.iter().map(|p| p.1));
    let root = SVGBackend::new(path, (900, 620)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(xr.log_scale(), yr.log_scale())?;
    chart
        .configure_mesh()
        .x_desc("median time: visibility setup + render (s)")
        .y_desc("visibility RMSE in the penumbra")
        .x_label_formatter(&tick)
        .y_label_formatter(&tick)
        .light_line_style(LIGHT_LINE)
        .draw()?;
    for (i, s) in series.iter().enumerate() {
        let colour = COLOURS[i % COLOURS.len()];
        if s.line {
            chart.draw_series(LineSeries::new(s.points.clone(), colour.stroke_width(2)))?;
        }
        let marker = usize::from(!s.line);
        chart
            .draw_series(s.points.iter().map(|&p| marker_at(p, marker, colour)))?
            .label(s.name.clone())
            .legend(move |(x, y)| marker_at_px((x + 8, y), marker, colour));
    }
    let front = pareto(&all);
    chart
        .draw_series(LineSeries::new(front.clone(), BLACK.stroke_width(1)))?
        .label("Pareto front (all runs)")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], BLACK));
    chart.draw_series(
        front
            .iter()
            .map(|&p| Circle::new(p, 8, BLACK.stroke_width(1))),
    )?;
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 12))
        .draw()?;
    root.present()?;
    Ok(())
}

/// Filled circles on the knob curves, filled triangles for single
/// configurations.
fn marker_at<DB: DrawingBackend>(
    p: (f64, f64),
    kind: usize,
    colour: RGBColor,
) -> DynElement<'static, DB, (f64, f64)> {
    if kind == 0 {
        Circle::new(p, 4, colour.filled()).into_dyn()
    } else {
        TriangleMarker::new(p, 6, colour.filled()).into_dyn()
    }
}

fn marker_at_px<DB: DrawingBackend>(
    p: (i32, i32),
    kind: usize,
    colour: RGBColor,
) -> DynElement<'static, DB, (i32, i32)> {
    if kind == 0 {
        Circle::new(p, 4, colour.filled()).into_dyn()
    } else {
        TriangleMarker::new(p, 6, colour.filled()).into_dyn()
    }
}

fn mc_noise(path: &Path, title: &str, rows: &[Row]) -> anyhow::Result<()> {
    let mut mc: Vec<(f64, f64)> = rows
        .iter()
        .filter_map(|r| match r.kind {
            Kind::Mc { samples } => Some((f64::from(samples), r.vis_pen_rmse().max(FLOOR))),
            _ => None,
        })
        .collect();
    mc.sort_by(|a, b| a.0.total_cmp(&b.0));
    let lmm: Option<f64> = rows
        .iter()
        .find(|r| r.config == super::study::config_id(&Kind::Lmm(super::study::default_params())))
        .map(|r| r.vis_pen_rmse().max(FLOOR));
    let xr = range(mc.iter().map(|p| p.0));
    let yr = range(mc.iter().map(|p| p.1).chain(lmm));
    let root = SVGBackend::new(path, (760, 500)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(xr.clone().log_scale(), yr.log_scale())?;
    chart
        .configure_mesh()
        .x_desc("MC samples per light per pixel")
        .y_desc("visibility RMSE in the penumbra")
        .x_label_formatter(&tick)
        .y_label_formatter(&tick)
        .light_line_style(LIGHT_LINE)
        .draw()?;
    chart
        .draw_series(LineSeries::new(mc.clone(), COLOURS[0].stroke_width(2)))?
        .label("MC noise: vs the converged MC reference")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], COLOURS[0]));
    chart.draw_series(mc.iter().map(|&p| Circle::new(p, 4, COLOURS[0].filled())))?;
    if let Some(e) = lmm {
        chart
            .draw_series(LineSeries::new(
                vec![(xr.start, e), (xr.end, e)],
                COLOURS[3].stroke_width(2),
            ))?
            .label("LMM default: vs its lmm-limit reference")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], COLOURS[3]));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::pareto;

    #[test]
    fn the_pareto_front_keeps_exactly_the_undominated_points() {
        let pts = [(1.0, 5.0), (2.0, 3.0), (3.0, 4.0), (4.0, 1.0), (2.5, 3.0)];
        // Brute force: p is on the front when no q is at least as good in
        // both and better in one.
        let mut expected: Vec<(f64, f64)> = pts
            .iter()
            .copied()
            .filter(|p| {
                !pts.iter()
                    .any(|q| q.0 <= p.0 && q.1 <= p.1 && (q.0 < p.0 || q.1 < p.1))
            })
            .collect();
        expected.sort_by(|a, b| a.0.total_cmp(&b.0));
        assert_eq!(pareto(&pts), expected);
    }
}
