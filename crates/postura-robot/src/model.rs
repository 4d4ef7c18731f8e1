//! The immutable robot [`Model`]: kinematic tree, inertias, limits, collision geometry.
//!
//! # Kinematic tree
//! Every joint that moves (revolute, continuous, prismatic, and the MJCF ball joint)
//! becomes a *node*; node 0 is the root body (the URDF root link and everything fixed to
//! it). Fixed joints are merged into their parent node: their child links keep their own
//! frame, stored as a constant placement in the node frame, so every URDF link stays
//! addressable by name ([`Model::link_index`]). Nodes are numbered in depth-first
//! order (children in the order their joints appear in the description), so the subtree
//! of node `i` is the contiguous range `i..subtree_end(i)`. [`Model::node_joint`] tells
//! which joint moves a node; without ball joints, movable joint `j` (0-based,
//! [`Model::joints`]) is node `j + 1`.
//!
//! # Configuration and tangent layout
//! For a free-flyer robot a configuration `x` stores
//! `[t (3), R (9, column-major), q (nq), B_1 (9), …, B_nb (9)]` where `(t, R)` maps
//! base-link (URDF root) coordinates to world coordinates, `q` holds the one-number
//! joints and `B_b` the rotation of ball joint `b` (child frame in the joint's rest
//! frame, column-major); for a fixed base, `[q, B_1, …]`. This is the representation of
//! [`Model::configuration_manifold`] = R^3 × SO(3) × R^nq × SO(3)^nb (without the first
//! two factors for a fixed base): a ball joint is a rotation variable, never three angles.
//!
//! Every Jacobian with respect to the configuration is given in *tangent coordinates*
//! `[dt (3, world frame), dω (3, base body frame), dq (nq), dβ_1 (3), …]`, i.e.
//! `nv = 6 + nq + 3 nb` columns (without the first 6 for a fixed base), consistent with
//! the retraction `(t, R, q, B) ⊕ (dt, dω, dq, dβ) = (t + dt, R exp([dω]×), q + dq,
//! B exp([dβ]×))`: a ball joint's three columns are rotations about the axes of its
//! child frame.
use crate::error::{check_finite, check_len, RobotError};
use crate::spatial::quat_wxyz_to_matrix;
use crate::srdf::Srdf;
use nalgebra::{Matrix3, Vector3};
use postura_manifold::{make, ManifoldRef};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// How the URDF root link is attached to the world.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RootKind {
    /// A free-flying base on R^3 × SO(3) (a manifold variable of the solver).
    #[default]
    FreeFlyer,
    /// The root link is fixed at the world origin.
    Fixed,
}

/// The motion of a one-degree-of-freedom joint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    /// Rotation about an axis, with position limits.
    Revolute,
    /// Rotation about an axis without position limits (one number, the angle).
    Continuous,
    /// Translation along an axis.
    Prismatic,
}

impl JointKind {
    /// The URDF type name.
    pub fn urdf_name(self) -> &'static str {
        match self {
            JointKind::Revolute => "revolute",
            JointKind::Continuous => "continuous",
            JointKind::Prismatic => "prismatic",
        }
    }
    /// True for a rotation.
    pub fn is_rotational(self) -> bool {
        !matches!(self, JointKind::Prismatic)
    }
}

/// A movable joint of the model (one configuration number).
#[derive(Debug, Clone)]
pub struct JointInfo {
    /// URDF name.
    pub name: String,
    /// Motion type.
    pub kind: JointKind,
    /// Unit axis in the joint (child link) frame.
    pub axis: Vector3<f64>,
    /// Lower position limit (−∞ for continuous joints).
    pub lower: f64,
    /// Upper position limit (+∞ for continuous joints).
    pub upper: f64,
    /// Effort (torque or force) limit, +∞ when the URDF gives none.
    pub effort: f64,
    /// Velocity limit, +∞ when the URDF gives none.
    pub velocity: f64,
    /// Index of the parent link.
    pub parent_link: usize,
    /// Index of the child link (whose frame is the joint frame).
    pub child_link: usize,
}

/// A ball (spherical) joint: three rotational degrees of freedom about one point, its
/// configuration a rotation (an SO(3) factor of the configuration manifold).
#[derive(Debug, Clone)]
pub struct BallJointInfo {
    /// Joint name.
    pub name: String,
    /// Largest rotation angle from the rest orientation (rad): the MJCF `range` upper
    /// bound of a limited ball joint, +∞ when unlimited.
    pub max_angle: f64,
    /// Torque limits on the three torque components (N·m, about the child frame's x, y
    /// and z axes), +∞ where none is given.
    pub effort: [f64; 3],
    /// Index of the parent link.
    pub parent_link: usize,
    /// Index of the child link (whose frame rotates about the joint).
    pub child_link: usize,
}

/// The joint that moves a node relative to its parent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NodeJoint {
    /// Node 0, the root body (moved by the free-flyer base, if any).
    Root,
    /// One-number joint `j` ([`Model::joints`]).
    Scalar(usize),
    /// Ball joint `b` ([`Model::ball_joints`]).
    Ball(usize),
}

/// A fixed URDF joint (merged into its parent node; kept for information and export).
#[derive(Debug, Clone)]
pub struct FixedJointInfo {
    /// URDF name.
    pub name: String,
    /// Parent link index.
    pub parent_link: usize,
    /// Child link index.
    pub child_link: usize,
}

/// Collision geometry primitive as written in the URDF (in the element's frame).
#[derive(Debug, Clone)]
pub enum GeometrySpec {
    /// Box of the given half extents.
    Box {
        /// Half sizes along x, y, z.
        half_extents: Vector3<f64>,
    },
    /// Cylinder along z.
    Cylinder {
        /// Radius.
        radius: f64,
        /// Full length.
        length: f64,
    },
    /// Capsule along z (URDF 1.x extension).
    Capsule {
        /// Radius.
        radius: f64,
        /// Length of the cylindrical part.
        length: f64,
    },
    /// Sphere.
    Sphere {
        /// Radius.
        radius: f64,
    },
    /// Triangle mesh file.
    Mesh {
        /// The URI as written (package://, relative or absolute path).
        uri: String,
        /// Per-axis scale.
        scale: Vector3<f64>,
    },
}

/// One `<collision>` element of a link.
#[derive(Debug, Clone)]
pub struct CollisionElement {
    /// Rotation of the element frame in the link frame.
    pub rotation: Matrix3<f64>,
    /// Origin of the element frame in the link frame.
    pub translation: Vector3<f64>,
    /// The geometry.
    pub geometry: GeometrySpec,
}

/// Inertial data of one link as given by the URDF (link frame).
#[derive(Debug, Clone)]
pub struct LinkInertial {
    /// Mass (kg).
    pub mass: f64,
    /// Centre of mass in the link frame.
    pub com: Vector3<f64>,
    /// Inertia about the centre of mass, in link-frame axes.
    pub inertia: Matrix3<f64>,
}

/// A URDF link.
#[derive(Debug, Clone)]
pub struct LinkInfo {
    /// URDF name.
    pub name: String,
    /// Node (moving body) the link is rigidly attached to.
    pub node: usize,
    /// Rotation of the link frame in the node frame.
    pub rotation: Matrix3<f64>,
    /// Origin of the link frame in the node frame.
    pub translation: Vector3<f64>,
    /// Inertial data (zero mass when the URDF gives none).
    pub inertial: LinkInertial,
    /// Collision elements (the visual elements instead when the model was loaded with
    /// [`CollisionSource::Visual`]).
    pub collisions: Vec<CollisionElement>,
    /// Visual elements (URDF `<visual>`; MJCF geoms that do not collide), for pictures.
    pub visuals: Vec<CollisionElement>,
    /// Name of the joint (movable or fixed) whose child this link is; None for the root.
    pub parent_joint: Option<String>,
}

/// Options for loading a URDF.
#[derive(Debug, Clone)]
pub struct LoadOptions {
    /// Free-flyer or fixed base.
    pub root: RootKind,
    /// Gravity acceleration in world coordinates (default (0, 0, −9.81)).
    pub gravity: Vector3<f64>,
    /// Directory against which `package://PKG/rest` and relative mesh paths are resolved
    /// (tried as `root/rest`, `root/PKG/rest`); when None, the URDF's directory and its
    /// ancestors are tried.
    pub mesh_root: Option<PathBuf>,
    /// SRDF text (disabled collision pairs, named postures), if any.
    pub srdf_xml: Option<String>,
    /// What a collision mesh that cannot be used does (default: an error).
    pub collision_meshes: CollisionMeshes,
    /// Which elements of each link are its collision geometry (default: its collision
    /// elements).
    pub collision_source: CollisionSource,
}

/// Which geometry of a link is used for collision.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum CollisionSource {
    /// The link's collision elements (URDF `<collision>`, MJCF colliding geoms).
    #[default]
    Collision,
    /// The link's visual elements (URDF `<visual>`), e.g. detailed meshes for
    /// self-collision hulls when the collision elements are coarse primitives; a link
    /// without visual elements keeps its collision elements.
    Visual,
}

/// How collision meshes that cannot be used (missing, empty, corrupt, unreadable, not
/// STL, a directory, a URL, an unresolved `package://`) are treated when the collision
/// model is built.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum CollisionMeshes {
    /// Such a mesh is an error naming the link and the path.
    #[default]
    Require,
    /// The link's mesh elements are left out of collision, and each skipped link is
    /// listed in [`crate::CollisionModel::skipped`] for the caller to print.
    Skip,
}

impl Default for LoadOptions {
    fn default() -> Self {
        LoadOptions {
            root: RootKind::FreeFlyer,
            gravity: Vector3::new(0.0, 0.0, -9.81),
            mesh_root: None,
            srdf_xml: None,
            collision_meshes: CollisionMeshes::Require,
            collision_source: CollisionSource::Collision,
        }
    }
}

impl LoadOptions {
    /// Reads an SRDF file into the options.
    pub fn with_srdf_file(mut self, path: impl AsRef<Path>) -> Result<Self, RobotError> {
        self.srdf_xml = Some(read_text(path.as_ref())?);
        Ok(self)
    }
}

/// Reads a text file; a directory is reported as such.
fn read_text(p: &Path) -> Result<String, RobotError> {
    if p.is_dir() {
        return Err(RobotError::Io {
            path: p.to_path_buf(),
            source: std::io::Error::other("is a directory, not a file"),
        });
    }
    std::fs::read_to_string(p).map_err(|source| RobotError::Io {
        path: p.to_path_buf(),
        source,
    })
}

/// The immutable robot model (share it with `Arc`; it is `Send + Sync`). All
/// evaluation scratch lives in [`crate::Data`].
#[derive(Debug, Clone)]
pub struct Model {
    pub(crate) name: String,
    pub(crate) root: RootKind,
    pub(crate) gravity: Vector3<f64>,
    // Nodes (0 = root body).
    pub(crate) parent: Vec<usize>,
    pub(crate) place_rot: Vec<Matrix3<f64>>,
    pub(crate) place_trans: Vec<Vector3<f64>>,
    pub(crate) subtree_end: Vec<usize>,
    pub(crate) node_mass: Vec<f64>,
    pub(crate) node_com: Vec<Vector3<f64>>,
    pub(crate) node_inertia: Vec<Matrix3<f64>>,
    pub(crate) subtree_mass: Vec<f64>,
    pub(crate) joints: Vec<JointInfo>,
    pub(crate) balls: Vec<BallJointInfo>,
    /// The joint moving each node.
    pub(crate) node_joint: Vec<NodeJoint>,
    /// First tangent column of each node's joint (node 0: 0, the base columns).
    pub(crate) node_col: Vec<usize>,
    /// Node of every one-number joint.
    pub(crate) joint_nodes: Vec<usize>,
    pub(crate) fixed_joints: Vec<FixedJointInfo>,
    pub(crate) links: Vec<LinkInfo>,
    pub(crate) link_by_name: HashMap<String, usize>,
    pub(crate) joint_by_name: HashMap<String, usize>,
    pub(crate) ball_by_name: HashMap<String, usize>,
    pub(crate) disabled_pairs: Vec<(usize, usize)>,
    pub(crate) postures: Vec<(String, Vec<f64>)>,
    pub(crate) mesh_roots: Vec<PathBuf>,
    pub(crate) manifold: ManifoldRef,
    pub(crate) warnings: Vec<String>,
    pub(crate) collision_meshes: CollisionMeshes,
    /// Nearest ancestor node that carries a body of the description (the parent node,
    /// except past the link-less nodes of an MJCF body with several joints).
    pub(crate) body_parent: Vec<usize>,
}

/// The kinematic tree of a description, before inertias are merged into nodes.
pub(crate) struct TreeParts {
    pub name: String,
    pub root: RootKind,
    pub gravity: Vector3<f64>,
    /// Parent node of every node (node 0: itself, unused).
    pub parent: Vec<usize>,
    /// See [`Model::body_parent`].
    pub body_parent: Vec<usize>,
    pub place_rot: Vec<Matrix3<f64>>,
    pub place_trans: Vec<Vector3<f64>>,
    /// The joint moving every node (node 0: [`NodeJoint::Root`]).
    pub node_joint: Vec<NodeJoint>,
    pub joints: Vec<JointInfo>,
    pub balls: Vec<BallJointInfo>,
    pub fixed_joints: Vec<FixedJointInfo>,
    pub links: Vec<LinkInfo>,
    pub mesh_roots: Vec<PathBuf>,
}

impl Model {
    /// Loads a robot description: MJCF for a `.xml` (or `.mjcf`) file (conventions in
    /// `docs/formats.md`, "Robot descriptions"), else URDF; an SRDF in the options
    /// applies to both.
    pub fn from_file(path: impl AsRef<Path>, options: &LoadOptions) -> Result<Model, RobotError> {
        let p = path.as_ref();
        let is_xml = p
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("xml") || e.eq_ignore_ascii_case("mjcf"));
        if is_xml {
            Self::from_mjcf_file(p, options)
        } else {
            Self::from_urdf_file(p, options)
        }
    }

    /// Loads an MJCF (MuJoCo XML) file: bodies, hinge and slide joints, a free joint as
    /// the floating base, default classes, includes, inertials (or geom-derived ones),
    /// geoms as collision elements, actuator torque limits, sites as frames, keyframes as
    /// reference postures. What is left out is listed in [`Model::warnings`].
    pub fn from_mjcf_file(
        path: impl AsRef<Path>,
        options: &LoadOptions,
    ) -> Result<Model, RobotError> {
        let mut m = crate::mjcf::load_file(path.as_ref(), options)?;
        if let Some(srdf) = &options.srdf_xml {
            m.apply_srdf(&Srdf::parse(srdf)?)?;
        }
        Ok(m)
    }

    /// Loads MJCF text (includes and meshes resolved against `dir`).
    pub fn from_mjcf_str(
        xml: &str,
        dir: impl AsRef<Path>,
        options: &LoadOptions,
    ) -> Result<Model, RobotError> {
        let dir = dir.as_ref();
        let mut m = crate::mjcf::load_str(xml, &dir.join("(text)"), dir, options)?;
        if let Some(srdf) = &options.srdf_xml {
            m.apply_srdf(&Srdf::parse(srdf)?)?;
        }
        Ok(m)
    }

    /// Loads a URDF file (see [`LoadOptions`]).
    pub fn from_urdf_file(
        path: impl AsRef<Path>,
        options: &LoadOptions,
    ) -> Result<Model, RobotError> {
        let p = path.as_ref();
        let text = read_text(p)?;
        let mut opts = options.clone();
        if opts.mesh_root.is_none() {
            let dir = p
                .canonicalize()
                .ok()
                .and_then(|c| c.parent().map(Path::to_path_buf))
                .or_else(|| p.parent().map(Path::to_path_buf))
                .unwrap_or_else(|| PathBuf::from("."));
            let roots: Vec<PathBuf> = dir.ancestors().map(Path::to_path_buf).collect();
            return Self::build(&text, &opts, roots);
        }
        let root = opts.mesh_root.take().unwrap_or_default();
        Self::build(&text, &opts, vec![root])
    }

    /// Loads a URDF from text; meshes are resolved against `options.mesh_root` (or the
    /// current directory).
    pub fn from_urdf_str(xml: &str, options: &LoadOptions) -> Result<Model, RobotError> {
        let roots = vec![options
            .mesh_root
            .clone()
            .unwrap_or_else(|| PathBuf::from("."))];
        Self::build(xml, options, roots)
    }

    fn build(
        xml: &str,
        options: &LoadOptions,
        mesh_roots: Vec<PathBuf>,
    ) -> Result<Model, RobotError> {
        check_finite("gravity", options.gravity.as_slice())?;
        // The flat scan runs first: the recursive parser below would overflow the stack
        // on a deeply nested document.
        let tags = crate::xml::tags(xml).map_err(RobotError::MalformedUrdf)?;
        crate::xml::check_nesting(&tags).map_err(RobotError::MalformedUrdf)?;
        let without_limit = crate::urdf::joints_without_limit(&tags);
        let robot =
            urdf_rs::read_from_string(xml).map_err(|e| RobotError::MalformedUrdf(e.to_string()))?;
        let mut m = crate::urdf::build_model(
            &robot,
            options.root,
            options.gravity,
            mesh_roots,
            &without_limit,
        )?;
        m.collision_meshes = options.collision_meshes;
        m.apply_collision_source(options.collision_source);
        if let Some(srdf) = &options.srdf_xml {
            let s = Srdf::parse(srdf)?;
            m.apply_srdf(&s)?;
        }
        Ok(m)
    }

    /// Uses the visual elements as collision geometry under [`CollisionSource::Visual`].
    pub(crate) fn apply_collision_source(&mut self, source: CollisionSource) {
        if source == CollisionSource::Visual {
            for l in &mut self.links {
                if !l.visuals.is_empty() {
                    l.collisions = l.visuals.clone();
                }
            }
        }
    }

    /// This model with an SRDF applied (see [`LoadOptions::srdf_xml`]).
    pub fn with_srdf(mut self, srdf_xml: &str) -> Result<Model, RobotError> {
        let s = Srdf::parse(srdf_xml)?;
        self.apply_srdf(&s)?;
        Ok(self)
    }

    /// Applies an SRDF: disabled collision pairs and named postures. An SRDF is often
    /// shared by a family of models (full / reduced), so pairs and joints naming what this
    /// model lacks are skipped with a warning ([`Model::warnings`]); an SRDF naming no link
    /// and no joint of the model (one for another robot) is an error, and so is a
    /// group-state value outside its joint's limits.
    pub(crate) fn apply_srdf(&mut self, s: &Srdf) -> Result<(), RobotError> {
        let mut known = 0usize;
        let mut unknown_links = std::collections::BTreeSet::new();
        for (a, b) in &s.disabled {
            match (self.link_by_name.get(a), self.link_by_name.get(b)) {
                (Some(&i), Some(&j)) => {
                    known += 1;
                    if i != j {
                        self.disabled_pairs.push((i.min(j), i.max(j)));
                    }
                }
                (ia, ib) => {
                    known += usize::from(ia.is_some() || ib.is_some());
                    for (n, i) in [(a, ia), (b, ib)] {
                        if i.is_none() {
                            unknown_links.insert(n.clone());
                        }
                    }
                }
            }
        }
        self.disabled_pairs.sort_unstable();
        self.disabled_pairs.dedup();
        let mut unknown_joints = std::collections::BTreeSet::new();
        for (name, values) in &s.states {
            let mut x = self.neutral_configuration();
            let off = self.base_repr();
            let mut any = false;
            for (j, v) in values {
                let Some(&k) = self.joint_by_name.get(j) else {
                    unknown_joints.insert(j.clone());
                    continue;
                };
                let info = &self.joints[k];
                if *v < info.lower || *v > info.upper {
                    return Err(RobotError::InvalidValue {
                        field: format!(
                            "SRDF group_state `{name}`: joint `{j}` (limits [{}, {}])",
                            info.lower, info.upper
                        ),
                        value: v.to_string(),
                    });
                }
                x[off + k] = *v;
                any = true;
                known += 1;
            }
            if any {
                self.postures.retain(|(n, _)| n != name);
                self.postures.push((name.clone(), x));
            }
        }
        let named = s.disabled.len() + s.states.iter().map(|(_, v)| v.len()).sum::<usize>();
        if named > 0 && known == 0 {
            return Err(RobotError::MalformedSrdf(format!(
                "the SRDF (robot `{}`) names no link and no joint of robot `{}`: is it for another robot?",
                s.robot_name, self.name
            )));
        }
        let list = |set: &std::collections::BTreeSet<String>| {
            let v: Vec<&str> = set.iter().map(String::as_str).take(8).collect();
            let more = set.len().saturating_sub(8);
            if more > 0 {
                format!("{} and {more} more", v.join(", "))
            } else {
                v.join(", ")
            }
        };
        if !unknown_links.is_empty() {
            self.warnings.push(format!(
                "SRDF: {} link name(s) of <disable_collisions> not in robot `{}`, pairs skipped: {}",
                unknown_links.len(),
                self.name,
                list(&unknown_links)
            ));
        }
        if !unknown_joints.is_empty() {
            self.warnings.push(format!(
                "SRDF: {} joint name(s) of <group_state> not in robot `{}`, values skipped: {}",
                unknown_joints.len(),
                self.name,
                list(&unknown_joints)
            ));
        }
        Ok(())
    }

    /// Warnings collected while loading (SRDF entries naming what the model lacks).
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    /// How collision meshes that cannot be used are treated (from [`LoadOptions`]).
    pub fn collision_meshes(&self) -> CollisionMeshes {
        self.collision_meshes
    }

    /// Robot name from the URDF.
    pub fn name(&self) -> &str {
        &self.name
    }
    /// Free-flyer or fixed base.
    pub fn root_kind(&self) -> RootKind {
        self.root
    }
    /// True for a free-flyer root.
    pub fn is_free_flyer(&self) -> bool {
        self.root == RootKind::FreeFlyer
    }
    /// Gravity acceleration (world).
    pub fn gravity(&self) -> Vector3<f64> {
        self.gravity
    }
    /// A copy of the model with another gravity vector.
    pub fn with_gravity(&self, g: Vector3<f64>) -> Result<Model, RobotError> {
        check_finite("gravity", g.as_slice())?;
        let mut m = self.clone();
        m.gravity = g;
        Ok(m)
    }
    /// Number of movable joints (= number of joint coordinates).
    pub fn nq(&self) -> usize {
        self.joints.len()
    }
    /// Number of ball joints.
    pub fn ball_count(&self) -> usize {
        self.balls.len()
    }
    /// Number of tangent coordinates: 6 + nq + 3 nb (free-flyer) or nq + 3 nb.
    pub fn nv(&self) -> usize {
        self.base_nv() + self.joints.len() + 3 * self.balls.len()
    }
    /// Number of configuration numbers: 12 + nq + 9 nb (free-flyer) or nq + 9 nb.
    pub fn repr_size(&self) -> usize {
        self.base_repr() + self.joints.len() + 9 * self.balls.len()
    }
    /// 6 for a free-flyer, else 0: the offset of joint columns in tangent vectors.
    pub fn base_nv(&self) -> usize {
        if self.is_free_flyer() {
            6
        } else {
            0
        }
    }
    /// 12 for a free-flyer, else 0: the offset of joint values in configurations.
    pub fn base_repr(&self) -> usize {
        if self.is_free_flyer() {
            12
        } else {
            0
        }
    }
    /// Number of nodes (moving bodies, root included).
    pub fn node_count(&self) -> usize {
        self.parent.len()
    }
    /// The configuration manifold R^3 × SO(3) × R^nq × SO(3)^nb (free-flyer), or
    /// R^nq × SO(3)^nb.
    pub fn configuration_manifold(&self) -> ManifoldRef {
        self.manifold.clone()
    }
    /// Movable one-number joints, in configuration order.
    pub fn joints(&self) -> &[JointInfo] {
        &self.joints
    }
    /// Ball joints, in configuration order (after the one-number joints).
    pub fn ball_joints(&self) -> &[BallJointInfo] {
        &self.balls
    }
    /// Index of a ball joint by name.
    pub fn ball_index(&self, name: &str) -> Result<usize, RobotError> {
        self.ball_by_name
            .get(name)
            .copied()
            .ok_or_else(|| RobotError::UnknownJoint(name.to_string()))
    }
    /// Position of ball joint `b`'s rotation (9 numbers, column-major) in a
    /// configuration vector.
    pub fn ball_repr_index(&self, b: usize) -> usize {
        self.base_repr() + self.joints.len() + 9 * b
    }
    /// First of ball joint `b`'s three columns in a tangent vector.
    pub fn ball_tangent_index(&self, b: usize) -> usize {
        self.base_nv() + self.joints.len() + 3 * b
    }
    /// The rotation of ball joint `b` in configuration `x`.
    pub fn ball_rotation(&self, x: &[f64], b: usize) -> Matrix3<f64> {
        let o = self.ball_repr_index(b);
        Matrix3::from_column_slice(&x[o..o + 9])
    }
    /// Sets the rotation of ball joint `b` in configuration `x`.
    pub fn set_ball_rotation(&self, x: &mut [f64], b: usize, r: &Matrix3<f64>) {
        let o = self.ball_repr_index(b);
        x[o..o + 9].copy_from_slice(r.as_slice());
    }
    /// The joint moving `node`.
    pub fn node_joint(&self, node: usize) -> NodeJoint {
        self.node_joint[node]
    }
    /// The tangent columns of a node's joint: one for a one-number joint, three for a
    /// ball joint, the base columns (or none) for node 0.
    pub fn node_columns(&self, node: usize) -> std::ops::Range<usize> {
        let c = self.node_col[node];
        c..c + match self.node_joint[node] {
            NodeJoint::Root => self.base_nv(),
            NodeJoint::Scalar(_) => 1,
            NodeJoint::Ball(_) => 3,
        }
    }
    /// Per-torque-row limits on the joint part of the generalized forces (nv − base
    /// numbers: the one-number joints' effort limits, then three per ball joint).
    pub fn torque_limits(&self) -> Vec<f64> {
        let mut out = self.effort_limits();
        for b in &self.balls {
            out.extend(b.effort);
        }
        out
    }
    /// Fixed joints (merged).
    pub fn fixed_joints(&self) -> &[FixedJointInfo] {
        &self.fixed_joints
    }
    /// All URDF links.
    pub fn links(&self) -> &[LinkInfo] {
        &self.links
    }
    /// Index of a movable joint by name (its position among the joint values).
    pub fn joint_index(&self, name: &str) -> Result<usize, RobotError> {
        self.joint_by_name
            .get(name)
            .copied()
            .ok_or_else(|| RobotError::UnknownJoint(name.to_string()))
    }
    /// Index of a link by name.
    pub fn link_index(&self, name: &str) -> Result<usize, RobotError> {
        self.link_by_name
            .get(name)
            .copied()
            .ok_or_else(|| RobotError::UnknownLink(name.to_string()))
    }
    /// Position of joint `j` in a configuration vector (`base_repr() + j`).
    pub fn joint_repr_index(&self, j: usize) -> usize {
        self.base_repr() + j
    }
    /// Position of joint `j` in a tangent vector (`base_nv() + j`).
    pub fn joint_tangent_index(&self, j: usize) -> usize {
        self.base_nv() + j
    }
    /// Total mass (kg).
    pub fn total_mass(&self) -> f64 {
        self.subtree_mass[0]
    }
    /// Link pairs disabled for self-collision by the SRDF (sorted, i < j).
    pub fn disabled_collision_pairs(&self) -> &[(usize, usize)] {
        &self.disabled_pairs
    }
    /// True when two links are attached to the same node or to nodes joined by one joint
    /// (or, in MJCF, by the joints of one body).
    pub fn links_adjacent(&self, a: usize, b: usize) -> bool {
        let (na, nb) = (self.links[a].node, self.links[b].node);
        na == nb || (na > 0 && self.body_parent[na] == nb) || (nb > 0 && self.body_parent[nb] == na)
    }
    /// Named reference postures from the SRDF (e.g. "half_sitting"), as configurations
    /// (base at the identity).
    pub fn reference_postures(&self) -> impl Iterator<Item = (&str, &[f64])> {
        self.postures
            .iter()
            .map(|(n, x)| (n.as_str(), x.as_slice()))
    }
    /// A named reference posture.
    pub fn reference_posture(&self, name: &str) -> Option<&[f64]> {
        self.postures
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, x)| x.as_slice())
    }
    /// The neutral configuration: base at the identity, joints at 0 clamped into their limits.
    pub fn neutral_configuration(&self) -> Vec<f64> {
        let mut x = vec![0.0; self.repr_size()];
        if self.is_free_flyer() {
            x[3] = 1.0;
            x[7] = 1.0;
            x[11] = 1.0;
        }
        let off = self.base_repr();
        for (j, info) in self.joints.iter().enumerate() {
            x[off + j] = 0.0f64.clamp(info.lower.min(info.upper), info.upper.max(info.lower));
        }
        for b in 0..self.balls.len() {
            self.set_ball_rotation(&mut x, b, &Matrix3::identity());
        }
        x
    }
    /// Lower and upper joint limits, in joint order.
    pub fn joint_limits(&self) -> (Vec<f64>, Vec<f64>) {
        (
            self.joints.iter().map(|j| j.lower).collect(),
            self.joints.iter().map(|j| j.upper).collect(),
        )
    }
    /// Effort limits, in joint order.
    pub fn effort_limits(&self) -> Vec<f64> {
        self.joints.iter().map(|j| j.effort).collect()
    }
    /// Node of movable joint `j`.
    pub fn joint_node(&self, j: usize) -> usize {
        self.joint_nodes[j]
    }
    /// Parent node of a node (node 0 has none).
    pub fn node_parent(&self, node: usize) -> Option<usize> {
        (node > 0).then(|| self.parent[node])
    }
    /// End (exclusive) of the contiguous subtree range of `node`.
    pub fn subtree_end(&self, node: usize) -> usize {
        self.subtree_end[node]
    }
    /// First tangent column of a node's joint (None for the root).
    pub fn node_column(&self, node: usize) -> Option<usize> {
        (node > 0).then(|| self.node_col[node])
    }
    /// Mass, centre of mass (node frame) and inertia about the centre of mass (node
    /// axes) of a node: all links rigidly attached to it merged.
    pub fn node_inertial(&self, node: usize) -> (f64, Vector3<f64>, Matrix3<f64>) {
        (
            self.node_mass[node],
            self.node_com[node],
            self.node_inertia[node],
        )
    }
    /// Mass of the subtree rooted at `node`.
    pub fn subtree_mass(&self, node: usize) -> f64 {
        self.subtree_mass[node]
    }
    /// Candidate directories for resolving mesh paths.
    pub fn mesh_roots(&self) -> &[PathBuf] {
        &self.mesh_roots
    }

    /// Builds a configuration from a base placement (translation, unit quaternion
    /// w, x, y, z; ignored for a fixed base) and named joint values; joints not named
    /// keep their neutral value.
    pub fn configuration_from_named(
        &self,
        translation: [f64; 3],
        rotation_wxyz: [f64; 4],
        joints: &[(String, f64)],
    ) -> Result<Vec<f64>, RobotError> {
        check_finite("base translation", &translation)?;
        check_finite("base rotation", &rotation_wxyz)?;
        let mut x = self.neutral_configuration();
        if self.is_free_flyer() {
            let n = rotation_wxyz.iter().map(|a| a * a).sum::<f64>().sqrt();
            if !(n.is_finite() && n >= 1e-9) {
                return Err(RobotError::InvalidValue {
                    field: "base rotation_wxyz".into(),
                    value: format!(
                        "{rotation_wxyz:?} ({} quaternion)",
                        if n.is_finite() { "zero" } else { "overflowing" }
                    ),
                });
            }
            x[..3].copy_from_slice(&translation);
            let r = quat_wxyz_to_matrix(rotation_wxyz);
            x[3..12].copy_from_slice(r.as_slice());
        }
        let off = self.base_repr();
        for (name, v) in joints {
            if !v.is_finite() {
                return Err(RobotError::InvalidValue {
                    field: format!("joint `{name}`"),
                    value: v.to_string(),
                });
            }
            let j = self.joint_index(name)?;
            x[off + j] = *v;
        }
        Ok(x)
    }

    /// Checks a configuration's size and finiteness.
    pub fn check_configuration(&self, x: &[f64]) -> Result<(), RobotError> {
        check_len("configuration", self.repr_size(), x.len())?;
        check_finite("configuration", x)
    }

    /// Resolves a mesh URI against the model's mesh roots.
    pub fn resolve_mesh(&self, link: &str, uri: &str) -> Result<PathBuf, RobotError> {
        let mut tried = Vec::new();
        let (pkg, rest) = if let Some(s) = uri.strip_prefix("package://") {
            match s.split_once('/') {
                Some((p, r)) => (Some(p), r),
                None => (None, s),
            }
        } else if let Some(s) = uri.strip_prefix("file://") {
            (None, s)
        } else {
            (None, uri)
        };
        let direct = Path::new(rest);
        if direct.is_absolute() {
            if direct.exists() {
                return Ok(direct.to_path_buf());
            }
            tried.push(direct.display().to_string());
        } else {
            for root in &self.mesh_roots {
                let mut cands = vec![root.join(rest)];
                if let Some(p) = pkg {
                    cands.push(root.join(p).join(rest));
                }
                for c in cands {
                    if c.exists() {
                        return Ok(c);
                    }
                    tried.push(c.display().to_string());
                }
            }
        }
        Err(RobotError::MissingMesh {
            link: link.to_string(),
            uri: uri.to_string(),
            resolved: if tried.is_empty() {
                "nothing".into()
            } else {
                tried.join(", ")
            },
        })
    }

    /// Wraps the model in an `Arc`.
    pub fn into_shared(self) -> Arc<Model> {
        Arc::new(self)
    }

    /// The model of a kinematic tree (nodes in depth-first pre-order): subtree ranges,
    /// and each node's links merged into one mass, centre of mass and inertia.
    pub(crate) fn assemble(t: TreeParts) -> Model {
        let n = t.parent.len();
        let mut subtree_end: Vec<usize> = (1..=n).collect();
        for i in (1..n).rev() {
            let p = t.parent[i];
            subtree_end[p] = subtree_end[p].max(subtree_end[i]);
        }
        let mut node_mass = vec![0.0; n];
        let mut first = vec![Vector3::zeros(); n];
        for l in &t.links {
            node_mass[l.node] += l.inertial.mass;
            first[l.node] += l.inertial.mass * (l.translation + l.rotation * l.inertial.com);
        }
        let node_com: Vec<Vector3<f64>> = (0..n)
            .map(|i| {
                if node_mass[i] > 0.0 {
                    first[i] / node_mass[i]
                } else {
                    Vector3::zeros()
                }
            })
            .collect();
        let mut node_inertia = vec![Matrix3::zeros(); n];
        for l in &t.links {
            let c = l.translation + l.rotation * l.inertial.com;
            let d = c - node_com[l.node];
            let m = l.inertial.mass;
            node_inertia[l.node] += l.rotation * l.inertial.inertia * l.rotation.transpose()
                + m * (Matrix3::identity() * d.norm_squared() - d * d.transpose());
        }
        let link_by_name = t
            .links
            .iter()
            .enumerate()
            .map(|(i, l)| (l.name.clone(), i))
            .collect();
        let joint_by_name = t
            .joints
            .iter()
            .enumerate()
            .map(|(i, j)| (j.name.clone(), i))
            .collect();
        let ball_by_name = t
            .balls
            .iter()
            .enumerate()
            .map(|(i, j)| (j.name.clone(), i))
            .collect();
        let mut m = Model {
            name: t.name,
            root: t.root,
            gravity: t.gravity,
            parent: t.parent,
            place_rot: t.place_rot,
            place_trans: t.place_trans,
            subtree_end,
            node_mass,
            node_com,
            node_inertia,
            subtree_mass: Vec::new(),
            joints: t.joints,
            balls: t.balls,
            node_joint: t.node_joint,
            node_col: Vec::new(),
            joint_nodes: Vec::new(),
            fixed_joints: t.fixed_joints,
            links: t.links,
            link_by_name,
            joint_by_name,
            ball_by_name,
            disabled_pairs: Vec::new(),
            postures: Vec::new(),
            mesh_roots: t.mesh_roots,
            manifold: make::real(0),
            warnings: Vec::new(),
            collision_meshes: Default::default(),
            body_parent: t.body_parent,
        };
        m.finish();
        m
    }

    pub(crate) fn finish(&mut self) {
        let n = self.parent.len();
        self.subtree_mass = self.node_mass.clone();
        for i in (1..n).rev() {
            let p = self.parent[i];
            self.subtree_mass[p] += self.subtree_mass[i];
        }
        let (b, nq) = (self.base_nv(), self.joints.len());
        self.joint_nodes = vec![0; nq];
        self.node_col = vec![0; n];
        for (i, nj) in self.node_joint.iter().enumerate() {
            match *nj {
                NodeJoint::Root => {}
                NodeJoint::Scalar(j) => {
                    self.joint_nodes[j] = i;
                    self.node_col[i] = b + j;
                }
                NodeJoint::Ball(k) => self.node_col[i] = b + nq + 3 * k,
            }
        }
        let mut parts = Vec::new();
        if self.root == RootKind::FreeFlyer {
            parts.extend([make::real(3), make::so3()]);
        }
        if nq > 0 || parts.is_empty() {
            parts.push(make::real(nq));
        }
        parts.extend((0..self.balls.len()).map(|_| make::so3()));
        self.manifold = if parts.len() == 1 {
            parts.remove(0)
        } else {
            make::product(parts)
        };
    }
}
