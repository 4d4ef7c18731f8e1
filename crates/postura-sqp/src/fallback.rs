//! Solving with fallback settings: a failed solve is run again, from the same initial
//! point, with the next settings of a list (another quasi-Newton update, another
//! restoration Hessian mode...).
//!
//! Why: the failures of the SQP on hard problems (paper Table I) are mostly local: the
//! restoration phase stalls at a local minimum of the constraint violation that depends on
//! the path the iterates took, and the path depends on the Hessian approximation. Another
//! Hessian option started afresh often takes another path to a feasible point. Solves that
//! succeed with the first settings cost nothing more.

use crate::problem::Problem;
use crate::result::{SolveResult, Status};
use crate::settings::SqpSettings;
use crate::solver::SqpSolver;

/// A solver trying a list of settings in turn (the first is the primary), each from the
/// problem's initial point, until one converges.
///
/// The result is that of the first converged attempt, or, when every attempt fails, that
/// of the attempt whose point is best (least largest violation, then least cost). Its
/// counters (`iterations`, `restoration_iterations`, `stats`) add up every attempt made;
/// [`SolveResult::failed_attempts`] lists the statuses of the attempts that failed, in
/// order (when every attempt fails, the returned one's among them).
pub struct FallbackSolver {
    solvers: Vec<SqpSolver>,
}

impl FallbackSolver {
    /// A solver for `attempts` (at least one settings; each is checked when its solve
    /// runs, an invalid one giving [`Status::BadProblem`] naming the field).
    pub fn new(attempts: Vec<SqpSettings>) -> Result<Self, NoSettings> {
        if attempts.is_empty() {
            return Err(NoSettings);
        }
        Ok(Self {
            solvers: attempts.into_iter().map(SqpSolver::new).collect(),
        })
    }

    /// The settings of each attempt, the primary first.
    pub fn settings(&self) -> impl Iterator<Item = &SqpSettings> {
        self.solvers.iter().map(|s| s.settings())
    }

    /// Number of settings (attempts at most per solve).
    pub fn len(&self) -> usize {
        self.solvers.len()
    }

    /// Always false: there is at least one settings.
    pub fn is_empty(&self) -> bool {
        self.solvers.is_empty()
    }

    /// Mutable settings of attempt `k` (take effect at the next solve).
    pub fn settings_mut(&mut self, k: usize) -> Option<&mut SqpSettings> {
        self.solvers.get_mut(k).map(|s| s.settings_mut())
    }

    /// Solves `problem` from its initial point, falling back to the next settings while
    /// the status is a failure other than [`Status::BadProblem`] (which no other settings
    /// can fix).
    pub fn solve(&mut self, problem: &mut Problem) -> SolveResult {
        let mut best: Option<SolveResult> = None;
        let mut failed = Vec::new();
        let mut total = Totals::default();
        for solver in &mut self.solvers {
            let r = solver.solve(problem);
            total.add(&r);
            if r.status.is_converged() || r.status == Status::BadProblem {
                return total.finish(r, failed);
            }
            failed.push(r.status);
            best = Some(match best {
                Some(b) if !better(&r, &b) => b,
                _ => r,
            });
        }
        let r = best.expect("at least one attempt");
        total.finish(r, failed)
    }
}

/// [`FallbackSolver::new`] was given an empty list.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("a fallback solver needs at least one settings")]
pub struct NoSettings;

/// Whether failed result `a` has a better point than `b`: smaller largest violation
/// (NaN counts as worst), then smaller cost.
fn better(a: &SolveResult, b: &SolveResult) -> bool {
    let key = |r: &SolveResult| {
        let v = if r.max_violation.is_nan() {
            f64::INFINITY
        } else {
            r.max_violation
        };
        let c = if r.cost.is_nan() {
            f64::INFINITY
        } else {
            r.cost
        };
        (v, c)
    };
    let (ka, kb) = (key(a), key(b));
    ka.0 < kb.0 || (ka.0 == kb.0 && ka.1 < kb.1)
}

/// Counters summed over attempts.
#[derive(Default)]
struct Totals {
    iterations: usize,
    restoration_iterations: usize,
    stats: crate::result::SolveStats,
}

impl Totals {
    fn add(&mut self, r: &SolveResult) {
        self.iterations += r.iterations;
        self.restoration_iterations += r.restoration_iterations;
        let (t, s) = (&mut self.stats, &r.stats);
        t.qp_solves += s.qp_solves;
        t.qp_time += s.qp_time;
        t.evaluations += s.evaluations;
        t.evaluation_time += s.evaluation_time;
        t.hessian_time += s.hessian_time;
        t.regularization_time += s.regularization_time;
        t.total_time += s.total_time;
    }

    fn finish(self, mut r: SolveResult, failed: Vec<Status>) -> SolveResult {
        r.iterations = self.iterations;
        r.restoration_iterations = self.restoration_iterations;
        r.stats = self.stats;
        r.failed_attempts = failed;
        r
    }
}
