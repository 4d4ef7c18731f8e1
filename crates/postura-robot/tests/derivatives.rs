//! Every Jacobian checked against central finite differences taken through the
//! configuration manifold's retraction (base rotation perturbed as R exp([ε e_i]×)).
use nalgebra::{DMatrix, Vector3};
use postura_robot::{
    humanoid, shared_data_for_tests, CollisionModel, CollisionOptions, ConvexShape, Data,
    ExternalWrench, LoadOptions, Model, RootKind, ShapeKind, WorldShape,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const H: f64 = 1e-6;

fn random_configuration(model: &Model, rng: &mut ChaCha8Rng) -> Vec<f64> {
    let m = model.configuration_manifold();
    let mut x = vec![0.0; m.repr_size()];
    m.random_point(rng, &mut x);
    let off = model.base_repr();
    for (j, info) in model.joints().iter().enumerate() {
        let (lo, hi) = (info.lower.max(-3.0), info.upper.min(3.0));
        x[off + j] = rng.gen_range(lo..=hi);
    }
    x
}

fn random_vec(rng: &mut ChaCha8Rng, s: f64) -> Vector3<f64> {
    Vector3::new(
        rng.gen_range(-s..s),
        rng.gen_range(-s..s),
        rng.gen_range(-s..s),
    )
}

/// Central differences of `f` (m outputs) along every tangent direction at x.
fn fd_tangent(
    model: &Model,
    x: &[f64],
    m: usize,
    mut f: impl FnMut(&[f64], &mut [f64]),
) -> DMatrix<f64> {
    let man = model.configuration_manifold();
    let nv = model.nv();
    let mut out = DMatrix::zeros(m, nv);
    let (mut xp, mut xm) = (vec![0.0; x.len()], vec![0.0; x.len()]);
    let (mut fp, mut fm) = (vec![0.0; m], vec![0.0; m]);
    for k in 0..nv {
        let mut z = vec![0.0; nv];
        z[k] = H;
        man.retract(x, &z, &mut xp);
        z[k] = -H;
        man.retract(x, &z, &mut xm);
        f(&xp, &mut fp);
        f(&xm, &mut fm);
        for i in 0..m {
            out[(i, k)] = (fp[i] - fm[i]) / (2.0 * H);
        }
    }
    out
}

fn assert_close(what: &str, analytic: &DMatrix<f64>, fd: &DMatrix<f64>) {
    let scale = analytic.amax().max(fd.amax()).max(1e-12);
    let err = (analytic - fd).amax();
    assert!(
        err <= 1e-6 * scale,
        "{what}: max error {err:e} (scale {scale:e})"
    );
}

fn models() -> Vec<(String, Model)> {
    let mut v = vec![
        (
            "humanoid".to_string(),
            humanoid::model(RootKind::FreeFlyer).unwrap(),
        ),
        (
            "humanoid fixed".to_string(),
            humanoid::model(RootKind::Fixed).unwrap(),
        ),
    ];
    // Ball joints (SO(3) factors of the configuration) at the hips and shoulders.
    let balls = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../examples/robots/mjcf_ball_humanoid.xml"
    );
    for root in [RootKind::FreeFlyer, RootKind::Fixed] {
        let opts = LoadOptions {
            root,
            ..Default::default()
        };
        let m = Model::from_file(balls, &opts).unwrap();
        assert_eq!(m.ball_count(), 4);
        v.push((format!("ball-joint humanoid {root:?}"), m));
    }
    if let Some(talos) = shared_data_for_tests("robots/talos_data/robots/talos_reduced.urdf") {
        v.push((
            "talos".into(),
            Model::from_urdf_file(&talos, &LoadOptions::default()).unwrap(),
        ));
    }
    v
}

#[test]
fn link_and_com_jacobians_match_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for (name, model) in models() {
        let mut data = Data::new(&model);
        let nv = model.nv();
        for _ in 0..2 {
            let x = random_configuration(&model, &mut rng);
            let link = rng.gen_range(0..model.links().len());
            let p = random_vec(&mut rng, 0.2);
            model.forward_kinematics(&mut data, &x).unwrap();
            let mut j = DMatrix::zeros(6, nv);
            model
                .link_jacobian(&mut data, link, &p, j.as_view_mut())
                .unwrap();
            let (r0, _) = model.link_placement(&data, link);
            let mut d2 = Data::new(&model);
            let fd = fd_tangent(&model, &x, 12, |xx, out| {
                model.forward_kinematics(&mut d2, xx).unwrap();
                let (r, t) = model.link_placement(&d2, link);
                let pw = t + r * p;
                out[..3].copy_from_slice(pw.as_slice());
                out[3..].copy_from_slice(r.as_slice());
            });
            // Linear rows directly; angular rows from dR = [ω]× R: ω = vee(dR R0ᵀ).
            let mut fd6 = DMatrix::zeros(6, nv);
            for k in 0..nv {
                for i in 0..3 {
                    fd6[(i, k)] = fd[(i, k)];
                }
                let dr = nalgebra::Matrix3::from_column_slice(&fd.column(k).as_slice()[3..12]);
                let w = dr * r0.transpose();
                fd6[(3, k)] = 0.5 * (w[(2, 1)] - w[(1, 2)]);
                fd6[(4, k)] = 0.5 * (w[(0, 2)] - w[(2, 0)]);
                fd6[(5, k)] = 0.5 * (w[(1, 0)] - w[(0, 1)]);
            }
            assert_close(&format!("{name}: link Jacobian"), &j, &fd6);

            let mut jc = DMatrix::zeros(3, nv);
            model
                .center_of_mass_jacobian(&mut data, jc.as_view_mut())
                .unwrap();
            let fdc = fd_tangent(&model, &x, 3, |xx, out| {
                model.forward_kinematics(&mut d2, xx).unwrap();
                out.copy_from_slice(model.center_of_mass(&mut d2).unwrap().as_slice());
            });
            assert_close(&format!("{name}: CoM Jacobian"), &jc, &fdc);
        }
    }
}

#[test]
fn torque_jacobian_matches_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    for (name, model) in models() {
        let nv = model.nv();
        let mut data = Data::new(&model);
        for _ in 0..2 {
            let x = random_configuration(&model, &mut rng);
            let wrenches: Vec<ExternalWrench> = (0..4)
                .map(|_| ExternalWrench {
                    link: rng.gen_range(0..model.links().len()),
                    point: random_vec(&mut rng, 0.2),
                    force: random_vec(&mut rng, 100.0),
                    couple: random_vec(&mut rng, 10.0),
                })
                .collect();
            model.forward_kinematics(&mut data, &x).unwrap();
            let mut dq = DMatrix::zeros(nv, nv);
            let mut dw = DMatrix::zeros(nv, 9 * wrenches.len());
            let tau = model
                .static_torques_jacobian(&mut data, &wrenches, dq.as_view_mut(), dw.as_view_mut())
                .unwrap()
                .to_vec();
            let mut d2 = Data::new(&model);
            let tau2 = {
                model.forward_kinematics(&mut d2, &x).unwrap();
                model.static_torques(&mut d2, &wrenches).unwrap().to_vec()
            };
            assert_eq!(tau, tau2);
            let fd = fd_tangent(&model, &x, nv, |xx, out| {
                model.forward_kinematics(&mut d2, xx).unwrap();
                out.copy_from_slice(model.static_torques(&mut d2, &wrenches).unwrap());
            });
            assert_close(&format!("{name}: dtau/dq"), &dq, &fd);
            // Wrench variables: force, couple, link-frame point.
            let mut fdw = DMatrix::zeros(nv, 9 * wrenches.len());
            model.forward_kinematics(&mut d2, &x).unwrap();
            for e in 0..wrenches.len() {
                for c in 0..9 {
                    let mut eval = |s: f64| {
                        let mut w = wrenches.clone();
                        let v = match c / 3 {
                            0 => &mut w[e].force,
                            1 => &mut w[e].couple,
                            _ => &mut w[e].point,
                        };
                        v[c % 3] += s;
                        model.static_torques(&mut d2, &w).unwrap().to_vec()
                    };
                    let (p, m) = (eval(H), eval(-H));
                    for i in 0..nv {
                        fdw[(i, 9 * e + c)] = (p[i] - m[i]) / (2.0 * H);
                    }
                }
            }
            assert_close(&format!("{name}: dtau/dwrench"), &dw, &fdw);
        }
    }
}

#[test]
fn equilibrium_rows_are_total_wrench() {
    // τ[0..3] = −(total force), whatever the posture: the residual base wrench.
    let model = humanoid::model(RootKind::FreeFlyer).unwrap();
    let mut data = Data::new(&model);
    let x = model.reference_posture("half_sitting").unwrap().to_vec();
    model.forward_kinematics(&mut data, &x).unwrap();
    let m = model.total_mass();
    let mg = m * 9.81;
    let soles = [
        model.link_index("left_sole").unwrap(),
        model.link_index("right_sole").unwrap(),
    ];
    let w: Vec<ExternalWrench> = soles
        .iter()
        .map(|&l| ExternalWrench {
            link: l,
            point: Vector3::zeros(),
            force: Vector3::new(0.0, 0.0, mg / 2.0),
            couple: Vector3::zeros(),
        })
        .collect();
    let tau = model.static_torques(&mut data, &w).unwrap();
    for (i, t) in tau.iter().enumerate().take(3) {
        assert!(t.abs() < 1e-9, "force residual {i}: {t}");
    }
}

#[test]
fn distance_gradients_match_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let model = humanoid::model(RootKind::FreeFlyer).unwrap();
    let nv = model.nv();
    for kind in [ShapeKind::Capsules, ShapeKind::ConvexHulls] {
        let cm = CollisionModel::build(
            &model,
            CollisionOptions {
                kind,
                skip_unusable_meshes: false,
            },
        )
        .unwrap();
        let mut data = Data::new(&model);
        let wall = WorldShape {
            shape: ConvexShape::Box {
                half_extents: Vector3::new(0.05, 1.0, 1.0),
            },
            rotation: nalgebra::Matrix3::identity(),
            translation: Vector3::new(0.8, 0.0, 1.0),
        };
        let mut checked = 0;
        while checked < 6 {
            let x = random_configuration(&model, &mut rng);
            let pairs = cm.self_collision_pairs();
            let (i, j) = pairs[rng.gen_range(0..pairs.len())];
            let world = checked % 2 == 1;
            model.forward_kinematics(&mut data, &x).unwrap();
            let res = if world {
                cm.distance_to_world(&model, &data, i, &wall).unwrap()
            } else {
                cm.distance(&model, &data, i, j).unwrap()
            };
            if res.distance < 0.02 {
                continue; // gradients are checked on separated shapes
            }
            let mut g = vec![0.0; nv];
            cm.distance_gradient(&model, &mut data, &res, i, (!world).then_some(j), &mut g)
                .unwrap();
            let mut d2 = Data::new(&model);
            let fd = fd_tangent(&model, &x, 1, |xx, out| {
                model.forward_kinematics(&mut d2, xx).unwrap();
                out[0] = if world {
                    cm.distance_to_world(&model, &d2, i, &wall)
                        .unwrap()
                        .distance
                } else {
                    cm.distance(&model, &d2, i, j).unwrap().distance
                };
            });
            let ga = DMatrix::from_row_slice(1, nv, &g);
            let scale = ga.amax().max(1e-9);
            let err = (&ga - &fd).amax();
            // Capsule-capsule distances are analytic; any pair involving a box or a hull
            // goes through parry's GJK/EPA (iterative, ~1e-6 absolute): looser tolerance.
            let tol = if kind == ShapeKind::Capsules && !world {
                1e-6
            } else {
                1e-4
            };
            assert!(
                err <= tol * scale,
                "{kind:?} pair ({i},{j}) world={world}: err {err:e} scale {scale:e}"
            );
            checked += 1;
        }
    }
}
