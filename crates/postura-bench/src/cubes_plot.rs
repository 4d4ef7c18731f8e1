//! Fig. 8 of the paper from cube-stacking benchmark summaries: iterations, total time, time
//! per iteration and success against the number of cubes, one curve per solver, formulation
//! and Hessian option. Peers (e.g. IPOPT) appear when their summaries, measured in the same
//! run, are given in the same JSON-line format.

use crate::cubes::BenchSummary;
use anyhow::bail;
use std::collections::BTreeMap;
use std::path::Path;

/// One curve of the figure: per n, (iterations, total time ms, time/iteration ms, success %).
struct Curve {
    label: String,
    color: plotters::style::RGBColor,
    dashed: bool,
    thick: bool,
    points: Vec<(f64, [Option<f64>; 4])>,
}

fn curves(summaries: &[BenchSummary]) -> Vec<Curve> {
    use plotters::style::RGBColor;
    // Runs with another initial Hessian scale are separate curves (the scale is part of the
    // mode label).
    let mut groups: BTreeMap<(String, String, String, String), Vec<&BenchSummary>> =
        BTreeMap::new();
    for s in summaries {
        let mut mode = s.hessian_mode.clone();
        if s.initial_hessian_scale != 1.0 {
            mode.push_str(&format!(" H0 = {}", s.initial_hessian_scale));
        }
        if !s.regularize_bfgs {
            mode.push_str(" no floor");
        }
        groups
            .entry((
                s.solver.clone(),
                s.formulation.clone(),
                s.hessian.clone(),
                mode,
            ))
            .or_default()
            .push(s);
    }
    let reds = [
        RGBColor(220, 30, 30),
        RGBColor(240, 140, 0),
        RGBColor(160, 0, 120),
    ];
    let blues = [
        RGBColor(30, 60, 220),
        RGBColor(0, 160, 200),
        RGBColor(90, 0, 200),
    ];
    let (mut nr, mut nb) = (0, 0);
    let mut out = Vec::new();
    for ((solver, formulation, hessian, mode), mut runs) in groups {
        runs.sort_by_key(|s| s.n_cubes);
        // The last run for each n wins (later lines replace earlier ones).
        let mut by_n: BTreeMap<usize, &BenchSummary> = BTreeMap::new();
        for r in runs {
            by_n.insert(r.n_cubes, r);
        }
        let manifold = formulation == "manifold";
        let color = if manifold {
            nr += 1;
            reds[(nr - 1) % reds.len()]
        } else {
            nb += 1;
            blues[(nb - 1) % blues.len()]
        };
        let mut label = format!("{solver} {formulation}");
        if !hessian.is_empty() {
            label.push_str(&format!(" {hessian}"));
        }
        if !mode.is_empty() && mode != "grouped" {
            label.push_str(&format!(" {mode}"));
        }
        let finite = |v: f64| v.is_finite().then_some(v);
        out.push(Curve {
            label,
            color,
            dashed: !manifold,
            thick: false,
            points: by_n
                .values()
                .map(|s| {
                    (
                        s.n_cubes as f64,
                        [
                            finite(s.median_iterations),
                            finite(s.median_time_s * 1e3),
                            finite(s.median_time_per_iteration_s * 1e3),
                            finite(s.success_rate * 100.0),
                        ],
                    )
                })
                .collect(),
        });
    }
    out
}

/// Draws Fig. 8 into `path` (PNG, 1600 × 1100); returns whether text could be drawn.
pub fn plot_fig8(path: &Path, summaries: &[BenchSummary]) -> anyhow::Result<bool> {
    use plotters::prelude::*;
    let text = crate::plot::ensure_font();
    let curves = curves(summaries);
    if curves.iter().all(|c| c.points.is_empty()) {
        bail!("nothing to plot: no benchmark summaries");
    }
    let draw_err = |e: &dyn std::fmt::Display| anyhow::anyhow!("drawing {}: {e}", path.display());
    let root = BitMapBackend::new(path, (1600, 1100)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| draw_err(&e))?;
    let (title_area, body) = root.split_vertically(if text { 50 } else { 10 });
    if text {
        let mut updates: Vec<&str> = summaries.iter().map(|s| s.hessian.as_str()).collect();
        updates.sort_unstable();
        updates.dedup();
        let title = match updates.as_slice() {
            [one] if !one.is_empty() => format!(
                "Cube stacking (Sec. VI-A, Fig. 8), Hessian update {one}: medians over successful instances"
            ),
            _ => "Cube stacking (Sec. VI-A, Fig. 8): medians over successful instances".to_string(),
        };
        title_area
            .titled(&title, ("sans-serif", 28))
            .map_err(|e| draw_err(&e))?;
    }
    let panels = body.split_evenly((2, 2));
    // (title, log scale)
    let specs = [
        ("median iterations", false),
        ("median total time [ms] (log)", true),
        ("median time per iteration [ms] (log)", true),
        ("success rate [%]", false),
    ];
    let (nmin, nmax) = curves
        .iter()
        .flat_map(|c| c.points.iter().map(|p| p.0))
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), n| {
            (a.min(n), b.max(n))
        });
    for (k, (area, (title, log))) in panels.iter().zip(specs).enumerate() {
        let tr = |v: f64| if log { v.log10() } else { v };
        let values: Vec<f64> = curves
            .iter()
            .flat_map(|c| c.points.iter().filter_map(move |p| p.1[k]))
            .filter(|v| v.is_finite() && (!log || *v > 0.0))
            .map(tr)
            .collect();
        let (mut lo, mut hi) = values
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                (a.min(*v), b.max(*v))
            });
        if !lo.is_finite() {
            (lo, hi) = (0.0, 1.0);
        }
        if !log && k == 0 {
            lo = 0.0;
        }
        if k == 3 {
            hi = 100.0;
        }
        let pad = ((hi - lo) * 0.08).max(if log { 0.1 } else { 1.0 });
        let (lo, hi) = (if !log && k == 0 { 0.0 } else { lo - pad }, hi + pad);
        let mut builder = ChartBuilder::on(area);
        builder.margin(15);
        if text {
            builder
                .caption(title, ("sans-serif", 22))
                .x_label_area_size(40)
                .y_label_area_size(60);
        }
        let mut chart = builder
            .build_cartesian_2d((nmin - 0.3)..(nmax + 0.3), lo..hi)
            .map_err(|e| draw_err(&e))?;
        if text {
            let fmt = |v: &f64| {
                if log {
                    let x = 10f64.powf(*v);
                    if x >= 10.0 {
                        format!("{x:.0}")
                    } else if x >= 1.0 {
                        format!("{x:.1}")
                    } else {
                        format!("{x:.2}")
                    }
                } else {
                    format!("{v:.0}")
                }
            };
            chart
                .configure_mesh()
                .x_desc("number of cubes n")
                .x_labels((nmax - nmin) as usize + 1)
                .x_label_formatter(&|v| format!("{v:.0}"))
                .y_label_formatter(&fmt)
                .label_style(("sans-serif", 16))
                .draw()
                .map_err(|e| draw_err(&e))?;
        }
        for c in &curves {
            let pts: Vec<(f64, f64)> = c
                .points
                .iter()
                .filter_map(|(n, v)| v[k].filter(|x| !log || *x > 0.0).map(|x| (*n, tr(x))))
                .collect();
            if pts.is_empty() {
                continue;
            }
            let style = ShapeStyle {
                color: c.color.to_rgba(),
                filled: true,
                stroke_width: if c.thick { 4 } else { 2 },
            };
            let series = if c.dashed {
                chart.draw_series(DashedLineSeries::new(pts.clone(), 10, 6, style))
            } else {
                chart.draw_series(LineSeries::new(pts.clone(), style))
            }
            .map_err(|e| draw_err(&e))?;
            if text && k == 1 {
                let color = c.color;
                series.label(c.label.clone()).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(3))
                });
            }
            chart
                .draw_series(pts.iter().map(|p| Circle::new(*p, 4, style)))
                .map_err(|e| draw_err(&e))?;
        }
        if text && k == 1 {
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperLeft)
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font(("sans-serif", 15))
                .draw()
                .map_err(|e| draw_err(&e))?;
        }
    }
    root.present().map_err(|e| draw_err(&e))?;
    Ok(text)
}
