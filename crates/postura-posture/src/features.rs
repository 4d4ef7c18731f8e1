//! The posture features composed on the geometric layer (paper Sec. IV-A): contacts
//! (eq. 25 and the point and fixed contacts), frame targets, the gaze task and the
//! centre of mass are written as expressions of frames, points and vectors; their
//! derivatives come from the expression graph (`postura-expr`).
//!
//! Robot link frames enter the graph as user nodes on the robot's variables
//! ([`LinkPose`]): their value and their 6 × nv Jacobian come from the robot layer's
//! kinematics. The graph evaluates each node once per iterate and shares it between
//! every feature on that link; all the nodes of one robot, and its statics and
//! collision functions, read one forward-kinematics pass (the robot's
//! [`SharedRobot`](crate::state::SharedRobot)). The centre of mass is a node backed by
//! the robot layer's CoM Jacobian ([`ComNode`]).
//!
//! A user feature is written the same way: take frames from [`FeatureGraph::link_frame`]
//! or [`FeatureGraph::frame`], combine them, and add the expression with
//! [`FeatureGraph::add_constraint`] (see [`crate::PostureSpec::build_with`]).

use crate::entity::{Entity, FrameRef};
use crate::problem::{invalid, PostureError};
use crate::state::{lock, RobotState, SharedRobot};
use nalgebra::{DMatrixViewMut, Matrix3, Vector3};
use postura_expr::{
    Array, Context, Coordinate, ExprFunction, Frame, Kind, Point, Scalar, Variable, VectorLike,
};
use postura_manifold::ManifoldRef;
use postura_sqp::{Args, ProblemBuilder, VariableId};
use std::collections::HashMap;

/// The pose of a robot link, T_link(x) with x the robot's variables, as a graph node:
/// value [t, vec(R)] and Jacobian rows (dt, w) (linear velocity of the link origin,
/// angular velocity, world) from `Model::link_jacobian`, in the variables' tangent
/// columns. Non-finite configurations give NaN values.
pub struct LinkPose {
    name: String,
    robot: SharedRobot,
    link: usize,
}

impl ExprFunction for LinkPose {
    fn name(&self) -> &str {
        &self.name
    }
    fn output_kind(&self) -> Kind {
        Kind::Transformation
    }
    fn evaluate(
        &mut self,
        inputs: Args<'_>,
        value: &mut [f64],
        jacobian: Option<DMatrixViewMut<'_, f64>>,
    ) {
        let mut st = lock(&self.robot);
        if st.update(&inputs).is_err() {
            value.fill(f64::NAN);
            return;
        }
        let (r, p) = st.model.link_placement(&st.data, self.link);
        value[..3].copy_from_slice(p.as_slice());
        value[3..12].copy_from_slice(r.as_slice());
        if let Some(j) = jacobian {
            let RobotState { model, data, .. } = &mut *st;
            if model
                .link_jacobian(data, self.link, &Vector3::zeros(), j)
                .is_err()
            {
                value.fill(f64::NAN);
            }
        }
    }
}

/// A robot's centre of mass (world) as a graph node, with its 3 × nv Jacobian from
/// `Model::center_of_mass_jacobian`.
pub struct ComNode {
    name: String,
    robot: SharedRobot,
}

impl ExprFunction for ComNode {
    fn name(&self) -> &str {
        &self.name
    }
    fn output_kind(&self) -> Kind {
        Kind::Coordinate
    }
    fn evaluate(
        &mut self,
        inputs: Args<'_>,
        value: &mut [f64],
        jacobian: Option<DMatrixViewMut<'_, f64>>,
    ) {
        let mut st = lock(&self.robot);
        if st.update(&inputs).is_err() {
            value.fill(f64::NAN);
            return;
        }
        let RobotState { model, data, .. } = &mut *st;
        let c = match jacobian {
            Some(j) => model.center_of_mass_jacobian(data, j),
            None => model.center_of_mass(data),
        };
        match c {
            Ok(c) => value.copy_from_slice(c.as_slice()),
            Err(_) => value.fill(f64::NAN),
        }
    }
}

/// One robot in the graph: its variables and the nodes made so far.
struct RobotNodes {
    name: String,
    vars: Vec<Variable>,
    state: SharedRobot,
    links: HashMap<usize, Frame>,
    com: Option<Point>,
}

/// The expression graph of a posture problem: the robots' variables, their link frames
/// and centres of mass, and the World frame of the environment.
pub struct FeatureGraph {
    ctx: Context,
    robots: Vec<RobotNodes>,
    /// The frames F(u) of the surface contacts, by contact index.
    surface_points: HashMap<usize, Frame>,
    /// The frames of the free objects, by environment index.
    objects: HashMap<usize, Frame>,
    /// The contacts' force variables and where they act, by contact index
    /// ([`crate::wrenches`]).
    pub(crate) forces: HashMap<usize, crate::wrenches::ContactForce>,
}

impl Default for FeatureGraph {
    fn default() -> Self {
        Self::new()
    }
}

impl FeatureGraph {
    /// An empty graph.
    pub fn new() -> Self {
        Self {
            ctx: Context::new(),
            robots: Vec::new(),
            surface_points: HashMap::new(),
            objects: HashMap::new(),
            forces: HashMap::new(),
        }
    }

    /// The graph (to build constants and expressions).
    pub fn context(&self) -> &Context {
        &self.ctx
    }

    /// The World frame.
    pub fn world(&self) -> Frame {
        self.ctx.world()
    }

    /// Registers a robot: its problem variables `(id, name, manifold, initial)` in the
    /// robot's argument order ([t, R, q] or [q]) and its kinematics cache. Returns its index.
    pub(crate) fn add_robot(
        &mut self,
        name: &str,
        vars: &[(VariableId, String, ManifoldRef, Vec<f64>)],
        state: SharedRobot,
    ) -> Result<usize, PostureError> {
        let item = format!("robot '{name}'");
        let mut vs = Vec::new();
        for (id, n, m, x) in vars {
            let v = self
                .ctx
                .variable(*id, n, m.clone(), x)
                .map_err(|e| invalid(&item, e.to_string()))?;
            vs.push(v);
        }
        self.robots.push(RobotNodes {
            name: name.to_string(),
            vars: vs,
            state,
            links: HashMap::new(),
            com: None,
        });
        Ok(self.robots.len() - 1)
    }

    fn robot(&mut self, robot: usize) -> Result<&mut RobotNodes, PostureError> {
        let n = self.robots.len();
        self.robots.get_mut(robot).ok_or_else(|| {
            invalid(
                "feature",
                format!("robot index {robot} out of range ({n} robots)"),
            )
        })
    }

    /// The frame of a robot link (its pose a [`LinkPose`] node, made once per link).
    pub fn link_frame(&mut self, robot: usize, link: usize) -> Result<Frame, PostureError> {
        let world = self.ctx.world();
        let ctx = self.ctx.clone();
        let r = self.robot(robot)?;
        if let Some(f) = r.links.get(&link) {
            return Ok(f.clone());
        }
        let model = lock(&r.state).model.clone();
        let Some(info) = model.links().get(link) else {
            return Err(invalid(
                format!("robot '{}'", r.name),
                format!("link index {link} out of range"),
            ));
        };
        let name = format!("{} {}", r.name, info.name);
        let node = LinkPose {
            name: name.clone(),
            robot: r.state.clone(),
            link,
        };
        let inputs: Vec<&Variable> = r.vars.iter().collect();
        let pose = ctx
            .variable_function(node, &inputs)
            .map_err(|e| invalid(&name, e.to_string()))?;
        let frame = world.child(&name, &pose);
        r.links.insert(link, frame.clone());
        Ok(frame)
    }

    /// A robot's centre of mass, a point of the World frame (a [`ComNode`], made once).
    pub fn com(&mut self, robot: usize) -> Result<Point, PostureError> {
        let world = self.ctx.world();
        let ctx = self.ctx.clone();
        let r = self.robot(robot)?;
        if let Some(c) = &r.com {
            return Ok(c.clone());
        }
        let name = format!("{} centre of mass", r.name);
        let node = ComNode {
            name: name.clone(),
            robot: r.state.clone(),
        };
        let inputs: Vec<&Variable> = r.vars.iter().collect();
        let c: Coordinate = ctx
            .variable_function(node, &inputs)
            .map_err(|e| invalid(&name, e.to_string()))?;
        let p = world.point(&c);
        r.com = Some(p.clone());
        Ok(p)
    }

    /// The frame of the geometric layer that `r` names.
    pub fn frame(&mut self, r: &FrameRef) -> Result<Frame, PostureError> {
        let parent = match r.entity {
            Entity::World => self.ctx.world(),
            Entity::Link { robot, link } => self.link_frame(robot, link)?,
            Entity::Object { object } => self.object_frame(object)?,
            Entity::SurfacePoint { contact } => {
                self.surface_points.get(&contact).cloned().ok_or_else(|| {
                    invalid(
                        "feature",
                        format!("contact {contact} has no surface location"),
                    )
                })?
            }
        };
        if r.offset == nalgebra::Isometry3::identity() {
            return Ok(parent);
        }
        Ok(parent.child("frame", &self.ctx.transformation(&r.offset)))
    }

    /// The frame of free object `object` (its pose the object's placement variable).
    pub fn object_frame(&self, object: usize) -> Result<Frame, PostureError> {
        self.objects.get(&object).cloned().ok_or_else(|| {
            invalid(
                "feature",
                format!("environment object {object} is not a free object"),
            )
        })
    }

    /// Registers the frame of free object `object` ([`crate::objects`]).
    pub(crate) fn add_object(&mut self, object: usize, frame: Frame) {
        self.objects.insert(object, frame);
    }

    /// Registers the frame F(u) of surface contact `contact` ([`crate::surfaces`]).
    pub(crate) fn add_surface_point(&mut self, contact: usize, frame: Frame) {
        self.surface_points.insert(contact, frame);
    }

    /// Registers `lower ≤ expr ≤ upper` as a constraint of `builder`, on exactly the
    /// variables it depends on.
    pub fn add_constraint(
        &self,
        builder: &mut ProblemBuilder,
        feature: &Feature,
        name: &str,
    ) -> Result<(), PostureError> {
        self.ctx
            .add_constraint(builder, &feature.expr, name, &feature.lower, &feature.upper)
            .map(|_| ())
            .map_err(|e| invalid(name, e.to_string()))
    }
}

/// A constraint expression with its bounds.
pub struct Feature {
    /// The rows.
    pub expr: Array,
    /// Lower bounds, one per row.
    pub lower: Vec<f64>,
    /// Upper bounds, one per row.
    pub upper: Vec<f64>,
}

impl Feature {
    /// Rows from scalars, each with its bounds.
    pub fn from_rows(ctx: &Context, rows: &[(Scalar, f64, f64)]) -> Result<Feature, PostureError> {
        let parts: Vec<&dyn VectorLike> = rows.iter().map(|r| &r.0 as &dyn VectorLike).collect();
        let expr = ctx
            .stack(&parts)
            .map_err(|e| invalid("feature", e.to_string()))?;
        Ok(Feature {
            expr,
            lower: rows.iter().map(|r| r.1).collect(),
            upper: rows.iter().map(|r| r.2).collect(),
        })
    }
}

/// Planar contact (paper eq. 25) of a contact frame C on a surface frame S (z_S the
/// normal): `(O_C − O_S)·z_S = 0`, `x_C·z_S = 0`, `y_C·z_S = 0`, `z_C·z_S ≥ 0`, and, for a
/// bounded surface of half extents (a, b), every corner k of the contact polygon (in C)
/// inside it: `(P_k − O_S)·x_S ∈ [−a, a]`, `(P_k − O_S)·y_S ∈ [−b, b]`.
pub fn planar_contact(
    c: &Frame,
    s: &Frame,
    half_extents: Option<[f64; 2]>,
    corners: &[Vector3<f64>],
) -> Result<Feature, PostureError> {
    let ctx = c.context();
    let (os, zs) = (s.origin(), s.z_axis());
    let mut rows = vec![
        ((&c.origin() - &os).dot(&zs), 0.0, 0.0),
        (c.x_axis().dot(&zs), 0.0, 0.0),
        (c.y_axis().dot(&zs), 0.0, 0.0),
        (c.z_axis().dot(&zs), 0.0, f64::INFINITY),
    ];
    if let Some([a, b]) = half_extents {
        let (xs, ys) = (s.x_axis(), s.y_axis());
        for k in corners {
            let d = &c.point(&ctx.coordinate(*k)) - &os;
            rows.push((d.dot(&xs), -a, a));
            rows.push((d.dot(&ys), -b, b));
        }
    }
    Feature::from_rows(ctx, &rows)
}

/// A point P on a surface frame S: `(P − O_S)·z_S = 0` and, for a bounded surface,
/// `(P − O_S)·x_S ∈ [−a, a]`, `(P − O_S)·y_S ∈ [−b, b]`.
pub fn point_on_plane(
    p: &Point,
    s: &Frame,
    half_extents: Option<[f64; 2]>,
) -> Result<Feature, PostureError> {
    let d = p - &s.origin();
    let mut rows = vec![(d.dot(s.z_axis()), 0.0, 0.0)];
    if let Some([a, b]) = half_extents {
        rows.push((d.dot(s.x_axis()), -a, a));
        rows.push((d.dot(s.y_axis()), -b, b));
    }
    Feature::from_rows(s.context(), &rows)
}

/// Frame F at a target frame T: the position rows `(O_F − O_T)·e_k = 0` on the selected
/// world axes e_k and, with `orientation`, the rows `log(R_Tᵀ R_F) = 0`: the rotation
/// vector of F in T, which vanishes only at the target orientation (no spurious zeros at
/// the rotations by π, where residuals made of the axes' cross products vanish too), and
/// whose Jacobian at the target is the angular velocity's, expressed in T.
pub fn frame_target(
    f: &Frame,
    t: &Frame,
    axes: [bool; 3],
    orientation: bool,
) -> Result<Feature, PostureError> {
    let ctx = f.context();
    let world = ctx.world();
    let mut rows = Vec::new();
    let d = &f.origin() - &t.origin();
    for (k, on) in axes.iter().enumerate() {
        if *on {
            let mut e = [0.0; 3];
            e[k] = 1.0;
            rows.push((d.dot(world.vector_along(e)), 0.0, 0.0));
        }
    }
    if orientation {
        let log = f
            .pose_in(t)
            .rotation()
            .log()
            .map_err(|e| invalid("orientation target", e.to_string()))?;
        for k in 0..3 {
            let ek = log.element(k).expect("three coordinates");
            rows.push((ek, 0.0, 0.0));
        }
    }
    Feature::from_rows(ctx, &rows)
}

/// Gaze (the camera example of Sec. IV-A): the target T on the optical axis z of the
/// camera frame C, in front of it: `(T − O_C)·x_C = 0`, `(T − O_C)·y_C = 0`,
/// `(T − O_C)·z_C ≥ 0`.
pub fn gaze(camera: &Frame, target: &Point) -> Result<Feature, PostureError> {
    let d = target - &camera.origin();
    Feature::from_rows(
        camera.context(),
        &[
            (d.dot(camera.x_axis()), 0.0, 0.0),
            (d.dot(camera.y_axis()), 0.0, 0.0),
            (d.dot(camera.z_axis()), 0.0, f64::INFINITY),
        ],
    )
}

/// Centre of mass C within `[lower, upper]` on the world axes with a finite bound.
pub fn com_box(com: &Point, lower: &[f64; 3], upper: &[f64; 3]) -> Result<Feature, PostureError> {
    let world = com.frame().context().world();
    let c = com.coords_in(&world);
    let rows: Vec<(Scalar, f64, f64)> = (0..3)
        .filter(|&k| lower[k].is_finite() || upper[k].is_finite())
        .map(|k| (c.element(k).expect("three coordinates"), lower[k], upper[k]))
        .collect();
    if rows.is_empty() {
        return Err(invalid(
            "centre-of-mass task",
            "a centre-of-mass task needs at least one bounded axis",
        ));
    }
    Feature::from_rows(com.frame().context(), &rows)
}

/// A rotation matrix's columns as world vectors (for tests and user features).
pub fn world_axes(ctx: &Context, r: &Matrix3<f64>) -> [postura_expr::Vector; 3] {
    let w = ctx.world();
    [0, 1, 2].map(|i| w.vector_along([r[(0, i)], r[(1, i)], r[(2, i)]]))
}
