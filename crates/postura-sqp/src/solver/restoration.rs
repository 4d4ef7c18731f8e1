//! The restoration phase (Sec. III-C, problem (20)–(21)): when QP (18) is infeasible, the
//! violation φ of the rows it diagnosed (I_l, I_u) is minimized while the other rows are
//! kept, with its own filter on (φ, v_F) and its own Hessian, until QP (18) is feasible.

use super::acceptance::{better, fl_accept, TrialKind};
use super::qp_step::{QpKind, QpOutcome, QpRequest};
use super::soc::SocContext;
use super::termination::{inf_norm, violation};
use super::{IterationState, SqpSolver};
use crate::filter::Filter;
use crate::hessian::{QuasiNewton, QuasiNewtonConfig, TermStructure};
use crate::problem::Problem;
use crate::result::{Phase, Status};
use nalgebra::DMatrix;
use postura_qp::QpStatus;

/// Which rows of the restoration problem (20)–(21) are relaxed.
#[derive(Clone, Debug, Default, PartialEq)]
pub(super) struct RestorationSets {
    /// I_l: rows whose lower bound is dropped and whose violation is minimized.
    pub lower: Vec<usize>,
    /// I_u: rows whose upper bound is dropped and whose violation is minimized.
    pub upper: Vec<usize>,
}

/// The state of one restoration phase: its sets, Hessian, filter and iteration count.
struct RestorationPhase {
    sets: RestorationSets,
    hess: QuasiNewton,
    filter: Filter,
    count: usize,
    stall: StallTest,
    /// Saddle probes made in this phase.
    probes: usize,
}

/// The stall test of a restoration phase ([`crate::SqpSettings::restoration_stall_window`]):
/// φ at each iteration since the relaxed rows last changed.
#[derive(Debug, Default)]
struct StallTest {
    progress: Vec<f64>,
    sets: RestorationSets,
}

impl StallTest {
    /// Records φ at an iteration with relaxed rows `sets`; true when φ gained less than
    /// `decrease` of itself over the last `window` iterations with these sets (never when
    /// `window` is 0).
    fn stalls(&mut self, sets: &RestorationSets, phi: f64, window: usize, decrease: f64) -> bool {
        if &self.sets != sets {
            self.progress.clear();
            self.sets = sets.clone();
        }
        self.progress.push(phi);
        let n = self.progress.len();
        if window == 0 || n <= window {
            return false;
        }
        let before = self.progress[n - 1 - window];
        before - phi < decrease * before.abs().max(f64::MIN_POSITIVE)
    }
}

/// What to do after the restoration QP.
enum QpNext {
    /// The QP gave a step.
    Step,
    /// The sets changed: start the iteration over.
    Restart,
}

impl SqpSolver {
    /// Runs a restoration phase. On success the main QP's solution at the new x is in the
    /// workspace (to be used by the next main iteration), the state's f, v are updated, and
    /// the phase's final sets and Hessian are returned (to resume it,
    /// [`crate::SqpSettings::resume_restoration`]). `resume` continues with a Hessian
    /// from an earlier phase instead of a fresh one.
    pub(super) fn restoration(
        &mut self,
        problem: &mut Problem,
        st: &mut IterationState,
        sets: RestorationSets,
        resume: Option<QuasiNewton>,
    ) -> Result<(RestorationSets, QuasiNewton), Status> {
        let hess = match resume {
            Some(h) => h,
            None => self.make_restoration_hessian(problem),
        };
        let mut ph = RestorationPhase {
            sets,
            hess,
            filter: Filter::new(self.settings.filter_margin, f64::INFINITY),
            count: 0,
            stall: StallTest::default(),
            probes: 0,
        };
        self.ws.lambda_rest.fill(0.0);
        self.ws.active_rest = None;
        loop {
            if ph.count >= self.settings.max_restoration_iterations {
                return Err(Status::MaxRestorationIterations);
            }
            if st.iterations >= self.settings.max_iterations {
                return Err(Status::MaxIterations);
            }
            ph.count += 1;
            st.restoration_iterations += 1;
            st.iterations += 1;
            self.current_sets = Some(ph.sets.clone());
            // φ and the violation of the kept rows at x.
            self.restoration_gradient(problem, &ph.sets, false);
            let current = restoration_pair(&self.ws.c, problem, &ph.sets);
            let (window, decrease) = (
                self.settings.restoration_stall_window,
                self.settings.restoration_stall_decrease,
            );
            if ph.stall.stalls(&ph.sets, current.0, window, decrease) {
                return Err(Status::RestorationFailure);
            }
            if let QpNext::Restart = self.restoration_qp(problem, st, &mut ph, current)? {
                continue;
            }
            self.restoration_multipliers();
            let mut step = inf_norm(&self.ws.z);
            let mut predicted = self.predicted_reduction();
            let tau_x = self.settings.primal_tolerance * (1.0 + inf_norm(&self.ws.x));
            // φ cannot decrease any more while the kept rows hold: the kept rows are met to
            // τ_x and the QP's model predicts no decrease. When they hold exactly, z = 0 is
            // feasible for the restoration QP and its model decrease is ≥ 0; with v_F ≤ τ_x
            // but not 0, restoring their linearization may cost φ a little, and the
            // decrease is slightly negative (about −1e-10 at the G1 benchmark's stalls).
            let stalled = current.1 <= tau_x && predicted <= 1e-14 * (1.0 + current.0.abs());
            // A short step, or a vanishing model decrease, is a stationary point of φ only
            // when the radius does not bind: a step cut by the radius is short (and its
            // decrease small) because the radius is, and a larger one would decrease φ more.
            if (step <= tau_x || stalled) && !self.radius_binds(st.rho, QpKind::Restoration) {
                // A stationary point of the violation with the QP still infeasible; unless
                // a probe finds that φ falls away from it (a saddle), the phase fails.
                match self.probe_saddle(problem, st, &mut ph, current) {
                    Some(decrease) => {
                        predicted = decrease;
                        step = inf_norm(&self.ws.z);
                    }
                    None => {
                        st.record(
                            Phase::Restoration,
                            current,
                            step,
                            f64::NAN,
                            QpStatus::Optimal,
                            false,
                        );
                        return Err(Status::RestorationFailure);
                    }
                }
            }
            let hit_tr = self.step_hits_trust_region(st.rho, QpKind::Restoration);
            let (accepted, used_soc) =
                self.restoration_trial(problem, st, &mut ph, current, predicted)?;
            let phase = if used_soc {
                Phase::Soc
            } else {
                Phase::Restoration
            };
            st.record(phase, current, step, f64::NAN, QpStatus::Optimal, accepted);
            if !accepted {
                if st.rho <= self.settings.rho_min {
                    return Err(Status::RestorationFailure);
                }
                st.rho = self.shrunk_radius(st.rho);
                continue;
            }
            let kind = TrialKind {
                soc: used_soc,
                restoration: true,
            };
            self.accept_trial(
                problem,
                &mut ph.hess,
                kind,
                &mut st.stats,
                Some(&mut st.hmain),
            );
            st.keep_iterate(phase, &self.ws.x);
            if hit_tr && !used_soc {
                st.rho = (2.0 * st.rho).min(self.settings.rho_max);
            }
            self.restored_point(problem, st);
            // Is QP (18) feasible again, at a point the main filter accepts?
            let req = QpRequest::main(st.rho);
            match self.assemble_and_solve(problem, &st.hmain, req, &mut st.stats) {
                QpOutcome::Optimal if !st.filter.accepts(st.f, st.v) => {}
                QpOutcome::Optimal => {
                    self.current_sets = None;
                    self.ws.diag = None;
                    return Ok((ph.sets, ph.hess));
                }
                QpOutcome::Infeasible => {
                    if let Some(s2) = self.take_sets() {
                        if s2 != ph.sets {
                            ph.sets = s2;
                            ph.filter.reset(f64::INFINITY);
                        }
                    }
                }
                QpOutcome::Failed(_) => return Err(Status::QpFailure),
            }
        }
    }

    /// Solves the restoration QP at x. When it is infeasible, the kept rows are not jointly
    /// feasible any more: the phase starts over with the sets merged with the new
    /// diagnosis (a failure if they do not grow).
    fn restoration_qp(
        &mut self,
        problem: &Problem,
        st: &mut IterationState,
        ph: &mut RestorationPhase,
        current: (f64, f64),
    ) -> Result<QpNext, Status> {
        let req = QpRequest {
            kind: QpKind::Restoration,
            rho: st.rho,
            sets: Some(&ph.sets),
            soc_shift: None,
        };
        match self.assemble_and_solve(problem, &ph.hess, req, &mut st.stats) {
            QpOutcome::Optimal => Ok(QpNext::Step),
            QpOutcome::Infeasible => match self.take_sets() {
                Some(s2) => {
                    let merged = merge_sets(&ph.sets, &s2);
                    if merged == ph.sets {
                        return Err(Status::RestorationFailure);
                    }
                    ph.sets = merged;
                    ph.filter.reset(f64::INFINITY);
                    Ok(QpNext::Restart)
                }
                None => Err(Status::QpFailure),
            },
            QpOutcome::Failed(s) => {
                st.record(Phase::Restoration, current, 0.0, f64::NAN, s, false);
                Err(Status::QpFailure)
            }
        }
    }

    /// λ_F of the restoration Lagrangian L_R = φ + λ_Fᵀc: the restoration QP's row
    /// multipliers. φ enters L_R once, through its own gradient ∇φ (`grad_phi`, the
    /// "cost" of the restoration Hessian); the −1/+1 of (20) on I_l/I_u are ∇φ's
    /// coefficients and are not added to λ_F.
    pub(super) fn restoration_multipliers(&mut self) {
        let ws = &mut self.ws;
        ws.lambda_rest.copy_from_slice(&ws.lambda_qp);
    }

    /// Evaluates the restoration trial and judges it on (φ, v_F) against the phase's
    /// filter, with a second-order correction when it is rejected. Returns (accepted,
    /// whether the SOC step was the one accepted).
    fn restoration_trial(
        &mut self,
        problem: &mut Problem,
        st: &mut IterationState,
        ph: &mut RestorationPhase,
        current: (f64, f64),
        predicted: f64,
    ) -> Result<(bool, bool), Status> {
        // With an individual main Hessian the cost terms' gradients are evaluated too: the
        // accepted point's become the main phase's old gradients.
        if self
            .evaluate_trial(problem, st.individual, &mut st.stats, false)
            .is_none()
        {
            return Ok((false, false));
        }
        self.restoration_gradient(problem, &ph.sets, true);
        let trial = restoration_pair(&self.ws.c_trial, problem, &ph.sets);
        let acc = fl_accept(&ph.filter, &self.settings, current, trial, predicted);
        if acc.accept {
            if acc.h_type {
                ph.filter.add(current.0, current.1);
            }
            return Ok((true, false));
        }
        if !self.settings.soc_in_restoration {
            return Ok((false, false));
        }
        let ctx = SocContext {
            kind: QpKind::Restoration,
            rho: st.rho,
            filter: &ph.filter,
            current,
            individual: st.individual,
        };
        match self.try_soc(problem, &ph.hess, &ctx, &mut st.stats)? {
            Some(soc) => {
                if soc.h_type {
                    ph.filter.add(current.0, current.1);
                }
                self.restoration_gradient(problem, &ph.sets, true);
                Ok((true, true))
            }
            None => Ok((false, false)),
        }
    }

    /// Probes a stationary point of φ ([`crate::SqpSettings::restoration_saddle_probes`]):
    /// x ± 0.1 typical step along each tangent coordinate. Leaves the best probe that
    /// lowers φ and passes the restoration filter in `ws.z` and returns its decrease
    /// of φ; None when no probe does, or the phase has used its probes.
    fn probe_saddle(
        &mut self,
        problem: &mut Problem,
        st: &mut IterationState,
        ph: &mut RestorationPhase,
        current: (f64, f64),
    ) -> Option<f64> {
        if ph.probes >= self.settings.restoration_saddle_probes {
            return None;
        }
        ph.probes += 1;
        let n = self.ws.n;
        let floor = 1e-10 * (1.0 + current.0.abs());
        let mut best: Option<(usize, f64, f64)> = None;
        for j in 0..n {
            for sign in [1.0, -1.0] {
                let d = sign * 0.1 * self.ws.typical[j];
                self.ws.z.fill(0.0);
                self.ws.z[j] = d;
                if self
                    .evaluate_trial(problem, false, &mut st.stats, false)
                    .is_none()
                {
                    continue;
                }
                let trial = restoration_pair(&self.ws.c_trial, problem, &ph.sets);
                let gain = current.0 - trial.0;
                if gain > floor
                    && ph.filter.accepts_with(trial.0, trial.1, current)
                    && best.is_none_or(|b| gain > b.2)
                {
                    best = Some((j, d, gain));
                }
            }
        }
        self.ws.z.fill(0.0);
        let (j, d, gain) = best?;
        self.ws.z[j] = d;
        Some(gain)
    }

    /// After an accepted restoration step: the main phase's f and v at the new x, and the
    /// best point so far.
    fn restored_point(&mut self, problem: &Problem, st: &mut IterationState) {
        st.f = self.current_cost(problem);
        st.v = violation(&self.ws.c, problem.lower(), problem.upper());
        if better(st.v, st.f, st.best, self.settings.primal_tolerance) {
            st.best = (st.v, st.f);
            self.ws.best_x.copy_from_slice(&self.ws.x);
            self.ws.best_lambda.copy_from_slice(&self.ws.lambda);
        }
    }

    /// The sets of the last infeasible QP's diagnosis, unless empty.
    pub(super) fn take_sets(&mut self) -> Option<RestorationSets> {
        self.pending_sets
            .take()
            .filter(|s| !(s.lower.is_empty() && s.upper.is_empty()))
    }

    /// The restoration Hessian: one "cost" term over every variable (φ) and the
    /// constraint terms, with the restoration update settings.
    pub(super) fn make_restoration_hessian(&self, problem: &Problem) -> QuasiNewton {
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
            QuasiNewtonConfig {
                kind: set.restoration_hessian_update,
                mode: set.restoration_hessian_mode,
                scale: set.initial_hessian_scale,
                keep_inverse: !set.floors_bfgs(postura_manifold::Manifold::tangent_size(man)),
            },
            problem.initial_curvature(),
            &TermStructure {
                cost_vars: &[all],
                constraint_vars: &cons_vars,
                rows: &rows,
                bounds: (problem.lower(), problem.upper()),
            },
        )
    }

    /// ∇φ at x (or at the trial point) into `grad_phi` (`grad_phi_trial`): the cost part
    /// of the restoration Lagrangian φ + λ_Fᵀc (see [`add_phi_gradient`]).
    pub(super) fn restoration_gradient(
        &mut self,
        problem: &Problem,
        sets: &RestorationSets,
        trial: bool,
    ) {
        let ws = &mut self.ws;
        let (jac, out) = if trial {
            (&ws.jac_trial, &mut ws.grad_phi_trial)
        } else {
            (&ws.jac, &mut ws.grad_phi)
        };
        out.fill(0.0);
        add_phi_gradient(problem, &ws.row_term, jac, sets, out.as_mut_slice());
    }

    /// The cost at x: the cost terms were last evaluated at the accepted trial point.
    fn current_cost(&self, problem: &Problem) -> f64 {
        problem.costs.iter().map(|t| t.value[0]).sum()
    }
}

/// The pair (φ, v_F) on which every restoration trial is judged against the phase's
/// filter, at constraint values c.
pub(super) fn restoration_pair(c: &[f64], problem: &Problem, sets: &RestorationSets) -> (f64, f64) {
    (phi(c, problem, sets), rest_violation(c, problem, sets))
}

/// Adds ∇φ of (20), −∇c_i on I_l and +∇c_i on I_u, from the Jacobian `jac` to `out`, over
/// the columns of each row's term only (the others are zero). The one definition of ∇φ:
/// the restoration QP's gradient and the cost part of the restoration Lagrangian
/// φ + λ_Fᵀc (whose λ_F are the QP's multipliers alone) both come from it.
pub(super) fn add_phi_gradient(
    problem: &Problem,
    row_term: &[usize],
    jac: &DMatrix<f64>,
    sets: &RestorationSets,
    out: &mut [f64],
) {
    for (rows, sign) in [(&sets.lower, -1.0), (&sets.upper, 1.0)] {
        for &i in rows {
            for cols in &problem.constraints[row_term[i]].tangent_ranges {
                for j in cols.clone() {
                    out[j] += sign * jac[(i, j)];
                }
            }
        }
    }
}

/// Restoration objective φ of (20).
pub(super) fn phi(c: &[f64], problem: &Problem, sets: &RestorationSets) -> f64 {
    let (l, u) = (problem.lower(), problem.upper());
    sets.lower.iter().map(|&i| l[i] - c[i]).sum::<f64>()
        + sets.upper.iter().map(|&i| c[i] - u[i]).sum::<f64>()
}

/// Violation v_F of the constraints (21) kept in restoration.
pub(super) fn rest_violation(c: &[f64], problem: &Problem, sets: &RestorationSets) -> f64 {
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

/// The union of two pairs of sets, sorted.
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

#[cfg(test)]
mod stall_tests {
    use super::{RestorationSets, StallTest};

    #[test]
    fn a_phase_stalls_when_phi_gains_too_little_over_the_window() {
        let sets = RestorationSets {
            lower: vec![1],
            upper: vec![],
        };
        // φ halves at every iteration: never a stall.
        let mut t = StallTest::default();
        assert!((0..30).all(|k| !t.stalls(&sets, 0.5f64.powi(k), 5, 0.1)));
        // φ gains 1% per iteration: 5 iterations gain 4.9% < 10%, a stall at the 6th.
        let mut t = StallTest::default();
        let stalls: Vec<bool> = (0..8)
            .map(|k| t.stalls(&sets, 0.99f64.powi(k), 5, 0.1))
            .collect();
        assert_eq!(
            stalls,
            [false, false, false, false, false, true, true, true]
        );
        // Window 0: never.
        let mut t = StallTest::default();
        assert!((0..30).all(|_| !t.stalls(&sets, 1.0, 0, 0.1)));
        // New relaxed rows start the window over.
        let mut t = StallTest::default();
        for _ in 0..5 {
            assert!(!t.stalls(&sets, 1.0, 5, 0.1));
        }
        let other = RestorationSets {
            lower: vec![1, 2],
            upper: vec![],
        };
        assert!((0..5).all(|_| !t.stalls(&other, 1.0, 5, 0.1)));
        assert!(t.stalls(&other, 1.0, 5, 0.1));
    }
}
