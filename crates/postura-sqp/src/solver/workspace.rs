//! Buffers of one problem structure, reused across solves, and the structural data
//! (bounded coordinates, linear rows, Jacobian pattern) read from the problem.

use crate::problem::Problem;
use nalgebra::DMatrix;
use postura_manifold::Manifold;
use postura_qp::{ActiveSet, Infeasibility};

/// Buffers sized for one problem structure; reused across solves.
#[derive(Default)]
pub(super) struct Workspace {
    pub(super) n: usize,
    pub(super) r: usize,
    pub(super) m: usize,
    pub(super) k: usize,
    pub(super) x: Vec<f64>,
    pub(super) x_trial: Vec<f64>,
    pub(super) c: Vec<f64>,
    pub(super) c_trial: Vec<f64>,
    pub(super) g: Vec<f64>,
    pub(super) g_trial: Vec<f64>,
    pub(super) jac: DMatrix<f64>,
    pub(super) jac_trial: DMatrix<f64>,
    pub(super) cost_grads: DMatrix<f64>,
    pub(super) cost_grads_trial: DMatrix<f64>,
    pub(super) lambda: Vec<f64>,
    pub(super) lambda_qp: Vec<f64>,
    /// Multipliers of the restoration Lagrangian φ + λᵀc.
    pub(super) lambda_rest: Vec<f64>,
    /// ∇φ of the restoration objective at x and at the trial point (n × 1).
    pub(super) grad_phi: DMatrix<f64>,
    pub(super) grad_phi_trial: DMatrix<f64>,
    pub(super) bound_mult: Vec<f64>,
    /// SOC: the second-order residual d and the multipliers before the corrected QP.
    pub(super) soc_shift: Vec<f64>,
    pub(super) saved_lambda: Vec<f64>,
    pub(super) z: Vec<f64>,
    pub(super) z_soc: Vec<f64>,
    pub(super) a: DMatrix<f64>,
    pub(super) l_qp: Vec<f64>,
    pub(super) u_qp: Vec<f64>,
    /// Shifted (and relaxed) bounds of every constraint row, before pruning.
    pub(super) row_l: Vec<f64>,
    pub(super) row_u: Vec<f64>,
    /// Range of J_i z over the box, per row.
    pub(super) row_lo: Vec<f64>,
    pub(super) row_hi: Vec<f64>,
    /// Problem rows kept in the current QP, in QP order.
    pub(super) qp_rows: Vec<usize>,
    /// QPs left before the row screening runs again: after a screening that kept every row
    /// (cube stacking), the next few QPs take all rows without the O(m·n) screening pass.
    /// Rows the screening would drop cannot become active in the box, so keeping them
    /// changes no QP solution.
    pub(super) screen_countdown: u32,
    /// The warm start restricted to the kept rows.
    pub(super) warm: ActiveSet,
    pub(super) zl: Vec<f64>,
    pub(super) zu: Vec<f64>,
    pub(super) g_qp: Vec<f64>,
    pub(super) h: DMatrix<f64>,
    pub(super) f: DMatrix<f64>,
    /// The H (and μ_min) `f` was computed from: after a rejected step the same H comes
    /// again and its O(n³) factorization is skipped.
    pub(super) h_factored: DMatrix<f64>,
    pub(super) h_factored_mu: Option<f64>,
    /// The last QP had H itself (in `h`) with the approximation's inverse factor, not `f`.
    pub(super) qp_hessian_in_h: bool,
    pub(super) typical: Vec<f64>,
    pub(super) box_lo: Vec<f64>,
    pub(super) box_hi: Vec<f64>,
    /// (tangent index, repr index) of coordinates with simple bounds.
    pub(super) bounded: Vec<(usize, usize)>,
    pub(super) grad_l: Vec<f64>,
    pub(super) grad_l_new: Vec<f64>,
    pub(super) s: Vec<f64>,
    pub(super) tmp: Vec<f64>,
    pub(super) active: Option<ActiveSet>,
    pub(super) active_rest: Option<ActiveSet>,
    /// The last diagnosis of an infeasible main QP, in problem rows (m + k): the warm start
    /// of the next one within the same restoration phase.
    pub(super) diag: Option<Infeasibility>,
    /// Its renumbering to the current QP's rows.
    pub(super) diag_qp: Infeasibility,
    /// QP row of each problem row (u32::MAX when left out).
    pub(super) qp_index: Vec<u32>,
    pub(super) best_x: Vec<f64>,
    pub(super) best_lambda: Vec<f64>,
    pub(super) linear_rows: Vec<bool>,
    /// Where the constraint Jacobian may be non-zero, column by column (the rows of the
    /// terms depending on each tangent coordinate): the QP then reads only there.
    pub(super) pattern_ptr: Vec<usize>,
    pub(super) pattern_ranges: Vec<(usize, usize)>,
    /// The constraint term of each row.
    pub(super) row_term: Vec<usize>,
    /// The pattern of the kept rows (renumbered), and the renumbering: `qp_pos[i]` is the
    /// number of kept rows before problem row `i`.
    pub(super) qp_pattern_ptr: Vec<usize>,
    pub(super) qp_pattern_ranges: Vec<(usize, usize)>,
    pub(super) qp_pos: Vec<usize>,
}

impl Workspace {
    /// Buffers for tangent size n, representation size r, m constraint rows, k tangent
    /// constraints and `nc` cost terms.
    fn sized(n: usize, r: usize, m: usize, k: usize, nc: usize) -> Self {
        Workspace {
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
        }
    }

    /// Sizes the buffers for `problem` (reallocating only when its structure changed) and
    /// reads its structure; forgets the warm starts of the previous solve.
    pub(super) fn prepare(&mut self, problem: &Problem) {
        let man = problem.manifold();
        let (n, r, m, k) = (
            man.tangent_size(),
            man.repr_size(),
            problem.constraint_rows(),
            man.tangent_constraint_count(),
        );
        let nc = problem.cost_term_count();
        let ws = self;
        if ws.n != n || ws.r != r || ws.m != m || ws.k != k || ws.cost_grads.ncols() != nc {
            *ws = Workspace::sized(n, r, m, k, nc);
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
}

/// For each tangent column, the row ranges of the constraint terms depending on it,
/// ascending and merged ([`postura_qp::ColumnPattern`] layout): outside them the Jacobian is zero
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
