//! The problem interface (paper eq. 11) and the automatic mapping of Sec. IV-B.
//!
//! A [`Function`] is written on the few variables (sub-manifolds) it uses, in their
//! representation spaces (or directly in their tangent spaces), and never sees global
//! indices. The [`ProblemBuilder`] registers variables and functions; [`ProblemBuilder::build`]
//! forms the product manifold M = M_1 × M_2 × ... of all variables (eq. 24) and plugs
//! every function into it (Fig. 6): the solver then sees f ∘ π_I on the whole of E.

use crate::error::ProblemError;
use nalgebra::{DMatrix, DMatrixViewMut};
use postura_manifold::{CartesianProduct, CheckedManifold, Manifold, ManifoldRef};
use std::ops::Range;
use std::sync::Arc;

/// Identifies a variable of a problem: one sub-manifold of the product manifold.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct VariableId(pub usize);

/// Identifies a registered cost or constraint function.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum FunctionId {
    /// The i-th cost term.
    Cost(usize),
    /// The i-th constraint block.
    Constraint(usize),
}

/// The space in which a function writes its Jacobian columns for each argument.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum JacobianSpace {
    /// Columns are derivatives with respect to the representation coordinates
    /// (`repr_size` columns per argument); the solver maps them to the tangent space by
    /// the retraction Jacobian at z = 0 (eq. 15).
    #[default]
    Representation,
    /// Columns are derivatives along the tangent coordinates (`tangent_size` columns per
    /// argument), i.e. d f(x ⊕ z)/dz at z = 0: for functions that know their tangent
    /// Jacobian cheaply (robot kinematics).
    Tangent,
}

/// The arguments of a function: one borrowed representation slice per variable, in the
/// order given at registration. Built by the solver without copying or allocating.
#[derive(Clone, Copy, Debug)]
pub struct Args<'a> {
    x: &'a [f64],
    ranges: &'a [Range<usize>],
}

impl<'a> Args<'a> {
    /// Arguments made of `ranges` of the buffer `x`.
    pub fn new(x: &'a [f64], ranges: &'a [Range<usize>]) -> Self {
        Self { x, ranges }
    }
    /// Number of arguments.
    pub fn len(&self) -> usize {
        self.ranges.len()
    }
    /// True when the function takes no argument.
    pub fn is_empty(&self) -> bool {
        self.ranges.is_empty()
    }
    /// The i-th argument's representation.
    pub fn get(&self, i: usize) -> &'a [f64] {
        &self.x[self.ranges[i].clone()]
    }
}

impl<'a> std::ops::Index<usize> for Args<'a> {
    type Output = [f64];
    fn index(&self, i: usize) -> &[f64] {
        self.get(i)
    }
}

/// Owned argument storage, to call a [`Function`] outside a solver (tests, checks).
#[derive(Clone, Debug, Default)]
pub struct OwnedArgs {
    data: Vec<f64>,
    ranges: Vec<Range<usize>>,
}

impl OwnedArgs {
    /// Concatenates the given argument values.
    pub fn new(values: &[&[f64]]) -> Self {
        let mut data = Vec::new();
        let mut ranges = Vec::new();
        for v in values {
            ranges.push(data.len()..data.len() + v.len());
            data.extend_from_slice(v);
        }
        Self { data, ranges }
    }
    /// Borrowed view for [`Function::evaluate`].
    pub fn args(&self) -> Args<'_> {
        Args::new(&self.data, &self.ranges)
    }
    /// Mutable access to the i-th argument.
    pub fn get_mut(&mut self, i: usize) -> &mut [f64] {
        &mut self.data[self.ranges[i].clone()]
    }
}

/// Sets every entry of a Jacobian view to zero, one contiguous column at a time (a view's
/// columns are contiguous; nalgebra's `fill` walks the entries one by one, several times
/// slower). For [`Function::evaluate`] implementations that write a few entries only.
pub fn zero_jacobian(j: &mut DMatrixViewMut<'_, f64>) {
    for c in 0..j.ncols() {
        j.column_mut(c).as_mut_slice().fill(0.0);
    }
}

/// A vector function of a few variables: a cost term (output size 1) or a constraint block.
///
/// Implementations are written on their own variables only; the automatic mapping plugs
/// them into the problem. `evaluate` must not allocate in steady state if the solve is to
/// be allocation-free (keep scratch in `self`).
pub trait Function: Send {
    /// A name used in logs and error messages (e.g. `"left foot planar contact"`).
    fn name(&self) -> &str;
    /// Number of outputs.
    fn output_size(&self) -> usize;
    /// Where the Jacobian columns live (default: representation space).
    fn jacobian_space(&self) -> JacobianSpace {
        JacobianSpace::Representation
    }
    /// True if the function is affine in the representation coordinates *and* all its
    /// arguments are Euclidean: its linearization is then exact and it brings no Hessian.
    fn is_linear(&self) -> bool {
        false
    }
    /// Writes the value (`output_size` numbers) and, when `jacobian` is given, the Jacobian:
    /// `output_size` rows and, for each argument in order, `repr_size` (or `tangent_size`
    /// with [`JacobianSpace::Tangent`]) columns.
    fn evaluate(
        &mut self,
        args: Args<'_>,
        value: &mut [f64],
        jacobian: Option<DMatrixViewMut<'_, f64>>,
    );
}

/// A registered variable.
#[derive(Debug, Clone)]
pub struct Variable {
    /// Name (for logs and errors).
    pub name: String,
    /// Its manifold.
    pub manifold: ManifoldRef,
    /// Initial value (representation).
    pub initial: Vec<f64>,
    /// Optional simple bounds on the representation (R^n variables only).
    pub bounds: Option<(Vec<f64>, Vec<f64>)>,
    /// Typical step per tangent coordinate (z_t of Sec. III-B); the manifold's default if `None`.
    pub typical_step: Option<Vec<f64>>,
    /// Relative initial curvature per tangent coordinate (1 if `None`): the quasi-Newton
    /// approximations start at `initial_hessian_scale · diag(curvature)` (Sec. III-D).
    pub initial_curvature: Option<Vec<f64>>,
}

pub(crate) struct Term {
    pub(crate) function: Box<dyn Function>,
    pub(crate) args: Vec<VariableId>,
    /// Ranges of the arguments in the global representation.
    pub(crate) repr_ranges: Vec<Range<usize>>,
    /// Ranges of the arguments in the global tangent vector.
    pub(crate) tangent_ranges: Vec<Range<usize>>,
    /// Rows of this term in the global constraint vector (empty for costs).
    pub(crate) rows: Range<usize>,
    /// Column offsets of each argument's block in the local Jacobian.
    pub(crate) local_cols: Vec<Range<usize>>,
    /// Local Jacobian buffer (output × Σ argument sizes).
    pub(crate) local_jac: DMatrix<f64>,
    /// Local tangent Jacobian (output × Σ tangent sizes), for the individual Hessians.
    pub(crate) local_tangent_cols: Vec<Range<usize>>,
    pub(crate) value: Vec<f64>,
    /// Scratch: a cost term's gradient in its local tangent coordinates.
    pub(crate) tangent_row: Vec<f64>,
    pub(crate) space: JacobianSpace,
    pub(crate) linear: bool,
}

/// A constraint as registered: function, arguments, lower and upper bounds.
type PendingConstraint = (Box<dyn Function>, Vec<VariableId>, Vec<f64>, Vec<f64>);

/// Registers variables, costs and constraints (Sec. IV-C), then builds a [`Problem`].
#[derive(Default)]
pub struct ProblemBuilder {
    variables: Vec<Variable>,
    costs: Vec<(Box<dyn Function>, Vec<VariableId>)>,
    constraints: Vec<PendingConstraint>,
}

impl ProblemBuilder {
    /// An empty problem.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a variable on `manifold` with the given initial value (checked to be on it).
    pub fn add_variable(
        &mut self,
        name: &str,
        manifold: ManifoldRef,
        initial: &[f64],
    ) -> Result<VariableId, ProblemError> {
        manifold
            .validate_point(initial, 1e-6)
            .map_err(|source| ProblemError::BadInitialValue {
                variable: name.to_string(),
                source,
            })?;
        let mut x = vec![0.0; manifold.repr_size()];
        // Re-project so that the iterates start exactly on M.
        manifold.project(initial, &mut x);
        self.variables.push(Variable {
            name: name.to_string(),
            manifold,
            initial: x,
            bounds: None,
            typical_step: None,
            initial_curvature: None,
        });
        Ok(VariableId(self.variables.len() - 1))
    }

    /// Sets simple bounds lower ≤ x ≤ upper on a Euclidean variable (±∞ allowed). They are
    /// enforced exactly at every iterate as bounds of the QP step; the initial value is
    /// clamped into them.
    pub fn set_bounds(
        &mut self,
        v: VariableId,
        lower: &[f64],
        upper: &[f64],
    ) -> Result<(), ProblemError> {
        let var = self.var_mut(v)?;
        let n = var.manifold.repr_size();
        if var.manifold.tangent_size() != n || var.manifold.tangent_constraint_count() != 0 {
            return Err(ProblemError::BoundsOnNonEuclidean {
                variable: var.name.clone(),
                manifold: var.manifold.name(),
            });
        }
        check_bounds(&var.name, "variable bounds", n, lower, upper)?;
        for (i, x) in var.initial.iter_mut().enumerate() {
            *x = x.clamp(lower[i], upper[i]);
        }
        var.bounds = Some((lower.to_vec(), upper.to_vec()));
        Ok(())
    }

    /// Overrides the typical step z_t of a variable (one number per tangent coordinate).
    pub fn set_typical_step(&mut self, v: VariableId, steps: &[f64]) -> Result<(), ProblemError> {
        let var = self.var_mut(v)?;
        check_per_tangent(var, "typical step", steps)?;
        var.typical_step = Some(steps.to_vec());
        Ok(())
    }

    /// Sets the relative initial curvature of a variable (one positive number per tangent
    /// coordinate, default 1): the quasi-Newton approximations of Sec. III-D start at
    /// `SqpSettings::initial_hessian_scale · diag(curvature)` instead of a multiple of the
    /// identity. Useful when the Lagrangian's curvature differs by orders of magnitude
    /// between variables, e.g. contact forces that the constraints enter linearly and a
    /// small cost weighs: starting them at unit curvature makes BFGS spend many
    /// iterations learning that their steps may be long.
    pub fn set_initial_curvature(
        &mut self,
        v: VariableId,
        curvature: &[f64],
    ) -> Result<(), ProblemError> {
        let var = self.var_mut(v)?;
        check_per_tangent(var, "initial curvature", curvature)?;
        var.initial_curvature = Some(curvature.to_vec());
        Ok(())
    }

    /// Sets the initial value of a variable (checked to be on its manifold).
    pub fn set_initial(&mut self, v: VariableId, value: &[f64]) -> Result<(), ProblemError> {
        let var = self.var_mut(v)?;
        var.manifold.validate_point(value, 1e-6).map_err(|source| {
            ProblemError::BadInitialValue {
                variable: var.name.clone(),
                source,
            }
        })?;
        let m = Arc::clone(&var.manifold);
        m.project(value, &mut var.initial);
        if let Some((lo, hi)) = &var.bounds {
            for (i, x) in var.initial.iter_mut().enumerate() {
                *x = x.clamp(lo[i], hi[i]);
            }
        }
        Ok(())
    }

    /// Adds a cost term (a function with one output); the cost is the sum of the terms.
    pub fn add_cost(
        &mut self,
        f: impl Function + 'static,
        args: &[VariableId],
    ) -> Result<FunctionId, ProblemError> {
        self.add_cost_boxed(Box::new(f), args)
    }

    /// [`ProblemBuilder::add_cost`] for a boxed function.
    pub fn add_cost_boxed(
        &mut self,
        f: Box<dyn Function>,
        args: &[VariableId],
    ) -> Result<FunctionId, ProblemError> {
        if f.output_size() != 1 {
            return Err(ProblemError::BadSize {
                what: format!("output of cost '{}'", f.name()),
                expected: 1,
                got: f.output_size(),
            });
        }
        self.check_args(f.name(), args)?;
        self.costs.push((f, args.to_vec()));
        Ok(FunctionId::Cost(self.costs.len() - 1))
    }

    /// Adds a constraint block lower ≤ f(args) ≤ upper (±∞ allowed, lower = upper for equalities).
    pub fn add_constraint(
        &mut self,
        f: impl Function + 'static,
        args: &[VariableId],
        lower: &[f64],
        upper: &[f64],
    ) -> Result<FunctionId, ProblemError> {
        self.add_constraint_boxed(Box::new(f), args, lower, upper)
    }

    /// [`ProblemBuilder::add_constraint`] for a boxed function.
    pub fn add_constraint_boxed(
        &mut self,
        f: Box<dyn Function>,
        args: &[VariableId],
        lower: &[f64],
        upper: &[f64],
    ) -> Result<FunctionId, ProblemError> {
        self.check_args(f.name(), args)?;
        check_bounds(f.name(), "constraint bounds", f.output_size(), lower, upper)?;
        self.constraints
            .push((f, args.to_vec(), lower.to_vec(), upper.to_vec()));
        Ok(FunctionId::Constraint(self.constraints.len() - 1))
    }

    /// The registered variables.
    pub fn variables(&self) -> &[Variable] {
        &self.variables
    }

    fn var_mut(&mut self, v: VariableId) -> Result<&mut Variable, ProblemError> {
        let n = self.variables.len();
        self.variables
            .get_mut(v.0)
            .ok_or(ProblemError::UnknownVariable { id: v.0, count: n })
    }

    fn check_args(&self, name: &str, args: &[VariableId]) -> Result<(), ProblemError> {
        for (k, a) in args.iter().enumerate() {
            if a.0 >= self.variables.len() {
                return Err(ProblemError::UnknownVariable {
                    id: a.0,
                    count: self.variables.len(),
                });
            }
            if args[..k].contains(a) {
                return Err(ProblemError::DuplicateArgument {
                    function: name.to_string(),
                    variable: self.variables[a.0].name.clone(),
                });
            }
        }
        Ok(())
    }

    /// Forms the product manifold of all variables and plugs every function into it.
    pub fn build(self) -> Result<Problem, ProblemError> {
        let parts: Vec<ManifoldRef> = self
            .variables
            .iter()
            .map(|v| Arc::clone(&v.manifold))
            .collect();
        let manifold = CartesianProduct::new(parts);
        let mut x0 = Vec::with_capacity(manifold.repr_size());
        for v in &self.variables {
            x0.extend_from_slice(&v.initial);
        }
        let make_term = |f: Box<dyn Function>, args: Vec<VariableId>, rows: Range<usize>| {
            let space = f.jacobian_space();
            let mut local_cols = Vec::new();
            let mut local_tangent_cols = Vec::new();
            let (mut c, mut ct) = (0, 0);
            let mut repr_ranges = Vec::new();
            let mut tangent_ranges = Vec::new();
            for a in &args {
                let m = &self.variables[a.0].manifold;
                let w = match space {
                    JacobianSpace::Representation => m.repr_size(),
                    JacobianSpace::Tangent => m.tangent_size(),
                };
                local_cols.push(c..c + w);
                c += w;
                local_tangent_cols.push(ct..ct + m.tangent_size());
                ct += m.tangent_size();
                repr_ranges.push(manifold.repr_range(a.0));
                tangent_ranges.push(manifold.tangent_range(a.0));
            }
            let out = f.output_size();
            let linear = f.is_linear()
                && args.iter().all(|a| {
                    let m = &self.variables[a.0].manifold;
                    m.repr_size() == m.tangent_size() && m.tangent_constraint_count() == 0
                });
            Term {
                space,
                linear,
                function: f,
                args,
                repr_ranges,
                tangent_ranges,
                rows,
                local_cols,
                local_tangent_cols,
                local_jac: DMatrix::zeros(out, c),
                value: vec![0.0; out],
                tangent_row: vec![0.0; ct],
            }
        };
        let costs: Vec<Term> = self
            .costs
            .into_iter()
            .map(|(f, args)| make_term(f, args, 0..0))
            .collect();
        let mut lower = Vec::new();
        let mut upper = Vec::new();
        let mut constraints = Vec::new();
        for (f, args, l, u) in self.constraints {
            let r0 = lower.len();
            lower.extend_from_slice(&l);
            upper.extend_from_slice(&u);
            constraints.push(make_term(f, args, r0..lower.len()));
        }
        let n = manifold.tangent_size();
        let mut step_lower = vec![f64::NEG_INFINITY; manifold.repr_size()];
        let mut step_upper = vec![f64::INFINITY; manifold.repr_size()];
        let mut typical = vec![1.0; n];
        manifold.typical_step(&mut typical);
        let mut curvature = vec![1.0; n];
        let mut has_bounds = false;
        for (i, v) in self.variables.iter().enumerate() {
            if let Some((lo, hi)) = &v.bounds {
                let r = manifold.repr_range(i);
                step_lower[r.clone()].copy_from_slice(lo);
                step_upper[r].copy_from_slice(hi);
                has_bounds = true;
            }
            if let Some(t) = &v.typical_step {
                typical[manifold.tangent_range(i)].copy_from_slice(t);
            }
            if let Some(c) = &v.initial_curvature {
                curvature[manifold.tangent_range(i)].copy_from_slice(c);
            }
        }
        Ok(Problem {
            variables: self.variables,
            manifold,
            x0,
            costs,
            constraints,
            lower,
            upper,
            var_lower: step_lower,
            var_upper: step_upper,
            has_bounds,
            typical_step: typical,
            initial_curvature: curvature,
            jacobian_finite: true,
        })
    }
}

fn check_bounds(
    name: &str,
    what: &str,
    n: usize,
    lower: &[f64],
    upper: &[f64],
) -> Result<(), ProblemError> {
    for (w, b) in [("lower", lower), ("upper", upper)] {
        if b.len() != n {
            return Err(ProblemError::BadSize {
                what: format!("{w} {what} of '{name}'"),
                expected: n,
                got: b.len(),
            });
        }
        if let Some(i) = b.iter().position(|v| v.is_nan()) {
            return Err(ProblemError::BadValue {
                what: format!("{w} {what} of '{name}'"),
                index: i,
                reason: "NaN".into(),
            });
        }
    }
    if let Some(i) = (0..n).find(|&i| lower[i] > upper[i]) {
        return Err(ProblemError::InconsistentBounds {
            what: format!("{what} of '{name}'"),
            index: i,
            lower: lower[i],
            upper: upper[i],
        });
    }
    Ok(())
}

/// A built problem: min Σ costs subject to lower ≤ c(x) ≤ upper on the product manifold.
pub struct Problem {
    pub(crate) variables: Vec<Variable>,
    pub(crate) manifold: CartesianProduct,
    pub(crate) x0: Vec<f64>,
    pub(crate) costs: Vec<Term>,
    pub(crate) constraints: Vec<Term>,
    pub(crate) lower: Vec<f64>,
    pub(crate) upper: Vec<f64>,
    pub(crate) var_lower: Vec<f64>,
    pub(crate) var_upper: Vec<f64>,
    pub(crate) has_bounds: bool,
    pub(crate) typical_step: Vec<f64>,
    pub(crate) initial_curvature: Vec<f64>,
    /// Whether every Jacobian block the last [`Problem::evaluate_all`] wrote is finite (the
    /// rest of the matrix is zero): a check over the non-zeros instead of the whole matrix.
    pub(crate) jacobian_finite: bool,
}

impl std::fmt::Debug for Problem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Problem")
            .field("manifold", &self.manifold.name())
            .field("costs", &self.costs.len())
            .field("constraint_rows", &self.lower.len())
            .finish()
    }
}

impl Problem {
    /// The product manifold of all variables (eq. 24).
    pub fn manifold(&self) -> &CartesianProduct {
        &self.manifold
    }
    /// The registered variables.
    pub fn variables(&self) -> &[Variable] {
        &self.variables
    }
    /// The initial point (concatenated representations).
    pub fn initial_point(&self) -> &[f64] {
        &self.x0
    }
    /// Replaces the initial point (checked: size, membership, clamped into bounds).
    pub fn set_initial_point(&mut self, x: &[f64]) -> Result<(), ProblemError> {
        self.manifold
            .validate_point(x, 1e-6)
            .map_err(|source| ProblemError::BadInitialValue {
                variable: "(whole problem)".into(),
                source,
            })?;
        self.manifold.project(x, &mut self.x0);
        for i in 0..self.x0.len() {
            self.x0[i] = self.x0[i].clamp(self.var_lower[i], self.var_upper[i]);
        }
        Ok(())
    }
    /// Sets the initial value of one variable.
    pub fn set_variable_initial(
        &mut self,
        v: VariableId,
        value: &[f64],
    ) -> Result<(), ProblemError> {
        let var = self
            .variables
            .get(v.0)
            .ok_or(ProblemError::UnknownVariable {
                id: v.0,
                count: self.variables.len(),
            })?;
        var.manifold.validate_point(value, 1e-6).map_err(|source| {
            ProblemError::BadInitialValue {
                variable: var.name.clone(),
                source,
            }
        })?;
        let r = self.manifold.repr_range(v.0);
        var.manifold.project(value, &mut self.x0[r.clone()]);
        for i in r {
            self.x0[i] = self.x0[i].clamp(self.var_lower[i], self.var_upper[i]);
        }
        Ok(())
    }
    /// The value of variable `v` inside a full point `x`.
    pub fn variable_value<'a>(&self, x: &'a [f64], v: VariableId) -> &'a [f64] {
        self.manifold.sub_point(x, v.0)
    }
    /// Number of constraint rows m.
    pub fn constraint_rows(&self) -> usize {
        self.lower.len()
    }
    /// Lower bounds of the constraint rows.
    pub fn lower(&self) -> &[f64] {
        &self.lower
    }
    /// Upper bounds of the constraint rows.
    pub fn upper(&self) -> &[f64] {
        &self.upper
    }
    /// The rows of a constraint block.
    pub fn rows_of(&self, id: FunctionId) -> Option<Range<usize>> {
        match id {
            FunctionId::Constraint(i) => self.constraints.get(i).map(|t| t.rows.clone()),
            FunctionId::Cost(_) => None,
        }
    }
    /// Name of the constraint block that owns row `row`.
    pub fn constraint_name_of_row(&self, row: usize) -> Option<&str> {
        self.constraints
            .iter()
            .find(|t| t.rows.contains(&row))
            .map(|t| t.function.name())
    }
    /// Names of the constraint blocks, in order, with their rows.
    pub fn constraint_blocks(&self) -> Vec<(String, Range<usize>)> {
        self.constraints
            .iter()
            .map(|t| (t.function.name().to_string(), t.rows.clone()))
            .collect()
    }
    /// Typical step z_t per tangent coordinate.
    pub fn typical_step(&self) -> &[f64] {
        &self.typical_step
    }
    /// Relative initial curvature per tangent coordinate
    /// ([`ProblemBuilder::set_initial_curvature`]; 1 by default).
    pub fn initial_curvature(&self) -> &[f64] {
        &self.initial_curvature
    }

    /// Evaluates the cost and the constraint values at `x`: returns f and writes c.
    pub fn evaluate_values(&mut self, x: &[f64], c: &mut [f64]) -> f64 {
        let mut f = 0.0;
        for t in &mut self.costs {
            t.function
                .evaluate(Args::new(x, &t.repr_ranges), &mut t.value, None);
            f += t.value[0];
        }
        for t in &mut self.constraints {
            t.function
                .evaluate(Args::new(x, &t.repr_ranges), &mut c[t.rows.clone()], None);
        }
        f
    }

    /// Evaluates f, its tangent gradient, c and its tangent Jacobian at `x` (eq. 15).
    /// `grad` has `tangent_size` entries, `jac` is m × `tangent_size`. Also keeps each cost
    /// term's gradient for individual Hessian updates (see [`Problem::cost_term_count`]).
    pub fn evaluate_all(
        &mut self,
        x: &[f64],
        c: &mut [f64],
        grad: &mut [f64],
        jac: &mut DMatrix<f64>,
        cost_grads: Option<&mut DMatrix<f64>>,
    ) -> f64 {
        self.evaluate_all_into(x, c, grad, jac, cost_grads, true)
    }

    /// [`Problem::evaluate_all`]; with `zero_jacobian == false` the entries of `jac` outside
    /// the blocks the terms write are left as they are: for the solver's own buffers, zeroed
    /// once per solve and written by this function only (and by block-diagonal transports,
    /// which keep zero blocks zero), which saves a memset of m × n per evaluation.
    pub(crate) fn evaluate_all_into(
        &mut self,
        x: &[f64],
        c: &mut [f64],
        grad: &mut [f64],
        jac: &mut DMatrix<f64>,
        cost_grads: Option<&mut DMatrix<f64>>,
        zero_jacobian: bool,
    ) -> f64 {
        let manifold = &self.manifold;
        let mut f = 0.0;
        grad.fill(0.0);
        let mut cost_grads = cost_grads;
        if let Some(g) = cost_grads.as_deref_mut() {
            g.fill(0.0);
        }
        for (k, t) in self.costs.iter_mut().enumerate() {
            t.function.evaluate(
                Args::new(x, &t.repr_ranges),
                &mut t.value,
                Some(t.local_jac.as_view_mut()),
            );
            f += t.value[0];
            for (a, arg) in t.args.iter().enumerate() {
                let lc = t.local_cols[a].clone();
                let lt = t.local_tangent_cols[a].clone();
                let row = nalgebra::DMatrixViewMut::from_slice(
                    &mut t.tangent_row[lt.clone()],
                    1,
                    lt.len(),
                );
                write_mapped(
                    manifold.part(arg.0).as_ref(),
                    manifold.sub_point(x, arg.0),
                    t.space,
                    t.local_jac.columns(lc.start, lc.len()),
                    row,
                );
                // Several cost terms may share a variable: accumulate.
                for (g, v) in grad[t.tangent_ranges[a].clone()]
                    .iter_mut()
                    .zip(&t.tangent_row[lt.clone()])
                {
                    *g += v;
                }
                if let Some(cg) = cost_grads.as_deref_mut() {
                    for (i, v) in t.tangent_ranges[a].clone().zip(&t.tangent_row[lt]) {
                        cg[(i, k)] = *v;
                    }
                }
            }
        }
        // As one memset: nalgebra's `fill` walks the entries one by one (10% of a
        // cube-stacking solve at n = 7 went there).
        if zero_jacobian {
            jac.as_mut_slice().fill(0.0);
        }
        let mut finite = true;
        for t in &mut self.constraints {
            t.function.evaluate(
                Args::new(x, &t.repr_ranges),
                &mut c[t.rows.clone()],
                Some(t.local_jac.as_view_mut()),
            );
            for (a, arg) in t.args.iter().enumerate() {
                let tr = t.tangent_ranges[a].clone();
                let lc = t.local_cols[a].clone();
                // Each (rows, variable) block belongs to one term and one argument.
                let out = jac.view_mut((t.rows.start, tr.start), (t.rows.len(), tr.len()));
                write_mapped(
                    manifold.part(arg.0).as_ref(),
                    manifold.sub_point(x, arg.0),
                    t.space,
                    t.local_jac.columns(lc.start, lc.len()),
                    out,
                );
                let block = jac.view((t.rows.start, tr.start), (t.rows.len(), tr.len()));
                for c in 0..block.ncols() {
                    let col = block.column(c);
                    finite &= col.as_slice().iter().fold(true, |a, v| a & v.is_finite());
                }
            }
        }
        self.jacobian_finite = finite;
        f
    }

    /// Number of cost terms.
    pub fn cost_term_count(&self) -> usize {
        self.costs.len()
    }

    /// Number of constraint blocks.
    pub fn constraint_block_count(&self) -> usize {
        self.constraints.len()
    }

    /// Whether the constraint row belongs to a linear block (exact linearization, no Hessian).
    pub(crate) fn linear_rows(&self) -> Vec<bool> {
        let mut v = vec![false; self.lower.len()];
        for t in &self.constraints {
            for r in t.rows.clone() {
                v[r] = t.linear;
            }
        }
        v
    }

    /// Simple bounds on the representation of Euclidean variables (±∞ elsewhere).
    pub(crate) fn variable_bounds(&self) -> (&[f64], &[f64], bool) {
        (&self.var_lower, &self.var_upper, self.has_bounds)
    }
}

/// Writes a local Jacobian block mapped to the tangent space (eq. 15) into `out`.
fn write_mapped(
    m: &dyn Manifold,
    x: &[f64],
    space: JacobianSpace,
    block: nalgebra::DMatrixView<'_, f64>,
    mut out: DMatrixViewMut<'_, f64>,
) {
    match space {
        JacobianSpace::Tangent => out.copy_from(&block),
        JacobianSpace::Representation => m.apply_retraction_jacobian(x, block, out),
    }
}

/// Checks a per-tangent-coordinate setting of `var`: one finite positive number per
/// coordinate.
fn check_per_tangent(var: &Variable, what: &str, values: &[f64]) -> Result<(), ProblemError> {
    let n = var.manifold.tangent_size();
    if values.len() != n {
        return Err(ProblemError::BadSize {
            what: format!("{what} of variable '{}'", var.name),
            expected: n,
            got: values.len(),
        });
    }
    if let Some(i) = values.iter().position(|s| !(s.is_finite() && *s > 0.0)) {
        return Err(ProblemError::BadValue {
            what: format!("{what} of variable '{}'", var.name),
            index: i,
            reason: "must be finite and positive".into(),
        });
    }
    Ok(())
}
