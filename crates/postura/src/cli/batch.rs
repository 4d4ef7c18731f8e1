//! `postura solve --batch PROBLEMS.jsonl --out RESULTS.jsonl [--jobs N]`: many posture
//! problems solved in parallel (rayon), one result line written and flushed as soon as
//! each is solved (docs/formats.md, "Batch problems" and "Batch results").
//!
//! Every result line carries its problem's `line` number and `id`. A run that is
//! interrupted keeps every finished line; run again with the same files, it skips the
//! problems already in the results and solves the others, so that nothing is lost or
//! solved twice. A last line torn by a kill (no newline, or not JSON) is cut off and its
//! problem solved again.
use super::batch_line::{parse_line, BatchProblem, ScenarioCache};
use postura_posture::{verify, ScenarioOptions, VerifyTolerances};
use postura_sqp::FallbackSolver;
use rayon::prelude::*;
use serde_json::Value;
use std::collections::{BTreeMap, HashMap};
use std::io::Write;
use std::path::Path;
use std::process::ExitCode;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

/// What a finished result line says.
struct Done {
    id: Value,
    success: bool,
    status: String,
}

/// The finished lines of an existing results file, by problem line number; a torn last
/// line is cut off the file. Any other line that is not a result is an error.
fn read_finished(out: &Path) -> anyhow::Result<BTreeMap<usize, Done>> {
    let mut done = BTreeMap::new();
    let bytes = match std::fs::read(out) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(done),
        Err(e) => anyhow::bail!("cannot read {}: {e}", out.display()),
    };
    let mut good_end = 0usize;
    let mut start = 0usize;
    let mut k = 0usize;
    while start < bytes.len() {
        k += 1;
        let end = bytes[start..]
            .iter()
            .position(|&b| b == b'\n')
            .map(|i| start + i);
        let chunk = &bytes[start..end.unwrap_or(bytes.len())];
        let parsed: Option<Value> = serde_json::from_slice(chunk).ok();
        let line = parsed
            .as_ref()
            .and_then(|v| v.get("line"))
            .and_then(Value::as_u64);
        match (parsed, line, end) {
            (Some(v), Some(l), Some(e)) => {
                let verified = v["verification"]["verified"].as_bool() == Some(true);
                let converged = v["status"]
                    .as_str()
                    .is_some_and(|s| s.starts_with("converged"));
                done.entry(l as usize).or_insert(Done {
                    id: v.get("id").cloned().unwrap_or(Value::Null),
                    success: verified && converged,
                    status: v["status"].as_str().unwrap_or("?").to_string(),
                });
                good_end = e + 1;
                start = e + 1;
            }
            (_, _, None) => break, // torn last line
            _ => anyhow::bail!(
                "{}: line {k} is not a batch result line; remove it or choose another --out",
                out.display()
            ),
        }
    }
    if good_end < bytes.len() {
        eprintln!(
            "note: {}: the last line was torn ({} bytes), its problem is solved again",
            out.display(),
            bytes.len() - good_end
        );
        let f = std::fs::OpenOptions::new().write(true).open(out)?;
        f.set_len(good_end as u64)?;
    }
    Ok(done)
}

/// The result line of one problem, whether it converged and verified, and its status.
fn solve_one(
    p: &BatchProblem,
    solvers: &mut HashMap<usize, FallbackSolver>,
) -> (String, bool, String) {
    let mut head = serde_json::Map::new();
    head.insert("line".into(), Value::from(p.line));
    head.insert("id".into(), p.id.clone());
    let mut problem = match p.spec.clone().build() {
        Ok(pr) => pr,
        Err(e) => {
            head.insert("status".into(), Value::from("error"));
            head.insert("message".into(), Value::from(e.to_string()));
            return (Value::Object(head).to_string(), false, "error".into());
        }
    };
    let solver = solvers
        .entry(p.scenario)
        .or_insert_with(|| problem.fallback_solver());
    let (sol, _) = problem.solve_with_fallback(solver);
    let report = verify(&sol, &VerifyTolerances::default());
    let ok = sol.status.is_converged() && report.passed();
    let status = sol.status.as_str().to_string();
    let mut json = sol.to_json();
    json["verification"] = report.to_json();
    if let Value::Object(m) = json {
        head.extend(m);
    }
    (Value::Object(head).to_string(), ok, status)
}

/// Every problem of the file, or the errors of all its bad lines.
fn read_problems(
    batch: &Path,
    text: &str,
    opts: &ScenarioOptions,
    prepare: &dyn Fn(&mut postura_posture::PostureSpec) -> Result<(), String>,
) -> Result<Vec<BatchProblem>, Vec<String>> {
    let mut cache = ScenarioCache::default();
    let mut problems = Vec::new();
    let mut errors = Vec::new();
    for (i, l) in text.lines().enumerate() {
        if l.trim().is_empty() {
            continue;
        }
        match parse_line(l, i + 1, batch, opts, &mut cache) {
            Ok(mut p) => match prepare(&mut p.spec) {
                Ok(()) => problems.push(p),
                Err(e) => errors.push(format!("{}:{}: {e}", batch.display(), i + 1)),
            },
            Err(e) => errors.push(e),
        }
    }
    if errors.is_empty() {
        Ok(problems)
    } else {
        Err(errors)
    }
}

/// Runs a batch. `prepare` applies the command line's settings overrides to each spec.
pub fn run(
    batch: &Path,
    out: &Path,
    jobs: Option<usize>,
    opts: &ScenarioOptions,
    prepare: &dyn Fn(&mut postura_posture::PostureSpec) -> Result<(), String>,
) -> anyhow::Result<ExitCode> {
    let bad = |msg: String| {
        eprintln!("error: {msg}");
        Ok(ExitCode::from(2))
    };
    if super::same_file(batch, out) {
        return bad(format!("--out {} is the problem file", out.display()));
    }
    let text = match std::fs::read_to_string(batch) {
        Ok(t) => t,
        Err(e) => return bad(format!("cannot read {}: {e}", batch.display())),
    };
    let problems = match read_problems(batch, &text, opts, prepare) {
        Ok(p) => p,
        Err(errors) => {
            for e in errors.iter().take(20) {
                eprintln!("error: {e}");
            }
            if errors.len() > 20 {
                eprintln!("error: ... and {} more bad lines", errors.len() - 20);
            }
            return Ok(ExitCode::from(2));
        }
    };
    let done = read_finished(out)?;
    let lines: HashMap<usize, &BatchProblem> = problems.iter().map(|p| (p.line, p)).collect();
    for (l, d) in &done {
        match lines.get(l) {
            Some(p) if p.id == d.id => {}
            _ => {
                return bad(format!(
                    "{} holds a result for line {l} (id {}) that {} does not have: it belongs to another problem file",
                    out.display(),
                    d.id,
                    batch.display()
                ))
            }
        }
    }
    let pending: Vec<&BatchProblem> = problems
        .iter()
        .filter(|p| !done.contains_key(&p.line))
        .collect();
    let file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(out)
        .map_err(|e| anyhow::anyhow!("cannot open {}: {e}", out.display()))?;
    let writer = Mutex::new(file);
    let failed_now = AtomicUsize::new(0);
    let statuses: Mutex<BTreeMap<String, usize>> = Mutex::new(BTreeMap::new());
    for d in done.values() {
        *statuses
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .entry(d.status.clone())
            .or_default() += 1;
    }
    let write_error = Mutex::new(None);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs.unwrap_or(0))
        .build()?;
    let bar = super::progress::bar(pending.len() as u64, "solving");
    let t0 = Instant::now();
    pool.install(|| {
        pending
            .par_iter()
            .for_each_init(HashMap::new, |solvers, p| {
                let (line, ok, status) = solve_one(p, solvers);
                *statuses
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .entry(status)
                    .or_default() += 1;
                if !ok {
                    failed_now.fetch_add(1, Ordering::Relaxed);
                }
                let mut f = writer.lock().unwrap_or_else(|e| e.into_inner());
                if let Err(e) = f
                    .write_all(format!("{line}\n").as_bytes())
                    .and_then(|()| f.flush())
                {
                    *write_error.lock().unwrap_or_else(|e| e.into_inner()) = Some(e);
                }
                bar.inc(1);
            })
    });
    bar.finish_and_clear();
    if let Some(e) = write_error.into_inner().unwrap_or(None) {
        anyhow::bail!("cannot write {}: {e}", out.display());
    }
    let secs = t0.elapsed().as_secs_f64();
    let failed_before = done.values().filter(|d| !d.success).count();
    let failed = failed_before + failed_now.load(Ordering::Relaxed);
    eprintln!(
        "batch: {} problems: {} solved now in {:.2} s ({:.1}/s, {} threads), {} already in {}; {} converged and verified, {} failed",
        problems.len(),
        pending.len(),
        secs,
        pending.len() as f64 / secs.max(1e-9),
        pool.current_num_threads(),
        done.len(),
        out.display(),
        problems.len() - failed,
        failed
    );
    let list: Vec<String> = statuses
        .into_inner()
        .unwrap_or_else(|e| e.into_inner())
        .into_iter()
        .map(|(s, n)| format!("{s} {n}"))
        .collect();
    eprintln!("statuses: {}", list.join(", "));
    Ok(if failed == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}
