//! The SQP loop on manifolds (paper Fig. 5): QP (18)–(19) with an anisotropic trust
//! region, Fletcher–Leyffer filter, restoration (20)–(21) with second-order correction,
//! quasi-Newton Hessians with vector transport and Bunch–Kaufman regularization.
//!
//! One main iteration is a sequence of named steps: solve the QP at x
//! ([`qp_step`]), test (16) ([`termination`]), evaluate and judge the trial point
//! ([`acceptance`]), and after a rejection resume restoration, try a second-order
//! correction ([`soc`]) or shrink the trust region. An infeasible QP starts a restoration
//! phase ([`restoration`]).

mod acceptance;
mod qp_step;
mod restoration;
mod soc;
mod termination;
#[cfg(test)]
mod tests;
mod workspace;

use crate::bunch_kaufman::BunchKaufman;
use crate::filter::Filter;
use crate::hessian::{QuasiNewton, QuasiNewtonConfig, TermStructure};
use crate::problem::Problem;
use crate::result::{
    Iterate, IterationRecord, KktResiduals, Phase, SolveResult, SolveStats, Status,
};
use crate::settings::{HessianMode, HessianUpdate, SqpSettings};
use acceptance::{better, fl_accept, TrialKind};
use postura_qp::{QpSolver, QpStatus};
use qp_step::{QpKind, QpOutcome, QpRequest};
use restoration::{rest_violation, RestorationSets};
use soc::SocContext;
use std::time::Instant;
use termination::{inf_norm, non_finite_function, problem_name_of_nan, violation};
use workspace::Workspace;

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

/// The state of the iteration that is not a buffer of the workspace: the main Hessian and
/// filter, the current (f, v) and radius, counters, the best point's pair, the pending
/// restoration, and the log and statistics of the solve.
struct IterationState {
    hmain: QuasiNewton,
    filter: Filter,
    /// Cost and summed violation at x.
    f: f64,
    v: f64,
    /// Trust-region radius ρ.
    rho: f64,
    iterations: usize,
    restoration_iterations: usize,
    /// (v, f) of the best point so far (in `ws.best_x`).
    best: (f64, f64),
    /// The function that returned a non-finite value at the last rejected trial.
    nan_seen: Option<String>,
    /// The QP solution at x comes from the end of a restoration phase.
    carried_qp: bool,
    /// Iteration of the last reset of the main Hessian after a tiny rejected step.
    last_reset: usize,
    last_rejected: bool,
    /// The main Hessian was reset after a QP failure (once until a step is accepted).
    qp_failure_reset: bool,
    /// A restoration phase to run next: its sets, and its Hessian when resumed.
    restoration: Option<(RestorationSets, Option<QuasiNewton>)>,
    /// The sets and Hessian of the phase that just ended, for the one main iteration
    /// after it (a rejected step there resumes the phase).
    resumable: Option<(RestorationSets, QuasiNewton)>,
    /// Cost-term gradients are evaluated (individual main Hessian).
    individual: bool,
    record_log: bool,
    record_iterates: bool,
    stats: SolveStats,
    log: Vec<IterationRecord>,
    iterates: Vec<Iterate>,
}

impl IterationState {
    /// Appends a log line (when the log is recorded) at the current iteration and radius;
    /// `pair` is (cost, violation), (φ, v_F) in restoration.
    fn record(
        &mut self,
        phase: Phase,
        pair: (f64, f64),
        step_norm: f64,
        stationarity: f64,
        qp_status: QpStatus,
        accepted: bool,
    ) {
        if self.record_log {
            self.log.push(IterationRecord {
                iteration: self.iterations,
                phase,
                cost: pair.0,
                violation: pair.1,
                rho: self.rho,
                step_norm,
                stationarity,
                qp_status,
                accepted,
            });
        }
    }

    /// Keeps `x`, just reached by an accepted step of `phase`, when the iterates are
    /// recorded.
    fn keep_iterate(&mut self, phase: Phase, x: &[f64]) {
        if self.record_iterates {
            self.iterates.push(Iterate {
                iteration: self.iterations,
                phase,
                x: x.to_vec(),
            });
        }
    }
}

/// What the loop does after a step.
enum Flow {
    /// Go on with the next iteration.
    Next,
    /// Stop with this status.
    Stop(Status),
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
            iterates: Vec::new(),
            stats: SolveStats::default(),
            failed_attempts: Vec::new(),
        }
    }

    /// The main Hessian approximation of the problem's Lagrangian.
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
            QuasiNewtonConfig {
                kind,
                mode,
                scale: self.settings.initial_hessian_scale,
                keep_inverse: !self
                    .settings
                    .floors_bfgs(postura_manifold::Manifold::tangent_size(problem.manifold())),
            },
            problem.initial_curvature(),
            &TermStructure {
                cost_vars: &cost_vars,
                constraint_vars: &cons_vars,
                rows: &rows,
                bounds: (problem.lower(), problem.upper()),
            },
        )
    }

    fn solve_impl(&mut self, problem: &mut Problem, lambda0: Option<&[f64]>) -> SolveResult {
        let t_start = Instant::now();
        let mut st = match self.start(problem, lambda0) {
            Ok(st) => st,
            Err(mut r) => {
                r.stats.total_time = t_start.elapsed();
                return *r;
            }
        };
        let status = loop {
            if let Some((sets, resume)) = st.restoration.take() {
                match self.restoration(problem, &mut st, sets, resume) {
                    Ok(ended) => {
                        // The restored point is acceptable to the filter (the phase ends
                        // only then), which is left as it is (Fletcher–Leyffer).
                        st.carried_qp = true;
                        st.resumable = Some(ended);
                    }
                    Err(s) => break s,
                }
            }
            if st.iterations >= self.settings.max_iterations {
                break Status::MaxIterations;
            }
            st.iterations += 1;
            if let Flow::Stop(s) = self.main_iteration(problem, &mut st) {
                break s;
            }
        };
        self.finish(problem, st, status, t_start)
    }

    /// Sets up the solve: workspace, initial point and multipliers, the first evaluation,
    /// the main Hessian and filter. Fails when a function is not finite at x₀.
    fn start(
        &mut self,
        problem: &mut Problem,
        lambda0: Option<&[f64]>,
    ) -> Result<IterationState, Box<SolveResult>> {
        self.ws.prepare(problem);
        let set = &self.settings;
        *self.qp.settings_mut() = set.qp.clone();
        let individual = set.hessian_mode == HessianMode::Individual;
        let hmain = self.make_hessian(problem, set.hessian_update, set.hessian_mode);
        let mut stats = SolveStats::default();
        let ws = &mut self.ws;
        ws.x.copy_from_slice(problem.initial_point());
        match lambda0 {
            Some(l) => ws.lambda.copy_from_slice(l),
            None => ws.lambda.fill(0.0),
        }
        let t = Instant::now();
        // Both Jacobian buffers are zeroed once here; the evaluations then write their
        // blocks only (`Problem::evaluate_all_into`).
        ws.jac.as_mut_slice().fill(0.0);
        ws.jac_trial.as_mut_slice().fill(0.0);
        let f = problem.evaluate_all_into(
            &ws.x,
            &mut ws.c,
            &mut ws.g,
            &mut ws.jac,
            individual.then_some(&mut ws.cost_grads),
            false,
        );
        stats.evaluations += 1;
        stats.evaluation_time += t.elapsed();
        if let Some(name) = non_finite_function(problem, f, &ws.c, &ws.g, &ws.jac) {
            let mut r = self.failure_result(problem, Status::NonFiniteFunction);
            r.message = format!("function '{name}' is not finite at the initial point");
            return Err(Box::new(r));
        }
        let v = violation(&ws.c, problem.lower(), problem.upper());
        ws.best_x.copy_from_slice(&ws.x);
        ws.best_lambda.copy_from_slice(&ws.lambda);
        let set = &self.settings;
        Ok(IterationState {
            hmain,
            filter: Filter::new(set.filter_margin, 1e4 * v.max(1.0)),
            f,
            v,
            rho: set.rho_initial,
            iterations: 0,
            restoration_iterations: 0,
            best: (v, f),
            nan_seen: None,
            carried_qp: false,
            last_reset: 0,
            last_rejected: false,
            qp_failure_reset: false,
            restoration: None,
            resumable: None,
            individual,
            record_log: set.record_log,
            record_iterates: set.record_iterates,
            stats,
            log: Vec::new(),
            iterates: if set.record_iterates {
                vec![Iterate {
                    iteration: 0,
                    phase: Phase::Main,
                    x: ws.x.clone(),
                }]
            } else {
                Vec::new()
            },
        })
    }

    /// One main iteration: QP at x, KKT test, trial point, and what follows a rejection.
    fn main_iteration(&mut self, problem: &mut Problem, st: &mut IterationState) -> Flow {
        let prev_rejected = st.last_rejected;
        let just_restored = st.resumable.take();
        if let Some(flow) = self.main_qp(problem, st) {
            return flow;
        }
        // KKT test (16) at x with the QP multipliers.
        let kkt = self.kkt(problem);
        let step_norm = inf_norm(&self.ws.z);
        if let Some(status) = self.kkt_test(&kkt) {
            self.ws.lambda.copy_from_slice(&self.ws.lambda_qp);
            let pair = (st.f, st.v);
            st.record(
                Phase::Main,
                pair,
                step_norm,
                kkt.stationarity,
                QpStatus::Optimal,
                true,
            );
            return Flow::Stop(status);
        }
        let (accepted, evaluated) = self.main_trial(problem, st, prev_rejected);
        let pair = (st.f, st.v);
        st.record(
            Phase::Main,
            pair,
            step_norm,
            kkt.stationarity,
            QpStatus::Optimal,
            accepted,
        );
        st.last_rejected = !accepted;
        if accepted {
            st.qp_failure_reset = false;
            // A tiny step that the filter accepts is the same symptom as a tiny rejected
            // one: the model's curvature is far too large along the step (individual
            // updates of rows with negative curvature, above all), and the iterates
            // crawl. Restart the model, keeping the radius.
            self.reset_after_tiny_step(st, step_norm);
            return Flow::Next;
        }
        self.after_rejection(problem, st, just_restored, evaluated, step_norm)
    }

    /// QP (18)–(19) at x, or the one carried from a restoration phase. Returns the flow
    /// when the QP gave no step: a failure (the main Hessian is reset once first) or an
    /// infeasible QP (a restoration phase with its diagnosis comes next).
    fn main_qp(&mut self, problem: &Problem, st: &mut IterationState) -> Option<Flow> {
        let outcome = if st.carried_qp {
            st.carried_qp = false;
            QpOutcome::Optimal
        } else {
            let req = QpRequest::main(st.rho);
            self.assemble_and_solve(problem, &st.hmain, req, &mut st.stats)
        };
        let pair = (st.f, st.v);
        match outcome {
            QpOutcome::Optimal => None,
            QpOutcome::Failed(s) => {
                st.record(Phase::Main, pair, 0.0, f64::NAN, s, false);
                // A QP that fails numerically is most often one whose quasi-Newton
                // Hessian has blown up (huge multipliers of nearly dependent rows make
                // huge y); restart the approximation once before giving up.
                if !st.qp_failure_reset {
                    st.qp_failure_reset = true;
                    st.hmain.reset();
                    self.ws.active = None;
                    return Some(Flow::Next);
                }
                Some(Flow::Stop(Status::QpFailure))
            }
            QpOutcome::Infeasible => {
                st.record(
                    Phase::Main,
                    pair,
                    0.0,
                    f64::NAN,
                    QpStatus::Infeasible,
                    false,
                );
                // Restoration phase (Sec. III-C), with the sets of this diagnosis.
                match self.take_sets() {
                    Some(sets) => {
                        st.restoration = Some((sets, None));
                        Some(Flow::Next)
                    }
                    None => Some(Flow::Stop(Status::QpFailure)),
                }
            }
        }
    }

    /// Evaluates the trial x ⊕ z and takes it if the filter accepts it (the radius grows
    /// when the step reached it). Returns (accepted, whether the trial was finite).
    fn main_trial(
        &mut self,
        problem: &mut Problem,
        st: &mut IterationState,
        prev_rejected: bool,
    ) -> (bool, bool) {
        let predicted = self.predicted_reduction();
        let hit_tr = self.step_hits_trust_region(st.rho, QpKind::Main);
        let Some(trial) = self.evaluate_trial(problem, st.individual, &mut st.stats, false) else {
            st.nan_seen = problem_name_of_nan(problem, &self.ws.c_trial);
            return (false, false);
        };
        let ok = fl_accept(&st.filter, &self.settings, (st.f, st.v), trial, predicted);
        if !ok.accept {
            return (false, true);
        }
        if ok.h_type {
            st.filter.add(st.f, st.v);
        }
        let kind = TrialKind {
            soc: false,
            restoration: false,
        };
        self.accept_trial(problem, &mut st.hmain, kind, &mut st.stats, None);
        st.keep_iterate(Phase::Main, &self.ws.x);
        (st.f, st.v) = trial;
        let set = &self.settings;
        if hit_tr && !(prev_rejected && set.cautious_growth) {
            st.rho = (2.0 * st.rho).min(set.rho_max);
        }
        if better(st.v, st.f, st.best, self.tolerances(false).0) {
            st.best = (st.v, st.f);
            self.ws.best_x.copy_from_slice(&self.ws.x);
            self.ws.best_lambda.copy_from_slice(&self.ws.lambda);
        }
        (true, true)
    }

    /// After a rejected main step: resume the restoration phase that just ended if its
    /// rows are still violated, else try a second-order correction, restart a poor
    /// quasi-Newton model after a tiny step, or shrink the radius.
    fn after_rejection(
        &mut self,
        problem: &mut Problem,
        st: &mut IterationState,
        just_restored: Option<(RestorationSets, QuasiNewton)>,
        evaluated: bool,
        step_norm: f64,
    ) -> Flow {
        let set = &self.settings;
        if set.resume_restoration {
            let tau_x = set.primal_tolerance * (1.0 + inf_norm(&self.ws.x));
            let pending = just_restored
                .filter(|(sets, _)| rest_violation(&self.ws.c, problem, sets) > 1e3 * tau_x);
            if let Some((sets, h)) = pending {
                // The first main step after a restoration phase failed: the phase
                // was left too early; resume it (same sets and Hessian) rather than
                // shrink into an infeasible QP and diagnose it again.
                st.restoration = Some((sets, Some(h)));
                return Flow::Next;
            }
        }
        if set.soc_in_main_phase && evaluated {
            match self.main_soc(problem, st) {
                Ok(true) => return Flow::Next,
                Ok(false) => {}
                Err(s) => return Flow::Stop(s),
            }
        }
        let set = &self.settings;
        // A tiny rejected step means the quasi-Newton model is poor (typically
        // badly scaled curvature from noisy late updates): restart it once in a while.
        if self.reset_after_tiny_step(st, step_norm) {
            st.rho = set.rho_initial;
            return Flow::Next;
        }
        if st.rho <= set.rho_min {
            return Flow::Stop(if st.nan_seen.is_some() {
                Status::NonFiniteFunction
            } else {
                Status::SmallTrustRegion
            });
        }
        st.rho = self.shrunk_radius(st.rho);
        Flow::Next
    }

    /// Restarts the main Hessian approximation when the step was tiny (‖z‖∞ ≤ 1e-8 (1 +
    /// ‖x‖∞)) and the last restart is at least 10 iterations old. Returns whether it did.
    fn reset_after_tiny_step(&self, st: &mut IterationState, step_norm: f64) -> bool {
        let tiny = step_norm <= 1e-8 * (1.0 + inf_norm(&self.ws.x));
        if tiny && st.iterations >= st.last_reset + 10 {
            st.hmain.reset();
            st.last_reset = st.iterations;
            return true;
        }
        false
    }

    /// The second-order correction of a rejected main step; takes the corrected trial when
    /// the filter accepts it. Returns whether it did.
    fn main_soc(&mut self, problem: &mut Problem, st: &mut IterationState) -> Result<bool, Status> {
        let ctx = SocContext {
            kind: QpKind::Main,
            rho: st.rho,
            filter: &st.filter,
            current: (st.f, st.v),
            individual: st.individual,
        };
        let Some(soc) = self.try_soc(problem, &st.hmain, &ctx, &mut st.stats)? else {
            return Ok(false);
        };
        if soc.h_type {
            st.filter.add(st.f, st.v);
        }
        let kind = TrialKind {
            soc: true,
            restoration: false,
        };
        self.accept_trial(problem, &mut st.hmain, kind, &mut st.stats, None);
        st.keep_iterate(Phase::Soc, &self.ws.x);
        (st.f, st.v) = soc.pair;
        let step = inf_norm(&self.ws.z_soc);
        let pair = (st.f, st.v);
        st.record(Phase::Soc, pair, step, f64::NAN, QpStatus::Optimal, true);
        Ok(true)
    }
}
