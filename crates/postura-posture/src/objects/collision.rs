//! The collision functions of free objects (eq. 5): the distances of a free object's
//! convex solid to a robot's shapes and to the fixed obstacles, differentiated through the
//! witness points in the object's tangent coordinates (dt, ω), R ⊕ ω = R·exp([ω]×).

use crate::state::{lock, RobotState, SharedRobot};
use nalgebra::{DMatrixViewMut, Matrix3, Vector3};
use postura_robot::{shape_distance, CollisionModel, ConvexShape, WorldShape};
use postura_sqp::{Args, Function, JacobianSpace};
use std::sync::Arc;

/// Writes the distance gradient of a witness point `p` of the object (unit normal `n`
/// pointing away from the object, sign `s`) in the object's columns (dt, ω):
/// `s (n, Rᵀ((p − t) × n))`.
fn object_columns(
    row: &mut DMatrixViewMut<'_, f64>,
    r: usize,
    col: usize,
    pose: (&Matrix3<f64>, &Vector3<f64>),
    p: &Vector3<f64>,
    n: &Vector3<f64>,
    s: f64,
) {
    let w = pose.0.transpose() * (p - pose.1).cross(n);
    for k in 0..3 {
        row[(r, col + k)] = s * n[k];
        row[(r, col + 3 + k)] = s * w[k];
    }
}

/// Distances (eq. 5) between a robot's collision shapes and a free object's solid: one
/// row per robot shape; arguments: the robot's variables, then the object's t and R.
pub struct ObjectRobotCollision {
    robot: SharedRobot,
    collision: Arc<CollisionModel>,
    shapes: Vec<usize>,
    solid: ConvexShape,
    grad: Vec<f64>,
}

impl ObjectRobotCollision {
    /// Rows: one per robot shape index in `shapes`; `solid` in the object's frame.
    pub fn new(
        robot: SharedRobot,
        collision: Arc<CollisionModel>,
        shapes: Vec<usize>,
        solid: ConvexShape,
    ) -> Self {
        let nv = lock(&robot).model.nv();
        Self {
            robot,
            collision,
            shapes,
            solid,
            grad: vec![0.0; nv],
        }
    }
}

impl Function for ObjectRobotCollision {
    fn name(&self) -> &str {
        "object collision"
    }
    fn output_size(&self) -> usize {
        self.shapes.len()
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
        let k = crate::state::robot_arg_count(&st.model);
        if st.update(&args).is_err() || args.len() != k + 2 {
            return crate::functions::fail(value, jac);
        }
        let t = Vector3::from_column_slice(args.get(k));
        let r = Matrix3::from_column_slice(args.get(k + 1));
        let RobotState { model, data, .. } = &mut *st;
        let nv = model.nv();
        let object = WorldShape {
            shape: self.solid.clone(),
            rotation: r,
            translation: t,
        };
        for (row, &si) in self.shapes.iter().enumerate() {
            let d = match self.collision.distance_to_world(model, data, si, &object) {
                Ok(d) => d,
                Err(_) => {
                    value[row] = f64::NAN;
                    continue;
                }
            };
            value[row] = d.distance;
            let Some(j) = jac.as_mut() else { continue };
            if self
                .collision
                .distance_gradient(model, data, &d, si, None, &mut self.grad)
                .is_ok()
            {
                j.view_mut((row, 0), (1, self.grad.len()))
                    .copy_from_slice(&self.grad);
            }
            // The object is shape b: moving it along the normal (a to b) increases d.
            object_columns(j, row, nv, (&r, &t), &d.point_b, &d.normal, 1.0);
        }
    }
}

/// An obstacle of the fixed environment for [`ObjectEnvironmentCollision`].
#[derive(Debug, Clone)]
pub enum ObjectObstacle {
    /// The half-space behind a plane.
    Plane(crate::functions::Plane),
    /// A convex solid.
    Solid(WorldShape),
}

/// Distances (eq. 5) between a free object's solid and fixed obstacles: one row per
/// obstacle; arguments: the object's t and R.
pub struct ObjectEnvironmentCollision {
    solid: ConvexShape,
    obstacles: Vec<ObjectObstacle>,
}

impl ObjectEnvironmentCollision {
    /// Rows: one per obstacle; `solid` in the object's frame.
    pub fn new(solid: ConvexShape, obstacles: Vec<ObjectObstacle>) -> Self {
        Self { solid, obstacles }
    }
}

impl Function for ObjectEnvironmentCollision {
    fn name(&self) -> &str {
        "object environment collision"
    }
    fn output_size(&self) -> usize {
        self.obstacles.len()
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
        let t = Vector3::from_column_slice(args.get(0));
        let r = Matrix3::from_column_slice(args.get(1));
        for (row, obs) in self.obstacles.iter().enumerate() {
            match obs {
                ObjectObstacle::Plane(pl) => {
                    let (pw, v) = crate::functions::support_below(&self.solid, &r, &t, &pl.normal);
                    value[row] = v - pl.normal.dot(&pl.origin);
                    if let Some(j) = jac.as_mut() {
                        // The support point as a point of the object (a sphere's lies a
                        // radius below its centre along the fixed normal).
                        let radius = match &self.solid {
                            ConvexShape::Sphere { radius, .. }
                            | ConvexShape::Capsule { radius, .. } => *radius,
                            _ => 0.0,
                        };
                        let p = pw + pl.normal * radius;
                        object_columns(j, row, 0, (&r, &t), &p, &pl.normal, 1.0);
                    }
                }
                ObjectObstacle::Solid(w) => {
                    match shape_distance(&self.solid, &r, &t, &w.shape, &w.rotation, &w.translation)
                    {
                        Ok(d) => {
                            value[row] = d.distance;
                            if let Some(j) = jac.as_mut() {
                                // The object is shape a: moving it along the normal (a to
                                // b) decreases d.
                                object_columns(j, row, 0, (&r, &t), &d.point_a, &d.normal, -1.0);
                            }
                        }
                        Err(_) => value[row] = f64::NAN,
                    }
                }
            }
        }
    }
}
