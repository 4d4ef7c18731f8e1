//! Python bindings of Postura: the `postura` module.
//!
//! - [`scenario::Scenario`]: a posture scenario from a TOML file or string, or from a
//!   Python dict with the same keys, editable in Python; it is read by the library's
//!   scenario reader ([`postura_posture::parse_scenario`]) at solve time, so every error
//!   names the file, line and field as `postura solve` does;
//! - [`solve::solve`] and [`solve::solve_many`] (GIL released, parallel on rayon);
//!   [`solve::Solution`] with the result JSON of `postura solve --out`;
//! - [`robot::Robot`]: URDF/SRDF models, forward kinematics, centre of mass, inverse
//!   statics (paper Alg. 1), and Pinocchio's configuration vector.
//!
//! Every error is a `postura.Error` (a `ValueError`) carrying the library's message.
use pyo3::prelude::*;

mod convert;
mod robot;
mod scenario;
mod solve;

pyo3::create_exception!(
    postura,
    Error,
    pyo3::exceptions::PyValueError,
    "Bad input or a failed operation in Postura; the message names the file, field or value."
);

/// A `postura.Error` with this message.
pub(crate) fn error(msg: impl std::fmt::Display) -> PyErr {
    Error::new_err(msg.to_string())
}

/// Multi-contact postures of robots by optimization on manifolds (Rust core, PyO3 bindings).
#[pymodule]
#[pyo3(name = "_postura")]
fn postura_module(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("Error", m.py().get_type::<Error>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("DEFAULT_SCENARIO_TOML", postura_posture::DEFAULT_SCENARIO)?;
    m.add_class::<scenario::Scenario>()?;
    m.add_class::<solve::Solution>()?;
    m.add_class::<robot::Robot>()?;
    m.add_function(wrap_pyfunction!(solve::solve, m)?)?;
    m.add_function(wrap_pyfunction!(solve::solve_many, m)?)?;
    m.add_function(wrap_pyfunction!(solve::rust_solve_times, m)?)?;
    m.add_function(wrap_pyfunction!(robot::read_mesh, m)?)?;
    Ok(())
}
