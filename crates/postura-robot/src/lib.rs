//! Robot models for posture generation (Brossette et al. 2018, Sec. V): URDF/SRDF and
//! MJCF loading (STL, COLLADA and OBJ meshes), forward kinematics and Jacobians, centre
//! of mass, inverse statics (Alg. 1) with its exact Jacobian (Alg. 2), and collision
//! distances with gradients.
//!
//! The design follows Pinocchio: an immutable [`Model`] (shareable, `Send + Sync`) and a
//! reusable [`Data`] holding every scratch buffer, so repeated evaluation allocates
//! nothing.
//!
//! Conventions (see [`model`] for details):
//! - configuration `x = [t (3), R (9, column-major, base → world), q (nq)]` for a
//!   free-flyer, `q` for a fixed base — the representation of
//!   [`Model::configuration_manifold`] (R^3 × SO(3) × R^nq);
//! - every Jacobian w.r.t. the configuration has `nv` *tangent* columns
//!   `[dt (world), dω (base body frame), dq]`, matching `R ⊕ ω = R exp([ω]×)`;
//! - wrenches are exerted ON the robot, forces and couples in world coordinates;
//!   gravity (0, 0, −9.81) by default.
//!
//! ```
//! use postura_robot::{humanoid, Data, ExternalWrench, RootKind};
//! use nalgebra::Vector3;
//! let model = humanoid::model(RootKind::FreeFlyer).unwrap();
//! let mut data = Data::new(&model);
//! let x = model.reference_posture("half_sitting").unwrap().to_vec();
//! model.forward_kinematics(&mut data, &x).unwrap();
//! let sole = model.link_index("left_sole").unwrap();
//! let w = ExternalWrench { link: sole, point: Vector3::zeros(),
//!     force: Vector3::new(0.0, 0.0, 300.0), couple: Vector3::zeros() };
//! let tau = model.static_torques(&mut data, &[w]).unwrap();
//! assert_eq!(tau.len(), model.nv());
//! ```
#![warn(missing_docs)]

pub mod collision;
pub mod error;
pub mod humanoid;
pub mod kinematics;
pub mod mesh;
mod mjcf;
mod mjcf_body;
mod mjcf_export;
pub mod model;
pub mod posture;
pub mod spatial;
pub mod srdf;
pub mod statics;
mod stl;
mod urdf;
mod xml;

pub use collision::{
    fit_capsule, shape_distance, CollisionModel, CollisionOptions, ConvexShape, DistanceResult,
    LinkShape, ShapeKind, WorldShape,
};
pub use error::RobotError;
pub use kinematics::Data;
pub use mesh::{
    read_collada, read_mesh_file, read_polygon_mesh, PolygonMesh, TriangleMesh, MESH_EXTENSIONS,
};
pub use model::{
    BallJointInfo, CollisionElement, CollisionMeshes, CollisionSource, FixedJointInfo,
    GeometrySpec, JointInfo, JointKind, LinkInertial, LinkInfo, LoadOptions, Model, NodeJoint,
    RootKind,
};
pub use posture::{evaluate_statics, PostureFile, StaticsReport, WrenchSpec};
pub use statics::{ExternalWrench, WRENCH_DERIVATIVE_COLUMNS};
pub use stl::read_stl_vertices;

/// The names of the built-in robots (`builtin:NAME`).
pub const BUILTIN_ROBOTS: &[&str] = &["humanoid"];

/// Loads a robot by name: `builtin:humanoid`, an MJCF (`.xml`) or a URDF path (with the
/// SRDF, if given).
pub fn load_robot(
    spec: &str,
    srdf: Option<&std::path::Path>,
    root: RootKind,
) -> Result<Model, RobotError> {
    let opts = LoadOptions {
        root,
        ..LoadOptions::default()
    };
    load_robot_with(spec, srdf, &opts)
}

/// Loads a robot by name with explicit options: `builtin:NAME` (one of
/// [`BUILTIN_ROBOTS`]), an MJCF path (`.xml`) or a URDF path. An SRDF file given here replaces the options'
/// SRDF text and, for a built-in robot, its own SRDF.
pub fn load_robot_with(
    spec: &str,
    srdf: Option<&std::path::Path>,
    options: &LoadOptions,
) -> Result<Model, RobotError> {
    let mut opts = options.clone();
    if let Some(s) = srdf {
        opts = opts.with_srdf_file(s)?;
    }
    if let Some(name) = spec.strip_prefix("builtin:") {
        return match name {
            "humanoid" => {
                if opts.srdf_xml.is_none() {
                    opts.srdf_xml = Some(humanoid::srdf());
                }
                Model::from_urdf_str(&humanoid::urdf(), &opts)
            }
            _ => Err(RobotError::UnknownBuiltin {
                name: name.to_string(),
                known: BUILTIN_ROBOTS
                    .iter()
                    .map(|n| format!("builtin:{n}"))
                    .collect(),
            }),
        };
    }
    Model::from_file(spec, &opts)
}

/// The shared-data directory (robots, reference data, benchmark instances): the env var
/// `POSTURA_SHARED`, else `../shared` next to the repository. The one place that reads it.
pub fn shared_dir() -> std::path::PathBuf {
    match std::env::var_os("POSTURA_SHARED") {
        Some(p) => p.into(),
        None => std::path::PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared")),
    }
}

/// Whether missing shared data must fail a test instead of skipping it: under CI (`CI` set)
/// or when `POSTURA_SHARED` names the folder explicitly.
pub fn shared_data_required() -> bool {
    std::env::var_os("CI").is_some_and(|v| !v.is_empty())
        || std::env::var_os("POSTURA_SHARED").is_some()
}

/// The path of `relative` inside the shared data, for tests and benchmarks that need it.
///
/// Returns `Some(path)` when it exists. When it does not, prints a notice and returns `None`
/// so the caller skips, except when the data is required ([`shared_data_required`]): then
/// it panics naming the missing path, so that a CI run without its data fails instead of
/// passing on skipped tests.
pub fn shared_data_for_tests(relative: &str) -> Option<std::path::PathBuf> {
    let path = shared_dir().join(relative);
    if path.exists() {
        return Some(path);
    }
    if shared_data_required() {
        panic!(
            "shared data required (CI or POSTURA_SHARED set) but {} is missing",
            path.display()
        );
    }
    eprintln!(
        "notice: skipping, shared data not found: {} (set POSTURA_SHARED)",
        path.display()
    );
    None
}
