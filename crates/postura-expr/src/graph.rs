//! The expression graph (mathematical layer of Sec. IV-A): an arena of nodes, each with
//! its value and its Jacobian with respect to the variables it depends on, propagated
//! forward by the chain rule.
//!
//! Layouts (`Kind`):
//! - Scalar: 1 number; Coordinate: 3; Array(n): n. Their *delta* (the space in which
//!   Jacobian rows are written) is the value itself.
//! - Rotation: 9 numbers, a column-major rotation matrix R; delta w ∈ R^3 with
//!   dR = [w]× R (the spatial angular velocity).
//! - Transformation: 12 numbers [t, vec(R)] (the layout of the R^3 × SO(3) manifold);
//!   delta (dt, w) ∈ R^6 with dt the derivative of t and dR = [w]× R.
//!
//! The Jacobian of a node is written with respect to the *tangent* coordinates z of the
//! variables it depends on (d/dz e(v ⊕ z) at z = 0), one dense column block per variable,
//! in increasing variable order. Values and Jacobians live in two flat buffers allocated
//! when nodes are created; an evaluation pass (keyed by a stamp that changes whenever a
//! variable value changes) computes each needed node once and allocates nothing.

use crate::function::{ExprFunction, InputMode};
use crate::tape::Tape;
use nalgebra::{DMatrix, Matrix3, Vector3};
use postura_manifold::ManifoldRef;
use postura_sqp::{Args, VariableId};
use std::collections::HashMap;
use std::ops::Range;

/// The type (layout) of an expression's value, one of the five of Sec. IV-A.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Kind {
    /// A real number.
    Scalar,
    /// An element of R^3.
    Coordinate,
    /// A 3×3 rotation matrix (column-major).
    Rotation,
    /// A rigid transformation [t, vec(R)].
    Transformation,
    /// A vector of dynamic size.
    Array(usize),
}

impl Kind {
    /// Number of stored values.
    pub fn value_len(self) -> usize {
        match self {
            Kind::Scalar => 1,
            Kind::Coordinate => 3,
            Kind::Rotation => 9,
            Kind::Transformation => 12,
            Kind::Array(n) => n,
        }
    }
    /// Number of Jacobian rows (size of the delta).
    pub fn delta_len(self) -> usize {
        match self {
            Kind::Scalar => 1,
            Kind::Coordinate | Kind::Rotation => 3,
            Kind::Transformation => 6,
            Kind::Array(n) => n,
        }
    }
    /// Whether the value is a plain vector (Scalar, Coordinate or Array).
    pub fn is_vector_like(self) -> bool {
        matches!(self, Kind::Scalar | Kind::Coordinate | Kind::Array(_))
    }
    pub(crate) fn label(self) -> String {
        match self {
            Kind::Scalar => "a Scalar".into(),
            Kind::Coordinate => "a Coordinate".into(),
            Kind::Rotation => "a Rotation".into(),
            Kind::Transformation => "a Transformation".into(),
            Kind::Array(n) => format!("an Array of size {n}"),
        }
    }
}

/// Index of a node in its graph.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct NodeId(pub(crate) usize);

/// How a variable's manifold is seen by expressions.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum VarKind {
    /// R^n: an Array (or Scalar / Coordinate), delta = z.
    Euclidean,
    /// SO(3): a Rotation, w = R z.
    Rotation,
    /// S^2: a unit Coordinate, delta = B(x) z (B the tangent basis, 2 columns).
    Sphere,
    /// R^3 × SO(3): a Transformation, (dt, w) = (z_t, R z_ω).
    Pose,
    /// Any other manifold: only usable by variable functions.
    Opaque,
}

pub(crate) struct VarData {
    pub(crate) id: VariableId,
    pub(crate) name: String,
    pub(crate) manifold: ManifoldRef,
    pub(crate) kind: VarKind,
    pub(crate) node: NodeId,
    pub(crate) tangent: usize,
}

pub(crate) enum Op {
    Constant,
    Variable(usize),
    Add,
    Sub,
    Neg,
    ScaleConst(f64),
    /// children: (scalar s, vector a) → s a.
    ScalarMul,
    Dot,
    Cross,
    Norm,
    SquaredNorm,
    RotCompose,
    RotInverse,
    RotApply,
    RotInvApply,
    TfCompose,
    TfInverse,
    TfApply,
    TfInvApply,
    TfRotate,
    TfInvRotate,
    TfRotation,
    TfTranslation,
    /// children: (R, t).
    TfFromParts,
    /// Row offset of each child.
    Stack(Vec<usize>),
    /// Rows [start, start + len) of an Array/Coordinate.
    Slice(usize),
    User(Box<UserNode>),
}

pub(crate) struct UserNode {
    pub(crate) f: Box<dyn ExprFunction>,
    pub(crate) mode: InputMode,
    /// Value ranges of the inputs in the values buffer.
    pub(crate) ranges: Vec<Range<usize>>,
    /// Local Jacobian: output delta rows × Σ input widths.
    pub(crate) local: DMatrix<f64>,
    /// Columns of each input in `local`.
    pub(crate) cols: Vec<Range<usize>>,
}

pub(crate) struct Node {
    pub(crate) op: Op,
    pub(crate) kind: Kind,
    pub(crate) children: Vec<NodeId>,
    pub(crate) val_off: usize,
    pub(crate) vlen: usize,
    pub(crate) drows: usize,
    /// Sorted indices of the variables this node depends on.
    pub(crate) deps: Vec<usize>,
    pub(crate) ncols: usize,
    pub(crate) constant: bool,
    /// Per-iterate cache stamps (user nodes on variables).
    pub(crate) val_stamp: u64,
    pub(crate) jac_stamp: u64,
}

pub(crate) struct FrameData {
    pub(crate) name: String,
    pub(crate) parent: Option<usize>,
    /// Pose of the frame in its parent (maps frame coordinates to parent coordinates).
    pub(crate) pose: NodeId,
    pub(crate) depth: usize,
}

/// The arena owning every node, variable and frame of one expression graph.
pub struct Graph {
    pub(crate) nodes: Vec<Node>,
    pub(crate) values: Vec<f64>,
    pub(crate) vars: Vec<VarData>,
    /// Changes whenever a variable value changes.
    pub(crate) stamp: u64,
    pub(crate) frames: Vec<FrameData>,
    pub(crate) frame_memo: HashMap<(usize, usize), NodeId>,
    cse: HashMap<(u8, Vec<usize>, u64), NodeId>,
}

#[inline]
fn v3(s: &[f64]) -> Vector3<f64> {
    Vector3::new(s[0], s[1], s[2])
}
#[inline]
fn m3(s: &[f64]) -> Matrix3<f64> {
    Matrix3::from_column_slice(&s[..9])
}
#[inline]
fn put3(o: &mut [f64], v: &Vector3<f64>) {
    o[0] = v[0];
    o[1] = v[1];
    o[2] = v[2];
}

impl Default for Graph {
    fn default() -> Self {
        Self::new()
    }
}

impl Graph {
    /// An empty graph with its World frame.
    pub fn new() -> Self {
        let mut g = Graph {
            nodes: Vec::new(),
            values: Vec::new(),
            vars: Vec::new(),
            stamp: 1,
            frames: Vec::new(),
            frame_memo: HashMap::new(),
            cse: HashMap::new(),
        };
        let mut id = [0.0; 12];
        id[3] = 1.0;
        id[7] = 1.0;
        id[11] = 1.0;
        let pose = g.constant(Kind::Transformation, &id);
        g.frames.push(FrameData {
            name: "world".into(),
            parent: None,
            pose,
            depth: 0,
        });
        g
    }

    /// Number of nodes.
    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }

    pub(crate) fn kind(&self, n: NodeId) -> Kind {
        self.nodes[n.0].kind
    }

    pub(crate) fn value(&self, n: NodeId) -> &[f64] {
        let node = &self.nodes[n.0];
        &self.values[node.val_off..node.val_off + node.vlen]
    }

    pub(crate) fn is_constant(&self, n: NodeId) -> bool {
        self.nodes[n.0].constant
    }

    /// A constant node.
    pub(crate) fn constant(&mut self, kind: Kind, value: &[f64]) -> NodeId {
        debug_assert_eq!(value.len(), kind.value_len());
        let id = self.push(Op::Constant, kind, Vec::new(), None);
        let off = self.nodes[id.0].val_off;
        self.values[off..off + value.len()].copy_from_slice(value);
        id
    }

    /// A variable leaf; `initial` must be on the manifold.
    pub(crate) fn variable(
        &mut self,
        id: VariableId,
        name: &str,
        manifold: ManifoldRef,
        vkind: VarKind,
        initial: &[f64],
    ) -> usize {
        let index = self.vars.len();
        let kind = match vkind {
            VarKind::Rotation => Kind::Rotation,
            VarKind::Pose => Kind::Transformation,
            VarKind::Sphere => Kind::Coordinate,
            VarKind::Euclidean | VarKind::Opaque => Kind::Array(manifold.repr_size()),
        };
        let tangent = manifold.tangent_size();
        self.vars.push(VarData {
            id,
            name: name.to_string(),
            manifold,
            kind: vkind,
            node: NodeId(usize::MAX),
            tangent,
        });
        let node = self.push(Op::Variable(index), kind, Vec::new(), Some(index));
        if vkind == VarKind::Opaque {
            // No delta: the node is only an input of variable functions.
            let n = &mut self.nodes[node.0];
            n.drows = 0;
            n.vlen = initial.len();
        }
        self.vars[index].node = node;
        let off = self.nodes[node.0].val_off;
        self.values[off..off + initial.len()].copy_from_slice(initial);
        index
    }

    /// Sets a variable's value (already checked); returns whether it changed.
    pub(crate) fn set_var(&mut self, var: usize, x: &[f64]) -> bool {
        let node = &self.nodes[self.vars[var].node.0];
        let slot = &mut self.values[node.val_off..node.val_off + node.vlen];
        if slot == x {
            return false;
        }
        slot.copy_from_slice(x);
        self.stamp += 1;
        true
    }

    /// Creates (or reuses, for pure operations) a node.
    pub(crate) fn op(&mut self, op: Op, kind: Kind, children: Vec<NodeId>) -> NodeId {
        let key = self.cse_key(&op, &children);
        if let Some(k) = &key {
            if let Some(&n) = self.cse.get(k) {
                return n;
            }
        }
        let n = self.push(op, kind, children, None);
        if let Some(k) = key {
            self.cse.insert(k, n);
        }
        n
    }

    fn cse_key(&self, op: &Op, children: &[NodeId]) -> Option<(u8, Vec<usize>, u64)> {
        let (tag, param) = match op {
            Op::Constant | Op::Variable(_) | Op::User(_) => return None,
            Op::Add => (1, 0),
            Op::Sub => (2, 0),
            Op::Neg => (3, 0),
            Op::ScaleConst(k) => (4, k.to_bits()),
            Op::ScalarMul => (5, 0),
            Op::Dot => (6, 0),
            Op::Cross => (7, 0),
            Op::Norm => (8, 0),
            Op::SquaredNorm => (9, 0),
            Op::RotCompose => (10, 0),
            Op::RotInverse => (11, 0),
            Op::RotApply => (12, 0),
            Op::RotInvApply => (13, 0),
            Op::TfCompose => (14, 0),
            Op::TfInverse => (15, 0),
            Op::TfApply => (16, 0),
            Op::TfInvApply => (17, 0),
            Op::TfRotate => (18, 0),
            Op::TfInvRotate => (19, 0),
            Op::TfRotation => (20, 0),
            Op::TfTranslation => (21, 0),
            Op::TfFromParts => (22, 0),
            Op::Stack(_) => (23, 0),
            Op::Slice(s) => (24, *s as u64),
        };
        // Constant children are distinct nodes even when equal: key on node ids only.
        Some((tag, children.iter().map(|c| c.0).collect(), param))
    }

    pub(crate) fn push(
        &mut self,
        op: Op,
        kind: Kind,
        children: Vec<NodeId>,
        var: Option<usize>,
    ) -> NodeId {
        let mut deps: Vec<usize> = match var {
            Some(v) => vec![v],
            None => Vec::new(),
        };
        for c in &children {
            deps.extend_from_slice(&self.nodes[c.0].deps);
        }
        deps.sort_unstable();
        deps.dedup();
        let ncols = deps.iter().map(|&d| self.vars[d].tangent).sum();
        let vlen = kind.value_len();
        let drows = kind.delta_len();
        let val_off = self.values.len();
        self.values.resize(val_off + vlen, 0.0);
        let constant = deps.is_empty();
        let is_op = !matches!(op, Op::Constant);
        self.nodes.push(Node {
            op,
            kind,
            children,
            val_off,
            vlen,
            drows,
            deps,
            ncols,
            constant,
            val_stamp: 0,
            jac_stamp: 0,
        });
        let id = NodeId(self.nodes.len() - 1);
        if constant && is_op {
            // Constant folding: evaluate once, now.
            self.eval_value(id.0);
        }
        id
    }

    /// The non-constant nodes `out` depends on, in evaluation (index) order.
    pub(crate) fn plan(&self, out: &[NodeId]) -> Vec<usize> {
        let mut seen = vec![false; self.nodes.len()];
        let mut stack: Vec<usize> = out.iter().map(|n| n.0).collect();
        while let Some(i) = stack.pop() {
            if seen[i] || self.nodes[i].constant {
                continue;
            }
            seen[i] = true;
            stack.extend(self.nodes[i].children.iter().map(|c| c.0));
        }
        (0..self.nodes.len()).filter(|&i| seen[i]).collect()
    }

    pub(crate) fn eval_value(&mut self, i: usize) {
        let (before, rest) = self.nodes.split_at_mut(i);
        let node = &mut rest[0];
        let (vb, va) = self.values.split_at_mut(node.val_off);
        let out = &mut va[..node.vlen];
        let ch = |k: usize| -> &[f64] {
            let c = &before[node.children[k].0];
            &vb[c.val_off..c.val_off + c.vlen]
        };
        match &mut node.op {
            Op::Constant | Op::Variable(_) => {}
            Op::Add => {
                let (a, b) = (ch(0), ch(1));
                for k in 0..out.len() {
                    out[k] = a[k] + b[k];
                }
            }
            Op::Sub => {
                let (a, b) = (ch(0), ch(1));
                for k in 0..out.len() {
                    out[k] = a[k] - b[k];
                }
            }
            Op::Neg => {
                let a = ch(0);
                for k in 0..out.len() {
                    out[k] = -a[k];
                }
            }
            Op::ScaleConst(s) => {
                let a = ch(0);
                for k in 0..out.len() {
                    out[k] = *s * a[k];
                }
            }
            Op::ScalarMul => {
                let (s, a) = (ch(0)[0], ch(1));
                for k in 0..out.len() {
                    out[k] = s * a[k];
                }
            }
            Op::Dot => {
                let (a, b) = (ch(0), ch(1));
                let mut acc = 0.0;
                for k in 0..a.len() {
                    acc += a[k] * b[k];
                }
                out[0] = acc;
            }
            Op::Cross => put3(out, &v3(ch(0)).cross(&v3(ch(1)))),
            Op::Norm => out[0] = ch(0).iter().map(|x| x * x).sum::<f64>().sqrt(),
            Op::SquaredNorm => out[0] = ch(0).iter().map(|x| x * x).sum::<f64>(),
            Op::RotCompose => out.copy_from_slice((m3(ch(0)) * m3(ch(1))).as_slice()),
            Op::RotInverse => out.copy_from_slice(m3(ch(0)).transpose().as_slice()),
            Op::RotApply => put3(out, &(m3(ch(0)) * v3(ch(1)))),
            Op::RotInvApply => put3(out, &(m3(ch(0)).tr_mul(&v3(ch(1))))),
            Op::TfCompose => {
                let (a, b) = (ch(0), ch(1));
                let ra = m3(&a[3..]);
                put3(&mut out[..3], &(v3(a) + ra * v3(b)));
                out[3..12].copy_from_slice((ra * m3(&b[3..])).as_slice());
            }
            Op::TfInverse => {
                let a = ch(0);
                let rt = m3(&a[3..]).transpose();
                put3(&mut out[..3], &(-(rt * v3(a))));
                out[3..12].copy_from_slice(rt.as_slice());
            }
            Op::TfApply => {
                let (a, p) = (ch(0), ch(1));
                put3(out, &(m3(&a[3..]) * v3(p) + v3(a)));
            }
            Op::TfInvApply => {
                let (a, p) = (ch(0), ch(1));
                put3(out, &m3(&a[3..]).tr_mul(&(v3(p) - v3(a))));
            }
            Op::TfRotate => {
                let (a, p) = (ch(0), ch(1));
                put3(out, &(m3(&a[3..]) * v3(p)));
            }
            Op::TfInvRotate => {
                let (a, p) = (ch(0), ch(1));
                put3(out, &m3(&a[3..]).tr_mul(&v3(p)));
            }
            Op::TfRotation => out.copy_from_slice(&ch(0)[3..12]),
            Op::TfTranslation => out.copy_from_slice(&ch(0)[..3]),
            Op::TfFromParts => {
                out[..3].copy_from_slice(ch(1));
                out[3..12].copy_from_slice(ch(0));
            }
            Op::Stack(offsets) => {
                for (k, &o) in offsets.iter().enumerate() {
                    let c = ch(k);
                    out[o..o + c.len()].copy_from_slice(c);
                }
            }
            Op::Slice(s) => {
                let n = out.len();
                out.copy_from_slice(&ch(0)[*s..*s + n]);
            }
            Op::User(u) => {
                let args = Args::new(vb, &u.ranges);
                u.f.evaluate(args, out, None);
            }
        }
    }

    /// Evaluates `out` and returns its value and Jacobian block with respect to `var`
    /// (delta rows × tangent size of the variable; zero if independent). Allocates.
    pub(crate) fn value_and_diff(
        &mut self,
        out: NodeId,
        var: Option<usize>,
    ) -> (Vec<f64>, DMatrix<f64>) {
        let mut tape = Tape::compile(self, out);
        tape.run(self, var.is_some());
        let kind = self.nodes[out.0].kind;
        let value = tape.value_of(kind).to_vec();
        let (rows, cols) = tape.shape();
        let Some(v) = var else {
            return (value, DMatrix::zeros(rows, 0));
        };
        let t = self.vars[v].tangent;
        let mut d = DMatrix::zeros(rows, t);
        if let Ok(pos) = tape.vars.binary_search(&v) {
            let mut full = DMatrix::zeros(rows, cols);
            tape.write_jacobian(full.as_view_mut());
            let c0 = tape.var_cols[pos];
            d.copy_from(&full.columns(c0, t));
        }
        (value, d)
    }
}
