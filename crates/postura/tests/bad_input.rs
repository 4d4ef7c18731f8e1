//! Table-driven bad-input corpus (tests/bad_input/): the built `postura` binary is run on
//! one file per class of bad input and for every reader; each case checks the exit code
//! (2 bad input, 1 failed solve), a phrase of the message, and that nothing was written
//! to `--out`.
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

fn corpus() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/bad_input")
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("postura-corpus-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

struct Case {
    /// Arguments; `{c}` is the corpus folder, `{t}` the scratch folder, `{out}` the
    /// `--out` path that must stay absent.
    args: &'static str,
    code: i32,
    phrase: &'static str,
}

const fn case(args: &'static str, code: i32, phrase: &'static str) -> Case {
    Case { args, code, phrase }
}

/// Every class of bad input, at least one file per reader.
const CASES: &[Case] = &[
    // Scenario TOML.
    case(
        "solve {c}/scenario_negative_margin.toml --out {out}",
        2,
        "margin must be finite and >= 0",
    ),
    case(
        "solve {c}/scenario_negative_activation.toml --out {out}",
        2,
        "activation distance must be >= 0",
    ),
    case(
        "solve {c}/scenario_initial_joints_outside.toml --out {out}",
        2,
        "outside the joint limits",
    ),
    case(
        "solve {c}/scenario_degenerate_polygon.toml --out {out}",
        2,
        "degenerate support polygon",
    ),
    case(
        "solve {c}/scenario_nonfinite_target.toml --out {out}",
        2,
        "scenario_nonfinite_target.toml:19: task[0] (position).target",
    ),
    case(
        "solve {c}/scenario_radius_on_plane.toml --out {out}",
        2,
        "radius: does not apply to a plane",
    ),
    case(
        "solve {c}/scenario_faces_too_many.toml --out {out}",
        2,
        "too large",
    ),
    case(
        "solve {c}/scenario_collision_meshes_value.toml --out {out}",
        2,
        "unknown value 'maybe'",
    ),
    case(
        "solve {c}/scenario_unknown_builtin.toml --out {out}",
        2,
        "builtin:humanoid",
    ),
    case(
        "solve {c}/scenario_srdf_missing.toml --out {out}",
        2,
        "no_such_file.srdf",
    ),
    case("solve {c} --out {out}", 2, "is a directory"),
    case(
        "solve {t}/copy.toml --out {t}/copy.toml",
        2,
        "refusing to overwrite",
    ),
    // Collision meshes that cannot be used (URDF meshes and STL files).
    case(
        "solve {c}/scenario_mesh_missing.toml --robots {c} --out {out}",
        2,
        "link `b`",
    ),
    case(
        "solve {c}/scenario_mesh_dae.toml --robots {c} --out {out}",
        2,
        "no triangles",
    ),
    case(
        "solve {c}/scenario_stl_corrupt.toml --out {out}",
        2,
        "corrupt.stl",
    ),
    // URDF.
    case("robot info {c}/urdf_no_limit.urdf", 2, "no <limit>"),
    case(
        "robot info {c}/urdf_negative_effort.urdf",
        2,
        "<limit effort> of joint `j1`",
    ),
    case(
        "robot info {c}/urdf_negative_inertia.urdf",
        2,
        "<inertia> of link `a`",
    ),
    case("robot info {t}/deep.urdf", 2, "nested deeper"),
    case("robot info {c}", 2, "is a directory"),
    case("robot info builtin:robotnik", 2, "unknown built-in robot"),
    // SRDF.
    case(
        "robot info builtin:humanoid --srdf {c}/srdf_other_robot.srdf",
        2,
        "names no link and no joint",
    ),
    case(
        "robot info builtin:humanoid --srdf {c}/srdf_out_of_limits.srdf",
        2,
        "left_knee",
    ),
    case(
        "robot info builtin:humanoid --srdf {c}/no_such.srdf",
        2,
        "no_such.srdf",
    ),
    // Posture and wrench JSON.
    case(
        "robot statics builtin:humanoid --posture {c}/posture_unknown_field.json",
        2,
        "unknown field `joint`",
    ),
    case(
        "robot statics builtin:humanoid --posture {c}/posture_huge_quaternion.json",
        2,
        "unit quaternion",
    ),
    case(
        "robot statics builtin:humanoid --wrenches {c}/wrench_overflow.json",
        2,
        "overflow",
    ),
    case(
        "robot statics builtin:humanoid --wrenches {c}/wrench_unknown_field.json",
        2,
        "unknown field `couple`",
    ),
    // Benchmark JSON.
    case(
        "bench cubes --instances {c}/cubes_empty.json",
        2,
        "empty instance list",
    ),
    case(
        "bench cubes --instances {c}/cubes_unknown_key.json",
        2,
        "unknown field `instancez`",
    ),
    case(
        "bench qp --instances {c}/qp_unknown_key.json",
        2,
        "unknown field `extra`",
    ),
    // .nl.
    case("nl {c}/nl_header_too_large.nl", 2, "too large"),
    case("nl {t}/dense.nl", 2, "too large for dense storage"),
    // A 10 000-joint robot: refused before the solver allocates its dense storage.
    case(
        "solve {t}/chain.toml --robots {t} --out {out}",
        2,
        "too large for dense storage",
    ),
    // Command-line values.
    case(
        "solve --max-iterations -1 --out {out}",
        2,
        "invalid value '-1'",
    ),
    case("bench postures --friction nan", 2, "invalid value 'nan'"),
    // A failed solve: exit 1 (the result file is written).
    case(
        "solve {root}/examples/infeasible_two_walls.toml",
        1,
        "status",
    ),
];

/// Inputs too large to keep in the repository, and a scenario copy to overwrite.
fn generate(t: &Path) {
    let n = 50_000;
    let deep = format!(
        "<robot name=\"d\"><link name=\"a\">{}{}</link></robot>",
        "<x>".repeat(n),
        "</x>".repeat(n)
    );
    std::fs::write(t.join("deep.urdf"), deep).unwrap();
    // 5000 variables and 5000 constraints in a few tens of kilobytes.
    let (nv, nc) = (5000, 5000);
    let mut nl = format!(
        "g3 1 1 0\n {nv} {nc} 1 0 0\n 0 0\n 0 0\n 0 0 0\n 0 0 0 1\n 0 0 0 0 0\n 0 0\n 0 0\n 0 0 0 0 0\n"
    );
    nl.push_str("O0 0\nn0\nr\n");
    nl.push_str(&"1 1\n".repeat(nc));
    nl.push_str("b\n");
    nl.push_str(&"3\n".repeat(nv));
    std::fs::write(t.join("dense.nl"), nl).unwrap();
    // A chain of 10 000 revolute joints and a scenario that solves a posture of it.
    let mut urdf = String::from("<robot name=\"chain\"><link name=\"l0\"/>\n");
    for i in 1..=10_000 {
        urdf.push_str(&format!(
            "<link name=\"l{i}\"><inertial><mass value=\"0.1\"/><inertia ixx=\"0.001\" ixy=\"0\" ixz=\"0\" iyy=\"0.001\" iyz=\"0\" izz=\"0.001\"/></inertial></link>\
             <joint name=\"j{i}\" type=\"revolute\"><parent link=\"l{}\"/><child link=\"l{i}\"/><origin xyz=\"0 0 0.001\"/><axis xyz=\"0 1 0\"/><limit lower=\"-1\" upper=\"1\" effort=\"10\" velocity=\"1\"/></joint>\n",
            i - 1
        ));
    }
    urdf.push_str("</robot>\n");
    std::fs::write(t.join("chain.urdf"), urdf).unwrap();
    std::fs::write(
        t.join("chain.toml"),
        "[[robot]]\nname = \"c\"\nurdf = \"chain.urdf\"\nfixed_base = true\ntorque_limits = false\n\
         [[task]]\ntype = \"position\"\nlink = \"l10000\"\ntarget = [0.5, 0, 5]\n",
    )
    .unwrap();
    std::fs::copy(
        corpus().join("scenario_negative_margin.toml"),
        t.join("copy.toml"),
    )
    .unwrap();
}

#[test]
fn every_bad_input_is_refused_with_its_message_and_no_output() {
    let t = scratch("cases");
    generate(&t);
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let mut failures = Vec::new();
    for (k, c) in CASES.iter().enumerate() {
        let out = t.join(format!("out-{k}.json"));
        let line = c
            .args
            .replace("{c}", corpus().to_str().unwrap())
            .replace("{t}", t.to_str().unwrap())
            .replace("{out}", out.to_str().unwrap())
            .replace("{root}", root.to_str().unwrap());
        let args: Vec<&str> = line.split_whitespace().collect();
        let o = Command::new(env!("CARGO_BIN_EXE_postura"))
            .args(&args)
            .stdin(Stdio::null())
            .output()
            .unwrap();
        let text = format!(
            "{}{}",
            String::from_utf8_lossy(&o.stderr),
            String::from_utf8_lossy(&o.stdout)
        );
        let code = o.status.code();
        let mut why = Vec::new();
        if code != Some(c.code) {
            why.push(format!("exit {code:?}, expected {}", c.code));
        }
        if !text.contains(c.phrase) {
            why.push(format!("no phrase `{}`", c.phrase));
        }
        if text.contains("panicked") {
            why.push("panicked".into());
        }
        if out.exists() {
            why.push("wrote --out".into());
        }
        if !why.is_empty() {
            failures.push(format!("`postura {}`: {}\n{text}", c.args, why.join("; ")));
        }
    }
    // The overwritten scenario is untouched.
    let copy = std::fs::read_to_string(t.join("copy.toml")).unwrap();
    assert!(copy.contains("[[robot]]"));
    let _ = std::fs::remove_dir_all(&t);
    assert!(failures.is_empty(), "{}", failures.join("\n---\n"));
}

#[test]
fn skipped_collision_meshes_are_listed() {
    let t = scratch("skip");
    let out = t.join("r.json");
    let o = Command::new(env!("CARGO_BIN_EXE_postura"))
        .args(["solve", "--robots"])
        .arg(corpus())
        .arg(corpus().join("scenario_mesh_skip.toml"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(matches!(o.status.code(), Some(0 | 1)), "{err}");
    assert!(
        err.contains("collision meshes skipped: link `b`") && err.contains("model.dae"),
        "{err}"
    );
    assert!(out.exists());
    let _ = std::fs::remove_dir_all(&t);
}

#[test]
fn a_closed_pipe_ends_the_output_quietly() {
    let mut child = Command::new(env!("CARGO_BIN_EXE_postura"))
        .args(["robot", "info", "builtin:humanoid"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!err.contains("panicked"), "{err}");
    assert!(err.is_empty(), "{err}");
}

#[test]
fn ampl_form_after_the_nl_subcommand_is_a_subcommand() {
    let t = scratch("ampl");
    let stub = t.join("hs071.nl");
    std::fs::copy(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../postura-nl/tests/fixtures/hs071.nl"),
        &stub,
    )
    .unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_postura"))
        .arg("nl")
        .arg(&stub)
        .arg("-AMPL")
        .output()
        .unwrap();
    let text =
        String::from_utf8_lossy(&o.stderr).into_owned() + &String::from_utf8_lossy(&o.stdout);
    assert!(!text.contains("missing value"), "{text}");
    assert!(t.join("hs071.sol").exists(), "{text}");
    let _ = std::fs::remove_dir_all(&t);
}
