//! Command-line interface: subcommands and their dispatch.

pub mod batch;
mod batch_line;
pub mod bench_check_postures;
pub mod bench_cubes;
pub mod bench_postures;
pub mod bench_qp;
pub mod nl;
pub mod progress;
pub mod render;
pub mod robot;
pub mod solve;

use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};
use std::path::Path;
use std::process::ExitCode;

/// Multi-contact posture generation on manifolds.
#[derive(Debug, Parser)]
#[command(name = "postura", version, about)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

/// Top-level subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Benchmarks on the shared instances.
    #[command(subcommand)]
    Bench(BenchCommand),
    /// Robot models: export, information, inverse statics.
    #[command(subcommand)]
    Robot(robot::RobotCommand),
    /// Solve an AMPL `.nl` model (AMPL solver conventions: writes STUB.sol).
    Nl(nl::NlArgs),
    /// Posture generation: solve a scenario (the built-in default when none is given).
    Solve(solve::SolveArgs),
    /// Draw a result: front, side and top views with forces, cones, CoM and support polygon.
    Render(render::RenderArgs),
}

/// `postura bench ...`
#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Dense QP solver on ../shared/bench/qp instances, against Clarabel.
    Qp(bench_qp::QpBenchArgs),
    /// Cube stacking (paper Sec. VI-A) on ../shared/bench/cubes instances.
    Cubes(bench_cubes::CubesBenchArgs),
    /// Posture generator evaluation (paper Sec. VI-B, Fig. 9, Table I) on a humanoid.
    Postures(bench_postures::BenchPosturesArgs),
    /// Another solver's answers to a `bench postures --export` file, checked with the
    /// verifier and summarized like `bench postures`.
    CheckPostures(bench_check_postures::CheckPosturesArgs),
}

/// Runs a parsed command line; the exit code says success (0) or failure.
pub fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        Command::Bench(BenchCommand::Qp(args)) => bench_qp::run(&args),
        Command::Bench(BenchCommand::Cubes(args)) => bench_cubes::run(&args),
        Command::Bench(BenchCommand::Postures(args)) => bench_postures::run(&args),
        Command::Bench(BenchCommand::CheckPostures(args)) => bench_check_postures::run(&args),
        Command::Robot(cmd) => robot::run(cmd),
        Command::Nl(args) => nl::run(&args),
        Command::Solve(args) => solve::run(&args),
        Command::Render(args) => render::run(&args),
    }
}

/// Parses the command line. Negative numbers are taken as option values (and then
/// refused by the option's parser with an "invalid value" message) rather than as
/// unknown flags.
pub fn parse_args() -> Cli {
    fn allow_negatives(cmd: clap::Command) -> clap::Command {
        let names: Vec<String> = cmd
            .get_subcommands()
            .map(|s| s.get_name().to_string())
            .collect();
        let mut cmd = cmd.allow_negative_numbers(true);
        for n in names {
            cmd = cmd.mut_subcommand(n, allow_negatives);
        }
        cmd
    }
    let matches = allow_negatives(Cli::command()).get_matches();
    Cli::from_arg_matches(&matches).unwrap_or_else(|e| e.exit())
}

/// The names of the top-level subcommands (AMPL mode applies only without one).
pub fn subcommand_names() -> Vec<String> {
    Cli::command()
        .get_subcommands()
        .map(|s| s.get_name().to_string())
        .chain(["help".to_string()])
        .collect()
}

/// A finite number ≥ 0 (clap value parser).
pub fn parse_nonnegative(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v >= 0.0 && !v.is_nan() => Ok(v),
        _ => Err("expected a number >= 0".into()),
    }
}

/// Writes `text` to `path` through a temporary file in the same folder and a rename, so
/// a failed write leaves no half-written file.
pub fn write_atomic(path: &Path, text: &str) -> std::io::Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => std::path::PathBuf::from("."),
    };
    let name = path
        .file_name()
        .map_or("out".into(), |n| n.to_string_lossy().into_owned());
    let tmp = dir.join(format!(".{name}.tmp-{}", std::process::id()));
    let r = std::fs::write(&tmp, text).and_then(|()| std::fs::rename(&tmp, path));
    if r.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    r
}

/// True when two paths name the same existing file.
pub fn same_file(a: &Path, b: &Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(x), Ok(y)) => x == y,
        _ => false,
    }
}
