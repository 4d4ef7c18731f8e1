//! Building a posture problem (paper Sec. IV-C): each robot's variables, each contact's
//! wrench variables, the constraints and the cost, on the product manifold of all the
//! variables through the SQP's automatic mapping; and solving it.

use super::functions::*;
use super::problem::*;
use super::state::{shared_robot, SharedRobot};
use crate::solution::PostureSolution;
use nalgebra::{Matrix3, Rotation3, Vector3};
use postura_manifold::make;
use postura_robot::{CollisionModel, CollisionOptions};
use postura_sqp::{
    FallbackSolver, Function, Problem, ProblemBuilder, SolveResult, SqpSolver, VariableId,
};
use std::sync::Arc;
use std::time::Instant;

/// Variables of one robot in the problem.
#[derive(Debug, Clone)]
pub(crate) struct RobotVars {
    pub(crate) vars: Vec<VariableId>,
    pub(crate) state: SharedRobot,
}

/// A built posture problem, ready to solve.
pub struct PostureProblem {
    pub(crate) spec: PostureSpec,
    pub(crate) problem: Problem,
    pub(crate) robot_vars: Vec<RobotVars>,
    pub(crate) force_vars: Vec<VariableId>,
}

impl std::fmt::Debug for PostureProblem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PostureProblem")
            .field("problem", &self.problem)
            .finish()
    }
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
    pub(crate) fn wrench_layout(&self, c: &ContactSpec) -> WrenchLayout {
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
                b.set_initial_curvature(v, &vec![spec.settings.force_initial_curvature; n])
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
                // Meshes that cannot be used are an error unless the model was loaded
                // with CollisionMeshes::Skip.
                let opts = CollisionOptions::default();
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
        // The solver's storage is dense: a problem beyond the memory budget is refused
        // here, with its sizes and the memory it would need, instead of exhausting memory.
        let n = postura_manifold::Manifold::tangent_size(problem.manifold());
        postura_sqp::check_memory(
            n,
            problem.constraint_rows(),
            postura_sqp::DEFAULT_MEMORY_BUDGET,
        )
        .map_err(|e| PostureError::Invalid {
            item: "problem".into(),
            message: e.to_string(),
        })?;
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
        let attempts = self.spec.settings.attempts().cloned().collect();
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
}

/// Orthonormalizes a rotation matrix (for initial values read from files).
pub(crate) fn orthonormalize(r: &Matrix3<f64>) -> Matrix3<f64> {
    *Rotation3::from_matrix_eps(r, 1e-12, 50, Rotation3::identity()).matrix()
}
