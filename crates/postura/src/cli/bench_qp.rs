//! `postura bench qp`: the dense QP solver (`postura-qp`) on the shared instances
//! (`../shared/bench/qp/qp_<n>x<m>.json`), against Clarabel measured in the same run.
//!
//! Instance files hold `{"n", "m", "instances": [{"H", "g", "A", "l", "u", "zl", "zu"}]}`
//! for `min ½ zᵀHz + gᵀz  s.t.  l ≤ A z ≤ u,  zl ≤ z ≤ zu`, where `null` means infinite
//! (−∞ in `l`/`zl`, +∞ in `u`/`zu`). Each instance's size is read from its own fields
//! (`g` gives n, `l` gives m), so the instances of a file may differ in size; the top-level
//! `n` and `m` are optional and not used.
//!
//! The output line has the summary and, under `"per_instance"`, each instance's status
//! (`"refused"` with the error when the solver or the reader rejects it: the other instances
//! are still solved), time, objective, iterations and residuals.
//!
//! Timing: every instance is solved several times, the median per instance is taken, then
//! the median over instances is reported. A timed solve is the whole `QpSolver::solve` call
//! (checks and factorization included) with a reused workspace; for Clarabel it is the
//! conversion to its conic form, the setup and the solve.

use anyhow::Context;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use nalgebra::DMatrix;
use postura_qp::{ActiveSet, Hessian, QpProblem, QpSettings, QpSolver, QpStatus};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Deserialize;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

/// Arguments of `postura bench qp`.
#[derive(Debug, clap::Args)]
pub struct QpBenchArgs {
    /// Instance file (../shared/bench/qp/qp_<n>x<m>.json).
    #[arg(long)]
    pub instances: PathBuf,
    /// Also re-solve each instance after a small perturbation of g and of the bounds,
    /// warm-started from the unperturbed solution's active set, and report that time.
    #[arg(long)]
    pub warm: bool,
    /// Write the (cold) solutions `{"instances": [{"status", "z"}]}` in the file's order.
    #[arg(long)]
    pub solutions: Option<PathBuf>,
    /// Timed repetitions of each postura-qp solve (median taken); 0 = automatic.
    #[arg(long, default_value_t = 0)]
    pub repeats: usize,
    /// Timed repetitions of each Clarabel solve (median taken); 0 skips Clarabel.
    #[arg(long, default_value_t = 3)]
    pub clarabel_repeats: usize,
}

/// One QP of an instance file, with `±∞` in place of `null`.
#[derive(Clone, Debug)]
pub struct QpInstance {
    /// H (n × n).
    pub h: DMatrix<f64>,
    /// g (n).
    pub g: Vec<f64>,
    /// A (m × n).
    pub a: DMatrix<f64>,
    /// Row lower bounds (m).
    pub l: Vec<f64>,
    /// Row upper bounds (m).
    pub u: Vec<f64>,
    /// Variable lower bounds (n).
    pub zl: Vec<f64>,
    /// Variable upper bounds (n).
    pub zu: Vec<f64>,
}

impl QpInstance {
    /// The instance as a `postura-qp` problem.
    pub fn problem(&self) -> QpProblem<'_> {
        QpProblem {
            hessian: Hessian::Matrix(self.h.as_view()),
            g: &self.g,
            a: self.a.as_view(),
            l: &self.l,
            u: &self.u,
            zl: &self.zl,
            zu: &self.zu,
            a_pattern: None,
        }
    }
}

/// Errors reading an instance file; each names the file (and the instance and field).
#[derive(Debug, thiserror::Error)]
pub enum InstanceFileError {
    /// The file could not be read.
    #[error("{file}: {source}")]
    Io {
        /// The file.
        file: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// The file is not valid JSON of the expected shape.
    #[error("{file}: {source}")]
    Json {
        /// The file.
        file: PathBuf,
        /// Cause.
        source: serde_json::Error,
    },
    /// A field has the wrong size or an invalid value.
    #[error("{file}: instance {instance}: field {field}: {message}")]
    Field {
        /// The file.
        file: PathBuf,
        /// Index of the instance in the file.
        instance: usize,
        /// Name of the field (`H`, `g`, `A`, `l`, `u`, `zl`, `zu`).
        field: &'static str,
        /// What is wrong.
        message: String,
    },
}

/// An instance file: unknown keys are refused (a misspelt key would otherwise be ignored);
/// `problem`, `source`, `n` and `m` describe the file and are not needed to read it.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(dead_code)]
struct FileJson {
    #[serde(default)]
    problem: Option<String>,
    #[serde(default)]
    source: Option<String>,
    #[serde(default)]
    n: Option<usize>,
    #[serde(default)]
    m: Option<usize>,
    instances: Vec<InstanceJson>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct InstanceJson {
    #[serde(rename = "H")]
    h: Vec<Vec<f64>>,
    g: Vec<f64>,
    #[serde(rename = "A")]
    a: Vec<Vec<f64>>,
    l: Vec<Option<f64>>,
    u: Vec<Option<f64>>,
    zl: Vec<Option<f64>>,
    zu: Vec<Option<f64>>,
}

/// An instance as read: the QP, or what is wrong with its fields.
pub type InstanceRead = Result<QpInstance, InstanceFileError>;

/// Parses an instance file given its text (`file` is used in error messages). A file that
/// is not JSON of the expected shape is an error; an instance whose fields are inconsistent
/// is returned as its own error, in its place, the other instances being kept.
pub fn parse_instances(file: &Path, text: &str) -> Result<Vec<InstanceRead>, InstanceFileError> {
    let parsed: FileJson =
        serde_json::from_str(text).map_err(|source| InstanceFileError::Json {
            file: file.to_path_buf(),
            source,
        })?;
    Ok(parsed
        .instances
        .into_iter()
        .enumerate()
        .map(|(k, inst)| parse_instance(file, k, inst))
        .collect())
}

/// One instance, its size read from `g` (n) and `l` (m).
fn parse_instance(file: &Path, k: usize, inst: InstanceJson) -> InstanceRead {
    let (n, m) = (inst.g.len(), inst.l.len());
    let err = |field: &'static str, message: String| InstanceFileError::Field {
        file: file.to_path_buf(),
        instance: k,
        field,
        message,
    };
    let matrix = |field: &'static str, rows: &[Vec<f64>], nr: usize, nc: usize| {
        if rows.len() != nr {
            return Err(err(
                field,
                format!("expected {nr} rows, got {}", rows.len()),
            ));
        }
        if let Some((i, r)) = rows.iter().enumerate().find(|(_, r)| r.len() != nc) {
            return Err(err(
                field,
                format!("row {i}: expected {nc} entries, got {}", r.len()),
            ));
        }
        Ok(DMatrix::from_fn(nr, nc, |i, j| rows[i][j]))
    };
    let vector = |field: &'static str, v: &[Option<f64>], len: usize, inf: f64| {
        if v.len() != len {
            return Err(err(
                field,
                format!("expected {len} entries, got {}", v.len()),
            ));
        }
        Ok(v.iter().map(|x| x.unwrap_or(inf)).collect::<Vec<f64>>())
    };
    let h = matrix("H", &inst.h, n, n)?;
    let a = matrix("A", &inst.a, m, n)?;
    Ok(QpInstance {
        h,
        a,
        l: vector("l", &inst.l, m, f64::NEG_INFINITY)?,
        u: vector("u", &inst.u, m, f64::INFINITY)?,
        zl: vector("zl", &inst.zl, n, f64::NEG_INFINITY)?,
        zu: vector("zu", &inst.zu, n, f64::INFINITY)?,
        g: inst.g,
    })
}

/// Reads and parses an instance file.
pub fn read_instances(file: &Path) -> Result<Vec<InstanceRead>, InstanceFileError> {
    let text = std::fs::read_to_string(file).map_err(|source| InstanceFileError::Io {
        file: file.to_path_buf(),
        source,
    })?;
    parse_instances(file, &text)
}

/// The instance after a small deterministic perturbation of g and of the bounds (every
/// row's / variable's two bounds move together, so equalities stay equalities).
pub fn perturbed(inst: &QpInstance, rng: &mut ChaCha8Rng) -> QpInstance {
    let mut p = inst.clone();
    for g in p.g.iter_mut() {
        *g += 0.01 * (1.0 + g.abs()) * rng.gen_range(-1.0..1.0);
    }
    for (l, u) in
        p.l.iter_mut()
            .zip(p.u.iter_mut())
            .chain(p.zl.iter_mut().zip(p.zu.iter_mut()))
    {
        let d = 1e-3 * rng.gen_range(-1.0..1.0);
        *l += d;
        *u += d;
    }
    p
}

/// Median of a non-empty sample (sorts it).
pub fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let k = v.len();
    if k == 0 {
        f64::NAN
    } else if k % 2 == 1 {
        v[k / 2]
    } else {
        0.5 * (v[k / 2 - 1] + v[k / 2])
    }
}

fn status_name(s: QpStatus) -> &'static str {
    match s {
        QpStatus::Optimal => "optimal",
        QpStatus::Infeasible => "infeasible",
        QpStatus::Unbounded => "unbounded",
        QpStatus::MaxIterations => "max_iterations",
        QpStatus::NumericalFailure => "numerical_failure",
    }
}

/// The last solve of [`time_postura`].
struct Timed {
    time: f64,
    status: QpStatus,
    z: Vec<f64>,
    active: ActiveSet,
    kkt: f64,
    objective: f64,
    iterations: usize,
    proximal_iterations: usize,
    primal_residual: f64,
    dual_residual: f64,
}

/// Median time (s) of `reps` solves, and the last one's result.
fn time_postura(
    solver: &mut QpSolver,
    inst: &QpInstance,
    warm: Option<&ActiveSet>,
    reps: usize,
) -> anyhow::Result<Timed> {
    let p = inst.problem();
    let mut times = Vec::with_capacity(reps);
    for _ in 0..reps {
        let t0 = Instant::now();
        let sol = solver.solve(&p, warm)?;
        times.push(t0.elapsed().as_secs_f64());
        std::hint::black_box(sol);
    }
    let sol = solver.solution();
    let kkt = p
        .kkt_residuals(&sol.z, &sol.row_multipliers, &sol.bound_multipliers)?
        .max();
    Ok(Timed {
        time: median(&mut times),
        status: sol.status,
        z: sol.z.clone(),
        active: sol.active_set.clone(),
        kkt,
        objective: objective(inst, &sol.z),
        iterations: sol.iterations,
        proximal_iterations: sol.proximal_iterations,
        primal_residual: sol.primal_residual,
        dual_residual: sol.dual_residual,
    })
}

/// A finite number as JSON, else `null`.
fn num(v: f64) -> serde_json::Value {
    if v.is_finite() {
        v.into()
    } else {
        serde_json::Value::Null
    }
}

/// Solves an instance with Clarabel (conversion included); returns (status, z).
pub fn clarabel_solve(inst: &QpInstance) -> anyhow::Result<(SolverStatus, Vec<f64>)> {
    let (n, m) = (inst.g.len(), inst.l.len());
    let (mut pi, mut pj, mut pv) = (vec![], vec![], vec![]);
    for j in 0..n {
        for i in 0..=j {
            let v = inst.h[(i, j)];
            if v != 0.0 {
                pi.push(i);
                pj.push(j);
                pv.push(v);
            }
        }
    }
    let p = CscMatrix::new_from_triplets(n, n, pi, pj, pv);
    // Cone form A x + s = b: equalities (zero cone) first, then rows `±a x ≤ ±b` (s ≥ 0).
    let mut rows: Vec<(usize, f64, f64)> = vec![]; // (constraint: rows then bounds, sign, rhs)
    let mut neq = 0;
    for pass in 0..2 {
        for i in 0..m + n {
            let (lo, hi) = if i < m {
                (inst.l[i], inst.u[i])
            } else {
                (inst.zl[i - m], inst.zu[i - m])
            };
            let eq = lo == hi;
            if pass == 0 && eq {
                rows.push((i, 1.0, lo));
                neq += 1;
            } else if pass == 1 && !eq {
                if hi < f64::INFINITY {
                    rows.push((i, 1.0, hi));
                }
                if lo > f64::NEG_INFINITY {
                    rows.push((i, -1.0, -lo));
                }
            }
        }
    }
    let (mut ai, mut aj, mut av, mut b) = (vec![], vec![], vec![], vec![]);
    for (r, &(c, sign, rhs)) in rows.iter().enumerate() {
        if c < m {
            for j in 0..n {
                let v = inst.a[(c, j)];
                if v != 0.0 {
                    ai.push(r);
                    aj.push(j);
                    av.push(sign * v);
                }
            }
        } else {
            ai.push(r);
            aj.push(c - m);
            av.push(sign);
        }
        b.push(rhs);
    }
    let a = CscMatrix::new_from_triplets(rows.len(), n, ai, aj, av);
    let mut cones = vec![];
    if neq > 0 {
        cones.push(SupportedConeT::ZeroConeT(neq));
    }
    if rows.len() > neq {
        cones.push(SupportedConeT::NonnegativeConeT(rows.len() - neq));
    }
    let settings = DefaultSettings {
        verbose: false,
        ..DefaultSettings::default()
    };
    let mut solver = DefaultSolver::new(&p, &inst.g, &a, &b, &cones, settings)
        .map_err(|e| anyhow::anyhow!("clarabel setup: {e}"))?;
    solver.solve();
    Ok((solver.solution.status, solver.solution.x.clone()))
}

fn objective(inst: &QpInstance, z: &[f64]) -> f64 {
    let zv = nalgebra::DVector::from_column_slice(z);
    0.5 * zv.dot(&(&inst.h * &zv)) + nalgebra::DVector::from_column_slice(&inst.g).dot(&zv)
}

/// Runs the benchmark and prints one JSON line.
pub fn run(args: &QpBenchArgs) -> anyhow::Result<ExitCode> {
    let read = read_instances(&args.instances)?;
    anyhow::ensure!(
        !read.is_empty(),
        "{}: no instances",
        args.instances.display()
    );
    let sizes: Vec<(usize, usize)> = read
        .iter()
        .flatten()
        .map(|i| (i.g.len(), i.l.len()))
        .collect();
    let largest = sizes.iter().map(|(n, m)| n * m).max().unwrap_or(0);
    let reps = if args.repeats > 0 {
        args.repeats
    } else if largest <= 10_000 {
        31
    } else {
        15
    };
    let mut solver = QpSolver::new(QpSettings::default());
    // Warm-up (page faults, workspace growth); a refusal shows again below.
    if let Some(first) = read.iter().flatten().next() {
        let _ = solver.solve(&first.problem(), None);
    }

    let mut cold_times = vec![];
    let mut max_kkt = 0.0f64;
    let mut per_instance = vec![];
    // The result of each instance (None: refused).
    let mut results: Vec<Option<Timed>> = vec![];
    let mut optimal = 0;
    let bar = super::progress::bar(read.len() as u64, "postura-qp");
    for (k, inst) in read.iter().enumerate() {
        bar.inc(1);
        let timed = match inst {
            Ok(inst) => time_postura(&mut solver, inst, None, reps),
            Err(e) => Err(anyhow::anyhow!("{e}")),
        };
        let t = match timed {
            Ok(t) => t,
            Err(e) => {
                per_instance.push(serde_json::json!({
                    "index": k, "status": "refused", "error": format!("{e:#}"),
                }));
                results.push(None);
                continue;
            }
        };
        cold_times.push(t.time);
        if t.status == QpStatus::Optimal {
            optimal += 1;
            max_kkt = max_kkt.max(t.kkt);
        }
        let (n, m) = (t.z.len(), read[k].as_ref().map_or(0, |i| i.l.len()));
        per_instance.push(serde_json::json!({
            "index": k, "n": n, "m": m, "status": status_name(t.status), "time_s": t.time,
            "objective": num(t.objective), "iterations": t.iterations,
            "proximal_iterations": t.proximal_iterations,
            "primal_residual": num(t.primal_residual), "dual_residual": num(t.dual_residual),
            "kkt_residual": num(t.kkt),
        }));
        results.push(Some(t));
    }
    bar.finish_and_clear();
    let same = |f: fn(&(usize, usize)) -> usize| {
        let v: Vec<usize> = sizes.iter().map(f).collect();
        match v.first() {
            Some(&x) if v.iter().all(|&y| y == x) => serde_json::Value::from(x),
            _ => serde_json::Value::Null,
        }
    };
    let mut out = serde_json::json!({
        "solver": "postura-qp",
        "n": same(|s| s.0),
        "m": same(|s| s.1),
        "instances": read.len(),
        "refused": results.iter().filter(|r| r.is_none()).count(),
        "optimal": optimal,
        "median_time_s": num(median(&mut cold_times.clone())),
        "max_kkt_residual": max_kkt,
        "repeats": reps,
    });
    let solved = || {
        read.iter()
            .zip(&results)
            .enumerate()
            .filter_map(|(k, (i, r))| Some((k, i.as_ref().ok()?, r.as_ref()?)))
    };

    if args.warm {
        let mut rng = ChaCha8Rng::seed_from_u64(20180101);
        let (mut warm_times, mut pcold_times, mut ratios) = (vec![], vec![], vec![]);
        let mut warm_kkt = 0.0f64;
        let bar = super::progress::bar(results.iter().flatten().count() as u64, "warm starts");
        for (k, inst, res) in solved() {
            bar.inc(1);
            let pert = perturbed(inst, &mut rng);
            let cold = time_postura(&mut solver, &pert, None, reps);
            let warm = time_postura(&mut solver, &pert, Some(&res.active), reps);
            let (Ok(cold), Ok(warm)) = (cold, warm) else {
                per_instance[k]["warm_status"] = "refused".into();
                continue;
            };
            if warm.status == QpStatus::Optimal {
                warm_kkt = warm_kkt.max(warm.kkt);
            }
            per_instance[k]["warm_status"] = status_name(warm.status).into();
            warm_times.push(warm.time);
            pcold_times.push(cold.time);
            ratios.push(cold.time / warm.time);
        }
        bar.finish_and_clear();
        out["warm_median_time_s"] = num(median(&mut warm_times));
        out["perturbed_cold_median_time_s"] = num(median(&mut pcold_times));
        out["warm_speedup_median"] = num(median(&mut ratios));
        out["warm_max_kkt_residual"] = warm_kkt.into();
    }

    if args.clarabel_repeats > 0 {
        let (mut ctimes, mut ratios) = (vec![], vec![]);
        let mut max_obj_diff = 0.0f64;
        let bar = super::progress::bar(results.iter().flatten().count() as u64, "clarabel");
        for (k, inst, res) in solved() {
            bar.inc(1);
            let mut t = vec![];
            let mut last = None;
            for _ in 0..args.clarabel_repeats {
                let t0 = Instant::now();
                let r = clarabel_solve(inst).with_context(|| format!("instance {k}"))?;
                t.push(t0.elapsed().as_secs_f64());
                last = Some(r);
            }
            let tc = median(&mut t);
            ctimes.push(tc);
            ratios.push(tc / res.time);
            per_instance[k]["clarabel_time_s"] = tc.into();
            if let Some((st, zc)) = last {
                per_instance[k]["clarabel_status"] = format!("{st:?}").into();
                if st == SolverStatus::Solved && res.status == QpStatus::Optimal {
                    let fc = objective(inst, &zc);
                    per_instance[k]["clarabel_objective"] = num(fc);
                    max_obj_diff = max_obj_diff.max((res.objective - fc).abs() / (1.0 + fc.abs()));
                }
            }
        }
        bar.finish_and_clear();
        let cmed = median(&mut ctimes);
        out["clarabel_median_time_s"] = num(cmed);
        out["ratio_clarabel_over_postura"] =
            num(cmed / out["median_time_s"].as_f64().unwrap_or(f64::NAN));
        out["ratio_clarabel_over_postura_per_instance_median"] = num(median(&mut ratios));
        out["max_rel_objective_diff_vs_clarabel"] = max_obj_diff.into();
    }

    if let Some(path) = &args.solutions {
        let list: Vec<serde_json::Value> = results
            .iter()
            .map(|r| match r {
                Some(t) => serde_json::json!({"status": status_name(t.status), "z": t.z}),
                None => serde_json::json!({"status": "refused", "z": []}),
            })
            .collect();
        let text = serde_json::to_string(&serde_json::json!({ "instances": list }))?;
        std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))?;
    }
    out["per_instance"] = per_instance.into();
    println!("{out}");
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_reports_file_and_field() {
        let f = Path::new("x.json");
        let good = r#"{"n":2,"m":1,"instances":[{"H":[[2,0],[0,2]],"g":[1,-1],"A":[[1,1]],
            "l":[null],"u":[1],"zl":[-1,null],"zu":[1,1]}]}"#;
        let v: Vec<QpInstance> = parse_instances(f, good)
            .unwrap()
            .into_iter()
            .collect::<Result<_, _>>()
            .unwrap();
        assert_eq!(v.len(), 1);
        assert_eq!(v[0].l[0], f64::NEG_INFINITY);
        assert_eq!(v[0].zl[1], f64::NEG_INFINITY);
        assert_eq!(v[0].u[0], 1.0);
        let mut solver = QpSolver::new(QpSettings::default());
        assert_eq!(
            solver.solve(&v[0].problem(), None).unwrap().status,
            QpStatus::Optimal
        );

        let first_err = |text: &str| match parse_instances(f, text) {
            Ok(v) => v
                .into_iter()
                .find_map(Result::err)
                .map(|e| e.to_string())
                .unwrap_or_default(),
            Err(e) => e.to_string(),
        };
        let bad = good.replace(r#""zu":[1,1]"#, r#""zu":[1]"#);
        let e = first_err(&bad);
        assert!(
            e.contains("x.json") && e.contains("zu") && e.contains("instance 0"),
            "{e}"
        );
        let bad = good.replace(r#""A":[[1,1]]"#, r#""A":[[1]]"#);
        let e = first_err(&bad);
        assert!(e.contains("field A"), "{e}");
        let e = first_err("{");
        assert!(e.contains("x.json"), "{e}");
    }

    #[test]
    fn instances_of_different_sizes_and_a_refused_one() {
        // A 2-variable instance, an indefinite 1-variable one (refused), a 3-variable one.
        let text = r#"{"instances":[
            {"H":[[2,0],[0,2]],"g":[1,-1],"A":[[1,1]],"l":[null],"u":[1],"zl":[-1,null],"zu":[1,1]},
            {"H":[[-1]],"g":[0],"A":[],"l":[],"u":[],"zl":[-1],"zu":[1]},
            {"H":[[1,0,0],[0,1,0],[0,0,0]],"g":[0,0,1],"A":[[0,0,1]],"l":[0],"u":[null],
             "zl":[null,null,null],"zu":[null,null,null]}]}"#;
        let dir = std::env::temp_dir().join(format!("postura-bench-qp-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (file, sols) = (dir.join("mixed.json"), dir.join("solutions.json"));
        std::fs::write(&file, text).unwrap();
        let args = QpBenchArgs {
            instances: file,
            warm: true,
            solutions: Some(sols.clone()),
            repeats: 1,
            clarabel_repeats: 1,
        };
        run(&args).expect("a refused instance does not abort the file");
        let out: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&sols).unwrap()).unwrap();
        let status: Vec<&str> = out["instances"]
            .as_array()
            .unwrap()
            .iter()
            .map(|i| i["status"].as_str().unwrap())
            .collect();
        assert_eq!(status, ["optimal", "refused", "optimal"]);
        assert_eq!(out["instances"][2]["z"].as_array().unwrap().len(), 3);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn median_of_odd_and_even_samples() {
        assert_eq!(median(&mut [3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&mut [4.0, 1.0, 2.0, 3.0]), 2.5);
    }
}
