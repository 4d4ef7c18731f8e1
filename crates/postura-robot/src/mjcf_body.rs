//! The MJCF body tree → [`Model`]: bodies as links, hinge, slide and ball joints as nodes
//! (a body with several joints gets one node per joint, chained at their anchors, with
//! link-less frames named `BODY/JOINT` in between), the free joint as the floating base,
//! sites as frame links, geoms as collision elements and, where MuJoCo infers it, as
//! the source of the body's mass and inertia; actuators give the torque limits.
use crate::error::RobotError;
use crate::mjcf::{is_actuator, z_to_vec, Doc, FromGeom};
use crate::model::{
    BallJointInfo, CollisionElement, FixedJointInfo, GeometrySpec, JointInfo, JointKind,
    LinkInertial, LinkInfo, LoadOptions, Model, NodeJoint, RootKind, TreeParts,
};
use crate::xml::Element;
use nalgebra::{Matrix3, Vector3};
use std::collections::HashMap;
use std::f64::consts::PI;
use std::path::Path;

/// Elements inside `<body>` that carry nothing for statics or collision.
const VISUAL_IN_BODY: &[&str] = &["camera", "light"];
/// Top-level sections that carry nothing for statics or collision.
const VISUAL_SECTIONS: &[&str] = &[
    "compiler",
    "default",
    "asset",
    "visual",
    "statistic",
    "size",
    "custom",
    "sensor",
    "worldbody",
    "actuator",
    "contact",
    "keyframe",
    "option",
    "extension",
];

/// A geom as the model needs it: placement in the body frame, shape, mass.
struct Geom {
    rot: Matrix3<f64>,
    pos: Vector3<f64>,
    spec: Option<GeometrySpec>,
    mass: f64,
    /// Inertia about the geom's centre of mass, geom axes.
    inertia: Matrix3<f64>,
    /// Centre of mass in the geom frame (non-zero for meshes).
    com: Vector3<f64>,
    contype: u32,
    conaffinity: u32,
}

/// The tree being built.
struct Builder<'d> {
    doc: &'d mut Doc,
    parent: Vec<usize>,
    body_parent: Vec<usize>,
    place_rot: Vec<Matrix3<f64>>,
    place_trans: Vec<Vector3<f64>>,
    joints: Vec<JointInfo>,
    balls: Vec<BallJointInfo>,
    node_joint: Vec<NodeJoint>,
    /// The joints in document order (MuJoCo's `qpos` order, the free joint aside).
    qpos_order: Vec<NodeJoint>,
    fixed: Vec<FixedJointInfo>,
    links: Vec<LinkInfo>,
    /// Joint index → (armature-free) MuJoCo `ref`, to map `<key qpos>`.
    refs: Vec<f64>,
    /// Geom collision filters of each link (for contype/conaffinity pair filtering).
    filters: Vec<Vec<(u32, u32)>>,
    stiff: Vec<String>,
    /// Every body name (a site of the same name becomes link `site:NAME`).
    body_names: std::collections::HashSet<String>,
}

fn collect_body_names(e: &Element, out: &mut std::collections::HashSet<String>) {
    for c in &e.children {
        if c.name == "body" {
            if let Some(n) = c.attr("name") {
                out.insert(n.to_string());
            }
            collect_body_names(c, out);
        }
    }
}

fn inertia_diag(a: f64, b: f64, c: f64) -> Matrix3<f64> {
    Matrix3::from_diagonal(&Vector3::new(a, b, c))
}

impl Builder<'_> {
    /// Adds a link; returns its index.
    fn add_link(&mut self, l: LinkInfo) -> usize {
        self.links.push(l);
        self.filters.push(Vec::new());
        self.links.len() - 1
    }

    /// A massless link without geometry (a frame).
    fn frame(
        name: String,
        node: usize,
        rotation: Matrix3<f64>,
        translation: Vector3<f64>,
        parent_joint: Option<String>,
    ) -> LinkInfo {
        LinkInfo {
            name,
            node,
            rotation,
            translation,
            inertial: Self::massless(),
            collisions: Vec::new(),
            visuals: Vec::new(),
            parent_joint,
        }
    }

    fn massless() -> LinkInertial {
        LinkInertial {
            mass: 0.0,
            com: Vector3::zeros(),
            inertia: Matrix3::zeros(),
        }
    }

    /// Reads a geom of body `body` (class `class`).
    fn geom(&mut self, e: &Element, class: &str, body: &str) -> Result<Geom, RobotError> {
        let d = &*self.doc;
        let kind = d.get(e, class, "type").unwrap_or("sphere").to_string();
        let size = d.nums(e, class, "size", 0)?.unwrap_or_default();
        let sz = |i: usize| size.get(i).copied().unwrap_or(0.0);
        let name = e.attr("name").map_or_else(
            || format!("(unnamed, in body `{body}`)"),
            |n| format!("`{n}`"),
        );
        let (mut rot, mut pos) = (
            d.orientation(e, class)?,
            d.vec3(e, class, "pos", Vector3::zeros())?,
        );
        let mut half = sz(1);
        if let Some(ft) = d.nums(e, class, "fromto", 6)? {
            let (a, b) = (
                Vector3::new(ft[0], ft[1], ft[2]),
                Vector3::new(ft[3], ft[4], ft[5]),
            );
            pos = 0.5 * (a + b);
            rot = z_to_vec(&(b - a)).ok_or_else(|| d.err(e, "fromto with equal ends"))?;
            half = 0.5 * (b - a).norm();
        }
        let bad = |what: &str| d.err(e, format!("geom {name}: {what}"));
        let r = sz(0);
        let mut unsupported = None;
        // (volume, inertia per unit mass, com in geom frame, collision shape)
        let (volume, unit_inertia, com, spec) = match kind.as_str() {
            "sphere" => (
                4.0 / 3.0 * PI * r.powi(3),
                inertia_diag(0.4 * r * r, 0.4 * r * r, 0.4 * r * r),
                Vector3::zeros(),
                Some(GeometrySpec::Sphere { radius: r }),
            ),
            "capsule" => {
                let h = 2.0 * half;
                let (vs, vc) = (4.0 / 3.0 * PI * r.powi(3), PI * r * r * h);
                let (ms, mc) = (vs / (vs + vc), vc / (vs + vc));
                let axial = mc * r * r / 2.0 + ms * 0.4 * r * r;
                let side = mc * (3.0 * r * r + h * h) / 12.0
                    + ms * (0.4 * r * r + h * (3.0 * r + 2.0 * h) / 8.0);
                (
                    vs + vc,
                    inertia_diag(side, side, axial),
                    Vector3::zeros(),
                    Some(GeometrySpec::Capsule {
                        radius: r,
                        length: h,
                    }),
                )
            }
            "cylinder" => {
                let h = 2.0 * half;
                let side = (3.0 * r * r + h * h) / 12.0;
                (
                    PI * r * r * h,
                    inertia_diag(side, side, r * r / 2.0),
                    Vector3::zeros(),
                    Some(GeometrySpec::Cylinder {
                        radius: r,
                        length: h,
                    }),
                )
            }
            "box" | "ellipsoid" => {
                let s = Vector3::new(
                    sz(0),
                    sz(1),
                    if d.get(e, class, "fromto").is_some() {
                        half
                    } else {
                        sz(2)
                    },
                );
                let (v, k) = if kind == "box" {
                    (8.0 * s.x * s.y * s.z, 1.0 / 3.0)
                } else {
                    (4.0 / 3.0 * PI * s.x * s.y * s.z, 0.2)
                };
                let i = inertia_diag(
                    k * (s.y * s.y + s.z * s.z),
                    k * (s.x * s.x + s.z * s.z),
                    k * (s.x * s.x + s.y * s.y),
                );
                let spec = (kind == "box").then_some(GeometrySpec::Box { half_extents: s });
                (v, i, Vector3::zeros(), spec)
            }
            "mesh" => {
                let m = d
                    .get(e, class, "mesh")
                    .ok_or_else(|| bad("type mesh without mesh="))?;
                let (path, scale) = d
                    .meshes
                    .get(m)
                    .cloned()
                    .ok_or_else(|| bad(&format!("mesh `{m}` not among the assets")))?;
                let tri = crate::mesh::read_mesh_file(&path)
                    .map_err(|reason| RobotError::BadMesh {
                        link: body.to_string(),
                        path: path.clone(),
                        reason,
                    })?
                    .scaled(&scale);
                let (v, c, i) = mesh_mass_properties(&tri);
                let spec = GeometrySpec::Mesh {
                    uri: path.to_string_lossy().into_owned(),
                    scale,
                };
                (v, i, c, Some(spec))
            }
            other => {
                unsupported = Some(format!("{other} geoms (not used for collision or mass)"));
                (0.0, Matrix3::zeros(), Vector3::zeros(), None)
            }
        };
        if let Some(c) = unsupported {
            self.doc.ignore(&c, name.clone());
        }
        let d = &*self.doc;
        let bad = |what: &str| d.err(e, format!("geom {name}: {what}"));
        if spec.is_some() && size.iter().any(|s| *s < 0.0) {
            return Err(bad("negative size"));
        }
        let mass = match d.nums(e, class, "mass", 1)? {
            Some(m) => m[0],
            None => d.nums(e, class, "density", 1)?.map_or(1000.0, |v| v[0]) * volume,
        };
        if !(mass.is_finite() && mass >= 0.0) {
            return Err(bad("negative mass"));
        }
        let int = |k: &str| -> Result<u32, RobotError> {
            d.get(e, class, k).map_or(Ok(1), |s| {
                s.trim().parse().map_err(|_| bad(&format!("{k}=\"{s}\"")))
            })
        };
        let (contype, conaffinity) = (int("contype")?, int("conaffinity")?);
        if kind == "ellipsoid" && contype | conaffinity != 0 {
            self.doc
                .ignore("ellipsoid geoms (mass kept, not used for collision)", name);
        }
        Ok(Geom {
            rot,
            pos,
            spec,
            mass,
            inertia: unit_inertia * mass,
            com,
            contype,
            conaffinity,
        })
    }
}

/// The name of a body (unnamed ones after their line).
fn body_name(e: &Element) -> String {
    e.attr("name")
        .map(str::to_string)
        .unwrap_or_else(|| format!("body@line{}", e.line))
}

/// Volume, centre of mass and inertia per unit mass (about the centre of mass) of a
/// closed triangle mesh, by signed tetrahedra from the origin.
fn mesh_mass_properties(m: &crate::mesh::TriangleMesh) -> (f64, Vector3<f64>, Matrix3<f64>) {
    let mut vol = 0.0;
    let mut first = Vector3::zeros();
    let mut second = Matrix3::zeros(); // ∫ p pᵀ dV
    for t in &m.triangles {
        let [a, b, c] = t.map(|i| m.vertices[i as usize]);
        let v = a.dot(&b.cross(&c)) / 6.0;
        vol += v;
        first += v * (a + b + c) / 4.0;
        let s = a + b + c;
        second += v / 20.0
            * (a * a.transpose() + b * b.transpose() + c * c.transpose() + s * s.transpose());
    }
    if vol.abs() < 1e-18 {
        return (0.0, Vector3::zeros(), Matrix3::zeros());
    }
    let com = first / vol;
    let cov = second / vol - com * com.transpose();
    let inertia = Matrix3::identity() * cov.trace() - cov;
    (vol.abs(), com, inertia)
}

/// Mass, centre of mass and inertia (body frame) of a set of geoms.
fn combine(geoms: &[Geom]) -> LinkInertial {
    let mass: f64 = geoms.iter().map(|g| g.mass).sum();
    if mass <= 0.0 {
        return Builder::massless();
    }
    let c = geoms
        .iter()
        .map(|g| g.mass * (g.pos + g.rot * g.com))
        .sum::<Vector3<f64>>()
        / mass;
    let mut i = Matrix3::zeros();
    for g in geoms {
        let d = g.pos + g.rot * g.com - c;
        i += g.rot * g.inertia * g.rot.transpose()
            + g.mass * (Matrix3::identity() * d.norm_squared() - d * d.transpose());
    }
    LinkInertial {
        mass,
        com: c,
        inertia: i,
    }
}

impl Builder<'_> {
    /// The `<inertial>` of a body, if any.
    fn inertial(&self, e: &Element) -> Result<Option<LinkInertial>, RobotError> {
        let Some(i) = e.children.iter().find(|c| c.name == "inertial") else {
            return Ok(None);
        };
        let d = &*self.doc;
        let mass = d
            .nums(i, "main", "mass", 1)?
            .ok_or_else(|| d.err(i, "mass missing"))?[0];
        let pos = d.vec3(i, "main", "pos", Vector3::zeros())?;
        let local = match (
            d.nums(i, "main", "diaginertia", 3)?,
            d.nums(i, "main", "fullinertia", 6)?,
        ) {
            (Some(v), None) => inertia_diag(v[0], v[1], v[2]),
            (None, Some(v)) => Matrix3::new(v[0], v[3], v[4], v[3], v[1], v[5], v[4], v[5], v[2]),
            (None, None) => Matrix3::zeros(),
            _ => return Err(d.err(i, "both diaginertia and fullinertia")),
        };
        if mass.is_nan() || mass < 0.0 {
            return Err(d.err(i, format!("mass {mass}")));
        }
        let r = d.orientation(i, "main")?;
        Ok(Some(LinkInertial {
            mass,
            com: pos,
            inertia: r * local * r.transpose(),
        }))
    }

    /// Adds body `e` (and its subtree) under link `parent_link` (on node
    /// `parent_node`), the body frame at (`rot`, `trans`) in that node's frame.
    fn body(
        &mut self,
        e: &Element,
        parent_link: usize,
        mut rot: Matrix3<f64>,
        mut trans: Vector3<f64>,
        childclass: &str,
    ) -> Result<(), RobotError> {
        let name = body_name(e);
        let class = e.attr("childclass").unwrap_or(childclass).to_string();
        let parent_node = self.links[parent_link].node;
        let mut node = parent_node;
        let mut prev_link = parent_link;
        let joints: Vec<&Element> = e
            .children
            .iter()
            .filter(|c| c.name == "joint" || c.name == "freejoint")
            .collect();
        let mut last_joint = None;
        for (k, j) in joints.iter().enumerate() {
            let jname = j
                .attr("name")
                .map(str::to_string)
                .unwrap_or_else(|| format!("{name}_joint{k}"));
            let jclass = j.attr("class").unwrap_or(&class).to_string();
            let jtype = if j.name == "freejoint" {
                "free"
            } else {
                self.doc.get(j, &jclass, "type").unwrap_or("hinge")
            };
            let kind = match jtype {
                "hinge" => Some(JointKind::Revolute),
                "slide" => Some(JointKind::Prismatic),
                "ball" => None,
                "free" => {
                    return Err(self.doc.err(j, "a free joint must be the only joint of a top-level body (the floating base)"));
                }
                other => {
                    return Err(RobotError::UnsupportedJoint {
                        joint: jname,
                        kind: format!("MJCF {other} (in body `{name}`, {}; hinge, slide and ball joints and a free base are supported)", self.doc.file.display()),
                    })
                }
            };
            let d = &*self.doc;
            let anchor = d.vec3(j, &jclass, "pos", Vector3::zeros())?;
            if d.nums(j, &jclass, "stiffness", 1)?
                .is_some_and(|s| s[0] != 0.0)
            {
                self.stiff.push(jname.clone());
            }
            let effort = self.joint_force_limit(j, &jclass)?;
            // The new node sits at the anchor, axes of the body.
            let new = self.parent.len();
            self.parent.push(node);
            self.body_parent.push(parent_node);
            self.place_rot.push(rot);
            self.place_trans.push(trans + rot * anchor);
            let child = if k + 1 < joints.len() {
                self.add_link(Self::frame(
                    format!("{name}/{jname}"),
                    new,
                    Matrix3::identity(),
                    Vector3::zeros(),
                    Some(jname.clone()),
                ))
            } else {
                self.links.len() // the body's link, added below
            };
            let nj = match kind {
                Some(kind) => {
                    let (info, reference) =
                        self.scalar_joint(j, &jclass, (&jname, kind, effort), (prev_link, child))?;
                    self.joints.push(info);
                    self.refs.push(reference);
                    NodeJoint::Scalar(self.joints.len() - 1)
                }
                None => {
                    let effort = [effort; 3];
                    let info = self.ball_joint(j, &jclass, (&jname, effort), (prev_link, child))?;
                    self.balls.push(info);
                    NodeJoint::Ball(self.balls.len() - 1)
                }
            };
            self.node_joint.push(nj);
            self.qpos_order.push(nj);
            prev_link = child;
            node = new;
            rot = Matrix3::identity();
            trans = -anchor;
            last_joint = Some(jname);
        }
        self.body_link(e, &class, (node, rot, trans), parent_link, last_joint)?;
        Ok(())
    }

    /// The `actuatorfrcrange` bound of a joint (+∞ without one).
    fn joint_force_limit(&self, j: &Element, jclass: &str) -> Result<f64, RobotError> {
        let d = &*self.doc;
        Ok(
            match (
                d.get(j, jclass, "actuatorfrclimited"),
                d.nums(j, jclass, "actuatorfrcrange", 2)?,
            ) {
                (Some("false"), _) | (_, None) => f64::INFINITY,
                (_, Some(r)) => r[0].abs().max(r[1].abs()),
            },
        )
    }

    /// Whether a joint's `range` applies (`limited`, or a range under `autolimits`).
    fn joint_limited(&self, j: &Element, jclass: &str) -> Result<Option<[f64; 2]>, RobotError> {
        let d = &*self.doc;
        let range = d.nums(j, jclass, "range", 2)?;
        let limited = match d.get(j, jclass, "limited").unwrap_or("auto") {
            "true" => true,
            "false" => false,
            _ => d.autolimits && range.is_some(),
        };
        match (limited, range) {
            (true, Some(r)) => Ok(Some([r[0], r[1]])),
            (true, None) => Err(d.err(j, "limited joint without range")),
            (false, _) => Ok(None),
        }
    }

    /// A hinge or slide joint (`name`, `kind`, force limit) between (`parent`, `child`)
    /// links, with its MuJoCo `ref`.
    fn scalar_joint(
        &self,
        j: &Element,
        jclass: &str,
        (jname, kind, effort): (&str, JointKind, f64),
        (parent_link, child_link): (usize, usize),
    ) -> Result<(JointInfo, f64), RobotError> {
        let d = &*self.doc;
        let axis = d
            .vec3(j, jclass, "axis", Vector3::z())?
            .try_normalize(1e-12)
            .ok_or_else(|| d.err(j, "zero axis"))?;
        let conv = |v: f64| {
            if kind == JointKind::Revolute {
                d.angle(v)
            } else {
                v
            }
        };
        let reference = conv(d.nums(j, jclass, "ref", 1)?.map_or(0.0, |v| v[0]));
        let (kind, lower, upper) = match self.joint_limited(j, jclass)? {
            Some(r) => (kind, conv(r[0]) - reference, conv(r[1]) - reference),
            None if kind == JointKind::Revolute => {
                (JointKind::Continuous, f64::NEG_INFINITY, f64::INFINITY)
            }
            None => (kind, f64::NEG_INFINITY, f64::INFINITY),
        };
        if lower > upper {
            return Err(d.err(j, format!("range [{lower}, {upper}]")));
        }
        let info = JointInfo {
            name: jname.to_string(),
            kind,
            axis,
            lower,
            upper,
            effort,
            velocity: f64::INFINITY,
            parent_link,
            child_link,
        };
        Ok((info, reference))
    }

    /// A ball joint: its `range` upper bound is the largest rotation angle (MuJoCo
    /// requires the lower bound to be 0).
    fn ball_joint(
        &self,
        j: &Element,
        jclass: &str,
        (jname, effort): (&str, [f64; 3]),
        (parent_link, child_link): (usize, usize),
    ) -> Result<BallJointInfo, RobotError> {
        let d = &*self.doc;
        let max_angle = match self.joint_limited(j, jclass)? {
            Some(r) if r[0] != 0.0 => {
                return Err(d.err(
                    j,
                    format!(
                        "ball joint range [{}, {}]: the lower bound must be 0",
                        r[0], r[1]
                    ),
                ))
            }
            Some(r) if r[1].is_nan() || r[1] < 0.0 => {
                return Err(d.err(
                    j,
                    format!(
                        "ball joint range [0, {}]: the largest angle must be non-negative",
                        r[1]
                    ),
                ))
            }
            Some(r) => d.angle(r[1]),
            None => f64::INFINITY,
        };
        Ok(BallJointInfo {
            name: jname.to_string(),
            max_angle,
            effort,
            parent_link,
            child_link,
        })
    }

    /// The link of body `e` (on node `place.0` at (`place.1`, `place.2`) in its frame),
    /// its geoms, sites and child bodies.
    fn body_link(
        &mut self,
        e: &Element,
        class: &str,
        place: (usize, Matrix3<f64>, Vector3<f64>),
        parent_link: usize,
        joint: Option<String>,
    ) -> Result<usize, RobotError> {
        let (node, rot, trans) = place;
        let name = &body_name(e);
        let mut geoms = Vec::new();
        for g in e.children.iter().filter(|c| c.name == "geom") {
            geoms.push(self.geom(g, class, name)?);
        }
        let explicit = self.inertial(e)?;
        let inertial = match (self.doc.from_geom, explicit) {
            (FromGeom::Never, i) => i.unwrap_or_else(Self::massless),
            (FromGeom::Auto, Some(i)) => i,
            _ => combine(&geoms),
        };
        let mut collisions = Vec::new();
        let mut visuals = Vec::new();
        let mut filters = Vec::new();
        for g in geoms {
            let Some(spec) = g.spec else { continue };
            let el = CollisionElement {
                rotation: g.rot,
                translation: g.pos,
                geometry: spec,
            };
            if g.contype | g.conaffinity != 0 {
                collisions.push(el);
                filters.push((g.contype, g.conaffinity));
            } else {
                visuals.push(el);
            }
        }
        let pj = joint.clone().unwrap_or_else(|| format!("{name}_weld"));
        let li = self.add_link(LinkInfo {
            name: name.to_string(),
            node,
            rotation: rot,
            translation: trans,
            inertial,
            collisions,
            visuals,
            parent_joint: Some(pj.clone()),
        });
        self.filters[li] = filters;
        if joint.is_none() && parent_link != li {
            self.fixed.push(FixedJointInfo {
                name: pj,
                parent_link,
                child_link: li,
            });
        }
        for c in &e.children {
            match c.name.as_str() {
                "site" => {
                    let sclass = c.attr("class").unwrap_or(class).to_string();
                    let mut sname = c
                        .attr("name")
                        .map(str::to_string)
                        .unwrap_or_else(|| format!("{name}_site@line{}", c.line));
                    if self.body_names.contains(&sname) {
                        // MJCF names sites and bodies apart; links share one namespace.
                        sname = format!("site:{sname}");
                    }
                    let (sr, st) = (
                        self.doc.orientation(c, &sclass)?,
                        self.doc.vec3(c, &sclass, "pos", Vector3::zeros())?,
                    );
                    let s = self.add_link(Self::frame(
                        sname.clone(),
                        node,
                        rot * sr,
                        trans + rot * st,
                        Some(format!("{sname}_site")),
                    ));
                    self.fixed.push(FixedJointInfo {
                        name: format!("{sname}_site"),
                        parent_link: li,
                        child_link: s,
                    });
                }
                "body" => {
                    let (br, bt) = (
                        self.doc.orientation(c, class)?,
                        self.doc.vec3(c, class, "pos", Vector3::zeros())?,
                    );
                    self.body(c, li, rot * br, trans + rot * bt, class)?;
                }
                "geom" | "joint" | "freejoint" | "inertial" => {}
                n if VISUAL_IN_BODY.contains(&n) => {}
                other => self
                    .doc
                    .ignore(&format!("<{other}> elements in bodies"), name.to_string()),
            }
        }
        Ok(li)
    }
}

/// The torque limit each actuator puts on its joint, summed per joint (indexed as
/// `targets` says: one-number joints, then ball joints) and per torque component (a
/// one-number joint's in the first; a ball joint actuator's gear[0..3] is its axis in the
/// child frame, so it bounds component k by |gear[k]| times its force bound); `None`
/// when the model has no actuator.
fn actuator_limits(
    doc: &mut Doc,
    targets: &HashMap<String, usize>,
    (n_scalar, n): (usize, usize),
) -> Result<Option<Vec<[f64; 3]>>, RobotError> {
    let acts: Vec<Element> = doc
        .sections
        .iter()
        .filter(|s| s.name == "actuator")
        .flat_map(|s| s.children.clone())
        .collect();
    if acts.is_empty() {
        return Ok(None);
    }
    let mut lim = vec![[0.0; 3]; n];
    for a in &acts {
        let aname = a
            .attr("name")
            .map_or_else(|| format!("(line {})", a.line), str::to_string);
        if !is_actuator(&a.name) {
            doc.ignore("actuators", format!("<{}> {aname}", a.name));
            continue;
        }
        let class = a.attr("class").unwrap_or("main").to_string();
        let Some(jn) = doc.get(a, &class, "joint").map(str::to_string) else {
            doc.ignore(
                "actuators without a joint transmission (no torque limit taken)",
                aname,
            );
            continue;
        };
        let j = *targets
            .get(&jn)
            .ok_or_else(|| doc.err(a, format!("unknown joint `{jn}`")))?;
        let mut gear = [1.0, 0.0, 0.0];
        if let Some(g) = doc.nums(a, &class, "gear", 0)? {
            for (k, v) in gear.iter_mut().enumerate() {
                *v = g.get(k).map_or(0.0, |x| x.abs());
            }
        }
        if j < n_scalar {
            gear = [gear[0], 0.0, 0.0];
        }
        let bound = |doc: &Doc, k: &str| -> Result<f64, RobotError> {
            let r = doc.nums(a, &class, &format!("{k}range"), 2)?;
            let on = match doc.get(a, &class, &format!("{k}limited")).unwrap_or("auto") {
                "true" => true,
                "false" => false,
                _ => doc.autolimits && r.is_some(),
            };
            Ok(match (on, r) {
                (true, Some(r)) => r[0].abs().max(r[1].abs()),
                _ => f64::INFINITY,
            })
        };
        let force = bound(doc, "force")?;
        // Force = gain · ctrl for a motor and a `general` with a fixed gain and no bias.
        let direct = a.name == "motor"
            || (a.name == "general"
                && doc.get(a, &class, "gaintype").is_none_or(|t| t == "fixed")
                && doc.get(a, &class, "biastype").is_none_or(|t| t == "none"));
        let ctrl = if direct {
            let gain = if a.name == "motor" {
                1.0
            } else {
                doc.nums(a, &class, "gainprm", 0)?
                    .and_then(|g| g.first().copied())
                    .unwrap_or(1.0)
            };
            gain.abs() * bound(doc, "ctrl")?
        } else {
            f64::INFINITY
        };
        let bound = force.min(ctrl);
        for k in 0..3 {
            if gear[k] != 0.0 {
                lim[j][k] += gear[k] * bound;
            }
        }
    }
    Ok(Some(lim))
}

/// Builds the model of a read MJCF document.
pub(crate) fn build(mut doc: Doc, options: &LoadOptions, dir: &Path) -> Result<Model, RobotError> {
    for s in &doc.sections.clone() {
        if !VISUAL_SECTIONS.contains(&s.name.as_str()) {
            let names: Vec<String> = s
                .children
                .iter()
                .map(|c| {
                    c.attr("name").map_or_else(
                        || format!("<{}>", c.name),
                        |n| format!("<{}> `{n}`", c.name),
                    )
                })
                .collect();
            let what = if names.is_empty() {
                format!("<{}>", s.name)
            } else {
                names.join(", ")
            };
            doc.ignore(&format!("<{}> (not modelled)", s.name), what);
        }
    }
    let world: Vec<Element> = doc
        .sections
        .iter()
        .filter(|s| s.name == "worldbody")
        .flat_map(|s| s.children.clone())
        .collect();
    let tops: Vec<&Element> = world.iter().filter(|c| c.name == "body").collect();
    let is_free = |b: &Element| {
        b.children.iter().any(|c| {
            c.name == "freejoint"
                || (c.name == "joint"
                    && doc.get(c, b.attr("childclass").unwrap_or("main"), "type") == Some("free"))
        })
    };
    let free: Vec<&Element> = tops.iter().copied().filter(|b| is_free(b)).collect();
    if free.len() > 1 {
        return Err(RobotError::Mjcf {
            file: doc.file.clone(),
            message: "several bodies with a free joint (one robot per model)".into(),
        });
    }
    for g in world.iter().filter(|c| c.name == "geom") {
        doc.ignore(
            "worldbody geoms (environment, not part of the robot)",
            g.attr("name").unwrap_or("(unnamed)").to_string(),
        );
    }
    let floating = !free.is_empty() && options.root == RootKind::FreeFlyer;
    let name = doc.model_name.clone();
    let gravity = match doc
        .sections
        .iter()
        .find(|s| s.name == "option")
        .map(|o| doc.vec3(o, "main", "gravity", options.gravity))
    {
        Some(g) => g?,
        None => options.gravity,
    };
    let mut b = Builder {
        doc: &mut doc,
        parent: vec![0],
        body_parent: vec![0],
        place_rot: vec![Matrix3::identity()],
        place_trans: vec![Vector3::zeros()],
        joints: Vec::new(),
        balls: Vec::new(),
        node_joint: vec![NodeJoint::Root],
        qpos_order: Vec::new(),
        fixed: Vec::new(),
        links: Vec::new(),
        refs: Vec::new(),
        filters: Vec::new(),
        stiff: Vec::new(),
        body_names: Default::default(),
    };
    for w in world.iter().filter(|c| c.name == "body") {
        if let Some(n) = w.attr("name") {
            b.body_names.insert(n.to_string());
        }
        collect_body_names(w, &mut b.body_names);
    }
    if floating {
        // The free body is the base: node 0 is its frame.
        let base = free[0];
        let class = base.attr("childclass").unwrap_or("main").to_string();
        let others = base
            .children
            .iter()
            .filter(|c| c.name == "joint" || c.name == "freejoint")
            .count();
        if others != 1 {
            return Err(b
                .doc
                .err(base, "a free joint must be the only joint of its body"));
        }
        b.body_link(
            base,
            &class,
            (0, Matrix3::identity(), Vector3::zeros()),
            0,
            None,
        )?;
        b.links[0].parent_joint = None;
        for t in tops.iter().filter(|t| !std::ptr::eq(**t, base)) {
            b.doc.ignore(
                "bodies not attached to the free base (environment)",
                t.attr("name").unwrap_or("(unnamed)").to_string(),
            );
        }
    } else {
        // A free joint of a fixed-base load is welded at the body's pose.
        let mut welded = Vec::new();
        for t in &tops {
            let mut t2 = (*t).clone();
            let class = t.attr("childclass").unwrap_or("main");
            t2.children.retain(|c| {
                !(c.name == "freejoint"
                    || (c.name == "joint" && b.doc.get(c, class, "type") == Some("free")))
            });
            welded.push(t2);
        }
        let jointless = |t: &Element| !t.children.iter().any(|c| c.name == "joint");
        match welded.as_slice() {
            // One body welded to the world: it is the root link.
            [t] if jointless(t) => {
                let (r, p) = (
                    b.doc.orientation(t, "main")?,
                    b.doc.vec3(t, "main", "pos", Vector3::zeros())?,
                );
                let class = t.attr("childclass").unwrap_or("main").to_string();
                b.body_link(t, &class, (0, r, p), 0, None)?;
                b.links[0].parent_joint = None;
            }
            _ => {
                b.add_link(Builder::frame(
                    "world".into(),
                    0,
                    Matrix3::identity(),
                    Vector3::zeros(),
                    None,
                ));
                for t in &welded {
                    let (r, p) = (
                        b.doc.orientation(t, "main")?,
                        b.doc.vec3(t, "main", "pos", Vector3::zeros())?,
                    );
                    b.body(t, 0, r, p, "main")?;
                }
            }
        }
    }
    let free_in_file = !free.is_empty();
    finish(
        b,
        name,
        free_in_file,
        if floating {
            RootKind::FreeFlyer
        } else {
            RootKind::Fixed
        },
        gravity,
        options,
        dir,
    )
}

/// Torque limits, collision filters, keyframes, mass settings and warnings; the model.
fn finish(
    mut b: Builder<'_>,
    name: String,
    free_in_file: bool,
    root: RootKind,
    gravity: Vector3<f64>,
    options: &LoadOptions,
    dir: &Path,
) -> Result<Model, RobotError> {
    let mut joint_by_name: HashMap<String, usize> = HashMap::new();
    for (i, j) in b.joints.iter().enumerate() {
        if joint_by_name.insert(j.name.clone(), i).is_some() {
            return Err(RobotError::DuplicateName {
                what: "joint",
                name: j.name.clone(),
            });
        }
    }
    let mut seen = std::collections::HashSet::new();
    for l in &b.links {
        if !seen.insert(l.name.as_str()) {
            return Err(RobotError::DuplicateName {
                what: "link (MJCF body or site)",
                name: l.name.clone(),
            });
        }
    }
    let nj = b.joints.len();
    for (i, j) in b.balls.iter().enumerate() {
        if joint_by_name.insert(j.name.clone(), nj + i).is_some() {
            return Err(RobotError::DuplicateName {
                what: "joint",
                name: j.name.clone(),
            });
        }
    }
    let sizes = (nj, nj + b.balls.len());
    if let Some(lim) = actuator_limits(b.doc, &joint_by_name, sizes)? {
        for (j, l) in b.joints.iter_mut().zip(&lim) {
            if l[0] == 0.0 {
                b.doc.ignore(
                    "joints without actuator (zero torque limit)",
                    j.name.clone(),
                );
            }
            j.effort = j.effort.min(l[0]);
        }
        for (j, l) in b.balls.iter_mut().zip(&lim[nj..]) {
            if l.contains(&0.0) {
                b.doc.ignore(
                    "ball joint axes without actuator (zero torque limit)",
                    j.name.clone(),
                );
            }
            for (e, l) in j.effort.iter_mut().zip(l) {
                *e = e.min(*l);
            }
        }
    }
    for s in std::mem::take(&mut b.stiff) {
        b.doc
            .ignore("joint stiffness (springs are not modelled in statics)", s);
    }
    let mass: f64 = b.links.iter().map(|l| l.inertial.mass).sum();
    if let Some(total) = b.doc.settotalmass {
        if mass > 0.0 {
            for l in &mut b.links {
                l.inertial.mass *= total / mass;
                l.inertial.inertia *= total / mass;
            }
        }
    }
    let bm = b.doc.boundmass;
    if bm > 0.0 {
        for l in b
            .links
            .iter_mut()
            .filter(|l| l.inertial.mass > 0.0 || !l.collisions.is_empty())
        {
            l.inertial.mass = l.inertial.mass.max(bm);
        }
    }
    let disabled = disabled_pairs(&mut b)?;
    let postures = keyframes(&b, free_in_file, root)?;
    let doc = &*b.doc;
    let mut warnings: Vec<String> = doc
        .ignored
        .iter()
        .map(|(what, names)| {
            let v: Vec<&str> = names.iter().map(String::as_str).take(12).collect();
            let more = names.len().saturating_sub(12);
            let tail = if more > 0 {
                format!(" and {more} more")
            } else {
                String::new()
            };
            format!(
                "MJCF {}: ignored {what}: {}{tail}",
                doc.file.display(),
                v.join(", ")
            )
        })
        .collect();
    warnings.sort();
    let mut m = Model::assemble(TreeParts {
        name,
        root,
        gravity,
        parent: b.parent,
        body_parent: b.body_parent,
        place_rot: b.place_rot,
        place_trans: b.place_trans,
        node_joint: b.node_joint,
        joints: b.joints,
        balls: b.balls,
        fixed_joints: b.fixed,
        links: b.links,
        mesh_roots: vec![dir.to_path_buf()],
    });
    m.warnings = warnings;
    m.disabled_pairs = disabled;
    m.postures = postures;
    m.collision_meshes = options.collision_meshes;
    m.apply_collision_source(options.collision_source);
    Ok(m)
}

/// Link pairs that never collide: `<contact><exclude body1 body2>` and pairs whose geoms'
/// contype/conaffinity bits never match.
fn disabled_pairs(b: &mut Builder<'_>) -> Result<Vec<(usize, usize)>, RobotError> {
    let by_name: HashMap<&str, usize> = b
        .links
        .iter()
        .enumerate()
        .map(|(i, l)| (l.name.as_str(), i))
        .collect();
    let mut out = Vec::new();
    let contact: Vec<Element> = b
        .doc
        .sections
        .iter()
        .filter(|s| s.name == "contact")
        .flat_map(|s| s.children.clone())
        .collect();
    for c in &contact {
        match c.name.as_str() {
            "exclude" => {
                let get = |k: &str| {
                    let n = c.attr(k).unwrap_or("");
                    by_name
                        .get(n)
                        .copied()
                        .ok_or_else(|| b.doc.err(c, format!("{k} `{n}` is not a body")))
                };
                let (i, j) = (get("body1")?, get("body2")?);
                out.push((i.min(j), i.max(j)));
            }
            other => b.doc.ignore(
                "<contact> entries",
                format!("<{other}> {}", c.attr("name").unwrap_or("")),
            ),
        }
    }
    let coll: Vec<usize> = (0..b.links.len())
        .filter(|&i| !b.filters[i].is_empty())
        .collect();
    for (k, &i) in coll.iter().enumerate() {
        for &j in &coll[k + 1..] {
            let any = b.filters[i].iter().any(|&(t1, a1)| {
                b.filters[j]
                    .iter()
                    .any(|&(t2, a2)| t1 & a2 != 0 || t2 & a1 != 0)
            });
            if !any {
                out.push((i, j));
            }
        }
    }
    out.sort_unstable();
    out.dedup();
    Ok(out)
}

/// `<keyframe><key qpos>` as named reference postures (joint values from `ref`).
fn keyframes(
    b: &Builder<'_>,
    free_in_file: bool,
    root: RootKind,
) -> Result<Vec<(String, Vec<f64>)>, RobotError> {
    let mut out = Vec::new();
    let keys: Vec<&Element> = b
        .doc
        .sections
        .iter()
        .filter(|s| s.name == "keyframe")
        .flat_map(|s| s.children.iter())
        .filter(|k| k.name == "key")
        .collect();
    let off = if free_in_file { 7 } else { 0 };
    let expected = off + b.joints.len() + 4 * b.balls.len();
    for (i, k) in keys.iter().enumerate() {
        let Some(q) = b.doc.nums(k, "main", "qpos", 0)? else {
            continue;
        };
        if q.len() != expected {
            return Err(b.doc.err(
                k,
                format!("qpos has {} numbers, the model {expected}", q.len()),
            ));
        }
        let mut x = Vec::new();
        if root == RootKind::FreeFlyer {
            x.extend_from_slice(&q[..3]);
            let r = crate::spatial::quat_wxyz_to_matrix([q[3], q[4], q[5], q[6]]);
            x.extend_from_slice(r.as_slice());
        }
        let mut scalars = vec![0.0; b.joints.len()];
        let mut balls = vec![0.0; 9 * b.balls.len()];
        let mut a = off;
        for nj in &b.qpos_order {
            match *nj {
                NodeJoint::Scalar(j) => {
                    scalars[j] = q[a] - b.refs[j];
                    a += 1;
                }
                NodeJoint::Ball(j) => {
                    let w = [q[a], q[a + 1], q[a + 2], q[a + 3]];
                    let n2: f64 = w.iter().map(|v| v * v).sum();
                    if n2.is_nan() || n2 <= 1e-18 {
                        return Err(b.doc.err(
                            k,
                            format!("qpos of ball joint `{}`: zero quaternion", b.balls[j].name),
                        ));
                    }
                    let r = crate::spatial::quat_wxyz_to_matrix(w);
                    balls[9 * j..9 * j + 9].copy_from_slice(r.as_slice());
                    a += 4;
                }
                NodeJoint::Root => {}
            }
        }
        x.extend(scalars);
        x.extend(balls);
        out.push((
            k.attr("name")
                .map_or_else(|| format!("key{i}"), str::to_string),
            x,
        ));
    }
    Ok(out)
}
