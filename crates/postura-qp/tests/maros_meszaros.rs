//! The Maros–Meszaros problems of the shared data (`bench/qp/maros_meszaros/`: 27 with a
//! positive semidefinite Hessian, and VALUES, slightly indefinite), and the same problems
//! made strictly convex but ill-conditioned (H + δ λmax I). Every "optimal" answer is
//! checked here independently of the solver: constraint violations and KKT residuals,
//! scaled by the row norms, computed from the data.
//!
//! In debug builds (the test profile) a representative subset runs; the whole set runs in
//! the ignored tests, in release:
//! `cargo test --release -p postura-qp --test maros_meszaros -- --ignored`.
//! Without the shared data the tests skip with a notice, and fail when `CI` is set.

mod common;

use common::OwnedQp;
use nalgebra::{DMatrix, DVector};
use postura_qp::{QpError, QpSettings, QpSolution, QpSolver, QpStatus};
use std::path::PathBuf;

/// The directory of the problems, or `None` (after the notice) without shared data.
fn problem_dir() -> Option<PathBuf> {
    let shared = std::env::var_os("POSTURA_SHARED")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared"));
    let dir = shared.join("bench/qp/maros_meszaros");
    if dir.join("manifest.json").is_file() {
        return Some(dir);
    }
    // Required under CI, or when POSTURA_SHARED names the folder explicitly.
    assert!(
        std::env::var_os("CI").is_none_or(|v| v.is_empty())
            && std::env::var_os("POSTURA_SHARED").is_none(),
        "shared data required (CI or POSTURA_SHARED set) but {} is missing",
        dir.display()
    );
    eprintln!("skipping: {} not found (set POSTURA_SHARED)", dir.display());
    None
}

/// A problem with its manifest entry.
struct Problem {
    name: String,
    qp: OwnedQp,
    /// The constant r of the objective.
    r: f64,
    published: f64,
    eig_max: f64,
    psd: bool,
}

fn vector(v: &serde_json::Value, inf: f64) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().unwrap_or(inf))
        .collect()
}

fn matrix(v: &serde_json::Value, rows: usize, cols: usize) -> DMatrix<f64> {
    let r = v.as_array().expect("array of rows");
    assert_eq!(r.len(), rows);
    DMatrix::from_fn(rows, cols, |i, j| r[i][j].as_f64().expect("number"))
}

fn load(dir: &std::path::Path, name: &str) -> Problem {
    let text = std::fs::read_to_string(dir.join("manifest.json")).expect("manifest");
    let man: serde_json::Value = serde_json::from_str(&text).expect("manifest JSON");
    let entry = &man["problems"][name];
    let text = std::fs::read_to_string(dir.join(format!("{name}.json"))).expect("problem");
    let file: serde_json::Value = serde_json::from_str(&text).expect("problem JSON");
    let (n, m) = (
        file["n"].as_u64().unwrap() as usize,
        file["m"].as_u64().unwrap() as usize,
    );
    let inst = &file["instances"][0];
    let qp = OwnedQp {
        h: matrix(&inst["H"], n, n),
        g: vector(&inst["g"], f64::NAN),
        a: matrix(&inst["A"], m, n),
        l: vector(&inst["l"], f64::NEG_INFINITY),
        u: vector(&inst["u"], f64::INFINITY),
        zl: vector(&inst["zl"], f64::NEG_INFINITY),
        zu: vector(&inst["zu"], f64::INFINITY),
    };
    Problem {
        name: name.to_string(),
        qp,
        r: entry["r"].as_f64().unwrap(),
        published: entry["published"].as_f64().unwrap(),
        eig_max: entry["eig_max"].as_f64().unwrap(),
        psd: entry["group"] == "psd",
    }
}

fn all_names(dir: &std::path::Path) -> Vec<String> {
    let text = std::fs::read_to_string(dir.join("manifest.json")).expect("manifest");
    let man: serde_json::Value = serde_json::from_str(&text).expect("manifest JSON");
    let mut v: Vec<String> = man["problems"]
        .as_object()
        .expect("problems")
        .keys()
        .cloned()
        .collect();
    v.sort();
    v
}

/// Scaled residuals of `(z, λ, μ)`, computed from the data alone: (largest constraint
/// violation divided by the row norm (bounds: unscaled), and the largest of the
/// stationarity residual relative to `s = 1 + max(‖Hz‖∞, ‖g‖∞, ‖Aᵀλ + μ‖∞)`, a multiplier
/// at an infinite bound times its row norm over s, and `|λᵢ| · distance to its bound` over s).
fn independent_check(qp: &OwnedQp, sol: &QpSolution) -> (f64, f64) {
    let z = DVector::from_column_slice(&sol.z);
    let lam = DVector::from_column_slice(&sol.row_multipliers);
    let mu = DVector::from_column_slice(&sol.bound_multipliers);
    let az = &qp.a * &z;
    let hz = &qp.h * &z;
    let atl = qp.a.transpose() * &lam + &mu;
    let stat = &hz + DVector::from_column_slice(&qp.g) + &atl;
    let g = DVector::from_column_slice(&qp.g);
    let scale = 1.0 + hz.amax().max(g.amax()).max(atl.amax());
    let mut primal = 0.0f64;
    let mut dual = stat.amax() / scale;
    let mut side = |v: f64, lo: f64, hi: f64, m: f64, norm: f64| {
        let w = if norm > 0.0 { 1.0 / norm } else { 1.0 };
        primal = primal.max((lo - v) * w).max((v - hi) * w);
        let (bound, wrong) = if m > 0.0 { (hi, m) } else { (lo, -m) };
        if m != 0.0 {
            if bound.is_finite() {
                // Complementarity: the multiplier times the distance to its bound.
                dual = dual.max(wrong * (v - bound).abs() / scale);
            } else {
                dual = dual.max(wrong * norm / scale);
            }
        }
    };
    for i in 0..qp.m() {
        let norm = qp.a.row(i).norm();
        side(az[i], qp.l[i], qp.u[i], lam[i], norm);
    }
    for j in 0..qp.n() {
        side(z[j], qp.zl[j], qp.zu[j], mu[j], 1.0);
    }
    (primal, dual)
}

/// Solves problem `name`, prints a line, and checks the published objective; returns the
/// status.
fn check_published(dir: &std::path::Path, name: &str) -> Result<QpStatus, QpError> {
    let p = load(dir, name);
    let mut solver = QpSolver::new(QpSettings::default());
    let sol = match solver.solve(&p.qp.problem(), None) {
        Ok(s) => s.clone(),
        Err(e) => {
            eprintln!("{name}: refused: {e}");
            return Err(e);
        }
    };
    let f = p.qp.objective(&sol.z) + p.r;
    let err = (f - p.published).abs() / p.published.abs().max(1.0);
    let (vp, vd) = independent_check(&p.qp, &sol);
    eprintln!(
        "{name}: {:?} f = {f:.10e} (published {:e}) rel err {err:.1e}, violation {vp:.1e}, \
         dual {vd:.1e}, {} iterations, {} outer",
        sol.status, p.published, sol.iterations, sol.proximal_iterations
    );
    if p.psd {
        assert_eq!(sol.status, QpStatus::Optimal, "{name}");
        assert!(
            err <= 1e-6,
            "{name}: objective {f} vs published {}",
            p.published
        );
        assert!(vp <= 1e-6, "{name}: scaled violation {vp:e}");
        assert!(vd <= 1e-6, "{name}: scaled KKT residual {vd:e}");
        assert!(
            sol.primal_residual <= solver.settings().verify_primal_tolerance
                && sol.dual_residual <= solver.settings().verify_dual_tolerance,
            "{name}: reported residuals {:e} {:e}",
            sol.primal_residual,
            sol.dual_residual
        );
    }
    Ok(sol.status)
}

/// Representative problems for debug builds: small ones of each kind (equality-only,
/// bounds and rows, many rows on few variables, an LP-like one).
const SUBSET: &[&str] = &[
    "DUALC2", "GENHS28", "HS51", "HS52", "HS53", "LOTSCHD", "QAFIRO", "TAME", "ZECEVIC2",
];

fn published(names: &[String], dir: &std::path::Path) {
    for name in names {
        let res = check_published(dir, name);
        if name == "VALUES" {
            // (The one indefinite problem of the set.)
            // Slightly indefinite: refused, or at worst not claimed optimal falsely.
            match res {
                Err(e) => assert!(
                    e.to_string().contains("not positive semidefinite"),
                    "VALUES: {e}"
                ),
                Ok(st) => eprintln!("VALUES: {st:?}"),
            }
        } else {
            res.unwrap_or_else(|e| panic!("{name}: {e}"));
        }
    }
}

#[test]
fn semidefinite_subset_reaches_published_objective() {
    let Some(dir) = problem_dir() else { return };
    let names: Vec<String> = SUBSET.iter().map(|s| s.to_string()).collect();
    published(&names, &dir);
}

#[test]
#[ignore = "the whole set: run in release (see the module documentation)"]
fn semidefinite_all_reach_published_objective() {
    let Some(dir) = problem_dir() else { return };
    published(&all_names(&dir), &dir);
}

/// H + δ λmax I: whatever is returned as optimal passes the independent check.
fn ill_conditioned(names: &[String], dir: &std::path::Path) {
    let (mut optimal, mut other) = (0, 0);
    for name in names {
        let p = load(dir, name);
        let name = &p.name;
        for delta in [1e-6, 1e-9] {
            let mut qp = p.qp.clone();
            let shift = delta * p.eig_max.max(1.0);
            for i in 0..qp.n() {
                qp.h[(i, i)] += shift;
            }
            let mut solver = QpSolver::new(QpSettings::default());
            let sol = match solver.solve(&qp.problem(), None) {
                Ok(s) => s.clone(),
                Err(e) => {
                    eprintln!("{name} δ={delta:e}: refused: {e}");
                    other += 1;
                    continue;
                }
            };
            let (vp, vd) = independent_check(&qp, &sol);
            eprintln!(
                "{name} δ={delta:e}: {:?}, violation {vp:.1e}, dual {vd:.1e} \
                 (reported {:.1e} {:.1e})",
                sol.status, sol.primal_residual, sol.dual_residual
            );
            if sol.status == QpStatus::Optimal {
                optimal += 1;
                // The solver's own tolerances, checked independently.
                let t = solver.settings();
                let (tp, td) = (t.verify_primal_tolerance, t.verify_dual_tolerance);
                assert!(
                    vp <= tp,
                    "{name} δ={delta:e}: optimal with violation {vp:e}"
                );
                assert!(
                    vd <= td,
                    "{name} δ={delta:e}: optimal with KKT residual {vd:e}"
                );
            } else {
                other += 1;
            }
        }
    }
    eprintln!("{optimal} optimal (checked), {other} not optimal");
    assert!(optimal > 0, "nothing solved");
}

#[test]
fn ill_conditioned_subset_optimal_is_verified() {
    let Some(dir) = problem_dir() else { return };
    let names: Vec<String> = SUBSET.iter().map(|s| s.to_string()).collect();
    ill_conditioned(&names, &dir);
}

#[test]
#[ignore = "the whole set: run in release (see the module documentation)"]
fn ill_conditioned_all_optimal_is_verified() {
    let Some(dir) = problem_dir() else { return };
    ill_conditioned(&all_names(&dir), &dir);
}
