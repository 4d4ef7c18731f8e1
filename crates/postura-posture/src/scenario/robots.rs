//! `[[robot]]`: the robot model (URDF, SRDF, base kind, gravity), its initial
//! configuration and its torque and self-collision constraints.

use super::toml_types::RobotToml;
use super::{quat, Ctx, ScenarioError};
use crate::problem::RobotSpec;
use nalgebra::Vector3;
use postura_robot::{
    load_robot_with, CollisionMeshes, CollisionSource, LoadOptions, Model, RootKind,
};
use std::path::Path;
use std::sync::Arc;

/// The robot of table `i`; `robots` are the ones read before it (names are unique).
pub(super) fn parse_robot(
    ctx: &Ctx<'_>,
    i: usize,
    r: &RobotToml,
    gravity: Vector3<f64>,
    robots: &[RobotSpec],
) -> Result<RobotSpec, ScenarioError> {
    let f = format!("robot[{i}] '{}'", r.name.get_ref());
    let (model, meshes) = load_model(ctx, &f, r, gravity)?;
    if robots.iter().any(|x| &x.name == r.name.get_ref()) {
        return ctx.err(
            r.name.span().start,
            format!("{f}.name"),
            "duplicate robot name",
        );
    }
    let initial = initial_configuration(ctx, &f, r, &model)?;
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
        match crate::cache::shared_collision_model(&model) {
            Ok(cm) => Some(cm),
            Err(e) => return ctx.err(r.urdf.span().start, format!("{f}.urdf"), e.to_string()),
        }
    } else {
        None
    };
    let torque_bounds = torque_bounds(ctx, &f, r, &model)?;
    Ok(RobotSpec {
        name: r.name.get_ref().clone(),
        source: r.urdf.get_ref().clone(),
        model,
        initial,
        initial_base_given: r.initial_base.is_some(),
        torque_limits: r.torque_limits,
        torque_bounds,
        self_collision: r.self_collision,
        self_collision_activation: r.self_collision_activation,
        collision,
    })
}

/// What `collision_meshes` asks for the links whose collision meshes cannot be read:
/// `require` (default, an error) or `skip`.
fn collision_meshes(
    ctx: &Ctx<'_>,
    f: &str,
    r: &RobotToml,
) -> Result<CollisionMeshes, ScenarioError> {
    match r
        .collision_meshes
        .as_ref()
        .map(|m| (m, m.get_ref().as_str()))
    {
        None | Some((_, "require")) => Ok(CollisionMeshes::Require),
        Some((_, "skip")) => Ok(CollisionMeshes::Skip),
        Some((m, other)) => ctx.err(
            m.span().start,
            format!("{f}.collision_meshes"),
            format!("unknown value '{other}' (require or skip)"),
        ),
    }
}

/// The model from `urdf` (a `builtin:` name or a path) and `srdf`, with a free-flyer or
/// fixed base, the collision-mesh policy (returned too) and the scenario's gravity (`f`
/// names the table in errors).
fn load_model(
    ctx: &Ctx<'_>,
    f: &str,
    r: &RobotToml,
    gravity: Vector3<f64>,
) -> Result<(Arc<Model>, CollisionMeshes), ScenarioError> {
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
    let meshes = collision_meshes(ctx, f, r)?;
    let collision_source = match r
        .collision_geometry
        .as_ref()
        .map(|g| (g, g.get_ref().as_str()))
    {
        None | Some((_, "collision")) => CollisionSource::Collision,
        Some((_, "visual")) => CollisionSource::Visual,
        Some((g, other)) => {
            return ctx.err(
                g.span().start,
                format!("{f}.collision_geometry"),
                format!("unknown value '{other}' (collision or visual)"),
            )
        }
    };
    let load_opts = LoadOptions {
        root,
        collision_meshes: meshes,
        collision_source,
        ..LoadOptions::default()
    };
    // Loaded once per process for the same files, options and gravity (crate::cache).
    let what = format!(
        "{urdf_path:?} {srdf:?} {root:?} {meshes:?} {collision_source:?} {:?}",
        [gravity.x, gravity.y, gravity.z].map(f64::to_bits)
    );
    let mut files = vec![Path::new(&urdf_path)];
    files.extend(srdf.as_deref());
    let key = crate::cache::ModelKey::new(what, &files);
    let model = crate::cache::model(key, || {
        load_robot_with(&urdf_path, srdf.as_deref(), &load_opts).and_then(|m| {
            if gravity != m.gravity() {
                m.with_gravity(gravity)
            } else {
                Ok(m)
            }
        })
    });
    match model {
        Ok(m) => Ok((m, meshes)),
        Err(e) => ctx.err(r.urdf.span().start, format!("{f}.urdf"), e.to_string()),
    }
}

/// The initial configuration: `initial_posture` (default `half_sitting` when the SRDF
/// has it, else the neutral configuration), then `initial_base` for a free flyer, then
/// `torque_bounds`: joint name → `[lower, upper]` (N·m), finite with lower ≤ upper,
/// replacing the joint's effort limits; only with torque limits on.
fn torque_bounds(
    ctx: &Ctx<'_>,
    f: &str,
    r: &RobotToml,
    model: &Model,
) -> Result<Vec<(usize, f64, f64)>, ScenarioError> {
    let Some(tb) = &r.torque_bounds else {
        return Ok(Vec::new());
    };
    let at = tb.span().start;
    if !r.torque_limits {
        return ctx.err(
            at,
            format!("{f}.torque_bounds"),
            "needs torque_limits = true",
        );
    }
    let mut out = Vec::new();
    for (name, [lo, hi]) in tb.get_ref() {
        let key = format!("{f}.torque_bounds.{name}");
        let j = match model.joint_index(name) {
            Ok(j) => j,
            Err(_) => return ctx.err(at, key, format!("unknown joint '{name}'")),
        };
        if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
            return ctx.err(
                at,
                key,
                format!("bounds [{lo}, {hi}] must be finite with lower ≤ upper"),
            );
        }
        out.push((j, *lo, *hi));
    }
    Ok(out)
}

/// `initial_joints`.
fn initial_configuration(
    ctx: &Ctx<'_>,
    f: &str,
    r: &RobotToml,
    model: &Model,
) -> Result<Vec<f64>, ScenarioError> {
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
                Err(_) if model.ball_index(name).is_ok() => {
                    return ctx.err(
                        js.span().start,
                        format!("{f}.initial_joints.{name}"),
                        "a ball joint: give its rotation in initial_ball_joints (w, x, y, z)",
                    )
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
    if let Some(bs) = &r.initial_ball_joints {
        for (name, q) in bs.get_ref() {
            let field = format!("{f}.initial_ball_joints.{name}");
            let Ok(b) = model.ball_index(name) else {
                return ctx.err(bs.span().start, field, "no such ball joint in the robot");
            };
            let Some(rot) = quat(*q) else {
                return ctx.err(bs.span().start, field, "zero or non-finite quaternion");
            };
            let angle = postura_robot::spatial::rotation_angle(&rot);
            let max = model.ball_joints()[b].max_angle;
            if angle > max {
                return ctx.err(
                    bs.span().start,
                    field,
                    format!("turns by {angle} rad, beyond the joint's largest angle {max}"),
                );
            }
            model.set_ball_rotation(&mut initial, b, &rot);
        }
    }
    Ok(initial)
}
