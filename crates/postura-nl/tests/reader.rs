//! Reader, automatic differentiation, binary format and error tests.

use postura_nl::{
    parse_nl, read_nl_file, solve_model, write_binary_nl, Evaluator, NlError, NlModel, NlOptions,
    Output,
};
use std::path::PathBuf;

fn fixtures() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures"))
}

fn fixture_names() -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(fixtures())
        .expect("fixtures")
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".nl"))
        .collect();
    v.sort();
    v
}

/// A text .nl file with n variables, free constraints `bodies` and common expressions.
fn nl_text(n: usize, commons: &[&str], bodies: &[&str]) -> String {
    let m = bodies.len();
    let mut s = format!(
        "g3 1 1 0\n {n} {m} 0 0 0\n {m} 0\n 0 0\n {n} 0 0\n 0 0 0 1\n 0 0 0 0 0\n 0 0\n 0 0\n 0 {} 0 0 0\n",
        commons.len()
    );
    for c in commons {
        s.push_str(c);
        s.push('\n');
    }
    for (i, b) in bodies.iter().enumerate() {
        s.push_str(&format!("C{i}\n{b}\n"));
    }
    s.push_str("r\n");
    for _ in 0..m {
        s.push_str("3\n");
    }
    s.push_str("b\n");
    for _ in 0..n {
        s.push_str("3\n");
    }
    s
}

type F = fn(f64, f64) -> f64;

/// Every numeric operator, with its value written directly.
fn operator_cases() -> Vec<(&'static str, F)> {
    vec![
        ("o0\nv0\nv1", |a, b| a + b),
        ("o1\nv0\nv1", |a, b| a - b),
        ("o2\nv0\nv1", |a, b| a * b),
        ("o3\nv0\nv1", |a, b| a / b),
        ("o4\nv1\nv0", |a, b| b % a),
        ("o5\nv0\nv1", |a, b| a.powf(b)),
        ("o5\nv0\nn3", |a, _| a.powi(3)),
        ("o6\nv1\nv0", |a, b| (b - a).max(0.0)),
        ("o11\n3\nv0\nv1\nn0.5", |a, b| a.min(b).min(0.5)),
        ("o12\n2\nv0\nv1", |a, b| a.max(b)),
        ("o13\nv1", |_, b| b.floor()),
        ("o14\nv1", |_, b| b.ceil()),
        ("o15\no1\nv0\nv1", |a, b| (a - b).abs()),
        ("o16\nv0", |a, _| -a),
        ("o35\no22\nv0\nv1\no41\nv0\no46\nv1", |a, b| {
            if a < b {
                a.sin()
            } else {
                b.cos()
            }
        }),
        ("o37\nv0", |a, _| a.tanh()),
        ("o38\nv0", |a, _| a.tan()),
        ("o39\nv0", |a, _| a.sqrt()),
        ("o40\nv0", |a, _| a.sinh()),
        ("o41\nv0", |a, _| a.sin()),
        ("o42\nv0", |a, _| a.log10()),
        ("o43\nv0", |a, _| a.ln()),
        ("o44\nv0", |a, _| a.exp()),
        ("o45\nv0", |a, _| a.cosh()),
        ("o46\nv0", |a, _| a.cos()),
        ("o47\nv0", |a, _| a.atanh()),
        ("o48\nv0\nv1", |a, b| a.atan2(b)),
        ("o49\nv0", |a, _| a.atan()),
        ("o50\nv0", |a, _| a.asinh()),
        ("o51\nv0", |a, _| a.asin()),
        ("o52\no0\nn1\no5\nv0\nn2", |a, _| (1.0 + a * a).acosh()),
        ("o53\nv0", |a, _| a.acos()),
        ("o54\n3\nv0\nv1\no2\nv0\nv1", |a, b| a + b + a * b),
        ("o55\nv1\nv0", |a, b| (b / a).trunc()),
        ("o57\nv0\nn1", |a, _| (a * 10.0).round() / 10.0),
        ("o58\nv0\nn1", |a, _| (a * 10.0).trunc() / 10.0),
        ("o76\nv0\nn2.5", |a, _| a.powf(2.5)),
        ("o77\nv1", |_, b| b * b),
        ("o78\nn2\nv0", |a, _| 2f64.powf(a)),
        // Slopes -1, 0.5, 2 with breakpoints 0.2 and 1 (zero at zero).
        ("o64\n3\nn-1\nn0.2\nn0.5\nn1\nn2\nv0", |a, _| {
            if a < 0.2 {
                -a
            } else if a < 1.0 {
                -0.2 + 0.5 * (a - 0.2)
            } else {
                0.2 + 2.0 * (a - 1.0)
            }
        }),
        ("o35\no21\no28\nv0\nn0\no30\nv1\nn0\nv0\nv1", |a, b| {
            if a >= 0.0 && b != 0.0 {
                a
            } else {
                b
            }
        }),
        ("o35\no20\no34\no23\nv0\nv1\no24\nv0\nv1\nv1\nv0", |a, b| {
            if a >= b {
                b
            } else {
                a
            }
        }),
        // Common expression v2 = x0^2 + 3 x1 (nonlinear part + linear part), used twice.
        ("o44\nv2", |a, b| (a * a + 3.0 * b).exp()),
        ("o2\nv2\nv2", |a, b| (a * a + 3.0 * b).powi(2)),
    ]
}

fn operators_model() -> (NlModel, Vec<F>) {
    let cases = operator_cases();
    let bodies: Vec<&str> = cases.iter().map(|c| c.0).collect();
    let text = nl_text(2, &["V2 1 0\n1 3\no5\nv0\nn2"], &bodies);
    (
        parse_nl(text.as_bytes()).expect("operators file parses"),
        cases.iter().map(|c| c.1).collect(),
    )
}

/// Compares values with the direct formulas and gradients with central differences.
fn check_model(model: &NlModel, points: &[Vec<f64>], formulas: Option<&[F]>) {
    let mut e = Evaluator::new(model);
    let n = model.n_vars();
    let outputs: Vec<Output> = (0..model.objectives.len())
        .map(Output::Objective)
        .chain((0..model.n_cons()).map(Output::Constraint))
        .collect();
    for x in points {
        for (k, o) in outputs.iter().enumerate() {
            e.forward(x);
            let v = e.value(*o);
            if let (Some(f), Output::Constraint(i)) = (formulas, o) {
                let want = f[*i](x[0], x[1]);
                assert!(
                    (v - want).abs() <= 1e-12 * (1.0 + want.abs()),
                    "output {k} at {x:?}: {v} vs {want}"
                );
            }
            let mut g = vec![0.0; n];
            e.gradient(*o, |j, d| g[j] += d);
            for j in 0..n {
                let h = 1e-6 * (1.0 + x[j].abs());
                let mut xp = x.clone();
                xp[j] += h;
                e.forward(&xp);
                let fp = e.value(*o);
                xp[j] -= 2.0 * h;
                e.forward(&xp);
                let fm = e.value(*o);
                let fd = (fp - fm) / (2.0 * h);
                let tol = 1e-6 * (1.0 + fd.abs().max(g[j].abs()));
                assert!(
                    (g[j] - fd).abs() <= tol,
                    "{o:?} d/dx{j} at {x:?}: AD {} vs FD {fd}",
                    g[j]
                );
                if g[j] != 0.0 {
                    assert!(
                        e.support(*o).contains(&j),
                        "{o:?}: x{j} missing from the support"
                    );
                }
            }
        }
    }
}

#[test]
fn every_operator_value_and_gradient() {
    let (model, formulas) = operators_model();
    check_model(
        &model,
        &[vec![0.33, 0.7], vec![0.42, 0.61], vec![0.77, 0.35]],
        Some(&formulas),
    );
}

#[test]
fn common_subexpression_is_one_shared_node() {
    let (model, _) = operators_model();
    let root = model.commons[0].expect("defined");
    let uses = model
        .con_roots
        .iter()
        .flatten()
        .filter(|&&r| {
            let mut hit = false;
            model.nodes[r as usize].for_each_child(|c| hit |= c == root);
            hit
        })
        .count();
    assert_eq!(uses, 2, "both constraints use the same node");
}

/// Pseudo-random points inside the variable bounds (deterministic).
fn points(model: &NlModel, count: usize) -> Vec<Vec<f64>> {
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..count)
        .map(|_| {
            (0..model.n_vars())
                .map(|j| {
                    let (l, u) = (model.var_lower[j].max(-3.0), model.var_upper[j].min(3.0));
                    let (l, u) = if l < u {
                        (l, u)
                    } else {
                        (model.var_lower[j], model.var_lower[j] + 1.0)
                    };
                    l + (u - l) * (0.05 + 0.9 * next())
                })
                .collect()
        })
        .collect()
}

#[test]
fn fixtures_gradients_match_finite_differences() {
    for name in fixture_names() {
        let model = read_nl_file(&fixtures().join(&name)).expect("fixture");
        check_model(&model, &points(&model, 3), None);
    }
}

#[test]
fn binary_format_round_trip() {
    let (ops, _) = operators_model();
    let mut models = vec![ops];
    for name in fixture_names() {
        models.push(read_nl_file(&fixtures().join(&name)).expect("fixture"));
    }
    for m in &models {
        let bin = write_binary_nl(m);
        assert_eq!(bin[0], b'b');
        let back = parse_nl(&bin).expect("binary file parses");
        assert!(back.header.binary);
        assert_eq!(back.x0, m.x0);
        assert_eq!(
            (&back.var_lower, &back.var_upper),
            (&m.var_lower, &m.var_upper)
        );
        assert_eq!(
            (&back.con_lower, &back.con_upper),
            (&m.con_lower, &m.con_upper)
        );
        let (mut e1, mut e2) = (Evaluator::new(m), Evaluator::new(&back));
        for x in points(m, 2) {
            e1.forward(&x);
            e2.forward(&x);
            let same = |a: f64, b: f64| a == b || (a.is_nan() && b.is_nan());
            for i in 0..m.n_cons() {
                let (a, b) = (
                    e1.value(Output::Constraint(i)),
                    e2.value(Output::Constraint(i)),
                );
                assert!(same(a, b), "constraint {i}: {a} vs {b}");
            }
            for k in 0..m.objectives.len() {
                let (a, b) = (
                    e1.value(Output::Objective(k)),
                    e2.value(Output::Objective(k)),
                );
                assert!(same(a, b), "objective {k}: {a} vs {b}");
            }
        }
    }
}

#[test]
fn binary_fixture_solves_like_text() {
    let text = read_nl_file(&fixtures().join("hs071.nl")).unwrap();
    let bin = parse_nl(&write_binary_nl(&text)).unwrap();
    let opts = NlOptions::default();
    let (a, b) = (
        solve_model(&text, &opts).unwrap(),
        solve_model(&bin, &opts).unwrap(),
    );
    assert_eq!(a.solve_result_num, 0);
    assert_eq!(a.x, b.x);
}

#[test]
fn truncated_files_are_reported() {
    let data = std::fs::read(fixtures().join("hs071.nl")).unwrap();
    for cut in [0, 5, 60, data.len() / 2, data.len() - 3] {
        match parse_nl(&data[..cut]) {
            Err(NlError::Truncated { .. }) | Err(NlError::Malformed { .. }) => {}
            other => panic!("cut at {cut}: expected a truncation error, got {other:?}"),
        }
    }
    let bin = write_binary_nl(&parse_nl(&data).unwrap());
    let err = parse_nl(&bin[..bin.len() - 5]).unwrap_err();
    assert!(matches!(err, NlError::Truncated { .. }), "{err}");
    assert!(err.to_string().contains("byte offset"), "{err}");
}

#[test]
fn unsupported_operators_are_named() {
    let text = nl_text(2, &[], &["o74\n2\nv0\nv1"]);
    let err = parse_nl(text.as_bytes()).unwrap_err();
    assert!(matches!(err, NlError::Unsupported { .. }), "{err}");
    assert!(
        err.to_string().contains("alldiff") && err.to_string().contains("line 12"),
        "{err}"
    );
    let err = parse_nl(nl_text(1, &[], &["o99\nv0"]).as_bytes()).unwrap_err();
    assert!(err.to_string().contains("unknown operator o99"), "{err}");
    let err = parse_nl(nl_text(1, &[], &["f0 1\nv0"]).as_bytes()).unwrap_err();
    assert!(err.to_string().contains("imported function"), "{err}");
}

#[test]
fn malformed_files_are_reported() {
    let err = parse_nl(b"hello\n").unwrap_err();
    assert!(err.to_string().contains("not an .nl file"), "{err}");
    // A variable index beyond the model.
    let err = parse_nl(nl_text(2, &[], &["v7"]).as_bytes()).unwrap_err();
    assert!(err.to_string().contains("out of range"), "{err}");
    // A common expression used before its definition.
    let text = nl_text(1, &[], &["v1"]).replace(" 0 0 0 0 0\n", " 0 1 0 0 0\n");
    let err = parse_nl(text.as_bytes()).unwrap_err();
    assert!(err.to_string().contains("before its definition"), "{err}");
    // A header claiming absurd sizes.
    let err = parse_nl(b"g3 1 1 0\n 2000000000 0 1 0 0\n 0 0\n 0 0\n 0 0 0\n 0 0 0 1\n 0 0 0 0 0\n 0 0\n 0 0\n 0 0 0 0 0\n").unwrap_err();
    let msg = err.to_string();
    assert!(msg.contains("too large") && msg.contains("line 2"), "{msg}");
}

#[test]
fn integer_variables_are_refused_unless_relaxed() {
    let data = std::fs::read_to_string(fixtures().join("hs071.nl")).unwrap();
    // Declare the last variable integer (the discrete-variables header line).
    let data = data.replacen(" 0 0 0 0 0 \t# discrete", " 0 1 0 0 0 \t# discrete", 1);
    let model = parse_nl(data.as_bytes()).unwrap();
    let err = solve_model(&model, &NlOptions::default()).unwrap_err();
    assert!(
        matches!(err, NlError::IntegerVariables { count: 1, .. }),
        "{err}"
    );
    assert!(err.to_string().contains("continuous solver"), "{err}");
    let mut opts = NlOptions::default();
    opts.apply(&["relax_integrality=1"]).unwrap();
    assert_eq!(solve_model(&model, &opts).unwrap().solve_result_num, 0);
}

#[test]
fn suffixes_are_skipped_with_a_warning() {
    let data = std::fs::read_to_string(fixtures().join("hs071.nl")).unwrap();
    let data = data.replacen(
        "O0 0",
        "S0 2 sstatus\n0 1\n1 2\nS5 1 priority\n0 1.5\nO0 0",
        1,
    );
    let model = parse_nl(data.as_bytes()).unwrap();
    assert_eq!(model.suffixes.len(), 2);
    assert!(model.warnings.iter().any(|w| w.contains("sstatus")));
}

#[test]
fn sol_file_layout() {
    let model = read_nl_file(&fixtures().join("hs071.nl")).unwrap();
    let sol = solve_model(&model, &NlOptions::default()).unwrap();
    let text = sol.sol_file(&model).to_text();
    let lines: Vec<&str> = text.lines().collect();
    let at = lines
        .iter()
        .position(|l| *l == "Options")
        .expect("Options line");
    assert!(lines[0].starts_with("Postura") && lines[1].is_empty());
    assert_eq!(&lines[at + 1..at + 5], &["3", "1", "1", "0"]);
    assert_eq!(&lines[at + 5..at + 9], &["2", "2", "4", "4"]);
    let values: Vec<f64> = lines[at + 9..at + 15]
        .iter()
        .map(|l| l.parse().unwrap())
        .collect();
    assert_eq!(&values[2..], sol.x.as_slice());
    assert_eq!(lines[at + 15], "objno 0 0");
    // HS71 at its solution: the product constraint (>= 25) is active; AMPL's dual of an
    // active lower bound of a minimization is nonnegative.
    assert!(values[0] >= 0.0 || values[1] >= 0.0);
}

#[test]
fn options_parse() {
    let mut o = NlOptions::default();
    o.apply(&["max_iter=7", "tol=1e-9", "hessian=sr1"]).unwrap();
    o.apply_str("outlev 1  dual_tol=1e-5").unwrap();
    assert_eq!(o.settings.max_iterations, 7);
    assert_eq!(o.settings.primal_tolerance, 1e-9);
    assert_eq!(o.settings.dual_tolerance, 1e-5);
    assert_eq!(o.outlev, 1);
    assert!(o.apply(&["nonsense=1"]).is_err());
    assert!(o.apply(&["tol=-1"]).is_err());
    // Valid one by one, inconsistent together: reported before solving, naming the radii.
    let model = read_nl_file(&fixtures().join("hs038.nl")).unwrap();
    let mut o = NlOptions::default();
    o.apply(&["rho_max=0.5"]).unwrap();
    let err = solve_model(&model, &o)
        .expect_err("rho_init above rho_max")
        .to_string();
    assert!(
        err.contains("rho_max") && err.contains("rho_initial"),
        "{err}"
    );
}

#[test]
fn maximization_and_iteration_limit() {
    // max -(x0-1)^2 - (x1-2)^2: solution (1, 2), objective 0.
    let text =
        "g3 1 1 0\n 2 0 1 0 0\n 0 1\n 0 0\n 0 2 0\n 0 0 0 1\n 0 0 0 0 0\n 0 2\n 0 0\n 0 0 0 0 0\n\
                O0 1\no16\no0\no5\no0\nv0\nn-1\nn2\no5\no0\nv1\nn-2\nn2\nb\n3\n3\n";
    let model = parse_nl(text.as_bytes()).unwrap();
    let sol = solve_model(&model, &NlOptions::default()).unwrap();
    assert_eq!(sol.solve_result_num, 0);
    assert!(
        (sol.x[0] - 1.0).abs() < 1e-6 && (sol.x[1] - 2.0).abs() < 1e-6,
        "{:?}",
        sol.x
    );
    let model = read_nl_file(&fixtures().join("hs038.nl")).unwrap();
    let mut o = NlOptions::default();
    o.apply(&["max_iter=3"]).unwrap();
    let sol = solve_model(&model, &o).unwrap();
    assert!(
        (400..500).contains(&sol.solve_result_num),
        "{}",
        sol.message
    );
}
