//! Robots in contact with each other (paper Sec. V-B): a contact of type
//! [`ContactGeometry::OnRobot`] places the contact frame C of robot A at a frame D on a
//! link of robot B. Its wrench variable is the wrench B applies to A at C; B receives the
//! opposite point forces at the same points, fixed in D (at C ≡ D), or moving along D's x
//! axis with the contact-location variable σ of a sliding contact. B's inverse statics
//! takes those reactions as wrench layouts with the negative force unit (and σ as the
//! moving point's argument), its graph equilibrium as point forces of sign −1.
//!
//! A sliding contact (a hand anywhere along a handle) is written like a surface contact on
//! a segment of D's x axis ([`postura_expr::Surface::Segment`]): O_C = O_D + σ x_D with
//! σ ∈ [−h, h], and its force is kept orthogonal to the axis, f·x_D = 0.
//!
//! Robots keep apart (eq. 4 between robots): every pair of collision shapes of two robots
//! is at least the larger of their self-collision thresholds apart, except the links in
//! contact with each other ([`PostureSpec::robots_touch`]).

use crate::assembly::{pb, Assembly};
use crate::entity::FrameRef;
use crate::functions::WrenchLayout;
use crate::problem::*;
use crate::state::{lock, robot_arg_count, RobotState, SharedRobot};
use nalgebra::{DMatrixViewMut, Vector3};
use postura_robot::{CollisionModel, DistanceResult, WorldShape};
use postura_sqp::{Args, Function, JacobianSpace, VariableId};
use std::sync::Arc;

impl PostureSpec {
    /// Checks the robot–robot contacts and sets each unilateral one's support normal to
    /// the other robot's frame z at the initial postures (it sets the starting forces).
    pub(crate) fn start_robot_contacts(&mut self) -> Result<(), PostureError> {
        for ci in 0..self.contacts.len() {
            let c = &self.contacts[ci];
            let ContactGeometry::OnRobot {
                robot,
                link,
                frame,
                slide,
                ..
            } = &c.geometry
            else {
                continue;
            };
            let item = format!("contact '{}'", c.name);
            let other = self
                .robots
                .get(*robot)
                .ok_or_else(|| invalid(&item, format!("robot index {robot} out of range")))?;
            if *robot == c.robot {
                return Err(invalid(&item, "both frames are on the same robot"));
            }
            if *link >= other.model.links().len() {
                return Err(invalid(&item, "link index of the other robot out of range"));
            }
            if let Some(h) = slide {
                if !(h.is_finite() && *h > 0.0 && matches!(c.wrench, WrenchModel::Force)) {
                    return Err(invalid(
                        &item,
                        "a sliding contact needs a positive half length and one force",
                    ));
                }
            }
            let mut data = postura_robot::Data::new(&other.model);
            other
                .model
                .forward_kinematics(&mut data, &other.initial)
                .map_err(|source| PostureError::Robot {
                    item: item.clone(),
                    source,
                })?;
            let (lr, _) = other.model.link_placement(&data, *link);
            let z = lr * frame.0.column(2);
            if let Support::Unilateral { normal, .. } = &mut self.contacts[ci].support {
                *normal = z;
            }
        }
        Ok(())
    }

    /// The contacts whose other side is a link of robot `robot` (their reactions act on it).
    pub fn reactions_on(&self, robot: usize) -> Vec<usize> {
        (0..self.contacts.len())
            .filter(|&ci| {
                matches!(self.contacts[ci].geometry, ContactGeometry::OnRobot { robot: r, .. } if r == robot)
            })
            .collect()
    }

    /// The wrench layout of the reaction of robot–robot contact `c` on the other robot:
    /// the contact's points (in C) placed in D on the other robot's link, with the
    /// negative of the contact's force unit, and D's x axis as the sliding direction.
    pub(crate) fn reaction_layout(&self, c: &ContactSpec) -> Option<WrenchLayout> {
        let ContactGeometry::OnRobot {
            link, frame, slide, ..
        } = &c.geometry
        else {
            return None;
        };
        let own = self.wrench_layout(c);
        let (r, p) = frame;
        let (cr, cp) = c.frame;
        // A point at `k` in the robot's link frame is at cᵀ(k − cp) in C, so at the same
        // coordinates in D.
        let points = own
            .points
            .iter()
            .map(|k| p + r * (cr.transpose() * (k - cp)))
            .collect();
        Some(WrenchLayout {
            link: *link,
            points,
            with_couple: own.with_couple,
            scale: -own.scale,
            slide: slide.map(|_| r * Vector3::x()),
        })
    }

    /// Whether the pair (link `la` of robot `a`, link `lb` of robot `b`) is left out of
    /// their collision avoidance: a link on the body of, or downstream of, a link in
    /// contact with the other robot, against the touched link's body and the links
    /// downstream of it (a gripper's fingers close around the bar it grips, two grippers
    /// that hold each other interlock).
    pub fn robots_touch(&self, a: usize, b: usize, la: usize, lb: usize) -> bool {
        let (ma, mb) = (&self.robots[a].model, &self.robots[b].model);
        let within = |m: &postura_robot::Model, contact: usize, link: usize| {
            let (n, x) = (m.links()[contact].node, m.links()[link].node);
            n <= x && x < m.subtree_end(n)
        };
        self.robot_contact_links(a, b)
            .iter()
            .any(|&(ca, cb)| within(ma, ca, la) && within(mb, cb, lb))
    }

    /// The links of robots `a` and `b` in contact with each other.
    pub(crate) fn robot_contact_links(&self, a: usize, b: usize) -> Vec<(usize, usize)> {
        let mut out = Vec::new();
        for c in &self.contacts {
            if let ContactGeometry::OnRobot { robot, link, .. } = c.geometry {
                if c.robot == a && robot == b {
                    out.push((c.link, link));
                } else if c.robot == b && robot == a {
                    out.push((link, c.link));
                }
            }
        }
        out
    }
}

impl Assembly<'_> {
    /// The location variable σ of a sliding robot–robot contact and its frame: D's
    /// segment [−h, h] along x, σ starting at the projection of C's initial origin.
    pub(crate) fn add_slide_variable(&mut self, ci: usize) -> Result<(), PostureError> {
        let spec = self.spec;
        let c = &spec.contacts[ci];
        let ContactGeometry::OnRobot {
            robot,
            link,
            frame,
            slide: Some(h),
            ..
        } = &c.geometry
        else {
            return Ok(());
        };
        let item = format!("contact '{}'", c.name);
        let d = FrameRef::on_link(*robot, *link, frame);
        let c_frame = FrameRef::on_link(c.robot, c.link, &c.frame);
        let (d_pose, c_pose) = (
            self.graph.frame(&d)?.pose_in(&self.graph.world()).value(),
            self.graph
                .frame(&c_frame)?
                .pose_in(&self.graph.world())
                .value(),
        );
        let local = d_pose.inverse_transform_point(&c_pose.translation.vector.into());
        let s = postura_expr::Surface::Segment { half_length: *h };
        let u0 = s.parameter_near(&local.coords);
        let name = format!("{} location", c.name);
        let (v, var) = self.graph_variable(&item, &name, s.manifold(), &u0, 0.05, s.bounds())?;
        let parent = self.graph.frame(&d)?;
        let f = postura_expr::surface_frame(&parent, &name, &s, &var)
            .map_err(|e| invalid(&item, e.to_string()))?;
        self.graph.add_surface_point(ci, f);
        self.surface_vars[ci] = Some(v);
        Ok(())
    }

    /// The friction cone of a unilateral robot–robot contact along C (on the graph), and
    /// a sliding contact's force orthogonal to the axis (`f·x_D = 0`).
    pub(crate) fn add_robot_contact_forces(&mut self, ci: usize) -> Result<(), PostureError> {
        let spec = self.spec;
        let c = &spec.contacts[ci];
        let ContactGeometry::OnRobot {
            robot,
            link,
            frame,
            slide,
            ..
        } = &c.geometry
        else {
            return Ok(());
        };
        let item = format!("contact '{}'", c.name);
        let var = self.graph.force_variable(ci)?;
        let f = var.as_array().map_err(|e| invalid(&item, e.to_string()))?;
        let fc = self
            .graph
            .frame(&FrameRef::on_link(c.robot, c.link, &c.frame))?;
        if let Support::Unilateral { friction, .. } = c.support {
            let feature = crate::surfaces::friction_in_frame(&f, f.len() / 3, &fc, friction)?;
            let name = format!("{} friction", c.name);
            self.graph.add_constraint(&mut self.b, &feature, &name)?;
        }
        if slide.is_some() {
            let d = self.graph.frame(&FrameRef::on_link(*robot, *link, frame))?;
            let world = self.graph.world();
            let fw = world.vector(&f.coordinate(0).ok_or_else(|| invalid(&item, "no force"))?);
            let row = fw.dot(d.x_axis());
            let feature =
                crate::features::Feature::from_rows(self.graph.context(), &[(row, 0.0, 0.0)])?;
            let name = format!("{} force across the axis", c.name);
            self.graph.add_constraint(&mut self.b, &feature, &name)?;
        }
        Ok(())
    }

    /// Collision avoidance between robots `a` < `b`: every pair of their collision shapes
    /// at least ε apart (the larger of their self-collision thresholds), except the pairs
    /// of links in contact with each other.
    pub(crate) fn add_robot_robot_collision(
        &mut self,
        a: usize,
        b: usize,
    ) -> Result<(), PostureError> {
        let spec = self.spec;
        let (ra, rb) = (&spec.robots[a], &spec.robots[b]);
        let (Some(ca), Some(cb)) = (ra.collision.clone(), rb.collision.clone()) else {
            return Ok(());
        };
        let eps = match (ra.self_collision, rb.self_collision) {
            (None, None) => return Ok(()),
            (x, y) => x.unwrap_or(0.0).max(y.unwrap_or(0.0)),
        };
        let item = format!("robots '{}' and '{}' collision", ra.name, rb.name);
        let mut pairs = Vec::new();
        for (i, si) in ca.shapes().iter().enumerate() {
            for (j, sj) in cb.shapes().iter().enumerate() {
                if !spec.robots_touch(a, b, si.link, sj.link) {
                    pairs.push((i, j));
                }
            }
        }
        if pairs.is_empty() {
            return Ok(());
        }
        let m = pairs.len();
        let (va, vb) = (&self.robot_vars[a], &self.robot_vars[b]);
        let mut args: Vec<VariableId> = va.vars.clone();
        args.extend(&vb.vars);
        let f = RobotRobotCollision::new([va.state.clone(), vb.state.clone()], [ca, cb], pairs);
        self.b
            .add_constraint(f, &args, &vec![eps; m], &vec![f64::INFINITY; m])
            .map_err(pb(&item))?;
        Ok(())
    }
}

/// Distances between the collision shapes of two robots: one row per (shape of the first
/// robot, shape of the second); arguments: the first robot's variables, then the
/// second's. The gradient is `nᵀ(J_b − J_a)` with each robot's own point Jacobian.
pub struct RobotRobotCollision {
    robots: [SharedRobot; 2],
    collision: [Arc<CollisionModel>; 2],
    pairs: Vec<(usize, usize)>,
    grad: [Vec<f64>; 2],
}

impl RobotRobotCollision {
    /// Rows: one per pair of shape indices.
    pub fn new(
        robots: [SharedRobot; 2],
        collision: [Arc<CollisionModel>; 2],
        pairs: Vec<(usize, usize)>,
    ) -> Self {
        let nv = [0, 1].map(|k| lock(&robots[k]).model.nv());
        Self {
            robots,
            collision,
            pairs,
            grad: nv.map(|n| vec![0.0; n]),
        }
    }
}

impl Function for RobotRobotCollision {
    fn name(&self) -> &str {
        "robot collision"
    }
    fn output_size(&self) -> usize {
        self.pairs.len()
    }
    fn jacobian_space(&self) -> JacobianSpace {
        JacobianSpace::Tangent
    }
    fn evaluate(
        &mut self,
        args: Args<'_>,
        value: &mut [f64],
        mut jac: Option<DMatrixViewMut<'_, f64>>,
    ) {
        let mut sa = lock(&self.robots[0]);
        let mut sb = lock(&self.robots[1]);
        let ka = robot_arg_count(&sa.model);
        // The second robot's arguments follow the first's.
        let ok_a = sa.update(&args).is_ok();
        let ok_b = sb.update_from(&args, ka).is_ok();
        if !(ok_a && ok_b) {
            return crate::functions::fail(value, jac);
        }
        let RobotState {
            model: ma,
            data: da,
            ..
        } = &mut *sa;
        let RobotState {
            model: mb,
            data: db,
            ..
        } = &mut *sb;
        let nva = ma.nv();
        for (row, &(i, j)) in self.pairs.iter().enumerate() {
            let other: WorldShape = self.collision[1].shape_in_world(mb, db, j);
            let d = match self.collision[0].distance_to_world(ma, da, i, &other) {
                Ok(d) => d,
                Err(_) => {
                    value[row] = f64::NAN;
                    continue;
                }
            };
            value[row] = d.distance;
            let Some(jm) = jac.as_mut() else { continue };
            if self.collision[0]
                .distance_gradient(ma, da, &d, i, None, &mut self.grad[0])
                .is_ok()
            {
                jm.view_mut((row, 0), (1, self.grad[0].len()))
                    .copy_from_slice(&self.grad[0]);
            }
            // The second robot's witness point seen as shape a of a distance whose normal
            // points away from it: its gradient −(−n)ᵀJ_b = nᵀJ_b.
            let flipped = DistanceResult {
                distance: d.distance,
                point_a: d.point_b,
                point_b: d.point_a,
                normal: -d.normal,
            };
            if self.collision[1]
                .distance_gradient(mb, db, &flipped, j, None, &mut self.grad[1])
                .is_ok()
            {
                jm.view_mut((row, nva), (1, self.grad[1].len()))
                    .copy_from_slice(&self.grad[1]);
            }
        }
    }
}
