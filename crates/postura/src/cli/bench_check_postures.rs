//! `postura bench check-postures`: another solver's answers to the problems of a
//! `bench postures --export` file, checked with this program's verifier, so that a success
//! means the same for every solver of a comparison: the solver says it converged and the
//! verifier (default tolerances) passes its point.
//!
//! The records are JSON lines in the layout of `bench postures --records`
//! (docs/formats.md, "Posture benchmark records"); `verified` and `failed_checks` are
//! recomputed, everything else is kept. The summary has the lines (`--json`) or the table
//! of `bench postures`.

use anyhow::{bail, Context};
use postura_bench::bench_postures::{
    check_records, success_table, summarize, write_records, BenchExport, BenchRobot, RunInfo,
    SolveRecord,
};
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `postura bench check-postures`.
#[derive(Debug, clap::Args)]
pub struct CheckPosturesArgs {
    /// The export the records answer (`bench postures --export`).
    #[arg(long)]
    pub export: PathBuf,
    /// The records to check (JSON lines, the layout of `bench postures --records`).
    #[arg(long)]
    pub records: PathBuf,
    /// Write the checked records here (JSON lines).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Worker threads the records' solver ran on (echoed in the summary lines).
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
    /// One JSON line per (contacts, fraction, solver) on stdout instead of the table.
    #[arg(long)]
    pub json: bool,
}

fn read_records(path: &PathBuf) -> anyhow::Result<Vec<SolveRecord>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let r: SolveRecord = serde_json::from_str(line)
            .with_context(|| format!("{}: line {}", path.display(), i + 1))?;
        out.push(r);
    }
    if out.is_empty() {
        bail!("{}: no records", path.display());
    }
    Ok(out)
}

/// The failed solves per solver label: the solver's statuses of those that did not
/// converge, and the verifier's failed check kinds of those that converged.
fn failures(records: &[SolveRecord]) -> String {
    use std::collections::BTreeMap;
    use std::fmt::Write;
    let mut by_label: BTreeMap<&str, BTreeMap<String, usize>> = BTreeMap::new();
    for r in records.iter().filter(|r| !r.success()) {
        let reasons = by_label.entry(&r.hessian).or_default();
        if r.converged {
            let mut kinds: Vec<&str> = r
                .failed_checks
                .iter()
                .map(|c| c.split(' ').next().unwrap_or(""))
                .collect();
            kinds.sort_unstable();
            kinds.dedup();
            *reasons
                .entry(format!("converged, failed {}", kinds.join("+")))
                .or_default() += 1;
        } else {
            *reasons.entry(r.status.clone()).or_default() += 1;
        }
    }
    let mut s = String::from("\nFailed solves:\n");
    for (label, reasons) in &by_label {
        let total: usize = reasons.values().sum();
        let _ = write!(s, "{label:<28} {total:>6}:");
        for (reason, n) in reasons {
            let _ = write!(s, " {reason} {n}");
        }
        s.push('\n');
    }
    if by_label.is_empty() {
        s.push_str("none\n");
    }
    s
}

/// Runs the check.
pub fn run(args: &CheckPosturesArgs) -> anyhow::Result<ExitCode> {
    let export = BenchExport::read(&args.export)?;
    let mut records = read_records(&args.records)?;
    let srdf = export.srdf.as_ref().map(PathBuf::from);
    let robot = BenchRobot::load(&export.source, srdf.as_deref(), None).with_context(|| {
        format!(
            "{}: source: loading the robot {}",
            args.export.display(),
            export.source
        )
    })?;
    check_records(&robot, &export, &mut records)
        .with_context(|| format!("checking {}", args.records.display()))?;
    let info = RunInfo {
        robot: export.robot.clone(),
        source: export.source.clone(),
        blend_half_sitting: export.blend_half_sitting,
        seed: export.seed,
        threads: args.threads,
        cost: export.cost.as_str().to_string(),
        self_collision_activation: export.self_collision_activation,
    };
    let summaries = summarize(&info, &records);
    if args.json {
        let mut out = std::io::stdout().lock();
        for s in &summaries {
            writeln!(out, "{}", serde_json::to_string(s)?)?;
        }
        out.flush()?;
    } else {
        print!("{}", success_table(&summaries));
        print!("{}", failures(&records));
    }
    if let Some(path) = &args.out {
        write_records(path, &records).with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(ExitCode::SUCCESS)
}
