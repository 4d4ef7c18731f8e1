//! The serde image of a scenario file: one struct per table, unknown keys refused.
//! Absent keys are `None` (or their serde default); the defaults and checks that need
//! more than the key itself are applied by the section parsers.

use serde::Deserialize;
use std::collections::BTreeMap;
use toml::Spanned;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct FileToml {
    pub(super) gravity: Option<[f64; 3]>,
    #[serde(default)]
    pub(super) solver: SolverToml,
    #[serde(default)]
    pub(super) robot: Vec<RobotToml>,
    #[serde(default)]
    pub(super) object: Vec<ObjectToml>,
    #[serde(default)]
    pub(super) contact: Vec<ContactToml>,
    #[serde(default)]
    pub(super) task: Vec<TaskToml>,
    #[serde(default)]
    pub(super) cost: Vec<CostToml>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct SolverToml {
    pub(super) max_iterations: Option<usize>,
    pub(super) max_restoration_iterations: Option<usize>,
    pub(super) restoration_stall_window: Option<usize>,
    pub(super) restoration_saddle_probes: Option<usize>,
    pub(super) restoration_stall_decrease: Option<f64>,
    pub(super) primal_tolerance: Option<f64>,
    pub(super) dual_tolerance: Option<f64>,
    pub(super) rho_initial: Option<f64>,
    pub(super) rho_max: Option<f64>,
    pub(super) hessian_update: Option<Spanned<String>>,
    pub(super) hessian_mode: Option<Spanned<String>>,
    pub(super) restoration_hessian_update: Option<Spanned<String>>,
    pub(super) restoration_hessian_mode: Option<Spanned<String>>,
    pub(super) soc_in_main_phase: Option<bool>,
    pub(super) initial_hessian_scale: Option<f64>,
    pub(super) resume_restoration: Option<bool>,
    pub(super) cautious_growth: Option<bool>,
    pub(super) regularize_bfgs: Option<bool>,
    pub(super) regularize_bfgs_max_size: Option<usize>,
    pub(super) record_iterates: Option<bool>,
    pub(super) elastic_regularization: Option<f64>,
    pub(super) mu_min: Option<f64>,
    pub(super) restoration_mu_min: Option<f64>,
    /// `[[solver.fallback]]` tables; absent: the posture generator's default retry.
    pub(super) fallback: Option<Vec<SolverToml>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct BaseToml {
    pub(super) translation: [f64; 3],
    #[serde(default = "identity_quat")]
    pub(super) rotation_wxyz: [f64; 4],
}

fn identity_quat() -> [f64; 4] {
    [1.0, 0.0, 0.0, 0.0]
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RobotToml {
    pub(super) name: Spanned<String>,
    pub(super) urdf: Spanned<String>,
    pub(super) srdf: Option<Spanned<String>>,
    #[serde(default)]
    pub(super) fixed_base: bool,
    pub(super) initial_posture: Option<Spanned<String>>,
    pub(super) initial_base: Option<BaseToml>,
    pub(super) initial_joints: Option<Spanned<BTreeMap<String, f64>>>,
    pub(super) initial_ball_joints: Option<Spanned<BTreeMap<String, [f64; 4]>>>,
    #[serde(default = "yes")]
    pub(super) torque_limits: bool,
    pub(super) self_collision: Option<f64>,
    pub(super) self_collision_activation: Option<f64>,
    pub(super) collision_meshes: Option<Spanned<String>>,
    pub(super) collision_geometry: Option<Spanned<String>>,
    pub(super) torque_bounds: Option<Spanned<BTreeMap<String, [f64; 2]>>>,
}

fn yes() -> bool {
    true
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct ObjectToml {
    pub(super) name: Spanned<String>,
    #[serde(rename = "type")]
    pub(super) kind: Spanned<String>,
    pub(super) point: Option<[f64; 3]>,
    pub(super) normal: Option<[f64; 3]>,
    pub(super) x_axis: Option<[f64; 3]>,
    pub(super) half_extents: Option<Vec<f64>>,
    pub(super) center: Option<[f64; 3]>,
    pub(super) rotation_wxyz: Option<[f64; 4]>,
    pub(super) radius: Option<f64>,
    pub(super) a: Option<[f64; 3]>,
    pub(super) b: Option<[f64; 3]>,
    pub(super) vertices: Option<Vec<[f64; 3]>>,
    pub(super) file: Option<Spanned<String>>,
    pub(super) exponents: Option<[f64; 2]>,
    pub(super) collision: Option<f64>,
    pub(super) mass: Option<f64>,
    pub(super) center_of_mass: Option<[f64; 3]>,
    pub(super) faces: Option<Vec<Vec<usize>>>,
    pub(super) star_center: Option<[f64; 3]>,
    #[serde(default)]
    pub(super) ignore_links: Vec<Spanned<String>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct ContactToml {
    pub(super) name: Spanned<String>,
    pub(super) robot: Option<Spanned<String>>,
    pub(super) link: Spanned<String>,
    #[serde(rename = "type")]
    pub(super) kind: Spanned<String>,
    pub(super) surface: Option<Spanned<String>>,
    #[serde(default)]
    pub(super) offset: [f64; 3],
    pub(super) frame_rotation_wxyz: Option<[f64; 4]>,
    pub(super) sole: Option<[f64; 2]>,
    pub(super) corners: Option<Vec<Vec<f64>>>,
    pub(super) friction: Option<f64>,
    pub(super) cone: Option<Spanned<String>>,
    pub(super) faces: Option<usize>,
    pub(super) bilateral: Option<bool>,
    pub(super) position: Option<[f64; 3]>,
    pub(super) rotation_wxyz: Option<[f64; 4]>,
    pub(super) normal: Option<[f64; 3]>,
    pub(super) wrench: Option<Spanned<String>>,
    pub(super) face: Option<Spanned<String>>,
    pub(super) other_robot: Option<Spanned<String>>,
    pub(super) other_link: Option<Spanned<String>>,
    pub(super) other_offset: Option<[f64; 3]>,
    pub(super) other_frame_rotation_wxyz: Option<[f64; 4]>,
    pub(super) orientation: Option<bool>,
    pub(super) slide: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct TaskToml {
    #[serde(rename = "type")]
    pub(super) kind: Spanned<String>,
    pub(super) robot: Option<Spanned<String>>,
    pub(super) link: Option<Spanned<String>>,
    #[serde(default)]
    pub(super) offset: [f64; 3],
    pub(super) frame_rotation_wxyz: Option<[f64; 4]>,
    pub(super) target: Option<[f64; 3]>,
    pub(super) axes: Option<Spanned<String>>,
    pub(super) rotation_wxyz: Option<[f64; 4]>,
    pub(super) lower: Option<[f64; 3]>,
    pub(super) upper: Option<[f64; 3]>,
    pub(super) contact: Option<Spanned<String>>,
    pub(super) direction: Option<[f64; 3]>,
    pub(super) expressed_in: Option<Spanned<String>>,
    pub(super) value: Option<f64>,
    pub(super) min: Option<f64>,
    pub(super) max: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct CostToml {
    #[serde(rename = "type")]
    pub(super) kind: Spanned<String>,
    pub(super) robot: Option<Spanned<String>>,
    #[serde(default = "one")]
    pub(super) weight: f64,
    pub(super) base_weight: Option<f64>,
    pub(super) reference: Option<Spanned<String>>,
    pub(super) contact: Option<Spanned<String>>,
    pub(super) direction: Option<[f64; 3]>,
    pub(super) value: Option<f64>,
    pub(super) object: Option<Spanned<String>>,
    pub(super) position: Option<[f64; 3]>,
    pub(super) expressed_in: Option<Spanned<String>>,
}

fn one() -> f64 {
    1.0
}
