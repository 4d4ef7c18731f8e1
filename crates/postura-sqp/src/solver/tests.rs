//! Tests of the restoration phase and of the termination test on small constructed
//! problems, reading the solver's workspace.

use super::*;
use crate::problem::{Args, Function, ProblemBuilder};
use nalgebra::{DMatrix, DMatrixViewMut};
use postura_manifold::make;

const INF: f64 = f64::INFINITY;

/// ½ xᵀ A x + bᵀ x on R^n (A symmetric, row-major).
struct Quadratic {
    name: &'static str,
    a: Vec<Vec<f64>>,
    b: Vec<f64>,
}

impl Function for Quadratic {
    fn name(&self) -> &str {
        self.name
    }
    fn output_size(&self) -> usize {
        1
    }
    fn evaluate(&mut self, args: Args<'_>, v: &mut [f64], j: Option<DMatrixViewMut<'_, f64>>) {
        let x = args.get(0);
        let n = self.b.len();
        let ax: Vec<f64> = (0..n)
            .map(|i| (0..n).map(|k| self.a[i][k] * x[k]).sum())
            .collect();
        v[0] = (0..n).map(|i| 0.5 * x[i] * ax[i] + self.b[i] * x[i]).sum();
        if let Some(mut j) = j {
            for i in 0..n {
                j[(0, i)] = ax[i] + self.b[i];
            }
        }
    }
}

fn quad(name: &'static str, a: Vec<Vec<f64>>, b: Vec<f64>) -> Quadratic {
    Quadratic { name, a, b }
}

/// min x0² + x1² subject to x0 ≥ 5, from the origin.
fn far_half_plane() -> Problem {
    let mut b = ProblemBuilder::new();
    let x = b.add_variable("x", make::real(2), &[0.0, 0.0]).unwrap();
    let id = vec![vec![2.0, 0.0], vec![0.0, 2.0]];
    b.add_cost(quad("cost", id, vec![0.0, 0.0]), &[x]).unwrap();
    let zero = vec![vec![0.0; 2]; 2];
    b.add_constraint(quad("far", zero, vec![1.0, 0.0]), &[x], &[5.0], &[INF])
        .unwrap();
    b.build().unwrap()
}

/// Evaluates the problem at `x` into the workspace's current (or trial) buffers.
fn evaluate_at(solver: &mut SqpSolver, problem: &mut Problem, x: &[f64], trial: bool) {
    let ws = &mut solver.ws;
    let (xb, c, g, jac) = if trial {
        (
            &mut ws.x_trial,
            &mut ws.c_trial,
            &mut ws.g_trial,
            &mut ws.jac_trial,
        )
    } else {
        (&mut ws.x, &mut ws.c, &mut ws.g, &mut ws.jac)
    };
    xb.copy_from_slice(x);
    problem.evaluate_all(x, c, g, jac, None);
}

/// Issue 17.1: the secant pair of a restoration step sees the Lagrangian φ + λ_Fᵀc once.
/// With quadratic constraints, y = ∇L_R(x⁺) − ∇L_R(x) is exactly ∇²(φ + λ_Fᵀc) s.
#[test]
fn restoration_secant_pair_matches_the_hessian_of_phi_plus_lambda_c() {
    let mut b = ProblemBuilder::new();
    let x = b.add_variable("x", make::real(2), &[0.5, 0.3]).unwrap();
    let zero = vec![vec![0.0; 2]; 2];
    b.add_cost(quad("cost", zero, vec![1.0, 0.0]), &[x])
        .unwrap();
    // c0 = x0² + x1² ≥ 4 (relaxed: I_l), c1 = x0 x1 ≤ 0.5 (kept, multiplier 0.7).
    let a0 = vec![vec![2.0, 0.0], vec![0.0, 2.0]];
    let a1 = vec![vec![0.0, 1.0], vec![1.0, 0.0]];
    b.add_constraint(quad("disc", a0.clone(), vec![0.0; 2]), &[x], &[4.0], &[INF])
        .unwrap();
    b.add_constraint(
        quad("saddle", a1.clone(), vec![0.0; 2]),
        &[x],
        &[-INF],
        &[0.5],
    )
    .unwrap();
    let mut p = b.build().unwrap();
    let mut solver = SqpSolver::new(SqpSettings::default());
    solver.ws.prepare(&p);
    let (x0, x1) = ([0.5, 0.3], [0.7, 0.1]);
    evaluate_at(&mut solver, &mut p, &x0, false);
    evaluate_at(&mut solver, &mut p, &x1, true);
    let sets = RestorationSets {
        lower: vec![0],
        upper: vec![],
    };
    solver.ws.lambda_qp.copy_from_slice(&[0.0, 0.7]);
    solver.restoration_multipliers();
    solver.restoration_gradient(&p, &sets, false);
    solver.restoration_gradient(&p, &sets, true);
    solver.lagrangian_gradients(&p, true);
    let s = [x1[0] - x0[0], x1[1] - x0[1]];
    // ∇²φ = −∇²c0 (φ = 4 − c0), plus 0.7 ∇²c1.
    for i in 0..2 {
        let exact: f64 = (0..2).map(|k| (-a0[i][k] + 0.7 * a1[i][k]) * s[k]).sum();
        let y = solver.ws.grad_l_new[i] - solver.ws.grad_l[i];
        assert!((y - exact).abs() < 1e-12, "y[{i}] = {y}, exact {exact}");
    }
}

/// Issue 17.2: a corrected trial in restoration is judged on (φ, v_F) like every other
/// restoration trial, not on the total violation.
#[test]
fn restoration_soc_trial_is_judged_on_phi_and_the_kept_violation() {
    let mut b = ProblemBuilder::new();
    let x = b.add_variable("x", make::real(2), &[0.0, 0.0]).unwrap();
    let zero = vec![vec![0.0; 2]; 2];
    b.add_cost(quad("cost", zero.clone(), vec![0.0, 1.0]), &[x])
        .unwrap();
    b.add_constraint(
        quad("far", zero.clone(), vec![1.0, 0.0]),
        &[x],
        &[5.0],
        &[INF],
    )
    .unwrap();
    b.add_constraint(quad("cap", zero, vec![0.0, 1.0]), &[x], &[-INF], &[1.0])
        .unwrap();
    let mut p = b.build().unwrap();
    let mut solver = SqpSolver::new(SqpSettings::default());
    solver.ws.prepare(&p);
    evaluate_at(&mut solver, &mut p, &[1.0, 2.0], true);
    let sets = RestorationSets {
        lower: vec![0],
        upper: vec![],
    };
    solver.current_sets = Some(sets.clone());
    // Total violation 4 + 1; φ = 4, v_F = 1 (only the kept row "cap").
    let evaluated = (2.0, 5.0);
    let pair = solver.soc_trial_pair(&p, QpKind::Restoration, evaluated);
    assert_eq!(pair, (4.0, 1.0));
    assert_eq!(
        pair,
        restoration::restoration_pair(&solver.ws.c_trial, &p, &sets)
    );
    assert_eq!(
        solver.soc_trial_pair(&p, QpKind::Main, evaluated),
        evaluated
    );
}

/// Issue 17.3: after a restoration phase the cost terms' gradients at x are fresh, so the
/// first individual main-phase update uses them. The solve is stopped right after the
/// phase by the iteration limit.
#[test]
fn cost_gradients_are_fresh_after_restoration() {
    let mut stopped_after_restoration = 0;
    for max_iterations in 2..12 {
        let mut p = far_half_plane();
        let settings = SqpSettings {
            hessian_mode: HessianMode::Individual,
            max_iterations,
            ..SqpSettings::default()
        };
        let mut solver = SqpSolver::new(settings);
        let r = solver.solve(&mut p);
        let last = r.log.last().expect("log");
        if !(r.status == Status::MaxIterations && last.phase == Phase::Restoration) {
            continue;
        }
        stopped_after_restoration += 1;
        let ws = &solver.ws;
        let (mut c, mut g) = (vec![0.0; ws.m], vec![0.0; ws.n]);
        let mut jac = DMatrix::zeros(ws.m, ws.n);
        let mut grads = DMatrix::zeros(ws.n, 1);
        p.evaluate_all(&ws.x, &mut c, &mut g, &mut jac, Some(&mut grads));
        assert_eq!(ws.x, r.x, "the returned point is the current one");
        assert_eq!(
            ws.cost_grads, grads,
            "max_iterations {max_iterations}: stale"
        );
    }
    assert!(
        stopped_after_restoration > 0,
        "no run stopped after restoration"
    );
}

/// Issue 17.4: complementarity is (16) as written: a multiplier on a row inactive by more
/// than τ_x counts in full, whatever its distance to the bound.
#[test]
fn complementarity_counts_the_whole_multiplier_of_an_inactive_row() {
    let (l, u) = ([0.0, 0.0, -INF], [1.0, 1.0, 2.0]);
    let c = [0.3, 0.0, 2.0];
    // Row 0 inactive with λ = 0.5; row 1 at its lower bound with λ ≤ 0 (allowed); row 2
    // at its upper bound with λ ≥ 0 (allowed).
    assert_eq!(
        termination::complementarity(&c, &l, &u, &[0.5, -3.0, 2.0], 1e-8),
        0.5
    );
    // Wrong signs at active bounds count too.
    assert_eq!(
        termination::complementarity(&c, &l, &u, &[0.0, 0.25, -0.75], 1e-8),
        0.75
    );
}

/// Issue 17.4: a point where (16) holds only because τ_λ scales with a multiplier of 1e10
/// is not reported as converged, and the unscaled residuals say why.
#[test]
fn huge_multipliers_are_not_reported_as_converged() {
    // x = 1 on R, cost 12 x, constraint 1e-9 x ≥ 1e-9 active with a multiplier −1e10.
    let mut b = ProblemBuilder::new();
    let x = b.add_variable("x", make::real(1), &[1.0]).unwrap();
    b.add_cost(quad("cost", vec![vec![0.0]], vec![12.0]), &[x])
        .unwrap();
    b.add_constraint(
        quad("wall", vec![vec![0.0]], vec![1e-9]),
        &[x],
        &[1e-9],
        &[INF],
    )
    .unwrap();
    let mut p = b.build().unwrap();
    let mut solver = SqpSolver::new(SqpSettings::default());
    solver.ws.prepare(&p);
    evaluate_at(&mut solver, &mut p, &[1.0], false);
    solver.ws.z.fill(0.0);
    // ∇f + Jᵀλ = 12 + 1e-9 · (−1e10) = 2: stationarity 2 ≤ τ_λ = 1e-6 (1 + 1e10), but not
    // with ‖λ‖∞ capped at 1e6 (τ ≈ 1).
    solver.ws.lambda_qp[0] = -1e10;
    let kkt = solver.kkt(&p);
    assert!((kkt.stationarity - 2.0).abs() < 1e-6, "{kkt:?}");
    assert_eq!(kkt.max_multiplier, 1e10);
    assert_eq!(
        solver.kkt_test(&kkt),
        Some(Status::ConvergedLargeMultipliers)
    );
    assert!(!Status::ConvergedLargeMultipliers.is_certified());
    assert!(Status::ConvergedLargeMultipliers.is_converged());
    // The same residual with a modest multiplier is simply not converged.
    solver.ws.lambda_qp[0] = -1e3;
    let kkt = solver.kkt(&p);
    assert_eq!(solver.kkt_test(&kkt), None);
}

/// Issue 17.5: a restoration phase ends at a point acceptable to the main filter
/// (Fletcher–Leyffer), which keeps its entries.
#[test]
fn restoration_ends_at_a_point_the_main_filter_accepts() {
    let mut p = far_half_plane();
    let mut solver = SqpSolver::new(SqpSettings::default());
    let mut st = solver.start(&mut p, None).map_err(|r| r.message).unwrap();
    // An entry that the first point where QP (18) is feasible again, x0 = 3 (f = 9,
    // v = 2), does not pass.
    st.filter.add(5.0, 0.5);
    st.iterations = 1;
    assert!(
        solver.main_qp(&p, &mut st).is_some(),
        "the main QP is infeasible"
    );
    let (sets, resume) = st.restoration.take().expect("restoration sets");
    solver
        .restoration(&mut p, &mut st, sets, resume)
        .expect("restoration succeeds");
    assert!(st.filter.accepts(st.f, st.v), "({}, {})", st.f, st.v);
    assert_eq!(st.filter.entries(), &[(5.0, 0.5)]);
    assert!(solver.ws.x[0] > 3.0, "x = {:?}", solver.ws.x);
}

/// Issue 17.6: a short restoration step limited by the trust radius is not a stationary
/// point of φ: the phase goes on, the radius grows, and the solve converges.
#[test]
fn short_restoration_steps_at_a_binding_radius_do_not_stop_the_phase() {
    let mut p = far_half_plane();
    let settings = SqpSettings {
        rho_initial: 5e-9,
        rho_min: 1e-10,
        ..SqpSettings::default()
    };
    let r = SqpSolver::new(settings).solve(&mut p);
    assert_eq!(r.status, Status::Converged, "{}", r.message);
    assert!(
        (r.x[0] - 5.0).abs() < 1e-6 && r.x[1].abs() < 1e-6,
        "{:?}",
        r.x
    );
    assert!(r.restoration_iterations > 0);
}

/// Issue 17.6: at a radius so small that the model decrease of the restoration step is
/// below the "stalled" threshold, the step is still cut by the radius: the phase goes on
/// (the radius doubles at each accepted step) and the solve converges.
#[test]
fn vanishing_model_decrease_at_a_binding_radius_does_not_stop_the_phase() {
    let mut p = far_half_plane();
    let settings = SqpSettings {
        rho_initial: 1e-14,
        rho_min: 1e-16,
        ..SqpSettings::default()
    };
    let r = SqpSolver::new(settings).solve(&mut p);
    assert_eq!(r.status, Status::Converged, "{}", r.message);
    assert!(
        (r.x[0] - 5.0).abs() < 1e-6 && r.x[1].abs() < 1e-6,
        "{:?}",
        r.x
    );
    assert!(
        r.restoration_iterations > 40,
        "{}",
        r.restoration_iterations
    );
}

/// Issue 17.2: a second-order correction in restoration is accepted or rejected on the
/// phase's own measures (φ, v_F). From x = 0 on the half-plane x0 ≥ 5 (relaxed), the
/// corrected step reaches φ = 4 with no kept row violated; the restoration filter holds
/// (3, 0.5), which the pair (4, 0) passes (less violation) and (4, total violation 4)
/// does not.
#[test]
fn restoration_soc_is_accepted_on_phi_and_the_kept_violation() {
    let mut p = far_half_plane();
    let mut solver = SqpSolver::new(SqpSettings::default());
    solver.ws.prepare(&p);
    evaluate_at(&mut solver, &mut p, &[0.0, 0.0], false);
    let sets = RestorationSets {
        lower: vec![0],
        upper: vec![],
    };
    solver.current_sets = Some(sets.clone());
    let hess = solver.make_restoration_hessian(&p);
    let mut stats = SolveStats::default();
    let req = QpRequest {
        kind: QpKind::Restoration,
        rho: 1.0,
        sets: Some(&sets),
        soc_shift: None,
    };
    assert_eq!(
        solver.assemble_and_solve(&p, &hess, req, &mut stats),
        QpOutcome::Optimal
    );
    solver.restoration_multipliers();
    assert!((solver.ws.z[0] - 1.0).abs() < 1e-9, "z = {:?}", solver.ws.z);
    assert!(solver
        .evaluate_trial(&mut p, false, &mut stats, false)
        .is_some());
    let current = restoration::restoration_pair(&solver.ws.c, &p, &sets);
    assert_eq!(current, (5.0, 0.0));
    let mut filter = Filter::new(SqpSettings::default().filter_margin, INF);
    filter.add(3.0, 0.5);
    let ctx = SocContext {
        kind: QpKind::Restoration,
        rho: 1.0,
        filter: &filter,
        current,
        individual: false,
    };
    let soc = solver
        .try_soc(&mut p, &hess, &ctx, &mut stats)
        .expect("the corrected QP is solved")
        .expect("the corrected trial is accepted on (φ, v_F)");
    assert!(
        (soc.pair.0 - 4.0).abs() < 1e-9 && soc.pair.1 == 0.0,
        "{:?}",
        soc.pair
    );
    // The total violation at the corrected trial is φ's row's: 4.
    let total = termination::violation(&solver.ws.c_trial, p.lower(), p.upper());
    assert!((total - 4.0).abs() < 1e-9, "{total}");
    assert!(!filter.accepts(soc.pair.0, total));
}

/// Issue 17.1, individual restoration Hessian: after one update on quadratic rows, the
/// assembled approximation maps s to ∇²(φ + λ_Fᵀc) s plus the proximal floor. φ's
/// curvature comes from its own term only; the relaxed row, whose QP multiplier is 0,
/// adds nothing (with the −1 of (20) in λ it added ∇²φ s a second time).
#[test]
fn individual_restoration_hessian_counts_phi_once() {
    let mut b = ProblemBuilder::new();
    let x = b.add_variable("x", make::real(2), &[0.5, 0.3]).unwrap();
    let zero = vec![vec![0.0; 2]; 2];
    b.add_cost(quad("cost", zero, vec![1.0, 0.0]), &[x])
        .unwrap();
    // c0 = −(x0² + x1²) ≥ −0.25 (relaxed: I_l, φ = x0² + x1² − 0.25), c1 = x0² + x1² ≤ 10
    // (kept, multiplier 0.7).
    let a0 = vec![vec![-2.0, 0.0], vec![0.0, -2.0]];
    let a1 = vec![vec![2.0, 0.0], vec![0.0, 2.0]];
    b.add_constraint(
        quad("cap", a0.clone(), vec![0.0; 2]),
        &[x],
        &[-0.25],
        &[INF],
    )
    .unwrap();
    b.add_constraint(
        quad("disc", a1.clone(), vec![0.0; 2]),
        &[x],
        &[-INF],
        &[10.0],
    )
    .unwrap();
    let mut p = b.build().unwrap();
    let settings = SqpSettings {
        restoration_hessian_mode: HessianMode::Individual,
        ..SqpSettings::default()
    };
    let mut solver = SqpSolver::new(settings);
    solver.ws.prepare(&p);
    let mut hess = solver.make_restoration_hessian(&p);
    // The floor: a fresh approximation assembled with λ = 0 is (1 + 1e-3) diag₀.
    let n = 2;
    let mut fresh = DMatrix::zeros(n, n);
    hess.assemble(&[0.0, 0.0], &mut fresh);
    let (x0, x1) = ([0.5, 0.3], [0.7, 0.1]);
    let s = [x1[0] - x0[0], x1[1] - x0[1]];
    evaluate_at(&mut solver, &mut p, &x0, false);
    evaluate_at(&mut solver, &mut p, &x1, true);
    solver.ws.z.copy_from_slice(&s);
    let sets = RestorationSets {
        lower: vec![0],
        upper: vec![],
    };
    solver.ws.lambda_qp.copy_from_slice(&[0.0, 0.7]);
    solver.restoration_multipliers();
    solver.restoration_gradient(&p, &sets, false);
    solver.restoration_gradient(&p, &sets, true);
    let kind = TrialKind {
        soc: false,
        restoration: true,
    };
    let mut stats = SolveStats::default();
    solver.accept_trial(&mut p, &mut hess, kind, &mut stats, None);
    assert_eq!(solver.ws.x, x1.to_vec());
    let mut h = DMatrix::zeros(n, n);
    hess.assemble(&solver.ws.lambda_rest, &mut h);
    for i in 0..n {
        let floor = 1e-3 / (1.0 + 1e-3) * fresh[(i, i)] * s[i];
        let exact: f64 = (0..n).map(|k| (-a0[i][k] + 0.7 * a1[i][k]) * s[k]).sum();
        let hs: f64 = (0..n).map(|k| h[(i, k)] * s[k]).sum();
        assert!(
            (hs - exact - floor).abs() < 1e-10,
            "(H s)[{i}] = {hs}, exact {exact} + floor {floor}"
        );
    }
}

/// Hock–Schittkowski 61 from x0 = 0: restoration reaches x₂ = x₃ = 0, a stationary point
/// of the violation that is a saddle. Without probes it is reported as a restoration
/// failure; the probes find that φ falls away from it and the solve converges to a
/// feasible KKT point (through the `.nl` interface, the published optimum: see the
/// Hock–Schittkowski suite).
#[test]
fn restoration_probes_leave_a_saddle_of_the_violation() {
    let build = || {
        let mut b = ProblemBuilder::new();
        let x = b.add_variable("x", make::real(3), &[0.0; 3]).unwrap();
        let diag = |d: [f64; 3]| {
            (0..3)
                .map(|i| (0..3).map(|k| if i == k { d[i] } else { 0.0 }).collect())
                .collect::<Vec<Vec<f64>>>()
        };
        let cost = quad("cost", diag([8.0, 4.0, 4.0]), vec![-33.0, 16.0, -24.0]);
        b.add_cost(cost, &[x]).unwrap();
        // 3 x1 − 2 x2² = 7 and 4 x1 − x3² = 11.
        let c1 = quad("c1", diag([0.0, -4.0, 0.0]), vec![3.0, 0.0, 0.0]);
        b.add_constraint(c1, &[x], &[7.0], &[7.0]).unwrap();
        let c2 = quad("c2", diag([0.0, 0.0, -2.0]), vec![4.0, 0.0, 0.0]);
        b.add_constraint(c2, &[x], &[11.0], &[11.0]).unwrap();
        b.build().unwrap()
    };
    let without = SqpSettings {
        restoration_saddle_probes: 0,
        ..SqpSettings::default()
    };
    let r = SqpSolver::new(without).solve(&mut build());
    assert_eq!(r.status, Status::RestorationFailure);
    assert!(r.x[1].abs() < 1e-12 && r.x[2].abs() < 1e-12, "{:?}", r.x);
    let r = SqpSolver::new(SqpSettings::default()).solve(&mut build());
    assert!(r.status.is_converged(), "{:?}", r.status);
    let x = &r.x;
    assert!((3.0 * x[0] - 2.0 * x[1] * x[1] - 7.0).abs() < 1e-7, "{x:?}");
    assert!((4.0 * x[0] - x[2] * x[2] - 11.0).abs() < 1e-7, "{x:?}");
    assert!(
        x[1].abs() > 0.1 || x[2].abs() > 0.1,
        "left the saddle: {x:?}"
    );
}
