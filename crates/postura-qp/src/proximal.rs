//! Proximal-point outer iterations for a positive semidefinite Hessian.
//!
//! When `H` is only positive semidefinite, the dual method runs on the strictly convex
//! subproblems
//!
//! ```text
//!     z_{k+1} = argmin ½ zᵀ H z + gᵀ z + ε/2 ‖z − z_k‖²   s.t. the constraints,
//! ```
//!
//! whose Hessian `H + εI` is factorized once: from one outer iteration to the next only the
//! linear term `g − ε z_k` changes, so the working set and its factorization carry over
//! (the subproblem resumes from the previous optimal working set). The iterates converge to
//! a solution of the semidefinite problem itself (Rockafellar 1976; as in DAQP, Arnström,
//! Bemporad & Axehill 2022). At a subproblem's solution the multipliers satisfy the KKT
//! conditions of the original problem up to a stationarity residual `ε (z_{k+1} − z_k)`;
//! the outer iterations stop when the verified residuals of the original problem are within
//! a thousandth of the tolerances (a point within the tolerances themselves is accepted when
//! the iterates stop moving or a limit is reached).
//!
//! When the problem is unbounded, the steps `z_{k+1} − z_k` tend to a constant direction of
//! zero curvature and decreasing cost along which every constraint stays satisfied; such a
//! direction, once checked against the data, is reported.

use crate::engine::{Act, Data, Engine, Outcome, Residuals, Tol};
use crate::linalg::{axpy, dot};
use nalgebra::DMatrixView;

/// How the outer iterations ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum ProxOutcome {
    /// Converged: the engine holds a verified solution of the original problem.
    Optimal,
    /// A subproblem, hence the problem, is infeasible (the engine holds the certificate).
    Infeasible,
    /// A direction of unbounded descent was found (in [`ProxWork::ray`]).
    Unbounded,
    /// The outer or the dual iteration limit was reached.
    MaxIterations,
    /// Non-finite numbers, or a subproblem that failed numerically.
    NumericalFailure,
}

/// Buffers of the outer iterations (reused across solves).
#[derive(Default, Debug)]
pub(crate) struct ProxWork {
    /// The linear term of the current subproblem, `g − ε z_k`.
    gk: Vec<f64>,
    /// The previous outer iterate z_k.
    zk: Vec<f64>,
    /// The last step and the one before.
    step: Vec<f64>,
    prev_step: Vec<f64>,
    /// H z (the original H).
    pub hz: Vec<f64>,
    /// The direction of an unbounded problem (‖·‖∞ = 1).
    pub ray: Vec<f64>,
    /// Outer iterations of the last run.
    pub outer: usize,
    /// Dual iterations of the last run, all subproblems together.
    pub inner: usize,
    /// The residuals of the original problem at the last outer iterate.
    pub residuals: Residuals,
}

/// Limits and tolerances of the outer iterations.
#[derive(Clone, Copy, Debug)]
pub(crate) struct ProxLimits {
    /// ε.
    pub eps: f64,
    /// Outer iteration limit.
    pub max_outer: usize,
    /// Verified tolerances on the original problem (primal, dual): a point within them is
    /// accepted when the iterations stop making progress or reach a limit.
    pub primal: f64,
    pub dual: f64,
}

/// The outer iterations go on while the residuals exceed this fraction of the tolerances.
const TARGET: f64 = 1e-3;

/// `out ← H z` for the column-major H.
#[inline(always)]
pub(crate) fn hess_times(h: DMatrixView<'_, f64>, z: &[f64], out: &mut Vec<f64>) {
    let n = z.len();
    out.clear();
    out.resize(n, 0.0);
    for (j, zj) in z.iter().enumerate() {
        if *zj != 0.0 {
            axpy(*zj, h.column(j).as_slice(), out);
        }
    }
}

/// Runs the outer iterations on the original problem `data` with Hessian `h`; the engine's
/// J is a factor of `(H + εI)⁻¹` and `initial` its first working set. Not inlined: one
/// copy (the kernels pick the AVX2 + FMA code at run time).
#[inline(never)]
pub(crate) fn run(
    engine: &mut Engine,
    data: &Data,
    h: DMatrixView<'_, f64>,
    initial: &[Act],
    tol: &Tol,
    lim: &ProxLimits,
    w: &mut ProxWork,
) -> ProxOutcome {
    let n = data.n;
    w.zk.clear();
    w.zk.resize(n, 0.0);
    w.gk.clear();
    w.gk.extend_from_slice(data.g);
    w.step.clear();
    w.step.resize(n, 0.0);
    w.prev_step.clear();
    w.prev_step.resize(n, 0.0);
    w.outer = 0;
    w.inner = 0;
    w.residuals = Residuals {
        primal: f64::INFINITY,
        dual: f64::INFINITY,
    };
    let mut steady = 0usize;
    let mut outcome = engine.run_cold(&Data { g: &w.gk, ..*data }, initial, tol);
    loop {
        w.inner += engine.iterations;
        w.outer += 1;
        match outcome {
            Outcome::Optimal => {}
            Outcome::Infeasible => return ProxOutcome::Infeasible,
            Outcome::MaxIterations => return ProxOutcome::MaxIterations,
            Outcome::NumericalFailure => return ProxOutcome::NumericalFailure,
        }
        hess_times(h, &engine.z, &mut w.hz);
        w.residuals = engine.residuals(data, &w.hz);
        let r = w.residuals;
        let within = |f: f64| r.primal <= f * lim.primal && r.dual <= f * lim.dual;
        if within(TARGET) {
            return ProxOutcome::Optimal;
        }
        if !w.residuals.dual.is_finite() {
            return ProxOutcome::NumericalFailure;
        }
        std::mem::swap(&mut w.step, &mut w.prev_step);
        for ((s, z), zk) in w.step.iter_mut().zip(&engine.z).zip(&w.zk) {
            *s = z - zk;
        }
        // A step that repeats itself: a candidate direction of unbounded descent.
        let smax = w.step.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let change = w
            .step
            .iter()
            .zip(&w.prev_step)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        steady = if smax > 0.0 && change <= 1e-6 * smax {
            steady + 1
        } else {
            0
        };
        if steady >= 3 && is_unbounded_ray(data, h, &w.step, &mut w.ray) {
            return ProxOutcome::Unbounded;
        }
        let stalled = smax == 0.0;
        if stalled || w.outer >= lim.max_outer || w.inner >= tol.max_iterations {
            return if within(1.0) {
                ProxOutcome::Optimal
            } else if stalled {
                ProxOutcome::NumericalFailure
            } else {
                ProxOutcome::MaxIterations
            };
        }
        w.zk.copy_from_slice(&engine.z);
        for ((gk, g), z) in w.gk.iter_mut().zip(data.g).zip(&w.zk) {
            *gk = g - lim.eps * z;
        }
        let left = Tol {
            max_iterations: tol.max_iterations - w.inner,
            ..*tol
        };
        outcome = engine.resume(&Data { g: &w.gk, ..*data }, &left);
    }
}

/// Whether `d` (normalized into `ray`) is a direction of zero curvature (`H d ≈ 0`) and
/// decreasing cost (`gᵀ d < 0`) along which no constraint with a finite bound is lost.
fn is_unbounded_ray(data: &Data, h: DMatrixView<'_, f64>, d: &[f64], ray: &mut Vec<f64>) -> bool {
    const TOL: f64 = 1e-8;
    let dmax = d.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if !(dmax > 0.0 && dmax.is_finite()) {
        return false;
    }
    ray.clear();
    ray.extend(d.iter().map(|v| v / dmax));
    let hmax = h.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let mut hd = Vec::new();
    hess_times(h, ray, &mut hd);
    if hd.iter().any(|v| v.abs() > TOL * hmax.max(1.0)) {
        return false;
    }
    let gmax = data.g.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if dot(data.g, ray) >= -TOL * gmax.max(1.0) {
        return false;
    }
    let rows = &data.rows;
    for i in 0..rows.m {
        let v = rows.value(i, ray) * rows.rnorm_inv[i];
        if (rows.l[i] > f64::NEG_INFINITY && v < -TOL) || (rows.u[i] < f64::INFINITY && v > TOL) {
            return false;
        }
    }
    (0..data.n).all(|j| {
        let v = ray[j];
        !((data.zl[j] > f64::NEG_INFINITY && v < -TOL) || (data.zu[j] < f64::INFINITY && v > TOL))
    })
}
