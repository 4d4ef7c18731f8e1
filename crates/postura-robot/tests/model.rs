//! Model loading, errors, the built-in humanoid and collision models.
use nalgebra::Vector3;
use postura_robot::{
    humanoid, shared_data_for_tests, CollisionModel, CollisionOptions, ConvexShape, Data,
    LoadOptions, Model, RobotError, RootKind, ShapeKind,
};

const TINY: &str = r#"<robot name="t">
  <link name="a"><inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
  <link name="b"/>
  <link name="c"><collision><geometry><mesh filename="package://nowhere/m.stl"/></geometry></collision></link>
  <joint name="j1" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="j2" type="fixed"><parent link="b"/><child link="c"/></joint>
</robot>"#;

#[test]
fn clear_errors() {
    let o = LoadOptions::default();
    assert!(matches!(
        Model::from_urdf_str("<robot", &o),
        Err(RobotError::MalformedUrdf(_))
    ));
    let unknown = TINY.replace(r#"<child link="c"/>"#, r#"<child link="zz"/>"#);
    assert!(matches!(
        Model::from_urdf_str(&unknown, &o),
        Err(RobotError::UnknownLink(_))
    ));
    let looped = TINY.replace(
        "</robot>",
        r#"<joint name="j3" type="fixed"><parent link="c"/><child link="a"/></joint></robot>"#,
    );
    assert!(matches!(
        Model::from_urdf_str(&looped, &o),
        Err(RobotError::KinematicLoop(_))
    ));
    let two_parents = TINY.replace(
        "</robot>",
        r#"<joint name="j3" type="fixed"><parent link="a"/><child link="c"/></joint></robot>"#,
    );
    assert!(matches!(
        Model::from_urdf_str(&two_parents, &o),
        Err(RobotError::KinematicLoop(_))
    ));
    let nan = TINY.replace(r#"<mass value="1"/>"#, r#"<mass value="NaN"/>"#);
    assert!(Model::from_urdf_str(&nan, &o).is_err());
    let m = Model::from_urdf_str(TINY, &o).unwrap();
    assert!(matches!(
        m.joint_index("nope"),
        Err(RobotError::UnknownJoint(_))
    ));
    assert!(matches!(
        m.link_index("nope"),
        Err(RobotError::UnknownLink(_))
    ));
    let err = CollisionModel::build(&m, CollisionOptions::default()).unwrap_err();
    assert!(matches!(err, RobotError::MissingMesh { .. }), "{err}");
    let cm = CollisionModel::build(
        &m,
        CollisionOptions {
            skip_unusable_meshes: true,
            ..CollisionOptions::default()
        },
    )
    .unwrap();
    assert!(cm.shapes().is_empty());
    let mut d = Data::new(&m);
    let mut x = m.neutral_configuration();
    x[0] = f64::NAN;
    assert!(matches!(
        m.forward_kinematics(&mut d, &x),
        Err(RobotError::NotFinite { .. })
    ));
    assert!(matches!(
        m.forward_kinematics(&mut d, &x[1..]),
        Err(RobotError::BadSize { .. })
    ));
    assert_eq!(m.nq(), 1);
    assert_eq!(m.links().len(), 3);
    assert_eq!(m.links()[m.link_index("c").unwrap()].node, 1);
}

#[test]
fn humanoid_is_a_plausible_biped() {
    let m = humanoid::model(RootKind::FreeFlyer).unwrap();
    assert_eq!(m.nq(), 30);
    assert!(
        (60.0..70.0).contains(&m.total_mass()),
        "mass {}",
        m.total_mass()
    );
    for j in m.joints() {
        assert!(j.lower < j.upper && j.effort.is_finite(), "{}", j.name);
    }
    let x = m.reference_posture("half_sitting").unwrap().to_vec();
    let mut d = Data::new(&m);
    m.forward_kinematics(&mut d, &x).unwrap();
    let (ls, rs) = (
        m.link_index("left_sole").unwrap(),
        m.link_index("right_sole").unwrap(),
    );
    let ((rl, pl), (rr, pr)) = (m.link_placement(&d, ls), m.link_placement(&d, rs));
    // Soles flat and level, ~0.18 m apart, pelvis ~0.85 m above them.
    assert!(
        (rl - nalgebra::Matrix3::identity()).amax() < 1e-12
            && (rr - nalgebra::Matrix3::identity()).amax() < 1e-12
    );
    assert!((pl.z - pr.z).abs() < 1e-12 && ((pl.y - pr.y) - 0.18).abs() < 1e-12);
    let height = -pl.z;
    assert!((0.8..0.9).contains(&height), "pelvis height {height}");
    // CoM above the support polygon (between the feet, within the foot length).
    let com = m.center_of_mass(&mut d).unwrap();
    assert!(
        com.y.abs() < 0.05 && (com.x - pl.x).abs() < 0.1,
        "CoM {com:?} sole {pl:?}"
    );
    // A hand can reach a wall 0.5 m in front of the feet at shoulder height.
    let sh = m
        .link_placement(&d, m.link_index("left_upper_arm").unwrap())
        .1;
    let reach = 0.28 + 0.25 + 0.08;
    let wall_point = Vector3::new(pl.x + 0.5, sh.y, sh.z);
    assert!((wall_point - sh).norm() < reach, "{sh:?}");
    // Capsules everywhere there is geometry, no self-collision at half-sitting.
    let cm = CollisionModel::build(&m, CollisionOptions::default()).unwrap();
    assert!(cm.shapes().len() >= 15);
    for s in cm.shapes() {
        assert!(matches!(
            s.shape,
            ConvexShape::Capsule { .. } | ConvexShape::Sphere { .. }
        ));
    }
    for &(i, j) in cm.self_collision_pairs() {
        let r = cm.distance(&m, &d, i, j).unwrap();
        assert!(
            r.distance > 0.0,
            "{} vs {}: {}",
            m.links()[cm.shapes()[i].link].name,
            m.links()[cm.shapes()[j].link].name,
            r.distance
        );
    }
    // The URDF text round-trips.
    let again = Model::from_urdf_str(&humanoid::urdf(), &LoadOptions::default()).unwrap();
    assert_eq!(again.nq(), 30);
}

#[test]
fn talos_collision_shapes_from_stl() {
    let Some(dir) = shared_data_for_tests("robots/talos_data") else {
        return;
    };
    let opts = LoadOptions::default()
        .with_srdf_file(dir.join("srdf/talos.srdf"))
        .unwrap();
    let m = Model::from_urdf_file(dir.join("robots/talos_reduced.urdf"), &opts).unwrap();
    assert!(!m.disabled_collision_pairs().is_empty());
    let hs = m
        .reference_posture("half_sitting")
        .expect("SRDF half_sitting")
        .to_vec();
    let mut d = Data::new(&m);
    m.forward_kinematics(&mut d, &hs).unwrap();
    for kind in [ShapeKind::Capsules, ShapeKind::ConvexHulls] {
        let cm = CollisionModel::build(
            &m,
            CollisionOptions {
                kind,
                skip_unusable_meshes: false,
            },
        )
        .unwrap();
        assert!(cm.shapes().len() > 20, "{kind:?}");
        let all = cm.shapes().len() * (cm.shapes().len() - 1) / 2;
        assert!(cm.self_collision_pairs().len() < all);
        for &(i, j) in cm.self_collision_pairs() {
            let (a, b) = (cm.shapes()[i].link, cm.shapes()[j].link);
            assert!(!m.links_adjacent(a, b));
            assert!(m
                .disabled_collision_pairs()
                .binary_search(&(a.min(b), a.max(b)))
                .is_err());
            let r = cm.distance(&m, &d, i, j).unwrap();
            assert!(r.distance.is_finite());
            // Witness points are consistent with the signed distance.
            assert!(((r.point_b - r.point_a).dot(&r.normal) - r.distance).abs() < 1e-6);
        }
    }
}
