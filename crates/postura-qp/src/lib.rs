//! Dense convex QP solver for the SQP of Postura (paper eq. 18–19, Sec. III-C).
//!
//! Solves
//!
//! ```text
//!     min ½ zᵀ H z + gᵀ z    subject to   l ≤ A z ≤ u,   zl ≤ z ≤ zu
//! ```
//!
//! with `H` symmetric positive definite (given as a matrix or as a factor `F`, `H = F Fᵀ`)
//! or, given as a matrix, positive semidefinite (see *Semidefinite Hessians* below),
//! two-sided general rows (`lᵢ = uᵢ` is an equality, `±∞` allowed) and simple bounds, which
//! are handled as bounds (their normals are unit vectors: cheap).
//!
//! # Method
//!
//! A dual active-set method of the Goldfarb–Idnani family (Goldfarb & Idnani 1983; see also
//! quadprog, eiquadprog, qpmad, DAQP). It starts from the minimum of the objective on the
//! equality constraints (or on a given warm-start working set), keeps the dual iterate
//! feasible, and adds the most violated constraint at each iteration, dropping active
//! inequalities whose multiplier would become negative. The working set is factored as
//! `J = U⁻¹ Q` with `H = Uᵀ U` and `Jᵀ N = [R; 0]`; additions are one Householder reflection
//! (a rank-one update of J), deletions a sequence of Givens rotations. Linearly dependent
//! constraints are never factored: adding one takes a pure dual step that drops an active
//! constraint (the dual step rule), or proves infeasibility when no such step exists.
//!
//! # Semidefinite Hessians
//!
//! When the Cholesky factorization of a [`Hessian::Matrix`] fails, the solver runs
//! proximal-point outer iterations (module `proximal`): the strictly convex subproblems
//! with Hessian `H + εI` and linear term `g − ε z_k`, each warm-started from the previous
//! one's working set and factorization, converge to a solution of the semidefinite problem
//! itself. A problem unbounded below is reported as [`QpStatus::Unbounded`] with its
//! direction. A Hessian for which `H + εI` is not positive definite either is refused
//! ([`QpError::NotConvex`]).
//!
//! # Verified solutions
//!
//! A solution is returned as [`QpStatus::Optimal`] only after every constraint (the active
//! ones included) and the KKT stationarity are checked at the returned point, scaled by the
//! row norms ([`QpSolution::primal_residual`], [`QpSolution::dual_residual`]). When the
//! check fails, the working set's equality system is refined (iterative refinement with the
//! current factorization), then factorized afresh; a [`Hessian::Matrix`] that still fails
//! (an ill-conditioned H) is solved by the proximal-point iterations. When nothing passes,
//! the status is [`QpStatus::NumericalFailure`] with the best point found.
//!
//! # Sign convention (paper eq. 13)
//!
//! The KKT conditions reported are `H z + g + Aᵀ λ + μ = 0` with `λ = λ₊ − λ₋`: `λᵢ ≥ 0` where
//! the upper bound `uᵢ` is active, `λᵢ ≤ 0` where the lower bound `lᵢ` is active, `λᵢ = 0`
//! where the row is inactive (any sign for equalities); `μ` likewise for the simple bounds.
//!
//! # Infeasibility diagnosis (Sec. III-C)
//!
//! When the dual iterations prove the QP infeasible, and unless
//! [`QpSettings::diagnose_infeasibility`] is off, an elastic (ℓ₁) problem is solved with the
//! same solver:
//!
//! ```text
//!     min Σₖ sₖ + ρ/2 ‖s‖² + ρ/2 zᵀ (H/h) z   s.t.  lᵢ − sₖ ≤ aᵢᵀ z ≤ uᵢ + sₖ,  s ≥ 0,  zl ≤ z ≤ zu
//! ```
//!
//! (one slack per row with a finite side, `ρ` = [`QpSettings::elastic_regularization`],
//! `h` the mean diagonal of H; the simple bounds are always held hard). Rows whose lower
//! (upper) bound is still violated at its solution by more than
//! [`QpSettings::elastic_tolerance`]` · max(1, ‖aᵢ‖)` form `I_l` (`I_u`); the other rows form
//! `F` ([`Infeasibility`]).
//!
//! With [`QpSettings::lazy_elastic`] (the default), slacks are given at first only to the
//! rows of the failed solve's infeasibility certificate (the violated constraint and the
//! working-set rows its dual ray combines), every other row held hard. When that smaller
//! problem is itself
//! infeasible, the rows of its own certificate get slacks too, round after round (then all
//! rows, as above). `F` stays jointly feasible either way: the elastic point satisfies it.
//!
//! # Sparse rows
//!
//! When fewer than 30% of the entries of `A` are non-zero, its rows are stored compressed
//! and the violation scans and `Jᵀn` products visit only the non-zeros.
//!
//! # Workspace
//!
//! [`QpSolver`] owns every buffer; repeated solves with the same sizes do not allocate
//! (the elastic phase allocates its buffers the first time it runs for given sizes).
//!
//! # Performance
//!
//! On x86-64 CPUs with AVX2 and FMA (detected at run time), [`QpSolver::solve`] runs a
//! variant compiled with those features, whose dense kernels (dot products, 4-row blocked
//! matrix–vector products, axpy, plane rotations) are explicit 256-bit fused multiply-add
//! code; elsewhere portable loops are used (results agree to rounding).

mod engine;
mod linalg;

mod proximal;

use engine::{Act, Data, Engine, Outcome, Residuals, Rows, SparseRows, Tol};
use nalgebra::DMatrixView;
use proximal::{ProxLimits, ProxOutcome, ProxWork};

/// The main problem as the engine sees it (a macro so that it borrows only the fields of
/// the solver it reads, leaving the engine free to borrow mutably).
macro_rules! main_data {
    ($s:ident, $p:ident) => {
        Data {
            n: $p.n(),
            rows: Rows {
                m: $p.m(),
                nd: $p.n(),
                at: &$s.at,
                src: None,
                extra: None,
                sparse: $s.sparse.then(|| SparseRows {
                    ptr: &$s.sp_ptr,
                    col: &$s.sp_col,
                    val: &$s.sp_val,
                }),
                rnorm_inv: &$s.rnorm_inv,
                l: $p.l,
                u: $p.u,
            },
            zl: $p.zl,
            zu: $p.zu,
            g: $p.g,
        }
    };
}

/// The Hessian of the QP objective.
#[derive(Clone, Copy, Debug)]
pub enum Hessian<'a> {
    /// H itself, symmetric positive definite or semidefinite (n × n). Only its upper
    /// triangle is used for the factorization; the whole matrix is checked for symmetry.
    Matrix(DMatrixView<'a, f64>),
    /// A factor F with H = F Fᵀ: any invertible n × n matrix (a Cholesky factor L, or the
    /// regularized Bunch–Kaufman factor Pᵀ L Q D'^{1/2} of paper Sec. III-D, which is not
    /// triangular). It is reduced to a triangular factor by a Householder QR of Fᵀ, so H is
    /// never formed.
    Factor(DMatrixView<'a, f64>),
    /// H itself (symmetric positive definite) and a factor of its inverse, `J Jᵀ = H⁻¹`
    /// (any invertible n × n matrix), which the dual method starts from as it is: nothing
    /// is factorized. For a caller that keeps J up to date, e.g. through product-form
    /// quasi-Newton updates. H gives the objective value and the scale of the
    /// infeasibility diagnosis; its symmetry and J being a factor of its inverse are not
    /// checked (both are O(n²)–O(n³) and the caller maintains them).
    InverseFactor {
        /// H, n × n.
        h: DMatrixView<'a, f64>,
        /// J with J Jᵀ = H⁻¹, n × n.
        j: DMatrixView<'a, f64>,
    },
}

impl<'a> Hessian<'a> {
    /// The matrix that is factorized, and whether it is a factor (`None` for
    /// [`Hessian::InverseFactor`], where nothing is).
    fn entries(&self) -> Option<(DMatrixView<'a, f64>, bool)> {
        match *self {
            Hessian::Matrix(h) => Some((h, false)),
            Hessian::Factor(f) => Some((f, true)),
            Hessian::InverseFactor { .. } => None,
        }
    }
}

/// A QP `min ½ zᵀHz + gᵀz  s.t.  l ≤ A z ≤ u,  zl ≤ z ≤ zu` (paper eq. 18–19).
#[derive(Clone, Copy, Debug)]
pub struct QpProblem<'a> {
    /// H (or a factor of it), n × n.
    pub hessian: Hessian<'a>,
    /// Linear term g (length n).
    pub g: &'a [f64],
    /// Constraint matrix A, m × n; m may be 0.
    pub a: DMatrixView<'a, f64>,
    /// Lower bounds of the rows (length m); `-∞` allowed; `lᵢ = uᵢ` is an equality.
    pub l: &'a [f64],
    /// Upper bounds of the rows (length m); `+∞` allowed.
    pub u: &'a [f64],
    /// Lower simple bounds on z (length n); `-∞` allowed; `zlⱼ = zuⱼ` fixes `zⱼ`.
    pub zl: &'a [f64],
    /// Upper simple bounds on z (length n); `+∞` allowed.
    pub zu: &'a [f64],
    /// Where A may be non-zero, if known: then only those entries are read (for a large,
    /// sparse A given densely, reading it whole is what costs).
    pub a_pattern: Option<ColumnPattern<'a>>,
}

/// The rows where each column of A may be non-zero: a promise that the entries outside
/// are zero, which lets the solver skip reading them (checked for shape only;
/// [`QpProblem::kkt_residuals`] reads A whole).
#[derive(Clone, Copy, Debug)]
pub struct ColumnPattern<'a> {
    /// Column j's row ranges are `ranges[ptr[j]..ptr[j + 1]]` (length n + 1, from 0).
    pub ptr: &'a [usize],
    /// Row ranges `(start, end)`, end exclusive, non-empty, ascending and disjoint within a
    /// column, within `0..m`.
    pub ranges: &'a [(usize, usize)],
}

/// Solver settings.
#[derive(Clone, Debug)]
pub struct QpSettings {
    /// Maximum number of dual iterations (each adds or drops one constraint).
    /// `0` (default) means automatic: `10 (n + m) + 100`.
    pub max_iterations: usize,
    /// A row is violated when `(lᵢ − aᵢᵀz)/‖aᵢ‖` or `(aᵢᵀz − uᵢ)/‖aᵢ‖` exceeds this; a bound
    /// when `zlⱼ − zⱼ` or `zⱼ − zuⱼ` does. Default `1e-9`.
    pub primal_tolerance: f64,
    /// A constraint is linearly dependent on the working set when the part of `Jᵀn` outside
    /// the working set has a norm below this times `‖Jᵀn‖`. Default `1e-10`.
    pub dependency_tolerance: f64,
    /// Multipliers of a warm-start working set below `-dual_tolerance` are dropped.
    /// Default `1e-12`.
    pub dual_tolerance: f64,
    /// Solve the elastic problem to diagnose infeasibility (`I_l`, `I_u`, `F`). Default true.
    pub diagnose_infeasibility: bool,
    /// Give elastic slacks first only to the rows of the infeasibility certificate, adding
    /// rows round by round while the elastic problem stays infeasible (see
    /// [`QpSolver::solve`]); `false` gives every row a slack at once. Default true.
    pub lazy_elastic: bool,
    /// Regularization ρ of the elastic problem. Default `1e-6`.
    pub elastic_regularization: f64,
    /// Violation threshold (times `max(1, ‖aᵢ‖)`) above which a row is declared infeasible
    /// in the diagnosis. Default `1e-6`.
    pub elastic_tolerance: f64,
    /// Relative tolerance of the symmetry check of [`Hessian::Matrix`]. Default `1e-10`.
    pub symmetry_tolerance: f64,
    /// Largest scaled primal residual ([`QpSolution::primal_residual`]) of a solution
    /// returned as [`QpStatus::Optimal`]. Default `1e-6`.
    pub verify_primal_tolerance: f64,
    /// Largest scaled dual residual ([`QpSolution::dual_residual`]) of a solution returned
    /// as [`QpStatus::Optimal`]. Default `1e-6`.
    pub verify_dual_tolerance: f64,
    /// ε of the proximal-point iterations used when [`Hessian::Matrix`] is only positive
    /// semidefinite, relative to the largest diagonal entry of H (or to 1 if that is
    /// smaller): the subproblems have the Hessian `H + εI`. It is also the convexity
    /// tolerance: a Hessian for which `H + εI` has no Cholesky factorization is refused
    /// ([`QpError::NotConvex`]). Default `1e-6`.
    pub proximal_regularization: f64,
    /// Limit of proximal-point outer iterations; `0` (default) means automatic: `1000`.
    pub max_proximal_iterations: usize,
}

impl Default for QpSettings {
    fn default() -> Self {
        Self {
            max_iterations: 0,
            primal_tolerance: 1e-9,
            dependency_tolerance: 1e-10,
            dual_tolerance: 1e-12,
            diagnose_infeasibility: true,
            lazy_elastic: true,
            elastic_regularization: 1e-6,
            elastic_tolerance: 1e-6,
            symmetry_tolerance: 1e-10,
            verify_primal_tolerance: 1e-6,
            verify_dual_tolerance: 1e-6,
            proximal_regularization: 1e-6,
            max_proximal_iterations: 0,
        }
    }
}

/// How a solve ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum QpStatus {
    /// KKT point found and verified: [`QpSolution::primal_residual`] and
    /// [`QpSolution::dual_residual`] are within [`QpSettings::verify_primal_tolerance`] and
    /// [`QpSettings::verify_dual_tolerance`].
    Optimal,
    /// No z satisfies the constraints; see [`QpSolution::infeasibility`].
    Infeasible,
    /// The objective is unbounded below on the constraints (positive semidefinite H only):
    /// [`QpSolution::unbounded_direction`] is a direction of zero curvature and decreasing
    /// cost along which every constraint stays satisfied.
    Unbounded,
    /// The iteration limit was reached; z is the last (dual feasible, primal infeasible) iterate.
    MaxIterations,
    /// Non-finite numbers appeared, the infeasibility certificate was not confirmed by the
    /// elastic phase (the QP is infeasible by less than the elastic tolerance), or the
    /// solution found failed the verification even after refinement and a fresh
    /// factorization; z is then the best point found (smallest residuals).
    NumericalFailure,
}

/// Which side of a constraint is active.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum ActiveBound {
    /// Not in the working set.
    #[default]
    Inactive,
    /// The lower bound is active (multiplier ≤ 0).
    Lower,
    /// The upper bound is active (multiplier ≥ 0).
    Upper,
    /// An equality (`l = u`) in the working set (multiplier of any sign).
    Equality,
}

/// A working set: one entry per row and per simple bound. Used as the output of a solve and
/// as a warm start of the next one.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ActiveSet {
    /// Rows (length m).
    pub rows: Vec<ActiveBound>,
    /// Simple bounds (length n).
    pub bounds: Vec<ActiveBound>,
}

/// Infeasibility diagnosis (sets `I_l`, `I_u`, `F` of paper Sec. III-C).
#[derive(Clone, Debug, Default)]
pub struct Infeasibility {
    /// `I_l`: rows whose lower bound cannot be met together with the rest.
    pub lower: Vec<usize>,
    /// `I_u`: rows whose upper bound cannot be met.
    pub upper: Vec<usize>,
    /// `F`: the other rows.
    pub feasible: Vec<usize>,
    /// The elastic-phase point (the bounds `zl ≤ z ≤ zu` always hold there).
    pub z: Vec<f64>,
    /// The elastic phase's final working set, in the problem's rows and bounds (a row is
    /// listed on the side its elastic row is active; relaxed rows are in `lower`/`upper`).
    /// With the sets, a warm start for the next diagnosis of a similar problem
    /// ([`QpSolver::set_diagnosis_warm_start`]).
    pub active_set: ActiveSet,
}

/// Result of a solve.
#[derive(Clone, Debug)]
pub struct QpSolution {
    /// How the solve ended.
    pub status: QpStatus,
    /// Primal solution (the elastic point when infeasible).
    pub z: Vec<f64>,
    /// `½ zᵀHz + gᵀz` at `z`.
    pub objective: f64,
    /// λ (m): KKT is H z + g + Aᵀλ + μ = 0 with λ_i ≥ 0 where the upper bound u_i is active,
    /// λ_i ≤ 0 where the lower bound l_i is active (λ = λ₊ − λ₋ of paper eq. 13), 0 if inactive.
    /// All zero when infeasible.
    pub row_multipliers: Vec<f64>,
    /// μ (n), same sign convention for the simple bounds.
    pub bound_multipliers: Vec<f64>,
    /// Final working set (when infeasible: the working set when infeasibility was detected).
    pub active_set: ActiveSet,
    /// Dual iterations (additions and deletions), the elastic phase included.
    pub iterations: usize,
    /// Some when status == Infeasible.
    pub infeasibility: Option<Infeasibility>,
    /// Largest violation of a constraint at `z`, or distance of an active constraint from
    /// its bound, each divided by the Euclidean norm of its row of A (bounds: unscaled).
    /// NaN when infeasible.
    pub primal_residual: f64,
    /// `‖H z + g + Aᵀλ + μ‖∞ / (1 + max(‖H z‖∞, ‖g‖∞, ‖Aᵀλ + μ‖∞))`, or a multiplier of
    /// the wrong sign on the same scale if larger. NaN when infeasible.
    pub dual_residual: f64,
    /// Proximal-point outer iterations (0 when H is positive definite).
    pub proximal_iterations: usize,
    /// When unbounded, the direction of unbounded descent (‖·‖∞ = 1); empty otherwise.
    pub unbounded_direction: Vec<f64>,
}

impl Default for QpSolution {
    fn default() -> Self {
        Self {
            status: QpStatus::NumericalFailure,
            z: Vec::new(),
            objective: f64::NAN,
            row_multipliers: Vec::new(),
            bound_multipliers: Vec::new(),
            active_set: ActiveSet::default(),
            iterations: 0,
            infeasibility: None,
            primal_residual: f64::NAN,
            dual_residual: f64::NAN,
            proximal_iterations: 0,
            unbounded_direction: Vec::new(),
        }
    }
}

/// Errors on bad input (the solver never panics on user data).
#[derive(Debug, thiserror::Error)]
pub enum QpError {
    /// A [`ColumnPattern`] is malformed.
    #[error("constraint matrix pattern, column {column}: {reason}")]
    BadPattern {
        /// The column where it was found.
        column: usize,
        /// What is wrong.
        reason: &'static str,
    },
    /// A vector or matrix has the wrong size.
    #[error("{what}: expected size {expected}, got {got}")]
    BadSize {
        /// Which input.
        what: &'static str,
        /// Expected size.
        expected: usize,
        /// Actual size.
        got: usize,
    },
    /// NaN (or an infinity where none is allowed) in a vector.
    #[error("{what}[{index}] is not finite (or is an infinity not allowed there)")]
    NotFinite {
        /// Which input.
        what: &'static str,
        /// Index of the offending entry.
        index: usize,
    },
    /// NaN or infinity in a matrix.
    #[error("{what}[{row}, {col}] is not finite")]
    NotFiniteEntry {
        /// Which matrix.
        what: &'static str,
        /// Row of the offending entry.
        row: usize,
        /// Column of the offending entry.
        col: usize,
    },
    /// H is not (numerically) positive definite, or the factor F is singular.
    #[error("{what} is not positive definite (pivot {index} = {pivot:e})")]
    NotPositiveDefinite {
        /// `"hessian"` or `"hessian factor"`.
        what: &'static str,
        /// Index of the failing pivot.
        index: usize,
        /// Its value (a squared pivot of Cholesky, or a diagonal entry of the QR factor).
        pivot: f64,
    },
    /// H given as a matrix is not positive semidefinite: `H + εI` (ε of
    /// [`QpSettings::proximal_regularization`]) has no Cholesky factorization.
    #[error("hessian is not positive semidefinite: H + {eps:e} I has Cholesky pivot {index} = {pivot:e}")]
    NotConvex {
        /// The ε added to the diagonal.
        eps: f64,
        /// Index of the failing pivot.
        index: usize,
        /// Its value (a squared pivot).
        pivot: f64,
    },
    /// H given as a matrix is not symmetric.
    #[error("hessian is not symmetric: H[{row}, {col}] = {value:e} but H[{col}, {row}] = {transposed:e}")]
    NotSymmetric {
        /// Row of the entry.
        row: usize,
        /// Column of the entry.
        col: usize,
        /// `H[row, col]`.
        value: f64,
        /// `H[col, row]`.
        transposed: f64,
    },
    /// A lower bound exceeds its upper bound (`l > u` or `zl > zu`).
    #[error("{what}[{index}]: lower bound {lower} > upper bound {upper}")]
    InconsistentBounds {
        /// `"row bounds"` or `"simple bounds"`.
        what: &'static str,
        /// Index of the row or variable.
        index: usize,
        /// Lower bound.
        lower: f64,
        /// Upper bound.
        upper: f64,
    },
    /// A setting is out of range.
    #[error("setting {what} = {value} is out of range")]
    BadSettings {
        /// Name of the setting.
        what: &'static str,
        /// Its value.
        value: f64,
    },
}

/// KKT residuals of a candidate solution (all non-negative; zero at an exact solution).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct KktResiduals {
    /// `‖H z + g + Aᵀλ + μ‖∞`.
    pub stationarity: f64,
    /// Largest violation of `l ≤ A z ≤ u` and `zl ≤ z ≤ zu`.
    pub primal: f64,
    /// Largest multiplier of the wrong sign (e.g. `λᵢ > 0` at a row with `uᵢ = +∞`).
    pub dual: f64,
    /// Largest `|λᵢ| · distance to the bound the sign of λᵢ refers to` (same for μ).
    pub complementarity: f64,
}

impl KktResiduals {
    /// The largest of the four residuals.
    pub fn max(&self) -> f64 {
        self.stationarity
            .max(self.primal)
            .max(self.dual)
            .max(self.complementarity)
    }
}

impl QpProblem<'_> {
    /// Number of variables n.
    pub fn n(&self) -> usize {
        self.g.len()
    }

    /// Number of general rows m.
    pub fn m(&self) -> usize {
        self.a.nrows()
    }

    /// KKT residuals of `(z, λ, μ)` with the sign convention of [`QpSolution`]. The problem
    /// is assumed valid (as checked by [`QpSolver::solve`]); sizes are checked.
    #[allow(clippy::needless_range_loop)]
    pub fn kkt_residuals(
        &self,
        z: &[f64],
        lambda: &[f64],
        mu: &[f64],
    ) -> Result<KktResiduals, QpError> {
        let (n, m) = (self.n(), self.m());
        check_len("z", n, z.len())?;
        check_len("row multipliers", m, lambda.len())?;
        check_len("bound multipliers", n, mu.len())?;
        let mut grad: Vec<f64> = self.g.to_vec();
        match self.hessian {
            Hessian::Matrix(h) | Hessian::InverseFactor { h, .. } => {
                for j in 0..n {
                    for i in 0..n {
                        grad[i] += h[(i, j)] * z[j];
                    }
                }
            }
            Hessian::Factor(f) => {
                let mut ftz = vec![0.0; n];
                for j in 0..n {
                    for i in 0..n {
                        ftz[j] += f[(i, j)] * z[i];
                    }
                }
                for j in 0..n {
                    for i in 0..n {
                        grad[i] += f[(i, j)] * ftz[j];
                    }
                }
            }
        }
        let mut res = KktResiduals::default();
        let side = |value: f64, lo: f64, hi: f64, mult: f64, res: &mut KktResiduals| {
            res.primal = res.primal.max(lo - value).max(value - hi);
            if mult > 0.0 {
                if hi == f64::INFINITY {
                    res.dual = res.dual.max(mult);
                } else {
                    res.complementarity = res.complementarity.max(mult * (hi - value).abs());
                }
            } else if mult < 0.0 {
                if lo == f64::NEG_INFINITY {
                    res.dual = res.dual.max(-mult);
                } else {
                    res.complementarity = res.complementarity.max(-mult * (value - lo).abs());
                }
            }
        };
        for i in 0..m {
            let mut v = 0.0;
            for j in 0..n {
                v += self.a[(i, j)] * z[j];
                grad[j] += self.a[(i, j)] * lambda[i];
            }
            side(v, self.l[i], self.u[i], lambda[i], &mut res);
        }
        for j in 0..n {
            grad[j] += mu[j];
            side(z[j], self.zl[j], self.zu[j], mu[j], &mut res);
        }
        res.stationarity = grad.iter().fold(0.0f64, |acc, v| acc.max(v.abs()));
        Ok(res)
    }
}

fn check_len(what: &'static str, expected: usize, got: usize) -> Result<(), QpError> {
    if expected == got {
        Ok(())
    } else {
        Err(QpError::BadSize {
            what,
            expected,
            got,
        })
    }
}

/// The shape of a [`ColumnPattern`]: O(n + number of ranges).
fn check_pattern(p: &ColumnPattern<'_>, n: usize, m: usize) -> Result<(), QpError> {
    check_len("pattern column pointers", n + 1, p.ptr.len())?;
    let bad = |column: usize, reason: &'static str| Err(QpError::BadPattern { column, reason });
    if p.ptr[0] != 0 || p.ptr[n] != p.ranges.len() {
        return bad(0, "pointers must run from 0 to the number of ranges");
    }
    for j in 0..n {
        let (a, b) = (p.ptr[j], p.ptr[j + 1]);
        if a > b {
            return bad(j, "pointers must not decrease");
        }
        let mut last_end = 0;
        for &(lo, hi) in &p.ranges[a..b] {
            if lo >= hi || hi > m {
                return bad(j, "a range must be non-empty and within the rows");
            }
            if lo < last_end {
                return bad(j, "ranges must be ascending and disjoint");
            }
            last_end = hi;
        }
    }
    Ok(())
}

fn check_bounds(
    what: &'static str,
    names: (&'static str, &'static str),
    lo: &[f64],
    hi: &[f64],
) -> Result<(), QpError> {
    // One branch-free pass (it vectorizes); the offending index is located only on failure.
    let ok = lo.iter().zip(hi).fold(true, |ok, (&l, &u)| {
        ok & !(l.is_nan() || l == f64::INFINITY || u.is_nan() || u == f64::NEG_INFINITY || l > u)
    });
    if ok {
        return Ok(());
    }
    for (i, (&l, &u)) in lo.iter().zip(hi).enumerate() {
        if l.is_nan() || l == f64::INFINITY {
            return Err(QpError::NotFinite {
                what: names.0,
                index: i,
            });
        }
        if u.is_nan() || u == f64::NEG_INFINITY {
            return Err(QpError::NotFinite {
                what: names.1,
                index: i,
            });
        }
        if l > u {
            return Err(QpError::InconsistentBounds {
                what,
                index: i,
                lower: l,
                upper: u,
            });
        }
    }
    Ok(())
}

/// Buffers of the elastic (ℓ₁) phase.
#[derive(Default, Debug)]
struct ElasticWork {
    engine: Engine,
    /// Rows given a slack, in slack order; `slack_of[i]` is row i's slack (or u32::MAX).
    slack_row: Vec<u32>,
    slack_of: Vec<u32>,
    /// Index of row i's first elastic row (or u32::MAX).
    first_row: Vec<u32>,
    /// Certificate rows of the last infeasible run (problem row indices).
    cert: Vec<u32>,
    /// Rows relaxed in the diagnosis warm start, and whether one is used.
    relaxed: Vec<bool>,
    warm: bool,
    src: Vec<u32>,
    idx: Vec<u32>,
    coef: Vec<f64>,
    l: Vec<f64>,
    u: Vec<f64>,
    rnorm_inv: Vec<f64>,
    zl: Vec<f64>,
    zu: Vec<f64>,
    g: Vec<f64>,
    initial: Vec<Act>,
}

impl ElasticWork {
    /// The elastic rows: each row held hard (both sides, equalities first in the working
    /// set) or, with a slack, one row per finite side with the slack's coefficient ±1.
    fn build_rows(&mut self, p: &QpProblem<'_>, rnorm: &[f64], rnorm_inv: &[f64]) {
        let m = p.m();
        let n = p.n();
        for v in [&mut self.src, &mut self.idx] {
            v.clear();
        }
        for v in [
            &mut self.coef,
            &mut self.l,
            &mut self.u,
            &mut self.rnorm_inv,
        ] {
            v.clear();
        }
        self.initial.clear();
        self.first_row.clear();
        self.first_row.resize(m, u32::MAX);
        for i in 0..m {
            let (l, u) = (p.l[i], p.u[i]);
            if l == f64::NEG_INFINITY && u == f64::INFINITY {
                continue;
            }
            let k = self.slack_of[i];
            let iu = i as u32;
            self.first_row[i] = self.src.len() as u32;
            if k == u32::MAX {
                // Held hard: the row itself, both sides (equalities first in, as in the
                // main phase).
                if l == u {
                    self.initial.push(Act {
                        idx: self.src.len() as u32,
                        sign: 1.0,
                        eq: true,
                        b: l,
                    });
                }
                self.src.push(iu);
                self.idx.push(0);
                self.coef.push(0.0);
                self.l.push(l);
                self.u.push(u);
                self.rnorm_inv.push(rnorm_inv[i]);
                continue;
            }
            let rn = 1.0 / (rnorm[i] * rnorm[i] + 1.0).sqrt();
            let sv = n as u32 + k;
            if l > f64::NEG_INFINITY {
                self.src.push(iu);
                self.idx.push(sv);
                self.coef.push(1.0);
                self.l.push(l);
                self.u.push(f64::INFINITY);
                self.rnorm_inv.push(rn);
            }
            if u < f64::INFINITY {
                self.src.push(iu);
                self.idx.push(sv);
                self.coef.push(-1.0);
                self.l.push(f64::NEG_INFINITY);
                self.u.push(u);
                self.rnorm_inv.push(rn);
            }
        }
    }

    /// The bounds of the variables and slacks (slacks ≥ 0), the cost (1 per slack), the
    /// fixed variables and the slacks' bounds in the initial working set.
    fn build_bounds_and_slacks(&mut self, p: &QpProblem<'_>) {
        let n = p.n();
        let ms = self.slack_row.len();
        let ne = n + ms;
        let me = self.src.len();
        self.zl.clear();
        self.zl.extend_from_slice(p.zl);
        self.zl.resize(ne, 0.0);
        self.zu.clear();
        self.zu.extend_from_slice(p.zu);
        self.zu.resize(ne, f64::INFINITY);
        self.g.clear();
        self.g.resize(n, 0.0);
        self.g.resize(ne, 1.0);
        for j in 0..n {
            if p.zl[j] == p.zu[j] {
                self.initial.push(Act {
                    idx: (me + j) as u32,
                    sign: 1.0,
                    eq: true,
                    b: p.zl[j],
                });
            }
        }
        for k in 0..ms {
            if self.warm && self.relaxed[self.slack_row[k] as usize] {
                continue; // relaxed in the warm start: its slack is expected positive
            }
            self.initial.push(Act {
                idx: (me + n + k) as u32,
                sign: 1.0,
                eq: false,
                b: 0.0,
            });
        }
    }

    /// Adds the previous diagnosis's elastic working set `w` to the initial working set.
    fn warm_start_from(&mut self, p: &QpProblem<'_>, w: &ActiveSet) {
        let me = self.src.len();
        // The previous diagnosis's elastic working set.
        for (j, side) in w.bounds.iter().enumerate() {
            let (sign, b) = match side {
                ActiveBound::Lower if p.zl[j] > f64::NEG_INFINITY => (1.0, p.zl[j]),
                ActiveBound::Upper if p.zu[j] < f64::INFINITY => (-1.0, -p.zu[j]),
                _ => continue,
            };
            self.initial.push(Act {
                idx: (me + j) as u32,
                sign,
                eq: false,
                b,
            });
        }
        for (i, side) in w.rows.iter().enumerate() {
            let r = self.first_row[i];
            if r == u32::MAX {
                continue;
            }
            let (l, u) = (p.l[i], p.u[i]);
            let lower = match side {
                ActiveBound::Lower | ActiveBound::Equality if l > f64::NEG_INFINITY => true,
                ActiveBound::Upper if u < f64::INFINITY => false,
                _ => continue,
            };
            let (r, sign, b) = match (self.slack_of[i] == u32::MAX, lower) {
                (_, true) => (r, 1.0, l),
                (true, false) => (r, -1.0, -u),
                (false, false) => (r + u32::from(l > f64::NEG_INFINITY), -1.0, -u),
            };
            self.initial.push(Act {
                idx: r,
                sign,
                eq: false,
                b,
            });
        }
    }
}

/// Dense QP solver with a reusable workspace (grows on size change, allocation-free when
/// sizes repeat).
#[derive(Debug)]
pub struct QpSolver {
    settings: QpSettings,
    solution: QpSolution,
    spare_infeasibility: Option<Infeasibility>,
    engine: Engine,
    elastic: ElasticWork,
    /// Upper triangular U with H = Uᵀ U (column-major).
    ufac: Vec<f64>,
    scratch: Vec<f64>,
    /// The Hessian (or factor) entries `ufac` and `j_initial` were computed from, column by
    /// column, with its form (`Some(true)` for a factor); `None` when nothing is cached.
    /// An SQP solves the same QP matrix again after every rejected step, and the
    /// factorization (O(n³)) is then skipped.
    hessian_seen: Vec<f64>,
    hessian_seen_form: Option<bool>,
    /// J = U⁻¹ as the engine starts from it (the engine updates its copy).
    j_initial: Vec<f64>,
    /// Aᵀ, i.e. the rows of A stored contiguously.
    at: Vec<f64>,
    rnorm: Vec<f64>,
    rnorm_inv: Vec<f64>,
    /// Warm start of the next diagnosis (valid when `diag_warm_set`).
    diag_warm: Infeasibility,
    diag_warm_set: bool,
    /// Whether the rows are used compressed ([`SPARSE_DENSITY`]), and their compression.
    sparse: bool,
    sp_ptr: Vec<u32>,
    sp_col: Vec<u32>,
    sp_val: Vec<f64>,
    /// A compressed by columns first (row index, value; column starts), on the way to the
    /// row compression.
    cs_row: Vec<u32>,
    cs_val: Vec<f64>,
    cs_ptr: Vec<u32>,
    initial: Vec<Act>,
    tmp: Vec<f64>,
    /// ε of the proximal-point iterations of the current solve (0: H positive definite),
    /// and the one the cached factorization was computed with.
    prox_eps: f64,
    hessian_seen_eps: f64,
    prox: ProxWork,
    /// H z for the verification.
    hz: Vec<f64>,
    /// The working set of a refactorization from scratch.
    restart: Vec<Act>,
    /// The iterate with the smallest residuals while the verification fails.
    best: Best,
}

/// How a run of the main phase ended.
#[derive(Clone, Copy, Debug)]
struct Finish {
    status: QpStatus,
    residuals: Residuals,
    iterations: usize,
    outer: usize,
}

/// A copy of the engine's iterate (point, working set, multipliers) and its residuals.
#[derive(Default, Debug)]
struct Best {
    set: bool,
    z: Vec<f64>,
    act: Vec<Act>,
    mult: Vec<f64>,
    residuals: Residuals,
}

impl Best {
    /// Keeps the engine's iterate if it is the first or has smaller residuals (the larger
    /// of the two residuals compared).
    fn keep(&mut self, e: &Engine, r: &Residuals) {
        let worse = |r: &Residuals| r.primal.max(r.dual);
        let better =
            worse(r).partial_cmp(&worse(&self.residuals)) == Some(std::cmp::Ordering::Less);
        if self.set && !better {
            return;
        }
        self.set = true;
        self.z.clone_from(&e.z);
        self.act.clone_from(&e.act);
        self.mult.clone_from(&e.mult);
        self.residuals = *r;
    }

    /// Puts the kept iterate back into the engine (its point, working set, multipliers).
    fn restore(&self, e: &mut Engine) {
        if self.set {
            e.z.clone_from(&self.z);
            e.act.clone_from(&self.act);
            e.mult.clone_from(&self.mult);
        }
    }
}

/// Iterative-refinement steps per factorization when the verification fails.
const REFINEMENT_STEPS: usize = 2;

/// The status of an engine outcome.
fn status_of(o: Outcome) -> QpStatus {
    match o {
        Outcome::Optimal => QpStatus::Optimal,
        Outcome::Infeasible => QpStatus::Infeasible,
        Outcome::MaxIterations => QpStatus::MaxIterations,
        Outcome::NumericalFailure => QpStatus::NumericalFailure,
    }
}

/// `out ← H z` from the data of `hessian` (a factor: through U, `H = Uᵀ U`).
#[inline(always)]
fn hessian_times(
    hessian: Hessian<'_>,
    ufac: &[f64],
    z: &[f64],
    out: &mut Vec<f64>,
    t: &mut Vec<f64>,
) {
    match hessian {
        Hessian::Matrix(h) | Hessian::InverseFactor { h, .. } => proximal::hess_times(h, z, out),
        Hessian::Factor(_) => {
            let n = z.len();
            t.clear();
            t.resize(n, 0.0);
            for j in 0..n {
                linalg::axpy(z[j], &ufac[j * n..j * n + j + 1], &mut t[..j + 1]);
            }
            out.clear();
            out.extend((0..n).map(|j| linalg::dot(&ufac[j * n..j * n + j + 1], &t[..j + 1])));
        }
    }
}

/// Rounds of the lazy elastic phase before every row is given a slack.
const MAX_ELASTIC_ROUNDS: usize = 6;

/// Fraction of non-zero entries of A below which the rows are used compressed.
const SPARSE_DENSITY: f64 = 0.3;

impl Default for QpSolver {
    fn default() -> Self {
        Self::new(QpSettings::default())
    }
}

impl QpSolver {
    /// A solver with the given settings and empty workspace.
    pub fn new(settings: QpSettings) -> Self {
        Self {
            settings,
            solution: QpSolution::default(),
            spare_infeasibility: None,
            engine: Engine::default(),
            elastic: ElasticWork::default(),
            ufac: Vec::new(),
            scratch: Vec::new(),
            hessian_seen: Vec::new(),
            hessian_seen_form: None,
            j_initial: Vec::new(),
            at: Vec::new(),
            rnorm: Vec::new(),
            rnorm_inv: Vec::new(),
            diag_warm: Infeasibility::default(),
            diag_warm_set: false,
            sparse: false,
            sp_ptr: Vec::new(),
            sp_col: Vec::new(),
            sp_val: Vec::new(),
            cs_row: Vec::new(),
            cs_val: Vec::new(),
            cs_ptr: Vec::new(),
            initial: Vec::new(),
            tmp: Vec::new(),
            prox_eps: 0.0,
            hessian_seen_eps: 0.0,
            prox: ProxWork::default(),
            hz: Vec::new(),
            restart: Vec::new(),
            best: Best::default(),
        }
    }

    /// The settings (read-only).
    pub fn settings(&self) -> &QpSettings {
        &self.settings
    }

    /// The settings, to change them between solves.
    pub fn settings_mut(&mut self) -> &mut QpSettings {
        &mut self.settings
    }

    /// Warm-starts the infeasibility diagnosis of the next [`QpSolver::solve`] only (if that
    /// solve is infeasible) from a previous diagnosis of a similar problem, its rows
    /// renumbered to the next problem's: its relaxed rows get slacks from the start and its
    /// elastic working set is the initial one. Entries out of range are ignored; `None`
    /// clears a pending warm start.
    pub fn set_diagnosis_warm_start(&mut self, previous: Option<&Infeasibility>) {
        match previous {
            Some(p) => {
                self.diag_warm.lower.clone_from(&p.lower);
                self.diag_warm.upper.clone_from(&p.upper);
                self.diag_warm
                    .active_set
                    .rows
                    .clone_from(&p.active_set.rows);
                self.diag_warm
                    .active_set
                    .bounds
                    .clone_from(&p.active_set.bounds);
                self.diag_warm_set = true;
            }
            None => self.diag_warm_set = false,
        }
    }

    /// The last solution (also returned by [`QpSolver::solve`]).
    pub fn solution(&self) -> &QpSolution {
        &self.solution
    }

    /// Solves `problem`. `warm_start`: an active set from a previous solve (of the same sizes)
    /// to start from; its constraints are put in the working set (bounds first, then rows,
    /// skipping linearly dependent ones and sides whose bound is infinite), then those with a
    /// negative multiplier are dropped and the dual iterations continue from there.
    pub fn solve(
        &mut self,
        problem: &QpProblem<'_>,
        warm_start: Option<&ActiveSet>,
    ) -> Result<&QpSolution, QpError> {
        let result = self.dispatch(problem, warm_start);
        // A diagnosis warm start serves one solve only.
        self.diag_warm_set = false;
        result?;
        Ok(&self.solution)
    }

    /// Runs [`QpSolver::solve_impl`], compiled for AVX2 + FMA when the CPU has them.
    fn dispatch(
        &mut self,
        problem: &QpProblem<'_>,
        warm_start: Option<&ActiveSet>,
    ) -> Result<(), QpError> {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("fma")
            {
                // SAFETY: the CPU supports AVX2 and FMA (checked just above).
                return unsafe { self.solve_avx2_fma(problem, warm_start) };
            }
        }
        self.solve_impl(problem, warm_start)
    }

    /// [`QpSolver::solve_impl`] compiled with AVX2 and FMA enabled (the kernels, which use
    /// fused multiply-adds, are all inlined into it).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn solve_avx2_fma(
        &mut self,
        problem: &QpProblem<'_>,
        warm_start: Option<&ActiveSet>,
    ) -> Result<(), QpError> {
        self.solve_impl(problem, warm_start)
    }

    /// The solve itself; everything numerical is inlined so that the caller's target
    /// features apply (without FMA hardware, `f64::mul_add` is emulated and slow).
    #[inline(always)]
    fn solve_impl(
        &mut self,
        problem: &QpProblem<'_>,
        warm_start: Option<&ActiveSet>,
    ) -> Result<(), QpError> {
        self.validate(problem, warm_start)?;
        let (n, m) = (problem.n(), problem.m());
        self.store_rows(problem)?;
        self.engine.prepare(n, m);
        self.load_factor(problem)?;
        self.initial_working_set(problem, warm_start);
        let mut proximal = self.prox_eps > 0.0;
        let mut finish = if proximal {
            self.run_proximal(problem)
        } else {
            self.run_direct(problem)
        };
        if !proximal && finish.status == QpStatus::NumericalFailure && self.best.set {
            if let Hessian::Matrix(h) = problem.hessian {
                // An ill-conditioned H whose direct solution fails the verification: the
                // proximal-point iterations on the better conditioned H + εI.
                self.hessian_seen_form = None;
                let eps = self.proximal_eps(h);
                if self.factorize_shifted(h, eps).is_ok() {
                    invert_upper_into(&self.ufac, n, &mut self.engine.j);
                    self.prox_eps = eps;
                    let iterations = finish.iterations;
                    let retry = self.run_proximal(problem);
                    proximal = true;
                    if retry.status == QpStatus::Optimal {
                        finish = Finish {
                            iterations: iterations + retry.iterations,
                            ..retry
                        };
                    } else {
                        self.best.restore(&mut self.engine);
                        finish.iterations += retry.iterations;
                    }
                }
            }
        }
        self.assemble(problem, &finish, proximal)
    }

    /// Puts a factor of H⁻¹ (of (H + εI)⁻¹ for a semidefinite H) into the engine, from
    /// the cache when the Hessian is the last one factorized; sets `prox_eps`.
    #[inline(always)]
    fn load_factor(&mut self, problem: &QpProblem<'_>) -> Result<(), QpError> {
        let n = problem.n();
        self.prox_eps = 0.0;
        if let Hessian::InverseFactor { j, .. } = problem.hessian {
            for c in 0..n {
                self.engine.j[c * n..(c + 1) * n].copy_from_slice(j.column(c).as_slice());
            }
        } else if self.same_hessian_as_cached(problem) {
            self.engine.j.copy_from_slice(&self.j_initial);
            self.prox_eps = self.hessian_seen_eps;
        } else {
            self.hessian_seen_form = None;
            match (self.factorize(problem), problem.hessian) {
                (Ok(()), _) => {}
                (Err(QpError::NotPositiveDefinite { .. }), Hessian::Matrix(h)) => {
                    let eps = self.proximal_eps(h);
                    self.factorize_shifted(h, eps)?;
                    self.prox_eps = eps;
                }
                (Err(e), _) => return Err(e),
            }
            invert_upper_into(&self.ufac, n, &mut self.engine.j);
            self.cache_hessian(problem);
        }
        Ok(())
    }

    /// ε of the proximal-point iterations for H ([`QpSettings::proximal_regularization`]).
    fn proximal_eps(&self, h: DMatrixView<'_, f64>) -> f64 {
        let dmax = (0..h.nrows()).fold(0.0f64, |a, i| a.max(h[(i, i)].abs()));
        self.settings.proximal_regularization * dmax.max(1.0)
    }

    /// `ufac ← U` with `H + εI = Uᵀ U`.
    fn factorize_shifted(&mut self, h: DMatrixView<'_, f64>, eps: f64) -> Result<(), QpError> {
        let n = h.nrows();
        self.ufac.resize(n * n, 0.0);
        self.scratch.resize(n * n, 0.0);
        for j in 0..n {
            self.scratch[j * n..(j + 1) * n].copy_from_slice(h.column(j).as_slice());
            self.scratch[j * n + j] += eps;
        }
        linalg::cholesky_upper(&self.scratch, n, &mut self.ufac)
            .map_err(|(index, pivot)| QpError::NotConvex { eps, index, pivot })
    }

    /// The initial working set: equalities (bounds, then rows), then the warm start.
    #[inline(always)]
    fn initial_working_set(&mut self, problem: &QpProblem<'_>, warm_start: Option<&ActiveSet>) {
        let (n, m) = (problem.n(), problem.m());
        self.initial.clear();
        let (zl, zu, l, u) = (problem.zl, problem.zu, problem.l, problem.u);
        for j in 0..n {
            if zl[j] == zu[j] {
                self.initial.push(Act {
                    idx: (m + j) as u32,
                    sign: 1.0,
                    eq: true,
                    b: zl[j],
                });
            }
        }
        for i in 0..m {
            if l[i] == u[i] {
                self.initial.push(Act {
                    idx: i as u32,
                    sign: 1.0,
                    eq: true,
                    b: l[i],
                });
            }
        }
        if let Some(ws) = warm_start {
            for (j, s) in ws.bounds.iter().enumerate() {
                push_warm(&mut self.initial, (m + j) as u32, *s, zl[j], zu[j]);
            }
            for (i, s) in ws.rows.iter().enumerate() {
                push_warm(&mut self.initial, i as u32, *s, l[i], u[i]);
            }
        }
    }

    /// The dual iterations with the factor of H⁻¹, then the verification of an optimal
    /// iterate: iterative refinement, then a fresh factorization of the final working set,
    /// when it fails. On failure the engine holds the best iterate (`best`).
    #[inline(always)]
    fn run_direct(&mut self, problem: &QpProblem<'_>) -> Finish {
        let (n, m) = (problem.n(), problem.m());
        let tol = self.tol(n, m);
        let data = main_data!(self, problem);
        self.best.set = false;
        let outcome = self.engine.run(&data, &self.initial, &tol);
        let mut finish = Finish {
            status: status_of(outcome),
            residuals: Residuals {
                primal: f64::NAN,
                dual: f64::NAN,
            },
            iterations: self.engine.iterations,
            outer: 0,
        };
        if outcome == Outcome::Infeasible {
            return finish;
        }
        let (vp, vd) = (
            self.settings.verify_primal_tolerance,
            self.settings.verify_dual_tolerance,
        );
        let ok = |r: &Residuals| r.primal <= vp && r.dual <= vd;
        let (h, ufac) = (problem.hessian, &self.ufac[..]);
        hessian_times(h, ufac, &self.engine.z, &mut self.hz, &mut self.tmp);
        finish.residuals = self.engine.residuals(&data, &self.hz);
        if outcome != Outcome::Optimal || ok(&finish.residuals) {
            return finish;
        }
        for attempt in 0..2 {
            self.best.keep(&self.engine, &finish.residuals);
            if attempt == 1 {
                // A fresh factorization of the working set reached.
                self.restart.clear();
                let eqs = self.initial.iter().filter(|a| a.eq);
                self.restart.extend(eqs);
                let acts = self.engine.act.iter().filter(|a| !a.eq);
                self.restart.extend(acts);
                match problem.hessian {
                    Hessian::InverseFactor { j, .. } => {
                        for c in 0..n {
                            let col = j.column(c);
                            self.engine.j[c * n..(c + 1) * n].copy_from_slice(col.as_slice());
                        }
                    }
                    _ => self.engine.j.copy_from_slice(&self.j_initial),
                }
                let outcome = self.engine.run_cold(&data, &self.restart, &tol);
                finish.iterations += self.engine.iterations;
                if outcome != Outcome::Optimal {
                    break;
                }
            }
            for _ in 0..REFINEMENT_STEPS {
                hessian_times(h, ufac, &self.engine.z, &mut self.hz, &mut self.tmp);
                let r = self.engine.residuals(&data, &self.hz);
                self.best.keep(&self.engine, &r);
                if ok(&r) {
                    finish.residuals = r;
                    return finish;
                }
                self.engine.refine(&data, &self.hz);
            }
            hessian_times(h, ufac, &self.engine.z, &mut self.hz, &mut self.tmp);
            let r = self.engine.residuals(&data, &self.hz);
            self.best.keep(&self.engine, &r);
            if ok(&r) {
                finish.residuals = r;
                return finish;
            }
        }
        self.best.restore(&mut self.engine);
        finish.residuals = self.best.residuals;
        finish.status = QpStatus::NumericalFailure;
        finish
    }

    /// The proximal-point outer iterations (H given as a matrix, positive semidefinite).
    #[inline(never)]
    fn run_proximal(&mut self, problem: &QpProblem<'_>) -> Finish {
        let (n, m) = (problem.n(), problem.m());
        let Hessian::Matrix(h) = problem.hessian else {
            return Finish {
                status: QpStatus::NumericalFailure,
                residuals: Residuals::default(),
                iterations: 0,
                outer: 0,
            };
        };
        let s = &self.settings;
        let tol = Tol {
            max_iterations: if s.max_iterations == 0 {
                100 * (n + m) + 1000
            } else {
                s.max_iterations
            },
            ..self.tol(n, m)
        };
        let lim = ProxLimits {
            eps: self.prox_eps,
            max_outer: if s.max_proximal_iterations == 0 {
                1000
            } else {
                s.max_proximal_iterations
            },
            primal: s.verify_primal_tolerance,
            dual: s.verify_dual_tolerance,
        };
        let data = main_data!(self, problem);
        let initial = &self.initial;
        let out = proximal::run(
            &mut self.engine,
            &data,
            h,
            initial,
            &tol,
            &lim,
            &mut self.prox,
        );
        Finish {
            status: match out {
                ProxOutcome::Optimal => QpStatus::Optimal,
                ProxOutcome::Infeasible => QpStatus::Infeasible,
                ProxOutcome::Unbounded => QpStatus::Unbounded,
                ProxOutcome::MaxIterations => QpStatus::MaxIterations,
                ProxOutcome::NumericalFailure => QpStatus::NumericalFailure,
            },
            residuals: self.prox.residuals,
            iterations: self.prox.inner,
            outer: self.prox.outer,
        }
    }

    /// Fills the solution from the engine's final iterate.
    #[inline(always)]
    fn assemble(
        &mut self,
        problem: &QpProblem<'_>,
        finish: &Finish,
        proximal: bool,
    ) -> Result<(), QpError> {
        let (n, m) = (problem.n(), problem.m());
        if let Some(inf) = self.solution.infeasibility.take() {
            self.spare_infeasibility = Some(inf);
        }
        let sol = &mut self.solution;
        sol.iterations = finish.iterations;
        sol.proximal_iterations = finish.outer;
        sol.primal_residual = finish.residuals.primal;
        sol.dual_residual = finish.residuals.dual;
        sol.unbounded_direction.clear();
        if finish.status == QpStatus::Unbounded {
            sol.unbounded_direction.extend_from_slice(&self.prox.ray);
        }
        sol.z.clear();
        sol.z.extend_from_slice(&self.engine.z);
        sol.row_multipliers.clear();
        sol.row_multipliers.resize(m, 0.0);
        sol.bound_multipliers.clear();
        sol.bound_multipliers.resize(n, 0.0);
        sol.active_set.rows.clear();
        sol.active_set.rows.resize(m, ActiveBound::Inactive);
        sol.active_set.bounds.clear();
        sol.active_set.bounds.resize(n, ActiveBound::Inactive);
        for (k, a) in self.engine.act.iter().enumerate() {
            let idx = a.idx as usize;
            let side = if a.eq {
                ActiveBound::Equality
            } else if a.sign > 0.0 {
                ActiveBound::Lower
            } else {
                ActiveBound::Upper
            };
            let mult = -a.sign * self.engine.mult[k];
            if idx < m {
                sol.active_set.rows[idx] = side;
                sol.row_multipliers[idx] = mult;
            } else {
                sol.active_set.bounds[idx - m] = side;
                sol.bound_multipliers[idx - m] = mult;
            }
        }
        sol.status = finish.status;
        if finish.status == QpStatus::Infeasible {
            sol.row_multipliers.iter_mut().for_each(|v| *v = 0.0);
            sol.bound_multipliers.iter_mut().for_each(|v| *v = 0.0);
            sol.primal_residual = f64::NAN;
            sol.dual_residual = f64::NAN;
            if self.settings.diagnose_infeasibility {
                self.diagnose(problem)?;
            }
        }
        let obj = match problem.hessian {
            Hessian::InverseFactor { h, .. } => objective_from_h(h, problem.g, &self.solution.z),
            Hessian::Matrix(h) if proximal => objective_from_h(h, problem.g, &self.solution.z),
            _ => objective(&self.ufac, problem.g, &self.solution.z, &mut self.tmp),
        };
        self.solution.objective = obj;
        Ok(())
    }

    /// Stores the rows of A for the engine, with their norms: compressed when A is sparse
    /// enough ([`SPARSE_DENSITY`]), else contiguously (Aᵀ). Reads A by columns only
    /// (its storage order), twice at most.
    #[inline(always)]
    fn store_rows(&mut self, problem: &QpProblem<'_>) -> Result<(), QpError> {
        let (n, m) = (problem.n(), problem.m());
        self.rnorm.clear();
        self.rnorm.resize(m, 0.0);
        self.rnorm_inv.resize(m, 0.0);
        // One pass over A by columns (its storage order), compressing the non-zeros,
        // branch-free (every entry of a non-zero block is written, the cursor only advances
        // past non-zeros, so a zero's slot is taken by the next entry; one spare slot takes
        // a trailing zero): the branchy scatter it replaced mispredicted on most of the
        // 7%-dense cube-stacking rows. Blocks of zeros (most of them: the non-zeros of a
        // column cluster in the rows of the terms of its variable) are skipped after one
        // vectorized test; the others are checked for finiteness (a zero block is finite).
        // Whether A is sparse enough is known at the end; if not, the dense copy follows.
        let cap = n * m + 1;
        if self.cs_row.len() < cap {
            self.cs_row.resize(cap, 0);
            self.cs_val.resize(cap, 0.0);
        }
        self.cs_ptr.clear();
        let mut e = 0usize;
        const BLOCK: usize = 8;
        let whole = [(0, m)];
        for j in (0..n).filter(|_| m > 0) {
            self.cs_ptr.push(e as u32);
            let col = problem.a.column(j);
            let col = col.as_slice();
            let ranges = match &problem.a_pattern {
                Some(p) => &p.ranges[p.ptr[j]..p.ptr[j + 1]],
                None => &whole[..],
            };
            for &(lo, hi) in ranges {
                for (b, block) in col[lo..hi].chunks(BLOCK).enumerate() {
                    if block.iter().fold(true, |z, v| z & (*v == 0.0)) {
                        continue;
                    }
                    let first = lo + b * BLOCK;
                    if !block.iter().fold(true, |ok, v| ok & v.is_finite()) {
                        let k = block.iter().position(|v| !v.is_finite()).unwrap_or(0);
                        return Err(QpError::NotFiniteEntry {
                            what: "constraint matrix",
                            row: first + k,
                            col: j,
                        });
                    }
                    for (k, v) in block.iter().enumerate() {
                        self.cs_row[e] = (first + k) as u32;
                        self.cs_val[e] = *v;
                        e += usize::from(*v != 0.0);
                    }
                }
            }
        }
        let nnz = e;
        self.sparse = (nnz as f64) < SPARSE_DENSITY * (n * m) as f64;
        if self.sparse {
            self.cs_ptr.push(e as u32);
            debug_assert_eq!(e, nnz);
            // Row counts, their prefix sums, then the scatter into rows, in which sp_ptr[i]
            // walks to the end of row i (and shifts back after); all over the non-zeros only.
            self.sp_ptr.clear();
            self.sp_ptr.resize(m + 1, 0);
            for &i in &self.cs_row[..nnz] {
                self.sp_ptr[i as usize + 1] += 1;
            }
            for i in 0..m {
                self.sp_ptr[i + 1] += self.sp_ptr[i];
            }
            self.sp_col.resize(nnz, 0);
            self.sp_val.resize(nnz, 0.0);
            for j in 0..n {
                let range = self.cs_ptr[j] as usize..self.cs_ptr[j + 1] as usize;
                for (&i, &v) in self.cs_row[range.clone()].iter().zip(&self.cs_val[range]) {
                    let i = i as usize;
                    let e = self.sp_ptr[i] as usize;
                    self.sp_col[e] = j as u32;
                    self.sp_val[e] = v;
                    self.sp_ptr[i] += 1;
                    self.rnorm[i] += v * v;
                }
            }
            for i in (1..=m).rev() {
                self.sp_ptr[i] = self.sp_ptr[i - 1];
            }
            self.sp_ptr[0] = 0;
            self.at.clear();
            for r in self.rnorm.iter_mut() {
                *r = r.sqrt();
            }
        } else if m > 0 {
            self.at.resize(n * m, 0.0);
            for j in 0..n {
                let col = problem.a.column(j);
                match &problem.a_pattern {
                    None => {
                        for (dst, v) in self.at[j..].iter_mut().step_by(n).zip(col.as_slice()) {
                            *dst = *v;
                        }
                    }
                    // Only the pattern is read; the rest of the column is zero.
                    Some(p) => {
                        for i in 0..m {
                            self.at[j + i * n] = 0.0;
                        }
                        for &(lo, hi) in &p.ranges[p.ptr[j]..p.ptr[j + 1]] {
                            for i in lo..hi {
                                self.at[j + i * n] = col[i];
                            }
                        }
                    }
                }
            }
            for (i, r) in self.rnorm.iter_mut().enumerate() {
                *r = linalg::norm2(&self.at[i * n..(i + 1) * n]);
            }
        }
        for (r, inv) in self.rnorm.iter().zip(self.rnorm_inv.iter_mut()) {
            *inv = if *r > 0.0 { 1.0 / r } else { 1.0 };
        }
        Ok(())
    }

    fn tol(&self, n: usize, m: usize) -> Tol {
        let s = &self.settings;
        Tol {
            primal: s.primal_tolerance,
            dependency: s.dependency_tolerance,
            dual: s.dual_tolerance,
            max_iterations: if s.max_iterations == 0 {
                10 * (n + m) + 100
            } else {
                s.max_iterations
            },
        }
    }

    fn validate(&self, p: &QpProblem<'_>, warm: Option<&ActiveSet>) -> Result<(), QpError> {
        let s = &self.settings;
        for (what, v) in [
            ("primal_tolerance", s.primal_tolerance),
            ("dependency_tolerance", s.dependency_tolerance),
            ("dual_tolerance", s.dual_tolerance),
            ("elastic_regularization", s.elastic_regularization),
            ("elastic_tolerance", s.elastic_tolerance),
            ("symmetry_tolerance", s.symmetry_tolerance),
        ] {
            if !(v.is_finite() && v >= 0.0) || (what == "elastic_regularization" && v <= 0.0) {
                return Err(QpError::BadSettings { what, value: v });
            }
        }
        let n = p.n();
        let m = p.m();
        // The matrices given, with their names in errors.
        let given: [Option<(&'static str, DMatrixView<'_, f64>)>; 2] = match p.hessian {
            Hessian::Matrix(h) => [Some(("hessian", h)), None],
            Hessian::Factor(f) => [Some(("hessian factor", f)), None],
            Hessian::InverseFactor { h, j } => {
                [Some(("hessian", h)), Some(("inverse hessian factor", j))]
            }
        };
        for (k, (_, h)) in given.iter().flatten().enumerate() {
            let (rows, cols) = if k == 0 {
                ("hessian rows", "hessian columns")
            } else {
                (
                    "inverse hessian factor rows",
                    "inverse hessian factor columns",
                )
            };
            check_len(rows, n, h.nrows())?;
            check_len(cols, n, h.ncols())?;
        }
        if m > 0 {
            check_len("constraint matrix columns", n, p.a.ncols())?;
        }
        if let Some(pat) = &p.a_pattern {
            check_pattern(pat, n, m)?;
        }
        check_len("l", m, p.l.len())?;
        check_len("u", m, p.u.len())?;
        check_len("zl", n, p.zl.len())?;
        check_len("zu", n, p.zu.len())?;
        if let Some(w) = warm {
            check_len("warm start rows", m, w.rows.len())?;
            check_len("warm start bounds", n, w.bounds.len())?;
        }
        for &(hname, h) in given.iter().flatten() {
            for j in 0..n {
                let col = h.column(j);
                let col = col.as_slice();
                // Branch-free scan of the column (it vectorizes); the offending entry is
                // located only on failure.
                if !col.iter().fold(true, |ok, v| ok & v.is_finite()) {
                    let i = col.iter().position(|v| !v.is_finite()).unwrap_or(0);
                    return Err(QpError::NotFiniteEntry {
                        what: hname,
                        row: i,
                        col: j,
                    });
                }
            }
        }
        // Only a matrix to be factorized is checked for symmetry (its upper triangle is
        // what counts); with an inverse factor H serves only zᵀHz and its diagonal.
        if let Hessian::Matrix(h) = p.hessian {
            let hmax = h.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            let tol = s.symmetry_tolerance * hmax;
            for j in 0..n {
                for i in 0..j {
                    let (a, b) = (h[(i, j)], h[(j, i)]);
                    if (a - b).abs() > tol {
                        return Err(QpError::NotSymmetric {
                            row: i,
                            col: j,
                            value: a,
                            transposed: b,
                        });
                    }
                }
            }
        }
        for (i, v) in p.g.iter().enumerate() {
            if !v.is_finite() {
                return Err(QpError::NotFinite {
                    what: "g",
                    index: i,
                });
            }
        }
        // The entries of A are checked while they are stored (`store_rows`), in one pass.
        check_bounds("row bounds", ("l", "u"), p.l, p.u)?;
        check_bounds("simple bounds", ("zl", "zu"), p.zl, p.zu)?;
        Ok(())
    }

    /// Whether `problem`'s Hessian (or factor) is entry for entry the one `ufac` and
    /// `j_initial` were computed from.
    #[inline(always)]
    fn same_hessian_as_cached(&self, p: &QpProblem<'_>) -> bool {
        let Some((h, form)) = p.hessian.entries() else {
            return false;
        };
        let n = p.n();
        if self.hessian_seen_form != Some(form) || self.hessian_seen.len() != n * n {
            return false;
        }
        (0..n).all(|j| {
            let col = h.column(j);
            // Bitwise, so that a NaN or a signed zero never passes for a cached value.
            col.as_slice()
                .iter()
                .zip(&self.hessian_seen[j * n..(j + 1) * n])
                .all(|(a, b)| a.to_bits() == b.to_bits())
        })
    }

    /// Remembers the Hessian just factorized and the initial J.
    #[inline(always)]
    fn cache_hessian(&mut self, p: &QpProblem<'_>) {
        let Some((h, form)) = p.hessian.entries() else {
            return;
        };
        let n = p.n();
        self.hessian_seen.resize(n * n, 0.0);
        for j in 0..n {
            self.hessian_seen[j * n..(j + 1) * n].copy_from_slice(h.column(j).as_slice());
        }
        self.j_initial.clear();
        self.j_initial.extend_from_slice(&self.engine.j);
        self.hessian_seen_form = Some(form);
        self.hessian_seen_eps = self.prox_eps;
    }

    /// `ufac ← U` with `H = Uᵀ U`.
    #[inline(always)]
    fn factorize(&mut self, p: &QpProblem<'_>) -> Result<(), QpError> {
        let n = p.n();
        self.ufac.resize(n * n, 0.0);
        self.scratch.resize(n * n, 0.0);
        match p.hessian {
            Hessian::Matrix(h) => {
                for j in 0..n {
                    let col = h.column(j);
                    self.scratch[j * n..(j + 1) * n].copy_from_slice(col.as_slice());
                }
                linalg::cholesky_upper(&self.scratch, n, &mut self.ufac).map_err(
                    |(index, pivot)| QpError::NotPositiveDefinite {
                        what: "hessian",
                        index,
                        pivot,
                    },
                )
            }
            Hessian::Factor(f) => {
                // Fᵀ = Q U  ⇒  H = F Fᵀ = Uᵀ U.
                for j in 0..n {
                    let col = f.column(j);
                    for (dst, v) in self.ufac[j..].iter_mut().step_by(n).zip(col.as_slice()) {
                        *dst = *v;
                    }
                }
                // A lower-triangular F (a Cholesky factor, as the SQP passes whenever its
                // Hessian is positive definite) already gives U = Fᵀ: skip the QR.
                let lower = (1..n).all(|j| f.column(j).as_slice()[..j].iter().all(|v| *v == 0.0));
                if lower {
                    let scale = (0..n).fold(0.0f64, |a, k| a.max(self.ufac[k + k * n].abs()));
                    let floor = scale * (n as f64) * f64::EPSILON * 16.0;
                    return match (0..n).find(|&k| {
                        let d = self.ufac[k + k * n];
                        !(d.abs() > floor && d.is_finite())
                    }) {
                        None => Ok(()),
                        Some(index) => Err(QpError::NotPositiveDefinite {
                            what: "hessian factor",
                            index,
                            pivot: self.ufac[index + index * n],
                        }),
                    };
                }
                linalg::qr_upper(&mut self.ufac, n).map_err(|(index, pivot)| {
                    QpError::NotPositiveDefinite {
                        what: "hessian factor",
                        index,
                        pivot,
                    }
                })
            }
            // Nothing to factorize: J is given (see `solve_impl`).
            Hessian::InverseFactor { .. } => Ok(()),
        }
    }

    /// Builds and runs the elastic problem with slacks on `elastic.slack_row` (the other
    /// rows with a finite side held hard).
    #[inline(always)]
    fn run_elastic(&mut self, p: &QpProblem<'_>) -> Outcome {
        let (n, m) = (p.n(), p.m());
        let base_tol = self.tol(n, m);
        let e = &mut self.elastic;
        e.build_rows(p, &self.rnorm, &self.rnorm_inv);
        e.build_bounds_and_slacks(p);
        if e.warm {
            e.warm_start_from(p, &self.diag_warm.active_set);
        }
        let ne = n + e.slack_row.len();
        let me = e.src.len();
        // J of the elastic Hessian blockdiag(ρ H / h, ρ I): blockdiag(√(h/ρ) J, I/√ρ), where
        // J (any factor with J Jᵀ = H⁻¹) is the main phase's current one.
        let rho = self.settings.elastic_regularization;
        let trace: f64 = match p.hessian {
            Hessian::InverseFactor { h, .. } => (0..n).map(|i| h[(i, i)]).sum(),
            _ => self.ufac.iter().map(|v| v * v).sum(),
        };
        let h = if n > 0 && trace > 0.0 {
            trace / n as f64
        } else {
            1.0
        };
        e.engine.prepare(ne, me);
        e.engine.j.iter_mut().for_each(|v| *v = 0.0);
        let sz = (h / rho).sqrt();
        for k in 0..n {
            for i in 0..n {
                e.engine.j[i + k * ne] = sz * self.engine.j[i + k * n];
            }
        }
        let ss = 1.0 / rho.sqrt();
        for k in n..ne {
            e.engine.j[k + k * ne] = ss;
        }
        let tol = Tol {
            max_iterations: if self.settings.max_iterations == 0 {
                10 * (ne + me) + 100
            } else {
                self.settings.max_iterations
            },
            ..base_tol
        };
        let data = Data {
            n: ne,
            rows: Rows {
                m: me,
                nd: n,
                at: &self.at,
                src: Some(&e.src),
                extra: Some((&e.idx, &e.coef)),
                sparse: self.sparse.then(|| SparseRows {
                    ptr: &self.sp_ptr,
                    col: &self.sp_col,
                    val: &self.sp_val,
                }),
                rnorm_inv: &e.rnorm_inv,
                l: &e.l,
                u: &e.u,
            },
            zl: &e.zl,
            zu: &e.zu,
            g: &e.g,
        };
        e.engine.run(&data, &e.initial, &tol)
    }

    /// Elastic (ℓ₁) phase: fills `solution.infeasibility` (or downgrades the status).
    ///
    /// With [`QpSettings::lazy_elastic`], slacks are given first only to the rows of the
    /// infeasibility certificate of the failed solve (the rows that prove it infeasible),
    /// the others held hard; if that elastic problem is itself infeasible, the rows of its
    /// own certificate get slacks too, and so on (a few rounds, then every row). Each round
    /// is a QP of size n + |slacks| instead of n + (all rows).
    #[inline(always)]
    fn diagnose(&mut self, p: &QpProblem<'_>) -> Result<(), QpError> {
        let (n, m) = (p.n(), p.m());
        let finite = |i: usize| p.l[i] > f64::NEG_INFINITY || p.u[i] < f64::INFINITY;
        let all = (0..m).filter(|&i| finite(i)).count();
        let e = &mut self.elastic;
        e.slack_of.clear();
        e.slack_of.resize(m, u32::MAX);
        e.slack_row.clear();
        e.cert.clear();
        e.relaxed.clear();
        e.relaxed.resize(m, false);
        let warm = self.diag_warm_set
            && self.diag_warm.active_set.rows.len() == m
            && self.diag_warm.active_set.bounds.len() == n;
        e.warm = warm;
        if warm {
            // The previously relaxed rows get slacks from the start.
            for &i in self.diag_warm.lower.iter().chain(&self.diag_warm.upper) {
                if i < m {
                    e.relaxed[i] = true;
                    e.cert.push(i as u32);
                }
            }
        }
        if self.settings.lazy_elastic {
            self.engine.certificate_rows(&mut e.cert);
        }
        let mut full = !self.settings.lazy_elastic;
        // The last round (full, cold) is the retry of a failed warm-started full round.
        for round in 0..MAX_ELASTIC_ROUNDS + 2 {
            let e = &mut self.elastic;
            if round >= MAX_ELASTIC_ROUNDS {
                full = true;
            }
            if full {
                for i in 0..m {
                    if finite(i) && e.slack_of[i] == u32::MAX {
                        e.slack_of[i] = e.slack_row.len() as u32;
                        e.slack_row.push(i as u32);
                    }
                }
            } else {
                let mut grew = false;
                for &i in &e.cert {
                    let iu = i as usize;
                    if finite(iu) && e.slack_of[iu] == u32::MAX {
                        e.slack_of[iu] = e.slack_row.len() as u32;
                        e.slack_row.push(i);
                        grew = true;
                    }
                }
                if !grew || e.slack_row.len() == all {
                    full = true;
                    continue;
                }
            }
            let outcome = self.run_elastic(p);
            self.solution.iterations += self.elastic.engine.iterations;
            match outcome {
                Outcome::Optimal => break,
                Outcome::Infeasible if !full => {
                    // Map the elastic certificate back to the problem's rows.
                    let e = &mut self.elastic;
                    let mut cert = std::mem::take(&mut e.cert);
                    cert.clear();
                    e.engine.certificate_rows(&mut cert);
                    for c in cert.iter_mut() {
                        *c = e.src[*c as usize];
                    }
                    e.cert = cert;
                }
                _ if self.elastic.warm => {
                    // A warm start that leads nowhere: retry cold, with every row.
                    self.elastic.warm = false;
                    full = true;
                }
                _ if !full => full = true,
                _ => {
                    // Even the fully elastic problem failed: keep its last point.
                    break;
                }
            }
        }
        let e = &mut self.elastic;
        let ze = &e.engine.z[..n];

        let mut inf = self.spare_infeasibility.take().unwrap_or_default();
        let rows = SparseRows {
            ptr: &self.sp_ptr,
            col: &self.sp_col,
            val: &self.sp_val,
        };
        let classify = |threshold: f64, inf: &mut Infeasibility| {
            inf.lower.clear();
            inf.upper.clear();
            inf.feasible.clear();
            for i in 0..m {
                let v = stored_row_value(self.sparse, rows, &self.at, i, ze);
                let t = threshold * self.rnorm[i].max(1.0);
                if p.l[i] - v > t {
                    inf.lower.push(i);
                } else if v - p.u[i] > t {
                    inf.upper.push(i);
                } else {
                    inf.feasible.push(i);
                }
            }
            !(inf.lower.is_empty() && inf.upper.is_empty())
        };
        let found = classify(self.settings.elastic_tolerance, &mut inf)
            || classify(10.0 * self.settings.primal_tolerance, &mut inf);
        inf.z.clear();
        inf.z.extend_from_slice(ze);
        {
            let me = e.src.len();
            let set = &mut inf.active_set;
            set.rows.clear();
            set.rows.resize(m, ActiveBound::Inactive);
            set.bounds.clear();
            set.bounds.resize(n, ActiveBound::Inactive);
            for a in &e.engine.act {
                let idx = a.idx as usize;
                let side = if a.sign > 0.0 {
                    ActiveBound::Lower
                } else {
                    ActiveBound::Upper
                };
                if idx < me {
                    set.rows[e.src[idx] as usize] = side;
                } else if idx < me + n {
                    set.bounds[idx - me] = side;
                }
            }
        }
        self.solution.z.clear();
        self.solution.z.extend_from_slice(ze);
        if found {
            self.solution.infeasibility = Some(inf);
        } else {
            self.spare_infeasibility = Some(inf);
            self.solution.status = QpStatus::NumericalFailure;
        }
        Ok(())
    }
}

/// `aᵢᵀ z` for row `i` of A as stored by [`QpSolver::store_rows`].
#[inline(always)]
fn stored_row_value(sparse: bool, rows: SparseRows<'_>, at: &[f64], i: usize, z: &[f64]) -> f64 {
    if sparse {
        let (c, v) = rows.row(i);
        c.iter().zip(v).map(|(c, v)| v * z[*c as usize]).sum()
    } else {
        let n = z.len();
        linalg::dot(&at[i * n..(i + 1) * n], z)
    }
}

fn push_warm(list: &mut Vec<Act>, idx: u32, side: ActiveBound, lo: f64, hi: f64) {
    if lo == hi {
        return; // already in as an equality
    }
    match side {
        ActiveBound::Lower if lo > f64::NEG_INFINITY => list.push(Act {
            idx,
            sign: 1.0,
            eq: false,
            b: lo,
        }),
        ActiveBound::Upper if hi < f64::INFINITY => list.push(Act {
            idx,
            sign: -1.0,
            eq: false,
            b: -hi,
        }),
        _ => {}
    }
}

#[inline(always)]
fn invert_upper_into(u: &[f64], n: usize, j: &mut [f64]) {
    linalg::invert_upper(u, n, j);
}

/// `½ ‖U z‖² + gᵀ z`.
#[inline(always)]
fn objective_from_h(h: DMatrixView<'_, f64>, g: &[f64], z: &[f64]) -> f64 {
    let mut zhz = 0.0;
    for (j, zj) in z.iter().enumerate() {
        zhz += zj * linalg::dot(h.column(j).as_slice(), z);
    }
    0.5 * zhz + linalg::dot(g, z)
}

/// `½ zᵀ H z + gᵀ z` with `H = Uᵀ U`.
fn objective(u: &[f64], g: &[f64], z: &[f64], tmp: &mut Vec<f64>) -> f64 {
    let n = z.len();
    tmp.clear();
    tmp.resize(n, 0.0);
    for j in 0..n {
        let (col, t) = (&u[j * n..j * n + j + 1], &mut tmp[..j + 1]);
        linalg::axpy(z[j], col, t);
    }
    0.5 * linalg::dot(tmp, tmp) + linalg::dot(g, z)
}
