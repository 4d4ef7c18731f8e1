//! Reader of `.nl` files, text (`g`) and binary (`b`) formats.
//!
//! The grammar follows D. M. Gay, *Writing .nl Files* (Sandia report SAND2005-7907P):
//! a ten-line text header, then segments introduced by one letter (`F S V C L O d x r
//! b k J G`). In the binary format everything after the header is raw: segment and
//! node letters are single bytes, integers 4-byte, reals 8-byte, strings a length then
//! bytes. Expressions are trees in prefix order; they are parsed without recursion (an
//! explicit stack), so no input can overflow the call stack, and every size read from
//! the file is checked against the file length before anything is allocated.

use crate::error::{Location, NlError};
use crate::model::{BinOp, Header, NaryOp, NlModel, Node, Objective, Sense, SuffixInfo, UnOp};

/// Reads a `.nl` file from its bytes.
pub fn parse_nl(data: &[u8]) -> Result<NlModel, NlError> {
    let mut lx = Lexer {
        data,
        pos: 0,
        binary: false,
        swap: false,
    };
    let header = read_header(&mut lx)?;
    Parser::new(lx, header)?.run()
}

/// Reads a `.nl` file from disk.
pub fn read_nl_file(path: &std::path::Path) -> Result<NlModel, NlError> {
    let data = std::fs::read(path).map_err(|source| NlError::Io {
        path: path.display().to_string(),
        source,
    })?;
    parse_nl(&data)
}

struct Lexer<'a> {
    data: &'a [u8],
    pos: usize,
    binary: bool,
    swap: bool,
}

impl<'a> Lexer<'a> {
    fn loc(&self) -> Location {
        self.loc_at(self.pos)
    }
    /// The location of byte `pos` (computed only when an error is reported).
    fn loc_at(&self, pos: usize) -> Location {
        if self.binary {
            Location::Offset(pos)
        } else {
            let end = pos.min(self.data.len());
            Location::Line(1 + self.data[..end].iter().filter(|&&c| c == b'\n').count())
        }
    }
    fn truncated(&self, what: &str) -> NlError {
        NlError::Truncated {
            what: what.to_string(),
            at: self.loc(),
        }
    }
    fn malformed(&self, message: impl Into<String>) -> NlError {
        NlError::Malformed {
            message: message.into(),
            at: self.loc(),
        }
    }
    fn peek(&self) -> Option<u8> {
        self.data.get(self.pos).copied()
    }
    fn skip_blanks(&mut self) {
        while matches!(self.peek(), Some(b' ' | b'\t' | b'\r')) {
            self.pos += 1;
        }
    }
    /// A segment or node letter; `None` at the end of the input.
    fn letter(&mut self) -> Option<u8> {
        if !self.binary {
            while matches!(self.peek(), Some(b' ' | b'\t' | b'\r' | b'\n')) {
                self.pos += 1;
            }
        }
        let c = self.peek()?;
        self.pos += 1;
        Some(c)
    }
    fn bytes(&mut self, n: usize, what: &str) -> Result<&'a [u8], NlError> {
        if self.data.len() - self.pos.min(self.data.len()) < n {
            return Err(self.truncated(what));
        }
        let s = &self.data[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }
    fn fixed<const N: usize>(&mut self, what: &str) -> Result<[u8; N], NlError> {
        let mut b = [0u8; N];
        b.copy_from_slice(self.bytes(N, what)?);
        if self.swap {
            b.reverse();
        }
        Ok(b)
    }
    /// A text token: up to a blank, a newline or a comment.
    fn token(&mut self, what: &str) -> Result<&'a str, NlError> {
        self.skip_blanks();
        let start = self.pos;
        while let Some(c) = self.peek() {
            if c.is_ascii_whitespace() || c == b'#' || (c == b':' && self.pos > start) {
                break;
            }
            self.pos += 1;
        }
        if self.pos == start {
            return Err(if self.pos >= self.data.len() {
                self.truncated(what)
            } else {
                self.malformed(format!("expected {what}"))
            });
        }
        std::str::from_utf8(&self.data[start..self.pos])
            .map_err(|_| self.malformed(format!("expected {what}, found non-text bytes")))
    }
    fn int(&mut self, what: &str) -> Result<i64, NlError> {
        if self.binary {
            return Ok(i32::from_ne_bytes(self.fixed::<4>(what)?) as i64);
        }
        let t = self.token(what)?;
        t.parse::<i64>()
            .map_err(|_| self.malformed(format!("expected an integer ({what}), found '{t}'")))
    }
    fn short(&mut self, what: &str) -> Result<f64, NlError> {
        if self.binary {
            return Ok(i16::from_ne_bytes(self.fixed::<2>(what)?) as f64);
        }
        Ok(self.int(what)? as f64)
    }
    fn uint(&mut self, what: &str) -> Result<usize, NlError> {
        let v = self.int(what)?;
        usize::try_from(v)
            .map_err(|_| self.malformed(format!("{what} must be nonnegative, found {v}")))
    }
    /// An index in 0..bound.
    fn index(&mut self, bound: usize, what: &str) -> Result<usize, NlError> {
        let v = self.uint(what)?;
        if v >= bound {
            return Err(self.malformed(format!("{what} {v} out of range 0..{bound}")));
        }
        Ok(v)
    }
    fn real(&mut self, what: &str) -> Result<f64, NlError> {
        if self.binary {
            return Ok(f64::from_ne_bytes(self.fixed::<8>(what)?));
        }
        let t = self.token(what)?;
        t.parse::<f64>()
            .map_err(|_| self.malformed(format!("expected a number ({what}), found '{t}'")))
    }
    /// Skips the rest of a text line (comments); a no-op in binary.
    fn eol(&mut self) {
        if self.binary {
            return;
        }
        while let Some(c) = self.peek() {
            self.pos += 1;
            if c == b'\n' {
                return;
            }
        }
    }
    /// A name (function or suffix).
    fn name(&mut self, what: &str) -> Result<String, NlError> {
        if self.binary {
            let n = self.uint(what)?;
            let b = self.bytes(n, what)?;
            return Ok(String::from_utf8_lossy(b).into_owned());
        }
        Ok(self.token(what)?.to_string())
    }
    /// Remaining bytes.
    fn remaining(&self) -> usize {
        self.data.len().saturating_sub(self.pos)
    }
}

fn read_header(lx: &mut Lexer<'_>) -> Result<Header, NlError> {
    let mut h = Header::default();
    match lx.peek() {
        Some(b'g') => h.binary = false,
        Some(b'b') => h.binary = true,
        Some(c) => {
            return Err(lx.malformed(format!(
                "not an .nl file: the first byte is {:?}, expected 'g' (text) or 'b' (binary)",
                c as char
            )))
        }
        None => return Err(lx.truncated("the header")),
    }
    lx.pos += 1;
    // First line: number of options, the options, maybe vbtol; then a comment.
    let mut line_nums = Vec::new();
    header_line(lx, &mut line_nums)?;
    if let Some(&k) = line_nums.first() {
        let k = k as usize;
        if k > 9 {
            return Err(lx.malformed(format!("{k} AMPL options: at most 9 allowed")));
        }
        for i in 0..k {
            match line_nums.get(1 + i) {
                Some(v) if v.fract() == 0.0 => h.options.push(*v as i64),
                _ => break,
            }
        }
        if h.options.get(1) == Some(&3) {
            h.vbtol = line_nums.get(1 + k).copied();
        }
    }
    let need = |lx: &Lexer<'_>, v: &[f64], n: usize, what: &str| -> Result<(), NlError> {
        if v.len() < n {
            return Err(if lx.remaining() == 0 {
                lx.truncated("the header")
            } else {
                lx.malformed(format!(
                    "header line '{what}': expected at least {n} numbers, found {}",
                    v.len()
                ))
            });
        }
        if let Some(x) = v
            .iter()
            .find(|x| x.fract() != 0.0 || **x < 0.0 || **x > i32::MAX as f64)
        {
            return Err(lx.malformed(format!("header line '{what}': {x} is not a count")));
        }
        Ok(())
    };
    let mut v = Vec::new();
    let u = |v: &[f64], i: usize| v.get(i).map(|x| *x as usize).unwrap_or(0);
    header_line(lx, &mut v)?;
    need(lx, &v, 3, "variables, constraints, objectives")?;
    (h.n_vars, h.n_cons, h.n_objs) = (u(&v, 0), u(&v, 1), u(&v, 2));
    (h.n_ranges, h.n_eqns, h.n_logical) = (u(&v, 3), u(&v, 4), u(&v, 5));
    header_line(lx, &mut v)?;
    need(lx, &v, 2, "nonlinear constraints, objectives")?;
    (h.n_nl_cons, h.n_nl_objs) = (u(&v, 0), u(&v, 1));
    h.n_compl = u(&v, 2) + u(&v, 3);
    header_line(lx, &mut v)?;
    need(lx, &v, 2, "network constraints")?;
    h.n_network = (u(&v, 0), u(&v, 1));
    header_line(lx, &mut v)?;
    need(lx, &v, 2, "nonlinear variables")?;
    h.n_nl_vars = (u(&v, 0), u(&v, 1), u(&v, 2));
    header_line(lx, &mut v)?;
    need(lx, &v, 2, "linear network variables; functions")?;
    (h.n_linear_net_vars, h.n_funcs, h.arith, h.flags) = (u(&v, 0), u(&v, 1), u(&v, 2), u(&v, 3));
    header_line(lx, &mut v)?;
    need(lx, &v, 2, "discrete variables")?;
    for (i, d) in h.n_discrete.iter_mut().enumerate() {
        *d = u(&v, i);
    }
    header_line(lx, &mut v)?;
    need(lx, &v, 2, "nonzeros")?;
    h.nonzeros = (u(&v, 0), u(&v, 1));
    header_line(lx, &mut v)?;
    need(lx, &v, 2, "max name lengths")?;
    h.max_name_len = (u(&v, 0), u(&v, 1));
    header_line(lx, &mut v)?;
    need(lx, &v, 5, "common expressions")?;
    for (i, d) in h.n_common.iter_mut().enumerate() {
        *d = u(&v, i);
    }
    Ok(h)
}

/// Reads the numbers of one header line (up to a `#` comment) and the line end.
fn header_line(lx: &mut Lexer<'_>, out: &mut Vec<f64>) -> Result<(), NlError> {
    out.clear();
    if lx.remaining() == 0 {
        return Err(lx.truncated("the header"));
    }
    loop {
        lx.skip_blanks();
        match lx.peek() {
            None => return Ok(()),
            Some(b'\n') => {
                lx.pos += 1;
                return Ok(());
            }
            Some(b'#') => {
                lx.eol();
                return Ok(());
            }
            Some(_) => {
                let t = lx.token("a header number")?;
                let x: f64 = t
                    .parse()
                    .map_err(|_| lx.malformed(format!("header: expected a number, found '{t}'")))?;
                out.push(x);
            }
        }
    }
}

/// One pending operator of the iterative expression parser.
struct Frame {
    kind: FrameKind,
    needed: usize,
    args_start: usize,
}

#[derive(Clone)]
enum FrameKind {
    Unary(UnOp),
    Binary(BinOp),
    /// `x ^ c` (76) and `c ^ x` (78) are plain powers.
    Nary(NaryOp),
    If,
    Pl {
        slopes: Vec<f64>,
        breakpoints: Vec<f64>,
    },
}

struct Parser<'a> {
    lx: Lexer<'a>,
    m: NlModel,
    /// One shared node per variable.
    var_node: Vec<Option<u32>>,
    bounds_seen: bool,
    ranges_seen: bool,
    /// Scratch of the expression parser.
    frames: Vec<Frame>,
    args: Vec<u32>,
}

impl<'a> Parser<'a> {
    fn new(mut lx: Lexer<'a>, header: Header) -> Result<Self, NlError> {
        // Every variable and constraint needs at least one byte of bounds, every common
        // expression at least one node: sizes beyond the file length are corrupt.
        // The error points at the header line that declares the size.
        let len = lx.data.len();
        let claims = [
            ("variables", header.n_vars, 2),
            ("constraints", header.n_cons, 2),
            ("objectives", header.n_objs, 2),
            ("common expressions", header.common_count(), 10),
        ];
        for (what, n, line) in claims {
            if n > len {
                return Err(NlError::Malformed {
                    message: format!("{n} {what} is too large: the file has only {len} bytes"),
                    at: Location::Line(line),
                });
            }
        }
        if header.binary {
            lx.binary = true;
            let native = if cfg!(target_endian = "little") { 1 } else { 2 };
            match header.arith {
                0 => {}
                a if a == native => {}
                1 | 2 => lx.swap = true,
                a => {
                    return Err(NlError::Unsupported {
                        what: format!("binary file written with floating-point arithmetic kind {a} (only IEEE is read)"),
                        at: Location::Line(6),
                    })
                }
            }
        }
        let (n, m) = (header.n_vars, header.n_cons);
        let model = NlModel {
            commons: vec![None; header.common_count()],
            con_roots: vec![None; m],
            con_linear: vec![Vec::new(); m],
            con_lower: vec![f64::NEG_INFINITY; m],
            con_upper: vec![f64::INFINITY; m],
            objectives: (0..header.n_objs)
                .map(|_| Objective {
                    sense: Sense::Minimize,
                    root: None,
                    linear: Vec::new(),
                })
                .collect(),
            var_lower: vec![f64::NEG_INFINITY; n],
            var_upper: vec![f64::INFINITY; n],
            x0: vec![0.0; n],
            header,
            ..Default::default()
        };
        Ok(Self {
            lx,
            var_node: vec![None; n],
            m: model,
            bounds_seen: false,
            ranges_seen: false,
            frames: Vec::new(),
            args: Vec::new(),
        })
    }

    fn run(mut self) -> Result<NlModel, NlError> {
        let h = self.m.header.clone();
        if h.n_compl > 0 {
            return Err(NlError::Unsupported {
                what: format!("{} complementarity conditions", h.n_compl),
                at: Location::Line(3),
            });
        }
        if h.n_logical > 0 {
            return Err(NlError::Unsupported {
                what: format!("{} logical constraints", h.n_logical),
                at: Location::Line(2),
            });
        }
        while let Some(c) = self.lx.letter() {
            match c {
                b'C' => {
                    let i = self.lx.index(h.n_cons, "constraint index")?;
                    self.lx.eol();
                    let root = self.expr()?;
                    self.m.con_roots[i] = self.nonconstant(root);
                }
                b'O' => {
                    let i = self.lx.index(h.n_objs, "objective index")?;
                    let sense = self.lx.int("objective sense")?;
                    self.lx.eol();
                    let root = self.expr()?;
                    let root = self.nonconstant(root);
                    let o = &mut self.m.objectives[i];
                    o.sense = if sense != 0 {
                        Sense::Maximize
                    } else {
                        Sense::Minimize
                    };
                    o.root = root;
                }
                b'V' => self.common()?,
                b'L' => {
                    return Err(NlError::Unsupported {
                        what: "logical constraint (L segment)".into(),
                        at: self.lx.loc(),
                    })
                }
                b'F' => {
                    let at = self.lx.loc();
                    let _ = self.lx.int("function index")?;
                    let _ = self.lx.int("function type")?;
                    let _ = self.lx.int("function arguments")?;
                    let name = self.lx.name("function name").unwrap_or_default();
                    return Err(NlError::Unsupported {
                        what: format!("imported (external) function '{name}'"),
                        at,
                    });
                }
                b'S' => self.suffix()?,
                b'x' => {
                    let k = self.lx.uint("number of initial values")?;
                    self.lx.eol();
                    self.check_count(k, h.n_vars, "initial primal values")?;
                    for _ in 0..k {
                        let j = self.lx.index(h.n_vars, "variable index")?;
                        self.m.x0[j] = self.lx.real("initial value")?;
                        self.lx.eol();
                    }
                }
                b'd' => {
                    let k = self.lx.uint("number of initial duals")?;
                    self.lx.eol();
                    self.check_count(k, h.n_cons, "initial dual values")?;
                    for _ in 0..k {
                        let i = self.lx.index(h.n_cons, "constraint index")?;
                        let y = self.lx.real("initial dual value")?;
                        self.m.y0.push((i, y));
                        self.lx.eol();
                    }
                }
                b'r' => {
                    if self.ranges_seen {
                        return Err(self.lx.malformed("duplicate 'r' segment"));
                    }
                    self.ranges_seen = true;
                    self.lx.eol();
                    for i in 0..h.n_cons {
                        let (l, u) = self.bounds(true)?;
                        self.m.con_lower[i] = l;
                        self.m.con_upper[i] = u;
                    }
                }
                b'b' => {
                    if self.bounds_seen {
                        return Err(self.lx.malformed("duplicate 'b' segment"));
                    }
                    self.bounds_seen = true;
                    self.lx.eol();
                    for j in 0..h.n_vars {
                        let (l, u) = self.bounds(false)?;
                        self.m.var_lower[j] = l;
                        self.m.var_upper[j] = u;
                    }
                }
                b'k' | b'K' => {
                    let k = self.lx.uint("number of column counts")?;
                    self.lx.eol();
                    if k + 1 != h.n_vars.max(1) {
                        return Err(self.lx.malformed(format!(
                            "'k' segment: {k} column counts for {} variables (expected {})",
                            h.n_vars,
                            h.n_vars.saturating_sub(1)
                        )));
                    }
                    for _ in 0..k {
                        let _ = self.lx.uint("column count")?;
                        self.lx.eol();
                    }
                }
                b'J' => {
                    let i = self.lx.index(h.n_cons, "constraint index")?;
                    let terms = self.linear_terms()?;
                    self.m.con_linear[i] = terms;
                }
                b'G' => {
                    let i = self.lx.index(h.n_objs, "objective index")?;
                    let terms = self.linear_terms()?;
                    self.m.objectives[i].linear = terms;
                }
                c => {
                    return Err(self.lx.malformed(format!(
                        "unknown segment {:?} (expected one of F S V C L O d x r b k J G)",
                        c as char
                    )))
                }
            }
        }
        if h.n_vars > 0 && !self.bounds_seen {
            return Err(self
                .lx
                .truncated("the variable bounds ('b' segment missing)"));
        }
        if h.n_cons > 0 && !self.ranges_seen {
            return Err(self
                .lx
                .truncated("the constraint bounds ('r' segment missing)"));
        }
        Ok(self.m)
    }

    fn check_count(&self, k: usize, bound: usize, what: &str) -> Result<(), NlError> {
        if k > bound || k > self.lx.remaining() {
            return Err(self.lx.malformed(format!("{k} {what} for {bound} items")));
        }
        Ok(())
    }

    /// `None` for a constant root equal to zero (no nonlinear part).
    fn nonconstant(&self, root: u32) -> Option<u32> {
        match self.m.nodes.get(root as usize) {
            Some(Node::Const(c)) if *c == 0.0 => None,
            _ => Some(root),
        }
    }

    fn linear_terms(&mut self) -> Result<Vec<(usize, f64)>, NlError> {
        let n = self.m.header.n_vars;
        let k = self.lx.uint("number of linear terms")?;
        self.lx.eol();
        self.check_count(k, n, "linear terms")?;
        let mut terms = Vec::with_capacity(k);
        for _ in 0..k {
            let j = self.lx.index(n, "variable index")?;
            let c = self.lx.real("coefficient")?;
            self.lx.eol();
            terms.push((j, c));
        }
        Ok(terms)
    }

    fn bounds(&mut self, constraint: bool) -> Result<(f64, f64), NlError> {
        let c = self.lx.letter().ok_or_else(|| {
            self.lx.truncated(if constraint {
                "constraint bounds"
            } else {
                "variable bounds"
            })
        })?;
        let inf = f64::INFINITY;
        let b = match c {
            b'0' => {
                let l = self.lx.real("lower bound")?;
                (l, self.lx.real("upper bound")?)
            }
            b'1' => (-inf, self.lx.real("upper bound")?),
            b'2' => (self.lx.real("lower bound")?, inf),
            b'3' => (-inf, inf),
            b'4' => {
                let v = self.lx.real("fixed value")?;
                (v, v)
            }
            b'5' if constraint => {
                return Err(NlError::Unsupported {
                    what: "complementarity constraint (bound type 5)".into(),
                    at: self.lx.loc(),
                })
            }
            c => return Err(self.lx.malformed(format!("bad bound type {:?}", c as char))),
        };
        if b.0.is_nan() || b.1.is_nan() {
            return Err(self.lx.malformed("NaN bound"));
        }
        self.lx.eol();
        Ok(b)
    }

    fn suffix(&mut self) -> Result<(), NlError> {
        let h = &self.m.header;
        let kind = self.lx.uint("suffix kind")?;
        if kind > 7 {
            return Err(self.lx.malformed(format!("bad suffix kind {kind}")));
        }
        let items = match kind & 3 {
            0 => h.n_vars,
            1 => h.n_cons,
            2 => h.n_objs,
            _ => 1,
        };
        let k = self.lx.uint("number of suffix values")?;
        let name = self.lx.name("suffix name")?;
        self.lx.eol();
        self.check_count(k, items, "suffix values")?;
        for _ in 0..k {
            let _ = self.lx.index(items, "suffix item index")?;
            if kind & 4 != 0 {
                let _ = self.lx.real("suffix value")?;
            } else {
                let _ = self.lx.int("suffix value")?;
            }
            self.lx.eol();
        }
        self.m.warnings.push(format!(
            "suffix '{name}' ({k} values) is not used by postura and was skipped"
        ));
        self.m.suffixes.push(SuffixInfo {
            name,
            kind: kind as u32,
            count: k,
        });
        Ok(())
    }

    fn common(&mut self) -> Result<(), NlError> {
        let n = self.m.header.n_vars;
        let total = n + self.m.commons.len();
        let idx = self.lx.uint("common expression index")?;
        if idx < n || idx >= total {
            return Err(self.lx.malformed(format!(
                "common expression index {idx} out of range {n}..{total}"
            )));
        }
        let k = self.lx.uint("number of linear terms")?;
        let _position = self.lx.int("common expression position")?;
        self.lx.eol();
        self.check_count(k, n, "linear terms")?;
        let mut terms = Vec::with_capacity(k);
        for _ in 0..k {
            let j = self.lx.index(n, "variable index")?;
            let c = self.lx.real("coefficient")?;
            self.lx.eol();
            terms.push((j, c));
        }
        let base = self.expr()?;
        let root = if terms.is_empty() {
            base
        } else {
            self.push(Node::Linear { base, terms })?
        };
        let slot = &mut self.m.commons[idx - n];
        if slot.is_some() {
            return Err(self
                .lx
                .malformed(format!("common expression {idx} defined twice")));
        }
        *slot = Some(root);
        Ok(())
    }

    fn push(&mut self, node: Node) -> Result<u32, NlError> {
        let id = u32::try_from(self.m.nodes.len())
            .map_err(|_| self.lx.malformed("too many expression nodes"))?;
        self.m.nodes.push(node);
        Ok(id)
    }

    fn var_ref(&mut self) -> Result<u32, NlError> {
        let n = self.m.header.n_vars;
        let total = n + self.m.commons.len();
        let j = self.lx.uint("variable index")?;
        self.lx.eol();
        if j < n {
            if let Some(id) = self.var_node[j] {
                return Ok(id);
            }
            let id = self.push(Node::Var(j))?;
            self.var_node[j] = Some(id);
            Ok(id)
        } else if j < total {
            self.m.commons[j - n].ok_or_else(|| {
                self.lx
                    .malformed(format!("common expression v{j} used before its definition"))
            })
        } else {
            Err(self
                .lx
                .malformed(format!("variable index v{j} out of range 0..{total}")))
        }
    }

    fn constant(&mut self, c: u8) -> Result<f64, NlError> {
        let v = match c {
            b'n' => self.lx.real("number")?,
            b's' => self.lx.short("short integer")?,
            b'l' => self.lx.int("integer")? as f64,
            c => {
                return Err(self
                    .lx
                    .malformed(format!("expected a constant, found {:?}", c as char)))
            }
        };
        self.lx.eol();
        Ok(v)
    }

    /// Parses one expression in prefix order (iteratively) and returns its root.
    fn expr(&mut self) -> Result<u32, NlError> {
        self.frames.clear();
        self.args.clear();
        loop {
            let c = self
                .lx
                .letter()
                .ok_or_else(|| self.lx.truncated("an expression"))?;
            let mut done: Option<u32> = match c {
                b'n' | b's' | b'l' => {
                    let v = self.constant(c)?;
                    Some(self.push(Node::Const(v))?)
                }
                b'v' => Some(self.var_ref()?),
                b'o' => self.operator()?,
                b'f' => {
                    return Err(NlError::Unsupported {
                        what: "call of an imported function (f node)".into(),
                        at: self.lx.loc(),
                    })
                }
                b'h' => {
                    return Err(NlError::Unsupported {
                        what: "string argument (h node)".into(),
                        at: self.lx.loc(),
                    })
                }
                c => {
                    return Err(self.lx.malformed(format!(
                        "expected an expression node (o, n, v, ...), found {:?}",
                        c as char
                    )))
                }
            };
            // Feed completed nodes to the pending operators.
            while let Some(id) = done {
                let Some(top) = self.frames.last_mut() else {
                    return Ok(id);
                };
                self.args.push(id);
                top.needed -= 1;
                if top.needed > 0 {
                    break;
                }
                let f = self.frames.pop().expect("nonempty");
                let a: Vec<u32> = self.args.drain(f.args_start..).collect();
                let node = match f.kind {
                    FrameKind::Unary(op) => Node::Unary(op, a[0]),
                    FrameKind::Binary(op) => Node::Binary(op, a[0], a[1]),
                    FrameKind::Nary(op) => Node::Nary(op, a),
                    FrameKind::If => Node::If(a[0], a[1], a[2]),
                    FrameKind::Pl {
                        slopes,
                        breakpoints,
                    } => Node::PiecewiseLinear {
                        slopes,
                        breakpoints,
                        arg: a[0],
                    },
                };
                done = Some(self.push(node)?);
            }
        }
    }

    /// Reads an operator after `o`; returns a node if it has no argument to wait for.
    fn operator(&mut self) -> Result<Option<u32>, NlError> {
        let start = self.lx.pos;
        let code = self.lx.int("opcode")?;
        self.lx.eol();
        use BinOp as B;
        use UnOp as U;
        let (kind, needed) = match code {
            0 => (FrameKind::Binary(B::Add), 2),
            1 => (FrameKind::Binary(B::Sub), 2),
            2 => (FrameKind::Binary(B::Mul), 2),
            3 => (FrameKind::Binary(B::Div), 2),
            4 => (FrameKind::Binary(B::Rem), 2),
            5 | 76 | 78 => (FrameKind::Binary(B::Pow), 2),
            6 => (FrameKind::Binary(B::Less), 2),
            13 => (FrameKind::Unary(U::Floor), 1),
            14 => (FrameKind::Unary(U::Ceil), 1),
            15 => (FrameKind::Unary(U::Abs), 1),
            16 => (FrameKind::Unary(U::Neg), 1),
            20 => (FrameKind::Binary(B::Or), 2),
            21 => (FrameKind::Binary(B::And), 2),
            22 => (FrameKind::Binary(B::Lt), 2),
            23 => (FrameKind::Binary(B::Le), 2),
            24 => (FrameKind::Binary(B::Eq), 2),
            28 => (FrameKind::Binary(B::Ge), 2),
            29 => (FrameKind::Binary(B::Gt), 2),
            30 => (FrameKind::Binary(B::Ne), 2),
            34 => (FrameKind::Unary(U::Not), 1),
            35 | 72 => (FrameKind::If, 3),
            37 => (FrameKind::Unary(U::Tanh), 1),
            38 => (FrameKind::Unary(U::Tan), 1),
            39 => (FrameKind::Unary(U::Sqrt), 1),
            40 => (FrameKind::Unary(U::Sinh), 1),
            41 => (FrameKind::Unary(U::Sin), 1),
            42 => (FrameKind::Unary(U::Log10), 1),
            43 => (FrameKind::Unary(U::Log), 1),
            44 => (FrameKind::Unary(U::Exp), 1),
            45 => (FrameKind::Unary(U::Cosh), 1),
            46 => (FrameKind::Unary(U::Cos), 1),
            47 => (FrameKind::Unary(U::Atanh), 1),
            48 => (FrameKind::Binary(B::Atan2), 2),
            49 => (FrameKind::Unary(U::Atan), 1),
            50 => (FrameKind::Unary(U::Asinh), 1),
            51 => (FrameKind::Unary(U::Asin), 1),
            52 => (FrameKind::Unary(U::Acosh), 1),
            53 => (FrameKind::Unary(U::Acos), 1),
            55 => (FrameKind::Binary(B::IntDiv), 2),
            56 => (FrameKind::Binary(B::Precision), 2),
            57 => (FrameKind::Binary(B::Round), 2),
            58 => (FrameKind::Binary(B::Trunc), 2),
            73 => (FrameKind::Binary(B::Iff), 2),
            77 => (FrameKind::Unary(U::Square), 1),
            11 | 12 | 54 | 70 | 71 => {
                let op = match code {
                    11 => NaryOp::Min,
                    12 => NaryOp::Max,
                    54 => NaryOp::Sum,
                    70 => NaryOp::Forall,
                    _ => NaryOp::Exists,
                };
                let k = self.lx.uint("number of arguments")?;
                self.lx.eol();
                if k > self.lx.remaining() {
                    return Err(self
                        .lx
                        .malformed(format!("{k} arguments: more than the file holds")));
                }
                if k == 0 {
                    if matches!(op, NaryOp::Min | NaryOp::Max) {
                        return Err(self.lx.malformed("min/max with no argument"));
                    }
                    let v = if op == NaryOp::Forall { 1.0 } else { 0.0 };
                    return Ok(Some(self.push(Node::Const(v))?));
                }
                (FrameKind::Nary(op), k)
            }
            64 => {
                let k = self.lx.uint("number of slopes")?;
                self.lx.eol();
                if k < 2 || 2 * k > self.lx.remaining() {
                    return Err(self
                        .lx
                        .malformed(format!("piecewise-linear term with {k} slopes")));
                }
                let mut slopes = Vec::with_capacity(k);
                let mut breakpoints = Vec::with_capacity(k - 1);
                for i in 0..2 * k - 1 {
                    let c = self
                        .lx
                        .letter()
                        .ok_or_else(|| self.lx.truncated("a piecewise-linear term"))?;
                    let v = self.constant(c)?;
                    if i % 2 == 0 {
                        slopes.push(v);
                    } else {
                        breakpoints.push(v);
                    }
                }
                if breakpoints
                    .windows(2)
                    .any(|w| w[0] > w[1] || w[0].is_nan() || w[1].is_nan())
                {
                    return Err(self
                        .lx
                        .malformed("piecewise-linear breakpoints not increasing"));
                }
                (
                    FrameKind::Pl {
                        slopes,
                        breakpoints,
                    },
                    1,
                )
            }
            _ => {
                let name = match code {
                    59 => "count",
                    60 => "numberof",
                    61 => "symbolic numberof",
                    62 => "atleast",
                    63 => "atmost",
                    65 => "symbolic if",
                    66 => "exactly",
                    67 => "!atleast",
                    68 => "!atmost",
                    69 => "!exactly",
                    74 => "alldiff",
                    75 => "!alldiff",
                    79 => "function call",
                    80 => "constant",
                    81 => "string",
                    82 => "variable",
                    _ => {
                        return Err(NlError::Malformed {
                            message: format!("unknown operator o{code}"),
                            at: self.lx.loc_at(start),
                        })
                    }
                };
                return Err(NlError::Unsupported {
                    what: format!("operator o{code} ({name})"),
                    at: self.lx.loc_at(start),
                });
            }
        };
        self.frames.push(Frame {
            kind,
            needed,
            args_start: self.args.len(),
        });
        Ok(None)
    }
}
