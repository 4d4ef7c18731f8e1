//! Quasi-Newton Hessian approximations on manifolds (Sec. III-D): damped BFGS,
//! self-scaled BFGS and SR1, grouped or individual, moved between tangent spaces by
//! vector transport (eq. 22–23).

use crate::settings::{HessianMode, HessianUpdate};
use nalgebra::DMatrix;
use postura_manifold::{CartesianProduct, Manifold};
use std::ops::Range;

/// The tangent coordinates a function depends on: its variables' blocks.
#[derive(Clone, Debug)]
pub(crate) struct Support {
    /// Global tangent column of each local coordinate.
    pub cols: Vec<usize>,
    /// (variable index, local range) of each variable block.
    pub blocks: Vec<(usize, Range<usize>)>,
}

impl Support {
    pub(crate) fn new(manifold: &CartesianProduct, vars: &[usize]) -> Self {
        let mut cols = Vec::new();
        let mut blocks = Vec::new();
        for &v in vars {
            let r = manifold.tangent_range(v);
            blocks.push((v, cols.len()..cols.len() + r.len()));
            cols.extend(r);
        }
        Self { cols, blocks }
    }
    fn transport_is_identity(&self, manifold: &CartesianProduct) -> bool {
        self.blocks
            .iter()
            .all(|(v, _)| manifold.part(*v).transport_is_identity())
    }
}

/// Applies the transport along z to a local vector on `support` (in place).
fn transport_local(
    manifold: &CartesianProduct,
    support: &Support,
    x: &[f64],
    z: &[f64],
    v: &mut [f64],
) {
    for (var, r) in &support.blocks {
        let m = manifold.part(*var);
        if !m.transport_is_identity() {
            m.transport(
                manifold.sub_point(x, *var),
                manifold.sub_tangent(z, *var),
                &mut v[r.clone()],
            );
        }
    }
}

/// H ← T H Tᵀ on a local support (isometric transports).
fn transport_local_matrix(
    manifold: &CartesianProduct,
    support: &Support,
    x: &[f64],
    z: &[f64],
    h: &mut DMatrix<f64>,
    scratch: &mut Vec<f64>,
) {
    if support.transport_is_identity(manifold) {
        return;
    }
    let n = h.nrows();
    for col in h.as_mut_slice().chunks_exact_mut(n) {
        transport_local(manifold, support, x, z, col);
    }
    scratch.resize(n, 0.0);
    for i in 0..n {
        for j in 0..n {
            scratch[j] = h[(i, j)];
        }
        transport_local(manifold, support, x, z, scratch);
        for j in 0..n {
            h[(i, j)] = scratch[j];
        }
    }
}

/// Scratch vectors of [`quasi_newton_update`] (H s and the damped r), kept to avoid
/// allocating in the SQP loop.
#[derive(Clone, Debug, Default)]
pub(crate) struct UpdateScratch {
    hs: Vec<f64>,
    r: Vec<f64>,
    /// After a (damped, possibly self-scaled) BFGS update of the usual form:
    /// (sᵀHs, sᵀr, τ), with `hs` = H s and `r` the damped y, for the product form of the
    /// inverse factor; `None` after any other outcome.
    bfgs: Option<(f64, f64, f64)>,
}

/// One quasi-Newton update of `h` with the pair (s, y); returns false if skipped.
pub(crate) fn quasi_newton_update(
    h: &mut DMatrix<f64>,
    s: &[f64],
    y: &[f64],
    kind: HessianUpdate,
    scratch: &mut UpdateScratch,
) -> bool {
    let n = s.len();
    let UpdateScratch { hs, r, bfgs } = scratch;
    *bfgs = None;
    hs.resize(n, 0.0);
    r.resize(n, 0.0);
    // H s column by column (column-major storage); each entry sums over j in the same
    // order as a row-wise dot product would.
    hs.iter_mut().for_each(|v| *v = 0.0);
    for (col, &sj) in h.as_slice().chunks_exact(n).zip(s) {
        for (acc, &hij) in hs.iter_mut().zip(col) {
            *acc += hij * sj;
        }
    }
    let ss: f64 = s.iter().map(|v| v * v).sum();
    if ss == 0.0 || !ss.is_finite() {
        return false;
    }
    let shs: f64 = s.iter().zip(hs.iter()).map(|(a, b)| a * b).sum();
    let sy: f64 = s.iter().zip(y).map(|(a, b)| a * b).sum();
    match kind {
        HessianUpdate::Sr1 => {
            // w = y − Hs; skip when |wᵀs| < 1e-8 ‖s‖‖w‖ (Nocedal & Wright 6.26).
            let mut ww = 0.0;
            let mut ws = 0.0;
            for i in 0..n {
                let w = y[i] - hs[i];
                ww += w * w;
                ws += w * s[i];
            }
            if ws.abs() < 1e-8 * (ss * ww).sqrt() || ww == 0.0 {
                return false;
            }
            for (j, col) in h.as_mut_slice().chunks_exact_mut(n).enumerate() {
                let wj = y[j] - hs[j];
                for ((hij, &yi), &hsi) in col.iter_mut().zip(y).zip(hs.iter()) {
                    *hij += (yi - hsi) * wj / ws;
                }
            }
            true
        }
        HessianUpdate::Bfgs | HessianUpdate::SelfScaledBfgs => {
            let tiny = 1e-12 * ss;
            if shs <= tiny {
                // No curvature along s yet (e.g. an individual Hessian starting at 0).
                if sy > tiny {
                    for (col, &yj) in h.as_mut_slice().chunks_exact_mut(n).zip(y) {
                        for (hij, &yi) in col.iter_mut().zip(y) {
                            *hij += yi * yj / sy;
                        }
                    }
                    return true;
                }
                return false;
            }
            // Powell's damping: r = θy + (1 − θ)Hs with sᵀr ≥ 0.2 sᵀHs.
            let theta = if sy >= 0.2 * shs {
                1.0
            } else {
                0.8 * shs / (shs - sy)
            };
            let mut sr = 0.0;
            for i in 0..n {
                r[i] = theta * y[i] + (1.0 - theta) * hs[i];
                sr += s[i] * r[i];
            }
            if sr <= tiny {
                return false;
            }
            let tau = match kind {
                HessianUpdate::SelfScaledBfgs => (sr / shs).min(1.0),
                _ => 1.0,
            };
            for (j, col) in h.as_mut_slice().chunks_exact_mut(n).enumerate() {
                let (hsj, rj) = (hs[j], r[j]);
                for ((hij, &hsi), &ri) in col.iter_mut().zip(hs.iter()).zip(r.iter()) {
                    *hij = tau * (*hij - hsi * hsj / shs) + ri * rj / sr;
                }
            }
            *bfgs = Some((shs, sr, tau));
            true
        }
    }
}

/// A quasi-Newton approximation of the Hessian of a Lagrangian, grouped or individual.
#[derive(Clone, Debug)]
pub(crate) struct QuasiNewton {
    kind: HessianUpdate,
    mode: HessianMode,
    /// Initial diagonal per tangent coordinate.
    diag0: Vec<f64>,
    n: usize,
    /// Grouped: the n × n approximation.
    grouped: DMatrix<f64>,
    /// Individual: one support and matrix per cost term.
    cost: Vec<(Support, DMatrix<f64>)>,
    /// Individual: support of each constraint term and its rows.
    row_support: Vec<usize>,
    supports: Vec<Support>,
    rows: Vec<DMatrix<f64>>,
    /// σ_i: row i's matrix approximates σ_i ∇²c_i, with σ_i the expected sign of its
    /// multiplier (−1 for c ≥ l, +1 for c ≤ u, the current sign for two-sided rows), so
    /// that BFGS, which keeps its matrices positive definite, approximates the part of
    /// λ_i ∇²c_i = |λ_i| σ_i ∇²c_i that a local minimum makes positive.
    sigma: Vec<f64>,
    /// Fixed σ for one-sided rows, None for two-sided and equality rows.
    fixed_sigma: Vec<Option<f64>>,
    scratch: Vec<f64>,
    update_scratch: UpdateScratch,
    s_local: Vec<f64>,
    y_local: Vec<f64>,
    /// Grouped BFGS / self-scaled BFGS: J with J Jᵀ = H⁻¹, kept by product-form updates
    /// in O(n²) (so that the QP needs no factorization); `inverse_valid` is false for SR1,
    /// individual mode, or after an update the product form does not cover.
    inverse: DMatrix<f64>,
    inverse_valid: bool,
    /// Whether to keep `inverse` at all ([`crate::SqpSettings::regularize_bfgs`] off).
    keep_inverse: bool,
    ju: Vec<f64>,
}

/// How an approximation is updated: formula, grouped or individual, initial scale, and
/// whether a grouped BFGS approximation keeps its inverse factor.
#[derive(Clone, Copy, Debug)]
pub(crate) struct QuasiNewtonConfig {
    pub kind: HessianUpdate,
    pub mode: HessianMode,
    /// The initial approximation is `scale · diag(curvature)`.
    pub scale: f64,
    pub keep_inverse: bool,
}

/// The terms of a Lagrangian: `cost_vars[k]` are the variables of cost term k,
/// `constraint_vars[t]` and `rows[t]` the variables and row range of constraint term t,
/// `bounds` the rows' (lower, upper) bounds.
pub(crate) struct TermStructure<'a> {
    pub cost_vars: &'a [Vec<usize>],
    pub constraint_vars: &'a [Vec<usize>],
    pub rows: &'a [Range<usize>],
    pub bounds: (&'a [f64], &'a [f64]),
}

/// The secant data of an individual update, all at T_{x⁺} M (the old quantities already
/// transported): the step s, the cost-term gradients (n × cost terms, by columns) and
/// constraint Jacobians (m × n) at x and x⁺, which rows are linear, and the multipliers.
pub(crate) struct SecantData<'a> {
    pub s: &'a [f64],
    pub cost_grads_old: &'a DMatrix<f64>,
    pub cost_grads_new: &'a DMatrix<f64>,
    pub jac_old: &'a DMatrix<f64>,
    pub jac_new: &'a DMatrix<f64>,
    pub linear_rows: &'a [bool],
    pub lambda: &'a [f64],
}

impl QuasiNewton {
    /// A new approximation of the Lagrangian of `terms`, started at
    /// `config.scale · diag(curvature)` (`curvature`: one entry per tangent coordinate).
    pub(crate) fn new(
        manifold: &CartesianProduct,
        config: QuasiNewtonConfig,
        curvature: &[f64],
        terms: &TermStructure<'_>,
    ) -> Self {
        let QuasiNewtonConfig {
            kind,
            mode,
            scale,
            keep_inverse,
        } = config;
        let TermStructure {
            cost_vars,
            constraint_vars,
            rows,
            bounds,
        } = *terms;
        let m = bounds.0.len();
        let n = manifold.tangent_size();
        let mut qn = Self {
            kind,
            mode,
            diag0: curvature.iter().map(|c| scale * c).collect(),
            n,
            grouped: DMatrix::zeros(0, 0),
            cost: Vec::new(),
            row_support: vec![0; m],
            supports: Vec::new(),
            rows: Vec::new(),
            sigma: vec![1.0; m],
            fixed_sigma: vec![None; m],
            scratch: Vec::new(),
            update_scratch: UpdateScratch::default(),
            s_local: Vec::new(),
            y_local: Vec::new(),
            inverse: DMatrix::zeros(0, 0),
            inverse_valid: false,
            keep_inverse,
            ju: Vec::new(),
        };
        match mode {
            HessianMode::Grouped => qn.grouped = DMatrix::zeros(n, n),
            HessianMode::Individual => {
                qn.cost = cost_vars
                    .iter()
                    .map(|v| {
                        let s = Support::new(manifold, v);
                        let k = s.cols.len();
                        (s, DMatrix::zeros(k, k))
                    })
                    .collect();
                for (t, vars) in constraint_vars.iter().enumerate() {
                    qn.supports.push(Support::new(manifold, vars));
                    for r in rows[t].clone() {
                        qn.row_support[r] = t;
                    }
                }
                for r in 0..m {
                    let (lo, up) = (bounds.0[r].is_finite(), bounds.1[r].is_finite());
                    qn.fixed_sigma[r] = match (lo, up) {
                        (true, false) => Some(-1.0),
                        (false, true) => Some(1.0),
                        _ => None,
                    };
                    qn.sigma[r] = qn.fixed_sigma[r].unwrap_or(1.0);
                }
                qn.rows = (0..m)
                    .map(|r| {
                        let k = qn.supports[qn.row_support[r]].cols.len();
                        DMatrix::zeros(k, k)
                    })
                    .collect();
            }
        }
        qn.reset();
        qn
    }

    /// Back to the initial approximation: scale · diag(curvature) for the Lagrangian and
    /// the costs, zero for the constraints.
    pub(crate) fn reset(&mut self) {
        match self.mode {
            HessianMode::Grouped => {
                self.grouped.as_mut_slice().fill(0.0);
                for i in 0..self.n {
                    self.grouped[(i, i)] = self.diag0[i];
                }
                self.inverse_valid = self.keep_inverse
                    && self.kind != HessianUpdate::Sr1
                    && self.diag0.iter().all(|d| d.is_finite() && *d > 0.0);
                if self.inverse_valid {
                    if self.inverse.nrows() == self.n {
                        self.inverse.as_mut_slice().fill(0.0);
                    } else {
                        self.inverse = DMatrix::zeros(self.n, self.n);
                    }
                    for i in 0..self.n {
                        self.inverse[(i, i)] = 1.0 / self.diag0[i].sqrt();
                    }
                }
            }
            HessianMode::Individual => {
                for (s, h) in &mut self.cost {
                    h.fill(0.0);
                    for (a, &c) in s.cols.iter().enumerate() {
                        h[(a, a)] = self.diag0[c];
                    }
                }
                for h in &mut self.rows {
                    h.fill(0.0);
                }
            }
        }
    }

    /// Writes the Hessian of the Lagrangian f + λᵀc for the multipliers λ into `out`
    /// (in individual mode: the cost terms' approximations plus λ_i times each row's).
    pub(crate) fn assemble(&self, lambda: &[f64], out: &mut DMatrix<f64>) {
        match self.mode {
            HessianMode::Grouped => out.as_mut_slice().copy_from_slice(self.grouped.as_slice()),
            HessianMode::Individual => {
                out.as_mut_slice().fill(0.0);
                for (s, h) in &self.cost {
                    add_local(out, &s.cols, h, 1.0);
                }
                for (r, h) in self.rows.iter().enumerate() {
                    if lambda[r] != 0.0 {
                        let s = &self.supports[self.row_support[r]];
                        add_local(out, &s.cols, h, lambda[r] * self.sigma[r]);
                    }
                }
                // A proximal floor δI (δ = 1e-3 × the initial diagonal): individual
                // approximations leave directions without any curvature (linear costs,
                // constraints whose multipliers are still zero), and a QP Hessian mixing
                // unit and vanishing curvatures is needlessly ill-conditioned. The floor
                // does not move KKT points (it only damps the step).
                for i in 0..self.n {
                    out[(i, i)] += 1e-3 * self.diag0[i];
                }
            }
        }
    }

    /// Transports every approximation from T_x M to T_{x⊕z} M.
    pub(crate) fn transport(&mut self, manifold: &CartesianProduct, x: &[f64], z: &[f64]) {
        match self.mode {
            HessianMode::Grouped => {
                if !manifold.transport_is_identity() {
                    manifold.transport_matrix_blockwise(x, z, &mut self.grouped, &mut self.scratch);
                    if self.inverse_valid {
                        // (T H Tᵀ)⁻¹ = T H⁻¹ Tᵀ for the isometric transports: J ← T J.
                        manifold.transport_rows_blockwise(
                            x,
                            z,
                            &mut self.inverse,
                            &mut self.scratch,
                        );
                    }
                }
            }
            HessianMode::Individual => {
                for (s, h) in &mut self.cost {
                    transport_local_matrix(manifold, s, x, z, h, &mut self.scratch);
                }
                for (r, h) in self.rows.iter_mut().enumerate() {
                    let s = &self.supports[self.row_support[r]];
                    transport_local_matrix(manifold, s, x, z, h, &mut self.scratch);
                }
            }
        }
    }

    /// Grouped update with s = T_z z and y = ∇L(x⁺) − T_z ∇L(x) (eq. 22–23).
    pub(crate) fn update_grouped(&mut self, s: &[f64], y: &[f64]) {
        let updated =
            quasi_newton_update(&mut self.grouped, s, y, self.kind, &mut self.update_scratch);
        if !(self.inverse_valid && updated) {
            return;
        }
        match self.update_scratch.bfgs {
            Some((shs, sr, tau)) => self.update_inverse(s, shs, sr, tau),
            None => self.inverse_valid = false,
        }
    }

    /// Product form of the BFGS update (Brodlie, Gourlay & Greenstadt 1973) on the inverse
    /// factor. With H' = τH, g = H' s, σ = sᵀH's and γ = sᵀr, the update is
    /// H₊ = (I + u sᵀ) H' (I + s uᵀ) with u = r/√(σγ) − g/σ, so
    /// H₊⁻¹ = M H'⁻¹ Mᵀ with M = (I + s uᵀ)⁻¹ = I − s uᵀ √(σ/γ) (as 1 + uᵀs = √(γ/σ)),
    /// and J₊ = M J/√τ: two O(n²) passes.
    fn update_inverse(&mut self, s: &[f64], shs: f64, sr: f64, tau: f64) {
        let n = self.n;
        let sigma = tau * shs;
        let (hs, r) = (&self.update_scratch.hs, &self.update_scratch.r);
        let a = 1.0 / (sigma * sr).sqrt();
        // u = r/√(σγ) − g/σ with g = τ H s: the τ cancels in g/σ.
        let u: &mut Vec<f64> = &mut self.ju;
        u.clear();
        u.extend(r.iter().zip(hs.iter()).map(|(ri, hi)| a * ri - hi / shs));
        let c = (sigma / sr).sqrt();
        let scale = 1.0 / tau.sqrt();
        for col in self.inverse.as_mut_slice().chunks_exact_mut(n) {
            if scale != 1.0 {
                col.iter_mut().for_each(|v| *v *= scale);
            }
            let ut_j = dot(u, col);
            let f = c * ut_j;
            for (v, si) in col.iter_mut().zip(s) {
                *v -= f * si;
            }
        }
        // A branch-free scan (it vectorizes; `all` stops early but does not).
        self.inverse_valid = self.inverse.iter().fold(true, |ok, v| ok & v.is_finite());
    }

    /// J with J Jᵀ = H⁻¹ for the current grouped approximation, when it is kept.
    pub(crate) fn inverse_factor(&self) -> Option<&DMatrix<f64>> {
        (self.mode == HessianMode::Grouped && self.inverse_valid).then_some(&self.inverse)
    }

    /// Individual updates: each cost term's and each nonlinear row's approximation takes
    /// its own secant pair from `data`.
    pub(crate) fn update_individual(&mut self, data: &SecantData<'_>) {
        let SecantData {
            s,
            cost_grads_old,
            cost_grads_new,
            jac_old,
            jac_new,
            linear_rows,
            lambda,
        } = *data;
        let hs = &mut self.update_scratch;
        let mut sl = std::mem::take(&mut self.s_local);
        let mut yl = std::mem::take(&mut self.y_local);
        for (k, (sup, h)) in self.cost.iter_mut().enumerate() {
            sl.clear();
            yl.clear();
            for &c in &sup.cols {
                sl.push(s[c]);
                yl.push(cost_grads_new[(c, k)] - cost_grads_old[(c, k)]);
            }
            quasi_newton_update(h, &sl, &yl, self.kind, hs);
        }
        // Self-scaling addresses the scale of a Lagrangian approximation started at the
        // identity; the constraint approximations start at zero, so they use plain BFGS.
        let row_kind = match self.kind {
            HessianUpdate::SelfScaledBfgs => HessianUpdate::Bfgs,
            k => k,
        };
        for (r, h) in self.rows.iter_mut().enumerate() {
            if linear_rows[r] {
                continue;
            }
            if self.fixed_sigma[r].is_none() && lambda[r] != 0.0 {
                let sign = lambda[r].signum();
                if sign != self.sigma[r] {
                    // The multiplier changed sign: the old curvature has the wrong sign.
                    self.sigma[r] = sign;
                    h.fill(0.0);
                }
            }
            let sigma = self.sigma[r];
            let sup = &self.supports[self.row_support[r]];
            sl.clear();
            yl.clear();
            for &c in &sup.cols {
                sl.push(s[c]);
                yl.push(sigma * (jac_new[(r, c)] - jac_old[(r, c)]));
            }
            quasi_newton_update(h, &sl, &yl, row_kind, hs);
        }
        self.s_local = sl;
        self.y_local = yl;
    }

    /// Grouped or individual.
    pub(crate) fn mode(&self) -> HessianMode {
        self.mode
    }
}

fn add_local(out: &mut DMatrix<f64>, cols: &[usize], h: &DMatrix<f64>, w: f64) {
    for (b, &cb) in cols.iter().enumerate() {
        for (a, &ca) in cols.iter().enumerate() {
            out[(ca, cb)] += w * h[(a, b)];
        }
    }
}

/// Dot product with four partial sums (it vectorizes; a single running sum does not).
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0f64; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for k in 0..4 {
            acc[k] += x[k] * y[k];
        }
    }
    let tail: f64 = ra.iter().zip(rb).map(|(x, y)| x * y).sum();
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn product_form_keeps_the_inverse_factor_of_the_approximation() {
        // Grouped BFGS and self-scaled BFGS on a product with S² parts (non-identity
        // transports): after transports and damped updates, J Jᵀ H = I.
        use postura_manifold::{make, Manifold};
        let man = CartesianProduct::new(vec![make::s2(), make::real(3), make::s2(), make::so3()]);
        let n = man.tangent_size();
        let x = [
            0.0, 0.0, 1.0, 0.1, 0.2, 0.3, 0.6, 0.0, 0.8, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0,
            1.0,
        ];
        assert_eq!(x.len(), man.repr_size());
        let mut rng = 0x9e3779b97f4a7c15u64;
        let mut next = move || {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            (rng >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let curvature = vec![1.0; n];
        let lo = vec![f64::NEG_INFINITY; 0];
        for kind in [HessianUpdate::Bfgs, HessianUpdate::SelfScaledBfgs] {
            let mut qn = QuasiNewton::new(
                &man,
                QuasiNewtonConfig {
                    kind,
                    mode: HessianMode::Grouped,
                    scale: 0.5,
                    keep_inverse: true,
                },
                &curvature,
                &TermStructure {
                    cost_vars: &[],
                    constraint_vars: &[],
                    rows: &[],
                    bounds: (&lo, &lo),
                },
            );
            let mut xc = x.to_vec();
            for it in 0..12 {
                let z: Vec<f64> = (0..n).map(|_| 0.3 * next()).collect();
                qn.transport(&man, &xc, &z);
                let mut s = z.clone();
                man.transport(&xc, &z, &mut s);
                let mut xn = vec![0.0; xc.len()];
                man.retract(&xc, &z, &mut xn);
                xc = xn;
                // y from a fixed SPD matrix, with a negative-curvature pair now and then
                // (damping).
                let mut y: Vec<f64> = (0..n)
                    .map(|i| (i as f64 + 1.0) * s[i] + 0.1 * s[(i + 1) % n])
                    .collect();
                if it % 5 == 4 {
                    y.iter_mut().for_each(|v| *v = -*v);
                }
                qn.update_grouped(&s, &y);
                let j = qn.inverse_factor().expect("kept for BFGS");
                let err = (j * j.transpose() * &qn.grouped - DMatrix::identity(n, n)).amax();
                assert!(err < 1e-8, "{kind:?} after {} updates: {err:e}", it + 1);
            }
        }
        // SR1 and the floor on: no inverse factor.
        for (kind, keep) in [(HessianUpdate::Sr1, true), (HessianUpdate::Bfgs, false)] {
            let qn = QuasiNewton::new(
                &man,
                QuasiNewtonConfig {
                    kind,
                    mode: HessianMode::Grouped,
                    scale: 1.0,
                    keep_inverse: keep,
                },
                &curvature,
                &TermStructure {
                    cost_vars: &[],
                    constraint_vars: &[],
                    rows: &[],
                    bounds: (&lo, &lo),
                },
            );
            assert!(qn.inverse_factor().is_none(), "{kind:?}");
        }
    }

    #[test]
    fn updates_satisfy_the_secant_equation() {
        // On a convex quadratic with exact y = A s, BFGS and SR1 satisfy H⁺ s = y.
        let a = DMatrix::from_row_slice(3, 3, &[4.0, 1.0, 0.0, 1.0, 3.0, 0.5, 0.0, 0.5, 2.0]);
        let s = [0.3, -0.2, 0.1];
        let y: Vec<f64> = (&a * nalgebra::DVector::from_column_slice(&s))
            .as_slice()
            .to_vec();
        for kind in [HessianUpdate::Bfgs, HessianUpdate::Sr1] {
            let mut h = DMatrix::identity(3, 3);
            let mut scratch = UpdateScratch::default();
            assert!(quasi_newton_update(&mut h, &s, &y, kind, &mut scratch));
            let hs = &h * nalgebra::DVector::from_column_slice(&s);
            for i in 0..3 {
                assert!((hs[i] - y[i]).abs() < 1e-12, "{kind:?}");
            }
            assert!((&h - h.transpose()).amax() < 1e-12);
        }
        // Damping keeps BFGS positive definite under negative curvature.
        let mut h = DMatrix::identity(3, 3);
        let yneg: Vec<f64> = y.iter().map(|v| -v).collect();
        let mut scratch = UpdateScratch::default();
        for kind in [HessianUpdate::Bfgs, HessianUpdate::SelfScaledBfgs] {
            quasi_newton_update(&mut h, &s, &yneg, kind, &mut scratch);
            assert!(h.clone().symmetric_eigenvalues().min() > 0.0, "{kind:?}");
        }
    }
}
