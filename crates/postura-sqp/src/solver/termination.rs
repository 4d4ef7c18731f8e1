//! Termination: the KKT test (16), the tolerances it uses, the violation measures, the
//! non-finite checks, and the result returned at the end of a solve.

use super::{IterationState, SqpSolver};
use crate::problem::Problem;
use crate::result::{KktResiduals, SolveResult, Status};
use nalgebra::DMatrix;
use postura_manifold::Manifold;
use std::time::Instant;

impl SqpSolver {
    /// (τ_x, τ_λ) = (τ_P (1 + ‖x‖∞), τ_D (1 + ‖λ‖∞)), with the last QP's multipliers when
    /// `with_qp`, else the current ones.
    pub(super) fn tolerances(&self, with_qp: bool) -> (f64, f64) {
        let s = &self.settings;
        let xn = inf_norm(&self.ws.x);
        let ln = inf_norm(if with_qp {
            &self.ws.lambda_qp
        } else {
            &self.ws.lambda
        });
        (
            s.primal_tolerance * (1.0 + xn),
            s.dual_tolerance * (1.0 + ln),
        )
    }

    /// KKT residuals at x with the last QP's multipliers (row and simple-bound ones).
    pub(super) fn kkt(&mut self, problem: &Problem) -> KktResiduals {
        let ws = &mut self.ws;
        let n = ws.n;
        let r = &mut ws.tmp;
        r.copy_from_slice(&ws.g);
        for i in 0..ws.m {
            let li = ws.lambda_qp[i];
            if li != 0.0 {
                for j in 0..n {
                    r[j] += ws.jac[(i, j)] * li;
                }
            }
        }
        // Multipliers of simple bounds count where the simple bound (not the trust
        // region) is the active one.
        if !ws.bounded.is_empty() {
            let (vlo, vhi, _) = problem.variable_bounds();
            for &(t, rr) in &ws.bounded {
                let at_lo = (ws.x[rr] + ws.z[t] - vlo[rr]).abs() <= 1e-12 * (1.0 + vlo[rr].abs());
                let at_hi = (ws.x[rr] + ws.z[t] - vhi[rr]).abs() <= 1e-12 * (1.0 + vhi[rr].abs());
                if at_lo || at_hi {
                    r[t] += ws.bound_mult[t];
                }
            }
        }
        problem.manifold().project_tangent(&ws.x, r);
        let (l, u) = (problem.lower(), problem.upper());
        let tau_x = self.settings.primal_tolerance * (1.0 + inf_norm(&ws.x));
        KktResiduals {
            stationarity: inf_norm(r),
            primal: max_violation(&ws.c, l, u),
            complementarity: complementarity(&ws.c, l, u, &ws.lambda_qp, tau_x),
            max_multiplier: inf_norm(&ws.lambda_qp),
        }
    }

    /// The KKT test (16) on the residuals at x with the last QP's multipliers: `Converged`
    /// when it holds with τ_λ = τ_D (1 + ‖λ‖∞), `ConvergedLargeMultipliers` when it holds
    /// so only because ‖λ‖∞ exceeds [`crate::SqpSettings::large_multiplier`] (it fails
    /// with ‖λ‖∞ capped there), None when it does not hold.
    pub(super) fn kkt_test(&self, kkt: &KktResiduals) -> Option<Status> {
        let (tau_x, tau_l) = self.tolerances(true);
        let dual_ok = |tau: f64| kkt.stationarity <= tau && kkt.complementarity <= tau;
        if !(kkt.primal <= tau_x && dual_ok(tau_l)) {
            return None;
        }
        let s = &self.settings;
        let capped = s.dual_tolerance * (1.0 + kkt.max_multiplier.min(s.large_multiplier));
        Some(if dual_ok(capped) {
            Status::Converged
        } else {
            Status::ConvergedLargeMultipliers
        })
    }

    /// The result: the current point on success, the best point otherwise, with the KKT
    /// residuals and the message of `status`.
    pub(super) fn finish(
        &mut self,
        problem: &mut Problem,
        mut st: IterationState,
        status: Status,
        t_start: Instant,
    ) -> SolveResult {
        let converged = matches!(
            status,
            Status::Converged | Status::ConvergedLargeMultipliers
        );
        if !converged {
            let (bv, bf) = st.best;
            if super::acceptance::better(bv, bf, (st.v, st.f), self.tolerances(false).0) {
                self.ws.x.copy_from_slice(&self.ws.best_x);
                self.ws.lambda.copy_from_slice(&self.ws.best_lambda);
            }
        }
        let m = self.ws.m;
        let (x, lambda) = (self.ws.x.clone(), self.ws.lambda.clone());
        let mut c = vec![0.0; m];
        let mut g = vec![0.0; self.ws.n];
        let mut jac = DMatrix::zeros(m, self.ws.n);
        let cost = problem.evaluate_all(&x, &mut c, &mut g, &mut jac, None);
        st.stats.evaluations += 1;
        let kkt = kkt_residuals(problem, &x, &c, &g, &jac, &lambda);
        let max_violation = max_violation(&c, problem.lower(), problem.upper());
        let message = self.message(problem, status, &st, &kkt, (&c, max_violation));
        st.stats.total_time = t_start.elapsed();
        SolveResult {
            status,
            message,
            x,
            multipliers: lambda,
            cost,
            constraint_values: c,
            max_violation,
            iterations: st.iterations,
            restoration_iterations: st.restoration_iterations,
            kkt,
            log: st.log,
            iterates: st.iterates,
            stats: st.stats,
            failed_attempts: Vec::new(),
        }
    }

    /// The human-readable explanation of `status`; `(c, max_violation)` at the returned
    /// point.
    fn message(
        &self,
        problem: &Problem,
        status: Status,
        st: &IterationState,
        kkt: &KktResiduals,
        (c, max_violation): (&[f64], f64),
    ) -> String {
        let iterations = st.iterations;
        let set = &self.settings;
        match status {
            Status::Converged => format!("converged in {iterations} iterations"),
            Status::ConvergedLargeMultipliers => format!(
                "stopped in {iterations} iterations at a feasible point where (16) holds only \
                 to tolerances scaled by multipliers up to {:.1e}",
                kkt.max_multiplier
            ),
            Status::MaxIterations => {
                format!("{} iterations without convergence", set.max_iterations)
            }
            Status::MaxRestorationIterations => format!(
                "restoration did not make the QP feasible within {} iterations",
                set.max_restoration_iterations
            ),
            Status::SocFailure => "the second-order correction QP failed".into(),
            Status::RestorationFailure => {
                let worst = worst_row(c, problem.lower(), problem.upper());
                match worst.and_then(|r| problem.constraint_name_of_row(r).map(|n| (r, n.to_string()))) {
                Some((r, name)) => format!(
                    "locally infeasible: restoration stalled with violation {max_violation:.3e}; most violated: '{name}' (row {r})"
                ),
                None => format!("locally infeasible: restoration stalled with violation {max_violation:.3e}"),
            }
            }
            Status::QpFailure => "the QP solver failed".into(),
            Status::SmallTrustRegion => {
                "the trust region shrank below rho_min without an acceptable step".into()
            }
            Status::NonFiniteFunction => match &st.nan_seen {
                Some(n) => format!("function '{n}' returned a non-finite value"),
                None => "a function returned a non-finite value".into(),
            },
            Status::BadProblem => "bad problem definition".into(),
        }
    }
}

/// ‖v‖∞.
pub(super) fn inf_norm(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |a, b| a.max(b.abs()))
}

/// Summed violation v = Σ v_i (Sec. III-B).
pub(super) fn violation(c: &[f64], l: &[f64], u: &[f64]) -> f64 {
    c.iter()
        .zip(l)
        .zip(u)
        .map(|((c, l), u)| (l - c).max(0.0) + (c - u).max(0.0))
        .sum()
}

pub(super) fn max_violation(c: &[f64], l: &[f64], u: &[f64]) -> f64 {
    c.iter()
        .zip(l)
        .zip(u)
        .map(|((c, l), u)| (l - c).max(0.0).max((c - u).max(0.0)))
        .fold(0.0, f64::max)
}

fn worst_row(c: &[f64], l: &[f64], u: &[f64]) -> Option<usize> {
    let mut best = None;
    let mut worst = 0.0;
    for i in 0..c.len() {
        let vi = (l[i] - c[i]).max(0.0).max((c[i] - u[i]).max(0.0));
        if vi > worst {
            worst = vi;
            best = Some(i);
        }
    }
    best
}

pub(super) fn problem_name_of_nan(problem: &Problem, c: &[f64]) -> Option<String> {
    match c.iter().position(|v| !v.is_finite()) {
        Some(r) => problem.constraint_name_of_row(r).map(str::to_string),
        None => problem
            .costs
            .iter()
            .find(|t| !t.value[0].is_finite())
            .map(|t| t.function.name().to_string())
            .or_else(|| Some("(unknown)".to_string())),
    }
}

pub(super) fn non_finite_function(
    problem: &Problem,
    f: f64,
    c: &[f64],
    g: &[f64],
    jac: &DMatrix<f64>,
) -> Option<String> {
    if !f.is_finite() || g.iter().any(|v| !v.is_finite()) {
        return Some(
            problem
                .costs
                .iter()
                .find(|t| !t.value[0].is_finite())
                .map(|t| t.function.name().to_string())
                .unwrap_or_else(|| "cost".to_string()),
        );
    }
    if let Some(r) = c.iter().position(|v| !v.is_finite()) {
        return problem.constraint_name_of_row(r).map(str::to_string);
    }
    // `jac` comes from the last evaluation, which checked the blocks it wrote (the rest is
    // zero); locate the row only when something is wrong.
    if problem.jacobian_finite {
        return None;
    }
    if let Some(k) = jac.as_slice().iter().position(|v| !v.is_finite()) {
        return problem
            .constraint_name_of_row(k % jac.nrows().max(1))
            .map(str::to_string);
    }
    None
}

/// KKT residuals (16) at x with multipliers λ (no bound information: the simple bounds'
/// multipliers are estimated from the gradient sign on bounded coordinates).
fn kkt_residuals(
    problem: &Problem,
    x: &[f64],
    c: &[f64],
    g: &[f64],
    jac: &DMatrix<f64>,
    lambda: &[f64],
) -> KktResiduals {
    let man = problem.manifold();
    let n = g.len();
    let mut r = g.to_vec();
    for i in 0..jac.nrows() {
        if lambda[i] != 0.0 {
            for j in 0..n {
                r[j] += jac[(i, j)] * lambda[i];
            }
        }
    }
    // Coordinates at a simple bound may carry a multiplier of the right sign.
    let (lo, hi, has) = problem.variable_bounds();
    if has {
        for v in 0..man.len() {
            let p = man.part(v);
            if p.repr_size() == p.tangent_size() {
                for (t, rr) in man.tangent_range(v).zip(man.repr_range(v)) {
                    let tol = 1e-9 * (1.0 + x[rr].abs());
                    if x[rr] <= lo[rr] + tol && r[t] > 0.0 {
                        r[t] = 0.0;
                    }
                    if x[rr] >= hi[rr] - tol && r[t] < 0.0 {
                        r[t] = 0.0;
                    }
                }
            }
        }
    }
    man.project_tangent(x, &mut r);
    let (l, u) = (problem.lower(), problem.upper());
    KktResiduals {
        stationarity: inf_norm(&r),
        primal: max_violation(c, l, u),
        complementarity: complementarity(c, l, u, lambda, 1e-8 * (1.0 + inf_norm(x))),
        max_multiplier: inf_norm(lambda),
    }
}

/// Largest complementarity defect of (16): on a row within τ_x of its lower bound (or
/// below it) λ_i may be negative, within τ_x of its upper bound positive, and on a row
/// strictly inside [l_i + τ_x, u_i − τ_x] it must vanish; the defect is the part of λ_i
/// outside what its case allows (equality rows have none).
pub(super) fn complementarity(c: &[f64], l: &[f64], u: &[f64], lambda: &[f64], tau_x: f64) -> f64 {
    let mut worst: f64 = 0.0;
    for i in 0..c.len() {
        if l[i] == u[i] {
            continue;
        }
        let li = lambda[i];
        let at_lower = (c[i] - l[i]).abs() <= tau_x || c[i] < l[i];
        let at_upper = (c[i] - u[i]).abs() <= tau_x || c[i] > u[i];
        let defect = match (at_lower, at_upper) {
            (true, true) => 0.0,
            (true, false) => li.max(0.0),
            (false, true) => (-li).max(0.0),
            (false, false) => li.abs(),
        };
        worst = worst.max(defect);
    }
    worst
}
