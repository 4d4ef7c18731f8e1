//! The problem generator (paper Sec. IV-C): robots, environment, contacts, tasks and
//! costs described as plain Rust values ([`PostureSpec`]), turned into an SQP problem on
//! the product manifold of all their variables ([`crate::build`]), solved, and read back as
//! a [`crate::PostureSolution`].
//!
//! Each free-flyer robot brings R^3 × SO(3) × R^nq (base translation, base rotation,
//! joints with their limits (2) as exact simple bounds), a fixed-base robot R^nq; each
//! contact brings its wrench variable (R^3 per contact point — the corners of a foot
//! sole — or R^6 for a force and couple). The functions are plugged into the product
//! manifold by the SQP's automatic mapping.

use super::functions::*;
use crate::settings::PostureSettings;
use nalgebra::{Matrix3, Vector3};
use postura_robot::{CollisionModel, Model, WorldShape};
use std::sync::Arc;

/// Errors of the problem generator: each names the offending item.
#[derive(Debug, thiserror::Error)]
pub enum PostureError {
    /// A reference to something that does not exist or a value out of its domain.
    #[error("{item}: {message}")]
    Invalid {
        /// The item (e.g. `contact 'left_foot'`).
        item: String,
        /// What is wrong.
        message: String,
    },
    /// The robot layer refused an input.
    #[error("{item}: {source}")]
    Robot {
        /// The item.
        item: String,
        /// The robot error.
        #[source]
        source: postura_robot::RobotError,
    },
    /// The SQP problem builder refused an input.
    #[error("{item}: {source}")]
    Problem {
        /// The item.
        item: String,
        /// The problem error.
        #[source]
        source: postura_sqp::ProblemError,
    },
}

pub(crate) fn invalid(item: impl Into<String>, message: impl Into<String>) -> PostureError {
    PostureError::Invalid {
        item: item.into(),
        message: message.into(),
    }
}

/// A robot of the problem.
#[derive(Debug, Clone)]
pub struct RobotSpec {
    /// Name used in results and references.
    pub name: String,
    /// The robot as given (URDF path or `builtin:humanoid`), echoed in results.
    pub source: String,
    /// The model (free-flyer or fixed base).
    pub model: Arc<Model>,
    /// Initial configuration.
    pub initial: Vec<f64>,
    /// Whether the base placement of `initial` was given (otherwise it is lowered onto
    /// the planar contacts' surfaces).
    pub initial_base_given: bool,
    /// Torque limits (3) from the effort limits.
    pub torque_limits: bool,
    /// Torque bounds `(row, lower, upper)` (N·m, or N for a prismatic joint) that
    /// replace the effort limits ±e of those torque rows when `torque_limits` is on;
    /// equal bounds impose a torque (e.g. a lever that must be held at 20 N·m). Rows are
    /// those of [`postura_robot::Model::torque_limits`]: joint `j` is row `j`, and the
    /// ball joints' three components follow the joints.
    pub torque_bounds: Vec<(usize, f64, f64)>,
    /// Self-collision (4) with this threshold ε.
    pub self_collision: Option<f64>,
    /// Keep only the self-collision pairs closer than this at the initial posture
    /// (`None`: all pairs). A speed option for postures near the initial one: pairs
    /// farther apart are not constrained.
    pub self_collision_activation: Option<f64>,
    /// Collision shapes (built from the model when `None` and needed).
    pub collision: Option<Arc<CollisionModel>>,
}

/// Shape of an environment object.
#[derive(Debug, Clone)]
pub enum EnvShape {
    /// A plane (optionally a bounded rectangle) — a contact surface and, for collision,
    /// the half-space behind it.
    Plane(Plane),
    /// A convex solid.
    Solid(WorldShape),
    /// A parametric contact surface without collision geometry (superellipsoid,
    /// cylinder, segment; paper Sec. V-A): `placement` maps the surface's frame to world.
    Surface {
        /// The surface in its own frame.
        surface: postura_expr::Surface,
        /// Its frame in world.
        placement: nalgebra::Isometry3<f64>,
    },
}

/// An object of the environment.
#[derive(Debug, Clone)]
pub struct EnvObject {
    /// Name.
    pub name: String,
    /// Shape and placement.
    pub shape: EnvShape,
    /// Environment collision (5) of every robot shape with this object, threshold ε;
    /// `None` for no collision constraint.
    pub collision_margin: Option<f64>,
    /// (robot, link) pairs excluded from collision with this object (besides the links
    /// in contact with it, always excluded).
    pub ignore: Vec<(usize, usize)>,
    /// A free object (paper Sec. V-A): its placement is a variable on R^3 × SO(3), starting
    /// from the shape's placement, and it is in static equilibrium under its weight and
    /// the reactions of the robots' contacts on it. `None`: fixed in the world.
    pub free: Option<FreeBody>,
}

/// The inertial data of a free object ([`EnvObject::free`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FreeBody {
    /// Mass (kg).
    pub mass: f64,
    /// Centre of mass in the object's frame (the frame of its shape's placement).
    pub center_of_mass: Vector3<f64>,
}

/// Friction cone model (7).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ConeModel {
    /// The exact cone as smooth inequalities.
    Exact,
    /// The inscribed linearized pyramid with this many faces.
    Pyramid(usize),
}

/// Where the contact force acts and how it is constrained.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Support {
    /// The force pushes along `normal` (world) only (n·f ≥ 0), with friction `(μ, model)`
    /// if given.
    Unilateral {
        /// Unit normal pointing into the robot (world).
        normal: Vector3<f64>,
        /// Friction coefficient and cone model.
        friction: Option<(f64, ConeModel)>,
    },
    /// Any force (and couple, for a 6-D wrench): a grasp.
    Bilateral,
}

/// Geometry of a contact.
#[derive(Debug, Clone)]
pub enum ContactGeometry {
    /// Planar contact (25) on a plane environment object; its corners inside the
    /// surface when it is bounded.
    Planar {
        /// Index of the environment object.
        surface: usize,
    },
    /// The contact point on a plane environment object (inside it when bounded).
    PointOnPlane {
        /// Index of the environment object.
        surface: usize,
    },
    /// The contact frame at a point F(u) of an environment object's surface, chosen by
    /// the solver through the contact-location variable u on the surface's manifold
    /// (Sec. V-A, eq. 26): the frame's origin at O(u) and, except on a segment, its z
    /// axis along the normal z(u) (eq. 25 written with F(u)); a plane's corners inside
    /// its bounds.
    OnSurface {
        /// Index of the environment object (plane, sphere, capsule, parametric surface,
        /// or a box with `face`).
        surface: usize,
        /// Starting value of u (`None`: the parameter nearest the contact frame's origin
        /// in the initial posture).
        start: Option<Vec<f64>>,
        /// On a box: the face the contact is on (a bounded plane).
        face: Option<BoxFace>,
    },
    /// The contact frame C at a frame D on a link of another robot (Sec. V-B, robots in
    /// contact with each other): C's origin at D's origin (or, with `slide`, anywhere on
    /// D's x axis within ±`slide` of it: a contact-location variable s, and the force kept
    /// orthogonal to that axis), and with `orientation` C's axes along D's. The contact's
    /// wrench acts on the robot of C; the other robot receives its opposite at the same
    /// points.
    OnRobot {
        /// Index of the other robot.
        robot: usize,
        /// Link index in the other robot's model.
        link: usize,
        /// The frame D in that link: rotation and origin.
        frame: (Matrix3<f64>, Vector3<f64>),
        /// Whether C's orientation is D's too.
        orientation: bool,
        /// Half length (m) of the segment of D's x axis the contact slides on.
        slide: Option<f64>,
    },
    /// The contact frame at a world placement (position, and orientation if given).
    Fixed {
        /// Target position (world).
        position: Vector3<f64>,
        /// Target rotation (world), if the orientation is fixed too.
        rotation: Option<Matrix3<f64>>,
    },
}

/// A face of a box object: the one whose outward normal is ±(its axis `axis`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BoxFace {
    /// The box axis (0: x, 1: y, 2: z) the face is normal to.
    pub axis: usize,
    /// Whether the outward normal is +axis (else −axis).
    pub positive: bool,
}

impl BoxFace {
    /// The face named `+x`, `-x`, `+y`, `-y`, `+z` or `-z`.
    pub fn parse(name: &str) -> Option<BoxFace> {
        let (sign, axis) = name.split_at(name.len().min(1));
        let positive = match sign {
            "+" => true,
            "-" => false,
            _ => return None,
        };
        let axis = ["x", "y", "z"].iter().position(|a| *a == axis)?;
        Some(BoxFace { axis, positive })
    }

    /// The face's plane frame in the box frame (x, y in the face, z its outward normal,
    /// origin at its centre) and its half extents, for a box of `half_extents`.
    pub fn plane(&self, half_extents: &Vector3<f64>) -> (Matrix3<f64>, Vector3<f64>, [f64; 2]) {
        let (a, b) = ((self.axis + 1) % 3, (self.axis + 2) % 3);
        let (u, v) = if self.positive { (a, b) } else { (b, a) };
        let mut z = Vector3::zeros();
        z[self.axis] = if self.positive { 1.0 } else { -1.0 };
        let mut x = Vector3::zeros();
        x[u] = 1.0;
        let mut y = Vector3::zeros();
        y[v] = 1.0;
        let r = Matrix3::from_columns(&[x, y, z]);
        (
            r,
            z * half_extents[self.axis],
            [half_extents[u], half_extents[v]],
        )
    }
}

/// The wrench variable of a contact.
#[derive(Debug, Clone, PartialEq)]
pub enum WrenchModel {
    /// One point force (R^3) per corner, corners given in the contact frame.
    Corners(Vec<Vector3<f64>>),
    /// One force (R^3) at the contact point.
    Force,
    /// A force and a couple (R^6) at the contact point.
    Wrench,
}

/// A contact between a robot link and the environment.
#[derive(Debug, Clone)]
pub struct ContactSpec {
    /// Name.
    pub name: String,
    /// Robot index.
    pub robot: usize,
    /// Link index in the robot's model.
    pub link: usize,
    /// Contact frame in the link frame: rotation and origin.
    pub frame: (Matrix3<f64>, Vector3<f64>),
    /// Geometry constraint.
    pub geometry: ContactGeometry,
    /// Wrench variable.
    pub wrench: WrenchModel,
    /// Unilateral (with friction) or bilateral.
    pub support: Support,
}

/// A task (constraint) on a robot.
#[derive(Debug, Clone)]
pub enum TaskSpec {
    /// Frame position on the selected world axes (and/or orientation) equal to a target.
    Frame {
        /// Robot index.
        robot: usize,
        /// Link index.
        link: usize,
        /// Frame in the link: rotation and origin.
        frame: (Matrix3<f64>, Vector3<f64>),
        /// Target position and the axes it constrains.
        position: Option<(Vector3<f64>, [bool; 3])>,
        /// Target rotation.
        rotation: Option<Matrix3<f64>>,
    },
    /// Centre of mass within `[lower, upper]` on each axis (equal bounds for a target,
    /// ±∞ for a free axis).
    Com {
        /// Robot index.
        robot: usize,
        /// Lower bounds (world).
        lower: [f64; 3],
        /// Upper bounds (world).
        upper: [f64; 3],
    },
    /// Gaze: the target point on the optical axis (z of the frame) of a camera frame.
    Gaze {
        /// Robot index.
        robot: usize,
        /// Link index.
        link: usize,
        /// Camera frame in the link (its z is the optical axis).
        frame: (Matrix3<f64>, Vector3<f64>),
        /// Point to look at (world).
        target: Vector3<f64>,
    },
    /// A force or couple of a contact's wrench within `[lower, upper]` (paper Sec. V-B):
    /// a component along a direction, the magnitude, or the couple about an axis. The
    /// contact's robot must have torque limits ([`ForceFeature`]).
    Force {
        /// Contact index.
        contact: usize,
        /// What is bounded.
        feature: ForceFeature,
        /// Lower bound (N, or N·m for a couple; −∞ for none).
        lower: f64,
        /// Upper bound (N, or N·m; +∞ for none).
        upper: f64,
    },
}

/// A quantity of a contact's wrench (the wrench the environment applies to the robot at
/// the origin of the contact frame C).
///
/// Bounding a contact force is only meaningful with torque limits: without them the
/// contacts can exchange internal forces of any size (two hands pushing on two opposite
/// walls balance each other whatever they push with), so any force is reached by some
/// posture, which says nothing about whether the robot can produce it. Problems with a
/// force task on a robot without torque limits are refused.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ForceFeature {
    /// The force's component along a unit direction (N), given in the world or in C.
    Along {
        /// Unit direction.
        direction: Vector3<f64>,
        /// Whether `direction` is written in the contact frame C (else in the world).
        in_contact_frame: bool,
    },
    /// The force's magnitude (N); written `‖f‖²` within the squared bounds.
    Magnitude,
    /// The couple about a unit axis through C's origin (N·m), given in the world or in C.
    Couple {
        /// Unit axis.
        axis: Vector3<f64>,
        /// Whether `axis` is written in the contact frame C (else in the world).
        in_contact_frame: bool,
    },
}

/// A cost term; the cost is their sum.
#[derive(Debug, Clone)]
pub enum CostSpec {
    /// Distance to a reference configuration (joints; base with `base_weight`).
    Posture {
        /// Robot index.
        robot: usize,
        /// Weight on the joints.
        weight: f64,
        /// Weight on the base placement.
        base_weight: f64,
        /// Reference configuration (full).
        reference: Vec<f64>,
    },
    /// Sum of squared contact forces, all contacts.
    Forces {
        /// Weight.
        weight: f64,
    },
    /// Sum of squared joint torques divided by their effort limits.
    Torques {
        /// Robot index.
        robot: usize,
        /// Weight.
        weight: f64,
    },
    /// Desired force (34) on a contact.
    DesiredForce {
        /// Contact index.
        contact: usize,
        /// Direction d (world).
        direction: Vector3<f64>,
        /// Desired value ξ_d (N).
        value: f64,
        /// Weight.
        weight: f64,
    },
    /// A quantity of a contact's wrench near a value (paper Sec. V-B, the cost form of the
    /// force tasks): `w (q − value)²` with q the force along a direction, its magnitude
    /// ‖f‖, or the couple about an axis ([`ForceFeature`]), in N (N·m).
    Force {
        /// Contact index.
        contact: usize,
        /// The quantity.
        feature: ForceFeature,
        /// Its desired value (N, or N·m).
        value: f64,
        /// Weight w (per N², or (N·m)²).
        weight: f64,
    },
    /// The placement of a free object (paper Sec. VI-C): near a target, or pushed along a
    /// direction.
    ObjectPosition {
        /// Index of the free object in [`PostureSpec::environment`].
        object: usize,
        /// The goal.
        goal: ObjectGoal,
        /// Weight w.
        weight: f64,
    },
}

/// What an object-placement cost asks of a free object's frame origin O.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ObjectGoal {
    /// Near a target point p: `w ‖O − p‖²` (m²).
    Target(Vector3<f64>),
    /// As far as possible along a unit direction d: `−w d·O` (m).
    Along(Vector3<f64>),
}

/// The whole description of a posture problem.
#[derive(Debug, Clone, Default)]
pub struct PostureSpec {
    /// Robots.
    pub robots: Vec<RobotSpec>,
    /// Environment objects.
    pub environment: Vec<EnvObject>,
    /// Contacts.
    pub contacts: Vec<ContactSpec>,
    /// Tasks.
    pub tasks: Vec<TaskSpec>,
    /// Costs.
    pub costs: Vec<CostSpec>,
    /// Solver settings, retries and variable scaling.
    pub settings: PostureSettings,
}
