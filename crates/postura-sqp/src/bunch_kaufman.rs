//! Bunch–Kaufman factorization P A Pᵀ = L B Lᵀ of a symmetric matrix and the
//! eigenvalue-clipping regularization of Sec. III-D.

use nalgebra::DMatrix;

/// Growth bound of the pivoting rule, α = (1 + √17)/8.
const ALPHA: f64 = 0.640_388_203_202_208_4;

/// A Bunch–Kaufman factorization P A Pᵀ = L B Lᵀ (L unit lower triangular, B block
/// diagonal with 1×1 and 2×2 blocks), with a reusable workspace.
#[derive(Clone, Debug, Default)]
pub struct BunchKaufman {
    /// Working copy of A, overwritten by the elimination.
    work: DMatrix<f64>,
    /// L, unit lower triangular.
    pub l: DMatrix<f64>,
    /// perm[i] = index in A of row i of P A Pᵀ.
    pub perm: Vec<usize>,
    /// B as blocks: (start, size) with size 1 or 2.
    pub blocks: Vec<(usize, usize)>,
    /// The block diagonal matrix B (only the diagonal blocks are non-zero).
    pub b: DMatrix<f64>,
}

impl BunchKaufman {
    /// Factors the symmetric matrix `a` (its lower triangle is read).
    ///
    /// Only the lower triangle of the trailing matrix is kept up to date, and every update
    /// runs down contiguous columns (the column-major storage), as LAPACK's `dsytf2` does.
    pub fn factor(&mut self, a: &DMatrix<f64>) {
        let n = a.nrows();
        if self.work.nrows() != n {
            self.work = DMatrix::zeros(n, n);
            self.l = DMatrix::zeros(n, n);
            self.b = DMatrix::zeros(n, n);
        }
        self.work.copy_from(a);
        self.l.as_mut_slice().fill(0.0);
        self.b.as_mut_slice().fill(0.0);
        self.perm.clear();
        self.perm.extend(0..n);
        self.blocks.clear();
        let w = self.work.as_mut_slice();
        let l = self.l.as_mut_slice();
        // Lower-triangle entry (i, j), i ≥ j.
        let at = |i: usize, j: usize| j * n + i;
        let mut k = 0;
        while k < n {
            let absakk = w[at(k, k)].abs();
            let (mut imax, mut colmax) = (k, 0.0);
            for i in k + 1..n {
                let v = w[at(i, k)].abs();
                if v > colmax {
                    colmax = v;
                    imax = i;
                }
            }
            let mut size = 1;
            let mut kp = k;
            if absakk.max(colmax) > 0.0 && absakk < ALPHA * colmax {
                // Largest off-diagonal entry of row/column imax in the trailing matrix.
                let mut rowmax: f64 = 0.0;
                for j in k..imax {
                    rowmax = rowmax.max(w[at(imax, j)].abs());
                }
                for i in imax + 1..n {
                    rowmax = rowmax.max(w[at(i, imax)].abs());
                }
                if absakk * rowmax >= ALPHA * colmax * colmax {
                    kp = k;
                } else if w[at(imax, imax)].abs() >= ALPHA * rowmax {
                    kp = imax;
                } else {
                    kp = imax;
                    size = 2;
                }
            }
            let kk = k + size - 1;
            if kp != kk {
                swap_sym_lower(w, n, k, kk, kp);
                self.perm.swap(kk, kp);
                for j in 0..k {
                    l.swap(at(kk, j), at(kp, j));
                }
            }
            if size == 1 {
                let d = w[at(k, k)];
                l[at(k, k)] = 1.0;
                self.b[(k, k)] = d;
                if d != 0.0 {
                    let inv = 1.0 / d;
                    for i in k + 1..n {
                        l[at(i, k)] = w[at(i, k)] * inv;
                    }
                    let lk = &l[at(0, k)..at(0, k) + n];
                    for j in k + 1..n {
                        let ljd = lk[j] * d;
                        if ljd == 0.0 {
                            continue;
                        }
                        let col = &mut w[at(j, j)..at(0, j) + n];
                        for (c, li) in col.iter_mut().zip(&lk[j..]) {
                            *c -= li * ljd;
                        }
                    }
                }
            } else {
                let (d11, d21, d22) = (w[at(k, k)], w[at(k + 1, k)], w[at(k + 1, k + 1)]);
                let det = d11 * d22 - d21 * d21;
                let (i11, i21, i22) = (d22 / det, -d21 / det, d11 / det);
                l[at(k, k)] = 1.0;
                l[at(k + 1, k + 1)] = 1.0;
                self.b[(k, k)] = d11;
                self.b[(k + 1, k)] = d21;
                self.b[(k, k + 1)] = d21;
                self.b[(k + 1, k + 1)] = d22;
                for i in k + 2..n {
                    let (a1, a2) = (w[at(i, k)], w[at(i, k + 1)]);
                    l[at(i, k)] = a1 * i11 + a2 * i21;
                    l[at(i, k + 1)] = a1 * i21 + a2 * i22;
                }
                let (lk, lk1) = l[at(0, k)..at(0, k) + 2 * n].split_at(n);
                for j in k + 2..n {
                    let (a1, a2) = (w[at(j, k)], w[at(j, k + 1)]);
                    let col = &mut w[at(j, j)..at(0, j) + n];
                    for ((c, l1), l2) in col.iter_mut().zip(&lk[j..]).zip(&lk1[j..]) {
                        *c -= l1 * a1 + l2 * a2;
                    }
                }
            }
            self.blocks.push((k, size));
            k += size;
        }
    }
}

/// Symmetric swap of rows and columns p < q of the trailing matrix (indices ≥ k) of a
/// symmetric matrix stored by its lower triangle (column-major, n × n).
fn swap_sym_lower(w: &mut [f64], n: usize, k: usize, p: usize, q: usize) {
    debug_assert!(k <= p && p < q && q < n);
    let at = |i: usize, j: usize| j * n + i;
    w.swap(at(p, p), at(q, q));
    for j in k..p {
        w.swap(at(p, j), at(q, j));
    }
    for j in p + 1..q {
        w.swap(at(j, p), at(q, j));
    }
    for i in q + 1..n {
        w.swap(at(i, p), at(i, q));
    }
}

/// Eigen-decomposition of the symmetric 2×2 [[a, b], [b, c]]: (λ1, λ2, cos, sin), with
/// [[a, b], [b, c]] = Q diag(λ1, λ2) Qᵀ and Q = [[cos, −sin], [sin, cos]].
fn eig2(a: f64, b: f64, c: f64) -> (f64, f64, f64, f64) {
    if b == 0.0 {
        return (a, c, 1.0, 0.0);
    }
    let theta = 0.5 * (2.0 * b).atan2(a - c);
    let (s, co) = theta.sin_cos();
    let l1 = a * co * co + 2.0 * b * co * s + c * s * s;
    let l2 = a * s * s - 2.0 * b * co * s + c * co * co;
    (l1, l2, co, s)
}

/// Regularized factor of Sec. III-D: from P H Pᵀ = L B Lᵀ and B = Q D Qᵀ, clips the
/// eigenvalues at μ = `mu_min`·max(1, max|d_ii|) and writes F = Pᵀ L Q D'^{1/2} into `f`,
/// so that H' = F Fᵀ is positive definite and equals H where H is already well
/// conditioned. Returns the number of clipped eigenvalues.
pub fn regularized_factor(
    bk: &mut BunchKaufman,
    h: &DMatrix<f64>,
    mu_min: f64,
    f: &mut DMatrix<f64>,
) -> usize {
    let n = h.nrows();
    if f.nrows() != n || f.ncols() != n {
        *f = DMatrix::zeros(n, n);
    }
    // Fast path: BFGS keeps its approximation positive definite, and a Cholesky
    // factorization (a third of the work of Bunch–Kaufman with its pivot search) is then
    // the same factor. Pivots below μ fall back to the clipping regularization.
    let scale = (0..n).fold(1.0f64, |a, i| a.max(h[(i, i)].abs()));
    if cholesky_lower(h, mu_min * scale, f) {
        return 0;
    }
    bk.factor(h);
    // Eigenvalues of the blocks.
    let mut scale: f64 = 1.0;
    for &(k, s) in &bk.blocks {
        if s == 1 {
            scale = scale.max(bk.b[(k, k)].abs());
        } else {
            let (l1, l2, _, _) = eig2(bk.b[(k, k)], bk.b[(k + 1, k)], bk.b[(k + 1, k + 1)]);
            scale = scale.max(l1.abs()).max(l2.abs());
        }
    }
    let mu = mu_min * scale;
    let mut clipped = 0;
    // F row perm[i] = row i of L Q D'^{1/2}.
    for &(k, s) in &bk.blocks {
        if s == 1 {
            let d = bk.b[(k, k)];
            let dp = if d < mu {
                clipped += 1;
                mu
            } else {
                d
            };
            let r = dp.sqrt();
            for i in 0..n {
                f[(bk.perm[i], k)] = bk.l[(i, k)] * r;
            }
        } else {
            let (l1, l2, c, sn) = eig2(bk.b[(k, k)], bk.b[(k + 1, k)], bk.b[(k + 1, k + 1)]);
            let d1 = if l1 < mu {
                clipped += 1;
                mu
            } else {
                l1
            };
            let d2 = if l2 < mu {
                clipped += 1;
                mu
            } else {
                l2
            };
            let (r1, r2) = (d1.sqrt(), d2.sqrt());
            for i in 0..n {
                let (a, b) = (bk.l[(i, k)], bk.l[(i, k + 1)]);
                // [a b] Q = [a c + b s, −a s + b c]
                f[(bk.perm[i], k)] = (a * c + b * sn) * r1;
                f[(bk.perm[i], k + 1)] = (-a * sn + b * c) * r2;
            }
        }
    }
    clipped
}

/// In-place Cholesky H = L Lᵀ into the lower triangle of `l` (upper part zeroed). Returns
/// false if a pivot falls below `min_pivot`.
fn cholesky_lower(h: &DMatrix<f64>, min_pivot: f64, l: &mut DMatrix<f64>) -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            return unsafe { cholesky_lower_avx2(h, min_pivot, l) };
        }
    }
    cholesky_lower_impl(h, min_pivot, l)
}

/// [`cholesky_lower_impl`] compiled for AVX2 (its column updates vectorize 4-wide).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn cholesky_lower_avx2(h: &DMatrix<f64>, min_pivot: f64, l: &mut DMatrix<f64>) -> bool {
    cholesky_lower_impl(h, min_pivot, l)
}

#[inline(always)]
fn cholesky_lower_impl(h: &DMatrix<f64>, min_pivot: f64, l: &mut DMatrix<f64>) -> bool {
    // Left-looking, column by column on contiguous columns: column j of L is
    // h[j.., j] − Σ_{k<j} L[j, k] L[j.., k], then scaled by its pivot.
    let n = h.nrows();
    let ls = l.as_mut_slice();
    for j in 0..n {
        let (done, rest) = ls.split_at_mut(j * n);
        let col = &mut rest[..n];
        col[..j].fill(0.0);
        col[j..].copy_from_slice(&h.as_slice()[j * n + j..(j + 1) * n]);
        for k in 0..j {
            let ck = &done[k * n..(k + 1) * n];
            let ljk = ck[j];
            if ljk != 0.0 {
                for (c, v) in col[j..].iter_mut().zip(&ck[j..]) {
                    *c -= ljk * v;
                }
            }
        }
        let d = col[j];
        if d.is_nan() || d <= min_pivot {
            return false;
        }
        let djj = d.sqrt();
        col[j] = djj;
        for c in col[j + 1..].iter_mut() {
            *c /= djj;
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn random_sym(n: usize, seed: u64) -> DMatrix<f64> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let a = DMatrix::from_fn(n, n, |_, _| rng.gen_range(-1.0..1.0));
        (&a + a.transpose()) * 0.5
    }

    #[test]
    fn factorization_reconstructs_indefinite_matrices() {
        for seed in 0..24 {
            let n = match seed {
                20 => 40,
                21 => 97,
                22 => 126,
                _ => 1 + (seed as usize % 9),
            };
            let a = random_sym(n, seed);
            let mut bk = BunchKaufman::default();
            bk.factor(&a);
            let lbl = &bk.l * &bk.b * bk.l.transpose();
            let pap = DMatrix::from_fn(n, n, |i, j| a[(bk.perm[i], bk.perm[j])]);
            assert!((lbl - pap).amax() < 1e-10, "seed {seed}");
            for i in 0..n {
                assert_eq!(bk.l[(i, i)], 1.0);
                for j in i + 1..n {
                    assert_eq!(bk.l[(i, j)], 0.0);
                }
            }
        }
    }

    #[test]
    fn regularization_keeps_pd_matrices_and_fixes_indefinite_ones() {
        let mut bk = BunchKaufman::default();
        let mut f = DMatrix::zeros(0, 0);
        // A positive definite matrix is reproduced exactly.
        let b = random_sym(6, 3);
        let spd = &b * b.transpose() + DMatrix::identity(6, 6);
        assert_eq!(regularized_factor(&mut bk, &spd, 1e-8, &mut f), 0);
        assert!((&f * f.transpose() - &spd).amax() < 1e-10);
        // An indefinite one becomes positive definite, with the same inertia count clipped.
        let a = random_sym(7, 9);
        let negative = a
            .clone()
            .symmetric_eigenvalues()
            .iter()
            .filter(|v| **v < 0.0)
            .count();
        let clipped = regularized_factor(&mut bk, &a, 1e-6, &mut f);
        assert_eq!(clipped, negative, "Sylvester's law of inertia");
        let h = &f * f.transpose();
        let min_eig = h.symmetric_eigenvalues().min();
        assert!(min_eig > 0.0);
        // The singular zero matrix.
        let z = DMatrix::zeros(3, 3);
        regularized_factor(&mut bk, &z, 1e-6, &mut f);
        assert!((&f * f.transpose() - DMatrix::identity(3, 3) * 1e-6).amax() < 1e-15);
    }
}
