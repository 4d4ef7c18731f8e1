//! `postura bench postures`: the posture generator's evaluation of the paper (Sec. VI-B,
//! Fig. 9, Table I) on a humanoid; see [`postura_bench::bench_postures`] for how problems and
//! starting points are generated.
//!
//! For each number of contacts, `--problems K` feasible problems are generated (in
//! parallel; the first K kept candidates in candidate order), then each is solved from
//! every fraction with every Hessian option (in parallel over problems, `--threads`
//! workers; the solve wall time excludes problem construction). With `--json`, one JSON
//! line per (contacts, fraction, Hessian option) goes to stdout
//! ([`postura_bench::bench_postures::BenchSummary`]); otherwise a table. A progress bar shows on
//! stderr when it is a terminal. Results are deterministic for a seed (times aside).

use anyhow::{bail, Context};
use postura_bench::bench_postures::{
    generate_problems, plot_fig9, run_problems, summarize, table, write_records, BenchExport,
    BenchOptions, BenchRobot, CostChoice, Effectors, HessianOption, RunInfo, DEFAULT_ACTIVATION,
};
use postura_posture::EquilibriumForm;
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `postura bench postures`.
#[derive(Debug, clap::Args)]
pub struct BenchPosturesArgs {
    /// Robot URDF (a path, a path relative to <shared>/robots, or builtin:humanoid).
    #[arg(long)]
    pub robot: String,
    /// SRDF (reference posture half_sitting and disabled collision pairs); same lookup.
    #[arg(long)]
    pub srdf: Option<String>,
    /// Number(s) of contacts: 2 (feet), 3 (+ right gripper), 4 (+ left gripper); a
    /// comma-separated list runs each.
    #[arg(long, value_delimiter = ',', default_value = "2")]
    pub contacts: Vec<usize>,
    /// Feasible problems per number of contacts.
    #[arg(long, default_value_t = 100)]
    pub problems: usize,
    /// Fractions n of the starting points q0ⁿ = n·q0 + (1 − n)·q*.
    #[arg(long, value_delimiter = ',', default_value = "1.0,0.8,0.6,0.4,0.2")]
    pub fractions: Vec<f64>,
    /// Hessian options, comma-separated: UPDATE[:individual][@rho=V] (bfgs,
    /// bfgs-self-scaled, sr1; `:individual` for individual updates in restoration; `@rho=V`
    /// for a trust-region radius of V typical steps), `all` (the six), or a fallback chain
    /// A>B>… (a failed solve is solved again from the same start with the next; e.g. the
    /// posture generator's default `bfgs-self-scaled>bfgs-self-scaled@rho=1000`).
    #[arg(long, default_value = "bfgs", value_parser = parse_hessians)]
    pub hessian: HessianList,
    /// Blend the random configurations halfway with the reference posture.
    #[arg(long)]
    pub blend_half_sitting: bool,
    /// Seed of the random configurations.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Friction coefficient of the soles.
    #[arg(long, default_value_t = 0.7, value_parser = super::parse_nonnegative)]
    pub friction: f64,
    /// Self-collision activation distance (m): only pairs closer than this in the
    /// generating configuration are constrained; `inf` for every pair.
    #[arg(long, default_value_t = DEFAULT_ACTIVATION, value_parser = super::parse_nonnegative)]
    pub self_collision_activation: f64,
    /// Cost: posture (distance to the reference posture + force regularization) or none.
    #[arg(long, default_value = "posture", value_parser = parse_cost)]
    pub cost: CostChoice,
    /// Override the solver's main-phase iteration limit.
    #[arg(long)]
    pub max_iterations: Option<usize>,
    /// Leave the joint torques unbounded (no torque limits, eq. 3).
    #[arg(long)]
    pub no_torque_limits: bool,
    /// How the equilibrium (6) is written: auto (the default), geometric (Newton–Euler on
    /// the geometric layer from the contact wrenches) or inverse-statics (the base rows of
    /// the robot layer's inverse statics).
    #[arg(long, default_value = "auto", value_parser = parse_equilibrium)]
    pub equilibrium: EquilibriumForm,
    /// End-effector overrides (boxed: keeps the command enum small).
    #[command(flatten)]
    pub effectors: Box<EffectorArgs>,
    /// One JSON line per (contacts, fraction, Hessian option) on stdout.
    #[arg(long)]
    pub json: bool,
    /// Write the problems and starting points (JSON) for other solvers.
    #[arg(long)]
    pub export: Option<PathBuf>,
    /// Write every solve (JSON lines) here.
    #[arg(long)]
    pub records: Option<PathBuf>,
    /// Print the solver's per-iteration log (and final message) of the kept problem with this
    /// index, for every Hessian option and fraction, on stderr: to study a failure (Table I).
    #[arg(long)]
    pub trace: Option<usize>,
    /// Draw Fig. 9 (success rate and time against the initial distance) as a PNG.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Segments of the initial distance in the plot.
    #[arg(long, default_value_t = 20)]
    pub bins: usize,
}

/// Sole and gripper links, for a robot without a preset.
#[derive(Debug, Clone, clap::Args)]
pub struct EffectorArgs {
    /// Sole links LEFT,RIGHT (overrides the robot preset; needs --hands too).
    #[arg(long, value_delimiter = ',', requires = "hands")]
    pub feet: Vec<String>,
    /// Gripper links LEFT,RIGHT (overrides the robot preset; needs --feet too).
    #[arg(long, value_delimiter = ',', requires = "feet")]
    pub hands: Vec<String>,
    /// Sole centre in the foot link frame X,Y,Z (with --feet).
    #[arg(long, value_delimiter = ',')]
    pub foot_offset: Vec<f64>,
    /// Sole half extents A,B (with --feet).
    #[arg(long, value_delimiter = ',')]
    pub sole: Vec<f64>,
}

/// The Hessian options to run.
#[derive(Debug, Clone)]
pub struct HessianList(pub Vec<HessianOption>);

fn parse_hessians(s: &str) -> Result<HessianList, String> {
    HessianOption::parse_list(s).map(HessianList)
}

fn parse_equilibrium(s: &str) -> Result<EquilibriumForm, String> {
    match s {
        "auto" => Ok(EquilibriumForm::Auto),
        "geometric" => Ok(EquilibriumForm::GeometricLayer),
        "inverse-statics" => Ok(EquilibriumForm::InverseStatics),
        _ => Err(format!(
            "unknown equilibrium form '{s}' (auto, geometric, inverse-statics)"
        )),
    }
}

fn parse_cost(s: &str) -> Result<CostChoice, String> {
    CostChoice::parse(s).ok_or_else(|| format!("unknown cost '{s}' (posture, none)"))
}

/// A path as given if it exists, else relative to `<shared>/robots`.
fn resolve(p: &str) -> PathBuf {
    let given = PathBuf::from(p);
    if given.exists() || p.starts_with("builtin:") {
        return given;
    }
    match postura_bench::shared::shared_dir() {
        Some(d) if d.join("robots").join(p).exists() => d.join("robots").join(p),
        _ => given,
    }
}

/// Runs the benchmark.
pub fn run(args: &BenchPosturesArgs) -> anyhow::Result<ExitCode> {
    if args.problems == 0 {
        bail!("--problems must be at least 1");
    }
    if args.fractions.is_empty() {
        bail!("--fractions: give at least one fraction");
    }
    for &c in &args.contacts {
        if !(2..=4).contains(&c) {
            bail!("--contacts: 2, 3 or 4, got {c}");
        }
    }
    let threads = args.threads.unwrap_or_else(rayon::current_num_threads);
    if threads == 0 {
        bail!("--threads must be at least 1");
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .context("starting the worker threads")?;
    let source = resolve(&args.robot).to_string_lossy().into_owned();
    let srdf = args.srdf.as_deref().map(resolve);
    let effectors = if args.effectors.feet.is_empty() {
        None
    } else {
        if args.effectors.feet.len() != 2 || args.effectors.hands.len() != 2 {
            bail!("--feet and --hands take two links each: LEFT,RIGHT");
        }
        let v3 = |v: &[f64], name: &str| -> anyhow::Result<[f64; 3]> {
            match v {
                [] => Ok([0.0; 3]),
                [x, y, z] => Ok([*x, *y, *z]),
                _ => bail!("{name}: three numbers X,Y,Z"),
            }
        };
        let sole = match args.effectors.sole.as_slice() {
            [] => [0.1, 0.05],
            [a, b] => [*a, *b],
            _ => bail!("--sole: two numbers A,B"),
        };
        Some(Effectors {
            feet: [
                args.effectors.feet[0].clone(),
                args.effectors.feet[1].clone(),
            ],
            foot_offset: v3(&args.effectors.foot_offset, "--foot-offset")?,
            sole,
            hands: [
                args.effectors.hands[0].clone(),
                args.effectors.hands[1].clone(),
            ],
            hand_offset: [0.0; 3],
        })
    };
    let robot = BenchRobot::load(&source, srdf.as_deref(), effectors)
        .with_context(|| format!("loading {source}"))?;
    let opts = BenchOptions {
        seed: args.seed,
        blend_half_sitting: args.blend_half_sitting,
        friction: args.friction,
        self_collision_activation: args
            .self_collision_activation
            .is_finite()
            .then_some(args.self_collision_activation),
        cost: args.cost,
        max_iterations: args.max_iterations,
        trace: args.trace,
        torque_limits: !args.no_torque_limits,
        equilibrium: args.equilibrium,
        ..BenchOptions::default()
    };
    let info = RunInfo {
        robot: robot.name().to_string(),
        source: args.robot.clone(),
        blend_half_sitting: args.blend_half_sitting,
        seed: args.seed,
        threads,
        cost: args.cost.as_str().to_string(),
        self_collision_activation: opts.self_collision_activation,
    };
    let hessians = &args.hessian.0;
    let mut all_problems = Vec::new();
    let mut all_records = Vec::new();
    let mut summaries = Vec::new();
    let stdout = std::io::stdout();
    for &contacts in &args.contacts {
        let bar = super::progress::bar(
            args.problems as u64,
            format!("{} {contacts} contacts: generating", robot.name()),
        );
        let (problems, tried) = pool.install(|| {
            generate_problems(&robot, &opts, contacts, args.problems, &|k| {
                bar.set_position(k as u64)
            })
        })?;
        bar.finish_and_clear();
        eprintln!(
            "{} {contacts} contacts: {} feasible problems kept of {tried} candidates ({:.0}%)",
            robot.name(),
            problems.len(),
            100.0 * problems.len() as f64 / tried.max(1) as f64
        );
        if problems.len() < args.problems {
            eprintln!(
                "warning: only {} of the {} requested problems are feasible",
                problems.len(),
                args.problems
            );
        }
        let solves = problems.len() * args.fractions.len() * hessians.len();
        let bar = super::progress::bar(
            solves as u64,
            format!("{} {contacts} contacts: solving", robot.name()),
        );
        let records = pool.install(|| {
            run_problems(&robot, &opts, &problems, &args.fractions, hessians, &|| {
                bar.inc(1)
            })
        })?;
        bar.finish_and_clear();
        let s = summarize(&info, &records);
        if args.json {
            let mut out = stdout.lock();
            for x in &s {
                writeln!(out, "{}", serde_json::to_string(x)?)?;
            }
            out.flush()?;
        }
        summaries.extend(s);
        all_problems.extend(problems);
        all_records.extend(records);
    }
    if !args.json {
        println!(
            "{} ({}), {} thread(s), seed {}, {}cost {}:",
            robot.name(),
            args.robot,
            threads,
            args.seed,
            if args.blend_half_sitting {
                "half-sitting blend, "
            } else {
                ""
            },
            args.cost.as_str()
        );
        print!("{}", table(&summaries));
    }
    if let Some(path) = &args.export {
        BenchExport::new(&robot, &opts, &args.fractions, &all_problems)?
            .write(path)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    if let Some(path) = &args.records {
        write_records(path, &all_records).with_context(|| format!("writing {}", path.display()))?;
    }
    if let Some(path) = &args.plot {
        let title = format!(
            "{}: posture generation (Sec. VI-B, Fig. 9), {} problems per contacts{}",
            robot.name(),
            args.problems,
            if args.blend_half_sitting {
                ", half-sitting blend"
            } else {
                ""
            }
        );
        let text = plot_fig9(path, &title, &all_records, args.bins)?;
        if !text {
            eprintln!(
                "note: no TrueType font found (set POSTURA_FONT to a .ttf file): {} has no text",
                path.display()
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}
