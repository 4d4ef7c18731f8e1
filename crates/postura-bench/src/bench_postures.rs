//! The posture generator's evaluation of the paper (Sec. VI-B, Fig. 9, Table I):
//! feasible multi-contact problems generated from random configurations, solved from
//! starting points increasingly close to a known solution, with every Hessian option.
//!
//! # Problems
//! A candidate is a random configuration `q_rand`: every joint uniform within its limits
//! (continuous joints in [−π, π]), optionally blended halfway with the reference posture
//! (`q_rand ← (q_rand + q_ref)/2`, the paper's "closer to half-sitting" set; `q_ref` is
//! the SRDF's `half_sitting`, else the neutral configuration). Configurations whose
//! collision shapes overlap (closer than [`SELF_COLLISION_MARGIN`]) on a pair that does
//! not already overlap in the reference posture are rejected and drawn again, so that
//! the generating configuration is itself free of self-collision.
//!
//! The base is *levelled*: the base rotation is the smallest rotation taking the mean
//! of the two soles' normals to the vertical, and the base translation puts the soles'
//! midpoint above the origin with the lower sole at height 0. Two feet at the placements
//! of a random configuration are in general not on a common ground (the paper takes
//! them as reached, and so do we); levelling only chooses the world frame in which
//! gravity acts so that it points, on average, into the soles, which makes more
//! candidates statically feasible. Feasibility is decided by the solver, as in the paper.
//!
//! The contacts are at the placements `q_rand` reaches ([`ContactTarget`]):
//! 2 contacts — both soles, fixed (position and orientation), unilateral along the sole
//! normal with a 4-face friction pyramid on each of the 4 corner forces of the sole
//! rectangle; 3 — plus the right gripper, fixed and bilateral with a 6-D wrench;
//! 4 — plus the left gripper. Torque limits (3), joint limits (2), static equilibrium (6)
//! and self-collision (4) are always on. Self-collision uses the posture generator's
//! activation distance ([`postura_posture::RobotSpec::self_collision_activation`]): only
//! the shape pairs closer than it in `q_rand` are constrained (all pairs with
//! `None`), which keeps the QP small; the pair set is part of the problem (exported).
//! The cost is the distance of the joints to the reference posture plus a small
//! regularization of the contact forces ([`CostChoice::Posture`], as in the examples),
//! or nothing ([`CostChoice::None`]: a pure feasibility problem).
//!
//! A candidate is kept when the solver (default settings) converges from `q_rand`; its
//! solution is `q*`. Candidate `i` of seed `s` always draws the same `q_rand` and the same
//! second random configuration `q0` (same sampler), whatever the number of contacts.
//!
//! # Starting points and initial distance
//! Each kept problem is solved from `q0ⁿ = q* ⊕ n·(q0 ⊖ q*)` for each fraction `n`
//! ([`start_configuration`]): joints and base translation linearly (`n·q0 + (1−n)·q*`),
//! base rotation along the SO(3) geodesic `R* exp(n log(R*ᵀR0))`; the contact forces
//! start at the generator's default guess (the weight shared between the feet). The
//! initial distance ([`initial_distance`]) is the paper's `d = ‖q0 − q*‖²` with the base
//! rotation measured by its logarithm: `‖t0 − t*‖² + ‖log(R*ᵀR0)‖² + ‖q0 − q*‖²`
//! (m², rad²), so that `d(q0ⁿ) = n²·d(q0)`.
//!
//! # Hessian options
//! [`HessianVariant`]: a quasi-Newton update (BFGS, self-scaled BFGS, SR1) used in both
//! phases, with grouped updates in the main phase and grouped or individual updates in
//! restoration — the six variants of the paper. A [`HessianOption`] is one variant or a
//! fallback chain of them (`bfgs-self-scaled>sr1:individual`): a failed solve is solved
//! again from the same starting point with the next variant.

use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use postura_manifold::{so3_exp_matrix, so3_log_matrix};
use postura_posture::{
    verify, ConeModel, ContactGeometry, ContactSpec, CostSpec, EquilibriumForm, PostureError,
    PostureProblem, PostureSettings, PostureSolution, PostureSpec, RobotSpec, Support,
    VerifyTolerances, WrenchModel,
};
use postura_robot::{
    load_robot, CollisionModel, CollisionOptions, ConvexShape, Data, Model, RootKind,
};
use postura_sqp::{FallbackSolver, HessianMode, HessianUpdate, SqpSettings, SqpSolver, Status};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashSet};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Self-collision threshold ε of constraint (4), m.
pub const SELF_COLLISION_MARGIN: f64 = 0.005;
/// Default activation distance of the self-collision pairs (m), as in the Talos example.
pub const DEFAULT_ACTIVATION: f64 = 0.3;
/// Draws of a configuration before giving up on finding one free of self-collision.
pub const MAX_SAMPLING_ATTEMPTS: usize = 10_000;
/// The fractions of the paper.
pub const PAPER_FRACTIONS: [f64; 5] = [1.0, 0.8, 0.6, 0.4, 0.2];
/// Format tag of the `--export` file.
pub const EXPORT_FORMAT: &str = "postura-bench-postures/1";

/// Errors of the benchmark; each names the offending item.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// The robot could not be loaded or evaluated.
    #[error("robot '{robot}': {source}")]
    Robot {
        /// The robot as given.
        robot: String,
        /// The robot layer's error.
        #[source]
        source: postura_robot::RobotError,
    },
    /// An option or input value is out of its domain.
    #[error("{field}: {message}")]
    Invalid {
        /// The option or field.
        field: String,
        /// What is wrong.
        message: String,
    },
    /// The posture generator refused a generated problem.
    #[error("problem (candidate {candidate}): {source}")]
    Posture {
        /// Candidate index.
        candidate: usize,
        /// The generator's error.
        #[source]
        source: PostureError,
    },
    /// Setting a starting point was refused.
    #[error("problem (candidate {candidate}), starting point: {source}")]
    Start {
        /// Candidate index.
        candidate: usize,
        /// The SQP problem's error.
        #[source]
        source: postura_sqp::ProblemError,
    },
    /// No configuration free of self-collision was found.
    #[error("candidate {candidate}: no configuration free of self-collision in {attempts} draws")]
    Sampling {
        /// Candidate index.
        candidate: usize,
        /// Draws tried.
        attempts: usize,
    },
    /// Drawing the figure failed.
    #[error("plot {path}: {message}")]
    Plot {
        /// Output file.
        path: String,
        /// What failed.
        message: String,
    },
}

fn invalid(field: impl Into<String>, message: impl Into<String>) -> BenchError {
    BenchError::Invalid {
        field: field.into(),
        message: message.into(),
    }
}

// ---------------------------------------------------------------------------------------
// Robot and end effectors.

/// The links in contact: soles (left, right) and grippers (left, right), with their
/// contact frames (offsets in the link frames, link orientation).
#[derive(Debug, Clone)]
pub struct Effectors {
    /// Left and right sole links.
    pub feet: [String; 2],
    /// Sole centre in the foot link frame.
    pub foot_offset: [f64; 3],
    /// Sole rectangle half extents (x, y) in the contact frame, m.
    pub sole: [f64; 2],
    /// Left and right gripper links.
    pub hands: [String; 2],
    /// Gripper contact point in the hand link frame.
    pub hand_offset: [f64; 3],
}

impl Effectors {
    /// Known humanoids: Talos (`left_sole_link`, grippers with a point 0.1 m down the
    /// fingers), the built-in humanoid (`left_sole`, `left_hand`) and the Unitree G1
    /// (ankle-roll links with the sole offset of `examples/g1_standing.toml`, rubber hands).
    pub fn presets() -> Vec<Effectors> {
        let e =
            |f: [&str; 2], fo: [f64; 3], sole: [f64; 2], h: [&str; 2], ho: [f64; 3]| Effectors {
                feet: f.map(String::from),
                foot_offset: fo,
                sole,
                hands: h.map(String::from),
                hand_offset: ho,
            };
        vec![
            e(
                ["left_sole_link", "right_sole_link"],
                [0.0; 3],
                [0.1, 0.06],
                ["gripper_left_base_link", "gripper_right_base_link"],
                [0.0, 0.0, -0.1],
            ),
            e(
                ["left_sole", "right_sole"],
                [0.0; 3],
                [0.1, 0.05],
                ["left_hand", "right_hand"],
                [0.0; 3],
            ),
            e(
                ["left_ankle_roll_link", "right_ankle_roll_link"],
                [0.035, 0.0, -0.035],
                [0.085, 0.025],
                ["left_rubber_hand", "right_rubber_hand"],
                [0.0; 3],
            ),
        ]
    }
    /// The first preset whose four links all exist in the model.
    pub fn detect(model: &Model) -> Result<Effectors, BenchError> {
        Self::presets()
            .into_iter()
            .find(|e| e.feet.iter().chain(&e.hands).all(|l| model.link_index(l).is_ok()))
            .ok_or_else(|| {
                invalid(
                    "robot",
                    format!(
                        "'{}': no known sole and gripper links (Talos, G1, builtin:humanoid); name them with --feet and --hands",
                        model.name()
                    ),
                )
            })
    }
}

/// A loaded robot with what the benchmark needs: collision model, reference posture,
/// end effectors.
#[derive(Debug, Clone)]
pub struct BenchRobot {
    /// The robot as given (URDF path or `builtin:humanoid`).
    pub source: String,
    /// The SRDF, if any.
    pub srdf: Option<PathBuf>,
    /// The model (free-flyer).
    pub model: Arc<Model>,
    /// Collision shapes (capsules), shared by all problems.
    pub collision: Arc<CollisionModel>,
    /// Reference posture: SRDF `half_sitting`, else the neutral configuration.
    pub reference: Vec<f64>,
    /// `"half_sitting"` or `"neutral"`.
    pub reference_name: String,
    /// End effectors.
    pub effectors: Effectors,
    /// Link indices of the effectors: left foot, right foot, left hand, right hand.
    links: [usize; 4],
    /// Shape pairs already closer than ε in the reference posture.
    structural: HashSet<(usize, usize)>,
}

impl BenchRobot {
    /// Loads a robot (free-flyer) and its collision shapes; `effectors` `None` detects them.
    pub fn load(
        source: &str,
        srdf: Option<&Path>,
        effectors: Option<Effectors>,
    ) -> Result<BenchRobot, BenchError> {
        let err = |e| BenchError::Robot {
            robot: source.to_string(),
            source: e,
        };
        let model = load_robot(source, srdf, RootKind::FreeFlyer).map_err(err)?;
        let model = Arc::new(model);
        let effectors = match effectors {
            Some(e) => e,
            None => Effectors::detect(&model)?,
        };
        let mut links = [0; 4];
        for (k, name) in effectors.feet.iter().chain(&effectors.hands).enumerate() {
            links[k] = model.link_index(name).map_err(err)?;
        }
        for (f, s) in [("sole", effectors.sole)] {
            if !s.iter().all(|v| v.is_finite() && *v > 0.0) {
                return Err(invalid(f, format!("half extents must be > 0, got {s:?}")));
            }
        }
        // A mesh that cannot be used is an error: the benchmark's self-collision rows
        // must not shrink silently.
        let collision = CollisionModel::build(&model, CollisionOptions::default()).map_err(err)?;
        let (reference, reference_name) = match model.reference_posture("half_sitting") {
            Some(x) => (x.to_vec(), "half_sitting".to_string()),
            None => (model.neutral_configuration(), "neutral".to_string()),
        };
        let mut robot = BenchRobot {
            source: source.to_string(),
            srdf: srdf.map(Path::to_path_buf),
            model,
            collision: Arc::new(collision),
            reference,
            reference_name,
            effectors,
            links,
            structural: HashSet::new(),
        };
        let mut data = Data::new(&robot.model);
        robot.structural = robot.overlapping_pairs(&mut data, &robot.reference.clone())?;
        Ok(robot)
    }

    /// The robot's name (URDF `<robot name>`).
    pub fn name(&self) -> &str {
        self.model.name()
    }

    /// Shape pairs closer than ε at configuration `x`.
    fn overlapping_pairs(
        &self,
        data: &mut Data,
        x: &[f64],
    ) -> Result<HashSet<(usize, usize)>, BenchError> {
        self.fk(data, x)?;
        let mut out = HashSet::new();
        for &(a, b) in self.collision.self_collision_pairs() {
            let d = self
                .collision
                .distance(&self.model, data, a, b)
                .map_err(|e| self.robot_err(e))?;
            if d.distance < SELF_COLLISION_MARGIN {
                out.insert((a, b));
            }
        }
        Ok(out)
    }

    fn robot_err(&self, source: postura_robot::RobotError) -> BenchError {
        BenchError::Robot {
            robot: self.source.clone(),
            source,
        }
    }

    fn fk(&self, data: &mut Data, x: &[f64]) -> Result<(), BenchError> {
        self.model
            .forward_kinematics(data, x)
            .map_err(|e| self.robot_err(e))
    }

    /// Whether `x` is free of self-collision, apart from the pairs already overlapping in
    /// the reference posture.
    pub fn is_collision_free(&self, data: &mut Data, x: &[f64]) -> Result<bool, BenchError> {
        self.fk(data, x)?;
        for &(a, b) in self.collision.self_collision_pairs() {
            if self.structural.contains(&(a, b)) {
                continue;
            }
            let d = self
                .collision
                .distance(&self.model, data, a, b)
                .map_err(|e| self.robot_err(e))?;
            if d.distance < SELF_COLLISION_MARGIN {
                return Ok(false);
            }
        }
        Ok(true)
    }

    /// A random configuration as in the module documentation: joints uniform within
    /// their limits (blended halfway with the reference posture if `blend`), free of
    /// self-collision, base levelled.
    pub fn random_configuration(
        &self,
        rng: &mut ChaCha8Rng,
        blend: bool,
        candidate: usize,
    ) -> Result<Vec<f64>, BenchError> {
        let m = &self.model;
        let off = m.base_repr();
        let mut data = Data::new(m);
        let mut x = m.neutral_configuration();
        for _ in 0..MAX_SAMPLING_ATTEMPTS {
            for (j, info) in m.joints().iter().enumerate() {
                let (lo, hi) = (info.lower.min(info.upper), info.upper.max(info.lower));
                let (lo, hi) = if lo.is_finite() && hi.is_finite() {
                    (lo, hi)
                } else {
                    (-std::f64::consts::PI, std::f64::consts::PI)
                };
                let mut v = if hi > lo { rng.gen_range(lo..=hi) } else { lo };
                if blend {
                    v = 0.5 * (v + self.reference[off + j]);
                }
                x[off + j] = v;
            }
            x[..12].copy_from_slice(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]);
            if self.is_collision_free(&mut data, &x)? {
                self.level(&mut data, &mut x)?;
                return Ok(x);
            }
        }
        Err(BenchError::Sampling {
            candidate,
            attempts: MAX_SAMPLING_ATTEMPTS,
        })
    }

    /// Levels a configuration whose base is at the identity (module documentation).
    fn level(&self, data: &mut Data, x: &mut [f64]) -> Result<(), BenchError> {
        self.fk(data, x)?;
        let off = Vector3::from(self.effectors.foot_offset);
        let mut normal = Vector3::zeros();
        let mut points = Vec::new();
        for &l in &self.links[..2] {
            let (r, p) = self.model.link_placement(data, l);
            normal += r.column(2);
            points.push(p + r * off);
        }
        let up = Vector3::z();
        let rot = if normal.norm() < 1e-9 {
            UnitQuaternion::identity()
        } else {
            UnitQuaternion::rotation_between(&normal, &up).unwrap_or_else(|| {
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
            })
        };
        let r = rot.to_rotation_matrix().into_inner();
        let pts: Vec<Vector3<f64>> = points.iter().map(|p| r * p).collect();
        let mid = (pts[0] + pts[1]) * 0.5;
        let low = pts[0].z.min(pts[1].z);
        x[..3].copy_from_slice(&[-mid.x, -mid.y, -low]);
        x[3..12].copy_from_slice(r.as_slice());
        Ok(())
    }

    /// The contact targets reached by configuration `x` for `contacts` (2, 3 or 4)
    /// contacts: left sole, right sole, right gripper, left gripper.
    pub fn targets(
        &self,
        x: &[f64],
        contacts: usize,
        friction: f64,
    ) -> Result<Vec<ContactTarget>, BenchError> {
        check_contacts(contacts)?;
        let mut data = Data::new(&self.model);
        self.fk(&mut data, x)?;
        let e = &self.effectors;
        let order = [
            ("left_foot", 0, true),
            ("right_foot", 1, true),
            ("right_gripper", 3, false),
            ("left_gripper", 2, false),
        ];
        let mut out = Vec::new();
        for &(name, k, foot) in &order[..contacts] {
            let link = self.links[k];
            let offset = if foot { e.foot_offset } else { e.hand_offset };
            let (r, p) = self.model.link_placement(&data, link);
            let pos = p + r * Vector3::from(offset);
            let mut rotation = [0.0; 9];
            rotation.copy_from_slice(r.as_slice());
            out.push(ContactTarget {
                name: name.to_string(),
                link: self.model.links()[link].name.clone(),
                frame_offset: offset,
                position: [pos.x, pos.y, pos.z],
                rotation,
                unilateral: foot,
                sole: foot.then_some(e.sole),
                friction: foot.then_some(friction),
            });
        }
        Ok(out)
    }
}

fn check_contacts(contacts: usize) -> Result<(), BenchError> {
    if (2..=4).contains(&contacts) {
        Ok(())
    } else {
        Err(invalid(
            "contacts",
            format!("the number of contacts is 2, 3 or 4, got {contacts}"),
        ))
    }
}

/// A contact of a generated problem: a link frame fixed at a world placement.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ContactTarget {
    /// Contact name (`left_foot`, `right_foot`, `right_gripper`, `left_gripper`).
    pub name: String,
    /// Link name.
    pub link: String,
    /// Contact frame origin in the link frame (the frame has the link's orientation).
    pub frame_offset: [f64; 3],
    /// Target position of the contact frame (world).
    pub position: [f64; 3],
    /// Target rotation of the contact frame (world), column-major.
    pub rotation: [f64; 9],
    /// Unilateral sole contact (4 corner forces in friction pyramids along the frame's
    /// z axis) or bilateral gripper contact (a 6-D wrench).
    pub unilateral: bool,
    /// Sole rectangle half extents, for a sole.
    pub sole: Option<[f64; 2]>,
    /// Friction coefficient, for a sole.
    pub friction: Option<f64>,
}

impl ContactTarget {
    fn rotation_matrix(&self) -> Matrix3<f64> {
        Matrix3::from_column_slice(&self.rotation)
    }
    /// The generator's contact for robot 0 of `model`.
    pub fn contact_spec(&self, model: &Model) -> Result<ContactSpec, BenchError> {
        let link = model
            .link_index(&self.link)
            .map_err(|e| BenchError::Robot {
                robot: model.name().to_string(),
                source: e,
            })?;
        let r = self.rotation_matrix();
        let geometry = ContactGeometry::Fixed {
            position: Vector3::from(self.position),
            rotation: Some(r),
        };
        let (wrench, support) = if self.unilateral {
            let [a, b] = self
                .sole
                .ok_or_else(|| invalid(format!("contact '{}'.sole", self.name), "missing"))?;
            let mu = self.friction.unwrap_or(0.7);
            if !(mu.is_finite() && mu > 0.0) {
                return Err(invalid(
                    format!("contact '{}'.friction", self.name),
                    format!("must be finite and > 0, got {mu}"),
                ));
            }
            let corners = vec![
                Vector3::new(a, b, 0.0),
                Vector3::new(-a, b, 0.0),
                Vector3::new(-a, -b, 0.0),
                Vector3::new(a, -b, 0.0),
            ];
            (
                WrenchModel::Corners(corners),
                Support::Unilateral {
                    normal: r.column(2).into_owned(),
                    friction: Some((mu, ConeModel::Pyramid(4))),
                },
            )
        } else {
            (WrenchModel::Wrench, Support::Bilateral)
        };
        Ok(ContactSpec {
            name: self.name.clone(),
            robot: 0,
            link,
            frame: (Matrix3::identity(), Vector3::from(self.frame_offset)),
            geometry,
            wrench,
            support,
        })
    }
}

// ---------------------------------------------------------------------------------------
// Options.

/// The cost of the generated problems.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CostChoice {
    /// Σ (q_j − q_ref,j)² over the joints plus 10⁻⁵ Σ ‖f‖² over the contact forces in N²
    /// (the force cost's weight is per N²).
    Posture,
    /// No cost: a feasibility problem.
    None,
}

impl CostChoice {
    /// Name used on the command line and in files.
    pub fn as_str(&self) -> &'static str {
        match self {
            Self::Posture => "posture",
            Self::None => "none",
        }
    }
    /// Parses [`CostChoice::as_str`].
    pub fn parse(s: &str) -> Option<Self> {
        [Self::Posture, Self::None]
            .into_iter()
            .find(|c| c.as_str() == s)
    }
}

/// Options of problem generation and solving.
#[derive(Debug, Clone)]
pub struct BenchOptions {
    /// Seed of the random configurations.
    pub seed: u64,
    /// Blend the random configurations halfway with the reference posture.
    pub blend_half_sitting: bool,
    /// Friction coefficient of the soles.
    pub friction: f64,
    /// Self-collision activation distance (m); `None`: every pair.
    pub self_collision_activation: Option<f64>,
    /// Cost of the problems.
    pub cost: CostChoice,
    /// Override of the solver's main-phase iteration limit.
    pub max_iterations: Option<usize>,
    /// Candidates tried per requested problem before giving up (≥ 1).
    pub max_candidates_factor: usize,
    /// Index of a kept problem whose solves print their per-iteration log on stderr.
    pub trace: Option<usize>,
    /// Whether the robot's joint torques are bounded by its effort limits (eq. 3).
    pub torque_limits: bool,
    /// How the equilibrium (6) is written.
    pub equilibrium: EquilibriumForm,
}

impl Default for BenchOptions {
    fn default() -> Self {
        Self {
            seed: 0,
            blend_half_sitting: false,
            friction: 0.7,
            self_collision_activation: Some(DEFAULT_ACTIVATION),
            cost: CostChoice::Posture,
            max_iterations: None,
            max_candidates_factor: 20,
            trace: None,
            torque_limits: true,
            equilibrium: EquilibriumForm::Auto,
        }
    }
}

impl BenchOptions {
    fn check(&self) -> Result<(), BenchError> {
        if !(self.friction.is_finite() && self.friction > 0.0) {
            return Err(invalid(
                "friction",
                format!("must be finite and > 0, got {}", self.friction),
            ));
        }
        if let Some(a) = self.self_collision_activation {
            if a.is_nan() || a < SELF_COLLISION_MARGIN {
                return Err(invalid(
                    "self_collision_activation",
                    format!("must be ≥ the margin {SELF_COLLISION_MARGIN} m, got {a}"),
                ));
            }
        }
        if self.max_candidates_factor == 0 {
            return Err(invalid("max_candidates_factor", "must be at least 1"));
        }
        Ok(())
    }
}

/// A Hessian variant of Fig. 9: the update formula (both phases; grouped in the main
/// phase) and the restoration mode; optionally another trust-region radius.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HessianVariant {
    /// Quasi-Newton update, main phase and restoration.
    pub update: HessianUpdate,
    /// Grouped or individual updates in restoration.
    pub restoration_mode: HessianMode,
    /// Initial and maximum trust-region radius (typical steps) instead of the posture
    /// generator's (label suffix `@rho=V`).
    pub trust_region: Option<f64>,
}

impl Eq for HessianVariant {}

impl Default for HessianVariant {
    fn default() -> Self {
        Self {
            update: HessianUpdate::default(),
            restoration_mode: HessianMode::Grouped,
            trust_region: None,
        }
    }
}

impl HessianVariant {
    /// `bfgs`, `bfgs:individual`, `sr1@rho=1000`, ...
    pub fn label(&self) -> String {
        let mut l = match self.restoration_mode {
            HessianMode::Grouped => self.update.as_str().to_string(),
            HessianMode::Individual => format!("{}:individual", self.update.as_str()),
        };
        if let Some(r) = self.trust_region {
            l.push_str(&format!("@rho={r}"));
        }
        l
    }
    /// Parses one label (`UPDATE[:grouped|:individual][@rho=V]`).
    pub fn parse(s: &str) -> Result<HessianVariant, String> {
        let s = s.trim();
        let (s, trust_region) = match s.split_once('@') {
            None => (s, None),
            Some((s, m)) => {
                let v = m
                    .strip_prefix("rho=")
                    .and_then(|v| v.parse::<f64>().ok())
                    .filter(|v| v.is_finite() && *v > 0.0)
                    .ok_or_else(|| {
                        format!("unknown modifier '@{m}' (@rho=V with V a positive radius)")
                    })?;
                (s, Some(v))
            }
        };
        let (u, m) = match s.split_once(':') {
            Some((u, m)) => (u, m),
            None => (s, "grouped"),
        };
        let update = HessianUpdate::parse(u)
            .ok_or_else(|| format!("unknown Hessian update '{u}' (bfgs, bfgs-self-scaled, sr1)"))?;
        let restoration_mode = HessianMode::parse(m)
            .ok_or_else(|| format!("unknown restoration mode '{m}' (grouped, individual)"))?;
        Ok(HessianVariant {
            update,
            restoration_mode,
            trust_region,
        })
    }
    /// Solver settings: the posture generator's defaults with this variant, no log.
    pub fn settings(&self, max_iterations: Option<usize>) -> SqpSettings {
        let mut s = SqpSettings {
            hessian_update: self.update,
            hessian_mode: HessianMode::Grouped,
            restoration_hessian_update: self.update,
            restoration_hessian_mode: self.restoration_mode,
            record_log: false,
            ..postura_posture::PostureSettings::solver_defaults()
        };
        if let Some(m) = max_iterations {
            s.max_iterations = m;
        }
        if let Some(r) = self.trust_region {
            s.rho_initial = r;
            s.rho_max = r;
        }
        s
    }
}

/// A Hessian option of the benchmark: one variant (the paper's six), or a chain
/// `A>B>…` of variants where a failed solve is solved again from the same starting point
/// with the next one ([`postura_sqp::FallbackSolver`]); the time, iterations and status
/// of a chained solve cover every attempt made.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct HessianOption {
    /// The variant tried first.
    pub primary: HessianVariant,
    /// The variants tried next, in order, while the solves fail.
    pub fallbacks: Vec<HessianVariant>,
}

impl From<HessianVariant> for HessianOption {
    fn from(primary: HessianVariant) -> Self {
        Self {
            primary,
            fallbacks: Vec::new(),
        }
    }
}

impl HessianOption {
    /// The six single variants: each update, grouped and individual in restoration.
    pub fn all() -> Vec<HessianOption> {
        let mut out = Vec::new();
        for update in HessianUpdate::ALL {
            for restoration_mode in [HessianMode::Grouped, HessianMode::Individual] {
                out.push(
                    HessianVariant {
                        update,
                        restoration_mode,
                        trust_region: None,
                    }
                    .into(),
                );
            }
        }
        out
    }
    /// `bfgs`, `bfgs:individual`, `bfgs-self-scaled>sr1:individual`, ...
    pub fn label(&self) -> String {
        let mut l = self.primary.label();
        for f in &self.fallbacks {
            l.push('>');
            l.push_str(&f.label());
        }
        l
    }
    /// Parses one label: variants (`UPDATE[:grouped|:individual]`) joined by `>`.
    pub fn parse(s: &str) -> Result<HessianOption, String> {
        let mut parts = s.split('>');
        let primary = HessianVariant::parse(parts.next().unwrap_or(""))?;
        let fallbacks = parts
            .map(HessianVariant::parse)
            .collect::<Result<Vec<_>, _>>()?;
        Ok(HessianOption { primary, fallbacks })
    }
    /// Parses a comma-separated list of labels; `all` stands for the six single variants.
    pub fn parse_list(s: &str) -> Result<Vec<HessianOption>, String> {
        let mut out: Vec<HessianOption> = Vec::new();
        for p in s.split(',') {
            let items = if p.trim() == "all" {
                Self::all()
            } else {
                vec![Self::parse(p)?]
            };
            for h in items {
                if !out.contains(&h) {
                    out.push(h);
                }
            }
        }
        Ok(out)
    }
    /// Settings of the primary variant.
    pub fn settings(&self, max_iterations: Option<usize>) -> SqpSettings {
        self.primary.settings(max_iterations)
    }
    /// Settings of every attempt, the primary first.
    pub fn attempt_settings(&self, max_iterations: Option<usize>) -> Vec<SqpSettings> {
        std::iter::once(&self.primary)
            .chain(&self.fallbacks)
            .map(|v| v.settings(max_iterations))
            .collect()
    }
}

// ---------------------------------------------------------------------------------------
// Problems.

/// A kept (feasible) problem.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct BenchProblem {
    /// Number of contacts (2, 3, 4).
    pub contacts: usize,
    /// Candidate index (its random draws depend on the seed and this index only).
    pub candidate: usize,
    /// The generating configuration (also the configuration that selects the
    /// self-collision pairs).
    pub q_rand: Vec<f64>,
    /// The solution found from `q_rand`.
    pub q_star: Vec<f64>,
    /// The fresh random configuration of the starting points.
    pub q0: Vec<f64>,
    /// The contacts.
    pub targets: Vec<ContactTarget>,
    /// The constrained self-collision pairs (link names).
    pub self_collision_pairs: Vec<(String, String)>,
}

/// The random generator of candidate `candidate`: ChaCha8 seeded with `seed`, stream
/// `candidate` (independent of the order candidates are processed in).
pub fn candidate_rng(seed: u64, candidate: usize) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(candidate as u64);
    r
}

/// The posture specification of a problem (robot 0 with initial configuration
/// `q_rand`, contacts, costs, settings).
pub fn problem_spec(
    robot: &BenchRobot,
    opts: &BenchOptions,
    q_rand: &[f64],
    targets: &[ContactTarget],
    settings: SqpSettings,
) -> Result<PostureSpec, BenchError> {
    let model = &robot.model;
    if q_rand.len() != model.repr_size() {
        return Err(invalid(
            "q_rand",
            format!(
                "{} numbers, the robot's configuration has {}",
                q_rand.len(),
                model.repr_size()
            ),
        ));
    }
    let contacts = targets
        .iter()
        .map(|t| t.contact_spec(model))
        .collect::<Result<Vec<_>, _>>()?;
    let costs = match opts.cost {
        CostChoice::Posture => vec![
            CostSpec::Posture {
                robot: 0,
                weight: 1.0,
                base_weight: 0.0,
                reference: robot.reference.clone(),
            },
            CostSpec::Forces { weight: 1e-5 },
        ],
        CostChoice::None => Vec::new(),
    };
    Ok(PostureSpec {
        robots: vec![RobotSpec {
            name: model.name().to_string(),
            source: robot.source.clone(),
            model: Arc::clone(model),
            initial: q_rand.to_vec(),
            initial_base_given: true,
            torque_limits: opts.torque_limits,
            torque_bounds: Vec::new(),
            self_collision: Some(SELF_COLLISION_MARGIN),
            self_collision_activation: opts.self_collision_activation,
            collision: Some(Arc::clone(&robot.collision)),
        }],
        environment: Vec::new(),
        contacts,
        tasks: Vec::new(),
        costs,
        // The benchmark runs its own chains (`HessianOption`).
        settings: PostureSettings {
            solver: settings,
            fallbacks: Vec::new(),
            equilibrium: opts.equilibrium,
            ..PostureSettings::default()
        },
    })
}

/// The self-collision pairs a problem generated from `q_rand` constrains (the
/// generator's rule: separated by at least ε, and closer than the activation distance).
pub fn constrained_pairs(
    robot: &BenchRobot,
    opts: &BenchOptions,
    q_rand: &[f64],
) -> Result<Vec<(String, String)>, BenchError> {
    let mut data = Data::new(&robot.model);
    robot.fk(&mut data, q_rand)?;
    let cm = &robot.collision;
    let links = robot.model.links();
    let mut out = Vec::new();
    for &(a, b) in cm.self_collision_pairs() {
        let d = cm
            .distance(&robot.model, &data, a, b)
            .map_err(|e| robot.robot_err(e))?
            .distance;
        if d >= SELF_COLLISION_MARGIN && opts.self_collision_activation.is_none_or(|act| d <= act) {
            out.push((
                links[cm.shapes()[a].link].name.clone(),
                links[cm.shapes()[b].link].name.clone(),
            ));
        }
    }
    Ok(out)
}

/// Builds the problem of a kept (or candidate) problem and returns it with its default
/// initial point (configuration `q_rand`, generator's default forces).
pub fn build_problem(
    robot: &BenchRobot,
    opts: &BenchOptions,
    candidate: usize,
    q_rand: &[f64],
    targets: &[ContactTarget],
    settings: SqpSettings,
) -> Result<(PostureProblem, Vec<f64>), BenchError> {
    let spec = problem_spec(robot, opts, q_rand, targets, settings)?;
    let problem = spec
        .build()
        .map_err(|source| BenchError::Posture { candidate, source })?;
    let x = problem.problem().initial_point().to_vec();
    Ok((problem, x))
}

/// Tries candidate `candidate` for `contacts` contacts: `Some(problem)` when the solver
/// converges from `q_rand` and the solution passes the verifier.
pub fn try_candidate(
    robot: &BenchRobot,
    opts: &BenchOptions,
    contacts: usize,
    candidate: usize,
) -> Result<Option<BenchProblem>, BenchError> {
    let mut rng = candidate_rng(opts.seed, candidate);
    let q_rand = robot.random_configuration(&mut rng, opts.blend_half_sitting, candidate)?;
    let q0 = robot.random_configuration(&mut rng, opts.blend_half_sitting, candidate)?;
    let targets = robot.targets(&q_rand, contacts, opts.friction)?;
    let settings = HessianOption::default().settings(opts.max_iterations);
    let (mut problem, _) =
        build_problem(robot, opts, candidate, &q_rand, &targets, settings.clone())?;
    let mut solver = SqpSolver::new(settings);
    let (sol, r) = problem.solve_with(&mut solver);
    if !r.status.is_converged() || !verify(&sol, &VerifyTolerances::default()).passed() {
        return Ok(None);
    }
    let n = robot.model.repr_size();
    Ok(Some(BenchProblem {
        contacts,
        candidate,
        self_collision_pairs: constrained_pairs(robot, opts, &q_rand)?,
        q_rand,
        q_star: r.x[..n].to_vec(),
        q0,
        targets,
    }))
}

/// Generates `count` feasible problems with `contacts` contacts: candidates 0, 1, 2, ...
/// are tried (in parallel, in batches) and the first `count` kept in candidate order
/// are returned, with the number of candidates tried up to the last kept one.
/// `progress(kept)` is called after each batch.
pub fn generate_problems(
    robot: &BenchRobot,
    opts: &BenchOptions,
    contacts: usize,
    count: usize,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<(Vec<BenchProblem>, usize), BenchError> {
    check_contacts(contacts)?;
    opts.check()?;
    let max = count.saturating_mul(opts.max_candidates_factor);
    let batch_min = 2 * rayon::current_num_threads();
    let mut kept: Vec<BenchProblem> = Vec::new();
    let mut next = 0;
    let mut tried = 0;
    while kept.len() < count && next < max {
        let size = (count - kept.len()).max(batch_min);
        let end = (next + size).min(max);
        let found: Vec<Option<BenchProblem>> = (next..end)
            .into_par_iter()
            .map(|c| try_candidate(robot, opts, contacts, c))
            .collect::<Result<_, _>>()?;
        for (k, p) in found.into_iter().enumerate() {
            if kept.len() < count {
                tried = next + k + 1;
                if let Some(p) = p {
                    kept.push(p);
                }
            }
        }
        next = end;
        progress(kept.len());
    }
    Ok((kept, tried))
}

// ---------------------------------------------------------------------------------------
// Starting points and runs.

fn rotation(x: &[f64]) -> Matrix3<f64> {
    Matrix3::from_column_slice(&x[3..12])
}

/// `q* ⊕ n·(q0 ⊖ q*)` (module documentation): the paper's `n·q0 + (1 − n)·q*` with the
/// base rotation on the SO(3) geodesic. `n = 1` gives `q0`, `n = 0` gives `q*`.
pub fn start_configuration(model: &Model, q_star: &[f64], q0: &[f64], n: f64) -> Vec<f64> {
    let mut x: Vec<f64> = q_star
        .iter()
        .zip(q0)
        .map(|(s, o)| s + n * (o - s))
        .collect();
    if model.is_free_flyer() {
        let rs = rotation(q_star);
        let w = so3_log_matrix(&(rs.transpose() * rotation(q0)));
        let r = rs * so3_exp_matrix(&(w * n));
        x[3..12].copy_from_slice(r.as_slice());
    }
    x
}

/// The paper's initial distance `d = ‖a − b‖²` (joints, base translation, and the base
/// rotation by its logarithm `‖log(R_bᵀR_a)‖²`).
pub fn initial_distance(model: &Model, a: &[f64], b: &[f64]) -> f64 {
    let off = model.base_repr();
    let mut d: f64 = a[off..]
        .iter()
        .zip(&b[off..])
        .map(|(x, y)| (x - y) * (x - y))
        .sum();
    if model.is_free_flyer() {
        d += (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>();
        d += so3_log_matrix(&(rotation(b).transpose() * rotation(a))).norm_squared();
    }
    d
}

fn one() -> usize {
    1
}

/// One solve of the benchmark.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SolveRecord {
    /// Contacts of the problem.
    pub contacts: usize,
    /// Index of the problem in its set (0-based).
    pub problem: usize,
    /// Candidate index of the problem.
    pub candidate: usize,
    /// Fraction n of the starting point.
    pub fraction: f64,
    /// Hessian option label.
    pub hessian: String,
    /// Termination status.
    pub status: String,
    /// Whether it converged.
    pub converged: bool,
    /// Iterations (main + restoration).
    pub iterations: usize,
    /// Of which in restoration.
    pub restoration_iterations: usize,
    /// Solves run: 1, or more when a fallback chain retried (iterations and times cover
    /// them all).
    #[serde(default = "one")]
    pub attempts: usize,
    /// Wall time of the solve (s).
    pub time_s: f64,
    /// Of which in the QP solver (s).
    pub qp_time_s: f64,
    /// Of which in function evaluations (s).
    pub evaluation_time_s: f64,
    /// Initial distance d.
    pub initial_distance: f64,
    /// Whether the solution passed the verifier ([`postura_posture::verify`], default
    /// tolerances); a success is converged and verified.
    #[serde(default)]
    pub verified: bool,
    /// The verifier's failed checks (`"<check> <subject>"`), empty when verified.
    #[serde(default)]
    pub failed_checks: Vec<String>,
    /// The final point, to re-check the solve outside the program.
    #[serde(default)]
    pub solution: Option<RecordedSolution>,
}

impl SolveRecord {
    /// Converged and verified.
    pub fn success(&self) -> bool {
        self.converged && self.verified
    }
}

/// Writes records as JSON lines (docs/formats.md, "Posture benchmark records").
pub fn write_records(path: &Path, records: &[SolveRecord]) -> std::io::Result<()> {
    let mut text = String::new();
    for r in records {
        text.push_str(&serde_json::to_string(r).map_err(std::io::Error::other)?);
        text.push('\n');
    }
    std::fs::write(path, text)
}

/// The final point of a solve (docs/formats.md, "Posture benchmark records").
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct RecordedSolution {
    /// The configuration (layout of the export's `configuration_layout`).
    pub configuration: Vec<f64>,
    /// Per contact, in the problem's order (the export's `targets`): its name and its
    /// forces in N, world coordinates, exerted on the robot: for a sole the 4 corner
    /// forces (12 numbers, corners (a, b), (−a, b), (−a, −b), (a, −b) of the contact
    /// frame), for a gripper the force and the couple about the contact frame origin (6).
    pub contacts: Vec<RecordedContact>,
}

/// The forces of one contact in a [`RecordedSolution`].
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct RecordedContact {
    /// Contact name.
    pub name: String,
    /// Forces (N, world; layout of [`RecordedSolution::contacts`]).
    pub forces: Vec<f64>,
}

impl RecordedSolution {
    /// The configuration and contact forces of a solution of a benchmark problem.
    pub fn of(sol: &PostureSolution) -> RecordedSolution {
        let contacts = sol
            .contacts
            .iter()
            .map(|c| RecordedContact {
                name: c.name.clone(),
                forces: if c.point_forces.is_empty() {
                    c.force_world
                        .iter()
                        .chain(c.torque_world.iter())
                        .copied()
                        .collect()
                } else {
                    c.point_forces
                        .iter()
                        .flat_map(|(_, f)| f.iter().copied())
                        .collect()
                },
            })
            .collect();
        RecordedSolution {
            configuration: sol
                .robots
                .first()
                .map(|r| r.configuration.clone())
                .unwrap_or_default(),
            contacts,
        }
    }
}

/// Solves one problem from every fraction with every Hessian option (in that order:
/// options outer, fractions inner); `progress()` after each solve.
pub fn run_problem(
    robot: &BenchRobot,
    opts: &BenchOptions,
    index: usize,
    p: &BenchProblem,
    fractions: &[f64],
    hessians: &[HessianOption],
    progress: &(dyn Fn() + Sync),
) -> Result<Vec<SolveRecord>, BenchError> {
    let settings = HessianOption::default().settings(opts.max_iterations);
    let (mut problem, x_default) =
        build_problem(robot, opts, p.candidate, &p.q_rand, &p.targets, settings)?;
    let n = robot.model.repr_size();
    let mut out = Vec::with_capacity(fractions.len() * hessians.len());
    let mut x = x_default;
    for h in hessians {
        let trace = opts.trace == Some(index);
        let mut attempts = h.attempt_settings(opts.max_iterations);
        for a in &mut attempts {
            a.record_log = trace;
        }
        let mut solver =
            FallbackSolver::new(attempts).map_err(|e| invalid("hessian", e.to_string()))?;
        for &f in fractions {
            let q = start_configuration(&robot.model, &p.q_star, &p.q0, f);
            x[..n].copy_from_slice(&q);
            problem
                .problem_mut()
                .set_initial_point(&x)
                .map_err(|source| BenchError::Start {
                    candidate: p.candidate,
                    source,
                })?;
            let (sol, r) = problem.solve_with_fallback(&mut solver);
            let report = verify(&sol, &VerifyTolerances::default());
            if trace {
                eprintln!(
                    "trace: {} contacts, problem {index}, Hessian {}, fraction {f}",
                    p.contacts,
                    h.label()
                );
                for rec in &r.log {
                    eprintln!("{rec}");
                }
                eprintln!("trace: {}: {}", r.status, r.message);
            }
            out.push(SolveRecord {
                contacts: p.contacts,
                problem: index,
                candidate: p.candidate,
                fraction: f,
                hessian: h.label(),
                status: r.status.as_str().to_string(),
                converged: r.status.is_converged(),
                iterations: r.iterations,
                restoration_iterations: r.restoration_iterations,
                attempts: 1 + r.failed_attempts.len() - usize::from(!r.status.is_converged()),
                time_s: sol.solve_time_s,
                qp_time_s: r.stats.qp_time.as_secs_f64(),
                evaluation_time_s: r.stats.evaluation_time.as_secs_f64(),
                initial_distance: initial_distance(&robot.model, &q, &p.q_star),
                verified: report.passed(),
                failed_checks: report
                    .failures()
                    .map(|c| format!("{} {}", c.kind.as_str(), c.subject))
                    .collect(),
                solution: Some(RecordedSolution::of(&sol)),
            });
            progress();
        }
    }
    Ok(out)
}

/// Solves every problem (in parallel over problems) and returns the records in a
/// deterministic order (problem, option, fraction).
pub fn run_problems(
    robot: &BenchRobot,
    opts: &BenchOptions,
    problems: &[BenchProblem],
    fractions: &[f64],
    hessians: &[HessianOption],
    progress: &(dyn Fn() + Sync),
) -> Result<Vec<SolveRecord>, BenchError> {
    for &f in fractions {
        if !(f.is_finite() && (0.0..=1.0).contains(&f)) {
            return Err(invalid("fractions", format!("each in [0, 1], got {f}")));
        }
    }
    let per: Vec<Vec<SolveRecord>> = problems
        .par_iter()
        .enumerate()
        .map(|(i, p)| run_problem(robot, opts, i, p, fractions, hessians, progress))
        .collect::<Result<_, _>>()?;
    Ok(per.into_iter().flatten().collect())
}

// ---------------------------------------------------------------------------------------
// Summaries.

/// Context of a run, echoed in every summary line.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunInfo {
    /// Robot name.
    pub robot: String,
    /// Robot as given.
    pub source: String,
    /// Blend with the reference posture.
    pub blend_half_sitting: bool,
    /// Seed.
    pub seed: u64,
    /// Worker threads the solves ran on (times are measured with this many in parallel).
    pub threads: usize,
    /// Cost of the problems.
    pub cost: String,
    /// Self-collision activation distance (m), `null` for every pair.
    pub self_collision_activation: Option<f64>,
}

/// One JSON line of `postura bench postures --json`: a (contacts, fraction, Hessian
/// option) cell. A success is a solve that converged and whose solution passes the
/// verifier; times and iterations are over the successes (`null` when none).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct BenchSummary {
    /// Robot name.
    pub robot: String,
    /// Robot as given.
    pub source: String,
    /// Number of contacts.
    pub contacts: usize,
    /// Fraction n of the starting points.
    pub fraction: f64,
    /// Hessian option label (`bfgs`, `sr1:individual`, ...).
    pub hessian: String,
    /// Update formula.
    pub hessian_update: String,
    /// Restoration mode.
    pub restoration_hessian_mode: String,
    /// Fallback variants of a chained option, in order (empty for a single variant).
    pub fallbacks: Vec<String>,
    /// Successes that needed a fallback attempt.
    pub rescued: usize,
    /// Problems solved.
    pub problems: usize,
    /// Successes: converged and verified.
    pub successes: usize,
    /// successes / problems.
    pub success_rate: f64,
    /// Converged solves (verified or not).
    #[serde(default)]
    pub converged: usize,
    /// Share of the converged solves whose solution passes the verifier (`null` when none
    /// converged).
    #[serde(default)]
    pub verified_rate: Option<f64>,
    /// Median wall time of the successes (s).
    pub median_time_s: Option<f64>,
    /// Mean wall time of the successes (s).
    pub mean_time_s: Option<f64>,
    /// Median iterations of the successes.
    pub median_iterations: Option<f64>,
    /// Total time over total iterations of the successes (s).
    pub mean_time_per_iteration_s: Option<f64>,
    /// Share of the successes' time spent in the QP solver.
    pub qp_time_share: Option<f64>,
    /// Share of the successes' time spent in function evaluations.
    pub evaluation_time_share: Option<f64>,
    /// Mean initial distance over all problems.
    pub mean_initial_distance: f64,
    /// Count of each termination status (Table I), every status listed.
    pub statuses: BTreeMap<String, usize>,
    /// Blend with the reference posture.
    pub blend_half_sitting: bool,
    /// Seed.
    pub seed: u64,
    /// Worker threads.
    pub threads: usize,
    /// Cost of the problems.
    pub cost: String,
    /// Self-collision activation distance.
    pub self_collision_activation: Option<f64>,
}

/// Median of a slice (NaN-free), `None` when empty.
pub fn median(v: &mut [f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    })
}

/// One summary per (contacts, fraction, Hessian option), in the order they first
/// appear among the records.
pub fn summarize(info: &RunInfo, records: &[SolveRecord]) -> Vec<BenchSummary> {
    let mut keys: Vec<(usize, u64, String)> = Vec::new();
    for r in records {
        let k = (r.contacts, r.fraction.to_bits(), r.hessian.clone());
        if !keys.contains(&k) {
            keys.push(k);
        }
    }
    let mut out = Vec::new();
    for (contacts, fb, hessian) in keys {
        let rs: Vec<&SolveRecord> = records
            .iter()
            .filter(|r| {
                r.contacts == contacts && r.fraction.to_bits() == fb && r.hessian == hessian
            })
            .collect();
        let ok: Vec<&&SolveRecord> = rs.iter().filter(|r| r.success()).collect();
        let converged = rs.iter().filter(|r| r.converged).count();
        let mut times: Vec<f64> = ok.iter().map(|r| r.time_s).collect();
        let mut iters: Vec<f64> = ok.iter().map(|r| r.iterations as f64).collect();
        let mut statuses: BTreeMap<String, usize> = Status::ALL
            .iter()
            .map(|s| (s.as_str().to_string(), 0))
            .collect();
        for r in &rs {
            *statuses.entry(r.status.clone()).or_default() += 1;
        }
        let h = HessianOption::parse(&hessian).unwrap_or_default();
        let total_time: f64 = ok.iter().map(|r| r.time_s).sum();
        let total_iter: usize = ok.iter().map(|r| r.iterations).sum();
        let share = |f: fn(&SolveRecord) -> f64| {
            (total_time > 0.0).then(|| ok.iter().map(|r| f(r)).sum::<f64>() / total_time)
        };
        let mean = |v: &[f64]| (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64);
        out.push(BenchSummary {
            robot: info.robot.clone(),
            source: info.source.clone(),
            contacts,
            fraction: f64::from_bits(fb),
            hessian: hessian.clone(),
            hessian_update: h.primary.update.as_str().to_string(),
            restoration_hessian_mode: h.primary.restoration_mode.as_str().to_string(),
            fallbacks: h.fallbacks.iter().map(|v| v.label()).collect(),
            rescued: rs.iter().filter(|r| r.success() && r.attempts > 1).count(),
            problems: rs.len(),
            successes: ok.len(),
            success_rate: if rs.is_empty() {
                0.0
            } else {
                ok.len() as f64 / rs.len() as f64
            },
            converged,
            verified_rate: (converged > 0).then(|| ok.len() as f64 / converged as f64),
            mean_time_s: mean(&times),
            median_time_s: median(&mut times),
            median_iterations: median(&mut iters),
            mean_time_per_iteration_s: (total_iter > 0).then(|| total_time / total_iter as f64),
            qp_time_share: share(|r| r.qp_time_s),
            evaluation_time_share: share(|r| r.evaluation_time_s),
            mean_initial_distance: rs.iter().map(|r| r.initial_distance).sum::<f64>()
                / rs.len().max(1) as f64,
            statuses,
            blend_half_sitting: info.blend_half_sitting,
            seed: info.seed,
            threads: info.threads,
            cost: info.cost.clone(),
            self_collision_activation: info.self_collision_activation,
        });
    }
    out
}

/// A table for people: success rate (converged and verified) and median time per
/// (contacts, Hessian option) × fraction, the converged solves that do not verify, then
/// the failure reasons (Table I) per Hessian option.
pub fn table(summaries: &[BenchSummary]) -> String {
    let mut s = success_table(summaries);
    s.push_str(&failure_table(summaries));
    s
}

/// The success rate (converged and verified) and median time per (contacts, Hessian
/// option) × fraction, then the converged solves that do not verify.
pub fn success_table(summaries: &[BenchSummary]) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let mut fractions: Vec<f64> = Vec::new();
    let mut rows: Vec<(usize, String)> = Vec::new();
    for x in summaries {
        if !fractions
            .iter()
            .any(|f| f.to_bits() == x.fraction.to_bits())
        {
            fractions.push(x.fraction);
        }
        let k = (x.contacts, x.hessian.clone());
        if !rows.contains(&k) {
            rows.push(k);
        }
    }
    let _ = write!(s, "{:<8} {:<28}", "contacts", "hessian");
    for f in &fractions {
        let _ = write!(s, " | n={f:<4.2} success  median");
    }
    s.push('\n');
    for (c, h) in &rows {
        let _ = write!(s, "{c:<8} {h:<28}");
        for f in &fractions {
            match summaries.iter().find(|x| {
                x.contacts == *c && &x.hessian == h && x.fraction.to_bits() == f.to_bits()
            }) {
                Some(x) => {
                    let t = x
                        .median_time_s
                        .map_or("-".to_string(), |t| format!("{:.1} ms", t * 1e3));
                    let _ = write!(s, " | {:>13.1}% {:>9}", x.success_rate * 100.0, t);
                }
                None => {
                    let _ = write!(s, " | {:>14} {:>9}", "", "");
                }
            }
        }
        s.push('\n');
    }
    for x in summaries {
        if x.converged > x.successes {
            let _ = writeln!(
                s,
                "{} contacts, {}, n={:.2}: {} of {} converged solves do not pass the verifier (not counted as successes)",
                x.contacts,
                x.hessian,
                x.fraction,
                x.converged - x.successes,
                x.converged
            );
        }
    }
    s
}

/// The failure reasons (Table I) per Hessian option: each status's share of the failed
/// solves.
fn failure_table(summaries: &[BenchSummary]) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    s.push_str("\nFailure reasons (Table I), share of the failed solves:\n");
    let mut by_h: Vec<(String, BTreeMap<String, usize>)> = Vec::new();
    for x in summaries {
        let e = match by_h.iter_mut().find(|(h, _)| h == &x.hessian) {
            Some(e) => e,
            None => {
                by_h.push((x.hessian.clone(), BTreeMap::new()));
                by_h.last_mut().expect("pushed")
            }
        };
        for (k, v) in &x.statuses {
            if k != "converged" {
                *e.1.entry(k.clone()).or_default() += v;
            }
        }
    }
    for (h, m) in &by_h {
        let total: usize = m.values().sum();
        let _ = write!(s, "{h:<28} {total:>6} failures:");
        for st in Status::ALL.iter().skip(1) {
            let v = m.get(st.as_str()).copied().unwrap_or(0);
            if v > 0 {
                let _ = write!(
                    s,
                    " {} {:.0}%",
                    st.as_str(),
                    100.0 * v as f64 / total as f64
                );
            }
        }
        s.push('\n');
    }
    s
}

// ---------------------------------------------------------------------------------------
// Export.

/// A starting point of an exported problem.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ExportedStart {
    /// Fraction n.
    pub fraction: f64,
    /// The starting configuration `q0ⁿ` (layout of the file's `configuration_layout`).
    pub configuration: Vec<f64>,
    /// Its initial distance to `q_star`.
    pub initial_distance: f64,
}

/// An exported problem with its starting points.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ExportedProblem {
    /// The problem.
    #[serde(flatten)]
    pub problem: BenchProblem,
    /// The contact forces every solve of the problem starts from (the generator's default
    /// guess: the weight shared between the soles' corners), per contact in the order of
    /// `targets`, in the layout of the records' solutions ([`RecordedSolution`]).
    #[serde(default)]
    pub initial_forces: Vec<RecordedContact>,
    /// Its starting points, one per fraction.
    pub starts: Vec<ExportedStart>,
}

/// A link's collision capsule in an export: the segment [a, b] (link frame) swept by a
/// ball of `radius`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ExportedCapsule {
    /// Link name.
    pub link: String,
    /// First end of the segment (link frame, m).
    pub a: [f64; 3],
    /// Second end of the segment (link frame, m).
    pub b: [f64; 3],
    /// Radius (m).
    pub radius: f64,
}

/// The `--export` file (docs/formats.md, "Posture benchmark export"): everything another
/// solver needs to solve exactly the same problems from exactly the same starting points.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct BenchExport {
    /// [`EXPORT_FORMAT`].
    pub format: String,
    /// Robot name.
    pub robot: String,
    /// Robot as given.
    pub source: String,
    /// SRDF as given.
    pub srdf: Option<String>,
    /// Layout of every configuration.
    pub configuration_layout: String,
    /// Joint names in configuration order.
    pub joint_names: Vec<String>,
    /// The reference posture of the posture cost.
    pub reference_configuration: Vec<f64>,
    /// Problem description in words (constraints, cost, units).
    pub description: String,
    /// Seed.
    pub seed: u64,
    /// Blend with the reference posture.
    pub blend_half_sitting: bool,
    /// Sole friction coefficient.
    pub friction: f64,
    /// Self-collision threshold ε (m).
    pub self_collision_margin: f64,
    /// Activation distance used to select the pairs (m).
    pub self_collision_activation: Option<f64>,
    /// Every link's collision capsule (the shapes of the self-collision pairs).
    #[serde(default)]
    pub collision_capsules: Vec<ExportedCapsule>,
    /// Cost of the problems.
    pub cost: CostChoice,
    /// Fractions n.
    pub fractions: Vec<f64>,
    /// The problems.
    pub problems: Vec<ExportedProblem>,
}

impl BenchExport {
    /// The export of a run (each problem is built once to read its starting forces).
    pub fn new(
        robot: &BenchRobot,
        opts: &BenchOptions,
        fractions: &[f64],
        problems: &[BenchProblem],
    ) -> Result<BenchExport, BenchError> {
        let m = &robot.model;
        let mut exported = Vec::with_capacity(problems.len());
        for p in problems {
            let settings = HessianOption::default().settings(opts.max_iterations);
            let (problem, x) =
                build_problem(robot, opts, p.candidate, &p.q_rand, &p.targets, settings)?;
            let initial_forces = p
                .targets
                .iter()
                .zip(problem.contact_forces(&x))
                .map(|(t, forces)| RecordedContact {
                    name: t.name.clone(),
                    forces,
                })
                .collect();
            exported.push(ExportedProblem {
                problem: p.clone(),
                initial_forces,
                starts: fractions
                    .iter()
                    .map(|&f| {
                        let q = start_configuration(m, &p.q_star, &p.q0, f);
                        ExportedStart {
                            fraction: f,
                            initial_distance: initial_distance(m, &q, &p.q_star),
                            configuration: q,
                        }
                    })
                    .collect(),
            });
        }
        let links = m.links();
        let collision_capsules = robot
            .collision
            .shapes()
            .iter()
            .filter_map(|s| match &s.shape {
                ConvexShape::Capsule { a, b, radius } => Some(ExportedCapsule {
                    link: links[s.link].name.clone(),
                    a: [a.x, a.y, a.z],
                    b: [b.x, b.y, b.z],
                    radius: *radius,
                }),
                ConvexShape::Sphere { center, radius } => Some(ExportedCapsule {
                    link: links[s.link].name.clone(),
                    a: [center.x, center.y, center.z],
                    b: [center.x, center.y, center.z],
                    radius: *radius,
                }),
                _ => None,
            })
            .collect();
        Ok(BenchExport {
            format: EXPORT_FORMAT.to_string(),
            robot: m.name().to_string(),
            source: robot.source.clone(),
            srdf: robot.srdf.as_ref().map(|p| p.display().to_string()),
            configuration_layout: "[base translation (3, world), base rotation (9, column-major, base to world), joints (joint_names order)]".into(),
            joint_names: m.joints().iter().map(|j| j.name.clone()).collect(),
            reference_configuration: robot.reference.clone(),
            description: "Find a configuration q (free-flyer) and contact wrenches such that: each contact frame (link frame translated by frame_offset) is at its target position and rotation; the robot is in static equilibrium under gravity (0, 0, -9.81) with torques within the URDF effort limits and joints within their limits; soles exert 4 corner forces (±a, ±b of the sole in the contact frame) inside the inscribed friction pyramids of 4 faces about the target rotation's z axis, faces along its x and y axes: friction cos(pi/4) f.z >= |f.x| and |f.y|; grippers exert any force and couple; every listed self-collision pair of capsules (collision_capsules: segment a-b in the link frame swept by radius) is at least self_collision_margin apart. Every solve starts from the problem's initial_forces (N, world: 4 corner forces per sole, force and couple per gripper). Cost 'posture': sum over joints of (q - reference)^2 plus 1e-5 times the sum of the squared contact forces in N^2 (each corner force, gripper force and couple component); 'none': no cost. Initial distance: |t0 - t*|^2 + |log(R*^T R0)|^2 + |q0 - q*|^2.".into(),
            seed: opts.seed,
            blend_half_sitting: opts.blend_half_sitting,
            friction: opts.friction,
            self_collision_margin: SELF_COLLISION_MARGIN,
            self_collision_activation: opts.self_collision_activation,
            collision_capsules,
            cost: opts.cost,
            fractions: fractions.to_vec(),
            problems: exported,
        })
    }
    /// The options that rebuild the same problems.
    pub fn options(&self) -> BenchOptions {
        BenchOptions {
            seed: self.seed,
            blend_half_sitting: self.blend_half_sitting,
            friction: self.friction,
            self_collision_activation: self.self_collision_activation,
            cost: self.cost,
            ..BenchOptions::default()
        }
    }
    /// Writes the file (JSON).
    pub fn write(&self, path: &Path) -> std::io::Result<()> {
        let text = serde_json::to_string(self).map_err(std::io::Error::other)?;
        std::fs::write(path, text)
    }
    /// Reads a file written by [`BenchExport::write`].
    pub fn read(path: &Path) -> Result<BenchExport, BenchError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| invalid(path.display().to_string(), e.to_string()))?;
        let e: BenchExport = serde_json::from_str(&text)
            .map_err(|e| invalid(path.display().to_string(), e.to_string()))?;
        if e.format != EXPORT_FORMAT {
            return Err(invalid(
                format!("{}: format", path.display()),
                format!("expected '{EXPORT_FORMAT}', got '{}'", e.format),
            ));
        }
        Ok(e)
    }
}

/// Checks records written by another solver for the problems of `export` (same layout as
/// this benchmark's records, [`RecordedSolution`]) with this program's verifier and
/// default tolerances: each record's `verified` and `failed_checks` are set from its
/// `solution` (a record without one fails the `configuration` check). The solver's own
/// `converged` is kept, so that a success means the same on both sides: converged and
/// verified. `robot` is the export's robot, loaded by the caller.
pub fn check_records(
    robot: &BenchRobot,
    export: &BenchExport,
    records: &mut [SolveRecord],
) -> Result<(), BenchError> {
    let opts = export.options();
    let mut built: BTreeMap<(usize, usize), PostureProblem> = BTreeMap::new();
    for (line, r) in records.iter_mut().enumerate() {
        let key = (r.contacts, r.problem);
        let problem = match built.entry(key) {
            std::collections::btree_map::Entry::Occupied(e) => e.into_mut(),
            std::collections::btree_map::Entry::Vacant(e) => {
                let p = export
                    .problems
                    .iter()
                    .filter(|p| p.problem.contacts == r.contacts)
                    .nth(r.problem)
                    .ok_or_else(|| {
                        invalid(
                            format!("record {}", line + 1),
                            format!(
                                "problem {} with {} contacts is not in the export",
                                r.problem, r.contacts
                            ),
                        )
                    })?;
                let settings = HessianOption::default().settings(opts.max_iterations);
                let (problem, _) = build_problem(
                    robot,
                    &opts,
                    p.problem.candidate,
                    &p.problem.q_rand,
                    &p.problem.targets,
                    settings,
                )?;
                e.insert(problem)
            }
        };
        let checked = match &r.solution {
            None => Err("the record has no solution".to_string()),
            Some(s) => problem
                .point_with(
                    &[&s.configuration],
                    &s.contacts
                        .iter()
                        .map(|c| c.forces.as_slice())
                        .collect::<Vec<_>>(),
                )
                .map_err(|e| e.to_string()),
        };
        match checked {
            Ok(x) => {
                let status = if r.converged {
                    Status::Converged
                } else {
                    Status::MaxIterations
                };
                let sol = problem.solution_at(&x, status, &r.status);
                let report = verify(&sol, &VerifyTolerances::default());
                r.verified = report.passed();
                r.failed_checks = report
                    .failures()
                    .map(|c| format!("{} {}", c.kind.as_str(), c.subject))
                    .collect();
            }
            Err(message) => {
                r.verified = false;
                r.failed_checks = vec![format!("configuration solution: {message}")];
            }
        }
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------
// Fig. 9.

/// Draws Fig. 9 into `path` (PNG): success rate (top row) and mean time of the
/// converged solves (bottom row, log scale) against the initial distance, binned into
/// `bins` segments of equal length per number of contacts (columns), one curve per
/// Hessian option. Segments with fewer than 3 solves are left out. Returns whether text
/// could be drawn (a TrueType font was found).
pub fn plot_fig9(
    path: &Path,
    title: &str,
    records: &[SolveRecord],
    bins: usize,
) -> Result<bool, BenchError> {
    use plotters::prelude::*;
    let perr = |e: &dyn std::fmt::Display| BenchError::Plot {
        path: path.display().to_string(),
        message: e.to_string(),
    };
    if records.is_empty() {
        return Err(perr(&"no solves to plot"));
    }
    let bins = bins.max(1);
    let text = crate::plot::ensure_font();
    let mut contacts: Vec<usize> = records.iter().map(|r| r.contacts).collect();
    contacts.sort_unstable();
    contacts.dedup();
    let mut hessians: Vec<String> = Vec::new();
    for r in records {
        if !hessians.contains(&r.hessian) {
            hessians.push(r.hessian.clone());
        }
    }
    let colors = [
        RGBColor(220, 30, 30),
        RGBColor(30, 60, 220),
        RGBColor(0, 150, 0),
        RGBColor(240, 140, 0),
        RGBColor(150, 0, 170),
        RGBColor(0, 170, 190),
    ];
    // Per contacts: per option: bins of (distance centre, success %, mean time ms).
    type Series = Vec<(f64, f64, Option<f64>)>;
    let mut data: Vec<(f64, Vec<Series>)> = Vec::new();
    for &c in &contacts {
        let dmax = records
            .iter()
            .filter(|r| r.contacts == c)
            .map(|r| r.initial_distance)
            .fold(0.0, f64::max)
            .max(1e-12);
        let w = dmax / bins as f64;
        let mut per_h = Vec::new();
        for h in &hessians {
            let mut acc = vec![(0usize, 0usize, 0.0f64); bins];
            for r in records
                .iter()
                .filter(|r| r.contacts == c && &r.hessian == h)
            {
                let b = ((r.initial_distance / w) as usize).min(bins - 1);
                acc[b].0 += 1;
                if r.success() {
                    acc[b].1 += 1;
                    acc[b].2 += r.time_s;
                }
            }
            let series: Series = acc
                .iter()
                .enumerate()
                .filter(|(_, a)| a.0 >= 3)
                .map(|(b, a)| {
                    (
                        (b as f64 + 0.5) * w,
                        100.0 * a.1 as f64 / a.0 as f64,
                        (a.1 > 0).then(|| 1e3 * a.2 / a.1 as f64),
                    )
                })
                .collect();
            per_h.push(series);
        }
        data.push((dmax, per_h));
    }
    let (tmin, tmax) = data
        .iter()
        .flat_map(|d| d.1.iter().flatten().filter_map(|p| p.2))
        .filter(|t| *t > 0.0)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), t| {
            (a.min(t), b.max(t))
        });
    let (tlo, thi) = if tmin.is_finite() {
        (tmin.log10() - 0.1, tmax.log10() + 0.1)
    } else {
        (0.0, 1.0)
    };
    let ncol = contacts.len();
    let root = BitMapBackend::new(path, ((560 * ncol) as u32 + 40, 900)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| perr(&e))?;
    let (top, body) = root.split_vertically(if text { 50 } else { 10 });
    if text {
        top.titled(title, ("sans-serif", 24))
            .map_err(|e| perr(&e))?;
    }
    let panels = body.split_evenly((2, ncol));
    for (ci, &c) in contacts.iter().enumerate() {
        let (dmax, per_h) = &data[ci];
        for row in 0..2 {
            let area = &panels[row * ncol + ci];
            let mut b = ChartBuilder::on(area);
            b.margin(12);
            if text {
                let cap = if row == 0 {
                    format!("{c} contacts: success rate [%]")
                } else {
                    format!("{c} contacts: mean time of successes [ms]")
                };
                b.caption(cap, ("sans-serif", 19))
                    .x_label_area_size(38)
                    .y_label_area_size(55);
            }
            let (ylo, yhi) = if row == 0 { (0.0, 102.0) } else { (tlo, thi) };
            let mut chart = b
                .build_cartesian_2d(0.0..*dmax * 1.02, ylo..yhi)
                .map_err(|e| perr(&e))?;
            if text {
                let fmt = |v: &f64| {
                    if row == 0 {
                        format!("{v:.0}")
                    } else {
                        let x = 10f64.powf(*v);
                        if x >= 10.0 {
                            format!("{x:.0}")
                        } else {
                            format!("{x:.1}")
                        }
                    }
                };
                chart
                    .configure_mesh()
                    .x_desc("initial distance ‖q0 − q*‖²")
                    .y_label_formatter(&fmt)
                    .label_style(("sans-serif", 14))
                    .draw()
                    .map_err(|e| perr(&e))?;
            }
            for (hi, series) in per_h.iter().enumerate() {
                let color = colors[hi % colors.len()];
                let individual = hessians[hi].ends_with(":individual");
                let pts: Vec<(f64, f64)> = series
                    .iter()
                    .filter_map(|p| {
                        if row == 0 {
                            Some((p.0, p.1))
                        } else {
                            p.2.filter(|t| *t > 0.0).map(|t| (p.0, t.log10()))
                        }
                    })
                    .collect();
                if pts.is_empty() {
                    continue;
                }
                let style = ShapeStyle {
                    color: color.to_rgba(),
                    filled: true,
                    stroke_width: 2,
                };
                let s = if individual {
                    chart.draw_series(DashedLineSeries::new(pts.clone(), 8, 5, style))
                } else {
                    chart.draw_series(LineSeries::new(pts.clone(), style))
                }
                .map_err(|e| perr(&e))?;
                if text && row == 0 && ci == 0 {
                    let label = hessians[hi].clone();
                    s.label(label).legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(3))
                    });
                }
                chart
                    .draw_series(pts.iter().map(|p| Circle::new(*p, 3, style)))
                    .map_err(|e| perr(&e))?;
            }
            if text && row == 0 && ci == 0 {
                chart
                    .configure_series_labels()
                    .position(SeriesLabelPosition::LowerLeft)
                    .background_style(WHITE.mix(0.85))
                    .border_style(BLACK)
                    .label_font(("sans-serif", 14))
                    .draw()
                    .map_err(|e| perr(&e))?;
            }
        }
    }
    root.present().map_err(|e| perr(&e))?;
    Ok(text)
}
