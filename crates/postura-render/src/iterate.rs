//! A result posed at one iterate of its trace (`postura solve --trace`): the robots and
//! free objects where the solver had them, without the solution's contacts.

use crate::error::{field, RenderError};
use serde_json::Value;

/// The result JSON posed at iterate `k` of its `trace` (docs/formats.md, "Posture
/// result"): the robots' bases and joints and the free objects' placements of that
/// iterate. The contacts (forces, cones, support polygon) are the solution's and are
/// dropped, except at the last iterate. Fails when the result has no trace or `k` is past
/// its end.
pub fn result_at_iterate(result: &Value, k: usize) -> Result<Value, RenderError> {
    let trace = result
        .get("trace")
        .and_then(Value::as_array)
        .ok_or_else(|| field("trace", "absent: solve with --trace to record the iterates"))?;
    let frame = trace.get(k).ok_or_else(|| {
        field(
            "trace",
            format!("iterate {k} asked for, the trace has {}", trace.len()),
        )
    })?;
    let at = |f: &str| format!("trace[{k}].{f}");
    let robots = frame
        .get("robots")
        .and_then(Value::as_array)
        .ok_or_else(|| field(at("robots"), "expected a list"))?;
    let mut posed = result.clone();
    let out = posed
        .get_mut("robots")
        .and_then(Value::as_array_mut)
        .ok_or_else(|| field("robots", "expected a list"))?;
    if out.len() != robots.len() {
        return Err(field(
            at("robots"),
            format!("{} robots, the result has {}", robots.len(), out.len()),
        ));
    }
    for (r, t) in out.iter_mut().zip(robots) {
        for key in ["base", "joints"] {
            let v = t
                .get(key)
                .ok_or_else(|| field(at(&format!("robots[].{key}")), "missing"))?;
            r[key] = v.clone();
        }
    }
    for o in frame
        .get("objects")
        .and_then(Value::as_array)
        .into_iter()
        .flatten()
    {
        let name = o.get("name").and_then(Value::as_str).unwrap_or_default();
        let env = posed.get_mut("environment").and_then(Value::as_array_mut);
        let target = env.and_then(|e| {
            e.iter_mut()
                .find(|x| x.get("name").and_then(Value::as_str) == Some(name))
        });
        let target = target.ok_or_else(|| {
            field(
                at("objects"),
                format!("object '{name}' is not in the environment"),
            )
        })?;
        for key in ["translation", "rotation_wxyz"] {
            target[key] = o.get(key).cloned().unwrap_or(Value::Null);
        }
    }
    if k + 1 < trace.len() {
        posed["contacts"] = Value::Array(Vec::new());
    }
    Ok(posed)
}
