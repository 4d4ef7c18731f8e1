//! Positive semidefinite Hessians (proximal-point iterations), unbounded problems, a
//! refused indefinite Hessian, and the residuals reported with every solution.

mod common;

use clarabel::solver::SolverStatus;
use common::{clarabel_solve, kkt_residual, random_qp, OwnedQp};
use nalgebra::DMatrix;
use postura_qp::{QpError, QpSettings, QpSolver, QpStatus};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const INF: f64 = f64::INFINITY;

fn qp(h: &[f64], g: &[f64], a: &[f64], l: &[f64], u: &[f64], zl: &[f64], zu: &[f64]) -> OwnedQp {
    let n = g.len();
    let m = l.len();
    OwnedQp {
        h: DMatrix::from_row_slice(n, n, h),
        g: g.to_vec(),
        a: DMatrix::from_row_slice(m, n, a),
        l: l.to_vec(),
        u: u.to_vec(),
        zl: zl.to_vec(),
        zu: zu.to_vec(),
    }
}

#[test]
fn linear_program_unbounded_along_a_ray() {
    // min −z₁  s.t.  z₁ − z₂ ≤ 1, z₂ ≥ 0: unbounded along (1, 1) (H = 0).
    let p = qp(
        &[0.0; 4],
        &[-1.0, 0.0],
        &[1.0, -1.0],
        &[-INF],
        &[1.0],
        &[-INF, 0.0],
        &[INF; 2],
    );
    let mut s = QpSolver::new(QpSettings::default());
    let sol = s.solve(&p.problem(), None).unwrap();
    assert_eq!(sol.status, QpStatus::Unbounded);
    let d = &sol.unbounded_direction;
    assert_eq!(d.len(), 2);
    assert!(d[0] > 0.0 && (d[0] - d[1]).abs() <= 1e-8 * d[0], "{d:?}");
}

#[test]
fn flat_direction_with_a_bound() {
    // H = diag(1, 0), g = (−1, 1), z₂ ≥ −2: z = (1, −2), objective −2.5.
    let p = qp(
        &[1.0, 0.0, 0.0, 0.0],
        &[-1.0, 1.0],
        &[],
        &[],
        &[],
        &[-INF, -2.0],
        &[INF; 2],
    );
    let mut s = QpSolver::new(QpSettings::default());
    let sol = s.solve(&p.problem(), None).unwrap();
    assert_eq!(sol.status, QpStatus::Optimal);
    assert!(sol.proximal_iterations >= 1);
    assert!(
        (sol.z[0] - 1.0).abs() <= 1e-8 && (sol.z[1] + 2.0).abs() <= 1e-8,
        "{:?}",
        sol.z
    );
    assert!((sol.objective + 2.5).abs() <= 1e-8);
    assert!(kkt_residual(&p, sol) <= 1e-8);
    assert!(sol.primal_residual <= 1e-8 && sol.dual_residual <= 1e-8);
}

#[test]
fn indefinite_hessian_is_refused_by_name() {
    let p = qp(
        &[1.0, 0.0, 0.0, -1.0],
        &[0.0; 2],
        &[],
        &[],
        &[],
        &[-1.0; 2],
        &[1.0; 2],
    );
    let mut s = QpSolver::new(QpSettings::default());
    let e = s.solve(&p.problem(), None).unwrap_err();
    assert!(matches!(e, QpError::NotConvex { index: 1, .. }), "{e}");
    assert!(e.to_string().contains("not positive semidefinite"), "{e}");
}

/// Random problems with a low-rank Hessian agree with Clarabel.
#[test]
fn low_rank_hessians_match_clarabel() {
    let mut rng = ChaCha8Rng::seed_from_u64(24);
    let mut s = QpSolver::new(QpSettings::default());
    for case in 0..12 {
        let (n, m) = (rng.gen_range(4..16), rng.gen_range(0..20));
        let mut p = random_qp(&mut rng, n, m, 0);
        let k = rng.gen_range(0..n - 1);
        let f = DMatrix::from_fn(n, k, |_, _| rng.gen_range(-1.0..1.0));
        p.h = &f * f.transpose();
        let sol = s.solve(&p.problem(), None).unwrap().clone();
        assert_eq!(sol.status, QpStatus::Optimal, "case {case}");
        assert!(kkt_residual(&p, &sol) <= 1e-7, "case {case}");
        let (cst, _, cobj) = clarabel_solve(&p);
        assert!(matches!(
            cst,
            SolverStatus::Solved | SolverStatus::AlmostSolved
        ));
        let f = p.objective(&sol.z);
        assert!(
            (f - cobj).abs() <= 1e-6 * (1.0 + f.abs()),
            "case {case}: {f} vs clarabel {cobj}"
        );
    }
}

/// A strictly convex solve reports its residuals, within the verification tolerances.
#[test]
fn strictly_convex_solution_reports_residuals() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let p = random_qp(&mut rng, 12, 20, 2);
    let mut s = QpSolver::new(QpSettings::default());
    let t = s.settings().clone();
    let sol = s.solve(&p.problem(), None).unwrap();
    assert_eq!(sol.status, QpStatus::Optimal);
    assert_eq!(sol.proximal_iterations, 0);
    assert!(
        sol.primal_residual <= t.verify_primal_tolerance,
        "{}",
        sol.primal_residual
    );
    assert!(
        sol.dual_residual <= t.verify_dual_tolerance,
        "{}",
        sol.dual_residual
    );
}
