//! `postura.Scenario`: a scenario kept as its TOML table (and its original text while it
//! is unedited), read by the library's scenario reader when it is solved.
use crate::convert::{dict_to_table, from_toml, table_to_dict, to_toml};
use crate::error;
use postura_posture::{parse_scenario, PostureSpec, ScenarioOptions, DEFAULT_SCENARIO};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyString, PyTuple};
use std::path::PathBuf;
use std::sync::Mutex;
use toml::{Table, Value};

/// What a solve needs from a scenario, detached from Python: a parsed spec, or the text to
/// parse (in a worker thread for `solve_many`).
#[derive(Clone)]
pub(crate) enum SpecSource {
    /// Already parsed.
    Parsed(Box<PostureSpec>),
    /// TOML text, its name in errors (and folder for relative paths), and the robots root.
    Text {
        text: String,
        file: String,
        robots: Option<PathBuf>,
    },
}

impl SpecSource {
    /// The spec (parsing the text with the library's reader); errors carry its message.
    pub(crate) fn into_spec(self) -> Result<PostureSpec, String> {
        match self {
            SpecSource::Parsed(s) => Ok(*s),
            SpecSource::Text { text, file, robots } => {
                parse_scenario(&text, &file, &ScenarioOptions::resolve(robots))
                    .map_err(|e| e.to_string())
            }
        }
    }
}

#[derive(Clone)]
struct State {
    table: Table,
    /// The text it came from while it is unedited (errors then point at its lines).
    text: Option<String>,
    /// The file name in errors; its folder resolves relative robot paths.
    file: String,
    robots: Option<PathBuf>,
    /// The parsed spec, once solved (cleared by every edit).
    parsed: Option<PostureSpec>,
}

impl State {
    fn from_text(text: String, file: String, robots: Option<PathBuf>) -> PyResult<State> {
        // TOML syntax errors come from the scenario reader itself, with its message.
        let table: Table = match text.parse() {
            Ok(t) => t,
            Err(_) => {
                let e = parse_scenario(&text, &file, &ScenarioOptions::resolve(robots.clone()))
                    .err()
                    .map_or_else(|| format!("{file}: not a TOML table"), |e| e.to_string());
                return Err(error(e));
            }
        };
        Ok(State {
            table,
            text: Some(text),
            file,
            robots,
            parsed: None,
        })
    }

    fn edited(&mut self) -> &mut Table {
        self.text = None;
        self.parsed = None;
        &mut self.table
    }

    /// Fails on the first NaN in the scenario, naming its key path: no field takes NaN,
    /// and the reader does not check every one (task targets among them).
    fn check_nan(&self) -> PyResult<()> {
        fn walk(v: &Value, path: &str) -> Option<String> {
            match v {
                Value::Float(f) if f.is_nan() => Some(path.to_string()),
                Value::Array(a) => a
                    .iter()
                    .enumerate()
                    .find_map(|(i, x)| walk(x, &format!("{path}[{i}]"))),
                Value::Table(t) => t.iter().find_map(|(k, x)| {
                    walk(
                        x,
                        &if path.is_empty() {
                            k.clone()
                        } else {
                            format!("{path}.{k}")
                        },
                    )
                }),
                _ => None,
            }
        }
        match walk(&Value::Table(self.table.clone()), "") {
            Some(p) => Err(error(format!(
                "{}: {p}: must be a number, got NaN",
                self.file
            ))),
            None => Ok(()),
        }
    }

    /// The text and name the reader gets: the original while unedited.
    fn source_text(&self, solver: Option<&Table>) -> PyResult<(String, String)> {
        if let (Some(t), None) = (&self.text, solver) {
            return Ok((t.clone(), self.file.clone()));
        }
        let mut table = self.table.clone();
        if let Some(extra) = solver {
            let entry = table
                .entry("solver")
                .or_insert_with(|| Value::Table(Table::new()));
            let Value::Table(s) = entry else {
                return Err(error(format!("{}: solver: must be a table", self.file)));
            };
            for (k, v) in extra {
                s.insert(k.clone(), v.clone());
            }
        }
        let text = toml::to_string(&table)
            .map_err(|e| error(format!("{}: cannot write as TOML: {e}", self.file)))?;
        Ok((text, format!("{} (edited in Python)", self.file)))
    }

    fn array(&mut self, key: &str) -> PyResult<&mut Vec<Value>> {
        let file = self.file.clone();
        let entry = self
            .edited()
            .entry(key)
            .or_insert_with(|| Value::Array(Vec::new()));
        match entry {
            Value::Array(a) => Ok(a),
            _ => Err(error(format!("{file}: {key}: must be an array of tables"))),
        }
    }

    fn named(&mut self, key: &str, name: &str) -> PyResult<&mut Table> {
        let file = self.file.clone();
        let arr = self.array(key)?;
        arr.iter_mut()
            .filter_map(|v| v.as_table_mut())
            .find(|t| t.get("name").and_then(Value::as_str) == Some(name))
            .ok_or_else(|| error(format!("{file}: {key}: no entry named '{name}'")))
    }
}

/// A posture scenario: robots, environment objects, contacts, tasks, costs and solver
/// settings, with the keys of the TOML scenario format (see `examples/*.toml` and the
/// scenario reader's documentation).
///
/// Build it from a TOML file (`Scenario.from_file(path)`, or `Scenario(path)`), a TOML
/// string (`Scenario.from_toml(text)`), a dict with the same keys (`Scenario(d)` or
/// `Scenario.from_dict(d)`), or the built-in default (`Scenario()`: the built-in humanoid
/// on both feet with a hand on a wall). Edit it with `add_contact`, `add_task`,
/// `set_task_target`, `set_contact`, `set_solver`, item assignment (`s["gravity"] = ...`),
/// or `to_dict()` / `from_dict()`. It is read by the library's scenario reader when it is
/// solved (or `validate()`d), so errors name the file, line and field as the command line
/// does; once edited, the lines are those of `to_toml()`.
///
/// `robots` is the folder relative robot paths are looked up in (default:
/// `$POSTURA_ROBOTS`, else `$POSTURA_SHARED/robots`, else the scenario file's folder).
#[pyclass(module = "postura")]
pub struct Scenario {
    state: Mutex<State>,
}

fn robots_path(robots: Option<&Bound<'_, PyAny>>) -> PyResult<Option<PathBuf>> {
    robots
        .filter(|r| !r.is_none())
        .map(|r| r.extract::<PathBuf>())
        .transpose()
        .map_err(|_| error("robots: expected a path"))
}

fn fields(
    fields: Option<&Bound<'_, PyDict>>,
    kwargs: Option<&Bound<'_, PyDict>>,
    what: &str,
) -> PyResult<Table> {
    let mut t = match fields {
        Some(d) => dict_to_table(d, what)?,
        None => Table::new(),
    };
    if let Some(kw) = kwargs {
        t.extend(dict_to_table(kw, what)?);
    }
    Ok(t)
}

impl Scenario {
    fn wrap(state: State) -> Scenario {
        Scenario {
            state: Mutex::new(state),
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// What a solve needs, with extra `[solver]` keys if given (a parsed spec is reused
    /// when there are none).
    pub(crate) fn source(&self, solver: Option<&Table>) -> PyResult<SpecSource> {
        let st = self.lock();
        if let (Some(p), None) = (&st.parsed, solver) {
            return Ok(SpecSource::Parsed(Box::new(p.clone())));
        }
        st.check_nan()?;
        let (text, file) = st.source_text(solver)?;
        Ok(SpecSource::Text {
            text,
            file,
            robots: st.robots.clone(),
        })
    }

    /// Keeps a parsed spec for the next solves (unless edited meanwhile).
    pub(crate) fn remember(&self, spec: &PostureSpec, from: &SpecSource) {
        if let SpecSource::Text { .. } = from {
            let mut st = self.lock();
            if st.parsed.is_none() {
                st.parsed = Some(spec.clone());
            }
        }
    }

    /// The spec (parsed now or before), for single solves.
    pub(crate) fn spec(&self, solver: Option<&Table>) -> PyResult<PostureSpec> {
        let src = self.source(solver)?;
        let spec = src.clone().into_spec().map_err(error)?;
        if solver.is_none() {
            self.remember(&spec, &src);
        }
        Ok(spec)
    }
}

#[pymethods]
impl Scenario {
    /// `Scenario()`: the built-in default; `Scenario(dict)`: from a dict with the TOML
    /// keys; `Scenario(path)`: from a TOML file.
    #[new]
    #[pyo3(signature = (source=None, *, robots=None))]
    fn new(source: Option<&Bound<'_, PyAny>>, robots: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        match source {
            None => Self::default(robots),
            Some(s) if s.is_none() => Self::default(robots),
            Some(s) => {
                if let Ok(d) = s.cast::<PyDict>() {
                    return Self::from_dict(d, robots, "<dict>");
                }
                if let Ok(p) = s.extract::<PathBuf>() {
                    return Self::from_file(p, robots);
                }
                Err(error("Scenario(source): expected None, a dict or a path (Scenario.from_toml(text) for TOML text)"))
            }
        }
    }

    /// The built-in default scenario (`postura solve` without argument).
    #[staticmethod]
    #[pyo3(signature = (robots=None))]
    fn default(robots: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        let st = State::from_text(
            DEFAULT_SCENARIO.to_string(),
            "<built-in default scenario>".into(),
            robots_path(robots)?,
        )?;
        Ok(Self::wrap(st))
    }

    /// Reads a TOML scenario file (`robots`: root folder of relative robot paths).
    #[staticmethod]
    #[pyo3(signature = (path, robots=None))]
    fn from_file(path: PathBuf, robots: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        let name = path.display().to_string();
        let robots = robots_path(robots)?;
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            // The scenario reader's own message for an unreadable file.
            Err(e) => {
                let opts = ScenarioOptions::resolve(robots.clone());
                let msg = postura_posture::load_scenario(&path, &opts)
                    .err()
                    .map_or_else(|| format!("{name}: {e}"), |e| e.to_string());
                return Err(error(msg));
            }
        };
        Ok(Self::wrap(State::from_text(text, name, robots)?))
    }

    /// Parses a TOML scenario from a string (`name` names it in errors; its folder is
    /// where relative robot paths are looked up when `robots` does not have them).
    #[staticmethod]
    #[pyo3(signature = (text, name="<string>", robots=None))]
    fn from_toml(text: String, name: &str, robots: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        Ok(Self::wrap(State::from_text(
            text,
            name.into(),
            robots_path(robots)?,
        )?))
    }

    /// A scenario from a dict with the keys of the TOML format (lists of dicts for
    /// `robot`, `object`, `contact`, `task`, `cost`).
    #[staticmethod]
    #[pyo3(signature = (data, robots=None, name="<dict>"))]
    fn from_dict(
        data: &Bound<'_, PyDict>,
        robots: Option<&Bound<'_, PyAny>>,
        name: &str,
    ) -> PyResult<Self> {
        let table = dict_to_table(data, "")?;
        Ok(Self::wrap(State {
            table,
            text: None,
            file: name.to_string(),
            robots: robots_path(robots)?,
            parsed: None,
        }))
    }

    /// The scenario as a dict (a copy: edit it and build a new Scenario from it).
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        table_to_dict(py, &self.lock().table)
    }

    /// The scenario as TOML text (its original text while unedited).
    fn to_toml(&self) -> PyResult<String> {
        Ok(self.lock().source_text(None)?.0)
    }

    /// Reads the scenario with the library's reader (robots loaded, every field checked);
    /// raises `postura.Error` naming the file, line and field.
    fn validate(&self) -> PyResult<()> {
        self.spec(None).map(|_| ())
    }

    /// The name used in error messages.
    #[getter]
    fn name(&self) -> String {
        self.lock().file.clone()
    }

    /// Root folder of relative robot paths (None: the default lookup).
    #[getter]
    fn robots_root(&self) -> Option<PathBuf> {
        self.lock().robots.clone()
    }

    /// A top-level value (a copy), e.g. `s["contact"]`.
    fn __getitem__<'py>(&self, py: Python<'py>, key: &str) -> PyResult<Bound<'py, PyAny>> {
        match self.lock().table.get(key) {
            Some(v) => from_toml(py, v),
            None => Err(pyo3::exceptions::PyKeyError::new_err(key.to_string())),
        }
    }

    /// Sets a top-level value, e.g. `s["gravity"] = [0, 0, -9.8]`.
    fn __setitem__(&self, key: &str, value: &Bound<'_, PyAny>) -> PyResult<()> {
        let v = to_toml(value, key)?;
        self.lock().edited().insert(key.to_string(), v);
        Ok(())
    }

    /// Removes a top-level value.
    fn __delitem__(&self, key: &str) -> PyResult<()> {
        match self.lock().edited().remove(key) {
            Some(_) => Ok(()),
            None => Err(pyo3::exceptions::PyKeyError::new_err(key.to_string())),
        }
    }

    fn __contains__(&self, key: &str) -> bool {
        self.lock().table.contains_key(key)
    }

    /// The top-level keys.
    fn keys(&self) -> Vec<String> {
        self.lock().table.keys().cloned().collect()
    }

    /// Appends a `[[robot]]` (keys as in the TOML format).
    #[pyo3(signature = (fields=None, **kwargs))]
    fn add_robot(
        &self,
        fields: Option<&Bound<'_, PyDict>>,
        kwargs: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<()> {
        self.push("robot", fields, kwargs)
    }

    /// Appends an `[[object]]` of the environment.
    #[pyo3(signature = (fields=None, **kwargs))]
    fn add_object(
        &self,
        fields: Option<&Bound<'_, PyDict>>,
        kwargs: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<()> {
        self.push("object", fields, kwargs)
    }

    /// Appends a `[[contact]]`, e.g. `add_contact(name="left_hand", link="left_hand",
    /// type="fixed", position=[0.3, 0.4, 1.0])`.
    #[pyo3(signature = (fields=None, **kwargs))]
    fn add_contact(
        &self,
        fields: Option<&Bound<'_, PyDict>>,
        kwargs: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<()> {
        self.push("contact", fields, kwargs)
    }

    /// Appends a `[[task]]`, e.g. `add_task(type="position", link="head", target=[0, 0, 1.4])`.
    #[pyo3(signature = (fields=None, **kwargs))]
    fn add_task(
        &self,
        fields: Option<&Bound<'_, PyDict>>,
        kwargs: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<()> {
        self.push("task", fields, kwargs)
    }

    /// Appends a `[[cost]]`.
    #[pyo3(signature = (fields=None, **kwargs))]
    fn add_cost(
        &self,
        fields: Option<&Bound<'_, PyDict>>,
        kwargs: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<()> {
        self.push("cost", fields, kwargs)
    }

    /// Removes the contact of that name.
    fn remove_contact(&self, name: &str) -> PyResult<()> {
        let mut st = self.lock();
        let file = st.file.clone();
        let arr = st.array("contact")?;
        let before = arr.len();
        arr.retain(|v| v.get("name").and_then(Value::as_str) != Some(name));
        if arr.len() == before {
            return Err(error(format!("{file}: contact: no entry named '{name}'")));
        }
        Ok(())
    }

    /// Updates fields of the contact of that name, e.g. `set_contact("right_hand",
    /// position=[0.3, -0.4, 1.1])`.
    #[pyo3(signature = (name, **kwargs))]
    fn set_contact(&self, name: &str, kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<()> {
        let t = fields(None, kwargs, &format!("contact '{name}'"))?;
        self.lock().named("contact", name)?.extend(t);
        Ok(())
    }

    /// Updates fields of the environment object of that name (e.g. `point`).
    #[pyo3(signature = (name, **kwargs))]
    fn set_object(&self, name: &str, kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<()> {
        let t = fields(None, kwargs, &format!("object '{name}'"))?;
        self.lock().named("object", name)?.extend(t);
        Ok(())
    }

    /// Sets the target of task `index` (in the order of the `[[task]]` entries): `target`
    /// of a position or gaze task; for a CoM task, `lower` and `upper` both.
    fn set_task_target(&self, index: usize, target: &Bound<'_, PyAny>) -> PyResult<()> {
        let v = to_toml(target, &format!("task[{index}].target"))?;
        let mut st = self.lock();
        let file = st.file.clone();
        let arr = st.array("task")?;
        let n = arr.len();
        let task = arr
            .get_mut(index)
            .and_then(Value::as_table_mut)
            .ok_or_else(|| error(format!("{file}: task[{index}]: no such task ({n} tasks)")))?;
        if task.get("type").and_then(Value::as_str) == Some("com") {
            task.insert("lower".into(), v.clone());
            task.insert("upper".into(), v);
        } else {
            task.insert("target".into(), v);
        }
        Ok(())
    }

    /// Sets `[solver]` keys, e.g. `set_solver(max_iterations=100, hessian_update="sr1")`.
    #[pyo3(signature = (**kwargs))]
    fn set_solver(&self, kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<()> {
        let t = fields(None, kwargs, "solver")?;
        let mut st = self.lock();
        let file = st.file.clone();
        let entry = st
            .edited()
            .entry("solver")
            .or_insert_with(|| Value::Table(Table::new()));
        match entry {
            Value::Table(s) => {
                s.extend(t);
                Ok(())
            }
            _ => Err(error(format!("{file}: solver: must be a table"))),
        }
    }

    /// Sets initial joint values (`initial_joints`) of robot `robot` (index or name).
    #[pyo3(signature = (joints, robot=None))]
    fn set_initial_joints(
        &self,
        joints: &Bound<'_, PyDict>,
        robot: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<()> {
        let t = dict_to_table(joints, "initial_joints")?;
        let mut st = self.lock();
        let file = st.file.clone();
        let robots = st.array("robot")?;
        let idx = match robot {
            None => 0,
            Some(r) if r.is_instance_of::<PyString>() => {
                let name: String = r.extract()?;
                robots
                    .iter()
                    .position(|v| v.get("name").and_then(Value::as_str) == Some(&name))
                    .ok_or_else(|| error(format!("{file}: robot: no entry named '{name}'")))?
            }
            Some(r) => r.extract()?,
        };
        let rt = robots
            .get_mut(idx)
            .and_then(Value::as_table_mut)
            .ok_or_else(|| error(format!("{file}: robot[{idx}]: no such robot")))?;
        let entry = rt
            .entry("initial_joints")
            .or_insert_with(|| Value::Table(Table::new()));
        match entry {
            Value::Table(j) => {
                j.extend(t);
                Ok(())
            }
            _ => Err(error(format!(
                "{file}: robot[{idx}].initial_joints: must be a table"
            ))),
        }
    }

    /// A copy (edits to it leave this one as it is).
    fn copy(&self) -> Self {
        Self::wrap(self.lock().clone())
    }

    fn __copy__(&self) -> Self {
        self.copy()
    }

    fn __deepcopy__(&self, _memo: &Bound<'_, PyAny>) -> Self {
        self.copy()
    }

    /// Pickling (Ray, multiprocessing): the TOML text, name and robots root.
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyTuple>> {
        let py = slf.py();
        let me = slf.borrow();
        let st = me.lock();
        let text = st.source_text(None)?.0;
        let ctor = py.get_type::<Scenario>().getattr("from_toml")?;
        let args = (text, st.file.clone(), st.robots.clone()).into_pyobject(py)?;
        PyTuple::new(py, [ctor.into_any(), args.into_any()])
    }

    fn __repr__(&self) -> String {
        let st = self.lock();
        let count = |k: &str| {
            st.table
                .get(k)
                .and_then(Value::as_array)
                .map_or(0, Vec::len)
        };
        format!(
            "Scenario({}: {} robot(s), {} object(s), {} contact(s), {} task(s), {} cost(s){})",
            st.file,
            count("robot"),
            count("object"),
            count("contact"),
            count("task"),
            count("cost"),
            if st.text.is_none() { ", edited" } else { "" }
        )
    }
}

impl Scenario {
    fn push(
        &self,
        key: &str,
        f: Option<&Bound<'_, PyDict>>,
        kwargs: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<()> {
        let mut st = self.lock();
        let n = st
            .table
            .get(key)
            .and_then(Value::as_array)
            .map_or(0, Vec::len);
        let t = fields(f, kwargs, &format!("{key}[{n}]"))?;
        st.array(key)?.push(Value::Table(t));
        Ok(())
    }
}
