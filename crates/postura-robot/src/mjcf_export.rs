//! [`Model`] → MJCF text: one body per node (its joint's child link), the other links of
//! the node as sites (massless, no geometry) or welded child bodies, inertials as given,
//! collision elements as colliding geoms and visual elements as non-colliding ones,
//! torque limits as motors with a control range, reference postures as keyframes and
//! disabled collision pairs as contact exclusions. Read back with
//! [`Model::from_mjcf_file`], it gives the same model.
use crate::error::RobotError;
use crate::model::{CollisionElement, GeometrySpec, JointKind, Model, NodeJoint};
use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use std::fmt::Write;

fn v3(v: &Vector3<f64>) -> String {
    format!("{} {} {}", v.x, v.y, v.z)
}

fn quat(r: &Matrix3<f64>) -> String {
    let q = UnitQuaternion::from_matrix(r);
    format!("{} {} {} {}", q.w, q.i, q.j, q.k)
}

/// ` pos=".." quat=".."` of a placement (omitted parts at identity).
fn placement(r: &Matrix3<f64>, t: &Vector3<f64>) -> String {
    let mut s = String::new();
    if t.norm() > 0.0 {
        let _ = write!(s, " pos=\"{}\"", v3(t));
    }
    if (r - Matrix3::identity()).norm() > 0.0 {
        let _ = write!(s, " quat=\"{}\"", quat(r));
    }
    s
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

struct Writer<'m> {
    m: &'m Model,
    out: String,
    meshes: Vec<(String, String, Vector3<f64>)>,
    /// The body (principal link) of every node.
    principal: Vec<usize>,
}

impl Writer<'_> {
    fn geom(
        &mut self,
        ind: &str,
        e: &CollisionElement,
        collide: bool,
        link: &str,
    ) -> Result<(), RobotError> {
        let (kind, size) = match &e.geometry {
            GeometrySpec::Box { half_extents } => ("box", v3(half_extents)),
            GeometrySpec::Sphere { radius } => ("sphere", radius.to_string()),
            GeometrySpec::Capsule { radius, length } => {
                ("capsule", format!("{radius} {}", 0.5 * length))
            }
            GeometrySpec::Cylinder { radius, length } => {
                ("cylinder", format!("{radius} {}", 0.5 * length))
            }
            GeometrySpec::Mesh { uri, scale } => {
                let path = self.m.resolve_mesh(link, uri)?;
                let name = format!("mesh{}", self.meshes.len());
                self.meshes
                    .push((name.clone(), path.to_string_lossy().into_owned(), *scale));
                let filt = if collide {
                    ""
                } else {
                    " contype=\"0\" conaffinity=\"0\" group=\"1\""
                };
                let _ = writeln!(
                    self.out,
                    "{ind}<geom type=\"mesh\" mesh=\"{name}\"{}{filt}/>",
                    placement(&e.rotation, &e.translation)
                );
                return Ok(());
            }
        };
        let filt = if collide {
            ""
        } else {
            " contype=\"0\" conaffinity=\"0\" group=\"1\""
        };
        let _ = writeln!(
            self.out,
            "{ind}<geom type=\"{kind}\" size=\"{size}\"{}{filt}/>",
            placement(&e.rotation, &e.translation)
        );
        Ok(())
    }

    /// Inertial and geoms of link `li` (in its own frame).
    fn contents(&mut self, ind: &str, li: usize) -> Result<(), RobotError> {
        let l = &self.m.links()[li];
        let i = &l.inertial;
        if i.mass > 0.0 {
            let t = &i.inertia;
            let _ = writeln!(
                self.out,
                "{ind}<inertial pos=\"{}\" mass=\"{}\" fullinertia=\"{} {} {} {} {} {}\"/>",
                v3(&i.com),
                i.mass,
                t[(0, 0)],
                t[(1, 1)],
                t[(2, 2)],
                t[(0, 1)],
                t[(0, 2)],
                t[(1, 2)]
            );
        }
        let name = l.name.clone();
        for e in l.collisions.clone() {
            self.geom(ind, &e, true, &name)?;
        }
        for e in l.visuals.clone() {
            self.geom(ind, &e, false, &name)?;
        }
        Ok(())
    }

    /// The body of node `n` (at `r`, `t` in its parent body) and its subtree.
    fn body(
        &mut self,
        n: usize,
        r: Matrix3<f64>,
        t: Vector3<f64>,
        depth: usize,
    ) -> Result<(), RobotError> {
        let m = self.m;
        let ind = "  ".repeat(depth + 2);
        let pl = &m.links()[self.principal[n]];
        let _ = writeln!(
            self.out,
            "{ind}<body name=\"{}\"{}>",
            xml_escape(&pl.name),
            placement(&r, &t)
        );
        let inner = format!("{ind}  ");
        // Node frame in the body (principal link) frame.
        let (lr, lt) = (pl.rotation, pl.translation);
        let (nr, nt) = (lr.transpose(), -(lr.transpose() * lt));
        if n == 0 {
            if m.is_free_flyer() {
                let _ = writeln!(self.out, "{inner}<freejoint name=\"root\"/>");
            }
        } else if let NodeJoint::Ball(k) = m.node_joint(n) {
            let j = &m.ball_joints()[k];
            let lim = if j.max_angle.is_finite() {
                format!(" limited=\"true\" range=\"0 {}\"", j.max_angle)
            } else {
                " limited=\"false\"".into()
            };
            let _ = writeln!(
                self.out,
                "{inner}<joint name=\"{}\" type=\"ball\" pos=\"{}\"{lim}/>",
                xml_escape(&j.name),
                v3(&nt),
            );
        } else {
            let NodeJoint::Scalar(k) = m.node_joint(n) else {
                unreachable!("node {n} is moved by a one-number joint");
            };
            let j = &m.joints()[k];
            let kind = if j.kind == JointKind::Prismatic {
                "slide"
            } else {
                "hinge"
            };
            let lim = if j.lower.is_finite() && j.upper.is_finite() {
                format!(" limited=\"true\" range=\"{} {}\"", j.lower, j.upper)
            } else {
                " limited=\"false\"".into()
            };
            let _ = writeln!(
                self.out,
                "{inner}<joint name=\"{}\" type=\"{kind}\" pos=\"{}\" axis=\"{}\"{lim}/>",
                xml_escape(&j.name),
                v3(&nt),
                v3(&(nr * j.axis))
            );
        }
        self.contents(&inner, self.principal[n])?;
        for (li, l) in m.links().iter().enumerate() {
            if l.node != n || li == self.principal[n] {
                continue;
            }
            let (sr, st) = (nr * l.rotation, nr * l.translation + nt);
            if l.inertial.mass == 0.0 && l.collisions.is_empty() && l.visuals.is_empty() {
                let _ = writeln!(
                    self.out,
                    "{inner}<site name=\"{}\"{}/>",
                    xml_escape(&l.name),
                    placement(&sr, &st)
                );
            } else {
                let _ = writeln!(
                    self.out,
                    "{inner}<body name=\"{}\"{}>",
                    xml_escape(&l.name),
                    placement(&sr, &st)
                );
                self.contents(&format!("{inner}  "), li)?;
                let _ = writeln!(self.out, "{inner}</body>");
            }
        }
        for c in (n + 1)..m.node_count() {
            if m.node_parent(c) == Some(n) {
                let (pr, pt) = (m.place_rot[c], m.place_trans[c]);
                let cl = &m.links()[self.principal[c]];
                // Child body frame in this body: node frame of n → c → its link.
                let (cr, ct) = (nr * pr * cl.rotation, nr * (pr * cl.translation + pt) + nt);
                self.body(c, cr, ct, depth + 1)?;
            }
        }
        let _ = writeln!(self.out, "{ind}</body>");
        Ok(())
    }
}

impl Model {
    /// This model as MJCF text (angles in radians, inertias as given: no inference
    /// from geoms). Mesh files are referenced by their resolved absolute paths.
    pub fn to_mjcf(&self) -> Result<String, RobotError> {
        let mut principal = vec![usize::MAX; self.node_count()];
        for (n, p) in principal.iter_mut().enumerate() {
            *p = if n == 0 {
                self.links()
                    .iter()
                    .position(|l| l.node == 0 && l.parent_joint.is_none())
                    .or_else(|| self.links().iter().position(|l| l.node == 0))
                    .unwrap_or(0)
            } else {
                match self.node_joint(n) {
                    NodeJoint::Scalar(j) => self.joints()[j].child_link,
                    NodeJoint::Ball(j) => self.ball_joints()[j].child_link,
                    NodeJoint::Root => unreachable!("node 0 is the only root node"),
                }
            };
        }
        let mut w = Writer {
            m: self,
            out: String::new(),
            meshes: Vec::new(),
            principal,
        };
        // The root body sits where its link sits in node 0's frame (the world for a
        // fixed base; the identity for a free-flyer's base link).
        let root = &self.links()[w.principal[0]];
        w.body(0, root.rotation, root.translation, 0)?;
        let bodies = std::mem::take(&mut w.out);
        let g = self.gravity();
        let mut out = format!(
            "<mujoco model=\"{}\">\n  <compiler angle=\"radian\" inertiafromgeom=\"false\" autolimits=\"true\"/>\n  <option gravity=\"{}\"/>\n",
            xml_escape(self.name()),
            v3(&g)
        );
        if !w.meshes.is_empty() {
            out.push_str("  <asset>\n");
            for (n, f, s) in &w.meshes {
                let _ = writeln!(
                    out,
                    "    <mesh name=\"{n}\" file=\"{}\" scale=\"{}\"/>",
                    xml_escape(f),
                    v3(s)
                );
            }
            out.push_str("  </asset>\n");
        }
        out.push_str("  <worldbody>\n");
        out.push_str(&bodies);
        out.push_str("  </worldbody>\n");
        let bodies_of: Vec<bool> = (0..self.links().len())
            .map(|i| {
                let l = &self.links()[i];
                w.principal.contains(&i)
                    || l.inertial.mass > 0.0
                    || !l.collisions.is_empty()
                    || !l.visuals.is_empty()
            })
            .collect();
        let pairs: Vec<&(usize, usize)> = self
            .disabled_collision_pairs()
            .iter()
            .filter(|(a, b)| bodies_of[*a] && bodies_of[*b])
            .collect();
        if !pairs.is_empty() {
            out.push_str("  <contact>\n");
            for (a, b) in pairs {
                let _ = writeln!(
                    out,
                    "    <exclude body1=\"{}\" body2=\"{}\"/>",
                    xml_escape(&self.links()[*a].name),
                    xml_escape(&self.links()[*b].name)
                );
            }
            out.push_str("  </contact>\n");
        }
        out.push_str("  <actuator>\n");
        let ctrl = |e: f64| {
            if e.is_finite() {
                format!(" ctrllimited=\"true\" ctrlrange=\"{} {}\"", -e, e)
            } else {
                " ctrllimited=\"false\"".into()
            }
        };
        for j in self.joints() {
            let _ = writeln!(
                out,
                "    <motor name=\"{0}\" joint=\"{0}\" gear=\"1\"{1}/>",
                xml_escape(&j.name),
                ctrl(j.effort)
            );
        }
        // One motor per axis of the child frame: each bounds one torque component.
        for j in self.ball_joints() {
            for (k, (axis, gear)) in ["x", "y", "z"]
                .iter()
                .zip(["1 0 0", "0 1 0", "0 0 1"])
                .enumerate()
            {
                let _ = writeln!(
                    out,
                    "    <motor name=\"{0}_{axis}\" joint=\"{0}\" gear=\"{gear}\"{1}/>",
                    xml_escape(&j.name),
                    ctrl(j.effort[k])
                );
            }
        }
        out.push_str("  </actuator>\n");
        let keys: Vec<_> = self.reference_postures().collect();
        if !keys.is_empty() {
            out.push_str("  <keyframe>\n");
            for (name, x) in keys {
                let mut q = Vec::new();
                if self.is_free_flyer() {
                    q.extend_from_slice(&x[..3]);
                    let u = UnitQuaternion::from_matrix(&Matrix3::from_column_slice(&x[3..12]));
                    q.extend([u.w, u.i, u.j, u.k]);
                }
                for n in 1..self.node_count() {
                    match self.node_joint(n) {
                        NodeJoint::Scalar(j) => q.push(x[self.joint_repr_index(j)]),
                        NodeJoint::Ball(j) => {
                            let u = UnitQuaternion::from_matrix(&self.ball_rotation(x, j));
                            q.extend([u.w, u.i, u.j, u.k]);
                        }
                        NodeJoint::Root => {}
                    }
                }
                let s: Vec<String> = q.iter().map(f64::to_string).collect();
                let _ = writeln!(
                    out,
                    "    <key name=\"{}\" qpos=\"{}\"/>",
                    xml_escape(name),
                    s.join(" ")
                );
            }
            out.push_str("  </keyframe>\n");
        }
        out.push_str("</mujoco>\n");
        Ok(out)
    }
}
