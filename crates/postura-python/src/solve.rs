//! `postura.solve`, `postura.solve_many` and the `postura.Solution` they return.
use crate::convert::{dict_to_table, from_json};
use crate::error;
use crate::robot::Robot;
use crate::scenario::{Scenario, SpecSource};
use numpy::PyArray1;
use postura_posture::{PostureSolution, PostureSpec, RobotPosture};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use rayon::prelude::*;
use std::sync::OnceLock;
use std::time::Instant;

/// Builds and solves a spec as `postura solve` does (the spec's settings, then its
/// fallbacks while the solves fail); a panic becomes an error, never a crash.
fn solve_spec(spec: PostureSpec) -> Result<PostureSolution, String> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(move || {
        let mut problem = spec.build().map_err(|e| e.to_string())?;
        Ok(problem.solve())
    }))
    .unwrap_or_else(|p| {
        let what = p
            .downcast_ref::<String>()
            .cloned()
            .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
            .unwrap_or_default();
        Err(format!("internal error in the solver: {what}"))
    })
}

/// The result of a posture solve: status, posture, contact forces, and the result JSON
/// of `postura solve --out`. The fields of the first robot are at the top (`base`,
/// `joints`, `q`); every robot is in `robots`.
///
/// `q` is Postura's configuration vector for Python: `[x, y, z, qw, qx, qy, qz, joints...,
/// balls...]` for a free-flying base (quaternion w, x, y, z as in every Postura file;
/// joints in the model's order, `joint_names`; then a quaternion per ball joint of an MJCF
/// model), without the base for a fixed base. `Robot.to_pinocchio_q` turns it into
/// Pinocchio's vector (URDF robots, which have no ball joints).
#[pyclass(module = "postura", frozen)]
pub struct Solution {
    sol: PostureSolution,
    json: OnceLock<serde_json::Value>,
}

fn python_q(r: &RobotPosture) -> Vec<f64> {
    let mut q = Vec::with_capacity(7 + r.joints.len());
    if !r.fixed_base {
        q.extend_from_slice(r.translation.as_slice());
        q.extend_from_slice(&r.rotation_wxyz);
    }
    q.extend(r.joints.iter().map(|(_, v)| *v));
    for (_, w) in &r.ball_joints {
        q.extend_from_slice(w);
    }
    q
}

fn robot_dict<'py>(py: Python<'py>, r: &RobotPosture) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("name", &r.name)?;
    d.set_item("urdf", &r.source)?;
    d.set_item("fixed_base", r.fixed_base)?;
    d.set_item("base", base_dict(py, r)?)?;
    d.set_item("joints", joints_dict(py, r)?)?;
    let balls = PyDict::new(py);
    for (n, w) in &r.ball_joints {
        balls.set_item(n, PyArray1::from_slice(py, w))?;
    }
    d.set_item("ball_joints", balls)?;
    d.set_item("q", PyArray1::from_vec(py, python_q(r)))?;
    Ok(d)
}

fn base_dict<'py>(py: Python<'py>, r: &RobotPosture) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item(
        "translation",
        PyArray1::from_slice(py, r.translation.as_slice()),
    )?;
    d.set_item("rotation_wxyz", PyArray1::from_slice(py, &r.rotation_wxyz))?;
    Ok(d)
}

fn joints_dict<'py>(py: Python<'py>, r: &RobotPosture) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (n, v) in &r.joints {
        d.set_item(n, v)?;
    }
    Ok(d)
}

impl Solution {
    fn new(sol: PostureSolution) -> Self {
        Solution {
            sol,
            json: OnceLock::new(),
        }
    }
    fn json(&self) -> &serde_json::Value {
        self.json.get_or_init(|| {
            // The same JSON as `postura solve --out`: the solution and its verification.
            let mut json = self.sol.to_json();
            let report =
                postura_posture::verify(&self.sol, &postura_posture::VerifyTolerances::default());
            json["verification"] = report.to_json();
            json
        })
    }
    fn first(&self) -> PyResult<&RobotPosture> {
        self.sol
            .robots
            .first()
            .ok_or_else(|| error("the solution has no robot"))
    }
}

#[pymethods]
impl Solution {
    /// Termination status (`"converged"` or another status of the solver, Table I).
    #[getter]
    fn status(&self) -> &'static str {
        self.sol.status.as_str()
    }
    /// True when the solve converged.
    #[getter]
    fn converged(&self) -> bool {
        self.sol.status.is_converged()
    }
    /// The solver's message.
    #[getter]
    fn message(&self) -> &str {
        &self.sol.message
    }
    /// Iterations (main and restoration phases, every attempt).
    #[getter]
    fn iterations(&self) -> usize {
        self.sol.iterations
    }
    /// Wall time of the solve in seconds (every attempt; problem building excluded).
    #[getter]
    fn solve_time(&self) -> f64 {
        self.sol.solve_time_s
    }
    /// Final cost.
    #[getter]
    fn cost(&self) -> f64 {
        self.sol.cost
    }
    /// Largest constraint violation.
    #[getter]
    fn max_constraint_violation(&self) -> f64 {
        self.sol.max_constraint_violation
    }
    /// Statuses of the attempts that failed before the last (fallback settings).
    #[getter]
    fn failed_attempts(&self) -> Vec<&'static str> {
        self.sol
            .failed_attempts
            .iter()
            .map(|s| s.as_str())
            .collect()
    }
    /// The most violated constraint when the solve failed, else None.
    #[getter]
    fn worst_constraint(&self) -> Option<String> {
        self.sol.worst_constraint.clone()
    }
    /// Base pose of the first robot: `{"translation": array(3), "rotation_wxyz": array(4)}`.
    #[getter]
    fn base<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        base_dict(py, self.first()?)
    }
    /// Joint values of the first robot by URDF joint name.
    #[getter]
    fn joints<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        joints_dict(py, self.first()?)
    }
    /// Joint names of the first robot, in the order of `q`.
    #[getter]
    fn joint_names(&self) -> PyResult<Vec<String>> {
        Ok(self
            .first()?
            .joints
            .iter()
            .map(|(n, _)| n.clone())
            .collect())
    }
    /// Configuration of the first robot (see the class documentation).
    #[getter]
    fn q<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        Ok(PyArray1::from_vec(py, python_q(self.first()?)))
    }
    /// Every robot: dicts with `name`, `urdf`, `fixed_base`, `base`, `joints`,
    /// `ball_joints` (name → quaternion w, x, y, z), `q`.
    #[getter]
    fn robots<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let l = PyList::empty(py);
        for r in &self.sol.robots {
            l.append(robot_dict(py, r)?)?;
        }
        Ok(l)
    }
    /// Contacts, as in the result JSON: dicts with `name`, `robot`, `link`, and numpy
    /// arrays `point_world`, `force_world`, `torque_world` (the wrench exerted on the robot,
    /// world), `normal_world` and `friction_coefficient` where they apply.
    #[getter]
    fn contacts<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let l = PyList::empty(py);
        for c in &self.sol.contacts {
            let d = PyDict::new(py);
            d.set_item("name", &c.name)?;
            d.set_item("robot", &c.robot)?;
            d.set_item("link", &c.link)?;
            d.set_item(
                "point_world",
                PyArray1::from_slice(py, c.point_world.as_slice()),
            )?;
            d.set_item(
                "force_world",
                PyArray1::from_slice(py, c.force_world.as_slice()),
            )?;
            d.set_item(
                "torque_world",
                PyArray1::from_slice(py, c.torque_world.as_slice()),
            )?;
            if let Some(n) = c.normal_world {
                d.set_item("normal_world", PyArray1::from_slice(py, n.as_slice()))?;
            }
            if let Some(mu) = c.friction_coefficient {
                d.set_item("friction_coefficient", mu)?;
            }
            l.append(d)?;
        }
        Ok(l)
    }
    /// The free objects at their solved placements, as in the result JSON: dicts with
    /// `name`, numpy arrays `translation` and `rotation_wxyz` (the object frame, world).
    #[getter]
    fn objects<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let l = PyList::empty(py);
        for o in &self.sol.objects {
            let d = PyDict::new(py);
            d.set_item("name", &o.name)?;
            d.set_item(
                "translation",
                PyArray1::from_slice(py, o.translation.as_slice()),
            )?;
            d.set_item("rotation_wxyz", PyArray1::from_slice(py, &o.rotation_wxyz))?;
            l.append(d)?;
        }
        Ok(l)
    }
    /// Contact forces by contact name (numpy arrays, world, N).
    #[getter]
    fn contact_forces<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for c in &self.sol.contacts {
            d.set_item(&c.name, PyArray1::from_slice(py, c.force_world.as_slice()))?;
        }
        Ok(d)
    }
    /// The independent verification report of the result JSON (`"verification"`), or
    /// None when the library does not write one.
    #[getter]
    fn verification<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        self.json()
            .get("verification")
            .map(|v| from_json(py, v))
            .transpose()
    }
    /// The result JSON of `postura solve --out` (same keys and values, same layout).
    fn to_json(&self) -> PyResult<String> {
        serde_json::to_string_pretty(self.json())
            .map(|s| s + "\n")
            .map_err(error)
    }
    /// The result JSON as a dict.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        from_json(py, self.json())
    }
    /// The first robot's posture as Pinocchio's configuration vector for `robot` (the same
    /// URDF, loaded with a free-flyer): `Robot.to_pinocchio_q(solution.q)`.
    #[pyo3(signature = (robot, joint_names=None))]
    fn to_pinocchio_q<'py>(
        &self,
        py: Python<'py>,
        robot: &Robot,
        joint_names: Option<Vec<String>>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let q = python_q(self.first()?);
        robot.pinocchio_q_of(py, &q, joint_names)
    }
    /// The one-screen summary of `postura solve`.
    fn summary(&self) -> String {
        self.sol.summary()
    }
    fn __repr__(&self) -> String {
        format!(
            "Solution(status={:?}, iterations={}, solve_time={:.3e}, max_constraint_violation={:.2e})",
            self.sol.status.as_str(),
            self.sol.iterations,
            self.sol.solve_time_s,
            self.sol.max_constraint_violation
        )
    }
}

fn settings_table(settings: Option<&Bound<'_, PyDict>>) -> PyResult<Option<toml::Table>> {
    settings.map(|d| dict_to_table(d, "solver")).transpose()
}

/// Solves a posture scenario; returns a `Solution` (also when the solver fails: check
/// `converged`). `settings`: a dict of `[solver]` keys that override the scenario's (e.g.
/// `{"max_iterations": 100, "hessian_update": "sr1"}`). Raises `postura.Error` on bad
/// input, with the message of `postura solve`. The GIL is released while solving.
#[pyfunction]
#[pyo3(signature = (scenario, settings=None))]
pub fn solve(
    py: Python<'_>,
    scenario: &Scenario,
    settings: Option<&Bound<'_, PyDict>>,
) -> PyResult<Solution> {
    let extra = settings_table(settings)?;
    let spec = scenario.spec(extra.as_ref())?;
    let sol = py.detach(move || solve_spec(spec)).map_err(error)?;
    Ok(Solution::new(sol))
}

/// Solves a list of scenarios in parallel (rayon, GIL released) and returns their
/// solutions in input order. `threads`: number of worker threads (default: one per
/// core). Raises `postura.Error` naming the first bad scenario (`scenarios[i]: ...`).
#[pyfunction]
#[pyo3(signature = (scenarios, threads=None))]
pub fn solve_many(
    py: Python<'_>,
    scenarios: Vec<PyRef<'_, Scenario>>,
    threads: Option<usize>,
) -> PyResult<Vec<Solution>> {
    let sources = scenarios
        .iter()
        .map(|s| s.source(None))
        .collect::<PyResult<Vec<SpecSource>>>()?;
    let pool = match threads {
        Some(0) => return Err(error("threads: must be at least 1")),
        Some(n) => Some(
            rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build()
                .map_err(error)?,
        ),
        None => None,
    };
    let run = || {
        sources
            .par_iter()
            .map(|src| {
                let spec = src.clone().into_spec()?;
                let sol = solve_spec(spec.clone())?;
                Ok((spec, sol))
            })
            .collect::<Vec<Result<(PostureSpec, PostureSolution), String>>>()
    };
    let results = py.detach(|| match &pool {
        Some(p) => p.install(run),
        None => run(),
    });
    let mut out = Vec::with_capacity(results.len());
    for (i, (r, src)) in results.into_iter().zip(&sources).enumerate() {
        let (spec, sol) = r.map_err(|e| error(format!("scenarios[{i}]: {e}")))?;
        scenarios[i].remember(&spec, src);
        out.push(Solution::new(sol));
    }
    Ok(out)
}

/// Benchmark helper: wall times (s) of `repeats` solves of the scenario timed inside Rust
/// (a copy of the parsed problem description, problem building, solve, solution read-out),
/// the baseline of `postura.solve`'s Python overhead (benchmarks/python).
#[pyfunction]
#[pyo3(name = "_rust_solve_times", signature = (scenario, repeats))]
pub fn rust_solve_times(py: Python<'_>, scenario: &Scenario, repeats: usize) -> PyResult<Vec<f64>> {
    let spec = scenario.spec(None)?;
    py.detach(|| {
        (0..repeats)
            .map(|_| {
                let t0 = Instant::now();
                let sol = solve_spec(spec.clone())?;
                std::hint::black_box(&sol);
                Ok(t0.elapsed().as_secs_f64())
            })
            .collect::<Result<Vec<f64>, String>>()
    })
    .map_err(error)
}
