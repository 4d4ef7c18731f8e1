//! `postura bench qp`: the dense QP solver (`postura-qp`) on the shared instances
//! (`../shared/bench/qp/qp_<n>x<m>.json`), against Clarabel measured in the same run.
//!
//! Instance files hold `{"n", "m", "instances": [{"H", "g", "A", "l", "u", "zl", "zu"}]}`
//! for `min ½ zᵀHz + gᵀz  s.t.  l ≤ A z ≤ u,  zl ≤ z ≤ zu`, where `null` means infinite
//! (−∞ in `l`/`zl`, +∞ in `u`/`zu`).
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

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileJson {
    /// Descriptive key of the shared files, not used.
    #[serde(default)]
    #[allow(dead_code)]
    problem: Option<serde_json::Value>,
    n: usize,
    m: usize,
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

/// Parses an instance file given its text (`file` is used in error messages).
pub fn parse_instances(file: &Path, text: &str) -> Result<Vec<QpInstance>, InstanceFileError> {
    let parsed: FileJson =
        serde_json::from_str(text).map_err(|source| InstanceFileError::Json {
            file: file.to_path_buf(),
            source,
        })?;
    let (n, m) = (parsed.n, parsed.m);
    let mut out = Vec::with_capacity(parsed.instances.len());
    for (k, inst) in parsed.instances.into_iter().enumerate() {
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
        if inst.g.len() != n {
            return Err(err(
                "g",
                format!("expected {n} entries, got {}", inst.g.len()),
            ));
        }
        out.push(QpInstance {
            h,
            g: inst.g,
            a,
            l: vector("l", &inst.l, m, f64::NEG_INFINITY)?,
            u: vector("u", &inst.u, m, f64::INFINITY)?,
            zl: vector("zl", &inst.zl, n, f64::NEG_INFINITY)?,
            zu: vector("zu", &inst.zu, n, f64::INFINITY)?,
        });
    }
    Ok(out)
}

/// Reads and parses an instance file.
pub fn read_instances(file: &Path) -> Result<Vec<QpInstance>, InstanceFileError> {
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
        QpStatus::MaxIterations => "max_iterations",
        QpStatus::NumericalFailure => "numerical_failure",
        QpStatus::Unbounded => "unbounded",
    }
}

/// Median time (s) of `reps` solves, the status, solution and KKT residual of the last one.
fn time_postura(
    solver: &mut QpSolver,
    inst: &QpInstance,
    warm: Option<&ActiveSet>,
    reps: usize,
) -> anyhow::Result<(f64, QpStatus, Vec<f64>, ActiveSet, f64)> {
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
    Ok((
        median(&mut times),
        sol.status,
        sol.z.clone(),
        sol.active_set.clone(),
        kkt,
    ))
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
    let instances = read_instances(&args.instances)?;
    anyhow::ensure!(
        !instances.is_empty(),
        "{}: no instances",
        args.instances.display()
    );
    let n = instances[0].g.len();
    let m = instances[0].l.len();
    let reps = if args.repeats > 0 {
        args.repeats
    } else if n * m <= 10_000 {
        31
    } else {
        15
    };
    let mut solver = QpSolver::new(QpSettings::default());
    // Warm-up (page faults, workspace growth).
    solver.solve(&instances[0].problem(), None)?;

    let mut cold_times = vec![];
    let mut max_kkt = 0.0f64;
    let mut statuses = vec![];
    let mut solutions = vec![];
    let mut active_sets = vec![];
    let mut optimal = 0;
    for (k, inst) in instances.iter().enumerate() {
        let (t, st, z, act, kkt) =
            time_postura(&mut solver, inst, None, reps).with_context(|| format!("instance {k}"))?;
        cold_times.push(t);
        if st == QpStatus::Optimal {
            optimal += 1;
            max_kkt = max_kkt.max(kkt);
        }
        statuses.push(st);
        solutions.push(z);
        active_sets.push(act);
    }
    let mut out = serde_json::json!({
        "solver": "postura-qp",
        "n": n,
        "m": m,
        "instances": instances.len(),
        "optimal": optimal,
        "median_time_s": median(&mut cold_times.clone()),
        "max_kkt_residual": max_kkt,
        "repeats": reps,
    });

    if args.warm {
        let mut rng = ChaCha8Rng::seed_from_u64(20180101);
        let (mut warm_times, mut pcold_times, mut ratios) = (vec![], vec![], vec![]);
        let mut warm_kkt = 0.0f64;
        for (k, inst) in instances.iter().enumerate() {
            let pert = perturbed(inst, &mut rng);
            let (tc, _, _, _, _) = time_postura(&mut solver, &pert, None, reps)?;
            let (tw, st, _, _, kkt) = time_postura(&mut solver, &pert, Some(&active_sets[k]), reps)
                .with_context(|| format!("instance {k} (warm)"))?;
            if st == QpStatus::Optimal {
                warm_kkt = warm_kkt.max(kkt);
            }
            warm_times.push(tw);
            pcold_times.push(tc);
            ratios.push(tc / tw);
        }
        out["warm_median_time_s"] = median(&mut warm_times).into();
        out["perturbed_cold_median_time_s"] = median(&mut pcold_times).into();
        out["warm_speedup_median"] = median(&mut ratios).into();
        out["warm_max_kkt_residual"] = warm_kkt.into();
    }

    if args.clarabel_repeats > 0 {
        let (mut ctimes, mut ratios) = (vec![], vec![]);
        let mut max_obj_diff = 0.0f64;
        for (k, inst) in instances.iter().enumerate() {
            let mut t = vec![];
            let mut last = None;
            for _ in 0..args.clarabel_repeats {
                let t0 = Instant::now();
                let r = clarabel_solve(inst)?;
                t.push(t0.elapsed().as_secs_f64());
                last = Some(r);
            }
            let tc = median(&mut t);
            ctimes.push(tc);
            ratios.push(tc / cold_times[k]);
            if let Some((SolverStatus::Solved, zc)) = last {
                if statuses[k] == QpStatus::Optimal {
                    let (f, fc) = (objective(inst, &solutions[k]), objective(inst, &zc));
                    max_obj_diff = max_obj_diff.max((f - fc).abs() / (1.0 + fc.abs()));
                }
            }
        }
        let cmed = median(&mut ctimes);
        out["clarabel_median_time_s"] = cmed.into();
        out["ratio_clarabel_over_postura"] =
            (cmed / out["median_time_s"].as_f64().unwrap_or(f64::NAN)).into();
        out["ratio_clarabel_over_postura_per_instance_median"] = median(&mut ratios).into();
        out["max_rel_objective_diff_vs_clarabel"] = max_obj_diff.into();
    }

    if let Some(path) = &args.solutions {
        let list: Vec<serde_json::Value> = statuses
            .iter()
            .zip(&solutions)
            .map(|(s, z)| serde_json::json!({"status": status_name(*s), "z": z}))
            .collect();
        let text = serde_json::to_string(&serde_json::json!({ "instances": list }))?;
        std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))?;
    }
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
        let v = parse_instances(f, good).unwrap();
        assert_eq!(v.len(), 1);
        assert_eq!(v[0].l[0], f64::NEG_INFINITY);
        assert_eq!(v[0].zl[1], f64::NEG_INFINITY);
        assert_eq!(v[0].u[0], 1.0);
        let mut solver = QpSolver::new(QpSettings::default());
        assert_eq!(
            solver.solve(&v[0].problem(), None).unwrap().status,
            QpStatus::Optimal
        );

        let bad = good.replace(r#""zu":[1,1]"#, r#""zu":[1]"#);
        let e = parse_instances(f, &bad).unwrap_err().to_string();
        assert!(
            e.contains("x.json") && e.contains("zu") && e.contains("instance 0"),
            "{e}"
        );
        let bad = good.replace(r#""A":[[1,1]]"#, r#""A":[[1]]"#);
        let e = parse_instances(f, &bad).unwrap_err().to_string();
        assert!(e.contains("field A"), "{e}");
        let e = parse_instances(f, "{").unwrap_err().to_string();
        assert!(e.contains("x.json"), "{e}");
    }

    #[test]
    fn median_of_odd_and_even_samples() {
        assert_eq!(median(&mut [3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&mut [4.0, 1.0, 2.0, 3.0]), 2.5);
    }
}
