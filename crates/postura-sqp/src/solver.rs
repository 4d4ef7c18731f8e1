//! The SQP loop on manifolds (paper Fig. 5): QP (18)–(19) with an anisotropic trust
//! region, Fletcher–Leyffer filter, restoration (20)–(21) with second-order correction,
//! quasi-Newton Hessians with vector transport and Bunch–Kaufman regularization.

use crate::bunch_kaufman::{regularized_factor, BunchKaufman};
use crate::filter::Filter;
use crate::hessian::QuasiNewton;
use crate::problem::Problem;
use crate::result::{IterationRecord, KktResiduals, Phase, SolveResult, SolveStats, Status};
use crate::settings::{HessianMode, HessianUpdate, SqpSettings};
use nalgebra::DMatrix;
use postura_manifold::Manifold;
use postura_qp::{
    ActiveBound, ActiveSet, ColumnPattern, Hessian, Infeasibility, QpProblem, QpSolver, QpStatus,
};
use std::time::Instant;

/// Which rows of the restoration problem (20)–(21) are relaxed.
#[derive(Clone, Debug, Default, PartialEq)]
struct RestorationSets {
    /// I_l: rows whose lower bound is dropped and whose violation is minimized.
    lower: Vec<usize>,
    /// I_u: rows whose upper bound is dropped and whose violation is minimized.
    upper: Vec<usize>,
}

/// QPs that take every row without screening after a screening that kept them all.
const SCREEN_SKIP: u32 = 7;

/// What the QP is built for.
#[derive(Clone, Copy, Debug, PartialEq)]
enum QpKind {
    Main,
    Restoration,
}

/// Result of one QP solve, copied out of the QP solver.
#[derive(Clone, Copy, Debug, PartialEq)]
enum QpOutcome {
    Optimal,
    Infeasible,
    Failed(QpStatus),
}

/// Buffers sized for one problem structure; reused across solves.
#[derive(Default)]
struct Workspace {
    n: usize,
    r: usize,
    m: usize,
    k: usize,
    x: Vec<f64>,
    x_trial: Vec<f64>,
    c: Vec<f64>,
    c_trial: Vec<f64>,
    g: Vec<f64>,
    g_trial: Vec<f64>,
    jac: DMatrix<f64>,
    jac_trial: DMatrix<f64>,
    cost_grads: DMatrix<f64>,
    cost_grads_trial: DMatrix<f64>,
    lambda: Vec<f64>,
    lambda_qp: Vec<f64>,
    /// Multipliers of the restoration Lagrangian φ + λᵀc.
    lambda_rest: Vec<f64>,
    /// ∇φ of the restoration objective at x and at the trial point (n × 1).
    grad_phi: DMatrix<f64>,
    grad_phi_trial: DMatrix<f64>,
    bound_mult: Vec<f64>,
    /// SOC: the second-order residual d and the multipliers before the corrected QP.
    soc_shift: Vec<f64>,
    saved_lambda: Vec<f64>,
    z: Vec<f64>,
    z_soc: Vec<f64>,
    a: DMatrix<f64>,
    l_qp: Vec<f64>,
    u_qp: Vec<f64>,
    /// Shifted (and relaxed) bounds of every constraint row, before pruning.
    row_l: Vec<f64>,
    row_u: Vec<f64>,
    /// Range of J_i z over the box, per row.
    row_lo: Vec<f64>,
    row_hi: Vec<f64>,
    /// Problem rows kept in the current QP, in QP order.
    qp_rows: Vec<usize>,
    /// QPs left before the row screening runs again: after a screening that kept every row
    /// (cube stacking), the next few QPs take all rows without the O(m·n) screening pass.
    /// Rows the screening would drop cannot become active in the box, so keeping them
    /// changes no QP solution.
    screen_countdown: u32,
    /// The warm start restricted to the kept rows.
    warm: ActiveSet,
    zl: Vec<f64>,
    zu: Vec<f64>,
    g_qp: Vec<f64>,
    h: DMatrix<f64>,
    f: DMatrix<f64>,
    /// The H (and μ_min) `f` was computed from: after a rejected step the same H comes
    /// again and its O(n³) factorization is skipped.
    h_factored: DMatrix<f64>,
    h_factored_mu: Option<f64>,
    /// The last QP had H itself (in `h`) with the approximation's inverse factor, not `f`.
    qp_hessian_in_h: bool,
    typical: Vec<f64>,
    box_lo: Vec<f64>,
    box_hi: Vec<f64>,
    /// (tangent index, repr index) of coordinates with simple bounds.
    bounded: Vec<(usize, usize)>,
    grad_l: Vec<f64>,
    grad_l_new: Vec<f64>,
    s: Vec<f64>,
    tmp: Vec<f64>,
    active: Option<ActiveSet>,
    active_rest: Option<ActiveSet>,
    /// The last diagnosis of an infeasible main QP, in problem rows (m + k): the warm start
    /// of the next one within the same restoration phase.
    diag: Option<Infeasibility>,
    /// Its renumbering to the current QP's rows.
    diag_qp: Infeasibility,
    /// QP row of each problem row (u32::MAX when left out).
    qp_index: Vec<u32>,
    best_x: Vec<f64>,
    best_lambda: Vec<f64>,
    linear_rows: Vec<bool>,
    /// Where the constraint Jacobian may be non-zero, column by column (the rows of the
    /// terms depending on each tangent coordinate): the QP then reads only there.
    pattern_ptr: Vec<usize>,
    pattern_ranges: Vec<(usize, usize)>,
    /// The constraint term of each row.
    row_term: Vec<usize>,
    /// The pattern of the kept rows (renumbered), and the renumbering: `qp_pos[i]` is the
    /// number of kept rows before problem row `i`.
    qp_pattern_ptr: Vec<usize>,
    qp_pattern_ranges: Vec<(usize, usize)>,
    qp_pos: Vec<usize>,
}

/// The SQP solver: settings plus a workspace reused across solves of problems of the
/// same structure (no reallocation when the sizes repeat).
pub struct SqpSolver {
    settings: SqpSettings,
    qp: QpSolver,
    bk: BunchKaufman,
    ws: Workspace,
    /// Diagnosis of the last infeasible QP.
    pending_sets: Option<RestorationSets>,
    /// The sets of the running restoration phase (for its SOC).
    current_sets: Option<RestorationSets>,
}

impl SqpSolver {
    /// A solver with the given settings.
    pub fn new(settings: SqpSettings) -> Self {
        let qp = QpSolver::new(settings.qp.clone());
        Self {
            settings,
            qp,
            bk: BunchKaufman::default(),
            ws: Workspace::default(),
            pending_sets: None,
            current_sets: None,
        }
    }

    /// The settings.
    pub fn settings(&self) -> &SqpSettings {
        &self.settings
    }

    /// Mutable settings (take effect at the next solve).
    pub fn settings_mut(&mut self) -> &mut SqpSettings {
        &mut self.settings
    }

    /// Solves the problem from its initial point, with zero initial multipliers.
    pub fn solve(&mut self, problem: &mut Problem) -> SolveResult {
        if let Some(r) = self.bad_settings(problem) {
            return r;
        }
        self.solve_impl(problem, None)
    }

    /// The [`Status::BadProblem`] result naming the invalid setting, if any.
    fn bad_settings(&self, problem: &Problem) -> Option<SolveResult> {
        let e = self.settings.check().err()?;
        let mut r = self.failure_result(problem, Status::BadProblem);
        r.message = e;
        Some(r)
    }

    /// Solves the problem from its initial point with the given initial multipliers
    /// (one per constraint row), e.g. from a previous solve of a nearby problem.
    pub fn solve_with_multipliers(&mut self, problem: &mut Problem, lambda: &[f64]) -> SolveResult {
        if let Some(r) = self.bad_settings(problem) {
            return r;
        }
        if lambda.len() != problem.constraint_rows() {
            let mut r = self.failure_result(problem, Status::BadProblem);
            r.message = format!(
                "initial multipliers: {} given, the problem has {} constraint rows",
                lambda.len(),
                problem.constraint_rows()
            );
            return r;
        }
        self.solve_impl(problem, Some(lambda))
    }

    fn failure_result(&self, problem: &Problem, status: Status) -> SolveResult {
        SolveResult {
            status,
            message: String::new(),
            x: problem.initial_point().to_vec(),
            multipliers: vec![0.0; problem.constraint_rows()],
            cost: f64::NAN,
            constraint_values: vec![f64::NAN; problem.constraint_rows()],
            max_violation: f64::NAN,
            iterations: 0,
            restoration_iterations: 0,
            kkt: KktResiduals::default(),
            log: Vec::new(),
            stats: SolveStats::default(),
            failed_attempts: Vec::new(),
        }
    }

    fn prepare(&mut self, problem: &Problem) {
        let man = problem.manifold();
        let (n, r, m, k) = (
            man.tangent_size(),
            man.repr_size(),
            problem.constraint_rows(),
            man.tangent_constraint_count(),
        );
        let nc = problem.cost_term_count();
        let ws = &mut self.ws;
        if ws.n != n || ws.r != r || ws.m != m || ws.k != k || ws.cost_grads.ncols() != nc {
            *ws = Workspace {
                n,
                r,
                m,
                k,
                x: vec![0.0; r],
                x_trial: vec![0.0; r],
                c: vec![0.0; m],
                c_trial: vec![0.0; m],
                g: vec![0.0; n],
                g_trial: vec![0.0; n],
                jac: DMatrix::zeros(m, n),
                jac_trial: DMatrix::zeros(m, n),
                cost_grads: DMatrix::zeros(n, nc),
                cost_grads_trial: DMatrix::zeros(n, nc),
                lambda: vec![0.0; m],
                lambda_qp: vec![0.0; m],
                lambda_rest: vec![0.0; m],
                grad_phi: DMatrix::zeros(n, 1),
                grad_phi_trial: DMatrix::zeros(n, 1),
                bound_mult: vec![0.0; n],
                soc_shift: vec![0.0; m],
                saved_lambda: vec![0.0; m],
                z: vec![0.0; n],
                z_soc: vec![0.0; n],
                a: DMatrix::zeros(m + k, n),
                l_qp: vec![0.0; m + k],
                u_qp: vec![0.0; m + k],
                row_l: vec![0.0; m],
                row_u: vec![0.0; m],
                row_lo: vec![0.0; m],
                row_hi: vec![0.0; m],
                qp_rows: Vec::with_capacity(m),
                screen_countdown: 0,
                warm: ActiveSet::default(),
                zl: vec![0.0; n],
                zu: vec![0.0; n],
                g_qp: vec![0.0; n],
                h: DMatrix::zeros(n, n),
                f: DMatrix::zeros(n, n),
                h_factored: DMatrix::zeros(n, n),
                h_factored_mu: None,
                qp_hessian_in_h: false,
                typical: vec![0.0; n],
                box_lo: vec![0.0; n],
                box_hi: vec![0.0; n],
                bounded: Vec::new(),
                grad_l: vec![0.0; n],
                grad_l_new: vec![0.0; n],
                s: vec![0.0; n],
                tmp: vec![0.0; n],
                active: None,
                active_rest: None,
                diag: None,
                diag_qp: Infeasibility::default(),
                qp_index: Vec::new(),
                best_x: vec![0.0; r],
                best_lambda: vec![0.0; m],
                linear_rows: Vec::new(),
                pattern_ptr: Vec::new(),
                pattern_ranges: Vec::new(),
                row_term: Vec::new(),
                qp_pattern_ptr: Vec::new(),
                qp_pattern_ranges: Vec::new(),
                qp_pos: Vec::new(),
            };
        }
        ws.typical.copy_from_slice(problem.typical_step());
        ws.bounded.clear();
        let (lo, hi, has) = problem.variable_bounds();
        if has {
            for v in 0..man.len() {
                let p = man.part(v);
                if p.repr_size() == p.tangent_size() {
                    for (t, rr) in man.tangent_range(v).zip(man.repr_range(v)) {
                        if lo[rr].is_finite() || hi[rr].is_finite() {
                            ws.bounded.push((t, rr));
                        }
                    }
                }
            }
        }
        ws.linear_rows = problem.linear_rows();
        jacobian_pattern(problem, &mut ws.pattern_ptr, &mut ws.pattern_ranges);
        ws.row_term.clear();
        ws.row_term.resize(m, 0);
        for (t, term) in problem.constraints.iter().enumerate() {
            ws.row_term[term.rows.clone()]
                .iter_mut()
                .for_each(|v| *v = t);
        }
        ws.active = None;
        ws.active_rest = None;
        ws.screen_countdown = 0;
        ws.diag = None;
    }

    fn make_hessian(
        &self,
        problem: &Problem,
        kind: HessianUpdate,
        mode: HessianMode,
    ) -> QuasiNewton {
        let vars = |args: &[crate::problem::VariableId]| args.iter().map(|a| a.0).collect();
        let cost_vars: Vec<Vec<usize>> = problem.costs.iter().map(|t| vars(&t.args)).collect();
        let cons_vars: Vec<Vec<usize>> =
            problem.constraints.iter().map(|t| vars(&t.args)).collect();
        let rows: Vec<_> = problem.constraints.iter().map(|t| t.rows.clone()).collect();
        QuasiNewton::new(
            problem.manifold(),
            kind,
            mode,
            self.settings.initial_hessian_scale,
            problem.initial_curvature(),
            &cost_vars,
            &cons_vars,
            &rows,
            (problem.lower(), problem.upper()),
            !self.settings.regularize_bfgs,
        )
    }

    fn solve_impl(&mut self, problem: &mut Problem, lambda0: Option<&[f64]>) -> SolveResult {
        let t_start = Instant::now();
        self.prepare(problem);
        let mut stats = SolveStats::default();
        let mut log = Vec::new();
        let set = self.settings.clone();
        *self.qp.settings_mut() = set.qp.clone();
        let individual = set.hessian_mode == HessianMode::Individual;
        let mut hmain = self.make_hessian(problem, set.hessian_update, set.hessian_mode);
        let m = self.ws.m;

        // Initial point and evaluation.
        self.ws.x.copy_from_slice(problem.initial_point());
        match lambda0 {
            Some(l) => self.ws.lambda.copy_from_slice(l),
            None => self.ws.lambda.fill(0.0),
        }
        let mut f = {
            let t = Instant::now();
            let ws = &mut self.ws;
            // Both Jacobian buffers are zeroed once here; the evaluations then write their
            // blocks only (`Problem::evaluate_all_into`).
            ws.jac.as_mut_slice().fill(0.0);
            ws.jac_trial.as_mut_slice().fill(0.0);
            let fv = problem.evaluate_all_into(
                &ws.x,
                &mut ws.c,
                &mut ws.g,
                &mut ws.jac,
                individual.then_some(&mut ws.cost_grads),
                false,
            );
            stats.evaluations += 1;
            stats.evaluation_time += t.elapsed();
            fv
        };
        if let Some(name) = non_finite_function(problem, f, &self.ws.c, &self.ws.g, &self.ws.jac) {
            let mut r = self.failure_result(problem, Status::NonFiniteFunction);
            r.message = format!("function '{name}' is not finite at the initial point");
            r.stats.total_time = t_start.elapsed();
            return r;
        }
        let mut v = violation(&self.ws.c, problem.lower(), problem.upper());
        let ceiling = 1e4 * v.max(1.0);
        let mut filter = Filter::new(set.filter_margin, ceiling);
        let mut rho = set.rho_initial;
        let mut iterations = 0usize;
        let mut restoration_iterations = 0usize;
        let mut best = (v, f);
        self.ws.best_x.copy_from_slice(&self.ws.x);
        self.ws.best_lambda.copy_from_slice(&self.ws.lambda);
        let mut nan_seen: Option<String> = None;
        // A QP solution carried over from the end of a restoration phase.
        let mut carried_qp = false;
        let mut last_reset = 0usize;
        let mut last_rejected = false;
        let mut qp_failure_reset = false;

        // A restoration phase to run next: its sets, and its Hessian when resumed.
        let mut restoration: Option<(RestorationSets, Option<QuasiNewton>)> = None;
        // The sets and Hessian of the phase that just ended, for the one main iteration
        // after it (a rejected step there resumes the phase).
        let mut resumable: Option<(RestorationSets, QuasiNewton)> = None;

        let status = loop {
            if let Some((sets, resume)) = restoration.take() {
                let rest = self.restoration(
                    problem,
                    &mut hmain,
                    sets,
                    &mut rho,
                    &mut iterations,
                    &mut restoration_iterations,
                    &mut f,
                    &mut v,
                    &mut stats,
                    &mut log,
                    &mut best,
                    resume,
                );
                match rest {
                    Ok(ended) => {
                        filter.force(f, v);
                        carried_qp = true;
                        resumable = Some(ended);
                    }
                    Err(s) => break s,
                }
            }
            if iterations >= set.max_iterations {
                break Status::MaxIterations;
            }
            iterations += 1;

            // QP (18)–(19) at x.
            let prev_rejected = last_rejected;
            let just_restored = resumable.take();
            let outcome = if carried_qp {
                carried_qp = false;
                QpOutcome::Optimal
            } else {
                self.assemble_and_solve(problem, &hmain, QpKind::Main, rho, None, None, &mut stats)
            };
            match outcome {
                QpOutcome::Failed(s) => {
                    push_log(
                        &mut log,
                        &set,
                        iterations,
                        Phase::Main,
                        f,
                        v,
                        rho,
                        0.0,
                        f64::NAN,
                        s,
                        false,
                    );
                    // A QP that fails numerically is most often one whose quasi-Newton
                    // Hessian has blown up (huge multipliers of nearly dependent rows make
                    // huge y); restart the approximation once before giving up.
                    if !qp_failure_reset {
                        qp_failure_reset = true;
                        hmain.reset();
                        self.ws.active = None;
                        continue;
                    }
                    break Status::QpFailure;
                }
                QpOutcome::Infeasible => {
                    push_log(
                        &mut log,
                        &set,
                        iterations,
                        Phase::Main,
                        f,
                        v,
                        rho,
                        0.0,
                        f64::NAN,
                        QpStatus::Infeasible,
                        false,
                    );
                    // Restoration phase (Sec. III-C), with the sets of this diagnosis.
                    match self.take_sets() {
                        Some(sets) => {
                            restoration = Some((sets, None));
                            continue;
                        }
                        None => break Status::QpFailure,
                    }
                }
                QpOutcome::Optimal => {}
            }

            // KKT test (16) at x with the QP multipliers.
            let kkt = self.kkt(problem);
            let step_norm = inf_norm(&self.ws.z);
            let (tau_x, tau_l) = self.tolerances(true);
            if kkt.stationarity <= tau_l && kkt.primal <= tau_x && kkt.complementarity <= tau_l {
                self.ws.lambda.copy_from_slice(&self.ws.lambda_qp);
                push_log(
                    &mut log,
                    &set,
                    iterations,
                    Phase::Main,
                    f,
                    v,
                    rho,
                    step_norm,
                    kkt.stationarity,
                    QpStatus::Optimal,
                    true,
                );
                break Status::Converged;
            }

            // Trial point.
            let predicted = self.predicted_reduction();
            let hit_tr = self.step_hits_trust_region(rho);
            let trial = self.evaluate_trial(problem, individual, &mut stats, false);
            let accepted = match trial {
                None => {
                    nan_seen = problem_name_of_nan(problem, &self.ws.c_trial);
                    false
                }
                Some((ft, vt)) => {
                    let ok = fl_accept(&filter, &set, f, v, ft, vt, predicted);
                    if ok.accept {
                        if ok.h_type {
                            filter.add(f, v);
                        }
                        self.accept_trial(problem, &mut hmain, false, &mut stats);
                        f = ft;
                        v = vt;
                        if hit_tr && !(prev_rejected && set.cautious_growth) {
                            rho = (2.0 * rho).min(set.rho_max);
                        }
                        if better(v, f, best, self.tolerances(false).0) {
                            best = (v, f);
                            self.ws.best_x.copy_from_slice(&self.ws.x);
                            self.ws.best_lambda.copy_from_slice(&self.ws.lambda);
                        }
                    }
                    ok.accept
                }
            };
            push_log(
                &mut log,
                &set,
                iterations,
                Phase::Main,
                f,
                v,
                rho,
                step_norm,
                kkt.stationarity,
                QpStatus::Optimal,
                accepted,
            );
            last_rejected = !accepted;
            if accepted {
                qp_failure_reset = false;
            }
            if !accepted && set.resume_restoration {
                let tau_x = set.primal_tolerance * (1.0 + inf_norm(&self.ws.x));
                let pending = just_restored
                    .filter(|(sets, _)| rest_violation(&self.ws.c, problem, sets) > 1e3 * tau_x);
                if let Some((sets, h)) = pending {
                    // The first main step after a restoration phase failed: the phase
                    // was left too early; resume it (same sets and Hessian) rather than
                    // shrink into an infeasible QP and diagnose it again.
                    restoration = Some((sets, Some(h)));
                    continue;
                }
            }
            if !accepted {
                if set.soc_in_main_phase && trial.is_some() {
                    match self.try_soc(
                        problem,
                        &hmain,
                        QpKind::Main,
                        rho,
                        &filter,
                        f,
                        v,
                        individual,
                        &mut stats,
                    ) {
                        Ok(Some((ft, vt, h_type))) => {
                            if h_type {
                                filter.add(f, v);
                            }
                            self.accept_trial(problem, &mut hmain, true, &mut stats);
                            f = ft;
                            v = vt;
                            push_log(
                                &mut log,
                                &set,
                                iterations,
                                Phase::Soc,
                                f,
                                v,
                                rho,
                                inf_norm(&self.ws.z_soc),
                                f64::NAN,
                                QpStatus::Optimal,
                                true,
                            );
                            continue;
                        }
                        Ok(None) => {}
                        Err(s) => break s,
                    }
                }
                // A tiny rejected step means the quasi-Newton model is poor (typically
                // badly scaled curvature from noisy late updates): restart it once in a while.
                if step_norm <= 1e-8 * (1.0 + inf_norm(&self.ws.x)) && iterations >= last_reset + 10
                {
                    hmain.reset();
                    last_reset = iterations;
                    rho = set.rho_initial;
                    continue;
                }
                if rho <= set.rho_min {
                    break if nan_seen.is_some() {
                        Status::NonFiniteFunction
                    } else {
                        Status::SmallTrustRegion
                    };
                }
                rho = self.shrunk_radius(rho);
            }
        };

        // Result: the current point on success, the best point otherwise.
        let converged = status == Status::Converged;
        if !converged {
            let (bv, bf) = best;
            if better(bv, bf, (v, f), self.tolerances(false).0) {
                self.ws.x.copy_from_slice(&self.ws.best_x);
                self.ws.lambda.copy_from_slice(&self.ws.best_lambda);
            }
        }
        let (x, lambda) = (self.ws.x.clone(), self.ws.lambda.clone());
        let mut c = vec![0.0; m];
        let mut g = vec![0.0; self.ws.n];
        let mut jac = DMatrix::zeros(m, self.ws.n);
        let cost = problem.evaluate_all(&x, &mut c, &mut g, &mut jac, None);
        stats.evaluations += 1;
        let kkt = kkt_residuals(problem, &x, &c, &g, &jac, &lambda);
        let max_violation = max_violation(&c, problem.lower(), problem.upper());
        let message = match status {
            Status::Converged => format!("converged in {iterations} iterations"),
            Status::MaxIterations => {
                format!("{} iterations without convergence", set.max_iterations)
            }
            Status::MaxRestorationIterations => format!(
                "restoration did not make the QP feasible within {} iterations",
                set.max_restoration_iterations
            ),
            Status::SocFailure => "the second-order correction QP failed".into(),
            Status::RestorationFailure => {
                let worst = worst_row(&c, problem.lower(), problem.upper());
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
            Status::NonFiniteFunction => match &nan_seen {
                Some(n) => format!("function '{n}' returned a non-finite value"),
                None => "a function returned a non-finite value".into(),
            },
            Status::BadProblem => "bad problem definition".into(),
        };
        stats.total_time = t_start.elapsed();
        SolveResult {
            status,
            message,
            x,
            multipliers: lambda,
            cost,
            constraint_values: c,
            max_violation,
            iterations,
            restoration_iterations,
            kkt,
            log,
            stats,
            failed_attempts: Vec::new(),
        }
    }

    fn tolerances(&self, with_qp: bool) -> (f64, f64) {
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

    /// Builds QP (18)–(19) (or the restoration QP) at the current x and solves it. On
    /// success the step is in `ws.z` (or `ws.z_soc` when `soc_shift` is given) and the
    /// multipliers in `ws.lambda_qp` / `ws.bound_mult`.
    ///
    /// Rows that cannot become active anywhere in the box zl ≤ z ≤ zu (their linearization
    /// stays strictly inside [l, u] over the whole box) are left out of the QP: this is
    /// exact, and cheap to test (O(n) per row), and it removes most collision and
    /// box-plane rows far from contact.
    fn assemble_and_solve(
        &mut self,
        problem: &Problem,
        hess: &QuasiNewton,
        kind: QpKind,
        rho: f64,
        sets: Option<&RestorationSets>,
        soc_shift: Option<&[f64]>,
        stats: &mut SolveStats,
    ) -> QpOutcome {
        let ws = &mut self.ws;
        let man = problem.manifold();
        let (n, m, k) = (ws.n, ws.m, ws.k);
        // Trust region ∩ validity box ∩ simple bounds (Sec. III-B).
        man.validity_box(&ws.x, &mut ws.box_lo, &mut ws.box_hi);
        for j in 0..n {
            let t = rho * ws.typical[j];
            ws.zl[j] = ws.box_lo[j].max(-t);
            ws.zu[j] = ws.box_hi[j].min(t);
        }
        if !ws.bounded.is_empty() {
            let (vlo, vhi, _) = problem.variable_bounds();
            for &(t, r) in &ws.bounded {
                ws.zl[t] = ws.zl[t].max(vlo[r] - ws.x[r]).min(0.0);
                ws.zu[t] = ws.zu[t].min(vhi[r] - ws.x[r]).max(0.0);
            }
        }
        // Row bounds, shifted by c (and by the SOC residual), relaxed in restoration.
        let (lo, up) = (problem.lower(), problem.upper());
        for i in 0..m {
            let shift = ws.c[i] + soc_shift.map_or(0.0, |d| d[i]);
            ws.row_l[i] = lo[i] - shift;
            ws.row_u[i] = up[i] - shift;
        }
        // Gradient.
        match kind {
            QpKind::Main => ws.g_qp.copy_from_slice(&ws.g),
            QpKind::Restoration => {
                let sets = sets.expect("restoration QP needs its sets");
                ws.g_qp.fill(0.0);
                // Over the columns of each row's term only (the others are zero).
                for &i in &sets.lower {
                    ws.row_l[i] = f64::NEG_INFINITY;
                    for cols in &problem.constraints[ws.row_term[i]].tangent_ranges {
                        for j in cols.clone() {
                            ws.g_qp[j] -= ws.jac[(i, j)];
                        }
                    }
                }
                for &i in &sets.upper {
                    ws.row_u[i] = f64::INFINITY;
                    for cols in &problem.constraints[ws.row_term[i]].tangent_ranges {
                        for j in cols.clone() {
                            ws.g_qp[j] += ws.jac[(i, j)];
                        }
                    }
                }
            }
        }
        // Keep the rows that can become active within the box (`screen_rows`).
        let finite_row = |l: f64, u: f64| !(l == f64::NEG_INFINITY && u == f64::INFINITY);
        if ws.screen_countdown > 0 {
            ws.screen_countdown -= 1;
            ws.qp_rows.clear();
            for i in 0..m {
                if finite_row(ws.row_l[i], ws.row_u[i]) {
                    ws.qp_rows.push(i);
                }
            }
        } else {
            let finite = Self::screen_rows(ws, m, n);
            if ws.qp_rows.len() == finite {
                ws.screen_countdown = SCREEN_SKIP;
            }
        }
        let r = ws.qp_rows.len();
        let mq = m + k;
        // Every row kept and no tangent constraint (cube stacking): the QP reads the
        // Jacobian itself, no copy.
        let jacobian_is_qp_matrix = r == m && k == 0;
        // Without tangent constraints, the kept rows' pattern (the Jacobian's, renumbered):
        // only those entries are copied, and the QP reads only those.
        let with_pattern = k == 0;
        if !jacobian_is_qp_matrix && with_pattern {
            ws.qp_pos.clear();
            ws.qp_pos.resize(m + 1, 0);
            for &i in &ws.qp_rows {
                ws.qp_pos[i + 1] = 1;
            }
            for i in 0..m {
                ws.qp_pos[i + 1] += ws.qp_pos[i];
            }
            ws.qp_pattern_ptr.clear();
            ws.qp_pattern_ranges.clear();
            ws.qp_pattern_ptr.push(0);
            for j in 0..n {
                let src = &ws.jac.as_slice()[j * m..(j + 1) * m];
                let dst = &mut ws.a.as_mut_slice()[j * mq..j * mq + r];
                for &(lo, hi) in &ws.pattern_ranges[ws.pattern_ptr[j]..ws.pattern_ptr[j + 1]] {
                    let (a, b) = (ws.qp_pos[lo], ws.qp_pos[hi]);
                    if a < b {
                        ws.qp_pattern_ranges.push((a, b));
                        for (d, &i) in dst[a..b].iter_mut().zip(&ws.qp_rows[a..b]) {
                            *d = src[i];
                        }
                    }
                }
                ws.qp_pattern_ptr.push(ws.qp_pattern_ranges.len());
            }
        }
        for j in (0..n).filter(|_| !jacobian_is_qp_matrix && !with_pattern) {
            let src = &ws.jac.as_slice()[j * m..(j + 1) * m];
            let dst = &mut ws.a.as_mut_slice()[j * mq..j * mq + r];
            for (d, &i) in dst.iter_mut().zip(&ws.qp_rows) {
                *d = src[i];
            }
        }
        for (q, &i) in ws.qp_rows.iter().enumerate() {
            ws.l_qp[q] = ws.row_l[i];
            ws.u_qp[q] = ws.row_u[i];
        }
        if k > 0 {
            man.tangent_constraints(&ws.x, ws.a.view_mut((r, 0), (k, n)));
            for q in r..r + k {
                ws.l_qp[q] = 0.0;
                ws.u_qp[q] = 0.0;
            }
        }
        let rows = r + k;
        // Warm start: the previous active set, in problem-row terms, restricted to the
        // rows kept now.
        let warm_global = match kind {
            QpKind::Main => ws.active.as_ref(),
            QpKind::Restoration => ws.active_rest.as_ref(),
        };
        let has_warm = warm_global.is_some();
        if let Some(g) = warm_global {
            ws.warm.rows.clear();
            for &i in &ws.qp_rows {
                ws.warm.rows.push(g.rows[i]);
            }
            for t in 0..k {
                ws.warm.rows.push(g.rows[m + t]);
            }
            ws.warm.bounds.clone_from(&g.bounds);
        }
        // Hessian, regularized (Sec. III-D).
        let t = Instant::now();
        let lambda = match kind {
            QpKind::Main => &ws.lambda,
            QpKind::Restoration => &ws.lambda_rest,
        };
        hess.assemble(lambda, &mut ws.h);
        let mu_min = match kind {
            QpKind::Main => self.settings.mu_min,
            QpKind::Restoration => self.settings.restoration_mu_min,
        };
        // Without the floor on BFGS (`regularize_bfgs` off), a grouped BFGS approximation
        // comes with its inverse factor: the QP starts from it, nothing is factorized.
        let inverse = hess.inverse_factor();
        let same = inverse.is_some()
            || ws.h_factored_mu == Some(mu_min)
                && ws
                    .h
                    .iter()
                    .zip(ws.h_factored.iter())
                    .all(|(a, b)| a.to_bits() == b.to_bits());
        if !same {
            regularized_factor(&mut self.bk, &ws.h, mu_min, &mut ws.f);
            // Keep the factored H by swapping buffers (`h` is fully rewritten by the next
            // assembly).
            std::mem::swap(&mut ws.h, &mut ws.h_factored);
            ws.h_factored_mu = Some(mu_min);
        }
        stats.regularization_time += t.elapsed();

        let t = Instant::now();
        ws.qp_hessian_in_h = inverse.is_some();
        let qp = QpProblem {
            hessian: match inverse {
                Some(j) => Hessian::InverseFactor {
                    h: ws.h.as_view(),
                    j: j.as_view(),
                },
                None => Hessian::Factor(ws.f.as_view()),
            },
            g: &ws.g_qp,
            a: if jacobian_is_qp_matrix {
                ws.jac.rows(0, m)
            } else {
                ws.a.rows(0, rows)
            },
            l: &ws.l_qp[..rows],
            u: &ws.u_qp[..rows],
            zl: &ws.zl,
            zu: &ws.zu,
            a_pattern: if jacobian_is_qp_matrix {
                Some(ColumnPattern {
                    ptr: &ws.pattern_ptr,
                    ranges: &ws.pattern_ranges,
                })
            } else if with_pattern {
                Some(ColumnPattern {
                    ptr: &ws.qp_pattern_ptr,
                    ranges: &ws.qp_pattern_ranges,
                })
            } else {
                None
            },
        };
        // Diagnosis warm start: the previous diagnosis, renumbered to this QP's rows.
        let diag_warm = match (&ws.diag, kind) {
            (Some(d), QpKind::Main) if soc_shift.is_none() => {
                ws.qp_index.clear();
                ws.qp_index.resize(m + k, u32::MAX);
                for (q, &i) in ws.qp_rows.iter().enumerate() {
                    ws.qp_index[i] = q as u32;
                }
                for t in 0..k {
                    ws.qp_index[m + t] = (r + t) as u32;
                }
                let map = |list: &[usize], out: &mut Vec<usize>| {
                    out.clear();
                    out.extend(
                        list.iter()
                            .map(|&i| ws.qp_index[i])
                            .filter(|&q| q != u32::MAX)
                            .map(|q| q as usize),
                    );
                };
                map(&d.lower, &mut ws.diag_qp.lower);
                map(&d.upper, &mut ws.diag_qp.upper);
                let rows = &mut ws.diag_qp.active_set.rows;
                rows.clear();
                rows.resize(r + k, ActiveBound::Inactive);
                for (i, side) in d.active_set.rows.iter().enumerate() {
                    let q = ws.qp_index[i];
                    if q != u32::MAX {
                        rows[q as usize] = *side;
                    }
                }
                ws.diag_qp
                    .active_set
                    .bounds
                    .clone_from(&d.active_set.bounds);
                Some(&ws.diag_qp)
            }
            _ => None,
        };
        self.qp.set_diagnosis_warm_start(diag_warm);
        let res = self.qp.solve(&qp, has_warm.then_some(&ws.warm));
        stats.qp_solves += 1;
        let outcome = match res {
            Err(_) => QpOutcome::Failed(QpStatus::NumericalFailure),
            Ok(sol) => match sol.status {
                QpStatus::Optimal => {
                    let out = if soc_shift.is_some() {
                        &mut ws.z_soc
                    } else {
                        &mut ws.z
                    };
                    out.copy_from_slice(&sol.z);
                    ws.lambda_qp.fill(0.0);
                    for (q, &i) in ws.qp_rows.iter().enumerate() {
                        ws.lambda_qp[i] = sol.row_multipliers[q];
                    }
                    ws.bound_mult.copy_from_slice(&sol.bound_multipliers);
                    if soc_shift.is_none() {
                        let slot = match kind {
                            QpKind::Main => &mut ws.active,
                            QpKind::Restoration => &mut ws.active_rest,
                        };
                        let g = slot.get_or_insert_with(|| ActiveSet {
                            rows: vec![ActiveBound::Inactive; m + k],
                            bounds: Vec::new(),
                        });
                        g.rows.clear();
                        g.rows.resize(m + k, ActiveBound::Inactive);
                        for (q, &i) in ws.qp_rows.iter().enumerate() {
                            g.rows[i] = sol.active_set.rows[q];
                        }
                        for t in 0..k {
                            g.rows[m + t] = sol.active_set.rows[r + t];
                        }
                        g.bounds.clone_from(&sol.active_set.bounds);
                    }
                    QpOutcome::Optimal
                }
                QpStatus::Infeasible => {
                    let map = &ws.qp_rows;
                    if let (QpKind::Main, None, Some(d)) =
                        (kind, soc_shift, sol.infeasibility.as_ref())
                    {
                        let g = ws.diag.get_or_insert_with(Infeasibility::default);
                        let to_global = |q: usize| if q < r { map[q] } else { m + q - r };
                        g.lower.clear();
                        g.lower.extend(d.lower.iter().map(|&q| to_global(q)));
                        g.upper.clear();
                        g.upper.extend(d.upper.iter().map(|&q| to_global(q)));
                        g.active_set.rows.clear();
                        g.active_set.rows.resize(m + k, ActiveBound::Inactive);
                        for (q, side) in d.active_set.rows.iter().enumerate() {
                            g.active_set.rows[to_global(q)] = *side;
                        }
                        g.active_set.bounds.clone_from(&d.active_set.bounds);
                    }
                    self.pending_sets = sol.infeasibility.as_ref().map(|d| RestorationSets {
                        lower: d
                            .lower
                            .iter()
                            .filter(|&&q| q < r)
                            .map(|&q| map[q])
                            .collect(),
                        upper: d
                            .upper
                            .iter()
                            .filter(|&&q| q < r)
                            .map(|&q| map[q])
                            .collect(),
                    });
                    QpOutcome::Infeasible
                }
                s => QpOutcome::Failed(s),
            },
        };
        stats.qp_time += t.elapsed();
        outcome
    }
}

/// Outcome of the Fletcher–Leyffer acceptance test.
struct Acceptance {
    accept: bool,
    /// The step mainly reduced the violation: the current pair enters the filter.
    h_type: bool,
}

/// Fletcher–Leyffer acceptance: the trial pair must be acceptable to the filter and to the
/// current pair; when the QP predicted a decrease of the objective that dominates the
/// violation (an "f-type" step), the actual decrease must be a fraction σ of it.
fn fl_accept(
    filter: &Filter,
    set: &SqpSettings,
    f: f64,
    v: f64,
    ft: f64,
    vt: f64,
    predicted: f64,
) -> Acceptance {
    if !filter.accepts_with(ft, vt, (f, v)) {
        return Acceptance {
            accept: false,
            h_type: false,
        };
    }
    let f_type = predicted > 0.0 && predicted >= v * v;
    if f_type && f - ft < set.sufficient_decrease * predicted {
        return Acceptance {
            accept: false,
            h_type: false,
        };
    }
    Acceptance {
        accept: true,
        h_type: !f_type,
    }
}

fn better(v: f64, f: f64, best: (f64, f64), tol: f64) -> bool {
    if v + tol < best.0 {
        true
    } else {
        v <= best.0 + tol && f < best.1
    }
}

#[allow(clippy::too_many_arguments)]
fn push_log(
    log: &mut Vec<IterationRecord>,
    set: &SqpSettings,
    iteration: usize,
    phase: Phase,
    cost: f64,
    violation: f64,
    rho: f64,
    step_norm: f64,
    stationarity: f64,
    qp_status: QpStatus,
    accepted: bool,
) {
    if set.record_log {
        log.push(IterationRecord {
            iteration,
            phase,
            cost,
            violation,
            rho,
            step_norm,
            stationarity,
            qp_status,
            accepted,
        });
    }
}

/// For each tangent column, the row ranges of the constraint terms depending on it,
/// ascending and merged ([`ColumnPattern`] layout): outside them the Jacobian is zero
/// (a term writes only its arguments' columns).
fn jacobian_pattern(problem: &Problem, ptr: &mut Vec<usize>, ranges: &mut Vec<(usize, usize)>) {
    let n = problem.manifold().tangent_size();
    let mut per_col: Vec<Vec<(usize, usize)>> = vec![Vec::new(); n];
    for t in &problem.constraints {
        if t.rows.is_empty() {
            continue;
        }
        for r in &t.tangent_ranges {
            for c in r.clone() {
                per_col[c].push((t.rows.start, t.rows.end));
            }
        }
    }
    ptr.clear();
    ranges.clear();
    ptr.push(0);
    for list in &mut per_col {
        list.sort_unstable();
        let start = ranges.len();
        for &(lo, hi) in list.iter() {
            match ranges[start..].last_mut() {
                Some(last) if lo <= last.1 => last.1 = last.1.max(hi),
                _ => ranges.push((lo, hi)),
            }
        }
        ptr.push(ranges.len());
    }
}

fn inf_norm(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |a, b| a.max(b.abs()))
}

/// Summed violation v = Σ v_i (Sec. III-B).
fn violation(c: &[f64], l: &[f64], u: &[f64]) -> f64 {
    c.iter()
        .zip(l)
        .zip(u)
        .map(|((c, l), u)| (l - c).max(0.0) + (c - u).max(0.0))
        .sum()
}

fn max_violation(c: &[f64], l: &[f64], u: &[f64]) -> f64 {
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

fn problem_name_of_nan(problem: &Problem, c: &[f64]) -> Option<String> {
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

fn non_finite_function(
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
    }
}

/// Largest complementarity defect of (16): a multiplier of the wrong sign, or a
/// multiplier on a row that is not active (weighted by its distance to the bound).
fn complementarity(c: &[f64], l: &[f64], u: &[f64], lambda: &[f64], tau_x: f64) -> f64 {
    let mut worst: f64 = 0.0;
    for i in 0..c.len() {
        if l[i] == u[i] {
            continue;
        }
        let li = lambda[i];
        let at_lower = (c[i] - l[i]).abs() <= tau_x || c[i] < l[i];
        let at_upper = (c[i] - u[i]).abs() <= tau_x || c[i] > u[i];
        let defect = if li < 0.0 {
            if at_lower {
                0.0
            } else {
                -li * ((c[i] - l[i]).min(1.0))
            }
        } else if li > 0.0 {
            if at_upper {
                0.0
            } else {
                li * ((u[i] - c[i]).min(1.0))
            }
        } else {
            0.0
        };
        worst = worst.max(defect);
    }
    worst
}

impl SqpSolver {
    fn take_sets(&mut self) -> Option<RestorationSets> {
        self.pending_sets
            .take()
            .filter(|s| !(s.lower.is_empty() && s.upper.is_empty()))
    }

    /// KKT residuals at x with the last QP's multipliers (row and simple-bound ones).
    fn kkt(&mut self, problem: &Problem) -> KktResiduals {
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
        }
    }

    /// Δq = −(gᵀz + ½ zᵀH'z) of the last QP's model (H' = F Fᵀ) for the step in `ws.z`.
    fn predicted_reduction(&self) -> f64 {
        self.model_reduction(&self.ws.z)
    }

    /// Keeps in `ws.qp_rows` the rows that can become active within the box: the range of
    /// J_i z over the box, accumulated column by column (J is column-major). Centre/radius
    /// form, branch-free: J_i z ranges over c_i ± r_i with c_i = Σ_j J_ij (zl_j + zu_j)/2 and
    /// r_i = Σ_j |J_ij| (zu_j − zl_j)/2. Returns the number of rows with a finite bound.
    fn screen_rows(ws: &mut Workspace, m: usize, n: usize) -> usize {
        ws.row_lo.fill(0.0);
        ws.row_hi.fill(0.0);
        for j in 0..n {
            let (mid, rad) = (0.5 * (ws.zl[j] + ws.zu[j]), 0.5 * (ws.zu[j] - ws.zl[j]));
            let col = &ws.jac.as_slice()[j * m..(j + 1) * m];
            // Only where the column may be non-zero (the rest adds zeros).
            for &(lo, hi) in &ws.pattern_ranges[ws.pattern_ptr[j]..ws.pattern_ptr[j + 1]] {
                for ((a, c), r) in col[lo..hi]
                    .iter()
                    .zip(ws.row_lo[lo..hi].iter_mut())
                    .zip(ws.row_hi[lo..hi].iter_mut())
                {
                    *c += a * mid;
                    *r += a.abs() * rad;
                }
            }
        }
        for i in 0..m {
            let (c, r) = (ws.row_lo[i], ws.row_hi[i]);
            ws.row_lo[i] = c - r;
            ws.row_hi[i] = c + r;
        }
        ws.qp_rows.clear();
        let mut finite = 0;
        for i in 0..m {
            let (l, u) = (ws.row_l[i], ws.row_u[i]);
            if l == f64::NEG_INFINITY && u == f64::INFINITY {
                continue;
            }
            finite += 1;
            let (lo_i, hi_i) = (ws.row_lo[i], ws.row_hi[i]);
            let margin = 1e-9 * (1.0 + lo_i.abs().max(hi_i.abs()));
            if l < lo_i - margin && u > hi_i + margin {
                continue;
            }
            ws.qp_rows.push(i);
        }
        finite
    }

    /// Δq = −(gᵀz + ½ ‖Fᵀz‖²) of the last QP's model for a step z.
    fn model_reduction(&self, z: &[f64]) -> f64 {
        let ws = &self.ws;
        let n = ws.n;
        let lin: f64 = (0..n).map(|j| ws.g_qp[j] * z[j]).sum();
        let mut quad = 0.0;
        // zᵀ H z of the QP's Hessian: H itself, or F Fᵀ from its regularized factor.
        let (mat, square) = if ws.qp_hessian_in_h {
            (&ws.h, false)
        } else {
            (&ws.f, true)
        };
        for (col, zc) in mat.as_slice().chunks_exact(n).zip(z) {
            let acc: f64 = col.iter().zip(z).map(|(a, b)| a * b).sum();
            quad += if square { acc * acc } else { zc * acc };
        }
        -(lin + 0.5 * quad)
    }

    /// The radius after a rejected step: half of ρ (Sec. III-B), or half of the step's own
    /// size in trust-region units max_j |z_j|/z_t,j when that is smaller, so that a short
    /// rejected step is not retried unchanged while ρ halves down to it (N&W §4.1).
    fn shrunk_radius(&self, rho: f64) -> f64 {
        let ws = &self.ws;
        let size = (0..ws.n).fold(0.0f64, |a, j| a.max(ws.z[j].abs() / ws.typical[j]));
        (0.5 * rho.min(size)).max(self.settings.rho_min)
    }

    fn step_hits_trust_region(&self, rho: f64) -> bool {
        let ws = &self.ws;
        (0..ws.n).any(|j| ws.z[j].abs() >= (1.0 - 1e-9) * rho * ws.typical[j])
    }

    /// x_trial = x ⊕ z (or z_soc); evaluates everything there. Returns (f, v) or None
    /// if a function is not finite.
    fn evaluate_trial(
        &mut self,
        problem: &mut Problem,
        individual: bool,
        stats: &mut SolveStats,
        soc: bool,
    ) -> Option<(f64, f64)> {
        let ws = &mut self.ws;
        let man = problem.manifold();
        let z = if soc { &ws.z_soc } else { &ws.z };
        man.retract(&ws.x, z, &mut ws.x_trial);
        if !ws.bounded.is_empty() {
            let (vlo, vhi, _) = problem.variable_bounds();
            for &(_, r) in &ws.bounded {
                ws.x_trial[r] = ws.x_trial[r].clamp(vlo[r], vhi[r]);
            }
        }
        let t = Instant::now();
        let ft = problem.evaluate_all_into(
            &ws.x_trial,
            &mut ws.c_trial,
            &mut ws.g_trial,
            &mut ws.jac_trial,
            individual.then_some(&mut ws.cost_grads_trial),
            false,
        );
        stats.evaluations += 1;
        stats.evaluation_time += t.elapsed();
        if non_finite_function(problem, ft, &ws.c_trial, &ws.g_trial, &ws.jac_trial).is_some() {
            return None;
        }
        Some((ft, violation(&ws.c_trial, problem.lower(), problem.upper())))
    }

    /// Takes the trial point: quasi-Newton update with transported quantities
    /// (eq. 22–23), then x ← x_trial. In restoration the Lagrangian is φ + λᵀc with
    /// λ_rest; in the main phase f + λᵀc with the QP multipliers.
    fn accept_trial(
        &mut self,
        problem: &mut Problem,
        hess: &mut QuasiNewton,
        soc: bool,
        stats: &mut SolveStats,
    ) {
        self.accept_trial_with(problem, hess, soc, stats, false, None);
    }

    fn accept_trial_with(
        &mut self,
        problem: &mut Problem,
        hess: &mut QuasiNewton,
        soc: bool,
        stats: &mut SolveStats,
        restoration: bool,
        other: Option<&mut QuasiNewton>,
    ) {
        let t = Instant::now();
        let man = problem.manifold();
        let ws = &mut self.ws;
        let (n, m) = (ws.n, ws.m);
        let z: &[f64] = if soc { &ws.z_soc } else { &ws.z };
        let identity = man.transport_is_identity();
        let lam: &[f64] = if restoration {
            &ws.lambda_rest
        } else {
            &ws.lambda_qp
        };
        // ∇L at x (old) and at x⁺ (new), with the same multipliers.
        if restoration {
            ws.grad_l.copy_from_slice(ws.grad_phi.as_slice());
            ws.grad_l_new.copy_from_slice(ws.grad_phi_trial.as_slice());
        } else {
            ws.grad_l.copy_from_slice(&ws.g);
            ws.grad_l_new.copy_from_slice(&ws.g_trial);
        }
        for i in 0..m {
            let li = lam[i];
            if li != 0.0 {
                // Only the columns of the row's term (the others are zero).
                for cols in &problem.constraints[ws.row_term[i]].tangent_ranges {
                    for j in cols.clone() {
                        ws.grad_l[j] += ws.jac[(i, j)] * li;
                        ws.grad_l_new[j] += ws.jac_trial[(i, j)] * li;
                    }
                }
            }
        }
        ws.s.copy_from_slice(z);
        if !identity {
            man.transport(&ws.x, z, &mut ws.grad_l);
            man.transport(&ws.x, z, &mut ws.s);
        }
        // Steps at rounding level give y made of noise: keep the approximation as is.
        let skip_update = inf_norm(z) <= 1e-11 * (1.0 + inf_norm(&ws.x));
        hess.transport(man, &ws.x, z);
        if let Some(o) = other {
            o.transport(man, &ws.x, z);
        }
        match hess.mode() {
            _ if skip_update => {}
            HessianMode::Grouped => {
                for j in 0..n {
                    ws.tmp[j] = ws.grad_l_new[j] - ws.grad_l[j];
                }
                hess.update_grouped(&ws.s, &ws.tmp);
            }
            HessianMode::Individual => {
                // Transport the old gradients (columns) and Jacobian rows.
                if !identity {
                    let cg = if restoration {
                        &mut ws.grad_phi
                    } else {
                        &mut ws.cost_grads
                    };
                    for col in cg.as_mut_slice().chunks_exact_mut(n) {
                        man.transport(&ws.x, z, col);
                    }
                    for i in 0..m {
                        for j in 0..n {
                            ws.tmp[j] = ws.jac[(i, j)];
                        }
                        man.transport(&ws.x, z, &mut ws.tmp);
                        for j in 0..n {
                            ws.jac[(i, j)] = ws.tmp[j];
                        }
                    }
                }
                let (old, new) = if restoration {
                    (&ws.grad_phi, &ws.grad_phi_trial)
                } else {
                    (&ws.cost_grads, &ws.cost_grads_trial)
                };
                hess.update_individual(
                    &ws.s,
                    old,
                    new,
                    &ws.jac,
                    &ws.jac_trial,
                    &ws.linear_rows,
                    lam,
                );
            }
        }
        stats.hessian_time += t.elapsed();
        // x ← x⁺.
        std::mem::swap(&mut ws.x, &mut ws.x_trial);
        std::mem::swap(&mut ws.c, &mut ws.c_trial);
        std::mem::swap(&mut ws.g, &mut ws.g_trial);
        std::mem::swap(&mut ws.jac, &mut ws.jac_trial);
        std::mem::swap(&mut ws.cost_grads, &mut ws.cost_grads_trial);
        if !restoration {
            ws.lambda.copy_from_slice(&ws.lambda_qp);
        }
    }

    /// Second-order correction (Sec. III-C): re-solves the QP with the rows shifted by
    /// d = c(x ⊕ z) − c(x) − J z and tries x ⊕ ẑ. Returns the accepted trial's (f, v,
    /// h_type), None if rejected or if the corrected QP is infeasible.
    #[allow(clippy::too_many_arguments)]
    fn try_soc(
        &mut self,
        problem: &mut Problem,
        hess: &QuasiNewton,
        kind: QpKind,
        rho: f64,
        filter: &Filter,
        f: f64,
        v: f64,
        individual: bool,
        stats: &mut SolveStats,
    ) -> Result<Option<(f64, f64, bool)>, Status> {
        let (n, m) = (self.ws.n, self.ws.m);
        let mut d = std::mem::take(&mut self.ws.soc_shift);
        d.resize(m, 0.0);
        for (i, di) in d.iter_mut().enumerate() {
            let mut jz = 0.0;
            for j in 0..n {
                jz += self.ws.jac[(i, j)] * self.ws.z[j];
            }
            *di = self.ws.c_trial[i] - self.ws.c[i] - jz;
        }
        let sets = self.current_sets.take();
        let mut saved_lambda = std::mem::take(&mut self.ws.saved_lambda);
        saved_lambda.clone_from(&self.ws.lambda_qp);
        let outcome =
            self.assemble_and_solve(problem, hess, kind, rho, sets.as_ref(), Some(&d), stats);
        self.current_sets = sets;
        self.ws.soc_shift = d;
        match outcome {
            QpOutcome::Optimal => {}
            QpOutcome::Infeasible => {
                self.pending_sets = None;
                self.ws.lambda_qp.copy_from_slice(&saved_lambda);
                self.ws.saved_lambda = saved_lambda;
                return Ok(None);
            }
            QpOutcome::Failed(_) => {
                self.ws.saved_lambda = saved_lambda;
                return Err(Status::SocFailure);
            }
        }
        // Predicted reduction of the corrected step on the same model.
        let predicted = self.model_reduction(&self.ws.z_soc);
        let trial = self.evaluate_trial(problem, individual, stats, true);
        let Some((ft, vt)) = trial else {
            self.ws.lambda_qp.copy_from_slice(&saved_lambda);
            self.ws.saved_lambda = saved_lambda;
            return Ok(None);
        };
        let (fm, ftm) = match kind {
            QpKind::Main => (f, ft),
            QpKind::Restoration => {
                let sets = self.current_sets.as_ref().expect("restoration sets");
                (
                    phi(&self.ws.c, problem, sets),
                    phi(&self.ws.c_trial, problem, sets),
                )
            }
        };
        let acc = fl_accept(filter, &self.settings, fm, v, ftm, vt, predicted);
        if !acc.accept {
            self.ws.lambda_qp.copy_from_slice(&saved_lambda);
        }
        self.ws.saved_lambda = saved_lambda;
        Ok(acc.accept.then_some((ftm, vt, acc.h_type)))
    }

    /// Restoration phase (problem 20–21): minimizes the violation of the rows in I_l, I_u
    /// while keeping the others, with its own filter and Hessian, until QP (18) is
    /// feasible again. On success the main QP's solution at the new x is in the
    /// workspace (to be used by the next main iteration), f, v are updated, and the phase's
    /// final sets and Hessian are returned (to resume it, [`SqpSettings::resume_restoration`]).
    /// `resume` continues with a Hessian from an earlier phase instead of a fresh one.
    #[allow(clippy::too_many_arguments)]
    fn restoration(
        &mut self,
        problem: &mut Problem,
        hmain: &mut QuasiNewton,
        mut sets: RestorationSets,
        rho: &mut f64,
        iterations: &mut usize,
        restoration_iterations: &mut usize,
        f: &mut f64,
        v: &mut f64,
        stats: &mut SolveStats,
        log: &mut Vec<IterationRecord>,
        best: &mut (f64, f64),
        resume: Option<QuasiNewton>,
    ) -> Result<(RestorationSets, QuasiNewton), Status> {
        let set = self.settings.clone();
        let mut hrest = match resume {
            Some(h) => h,
            None => self.make_restoration_hessian(problem),
        };
        let mut rfilter = Filter::new(set.filter_margin, f64::INFINITY);
        let mut count = 0usize;
        self.ws.lambda_rest.fill(0.0);
        self.ws.active_rest = None;
        loop {
            if count >= set.max_restoration_iterations {
                return Err(Status::MaxRestorationIterations);
            }
            if *iterations >= set.max_iterations {
                return Err(Status::MaxIterations);
            }
            count += 1;
            *restoration_iterations += 1;
            *iterations += 1;
            self.current_sets = Some(sets.clone());
            // φ and the violation of the kept rows at x.
            self.restoration_gradient(problem, &sets, false);
            let phi_x = phi(&self.ws.c, problem, &sets);
            let vr = rest_violation(&self.ws.c, problem, &sets);
            let outcome = self.assemble_and_solve(
                problem,
                &hrest,
                QpKind::Restoration,
                *rho,
                Some(&sets),
                None,
                stats,
            );
            match outcome {
                QpOutcome::Optimal => {}
                QpOutcome::Infeasible => {
                    // The kept rows are not jointly feasible any more: start over with the
                    // new diagnosis of the restoration QP itself.
                    match self.take_sets() {
                        Some(s2) => {
                            let merged = merge_sets(&sets, &s2);
                            if merged == sets {
                                return Err(Status::RestorationFailure);
                            }
                            sets = merged;
                            rfilter.reset(f64::INFINITY);
                            continue;
                        }
                        None => return Err(Status::QpFailure),
                    }
                }
                QpOutcome::Failed(s) => {
                    push_log(
                        log,
                        &set,
                        *iterations,
                        Phase::Restoration,
                        phi_x,
                        vr,
                        *rho,
                        0.0,
                        f64::NAN,
                        s,
                        false,
                    );
                    return Err(Status::QpFailure);
                }
            }
            // λ of the restoration Lagrangian φ + λᵀc: QP multipliers plus the ±1 of (20).
            for i in 0..self.ws.m {
                self.ws.lambda_rest[i] = self.ws.lambda_qp[i];
            }
            for &i in &sets.lower {
                self.ws.lambda_rest[i] -= 1.0;
            }
            for &i in &sets.upper {
                self.ws.lambda_rest[i] += 1.0;
            }
            let step = inf_norm(&self.ws.z);
            let predicted = self.predicted_reduction();
            let tau_x = set.primal_tolerance * (1.0 + inf_norm(&self.ws.x));
            // φ cannot decrease any more while the kept rows hold (z = 0 feasible for the
            // restoration QP, so its optimal model decrease is ≥ 0).
            let stalled = vr <= tau_x && predicted <= 1e-14 * (1.0 + phi_x.abs());
            if step <= tau_x || stalled {
                // A stationary point of the violation with the QP still infeasible.
                push_log(
                    log,
                    &set,
                    *iterations,
                    Phase::Restoration,
                    phi_x,
                    vr,
                    *rho,
                    step,
                    f64::NAN,
                    QpStatus::Optimal,
                    false,
                );
                return Err(Status::RestorationFailure);
            }
            let hit_tr = self.step_hits_trust_region(*rho);
            let trial = self.evaluate_trial(problem, false, stats, false);
            let mut accepted = false;
            let mut used_soc = false;
            if let Some((_, _)) = trial {
                self.restoration_gradient(problem, &sets, true);
                let phi_t = phi(&self.ws.c_trial, problem, &sets);
                let vr_t = rest_violation(&self.ws.c_trial, problem, &sets);
                let acc = fl_accept(&rfilter, &set, phi_x, vr, phi_t, vr_t, predicted);
                if acc.accept {
                    if acc.h_type {
                        rfilter.add(phi_x, vr);
                    }
                    accepted = true;
                } else if set.soc_in_restoration {
                    if let Some((_, _, h_type)) = self.try_soc(
                        problem,
                        &hrest,
                        QpKind::Restoration,
                        *rho,
                        &rfilter,
                        phi_x,
                        vr,
                        false,
                        stats,
                    )? {
                        if h_type {
                            rfilter.add(phi_x, vr);
                        }
                        self.restoration_gradient(problem, &sets, true);
                        accepted = true;
                        used_soc = true;
                    }
                }
            }
            push_log(
                log,
                &set,
                *iterations,
                if used_soc {
                    Phase::Soc
                } else {
                    Phase::Restoration
                },
                phi_x,
                vr,
                *rho,
                step,
                f64::NAN,
                QpStatus::Optimal,
                accepted,
            );
            if !accepted {
                if *rho <= set.rho_min {
                    return Err(Status::RestorationFailure);
                }
                *rho = self.shrunk_radius(*rho);
                continue;
            }
            self.accept_trial_with(problem, &mut hrest, used_soc, stats, true, Some(hmain));
            if hit_tr && !used_soc {
                *rho = (2.0 * *rho).min(set.rho_max);
            }
            *f = self.current_cost(problem);
            *v = violation(&self.ws.c, problem.lower(), problem.upper());
            if better(*v, *f, *best, set.primal_tolerance) {
                *best = (*v, *f);
                self.ws.best_x.copy_from_slice(&self.ws.x);
                self.ws.best_lambda.copy_from_slice(&self.ws.lambda);
            }
            // Is QP (18) feasible again?
            match self.assemble_and_solve(problem, hmain, QpKind::Main, *rho, None, None, stats) {
                QpOutcome::Optimal => {
                    self.current_sets = None;
                    self.ws.diag = None;
                    return Ok((sets, hrest));
                }
                QpOutcome::Infeasible => {
                    if let Some(s2) = self.take_sets() {
                        if s2 != sets {
                            sets = s2;
                            rfilter.reset(f64::INFINITY);
                        }
                    }
                }
                QpOutcome::Failed(_) => return Err(Status::QpFailure),
            }
        }
    }

    fn make_restoration_hessian(&self, problem: &Problem) -> QuasiNewton {
        let set = &self.settings;
        let man = problem.manifold();
        let all: Vec<usize> = (0..man.len()).collect();
        let cons_vars: Vec<Vec<usize>> = problem
            .constraints
            .iter()
            .map(|t| t.args.iter().map(|a| a.0).collect())
            .collect();
        let rows: Vec<_> = problem.constraints.iter().map(|t| t.rows.clone()).collect();
        QuasiNewton::new(
            man,
            set.restoration_hessian_update,
            set.restoration_hessian_mode,
            set.initial_hessian_scale,
            problem.initial_curvature(),
            &[all],
            &cons_vars,
            &rows,
            (problem.lower(), problem.upper()),
            !set.regularize_bfgs,
        )
    }

    /// ∇φ at x (or at the trial point) into `grad_phi` (`grad_phi_trial`).
    fn restoration_gradient(&mut self, problem: &Problem, sets: &RestorationSets, trial: bool) {
        let ws = &mut self.ws;
        let (jac, out) = if trial {
            (&ws.jac_trial, &mut ws.grad_phi_trial)
        } else {
            (&ws.jac, &mut ws.grad_phi)
        };
        out.fill(0.0);
        // Over the columns of each row's term only (the others are zero).
        for (rows, sign) in [(&sets.lower, -1.0), (&sets.upper, 1.0)] {
            for &i in rows {
                for cols in &problem.constraints[ws.row_term[i]].tangent_ranges {
                    for j in cols.clone() {
                        out[(j, 0)] += sign * jac[(i, j)];
                    }
                }
            }
        }
    }

    /// The cost at x: the cost terms were last evaluated at the accepted trial point.
    fn current_cost(&self, problem: &Problem) -> f64 {
        problem.costs.iter().map(|t| t.value[0]).sum()
    }
}

/// Restoration objective (20).
fn phi(c: &[f64], problem: &Problem, sets: &RestorationSets) -> f64 {
    let (l, u) = (problem.lower(), problem.upper());
    sets.lower.iter().map(|&i| l[i] - c[i]).sum::<f64>()
        + sets.upper.iter().map(|&i| c[i] - u[i]).sum::<f64>()
}

/// Violation of the constraints (21) kept in restoration.
fn rest_violation(c: &[f64], problem: &Problem, sets: &RestorationSets) -> f64 {
    let (l, u) = (problem.lower(), problem.upper());
    let mut v = 0.0;
    for i in 0..c.len() {
        let drop_lower = sets.lower.contains(&i);
        let drop_upper = sets.upper.contains(&i);
        if !drop_lower {
            v += (l[i] - c[i]).max(0.0);
        }
        if !drop_upper {
            v += (c[i] - u[i]).max(0.0);
        }
    }
    v
}

fn merge_sets(a: &RestorationSets, b: &RestorationSets) -> RestorationSets {
    let mut lower = a.lower.clone();
    let mut upper = a.upper.clone();
    for &i in &b.lower {
        if !lower.contains(&i) {
            lower.push(i);
        }
    }
    for &i in &b.upper {
        if !upper.contains(&i) {
            upper.push(i);
        }
    }
    lower.sort_unstable();
    upper.sort_unstable();
    RestorationSets { lower, upper }
}
