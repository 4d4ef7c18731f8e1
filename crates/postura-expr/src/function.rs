//! User function nodes (the "Function class" of Sec. IV-A, e.g. a robot body pose
//! q ↦ T_i(q) or joint torques) and the conversion of expressions into SQP functions
//! (the automatic mapping of Sec. IV-B).

use crate::expr::{Context, Variable};
use crate::graph::{Kind, NodeId};
use crate::tape::Tape;
use nalgebra::DMatrixViewMut;
use postura_sqp::{Args, Function, JacobianSpace, VariableId};

/// A custom expression node: a smooth map from its inputs to a value of a given [`Kind`].
///
/// `evaluate` receives the input values (in the layouts of [`Kind`]: a Transformation is
/// [t, vec(R)], a Rotation vec(R), column-major) and writes the output value and, when
/// asked, its Jacobian: one row per output *delta* coordinate (1 for a Scalar, 3 for a
/// Coordinate or a Rotation, 6 = (dt, w) for a Transformation, n for an Array; for
/// rotations, w is the spatial angular velocity, dR = \[w\]× R) and, per input in order,
/// either the input's delta columns ([`InputMode::Delta`]) or the input variable's
/// tangent columns ([`InputMode::VariableTangent`]). The Jacobian is zeroed before the
/// call. `evaluate` must not allocate in steady state.
pub trait ExprFunction: Send {
    /// A name for error messages.
    fn name(&self) -> &str;
    /// The kind of the output value.
    fn output_kind(&self) -> Kind;
    /// Writes the value and, if `jacobian` is given, the Jacobian.
    fn evaluate(
        &mut self,
        inputs: Args<'_>,
        value: &mut [f64],
        jacobian: Option<DMatrixViewMut<'_, f64>>,
    );
}

/// The columns in which an [`ExprFunction`] writes its Jacobian, per input.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum InputMode {
    /// Inputs are expressions; columns are their deltas (chain rule applied by the graph).
    Delta,
    /// Inputs are variables; columns are their tangent coordinates, d f(x ⊕ z)/dz at
    /// z = 0, as robot kinematics gives them (the SQP's [`JacobianSpace::Tangent`]).
    VariableTangent,
}

/// A Scalar, Coordinate or Array expression seen as an SQP cost or constraint function of
/// exactly the variables it depends on. Built by [`Context::to_function`].
///
/// Each function is compiled, once, into a flat tape of fixed-size kernels with its own
/// workspace (no allocation per iterate). Several functions made from one [`Context`]
/// share its user function nodes on variables (e.g. a robot body pose T_i(q)): those
/// are evaluated once per iterate for all of them (cached until a variable value
/// changes); the cheap geometric operations are recomputed by each function.
///
/// Evaluating a function that contains user function nodes sets the graph's values of its
/// variables (the cache is keyed on them) under the graph's lock; a function made only of
/// geometric operations is evaluated from its arguments alone, without locking the graph
/// (so such functions evaluate in parallel) and leaves the graph's values as they are. To
/// inspect expressions at a point (e.g. a solution), set it with [`Variable::set_value`].
pub struct GraphFunction {
    ctx: Context,
    name: String,
    rows: usize,
    /// Graph variable indices, in argument order.
    vars: Vec<usize>,
    /// Problem variable ids, in argument order.
    ids: Vec<VariableId>,
    tape: Tape,
    /// Whether the tape evaluates user function nodes (then it runs under the graph lock).
    user: bool,
    linear: bool,
}

impl GraphFunction {
    pub(crate) fn new(ctx: &Context, out: NodeId, name: &str) -> Self {
        let g = ctx.lock();
        let node = &g.nodes[out.0];
        let vars = node.deps.clone();
        let ids = vars.iter().map(|&v| g.vars[v].id).collect();
        let tape = Tape::compile(&g, out);
        let rows = node.drows;
        drop(g);
        Self {
            ctx: ctx.clone(),
            name: name.to_string(),
            rows,
            vars,
            ids,
            user: tape.has_user(),
            tape,
            linear: false,
        }
    }

    /// The problem variables this function takes, in argument order.
    pub fn variables(&self) -> &[VariableId] {
        &self.ids
    }

    /// Number of instructions executed per iterate: constants are folded away, parts of
    /// transformations and slices are views, stack parts are computed in place, and
    /// consecutive fused dot products on one pose are one instruction.
    pub fn evaluated_nodes(&self) -> usize {
        self.tape.len()
    }

    /// Declares the function affine (the SQP then skips its Hessian); only meaningful
    /// when it really is affine in Euclidean variables.
    pub fn set_linear(&mut self, linear: bool) {
        self.linear = linear;
    }

    /// Graph-side view of the arguments (graph variables), for tests.
    pub fn graph_variables(&self) -> Vec<Variable> {
        self.vars
            .iter()
            .map(|&v| Variable::from_index(&self.ctx, v))
            .collect()
    }
}

impl Function for GraphFunction {
    fn name(&self) -> &str {
        &self.name
    }
    fn output_size(&self) -> usize {
        self.rows
    }
    fn jacobian_space(&self) -> JacobianSpace {
        JacobianSpace::Tangent
    }
    fn is_linear(&self) -> bool {
        self.linear
    }
    fn evaluate(
        &mut self,
        args: Args<'_>,
        value: &mut [f64],
        jacobian: Option<DMatrixViewMut<'_, f64>>,
    ) {
        if self.user {
            // The user nodes' shared cache is keyed on the graph's variable values.
            let mut g = self.ctx.lock();
            for (k, &v) in self.vars.iter().enumerate() {
                g.set_var(v, args.get(k));
            }
            self.tape.run_args(Some(&mut g), &args, jacobian);
        } else {
            // Only geometry: evaluated from the arguments alone, without the graph.
            self.tape.run_args(None, &args, jacobian);
        }
        debug_assert_eq!(value.len(), self.rows);
        for (d, v) in value.iter_mut().zip(self.tape.value()) {
            *d = *v;
        }
    }
}
