//! `postura bench cubes`: the cube-stacking benchmark of the paper (Sec. VI-A, Figs. 7–8)
//! on the shared instances, in the manifold and real-space formulations ([`postura_bench::cubes`]).
//!
//! Each (instance file, formulation, Hessian update) prints one JSON line on stdout
//! ([`postura_bench::cubes::BenchSummary`], docs/formats.md). Instances are solved one
//! after the other (honest timing: solve only, problem construction excluded); a progress
//! bar shows when stderr is a terminal; failed instances are listed on stderr.
//!
//! `--plot OUT.png` draws the paper's Fig. 8 (median iterations, total time and time per
//! iteration against n, plus the success rate) for the runs of this invocation and the
//! JSON lines of the `--from` files, one curve per (formulation, Hessian update, mode),
//! restricted to the updates of `--hessian` when it is given; with no `--instances`, it
//! only plots. A peer's curves (e.g. IPOPT, from the repository's peer benchmark script run
//! on the same instances) are drawn from its JSON lines given with `--from`. Text needs a
//! TrueType font: `$POSTURA_FONT` or a
//! DejaVu/Liberation font of the system; without one the figure is drawn without text.

use anyhow::{bail, Context};
use postura_bench::cubes::{self, BenchSummary, CubeSet, Formulation, InstanceOutcome};
use postura_sqp::{HessianMode, HessianUpdate, SqpSettings, SqpSolver};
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
    /// Turn off the μ_min eigenvalue floor on the (positive definite) BFGS approximations
    /// (`SqpSettings::regularize_bfgs`): grouped BFGS then keeps an inverse factor by
    /// product-form updates and nothing is factorized per iteration.
    #[arg(long)]
    pub no_regularize_bfgs: bool,
    /// The floor applies up to this many tangent variables
    /// (`SqpSettings::regularize_bfgs_max_size`, default the solver's: 150).
    #[arg(long)]
    pub regularize_bfgs_max_size: Option<usize>,
    /// Write every instance's final point here (one file, formulation and update only).
    #[arg(long)]
    pub solutions: Option<PathBuf>,
    /// Draw Fig. 8 (iterations, total time, time per iteration and success against n) as a PNG.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// JSON-lines files of earlier runs to include in the plot.
    #[arg(long, num_args = 1..)]
    pub from: Vec<PathBuf>,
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
                if let Some(v) = args.regularize_bfgs_max_size {
                    settings.regularize_bfgs_max_size = v;
                }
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
        let text = postura_bench::cubes_plot::plot_fig8(plot, &summaries)?;
        if !text {
            eprintln!(
                "note: no TrueType font found (set POSTURA_FONT to a .ttf file): {} has no text",
                plot.display()
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}
