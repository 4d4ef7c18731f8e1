//! The independent verifier of a posture (paper Sec. V, constraints (2)–(7), (25)): a
//! [`PostureSolution`] is checked against the physics and the geometry of its problem
//! description, recomputed from the robot layer only (forward kinematics, centre of mass,
//! inverse statics, collision distances), never through the solver's constraint
//! functions. What the model approximates, the verifier measures exactly: the true friction
//! cone ‖f_t‖ ≤ μ f_n (the model may use an inscribed pyramid) and the true rotation angle
//! of orientation targets (the model's orientation residual also vanishes at rotations by
//! π).
//!
//! Every check reports its worst value, the tolerance it was held to and whether it
//! passed, and names the offending contact, joint, link or pair ([`Check`]). A value is
//! an excess: the check passes when `value ≤ tolerance` (a residual's norm, a distance off
//! a surface, how far a joint is past its limit, how far a force is outside its cone; a
//! negative value is a slack).
//!
//! The checks work on bodies with wrenches ([`equilibrium_checks`]): each robot, and each
//! free object at its solved placement (the solution's problem has its free objects
//! moved there).

use crate::problem::*;
use crate::solution::PostureSolution;
use crate::Plane;
use nalgebra::{Matrix3, Vector3};
use postura_robot::{CollisionModel, ConvexShape, Data, ExternalWrench, Model, WorldShape};
use serde_json::{json, Value};

/// Tolerances of [`verify`]. The defaults sit two orders of magnitude above the solver's
/// primal tolerance (1e-8 in the variables' units) so that every converged solution of a
/// correct model passes, and far below any physically meaningful error.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VerifyTolerances {
    /// Positions (m): contact points on their surfaces and inside their bounds, frames at
    /// their targets, task positions, the reported contact points against forward
    /// kinematics.
    pub position: f64,
    /// Angles (rad): contact orientations and orientation targets (the true rotation
    /// angle).
    pub angle: f64,
    /// Joint limits (rad or m past the limit).
    pub joint: f64,
    /// Forces relative to the body's weight m‖g‖: the equilibrium residual (force in N per
    /// N of weight; moment in N·m per N of weight, i.e. m), unilaterality and friction
    /// cones.
    pub wrench: f64,
    /// Torque limits, relative to each joint's effort limit.
    pub torque: f64,
    /// Collision distances (m) below their margins.
    pub distance: f64,
}

impl Default for VerifyTolerances {
    fn default() -> Self {
        VerifyTolerances {
            position: 1e-6,
            angle: 1e-6,
            joint: 1e-8,
            wrench: 1e-6,
            torque: 1e-6,
            distance: 1e-6,
        }
    }
}

/// What a [`Check`] checks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum CheckKind {
    /// The solution matches its problem (robots, contacts, configuration sizes) and its
    /// configuration is valid (finite, a rotation matrix for a free-flyer base).
    Configuration,
    /// Static equilibrium (6): the norm of the resultant force of gravity at the CoM and
    /// every contact wrench on the body.
    EquilibriumForce,
    /// Static equilibrium (6): the norm of the resultant moment about the body's CoM.
    EquilibriumMoment,
    /// Joint limits (2).
    JointLimits,
    /// Torque limits (3), torques by inverse statics from the contact wrenches.
    TorqueLimits,
    /// Unilaterality: the normal force f_n ≥ 0 at every point force.
    Unilaterality,
    /// Friction cones (7): ‖f_t‖ ≤ μ f_n at every point force (the true cone).
    FrictionCone,
    /// The reported contact point and corner points against forward kinematics.
    ContactReport,
    /// The reported resultant force of a corner contact against the sum of its corner
    /// forces.
    ContactResultant,
    /// Contact points (the frame origin and every corner) on their plane.
    ContactOnSurface,
    /// Contact points inside a bounded surface.
    ContactInBounds,
    /// A planar contact's frame z axis along the surface normal (angle).
    ContactOrientation,
    /// A fixed contact's frame origin at its target position (or a contact between
    /// robots: at the other robot's frame, or on its sliding axis).
    ContactPosition,
    /// A fixed contact's frame rotation against its target (true rotation angle).
    ContactRotation,
    /// A sliding contact's force along the axis it slides on (which must vanish).
    ContactSlidingForce,
    /// Collision between two robots' shapes.
    RobotCollision,
    /// A frame task's position on its selected axes.
    TaskPosition,
    /// A frame task's rotation against its target (true rotation angle).
    TaskRotation,
    /// A centre-of-mass task's bounds.
    TaskCom,
    /// A gaze task: the target's distance off the optical axis, or behind the camera.
    TaskGaze,
    /// A force task: the contact's force component, magnitude or couple (recomputed from
    /// its point forces and its frame by forward kinematics) outside its bounds.
    TaskForce,
    /// Self-collision (4): the smallest distance of the pairs kept apart, against ε.
    SelfCollision,
    /// Environment collision (5): the smallest distance to an object, against ε.
    EnvironmentCollision,
}

impl CheckKind {
    /// Stable name (JSON).
    pub fn as_str(self) -> &'static str {
        match self {
            CheckKind::Configuration => "configuration",
            CheckKind::EquilibriumForce => "equilibrium_force",
            CheckKind::EquilibriumMoment => "equilibrium_moment",
            CheckKind::JointLimits => "joint_limits",
            CheckKind::TorqueLimits => "torque_limits",
            CheckKind::Unilaterality => "unilaterality",
            CheckKind::FrictionCone => "friction_cone",
            CheckKind::ContactReport => "contact_report",
            CheckKind::ContactResultant => "contact_resultant",
            CheckKind::ContactOnSurface => "contact_on_surface",
            CheckKind::ContactInBounds => "contact_in_bounds",
            CheckKind::ContactOrientation => "contact_orientation",
            CheckKind::ContactPosition => "contact_position",
            CheckKind::ContactRotation => "contact_rotation",
            CheckKind::ContactSlidingForce => "contact_sliding_force",
            CheckKind::RobotCollision => "robot_collision",
            CheckKind::TaskPosition => "task_position",
            CheckKind::TaskRotation => "task_rotation",
            CheckKind::TaskCom => "task_com",
            CheckKind::TaskGaze => "task_gaze",
            CheckKind::TaskForce => "task_force",
            CheckKind::SelfCollision => "self_collision",
            CheckKind::EnvironmentCollision => "environment_collision",
        }
    }
}

/// One check of a [`VerificationReport`].
#[derive(Debug, Clone)]
pub struct Check {
    /// What is checked.
    pub kind: CheckKind,
    /// What it is checked on: `robot 'talos'`, `contact 'left_foot'`, `task 2`, ...
    pub subject: String,
    /// The element with the worst value: a joint, a corner, a link pair (empty when the
    /// check has a single value).
    pub worst: String,
    /// The worst value (an excess: ≤ `tolerance` passes, NaN fails).
    pub value: f64,
    /// The tolerance it is held to, in the unit of `value`.
    pub tolerance: f64,
    /// Unit of `value` and `tolerance`.
    pub unit: &'static str,
    /// Whether it passed.
    pub passed: bool,
    /// Witness points (world) of a collision check's worst pair: on the robot's shape,
    /// then on the other shape (or the plane).
    pub witness: Option<[Vector3<f64>; 2]>,
    /// More about the result in words (e.g. pairs skipped and why).
    pub note: String,
}

impl Check {
    pub(crate) fn new(
        kind: CheckKind,
        subject: impl Into<String>,
        worst: impl Into<String>,
        value: f64,
        tolerance: f64,
        unit: &'static str,
    ) -> Check {
        Check {
            kind,
            subject: subject.into(),
            worst: worst.into(),
            value,
            tolerance,
            unit,
            passed: value <= tolerance,
            witness: None,
            note: String::new(),
        }
    }

    pub(crate) fn failed(
        kind: CheckKind,
        subject: impl Into<String>,
        note: impl Into<String>,
    ) -> Check {
        let mut c = Check::new(kind, subject, "", f64::NAN, 0.0, "");
        c.note = note.into();
        c
    }

    /// The check as a JSON object (docs/formats.md, "verification").
    pub fn to_json(&self) -> Value {
        let finite = |v: f64| if v.is_finite() { json!(v) } else { Value::Null };
        let mut o = json!({
            "check": self.kind.as_str(),
            "subject": self.subject,
            "worst": self.worst,
            "value": finite(self.value),
            "tolerance": finite(self.tolerance),
            "unit": self.unit,
            "passed": self.passed,
        });
        if let Some([a, b]) = &self.witness {
            o["witness_points_world"] = json!([a.as_slice(), b.as_slice()]);
        }
        if !self.note.is_empty() {
            o["note"] = json!(self.note);
        }
        o
    }

    /// One line for people.
    pub fn line(&self) -> String {
        let mut s = format!(
            "{} {} {}: {:.3e} {} (tolerance {:.1e})",
            if self.passed { "ok  " } else { "FAIL" },
            self.kind.as_str(),
            self.subject,
            self.value,
            self.unit,
            self.tolerance
        );
        if !self.worst.is_empty() {
            s.push_str(&format!(" at {}", self.worst));
        }
        if !self.note.is_empty() {
            s.push_str(&format!("; {}", self.note));
        }
        s
    }
}

/// The result of [`verify`]: every check, in order robot by robot (configuration, joint
/// limits, contacts, equilibrium, torques, tasks, collisions).
#[derive(Debug, Clone)]
pub struct VerificationReport {
    /// The tolerances used.
    pub tolerances: VerifyTolerances,
    /// The checks.
    pub checks: Vec<Check>,
}

impl VerificationReport {
    /// Whether every check passed.
    pub fn passed(&self) -> bool {
        self.checks.iter().all(|c| c.passed)
    }
    /// The checks that failed.
    pub fn failures(&self) -> impl Iterator<Item = &Check> {
        self.checks.iter().filter(|c| !c.passed)
    }
    /// The checks of one kind.
    pub fn of_kind(&self, kind: CheckKind) -> impl Iterator<Item = &Check> {
        self.checks.iter().filter(move |c| c.kind == kind)
    }
    /// Whether some check of this kind failed.
    pub fn fails(&self, kind: CheckKind) -> bool {
        self.of_kind(kind).any(|c| !c.passed)
    }
    /// The report as JSON: `{"verified": bool, "failed": [...], "tolerances": {...},
    /// "checks": [...]}` (docs/formats.md, "verification").
    pub fn to_json(&self) -> Value {
        let t = &self.tolerances;
        json!({
            "verified": self.passed(),
            "failed": self.failures().map(|c| format!("{} {}", c.kind.as_str(), c.subject)).collect::<Vec<_>>(),
            "tolerances": {
                "position_m": t.position, "angle_rad": t.angle, "joint": t.joint,
                "wrench_per_weight": t.wrench, "torque_per_effort": t.torque,
                "distance_m": t.distance,
            },
            "checks": self.checks.iter().map(Check::to_json).collect::<Vec<_>>(),
        })
    }
    /// "verified (N checks)" or one line per failed check.
    pub fn summary(&self) -> String {
        if self.passed() {
            return format!("verified ({} checks passed)\n", self.checks.len());
        }
        let mut s = format!(
            "NOT verified: {} of {} checks failed\n",
            self.failures().count(),
            self.checks.len()
        );
        for c in self.failures() {
            s.push_str("  ");
            s.push_str(&c.line());
            s.push('\n');
        }
        s
    }
}

/// Checks a solution against its problem ([`PostureSolution::spec`]) with the robot layer
/// only; see the module documentation. Never panics: a solution that cannot be evaluated
/// (wrong sizes, NaN) gets failed checks naming what is wrong.
pub fn verify(solution: &PostureSolution, tolerances: &VerifyTolerances) -> VerificationReport {
    let spec = &*solution.spec;
    let mut report = VerificationReport {
        tolerances: *tolerances,
        checks: Vec::new(),
    };
    if solution.robots.len() != spec.robots.len() || solution.contacts.len() != spec.contacts.len()
    {
        report.checks.push(Check::failed(
            CheckKind::Configuration,
            "solution",
            format!(
                "{} robots and {} contacts, the problem has {} and {}",
                solution.robots.len(),
                solution.contacts.len(),
                spec.robots.len(),
                spec.contacts.len()
            ),
        ));
        return report;
    }
    for ri in 0..spec.robots.len() {
        verify_robot(solution, ri, tolerances, &mut report.checks);
    }
    for oi in 0..spec.environment.len() {
        crate::verify_object::object_checks(solution, oi, tolerances, &mut report.checks);
    }
    for a in 0..spec.robots.len() {
        for b in a + 1..spec.robots.len() {
            report
                .checks
                .extend(crate::verify_robots::robot_collision_check(
                    solution, a, b, tolerances,
                ));
        }
    }
    report
}

/// A contact of a body, recomputed at the solution: its frame in world and its point
/// forces (or force and couple) at their world points.
pub(crate) struct ContactState {
    pub(crate) origin: Vector3<f64>,
    pub(crate) rotation: Matrix3<f64>,
    /// (world point, force) per corner, or the single force at the origin.
    pub(crate) forces: Vec<(Vector3<f64>, Vector3<f64>)>,
    pub(crate) couple: Vector3<f64>,
    /// The reported location of a surface contact.
    pub(crate) surface: Option<crate::solution::SurfaceLocation>,
}

fn verify_robot(sol: &PostureSolution, ri: usize, tol: &VerifyTolerances, out: &mut Vec<Check>) {
    let spec = &*sol.spec;
    let rs = &spec.robots[ri];
    let model = &rs.model;
    let subject = format!("robot '{}'", rs.name);
    let x = &sol.robots[ri].configuration;
    let mut data = Data::new(model);
    if let Err(e) = configuration_check(model, x, tol) {
        out.push(Check::failed(CheckKind::Configuration, &subject, e));
        return;
    }
    if let Err(e) = model.forward_kinematics(&mut data, x) {
        out.push(Check::failed(
            CheckKind::Configuration,
            &subject,
            e.to_string(),
        ));
        return;
    }
    out.push(Check::new(
        CheckKind::Configuration,
        &subject,
        "",
        0.0,
        0.0,
        "",
    ));
    out.push(joint_limits(model, x, &subject, tol));
    // (contact index, link it acts on, state).
    let mut states: Vec<(usize, usize, ContactState)> = Vec::new();
    for (ci, c) in spec.contacts.iter().enumerate() {
        if c.robot != ri {
            continue;
        }
        match contact_state(sol, ci, model, &data, tol, out) {
            Some(s) => {
                contact_checks(sol, c, &s, tol, out);
                states.push((ci, c.link, s));
            }
            None => return,
        }
    }
    // The reactions of other robots' contacts on this one: their point forces, at the
    // points their own kinematics puts them, with the opposite sign.
    let own = states.len();
    for ci in spec.reactions_on(ri) {
        let c = &spec.contacts[ci];
        let ContactGeometry::OnRobot { link, .. } = c.geometry else {
            continue;
        };
        match crate::verify_robots::reaction_state(sol, ci, tol) {
            Ok(s) => states.push((ci, link, s)),
            Err(e) => {
                out.push(Check::failed(
                    CheckKind::ContactReport,
                    format!("contact '{}'", c.name),
                    e,
                ));
                return;
            }
        }
    }
    let com = match model.center_of_mass(&mut data) {
        Ok(c) => c,
        Err(e) => {
            out.push(Check::failed(
                CheckKind::EquilibriumForce,
                &subject,
                e.to_string(),
            ));
            return;
        }
    };
    if model.is_free_flyer() {
        let wrenches: Vec<(Vector3<f64>, Vector3<f64>, Vector3<f64>)> = states
            .iter()
            .flat_map(|(_, _, s)| {
                let couple = s.couple;
                s.forces.iter().enumerate().map(move |(k, (p, f))| {
                    (*p, *f, if k == 0 { couple } else { Vector3::zeros() })
                })
            })
            .collect();
        out.extend(equilibrium_checks(
            &subject,
            model.total_mass(),
            model.gravity(),
            com,
            &wrenches,
            tol,
        ));
    }
    if rs.torque_limits {
        out.push(torque_limits(rs, &mut data, &states, &subject, tol));
    }
    let weight = (model.total_mass() * model.gravity().norm()).max(1.0);
    force_task_checks(spec, &states[..own], weight, tol, out);
    let at = RobotAt {
        spec,
        robot: ri,
        data: &data,
        com,
        tol,
    };
    for (ti, t) in spec.tasks.iter().enumerate() {
        task_checks(&at, ti, t, out);
    }
    collision_checks(&at, out);
}

fn configuration_check(model: &Model, x: &[f64], tol: &VerifyTolerances) -> Result<(), String> {
    model.check_configuration(x).map_err(|e| e.to_string())?;
    if x.iter().any(|v| !v.is_finite()) {
        return Err("configuration is not finite".into());
    }
    if model.is_free_flyer() {
        let r = Matrix3::from_column_slice(&x[3..12]);
        let err = (r.transpose() * r - Matrix3::identity()).norm();
        if err > tol.angle || r.determinant() <= 0.0 {
            return Err(format!(
                "base rotation is not a rotation matrix (‖RᵀR − I‖ = {err:.2e}, det {:.3})",
                r.determinant()
            ));
        }
    }
    Ok(())
}

fn joint_limits(model: &Model, x: &[f64], subject: &str, tol: &VerifyTolerances) -> Check {
    let off = model.base_repr();
    let (mut worst, mut name) = (f64::NEG_INFINITY, String::new());
    for (j, info) in model.joints().iter().enumerate() {
        let q = x[off + j];
        let excess = (info.lower - q).max(q - info.upper);
        if excess > worst || excess.is_nan() {
            worst = if excess.is_nan() { f64::NAN } else { excess };
            name = format!(
                "joint '{}' = {q:.6} in [{}, {}]",
                info.name, info.lower, info.upper
            );
        }
    }
    for (b, info) in model.ball_joints().iter().enumerate() {
        let angle = rotation_angle(&model.ball_rotation(x, b));
        let excess = angle - info.max_angle;
        if excess > worst || excess.is_nan() {
            worst = if excess.is_nan() { f64::NAN } else { excess };
            name = format!(
                "ball joint '{}' turned by {angle:.6} rad, at most {}",
                info.name, info.max_angle
            );
        }
    }
    if model.joints().is_empty() && model.ball_joints().is_empty() {
        worst = 0.0;
    }
    Check::new(
        CheckKind::JointLimits,
        subject,
        name,
        worst,
        tol.joint,
        "rad or m",
    )
}

pub use postura_robot::spatial::rotation_angle;

/// The angle between two vectors, in [0, π].
fn vector_angle(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    a.cross(b).norm().atan2(a.dot(b))
}

pub(crate) fn contact_state(
    sol: &PostureSolution,
    ci: usize,
    model: &Model,
    data: &Data,
    tol: &VerifyTolerances,
    out: &mut Vec<Check>,
) -> Option<ContactState> {
    let c = &sol.spec.contacts[ci];
    let rep = &sol.contacts[ci];
    let subject = format!("contact '{}'", c.name);
    let (lr, lp) = model.link_placement(data, c.link);
    let origin = lp + lr * c.frame.1;
    let rotation = lr * c.frame.0;
    let points: Vec<Vector3<f64>> = match &c.wrench {
        WrenchModel::Corners(cs) => cs.iter().map(|k| origin + rotation * k).collect(),
        WrenchModel::Force | WrenchModel::Wrench => vec![origin],
    };
    let (forces, couple) = match &c.wrench {
        WrenchModel::Wrench => (vec![(origin, rep.force_world)], rep.torque_world),
        _ => {
            if rep.point_forces.len() != points.len() {
                out.push(Check::failed(
                    CheckKind::ContactReport,
                    subject,
                    format!(
                        "{} point forces, the contact has {}",
                        rep.point_forces.len(),
                        points.len()
                    ),
                ));
                return None;
            }
            let f = points
                .iter()
                .zip(&rep.point_forces)
                .map(|(p, (_, f))| (*p, *f))
                .collect();
            (f, Vector3::zeros())
        }
    };
    // The reported points against forward kinematics.
    let mut worst = (
        (rep.point_world - origin).norm(),
        "frame origin".to_string(),
    );
    for (k, (p, (rp, _))) in points.iter().zip(&rep.point_forces).enumerate() {
        let d = (rp - p).norm();
        if d > worst.0 || d.is_nan() {
            worst = (d, format!("corner {k}"));
        }
    }
    out.push(Check::new(
        CheckKind::ContactReport,
        &subject,
        worst.1,
        worst.0,
        tol.position,
        "m",
    ));
    if !matches!(c.wrench, WrenchModel::Wrench) {
        let weight = model.total_mass() * model.gravity().norm();
        let sum: Vector3<f64> = forces.iter().map(|(_, f)| f).sum();
        let moment: Vector3<f64> = forces.iter().map(|(p, f)| (p - origin).cross(f)).sum();
        let e = (sum - rep.force_world)
            .norm()
            .max((moment - rep.torque_world).norm());
        out.push(Check::new(
            CheckKind::ContactResultant,
            &subject,
            "",
            e,
            tol.wrench * weight.max(1.0),
            "N or N·m",
        ));
    }
    Some(ContactState {
        origin,
        rotation,
        forces,
        couple,
        surface: rep.surface.clone(),
    })
}

/// The plane of a surface contact on `surface` (a plane object, or a box's `face`).
fn surface_plane_at(spec: &PostureSpec, surface: usize, face: Option<BoxFace>) -> Option<Plane> {
    if face.is_none() {
        return surface_plane(spec, surface);
    }
    let (s, place) = crate::surfaces::contact_surface_at(spec, surface, face).ok()?;
    let postura_expr::Surface::Plane { half_extents } = s else {
        return None;
    };
    let r = place.rotation.to_rotation_matrix().into_inner();
    Some(Plane {
        origin: place.translation.vector,
        normal: r.column(2).into_owned(),
        u: r.column(0).into_owned(),
        v: r.column(1).into_owned(),
        half_extents,
    })
}

fn surface_plane(spec: &PostureSpec, surface: usize) -> Option<Plane> {
    match spec.environment.get(surface).map(|o| &o.shape) {
        Some(EnvShape::Plane(p)) => Some(*p),
        _ => None,
    }
}

/// The worst of `(value, element)` pairs (NaN is worst).
fn worst_of(items: impl IntoIterator<Item = (f64, String)>) -> (f64, String) {
    let mut best = (f64::NEG_INFINITY, String::new());
    for (v, name) in items {
        if v > best.0 || v.is_nan() {
            best = (if v.is_nan() { f64::NAN } else { v }, name);
            if v.is_nan() {
                break;
            }
        }
    }
    best
}

fn point_names(s: &ContactState, corners: bool) -> Vec<(Vector3<f64>, String)> {
    let mut v = vec![(s.origin, "frame origin".to_string())];
    if corners {
        v.extend(
            s.forces
                .iter()
                .enumerate()
                .map(|(k, (p, _))| (*p, format!("corner {k}"))),
        );
    }
    v
}

fn plane_checks(
    subject: &str,
    pl: &Plane,
    pts: &[(Vector3<f64>, String)],
    bounded_pts: &[(Vector3<f64>, String)],
    tol: &VerifyTolerances,
    out: &mut Vec<Check>,
) {
    let (v, w) = worst_of(
        pts.iter()
            .map(|(p, n)| ((p - pl.origin).dot(&pl.normal).abs(), n.clone())),
    );
    out.push(Check::new(
        CheckKind::ContactOnSurface,
        subject,
        w,
        v,
        tol.position,
        "m",
    ));
    if let Some([a, b]) = pl.half_extents {
        let (v, w) = worst_of(bounded_pts.iter().map(|(p, n)| {
            let d = p - pl.origin;
            (
                (d.dot(&pl.u).abs() - a).max(d.dot(&pl.v).abs() - b),
                n.clone(),
            )
        }));
        out.push(Check::new(
            CheckKind::ContactInBounds,
            subject,
            w,
            v,
            tol.position,
            "m",
        ));
    }
}

fn contact_checks(
    sol: &PostureSolution,
    c: &ContactSpec,
    s: &ContactState,
    tol: &VerifyTolerances,
    out: &mut Vec<Check>,
) {
    let spec = &*sol.spec;
    let subject = format!("contact '{}'", c.name);
    let corners = matches!(c.wrench, WrenchModel::Corners(_));
    let mut surface_normal = None;
    match &c.geometry {
        ContactGeometry::OnRobot { .. } => {
            surface_normal = crate::verify_robots::robot_contact_checks(sol, c, s, tol, out);
        }
        ContactGeometry::OnSurface { surface, face, .. } => {
            let z = s.rotation.column(2).into_owned();
            let rep = s.surface.as_ref();
            surface_normal = crate::verify_surface::surface_checks(
                spec,
                (*surface, *face),
                &subject,
                (&s.origin, &z),
                rep,
                tol,
                out,
            );
            if let (Some(pl), true) = (surface_plane_at(spec, *surface, *face), corners) {
                let pts = point_names(s, true);
                plane_checks(&subject, &pl, &pts[1..], &pts[1..], tol, out);
            }
        }
        ContactGeometry::Planar { surface } | ContactGeometry::PointOnPlane { surface } => {
            let Some(pl) = surface_plane(spec, *surface) else {
                out.push(Check::failed(
                    CheckKind::ContactOnSurface,
                    subject,
                    format!("surface {surface} is not a plane"),
                ));
                return;
            };
            let planar = matches!(c.geometry, ContactGeometry::Planar { .. });
            let pts = point_names(s, planar && corners);
            let bounded: Vec<_> = if planar && corners {
                pts[1..].to_vec()
            } else {
                pts[..1].to_vec()
            };
            plane_checks(&subject, &pl, &pts, &bounded, tol, out);
            if planar {
                let z = s.rotation.column(2).into_owned();
                out.push(Check::new(
                    CheckKind::ContactOrientation,
                    &subject,
                    "frame z against the surface normal",
                    vector_angle(&z, &pl.normal),
                    tol.angle,
                    "rad",
                ));
            }
        }
        ContactGeometry::Fixed { position, rotation } => {
            out.push(Check::new(
                CheckKind::ContactPosition,
                &subject,
                "",
                (s.origin - position).norm(),
                tol.position,
                "m",
            ));
            if let Some(r) = rotation {
                out.push(Check::new(
                    CheckKind::ContactRotation,
                    &subject,
                    "",
                    rotation_angle(&(r.transpose() * s.rotation)),
                    tol.angle,
                    "rad",
                ));
            }
        }
    }
    if let Support::Unilateral { normal, friction } = c.support {
        let n = surface_normal.unwrap_or(normal).normalize();
        let mu = friction.map_or(0.0, |(m, _)| m);
        let model = &spec.robots[c.robot].model;
        let scale = (model.total_mass() * model.gravity().norm()).max(1.0);
        let name = |k: usize| {
            if corners {
                format!("corner {k}")
            } else {
                "force".to_string()
            }
        };
        let (v, w) = worst_of(
            s.forces
                .iter()
                .enumerate()
                .map(|(k, (_, f))| (-n.dot(f), name(k))),
        );
        out.push(Check::new(
            CheckKind::Unilaterality,
            &subject,
            w,
            v,
            tol.wrench * scale,
            "N",
        ));
        let (v, w) = worst_of(s.forces.iter().enumerate().map(|(k, (_, f))| {
            let fnn = n.dot(f);
            ((f - n * fnn).norm() - mu * fnn, name(k))
        }));
        let mut ch = Check::new(
            CheckKind::FrictionCone,
            &subject,
            w,
            v,
            tol.wrench * scale,
            "N",
        );
        ch.note = format!("‖f_t‖ − μ f_n with μ = {mu}");
        out.push(ch);
    }
}

/// Static equilibrium (6) of a body of mass `mass` under `gravity` with its centre of mass
/// at `com`: the resultant force and the resultant moment about the CoM of its weight and
/// of `wrenches` (world point, force, couple; all world, exerted on the body).
pub fn equilibrium_checks(
    subject: &str,
    mass: f64,
    gravity: Vector3<f64>,
    com: Vector3<f64>,
    wrenches: &[(Vector3<f64>, Vector3<f64>, Vector3<f64>)],
    tol: &VerifyTolerances,
) -> [Check; 2] {
    let weight = (mass * gravity.norm()).max(1.0);
    let mut f = mass * gravity;
    let mut m = Vector3::zeros();
    for (p, fk, ck) in wrenches {
        f += fk;
        m += (p - com).cross(fk) + ck;
    }
    let mut cf = Check::new(
        CheckKind::EquilibriumForce,
        subject,
        "",
        f.norm(),
        tol.wrench * weight,
        "N",
    );
    cf.note = format!(
        "residual ({:.3e}, {:.3e}, {:.3e}) N, weight {weight:.2} N",
        f.x, f.y, f.z
    );
    let mut cm = Check::new(
        CheckKind::EquilibriumMoment,
        subject,
        "",
        m.norm(),
        tol.wrench * weight,
        "N·m",
    );
    cm.note = format!(
        "about the CoM ({:.4}, {:.4}, {:.4}): residual ({:.3e}, {:.3e}, {:.3e}) N·m",
        com.x, com.y, com.z, m.x, m.y, m.z
    );
    [cf, cm]
}

fn torque_limits(
    rs: &RobotSpec,
    data: &mut Data,
    states: &[(usize, usize, ContactState)],
    subject: &str,
    tol: &VerifyTolerances,
) -> Check {
    let model = &*rs.model;
    let mut wrenches = Vec::new();
    for (_, link, s) in states {
        for (k, (p, f)) in s.forces.iter().enumerate() {
            let couple = if k == 0 { s.couple } else { Vector3::zeros() };
            match ExternalWrench::from_world_point(model, data, *link, *p, *f, couple) {
                Ok(w) => wrenches.push(w),
                Err(e) => return Check::failed(CheckKind::TorqueLimits, subject, e.to_string()),
            }
        }
    }
    let tau = match model.static_torques(data, &wrenches) {
        Ok(t) => t.to_vec(),
        Err(e) => return Check::failed(CheckKind::TorqueLimits, subject, e.to_string()),
    };
    let b = model.base_nv();
    let efforts = model.torque_limits();
    let name_of = |j: usize| match model.joints().get(j) {
        Some(info) => format!("joint '{}'", info.name),
        None => {
            let k = j - model.nq();
            let axis = ["x", "y", "z"][k % 3];
            format!("ball joint '{}' ({axis})", model.ball_joints()[k / 3].name)
        }
    };
    // Worst by the excess over each joint's own tolerance; an infinite effort is no
    // limit, a zero one a passive joint (MJCF: no actuator), which holds no torque.
    let mut best: Option<(f64, f64, f64, String)> = None;
    for (j, &effort) in efforts.iter().enumerate() {
        let bound = rs.torque_bounds.iter().find(|x| x.0 == j);
        if effort == f64::INFINITY && bound.is_none() {
            continue;
        }
        let (lo, hi) = bound.map_or((-effort, effort), |x| (x.1, x.2));
        let t = tau[b + j];
        let excess = (lo - t).max(t - hi);
        // Relative to the effort limit, or to the bounds' size where the URDF has none.
        let size = if effort > 0.0 && effort.is_finite() {
            effort
        } else {
            lo.abs().max(hi.abs()).max(1.0)
        };
        let tj = tol.torque * size;
        if best
            .as_ref()
            .is_none_or(|w| excess - tj > w.0 || excess.is_nan())
        {
            best = Some((
                if excess.is_nan() {
                    f64::NAN
                } else {
                    excess - tj
                },
                excess,
                tj,
                format!("{} τ = {t:.6} N·m, bounds [{lo}, {hi}]", name_of(j)),
            ));
        }
    }
    match best {
        Some((_, v, t, w)) => Check::new(CheckKind::TorqueLimits, subject, w, v, t, "N·m"),
        None => Check::new(
            CheckKind::TorqueLimits,
            subject,
            "no limited joint",
            0.0,
            0.0,
            "N·m",
        ),
    }
}

/// A robot at the solution, for the task and collision checks.
struct RobotAt<'a> {
    spec: &'a PostureSpec,
    robot: usize,
    data: &'a Data,
    com: Vector3<f64>,
    tol: &'a VerifyTolerances,
}

impl RobotAt<'_> {
    fn model(&self) -> &Model {
        &self.spec.robots[self.robot].model
    }
    fn frame(
        &self,
        link: usize,
        frame: &(Matrix3<f64>, Vector3<f64>),
    ) -> (Matrix3<f64>, Vector3<f64>) {
        let (lr, lp) = self.model().link_placement(self.data, link);
        (lr * frame.0, lp + lr * frame.1)
    }
}

fn task_checks(at: &RobotAt<'_>, ti: usize, t: &TaskSpec, out: &mut Vec<Check>) {
    let tol = at.tol;
    let subject = format!("task {ti}");
    match t {
        TaskSpec::Frame {
            robot,
            link,
            frame,
            position,
            rotation,
        } if *robot == at.robot => {
            let (r, p) = at.frame(*link, frame);
            if let Some((target, axes)) = position {
                let (v, w) = worst_of(
                    (0..3)
                        .filter(|&k| axes[k])
                        .map(|k| ((p[k] - target[k]).abs(), ["x", "y", "z"][k].to_string())),
                );
                out.push(Check::new(
                    CheckKind::TaskPosition,
                    &subject,
                    w,
                    v,
                    tol.position,
                    "m",
                ));
            }
            if let Some(rt) = rotation {
                out.push(Check::new(
                    CheckKind::TaskRotation,
                    &subject,
                    "",
                    rotation_angle(&(rt.transpose() * r)),
                    tol.angle,
                    "rad",
                ));
            }
        }
        TaskSpec::Com {
            robot,
            lower,
            upper,
        } if *robot == at.robot => {
            let c = at.com;
            let (v, w) = worst_of((0..3).map(|k| {
                let e = (lower[k] - c[k]).max(c[k] - upper[k]);
                (e, format!("{} = {:.6}", ["x", "y", "z"][k], c[k]))
            }));
            out.push(Check::new(
                CheckKind::TaskCom,
                &subject,
                w,
                v,
                tol.position,
                "m",
            ));
        }
        TaskSpec::Gaze {
            robot,
            link,
            frame,
            target,
        } if *robot == at.robot => {
            let (r, p) = at.frame(*link, frame);
            let d = target - p;
            let (a, b, v) = (
                r.column(0).dot(&d),
                r.column(1).dot(&d),
                r.column(2).dot(&d),
            );
            let off = (a * a + b * b).sqrt();
            let (value, worst) = if -v > off {
                (-v, "target behind the camera")
            } else {
                (off, "target off the optical axis")
            };
            out.push(Check::new(
                CheckKind::TaskGaze,
                &subject,
                worst,
                value,
                tol.position,
                "m",
            ));
        }
        _ => {}
    }
}

/// The force tasks on the contacts of `states`: the contact's resultant force and its
/// moment about the contact frame's origin, from the point forces and the couple, against
/// the task's bounds; tolerance `tol.wrench × weight` (N, or N·m).
fn force_task_checks(
    spec: &PostureSpec,
    states: &[(usize, usize, ContactState)],
    weight: f64,
    tol: &VerifyTolerances,
    out: &mut Vec<Check>,
) {
    for (ti, t) in spec.tasks.iter().enumerate() {
        let TaskSpec::Force {
            contact,
            feature,
            lower,
            upper,
        } = t
        else {
            continue;
        };
        let Some((c, s)) = spec.contacts.get(*contact).and_then(|c| {
            states
                .iter()
                .find(|(x, _, _)| x == contact)
                .map(|(_, _, s)| (c, s))
        }) else {
            continue;
        };
        let force: Vector3<f64> = s.forces.iter().map(|(_, f)| f).sum();
        let moment = s.couple
            + s.forces
                .iter()
                .map(|(p, f)| (p - s.origin).cross(f))
                .sum::<Vector3<f64>>();
        let axis = |d: &Vector3<f64>, in_c: bool| if in_c { s.rotation * d } else { *d };
        let (value, unit, what) = match feature {
            ForceFeature::Along {
                direction,
                in_contact_frame,
            } => (force.dot(&axis(direction, *in_contact_frame)), "N", "force"),
            ForceFeature::Magnitude => (force.norm(), "N", "force magnitude"),
            ForceFeature::Couple {
                axis: a,
                in_contact_frame,
            } => (moment.dot(&axis(a, *in_contact_frame)), "N·m", "couple"),
        };
        let excess = (lower - value).max(value - upper).max(0.0);
        let mut check = Check::new(
            CheckKind::TaskForce,
            format!("task {ti}"),
            &c.name,
            excess,
            tol.wrench * weight,
            unit,
        );
        check.note = format!("{what} {value:.9} {unit}, bounds [{lower}, {upper}]");
        out.push(check);
    }
}

/// The lowest point along −n of a shape posed by (r, t), and its height n·p (spheres and
/// capsules exactly, boxes and hulls over their vertices).
fn lowest_point(
    shape: &ConvexShape,
    r: &Matrix3<f64>,
    t: &Vector3<f64>,
    n: &Vector3<f64>,
) -> Option<Vector3<f64>> {
    let world = |p: &Vector3<f64>| t + r * p;
    let pick = |pts: &mut dyn Iterator<Item = Vector3<f64>>| {
        pts.map(|p| world(&p))
            .min_by(|a, b| n.dot(a).total_cmp(&n.dot(b)))
    };
    match shape {
        ConvexShape::Sphere { center, radius } => Some(world(center) - n * *radius),
        ConvexShape::Capsule { a, b, radius } => {
            pick(&mut [*a, *b].into_iter()).map(|p| p - n * *radius)
        }
        ConvexShape::Box { half_extents: h } => pick(&mut (0..8).map(|k| {
            Vector3::new(
                if k & 1 == 0 { -h.x } else { h.x },
                if k & 2 == 0 { -h.y } else { h.y },
                if k & 4 == 0 { -h.z } else { h.z },
            )
        })),
        ConvexShape::Hull(hull) => {
            pick(&mut hull.points().iter().map(|p| Vector3::new(p.x, p.y, p.z)))
        }
    }
}

fn collision_checks(at: &RobotAt<'_>, out: &mut Vec<Check>) {
    let rs = &at.spec.robots[at.robot];
    let need_env = at
        .spec
        .environment
        .iter()
        .any(|o| o.collision_margin.is_some());
    if rs.self_collision.is_none() && !need_env {
        return;
    }
    let subject = format!("robot '{}'", rs.name);
    let Some(cm) = rs.collision.as_deref() else {
        let kind = if rs.self_collision.is_some() {
            CheckKind::SelfCollision
        } else {
            CheckKind::EnvironmentCollision
        };
        out.push(Check::failed(
            kind,
            subject,
            "the problem has no collision model (not built)",
        ));
        return;
    };
    if let Some(eps) = rs.self_collision {
        out.push(self_collision(at, cm, eps, &subject));
    }
    for (oi, o) in at.spec.environment.iter().enumerate() {
        if let Some(eps) = o.collision_margin {
            out.push(environment_collision(at, cm, oi, eps));
        }
    }
}

fn link_name<'a>(model: &'a Model, cm: &CollisionModel, shape: usize) -> &'a str {
    &model.links()[cm.shapes()[shape].link].name
}

/// Self-collision (4) on the SRDF-filtered pairs of the collision model, except the pairs
/// whose shapes are closer than ε at the initial posture: the problem excludes those (its
/// convex approximations cannot separate them). Pairs the problem leaves out for speed
/// (farther than its activation distance at the initial posture) are checked too.
fn self_collision(at: &RobotAt<'_>, cm: &CollisionModel, eps: f64, subject: &str) -> Check {
    let rs = &at.spec.robots[at.robot];
    let model = &*rs.model;
    let mut d0 = Data::new(model);
    if let Err(e) = model.forward_kinematics(&mut d0, &rs.initial) {
        return Check::failed(
            CheckKind::SelfCollision,
            subject,
            format!("initial posture: {e}"),
        );
    }
    let mut worst: Option<(f64, String, [Vector3<f64>; 2])> = None;
    let (mut skipped, mut checked) = (0, 0);
    for &(a, b) in cm.self_collision_pairs() {
        match cm.distance(model, &d0, a, b) {
            Ok(d) if d.distance < eps => {
                skipped += 1;
                continue;
            }
            Ok(_) => {}
            Err(e) => return Check::failed(CheckKind::SelfCollision, subject, e.to_string()),
        }
        let d = match cm.distance(model, at.data, a, b) {
            Ok(d) => d,
            Err(e) => return Check::failed(CheckKind::SelfCollision, subject, e.to_string()),
        };
        checked += 1;
        let v = eps - d.distance;
        if worst.as_ref().is_none_or(|w| v > w.0 || v.is_nan()) {
            let name = format!(
                "'{}' / '{}' at {:.5} m",
                link_name(model, cm, a),
                link_name(model, cm, b),
                d.distance
            );
            worst = Some((v, name, [d.point_a, d.point_b]));
        }
    }
    let mut c = match worst {
        Some((v, name, w)) => {
            let mut c = Check::new(
                CheckKind::SelfCollision,
                subject,
                name,
                v,
                at.tol.distance,
                "m",
            );
            c.witness = Some(w);
            c
        }
        None => Check::new(
            CheckKind::SelfCollision,
            subject,
            "no pair",
            0.0,
            at.tol.distance,
            "m",
        ),
    };
    c.note = format!(
        "ε − distance, ε = {eps} m; {checked} pairs checked, {skipped} overlapping at the initial posture skipped"
    );
    c
}

/// Environment collision (5) of every robot shape with an object, except the links in
/// contact with it (and the links on the same rigid body) and its ignored links, as in the
/// problem; a plane is the half-space behind it.
fn environment_collision(at: &RobotAt<'_>, cm: &CollisionModel, oi: usize, eps: f64) -> Check {
    let spec = at.spec;
    let (ri, o) = (at.robot, &spec.environment[oi]);
    let model = at.model();
    let subject = format!("robot '{}', object '{}'", spec.robots[ri].name, o.name);
    let contact_nodes: Vec<usize> = spec
        .contacts
        .iter()
        .filter(|c| {
            c.robot == ri
                && matches!(c.geometry, ContactGeometry::Planar { surface } | ContactGeometry::PointOnPlane { surface } | ContactGeometry::OnSurface { surface, .. } if surface == oi)
        })
        .map(|c| model.links()[c.link].node)
        .collect();
    let mut worst: Option<(f64, String, [Vector3<f64>; 2])> = None;
    for (si, s) in cm.shapes().iter().enumerate() {
        if contact_nodes.contains(&model.links()[s.link].node) || o.ignore.contains(&(ri, s.link)) {
            continue;
        }
        let (r, t) = model.link_placement(at.data, s.link);
        let (d, w) = match &o.shape {
            EnvShape::Plane(pl) => {
                let Some(p) = lowest_point(&s.shape, &r, &t, &pl.normal) else {
                    continue;
                };
                let h = (p - pl.origin).dot(&pl.normal);
                (h, [p, p - pl.normal * h])
            }
            EnvShape::Solid(ws) => {
                let ws: &WorldShape = ws;
                match cm.distance_to_world(model, at.data, si, ws) {
                    Ok(d) => (d.distance, [d.point_a, d.point_b]),
                    Err(e) => {
                        return Check::failed(
                            CheckKind::EnvironmentCollision,
                            subject,
                            e.to_string(),
                        )
                    }
                }
            }
            EnvShape::Surface { .. } => {
                let Some(ws) = o.collision_solid() else {
                    return Check::failed(
                        CheckKind::EnvironmentCollision,
                        subject,
                        "a segment has no collision shape",
                    );
                };
                match cm.distance_to_world(model, at.data, si, &ws) {
                    Ok(d) => (d.distance, [d.point_a, d.point_b]),
                    Err(e) => {
                        return Check::failed(
                            CheckKind::EnvironmentCollision,
                            subject,
                            e.to_string(),
                        )
                    }
                }
            }
        };
        let v = eps - d;
        if worst.as_ref().is_none_or(|x| v > x.0 || v.is_nan()) {
            worst = Some((
                v,
                format!("link '{}' at {d:.5} m", model.links()[s.link].name),
                w,
            ));
        }
    }
    let mut c = match worst {
        Some((v, name, w)) => {
            let mut c = Check::new(
                CheckKind::EnvironmentCollision,
                &subject,
                name,
                v,
                at.tol.distance,
                "m",
            );
            c.witness = Some(w);
            c
        }
        None => Check::new(
            CheckKind::EnvironmentCollision,
            &subject,
            "no shape",
            0.0,
            at.tol.distance,
            "m",
        ),
    };
    c.note = format!("ε − distance, ε = {eps} m");
    c
}
