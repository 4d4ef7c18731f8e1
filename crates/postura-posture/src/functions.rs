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

fn fail(value: &mut [f64], jac: Option<DMatrixViewMut<'_, f64>>) {
    value.fill(f64::NAN);
    if let Some(mut j) = jac {
        zero_jacobian(&mut j);
    }
}

/// Writes `rowᵀ · J` (J a 3 × nv block of `jac6` starting at row `r0`) into `out[row, 0..nv]`.
fn write_dot(
    out: &mut DMatrixViewMut<'_, f64>,
    row: usize,
    jac6: &DMatrix<f64>,
    r0: usize,
    dir: &Vector3<f64>,
    scale: f64,
) {
    for c in 0..jac6.ncols() {
        out[(row, c)] += scale
            * (dir[0] * jac6[(r0, c)] + dir[1] * jac6[(r0 + 1, c)] + dir[2] * jac6[(r0 + 2, c)]);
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
// Frame targets and contact geometry.
// ---------------------------------------------------------------------------------------

/// Position and/or orientation of a frame fixed on a link equal to a target (fixed
/// contacts, frame tasks). Position rows: `p − p*` on the selected world axes;
/// orientation rows: `½ Σ_i r*_i × r_i` (r_i the frame's axes in world), a smooth error
/// whose Jacobian is the angular-velocity Jacobian at the solution.
pub struct FrameTarget {
    name: String,
    robot: SharedRobot,
    link: usize,
    rot: Matrix3<f64>,
    pos: Vector3<f64>,
    target_pos: Option<(Vector3<f64>, [bool; 3])>,
    target_rot: Option<Matrix3<f64>>,
    jac6: DMatrix<f64>,
    rows: usize,
}

impl FrameTarget {
    /// A target on the frame `(rot, pos)` of `link`; at least one of the targets must be given.
    pub fn new(
        name: String,
        robot: SharedRobot,
        link: usize,
        rot: Matrix3<f64>,
        pos: Vector3<f64>,
        target_pos: Option<(Vector3<f64>, [bool; 3])>,
        target_rot: Option<Matrix3<f64>>,
    ) -> Self {
        let nv = lock(&robot).model.nv();
        let rows = target_pos.map_or(0, |(_, a)| a.iter().filter(|b| **b).count())
            + if target_rot.is_some() { 3 } else { 0 };
        Self {
            name,
            robot,
            link,
            rot,
            pos,
            target_pos,
            target_rot,
            jac6: DMatrix::zeros(6, nv),
            rows,
        }
    }
}

impl Function for FrameTarget {
    fn name(&self) -> &str {
        &self.name
    }
    fn output_size(&self) -> usize {
        self.rows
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
        let mut st = lock(&self.robot);
        if st.update(&args).is_err() {
            return fail(value, jac);
        }
        let (r, p) = st.frame(self.link, &self.rot, &self.pos);
        let want_j = jac.is_some();
        if want_j {
            let RobotState { model, data, .. } = &mut *st;
            if model
                .link_jacobian(data, self.link, &self.pos, self.jac6.as_view_mut())
                .is_err()
            {
                return fail(value, jac);
            }
        }
        let mut row = 0;
        let mut jac = jac;
        if let Some(j) = jac.as_mut() {
            zero_jacobian(j);
        }
        if let Some((t, axes)) = self.target_pos {
            for k in 0..3 {
                if !axes[k] {
                    continue;
                }
                value[row] = p[k] - t[k];
                if let Some(j) = jac.as_mut() {
                    write_dot(j, row, &self.jac6, 0, &Vector3::ith(k, 1.0), 1.0);
                }
                row += 1;
            }
        }
        if let Some(t) = self.target_rot {
            let mut e = Vector3::zeros();
            let mut m = Matrix3::zeros();
            for i in 0..3 {
                let ri = r.column(i).into_owned();
                let ti = t.column(i).into_owned();
                e += 0.5 * ti.cross(&ri);
                m += 0.5 * (Matrix3::identity() * ti.dot(&ri) - ri * ti.transpose());
            }
            for k in 0..3 {
                value[row + k] = e[k];
                if let Some(j) = jac.as_mut() {
                    let dir = m.row(k).transpose();
                    write_dot(j, row + k, &self.jac6, 3, &dir, 1.0);
                }
            }
        }
    }
}

/// Planar contact (paper eq. 25) of a link frame on a plane: `(O₁ − O₂)·n = 0`,
/// `x₁·n = 0`, `y₁·n = 0`, `z₁·n ≥ 0` (the frame's z along the surface normal), and,
/// when the surface is a bounded rectangle, every corner of the contact polygon inside
/// it (`u·(c − O₂) ∈ [−a, a]`, `v·(c − O₂) ∈ [−b, b]`).
pub struct PlanarContact {
    name: String,
    robot: SharedRobot,
    link: usize,
    rot: Matrix3<f64>,
    pos: Vector3<f64>,
    plane: Plane,
    corners: Vec<Vector3<f64>>,
    jac6: DMatrix<f64>,
    jac3: DMatrix<f64>,
}

impl PlanarContact {
    /// Rows: 4, plus 2 per corner for a bounded surface.
    pub fn new(
        name: String,
        robot: SharedRobot,
        link: usize,
        rot: Matrix3<f64>,
        pos: Vector3<f64>,
        plane: Plane,
        corners: Vec<Vector3<f64>>,
    ) -> Self {
        let nv = lock(&robot).model.nv();
        Self {
            name,
            robot,
            link,
            rot,
            pos,
            plane,
            corners,
            jac6: DMatrix::zeros(6, nv),
            jac3: DMatrix::zeros(3, nv),
        }
    }
    /// Lower and upper bounds of the rows.
    pub fn bounds(&self) -> (Vec<f64>, Vec<f64>) {
        let mut lo = vec![0.0, 0.0, 0.0, 0.0];
        let mut hi = vec![0.0, 0.0, 0.0, f64::INFINITY];
        if let Some([a, b]) = self.plane.half_extents {
            for _ in &self.corners {
                lo.extend([-a, -b]);
                hi.extend([a, b]);
            }
        }
        (lo, hi)
    }
}

impl Function for PlanarContact {
    fn name(&self) -> &str {
        &self.name
    }
    fn output_size(&self) -> usize {
        4 + if self.plane.half_extents.is_some() {
            2 * self.corners.len()
        } else {
            0
        }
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
            return fail(value, jac);
        }
        let (r, p) = st.frame(self.link, &self.rot, &self.pos);
        let n = self.plane.normal;
        value[0] = (p - self.plane.origin).dot(&n);
        let (x, y, z) = (
            r.column(0).into_owned(),
            r.column(1).into_owned(),
            r.column(2).into_owned(),
        );
        value[1] = x.dot(&n);
        value[2] = y.dot(&n);
        value[3] = z.dot(&n);
        if let Some(j) = jac.as_mut() {
            zero_jacobian(j);
            let RobotState { model, data, .. } = &mut *st;
            if model
                .link_jacobian(data, self.link, &self.pos, self.jac6.as_view_mut())
                .is_err()
            {
                drop(st);
                return fail(value, jac);
            }
            write_dot(j, 0, &self.jac6, 0, &n, 1.0);
            // d(a·n) = n·(ω × a) = (a × n)·ω.
            write_dot(j, 1, &self.jac6, 3, &x.cross(&n), 1.0);
            write_dot(j, 2, &self.jac6, 3, &y.cross(&n), 1.0);
            write_dot(j, 3, &self.jac6, 3, &z.cross(&n), 1.0);
        }
        if self.plane.half_extents.is_some() {
            for (k, c) in self.corners.iter().enumerate() {
                let local = self.pos + self.rot * c;
                let cw = p + r * c;
                let d = cw - self.plane.origin;
                value[4 + 2 * k] = self.plane.u.dot(&d);
                value[5 + 2 * k] = self.plane.v.dot(&d);
                if let Some(j) = jac.as_mut() {
                    let RobotState { model, data, .. } = &mut *st;
                    if model
                        .point_jacobian(data, self.link, &local, self.jac3.as_view_mut())
                        .is_err()
                    {
                        continue;
                    }
                    write_dot(j, 4 + 2 * k, &self.jac3, 0, &self.plane.u, 1.0);
                    write_dot(j, 5 + 2 * k, &self.jac3, 0, &self.plane.v, 1.0);
                }
            }
        }
    }
}

/// A point fixed on a link lying on a plane: `(p − O)·n = 0`, and inside the surface
/// rectangle when it is bounded (`u·(p − O) ∈ [−a, a]`, `v·(p − O) ∈ [−b, b]`).
pub struct PointOnPlane {
    name: String,
    robot: SharedRobot,
    link: usize,
    pos: Vector3<f64>,
    plane: Plane,
    jac3: DMatrix<f64>,
}

impl PointOnPlane {
    /// Rows: 1, or 3 for a bounded surface.
    pub fn new(
        name: String,
        robot: SharedRobot,
        link: usize,
        pos: Vector3<f64>,
        plane: Plane,
    ) -> Self {
        let nv = lock(&robot).model.nv();
        Self {
            name,
            robot,
            link,
            pos,
            plane,
            jac3: DMatrix::zeros(3, nv),
        }
    }
    /// Lower and upper bounds of the rows.
    pub fn bounds(&self) -> (Vec<f64>, Vec<f64>) {
        match self.plane.half_extents {
            Some([a, b]) => (vec![0.0, -a, -b], vec![0.0, a, b]),
            None => (vec![0.0], vec![0.0]),
        }
    }
}

impl Function for PointOnPlane {
    fn name(&self) -> &str {
        &self.name
    }
    fn output_size(&self) -> usize {
        if self.plane.half_extents.is_some() {
            3
        } else {
            1
        }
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
            return fail(value, jac);
        }
        let p = st.model.link_point_world(&st.data, self.link, &self.pos);
        let d = p - self.plane.origin;
        let dirs = [self.plane.normal, self.plane.u, self.plane.v];
        let rows = self.output_size();
        for k in 0..rows {
            value[k] = dirs[k].dot(&d);
        }
        if let Some(j) = jac.as_mut() {
            zero_jacobian(j);
            let RobotState { model, data, .. } = &mut *st;
            if model
                .point_jacobian(data, self.link, &self.pos, self.jac3.as_view_mut())
                .is_err()
            {
                drop(st);
                return fail(value, jac);
            }
            for k in 0..rows {
                write_dot(j, k, &self.jac3, 0, &dirs[k], 1.0);
            }
        }
    }
}

/// Centre-of-mass position on the selected world axes (a target or a box via bounds).
pub struct ComPosition {
    name: String,
    robot: SharedRobot,
    axes: Vec<usize>,
    jac3: DMatrix<f64>,
}

impl ComPosition {
    /// One row per selected axis (0 = x, 1 = y, 2 = z).
    pub fn new(name: String, robot: SharedRobot, axes: Vec<usize>) -> Self {
        let nv = lock(&robot).model.nv();
        Self {
            name,
            robot,
            axes,
            jac3: DMatrix::zeros(3, nv),
        }
    }
}

impl Function for ComPosition {
    fn name(&self) -> &str {
        &self.name
    }
    fn output_size(&self) -> usize {
        self.axes.len()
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
            return fail(value, jac);
        }
        let RobotState { model, data, .. } = &mut *st;
        let c = match model.center_of_mass_jacobian(data, self.jac3.as_view_mut()) {
            Ok(c) => c,
            Err(_) => {
                drop(st);
                return fail(value, jac);
            }
        };
        for (row, &k) in self.axes.iter().enumerate() {
            value[row] = c[k];
        }
        if let Some(j) = jac.as_mut() {
            for (row, &k) in self.axes.iter().enumerate() {
                for col in 0..self.jac3.ncols() {
                    j[(row, col)] = self.jac3[(k, col)];
                }
            }
        }
    }
}

/// Gaze (the camera example of Sec. IV-A): the target point T lies on the optical axis
/// `v` of a camera frame at P: `(T − P)·a = 0`, `(T − P)·b = 0` with a, b the frame's
/// other two axes, and `(T − P)·v ≥ 0` (in front of the camera).
pub struct Gaze {
    name: String,
    robot: SharedRobot,
    link: usize,
    rot: Matrix3<f64>,
    pos: Vector3<f64>,
    target: Vector3<f64>,
    jac6: DMatrix<f64>,
}

impl Gaze {
    /// `rot`'s third column is the optical axis (link frame).
    pub fn new(
        name: String,
        robot: SharedRobot,
        link: usize,
        rot: Matrix3<f64>,
        pos: Vector3<f64>,
        target: Vector3<f64>,
    ) -> Self {
        let nv = lock(&robot).model.nv();
        Self {
            name,
            robot,
            link,
            rot,
            pos,
            target,
            jac6: DMatrix::zeros(6, nv),
        }
    }
}

impl Function for Gaze {
    fn name(&self) -> &str {
        &self.name
    }
    fn output_size(&self) -> usize {
        3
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
            return fail(value, jac);
        }
        let (r, p) = st.frame(self.link, &self.rot, &self.pos);
        let d = self.target - p;
        for k in 0..3 {
            value[k] = r.column(k).dot(&d);
        }
        if let Some(j) = jac.as_mut() {
            zero_jacobian(j);
            let RobotState { model, data, .. } = &mut *st;
            if model
                .link_jacobian(data, self.link, &self.pos, self.jac6.as_view_mut())
                .is_err()
            {
                drop(st);
                return fail(value, jac);
            }
            for k in 0..3 {
                let a = r.column(k).into_owned();
                // d[(T − P)·a] = −aᵀ J_p z + (a × (T − P))·ω.
                write_dot(j, k, &self.jac6, 0, &a, -1.0);
                write_dot(j, k, &self.jac6, 3, &a.cross(&d), 1.0);
            }
        }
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
    /// force variables have typical magnitudes of order 1 like the joints.
    pub scale: f64,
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

    /// Fills the wrenches from the force arguments.
    fn load(&mut self, args: &Args<'_>) {
        let mut w = 0;
        for (i, l) in self.layouts.iter().enumerate() {
            let f = args.get(self.nra + i);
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
            let scale = scale * l.scale;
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
        let b = nv - lock(&self.core.robot).model.nq();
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
    /// `sides = None` for the exact cone, `Some(k)` (k ≥ 3) for a k-face pyramid.
    pub fn new(
        name: String,
        points: usize,
        normal: Vector3<f64>,
        mu: f64,
        sides: Option<usize>,
    ) -> Self {
        let n = normal.normalize();
        let t1 = Plane::new(Vector3::zeros(), n, None, None)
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
                            for (c, g) in self.grad.iter().enumerate() {
                                j[(row, c)] = *g;
                            }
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
                        for (c, g) in self.grad.iter().enumerate() {
                            j[(row, c)] = *g;
                        }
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
                                for (c, g) in self.grad.iter().enumerate() {
                                    j[(row, c)] = *g;
                                }
                            }
                        }
                    }
                    Err(_) => value[row] = f64::NAN,
                },
            }
        }
    }
}

// ---------------------------------------------------------------------------------------
// Costs.
// ---------------------------------------------------------------------------------------

/// Distance to a reference posture: `w Σ (q_j − q*_j)²` over the joints, plus
/// `w_b (‖t − t*‖² + ‖log(R*ᵀR)‖²)`-like base terms (`½‖R − R*‖²_F`, smooth) for a
/// free-flyer when `base_weight > 0`.
pub struct PostureCost {
    weight: f64,
    base_weight: f64,
    reference: Vec<f64>,
    free_flyer: bool,
}

impl PostureCost {
    /// `reference` is a full configuration of the robot.
    pub fn new(weight: f64, base_weight: f64, reference: Vec<f64>, free_flyer: bool) -> Self {
        Self {
            weight,
            base_weight,
            reference,
            free_flyer,
        }
    }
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
        let (q, qoff, col0) = if self.free_flyer {
            (args.get(2), 12, 6)
        } else {
            (args.get(0), 0, 0)
        };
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
        if self.free_flyer && self.base_weight > 0.0 {
            let t = args.get(0);
            for k in 0..3 {
                let d = t[k] - self.reference[k];
                s += self.base_weight * d * d;
                if let Some(j) = jac.as_mut() {
                    j[(0, k)] = 2.0 * self.base_weight * d;
                }
            }
            // ½‖R − R*‖² = 3 − tr(R*ᵀ R); d/dω (body) of −tr(R*ᵀ R exp[ω]) = −vee-part.
            let r = Matrix3::from_column_slice(args.get(1));
            let rs = Matrix3::from_column_slice(&self.reference[3..12]);
            let m = rs.transpose() * r;
            s += self.base_weight * (3.0 - m.trace());
            if let Some(j) = jac.as_mut() {
                // d tr(M exp[ω]) = tr(M [ω]×) = −ω·vee(M − Mᵀ)... written out:
                let g = Vector3::new(
                    m[(2, 1)] - m[(1, 2)],
                    m[(0, 2)] - m[(2, 0)],
                    m[(1, 0)] - m[(0, 1)],
                );
                for k in 0..3 {
                    j[(0, 3 + k)] = self.base_weight * g[k];
                }
            }
        }
        value[0] = s;
    }
}

/// `w Σ ‖f‖²` over all its (force) arguments, `f = s φ` with φ the variables and s the
/// force unit.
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
