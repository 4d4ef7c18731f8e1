//! Typed errors of the robot layer.
use std::path::PathBuf;

/// Everything that can go wrong when loading or evaluating a robot model.
#[derive(Debug, thiserror::Error)]
pub enum RobotError {
    /// The URDF text could not be parsed.
    #[error("malformed URDF: {0}")]
    MalformedUrdf(String),
    /// An MJCF (MuJoCo XML) file could not be used.
    #[error("MJCF {file}: {message}")]
    Mjcf {
        /// The file (main model file or an included one).
        file: PathBuf,
        /// What is wrong, with the line where known.
        message: String,
    },
    /// The SRDF text could not be parsed.
    #[error("malformed SRDF: {0}")]
    MalformedSrdf(String),
    /// A file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The offending path.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A `builtin:NAME` robot that does not exist.
    #[error("unknown built-in robot `builtin:{name}` (built-in robots: {})", known.join(", "))]
    UnknownBuiltin {
        /// The name after `builtin:`.
        name: String,
        /// The built-in robots that exist.
        known: Vec<String>,
    },
    /// A link name that the model does not know.
    #[error("unknown link `{0}`")]
    UnknownLink(String),
    /// A joint name that the model does not know.
    #[error("unknown joint `{0}`")]
    UnknownJoint(String),
    /// Two links or joints share a name.
    #[error("duplicate {what} name `{name}`")]
    DuplicateName {
        /// "link" or "joint".
        what: &'static str,
        /// The repeated name.
        name: String,
    },
    /// The joint graph is not a tree (a link with two parents, a cycle, several roots).
    #[error("kinematic loop or non-tree structure: {0}")]
    KinematicLoop(String),
    /// A joint type that this crate does not model.
    #[error("joint `{joint}` has unsupported type {kind}")]
    UnsupportedJoint {
        /// Joint name.
        joint: String,
        /// The URDF type.
        kind: String,
    },
    /// A numeric field of the model is invalid (NaN, negative mass, zero axis...).
    #[error("invalid value for {field}: {value}")]
    InvalidValue {
        /// Which field (e.g. "mass of link `torso`").
        field: String,
        /// The offending value, printed.
        value: String,
    },
    /// A vector argument has the wrong length.
    #[error("{what}: expected {expected} numbers, got {got}")]
    BadSize {
        /// What the vector is.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Actual length.
        got: usize,
    },
    /// A NaN or infinite input.
    #[error("{what} has a non-finite entry at index {index}")]
    NotFinite {
        /// What the vector is.
        what: &'static str,
        /// First offending index.
        index: usize,
    },
    /// A mesh referenced by the URDF does not exist.
    #[error("mesh `{uri}` of link `{link}` not found (looked for {resolved})")]
    MissingMesh {
        /// Link owning the geometry.
        link: String,
        /// The URI as written in the URDF.
        uri: String,
        /// The path(s) tried.
        resolved: String,
    },
    /// A mesh file exists but cannot be used.
    #[error("mesh `{path}` of link `{link}`: {reason}")]
    BadMesh {
        /// Link owning the geometry.
        link: String,
        /// The resolved path.
        path: PathBuf,
        /// Why it was rejected.
        reason: String,
    },
    /// A JSON document (posture, wrenches) is malformed.
    #[error("malformed {what}: {reason}")]
    BadJson {
        /// Which document.
        what: &'static str,
        /// Why.
        reason: String,
    },
    /// A geometric query failed (e.g. unsupported shape pair).
    #[error("collision query failed: {0}")]
    Collision(String),
}

/// Checks that a slice has the expected length.
pub(crate) fn check_len(what: &'static str, expected: usize, got: usize) -> Result<(), RobotError> {
    if expected == got {
        Ok(())
    } else {
        Err(RobotError::BadSize {
            what,
            expected,
            got,
        })
    }
}

/// Checks that a slice is finite.
pub(crate) fn check_finite(what: &'static str, v: &[f64]) -> Result<(), RobotError> {
    match v.iter().position(|a| !a.is_finite()) {
        None => Ok(()),
        Some(index) => Err(RobotError::NotFinite { what, index }),
    }
}
