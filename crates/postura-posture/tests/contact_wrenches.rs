//! Contact wrenches on the geometric layer: the equilibrium rows written from them match
//! an independent recomputation with the robot layer's kinematics and finite
//! differences, the contact's resultant wrench matches its point forces, and postures
//! solved with either formulation of the equilibrium verify.
use nalgebra::Vector3;
use postura_manifold::{make, ManifoldRef};
use postura_posture::{
    parse_scenario, verify, CheckKind, EquilibriumForm, ForceFeature, PostureSpec, ScenarioOptions,
    TaskSpec, VerifyTolerances, WrenchModel, DEFAULT_SCENARIO,
};
use postura_sqp::check_function_derivatives;

fn default_spec() -> PostureSpec {
    parse_scenario(DEFAULT_SCENARIO, "default", &ScenarioOptions::default()).unwrap()
}

/// A configuration near the start: the joints moved along a fixed pseudo-random direction.
fn moved(x: &[f64]) -> Vec<f64> {
    let mut y = x.to_vec();
    for (i, v) in y[12..].iter_mut().enumerate() {
        *v += 0.07 * (i as f64 * 1.3).sin();
    }
    y
}

/// Pseudo-random force variables (in force units) of the given sizes.
fn forces(sizes: &[usize]) -> Vec<Vec<f64>> {
    sizes
        .iter()
        .enumerate()
        .map(|(c, &n)| {
            (0..n)
                .map(|k| ((c * 7 + k) as f64 * 0.9).cos() + if k % 3 == 2 { 1.5 } else { 0.0 })
                .collect()
        })
        .collect()
}

/// The application points (world) of each contact at configuration `x`, from the robot
/// layer's link placement and the contact's frame and corners.
fn application_points(spec: &PostureSpec, x: &[f64]) -> Vec<Vec<Vector3<f64>>> {
    let model = &spec.robots[0].model;
    let mut data = postura_robot::Data::new(model);
    model.forward_kinematics(&mut data, x).unwrap();
    spec.contacts
        .iter()
        .map(|c| {
            let (rl, pl) = model.link_placement(&data, c.link);
            let (r, p) = c.frame;
            let local: Vec<Vector3<f64>> = match &c.wrench {
                WrenchModel::Corners(cs) => cs.clone(),
                _ => vec![Vector3::zeros()],
            };
            local.iter().map(|k| pl + rl * (p + r * k)).collect()
        })
        .collect()
}

#[test]
fn equilibrium_rows_match_an_independent_recomputation_and_finite_differences() {
    let spec = default_spec();
    let model = spec.robots[0].model.clone();
    let x = moved(&spec.robots[0].initial);
    let sizes: Vec<usize> = spec
        .contacts
        .iter()
        .map(|c| match &c.wrench {
            WrenchModel::Corners(cs) => 3 * cs.len(),
            WrenchModel::Force => 3,
            WrenchModel::Wrench => 6,
        })
        .collect();
    let f = forces(&sizes);
    let unit = spec.force_unit(0);
    let points = application_points(&spec, &x);
    let contacts: Vec<usize> = (0..spec.contacts.len()).collect();
    let weight = model.total_mass() * model.gravity();
    // Independent: Σ f + m g and Σ (P − G) × f about the CoM, in N and N·m.
    let mut data = postura_robot::Data::new(&model);
    model.forward_kinematics(&mut data, &x).unwrap();
    let com = model.center_of_mass(&mut data).unwrap();
    let (mut rf, mut rm) = (weight, Vector3::zeros());
    for (c, pts) in points.iter().enumerate() {
        for (k, p) in pts.iter().enumerate() {
            let fk = unit * Vector3::from_column_slice(&f[c][3 * k..3 * k + 3]);
            rf += fk;
            rm += (p - com).cross(&fk);
        }
    }
    // Variables by id, in creation order: base translation, rotation, joints, then one
    // force variable per contact.
    let mut manifolds: Vec<ManifoldRef> = vec![make::real(3), make::so3(), make::real(model.nq())];
    manifolds.extend(sizes.iter().map(|&n| make::real(n)));
    let mut values: Vec<&[f64]> = vec![&x[0..3], &x[3..12], &x[12..]];
    values.extend(f.iter().map(|v| v.as_slice()));
    let mut checked = false;
    spec.clone()
        .build_with(|graph, _| {
            let ctx = graph.context().clone();
            let feature = graph.equilibrium(0, &contacts, &[], weight, unit).unwrap();
            let mut fun = ctx.to_function(&feature.expr, "equilibrium").unwrap();
            assert_eq!(fun.variables().len(), 3 + sizes.len());
            let value = evaluate_checked(&mut fun, &manifolds, &values);
            for k in 0..3 {
                assert_close(unit * value[k], rf[k], rf.norm(), "force row");
                assert_close(unit * value[3 + k], rm[k], rm.norm(), "moment row");
            }
            // Contact 0's resultant at its frame's origin O: Σ f and Σ (P − O) × f.
            let w = graph.contact_wrench(0).unwrap();
            let origin = w.point().coords_in(&graph.world());
            let stacked = ctx.stack(&[&origin, &w.to_array()]).unwrap();
            let mut fun = ctx.to_function(&stacked, "contact wrench").unwrap();
            let value = evaluate_checked(&mut fun, &manifolds, &values);
            let o = Vector3::from_column_slice(&value[0..3]);
            let (mut wf, mut wm) = (Vector3::zeros(), Vector3::zeros());
            for (k, p) in points[0].iter().enumerate() {
                let fk = unit * Vector3::from_column_slice(&f[0][3 * k..3 * k + 3]);
                wf += fk;
                wm += (p - o).cross(&fk);
            }
            assert!((o - points[0].iter().sum::<Vector3<f64>>() / 4.0).norm() < 1e-12);
            for k in 0..3 {
                assert_close(value[3 + k], wf[k], wf.norm(), "contact force");
                assert_close(value[6 + k], wm[k], wm.norm(), "contact moment");
            }
            // The force features of contact 0 (a sole): a component along a direction of
            // its contact frame, the squared magnitude, the couple about a world axis.
            let (rc, _) = {
                let mut d = postura_robot::Data::new(&model);
                model.forward_kinematics(&mut d, &x).unwrap();
                let (rl, _) = model.link_placement(&d, spec.contacts[0].link);
                (rl * spec.contacts[0].frame.0, ())
            };
            let dir = Vector3::new(0.3, -0.2, 0.9).normalize();
            let cases = [
                (
                    ForceFeature::Along {
                        direction: dir,
                        in_contact_frame: true,
                    },
                    wf.dot(&(rc * dir)) / unit,
                ),
                (ForceFeature::Magnitude, wf.norm_squared() / (unit * unit)),
                (
                    ForceFeature::Couple {
                        axis: dir,
                        in_contact_frame: false,
                    },
                    wm.dot(&dir) / unit,
                ),
            ];
            for (feature, expected) in cases {
                let ft = graph.force_feature(0, &feature, 0.0, 1.0, unit).unwrap();
                let mut fun = ctx.to_function(&ft.expr, "force feature").unwrap();
                let value = evaluate_checked(&mut fun, &manifolds, &values);
                assert_close(value[0], expected, expected.abs(), "force feature");
            }
            checked = true;
            Ok(())
        })
        .unwrap();
    assert!(checked);
}

fn assert_close(a: f64, b: f64, scale: f64, what: &str) {
    assert!((a - b).abs() <= 1e-9 * (1.0 + scale), "{what}: {a} vs {b}");
}

/// Evaluates a graph function at the values of its variables (`values[id]`), checks its
/// Jacobian against central finite differences, and returns its value.
fn evaluate_checked(
    fun: &mut postura_expr::GraphFunction,
    manifolds: &[ManifoldRef],
    values: &[&[f64]],
) -> Vec<f64> {
    use postura_sqp::Function;
    let ids: Vec<usize> = fun.variables().iter().map(|v| v.0).collect();
    let ms: Vec<ManifoldRef> = ids.iter().map(|&i| manifolds[i].clone()).collect();
    let args: Vec<&[f64]> = ids.iter().map(|&i| values[i]).collect();
    let mut off = 0;
    let ranges: Vec<std::ops::Range<usize>> = args
        .iter()
        .map(|a| {
            off += a.len();
            off - a.len()..off
        })
        .collect();
    let flat = args.concat();
    let mut value = vec![0.0; fun.output_size()];
    fun.evaluate(postura_sqp::Args::new(&flat, &ranges), &mut value, None);
    let report = check_function_derivatives(fun, &ms, &args, 1e-6).unwrap();
    assert!(
        report.passes(1e-6),
        "{}: derivative error {:.2e} at {:?}",
        fun.name(),
        report.max_rel_error,
        report.worst
    );
    value
}

/// Solves the default scenario with `form` and `torque_limits`, and asserts that it
/// converged and verified.
fn assert_solves_and_verifies(form: EquilibriumForm, torque_limits: bool) {
    let mut spec = default_spec();
    spec.settings.equilibrium = form;
    spec.robots[0].torque_limits = torque_limits;
    let sol = spec.build().unwrap().solve();
    let report = verify(&sol, &VerifyTolerances::default());
    assert!(sol.status.is_converged(), "{form:?}: {}", sol.summary());
    assert!(report.passed(), "{form:?}: {}", report.summary());
}

#[test]
fn both_equilibrium_forms_give_verified_postures() {
    assert_solves_and_verifies(EquilibriumForm::GeometricLayer, true);
    assert_solves_and_verifies(EquilibriumForm::InverseStatics, true);
    // Without torque limits the default writes the equilibrium on the geometric layer.
    assert_solves_and_verifies(EquilibriumForm::Auto, false);
}

#[test]
fn magnitude_and_couple_tasks_hold_in_the_solved_posture() {
    let mut spec = default_spec();
    // At most 300 N on the left foot, and no couple about its vertical axis.
    spec.tasks.push(TaskSpec::Force {
        contact: 0,
        feature: ForceFeature::Magnitude,
        lower: 0.0,
        upper: 300.0,
    });
    spec.tasks.push(TaskSpec::Force {
        contact: 0,
        feature: ForceFeature::Couple {
            axis: Vector3::z(),
            in_contact_frame: true,
        },
        lower: 0.0,
        upper: 0.0,
    });
    let sol = spec.build().unwrap().solve();
    assert!(sol.status.is_converged(), "{}", sol.summary());
    let report = verify(&sol, &VerifyTolerances::default());
    assert!(report.passed(), "{}", report.summary());
    assert_eq!(report.of_kind(CheckKind::TaskForce).count(), 2);
    let c = &sol.contacts[0];
    let f: Vector3<f64> = c.point_forces.iter().map(|(_, f)| f).sum();
    assert!(f.norm() <= 300.0 + 1e-6, "{} N", f.norm());
}
