//! The per-robot evaluation cache shared by all the robot-layer evaluations of one robot.
//!
//! The SQP solver evaluates every cost and constraint at the same iterate one after the
//! other. The expression graph evaluates each link-frame and CoM node once per iterate
//! ([`crate::features`]); those nodes and the robot-layer functions (statics, torque
//! cost, collisions) hold the same [`SharedRobot`] so that forward kinematics (and the
//! joint Jacobians, computed lazily by `postura-robot`) run once per iterate for all of
//! them.

use nalgebra::{Matrix3, Vector3};
use postura_robot::{Data, Model, RobotError};
use postura_sqp::Args;
use std::sync::{Arc, Mutex, MutexGuard};

/// A robot model with its evaluation scratch and the last configuration evaluated.
#[derive(Debug)]
pub struct RobotState {
    /// The model (shared, immutable).
    pub model: Arc<Model>,
    /// Scratch for kinematics and statics.
    pub data: Data,
    /// Last configuration passed to forward kinematics.
    x: Vec<f64>,
    /// Whether `data` holds the kinematics of `x`.
    valid: bool,
}

/// The cache shared by the functions of one robot.
pub type SharedRobot = Arc<Mutex<RobotState>>;

/// Creates the shared cache of a robot.
pub fn shared_robot(model: Arc<Model>) -> SharedRobot {
    let data = Data::new(&model);
    let n = model.repr_size();
    Arc::new(Mutex::new(RobotState {
        model,
        data,
        x: vec![f64::NAN; n],
        valid: false,
    }))
}

/// Locks the cache (a poisoned lock is recovered: the state is rebuilt on next use).
pub fn lock(robot: &SharedRobot) -> MutexGuard<'_, RobotState> {
    match robot.lock() {
        Ok(g) => g,
        Err(e) => {
            let mut g = e.into_inner();
            g.valid = false;
            g
        }
    }
}

/// Number of function arguments that make up a robot's configuration: translation
/// R^3 and rotation SO(3) for a free-flyer, the joints R^nq, then one SO(3) per ball
/// joint.
pub fn robot_arg_count(model: &Model) -> usize {
    let base = if model.is_free_flyer() { 2 } else { 0 };
    base + 1 + model.ball_count()
}

impl RobotState {
    /// Makes `data` hold the forward kinematics of the configuration given by the first
    /// [`robot_arg_count`] arguments; recomputes only when the configuration changed.
    pub fn update(&mut self, args: &Args<'_>) -> Result<(), RobotError> {
        self.update_from(args, 0)
    }

    /// Like [`RobotState::update`], with the configuration in the arguments from index
    /// `first` on (a function of several robots).
    pub fn update_from(&mut self, args: &Args<'_>, first: usize) -> Result<(), RobotError> {
        let k = robot_arg_count(&self.model);
        let mut same = self.valid;
        if same {
            let mut off = 0;
            for i in 0..k {
                let a = args.get(first + i);
                if a != &self.x[off..off + a.len()] {
                    same = false;
                    break;
                }
                off += a.len();
            }
        }
        if same {
            return Ok(());
        }
        let mut off = 0;
        for i in 0..k {
            let a = args.get(first + i);
            if off + a.len() > self.x.len() {
                return Err(RobotError::InvalidValue {
                    field: "configuration".into(),
                    value: format!(
                        "{} numbers or more, expected {}",
                        off + a.len(),
                        self.x.len()
                    ),
                });
            }
            self.x[off..off + a.len()].copy_from_slice(a);
            off += a.len();
        }
        self.valid = false;
        self.model.forward_kinematics(&mut self.data, &self.x)?;
        self.valid = true;
        Ok(())
    }

    /// World placement (rotation, origin) of a frame fixed on `link` at `(rot, pos)` in
    /// the link frame.
    pub fn frame(
        &self,
        link: usize,
        rot: &Matrix3<f64>,
        pos: &Vector3<f64>,
    ) -> (Matrix3<f64>, Vector3<f64>) {
        let (r, p) = self.model.link_placement(&self.data, link);
        (r * rot, p + r * pos)
    }
}
