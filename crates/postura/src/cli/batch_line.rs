//! One line of a `postura solve --batch` problem file: which scenario, and the overrides
//! of its start posture, contact targets, centre-of-mass bounds and seed
//! (docs/formats.md, "Batch problems").
use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};
use postura_posture::{
    load_scenario, parse_scenario, shared_collision_model, ContactGeometry, PostureSpec,
    ScenarioOptions, Support, TaskSpec, DEFAULT_SCENARIO,
};
use rand::{Rng, SeedableRng};
use serde_json::{Map, Value};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// A problem read from a line, ready to build.
pub struct BatchProblem {
    /// Line number in the problem file (1-based).
    pub line: usize,
    /// The line's `id`, if given.
    pub id: Value,
    /// Index of its scenario in the cache (problems of one scenario share a solver).
    pub scenario: usize,
    /// The scenario with the line's overrides applied.
    pub spec: PostureSpec,
}

/// The keys a line may have.
const KEYS: &[&str] = &[
    "id",
    "scenario",
    "scenario_toml",
    "start",
    "targets",
    "seed",
    "perturbation",
];

/// Parsed scenarios, by path or inline text, with their collision models built once.
#[derive(Default)]
pub struct ScenarioCache {
    specs: Vec<PostureSpec>,
    index: HashMap<String, usize>,
}

impl ScenarioCache {
    fn get(
        &mut self,
        key: String,
        load: impl FnOnce() -> Result<PostureSpec, String>,
    ) -> Result<usize, String> {
        if let Some(&i) = self.index.get(&key) {
            return Ok(i);
        }
        let mut spec = load()?;
        // The collision shapes are built here once instead of at every build.
        let env = spec
            .environment
            .iter()
            .any(|o| o.collision_margin.is_some());
        for r in &mut spec.robots {
            if r.collision.is_none() && (r.self_collision.is_some() || env) {
                let cm = shared_collision_model(&r.model)
                    .map_err(|e| format!("robot '{}' collision: {e}", r.name))?;
                r.collision = Some(cm);
            }
        }
        self.specs.push(spec);
        self.index.insert(key, self.specs.len() - 1);
        Ok(self.specs.len() - 1)
    }
}

/// Reads line `line` (1-based) of the problem file `file`: an error names the line and
/// the field.
pub fn parse_line(
    text: &str,
    line: usize,
    file: &Path,
    opts: &ScenarioOptions,
    cache: &mut ScenarioCache,
) -> Result<BatchProblem, String> {
    let at = |field: &str, msg: String| format!("{}:{line}: `{field}`: {msg}", file.display());
    let v: Value = serde_json::from_str(text)
        .map_err(|e| format!("{}:{line}: not a JSON object: {e}", file.display()))?;
    let obj = v
        .as_object()
        .ok_or_else(|| format!("{}:{line}: expected a JSON object", file.display()))?;
    if let Some(k) = obj.keys().find(|k| !KEYS.contains(&k.as_str())) {
        return Err(at(k, format!("unknown key (keys: {})", KEYS.join(", "))));
    }
    let scenario = match (obj.get("scenario"), obj.get("scenario_toml")) {
        (Some(_), Some(_)) => {
            return Err(at(
                "scenario",
                "give `scenario` (a path) or `scenario_toml`, not both".into(),
            ))
        }
        (Some(p), None) => {
            let p = p
                .as_str()
                .ok_or_else(|| at("scenario", "expected a path".into()))?;
            let path = resolve(p, file);
            let key = format!("path:{}", path.display());
            cache.get(key, || {
                load_scenario(&path, opts).map_err(|e| e.to_string())
            })
        }
        (None, Some(t)) => {
            let t = t
                .as_str()
                .ok_or_else(|| at("scenario_toml", "expected a TOML string".into()))?;
            let name = format!("{}:{line} scenario_toml", file.display());
            cache.get(format!("toml:{t}"), || {
                parse_scenario(t, &name, opts).map_err(|e| e.to_string())
            })
        }
        (None, None) => cache.get("builtin".into(), || {
            parse_scenario(DEFAULT_SCENARIO, "<built-in default scenario>", opts)
                .map_err(|e| e.to_string())
        }),
    }
    .map_err(|e| format!("{}:{line}: scenario: {e}", file.display()))?;
    let mut spec = cache.specs[scenario].clone();
    if let Some(s) = obj.get("start") {
        let list = match s {
            Value::Array(a) => a.clone(),
            other => vec![other.clone()],
        };
        for (k, st) in list.iter().enumerate() {
            let f = if matches!(s, Value::Array(_)) {
                format!("start[{k}]")
            } else {
                "start".into()
            };
            apply_start(&mut spec, st, &f).map_err(|(fld, m)| at(&fld, m))?;
        }
    }
    if let Some(t) = obj.get("targets") {
        apply_targets(&mut spec, t).map_err(|(fld, m)| at(&fld, m))?;
    }
    let perturbation = match obj.get("perturbation") {
        None => 0.1,
        Some(p) => p
            .as_f64()
            .filter(|p| p.is_finite() && *p >= 0.0)
            .ok_or_else(|| at("perturbation", "expected a number >= 0 (rad)".into()))?,
    };
    if let Some(s) = obj.get("seed") {
        let seed = s
            .as_u64()
            .ok_or_else(|| at("seed", "expected an integer >= 0".into()))?;
        perturb(&mut spec, seed, perturbation);
    } else if obj.contains_key("perturbation") {
        return Err(at("perturbation", "applies with a `seed`".into()));
    }
    Ok(BatchProblem {
        line,
        id: obj.get("id").cloned().unwrap_or(Value::Null),
        scenario,
        spec,
    })
}

/// A scenario path: absolute as is, else beside the problem file when it is there, else
/// as given (from the working directory).
fn resolve(p: &str, file: &Path) -> PathBuf {
    let path = Path::new(p);
    if path.is_absolute() {
        return path.to_path_buf();
    }
    match file.parent() {
        Some(d) if d.join(path).is_file() => d.join(path),
        _ => path.to_path_buf(),
    }
}

type FieldError = (String, String);

fn num(v: &Value, f: &str) -> Result<f64, FieldError> {
    v.as_f64()
        .filter(|x| x.is_finite())
        .ok_or_else(|| (f.to_string(), format!("expected a finite number, got {v}")))
}

fn vec3(v: &Value, f: &str) -> Result<Vector3<f64>, FieldError> {
    match v.as_array() {
        Some(a) if a.len() == 3 => Ok(Vector3::new(num(&a[0], f)?, num(&a[1], f)?, num(&a[2], f)?)),
        _ => Err((f.to_string(), format!("expected 3 numbers, got {v}"))),
    }
}

fn rotation(v: &Value, f: &str) -> Result<Matrix3<f64>, FieldError> {
    match v.as_array() {
        Some(a) if a.len() == 4 => {
            let q = Quaternion::new(
                num(&a[0], f)?,
                num(&a[1], f)?,
                num(&a[2], f)?,
                num(&a[3], f)?,
            );
            if q.norm().is_nan() || q.norm() <= 1e-9 {
                return Err((f.to_string(), "zero quaternion".into()));
            }
            Ok(*UnitQuaternion::from_quaternion(q)
                .to_rotation_matrix()
                .matrix())
        }
        _ => Err((
            f.to_string(),
            format!("expected 4 numbers (w, x, y, z), got {v}"),
        )),
    }
}

fn object<'a>(v: &'a Value, f: &str) -> Result<&'a Map<String, Value>, FieldError> {
    v.as_object()
        .ok_or_else(|| (f.to_string(), "expected an object".into()))
}

/// `start`: a robot's (`robot`, default the first) base placement and joint values.
fn apply_start(spec: &mut PostureSpec, st: &Value, f: &str) -> Result<(), FieldError> {
    let o = object(st, f)?;
    if let Some(k) = o
        .keys()
        .find(|k| !["robot", "base", "joints"].contains(&k.as_str()))
    {
        return Err((
            format!("{f}.{k}"),
            "unknown key (robot, base, joints)".into(),
        ));
    }
    let ri = match o.get("robot") {
        None => 0,
        Some(n) => {
            let n = n.as_str().unwrap_or("");
            spec.robots
                .iter()
                .position(|r| r.name == n)
                .ok_or_else(|| {
                    (
                        format!("{f}.robot"),
                        format!("no robot '{n}' in the scenario"),
                    )
                })?
        }
    };
    let Some(r) = spec.robots.get_mut(ri) else {
        return Err((f.to_string(), "the scenario has no robot".into()));
    };
    if let Some(b) = o.get("base") {
        let bo = object(b, &format!("{f}.base"))?;
        if r.model.is_free_flyer() {
            if let Some(t) = bo.get("translation") {
                let t = vec3(t, &format!("{f}.base.translation"))?;
                r.initial[..3].copy_from_slice(t.as_slice());
            }
            if let Some(q) = bo.get("rotation_wxyz") {
                let m = rotation(q, &format!("{f}.base.rotation_wxyz"))?;
                r.initial[3..12].copy_from_slice(m.as_slice());
            }
            r.initial_base_given = true;
        }
    }
    if let Some(js) = o.get("joints") {
        let off = r.model.base_repr();
        for (name, v) in object(js, &format!("{f}.joints"))? {
            let fj = format!("{f}.joints.{name}");
            let j = r.model.joint_index(name).map_err(|_| {
                (
                    fj.clone(),
                    format!("no joint '{name}' in robot '{}'", r.name),
                )
            })?;
            r.initial[off + j] = num(v, &fj)?;
        }
    }
    if let Some(bs) = o.get("ball_joints") {
        for (name, v) in object(bs, &format!("{f}.ball_joints"))? {
            let fb = format!("{f}.ball_joints.{name}");
            let b = r.model.ball_index(name).map_err(|_| {
                (
                    fb.clone(),
                    format!("no ball joint '{name}' in robot '{}'", r.name),
                )
            })?;
            let m = rotation(v, &fb)?;
            let model = r.model.clone();
            model.set_ball_rotation(&mut r.initial, b, &m);
        }
    }
    Ok(())
}

/// `targets`: per fixed contact its `position` (and `rotation_wxyz`: a unilateral
/// contact's normal becomes its z axis), or a position alone; `com`: the bounds of the
/// first centre-of-mass task.
fn apply_targets(spec: &mut PostureSpec, t: &Value) -> Result<(), FieldError> {
    for (name, v) in object(t, "targets")? {
        let f = format!("targets.{name}");
        if name == "com" {
            let o = object(v, &f)?;
            let task = spec.tasks.iter_mut().find_map(|t| match t {
                TaskSpec::Com { lower, upper, .. } => Some((lower, upper)),
                _ => None,
            });
            let Some((lower, upper)) = task else {
                return Err((f, "the scenario has no centre-of-mass task".into()));
            };
            let bound = |k: &str| -> Result<Option<[f64; 3]>, FieldError> {
                match o.get(k) {
                    None => Ok(None),
                    Some(b) => match b.as_array() {
                        Some(a) if a.len() == 3 => {
                            let mut out = [0.0; 3];
                            for (i, x) in a.iter().enumerate() {
                                // null is an infinite bound.
                                out[i] = match x {
                                    Value::Null if k == "lower" => f64::NEG_INFINITY,
                                    Value::Null => f64::INFINITY,
                                    x => num(x, &format!("{f}.{k}"))?,
                                };
                            }
                            Ok(Some(out))
                        }
                        _ => Err((format!("{f}.{k}"), "expected 3 numbers or nulls".into())),
                    },
                }
            };
            if let Some(l) = bound("lower")? {
                *lower = l;
            }
            if let Some(u) = bound("upper")? {
                *upper = u;
            }
            continue;
        }
        let Some(c) = spec.contacts.iter_mut().find(|c| &c.name == name) else {
            return Err((f, "no such contact (or `com`) in the scenario".into()));
        };
        let ContactGeometry::Fixed {
            position,
            rotation: rot,
        } = &mut c.geometry
        else {
            return Err((
                f,
                format!("contact '{name}' is not fixed: only fixed contacts take a target"),
            ));
        };
        if v.is_array() {
            *position = vec3(v, &f)?;
            continue;
        }
        let o = object(v, &f)?;
        if let Some(p) = o.get("position") {
            *position = vec3(p, &format!("{f}.position"))?;
        }
        if let Some(q) = o.get("rotation_wxyz") {
            let r = rotation(q, &format!("{f}.rotation_wxyz"))?;
            *rot = Some(r);
            // A unilateral contact pushes along its new target's z axis.
            if let Support::Unilateral { normal, .. } = &mut c.support {
                *normal = r.column(2).into_owned();
            }
        }
    }
    Ok(())
}

/// `seed`: every joint of every robot's start moved by a uniform draw in
/// [−perturbation, perturbation] (rad or m), kept within its limits.
fn perturb(spec: &mut PostureSpec, seed: u64, perturbation: f64) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    for r in &mut spec.robots {
        let off = r.model.base_repr();
        for (j, info) in r.model.joints().iter().enumerate() {
            let d: f64 = if perturbation > 0.0 {
                rng.gen_range(-perturbation..=perturbation)
            } else {
                0.0
            };
            let x = r.initial[off + j] + d;
            r.initial[off + j] = if info.lower <= info.upper {
                x.clamp(info.lower, info.upper)
            } else {
                x
            };
        }
    }
}
