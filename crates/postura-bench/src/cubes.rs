//! The cube-stacking benchmark problem (Brossette et al. 2018, Sec. VI-A, Figs. 7–8).
//!
//! n unit cubes fall into an open-top box of 5 planes; one *separating plane* per pair
//! of cubes keeps them apart. Constraint (31) says that cube C (translation t, rotation R)
//! is above plane P = {d, n}: for its 8 vertices v, (t + R v)·n ≥ d. Each cube is above
//! the 5 box planes; for each pair (i, j), cube i is above P_ij and cube j above
//! {−d_ij, −n_ij}. The cost (32) is the sum of the cube centres' heights.
//!
//! Two formulations of the same problem are built for the solver of `postura-sqp`:
//! - [`Formulation::Manifold`]: each cube on R^3 × SO(3) (variables `t_i`, `R_i`), each
//!   plane on R × S^2 (variables `d_ij`, `n_ij`); the functions write their Jacobians
//!   directly in the tangent spaces ([`JacobianSpace::Tangent`]).
//! - [`Formulation::Real`]: the rotation is a quaternion on R^4 and the normal a vector of
//!   R^3, each with the norm-1 equality ‖q‖² = 1, ‖n‖² = 1; the inequalities are evaluated
//!   with q/‖q‖ and n/‖n‖, as in the paper (derivatives through the normalization).
//!
//! Instances come from the shared files `bench/cubes/cubes_<n>.json` ([`CubeSet`]); every
//! formulation starts from the instance's initial cubes and planes. [`check_feasibility`]
//! recomputes the constraints from a returned point in plain code, independently of the
//! [`Function`] implementations.

use nalgebra::{DMatrixViewMut, Matrix3, Rotation3, UnitQuaternion, Vector3};
use postura_manifold::make;
use postura_sqp::{
    Args, Function, JacobianSpace, Problem, ProblemBuilder, ProblemError, SolveResult, SolveStats,
    SqpSettings, SqpSolver, Status, VariableId,
};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Errors reading an instance file or building a problem, naming the file and field at fault.
#[derive(Debug, thiserror::Error)]
pub enum CubesError {
    /// The file could not be read.
    #[error("{path}: cannot read: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The system's complaint.
        source: std::io::Error,
    },
    /// The file is not valid JSON, or a field is missing or of the wrong type.
    #[error("{path}: {source}")]
    Json {
        /// The file.
        path: PathBuf,
        /// The parser's complaint (it names the field, line and column).
        source: serde_json::Error,
    },
    /// A field has an unacceptable value.
    #[error("{path}: field `{field}`: {reason}")]
    Field {
        /// The file.
        path: PathBuf,
        /// Where in the file, e.g. `instances[3].cubes[1].q`.
        field: String,
        /// Why it is refused.
        reason: String,
    },
    /// The problem could not be built (a bug in the formulation rather than in the data).
    #[error("building the {formulation} problem: {source}")]
    Problem {
        /// The formulation being built.
        formulation: &'static str,
        /// The builder's complaint.
        source: ProblemError,
    },
}

/// A plane {n, d}: the points p with p·n = d; "above" means p·n ≥ d (Sec. VI-A).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Plane {
    /// Unit normal.
    pub n: [f64; 3],
    /// Signed distance to the origin along `n`.
    pub d: f64,
}

/// A cube's pose: centre translation and rotation as a unit quaternion (w, x, y, z).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CubePose {
    /// Centre of the cube in world coordinates.
    pub t: [f64; 3],
    /// Rotation, unit quaternion (w, x, y, z).
    pub q: [f64; 4],
}

/// A separating plane between cubes `i` < `j`: cube i above it, cube j below it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SeparatingPlane {
    /// Index of the cube above the plane.
    pub i: usize,
    /// Index of the cube below the plane.
    pub j: usize,
    /// Unit normal.
    pub n: [f64; 3],
    /// Signed distance to the origin along `n`.
    pub d: f64,
}

/// One instance: the initial cubes and separating planes (one per pair, in pair order).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CubeInstance {
    /// Initial poses, one per cube.
    pub cubes: Vec<CubePose>,
    /// Initial separating planes, one per pair of cubes.
    pub planes: Vec<SeparatingPlane>,
}

/// The content of a shared instance file `bench/cubes/cubes_<n>.json`, validated.
#[derive(Clone, Debug, PartialEq)]
pub struct CubeSet {
    /// The file it was read from (for messages).
    pub path: PathBuf,
    /// Number of cubes per instance.
    pub n_cubes: usize,
    /// Edge length of the cubes.
    pub cube_size: f64,
    /// The planes of the open-top box (ground and 4 walls), unit normals.
    pub box_planes: Vec<Plane>,
    /// A returned point is feasible when no constraint is violated by more than this.
    pub feasibility_tolerance: f64,
    /// The instances, normalized (unit quaternions and normals).
    pub instances: Vec<CubeInstance>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFile {
    /// Descriptive keys of the shared files, not used.
    #[serde(default)]
    #[allow(dead_code)]
    problem: Option<serde_json::Value>,
    #[serde(default)]
    #[allow(dead_code)]
    box_half_width: Option<f64>,
    #[serde(default)]
    #[allow(dead_code)]
    cost: Option<serde_json::Value>,
    n_cubes: usize,
    cube_size: f64,
    box_planes: Vec<Plane>,
    feasibility_tolerance: f64,
    #[serde(default)]
    quaternion_order: Option<String>,
    instances: Vec<CubeInstance>,
}

/// Tolerance on the norm of a quaternion or normal read from a file before normalization.
const FILE_NORM_TOLERANCE: f64 = 1e-6;

impl CubeSet {
    /// Reads and validates an instance file.
    pub fn from_path(path: &Path) -> Result<Self, CubesError> {
        let text = std::fs::read_to_string(path).map_err(|source| CubesError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_json_str(&text, path)
    }

    /// Parses and validates the JSON text of an instance file; `path` is used in messages.
    pub fn from_json_str(text: &str, path: &Path) -> Result<Self, CubesError> {
        let raw: RawFile = serde_json::from_str(text).map_err(|source| CubesError::Json {
            path: path.to_path_buf(),
            source,
        })?;
        let field = |field: String, reason: String| CubesError::Field {
            path: path.to_path_buf(),
            field,
            reason,
        };
        if let Some(order) = &raw.quaternion_order {
            if order.split_whitespace().collect::<Vec<_>>() != ["w", "x", "y", "z"] {
                return Err(field(
                    "quaternion_order".into(),
                    format!("\"{order}\" is not supported (expected \"w x y z\")"),
                ));
            }
        }
        if raw.n_cubes < 1 {
            return Err(field("n_cubes".into(), "must be at least 1".into()));
        }
        if !(raw.cube_size.is_finite() && raw.cube_size > 0.0) {
            return Err(field(
                "cube_size".into(),
                format!("{} is not positive", raw.cube_size),
            ));
        }
        if !(raw.feasibility_tolerance.is_finite() && raw.feasibility_tolerance > 0.0) {
            return Err(field(
                "feasibility_tolerance".into(),
                format!("{} is not positive", raw.feasibility_tolerance),
            ));
        }
        let mut box_planes = raw.box_planes;
        for (k, p) in box_planes.iter_mut().enumerate() {
            p.n = unit_vector(&p.n).map_err(|r| field(format!("box_planes[{k}].n"), r))?;
            if !p.d.is_finite() {
                return Err(field(format!("box_planes[{k}].d"), "not finite".into()));
            }
        }
        let n = raw.n_cubes;
        if raw.instances.is_empty() {
            return Err(field("instances".into(), "empty instance list".into()));
        }
        let mut instances = raw.instances;
        for (k, inst) in instances.iter_mut().enumerate() {
            if inst.cubes.len() != n {
                return Err(field(
                    format!("instances[{k}].cubes"),
                    format!("{} cubes, but n_cubes is {n}", inst.cubes.len()),
                ));
            }
            for (c, cube) in inst.cubes.iter_mut().enumerate() {
                if let Some(i) = cube.t.iter().position(|v| !v.is_finite()) {
                    return Err(field(
                        format!("instances[{k}].cubes[{c}].t[{i}]"),
                        "not finite".into(),
                    ));
                }
                cube.q = unit_quaternion(&cube.q)
                    .map_err(|r| field(format!("instances[{k}].cubes[{c}].q"), r))?;
            }
            let pairs = pairs(n);
            if inst.planes.len() != pairs.len() {
                return Err(field(
                    format!("instances[{k}].planes"),
                    format!(
                        "{} planes, expected one per pair of cubes: {}",
                        inst.planes.len(),
                        pairs.len()
                    ),
                ));
            }
            for (p, plane) in inst.planes.iter_mut().enumerate() {
                if (plane.i, plane.j) != pairs[p] {
                    return Err(field(
                        format!("instances[{k}].planes[{p}]"),
                        format!(
                            "separates cubes ({}, {}), expected ({}, {}) (pairs i < j in order)",
                            plane.i, plane.j, pairs[p].0, pairs[p].1
                        ),
                    ));
                }
                plane.n = unit_vector(&plane.n)
                    .map_err(|r| field(format!("instances[{k}].planes[{p}].n"), r))?;
                if !plane.d.is_finite() {
                    return Err(field(
                        format!("instances[{k}].planes[{p}].d"),
                        "not finite".into(),
                    ));
                }
            }
        }
        Ok(Self {
            path: path.to_path_buf(),
            n_cubes: n,
            cube_size: raw.cube_size,
            box_planes,
            feasibility_tolerance: raw.feasibility_tolerance,
            instances,
        })
    }

    /// The 8 vertices of a cube in its own frame (±cube_size/2 on each axis).
    pub fn vertices(&self) -> [[f64; 3]; 8] {
        cube_vertices(self.cube_size)
    }
}

/// The pairs (i, j), i < j, of n cubes in the order of the instance files.
pub fn pairs(n: usize) -> Vec<(usize, usize)> {
    (0..n)
        .flat_map(|i| (i + 1..n).map(move |j| (i, j)))
        .collect()
}

/// The 8 vertices of a cube of edge `size` centred at the origin.
pub fn cube_vertices(size: f64) -> [[f64; 3]; 8] {
    let h = 0.5 * size;
    let mut v = [[0.0; 3]; 8];
    for (k, vk) in v.iter_mut().enumerate() {
        for (a, c) in vk.iter_mut().enumerate() {
            *c = if (k >> a) & 1 == 1 { h } else { -h };
        }
    }
    v
}

fn unit_vector(n: &[f64; 3]) -> Result<[f64; 3], String> {
    let norm = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
    if !norm.is_finite() || (norm - 1.0).abs() > FILE_NORM_TOLERANCE {
        return Err(format!(
            "norm {norm} is not 1 (tolerance {FILE_NORM_TOLERANCE:.0e})"
        ));
    }
    Ok([n[0] / norm, n[1] / norm, n[2] / norm])
}

fn unit_quaternion(q: &[f64; 4]) -> Result<[f64; 4], String> {
    let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    if !norm.is_finite() || (norm - 1.0).abs() > FILE_NORM_TOLERANCE {
        return Err(format!(
            "quaternion norm {norm} is not 1 (tolerance {FILE_NORM_TOLERANCE:.0e})"
        ));
    }
    Ok([q[0] / norm, q[1] / norm, q[2] / norm, q[3] / norm])
}

/// Which formulation of the problem to build (Sec. VI-A).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Formulation {
    /// Cubes on R^3 × SO(3), planes on R × S^2.
    Manifold,
    /// Quaternions on R^4 and normals on R^3 with norm-1 equality constraints.
    Real,
}

impl Formulation {
    /// Tangent variables of an instance with `n_cubes` cubes: per cube 3 + 3 (manifold)
    /// or 3 + 4 (real), per pair of cubes 1 + 2 (manifold) or 1 + 3 (real).
    pub fn tangent_size(&self, n_cubes: usize) -> usize {
        let pairs = n_cubes * n_cubes.saturating_sub(1) / 2;
        match self {
            Self::Manifold => 6 * n_cubes + 3 * pairs,
            Self::Real => 7 * n_cubes + 4 * pairs,
        }
    }
    /// Both formulations.
    pub const ALL: [Formulation; 2] = [Self::Manifold, Self::Real];
    /// Name used in files and on the command line.
    pub fn as_str(&self) -> &'static str {
        match self {
            Self::Manifold => "manifold",
            Self::Real => "real",
        }
    }
    /// Parses [`Formulation::as_str`].
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|f| f.as_str() == s)
    }
}

impl std::fmt::Display for Formulation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

// ---------------------------------------------------------------------------------------
// Small fixed-size helpers (no allocation in the functions' hot path).

#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[inline]
fn cross(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// Rᵀ n for a column-major 3×3 matrix `r`: the components of n in the cube's frame.
#[inline]
fn rt_times(r: &[f64], n: &[f64]) -> [f64; 3] {
    [dot(&r[0..3], n), dot(&r[3..6], n), dot(&r[6..9], n)]
}

/// R v for a column-major 3×3 matrix `r`.
#[inline]
fn r_times(r: &[f64], v: &[f64; 3]) -> [f64; 3] {
    let mut out = [0.0; 3];
    for (a, o) in out.iter_mut().enumerate() {
        *o = r[a] * v[0] + r[3 + a] * v[1] + r[6 + a] * v[2];
    }
    out
}

/// The homogeneous quadratic rotation matrix R_h(q) (row-major), with R_h(q) = ‖q‖² R(q/‖q‖),
/// and its partial derivatives ∂R_h/∂q_k (row-major), q = (w, x, y, z).
#[inline]
fn quaternion_matrix_and_derivatives(q: &[f64]) -> ([[f64; 3]; 3], [[[f64; 3]; 3]; 4]) {
    let (w, x, y, z) = (q[0], q[1], q[2], q[3]);
    let r = [
        [
            w * w + x * x - y * y - z * z,
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            w * w - x * x + y * y - z * z,
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            w * w - x * x - y * y + z * z,
        ],
    ];
    let t = |m: [[f64; 3]; 3]| m.map(|row| row.map(|v| 2.0 * v));
    let dr = [
        t([[w, -z, y], [z, w, -x], [-y, x, w]]),
        t([[x, y, z], [y, -x, -w], [z, w, -x]]),
        t([[-y, x, w], [x, y, z], [-w, z, -y]]),
        t([[-z, -w, x], [w, -z, y], [x, y, z]]),
    ];
    (r, dr)
}

/// Mᵀ n for a row-major 3×3 matrix.
#[inline]
fn mt_times(m: &[[f64; 3]; 3], n: &[f64]) -> [f64; 3] {
    let mut out = [0.0; 3];
    for (b, o) in out.iter_mut().enumerate() {
        *o = m[0][b] * n[0] + m[1][b] * n[1] + m[2][b] * n[2];
    }
    out
}

/// M v for a row-major 3×3 matrix.
#[inline]
fn m_times(m: &[[f64; 3]; 3], v: &[f64; 3]) -> [f64; 3] {
    [dot(&m[0], v), dot(&m[1], v), dot(&m[2], v)]
}

/// Everything the real-space functions need about the quaternion part of
/// `n̂ · R(q/‖q‖) v`: with s = ‖q‖², m = R̂ᵀ n̂ and a_k = (∂R_h/∂q_k)ᵀ n̂,
/// n̂·R̂v = m·v and ∂(n̂·R̂v)/∂q_k = (a_k·v − 2 q_k m·v)/s.
struct QuaternionTerms {
    rhat: [[f64; 3]; 3],
    m: [f64; 3],
    a: [[f64; 3]; 4],
    inv_s: f64,
}

impl QuaternionTerms {
    #[inline]
    fn new(q: &[f64], n: &[f64]) -> Self {
        let s = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3];
        let inv_s = 1.0 / s;
        let (rh, dr) = quaternion_matrix_and_derivatives(q);
        let rhat = rh.map(|row| row.map(|v| v * inv_s));
        let m = mt_times(&rhat, n);
        let a = [
            mt_times(&dr[0], n),
            mt_times(&dr[1], n),
            mt_times(&dr[2], n),
            mt_times(&dr[3], n),
        ];
        Self { rhat, m, a, inv_s }
    }
    /// ∂(n̂·R̂v)/∂q, given mv = m·v.
    #[inline]
    fn dq(&self, q: &[f64], v: &[f64; 3], mv: f64) -> [f64; 4] {
        let mut out = [0.0; 4];
        for (k, o) in out.iter_mut().enumerate() {
            *o = (dot(&self.a[k], v) - 2.0 * q[k] * mv) * self.inv_s;
        }
        out
    }
}

// ---------------------------------------------------------------------------------------
// Functions of the manifold formulation (tangent-space Jacobians).

/// Constraint (31) for a cube (t on R^3, R on SO(3)) above a fixed plane {n, d} (a box
/// plane): 8 outputs (t + R v)·n − d, to be ≥ 0. Tangent Jacobian: ∂/∂t = n,
/// ∂/∂ω = v × Rᵀn for the retraction R·exp([ω]×).
#[derive(Clone, Debug)]
pub struct CubeAboveFixedPlane {
    name: String,
    plane: Plane,
    vertices: [[f64; 3]; 8],
}

impl CubeAboveFixedPlane {
    /// The constraint for a cube of edge `cube_size` above `plane`.
    pub fn new(name: String, plane: Plane, cube_size: f64) -> Self {
        Self {
            name,
            plane,
            vertices: cube_vertices(cube_size),
        }
    }
}

impl Function for CubeAboveFixedPlane {
    fn name(&self) -> &str {
        &self.name
    }
    fn output_size(&self) -> usize {
        8
    }
    fn jacobian_space(&self) -> JacobianSpace {
        JacobianSpace::Tangent
    }
    fn evaluate(
        &mut self,
        args: Args<'_>,
        value: &mut [f64],
        jacobian: Option<DMatrixViewMut<'_, f64>>,
    ) {
        let (t, r) = (args.get(0), args.get(1));
        let n = &self.plane.n;
        let m = rt_times(r, n);
        let base = dot(t, n) - self.plane.d;
        for (k, v) in self.vertices.iter().enumerate() {
            value[k] = base + dot(&m, v);
        }
        if let Some(mut j) = jacobian {
            for (k, v) in self.vertices.iter().enumerate() {
                let w = cross(v, &m);
                for a in 0..3 {
                    j[(k, a)] = n[a];
                    j[(k, 3 + a)] = w[a];
                }
            }
        }
    }
}

/// Constraint (31) for a cube (t on R^3, R on SO(3)) above a separating plane (d on R,
/// n on S^2), with `sign` = +1, or above its opposite {−d, −n} with `sign` = −1:
/// 8 outputs sign·((t + R v)·n − d), to be ≥ 0. Arguments (t, R, d, n). Tangent Jacobian:
/// ∂/∂t = sign·n, ∂/∂ω = sign·v × Rᵀn, ∂/∂d = −sign, ∂/∂z_n = sign·B(n)ᵀ(t + Rv) (B the
/// tangent basis of S^2, [`postura_manifold::s2_tangent_basis`]).
#[derive(Clone, Debug)]
pub struct CubeAboveVariablePlane {
    name: String,
    sign: f64,
    vertices: [[f64; 3]; 8],
}

impl CubeAboveVariablePlane {
    /// The constraint for a cube of edge `cube_size`; `above` chooses the side.
    pub fn new(name: String, above: bool, cube_size: f64) -> Self {
        Self {
            name,
            sign: if above { 1.0 } else { -1.0 },
            vertices: cube_vertices(cube_size),
        }
    }
}

impl Function for CubeAboveVariablePlane {
    fn name(&self) -> &str {
        &self.name
    }
    fn output_size(&self) -> usize {
        8
    }
    fn jacobian_space(&self) -> JacobianSpace {
        JacobianSpace::Tangent
    }
    fn evaluate(
        &mut self,
        args: Args<'_>,
        value: &mut [f64],
        jacobian: Option<DMatrixViewMut<'_, f64>>,
    ) {
        let (t, r, d, n) = (args.get(0), args.get(1), args.get(2)[0], args.get(3));
        let s = self.sign;
        let m = rt_times(r, n);
        let tn = dot(t, n);
        for (k, v) in self.vertices.iter().enumerate() {
            value[k] = s * (tn + dot(&m, v) - d);
        }
        if let Some(mut j) = jacobian {
            let basis = postura_manifold::s2_tangent_basis(n);
            for (k, v) in self.vertices.iter().enumerate() {
                let w = cross(v, &m);
                let rv = r_times(r, v);
                let p = [t[0] + rv[0], t[1] + rv[1], t[2] + rv[2]];
                for a in 0..3 {
                    j[(k, a)] = s * n[a];
                    j[(k, 3 + a)] = s * w[a];
                }
                j[(k, 6)] = -s;
                // ∂/∂z_n = sign · B(n)ᵀ p (intrinsic tangent coordinates of S^2).
                for (c, bc) in basis.iter().enumerate() {
                    j[(k, 7 + c)] = s * dot(bc, &p);
                }
            }
        }
    }
}

// ---------------------------------------------------------------------------------------
// Functions of the real-space formulation (representation Jacobians).

/// Constraint (31) for a cube (t on R^3, quaternion q on R^4, used normalized) above a
/// fixed plane {n, d}: 8 outputs (t + R(q/‖q‖) v)·n − d, to be ≥ 0.
#[derive(Clone, Debug)]
pub struct QuaternionCubeAboveFixedPlane {
    name: String,
    plane: Plane,
    vertices: [[f64; 3]; 8],
}

impl QuaternionCubeAboveFixedPlane {
    /// The constraint for a cube of edge `cube_size` above `plane`.
    pub fn new(name: String, plane: Plane, cube_size: f64) -> Self {
        Self {
            name,
            plane,
            vertices: cube_vertices(cube_size),
        }
    }
}

impl Function for QuaternionCubeAboveFixedPlane {
    fn name(&self) -> &str {
        &self.name
    }
    fn output_size(&self) -> usize {
        8
    }
    fn evaluate(
        &mut self,
        args: Args<'_>,
        value: &mut [f64],
        jacobian: Option<DMatrixViewMut<'_, f64>>,
    ) {
        let (t, q) = (args.get(0), args.get(1));
        let n = &self.plane.n;
        let qt = QuaternionTerms::new(q, n);
        let base = dot(t, n) - self.plane.d;
        for (k, v) in self.vertices.iter().enumerate() {
            value[k] = base + dot(&qt.m, v);
        }
        if let Some(mut j) = jacobian {
            for (k, v) in self.vertices.iter().enumerate() {
                let dq = qt.dq(q, v, dot(&qt.m, v));
                for a in 0..3 {
                    j[(k, a)] = n[a];
                }
                for (b, g) in dq.iter().enumerate() {
                    j[(k, 3 + b)] = *g;
                }
            }
        }
    }
}

/// Constraint (31) for a cube (t on R^3, quaternion q on R^4) above a separating plane
/// (d on R, normal n on R^3, both used as n/‖n‖) or, with `above` false, above its
/// opposite: 8 outputs sign·((t + R(q/‖q‖) v)·n/‖n‖ − d), to be ≥ 0. Arguments (t, q, d, n).
#[derive(Clone, Debug)]
pub struct QuaternionCubeAboveVariablePlane {
    name: String,
    sign: f64,
    vertices: [[f64; 3]; 8],
}

impl QuaternionCubeAboveVariablePlane {
    /// The constraint for a cube of edge `cube_size`; `above` chooses the side.
    pub fn new(name: String, above: bool, cube_size: f64) -> Self {
        Self {
            name,
            sign: if above { 1.0 } else { -1.0 },
            vertices: cube_vertices(cube_size),
        }
    }
}

impl Function for QuaternionCubeAboveVariablePlane {
    fn name(&self) -> &str {
        &self.name
    }
    fn output_size(&self) -> usize {
        8
    }
    fn evaluate(
        &mut self,
        args: Args<'_>,
        value: &mut [f64],
        jacobian: Option<DMatrixViewMut<'_, f64>>,
    ) {
        let (t, q, d, nraw) = (args.get(0), args.get(1), args.get(2)[0], args.get(3));
        let s = self.sign;
        let nu = dot(nraw, nraw).sqrt();
        let n = [nraw[0] / nu, nraw[1] / nu, nraw[2] / nu];
        let qt = QuaternionTerms::new(q, &n);
        let tn = dot(t, &n);
        for (k, v) in self.vertices.iter().enumerate() {
            value[k] = s * (tn + dot(&qt.m, v) - d);
        }
        if let Some(mut j) = jacobian {
            for (k, v) in self.vertices.iter().enumerate() {
                let mv = dot(&qt.m, v);
                let dq = qt.dq(q, v, mv);
                let rv = m_times(&qt.rhat, v);
                let p = [t[0] + rv[0], t[1] + rv[1], t[2] + rv[2]];
                let pn = tn + mv;
                for a in 0..3 {
                    j[(k, a)] = s * n[a];
                    j[(k, 8 + a)] = s * (p[a] - pn * n[a]) / nu;
                }
                for (b, g) in dq.iter().enumerate() {
                    j[(k, 3 + b)] = s * g;
                }
                j[(k, 7)] = -s;
            }
        }
    }
}

/// The squared norm ‖x‖² of a Euclidean variable (the norm-1 equality of the real-space
/// formulation, with bounds 1 ≤ ‖x‖² ≤ 1).
#[derive(Clone, Debug)]
pub struct SquaredNorm {
    name: String,
    dim: usize,
}

impl SquaredNorm {
    /// ‖x‖² for x in R^`dim`.
    pub fn new(name: String, dim: usize) -> Self {
        Self { name, dim }
    }
}

impl Function for SquaredNorm {
    fn name(&self) -> &str {
        &self.name
    }
    fn output_size(&self) -> usize {
        1
    }
    fn evaluate(
        &mut self,
        args: Args<'_>,
        value: &mut [f64],
        jacobian: Option<DMatrixViewMut<'_, f64>>,
    ) {
        let x = args.get(0);
        value[0] = x.iter().map(|v| v * v).sum();
        if let Some(mut j) = jacobian {
            for (a, v) in x.iter().enumerate().take(self.dim) {
                j[(0, a)] = 2.0 * v;
            }
        }
    }
}

/// The cost (32): Σ_i t_i·z, the sum of the cube centres' heights; arguments the
/// translations t_i (R^3 each). Linear.
#[derive(Clone, Debug)]
pub struct SumOfHeights {
    cubes: usize,
}

impl SumOfHeights {
    /// The cost for `cubes` translation arguments.
    pub fn new(cubes: usize) -> Self {
        Self { cubes }
    }
}

impl Function for SumOfHeights {
    fn name(&self) -> &str {
        "sum of cube heights (32)"
    }
    fn output_size(&self) -> usize {
        1
    }
    fn is_linear(&self) -> bool {
        true
    }
    fn evaluate(
        &mut self,
        args: Args<'_>,
        value: &mut [f64],
        jacobian: Option<DMatrixViewMut<'_, f64>>,
    ) {
        value[0] = (0..self.cubes).map(|i| args.get(i)[2]).sum();
        if let Some(mut j) = jacobian {
            j.fill(0.0);
            for i in 0..self.cubes {
                j[(0, 3 * i + 2)] = 1.0;
            }
        }
    }
}

// ---------------------------------------------------------------------------------------
// Problems.

/// A built cube-stacking problem with the ids of its variables.
pub struct CubesProblem {
    /// The problem, ready for [`SqpSolver::solve`].
    pub problem: Problem,
    /// Its formulation.
    pub formulation: Formulation,
    /// Per cube: (translation, rotation) variables (rotation on SO(3) or quaternion on R^4).
    pub cube_vars: Vec<(VariableId, VariableId)>,
    /// Per pair, in [`pairs`] order: (offset d, normal n) variables.
    pub plane_vars: Vec<(VariableId, VariableId)>,
}

impl std::fmt::Debug for CubesProblem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CubesProblem")
            .field("formulation", &self.formulation)
            .field("problem", &self.problem)
            .finish()
    }
}

/// A point of the cube problem read back from a solver's vector, in the raw form of its
/// formulation: rotation as a column-major matrix (manifold) or an unnormalized
/// quaternion (real), normals as returned (unit on S^2, near-unit in R^3).
#[derive(Clone, Debug, PartialEq)]
pub struct RawPoint {
    /// Translations.
    pub t: Vec<[f64; 3]>,
    /// Rotations.
    pub rotations: Vec<RawRotation>,
    /// Separating planes' offsets.
    pub d: Vec<f64>,
    /// Separating planes' normals.
    pub n: Vec<[f64; 3]>,
}

/// A rotation as the solver returned it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RawRotation {
    /// A 3×3 rotation matrix, column-major (manifold formulation).
    Matrix([f64; 9]),
    /// A quaternion (w, x, y, z), not necessarily of norm 1 (real-space formulation).
    Quaternion([f64; 4]),
}

fn rotation_matrix_of(q: &[f64; 4]) -> [f64; 9] {
    let r = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[0], q[1], q[2], q[3]));
    let m = r.to_rotation_matrix();
    let mut out = [0.0; 9];
    out.copy_from_slice(m.matrix().as_slice());
    out
}

fn build_err(formulation: Formulation) -> impl Fn(ProblemError) -> CubesError {
    move |source| CubesError::Problem {
        formulation: formulation.as_str(),
        source,
    }
}

/// Builds the problem of `instance` (an instance of `set`) in the given formulation,
/// starting from the instance's cubes and planes.
pub fn build_problem(
    set: &CubeSet,
    instance: &CubeInstance,
    formulation: Formulation,
) -> Result<CubesProblem, CubesError> {
    let err = build_err(formulation);
    let n = set.n_cubes;
    let size = set.cube_size;
    let mut b = ProblemBuilder::new();
    let mut cube_vars = Vec::with_capacity(n);
    for (i, c) in instance.cubes.iter().enumerate() {
        let t = b
            .add_variable(&format!("t{i}"), make::real(3), &c.t)
            .map_err(&err)?;
        let r = match formulation {
            Formulation::Manifold => b
                .add_variable(&format!("R{i}"), make::so3(), &rotation_matrix_of(&c.q))
                .map_err(&err)?,
            Formulation::Real => b
                .add_variable(&format!("q{i}"), make::real(4), &c.q)
                .map_err(&err)?,
        };
        cube_vars.push((t, r));
    }
    let mut plane_vars = Vec::with_capacity(instance.planes.len());
    for p in &instance.planes {
        let (i, j) = (p.i, p.j);
        let d = b
            .add_variable(&format!("d{i}_{j}"), make::real(1), &[p.d])
            .map_err(&err)?;
        let nv = match formulation {
            Formulation::Manifold => b.add_variable(&format!("n{i}_{j}"), make::s2(), &p.n),
            Formulation::Real => b.add_variable(&format!("n{i}_{j}"), make::real(3), &p.n),
        }
        .map_err(&err)?;
        plane_vars.push((d, nv));
    }
    let ts: Vec<VariableId> = cube_vars.iter().map(|c| c.0).collect();
    b.add_cost(SumOfHeights::new(n), &ts).map_err(&err)?;
    let zero = [0.0; 8];
    let inf = [f64::INFINITY; 8];
    for (i, &(t, r)) in cube_vars.iter().enumerate() {
        for (k, plane) in set.box_planes.iter().enumerate() {
            let name = format!("cube {i} above box plane {k}");
            match formulation {
                Formulation::Manifold => b.add_constraint(
                    CubeAboveFixedPlane::new(name, *plane, size),
                    &[t, r],
                    &zero,
                    &inf,
                ),
                Formulation::Real => b.add_constraint(
                    QuaternionCubeAboveFixedPlane::new(name, *plane, size),
                    &[t, r],
                    &zero,
                    &inf,
                ),
            }
            .map_err(&err)?;
        }
    }
    for (p, &(d, nv)) in instance.planes.iter().zip(&plane_vars) {
        for (cube, above) in [(p.i, true), (p.j, false)] {
            let (t, r) = cube_vars[cube];
            let name = format!(
                "cube {cube} {} separating plane ({}, {})",
                if above { "above" } else { "below" },
                p.i,
                p.j
            );
            match formulation {
                Formulation::Manifold => b.add_constraint(
                    CubeAboveVariablePlane::new(name, above, size),
                    &[t, r, d, nv],
                    &zero,
                    &inf,
                ),
                Formulation::Real => b.add_constraint(
                    QuaternionCubeAboveVariablePlane::new(name, above, size),
                    &[t, r, d, nv],
                    &zero,
                    &inf,
                ),
            }
            .map_err(&err)?;
        }
    }
    if formulation == Formulation::Real {
        for (i, &(_, q)) in cube_vars.iter().enumerate() {
            b.add_constraint(
                SquaredNorm::new(format!("|q{i}|^2 = 1"), 4),
                &[q],
                &[1.0],
                &[1.0],
            )
            .map_err(&err)?;
        }
        for (p, &(_, nv)) in instance.planes.iter().zip(&plane_vars) {
            b.add_constraint(
                SquaredNorm::new(format!("|n{}_{}|^2 = 1", p.i, p.j), 3),
                &[nv],
                &[1.0],
                &[1.0],
            )
            .map_err(&err)?;
        }
    }
    let problem = b.build().map_err(&err)?;
    Ok(CubesProblem {
        problem,
        formulation,
        cube_vars,
        plane_vars,
    })
}

impl CubesProblem {
    /// Reads the variables out of a full point `x` of the problem.
    pub fn raw_point(&self, x: &[f64]) -> RawPoint {
        let p = &self.problem;
        let mut out = RawPoint {
            t: Vec::with_capacity(self.cube_vars.len()),
            rotations: Vec::with_capacity(self.cube_vars.len()),
            d: Vec::with_capacity(self.plane_vars.len()),
            n: Vec::with_capacity(self.plane_vars.len()),
        };
        for &(t, r) in &self.cube_vars {
            let tv = p.variable_value(x, t);
            out.t.push([tv[0], tv[1], tv[2]]);
            let rv = p.variable_value(x, r);
            out.rotations.push(match self.formulation {
                Formulation::Manifold => {
                    let mut m = [0.0; 9];
                    m.copy_from_slice(&rv[..9]);
                    RawRotation::Matrix(m)
                }
                Formulation::Real => RawRotation::Quaternion([rv[0], rv[1], rv[2], rv[3]]),
            });
        }
        for &(d, nv) in &self.plane_vars {
            out.d.push(p.variable_value(x, d)[0]);
            let v = p.variable_value(x, nv);
            out.n.push([v[0], v[1], v[2]]);
        }
        out
    }
}

/// The result of the independent feasibility check of a returned point.
#[derive(Clone, Debug, PartialEq)]
pub struct Feasibility {
    /// The largest violation of any constraint (≤ 0 when all hold strictly).
    pub max_violation: f64,
    /// A description of the most violated constraint.
    pub worst: String,
}

impl Feasibility {
    /// True when no constraint is violated by more than `tol`.
    pub fn holds(&self, tol: f64) -> bool {
        self.max_violation <= tol
    }
}

/// Recomputes every constraint of the problem at `point` in plain code, independently of
/// the [`Function`] implementations: the 5 box planes for every cube, both sides of every
/// separating plane (with the normalized quaternion and normal in the real formulation),
/// and the representation constraints: ‖q‖ = 1 and ‖n‖ = 1 (real), RᵀR = I and
/// det R = 1, ‖n‖ = 1 (manifold).
pub fn check_feasibility(set: &CubeSet, point: &RawPoint) -> Feasibility {
    let mut worst = Feasibility {
        max_violation: f64::NEG_INFINITY,
        worst: String::new(),
    };
    let mut note = |violation: f64, what: &dyn Fn() -> String| {
        // NaN counts as an infinite violation.
        let v = if violation.is_nan() {
            f64::INFINITY
        } else {
            violation
        };
        if v > worst.max_violation {
            worst.max_violation = v;
            worst.worst = what();
        }
    };
    let verts = set.vertices();
    let mut rots: Vec<Matrix3<f64>> = Vec::with_capacity(point.rotations.len());
    for (i, r) in point.rotations.iter().enumerate() {
        match r {
            RawRotation::Matrix(m) => {
                let m = Matrix3::from_column_slice(m);
                let orth = (m.transpose() * m - Matrix3::identity()).abs().max();
                note(orth, &|| format!("R{i}ᵀR{i} = I"));
                note((m.determinant() - 1.0).abs(), &|| format!("det R{i} = 1"));
                rots.push(m);
            }
            RawRotation::Quaternion(q) => {
                let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
                note((norm - 1.0).abs(), &|| format!("|q{i}| = 1"));
                let (w, x, y, z) = (q[0] / norm, q[1] / norm, q[2] / norm, q[3] / norm);
                rots.push(Matrix3::new(
                    1.0 - 2.0 * (y * y + z * z),
                    2.0 * (x * y - w * z),
                    2.0 * (x * z + w * y),
                    2.0 * (x * y + w * z),
                    1.0 - 2.0 * (x * x + z * z),
                    2.0 * (y * z - w * x),
                    2.0 * (x * z - w * y),
                    2.0 * (y * z + w * x),
                    1.0 - 2.0 * (x * x + y * y),
                ));
            }
        }
    }
    let vertex = |i: usize, k: usize| -> Vector3<f64> {
        Vector3::from(point.t[i]) + rots[i] * Vector3::from(verts[k])
    };
    for i in 0..point.t.len() {
        for (p, plane) in set.box_planes.iter().enumerate() {
            let n = Vector3::from(plane.n);
            for k in 0..8 {
                let violation = plane.d - vertex(i, k).dot(&n);
                note(violation, &|| {
                    format!("vertex {k} of cube {i} above box plane {p}")
                });
            }
        }
    }
    for (p, (i, j)) in pairs(point.t.len()).into_iter().enumerate() {
        let raw = Vector3::from(point.n[p]);
        let norm = raw.norm();
        note((norm - 1.0).abs(), &|| format!("|n{i}_{j}| = 1"));
        let n = raw / norm;
        let d = point.d[p];
        for k in 0..8 {
            note(d - vertex(i, k).dot(&n), &|| {
                format!("vertex {k} of cube {i} above separating plane ({i}, {j})")
            });
            note(vertex(j, k).dot(&n) - d, &|| {
                format!("vertex {k} of cube {j} below separating plane ({i}, {j})")
            });
        }
    }
    worst
}

/// A point in the file format of `--solutions` (docs/formats.md): unit quaternions (w, x, y, z)
/// with w ≥ 0 and unit normals.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SolutionRecord {
    /// Termination status of the solver ([`Status::as_str`]).
    pub status: String,
    /// Whether the status is converged and the independent feasibility check passed.
    pub success: bool,
    /// Largest constraint violation found by [`check_feasibility`].
    pub max_violation: f64,
    /// Cube poses.
    pub cubes: Vec<CubePose>,
    /// Separating planes, in pair order.
    pub planes: Vec<Plane>,
}

/// Converts a raw point to unit quaternions and normals.
pub fn to_poses(point: &RawPoint) -> (Vec<CubePose>, Vec<Plane>) {
    let cubes = point
        .t
        .iter()
        .zip(&point.rotations)
        .map(|(t, r)| {
            let q = match r {
                RawRotation::Matrix(m) => {
                    let rot = Rotation3::from_matrix_unchecked(Matrix3::from_column_slice(m));
                    let uq = UnitQuaternion::from_rotation_matrix(&rot);
                    [uq.w, uq.i, uq.j, uq.k]
                }
                RawRotation::Quaternion(q) => {
                    let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
                    q.map(|v| v / norm)
                }
            };
            let q = if q[0] < 0.0 { q.map(|v| -v) } else { q };
            CubePose { t: *t, q }
        })
        .collect();
    let planes = point
        .n
        .iter()
        .zip(&point.d)
        .map(|(n, d)| {
            let norm = dot(n, n).sqrt();
            Plane {
                n: n.map(|v| v / norm),
                d: *d,
            }
        })
        .collect();
    (cubes, planes)
}

/// The outcome of solving one instance.
#[derive(Clone, Debug)]
pub struct InstanceOutcome {
    /// Termination status.
    pub status: Status,
    /// Converged and independently feasible.
    pub success: bool,
    /// Iterations (main + restoration).
    pub iterations: usize,
    /// Wall time of the solve only (problem construction excluded), seconds.
    pub time_s: f64,
    /// Cost (32) at the returned point.
    pub cost: f64,
    /// The independent feasibility check.
    pub feasibility: Feasibility,
    /// The returned point.
    pub point: RawPoint,
    /// The solver's counters and timers.
    pub stats: SolveStats,
    /// Of the iterations, those in restoration.
    pub restoration_iterations: usize,
}

impl InstanceOutcome {
    /// The record written by `--solutions`.
    pub fn solution_record(&self) -> SolutionRecord {
        let (cubes, planes) = to_poses(&self.point);
        SolutionRecord {
            status: self.status.as_str().to_string(),
            success: self.success,
            max_violation: self.feasibility.max_violation,
            cubes,
            planes,
        }
    }
}

/// Builds and solves instance `index` of `set` with `solver` (whose workspaces are reused
/// from one call to the next), timing the solve only, and checks the returned point
/// independently.
pub fn solve_instance(
    set: &CubeSet,
    index: usize,
    formulation: Formulation,
    solver: &mut SqpSolver,
) -> Result<(InstanceOutcome, SolveResult), CubesError> {
    let instance = set.instances.get(index).ok_or_else(|| CubesError::Field {
        path: set.path.clone(),
        field: format!("instances[{index}]"),
        reason: format!("the file has {} instances", set.instances.len()),
    })?;
    let mut cp = build_problem(set, instance, formulation)?;
    let start = Instant::now();
    let result = solver.solve(&mut cp.problem);
    let time_s = start.elapsed().as_secs_f64();
    let point = cp.raw_point(&result.x);
    let feasibility = check_feasibility(set, &point);
    let cost = point.t.iter().map(|t| t[2]).sum();
    let success = result.status.is_converged() && feasibility.holds(set.feasibility_tolerance);
    Ok((
        InstanceOutcome {
            status: result.status,
            success,
            iterations: result.iterations,
            time_s,
            cost,
            feasibility,
            point,
            stats: result.stats.clone(),
            restoration_iterations: result.restoration_iterations,
        },
        result,
    ))
}

/// One run's summary: the JSON line of `postura bench cubes` (docs/formats.md).
///
/// Medians are over the successful instances (over all instances when none succeeded);
/// `median_time_per_iteration_s` is the median of each instance's time / iterations.
fn yes() -> bool {
    true
}

fn unit_scale() -> f64 {
    1.0
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BenchSummary {
    /// Always `"postura"`.
    pub solver: String,
    /// `"manifold"` or `"real"`.
    pub formulation: String,
    /// Quasi-Newton update of the main phase ([`postura_sqp::HessianUpdate::as_str`]).
    #[serde(default)]
    pub hessian: String,
    /// Grouped or individual Hessian approximation.
    #[serde(default)]
    pub hessian_mode: String,
    /// Scale of the initial quasi-Newton approximation
    /// ([`postura_sqp::SqpSettings::initial_hessian_scale`]).
    #[serde(default = "unit_scale")]
    pub initial_hessian_scale: f64,
    /// Whether the BFGS approximations had the eigenvalue floor at this size
    /// ([`postura_sqp::SqpSettings::floors_bfgs`]).
    #[serde(default = "yes")]
    pub regularize_bfgs: bool,
    /// Number of cubes.
    pub n_cubes: usize,
    /// Number of instances solved.
    pub instances: usize,
    /// Fraction of successes (converged and independently feasible).
    pub success_rate: f64,
    /// Median number of iterations.
    pub median_iterations: f64,
    /// Median solve time, seconds.
    pub median_time_s: f64,
    /// Median time per iteration, seconds.
    pub median_time_per_iteration_s: f64,
    /// Median cost (32) at the returned points.
    pub median_cost: f64,
    /// Mean solve time over all instances, seconds.
    #[serde(default)]
    pub mean_time_s: f64,
    /// Count of each termination status.
    #[serde(default)]
    pub statuses: BTreeMap<String, usize>,
    /// Instances whose status was converged but whose point failed the feasibility check.
    #[serde(default)]
    pub converged_infeasible: usize,
    /// Total solve time over all instances, seconds.
    #[serde(default)]
    pub total_time_s: f64,
    /// Share of the total solve time spent in the QP solver, function evaluations,
    /// quasi-Newton updates and Bunch–Kaufman regularization (the rest is the SQP logic).
    #[serde(default)]
    pub time_shares: BTreeMap<String, f64>,
    /// Mean number of QP solves per instance.
    #[serde(default)]
    pub mean_qp_solves: f64,
    /// Mean number of restoration iterations per instance.
    #[serde(default)]
    pub mean_restoration_iterations: f64,
}

/// The median of a list (mean of the two middle values for even lengths); NaN if empty.
pub fn median(values: &[f64]) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let k = v.len() / 2;
    if v.len() % 2 == 1 {
        v[k]
    } else {
        0.5 * (v[k - 1] + v[k])
    }
}

/// Summarizes a run's outcomes into the benchmark's JSON line.
pub fn summarize(
    n_cubes: usize,
    formulation: Formulation,
    settings: &SqpSettings,
    outcomes: &[InstanceOutcome],
) -> BenchSummary {
    let ok: Vec<&InstanceOutcome> = outcomes.iter().filter(|o| o.success).collect();
    let pool: Vec<&InstanceOutcome> = if ok.is_empty() {
        outcomes.iter().collect()
    } else {
        ok.clone()
    };
    let med = |f: &dyn Fn(&InstanceOutcome) -> f64| {
        median(&pool.iter().map(|o| f(o)).collect::<Vec<_>>())
    };
    let mut statuses = BTreeMap::new();
    for o in outcomes {
        *statuses.entry(o.status.as_str().to_string()).or_insert(0) += 1;
    }
    let k = outcomes.len();
    let mean = |f: &dyn Fn(&InstanceOutcome) -> f64| {
        if k == 0 {
            f64::NAN
        } else {
            outcomes.iter().map(f).sum::<f64>() / k as f64
        }
    };
    let total: f64 = outcomes.iter().map(|o| o.time_s).sum();
    let solver_total: f64 = outcomes
        .iter()
        .map(|o| o.stats.total_time.as_secs_f64())
        .sum();
    let mut time_shares = BTreeMap::new();
    if solver_total > 0.0 {
        type Part<'a> = (&'a str, &'a dyn Fn(&SolveStats) -> f64);
        let parts: [Part; 4] = [
            ("qp", &|s| s.qp_time.as_secs_f64()),
            ("evaluation", &|s| s.evaluation_time.as_secs_f64()),
            ("hessian", &|s| s.hessian_time.as_secs_f64()),
            ("regularization", &|s| s.regularization_time.as_secs_f64()),
        ];
        for (name, f) in parts {
            let t: f64 = outcomes.iter().map(|o| f(&o.stats)).sum();
            time_shares.insert(name.to_string(), t / solver_total);
        }
    }
    BenchSummary {
        solver: "postura".into(),
        formulation: formulation.as_str().into(),
        hessian: settings.hessian_update.as_str().into(),
        hessian_mode: settings.hessian_mode.as_str().into(),
        initial_hessian_scale: settings.initial_hessian_scale,
        regularize_bfgs: settings.floors_bfgs(formulation.tangent_size(n_cubes)),
        n_cubes,
        instances: k,
        success_rate: if k == 0 {
            0.0
        } else {
            ok.len() as f64 / k as f64
        },
        median_iterations: med(&|o| o.iterations as f64),
        median_time_s: med(&|o| o.time_s),
        median_time_per_iteration_s: med(&|o| o.time_s / o.iterations.max(1) as f64),
        median_cost: med(&|o| o.cost),
        mean_time_s: mean(&|o| o.time_s),
        statuses,
        converged_infeasible: outcomes
            .iter()
            .filter(|o| o.status.is_converged() && !o.success)
            .count(),
        total_time_s: total,
        time_shares,
        mean_qp_solves: mean(&|o| o.stats.qp_solves as f64),
        mean_restoration_iterations: mean(&|o| o.restoration_iterations as f64),
    }
}
