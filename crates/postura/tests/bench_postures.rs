//! The posture benchmark: problem generation, starting points, determinism,
//! summaries and the export round trip, on the built-in humanoid (small sets: debug
//! builds are slow); Talos and G1 loading when ../shared is present.

use postura_bench::bench_postures::*;
use postura_robot::Data;
use postura_sqp::SqpSolver;

fn humanoid() -> BenchRobot {
    BenchRobot::load("builtin:humanoid", None, None).expect("built-in humanoid")
}

fn opts(seed: u64) -> BenchOptions {
    BenchOptions {
        seed,
        blend_half_sitting: true,
        ..BenchOptions::default()
    }
}

fn info(o: &BenchOptions) -> RunInfo {
    RunInfo {
        robot: "postura_humanoid".into(),
        source: "builtin:humanoid".into(),
        blend_half_sitting: o.blend_half_sitting,
        seed: o.seed,
        threads: 1,
        cost: o.cost.as_str().into(),
        self_collision_activation: o.self_collision_activation,
    }
}

#[test]
fn random_configurations_are_within_limits_blended_levelled_and_collision_free() {
    let robot = humanoid();
    let m = &robot.model;
    let off = m.base_repr();
    let mut data = Data::new(m);
    let mut rng = candidate_rng(7, 0);
    for _ in 0..20 {
        let x = robot.random_configuration(&mut rng, true, 0).unwrap();
        m.check_configuration(&x).unwrap();
        for (j, info) in m.joints().iter().enumerate() {
            let v = x[off + j];
            assert!(
                v >= info.lower - 1e-12 && v <= info.upper + 1e-12,
                "{}",
                info.name
            );
            // Halfway with the reference: within half the range of it.
            let r = robot.reference[off + j];
            assert!((v - r).abs() <= 0.5 * (info.upper - info.lower) + 1e-12);
        }
        assert!(robot.is_collision_free(&mut data, &x).unwrap());
        // Levelled: the mean sole normal is vertical, the lower sole at height 0, the
        // soles' midpoint above the origin.
        let t = robot.targets(&x, 2, 0.7).unwrap();
        let n: Vec<nalgebra::Vector3<f64>> = t
            .iter()
            .map(|c| nalgebra::Vector3::new(c.rotation[6], c.rotation[7], c.rotation[8]))
            .collect();
        let mean = (n[0] + n[1]).normalize();
        assert!((mean.z - 1.0).abs() < 1e-9, "mean normal {mean:?}");
        let z = t[0].position[2].min(t[1].position[2]);
        assert!(z.abs() < 1e-9);
        for k in 0..2 {
            let mid = 0.5 * (t[0].position[k] + t[1].position[k]);
            assert!(mid.abs() < 1e-9);
        }
    }
}

#[test]
fn start_configurations_interpolate_on_the_manifold() {
    let robot = humanoid();
    let m = &robot.model;
    let mut rng = candidate_rng(3, 1);
    let a = robot.random_configuration(&mut rng, false, 1).unwrap();
    let mut b = robot.random_configuration(&mut rng, false, 1).unwrap();
    // A base rotation far from a's.
    let r = postura_manifold::so3_exp_matrix(&nalgebra::Vector3::new(0.4, -1.1, 0.7))
        * nalgebra::Matrix3::from_column_slice(&b[3..12]);
    b[3..12].copy_from_slice(r.as_slice());
    let d = initial_distance(m, &b, &a);
    assert!(d > 0.0);
    for (i, v) in start_configuration(m, &a, &b, 1.0).iter().enumerate() {
        assert!((v - b[i]).abs() < 1e-9);
    }
    for (i, v) in start_configuration(m, &a, &b, 0.0).iter().enumerate() {
        assert!((v - a[i]).abs() < 1e-12);
    }
    for n in [0.2, 0.5, 0.8] {
        let x = start_configuration(m, &a, &b, n);
        m.check_configuration(&x).unwrap();
        // On the geodesic: the distance scales as n², and the rest of the way as (1−n)².
        assert!((initial_distance(m, &x, &a) - n * n * d).abs() < 1e-9 * d);
        assert!((initial_distance(m, &b, &x) - (1.0 - n).powi(2) * d).abs() < 1e-9 * d);
    }
}

#[test]
fn hessian_options_parse() {
    let all = HessianOption::parse_list("all").unwrap();
    assert_eq!(all.len(), 6);
    for h in &all {
        assert_eq!(&HessianOption::parse(&h.label()).unwrap(), h);
    }
    let l = HessianOption::parse_list("bfgs,sr1:individual,bfgs").unwrap();
    assert_eq!(l.len(), 2);
    assert_eq!(l[1].label(), "sr1:individual");
    assert!(HessianOption::parse("newton").is_err());
    assert!(HessianOption::parse("bfgs:both").is_err());
    // Fallback chains and trust-region radii.
    let c =
        HessianOption::parse("bfgs-self-scaled>bfgs-self-scaled@rho=1000>sr1:individual").unwrap();
    assert_eq!(c.primary.update.as_str(), "bfgs-self-scaled");
    assert_eq!(c.fallbacks.len(), 2);
    assert_eq!(c.fallbacks[0].trust_region, Some(1000.0));
    assert_eq!(c.fallbacks[1].restoration_mode.as_str(), "individual");
    assert_eq!(HessianOption::parse(&c.label()).unwrap(), c);
    let settings = c.attempt_settings(Some(50));
    assert_eq!(settings.len(), 3);
    assert_eq!(
        (settings[1].rho_initial, settings[1].rho_max),
        (1000.0, 1000.0)
    );
    assert_eq!(settings[0].rho_max, c.settings(None).rho_max);
    assert!(settings.iter().all(|s| s.max_iterations == 50));
    let l = HessianOption::parse_list("all,bfgs>sr1").unwrap();
    assert_eq!(l.len(), 7);
    for bad in [
        "bfgs@rho=0",
        "bfgs@rho=x",
        "bfgs@radius=2",
        "bfgs>",
        "bfgs>newton",
    ] {
        assert!(HessianOption::parse(bad).is_err(), "{bad}");
    }
}

#[test]
fn benchmark_is_deterministic_summarized_and_exported() {
    let robot = humanoid();
    let o = opts(11);
    let fractions = [1.0, 0.4];
    let hessians = [HessianOption::default()];
    let (problems, tried) = generate_problems(&robot, &o, 2, 3, &|_| {}).unwrap();
    assert_eq!(problems.len(), 3);
    assert!(tried >= 3);
    // Kept problems: q* reaches the contact targets and respects the joint limits.
    let m = &robot.model;
    let mut data = Data::new(m);
    for p in &problems {
        assert_eq!(p.targets.len(), 2);
        m.forward_kinematics(&mut data, &p.q_star).unwrap();
        for t in &p.targets {
            let l = m.link_index(&t.link).unwrap();
            let (r, pos) = m.link_placement(&data, l);
            let o = pos + r * nalgebra::Vector3::from(t.frame_offset);
            for k in 0..3 {
                assert!((o[k] - t.position[k]).abs() < 1e-5, "{}", t.name);
            }
            let rt = nalgebra::Matrix3::from_column_slice(&t.rotation);
            assert!((r - rt).norm() < 1e-5);
        }
        let (lo, hi) = m.joint_limits();
        for (j, v) in p.q_star[m.base_repr()..].iter().enumerate() {
            assert!(*v >= lo[j] - 1e-9 && *v <= hi[j] + 1e-9);
        }
    }
    let records = run_problems(&robot, &o, &problems, &fractions, &hessians, &|| {}).unwrap();
    assert_eq!(records.len(), 3 * 2);
    // Same seed, same everything (times aside), whatever the scheduling.
    let (again, _) = generate_problems(&robot, &o, 2, 3, &|_| {}).unwrap();
    for (p, q) in problems.iter().zip(&again) {
        assert_eq!(p.candidate, q.candidate);
        assert_eq!(p.q_rand, q.q_rand);
        assert_eq!(p.q_star, q.q_star);
        assert_eq!(p.q0, q.q0);
    }
    let records2 = run_problems(&robot, &o, &again, &fractions, &hessians, &|| {}).unwrap();
    for (a, b) in records.iter().zip(&records2) {
        assert_eq!(a.status, b.status);
        assert_eq!(a.iterations, b.iterations);
        assert_eq!(a.initial_distance, b.initial_distance);
    }
    // Another seed draws other configurations.
    let mut rng = candidate_rng(12, problems[0].candidate);
    let other = robot.random_configuration(&mut rng, true, 0).unwrap();
    assert_ne!(other, problems[0].q_rand);
    // The initial distance of fraction n is n² times that of fraction 1.
    for p in 0..3 {
        let d1 = records[2 * p].initial_distance;
        let d04 = records[2 * p + 1].initial_distance;
        assert!((d04 - 0.16 * d1).abs() < 1e-9 * d1);
    }

    // Summaries: one per (contacts, fraction, option), with the fields of the issue.
    let s = summarize(&info(&o), &records);
    assert_eq!(s.len(), 2);
    for x in &s {
        let v = serde_json::to_value(x).unwrap();
        for key in [
            "robot",
            "contacts",
            "fraction",
            "hessian",
            "problems",
            "success_rate",
            "verified_rate",
            "converged",
            "median_time_s",
            "mean_time_s",
            "median_iterations",
            "mean_initial_distance",
            "statuses",
        ] {
            assert!(v.get(key).is_some(), "missing {key}");
        }
        assert_eq!(x.problems, 3);
        assert_eq!(x.statuses.values().sum::<usize>(), 3);
        assert_eq!(x.statuses["converged"], x.converged);
        assert!(x.successes <= x.converged);
        if x.converged > 0 {
            assert_eq!(
                x.verified_rate,
                Some(x.successes as f64 / x.converged as f64)
            );
        }
        assert!((x.success_rate - x.successes as f64 / 3.0).abs() < 1e-15);
        let back: BenchSummary = serde_json::from_str(&serde_json::to_string(x).unwrap()).unwrap();
        assert_eq!(back.statuses, x.statuses);
    }
    assert!(table(&s).contains("n=1.00"));

    // Export round trip: the file rebuilds the same problems, and solving from its
    // starting points reproduces the runs.
    let path = std::env::temp_dir().join(format!(
        "postura_bench_postures_{}.json",
        std::process::id()
    ));
    BenchExport::new(&robot, &o, &fractions, &problems)
        .unwrap()
        .write(&path)
        .unwrap();
    let e = BenchExport::read(&path).unwrap();
    std::fs::remove_file(&path).ok();
    assert_eq!(e.problems.len(), 3);
    assert_eq!(e.joint_names.len(), m.nq());
    // Every capsule of the collision model, on a link of the robot.
    assert_eq!(e.collision_capsules.len(), robot.collision.shapes().len());
    for c in &e.collision_capsules {
        assert!(m.link_index(&c.link).is_ok() && c.radius > 0.0);
    }
    let eo = e.options();
    for (pi, ep) in e.problems.iter().enumerate() {
        assert_eq!(ep.problem.q_star, problems[pi].q_star);
        assert_eq!(ep.problem.targets, problems[pi].targets);
        assert_eq!(ep.starts.len(), 2);
        let h = HessianOption::default();
        let (mut problem, mut x) = build_problem(
            &robot,
            &eo,
            ep.problem.candidate,
            &ep.problem.q_rand,
            &ep.problem.targets,
            h.settings(None),
        )
        .unwrap();
        // The exported pairs are the constrained ones.
        let rows: usize = problem
            .problem()
            .constraint_blocks()
            .iter()
            .filter(|(n, _)| n == "self-collision")
            .map(|(_, r)| r.len())
            .sum();
        assert_eq!(rows, ep.problem.self_collision_pairs.len());
        // The exported starting forces are the problem's.
        let start_forces = problem.contact_forces(&x);
        assert_eq!(ep.initial_forces.len(), ep.problem.targets.len());
        for (c, f) in ep.initial_forces.iter().zip(&start_forces) {
            assert_eq!(&c.forces, f, "{}", c.name);
        }
        let weight = m.total_mass() * m.gravity().norm();
        let total_z: f64 = ep
            .initial_forces
            .iter()
            .take(2)
            .map(|c| c.forces.iter().skip(2).step_by(3).sum::<f64>())
            .sum();
        // The weight shared between the soles that face up (none when both are steep).
        assert!(
            total_z == 0.0 || (total_z - weight).abs() < 1e-9 * weight,
            "soles carry {total_z} N of {weight} N"
        );
        let mut solver = SqpSolver::new(h.settings(None));
        for (k, st) in ep.starts.iter().enumerate() {
            x[..m.repr_size()].copy_from_slice(&st.configuration);
            problem.problem_mut().set_initial_point(&x).unwrap();
            let (sol, r) = problem.solve_with(&mut solver);
            let rec = &records[2 * pi + k];
            // The record holds the solution, which re-verifies outside the run.
            let stored = rec.solution.as_ref().expect("recorded solution");
            assert_eq!(stored, &RecordedSolution::of(&sol));
            assert_eq!(
                rec.verified,
                postura_posture::verify(&sol, &Default::default()).passed()
            );
            assert_eq!(rec.success(), rec.converged && rec.verified);
            assert_eq!(rec.fraction, st.fraction);
            assert_eq!(r.status.as_str(), rec.status);
            assert_eq!(r.iterations, rec.iterations);
            assert!(
                (st.initial_distance - rec.initial_distance).abs()
                    <= 1e-12 * rec.initial_distance.max(1.0)
            );
        }
    }
}

#[test]
fn talos_and_g1_effectors_and_sampling() {
    let Some(robots) = postura_robot::shared_data_for_tests("robots") else {
        return;
    };
    let cases = [
        (
            robots.join("talos_data/robots/talos_reduced.urdf"),
            Some(robots.join("talos_data/srdf/talos.srdf")),
            "left_sole_link",
            "half_sitting",
        ),
        (
            robots.join("g1_description/urdf/g1_29dof_rev_1_0.urdf"),
            None,
            "left_ankle_roll_link",
            "neutral",
        ),
    ];
    for (urdf, srdf, foot, reference) in cases {
        assert!(urdf.is_file(), "{} not found", urdf.display());
        let robot = BenchRobot::load(&urdf.to_string_lossy(), srdf.as_deref(), None).unwrap();
        assert_eq!(robot.effectors.feet[0], foot);
        assert_eq!(robot.reference_name, reference);
        let mut rng = candidate_rng(0, 5);
        let x = robot.random_configuration(&mut rng, true, 5).unwrap();
        let t = robot.targets(&x, 4, 0.7).unwrap();
        assert_eq!(t.len(), 4);
        assert!(t[0].unilateral && t[1].unilateral && !t[2].unilateral && !t[3].unilateral);
        assert_eq!(t[2].name, "right_gripper");
        let pairs = constrained_pairs(&robot, &BenchOptions::default(), &x).unwrap();
        assert!(!pairs.is_empty());
    }
}

#[test]
fn trace_prints_the_iteration_log_of_one_problem_only() {
    // The CLI on the built-in humanoid: --trace 1 logs the solves of problem 1 (2 fractions),
    // and the JSON summary on stdout is the same as without it.
    let bin = env!("CARGO_BIN_EXE_postura");
    let run = |trace: bool| {
        let mut c = std::process::Command::new(bin);
        c.args([
            "bench",
            "postures",
            "--robot",
            "builtin:humanoid",
            "--contacts",
            "2",
            "--problems",
            "2",
            "--fractions",
            "1.0,0.4",
            "--seed",
            "3",
            "--threads",
            "1",
            "--json",
        ]);
        if trace {
            c.args(["--trace", "1"]);
        }
        c.output().expect("run postura")
    };
    let (plain, traced) = (run(false), run(true));
    assert!(plain.status.success() && traced.status.success());
    let err = String::from_utf8_lossy(&traced.stderr);
    let headers: Vec<&str> = err
        .lines()
        .filter(|l| l.starts_with("trace: 2 contacts"))
        .collect();
    assert_eq!(headers.len(), 2, "{err}");
    assert!(headers.iter().all(|h| h.contains("problem 1")), "{err}");
    assert!(
        err.lines()
            .any(|l| l.contains(" Main ") && l.contains("rho=")),
        "{err}"
    );
    assert!(!String::from_utf8_lossy(&plain.stderr).contains("trace:"));
    // Same problems and statuses (times differ).
    let strip = |o: &std::process::Output| -> Vec<(u64, String)> {
        String::from_utf8_lossy(&o.stdout)
            .lines()
            .map(|l| {
                let v: serde_json::Value = serde_json::from_str(l).unwrap();
                (v["successes"].as_u64().unwrap(), v["statuses"].to_string())
            })
            .collect()
    };
    assert_eq!(strip(&plain), strip(&traced));
}

#[test]
fn resumed_restoration_is_exercised_and_still_converges() {
    // Built-in humanoid, 4 contacts, seed 1, the first problems from their far starts
    // (n = 1.0, 0.8, 0.6): on one of them the first main step after a restoration phase is rejected.
    // With resumption on (the posture default) the log shows the phase resumed; with it
    // off, never; both converge to feasible points.
    let robot = humanoid();
    let o = opts(1);
    let (problems, _) = generate_problems(&robot, &o, 4, 12, &|_| {}).unwrap();
    let n = robot.model.repr_size();
    let resumed = |log: &[postura_sqp::IterationRecord]| {
        log.windows(2).any(|w| {
            w[0].phase == postura_sqp::Phase::Main
                && !w[0].accepted
                && w[0].qp_status == postura_qp::QpStatus::Optimal
                && w[1].phase == postura_sqp::Phase::Restoration
        })
    };
    let solve = |p: &BenchProblem, fraction: f64, resume: bool| {
        let mut settings = HessianOption::default().settings(None);
        settings.record_log = true;
        settings.resume_restoration = resume;
        let (mut problem, mut x) = build_problem(
            &robot,
            &o,
            p.candidate,
            &p.q_rand,
            &p.targets,
            settings.clone(),
        )
        .unwrap();
        x[..n].copy_from_slice(&start_configuration(
            &robot.model,
            &p.q_star,
            &p.q0,
            fraction,
        ));
        problem.problem_mut().set_initial_point(&x).unwrap();
        problem.solve_with(&mut SqpSolver::new(settings)).1
    };
    let cases = problems
        .iter()
        .flat_map(|p| [1.0, 0.8, 0.6].map(|f| (p, f)));
    let exercised = cases.into_iter().any(|(p, f)| {
        let (on, off) = (solve(p, f, true), solve(p, f, false));
        let good = |r: &postura_sqp::SolveResult| {
            r.status.is_converged() && r.max_violation < 1e-6 && r.restoration_iterations > 0
        };
        good(&on) && good(&off) && resumed(&on.log) && !resumed(&off.log)
    });
    assert!(
        exercised,
        "no start of the first twelve problems resumes a restoration phase and converges both ways"
    );
}

#[test]
fn fallback_chains_rerun_only_failed_solves_and_count_every_attempt() {
    let robot = humanoid();
    let o = opts(21);
    let (problems, _) = generate_problems(&robot, &o, 2, 2, &|_| {}).unwrap();
    let fractions = [1.0];
    let h = |s: &str| HessianOption::parse(s).unwrap();
    let options = [h("bfgs"), h("bfgs@rho=1000"), h("bfgs>bfgs@rho=1000")];
    // Full iteration budget: the chain equals its primary wherever the primary converges.
    let records = run_problems(&robot, &o, &problems, &fractions, &options, &|| {}).unwrap();
    assert_eq!(records.len(), 2 * 3);
    for p in records.chunks(3) {
        let (single, chain) = (&p[0], &p[2]);
        assert_eq!(chain.hessian, "bfgs>bfgs@rho=1000");
        if single.converged {
            assert_eq!(chain.attempts, 1);
            assert_eq!(chain.iterations, single.iterations);
            assert_eq!(chain.status, single.status);
        } else {
            assert_eq!(chain.attempts, 2);
            assert_eq!(chain.converged, p[1].converged);
        }
    }
    // A starved budget: every primary fails, the chain runs both and sums them.
    let starved = BenchOptions {
        max_iterations: Some(2),
        ..o.clone()
    };
    let records = run_problems(&robot, &starved, &problems, &fractions, &options, &|| {}).unwrap();
    for p in records.chunks(3) {
        assert!(!p[0].converged, "{}", p[0].status);
        let chain = &p[2];
        assert_eq!(chain.attempts, 2);
        assert_eq!(chain.iterations, p[0].iterations + p[1].iterations);
        assert_eq!(chain.converged, p[1].converged);
    }
    let s = summarize(&info(&starved), &records);
    let chain = s
        .iter()
        .find(|x| x.hessian == "bfgs>bfgs@rho=1000")
        .unwrap();
    assert_eq!(chain.fallbacks, vec!["bfgs@rho=1000".to_string()]);
    assert_eq!(chain.rescued, chain.successes);
}

/// Another solver's records are judged by the verifier: Postura's own records check as
/// they were recorded, and tampered answers fail the check that names what is wrong.
#[test]
fn peer_records_are_checked_by_the_verifier() {
    let robot = humanoid();
    let o = opts(21);
    let fractions = [0.6];
    let (problems, _) = generate_problems(&robot, &o, 3, 2, &|_| {}).unwrap();
    let records = run_problems(
        &robot,
        &o,
        &problems,
        &fractions,
        &[HessianOption::default()],
        &|| {},
    )
    .unwrap();
    assert!(records.iter().all(|r| r.success()));
    let export = BenchExport::new(&robot, &o, &fractions, &problems).unwrap();
    let blank = |r: &SolveRecord| SolveRecord {
        hessian: "peer".into(),
        verified: false,
        failed_checks: vec!["stale".into()],
        ..r.clone()
    };
    let mut peer: Vec<SolveRecord> = records.iter().map(blank).collect();
    check_records(&robot, &export, &mut peer).unwrap();
    for (a, b) in records.iter().zip(&peer) {
        assert_eq!(a.verified, b.verified);
        assert!(b.failed_checks.is_empty(), "{:?}", b.failed_checks);
    }

    let m = &robot.model;
    let (_, upper) = m.joint_limits();
    let fails = |mut r: SolveRecord, expected: &str| {
        let mut one = [r.clone()];
        check_records(&robot, &export, &mut one).unwrap();
        r = one[0].clone();
        assert!(!r.verified && !r.success(), "{expected}: verified");
        assert!(
            r.failed_checks.iter().any(|c| c.starts_with(expected)),
            "{expected}: {:?}",
            r.failed_checks
        );
    };
    // A joint past its upper limit.
    let mut r = blank(&records[0]);
    let s = r.solution.as_mut().unwrap();
    s.configuration[m.base_repr()] = upper[0] + 0.05;
    fails(r, "joint_limits");
    // The forces of every contact doubled: the weight is no longer balanced.
    let mut r = blank(&records[0]);
    for c in &mut r.solution.as_mut().unwrap().contacts {
        c.forces.iter_mut().for_each(|f| *f *= 2.0);
    }
    fails(r, "equilibrium_force");
    // A sole corner pushed sideways far outside its friction pyramid.
    let mut r = blank(&records[1]);
    r.solution.as_mut().unwrap().contacts[0].forces[0] += 1e3;
    fails(r, "friction_cone");
    // Wrong sizes and a missing solution fail the configuration check, without a panic.
    let mut r = blank(&records[1]);
    r.solution.as_mut().unwrap().contacts[2].forces.pop();
    fails(r, "configuration");
    let mut r = blank(&records[1]);
    r.solution.as_mut().unwrap().configuration.pop();
    fails(r, "configuration");
    let mut r = blank(&records[1]);
    r.solution = None;
    fails(r, "configuration");
    // A problem the export does not have is an error naming the record.
    let mut r = [blank(&records[0])];
    r[0].problem = 7;
    let e = check_records(&robot, &export, &mut r)
        .unwrap_err()
        .to_string();
    assert!(e.contains("record 1") && e.contains("problem 7"), "{e}");
}

/// `bench check-postures` on the CLI: Postura's own records re-check with the same
/// summary, and a bad line is an error naming the file and the line.
#[test]
fn check_postures_cli_rechecks_records_and_names_bad_lines() {
    let bin = env!("CARGO_BIN_EXE_postura");
    let dir = std::env::temp_dir().join(format!("postura_check_postures_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (export, records, checked) = (
        dir.join("export.json"),
        dir.join("records.jsonl"),
        dir.join("checked.jsonl"),
    );
    let path = |p: &std::path::Path| p.to_string_lossy().into_owned();
    let o = std::process::Command::new(bin)
        .args([
            "bench",
            "postures",
            "--robot",
            "builtin:humanoid",
            "--contacts",
            "3",
        ])
        .args([
            "--problems",
            "2",
            "--fractions",
            "0.6",
            "--seed",
            "4",
            "--threads",
            "1",
        ])
        .args([
            "--json",
            "--export",
            &path(&export),
            "--records",
            &path(&records),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let run_summary: serde_json::Value =
        serde_json::from_str(String::from_utf8_lossy(&o.stdout).lines().next().unwrap()).unwrap();
    let o = std::process::Command::new(bin)
        .args(["bench", "check-postures", "--export", &path(&export)])
        .args([
            "--records",
            &path(&records),
            "--out",
            &path(&checked),
            "--json",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let check_summary: serde_json::Value =
        serde_json::from_str(String::from_utf8_lossy(&o.stdout).lines().next().unwrap()).unwrap();
    for key in ["successes", "converged", "problems", "median_time_s"] {
        assert_eq!(run_summary[key], check_summary[key], "{key}");
    }
    assert_eq!(
        std::fs::read_to_string(&checked).unwrap().lines().count(),
        std::fs::read_to_string(&records).unwrap().lines().count()
    );
    std::fs::write(&records, "{\"contacts\": 3}\n").unwrap();
    let o = std::process::Command::new(bin)
        .args(["bench", "check-postures", "--export", &path(&export)])
        .args(["--records", &path(&records)])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(err.contains("records.jsonl: line 1"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}
