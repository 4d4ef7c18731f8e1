//! `postura robot info|statics` on an MJCF robot with ball joints: the ball joints listed,
//! a posture file's `ball_joints` quaternions read, the report's `ball_joint_torques`
//! equal to the library's inverse statics, and bad quaternions refused by name.
use postura_robot::spatial::quat_wxyz_to_matrix;
use postura_robot::{Data, LoadOptions, Model};
use std::path::{Path, PathBuf};
use std::process::Command;

fn balls_xml() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/robots/mjcf_ball_humanoid.xml")
}

fn postura(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_postura"))
        .args(args)
        .output()
        .unwrap()
}

/// `postura robot statics ROBOT --posture POSTURE`.
fn statics(robot: &Path, posture: &Path) -> std::process::Output {
    postura(&[
        "robot",
        "statics",
        robot.to_str().unwrap(),
        "--posture",
        posture.to_str().unwrap(),
    ])
}

#[test]
fn robot_info_lists_the_ball_joints() {
    let xml = balls_xml();
    let o = postura(&["robot", "info", xml.to_str().unwrap()]);
    assert!(o.status.success());
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("10 joints and 4 ball joints"), "{text}");
    assert!(
        text.contains("ball joints (4):") && text.contains("left_shoulder"),
        "{text}"
    );
}

#[test]
fn robot_statics_reads_ball_quaternions_and_reports_their_torques() {
    let dir = std::env::temp_dir().join(format!("postura-ball-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let q = [0.9, 0.3, -0.2, 0.1];
    let n = q.iter().map(|a: &f64| a * a).sum::<f64>().sqrt();
    let q: Vec<f64> = q.iter().map(|a| a / n).collect();
    let posture = dir.join("posture.json");
    let text = format!(
        r#"{{"base": {{"translation": [0, 0, 1], "rotation_wxyz": [1, 0, 0, 0]}},
            "joints": {{"left_knee": 0.5}},
            "ball_joints": {{"left_hip": [{}, {}, {}, {}]}}}}"#,
        q[0], q[1], q[2], q[3]
    );
    std::fs::write(&posture, text).unwrap();
    let xml = balls_xml();
    let o = statics(&xml, &posture);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let balls = report["ball_joint_torques"].as_object().unwrap();
    assert_eq!(balls.len(), 4);
    // The library's inverse statics at the same configuration.
    let m = Model::from_file(&xml, &LoadOptions::default()).unwrap();
    let mut x = m
        .configuration_from_named(
            [0.0, 0.0, 1.0],
            [1.0, 0.0, 0.0, 0.0],
            &[("left_knee".into(), 0.5)],
        )
        .unwrap();
    let b = m.ball_index("left_hip").unwrap();
    m.set_ball_rotation(&mut x, b, &quat_wxyz_to_matrix([q[0], q[1], q[2], q[3]]));
    let mut data = Data::new(&m);
    m.forward_kinematics(&mut data, &x).unwrap();
    let tau = m.static_torques(&mut data, &[]).unwrap();
    for (k, info) in m.ball_joints().iter().enumerate() {
        let c = m.ball_tangent_index(k);
        let got: Vec<f64> = balls[&info.name]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        for i in 0..3 {
            assert!((got[i] - tau[c + i]).abs() < 1e-9, "{} {i}", info.name);
        }
    }
    let thigh = &report["link_placements_world"]["left_thigh"]["rotation"];
    assert!(thigh.is_array());
    // A zero quaternion and an unknown ball joint are refused, naming the field.
    for (bad, needle) in [
        (
            r#"{"ball_joints": {"left_hip": [0, 0, 0, 0]}}"#,
            "ball_joints.left_hip",
        ),
        (
            r#"{"ball_joints": {"left_knee": [1, 0, 0, 0]}}"#,
            "left_knee",
        ),
    ] {
        std::fs::write(&posture, bad).unwrap();
        let o = statics(&xml, &posture);
        assert_eq!(o.status.code(), Some(2));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(needle), "{err}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
