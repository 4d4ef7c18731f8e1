//! Verification and iterative refinement of the dual active-set iterate.
//!
//! The verification measures, for the current point and working-set multipliers, every
//! constraint (the active ones included: they are expected tight, and drift under an
//! ill-conditioned factorization) and the stationarity of the Lagrangian, both scaled.
//! The refinement is one Newton correction of the equality-constrained problem of the
//! working set, solved with the current factorization (`J`, `R`): for the residuals
//! `r_d = H z + g − N u` and `r_p = b − Nᵀ z`, the correction `(Δz, Δu)` solves the same
//! system as the iterate itself with `g ← r_d`, `b ← r_p`.

use super::{Data, Engine};
use crate::linalg::{axpy, dot};

/// Scaled residuals of an iterate (see [`Engine::residuals`]).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct Residuals {
    /// Largest violation of a constraint, or distance of an active one from its bound,
    /// divided by the Euclidean norm of the constraint's row (bounds: unscaled).
    pub primal: f64,
    /// `‖H z + g + Aᵀλ + μ‖∞ / (1 + max(‖H z‖∞, ‖g‖∞, ‖Aᵀλ + μ‖∞))`, and any inequality
    /// multiplier of the wrong sign on the same scale.
    pub dual: f64,
}

impl Engine {
    /// `out += α σ n` for constraint `idx` (`α` already includes σ).
    #[inline(always)]
    fn add_normal(&self, data: &Data, idx: usize, alpha: f64, out: &mut [f64]) {
        if idx >= self.m {
            out[idx - self.m] += alpha;
            return;
        }
        let rows = &data.rows;
        match &rows.sparse {
            Some(sp) => {
                let (cols, vals) = sp.row(rows.part(idx));
                for (c, v) in cols.iter().zip(vals) {
                    out[*c as usize] += alpha * v;
                }
            }
            None => axpy(alpha, rows.dense(idx), &mut out[..rows.nd]),
        }
        if let Some((ix, cf)) = rows.extra {
            out[ix[idx] as usize] += alpha * cf[idx];
        }
    }

    /// `ref_g ← H z + g − Σₖ uₖ σₖ nₖ` (`hz` = H z); returns `‖Σₖ uₖ σₖ nₖ‖∞`.
    #[inline(always)]
    fn stationarity(&mut self, data: &Data, hz: &[f64]) -> f64 {
        let n = self.n;
        let mut an = std::mem::take(&mut self.ref_y);
        an.clear();
        an.resize(n, 0.0);
        for (a, u) in self.act.iter().zip(&self.mult) {
            self.add_normal(data, a.idx as usize, a.sign * u, &mut an);
        }
        self.ref_g.clear();
        self.ref_g
            .extend(hz.iter().zip(data.g).zip(&an).map(|((h, g), a)| h + g - a));
        let norm = an.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        self.ref_y = an;
        norm
    }

    /// Scaled residuals of the current iterate `(z, u)` for the problem `data` whose
    /// Hessian times z is `hz` (see [`Residuals`]). Every general row and bound is scanned.
    pub fn residuals(&mut self, data: &Data, hz: &[f64]) -> Residuals {
        let rows = &data.rows;
        let mut primal = 0.0f64;
        for i in 0..rows.m {
            let (l, u) = (rows.l[i], rows.u[i]);
            if l == f64::NEG_INFINITY && u == f64::INFINITY {
                continue;
            }
            let v = rows.value(i, &self.z);
            primal = primal.max((l - v).max(v - u) * rows.rnorm_inv[i]);
        }
        for j in 0..self.n {
            let v = self.z[j];
            primal = primal.max((data.zl[j] - v).max(v - data.zu[j]));
        }
        for a in &self.act {
            let idx = a.idx as usize;
            let w = if idx < self.m {
                rows.rnorm_inv[idx]
            } else {
                1.0
            };
            let gap = (self.value(data, idx, a.sign) - a.b).abs() * w;
            primal = primal.max(gap);
        }
        let an = self.stationarity(data, hz);
        let hmax = hz.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let gmax = data.g.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let scale = 1.0 + hmax.max(gmax).max(an);
        let rmax = self.ref_g.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let mut dual = rmax / scale;
        for (a, u) in self.act.iter().zip(&self.mult) {
            if !a.eq {
                let idx = a.idx as usize;
                let w = if idx < self.m {
                    1.0 / rows.rnorm_inv[idx]
                } else {
                    1.0
                };
                dual = dual.max((-u).max(0.0) * w / scale);
            }
        }
        if !(primal.is_finite() && dual.is_finite()) {
            return Residuals {
                primal: f64::INFINITY,
                dual: f64::INFINITY,
            };
        }
        Residuals { primal, dual }
    }

    /// One step of iterative refinement of `(z, u)` on the working set's equality system,
    /// with the current factorization; `hz` = H z at the current z.
    pub fn refine(&mut self, data: &Data, hz: &[f64]) {
        let (n, q) = (self.n, self.act.len());
        self.stationarity(data, hz);
        // r_p = b − σ nᵀ z.
        let mut rp = std::mem::take(&mut self.ref_b);
        rp.clear();
        for a in &self.act {
            rp.push(a.b - self.value(data, a.idx as usize, a.sign));
        }
        // c' = Jᵀ r_d, y₁ = R⁻ᵀ r_p, Δu = R⁻¹ (y₁ + c'₁), Δz = J₁ y₁ − J₂ c'₂.
        let mut cp = std::mem::take(&mut self.ref_y);
        cp.clear();
        cp.extend((0..n).map(|k| dot(self.col(k), &self.ref_g)));
        let mut y = vec![0.0; q];
        for i in 0..q {
            let s = dot(&self.r[i * n..i * n + i], &y[..i]);
            y[i] = (rp[i] - s) / self.r[i * n + i];
        }
        let mut du: Vec<f64> = (0..q).map(|i| y[i] + cp[i]).collect();
        for k in (0..q).rev() {
            let dk = du[k] / self.r[k * n + k];
            du[k] = dk;
            if k > 0 && dk != 0.0 {
                axpy(-dk, &self.r[k * n..k * n + k], &mut du[..k]);
            }
        }
        for k in 0..n {
            let coef = if k < q { y[k] } else { -cp[k] };
            if coef != 0.0 {
                let (col, z) = (&self.j[k * n..(k + 1) * n], &mut self.z);
                axpy(coef, col, z);
            }
        }
        for (u, d) in self.mult.iter_mut().zip(&du) {
            *u += d;
        }
        self.ref_b = rp;
        self.ref_y = cp;
    }
}
