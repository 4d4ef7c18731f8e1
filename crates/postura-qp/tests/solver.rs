//! Tests of the dual active-set solver: cross-checks against Clarabel, degenerate cases,
//! warm starts, infeasibility diagnosis and input errors.

mod common;

use clarabel::solver::SolverStatus;
use common::{clarabel_solve, kkt_residual, random_qp, random_sparse_qp, OwnedQp};
use nalgebra::{DMatrix, DVector};
use postura_qp::{ActiveBound, Hessian, QpError, QpProblem, QpSettings, QpSolver, QpStatus};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const INF: f64 = f64::INFINITY;

fn solve(qp: &OwnedQp) -> postura_qp::QpSolution {
    let mut s = QpSolver::new(QpSettings::default());
    s.solve(&qp.problem(), None).expect("valid problem").clone()
}

fn assert_matches_clarabel(qp: &OwnedQp, what: &str) {
    let sol = solve(qp);
    assert_eq!(sol.status, QpStatus::Optimal, "{what}");
    let kkt = kkt_residual(qp, &sol);
    assert!(kkt <= 1e-8, "{what}: KKT residual {kkt:e}");
    let (cst, cz, cobj) = clarabel_solve(qp);
    assert!(
        matches!(cst, SolverStatus::Solved | SolverStatus::AlmostSolved),
        "{what}: clarabel {cst:?}"
    );
    let f = qp.objective(&sol.z);
    assert!(
        (f - sol.objective).abs() <= 1e-9 * (1.0 + f.abs()),
        "{what}: reported objective"
    );
    assert!(
        (f - cobj).abs() <= 1e-8 * (1.0 + f.abs()),
        "{what}: objective {f} vs clarabel {cobj}"
    );
    // Strictly convex: the minimizer is unique, so the points agree too (Clarabel's accuracy).
    let dz = sol
        .z
        .iter()
        .zip(&cz)
        .fold(0.0f64, |a, (x, y)| a.max((x - y).abs()));
    assert!(dz <= 1e-5, "{what}: |z - z_clarabel| = {dz:e}");
}

#[test]
fn random_feasible_qps_match_clarabel() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for (k, &(n, m, tight)) in [
        (2, 3, 0),
        (5, 8, 1),
        (10, 25, 0),
        (20, 40, 2),
        (30, 60, 0),
        (15, 5, 3),
        (8, 30, 0),
    ]
    .iter()
    .enumerate()
    {
        for rep in 0..3 {
            let qp = random_qp(&mut rng, n, m, tight);
            assert_matches_clarabel(&qp, &format!("case {k} rep {rep} ({n}x{m})"));
        }
    }
}

#[test]
fn sparse_rows_match_clarabel_warm_start_and_diagnosis() {
    // Densities below the sparse-storage threshold: 1–4 non-zeros in rows of 10–60.
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for (n, m, per_row) in [(10, 30, 1), (20, 60, 3), (40, 120, 4), (60, 200, 5)] {
        for rep in 0..3 {
            let qp = random_sparse_qp(&mut rng, n, m, per_row);
            let what = format!("sparse {n}x{m} ({per_row}/row) rep {rep}");
            assert_matches_clarabel(&qp, &what);
            // A warm start from the solution's own active set reproduces it.
            let mut s = QpSolver::default();
            let sol = s.solve(&qp.problem(), None).unwrap().clone();
            let warm = s
                .solve(&qp.problem(), Some(&sol.active_set))
                .unwrap()
                .clone();
            assert_eq!(warm.status, QpStatus::Optimal, "{what}");
            let dz = warm
                .z
                .iter()
                .zip(&sol.z)
                .fold(0.0f64, |a, (x, y)| a.max((x - y).abs()));
            assert!(dz < 1e-9, "{what}: warm start moved the solution by {dz:e}");
            assert!(warm.iterations <= sol.iterations, "{what}");
        }
        // Infeasible: one sparse row pushed out of reach of the box |z| ≤ 1.
        let mut qp = random_sparse_qp(&mut rng, n, m, per_row);
        let reach: f64 = (0..n).map(|j| qp.a[(0, j)].abs()).sum();
        if reach == 0.0 {
            continue;
        }
        qp.l[0] = reach + 0.5;
        qp.u[0] = INF;
        let sol = solve(&qp);
        assert_eq!(sol.status, QpStatus::Infeasible, "{n}x{m}");
        let inf = sol.infeasibility.as_ref().unwrap();
        assert!(inf.lower.contains(&0), "{n}x{m}: {inf:?}");
        let mut relaxed = qp.clone();
        for &i in &inf.lower {
            relaxed.l[i] = -INF;
        }
        for &i in &inf.upper {
            relaxed.u[i] = INF;
        }
        assert_eq!(solve(&relaxed).status, QpStatus::Optimal, "{n}x{m}");
    }
}

#[test]
fn factor_input_gives_same_solution() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let qp = random_qp(&mut rng, 12, 20, 1);
    let reference = solve(&qp);
    // Cholesky factor L (H = L Lᵀ) and a non-triangular factor L Q (Q orthogonal).
    let l = qp.h.clone().cholesky().expect("spd").l();
    let q = DMatrix::from_fn(12, 12, |_, _| rng.gen_range(-1.0..1.0))
        .qr()
        .q();
    for f in [l.clone(), &l * &q] {
        let mut p = qp.problem();
        p.hessian = Hessian::Factor(f.as_view());
        let mut s = QpSolver::new(QpSettings::default());
        let sol = s.solve(&p, None).unwrap();
        assert_eq!(sol.status, QpStatus::Optimal);
        let dz = sol
            .z
            .iter()
            .zip(&reference.z)
            .fold(0.0f64, |a, (x, y)| a.max((x - y).abs()));
        assert!(dz < 1e-9, "dz = {dz:e}");
        assert!(
            (sol.objective - reference.objective).abs() < 1e-9 * (1.0 + reference.objective.abs())
        );
        assert_eq!(sol.active_set, reference.active_set);
    }
}

#[test]
fn inverse_factor_input_gives_the_same_solutions_and_diagnoses() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let qr = |rng: &mut ChaCha8Rng, n: usize| {
        DMatrix::from_fn(n, n, |_, _| rng.gen_range(-1.0..1.0))
            .qr()
            .q()
    };
    // Feasible problems, dense and sparse, with J = L⁻ᵀ and with J = L⁻ᵀ Q (any factor).
    let mut cases = vec![
        random_qp(&mut rng, 12, 20, 1),
        random_sparse_qp(&mut rng, 15, 30, 3),
    ];
    // An infeasible one: rows 0 and 2 cannot be met within the bounds.
    cases.push(rows_against_bounds_qp());
    for (c, qp) in cases.iter().enumerate() {
        let reference = solve(qp);
        let n = qp.n();
        let l = qp.h.clone().cholesky().expect("spd").l();
        let lit = l.transpose().try_inverse().expect("invertible");
        for j in [lit.clone(), &lit * qr(&mut rng, n)] {
            let mut p = qp.problem();
            p.hessian = Hessian::InverseFactor {
                h: qp.h.as_view(),
                j: j.as_view(),
            };
            let mut s = QpSolver::new(QpSettings::default());
            let sol = s.solve(&p, None).unwrap();
            assert_eq!(sol.status, reference.status, "case {c}");
            let dz = sol
                .z
                .iter()
                .zip(&reference.z)
                .fold(0.0f64, |a, (x, y)| a.max((x - y).abs()));
            assert!(dz < 1e-9, "case {c}: dz = {dz:e}");
            let tol = 1e-9 * (1.0 + reference.objective.abs());
            assert!(
                (sol.objective - reference.objective).abs() < tol,
                "case {c}"
            );
            assert_eq!(sol.active_set, reference.active_set, "case {c}");
            match (&sol.infeasibility, &reference.infeasibility) {
                (Some(a), Some(b)) => {
                    assert_eq!((&a.lower, &a.upper), (&b.lower, &b.upper), "case {c}");
                }
                (None, None) => {}
                _ => panic!("case {c}: diagnosis differs"),
            }
        }
    }
    // Errors name the inverse factor.
    let qp = &cases[0];
    let mut bad = DMatrix::<f64>::identity(12, 12);
    bad[(3, 4)] = f64::NAN;
    let mut p = qp.problem();
    p.hessian = Hessian::InverseFactor {
        h: qp.h.as_view(),
        j: bad.as_view(),
    };
    let mut s = QpSolver::new(QpSettings::default());
    let err = s.solve(&p, None).map(|_| ()).unwrap_err();
    assert!(
        matches!(
            err,
            QpError::NotFiniteEntry {
                what: "inverse hessian factor",
                row: 3,
                col: 4
            }
        ),
        "{err:?}"
    );
    let small = DMatrix::<f64>::identity(11, 11);
    p.hessian = Hessian::InverseFactor {
        h: qp.h.as_view(),
        j: small.as_view(),
    };
    let err = s.solve(&p, None).map(|_| ()).unwrap_err();
    assert!(
        matches!(
            err,
            QpError::BadSize {
                what: "inverse hessian factor rows",
                ..
            }
        ),
        "{err:?}"
    );
}

/// The pattern of each column's non-zero rows as maximal ranges (a pattern that is exact).
fn pattern_of(a: &DMatrix<f64>) -> (Vec<usize>, Vec<(usize, usize)>) {
    let mut ptr = vec![0];
    let mut ranges = Vec::new();
    for j in 0..a.ncols() {
        let mut i = 0;
        while i < a.nrows() {
            if a[(i, j)] != 0.0 {
                let lo = i;
                while i < a.nrows() && a[(i, j)] != 0.0 {
                    i += 1;
                }
                ranges.push((lo, i));
            } else {
                i += 1;
            }
        }
        ptr.push(ranges.len());
    }
    (ptr, ranges)
}

#[test]
fn a_column_pattern_reads_only_its_entries_and_gives_the_same_solutions() {
    use postura_qp::ColumnPattern;
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    // Sparse (compressed rows) and dense storage inside the solver.
    for qp in [
        random_sparse_qp(&mut rng, 15, 40, 3),
        random_qp(&mut rng, 10, 16, 1),
    ] {
        let reference = solve(&qp);
        let (ptr, ranges) = pattern_of(&qp.a);
        // Entries outside the pattern are never read: garbage there changes nothing.
        let mut dirty = qp.a.clone();
        for j in 0..dirty.ncols() {
            for i in 0..dirty.nrows() {
                if dirty[(i, j)] == 0.0 {
                    dirty[(i, j)] = f64::NAN;
                }
            }
        }
        let mut p = qp.problem();
        p.a = dirty.as_view();
        p.a_pattern = Some(ColumnPattern {
            ptr: &ptr,
            ranges: &ranges,
        });
        let mut s = QpSolver::new(QpSettings::default());
        let sol = s.solve(&p, None).unwrap();
        assert_eq!(sol.status, reference.status);
        assert_eq!(sol.z, reference.z);
        assert_eq!(sol.active_set, reference.active_set);
        // A pattern wider than the non-zeros (whole columns) gives the same too.
        let m = qp.m();
        let full_ptr: Vec<usize> = (0..=qp.n()).collect();
        let full = vec![(0, m); qp.n()];
        let mut p = qp.problem();
        p.a_pattern = Some(ColumnPattern {
            ptr: &full_ptr,
            ranges: &full,
        });
        assert_eq!(s.solve(&p, None).unwrap().z, reference.z);
    }
    // Malformed patterns are errors naming the column.
    let qp = random_qp(&mut rng, 4, 5, 1);
    // (pointers, ranges, column named in the error; None: a size error)
    type Case = (Vec<usize>, Vec<(usize, usize)>, Option<usize>);
    let cases: Vec<Case> = vec![
        (vec![0, 1, 2, 3], vec![(0, 5); 3], None), // 3 + 1 pointers for 4 columns
        (
            vec![0, 1, 2, 3, 4],
            vec![(0, 5), (0, 6), (0, 5), (0, 5)],
            Some(1),
        ), // beyond m
        (
            vec![0, 1, 3, 4, 5],
            vec![(0, 5), (2, 4), (1, 3), (0, 5), (0, 5)],
            Some(1),
        ), // overlap
        (
            vec![0, 1, 2, 3, 4],
            vec![(0, 5), (3, 3), (0, 5), (0, 5)],
            Some(1),
        ), // empty
    ];
    for (ptr, ranges, column) in cases {
        let mut p = qp.problem();
        p.a_pattern = Some(ColumnPattern {
            ptr: &ptr,
            ranges: &ranges,
        });
        let err = QpSolver::new(QpSettings::default())
            .solve(&p, None)
            .map(|_| ())
            .unwrap_err();
        match column {
            None => assert!(matches!(err, QpError::BadSize { .. }), "{err:?}"),
            Some(c) => assert!(
                matches!(err, QpError::BadPattern { column, .. } if column == c),
                "{err:?}"
            ),
        }
    }
}

/// One solver reused over a sequence in which the Hessian repeats (as after a rejected
/// SQP step: same matrix, other bounds), changes, changes form or comes back: every solve
/// must equal a fresh solver's (the factorization cache must never serve a stale factor).
#[test]
fn reused_solver_matches_fresh_solves_when_the_hessian_repeats_or_changes() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let a = random_qp(&mut rng, 10, 16, 0);
    let mut b = random_qp(&mut rng, 10, 16, 0);
    // Same Hessian as `a`, other gradient and tighter box: only the matrix repeats.
    let mut a_box = a.clone();
    a_box.g.iter_mut().for_each(|v| *v *= -0.5);
    a_box.zl.iter_mut().for_each(|v| *v *= 0.5);
    a_box.zu.iter_mut().for_each(|v| *v *= 0.5);
    // A Hessian differing from `a`'s in one entry pair only.
    let mut a_near = a.clone();
    a_near.h[(3, 4)] += 1e-3;
    a_near.h[(4, 3)] += 1e-3;
    b.h[(0, 0)] += 1.0;
    let la = a.h.clone().cholesky().expect("spd").l();
    let sequence: Vec<(&OwnedQp, bool)> = vec![
        (&a, false),
        (&a_box, false),
        (&a, false),
        (&a_near, false),
        (&a, false),
        (&a, true),
        (&a_box, true),
        (&a, false),
        (&b, false),
        (&a_box, false),
    ];
    let mut reused = QpSolver::new(QpSettings::default());
    for (k, (qp, as_factor)) in sequence.into_iter().enumerate() {
        let mut p = qp.problem();
        if as_factor {
            p.hessian = Hessian::Factor(la.as_view());
        }
        let got = reused.solve(&p, None).expect("valid").clone();
        let want = QpSolver::new(QpSettings::default())
            .solve(&p, None)
            .expect("valid")
            .clone();
        assert_eq!(got.status, want.status, "solve {k}");
        assert_eq!(got.z, want.z, "solve {k}: z");
        assert_eq!(got.row_multipliers, want.row_multipliers, "solve {k}");
        assert_eq!(got.active_set, want.active_set, "solve {k}");
        assert_eq!(got.objective, want.objective, "solve {k}");
    }
}

#[test]
fn multiplier_signs_follow_the_documented_convention() {
    // min ½‖z‖² − 3 z0 + 3 z1  s.t.  z0 ≤ 1 (row, upper), z1 ≥ −1 (row, lower), |z| ≤ 10.
    let qp = OwnedQp {
        h: DMatrix::identity(2, 2),
        g: vec![-3.0, 3.0],
        a: DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 1.0]),
        l: vec![-INF, -1.0],
        u: vec![1.0, INF],
        zl: vec![-10.0; 2],
        zu: vec![10.0; 2],
    };
    let sol = solve(&qp);
    assert_eq!(sol.status, QpStatus::Optimal);
    assert!((sol.z[0] - 1.0).abs() < 1e-12 && (sol.z[1] + 1.0).abs() < 1e-12);
    // H z + g + Aᵀλ = 0: λ0 = 3 − 1 = 2 ≥ 0 (upper active), λ1 = −(3 − 1) = −2 ≤ 0 (lower active).
    assert!((sol.row_multipliers[0] - 2.0).abs() < 1e-12);
    assert!((sol.row_multipliers[1] + 2.0).abs() < 1e-12);
    assert_eq!(
        sol.active_set.rows,
        vec![ActiveBound::Upper, ActiveBound::Lower]
    );
    // Same with simple bounds instead of rows.
    let qp2 = OwnedQp {
        a: DMatrix::zeros(0, 2),
        l: vec![],
        u: vec![],
        zl: vec![-10.0, -1.0],
        zu: vec![1.0, 10.0],
        ..qp
    };
    let sol = solve(&qp2);
    assert!((sol.bound_multipliers[0] - 2.0).abs() < 1e-12);
    assert!((sol.bound_multipliers[1] + 2.0).abs() < 1e-12);
    assert_eq!(
        sol.active_set.bounds,
        vec![ActiveBound::Upper, ActiveBound::Lower]
    );
}

#[test]
fn no_constraints_and_bounds_only_and_equality_only() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let base = random_qp(&mut rng, 9, 12, 0);
    // No constraints at all: z = −H⁻¹ g.
    let free = OwnedQp {
        a: DMatrix::zeros(0, 9),
        l: vec![],
        u: vec![],
        zl: vec![-INF; 9],
        zu: vec![INF; 9],
        ..base.clone()
    };
    let sol = solve(&free);
    assert_eq!(sol.status, QpStatus::Optimal);
    let expected = base
        .h
        .clone()
        .cholesky()
        .unwrap()
        .solve(&DVector::from_column_slice(&base.g));
    for j in 0..9 {
        assert!((sol.z[j] + expected[j]).abs() < 1e-10);
    }
    assert_eq!(sol.iterations, 0);
    // Bounds only.
    let bounds_only = OwnedQp {
        zl: vec![-0.3; 9],
        zu: vec![0.3; 9],
        ..free.clone()
    };
    assert_matches_clarabel(&bounds_only, "bounds only");
    // Equalities only (rows with l = u, no bounds).
    let mut eq_only = OwnedQp {
        a: base.a.rows(0, 4).into_owned(),
        l: vec![0.1, -0.2, 0.3, 0.0],
        zl: vec![-INF; 9],
        zu: vec![INF; 9],
        ..base.clone()
    };
    eq_only.u = eq_only.l.clone();
    assert_matches_clarabel(&eq_only, "equalities only");
    let sol = solve(&eq_only);
    assert!(sol
        .active_set
        .rows
        .iter()
        .all(|s| *s == ActiveBound::Equality));
}

#[test]
fn tight_bounds_fix_variables() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let mut qp = random_qp(&mut rng, 10, 15, 4);
    // Every variable fixed: the solution is the fixed point.
    assert_matches_clarabel(&qp, "four tight bounds");
    let sol = solve(&qp);
    for j in 0..4 {
        assert_eq!(sol.active_set.bounds[j], ActiveBound::Equality);
        assert!((sol.z[j] - qp.zl[j]).abs() < 1e-12);
    }
    let z0 = solve(&qp).z;
    qp.zl = z0.clone();
    qp.zu = z0.clone();
    let sol = solve(&qp);
    assert_eq!(sol.status, QpStatus::Optimal);
    assert!(kkt_residual(&qp, &sol) < 1e-8);
}

#[test]
fn duplicated_and_dependent_rows() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for rep in 0..4 {
        let qp0 = random_qp(&mut rng, 8, 10, 0);
        // Duplicate every row (same bounds), add a sum of two rows with the summed bounds,
        // and a row that is a duplicate with a looser bound.
        let (n, m) = (8, 10);
        let mut a = DMatrix::zeros(2 * m + 2, n);
        let mut l = vec![];
        let mut u = vec![];
        for i in 0..m {
            a.set_row(2 * i, &qp0.a.row(i));
            a.set_row(2 * i + 1, &qp0.a.row(i));
            l.extend([qp0.l[i], qp0.l[i]]);
            u.extend([qp0.u[i], qp0.u[i]]);
        }
        let sum = qp0.a.row(0) + qp0.a.row(1);
        a.set_row(2 * m, &sum);
        l.push(qp0.l[0] + qp0.l[1]);
        u.push(qp0.u[0] + qp0.u[1]);
        a.set_row(2 * m + 1, &qp0.a.row(2));
        l.push(qp0.l[2] - 0.1);
        u.push(qp0.u[2] + 0.1);
        let qp = OwnedQp {
            a,
            l,
            u,
            ..qp0.clone()
        };
        assert_matches_clarabel(&qp, &format!("duplicated rows {rep}"));
        let s1 = solve(&qp);
        let s0 = solve(&qp0);
        assert!((s1.objective - s0.objective).abs() < 1e-9 * (1.0 + s0.objective.abs()));
    }
}

#[test]
fn degenerate_vertex_with_more_active_constraints_than_variables() {
    // z ∈ R², pulled towards (5, 5); rows z0 ≤ 1, z1 ≤ 1, z0 + z1 ≤ 2, 2 z0 + z1 ≤ 3
    // all active at (1, 1); bounds z ≤ 1 active too.
    let qp = OwnedQp {
        h: DMatrix::identity(2, 2),
        g: vec![-5.0, -5.0],
        a: DMatrix::from_row_slice(4, 2, &[1.0, 0.0, 0.0, 1.0, 1.0, 1.0, 2.0, 1.0]),
        l: vec![-INF; 4],
        u: vec![1.0, 1.0, 2.0, 3.0],
        zl: vec![-2.0; 2],
        zu: vec![1.0; 2],
    };
    assert_matches_clarabel(&qp, "degenerate vertex");
    let sol = solve(&qp);
    assert!((sol.z[0] - 1.0).abs() < 1e-12 && (sol.z[1] - 1.0).abs() < 1e-12);
    // The working set stays linearly independent: at most n = 2 of the 6 active constraints.
    let working = sol
        .active_set
        .rows
        .iter()
        .filter(|s| **s != ActiveBound::Inactive)
        .count()
        + sol
            .active_set
            .bounds
            .iter()
            .filter(|s| **s != ActiveBound::Inactive)
            .count();
    assert!((1..=2).contains(&working), "{working}");
}

#[test]
fn consistent_redundant_equalities_are_accepted() {
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let qp0 = random_qp(&mut rng, 6, 0, 0);
    let r0: Vec<f64> = (0..6).map(|_| rng.gen_range(-1.0..1.0)).collect();
    let r1: Vec<f64> = (0..6).map(|_| rng.gen_range(-1.0..1.0)).collect();
    let r2: Vec<f64> = r0.iter().zip(&r1).map(|(a, b)| 2.0 * a - b).collect();
    let mut a = DMatrix::zeros(4, 6);
    for (i, r) in [&r0, &r1, &r2, &r0].iter().enumerate() {
        a.set_row(i, &nalgebra::RowDVector::from_row_slice(r));
    }
    let b = [0.2, -0.1, 0.5, 0.2];
    let qp = OwnedQp {
        a,
        l: b.to_vec(),
        u: b.to_vec(),
        ..qp0
    };
    assert_matches_clarabel(&qp, "redundant equalities");
    // Make the third one inconsistent: infeasible.
    let mut bad = qp.clone();
    bad.l[2] = 0.9;
    bad.u[2] = 0.9;
    let sol = solve(&bad);
    assert_eq!(sol.status, QpStatus::Infeasible);
    let inf = sol.infeasibility.as_ref().unwrap();
    assert!(!inf.lower.is_empty() || !inf.upper.is_empty());
}

/// Bounds |z| ≤ 1 held hard. Row 0: z0 ≥ 2 (lower cannot be met). Row 1: z0 + z1 ≤ 5 (fine).
/// Row 2: z1 ≤ −3 (upper cannot be met). Row 3: −10 ≤ z0 − z1 ≤ 10 (fine).
fn rows_against_bounds_qp() -> OwnedQp {
    OwnedQp {
        h: DMatrix::from_row_slice(2, 2, &[2.0, 0.5, 0.5, 1.0]),
        g: vec![0.3, -0.2],
        a: DMatrix::from_row_slice(4, 2, &[1.0, 0.0, 1.0, 1.0, 0.0, 1.0, 1.0, -1.0]),
        l: vec![2.0, -INF, -INF, -10.0],
        u: vec![INF, 5.0, -3.0, 10.0],
        zl: vec![-1.0; 2],
        zu: vec![1.0; 2],
    }
}

#[test]
fn infeasible_rows_against_bounds_are_diagnosed() {
    let qp = rows_against_bounds_qp();
    let sol = solve(&qp);
    assert_eq!(sol.status, QpStatus::Infeasible);
    let inf = sol.infeasibility.as_ref().expect("diagnosis");
    assert_eq!(inf.lower, vec![0]);
    assert_eq!(inf.upper, vec![2]);
    assert_eq!(inf.feasible, vec![1, 3]);
    // The elastic point is the ℓ₁ minimizer (1, −1), inside the hard bounds.
    assert!((inf.z[0] - 1.0).abs() < 1e-6 && (inf.z[1] + 1.0).abs() < 1e-6);
    assert_eq!(sol.z, inf.z);
}

#[test]
fn conflicting_rows_are_both_reported() {
    // z0 ≥ 0.5 and z0 ≤ −0.5 conflict (each alone is feasible). The ℓ₁ violation 1 can be
    // split in any way; the regularization of the elastic problem (towards z = 0, documented)
    // makes the split even, so both rows are reported. Row 2 (z1 ≤ 0.2) is feasible.
    let qp = OwnedQp {
        h: DMatrix::identity(2, 2),
        g: vec![0.0, -1.0],
        a: DMatrix::from_row_slice(3, 2, &[1.0, 0.0, 1.0, 0.0, 0.0, 1.0]),
        l: vec![0.5, -INF, -INF],
        u: vec![INF, -0.5, 0.2],
        zl: vec![-1.0; 2],
        zu: vec![1.0; 2],
    };
    let sol = solve(&qp);
    assert_eq!(sol.status, QpStatus::Infeasible);
    let inf = sol.infeasibility.as_ref().unwrap();
    assert_eq!(inf.lower, vec![0]);
    assert_eq!(inf.upper, vec![1]);
    assert_eq!(inf.feasible, vec![2]);
    assert!(inf.z[0].abs() < 1e-4);
    // The diagnosis is actionable (paper eq. 20–21): dropping the bounds of I_l / I_u makes
    // the QP feasible.
    let mut relaxed = qp.clone();
    for &i in &inf.lower {
        relaxed.l[i] = -INF;
    }
    for &i in &inf.upper {
        relaxed.u[i] = INF;
    }
    assert_eq!(solve(&relaxed).status, QpStatus::Optimal);
}

#[test]
fn random_infeasible_qps_have_a_consistent_diagnosis() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut infeasible = 0;
    for rep in 0..12 {
        let mut qp = random_qp(&mut rng, 10, 20, 0);
        // Push a few rows out of reach of the box |z| ≤ 1.
        for i in 0..3 {
            let reach: f64 = (0..10).map(|j| qp.a[(i, j)].abs()).sum();
            if rep % 2 == 0 {
                qp.l[i] = reach + 0.5;
                qp.u[i] = INF;
            } else {
                qp.u[i] = -reach - 0.5;
                qp.l[i] = -INF;
            }
        }
        let sol = solve(&qp);
        assert_eq!(sol.status, QpStatus::Infeasible, "rep {rep}");
        infeasible += 1;
        let inf = sol.infeasibility.as_ref().unwrap();
        for i in 0..3 {
            if rep % 2 == 0 {
                assert!(
                    inf.lower.contains(&i),
                    "rep {rep}: row {i} not in I_l: {inf:?}"
                );
            } else {
                assert!(
                    inf.upper.contains(&i),
                    "rep {rep}: row {i} not in I_u: {inf:?}"
                );
            }
        }
        // Partition of the rows.
        let mut all: Vec<usize> = inf
            .lower
            .iter()
            .chain(&inf.upper)
            .chain(&inf.feasible)
            .copied()
            .collect();
        all.sort_unstable();
        assert_eq!(all, (0..20).collect::<Vec<_>>());
        // Bounds held hard at the elastic point.
        assert!(inf.z.iter().all(|v| v.abs() <= 1.0 + 1e-12));
        // Relaxing I_l / I_u gives a feasible QP.
        let mut relaxed = qp.clone();
        for &i in &inf.lower {
            relaxed.l[i] = -INF;
        }
        for &i in &inf.upper {
            relaxed.u[i] = INF;
        }
        assert_eq!(solve(&relaxed).status, QpStatus::Optimal, "rep {rep}");
    }
    assert_eq!(infeasible, 12);
}

#[test]
fn lazy_and_full_elastic_phases_both_give_valid_diagnoses() {
    // Both settings must return a partition whose F rows are jointly feasible (relaxing
    // I_l / I_u makes the QP feasible) and that names the rows pushed out of reach.
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    for rep in 0..10 {
        let (n, m) = (12 + rep, 30 + 3 * rep);
        let mut qp = if rep % 2 == 0 {
            random_qp(&mut rng, n, m, 1)
        } else {
            random_sparse_qp(&mut rng, n, m, 3)
        };
        let reach: f64 = (0..n).map(|j| qp.a[(1, j)].abs()).sum();
        qp.u[1] = -reach - 0.25;
        qp.l[1] = -INF;
        for lazy in [true, false] {
            let mut s = QpSolver::new(QpSettings {
                lazy_elastic: lazy,
                ..QpSettings::default()
            });
            let sol = s.solve(&qp.problem(), None).unwrap().clone();
            assert_eq!(sol.status, QpStatus::Infeasible, "rep {rep} lazy {lazy}");
            let inf = sol.infeasibility.as_ref().unwrap();
            assert!(inf.upper.contains(&1), "rep {rep} lazy {lazy}: {inf:?}");
            assert_eq!(inf.lower.len() + inf.upper.len() + inf.feasible.len(), m);
            let mut relaxed = qp.clone();
            for &i in &inf.lower {
                relaxed.l[i] = -INF;
            }
            for &i in &inf.upper {
                relaxed.u[i] = INF;
            }
            assert_eq!(
                solve(&relaxed).status,
                QpStatus::Optimal,
                "rep {rep} lazy {lazy}"
            );
            // The elastic point holds the F rows (within the tolerance) and the bounds.
            let az = &qp.a * DVector::from_column_slice(&inf.z);
            for &i in &inf.feasible {
                assert!(
                    az[i] >= qp.l[i] - 1e-6 && az[i] <= qp.u[i] + 1e-6,
                    "rep {rep} lazy {lazy}: F row {i} violated at the elastic point"
                );
            }
        }
    }
}

#[test]
fn diagnosis_warm_start_gives_a_valid_diagnosis_of_a_perturbed_problem() {
    let mut rng = ChaCha8Rng::seed_from_u64(33);
    let mut warm_total = 0;
    let mut cold_total = 0;
    for rep in 0..8 {
        let (n, m) = (15, 40);
        let mut qp = random_qp(&mut rng, n, m, 0);
        for i in 0..2 {
            let reach: f64 = (0..n).map(|j| qp.a[(i, j)].abs()).sum();
            qp.l[i] = reach + 0.5;
            qp.u[i] = INF;
        }
        let mut s = QpSolver::default();
        let first = s.solve(&qp.problem(), None).unwrap().clone();
        assert_eq!(first.status, QpStatus::Infeasible);
        let inf = first.infeasibility.clone().unwrap();
        assert_eq!(inf.active_set.rows.len(), m);
        assert_eq!(inf.active_set.bounds.len(), n);
        // A nearby problem (as from one SQP iteration to the next).
        let mut next = qp.clone();
        for v in next.g.iter_mut() {
            *v += rng.gen_range(-0.05..0.05);
        }
        for i in 2..m {
            if next.l[i].is_finite() {
                next.l[i] -= rng.gen_range(0.0..0.02);
            }
        }
        let cold = s.solve(&next.problem(), None).unwrap().clone();
        s.set_diagnosis_warm_start(Some(&inf));
        let warm = s.solve(&next.problem(), None).unwrap().clone();
        for (sol, what) in [(&cold, "cold"), (&warm, "warm")] {
            assert_eq!(sol.status, QpStatus::Infeasible, "rep {rep} {what}");
            let d = sol.infeasibility.as_ref().unwrap();
            assert!(
                d.lower.contains(&0) && d.lower.contains(&1),
                "rep {rep} {what}"
            );
            let mut relaxed = next.clone();
            for &i in &d.lower {
                relaxed.l[i] = -INF;
            }
            for &i in &d.upper {
                relaxed.u[i] = INF;
            }
            assert_eq!(
                solve(&relaxed).status,
                QpStatus::Optimal,
                "rep {rep} {what}"
            );
        }
        warm_total += warm.iterations;
        cold_total += cold.iterations;
        // The warm start served one solve only: the next one is cold again.
        let again = s.solve(&next.problem(), None).unwrap().clone();
        assert_eq!(again.iterations, cold.iterations, "rep {rep}");
    }
    assert!(
        warm_total < cold_total,
        "warm {warm_total} vs cold {cold_total} iterations"
    );
}

#[test]
fn warm_start_reproduces_the_solution_and_saves_iterations() {
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    for rep in 0..5 {
        let qp = random_qp(&mut rng, 25, 50, 1);
        let mut solver = QpSolver::new(QpSettings::default());
        let cold = solver.solve(&qp.problem(), None).unwrap().clone();
        assert_eq!(cold.status, QpStatus::Optimal);
        let warm = solver
            .solve(&qp.problem(), Some(&cold.active_set))
            .unwrap()
            .clone();
        assert_eq!(warm.status, QpStatus::Optimal);
        assert_eq!(warm.active_set, cold.active_set, "rep {rep}");
        assert!(
            warm.iterations == 0,
            "rep {rep}: {} iterations",
            warm.iterations
        );
        assert!((warm.objective - cold.objective).abs() < 1e-10 * (1.0 + cold.objective.abs()));
        // Perturbed problem warm-started from the old active set: same answer as cold.
        let mut pert = qp.clone();
        for v in pert.g.iter_mut() {
            *v += rng.gen_range(-0.05..0.05);
        }
        for i in 0..pert.m() {
            let dv = rng.gen_range(-0.01..0.01);
            pert.l[i] += dv;
            pert.u[i] += dv;
        }
        let cold_p = solver.solve(&pert.problem(), None).unwrap().clone();
        let warm_p = solver
            .solve(&pert.problem(), Some(&cold.active_set))
            .unwrap()
            .clone();
        assert_eq!(warm_p.status, QpStatus::Optimal);
        assert!(kkt_residual(&pert, &warm_p) < 1e-8);
        assert!(
            (warm_p.objective - cold_p.objective).abs() < 1e-9 * (1.0 + cold_p.objective.abs())
        );
        assert!(warm_p.iterations < cold_p.iterations, "rep {rep}");
    }
}

#[test]
fn warm_start_from_a_bad_active_set_still_converges() {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let qp = random_qp(&mut rng, 15, 30, 0);
    let cold = solve(&qp);
    // Every finite side active: the warm start drops wrong multipliers and dependent rows.
    let mut ws = cold.active_set.clone();
    for i in 0..qp.m() {
        ws.rows[i] = if qp.l[i].is_finite() {
            ActiveBound::Lower
        } else {
            ActiveBound::Upper
        };
    }
    for b in ws.bounds.iter_mut() {
        *b = ActiveBound::Upper;
    }
    let mut solver = QpSolver::new(QpSettings::default());
    let sol = solver.solve(&qp.problem(), Some(&ws)).unwrap();
    assert_eq!(sol.status, QpStatus::Optimal);
    assert!(kkt_residual(&qp, sol) < 1e-8);
    assert!((sol.objective - cold.objective).abs() < 1e-9 * (1.0 + cold.objective.abs()));
}

#[test]
fn workspace_is_reused_across_sizes() {
    let mut rng = ChaCha8Rng::seed_from_u64(10);
    let mut solver = QpSolver::new(QpSettings::default());
    for &(n, m) in &[(5, 5), (12, 30), (5, 5), (3, 0), (12, 30)] {
        let qp = random_qp(&mut rng, n, m, 0);
        let sol = solver.solve(&qp.problem(), None).unwrap();
        assert_eq!(sol.status, QpStatus::Optimal);
        assert!(kkt_residual(&qp, sol) < 1e-8);
        assert_eq!(sol.z.len(), n);
        assert_eq!(sol.row_multipliers.len(), m);
    }
}

#[test]
fn max_iterations_is_reported() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let qp = random_qp(&mut rng, 20, 40, 0);
    let mut solver = QpSolver::new(QpSettings {
        max_iterations: 2,
        ..QpSettings::default()
    });
    let sol = solver.solve(&qp.problem(), None).unwrap();
    assert_eq!(sol.status, QpStatus::MaxIterations);
    assert_eq!(sol.iterations, 2);
}

#[test]
fn bad_inputs_are_errors() {
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let qp = random_qp(&mut rng, 4, 3, 0);
    let mut s = QpSolver::new(QpSettings::default());
    let run = |s: &mut QpSolver, p: &QpProblem<'_>| s.solve(p, None).map(|_| ()).unwrap_err();

    let short = [0.0; 3];
    let mut p = qp.problem();
    p.zl = &short;
    assert!(matches!(
        run(&mut s, &p),
        QpError::BadSize {
            what: "zl",
            expected: 4,
            got: 3
        }
    ));
    let mut p = qp.problem();
    p.l = &short[..2];
    assert!(matches!(
        run(&mut s, &p),
        QpError::BadSize { what: "l", .. }
    ));
    let a_bad = DMatrix::<f64>::zeros(3, 5);
    let mut p = qp.problem();
    p.a = a_bad.as_view();
    assert!(matches!(
        run(&mut s, &p),
        QpError::BadSize {
            what: "constraint matrix columns",
            ..
        }
    ));
    let h_bad = DMatrix::<f64>::identity(3, 3);
    let mut p = qp.problem();
    p.hessian = Hessian::Matrix(h_bad.as_view());
    assert!(matches!(
        run(&mut s, &p),
        QpError::BadSize {
            what: "hessian rows",
            ..
        }
    ));

    let mut g = qp.g.clone();
    g[2] = f64::NAN;
    let mut p = qp.problem();
    p.g = &g;
    assert!(matches!(
        run(&mut s, &p),
        QpError::NotFinite {
            what: "g",
            index: 2
        }
    ));
    let mut a = qp.a.clone();
    a[(1, 3)] = f64::INFINITY;
    let mut p = qp.problem();
    p.a = a.as_view();
    assert!(matches!(
        run(&mut s, &p),
        QpError::NotFiniteEntry { row: 1, col: 3, .. }
    ));
    let l = vec![f64::NAN, -INF, -INF];
    let mut p = qp.problem();
    p.l = &l;
    assert!(matches!(
        run(&mut s, &p),
        QpError::NotFinite {
            what: "l",
            index: 0
        }
    ));
    let (zl, zu) = (vec![0.0, 0.0, 1.0, 0.0], vec![1.0, 1.0, 0.5, 1.0]);
    let mut p = qp.problem();
    p.zl = &zl;
    p.zu = &zu;
    assert!(matches!(
        run(&mut s, &p),
        QpError::InconsistentBounds {
            what: "simple bounds",
            index: 2,
            ..
        }
    ));
    let (l, u) = (vec![0.0, 2.0, 0.0], vec![1.0, 1.0, 0.0]);
    let mut p = qp.problem();
    p.l = &l;
    p.u = &u;
    assert!(matches!(
        run(&mut s, &p),
        QpError::InconsistentBounds {
            what: "row bounds",
            index: 1,
            ..
        }
    ));

    let mut h = qp.h.clone();
    h[(3, 3)] = -1.0;
    let mut p = qp.problem();
    p.hessian = Hessian::Matrix(h.as_view());
    // Indefinite (not merely semidefinite): H + εI has no Cholesky factorization either.
    assert!(matches!(run(&mut s, &p), QpError::NotConvex { .. }));
    let mut h = qp.h.clone();
    h[(0, 1)] += 1.0;
    let mut p = qp.problem();
    p.hessian = Hessian::Matrix(h.as_view());
    assert!(matches!(
        run(&mut s, &p),
        QpError::NotSymmetric { row: 0, col: 1, .. }
    ));
    let mut f = DMatrix::<f64>::identity(4, 4);
    f.set_column(2, &f.column(1).clone_owned());
    let mut p = qp.problem();
    p.hessian = Hessian::Factor(f.as_view());
    assert!(matches!(
        run(&mut s, &p),
        QpError::NotPositiveDefinite {
            what: "hessian factor",
            ..
        }
    ));

    let ws = postura_qp::ActiveSet {
        rows: vec![ActiveBound::Inactive; 2],
        bounds: vec![ActiveBound::Inactive; 4],
    };
    let err = s.solve(&qp.problem(), Some(&ws)).map(|_| ()).unwrap_err();
    assert!(matches!(
        err,
        QpError::BadSize {
            what: "warm start rows",
            ..
        }
    ));
    // The solver still works after errors.
    assert_eq!(
        s.solve(&qp.problem(), None).unwrap().status,
        QpStatus::Optimal
    );
}

#[test]
fn library_kkt_residuals_agree_with_independent_check() {
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let qp = random_qp(&mut rng, 10, 20, 1);
    let sol = solve(&qp);
    let r = qp
        .problem()
        .kkt_residuals(&sol.z, &sol.row_multipliers, &sol.bound_multipliers)
        .unwrap();
    assert!(r.max() < 1e-9);
    let mut lam = sol.row_multipliers.clone();
    lam[0] += 0.5;
    let r = qp
        .problem()
        .kkt_residuals(&sol.z, &lam, &sol.bound_multipliers)
        .unwrap();
    assert!(r.stationarity >= 0.5 * qp.a.row(0).amax() - 1e-12);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    /// Random small feasible QPs: optimal, KKT satisfied, warm start from the solution's own
    /// active set reproduces it, and the factor input agrees with the matrix input.
    #[test]
    fn small_random_qps(seed in any::<u64>(), n in 1usize..7, m in 0usize..10, tight in 0usize..2) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let qp = random_qp(&mut rng, n, m, tight);
        let mut solver = QpSolver::new(QpSettings::default());
        let cold = solver.solve(&qp.problem(), None).unwrap().clone();
        prop_assert_eq!(cold.status, QpStatus::Optimal);
        prop_assert!(kkt_residual(&qp, &cold) < 1e-8);
        let warm = solver.solve(&qp.problem(), Some(&cold.active_set)).unwrap().clone();
        prop_assert_eq!(warm.status, QpStatus::Optimal);
        prop_assert!((warm.objective - cold.objective).abs() < 1e-9 * (1.0 + cold.objective.abs()));
        let l = qp.h.clone().cholesky().unwrap().l();
        let mut p = qp.problem();
        p.hessian = Hessian::Factor(l.as_view());
        let fac = solver.solve(&p, None).unwrap();
        prop_assert!((fac.objective - cold.objective).abs() < 1e-9 * (1.0 + cold.objective.abs()));
    }
}
