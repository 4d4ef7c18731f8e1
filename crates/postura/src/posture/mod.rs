//! The posture generator (paper Sec. I, IV-C, V; issue 7): describe robots, environment,
//! contacts, tasks and costs — in Rust ([`PostureSpec`]) or in a TOML scenario
//! ([`parse_scenario`]) — and get a feasible static posture with its contact forces.
//!
//! ```no_run
//! use postura::posture::{parse_scenario, ScenarioOptions, DEFAULT_SCENARIO};
//! let spec = parse_scenario(DEFAULT_SCENARIO, "default", &ScenarioOptions::default()).unwrap();
//! let mut problem = spec.build().unwrap();
//! let solution = problem.solve();
//! println!("{}", solution.summary());
//! ```

pub mod functions;
pub mod problem;
pub mod scenario;
pub mod state;

pub use functions::Plane;
pub use problem::{
    ConeModel, ContactGeometry, ContactSpec, ContactWrench, CostSpec, EnvObject, EnvShape,
    PostureError, PostureProblem, PostureSolution, PostureSpec, RobotPosture, RobotSpec, Support,
    TaskSpec, WrenchModel,
};
pub use scenario::{
    load_scenario, parse_scenario, ScenarioError, ScenarioOptions, DEFAULT_SCENARIO,
};

/// The SQP settings the posture generator starts from (scenarios and `bench postures`): the
/// solver's defaults with a maximum trust-region radius of 4 typical steps instead of 2.
/// From far starting postures the restoration and the first main iterations are limited
/// by the radius; measured on the posture benchmark (4 contacts, n = 1.0, 100 problems):
/// Talos BFGS 96% → 98% success and 39 → 33 ms, G1 self-scaled BFGS 92/95/93% → 96/96/94%
/// (seeds 1/2/3). Cube stacking loses instances with it (self-scaled BFGS 100% → 97% at
/// n = 7), so it is not the solver-wide default.
pub fn posture_solver_settings() -> postura_sqp::SqpSettings {
    postura_sqp::SqpSettings {
        rho_max: 4.0,
        ..postura_sqp::SqpSettings::default()
    }
}
