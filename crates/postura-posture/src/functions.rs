//! The constraint and cost functions of the posture generator (paper eq. 2–10, 25, 34).
//!
//! Robot functions take the robot's variables first — `[t (R^3), R (SO(3)), q (R^nq)]`
//! for a free-flyer, `[q]` for a fixed base — and give their Jacobians in tangent
//! coordinates ([`JacobianSpace::Tangent`]), so the robot's Jacobian columns
//! `[dt, dω, dq]` are written directly. Contact force variables are Euclidean, so their
//! tangent columns are the plain derivatives. All scratch is allocated at construction:
//! evaluation allocates nothing.
//!
//! When the robot model rejects a configuration (non-finite numbers), the functions
//! write NaN values, which the solver reports as a non-finite function.

// Small fixed-size loops over axes read best with explicit indices.
#![allow(clippy::needless_range_loop)]

use super::state::{lock, robot_arg_count, RobotState, SharedRobot};
use nalgebra::{DMatrix, DMatrixViewMut, Matrix3, Vector3};
use postura_robot::{
    CollisionModel, ConvexShape, ExternalWrench, WorldShape, WRENCH_DERIVATIVE_COLUMNS,
};
use postura_sqp::{zero_jacobian, Args, Function, JacobianSpace};
use std::sync::Arc;

fn v3(s: &[f64]) -> Vector3<f64> {
    Vector3::new(s[0], s[1], s[2])
}

/// NaN values and a zero Jacobian: a function that cannot be evaluated at this point.
pub(crate) fn fail(value: &mut [f64], jac: Option<DMatrixViewMut<'_, f64>>) {
    value.fill(f64::NAN);
    if let Some(mut j) = jac {
        zero_jacobian(&mut j);
    }
}

/// A plane: origin, unit normal (towards the free side) and in-plane axes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    /// A point of the plane (world).
    pub origin: Vector3<f64>,
    /// Unit normal (world), pointing out of the surface (towards the robot).
    pub normal: Vector3<f64>,
    /// First in-plane unit axis (world).
    pub u: Vector3<f64>,
    /// Second in-plane unit axis, `normal × u`.
    pub v: Vector3<f64>,
    /// Half extents along `u` and `v` of the rectangular surface patch centred at
    /// `origin`; `None` for an unbounded plane.
    pub half_extents: Option<[f64; 2]>,
}

impl Plane {
    /// A plane through `origin` with normal `normal` (normalized) and first axis the
    /// projection of `x_axis` on the plane (or any orthogonal axis if degenerate).
    pub fn new(
        origin: Vector3<f64>,
        normal: Vector3<f64>,
        x_axis: Option<Vector3<f64>>,
        half_extents: Option<[f64; 2]>,
    ) -> Option<Plane> {
        let n = normal.try_normalize(1e-12)?;
        let guess = x_axis.unwrap_or_else(|| {
            if n.x.abs() < 0.9 {
                Vector3::x()
            } else {
                Vector3::y()
            }
        });
        let u = (guess - n * n.dot(&guess))
            .try_normalize(1e-9)
            .or_else(|| {
                let g = if n.x.abs() < 0.9 {
                    Vector3::x()
                } else {
                    Vector3::y()
                };
                (g - n * n.dot(&g)).try_normalize(1e-9)
            })?;
        Some(Plane {
            origin,
            normal: n,
            u,
            v: n.cross(&u),
            half_extents,
        })
    }
}

// ---------------------------------------------------------------------------------------
// Statics: equilibrium (6) and torque limits (3).
// ---------------------------------------------------------------------------------------

/// How a contact's force variable maps to external wrenches on a link.
#[derive(Debug, Clone)]
pub struct WrenchLayout {
    /// Link the wrenches act on.
    pub link: usize,
    /// Application points in the link frame, one point force (3 variables) each; or the
    /// single point of a force-and-couple wrench (6 variables) when `with_couple`.
    pub points: Vec<Vector3<f64>>,
    /// Whether the variable is a force and a couple (R^6) at `points[0]`.
    pub with_couple: bool,
    /// Force unit s: the variable holds forces (and couples) divided by s (N), so that
    /// force variables have typical magnitudes of order 1 like the joints. A negative s
    /// applies the opposite forces (the reaction of a contact between two robots).
    pub scale: f64,
    /// A sliding application point: the points move by σ·`dir` (link frame) with σ a
    /// contact-location variable (R, one number), the argument right after the force
    /// variable.
    pub slide: Option<Vector3<f64>>,
}

impl WrenchLayout {
    /// Size of the force variable.
    pub fn variable_size(&self) -> usize {
        if self.with_couple {
            6
        } else {
            3 * self.points.len()
        }
    }
}

/// Inverse statics with the contact wrenches: `τ = g(q) − Jᵀ w` (Alg. 1) and its exact
/// Jacobian (Alg. 2) w.r.t. the configuration and every force variable.
struct StaticsCore {
    robot: SharedRobot,
    layouts: Vec<WrenchLayout>,
    wrenches: Vec<ExternalWrench>,
    dq: DMatrix<f64>,
    dw: DMatrix<f64>,
    nra: usize,
}

impl StaticsCore {
    fn new(robot: SharedRobot, layouts: Vec<WrenchLayout>) -> Self {
        let (nv, nra) = {
            let st = lock(&robot);
            (st.model.nv(), robot_arg_count(&st.model))
        };
        let mut wrenches = Vec::new();
        for l in &layouts {
            for p in &l.points {
                wrenches.push(ExternalWrench {
                    link: l.link,
                    point: *p,
                    force: Vector3::zeros(),
                    couple: Vector3::zeros(),
                });
                if l.with_couple {
                    break;
                }
            }
        }
        let nw = wrenches.len();
        Self {
            robot,
            layouts,
            wrenches,
            dq: DMatrix::zeros(nv, nv),
            dw: DMatrix::zeros(nv, WRENCH_DERIVATIVE_COLUMNS * nw),
            nra,
        }
    }

    /// Fills the wrenches from the force (and sliding location) arguments.
    fn load(&mut self, args: &Args<'_>) {
        let mut w = 0;
        let mut a = self.nra;
        for l in &self.layouts {
            let f = args.get(a);
            a += 1;
            let shift = match l.slide {
                Some(dir) => {
                    a += 1;
                    dir * args.get(a - 1)[0]
                }
                None => Vector3::zeros(),
            };
            let n = if l.with_couple { 1 } else { l.points.len() };
            for k in 0..n {
                self.wrenches[w + k].point = l.points[k] + shift;
            }
            if l.with_couple {
                self.wrenches[w].force = l.scale * v3(&f[0..3]);
                self.wrenches[w].couple = l.scale * v3(&f[3..6]);
                w += 1;
            } else {
                for k in 0..l.points.len() {
                    self.wrenches[w].force = l.scale * v3(&f[3 * k..3 * k + 3]);
                    w += 1;
                }
            }
        }
    }

    /// Computes τ (into the state's data) and, if `jac`, the Jacobians into `dq`, `dw`.
    fn compute(
        &mut self,
        args: &Args<'_>,
        jac: bool,
    ) -> Option<std::sync::MutexGuard<'_, RobotState>> {
        self.load(args);
        let mut st = lock(&self.robot);
        st.update(args).ok()?;
        let RobotState { model, data, .. } = &mut *st;
        if jac {
            model
                .static_torques_jacobian(
                    data,
                    &self.wrenches,
                    self.dq.as_view_mut(),
                    self.dw.as_view_mut(),
                )
                .ok()?;
        } else {
            model.static_torques(data, &self.wrenches).ok()?;
        }
        Some(st)
    }

    /// Writes d τ[row_src] / d(all args) into `out[row_dst, ..]` scaled by `scale`.
    fn write_row(
        &self,
        out: &mut DMatrixViewMut<'_, f64>,
        row_dst: usize,
        row_src: usize,
        scale: f64,
    ) {
        let nv = self.dq.ncols();
        for c in 0..nv {
            out[(row_dst, c)] += scale * self.dq[(row_src, c)];
        }
        let mut col = nv;
        let mut w = 0;
        for l in &self.layouts {
            let row_scale = scale;
            let scale = scale * l.scale;
            let first = w;
            if l.with_couple {
                for i in 0..6 {
                    out[(row_dst, col + i)] +=
                        scale * self.dw[(row_src, WRENCH_DERIVATIVE_COLUMNS * w + i)];
                }
                col += 6;
                w += 1;
            } else {
                for _ in &l.points {
                    for i in 0..3 {
                        out[(row_dst, col + i)] +=
                            scale * self.dw[(row_src, WRENCH_DERIVATIVE_COLUMNS * w + i)];
                    }
                    col += 3;
                    w += 1;
                }
            }
            if let Some(dir) = l.slide {
                // dτ/dσ = Σ over the layout's points of dτ/dp · dir (the point columns).
                let mut d = 0.0;
                for e in first..w {
                    for i in 0..3 {
                        d += self.dw[(row_src, WRENCH_DERIVATIVE_COLUMNS * e + 6 + i)] * dir[i];
                    }
                }
                out[(row_dst, col)] += row_scale * d;
                col += 1;
            }
        }
    }
}

/// Static equilibrium (paper eq. 6: the free-flyer's residual base wrench `τ[0..6] = 0`)
/// and torque limits (eq. 3: `τ[6..]` within the effort limits), from inverse statics
/// with all the robot's contact wrenches. Arguments: the robot's variables, then one
/// force variable per [`WrenchLayout`]. Rows: the 6 base rows (free-flyer with
/// `equilibrium`) then the nq joint rows (with `torques`).
///
/// The rows are divided by `unit` (N, the force unit of the variables): τ/unit, with the
/// bounds to be scaled the same way.
pub struct Statics {
    name: String,
    core: StaticsCore,
    base_rows: usize,
    joint_rows: bool,
    inv_unit: f64,
}

impl Statics {
    /// Equilibrium and/or torque rows, divided by `unit`.
    pub fn new(
        name: String,
        robot: SharedRobot,
        layouts: Vec<WrenchLayout>,
        equilibrium: bool,
        torques: bool,
        unit: f64,
    ) -> Self {
        let ff = lock(&robot).model.is_free_flyer();
        Self {
            name,
            core: StaticsCore::new(robot, layouts),
            base_rows: if ff && equilibrium { 6 } else { 0 },
            joint_rows: torques,
            inv_unit: 1.0 / unit,
        }
    }
}

impl Function for Statics {
    fn name(&self) -> &str {
        &self.name
    }
    fn output_size(&self) -> usize {
        let nv = self.core.dq.nrows();
        let b = lock(&self.core.robot).model.base_nv();
        self.base_rows + if self.joint_rows { nv - b } else { 0 }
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
        let want = jac.is_some();
        let base_rows = self.base_rows;
        let joint_rows = self.joint_rows;
        let (tau_ok, b, nv) = match self.core.compute(&args, want) {
            Some(st) => {
                let b = st.model.base_nv();
                let tau = st.data.torques();
                let nv = tau.len();
                let k = self.inv_unit;
                for (v, t) in value[..base_rows].iter_mut().zip(&tau[..base_rows]) {
                    *v = k * t;
                }
                if joint_rows {
                    for (v, t) in value[base_rows..].iter_mut().zip(&tau[b..]) {
                        *v = k * t;
                    }
                }
                (true, b, nv)
            }
            None => (false, 0, 0),
        };
        if !tau_ok {
            return fail(value, jac);
        }
        if let Some(j) = jac.as_mut() {
            zero_jacobian(j);
            for r in 0..base_rows {
                self.core.write_row(j, r, r, self.inv_unit);
            }
            if joint_rows {
                for r in b..nv {
                    self.core.write_row(j, base_rows + r - b, r, self.inv_unit);
                }
            }
        }
    }
}

/// Cost `w Σ (τ_j / s_j)²` over the joint torques (s_j the effort limit, or 1).
pub struct TorqueCost {
    core: StaticsCore,
    weight: f64,
    scale: Vec<f64>,
    tau: Vec<f64>,
}

impl TorqueCost {
    /// `scale[j]` divides joint torque j (e.g. its effort limit).
    pub fn new(
        robot: SharedRobot,
        layouts: Vec<WrenchLayout>,
        weight: f64,
        scale: Vec<f64>,
    ) -> Self {
        let nv = lock(&robot).model.nv();
        Self {
            core: StaticsCore::new(robot, layouts),
            weight,
            scale,
            tau: vec![0.0; nv],
        }
    }
}

impl Function for TorqueCost {
    fn name(&self) -> &str {
        "torque cost"
    }
    fn output_size(&self) -> usize {
        1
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
        let want = jac.is_some();
        let b = match self.core.compute(&args, want) {
            Some(st) => {
                self.tau.copy_from_slice(st.data.torques());
                st.model.base_nv()
            }
            None => return fail(value, jac),
        };
        let mut s = 0.0;
        for (j, c) in self.scale.iter().enumerate() {
            let t = self.tau[b + j] / c;
            s += t * t;
        }
        value[0] = self.weight * s;
        if let Some(j) = jac.as_mut() {
            zero_jacobian(j);
            for (jj, c) in self.scale.iter().enumerate() {
                let f = 2.0 * self.weight * self.tau[b + jj] / (c * c);
                self.core.write_row(j, 0, b + jj, f);
            }
        }
    }
}

// ---------------------------------------------------------------------------------------
// Friction cones (7).
// ---------------------------------------------------------------------------------------

/// Friction cones on the point forces of a force variable (one per 3 numbers), with the
/// world contact normal n and coefficient μ: the linearized pyramid (inscribed, `sides`
/// faces: `μ cos(π/k) n·f − d_j·f ≥ 0`), linear in f, or the exact cone as the smooth
/// inequalities `n·f ≥ 0`, `μ² (n·f)² − ‖f − (n·f) n‖² ≥ 0`.
pub struct FrictionCone {
    name: String,
    points: usize,
    normal: Vector3<f64>,
    mu: f64,
    /// Face directions (tangent, unit) for the pyramid; empty for the exact cone.
    faces: Vec<Vector3<f64>>,
}

impl FrictionCone {
    /// `sides = None` for the exact cone, `Some(k)` (k ≥ 3) for a k-face pyramid whose
    /// first face direction is `tangent` projected on the plane normal to n (the contact
    /// frame's x axis; the world x axis projected when `None` or parallel to n).
    pub fn new(
        name: String,
        points: usize,
        normal: Vector3<f64>,
        mu: f64,
        sides: Option<usize>,
        tangent: Option<Vector3<f64>>,
    ) -> Self {
        let n = normal.normalize();
        let t1 = Plane::new(Vector3::zeros(), n, tangent, None)
            .map(|p| p.u)
            .unwrap_or(Vector3::x());
        let t2 = n.cross(&t1);
        let faces = match sides {
            None => Vec::new(),
            Some(k) => (0..k)
                .map(|j| {
                    let a = 2.0 * std::f64::consts::PI * j as f64 / k as f64;
                    t1 * a.cos() + t2 * a.sin()
                })
                .collect(),
        };
        Self {
            name,
            points,
            normal: n,
            mu,
            faces,
        }
    }
    fn rows_per_point(&self) -> usize {
        if self.faces.is_empty() {
            2
        } else {
            self.faces.len() + 1
        }
    }
    /// Bounds: every row ≥ 0.
    pub fn bounds(&self) -> (Vec<f64>, Vec<f64>) {
        let m = self.points * self.rows_per_point();
        (vec![0.0; m], vec![f64::INFINITY; m])
    }
}

impl Function for FrictionCone {
    fn name(&self) -> &str {
        &self.name
    }
    fn output_size(&self) -> usize {
        self.points * self.rows_per_point()
    }
    fn is_linear(&self) -> bool {
        !self.faces.is_empty()
    }
    fn evaluate(
        &mut self,
        args: Args<'_>,
        value: &mut [f64],
        mut jac: Option<DMatrixViewMut<'_, f64>>,
    ) {
        let f = args.get(0);
        let n = self.normal;
        let rp = self.rows_per_point();
        if let Some(j) = jac.as_mut() {
            zero_jacobian(j);
        }
        let k = self.faces.len();
        let apothem = if k > 0 {
            self.mu * (std::f64::consts::PI / k as f64).cos()
        } else {
            self.mu
        };
        for p in 0..self.points {
            let fp = v3(&f[3 * p..3 * p + 3]);
            let r0 = p * rp;
            let fnn = n.dot(&fp);
            value[r0] = fnn;
            if let Some(j) = jac.as_mut() {
                for i in 0..3 {
                    j[(r0, 3 * p + i)] = n[i];
                }
            }
            if k > 0 {
                for (jf, d) in self.faces.iter().enumerate() {
                    value[r0 + 1 + jf] = apothem * fnn - d.dot(&fp);
                    if let Some(j) = jac.as_mut() {
                        for i in 0..3 {
                            j[(r0 + 1 + jf, 3 * p + i)] = apothem * n[i] - d[i];
                        }
                    }
                }
            } else {
                let ft = fp - n * fnn;
                let mu2 = self.mu * self.mu;
                value[r0 + 1] = mu2 * fnn * fnn - ft.norm_squared();
                if let Some(j) = jac.as_mut() {
                    // d/df: 2μ² fn n − 2 (I − n nᵀ) f_t = 2μ² fn n − 2 f_t.
                    let g = 2.0 * mu2 * fnn * n - 2.0 * ft;
                    for i in 0..3 {
                        j[(r0 + 1, 3 * p + i)] = g[i];
                    }
                }
            }
        }
    }
}

// ---------------------------------------------------------------------------------------
// Collisions (4), (5).
// ---------------------------------------------------------------------------------------

/// Self-collision distances (paper eq. 4) on the given pairs of shapes: one row per
/// pair, bounded below by the thresholds ε.
pub struct SelfCollision {
    robot: SharedRobot,
    collision: Arc<CollisionModel>,
    pairs: Vec<(usize, usize)>,
    grad: Vec<f64>,
}

impl SelfCollision {
    /// Rows: one per pair (indices into the collision model's shapes).
    pub fn new(
        robot: SharedRobot,
        collision: Arc<CollisionModel>,
        pairs: Vec<(usize, usize)>,
    ) -> Self {
        let nv = lock(&robot).model.nv();
        Self {
            robot,
            collision,
            pairs,
            grad: vec![0.0; nv],
        }
    }
}

impl Function for SelfCollision {
    fn name(&self) -> &str {
        "self-collision"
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
        let mut st = lock(&self.robot);
        if st.update(&args).is_err() {
            drop(st);
            return fail(value, jac);
        }
        let RobotState { model, data, .. } = &mut *st;
        for (row, &(a, b)) in self.pairs.iter().enumerate() {
            match self.collision.distance(model, data, a, b) {
                Ok(d) => {
                    value[row] = d.distance;
                    if let Some(j) = jac.as_mut() {
                        if self
                            .collision
                            .distance_gradient(model, data, &d, a, Some(b), &mut self.grad)
                            .is_ok()
                        {
                            j.view_mut((row, 0), (1, self.grad.len()))
                                .copy_from_slice(&self.grad);
                        }
                    }
                }
                Err(_) => value[row] = f64::NAN,
            }
        }
    }
}

/// An environment obstacle for [`EnvironmentCollision`].
#[derive(Debug, Clone)]
pub enum Obstacle {
    /// The half-space below a plane (distance from the shape's lowest point to the plane).
    Plane(Plane),
    /// A convex solid (box, sphere, capsule, convex mesh).
    Solid(WorldShape),
}

/// Environment-collision distances (paper eq. 5): one row per (robot shape, obstacle)
/// pair, bounded below by the thresholds ε.
pub struct EnvironmentCollision {
    robot: SharedRobot,
    collision: Arc<CollisionModel>,
    pairs: Vec<(usize, Obstacle)>,
    grad: Vec<f64>,
}

impl EnvironmentCollision {
    /// Rows: one per (shape index, obstacle).
    pub fn new(
        robot: SharedRobot,
        collision: Arc<CollisionModel>,
        pairs: Vec<(usize, Obstacle)>,
    ) -> Self {
        let nv = lock(&robot).model.nv();
        Self {
            robot,
            collision,
            pairs,
            grad: vec![0.0; nv],
        }
    }
}

/// Lowest point of a shape (posed by `r`, `t`) along −n, i.e. argmin n·p over the shape,
/// with its value n·p. Spheres and capsules exactly, boxes and hulls over their vertices.
pub fn support_below(
    shape: &ConvexShape,
    r: &Matrix3<f64>,
    t: &Vector3<f64>,
    n: &Vector3<f64>,
) -> (Vector3<f64>, f64) {
    let nl = r.transpose() * n;
    let (p_local, radius) = match shape {
        ConvexShape::Sphere { center, radius } => (*center, *radius),
        ConvexShape::Capsule { a, b, radius } => {
            (if nl.dot(a) <= nl.dot(b) { *a } else { *b }, *radius)
        }
        ConvexShape::Box { half_extents } => (
            Vector3::new(
                -half_extents.x * nl.x.signum(),
                -half_extents.y * nl.y.signum(),
                -half_extents.z * nl.z.signum(),
            ),
            0.0,
        ),
        ConvexShape::Hull(h) => {
            let mut best = Vector3::zeros();
            let mut bv = f64::INFINITY;
            for p in h.points() {
                let q = Vector3::new(p.x, p.y, p.z);
                let v = nl.dot(&q);
                if v < bv {
                    bv = v;
                    best = q;
                }
            }
            (best, 0.0)
        }
    };
    let pw = t + r * p_local - n * radius;
    (pw, n.dot(&pw))
}

impl Function for EnvironmentCollision {
    fn name(&self) -> &str {
        "environment collision"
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
        let mut st = lock(&self.robot);
        if st.update(&args).is_err() {
            drop(st);
            return fail(value, jac);
        }
        let RobotState { model, data, .. } = &mut *st;
        if jac.is_some() && model.compute_joint_jacobians(data).is_err() {
            return;
        }
        for (row, (i, obs)) in self.pairs.iter().enumerate() {
            let shape = &self.collision.shapes()[*i];
            match obs {
                Obstacle::Plane(pl) => {
                    let (r, t) = model.link_placement(data, shape.link);
                    let (pw, v) = support_below(&shape.shape, &r, &t, &pl.normal);
                    value[row] = v - pl.normal.dot(&pl.origin);
                    if let Some(j) = jac.as_mut() {
                        self.grad.fill(0.0);
                        model.add_point_jacobian_transpose(
                            data,
                            shape.link,
                            &pw,
                            &pl.normal,
                            1.0,
                            &mut self.grad,
                        );
                        j.view_mut((row, 0), (1, self.grad.len()))
                            .copy_from_slice(&self.grad);
                    }
                }
                Obstacle::Solid(w) => match self.collision.distance_to_world(model, data, *i, w) {
                    Ok(d) => {
                        value[row] = d.distance;
                        if let Some(j) = jac.as_mut() {
                            if self
                                .collision
                                .distance_gradient(model, data, &d, *i, None, &mut self.grad)
                                .is_ok()
                            {
                                j.view_mut((row, 0), (1, self.grad.len()))
                                    .copy_from_slice(&self.grad);
                            }
                        }
                    }
                    Err(_) => value[row] = f64::NAN,
                },
            }
        }
    }
}

/// The joint limit (2) of a ball joint: `cos θ = (tr B − 1)/2 ≥ cos θ_max`, θ the angle
/// of the joint's rotation B (its one argument, an SO(3) variable). Smooth everywhere,
/// unlike θ itself at B = I; its gradient along `B exp([β]×)` is
/// `½ (B₂₃ − B₃₂, B₃₁ − B₁₃, B₁₂ − B₂₁)`.
pub struct BallJointLimit {
    name: String,
}

impl BallJointLimit {
    /// A limit row named `name`.
    pub fn new(name: String) -> Self {
        Self { name }
    }
}

impl Function for BallJointLimit {
    fn name(&self) -> &str {
        &self.name
    }
    fn output_size(&self) -> usize {
        1
    }
    fn jacobian_space(&self) -> JacobianSpace {
        JacobianSpace::Tangent
    }
    fn evaluate(
        &mut self,
        args: Args<'_>,
        value: &mut [f64],
        jac: Option<DMatrixViewMut<'_, f64>>,
    ) {
        let b = Matrix3::from_column_slice(args.get(0));
        value[0] = 0.5 * (b.trace() - 1.0);
        if let Some(mut j) = jac {
            j[(0, 0)] = 0.5 * (b[(1, 2)] - b[(2, 1)]);
            j[(0, 1)] = 0.5 * (b[(2, 0)] - b[(0, 2)]);
            j[(0, 2)] = 0.5 * (b[(0, 1)] - b[(1, 0)]);
        }
    }
}

// ---------------------------------------------------------------------------------------
// Costs.
// ---------------------------------------------------------------------------------------

/// Distance to a reference posture: `w Σ (q_j − q*_j)²` over the joints and
/// `w Σ ½‖B_b − B*_b‖²_F` over the ball joints (θ² to second order in the angle θ
/// between B and B*), plus `w_b (‖t − t*‖² + ½‖R − R*‖²_F)` for a free-flyer base when
/// `base_weight > 0`.
pub struct PostureCost {
    weight: f64,
    base_weight: f64,
    reference: Vec<f64>,
    free_flyer: bool,
    balls: usize,
}

impl PostureCost {
    /// `reference` is a full configuration of the robot (layout in
    /// [`postura_robot::model`]), with `balls` ball joints.
    pub fn new(
        weight: f64,
        base_weight: f64,
        reference: Vec<f64>,
        free_flyer: bool,
        balls: usize,
    ) -> Self {
        Self {
            weight,
            base_weight,
            reference,
            free_flyer,
            balls,
        }
    }
}

/// `3 − tr(R*ᵀ R)` (= ½‖R − R*‖²_F) and its gradient along `R exp([ω]×)`:
/// `d tr(M exp[ω]×)/dω = (M₂₃ − M₃₂, M₃₁ − M₁₃, M₁₂ − M₂₁)` with M = R*ᵀR, negated.
fn rotation_distance(r: &[f64], reference: &[f64]) -> (f64, Vector3<f64>) {
    let m = Matrix3::from_column_slice(reference).transpose() * Matrix3::from_column_slice(r);
    let g = Vector3::new(
        m[(2, 1)] - m[(1, 2)],
        m[(0, 2)] - m[(2, 0)],
        m[(1, 0)] - m[(0, 1)],
    );
    (3.0 - m.trace(), g)
}

impl Function for PostureCost {
    fn name(&self) -> &str {
        "posture cost"
    }
    fn output_size(&self) -> usize {
        1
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
        let (qarg, qoff, col0) = if self.free_flyer {
            (2, 12, 6)
        } else {
            (0, 0, 0)
        };
        let q = args.get(qarg);
        let mut s = 0.0;
        if let Some(j) = jac.as_mut() {
            zero_jacobian(j);
        }
        for (k, v) in q.iter().enumerate() {
            let d = v - self.reference[qoff + k];
            s += self.weight * d * d;
            if let Some(j) = jac.as_mut() {
                j[(0, col0 + k)] = 2.0 * self.weight * d;
            }
        }
        for b in 0..self.balls {
            let off = qoff + q.len() + 9 * b;
            let (d, g) = rotation_distance(args.get(qarg + 1 + b), &self.reference[off..off + 9]);
            s += self.weight * d;
            if let Some(j) = jac.as_mut() {
                let c = col0 + q.len() + 3 * b;
                for k in 0..3 {
                    j[(0, c + k)] = self.weight * g[k];
                }
            }
        }
        if self.free_flyer && self.base_weight > 0.0 {
            let t = args.get(0);
            for k in 0..3 {
                let d = t[k] - self.reference[k];
                s += self.base_weight * d * d;
                if let Some(j) = jac.as_mut() {
                    j[(0, k)] = 2.0 * self.base_weight * d;
                }
            }
            let (d, g) = rotation_distance(args.get(1), &self.reference[3..12]);
            s += self.base_weight * d;
            if let Some(j) = jac.as_mut() {
                for k in 0..3 {
                    j[(0, 3 + k)] = self.base_weight * g[k];
                }
            }
        }
        value[0] = s;
    }
}

/// `w Σ ‖f‖²` over all its (force) arguments, in N²: `f = s φ` with φ the variables
/// and s the force unit (N), so the weight w is per N² whatever the robot's unit (the
/// scenario's and the benchmark's `1e-5` are 1e-5 N⁻²).
pub struct ForceCost {
    weight: f64,
}

impl ForceCost {
    /// Weight w (per N²) and force unit s.
    pub fn new(weight: f64, unit: f64) -> Self {
        Self {
            weight: weight * unit * unit,
        }
    }
}

impl Function for ForceCost {
    fn name(&self) -> &str {
        "force cost"
    }
    fn output_size(&self) -> usize {
        1
    }
    fn evaluate(
        &mut self,
        args: Args<'_>,
        value: &mut [f64],
        mut jac: Option<DMatrixViewMut<'_, f64>>,
    ) {
        let mut s = 0.0;
        let mut col = 0;
        for a in 0..args.len() {
            for v in args.get(a) {
                s += v * v;
                if let Some(j) = jac.as_mut() {
                    j[(0, col)] = 2.0 * self.weight * v;
                }
                col += 1;
            }
        }
        value[0] = self.weight * s;
    }
}

/// Desired force (paper eq. 34): `w (ξ·d − ξ_d)²` with ξ the total force of a contact
/// (the sum of its point forces) and d a unit direction.
pub struct DesiredForce {
    weight: f64,
    direction: Vector3<f64>,
    target: f64,
    points: usize,
    unit: f64,
}

impl DesiredForce {
    /// `points` point forces (3 numbers each; a force-and-couple variable counts 1 point
    /// and its couple is ignored), variables in force unit `unit` (N).
    pub fn new(
        weight: f64,
        direction: Vector3<f64>,
        target: f64,
        points: usize,
        unit: f64,
    ) -> Self {
        Self {
            weight,
            direction: direction.normalize(),
            target,
            points,
            unit,
        }
    }
}

impl Function for DesiredForce {
    fn name(&self) -> &str {
        "desired force"
    }
    fn output_size(&self) -> usize {
        1
    }
    fn evaluate(
        &mut self,
        args: Args<'_>,
        value: &mut [f64],
        mut jac: Option<DMatrixViewMut<'_, f64>>,
    ) {
        let f = args.get(0);
        let mut total = Vector3::zeros();
        for p in 0..self.points {
            total += self.unit * v3(&f[3 * p..3 * p + 3]);
        }
        let e = total.dot(&self.direction) - self.target;
        value[0] = self.weight * e * e;
        if let Some(j) = jac.as_mut() {
            zero_jacobian(j);
            for p in 0..self.points {
                for i in 0..3 {
                    j[(0, 3 * p + i)] = 2.0 * self.weight * e * self.direction[i] * self.unit;
                }
            }
        }
    }
}
