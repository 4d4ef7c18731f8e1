//! Free objects (paper Sec. V-A, VI-C): the example postures carrying and pushing a box
//! solve and pass the verifier (robot and object equilibrium, torques, limits, friction,
//! contacts on the moving surface, no collision); the object's equilibrium and the equal
//! and opposite contact wrenches are recomputed here from the result alone; the verifier
//! fails when the solved box is moved or made heavier; bad object input is refused with
//! the key named.
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use postura_posture::{
    load_scenario, parse_scenario, verify, CheckKind, PostureSolution, PostureSpec,
    ScenarioOptions, VerificationReport, VerifyTolerances,
};
use std::path::PathBuf;
use std::sync::Arc;

fn examples_dir() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../examples"))
}

fn solve_example(name: &str, root: Option<PathBuf>) -> PostureSolution {
    let opts = ScenarioOptions { robots_root: root };
    let spec = load_scenario(&examples_dir().join(name), &opts).unwrap_or_else(|e| panic!("{e}"));
    let mut problem = spec.build().unwrap_or_else(|e| panic!("{name}: {e}"));
    let sol = problem.solve();
    eprintln!("{name}: {}", sol.summary());
    assert!(sol.status.is_converged(), "{name}: {}", sol.summary());
    sol
}

fn verified(name: &str, sol: &PostureSolution) -> VerificationReport {
    let report = verify(sol, &VerifyTolerances::default());
    assert!(report.passed(), "{name}: {}", report.summary());
    for kind in [
        CheckKind::EquilibriumForce,
        CheckKind::EquilibriumMoment,
        CheckKind::ContactOnSurface,
        CheckKind::FrictionCone,
        CheckKind::TorqueLimits,
        CheckKind::EnvironmentCollision,
    ] {
        assert!(
            report.of_kind(kind).count() > 0,
            "{name}: no {kind:?} check"
        );
    }
    let box_checks: Vec<_> = report
        .checks
        .iter()
        .filter(|c| c.subject == "object 'box'")
        .map(|c| c.kind)
        .collect();
    assert!(box_checks.contains(&CheckKind::EquilibriumForce), "{name}");
    assert!(box_checks.contains(&CheckKind::EquilibriumMoment), "{name}");
    assert!(
        report
            .checks
            .iter()
            .any(|c| c.kind == CheckKind::EnvironmentCollision
                && c.subject.ends_with("object 'box'")),
        "{name}: no robot–box collision check"
    );
    report
}

/// The box's placement in the result and its centre of mass (world).
fn box_placement(sol: &PostureSolution) -> Isometry3<f64> {
    let o = sol.objects.iter().find(|o| o.name == "box").expect("box");
    let [w, x, y, z] = o.rotation_wxyz;
    Isometry3::from_parts(
        Translation3::from(o.translation),
        UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z)),
    )
}

/// Recomputes the box's equilibrium from the result alone: the hands' forces on the robot
/// are the box's reactions, so the box feels their opposites; with its 2 kg weight at its
/// centre they must cancel, force and moment.
fn assert_box_in_equilibrium(sol: &PostureSolution) {
    let g = box_placement(sol) * Point3::origin();
    let mut force = 2.0 * sol.gravity;
    let mut moment = Vector3::zeros();
    for c in sol.contacts.iter().filter(|c| c.name.ends_with("hand")) {
        let s = c.surface.as_ref().expect("on the box surface");
        assert_eq!(s.object, "box");
        force -= c.force_world;
        moment -= (c.point_world - g.coords).cross(&c.force_world) + c.torque_world;
    }
    assert!(force.norm() < 1e-6, "box force residual {force:?}");
    assert!(moment.norm() < 1e-6, "box moment residual {moment:?}");
}

/// The solution with its (posed) problem edited: the verifier must then fail `kind`.
fn assert_fails(sol: &PostureSolution, edit: impl FnOnce(&mut PostureSpec), kind: CheckKind) {
    let mut s = sol.clone();
    let mut spec = (*s.spec).clone();
    edit(&mut spec);
    s.spec = Arc::new(spec);
    let report = verify(&s, &VerifyTolerances::default());
    assert!(
        report.fails(kind),
        "{kind:?} should fail: {}",
        report.summary()
    );
}

#[test]
fn humanoid_carries_a_box_between_its_hands() {
    let sol = solve_example("humanoid_carry_box.toml", None);
    verified("humanoid_carry_box.toml", &sol);
    assert_box_in_equilibrium(&sol);
    // The cost keeps the box near its target.
    let t = box_placement(&sol).translation.vector;
    assert!(
        (t - Vector3::new(0.35, 0.0, 0.85)).norm() < 0.02,
        "box at {t:?}"
    );
    // The feet stand on the dome: their contact points lie on it.
    for c in sol.contacts.iter().filter(|c| c.name.ends_with("foot")) {
        let d = (c.point_world - Vector3::new(0.0, 0.0, -4.0)).norm();
        assert!(
            (d - 4.0).abs() < 1e-6,
            "{} off the dome by {}",
            c.name,
            d - 4.0
        );
    }
    // Moving the solved box by 1 cm takes the hands off its surface; doubling its mass
    // breaks its equilibrium.
    let idx = sol
        .spec
        .environment
        .iter()
        .position(|o| o.name == "box")
        .unwrap();
    assert_fails(
        &sol,
        |spec| {
            let o = &mut spec.environment[idx];
            let p = Isometry3::from_parts(Translation3::new(0.01, 0.0, 0.0), Default::default())
                * o.placement().unwrap();
            o.set_placement(&p);
        },
        CheckKind::ContactOnSurface,
    );
    assert_fails(
        &sol,
        |spec| {
            if let Some(b) = spec.environment[idx].free.as_mut() {
                b.mass *= 2.0;
            }
        },
        CheckKind::EquilibriumForce,
    );
    // The result JSON carries the box's placement and mass.
    let j = sol.to_json();
    assert_eq!(j["objects"][0]["name"], "box");
    let env = j["environment"].as_array().unwrap();
    assert!(env.iter().any(|o| o["name"] == "box" && o["mass"] == 2.0));
}

#[test]
fn humanoid_pushes_a_box_as_far_as_it_can() {
    assert_box_pushed("humanoid_push_box.toml", None, 0.35);
}

#[test]
fn talos_pushes_a_box_as_far_as_it_can() {
    let Some(root) = shared_robots() else { return };
    assert_box_pushed("talos_push_box.toml", Some(root), 0.45);
}

/// The box goes well past where it starts (x = `start` m), in equilibrium, and the left
/// foot stays put.
fn assert_box_pushed(name: &str, root: Option<PathBuf>, start: f64) {
    let sol = solve_example(name, root);
    verified(name, &sol);
    assert_box_in_equilibrium(&sol);
    let t = box_placement(&sol).translation.vector;
    assert!(t.x > start + 0.25, "{name}: box only reached x = {}", t.x);
    let lf = sol.contacts.iter().find(|c| c.name == "left_foot").unwrap();
    assert!((lf.point_world.xy() - nalgebra::Vector2::new(0.0, 0.1)).norm() < 1e-6);
}

fn shared_robots() -> Option<PathBuf> {
    match std::env::var_os("POSTURA_ROBOTS") {
        Some(r) => Some(PathBuf::from(r)),
        None => postura_robot::shared_data_for_tests("robots"),
    }
}

#[test]
fn talos_carries_a_box_between_its_grippers() {
    let Some(root) = shared_robots() else { return };
    let sol = solve_example("talos_carry_box.toml", Some(root));
    verified("talos_carry_box.toml", &sol);
    assert_box_in_equilibrium(&sol);
}

/// A free box (a solid box, not a superellipsoid) held between both palms laid flat on
/// two of its faces: a planar contact anywhere on each face (a location variable on the
/// bounded face, moving with the box), four corner forces each.
const FLAT_PALMS: &str = r#"
[solver]
hessian_update = "bfgs"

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

#[test]
fn humanoid_holds_a_box_flat_between_its_palms() {
    let spec = parse_scenario(FLAT_PALMS, "flat.toml", &ScenarioOptions::default()).unwrap();
    let mut problem = spec.build().unwrap();
    let sol = problem.solve();
    assert!(sol.status.is_converged(), "{}", sol.summary());
    verified("flat palms", &sol);
    assert_box_in_equilibrium(&sol);
    let report = verify(&sol, &VerifyTolerances::default());
    // Every corner of each palm on its face and inside it (the in-bounds checks).
    assert!(report.of_kind(CheckKind::ContactInBounds).count() >= 2);
    for (name, ny) in [("left_hand", 1.0), ("right_hand", -1.0)] {
        let c = sol.contacts.iter().find(|c| c.name == name).unwrap();
        assert_eq!(c.point_forces.len(), 4, "{name}");
        let s = c.surface.as_ref().unwrap();
        assert_eq!(s.kind, "plane");
        // The face's outward normal, carried by the box's rotation.
        let r = box_placement(&sol).rotation;
        assert!(
            (s.normal_world - r * Vector3::new(0.0, ny, 0.0)).norm() < 1e-9,
            "{name}"
        );
    }
}

/// Climbing the stack of cubes (Fig. 11): both feet and both hands on the mesh's limit
/// surface, in equilibrium under torque limits and friction, clear of the 21 cubes.
fn assert_climbs_the_stack(name: &str, root: Option<PathBuf>) {
    let sol = solve_example(name, root);
    let report = verify(&sol, &VerifyTolerances::default());
    assert!(report.passed(), "{name}: {}", report.summary());
    assert_eq!(
        report
            .checks
            .iter()
            .filter(|c| c.kind == CheckKind::EnvironmentCollision && c.subject.contains("cube_"))
            .count(),
        21,
        "{name}: one collision check per cube"
    );
    assert_eq!(
        report.of_kind(CheckKind::ContactOnSurface).count(),
        4,
        "{name}"
    );
    for c in &sol.contacts {
        let s = c.surface.as_ref().expect("on the stack");
        assert_eq!(
            (s.object.as_str(), s.kind),
            ("stack", "smooth_mesh"),
            "{name}"
        );
        assert!(
            (s.point_world - c.point_world).norm() < 1e-6,
            "{name}: {}",
            c.name
        );
        assert!(
            (s.u.iter().map(|x| x * x).sum::<f64>() - 1.0).abs() < 1e-9,
            "{name}: u on S²"
        );
    }
}

#[test]
fn humanoid_climbs_a_stack_of_cubes() {
    assert_climbs_the_stack("humanoid_cube_stack.toml", None);
}

#[test]
fn talos_climbs_a_stack_of_cubes() {
    let Some(root) = shared_robots() else { return };
    assert_climbs_the_stack("talos_cube_stack.toml", Some(root));
}

fn parse_err(text: &str) -> String {
    match parse_scenario(text, "bad.toml", &ScenarioOptions::default()) {
        Ok(spec) => match spec.build() {
            Ok(_) => panic!("accepted:\n{text}"),
            Err(e) => e.to_string(),
        },
        Err(e) => e.to_string(),
    }
}

const ROBOT: &str = r#"
[[robot]]
name = "h"
urdf = "builtin:humanoid"
[[object]]
name = "ground"
type = "plane"
point = [0, 0, 0]
normal = [0, 0, 1]
[[contact]]
name = "lf"
link = "left_sole"
type = "planar"
surface = "ground"
sole = [0.1, 0.05]
"#;

#[test]
fn bad_free_objects_are_refused_with_the_key_named() {
    let plane = format!("{ROBOT}[[object]]\nname = \"p\"\ntype = \"plane\"\npoint = [0, 0, 1]\nnormal = [0, 0, 1]\nmass = 1.0\n");
    let e = parse_err(&plane);
    assert!(
        e.contains("object[1] 'p'.mass") && e.contains("cannot be a free object"),
        "{e}"
    );

    let heavy = format!("{ROBOT}[[object]]\nname = \"b\"\ntype = \"sphere\"\ncenter = [0.3, 0, 1]\nradius = 0.1\nmass = -2\n");
    let e = parse_err(&heavy);
    assert!(e.contains("'b'.mass") && e.contains("positive"), "{e}");

    let com = format!("{ROBOT}[[object]]\nname = \"b\"\ntype = \"sphere\"\ncenter = [0.3, 0, 1]\nradius = 0.1\ncenter_of_mass = [0, 0, 0]\n");
    let e = parse_err(&com);
    assert!(
        e.contains("'b'.center_of_mass") && e.contains("free object"),
        "{e}"
    );

    let unheld = format!("{ROBOT}[[object]]\nname = \"b\"\ntype = \"sphere\"\ncenter = [0.3, 0, 1]\nradius = 0.1\nmass = 1.0\n");
    let e = parse_err(&unheld);
    assert!(
        e.contains("object 'b'") && e.contains("nothing holds it"),
        "{e}"
    );

    let fixed_cost = format!(
        "{ROBOT}[[cost]]\ntype = \"object_position\"\nobject = \"ground\"\nposition = [0, 0, 0]\n"
    );
    let e = parse_err(&fixed_cost);
    assert!(
        e.contains("cost[0] (object_position).object") && e.contains("fixed"),
        "{e}"
    );

    let face = format!("{ROBOT}[[object]]\nname = \"b\"\ntype = \"sphere\"\ncenter = [0.3, 0, 1]\nradius = 0.1\n[[contact]]\nname = \"h\"\nlink = \"left_hand\"\ntype = \"surface\"\nsurface = \"b\"\nface = \"+x\"\n");
    let e = parse_err(&face);
    assert!(e.contains("'h'.face") && e.contains("not a box"), "{e}");
    let bad_face = format!("{ROBOT}[[object]]\nname = \"b\"\ntype = \"box\"\ncenter = [0.3, 0, 1]\nhalf_extents = [0.1, 0.1, 0.1]\n[[contact]]\nname = \"h\"\nlink = \"left_hand\"\ntype = \"surface\"\nsurface = \"b\"\nface = \"x\"\n");
    let e = parse_err(&bad_face);
    assert!(e.contains("'h'.face") && e.contains("unknown face"), "{e}");

    // A mesh that is not star-convex from its centre (the centre outside it).
    let outside = format!("{ROBOT}[[object]]\nname = \"m\"\ntype = \"smooth_mesh\"\nvertices = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]]\nfaces = [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]]\nstar_center = [3, 0.5, 0.5]\n");
    let e = parse_err(&outside);
    assert!(
        e.contains("object[1] 'm'.faces") && e.contains("face"),
        "{e}"
    );
    let open = format!("{ROBOT}[[object]]\nname = \"m\"\ntype = \"smooth_mesh\"\nvertices = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]\nfaces = [[0, 1, 2, 3]]\n");
    let e = parse_err(&open);
    assert!(e.contains("'m'.faces"), "{e}");
    let collide = format!("{ROBOT}[[object]]\nname = \"m\"\ntype = \"smooth_mesh\"\nfile = \"x.obj\"\ncollision = 0.01\n");
    let e = parse_err(&collide);
    assert!(
        e.contains("'m'.collision") && e.contains("contact surface only"),
        "{e}"
    );

    let both = format!("{ROBOT}[[object]]\nname = \"b\"\ntype = \"sphere\"\ncenter = [0.3, 0, 1]\nradius = 0.1\nmass = 1.0\n[[cost]]\ntype = \"object_position\"\nobject = \"b\"\nposition = [0, 0, 0]\ndirection = [1, 0, 0]\n");
    let e = parse_err(&both);
    assert!(e.contains("object_position") && e.contains("either"), "{e}");
}
