//! The posture generator's settings: the SQP settings it solves with, the retries it makes
//! when a solve fails, and the scaling of the contact-force variables.
//!
//! The defaults are the values chosen on the posture benchmark (paper Sec. VI-B protocol,
//! 4 contacts, Talos and G1); `docs/benchmarks.md` gives the measurements behind each.

use postura_sqp::SqpSettings;

/// Settings of the posture generator.
///
/// ```
/// use postura_posture::PostureSettings;
/// let mut s = PostureSettings::default();
/// s.solver.max_iterations = 200;
/// s.fallbacks.clear(); // solve once, no retry
/// ```
#[derive(Debug, Clone)]
pub struct PostureSettings {
    /// The SQP settings of the first attempt ([`PostureSettings::solver_defaults`]).
    pub solver: SqpSettings,
    /// Settings tried in turn, each from the same starting posture, when the previous
    /// attempt fails ([`postura_sqp::FallbackSolver`]); empty: one attempt. The default is
    /// one retry with the same settings and a trust region of
    /// [`PostureSettings::RETRY_TRUST_REGION`] typical steps
    /// ([`PostureSettings::wide_trust_region_retry`]).
    pub fallbacks: Vec<SqpSettings>,
    /// Initial curvature of the contact-force variables in the quasi-Newton approximation
    /// (Sec. III-D), relative to 1 for the base and the joints. The forces enter every
    /// constraint linearly and the cost only through a small regularization, so the
    /// Lagrangian is nearly flat along them (the internal forces between contacts above
    /// all); a unit initial curvature there makes BFGS crawl near the solution. Not applied
    /// when the cost has a torque term, which weighs the forces through Jᵀf.
    pub force_initial_curvature: f64,
    /// How the static equilibrium (6) of a free-floating robot is written.
    pub equilibrium: EquilibriumForm,
}

/// The two formulations of a free-floating robot's static equilibrium (paper eq. 6). Both
/// constrain the same set: the contact wrenches balance the weight.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum EquilibriumForm {
    /// The residual base wrench of the robot layer's inverse statics (Alg. 1–2), the 6
    /// base rows of the torque function.
    InverseStatics,
    /// Newton–Euler on the geometric layer from the contact wrenches
    /// ([`crate::FeatureGraph::equilibrium`]): force and moment about the centre of mass.
    GeometricLayer,
    /// The geometric layer when the robot has no torque limits, the inverse statics when
    /// it has: its base rows then come with the joint torques it computes anyway.
    #[default]
    Auto,
}

impl PostureSettings {
    /// Default of [`SqpSettings::mu_min`] in the main phase: eigenvalues of the Hessian
    /// approximation below this fraction of the largest are raised to it (Sec. III-D).
    /// Larger than the solver's default (1e-6) because posture Lagrangians have many
    /// near-flat directions whose tiny curvatures make long, rejected steps; restoration
    /// keeps the solver's floor.
    pub const MU_MIN: f64 = 3e-5;

    /// Trust-region radius, initial and maximum, in typical steps, of the default retry:
    /// large enough to be no practical limit.
    pub const RETRY_TRUST_REGION: f64 = 1e3;

    /// Default of [`PostureSettings::force_initial_curvature`].
    pub const FORCE_INITIAL_CURVATURE: f64 = 0.005;

    /// The SQP settings the posture generator starts from: the solver's defaults with
    /// - μ_min = [`PostureSettings::MU_MIN`] in the main phase;
    /// - an initial trust-region radius of 2 typical steps and a maximum of 4: from far
    ///   starting postures the restoration and the first main iterations are limited by the
    ///   radius, while a smaller initial radius leaves more first QPs infeasible;
    /// - [`SqpSettings::resume_restoration`] and [`SqpSettings::cautious_growth`]: posture
    ///   problems often leave restoration with a main QP that is feasible only for long
    ///   steps, whose first step is then rejected; resuming the phase saves the diagnosis of
    ///   the next infeasible QP;
    /// - an elastic regularization of 0.1 in the QP's infeasibility diagnosis: the near-LP
    ///   elastic problem otherwise takes hundreds of dual iterations per diagnosis.
    pub fn solver_defaults() -> SqpSettings {
        let mut s = SqpSettings {
            rho_initial: 2.0,
            rho_max: 4.0,
            resume_restoration: true,
            cautious_growth: true,
            mu_min: Self::MU_MIN,
            // The posture benchmark's restoration stalls are minima of the violation, not
            // saddles: probing them rescued 1 of 1 200 G1 problems (4 contacts, n = 1.0,
            // seeds 1–12) and none on Talos, and cost 22% of the time on the G1 seed
            // with the most stalls (docs/benchmarks.md, AMPL `.nl` interface).
            restoration_saddle_probes: 0,
            // The posture problems need the floor (G1 95% → 78% success without it);
            // several robots and objects reach the size where the solver drops it.
            regularize_bfgs_max_size: usize::MAX,
            ..SqpSettings::default()
        };
        s.qp.elastic_regularization = 0.1;
        s
    }

    /// The default retry after a failed solve with `primary`: the same settings with a
    /// trust region of [`PostureSettings::RETRY_TRUST_REGION`] typical steps. Nearly all
    /// failures from far starting postures are restoration stalls at a local minimum of the
    /// constraint violation, where the trust region's path led; restarting with long steps
    /// from the starting posture rescues most of them, restarting from the stall point none.
    pub fn wide_trust_region_retry(primary: &SqpSettings) -> SqpSettings {
        SqpSettings {
            rho_initial: Self::RETRY_TRUST_REGION,
            rho_max: Self::RETRY_TRUST_REGION,
            ..primary.clone()
        }
    }

    /// These settings with `solver` as the first attempt and the default retry derived from
    /// it.
    pub fn with_solver(solver: SqpSettings) -> Self {
        let fallbacks = vec![Self::wide_trust_region_retry(&solver)];
        PostureSettings {
            solver,
            fallbacks,
            force_initial_curvature: Self::FORCE_INITIAL_CURVATURE,
            equilibrium: EquilibriumForm::default(),
        }
    }

    /// Every attempt's settings in order: the first, then the fallbacks.
    pub fn attempts(&self) -> impl Iterator<Item = &SqpSettings> {
        std::iter::once(&self.solver).chain(&self.fallbacks)
    }

    /// Every attempt's settings in order, mutable (e.g. to apply a command-line override
    /// to all of them).
    pub fn attempts_mut(&mut self) -> impl Iterator<Item = &mut SqpSettings> {
        std::iter::once(&mut self.solver).chain(&mut self.fallbacks)
    }
}

impl Default for PostureSettings {
    fn default() -> Self {
        Self::with_solver(Self::solver_defaults())
    }
}
