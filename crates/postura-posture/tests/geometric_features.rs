//! Features written on the geometric layer: a user feature composed only of frames and
//! vectors ("the right gripper's z axis within 20° of the world's −z") solved on Talos
//! with its derivatives checked by finite differences, and the orientation target's
//! SO(3)-logarithm rows reaching the target from a start near the flipped orientation,
//! where the axes' cross-product residual stops at the flip.
use nalgebra::{Matrix3, Rotation3, Vector3};
use postura_expr::AsNode;
use postura_manifold::{make, ManifoldRef};
use postura_posture::{features, parse_scenario, Feature, FeatureGraph, ScenarioOptions};
use postura_sqp::{check_function_derivatives, ProblemBuilder, SqpSettings, SqpSolver};
use std::path::PathBuf;

/// `<shared>/robots` with Talos, or `None` (with a notice) when the data is absent; a
/// failure when `CI` or `POSTURA_SHARED` is set.
fn talos_root() -> Option<PathBuf> {
    let root = postura_robot::shared_dir().join("robots");
    if root.join("talos_data").is_dir() {
        return Some(root);
    }
    if std::env::var_os("CI").is_some() || std::env::var_os("POSTURA_SHARED").is_some() {
        panic!("Talos not found under {}", root.display());
    }
    eprintln!(
        "skipping: {} not found (set POSTURA_SHARED)",
        root.display()
    );
    None
}

const TALOS_STANDING: &str = r#"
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

[[contact]]
name = "left_foot"
link = "left_sole_link"
type = "planar"
surface = "ground"
sole = [0.1, 0.06]

[[contact]]
name = "right_foot"
link = "right_sole_link"
type = "planar"
surface = "ground"
sole = [0.1, 0.06]

[[cost]]
type = "posture"
"#;

const GRIPPER: &str = "gripper_right_base_link";

/// z_G · (−z_W) ≥ cos 20°: written with frames and vectors only.
fn gripper_down(graph: &mut FeatureGraph, link: usize) -> Feature {
    let hand = graph.link_frame(0, link).unwrap();
    let down = graph.world().vector_along([0.0, 0.0, -1.0]);
    let cos = hand.z_axis().dot(&down);
    Feature::from_rows(
        graph.context(),
        &[(cos, 20f64.to_radians().cos(), f64::INFINITY)],
    )
    .unwrap()
}

/// Checks the tangent Jacobian of `feature` at the robot configuration `x` (free-flyer
/// [t, R, q]) against central finite differences.
fn check_feature(feature: &Feature, x: &[f64], nq: usize) {
    let ctx = feature.expr.context().clone();
    let mut f = ctx.to_function(&feature.expr, "feature").unwrap();
    let manifolds: Vec<ManifoldRef> = vec![make::real(3), make::so3(), make::real(nq)];
    let args: Vec<&[f64]> = vec![&x[0..3], &x[3..12], &x[12..]];
    let report = check_function_derivatives(&mut f, &manifolds, &args, 1e-6).unwrap();
    assert!(
        report.passes(1e-6),
        "derivative error {:.2e} at {:?}",
        report.max_rel_error,
        report.worst
    );
}

/// A configuration near `x`: the joints moved along a fixed pseudo-random direction.
fn moved(x: &[f64]) -> Vec<f64> {
    let mut y = x.to_vec();
    for (i, v) in y[12..].iter_mut().enumerate() {
        *v += 0.05 * (i as f64 * 1.3).sin();
    }
    y
}

#[test]
fn a_feature_written_on_the_geometric_layer_solves_on_talos() {
    let Some(root) = talos_root() else { return };
    let opts = ScenarioOptions {
        robots_root: Some(root),
    };
    let spec = parse_scenario(TALOS_STANDING, "talos.toml", &opts).unwrap();
    let model = spec.robots[0].model.clone();
    let link = model.link_index(GRIPPER).unwrap();
    let x0 = spec.robots[0].initial.clone();
    let mut checked = false;
    let mut problem = spec
        .build_with(|graph, builder: &mut ProblemBuilder| {
            let f = gripper_down(graph, link);
            check_feature(&f, &moved(&x0), model.nq());
            checked = true;
            graph.add_constraint(builder, &f, "gripper down")
        })
        .unwrap();
    assert!(checked);
    let sol = problem.solve();
    assert!(sol.status.is_converged(), "{}", sol.summary());
    // Checked with the robot layer's kinematics, outside the graph.
    let mut data = postura_robot::Data::new(&model);
    model
        .forward_kinematics(&mut data, &sol.robots[0].configuration)
        .unwrap();
    let (r, _) = model.link_placement(&data, link);
    let angle = (-r[(2, 2)]).clamp(-1.0, 1.0).acos().to_degrees();
    assert!(angle <= 20.0 + 1e-3, "gripper z at {angle:.2}° from −z");
}

/// The frame target's rows on a Talos link at a perturbed configuration: position,
/// orientation (rotation logarithm) rows against finite differences.
#[test]
fn frame_target_rows_match_finite_differences() {
    let Some(root) = talos_root() else { return };
    let opts = ScenarioOptions {
        robots_root: Some(root),
    };
    let spec = parse_scenario(TALOS_STANDING, "talos.toml", &opts).unwrap();
    let model = spec.robots[0].model.clone();
    let link = model.link_index(GRIPPER).unwrap();
    let x0 = spec.robots[0].initial.clone();
    spec.build_with(|graph, _| {
        let hand = graph.link_frame(0, link).unwrap();
        let r = Rotation3::from_euler_angles(0.3, -0.2, 1.0);
        let target = postura_posture::FrameRef::in_world(r.matrix(), &Vector3::new(0.4, -0.3, 0.9));
        let t = graph.frame(&target).unwrap();
        let f = features::frame_target(&hand, &t, [true, false, true], true).unwrap();
        check_feature(&f, &moved(&x0), model.nq());
        let com = graph.com(0).unwrap();
        let f =
            features::com_box(&com, &[-0.1, -0.1, f64::NEG_INFINITY], &[0.1, 0.1, 1.0]).unwrap();
        check_feature(&f, &moved(&x0), model.nq());
        let t = graph.world().point_at([1.0, 0.2, 1.2]);
        check_feature(&features::gaze(&hand, &t).unwrap(), &moved(&x0), model.nq());
        Ok(())
    })
    .unwrap();
}

/// Solves `frame F = target` for a rotation variable started at the target rotated by
/// 170° about x, with the frame target's rows (`log`) or with the axis rows
/// ½ Σ t_i × f_i, which vanish at the target and at every rotation by π from it.
/// Returns the final angle to the target in degrees.
fn solve_orientation(log: bool) -> f64 {
    let mut graph = FeatureGraph::new();
    let ctx = graph.context().clone();
    let mut b = ProblemBuilder::new();
    let target = Rotation3::from_euler_angles(0.4, -0.3, 0.8);
    let start = target * Rotation3::from_euler_angles(170f64.to_radians(), 0.0, 0.0);
    let r = ctx
        .add_variable(&mut b, "R", make::so3(), start.matrix().as_slice())
        .unwrap();
    let pose = postura_expr::Transformation::from_parts(
        &r.as_rotation().unwrap(),
        &ctx.coordinate(Vector3::zeros()),
    );
    let f = graph.world().child("body", &pose);
    let t = graph
        .frame(&postura_posture::FrameRef::in_world(
            target.matrix(),
            &Vector3::zeros(),
        ))
        .unwrap();
    let feature = if log {
        features::frame_target(&f, &t, [false; 3], true).unwrap()
    } else {
        // The axis rows ½ Σ t_i × f_i alone.
        let e = &(&t.x_axis().cross(f.x_axis()) + &t.y_axis().cross(f.y_axis()))
            + &t.z_axis().cross(f.z_axis());
        let e = (0.5 * &e).coords_in(&graph.world());
        let rows: Vec<_> = (0..3).map(|k| (e.element(k).unwrap(), 0.0, 0.0)).collect();
        Feature::from_rows(&ctx, &rows).unwrap()
    };
    graph
        .add_constraint(&mut b, &feature, "orientation")
        .unwrap();
    let mut problem = b.build().unwrap();
    let res = SqpSolver::new(SqpSettings::default()).solve(&mut problem);
    assert!(res.status.is_converged(), "{:?}", res.status);
    let rf = Matrix3::from_column_slice(problem.variable_value(&res.x, r.id()));
    let cos = ((target.matrix().transpose() * rf).trace() - 1.0) / 2.0;
    cos.clamp(-1.0, 1.0).acos().to_degrees()
}

#[test]
fn an_orientation_target_started_near_its_flip_reaches_the_target() {
    // The axis rows alone converge to the rotation by π, where they vanish too.
    let flipped = solve_orientation(false);
    assert!(
        flipped > 179.0,
        "axis rows alone ended {flipped:.2}° from the target"
    );
    // The logarithm rows vanish only at the target.
    let angle = solve_orientation(true);
    assert!(
        angle < 1e-3,
        "the frame target ended {angle:.4}° from the target"
    );
}
