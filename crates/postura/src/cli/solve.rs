//! `postura solve [SCENARIO.toml] [--out RESULT.json]`: the posture generator.
//!
//! Without a scenario, solves the built-in default (the built-in humanoid on both feet
//! with a hand on a wall). Exit codes: 0 converged, 1 the solver failed (status and
//! message printed, the result file still written), 2 bad input (scenario errors name
//! the file, line and field).
use postura_posture::{
    load_scenario, parse_scenario, PostureSpec, ScenarioOptions, DEFAULT_SCENARIO,
};
use postura_sqp::{HessianMode, HessianUpdate};
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `postura solve`.
#[derive(Debug, clap::Args)]
pub struct SolveArgs {
    /// Scenario file (TOML); the built-in default scenario when absent.
    pub scenario: Option<PathBuf>,
    /// Write the result JSON here (docs/formats.md, "Posture result").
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
    /// Solve this many times (rebuilding the problem each time) and report the median
    /// solve time: the posture benchmark (use a release build).
    #[arg(long, default_value_t = 1)]
    pub repeats: usize,
    /// Print the per-iteration log.
    #[arg(long)]
    pub verbose: bool,
}

fn bad_input(msg: impl std::fmt::Display) -> anyhow::Result<ExitCode> {
    eprintln!("error: {msg}");
    Ok(ExitCode::from(2))
}

/// Runs `postura solve`.
pub fn run(args: &SolveArgs) -> anyhow::Result<ExitCode> {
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
    // Command-line overrides apply to the primary settings and to every fallback.
    if let Some(h) = &args.hessian {
        match HessianUpdate::parse(h) {
            Some(u) => {
                for s in spec.settings.attempts_mut() {
                    s.hessian_update = u;
                    s.restoration_hessian_update = u;
                }
            }
            None => {
                return bad_input(format!(
                    "--hessian: unknown update '{h}' (bfgs, bfgs-self-scaled, sr1)"
                ))
            }
        }
    }
    if let Some(h) = &args.hessian_mode {
        match HessianMode::parse(h) {
            Some(m) => {
                for s in spec.settings.attempts_mut() {
                    s.hessian_mode = m;
                }
            }
            None => {
                return bad_input(format!(
                    "--hessian-mode: unknown mode '{h}' (grouped, individual)"
                ))
            }
        }
    }
    if let Some(n) = args.max_iterations {
        for s in spec.settings.attempts_mut() {
            s.max_iterations = n;
        }
    }
    let repeats = args.repeats.max(1);
    let mut solver = None;
    let mut times = Vec::with_capacity(repeats);
    let mut last = None;
    for _ in 0..repeats {
        let mut problem = match spec.clone().build() {
            Ok(p) => p,
            Err(e) => return bad_input(e),
        };
        let solver = solver.get_or_insert_with(|| problem.fallback_solver());
        let (sol, raw) = problem.solve_with_fallback(solver);
        times.push(sol.solve_time_s);
        last = Some((sol, raw));
    }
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
    let json = sol.to_json();
    if let Some(out) = &args.out {
        super::write_atomic(out, &(serde_json::to_string_pretty(&json)? + "\n"))
            .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", out.display()))?;
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&json)?);
    } else {
        print!("{}", sol.summary());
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
    Ok(if sol.status.is_converged() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}
