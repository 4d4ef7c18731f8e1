//! Shared helpers of the integration tests: random QPs, an independent KKT check and a
//! Clarabel reference solve.
#![allow(dead_code)]

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use nalgebra::{DMatrix, DVector};
use postura_qp::{Hessian, QpProblem, QpSolution};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// An owned QP.
#[derive(Clone, Debug)]
pub struct OwnedQp {
    pub h: DMatrix<f64>,
    pub g: Vec<f64>,
    pub a: DMatrix<f64>,
    pub l: Vec<f64>,
    pub u: Vec<f64>,
    pub zl: Vec<f64>,
    pub zu: Vec<f64>,
}

impl OwnedQp {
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
    pub fn n(&self) -> usize {
        self.g.len()
    }
    pub fn m(&self) -> usize {
        self.l.len()
    }
    pub fn objective(&self, z: &[f64]) -> f64 {
        let zv = DVector::from_column_slice(z);
        0.5 * zv.dot(&(&self.h * &zv)) + DVector::from_column_slice(&self.g).dot(&zv)
    }
}

/// A random feasible QP: a point z0 strictly inside the box is feasible for every row.
/// Rows are a mix of equalities, one-sided, two-sided and free rows; `tight` bounds have
/// zl = zu = z0.
pub fn random_qp(rng: &mut ChaCha8Rng, n: usize, m: usize, tight: usize) -> OwnedQp {
    let f = DMatrix::from_fn(n, n, |_, _| rng.gen_range(-1.0..1.0));
    let mut h = &f * f.transpose();
    for i in 0..n {
        h[(i, i)] += 0.1 + rng.gen_range(0.0..1.0);
    }
    let g: Vec<f64> = (0..n).map(|_| rng.gen_range(-5.0..5.0)).collect();
    let a = DMatrix::from_fn(m, n, |_, _| rng.gen_range(-1.0..1.0));
    let z0: Vec<f64> = (0..n).map(|_| rng.gen_range(-0.8..0.8)).collect();
    let az0 = &a * DVector::from_column_slice(&z0);
    let mut l = vec![f64::NEG_INFINITY; m];
    let mut u = vec![f64::INFINITY; m];
    for i in 0..m {
        let v = az0[i];
        match rng.gen_range(0..10) {
            0 => {
                l[i] = v;
                u[i] = v;
            }
            1..=3 => l[i] = v - rng.gen_range(0.0..0.5),
            4..=6 => u[i] = v + rng.gen_range(0.0..0.5),
            7 | 8 => {
                l[i] = v - rng.gen_range(0.0..0.5);
                u[i] = v + rng.gen_range(0.0..0.5);
            }
            _ => {}
        }
    }
    let mut zl = vec![-1.0; n];
    let mut zu = vec![1.0; n];
    let t = tight.min(n);
    zl[..t].copy_from_slice(&z0[..t]);
    zu[..t].copy_from_slice(&z0[..t]);
    OwnedQp {
        h,
        g,
        a,
        l,
        u,
        zl,
        zu,
    }
}

/// A random feasible QP whose rows have `per_row` non-zeros each (at random columns): the
/// sparse storage of the solver is used below 30% density.
pub fn random_sparse_qp(rng: &mut ChaCha8Rng, n: usize, m: usize, per_row: usize) -> OwnedQp {
    let mut qp = random_qp(rng, n, m, 0);
    let z0: Vec<f64> = (0..n).map(|_| rng.gen_range(-0.8..0.8)).collect();
    for i in 0..m {
        let keep: Vec<usize> = (0..per_row).map(|_| rng.gen_range(0..n)).collect();
        for j in 0..n {
            if !keep.contains(&j) {
                qp.a[(i, j)] = 0.0;
            }
        }
        // Bounds around a point that satisfies the sparse rows.
        let v: f64 = (0..n).map(|j| qp.a[(i, j)] * z0[j]).sum();
        match rng.gen_range(0..4) {
            0 => {
                qp.l[i] = v;
                qp.u[i] = v;
            }
            1 => {
                qp.l[i] = v - rng.gen_range(0.0..0.3);
                qp.u[i] = f64::INFINITY;
            }
            2 => {
                qp.l[i] = f64::NEG_INFINITY;
                qp.u[i] = v + rng.gen_range(0.0..0.3);
            }
            _ => {
                qp.l[i] = v - rng.gen_range(0.0..0.3);
                qp.u[i] = v + rng.gen_range(0.0..0.3);
            }
        }
    }
    qp
}

/// KKT residual computed independently of the solver (with nalgebra):
/// max of stationarity, primal violation, wrong-sign multipliers and complementarity.
pub fn kkt_residual(qp: &OwnedQp, sol: &QpSolution) -> f64 {
    let z = DVector::from_column_slice(&sol.z);
    let lam = DVector::from_column_slice(&sol.row_multipliers);
    let mu = DVector::from_column_slice(&sol.bound_multipliers);
    let az = &qp.a * &z;
    let stat = &qp.h * &z + DVector::from_column_slice(&qp.g) + qp.a.transpose() * &lam + &mu;
    let mut r = stat.amax();
    let mut check = |v: f64, lo: f64, hi: f64, m: f64| {
        r = r.max(lo - v).max(v - hi);
        if m > 0.0 {
            r = r.max(if hi.is_finite() {
                m * (hi - v).abs()
            } else {
                m
            });
        }
        if m < 0.0 {
            r = r.max(if lo.is_finite() {
                -m * (v - lo).abs()
            } else {
                -m
            });
        }
    };
    for i in 0..qp.m() {
        check(az[i], qp.l[i], qp.u[i], lam[i]);
    }
    for j in 0..qp.n() {
        check(z[j], qp.zl[j], qp.zu[j], mu[j]);
    }
    r
}

/// Solves the QP with Clarabel (tight tolerances); returns (status, z, objective).
pub fn clarabel_solve(qp: &OwnedQp) -> (SolverStatus, Vec<f64>, f64) {
    let n = qp.n();
    let (mut ri, mut ci, mut vi) = (vec![], vec![], vec![]);
    for j in 0..n {
        for i in 0..=j {
            if qp.h[(i, j)] != 0.0 {
                ri.push(i);
                ci.push(j);
                vi.push(qp.h[(i, j)]);
            }
        }
    }
    let p = CscMatrix::new_from_triplets(n, n, ri, ci, vi);
    // Rows of the cone form A x + s = b: equalities first (zero cone), then a x ≤ b.
    let mut eq: Vec<(Vec<f64>, f64)> = vec![];
    let mut ineq: Vec<(Vec<f64>, f64)> = vec![];
    let row = |i: usize| -> Vec<f64> { (0..n).map(|j| qp.a[(i, j)]).collect() };
    let unit =
        |j: usize, s: f64| -> Vec<f64> { (0..n).map(|k| if k == j { s } else { 0.0 }).collect() };
    for i in 0..qp.m() {
        if qp.l[i] == qp.u[i] {
            eq.push((row(i), qp.l[i]));
            continue;
        }
        if qp.u[i].is_finite() {
            ineq.push((row(i), qp.u[i]));
        }
        if qp.l[i].is_finite() {
            ineq.push((row(i).iter().map(|v| -v).collect(), -qp.l[i]));
        }
    }
    for j in 0..n {
        if qp.zl[j] == qp.zu[j] {
            eq.push((unit(j, 1.0), qp.zl[j]));
            continue;
        }
        if qp.zu[j].is_finite() {
            ineq.push((unit(j, 1.0), qp.zu[j]));
        }
        if qp.zl[j].is_finite() {
            ineq.push((unit(j, -1.0), -qp.zl[j]));
        }
    }
    let (ne, ni) = (eq.len(), ineq.len());
    let all: Vec<(Vec<f64>, f64)> = eq.into_iter().chain(ineq).collect();
    let (mut ri, mut ci, mut vi) = (vec![], vec![], vec![]);
    let mut b = vec![];
    for (r, (coef, rhs)) in all.iter().enumerate() {
        for (j, v) in coef.iter().enumerate() {
            if *v != 0.0 {
                ri.push(r);
                ci.push(j);
                vi.push(*v);
            }
        }
        b.push(*rhs);
    }
    let a = CscMatrix::new_from_triplets(all.len(), n, ri, ci, vi);
    let mut cones = vec![];
    if ne > 0 {
        cones.push(SupportedConeT::ZeroConeT(ne));
    }
    if ni > 0 {
        cones.push(SupportedConeT::NonnegativeConeT(ni));
    }
    let settings = DefaultSettings {
        verbose: false,
        tol_gap_abs: 1e-12,
        tol_gap_rel: 1e-12,
        tol_feas: 1e-12,
        tol_ktratio: 1e-10,
        max_iter: 500,
        ..DefaultSettings::default()
    };
    let q = qp.g.clone();
    let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings).expect("clarabel setup");
    solver.solve();
    let z = solver.solution.x.clone();
    let obj = qp.objective(&z);
    (solver.solution.status, z, obj)
}
