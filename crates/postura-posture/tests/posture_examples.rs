//! Every example scenario solves and its solution passes the independent verifier
//! ([`postura_posture::verify`]: equilibrium, torques by inverse statics, joint and torque
//! limits, true friction cones, unilaterality, contact placement, orientation targets by
//! their true angle, collision margins), and the verifier fails on solutions perturbed one
//! check at a time. The infeasible example fails with a clear status.
use nalgebra::{Matrix3, Vector3};
use postura_posture::{
    load_scenario, verify, CheckKind, ContactGeometry, EnvShape, PostureSolution, PostureSpec,
    ScenarioOptions, TaskSpec, VerificationReport, VerifyTolerances,
};
use std::path::{Path, PathBuf};
use std::sync::Arc;

fn examples_dir() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../examples"))
}

fn robots_root() -> Option<PathBuf> {
    match std::env::var_os("POSTURA_ROBOTS") {
        Some(r) => Some(PathBuf::from(r)),
        None => postura_robot::shared_data_for_tests("robots"),
    }
}

fn builtin_root() -> PathBuf {
    robots_root().unwrap_or_else(examples_dir)
}

fn solve_example(name: &str, root: &Path) -> PostureSolution {
    let path = examples_dir().join(name);
    let opts = ScenarioOptions {
        robots_root: Some(root.to_path_buf()),
    };
    let spec = load_scenario(&path, &opts).unwrap_or_else(|e| panic!("{e}"));
    let mut problem = spec.build().unwrap_or_else(|e| panic!("{name}: {e}"));
    let sol = problem.solve();
    eprintln!(
        "{name}: {} in {} iterations, {:.1} ms",
        sol.status,
        sol.iterations,
        sol.solve_time_s * 1e3
    );
    sol
}

/// A converged solution that verifies, with the report's JSON in the result JSON.
fn assert_verified(name: &str, sol: &PostureSolution) -> VerificationReport {
    assert!(sol.status.is_converged(), "{name}: {}", sol.summary());
    assert!(sol.max_constraint_violation < 1e-6, "{name}: max violation");
    let report = verify(sol, &VerifyTolerances::default());
    assert!(report.passed(), "{name}: {}", report.summary());
    for kind in [
        CheckKind::Configuration,
        CheckKind::JointLimits,
        CheckKind::ContactReport,
        CheckKind::ContactOnSurface,
        CheckKind::Unilaterality,
        CheckKind::FrictionCone,
        CheckKind::TorqueLimits,
        CheckKind::EquilibriumForce,
        CheckKind::EquilibriumMoment,
        CheckKind::SelfCollision,
    ] {
        assert!(
            report.of_kind(kind).count() > 0,
            "{name}: no {} check",
            kind.as_str()
        );
    }
    let json = report.to_json();
    assert_eq!(json["verified"], true);
    assert_eq!(
        json["checks"].as_array().map(|a| a.len()),
        Some(report.checks.len())
    );
    report
}

/// The named check fails, and the report says so in its summary.
fn assert_fails(what: &str, sol: &PostureSolution, kind: CheckKind, subject: &str) {
    let report = verify(sol, &VerifyTolerances::default());
    let failed: Vec<_> = report
        .failures()
        .map(|c| (c.kind, c.subject.clone()))
        .collect();
    assert!(
        failed
            .iter()
            .any(|(k, s)| *k == kind && s.contains(subject)),
        "{what}: expected {} on {subject} to fail; report:\n{}",
        kind.as_str(),
        report.summary()
    );
    assert!(report.summary().contains(kind.as_str()));
}

fn contact<'a>(sol: &'a mut PostureSolution, name: &str) -> &'a mut postura_posture::ContactWrench {
    sol.contacts.iter_mut().find(|c| c.name == name).unwrap()
}

/// Scales every force of a contact (its point forces and its resultant).
fn scale_forces(sol: &mut PostureSolution, name: &str, s: f64) {
    let c = contact(sol, name);
    for (_, f) in &mut c.point_forces {
        *f *= s;
    }
    c.force_world *= s;
    c.torque_world *= s;
}

/// Adds `df` to corner 0 of a contact (and to its resultant).
fn push_corner(sol: &mut PostureSolution, name: &str, df: Vector3<f64>) {
    let c = contact(sol, name);
    let p0 = c.point_forces[0].0;
    c.point_forces[0].1 += df;
    c.force_world += df;
    c.torque_world += (p0 - c.point_world).cross(&df);
}

/// The solution with a changed problem description (same configuration and forces).
fn with_spec(sol: &PostureSolution, edit: impl FnOnce(&mut PostureSpec)) -> PostureSolution {
    let mut spec = (*sol.spec).clone();
    edit(&mut spec);
    let mut s = sol.clone();
    s.spec = Arc::new(spec);
    s
}

#[test]
fn humanoid_wall_verifies_and_perturbations_fail() {
    let root = builtin_root();
    let sol = solve_example("humanoid_wall.toml", &root);
    assert_verified("humanoid_wall", &sol);
    // The hand pushes on the wall (unilateral) and the feet carry the weight.
    assert!(sol.contacts[2].force_world.y >= -1e-9);
    let model = Arc::clone(&sol.spec.robots[0].model);
    let weight = model.total_mass() * model.gravity().norm();

    // A foot off its plane: the whole robot 1 cm up.
    let mut s = sol.clone();
    s.robots[0].configuration[2] += 0.01;
    assert_fails("robot lifted", &s, CheckKind::ContactOnSurface, "left_foot");

    // A force scaled: the equilibrium no longer holds (the cone and the sign still do).
    let mut s = sol.clone();
    scale_forces(&mut s, "left_foot", 1.2);
    assert_fails("force scaled", &s, CheckKind::EquilibriumForce, "humanoid");
    assert!(!verify(&s, &VerifyTolerances::default()).fails(CheckKind::FrictionCone));

    // A joint outside its limit.
    let mut s = sol.clone();
    let j = model.joint_index("left_knee_joint").unwrap();
    let upper = model.joints()[j].upper;
    s.robots[0].configuration[model.base_repr() + j] = upper + 1e-3;
    assert_fails(
        "joint past its limit",
        &s,
        CheckKind::JointLimits,
        "humanoid",
    );

    // A force outside the friction cone: a tangential push of half the weight.
    let mut s = sol.clone();
    push_corner(&mut s, "right_foot", Vector3::new(0.5 * weight, 0.0, 0.0));
    assert_fails(
        "tangential force",
        &s,
        CheckKind::FrictionCone,
        "right_foot",
    );

    // A pulling (negative normal) force.
    let mut s = sol.clone();
    let f0 = contact(&mut s, "right_foot").point_forces[0].1;
    push_corner(&mut s, "right_foot", Vector3::new(0.0, 0.0, -f0.z - 10.0));
    assert_fails("pulling force", &s, CheckKind::Unilaterality, "right_foot");

    // A link pushed into collision: the robot 0.5 m towards the wall (through it).
    let mut s = sol.clone();
    s.robots[0].configuration[1] -= 0.5;
    assert_fails(
        "through the wall",
        &s,
        CheckKind::EnvironmentCollision,
        "wall",
    );

    // Self-collision: a joint value within its limits that brings two shapes together.
    self_collision_is_caught(&sol);

    // An orientation target met up to a rotation by π about its z axis: a residual made
    // of the axes' cross products, ½ Σ r*ᵢ × rᵢ, vanishes there; the true angle is π.
    let link = model.link_index("right_hand").unwrap();
    let mut data = postura_robot::Data::new(&model);
    model
        .forward_kinematics(&mut data, &sol.robots[0].configuration)
        .unwrap();
    let (r, _) = model.link_placement(&data, link);
    let flip = Matrix3::new(-1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0);
    let task = |rot: Matrix3<f64>| TaskSpec::Frame {
        robot: 0,
        link,
        frame: (Matrix3::identity(), Vector3::zeros()),
        position: None,
        rotation: Some(rot),
    };
    let met = with_spec(&sol, |sp| sp.tasks.push(task(r)));
    let report = verify(&met, &VerifyTolerances::default());
    assert!(report.passed(), "{}", report.summary());
    let target = r * flip;
    let residual: Vector3<f64> = (0..3)
        .map(|i| 0.5 * target.column(i).cross(&r.column(i)))
        .sum();
    assert!(residual.norm() < 1e-12, "the model's residual is zero at π");
    let flipped = with_spec(&sol, |sp| sp.tasks.push(task(target)));
    assert_fails(
        "gripper flipped",
        &flipped,
        CheckKind::TaskRotation,
        "task 0",
    );
    let angle = verify(&flipped, &VerifyTolerances::default())
        .of_kind(CheckKind::TaskRotation)
        .map(|c| c.value)
        .fold(0.0, f64::max);
    assert!((angle - std::f64::consts::PI).abs() < 1e-9, "angle {angle}");
}

/// Scans each joint over its range until the verifier reports a self-collision, and
/// checks that the report names the pair with witness points on both shapes.
fn self_collision_is_caught(sol: &PostureSolution) {
    let model = Arc::clone(&sol.spec.robots[0].model);
    let tol = VerifyTolerances::default();
    for (j, info) in model.joints().iter().enumerate() {
        for k in 0..=8 {
            let q = info.lower + (info.upper - info.lower) * k as f64 / 8.0;
            let mut s = sol.clone();
            s.robots[0].configuration[model.base_repr() + j] = q;
            let report = verify(&s, &tol);
            let failed = report
                .of_kind(CheckKind::SelfCollision)
                .find(|c| !c.passed)
                .cloned();
            if let Some(c) = failed {
                assert!(c.worst.contains(" / "), "names the pair: {}", c.worst);
                let [a, b] = c.witness.expect("witness points");
                assert!(a.iter().chain(b.iter()).all(|v| v.is_finite()));
                assert!(!report.fails(CheckKind::JointLimits));
                return;
            }
        }
    }
    panic!("no joint value within limits brings two shapes into collision");
}

#[test]
fn humanoid_two_hands_verifies() {
    let root = builtin_root();
    let sol = solve_example("humanoid_two_hands.toml", &root);
    let report = assert_verified("humanoid_two_hands", &sol);
    for kind in [
        CheckKind::ContactPosition,
        CheckKind::TaskGaze,
        CheckKind::TaskCom,
        CheckKind::ContactOrientation,
        CheckKind::EnvironmentCollision,
    ] {
        assert!(report.of_kind(kind).count() > 0, "no {}", kind.as_str());
    }
    // A hand off its target by 1 mm.
    let mut s = sol.clone();
    s.contacts[2].point_world.x += 1e-3;
    assert_fails("reported point", &s, CheckKind::ContactReport, "left_hand");
}

#[test]
fn humanoid_surfaces_verifies_with_the_locations_the_solver_chose() {
    let root = builtin_root();
    let sol = solve_example("humanoid_surfaces.toml", &root);
    let report = assert_verified("humanoid_surfaces", &sol);
    assert!(report.of_kind(CheckKind::ContactOrientation).count() >= 2);
    assert!(report.of_kind(CheckKind::ContactInBounds).count() >= 1);
    // The summary says where the solver put the surface contacts.
    let summary = sol.summary();
    assert!(summary.contains("on sphere 'ball' at u = ("), "{summary}");
    assert!(summary.contains("on plane 'step' at u = ("), "{summary}");
    for name in ["left_foot", "right_hand"] {
        let c = sol.contacts.iter().find(|c| c.name == name).unwrap();
        let s = c.surface.as_ref().expect("a surface location");
        assert!((s.point_world - c.point_world).norm() < 1e-6, "{name}");
        // The location is the solver's: it moved from where the contact started.
        let ContactGeometry::OnSurface {
            start: Some(u0), ..
        } = &sol
            .spec
            .contacts
            .iter()
            .find(|x| x.name == name)
            .unwrap()
            .geometry
        else {
            panic!("{name}: not a surface contact with its start");
        };
        let moved: f64 = u0.iter().zip(&s.u).map(|(a, b)| (a - b).abs()).sum();
        assert!(moved > 1e-3, "{name}: u stayed at {u0:?}");
        eprintln!(
            "{name}: {} u = {:?}, point {:?}",
            s.kind, s.u, s.point_world
        );
    }
    let hand = sol
        .contacts
        .iter()
        .find(|c| c.name == "right_hand")
        .unwrap();
    let json = sol.to_json();
    assert_eq!(json["contacts"][2]["surface"]["type"], "sphere");
    assert_eq!(
        json["contacts"][2]["surface"]["u"]
            .as_array()
            .map(|a| a.len()),
        Some(3)
    );
    assert!(
        (hand.normal_world.unwrap() - hand.surface.as_ref().unwrap().normal_world).norm() < 1e-12
    );
    // The ball moved by 1 mm: the hand is off its surface.
    let s = with_spec(&sol, |spec| {
        let o = spec
            .environment
            .iter_mut()
            .find(|o| o.name == "ball")
            .unwrap();
        if let EnvShape::Solid(w) = &mut o.shape {
            w.translation.x += 1e-3;
        }
    });
    assert_fails("ball moved", &s, CheckKind::ContactOnSurface, "right_hand");
    // A reported location 1 mm away from the hand.
    let mut s = sol.clone();
    contact(&mut s, "right_hand")
        .surface
        .as_mut()
        .unwrap()
        .point_world
        .z += 1e-3;
    assert_fails(
        "reported location",
        &s,
        CheckKind::ContactReport,
        "right_hand",
    );
    // A hand force pulling off the ball.
    let mut s = sol.clone();
    scale_forces(&mut s, "right_hand", -1.0);
    assert_fails("pulling hand", &s, CheckKind::Unilaterality, "right_hand");
}

#[test]
fn shared_robot_examples_verify() {
    let Some(root) = robots_root() else {
        return;
    };
    for name in [
        "talos_bar.toml",
        "talos_four_contacts.toml",
        "talos_structure.toml",
        "talos_table.toml",
        "g1_standing.toml",
        "anymal_standing.toml",
    ] {
        let sol = solve_example(name, &root);
        let report = assert_verified(name, &sol);
        if name == "talos_bar.toml" {
            assert_bar_grasp(name, &sol, 0.6);
        }
        if name == "talos_structure.toml" {
            let at = Vector3::new(0.4, -0.3, 0.9);
            assert_structure_push(name, &sol, &report, "right_hand", at);
        }
        if name == "talos_table.toml" {
            assert!(report.of_kind(CheckKind::ContactInBounds).count() > 0);
            assert!(report.of_kind(CheckKind::EnvironmentCollision).count() > 0);
            // The table pushes up on the gripper with 100 N.
            assert_applied_force(&sol, &report, "right_gripper", Vector3::z(), 100.0);
        }
    }
}

#[test]
fn every_example_is_covered() {
    let mut names: Vec<String> = std::fs::read_dir(examples_dir())
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".toml"))
        .collect();
    names.sort();
    let covered = [
        "anymal_standing.toml",
        "g1_standing.toml",
        "humanoid_bar.toml",
        "humanoid_carry_box.toml",
        "humanoid_cube_stack.toml",
        "humanoid_lever.toml",
        "humanoid_push.toml",
        "humanoid_push_box.toml",
        "humanoid_structure.toml",
        "humanoid_surfaces.toml",
        "humanoid_two_hands.toml",
        "humanoid_wall.toml",
        "humanoids_push_hands.toml",
        "infeasible_two_walls.toml",
        "mjcf_ball_humanoid_reach.toml",
        "mjcf_humanoid_reach.toml",
        "talos_bar.toml",
        "talos_carry_box.toml",
        "talos_cube_stack.toml",
        "talos_four_contacts.toml",
        "talos_lever.toml",
        "talos_push_box.toml",
        "talos_structure.toml",
        "talos_table.toml",
        "taloses_push_hands.toml",
    ];
    // The box examples are tested in tests/free_objects.rs, the lever and the two
    // humanoids in tests/robot_contacts.rs.
    assert_eq!(names, covered, "a new example needs a test");
}

#[test]
fn mjcf_humanoid_example_verifies() {
    // The robot file sits beside the example (examples/robots/mjcf_humanoid.xml).
    let sol = solve_example("mjcf_humanoid_reach.toml", &builtin_root());
    assert_verified("mjcf_humanoid_reach.toml", &sol);
    assert_eq!(sol.contacts.len(), 2);
}

#[test]
fn mjcf_ball_joint_example_verifies_and_a_ball_past_its_limit_fails() {
    let name = "mjcf_ball_humanoid_reach.toml";
    let sol = solve_example(name, &builtin_root());
    assert_verified(name, &sol);
    let model = sol.spec.robots[0].model.clone();
    assert_eq!(model.ball_count(), 4);
    let r = &sol.robots[0];
    assert_eq!(r.ball_joints.len(), 4);
    // Each reported quaternion is the configuration's rotation, within its largest angle.
    for (b, (n, q)) in r.ball_joints.iter().enumerate() {
        assert_eq!(n, &model.ball_joints()[b].name);
        let rq = postura_robot::spatial::quat_wxyz_to_matrix(*q);
        assert!(
            (rq - model.ball_rotation(&r.configuration, b)).norm() < 1e-12,
            "{n}"
        );
        let angle = postura_robot::spatial::rotation_angle(&rq);
        assert!(
            angle <= model.ball_joints()[b].max_angle + 1e-8,
            "{n}: {angle}"
        );
    }
    // The result JSON names each ball joint's quaternion.
    let json = sol.to_json();
    assert!(json["robots"][0]["ball_joints"]["left_shoulder"].is_array());
    // The left shoulder turned 10° past its largest angle fails the joint-limit check.
    let mut s = sol.clone();
    let b = model.ball_index("left_shoulder").unwrap();
    let over = model.ball_joints()[b].max_angle + 10f64.to_radians();
    let rot = postura_robot::spatial::axis_angle(&Vector3::x(), over);
    model.set_ball_rotation(&mut s.robots[0].configuration, b, &rot);
    assert_fails(
        "ball past its limit",
        &s,
        CheckKind::JointLimits,
        "humanoid",
    );
    // Ball torques are checked too: with a hip's limits scaled down, the hip fails.
    let weak = with_spec(&sol, |spec| {
        spec.robots[0].torque_bounds = (0..3)
            .map(|k| {
                let j = model.nq() + 3 * model.ball_index("left_hip").unwrap() + k;
                (j, -1.0, 1.0)
            })
            .collect();
    });
    assert_fails("weak hip", &weak, CheckKind::TorqueLimits, "humanoid");
}

#[test]
fn a_passive_mjcf_joint_holds_no_torque() {
    // The MJCF example without the left elbow's motor: that joint is passive, so the
    // solution must hang the forearm where gravity needs no elbow torque.
    let dir = std::env::temp_dir().join(format!("postura-passive-{}", std::process::id()));
    std::fs::create_dir_all(dir.join("robots")).unwrap();
    let xml = std::fs::read_to_string(examples_dir().join("robots/mjcf_humanoid.xml")).unwrap();
    let motor = r#"    <motor name="left_elbow" joint="left_elbow" gear="40"/>
"#;
    assert!(xml.contains(motor));
    std::fs::write(dir.join("robots/mjcf_humanoid.xml"), xml.replace(motor, "")).unwrap();
    let scenario =
        std::fs::read_to_string(examples_dir().join("mjcf_humanoid_reach.toml")).unwrap();
    std::fs::write(dir.join("passive.toml"), scenario).unwrap();
    let spec = load_scenario(&dir.join("passive.toml"), &ScenarioOptions::default()).unwrap();
    let model = spec.robots[0].model.clone();
    let elbow = model.joint_index("left_elbow").unwrap();
    assert_eq!(model.joints()[elbow].effort, 0.0);
    assert!(model.warnings().iter().any(|w| w.contains("left_elbow")));
    let sol = spec.build().unwrap().solve();
    assert_verified("passive elbow", &sol);
    // Inverse statics recomputed at the solution: the elbow carries (almost) nothing.
    let mut data = postura_robot::Data::new(&model);
    model
        .forward_kinematics(&mut data, &sol.robots[0].configuration)
        .unwrap();
    let tau = model.static_torques(&mut data, &[]).unwrap();
    let t = tau[model.joint_tangent_index(elbow)];
    assert!(t.abs() < 1e-5, "left elbow torque {t} N·m");
    // The same posture with the elbow bent 0.3 rad more fails the torque check.
    let mut s = sol.clone();
    s.robots[0].configuration[model.joint_repr_index(elbow)] -= 0.3;
    assert_fails(
        "bent passive elbow",
        &s,
        CheckKind::TorqueLimits,
        "humanoid",
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn infeasible_example_fails_with_a_clear_status() {
    let root = builtin_root();
    let sol = solve_example("infeasible_two_walls.toml", &root);
    assert!(!sol.status.is_converged());
    assert!(!sol.message.is_empty());
    assert!(sol.max_constraint_violation > 1e-3);
    let report = verify(&sol, &VerifyTolerances::default());
    assert!(!report.passed(), "an infeasible posture cannot verify");
}

#[test]
fn default_scenario_is_the_wall_example() {
    let text = std::fs::read_to_string(examples_dir().join("humanoid_wall.toml")).unwrap();
    assert_eq!(text, postura_posture::DEFAULT_SCENARIO);
}

/// The force that the environment applies to contact `name`, recomputed from the result's
/// point forces, is `value` ± 1e-6 N along `direction`, and the verifier checked it.
fn assert_applied_force(
    sol: &PostureSolution,
    report: &VerificationReport,
    name: &str,
    direction: Vector3<f64>,
    value: f64,
) {
    let c = sol.contacts.iter().find(|c| c.name == name).unwrap();
    let f: Vector3<f64> = if c.point_forces.is_empty() {
        c.force_world
    } else {
        c.point_forces.iter().map(|(_, f)| f).sum()
    };
    let along = f.dot(&direction);
    assert!(
        (along - value).abs() < 1e-6,
        "{name}: {along} N, not {value} N"
    );
    let checks: Vec<_> = report.of_kind(CheckKind::TaskForce).collect();
    assert_eq!(checks.len(), 1, "one force check");
    assert!(checks[0].passed);
}

#[test]
fn humanoid_pushes_the_wall_with_100_newtons() {
    let sol = solve_example("humanoid_push.toml", &builtin_root());
    let report = assert_verified("humanoid_push.toml", &sol);
    assert_applied_force(&sol, &report, "right_hand", Vector3::y(), 100.0);
    // The torque limits hold at that push (checked by inverse statics in the verifier).
    assert!(report.of_kind(CheckKind::TorqueLimits).all(|c| c.passed));
}

/// The structure pushes back on the fixed hand with 100 N along −x and nothing across
/// (the hand applies 100 N along +x at the given point), its point where the scenario
/// puts it, every force task check passed.
fn assert_structure_push(
    name: &str,
    sol: &PostureSolution,
    report: &VerificationReport,
    hand: &str,
    at: Vector3<f64>,
) {
    let c = sol.contacts.iter().find(|c| c.name == hand).unwrap();
    assert!(
        (c.force_world - Vector3::new(-100.0, 0.0, 0.0)).norm() < 1e-6,
        "{name}: {:?}",
        c.force_world
    );
    assert!(
        (c.point_world - at).norm() < 1e-6,
        "{name}: at {:?}",
        c.point_world
    );
    assert_eq!(report.of_kind(CheckKind::TaskForce).count(), 3);
    assert!(report.of_kind(CheckKind::TaskForce).all(|c| c.passed));
    let beam = sol.contacts.iter().find(|c| c.name == "left_hand").unwrap();
    assert_eq!(
        beam.surface.as_ref().map(|s| s.object.as_str()),
        Some("beam")
    );
}

#[test]
fn humanoid_applies_100_newtons_at_a_point_of_a_structure() {
    let sol = solve_example("humanoid_structure.toml", &builtin_root());
    let report = assert_verified("humanoid_structure.toml", &sol);
    assert_structure_push(
        "humanoid_structure.toml",
        &sol,
        &report,
        "right_hand",
        Vector3::new(0.5, -0.2, 1.05),
    );
}

/// The grasp on the bar: a location inside the segment, the grip on it, 60 N up.
fn assert_bar_grasp(name: &str, sol: &PostureSolution, half_length: f64) {
    let c = sol
        .contacts
        .iter()
        .find(|c| c.name == "right_grip")
        .unwrap();
    let s = c.surface.as_ref().expect("a location on the bar");
    assert_eq!(s.kind, "segment", "{name}");
    assert!(s.u[0].abs() <= half_length + 1e-9, "{name}: u = {:?}", s.u);
    assert!((s.point_world - c.point_world).norm() < 1e-6, "{name}");
    assert!(
        (c.force_world.z - 60.0).abs() < 1e-6,
        "{name}: {:?}",
        c.force_world
    );
}

#[test]
fn humanoid_grips_a_bar_where_the_solver_chooses() {
    let sol = solve_example("humanoid_bar.toml", &builtin_root());
    assert_verified("humanoid_bar.toml", &sol);
    assert_bar_grasp("humanoid_bar.toml", &sol, 0.6);
}

#[test]
fn a_force_cost_pulls_the_push_towards_its_value() {
    // The push example with its 100 N task replaced by the cost w (f·y − 100)²: the
    // reached force is reported and near 100 N (a cost, so not exactly).
    let path = examples_dir().join("humanoid_push.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let text = text.split("[[task]]").next().unwrap().to_string()
        + "[[cost]]\ntype = \"force\"\ncontact = \"right_hand\"\ndirection = [0, 1, 0]\nvalue = 100.0\nweight = 1.0\n";
    let opts = ScenarioOptions { robots_root: None };
    let spec = postura_posture::parse_scenario(&text, "push_cost.toml", &opts).unwrap();
    let mut problem = spec.build().unwrap();
    let sol = problem.solve();
    assert_verified("push with a force cost", &sol);
    let c = sol
        .contacts
        .iter()
        .find(|c| c.name == "right_hand")
        .unwrap();
    eprintln!("reached force along y: {:.3} N", c.force_world.y);
    assert!((c.force_world.y - 100.0).abs() < 1.0, "{:?}", c.force_world);
}

#[test]
fn a_force_task_without_torque_limits_is_refused() {
    let path = examples_dir().join("humanoid_push.toml");
    let text = std::fs::read_to_string(&path)
        .unwrap()
        .replace("torque_limits = true", "torque_limits = false");
    let spec =
        postura_posture::parse_scenario(&text, "push.toml", &ScenarioOptions::default()).unwrap();
    let err = spec.build().unwrap_err().to_string();
    assert!(err.contains("needs torque limits"), "{err}");
    assert!(err.contains("right_hand"), "{err}");
}
