//! The posture problem's derivatives against central finite differences through the
//! manifold retraction (every constraint and cost, robot and force columns), scenario
//! errors naming file, line and field, and the Rust builder API.
use nalgebra::DMatrix;
use postura_manifold::Manifold;
use postura_posture::{parse_scenario, ScenarioOptions, DEFAULT_SCENARIO};

/// Checks the whole problem's Jacobian and gradient at a perturbed initial point.
fn check_problem_derivatives(text: &str) {
    check_problem_derivatives_in(text, "test.toml");
}

/// [`check_problem_derivatives`] for a scenario read from `file` (its robot paths are
/// relative to it).
fn check_problem_derivatives_in(text: &str, file: &str) {
    let spec = parse_scenario(text, file, &ScenarioOptions::default()).unwrap();
    let mut pp = spec.build().unwrap();
    let problem = pp.problem_mut();
    let m = problem.manifold().clone();
    let n = m.tangent_size();
    let rows = problem.constraint_rows();
    // A generic point: the initial point moved along a fixed pseudo-random direction.
    let x0 = problem.initial_point().to_vec();
    let z: Vec<f64> = (0..n).map(|i| 0.03 * ((i as f64 * 1.7).sin())).collect();
    let mut x = vec![0.0; x0.len()];
    m.retract(&x0, &z, &mut x);
    let mut c = vec![0.0; rows];
    let mut grad = vec![0.0; n];
    let mut jac = DMatrix::zeros(rows, n);
    problem.evaluate_all(&x, &mut c, &mut grad, &mut jac, None);
    let h = 1e-6;
    let (mut cp, mut cm) = (vec![0.0; rows], vec![0.0; rows]);
    let (mut xp, mut xm) = (x.clone(), x.clone());
    let mut worst = (0.0, String::new());
    for j in 0..n {
        let mut e = vec![0.0; n];
        e[j] = h;
        m.retract(&x, &e, &mut xp);
        e[j] = -h;
        m.retract(&x, &e, &mut xm);
        let fp = problem.evaluate_values(&xp, &mut cp);
        let fm = problem.evaluate_values(&xm, &mut cm);
        let g = (fp - fm) / (2.0 * h);
        let err = (g - grad[j]).abs() / (1.0 + g.abs());
        if err > worst.0 {
            worst = (err, format!("cost gradient column {j}: {} vs {g}", grad[j]));
        }
        for r in 0..rows {
            let d = (cp[r] - cm[r]) / (2.0 * h);
            let mut err = (d - jac[(r, j)]).abs() / (1.0 + d.abs());
            let name = problem.constraint_name_of_row(r).unwrap_or("?");
            if matches!(
                name,
                "environment collision"
                    | "object collision"
                    | "object environment collision"
                    | "robot collision"
            ) {
                // Box and mesh distances come from parry's GJK/EPA, accurate to ~1e-5 m:
                // their finite differences are noisier.
                err /= 20.0;
            }
            if err > worst.0 {
                let name = problem.constraint_name_of_row(r).unwrap_or("?").to_string();
                worst = (
                    err,
                    format!("row {r} ({name}) column {j}: {} vs {d}", jac[(r, j)]),
                );
            }
        }
    }
    assert!(
        worst.0 < 1e-5,
        "worst derivative error {:.2e}: {}",
        worst.0,
        worst.1
    );
}

#[test]
fn default_problem_derivatives_match_finite_differences() {
    check_problem_derivatives(DEFAULT_SCENARIO);
}

#[test]
fn ball_joint_problem_derivatives_match_finite_differences() {
    // Ball joints as SO(3) variables: their columns in the statics and torque rows, the
    // kinematic tasks, self-collision, the posture cost and the angle limits.
    let examples = concat!(env!("CARGO_MANIFEST_DIR"), "/../../examples");
    let path = format!("{examples}/mjcf_ball_humanoid_reach.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    check_problem_derivatives_in(&text, &path);
    let spec = parse_scenario(&text, &path, &ScenarioOptions::default()).unwrap();
    let pp = spec.build().unwrap();
    let names: Vec<&str> = (0..pp.problem().constraint_rows())
        .filter_map(|r| pp.problem().constraint_name_of_row(r))
        .collect();
    assert_eq!(names.iter().filter(|n| n.ends_with("hip limit")).count(), 2);
    assert_eq!(
        names
            .iter()
            .filter(|n| n.ends_with("shoulder limit"))
            .count(),
        2
    );
}

#[test]
fn free_object_derivatives_match_finite_differences() {
    // The humanoid carrying a free box on its surface (location variables on S² of a
    // moving surface), the box's equilibrium, its collisions with the robot and with a
    // fixed table, a fixed superellipsoid (its collision hull) and the ground, and both
    // object-placement costs.
    let text = r#"
[[robot]]
name = "h"
urdf = "builtin:humanoid"
initial_posture = "half_sitting"
torque_limits = true

[[object]]
name = "ground"
type = "plane"
point = [0, 0, 0]
normal = [0, 0, 1]
collision = 0.01

[[object]]
name = "table"
type = "box"
center = [0.6, 0, 0.3]
half_extents = [0.1, 0.3, 0.3]
collision = 0.01

[[object]]
name = "box"
type = "superellipsoid"
center = [0.35, 0, 0.85]
rotation_wxyz = [0.9, 0.1, 0.2, 0.3]
half_extents = [0.12, 0.16, 0.1]
exponents = [4, 6]
mass = 2.0
center_of_mass = [0.01, -0.02, 0.03]
collision = 0.005

[[object]]
name = "ball"
type = "sphere"
center = [0.3, -0.4, 1.0]
radius = 0.1
mass = 0.5
collision = 0.005

[[object]]
name = "crate"
type = "superellipsoid"
center = [0.3, 0.5, 0.4]
half_extents = [0.1, 0.1, 0.2]
exponents = [4, 4]
collision = 0.01

[[contact]]
name = "lf"
link = "left_sole"
type = "planar"
surface = "ground"
sole = [0.1, 0.05]
friction = 0.7

[[contact]]
name = "rf"
link = "right_sole"
type = "planar"
surface = "ground"
sole = [0.1, 0.05]
friction = 0.7

[[contact]]
name = "lh"
link = "left_hand"
type = "surface"
surface = "box"
friction = 0.7

[[contact]]
name = "rh"
link = "right_hand"
type = "surface"
surface = "box"
friction = 0.7
cone = "exact"

[[contact]]
name = "rh_ball"
link = "right_forearm"
type = "surface"
surface = "ball"
bilateral = true
wrench = "wrench"

[[cost]]
type = "object_position"
object = "box"
position = [0.3, 0.1, 0.9]
weight = 3.0

[[cost]]
type = "object_position"
object = "ball"
direction = [1, 1, 0]
weight = 2.0
"#;
    check_problem_derivatives(text);
}

#[test]
fn smooth_mesh_contact_derivatives_match_finite_differences() {
    // A foot and a hand anywhere on the Catmull–Clark limit surface of the cube stack
    // (locations on S², rays from its star centre), the mesh turned and placed.
    let text = r#"
[[robot]]
name = "h"
urdf = "builtin:humanoid"
initial_posture = "half_sitting"
initial_base = { translation = [0.4, 0.0, 1.05], rotation_wxyz = [1, 0, 0, 0] }

[[object]]
name = "stack"
type = "smooth_mesh"
file = "meshes/cube_stack.obj"
center = [0.25, -0.6, 0.0]
rotation_wxyz = [0.99, 0.0, 0.0, 0.1]
star_center = [0.6, 0.6, 0.15]

[[contact]]
name = "lf"
link = "left_sole"
type = "surface"
surface = "stack"
friction = 0.7

[[contact]]
name = "rh"
link = "right_hand"
type = "surface"
surface = "stack"
friction = 0.7
cone = "exact"
"#;
    let examples = concat!(env!("CARGO_MANIFEST_DIR"), "/../../examples/x.toml");
    let text = text.replace(
        "meshes/cube_stack.obj",
        &std::path::Path::new(examples)
            .with_file_name("meshes/cube_stack.obj")
            .display()
            .to_string(),
    );
    check_problem_derivatives(&text);
}

#[test]
fn force_cost_derivatives_match_finite_differences() {
    // The push example with its force task replaced by the three force costs (a component
    // in the contact frame, the magnitude, the couple of a sole).
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../examples/humanoid_push.toml"
    );
    let text = std::fs::read_to_string(path).unwrap();
    let text = text.split("[[task]]").next().unwrap().to_string()
        + r#"
[[cost]]
type = "force"
contact = "right_hand"
direction = [0.3, 1, 0.2]
expressed_in = "contact"
value = 60.0
weight = 1e-3

[[cost]]
type = "force_magnitude"
contact = "right_hand"
value = 80.0
weight = 1e-3

[[cost]]
type = "couple"
contact = "left_foot"
direction = [0, 0, 1]
value = 3.0
weight = 1e-2
"#;
    check_problem_derivatives(&text);
}

#[test]
fn box_face_contact_derivatives_match_finite_differences() {
    // Palms flat on two faces of a free box (bounded-plane locations moving with the box,
    // corners inside the faces), friction pyramid and exact cone along the palm frames.
    let text = r#"

[[robot]]
name = "humanoid"
urdf = "builtin:humanoid"
initial_posture = "half_sitting"
torque_limits = true
self_collision = 0.005

[[object]]
name = "ground"
type = "plane"
point = [0, 0, 0]
normal = [0, 0, 1]
collision = 0.005

[[object]]
name = "box"
type = "box"
center = [0.35, 0, 0.85]
half_extents = [0.1, 0.15, 0.1]
mass = 2.0
collision = 0.005

[[contact]]
name = "left_foot"
link = "left_sole"
type = "planar"
surface = "ground"
sole = [0.1, 0.05]
friction = 0.7

[[contact]]
name = "right_foot"
link = "right_sole"
type = "planar"
surface = "ground"
sole = [0.1, 0.05]
friction = 0.7

[[contact]]
name = "left_hand"
link = "left_hand"
type = "surface"
surface = "box"
face = "+y"
sole = [0.03, 0.03]
frame_rotation_wxyz = [0.7071067811865476, -0.7071067811865476, 0, 0]
friction = 0.7

[[contact]]
name = "right_hand"
link = "right_hand"
type = "surface"
surface = "box"
face = "-y"
sole = [0.03, 0.03]
cone = "exact"
frame_rotation_wxyz = [0.7071067811865476, 0.7071067811865476, 0, 0]
friction = 0.7

[[cost]]
type = "object_position"
object = "box"
position = [0.35, 0, 0.85]
weight = 100.0

[[cost]]
type = "posture"
weight = 1.0

[[cost]]
type = "forces"
weight = 1e-5
"#;
    check_problem_derivatives(text);
}

#[test]
fn robot_contact_derivatives_match_finite_differences() {
    // Two humanoids with a hand-to-hand contact (position and orientation) and a sliding
    // grip of one on the other's forearm (its reaction at a moving point in the second
    // robot's inverse statics), the second robot's torque bounds, their collisions, and
    // both equilibrium forms (the first on the graph: no torque limits).
    let text = r#"
[[robot]]
name = "a"
urdf = "builtin:humanoid"
initial_posture = "half_sitting"
torque_limits = false
self_collision = 0.005

[[robot]]
name = "b"
urdf = "builtin:humanoid"
initial_posture = "half_sitting"
torque_limits = true
torque_bounds = { right_elbow_joint = [-5, 12] }
initial_base = { translation = [0.8, 0.1, 0.75], rotation_wxyz = [0.1, 0, 0, 1] }

[[object]]
name = "ground"
type = "plane"
point = [0, 0, 0]
normal = [0, 0, 1]

[[contact]]
name = "af"
robot = "a"
link = "left_sole"
type = "planar"
surface = "ground"
sole = [0.1, 0.05]
friction = 0.7

[[contact]]
name = "bf"
robot = "b"
link = "right_sole"
type = "planar"
surface = "ground"
sole = [0.1, 0.05]
friction = 0.7

[[contact]]
name = "hands"
robot = "a"
link = "right_hand"
type = "robot"
other_robot = "b"
other_link = "left_hand"
other_frame_rotation_wxyz = [0.9, 0.1, 0.3, 0.2]
friction = 0.6
cone = "exact"

[[contact]]
name = "grip"
robot = "a"
link = "left_hand"
type = "robot"
other_robot = "b"
other_link = "right_forearm"
other_offset = [0.02, 0.01, -0.1]
orientation = false
slide = 0.1
bilateral = true
"#;
    // The robots keep apart (rows of their own) although only the first has a
    // self-collision threshold.
    let spec = parse_scenario(text, "test.toml", &ScenarioOptions::default()).unwrap();
    let pp = spec.build().unwrap();
    let blocks: Vec<String> = pp
        .problem()
        .constraint_blocks()
        .into_iter()
        .map(|b| b.0)
        .collect();
    assert!(
        blocks.contains(&"robot collision".to_string()),
        "{blocks:?}"
    );
    check_problem_derivatives(text);
}

#[test]
fn all_function_kinds_derivatives_match_finite_differences() {
    // Exact cones, fixed contacts with orientation, a bilateral wrench, CoM, gaze,
    // frame tasks, a bounded surface, a box obstacle, torque and desired-force costs.
    let text = r#"
[[robot]]
name = "h"
urdf = "builtin:humanoid"
self_collision = 0.005

[[object]]
name = "ground"
type = "plane"
point = [0, 0, 0]
normal = [0, 0, 1]
half_extents = [1.0, 0.8]
collision = 0.005

[[object]]
name = "block"
type = "box"
center = [0.6, 0.0, 0.3]
half_extents = [0.1, 0.2, 0.3]
collision = 0.01

[[object]]
name = "ball"
type = "sphere"
center = [0.5, 0.5, 1.0]
radius = 0.1
collision = 0.01

[[contact]]
name = "lf"
link = "left_sole"
type = "planar"
surface = "ground"
sole = [0.1, 0.05]
cone = "exact"

[[contact]]
name = "rf"
link = "right_sole"
type = "fixed"
position = [0.0, -0.1, 0.0]
rotation_wxyz = [1, 0, 0, 0]
sole = [0.1, 0.05]
bilateral = false
cone = "pyramid"
faces = 6

[[contact]]
name = "lh"
link = "left_hand"
type = "fixed"
position = [0.3, 0.3, 1.0]

[[task]]
type = "com"
lower = [-0.1, -0.1, -inf]
upper = [0.1, 0.1, inf]

[[task]]
type = "gaze"
link = "head"
target = [1.0, 0.2, 1.2]

[[task]]
type = "frame"
link = "right_hand"
target = [0.3, -0.3, 1.0]
axes = "xz"
rotation_wxyz = [1, 0, 0, 0]

[[cost]]
type = "posture"
base_weight = 0.5

[[cost]]
type = "torques"
weight = 0.1

[[cost]]
type = "forces"
weight = 1e-4

[[cost]]
type = "desired_force"
contact = "lh"
direction = [1, 0, 0]
value = 30
"#;
    check_problem_derivatives(text);
}

fn error_of(text: &str) -> String {
    match parse_scenario(text, "s.toml", &ScenarioOptions::default()) {
        Ok(_) => panic!("expected an error"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn ball_joint_start_errors_name_the_field() {
    let examples = concat!(env!("CARGO_MANIFEST_DIR"), "/../../examples");
    let file = format!("{examples}/ball.toml");
    let base = "[[robot]]\nname = \"h\"\nurdf = \"robots/mjcf_ball_humanoid.xml\"\n";
    let error = |extra: &str| match parse_scenario(
        &format!("{base}{extra}"),
        &file,
        &ScenarioOptions::default(),
    ) {
        Ok(_) => panic!("expected an error for {extra}"),
        Err(e) => e.to_string(),
    };
    let e = error("initial_joints = { left_hip = 0.3 }\n");
    assert!(
        e.contains("initial_joints.left_hip") && e.contains("initial_ball_joints"),
        "{e}"
    );
    let e = error("initial_ball_joints = { left_knee = [1, 0, 0, 0] }\n");
    assert!(
        e.contains("initial_ball_joints.left_knee") && e.contains("no such ball joint"),
        "{e}"
    );
    let e = error("initial_ball_joints = { left_hip = [0, 0, 0, 0] }\n");
    assert!(
        e.contains("initial_ball_joints.left_hip") && e.contains("zero"),
        "{e}"
    );
    // 120° about x: beyond the hip's 100°.
    let e = error("initial_ball_joints = { left_hip = [0.5, 0.8660254, 0, 0] }\n");
    assert!(
        e.contains("initial_ball_joints.left_hip") && e.contains("largest angle"),
        "{e}"
    );
    // A valid start: the rotation reaches the problem's initial point.
    let ok = format!("{base}initial_ball_joints = {{ left_hip = [0.9238795, 0.3826834, 0, 0] }}\n");
    let spec = parse_scenario(&ok, &file, &ScenarioOptions::default()).unwrap();
    let m = &spec.robots[0].model;
    let r = m.ball_rotation(&spec.robots[0].initial, m.ball_index("left_hip").unwrap());
    assert!(
        (postura_robot::spatial::rotation_angle(&r) - std::f64::consts::FRAC_PI_4).abs() < 1e-6
    );
}

#[test]
fn scenario_errors_name_file_line_and_field() {
    let base = "[[robot]]\nname = \"h\"\nurdf = \"builtin:humanoid\"\n\n";
    // Unknown link on line 7.
    let e = error_of(&format!("{base}[[contact]]\nname = \"c\"\nlink = \"left_sol\"\ntype = \"fixed\"\nposition = [0, 0, 0]\n"));
    assert!(e.starts_with("s.toml:7:"), "{e}");
    assert!(
        e.contains("contact[0] 'c'.link") && e.contains("left_sol"),
        "{e}"
    );
    // Unknown field (serde) with its line.
    let e = error_of(&format!(
        "{base}[[contact]]\nname = \"c\"\nlink = \"left_sole\"\ntype = \"fixed\"\nfrition = 0.5\n"
    ));
    assert!(e.starts_with("s.toml:9:") && e.contains("frition"), "{e}");
    // Unknown surface.
    let e = error_of(&format!("{base}[[contact]]\nname = \"c\"\nlink = \"left_sole\"\ntype = \"planar\"\nsurface = \"floor\"\nsole = [0.1, 0.05]\n"));
    assert!(
        e.starts_with("s.toml:9:") && e.contains(".surface") && e.contains("floor"),
        "{e}"
    );
    // Missing URDF file.
    let e = error_of("[[robot]]\nname = \"r\"\nurdf = \"no/such.urdf\"\n");
    assert!(
        e.starts_with("s.toml:3:") && e.contains("robot[0] 'r'.urdf"),
        "{e}"
    );
    // Unknown posture.
    let e = error_of(
        "[[robot]]\nname = \"r\"\nurdf = \"builtin:humanoid\"\ninitial_posture = \"sitting\"\n",
    );
    assert!(
        e.starts_with("s.toml:4:") && e.contains("initial_posture"),
        "{e}"
    );
    // Bad solver option.
    let e = error_of(&format!("[solver]\nhessian_update = \"newton\"\n{base}"));
    assert!(
        e.starts_with("s.toml:2:") && e.contains("solver.hessian_update"),
        "{e}"
    );
    // Syntax error.
    let e = error_of("[[robot]\nname = 1\n");
    assert!(e.starts_with("s.toml:1:"), "{e}");
}

#[test]
fn solver_section_overrides_the_posture_defaults() {
    let base = "[[robot]]\nname = \"h\"\nurdf = \"builtin:humanoid\"\n\n";
    let defaults = postura_posture::PostureSettings::solver_defaults();
    let spec = parse_scenario(base, "s.toml", &ScenarioOptions::default()).unwrap();
    assert!(spec.settings.solver.resume_restoration && spec.settings.solver.cautious_growth);
    assert_eq!(
        spec.settings.solver.qp.elastic_regularization,
        defaults.qp.elastic_regularization
    );
    let text = format!(
        "[solver]\nresume_restoration = false\ncautious_growth = false\nelastic_regularization = 0.5\nrho_initial = 0.5\n{base}"
    );
    let spec = parse_scenario(&text, "s.toml", &ScenarioOptions::default()).unwrap();
    assert!(!spec.settings.solver.resume_restoration && !spec.settings.solver.cautious_growth);
    assert_eq!(spec.settings.solver.qp.elastic_regularization, 0.5);
    assert_eq!(spec.settings.solver.rho_initial, 0.5);
    let e = error_of(&format!("[solver]\nelastic_regularization = -1.0\n{base}"));
    assert!(e.contains("solver.elastic_regularization"), "{e}");
    // The two regularization floors, main phase and restoration.
    assert_eq!(defaults.mu_min, postura_posture::PostureSettings::MU_MIN);
    assert_eq!(defaults.restoration_mu_min, 1e-6);
    let text = format!("[solver]\nmu_min = 1e-5\nrestoration_mu_min = 2e-6\n{base}");
    let spec = parse_scenario(&text, "s.toml", &ScenarioOptions::default()).unwrap();
    assert_eq!(spec.settings.solver.mu_min, 1e-5);
    assert_eq!(spec.settings.solver.restoration_mu_min, 2e-6);
    let e = error_of(&format!("[solver]\nrestoration_mu_min = 0.0\n{base}"));
    assert!(e.contains("solver.restoration_mu_min"), "{e}");
    // Settings valid one by one but not together are reported too, naming the section.
    let e = error_of(&format!("[solver]\nrho_initial = 8.0\n{base}"));
    assert!(
        e.contains("solver") && e.contains("rho_initial <= rho_max"),
        "{e}"
    );
}

#[test]
fn rust_builder_api_solves_a_two_foot_posture() {
    use nalgebra::{Matrix3, Vector3};
    use postura_posture::*;
    use postura_robot::{humanoid, RootKind};
    use std::sync::Arc;
    let model = Arc::new(humanoid::model(RootKind::FreeFlyer).unwrap());
    let initial = model.reference_posture("half_sitting").unwrap().to_vec();
    let ground = Plane::new(Vector3::zeros(), Vector3::z(), None, None).unwrap();
    let sole: Vec<Vector3<f64>> = [(0.1, 0.05), (-0.1, 0.05), (-0.1, -0.05), (0.1, -0.05)]
        .iter()
        .map(|(a, b)| Vector3::new(*a, *b, 0.0))
        .collect();
    let mut spec = PostureSpec::default();
    spec.robots.push(RobotSpec {
        name: "h".into(),
        source: "builtin:humanoid".into(),
        model: model.clone(),
        initial: initial.clone(),
        initial_base_given: false,
        torque_limits: true,
        torque_bounds: Vec::new(),
        self_collision: None,
        self_collision_activation: None,
        collision: None,
    });
    spec.environment.push(EnvObject {
        name: "ground".into(),
        shape: EnvShape::Plane(ground),
        collision_margin: None,
        ignore: vec![],
        free: None,
    });
    for link in ["left_sole", "right_sole"] {
        spec.contacts.push(ContactSpec {
            name: link.into(),
            robot: 0,
            link: model.link_index(link).unwrap(),
            frame: (Matrix3::identity(), Vector3::zeros()),
            geometry: ContactGeometry::Planar { surface: 0 },
            wrench: WrenchModel::Corners(sole.clone()),
            support: Support::Unilateral {
                normal: Vector3::z(),
                friction: Some((0.7, ConeModel::Pyramid(4))),
            },
        });
    }
    spec.tasks.push(TaskSpec::Com {
        robot: 0,
        lower: [0.03, -0.02, f64::NEG_INFINITY],
        upper: [0.03, 0.02, f64::INFINITY],
    });
    spec.costs.push(CostSpec::Posture {
        robot: 0,
        weight: 1.0,
        base_weight: 0.0,
        reference: initial,
    });
    let mut problem = spec.build().unwrap();
    let sol = problem.solve();
    assert!(sol.status.is_converged(), "{}", sol.summary());
    // The weight is carried by the feet: total vertical force = m g.
    let fz: f64 = sol.contacts.iter().map(|c| c.force_world.z).sum();
    assert!((fz - model.total_mass() * 9.81).abs() < 1e-6 * fz);
    // The centre of mass is where asked.
    let mut data = postura_robot::Data::new(&model);
    model
        .forward_kinematics(&mut data, &sol.robots[0].configuration)
        .unwrap();
    let c = model.center_of_mass(&mut data).unwrap();
    assert!((c.x - 0.03).abs() < 1e-6, "{c:?}");
}

#[test]
fn force_variables_start_at_the_force_curvature_unless_a_torque_cost_weighs_them() {
    use postura_posture::{CostSpec, PostureSettings};
    let spec = parse_scenario(DEFAULT_SCENARIO, "d", &ScenarioOptions::default()).unwrap();
    assert!(!spec
        .costs
        .iter()
        .any(|c| matches!(c, CostSpec::Torques { .. })));
    let mut with_torques = spec.clone();
    with_torques.costs.push(CostSpec::Torques {
        robot: 0,
        weight: 0.1,
    });
    for (spec, expect_scaled) in [(spec, true), (with_torques, false)] {
        let pp = spec.build().unwrap();
        let p = pp.problem();
        let curvature = p.initial_curvature();
        let mut col = 0;
        let mut force_columns = 0;
        for v in p.variables() {
            let t = v.manifold.tangent_size();
            let is_force = v.name.contains("wrench");
            for c in &curvature[col..col + t] {
                let expected = if is_force && expect_scaled {
                    PostureSettings::FORCE_INITIAL_CURVATURE
                } else {
                    1.0
                };
                assert_eq!(*c, expected, "variable '{}'", v.name);
            }
            force_columns += usize::from(is_force) * t;
            col += t;
        }
        assert!(force_columns > 0);
        assert_eq!(col, curvature.len());
    }
}

#[test]
fn builder_rejects_bad_references() {
    let mut spec = parse_scenario(DEFAULT_SCENARIO, "d", &ScenarioOptions::default()).unwrap();
    spec.contacts[0].robot = 7;
    let e = spec.build().unwrap_err().to_string();
    assert!(
        e.contains("left_foot") && e.contains("robot index 7"),
        "{e}"
    );
}

#[test]
fn scenario_fallbacks_default_to_the_wide_trust_region_retry_and_can_be_set() {
    use postura_posture::PostureSettings;
    let base = "[[robot]]\nname = \"h\"\nurdf = \"builtin:humanoid\"\n\n";
    let opts = ScenarioOptions::default();
    // Absent: one retry, the primary settings with the wide trust region.
    let text = format!("[solver]\nhessian_update = \"sr1\"\n{base}");
    let spec = parse_scenario(&text, "s.toml", &opts).unwrap();
    assert_eq!(spec.settings.fallbacks.len(), 1);
    let f = &spec.settings.fallbacks[0];
    assert_eq!(
        (f.rho_initial, f.rho_max),
        (
            PostureSettings::RETRY_TRUST_REGION,
            PostureSettings::RETRY_TRUST_REGION
        )
    );
    assert_eq!(f.hessian_update, spec.settings.solver.hessian_update);
    assert_eq!(
        PostureSettings::wide_trust_region_retry(&spec.settings.solver).rho_max,
        PostureSettings::RETRY_TRUST_REGION
    );
    // An empty list solves once.
    let text = format!("[solver]\nfallback = []\n{base}");
    assert!(parse_scenario(&text, "s.toml", &opts)
        .unwrap()
        .settings
        .fallbacks
        .is_empty());
    // Tables: each starts from [solver] and overrides its own keys.
    let text = format!(
        "[solver]\nmax_iterations = 7\n\n[[solver.fallback]]\nhessian_update = \"sr1\"\n\n[[solver.fallback]]\nrho_max = 8.0\nrestoration_hessian_mode = \"individual\"\n\n{base}"
    );
    let spec = parse_scenario(&text, "s.toml", &opts).unwrap();
    assert_eq!(spec.settings.fallbacks.len(), 2);
    assert_eq!(spec.settings.fallbacks[0].hessian_update.as_str(), "sr1");
    assert_eq!(spec.settings.fallbacks[0].max_iterations, 7);
    assert_eq!(spec.settings.fallbacks[1].rho_max, 8.0);
    assert_eq!(
        spec.settings.fallbacks[1].restoration_hessian_mode.as_str(),
        "individual"
    );
    assert_eq!(
        spec.settings.fallbacks[1].hessian_update,
        spec.settings.solver.hessian_update
    );
    // Errors name the fallback.
    let e = error_of(&format!(
        "[solver]\n[[solver.fallback]]\nrho_max = -1.0\n\n{base}"
    ));
    assert!(e.contains("solver.fallback[0].rho_max"), "{e}");
    let e = error_of(&format!(
        "[solver]\n[[solver.fallback]]\nhessian_update = \"newton\"\n\n{base}"
    ));
    assert!(e.contains("solver.fallback[0].hessian_update"), "{e}");
    let e = error_of(&format!(
        "[solver]\n[[solver.fallback]]\nrho_initial = 9.0\n\n{base}"
    ));
    assert!(
        e.contains("solver.fallback[0]") && e.contains("rho_initial <= rho_max"),
        "{e}"
    );
    let e = error_of(&format!(
        "[solver]\n[[solver.fallback]]\n[[solver.fallback.fallback]]\nrho_max = 8.0\n\n{base}"
    ));
    assert!(e.contains("solver.fallback[0].fallback"), "{e}");
}

#[test]
fn a_failed_posture_solve_falls_back_and_reports_the_failed_attempt() {
    // The built-in scenario with a starved primary (one iteration) and a full fallback.
    let head = "[solver]\nhessian_update = \"bfgs\"\n";
    assert!(DEFAULT_SCENARIO.contains(head));
    let text = DEFAULT_SCENARIO.replacen(
        head,
        "[solver]\nhessian_update = \"bfgs\"\nmax_iterations = 1\n\n[[solver.fallback]]\nmax_iterations = 300\n",
        1,
    );
    let opts = ScenarioOptions::default();
    let once = parse_scenario(
        &DEFAULT_SCENARIO.replacen("[solver]\n", "[solver]\nfallback = []\n", 1),
        "d.toml",
        &opts,
    )
    .unwrap();
    let reference = once.build().unwrap().solve();
    assert!(reference.status.is_converged(), "{}", reference.summary());
    assert!(reference.failed_attempts.is_empty());

    let spec = parse_scenario(&text, "s.toml", &opts).unwrap();
    assert_eq!(spec.settings.solver.max_iterations, 1);
    assert_eq!(spec.settings.fallbacks.len(), 1);
    let sol = spec.build().unwrap().solve();
    assert!(sol.status.is_converged(), "{}", sol.summary());
    assert_eq!(sol.failed_attempts.len(), 1);
    assert!(sol.iterations > reference.iterations);
    // The fallback started from the scenario's initial posture: same solution as a
    // single full solve.
    assert_eq!(
        sol.robots[0].configuration,
        reference.robots[0].configuration
    );
    let json = sol.to_json();
    assert_eq!(json["failed_attempts"].as_array().unwrap().len(), 1);
    assert!(
        sol.summary().contains("attempts that failed"),
        "{}",
        sol.summary()
    );
}

#[test]
fn surface_contact_derivatives_match_finite_differences() {
    // Contact-location variables on every surface kind (Sec. V-A): a sole on a bounded
    // plane (R²), hands on a sphere (S², exact cone) and a superellipsoid (S², pyramid),
    // a foot on a capsule (S²), a bilateral wrench on a segment (R) and a force on a
    // cylinder (R²).
    let text = r#"
[[robot]]
name = "h"
urdf = "builtin:humanoid"

[[object]]
name = "step"
type = "plane"
point = [0, 0.1, 0]
normal = [0, 0, 1]
half_extents = [0.3, 0.2]

[[object]]
name = "ball"
type = "sphere"
center = [0.4, -0.3, 0.9]
radius = 0.15

[[object]]
name = "crate"
type = "superellipsoid"
center = [0.5, 0.4, 0.8]
rotation_wxyz = [0.9238795325112867, 0, 0, 0.3826834323650898]
half_extents = [0.2, 0.15, 0.2]
exponents = [6, 4]

[[object]]
name = "log"
type = "capsule"
center = [0.0, -0.1, -0.05]
a = [-0.3, 0, 0]
b = [0.3, 0, 0]
radius = 0.05

[[object]]
name = "rung"
type = "segment"
a = [0.3, -0.5, 1.4]
b = [0.3, 0.5, 1.4]

[[object]]
name = "pipe"
type = "cylinder"
a = [0.4, -0.6, 0.2]
b = [0.4, -0.6, 1.8]
radius = 0.04

[[contact]]
name = "lf"
link = "left_sole"
type = "surface"
surface = "step"
sole = [0.1, 0.05]

[[contact]]
name = "rh"
link = "right_hand"
type = "surface"
surface = "ball"
cone = "exact"

[[contact]]
name = "lh"
link = "left_hand"
type = "surface"
surface = "crate"
faces = 5

[[contact]]
name = "rf"
link = "right_sole"
type = "surface"
surface = "log"
friction = 0

[[contact]]
name = "head"
link = "head"
type = "surface"
surface = "rung"
wrench = "wrench"

[[contact]]
name = "elbow"
link = "right_wrist_pitch_link"
type = "surface"
surface = "pipe"

[[cost]]
type = "posture"
"#;
    let spec = parse_scenario(text, "test.toml", &ScenarioOptions::default()).unwrap();
    let pp = spec.build().unwrap();
    let blocks: Vec<String> = pp
        .problem()
        .constraint_blocks()
        .into_iter()
        .map(|b| b.0)
        .collect();
    for c in ["lf", "rh", "lh", "rf", "head", "elbow"] {
        let name = format!("{c} surface contact");
        assert!(blocks.contains(&name), "no block '{name}' in {blocks:?}");
    }
    assert!(blocks.contains(&"rh friction on the surface".to_string()));
    check_problem_derivatives(text);
}

#[test]
fn surface_contact_errors_name_file_line_and_field() {
    let base = "[[robot]]\nname = \"h\"\nurdf = \"builtin:humanoid\"\n\n[[object]]\nname = \"ball\"\ntype = \"sphere\"\ncenter = [0, 0, 1]\nradius = 0.2\n\n";
    // Corners on a sphere (line 15: the sole).
    let e = error_of(&format!("{base}[[contact]]\nname = \"c\"\nlink = \"left_sole\"\ntype = \"surface\"\nsurface = \"ball\"\nsole = [0.1, 0.05]\n"));
    assert!(
        e.starts_with("s.toml:14:") && e.contains("contact[0] 'c'.sole") && e.contains("sphere"),
        "{e}"
    );
    // An object that is no contact surface.
    let e = error_of(&format!("{base}[[object]]\nname = \"b\"\ntype = \"box\"\ncenter = [0, 0, 0]\nhalf_extents = [1, 1, 1]\n\n[[contact]]\nname = \"c\"\nlink = \"left_sole\"\ntype = \"surface\"\nsurface = \"b\"\n"));
    assert!(
        e.starts_with("s.toml:21:") && e.contains(".surface") && e.contains("box"),
        "{e}"
    );
    // A unilateral contact on a segment.
    let e = error_of(&format!("{base}[[object]]\nname = \"bar\"\ntype = \"segment\"\na = [0, 0, 1]\nb = [0, 1, 1]\n\n[[contact]]\nname = \"c\"\nlink = \"left_hand\"\ntype = \"surface\"\nsurface = \"bar\"\nbilateral = false\n"));
    assert!(
        e.contains("contact[0] 'c'.bilateral") && e.contains("segment"),
        "{e}"
    );
    // Bad superellipsoid exponents, and a collision margin on a segment (a contact-only
    // surface; closed surfaces collide through the hull of their points).
    let e = error_of(&format!("{base}[[object]]\nname = \"s\"\ntype = \"superellipsoid\"\ncenter = [0, 0, 0]\nhalf_extents = [1, 1, 1]\nexponents = [1, 4]\n"));
    assert!(
        e.starts_with("s.toml:13:") && e.contains("object[1] 's'.exponents"),
        "{e}"
    );
    let e = error_of(&format!("{base}[[object]]\nname = \"s\"\ntype = \"segment\"\na = [0, 0, 0]\nb = [0, 0, 1]\ncollision = 0.01\n"));
    assert!(
        e.contains("object[1] 's'.collision") && e.contains("contact surface only"),
        "{e}"
    );
}
