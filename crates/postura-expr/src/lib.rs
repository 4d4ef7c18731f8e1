//! Expression graph and geometric layer (Brossette et al. 2018, Sec. IV-A): writing a
//! constraint is writing its formula.
//!
//! **Mathematical layer** ([`expr`]): expressions of five types — [`Scalar`],
//! [`Coordinate`] (R^3), [`Rotation`] (3×3), [`Transformation`] (rigid, [t, vec(R)]) and
//! [`Array`] (dynamic size) — constants or functions of [`Variable`]s (sub-manifolds of
//! the problem: R^n, SO(3), S^2, R^3 × SO(3)), combined by unary and binary operations
//! (norm, inverse, opposite, addition, subtraction, dot and cross products, scaling,
//! composition, action on coordinates) and user [`ExprFunction`] nodes (e.g. a robot body
//! pose q ↦ T_i(q), torques). Values and derivatives with respect to any variable are
//! propagated forward by the chain rule, in the variables' tangent spaces
//! (d e(v ⊕ z)/dz at z = 0). Each SQP function is compiled once into a flat tape of
//! fixed-size kernels (structural zeros skipped, parts of transformations read in place;
//! rigid attachments to a pose — frames fixed on a body, their origins and axes — keep
//! their Jacobian in closed form, fused into the dot products that consume them and
//! written straight into the function's Jacobian); evaluation allocates nothing,
//! and user function nodes on variables are evaluated once per iterate for all the
//! functions that share them.
//!
//! **Geometric layer** ([`geometry`]): features [`Frame`], [`Point`], [`Vector`] and
//! [`Wrench`] defined by expressions in reference frames, in a tree of frames rooted at
//! [`Context::world`]; changes of frame are done for the user. Contact frames F(u) on
//! parametric surfaces ([`surface`], eq. 26) are frames whose pose is a node on a
//! surface-parameter variable. A closed polygon mesh becomes a smooth S² surface through
//! [`star_mesh`]: its Catmull–Clark limit surface, cast from a star centre.
//!
//! Any Scalar / Coordinate / Array expression becomes an SQP function on exactly the
//! variables it depends on ([`Context::to_function`], [`Context::add_constraint`]; the
//! automatic mapping of Sec. IV-B).
//!
//! The camera example of Sec. IV-A:
//! ```
//! use postura_expr::Context;
//! use postura_manifold::make;
//! use postura_sqp::{ProblemBuilder, VariableId};
//! use nalgebra::Isometry3;
//!
//! let ctx = Context::new();
//! let mut builder = ProblemBuilder::new();
//! // The head pose is a variable on R^3 × SO(3).
//! let mut x0 = vec![0.0; 12];
//! x0[3] = 1.0; x0[7] = 1.0; x0[11] = 1.0;
//! let head = ctx.add_variable(&mut builder, "head", make::pose(), &x0).unwrap();
//! let head_frame = ctx.world().child("head", &head.as_transformation().unwrap());
//! let camera = head_frame.child("camera", &ctx.transformation(&Isometry3::translation(0.1, 0.0, 0.0)));
//! let pe = ctx.world().point_at([2.0, 1.0, 0.5]);
//! let pr = camera.origin();
//! let vr = camera.y_axis();
//! let look = (&pe - &pr).dot(&vr);
//! let d = look.diff(&head); // 1 × 6 tangent Jacobian
//! assert_eq!((d.nrows(), d.ncols()), (1, 6));
//! ctx.add_constraint(&mut builder, &look, "look at", &[0.0], &[0.0]).unwrap();
//! ```

#![warn(missing_docs)]

pub mod error;
pub mod expr;
pub mod function;
pub mod geometry;
mod graph;
mod rotation_log;
pub mod star_mesh;
pub mod surface;
mod tape;

pub use error::ExprError;
pub use expr::{
    Array, AsNode, Context, Coordinate, Expression, Rotation, Scalar, Transformation, Variable,
    VectorLike,
};
pub use function::{ExprFunction, GraphFunction, InputMode};
pub use geometry::{Frame, Point, Vector, Wrench};
pub use graph::{Graph, Kind, NodeId};
pub use star_mesh::{StarMesh, StarMeshError};
pub use surface::{surface_frame, MeshSurface, Surface, SurfaceFrameValue};
