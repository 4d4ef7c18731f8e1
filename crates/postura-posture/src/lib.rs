//! The posture generator (paper Sec. I, IV-C, V; issue 7): describe robots, environment,
//! contacts, tasks and costs — in Rust ([`PostureSpec`]) or in a TOML scenario
//! ([`parse_scenario`]) — and get a feasible static posture with its contact forces.
//!
//! ```no_run
//! use postura_posture::{parse_scenario, ScenarioOptions, DEFAULT_SCENARIO};
//! let spec = parse_scenario(DEFAULT_SCENARIO, "default", &ScenarioOptions::default()).unwrap();
//! let mut problem = spec.build().unwrap();
//! let solution = problem.solve();
//! println!("{}", solution.summary());
//! ```

pub mod build;
pub mod functions;
pub mod problem;
pub mod scenario;
pub mod solution;
pub mod state;
pub mod verify;

pub use build::PostureProblem;
pub use functions::Plane;
pub use problem::{
    ConeModel, ContactGeometry, ContactSpec, CostSpec, EnvObject, EnvShape, PostureError,
    PostureSpec, RobotSpec, Support, TaskSpec, WrenchModel, FORCE_INITIAL_CURVATURE,
};
pub use scenario::{
    load_scenario, parse_scenario, ScenarioError, ScenarioOptions, DEFAULT_SCENARIO,
};
pub use solution::{ContactWrench, PostureSolution, RobotPosture};
pub use verify::{verify, Check, CheckKind, VerificationReport, VerifyTolerances};

/// μ_min of the main-phase Hessian regularization in the posture generator (Sec. III-D;
/// the solver's default is 1e-6, kept in restoration): the eigenvalues below 3e-5 times the
/// largest are raised to that floor. Measured on the posture benchmark (4 contacts, n = 1.0,
/// half-sitting blend, seeds 1–6, 600 problems per robot): G1 self-scaled BFGS 21.1 → 18.4
/// ms median with the same success (93.3% → 93.2%), Talos 12.6 → 11.6 ms (97.7% → 97.5%);
/// 1e-4 is faster still (G1 17.1 ms) but loses more than a point of success, and applying it
/// in restoration too loses up to 10 points with individual updates.
pub const POSTURE_MU_MIN: f64 = 3e-5;

/// Trust-region radius (initial and maximum, in typical steps: no practical limit) of the
/// posture generator's retry ([`posture_fallback_settings`]).
pub const POSTURE_RETRY_RHO: f64 = 1e3;

/// The posture generator's default fallback ([`PostureSpec::fallbacks`]): when a solve
/// fails, solve again from the same starting posture with the same settings but a trust
/// region of [`POSTURE_RETRY_RHO`] typical steps, i.e. without its limit on the first steps.
///
/// Why: nearly all the posture generator's failures from far starting postures are
/// restoration stalls at a local minimum of the constraint violation (Table I), where the
/// trust region's path led; restarting from the stall point rescues none, restarting with
/// another Hessian variant some, restarting with long steps most. Measured on G1 (4 contacts,
/// n = 1.0, half-sitting blend, self-scaled BFGS, 100 problems per seed): seeds 1–6 93.2% →
/// 98.7%, held-out seeds 7–12 95.2% → 98.8%, with the same median time (the retry runs only
/// on failures). A radius of 16 or 32 rescued about as many.
pub fn posture_fallback_settings(
    primary: &postura_sqp::SqpSettings,
) -> Vec<postura_sqp::SqpSettings> {
    vec![postura_sqp::SqpSettings {
        rho_initial: POSTURE_RETRY_RHO,
        rho_max: POSTURE_RETRY_RHO,
        ..primary.clone()
    }]
}

/// The SQP settings the posture generator starts from (scenarios and `bench postures`): the
/// solver's defaults with
/// - μ_min = [`POSTURE_MU_MIN`] in the main phase (see there);
/// - a maximum trust-region radius of 4 typical steps instead of 2: from far starting
///   postures the restoration and the first main iterations are limited by the radius
///   (Talos BFGS 96% → 98% success, 39 → 33 ms on the posture benchmark at 4 contacts,
///   n = 1.0), and an initial radius of 2: a smaller one leaves more first QPs infeasible,
///   each with its diagnosis (Talos BFGS 13.9 → 12.1 ms at n = 1.0 and 6.4 → 5.3 ms at
///   n = 0.2, G1 9.1 → 7.1 ms at n = 0.2, success within ±2 points over the six options;
///   4 was faster still but lost G1 self-scaled BFGS instances, 94% → 91%);
/// - [`postura_sqp::SqpSettings::resume_restoration`] and
///   [`postura_sqp::SqpSettings::cautious_growth`]: posture problems often leave restoration
///   with a main QP that is feasible only for long steps, whose first step is then rejected;
///   resuming the phase saves the diagnosis of the next infeasible QP;
/// - an elastic regularization of 0.1 instead of 1e-6 in the infeasibility diagnosis: the
///   near-LP elastic problem took 250–500 dual iterations per diagnosis, most of the QP
///   time; at 0.1 it takes about a quarter of that with the same success rates within
///   ±1–2 points over the six Hessian options on Talos and G1 (Talos BFGS 22 → 14 ms, G1
///   self-scaled BFGS 39 → 28 ms at 4 contacts, n = 1.0).
///
/// Cube stacking keeps the solver defaults (a radius of 4 there loses instances:
/// self-scaled BFGS 100% → 97% at n = 7).
pub fn posture_solver_settings() -> postura_sqp::SqpSettings {
    let mut s = postura_sqp::SqpSettings {
        rho_initial: 2.0,
        rho_max: 4.0,
        resume_restoration: true,
        cautious_growth: true,
        mu_min: POSTURE_MU_MIN,
        ..postura_sqp::SqpSettings::default()
    };
    s.qp.elastic_regularization = 0.1;
    s
}
