//! Hock–Schittkowski problems written by Pyomo (tests/fixtures/make_fixtures.py), solved
//! through the `.nl` reader, the AD evaluator and the SQP solver, and checked against
//! the published optimal objective values (Hock & Schittkowski 1981).

use postura_nl::{read_nl_file, solve_model, NlOptions};
use std::path::PathBuf;

fn fixtures() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures"))
}

/// Problems the solver does not solve yet, with the reason (reported to the solver's
/// owner). The test fails if one of them starts passing, so that it leaves this list.
const KNOWN_SOLVER_ISSUES: &[(&str, &str)] = &[];

struct Case {
    name: String,
    fstar: f64,
    expect: String,
}

fn reference() -> Vec<Case> {
    let text =
        std::fs::read_to_string(fixtures().join("hs_reference.tsv")).expect("hs_reference.tsv");
    text.lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .map(|l| {
            let f: Vec<&str> = l.split('\t').collect();
            Case {
                name: f[0].to_string(),
                fstar: f[3].parse().expect("f_star"),
                expect: f[4].to_string(),
            }
        })
        .collect()
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-6 * (1.0 + b.abs())
}

#[test]
fn hock_schittkowski_suite() {
    let cases = reference();
    assert!(cases.len() >= 30, "at least 30 problems");
    let opts = NlOptions::default();
    let mut failures = Vec::new();
    let mut unexpected_passes = Vec::new();
    let (mut at_published, mut at_kkt) = (0, 0);
    let mut iterations = Vec::new();
    println!(
        "{:8} {:>4} {:>20} {:>20}  result",
        "problem", "iter", "objective", "published"
    );
    for c in &cases {
        let model =
            read_nl_file(&fixtures().join(format!("{}.nl", c.name))).expect("fixture reads");
        let sol = solve_model(&model, &opts).expect("problem sets up");
        let solved = sol.solve_result_num < 100;
        let published = solved && close(sol.objective, c.fstar);
        let ok = match c.expect.as_str() {
            "opt" => published,
            "le" => solved && sol.objective <= c.fstar + 1e-6 * (1.0 + c.fstar.abs()),
            e => {
                let local: f64 = e
                    .strip_prefix("local=")
                    .expect("expect column")
                    .parse()
                    .expect("local value");
                published || (solved && close(sol.objective, local))
            }
        };
        at_published += usize::from(published);
        if ok {
            at_kkt += 1;
            iterations.push(sol.iterations);
        }
        let verdict = match (ok, published) {
            (true, true) => "published optimum".to_string(),
            (true, false) => format!("accepted ({})", c.expect),
            (false, _) => format!("FAILED: {} ({})", sol.status, sol.solve_result_num),
        };
        println!(
            "{:8} {:>4} {:>20.10e} {:>20.10e}  {verdict}",
            c.name, sol.iterations, sol.objective, c.fstar
        );
        let known = KNOWN_SOLVER_ISSUES.iter().any(|(n, _)| *n == c.name);
        match (ok, known) {
            (false, false) => failures.push(format!(
                "{}: {} f={} (published {})",
                c.name, sol.status, sol.objective, c.fstar
            )),
            (true, true) => unexpected_passes.push(c.name.clone()),
            _ => {}
        }
    }
    iterations.sort_unstable();
    let median = iterations.get(iterations.len() / 2).copied().unwrap_or(0);
    println!(
        "{} problems: published optimum {at_published}, published optimum or documented local minimum {at_kkt} \
         ({:.1}%), median iterations over those {median}",
        cases.len(),
        100.0 * at_kkt as f64 / cases.len() as f64
    );
    for (n, why) in KNOWN_SOLVER_ISSUES {
        println!("known solver issue: {n}: {why}");
    }
    assert!(failures.is_empty(), "failures:\n{}", failures.join("\n"));
    assert!(
        unexpected_passes.is_empty(),
        "now solved, remove from KNOWN_SOLVER_ISSUES: {unexpected_passes:?}"
    );
}
