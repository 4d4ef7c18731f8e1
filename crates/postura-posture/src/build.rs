//! Building a posture problem (paper Sec. IV-C): each robot's variables, each contact's
//! wrench variables, the constraints and the cost, on the product manifold of all the
//! variables through the SQP's automatic mapping; and solving it.

use super::functions::*;
use super::problem::*;
use super::state::SharedRobot;
use crate::assembly::{pb, Assembly};
use crate::features::FeatureGraph;
use crate::solution::PostureSolution;
use nalgebra::{Matrix3, Rotation3};
use postura_sqp::{FallbackSolver, Problem, ProblemBuilder, SolveResult, SqpSolver, VariableId};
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
    pub(crate) spec: Arc<PostureSpec>,
    pub(crate) problem: Problem,
    pub(crate) robot_vars: Vec<RobotVars>,
    pub(crate) force_vars: Vec<VariableId>,
    /// The location variable of each surface contact (`None` for the others).
    pub(crate) surface_vars: Vec<Option<VariableId>>,
    /// The placement variables (t, R) of each free object (`None` for fixed objects).
    pub(crate) object_vars: Vec<Option<[VariableId; 2]>>,
}

impl std::fmt::Debug for PostureProblem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PostureProblem")
            .field("problem", &self.problem)
            .finish()
    }
}

impl PostureSpec {
    pub(crate) fn check_robot(&self, item: &str, r: usize) -> Result<(), PostureError> {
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
    pub(crate) fn plane(&self, item: &str, s: usize) -> Result<Plane, PostureError> {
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
                slide: None,
            },
            WrenchModel::Force => WrenchLayout {
                link: c.link,
                points: vec![p],
                with_couple: false,
                scale: self.force_unit(c.robot),
                slide: None,
            },
            WrenchModel::Wrench => WrenchLayout {
                link: c.link,
                points: vec![p],
                with_couple: true,
                scale: self.force_unit(c.robot),
                slide: None,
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
    pub(crate) fn is_support(&self, c: &ContactSpec) -> bool {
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
        self.build_with(|_, _| Ok(()))
    }

    /// Builds the problem like [`PostureSpec::build`], then calls `extra` with the
    /// problem's expression graph (robot link frames, centres of mass, the World frame)
    /// and builder, to add features written with the geometric layer
    /// ([`FeatureGraph::add_constraint`], `postura_expr::Context::add_cost`).
    pub fn build_with(
        self,
        extra: impl FnOnce(&mut FeatureGraph, &mut ProblemBuilder) -> Result<(), PostureError>,
    ) -> Result<PostureProblem, PostureError> {
        let mut spec = self;
        spec.validate_contacts()?;
        spec.validate_objects()?;
        spec.lower_initial_bases()?;
        spec.start_surface_contacts()?;
        spec.start_robot_contacts()?;
        spec.ensure_collision_models()?;
        let mut p = Assembly::new(&spec);
        p.add_robot_variables()?;
        p.add_object_variables()?;
        p.add_force_variables()?;
        p.add_surface_variables()?;
        for ci in 0..spec.contacts.len() {
            p.add_slide_variable(ci)?;
        }
        for ci in 0..spec.contacts.len() {
            p.add_contact_geometry(ci)?;
            p.add_friction(ci)?;
        }
        for ri in 0..spec.robots.len() {
            p.add_statics(ri)?;
        }
        for oi in 0..spec.environment.len() {
            p.add_object_equilibrium(oi)?;
            p.add_object_collision(oi)?;
        }
        for ri in 0..spec.robots.len() {
            p.add_self_collision(ri)?;
            p.add_environment_collision(ri)?;
            for rj in ri + 1..spec.robots.len() {
                p.add_robot_robot_collision(ri, rj)?;
            }
        }
        for ti in 0..spec.tasks.len() {
            p.add_task(ti)?;
        }
        for k in 0..spec.costs.len() {
            p.add_cost(k)?;
        }
        extra(&mut p.graph, &mut p.b)?;
        let Assembly {
            b,
            robot_vars,
            force_vars,
            surface_vars,
            object_vars,
            ..
        } = p;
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
            spec: Arc::new(spec),
            problem,
            robot_vars,
            force_vars,
            surface_vars,
            object_vars,
        })
    }

    /// The wrench layouts acting on robot `ri` and the statics' arguments: the robot's
    /// variables, then each layout's force variable (and a sliding reaction's location
    /// variable): its own contacts, then the reactions of the contacts of other robots
    /// on it ([`crate::interaction`]).
    pub(crate) fn robot_wrench_args(
        &self,
        ri: usize,
        rv: &RobotVars,
        force_vars: &[VariableId],
        surface_vars: &[Option<VariableId>],
    ) -> (Vec<WrenchLayout>, Vec<VariableId>) {
        let mut layouts = Vec::new();
        let mut args = rv.vars.clone();
        for (ci, c) in self.contacts.iter().enumerate() {
            if c.robot == ri {
                layouts.push(self.wrench_layout(c));
                args.push(force_vars[ci]);
            }
        }
        for ci in self.reactions_on(ri) {
            let c = &self.contacts[ci];
            if let Some(l) = self.reaction_layout(c) {
                let slide = l.slide.is_some();
                layouts.push(l);
                args.push(force_vars[ci]);
                if slide {
                    if let Some(Some(v)) = surface_vars.get(ci) {
                        args.push(*v);
                    }
                }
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
