//! MJCF models: the built-in humanoid's MJCF export read back is the same model as its
//! URDF, and the reader's features (defaults, includes, joint chains at anchors,
//! geom-derived inertia, actuator limits, sites, keyframes, warnings, errors).
use nalgebra::Vector3;
use postura_robot::{
    humanoid, load_robot, CollisionModel, CollisionOptions, Data, LoadOptions, Model, RobotError,
    RootKind,
};
use rand::{Rng, SeedableRng};

fn builtin_pair(root: RootKind) -> (Model, Model) {
    let urdf = load_robot("builtin:humanoid", None, root).unwrap();
    let dir = std::env::temp_dir().join(format!("postura-mjcf-{}-{root:?}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("humanoid.xml");
    std::fs::write(&file, urdf.to_mjcf().unwrap()).unwrap();
    let opts = LoadOptions {
        root,
        ..LoadOptions::default()
    };
    let mjcf = Model::from_mjcf_file(&file, &opts).unwrap();
    (urdf, mjcf)
}

#[test]
fn builtin_humanoid_from_urdf_and_from_mjcf_is_the_same_model() {
    for root in [RootKind::FreeFlyer, RootKind::Fixed] {
        let (a, b) = builtin_pair(root);
        assert!(b.warnings().is_empty(), "{:?}", b.warnings());
        assert_eq!(
            (a.nq(), a.nv(), a.node_count()),
            (b.nq(), b.nv(), b.node_count())
        );
        assert_eq!(a.root_kind(), b.root_kind());
        assert!((a.total_mass() - b.total_mass()).abs() < 1e-12);
        for (ja, jb) in a.joints().iter().zip(b.joints()) {
            assert_eq!((&ja.name, ja.kind), (&jb.name, jb.kind));
            assert!((ja.axis - jb.axis).norm() < 1e-15, "{}", ja.name);
            assert_eq!(
                (ja.lower, ja.upper, ja.effort),
                (jb.lower, jb.upper, jb.effort)
            );
            assert_eq!(a.links()[ja.child_link].name, b.links()[jb.child_link].name);
        }
        let mut names_a: Vec<&str> = a.links().iter().map(|l| l.name.as_str()).collect();
        let mut names_b: Vec<&str> = b.links().iter().map(|l| l.name.as_str()).collect();
        names_a.sort_unstable();
        names_b.sort_unstable();
        assert_eq!(names_a, names_b);
        for la in a.links() {
            let lb = &b.links()[b.link_index(&la.name).unwrap()];
            let (ia, ib) = (&la.inertial, &lb.inertial);
            assert!((ia.mass - ib.mass).abs() < 1e-15, "{}", la.name);
            assert!((ia.com - ib.com).norm() < 1e-15 && (ia.inertia - ib.inertia).norm() < 1e-15);
            assert_eq!(la.collisions.len(), lb.collisions.len(), "{}", la.name);
            assert_eq!(la.visuals.len(), lb.visuals.len(), "{}", la.name);
        }
        for n in 0..a.node_count() {
            let (ma, ca, ia) = a.node_inertial(n);
            let (mb, cb, ib) = b.node_inertial(n);
            assert!(
                (ma - mb).abs() < 1e-12 && (ca - cb).norm() < 1e-12 && (ia - ib).norm() < 1e-12
            );
        }
        let pairs = |m: &Model| {
            let mut v: Vec<(String, String)> = m
                .disabled_collision_pairs()
                .iter()
                .map(|&(i, j)| (m.links()[i].name.clone(), m.links()[j].name.clone()))
                .map(|(x, y)| if x < y { (x, y) } else { (y, x) })
                .collect();
            v.sort();
            v
        };
        assert_eq!(pairs(&a), pairs(&b));
        let (pa, pb) = (
            a.reference_posture("half_sitting").unwrap(),
            b.reference_posture("half_sitting").unwrap(),
        );
        assert!(pa.iter().zip(pb).all(|(x, y)| (x - y).abs() < 1e-12));
        // Same kinematics, statics and collision shapes on random configurations.
        let (mut da, mut db) = (Data::new(&a), Data::new(&b));
        let (ca, cb) = (
            CollisionModel::build(&a, CollisionOptions::default()).unwrap(),
            CollisionModel::build(&b, CollisionOptions::default()).unwrap(),
        );
        let shape_pairs = |c: &CollisionModel, m: &Model| {
            let mut v: Vec<(String, String, usize, usize)> = c
                .self_collision_pairs()
                .iter()
                .map(|&(i, j)| {
                    let (x, y) = (
                        &m.links()[c.shapes()[i].link].name,
                        &m.links()[c.shapes()[j].link].name,
                    );
                    if x < y {
                        (x.clone(), y.clone(), i, j)
                    } else {
                        (y.clone(), x.clone(), j, i)
                    }
                })
                .collect();
            v.sort();
            v
        };
        let (spa, spb) = (shape_pairs(&ca, &a), shape_pairs(&cb, &b));
        assert_eq!(
            spa.iter().map(|p| (&p.0, &p.1)).collect::<Vec<_>>(),
            spb.iter().map(|p| (&p.0, &p.1)).collect::<Vec<_>>()
        );
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for _ in 0..5 {
            let mut x = a.neutral_configuration();
            let (lo, hi) = a.joint_limits();
            for j in 0..a.nq() {
                x[a.joint_repr_index(j)] = rng.gen_range(lo[j]..=hi[j]);
            }
            a.forward_kinematics(&mut da, &x).unwrap();
            b.forward_kinematics(&mut db, &x).unwrap();
            for (li, l) in a.links().iter().enumerate() {
                let (ra, ta) = a.link_placement(&da, li);
                let (rb, tb) = b.link_placement(&db, b.link_index(&l.name).unwrap());
                assert!(
                    (ra - rb).norm() < 1e-12 && (ta - tb).norm() < 1e-12,
                    "{}",
                    l.name
                );
            }
            let ta = a.static_torques(&mut da, &[]).unwrap().to_vec();
            let tb = b.static_torques(&mut db, &[]).unwrap().to_vec();
            assert!(ta.iter().zip(&tb).all(|(x, y)| (x - y).abs() < 1e-9));
            for (pa, pb) in spa.iter().zip(&spb) {
                let x = ca.distance(&a, &da, pa.2, pa.3).unwrap().distance;
                let y = cb.distance(&b, &db, pb.2, pb.3).unwrap().distance;
                assert!((x - y).abs() < 1e-9, "{} {}: {x} vs {y}", pa.0, pa.1);
            }
        }
    }
}

const ARM: &str = r#"<mujoco model="arm">
  <compiler angle="degree"/>
  <default>
    <joint damping="1"/>
    <default class="limb"><geom type="capsule" size="0.05"/><joint range="-90 90"/></default>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="5 5 .1"/>
    <body name="base" pos="0 0 1">
      <geom type="box" size=".1 .1 .1" mass="2"/>
      <body name="upper" childclass="limb" euler="0 0 90">
        <joint name="yaw" axis="0 0 1" pos="0 0 0.1"/>
        <joint name="pitch" axis="0 1 0" pos="0 0 0.1" range="-45 45"/>
        <geom fromto="0 0 0 0.5 0 0"/>
        <site name="tip" pos="0.5 0 0"/>
        <body name="slider" pos="0.5 0 0">
          <joint name="ext" type="slide" axis="1 0 0" range="0 0.2" limited="true"/>
          <inertial pos="0.1 0 0" mass="1" diaginertia="0.01 0.02 0.03"/>
          <geom type="sphere" size="0.05" contype="0" conaffinity="0"/>
        </body>
      </body>
    </body>
  </worldbody>
  <equality><weld name="w" body1="base" body2="slider"/></equality>
  <actuator>
    <motor joint="yaw" gear="10" ctrlrange="-2 2"/>
    <general joint="pitch" gear="5" forcerange="-3 3"/>
  </actuator>
  <keyframe><key name="bent" qpos="0.5 0.2 0.1"/></keyframe>
</mujoco>"#;

#[test]
fn mjcf_reader_features() {
    let m = Model::from_mjcf_str(ARM, ".", &LoadOptions::default()).unwrap();
    // No free joint: a fixed base with a `world` root link.
    assert_eq!(m.root_kind(), RootKind::Fixed);
    assert_eq!(m.nq(), 3);
    let yaw = &m.joints()[m.joint_index("yaw").unwrap()];
    assert!(
        (yaw.lower + 90f64.to_radians()).abs() < 1e-15,
        "default class range in degrees"
    );
    assert_eq!(yaw.effort, 20.0);
    assert_eq!(m.joints()[m.joint_index("pitch").unwrap()].effort, 15.0);
    assert_eq!(
        m.joints()[m.joint_index("ext").unwrap()].effort,
        0.0,
        "unactuated joint"
    );
    // Capsule mass from density 1000: π r² L + 4/3 π r³.
    let upper = &m.links()[m.link_index("upper").unwrap()];
    let r: f64 = 0.05;
    let vol = std::f64::consts::PI * r * r * 0.5 + 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
    assert!((upper.inertial.mass - 1000.0 * vol).abs() < 1e-9);
    assert!((upper.inertial.com - Vector3::new(0.25, 0.0, 0.0)).norm() < 1e-12);
    // The non-colliding sphere is a visual element; its mass is replaced by <inertial>.
    let slider = &m.links()[m.link_index("slider").unwrap()];
    assert_eq!((slider.collisions.len(), slider.visuals.len()), (0, 1));
    assert_eq!(slider.inertial.mass, 1.0);
    // Two joints of one body chain at their anchor: the site moves as MuJoCo places it.
    let x = m.reference_posture("bent").unwrap().to_vec();
    assert_eq!(x[m.joint_repr_index(0)], 0.5, "keyframe qpos in radians");
    let mut d = Data::new(&m);
    m.forward_kinematics(&mut d, &x).unwrap();
    let tip = m.link_index("tip").unwrap();
    let p = m.link_point_world(&d, tip, &Vector3::zeros());
    // Body frame: 90° about z (euler), then yaw about z and pitch about y, both at the
    // anchor (0, 0, 0.1) of the body; the site is 0.5 along the body's x axis.
    let rz = |a: f64| nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), a.to_radians());
    let ry = |a: f64| nalgebra::Rotation3::from_axis_angle(&Vector3::y_axis(), a.to_radians());
    let r = rz(90.0) * rz(0.5f64.to_degrees()) * ry(0.2f64.to_degrees());
    let anchor = Vector3::new(0.0, 0.0, 1.0) + rz(90.0) * Vector3::new(0.0, 0.0, 0.1);
    let origin = anchor + r * Vector3::new(0.0, 0.0, -0.1);
    let want = origin + r * Vector3::new(0.5, 0.0, 0.0);
    assert!((p - want).norm() < 1e-12, "{p} vs {want}");
    // The upper body and the base are adjacent across the two joints: no self pair.
    assert!(m.links_adjacent(
        m.link_index("base").unwrap(),
        m.link_index("upper").unwrap()
    ));
    // Warnings name what is left out.
    let w = m.warnings().join("\n");
    assert!(w.contains("<equality>") && w.contains("`w`"), "{w}");
    assert!(w.contains("floor"), "{w}");
    assert!(w.contains("ext"), "unactuated joint named: {w}");
}

#[test]
fn mjcf_errors_name_the_file_and_line() {
    let o = LoadOptions::default();
    let screw = ARM.replace(
        r#"type="slide" axis="1 0 0" range="0 0.2" limited="true""#,
        r#"type="screw""#,
    );
    let e = Model::from_mjcf_str(&screw, ".", &o).unwrap_err();
    assert!(matches!(e, RobotError::UnsupportedJoint { .. }), "{e}");
    assert!(e.to_string().contains("screw"), "{e}");
    let ball = ARM.replace(
        r#"type="slide" axis="1 0 0" range="0 0.2" limited="true""#,
        r#"type="ball" range="10 20" limited="true""#,
    );
    let e = Model::from_mjcf_str(&ball, ".", &o)
        .unwrap_err()
        .to_string();
    assert!(e.contains("lower bound must be 0"), "{e}");
    let bad = ARM.replace(r#"euler="0 0 90""#, r#"euler="0 0 x""#);
    let e = Model::from_mjcf_str(&bad, ".", &o).unwrap_err().to_string();
    assert!(e.contains("line 11") && e.contains("euler"), "{e}");
    let inc = ARM.replace("<worldbody>", r#"<include file="nowhere.xml"/><worldbody>"#);
    let e = Model::from_mjcf_str(&inc, ".", &o).unwrap_err().to_string();
    assert!(e.contains("nowhere.xml"), "{e}");
    let e = Model::from_mjcf_str("<robot/>", ".", &o)
        .unwrap_err()
        .to_string();
    assert!(e.contains("not <mujoco>"), "{e}");
    let dir = std::env::temp_dir().join(format!("postura-mjcf-inc-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(
        dir.join("defaults.xml"),
        r#"<mujoco><default><motor ctrlrange="-3 3"/></default></mujoco>"#,
    )
    .unwrap();
    let inc = ARM
        .replace(
            "<worldbody>",
            r#"<include file="defaults.xml"/><worldbody>"#,
        )
        .replace(r#" ctrlrange="-2 2""#, "");
    let m = Model::from_mjcf_str(&inc, &dir, &o).unwrap();
    assert_eq!(
        m.joints()[0].effort,
        30.0,
        "motor default from an included file"
    );
    let _ = humanoid::srdf();
}
