//! `[[cost]]`: the terms of the cost — distance to a reference posture (`posture`),
//! contact forces (`forces`), joint torques (`torques`), a desired contact force
//! (`desired_force`), a quantity of a contact's wrench near a value (`force`,
//! `force_magnitude`, `couple`), the placement of a free object (`object_position`).

use super::toml_types::CostToml;
use super::{robot_index, v, Ctx, ScenarioError};
use crate::problem::{CostSpec, ObjectGoal, PostureSpec};

/// The keys each cost type reads besides `type` (docs/scenario.md).
pub(super) const KEYS: super::KeysByType = &[
    (
        &["posture"],
        &["weight", "robot", "reference", "base_weight"],
    ),
    (&["forces"], &["weight"]),
    (&["torques"], &["weight", "robot"]),
    (
        &["desired_force"],
        &["weight", "contact", "direction", "value"],
    ),
    (
        &["force", "couple"],
        &["weight", "contact", "direction", "expressed_in", "value"],
    ),
    (&["force_magnitude"], &["weight", "contact", "value"]),
    (
        &["object_position"],
        &["weight", "object", "position", "direction"],
    ),
];

/// The cost term of table `i` on the robots and contacts of `spec`.
pub(super) fn parse_cost(
    ctx: &Ctx<'_>,
    i: usize,
    c: &CostToml,
    spec: &PostureSpec,
) -> Result<CostSpec, ScenarioError> {
    let f = format!("cost[{i}] ({})", c.kind.get_ref());
    let at = c.kind.span().start;
    if !(c.weight.is_finite() && c.weight >= 0.0) {
        return ctx.err(at, format!("{f}.weight"), "must be finite and ≥ 0");
    }
    match c.kind.get_ref().as_str() {
        "posture" => posture_cost(ctx, &f, c, spec),
        "forces" => Ok(CostSpec::Forces { weight: c.weight }),
        "torques" => Ok(CostSpec::Torques {
            robot: robot_index(ctx, &spec.robots, &format!("{f}.robot"), &c.robot, at)?,
            weight: c.weight,
        }),
        "desired_force" => desired_force_cost(ctx, &f, c, spec),
        "object_position" => object_position_cost(ctx, &f, c, spec),
        kind @ ("force" | "force_magnitude" | "couple") => {
            let contact = super::force_tasks::contact_index(ctx, &f, at, c.contact.as_ref(), spec)?;
            let feature = super::force_tasks::force_feature(
                ctx,
                &f,
                at,
                kind,
                c.direction,
                c.expressed_in.as_ref(),
            )?;
            let Some(value) = c.value.filter(|x| x.is_finite()) else {
                return ctx.err(at, format!("{f}.value"), "required, finite (N, or N·m)");
            };
            Ok(CostSpec::Force {
                contact,
                feature,
                value,
                weight: c.weight,
            })
        }
        other => ctx.err(
            at,
            format!("{f}.type"),
            format!("unknown cost type '{other}' (posture, forces, torques, desired_force, force, force_magnitude, couple, object_position)"),
        ),
    }
}

/// `posture`: distance to the SRDF posture `reference` (joints; its base is the initial
/// one) or to the initial configuration.
fn posture_cost(
    ctx: &Ctx<'_>,
    f: &str,
    c: &CostToml,
    spec: &PostureSpec,
) -> Result<CostSpec, ScenarioError> {
    let at = c.kind.span().start;
    let ri = robot_index(ctx, &spec.robots, &format!("{f}.robot"), &c.robot, at)?;
    let rs = &spec.robots[ri];
    let reference = match &c.reference {
        None => rs.initial.clone(),
        Some(n) => match rs.model.reference_posture(n.get_ref()) {
            Some(x) => {
                let mut x = x.to_vec();
                x[..rs.model.base_repr()].copy_from_slice(&rs.initial[..rs.model.base_repr()]);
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
    Ok(CostSpec::Posture {
        robot: ri,
        weight: c.weight,
        base_weight: c.base_weight.unwrap_or(0.0),
        reference,
    })
}

/// `desired_force` (34): the force of `contact` along `direction` near `value` (N).
fn desired_force_cost(
    ctx: &Ctx<'_>,
    f: &str,
    c: &CostToml,
    spec: &PostureSpec,
) -> Result<CostSpec, ScenarioError> {
    let at = c.kind.span().start;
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
    Ok(CostSpec::DesiredForce {
        contact: k,
        direction: v(d),
        value: val,
        weight: c.weight,
    })
}

/// `object_position`: a free object's frame origin near `position` (m²), or pushed as far
/// as possible along `direction` (m); exactly one of the two.
fn object_position_cost(
    ctx: &Ctx<'_>,
    f: &str,
    c: &CostToml,
    spec: &PostureSpec,
) -> Result<CostSpec, ScenarioError> {
    let at = c.kind.span().start;
    let Some(name) = &c.object else {
        return ctx.err(
            at,
            format!("{f}.object"),
            "required (the name of a free object)",
        );
    };
    let Some(k) = spec
        .environment
        .iter()
        .position(|o| &o.name == name.get_ref())
    else {
        return ctx.err(
            name.span().start,
            format!("{f}.object"),
            format!("unknown object '{}'", name.get_ref()),
        );
    };
    if spec.environment[k].free.is_none() {
        return ctx.err(
            name.span().start,
            format!("{f}.object"),
            format!(
                "object '{}' is fixed (give it a mass to make it free)",
                name.get_ref()
            ),
        );
    }
    let finite = |a: [f64; 3]| a.iter().all(|x| x.is_finite());
    let goal = match (c.position, c.direction) {
        (Some(p), None) if finite(p) => ObjectGoal::Target(v(p)),
        (None, Some(d)) if finite(d) && v(d).norm() > 1e-9 => ObjectGoal::Along(v(d)),
        (Some(_), None) => return ctx.err(at, format!("{f}.position"), "must be finite"),
        (None, Some(_)) => {
            return ctx.err(at, format!("{f}.direction"), "must be finite and non-zero")
        }
        _ => {
            return ctx.err(
                at,
                format!("{f}.position"),
                "give either a target position or a direction to push along",
            )
        }
    };
    Ok(CostSpec::ObjectPosition {
        object: k,
        goal,
        weight: c.weight,
    })
}
