//! Trial points: evaluation at x ⊕ z, the Fletcher–Leyffer acceptance test against a
//! filter (Sec. III-B), and taking an accepted trial with its quasi-Newton update
//! (eq. 22–23).

use super::termination::{inf_norm, non_finite_function, violation};
use super::SqpSolver;
use crate::filter::Filter;
use crate::hessian::{QuasiNewton, SecantData};
use crate::problem::Problem;
use crate::result::SolveStats;
use crate::settings::{HessianMode, SqpSettings};
use postura_manifold::Manifold;
use std::time::Instant;

/// Outcome of the Fletcher–Leyffer acceptance test.
pub(super) struct Acceptance {
    pub accept: bool,
    /// The step mainly reduced the violation: the current pair enters the filter.
    pub h_type: bool,
}

/// Fletcher–Leyffer acceptance: the trial pair must be acceptable to the filter and to the
/// current pair; when the QP predicted a decrease of the objective that dominates the
/// violation (an "f-type" step), the actual decrease must be a fraction σ of it.
/// `current` and `trial` are (objective, violation) pairs.
pub(super) fn fl_accept(
    filter: &Filter,
    set: &SqpSettings,
    current: (f64, f64),
    trial: (f64, f64),
    predicted: f64,
) -> Acceptance {
    let ((f, v), (ft, vt)) = (current, trial);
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

/// Whether (v, f) is better than the best pair so far: less violation beyond `tol`, or as
/// little violation and less cost.
pub(super) fn better(v: f64, f: f64, best: (f64, f64), tol: f64) -> bool {
    if v + tol < best.0 {
        true
    } else {
        v <= best.0 + tol && f < best.1
    }
}

/// Which step an accepted trial came from, and which Lagrangian its update uses.
#[derive(Clone, Copy, PartialEq)]
pub(super) struct TrialKind {
    /// The step is the SOC's ẑ (`ws.z_soc`) rather than `ws.z`.
    pub soc: bool,
    /// A restoration step: the Lagrangian is the restoration one, with λ_rest.
    pub restoration: bool,
}

impl SqpSolver {
    /// x_trial = x ⊕ z (or z_soc); evaluates everything there (the cost gradients of the
    /// terms too when `individual`). Returns (f, v) or None if a function is not finite.
    pub(super) fn evaluate_trial(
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

    /// Takes the trial point: quasi-Newton update of `hess` with transported quantities
    /// (eq. 22–23), then x ← x_trial. In restoration the Lagrangian is φ + λᵀc with
    /// λ_rest; in the main phase f + λᵀc with the QP multipliers. `other` is a second
    /// approximation that is only transported (the main one, during restoration).
    pub(super) fn accept_trial(
        &mut self,
        problem: &mut Problem,
        hess: &mut QuasiNewton,
        kind: TrialKind,
        stats: &mut SolveStats,
        other: Option<&mut QuasiNewton>,
    ) {
        let t = Instant::now();
        self.lagrangian_gradients(problem, kind.restoration);
        let man = problem.manifold();
        let ws = &mut self.ws;
        let z: &[f64] = if kind.soc { &ws.z_soc } else { &ws.z };
        ws.s.copy_from_slice(z);
        if !man.transport_is_identity() {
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
                for j in 0..ws.n {
                    ws.tmp[j] = ws.grad_l_new[j] - ws.grad_l[j];
                }
                hess.update_grouped(&ws.s, &ws.tmp);
            }
            HessianMode::Individual => self.update_individual(problem, hess, kind),
        }
        stats.hessian_time += t.elapsed();
        // x ← x⁺.
        let ws = &mut self.ws;
        std::mem::swap(&mut ws.x, &mut ws.x_trial);
        std::mem::swap(&mut ws.c, &mut ws.c_trial);
        std::mem::swap(&mut ws.g, &mut ws.g_trial);
        std::mem::swap(&mut ws.jac, &mut ws.jac_trial);
        std::mem::swap(&mut ws.cost_grads, &mut ws.cost_grads_trial);
        if !kind.restoration {
            ws.lambda.copy_from_slice(&ws.lambda_qp);
        }
    }

    /// ∇L at x (`grad_l`) and at x⁺ (`grad_l_new`) with the same multipliers, over the
    /// columns of each row's term only (the others are zero).
    pub(super) fn lagrangian_gradients(&mut self, problem: &Problem, restoration: bool) {
        let ws = &mut self.ws;
        let lam: &[f64] = if restoration {
            &ws.lambda_rest
        } else {
            &ws.lambda_qp
        };
        if restoration {
            ws.grad_l.copy_from_slice(ws.grad_phi.as_slice());
            ws.grad_l_new.copy_from_slice(ws.grad_phi_trial.as_slice());
        } else {
            ws.grad_l.copy_from_slice(&ws.g);
            ws.grad_l_new.copy_from_slice(&ws.g_trial);
        }
        for i in 0..ws.m {
            let li = lam[i];
            if li != 0.0 {
                for cols in &problem.constraints[ws.row_term[i]].tangent_ranges {
                    for j in cols.clone() {
                        ws.grad_l[j] += ws.jac[(i, j)] * li;
                        ws.grad_l_new[j] += ws.jac_trial[(i, j)] * li;
                    }
                }
            }
        }
    }

    /// Individual updates (Sec. III-D): the old cost gradients and Jacobian rows are
    /// transported to T_{x⁺} M, then each term's approximation takes its own secant pair.
    fn update_individual(&mut self, problem: &Problem, hess: &mut QuasiNewton, kind: TrialKind) {
        let man = problem.manifold();
        let ws = &mut self.ws;
        let (n, m) = (ws.n, ws.m);
        let z: &[f64] = if kind.soc { &ws.z_soc } else { &ws.z };
        if !man.transport_is_identity() {
            let cg = if kind.restoration {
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
        let (old, new) = if kind.restoration {
            (&ws.grad_phi, &ws.grad_phi_trial)
        } else {
            (&ws.cost_grads, &ws.cost_grads_trial)
        };
        let lambda: &[f64] = if kind.restoration {
            &ws.lambda_rest
        } else {
            &ws.lambda_qp
        };
        hess.update_individual(&SecantData {
            s: &ws.s,
            cost_grads_old: old,
            cost_grads_new: new,
            jac_old: &ws.jac,
            jac_new: &ws.jac_trial,
            linear_rows: &ws.linear_rows,
            lambda,
        });
    }
}
