//! The SQP on problems with known solutions, for every Hessian update and mode.
#![allow(clippy::needless_range_loop)]

mod common;

use common::{DualFn, D};
use nalgebra::{Matrix3, Vector3};
use postura_manifold::{make, Manifold, ManifoldRef, SO3};
use postura_sqp::*;

fn all_settings() -> Vec<SqpSettings> {
    let mut v = Vec::new();
    for update in HessianUpdate::ALL {
        for mode in [HessianMode::Grouped, HessianMode::Individual] {
            v.push(SqpSettings {
                hessian_update: update,
                hessian_mode: mode,
                ..SqpSettings::default()
            });
        }
    }
    v
}

fn label(s: &SqpSettings) -> String {
    format!("{}/{}", s.hessian_update.as_str(), s.hessian_mode.as_str())
}

/// Checks a function's derivatives at a point by finite differences.
fn check_fd(f: &mut DualFn, manifolds: &[ManifoldRef], args: &[&[f64]]) {
    let report = check_function_derivatives(f, manifolds, args, 1e-6).unwrap();
    assert!(
        report.passes(1e-6),
        "{}: {:?}",
        f.name,
        report.max_rel_error
    );
}

/// A scalar constraint with its bounds.
type Constraint = (fn(&[D]) -> D, f64, f64);

struct Hs {
    name: &'static str,
    x0: Vec<f64>,
    bounds: Option<(Vec<f64>, Vec<f64>)>,
    cost: fn(&[D]) -> D,
    constraints: Vec<Constraint>,
    optimum: f64,
}

const INF: f64 = f64::INFINITY;

fn hock_schittkowski() -> Vec<Hs> {
    vec![
        Hs {
            name: "hs6",
            x0: vec![-1.2, 1.0],
            bounds: None,
            cost: |x| (1.0 - x[0].clone()).powi(2),
            constraints: vec![(|x| 10.0 * (x[1].clone() - x[0].powi(2)), 0.0, 0.0)],
            optimum: 0.0,
        },
        Hs {
            name: "hs7",
            x0: vec![2.0, 2.0],
            bounds: None,
            cost: |x| (1.0 + x[0].powi(2)).ln() - x[1].clone(),
            constraints: vec![(
                |x| (1.0 + x[0].powi(2)).powi(2) + x[1].powi(2) - 4.0,
                0.0,
                0.0,
            )],
            optimum: -(3.0f64.sqrt()),
        },
        Hs {
            name: "hs14",
            x0: vec![2.0, 2.0],
            bounds: None,
            cost: |x| (x[0].clone() - 2.0).powi(2) + (x[1].clone() - 1.0).powi(2),
            constraints: vec![
                (|x| x[0].clone() - 2.0 * x[1].clone() + 1.0, 0.0, 0.0),
                (|x| -0.25 * x[0].powi(2) - x[1].powi(2) + 1.0, 0.0, INF),
            ],
            optimum: 9.0 - 2.875 * 7.0f64.sqrt(),
        },
        Hs {
            name: "hs21",
            x0: vec![-1.0, -1.0],
            bounds: Some((vec![2.0, -50.0], vec![50.0, 50.0])),
            cost: |x| 0.01 * x[0].powi(2) + x[1].powi(2) - 100.0,
            constraints: vec![(|x| 10.0 * x[0].clone() - x[1].clone() - 10.0, 0.0, INF)],
            optimum: -99.96,
        },
        Hs {
            name: "hs35",
            x0: vec![0.5, 0.5, 0.5],
            bounds: Some((vec![0.0; 3], vec![INF; 3])),
            cost: |x| {
                9.0 - 8.0 * x[0].clone() - 6.0 * x[1].clone() - 4.0 * x[2].clone()
                    + 2.0 * x[0].powi(2)
                    + 2.0 * x[1].powi(2)
                    + x[2].powi(2)
                    + 2.0 * (x[0].clone() * x[1].clone())
                    + 2.0 * (x[0].clone() * x[2].clone())
            },
            constraints: vec![(
                |x| 3.0 - x[0].clone() - x[1].clone() - 2.0 * x[2].clone(),
                0.0,
                INF,
            )],
            optimum: 1.0 / 9.0,
        },
        Hs {
            name: "hs43",
            x0: vec![0.0; 4],
            bounds: None,
            cost: |x| {
                x[0].powi(2) + x[1].powi(2) + 2.0 * x[2].powi(2) + x[3].powi(2)
                    - 5.0 * x[0].clone()
                    - 5.0 * x[1].clone()
                    - 21.0 * x[2].clone()
                    + 7.0 * x[3].clone()
            },
            constraints: vec![
                (
                    |x| {
                        8.0 - x[0].powi(2)
                            - x[1].powi(2)
                            - x[2].powi(2)
                            - x[3].powi(2)
                            - x[0].clone()
                            + x[1].clone()
                            - x[2].clone()
                            + x[3].clone()
                    },
                    0.0,
                    INF,
                ),
                (
                    |x| {
                        10.0 - x[0].powi(2) - 2.0 * x[1].powi(2) - x[2].powi(2) - 2.0 * x[3].powi(2)
                            + x[0].clone()
                            + x[3].clone()
                    },
                    0.0,
                    INF,
                ),
                (
                    |x| {
                        5.0 - 2.0 * x[0].powi(2) - x[1].powi(2) - x[2].powi(2) - 2.0 * x[0].clone()
                            + x[1].clone()
                            + x[3].clone()
                    },
                    0.0,
                    INF,
                ),
            ],
            optimum: -44.0,
        },
        Hs {
            name: "hs71",
            x0: vec![1.0, 5.0, 5.0, 1.0],
            bounds: Some((vec![1.0; 4], vec![5.0; 4])),
            cost: |x| {
                x[0].clone() * x[3].clone() * (x[0].clone() + x[1].clone() + x[2].clone())
                    + x[2].clone()
            },
            constraints: vec![
                (
                    |x| x[0].clone() * x[1].clone() * x[2].clone() * x[3].clone(),
                    25.0,
                    INF,
                ),
                (
                    |x| x[0].powi(2) + x[1].powi(2) + x[2].powi(2) + x[3].powi(2),
                    40.0,
                    40.0,
                ),
            ],
            optimum: 17.0140173,
        },
        Hs {
            name: "hs76",
            x0: vec![0.5; 4],
            bounds: Some((vec![0.0; 4], vec![INF; 4])),
            cost: |x| {
                x[0].powi(2) + 0.5 * x[1].powi(2) + x[2].powi(2) + 0.5 * x[3].powi(2)
                    - x[0].clone() * x[2].clone()
                    + x[2].clone() * x[3].clone()
                    - x[0].clone()
                    - 3.0 * x[1].clone()
                    + x[2].clone()
                    - x[3].clone()
            },
            constraints: vec![
                (
                    |x| 5.0 - x[0].clone() - 2.0 * x[1].clone() - x[2].clone() - x[3].clone(),
                    0.0,
                    INF,
                ),
                (
                    |x| 4.0 - 3.0 * x[0].clone() - x[1].clone() - 2.0 * x[2].clone() + x[3].clone(),
                    0.0,
                    INF,
                ),
                (|x| x[1].clone() + 4.0 * x[2].clone() - 1.5, 0.0, INF),
            ],
            optimum: -4.681818181,
        },
        Hs {
            name: "hs100",
            x0: vec![1.0, 2.0, 0.0, 4.0, 0.0, 1.0, 1.0],
            bounds: None,
            cost: |x| {
                (x[0].clone() - 10.0).powi(2)
                    + 5.0 * (x[1].clone() - 12.0).powi(2)
                    + x[2].powi(4)
                    + 3.0 * (x[3].clone() - 11.0).powi(2)
                    + 10.0 * x[4].powi(6)
                    + 7.0 * x[5].powi(2)
                    + x[6].powi(4)
                    - 4.0 * (x[5].clone() * x[6].clone())
                    - 10.0 * x[5].clone()
                    - 8.0 * x[6].clone()
            },
            constraints: vec![
                (
                    |x| {
                        127.0
                            - 2.0 * x[0].powi(2)
                            - 3.0 * x[1].powi(4)
                            - x[2].clone()
                            - 4.0 * x[3].powi(2)
                            - 5.0 * x[4].clone()
                    },
                    0.0,
                    INF,
                ),
                (
                    |x| {
                        282.0
                            - 7.0 * x[0].clone()
                            - 3.0 * x[1].clone()
                            - 10.0 * x[2].powi(2)
                            - x[3].clone()
                            + x[4].clone()
                    },
                    0.0,
                    INF,
                ),
                (
                    |x| {
                        196.0 - 23.0 * x[0].clone() - x[1].powi(2) - 6.0 * x[5].powi(2)
                            + 8.0 * x[6].clone()
                    },
                    0.0,
                    INF,
                ),
                (
                    |x| {
                        -4.0 * x[0].powi(2) - x[1].powi(2) + 3.0 * (x[0].clone() * x[1].clone())
                            - 2.0 * x[2].powi(2)
                            - 5.0 * x[5].clone()
                            + 11.0 * x[6].clone()
                    },
                    0.0,
                    INF,
                ),
            ],
            optimum: 680.6300573,
        },
    ]
}

fn build_hs(p: &Hs) -> Problem {
    let n = p.x0.len();
    let mut b = ProblemBuilder::new();
    let x = b.add_variable("x", make::real(n), &p.x0).unwrap();
    if let Some((lo, hi)) = &p.bounds {
        b.set_bounds(x, lo, hi).unwrap();
    }
    let cost = p.cost;
    b.add_cost(DualFn::new("cost", 1, move |x| vec![cost(x)]), &[x])
        .unwrap();
    for (k, (c, l, u)) in p.constraints.iter().enumerate() {
        let c = *c;
        b.add_constraint(
            DualFn::new(&format!("c{k}"), 1, move |x| vec![c(x)]),
            &[x],
            &[*l],
            &[*u],
        )
        .unwrap();
    }
    b.build().unwrap()
}

/// Whether a log shows a resumed restoration: a rejected main step whose QP was feasible,
/// followed directly by a restoration iteration (without resumption, a rejected step is
/// followed by another main QP).
fn resumes_restoration(log: &[IterationRecord]) -> bool {
    log.windows(2).any(|w| {
        w[0].phase == Phase::Main
            && !w[0].accepted
            && w[0].qp_status == postura_qp::QpStatus::Optimal
            && w[1].phase == Phase::Restoration
    })
}

/// Solves every Hock–Schittkowski problem with each of `settings`; returns the failures and
/// the number of solves whose log shows a resumed restoration.
fn hock_schittkowski_runs(settings: &[SqpSettings]) -> (Vec<String>, usize) {
    let mut failures = Vec::new();
    let mut resumed = 0;
    for p in hock_schittkowski() {
        // Derivatives of every function, by finite differences.
        let cost = p.cost;
        let mut f = DualFn::new("cost", 1, move |x| vec![cost(x)]);
        check_fd(&mut f, &[make::real(p.x0.len())], &[&p.x0]);
        for (c, _, _) in &p.constraints {
            let c = *c;
            let mut f = DualFn::new("c", 1, move |x| vec![c(x)]);
            check_fd(&mut f, &[make::real(p.x0.len())], &[&p.x0]);
        }
        for s in settings {
            let mut problem = build_hs(&p);
            let r = SqpSolver::new(s.clone()).solve(&mut problem);
            resumed += usize::from(resumes_restoration(&r.log));
            let err = (r.cost - p.optimum).abs() / (1.0 + p.optimum.abs());
            let ok = r.status == Status::Converged && err < 1e-6 && r.max_violation < 1e-7;
            if !ok && std::env::var("DEBUG_LOG").is_ok() {
                for l in r.log.iter().take(25) {
                    eprintln!("{l:?}");
                }
            }
            if !ok {
                failures.push(format!(
                    "{} with {}: {} after {} iterations, f = {} (f* = {}), violation {:.1e}",
                    p.name,
                    label(s),
                    r.status,
                    r.iterations,
                    r.cost,
                    p.optimum,
                    r.max_violation
                ));
            }
            if let Some((lo, hi)) = &p.bounds {
                for i in 0..r.x.len() {
                    assert!(r.x[i] >= lo[i] && r.x[i] <= hi[i], "{}: bounds", p.name);
                }
            }
        }
    }
    (failures, resumed)
}

#[test]
fn hock_schittkowski_problems_reach_their_published_optima() {
    let (failures, resumed) = hock_schittkowski_runs(&all_settings());
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    assert_eq!(resumed, 0, "resumption is off by default");
}

#[test]
fn resumed_restoration_and_cautious_growth_reach_the_same_optima() {
    // The two trust-region/restoration options the posture generator turns on must not
    // change where the solver ends on problems with published optima.
    let settings: Vec<SqpSettings> = all_settings()
        .into_iter()
        .map(|s| SqpSettings {
            resume_restoration: true,
            cautious_growth: true,
            ..s
        })
        .collect();
    // (None of these problems happens to resume a phase; the posture benchmark test
    // `resumed_restoration_is_exercised_and_still_converges` covers one that does.)
    let (failures, _) = hock_schittkowski_runs(&settings);
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn bfgs_without_the_floor_reaches_the_same_optima() {
    // Grouped BFGS and self-scaled BFGS with `regularize_bfgs` off: the QP starts from the
    // product-form inverse factor, nothing is factorized.
    let settings: Vec<SqpSettings> = [HessianUpdate::Bfgs, HessianUpdate::SelfScaledBfgs]
        .into_iter()
        .map(|u| SqpSettings {
            hessian_update: u,
            restoration_hessian_update: u,
            regularize_bfgs: false,
            ..SqpSettings::default()
        })
        .collect();
    let (failures, _) = hock_schittkowski_runs(&settings);
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn the_bfgs_floor_stops_at_its_size_limit() {
    // Beyond `regularize_bfgs_max_size` tangent variables the solve is exactly the one
    // without the floor; at or below it, exactly the one with it.
    let run = |regularize_bfgs: bool, max_size: usize, p: &Hs| {
        let mut problem = build_hs(p);
        let s = SqpSettings {
            regularize_bfgs,
            regularize_bfgs_max_size: max_size,
            ..SqpSettings::default()
        };
        SqpSolver::new(s).solve(&mut problem)
    };
    assert_eq!(SqpSettings::default().regularize_bfgs_max_size, 150);
    let mut differ = 0;
    for p in hock_schittkowski() {
        let n = p.x0.len();
        let floor = run(true, usize::MAX, &p);
        let none = run(false, usize::MAX, &p);
        let above = run(true, n - 1, &p);
        let at = run(true, n, &p);
        let bits = |x: &[f64]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&above.x), bits(&none.x), "{}", p.name);
        assert_eq!(above.iterations, none.iterations, "{}", p.name);
        assert_eq!(bits(&at.x), bits(&floor.x), "{}", p.name);
        assert_eq!(at.iterations, floor.iterations, "{}", p.name);
        differ += usize::from(bits(&floor.x) != bits(&none.x));
    }
    // The two paths are different computations (on most of these small problems the
    // floor never binds and both end at the same point).
    assert!(differ > 0, "{differ}");
}

#[test]
fn initial_curvature_is_checked_and_starts_quasi_newton_at_the_given_scale() {
    let mut b = ProblemBuilder::new();
    let x = b.add_variable("x", make::real(2), &[0.0, 0.0]).unwrap();
    assert!(matches!(
        b.set_initial_curvature(x, &[1.0]),
        Err(ProblemError::BadSize { .. })
    ));
    assert!(matches!(
        b.set_initial_curvature(x, &[1.0, 0.0]),
        Err(ProblemError::BadValue { index: 1, .. })
    ));
    assert!(matches!(
        b.set_initial_curvature(x, &[1.0, f64::NAN]),
        Err(ProblemError::BadValue { index: 1, .. })
    ));
    // A badly scaled quadratic: curvature 1 along x0, 0.002 along x1 (whose typical step
    // is large enough for the trust region not to limit it). Started at the true
    // curvature, the first quasi-Newton step is Newton's; started at the identity, BFGS
    // has to learn the scale of x1 first.
    let solve = |curvature: Option<[f64; 2]>| {
        let mut b = ProblemBuilder::new();
        let x = b.add_variable("x", make::real(2), &[0.0, 0.0]).unwrap();
        b.set_typical_step(x, &[1.0, 500.0]).unwrap();
        if let Some(c) = curvature {
            b.set_initial_curvature(x, &c).unwrap();
        }
        b.add_cost(
            DualFn::new("quadratic", 1, |x| {
                let a = x[0].clone() - 1.0;
                let c = x[1].clone() - 300.0;
                vec![0.5 * a.clone() * a + 0.001 * c.clone() * c]
            }),
            &[x],
        )
        .unwrap();
        let mut p = b.build().unwrap();
        assert_eq!(p.initial_curvature(), &curvature.unwrap_or([1.0, 1.0])[..]);
        let settings = SqpSettings {
            hessian_update: HessianUpdate::Bfgs,
            ..SqpSettings::default()
        };
        SqpSolver::new(settings).solve(&mut p)
    };
    let plain = solve(None);
    let scaled = solve(Some([1.0, 0.002]));
    for r in [&plain, &scaled] {
        assert_eq!(r.status, Status::Converged, "{}", r.message);
        assert!(
            (r.x[0] - 1.0).abs() < 1e-5 && (r.x[1] - 300.0).abs() < 1e-3,
            "{:?}",
            r.x
        );
    }
    assert!(
        scaled.iterations < plain.iterations,
        "{} iterations with the true curvature, {} from the identity",
        scaled.iterations,
        plain.iterations
    );
}

#[test]
fn rosenbrock_in_r2() {
    for s in all_settings() {
        let mut b = ProblemBuilder::new();
        let x = b.add_variable("x", make::real(2), &[-1.2, 1.0]).unwrap();
        b.add_cost(
            DualFn::new("rosenbrock", 1, |x| {
                vec![100.0 * (x[1].clone() - x[0].powi(2)).powi(2) + (1.0 - x[0].clone()).powi(2)]
            }),
            &[x],
        )
        .unwrap();
        let mut p = b.build().unwrap();
        let r = SqpSolver::new(s.clone()).solve(&mut p);
        assert_eq!(r.status, Status::Converged, "{}: {}", label(&s), r.message);
        assert!(
            (r.x[0] - 1.0).abs() < 1e-4 && (r.x[1] - 1.0).abs() < 1e-4,
            "{}: {:?}",
            label(&s),
            r.x
        );
    }
}

#[test]
fn nearest_point_on_the_sphere() {
    let p: [f64; 3] = [0.3, -2.0, 1.5];
    let norm = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
    // Both tangent representations of the sphere: intrinsic 2-D coordinates, and R^3
    // vectors with a tangent constraint (added to every QP by the solver).
    for (s, sphere) in all_settings()
        .into_iter()
        .flat_map(|s| [(s.clone(), make::s2()), (s, make::s2_embedded())])
    {
        let mut b = ProblemBuilder::new();
        let x = b
            .add_variable("x", sphere.clone(), &[1.0, 0.0, 0.0])
            .unwrap();
        let mut f = DualFn::new("dist2", 1, move |x| {
            vec![
                (x[0].clone() - p[0]).powi(2)
                    + (x[1].clone() - p[1]).powi(2)
                    + (x[2].clone() - p[2]).powi(2),
            ]
        });
        check_fd(&mut f, std::slice::from_ref(&sphere), &[&[0.6, 0.0, 0.8]]);
        b.add_cost(f, &[x]).unwrap();
        let mut pb = b.build().unwrap();
        let r = SqpSolver::new(s.clone()).solve(&mut pb);
        let what = format!("{} on {}", label(&s), sphere.name());
        assert_eq!(r.status, Status::Converged, "{what}: {}", r.message);
        for i in 0..3 {
            assert!((r.x[i] - p[i] / norm).abs() < 1e-6, "{what}: {:?}", r.x);
        }
    }
}

#[test]
fn rayleigh_quotient_gives_the_smallest_eigenvector() {
    let a = Matrix3::new(4.0, 1.0, 0.5, 1.0, 3.0, -0.3, 0.5, -0.3, 1.0);
    let eig = a.symmetric_eigen();
    let k = eig.eigenvalues.imin();
    let lmin = eig.eigenvalues[k];
    let vmin = eig.eigenvectors.column(k).into_owned();
    for s in all_settings() {
        let mut b = ProblemBuilder::new();
        let x = b.add_variable("x", make::s2(), &[0.0, 0.6, 0.8]).unwrap();
        let am = a;
        b.add_cost(
            DualFn::new("rayleigh", 1, move |x| {
                let mut acc = x[0].c(0.0);
                for i in 0..3 {
                    for j in 0..3 {
                        acc = acc + am[(i, j)] * (x[i].clone() * x[j].clone());
                    }
                }
                vec![acc]
            }),
            &[x],
        )
        .unwrap();
        let mut p = b.build().unwrap();
        let r = SqpSolver::new(s.clone()).solve(&mut p);
        assert_eq!(r.status, Status::Converged, "{}: {}", label(&s), r.message);
        assert!(
            (r.cost - lmin).abs() < 1e-8,
            "{}: {} vs {}",
            label(&s),
            r.cost,
            lmin
        );
        let v = Vector3::new(r.x[0], r.x[1], r.x[2]);
        assert!(v.dot(&vmin).abs() > 1.0 - 1e-6);
    }
}

fn rot(axis: [f64; 3], angle: f64) -> Vec<f64> {
    let w = Vector3::new(axis[0], axis[1], axis[2]).normalize() * angle;
    postura_manifold::so3_exp_matrix(&w).as_slice().to_vec()
}

#[test]
fn mean_of_rotations_on_so3() {
    // The chordal mean: argmin Σ ‖R − R_i‖²_F is the projection of the mean matrix.
    let rs = [
        rot([1.0, 0.0, 0.0], 0.4),
        rot([0.0, 1.0, 0.3], -0.7),
        rot([0.2, -0.5, 1.0], 1.1),
        rot([1.0, 1.0, 1.0], 0.3),
    ];
    let mut mean = [0.0; 9];
    for r in &rs {
        for i in 0..9 {
            mean[i] += r[i] / rs.len() as f64;
        }
    }
    let mut expected = [0.0; 9];
    SO3.project(&mean, &mut expected);
    for s in all_settings() {
        let mut b = ProblemBuilder::new();
        let mut id = [0.0; 9];
        SO3.identity(&mut id);
        let x = b.add_variable("R", make::so3(), &id).unwrap();
        let targets = rs.clone();
        let mut f = DualFn::new("chordal", 1, move |x| {
            let mut acc = x[0].c(0.0);
            for t in &targets {
                for i in 0..9 {
                    acc = acc + (x[i].clone() - t[i]).powi(2);
                }
            }
            vec![acc]
        });
        check_fd(&mut f, &[make::so3()], &[&rs[2]]);
        b.add_cost(f, &[x]).unwrap();
        let mut p = b.build().unwrap();
        let r = SqpSolver::new(s.clone()).solve(&mut p);
        assert_eq!(r.status, Status::Converged, "{}: {}", label(&s), r.message);
        assert!(SO3.distance(&r.x, &expected) < 1e-6, "{}", label(&s));
    }
}

#[test]
fn constrained_problem_on_r2_so3_s2() {
    // min ‖x − (1, 2)‖² − trace(R_tᵀR) − n·t  s.t.  x0 + x1 ≤ 1, n_z ≤ 0.5, with
    // t = (1, 0, 1): x* = (0, 1), R* = R_t, n* = (√0.75, 0, 0.5).
    let rt = rot([0.3, 0.2, -1.0], 2.0);
    for s in all_settings() {
        let mut b = ProblemBuilder::new();
        let x = b.add_variable("x", make::real(2), &[3.0, -1.0]).unwrap();
        let mut id = [0.0; 9];
        SO3.identity(&mut id);
        let r = b.add_variable("R", make::so3(), &id).unwrap();
        let n = b.add_variable("n", make::s2(), &[0.6, 0.0, 0.8]).unwrap();
        let rt2 = rt.clone();
        b.add_cost(
            DualFn::new("cost", 1, move |v| {
                // v = [x (2), R (9), n (3)]
                let mut acc = (v[0].clone() - 1.0).powi(2) + (v[1].clone() - 2.0).powi(2);
                for i in 0..9 {
                    acc = acc - rt2[i] * v[2 + i].clone();
                }
                acc = acc - v[11].clone() - v[13].clone();
                vec![acc]
            }),
            &[x, r, n],
        )
        .unwrap();
        b.add_constraint(
            DualFn::new("half-plane", 1, |v| vec![v[0].clone() + v[1].clone()]),
            &[x],
            &[-INF],
            &[1.0],
        )
        .unwrap();
        b.add_constraint(
            DualFn::new("cap", 1, |v| vec![v[2].clone()]),
            &[n],
            &[-INF],
            &[0.5],
        )
        .unwrap();
        let mut p = b.build().unwrap();
        let res = SqpSolver::new(s.clone()).solve(&mut p);
        assert_eq!(
            res.status,
            Status::Converged,
            "{}: {}",
            label(&s),
            res.message
        );
        let xs = p.variable_value(&res.x, x);
        assert!(
            (xs[0] - 0.0).abs() < 1e-6 && (xs[1] - 1.0).abs() < 1e-6,
            "{}: {xs:?}",
            label(&s)
        );
        assert!(
            SO3.distance(p.variable_value(&res.x, r), &rt) < 1e-6,
            "{}",
            label(&s)
        );
        let ns = p.variable_value(&res.x, n);
        assert!(
            (ns[0] - 0.75f64.sqrt()).abs() < 1e-6
                && ns[1].abs() < 1e-6
                && (ns[2] - 0.5).abs() < 1e-6
        );
        // The multiplier of the active upper bounds is positive (λ = λ₊ − λ₋).
        assert!(
            res.multipliers.iter().all(|l| *l > 0.0),
            "{:?}",
            res.multipliers
        );
    }
}

#[test]
fn infeasible_problem_ends_in_restoration_failure_quickly() {
    for s in all_settings() {
        let mut b = ProblemBuilder::new();
        let x = b.add_variable("x", make::real(2), &[0.5, 0.5]).unwrap();
        b.add_cost(
            DualFn::new("cost", 1, |x| vec![x[0].powi(2) + x[1].powi(2)]),
            &[x],
        )
        .unwrap();
        b.add_constraint(
            DualFn::new("disc", 1, |x| vec![x[0].powi(2) + x[1].powi(2)]),
            &[x],
            &[-INF],
            &[1.0],
        )
        .unwrap();
        b.add_constraint(
            DualFn::new("far", 1, |x| vec![x[0].clone()]),
            &[x],
            &[2.0],
            &[INF],
        )
        .unwrap();
        let mut p = b.build().unwrap();
        let r = SqpSolver::new(s.clone()).solve(&mut p);
        if std::env::var("DEBUG_LOG").is_ok() {
            for l in &r.log {
                eprintln!("{l:?}");
            }
        }
        assert_eq!(
            r.status,
            Status::RestorationFailure,
            "{}: {}",
            label(&s),
            r.message
        );
        assert!(
            r.iterations < 100,
            "{}: {} iterations",
            label(&s),
            r.iterations
        );
        assert!(r.message.contains("infeasible"), "{}", r.message);
        // The best point found is returned: here the least violation is at x = (1, 0)
        // (the point of the disc closest to the half-plane x ≥ 2).
        assert!((r.x[0] - 1.0).abs() < 1e-3, "{:?}", r.x);
    }
}

/// Rotation matrix (column-major) of an angle-axis vector, written with dual numbers.
fn angle_axis_matrix(w: &[D]) -> Vec<D> {
    let t2 = w[0].powi(2) + w[1].powi(2) + w[2].powi(2);
    let t = t2.sqrt();
    let a = t.sin() / t.clone();
    let bb = (1.0 - t.cos()) / t2;
    // R = I + a K + b K², K = [w]×.
    let k = |i: usize, j: usize| -> D {
        match (i, j) {
            (0, 1) => -w[2].clone(),
            (0, 2) => w[1].clone(),
            (1, 0) => w[2].clone(),
            (1, 2) => -w[0].clone(),
            (2, 0) => -w[1].clone(),
            (2, 1) => w[0].clone(),
            _ => w[0].c(0.0),
        }
    };
    let mut r = Vec::new();
    for j in 0..3 {
        for i in 0..3 {
            let mut k2 = w[0].c(0.0);
            for l in 0..3 {
                k2 = k2 + k(i, l) * k(l, j);
            }
            let id = if i == j { 1.0 } else { 0.0 };
            r.push(a.clone() * k(i, j) + bb.clone() * k2 + id);
        }
    }
    r
}

#[test]
fn appendix_example_angle_axis_stalls_while_so3_converges() {
    let eps = 0.01;
    let rt = rot([0.0, 0.0, 1.0], eps);
    // SO(3) formulation: min −trace(R_tᵀ R).
    let rt_a = rt.clone();
    let x0 = rot([1.0, 0.0, 0.0], 2.0 * std::f64::consts::PI - eps);
    let mut b = ProblemBuilder::new();
    let r = b.add_variable("R", make::so3(), &x0).unwrap();
    b.add_cost(
        DualFn::new("trace", 1, move |v| {
            let mut acc = v[0].c(0.0);
            for i in 0..9 {
                acc = acc - rt_a[i] * v[i].clone();
            }
            vec![acc]
        }),
        &[r],
    )
    .unwrap();
    let mut p = b.build().unwrap();
    let res = SqpSolver::new(SqpSettings::default()).solve(&mut p);
    assert_eq!(res.status, Status::Converged, "{}", res.message);
    let so3_error = SO3.distance(&res.x, &rt);
    assert!(so3_error < 1e-6, "SO(3) formulation: distance {so3_error}");
    assert!(res.iterations < 40, "{}", res.iterations);

    // R^3 angle-axis formulation from x0 = (2π − ε, 0, 0).
    let rt_b = rt.clone();
    let mut b = ProblemBuilder::new();
    let x = b
        .add_variable(
            "x",
            make::real(3),
            &[2.0 * std::f64::consts::PI - eps, 0.0, 0.0],
        )
        .unwrap();
    let mut f = DualFn::new("trace", 1, move |v| {
        let m = angle_axis_matrix(v);
        let mut acc = v[0].c(0.0);
        for i in 0..9 {
            acc = acc - rt_b[i] * m[i].clone();
        }
        vec![acc]
    });
    check_fd(&mut f, &[make::real(3)], &[&[1.0, -2.0, 0.5]]);
    b.add_cost(f, &[x]).unwrap();
    let mut p = b.build().unwrap();
    let res_r3 = SqpSolver::new(SqpSettings {
        max_iterations: 100,
        ..SqpSettings::default()
    })
    .solve(&mut p);
    let w = Vector3::new(res_r3.x[0], res_r3.x[1], res_r3.x[2]);
    let r3_error = SO3.distance(postura_manifold::so3_exp_matrix(&w).as_slice(), &rt);
    eprintln!(
        "appendix: SO(3) {} iterations, error {so3_error:.2e}; R^3 status {} after {} iterations, error {r3_error:.2e}",
        res.iterations, res_r3.status, res_r3.iterations
    );
    // Stalling: the angle-axis formulation either does not reach R_t or needs far more
    // iterations than the manifold one.
    assert!(
        r3_error > 1e-3 || res_r3.iterations > 5 * res.iterations,
        "R^3: {} iterations, error {r3_error}",
        res_r3.iterations
    );
}

#[test]
fn solver_is_reusable_and_warm_starts_with_multipliers() {
    let p = &hock_schittkowski()[6]; // hs71
    let mut solver = SqpSolver::new(SqpSettings::default());
    let mut problem = build_hs(p);
    let first = solver.solve(&mut problem);
    assert_eq!(first.status, Status::Converged);
    problem.set_initial_point(&first.x).unwrap();
    let second = solver.solve_with_multipliers(&mut problem, &first.multipliers);
    assert_eq!(second.status, Status::Converged);
    assert!(second.iterations <= 2, "{}", second.iterations);
    assert!(solver.solve_with_multipliers(&mut problem, &[0.0]).status == Status::BadProblem);
    // The log and the counters are filled.
    assert!(!first.log.is_empty());
    assert!(first.stats.qp_solves >= first.iterations);
    assert!(first.kkt.stationarity < 1e-5);
}

#[test]
fn bad_problem_definitions_are_errors() {
    let mut b = ProblemBuilder::new();
    assert!(matches!(
        b.add_variable("q", make::s2(), &[1.0, 1.0, 0.0]),
        Err(ProblemError::BadInitialValue { .. })
    ));
    let x = b.add_variable("x", make::real(2), &[0.0, 0.0]).unwrap();
    let r = b.add_constraint(
        DualFn::new("c", 1, |x| vec![x[0].clone()]),
        &[x],
        &[1.0],
        &[0.0],
    );
    assert!(
        matches!(r, Err(ProblemError::InconsistentBounds { .. })),
        "{r:?}"
    );
    let r = b.add_constraint(
        DualFn::new("c", 2, |x| vec![x[0].clone(), x[1].clone()]),
        &[x],
        &[1.0],
        &[2.0],
    );
    assert!(matches!(r, Err(ProblemError::BadSize { .. })), "{r:?}");
    let r = b.add_cost(DualFn::new("c", 1, |x| vec![x[0].clone()]), &[x, x]);
    assert!(matches!(r, Err(ProblemError::DuplicateArgument { .. })));
    let q = b
        .add_variable("q", make::so3(), &rot([1.0, 0.0, 0.0], 0.1))
        .unwrap();
    assert!(matches!(
        b.set_bounds(q, &[0.0; 9], &[1.0; 9]),
        Err(ProblemError::BoundsOnNonEuclidean { .. })
    ));
}

#[test]
fn nan_at_the_initial_point_is_reported_by_name() {
    let mut b = ProblemBuilder::new();
    let x = b.add_variable("x", make::real(1), &[-1.0]).unwrap();
    b.add_cost(DualFn::new("log cost", 1, |x| vec![x[0].ln()]), &[x])
        .unwrap();
    let mut p = b.build().unwrap();
    let r = SqpSolver::new(SqpSettings::default()).solve(&mut p);
    assert_eq!(r.status, Status::NonFiniteFunction);
    assert!(r.message.contains("log cost"), "{}", r.message);
}

/// A finite value with an infinite derivative (√x at 0): the Jacobian check (over the blocks
/// the evaluation wrote) catches it and names the constraint.
#[test]
fn infinite_jacobian_entry_is_reported_by_name() {
    let mut b = ProblemBuilder::new();
    let x = b.add_variable("x", make::real(2), &[0.0, 1.0]).unwrap();
    b.add_cost(
        DualFn::new("cost", 1, |x| vec![x[1].clone() * x[1].clone()]),
        &[x],
    )
    .unwrap();
    b.add_constraint(
        DualFn::new("root", 1, |x| vec![x[0].clone().sqrt()]),
        &[x],
        &[0.0],
        &[2.0],
    )
    .unwrap();
    let mut p = b.build().unwrap();
    let r = SqpSolver::new(SqpSettings::default()).solve(&mut p);
    assert_eq!(r.status, Status::NonFiniteFunction, "{}", r.message);
    assert!(r.message.contains("root"), "{}", r.message);
}

#[test]
fn invalid_settings_are_reported_by_name_without_solving() {
    let p = &hock_schittkowski()[6]; // hs71
    let mut problem = build_hs(p);
    assert_eq!(SqpSettings::default().check(), Ok(()));
    let cases: Vec<(SqpSettings, &str)> = vec![
        (
            SqpSettings {
                mu_min: 0.0,
                ..SqpSettings::default()
            },
            "mu_min",
        ),
        (
            SqpSettings {
                restoration_mu_min: f64::NAN,
                ..SqpSettings::default()
            },
            "restoration_mu_min",
        ),
        (
            SqpSettings {
                primal_tolerance: -1e-8,
                ..SqpSettings::default()
            },
            "primal_tolerance",
        ),
        (
            SqpSettings {
                filter_margin: 1.0,
                ..SqpSettings::default()
            },
            "filter_margin",
        ),
        (
            SqpSettings {
                rho_initial: 5.0,
                ..SqpSettings::default()
            },
            "rho_initial <= rho_max",
        ),
    ];
    for (settings, name) in cases {
        let err = settings.check().expect_err(name);
        assert!(err.contains(name), "{name}: {err}");
        let mut solver = SqpSolver::new(settings);
        let res = solver.solve(&mut problem);
        assert_eq!(res.status, Status::BadProblem, "{name}");
        assert!(res.message.contains(name), "{name}: {}", res.message);
        // Nothing was solved: the initial point comes back unchanged.
        assert_eq!(res.x, problem.initial_point(), "{name}");
        assert_eq!(res.iterations, 0, "{name}");
    }
}

/// The main phase and restoration have separate regularization floors; raising either
/// (or both) moderately keeps the Hock–Schittkowski optima.
#[test]
fn main_and_restoration_regularization_floors_are_separate_settings() {
    for p in hock_schittkowski().iter().take(8) {
        let reference = SqpSolver::new(SqpSettings::default()).solve(&mut build_hs(p));
        assert_eq!(reference.status, Status::Converged, "{}", p.name);
        for (mu, mu_rest) in [(3e-5, 1e-6), (1e-6, 3e-5), (1e-4, 1e-4)] {
            let settings = SqpSettings {
                mu_min: mu,
                restoration_mu_min: mu_rest,
                ..SqpSettings::default()
            };
            let res = SqpSolver::new(settings).solve(&mut build_hs(p));
            assert_eq!(res.status, Status::Converged, "{} μ {mu}/{mu_rest}", p.name);
            assert!(
                (res.cost - reference.cost).abs() <= 1e-5 * (1.0 + reference.cost.abs()),
                "{} μ {mu}/{mu_rest}: {} vs {}",
                p.name,
                res.cost,
                reference.cost
            );
        }
    }
}

/// A fallback solver returns the first converged attempt, from the same initial point,
/// with counters over every attempt; when all fail, the best point among them; an invalid
/// settings stops it at once.
#[test]
fn fallback_solver_retries_from_the_initial_point_and_sums_its_attempts() {
    let p = &hock_schittkowski()[6]; // hs71
    let mut problem = build_hs(p);
    let x0 = problem.initial_point().to_vec();
    let starved = SqpSettings {
        max_iterations: 1,
        ..SqpSettings::default()
    };
    let full = SqpSettings::default();
    assert!(matches!(FallbackSolver::new(Vec::new()), Err(NoSettings)));

    // The same two solves run one by one.
    let first = SqpSolver::new(starved.clone()).solve(&mut problem);
    assert_eq!(first.status, Status::MaxIterations);
    let second = SqpSolver::new(full.clone()).solve(&mut problem);
    assert!(second.status.is_converged(), "{}", second.message);

    let mut fb = FallbackSolver::new(vec![starved.clone(), full.clone()]).unwrap();
    assert_eq!(fb.len(), 2);
    let r = fb.solve(&mut problem);
    assert!(r.status.is_converged(), "{}", r.message);
    assert_eq!(r.failed_attempts, vec![Status::MaxIterations]);
    // The retry started from the initial point, not from where the first attempt stopped.
    assert_eq!(r.x, second.x);
    assert_eq!(r.iterations, first.iterations + second.iterations);
    assert_eq!(
        r.stats.qp_solves,
        first.stats.qp_solves + second.stats.qp_solves
    );
    assert!((r.cost - p.optimum).abs() < 1e-6 * (1.0 + p.optimum.abs()));
    assert_eq!(problem.initial_point(), &x0[..]);

    // A converged primary never runs the fallback.
    let mut fb = FallbackSolver::new(vec![full.clone(), starved.clone()]).unwrap();
    let r = fb.solve(&mut problem);
    assert!(r.status.is_converged() && r.failed_attempts.is_empty());
    assert_eq!(r.iterations, second.iterations);

    // Every attempt fails: the result with the smallest violation comes back.
    let two = SqpSettings {
        max_iterations: 2,
        ..SqpSettings::default()
    };
    let r2 = SqpSolver::new(two.clone()).solve(&mut problem);
    let mut fb = FallbackSolver::new(vec![starved.clone(), two]).unwrap();
    let r = fb.solve(&mut problem);
    assert_eq!(r.failed_attempts.len(), 2);
    let best = if r2.max_violation < first.max_violation
        || (r2.max_violation == first.max_violation && r2.cost < first.cost)
    {
        &r2
    } else {
        &first
    };
    assert_eq!(r.x, best.x);
    assert_eq!(r.status, best.status);
    assert_eq!(r.iterations, first.iterations + r2.iterations);

    // Invalid settings: BadProblem at once, the next settings are not tried.
    let bad = SqpSettings {
        mu_min: -1.0,
        ..SqpSettings::default()
    };
    let mut fb = FallbackSolver::new(vec![bad, full]).unwrap();
    let r = fb.solve(&mut problem);
    assert_eq!(r.status, Status::BadProblem);
    assert!(r.message.contains("mu_min"), "{}", r.message);
    assert!(r.failed_attempts.is_empty());
    assert_eq!(r.iterations, 0);
}

#[test]
fn recorded_iterates_are_the_accepted_steps_and_change_nothing_else() {
    let mut with_restoration = 0;
    for p in hock_schittkowski() {
        for s in all_settings() {
            let plain = SqpSolver::new(s.clone()).solve(&mut build_hs(&p));
            let traced = SqpSolver::new(SqpSettings {
                record_iterates: true,
                ..s.clone()
            })
            .solve(&mut build_hs(&p));
            let what = format!("{} with {}", p.name, label(&s));
            assert!(plain.iterates.is_empty(), "{what}");
            assert_eq!(plain.x, traced.x, "{what}");
            assert_eq!(plain.status, traced.status, "{what}");
            assert_eq!(plain.iterations, traced.iterations, "{what}");
            let it = &traced.iterates;
            let x0 = build_hs(&p).initial_point().to_vec();
            assert_eq!(it[0].x, x0, "{what}: x0 first");
            assert_eq!(it[0].iteration, 0, "{what}");
            // One iterate per accepted step: every accepted log line but the final
            // KKT test of a converged solve.
            let accepted = traced.log.iter().filter(|l| l.accepted).count();
            let steps = accepted - usize::from(traced.status.is_converged());
            assert_eq!(it.len(), 1 + steps, "{what}");
            assert!(
                it.windows(2).all(|w| w[0].iteration < w[1].iteration),
                "{what}"
            );
            assert!(
                it.iter().any(|i| i.x == traced.x),
                "{what}: x is on the path"
            );
            if traced.status.is_converged() {
                assert_eq!(it.last().unwrap().x, traced.x, "{what}: ends at x");
            }
            with_restoration += usize::from(it.iter().any(|i| i.phase == Phase::Restoration));
        }
    }
    assert!(with_restoration > 0, "some paths go through restoration");
}
