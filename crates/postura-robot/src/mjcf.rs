//! MJCF (MuJoCo XML) documents: `<include>` expansion, `<compiler>` settings,
//! `<default>` classes and the attribute values of elements (numbers, orientations).
//! The body tree becomes a [`Model`] in [`crate::mjcf_body`].
//!
//! Conventions follow the MuJoCo XML reference: angles in degrees unless
//! `<compiler angle="radian">`, quaternions `w x y z`, Euler angles in the sequence of
//! `eulerseq` (lower case: axes that move with the frame), `meshdir` relative to the
//! model file.
use crate::error::RobotError;
use crate::model::{LoadOptions, Model};
use crate::spatial::axis_angle;
use crate::xml::Element;
use nalgebra::{Matrix3, Vector3};
use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::{Path, PathBuf};

/// Deepest `<include>` chain accepted (a file including itself would recurse forever).
const MAX_INCLUDE_DEPTH: usize = 16;

/// How `<compiler inertiafromgeom>` asks body inertias to be found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum FromGeom {
    /// From the geoms when the body has no `<inertial>` (MuJoCo's default, `auto`).
    Auto,
    /// Always from the geoms.
    Always,
    /// Never (bodies without `<inertial>` are massless).
    Never,
}

/// The document and what its `<compiler>`, `<default>` and `<asset>` sections say.
pub(crate) struct Doc {
    /// The main file (errors name it).
    pub file: PathBuf,
    /// Top-level elements of `<mujoco>`, includes expanded.
    pub sections: Vec<Element>,
    pub degrees: bool,
    /// Euler sequence: axis indices and whether the axes move with the frame.
    pub eulerseq: ([usize; 3], bool),
    pub autolimits: bool,
    pub from_geom: FromGeom,
    pub settotalmass: Option<f64>,
    pub boundmass: f64,
    /// Default classes: class → element name → attributes (parents merged in).
    pub defaults: HashMap<String, HashMap<String, Vec<(String, String)>>>,
    /// Mesh assets: name → (file, scale).
    pub meshes: HashMap<String, (PathBuf, Vector3<f64>)>,
    /// Ignored or approximated content, by category → names (reported as warnings).
    pub ignored: BTreeMap<String, BTreeSet<String>>,
    pub model_name: String,
}

impl Doc {
    /// An error naming the main file and the element's line.
    pub fn err(&self, e: &Element, msg: impl std::fmt::Display) -> RobotError {
        RobotError::Mjcf {
            file: self.file.clone(),
            message: format!("line {} <{}>: {msg}", e.line, e.name),
        }
    }

    /// Records something left out or approximated (see [`Doc::ignored`]).
    pub fn ignore(&mut self, category: &str, name: impl Into<String>) {
        self.ignored
            .entry(category.to_string())
            .or_default()
            .insert(name.into());
    }

    /// An attribute: the element's own, else its default class's (`class` attribute,
    /// else `class`, the enclosing `childclass` or `main`).
    pub fn get<'a>(&'a self, e: &'a Element, class: &str, key: &str) -> Option<&'a str> {
        if let Some(v) = e.attr(key) {
            return Some(v);
        }
        let class = e.attr("class").unwrap_or(class);
        let d = self.defaults.get(class)?;
        let find = |tag: &str| {
            d.get(tag)?
                .iter()
                .find(|(k, _)| k == key)
                .map(|(_, v)| v.as_str())
        };
        find(&e.name).or_else(|| {
            // Actuator shortcuts share the `general` defaults.
            is_actuator(&e.name).then(|| find("general")).flatten()
        })
    }

    /// Numbers of an attribute (None when absent); `n` is the count wanted (0: any).
    pub fn nums(
        &self,
        e: &Element,
        class: &str,
        key: &str,
        n: usize,
    ) -> Result<Option<Vec<f64>>, RobotError> {
        let Some(s) = self.get(e, class, key) else {
            return Ok(None);
        };
        let v: Vec<f64> = s
            .split_whitespace()
            .map(|t| t.parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|_| self.err(e, format!("attribute {key}=\"{s}\": not numbers")))?;
        if v.iter().any(|x| !x.is_finite()) || (n > 0 && v.len() != n) {
            return Err(self.err(
                e,
                format!(
                    "attribute {key}=\"{s}\": {} finite numbers expected",
                    if n > 0 { n.to_string() } else { "some".into() }
                ),
            ));
        }
        Ok(Some(v))
    }

    /// A 3-vector attribute, or `default`.
    pub fn vec3(
        &self,
        e: &Element,
        class: &str,
        key: &str,
        default: Vector3<f64>,
    ) -> Result<Vector3<f64>, RobotError> {
        Ok(self
            .nums(e, class, key, 3)?
            .map_or(default, |v| Vector3::new(v[0], v[1], v[2])))
    }

    /// An angle given in the compiler's unit, in radians.
    pub fn angle(&self, a: f64) -> f64 {
        if self.degrees {
            a.to_radians()
        } else {
            a
        }
    }

    /// The orientation of a frame element: `quat`, `axisangle`, `euler`, `xyaxes` or
    /// `zaxis` (at most one), identity when none is given.
    pub fn orientation(&self, e: &Element, class: &str) -> Result<Matrix3<f64>, RobotError> {
        let keys = ["quat", "axisangle", "euler", "xyaxes", "zaxis"];
        let given: Vec<&str> = keys
            .iter()
            .copied()
            .filter(|k| self.get(e, class, k).is_some())
            .collect();
        if given.len() > 1 {
            return Err(self.err(
                e,
                format!("several orientations given: {}", given.join(", ")),
            ));
        }
        let Some(&k) = given.first() else {
            return Ok(Matrix3::identity());
        };
        let zero = |what: &str| self.err(e, format!("{k}: zero {what}"));
        Ok(match k {
            "quat" => {
                let q = self.nums(e, class, k, 4)?.unwrap();
                let n = q.iter().map(|a| a * a).sum::<f64>().sqrt();
                if n < 1e-12 {
                    return Err(zero("quaternion"));
                }
                crate::spatial::quat_wxyz_to_matrix([q[0], q[1], q[2], q[3]])
            }
            "axisangle" => {
                let v = self.nums(e, class, k, 4)?.unwrap();
                let a = Vector3::new(v[0], v[1], v[2])
                    .try_normalize(1e-12)
                    .ok_or_else(|| zero("axis"))?;
                axis_angle(&a, self.angle(v[3]))
            }
            "euler" => {
                let v = self.nums(e, class, k, 3)?.unwrap();
                let (axes, moving) = self.eulerseq;
                let mut r = Matrix3::identity();
                for i in 0..3 {
                    let ri = axis_angle(&Vector3::ith(axes[i], 1.0), self.angle(v[i]));
                    r = if moving { r * ri } else { ri * r };
                }
                r
            }
            "xyaxes" => {
                let v = self.nums(e, class, k, 6)?.unwrap();
                let x = Vector3::new(v[0], v[1], v[2])
                    .try_normalize(1e-12)
                    .ok_or_else(|| zero("x axis"))?;
                let y = Vector3::new(v[3], v[4], v[5]);
                let y = (y - x * x.dot(&y))
                    .try_normalize(1e-12)
                    .ok_or_else(|| zero("y axis (or parallel to x)"))?;
                Matrix3::from_columns(&[x, y, x.cross(&y)])
            }
            _ => {
                let z = self.vec3(e, class, k, Vector3::z())?;
                z_to_vec(&z).ok_or_else(|| zero("axis"))?
            }
        })
    }
}

/// The smallest rotation taking +z to the direction of `v` (MuJoCo's `zaxis`).
pub(crate) fn z_to_vec(v: &Vector3<f64>) -> Option<Matrix3<f64>> {
    let v = v.try_normalize(1e-12)?;
    let z = Vector3::z();
    let c = z.cross(&v);
    let s = c.norm();
    let cos = z.dot(&v);
    Some(if s < 1e-14 {
        if cos > 0.0 {
            Matrix3::identity()
        } else {
            axis_angle(&Vector3::x(), std::f64::consts::PI)
        }
    } else {
        axis_angle(&(c / s), s.atan2(cos))
    })
}

/// True for the actuator element names.
pub(crate) fn is_actuator(name: &str) -> bool {
    matches!(
        name,
        "general"
            | "motor"
            | "position"
            | "velocity"
            | "intvelocity"
            | "damper"
            | "cylinder"
            | "muscle"
            | "adhesion"
    )
}

/// Reads a file as text, errors naming it.
fn read(path: &Path) -> Result<String, RobotError> {
    std::fs::read_to_string(path).map_err(|source| RobotError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Parses `text` (from `file`) and returns its `<mujoco>` root.
fn parse(file: &Path, text: &str) -> Result<Element, RobotError> {
    let root = crate::xml::tree(text).map_err(|message| RobotError::Mjcf {
        file: file.to_path_buf(),
        message,
    })?;
    if root.name != "mujoco" {
        return Err(RobotError::Mjcf {
            file: file.to_path_buf(),
            message: format!("root element is <{}>, not <mujoco>", root.name),
        });
    }
    Ok(root)
}

/// The children of `e` with every `<include file>` replaced by the top-level elements
/// of that file (paths relative to `dir`, the main file's directory, as MuJoCo does).
fn expand(e: Element, dir: &Path, depth: usize) -> Result<Element, RobotError> {
    let mut out = Vec::with_capacity(e.children.len());
    for c in e.children.iter().cloned() {
        if c.name == "include" {
            let f = c.attr("file").ok_or_else(|| RobotError::Mjcf {
                file: dir.to_path_buf(),
                message: format!("line {} <include> without file", c.line),
            })?;
            let path = dir.join(f);
            if depth >= MAX_INCLUDE_DEPTH {
                return Err(RobotError::Mjcf {
                    file: path,
                    message: format!("includes nested deeper than {MAX_INCLUDE_DEPTH}"),
                });
            }
            let sub = parse(&path, &read(&path)?)?;
            let sub = expand(sub, dir, depth + 1)?;
            out.extend(sub.children);
        } else {
            out.push(expand(c, dir, depth)?);
        }
    }
    Ok(Element { children: out, ..e })
}

/// Adds the classes of a `<default>` element and its nested ones.
fn add_defaults(
    doc: &mut Doc,
    e: &Element,
    inherited: &HashMap<String, Vec<(String, String)>>,
) -> Result<(), RobotError> {
    let class = e.attr("class").unwrap_or("main").to_string();
    let mut mine = inherited.clone();
    for c in e.children.iter().filter(|c| c.name != "default") {
        let slot = mine.entry(c.name.clone()).or_default();
        for (k, v) in &c.attrs {
            slot.retain(|(a, _)| a != k);
            slot.push((k.clone(), v.clone()));
        }
    }
    for c in e.children.iter().filter(|c| c.name == "default") {
        if c.attr("class").is_none() {
            return Err(doc.err(c, "nested <default> without class"));
        }
        add_defaults(doc, c, &mine)?;
    }
    doc.defaults.insert(class, mine);
    Ok(())
}

fn compiler(doc: &mut Doc, e: &Element) -> Result<(), RobotError> {
    for (k, v) in &e.attrs {
        match k.as_str() {
            "angle" => {
                doc.degrees = match v.as_str() {
                    "degree" => true,
                    "radian" => false,
                    _ => return Err(doc.err(e, format!("angle=\"{v}\" (degree or radian)"))),
                }
            }
            "eulerseq" => {
                let b = v.as_bytes();
                let ok = b.len() == 3
                    && (b.iter().all(|c| b"xyz".contains(c))
                        || b.iter().all(|c| b"XYZ".contains(c)));
                if !ok {
                    return Err(doc.err(e, format!("eulerseq=\"{v}\"")));
                }
                let ax = |c: u8| usize::from(c.to_ascii_lowercase() - b'x');
                doc.eulerseq = ([ax(b[0]), ax(b[1]), ax(b[2])], b[0].is_ascii_lowercase());
            }
            "autolimits" => doc.autolimits = v == "true",
            "inertiafromgeom" => {
                doc.from_geom = match v.as_str() {
                    "auto" => FromGeom::Auto,
                    "true" => FromGeom::Always,
                    "false" => FromGeom::Never,
                    _ => return Err(doc.err(e, format!("inertiafromgeom=\"{v}\""))),
                }
            }
            "settotalmass" | "boundmass" => {
                let m: f64 = v
                    .parse()
                    .ok()
                    .filter(|m: &f64| m.is_finite())
                    .ok_or_else(|| doc.err(e, format!("{k}=\"{v}\"")))?;
                if k == "boundmass" {
                    doc.boundmass = m;
                } else if m > 0.0 {
                    doc.settotalmass = Some(m);
                }
            }
            "meshdir" | "assetdir" | "texturedir" | "balanceinertia" | "boundinertia"
            | "discardvisual" | "strippath" | "fitaabb" | "usethread" | "exactmeshinertia"
            | "inertiagrouprange" | "fusestatic" | "alignfree" | "saveinertial" => {}
            "coordinate" if v == "local" => {}
            _ => doc.ignore("<compiler> attributes", format!("{k}=\"{v}\"")),
        }
    }
    Ok(())
}

/// Reads the mesh assets (files resolved against `meshdir`, else `assetdir`, relative
/// to `dir`).
fn assets(doc: &mut Doc, e: &Element, meshdir: &Path) -> Result<(), RobotError> {
    for c in &e.children {
        match c.name.as_str() {
            "mesh" => {
                let Some(file) = c.attr("file") else {
                    return Err(doc.err(c, "mesh without file (vertex lists are not read)"));
                };
                let path = meshdir.join(file);
                let name = c.attr("name").map(str::to_string).unwrap_or_else(|| {
                    Path::new(file)
                        .file_stem()
                        .map(|s| s.to_string_lossy().into_owned())
                        .unwrap_or_default()
                });
                let class = c.attr("class").unwrap_or("main").to_string();
                let scale = doc.vec3(c, &class, "scale", Vector3::repeat(1.0))?;
                doc.meshes.insert(name, (path, scale));
            }
            "texture" | "material" | "skin" => {}
            other => doc.ignore("assets", other.to_string()),
        }
    }
    Ok(())
}

/// Reads the MJCF file `path` (its includes, compiler, defaults and assets) and builds
/// the model.
pub(crate) fn load_file(path: &Path, options: &LoadOptions) -> Result<Model, RobotError> {
    let text = read(path)?;
    let dir = path.parent().unwrap_or(Path::new(".")).to_path_buf();
    load_str(&text, path, &dir, options)
}

/// Builds the model of MJCF `text` read from `file` (includes and meshes relative to
/// `dir`).
pub(crate) fn load_str(
    text: &str,
    file: &Path,
    dir: &Path,
    options: &LoadOptions,
) -> Result<Model, RobotError> {
    let root = parse(file, text)?;
    let model_name = root.attr("model").unwrap_or("mjcf").to_string();
    let root = expand(root, dir, 0)?;
    let mut doc = Doc {
        file: file.to_path_buf(),
        sections: Vec::new(),
        degrees: true,
        eulerseq: ([0, 1, 2], true),
        autolimits: true,
        from_geom: FromGeom::Auto,
        settotalmass: None,
        boundmass: 0.0,
        defaults: HashMap::new(),
        meshes: HashMap::new(),
        ignored: BTreeMap::new(),
        model_name,
    };
    let mut meshdir = dir.to_path_buf();
    for s in root.children.iter().filter(|s| s.name == "compiler") {
        compiler(&mut doc, s)?;
        if let Some(m) = s.attr("meshdir").or(s.attr("assetdir")) {
            meshdir = dir.join(m);
        }
    }
    doc.defaults.insert("main".into(), HashMap::new());
    for s in root.children.iter().filter(|s| s.name == "default") {
        let main = doc.defaults["main"].clone();
        add_defaults(&mut doc, s, &main)?;
    }
    for s in root.children.iter().filter(|s| s.name == "asset") {
        assets(&mut doc, s, &meshdir)?;
    }
    doc.sections = root.children;
    crate::mjcf_body::build(doc, options, dir)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn doc_of(text: &str) -> Doc {
        let root = parse(Path::new("t.xml"), text).unwrap();
        let mut doc = Doc {
            file: "t.xml".into(),
            sections: Vec::new(),
            degrees: true,
            eulerseq: ([0, 1, 2], true),
            autolimits: true,
            from_geom: FromGeom::Auto,
            settotalmass: None,
            boundmass: 0.0,
            defaults: HashMap::new(),
            meshes: HashMap::new(),
            ignored: BTreeMap::new(),
            model_name: "t".into(),
        };
        doc.defaults.insert("main".into(), HashMap::new());
        for s in root.children.iter().filter(|s| s.name == "default") {
            add_defaults(&mut doc, s, &HashMap::new()).unwrap();
        }
        doc.sections = root.children;
        doc
    }

    #[test]
    fn default_classes_inherit_and_elements_override() {
        let d = doc_of(
            r#"<mujoco><default><joint damping="1" range="0 1"/>
            <default class="a"><joint range="0 2"/><default class="b"><joint axis="1 0 0"/></default></default>
            </default></mujoco>"#,
        );
        let j = crate::xml::tree(r#"<joint class="b" range="0 3"/>"#).unwrap();
        assert_eq!(d.get(&j, "main", "range"), Some("0 3"));
        assert_eq!(d.get(&j, "main", "axis"), Some("1 0 0"));
        assert_eq!(d.get(&j, "main", "damping"), Some("1"));
        let j = crate::xml::tree(r#"<joint/>"#).unwrap();
        assert_eq!(d.get(&j, "a", "range"), Some("0 2"));
        assert_eq!(d.get(&j, "main", "range"), Some("0 1"));
    }

    #[test]
    fn orientations_agree() {
        let d = doc_of("<mujoco/>");
        let r = |s: &str| {
            d.orientation(&crate::xml::tree(s).unwrap(), "main")
                .unwrap()
        };
        let a = r(r#"<b axisangle="0 0 1 90"/>"#);
        let q = r(r#"<b quat="0.7071067811865476 0 0 0.7071067811865476"/>"#);
        let e = r(r#"<b euler="0 0 90"/>"#);
        let x = r(r#"<b xyaxes="0 1 0 -1 0 0"/>"#);
        for m in [q, e, x] {
            assert!((m - a).norm() < 1e-12, "{m} vs {a}");
        }
        let z = r(r#"<b zaxis="1 0 0"/>"#);
        assert!((z * Vector3::z() - Vector3::x()).norm() < 1e-12);
        assert!(d
            .orientation(
                &crate::xml::tree(r#"<b quat="1 0 0 0" euler="0 0 0"/>"#).unwrap(),
                "main"
            )
            .is_err());
    }
}
