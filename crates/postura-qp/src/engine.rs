//! The dual active-set core (Goldfarb–Idnani, 1983).
//!
//! Every one-sided constraint is written `σ nᵢᵀ z ≥ σ bᵢ` (σ = +1 for a lower bound,
//! σ = −1 for an upper bound), so that its multiplier `uᵢ` is non-negative when it is an
//! inequality. The active normals `N` (n × q) are kept factored through
//!
//! ```text
//!     J = U⁻¹ Q   (so that J Jᵀ = H⁻¹, Jᵀ H J = I),      Jᵀ N = [R; 0],   R upper triangular,
//! ```
//!
//! where `H = Uᵀ U`. Adding a constraint applies one Householder reflection to the last
//! `n − q` columns of `J` (a rank-one update, because the reflected vector is the primal step
//! direction that is already known); dropping one restores the triangle of `R` with Givens
//! rotations. The iterate always minimizes the objective on the manifold of its active
//! constraints with non-negative inequality multipliers (dual feasibility); the dual
//! objective increases until no constraint is violated (optimal) or a violated constraint
//! can be added with an unbounded dual step (infeasible).

use crate::linalg::{axpy, axpy4, axpy_cols4, dot, dot4, norm2, rotate, two_cols};

mod refine;
pub(crate) use refine::Residuals;

/// One constraint of the working set: `sign · nᵀ z ≥ b` (with `b = sign · bound`).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Act {
    /// Constraint index: `0..m` general rows, `m..m+n` simple bounds.
    pub idx: u32,
    /// σ = +1 (lower bound side) or −1 (upper bound side).
    pub sign: f64,
    /// Equality (never dropped, multiplier of any sign).
    pub eq: bool,
    /// Right-hand side `σ · bound`.
    pub b: f64,
}

/// The general rows as the core sees them: a dense part over the first `nd` variables,
/// optionally through an index map, plus optionally one extra unit-like entry per row
/// (used by the elastic problem, whose rows are `(aᵢ, ±e_{n+k})`).
#[derive(Clone, Copy)]
pub(crate) struct Rows<'a> {
    pub m: usize,
    pub nd: usize,
    /// Dense parts, row `r` stored contiguously at `r·nd .. (r+1)·nd`.
    pub at: &'a [f64],
    /// Row `i` uses dense part `src[i]` (identity when `None`).
    pub src: Option<&'a [u32]>,
    /// Extra entry of row `i`: coefficient `coef[i]` on variable `idx[i]`.
    pub extra: Option<(&'a [u32], &'a [f64])>,
    /// The same dense parts compressed by rows, when A is sparse enough for that to pay:
    /// the hot loops (violations, `Jᵀ n`) then cost the non-zeros instead of `nd` per row.
    pub sparse: Option<SparseRows<'a>>,
    /// Inverse Euclidean norms of the rows (violations are compared after normalization).
    pub rnorm_inv: &'a [f64],
    pub l: &'a [f64],
    pub u: &'a [f64],
}

/// Compressed sparse rows of the dense parts: row `r` has entries `ptr[r]..ptr[r + 1]` of
/// `col` / `val`.
#[derive(Clone, Copy)]
pub(crate) struct SparseRows<'a> {
    pub ptr: &'a [u32],
    pub col: &'a [u32],
    pub val: &'a [f64],
}

impl SparseRows<'_> {
    /// Column indices and values of dense part `r`.
    #[inline(always)]
    pub fn row(&self, r: usize) -> (&[u32], &[f64]) {
        let (a, b) = (self.ptr[r] as usize, self.ptr[r + 1] as usize);
        (&self.col[a..b], &self.val[a..b])
    }
}

/// The four contiguous rows `rows[k]` of `at` (row length `nd`).
#[inline(always)]
fn four_rows<'a>(at: &'a [f64], nd: usize, rows: &[usize; 4]) -> [&'a [f64]; 4] {
    [
        &at[rows[0] * nd..(rows[0] + 1) * nd],
        &at[rows[1] * nd..(rows[1] + 1) * nd],
        &at[rows[2] * nd..(rows[2] + 1) * nd],
        &at[rows[3] * nd..(rows[3] + 1) * nd],
    ]
}

/// Keeps row `i` (value `v`) as the pick when its normalized violation exceeds `best`.
/// A function rather than a closure so that it is always inlined into the scan.
#[inline(always)]
fn visit_row(rows: &Rows<'_>, i: usize, v: f64, best: &mut f64, pick: &mut Option<Act>) {
    let (l, u) = (rows.l[i], rows.u[i]);
    let w = rows.rnorm_inv[i];
    let vl = (l - v) * w;
    let vu = (v - u) * w;
    if vl > *best {
        *best = vl;
        *pick = Some(Act {
            idx: i as u32,
            sign: 1.0,
            eq: l == u,
            b: l,
        });
    } else if vu > *best {
        *best = vu;
        *pick = Some(Act {
            idx: i as u32,
            sign: -1.0,
            eq: l == u,
            b: -u,
        });
    }
}

/// `Σ val_e x[col_e]`.
#[inline(always)]
fn sparse_dot(col: &[u32], val: &[f64], x: &[f64]) -> f64 {
    let mut s = [0.0f64; 2];
    let cc = col.chunks_exact(2);
    let vc = val.chunks_exact(2);
    let (cr, vr) = (cc.remainder(), vc.remainder());
    for (c, v) in cc.zip(vc) {
        s[0] += v[0] * x[c[0] as usize];
        s[1] += v[1] * x[c[1] as usize];
    }
    let mut t = s[0] + s[1];
    if let (Some(c), Some(v)) = (cr.first(), vr.first()) {
        t += v * x[*c as usize];
    }
    t
}

/// [`sparse_dot`] against four vectors at once: for each, the same two accumulators in the
/// same order (bitwise the same results), one pass over the non-zeros.
#[inline(always)]
fn sparse_dot4(col: &[u32], val: &[f64], x: [&[f64]; 4]) -> [f64; 4] {
    let mut s = [[0.0f64; 2]; 4];
    let cc = col.chunks_exact(2);
    let vc = val.chunks_exact(2);
    let (cr, vr) = (cc.remainder(), vc.remainder());
    for (c, v) in cc.zip(vc) {
        let (c0, c1) = (c[0] as usize, c[1] as usize);
        for k in 0..4 {
            s[k][0] += v[0] * x[k][c0];
            s[k][1] += v[1] * x[k][c1];
        }
    }
    let mut t = [0.0f64; 4];
    for k in 0..4 {
        t[k] = s[k][0] + s[k][1];
        if let (Some(c), Some(v)) = (cr.first(), vr.first()) {
            t[k] += v * x[k][*c as usize];
        }
    }
    t
}

impl Rows<'_> {
    /// Index of row `i`'s dense part.
    #[inline(always)]
    fn part(&self, i: usize) -> usize {
        match self.src {
            Some(s) => s[i] as usize,
            None => i,
        }
    }

    #[inline(always)]
    fn dense(&self, i: usize) -> &[f64] {
        let r = self.part(i);
        &self.at[r * self.nd..(r + 1) * self.nd]
    }

    /// `aᵢᵀ z`.
    #[inline(always)]
    pub fn value(&self, i: usize, z: &[f64]) -> f64 {
        let mut v = match &self.sparse {
            Some(sp) => {
                let (c, a) = sp.row(self.part(i));
                sparse_dot(c, a, z)
            }
            None => dot(self.dense(i), &z[..self.nd]),
        };
        if let Some((ix, cf)) = self.extra {
            v += cf[i] * z[ix[i] as usize];
        }
        v
    }
}

/// Problem data seen by the core.
#[derive(Clone, Copy)]
pub(crate) struct Data<'a> {
    pub n: usize,
    pub rows: Rows<'a>,
    pub zl: &'a [f64],
    pub zu: &'a [f64],
    pub g: &'a [f64],
}

/// Tolerances of the core.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Tol {
    pub primal: f64,
    pub dependency: f64,
    pub dual: f64,
    pub max_iterations: usize,
}

/// How a run ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Outcome {
    Optimal,
    Infeasible,
    MaxIterations,
    NumericalFailure,
}

/// Workspace and state of the core; all buffers are reused across runs of the same sizes.
#[derive(Default, Debug)]
pub(crate) struct Engine {
    n: usize,
    m: usize,
    /// J (n × n, column-major). Filled by the caller before [`Engine::run`].
    pub j: Vec<f64>,
    r: Vec<f64>,
    /// c = Jᵀ g, updated together with J.
    c: Vec<f64>,
    pub z: Vec<f64>,
    /// Multipliers of the working set (same order as `act`).
    pub mult: Vec<f64>,
    pub act: Vec<Act>,
    /// 1 where the constraint (rows then bounds) is in the working set.
    pub state: Vec<u8>,
    d: Vec<f64>,
    rr: Vec<f64>,
    s: Vec<f64>,
    w: Vec<f64>,
    y: Vec<f64>,
    pub iterations: usize,
    /// The constraint that could not be added when the last run proved infeasibility.
    violated: Option<Act>,
    /// Buffers of the verification and refinement ([`Engine::residuals`],
    /// [`Engine::refine`]).
    ref_g: Vec<f64>,
    ref_b: Vec<f64>,
    ref_y: Vec<f64>,
}

impl Engine {
    /// Sizes the buffers (no allocation when the sizes repeat).
    pub fn prepare(&mut self, n: usize, m: usize) {
        self.n = n;
        self.m = m;
        self.j.resize(n * n, 0.0);
        self.r.resize(n * n, 0.0);
        for v in [
            &mut self.c,
            &mut self.z,
            &mut self.d,
            &mut self.rr,
            &mut self.s,
            &mut self.w,
            &mut self.y,
        ] {
            v.resize(n, 0.0);
        }
        self.state.resize(m + n, 0);
        if self.act.capacity() < n {
            self.act.reserve(n - self.act.len());
        }
        if self.mult.capacity() < n {
            self.mult.reserve(n - self.mult.len());
        }
    }

    #[inline(always)]
    fn col(&self, k: usize) -> &[f64] {
        &self.j[k * self.n..(k + 1) * self.n]
    }

    /// `d ← Jᵀ (σ n)` for constraint `idx`.
    #[inline(always)]
    fn normal_jt(&mut self, data: &Data, idx: usize, sign: f64) {
        let n = self.n;
        if idx >= self.m {
            let b = idx - self.m;
            for k in 0..n {
                self.d[k] = sign * self.j[b + k * n];
            }
        } else {
            let rows = &data.rows;
            let extra = rows.extra.map(|(ix, cf)| (ix[idx] as usize, cf[idx]));
            if let Some(sp) = &rows.sparse {
                let (cols, vals) = sp.row(rows.part(idx));
                // Four columns of J per pass over the row's non-zeros.
                let mut k = 0;
                while k + 4 <= n {
                    let c = |i: usize| &self.j[(k + i) * n..(k + i + 1) * n];
                    let xs = [c(0), c(1), c(2), c(3)];
                    let mut v = sparse_dot4(cols, vals, xs);
                    for (i, vi) in v.iter_mut().enumerate() {
                        if let Some((e, cf)) = extra {
                            *vi += cf * xs[i][e];
                        }
                        self.d[k + i] = sign * *vi;
                    }
                    k += 4;
                }
                for k in k..n {
                    let col = &self.j[k * n..(k + 1) * n];
                    let mut v = sparse_dot(cols, vals, col);
                    if let Some((e, cf)) = extra {
                        v += cf * col[e];
                    }
                    self.d[k] = sign * v;
                }
                return;
            }
            let a = rows.dense(idx);
            let nd = rows.nd;
            if extra.is_none() && nd == n {
                let mut k = 0;
                while k + 4 <= n {
                    let c = |i: usize| &self.j[(k + i) * n..(k + i + 1) * n];
                    let v = dot4([c(0), c(1), c(2), c(3)], a);
                    for (i, vi) in v.iter().enumerate() {
                        self.d[k + i] = sign * vi;
                    }
                    k += 4;
                }
                for k in k..n {
                    self.d[k] = sign * dot(&self.j[k * n..(k + 1) * n], a);
                }
                return;
            }
            for k in 0..n {
                let col = &self.j[k * n..(k + 1) * n];
                let mut v = dot(&col[..nd], a);
                if let Some((e, cf)) = extra {
                    v += cf * col[e];
                }
                self.d[k] = sign * v;
            }
        }
    }

    /// `σ nᵀ z` for constraint `idx`.
    #[inline(always)]
    fn value(&self, data: &Data, idx: usize, sign: f64) -> f64 {
        if idx >= self.m {
            sign * self.z[idx - self.m]
        } else {
            sign * data.rows.value(idx, &self.z)
        }
    }

    /// `s ← J₂ d₂` (primal step direction); zero entries of `d₂` are skipped.
    #[inline(always)]
    fn primal_direction(&mut self) {
        let (n, q) = (self.n, self.act.len());
        self.s.iter_mut().for_each(|v| *v = 0.0);
        let d = &self.d;
        add_columns(&self.j, n, (q..n).map(|k| (k, d[k])), &mut self.s);
    }

    /// `rr ← R⁻¹ d₁` (dual step direction).
    #[inline(always)]
    fn dual_direction(&mut self) {
        let (n, q) = (self.n, self.act.len());
        self.rr[..q].copy_from_slice(&self.d[..q]);
        for k in (0..q).rev() {
            let rk = self.rr[k] / self.r[k * n + k];
            self.rr[k] = rk;
            if k > 0 && rk != 0.0 {
                let (rr, col) = (&mut self.rr[..k], &self.r[k * n..k * n + k]);
                axpy(-rk, col, rr);
            }
        }
    }

    /// Appends constraint `a` to the factorization, given `d = Jᵀ n`, `‖d₂‖` and `s = J₂ d₂`.
    #[inline(always)]
    fn householder_add(&mut self, a: Act, d2norm: f64, multiplier: f64) {
        let (n, q) = (self.n, self.act.len());
        let d0 = self.d[q];
        let alpha = if d0 >= 0.0 { -d2norm } else { d2norm };
        let beta = 1.0 / (d2norm * (d2norm + d0.abs()));
        // v = d₂ − α e₁ (stored in d[q..]).
        self.d[q] = d0 - alpha;
        // w = J₂ v = s − α J[:, q].
        {
            let colq = &self.j[q * n..(q + 1) * n];
            for ((w, s), jq) in self.w.iter_mut().zip(&self.s).zip(colq) {
                *w = s - alpha * jq;
            }
        }
        // c₂ ← (I − β v vᵀ) c₂.
        let f = beta * dot(&self.d[q..], &self.c[q..]);
        if f != 0.0 {
            let (c, v) = (&mut self.c[q..], &self.d[q..]);
            axpy(-f, v, c);
        }
        // J₂ ← J₂ (I − β v vᵀ): columns with v_k = 0 are untouched; four columns per pass
        // over w (the same fused operations as one axpy per column).
        let mut group = [(0usize, 0.0f64); 4];
        let mut g = 0;
        for k in q + 1..n {
            let vk = self.d[k];
            if vk != 0.0 {
                group[g] = (k, -beta * vk);
                g += 1;
                if g == 4 {
                    let alpha = [group[0].1, group[1].1, group[2].1, group[3].1];
                    let cols = [group[0].0, group[1].0, group[2].0, group[3].0];
                    axpy_cols4(alpha, &self.w, &mut self.j, cols);
                    g = 0;
                }
            }
        }
        for &(k, a) in &group[..g] {
            let (w, col) = (&self.w, &mut self.j[k * n..(k + 1) * n]);
            axpy(a, w, col);
        }
        {
            let inv = 1.0 / alpha;
            let (s, col) = (&self.s, &mut self.j[q * n..(q + 1) * n]);
            for (cj, sj) in col.iter_mut().zip(s) {
                *cj = sj * inv;
            }
        }
        self.r[q * n..q * n + q].copy_from_slice(&self.d[..q]);
        self.r[q * n + q] = alpha;
        self.act.push(a);
        self.mult.push(multiplier);
        self.state[a.idx as usize] = 1;
    }

    /// Removes the working-set entry at position `k`, restoring R with Givens rotations
    /// (also applied to J, c and d).
    #[inline(always)]
    fn drop_at(&mut self, k: usize) {
        let n = self.n;
        let q = self.act.len();
        let a = self.act.remove(k);
        self.mult.remove(k);
        self.state[a.idx as usize] = 0;
        // Shift the columns of R after k to the left.
        for jc in k..q - 1 {
            let (dst, src) = two_cols(&mut self.r, n, jc, jc + 1);
            dst[..jc + 2].copy_from_slice(&src[..jc + 2]);
        }
        for jc in k..q - 1 {
            let a0 = self.r[jc * n + jc];
            let b0 = self.r[jc * n + jc + 1];
            if b0 == 0.0 {
                continue;
            }
            let rho = a0.hypot(b0);
            let (c, s) = (a0 / rho, b0 / rho);
            self.r[jc * n + jc] = rho;
            self.r[jc * n + jc + 1] = 0.0;
            for col in jc + 1..q - 1 {
                let (x, y) = (self.r[col * n + jc], self.r[col * n + jc + 1]);
                self.r[col * n + jc] = c * x + s * y;
                self.r[col * n + jc + 1] = c * y - s * x;
            }
            let (x, y) = two_cols(&mut self.j, n, jc, jc + 1);
            rotate(c, s, x, y);
            for v in [&mut self.c, &mut self.d] {
                let (x, y) = (v[jc], v[jc + 1]);
                v[jc] = c * x + s * y;
                v[jc + 1] = c * y - s * x;
            }
        }
    }

    /// The multipliers at the minimum of the objective on the manifold of the working set:
    /// `y₁ = R⁻ᵀ b`, `u = R⁻¹ (y₁ + c₁)`, O(q²). While a warm start drops multipliers
    /// only these are needed; [`Engine::compute_z`] gives the point once they are feasible.
    #[inline(always)]
    fn compute_multipliers(&mut self) {
        let (n, q) = (self.n, self.act.len());
        for i in 0..q {
            let s = dot(&self.r[i * n..i * n + i], &self.y[..i]);
            self.y[i] = (self.act[i].b - s) / self.r[i * n + i];
        }
        for i in 0..q {
            self.d[i] = self.y[i] + self.c[i];
        }
        self.dual_direction();
        self.mult.clear();
        self.mult.extend_from_slice(&self.rr[..q]);
    }

    /// The point at that minimum, `z = J₁ y₁ − J₂ c₂` (O(n²)), from the `y₁` of the last
    /// [`Engine::compute_multipliers`].
    #[inline(always)]
    fn compute_z(&mut self) {
        let (n, q) = (self.n, self.act.len());
        self.z.iter_mut().for_each(|v| *v = 0.0);
        let (y, c) = (&self.y, &self.c);
        let coef = |k: usize| if k < q { y[k] } else { -c[k] };
        add_columns(&self.j, n, (0..n).map(|k| (k, coef(k))), &mut self.z);
    }

    /// Tries to append a constraint to the factorization without moving z (warm start and
    /// initial equalities). Returns false when it is linearly dependent on the working set.
    #[inline(always)]
    fn try_add_factor(&mut self, data: &Data, a: Act, tol: &Tol) -> bool {
        let idx = a.idx as usize;
        if self.state[idx] != 0 {
            return false;
        }
        self.normal_jt(data, idx, a.sign);
        let q = self.act.len();
        let dnorm = norm2(&self.d);
        let d2norm = norm2(&self.d[q..]);
        if d2norm.is_nan() || d2norm <= tol.dependency * dnorm {
            return false;
        }
        self.primal_direction();
        self.householder_add(a, d2norm, 0.0);
        true
    }

    /// Selects the most violated inactive constraint (normalized violation); returns
    /// `(idx, sign, eq, b)` or `None` when every violation is within tolerance.
    #[inline(always)]
    #[allow(clippy::needless_range_loop)] // rows and bounds index several parallel arrays
    fn most_violated(&self, data: &Data, tol: &Tol) -> Option<Act> {
        let rows = &data.rows;
        let (z, state) = (&self.z, &self.state);
        let mut best = tol.primal;
        let mut pick: Option<Act> = None;
        let plain = rows.src.is_none() && rows.extra.is_none() && rows.sparse.is_none();
        let mut pending = [0usize; 4];
        let mut np = 0;
        for i in 0..rows.m {
            if state[i] != 0 {
                continue;
            }
            let (l, u) = (rows.l[i], rows.u[i]);
            if l == f64::NEG_INFINITY && u == f64::INFINITY {
                continue;
            }
            if plain {
                pending[np] = i;
                np += 1;
                if np == 4 {
                    let nd = rows.nd;
                    let vals = dot4(four_rows(rows.at, nd, &pending), &z[..nd]);
                    for (&i, &v) in pending.iter().zip(&vals) {
                        visit_row(rows, i, v, &mut best, &mut pick);
                    }
                    np = 0;
                }
                continue;
            }
            visit_row(rows, i, rows.value(i, z), &mut best, &mut pick);
        }
        if np > 0 {
            // Pad with the last row: every row's value comes from the same kernel.
            for k in np..4 {
                pending[k] = pending[np - 1];
            }
            let nd = rows.nd;
            let vals = dot4(four_rows(rows.at, nd, &pending), &z[..nd]);
            for (&i, &v) in pending[..np].iter().zip(&vals) {
                visit_row(rows, i, v, &mut best, &mut pick);
            }
        }
        for jb in 0..self.n {
            let idx = self.m + jb;
            if state[idx] != 0 {
                continue;
            }
            let (l, u, v) = (data.zl[jb], data.zu[jb], z[jb]);
            if l - v > best {
                best = l - v;
                pick = Some(Act {
                    idx: idx as u32,
                    sign: 1.0,
                    eq: l == u,
                    b: l,
                });
            } else if v - u > best {
                best = v - u;
                pick = Some(Act {
                    idx: idx as u32,
                    sign: -1.0,
                    eq: l == u,
                    b: -u,
                });
            }
        }
        pick
    }

    /// After a run that ended [`Outcome::Infeasible`]: appends to `out` the general rows
    /// (indices `< m`) of the infeasibility certificate, i.e. the constraint that could not
    /// be added and the working-set rows its dual ray involves (`n_p = Σ rₖ nₖ` with no
    /// inequality multiplier able to reach zero). Relaxing none of the other rows can
    /// remove this proof of infeasibility.
    pub fn certificate_rows(&self, out: &mut Vec<u32>) {
        let Some(p) = self.violated else {
            return;
        };
        if (p.idx as usize) < self.m {
            out.push(p.idx);
        }
        let q = self.act.len();
        let rmax = self.rr[..q].iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let tol = 1e-9 * rmax.max(1.0);
        for (a, r) in self.act.iter().zip(&self.rr[..q]) {
            if (a.idx as usize) < self.m && r.abs() > tol {
                out.push(a.idx);
            }
        }
    }

    /// Runs the dual active-set iterations. `initial` lists constraints to put in the
    /// working set first (equalities, then the warm start), skipping dependent ones.
    /// The caller has filled `self.j` with a factor of H⁻¹ (J Jᵀ = H⁻¹). Always inlined, so
    /// that it is compiled with the target features of the caller (`QpSolver::solve`).
    #[inline(always)]
    pub fn run(&mut self, data: &Data, initial: &[Act], tol: &Tol) -> Outcome {
        self.run_impl(data, initial, tol)
    }

    /// [`Engine::run`] without forced inlining: one copy for the rare paths (a fresh
    /// factorization after a failed verification, the proximal-point iterations), whose
    /// kernels still pick the AVX2 + FMA code at run time.
    #[inline(never)]
    pub fn run_cold(&mut self, data: &Data, initial: &[Act], tol: &Tol) -> Outcome {
        self.run_impl(data, initial, tol)
    }

    #[inline(always)]
    fn run_impl(&mut self, data: &Data, initial: &[Act], tol: &Tol) -> Outcome {
        let n = self.n;
        debug_assert_eq!(data.n, n);
        self.act.clear();
        self.mult.clear();
        self.state.iter_mut().for_each(|v| *v = 0);
        self.iterations = 0;
        self.violated = None;
        for k in 0..n {
            self.c[k] = dot(self.col(k), data.g);
        }
        for a in initial {
            self.try_add_factor(data, *a, tol);
        }
        self.iterate(data, tol)
    }

    /// Continues from the current working set and factorization after a change of the
    /// linear term only (`data.g`): J and R stay valid, c = Jᵀ g is recomputed, the
    /// multipliers that turn negative are dropped and the dual iterations go on. Used by the
    /// proximal-point outer iterations, whose subproblems differ only in g.
    #[inline(never)]
    pub fn resume(&mut self, data: &Data, tol: &Tol) -> Outcome {
        let n = self.n;
        self.iterations = 0;
        self.violated = None;
        for k in 0..n {
            self.c[k] = dot(self.col(k), data.g);
        }
        self.iterate(data, tol)
    }

    /// The dual iterations from the factored working set (with c = Jᵀ g up to date).
    #[inline(always)]
    fn iterate(&mut self, data: &Data, tol: &Tol) -> Outcome {
        self.compute_multipliers();
        // Restore dual feasibility of a warm start: drop the most negative inequality
        // multiplier and move to the minimum on the smaller manifold, until none is left
        // (only the multipliers are needed on the way; z is computed at the end).
        loop {
            let mut worst = -tol.dual;
            let mut k_drop = usize::MAX;
            for (k, a) in self.act.iter().enumerate() {
                if !a.eq && self.mult[k] < worst {
                    worst = self.mult[k];
                    k_drop = k;
                }
            }
            if k_drop == usize::MAX {
                break;
            }
            self.drop_at(k_drop);
            self.compute_multipliers();
            self.iterations += 1;
        }
        self.compute_z();
        for (k, a) in self.act.iter().enumerate() {
            if !a.eq && self.mult[k] < 0.0 {
                self.mult[k] = 0.0;
            }
        }

        loop {
            let Some(p) = self.most_violated(data, tol) else {
                return if self.z.iter().all(|v| v.is_finite()) {
                    Outcome::Optimal
                } else {
                    Outcome::NumericalFailure
                };
            };
            let pidx = p.idx as usize;
            let mut up = 0.0;
            self.normal_jt(data, pidx, p.sign);
            loop {
                if self.iterations >= tol.max_iterations {
                    return Outcome::MaxIterations;
                }
                self.iterations += 1;
                let q = self.act.len();
                let dnorm = norm2(&self.d);
                let d2norm = norm2(&self.d[q..]);
                let dependent = d2norm.is_nan() || d2norm <= tol.dependency * dnorm;
                self.dual_direction();
                // Dual step: the first inequality multiplier to reach zero.
                let mut rmax = 0.0f64;
                for k in 0..q {
                    rmax = rmax.max(self.rr[k].abs());
                }
                let rtol = 1e-12 * rmax;
                let mut t1 = f64::INFINITY;
                let mut k_drop = usize::MAX;
                for k in 0..q {
                    let rk = self.rr[k];
                    if !self.act[k].eq && rk > rtol {
                        let ratio = self.mult[k] / rk;
                        if ratio < t1 {
                            t1 = ratio;
                            k_drop = k;
                        }
                    }
                }
                // Primal step: the one that satisfies constraint p.
                let t2 = if dependent {
                    f64::INFINITY
                } else {
                    self.primal_direction();
                    let slack = self.value(data, pidx, p.sign) - p.b;
                    (-slack / (d2norm * d2norm)).max(0.0)
                };
                let t = t1.min(t2);
                if t == f64::INFINITY {
                    self.violated = Some(p);
                    return Outcome::Infeasible;
                }
                if !t.is_finite() {
                    return Outcome::NumericalFailure;
                }
                if !dependent {
                    let (z, s) = (&mut self.z, &self.s);
                    axpy(t, s, z);
                }
                for k in 0..q {
                    self.mult[k] -= t * self.rr[k];
                }
                up += t;
                if t2 <= t1 {
                    self.householder_add(p, d2norm, up);
                    break;
                }
                self.mult[k_drop] = 0.0;
                self.drop_at(k_drop);
            }
        }
    }
}

/// `out += Σ coef · J[:, k]` over the `(k, coef)` terms with `coef ≠ 0`, in their order:
/// four columns per pass over `out` (the same sums, in the same order, as one axpy per
/// column, with a quarter of the loads and stores of `out`).
#[inline(always)]
fn add_columns(j: &[f64], n: usize, terms: impl Iterator<Item = (usize, f64)>, out: &mut [f64]) {
    let col = |k: usize| &j[k * n..(k + 1) * n];
    let mut group = [(0usize, 0.0f64); 4];
    let mut g = 0;
    for (k, a) in terms {
        if a == 0.0 {
            continue;
        }
        group[g] = (k, a);
        g += 1;
        if g == 4 {
            let alpha = [group[0].1, group[1].1, group[2].1, group[3].1];
            let cols = [
                col(group[0].0),
                col(group[1].0),
                col(group[2].0),
                col(group[3].0),
            ];
            axpy4(alpha, cols, out);
            g = 0;
        }
    }
    for &(k, a) in &group[..g] {
        axpy(a, col(k), out);
    }
}
