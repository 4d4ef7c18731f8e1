//! Termination status, result, per-iteration log and statistics.

use std::time::Duration;

/// Why the solver stopped (the failure categories of the paper's Table I, and the rest).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Status {
    /// The KKT conditions (16) hold to the scaled tolerances.
    Converged,
    /// (16) holds to the scaled tolerances τ_λ = τ_D (1 + ‖λ‖∞) only because the
    /// multipliers are huge: with ‖λ‖∞ capped at [`crate::SqpSettings::large_multiplier`]
    /// in τ_λ, the stationarity or complementarity test fails. The point is feasible, but
    /// not certified stationary (typically dependent active constraints); the unscaled
    /// residuals are in [`SolveResult::kkt`].
    ConvergedLargeMultipliers,
    /// Maximum number of iterations reached in the main phase.
    MaxIterations,
    /// Maximum number of iterations reached in a restoration phase.
    MaxRestorationIterations,
    /// A second-order correction QP failed (Sec. III-C).
    SocFailure,
    /// Restoration could not reduce the violation: the problem is locally infeasible.
    RestorationFailure,
    /// The QP solver failed (iteration limit or numerical failure).
    QpFailure,
    /// The trust region shrank below ρ_min without an acceptable step in the main phase.
    SmallTrustRegion,
    /// A cost or constraint function returned NaN or ±∞.
    NonFiniteFunction,
    /// The problem definition is inconsistent (sizes, bounds l > u).
    BadProblem,
}

impl Status {
    /// All statuses, in a fixed order (for tables).
    pub const ALL: [Status; 10] = [
        Self::Converged,
        Self::ConvergedLargeMultipliers,
        Self::MaxIterations,
        Self::MaxRestorationIterations,
        Self::SocFailure,
        Self::RestorationFailure,
        Self::QpFailure,
        Self::SmallTrustRegion,
        Self::NonFiniteFunction,
        Self::BadProblem,
    ];
    /// Snake-case name used in files.
    pub fn as_str(&self) -> &'static str {
        match self {
            Self::Converged => "converged",
            Self::ConvergedLargeMultipliers => "converged_large_multipliers",
            Self::MaxIterations => "max_iterations",
            Self::MaxRestorationIterations => "max_restoration_iterations",
            Self::SocFailure => "soc_failure",
            Self::RestorationFailure => "restoration_failure",
            Self::QpFailure => "qp_failure",
            Self::SmallTrustRegion => "small_trust_region",
            Self::NonFiniteFunction => "non_finite_function",
            Self::BadProblem => "bad_problem",
        }
    }
    /// True when the solver stopped at a point that meets the scaled KKT test (16):
    /// [`Status::Converged`] and [`Status::ConvergedLargeMultipliers`]. The two are told
    /// apart by [`Status::is_certified`] and by their names in every file.
    pub fn is_converged(&self) -> bool {
        matches!(self, Self::Converged | Self::ConvergedLargeMultipliers)
    }

    /// True for [`Status::Converged`] only: (16) holds with multipliers below
    /// [`crate::SqpSettings::large_multiplier`], so the point is a certified KKT point and
    /// not only a feasible one.
    pub fn is_certified(&self) -> bool {
        matches!(self, Self::Converged)
    }
}

impl std::fmt::Display for Status {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The phase an iteration belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    /// Main SQP iteration.
    Main,
    /// Restoration iteration (problem 20–21).
    Restoration,
    /// Second-order correction step.
    Soc,
}

impl Phase {
    /// The phase's name in files: `main`, `restoration` or `soc`.
    pub fn as_str(self) -> &'static str {
        match self {
            Phase::Main => "main",
            Phase::Restoration => "restoration",
            Phase::Soc => "soc",
        }
    }
}

/// One line of the per-iteration log.
#[derive(Clone, Debug)]
pub struct IterationRecord {
    /// Iteration counter (main and restoration iterations share it).
    pub iteration: usize,
    /// Phase.
    pub phase: Phase,
    /// Cost at the current iterate.
    pub cost: f64,
    /// Summed constraint violation v at the current iterate.
    pub violation: f64,
    /// Trust-region radius used.
    pub rho: f64,
    /// ‖z‖∞ of the step.
    pub step_norm: f64,
    /// ‖∇L‖∞ at the current iterate with the QP multipliers.
    pub stationarity: f64,
    /// Status of the QP.
    pub qp_status: postura_qp::QpStatus,
    /// Whether the trial point was accepted.
    pub accepted: bool,
}

impl std::fmt::Display for IterationRecord {
    /// One line: iteration, phase, cost (φ in restoration), violation, radius, step norm,
    /// stationarity, QP status and whether the trial point was accepted.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{:4} {:<11} f={:.6e} v={:.3e} rho={:.2e} |z|={:.2e} stat={:.2e} qp={:?} acc={}",
            self.iteration,
            format!("{:?}", self.phase),
            self.cost,
            self.violation,
            self.rho,
            self.step_norm,
            self.stationarity,
            self.qp_status,
            self.accepted
        )
    }
}

/// A point on the path of a solve ([`SolveResult::iterates`]).
#[derive(Clone, Debug)]
pub struct Iterate {
    /// The iteration that reached it (0 for x₀; main and restoration iterations count
    /// alike, as in the log).
    pub iteration: usize,
    /// The phase of the step that reached it (`Main` for x₀).
    pub phase: Phase,
    /// The point (representation).
    pub x: Vec<f64>,
}

/// Counters and timers per part of the solver.
#[derive(Clone, Debug, Default)]
pub struct SolveStats {
    /// QP solves.
    pub qp_solves: usize,
    /// Time in the QP solver.
    pub qp_time: Duration,
    /// Function evaluations (values + Jacobians).
    pub evaluations: usize,
    /// Time in function evaluations.
    pub evaluation_time: Duration,
    /// Time in quasi-Newton updates (with transports).
    pub hessian_time: Duration,
    /// Time in the Bunch–Kaufman regularization.
    pub regularization_time: Duration,
    /// Total wall time of the solve.
    pub total_time: Duration,
}

/// KKT residuals at the returned point, unscaled (the test (16) compares them with
/// τ_x and τ_λ).
#[derive(Clone, Copy, Debug, Default)]
pub struct KktResiduals {
    /// ‖∇_z L‖∞ (projected on the tangent space).
    pub stationarity: f64,
    /// Largest constraint violation.
    pub primal: f64,
    /// Largest complementarity defect of (16): |λ_i| on a row inactive by more than τ_x,
    /// the wrong-signed part of λ_i on an active row.
    pub complementarity: f64,
    /// ‖λ‖∞, the largest multiplier magnitude (what τ_λ scales with).
    pub max_multiplier: f64,
}

/// The outcome of a solve. On failure `x` is the best point found (least violation,
/// then least cost).
#[derive(Clone, Debug)]
pub struct SolveResult {
    /// Why the solver stopped.
    pub status: Status,
    /// A human-readable explanation (which constraint, which function...).
    pub message: String,
    /// The returned point (representation).
    pub x: Vec<f64>,
    /// Multipliers λ = λ₊ − λ₋ of the constraint rows (sign convention of eq. 13).
    pub multipliers: Vec<f64>,
    /// Cost at `x`.
    pub cost: f64,
    /// Constraint values at `x`.
    pub constraint_values: Vec<f64>,
    /// Largest violation of a constraint row at `x`.
    pub max_violation: f64,
    /// Iterations in total (main + restoration).
    pub iterations: usize,
    /// Of which in restoration.
    pub restoration_iterations: usize,
    /// KKT residuals at `x`.
    pub kkt: KktResiduals,
    /// Per-iteration log (empty unless `record_log`).
    pub log: Vec<IterationRecord>,
    /// The path of the solve (empty unless `record_iterates`): x₀, then the point after
    /// every accepted step, in order. A failed solve returns its best point as `x`, which
    /// is one of these but not necessarily the last.
    pub iterates: Vec<Iterate>,
    /// Counters and timers.
    pub stats: SolveStats,
    /// Statuses of the attempts that failed before this result, in order: empty for a
    /// single solve; filled by [`crate::FallbackSolver`].
    pub failed_attempts: Vec<Status>,
}
