//! The MJCF reader against MuJoCo itself: body placements, centre of mass, gravity
//! torques and body inertias of MJCF humanoids shipped in PyPI packages (gymnasium,
//! dm_control), of the built-in humanoid's MJCF export and of the example humanoid with
//! ball joints (`examples/robots/mjcf_ball_humanoid.xml`).
//!
//! The test writes the built-in humanoid's MJCF, runs `scripts/mujoco_reference.py`
//! with the Python interpreter named by `POSTURA_MUJOCO_PYTHON` (a virtual environment
//! with `mujoco`, set up by `scripts/test.sh`), and compares. Without that variable it
//! skips with a notice (the package index may be unreachable).
use nalgebra::{Matrix3, Vector3};
use postura_robot::{humanoid, Data, LoadOptions, Model, RootKind};
use serde_json::Value;
use std::path::PathBuf;

fn f(v: &Value) -> f64 {
    v.as_f64().expect("number")
}
fn fs(v: &Value) -> Vec<f64> {
    v.as_array().expect("array").iter().map(f).collect()
}

/// Our configuration for MuJoCo's `qpos` (free joint first; hinge and slide values
/// measured from `qpos0`, the joint's `ref`; a ball joint's quaternion as its rotation).
fn configuration(model: &Model, joints: &[Value], qpos: &[f64]) -> Vec<f64> {
    let mut x = model.neutral_configuration();
    for j in joints {
        let a = j["qposadr"].as_u64().unwrap() as usize;
        match j["type"].as_u64().unwrap() {
            0 => {
                x[..3].copy_from_slice(&qpos[a..a + 3]);
                let r = postura_robot::spatial::quat_wxyz_to_matrix([
                    qpos[a + 3],
                    qpos[a + 4],
                    qpos[a + 5],
                    qpos[a + 6],
                ]);
                x[3..12].copy_from_slice(r.as_slice());
            }
            1 => {
                let b = model.ball_index(j["name"].as_str().unwrap()).unwrap();
                let r = postura_robot::spatial::quat_wxyz_to_matrix([
                    qpos[a],
                    qpos[a + 1],
                    qpos[a + 2],
                    qpos[a + 3],
                ]);
                model.set_ball_rotation(&mut x, b, &r);
            }
            2 | 3 => {
                let k = model.joint_index(j["name"].as_str().unwrap()).unwrap();
                x[model.joint_repr_index(k)] = qpos[a] - f(&j["qpos0"]);
            }
            t => panic!("joint type {t} not compared"),
        }
    }
    x
}

fn compare(reference: &Value) -> usize {
    let file = reference["file"].as_str().unwrap();
    let model = Model::from_mjcf_file(file, &LoadOptions::default())
        .unwrap_or_else(|e| panic!("{file}: {e}"));
    assert_eq!(model.root_kind(), RootKind::FreeFlyer, "{file}");
    let g = fs(&reference["gravity"]);
    assert!((model.gravity() - Vector3::new(g[0], g[1], g[2])).norm() < 1e-15);
    let bodies = reference["bodies"].as_array().unwrap();
    let joints = reference["joints"].as_array().unwrap();
    let links: Vec<usize> = bodies
        .iter()
        .map(|b| model.link_index(b["name"].as_str().unwrap()).unwrap())
        .collect();
    // Static body data: mass, centre of mass and inertia (body frame).
    for (b, &li) in bodies.iter().zip(&links) {
        let i = &model.links()[li].inertial;
        let name = b["name"].as_str().unwrap();
        let scale = f(&b["mass"]).max(1e-3);
        assert!(
            (i.mass - f(&b["mass"])).abs() < 1e-9 * scale,
            "{file} {name} mass {} vs {}",
            i.mass,
            b["mass"]
        );
        let c = fs(&b["com"]);
        assert!(
            (i.com - Vector3::new(c[0], c[1], c[2])).norm() < 1e-9,
            "{file} {name} com"
        );
        let ii = Matrix3::from_row_slice(&fs(&b["inertia"]));
        assert!(
            (i.inertia - ii).norm() < 1e-8 * ii.norm().max(1e-6),
            "{file} {name} inertia\n{}\nvs\n{ii}",
            i.inertia
        );
    }
    let mut data = Data::new(&model);
    let configs = reference["configs"].as_array().unwrap();
    for (k, c) in configs.iter().enumerate() {
        let x = configuration(&model, joints, &fs(&c["qpos"]));
        model.forward_kinematics(&mut data, &x).unwrap();
        let (xpos, xmat) = (fs(&c["xpos"]), fs(&c["xmat"]));
        for (bi, &li) in links.iter().enumerate() {
            let (r, p) = model.link_placement(&data, li);
            let rm = Matrix3::from_row_slice(&xmat[9 * bi..9 * bi + 9]);
            let pm = Vector3::new(xpos[3 * bi], xpos[3 * bi + 1], xpos[3 * bi + 2]);
            let name = bodies[bi]["name"].as_str().unwrap();
            assert!(
                (p - pm).norm() < 1e-10,
                "{file} config {k} body {name}: {p} vs {pm}"
            );
            assert!(
                (r - rm).norm() < 1e-10,
                "{file} config {k} body {name} rotation"
            );
        }
        let com = model.center_of_mass(&mut data).unwrap();
        let cm = fs(&c["com"]);
        assert!(
            (com - Vector3::new(cm[0], cm[1], cm[2])).norm() < 1e-10,
            "{file} config {k} com"
        );
        let tau = model.static_torques(&mut data, &[]).unwrap().to_vec();
        let bias = fs(&c["qfrc_bias"]);
        for j in joints {
            let d = j["dofadr"].as_u64().unwrap() as usize;
            let (ours, theirs): (Vec<f64>, Vec<f64>) = if j["type"].as_u64() == Some(0) {
                (tau[..6].to_vec(), bias[d..d + 6].to_vec())
            } else if j["type"].as_u64() == Some(1) {
                let c = model
                    .ball_tangent_index(model.ball_index(j["name"].as_str().unwrap()).unwrap());
                (tau[c..c + 3].to_vec(), bias[d..d + 3].to_vec())
            } else {
                let k = model.joint_index(j["name"].as_str().unwrap()).unwrap();
                (vec![tau[model.joint_tangent_index(k)]], vec![bias[d]])
            };
            for (a, b) in ours.iter().zip(&theirs) {
                assert!(
                    (a - b).abs() < 1e-8,
                    "{file} config {k} joint {}: {ours:?} vs {theirs:?}",
                    j["name"]
                );
            }
        }
    }
    configs.len()
}

#[test]
fn kinematics_statics_and_inertias_match_mujoco() {
    let Some(python) = std::env::var_os("POSTURA_MUJOCO_PYTHON") else {
        eprintln!("notice: skipping the MuJoCo comparison (set POSTURA_MUJOCO_PYTHON to a Python with `mujoco`; scripts/test.sh does)");
        return;
    };
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("mujoco");
    std::fs::create_dir_all(&dir).unwrap();
    let builtin = humanoid::model(RootKind::FreeFlyer).unwrap();
    let mjcf = dir.join("builtin_humanoid.xml");
    std::fs::write(&mjcf, builtin.to_mjcf().unwrap()).unwrap();
    let out = dir.join("reference.json");
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../scripts/mujoco_reference.py"
    );
    let status = std::process::Command::new(python)
        .arg(script)
        .arg(&out)
        .arg(&mjcf)
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../examples/robots/mjcf_ball_humanoid.xml"
        ))
        .status()
        .expect("running the MuJoCo reference script");
    assert!(status.success(), "{script} failed");
    let reference: Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let models = reference["models"].as_array().unwrap();
    assert!(
        models.len() >= 4,
        "the built-in humanoid, the ball-joint humanoid and at least two packaged humanoids: {} models",
        models.len()
    );
    let ball_models = models
        .iter()
        .filter(|m| {
            m["joints"]
                .as_array()
                .unwrap()
                .iter()
                .any(|j| j["type"] == 1)
        })
        .count();
    assert!(ball_models >= 1, "a model with ball joints is compared");
    for m in models {
        let n = compare(m);
        eprintln!(
            "{}: {n} configurations match MuJoCo {}",
            m["file"], reference["mujoco"]
        );
    }
}
