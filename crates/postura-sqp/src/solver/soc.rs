//! Second-order correction (Sec. III-C): after a rejected step z, the QP is solved again
//! with its rows shifted by d = c(x ⊕ z) − c(x) − J z and the corrected step ẑ is tried.

use super::acceptance::fl_accept;
use super::qp_step::{QpKind, QpOutcome, QpRequest};
use super::restoration::restoration_pair;
use super::SqpSolver;
use crate::filter::Filter;
use crate::hessian::QuasiNewton;
use crate::problem::Problem;
use crate::result::{SolveStats, Status};

/// The context of a correction: the phase's QP kind and radius, its filter and the
/// current (objective, violation) pair the trial is judged against.
pub(super) struct SocContext<'a> {
    pub kind: QpKind,
    pub rho: f64,
    pub filter: &'a Filter,
    pub current: (f64, f64),
    /// Whether cost-term gradients are evaluated at the trial (individual main Hessian).
    pub individual: bool,
}

/// An accepted corrected trial: its (objective, violation) pair and whether the step was
/// an h-type one (the current pair enters the filter).
pub(super) struct SocAccepted {
    pub pair: (f64, f64),
    pub h_type: bool,
}

impl SqpSolver {
    /// Tries the corrected step x ⊕ ẑ (in `ws.z_soc`) after the rejected trial at x ⊕ z.
    /// Returns the accepted trial, None if rejected or if the corrected QP is infeasible,
    /// and [`Status::SocFailure`] if the corrected QP fails.
    pub(super) fn try_soc(
        &mut self,
        problem: &mut Problem,
        hess: &QuasiNewton,
        ctx: &SocContext<'_>,
        stats: &mut SolveStats,
    ) -> Result<Option<SocAccepted>, Status> {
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
        let req = QpRequest {
            kind: ctx.kind,
            rho: ctx.rho,
            sets: sets.as_ref(),
            soc_shift: Some(&d),
        };
        let outcome = self.assemble_and_solve(problem, hess, req, stats);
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
        let trial = self.evaluate_trial(problem, ctx.individual, stats, true);
        let Some((ft, vt)) = trial else {
            self.ws.lambda_qp.copy_from_slice(&saved_lambda);
            self.ws.saved_lambda = saved_lambda;
            return Ok(None);
        };
        // The same measures as every trial of the phase: (f, v) in the main phase, (φ, v_F)
        // in restoration.
        let pair = self.soc_trial_pair(problem, ctx.kind, (ft, vt));
        let acc = fl_accept(ctx.filter, &self.settings, ctx.current, pair, predicted);
        if !acc.accept {
            self.ws.lambda_qp.copy_from_slice(&saved_lambda);
        }
        self.ws.saved_lambda = saved_lambda;
        Ok(acc.accept.then_some(SocAccepted {
            pair,
            h_type: acc.h_type,
        }))
    }

    /// The pair a corrected trial is judged on: its (f, v) in the main phase, its
    /// (φ, v_F) for the running restoration sets in restoration.
    pub(super) fn soc_trial_pair(
        &self,
        problem: &Problem,
        kind: QpKind,
        evaluated: (f64, f64),
    ) -> (f64, f64) {
        match kind {
            QpKind::Main => evaluated,
            QpKind::Restoration => {
                let sets = self.current_sets.as_ref().expect("restoration sets");
                restoration_pair(&self.ws.c_trial, problem, sets)
            }
        }
    }
}
