//! Postures whose contact locations the solver chooses (paper Sec. V-A), solved and passed
//! by the independent verifier: the built-in humanoid gripping a bar (a segment, the grasp
//! point along it chosen) with one hand and pushing on a rounded crate (a superellipsoid,
//! eq. 33) with the other; Talos with a gripper on a ball (a friction pyramid) and a foot
//! on a bounded plane.
use postura_posture::{
    parse_scenario, verify, CheckKind, PostureSolution, ScenarioOptions, VerifyTolerances,
};
use std::path::PathBuf;

fn solve(text: &str, root: Option<PathBuf>) -> PostureSolution {
    let opts = ScenarioOptions { robots_root: root };
    let spec = parse_scenario(text, "test.toml", &opts).unwrap_or_else(|e| panic!("{e}"));
    let mut problem = spec.build().unwrap_or_else(|e| panic!("{e}"));
    let sol = problem.solve();
    assert!(sol.status.is_converged(), "{}", sol.summary());
    let report = verify(&sol, &VerifyTolerances::default());
    assert!(report.passed(), "{}", report.summary());
    assert!(report.of_kind(CheckKind::ContactOnSurface).count() > 0);
    sol
}

fn location(sol: &PostureSolution, name: &str) -> Vec<f64> {
    let c = sol.contacts.iter().find(|c| c.name == name).unwrap();
    let s = c.surface.as_ref().expect("a surface location");
    assert!((s.point_world - c.point_world).norm() < 1e-6, "{name}");
    eprintln!(
        "{name}: {} u = {:?} at {:?}, force {:?}",
        s.kind, s.u, s.point_world, c.force_world
    );
    s.u.clone()
}

#[test]
fn humanoid_grips_a_bar_and_pushes_on_a_superellipsoid() {
    let text = r#"
[solver]
hessian_update = "bfgs"

[[robot]]
name = "humanoid"
urdf = "builtin:humanoid"
initial_posture = "half_sitting"
torque_limits = true

[[object]]
name = "ground"
type = "plane"
point = [0, 0, 0]
normal = [0, 0, 1]

[[object]]
name = "bar"
type = "segment"
a = [0.3, 0.0, 1.1]
b = [0.3, 0.6, 1.1]

[[object]]
name = "crate"
type = "superellipsoid"
center = [0.45, -0.4, 0.6]
half_extents = [0.2, 0.2, 0.2]
exponents = [8, 8]

[[contact]]
name = "left_foot"
link = "left_sole"
type = "planar"
surface = "ground"
sole = [0.1, 0.05]

[[contact]]
name = "right_foot"
link = "right_sole"
type = "planar"
surface = "ground"
sole = [0.1, 0.05]

[[contact]]
name = "left_hand"
link = "left_hand"
type = "surface"
surface = "bar"

[[contact]]
name = "right_hand"
link = "right_hand"
type = "surface"
surface = "crate"
friction = 0.8

[[cost]]
type = "posture"
"#;
    let sol = solve(text, None);
    let s = location(&sol, "left_hand");
    assert!(s[0].abs() < 0.3 + 1e-9, "grasp point on the bar: {s:?}");
    let u = location(&sol, "right_hand");
    assert!((u.iter().map(|x| x * x).sum::<f64>() - 1.0).abs() < 1e-9);
}

#[test]
fn talos_gripper_on_a_ball_and_a_foot_on_a_bounded_plane() {
    let Some(root) = postura_robot::shared_data_for_tests("robots") else {
        return;
    };
    let text = r#"
[solver]
hessian_update = "bfgs"

[[robot]]
name = "talos"
urdf = "talos_data/robots/talos_reduced.urdf"
srdf = "talos_data/srdf/talos.srdf"
initial_posture = "half_sitting"
torque_limits = true

[[object]]
name = "ground"
type = "plane"
point = [0, 0, 0]
normal = [0, 0, 1]

[[object]]
name = "tile"
type = "plane"
point = [0.1, 0.15, 0]
normal = [0, 0, 1]
half_extents = [0.3, 0.2]

[[object]]
name = "ball"
type = "sphere"
center = [0.45, -0.45, 0.8]
radius = 0.2

[[contact]]
name = "left_foot"
link = "left_sole_link"
type = "surface"
surface = "tile"
sole = [0.1, 0.06]

[[contact]]
name = "right_foot"
link = "right_sole_link"
type = "planar"
surface = "ground"
sole = [0.1, 0.06]

[[contact]]
name = "right_gripper"
link = "gripper_right_base_link"
type = "surface"
surface = "ball"
friction = 0.5

[[cost]]
type = "posture"
"#;
    let sol = solve(text, Some(root));
    location(&sol, "left_foot");
    location(&sol, "right_gripper");
}
