//! The solution of a posture problem: each robot's posture and each contact's wrench,
//! read from the solver's result, with its result JSON (docs/formats.md, "Posture result")
//! and a one-screen summary.

use super::build::*;
use super::problem::*;
use nalgebra::{Isometry3, Matrix3, Rotation3, UnitQuaternion, Vector3};
use postura_sqp::{KktResiduals, Phase, SolveResult, Status};
use std::sync::Arc;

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
    /// Where a surface contact is (Sec. V-A): its location variable and F(u).
    pub surface: Option<SurfaceLocation>,
}

/// The location of a surface contact at the solution.
#[derive(Debug, Clone)]
pub struct SurfaceLocation {
    /// The environment object.
    pub object: String,
    /// Its surface type (`plane`, `sphere`, ...).
    pub kind: &'static str,
    /// The location variable u (on the surface's manifold).
    pub u: Vec<f64>,
    /// O(u), world.
    pub point_world: Vector3<f64>,
    /// The surface normal z(u), world.
    pub normal_world: Vector3<f64>,
}

/// The placement of a free object at the solution.
#[derive(Debug, Clone)]
pub struct ObjectPlacement {
    /// Object name.
    pub name: String,
    /// Index in the problem's environment.
    pub object: usize,
    /// Translation of the object's frame (world).
    pub translation: Vector3<f64>,
    /// Rotation quaternion (w, x, y, z) of the object's frame.
    pub rotation_wxyz: [f64; 4],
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
    /// Ball-joint rotations as unit quaternions (w, x, y, z), in model order, with names.
    pub ball_joints: Vec<(String, [f64; 4])>,
    /// The full configuration.
    pub configuration: Vec<f64>,
}

/// The robots and free objects at one iterate of a solve ([`PostureSolution::trace`]).
#[derive(Debug, Clone)]
pub struct TraceFrame {
    /// The iteration that reached this point (0: the start).
    pub iteration: usize,
    /// The phase of the step that reached it.
    pub phase: Phase,
    /// Each robot's posture.
    pub robots: Vec<RobotPosture>,
    /// Each free object's placement.
    pub objects: Vec<ObjectPlacement>,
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
    /// The free objects at their solved placements.
    pub objects: Vec<ObjectPlacement>,
    /// Largest constraint violation.
    pub max_constraint_violation: f64,
    /// Unscaled KKT residuals (16) at the returned point: stationarity, complementarity
    /// and the largest multiplier (`status` says whether (16) held only because the
    /// multipliers are huge).
    pub kkt: KktResiduals,
    /// Final cost.
    pub cost: f64,
    /// Name of the most violated constraint block when not converged.
    pub worst_constraint: Option<String>,
    /// Statuses of the failed attempts when fallback settings were tried, in order (empty
    /// when the first solve converged).
    pub failed_attempts: Vec<Status>,
    /// The path of the returned attempt, start first (empty unless the solver recorded
    /// its iterates, [`postura_sqp::SqpSettings::record_iterates`]).
    pub trace: Vec<TraceFrame>,
    /// The problem it solves (robot models, surfaces, friction, collision models and
    /// margins, targets), its free objects moved to their solved placements: what
    /// [`crate::verify()`] checks the solution against.
    pub spec: Arc<PostureSpec>,
}

fn quat_wxyz(r: &Matrix3<f64>) -> [f64; 4] {
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*r));
    [q.w, q.i, q.j, q.k]
}

impl PostureProblem {
    /// Each contact's wrench variables at the point `x` of the problem (e.g. its initial
    /// point), in N, world coordinates, exerted on the robot: 3 numbers per corner force
    /// (corner contacts), the force (single-force contacts), or the force and the couple
    /// about the contact frame origin (6, wrench contacts).
    pub fn contact_forces(&self, x: &[f64]) -> Vec<Vec<f64>> {
        self.spec
            .contacts
            .iter()
            .zip(&self.force_vars)
            .map(|(c, v)| {
                let scale = self.spec.wrench_layout(c).scale;
                self.problem
                    .variable_value(x, *v)
                    .iter()
                    .map(|f| f * scale)
                    .collect()
            })
            .collect()
    }

    /// The location of surface contact `ci` at the point `x` of the problem, on the
    /// environment of `posed` (the free objects at their placements in `x`).
    fn surface_location(
        &self,
        posed: &PostureSpec,
        x: &[f64],
        ci: usize,
    ) -> Option<SurfaceLocation> {
        let v = (*self.surface_vars.get(ci)?)?;
        let ContactGeometry::OnSurface { surface, face, .. } = posed.contacts[ci].geometry else {
            return None;
        };
        let u = self.problem.variable_value(x, v).to_vec();
        let (s, _) = crate::surfaces::contact_surface_at(posed, surface, face).ok()?;
        let (p, r) = crate::surfaces::location(posed, surface, face, &u)?;
        Some(SurfaceLocation {
            object: posed.environment[surface].name.clone(),
            kind: s.kind_name(),
            u,
            point_world: p,
            normal_world: r.column(2).into_owned(),
        })
    }

    /// The free objects' placements at the point `x` of the problem, with their
    /// isometries.
    fn object_placements(&self, x: &[f64]) -> Vec<(ObjectPlacement, Isometry3<f64>)> {
        let mut placements = Vec::new();
        for (oi, ids) in self.object_vars.iter().enumerate() {
            let Some([t, r]) = ids else { continue };
            let iso = crate::objects::object_isometry(
                self.problem.variable_value(x, *t),
                self.problem.variable_value(x, *r),
            );
            let q = iso.rotation;
            let placement = ObjectPlacement {
                name: self.spec.environment[oi].name.clone(),
                object: oi,
                translation: iso.translation.vector,
                rotation_wxyz: [q.w, q.i, q.j, q.k],
            };
            placements.push((placement, iso));
        }
        placements
    }

    /// The free objects' placements at the point `x` of the problem, and the spec with
    /// its free objects moved there (the spec itself when it has none).
    fn posed_objects(&self, x: &[f64]) -> (Vec<ObjectPlacement>, Arc<PostureSpec>) {
        let placements = self.object_placements(x);
        if placements.is_empty() {
            return (Vec::new(), Arc::clone(&self.spec));
        }
        let mut spec = (*self.spec).clone();
        for (p, iso) in &placements {
            spec.environment[p.object].set_placement(iso);
        }
        (
            placements.into_iter().map(|(p, _)| p).collect(),
            Arc::new(spec),
        )
    }

    /// Each robot's posture at the point `x` of the problem.
    pub fn robot_postures(&self, x: &[f64]) -> Vec<RobotPosture> {
        let mut robots = Vec::new();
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
            let ball_joints = rs
                .model
                .ball_joints()
                .iter()
                .enumerate()
                .map(|(b, info)| {
                    (
                        info.name.clone(),
                        quat_wxyz(&rs.model.ball_rotation(&cfg, b)),
                    )
                })
                .collect();
            robots.push(RobotPosture {
                name: rs.name.clone(),
                source: rs.source.clone(),
                fixed_base: !rs.model.is_free_flyer(),
                translation: t,
                rotation_wxyz: q,
                joints,
                ball_joints,
                configuration: cfg,
            });
        }
        robots
    }

    /// The path of a solve recorded with [`postura_sqp::SqpSettings::record_iterates`]:
    /// the robots' postures and the free objects' placements at each iterate.
    pub fn trace(&self, r: &SolveResult) -> Vec<TraceFrame> {
        r.iterates
            .iter()
            .map(|it| TraceFrame {
                iteration: it.iteration,
                phase: it.phase,
                robots: self.robot_postures(&it.x),
                objects: self
                    .object_placements(&it.x)
                    .into_iter()
                    .map(|(p, _)| p)
                    .collect(),
            })
            .collect()
    }

    /// The point of the problem with the given robot configurations (one per robot, the
    /// layout of [`RobotPosture::configuration`]) and contact forces (one per contact, the
    /// layout of [`PostureProblem::contact_forces`]); every other variable keeps its
    /// initial value. The numbers are written as given, neither projected nor clamped to
    /// bounds, so that [`crate::verify()`] judges a point that another solver returned.
    pub fn point_with(
        &self,
        configurations: &[&[f64]],
        forces: &[&[f64]],
    ) -> Result<Vec<f64>, PostureError> {
        let count = |what: &str, given: usize, expected: usize| {
            crate::problem::invalid(what, format!("{given} given, the problem has {expected}"))
        };
        if configurations.len() != self.spec.robots.len() {
            return Err(count(
                "configurations",
                configurations.len(),
                self.spec.robots.len(),
            ));
        }
        if forces.len() != self.spec.contacts.len() {
            return Err(count(
                "contact forces",
                forces.len(),
                self.spec.contacts.len(),
            ));
        }
        let mut x = self.problem.initial_point().to_vec();
        let manifold = self.problem.manifold();
        for (ri, cfg) in configurations.iter().enumerate() {
            let rs = &self.spec.robots[ri];
            if cfg.len() != rs.model.repr_size() {
                return Err(count(
                    &format!("robot '{}': configuration numbers", rs.name),
                    cfg.len(),
                    rs.model.repr_size(),
                ));
            }
            let mut at = 0;
            for v in &self.robot_vars[ri].vars {
                let r = manifold.repr_range(v.0);
                let n = r.len();
                x[r].copy_from_slice(&cfg[at..at + n]);
                at += n;
            }
        }
        for (ci, (c, f)) in self.spec.contacts.iter().zip(forces).enumerate() {
            let r = manifold.repr_range(self.force_vars[ci].0);
            if f.len() != r.len() {
                return Err(count(
                    &format!("contact '{}': force numbers", c.name),
                    f.len(),
                    r.len(),
                ));
            }
            let scale = self.spec.wrench_layout(c).scale;
            for (xi, fi) in x[r].iter_mut().zip(f.iter()) {
                *xi = fi / scale;
            }
        }
        Ok(x)
    }

    /// The solution at a point `x` of the problem that this program's solver did not
    /// return (e.g. from [`PostureProblem::point_with`]), with the status its solver
    /// reported: cost, constraint values and their largest violation are evaluated at `x`;
    /// iterations and KKT residuals are left at zero.
    pub fn solution_at(&mut self, x: &[f64], status: Status, message: &str) -> PostureSolution {
        let m = self.problem.constraint_rows();
        let mut c = vec![f64::NAN; m];
        let cost = self.problem.evaluate_values(x, &mut c);
        let (lo, hi) = (self.problem.lower(), self.problem.upper());
        let max_violation = c
            .iter()
            .enumerate()
            .map(|(i, v)| {
                if v.is_nan() {
                    f64::INFINITY
                } else {
                    (lo[i] - v).max(v - hi[i]).max(0.0)
                }
            })
            .fold(0.0, f64::max);
        let r = SolveResult {
            status,
            message: message.to_string(),
            x: x.to_vec(),
            multipliers: vec![0.0; m],
            cost,
            constraint_values: c,
            max_violation,
            iterations: 0,
            restoration_iterations: 0,
            kkt: Default::default(),
            log: Vec::new(),
            iterates: Vec::new(),
            stats: Default::default(),
            failed_attempts: Vec::new(),
        };
        self.read_solution(&r, 0.0)
    }

    /// Reads robots' postures, contact wrenches and the free objects' placements from a
    /// solver result.
    pub fn read_solution(&self, r: &SolveResult, time: f64) -> PostureSolution {
        let x = &r.x;
        let (objects, posed) = self.posed_objects(x);
        let robots = self.robot_postures(x);
        let configs: Vec<&[f64]> = robots.iter().map(|r| r.configuration.as_slice()).collect();
        let mut contacts = Vec::new();
        for (ci, c) in self.spec.contacts.iter().enumerate() {
            let rs = &self.spec.robots[c.robot];
            let mut data = postura_robot::Data::new(&rs.model);
            let ok = rs
                .model
                .forward_kinematics(&mut data, configs[c.robot])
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
            let (mut normal, mu) = match c.support {
                Support::Unilateral { normal, friction } => (
                    Some(normal.normalize()),
                    Some(friction.map_or(0.0, |(m, _)| m)),
                ),
                Support::Bilateral => (None, None),
            };
            let surface = self.surface_location(&posed, x, ci);
            if let (Some(n), Some(s)) = (normal.as_mut(), &surface) {
                // On a curved surface the normal is the one at the solution's location.
                *n = s.normal_world;
            }
            if let (Some(n), ContactGeometry::OnRobot { .. }) = (normal.as_mut(), &c.geometry) {
                // Between robots the normal is the contact frame's z (the other robot's
                // frame's at a converged solution).
                *n = lr * c.frame.0.column(2);
            }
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
                surface,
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
            gravity: self.spec.gravity(),
            robots,
            contacts,
            objects,
            max_constraint_violation: r.max_violation,
            kkt: r.kkt,
            cost: r.cost,
            worst_constraint: worst,
            failed_attempts: r.failed_attempts.clone(),
            trace: self.trace(r),
            spec: posed,
        }
    }
}

/// The environment objects of the result JSON (docs/formats.md, "environment"): each
/// plane with its point, normal, in-plane axis and bounds, each solid with its world
/// placement and its shape in its own frame, so that a result can be drawn on its own.
fn environment_json(objects: &[EnvObject]) -> serde_json::Value {
    use postura_robot::ConvexShape;
    use serde_json::{json, Value};
    let v3 = |v: &Vector3<f64>| json!([v.x, v.y, v.z]);
    let list = objects.iter().map(|o| {
        let mut j = match &o.shape {
            EnvShape::Plane(p) => {
                let mut j = json!({"type": "plane", "point": v3(&p.origin),
                    "normal": v3(&p.normal), "x_axis": v3(&p.u)});
                if let Some(h) = p.half_extents {
                    j["half_extents"] = json!(h);
                }
                j
            }
            EnvShape::Solid(w) => {
                let mut j = json!({"translation": v3(&w.translation),
                    "rotation_wxyz": quat_wxyz(&w.rotation)});
                match &w.shape {
                    ConvexShape::Sphere { center, radius } => {
                        j["type"] = json!("sphere");
                        j["center"] = v3(center);
                        j["radius"] = json!(radius);
                    }
                    ConvexShape::Capsule { a, b, radius } => {
                        j["type"] = json!("capsule");
                        j["a"] = v3(a);
                        j["b"] = v3(b);
                        j["radius"] = json!(radius);
                    }
                    ConvexShape::Box { half_extents } => {
                        j["type"] = json!("box");
                        j["half_extents"] = v3(half_extents);
                    }
                    ConvexShape::Hull(h) => {
                        j["type"] = json!("mesh");
                        let pts: Vec<Value> =
                            h.points().iter().map(|p| json!([p.x, p.y, p.z])).collect();
                        j["vertices"] = Value::Array(pts);
                    }
                }
                j
            }
            EnvShape::Surface { surface, placement } => surface_json(surface, placement),
        };
        j["name"] = json!(o.name);
        if let Some(m) = o.collision_margin {
            j["collision"] = json!(m);
        }
        if let Some(b) = o.free {
            j["mass"] = json!(b.mass);
            j["center_of_mass"] = v3(&b.center_of_mass);
        }
        j
    });
    Value::Array(list.collect())
}

/// A parametric contact surface of the result JSON: its type and parameters (in its own
/// frame, as in the scenario) with its world placement.
fn surface_json(surface: &postura_expr::Surface, placement: &Isometry3<f64>) -> serde_json::Value {
    use postura_expr::Surface;
    use serde_json::json;
    let t = placement.translation.vector;
    let mut j = json!({"type": surface.kind_name(), "translation": [t.x, t.y, t.z],
        "rotation_wxyz": quat_wxyz(&placement.rotation.to_rotation_matrix().into_inner())});
    match surface {
        Surface::Plane { half_extents } => {
            if let Some(h) = half_extents {
                j["half_extents"] = json!(h);
            }
        }
        Surface::Sphere { radius } => j["radius"] = json!(radius),
        Surface::Superellipsoid { radii, r, t } => {
            j["radii"] = json!(radii);
            j["exponents"] = json!([r, t]);
        }
        Surface::Capsule {
            radius,
            half_length,
        }
        | Surface::Cylinder {
            radius,
            half_length,
        } => {
            j["radius"] = json!(radius);
            j["half_length"] = json!(half_length);
        }
        Surface::Segment { half_length } => j["half_length"] = json!(half_length),
        Surface::Mesh(m) => {
            // The limit surface as quads (each patch's corners), in the object's frame.
            let c = m.0.centre();
            j["star_center"] = json!([c.x, c.y, c.z]);
            let quads: Vec<serde_json::Value> =
                m.0.patch_corners()
                    .iter()
                    .map(|q| json!(q.iter().map(|p| [p.x, p.y, p.z]).collect::<Vec<_>>()))
                    .collect();
            j["quads"] = serde_json::Value::Array(quads);
        }
    }
    j
}

/// A robot's entry of the result JSON: name, source, base and joints by name.
fn robot_json(r: &RobotPosture) -> serde_json::Value {
    use serde_json::{json, Map, Value};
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
    o.insert(
        "base".into(),
        json!({"translation": r.translation.as_slice(), "rotation_wxyz": r.rotation_wxyz}),
    );
    o.insert("joints".into(), Value::Object(joints));
    if !r.ball_joints.is_empty() {
        let balls: Map<String, Value> = r
            .ball_joints
            .iter()
            .map(|(n, q)| (n.clone(), json!(q)))
            .collect();
        o.insert("ball_joints".into(), Value::Object(balls));
    }
    Value::Object(o)
}

/// A free object's entry of the result JSON: name and placement.
fn object_json(o: &ObjectPlacement) -> serde_json::Value {
    serde_json::json!({"name": o.name, "translation": o.translation.as_slice(), "rotation_wxyz": o.rotation_wxyz})
}

impl PostureSolution {
    /// The result JSON (docs/formats.md, "Posture result"), with extensions:
    /// `fixed_base`, `message`, `cost`, per-contact `name` and `point_forces`, and the
    /// `environment` objects.
    pub fn to_json(&self) -> serde_json::Value {
        use serde_json::{json, Map, Value};
        let robots: Vec<Value> = self.robots.iter().map(robot_json).collect();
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
                if let Some(s) = &c.surface {
                    o.insert("surface".into(), json!({"object": s.object, "type": s.kind, "u": s.u, "point_world": s.point_world.as_slice(), "normal_world": s.normal_world.as_slice()}));
                }
                if !c.point_forces.is_empty() {
                    let pts: Vec<Value> = c.point_forces.iter().map(|(p, f)| json!({"point_world": p.as_slice(), "force_world": f.as_slice()})).collect();
                    o.insert("point_forces".into(), Value::Array(pts));
                }
                Value::Object(o)
            })
            .collect();
        let finite = |v: f64| if v.is_finite() { json!(v) } else { Value::Null };
        let objects: Vec<Value> = self.objects.iter().map(object_json).collect();
        let mut out = json!({
            "status": self.status.as_str(),
            "message": self.message,
            "iterations": self.iterations,
            "solve_time_s": self.solve_time_s,
            "failed_attempts": self.failed_attempts.iter().map(|s| s.as_str()).collect::<Vec<_>>(),
            "gravity_world": self.gravity.as_slice(),
            "robots": robots,
            "contacts": contacts,
            "objects": objects,
            "max_constraint_violation": finite(self.max_constraint_violation),
            "stationarity": finite(self.kkt.stationarity),
            "complementarity": finite(self.kkt.complementarity),
            "max_multiplier": finite(self.kkt.max_multiplier),
            "cost": finite(self.cost),
            "environment": environment_json(&self.spec.environment),
        });
        if !self.trace.is_empty() {
            let trace: Vec<Value> = self
                .trace
                .iter()
                .map(|t| {
                    json!({
                        "iteration": t.iteration,
                        "phase": t.phase.as_str(),
                        "robots": t.robots.iter().map(robot_json).collect::<Vec<_>>(),
                        "objects": t.objects.iter().map(object_json).collect::<Vec<_>>(),
                    })
                })
                .collect();
            out["trace"] = Value::Array(trace);
        }
        out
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
        // The message also explains a converged status that is not certified (multipliers
        // so large that (16) holds only through its scaling), with the unscaled residuals.
        if !self.status.is_certified() {
            let _ = writeln!(s, "  {}", self.message);
        }
        if self.status == Status::ConvergedLargeMultipliers {
            let _ = writeln!(
                s,
                "  unscaled residuals: stationarity {:.2e}, complementarity {:.2e}, max multiplier {:.2e}",
                self.kkt.stationarity, self.kkt.complementarity, self.kkt.max_multiplier
            );
        }
        if !self.status.is_converged() {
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
        for o in &self.objects {
            let t = o.translation;
            let _ = writeln!(
                s,
                "object {}: at ({:.3}, {:.3}, {:.3}), rotation (w, x, y, z) ({:.3}, {:.3}, {:.3}, {:.3})",
                o.name, t.x, t.y, t.z, o.rotation_wxyz[0], o.rotation_wxyz[1], o.rotation_wxyz[2], o.rotation_wxyz[3]
            );
        }
        for c in &self.contacts {
            let f = c.force_world;
            let p = c.point_world;
            let _ = writeln!(
                s,
                "contact {:<14} {:<18} at ({:.3}, {:.3}, {:.3}) force ({:8.2}, {:8.2}, {:8.2}) N",
                c.name, c.link, p.x, p.y, p.z, f.x, f.y, f.z
            );
            if let Some(l) = &c.surface {
                let u: Vec<String> = l.u.iter().map(|x| format!("{x:.4}")).collect();
                let n = l.normal_world;
                let _ = writeln!(
                    s,
                    "  on {} '{}' at u = ({}), normal ({:.3}, {:.3}, {:.3})",
                    l.kind,
                    l.object,
                    u.join(", "),
                    n.x,
                    n.y,
                    n.z
                );
            }
        }
        s
    }
}
