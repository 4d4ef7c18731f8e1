//! The posture generator (paper Sec. I, IV-C, V): describe robots, environment,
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

mod assembly;
pub mod build;
mod cache;
pub mod entity;
pub mod features;
pub mod functions;
pub mod interaction;
pub mod objects;
pub mod problem;
pub mod scenario;
pub mod settings;
pub mod solution;
pub mod state;
pub mod surfaces;
pub mod verify;
mod verify_object;
mod verify_robots;
mod verify_surface;
pub mod wrenches;

pub use build::PostureProblem;
pub use cache::shared_collision_model;
pub use entity::{Entity, FrameRef};
pub use features::{Feature, FeatureGraph};
pub use functions::Plane;
pub use problem::{
    BoxFace, ConeModel, ContactGeometry, ContactSpec, CostSpec, EnvObject, EnvShape, ForceFeature,
    FreeBody, ObjectGoal, PostureError, PostureSpec, RobotSpec, Support, TaskSpec, WrenchModel,
};
pub use scenario::{
    load_scenario, parse_scenario, ScenarioError, ScenarioOptions, DEFAULT_SCENARIO,
};
pub use settings::{EquilibriumForm, PostureSettings};
pub use solution::{
    ContactWrench, ObjectPlacement, PostureSolution, RobotPosture, SurfaceLocation, TraceFrame,
};
pub use verify::{verify, Check, CheckKind, VerificationReport, VerifyTolerances};
