//! Determinism: every example scenario solved twice gives byte-identical result files,
//! ignoring the lines that carry times.
use std::path::Path;
use std::process::Command;

fn without_times(text: &str) -> String {
    text.lines()
        .filter(|l| !l.contains("time_s\""))
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn every_example_solves_the_same_twice() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let shared = postura_robot::shared_dir();
    let tmp = std::env::temp_dir().join(format!("postura-determinism-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    let mut examples: Vec<_> = std::fs::read_dir(root.join("examples"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    examples.sort();
    assert!(!examples.is_empty());
    let mut solved = 0;
    for ex in &examples {
        let text = std::fs::read_to_string(ex).unwrap();
        let needs_shared = text.contains(".urdf");
        if needs_shared && postura_robot::shared_data_for_tests("robots").is_none() {
            continue;
        }
        let mut results = Vec::new();
        for k in 0..2 {
            let out = tmp.join(format!(
                "{}-{k}.json",
                ex.file_stem().unwrap().to_string_lossy()
            ));
            let o = Command::new(env!("CARGO_BIN_EXE_postura"))
                .arg("solve")
                .arg(ex)
                .arg("--robots")
                .arg(shared.join("robots"))
                .arg("--out")
                .arg(&out)
                .output()
                .unwrap();
            assert!(
                matches!(o.status.code(), Some(0 | 1)),
                "{}: {}",
                ex.display(),
                String::from_utf8_lossy(&o.stderr)
            );
            results.push(std::fs::read_to_string(&out).unwrap());
        }
        assert_eq!(
            without_times(&results[0]),
            without_times(&results[1]),
            "{} differs between two solves",
            ex.display()
        );
        solved += 1;
    }
    let _ = std::fs::remove_dir_all(&tmp);
    assert!(solved > 0);
}

#[test]
fn trace_adds_the_path_and_changes_nothing_else() {
    let tmp = std::env::temp_dir().join(format!("postura-trace-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    let mut results = Vec::new();
    for trace in [false, true] {
        let out = tmp.join(format!("default-{trace}.json"));
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_postura"));
        cmd.arg("solve").arg("--out").arg(&out);
        if trace {
            cmd.arg("--trace");
        }
        let o = cmd.output().unwrap();
        assert_eq!(
            o.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
        let text = std::fs::read_to_string(&out).unwrap();
        results.push(serde_json::from_str::<serde_json::Value>(&text).unwrap());
    }
    let _ = std::fs::remove_dir_all(&tmp);
    let (mut plain, mut traced) = (results[0].clone(), results[1].clone());
    let trace = traced
        .as_object_mut()
        .unwrap()
        .remove("trace")
        .expect("a trace");
    let trace = trace.as_array().unwrap();
    assert!(plain.get("trace").is_none());
    assert!(trace.len() >= 2);
    assert_eq!(trace[0]["iteration"], 0);
    assert_eq!(trace.last().unwrap()["robots"], plain["robots"]);
    for v in [&mut plain, &mut traced] {
        v.as_object_mut().unwrap().remove("solve_time_s");
    }
    assert_eq!(plain, traced);
}

/// The result JSON of `postura solve SCENARIO ARGS... --json` (exit 1: not converged).
fn solve_json(scenario: &Path, args: &[&str]) -> serde_json::Value {
    let o = Command::new(env!("CARGO_BIN_EXE_postura"))
        .arg("solve")
        .arg(scenario)
        .arg("--json")
        .args(args)
        .output()
        .unwrap();
    assert_eq!(
        o.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).unwrap()
}

#[test]
fn restoration_budget_and_no_retry_override_the_scenario() {
    // Two walls the hands cannot both reach: every attempt ends in restoration.
    let ex = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/infeasible_two_walls.toml");
    let default = solve_json(&ex, &[]);
    assert_eq!(
        default["failed_attempts"].as_array().unwrap().len(),
        2,
        "the retry ran"
    );
    let once = solve_json(&ex, &["--no-retry"]);
    assert_eq!(once["failed_attempts"].as_array().unwrap().len(), 1);
    assert!(once["iterations"].as_u64() < default["iterations"].as_u64());
    let short = solve_json(&ex, &["--max-restoration-iterations", "3", "--no-retry"]);
    assert_eq!(short["status"], "max_restoration_iterations");
    // One main iteration finds the QP infeasible, then at most three of restoration.
    assert!(
        short["iterations"].as_u64().unwrap() <= 4,
        "{}",
        short["iterations"]
    );
    // The stall rule stops each crawling restoration phase early, with the same status.
    let stall = solve_json(&ex, &["--restoration-stall", "10", "--no-retry"]);
    assert_eq!(stall["status"], "restoration_failure");
    assert!(
        stall["iterations"].as_u64() < once["iterations"].as_u64(),
        "{} vs {}",
        stall["iterations"],
        once["iterations"]
    );
}
