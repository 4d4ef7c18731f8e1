//! Typed expression handles of the mathematical layer (Sec. IV-A): [`Scalar`],
//! [`Coordinate`], [`Rotation`], [`Transformation`] and [`Array`], constants or
//! functions of [`Variable`]s, combined with operators whose derivatives are propagated
//! by the chain rule.

use crate::error::ExprError;
use crate::function::{ExprFunction, GraphFunction, InputMode};
use crate::graph::{Graph, Kind, NodeId, Op, UserNode, VarKind};
use nalgebra::{
    DMatrix, DVector, Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3,
};
use postura_manifold::{make, CheckedManifold, ManifoldRef};
use postura_sqp::{FunctionId, ProblemBuilder, VariableId};
use std::sync::{Arc, Mutex, MutexGuard};

/// A shared handle on one expression graph. Every expression, variable and frame holds
/// one; cloning is cheap. Operators lock the graph only while building a node.
#[derive(Clone, Default)]
pub struct Context(Arc<Mutex<Graph>>);

impl std::fmt::Debug for Context {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let g = self.lock();
        write!(
            f,
            "Context({} nodes, {} variables, {} frames)",
            g.node_count(),
            g.vars.len(),
            g.frames.len()
        )
    }
}

/// Anything that is a node of a graph (every expression type).
pub trait AsNode {
    /// The node.
    fn node_id(&self) -> NodeId;
    /// The graph it belongs to.
    fn context(&self) -> &Context;
}

/// A typed expression (one of the five types of Sec. IV-A).
pub trait Expression: AsNode + Clone + Sized {
    /// The type's name, for error messages.
    const TYPE_NAME: &'static str;
    /// Whether a node of kind `k` can be seen as this type.
    fn accepts(k: Kind) -> bool;
    /// Wraps a node (the kind must be accepted).
    #[doc(hidden)]
    fn wrap(ctx: &Context, id: NodeId) -> Self;
}

/// A Scalar, Coordinate or Array expression: a plain vector of numbers, usable as an SQP
/// function ([`Context::to_function`]) or as a part of [`Context::stack`].
pub trait VectorLike: AsNode {}

impl Context {
    /// A new, empty graph with its World frame.
    pub fn new() -> Self {
        Self(Arc::new(Mutex::new(Graph::new())))
    }

    pub(crate) fn lock(&self) -> MutexGuard<'_, Graph> {
        self.0.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Whether two handles designate the same graph.
    pub fn same_as(&self, other: &Context) -> bool {
        Arc::ptr_eq(&self.0, &other.0)
    }

    /// Number of nodes in the graph.
    pub fn node_count(&self) -> usize {
        self.lock().node_count()
    }

    pub(crate) fn constant<T: Expression>(&self, kind: Kind, v: &[f64]) -> T {
        let id = self.lock().constant(kind, v);
        T::wrap(self, id)
    }

    /// A constant Scalar.
    pub fn scalar(&self, v: f64) -> Scalar {
        self.constant(Kind::Scalar, &[v])
    }
    /// A constant Coordinate.
    pub fn coordinate(&self, v: impl Into<Vector3<f64>>) -> Coordinate {
        self.constant(Kind::Coordinate, v.into().as_slice())
    }
    /// A constant Array.
    pub fn array(&self, v: &[f64]) -> Array {
        self.constant(Kind::Array(v.len()), v)
    }
    /// A constant Rotation; `r` must be a rotation matrix (to 1e-9).
    pub fn rotation(&self, r: &Matrix3<f64>) -> Result<Rotation, ExprError> {
        make::so3()
            .validate_point(r.as_slice(), 1e-9)
            .map_err(|source| ExprError::NotOnManifold {
                what: "constant rotation".into(),
                source,
            })?;
        Ok(self.constant(Kind::Rotation, r.as_slice()))
    }
    /// A constant Transformation from an isometry.
    pub fn transformation(&self, iso: &Isometry3<f64>) -> Transformation {
        let mut v = [0.0; 12];
        v[..3].copy_from_slice(iso.translation.vector.as_slice());
        v[3..].copy_from_slice(iso.rotation.to_rotation_matrix().matrix().as_slice());
        self.constant(Kind::Transformation, &v)
    }
    /// The identity Transformation.
    pub fn identity_transformation(&self) -> Transformation {
        self.transformation(&Isometry3::identity())
    }

    /// Registers an expression variable standing for the problem variable `id` on
    /// `manifold`, with current value `initial`. R^n variables are Arrays (Scalars for n = 1,
    /// Coordinates for n = 3), SO(3) Rotations, S^2 unit Coordinates, R^3 × SO(3)
    /// Transformations; other manifolds can only feed [`Context::variable_function`].
    pub fn variable(
        &self,
        id: VariableId,
        name: &str,
        manifold: ManifoldRef,
        initial: &[f64],
    ) -> Result<Variable, ExprError> {
        manifold
            .validate_point(initial, 1e-6)
            .map_err(|source| ExprError::NotOnManifold {
                what: format!("value of variable '{name}'"),
                source,
            })?;
        let vkind = classify(&manifold);
        let mut x = vec![0.0; manifold.repr_size()];
        manifold.project(initial, &mut x);
        let mut g = self.lock();
        if let Some(v) = g.vars.iter().find(|v| v.id == id) {
            return Err(ExprError::DuplicateVariable {
                id: id.0,
                existing: v.name.clone(),
            });
        }
        let index = g.variable(id, name, manifold, vkind, &x);
        drop(g);
        Ok(Variable {
            ctx: self.clone(),
            index,
        })
    }

    /// Adds a variable to `builder` and registers it in this graph in one go.
    pub fn add_variable(
        &self,
        builder: &mut ProblemBuilder,
        name: &str,
        manifold: ManifoldRef,
        initial: &[f64],
    ) -> Result<Variable, ExprError> {
        let id = builder.add_variable(name, manifold.clone(), initial)?;
        let x = builder.variables()[id.0].initial.clone();
        self.variable(id, name, manifold, &x)
    }

    /// A user function node on expression inputs (Jacobian columns: the inputs' deltas).
    pub fn function<T: Expression>(
        &self,
        f: impl ExprFunction + 'static,
        inputs: &[&dyn AsNode],
    ) -> Result<T, ExprError> {
        let ids: Vec<NodeId> = inputs.iter().map(|i| i.node_id()).collect();
        for i in inputs {
            if !i.context().same_as(self) {
                return Err(ExprError::ForeignExpression {
                    what: format!("function '{}'", f.name()),
                });
            }
        }
        self.user(Box::new(f), ids, InputMode::Delta)
    }

    /// A user function node on variables, whose Jacobian columns are the variables'
    /// tangent coordinates (e.g. a robot body pose q ↦ T_i(q) from the kinematics).
    pub fn variable_function<T: Expression>(
        &self,
        f: impl ExprFunction + 'static,
        inputs: &[&Variable],
    ) -> Result<T, ExprError> {
        for i in inputs {
            if !i.ctx.same_as(self) {
                return Err(ExprError::ForeignExpression {
                    what: format!("function '{}'", f.name()),
                });
            }
        }
        let g = self.lock();
        let ids: Vec<NodeId> = inputs.iter().map(|v| g.vars[v.index].node).collect();
        drop(g);
        self.user(Box::new(f), ids, InputMode::VariableTangent)
    }

    fn user<T: Expression>(
        &self,
        f: Box<dyn ExprFunction>,
        inputs: Vec<NodeId>,
        mode: InputMode,
    ) -> Result<T, ExprError> {
        let kind = f.output_kind();
        if !T::accepts(kind) {
            return Err(ExprError::WrongOutputType {
                function: f.name().to_string(),
                output: kind.label(),
                requested: T::TYPE_NAME,
            });
        }
        let mut g = self.lock();
        let mut ranges = Vec::new();
        let mut cols = Vec::new();
        let mut c = 0;
        for &i in &inputs {
            let n = &g.nodes[i.0];
            if mode == InputMode::Delta && n.drows == 0 && n.vlen > 0 {
                let name = match n.op {
                    Op::Variable(v) => g.vars[v].name.clone(),
                    _ => "?".into(),
                };
                return Err(ExprError::WrongVariableType {
                    variable: name,
                    manifold: "an opaque manifold".into(),
                    requested: "function input (use variable_function)",
                });
            }
            ranges.push(n.val_off..n.val_off + n.vlen);
            let w = match mode {
                InputMode::Delta => n.drows,
                InputMode::VariableTangent => n.ncols,
            };
            cols.push(c..c + w);
            c += w;
        }
        let local = DMatrix::zeros(kind.delta_len(), c);
        let node = UserNode {
            f,
            mode,
            ranges,
            local,
            cols,
        };
        let id = g.push(Op::User(Box::new(node)), kind, inputs, None);
        drop(g);
        Ok(T::wrap(self, id))
    }

    /// Concatenates Scalars, Coordinates and Arrays into one Array.
    pub fn stack(&self, parts: &[&dyn VectorLike]) -> Result<Array, ExprError> {
        if parts.is_empty() {
            return Err(ExprError::Empty {
                what: "stack".into(),
            });
        }
        for p in parts {
            if !p.context().same_as(self) {
                return Err(ExprError::ForeignExpression {
                    what: "stack".into(),
                });
            }
        }
        let mut g = self.lock();
        let mut offsets = Vec::new();
        let mut n = 0;
        let ids: Vec<NodeId> = parts.iter().map(|p| p.node_id()).collect();
        for &i in &ids {
            offsets.push(n);
            n += g.kind(i).value_len();
        }
        let id = g.op(Op::Stack(offsets), Kind::Array(n), ids);
        drop(g);
        Ok(Array::wrap(self, id))
    }

    /// Turns a Scalar, Coordinate or Array expression into an SQP function of exactly the
    /// variables it depends on (tangent-space Jacobian); see [`GraphFunction::variables`].
    pub fn to_function(
        &self,
        expr: &dyn VectorLike,
        name: &str,
    ) -> Result<GraphFunction, ExprError> {
        if !expr.context().same_as(self) {
            return Err(ExprError::ForeignExpression {
                what: format!("function '{name}'"),
            });
        }
        Ok(GraphFunction::new(self, expr.node_id(), name))
    }

    /// Registers `lower ≤ expr ≤ upper` as a constraint of `builder`.
    pub fn add_constraint(
        &self,
        builder: &mut ProblemBuilder,
        expr: &dyn VectorLike,
        name: &str,
        lower: &[f64],
        upper: &[f64],
    ) -> Result<FunctionId, ExprError> {
        let f = self.to_function(expr, name)?;
        let vars = f.variables().to_vec();
        Ok(builder.add_constraint(f, &vars, lower, upper)?)
    }

    /// Registers a Scalar expression as a cost term of `builder`.
    pub fn add_cost(
        &self,
        builder: &mut ProblemBuilder,
        expr: &Scalar,
        name: &str,
    ) -> Result<FunctionId, ExprError> {
        let f = self.to_function(expr, name)?;
        let vars = f.variables().to_vec();
        Ok(builder.add_cost(f, &vars)?)
    }
}

fn classify(m: &ManifoldRef) -> VarKind {
    let (r, t, k) = (
        m.repr_size(),
        m.tangent_size(),
        m.tangent_constraint_count(),
    );
    let name = m.name();
    if r == t && k == 0 && name.starts_with("R^") {
        VarKind::Euclidean
    } else if name == "SO(3)" && r == 9 && t == 3 {
        VarKind::Rotation
    } else if name == "S^2" && r == 3 && t == 2 && k == 0 {
        VarKind::Sphere
    } else if name == make::pose().name() && r == 12 && t == 6 {
        VarKind::Pose
    } else {
        VarKind::Opaque
    }
}

/// A variable of the expression graph: one sub-manifold of the SQP problem, identified by
/// its [`VariableId`].
#[derive(Clone)]
pub struct Variable {
    ctx: Context,
    index: usize,
}

impl std::fmt::Debug for Variable {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Variable({}, {:?})", self.name(), self.id())
    }
}

impl Variable {
    pub(crate) fn from_index(ctx: &Context, index: usize) -> Self {
        Self {
            ctx: ctx.clone(),
            index,
        }
    }
    pub(crate) fn index(&self) -> usize {
        self.index
    }
    /// The problem variable it stands for.
    pub fn id(&self) -> VariableId {
        self.ctx.lock().vars[self.index].id
    }
    /// Its name.
    pub fn name(&self) -> String {
        self.ctx.lock().vars[self.index].name.clone()
    }
    /// Its manifold.
    pub fn manifold(&self) -> ManifoldRef {
        self.ctx.lock().vars[self.index].manifold.clone()
    }
    /// The graph it belongs to.
    pub fn context(&self) -> &Context {
        &self.ctx
    }
    /// Its current value (representation).
    pub fn value(&self) -> Vec<f64> {
        let g = self.ctx.lock();
        g.value(g.vars[self.index].node).to_vec()
    }
    /// Sets its current value (checked to be on the manifold, to 1e-6, then projected).
    pub fn set_value(&self, x: &[f64]) -> Result<(), ExprError> {
        let m = self.manifold();
        m.validate_point(x, 1e-6)
            .map_err(|source| ExprError::NotOnManifold {
                what: format!("value of variable '{}'", self.name()),
                source,
            })?;
        let mut p = vec![0.0; m.repr_size()];
        m.project(x, &mut p);
        self.ctx.lock().set_var(self.index, &p);
        Ok(())
    }

    fn typed<T: Expression>(&self, ok: bool) -> Result<T, ExprError> {
        let g = self.ctx.lock();
        let v = &g.vars[self.index];
        if !ok || v.kind == VarKind::Opaque {
            return Err(ExprError::WrongVariableType {
                variable: v.name.clone(),
                manifold: v.manifold.name(),
                requested: T::TYPE_NAME,
            });
        }
        let node = v.node;
        drop(g);
        Ok(T::wrap(&self.ctx, node))
    }
    fn vkind(&self) -> (VarKind, usize) {
        let g = self.ctx.lock();
        let v = &g.vars[self.index];
        (v.kind, v.manifold.repr_size())
    }
    /// The variable as a Scalar (R^1).
    pub fn as_scalar(&self) -> Result<Scalar, ExprError> {
        let (k, n) = self.vkind();
        self.typed(k == VarKind::Euclidean && n == 1)
    }
    /// The variable as a Coordinate (R^3, or a unit vector of S^2).
    pub fn as_coordinate(&self) -> Result<Coordinate, ExprError> {
        let (k, n) = self.vkind();
        self.typed((k == VarKind::Euclidean && n == 3) || k == VarKind::Sphere)
    }
    /// The variable as an Array (R^n).
    pub fn as_array(&self) -> Result<Array, ExprError> {
        let (k, _) = self.vkind();
        self.typed(k == VarKind::Euclidean)
    }
    /// The variable as a Rotation (SO(3)).
    pub fn as_rotation(&self) -> Result<Rotation, ExprError> {
        let (k, _) = self.vkind();
        self.typed(k == VarKind::Rotation)
    }
    /// The variable as a Transformation (R^3 × SO(3)).
    pub fn as_transformation(&self) -> Result<Transformation, ExprError> {
        let (k, _) = self.vkind();
        self.typed(k == VarKind::Pose)
    }
}

macro_rules! expr_type {
    ($(#[$doc:meta])* $name:ident, $tn:expr, $acc:expr) => {
        $(#[$doc])*
        #[derive(Clone)]
        pub struct $name {
            ctx: Context,
            id: NodeId,
        }
        impl AsNode for $name {
            fn node_id(&self) -> NodeId {
                self.id
            }
            fn context(&self) -> &Context {
                &self.ctx
            }
        }
        impl Expression for $name {
            const TYPE_NAME: &'static str = $tn;
            fn accepts(k: Kind) -> bool {
                let f: fn(Kind) -> bool = $acc;
                f(k)
            }
            fn wrap(ctx: &Context, id: NodeId) -> Self {
                Self { ctx: ctx.clone(), id }
            }
        }
        impl std::fmt::Debug for $name {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                write!(f, "{}({:?} = {:?})", $tn, self.id, self.raw_value())
            }
        }
        impl $name {
            /// The current value in the layout of [`Kind`] (evaluates the graph).
            pub fn raw_value(&self) -> Vec<f64> {
                self.ctx.lock().value_and_diff(self.id, None).0
            }
            /// The derivative with respect to the tangent coordinates of `v` at its current
            /// value, d e(v ⊕ z)/dz at z = 0 (rows: the delta of this type; zero if the
            /// expression does not depend on `v`). This is the `.diff(v)` of Sec. IV-A.
            pub fn diff(&self, v: &Variable) -> DMatrix<f64> {
                self.ctx.lock().value_and_diff(self.id, Some(v.index())).1
            }
            /// Whether the expression depends on no variable.
            pub fn is_constant(&self) -> bool {
                self.ctx.lock().is_constant(self.id)
            }
        }
    };
}

expr_type!(
    /// A real-valued expression.
    Scalar,
    "Scalar",
    |k| k == Kind::Scalar || k == Kind::Array(1)
);
expr_type!(
    /// An expression valued in R^3.
    Coordinate,
    "Coordinate",
    |k| k == Kind::Coordinate || k == Kind::Array(3)
);
expr_type!(
    /// An expression valued in SO(3) (3×3 rotation matrices).
    Rotation,
    "Rotation",
    |k| k == Kind::Rotation
);
expr_type!(
    /// An expression valued in the rigid transformations (isometries of R^3).
    Transformation,
    "Transformation",
    |k| k == Kind::Transformation
);
expr_type!(
    /// An expression valued in R^n, n fixed when it is created.
    Array,
    "Array",
    |k| k.is_vector_like()
);

impl VectorLike for Scalar {}
impl VectorLike for Coordinate {}
impl VectorLike for Array {}

fn same(a: &Context, b: &Context, what: &str) {
    assert!(
        a.same_as(b),
        "postura-expr: {what} between expressions of different graphs"
    );
}

pub(crate) fn unary<T: Expression>(a: &impl AsNode, op: Op, kind: Kind) -> T {
    let ctx = a.context();
    let id = ctx.lock().op(op, kind, vec![a.node_id()]);
    T::wrap(ctx, id)
}

pub(crate) fn binary<T: Expression>(
    a: &impl AsNode,
    b: &impl AsNode,
    op: Op,
    kind: Kind,
    what: &str,
) -> T {
    let ctx = a.context();
    same(ctx, b.context(), what);
    let id = ctx.lock().op(op, kind, vec![a.node_id(), b.node_id()]);
    T::wrap(ctx, id)
}

fn size_of(a: &impl AsNode) -> usize {
    a.context().lock().kind(a.node_id()).value_len()
}

fn check_sizes(a: &impl AsNode, b: &impl AsNode, what: &str) -> usize {
    let (na, nb) = (size_of(a), size_of(b));
    assert!(
        na == nb,
        "postura-expr: {what} of arrays of sizes {na} and {nb}"
    );
    na
}

macro_rules! binop {
    ($tr:ident, $m:ident, $l:ty, $r:ty, $out:ty, $f:expr) => {
        impl std::ops::$tr<&$r> for &$l {
            type Output = $out;
            fn $m(self, rhs: &$r) -> $out {
                let f: fn(&$l, &$r) -> $out = $f;
                f(self, rhs)
            }
        }
        impl std::ops::$tr<$r> for &$l {
            type Output = $out;
            fn $m(self, rhs: $r) -> $out {
                self.$m(&rhs)
            }
        }
        impl std::ops::$tr<&$r> for $l {
            type Output = $out;
            fn $m(self, rhs: &$r) -> $out {
                (&self).$m(rhs)
            }
        }
        impl std::ops::$tr<$r> for $l {
            type Output = $out;
            fn $m(self, rhs: $r) -> $out {
                (&self).$m(&rhs)
            }
        }
    };
}

macro_rules! vector_ops {
    ($t:ident, $kind:expr) => {
        binop!(Add, add, $t, $t, $t, |a, b| {
            let n = check_sizes(a, b, "addition");
            let k: fn(usize) -> Kind = $kind;
            binary(a, b, Op::Add, k(n), "addition")
        });
        binop!(Sub, sub, $t, $t, $t, |a, b| {
            let n = check_sizes(a, b, "subtraction");
            let k: fn(usize) -> Kind = $kind;
            binary(a, b, Op::Sub, k(n), "subtraction")
        });
        impl std::ops::Neg for &$t {
            type Output = $t;
            fn neg(self) -> $t {
                let k: fn(usize) -> Kind = $kind;
                unary(self, Op::Neg, k(size_of(self)))
            }
        }
        impl std::ops::Neg for $t {
            type Output = $t;
            fn neg(self) -> $t {
                -&self
            }
        }
        impl std::ops::Mul<f64> for &$t {
            type Output = $t;
            fn mul(self, s: f64) -> $t {
                let k: fn(usize) -> Kind = $kind;
                unary(self, Op::ScaleConst(s), k(size_of(self)))
            }
        }
        impl std::ops::Mul<f64> for $t {
            type Output = $t;
            fn mul(self, s: f64) -> $t {
                &self * s
            }
        }
        impl std::ops::Mul<&$t> for f64 {
            type Output = $t;
            fn mul(self, e: &$t) -> $t {
                e * self
            }
        }
        impl std::ops::Mul<$t> for f64 {
            type Output = $t;
            fn mul(self, e: $t) -> $t {
                &e * self
            }
        }
        binop!(Mul, mul, Scalar, $t, $t, |s, a| {
            let k: fn(usize) -> Kind = $kind;
            binary(s, a, Op::ScalarMul, k(size_of(a)), "scaling")
        });
        impl $t {
            /// Dot product (a Scalar).
            ///
            /// # Panics
            /// If the two expressions have different sizes or belong to different graphs.
            pub fn dot(&self, other: impl std::borrow::Borrow<$t>) -> Scalar {
                let other = other.borrow();
                check_sizes(self, other, "dot product");
                binary(self, other, Op::Dot, Kind::Scalar, "dot product")
            }
            /// Euclidean norm ‖a‖ (its derivative is taken as 0 at a = 0).
            pub fn norm(&self) -> Scalar {
                unary(self, Op::Norm, Kind::Scalar)
            }
            /// Squared Euclidean norm ‖a‖².
            pub fn squared_norm(&self) -> Scalar {
                unary(self, Op::SquaredNorm, Kind::Scalar)
            }
            /// Number of components.
            pub fn len(&self) -> usize {
                size_of(self)
            }
            /// Whether it has no component.
            pub fn is_empty(&self) -> bool {
                self.len() == 0
            }
            /// The i-th component, or `None` if out of range.
            pub fn element(&self, i: usize) -> Option<Scalar> {
                (i < self.len()).then(|| unary(self, Op::Slice(i), Kind::Scalar))
            }
        }
    };
}

vector_ops!(Scalar, |_| Kind::Scalar);
vector_ops!(Coordinate, |_| Kind::Coordinate);
vector_ops!(Array, Kind::Array);

impl Scalar {
    /// The current value.
    pub fn value(&self) -> f64 {
        self.raw_value()[0]
    }
    /// The Scalar as an Array of size 1.
    pub fn to_array(&self) -> Array {
        Array::wrap(&self.ctx, self.id)
    }
}

impl Coordinate {
    /// The current value.
    pub fn value(&self) -> Vector3<f64> {
        let v = self.raw_value();
        Vector3::new(v[0], v[1], v[2])
    }
    /// Cross product.
    ///
    /// # Panics
    /// If the two expressions belong to different graphs.
    pub fn cross(&self, other: impl std::borrow::Borrow<Coordinate>) -> Coordinate {
        binary(
            self,
            other.borrow(),
            Op::Cross,
            Kind::Coordinate,
            "cross product",
        )
    }
    /// The Coordinate as an Array of size 3.
    pub fn to_array(&self) -> Array {
        Array::wrap(&self.ctx, self.id)
    }
}

impl Array {
    /// The current value.
    pub fn value(&self) -> DVector<f64> {
        DVector::from_vec(self.raw_value())
    }
    /// Components [start, start + 3) as a Coordinate, or `None` if out of range.
    pub fn coordinate(&self, start: usize) -> Option<Coordinate> {
        (start + 3 <= self.len()).then(|| unary(self, Op::Slice(start), Kind::Coordinate))
    }
}

binop!(Mul, mul, Rotation, Rotation, Rotation, |a, b| binary(
    a,
    b,
    Op::RotCompose,
    Kind::Rotation,
    "rotation composition"
));
binop!(Mul, mul, Rotation, Coordinate, Coordinate, |a, b| binary(
    a,
    b,
    Op::RotApply,
    Kind::Coordinate,
    "rotation of a coordinate"
));

impl Rotation {
    /// The current value.
    pub fn value(&self) -> Matrix3<f64> {
        Matrix3::from_column_slice(&self.raw_value())
    }
    /// The inverse (transpose) Rᵀ.
    pub fn inverse(&self) -> Rotation {
        unary(self, Op::RotInverse, Kind::Rotation)
    }
    /// Rᵀ p, without forming Rᵀ.
    pub fn inverse_apply(&self, p: impl std::borrow::Borrow<Coordinate>) -> Coordinate {
        binary(
            self,
            p.borrow(),
            Op::RotInvApply,
            Kind::Coordinate,
            "inverse rotation",
        )
    }
}

binop!(
    Mul,
    mul,
    Transformation,
    Transformation,
    Transformation,
    |a, b| binary(
        a,
        b,
        Op::TfCompose,
        Kind::Transformation,
        "transformation composition"
    )
);
binop!(Mul, mul, Transformation, Coordinate, Coordinate, |a, b| {
    binary(
        a,
        b,
        Op::TfApply,
        Kind::Coordinate,
        "transformation of a point",
    )
});

impl Transformation {
    /// The current value as an isometry.
    pub fn value(&self) -> Isometry3<f64> {
        let v = self.raw_value();
        let r = Rotation3::from_matrix_unchecked(Matrix3::from_column_slice(&v[3..12]));
        Isometry3::from_parts(
            Translation3::new(v[0], v[1], v[2]),
            UnitQuaternion::from_rotation_matrix(&r),
        )
    }
    /// Builds T = (R, t).
    ///
    /// # Panics
    /// If the two expressions belong to different graphs.
    pub fn from_parts(r: &Rotation, t: &Coordinate) -> Transformation {
        binary(
            r,
            t,
            Op::TfFromParts,
            Kind::Transformation,
            "transformation from parts",
        )
    }
    /// The inverse T⁻¹ = (Rᵀ, −Rᵀt).
    pub fn inverse(&self) -> Transformation {
        unary(self, Op::TfInverse, Kind::Transformation)
    }
    /// The rotation part R.
    pub fn rotation(&self) -> Rotation {
        unary(self, Op::TfRotation, Kind::Rotation)
    }
    /// The translation part t.
    pub fn translation(&self) -> Coordinate {
        unary(self, Op::TfTranslation, Kind::Coordinate)
    }
    /// T⁻¹ p = Rᵀ(p − t), without forming T⁻¹.
    pub fn inverse_apply(&self, p: impl std::borrow::Borrow<Coordinate>) -> Coordinate {
        binary(
            self,
            p.borrow(),
            Op::TfInvApply,
            Kind::Coordinate,
            "inverse transformation",
        )
    }
    /// R v (a free vector: the translation does not act).
    pub fn rotate(&self, v: impl std::borrow::Borrow<Coordinate>) -> Coordinate {
        binary(
            self,
            v.borrow(),
            Op::TfRotate,
            Kind::Coordinate,
            "rotation of a vector",
        )
    }
    /// Rᵀ v.
    pub fn inverse_rotate(&self, v: impl std::borrow::Borrow<Coordinate>) -> Coordinate {
        binary(
            self,
            v.borrow(),
            Op::TfInvRotate,
            Kind::Coordinate,
            "inverse rotation",
        )
    }
}
