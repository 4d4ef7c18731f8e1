//! `[[task]]`: constraints on a robot — a link frame's position and/or orientation
//! (`position`, `orientation`, `frame`), the centre of mass (`com`), a gaze (`gaze`).
//! The force tasks on a contact's wrench are read by `force_tasks`.

use super::toml_types::TaskToml;
use super::{link_frame, link_index, quat, robot_index, v, Ctx, ScenarioError};
use crate::problem::{RobotSpec, TaskSpec};
use nalgebra::{Matrix3, Vector3};
use postura_robot::Model;

/// The keys each task type reads besides `type` (docs/scenario.md).
pub(super) const KEYS: super::KeysByType = &[
    (
        &["position", "orientation", "frame"],
        &[
            "robot",
            "link",
            "offset",
            "frame_rotation_wxyz",
            "target",
            "axes",
            "rotation_wxyz",
        ],
    ),
    (&["com"], &["robot", "target", "lower", "upper"]),
    (
        &["gaze"],
        &["robot", "link", "offset", "frame_rotation_wxyz", "target"],
    ),
    (
        &["force", "force_magnitude", "couple"],
        &[
            "robot",
            "contact",
            "direction",
            "expressed_in",
            "value",
            "min",
            "max",
        ],
    ),
];

/// What every task type reads first: the robot, its model and the frame in the link.
struct TaskCommon<'a> {
    ctx: &'a Ctx<'a>,
    t: &'a TaskToml,
    /// The table's name in errors (`task[i] (type)`).
    f: String,
    /// Offset of its `type`, where most of its errors point.
    at: usize,
    robot: usize,
    model: &'a Model,
    frame: (Matrix3<f64>, Vector3<f64>),
}

impl TaskCommon<'_> {
    fn err<T>(&self, key: &str, message: impl Into<String>) -> Result<T, ScenarioError> {
        self.ctx.err(self.at, format!("{}.{key}", self.f), message)
    }

    /// The required `link`.
    fn link(&self) -> Result<usize, ScenarioError> {
        match &self.t.link {
            Some(l) => link_index(self.ctx, &format!("{}.link", self.f), self.model, l),
            None => self.err("link", "required"),
        }
    }
}

/// The task of table `i` on `robots`.
pub(super) fn parse_task(
    ctx: &Ctx<'_>,
    i: usize,
    t: &TaskToml,
    robots: &[RobotSpec],
) -> Result<TaskSpec, ScenarioError> {
    let f = format!("task[{i}] ({})", t.kind.get_ref());
    let at = t.kind.span().start;
    let robot = robot_index(ctx, robots, &format!("{f}.robot"), &t.robot, at)?;
    let frame = link_frame(ctx, at, &f, t.frame_rotation_wxyz, t.offset)?;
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
    let tc = TaskCommon {
        ctx,
        t,
        f,
        at,
        robot,
        model: &robots[robot].model,
        frame,
    };
    match t.kind.get_ref().as_str() {
        "position" | "orientation" | "frame" => frame_task(&tc),
        "com" => com_task(&tc),
        "gaze" => gaze_task(&tc),
        other => tc.err(
            "type",
            format!(
                "unknown task type '{other}' (position, orientation, frame, com, gaze, force, \
                 force_magnitude, couple)"
            ),
        ),
    }
}

/// `position` (needs `target`), `orientation` (needs `rotation_wxyz`) and `frame`
/// (either or both): the link frame's position on the `axes` and/or its rotation.
fn frame_task(tc: &TaskCommon<'_>) -> Result<TaskSpec, ScenarioError> {
    let t = tc.t;
    let l = tc.link()?;
    let axes = match &t.axes {
        None => [true; 3],
        Some(s) => {
            let a = s.get_ref();
            if a.is_empty() || !a.chars().all(|ch| "xyz".contains(ch)) {
                return tc.ctx.err(
                    s.span().start,
                    format!("{}.axes", tc.f),
                    "letters among x, y, z (e.g. \"xy\")",
                );
            }
            [a.contains('x'), a.contains('y'), a.contains('z')]
        }
    };
    let position = t.target.map(|p| (v(p), axes));
    let rotation = match t.rotation_wxyz {
        Some(q) => Some(quat(q).map_or_else(|| tc.err("rotation_wxyz", "zero quaternion"), Ok)?),
        None => None,
    };
    if t.kind.get_ref() == "position" && position.is_none() {
        return tc.err("target", "required");
    }
    if t.kind.get_ref() == "orientation" && rotation.is_none() {
        return tc.err("rotation_wxyz", "required");
    }
    if position.is_none() && rotation.is_none() {
        return tc.err(
            "target",
            "a frame task needs `target` and/or `rotation_wxyz`",
        );
    }
    Ok(TaskSpec::Frame {
        robot: tc.robot,
        link: l,
        frame: tc.frame,
        position,
        rotation,
    })
}

/// `com`: the centre of mass at `target`, or within `lower`/`upper` (±∞ when absent).
fn com_task(tc: &TaskCommon<'_>) -> Result<TaskSpec, ScenarioError> {
    let t = tc.t;
    let (lower, upper) = match (t.target, t.lower, t.upper) {
        (Some(p), None, None) => (p, p),
        (None, lo, hi) if lo.is_some() || hi.is_some() => (
            lo.unwrap_or([f64::NEG_INFINITY; 3]),
            hi.unwrap_or([f64::INFINITY; 3]),
        ),
        _ => return tc.err("target", "give `target` or `lower`/`upper`"),
    };
    if (0..3).any(|k| lower[k] > upper[k] || lower[k].is_nan() || upper[k].is_nan()) {
        return tc.err("lower", "lower must be ≤ upper");
    }
    Ok(TaskSpec::Com {
        robot: tc.robot,
        lower,
        upper,
    })
}

/// `gaze`: `target` on the optical axis (z) of the link frame.
fn gaze_task(tc: &TaskCommon<'_>) -> Result<TaskSpec, ScenarioError> {
    let l = tc.link()?;
    let Some(p) = tc.t.target else {
        return tc.err("target", "required");
    };
    Ok(TaskSpec::Gaze {
        robot: tc.robot,
        link: l,
        frame: tc.frame,
        target: v(p),
    })
}
