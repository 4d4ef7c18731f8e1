//! The problem generator (paper Sec. IV-C): robots, environment, contacts, tasks and
//! costs described as plain Rust values ([`PostureSpec`]), turned into an SQP problem on
//! the product manifold of all their variables, solved, and read back as a
//! [`PostureSolution`].
//!
//! Each free-flyer robot brings R^3 × SO(3) × R^nq (base translation, base rotation,
//! joints with their limits (2) as exact simple bounds), a fixed-base robot R^nq; each
//! contact brings its wrench variable (R^3 per contact point — the corners of a foot
//! sole — or R^6 for a force and couple). The functions are plugged into the product
//! manifold by the SQP's automatic mapping.

use super::functions::*;
use super::state::{shared_robot, SharedRobot};
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use postura_manifold::make;
use postura_robot::{CollisionModel, CollisionOptions, Model, WorldShape};
use postura_sqp::{
    FallbackSolver, Function, Problem, ProblemBuilder, SolveResult, SqpSettings, SqpSolver, Status,
    VariableId,
};
use std::sync::Arc;
use std::time::Instant;

/// Relative initial curvature of the contact-force variables (Sec. III-D's initial
/// quasi-Newton approximation), against 1 for the joints and the base. The forces enter
/// every constraint linearly and the cost only through a small regularization, so the
/// Lagrangian is nearly flat along them (internal forces between contacts above all);
/// starting BFGS at unit curvature there makes it crawl for tens of iterations near the
/// solution. Measured on `bench postures` (4 contacts, 100 problems, seed 1, from n = 0.2):
/// Talos BFGS median 58 → 20 iterations, G1 62 → 20; 0.003–0.01 all do about as well,
/// 0.001 and below lose the Talos gain. Not used when the cost has a torque term, which
/// weighs the forces through Jᵀf (the `g1_standing` example: 38 → 43 iterations with it).
pub const FORCE_INITIAL_CURVATURE: f64 = 0.005;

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

fn invalid(item: impl Into<String>, message: impl Into<String>) -> PostureError {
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
    /// The contact frame at a world placement (position, and orientation if given).
    Fixed {
        /// Target position (world).
        position: Vector3<f64>,
        /// Target rotation (world), if the orientation is fixed too.
        rotation: Option<Matrix3<f64>>,
    },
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
    /// Solver settings.
    pub settings: SqpSettings,
    /// Settings tried in turn, from the same initial point, when a solve with `settings`
    /// fails ([`postura_sqp::FallbackSolver`]); scenarios default to
    /// [`super::posture_fallback_settings`], an empty list solves once.
    pub fallbacks: Vec<SqpSettings>,
}

/// Variables of one robot in the problem.
#[derive(Debug, Clone)]
struct RobotVars {
    vars: Vec<VariableId>,
    state: SharedRobot,
}

/// A built posture problem, ready to solve.
pub struct PostureProblem {
    spec: PostureSpec,
    problem: Problem,
    robot_vars: Vec<RobotVars>,
    force_vars: Vec<VariableId>,
}

impl std::fmt::Debug for PostureProblem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PostureProblem")
            .field("problem", &self.problem)
            .finish()
    }
}

/// The wrench of a contact at the solution (world, exerted on the robot).
#[derive(Debug, Clone)]
pub struct ContactWrench {
    /// Contact name.
    pub name: String,
    /// Robot name.
    pub robot: String,
    /// Link name.
    pub link: String,
    /// Contact frame origin (world).
    pub point_world: Vector3<f64>,
    /// Total force (world).
    pub force_world: Vector3<f64>,
    /// Couple about `point_world` (world).
    pub torque_world: Vector3<f64>,
    /// Normal for unilateral contacts.
    pub normal_world: Option<Vector3<f64>>,
    /// Friction coefficient where friction applies.
    pub friction_coefficient: Option<f64>,
    /// Point forces of a corner (or single-force) contact: (point, force), world.
    pub point_forces: Vec<(Vector3<f64>, Vector3<f64>)>,
}

/// The posture of a robot at the solution.
#[derive(Debug, Clone)]
pub struct RobotPosture {
    /// Robot name.
    pub name: String,
    /// Robot as given.
    pub source: String,
    /// Fixed base.
    pub fixed_base: bool,
    /// Base translation (world).
    pub translation: Vector3<f64>,
    /// Base rotation quaternion (w, x, y, z).
    pub rotation_wxyz: [f64; 4],
    /// Joint values, in model order, with names.
    pub joints: Vec<(String, f64)>,
    /// The full configuration.
    pub configuration: Vec<f64>,
}

/// A solved (or failed) posture problem.
#[derive(Debug, Clone)]
pub struct PostureSolution {
    /// Termination status.
    pub status: Status,
    /// The solver's message.
    pub message: String,
    /// Iterations (main + restoration).
    pub iterations: usize,
    /// Wall time of the solve (s).
    pub solve_time_s: f64,
    /// Gravity (world).
    pub gravity: Vector3<f64>,
    /// Robots.
    pub robots: Vec<RobotPosture>,
    /// Contacts.
    pub contacts: Vec<ContactWrench>,
    /// Largest constraint violation.
    pub max_constraint_violation: f64,
    /// Final cost.
    pub cost: f64,
    /// Name of the most violated constraint block when not converged.
    pub worst_constraint: Option<String>,
    /// Statuses of the failed attempts when fallback settings were tried, in order (empty
    /// when the first solve converged).
    pub failed_attempts: Vec<Status>,
}

fn quat_wxyz(r: &Matrix3<f64>) -> [f64; 4] {
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*r));
    [q.w, q.i, q.j, q.k]
}

/// Orthonormalizes a rotation matrix (for initial values read from files).
fn orthonormalize(r: &Matrix3<f64>) -> Matrix3<f64> {
    *Rotation3::from_matrix_eps(r, 1e-12, 50, Rotation3::identity()).matrix()
}

impl PostureSpec {
    fn check_robot(&self, item: &str, r: usize) -> Result<(), PostureError> {
        if r < self.robots.len() {
            Ok(())
        } else {
            Err(invalid(
                item,
                format!(
                    "robot index {r} out of range ({} robots)",
                    self.robots.len()
                ),
            ))
        }
    }
    fn plane(&self, item: &str, s: usize) -> Result<Plane, PostureError> {
        match self.environment.get(s).map(|o| &o.shape) {
            Some(EnvShape::Plane(p)) => Ok(*p),
            Some(_) => Err(invalid(
                item,
                format!("surface '{}' is not a plane", self.environment[s].name),
            )),
            None => Err(invalid(item, format!("surface index {s} out of range"))),
        }
    }
    fn wrench_layout(&self, c: &ContactSpec) -> WrenchLayout {
        let (r, p) = c.frame;
        match &c.wrench {
            WrenchModel::Corners(cs) => WrenchLayout {
                link: c.link,
                points: cs.iter().map(|k| p + r * k).collect(),
                with_couple: false,
                scale: self.force_unit(c.robot),
            },
            WrenchModel::Force => WrenchLayout {
                link: c.link,
                points: vec![p],
                with_couple: false,
                scale: self.force_unit(c.robot),
            },
            WrenchModel::Wrench => WrenchLayout {
                link: c.link,
                points: vec![p],
                with_couple: true,
                scale: self.force_unit(c.robot),
            },
        }
    }
    /// The force unit of a robot's contact variables: its weight / 60 (≈ 10 N for a
    /// 60 kg humanoid, the paper's typical force step), at least 1 N.
    pub fn force_unit(&self, robot: usize) -> f64 {
        let m = &self.robots[robot].model;
        (m.total_mass() * m.gravity().norm() / 60.0).max(1.0)
    }

    /// Whether a contact carries weight (unilateral, normal mostly against gravity).
    fn is_support(&self, c: &ContactSpec) -> bool {
        let g = self.robots[c.robot].model.gravity();
        match c.support {
            Support::Unilateral { normal, .. } => {
                g.norm() > 0.0 && normal.dot(&(-g.normalize())) > 0.5
            }
            Support::Bilateral => false,
        }
    }

    /// Builds the SQP problem (Sec. IV-C): variables, constraints, costs, initial guess.
    pub fn build(self) -> Result<PostureProblem, PostureError> {
        let mut spec = self;
        let mut b = ProblemBuilder::new();
        let pb = |item: &str| {
            let item = item.to_string();
            move |source| PostureError::Problem {
                item: item.clone(),
                source,
            }
        };
        // Validate references.
        for c in &spec.contacts {
            let item = format!("contact '{}'", c.name);
            spec.check_robot(&item, c.robot)?;
            if c.link >= spec.robots[c.robot].model.links().len() {
                return Err(invalid(&item, "link index out of range"));
            }
            if let ContactGeometry::Planar { surface } | ContactGeometry::PointOnPlane { surface } =
                c.geometry
            {
                spec.plane(&item, surface)?;
            }
            if let WrenchModel::Corners(cs) = &c.wrench {
                if cs.is_empty() {
                    return Err(invalid(&item, "a corner contact needs at least one corner"));
                }
            }
            if let Support::Unilateral { normal, friction } = c.support {
                if normal.norm().is_nan() || normal.norm() <= 1e-9 {
                    return Err(invalid(&item, "contact normal is zero"));
                }
                if let Some((mu, cone)) = friction {
                    if !(mu.is_finite() && mu >= 0.0) {
                        return Err(invalid(
                            &item,
                            format!("friction coefficient {mu} must be finite and ≥ 0"),
                        ));
                    }
                    if let ConeModel::Pyramid(k) = cone {
                        if k < 3 {
                            return Err(invalid(
                                &item,
                                format!("a friction pyramid needs at least 3 faces, got {k}"),
                            ));
                        }
                    }
                }
            }
            if c.wrench == WrenchModel::Wrench && matches!(c.support, Support::Unilateral { .. }) {
                return Err(invalid(&item, "a force-and-couple wrench contact must be bilateral (use corners for a unilateral planar contact)"));
            }
        }
        // Initial bases lowered onto the planar contacts' surfaces.
        for ri in 0..spec.robots.len() {
            let rs = &spec.robots[ri];
            if !rs.model.is_free_flyer() || rs.initial_base_given {
                continue;
            }
            let mut data = postura_robot::Data::new(&rs.model);
            rs.model
                .forward_kinematics(&mut data, &rs.initial)
                .map_err(|source| PostureError::Robot {
                    item: format!("robot '{}' initial configuration", rs.name),
                    source,
                })?;
            let mut shift = Vector3::zeros();
            let mut count = 0.0;
            for c in spec.contacts.iter().filter(|c| c.robot == ri) {
                if let ContactGeometry::Planar { surface } = c.geometry {
                    let pl = spec.plane("", surface)?;
                    let p = rs.model.link_point_world(&data, c.link, &c.frame.1);
                    shift -= pl.normal * (p - pl.origin).dot(&pl.normal);
                    count += 1.0;
                }
            }
            if count > 0.0 {
                let s = shift / count;
                let r = &mut spec.robots[ri];
                for k in 0..3 {
                    r.initial[k] += s[k];
                }
            }
        }
        // Robot variables.
        let mut robot_vars = Vec::new();
        for rs in &spec.robots {
            let item = format!("robot '{}'", rs.name);
            let m = &rs.model;
            rs.model
                .check_configuration(&rs.initial)
                .map_err(|source| PostureError::Robot {
                    item: item.clone(),
                    source,
                })?;
            let mut vars = Vec::new();
            let off = m.base_repr();
            if m.is_free_flyer() {
                let t = b
                    .add_variable(
                        &format!("{} base translation", rs.name),
                        make::real(3),
                        &rs.initial[0..3],
                    )
                    .map_err(pb(&item))?;
                b.set_typical_step(t, &[0.05; 3]).map_err(pb(&item))?;
                let rot = orthonormalize(&Matrix3::from_column_slice(&rs.initial[3..12]));
                let r = b
                    .add_variable(
                        &format!("{} base rotation", rs.name),
                        make::so3(),
                        rot.as_slice(),
                    )
                    .map_err(pb(&item))?;
                b.set_typical_step(r, &[0.1; 3]).map_err(pb(&item))?;
                vars.push(t);
                vars.push(r);
            }
            let nq = m.nq();
            let q = b
                .add_variable(
                    &format!("{} joints", rs.name),
                    make::real(nq),
                    &rs.initial[off..],
                )
                .map_err(pb(&item))?;
            let (lo, hi) = m.joint_limits();
            let lo: Vec<f64> = lo.iter().zip(&hi).map(|(l, h)| l.min(*h)).collect();
            let hi: Vec<f64> = lo.iter().zip(&hi).map(|(l, h)| l.max(*h)).collect();
            b.set_bounds(q, &lo, &hi).map_err(pb(&item))?;
            b.set_typical_step(q, &vec![0.1; nq]).map_err(pb(&item))?;
            vars.push(q);
            robot_vars.push(RobotVars {
                vars,
                state: shared_robot(Arc::clone(m)),
            });
        }
        // Contact wrench variables with the weight shared between the supports.
        let supports: Vec<usize> = (0..spec.contacts.len())
            .filter(|&i| spec.is_support(&spec.contacts[i]))
            .collect();
        let mut force_vars = Vec::new();
        // A torque cost weighs the forces through Jᵀf: the Lagrangian is not flat along
        // them then, and they keep the unit initial curvature.
        let torque_cost = spec
            .costs
            .iter()
            .any(|c| matches!(c, CostSpec::Torques { .. }));
        for (ci, c) in spec.contacts.iter().enumerate() {
            let item = format!("contact '{}'", c.name);
            let layout = spec.wrench_layout(c);
            let n = layout.variable_size();
            let model = &spec.robots[c.robot].model;
            let weight = model.total_mass() * model.gravity().norm();
            let mut init = vec![0.0; n];
            let same_robot_supports = supports
                .iter()
                .filter(|&&s| spec.contacts[s].robot == c.robot)
                .count();
            if supports.contains(&ci) && same_robot_supports > 0 {
                let up = -model.gravity().normalize();
                let pts = n / 3;
                let share = weight / same_robot_supports as f64 / pts as f64 / layout.scale;
                for p in 0..pts {
                    for k in 0..3 {
                        init[3 * p + k] = share * up[k];
                    }
                }
            }
            let v = b
                .add_variable(&format!("{} wrench", c.name), make::real(n), &init)
                .map_err(pb(&item))?;
            b.set_typical_step(v, &vec![1.0; n]).map_err(pb(&item))?;
            if !torque_cost {
                b.set_initial_curvature(v, &vec![FORCE_INITIAL_CURVATURE; n])
                    .map_err(pb(&item))?;
            }
            force_vars.push(v);
        }
        // Constraints per contact: geometry and friction.
        for (ci, c) in spec.contacts.iter().enumerate() {
            let item = format!("contact '{}'", c.name);
            let rv = &robot_vars[c.robot];
            let (rot, pos) = c.frame;
            match &c.geometry {
                ContactGeometry::Planar { surface } => {
                    let pl = spec.plane(&item, *surface)?;
                    let corners = match &c.wrench {
                        WrenchModel::Corners(cs) => cs.clone(),
                        _ => vec![Vector3::zeros()],
                    };
                    let f = PlanarContact::new(
                        format!("{} planar contact", c.name),
                        rv.state.clone(),
                        c.link,
                        rot,
                        pos,
                        pl,
                        corners,
                    );
                    let (lo, hi) = f.bounds();
                    b.add_constraint(f, &rv.vars, &lo, &hi).map_err(pb(&item))?;
                }
                ContactGeometry::PointOnPlane { surface } => {
                    let pl = spec.plane(&item, *surface)?;
                    let f = PointOnPlane::new(
                        format!("{} point on plane", c.name),
                        rv.state.clone(),
                        c.link,
                        pos,
                        pl,
                    );
                    let (lo, hi) = f.bounds();
                    b.add_constraint(f, &rv.vars, &lo, &hi).map_err(pb(&item))?;
                }
                ContactGeometry::Fixed { position, rotation } => {
                    let f = FrameTarget::new(
                        format!("{} fixed contact", c.name),
                        rv.state.clone(),
                        c.link,
                        rot,
                        pos,
                        Some((*position, [true; 3])),
                        *rotation,
                    );
                    let m = f.output_size();
                    b.add_constraint(f, &rv.vars, &vec![0.0; m], &vec![0.0; m])
                        .map_err(pb(&item))?;
                }
            }
            if let Support::Unilateral { normal, friction } = c.support {
                let pts = spec.wrench_layout(c).variable_size() / 3;
                let f = match friction {
                    Some((mu, ConeModel::Exact)) => FrictionCone::new(
                        format!("{} friction cone", c.name),
                        pts,
                        normal,
                        mu,
                        None,
                    ),
                    Some((mu, ConeModel::Pyramid(k))) => FrictionCone::new(
                        format!("{} friction pyramid", c.name),
                        pts,
                        normal,
                        mu,
                        Some(k),
                    ),
                    // Frictionless: the force along the normal only (a zero-width cone).
                    None => FrictionCone::new(
                        format!("{} frictionless contact", c.name),
                        pts,
                        normal,
                        0.0,
                        Some(4),
                    ),
                };
                let (lo, hi) = f.bounds();
                b.add_constraint(f, &[force_vars[ci]], &lo, &hi)
                    .map_err(pb(&item))?;
            }
        }
        // Statics per robot: equilibrium (6) and torque limits (3).
        for (ri, rs) in spec.robots.iter().enumerate() {
            let item = format!("robot '{}' statics", rs.name);
            let rv = &robot_vars[ri];
            let eq = rs.model.is_free_flyer();
            if !eq && !rs.torque_limits {
                continue;
            }
            let (layouts, args) = spec.robot_wrench_args(ri, rv, &force_vars);
            let unit = spec.force_unit(ri);
            let f = Statics::new(
                format!("{} statics", rs.name),
                rv.state.clone(),
                layouts,
                eq,
                rs.torque_limits,
                unit,
            );
            let m = f.output_size();
            let mut lo = vec![0.0; m];
            let mut hi = vec![0.0; m];
            if rs.torque_limits {
                let base = if eq { 6 } else { 0 };
                for (j, e) in rs.model.effort_limits().iter().enumerate() {
                    let e = if *e > 0.0 { *e } else { f64::INFINITY };
                    lo[base + j] = -e / unit;
                    hi[base + j] = e / unit;
                }
            }
            b.add_constraint(f, &args, &lo, &hi).map_err(pb(&item))?;
        }
        // Collisions.
        for (ri, rs) in spec.robots.iter_mut().enumerate() {
            let need_env = spec
                .environment
                .iter()
                .any(|o| o.collision_margin.is_some());
            if rs.self_collision.is_none() && !need_env {
                continue;
            }
            let item = format!("robot '{}' collision", rs.name);
            if rs.collision.is_none() {
                let opts = CollisionOptions {
                    skip_unusable_meshes: true,
                    ..CollisionOptions::default()
                };
                let cm = CollisionModel::build(&rs.model, opts).map_err(|source| {
                    PostureError::Robot {
                        item: item.clone(),
                        source,
                    }
                })?;
                rs.collision = Some(Arc::new(cm));
            }
            let cm = rs.collision.clone().expect("built above");
            let rv = &robot_vars[ri];
            if let Some(eps) = rs.self_collision {
                // Pairs whose fitted shapes already overlap (closer than ε) in the initial
                // posture are treated like the SRDF's always-in-contact pairs: the convex
                // approximation cannot separate them (e.g. a capsule over a hip and the
                // pelvis), so they are excluded.
                let mut data = postura_robot::Data::new(&rs.model);
                rs.model
                    .forward_kinematics(&mut data, &rs.initial)
                    .map_err(|source| PostureError::Robot {
                        item: item.clone(),
                        source,
                    })?;
                let pairs: Vec<(usize, usize)> = cm
                    .self_collision_pairs()
                    .iter()
                    .copied()
                    .filter(|&(a, c)| {
                        cm.distance(&rs.model, &data, a, c).is_ok_and(|d| {
                            d.distance >= eps
                                && rs
                                    .self_collision_activation
                                    .is_none_or(|act| d.distance <= act)
                        })
                    })
                    .collect();
                if !pairs.is_empty() {
                    let m = pairs.len();
                    let f = SelfCollision::new(rv.state.clone(), cm.clone(), pairs);
                    b.add_constraint(f, &rv.vars, &vec![eps; m], &vec![f64::INFINITY; m])
                        .map_err(pb(&item))?;
                }
            }
            let mut pairs = Vec::new();
            let mut lo = Vec::new();
            for (oi, o) in spec.environment.iter().enumerate() {
                let Some(eps) = o.collision_margin else {
                    continue;
                };
                for (si, s) in cm.shapes().iter().enumerate() {
                    let in_contact = spec.contacts.iter().any(|c| {
                        c.robot == ri
                            && c.link == s.link
                            && matches!(c.geometry, ContactGeometry::Planar { surface } | ContactGeometry::PointOnPlane { surface } if surface == oi)
                    });
                    // Links in contact share a rigid body with their contact frame: exclude
                    // every link on the same node too.
                    let node = rs.model.links()[s.link].node;
                    let same_node_contact = spec.contacts.iter().any(|c| {
                        c.robot == ri
                            && rs.model.links()[c.link].node == node
                            && matches!(c.geometry, ContactGeometry::Planar { surface } | ContactGeometry::PointOnPlane { surface } if surface == oi)
                    });
                    if in_contact || same_node_contact || o.ignore.contains(&(ri, s.link)) {
                        continue;
                    }
                    let obs = match &o.shape {
                        EnvShape::Plane(p) => Obstacle::Plane(*p),
                        EnvShape::Solid(w) => Obstacle::Solid(w.clone()),
                    };
                    pairs.push((si, obs));
                    lo.push(eps);
                }
            }
            if !pairs.is_empty() {
                let m = pairs.len();
                let f = EnvironmentCollision::new(rv.state.clone(), cm.clone(), pairs);
                b.add_constraint(f, &rv.vars, &lo, &vec![f64::INFINITY; m])
                    .map_err(pb(&item))?;
            }
        }
        // Tasks.
        for (ti, t) in spec.tasks.iter().enumerate() {
            let item = format!("task {ti}");
            match t {
                TaskSpec::Frame {
                    robot,
                    link,
                    frame,
                    position,
                    rotation,
                } => {
                    spec.check_robot(&item, *robot)?;
                    if position.is_none() && rotation.is_none() {
                        return Err(invalid(
                            &item,
                            "a frame task needs a target position or rotation",
                        ));
                    }
                    let rv = &robot_vars[*robot];
                    let f = FrameTarget::new(
                        format!("task {ti} frame target"),
                        rv.state.clone(),
                        *link,
                        frame.0,
                        frame.1,
                        *position,
                        *rotation,
                    );
                    let m = f.output_size();
                    b.add_constraint(f, &rv.vars, &vec![0.0; m], &vec![0.0; m])
                        .map_err(pb(&item))?;
                }
                TaskSpec::Com {
                    robot,
                    lower,
                    upper,
                } => {
                    spec.check_robot(&item, *robot)?;
                    let axes: Vec<usize> = (0..3)
                        .filter(|&k| lower[k].is_finite() || upper[k].is_finite())
                        .collect();
                    if axes.is_empty() {
                        return Err(invalid(
                            &item,
                            "a centre-of-mass task needs at least one bounded axis",
                        ));
                    }
                    let lo: Vec<f64> = axes.iter().map(|&k| lower[k]).collect();
                    let hi: Vec<f64> = axes.iter().map(|&k| upper[k]).collect();
                    let rv = &robot_vars[*robot];
                    let f = ComPosition::new(
                        format!("task {ti} centre of mass"),
                        rv.state.clone(),
                        axes,
                    );
                    b.add_constraint(f, &rv.vars, &lo, &hi).map_err(pb(&item))?;
                }
                TaskSpec::Gaze {
                    robot,
                    link,
                    frame,
                    target,
                } => {
                    spec.check_robot(&item, *robot)?;
                    let rv = &robot_vars[*robot];
                    let f = Gaze::new(
                        format!("task {ti} gaze"),
                        rv.state.clone(),
                        *link,
                        frame.0,
                        frame.1,
                        *target,
                    );
                    b.add_constraint(f, &rv.vars, &[0.0, 0.0, 0.0], &[0.0, 0.0, f64::INFINITY])
                        .map_err(pb(&item))?;
                }
            }
        }
        // Costs.
        for (k, c) in spec.costs.iter().enumerate() {
            let item = format!("cost {k}");
            match c {
                CostSpec::Posture {
                    robot,
                    weight,
                    base_weight,
                    reference,
                } => {
                    spec.check_robot(&item, *robot)?;
                    let rs = &spec.robots[*robot];
                    if reference.len() != rs.model.repr_size() {
                        return Err(invalid(
                            &item,
                            format!(
                                "reference has {} numbers, the robot's configuration {}",
                                reference.len(),
                                rs.model.repr_size()
                            ),
                        ));
                    }
                    let f = PostureCost::new(
                        *weight,
                        *base_weight,
                        reference.clone(),
                        rs.model.is_free_flyer(),
                    );
                    b.add_cost(f, &robot_vars[*robot].vars).map_err(pb(&item))?;
                }
                CostSpec::Forces { weight } => {
                    // One term per robot (each with its force unit).
                    for ri in 0..spec.robots.len() {
                        let vars: Vec<VariableId> = spec
                            .contacts
                            .iter()
                            .enumerate()
                            .filter(|(_, c)| c.robot == ri)
                            .map(|(k, _)| force_vars[k])
                            .collect();
                        if !vars.is_empty() {
                            b.add_cost(ForceCost::new(*weight, spec.force_unit(ri)), &vars)
                                .map_err(pb(&item))?;
                        }
                    }
                }
                CostSpec::Torques { robot, weight } => {
                    spec.check_robot(&item, *robot)?;
                    let rv = &robot_vars[*robot];
                    let (layouts, args) = spec.robot_wrench_args(*robot, rv, &force_vars);
                    let scale: Vec<f64> = spec.robots[*robot]
                        .model
                        .effort_limits()
                        .iter()
                        .map(|e| if *e > 0.0 && e.is_finite() { *e } else { 1.0 })
                        .collect();
                    b.add_cost(
                        TorqueCost::new(rv.state.clone(), layouts, *weight, scale),
                        &args,
                    )
                    .map_err(pb(&item))?;
                }
                CostSpec::DesiredForce {
                    contact,
                    direction,
                    value,
                    weight,
                } => {
                    let cs = spec
                        .contacts
                        .get(*contact)
                        .ok_or_else(|| invalid(&item, "contact index out of range"))?;
                    if direction.norm().is_nan() || direction.norm() <= 1e-9 {
                        return Err(invalid(&item, "direction is zero"));
                    }
                    let pts = match &cs.wrench {
                        WrenchModel::Corners(c) => c.len(),
                        _ => 1,
                    };
                    if cs.wrench == WrenchModel::Wrench {
                        // The force is the first 3 numbers of the 6: same as one point.
                    }
                    b.add_cost(
                        DesiredForce::new(
                            *weight,
                            *direction,
                            *value,
                            pts,
                            spec.force_unit(cs.robot),
                        ),
                        &[force_vars[*contact]],
                    )
                    .map_err(pb(&item))?;
                }
            }
        }
        let problem = b.build().map_err(pb("problem"))?;
        Ok(PostureProblem {
            spec,
            problem,
            robot_vars,
            force_vars,
        })
    }

    fn robot_wrench_args(
        &self,
        ri: usize,
        rv: &RobotVars,
        force_vars: &[VariableId],
    ) -> (Vec<WrenchLayout>, Vec<VariableId>) {
        let mut layouts = Vec::new();
        let mut args = rv.vars.clone();
        for (ci, c) in self.contacts.iter().enumerate() {
            if c.robot == ri {
                layouts.push(self.wrench_layout(c));
                args.push(force_vars[ci]);
            }
        }
        (layouts, args)
    }
}

impl PostureProblem {
    /// The specification it was built from.
    pub fn spec(&self) -> &PostureSpec {
        &self.spec
    }
    /// The underlying SQP problem.
    pub fn problem(&self) -> &Problem {
        &self.problem
    }
    /// Mutable SQP problem (e.g. to change the initial point).
    pub fn problem_mut(&mut self) -> &mut Problem {
        &mut self.problem
    }

    /// Solves with the spec's settings, then its fallbacks while the solves fail.
    pub fn solve(&mut self) -> PostureSolution {
        let mut solver = self.fallback_solver();
        self.solve_with_fallback(&mut solver).0
    }

    /// A solver for the spec's settings followed by its fallbacks (reuse it across solves
    /// to keep its workspaces).
    pub fn fallback_solver(&self) -> FallbackSolver {
        let attempts = std::iter::once(&self.spec.settings)
            .chain(&self.spec.fallbacks)
            .cloned()
            .collect();
        FallbackSolver::new(attempts).expect("the primary settings are always there")
    }

    /// Solves with a given solver (reuse it across solves to keep its workspaces) and
    /// returns the solution and the raw solver result.
    pub fn solve_with(&mut self, solver: &mut SqpSolver) -> (PostureSolution, SolveResult) {
        let t0 = Instant::now();
        let r = solver.solve(&mut self.problem);
        let time = t0.elapsed().as_secs_f64();
        (self.read_solution(&r, time), r)
    }

    /// Solves with a fallback solver (settings tried in turn from the same initial point
    /// while the solves fail); the time and the counters cover every attempt.
    pub fn solve_with_fallback(
        &mut self,
        solver: &mut FallbackSolver,
    ) -> (PostureSolution, SolveResult) {
        let t0 = Instant::now();
        let r = solver.solve(&mut self.problem);
        let time = t0.elapsed().as_secs_f64();
        (self.read_solution(&r, time), r)
    }

    /// Reads robots' postures and contact wrenches from a solver result.
    pub fn read_solution(&self, r: &SolveResult, time: f64) -> PostureSolution {
        let x = &r.x;
        let mut robots = Vec::new();
        let mut configs = Vec::new();
        for (ri, rs) in self.spec.robots.iter().enumerate() {
            let rv = &self.robot_vars[ri];
            let mut cfg = Vec::with_capacity(rs.model.repr_size());
            for v in &rv.vars {
                cfg.extend_from_slice(self.problem.variable_value(x, *v));
            }
            let (t, q) = if rs.model.is_free_flyer() {
                (
                    Vector3::new(cfg[0], cfg[1], cfg[2]),
                    quat_wxyz(&Matrix3::from_column_slice(&cfg[3..12])),
                )
            } else {
                (Vector3::zeros(), [1.0, 0.0, 0.0, 0.0])
            };
            let off = rs.model.base_repr();
            let joints = rs
                .model
                .joints()
                .iter()
                .enumerate()
                .map(|(j, info)| (info.name.clone(), cfg[off + j]))
                .collect();
            robots.push(RobotPosture {
                name: rs.name.clone(),
                source: rs.source.clone(),
                fixed_base: !rs.model.is_free_flyer(),
                translation: t,
                rotation_wxyz: q,
                joints,
                configuration: cfg.clone(),
            });
            configs.push(cfg);
        }
        let mut contacts = Vec::new();
        for (ci, c) in self.spec.contacts.iter().enumerate() {
            let rs = &self.spec.robots[c.robot];
            let mut data = postura_robot::Data::new(&rs.model);
            let ok = rs
                .model
                .forward_kinematics(&mut data, &configs[c.robot])
                .is_ok();
            let (lr, lp) = if ok {
                rs.model.link_placement(&data, c.link)
            } else {
                (Matrix3::identity(), Vector3::zeros())
            };
            let origin = lp + lr * c.frame.1;
            let layout = self.spec.wrench_layout(c);
            let f: Vec<f64> = self
                .problem
                .variable_value(x, self.force_vars[ci])
                .iter()
                .map(|v| v * layout.scale)
                .collect();
            let mut force = Vector3::zeros();
            let mut torque = Vector3::zeros();
            let mut point_forces = Vec::new();
            if layout.with_couple {
                force = Vector3::new(f[0], f[1], f[2]);
                torque = Vector3::new(f[3], f[4], f[5]);
            } else {
                for (k, p) in layout.points.iter().enumerate() {
                    let pw = lp + lr * p;
                    let fk = Vector3::new(f[3 * k], f[3 * k + 1], f[3 * k + 2]);
                    force += fk;
                    torque += (pw - origin).cross(&fk);
                    point_forces.push((pw, fk));
                }
            }
            let (normal, mu) = match c.support {
                Support::Unilateral { normal, friction } => (
                    Some(normal.normalize()),
                    Some(friction.map_or(0.0, |(m, _)| m)),
                ),
                Support::Bilateral => (None, None),
            };
            contacts.push(ContactWrench {
                name: c.name.clone(),
                robot: rs.name.clone(),
                link: rs.model.links()[c.link].name.clone(),
                point_world: origin,
                force_world: force,
                torque_world: torque,
                normal_world: normal,
                friction_coefficient: mu,
                point_forces,
            });
        }
        let worst = if r.status.is_converged() {
            None
        } else {
            let lo = self.problem.lower();
            let hi = self.problem.upper();
            let mut best = (0.0, None);
            for (i, v) in r.constraint_values.iter().enumerate() {
                let viol = (lo[i] - v).max(v - hi[i]).max(0.0);
                if viol > best.0 || v.is_nan() {
                    best = (if v.is_nan() { f64::INFINITY } else { viol }, Some(i));
                }
            }
            best.1.and_then(|i| {
                self.problem
                    .constraint_name_of_row(i)
                    .map(|s| s.to_string())
            })
        };
        PostureSolution {
            status: r.status,
            message: r.message.clone(),
            iterations: r.iterations,
            solve_time_s: time,
            gravity: self
                .spec
                .robots
                .first()
                .map_or(Vector3::new(0.0, 0.0, -9.81), |r| r.model.gravity()),
            robots,
            contacts,
            max_constraint_violation: r.max_violation,
            cost: r.cost,
            worst_constraint: worst,
            failed_attempts: r.failed_attempts.clone(),
        }
    }
}

impl PostureSolution {
    /// The result JSON of ../shared/DESIGN.md ("Posture result"), with extensions:
    /// `fixed_base`, `message`, `cost`, per-contact `name` and `point_forces`.
    pub fn to_json(&self) -> serde_json::Value {
        use serde_json::{json, Map, Value};
        let robots: Vec<Value> = self
            .robots
            .iter()
            .map(|r| {
                let mut joints = Map::new();
                for (n, v) in &r.joints {
                    joints.insert(n.clone(), json!(v));
                }
                let mut o = Map::new();
                o.insert("name".into(), json!(r.name));
                o.insert("urdf".into(), json!(r.source));
                if r.fixed_base {
                    o.insert("fixed_base".into(), json!(true));
                }
                o.insert("base".into(), json!({"translation": r.translation.as_slice(), "rotation_wxyz": r.rotation_wxyz}));
                o.insert("joints".into(), Value::Object(joints));
                Value::Object(o)
            })
            .collect();
        let contacts: Vec<Value> = self
            .contacts
            .iter()
            .map(|c| {
                let mut o = Map::new();
                o.insert("name".into(), json!(c.name));
                o.insert("robot".into(), json!(c.robot));
                o.insert("link".into(), json!(c.link));
                o.insert("point_world".into(), json!(c.point_world.as_slice()));
                o.insert("force_world".into(), json!(c.force_world.as_slice()));
                o.insert("torque_world".into(), json!(c.torque_world.as_slice()));
                if let Some(n) = c.normal_world {
                    o.insert("normal_world".into(), json!(n.as_slice()));
                }
                if let Some(mu) = c.friction_coefficient {
                    o.insert("friction_coefficient".into(), json!(mu));
                }
                if !c.point_forces.is_empty() {
                    let pts: Vec<Value> = c.point_forces.iter().map(|(p, f)| json!({"point_world": p.as_slice(), "force_world": f.as_slice()})).collect();
                    o.insert("point_forces".into(), Value::Array(pts));
                }
                Value::Object(o)
            })
            .collect();
        let finite = |v: f64| if v.is_finite() { json!(v) } else { Value::Null };
        json!({
            "status": self.status.as_str(),
            "message": self.message,
            "iterations": self.iterations,
            "solve_time_s": self.solve_time_s,
            "failed_attempts": self.failed_attempts.iter().map(|s| s.as_str()).collect::<Vec<_>>(),
            "gravity_world": self.gravity.as_slice(),
            "robots": robots,
            "contacts": contacts,
            "max_constraint_violation": finite(self.max_constraint_violation),
            "cost": finite(self.cost),
        })
    }

    /// A short human-readable summary.
    pub fn summary(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let _ = writeln!(
            s,
            "status: {} ({} iterations, {:.1} ms, max violation {:.2e}, cost {:.4})",
            self.status,
            self.iterations,
            self.solve_time_s * 1e3,
            self.max_constraint_violation,
            self.cost
        );
        if !self.failed_attempts.is_empty() {
            let list: Vec<&str> = self.failed_attempts.iter().map(|s| s.as_str()).collect();
            let _ = writeln!(
                s,
                "  attempts that failed (settings, then fallbacks): {} (iterations and time cover every attempt)",
                list.join(", ")
            );
        }
        if !self.status.is_converged() {
            let _ = writeln!(s, "  {}", self.message);
            if let Some(w) = &self.worst_constraint {
                let _ = writeln!(s, "  most violated constraint: {w}");
            }
        }
        for r in &self.robots {
            if r.fixed_base {
                let _ = writeln!(
                    s,
                    "robot {} (fixed base), {} joints",
                    r.name,
                    r.joints.len()
                );
            } else {
                let t = r.translation;
                let _ = writeln!(
                    s,
                    "robot {}: base at ({:.3}, {:.3}, {:.3}), {} joints",
                    r.name,
                    t.x,
                    t.y,
                    t.z,
                    r.joints.len()
                );
            }
        }
        for c in &self.contacts {
            let f = c.force_world;
            let p = c.point_world;
            let _ = writeln!(
                s,
                "contact {:<14} {:<18} at ({:.3}, {:.3}, {:.3}) force ({:8.2}, {:8.2}, {:8.2}) N",
                c.name, c.link, p.x, p.y, p.z, f.x, f.y, f.z
            );
        }
        s
    }
}
