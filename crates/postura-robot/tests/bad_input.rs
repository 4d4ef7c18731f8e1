//! Bad input to the robot readers: every class is an error naming what is wrong (or,
//! where the input may legitimately be partial, a warning), never a silent default.
use postura_robot::posture::wrenches_from_json;
use postura_robot::{
    evaluate_statics, humanoid, load_robot, load_robot_with, CollisionMeshes, CollisionModel,
    CollisionOptions, LoadOptions, Model, PostureFile, RobotError, RootKind,
};
use std::path::PathBuf;

fn urdf(extra_link: &str, joint: &str) -> String {
    format!(
        r#"<robot name="t">
  <link name="a"><inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
  <link name="b">{extra_link}</link>
  {joint}
</robot>"#
    )
}

const REVOLUTE: &str = r#"<joint name="j1" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>"#;

fn load(text: &str) -> Result<Model, RobotError> {
    Model::from_urdf_str(text, &LoadOptions::default())
}

fn err_text(r: Result<Model, RobotError>) -> String {
    match r {
        Ok(_) => panic!("accepted"),
        Err(e) => e.to_string(),
    }
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("postura-bad-input-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn deep_nesting_is_an_error_not_a_stack_overflow() {
    let n = 50_000;
    let deep = format!("{}{}", "<x>".repeat(n), "</x>".repeat(n));
    let text = urdf(&deep, REVOLUTE);
    let msg = err_text(load(&text));
    assert!(msg.contains("nested deeper"), "{msg}");
}

#[test]
fn urdf_values_outside_the_specification_are_errors_naming_the_element() {
    let ok = urdf("", REVOLUTE);
    load(&ok).unwrap();
    let no_limit = ok.replace(
        r#"<limit lower="-1" upper="1" effort="1" velocity="1"/>"#,
        "",
    );
    let msg = err_text(load(&no_limit));
    assert!(
        msg.contains("joint `j1`") && msg.contains("no <limit>"),
        "{msg}"
    );
    let prismatic = no_limit.replace("revolute", "prismatic");
    assert!(err_text(load(&prismatic)).contains("no <limit>"));
    // A continuous joint needs no limit.
    load(&no_limit.replace("revolute", "continuous")).unwrap();
    let neg_effort = ok.replace(r#"effort="1""#, r#"effort="-5""#);
    let msg = err_text(load(&neg_effort));
    assert!(msg.contains("effort") && msg.contains("j1"), "{msg}");
    let neg_vel = ok.replace(r#"velocity="1""#, r#"velocity="-1""#);
    assert!(err_text(load(&neg_vel)).contains("velocity"));
    let neg_inertia = ok.replace(r#"ixx="1""#, r#"ixx="-1""#);
    let msg = err_text(load(&neg_inertia));
    assert!(msg.contains("<inertia> of link `a`"), "{msg}");
    // Positive diagonal, but not positive semi-definite.
    let indefinite = ok.replace(r#"ixy="0""#, r#"ixy="5""#);
    let msg = err_text(load(&indefinite));
    assert!(msg.contains("not positive semi-definite"), "{msg}");
}

#[test]
fn unusable_collision_meshes_are_errors_naming_link_and_path() {
    let dir = scratch("meshes");
    std::fs::write(dir.join("empty.stl"), b"").unwrap();
    std::fs::write(dir.join("corrupt.stl"), b"solid x\nvertex 1 2\n").unwrap();
    std::fs::write(dir.join("m.dae"), b"<COLLADA/>").unwrap();
    std::fs::write(dir.join("bad.dae"), b"<COLLADA><asset>").unwrap();
    std::fs::write(dir.join("m.ply"), b"ply").unwrap();
    std::fs::create_dir_all(dir.join("folder.stl")).unwrap();
    let cases = [
        ("missing.stl", "not found"),
        ("empty.stl", "empty.stl"),
        ("corrupt.stl", "bad ASCII STL vertex"),
        ("m.dae", "no triangles"),
        ("bad.dae", "COLLADA XML"),
        ("m.ply", "unsupported mesh format"),
        ("folder.stl", "is a directory"),
        ("http://example.invalid/m.stl", "not fetched"),
        ("package://nopkg/m.stl", "not found"),
    ];
    for (uri, phrase) in cases {
        let geom =
            format!(r#"<collision><geometry><mesh filename="{uri}"/></geometry></collision>"#);
        let text = urdf(&geom, REVOLUTE);
        let opts = LoadOptions {
            mesh_root: Some(dir.clone()),
            ..LoadOptions::default()
        };
        let m = Model::from_urdf_str(&text, &opts).unwrap();
        let msg = CollisionModel::build(&m, CollisionOptions::default())
            .unwrap_err()
            .to_string();
        assert!(msg.contains("link `b`"), "{uri}: {msg}");
        assert!(msg.contains(phrase), "{uri}: {msg}");
        // The explicit opt-out lists the skipped link.
        let skip = LoadOptions {
            collision_meshes: CollisionMeshes::Skip,
            ..opts
        };
        let m = Model::from_urdf_str(&text, &skip).unwrap();
        let cm = CollisionModel::build(&m, CollisionOptions::default()).unwrap();
        assert!(cm.shapes().is_empty());
        assert_eq!(cm.skipped().len(), 1, "{uri}");
        assert!(cm.skipped()[0].contains("link `b`"), "{:?}", cm.skipped());
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn srdf_for_another_robot_is_an_error_and_unknown_names_are_warnings() {
    let load_srdf = |srdf: &str| {
        let opts = LoadOptions {
            srdf_xml: Some(srdf.to_string()),
            ..LoadOptions::default()
        };
        Model::from_urdf_str(&humanoid::urdf(), &opts)
    };
    let other = r#"<robot name="other"><disable_collisions link1="p" link2="q"/>
        <group_state name="s" group="g"><joint name="zz" value="0"/></group_state></robot>"#;
    let msg = err_text(load_srdf(other));
    assert!(msg.contains("names no link and no joint"), "{msg}");
    let partial = r#"<robot name="humanoid">
        <disable_collisions link1="left_sole" link2="ghost_link"/>
        <group_state name="s" group="g"><joint name="left_knee_joint" value="0.3"/><joint name="ghost_joint" value="0"/></group_state></robot>"#;
    let m = load_srdf(partial).unwrap();
    let w = m.warnings().join("\n");
    assert!(w.contains("ghost_link") && w.contains("ghost_joint"), "{w}");
    let beyond = partial.replace(r#"value="0.3""#, r#"value="30""#);
    let msg = err_text(load_srdf(&beyond));
    assert!(
        msg.contains("left_knee_joint") && msg.contains("limits"),
        "{msg}"
    );
    let msg = err_text(load_srdf(
        "<robot><group_state name=\"s\">\n<joint/></group_state></robot>",
    ));
    assert!(msg.contains("line 2"), "{msg}");
}

#[test]
fn builtin_robots_honour_the_srdf_and_unknown_names_list_the_known_ones() {
    let missing = std::path::Path::new("/nonexistent/x.srdf");
    let msg = err_text(load_robot(
        "builtin:humanoid",
        Some(missing),
        RootKind::FreeFlyer,
    ));
    assert!(msg.contains("/nonexistent/x.srdf"), "{msg}");
    let msg = err_text(load_robot("builtin:robotnik", None, RootKind::FreeFlyer));
    assert!(
        msg.contains("unknown built-in robot") && msg.contains("builtin:humanoid"),
        "{msg}"
    );
    let dir = scratch("srdf");
    let srdf = dir.join("h.srdf");
    std::fs::write(
        &srdf,
        r#"<robot name="humanoid"><group_state name="mine" group="g"><joint name="left_knee_joint" value="0.2"/></group_state></robot>"#,
    )
    .unwrap();
    let m = load_robot_with("builtin:humanoid", Some(&srdf), &LoadOptions::default()).unwrap();
    assert!(m.reference_posture("mine").is_some());
    let msg = err_text(load_robot(dir.to_str().unwrap(), None, RootKind::Fixed));
    assert!(msg.contains("is a directory"), "{msg}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn statics_json_rejects_nonsense() {
    let m = humanoid::model(RootKind::FreeFlyer).unwrap();
    let err = PostureFile::from_json(r#"{"joint": {"left_knee_joint": 0.1}}"#).unwrap_err();
    assert!(err.to_string().contains("unknown field `joint`"), "{err}");
    let err = wrenches_from_json(r#"[{"link": "left_sole", "point_world": [0,0,0], "force_world": [0,0,1], "torque": [0,0,0]}]"#).unwrap_err();
    assert!(err.to_string().contains("unknown field `torque`"), "{err}");
    let huge_q = PostureFile::from_json(
        r#"{"base": {"translation": [0,0,1], "rotation_wxyz": [1e300, 0, 0, 0]}}"#,
    )
    .unwrap();
    let err = evaluate_statics(&m, &huge_q, &[]).unwrap_err();
    assert!(err.to_string().contains("unit quaternion"), "{err}");
    let p = PostureFile::from_json("{}").unwrap();
    let w = wrenches_from_json(
        r#"[{"link": "left_sole", "point_world": [1e308, 0, 0], "force_world": [0, 1e308, 1e308]}]"#,
    )
    .unwrap();
    let err = evaluate_statics(&m, &p, &w).unwrap_err();
    assert!(err.to_string().contains("overflow"), "{err}");
    let outside = PostureFile::from_json(r#"{"joints": {"left_knee_joint": 30}}"#).unwrap();
    let report = evaluate_statics(&m, &outside, &[]).unwrap();
    assert!(
        report.warnings[0].contains("outside its limits"),
        "{:?}",
        report.warnings
    );
}
