//! Ball joints as SO(3) configuration factors: the layout, the keyframe, kinematics
//! and statics against the same robot with three hinges in place of each hip ball, and
//! the MJCF export read back. Their derivatives are checked in `derivatives.rs`, and
//! against MuJoCo in `mujoco.rs`.
use nalgebra::{Matrix3, Vector3};
use postura_robot::spatial::axis_angle;
use postura_robot::{Data, ExternalWrench, LoadOptions, Model, NodeJoint, RootKind};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const BALLS: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../examples/robots/mjcf_ball_humanoid.xml"
);
const HINGES: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../examples/robots/mjcf_humanoid.xml"
);

fn load(path: &str) -> Model {
    Model::from_file(path, &LoadOptions::default()).unwrap()
}

#[test]
fn ball_joints_are_rotation_factors_of_the_configuration() {
    let m = load(BALLS);
    assert_eq!((m.nq(), m.ball_count()), (10, 4));
    assert_eq!(m.nv(), 6 + 10 + 12);
    assert_eq!(m.repr_size(), 12 + 10 + 36);
    let man = m.configuration_manifold();
    assert_eq!((man.repr_size(), man.tangent_size()), (58, 28));
    let names: Vec<&str> = m.ball_joints().iter().map(|b| b.name.as_str()).collect();
    assert_eq!(
        names,
        ["left_hip", "right_hip", "left_shoulder", "right_shoulder"]
    );
    let hip = &m.ball_joints()[0];
    assert!((hip.max_angle - 100f64.to_radians()).abs() < 1e-15);
    assert_eq!(hip.effort, [200.0, 250.0, 150.0], "one motor per axis");
    assert_eq!(m.links()[hip.child_link].name, "left_thigh");
    let node = m.links()[hip.child_link].node;
    assert_eq!(m.node_joint(node), NodeJoint::Ball(0));
    assert_eq!(
        m.node_columns(node),
        m.ball_tangent_index(0)..m.ball_tangent_index(0) + 3
    );
    assert_eq!(m.torque_limits().len(), m.nv() - 6);
    // The keyframe's quaternions become the ball rotations, in MuJoCo's qpos order.
    let x = m.reference_posture("stand").unwrap();
    let ry = axis_angle(&Vector3::y(), -0.35);
    assert!(
        (m.ball_rotation(x, 0) - ry).norm() < 1e-12,
        "{} vs {ry}",
        m.ball_rotation(x, 0)
    );
    assert!((m.ball_rotation(x, 1) - ry).norm() < 1e-12);
    let rx = axis_angle(&Vector3::x(), 0.2);
    assert!((m.ball_rotation(x, 2) - rx).norm() < 1e-12);
    assert!((x[m.joint_repr_index(m.joint_index("left_knee").unwrap())] - 0.7).abs() < 1e-15);
    // The neutral configuration holds identity ball rotations.
    let n = m.neutral_configuration();
    assert_eq!(m.ball_rotation(&n, 3), Matrix3::identity());
}

/// The hinge robot's configuration whose hips turn like the ball robot's: the hinge
/// chain x, z, y gives R = Rx(a) Rz(b) Ry(c).
fn hinge_twin(
    balls: &Model,
    hinges: &Model,
    angles: &[(f64, f64, f64); 2],
) -> (Vec<f64>, Vec<f64>) {
    let mut xb = balls.reference_posture("stand").unwrap().to_vec();
    let mut xh = hinges.reference_posture("stand").unwrap().to_vec();
    xb[..12].copy_from_slice(&xh[..12]);
    for (side, &(a, b, c)) in ["left", "right"].iter().zip(angles) {
        let r = axis_angle(&Vector3::x(), a)
            * axis_angle(&Vector3::z(), b)
            * axis_angle(&Vector3::y(), c);
        let k = balls.ball_index(&format!("{side}_hip")).unwrap();
        balls.set_ball_rotation(&mut xb, k, &r);
        for (axis, v) in ["x", "z", "y"].iter().zip([a, b, c]) {
            let j = hinges.joint_index(&format!("{side}_hip_{axis}")).unwrap();
            xh[hinges.joint_repr_index(j)] = v;
        }
        for name in ["knee", "ankle_y", "ankle_x"] {
            let jh = hinges.joint_index(&format!("{side}_{name}")).unwrap();
            let jb = balls.joint_index(&format!("{side}_{name}")).unwrap();
            xb[balls.joint_repr_index(jb)] = xh[hinges.joint_repr_index(jh)];
        }
    }
    (xb, xh)
}

#[test]
fn a_hip_ball_moves_the_leg_like_three_hinges_and_carries_the_same_moment() {
    let (balls, hinges) = (load(BALLS), load(HINGES));
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let (mut db, mut dh) = (Data::new(&balls), Data::new(&hinges));
    for _ in 0..4 {
        let mut angle = || rng.gen_range(-0.8..0.8);
        let angles = [(angle(), angle(), angle()), (angle(), angle(), angle())];
        let (xb, xh) = hinge_twin(&balls, &hinges, &angles);
        balls.forward_kinematics(&mut db, &xb).unwrap();
        hinges.forward_kinematics(&mut dh, &xh).unwrap();
        for link in ["left_thigh", "left_shin", "left_sole", "right_foot"] {
            let (rb, pb) = balls.link_placement(&db, balls.link_index(link).unwrap());
            let (rh, ph) = hinges.link_placement(&dh, hinges.link_index(link).unwrap());
            assert!(
                (pb - ph).norm() < 1e-14 && (rb - rh).norm() < 1e-14,
                "{link}"
            );
        }
        // A push on the left foot: the hip's moment about its centre, seen through the
        // ball's three child-frame axes and through the three hinge axes, is the same.
        let push = ExternalWrench {
            link: balls.link_index("left_sole").unwrap(),
            point: Vector3::new(0.05, 0.01, 0.0),
            force: Vector3::new(20.0, -15.0, 300.0),
            couple: Vector3::new(1.0, 2.0, -3.0),
        };
        let tb = balls.static_torques(&mut db, &[push]).unwrap().to_vec();
        let push_h = ExternalWrench {
            link: hinges.link_index("left_sole").unwrap(),
            ..push
        };
        let th = hinges.static_torques(&mut dh, &[push_h]).unwrap().to_vec();
        let c = balls.ball_tangent_index(0);
        let thigh = balls.link_index("left_thigh").unwrap();
        let (r_thigh, _) = balls.link_placement(&db, thigh);
        let moment_ball = r_thigh * Vector3::new(tb[c], tb[c + 1], tb[c + 2]);
        let mut axes = Matrix3::zeros();
        let mut tau = Vector3::zeros();
        for (k, axis) in ["x", "z", "y"].iter().enumerate() {
            let j = hinges.joint_index(&format!("left_hip_{axis}")).unwrap();
            let node = hinges.joint_node(j);
            let (r, _) = dh.node_placement(node);
            axes.set_row(k, &(r * hinges.joints()[j].axis).transpose());
            tau[k] = th[hinges.joint_tangent_index(j)];
        }
        let moment_hinges = axes.try_inverse().unwrap() * tau;
        assert!(
            (moment_ball - moment_hinges).norm() < 1e-9 * moment_ball.norm(),
            "{moment_ball} vs {moment_hinges}"
        );
        // The base wrench and every other joint agree too.
        for k in 0..6 {
            assert!(
                (tb[k] - th[k]).abs() < 1e-9 * (1.0 + th[k].abs()),
                "base row {k}"
            );
        }
        let knee_b = tb[balls.joint_tangent_index(balls.joint_index("left_knee").unwrap())];
        let knee_h = th[hinges.joint_tangent_index(hinges.joint_index("left_knee").unwrap())];
        assert!((knee_b - knee_h).abs() < 1e-9 * (1.0 + knee_h.abs()));
    }
}

#[test]
fn the_mjcf_export_of_ball_joints_reads_back_as_the_same_model() {
    for root in [RootKind::FreeFlyer, RootKind::Fixed] {
        let opts = LoadOptions {
            root,
            ..Default::default()
        };
        let a = Model::from_file(BALLS, &opts).unwrap();
        let dir =
            std::env::temp_dir().join(format!("postura-balls-{}-{root:?}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("balls.xml");
        std::fs::write(&file, a.to_mjcf().unwrap()).unwrap();
        let b = Model::from_mjcf_file(&file, &opts).unwrap();
        assert!(b.warnings().is_empty(), "{:?}", b.warnings());
        assert_eq!(
            (a.nq(), a.ball_count(), a.nv()),
            (b.nq(), b.ball_count(), b.nv())
        );
        for (ba, bb) in a.ball_joints().iter().zip(b.ball_joints()) {
            assert_eq!(ba.name, bb.name);
            assert!((ba.max_angle - bb.max_angle).abs() < 1e-15);
            assert_eq!(ba.effort, bb.effort);
        }
        let xa = a.reference_posture("stand").unwrap();
        let xb = b.reference_posture("stand").unwrap();
        assert!(xa.iter().zip(xb).all(|(u, v)| (u - v).abs() < 1e-12));
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let (mut da, mut db) = (Data::new(&a), Data::new(&b));
        for _ in 0..3 {
            let mut x = vec![0.0; a.repr_size()];
            a.configuration_manifold().random_point(&mut rng, &mut x);
            a.forward_kinematics(&mut da, &x).unwrap();
            b.forward_kinematics(&mut db, &x).unwrap();
            for (i, l) in a.links().iter().enumerate() {
                let (ra, pa) = a.link_placement(&da, i);
                let (rb, pb) = b.link_placement(&db, b.link_index(&l.name).unwrap());
                assert!(
                    (pa - pb).norm() < 1e-12 && (ra - rb).norm() < 1e-12,
                    "{}",
                    l.name
                );
            }
            let ta = a.static_torques(&mut da, &[]).unwrap().to_vec();
            let tb = b.static_torques(&mut db, &[]).unwrap();
            assert!(ta
                .iter()
                .zip(tb)
                .all(|(u, v)| (u - v).abs() < 1e-9 * (1.0 + u.abs())));
        }
    }
}
