//! Cartesian products M_1 × M_2 × ... of manifolds, nested and heterogeneous
//! (paper eq. 24): every operation acts block-wise on contiguous slices.

use crate::{Manifold, ManifoldError, ManifoldRef};
use nalgebra::{DMatrixView, DMatrixViewMut};
use rand::RngCore;
use std::ops::Range;
use std::sync::Arc;

/// A Cartesian product of manifolds. A point is the concatenation of the parts'
/// representations, a tangent vector the concatenation of their tangent vectors;
/// sub-points are borrowed slices (no copies), see [`CartesianProduct::sub_point`].
#[derive(Debug, Clone)]
pub struct CartesianProduct {
    parts: Vec<ManifoldRef>,
    repr_offsets: Vec<usize>,
    tangent_offsets: Vec<usize>,
    constraint_offsets: Vec<usize>,
    dim: usize,
}

impl CartesianProduct {
    /// The product of `parts`, in that order (an empty product is the 0-dimensional point).
    pub fn new(parts: Vec<ManifoldRef>) -> Self {
        let mut repr_offsets = vec![0];
        let mut tangent_offsets = vec![0];
        let mut constraint_offsets = vec![0];
        let mut dim = 0;
        for p in &parts {
            repr_offsets.push(repr_offsets.last().copied().unwrap_or(0) + p.repr_size());
            tangent_offsets.push(tangent_offsets.last().copied().unwrap_or(0) + p.tangent_size());
            constraint_offsets.push(
                constraint_offsets.last().copied().unwrap_or(0) + p.tangent_constraint_count(),
            );
            dim += p.dim();
        }
        Self {
            parts,
            repr_offsets,
            tangent_offsets,
            constraint_offsets,
            dim,
        }
    }

    /// H ← T H Tᵀ for the transport T along z (block-diagonal, one block per factor), as
    /// [`crate::transport_matrix`] but block by block: each factor whose transport is not
    /// the identity has its small t × t block of T formed once (t transports of unit
    /// vectors), then applied to its rows and columns of H. Costs O(t² n) per such factor
    /// instead of O(n²) transports of whole vectors. `scratch` is resized as needed.
    pub fn transport_matrix_blockwise(
        &self,
        x: &[f64],
        z: &[f64],
        h: &mut nalgebra::DMatrix<f64>,
        scratch: &mut Vec<f64>,
    ) {
        let n = h.nrows();
        debug_assert_eq!(n, self.tangent_size());
        debug_assert_eq!(h.ncols(), n);
        for (i, p) in self.parts.iter().enumerate() {
            if p.transport_is_identity() {
                continue;
            }
            let r = self.tangent_range(i);
            let t = r.len();
            scratch.clear();
            scratch.resize(t * t + t * n, 0.0);
            let (tm, v) = scratch.split_at_mut(t * t);
            self.transport_block(i, x, z, tm);
            transport_block_rows(tm, r.clone(), h, v);
            // Columns r of H: H[:, r] ← H[:, r] Tᵀ, i.e. new column a = Σ_b T[a, b] old column
            // b. The t columns are contiguous (column-major): copy them, then combine them
            // whole, which vectorizes (an entry-by-entry walk over the rows did not).
            let cols = &mut h.as_mut_slice()[r.start * n..r.end * n];
            v.copy_from_slice(cols);
            for a in 0..t {
                let out = &mut cols[a * n..(a + 1) * n];
                out.fill(0.0);
                for b in 0..t {
                    let w = tm[b * t + a];
                    for (o, x) in out.iter_mut().zip(&v[b * n..(b + 1) * n]) {
                        *o += w * x;
                    }
                }
            }
        }
    }

    /// A ← T A for the transport T along z (block-diagonal, one block per factor): the
    /// rows of each factor whose transport is not the identity are combined by its t × t
    /// block, formed once. With isometric transports (T⁻¹ = Tᵀ), a factor J of H⁻¹
    /// (J Jᵀ = H⁻¹) becomes T J, a factor of (T H Tᵀ)⁻¹. `scratch` is resized as needed.
    pub fn transport_rows_blockwise(
        &self,
        x: &[f64],
        z: &[f64],
        a: &mut nalgebra::DMatrix<f64>,
        scratch: &mut Vec<f64>,
    ) {
        debug_assert_eq!(a.nrows(), self.tangent_size());
        // Every block first (t × t each, packed), then one pass over the columns of A.
        scratch.clear();
        let mut tmax = 0;
        for (i, p) in self.parts.iter().enumerate() {
            if !p.transport_is_identity() {
                let t = p.tangent_size();
                let at = scratch.len();
                scratch.resize(at + t * t, 0.0);
                self.transport_block(i, x, z, &mut scratch[at..]);
                tmax = tmax.max(t);
            }
        }
        let packed = scratch.len();
        scratch.resize(packed + tmax, 0.0);
        let (blocks, v) = scratch.split_at_mut(packed);
        let n = a.nrows();
        for col in a.as_mut_slice().chunks_exact_mut(n) {
            let mut at = 0;
            for (i, p) in self.parts.iter().enumerate() {
                if p.transport_is_identity() {
                    continue;
                }
                let r = self.tangent_range(i);
                let t = r.len();
                let tm = &blocks[at..at + t * t];
                at += t * t;
                apply_block(tm, &mut col[r], v);
            }
        }
    }

    /// The t × t block of factor `i`'s transport along z into `tm` (column-major, zeroed
    /// on entry): column k is the transport of e_k.
    fn transport_block(&self, i: usize, x: &[f64], z: &[f64], tm: &mut [f64]) {
        let p = &self.parts[i];
        let t = p.tangent_size();
        for k in 0..t {
            let col = &mut tm[k * t..(k + 1) * t];
            col[k] = 1.0;
            p.transport(self.sub_point(x, i), self.sub_tangent(z, i), col);
        }
    }

    /// The Cartesian power M^k.
    pub fn power(m: ManifoldRef, k: usize) -> Self {
        Self::new((0..k).map(|_| Arc::clone(&m)).collect())
    }

    /// Number of factors.
    pub fn len(&self) -> usize {
        self.parts.len()
    }
    /// True for the empty product.
    pub fn is_empty(&self) -> bool {
        self.parts.is_empty()
    }
    /// The i-th factor.
    pub fn part(&self, i: usize) -> &ManifoldRef {
        &self.parts[i]
    }
    /// All factors.
    pub fn parts(&self) -> &[ManifoldRef] {
        &self.parts
    }
    /// Range of the i-th factor's coordinates in a representation.
    pub fn repr_range(&self, i: usize) -> Range<usize> {
        self.repr_offsets[i]..self.repr_offsets[i + 1]
    }
    /// Range of the i-th factor's coordinates in a tangent vector.
    pub fn tangent_range(&self, i: usize) -> Range<usize> {
        self.tangent_offsets[i]..self.tangent_offsets[i + 1]
    }
    /// Range of the i-th factor's rows among the tangent constraints.
    pub fn tangent_constraint_range(&self, i: usize) -> Range<usize> {
        self.constraint_offsets[i]..self.constraint_offsets[i + 1]
    }
    /// The i-th sub-point of `x`, borrowed.
    pub fn sub_point<'a>(&self, x: &'a [f64], i: usize) -> &'a [f64] {
        &x[self.repr_range(i)]
    }
    /// The i-th sub-point of `x`, mutably borrowed.
    pub fn sub_point_mut<'a>(&self, x: &'a mut [f64], i: usize) -> &'a mut [f64] {
        &mut x[self.repr_range(i)]
    }
    /// The i-th block of a tangent vector, borrowed.
    pub fn sub_tangent<'a>(&self, z: &'a [f64], i: usize) -> &'a [f64] {
        &z[self.tangent_range(i)]
    }
    /// The i-th block of a tangent vector, mutably borrowed.
    pub fn sub_tangent_mut<'a>(&self, z: &'a mut [f64], i: usize) -> &'a mut [f64] {
        &mut z[self.tangent_range(i)]
    }
}

impl Manifold for CartesianProduct {
    fn name(&self) -> String {
        if self.parts.is_empty() {
            return "{pt}".into();
        }
        let names: Vec<String> = self
            .parts
            .iter()
            .map(|p| {
                let n = p.name();
                if n.contains(" x ") {
                    format!("({n})")
                } else {
                    n
                }
            })
            .collect();
        names.join(" x ")
    }
    fn dim(&self) -> usize {
        self.dim
    }
    fn tangent_size(&self) -> usize {
        *self.tangent_offsets.last().unwrap_or(&0)
    }
    fn repr_size(&self) -> usize {
        *self.repr_offsets.last().unwrap_or(&0)
    }
    fn tangent_constraint_count(&self) -> usize {
        *self.constraint_offsets.last().unwrap_or(&0)
    }
    fn tangent_constraints(&self, x: &[f64], mut out: DMatrixViewMut<'_, f64>) {
        out.fill(0.0);
        for (i, p) in self.parts.iter().enumerate() {
            let rows = self.tangent_constraint_range(i);
            if rows.is_empty() {
                continue;
            }
            let cols = self.tangent_range(i);
            let block = out.view_mut((rows.start, cols.start), (rows.len(), cols.len()));
            p.tangent_constraints(self.sub_point(x, i), block);
        }
    }
    fn project_tangent(&self, x: &[f64], v: &mut [f64]) {
        for (i, p) in self.parts.iter().enumerate() {
            p.project_tangent(self.sub_point(x, i), &mut v[self.tangent_range(i)]);
        }
    }
    fn identity(&self, out: &mut [f64]) {
        for (i, p) in self.parts.iter().enumerate() {
            p.identity(&mut out[self.repr_range(i)]);
        }
    }
    fn retract(&self, x: &[f64], z: &[f64], out: &mut [f64]) {
        for (i, p) in self.parts.iter().enumerate() {
            p.retract(
                self.sub_point(x, i),
                self.sub_tangent(z, i),
                &mut out[self.repr_range(i)],
            );
        }
    }
    fn retraction_jacobian(&self, x: &[f64], mut out: DMatrixViewMut<'_, f64>) {
        out.fill(0.0);
        for (i, p) in self.parts.iter().enumerate() {
            let (r, t) = (self.repr_range(i), self.tangent_range(i));
            let block = out.view_mut((r.start, t.start), (r.len(), t.len()));
            p.retraction_jacobian(self.sub_point(x, i), block);
        }
    }
    fn apply_retraction_jacobian(
        &self,
        x: &[f64],
        jac: DMatrixView<'_, f64>,
        mut out: DMatrixViewMut<'_, f64>,
    ) {
        for (i, p) in self.parts.iter().enumerate() {
            let (r, t) = (self.repr_range(i), self.tangent_range(i));
            p.apply_retraction_jacobian(
                self.sub_point(x, i),
                jac.columns(r.start, r.len()),
                out.columns_mut(t.start, t.len()),
            );
        }
    }
    fn validity_box(&self, x: &[f64], lower: &mut [f64], upper: &mut [f64]) {
        for (i, p) in self.parts.iter().enumerate() {
            let t = self.tangent_range(i);
            p.validity_box(self.sub_point(x, i), &mut lower[t.clone()], &mut upper[t]);
        }
    }
    fn typical_step(&self, out: &mut [f64]) {
        for (i, p) in self.parts.iter().enumerate() {
            p.typical_step(&mut out[self.tangent_range(i)]);
        }
    }
    fn transport(&self, x: &[f64], z: &[f64], v: &mut [f64]) {
        for (i, p) in self.parts.iter().enumerate() {
            p.transport(
                self.sub_point(x, i),
                self.sub_tangent(z, i),
                &mut v[self.tangent_range(i)],
            );
        }
    }
    fn transport_is_identity(&self) -> bool {
        self.parts.iter().all(|p| p.transport_is_identity())
    }
    fn inverse_transport(&self, x: &[f64], z: &[f64], v: &mut [f64]) {
        for (i, p) in self.parts.iter().enumerate() {
            p.inverse_transport(
                self.sub_point(x, i),
                self.sub_tangent(z, i),
                &mut v[self.tangent_range(i)],
            );
        }
    }
    fn log(&self, x: &[f64], y: &[f64], out: &mut [f64]) {
        for (i, p) in self.parts.iter().enumerate() {
            p.log(
                self.sub_point(x, i),
                self.sub_point(y, i),
                &mut out[self.tangent_range(i)],
            );
        }
    }
    fn distance(&self, x: &[f64], y: &[f64]) -> f64 {
        self.parts
            .iter()
            .enumerate()
            .map(|(i, p)| {
                p.distance(self.sub_point(x, i), self.sub_point(y, i))
                    .powi(2)
            })
            .sum::<f64>()
            .sqrt()
    }
    fn project(&self, e: &[f64], out: &mut [f64]) {
        for (i, p) in self.parts.iter().enumerate() {
            p.project(self.sub_point(e, i), &mut out[self.repr_range(i)]);
        }
    }
    fn random_point(&self, rng: &mut dyn RngCore, out: &mut [f64]) {
        for (i, p) in self.parts.iter().enumerate() {
            p.random_point(rng, &mut out[self.repr_range(i)]);
        }
    }
    fn check_point(&self, x: &[f64], tol: f64) -> Result<(), ManifoldError> {
        for (i, p) in self.parts.iter().enumerate() {
            p.check_point(self.sub_point(x, i), tol)
                .map_err(|e| ManifoldError::NotOnManifold {
                    manifold: self.name(),
                    reason: format!("factor {i}: {e}"),
                })?;
        }
        Ok(())
    }
}

/// Rows `r` of `a` ← T · rows `r`, for every column (T: t × t column-major in `tm`, `v`
/// scratch of length ≥ t).
fn transport_block_rows(
    tm: &[f64],
    r: std::ops::Range<usize>,
    a: &mut nalgebra::DMatrix<f64>,
    v: &mut [f64],
) {
    let n = a.nrows();
    for c in 0..a.ncols() {
        apply_block(tm, &mut a.as_mut_slice()[c * n + r.start..c * n + r.end], v);
    }
}

/// `x ← T x` for the t × t block T (column-major in `tm`, t = `x.len()`), `v` scratch.
#[inline(always)]
fn apply_block(tm: &[f64], x: &mut [f64], v: &mut [f64]) {
    let t = x.len();
    if t == 2 {
        // S² in intrinsic coordinates: the common case, without the generic loop.
        let (v0, v1) = (x[0], x[1]);
        x[0] = tm[0] * v0 + tm[2] * v1;
        x[1] = tm[1] * v0 + tm[3] * v1;
        return;
    }
    v[..t].copy_from_slice(x);
    for (k, out) in x.iter_mut().enumerate() {
        *out = (0..t).map(|b| tm[b * t + k] * v[b]).sum();
    }
}
