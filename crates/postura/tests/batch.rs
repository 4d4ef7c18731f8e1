//! `postura solve --batch`: a run killed midway and resumed (with a torn last line)
//! ends with the same result lines as an uninterrupted run, times aside; bad lines are
//! refused with their line number and field.
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const PROBLEMS: usize = 10;

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("postura-batch-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn postura() -> Command {
    Command::new(env!("CARGO_BIN_EXE_postura"))
}

/// Small problems on the built-in humanoid: the default scenario from seeded starts,
/// one with a start posture, one given inline.
fn write_problems(path: &Path) {
    let mut text = String::new();
    for k in 0..PROBLEMS - 2 {
        text.push_str(&format!(
            "{{\"id\": \"seed-{k}\", \"seed\": {k}, \"perturbation\": 0.05}}\n"
        ));
    }
    text.push('\n'); // blank lines are skipped
    text.push_str(
        "{\"id\": 8, \"start\": {\"joints\": {\"left_knee_joint\": 0.4, \"right_knee_joint\": 0.4}}}\n",
    );
    let toml = postura_posture::DEFAULT_SCENARIO;
    text.push_str(&format!(
        "{}\n",
        serde_json::json!({"id": "inline", "scenario_toml": toml, "seed": 99})
    ));
    std::fs::write(path, text).unwrap();
}

/// The result lines by problem line, without their times.
fn results(path: &Path) -> Vec<(u64, Value)> {
    let text = std::fs::read_to_string(path).unwrap();
    assert!(
        text.ends_with('\n'),
        "{} ends with a torn line",
        path.display()
    );
    let mut out: Vec<(u64, Value)> = text
        .lines()
        .map(|l| {
            let mut v: Value = serde_json::from_str(l).expect("a JSON result line");
            v.as_object_mut().unwrap().remove("solve_time_s");
            (v["line"].as_u64().expect("line number"), v)
        })
        .collect();
    out.sort_by_key(|(l, _)| *l);
    out
}

fn complete_lines(path: &Path) -> usize {
    std::fs::read(path).map_or(0, |b| b.iter().filter(|&&c| c == b'\n').count())
}

#[test]
fn killed_batch_resumes_to_the_uninterrupted_results() {
    let dir = scratch("resume");
    let problems = dir.join("problems.jsonl");
    write_problems(&problems);
    let full = dir.join("full.jsonl");
    let st = postura()
        .args(["solve", "--batch"])
        .arg(&problems)
        .arg("--out")
        .arg(&full)
        .args(["--jobs", "2"])
        .stderr(Stdio::piped())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&st.stderr);
    assert_eq!(st.status.code(), Some(0), "{stderr}");
    assert!(
        stderr.contains("10 converged and verified, 0 failed"),
        "{stderr}"
    );
    let reference = results(&full);
    assert_eq!(reference.len(), PROBLEMS);

    // Killed after a few lines, on one thread so that most problems are left.
    let part = dir.join("part.jsonl");
    let mut child = postura()
        .args(["solve", "--batch"])
        .arg(&problems)
        .arg("--out")
        .arg(&part)
        .args(["--jobs", "1"])
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while complete_lines(&part) < 3 && t0.elapsed() < Duration::from_secs(120) {
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let at_kill = complete_lines(&part);
    assert!(
        (3..PROBLEMS).contains(&at_kill),
        "the kill came after {at_kill} of {PROBLEMS} lines"
    );
    // A line torn by a kill during its write.
    let mut torn = std::fs::read(&part).unwrap();
    torn.extend_from_slice(b"{\"line\": 12, \"id\": \"inl");
    std::fs::write(&part, torn).unwrap();

    let st = postura()
        .args(["solve", "--batch"])
        .arg(&problems)
        .arg("--out")
        .arg(&part)
        .args(["--jobs", "2"])
        .stderr(Stdio::piped())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&st.stderr);
    assert_eq!(st.status.code(), Some(0), "{stderr}");
    assert!(stderr.contains("the last line was torn"), "{stderr}");
    assert!(
        stderr.contains(&format!("{at_kill} already in")),
        "{stderr}"
    );
    let resumed = results(&part);
    assert_eq!(resumed.len(), PROBLEMS, "lost or duplicated lines");
    for ((la, a), (lb, b)) in reference.iter().zip(&resumed) {
        assert_eq!(la, lb);
        assert_eq!(a, b, "line {la} differs from the uninterrupted run");
    }

    // A finished run solves nothing more.
    let st = postura()
        .args(["solve", "--batch"])
        .arg(&problems)
        .arg("--out")
        .arg(&part)
        .stderr(Stdio::piped())
        .output()
        .unwrap();
    assert_eq!(st.status.code(), Some(0));
    assert!(String::from_utf8_lossy(&st.stderr).contains("0 solved now"));
    assert_eq!(complete_lines(&part), PROBLEMS);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_batch_lines_name_their_line_and_field() {
    let dir = scratch("bad");
    let cases = [
        (
            "{\"seed\": -1}",
            "problems.jsonl:2: `seed`: expected an integer",
        ),
        (
            "{\"start\": {\"joints\": {\"no_such_joint\": 0.1}}}",
            "problems.jsonl:2: `start.joints.no_such_joint`: no joint",
        ),
        (
            "{\"targets\": {\"right_hand\": [0, 0, 1]}}",
            "problems.jsonl:2: `targets.right_hand`: contact 'right_hand' is not fixed",
        ),
        (
            "{\"scenario\": \"missing.toml\"}",
            "problems.jsonl:2: scenario:",
        ),
        ("{\"sed\": 1}", "problems.jsonl:2: `sed`: unknown key"),
        ("[1, 2]", "problems.jsonl:2: expected a JSON object"),
    ];
    for (line, phrase) in cases {
        let problems = dir.join("problems.jsonl");
        std::fs::write(&problems, format!("{{\"seed\": 1}}\n{line}\n")).unwrap();
        let out = dir.join("out.jsonl");
        let st = postura()
            .args(["solve", "--batch"])
            .arg(&problems)
            .arg("--out")
            .arg(&out)
            .stderr(Stdio::piped())
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&st.stderr);
        assert_eq!(st.status.code(), Some(2), "{line}: {stderr}");
        assert!(
            stderr.contains(phrase),
            "{line}: expected '{phrase}' in: {stderr}"
        );
        assert!(
            !out.exists(),
            "{line}: nothing is solved when a line is bad"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
