//! Inverse statics (paper Alg. 1) and the exact torque Jacobian (paper Alg. 2).
//!
//! The generalized static forces are `τ(x, w) = g(x) − J(x)ᵀ w_ext` (nv numbers, tangent
//! coordinates): gravity plus external wrenches, each a force `force` (world) applied at a
//! point fixed on a link plus a couple `couple` (world), exerted ON the robot.
//! For a free-flyer the first six entries are the residual base wrench
//! `[−F_total (world); −Rᵀ M_total(about the base origin)]`: static equilibrium
//! (paper eq. 6) is `τ[0..6] = 0`, and `τ[6..]` are the joint torques to bound by the
//! effort limits.
//!
//! With `S_c = (v_c, ω_c)` the world-origin motion subspace of tangent column `c`, node
//! `n(c)`, and per node the subtree totals `F_n`, `M_n` (moment about the world origin)
//! and `P_n = Σ p_i F_iᵀ` over the forces of the subtree, `τ_c = −(v_c·F_n + ω_c·M_n)`
//! (Alg. 1, world-frame form). Differentiating (the world-frame counterpart of
//! Alg. 2 / eq. 30): for a column k moving the whole subtree of n(c) (k an ancestor of c,
//! or c itself), `∂τ_c/∂k = −ω_k · (v_c × F_n + ω_c × M_n + P_nᵀ ω_c − ω_c tr P_n)`;
//! for a column k inside the subtree (node m), `∂τ_c/∂k = −ω_c · (v_k × F_m + P_m ω_k − ω_k tr P_m)`;
//! otherwise 0. With respect to a wrench's force, couple and link-frame point:
//! `−(v_c + ω_c × p)`, `−ω_c` and `−(R_linkᵀ (F × ω_c))ᵀ` on its support columns.
use crate::error::{check_finite, check_len, RobotError};
use crate::kinematics::Data;
use crate::model::Model;
use nalgebra::{DMatrixViewMut, Matrix3, Vector3};

/// An external wrench exerted ON the robot: `force` (world coordinates) applied at
/// `point` (fixed on `link`, link coordinates), plus a pure couple `couple` (world).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExternalWrench {
    /// Link index ([`Model::link_index`]).
    pub link: usize,
    /// Application point in the link frame.
    pub point: Vector3<f64>,
    /// Force, world coordinates.
    pub force: Vector3<f64>,
    /// Couple, world coordinates.
    pub couple: Vector3<f64>,
}

/// Number of derivative columns per wrench in [`Model::static_torques_jacobian`]:
/// force (3), couple (3), link-frame application point (3).
pub const WRENCH_DERIVATIVE_COLUMNS: usize = 9;

impl ExternalWrench {
    /// A wrench whose application point is given in world coordinates at the current
    /// forward-kinematics state (converted to the link frame, then fixed on the link).
    pub fn from_world_point(
        model: &Model,
        data: &Data,
        link: usize,
        point_world: Vector3<f64>,
        force: Vector3<f64>,
        couple: Vector3<f64>,
    ) -> Result<ExternalWrench, RobotError> {
        model.check_link(link)?;
        for (what, v) in [
            ("wrench point", &point_world),
            ("wrench force", &force),
            ("wrench couple", &couple),
        ] {
            check_finite(what, v.as_slice())?;
        }
        let (r, p) = model.link_placement(data, link);
        Ok(ExternalWrench {
            link,
            point: r.transpose() * (point_world - p),
            force,
            couple,
        })
    }
}

impl Model {
    fn check_wrenches(&self, wrenches: &[ExternalWrench]) -> Result<(), RobotError> {
        for w in wrenches {
            self.check_link(w.link)?;
            check_finite("wrench point", w.point.as_slice())?;
            check_finite("wrench force", w.force.as_slice())?;
            check_finite("wrench couple", w.couple.as_slice())?;
        }
        Ok(())
    }

    /// Accumulates subtree totals F, M (about the world origin) and optionally P.
    fn accumulate_wrenches(&self, data: &mut Data, wrenches: &[ExternalWrench], with_p: bool) {
        let g = self.gravity;
        for i in 0..self.node_count() {
            let m = self.node_mass[i];
            let c = data.pos[i] + data.rot[i] * self.node_com[i];
            let f = m * g;
            data.f[i] = f;
            data.mo[i] = c.cross(&f);
            if with_p {
                data.pf[i] = c * f.transpose();
            }
        }
        for w in wrenches {
            let n = self.links[w.link].node;
            let p = self.link_point_world(data, w.link, &w.point);
            data.f[n] += w.force;
            data.mo[n] += p.cross(&w.force) + w.couple;
            if with_p {
                data.pf[n] += p * w.force.transpose();
            }
        }
        for i in (1..self.node_count()).rev() {
            let p = self.parent[i];
            let (f, mo) = (data.f[i], data.mo[i]);
            data.f[p] += f;
            data.mo[p] += mo;
            if with_p {
                let pf = data.pf[i];
                data.pf[p] += pf;
            }
        }
        for c in 0..self.nv() {
            let n = data.col_node[c];
            data.tau[c] = -(data.col_v[c].dot(&data.f[n]) + data.col_w[c].dot(&data.mo[n]));
        }
    }

    /// Inverse statics (Alg. 1): the nv generalized static forces balancing gravity and
    /// the external wrenches (module docs); requires forward kinematics. Returns the
    /// torques (also kept in [`Data::torques`]).
    pub fn static_torques<'d>(
        &self,
        data: &'d mut Data,
        wrenches: &[ExternalWrench],
    ) -> Result<&'d [f64], RobotError> {
        self.check_wrenches(wrenches)?;
        self.compute_joint_jacobians(data)?;
        self.accumulate_wrenches(data, wrenches, false);
        Ok(&data.tau)
    }

    /// The static torques and their exact Jacobian (Alg. 2): `dtau_dq` (nv × nv, tangent
    /// columns) and `dtau_dw` (nv × 9·len(wrenches)): for wrench e, columns
    /// `9e..9e+3` w.r.t. its force (world), `9e+3..9e+6` w.r.t. its couple (world) and
    /// `9e+6..9e+9` w.r.t. its application point (link frame). Both outputs are fully
    /// overwritten. Returns the torques.
    pub fn static_torques_jacobian<'d>(
        &self,
        data: &'d mut Data,
        wrenches: &[ExternalWrench],
        mut dtau_dq: DMatrixViewMut<'_, f64>,
        mut dtau_dw: DMatrixViewMut<'_, f64>,
    ) -> Result<&'d [f64], RobotError> {
        let nv = self.nv();
        check_len("dtau_dq rows", nv, dtau_dq.nrows())?;
        check_len("dtau_dq columns", nv, dtau_dq.ncols())?;
        check_len("dtau_dw rows", nv, dtau_dw.nrows())?;
        check_len(
            "dtau_dw columns",
            WRENCH_DERIVATIVE_COLUMNS * wrenches.len(),
            dtau_dw.ncols(),
        )?;
        self.check_wrenches(wrenches)?;
        self.compute_joint_jacobians(data)?;
        self.accumulate_wrenches(data, wrenches, true);
        crate::kinematics::zero_columns(&mut dtau_dq);
        let b = self.base_nv();
        let nn = self.node_count();
        // Q_m = v_k × F_m + P_m ω_k − ω_k tr P_m for every joint column k of node m.
        for m in 1..nn {
            for k in self.node_columns(m) {
                let (vk, wk) = (data.col_v[k], data.col_w[k]);
                let pm = &data.pf[m];
                data.qcol[k] = vk.cross(&data.f[m]) + pm * wk - wk * pm.trace();
            }
        }
        for c in 0..nv {
            if b == 6 && c < 3 {
                continue; // −F_total does not depend on the configuration.
            }
            let n = data.col_node[c];
            let (vc, wc) = (data.col_v[c], data.col_w[c]);
            let (f, mo, pf) = (data.f[n], data.mo[n], &data.pf[n]);
            let tr = pf.trace();
            let g = vc.cross(&f) + wc.cross(&mo) + pf.transpose() * wc - wc * tr;
            // Columns moving the whole subtree of n: ancestors' and n's own (all three of
            // a ball joint, which turn each other's axes like the base rotation's do),
            // then the base rotation.
            let mut a = n;
            while a > 0 {
                for k in self.node_columns(a) {
                    dtau_dq[(c, k)] = -data.col_w[k].dot(&g);
                }
                a = self.parent[a];
            }
            for k in (b.saturating_sub(3))..b {
                dtau_dq[(c, k)] = -data.col_w[k].dot(&g);
            }
            // Columns inside the subtree of n.
            for m in (n + 1)..self.subtree_end[n].min(nn) {
                for k in self.node_columns(m) {
                    dtau_dq[(c, k)] = -wc.dot(&data.qcol[k]);
                }
            }
        }
        crate::kinematics::zero_columns(&mut dtau_dw);
        for (e, w) in wrenches.iter().enumerate() {
            let (r, _) = self.link_placement(data, w.link);
            let p = self.link_point_world(data, w.link, &w.point);
            let col0 = WRENCH_DERIVATIVE_COLUMNS * e;
            self.for_each_support_column(self.links[w.link].node, |c| {
                let (vc, wc) = (data.col_v[c], data.col_w[c]);
                let df = -(vc + wc.cross(&p));
                let dp = -(r.transpose() * w.force.cross(&wc));
                for i in 0..3 {
                    dtau_dw[(c, col0 + i)] = df[i];
                    dtau_dw[(c, col0 + 3 + i)] = -wc[i];
                    dtau_dw[(c, col0 + 6 + i)] = dp[i];
                }
            });
        }
        Ok(&data.tau)
    }

    /// The wrench of gravity and the external wrenches on the whole robot after
    /// [`Model::static_torques`]: total force and moment about the world origin (world).
    pub fn total_applied_wrench(&self, data: &Data) -> (Vector3<f64>, Vector3<f64>) {
        (data.f[0], data.mo[0])
    }
}

#[allow(dead_code)]
fn _assert_send_sync() {
    fn is<T: Send + Sync>() {}
    is::<Model>();
    is::<Data>();
    let _ = Matrix3::<f64>::zeros();
}
