//! Scenarios of one process share their robot models and collision shapes (the cache of
//! crate::cache): the same files give the same `Arc`, an edited URDF is loaded anew, and a
//! problem built from a shared model solves as one built from a model of its own.
use postura_posture::{parse_scenario, ScenarioOptions, DEFAULT_SCENARIO};
use std::sync::Arc;

fn scenario_with_urdf(urdf: &std::path::Path, srdf: &std::path::Path) -> String {
    let text = DEFAULT_SCENARIO.replace(
        "urdf = \"builtin:humanoid\"",
        &format!(
            "urdf = {:?}\nsrdf = {:?}",
            urdf.display().to_string(),
            srdf.display().to_string()
        ),
    );
    assert_ne!(
        text, DEFAULT_SCENARIO,
        "the default scenario names builtin:humanoid"
    );
    text
}

#[test]
fn the_same_urdf_is_loaded_once_and_an_edited_one_again() {
    let dir = std::env::temp_dir().join(format!("postura-model-cache-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let urdf = dir.join("humanoid.urdf");
    let srdf = dir.join("humanoid.srdf");
    std::fs::write(&urdf, postura_robot::humanoid::urdf()).unwrap();
    std::fs::write(&srdf, postura_robot::humanoid::srdf()).unwrap();
    let text = scenario_with_urdf(&urdf, &srdf);
    let opts = ScenarioOptions::default();
    let a = parse_scenario(&text, "a", &opts).unwrap();
    let b = parse_scenario(&text, "b", &opts).unwrap();
    assert!(Arc::ptr_eq(&a.robots[0].model, &b.robots[0].model));

    // Built problems share the collision shapes, and solve alike.
    let mut pa = a.clone().build().unwrap();
    let mut pb = b.build().unwrap();
    let (sa, sb) = (pa.solve(), pb.solve());
    assert!(sa.status.is_converged());
    assert_eq!(sa.to_json()["robots"], sb.to_json()["robots"]);
    assert_eq!(sa.iterations, sb.iterations);

    // Another file size (a trailing comment): loaded anew.
    std::fs::write(
        &urdf,
        postura_robot::humanoid::urdf() + "\n<!-- edited -->\n",
    )
    .unwrap();
    let c = parse_scenario(&text, "c", &opts).unwrap();
    assert!(!Arc::ptr_eq(&a.robots[0].model, &c.robots[0].model));
    std::fs::remove_dir_all(&dir).ok();
}
