//! `postura bench cubes`: the cube-stacking benchmark of the paper (Sec. VI-A, Figs. 7–8)
//! on the shared instances, in the manifold and real-space formulations ([`crate::cubes`]).
//!
//! Each (instance file, formulation, Hessian update) prints one JSON line on stdout
//! ([`crate::cubes::BenchSummary`], DESIGN.md "File contracts"). Instances are solved one
//! after the other (honest timing: solve only, problem construction excluded); a progress
//! bar shows when stderr is a terminal; failed instances are listed on stderr.
//!
//! `--plot OUT.png` draws the paper's Fig. 8 (median iterations, total time and time per
//! iteration against n, plus the success rate) for the runs of this invocation and the
//! JSON lines of the `--from` files, one curve per (formulation, Hessian update, mode),
//! restricted to the updates of `--hessian` when it is given; with no `--instances`, it
//! only plots. IPOPT and SNOPT reference curves (issue 10's measurements, real-space
//! formulation, same instances) are drawn unless `--no-reference`. Text needs a TrueType font: `$POSTURA_FONT` or a
//! DejaVu/Liberation font of the system; without one the figure is drawn without text.

use crate::cubes::{self, BenchSummary, CubeSet, Formulation, InstanceOutcome};
use anyhow::{bail, Context};
use postura_sqp::{HessianMode, HessianUpdate, SqpSettings, SqpSolver};
use std::collections::BTreeMap;
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Arguments of `postura bench cubes`.
#[derive(Debug, clap::Args)]
pub struct CubesBenchArgs {
    /// Instance file(s) (../shared/bench/cubes/cubes_<n>.json); one JSON line per file,
    /// formulation and Hessian update.
    #[arg(long, num_args = 1..)]
    pub instances: Vec<PathBuf>,
    /// Formulation: manifold, real, or both.
    #[arg(long, default_value = "manifold", value_parser = parse_formulations)]
    pub formulation: FormulationChoice,
    /// Solve only the first K instances of each file.
    #[arg(long)]
    pub limit: Option<usize>,
    /// Quasi-Newton update of the main phase: bfgs, bfgs-self-scaled (the default), sr1,
    /// a comma-separated list, or all. When given, the plot shows these updates only.
    #[arg(long, value_parser = parse_hessians)]
    pub hessian: Option<HessianChoice>,
    /// Hessian approximation: grouped or individual.
    #[arg(long, default_value = "grouped", value_parser = parse_mode)]
    pub hessian_mode: HessianMode,
    /// Solve only these instances (0-based indices, comma-separated), e.g. to diagnose failures.
    #[arg(long, value_delimiter = ',')]
    pub only: Vec<usize>,
    /// Print the solver's per-iteration log of every solved instance on stderr (slows the
    /// solves: use with --only).
    #[arg(long)]
    pub log: bool,
    /// Override the solver's maximum number of main-phase iterations.
    #[arg(long)]
    pub max_iterations: Option<usize>,
    /// Scale of the initial quasi-Newton approximation (the solver's default is 1).
    #[arg(long, value_parser = parse_positive, allow_hyphen_values = true)]
    pub initial_hessian_scale: Option<f64>,
    /// Write every instance's final point here (one file, formulation and update only).
    /// Turn off the μ_min eigenvalue floor on the (positive definite) BFGS approximations
    /// (`SqpSettings::regularize_bfgs`): grouped BFGS then keeps an inverse factor by
    /// product-form updates and nothing is factorized per iteration.
    #[arg(long)]
    pub no_regularize_bfgs: bool,
    #[arg(long)]
    pub solutions: Option<PathBuf>,
    /// Draw Fig. 8 (iterations, total time, time per iteration and success against n) as a PNG.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// JSON-lines files of earlier runs to include in the plot.
    #[arg(long, num_args = 1..)]
    pub from: Vec<PathBuf>,
    /// Leave out the IPOPT / SNOPT reference curves (issue 10's measurements) from the plot.
    #[arg(long)]
    pub no_reference: bool,
}

/// The formulations to run.
#[derive(Debug, Clone)]
pub struct FormulationChoice(pub Vec<Formulation>);

/// The Hessian updates to run.
#[derive(Debug, Clone)]
pub struct HessianChoice(pub Vec<HessianUpdate>);

fn parse_formulations(s: &str) -> Result<FormulationChoice, String> {
    if s == "both" {
        return Ok(FormulationChoice(Formulation::ALL.to_vec()));
    }
    Formulation::parse(s)
        .map(|f| FormulationChoice(vec![f]))
        .ok_or_else(|| format!("unknown formulation '{s}' (manifold, real or both)"))
}

fn parse_hessians(s: &str) -> Result<HessianChoice, String> {
    if s == "all" {
        return Ok(HessianChoice(HessianUpdate::ALL.to_vec()));
    }
    s.split(',')
        .map(|p| {
            HessianUpdate::parse(p.trim()).ok_or_else(|| {
                format!("unknown Hessian update '{p}' (bfgs, bfgs-self-scaled, sr1 or all)")
            })
        })
        .collect::<Result<Vec<_>, _>>()
        .map(HessianChoice)
}

fn parse_positive(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(format!("expected a finite positive number, got '{s}'")),
    }
}

fn parse_mode(s: &str) -> Result<HessianMode, String> {
    HessianMode::parse(s)
        .ok_or_else(|| format!("unknown Hessian mode '{s}' (grouped or individual)"))
}

/// The solver settings of a benchmark run: the defaults with the chosen update, mode and
/// iteration limit, and no per-iteration log (for speed).
pub fn bench_settings(
    update: HessianUpdate,
    mode: HessianMode,
    max_iterations: Option<usize>,
) -> SqpSettings {
    let mut s = SqpSettings {
        hessian_update: update,
        hessian_mode: mode,
        record_log: false,
        ..SqpSettings::default()
    };
    if let Some(m) = max_iterations {
        s.max_iterations = m;
    }
    s
}

/// The instances to solve: `only` if given (checked against the file), else the first
/// `limit` (all by default).
pub fn select_instances(
    set: &CubeSet,
    only: &[usize],
    limit: Option<usize>,
) -> anyhow::Result<Vec<usize>> {
    if let Some(&bad) = only.iter().find(|&&i| i >= set.instances.len()) {
        bail!(
            "{}: --only {bad}: the file has {} instances",
            set.path.display(),
            set.instances.len()
        );
    }
    let all: Vec<usize> = if only.is_empty() {
        (0..set.instances.len()).collect()
    } else {
        only.to_vec()
    };
    Ok(all.into_iter().take(limit.unwrap_or(usize::MAX)).collect())
}

/// Solves the given instances of `set` one after the other with one solver (workspaces
/// reused), reporting progress and failures (and the per-iteration log when the settings
/// record it) on stderr.
pub fn run_set(
    set: &CubeSet,
    formulation: Formulation,
    settings: &SqpSettings,
    indices: &[usize],
) -> anyhow::Result<Vec<InstanceOutcome>> {
    let k = indices.len();
    let mut solver = SqpSolver::new(settings.clone());
    let bar = if std::io::stderr().is_terminal() {
        let b = indicatif::ProgressBar::new(k as u64);
        if let Ok(style) = indicatif::ProgressStyle::with_template(
            "{msg} [{bar:30}] {pos}/{len} {elapsed_precise} (eta {eta})",
        ) {
            b.set_style(style.progress_chars("=> "));
        }
        b.set_message(format!(
            "n={} {} {}",
            set.n_cubes,
            formulation,
            settings.hessian_update.as_str()
        ));
        Some(b)
    } else {
        None
    };
    let mut outcomes = Vec::with_capacity(k);
    for &index in indices {
        let (outcome, result) = cubes::solve_instance(set, index, formulation, &mut solver)
            .with_context(|| format!("{}: instance {index}", set.path.display()))?;
        if settings.record_log {
            let mut text = format!(
                "{}: instance {index} ({formulation}): iter phase cost violation rho step stationarity qp accepted\n",
                set.path.display()
            );
            for r in &result.log {
                text.push_str(&format!(
                    "{:4} {:?} {:.9e} {:.3e} {:.3e} {:.3e} {:.3e} {:?} {}\n",
                    r.iteration,
                    r.phase,
                    r.cost,
                    r.violation,
                    r.rho,
                    r.step_norm,
                    r.stationarity,
                    r.qp_status,
                    r.accepted
                ));
            }
            text.push_str(&format!("-> {} ({})", result.status, result.message));
            match &bar {
                Some(b) => b.println(text),
                None => eprintln!("{text}"),
            }
        }
        if !outcome.success {
            let line = format!(
                "{}: instance {index} ({formulation}, {}): {} after {} iterations, max violation {:.3e} ({}){}",
                set.path.display(),
                settings.hessian_update.as_str(),
                outcome.status,
                outcome.iterations,
                outcome.feasibility.max_violation,
                outcome.feasibility.worst,
                if result.message.is_empty() { String::new() } else { format!(": {}", result.message) }
            );
            match &bar {
                Some(b) => b.println(line),
                None => eprintln!("{line}"),
            }
        }
        outcomes.push(outcome);
        if let Some(b) = &bar {
            b.inc(1);
        }
    }
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    Ok(outcomes)
}

/// Writes the `--solutions` file: `{"instances": [...]}` in the instance file's order
/// (the order of the solved instances).
pub fn write_solutions(path: &Path, outcomes: &[InstanceOutcome]) -> anyhow::Result<()> {
    #[derive(serde::Serialize)]
    struct File {
        instances: Vec<cubes::SolutionRecord>,
    }
    let file = File {
        instances: outcomes
            .iter()
            .map(InstanceOutcome::solution_record)
            .collect(),
    };
    let text = serde_json::to_string(&file)?;
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
}

/// Reads benchmark JSON lines (blank lines ignored), naming the file and line of an error.
pub fn read_summaries(path: &Path) -> anyhow::Result<Vec<BenchSummary>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut out = Vec::new();
    for (k, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let s: BenchSummary = serde_json::from_str(line).with_context(|| {
            format!(
                "{}: line {}: not a benchmark summary",
                path.display(),
                k + 1
            )
        })?;
        out.push(s);
    }
    Ok(out)
}

/// Runs the benchmark.
pub fn run(args: &CubesBenchArgs) -> anyhow::Result<ExitCode> {
    if args.instances.is_empty() && (args.plot.is_none() || args.from.is_empty()) {
        bail!(
            "give --instances FILE (or --plot OUT.png --from RESULTS.jsonl to plot earlier runs)"
        );
    }
    let updates = match &args.hessian {
        Some(h) => h.0.clone(),
        None => vec![HessianUpdate::default()],
    };
    let runs = args.instances.len() * args.formulation.0.len() * updates.len();
    if args.solutions.is_some() && runs != 1 {
        bail!("--solutions needs exactly one instance file, one formulation and one Hessian update ({runs} runs requested)");
    }
    if args.limit == Some(0) {
        bail!("--limit must be at least 1");
    }
    let mut summaries = Vec::new();
    for path in &args.from {
        summaries.extend(read_summaries(path)?);
    }
    let stdout = std::io::stdout();
    for path in &args.instances {
        let set = CubeSet::from_path(path)?;
        let indices = select_instances(&set, &args.only, args.limit)?;
        for &formulation in &args.formulation.0 {
            for &update in &updates {
                let mut settings = bench_settings(update, args.hessian_mode, args.max_iterations);
                settings.record_log = args.log;
                if let Some(h) = args.initial_hessian_scale {
                    settings.initial_hessian_scale = h;
                }
                settings.regularize_bfgs = !args.no_regularize_bfgs;
                let outcomes = run_set(&set, formulation, &settings, &indices)?;
                let summary = cubes::summarize(set.n_cubes, formulation, &settings, &outcomes);
                {
                    let mut out = stdout.lock();
                    writeln!(out, "{}", serde_json::to_string(&summary)?)?;
                    out.flush()?;
                }
                if let Some(sol) = &args.solutions {
                    write_solutions(sol, &outcomes)?;
                }
                summaries.push(summary);
            }
        }
    }
    if let Some(plot) = &args.plot {
        if args.hessian.is_some() {
            summaries.retain(|s| updates.iter().any(|u| u.as_str() == s.hessian));
        }
        let text = plot_fig8(plot, &summaries, !args.no_reference)?;
        if !text {
            eprintln!(
                "note: no TrueType font found (set POSTURA_FONT to a .ttf file): {} has no text",
                plot.display()
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}

// ---------------------------------------------------------------------------------------
// Fig. 8.

/// A reference curve measured with another solver (issue 10), real-space formulation,
/// same instances, this machine class: (n, success %, median iterations, median time ms).
struct Reference {
    label: &'static str,
    points: &'static [(usize, f64, Option<f64>, f64)],
}

const REFERENCES: [Reference; 2] = [
    Reference {
        label: "IPOPT real (reference)",
        points: &[
            (2, 100.0, Some(26.0), 11.0),
            (3, 100.0, Some(34.0), 23.0),
            (4, 100.0, Some(44.0), 45.0),
            (5, 100.0, Some(47.0), 66.0),
            (6, 100.0, Some(57.0), 104.0),
            (7, 100.0, Some(69.0), 137.0),
        ],
    },
    Reference {
        label: "SNOPT real (reference)",
        points: &[
            (2, 98.0, None, 8.0),
            (3, 99.0, None, 29.0),
            (4, 99.0, None, 81.0),
            (5, 92.0, None, 152.0),
            (6, 94.0, None, 267.0),
            (7, 88.0, None, 467.0),
        ],
    },
];

/// One curve of the figure: per n, (iterations, total time ms, time/iteration ms, success %).
struct Curve {
    label: String,
    color: plotters::style::RGBColor,
    dashed: bool,
    thick: bool,
    points: Vec<(f64, [Option<f64>; 4])>,
}

fn curves(summaries: &[BenchSummary], reference: bool) -> Vec<Curve> {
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
    // References first, so that this solver's curves are drawn on top.
    if reference {
        let greens = [RGBColor(0, 150, 0), RGBColor(120, 120, 120)];
        for (r, color) in REFERENCES.iter().zip(greens) {
            out.push(Curve {
                label: r.label.to_string(),
                color,
                dashed: false,
                thick: true,
                points: r
                    .points
                    .iter()
                    .map(|&(n, succ, it, ms)| {
                        (n as f64, [it, Some(ms), it.map(|i| ms / i), Some(succ)])
                    })
                    .collect(),
            });
        }
    }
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
pub fn plot_fig8(path: &Path, summaries: &[BenchSummary], reference: bool) -> anyhow::Result<bool> {
    use plotters::prelude::*;
    let text = crate::plot::ensure_font();
    let curves = curves(summaries, reference);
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
