//! What a contact relates: two frames, each attached to an entity of the scene.
//!
//! A contact (paper Sec. III) is a relation between a frame on one entity and a frame on
//! another: a robot link's sole frame and a surface frame of the environment, a gripper
//! frame and a fixed world placement. [`FrameRef`] names such a frame independently of
//! the problem's variables; [`crate::features::FeatureGraph::frame`] turns it into a
//! frame of the geometric layer (`postura_expr::Frame`), whose pose depends on the
//! entity's variables (none for the environment, the configuration for a robot link).
//!
//! New kinds of entities add variants to [`Entity`] and one arm to
//! `FeatureGraph::frame`; the contact features are written between frames and do not
//! change:
//! - a free object ([`Entity::Object`], its pose a variable on R^3 × SO(3)): a child of
//!   the World frame whose pose is that variable ([`crate::objects`]);
//! - a point moving on a surface ([`Entity::SurfacePoint`]: a contact-location variable
//!   u_S on R², S² or R, with the frame F(u_S) of the surface at u_S): a child frame
//!   whose pose is an expression of u_S ([`crate::surfaces`]);
//! - a link of another robot: the existing [`Entity::Link`] with its robot index.

use crate::problem::{ContactGeometry, ContactSpec, EnvShape, PostureError, PostureSpec};
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};

/// The entity a frame is attached to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Entity {
    /// The environment: the World frame, fixed.
    World,
    /// A link of a robot of the problem (its pose from the robot's kinematics).
    Link {
        /// Robot index in [`PostureSpec::robots`].
        robot: usize,
        /// Link index in the robot's model.
        link: usize,
    },
    /// A free object of the environment: its frame at its placement variable.
    Object {
        /// Index in [`PostureSpec::environment`].
        object: usize,
    },
    /// The point of a surface contact: the frame F(u) at its location variable u on the
    /// surface (Sec. V-A, eq. 26).
    SurfacePoint {
        /// Contact index in [`PostureSpec::contacts`].
        contact: usize,
    },
}

/// A frame fixed on an entity: `offset` is its pose in the entity's frame.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameRef {
    /// The entity carrying the frame.
    pub entity: Entity,
    /// The frame's pose in the entity's frame (maps frame coordinates to entity ones).
    pub offset: Isometry3<f64>,
}

impl FrameRef {
    /// A frame on a robot link at `(rotation, origin)` in the link frame.
    pub fn on_link(robot: usize, link: usize, frame: &(Matrix3<f64>, Vector3<f64>)) -> Self {
        Self {
            entity: Entity::Link { robot, link },
            offset: isometry(&frame.0, &frame.1),
        }
    }
    /// A frame fixed in the world at `(rotation, origin)`.
    pub fn in_world(rotation: &Matrix3<f64>, origin: &Vector3<f64>) -> Self {
        Self {
            entity: Entity::World,
            offset: isometry(rotation, origin),
        }
    }
}

/// The isometry of a rotation matrix (re-orthonormalized) and a translation.
pub fn isometry(r: &Matrix3<f64>, t: &Vector3<f64>) -> Isometry3<f64> {
    let rot = Rotation3::from_matrix_eps(r, 1e-12, 50, Rotation3::identity());
    Isometry3::from_parts(
        Translation3::from(*t),
        UnitQuaternion::from_rotation_matrix(&rot),
    )
}

/// The two frames a contact relates: the robot's contact frame (on its link) and the
/// environment frame it is placed against — the surface frame (x, y in the surface, z
/// its normal) for planar and point contacts, the target placement (identity rotation
/// when only the position is fixed) for a fixed contact.
pub fn contact_frames(
    spec: &PostureSpec,
    c: &ContactSpec,
) -> Result<(FrameRef, FrameRef), PostureError> {
    let robot_side = FrameRef::on_link(c.robot, c.link, &c.frame);
    let other = match &c.geometry {
        ContactGeometry::Planar { surface } | ContactGeometry::PointOnPlane { surface } => {
            match spec.environment.get(*surface).map(|o| &o.shape) {
                Some(EnvShape::Plane(p)) => {
                    let r = Matrix3::from_columns(&[p.u, p.v, p.normal]);
                    FrameRef::in_world(&r, &p.origin)
                }
                _ => {
                    return Err(crate::problem::invalid(
                        format!("contact '{}'", c.name),
                        format!("surface index {surface} is not a plane"),
                    ))
                }
            }
        }
        ContactGeometry::Fixed { position, rotation } => {
            FrameRef::in_world(&rotation.unwrap_or_else(Matrix3::identity), position)
        }
        ContactGeometry::OnRobot {
            robot,
            link,
            frame,
            slide: None,
            ..
        } => FrameRef::on_link(*robot, *link, frame),
        ContactGeometry::OnSurface { .. } | ContactGeometry::OnRobot { .. } => {
            let contact = spec
                .contacts
                .iter()
                .position(|x| std::ptr::eq(x, c) || x.name == c.name)
                .ok_or_else(|| {
                    crate::problem::invalid(
                        format!("contact '{}'", c.name),
                        "not a contact of the problem",
                    )
                })?;
            FrameRef {
                entity: Entity::SurfacePoint { contact },
                offset: Isometry3::identity(),
            }
        }
    };
    Ok((robot_side, other))
}
