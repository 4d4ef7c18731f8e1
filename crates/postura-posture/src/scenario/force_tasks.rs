//! `[[task]]` on a contact's wrench (paper Sec. V-B): `force` (the force along a
//! direction), `force_magnitude` (its magnitude) and `couple` (the couple about an axis
//! through the contact point), each equal to `value` or within `min`/`max`.

use super::toml_types::TaskToml;
use super::{v, Ctx, ScenarioError};
use crate::problem::{ForceFeature, PostureSpec, TaskSpec};
use toml::Spanned;

/// Whether the table is a force task.
pub(super) fn is_force_task(t: &TaskToml) -> bool {
    matches!(
        t.kind.get_ref().as_str(),
        "force" | "force_magnitude" | "couple"
    )
}

/// The force task of table `i` on the contacts of `spec`.
pub(super) fn parse_force_task(
    ctx: &Ctx<'_>,
    i: usize,
    t: &TaskToml,
    spec: &PostureSpec,
) -> Result<TaskSpec, ScenarioError> {
    let kind = t.kind.get_ref().as_str();
    let f = format!("task[{i}] ({kind})");
    let at = t.kind.span().start;
    let contact = contact_index(ctx, &f, at, t.contact.as_ref(), spec)?;
    let cn = t.contact.as_ref().expect("checked");
    if let Some(r) = &t.robot {
        let robot = &spec.robots[spec.contacts[contact].robot].name;
        if r.get_ref() != robot {
            return ctx.err(
                r.span().start,
                format!("{f}.robot"),
                format!("contact '{}' is on robot '{robot}'", cn.get_ref()),
            );
        }
    }
    let feature = force_feature(ctx, &f, at, kind, t.direction, t.expressed_in.as_ref())?;
    let (lower, upper) = bounds(ctx, at, &f, t)?;
    if kind == "force_magnitude" && upper < 0.0 {
        return ctx.err(at, format!("{f}.max"), "a magnitude is ≥ 0");
    }
    Ok(TaskSpec::Force {
        contact,
        feature,
        lower,
        upper,
    })
}

/// The index of the contact named by `contact` (required).
pub(super) fn contact_index(
    ctx: &Ctx<'_>,
    f: &str,
    at: usize,
    contact: Option<&Spanned<String>>,
    spec: &PostureSpec,
) -> Result<usize, ScenarioError> {
    let Some(cn) = contact else {
        return ctx.err(at, format!("{f}.contact"), "required");
    };
    match spec.contacts.iter().position(|c| &c.name == cn.get_ref()) {
        Some(k) => Ok(k),
        None => ctx.err(
            cn.span().start,
            format!("{f}.contact"),
            format!("unknown contact '{}'", cn.get_ref()),
        ),
    }
}

/// The wrench quantity of a force task or cost of type `kind` (`force`, `couple`,
/// `force_magnitude`): its unit `direction` (or axis), in the world or in the contact
/// frame (`expressed_in`).
pub(super) fn force_feature(
    ctx: &Ctx<'_>,
    f: &str,
    at: usize,
    kind: &str,
    direction: Option<[f64; 3]>,
    expressed_in: Option<&Spanned<String>>,
) -> Result<ForceFeature, ScenarioError> {
    let in_contact_frame = match expressed_in.map(|s| (s.get_ref().as_str(), s)) {
        None | Some(("world", _)) => false,
        Some(("contact", _)) => true,
        Some((other, s)) => {
            return ctx.err(
                s.span().start,
                format!("{f}.expressed_in"),
                format!("'{other}': \"world\" or \"contact\""),
            )
        }
    };
    let unit_vector = || -> Result<nalgebra::Vector3<f64>, ScenarioError> {
        let Some(d) = direction else {
            return ctx.err(at, format!("{f}.direction"), "required");
        };
        let d = v(d);
        let n = d.norm();
        if !n.is_finite() || n <= 1e-9 {
            return ctx.err(at, format!("{f}.direction"), "a finite, non-zero vector");
        }
        Ok(d / n)
    };
    Ok(match kind {
        "force" => ForceFeature::Along {
            direction: unit_vector()?,
            in_contact_frame,
        },
        "couple" => ForceFeature::Couple {
            axis: unit_vector()?,
            in_contact_frame,
        },
        _ => {
            if direction.is_some() || expressed_in.is_some() {
                return ctx.err(
                    at,
                    format!("{f}.direction"),
                    "a magnitude has no direction (use type = \"force\" for a component)",
                );
            }
            ForceFeature::Magnitude
        }
    })
}

/// `value` alone (equal bounds), or `min` and/or `max` (a missing one unbounded).
fn bounds(ctx: &Ctx<'_>, at: usize, f: &str, t: &TaskToml) -> Result<(f64, f64), ScenarioError> {
    for (key, x) in [("value", t.value), ("min", t.min), ("max", t.max)] {
        if x.is_some_and(|x| !x.is_finite()) {
            return ctx.err(at, format!("{f}.{key}"), "must be finite");
        }
    }
    match (t.value, t.min, t.max) {
        (Some(x), None, None) => Ok((x, x)),
        (None, lo, hi) if lo.is_some() || hi.is_some() => {
            let (lo, hi) = (lo.unwrap_or(f64::NEG_INFINITY), hi.unwrap_or(f64::INFINITY));
            if lo > hi {
                return ctx.err(at, format!("{f}.min"), "min must be ≤ max");
            }
            Ok((lo, hi))
        }
        _ => ctx.err(
            at,
            format!("{f}.value"),
            "give `value`, or `min` and/or `max`",
        ),
    }
}
