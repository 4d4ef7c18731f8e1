//! The steps of building a posture problem (paper Sec. IV-C), one function per part of
//! the problem: the spec's checks and preparation (validation, initial bases lowered
//! onto their surfaces, collision shapes), then the variables, the contact geometry and
//! friction, statics, collisions, tasks and costs added to the SQP problem.

use crate::build::RobotVars;
use crate::entity::{contact_frames, FrameRef};
use crate::features::{self, FeatureGraph};
use crate::functions::*;
use crate::problem::*;
use crate::settings::EquilibriumForm;
use crate::state::shared_robot;
use nalgebra::{Matrix3, Vector3};
use postura_manifold::{make, ManifoldRef};
use postura_sqp::{Function, ProblemBuilder, ProblemError, VariableId};
use std::sync::Arc;

/// The error of a refused builder call on `item`.
pub(crate) fn pb(item: &str) -> impl Fn(ProblemError) -> PostureError {
    let item = item.to_string();
    move |source| PostureError::Problem {
        item: item.clone(),
        source,
    }
}

fn robot_err(item: &str) -> impl Fn(postura_robot::RobotError) -> PostureError + '_ {
    move |source| PostureError::Robot {
        item: item.to_string(),
        source,
    }
}

impl PostureSpec {
    /// Checks the references and values of every contact.
    pub(crate) fn validate_contacts(&self) -> Result<(), PostureError> {
        for c in &self.contacts {
            let item = format!("contact '{}'", c.name);
            self.check_robot(&item, c.robot)?;
            if c.link >= self.robots[c.robot].model.links().len() {
                return Err(invalid(&item, "link index out of range"));
            }
            if let ContactGeometry::Planar { surface } | ContactGeometry::PointOnPlane { surface } =
                c.geometry
            {
                self.plane(&item, surface)?;
            }
            if let ContactGeometry::OnSurface { surface, face, .. } = c.geometry {
                let (s, _) = crate::surfaces::contact_surface_at(self, surface, face)
                    .map_err(|m| invalid(&item, m))?;
                s.validate().map_err(|m| invalid(&item, m))?;
                let plane = matches!(s, postura_expr::Surface::Plane { .. });
                if matches!(c.wrench, WrenchModel::Corners(_)) && !plane {
                    return Err(invalid(
                        &item,
                        format!(
                            "corners need a plane surface, '{}' is a {}",
                            self.environment[surface].name,
                            s.kind_name()
                        ),
                    ));
                }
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
        Ok(())
    }

    /// Lowers each free-flyer's initial base (when not given) onto the surfaces of its
    /// planar contacts: by the mean signed distance of the contact frames to them.
    pub(crate) fn lower_initial_bases(&mut self) -> Result<(), PostureError> {
        for ri in 0..self.robots.len() {
            let rs = &self.robots[ri];
            if !rs.model.is_free_flyer() || rs.initial_base_given {
                continue;
            }
            let mut data = postura_robot::Data::new(&rs.model);
            let item = format!("robot '{}' initial configuration", rs.name);
            rs.model
                .forward_kinematics(&mut data, &rs.initial)
                .map_err(robot_err(&item))?;
            let mut shift = Vector3::zeros();
            let mut count = 0.0;
            for c in self.contacts.iter().filter(|c| c.robot == ri) {
                let surface = match c.geometry {
                    ContactGeometry::Planar { surface } => surface,
                    ContactGeometry::OnSurface { surface, .. } => surface,
                    _ => continue,
                };
                if let Ok(pl) = self.plane("", surface) {
                    let p = rs.model.link_point_world(&data, c.link, &c.frame.1);
                    shift -= pl.normal * (p - pl.origin).dot(&pl.normal);
                    count += 1.0;
                }
            }
            if count > 0.0 {
                let s = shift / count;
                for k in 0..3 {
                    self.robots[ri].initial[k] += s[k];
                }
            }
        }
        Ok(())
    }

    /// Builds the collision shapes of the robots that need them: for self-collision, for
    /// an environment object with a collision margin, and every robot's when robots keep
    /// apart from each other (several robots, one with a self-collision threshold).
    pub(crate) fn ensure_collision_models(&mut self) -> Result<(), PostureError> {
        let need_env = self
            .environment
            .iter()
            .any(|o| o.collision_margin.is_some());
        let need_robots =
            self.robots.len() > 1 && self.robots.iter().any(|r| r.self_collision.is_some());
        for rs in &mut self.robots {
            let needed = rs.self_collision.is_some() || need_env || need_robots;
            if !needed || rs.collision.is_some() {
                continue;
            }
            let item = format!("robot '{}' collision", rs.name);
            // Meshes that cannot be used are an error unless the model was loaded
            // with CollisionMeshes::Skip. Built once per model in this process.
            let cm = crate::cache::shared_collision_model(&rs.model).map_err(robot_err(&item))?;
            rs.collision = Some(cm);
        }
        Ok(())
    }

    /// Whether environment object `oi` is the surface of a contact of link `link`'s
    /// rigid body (same kinematic node) of robot `ri`.
    pub(crate) fn touches(&self, ri: usize, link: usize, oi: usize) -> bool {
        let links = self.robots[ri].model.links();
        self.contacts.iter().any(|c| {
            c.robot == ri
                && (c.link == link || links[c.link].node == links[link].node)
                && matches!(c.geometry, ContactGeometry::Planar { surface } | ContactGeometry::PointOnPlane { surface } | ContactGeometry::OnSurface { surface, .. } if surface == oi)
        })
    }
}

/// A problem being assembled: the builder, the expression graph and the variables.
pub(crate) struct Assembly<'s> {
    pub(crate) spec: &'s PostureSpec,
    pub(crate) b: ProblemBuilder,
    pub(crate) graph: FeatureGraph,
    pub(crate) robot_vars: Vec<RobotVars>,
    pub(crate) force_vars: Vec<VariableId>,
    /// The location variable of each surface contact (`None` for the others).
    pub(crate) surface_vars: Vec<Option<VariableId>>,
    /// The placement variables (t, R) of each free object (`None` for fixed objects).
    pub(crate) object_vars: Vec<Option<[VariableId; 2]>>,
}

impl<'s> Assembly<'s> {
    pub(crate) fn new(spec: &'s PostureSpec) -> Self {
        Self {
            spec,
            b: ProblemBuilder::new(),
            graph: FeatureGraph::new(),
            robot_vars: Vec::new(),
            force_vars: Vec::new(),
            surface_vars: Vec::new(),
            object_vars: Vec::new(),
        }
    }

    /// Adds a variable with its typical step, registered for the graph in `out`.
    fn variable(
        &mut self,
        item: &str,
        name: String,
        manifold: ManifoldRef,
        x: &[f64],
        step: f64,
        out: &mut Vec<(VariableId, String, ManifoldRef, Vec<f64>)>,
    ) -> Result<VariableId, PostureError> {
        let v = self
            .b
            .add_variable(&name, manifold.clone(), x)
            .map_err(pb(item))?;
        let n = manifold.tangent_size();
        self.b
            .set_typical_step(v, &vec![step; n])
            .map_err(pb(item))?;
        let x = self.b.variables()[v.0].initial.clone();
        out.push((v, name, manifold, x));
        Ok(v)
    }

    /// A solver variable with its typical step and optional simple bounds, and the same
    /// variable as a leaf of the expression graph (at its initial value once projected and
    /// clamped): the location variable of a contact surface, a free object's placement.
    pub(crate) fn graph_variable(
        &mut self,
        item: &str,
        name: &str,
        manifold: ManifoldRef,
        x: &[f64],
        step: f64,
        bounds: Option<(Vec<f64>, Vec<f64>)>,
    ) -> Result<(VariableId, postura_expr::Variable), PostureError> {
        let v = self
            .b
            .add_variable(name, manifold.clone(), x)
            .map_err(pb(item))?;
        let n = manifold.tangent_size();
        self.b
            .set_typical_step(v, &vec![step; n])
            .map_err(pb(item))?;
        if let Some((lo, hi)) = bounds {
            self.b.set_bounds(v, &lo, &hi).map_err(pb(item))?;
        }
        let x = self.b.variables()[v.0].initial.clone();
        let var = self
            .graph
            .context()
            .variable(v, name, manifold, &x)
            .map_err(|e| invalid(item, e.to_string()))?;
        Ok((v, var))
    }

    /// Each robot's variables: base translation (R^3) and rotation (SO(3)) for a
    /// free-flyer, the joints (R^nq) with their limits (2) as simple bounds.
    pub(crate) fn add_robot_variables(&mut self) -> Result<(), PostureError> {
        let spec = self.spec;
        for rs in &spec.robots {
            let item = format!("robot '{}'", rs.name);
            let m = &rs.model;
            m.check_configuration(&rs.initial)
                .map_err(robot_err(&item))?;
            let mut reg = Vec::new();
            if m.is_free_flyer() {
                let name = format!("{} base translation", rs.name);
                self.variable(
                    &item,
                    name,
                    make::real(3),
                    &rs.initial[0..3],
                    0.05,
                    &mut reg,
                )?;
                let rot =
                    crate::build::orthonormalize(&Matrix3::from_column_slice(&rs.initial[3..12]));
                let name = format!("{} base rotation", rs.name);
                self.variable(&item, name, make::so3(), rot.as_slice(), 0.1, &mut reg)?;
            }
            let name = format!("{} joints", rs.name);
            let init = &rs.initial[m.base_repr()..m.base_repr() + m.nq()];
            let q = self.variable(&item, name, make::real(m.nq()), init, 0.1, &mut reg)?;
            let (lo, hi) = m.joint_limits();
            let lo: Vec<f64> = lo.iter().zip(&hi).map(|(l, h)| l.min(*h)).collect();
            let hi: Vec<f64> = lo.iter().zip(&hi).map(|(l, h)| l.max(*h)).collect();
            self.b.set_bounds(q, &lo, &hi).map_err(pb(&item))?;
            let mut limited_balls = Vec::new();
            for (k, ball) in m.ball_joints().iter().enumerate() {
                let o = m.ball_repr_index(k);
                let rot = crate::build::orthonormalize(&Matrix3::from_column_slice(
                    &rs.initial[o..o + 9],
                ));
                let name = format!("{} ball joint {}", rs.name, ball.name);
                let v = self.variable(&item, name, make::so3(), rot.as_slice(), 0.1, &mut reg)?;
                if ball.max_angle < std::f64::consts::PI {
                    limited_balls.push((v, k));
                }
            }
            for (v, k) in limited_balls {
                let ball = &m.ball_joints()[k];
                let f = BallJointLimit::new(format!("{} {} limit", rs.name, ball.name));
                let lo = [ball.max_angle.cos()];
                self.b
                    .add_constraint(f, &[v], &lo, &[f64::INFINITY])
                    .map_err(pb(&item))?;
            }
            let state = shared_robot(Arc::clone(m));
            self.graph.add_robot(&rs.name, &reg, state.clone())?;
            self.robot_vars.push(RobotVars {
                vars: reg.iter().map(|r| r.0).collect(),
                state,
            });
        }
        Ok(())
    }

    /// Each contact's wrench variable, starting with the robot's weight shared between
    /// its supports (point forces against gravity).
    pub(crate) fn add_force_variables(&mut self) -> Result<(), PostureError> {
        let spec = self.spec;
        let supports: Vec<usize> = (0..spec.contacts.len())
            .filter(|&i| spec.is_support(&spec.contacts[i]))
            .collect();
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
            if let Some(body) = spec.contact_free_object(c).and_then(|o| {
                let holders = spec.contacts_on(o).len() as f64;
                spec.environment[o].free.map(|b| (b, holders))
            }) {
                // The object's weight shared between the contacts holding it: the
                // object pushes each robot link down by its share.
                let (b, holders) = body;
                let down = b.mass * spec.gravity() / holders / layout.scale;
                init[..3].copy_from_slice(down.as_slice());
            } else if supports.contains(&ci) && same_robot_supports > 0 {
                let up = -model.gravity().normalize();
                let pts = n / 3;
                let share = weight / same_robot_supports as f64 / pts as f64 / layout.scale;
                for p in 0..pts {
                    for k in 0..3 {
                        init[3 * p + k] = share * up[k];
                    }
                }
            }
            let b = &mut self.b;
            let v = b
                .add_variable(&format!("{} wrench", c.name), make::real(n), &init)
                .map_err(pb(&item))?;
            b.set_typical_step(v, &vec![1.0; n]).map_err(pb(&item))?;
            let var = self
                .graph
                .context()
                .variable(v, &format!("{} wrench", c.name), make::real(n), &init)
                .map_err(|e| invalid(&item, e.to_string()))?;
            let frame = contact_frames(spec, c)?.0;
            let force = crate::wrenches::ContactForce::of_contact(spec, ci, frame, var);
            self.graph.add_contact_force(ci, force);
            let b = &mut self.b;
            if !torque_cost {
                b.set_initial_curvature(v, &vec![spec.settings.force_initial_curvature; n])
                    .map_err(pb(&item))?;
            }
            self.force_vars.push(v);
        }
        Ok(())
    }

    /// The contact's geometry between its two frames (planar (25), point on a plane,
    /// fixed placement), written with the geometric layer.
    pub(crate) fn add_contact_geometry(&mut self, ci: usize) -> Result<(), PostureError> {
        let spec = self.spec;
        let c = &spec.contacts[ci];
        let item = format!("contact '{}'", c.name);
        let (on_robot, other) = contact_frames(spec, c)?;
        let fc = self.graph.frame(&on_robot)?;
        let fs = self.graph.frame(&other)?;
        if let ContactGeometry::OnSurface { .. } = c.geometry {
            return self.add_surface_contact(ci, &fc, &fs);
        }
        let (feature, name) = match &c.geometry {
            ContactGeometry::Planar { surface } => {
                let pl = spec.plane(&item, *surface)?;
                let corners = match &c.wrench {
                    WrenchModel::Corners(cs) => cs.clone(),
                    _ => vec![Vector3::zeros()],
                };
                let f = features::planar_contact(&fc, &fs, pl.half_extents, &corners)?;
                (f, format!("{} planar contact", c.name))
            }
            ContactGeometry::PointOnPlane { surface } => {
                let pl = spec.plane(&item, *surface)?;
                let f = features::point_on_plane(&fc.origin(), &fs, pl.half_extents)?;
                (f, format!("{} point on plane", c.name))
            }
            ContactGeometry::Fixed { rotation, .. } => {
                let f = features::frame_target(&fc, &fs, [true; 3], rotation.is_some())?;
                (f, format!("{} fixed contact", c.name))
            }
            ContactGeometry::OnRobot { orientation, .. } => {
                let f = features::frame_target(&fc, &fs, [true; 3], *orientation)?;
                (f, format!("{} contact between robots", c.name))
            }
            ContactGeometry::OnSurface { .. } => unreachable!("handled above"),
        };
        self.graph.add_constraint(&mut self.b, &feature, &name)
    }

    /// The friction cone (7) of a unilateral contact, its pyramid's faces along the
    /// axes of the contact's environment frame (the surface's in-plane axes, or the
    /// fixed target's x axis projected on the normal's plane).
    pub(crate) fn add_friction(&mut self, ci: usize) -> Result<(), PostureError> {
        let spec = self.spec;
        let c = &spec.contacts[ci];
        if let ContactGeometry::OnRobot { .. } = c.geometry {
            return self.add_robot_contact_forces(ci);
        }
        let Support::Unilateral { normal, friction } = c.support else {
            return Ok(());
        };
        let item = format!("contact '{}'", c.name);
        let (on_robot, other) = contact_frames(spec, c)?;
        let mut tangent = other.offset.rotation * Vector3::x();
        if let ContactGeometry::OnSurface { surface, .. } = c.geometry {
            match spec.plane(&item, surface) {
                // A plane's normal is the support normal: the cone along its axes.
                Ok(pl) => tangent = pl.u,
                Err(_) => {
                    let fc = self.graph.frame(&on_robot)?;
                    return self.add_surface_friction(ci, &fc);
                }
            }
        }
        let pts = spec.wrench_layout(c).variable_size() / 3;
        let (name, mu, sides) = match friction {
            Some((mu, ConeModel::Exact)) => ("friction cone", mu, None),
            Some((mu, ConeModel::Pyramid(k))) => ("friction pyramid", mu, Some(k)),
            // Frictionless: the force along the normal only (a zero-width cone).
            None => ("frictionless contact", 0.0, Some(4)),
        };
        let f = FrictionCone::new(
            format!("{} {name}", c.name),
            pts,
            normal,
            mu,
            sides,
            Some(tangent),
        );
        let (lo, hi) = f.bounds();
        self.b
            .add_constraint(f, &[self.force_vars[ci]], &lo, &hi)
            .map_err(pb(&item))?;
        Ok(())
    }

    /// Static equilibrium (6) and torque limits (3) of a robot, from inverse statics.
    pub(crate) fn add_statics(&mut self, ri: usize) -> Result<(), PostureError> {
        let spec = self.spec;
        let rs = &spec.robots[ri];
        let item = format!("robot '{}' statics", rs.name);
        let eq = rs.model.is_free_flyer();
        if !eq && !rs.torque_limits {
            return Ok(());
        }
        let unit = spec.force_unit(ri);
        let on_graph = eq
            && match spec.settings.equilibrium {
                EquilibriumForm::InverseStatics => false,
                EquilibriumForm::GeometricLayer => true,
                EquilibriumForm::Auto => !rs.torque_limits,
            };
        if on_graph {
            let contacts: Vec<usize> = (0..spec.contacts.len())
                .filter(|&ci| spec.contacts[ci].robot == ri)
                .collect();
            let weight = rs.model.total_mass() * rs.model.gravity();
            let reactions = spec.reactions_on(ri);
            let feature = self
                .graph
                .equilibrium(ri, &contacts, &reactions, weight, unit)?;
            let name = format!("{} equilibrium", rs.name);
            self.graph.add_constraint(&mut self.b, &feature, &name)?;
            if !rs.torque_limits {
                return Ok(());
            }
        }
        let rv = &self.robot_vars[ri];
        let (layouts, args) = spec.robot_wrench_args(ri, rv, &self.force_vars, &self.surface_vars);
        let f = Statics::new(
            format!("{} statics", rs.name),
            rv.state.clone(),
            layouts,
            eq && !on_graph,
            rs.torque_limits,
            unit,
        );
        let m = f.output_size();
        let mut lo = vec![0.0; m];
        let mut hi = vec![0.0; m];
        if rs.torque_limits {
            let base = if eq && !on_graph { 6 } else { 0 };
            for (j, e) in rs.model.torque_limits().iter().enumerate() {
                // An effort of 0 is a passive joint (MJCF without actuator): τ = 0.
                let e = e.max(0.0);
                lo[base + j] = -e / unit;
                hi[base + j] = e / unit;
            }
            for &(j, l, h) in &rs.torque_bounds {
                if j >= m - base {
                    return Err(invalid(
                        &item,
                        format!("torque bound on joint index {j} out of range"),
                    ));
                }
                lo[base + j] = l / unit;
                hi[base + j] = h / unit;
            }
        }
        self.b
            .add_constraint(f, &args, &lo, &hi)
            .map_err(pb(&item))?;
        Ok(())
    }

    /// Self-collision distances (4) on the robot's pairs that are apart (≥ ε, and within
    /// the activation distance if set) in the initial posture. Pairs whose fitted shapes
    /// already overlap are treated like the SRDF's always-in-contact pairs: the convex
    /// approximation cannot separate them (e.g. a capsule over a hip and the pelvis).
    pub(crate) fn add_self_collision(&mut self, ri: usize) -> Result<(), PostureError> {
        let rs = &self.spec.robots[ri];
        let (Some(eps), Some(cm)) = (rs.self_collision, rs.collision.clone()) else {
            return Ok(());
        };
        let item = format!("robot '{}' collision", rs.name);
        let mut data = postura_robot::Data::new(&rs.model);
        rs.model
            .forward_kinematics(&mut data, &rs.initial)
            .map_err(robot_err(&item))?;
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
        if pairs.is_empty() {
            return Ok(());
        }
        let m = pairs.len();
        let rv = &self.robot_vars[ri];
        let f = SelfCollision::new(rv.state.clone(), cm, pairs);
        self.b
            .add_constraint(f, &rv.vars, &vec![eps; m], &vec![f64::INFINITY; m])
            .map_err(pb(&item))?;
        Ok(())
    }

    /// Environment-collision distances (5) of every robot shape with every object that
    /// has a margin, except the links in contact with it (and their rigid body) and the
    /// object's ignored links.
    pub(crate) fn add_environment_collision(&mut self, ri: usize) -> Result<(), PostureError> {
        let spec = self.spec;
        let rs = &spec.robots[ri];
        let Some(cm) = rs.collision.clone() else {
            return Ok(());
        };
        let item = format!("robot '{}' collision", rs.name);
        let mut pairs = Vec::new();
        let mut lo = Vec::new();
        for (oi, o) in spec.environment.iter().enumerate() {
            // A free object's collisions are written with its placement variables.
            let (Some(eps), None) = (o.collision_margin, o.free) else {
                continue;
            };
            for (si, s) in cm.shapes().iter().enumerate() {
                if spec.touches(ri, s.link, oi) || o.ignore.contains(&(ri, s.link)) {
                    continue;
                }
                let obs = match &o.shape {
                    EnvShape::Plane(p) => Obstacle::Plane(*p),
                    EnvShape::Solid(w) => Obstacle::Solid(w.clone()),
                    EnvShape::Surface { .. } => match o.collision_solid() {
                        Some(w) => Obstacle::Solid(w),
                        None => {
                            return Err(invalid(
                                format!("object '{}'", o.name),
                                "a segment has no collision shape (no collision margin)",
                            ))
                        }
                    },
                };
                pairs.push((si, obs));
                lo.push(eps);
            }
        }
        if pairs.is_empty() {
            return Ok(());
        }
        let m = pairs.len();
        let rv = &self.robot_vars[ri];
        let f = EnvironmentCollision::new(rv.state.clone(), cm, pairs);
        self.b
            .add_constraint(f, &rv.vars, &lo, &vec![f64::INFINITY; m])
            .map_err(pb(&item))?;
        Ok(())
    }

    /// A task: a frame target, a centre-of-mass box or a gaze, on the geometric layer.
    pub(crate) fn add_task(&mut self, ti: usize) -> Result<(), PostureError> {
        let spec = self.spec;
        let item = format!("task {ti}");
        let (feature, name) = match &spec.tasks[ti] {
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
                let f = self.graph.frame(&FrameRef::on_link(*robot, *link, frame))?;
                let (p, axes) = position.unwrap_or((Vector3::zeros(), [false; 3]));
                let r = rotation.unwrap_or_else(Matrix3::identity);
                let t = self.graph.frame(&FrameRef::in_world(&r, &p))?;
                let feature = features::frame_target(&f, &t, axes, rotation.is_some())?;
                (feature, format!("task {ti} frame target"))
            }
            TaskSpec::Com {
                robot,
                lower,
                upper,
            } => {
                spec.check_robot(&item, *robot)?;
                let com = self.graph.com(*robot)?;
                let feature = features::com_box(&com, lower, upper)
                    .map_err(|e| invalid(&item, e.to_string()))?;
                (feature, format!("task {ti} centre of mass"))
            }
            TaskSpec::Gaze {
                robot,
                link,
                frame,
                target,
            } => {
                spec.check_robot(&item, *robot)?;
                let cam = self.graph.frame(&FrameRef::on_link(*robot, *link, frame))?;
                let t = self.graph.world().point_at([target.x, target.y, target.z]);
                (features::gaze(&cam, &t)?, format!("task {ti} gaze"))
            }
            TaskSpec::Force {
                contact,
                feature,
                lower,
                upper,
            } => {
                let c = spec.contacts.get(*contact).ok_or_else(|| {
                    invalid(&item, format!("contact index {contact} out of range"))
                })?;
                let rs = &spec.robots[c.robot];
                if !rs.torque_limits {
                    return Err(invalid(
                        &item,
                        format!(
                            "a force task on contact '{}' needs torque limits on robot '{}' \
                             (torque_limits = true): without them the contacts can exchange \
                             internal forces of any size, so any force is reached and the \
                             posture says nothing about whether the robot can produce it",
                            c.name, rs.name
                        ),
                    ));
                }
                let unit = spec.force_unit(c.robot);
                let f = self
                    .graph
                    .force_feature(*contact, feature, *lower, *upper, unit)?;
                (f, format!("task {ti} force on {}", c.name))
            }
        };
        self.graph.add_constraint(&mut self.b, &feature, &name)
    }

    /// A cost term.
    pub(crate) fn add_cost(&mut self, k: usize) -> Result<(), PostureError> {
        let spec = self.spec;
        let item = format!("cost {k}");
        match &spec.costs[k] {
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
                let free = rs.model.is_free_flyer();
                let balls = rs.model.ball_count();
                let f = PostureCost::new(*weight, *base_weight, reference.clone(), free, balls);
                let vars = self.robot_vars[*robot].vars.clone();
                self.b.add_cost(f, &vars).map_err(pb(&item))?;
            }
            CostSpec::Forces { weight } => {
                // One term per robot (each with its force unit).
                for ri in 0..spec.robots.len() {
                    let vars: Vec<VariableId> = (0..spec.contacts.len())
                        .filter(|&k| spec.contacts[k].robot == ri)
                        .map(|k| self.force_vars[k])
                        .collect();
                    if !vars.is_empty() {
                        let f = ForceCost::new(*weight, spec.force_unit(ri));
                        self.b.add_cost(f, &vars).map_err(pb(&item))?;
                    }
                }
            }
            CostSpec::Torques { robot, weight } => {
                spec.check_robot(&item, *robot)?;
                let rv = &self.robot_vars[*robot];
                let (layouts, args) =
                    spec.robot_wrench_args(*robot, rv, &self.force_vars, &self.surface_vars);
                let scale: Vec<f64> = spec.robots[*robot]
                    .model
                    .torque_limits()
                    .iter()
                    .map(|e| if *e > 0.0 && e.is_finite() { *e } else { 1.0 })
                    .collect();
                let f = TorqueCost::new(rv.state.clone(), layouts, *weight, scale);
                self.b.add_cost(f, &args).map_err(pb(&item))?;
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
                // A force-and-couple variable counts as one point: its force is its first 3.
                let pts = match &cs.wrench {
                    WrenchModel::Corners(c) => c.len(),
                    _ => 1,
                };
                let unit = spec.force_unit(cs.robot);
                let f = DesiredForce::new(*weight, *direction, *value, pts, unit);
                self.b
                    .add_cost(f, &[self.force_vars[*contact]])
                    .map_err(pb(&item))?;
            }
            CostSpec::Force {
                contact,
                feature,
                value,
                weight,
            } => {
                if *contact >= spec.contacts.len() {
                    return Err(invalid(
                        &item,
                        format!("contact index {contact} out of range"),
                    ));
                }
                let expr = self
                    .graph
                    .force_cost(*contact, feature, *value, *weight)
                    .map_err(|e| invalid(&item, e.to_string()))?;
                self.graph
                    .context()
                    .add_cost(&mut self.b, &expr, &item)
                    .map_err(|e| invalid(&item, e.to_string()))?;
            }
            CostSpec::ObjectPosition {
                object,
                goal,
                weight,
            } => {
                let o = self.graph.object_frame(*object).map_err(|_| {
                    invalid(
                        &item,
                        format!("environment object {object} is not a free object"),
                    )
                })?;
                let world = self.graph.world();
                let origin = o.origin().coords_in(&world);
                let ctx = self.graph.context().clone();
                let expr = match goal {
                    ObjectGoal::Target(p) => {
                        (&origin - &ctx.coordinate(*p)).squared_norm() * *weight
                    }
                    ObjectGoal::Along(d) => {
                        let n = d.norm();
                        if n.is_nan() || n <= 1e-9 {
                            return Err(invalid(&item, "direction is zero"));
                        }
                        origin.dot(ctx.coordinate(*d / n)) * -*weight
                    }
                };
                ctx.add_cost(&mut self.b, &expr, &item)
                    .map_err(|e| invalid(&item, e.to_string()))?;
            }
        }
        Ok(())
    }
}
