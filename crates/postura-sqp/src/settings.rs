//! Solver settings, with the defaults of the paper where it gives them (Sec. III).

use postura_qp::QpSettings;

/// Quasi-Newton update formula (Sec. III-D); the default is damped BFGS (measurements
/// behind the choice: `docs/solver-history.md`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum HessianUpdate {
    /// Damped BFGS (τ = 1).
    #[default]
    Bfgs,
    /// Damped self-scaled BFGS, τ = min(1, sᵀr / sᵀH̃s) (Nocedal and Yuan).
    SelfScaledBfgs,
    /// Symmetric rank one, skipped when its denominator is too small.
    Sr1,
}

impl HessianUpdate {
    /// All update formulas.
    pub const ALL: [HessianUpdate; 3] = [Self::Bfgs, Self::SelfScaledBfgs, Self::Sr1];
    /// Name used in files and on the command line.
    pub fn as_str(&self) -> &'static str {
        match self {
            Self::Bfgs => "bfgs",
            Self::SelfScaledBfgs => "bfgs-self-scaled",
            Self::Sr1 => "sr1",
        }
    }
    /// Parses [`HessianUpdate::as_str`].
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|h| h.as_str() == s)
    }
}

/// What the quasi-Newton update approximates (Sec. III-D).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum HessianMode {
    /// One approximation of the Hessian of the Lagrangian ("grouped update").
    #[default]
    Grouped,
    /// One approximation per cost term and per constraint row, combined with the
    /// multipliers: ∇²L = ∇²f + Σ λ_i ∇²c_i ("individual update"); each lives on the
    /// tangent coordinates of its function's variables only.
    Individual,
}

impl HessianMode {
    /// Name used in files and on the command line.
    pub fn as_str(&self) -> &'static str {
        match self {
            Self::Grouped => "grouped",
            Self::Individual => "individual",
        }
    }
    /// Parses [`HessianMode::as_str`].
    pub fn parse(s: &str) -> Option<Self> {
        [Self::Grouped, Self::Individual]
            .into_iter()
            .find(|h| h.as_str() == s)
    }
}

/// Settings of [`crate::SqpSolver`]. Every field has a documented default.
#[derive(Clone, Debug)]
pub struct SqpSettings {
    /// Maximum number of main-phase iterations (QP solves), default 500.
    pub max_iterations: usize,
    /// Maximum number of iterations in one restoration phase, default 200.
    pub max_restoration_iterations: usize,
    /// A restoration phase that crawls stops as failed (`restoration_failure`): when φ has
    /// decreased by less than [`SqpSettings::restoration_stall_decrease`] of itself over
    /// the last this many restoration iterations with the same relaxed rows. 0 (the
    /// default) never stops a phase this way.
    pub restoration_stall_window: usize,
    /// How many times one restoration phase probes a stationary point of φ before it
    /// fails: ±0.1 typical step along every tangent coordinate, the best probe that lowers
    /// φ and passes the restoration filter becomes the step (a saddle of the violation,
    /// where the gradient vanishes but a direction of negative curvature lowers φ, which
    /// a quasi-Newton model cannot see). Default 2; 0 never probes.
    pub restoration_saddle_probes: usize,
    /// The fraction of φ that a restoration phase must gain over
    /// [`SqpSettings::restoration_stall_window`] iterations, default 0.1.
    pub restoration_stall_decrease: f64,
    /// τ_P of the KKT test (16): τ_x = τ_P (1 + ‖x‖∞). Default 1e-8.
    pub primal_tolerance: f64,
    /// τ_D of the KKT test (16): τ_λ = τ_D (1 + ‖λ‖∞). Default 1e-6.
    pub dual_tolerance: f64,
    /// Initial trust-region radius ρ (Sec. III-B), default 1. After a rejected step ρ
    /// becomes half of min(ρ, the step's size in trust-region units).
    pub rho_initial: f64,
    /// Minimum radius ρ_min, default 1e-8.
    pub rho_min: f64,
    /// Maximum radius ρ_max, default 2 (the posture generator sets its own:
    /// `postura_posture::PostureSettings::solver_defaults`).
    pub rho_max: f64,
    /// Filter margin γ (Sec. III-B), default 1e-5.
    pub filter_margin: f64,
    /// Sufficient-decrease factor σ for objective-improving steps (Fletcher–Leyffer), default 1e-4.
    pub sufficient_decrease: f64,
    /// Quasi-Newton formula in the main phase, default damped BFGS.
    pub hessian_update: HessianUpdate,
    /// Grouped or individual updates in the main phase, default grouped.
    pub hessian_mode: HessianMode,
    /// Quasi-Newton formula in restoration, default damped BFGS.
    pub restoration_hessian_update: HessianUpdate,
    /// Grouped or individual updates in restoration, default grouped.
    pub restoration_hessian_mode: HessianMode,
    /// μ_min of the Bunch–Kaufman regularization (Sec. III-D) of the main-phase Hessian,
    /// default 1e-6 (relative to the largest absolute eigenvalue estimate, floored at this
    /// value). Larger values clip more of the small curvatures: shorter, more often
    /// accepted steps (the posture generator sets 3e-5).
    pub mu_min: f64,
    /// μ_min of the restoration-phase Hessian (same meaning), default 1e-6. Kept apart from
    /// [`SqpSettings::mu_min`] because the two phases want different floors (a larger one
    /// in restoration costs success on the posture benchmark).
    pub restoration_mu_min: f64,
    /// Scale of the initial Hessian approximation (a multiple of the identity), default 1.
    pub initial_hessian_scale: f64,
    /// Apply the μ_min eigenvalue floor (Sec. III-D) to grouped BFGS and self-scaled BFGS
    /// approximations too, default true. Damped BFGS keeps them positive definite, so
    /// there the floor only conditions them. When false, each such approximation carries
    /// a factor J of its inverse (J Jᵀ = H⁻¹) by product-form updates, O(n²) per
    /// iteration, and the QP starts from J: the O(n³) regularization and the QP's
    /// factorization are skipped. The posture generator keeps the floor, which its
    /// problems need.
    pub regularize_bfgs: bool,
    /// The floor of [`SqpSettings::regularize_bfgs`] applies up to this many tangent
    /// variables; beyond, grouped (self-scaled) BFGS carries its product-form inverse
    /// factor as with `regularize_bfgs` off. The floor's symmetric indefinite
    /// factorization and the QP's Cholesky factorization and triangular inverse are
    /// O(n³) per iteration, and past this size they cost more than the conditioning
    /// they buy (cube stacking, n = 10 … 20 cubes, 195 … 690 tangent variables: the same
    /// iterations and success, about 1.5× faster; docs/benchmarks.md). Default 150;
    /// `usize::MAX` keeps the floor at every size, as the posture generator does.
    pub regularize_bfgs_max_size: usize,
    /// Second-order correction in the main phase (Sec. III-C), default off.
    pub soc_in_main_phase: bool,
    /// Second-order correction in restoration, default on.
    pub soc_in_restoration: bool,
    /// Resume the restoration phase that just ended (same sets I_l, I_u and restoration
    /// Hessian) when the first main step after it is rejected, instead of shrinking the
    /// radius until the main QP is infeasible again and diagnosing it anew (Sec. III-C).
    /// Default off; the posture generator turns it on.
    pub resume_restoration: bool,
    /// After a rejected step, the next accepted step does not enlarge the trust region
    /// even if it reached its boundary (the enlargement waits for a second success).
    /// Default off; the posture generator turns it on.
    pub cautious_growth: bool,
    /// Record a per-iteration log in the result, default true.
    pub record_log: bool,
    /// Keep the iterates in the result ([`crate::SolveResult::iterates`]): x₀ and the
    /// point after every accepted step, to look at the path a solve took. Default false
    /// (a copy of x per accepted step).
    pub record_iterates: bool,
    /// The multiplier magnitude above which the scaling of τ_λ = τ_D (1 + ‖λ‖∞) no longer
    /// certifies (16), default 1e6: when (16) holds with the scaled τ_λ but not with
    /// ‖λ‖∞ capped at this value, the solve ends with
    /// [`crate::Status::ConvergedLargeMultipliers`] instead of `Converged`.
    pub large_multiplier: f64,
    /// Settings of the QP solver.
    pub qp: QpSettings,
}

impl SqpSettings {
    /// Checks the numeric settings: `Err` names the first invalid field and its value
    /// (tolerances, radii, scales and μ_min must be finite and positive, the filter margin
    /// and the sufficient-decrease factor in [0, 1), ρ_min ≤ ρ_initial ≤ ρ_max). The QP's
    /// own settings are checked by the QP solver.
    pub fn check(&self) -> Result<(), String> {
        for (name, v) in [
            ("primal_tolerance", self.primal_tolerance),
            ("dual_tolerance", self.dual_tolerance),
            ("rho_initial", self.rho_initial),
            ("rho_min", self.rho_min),
            ("rho_max", self.rho_max),
            ("mu_min", self.mu_min),
            ("restoration_mu_min", self.restoration_mu_min),
            ("initial_hessian_scale", self.initial_hessian_scale),
            ("large_multiplier", self.large_multiplier),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!(
                    "setting {name} must be finite and positive, got {v}"
                ));
            }
        }
        for (name, v) in [
            ("filter_margin", self.filter_margin),
            ("sufficient_decrease", self.sufficient_decrease),
        ] {
            if !((0.0..1.0).contains(&v)) {
                return Err(format!("setting {name} must be in [0, 1), got {v}"));
            }
        }
        if !(self.rho_min <= self.rho_initial && self.rho_initial <= self.rho_max) {
            return Err(format!(
                "settings need rho_min <= rho_initial <= rho_max, got {} / {} / {}",
                self.rho_min, self.rho_initial, self.rho_max
            ));
        }
        Ok(())
    }

    /// Whether grouped (self-scaled) BFGS gets the μ_min floor on a problem with
    /// `tangent_size` tangent variables: [`SqpSettings::regularize_bfgs`] and at most
    /// [`SqpSettings::regularize_bfgs_max_size`] of them.
    pub fn floors_bfgs(&self, tangent_size: usize) -> bool {
        self.regularize_bfgs && tangent_size <= self.regularize_bfgs_max_size
    }
}

impl Default for SqpSettings {
    fn default() -> Self {
        Self {
            max_iterations: 500,
            max_restoration_iterations: 200,
            restoration_stall_window: 0,
            restoration_saddle_probes: 2,
            restoration_stall_decrease: 0.1,
            primal_tolerance: 1e-8,
            dual_tolerance: 1e-6,
            rho_initial: 1.0,
            rho_min: 1e-8,
            rho_max: 2.0,
            filter_margin: 1e-5,
            sufficient_decrease: 1e-4,
            hessian_update: HessianUpdate::default(),
            hessian_mode: HessianMode::default(),
            restoration_hessian_update: HessianUpdate::default(),
            restoration_hessian_mode: HessianMode::Grouped,
            mu_min: 1e-6,
            restoration_mu_min: 1e-6,
            initial_hessian_scale: 1.0,
            regularize_bfgs: true,
            regularize_bfgs_max_size: 150,
            soc_in_main_phase: false,
            soc_in_restoration: true,
            resume_restoration: false,
            cautious_growth: false,
            record_log: true,
            record_iterates: false,
            large_multiplier: 1e6,
            qp: QpSettings::default(),
        }
    }
}
