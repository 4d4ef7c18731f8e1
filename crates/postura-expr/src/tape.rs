//! The compiled evaluation of one expression (the hot path of Sec. IV-A): the nodes an
//! output depends on are flattened, once, into a tape of instructions with resolved
//! offsets into a private workspace, and evaluated by straight-line fixed-size kernels.
//!
//! - Jacobian columns are the tangent coordinates of the function's variables, and rows
//!   the *deltas* of the nodes ((dt, w) for a Transformation, w for a Rotation with
//!   dR = [w]× R): a pose variable's leaf Jacobian is [I 0; 0 R] (w = R z_ω), a rotation's
//!   R, written only if a generic kernel reads it; a unit vector's delta columns dx are
//!   converted once, at the output (dx = (I − xxᵀ) z).
//! - Rigid attachments to a pose (frames fixed on a body, their origins and axes) keep
//!   their Jacobian in closed form relative to that pose ([`Form`]), fused into the dot
//!   products that consume them (the planar contact of eq. 25 is 4 such dot products);
//!   a dot product that is a row of the output is written straight into the function's
//!   Jacobian, the other rows are copied from the workspace.
//! - Every node's Jacobian is a dense block of the workspace (delta rows × all the
//!   function's columns, with a leading dimension) whose structural non-zeros lie, per row
//!   group (the t and w rows of a Transformation, all rows otherwise), in a known column
//!   range (its *hull*). Kernels only visit hulls; the rest of the workspace is zeroed once
//!   and never written, so nothing is re-zeroed per iterate.
//! - Translation / rotation parts and slices are views (no instruction); the parts of a
//!   stack used nowhere else are computed in place, inside the stack.
//! - User function nodes on variables keep the graph-wide per-iterate cache (a robot body
//!   pose is computed once per iterate for all the functions that use it).

use crate::function::InputMode;
use crate::graph::{Graph, Kind, NodeId, Op, UserNode, VarKind};
use nalgebra::{DMatrixViewMut, Matrix3, Vector3};
use postura_sqp::Args;
use std::ops::Range;

/// A range of Jacobian columns holding the structural non-zeros of a row group.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
struct Hull {
    lo: usize,
    hi: usize,
}

impl Hull {
    const EMPTY: Hull = Hull { lo: 0, hi: 0 };
    #[inline(always)]
    fn has(self, c: usize) -> bool {
        c >= self.lo && c < self.hi
    }
    fn is_empty(self) -> bool {
        self.lo >= self.hi
    }
    fn union(self, o: Hull) -> Hull {
        if self.is_empty() {
            o
        } else if o.is_empty() {
            self
        } else {
            Hull {
                lo: self.lo.min(o.lo),
                hi: self.hi.max(o.hi),
            }
        }
    }
    fn cols(self) -> Range<usize> {
        self.lo..self.hi
    }
}

/// Where a node lives in the workspace: value offset, Jacobian offset and leading
/// dimension, and the hulls of its row groups (t and w rows for a Transformation; for
/// other kinds both entries are the hull of all rows).
#[derive(Clone, Copy, Debug, Default)]
struct Opd {
    v: usize,
    j: usize,
    ld: usize,
    h: [Hull; 2],
}

impl Opd {
    fn all(&self) -> Hull {
        self.h[0].union(self.h[1])
    }
}

/// The pose `B` a closed-form Jacobian is relative to.
#[derive(Clone, Copy, Debug)]
enum Base {
    /// A pose variable (or rotation variable, `t` empty) of rotation R (value offset `r`):
    /// J_t = I on the columns `t`, J_w = R on the columns `w`, each 3 wide.
    Var { t: Hull, w: Hull, r: usize },
    /// A Transformation node whose 6-row Jacobian is in the workspace (e.g. a robot body
    /// pose q ↦ T(q)).
    Dense(Opd),
}

impl Base {
    fn same(&self, o: &Base) -> bool {
        match (self, o) {
            (
                Base::Var { t, w, r },
                Base::Var {
                    t: t2,
                    w: w2,
                    r: r2,
                },
            ) => t == t2 && w == w2 && r == r2,
            (Base::Dense(a), Base::Dense(b)) => a.j == b.j && a.ld == b.ld,
            _ => false,
        }
    }
    /// Columns of the t rows and of the w rows of B's Jacobian.
    fn hulls(&self) -> [Hull; 2] {
        match self {
            Base::Var { t, w, .. } => [*t, *w],
            Base::Dense(b) => b.h,
        }
    }
}

/// A Jacobian known in closed form relative to a base pose B of Jacobian rows (J_t; J_w):
/// the rigid attachments of Sec. IV-A (a frame fixed on a body, its origin, its axes, and
/// constant offsets of those). Column-wise, for
/// - a Coordinate: J = α J_t + β J_w × arm (e.g. a point at lever arm `arm` from B's
///   origin: α = β = 1; a vector v fixed in B: α = 0, β = 1, arm = v),
/// - a Transformation: t rows as a Coordinate (α = 1), w rows J_w,
/// - a Rotation: J_w.
///
/// `arm` is a value offset in the workspace, meaningful when β ≠ 0. The Jacobian block is
/// only written (*materialised*) when an instruction that is not form-aware reads it.
#[derive(Clone, Copy, Debug)]
struct Form {
    base: Base,
    alpha: f64,
    beta: f64,
    arm: usize,
}

impl Form {
    /// Hull of the Coordinate (or t rows) Jacobian.
    fn hull(&self) -> Hull {
        let [ht, hw] = self.base.hulls();
        let t = if self.alpha != 0.0 { ht } else { Hull::EMPTY };
        let w = if self.beta != 0.0 { hw } else { Hull::EMPTY };
        t.union(w)
    }
    fn scaled(&self, s: f64) -> Form {
        Form {
            alpha: self.alpha * s,
            beta: self.beta * s,
            ..*self
        }
    }
}

/// The coefficients of one operand of a fused dot product: its Jacobian is
/// α J_t + β J_w × arm relative to the common base (α = β = 0 for a constant).
#[derive(Clone, Copy, Debug)]
struct Coef {
    alpha: f64,
    beta: f64,
    arm: usize,
}

/// One dot product of a `DotGroup`: value offsets of the operands and of the output, the
/// output's Jacobian row (offset and leading dimension) and hull, and which of the t and
/// w parts are structurally non-zero.
#[derive(Clone, Copy, Debug)]
struct DotItem {
    a: usize,
    fa: Coef,
    b: usize,
    fb: Coef,
    v: usize,
    j: usize,
    ld: usize,
    hull: Hull,
    has_t: bool,
    has_w: bool,
    /// Row of the function's Jacobian it is, when written there directly ([`NO_ROW`]
    /// otherwise).
    row: usize,
    /// Whether `a` is a constant and `b` a vector fixed in the base (α = 0, β = 1,
    /// arm = b): then ∂/∂t = 0 and ∂/∂w = b × a (a unit axis against a constant direction,
    /// three of the four rows of eq. 25).
    axis: bool,
}

/// No direct output row.
const NO_ROW: usize = usize::MAX;

/// The function's Jacobian, written in place by the kernels of its direct rows: element
/// (r, c) at `p + r rs + c cs`, shape checked against the tape's.
#[derive(Clone, Copy)]
struct Dst {
    p: *mut f64,
    rs: usize,
    cs: usize,
}

impl Dst {
    #[inline(always)]
    fn put(&self, r: usize, c: usize, v: f64) {
        // SAFETY: `Dst` is only made by `Tape::run_args` from a view of the tape's shape;
        // direct rows are < rows and their columns < ncols (`Tape::validate`).
        unsafe { *self.p.add(r * self.rs + c * self.cs) = v }
    }
}

/// Whether a node's Jacobian block still has to be written before a generic kernel reads
/// it (only nodes with a [`Form`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
enum Pending {
    #[default]
    No,
    /// Its own block, from its form.
    Own,
    /// A view into the block of this node.
    Parent(usize),
}

#[inline(always)]
fn put(o: &Opd, r0: usize, c: usize) -> usize {
    o.j + c * o.ld + r0
}

#[derive(Debug)]
enum Ins {
    /// The Jacobian of a unit vector variable's leaf in its tangent coordinates: the
    /// basis B(u) of T_u S^2 (3 delta rows × 2 columns from `c`), per iterate.
    SphereLeaf {
        o: Opd,
        c: usize,
    },
    /// o = sa a + sb b (b optional): Add, Sub, Neg, ScaleConst, copies; `nv` values,
    /// `nj` Jacobian rows.
    Lin {
        a: Opd,
        sa: f64,
        b: Opd,
        sb: f64,
        o: Opd,
        nv: usize,
        nj: usize,
    },
    ScalarMul {
        s: Opd,
        a: Opd,
        o: Opd,
        n: usize,
    },
    Dot {
        a: Opd,
        b: Opd,
        o: Opd,
        n: usize,
    },
    Norm {
        a: Opd,
        o: Opd,
        n: usize,
        squared: bool,
    },
    Cross {
        a: Opd,
        b: Opd,
        o: Opd,
    },
    RotCompose {
        a: Opd,
        b: Opd,
        o: Opd,
    },
    RotInverse {
        a: Opd,
        o: Opd,
    },
    /// R v (`r0` = offset of R in the operand: 0 for a Rotation, 3 for a Transformation).
    Rotate {
        a: Opd,
        r0: usize,
        v: Opd,
        o: Opd,
    },
    /// Rᵀ v.
    InvRotate {
        a: Opd,
        r0: usize,
        v: Opd,
        o: Opd,
    },
    TfCompose {
        a: Opd,
        b: Opd,
        o: Opd,
    },
    /// `a` ∘ constant `b` for `a` with a [`Form`] (value only): also the new lever arm
    /// `arm` = arm_a + R_a t_b (arm_a when `has_arm`, else 0).
    ComposeArm {
        a: Opd,
        b: Opd,
        o: Opd,
        arm_a: usize,
        has_arm: bool,
        arm: usize,
    },
    /// `a` applied to a constant point for `a` with a [`Form`] (value only): also the new
    /// lever arm as in `ComposeArm`.
    ApplyArm {
        a: Opd,
        p: Opd,
        o: Opd,
        arm_a: usize,
        has_arm: bool,
        arm: usize,
    },
    /// R v for a constant v (value only; `axis` < 3 when v is that unit axis).
    RotVal {
        a: Opd,
        r0: usize,
        v: Opd,
        o: Opd,
        axis: usize,
    },
    /// Consecutive dot products a · b of operands in closed form on the same base (fused:
    /// value and the 6 partial derivatives with respect to the base delta, written to the
    /// output's columns in tangent coordinates, through B's Jacobian for a dense base).
    DotGroup {
        base: Base,
        items: Box<[DotItem]>,
    },
    /// Rows r0..r0 + 3, columns lo..lo + 3 of `o`'s Jacobian set to the rotation at value
    /// offset `r` (the w rows of a pose or rotation variable's leaf).
    CopyRot {
        r: usize,
        o: Opd,
        r0: usize,
        lo: usize,
    },
    /// Writes rows r0..r0 + 3 of `o`'s Jacobian from a Coordinate form (the α part of a
    /// variable base is written at compile time).
    Materialise {
        f: Form,
        o: Opd,
        r0: usize,
    },
    TfInverse {
        a: Opd,
        o: Opd,
    },
    TfApply {
        a: Opd,
        p: Opd,
        o: Opd,
    },
    TfInvApply {
        a: Opd,
        p: Opd,
        o: Opd,
    },
    User(Box<UserIns>),
}

#[derive(Debug)]
struct UserIns {
    node: usize,
    mode: InputMode,
    o: Opd,
    rows: usize,
    /// Delta mode: the inputs, their delta rows and first local column; value ranges
    /// of the inputs in the workspace.
    inputs: Vec<(Opd, usize, usize)>,
    ranges: Vec<Range<usize>>,
    /// Variable mode: (first local column, first function column, tangent width).
    blocks: Vec<(usize, usize, usize)>,
    /// Whether the blocks leave columns of the hull uncovered (then zeroed per call).
    gaps: bool,
    scratch: Vec<f64>,
}

/// Copy of a variable's value into the workspace, before the instructions.
#[derive(Clone, Copy, Debug)]
struct Load {
    /// Index of the variable among the function's arguments.
    arg: usize,
    /// Offset of its value in the graph.
    src: usize,
    dst: usize,
    n: usize,
}

/// A compiled expression: instructions, workspace, output location and column layout.
pub(crate) struct Tape {
    loads: Vec<Load>,
    /// Per output row: the hull of a row written directly into the function's Jacobian by
    /// a fused dot product (its other columns are zeroed), or None (copied).
    direct: Vec<Option<Hull>>,
    /// The rows that are not direct, and the (row, column) entries of the direct rows
    /// outside their hull.
    copied: Vec<usize>,
    zeros: Vec<(usize, usize)>,
    ins: Vec<Ins>,
    vals: Vec<f64>,
    jac: Vec<f64>,
    out: Opd,
    rows: usize,
    ncols: usize,
    /// Graph variable indices (sorted) and their first column.
    pub(crate) vars: Vec<usize>,
    pub(crate) var_cols: Vec<usize>,
}

#[derive(Clone, Copy, Default)]
struct Info {
    opd: Opd,
    done: bool,
    placed: bool,
    form: Option<Form>,
    pending: Pending,
}

impl Tape {
    /// Compiles the evaluation of node `out` (allocates; done once per function).
    pub(crate) fn compile(g: &Graph, out: NodeId) -> Tape {
        let plan = g.plan(&[out]);
        let onode = &g.nodes[out.0];
        let vars = onode.deps.clone();
        let mut var_cols = Vec::with_capacity(vars.len());
        let mut ncols = 0;
        for &v in &vars {
            var_cols.push(ncols);
            ncols += g.vars[v].tangent;
        }
        let col_of = |v: usize| var_cols[vars.binary_search(&v).unwrap_or(0)];
        let mut t = Tape {
            loads: Vec::new(),
            direct: vec![None; onode.drows],
            copied: Vec::new(),
            zeros: Vec::new(),
            ins: Vec::new(),
            vals: Vec::new(),
            jac: Vec::new(),
            out: Opd::default(),
            rows: onode.drows,
            ncols,
            vars: vars.clone(),
            var_cols: var_cols.clone(),
        };
        let mut info = vec![Info::default(); g.nodes.len()];
        let mut uses = vec![0usize; g.nodes.len()];
        for &i in &plan {
            for c in &g.nodes[i].children {
                uses[c.0] += 1;
            }
        }
        uses[out.0] += 1;
        // Reverse pass: storage, placing the parts of stacks in their stack.
        let is_view = |op: &Op| matches!(op, Op::TfRotation | Op::TfTranslation | Op::Slice(_));
        for &i in plan.iter().rev() {
            let n = &g.nodes[i];
            if !info[i].placed && !is_view(&n.op) {
                info[i].opd = t.alloc(n.kind);
                info[i].done = true;
            }
            if let Op::Stack(offsets) = &n.op {
                if !info[i].done {
                    continue;
                }
                let base = info[i].opd;
                for (k, c) in n.children.iter().enumerate() {
                    let ci = &mut info[c.0];
                    if uses[c.0] == 1 && !ci.done {
                        ci.opd = Opd {
                            v: base.v + offsets[k],
                            j: base.j + offsets[k],
                            ld: base.ld,
                            h: [Hull::EMPTY; 2],
                        };
                        ci.done = true;
                        ci.placed = true;
                        if g.nodes[c.0].constant {
                            let vl = g.nodes[c.0].vlen;
                            let o = ci.opd.v;
                            t.vals[o..o + vl].copy_from_slice(g.value(*c));
                        }
                    }
                }
            }
        }
        // Forward pass: hulls and instructions.
        for &i in &plan {
            t.emit(g, i, &mut info, &col_of);
        }
        t.out = t.operand(g, out, &mut info);
        t.need(g, out.0, &mut info);
        t.mark_direct();
        t.validate();
        t
    }

    fn alloc(&mut self, kind: Kind) -> Opd {
        let (vl, rows) = (kind.value_len(), kind.delta_len());
        let v = self.vals.len();
        self.vals.resize(v + vl, 0.0);
        let j = self.jac.len();
        self.jac.resize(j + rows * self.ncols, 0.0);
        Opd {
            v,
            j,
            ld: rows,
            h: [Hull::EMPTY; 2],
        }
    }

    /// The operand of node `c` (constants get a workspace slot on first use).
    fn operand(&mut self, g: &Graph, c: NodeId, info: &mut [Info]) -> Opd {
        if !info[c.0].done {
            let n = &g.nodes[c.0];
            debug_assert!(n.constant);
            let o = self.alloc(n.kind);
            self.vals[o.v..o.v + n.vlen].copy_from_slice(g.value(c));
            info[c.0].opd = o;
            info[c.0].done = true;
        }
        info[c.0].opd
    }

    fn emit(&mut self, g: &Graph, i: usize, info: &mut [Info], col_of: &dyn Fn(usize) -> usize) {
        let n = &g.nodes[i];
        let ch: Vec<Opd> = n
            .children
            .iter()
            .map(|&c| self.operand(g, c, info))
            .collect();
        if self.emit_form(g, i, info, &ch) {
            return;
        }
        // Generic kernels read their operands' Jacobian blocks.
        for c in &n.children {
            self.need(g, c.0, info);
        }
        let mut form = None;
        let mut pending = Pending::No;
        let placed = info[i].placed;
        let mut o = info[i].opd;
        let (nv, nj) = (n.vlen, n.drows);
        let one = |h: Hull| [h, h];
        let ins = match &n.op {
            Op::Constant => None,
            Op::Variable(v) => {
                let (ins, f, p) = self.emit_variable(g, i, *v, &mut o, col_of);
                form = f;
                pending = p;
                ins
            }
            Op::TfTranslation | Op::TfRotation | Op::Slice(_) => {
                self.emit_part(&n.op, ch[0], placed, &mut o, nv, nj)
            }
            Op::Stack(offsets) => {
                self.emit_stack(g, i, offsets, &ch, info, o);
                return;
            }
            Op::Add | Op::Sub => {
                let (a, b) = (ch[0], ch[1]);
                o.h = one(a.all().union(b.all()));
                let sb = if matches!(n.op, Op::Add) { 1.0 } else { -1.0 };
                Some(Ins::Lin {
                    a,
                    sa: 1.0,
                    b,
                    sb,
                    o,
                    nv,
                    nj,
                })
            }
            Op::Neg | Op::ScaleConst(_) => {
                let a = ch[0];
                o.h = one(a.all());
                let sa = if let Op::ScaleConst(s) = n.op {
                    s
                } else {
                    -1.0
                };
                Some(Ins::Lin {
                    a,
                    sa,
                    b: a,
                    sb: 0.0,
                    o,
                    nv,
                    nj,
                })
            }
            Op::ScalarMul => {
                let (s, a) = (ch[0], ch[1]);
                o.h = one(s.all().union(a.all()));
                Some(Ins::ScalarMul { s, a, o, n: nv })
            }
            Op::Dot => {
                let (a, b) = (ch[0], ch[1]);
                o.h = one(a.all().union(b.all()));
                Some(Ins::Dot {
                    a,
                    b,
                    o,
                    n: g.nodes[n.children[0].0].vlen,
                })
            }
            Op::Norm | Op::SquaredNorm => {
                let a = ch[0];
                o.h = one(a.all());
                Some(Ins::Norm {
                    a,
                    o,
                    n: g.nodes[n.children[0].0].vlen,
                    squared: matches!(n.op, Op::SquaredNorm),
                })
            }
            Op::Cross => {
                let (a, b) = (ch[0], ch[1]);
                o.h = one(a.all().union(b.all()));
                Some(Ins::Cross { a, b, o })
            }
            Op::RotCompose => {
                let (a, b) = (ch[0], ch[1]);
                o.h = one(a.all().union(b.all()));
                Some(Ins::RotCompose { a, b, o })
            }
            Op::RotInverse => {
                let a = ch[0];
                o.h = one(a.all());
                Some(Ins::RotInverse { a, o })
            }
            Op::RotApply | Op::RotInvApply | Op::TfRotate | Op::TfInvRotate => {
                let (a, v) = (ch[0], ch[1]);
                let tf = matches!(n.op, Op::TfRotate | Op::TfInvRotate);
                let r0 = if tf { 3 } else { 0 };
                let ga = usize::from(tf);
                o.h = one(a.h[ga].union(v.all()));
                if matches!(n.op, Op::RotApply | Op::TfRotate) {
                    Some(Ins::Rotate { a, r0, v, o })
                } else {
                    Some(Ins::InvRotate { a, r0, v, o })
                }
            }
            Op::TfCompose => {
                let (a, b) = (ch[0], ch[1]);
                o.h = [a.all().union(b.h[0]), a.h[1].union(b.h[1])];
                Some(Ins::TfCompose { a, b, o })
            }
            Op::TfInverse => {
                let a = ch[0];
                o.h = [a.all(), a.h[1]];
                Some(Ins::TfInverse { a, o })
            }
            Op::TfApply | Op::TfInvApply => {
                let (a, p) = (ch[0], ch[1]);
                o.h = one(a.all().union(p.all()));
                if matches!(n.op, Op::TfApply) {
                    Some(Ins::TfApply { a, p, o })
                } else {
                    Some(Ins::TfInvApply { a, p, o })
                }
            }
            Op::TfFromParts => {
                self.emit_tf_from_parts(i, &ch, info, o);
                return;
            }
            Op::User(u) => Some(self.emit_user(g, i, u, &ch, &mut o, col_of)),
        };
        info[i].opd = o;
        info[i].done = true;
        info[i].form = form;
        info[i].pending = pending;
        if let Some(ins) = ins {
            self.ins.push(ins);
        }
    }

    /// A part of its operand (translation, rotation, slice): a view of the operand's
    /// value and Jacobian block, or a copy when the node has a place of its own.
    fn emit_part(
        &self,
        op: &Op,
        a: Opd,
        placed: bool,
        o: &mut Opd,
        nv: usize,
        nj: usize,
    ) -> Option<Ins> {
        let one = |h: Hull| [h, h];
        let (dv, dj, h) = match op {
            Op::TfTranslation => (0, 0, a.h[0]),
            Op::TfRotation => (3, 3, a.h[1]),
            Op::Slice(s) => (*s, *s, a.h[0]),
            _ => unreachable!(),
        };
        let src = Opd {
            v: a.v + dv,
            j: a.j + dj,
            ld: a.ld,
            h: one(h),
        };
        if placed {
            o.h = one(h);
            Some(copy_ins(src, *o, nv, nj))
        } else {
            *o = src;
            None
        }
    }

    /// A dot product of two 3-vectors with closed forms on one base: a [`DotItem`],
    /// joined to the dot group just before it when on the same base. Returns false (no
    /// closed form) when an operand has no form or the bases differ.
    fn emit_dot(&mut self, g: &Graph, i: usize, info: &mut [Info], ch: &[Opd]) -> bool {
        let n = &g.nodes[i];
        let mut o = info[i].opd;
        let one = |h: Hull| [h, h];
        let konst = |a: &Opd| a.all().is_empty();
        let cf = |k: usize| info[n.children[k].0].form;
        let mut base: Option<Base> = None;
        let mut coef = [Coef {
            alpha: 0.0,
            beta: 0.0,
            arm: 0,
        }; 2];
        for k in 0..2 {
            if konst(&ch[k]) {
                continue;
            }
            let Some(f) = cf(k) else { return false };
            if base.is_some_and(|b| !b.same(&f.base)) {
                return false;
            }
            base = Some(f.base);
            coef[k] = Coef {
                alpha: f.alpha,
                beta: f.beta,
                arm: f.arm,
            };
        }
        let Some(base) = base else { return false };
        let [ht, hw] = base.hulls();
        let has_t = coef.iter().any(|c| c.alpha != 0.0) && !ht.is_empty();
        let has_w = coef.iter().any(|c| c.beta != 0.0) && !hw.is_empty();
        let h = (if has_t { ht } else { Hull::EMPTY }).union(if has_w { hw } else { Hull::EMPTY });
        o.h = one(h);
        let is_axis = |k: usize| {
            let c = coef[k];
            c.alpha == 0.0 && c.beta == 1.0 && c.arm == ch[k].v
        };
        let is_const = |k: usize| coef[k].alpha == 0.0 && coef[k].beta == 0.0;
        // Dot products are symmetric: the constant first.
        let (ka, kb) = if is_const(1) && is_axis(0) {
            (1, 0)
        } else {
            (0, 1)
        };
        let item = DotItem {
            axis: is_const(ka) && is_axis(kb),
            a: ch[ka].v,
            fa: coef[ka],
            b: ch[kb].v,
            fb: coef[kb],
            v: o.v,
            j: o.j,
            ld: o.ld,
            hull: h,
            has_t,
            has_w,
            row: NO_ROW,
        };
        // Joins the group just before it when on the same base.
        if let Some(Ins::DotGroup { base: b0, items }) = self.ins.last_mut() {
            if b0.same(&base) {
                let mut v = std::mem::take(items).into_vec();
                v.push(item);
                *items = v.into_boxed_slice();
                info[i].opd = o;
                info[i].done = true;
                return true;
            }
        }
        info[i].opd = o;
        info[i].done = true;
        info[i].form = None;
        info[i].pending = Pending::No;
        self.ins.push(Ins::DotGroup {
            base,
            items: Box::new([item]),
        });
        true
    }

    /// A stack: each part copied into its slot, unless it was placed there already.
    fn emit_stack(
        &mut self,
        g: &Graph,
        i: usize,
        offsets: &[usize],
        ch: &[Opd],
        info: &mut [Info],
        mut o: Opd,
    ) {
        let n = &g.nodes[i];
        let one = |h: Hull| [h, h];
        let mut h = Hull::EMPTY;
        let mut ins = Vec::new();
        for (k, c) in n.children.iter().enumerate() {
            let a = ch[k];
            h = h.union(a.all());
            let cn = &g.nodes[c.0];
            let inplace = info[c.0].placed && a.v == o.v + offsets[k];
            if !inplace {
                let dst = Opd {
                    v: o.v + offsets[k],
                    j: o.j + offsets[k],
                    ld: o.ld,
                    h: one(a.all()),
                };
                ins.push(copy_ins(a, dst, cn.vlen, cn.drows));
            }
        }
        o.h = one(h);
        info[i].opd = o;
        self.ins.extend(ins);
    }

    /// A transformation from a rotation and a translation: both copied into place.
    fn emit_tf_from_parts(&mut self, i: usize, ch: &[Opd], info: &mut [Info], mut o: Opd) {
        let one = |h: Hull| [h, h];
        let (r, tr) = (ch[0], ch[1]);
        o.h = [tr.all(), r.all()];
        let ot = Opd {
            h: one(o.h[0]),
            ..o
        };
        let or = Opd {
            v: o.v + 3,
            j: o.j + 3,
            h: one(o.h[1]),
            ..o
        };
        self.ins.push(copy_ins(tr, ot, 3, 3));
        self.ins.push(copy_ins(r, or, 9, 3));
        info[i].opd = o;
    }

    /// A variable leaf: its value is loaded from the arguments; its Jacobian is the
    /// identity on its tangent columns (R^n), a [`Form`] written on demand (rotations and
    /// poses: [I 0; 0 R]) or a sphere leaf kernel (S²).
    fn emit_variable(
        &mut self,
        g: &Graph,
        i: usize,
        v: usize,
        o: &mut Opd,
        col_of: &dyn Fn(usize) -> usize,
    ) -> (Option<Ins>, Option<Form>, Pending) {
        let n = &g.nodes[i];
        let nv = n.vlen;
        let one = |h: Hull| [h, h];
        let mut form = None;
        let mut pending = Pending::No;
        let vd = &g.vars[v];
        let c = col_of(v);
        let w = vd.tangent;
        let mut sphere = None;
        if n.drows > 0 {
            o.h = if vd.kind == VarKind::Pose {
                [
                    Hull { lo: c, hi: c + 3 },
                    Hull {
                        lo: c + 3,
                        hi: c + 6,
                    },
                ]
            } else {
                one(Hull { lo: c, hi: c + w })
            };
            let (ht, hw, r) = match vd.kind {
                VarKind::Pose if w == 6 => (o.h[0], o.h[1], o.v + 3),
                VarKind::Rotation if w == 3 => (Hull::EMPTY, o.h[1], o.v),
                _ => (Hull::EMPTY, Hull::EMPTY, 0),
            };
            if vd.kind == VarKind::Sphere {
                sphere = Some(Ins::SphereLeaf { o: *o, c });
            } else if hw.is_empty() {
                // Delta = tangent (R^n).
                for r in 0..n.drows {
                    self.jac[o.j + (c + r) * o.ld + r] = 1.0;
                }
            } else {
                // [I 0; 0 R], the R block written on demand.
                form = Some(Form {
                    base: Base::Var { t: ht, w: hw, r },
                    alpha: 1.0,
                    beta: 0.0,
                    arm: 0,
                });
                pending = Pending::Own;
            }
        }
        self.loads.push(Load {
            arg: self.vars.binary_search(&v).unwrap_or(0),
            src: n.val_off,
            dst: o.v,
            n: nv,
        });
        (sphere, form, pending)
    }

    /// A user function node: its kernel calls the function and chains its local Jacobian
    /// with the inputs' blocks (expression inputs) or writes it into the variables'
    /// tangent columns (variable inputs).
    fn emit_user(
        &self,
        g: &Graph,
        i: usize,
        u: &UserNode,
        ch: &[Opd],
        o: &mut Opd,
        col_of: &dyn Fn(usize) -> usize,
    ) -> Ins {
        let n = &g.nodes[i];
        let one = |h: Hull| [h, h];
        let mut h = Hull::EMPTY;
        let mut inputs = Vec::new();
        let mut ranges = Vec::new();
        let mut blocks = Vec::new();
        for (k, c) in n.children.iter().enumerate() {
            let a = ch[k];
            let cn = &g.nodes[c.0];
            ranges.push(a.v..a.v + cn.vlen);
            match u.mode {
                InputMode::Delta => {
                    h = h.union(a.all());
                    inputs.push((a, cn.drows, u.cols[k].start));
                }
                InputMode::VariableTangent => {
                    if let Op::Variable(v) = cn.op {
                        let vd = &g.vars[v];
                        let c0 = col_of(v);
                        h = h.union(Hull {
                            lo: c0,
                            hi: c0 + vd.tangent,
                        });
                        blocks.push((u.cols[k].start, c0, vd.tangent));
                    }
                }
            }
        }
        o.h = one(h);
        let covered: usize = blocks.iter().map(|b| b.2).sum();
        Ins::User(Box::new(UserIns {
            gaps: u.mode == InputMode::Delta || covered != h.hi - h.lo,
            node: i,
            mode: u.mode,
            o: *o,
            rows: n.drows,
            inputs,
            ranges,
            blocks,
            scratch: vec![0.0; n.vlen],
        }))
    }

    /// Writes a node's Jacobian block from its form if it is still pending (before a
    /// generic kernel reads it).
    fn need(&mut self, g: &Graph, i: usize, info: &mut [Info]) {
        match info[i].pending {
            Pending::No => {}
            Pending::Parent(p) => {
                info[i].pending = Pending::No;
                self.need(g, p, info);
            }
            Pending::Own => {
                info[i].pending = Pending::No;
                self.materialise(&info[i], g.nodes[i].kind);
            }
        }
    }

    /// Writes the Jacobian block of a node in closed form: what is constant (identity
    /// blocks of a variable base) at compile time, the rest by a `Materialise` instruction.
    fn materialise(&mut self, ni: &Info, kind: Kind) {
        let (f, o) = (ni.form.expect("a pending Jacobian has a form"), ni.opd);
        // Row of the Coordinate part (t rows) and of the J_w part.
        let (coord, wrows) = match kind {
            Kind::Transformation => (Some(0), Some(3)),
            Kind::Rotation => (None, Some(0)),
            _ => (Some(0), None),
        };
        if let Some(r0) = coord {
            match f.base {
                Base::Var { t, .. } => {
                    if f.alpha != 0.0 {
                        for k in 0..t.hi - t.lo {
                            self.jac[o.j + (t.lo + k) * o.ld + r0 + k] = f.alpha;
                        }
                    }
                    if f.beta != 0.0 {
                        self.ins.push(Ins::Materialise { f, o, r0 });
                    }
                }
                Base::Dense(_) => self.ins.push(Ins::Materialise { f, o, r0 }),
            }
        }
        if let Some(r0) = wrows {
            match f.base {
                Base::Var { w, r, .. } => self.ins.push(Ins::CopyRot { r, o, r0, lo: w.lo }),
                Base::Dense(b) => {
                    let src = Opd {
                        v: b.v,
                        j: b.j + 3,
                        ld: b.ld,
                        h: [b.h[1]; 2],
                    };
                    let dst = Opd {
                        j: o.j + r0,
                        h: [b.h[1]; 2],
                        ..o
                    };
                    self.ins.push(Ins::Lin {
                        a: src,
                        sa: 1.0,
                        b: Opd {
                            h: [Hull::EMPTY; 2],
                            ..src
                        },
                        sb: 0.0,
                        o: dst,
                        nv: 0,
                        nj: 3,
                    });
                }
            }
        }
    }

    /// A 3-value workspace slot (lever arms).
    fn slot3(&mut self) -> usize {
        let k = self.vals.len();
        self.vals.resize(k + 3, 0.0);
        k
    }

    /// Form-aware emission of the rigid attachments to a pose (frames fixed on a body,
    /// their origins and axes, constant offsets) and of dot products of those: values
    /// only, with the Jacobian kept in closed form ([`Form`]) and fused into the dot
    /// products that consume it. Returns false to fall back to the generic kernels.
    fn emit_form(&mut self, g: &Graph, i: usize, info: &mut [Info], ch: &[Opd]) -> bool {
        let n = &g.nodes[i];
        let placed = info[i].placed;
        let mut o = info[i].opd;
        let one = |h: Hull| [h, h];
        let konst = |a: &Opd| a.all().is_empty();
        let cf = |k: usize| info[n.children[k].0].form;
        let kind_of = |k: usize| g.nodes[n.children[k].0].kind;
        // The closed form of operand k, as a pose base (a Transformation without a form
        // becomes a dense base).
        let base_of = |k: usize| -> Option<(Base, usize, bool)> {
            match cf(k) {
                Some(f) => Some((f.base, f.arm, f.beta != 0.0)),
                None if kind_of(k) == Kind::Transformation && !konst(&ch[k]) => {
                    Some((Base::Dense(ch[k]), 0, false))
                }
                None => None,
            }
        };
        let (form, pending, ins) = match &n.op {
            Op::TfTranslation | Op::TfRotation if !placed => {
                let Some(f) = cf(0) else { return false };
                let a = ch[0];
                let (d, h) = if matches!(n.op, Op::TfTranslation) {
                    (0, a.h[0])
                } else {
                    (3, a.h[1])
                };
                o = Opd {
                    v: a.v + d,
                    j: a.j + d,
                    ld: a.ld,
                    h: one(h),
                };
                let c = n.children[0].0;
                let p = if info[c].pending == Pending::No {
                    Pending::No
                } else {
                    Pending::Parent(c)
                };
                (Some(f), p, None)
            }
            Op::TfCompose | Op::TfApply if konst(&ch[1]) => {
                let Some((base, arm_a, has_arm)) = base_of(0) else {
                    return false;
                };
                let (a, b, arm) = (ch[0], ch[1], self.slot3());
                let f = Form {
                    base,
                    alpha: 1.0,
                    beta: 1.0,
                    arm,
                };
                let ins = if matches!(n.op, Op::TfCompose) {
                    o.h = [f.hull(), base.hulls()[1]];
                    Ins::ComposeArm {
                        a,
                        b,
                        o,
                        arm_a,
                        has_arm,
                        arm,
                    }
                } else {
                    o.h = one(f.hull());
                    Ins::ApplyArm {
                        a,
                        p: b,
                        o,
                        arm_a,
                        has_arm,
                        arm,
                    }
                };
                (Some(f), Pending::Own, Some(ins))
            }
            Op::TfRotate | Op::RotApply if konst(&ch[1]) => {
                let tf = matches!(n.op, Op::TfRotate);
                let base = if tf {
                    base_of(0).map(|b| b.0)
                } else {
                    cf(0).map(|f| f.base)
                };
                let Some(base) = base else { return false };
                let (a, v) = (ch[0], ch[1]);
                let r0 = if tf { 3 } else { 0 };
                let cv = g.value(n.children[1]);
                let axis = (0..3)
                    .find(|&k| (0..3).all(|r| cv[r] == f64::from(u8::from(r == k))))
                    .unwrap_or(3);
                let ins = if axis < 3 && !placed {
                    // A column of R: a view of the value.
                    o.v = a.v + r0 + 3 * axis;
                    None
                } else {
                    Some(Ins::RotVal { a, r0, v, o, axis })
                };
                let f = Form {
                    base,
                    alpha: 0.0,
                    beta: 1.0,
                    arm: o.v,
                };
                o.h = one(f.hull());
                (Some(f), Pending::Own, ins)
            }
            Op::Add | Op::Sub | Op::Neg | Op::ScaleConst(_) if n.kind == Kind::Coordinate => {
                let (a, b, sa, sb) = match n.op {
                    Op::Add => (ch[0], ch[1], 1.0, 1.0),
                    Op::Sub => (ch[0], ch[1], 1.0, -1.0),
                    Op::Neg => (ch[0], ch[0], -1.0, 0.0),
                    Op::ScaleConst(s) => (ch[0], ch[0], s, 0.0),
                    _ => unreachable!(),
                };
                let f = if sb == 0.0 {
                    cf(0).map(|f| f.scaled(sa))
                } else if konst(&a) {
                    cf(1).map(|f| f.scaled(sb))
                } else if konst(&b) {
                    cf(0).map(|f| f.scaled(sa))
                } else {
                    None
                };
                let Some(f) = f else { return false };
                o.h = one(f.hull());
                let ins = Ins::Lin {
                    a,
                    sa,
                    b,
                    sb,
                    o,
                    nv: 3,
                    nj: 0,
                };
                (Some(f), Pending::Own, Some(ins))
            }
            Op::Dot if g.nodes[n.children[0].0].vlen == 3 => return self.emit_dot(g, i, info, ch),
            _ => return false,
        };
        info[i].opd = o;
        info[i].done = true;
        info[i].form = form;
        info[i].pending = pending;
        if let Some(ins) = ins {
            self.ins.push(ins);
        }
        true
    }

    /// Number of instructions executed per iterate.
    pub(crate) fn len(&self) -> usize {
        self.ins.len()
    }

    /// Number of output rows and Jacobian (tangent) columns.
    pub(crate) fn shape(&self) -> (usize, usize) {
        (self.rows, self.ncols)
    }

    /// Evaluates the tape at the graph's current variable values. Allocates nothing.
    pub(crate) fn run(&mut self, g: &mut Graph, jac: bool) {
        for l in &self.loads {
            self.vals[l.dst..l.dst + l.n].copy_from_slice(&g.values[l.src..l.src + l.n]);
        }
        self.exec_all(Some(g), jac, None);
    }

    /// As [`Tape::run`], with the variable values read from the function's arguments
    /// (already set in the graph, for the user function nodes and their cache); `g` may
    /// be omitted when the tape has no user function node (see [`Tape::has_user`]).
    /// The Jacobian, if asked, is written to `jacobian` (tangent coordinates; rows ×
    /// all columns), its direct rows by the kernels themselves.
    ///
    /// # Panics
    /// If `jacobian` is not rows × columns.
    pub(crate) fn run_args(
        &mut self,
        g: Option<&mut Graph>,
        args: &Args<'_>,
        mut jacobian: Option<DMatrixViewMut<'_, f64>>,
    ) {
        for l in &self.loads {
            // Element by element (small: a call to memcpy costs more).
            let d = &mut self.vals[l.dst..l.dst + l.n];
            for (d, v) in d.iter_mut().zip(args.get(l.arg)) {
                *d = *v;
            }
        }
        let dst = jacobian.as_mut().map(|m| {
            assert_eq!(
                m.shape(),
                (self.rows, self.ncols),
                "postura-expr: Jacobian of the wrong shape"
            );
            let (rs, cs) = m.strides();
            Dst {
                p: m.as_mut_ptr(),
                rs,
                cs,
            }
        });
        self.exec_all(g, jacobian.is_some(), dst);
        if let Some(m) = jacobian {
            self.copy_jacobian(m, true);
        }
    }

    fn exec_all(&mut self, mut g: Option<&mut Graph>, jac: bool, dst: Option<Dst>) {
        let (vals, jb) = (&mut self.vals[..], &mut self.jac[..]);
        for ins in &mut self.ins {
            exec(ins, &mut g, vals, jb, jac, dst);
        }
    }

    /// Marks the fused dot products that are rows of the output (and of nothing else: the
    /// parts of the output stack) to be written straight into the function's Jacobian.
    fn mark_direct(&mut self) {
        let (o, rows) = (self.out, self.rows);
        for ins in self.ins.iter_mut() {
            if let Ins::DotGroup { items, .. } = ins {
                for it in items.iter_mut() {
                    if it.ld == o.ld && it.j >= o.j && it.j < o.j + rows {
                        it.row = it.j - o.j;
                        self.direct[it.row] = Some(it.hull);
                    }
                }
            }
        }
        for (r, d) in self.direct.iter().enumerate() {
            match d {
                Some(h) => self
                    .zeros
                    .extend((0..self.ncols).filter(|&c| !h.has(c)).map(|c| (r, c))),
                None => self.copied.push(r),
            }
        }
    }

    /// Whether the tape evaluates user function nodes (which need the graph).
    pub(crate) fn has_user(&self) -> bool {
        self.ins.iter().any(|i| matches!(i, Ins::User(_)))
    }

    /// The output value.
    pub(crate) fn value(&self) -> &[f64] {
        &self.vals[self.out.v..self.out.v + self.out_len()]
    }

    fn out_len(&self) -> usize {
        // Vector-like outputs only have as many values as delta rows; other kinds (used
        // by `value_and_diff`) are read through `value_of`.
        self.rows
    }

    /// The output value of a node of `kind` (for non-vector outputs).
    pub(crate) fn value_of(&self, kind: Kind) -> &[f64] {
        &self.vals[self.out.v..self.out.v + kind.value_len()]
    }

    /// Writes the output Jacobian in tangent coordinates (rows × all columns).
    ///
    /// # Panics
    /// If `dst` is not rows × columns.
    pub(crate) fn write_jacobian(&self, dst: DMatrixViewMut<'_, f64>) {
        assert_eq!(
            dst.shape(),
            (self.rows, self.ncols),
            "postura-expr: Jacobian of the wrong shape"
        );
        self.copy_jacobian(dst, false);
    }

    /// Copies the output block to `dst` (of the right shape): all rows, or only those not
    /// written directly (zeroing the direct rows outside their hull) when `direct`.
    fn copy_jacobian(&self, mut dst: DMatrixViewMut<'_, f64>, direct: bool) {
        let rows = self.rows;
        let o = &self.out;
        // Column c of the output block (rows are contiguous in the workspace).
        let src = |c: usize| &self.jac[o.j + c * o.ld..o.j + c * o.ld + rows];
        let (rs, cs) = dst.strides();
        let base = dst.as_mut_ptr();
        // SAFETY: r < rows and c < ncols, the view's shape (checked by the callers);
        // element (r, c) of a view is at offset r rs + c cs of its data pointer.
        let put = |r: usize, c: usize, v: f64| unsafe { *base.add(r * rs + c * cs) = v };
        // Scalar loads: the entries were just written one by one (no store-forwarding
        // stalls on wide loads).
        if direct && self.copied.len() < rows {
            for &(r, c) in &self.zeros {
                put(r, c, 0.0);
            }
            for c in (0..self.ncols).filter(|_| !self.copied.is_empty()) {
                let s = src(c);
                for &r in &self.copied {
                    put(r, c, ld(s, r));
                }
            }
        } else {
            for c in 0..self.ncols {
                let s = src(c);
                for r in 0..rows {
                    put(r, c, ld(s, r));
                }
            }
        }
    }

    /// Checks that every workspace access of the tape is in bounds (the kernels use
    /// unchecked accesses).
    fn validate(&self) {
        let nc = self.ncols;
        let (nx, nj) = (self.vals.len(), self.jac.len());
        let ok = |o: &Opd, vl: usize, rows: usize| {
            assert!(
                o.v + vl <= nx,
                "postura-expr: tape value access out of bounds"
            );
            assert!(
                nc == 0 || rows == 0 || o.j + (nc - 1) * o.ld + rows <= nj,
                "postura-expr: tape Jacobian access out of bounds"
            );
        };
        for ins in &self.ins {
            match ins {
                Ins::Lin {
                    a, b, o, nv, nj, ..
                } => {
                    ok(a, *nv, *nj);
                    ok(b, *nv, *nj);
                    ok(o, *nv, *nj);
                }
                Ins::ScalarMul { s, a, o, n } => {
                    ok(s, 1, 1);
                    ok(a, *n, *n);
                    ok(o, *n, *n);
                }
                Ins::Dot { a, b, o, n } => {
                    ok(a, *n, *n);
                    ok(b, *n, *n);
                    ok(o, 1, 1);
                }
                Ins::Norm { a, o, n, .. } => {
                    ok(a, *n, *n);
                    ok(o, 1, 1);
                }
                Ins::SphereLeaf { o, c } => {
                    ok(o, 3, 3);
                    assert!(*c + 2 <= nc, "postura-expr: tape column out of bounds");
                }
                Ins::Cross { a, b, o } => {
                    ok(a, 3, 3);
                    ok(b, 3, 3);
                    ok(o, 3, 3);
                }
                Ins::RotCompose { a, b, o } => {
                    ok(a, 9, 3);
                    ok(b, 9, 3);
                    ok(o, 9, 3);
                }
                Ins::RotInverse { a, o } => {
                    ok(a, 9, 3);
                    ok(o, 9, 3);
                }
                Ins::Rotate { a, r0, v, o } | Ins::InvRotate { a, r0, v, o } => {
                    ok(a, 9 + r0, 3 + r0);
                    ok(v, 3, 3);
                    ok(o, 3, 3);
                }
                Ins::TfCompose { a, b, o } => {
                    ok(a, 12, 6);
                    ok(b, 12, 6);
                    ok(o, 12, 6);
                }
                Ins::TfInverse { a, o } => {
                    ok(a, 12, 6);
                    ok(o, 12, 6);
                }
                Ins::ComposeArm {
                    a,
                    b,
                    o,
                    arm_a,
                    arm,
                    ..
                } => {
                    ok(a, 12, 6);
                    ok(b, 12, 6);
                    ok(o, 12, 6);
                    assert!(arm_a + 3 <= nx && arm + 3 <= nx);
                }
                Ins::ApplyArm {
                    a,
                    p,
                    o,
                    arm_a,
                    arm,
                    ..
                } => {
                    ok(a, 12, 6);
                    ok(p, 3, 3);
                    ok(o, 3, 3);
                    assert!(arm_a + 3 <= nx && arm + 3 <= nx);
                }
                Ins::RotVal { a, r0, v, o, .. } => {
                    ok(a, 9 + r0, 3 + r0);
                    ok(v, 3, 3);
                    ok(o, 3, 3);
                }
                Ins::DotGroup { base, items } => {
                    let [ht, hw] = base.hulls();
                    match base {
                        Base::Dense(bj) => ok(bj, 12, 6),
                        Base::Var { r, .. } => assert!(r + 9 <= nx),
                    }
                    for it in items.iter() {
                        assert!(it.a + 3 <= nx && it.b + 3 <= nx && it.v < nx);
                        assert!(it.fa.arm + 3 <= nx && it.fb.arm + 3 <= nx);
                        let hull = it.hull.union(ht).union(hw);
                        assert!(hull.is_empty() || it.j + (hull.hi - 1) * it.ld < nj);
                        assert!(it.row == NO_ROW || (it.row < self.rows && hull.hi <= nc));
                    }
                }
                Ins::CopyRot { r, o, r0, .. } => {
                    ok(o, 3, 3 + r0);
                    assert!(r + 9 <= nx);
                }
                Ins::Materialise { f, o, r0 } => {
                    ok(o, 3, 3 + r0);
                    if let Base::Var { r, .. } = f.base {
                        assert!(r + 9 <= nx);
                    }
                    assert!(f.arm + 3 <= nx);
                    if let Base::Dense(bj) = &f.base {
                        ok(bj, 12, 6);
                    }
                }
                Ins::TfApply { a, p, o } | Ins::TfInvApply { a, p, o } => {
                    ok(a, 12, 6);
                    ok(p, 3, 3);
                    ok(o, 3, 3);
                }
                // Checked accesses.
                Ins::User(_) => {}
            }
        }
        ok(&self.out, self.out_len(), self.rows);
    }
}

/// Unchecked load: every offset a tape uses is validated by `Tape::validate` when it is
/// compiled (workspaces never shrink). Volatile, so that it stays one scalar load: the
/// kernels store their results element by element and the next ones read them right
/// away, and a wide (merged) load spanning several recent narrow stores stalls on store
/// forwarding (measured on the planar contact benchmark: the output copy with merged
/// loads took ~10 ns more per evaluation).
#[inline(always)]
fn ld(s: &[f64], k: usize) -> f64 {
    debug_assert!(k < s.len());
    // SAFETY: k < s.len(), checked for every instruction operand by `Tape::validate`.
    unsafe { std::ptr::read_volatile(s.as_ptr().add(k)) }
}
#[inline(always)]
fn st(s: &mut [f64], k: usize, v: f64) {
    debug_assert!(k < s.len());
    // SAFETY: as in `ld`.
    unsafe { *s.get_unchecked_mut(k) = v }
}
#[inline(always)]
fn l3(s: &[f64], k: usize) -> Vector3<f64> {
    Vector3::new(ld(s, k), ld(s, k + 1), ld(s, k + 2))
}
#[inline(always)]
fn s3(s: &mut [f64], k: usize, v: &Vector3<f64>) {
    st(s, k, v[0]);
    st(s, k + 1, v[1]);
    st(s, k + 2, v[2]);
}
#[inline(always)]
fn a3(s: &mut [f64], k: usize, v: &Vector3<f64>) {
    st(s, k, ld(s, k) + v[0]);
    st(s, k + 1, ld(s, k + 1) + v[1]);
    st(s, k + 2, ld(s, k + 2) + v[2]);
}
#[inline(always)]
fn lm3(s: &[f64], k: usize) -> Matrix3<f64> {
    Matrix3::from_fn(|r, c| ld(s, k + 3 * c + r))
}
#[inline(always)]
fn sm3(s: &mut [f64], k: usize, m: &Matrix3<f64>) {
    for (i, v) in m.iter().enumerate() {
        st(s, k + i, *v);
    }
}
/// Column `c`, rows [r0, r0 + 3) of operand `o`'s Jacobian.
#[inline(always)]
fn jc(j: &[f64], o: &Opd, r0: usize, c: usize) -> Vector3<f64> {
    l3(j, o.j + c * o.ld + r0)
}

/// Calls `f` on each column of `h`, unrolled for the usual widths (3 and 6: one rotation
/// or one pose variable).
#[inline(always)]
fn each(h: Hull, mut f: impl FnMut(usize)) {
    let lo = h.lo;
    match h.hi - lo {
        3 => {
            f(lo);
            f(lo + 1);
            f(lo + 2);
        }
        6 => {
            for k in 0..6 {
                f(lo + k);
            }
        }
        _ => {
            for c in h.cols() {
                f(c);
            }
        }
    }
}

/// out(rows r0..r0+3, c) = Σ terms over the hull: the first non-empty term is assigned
/// over the whole hull (its operand is zero outside its own hull), the others are added
/// over their own hulls. Nothing is re-zeroed.
macro_rules! terms3 {
    ($j:ident, $o:expr, $r0:expr, $hull:expr, $( ($h:expr, |$c:ident| $f:expr) ),+ $(,)?) => {{
        let mut first = true;
        $(
            let h: Hull = $h;
            if !h.is_empty() {
                if first {
                    each($hull, |$c| {
                        let v = $f;
                        s3($j, put(&$o, $r0, $c), &v);
                    });
                    first = false;
                } else {
                    each(h, |$c| {
                        let v = $f;
                        a3($j, put(&$o, $r0, $c), &v);
                    });
                }
            }
        )+
        let _ = first;
    }};
}

/// As `terms3` for one row (scalar outputs).
macro_rules! terms1 {
    ($j:ident, $o:expr, $hull:expr, $( ($h:expr, |$c:ident| $f:expr) ),+ $(,)?) => {{
        let mut first = true;
        $(
            let h: Hull = $h;
            if !h.is_empty() {
                if first {
                    each($hull, |$c| {
                        let v = $f;
                        st($j, put(&$o, 0, $c), v);
                    });
                    first = false;
                } else {
                    each(h, |$c| {
                        let v = $f;
                        let k = put(&$o, 0, $c);
                        st($j, k, ld($j, k) + v);
                    });
                }
            }
        )+
        let _ = first;
    }};
}

/// As `terms3` for `n` rows.
macro_rules! termsn {
    ($j:ident, $o:expr, $n:expr, $hull:expr, $( ($h:expr, |$c:ident, $r:ident| $f:expr) ),+ $(,)?) => {{
        let mut first = true;
        $(
            let h: Hull = $h;
            if !h.is_empty() {
                if first {
                    for $c in $hull.cols() {
                        for $r in 0..$n {
                            let v = $f;
                            st($j, put(&$o, $r, $c), v);
                        }
                    }
                    first = false;
                } else {
                    for $c in h.cols() {
                        for $r in 0..$n {
                            let v = $f;
                            let k = put(&$o, $r, $c);
                            st($j, k, ld($j, k) + v);
                        }
                    }
                }
            }
        )+
        let _ = first;
    }};
}

/// Value and partial derivatives (t part, w part) of one fused dot product:
/// d(a·b) = bᵀ J_a + aᵀ J_b with J = α J_t + β J_w × arm, so
/// ∂/∂t = α_a b + α_b a and ∂/∂w = β_a arm_a × b + β_b arm_b × a.
#[inline(always)]
fn dot_parts(x: &[f64], it: &DotItem) -> (f64, Vector3<f64>, Vector3<f64>) {
    let (va, vb) = (l3(x, it.a), l3(x, it.b));
    if it.axis {
        return (va.dot(&vb), Vector3::zeros(), vb.cross(&va));
    }
    let lt = it.fa.alpha * vb + it.fb.alpha * va;
    let mut lw = Vector3::zeros();
    if it.fa.beta != 0.0 {
        lw += it.fa.beta * l3(x, it.fa.arm).cross(&vb);
    }
    if it.fb.beta != 0.0 {
        lw += it.fb.beta * l3(x, it.fb.arm).cross(&va);
    }
    (va.dot(&vb), lt, lw)
}

#[inline(always)]
fn exec(
    ins: &mut Ins,
    g: &mut Option<&mut Graph>,
    x: &mut [f64],
    j: &mut [f64],
    jac: bool,
    dst: Option<Dst>,
) {
    if let Ins::User(u) = ins {
        if let Some(g) = g {
            exec_user(u, g, x, j, jac);
        }
        return;
    }
    match &*ins {
        Ins::Lin { .. }
        | Ins::ScalarMul { .. }
        | Ins::Dot { .. }
        | Ins::Norm { .. }
        | Ins::SphereLeaf { .. }
        | Ins::Cross { .. } => exec_vector(ins, x, j, jac),
        Ins::RotCompose { .. }
        | Ins::RotInverse { .. }
        | Ins::Rotate { .. }
        | Ins::InvRotate { .. }
        | Ins::RotVal { .. }
        | Ins::CopyRot { .. } => exec_rotation(ins, x, j, jac),
        Ins::TfCompose { .. }
        | Ins::ComposeArm { .. }
        | Ins::ApplyArm { .. }
        | Ins::TfInverse { .. }
        | Ins::TfApply { .. }
        | Ins::TfInvApply { .. } => exec_transformation(ins, x, j, jac),
        Ins::DotGroup { .. } | Ins::Materialise { .. } => exec_fused(ins, x, j, jac, dst),
        Ins::User(_) => {}
    }
}

/// Vector instructions: linear combinations, scaling, dot and cross products, norms, and
/// the tangent basis of a unit-vector leaf.
#[inline(always)]
fn exec_vector(ins: &Ins, x: &mut [f64], j: &mut [f64], jac: bool) {
    match ins {
        Ins::Lin {
            a,
            sa,
            b,
            sb,
            o,
            nv,
            nj,
        } => {
            let (sa, sb, nv, nj) = (*sa, *sb, *nv, *nj);
            if nv == 3 {
                let v = sa * l3(x, a.v) + sb * l3(x, b.v);
                s3(x, o.v, &v);
            } else if sb != 0.0 {
                for r in 0..nv {
                    st(x, o.v + r, sa * ld(x, a.v + r) + sb * ld(x, b.v + r));
                }
            } else {
                for r in 0..nv {
                    st(x, o.v + r, sa * ld(x, a.v + r));
                }
            }
            if jac && nj == 3 {
                terms3!(
                    j,
                    o,
                    0,
                    o.all(),
                    (a.all(), |c| sa * jc(j, a, 0, c)),
                    (b.all(), |c| sb * jc(j, b, 0, c)),
                );
            } else if jac && nj > 0 {
                let hull = o.all();
                termsn!(
                    j,
                    o,
                    nj,
                    hull,
                    (a.all(), |c, r| sa * ld(j, a.j + c * a.ld + r)),
                    (b.all(), |c, r| sb * ld(j, b.j + c * b.ld + r)),
                );
            }
        }
        Ins::ScalarMul { s, a, o, n } => {
            let n = *n;
            let sv = ld(x, s.v);
            for r in 0..n {
                st(x, o.v + r, sv * ld(x, a.v + r));
            }
            if jac {
                termsn!(
                    j,
                    o,
                    n,
                    o.h[0],
                    (s.all(), |c, r| ld(j, s.j + c * s.ld) * ld(x, a.v + r)),
                    (a.all(), |c, r| sv * ld(j, a.j + c * a.ld + r)),
                );
            }
        }
        Ins::Dot { a, b, o, n } => {
            let n = *n;
            if n == 3 {
                let (va, vb) = (l3(x, a.v), l3(x, b.v));
                st(x, o.v, va.dot(&vb));
                if jac {
                    terms1!(
                        j,
                        o,
                        o.h[0],
                        (a.all(), |c| vb.dot(&jc(j, a, 0, c))),
                        (b.all(), |c| va.dot(&jc(j, b, 0, c))),
                    );
                }
            } else {
                let mut s = 0.0;
                for r in 0..n {
                    s += ld(x, a.v + r) * ld(x, b.v + r);
                }
                st(x, o.v, s);
                if jac {
                    let da = |j: &[f64], c: usize| {
                        (0..n)
                            .map(|r| ld(x, b.v + r) * ld(j, a.j + c * a.ld + r))
                            .sum::<f64>()
                    };
                    let db = |j: &[f64], c: usize| {
                        (0..n)
                            .map(|r| ld(x, a.v + r) * ld(j, b.j + c * b.ld + r))
                            .sum::<f64>()
                    };
                    terms1!(
                        j,
                        o,
                        o.h[0],
                        (a.all(), |c| da(j, c)),
                        (b.all(), |c| db(j, c))
                    );
                }
            }
        }
        Ins::Norm { a, o, n, squared } => {
            let n = *n;
            let mut s = 0.0;
            for r in 0..n {
                s += ld(x, a.v + r) * ld(x, a.v + r);
            }
            let val = if *squared { s } else { s.sqrt() };
            st(x, o.v, val);
            if jac {
                let k = if *squared {
                    2.0
                } else if val > 0.0 {
                    1.0 / val
                } else {
                    0.0
                };
                let da = |j: &[f64], c: usize| {
                    k * (0..n)
                        .map(|r| ld(x, a.v + r) * ld(j, a.j + c * a.ld + r))
                        .sum::<f64>()
                };
                terms1!(j, o, o.h[0], (a.all(), |c| da(j, c)));
            }
        }
        Ins::SphereLeaf { o, c } => {
            if jac {
                let u = [ld(x, o.v), ld(x, o.v + 1), ld(x, o.v + 2)];
                let b = postura_manifold::s2_tangent_basis(&u);
                for (k, col) in b.iter().enumerate() {
                    for (r, v) in col.iter().enumerate() {
                        j[o.j + (*c + k) * o.ld + r] = *v;
                    }
                }
            }
        }
        Ins::Cross { a, b, o } => {
            let (va, vb) = (l3(x, a.v), l3(x, b.v));
            s3(x, o.v, &va.cross(&vb));
            if jac {
                terms3!(
                    j,
                    o,
                    0,
                    o.h[0],
                    (a.all(), |c| jc(j, a, 0, c).cross(&vb)),
                    (b.all(), |c| va.cross(&jc(j, b, 0, c))),
                );
            }
        }
        _ => unreachable!("instruction dispatched to exec_vector"),
    }
}

/// Rotation instructions: composition, inverse, rotating a vector, reading a rotated axis,
/// and copying a rotation into the Jacobian.
#[inline(always)]
fn exec_rotation(ins: &Ins, x: &mut [f64], j: &mut [f64], jac: bool) {
    match ins {
        Ins::RotCompose { a, b, o } => {
            let ra = lm3(x, a.v);
            sm3(x, o.v, &(ra * lm3(x, b.v)));
            if jac {
                terms3!(
                    j,
                    o,
                    0,
                    o.h[0],
                    (a.all(), |c| jc(j, a, 0, c)),
                    (b.all(), |c| ra * jc(j, b, 0, c)),
                );
            }
        }
        Ins::RotInverse { a, o } => {
            let ra = lm3(x, a.v);
            sm3(x, o.v, &ra.transpose());
            if jac {
                terms3!(j, o, 0, o.h[0], (a.all(), |c| -ra.tr_mul(&jc(j, a, 0, c))));
            }
        }
        Ins::Rotate { a, r0, v, o } => {
            let r0 = *r0;
            let r = lm3(x, a.v + r0);
            let val = r * l3(x, v.v);
            s3(x, o.v, &val);
            if jac {
                let ha = a.h[usize::from(r0 == 3)];
                terms3!(
                    j,
                    o,
                    0,
                    o.h[0],
                    (ha, |c| jc(j, a, r0, c).cross(&val)),
                    (v.all(), |c| r * jc(j, v, 0, c)),
                );
            }
        }
        Ins::InvRotate { a, r0, v, o } => {
            let r0 = *r0;
            let r = lm3(x, a.v + r0);
            let p = l3(x, v.v);
            s3(x, o.v, &r.tr_mul(&p));
            if jac {
                let ha = a.h[usize::from(r0 == 3)];
                terms3!(
                    j,
                    o,
                    0,
                    o.h[0],
                    (ha, |c| r.tr_mul(&p.cross(&jc(j, a, r0, c)))),
                    (v.all(), |c| r.tr_mul(&jc(j, v, 0, c))),
                );
            }
        }
        Ins::RotVal { a, r0, v, o, axis } => {
            let val = if *axis < 3 {
                l3(x, a.v + r0 + 3 * axis)
            } else {
                lm3(x, a.v + r0) * l3(x, v.v)
            };
            s3(x, o.v, &val);
        }
        Ins::CopyRot { r, o, r0, lo } => {
            if jac {
                for k in 0..3 {
                    let v = l3(x, r + 3 * k);
                    s3(j, put(o, *r0, lo + k), &v);
                }
            }
        }
        _ => unreachable!("instruction dispatched to exec_rotation"),
    }
}

/// Rigid-transformation instructions: composition (with the lever arm of a rigid
/// attachment), inverse, and applying a transformation or its inverse to a point.
#[inline(always)]
fn exec_transformation(ins: &Ins, x: &mut [f64], j: &mut [f64], jac: bool) {
    match ins {
        Ins::TfCompose { a, b, o } => {
            let ra = lm3(x, a.v + 3);
            let rtb = ra * l3(x, b.v);
            s3(x, o.v, &(l3(x, a.v) + rtb));
            sm3(x, o.v + 3, &(ra * lm3(x, b.v + 3)));
            if jac {
                terms3!(
                    j,
                    o,
                    0,
                    o.h[0],
                    (a.h[0], |c| jc(j, a, 0, c)),
                    (a.h[1], |c| jc(j, a, 3, c).cross(&rtb)),
                    (b.h[0], |c| ra * jc(j, b, 0, c)),
                );
                terms3!(
                    j,
                    o,
                    3,
                    o.h[1],
                    (a.h[1], |c| jc(j, a, 3, c)),
                    (b.h[1], |c| ra * jc(j, b, 3, c)),
                );
            }
        }
        Ins::ComposeArm {
            a,
            b,
            o,
            arm_a,
            has_arm,
            arm,
        } => {
            let ra = lm3(x, a.v + 3);
            let rtb = ra * l3(x, b.v);
            s3(x, o.v, &(l3(x, a.v) + rtb));
            sm3(x, o.v + 3, &(ra * lm3(x, b.v + 3)));
            let lever = if *has_arm { rtb + l3(x, *arm_a) } else { rtb };
            s3(x, *arm, &lever);
        }
        Ins::ApplyArm {
            a,
            p,
            o,
            arm_a,
            has_arm,
            arm,
        } => {
            let rp = lm3(x, a.v + 3) * l3(x, p.v);
            s3(x, o.v, &(rp + l3(x, a.v)));
            let lever = if *has_arm { rp + l3(x, *arm_a) } else { rp };
            s3(x, *arm, &lever);
        }
        Ins::TfInverse { a, o } => {
            let r = lm3(x, a.v + 3);
            let t = l3(x, a.v);
            s3(x, o.v, &(-r.tr_mul(&t)));
            sm3(x, o.v + 3, &r.transpose());
            if jac {
                terms3!(
                    j,
                    o,
                    0,
                    o.h[0],
                    (a.h[0], |c| -r.tr_mul(&jc(j, a, 0, c))),
                    (a.h[1], |c| -r.tr_mul(&t.cross(&jc(j, a, 3, c)))),
                );
                terms3!(j, o, 3, o.h[1], (a.h[1], |c| -r.tr_mul(&jc(j, a, 3, c))));
            }
        }
        Ins::TfApply { a, p, o } => {
            let r = lm3(x, a.v + 3);
            let rp = r * l3(x, p.v);
            s3(x, o.v, &(rp + l3(x, a.v)));
            if jac {
                terms3!(
                    j,
                    o,
                    0,
                    o.h[0],
                    (a.h[0], |c| jc(j, a, 0, c)),
                    (a.h[1], |c| jc(j, a, 3, c).cross(&rp)),
                    (p.all(), |c| r * jc(j, p, 0, c)),
                );
            }
        }
        Ins::TfInvApply { a, p, o } => {
            let r = lm3(x, a.v + 3);
            let d = l3(x, p.v) - l3(x, a.v);
            s3(x, o.v, &r.tr_mul(&d));
            if jac {
                terms3!(
                    j,
                    o,
                    0,
                    o.h[0],
                    (a.h[0], |c| -r.tr_mul(&jc(j, a, 0, c))),
                    (a.h[1], |c| r.tr_mul(&d.cross(&jc(j, a, 3, c)))),
                    (p.all(), |c| r.tr_mul(&jc(j, p, 0, c))),
                );
            }
        }
        _ => unreachable!("instruction dispatched to exec_transformation"),
    }
}

/// Fused instructions: groups of dot products against rigid attachments, written straight
/// into the function's Jacobian, and the materialised Jacobian of an attachment.
#[inline(always)]
fn exec_fused(ins: &Ins, x: &mut [f64], j: &mut [f64], jac: bool, dst: Option<Dst>) {
    match ins {
        Ins::DotGroup { base, items } => {
            if !jac {
                for it in items.iter() {
                    st(x, it.v, l3(x, it.a).dot(&l3(x, it.b)));
                }
                return;
            }
            match base {
                Base::Var { t, w, r } => {
                    let rm = lm3(x, *r);
                    let (t, w) = (*t, *w);
                    for it in items.iter() {
                        let (v, lt, lw) = dot_parts(x, it);
                        st(x, it.v, v);
                        // Tangent columns: w = R z, so ∂/∂z = Rᵀ ∂/∂w.
                        let z = rm.tr_mul(&lw);
                        match dst {
                            Some(d) if it.row != NO_ROW => {
                                let r = it.row;
                                if it.has_t {
                                    d.put(r, t.lo, lt[0]);
                                    d.put(r, t.lo + 1, lt[1]);
                                    d.put(r, t.lo + 2, lt[2]);
                                }
                                if it.has_w {
                                    d.put(r, w.lo, z[0]);
                                    d.put(r, w.lo + 1, z[1]);
                                    d.put(r, w.lo + 2, z[2]);
                                }
                            }
                            _ => {
                                let (jt, jw) = (it.j + t.lo * it.ld, it.j + w.lo * it.ld);
                                if it.has_t {
                                    st(j, jt, lt[0]);
                                    st(j, jt + it.ld, lt[1]);
                                    st(j, jt + 2 * it.ld, lt[2]);
                                }
                                if it.has_w {
                                    st(j, jw, z[0]);
                                    st(j, jw + it.ld, z[1]);
                                    st(j, jw + 2 * it.ld, z[2]);
                                }
                            }
                        }
                    }
                }
                Base::Dense(bj) => {
                    // Through B's Jacobian, each of its columns loaded once for up to 8
                    // rows: (lt, lw) · J_B(c). Outside an item's own hull the result is an
                    // exact zero (lt or lw is zero there), so the whole hull of B is swept.
                    let hb = bj.h[0].union(bj.h[1]);
                    for chunk in items.chunks(8) {
                        let mut l = [[0.0; 6]; 8];
                        for (lk, it) in l.iter_mut().zip(chunk) {
                            let (v, lt, lw) = dot_parts(x, it);
                            st(x, it.v, v);
                            *lk = [lt[0], lt[1], lt[2], lw[0], lw[1], lw[2]];
                        }
                        for c in hb.cols() {
                            let (ct, cw) = (jc(j, bj, 0, c), jc(j, bj, 3, c));
                            let col = [ct[0], ct[1], ct[2], cw[0], cw[1], cw[2]];
                            for (lk, it) in l.iter().zip(chunk) {
                                // A tree of sums (short dependency chains).
                                let s = ((lk[0] * col[0] + lk[1] * col[1])
                                    + (lk[2] * col[2] + lk[3] * col[3]))
                                    + (lk[4] * col[4] + lk[5] * col[5]);
                                match dst {
                                    Some(d) if it.row != NO_ROW => d.put(it.row, c, s),
                                    _ => st(j, it.j + c * it.ld, s),
                                }
                            }
                        }
                    }
                }
            }
        }
        Ins::Materialise { f, o, r0 } => {
            if jac {
                let arm = if f.beta != 0.0 {
                    f.beta * l3(x, f.arm)
                } else {
                    Vector3::zeros()
                };
                match &f.base {
                    Base::Var { w, r, .. } => {
                        // Column k: (R e_k) × arm.
                        for k in 0..3 {
                            let v = l3(x, r + 3 * k).cross(&arm);
                            s3(j, put(o, *r0, w.lo + k), &v);
                        }
                    }
                    Base::Dense(b) => {
                        let (al, be) = (f.alpha, f.beta);
                        each(f.hull(), |c| {
                            let mut v = Vector3::zeros();
                            if al != 0.0 {
                                v += al * jc(j, b, 0, c);
                            }
                            if be != 0.0 {
                                v += jc(j, b, 3, c).cross(&arm);
                            }
                            s3(j, put(o, *r0, c), &v);
                        });
                    }
                }
            }
        }
        _ => unreachable!("instruction dispatched to exec_fused"),
    }
}

fn exec_user(u: &mut UserIns, g: &mut Graph, x: &mut [f64], j: &mut [f64], jac: bool) {
    let stamp = g.stamp;
    let (before, rest) = g.nodes.split_at_mut(u.node);
    let _ = before;
    let node = &mut rest[0];
    let Op::User(un) = &mut node.op else {
        return;
    };
    let o = u.o;
    match u.mode {
        InputMode::VariableTangent => {
            // Inputs are variables: cached graph-wide for the current variable values.
            let fresh_val = node.val_stamp == stamp;
            let fresh_jac = node.jac_stamp == stamp;
            let (vb, va) = g.values.split_at_mut(node.val_off);
            let out = &mut va[..node.vlen];
            if !(fresh_val && (fresh_jac || !jac)) {
                let args = Args::new(vb, &un.ranges);
                if jac {
                    un.local.as_mut_slice().fill(0.0);
                    un.f.evaluate(args, out, Some(un.local.as_view_mut()));
                    node.jac_stamp = stamp;
                } else {
                    un.f.evaluate(args, out, None);
                }
                node.val_stamp = stamp;
            }
            x[o.v..o.v + out.len()].copy_from_slice(out);
            if jac {
                let rows = u.rows;
                let (ls, lr) = (un.local.as_slice(), un.local.nrows());
                if u.gaps {
                    for c in o.h[0].cols() {
                        j[o.j + c * o.ld..o.j + c * o.ld + rows].fill(0.0);
                    }
                }
                // Tangent columns on both sides: copied (in one piece when contiguous).
                for &(lc, fc, w) in &u.blocks {
                    if lr == rows && o.ld == rows {
                        let d0 = o.j + fc * o.ld;
                        j[d0..d0 + w * rows].copy_from_slice(&ls[lc * lr..(lc + w) * lr]);
                        continue;
                    }
                    for k in 0..w {
                        let src = &ls[(lc + k) * lr..(lc + k) * lr + rows];
                        let d0 = o.j + (fc + k) * o.ld;
                        j[d0..d0 + rows].copy_from_slice(src);
                    }
                }
            }
        }
        InputMode::Delta => {
            let args = Args::new(x, &u.ranges);
            if jac {
                un.local.as_mut_slice().fill(0.0);
                un.f.evaluate(args, &mut u.scratch, Some(un.local.as_view_mut()));
            } else {
                un.f.evaluate(args, &mut u.scratch, None);
            }
            x[o.v..o.v + u.scratch.len()].copy_from_slice(&u.scratch);
            if jac {
                let l = &un.local;
                for c in o.h[0].cols() {
                    for r in 0..u.rows {
                        let mut s = 0.0;
                        for (a, rows, lc) in &u.inputs {
                            for g in 0..2 {
                                if !a.h[g].has(c) {
                                    continue;
                                }
                                let rr = if *rows == 6 {
                                    3 * g..3 * g + 3
                                } else if g == 0 {
                                    0..*rows
                                } else {
                                    0..0
                                };
                                for k in rr {
                                    s += l[(r, lc + k)] * j[a.j + c * a.ld + k];
                                }
                            }
                        }
                        j[o.j + c * o.ld + r] = s;
                    }
                }
            }
        }
    }
}

/// A copy of `nv` values and `nj` Jacobian rows from `a` into `o`.
fn copy_ins(a: Opd, o: Opd, nv: usize, nj: usize) -> Ins {
    Ins::Lin {
        a,
        sa: 1.0,
        b: Opd {
            h: [Hull::EMPTY; 2],
            ..a
        },
        sb: 0.0,
        o,
        nv,
        nj,
    }
}
