//! Solving a `.nl` model with Postura's SQP (on R^n) and reporting in AMPL's terms.
//!
//! The model becomes one Euclidean variable x ∈ R^n with the file's bounds (enforced
//! as simple bounds of every QP step), a cost term (the chosen objective, negated for
//! maximization) and two constraint blocks: the constraints with a nonlinear part and
//! the linear ones (declared linear, so they bring no Hessian). All three share one
//! [`Evaluator`], so one forward pass per point serves every function.

use crate::error::NlError;
use crate::eval::{Evaluator, Output};
use crate::model::{NlModel, Sense};
use crate::sol::SolFile;
use nalgebra::DMatrixViewMut;
use postura_manifold::make;
use postura_sqp::{
    Args, Function, HessianMode, HessianUpdate, ProblemBuilder, SqpSettings, SqpSolver, Status,
};
use std::sync::{Arc, Mutex};

/// Options of the AMPL driver (`key=value` on the command line or in the
/// `postura_options` environment variable).
#[derive(Clone, Debug)]
pub struct NlOptions {
    /// SQP settings (`max_iter`, `tol`, `dual_tol`, `hessian`, ...).
    pub settings: SqpSettings,
    /// Verbosity: 0 quiet, 1 per-iteration log on stderr.
    pub outlev: u32,
    /// Objective to optimize, from 1; 0 for a feasibility problem. Default 1.
    pub objno: usize,
    /// Treat integer and binary variables as continuous instead of refusing the model.
    pub relax_integrality: bool,
    /// AMPL's `wantsol` bits: 1 write `.sol` (always done), 2 print the primal values,
    /// 4 print the dual values, 8 do not print the solution message.
    pub wantsol: u32,
    /// Memory budget of the solver's dense storage in bytes (keyword `memory_budget_mb`);
    /// a larger problem is refused before the solve ([`postura_sqp::check_memory`]).
    pub memory_budget: u64,
}

impl Default for NlOptions {
    fn default() -> Self {
        let settings = SqpSettings {
            record_log: false,
            ..SqpSettings::default()
        };
        Self {
            settings,
            outlev: 0,
            objno: 1,
            relax_integrality: false,
            wantsol: 1,
            memory_budget: postura_sqp::DEFAULT_MEMORY_BUDGET,
        }
    }
}

/// The keywords accepted by [`NlOptions::apply`], with their meaning.
pub const OPTION_HELP: &[(&str, &str)] = &[
    ("max_iter", "maximum number of SQP iterations (default 500)"),
    (
        "max_restoration_iter",
        "maximum iterations of one restoration phase (default 200)",
    ),
    (
        "restoration_stall",
        "stop a restoration phase whose violation gains < 10% over N iterations (default 0: never)",
    ),
    (
        "saddle_probes",
        "probes of a stationary point of the violation per restoration phase (default 2)",
    ),
    (
        "bfgs_floor_max_size",
        "the BFGS eigenvalue floor applies up to N tangent variables (default 150)",
    ),
    (
        "tol",
        "primal tolerance tau_P of the KKT test (default 1e-8)",
    ),
    (
        "dual_tol",
        "dual tolerance tau_D of the KKT test (default 1e-6)",
    ),
    (
        "hessian",
        "quasi-Newton update: bfgs, bfgs-self-scaled (default) or sr1",
    ),
    (
        "hessian_mode",
        "grouped (default) or individual Hessian updates",
    ),
    (
        "restoration_hessian",
        "quasi-Newton update in restoration (default bfgs-self-scaled)",
    ),
    ("rho_init", "initial trust-region radius (default 1)"),
    ("rho_min", "smallest trust-region radius (default 1e-8)"),
    ("rho_max", "largest trust-region radius (default 2)"),
    (
        "soc",
        "second-order corrections in the main phase: 0 (default) or 1",
    ),
    ("outlev", "0 (default): quiet; 1: iteration log on stderr"),
    (
        "objno",
        "objective to optimize, from 1 (default 1); 0: feasibility only",
    ),
    (
        "relax_integrality",
        "1: treat integer variables as continuous (default 0: refuse them)",
    ),
    (
        "wantsol",
        "AMPL wantsol bits: 2 print primal values, 4 print duals, 8 no message",
    ),
    (
        "memory_budget_mb",
        "memory budget of the dense solver storage in MiB (default 1024)",
    ),
];

impl NlOptions {
    /// Applies options given as `key=value` or `key value` tokens, in order.
    pub fn apply<S: AsRef<str>>(&mut self, tokens: &[S]) -> Result<(), NlError> {
        let mut i = 0;
        while i < tokens.len() {
            let t = tokens[i].as_ref();
            i += 1;
            if t.is_empty() {
                continue;
            }
            let (key, value) = match t.split_once('=') {
                Some((k, v)) => (k.trim().to_string(), v.trim().to_string()),
                None => {
                    let v = tokens
                        .get(i)
                        .map(|s| s.as_ref().to_string())
                        .ok_or_else(|| NlError::BadOption {
                            key: t.to_string(),
                            message: "missing value".into(),
                        })?;
                    i += 1;
                    (t.to_string(), v)
                }
            };
            self.set(&key, &value)?;
        }
        Ok(())
    }

    /// Applies options from a string of whitespace-separated tokens (the environment
    /// variable `postura_options`).
    pub fn apply_str(&mut self, s: &str) -> Result<(), NlError> {
        let tokens: Vec<&str> = s.split_whitespace().collect();
        self.apply(&tokens)
    }

    fn set(&mut self, key: &str, value: &str) -> Result<(), NlError> {
        let bad = |m: &str| NlError::BadOption {
            key: key.to_string(),
            message: format!("{m}, got '{value}'"),
        };
        let int = || {
            value
                .parse::<usize>()
                .map_err(|_| bad("expected a nonnegative integer"))
        };
        let real = || {
            value
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite() && *v > 0.0)
                .ok_or_else(|| bad("expected a positive number"))
        };
        let flag = || match value {
            "0" | "no" | "false" => Ok(false),
            "1" | "yes" | "true" => Ok(true),
            _ => Err(bad("expected 0 or 1")),
        };
        let update = || {
            HessianUpdate::parse(value).ok_or_else(|| bad("expected bfgs, bfgs-self-scaled or sr1"))
        };
        let s = &mut self.settings;
        match key {
            "max_iter" | "maxit" => s.max_iterations = int()?,
            "max_restoration_iter" => s.max_restoration_iterations = int()?,
            "restoration_stall" => s.restoration_stall_window = int()?,
            "saddle_probes" => s.restoration_saddle_probes = int()?,
            "bfgs_floor_max_size" => s.regularize_bfgs_max_size = int()?,
            "tol" => s.primal_tolerance = real()?,
            "dual_tol" => s.dual_tolerance = real()?,
            "hessian" => s.hessian_update = update()?,
            "restoration_hessian" => s.restoration_hessian_update = update()?,
            "hessian_mode" => {
                s.hessian_mode = HessianMode::parse(value)
                    .ok_or_else(|| bad("expected grouped or individual"))?
            }
            "rho_init" => s.rho_initial = real()?,
            "rho_min" => s.rho_min = real()?,
            "rho_max" => s.rho_max = real()?,
            "soc" => s.soc_in_main_phase = flag()?,
            "outlev" => {
                self.outlev = int()? as u32;
                self.settings.record_log = self.outlev > 0;
            }
            "objno" => self.objno = int()?,
            "relax_integrality" => self.relax_integrality = flag()?,
            "wantsol" => self.wantsol = int()? as u32,
            "memory_budget_mb" => self.memory_budget = (int()? as u64).saturating_mul(1 << 20),
            _ => {
                return Err(NlError::BadOption {
                    key: key.to_string(),
                    message: "unknown keyword (postura nl -= lists the keywords)".into(),
                })
            }
        }
        Ok(())
    }
}

/// Maps a termination status to AMPL's `solve_result_num` and a short text.
///
/// 0 solved; 100 solved with reduced accuracy (the trust region collapsed at a feasible
/// point); 110 feasible, (16) holding only to tolerances scaled by huge multipliers;
/// 200 locally infeasible; 400/401 iteration limits; 500–504 failures.
pub fn solve_result_num(status: Status, feasible: bool) -> (i32, &'static str) {
    match status {
        Status::Converged => (0, "Optimal solution found"),
        Status::ConvergedLargeMultipliers => (
            110,
            "Feasible point; KKT conditions hold only to tolerances scaled by huge multipliers",
        ),
        Status::SmallTrustRegion if feasible => (
            100,
            "Trust region too small at a feasible point; solution may be inaccurate",
        ),
        Status::RestorationFailure => (200, "Converged to a locally infeasible point"),
        Status::MaxIterations => (400, "Maximum number of iterations reached"),
        Status::MaxRestorationIterations => {
            (401, "Maximum number of restoration iterations reached")
        }
        Status::QpFailure => (500, "QP subproblem failure"),
        Status::SocFailure => (501, "Second-order correction failure"),
        Status::SmallTrustRegion => (502, "Trust region too small at an infeasible point"),
        Status::NonFiniteFunction => (503, "A function evaluated to NaN or infinity"),
        Status::BadProblem => (504, "Inconsistent problem definition"),
    }
}

/// The outcome of solving a `.nl` model.
#[derive(Clone, Debug)]
pub struct NlSolution {
    /// SQP status.
    pub status: Status,
    /// AMPL `solve_result_num`.
    pub solve_result_num: i32,
    /// One-line message (`Postura x.y.z: ...`).
    pub message: String,
    /// Primal values, one per `.nl` variable.
    pub x: Vec<f64>,
    /// Dual values, one per `.nl` constraint, in AMPL's convention: y_i = ∂f*/∂b_i for
    /// the active bound b_i (≥ 0 on an active lower bound of a minimization); 0 on free rows.
    pub duals: Vec<f64>,
    /// Objective value in the file's sense (0 without objective).
    pub objective: f64,
    /// Largest constraint violation (constraint rows and variable bounds).
    pub max_violation: f64,
    /// SQP iterations (main + restoration).
    pub iterations: usize,
    /// Of which in restoration.
    pub restoration_iterations: usize,
    /// Index (from 0) of the objective used.
    pub objno: usize,
}

impl NlSolution {
    /// The `.sol` file of this solution for `model`.
    pub fn sol_file(&self, model: &NlModel) -> SolFile {
        let mut s = SolFile::for_header(&model.header);
        s.message = self.message.clone();
        s.duals = self.duals.clone();
        s.primals = self.x.clone();
        s.objno = self.objno;
        s.solve_result_num = self.solve_result_num;
        s
    }
}

type Shared = Arc<Mutex<Evaluator>>;

fn lock(e: &Shared) -> std::sync::MutexGuard<'_, Evaluator> {
    // A poisoned lock only means another evaluation panicked; the data stay usable.
    e.lock().unwrap_or_else(|p| p.into_inner())
}

/// Cost term: sign × objective k.
struct NlCost {
    eval: Shared,
    objective: Option<usize>,
    sign: f64,
    name: String,
}

impl Function for NlCost {
    fn name(&self) -> &str {
        &self.name
    }
    fn output_size(&self) -> usize {
        1
    }
    fn evaluate(
        &mut self,
        args: Args<'_>,
        value: &mut [f64],
        jacobian: Option<DMatrixViewMut<'_, f64>>,
    ) {
        let Some(k) = self.objective else {
            value[0] = 0.0;
            if let Some(mut j) = jacobian {
                j.fill(0.0);
            }
            return;
        };
        let mut e = lock(&self.eval);
        e.forward(args.get(0));
        value[0] = self.sign * e.value(Output::Objective(k));
        if let Some(mut j) = jacobian {
            j.fill(0.0);
            let s = self.sign;
            e.gradient(Output::Objective(k), |c, d| j[(0, c)] += s * d);
        }
    }
}

/// A block of constraint bodies.
struct NlConstraints {
    eval: Shared,
    rows: Vec<usize>,
    linear: bool,
    name: String,
}

impl Function for NlConstraints {
    fn name(&self) -> &str {
        &self.name
    }
    fn output_size(&self) -> usize {
        self.rows.len()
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
        let mut e = lock(&self.eval);
        e.forward(args.get(0));
        for (r, &i) in self.rows.iter().enumerate() {
            value[r] = e.value(Output::Constraint(i));
        }
        if let Some(mut j) = jacobian {
            j.fill(0.0);
            for (r, &i) in self.rows.iter().enumerate() {
                e.gradient(Output::Constraint(i), |c, d| j[(r, c)] += d);
            }
        }
    }
}

/// Solves `model` with the SQP solver.
pub fn solve_model(model: &NlModel, opts: &NlOptions) -> Result<NlSolution, NlError> {
    check_model(model, opts)?;
    let objective = opts.objno.checked_sub(1);
    let sign = match objective.map(|k| model.objectives[k].sense) {
        Some(Sense::Maximize) => -1.0,
        _ => 1.0,
    };
    let (mut problem, order) = build_problem(model, objective, sign)?;
    let m = model.n_cons();
    // Initial duals from the file (AMPL convention y = −sign·λ), in the solver's row order.
    let mut solver = SqpSolver::new(opts.settings.clone());
    let result = if model.y0.is_empty() {
        solver.solve(&mut problem)
    } else {
        let mut y = vec![0.0; m];
        for &(i, v) in &model.y0 {
            if i < m {
                y[i] = v;
            }
        }
        let lambda0: Vec<f64> = order.iter().map(|&i| -sign * y[i]).collect();
        solver.solve_with_multipliers(&mut problem, &lambda0)
    };
    if opts.outlev > 0 {
        log_iterations(&result);
    }
    Ok(to_nl_solution(model, &result, &order, objective, sign))
}

/// Refuses what the solver cannot take: integer variables (unless relaxed), no
/// variables, inconsistent options or bounds, non-finite starts, too large a problem.
fn check_model(model: &NlModel, opts: &NlOptions) -> Result<(), NlError> {
    let h = &model.header;
    let (binary, integer) = h.discrete_count();
    if binary + integer > 0 && !opts.relax_integrality {
        return Err(NlError::IntegerVariables {
            count: binary + integer,
            binary,
            integer,
        });
    }
    let n = model.n_vars();
    if n == 0 {
        return Err(NlError::Problem("the model has no variables".into()));
    }
    if let Err(message) = opts.settings.check() {
        // Options valid one by one but not together (rho_init above rho_max, say).
        return Err(NlError::BadOption {
            key: "rho_init/rho_min/rho_max".into(),
            message,
        });
    }
    if opts.objno > model.objectives.len() {
        return Err(NlError::BadOption {
            key: "objno".into(),
            message: format!(
                "{} but the model has {} objectives",
                opts.objno,
                model.objectives.len()
            ),
        });
    }
    if let Some(j) = model.x0.iter().position(|v| !v.is_finite()) {
        return Err(NlError::Problem(format!(
            "initial value of variable {j} is not finite"
        )));
    }
    if let Some(j) = (0..n).find(|&j| model.var_lower[j] > model.var_upper[j]) {
        return Err(NlError::Problem(format!(
            "variable {j} has inconsistent bounds {} > {}",
            model.var_lower[j], model.var_upper[j]
        )));
    }
    let rows = (0..model.n_cons())
        .filter(|&i| model.con_lower[i] > f64::NEG_INFINITY || model.con_upper[i] < f64::INFINITY)
        .count();
    postura_sqp::check_memory(n, rows, opts.memory_budget)
        .map_err(|e| NlError::Problem(e.to_string()))
}

/// The SQP problem: one R^n variable with the model's bounds, the objective `objno`
/// (times `sign`) as cost, the nonlinear and then the linear constraint rows. Returns it
/// with the model's row index of each solver row.
fn build_problem(
    model: &NlModel,
    objective: Option<usize>,
    sign: f64,
) -> Result<(postura_sqp::Problem, Vec<usize>), NlError> {
    let n = model.n_vars();
    let eval: Shared = Arc::new(Mutex::new(Evaluator::new(model)));
    let problem_error = |e: postura_sqp::ProblemError| NlError::Problem(e.to_string());
    let mut b = ProblemBuilder::new();
    let x = b
        .add_variable("x", make::real(n), &model.x0)
        .map_err(problem_error)?;
    if model
        .var_lower
        .iter()
        .chain(&model.var_upper)
        .any(|v| v.is_finite())
    {
        b.set_bounds(x, &model.var_lower, &model.var_upper)
            .map_err(problem_error)?;
    }
    b.add_cost(
        NlCost {
            eval: Arc::clone(&eval),
            objective,
            sign,
            name: match objective {
                Some(k) => format!("objective {k}"),
                None => "no objective".into(),
            },
        },
        &[x],
    )
    .map_err(problem_error)?;
    let m = model.n_cons();
    let free =
        |i: usize| model.con_lower[i] == f64::NEG_INFINITY && model.con_upper[i] == f64::INFINITY;
    let nl_rows: Vec<usize> = (0..m)
        .filter(|&i| !free(i) && model.con_roots[i].is_some())
        .collect();
    let lin_rows: Vec<usize> = (0..m)
        .filter(|&i| !free(i) && model.con_roots[i].is_none())
        .collect();
    let mut order = Vec::new();
    for (rows, linear, name) in [
        (nl_rows, false, "nonlinear constraints"),
        (lin_rows, true, "linear constraints"),
    ] {
        if rows.is_empty() {
            continue;
        }
        let lo: Vec<f64> = rows.iter().map(|&i| model.con_lower[i]).collect();
        let up: Vec<f64> = rows.iter().map(|&i| model.con_upper[i]).collect();
        order.extend(rows.iter().copied());
        b.add_constraint(
            NlConstraints {
                eval: Arc::clone(&eval),
                rows,
                linear,
                name: name.into(),
            },
            &[x],
            &lo,
            &up,
        )
        .map_err(problem_error)?;
    }
    let problem = b.build().map_err(problem_error)?;
    Ok((problem, order))
}

/// The solver's per-iteration log on stderr (`outlev` > 0).
fn log_iterations(result: &postura_sqp::SolveResult) {
    for r in &result.log {
        eprintln!(
            "{:5} {:?} f={:.8e} v={:.2e} rho={:.2e} |z|={:.2e} {}",
            r.iteration,
            r.phase,
            r.cost,
            r.violation,
            r.rho,
            r.step_norm,
            if r.accepted { "accepted" } else { "rejected" }
        );
    }
}

/// The solution in the model's terms: duals in AMPL's sign convention by model row, the
/// bound violation included, the solve_result_num and the message.
fn to_nl_solution(
    model: &NlModel,
    result: &postura_sqp::SolveResult,
    order: &[usize],
    objective: Option<usize>,
    sign: f64,
) -> NlSolution {
    let (n, m) = (model.n_vars(), model.n_cons());
    let mut duals = vec![0.0; m];
    for (r, &i) in order.iter().enumerate() {
        if let Some(l) = result.multipliers.get(r) {
            duals[i] = -sign * l;
        }
    }
    let xs = result.x.clone();
    let mut bound_violation: f64 = 0.0;
    for (j, x) in xs.iter().enumerate().take(n) {
        bound_violation = bound_violation
            .max(model.var_lower[j] - x)
            .max(x - model.var_upper[j]);
    }
    let max_violation = result.max_violation.max(bound_violation);
    let feasible = max_violation <= 1e-6 * (1.0 + xs.iter().fold(0.0f64, |a, v| a.max(v.abs())));
    let (code, text) = solve_result_num(result.status, feasible);
    let objective_value = objective.map_or(0.0, |_| sign * result.cost);
    let message = format!(
        "Postura {}: {}; objective {}; {} iterations ({} in restoration); max violation {:.3e}; \
         stationarity {:.3e}; complementarity {:.3e}; max multiplier {:.3e}",
        env!("CARGO_PKG_VERSION"),
        text,
        fmt_g(objective_value),
        result.iterations,
        result.restoration_iterations,
        max_violation,
        result.kkt.stationarity,
        result.kkt.complementarity,
        result.kkt.max_multiplier
    );
    NlSolution {
        status: result.status,
        solve_result_num: code,
        message,
        x: xs,
        duals,
        objective: objective_value,
        max_violation,
        iterations: result.iterations,
        restoration_iterations: result.restoration_iterations,
        objno: objective.unwrap_or(0),
    }
}

/// A number with 10 significant digits.
fn fmt_g(v: f64) -> String {
    if v != 0.0 && (v.abs() >= 1e10 || v.abs() < 1e-4) {
        format!("{v:.9e}")
    } else {
        let digits = if v == 0.0 {
            0
        } else {
            9 - v.abs().log10().floor() as i32
        };
        format!("{:.*}", digits.max(0) as usize, v)
    }
}

/// Where `postura nl STUB` reads and writes: `STUB.nl` and `STUB.sol` (a trailing `.nl`
/// on the stub is accepted).
pub fn stub_paths(stub: &str) -> (std::path::PathBuf, std::path::PathBuf) {
    let base = stub.strip_suffix(".nl").unwrap_or(stub);
    (format!("{base}.nl").into(), format!("{base}.sol").into())
}
