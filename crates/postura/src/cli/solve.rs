//! `postura solve [SCENARIO.toml] [--out RESULT.json]`: the posture generator.
//!
//! Without a scenario, solves the built-in default (the built-in humanoid on both feet
//! with a hand on a wall). Every solution is checked by the independent verifier
//! ([`postura_posture::verify`]): the summary says "verified" or lists the checks that
//! fail, and the result JSON carries the report under `"verification"` (docs/formats.md).
//! Exit codes: 0 converged and verified, 1 the solver failed or the solution does not
//! verify (status, message and failed checks printed, the result file still written),
//! 2 bad input (scenario errors name the file, line and field).
//!
//! With `--batch PROBLEMS.jsonl --out RESULTS.jsonl`, solves many problems in parallel
//! ([`super::batch`]).
use postura_posture::{
    load_scenario, parse_scenario, verify, PostureSpec, ScenarioOptions, VerifyTolerances,
    DEFAULT_SCENARIO,
};
use postura_sqp::{HessianMode, HessianUpdate};
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `postura solve`.
#[derive(Debug, clap::Args)]
pub struct SolveArgs {
    /// Scenario file (TOML); the built-in default scenario when absent.
    pub scenario: Option<PathBuf>,
    /// Write the result JSON here (docs/formats.md, "Posture result"), with the verification report.
    #[arg(long, short)]
    pub out: Option<PathBuf>,
    /// Root folder for relative robot paths (default: $POSTURA_ROBOTS, else <shared>/robots).
    #[arg(long)]
    pub robots: Option<PathBuf>,
    /// Print the result JSON on stdout instead of the summary.
    #[arg(long)]
    pub json: bool,
    /// Quasi-Newton update: bfgs, bfgs-self-scaled, sr1 (overrides the scenario).
    #[arg(long)]
    pub hessian: Option<String>,
    /// Hessian mode: grouped, individual (overrides the scenario).
    #[arg(long)]
    pub hessian_mode: Option<String>,
    /// Maximum iterations (overrides the scenario).
    #[arg(long)]
    pub max_iterations: Option<usize>,
    /// Maximum iterations of one restoration phase (overrides the scenario's
    /// `max_restoration_iterations`): a small budget makes the solves that are going to
    /// fail stop early (the batch benchmark's fast settings use 50).
    #[arg(long)]
    pub max_restoration_iterations: Option<usize>,
    /// Stop a restoration phase as failed when its violation φ gained less than 10% over
    /// this many iterations (overrides the scenario's `restoration_stall_window`; 0: never).
    #[arg(long)]
    pub restoration_stall: Option<usize>,
    /// Solve once: no retry with the fallback settings after a failure (the scenario's
    /// `[[solver.fallback]]`, by default one wide-trust-region retry).
    #[arg(long)]
    pub no_retry: bool,
    /// Solve this many times (rebuilding the problem each time) and report the median
    /// solve time: the posture benchmark (use a release build).
    #[arg(long, default_value_t = 1)]
    pub repeats: usize,
    /// Print the per-iteration log.
    #[arg(long)]
    pub verbose: bool,
    /// Keep the path of the solve in the result: `trace`, the robots and free objects at
    /// the start and after every accepted step (the viewer steps through it).
    #[arg(long)]
    pub trace: bool,
    /// Solve every problem of this JSON-lines file (docs/formats.md, "Batch problems"),
    /// in parallel, writing one result line each to --out as soon as it is solved; a rerun
    /// skips the problems already there.
    #[arg(long)]
    pub batch: Option<PathBuf>,
    /// Threads of a batch (default: one per core).
    #[arg(long)]
    pub jobs: Option<usize>,
}

fn bad_input(msg: impl std::fmt::Display) -> anyhow::Result<ExitCode> {
    eprintln!("error: {msg}");
    Ok(ExitCode::from(2))
}

/// The command line's settings overrides, applied to the primary settings and to every
/// fallback.
fn apply_overrides(args: &SolveArgs, spec: &mut PostureSpec) -> Result<(), String> {
    if let Some(h) = &args.hessian {
        let u = HessianUpdate::parse(h).ok_or_else(|| {
            format!("--hessian: unknown update '{h}' (bfgs, bfgs-self-scaled, sr1)")
        })?;
        for s in spec.settings.attempts_mut() {
            s.hessian_update = u;
            s.restoration_hessian_update = u;
        }
    }
    if let Some(h) = &args.hessian_mode {
        let m = HessianMode::parse(h)
            .ok_or_else(|| format!("--hessian-mode: unknown mode '{h}' (grouped, individual)"))?;
        for s in spec.settings.attempts_mut() {
            s.hessian_mode = m;
        }
    }
    if let Some(n) = args.max_iterations {
        for s in spec.settings.attempts_mut() {
            s.max_iterations = n;
        }
    }
    if let Some(n) = args.max_restoration_iterations {
        for s in spec.settings.attempts_mut() {
            s.max_restoration_iterations = n;
        }
    }
    if let Some(n) = args.restoration_stall {
        for s in spec.settings.attempts_mut() {
            s.restoration_stall_window = n;
        }
    }
    if args.no_retry {
        spec.settings.fallbacks.clear();
    }
    if args.trace {
        for s in spec.settings.attempts_mut() {
            s.record_iterates = true;
        }
    }
    Ok(())
}

/// Runs `postura solve --batch`.
fn run_batch(args: &SolveArgs, batch: &std::path::Path) -> anyhow::Result<ExitCode> {
    if args.scenario.is_some() || args.json || args.repeats != 1 || args.verbose {
        return bad_input("--batch takes no scenario, --json, --repeats or --verbose (the scenarios are in the problem file)");
    }
    let Some(out) = &args.out else {
        return bad_input("--batch needs --out RESULTS.jsonl");
    };
    if args.jobs == Some(0) {
        return bad_input("--jobs: at least 1");
    }
    let opts = ScenarioOptions::resolve(args.robots.clone());
    super::batch::run(batch, out, args.jobs, &opts, &|spec| {
        apply_overrides(args, spec)
    })
}

/// Runs `postura solve`.
pub fn run(args: &SolveArgs) -> anyhow::Result<ExitCode> {
    if let Some(batch) = &args.batch {
        return run_batch(args, batch);
    }
    if let (Some(out), Some(scn)) = (&args.out, &args.scenario) {
        if super::same_file(out, scn) {
            return bad_input(format!(
                "--out {} is the input scenario: refusing to overwrite it",
                out.display()
            ));
        }
    }
    if let Some(out) = &args.out {
        if out.is_dir() {
            return bad_input(format!(
                "--out {} is a directory, not a file",
                out.display()
            ));
        }
    }
    if let Some(scn) = &args.scenario {
        if scn.is_dir() {
            return bad_input(format!(
                "{} is a directory, not a scenario file",
                scn.display()
            ));
        }
    }
    let opts = ScenarioOptions::resolve(args.robots.clone());
    let parsed = match &args.scenario {
        Some(p) => load_scenario(p, &opts),
        None => parse_scenario(DEFAULT_SCENARIO, "<built-in default scenario>", &opts),
    };
    let mut spec: PostureSpec = match parsed {
        Ok(s) => s,
        Err(e) => return bad_input(e),
    };
    for r in &spec.robots {
        let skipped = r.collision.iter().flat_map(|c| c.skipped());
        for w in r.model.warnings().iter().chain(skipped) {
            eprintln!("warning: robot '{}': {w}", r.name);
        }
    }
    if let Err(e) = apply_overrides(args, &mut spec) {
        return bad_input(e);
    }
    let repeats = args.repeats.max(1);
    let mut solver = None;
    let mut times = Vec::with_capacity(repeats);
    let mut last = None;
    let bar = if repeats > 1 {
        super::progress::bar(repeats as u64, "solving")
    } else {
        indicatif::ProgressBar::hidden()
    };
    for _ in 0..repeats {
        bar.inc(1);
        let mut problem = match spec.clone().build() {
            Ok(p) => p,
            Err(e) => return bad_input(e),
        };
        let solver = solver.get_or_insert_with(|| problem.fallback_solver());
        let (sol, raw) = problem.solve_with_fallback(solver);
        times.push(sol.solve_time_s);
        last = Some((sol, raw));
    }
    bar.finish_and_clear();
    let (sol, raw) = last.expect("at least one solve");
    if args.verbose {
        for r in &raw.log {
            eprintln!("{r}");
        }
        eprintln!("stats: {:?}", raw.stats);
        if let Ok(p) = spec.clone().build() {
            let pr = p.problem();
            eprintln!(
                "problem: {} variables (tangent {}), {} constraint rows",
                pr.variables().len(),
                postura_manifold::Manifold::tangent_size(pr.manifold()),
                pr.constraint_rows()
            );
            for (name, rows) in pr.constraint_blocks() {
                eprintln!("  {name}: {} rows", rows.len());
            }
        }
    }
    let report = verify(&sol, &VerifyTolerances::default());
    let mut json = sol.to_json();
    json["verification"] = report.to_json();
    if let Some(out) = &args.out {
        super::write_atomic(out, &(serde_json::to_string_pretty(&json)? + "\n"))
            .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", out.display()))?;
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&json)?);
    } else {
        print!("{}", sol.summary());
        print!("{}", report.summary());
    }
    if repeats > 1 {
        times.sort_by(f64::total_cmp);
        let med = times[times.len() / 2];
        println!(
            "median solve time over {repeats} runs: {:.2} ms (min {:.2} ms, max {:.2} ms)",
            med * 1e3,
            times[0] * 1e3,
            times[times.len() - 1] * 1e3
        );
    }
    if args.json && !report.passed() {
        eprint!("{}", report.summary());
    }
    Ok(if sol.status.is_converged() && report.passed() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}
