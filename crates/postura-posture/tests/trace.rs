//! The path of a solve (`record_iterates`): the robots and free objects at the start and
//! after every accepted step, in the solution and its JSON; recording it changes nothing
//! else.
use postura_posture::{load_scenario, PostureSpec, ScenarioOptions};
use std::path::PathBuf;

fn example(name: &str) -> PostureSpec {
    let dir = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../examples"));
    let opts = ScenarioOptions { robots_root: None };
    load_scenario(&dir.join(name), &opts).unwrap_or_else(|e| panic!("{name}: {e}"))
}

fn with_trace(mut spec: PostureSpec) -> PostureSpec {
    for s in spec.settings.attempts_mut() {
        s.record_iterates = true;
    }
    spec
}

#[test]
fn trace_starts_at_the_initial_posture_and_ends_at_the_solution() {
    // A free box is pushed: the trace carries the object's placement too.
    let spec = example("humanoid_push_box.toml");
    let plain = spec.clone().build().unwrap().solve();
    let mut problem = with_trace(spec).build().unwrap();
    let start = problem.robot_postures(problem.problem().initial_point());
    let sol = problem.solve();
    assert!(sol.status.is_converged(), "{}", sol.summary());
    assert!(plain.trace.is_empty());
    assert_eq!(plain.iterations, sol.iterations);
    assert_eq!(plain.robots[0].configuration, sol.robots[0].configuration);
    let json = sol.to_json();
    assert!(plain.to_json().get("trace").is_none());

    let trace = &sol.trace;
    assert!(trace.len() > 2, "{} iterates", trace.len());
    assert_eq!(trace[0].iteration, 0);
    assert_eq!(trace[0].robots[0].configuration, start[0].configuration);
    let last = trace.last().unwrap();
    assert_eq!(last.robots[0].configuration, sol.robots[0].configuration);
    assert_eq!(last.objects.len(), 1);
    assert_eq!(last.objects[0].translation, sol.objects[0].translation);
    // The box moves along the path (it is pushed from its start).
    assert!((trace[0].objects[0].translation - last.objects[0].translation).norm() > 1e-3);

    let jt = json["trace"].as_array().unwrap();
    assert_eq!(jt.len(), trace.len());
    for (j, t) in jt.iter().zip(trace) {
        assert_eq!(j["iteration"], t.iteration);
        assert_eq!(j["phase"], t.phase.as_str());
        let joints = j["robots"][0]["joints"].as_object().unwrap();
        assert_eq!(joints.len(), t.robots[0].joints.len());
        for (name, v) in &t.robots[0].joints {
            assert_eq!(joints[name].as_f64().unwrap(), *v, "{name}");
        }
        assert!(j["objects"][0]["translation"].is_array());
    }
    assert_eq!(
        jt.last().unwrap()["robots"][0]["base"],
        json["robots"][0]["base"]
    );
}
