//! Building and solving QP (18)–(19) (and the restoration QP of (20)–(21)) at the current
//! iterate: trust region ∩ validity box ∩ simple bounds, shifted row bounds, row
//! screening, the Jacobian copy, the regularized Hessian and the warm starts.

use super::restoration::{add_phi_gradient, RestorationSets};
use super::workspace::Workspace;
use super::SqpSolver;
use crate::bunch_kaufman::regularized_factor;
use crate::hessian::QuasiNewton;
use crate::problem::Problem;
use crate::result::SolveStats;
use postura_manifold::Manifold;
use postura_qp::{
    ActiveBound, ActiveSet, ColumnPattern, Hessian, Infeasibility, QpProblem, QpSolution, QpStatus,
};
use std::time::Instant;

/// QPs that take every row without screening after a screening that kept them all.
const SCREEN_SKIP: u32 = 7;

/// What the QP is built for.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum QpKind {
    Main,
    Restoration,
}

/// Result of one QP solve, copied out of the QP solver.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum QpOutcome {
    Optimal,
    Infeasible,
    Failed(QpStatus),
}

/// What QP to build: its kind, the trust radius, the restoration sets (restoration QP
/// only) and the second-order residual d that shifts the rows (SOC only).
#[derive(Clone, Copy)]
pub(super) struct QpRequest<'a> {
    pub kind: QpKind,
    pub rho: f64,
    pub sets: Option<&'a RestorationSets>,
    pub soc_shift: Option<&'a [f64]>,
}

impl QpRequest<'_> {
    /// The main QP (18)–(19) with radius ρ.
    pub(super) fn main(rho: f64) -> Self {
        QpRequest {
            kind: QpKind::Main,
            rho,
            sets: None,
            soc_shift: None,
        }
    }
}

/// How the QP reads the constraint matrix.
#[derive(Clone, Copy)]
struct MatrixLayout {
    /// Every row kept and no tangent constraint: the QP reads the Jacobian itself.
    jacobian_is_qp_matrix: bool,
    /// No tangent constraint: the kept rows' pattern is handed to the QP.
    with_pattern: bool,
    /// Kept problem rows.
    r: usize,
}

impl SqpSolver {
    /// Builds QP (18)–(19) (or the restoration QP) at the current x and solves it. On
    /// success the step is in `ws.z` (or `ws.z_soc` when `soc_shift` is given) and the
    /// multipliers in `ws.lambda_qp` / `ws.bound_mult`.
    ///
    /// Rows that cannot become active anywhere in the box zl ≤ z ≤ zu (their linearization
    /// stays strictly inside [l, u] over the whole box) are left out of the QP: this is
    /// exact, and cheap to test (O(n) per row), and it removes most collision and
    /// box-plane rows far from contact.
    pub(super) fn assemble_and_solve(
        &mut self,
        problem: &Problem,
        hess: &QuasiNewton,
        req: QpRequest<'_>,
        stats: &mut SolveStats,
    ) -> QpOutcome {
        let ws = &mut self.ws;
        trust_box(ws, problem, req.rho);
        row_bounds_and_gradient(ws, problem, req);
        select_rows(ws);
        let layout = copy_matrix(ws, problem);
        let has_warm = warm_start(ws, req.kind);
        let t = Instant::now();
        let inverse_in_h = self.regularized_hessian(hess, req.kind);
        stats.regularization_time += t.elapsed();

        let t = Instant::now();
        let ws = &mut self.ws;
        ws.qp_hessian_in_h = inverse_in_h;
        let diag_ready = diagnosis_warm_start(ws, req);
        let ws = &self.ws;
        let (m, k, r) = (ws.m, ws.k, layout.r);
        let rows = r + k;
        let qp = QpProblem {
            hessian: match hess.inverse_factor() {
                Some(j) => Hessian::InverseFactor {
                    h: ws.h.as_view(),
                    j: j.as_view(),
                },
                None => Hessian::Factor(ws.f.as_view()),
            },
            g: &ws.g_qp,
            a: if layout.jacobian_is_qp_matrix {
                ws.jac.rows(0, m)
            } else {
                ws.a.rows(0, rows)
            },
            l: &ws.l_qp[..rows],
            u: &ws.u_qp[..rows],
            zl: &ws.zl,
            zu: &ws.zu,
            a_pattern: if layout.jacobian_is_qp_matrix {
                Some(ColumnPattern {
                    ptr: &ws.pattern_ptr,
                    ranges: &ws.pattern_ranges,
                })
            } else if layout.with_pattern {
                Some(ColumnPattern {
                    ptr: &ws.qp_pattern_ptr,
                    ranges: &ws.qp_pattern_ranges,
                })
            } else {
                None
            },
        };
        self.qp
            .set_diagnosis_warm_start(diag_ready.then_some(&ws.diag_qp));
        let res = self.qp.solve(&qp, has_warm.then_some(&ws.warm));
        stats.qp_solves += 1;
        let outcome = match res {
            Err(_) => QpOutcome::Failed(QpStatus::NumericalFailure),
            Ok(sol) => match sol.status {
                QpStatus::Optimal => {
                    store_solution(&mut self.ws, sol, req, r);
                    QpOutcome::Optimal
                }
                QpStatus::Infeasible => {
                    let ws = &mut self.ws;
                    if let (QpKind::Main, None) = (req.kind, req.soc_shift) {
                        store_diagnosis(ws, sol, r);
                    }
                    let map = &ws.qp_rows;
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

    /// Assembles H for the QP's multipliers and regularizes it (Sec. III-D) into `ws.f`,
    /// unless the same H was factored last time. Returns whether the QP takes H itself
    /// with the approximation's inverse factor instead (BFGS without the floor).
    fn regularized_hessian(&mut self, hess: &QuasiNewton, kind: QpKind) -> bool {
        let ws = &mut self.ws;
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
        inverse.is_some()
    }

    /// Δq = −(gᵀz + ½ zᵀH'z) of the last QP's model (H' = F Fᵀ) for the step in `ws.z`.
    pub(super) fn predicted_reduction(&self) -> f64 {
        self.model_reduction(&self.ws.z)
    }

    /// Δq = −(gᵀz + ½ ‖Fᵀz‖²) of the last QP's model for a step z.
    pub(super) fn model_reduction(&self, z: &[f64]) -> f64 {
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
    pub(super) fn shrunk_radius(&self, rho: f64) -> f64 {
        let ws = &self.ws;
        let size = (0..ws.n).fold(0.0f64, |a, j| a.max(ws.z[j].abs() / ws.typical[j]));
        (0.5 * rho.min(size)).max(self.settings.rho_min)
    }

    /// Whether the trust radius limits the step in `ws.z` of the last QP of `kind`
    /// (restoration step-size test): [`Self::radius_active`] with a relative 1e-6.
    pub(super) fn radius_binds(&self, rho: f64, kind: QpKind) -> bool {
        self.radius_active(rho, kind, 1e-6)
    }

    /// Whether the step in `ws.z` of the last QP of `kind` reaches the trust region's
    /// boundary (radius growth): [`Self::radius_active`] with a relative 1e-9.
    pub(super) fn step_hits_trust_region(&self, rho: f64, kind: QpKind) -> bool {
        self.radius_active(rho, kind, 1e-9)
    }

    /// Whether the trust region ±ρ z_t limits the step in `ws.z`: some coordinate is
    /// within a relative `rel` of ±ρ z_t, or the QP's active set holds a bound of its box
    /// that is the radius' own (not the validity box's or a simple bound's). The active
    /// set decides at tiny radii: the QP meets a bound only to a few ulps of its O(1)
    /// data, which at ρ = 1e-14 is a relative 1e-3 of the radius.
    fn radius_active(&self, rho: f64, kind: QpKind, rel: f64) -> bool {
        let ws = &self.ws;
        let active = match kind {
            QpKind::Main => ws.active.as_ref(),
            QpKind::Restoration => ws.active_rest.as_ref(),
        };
        (0..ws.n).any(|j| {
            let t = rho * ws.typical[j];
            let at_radius = match active.and_then(|a| a.bounds.get(j)) {
                Some(ActiveBound::Upper) => ws.zu[j] == t,
                Some(ActiveBound::Lower) => ws.zl[j] == -t,
                _ => false,
            };
            at_radius || ws.z[j].abs() >= (1.0 - rel) * t
        })
    }
}

/// Trust region ∩ validity box ∩ simple bounds (Sec. III-B) into `zl`, `zu`.
fn trust_box(ws: &mut Workspace, problem: &Problem, rho: f64) {
    let man = problem.manifold();
    man.validity_box(&ws.x, &mut ws.box_lo, &mut ws.box_hi);
    for j in 0..ws.n {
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
}

/// Row bounds shifted by c (and by the SOC residual), relaxed on the restoration sets; the
/// QP gradient: ∇f, or ∇φ of (20) in restoration.
fn row_bounds_and_gradient(ws: &mut Workspace, problem: &Problem, req: QpRequest<'_>) {
    let (lo, up) = (problem.lower(), problem.upper());
    for i in 0..ws.m {
        let shift = ws.c[i] + req.soc_shift.map_or(0.0, |d| d[i]);
        ws.row_l[i] = lo[i] - shift;
        ws.row_u[i] = up[i] - shift;
    }
    match req.kind {
        QpKind::Main => ws.g_qp.copy_from_slice(&ws.g),
        QpKind::Restoration => {
            let sets = req.sets.expect("restoration QP needs its sets");
            for &i in &sets.lower {
                ws.row_l[i] = f64::NEG_INFINITY;
            }
            for &i in &sets.upper {
                ws.row_u[i] = f64::INFINITY;
            }
            ws.g_qp.fill(0.0);
            add_phi_gradient(problem, &ws.row_term, &ws.jac, sets, &mut ws.g_qp);
        }
    }
}

/// Keeps in `ws.qp_rows` the rows that can become active within the box ([`screen_rows`]),
/// or every row with a finite bound for a few QPs after a screening that kept them all.
fn select_rows(ws: &mut Workspace) {
    let finite_row = |l: f64, u: f64| !(l == f64::NEG_INFINITY && u == f64::INFINITY);
    if ws.screen_countdown > 0 {
        ws.screen_countdown -= 1;
        ws.qp_rows.clear();
        for i in 0..ws.m {
            if finite_row(ws.row_l[i], ws.row_u[i]) {
                ws.qp_rows.push(i);
            }
        }
    } else {
        let finite = screen_rows(ws);
        if ws.qp_rows.len() == finite {
            ws.screen_countdown = SCREEN_SKIP;
        }
    }
}

/// Copies the kept rows of the Jacobian (only their pattern's entries when there are no
/// tangent constraints) and their bounds into the QP's matrix, then the tangent
/// constraints of the manifold.
fn copy_matrix(ws: &mut Workspace, problem: &Problem) -> MatrixLayout {
    let (n, m, k) = (ws.n, ws.m, ws.k);
    let r = ws.qp_rows.len();
    let mq = m + k;
    let layout = MatrixLayout {
        jacobian_is_qp_matrix: r == m && k == 0,
        with_pattern: k == 0,
        r,
    };
    if !layout.jacobian_is_qp_matrix && layout.with_pattern {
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
    if !layout.jacobian_is_qp_matrix && !layout.with_pattern {
        for j in 0..n {
            let src = &ws.jac.as_slice()[j * m..(j + 1) * m];
            let dst = &mut ws.a.as_mut_slice()[j * mq..j * mq + r];
            for (d, &i) in dst.iter_mut().zip(&ws.qp_rows) {
                *d = src[i];
            }
        }
    }
    for (q, &i) in ws.qp_rows.iter().enumerate() {
        ws.l_qp[q] = ws.row_l[i];
        ws.u_qp[q] = ws.row_u[i];
    }
    if k > 0 {
        problem
            .manifold()
            .tangent_constraints(&ws.x, ws.a.view_mut((r, 0), (k, n)));
        for q in r..r + k {
            ws.l_qp[q] = 0.0;
            ws.u_qp[q] = 0.0;
        }
    }
    layout
}

/// The previous active set of this kind of QP, in problem-row terms, restricted to the
/// rows kept now, into `ws.warm`. Returns whether there is one.
fn warm_start(ws: &mut Workspace, kind: QpKind) -> bool {
    let warm_global = match kind {
        QpKind::Main => ws.active.as_ref(),
        QpKind::Restoration => ws.active_rest.as_ref(),
    };
    let Some(g) = warm_global else {
        return false;
    };
    ws.warm.rows.clear();
    for &i in &ws.qp_rows {
        ws.warm.rows.push(g.rows[i]);
    }
    for t in 0..ws.k {
        ws.warm.rows.push(g.rows[ws.m + t]);
    }
    ws.warm.bounds.clone_from(&g.bounds);
    true
}

/// The previous diagnosis of an infeasible main QP renumbered to this QP's rows, into
/// `ws.diag_qp` (main QPs without SOC shift only). Returns whether there is one.
fn diagnosis_warm_start(ws: &mut Workspace, req: QpRequest<'_>) -> bool {
    let (m, k, r) = (ws.m, ws.k, ws.qp_rows.len());
    let d = match (&ws.diag, req.kind) {
        (Some(d), QpKind::Main) if req.soc_shift.is_none() => d,
        _ => return false,
    };
    ws.qp_index.clear();
    ws.qp_index.resize(m + k, u32::MAX);
    for (q, &i) in ws.qp_rows.iter().enumerate() {
        ws.qp_index[i] = q as u32;
    }
    for t in 0..k {
        ws.qp_index[m + t] = (r + t) as u32;
    }
    let index = &ws.qp_index;
    let map = |list: &[usize], out: &mut Vec<usize>| {
        out.clear();
        out.extend(
            list.iter()
                .map(|&i| index[i])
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
        let q = index[i];
        if q != u32::MAX {
            rows[q as usize] = *side;
        }
    }
    ws.diag_qp
        .active_set
        .bounds
        .clone_from(&d.active_set.bounds);
    true
}

/// Copies an optimal QP solution out: the step (`z`, or `z_soc` for a SOC), the row and
/// bound multipliers, and (not for a SOC) the active set in problem rows for the next
/// warm start.
fn store_solution(ws: &mut Workspace, sol: &QpSolution, req: QpRequest<'_>, r: usize) {
    let (m, k) = (ws.m, ws.k);
    let out = if req.soc_shift.is_some() {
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
    if req.soc_shift.is_some() {
        return;
    }
    let slot = match req.kind {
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

/// Keeps the diagnosis of an infeasible main QP in problem rows (`ws.diag`): the warm
/// start of the next diagnosis within the same restoration phase.
fn store_diagnosis(ws: &mut Workspace, sol: &QpSolution, r: usize) {
    let Some(d) = sol.infeasibility.as_ref() else {
        return;
    };
    let (m, k) = (ws.m, ws.k);
    let map = &ws.qp_rows;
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

/// Keeps in `ws.qp_rows` the rows that can become active within the box: the range of
/// J_i z over the box, accumulated column by column (J is column-major). Centre/radius
/// form, branch-free: J_i z ranges over c_i ± r_i with c_i = Σ_j J_ij (zl_j + zu_j)/2 and
/// r_i = Σ_j |J_ij| (zu_j − zl_j)/2. Returns the number of rows with a finite bound.
fn screen_rows(ws: &mut Workspace) -> usize {
    let (m, n) = (ws.m, ws.n);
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
