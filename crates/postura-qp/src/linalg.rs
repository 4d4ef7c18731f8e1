//! Small dense kernels on column-major slices (the hot loops of the solver).
//!
//! Everything here works on plain `&[f64]` buffers; matrices are column-major with an
//! explicit leading dimension. On x86-64 CPUs with AVX2 and FMA the four hot kernels
//! ([`dot`], [`dot4`], [`axpy`], [`rotate`]) run explicit 256-bit fused multiply-add code
//! (selected at run time; the compiler's auto-vectorization of these reductions shuffles
//! lanes across rows and wastes most of the work); elsewhere portable loops are used.

/// Whether the AVX2 + FMA kernels can run (cached by the standard library).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn avx2_fma() -> bool {
    use std::sync::atomic::{AtomicU8, Ordering};
    // 0: not yet detected, 1: absent, 2: present (one relaxed load on the hot path).
    static STATE: AtomicU8 = AtomicU8::new(0);
    match STATE.load(Ordering::Relaxed) {
        2 => true,
        1 => false,
        _ => {
            let yes = std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("fma");
            STATE.store(if yes { 2 } else { 1 }, Ordering::Relaxed);
            yes
        }
    }
}

/// `a · b + c`, fused where the hardware fuses for free (x86-64 without compile-time FMA
/// would emulate `mul_add` in software, so the portable path does not fuse there).
#[inline(always)]
fn madd(a: f64, b: f64, c: f64) -> f64 {
    if cfg!(all(target_arch = "x86_64", not(target_feature = "fma"))) {
        a * b + c
    } else {
        a.mul_add(b, c)
    }
}

/// Dot product `aᵀ b` over the common length.
#[inline(always)]
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    #[cfg(target_arch = "x86_64")]
    {
        if avx2_fma() {
            // SAFETY: the CPU supports AVX2 and FMA; the slices have the same length.
            return unsafe { x86::dot(a, b) };
        }
    }
    portable::dot(a, b)
}

/// Four dot products sharing their second operand, `[r₀·x, r₁·x, r₂·x, r₃·x]` (each load of
/// `x` serves four rows). Each `rᵢ` must be at least as long as `x`.
#[inline(always)]
pub(crate) fn dot4(r: [&[f64]; 4], x: &[f64]) -> [f64; 4] {
    let n = x.len();
    let r = [&r[0][..n], &r[1][..n], &r[2][..n], &r[3][..n]];
    #[cfg(target_arch = "x86_64")]
    {
        if avx2_fma() {
            // SAFETY: the CPU supports AVX2 and FMA; every slice has length n.
            return unsafe { x86::dot4(r, x) };
        }
    }
    portable::dot4(r, x)
}

/// `y += alpha * x` over the common length.
#[inline(always)]
pub(crate) fn axpy(alpha: f64, x: &[f64], y: &mut [f64]) {
    let n = x.len().min(y.len());
    let (x, y) = (&x[..n], &mut y[..n]);
    #[cfg(target_arch = "x86_64")]
    {
        if avx2_fma() {
            // SAFETY: the CPU supports AVX2 and FMA; the slices have the same length.
            return unsafe { x86::axpy(alpha, x, y) };
        }
    }
    portable::axpy(alpha, x, y)
}

/// `y += a₀ x₀ + a₁ x₁ + a₂ x₂ + a₃ x₃`, accumulated in that order with one fused
/// multiply-add each: bitwise the same as four [`axpy`] calls, with one load and one store
/// of `y` instead of four. Each `xᵢ` must be at least as long as `y`.
#[inline(always)]
pub(crate) fn axpy4(alpha: [f64; 4], x: [&[f64]; 4], y: &mut [f64]) {
    let n = y.len();
    let x = [&x[0][..n], &x[1][..n], &x[2][..n], &x[3][..n]];
    #[cfg(target_arch = "x86_64")]
    {
        if avx2_fma() {
            // SAFETY: the CPU supports AVX2 and FMA; every slice has length n.
            return unsafe { x86::axpy4(alpha, x, y) };
        }
    }
    portable::axpy4(alpha, x, y)
}

/// `cⱼ += aⱼ x` for four distinct columns `cols` of the column-major buffer `buf` (leading
/// dimension `n`, columns of length `n = x.len()`): one fused multiply-add per entry, as
/// four [`axpy`] calls (bitwise the same), with one load of `x` per four columns.
/// Panics if the columns repeat or do not fit in `buf` (callers pass their own indices).
#[inline(always)]
pub(crate) fn axpy_cols4(alpha: [f64; 4], x: &[f64], buf: &mut [f64], cols: [usize; 4]) {
    let n = x.len();
    for (a, &c) in cols.iter().enumerate() {
        assert!((c + 1) * n <= buf.len() && cols[a + 1..].iter().all(|&d| d != c));
    }
    #[cfg(target_arch = "x86_64")]
    {
        if avx2_fma() {
            // SAFETY: AVX2 and FMA are there; the four columns are distinct and in `buf`
            // (checked above), and `x` cannot alias `buf` (a shared and a mutable borrow).
            return unsafe { x86::axpy_cols4(alpha, x, buf.as_mut_ptr(), cols) };
        }
    }
    for (a, c) in alpha.iter().zip(cols) {
        portable::axpy(*a, x, &mut buf[c * n..(c + 1) * n]);
    }
}

/// Applies a plane rotation to two slices (over their common length):
/// `x ← c x + s y`, `y ← −s x + c y`.
#[inline(always)]
pub(crate) fn rotate(c: f64, s: f64, x: &mut [f64], y: &mut [f64]) {
    let n = x.len().min(y.len());
    let (x, y) = (&mut x[..n], &mut y[..n]);
    #[cfg(target_arch = "x86_64")]
    {
        if avx2_fma() {
            // SAFETY: the CPU supports AVX2 and FMA; the slices have the same length.
            return unsafe { x86::rotate(c, s, x, y) };
        }
    }
    portable::rotate(c, s, x, y)
}

/// Portable kernels (the same arithmetic as [`x86`], in a different summation order).
mod portable {
    use super::madd;

    #[inline(always)]
    pub fn dot(a: &[f64], b: &[f64]) -> f64 {
        let ca = a.chunks_exact(4);
        let cb = b.chunks_exact(4);
        let (ra, rb) = (ca.remainder(), cb.remainder());
        let mut s = [0.0f64; 4];
        for (x, y) in ca.zip(cb) {
            for k in 0..4 {
                s[k] = madd(x[k], y[k], s[k]);
            }
        }
        let mut t = (s[0] + s[1]) + (s[2] + s[3]);
        for (x, y) in ra.iter().zip(rb) {
            t = madd(*x, *y, t);
        }
        t
    }

    #[inline(always)]
    pub fn dot4(r: [&[f64]; 4], x: &[f64]) -> [f64; 4] {
        [dot(r[0], x), dot(r[1], x), dot(r[2], x), dot(r[3], x)]
    }

    #[inline(always)]
    pub fn axpy(alpha: f64, x: &[f64], y: &mut [f64]) {
        for (yi, xi) in y.iter_mut().zip(x) {
            *yi = madd(alpha, *xi, *yi);
        }
    }

    #[inline(always)]
    pub fn axpy4(alpha: [f64; 4], x: [&[f64]; 4], y: &mut [f64]) {
        for (i, yi) in y.iter_mut().enumerate() {
            let mut v = *yi;
            for k in 0..4 {
                v = madd(alpha[k], x[k][i], v);
            }
            *yi = v;
        }
    }

    #[inline(always)]
    pub fn rotate(c: f64, s: f64, x: &mut [f64], y: &mut [f64]) {
        for (xi, yi) in x.iter_mut().zip(y.iter_mut()) {
            let (a, b) = (*xi, *yi);
            *xi = madd(s, b, c * a);
            *yi = madd(-s, a, c * b);
        }
    }
}

/// AVX2 + FMA kernels. Callers guarantee the CPU features and equal slice lengths.
#[cfg(target_arch = "x86_64")]
mod x86 {
    use std::arch::x86_64::*;

    /// Sum of the four lanes.
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn hsum(v: __m256d) -> f64 {
        let s = _mm_add_pd(_mm256_castpd256_pd128(v), _mm256_extractf128_pd(v, 1));
        _mm_cvtsd_f64(_mm_add_sd(s, _mm_unpackhi_pd(s, s)))
    }

    #[inline]
    #[target_feature(enable = "avx2,fma")]
    pub unsafe fn dot(a: &[f64], b: &[f64]) -> f64 {
        let n = a.len();
        let (pa, pb) = (a.as_ptr(), b.as_ptr());
        let (mut s0, mut s1, mut s2, mut s3) = (
            _mm256_setzero_pd(),
            _mm256_setzero_pd(),
            _mm256_setzero_pd(),
            _mm256_setzero_pd(),
        );
        let mut k = 0;
        while k + 16 <= n {
            s0 = _mm256_fmadd_pd(_mm256_loadu_pd(pa.add(k)), _mm256_loadu_pd(pb.add(k)), s0);
            s1 = _mm256_fmadd_pd(
                _mm256_loadu_pd(pa.add(k + 4)),
                _mm256_loadu_pd(pb.add(k + 4)),
                s1,
            );
            s2 = _mm256_fmadd_pd(
                _mm256_loadu_pd(pa.add(k + 8)),
                _mm256_loadu_pd(pb.add(k + 8)),
                s2,
            );
            s3 = _mm256_fmadd_pd(
                _mm256_loadu_pd(pa.add(k + 12)),
                _mm256_loadu_pd(pb.add(k + 12)),
                s3,
            );
            k += 16;
        }
        while k + 4 <= n {
            s0 = _mm256_fmadd_pd(_mm256_loadu_pd(pa.add(k)), _mm256_loadu_pd(pb.add(k)), s0);
            k += 4;
        }
        let mut t = hsum(_mm256_add_pd(_mm256_add_pd(s0, s1), _mm256_add_pd(s2, s3)));
        while k < n {
            t = (*pa.add(k)).mul_add(*pb.add(k), t);
            k += 1;
        }
        t
    }

    #[inline]
    #[target_feature(enable = "avx2,fma")]
    pub unsafe fn dot4(r: [&[f64]; 4], x: &[f64]) -> [f64; 4] {
        let n = x.len();
        let px = x.as_ptr();
        let p = [r[0].as_ptr(), r[1].as_ptr(), r[2].as_ptr(), r[3].as_ptr()];
        let mut a = [_mm256_setzero_pd(); 4];
        let mut b = [_mm256_setzero_pd(); 4];
        let mut k = 0;
        while k + 8 <= n {
            let (x0, x1) = (_mm256_loadu_pd(px.add(k)), _mm256_loadu_pd(px.add(k + 4)));
            for i in 0..4 {
                a[i] = _mm256_fmadd_pd(_mm256_loadu_pd(p[i].add(k)), x0, a[i]);
                b[i] = _mm256_fmadd_pd(_mm256_loadu_pd(p[i].add(k + 4)), x1, b[i]);
            }
            k += 8;
        }
        if k + 4 <= n {
            let x0 = _mm256_loadu_pd(px.add(k));
            for i in 0..4 {
                a[i] = _mm256_fmadd_pd(_mm256_loadu_pd(p[i].add(k)), x0, a[i]);
            }
            k += 4;
        }
        let mut out = [0.0f64; 4];
        for i in 0..4 {
            let mut t = hsum(_mm256_add_pd(a[i], b[i]));
            for j in k..n {
                t = (*p[i].add(j)).mul_add(*px.add(j), t);
            }
            out[i] = t;
        }
        out
    }

    #[inline]
    #[target_feature(enable = "avx2,fma")]
    pub unsafe fn axpy(alpha: f64, x: &[f64], y: &mut [f64]) {
        let n = x.len();
        let (px, py) = (x.as_ptr(), y.as_mut_ptr());
        let va = _mm256_set1_pd(alpha);
        let mut k = 0;
        while k + 8 <= n {
            let y0 = _mm256_fmadd_pd(va, _mm256_loadu_pd(px.add(k)), _mm256_loadu_pd(py.add(k)));
            let y1 = _mm256_fmadd_pd(
                va,
                _mm256_loadu_pd(px.add(k + 4)),
                _mm256_loadu_pd(py.add(k + 4)),
            );
            _mm256_storeu_pd(py.add(k), y0);
            _mm256_storeu_pd(py.add(k + 4), y1);
            k += 8;
        }
        if k + 4 <= n {
            let y0 = _mm256_fmadd_pd(va, _mm256_loadu_pd(px.add(k)), _mm256_loadu_pd(py.add(k)));
            _mm256_storeu_pd(py.add(k), y0);
            k += 4;
        }
        while k < n {
            *py.add(k) = alpha.mul_add(*px.add(k), *py.add(k));
            k += 1;
        }
    }

    #[inline]
    #[target_feature(enable = "avx2,fma")]
    pub unsafe fn axpy4(alpha: [f64; 4], x: [&[f64]; 4], y: &mut [f64]) {
        let n = y.len();
        let py = y.as_mut_ptr();
        let p = [x[0].as_ptr(), x[1].as_ptr(), x[2].as_ptr(), x[3].as_ptr()];
        let va = [
            _mm256_set1_pd(alpha[0]),
            _mm256_set1_pd(alpha[1]),
            _mm256_set1_pd(alpha[2]),
            _mm256_set1_pd(alpha[3]),
        ];
        let mut k = 0;
        while k + 4 <= n {
            let mut v = _mm256_loadu_pd(py.add(k));
            for j in 0..4 {
                v = _mm256_fmadd_pd(va[j], _mm256_loadu_pd(p[j].add(k)), v);
            }
            _mm256_storeu_pd(py.add(k), v);
            k += 4;
        }
        while k < n {
            let mut v = *py.add(k);
            for j in 0..4 {
                v = alpha[j].mul_add(*p[j].add(k), v);
            }
            *py.add(k) = v;
            k += 1;
        }
    }

    /// See [`super::axpy_cols4`]; `buf` must hold the four distinct columns of length
    /// `x.len()`.
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    pub unsafe fn axpy_cols4(alpha: [f64; 4], x: &[f64], buf: *mut f64, cols: [usize; 4]) {
        let n = x.len();
        let px = x.as_ptr();
        let p = [
            buf.add(cols[0] * n),
            buf.add(cols[1] * n),
            buf.add(cols[2] * n),
            buf.add(cols[3] * n),
        ];
        let va = [
            _mm256_set1_pd(alpha[0]),
            _mm256_set1_pd(alpha[1]),
            _mm256_set1_pd(alpha[2]),
            _mm256_set1_pd(alpha[3]),
        ];
        let mut k = 0;
        while k + 4 <= n {
            let xv = _mm256_loadu_pd(px.add(k));
            for j in 0..4 {
                let y = _mm256_fmadd_pd(va[j], xv, _mm256_loadu_pd(p[j].add(k)));
                _mm256_storeu_pd(p[j].add(k), y);
            }
            k += 4;
        }
        while k < n {
            let xk = *px.add(k);
            for j in 0..4 {
                *p[j].add(k) = alpha[j].mul_add(xk, *p[j].add(k));
            }
            k += 1;
        }
    }

    #[inline]
    #[target_feature(enable = "avx2,fma")]
    pub unsafe fn rotate(c: f64, s: f64, x: &mut [f64], y: &mut [f64]) {
        let n = x.len();
        let (px, py) = (x.as_mut_ptr(), y.as_mut_ptr());
        let (vc, vs) = (_mm256_set1_pd(c), _mm256_set1_pd(s));
        let mut k = 0;
        while k + 4 <= n {
            let (a, b) = (_mm256_loadu_pd(px.add(k)), _mm256_loadu_pd(py.add(k)));
            _mm256_storeu_pd(px.add(k), _mm256_fmadd_pd(vs, b, _mm256_mul_pd(vc, a)));
            _mm256_storeu_pd(py.add(k), _mm256_fnmadd_pd(vs, a, _mm256_mul_pd(vc, b)));
            k += 4;
        }
        while k < n {
            let (a, b) = (*px.add(k), *py.add(k));
            *px.add(k) = s.mul_add(b, c * a);
            *py.add(k) = (-s).mul_add(a, c * b);
            k += 1;
        }
    }
}

/// Euclidean norm, without overflow for the magnitudes met here.
#[inline(always)]
pub(crate) fn norm2(x: &[f64]) -> f64 {
    dot(x, x).sqrt()
}

/// Two disjoint columns `a < b` of a column-major buffer with leading dimension `ld`.
#[inline(always)]
pub(crate) fn two_cols(buf: &mut [f64], ld: usize, a: usize, b: usize) -> (&mut [f64], &mut [f64]) {
    debug_assert!(a < b);
    let (lo, hi) = buf.split_at_mut(b * ld);
    (&mut lo[a * ld..a * ld + ld], &mut hi[..ld])
}

/// Cholesky factorization `H = Uᵀ U` with `U` upper triangular, written into `u`
/// (column-major, `n × n`, strictly lower part zeroed). `h` is read in its upper triangle.
/// Returns `Err((index, pivot))` at the first pivot that is not safely positive.
#[inline(always)]
pub(crate) fn cholesky_upper(h: &[f64], n: usize, u: &mut [f64]) -> Result<(), (usize, f64)> {
    let mut max_diag = 0.0f64;
    for i in 0..n {
        max_diag = max_diag.max(h[i + i * n].abs());
    }
    let floor = max_diag * (n as f64) * f64::EPSILON;
    for j in 0..n {
        // Column j of U: U[i, j] = (H[i, j] − Σ_{k<i} U[k, i] U[k, j]) / U[i, i].
        for i in 0..j {
            let (ci, cj) = (i * n, j * n);
            let s = dot(&u[ci..ci + i], &u[cj..cj + i]);
            u[cj + i] = (h[cj + i] - s) / u[ci + i];
        }
        let cj = j * n;
        let s = dot(&u[cj..cj + j], &u[cj..cj + j]);
        let p = h[cj + j] - s;
        if !p.is_finite() || p <= floor {
            return Err((j, p));
        }
        u[cj + j] = p.sqrt();
        for i in j + 1..n {
            u[cj + i] = 0.0;
        }
    }
    Ok(())
}

/// Householder QR of the `n × n` column-major matrix in `a` (overwritten), keeping only the
/// triangular factor: on return `a` holds `R` (upper triangular, strictly lower part zeroed)
/// with `a_in = Q R`, so `a_inᵀ a_in = Rᵀ R`. Returns `Err((index, diag))` when a diagonal
/// entry of `R` is negligible (the matrix is numerically singular).
#[inline(always)]
pub(crate) fn qr_upper(a: &mut [f64], n: usize) -> Result<(), (usize, f64)> {
    let mut scale = 0.0f64;
    for j in 0..n {
        scale = scale.max(norm2(&a[j * n..j * n + n]));
    }
    let floor = scale * (n as f64) * f64::EPSILON * 16.0;
    for k in 0..n {
        let ck = k * n;
        let x = &a[ck + k..ck + n];
        let nrm = norm2(x);
        let x0 = x[0];
        if nrm <= floor || !nrm.is_finite() {
            return Err((k, nrm));
        }
        let alpha = if x0 >= 0.0 { -nrm } else { nrm };
        // v = x − α e1 stored in place of x; β = 1 / (vᵀv / 2) = 1 / (nrm (nrm + |x0|)).
        a[ck + k] = x0 - alpha;
        let beta = 1.0 / (nrm * (nrm + x0.abs()));
        for j in k + 1..n {
            let cj = j * n;
            let (vk, colj) = {
                let (lo, hi) = a.split_at_mut(cj);
                (&lo[ck + k..ck + n], &mut hi[k..n])
            };
            let f = beta * dot(vk, colj);
            axpy(-f, vk, colj);
        }
        a[ck + k] = alpha;
        for i in k + 1..n {
            a[ck + i] = 0.0;
        }
    }
    Ok(())
}

/// Inverse of the upper triangular `n × n` matrix `u` (column-major) into `x`
/// (also upper triangular; strictly lower part zeroed).
#[inline(always)]
pub(crate) fn invert_upper(u: &[f64], n: usize, x: &mut [f64]) {
    for j in 0..n {
        let cj = j * n;
        for v in &mut x[cj..cj + n] {
            *v = 0.0;
        }
        x[cj + j] = 1.0;
        // Back substitution U x = e_j, column oriented.
        for k in (0..=j).rev() {
            let xk = x[cj + k] / u[k * n + k];
            x[cj + k] = xk;
            if k > 0 {
                let (uc, xc) = (&u[k * n..k * n + k], &mut x[cj..cj + k]);
                axpy(-xk, uc, xc);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn matmul(a: &[f64], b: &[f64], n: usize) -> Vec<f64> {
        let mut c = vec![0.0; n * n];
        for j in 0..n {
            for k in 0..n {
                for i in 0..n {
                    c[i + j * n] += a[i + k * n] * b[k + j * n];
                }
            }
        }
        c
    }
    fn transpose(a: &[f64], n: usize) -> Vec<f64> {
        let mut t = vec![0.0; n * n];
        for j in 0..n {
            for i in 0..n {
                t[j + i * n] = a[i + j * n];
            }
        }
        t
    }

    #[test]
    fn dot_matches_naive() {
        let a: Vec<f64> = (0..37).map(|i| (i as f64 * 0.37).sin()).collect();
        let b: Vec<f64> = (0..37).map(|i| (i as f64 * 0.11).cos()).collect();
        let naive: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
        assert!((dot(&a, &b) - naive).abs() < 1e-13);
        let c: Vec<f64> = a.iter().map(|v| v * 2.0 - 0.3).collect();
        let four = dot4([&a, &b, &c, &a], &b);
        for (k, r) in [&a, &b, &c, &a].iter().enumerate() {
            assert!((four[k] - dot(r, &b)).abs() < 1e-12);
        }
    }

    #[test]
    fn simd_and_portable_kernels_agree() {
        // Lengths around the unrolling steps (4, 8, 16) and their remainders.
        for n in [0usize, 1, 3, 4, 5, 7, 8, 9, 15, 16, 17, 31, 37] {
            let v = |k: usize| -> Vec<f64> {
                (0..n)
                    .map(|i| ((i * 7 + k * 13) as f64 * 0.37).sin())
                    .collect()
            };
            let (a, b, c, e) = (v(1), v(2), v(3), v(4));
            let scale = 1.0 + n as f64;
            assert!((dot(&a, &b) - portable::dot(&a, &b)).abs() < 1e-14 * scale);
            let four = dot4([&a, &b, &c, &e], &b);
            let pfour = portable::dot4([&a, &b, &c, &e], &b);
            for k in 0..4 {
                assert!((four[k] - pfour[k]).abs() < 1e-14 * scale);
            }
            let (mut y1, mut y2) = (c.clone(), c.clone());
            axpy(0.7, &a, &mut y1);
            portable::axpy(0.7, &a, &mut y2);
            // axpy4 is bitwise four axpy calls in order; the portable kernel agrees to rounding.
            let (mut q1, mut q2, mut q3) = (c.clone(), c.clone(), c.clone());
            axpy4([0.7, -1.3, 0.0, 2.5], [&a, &b, &e, &a], &mut q1);
            portable::axpy4([0.7, -1.3, 0.0, 2.5], [&a, &b, &e, &a], &mut q2);
            for (al, x) in [(0.7, &a), (-1.3, &b), (0.0, &e), (2.5, &a)] {
                axpy(al, x, &mut q3);
            }
            for i in 0..n {
                assert_eq!(q1[i].to_bits(), q3[i].to_bits(), "n {n} i {i}");
                assert!((q1[i] - q2[i]).abs() < 1e-14 * scale);
            }
            let (mut x1, mut x2, mut z1, mut z2) = (a.clone(), a.clone(), b.clone(), b.clone());
            rotate(0.6, 0.8, &mut x1, &mut z1);
            portable::rotate(0.6, 0.8, &mut x2, &mut z2);
            for i in 0..n {
                assert!((y1[i] - y2[i]).abs() < 1e-15);
                assert!((x1[i] - x2[i]).abs() < 1e-15 && (z1[i] - z2[i]).abs() < 1e-15);
                assert!((y1[i] - (c[i] + 0.7 * a[i])).abs() < 1e-14);
                assert!((x1[i] - (0.6 * a[i] + 0.8 * b[i])).abs() < 1e-14);
                assert!((z1[i] - (0.6 * b[i] - 0.8 * a[i])).abs() < 1e-14);
            }
        }
    }

    #[test]
    fn cholesky_qr_and_inverse_agree() {
        let n = 7;
        let f: Vec<f64> = (0..n * n)
            .map(|i| ((i * i * 7 + 3) as f64 * 0.613).sin())
            .collect();
        let mut h = matmul(&transpose(&f, n), &f, n);
        for i in 0..n {
            h[i + i * n] += 0.5;
        }
        let mut u = vec![0.0; n * n];
        cholesky_upper(&h, n, &mut u).unwrap();
        let utu = matmul(&transpose(&u, n), &u, n);
        for (x, y) in utu.iter().zip(&h) {
            assert!((x - y).abs() < 1e-12);
        }
        let mut ui = vec![0.0; n * n];
        invert_upper(&u, n, &mut ui);
        let id = matmul(&u, &ui, n);
        for j in 0..n {
            for i in 0..n {
                let e = if i == j { 1.0 } else { 0.0 };
                assert!((id[i + j * n] - e).abs() < 1e-12);
            }
        }
        let mut r = f.clone();
        qr_upper(&mut r, n).unwrap();
        let rtr = matmul(&transpose(&r, n), &r, n);
        let ftf = matmul(&transpose(&f, n), &f, n);
        for (x, y) in rtr.iter().zip(&ftf) {
            assert!((x - y).abs() < 1e-12);
        }
    }

    #[test]
    fn four_column_axpy_equals_four_axpys_bitwise() {
        // Lengths around the 4- and 8-wide blocks; columns out of order.
        for n in [1usize, 3, 4, 7, 8, 13, 105] {
            let x: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).sin() * 1e3).collect();
            let buf0: Vec<f64> = (0..6 * n).map(|i| (i as f64 * 0.11).cos()).collect();
            let alpha = [0.3, -1.7e-3, 2.5, -0.9];
            let cols = [4, 1, 5, 2];
            let mut fused = buf0.clone();
            axpy_cols4(alpha, &x, &mut fused, cols);
            let mut single = buf0.clone();
            for (a, c) in alpha.iter().zip(cols) {
                axpy(*a, &x, &mut single[c * n..(c + 1) * n]);
            }
            assert!(fused
                .iter()
                .zip(&single)
                .all(|(a, b)| a.to_bits() == b.to_bits()));
            assert!(fused[..n] == buf0[..n] && fused[3 * n..4 * n] == buf0[3 * n..4 * n]);
        }
    }

    #[test]
    fn cholesky_rejects_indefinite() {
        let h = [1.0, 2.0, 2.0, 1.0];
        let mut u = [0.0; 4];
        assert_eq!(cholesky_upper(&h, 2, &mut u).unwrap_err().0, 1);
    }
}
