//! The unit sphere S^2 ⊂ R^3 with tangent vectors stored in R^3 (tangent constraint
//! xᵀz = 0) and the retraction x ⊕ z = (x + Pz)/‖x + Pz‖, P = I − xxᵀ: an over-parametrized
//! alternative to [`crate::S2`] (one more tangent coordinate and one linear constraint per
//! sphere in every QP), kept to measure that choice and to exercise tangent constraints.

use crate::s2::{check_unit, rotate_between};
use crate::{Manifold, ManifoldError, S2};
use nalgebra::{DMatrixView, DMatrixViewMut, Vector3};
use rand::RngCore;

/// S^2 with embedded (R^3) tangent vectors: unit vectors of R^3.
///
/// Tangent vectors are stored as 3-vectors orthogonal to x (one tangent constraint);
/// the retraction first projects the step onto T_x S^2, so a normal component has no
/// effect. The transport is the rotation about x × y taking x to y = x ⊕ z, an isometry.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct S2Embedded;

/// Half-width of the validity box per tangent coordinate (‖z‖ ≤ √3, i.e. at most 60°).
const VALIDITY_HALF_WIDTH: f64 = 1.0;

#[inline]
fn v3(x: &[f64]) -> Vector3<f64> {
    Vector3::new(x[0], x[1], x[2])
}

impl Manifold for S2Embedded {
    fn name(&self) -> String {
        "S^2[R^3]".into()
    }
    fn dim(&self) -> usize {
        2
    }
    fn tangent_size(&self) -> usize {
        3
    }
    fn repr_size(&self) -> usize {
        3
    }
    fn tangent_constraint_count(&self) -> usize {
        1
    }
    fn tangent_constraints(&self, x: &[f64], mut out: DMatrixViewMut<'_, f64>) {
        for j in 0..3 {
            out[(0, j)] = x[j];
        }
    }
    fn project_tangent(&self, x: &[f64], v: &mut [f64]) {
        let xv = v3(x);
        let d = xv.dot(&v3(v));
        for j in 0..3 {
            v[j] -= d * xv[j];
        }
    }
    fn identity(&self, out: &mut [f64]) {
        out[..3].copy_from_slice(&[0.0, 0.0, 1.0]);
    }
    fn retract(&self, x: &[f64], z: &[f64], out: &mut [f64]) {
        let xv = v3(x);
        let zv = v3(z);
        let y = xv + zv - xv * xv.dot(&zv);
        let y = y / y.norm();
        out[..3].copy_from_slice(y.as_slice());
    }
    fn retraction_jacobian(&self, x: &[f64], mut out: DMatrixViewMut<'_, f64>) {
        // d/dz (x + Pz)/‖x + Pz‖ at 0 = P = I − xxᵀ.
        for i in 0..3 {
            for j in 0..3 {
                out[(i, j)] = f64::from(u8::from(i == j)) - x[i] * x[j];
            }
        }
    }
    fn apply_retraction_jacobian(
        &self,
        x: &[f64],
        jac: DMatrixView<'_, f64>,
        mut out: DMatrixViewMut<'_, f64>,
    ) {
        // J P = J − (J x) xᵀ.
        for row in 0..jac.nrows() {
            let jx = jac[(row, 0)] * x[0] + jac[(row, 1)] * x[1] + jac[(row, 2)] * x[2];
            for j in 0..3 {
                out[(row, j)] = jac[(row, j)] - jx * x[j];
            }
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
        rotate_between(&v3(x), &v3(&y), v);
    }
    fn inverse_transport(&self, x: &[f64], z: &[f64], v: &mut [f64]) {
        let mut y = [0.0; 3];
        self.retract(x, z, &mut y);
        rotate_between(&v3(&y), &v3(x), v);
    }
    fn log(&self, x: &[f64], y: &[f64], out: &mut [f64]) {
        // Inverse of the retraction: z = y/(xᵀy) − x, for xᵀy > 0.
        let xv = v3(x);
        let yv = v3(y);
        let c = xv.dot(&yv).max(1e-12);
        let z = yv / c - xv;
        out[..3].copy_from_slice(z.as_slice());
    }
    // The point set is S2's: the same distance, projection, sampling and membership test.
    fn distance(&self, x: &[f64], y: &[f64]) -> f64 {
        S2.distance(x, y)
    }
    fn project(&self, e: &[f64], out: &mut [f64]) {
        S2.project(e, out)
    }
    fn random_point(&self, rng: &mut dyn RngCore, out: &mut [f64]) {
        S2.random_point(rng, out)
    }
    fn check_point(&self, x: &[f64], tol: f64) -> Result<(), ManifoldError> {
        check_unit(&self.name(), x, tol)
    }
}
