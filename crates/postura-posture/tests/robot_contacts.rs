//! Robots in contact with each other (paper Sec. V-B): two humanoids pushing hand to hand
//! and a humanoid pushing a lever (a fixed-base robot whose torque bounds impose 20 N·m),
//! solved and passed by the verifier; the applied forces, the equal and opposite
//! wrenches, each robot's equilibrium and the lever's torque are recomputed here from the
//! result alone; bad robot–robot contacts are refused with the key named.
use nalgebra::Vector3;
use postura_posture::{
    load_scenario, parse_scenario, verify, CheckKind, PostureSolution, ScenarioOptions,
    VerifyTolerances,
};
use postura_robot::{Data, ExternalWrench};
use std::path::PathBuf;

fn examples_dir() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../examples"))
}

fn solve_example(name: &str, root: PathBuf) -> PostureSolution {
    let opts = ScenarioOptions {
        robots_root: Some(root),
    };
    let spec = load_scenario(&examples_dir().join(name), &opts).unwrap_or_else(|e| panic!("{e}"));
    let mut problem = spec.build().unwrap_or_else(|e| panic!("{name}: {e}"));
    let sol = problem.solve();
    eprintln!("{name}: {}", sol.summary());
    assert!(sol.status.is_converged(), "{name}: {}", sol.summary());
    let report = verify(&sol, &VerifyTolerances::default());
    assert!(report.passed(), "{name}: {}", report.summary());
    for kind in [
        CheckKind::ContactPosition,
        CheckKind::TorqueLimits,
        CheckKind::RobotCollision,
        CheckKind::EquilibriumForce,
    ] {
        assert!(
            report.of_kind(kind).count() > 0,
            "{name}: no {kind:?} check"
        );
    }
    sol
}

/// The joint torques of robot `ri` by inverse statics from the result: its own contacts'
/// reported point forces, and the opposites of the forces of the contacts of other robots
/// on its link `other_link` (at the points where those contacts act).
fn torques(sol: &PostureSolution, ri: usize, reactions: &[(&str, &str)]) -> Vec<f64> {
    let rs = &sol.spec.robots[ri];
    let model = &rs.model;
    let mut data = Data::new(model);
    model
        .forward_kinematics(&mut data, &sol.robots[ri].configuration)
        .unwrap();
    let mut wrenches = Vec::new();
    for c in &sol.contacts {
        let link = model.link_index(&c.link).ok();
        let reaction = reactions.iter().find(|(name, _)| *name == c.name);
        let (link, sign) = match (c.robot == rs.name, reaction) {
            (true, _) => (link.unwrap(), 1.0),
            (false, Some((_, l))) => (model.link_index(l).unwrap(), -1.0),
            (false, None) => continue,
        };
        let pts = if c.point_forces.is_empty() {
            vec![(c.point_world, c.force_world)]
        } else {
            c.point_forces.clone()
        };
        for (k, (p, f)) in pts.iter().enumerate() {
            let couple = if k == 0 && c.point_forces.is_empty() {
                sign * c.torque_world
            } else {
                Vector3::zeros()
            };
            wrenches.push(
                ExternalWrench::from_world_point(model, &data, link, *p, sign * f, couple).unwrap(),
            );
        }
    }
    model.static_torques(&mut data, &wrenches).unwrap().to_vec()
}

#[test]
fn two_humanoids_push_hand_to_hand() {
    let reactions = [("right_hands", "left_hand"), ("left_hands", "right_hand")];
    assert_hand_to_hand(
        "humanoids_push_hands.toml",
        examples_dir(),
        40.0,
        &reactions,
    );
}

#[test]
fn two_taloses_push_hand_to_hand() {
    let Some(root) = robots_root() else { return };
    let reactions = [
        ("right_hands", "gripper_left_base_link"),
        ("left_hands", "gripper_right_base_link"),
    ];
    assert_hand_to_hand("taloses_push_hands.toml", root, 20.0, &reactions);
}

fn robots_root() -> Option<PathBuf> {
    match std::env::var_os("POSTURA_ROBOTS") {
        Some(r) => Some(PathBuf::from(r)),
        None => postura_robot::shared_data_for_tests("robots"),
    }
}

/// The second robot pushes each hand of the first back (−x) with `push` N and nothing
/// vertically; each robot's inverse statics balances, the second's only with the
/// opposites of the hand forces; the contact points are at the second robot's frames.
fn assert_hand_to_hand(name: &str, root: PathBuf, push: f64, reactions: &[(&str, &str)]) {
    let sol = solve_example(name, root);
    for (contact, _) in reactions {
        let c = sol.contacts.iter().find(|c| c.name == *contact).unwrap();
        assert!(
            (c.force_world.x + push).abs() < 1e-6,
            "{contact}: {:?}",
            c.force_world
        );
        assert!(
            c.force_world.z.abs() < 1e-6,
            "{contact}: {:?}",
            c.force_world
        );
    }
    for (ri, r) in [(0, &[][..]), (1, reactions)] {
        let tau = torques(&sol, ri, r);
        let base: f64 = tau[..6].iter().map(|t| t.abs()).fold(0.0, f64::max);
        assert!(
            base < 1e-6,
            "{name}: robot {ri}: base wrench residual {base}"
        );
    }
    // Without the reactions the second robot is not in equilibrium.
    let tau = torques(&sol, 1, &[]);
    assert!(tau[..3].iter().map(|t| t * t).sum::<f64>().sqrt() > push);
    let rs = &sol.spec.robots[1];
    let mut data = Data::new(&rs.model);
    rs.model
        .forward_kinematics(&mut data, &sol.robots[1].configuration)
        .unwrap();
    for (contact, _) in reactions {
        let spec_c = sol
            .spec
            .contacts
            .iter()
            .find(|c| c.name == *contact)
            .unwrap();
        let postura_posture::ContactGeometry::OnRobot { link, frame, .. } = &spec_c.geometry else {
            panic!("{contact} is a contact between robots")
        };
        let p = rs.model.link_point_world(&data, *link, &frame.1);
        let c = sol.contacts.iter().find(|c| c.name == *contact).unwrap();
        assert!((p - c.point_world).norm() < 1e-6, "{name}: {contact}");
    }
}

#[test]
fn a_humanoid_holds_a_lever_at_20_newton_metres() {
    assert_lever_at_20_newton_metres("humanoid_lever.toml", examples_dir());
}

#[test]
fn talos_holds_a_lever_at_20_newton_metres() {
    let Some(root) = robots_root() else { return };
    // The lever's file sits beside the example (examples/robots/lever.urdf).
    assert_lever_at_20_newton_metres("talos_lever.toml", root);
}

fn assert_lever_at_20_newton_metres(name: &str, root: PathBuf) {
    let sol = solve_example(name, root);
    // The lever's joint torque by inverse statics of the lever, from the hands' forces.
    let reactions = [("left_grip", "bar"), ("right_grip", "bar")];
    let tau = torques(&sol, 1, &reactions);
    assert_eq!(tau.len(), 1);
    assert!((tau[0] - 20.0).abs() < 1e-6, "lever torque {}", tau[0]);
    // The grips are on the bar within its sliding range, their forces across it.
    let rs = &sol.spec.robots[1];
    let mut data = Data::new(&rs.model);
    rs.model
        .forward_kinematics(&mut data, &sol.robots[1].configuration)
        .unwrap();
    let bar = rs.model.link_index("bar").unwrap();
    let (r, o) = rs.model.link_placement(&data, bar);
    let axis = r.column(0).into_owned();
    for (name, _) in reactions {
        let c = sol.contacts.iter().find(|c| c.name == name).unwrap();
        let d = c.point_world - o;
        let along = d.dot(&axis);
        assert!(
            (along + 0.4).abs() <= 0.15 + 1e-6,
            "{name} at {along} m along the bar"
        );
        assert!((d - axis * along).norm() < 1e-6, "{name} off the bar");
        assert!(
            c.force_world.dot(&axis).abs() < 1e-6,
            "{name} pushes along the bar"
        );
    }
    // The humanoid's own inverse statics balances (its equilibrium).
    let tau = torques(&sol, 0, &[]);
    assert!(tau[..6].iter().all(|t| t.abs() < 1e-6), "{:?}", &tau[..6]);
}

fn error_of(text: &str) -> String {
    match parse_scenario(text, "bad.toml", &ScenarioOptions::default()) {
        Ok(spec) => match spec.build() {
            Ok(_) => panic!("accepted:\n{text}"),
            Err(e) => e.to_string(),
        },
        Err(e) => e.to_string(),
    }
}

#[test]
fn bad_robot_contacts_are_refused_with_the_key_named() {
    let two = "[[robot]]\nname = \"a\"\nurdf = \"builtin:humanoid\"\n\n[[robot]]\nname = \"b\"\nurdf = \"builtin:humanoid\"\n\n";
    let contact = |extra: &str| {
        format!("{two}[[contact]]\nname = \"c\"\nrobot = \"a\"\nlink = \"right_hand\"\ntype = \"robot\"\n{extra}")
    };
    let cases = [
        ("other_link = \"left_hand\"\n", "'c'.other_robot", "required"),
        ("other_robot = \"a\"\nother_link = \"left_hand\"\n", "'c'.other_robot", "same robot"),
        ("other_robot = \"b\"\n", "'c'.other_link", "required"),
        ("other_robot = \"b\"\nother_link = \"wing\"\n", "'c'.other_link", "no link 'wing'"),
        ("other_robot = \"b\"\nother_link = \"left_hand\"\nslide = -1\n", "'c'.slide", "positive"),
        ("other_robot = \"b\"\nother_link = \"left_hand\"\nwrench = \"wrench\"\n", "'c'.bilateral", "bilateral"),
        ("other_robot = \"b\"\nother_link = \"left_hand\"\nbilateral = true\nwrench = \"wrench\"\nslide = 0.1\n", "'c'.slide", "couple"),
        ("other_robot = \"b\"\nother_link = \"left_hand\"\nposition = [0, 0, 1]\n", "'c'.position", ""),
    ];
    for (extra, key, what) in cases {
        let e = error_of(&contact(extra));
        assert!(e.contains(key) && e.contains(what), "{extra}: {e}");
    }
    let bounds =
        "[[robot]]\nname = \"a\"\nurdf = \"builtin:humanoid\"\ntorque_bounds = { knee = [1, 2] }\n";
    let e = error_of(bounds);
    assert!(
        e.contains("robot[0] 'a'.torque_bounds.knee") && e.contains("unknown joint"),
        "{e}"
    );
    let off = "[[robot]]\nname = \"a\"\nurdf = \"builtin:humanoid\"\ntorque_limits = false\ntorque_bounds = { left_knee_joint = [1, 2] }\n";
    let e = error_of(off);
    assert!(
        e.contains("torque_bounds") && e.contains("torque_limits = true"),
        "{e}"
    );
    let reversed = "[[robot]]\nname = \"a\"\nurdf = \"builtin:humanoid\"\ntorque_bounds = { left_knee_joint = [2, 1] }\n";
    let e = error_of(reversed);
    assert!(e.contains("lower ≤ upper"), "{e}");
}
