//! `postura.Robot`: a robot model (URDF/SRDF) with forward kinematics, centre of mass,
//! inverse statics (paper Alg. 1) and conversions to Pinocchio's configuration vector.
use crate::convert::{floats, floats_n};
use crate::error;
use nalgebra::Vector3;
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1};
use postura_robot::{
    load_robot, read_mesh_file, CollisionModel, CollisionOptions, ConvexShape, Data,
    ExternalWrench, GeometrySpec, JointKind, Model, RootKind, ShapeKind,
};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyTuple};
use std::path::PathBuf;
use std::sync::Arc;

/// A robot model loaded from a URDF (with its SRDF for named postures and disabled
/// collision pairs), with a free-flying base unless `fixed_base=True`.
///
/// Configurations `q` are Postura's vector for Python: `[x, y, z, qw, qx, qy, qz,
/// joints..., balls...]` for a free-flying base (root link placement in the world, unit
/// quaternion w, x, y, z; joints in `joint_names` order; then, for an MJCF model with
/// ball joints, each one's rotation as a unit quaternion w, x, y, z in
/// `ball_joint_names` order), without the first seven numbers for a fixed base.
/// Wrenches are exerted on the robot, in world coordinates: dicts with `link`,
/// `point_world`, `force_world` and optionally `torque_world` (a pure couple).
#[pyclass(module = "postura", frozen)]
pub struct Robot {
    model: Arc<Model>,
    source: String,
    /// Movable joints in Pinocchio's order (indices into `model.joints()`).
    pin_order: Vec<usize>,
}

/// The movable joints in the order Pinocchio's URDF parser gives them: depth first from
/// the root link, the children of a link visited in the byte order of their joint names
/// (urdfdom keeps joints in a name-sorted map), fixed joints traversed but not counted.
fn pinocchio_order(model: &Model) -> Vec<usize> {
    let n_links = model.links().len();
    // children[link] = (joint name, child link), fixed joints included
    let mut children: Vec<Vec<(&str, usize)>> = vec![Vec::new(); n_links];
    for info in model.joints() {
        children[info.parent_link].push((&info.name, info.child_link));
    }
    for f in model.fixed_joints() {
        children[f.parent_link].push((&f.name, f.child_link));
    }
    for c in &mut children {
        c.sort_by(|a, b| a.0.cmp(b.0));
    }
    let mut order = Vec::with_capacity(model.joints().len());
    let mut stack: Vec<usize> = (0..n_links)
        .filter(|&l| model.links()[l].parent_joint.is_none())
        .collect();
    stack.reverse();
    while let Some(l) = stack.pop() {
        for &(_, child) in children[l].iter().rev() {
            stack.push(child);
        }
        // Pre-order: the joint into `l` is recorded when `l` is visited.
        if let Some(name) = &model.links()[l].parent_joint {
            if let Ok(j) = model.joint_index(name) {
                order.push(j);
            }
        }
    }
    order
}

impl Robot {
    fn wrap(model: Model, source: String) -> Robot {
        let pin_order = pinocchio_order(&model);
        Robot {
            model: Arc::new(model),
            source,
            pin_order,
        }
    }

    fn n_python_q(&self) -> usize {
        let base = if self.model.is_free_flyer() { 7 } else { 0 };
        base + self.model.joints().len() + 4 * self.model.ball_count()
    }

    /// The model's configuration (R^3 × SO(3) × R^n representation) from a Python `q`.
    fn repr_of(&self, q: &[f64]) -> PyResult<Vec<f64>> {
        let n = self.n_python_q();
        if q.len() != n {
            let balls = match self.model.ball_count() {
                0 => String::new(),
                b => format!(" + 4 × {b} ball-joint quaternions"),
            };
            return Err(error(format!(
                "q: expected {n} numbers ({}{} joints{balls}), got {}",
                if self.model.is_free_flyer() {
                    "7 for the base + "
                } else {
                    ""
                },
                self.model.joints().len(),
                q.len()
            )));
        }
        if let Some(i) = q.iter().position(|v| !v.is_finite()) {
            return Err(error(format!("q[{i}]: must be finite, got {}", q[i])));
        }
        let m = &self.model;
        let (t, r, joints) = if m.is_free_flyer() {
            ([q[0], q[1], q[2]], [q[3], q[4], q[5], q[6]], &q[7..])
        } else {
            ([0.0; 3], [1.0, 0.0, 0.0, 0.0], q)
        };
        let (joints, balls) = joints.split_at(m.nq());
        let named: Vec<(String, f64)> = m
            .joints()
            .iter()
            .zip(joints)
            .map(|(j, v)| (j.name.clone(), *v))
            .collect();
        let mut x = m.configuration_from_named(t, r, &named).map_err(error)?;
        for (b, w) in balls.chunks(4).enumerate() {
            let rot = ball_rotation(w, &format!("q: ball joint '{}'", m.ball_joints()[b].name))?;
            m.set_ball_rotation(&mut x, b, &rot);
        }
        Ok(x)
    }

    fn data_at(&self, q: &Bound<'_, PyAny>) -> PyResult<Data> {
        let x = self.repr_of(&floats(q, "q")?)?;
        let mut data = Data::new(&self.model);
        self.model
            .forward_kinematics(&mut data, &x)
            .map_err(error)?;
        Ok(data)
    }

    fn order(&self, joint_names: Option<Vec<String>>) -> PyResult<Vec<usize>> {
        match joint_names {
            None => Ok(self.pin_order.clone()),
            Some(names) => {
                let n = self.model.joints().len();
                if names.len() != n {
                    return Err(error(format!(
                        "joint_names: expected the {n} movable joints, got {} names",
                        names.len()
                    )));
                }
                names
                    .iter()
                    .map(|s| self.model.joint_index(s).map_err(error))
                    .collect()
            }
        }
    }

    /// Pinocchio's vector of a Python `q` (see `to_pinocchio_q`).
    pub(crate) fn pinocchio_q_of<'py>(
        &self,
        py: Python<'py>,
        q: &[f64],
        joint_names: Option<Vec<String>>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        self.repr_of(q)?;
        self.no_ball_joints("to_pinocchio_q")?;
        let order = self.order(joint_names)?;
        let free = self.model.is_free_flyer();
        let joints = if free { &q[7..] } else { q };
        let mut out = Vec::with_capacity(q.len() + 4);
        if free {
            let n = (q[3] * q[3] + q[4] * q[4] + q[5] * q[5] + q[6] * q[6]).sqrt();
            out.extend_from_slice(&q[..3]);
            out.extend_from_slice(&[q[4] / n, q[5] / n, q[6] / n, q[3] / n]);
        }
        for j in order {
            let v = joints[j];
            if self.model.joints()[j].kind == JointKind::Continuous {
                out.extend_from_slice(&[v.cos(), v.sin()]);
            } else {
                out.push(v);
            }
        }
        Ok(PyArray1::from_vec(py, out))
    }
}

#[pymethods]
impl Robot {
    /// Loads a URDF (`srdf`: optional SRDF file; `fixed_base`: attach the root link to the
    /// world instead of a free-flyer). `path` may be `"builtin:humanoid"`.
    #[staticmethod]
    #[pyo3(signature = (path, srdf=None, fixed_base=false))]
    fn from_urdf(path: PathBuf, srdf: Option<PathBuf>, fixed_base: bool) -> PyResult<Self> {
        let spec = path.to_string_lossy().into_owned();
        let root = if fixed_base {
            RootKind::Fixed
        } else {
            RootKind::FreeFlyer
        };
        let model = load_robot(&spec, srdf.as_deref(), root).map_err(error)?;
        Ok(Self::wrap(model, spec))
    }

    /// The built-in humanoid of the default scenario.
    #[staticmethod]
    #[pyo3(signature = (fixed_base=false))]
    fn builtin_humanoid(fixed_base: bool) -> PyResult<Self> {
        Self::from_urdf(PathBuf::from("builtin:humanoid"), None, fixed_base)
    }

    /// The model's name (URDF robot name).
    #[getter]
    fn name(&self) -> String {
        self.model.name().to_string()
    }
    /// The URDF path as given.
    #[getter]
    fn urdf(&self) -> String {
        self.source.clone()
    }
    /// True for a free-flying base.
    #[getter]
    fn free_flyer(&self) -> bool {
        self.model.is_free_flyer()
    }
    /// Length of `q` (7 + joints for a free-flyer).
    #[getter]
    fn nq(&self) -> usize {
        self.n_python_q()
    }
    /// Degrees of freedom (6 + joints for a free-flyer).
    #[getter]
    fn nv(&self) -> usize {
        self.model.nv()
    }
    /// Total mass (kg).
    #[getter]
    fn mass(&self) -> f64 {
        self.model.total_mass()
    }
    /// Movable joints, in the order of `q`.
    #[getter]
    fn joint_names(&self) -> Vec<String> {
        self.model.joints().iter().map(|j| j.name.clone()).collect()
    }
    /// Links, in model order.
    /// Ball-joint names (MJCF `type="ball"`), in the order of their quaternions in `q`
    /// and of their three torques each in `static_torques`.
    #[getter]
    fn ball_joint_names(&self) -> Vec<String> {
        self.model
            .ball_joints()
            .iter()
            .map(|b| b.name.clone())
            .collect()
    }
    #[getter]
    fn link_names(&self) -> Vec<String> {
        self.model.links().iter().map(|l| l.name.clone()).collect()
    }
    /// Lower position limits, joint order (−inf for continuous joints).
    #[getter]
    fn lower<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.model.joint_limits().0)
    }
    /// Upper position limits, joint order.
    #[getter]
    fn upper<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.model.joint_limits().1)
    }
    /// Effort limits (N·m or N), joint order (inf where the URDF gives none).
    #[getter]
    fn effort<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.model.effort_limits())
    }
    /// Limits by joint name: `{name: (lower, upper, effort, velocity)}`.
    #[getter]
    fn joint_limits<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for j in self.model.joints() {
            d.set_item(&j.name, (j.lower, j.upper, j.effort, j.velocity))?;
        }
        Ok(d)
    }
    /// Names of the SRDF postures (group states).
    #[getter]
    fn reference_postures(&self) -> Vec<String> {
        self.model
            .reference_postures()
            .map(|(n, _)| n.to_string())
            .collect()
    }
    /// Movable joints in the order of Pinocchio's configuration vector for this URDF.
    #[getter]
    fn pinocchio_joint_names(&self) -> Vec<String> {
        self.pin_order
            .iter()
            .map(|&j| self.model.joints()[j].name.clone())
            .collect()
    }

    /// A configuration `q` from a base placement, joint values by name and ball-joint
    /// quaternions (w, x, y, z) by name (joints not named take their neutral value: 0
    /// clamped into the limits; ball joints the identity).
    #[pyo3(signature = (translation=None, rotation_wxyz=None, joints=None, ball_joints=None))]
    fn configuration<'py>(
        &self,
        py: Python<'py>,
        translation: Option<&Bound<'py, PyAny>>,
        rotation_wxyz: Option<&Bound<'py, PyAny>>,
        joints: Option<&Bound<'py, PyDict>>,
        ball_joints: Option<&Bound<'py, PyDict>>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let t = translation
            .map(|t| floats_n::<3>(t, "translation"))
            .transpose()?
            .unwrap_or([0.0; 3]);
        let r = rotation_wxyz
            .map(|r| floats_n::<4>(r, "rotation_wxyz"))
            .transpose()?
            .unwrap_or([1.0, 0.0, 0.0, 0.0]);
        let mut named: Vec<(String, f64)> = Vec::new();
        if let Some(d) = joints {
            for (k, v) in d.iter() {
                let name: String = k
                    .extract()
                    .map_err(|_| error("joints: keys must be joint names"))?;
                let value: f64 = v
                    .extract()
                    .map_err(|_| error(format!("joints['{name}']: expected a number")))?;
                named.push((name, value));
            }
        }
        let mut x = self
            .model
            .configuration_from_named(t, r, &named)
            .map_err(error)?;
        if let Some(d) = ball_joints {
            for (k, v) in d.iter() {
                let name: String = k
                    .extract()
                    .map_err(|_| error("ball_joints: keys must be ball-joint names"))?;
                let field = format!("ball_joints['{name}']");
                let w = floats_n::<4>(&v, &field)?;
                let b = self.model.ball_index(&name).map_err(error)?;
                let rot = ball_rotation(&w, &field)?;
                self.model.set_ball_rotation(&mut x, b, &rot);
            }
        }
        Ok(PyArray1::from_vec(py, self.python_q_of(&x)))
    }

    /// The neutral configuration (identity base, joints at 0 clamped into their limits).
    fn neutral<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.python_q_of(&self.model.neutral_configuration()))
    }

    /// A named SRDF posture (e.g. `"half_sitting"`) as `q`.
    fn reference_posture<'py>(
        &self,
        py: Python<'py>,
        name: &str,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let x = self.model.reference_posture(name).ok_or_else(|| {
            error(format!(
                "reference posture '{name}' not in the SRDF (known: {})",
                self.reference_postures().join(", ")
            ))
        })?;
        Ok(PyArray1::from_vec(py, self.python_q_of(x)))
    }

    /// World placement of every link at `q`: `{link: 4×4 homogeneous matrix}` (rotation
    /// link → world, translation of the link frame origin).
    fn forward_kinematics<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let data = self.data_at(q)?;
        let d = PyDict::new(py);
        for (i, l) in self.model.links().iter().enumerate() {
            let (r, p) = self.model.link_placement(&data, i);
            let mut m = Array2::<f64>::eye(4);
            for a in 0..3 {
                for b in 0..3 {
                    m[(a, b)] = r[(a, b)];
                }
                m[(a, 3)] = p[a];
            }
            d.set_item(&l.name, m.into_pyarray(py))?;
        }
        Ok(d)
    }

    /// Centre of mass (world) at `q`.
    fn com<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let mut data = self.data_at(q)?;
        let c = self.model.center_of_mass(&mut data).map_err(error)?;
        Ok(PyArray1::from_slice(py, c.as_slice()))
    }

    /// Static joint torques `g(q) − Jᵀ w` (paper Alg. 1) balancing gravity and the given
    /// external wrenches (exerted on the robot, world; see the class documentation), one
    /// per joint in `joint_names` order, then three per ball joint (about its child
    /// frame's x, y, z axes). With `base=True`, returns `(torques, base)` where
    /// `base` is the residual base wrench (6; zero at static equilibrium, eq. 6).
    #[pyo3(signature = (q, wrenches=None, base=false))]
    fn static_torques<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        wrenches: Option<&Bound<'py, PyAny>>,
        base: bool,
    ) -> PyResult<Bound<'py, PyAny>> {
        let mut data = self.data_at(q)?;
        let mut ext = Vec::new();
        if let Some(ws) = wrenches.filter(|w| !w.is_none()) {
            for (i, w) in ws.try_iter()?.enumerate() {
                ext.push(self.wrench(&data, &w?, i)?);
            }
        }
        let tau = self
            .model
            .static_torques(&mut data, &ext)
            .map_err(error)?
            .to_vec();
        let b = self.model.base_nv();
        let joints = PyArray1::from_slice(py, &tau[b..]);
        if base {
            let bw = PyArray1::from_slice(py, &tau[..b]);
            Ok(PyTuple::new(py, [joints.into_any(), bw.into_any()])?.into_any())
        } else {
            Ok(joints.into_any())
        }
    }

    /// Pinocchio's configuration vector of `q` for the same URDF loaded with a
    /// free-flyer (`pin.buildModelFromUrdf(path, pin.JointModelFreeFlyer())`): base
    /// translation, quaternion x, y, z, w, then the joints in Pinocchio's order
    /// (`pinocchio_joint_names`, or `joint_names` given, e.g. `list(model.names)[2:]`);
    /// a continuous joint takes two numbers (cos θ, sin θ) as in Pinocchio.
    #[pyo3(signature = (q, joint_names=None))]
    fn to_pinocchio_q<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        joint_names: Option<Vec<String>>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        self.pinocchio_q_of(py, &floats(q, "q")?, joint_names)
    }

    /// The inverse of `to_pinocchio_q`: Postura's `q` from Pinocchio's vector.
    // The Python name pairs with `to_pinocchio_q`; it needs the robot, hence `&self`.
    #[allow(clippy::wrong_self_convention)]
    #[pyo3(signature = (q_pinocchio, joint_names=None))]
    fn from_pinocchio_q<'py>(
        &self,
        py: Python<'py>,
        q_pinocchio: &Bound<'py, PyAny>,
        joint_names: Option<Vec<String>>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let qp = floats(q_pinocchio, "q_pinocchio")?;
        self.no_ball_joints("from_pinocchio_q")?;
        let order = self.order(joint_names)?;
        let free = self.model.is_free_flyer();
        let want = (if free { 7 } else { 0 })
            + order
                .iter()
                .map(|&j| 1 + usize::from(self.model.joints()[j].kind == JointKind::Continuous))
                .sum::<usize>();
        if qp.len() != want {
            return Err(error(format!(
                "q_pinocchio: expected {want} numbers, got {}",
                qp.len()
            )));
        }
        let mut q = vec![0.0; self.n_python_q()];
        let mut k = 0;
        if free {
            q[..3].copy_from_slice(&qp[..3]);
            q[3..7].copy_from_slice(&[qp[6], qp[3], qp[4], qp[5]]);
            k = 7;
        }
        let off = if free { 7 } else { 0 };
        for j in order {
            if self.model.joints()[j].kind == JointKind::Continuous {
                q[off + j] = qp[k + 1].atan2(qp[k]);
                k += 2;
            } else {
                q[off + j] = qp[k];
                k += 1;
            }
        }
        self.repr_of(&q)?;
        Ok(PyArray1::from_vec(py, q))
    }

    /// The links' geometry as the robot file gives it, for pictures: a list of dicts, one
    /// per element, with the `link` name, the element's placement in the link frame
    /// (`translation`, 3×3 `rotation`) and its `type` with parameters: `box`
    /// (`half_extents`), `cylinder` and `capsule` (`radius`, `length`, along z), `sphere`
    /// (`radius`), `mesh` (`uri` as written, per-axis `scale`, and `path`: the file found
    /// for it, or None with the reason in `error`). `source` is `"visual"` (URDF
    /// `<visual>`, MJCF geoms that do not collide) or `"collision"`.
    #[pyo3(signature = (source="visual"))]
    fn geometry<'py>(&self, py: Python<'py>, source: &str) -> PyResult<Bound<'py, PyList>> {
        let visual = match source {
            "visual" => true,
            "collision" => false,
            other => {
                return Err(error(format!(
                    "source: expected \"visual\" or \"collision\", got {other:?}"
                )))
            }
        };
        let out = PyList::empty(py);
        for l in self.model.links() {
            let elements = if visual { &l.visuals } else { &l.collisions };
            for e in elements {
                let d = PyDict::new(py);
                d.set_item("link", &l.name)?;
                d.set_item(
                    "translation",
                    PyArray1::from_slice(py, e.translation.as_slice()),
                )?;
                d.set_item("rotation", matrix3(py, &e.rotation))?;
                match &e.geometry {
                    GeometrySpec::Box { half_extents } => {
                        d.set_item("type", "box")?;
                        d.set_item(
                            "half_extents",
                            PyArray1::from_slice(py, half_extents.as_slice()),
                        )?;
                    }
                    GeometrySpec::Cylinder { radius, length } => {
                        d.set_item("type", "cylinder")?;
                        d.set_item("radius", radius)?;
                        d.set_item("length", length)?;
                    }
                    GeometrySpec::Capsule { radius, length } => {
                        d.set_item("type", "capsule")?;
                        d.set_item("radius", radius)?;
                        d.set_item("length", length)?;
                    }
                    GeometrySpec::Sphere { radius } => {
                        d.set_item("type", "sphere")?;
                        d.set_item("radius", radius)?;
                    }
                    GeometrySpec::Mesh { uri, scale } => {
                        d.set_item("type", "mesh")?;
                        d.set_item("uri", uri)?;
                        d.set_item("scale", PyArray1::from_slice(py, scale.as_slice()))?;
                        match self.model.resolve_mesh(&l.name, uri) {
                            Ok(p) => {
                                d.set_item("path", p.to_string_lossy().into_owned())?;
                            }
                            Err(err) => {
                                d.set_item("path", py.None())?;
                                d.set_item("error", err.to_string())?;
                            }
                        }
                    }
                }
                out.append(d)?;
            }
        }
        Ok(out)
    }

    /// The collision shapes the solver keeps apart (one sphere or capsule fitted around
    /// each link's collision geometry; links whose meshes cannot be read are left out):
    /// a list of dicts `{"link", "a", "b", "radius"}`, the segment [a, b] in the link frame
    /// swept by a ball of radius `radius` (a sphere has a = b).
    fn collision_capsules<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let cm = CollisionModel::build(
            &self.model,
            CollisionOptions {
                kind: ShapeKind::Capsules,
                skip_unusable_meshes: true,
            },
        )
        .map_err(error)?;
        let out = PyList::empty(py);
        for s in cm.shapes() {
            let (a, b, radius) = match &s.shape {
                ConvexShape::Capsule { a, b, radius } => (*a, *b, *radius),
                ConvexShape::Sphere { center, radius } => (*center, *center, *radius),
                _ => continue,
            };
            let d = PyDict::new(py);
            d.set_item("link", &self.model.links()[s.link].name)?;
            d.set_item("a", PyArray1::from_slice(py, a.as_slice()))?;
            d.set_item("b", PyArray1::from_slice(py, b.as_slice()))?;
            d.set_item("radius", radius)?;
            out.append(d)?;
        }
        Ok(out)
    }

    fn __repr__(&self) -> String {
        format!(
            "Robot({:?}: {} joints, {} links, {:.2} kg, {})",
            self.model.name(),
            self.model.joints().len(),
            self.model.links().len(),
            self.model.total_mass(),
            if self.model.is_free_flyer() {
                "free-flyer"
            } else {
                "fixed base"
            }
        )
    }
}

/// The rotation of a (non-zero, finite) quaternion w, x, y, z; `field` names it in errors.
fn ball_rotation(w: &[f64], field: &str) -> PyResult<nalgebra::Matrix3<f64>> {
    let n2: f64 = w.iter().map(|a| a * a).sum();
    if !n2.is_finite() || n2 <= 1e-18 {
        return Err(error(format!(
            "{field}: expected a non-zero quaternion (w, x, y, z), got {w:?}"
        )));
    }
    Ok(postura_robot::spatial::quat_wxyz_to_matrix([
        w[0], w[1], w[2], w[3],
    ]))
}

/// The unit quaternion (w, x, y, z) of a rotation matrix.
pub(crate) fn quaternion_wxyz(r: &nalgebra::Matrix3<f64>) -> [f64; 4] {
    let uq = nalgebra::UnitQuaternion::from_rotation_matrix(
        &nalgebra::Rotation3::from_matrix_unchecked(*r),
    );
    [uq.w, uq.i, uq.j, uq.k]
}

impl Robot {
    /// Python `q` of a model configuration (rotation matrix → quaternion w, x, y, z).
    fn python_q_of(&self, x: &[f64]) -> Vec<f64> {
        let m = &self.model;
        let mut q = Vec::with_capacity(self.n_python_q());
        if m.is_free_flyer() {
            q.extend_from_slice(&x[..3]);
            q.extend(quaternion_wxyz(&nalgebra::Matrix3::from_column_slice(
                &x[3..12],
            )));
        }
        q.extend_from_slice(&x[m.base_repr()..m.base_repr() + m.nq()]);
        for b in 0..m.ball_count() {
            q.extend(quaternion_wxyz(&m.ball_rotation(x, b)));
        }
        q
    }

    /// Pinocchio's vectors come from a URDF, which has no ball joint.
    fn no_ball_joints(&self, what: &str) -> PyResult<()> {
        match self.model.ball_joints().first() {
            None => Ok(()),
            Some(b) => Err(error(format!(
                "{what}: the robot has ball joints (`{}`, ...), which a URDF (and so Pinocchio's vector for it) does not describe",
                b.name
            ))),
        }
    }

    /// An external wrench from a dict (`wrenches[i]` in errors).
    fn wrench(&self, data: &Data, w: &Bound<'_, PyAny>, i: usize) -> PyResult<ExternalWrench> {
        let d = w
            .cast::<PyDict>()
            .map_err(|_| error(format!("wrenches[{i}]: expected a dict with link, point_world, force_world[, torque_world]")))?;
        for k in d.keys() {
            let k: String = k.extract()?;
            if !["link", "point_world", "force_world", "torque_world"].contains(&k.as_str()) {
                return Err(error(format!(
                    "wrenches[{i}]: unknown key '{k}' (link, point_world, force_world, torque_world)"
                )));
            }
        }
        let get = |k: &str| {
            d.get_item(k)?
                .ok_or_else(|| error(format!("wrenches[{i}]: missing '{k}'")))
        };
        let link: String = get("link")?
            .extract()
            .map_err(|_| error(format!("wrenches[{i}].link: expected a link name")))?;
        let li = self
            .model
            .link_index(&link)
            .map_err(|e| error(format!("wrenches[{i}]: {e}")))?;
        let p = floats_n::<3>(&get("point_world")?, &format!("wrenches[{i}].point_world"))?;
        let f = floats_n::<3>(&get("force_world")?, &format!("wrenches[{i}].force_world"))?;
        let c = match d.get_item("torque_world")? {
            Some(t) => floats_n::<3>(&t, &format!("wrenches[{i}].torque_world"))?,
            None => [0.0; 3],
        };
        ExternalWrench::from_world_point(
            &self.model,
            data,
            li,
            Vector3::from(p),
            Vector3::from(f),
            Vector3::from(c),
        )
        .map_err(|e| error(format!("wrenches[{i}]: {e}")))
    }
}

/// A 3×3 numpy matrix.
fn matrix3<'py>(py: Python<'py>, r: &nalgebra::Matrix3<f64>) -> Bound<'py, numpy::PyArray2<f64>> {
    let mut m = Array2::<f64>::zeros((3, 3));
    for a in 0..3 {
        for b in 0..3 {
            m[(a, b)] = r[(a, b)];
        }
    }
    m.into_pyarray(py)
}

/// A mesh as numpy arrays: vertices (n × 3) and triangles (m × 3 vertex indices).
type MeshArrays<'py> = (
    Bound<'py, numpy::PyArray2<f64>>,
    Bound<'py, numpy::PyArray2<u32>>,
);

/// Reads a mesh file with the library's reader (STL, COLLADA, OBJ: the one that builds
/// collision shapes; metres, z up): `(vertices, triangles)`, numpy arrays of shapes
/// (n, 3) (float) and (m, 3) (vertex indices).
#[pyfunction]
pub fn read_mesh(py: Python<'_>, path: PathBuf) -> PyResult<MeshArrays<'_>> {
    let m = read_mesh_file(&path).map_err(|e| error(format!("{}: {e}", path.display())))?;
    let mut v = Array2::<f64>::zeros((m.vertices.len(), 3));
    for (i, p) in m.vertices.iter().enumerate() {
        for a in 0..3 {
            v[(i, a)] = p[a];
        }
    }
    let mut t = Array2::<u32>::zeros((m.triangles.len(), 3));
    for (i, tri) in m.triangles.iter().enumerate() {
        for a in 0..3 {
            t[(i, a)] = tri[a];
        }
    }
    Ok((v.into_pyarray(py), t.into_pyarray(py)))
}
