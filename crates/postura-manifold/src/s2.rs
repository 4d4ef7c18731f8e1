//! The unit sphere S^2 ⊂ R^3 with intrinsic 2-D tangent coordinates: a tangent vector
//! z ∈ R^2 at x stands for B(x) z, where the columns of B(x) (3 × 2) are an orthonormal
//! basis of x⊥, and the retraction is x ⊕ z = (x + B(x) z)/‖x + B(x) z‖.
//!
//! B(x) comes from the Householder reflection Q(x) that maps x to ∓e₃ (its first two
//! columns are orthonormal and orthogonal to x, since Q is symmetric and orthogonal); it is
//! smooth on each half-sphere sign(x₃) = ±1, which is all a retraction needs (B is only
//! ever evaluated at the current iterate).

use crate::{gaussian, Manifold, ManifoldError};
use nalgebra::{DMatrixView, DMatrixViewMut, Vector3};
use rand::RngCore;

/// S^2: unit vectors of R^3, with 2-D tangent coordinates (the manifold's dimension).
///
/// The transport is the rotation about x × y taking x to y = x ⊕ z, written in the bases
/// B(x) and B(y): an isometry of R^2. [`crate::S2Embedded`] is the alternative with
/// tangent vectors stored in R^3 and a tangent constraint.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct S2;

/// Half-width of the validity box per tangent coordinate (‖z‖ ≤ √2: at most 54.7°).
const VALIDITY_HALF_WIDTH: f64 = 1.0;

#[inline]
fn v3(x: &[f64]) -> Vector3<f64> {
    Vector3::new(x[0], x[1], x[2])
}

/// The orthonormal basis B(x) = [b₀ b₁] of the plane orthogonal to the unit vector x
/// (paper Sec. II: T_x S^2 identified with R^2). Columns of the Householder reflection
/// I − 2hhᵀ/hᵀh, h = x + s e₃, s = sign(x₃), which maps x to −s e₃.
pub fn s2_tangent_basis(x: &[f64]) -> [[f64; 3]; 2] {
    let s = if x[2] >= 0.0 { 1.0 } else { -1.0 };
    let h = [x[0], x[1], x[2] + s];
    // hᵀh = 2 (1 + |x₃|) for a unit x.
    let k = 2.0 / (h[0] * h[0] + h[1] * h[1] + h[2] * h[2]);
    [
        [1.0 - k * h[0] * h[0], -k * h[1] * h[0], -k * h[2] * h[0]],
        [-k * h[0] * h[1], 1.0 - k * h[1] * h[1], -k * h[2] * h[1]],
    ]
}

/// B(x) z.
#[inline]
fn lift(b: &[[f64; 3]; 2], z: &[f64]) -> Vector3<f64> {
    Vector3::new(
        b[0][0] * z[0] + b[1][0] * z[1],
        b[0][1] * z[0] + b[1][1] * z[1],
        b[0][2] * z[0] + b[1][2] * z[1],
    )
}

/// B(x)ᵀ v.
#[inline]
fn lower(b: &[[f64; 3]; 2], v: &Vector3<f64>) -> [f64; 2] {
    [
        b[0][0] * v[0] + b[0][1] * v[1] + b[0][2] * v[2],
        b[1][0] * v[0] + b[1][1] * v[1] + b[1][2] * v[2],
    ]
}

/// Rotation taking unit `a` to unit `b` applied to `v` (Rodrigues without normalizing
/// the axis): R v = c v + w × v + (w·v)/(1 + c) w, w = a × b, c = a·b.
pub(crate) fn rotate_between(a: &Vector3<f64>, b: &Vector3<f64>, v: &mut [f64]) {
    let w = a.cross(b);
    let c = a.dot(b);
    let vv = v3(v);
    let r = if 1.0 + c > 1e-12 {
        vv * c + w.cross(&vv) + w * (w.dot(&vv) / (1.0 + c))
    } else {
        vv // antipodal: no unique rotation; never reached from the validity box.
    };
    v[..3].copy_from_slice(r.as_slice());
}

/// ‖x‖ = 1 within `tol`, or the error naming `manifold`.
pub(crate) fn check_unit(manifold: &str, x: &[f64], tol: f64) -> Result<(), ManifoldError> {
    let n = v3(x).norm();
    if (n - 1.0).abs() > tol {
        return Err(ManifoldError::NotOnManifold {
            manifold: manifold.to_string(),
            reason: format!("‖x‖ = {n:.12} (tolerance {tol:.1e})"),
        });
    }
    Ok(())
}

impl S2 {
    /// Transport of tangent coordinates `v` at `from` to tangent coordinates at `to`.
    fn transport_between(from: &[f64], to: &[f64], v: &mut [f64]) {
        let (bf, bt) = (s2_tangent_basis(from), s2_tangent_basis(to));
        let mut w = [0.0; 3];
        w.copy_from_slice(lift(&bf, v).as_slice());
        rotate_between(&v3(from), &v3(to), &mut w);
        let out = lower(&bt, &v3(&w));
        v[..2].copy_from_slice(&out);
    }
}

impl Manifold for S2 {
    fn name(&self) -> String {
        "S^2".into()
    }
    fn dim(&self) -> usize {
        2
    }
    fn tangent_size(&self) -> usize {
        2
    }
    fn repr_size(&self) -> usize {
        3
    }
    fn identity(&self, out: &mut [f64]) {
        out[..3].copy_from_slice(&[0.0, 0.0, 1.0]);
    }
    fn retract(&self, x: &[f64], z: &[f64], out: &mut [f64]) {
        let b = s2_tangent_basis(x);
        let y = v3(x) + lift(&b, z);
        let y = y / y.norm();
        out[..3].copy_from_slice(y.as_slice());
    }
    fn retraction_jacobian(&self, x: &[f64], mut out: DMatrixViewMut<'_, f64>) {
        // d/dz (x + Bz)/‖x + Bz‖ at 0 = (I − xxᵀ) B = B.
        let b = s2_tangent_basis(x);
        for (j, col) in b.iter().enumerate() {
            for i in 0..3 {
                out[(i, j)] = col[i];
            }
        }
    }
    fn apply_retraction_jacobian(
        &self,
        x: &[f64],
        jac: DMatrixView<'_, f64>,
        mut out: DMatrixViewMut<'_, f64>,
    ) {
        // J B, row by row.
        let b = s2_tangent_basis(x);
        for row in 0..jac.nrows() {
            let v = Vector3::new(jac[(row, 0)], jac[(row, 1)], jac[(row, 2)]);
            let r = lower(&b, &v);
            out[(row, 0)] = r[0];
            out[(row, 1)] = r[1];
        }
    }
    fn validity_box(&self, _x: &[f64], lower: &mut [f64], upper: &mut [f64]) {
        lower.fill(-VALIDITY_HALF_WIDTH);
        upper.fill(VALIDITY_HALF_WIDTH);
    }
    fn typical_step(&self, out: &mut [f64]) {
        out.fill(0.5);
    }
    fn transport(&self, x: &[f64], z: &[f64], v: &mut [f64]) {
        let mut y = [0.0; 3];
        self.retract(x, z, &mut y);
        Self::transport_between(x, &y, v);
    }
    fn inverse_transport(&self, x: &[f64], z: &[f64], v: &mut [f64]) {
        let mut y = [0.0; 3];
        self.retract(x, z, &mut y);
        Self::transport_between(&y, x, v);
    }
    fn log(&self, x: &[f64], y: &[f64], out: &mut [f64]) {
        // Inverse of the retraction: B z = y/(xᵀy) − x, for xᵀy > 0.
        let xv = v3(x);
        let yv = v3(y);
        let c = xv.dot(&yv).max(1e-12);
        let z = lower(&s2_tangent_basis(x), &(yv / c - xv));
        out[..2].copy_from_slice(&z);
    }
    fn distance(&self, x: &[f64], y: &[f64]) -> f64 {
        // Geodesic (great-circle) angle.
        let (xv, yv) = (v3(x), v3(y));
        xv.cross(&yv).norm().atan2(xv.dot(&yv))
    }
    fn project(&self, e: &[f64], out: &mut [f64]) {
        let v = v3(e);
        let n = v.norm();
        if n > 0.0 {
            out[..3].copy_from_slice((v / n).as_slice());
        } else {
            self.identity(out);
        }
    }
    fn random_point(&self, rng: &mut dyn RngCore, out: &mut [f64]) {
        loop {
            let v = Vector3::new(gaussian(rng), gaussian(rng), gaussian(rng));
            let n = v.norm();
            if n > 1e-9 {
                out[..3].copy_from_slice((v / n).as_slice());
                return;
            }
        }
    }
    fn check_point(&self, x: &[f64], tol: f64) -> Result<(), ManifoldError> {
        check_unit(&self.name(), x, tol)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tangent_basis_is_orthonormal_and_orthogonal_to_x() {
        for x in [
            [0.0, 0.0, 1.0],
            [0.0, 0.0, -1.0],
            [1.0, 0.0, 0.0],
            [0.6, 0.0, -0.8],
            [0.48, 0.6, 0.64],
            [-0.48, 0.6, -0.64],
            [0.0, 1.0, 1e-17],
        ] {
            let b = s2_tangent_basis(&x);
            let d = |a: &[f64; 3], c: &[f64; 3]| a[0] * c[0] + a[1] * c[1] + a[2] * c[2];
            assert!((d(&b[0], &b[0]) - 1.0).abs() < 1e-15, "{x:?}");
            assert!((d(&b[1], &b[1]) - 1.0).abs() < 1e-15, "{x:?}");
            assert!(d(&b[0], &b[1]).abs() < 1e-15, "{x:?}");
            assert!(d(&b[0], &x).abs() < 1e-15, "{x:?}");
            assert!(d(&b[1], &x).abs() < 1e-15, "{x:?}");
        }
    }
}
