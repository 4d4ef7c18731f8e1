//! TOML scenario files: robots, environment, contacts, tasks, costs and solver settings,
//! turned into a [`PostureSpec`]. Every error names the file, the line and the field.
//!
//! The format — every section and key with its type, unit, default and meaning, and
//! complete examples — is documented in `docs/scenario.md`; the test
//! `tests/scenario_reference.rs` checks that it and this reader accept the same keys.
//! One submodule reads each section; `toml_types` holds their serde tables.

mod contacts;
mod costs;
mod force_tasks;
mod objects;
mod robots;
mod solver;
mod tasks;
mod toml_types;

pub use contacts::MAX_PYRAMID_FACES;

use crate::problem::*;
use nalgebra::{Matrix3, Vector3};
use postura_robot::Model;
use std::path::{Path, PathBuf};
use toml::Spanned;
use toml_types::FileToml;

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
    let mut spec = PostureSpec {
        settings: solver::posture_settings(&ctx, &doc.solver)?,
        ..PostureSpec::default()
    };
    if doc.robot.is_empty() {
        return ctx.err(0, "robot", "a scenario needs at least one [[robot]]");
    }
    let gravity = doc.gravity.map(v).unwrap_or(Vector3::new(0.0, 0.0, -9.81));
    if !gravity.iter().all(|g| g.is_finite()) {
        return ctx.err(0, "gravity", "must be finite");
    }
    for (i, r) in doc.robot.iter().enumerate() {
        let robot = robots::parse_robot(&ctx, i, r, gravity, &spec.robots)?;
        spec.robots.push(robot);
    }
    for (i, o) in doc.object.iter().enumerate() {
        let object = objects::parse_object(&ctx, i, o, &spec.robots, &spec.environment)?;
        spec.environment.push(object);
    }
    let raw: toml::Table = toml::from_str(text).unwrap_or_default();
    for (i, c) in doc.contact.iter().enumerate() {
        let item = format!("contact[{i}] '{}'", c.name.get_ref());
        type_keys(&ctx, &raw, ("contact", i, &item), &c.kind, contacts::KEYS)?;
        let contact = contacts::parse_contact(&ctx, i, c, &spec)?;
        spec.contacts.push(contact);
    }
    for (i, t) in doc.task.iter().enumerate() {
        let item = format!("task[{i}] ({})", t.kind.get_ref());
        type_keys(&ctx, &raw, ("task", i, &item), &t.kind, tasks::KEYS)?;
        let task = if force_tasks::is_force_task(t) {
            force_tasks::parse_force_task(&ctx, i, t, &spec)?
        } else {
            tasks::parse_task(&ctx, i, t, &spec.robots)?
        };
        spec.tasks.push(task);
    }
    for (i, c) in doc.cost.iter().enumerate() {
        let item = format!("cost[{i}] ({})", c.kind.get_ref());
        type_keys(&ctx, &raw, ("cost", i, &item), &c.kind, costs::KEYS)?;
        let cost = costs::parse_cost(&ctx, i, c, &spec)?;
        spec.costs.push(cost);
    }
    Ok(spec)
}

/// The file being read: its name and text (for error locations) and where its relative
/// paths resolve.
struct Ctx<'a> {
    file: &'a str,
    text: &'a str,
    dir: PathBuf,
    robots_root: Option<PathBuf>,
}

impl Ctx<'_> {
    /// The 1-based line of a byte offset.
    fn line(&self, offset: usize) -> usize {
        self.text[..offset.min(self.text.len())]
            .bytes()
            .filter(|b| *b == b'\n')
            .count()
            + 1
    }

    /// An error at `offset` on `field`.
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

    /// A path of the file: absolute as is; relative under the robots root when it exists
    /// there (or nowhere beside the file), else beside the file.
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

/// The rotation of a (w, x, y, z) quaternion, normalized; `None` when zero or not finite.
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

/// The index of the robot named by `r` (`field` in errors, `at` its table); may be
/// omitted when there is one robot.
/// The keys of each type of a table kind: (types, the keys they read besides `type`).
pub(super) type KeysByType = &'static [(&'static [&'static str], &'static [&'static str])];

/// Refuses a key of table `section[i]` (named `item` in errors) that its `type` does not
/// read (a key of another type has no effect and is a mistake). Unknown types are left to
/// the table's reader.
fn type_keys(
    ctx: &Ctx<'_>,
    raw: &toml::Table,
    (section, i, item): (&str, usize, &str),
    kind: &Spanned<String>,
    by_type: KeysByType,
) -> Result<(), ScenarioError> {
    let Some(keys) = by_type
        .iter()
        .find(|(types, _)| types.contains(&kind.get_ref().as_str()))
        .map(|(_, k)| *k)
    else {
        return Ok(());
    };
    let Some(table) = raw
        .get(section)
        .and_then(|a| a.as_array())
        .and_then(|a| a.get(i))
        .and_then(|t| t.as_table())
    else {
        return Ok(());
    };
    for key in table.keys() {
        if key != "type" && !keys.contains(&key.as_str()) {
            return ctx.err(
                kind.span().start,
                format!("{item}.{key}"),
                format!(
                    "does not apply to a '{}' {section} (its keys: type, {})",
                    kind.get_ref(),
                    keys.join(", ")
                ),
            );
        }
    }
    Ok(())
}

fn robot_index(
    ctx: &Ctx<'_>,
    robots: &[RobotSpec],
    field: &str,
    r: &Option<Spanned<String>>,
    at: usize,
) -> Result<usize, ScenarioError> {
    match r {
        None if robots.len() == 1 => Ok(0),
        None => ctx.err(at, field, "several robots: name the robot"),
        Some(n) => match robots.iter().position(|x| &x.name == n.get_ref()) {
            Some(i) => Ok(i),
            None => ctx.err(
                n.span().start,
                field,
                format!("unknown robot '{}'", n.get_ref()),
            ),
        },
    }
}

/// The index of link `l` in `model` (`field` in errors).
fn link_index(
    ctx: &Ctx<'_>,
    field: &str,
    model: &Model,
    l: &Spanned<String>,
) -> Result<usize, ScenarioError> {
    model.link_index(l.get_ref()).or_else(|_| {
        ctx.err(
            l.span().start,
            field,
            format!("no link '{}' in robot '{}'", l.get_ref(), model.name()),
        )
    })
}

/// A frame in a link: `frame_rotation_wxyz` (default identity) and `offset` (`f` names
/// the table, `at` where its errors point).
fn link_frame(
    ctx: &Ctx<'_>,
    at: usize,
    f: &str,
    frame_rotation_wxyz: Option<[f64; 4]>,
    offset: [f64; 3],
) -> Result<(Matrix3<f64>, Vector3<f64>), ScenarioError> {
    let rot = match frame_rotation_wxyz {
        Some(q) => quat(q).map_or_else(
            || ctx.err(at, format!("{f}.frame_rotation_wxyz"), "zero quaternion"),
            Ok,
        )?,
        None => Matrix3::identity(),
    };
    Ok((rot, v(offset)))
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
pub const DEFAULT_SCENARIO: &str = include_str!("../default_scenario.toml");
