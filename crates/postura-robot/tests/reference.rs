//! Kinematics and inverse statics against Pinocchio reference files
//! (`reference/*.json` of the shared data; docs/formats.md): link placements to 1e-9, joint
//! torques to 1e-7 relative.
use postura_robot::{
    evaluate_statics, shared_data_for_tests, LoadOptions, Model, PostureFile, WrenchSpec,
};
use serde::Deserialize;
use std::collections::HashMap;

#[derive(Deserialize)]
struct Placement {
    translation: [f64; 3],
    rotation: [[f64; 3]; 3],
}

#[derive(Deserialize)]
struct Case {
    base: postura_robot::posture::BasePlacement,
    joints: std::collections::BTreeMap<String, f64>,
    link_placements_world: HashMap<String, Placement>,
    external_wrenches: Vec<WrenchSpec>,
    joint_torques: HashMap<String, f64>,
}

#[derive(Deserialize)]
struct Reference {
    total_mass_kg: f64,
    joint_limits: HashMap<String, [f64; 2]>,
    effort_limits: HashMap<String, f64>,
    cases: Vec<Case>,
}

fn check(reference: &str, urdf: &str) {
    let (Some(rp), Some(up)) = (
        shared_data_for_tests(&format!("reference/{reference}")),
        shared_data_for_tests(&format!("robots/{urdf}")),
    ) else {
        return;
    };
    let r: Reference = serde_json::from_str(&std::fs::read_to_string(&rp).unwrap()).unwrap();
    let model = Model::from_urdf_file(&up, &LoadOptions::default()).unwrap();
    assert!(
        (model.total_mass() - r.total_mass_kg).abs() < 1e-9,
        "mass {}",
        model.total_mass()
    );
    assert_eq!(model.nq(), r.joint_limits.len());
    for j in model.joints() {
        let lim = r.joint_limits[&j.name];
        assert_eq!([j.lower, j.upper], lim, "limits of {}", j.name);
        assert_eq!(j.effort, r.effort_limits[&j.name], "effort of {}", j.name);
    }
    let mut worst_p: f64 = 0.0;
    let mut worst_t: f64 = 0.0;
    for (ci, c) in r.cases.iter().enumerate() {
        let posture = PostureFile {
            base: Some(c.base.clone()),
            joints: c.joints.clone(),
            ball_joints: Default::default(),
        };
        let rep = evaluate_statics(&model, &posture, &c.external_wrenches).unwrap();
        assert_eq!(
            rep.link_placements_world.0.len(),
            c.link_placements_world.len()
        );
        for (name, p) in &rep.link_placements_world.0 {
            let q = &c.link_placements_world[name];
            for i in 0..3 {
                worst_p = worst_p.max((p.translation[i] - q.translation[i]).abs());
                for k in 0..3 {
                    worst_p = worst_p.max((p.rotation[i][k] - q.rotation[i][k]).abs());
                }
            }
        }
        let scale = c.joint_torques.values().fold(0.0f64, |a, v| a.max(v.abs()));
        for (name, t) in &rep.joint_torques.0 {
            let want = c.joint_torques[name];
            let rel = (t - want).abs() / want.abs().max(1e-6 * scale);
            assert!(rel < 1e-7, "case {ci} joint {name}: {t} vs {want}");
            worst_t = worst_t.max(rel);
        }
        assert!(worst_p < 1e-9, "case {ci}: placement error {worst_p}");
    }
    eprintln!("{reference}: worst placement error {worst_p:.2e}, worst relative torque error {worst_t:.2e}");
}

#[test]
fn talos_reduced_matches_pinocchio() {
    check("talos_reduced.json", "talos_data/robots/talos_reduced.urdf");
}

#[test]
fn g1_29dof_matches_pinocchio() {
    check("g1_29dof.json", "g1_description/urdf/g1_29dof_rev_1_0.urdf");
}
