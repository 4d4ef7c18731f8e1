//! Manifolds for constrained optimization (Brossette et al. 2018, Sec. II-A, II-B, III-D; Fig. 3).
//!
//! A point `x` of a manifold M is stored in a *representation space* E = R^r
//! (`repr_size`); steps `z` live in the *tangent space* T_x M, stored as vectors of
//! `tangent_size` numbers. For most manifolds the tangent size equals the dimension;
//! for S^2 the tangent vectors are stored in R^3 and carved out by the linear
//! *tangent constraint* xᵀz = 0 (see [`Manifold::tangent_constraint_count`]).
//!
//! Every manifold provides:
//! - the retraction x ⊕ z = ψ∘φ_x(z) ([`Manifold::retract`]) and its Jacobian at z = 0
//!   ([`Manifold::retraction_jacobian`], [`Manifold::apply_retraction_jacobian`], eq. 15);
//! - the validity box of the local map (the U_k of Sec. III-B) and a typical step per
//!   tangent coordinate (anisotropic trust region);
//! - an isometric vector transport along a step and its inverse (Sec. III-D), with
//!   helpers for transporting the rows and columns of a matrix ([`transport_matrix`]);
//! - a pseudo-log (inverse of the retraction), a distance, the projection π: E → M,
//!   a uniformly random point and a membership check.
//!
//! The trait's methods are the allocation-free hot path: they take slices of the
//! documented sizes and only `debug_assert!` them. The [`CheckedManifold`] extension
//! trait offers the same operations with size and membership checks returning
//! [`ManifoldError`], for data coming from users.

mod error;
mod product;
mod real;
mod s2;
mod s2_embedded;
mod so3;

pub use error::ManifoldError;
pub use product::CartesianProduct;
pub use real::RealSpace;
pub use s2::{s2_tangent_basis, S2};
pub use s2_embedded::S2Embedded;
pub use so3::{exp_so3 as so3_exp_matrix, log_so3 as so3_log_matrix, SO3};

use nalgebra::{DMatrix, DMatrixView, DMatrixViewMut};
use rand::RngCore;
use std::fmt::Debug;
use std::sync::Arc;

/// A shared, immutable manifold handle (manifolds are descriptions, not data).
pub type ManifoldRef = Arc<dyn Manifold>;

/// A smooth manifold with a retraction, in the sense of Sec. II-B of the paper.
///
/// Conventions for every method: `x`, `y` are representations (`repr_size()` numbers,
/// on the manifold); `z`, `v` are tangent vectors (`tangent_size()` numbers).
pub trait Manifold: Debug + Send + Sync {
    /// A short human-readable name, e.g. `"SO(3)"` or `"R^3 x SO(3)"`.
    fn name(&self) -> String;
    /// Dimension n of the manifold.
    fn dim(&self) -> usize;
    /// Number of coordinates of a stored tangent vector (≥ `dim()`).
    fn tangent_size(&self) -> usize;
    /// Number of coordinates r of the representation space E = R^r.
    fn repr_size(&self) -> usize;

    /// Number k of linear equations C(x) z = 0 that carve T_x M out of
    /// R^`tangent_size` (0 unless tangent vectors are stored redundantly, as for S^2).
    fn tangent_constraint_count(&self) -> usize {
        0
    }
    /// Writes C(x) (k × `tangent_size`) into `out`; a no-op when k = 0.
    fn tangent_constraints(&self, _x: &[f64], _out: DMatrixViewMut<'_, f64>) {}
    /// Projects a vector of R^`tangent_size` onto T_x M in place (identity when k = 0).
    fn project_tangent(&self, _x: &[f64], _v: &mut [f64]) {}

    /// Writes a canonical point (origin, identity rotation, north pole...).
    fn identity(&self, out: &mut [f64]);
    /// The retraction: `out` = x ⊕ z = ψ∘φ_x(z). `out` must not alias `x`.
    fn retract(&self, x: &[f64], z: &[f64], out: &mut [f64]);
    /// The Jacobian of z ↦ ψ∘φ_x(z) at z = 0, `repr_size × tangent_size`, into `out`.
    fn retraction_jacobian(&self, x: &[f64], out: DMatrixViewMut<'_, f64>);
    /// `out` (m × `tangent_size`) = `jac` (m × `repr_size`) · D, D the retraction
    /// Jacobian at z = 0: maps a representation-space Jacobian to the tangent space
    /// (eq. 15) without forming D.
    fn apply_retraction_jacobian(
        &self,
        x: &[f64],
        jac: DMatrixView<'_, f64>,
        out: DMatrixViewMut<'_, f64>,
    );
    /// The validity box [lower, upper] of the local map φ_x (Sec. III-B); ±∞ where unbounded.
    fn validity_box(&self, x: &[f64], lower: &mut [f64], upper: &mut [f64]);
    /// A typical step magnitude per tangent coordinate (the default z_t of Sec. III-B).
    fn typical_step(&self, out: &mut [f64]);
    /// Vector transport T_z along z from T_x M to T_{x⊕z} M, in place (Sec. III-D).
    /// Built-in transports are isometries.
    fn transport(&self, x: &[f64], z: &[f64], v: &mut [f64]);
    /// True when [`Manifold::transport`] is the identity on tangent coordinates, so that
    /// solvers may skip transporting vectors and Hessians (R^n, SO(3) in body coordinates).
    fn transport_is_identity(&self) -> bool {
        false
    }
    /// Inverse of [`Manifold::transport`]: from T_{x⊕z} M back to T_x M, in place.
    fn inverse_transport(&self, x: &[f64], z: &[f64], v: &mut [f64]);
    /// Pseudo-log: writes z with x ⊕ z = y, for y in the image of the validity box.
    fn log(&self, x: &[f64], y: &[f64], out: &mut [f64]);
    /// A distance between two points (the norm of a geodesic pseudo-log).
    fn distance(&self, x: &[f64], y: &[f64]) -> f64;
    /// The projection π from E onto M (nearest point where defined).
    fn project(&self, e: &[f64], out: &mut [f64]);
    /// A random point, uniformly distributed where M is compact; for R^n each
    /// coordinate is uniform in [-1, 1].
    fn random_point(&self, rng: &mut dyn RngCore, out: &mut [f64]);
    /// Checks that `x` represents a point of M to tolerance `tol`.
    fn check_point(&self, x: &[f64], tol: f64) -> Result<(), ManifoldError>;
}

/// Size- and membership-checked versions of the [`Manifold`] operations, for user data.
pub trait CheckedManifold: Manifold {
    /// Checks the size of a representation.
    fn check_repr_len(&self, what: &'static str, x: &[f64]) -> Result<(), ManifoldError> {
        check_len(self, what, self.repr_size(), x.len())
    }
    /// Checks the size of a tangent vector.
    fn check_tangent_len(&self, what: &'static str, z: &[f64]) -> Result<(), ManifoldError> {
        check_len(self, what, self.tangent_size(), z.len())
    }
    /// Checked retraction returning a new point.
    fn try_retract(&self, x: &[f64], z: &[f64]) -> Result<Vec<f64>, ManifoldError> {
        self.check_repr_len("point x", x)?;
        self.check_tangent_len("step z", z)?;
        check_finite(self, "step z", z)?;
        let mut out = vec![0.0; self.repr_size()];
        self.retract(x, z, &mut out);
        Ok(out)
    }
    /// Checked pseudo-log.
    fn try_log(&self, x: &[f64], y: &[f64]) -> Result<Vec<f64>, ManifoldError> {
        self.check_repr_len("point x", x)?;
        self.check_repr_len("point y", y)?;
        let mut out = vec![0.0; self.tangent_size()];
        self.log(x, y, &mut out);
        Ok(out)
    }
    /// Checked distance.
    fn try_distance(&self, x: &[f64], y: &[f64]) -> Result<f64, ManifoldError> {
        self.check_repr_len("point x", x)?;
        self.check_repr_len("point y", y)?;
        Ok(self.distance(x, y))
    }
    /// Checked projection.
    fn try_project(&self, e: &[f64]) -> Result<Vec<f64>, ManifoldError> {
        self.check_repr_len("representation e", e)?;
        check_finite(self, "representation e", e)?;
        let mut out = vec![0.0; self.repr_size()];
        self.project(e, &mut out);
        Ok(out)
    }
    /// Checks both the size and the membership of a point.
    fn validate_point(&self, x: &[f64], tol: f64) -> Result<(), ManifoldError> {
        self.check_repr_len("point", x)?;
        check_finite(self, "point", x)?;
        self.check_point(x, tol)
    }
    /// Checked retraction Jacobian as a new `repr_size × tangent_size` matrix.
    fn try_retraction_jacobian(&self, x: &[f64]) -> Result<DMatrix<f64>, ManifoldError> {
        self.check_repr_len("point x", x)?;
        let mut d = DMatrix::zeros(self.repr_size(), self.tangent_size());
        self.retraction_jacobian(x, d.as_view_mut());
        Ok(d)
    }
}

impl<M: Manifold + ?Sized> CheckedManifold for M {}

fn check_len<M: Manifold + ?Sized>(
    m: &M,
    what: &'static str,
    expected: usize,
    got: usize,
) -> Result<(), ManifoldError> {
    if expected == got {
        Ok(())
    } else {
        Err(ManifoldError::BadSize {
            manifold: m.name(),
            what,
            expected,
            got,
        })
    }
}

fn check_finite<M: Manifold + ?Sized>(
    m: &M,
    what: &'static str,
    v: &[f64],
) -> Result<(), ManifoldError> {
    match v.iter().position(|a| !a.is_finite()) {
        None => Ok(()),
        Some(index) => Err(ManifoldError::NotFinite {
            manifold: m.name(),
            what,
            index,
        }),
    }
}

/// Transports a square matrix H on T_x M (tangent_size × tangent_size) to T_{x⊕z} M:
/// H̃ = T H Tᵀ, i.e. H̃u = T(H T⁻¹u) for the isometric transports of this crate
/// (the H̃ of the damped update, Sec. III-D). `scratch` must hold `tangent_size` numbers.
pub fn transport_matrix<M: Manifold + ?Sized>(
    m: &M,
    x: &[f64],
    z: &[f64],
    h: &mut DMatrix<f64>,
    scratch: &mut [f64],
) {
    transport_columns(m, x, z, h);
    transport_rows(m, x, z, h, scratch);
}

/// Applies the transport to every column of `a` (each column a tangent vector at x).
pub fn transport_columns<M: Manifold + ?Sized>(m: &M, x: &[f64], z: &[f64], a: &mut DMatrix<f64>) {
    let n = a.nrows();
    debug_assert_eq!(n, m.tangent_size());
    for col in a.as_mut_slice().chunks_exact_mut(n) {
        m.transport(x, z, col);
    }
}

/// Applies the transport to every row of `a` (each row a cotangent vector at x);
/// `scratch` must hold `a.ncols()` numbers.
pub fn transport_rows<M: Manifold + ?Sized>(
    m: &M,
    x: &[f64],
    z: &[f64],
    a: &mut DMatrix<f64>,
    scratch: &mut [f64],
) {
    debug_assert_eq!(a.ncols(), m.tangent_size());
    for i in 0..a.nrows() {
        for (j, s) in scratch.iter_mut().enumerate() {
            *s = a[(i, j)];
        }
        m.transport(x, z, scratch);
        for (j, s) in scratch.iter().enumerate() {
            a[(i, j)] = *s;
        }
    }
}

/// Convenience constructors returning shared handles.
pub mod make {
    use super::*;
    /// R^n.
    pub fn real(n: usize) -> ManifoldRef {
        Arc::new(RealSpace::new(n))
    }
    /// SO(3) with a 3×3 (column-major) rotation-matrix representation.
    pub fn so3() -> ManifoldRef {
        Arc::new(SO3)
    }
    /// The unit sphere S^2 in R^3, with 2-D tangent coordinates.
    pub fn s2() -> ManifoldRef {
        Arc::new(S2)
    }
    /// The unit sphere S^2 with tangent vectors stored in R^3 and one tangent constraint.
    pub fn s2_embedded() -> ManifoldRef {
        Arc::new(S2Embedded)
    }
    /// R^3 × SO(3), the free-flyer / rigid-body pose manifold.
    pub fn pose() -> ManifoldRef {
        Arc::new(CartesianProduct::new(vec![real(3), so3()]))
    }
    /// A Cartesian product of the given manifolds.
    pub fn product(parts: Vec<ManifoldRef>) -> ManifoldRef {
        Arc::new(CartesianProduct::new(parts))
    }
    /// The Cartesian power M^k.
    pub fn power(m: ManifoldRef, k: usize) -> ManifoldRef {
        Arc::new(CartesianProduct::power(m, k))
    }
}

/// A standard normal sample by Box–Muller (keeps the dependency list short).
pub(crate) fn gaussian(rng: &mut dyn RngCore) -> f64 {
    use rand::Rng;
    let u1: f64 = rng.gen_range(f64::MIN_POSITIVE..1.0);
    let u2: f64 = rng.gen::<f64>();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}
