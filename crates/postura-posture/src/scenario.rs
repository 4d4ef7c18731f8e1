//! TOML scenario files: robots, environment, contacts, tasks, costs and solver settings,
//! turned into a [`PostureSpec`]. Every error names the file, the line and the field.
//!
//! Format (all sections optional except one `[[robot]]`; lengths in m, angles in rad,
//! quaternions (w, x, y, z)):
//!
//! ```toml
//! gravity = [0, 0, -9.81]
//!
//! [solver]                         # SqpSettings overrides (defaults: PostureSettings::solver_defaults)
//! max_iterations = 300
//! hessian_update = "bfgs-self-scaled"   # "bfgs" | "bfgs-self-scaled" | "sr1"
//! # also: max_restoration_iterations, primal_tolerance, dual_tolerance, rho_initial,
//! # rho_max, hessian_mode, restoration_hessian_update, restoration_hessian_mode,
//! # soc_in_main_phase, initial_hessian_scale, resume_restoration, cautious_growth,
//! # regularize_bfgs (the μ_min floor on BFGS approximations; default true),
//! # elastic_regularization (of the QP's infeasibility diagnosis), mu_min,
//! # restoration_mu_min (Bunch–Kaufman regularization floors, main phase / restoration)
//!
//! [[solver.fallback]]              # tried in turn, from the same start, when a solve fails;
//! rho_initial = 1000               # each starts from [solver] and overrides the same keys.
//! rho_max = 1000                   # Absent: this one retry (PostureSettings::wide_trust_region_retry);
//!                                  # `fallback = []` in [solver] solves once.
//!
//! [[robot]]
//! name = "humanoid"
//! urdf = "builtin:humanoid"        # or a path relative to the robots root
//! srdf = "talos_data/srdf/talos.srdf"   # optional
//! fixed_base = false
//! initial_posture = "half_sitting" # SRDF group state (default: half_sitting if any)
//! initial_base = { translation = [0, 0, 0.9], rotation_wxyz = [1, 0, 0, 0] }
//! initial_joints = { knee_joint = 0.3 }
//! torque_limits = true
//! self_collision = 0.005           # threshold ε (m); omit for none
//! self_collision_activation = 0.2  # optional: only pairs closer than this initially
//!
//! [[object]]
//! name = "ground"
//! type = "plane"                   # plane | box | sphere | capsule | mesh
//! point = [0, 0, 0]
//! normal = [0, 0, 1]
//! x_axis = [1, 0, 0]               # optional; half_extents = [a, b] bounds the plane
//! collision = 0.005                # threshold ε; omit for no collision constraint
//! ignore_links = ["left_foot"]
//!
//! [[contact]]
//! name = "left_foot"
//! link = "left_sole"
//! type = "planar"                  # planar | point | fixed
//! surface = "ground"
//! sole = [0.1, 0.05]               # rectangle half extents (or corners = [[x, y], ...])
//! friction = 0.7                   # 0: frictionless
//! cone = "pyramid"                 # pyramid | exact; faces = 4
//!
//! [[task]]
//! type = "com"                     # position | orientation | com | gaze
//! lower = [-0.05, -0.05, -inf]
//! upper = [0.05, 0.05, inf]
//!
//! [[cost]]
//! type = "posture"                 # posture | forces | torques | desired_force
//! weight = 1.0
//! ```

use super::functions::Plane;
use super::problem::*;
use super::settings::PostureSettings;
use nalgebra::{Matrix3, Vector3};
use postura_robot::{
    load_robot_with, CollisionMeshes, CollisionModel, CollisionOptions, ConvexShape, LoadOptions,
    Model, RootKind, WorldShape,
};
use postura_sqp::{HessianMode, HessianUpdate, SqpSettings};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use toml::Spanned;

/// An error in a scenario file, with its location.
#[derive(Debug, thiserror::Error)]
#[error("{file}:{line}: {field}: {message}")]
pub struct ScenarioError {
    /// The file (as given).
    pub file: String,
    /// 1-based line.
    pub line: usize,
    /// The field path (e.g. `contact[1] 'left_foot'.surface`).
    pub field: String,
    /// What is wrong.
    pub message: String,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct FileToml {
    gravity: Option<[f64; 3]>,
    #[serde(default)]
    solver: SolverToml,
    #[serde(default)]
    robot: Vec<RobotToml>,
    #[serde(default)]
    object: Vec<ObjectToml>,
    #[serde(default)]
    contact: Vec<ContactToml>,
    #[serde(default)]
    task: Vec<TaskToml>,
    #[serde(default)]
    cost: Vec<CostToml>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct SolverToml {
    max_iterations: Option<usize>,
    max_restoration_iterations: Option<usize>,
    primal_tolerance: Option<f64>,
    dual_tolerance: Option<f64>,
    rho_initial: Option<f64>,
    rho_max: Option<f64>,
    hessian_update: Option<Spanned<String>>,
    hessian_mode: Option<Spanned<String>>,
    restoration_hessian_update: Option<Spanned<String>>,
    restoration_hessian_mode: Option<Spanned<String>>,
    soc_in_main_phase: Option<bool>,
    initial_hessian_scale: Option<f64>,
    resume_restoration: Option<bool>,
    cautious_growth: Option<bool>,
    regularize_bfgs: Option<bool>,
    elastic_regularization: Option<f64>,
    mu_min: Option<f64>,
    restoration_mu_min: Option<f64>,
    /// `[[solver.fallback]]` tables; absent: the posture generator's default retry.
    fallback: Option<Vec<SolverToml>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct BaseToml {
    translation: [f64; 3],
    #[serde(default = "identity_quat")]
    rotation_wxyz: [f64; 4],
}

fn identity_quat() -> [f64; 4] {
    [1.0, 0.0, 0.0, 0.0]
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RobotToml {
    name: Spanned<String>,
    urdf: Spanned<String>,
    srdf: Option<Spanned<String>>,
    #[serde(default)]
    fixed_base: bool,
    initial_posture: Option<Spanned<String>>,
    initial_base: Option<BaseToml>,
    initial_joints: Option<Spanned<BTreeMap<String, f64>>>,
    #[serde(default = "yes")]
    torque_limits: bool,
    self_collision: Option<f64>,
    self_collision_activation: Option<f64>,
    collision_meshes: Option<Spanned<String>>,
}

fn yes() -> bool {
    true
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ObjectToml {
    name: Spanned<String>,
    #[serde(rename = "type")]
    kind: Spanned<String>,
    point: Option<[f64; 3]>,
    normal: Option<[f64; 3]>,
    x_axis: Option<[f64; 3]>,
    half_extents: Option<Vec<f64>>,
    center: Option<[f64; 3]>,
    rotation_wxyz: Option<[f64; 4]>,
    radius: Option<f64>,
    a: Option<[f64; 3]>,
    b: Option<[f64; 3]>,
    vertices: Option<Vec<[f64; 3]>>,
    file: Option<Spanned<String>>,
    collision: Option<f64>,
    #[serde(default)]
    ignore_links: Vec<Spanned<String>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ContactToml {
    name: Spanned<String>,
    robot: Option<Spanned<String>>,
    link: Spanned<String>,
    #[serde(rename = "type")]
    kind: Spanned<String>,
    surface: Option<Spanned<String>>,
    #[serde(default)]
    offset: [f64; 3],
    frame_rotation_wxyz: Option<[f64; 4]>,
    sole: Option<[f64; 2]>,
    corners: Option<Vec<Vec<f64>>>,
    friction: Option<f64>,
    cone: Option<Spanned<String>>,
    faces: Option<usize>,
    bilateral: Option<bool>,
    position: Option<[f64; 3]>,
    rotation_wxyz: Option<[f64; 4]>,
    normal: Option<[f64; 3]>,
    wrench: Option<Spanned<String>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct TaskToml {
    #[serde(rename = "type")]
    kind: Spanned<String>,
    robot: Option<Spanned<String>>,
    link: Option<Spanned<String>>,
    #[serde(default)]
    offset: [f64; 3],
    frame_rotation_wxyz: Option<[f64; 4]>,
    target: Option<[f64; 3]>,
    axes: Option<Spanned<String>>,
    rotation_wxyz: Option<[f64; 4]>,
    lower: Option<[f64; 3]>,
    upper: Option<[f64; 3]>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct CostToml {
    #[serde(rename = "type")]
    kind: Spanned<String>,
    robot: Option<Spanned<String>>,
    #[serde(default = "one")]
    weight: f64,
    base_weight: Option<f64>,
    reference: Option<Spanned<String>>,
    contact: Option<Spanned<String>>,
    direction: Option<[f64; 3]>,
    value: Option<f64>,
}

fn one() -> f64 {
    1.0
}

/// Largest number of faces of a linearized friction cone: each face is one constraint
/// row per contact point, and the solver's storage is dense.
pub const MAX_PYRAMID_FACES: usize = 64;

/// True when the points (contact-frame corners) span a non-zero area.
fn spans_area(p: &[Vector3<f64>]) -> bool {
    let Some(first) = p.first() else {
        return false;
    };
    let scale = p.iter().map(|q| (q - first).norm()).fold(0.0, f64::max);
    if scale == 0.0 {
        return false;
    }
    p.iter().any(|a| {
        p.iter()
            .any(|b| (a - first).cross(&(b - first)).norm() > 1e-9 * scale * scale)
    })
}

/// The first shape field given to an object whose type does not take it (such a field
/// would be ignored); None for an unknown type (reported later).
fn inapplicable_object_field(o: &ObjectToml) -> Option<&'static str> {
    let allowed: &[&str] = match o.kind.get_ref().as_str() {
        "plane" => &["point", "normal", "x_axis", "half_extents"],
        "box" => &["half_extents", "center", "rotation_wxyz"],
        "sphere" => &["radius", "center", "rotation_wxyz"],
        "capsule" => &["a", "b", "radius", "center", "rotation_wxyz"],
        "mesh" => &["vertices", "file", "center", "rotation_wxyz"],
        _ => return None,
    };
    let given = [
        ("point", o.point.is_some()),
        ("normal", o.normal.is_some()),
        ("x_axis", o.x_axis.is_some()),
        ("half_extents", o.half_extents.is_some()),
        ("center", o.center.is_some()),
        ("rotation_wxyz", o.rotation_wxyz.is_some()),
        ("radius", o.radius.is_some()),
        ("a", o.a.is_some()),
        ("b", o.b.is_some()),
        ("vertices", o.vertices.is_some()),
        ("file", o.file.is_some()),
    ];
    given
        .into_iter()
        .find(|(name, set)| *set && !allowed.contains(name))
        .map(|(name, _)| name)
}

/// Where robot files are looked up.
#[derive(Debug, Clone, Default)]
pub struct ScenarioOptions {
    /// Root for relative robot paths (`--robots DIR`, else `$POSTURA_ROBOTS`, else
    /// `<shared>/robots` when present, else the scenario's folder).
    pub robots_root: Option<PathBuf>,
}

impl ScenarioOptions {
    /// The robots root from an explicit value, `$POSTURA_ROBOTS`, or `<shared>/robots`.
    pub fn resolve(explicit: Option<PathBuf>) -> Self {
        let root = explicit
            .or_else(|| std::env::var_os("POSTURA_ROBOTS").map(PathBuf::from))
            .or_else(|| Some(postura_robot::shared_dir().join("robots")).filter(|d| d.is_dir()));
        Self { robots_root: root }
    }
}

struct Ctx<'a> {
    file: &'a str,
    text: &'a str,
    dir: PathBuf,
    robots_root: Option<PathBuf>,
}

impl Ctx<'_> {
    fn line(&self, offset: usize) -> usize {
        self.text[..offset.min(self.text.len())]
            .bytes()
            .filter(|b| *b == b'\n')
            .count()
            + 1
    }
    fn err<T>(
        &self,
        offset: usize,
        field: impl Into<String>,
        message: impl Into<String>,
    ) -> Result<T, ScenarioError> {
        Err(ScenarioError {
            file: self.file.to_string(),
            line: self.line(offset),
            field: field.into(),
            message: message.into(),
        })
    }
    fn resolve(&self, p: &str) -> PathBuf {
        let path = Path::new(p);
        if path.is_absolute() {
            return path.to_path_buf();
        }
        match &self.robots_root {
            Some(r) if r.join(path).exists() || !self.dir.join(path).exists() => r.join(path),
            _ => self.dir.join(path),
        }
    }
}

fn quat(q: [f64; 4]) -> Option<Matrix3<f64>> {
    let n = q.iter().map(|a| a * a).sum::<f64>().sqrt();
    if n.is_nan() || n <= 1e-9 || !n.is_finite() {
        return None;
    }
    Some(postura_robot::spatial::quat_wxyz_to_matrix(q))
}

fn v(a: [f64; 3]) -> Vector3<f64> {
    Vector3::new(a[0], a[1], a[2])
}

/// Parses a scenario from its text (`file` names it in errors; relative paths are
/// resolved against `options.robots_root` or the file's folder).
pub fn parse_scenario(
    text: &str,
    file: &str,
    options: &ScenarioOptions,
) -> Result<PostureSpec, ScenarioError> {
    let dir = Path::new(file)
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_default();
    let ctx = Ctx {
        file,
        text,
        dir,
        robots_root: options.robots_root.clone(),
    };
    let doc: FileToml = toml::from_str(text).map_err(|e| {
        let line = e.span().map_or(1, |s| ctx.line(s.start));
        ScenarioError {
            file: file.to_string(),
            line,
            field: "syntax".into(),
            message: e.message().to_string(),
        }
    })?;
    let settings = solver_settings(
        &ctx,
        &doc.solver,
        PostureSettings::solver_defaults(),
        "solver",
    )?;
    let fallbacks = match &doc.solver.fallback {
        None => vec![PostureSettings::wide_trust_region_retry(&settings)],
        Some(list) => {
            let mut out = Vec::with_capacity(list.len());
            for (k, f) in list.iter().enumerate() {
                let name = format!("solver.fallback[{k}]");
                if f.fallback.is_some() {
                    return ctx.err(
                        0,
                        format!("{name}.fallback"),
                        "a fallback cannot have fallbacks",
                    );
                }
                out.push(solver_settings(&ctx, f, settings.clone(), &name)?);
            }
            out
        }
    };
    let mut spec = PostureSpec {
        settings: PostureSettings {
            solver: settings,
            fallbacks,
            ..PostureSettings::default()
        },
        ..PostureSpec::default()
    };
    if doc.robot.is_empty() {
        return ctx.err(0, "robot", "a scenario needs at least one [[robot]]");
    }
    let gravity = doc.gravity.map(v).unwrap_or(Vector3::new(0.0, 0.0, -9.81));
    if !gravity.iter().all(|g| g.is_finite()) {
        return ctx.err(0, "gravity", "must be finite");
    }
    // Robots.
    for (i, r) in doc.robot.iter().enumerate() {
        let f = format!("robot[{i}] '{}'", r.name.get_ref());
        let root = if r.fixed_base {
            RootKind::Fixed
        } else {
            RootKind::FreeFlyer
        };
        let spec_str = r.urdf.get_ref();
        let urdf_path = if spec_str.starts_with("builtin:") {
            spec_str.clone()
        } else {
            ctx.resolve(spec_str).to_string_lossy().into_owned()
        };
        let srdf = r.srdf.as_ref().map(|s| ctx.resolve(s.get_ref()));
        if let (Some(s), Some(sp)) = (&srdf, &r.srdf) {
            if !s.is_file() {
                return ctx.err(
                    sp.span().start,
                    format!("{f}.srdf"),
                    format!("file not found: {}", s.display()),
                );
            }
        }
        if !spec_str.starts_with("builtin:") && !Path::new(&urdf_path).is_file() {
            return ctx.err(
                r.urdf.span().start,
                format!("{f}.urdf"),
                format!(
                    "file not found: {urdf_path} (robots root: {})",
                    ctx.robots_root
                        .as_ref()
                        .map_or("none".into(), |p| p.display().to_string())
                ),
            );
        }
        let meshes = match r
            .collision_meshes
            .as_ref()
            .map(|m| (m, m.get_ref().as_str()))
        {
            None | Some((_, "require")) => CollisionMeshes::Require,
            Some((_, "skip")) => CollisionMeshes::Skip,
            Some((m, other)) => {
                return ctx.err(
                    m.span().start,
                    format!("{f}.collision_meshes"),
                    format!("unknown value '{other}' (require or skip)"),
                )
            }
        };
        let load_opts = LoadOptions {
            root,
            collision_meshes: meshes,
            ..LoadOptions::default()
        };
        let model = load_robot_with(&urdf_path, srdf.as_deref(), &load_opts).and_then(|m| {
            if gravity != m.gravity() {
                m.with_gravity(gravity)
            } else {
                Ok(m)
            }
        });
        let model = match model {
            Ok(m) => Arc::new(m),
            Err(e) => return ctx.err(r.urdf.span().start, format!("{f}.urdf"), e.to_string()),
        };
        if spec
            .robots
            .iter()
            .any(|x: &RobotSpec| &x.name == r.name.get_ref())
        {
            return ctx.err(
                r.name.span().start,
                format!("{f}.name"),
                "duplicate robot name",
            );
        }
        let mut initial = match &r.initial_posture {
            Some(p) => match model.reference_posture(p.get_ref()) {
                Some(x) => x.to_vec(),
                None => {
                    let names: Vec<&str> = model.reference_postures().map(|(n, _)| n).collect();
                    return ctx.err(
                        p.span().start,
                        format!("{f}.initial_posture"),
                        format!("unknown posture '{}' (available: {:?})", p.get_ref(), names),
                    );
                }
            },
            None => model
                .reference_posture("half_sitting")
                .map(<[f64]>::to_vec)
                .unwrap_or_else(|| model.neutral_configuration()),
        };
        if let Some(b) = &r.initial_base {
            if model.is_free_flyer() {
                let Some(rot) = quat(b.rotation_wxyz) else {
                    return ctx.err(
                        r.name.span().start,
                        format!("{f}.initial_base.rotation_wxyz"),
                        "zero or non-finite quaternion",
                    );
                };
                initial[..3].copy_from_slice(&b.translation);
                initial[3..12].copy_from_slice(rot.as_slice());
            }
        }
        if let Some(js) = &r.initial_joints {
            let off = model.base_repr();
            for (name, val) in js.get_ref() {
                match model.joint_index(name) {
                    Ok(_) if !val.is_finite() => {
                        return ctx.err(
                            js.span().start,
                            format!("{f}.initial_joints.{name}"),
                            "must be finite",
                        )
                    }
                    Ok(j) => {
                        let info = &model.joints()[j];
                        if *val < info.lower || *val > info.upper {
                            return ctx.err(
                                js.span().start,
                                format!("{f}.initial_joints.{name}"),
                                format!(
                                    "{val} is outside the joint limits [{}, {}]",
                                    info.lower, info.upper
                                ),
                            );
                        }
                        initial[off + j] = *val
                    }
                    Err(_) => {
                        return ctx.err(
                            js.span().start,
                            format!("{f}.initial_joints.{name}"),
                            "no such joint in the robot",
                        )
                    }
                }
            }
        }
        if let Some(eps) = r.self_collision {
            if !(eps.is_finite() && eps >= 0.0) {
                return ctx.err(
                    r.name.span().start,
                    format!("{f}.self_collision"),
                    "threshold must be finite and >= 0",
                );
            }
        }
        if let Some(a) = r.self_collision_activation {
            if a.is_nan() || a < 0.0 {
                return ctx.err(
                    r.name.span().start,
                    format!("{f}.self_collision_activation"),
                    "activation distance must be >= 0",
                );
            }
        }
        // Under collision_meshes = "skip" the collision model is built here, so that
        // the skipped links are known (CollisionModel::skipped) before the solve.
        let collision = if meshes == CollisionMeshes::Skip {
            match CollisionModel::build(&model, CollisionOptions::default()) {
                Ok(cm) => Some(Arc::new(cm)),
                Err(e) => return ctx.err(r.urdf.span().start, format!("{f}.urdf"), e.to_string()),
            }
        } else {
            None
        };
        spec.robots.push(RobotSpec {
            name: r.name.get_ref().clone(),
            source: spec_str.clone(),
            model,
            initial,
            initial_base_given: r.initial_base.is_some(),
            torque_limits: r.torque_limits,
            self_collision: r.self_collision,
            self_collision_activation: r.self_collision_activation,
            collision,
        });
    }
    let robot_index =
        |field: &str, r: &Option<Spanned<String>>, at: usize| -> Result<usize, ScenarioError> {
            match r {
                None if spec.robots.len() == 1 => Ok(0),
                None => ctx.err(at, field, "several robots: name the robot"),
                Some(n) => match spec.robots.iter().position(|x| &x.name == n.get_ref()) {
                    Some(i) => Ok(i),
                    None => ctx.err(
                        n.span().start,
                        field,
                        format!("unknown robot '{}'", n.get_ref()),
                    ),
                },
            }
        };
    let link_index =
        |field: &str, model: &Model, l: &Spanned<String>| -> Result<usize, ScenarioError> {
            model.link_index(l.get_ref()).or_else(|_| {
                ctx.err(
                    l.span().start,
                    field,
                    format!("no link '{}' in robot '{}'", l.get_ref(), model.name()),
                )
            })
        };
    // Environment.
    for (i, o) in doc.object.iter().enumerate() {
        let f = format!("object[{i}] '{}'", o.name.get_ref());
        let at = o.kind.span().start;
        let need3 = |x: Option<[f64; 3]>, name: &str| -> Result<Vector3<f64>, ScenarioError> {
            match x {
                Some(a) if a.iter().all(|c| c.is_finite()) => Ok(v(a)),
                Some(_) => ctx.err(at, format!("{f}.{name}"), "must be finite"),
                None => ctx.err(
                    at,
                    format!("{f}.{name}"),
                    format!("required for a {}", o.kind.get_ref()),
                ),
            }
        };
        let rotation = match o.rotation_wxyz {
            Some(q) => match quat(q) {
                Some(r) => r,
                None => {
                    return ctx.err(
                        at,
                        format!("{f}.rotation_wxyz"),
                        "zero or non-finite quaternion",
                    )
                }
            },
            None => Matrix3::identity(),
        };
        let solid = |shape: ConvexShape, center: Vector3<f64>| {
            EnvShape::Solid(WorldShape {
                shape,
                rotation,
                translation: center,
            })
        };
        let positive = |x: Option<f64>, name: &str| -> Result<f64, ScenarioError> {
            match x {
                Some(r) if r.is_finite() && r > 0.0 => Ok(r),
                Some(r) => ctx.err(
                    at,
                    format!("{f}.{name}"),
                    format!("must be positive, got {r}"),
                ),
                None => ctx.err(
                    at,
                    format!("{f}.{name}"),
                    format!("required for a {}", o.kind.get_ref()),
                ),
            }
        };
        if let Some(field) = inapplicable_object_field(o) {
            return ctx.err(
                at,
                format!("{f}.{field}"),
                format!("does not apply to a {}", o.kind.get_ref()),
            );
        }
        let shape = match o.kind.get_ref().as_str() {
            "plane" => {
                let he = match &o.half_extents {
                    None => None,
                    Some(h) if h.len() == 2 && h.iter().all(|x| x.is_finite() && *x > 0.0) => {
                        Some([h[0], h[1]])
                    }
                    Some(_) => {
                        return ctx.err(
                            at,
                            format!("{f}.half_extents"),
                            "a plane takes 2 positive half extents [a, b]",
                        )
                    }
                };
                let p = Plane::new(
                    need3(o.point, "point")?,
                    need3(o.normal, "normal")?,
                    o.x_axis.map(v),
                    he,
                );
                match p {
                    Some(p) => EnvShape::Plane(p),
                    None => return ctx.err(at, format!("{f}.normal"), "zero normal"),
                }
            }
            "box" => {
                let he = match &o.half_extents {
                    Some(h) if h.len() == 3 && h.iter().all(|x| x.is_finite() && *x > 0.0) => {
                        Vector3::new(h[0], h[1], h[2])
                    }
                    _ => {
                        return ctx.err(
                            at,
                            format!("{f}.half_extents"),
                            "a box takes 3 positive half extents",
                        )
                    }
                };
                solid(
                    ConvexShape::Box { half_extents: he },
                    need3(o.center, "center")?,
                )
            }
            "sphere" => solid(
                ConvexShape::Sphere {
                    center: Vector3::zeros(),
                    radius: positive(o.radius, "radius")?,
                },
                need3(o.center, "center")?,
            ),
            "capsule" => {
                let c = o.center.map(v).unwrap_or_else(Vector3::zeros);
                solid(
                    ConvexShape::Capsule {
                        a: need3(o.a, "a")?,
                        b: need3(o.b, "b")?,
                        radius: positive(o.radius, "radius")?,
                    },
                    c,
                )
            }
            "mesh" => {
                let pts: Vec<Vector3<f64>> = match (&o.vertices, &o.file) {
                    (Some(vs), None) => vs.iter().map(|p| v(*p)).collect(),
                    (None, Some(file)) => {
                        let path = ctx.resolve(file.get_ref());
                        let bytes = std::fs::read(&path).or_else(|e| {
                            ctx.err(
                                file.span().start,
                                format!("{f}.file"),
                                format!("{}: {e}", path.display()),
                            )
                        })?;
                        postura_robot::read_stl_vertices(&bytes)
                            .or_else(|e| ctx.err(file.span().start, format!("{f}.file"), e))?
                    }
                    _ => {
                        return ctx.err(
                            at,
                            format!("{f}.vertices"),
                            "a mesh takes `vertices` or an STL `file` (one of them)",
                        )
                    }
                };
                match ConvexShape::hull(&pts) {
                    Some(h) => solid(h, o.center.map(v).unwrap_or_else(Vector3::zeros)),
                    None => {
                        return ctx.err(
                            at,
                            format!("{f}.vertices"),
                            "degenerate point set (no 3-D convex hull)",
                        )
                    }
                }
            }
            other => {
                return ctx.err(
                    at,
                    format!("{f}.type"),
                    format!("unknown object type '{other}' (plane, box, sphere, capsule, mesh)"),
                )
            }
        };
        let mut ignore = Vec::new();
        for l in &o.ignore_links {
            let mut found = false;
            for (ri, r) in spec.robots.iter().enumerate() {
                if let Ok(li) = r.model.link_index(l.get_ref()) {
                    ignore.push((ri, li));
                    found = true;
                }
            }
            if !found {
                return ctx.err(
                    l.span().start,
                    format!("{f}.ignore_links"),
                    format!("no robot has a link '{}'", l.get_ref()),
                );
            }
        }
        if let Some(m) = o.collision {
            if !(m.is_finite() && m >= 0.0) {
                return ctx.err(
                    at,
                    format!("{f}.collision"),
                    format!("margin must be finite and >= 0, got {m}"),
                );
            }
        }
        if spec.environment.iter().any(|x| &x.name == o.name.get_ref()) {
            return ctx.err(
                o.name.span().start,
                format!("{f}.name"),
                "duplicate object name",
            );
        }
        spec.environment.push(EnvObject {
            name: o.name.get_ref().clone(),
            shape,
            collision_margin: o.collision,
            ignore,
        });
    }
    // Contacts.
    for (i, c) in doc.contact.iter().enumerate() {
        let f = format!("contact[{i}] '{}'", c.name.get_ref());
        let at = c.kind.span().start;
        let ri = robot_index(&format!("{f}.robot"), &c.robot, at)?;
        let model = Arc::clone(&spec.robots[ri].model);
        let link = link_index(&format!("{f}.link"), &model, &c.link)?;
        let frame_rot = match c.frame_rotation_wxyz {
            Some(q) => quat(q).map_or_else(
                || ctx.err(at, format!("{f}.frame_rotation_wxyz"), "zero quaternion"),
                Ok,
            )?,
            None => Matrix3::identity(),
        };
        let frame = (frame_rot, v(c.offset));
        let surface = |need: bool| -> Result<Option<(usize, Plane)>, ScenarioError> {
            match &c.surface {
                None if need => ctx.err(
                    at,
                    format!("{f}.surface"),
                    format!("required for a {} contact", c.kind.get_ref()),
                ),
                None => Ok(None),
                Some(s) => match spec.environment.iter().position(|o| &o.name == s.get_ref()) {
                    None => ctx.err(
                        s.span().start,
                        format!("{f}.surface"),
                        format!("unknown object '{}'", s.get_ref()),
                    ),
                    Some(k) => match &spec.environment[k].shape {
                        EnvShape::Plane(p) => Ok(Some((k, *p))),
                        _ => ctx.err(
                            s.span().start,
                            format!("{f}.surface"),
                            format!("object '{}' is not a plane", s.get_ref()),
                        ),
                    },
                },
            }
        };
        let corners: Option<Vec<Vector3<f64>>> = match (&c.sole, &c.corners) {
            (Some(_), Some(_)) => {
                return ctx.err(
                    at,
                    format!("{f}.sole"),
                    "give `sole` or `corners`, not both",
                )
            }
            (Some([a, b]), None) => {
                if !(a.is_finite() && b.is_finite() && *a > 0.0 && *b > 0.0) {
                    return ctx.err(at, format!("{f}.sole"), "half extents must be positive");
                }
                Some(vec![
                    Vector3::new(*a, *b, 0.0),
                    Vector3::new(-a, *b, 0.0),
                    Vector3::new(-a, -b, 0.0),
                    Vector3::new(*a, -b, 0.0),
                ])
            }
            (None, Some(cs)) => {
                let mut out = Vec::new();
                for (k, p) in cs.iter().enumerate() {
                    if !(p.len() == 2 || p.len() == 3) || !p.iter().all(|x| x.is_finite()) {
                        return ctx.err(
                            at,
                            format!("{f}.corners[{k}]"),
                            "a corner is [x, y] or [x, y, z] (contact frame), finite",
                        );
                    }
                    out.push(Vector3::new(
                        p[0],
                        p[1],
                        if p.len() == 3 { p[2] } else { 0.0 },
                    ));
                }
                if !spans_area(&out) {
                    return ctx.err(
                        at,
                        format!("{f}.corners"),
                        "degenerate support polygon: give at least 3 corners that are not on one line",
                    );
                }
                Some(out)
            }
            (None, None) => None,
        };
        let friction = c.friction.unwrap_or(0.7);
        if !(friction.is_finite() && friction >= 0.0) {
            return ctx.err(
                at,
                format!("{f}.friction"),
                format!("must be finite and ≥ 0, got {friction}"),
            );
        }
        let cone = match c
            .cone
            .as_ref()
            .map(|s| (s.get_ref().as_str(), s.span().start))
        {
            None | Some(("pyramid", _)) => ConeModel::Pyramid(c.faces.unwrap_or(4)),
            Some(("exact", _)) => ConeModel::Exact,
            Some((other, p)) => {
                return ctx.err(
                    p,
                    format!("{f}.cone"),
                    format!("unknown cone '{other}' (pyramid, exact)"),
                )
            }
        };
        if let ConeModel::Pyramid(k) = cone {
            if k < 3 {
                return ctx.err(at, format!("{f}.faces"), "a pyramid needs at least 3 faces");
            }
            if k > MAX_PYRAMID_FACES {
                return ctx.err(
                    at,
                    format!("{f}.faces"),
                    format!(
                        "{k} faces is too large (at most {MAX_PYRAMID_FACES}; cone = \"exact\" is the limit of many faces)"
                    ),
                );
            }
        }
        let fr = if friction > 0.0 {
            Some((friction, cone))
        } else {
            None
        };
        let wrench_kind = match c
            .wrench
            .as_ref()
            .map(|s| (s.get_ref().as_str(), s.span().start))
        {
            None => None,
            Some(("corners", p)) => Some((WrenchModel::Corners(Vec::new()), p)),
            Some(("force", p)) => Some((WrenchModel::Force, p)),
            Some(("wrench", p)) => Some((WrenchModel::Wrench, p)),
            Some((other, p)) => {
                return ctx.err(
                    p,
                    format!("{f}.wrench"),
                    format!("unknown wrench model '{other}' (corners, force, wrench)"),
                )
            }
        };
        let (geometry, wrench, support) = match c.kind.get_ref().as_str() {
            "planar" => {
                let (s, pl) = surface(true)?.expect("required");
                let Some(cs) = corners else {
                    return ctx.err(
                        at,
                        format!("{f}.sole"),
                        "a planar contact needs `sole = [a, b]` or `corners`",
                    );
                };
                if c.bilateral == Some(true) {
                    return ctx.err(
                        at,
                        format!("{f}.bilateral"),
                        "a planar contact is unilateral",
                    );
                }
                (
                    ContactGeometry::Planar { surface: s },
                    WrenchModel::Corners(cs),
                    Support::Unilateral {
                        normal: pl.normal,
                        friction: fr,
                    },
                )
            }
            "point" => {
                let (s, pl) = surface(true)?.expect("required");
                let support = if c.bilateral == Some(true) {
                    Support::Bilateral
                } else {
                    Support::Unilateral {
                        normal: pl.normal,
                        friction: fr,
                    }
                };
                (
                    ContactGeometry::PointOnPlane { surface: s },
                    WrenchModel::Force,
                    support,
                )
            }
            "fixed" => {
                let Some(p) = c.position else {
                    return ctx.err(
                        at,
                        format!("{f}.position"),
                        "a fixed contact needs a target `position`",
                    );
                };
                let rot = match c.rotation_wxyz {
                    Some(q) => Some(quat(q).map_or_else(
                        || ctx.err(at, format!("{f}.rotation_wxyz"), "zero quaternion"),
                        Ok,
                    )?),
                    None => None,
                };
                let bilateral = c.bilateral.unwrap_or(corners.is_none());
                let (wrench, support) = if bilateral {
                    let w = match (&wrench_kind, &corners) {
                        (Some((WrenchModel::Force, _)), _) => WrenchModel::Force,
                        (_, Some(cs)) => WrenchModel::Corners(cs.clone()),
                        _ => WrenchModel::Wrench,
                    };
                    (w, Support::Bilateral)
                } else {
                    let normal = match (c.normal, rot) {
                        (Some(n), _) => v(n),
                        (None, Some(r)) => r.column(2).into_owned(),
                        (None, None) => return ctx.err(at, format!("{f}.normal"), "a unilateral fixed contact needs a `normal` or a target `rotation_wxyz`"),
                    };
                    if normal.norm().is_nan() || normal.norm() <= 1e-9 {
                        return ctx.err(at, format!("{f}.normal"), "zero normal");
                    }
                    let w = match corners {
                        Some(cs) => WrenchModel::Corners(cs),
                        None => WrenchModel::Force,
                    };
                    (
                        w,
                        Support::Unilateral {
                            normal: normal.normalize(),
                            friction: fr,
                        },
                    )
                };
                (
                    ContactGeometry::Fixed {
                        position: v(p),
                        rotation: rot,
                    },
                    wrench,
                    support,
                )
            }
            other => {
                return ctx.err(
                    at,
                    format!("{f}.type"),
                    format!("unknown contact type '{other}' (planar, point, fixed)"),
                )
            }
        };
        if let Some((w, p)) = &wrench_kind {
            let same = std::mem::discriminant(w) == std::mem::discriminant(&wrench);
            if !same {
                return ctx.err(
                    *p,
                    format!("{f}.wrench"),
                    format!(
                        "this contact uses the '{}' wrench model",
                        match wrench {
                            WrenchModel::Corners(_) => "corners",
                            WrenchModel::Force => "force",
                            WrenchModel::Wrench => "wrench",
                        }
                    ),
                );
            }
        }
        if spec
            .contacts
            .iter()
            .any(|x: &ContactSpec| &x.name == c.name.get_ref())
        {
            return ctx.err(
                c.name.span().start,
                format!("{f}.name"),
                "duplicate contact name",
            );
        }
        spec.contacts.push(ContactSpec {
            name: c.name.get_ref().clone(),
            robot: ri,
            link,
            frame,
            geometry,
            wrench,
            support,
        });
    }
    // Tasks.
    for (i, t) in doc.task.iter().enumerate() {
        let f = format!("task[{i}] ({})", t.kind.get_ref());
        let at = t.kind.span().start;
        let ri = robot_index(&format!("{f}.robot"), &t.robot, at)?;
        let model = Arc::clone(&spec.robots[ri].model);
        let link = |need: bool| -> Result<usize, ScenarioError> {
            match &t.link {
                Some(l) => link_index(&format!("{f}.link"), &model, l),
                None if need => ctx.err(at, format!("{f}.link"), "required"),
                None => Ok(0),
            }
        };
        let frame_rot = match t.frame_rotation_wxyz {
            Some(q) => quat(q).map_or_else(
                || ctx.err(at, format!("{f}.frame_rotation_wxyz"), "zero quaternion"),
                Ok,
            )?,
            None => Matrix3::identity(),
        };
        let frame = (frame_rot, v(t.offset));
        for (name, vals) in [
            ("offset", Some(t.offset)),
            ("target", t.target),
            ("lower", t.lower),
            ("upper", t.upper),
        ] {
            if vals.is_some_and(|a| !a.iter().all(|x| x.is_finite()))
                && !(matches!(name, "lower" | "upper")
                    && vals.is_some_and(|a| a.iter().all(|x| !x.is_nan())))
            {
                return ctx.err(at, format!("{f}.{name}"), "must be finite");
            }
        }
        let task = match t.kind.get_ref().as_str() {
            "position" | "orientation" | "frame" => {
                let l = link(true)?;
                let axes = match &t.axes {
                    None => [true; 3],
                    Some(s) => {
                        let a = s.get_ref();
                        if a.is_empty() || !a.chars().all(|ch| "xyz".contains(ch)) {
                            return ctx.err(
                                s.span().start,
                                format!("{f}.axes"),
                                "letters among x, y, z (e.g. \"xy\")",
                            );
                        }
                        [a.contains('x'), a.contains('y'), a.contains('z')]
                    }
                };
                let position = t.target.map(|p| (v(p), axes));
                let rotation = match t.rotation_wxyz {
                    Some(q) => Some(quat(q).map_or_else(
                        || ctx.err(at, format!("{f}.rotation_wxyz"), "zero quaternion"),
                        Ok,
                    )?),
                    None => None,
                };
                if t.kind.get_ref() == "position" && position.is_none() {
                    return ctx.err(at, format!("{f}.target"), "required");
                }
                if t.kind.get_ref() == "orientation" && rotation.is_none() {
                    return ctx.err(at, format!("{f}.rotation_wxyz"), "required");
                }
                if position.is_none() && rotation.is_none() {
                    return ctx.err(
                        at,
                        format!("{f}.target"),
                        "a frame task needs `target` and/or `rotation_wxyz`",
                    );
                }
                TaskSpec::Frame {
                    robot: ri,
                    link: l,
                    frame,
                    position,
                    rotation,
                }
            }
            "com" => {
                let (lower, upper) = match (t.target, t.lower, t.upper) {
                    (Some(p), None, None) => (p, p),
                    (None, lo, hi) if lo.is_some() || hi.is_some() => (
                        lo.unwrap_or([f64::NEG_INFINITY; 3]),
                        hi.unwrap_or([f64::INFINITY; 3]),
                    ),
                    _ => {
                        return ctx.err(
                            at,
                            format!("{f}.target"),
                            "give `target` or `lower`/`upper`",
                        )
                    }
                };
                if (0..3).any(|k| lower[k] > upper[k] || lower[k].is_nan() || upper[k].is_nan()) {
                    return ctx.err(at, format!("{f}.lower"), "lower must be ≤ upper");
                }
                TaskSpec::Com {
                    robot: ri,
                    lower,
                    upper,
                }
            }
            "gaze" => {
                let l = link(true)?;
                let Some(p) = t.target else {
                    return ctx.err(at, format!("{f}.target"), "required");
                };
                TaskSpec::Gaze {
                    robot: ri,
                    link: l,
                    frame,
                    target: v(p),
                }
            }
            other => {
                return ctx.err(
                    at,
                    format!("{f}.type"),
                    format!(
                        "unknown task type '{other}' (position, orientation, frame, com, gaze)"
                    ),
                )
            }
        };
        spec.tasks.push(task);
    }
    // Costs.
    for (i, c) in doc.cost.iter().enumerate() {
        let f = format!("cost[{i}] ({})", c.kind.get_ref());
        let at = c.kind.span().start;
        if !(c.weight.is_finite() && c.weight >= 0.0) {
            return ctx.err(at, format!("{f}.weight"), "must be finite and ≥ 0");
        }
        let cost = match c.kind.get_ref().as_str() {
            "posture" => {
                let ri = robot_index(&format!("{f}.robot"), &c.robot, at)?;
                let rs = &spec.robots[ri];
                let reference = match &c.reference {
                    None => rs.initial.clone(),
                    Some(n) => match rs.model.reference_posture(n.get_ref()) {
                        Some(x) => {
                            let mut x = x.to_vec();
                            x[..rs.model.base_repr()]
                                .copy_from_slice(&rs.initial[..rs.model.base_repr()]);
                            x
                        }
                        None => {
                            return ctx.err(
                                n.span().start,
                                format!("{f}.reference"),
                                format!("unknown posture '{}'", n.get_ref()),
                            )
                        }
                    },
                };
                CostSpec::Posture {
                    robot: ri,
                    weight: c.weight,
                    base_weight: c.base_weight.unwrap_or(0.0),
                    reference,
                }
            }
            "forces" => CostSpec::Forces { weight: c.weight },
            "torques" => CostSpec::Torques {
                robot: robot_index(&format!("{f}.robot"), &c.robot, at)?,
                weight: c.weight,
            },
            "desired_force" => {
                let Some(cn) = &c.contact else {
                    return ctx.err(at, format!("{f}.contact"), "required");
                };
                let Some(k) = spec.contacts.iter().position(|x| &x.name == cn.get_ref()) else {
                    return ctx.err(
                        cn.span().start,
                        format!("{f}.contact"),
                        format!("unknown contact '{}'", cn.get_ref()),
                    );
                };
                let Some(d) = c.direction else {
                    return ctx.err(at, format!("{f}.direction"), "required");
                };
                if v(d).norm().is_nan() || v(d).norm() <= 1e-9 {
                    return ctx.err(at, format!("{f}.direction"), "zero direction");
                }
                let Some(val) = c.value.filter(|x| x.is_finite()) else {
                    return ctx.err(at, format!("{f}.value"), "required, finite (N)");
                };
                CostSpec::DesiredForce {
                    contact: k,
                    direction: v(d),
                    value: val,
                    weight: c.weight,
                }
            }
            other => {
                return ctx.err(
                    at,
                    format!("{f}.type"),
                    format!(
                        "unknown cost type '{other}' (posture, forces, torques, desired_force)"
                    ),
                )
            }
        };
        spec.costs.push(cost);
    }
    Ok(spec)
}

/// `base` with the overrides of `s` (`section` names it in errors: `solver`,
/// `solver.fallback[k]`).
fn solver_settings(
    ctx: &Ctx<'_>,
    s: &SolverToml,
    base: SqpSettings,
    section: &str,
) -> Result<SqpSettings, ScenarioError> {
    let mut out = base;
    if let Some(v) = s.max_iterations {
        out.max_iterations = v;
    }
    if let Some(v) = s.max_restoration_iterations {
        out.max_restoration_iterations = v;
    }
    for (name, val, dst) in [
        (
            "primal_tolerance",
            s.primal_tolerance,
            &mut out.primal_tolerance,
        ),
        ("dual_tolerance", s.dual_tolerance, &mut out.dual_tolerance),
        ("rho_initial", s.rho_initial, &mut out.rho_initial),
        ("rho_max", s.rho_max, &mut out.rho_max),
        (
            "initial_hessian_scale",
            s.initial_hessian_scale,
            &mut out.initial_hessian_scale,
        ),
        (
            "elastic_regularization",
            s.elastic_regularization,
            &mut out.qp.elastic_regularization,
        ),
        ("mu_min", s.mu_min, &mut out.mu_min),
        (
            "restoration_mu_min",
            s.restoration_mu_min,
            &mut out.restoration_mu_min,
        ),
    ] {
        if let Some(v) = val {
            if !(v.is_finite() && v > 0.0) {
                return ctx.err(
                    0,
                    format!("{section}.{name}"),
                    format!("must be positive, got {v}"),
                );
            }
            *dst = v;
        }
    }
    if let Some(b) = s.soc_in_main_phase {
        out.soc_in_main_phase = b;
    }
    if let Some(b) = s.resume_restoration {
        out.resume_restoration = b;
    }
    if let Some(b) = s.cautious_growth {
        out.cautious_growth = b;
    }
    if let Some(b) = s.regularize_bfgs {
        out.regularize_bfgs = b;
    }
    let upd = |x: &Option<Spanned<String>>,
               name: &str,
               dst: &mut HessianUpdate|
     -> Result<(), ScenarioError> {
        if let Some(s) = x {
            *dst = HessianUpdate::parse(s.get_ref()).map_or_else(
                || {
                    ctx.err(
                        s.span().start,
                        format!("{section}.{name}"),
                        format!(
                            "unknown update '{}' (bfgs, bfgs-self-scaled, sr1)",
                            s.get_ref()
                        ),
                    )
                },
                Ok,
            )?;
        }
        Ok(())
    };
    upd(&s.hessian_update, "hessian_update", &mut out.hessian_update)?;
    upd(
        &s.restoration_hessian_update,
        "restoration_hessian_update",
        &mut out.restoration_hessian_update,
    )?;
    let mode = |x: &Option<Spanned<String>>,
                name: &str,
                dst: &mut HessianMode|
     -> Result<(), ScenarioError> {
        if let Some(s) = x {
            *dst = HessianMode::parse(s.get_ref()).map_or_else(
                || {
                    ctx.err(
                        s.span().start,
                        format!("{section}.{name}"),
                        format!("unknown mode '{}' (grouped, individual)", s.get_ref()),
                    )
                },
                Ok,
            )?;
        }
        Ok(())
    };
    mode(&s.hessian_mode, "hessian_mode", &mut out.hessian_mode)?;
    mode(
        &s.restoration_hessian_mode,
        "restoration_hessian_mode",
        &mut out.restoration_hessian_mode,
    )?;
    if let Err(e) = out.check() {
        return ctx.err(0, section, e);
    }
    Ok(out)
}

/// Reads and parses a scenario file.
pub fn load_scenario(path: &Path, options: &ScenarioOptions) -> Result<PostureSpec, ScenarioError> {
    let name = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| ScenarioError {
        file: name.clone(),
        line: 0,
        field: "file".into(),
        message: e.to_string(),
    })?;
    parse_scenario(&text, &name, options)
}

/// The built-in default scenario (`postura solve` without argument): the built-in
/// humanoid standing on both feet with its right hand on a wall. Same text as
/// `examples/humanoid_wall.toml`.
pub const DEFAULT_SCENARIO: &str = include_str!("default_scenario.toml");
