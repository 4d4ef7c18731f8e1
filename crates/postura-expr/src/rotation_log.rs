//! The logarithm of a rotation, log: SO(3) → R³ (the rotation vector φ = θ·a with
//! θ ∈ [0, π]), as an expression node. An orientation error written as
//! log(R_Tᵀ R_F) vanishes only at R_F = R_T, unlike residuals built from the axes'
//! cross products, which also vanish at every rotation by π.

use crate::error::ExprError;
use crate::expr::{AsNode, Coordinate, Rotation};
use crate::function::ExprFunction;
use crate::graph::Kind;
use nalgebra::{DMatrixViewMut, Matrix3, Vector3};
use postura_manifold::so3_log_matrix as log_so3;
use postura_sqp::Args;

/// The node: input a Rotation (delta: spatial angular velocity w, dR = [w]× R), output
/// the Coordinate φ = log R with Jacobian dφ/dw = J_l⁻¹(φ), the inverse of the left
/// Jacobian of SO(3).
struct RotationLog;

/// J_l⁻¹(φ) = I − ½[φ]× + (1/θ² − (1 + cos θ)/(2θ sin θ)) [φ]×², finite for θ < 2π (at
/// θ = π the last coefficient is 1/π²); a Taylor series near θ = 0.
pub(crate) fn left_jacobian_inverse(phi: &Vector3<f64>) -> Matrix3<f64> {
    let t2 = phi.norm_squared();
    let t = t2.sqrt();
    let c = if t < 1e-4 {
        1.0 / 12.0 + t2 / 720.0
    } else {
        // (1 + cos θ)/(2θ sin θ) = cot(θ/2)/(2θ), well defined up to θ = π.
        1.0 / t2 - 1.0 / (2.0 * t * (0.5 * t).tan())
    };
    let k = phi.cross_matrix();
    Matrix3::identity() - 0.5 * k + c * (k * k)
}

impl ExprFunction for RotationLog {
    fn name(&self) -> &str {
        "rotation logarithm"
    }
    fn output_kind(&self) -> Kind {
        Kind::Coordinate
    }
    fn evaluate(
        &mut self,
        inputs: Args<'_>,
        value: &mut [f64],
        jacobian: Option<DMatrixViewMut<'_, f64>>,
    ) {
        let r = Matrix3::from_column_slice(&inputs[0][..9]);
        let phi = log_so3(&r);
        value.copy_from_slice(phi.as_slice());
        if let Some(mut j) = jacobian {
            j.copy_from(&left_jacobian_inverse(&phi));
        }
    }
}

impl Rotation {
    /// log R, the rotation vector of R (angle θ ∈ [0, π] times the unit axis).
    ///
    /// Its derivative is J_l⁻¹(log R) applied to the spatial angular velocity. At θ = π
    /// the axis's sign is ambiguous: the value jumps between ±π·a there, while its
    /// norm, the rotation angle, stays continuous.
    pub fn log(&self) -> Result<Coordinate, ExprError> {
        self.context().function(RotationLog, &[self])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use postura_manifold::so3_exp_matrix as exp_so3;

    /// J_l⁻¹ against central differences of log(exp([εe_k]) R), from small angles to
    /// angles near π.
    #[test]
    fn the_logarithm_derivative_matches_finite_differences() {
        let axis = Vector3::new(0.3, -0.5, 0.8).normalize();
        for theta in [0.0, 1e-6, 1e-3, 0.5, 2.0, 3.0, 3.1] {
            let r = exp_so3(&(axis * theta));
            let j = left_jacobian_inverse(&log_so3(&r));
            let h = 1e-6;
            for k in 0..3 {
                let mut e = Vector3::zeros();
                e[k] = h;
                let fd = (log_so3(&(exp_so3(&e) * r)) - log_so3(&(exp_so3(&-e) * r))) / (2.0 * h);
                let err = (fd - j.column(k)).norm();
                assert!(err < 1e-7, "θ = {theta}, column {k}: error {err:e}");
            }
        }
    }
}
