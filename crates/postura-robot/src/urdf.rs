//! URDF → [`Model`] conversion (fixed joints merged, depth-first node order).
use crate::error::RobotError;
use crate::model::{
    CollisionElement, FixedJointInfo, GeometrySpec, JointInfo, JointKind, LinkInertial, LinkInfo,
    Model, NodeJoint, RootKind, TreeParts,
};
use crate::spatial::rpy_to_matrix;
use nalgebra::{Matrix3, Vector3};
use std::collections::{HashMap, HashSet};
use std::path::PathBuf;

fn finite3(field: impl Fn() -> String, v: [f64; 3]) -> Result<Vector3<f64>, RobotError> {
    if v.iter().all(|a| a.is_finite()) {
        Ok(Vector3::new(v[0], v[1], v[2]))
    } else {
        Err(RobotError::InvalidValue {
            field: field(),
            value: format!("{v:?}"),
        })
    }
}

fn pose(
    field: impl Fn() -> String + Copy,
    p: &urdf_rs::Pose,
) -> Result<(Matrix3<f64>, Vector3<f64>), RobotError> {
    let t = finite3(field, p.xyz.0)?;
    let rpy = finite3(field, p.rpy.0)?;
    Ok((rpy_to_matrix([rpy.x, rpy.y, rpy.z]), t))
}

fn geometry(link: &str, g: &urdf_rs::Geometry) -> Result<GeometrySpec, RobotError> {
    let bad = |what: &str, v: f64| RobotError::InvalidValue {
        field: format!("{what} of a collision geometry of link `{link}`"),
        value: v.to_string(),
    };
    let pos = |what: &str, v: f64| {
        if v.is_finite() && v >= 0.0 {
            Ok(v)
        } else {
            Err(bad(what, v))
        }
    };
    Ok(match g {
        urdf_rs::Geometry::Box { size } => {
            for &s in &size.0 {
                pos("box size", s)?;
            }
            GeometrySpec::Box {
                half_extents: Vector3::new(size.0[0], size.0[1], size.0[2]) * 0.5,
            }
        }
        urdf_rs::Geometry::Cylinder { radius, length } => GeometrySpec::Cylinder {
            radius: pos("radius", *radius)?,
            length: pos("length", *length)?,
        },
        urdf_rs::Geometry::Capsule { radius, length } => GeometrySpec::Capsule {
            radius: pos("radius", *radius)?,
            length: pos("length", *length)?,
        },
        urdf_rs::Geometry::Sphere { radius } => GeometrySpec::Sphere {
            radius: pos("radius", *radius)?,
        },
        urdf_rs::Geometry::Mesh { filename, scale } => {
            let s = scale.as_ref().map(|s| s.0).unwrap_or([1.0; 3]);
            for &v in &s {
                if !v.is_finite() {
                    return Err(bad("mesh scale", v));
                }
            }
            GeometrySpec::Mesh {
                uri: filename.clone(),
                scale: Vector3::new(s[0], s[1], s[2]),
            }
        }
    })
}

/// Names of the `<joint type=...>` elements without a `<limit>` child (the parsed URDF
/// cannot tell: its limit then reads as all zeros).
pub(crate) fn joints_without_limit(tags: &[crate::xml::Tag<'_>]) -> HashSet<String> {
    let mut out = HashSet::new();
    let mut current: Option<(&str, bool)> = None;
    for t in tags {
        match (t.name, t.closing) {
            ("joint", false) if t.attr("type").is_some() => {
                let name = t.attr("name").unwrap_or("");
                if t.self_closing {
                    out.insert(name.to_string());
                } else {
                    current = Some((name, false));
                }
            }
            ("limit", false) => {
                if let Some(c) = current.as_mut() {
                    c.1 = true;
                }
            }
            ("joint", true) => {
                if let Some((name, false)) = current.take() {
                    out.insert(name.to_string());
                }
            }
            _ => {}
        }
    }
    out
}

/// Checks an inertia tensor (about the centre of mass): finite and positive
/// semi-definite (all zeros is a massless or point-mass link).
fn check_inertia(link: &str, i: &urdf_rs::Inertia) -> Result<Matrix3<f64>, RobotError> {
    let vals = [i.ixx, i.ixy, i.ixz, i.iyy, i.iyz, i.izz];
    let bad = |why: &str| RobotError::InvalidValue {
        field: format!("<inertia> of link `{link}` ({why})"),
        value: format!(
            "ixx={} ixy={} ixz={} iyy={} iyz={} izz={}",
            i.ixx, i.ixy, i.ixz, i.iyy, i.iyz, i.izz
        ),
    };
    if vals.iter().any(|v| !v.is_finite()) {
        return Err(bad("non-finite"));
    }
    let m = Matrix3::new(
        i.ixx, i.ixy, i.ixz, i.ixy, i.iyy, i.iyz, i.ixz, i.iyz, i.izz,
    );
    let scale = vals.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    if scale > 0.0 {
        let ev = m.symmetric_eigenvalues();
        if ev.min() < -1e-9 * scale {
            return Err(bad("not positive semi-definite"));
        }
    }
    Ok(m)
}

/// Checks a joint's `<limit>`: required for revolute and prismatic joints, effort and
/// velocity non-negative (0 or absent reads as "no limit").
fn check_limit(
    jn: &str,
    kind: JointKind,
    lim: &urdf_rs::JointLimit,
    without_limit: &HashSet<String>,
) -> Result<(), RobotError> {
    if kind != JointKind::Continuous && without_limit.contains(jn) {
        return Err(RobotError::InvalidValue {
            field: format!("joint `{jn}` ({})", kind.urdf_name()),
            value: "no <limit> element (the URDF specification requires one for revolute and prismatic joints)".into(),
        });
    }
    for (what, v) in [("effort", lim.effort), ("velocity", lim.velocity)] {
        if v.is_nan() || v < 0.0 {
            return Err(RobotError::InvalidValue {
                field: format!("<limit {what}> of joint `{jn}`"),
                value: v.to_string(),
            });
        }
    }
    Ok(())
}

/// A link's inertial (in the link frame) and its collision and visual elements.
fn link_parts(
    l: &urdf_rs::Link,
) -> Result<(LinkInertial, Vec<CollisionElement>, Vec<CollisionElement>), RobotError> {
    let name = &l.name;
    let inertial = {
        let m = l.inertial.mass.value;
        if !(m.is_finite() && m >= 0.0) {
            return Err(RobotError::InvalidValue {
                field: format!("mass of link `{name}`"),
                value: m.to_string(),
            });
        }
        let (r, c) = pose(
            || format!("inertial origin of link `{name}`"),
            &l.inertial.origin,
        )?;
        let local = check_inertia(name, &l.inertial.inertia)?;
        LinkInertial {
            mass: m,
            com: c,
            inertia: r * local * r.transpose(),
        }
    };
    let mut collisions = Vec::new();
    for col in &l.collision {
        let (r, t) = pose(|| format!("collision origin of link `{name}`"), &col.origin)?;
        collisions.push(CollisionElement {
            rotation: r,
            translation: t,
            geometry: geometry(name, &col.geometry)?,
        });
    }
    let mut visuals = Vec::new();
    for vis in &l.visual {
        let (r, t) = pose(|| format!("visual origin of link `{name}`"), &vis.origin)?;
        visuals.push(CollisionElement {
            rotation: r,
            translation: t,
            geometry: geometry(name, &vis.geometry)?,
        });
    }
    Ok((inertial, collisions, visuals))
}

/// A movable joint's description: unit axis, limits (none for a continuous joint),
/// effort and velocity limits (infinite when absent or not positive).
fn movable_joint(
    j: &urdf_rs::Joint,
    kind: JointKind,
    parent_link: usize,
    child_link: usize,
    without_limit: &HashSet<String>,
) -> Result<JointInfo, RobotError> {
    let jn = &j.name;
    let a = finite3(|| format!("axis of joint `{jn}`"), j.axis.xyz.0)?;
    let n = a.norm();
    if n < 1e-12 {
        return Err(RobotError::InvalidValue {
            field: format!("axis of joint `{jn}`"),
            value: "zero vector".into(),
        });
    }
    let lim = &j.limit;
    check_limit(jn, kind, lim, without_limit)?;
    let (lower, upper) = if kind == JointKind::Continuous {
        (f64::NEG_INFINITY, f64::INFINITY)
    } else {
        (lim.lower, lim.upper)
    };
    if lower.is_nan() || upper.is_nan() || lower > upper {
        return Err(RobotError::InvalidValue {
            field: format!("limits of joint `{jn}`"),
            value: format!("[{lower}, {upper}]"),
        });
    }
    let positive = |v: f64| {
        if v.is_finite() && v > 0.0 {
            v
        } else {
            f64::INFINITY
        }
    };
    let info = JointInfo {
        name: jn.clone(),
        kind,
        axis: a / n,
        lower,
        upper,
        effort: positive(lim.effort),
        velocity: positive(lim.velocity),
        parent_link,
        child_link,
    };
    Ok(info)
}

/// Link indices by name, the joints under each link, the root link.
type LinkTree = (HashMap<String, usize>, Vec<Vec<usize>>, usize);

/// The tree of links and joints: each joint's parent and child links exist, names are
/// unique, every link but one (the root) is the child of exactly one joint. Returns the
/// link indices by name, the joints under each link and the root link.
fn link_tree(robot: &urdf_rs::Robot) -> Result<LinkTree, RobotError> {
    if robot.links.is_empty() {
        return Err(RobotError::MalformedUrdf("no <link> element".into()));
    }
    let mut link_by_name = HashMap::new();
    for (i, l) in robot.links.iter().enumerate() {
        if link_by_name.insert(l.name.clone(), i).is_some() {
            return Err(RobotError::DuplicateName {
                what: "link",
                name: l.name.clone(),
            });
        }
    }
    let mut seen_joint = HashMap::new();
    let mut parent_joint: Vec<Option<usize>> = vec![None; robot.links.len()];
    let mut children: Vec<Vec<usize>> = vec![Vec::new(); robot.links.len()];
    for (ji, j) in robot.joints.iter().enumerate() {
        if seen_joint.insert(j.name.clone(), ji).is_some() {
            return Err(RobotError::DuplicateName {
                what: "joint",
                name: j.name.clone(),
            });
        }
        let p = *link_by_name.get(&j.parent.link).ok_or_else(|| {
            RobotError::UnknownLink(format!("{} (parent of joint `{}`)", j.parent.link, j.name))
        })?;
        let c = *link_by_name.get(&j.child.link).ok_or_else(|| {
            RobotError::UnknownLink(format!("{} (child of joint `{}`)", j.child.link, j.name))
        })?;
        if let Some(prev) = parent_joint[c] {
            return Err(RobotError::KinematicLoop(format!(
                "link `{}` is the child of both `{}` and `{}`",
                j.child.link, robot.joints[prev].name, j.name
            )));
        }
        if p == c {
            return Err(RobotError::KinematicLoop(format!(
                "joint `{}` connects link `{}` to itself",
                j.name, j.parent.link
            )));
        }
        parent_joint[c] = Some(ji);
        children[p].push(ji);
    }
    let roots: Vec<usize> = (0..robot.links.len())
        .filter(|&i| parent_joint[i].is_none())
        .collect();
    if roots.len() != 1 {
        let names: Vec<&str> = roots
            .iter()
            .map(|&i| robot.links[i].name.as_str())
            .collect();
        return Err(RobotError::KinematicLoop(if roots.is_empty() {
            "no root link (every link has a parent joint)".into()
        } else {
            format!("several root links: {}", names.join(", "))
        }));
    }
    Ok((link_by_name, children, roots[0]))
}

/// Converts a parsed URDF into a model; `without_limit` lists the joints that have no
/// `<limit>` element ([`joints_without_limit`]).
pub(crate) fn build_model(
    robot: &urdf_rs::Robot,
    root: RootKind,
    gravity: Vector3<f64>,
    mesh_roots: Vec<PathBuf>,
    without_limit: &HashSet<String>,
) -> Result<Model, RobotError> {
    let (link_by_name, children, root_link) = link_tree(robot)?;

    // Depth-first traversal; a node is created when the child link of a movable joint
    // is popped, so nodes come in depth-first pre-order.
    struct Pending {
        info: JointInfo,
        parent_node: usize,
        rot: Matrix3<f64>,
        trans: Vector3<f64>,
    }
    let nl = robot.links.len();
    let mut links: Vec<Option<LinkInfo>> = vec![None; nl];
    let mut parent = vec![0usize];
    let mut place_rot = vec![Matrix3::identity()];
    let mut place_trans = vec![Vector3::zeros()];
    let mut joints: Vec<JointInfo> = Vec::new();
    let mut fixed_joints = Vec::new();
    // (link, node, rot in node, trans in node, parent joint name, pending movable joint)
    type Entry = (
        usize,
        usize,
        Matrix3<f64>,
        Vector3<f64>,
        Option<String>,
        Option<Pending>,
    );
    let mut stack: Vec<Entry> = vec![(
        root_link,
        0,
        Matrix3::identity(),
        Vector3::zeros(),
        None,
        None,
    )];
    while let Some((li, mut node, rot, trans, pj, pending)) = stack.pop() {
        if let Some(p) = pending {
            node = parent.len();
            parent.push(p.parent_node);
            place_rot.push(p.rot);
            place_trans.push(p.trans);
            joints.push(p.info);
        }
        let l = &robot.links[li];
        let name = l.name.clone();
        let (inertial, collisions, visuals) = link_parts(l)?;
        links[li] = Some(LinkInfo {
            name: name.clone(),
            node,
            rotation: rot,
            translation: trans,
            inertial,
            collisions,
            visuals,
            parent_joint: pj,
        });
        for &ji in children[li].iter().rev() {
            let j = &robot.joints[ji];
            let jn = j.name.clone();
            let (jr, jt) = pose(|| format!("origin of joint `{jn}`"), &j.origin)?;
            let (r_in_node, t_in_node) = (rot * jr, trans + rot * jt);
            let child = link_by_name[&j.child.link];
            let kind = match j.joint_type {
                urdf_rs::JointType::Fixed => None,
                urdf_rs::JointType::Revolute => Some(JointKind::Revolute),
                urdf_rs::JointType::Continuous => Some(JointKind::Continuous),
                urdf_rs::JointType::Prismatic => Some(JointKind::Prismatic),
                ref other => {
                    return Err(RobotError::UnsupportedJoint {
                        joint: jn,
                        kind: format!("{other:?}").to_lowercase(),
                    })
                }
            };
            match kind {
                None => {
                    fixed_joints.push(FixedJointInfo {
                        name: jn.clone(),
                        parent_link: li,
                        child_link: child,
                    });
                    stack.push((child, node, r_in_node, t_in_node, Some(jn), None));
                }
                Some(kind) => {
                    let info = movable_joint(j, kind, li, child, without_limit)?;
                    let p = Pending {
                        info,
                        parent_node: node,
                        rot: r_in_node,
                        trans: t_in_node,
                    };
                    stack.push((
                        child,
                        0,
                        Matrix3::identity(),
                        Vector3::zeros(),
                        Some(jn),
                        Some(p),
                    ));
                }
            }
        }
    }
    let mut out_links = Vec::with_capacity(nl);
    for (i, l) in links.into_iter().enumerate() {
        match l {
            Some(l) => out_links.push(l),
            None => {
                return Err(RobotError::KinematicLoop(format!(
                    "link `{}` is not connected to the root `{}` (cycle)",
                    robot.links[i].name, robot.links[root_link].name
                )))
            }
        }
    }
    Ok(Model::assemble(TreeParts {
        name: robot.name.clone(),
        root,
        gravity,
        body_parent: parent.clone(),
        parent,
        place_rot,
        place_trans,
        node_joint: std::iter::once(NodeJoint::Root)
            .chain((0..joints.len()).map(NodeJoint::Scalar))
            .collect(),
        joints,
        balls: Vec::new(),
        fixed_joints,
        links: out_links,
        mesh_roots,
    }))
}
