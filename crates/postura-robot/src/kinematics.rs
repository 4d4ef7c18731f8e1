//! Forward kinematics, link Jacobians, centre of mass (allocation-free, on [`Data`]).
//!
//! Jacobian conventions: columns are tangent coordinates (see [`crate::model`]); a
//! 6 × nv *link Jacobian* at a point has rows `[linear velocity of the point (world);
//! angular velocity (world)]`, so that for a tangent step z the point moves by
//! `J[0..3] z` and the link rotation becomes `exp([J[3..6] z]×) R_link` to first order.
use crate::error::{check_len, RobotError};
use crate::model::{JointKind, Model, NodeJoint};
use crate::spatial::axis_angle;
use nalgebra::{DMatrixViewMut, Matrix3, Vector3};

/// Reusable evaluation scratch for one [`Model`] (Pinocchio-style `Data`).
#[derive(Debug, Clone)]
pub struct Data {
    /// World rotation of every node frame.
    pub(crate) rot: Vec<Matrix3<f64>>,
    /// World origin of every node frame.
    pub(crate) pos: Vec<Vector3<f64>>,
    /// World-origin motion subspace of every tangent column: angular part.
    pub(crate) col_w: Vec<Vector3<f64>>,
    /// World-origin motion subspace of every tangent column: linear part (velocity of
    /// the point at the world origin).
    pub(crate) col_v: Vec<Vector3<f64>>,
    /// Node of every tangent column (base columns: node 0).
    pub(crate) col_node: Vec<usize>,
    /// Subtree first moment Σ m c (world) per node.
    pub(crate) h: Vec<Vector3<f64>>,
    // Statics accumulators per node: total force, moment about the world origin, Σ p Fᵀ.
    pub(crate) f: Vec<Vector3<f64>>,
    pub(crate) mo: Vec<Vector3<f64>>,
    pub(crate) pf: Vec<Matrix3<f64>>,
    pub(crate) tau: Vec<f64>,
    pub(crate) qcol: Vec<Vector3<f64>>,
    pub(crate) fk_done: bool,
    pub(crate) jac_done: bool,
}

impl Data {
    /// Allocates the scratch for `model`.
    pub fn new(model: &Model) -> Data {
        let n = model.node_count();
        let nv = model.nv();
        let mut col_node = vec![0; nv];
        for node in 1..n {
            for c in model.node_columns(node) {
                col_node[c] = node;
            }
        }
        Data {
            rot: vec![Matrix3::identity(); n],
            pos: vec![Vector3::zeros(); n],
            col_w: vec![Vector3::zeros(); nv],
            col_v: vec![Vector3::zeros(); nv],
            col_node,
            h: vec![Vector3::zeros(); n],
            f: vec![Vector3::zeros(); n],
            mo: vec![Vector3::zeros(); n],
            pf: vec![Matrix3::zeros(); n],
            tau: vec![0.0; nv],
            qcol: vec![Vector3::zeros(); nv],
            fk_done: false,
            jac_done: false,
        }
    }
    /// World rotation and origin of a node frame (after [`Model::forward_kinematics`]).
    pub fn node_placement(&self, node: usize) -> (Matrix3<f64>, Vector3<f64>) {
        (self.rot[node], self.pos[node])
    }
    /// The last joint torques computed by [`Model::static_torques`] (nv numbers).
    pub fn torques(&self) -> &[f64] {
        &self.tau
    }
}

impl Model {
    /// Forward kinematics: world placement of every node for configuration `x`
    /// (layout in [`crate::model`]); link placements are then available through
    /// [`Model::link_placement`]. Checks the size and finiteness of `x`.
    pub fn forward_kinematics(&self, data: &mut Data, x: &[f64]) -> Result<(), RobotError> {
        self.check_configuration(x)?;
        check_len(
            "data nodes (Data built for another model?)",
            self.node_count(),
            data.rot.len(),
        )?;
        if self.is_free_flyer() {
            data.pos[0] = Vector3::new(x[0], x[1], x[2]);
            data.rot[0] = Matrix3::from_column_slice(&x[3..12]);
        } else {
            data.pos[0] = Vector3::zeros();
            data.rot[0] = Matrix3::identity();
        }
        let q = &x[self.base_repr()..];
        for i in 1..self.node_count() {
            let p = self.parent[i];
            let rp = data.rot[p];
            let base_rot = rp * self.place_rot[i];
            let base_pos = data.pos[p] + rp * self.place_trans[i];
            match self.node_joint[i] {
                NodeJoint::Scalar(k) => {
                    let j = &self.joints[k];
                    match j.kind {
                        JointKind::Revolute | JointKind::Continuous => {
                            data.rot[i] = base_rot * axis_angle(&j.axis, q[k]);
                            data.pos[i] = base_pos;
                        }
                        JointKind::Prismatic => {
                            data.rot[i] = base_rot;
                            data.pos[i] = base_pos + base_rot * (j.axis * q[k]);
                        }
                    }
                }
                NodeJoint::Ball(k) => {
                    data.rot[i] = base_rot * self.ball_rotation(x, k);
                    data.pos[i] = base_pos;
                }
                NodeJoint::Root => unreachable!("node 0 is the only root node"),
            }
        }
        data.fk_done = true;
        data.jac_done = false;
        Ok(())
    }

    fn require_fk(data: &Data) -> Result<(), RobotError> {
        if data.fk_done {
            Ok(())
        } else {
            Err(RobotError::InvalidValue {
                field: "data".into(),
                value: "forward_kinematics has not been called".into(),
            })
        }
    }

    /// Computes the world-origin motion subspace of every tangent column (the joint
    /// Jacobians, Pinocchio's `computeJointJacobians`); requires forward kinematics.
    /// Called automatically by the Jacobian, CoM-Jacobian and statics functions.
    pub fn compute_joint_jacobians(&self, data: &mut Data) -> Result<(), RobotError> {
        Self::require_fk(data)?;
        if data.jac_done {
            return Ok(());
        }
        let b = self.base_nv();
        if b == 6 {
            let t = data.pos[0];
            for k in 0..3 {
                data.col_w[k] = Vector3::zeros();
                data.col_v[k] = Vector3::ith(k, 1.0);
                let w: Vector3<f64> = data.rot[0].column(k).into_owned();
                data.col_w[3 + k] = w;
                data.col_v[3 + k] = t.cross(&w);
            }
        }
        for i in 1..self.node_count() {
            match self.node_joint[i] {
                NodeJoint::Scalar(k) => {
                    let j = &self.joints[k];
                    let a = data.rot[i] * j.axis;
                    let c = b + k;
                    match j.kind {
                        JointKind::Prismatic => {
                            data.col_w[c] = Vector3::zeros();
                            data.col_v[c] = a;
                        }
                        _ => {
                            data.col_w[c] = a;
                            data.col_v[c] = data.pos[i].cross(&a);
                        }
                    }
                }
                NodeJoint::Ball(_) => {
                    // Rotations about the child frame's axes (retraction B exp([dβ]×)).
                    for (k, c) in self.node_columns(i).enumerate() {
                        let a: Vector3<f64> = data.rot[i].column(k).into_owned();
                        data.col_w[c] = a;
                        data.col_v[c] = data.pos[i].cross(&a);
                    }
                }
                NodeJoint::Root => unreachable!("node 0 is the only root node"),
            }
        }
        data.jac_done = true;
        Ok(())
    }

    /// World rotation and origin of link `link` (after forward kinematics).
    #[inline]
    pub fn link_placement(&self, data: &Data, link: usize) -> (Matrix3<f64>, Vector3<f64>) {
        let l = &self.links[link];
        let r = data.rot[l.node];
        (r * l.rotation, data.pos[l.node] + r * l.translation)
    }

    /// World coordinates of a point given in the frame of `link`.
    #[inline]
    pub fn link_point_world(
        &self,
        data: &Data,
        link: usize,
        point_local: &Vector3<f64>,
    ) -> Vector3<f64> {
        let (r, p) = self.link_placement(data, link);
        p + r * point_local
    }

    /// Calls `f(column)` for every tangent column that moves `node` (its support:
    /// ancestors' joints, then the base columns), nearest first.
    #[inline]
    pub fn for_each_support_column(&self, node: usize, mut f: impl FnMut(usize)) {
        let b = self.base_nv();
        let mut n = node;
        while n > 0 {
            for c in self.node_columns(n).rev() {
                f(c);
            }
            n = self.parent[n];
        }
        for c in (0..b).rev() {
            f(c);
        }
    }

    /// The 6 × nv Jacobian of link `link` at a point given in the link frame:
    /// rows `[linear velocity of the point (world); angular velocity (world)]`,
    /// columns tangent coordinates. `out` is fully overwritten.
    pub fn link_jacobian(
        &self,
        data: &mut Data,
        link: usize,
        point_local: &Vector3<f64>,
        mut out: DMatrixViewMut<'_, f64>,
    ) -> Result<(), RobotError> {
        self.check_link(link)?;
        check_len("link Jacobian rows", 6, out.nrows())?;
        check_len("link Jacobian columns", self.nv(), out.ncols())?;
        self.compute_joint_jacobians(data)?;
        let p = self.link_point_world(data, link, point_local);
        zero_columns(&mut out);
        self.for_each_support_column(self.links[link].node, |c| {
            let w = data.col_w[c];
            let v = data.col_v[c] + w.cross(&p);
            for r in 0..3 {
                out[(r, c)] = v[r];
                out[(r + 3, c)] = w[r];
            }
        });
        Ok(())
    }

    /// The 3 × nv Jacobian of a point fixed on `link` (given in the link frame), world
    /// coordinates; `out` is fully overwritten.
    pub fn point_jacobian(
        &self,
        data: &mut Data,
        link: usize,
        point_local: &Vector3<f64>,
        mut out: DMatrixViewMut<'_, f64>,
    ) -> Result<(), RobotError> {
        self.check_link(link)?;
        check_len("point Jacobian rows", 3, out.nrows())?;
        check_len("point Jacobian columns", self.nv(), out.ncols())?;
        self.compute_joint_jacobians(data)?;
        let p = self.link_point_world(data, link, point_local);
        zero_columns(&mut out);
        self.for_each_support_column(self.links[link].node, |c| {
            let v = data.col_v[c] + data.col_w[c].cross(&p);
            for r in 0..3 {
                out[(r, c)] = v[r];
            }
        });
        Ok(())
    }

    /// Adds `scale · nᵀ J_p` to `out` (nv numbers), J_p the point Jacobian of a point
    /// given in WORLD coordinates and moving with `link`: the directional derivative
    /// used by distance gradients. Requires [`Model::compute_joint_jacobians`].
    pub fn add_point_jacobian_transpose(
        &self,
        data: &Data,
        link: usize,
        point_world: &Vector3<f64>,
        n: &Vector3<f64>,
        scale: f64,
        out: &mut [f64],
    ) {
        debug_assert!(data.jac_done);
        self.for_each_support_column(self.links[link].node, |c| {
            let v = data.col_v[c] + data.col_w[c].cross(point_world);
            out[c] += scale * n.dot(&v);
        });
    }

    pub(crate) fn check_link(&self, link: usize) -> Result<(), RobotError> {
        if link < self.links.len() {
            Ok(())
        } else {
            Err(RobotError::UnknownLink(format!(
                "index {link} (model has {} links)",
                self.links.len()
            )))
        }
    }

    /// Centre of mass (world), after forward kinematics.
    pub fn center_of_mass(&self, data: &mut Data) -> Result<Vector3<f64>, RobotError> {
        Self::require_fk(data)?;
        self.accumulate_first_moments(data);
        Ok(data.h[0] / self.total_mass().max(f64::MIN_POSITIVE))
    }

    fn accumulate_first_moments(&self, data: &mut Data) {
        for i in 0..self.node_count() {
            data.h[i] = self.node_mass[i] * (data.pos[i] + data.rot[i] * self.node_com[i]);
        }
        for i in (1..self.node_count()).rev() {
            let hi = data.h[i];
            data.h[self.parent[i]] += hi;
        }
    }

    /// Centre of mass and its 3 × nv Jacobian (tangent columns) into `out`.
    pub fn center_of_mass_jacobian(
        &self,
        data: &mut Data,
        mut out: DMatrixViewMut<'_, f64>,
    ) -> Result<Vector3<f64>, RobotError> {
        check_len("CoM Jacobian rows", 3, out.nrows())?;
        check_len("CoM Jacobian columns", self.nv(), out.ncols())?;
        self.compute_joint_jacobians(data)?;
        self.accumulate_first_moments(data);
        let inv_m = 1.0 / self.total_mass().max(f64::MIN_POSITIVE);
        for c in 0..self.nv() {
            let n = data.col_node[c];
            let col =
                (self.subtree_mass[n] * data.col_v[c] + data.col_w[c].cross(&data.h[n])) * inv_m;
            for r in 0..3 {
                out[(r, c)] = col[r];
            }
        }
        Ok(data.h[0] * inv_m)
    }
}

/// Zeroes a matrix view one contiguous column at a time (nalgebra's `fill` walks the
/// entries one by one).
pub(crate) fn zero_columns(m: &mut DMatrixViewMut<'_, f64>) {
    for c in 0..m.ncols() {
        m.column_mut(c).as_mut_slice().fill(0.0);
    }
}
