//! A minimal SRDF reader: `<disable_collisions link1 link2/>` and
//! `<group_state name group><joint name value/></group_state>` (named postures such as
//! Talos' `half_sitting`). Other elements are ignored.
use crate::error::RobotError;
use crate::xml;

/// The parts of an SRDF that the model uses.
#[derive(Debug, Clone, Default)]
pub struct Srdf {
    /// The `name` of the `<robot>` element.
    pub robot_name: String,
    /// Link pairs never checked for self-collision.
    pub disabled: Vec<(String, String)>,
    /// Named joint-value sets.
    pub states: Vec<(String, Vec<(String, f64)>)>,
}

fn bad(msg: String) -> RobotError {
    RobotError::MalformedSrdf(msg)
}

impl Srdf {
    /// Parses SRDF text. Errors name the line.
    pub fn parse(text: &str) -> Result<Srdf, RobotError> {
        let tags = xml::tags(text).map_err(bad)?;
        xml::check_nesting(&tags).map_err(bad)?;
        let mut out = Srdf::default();
        let mut state: Option<(String, Vec<(String, f64)>)> = None;
        let mut saw_robot = false;
        for tag in &tags {
            let line = tag.line;
            let attr = |k: &str| tag.attr(k).map(str::to_string);
            match (tag.name, tag.closing) {
                ("robot", false) => {
                    saw_robot = true;
                    out.robot_name = attr("name").unwrap_or_default();
                }
                ("disable_collisions", false) => match (attr("link1"), attr("link2")) {
                    (Some(a), Some(b)) => out.disabled.push((a, b)),
                    _ => {
                        return Err(bad(format!(
                            "line {line}: <disable_collisions> without link1/link2"
                        )))
                    }
                },
                ("group_state", false) => {
                    let name = attr("name")
                        .ok_or_else(|| bad(format!("line {line}: <group_state> without name")))?;
                    if tag.self_closing {
                        out.states.push((name, Vec::new()));
                    } else {
                        state = Some((name, Vec::new()));
                    }
                }
                ("group_state", true) => {
                    if let Some(s) = state.take() {
                        match out.states.iter_mut().find(|(n, _)| *n == s.0) {
                            // Several group_states with one name (one per group) are merged.
                            Some(existing) => existing.1.extend(s.1),
                            None => out.states.push(s),
                        }
                    }
                }
                ("joint", false) => {
                    if let Some((_, vals)) = state.as_mut() {
                        let n = attr("name")
                            .ok_or_else(|| bad(format!("line {line}: <joint> without name")))?;
                        let v = attr("value").ok_or_else(|| {
                            bad(format!("line {line}: <joint name=\"{n}\"> without value"))
                        })?;
                        let first = v.split_whitespace().next().unwrap_or("");
                        let x: f64 = first.parse().map_err(|_| {
                            bad(format!("line {line}: joint `{n}`: bad value `{v}`"))
                        })?;
                        if !x.is_finite() {
                            return Err(bad(format!("line {line}: joint `{n}`: non-finite value")));
                        }
                        vals.push((n, x));
                    }
                }
                _ => {}
            }
        }
        if !saw_robot {
            return Err(bad("no <robot> element".into()));
        }
        Ok(out)
    }
}
