//! SQP on manifolds: the constrained solver of Brossette et al. 2018 (Sec. II–III).
//!
//! Solves min f(x) subject to l ≤ c(x) ≤ u, x on a product manifold M (eq. 11), by
//! reparametrizing the problem at every iterate through the retraction (eq. 12) and
//! solving QP (18)–(19) with a rectangular anisotropic trust region, a Fletcher–Leyffer
//! filter, a restoration phase (20)–(21) with its own filter and Hessian, second-order
//! corrections, quasi-Newton Hessians (BFGS, self-scaled BFGS, SR1; grouped or
//! individual) moved between tangent spaces by vector transport, and Bunch–Kaufman
//! regularization (Sec. III-D).
//!
//! ```
//! use postura_manifold::make;
//! use postura_sqp::{Args, Function, ProblemBuilder, SqpSettings, SqpSolver};
//! use nalgebra::DMatrixViewMut;
//!
//! /// f(x) = -x·t on S^2: the minimizer is t/‖t‖.
//! struct Align([f64; 3]);
//! impl Function for Align {
//!     fn name(&self) -> &str { "align" }
//!     fn output_size(&self) -> usize { 1 }
//!     fn evaluate(&mut self, a: Args<'_>, v: &mut [f64], j: Option<DMatrixViewMut<'_, f64>>) {
//!         let x = a.get(0);
//!         v[0] = -(x[0] * self.0[0] + x[1] * self.0[1] + x[2] * self.0[2]);
//!         if let Some(mut j) = j {
//!             for k in 0..3 { j[(0, k)] = -self.0[k]; }
//!         }
//!     }
//! }
//! let mut b = ProblemBuilder::new();
//! let x = b.add_variable("x", make::s2(), &[1.0, 0.0, 0.0]).unwrap();
//! b.add_cost(Align([0.0, 3.0, 4.0]), &[x]).unwrap();
//! let mut problem = b.build().unwrap();
//! let result = SqpSolver::new(SqpSettings::default()).solve(&mut problem);
//! assert!(result.status.is_converged());
//! assert!((result.x[1] - 0.6).abs() < 1e-6 && (result.x[2] - 0.8).abs() < 1e-6);
//! ```

// Dense numerical kernels read best with explicit indices.
#![allow(clippy::needless_range_loop)]

mod bunch_kaufman;
mod check;
mod error;
mod fallback;
mod filter;
mod hessian;
mod linear;
pub mod memory;
mod problem;
mod result;
mod settings;
mod solver;

pub use bunch_kaufman::{regularized_factor, BunchKaufman};
pub use check::{check_function_derivatives, DerivativeReport};
pub use error::ProblemError;
pub use fallback::{FallbackSolver, NoSettings};
pub use filter::Filter;
pub use linear::LinearFunction;
pub use memory::{check_memory, TooLarge, DEFAULT_MEMORY_BUDGET};
pub use problem::{
    zero_jacobian, Args, Function, FunctionId, JacobianSpace, OwnedArgs, Problem, ProblemBuilder,
    Variable, VariableId,
};
pub use result::{Iterate, IterationRecord, KktResiduals, Phase, SolveResult, SolveStats, Status};
pub use settings::{HessianMode, HessianUpdate, SqpSettings};
pub use solver::SqpSolver;
