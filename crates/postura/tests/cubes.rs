//! Tests of the cube-stacking formulations (paper Sec. VI-A) and of `postura bench cubes`.

use clap::Parser;
use postura::cli::bench_cubes;
use postura_bench::cubes::{
    self, check_feasibility, CubeAboveFixedPlane, CubeAboveVariablePlane, CubeSet, Formulation,
    Plane, QuaternionCubeAboveFixedPlane, QuaternionCubeAboveVariablePlane, RawPoint, RawRotation,
    SquaredNorm, SumOfHeights,
};
use postura_manifold::{make, ManifoldRef};
use postura_sqp::{check_function_derivatives, Function, HessianMode, HessianUpdate, SqpSolver};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::{Path, PathBuf};

fn cubes_file(n: usize) -> Option<PathBuf> {
    postura_robot::shared_data_for_tests(&format!("bench/cubes/cubes_{n}.json"))
}

fn temp_path(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("postura-cubes-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn random_point(m: &ManifoldRef, rng: &mut ChaCha8Rng) -> Vec<f64> {
    let mut x = vec![0.0; m.repr_size()];
    m.random_point(rng, &mut x);
    x
}

/// Checks a function's tangent Jacobian against central differences at random points.
fn check(f: &mut dyn Function, manifolds: &[ManifoldRef], rng: &mut ChaCha8Rng, scale: &[f64]) {
    for _ in 0..5 {
        let pts: Vec<Vec<f64>> = manifolds
            .iter()
            .zip(scale)
            .map(|(m, s)| random_point(m, rng).iter().map(|v| v * s).collect())
            .collect();
        let args: Vec<&[f64]> = pts.iter().map(|p| p.as_slice()).collect();
        let report = check_function_derivatives(f, manifolds, &args, 1e-6).unwrap();
        assert!(
            report.passes(1e-6),
            "{}: relative error {:.3e} at {:?}",
            f.name(),
            report.max_rel_error,
            report.worst
        );
        assert!(
            report.analytic.iter().any(|v| v.abs() > 1e-3),
            "{}: Jacobian is zero",
            f.name()
        );
    }
}

#[test]
fn manifold_functions_have_correct_derivatives() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let plane = Plane {
        n: [0.6, 0.0, 0.8],
        d: -1.2,
    };
    let mut f = CubeAboveFixedPlane::new("box".into(), plane, 1.0);
    check(&mut f, &[make::real(3), make::so3()], &mut rng, &[3.0, 1.0]);
    for above in [true, false] {
        let mut f = CubeAboveVariablePlane::new("sep".into(), above, 1.3);
        check(
            &mut f,
            &[make::real(3), make::so3(), make::real(1), make::s2()],
            &mut rng,
            &[3.0, 1.0, 2.0, 1.0],
        );
    }
}

#[test]
fn real_space_functions_have_correct_derivatives() {
    // Points of R^4 / R^3 far from unit norm exercise the derivatives of the normalization.
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let plane = Plane {
        n: [0.0, -0.6, 0.8],
        d: 0.4,
    };
    let mut f = QuaternionCubeAboveFixedPlane::new("box".into(), plane, 1.0);
    check(
        &mut f,
        &[make::real(3), make::real(4)],
        &mut rng,
        &[3.0, 1.5],
    );
    for above in [true, false] {
        let mut f = QuaternionCubeAboveVariablePlane::new("sep".into(), above, 0.8);
        check(
            &mut f,
            &[make::real(3), make::real(4), make::real(1), make::real(3)],
            &mut rng,
            &[3.0, 1.5, 2.0, 1.7],
        );
    }
    let mut f = SquaredNorm::new("norm".into(), 4);
    check(&mut f, &[make::real(4)], &mut rng, &[2.0]);
    let mut f = SumOfHeights::new(3);
    check(
        &mut f,
        &[make::real(3), make::real(3), make::real(3)],
        &mut rng,
        &[1.0, 1.0, 1.0],
    );
}

#[test]
fn both_formulations_agree_on_values() {
    // The same instance evaluated in both formulations gives the same constraint values
    // (the real space adds the norm rows at the end).
    let Some(path) = cubes_file(3) else {
        return;
    };
    let set = CubeSet::from_path(&path).unwrap();
    let inst = &set.instances[0];
    let mut pm = cubes::build_problem(&set, inst, Formulation::Manifold).unwrap();
    let mut pr = cubes::build_problem(&set, inst, Formulation::Real).unwrap();
    let (mm, mr) = (pm.problem.constraint_rows(), pr.problem.constraint_rows());
    // Paper: 32n + 8n² rows on manifolds, n(n+1)/2 more in real space.
    let n = set.n_cubes;
    assert_eq!(mm, 40 * n + 8 * n * (n - 1));
    assert_eq!(mr, mm + n * (n + 1) / 2);
    let mut cm = vec![0.0; mm];
    let mut cr = vec![0.0; mr];
    let x0m = pm.problem.initial_point().to_vec();
    let x0r = pr.problem.initial_point().to_vec();
    let fm = pm.problem.evaluate_values(&x0m, &mut cm);
    let fr = pr.problem.evaluate_values(&x0r, &mut cr);
    assert!((fm - fr).abs() < 1e-12);
    for k in 0..mm {
        assert!(
            (cm[k] - cr[k]).abs() < 1e-9,
            "row {k}: {} vs {}",
            cm[k],
            cr[k]
        );
    }
    for v in &cr[mm..] {
        assert!((v - 1.0).abs() < 1e-9);
    }
}

/// Two axis-aligned unit cubes stacked on the ground, a horizontal plane between them.
fn stacked_point(formulation: Formulation) -> RawPoint {
    let rot = match formulation {
        Formulation::Manifold => RawRotation::Matrix([1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]),
        Formulation::Real => RawRotation::Quaternion([1.0, 0.0, 0.0, 0.0]),
    };
    RawPoint {
        t: vec![[0.0, 0.0, 1.5], [0.1, 0.0, 0.5]],
        rotations: vec![rot, rot],
        d: vec![1.0],
        n: vec![[0.0, 0.0, 1.0]],
    }
}

fn small_set() -> CubeSet {
    let text = r#"{"n_cubes": 2, "cube_size": 1.0, "feasibility_tolerance": 1e-6,
        "box_planes": [{"n": [0,0,1], "d": 0}, {"n": [1,0,0], "d": -1.2}, {"n": [-1,0,0], "d": -1.2},
                       {"n": [0,1,0], "d": -1.2}, {"n": [0,-1,0], "d": -1.2}],
        "instances": [{"cubes": [{"t": [0,0,3], "q": [1,0,0,0]}, {"t": [0,0,1], "q": [0,1,0,0]}],
                       "planes": [{"i": 0, "j": 1, "n": [0,0,1], "d": 2}]}]}"#;
    CubeSet::from_json_str(text, Path::new("small.json")).unwrap()
}

#[test]
fn independent_check_accepts_feasible_and_names_violations() {
    let set = small_set();
    for f in Formulation::ALL {
        let p = stacked_point(f);
        let r = check_feasibility(&set, &p);
        assert!(r.holds(1e-9), "{f}: {r:?}");
        // Touching constraints: the ground, and the separating plane from both sides.
        assert!(r.max_violation.abs() < 1e-12);

        let mut q = p.clone();
        q.t[1][0] = 0.8; // cube 1 through the wall x = 1.2
        let r = check_feasibility(&set, &q);
        assert!((r.max_violation - 0.1).abs() < 1e-12, "{r:?}");
        assert!(r.worst.contains("cube 1 above box plane 2"), "{}", r.worst);

        let mut q = p.clone();
        q.t[0][2] = 1.4; // cube 0 dips below the separating plane
        let r = check_feasibility(&set, &q);
        assert!((r.max_violation - 0.1).abs() < 1e-12, "{r:?}");
        assert!(
            r.worst.contains("cube 0 above separating plane (0, 1)"),
            "{}",
            r.worst
        );
    }
    // Representation constraints.
    let mut p = stacked_point(Formulation::Real);
    p.rotations[0] = RawRotation::Quaternion([1.001, 0.0, 0.0, 0.0]);
    let r = check_feasibility(&set, &p);
    assert!(
        (r.max_violation - 1e-3).abs() < 1e-9 && r.worst == "|q0| = 1",
        "{r:?}"
    );
    let mut p = stacked_point(Formulation::Manifold);
    p.n[0] = [0.0, 0.0, 1.01];
    let r = check_feasibility(&set, &p);
    assert!(
        (r.max_violation - 0.01).abs() < 1e-9 && r.worst == "|n0_1| = 1",
        "{r:?}"
    );
}

#[test]
fn solutions_are_converted_to_unit_quaternions() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let so3 = make::so3();
    let m = random_point(&so3, &mut rng);
    let mut mat = [0.0; 9];
    mat.copy_from_slice(&m);
    let q: [f64; 4] = std::array::from_fn(|_| rng.gen_range(-1.0..1.0));
    let point = RawPoint {
        t: vec![[0.0; 3], [1.0; 3]],
        rotations: vec![RawRotation::Matrix(mat), RawRotation::Quaternion(q)],
        d: vec![0.5],
        n: vec![[0.0, 2.0, 0.0]],
    };
    let (poses, planes) = cubes::to_poses(&point);
    let rm = nalgebra::Matrix3::from_column_slice(&mat);
    let uq = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
        poses[0].q[0],
        poses[0].q[1],
        poses[0].q[2],
        poses[0].q[3],
    ));
    assert!((uq.to_rotation_matrix().matrix() - rm).abs().max() < 1e-12);
    assert!(poses[0].q[0] >= 0.0 && poses[1].q[0] >= 0.0);
    let qn = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    let s = q[0].signum();
    for (got, want) in poses[1].q.iter().zip(q) {
        assert!((got - s * want / qn).abs() < 1e-12);
    }
    assert_eq!(planes[0].n, [0.0, 1.0, 0.0]);
}

#[test]
fn parse_errors_name_the_file_and_field() {
    let p = Path::new("bad.json");
    let err = CubeSet::from_json_str(r#"{"n_cubes": 2}"#, p)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("bad.json") && err.contains("cube_size"),
        "{err}"
    );

    let good = std::fs::read_to_string(cubes_file(2).unwrap_or_default()).ok();
    let base = r#"{"n_cubes": 2, "cube_size": 1.0, "feasibility_tolerance": 1e-6,
        "box_planes": [{"n": [0,0,1], "d": 0}],
        "instances": [{"cubes": [{"t": [0,0,3], "q": QQ}, {"t": [0,0,1], "q": [1,0,0,0]}],
                       "planes": [{"i": II, "j": 1, "n": NN, "d": 2}]}]}"#;
    let make = |q: &str, i: &str, n: &str| base.replace("QQ", q).replace("II", i).replace("NN", n);
    let err = CubeSet::from_json_str(&make("[2,0,0,0]", "0", "[0,0,1]"), p)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("bad.json") && err.contains("instances[0].cubes[0].q"),
        "{err}"
    );
    let err = CubeSet::from_json_str(&make("[1,0,0,0]", "1", "[0,0,1]"), p)
        .unwrap_err()
        .to_string();
    assert!(err.contains("instances[0].planes[0]"), "{err}");
    let err = CubeSet::from_json_str(&make("[1,0,0,0]", "0", "[0,0,0]"), p)
        .unwrap_err()
        .to_string();
    assert!(err.contains("instances[0].planes[0].n"), "{err}");
    let err = CubeSet::from_json_str(&make("[1,0,0]", "0", "[0,0,1]"), p)
        .unwrap_err()
        .to_string();
    assert!(err.contains("bad.json") && err.contains("line"), "{err}");
    assert!(CubeSet::from_json_str(&make("[1,0,0,0]", "0", "[0,0,1]"), p).is_ok());
    if let Some(text) = good {
        let set = CubeSet::from_json_str(&text, p).unwrap();
        assert_eq!(set.n_cubes, 2);
        assert_eq!(set.instances.len(), 100);
        assert_eq!(set.box_planes.len(), 5);
    }
    let err = CubeSet::from_path(Path::new("/nonexistent/cubes_9.json"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("/nonexistent/cubes_9.json"), "{err}");
}

fn solve_and_check(n: usize) {
    let Some(path) = cubes_file(n) else {
        return;
    };
    let set = CubeSet::from_path(&path).unwrap();
    // Both formulations, with and without the floor on the BFGS approximation (without
    // it, the QP starts from the product-form inverse factor).
    for (f, regularize_bfgs) in Formulation::ALL
        .into_iter()
        .flat_map(|f| [(f, true), (f, false)])
    {
        let mut settings =
            bench_cubes::bench_settings(HessianUpdate::default(), HessianMode::Grouped, None);
        settings.regularize_bfgs = regularize_bfgs;
        let mut solver = SqpSolver::new(settings);
        let (o, r) = cubes::solve_instance(&set, 0, f, &mut solver).unwrap();
        assert!(
            o.status.is_converged(),
            "n={n} {f}: {} ({})",
            o.status,
            r.message
        );
        assert!(
            o.feasibility.holds(set.feasibility_tolerance),
            "n={n} {f}: {:?}",
            o.feasibility
        );
        assert!(o.success);
        // Gravity lowers the cubes: the cost decreases from the initial heights.
        let initial: f64 = set.instances[0].cubes.iter().map(|c| c.t[2]).sum();
        assert!(
            o.cost < initial,
            "n={n} {f}: cost {} ≥ initial {initial}",
            o.cost
        );
        // No cube lower than half its size: above the ground.
        for t in &o.point.t {
            assert!(t[2] >= 0.5 - 1e-6);
        }
    }
}

#[test]
fn two_cubes_solve_in_both_formulations() {
    solve_and_check(2);
}

#[test]
fn three_cubes_solve_in_both_formulations() {
    solve_and_check(3);
}

#[test]
fn cli_rejects_bad_arguments() {
    let parse = |args: &[&str]| postura::cli::Cli::try_parse_from(args);
    // `postura bench cubes --instances x.json FLAG VALUE`: the error names the value.
    let error_of = |flag: &str, value: &str| {
        parse(&[
            "postura",
            "bench",
            "cubes",
            "--instances",
            "x.json",
            flag,
            value,
        ])
        .unwrap_err()
        .to_string()
    };
    let e = error_of("--formulation", "curved");
    assert!(e.contains("curved"), "{e}");
    let e = error_of("--hessian", "dfp");
    assert!(e.contains("dfp"), "{e}");
    for bad in ["0", "-1", "nan", "inf", "x"] {
        let e = error_of("--initial-hessian-scale", bad);
        assert!(
            e.contains("--initial-hessian-scale") && e.contains(bad),
            "{e}"
        );
    }
    let cli = parse(&[
        "postura",
        "bench",
        "cubes",
        "--instances",
        "/nonexistent/c.json",
    ])
    .unwrap();
    let e = format!("{:#}", postura::cli::run(cli).unwrap_err());
    assert!(e.contains("/nonexistent/c.json"), "{e}");
    let cli = parse(&[
        "postura",
        "bench",
        "cubes",
        "--instances",
        "a.json",
        "b.json",
        "--solutions",
        "s.json",
    ])
    .unwrap();
    let e = format!("{:#}", postura::cli::run(cli).unwrap_err());
    assert!(e.contains("--solutions"), "{e}");
    // A malformed results file is named with its line.
    let bad = temp_path("bad.jsonl");
    std::fs::write(&bad, "{\"solver\": 1}\n").unwrap();
    let cli = parse(&[
        "postura",
        "bench",
        "cubes",
        "--plot",
        "x.png",
        "--from",
        bad.to_str().unwrap(),
    ])
    .unwrap();
    let e = format!("{:#}", postura::cli::run(cli).unwrap_err());
    assert!(e.contains("bad.jsonl") && e.contains("line 1"), "{e}");
}

#[test]
fn summaries_record_the_initial_hessian_scale() {
    let set = small_set();
    let mut settings = bench_cubes::bench_settings(HessianUpdate::Bfgs, HessianMode::Grouped, None);
    settings.initial_hessian_scale = 0.25;
    let mut solver = SqpSolver::new(settings.clone());
    let (o, _) = cubes::solve_instance(&set, 0, Formulation::Manifold, &mut solver).unwrap();
    assert!(o.success, "{}", o.status);
    let s = cubes::summarize(set.n_cubes, Formulation::Manifold, &settings, &[o]);
    assert_eq!(s.initial_hessian_scale, 0.25);
    // Older result files without the field read as the default scale.
    let mut v = serde_json::to_value(&s).unwrap();
    v.as_object_mut().unwrap().remove("initial_hessian_scale");
    let back: cubes::BenchSummary = serde_json::from_value(v).unwrap();
    assert_eq!(back.initial_hessian_scale, 1.0);
    assert!(back.regularize_bfgs);
    settings.regularize_bfgs = false;
    let s = cubes::summarize(set.n_cubes, Formulation::Manifold, &settings, &[]);
    assert!(!s.regularize_bfgs);
}

#[test]
fn cli_writes_solutions_in_instance_order() {
    let Some(path) = cubes_file(2) else {
        return;
    };
    let out = temp_path("solutions.json");
    let cli = postura::cli::Cli::try_parse_from([
        "postura",
        "bench",
        "cubes",
        "--instances",
        path.to_str().unwrap(),
        "--formulation",
        "real",
        "--limit",
        "2",
        "--solutions",
        out.to_str().unwrap(),
    ])
    .unwrap();
    postura::cli::run(cli).unwrap();
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let inst = v["instances"].as_array().unwrap();
    assert_eq!(inst.len(), 2);
    let set = CubeSet::from_path(&path).unwrap();
    for (k, s) in inst.iter().enumerate() {
        assert!(s["status"].is_string());
        assert_eq!(s["cubes"].as_array().unwrap().len(), 2);
        assert_eq!(s["planes"].as_array().unwrap().len(), 1);
        let q: Vec<f64> = serde_json::from_value(s["cubes"][0]["q"].clone()).unwrap();
        assert!((q.iter().map(|v| v * v).sum::<f64>() - 1.0).abs() < 1e-9);
        // Cubes fall: each final height is at most its initial one plus a cube size
        // (a weak property that ties the record to its instance).
        let z: f64 = serde_json::from_value(s["cubes"][0]["t"][2].clone()).unwrap();
        assert!(z <= set.instances[k].cubes[0].t[2] + set.cube_size + 1e-9);
    }
}

#[test]
fn plot_draws_a_png_from_summaries() {
    let mut lines = String::new();
    for f in ["manifold", "real"] {
        for n in 2..=4 {
            lines.push_str(&format!(
                "{{\"solver\":\"postura\",\"formulation\":\"{f}\",\"hessian\":\"sr1\",\"n_cubes\":{n},\"instances\":10,\
                 \"success_rate\":0.99,\"median_iterations\":{},\"median_time_s\":{},\
                 \"median_time_per_iteration_s\":{},\"median_cost\":3.0}}\n",
                10 * n,
                1e-3 * n as f64,
                1e-4
            ));
        }
    }
    let from = temp_path("runs.jsonl");
    std::fs::write(&from, lines).unwrap();
    let png = temp_path("fig8.png");
    let summaries = bench_cubes::read_summaries(&from).unwrap();
    assert_eq!(summaries.len(), 6);
    postura_bench::cubes_plot::plot_fig8(&png, &summaries).unwrap();
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[1..4], b"PNG");
}

/// Individual BFGS updates (one approximation per row) give rows with negative curvature
/// positive definite models; on these instances of three cubes the main phase then took
/// accepted steps of 1e-9 while stationarity stayed near 0.5, up to the iteration limit.
/// The model is now restarted after a tiny accepted step as after a tiny rejected one, and
/// they converge to feasible stacks.
#[test]
fn individual_bfgs_restarts_a_model_that_crawls() {
    let Some(path) = cubes_file(3) else {
        return;
    };
    let set = CubeSet::from_path(&path).unwrap();
    for index in [5, 30] {
        let settings =
            bench_cubes::bench_settings(HessianUpdate::Bfgs, HessianMode::Individual, None);
        let mut solver = SqpSolver::new(settings);
        let (o, r) =
            cubes::solve_instance(&set, index, Formulation::Manifold, &mut solver).unwrap();
        assert!(o.success, "instance {index}: {} ({})", o.status, r.message);
        assert!(
            r.iterations < 250,
            "instance {index}: {} iterations",
            r.iterations
        );
    }
}
