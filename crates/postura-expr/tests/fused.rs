//! The fused kernels of rigid attachments (closed-form Jacobians relative to a pose, dot
//! products written straight into the function's Jacobian): against finite differences,
//! against the unfused generic kernels on the same expressions, and `diff` (workspace
//! path) against the SQP function (direct rows), on a pose variable, a rotation variable,
//! a user function pose q ↦ T(q) and a generic composition of two pose variables.

mod common;
#[path = "../benches/shared/mod.rs"]
mod shared;

use common::Fixture;
use nalgebra::{DMatrix, Isometry3, Matrix6xX, Vector3};
use postura_expr::{
    Context, Coordinate, GraphFunction, Scalar, Transformation, Variable, VectorLike,
};
use postura_manifold::make;
use postura_sqp::{check_function_derivatives, Args, Function, VariableId};
use proptest::prelude::*;
use std::ops::Range;

/// The same Coordinate through a slice: no closed form, so every consumer uses the
/// generic kernels on materialised Jacobians.
fn unfused(c: &Coordinate) -> Coordinate {
    c.to_array().coordinate(0).unwrap()
}

fn pose(ctx: &Context, seed: u64, k: f64) -> Transformation {
    let f = seed as f64 * 0.29 + k;
    ctx.transformation(&Isometry3::new(
        Vector3::new(0.2 * f.sin(), -0.3 + 0.1 * k, 0.4 * f.cos()),
        Vector3::new(0.5 * f.cos(), 0.2 - k, 0.7 * (2.0 * f).sin()),
    ))
}

/// Scalars made of rigid attachments to `base` (a frame pose): eq. 25's four rows and
/// variants exercising every form (lever arms, chained attachments, applied points,
/// negated and scaled points, axis · axis), written fused or unfused.
fn rows(ctx: &Context, base: &Transformation, seed: u64, fused: bool) -> Vec<Scalar> {
    let u = |c: Coordinate| if fused { c } else { unfused(&c) };
    let (tc, tc2) = (pose(ctx, seed, 0.3), pose(ctx, seed, 1.1));
    let sole = base * &tc;
    let toe = &sole * &tc2;
    let floor = pose(ctx, seed, 2.0);
    let (ex, ey, ez) = (
        ctx.coordinate([1.0, 0.0, 0.0]),
        ctx.coordinate([0.0, 1.0, 0.0]),
        ctx.coordinate([0.0, 0.0, 1.0]),
    );
    let c = ctx.coordinate([0.3, -0.4, 0.8]);
    let o1 = u(sole.translation());
    let (x1, y1, z1) = (
        u(sole.rotate(&ex)),
        u(sole.rotate(&ey)),
        u(sole.rotate(&ez)),
    );
    let (o2, z2) = (floor.translation(), floor.rotate(&ez));
    let p = u(&sole * &c);
    let q = u(&toe * &c);
    let zt = u(toe.rotate(&c));
    vec![
        (&o2 - &o1).dot(&z1),
        z2.dot(&z1),
        z2.dot(&x1),
        z2.dot(&y1),
        z1.dot(&x1),
        (&o1 - &o2).dot(&c),
        c.dot(&p),
        (-&q).dot(&zt),
        (&p * 2.5).dot(&y1),
        (&q - &c).dot(&z2),
        (&c + &o1).dot(&zt),
    ]
}

/// Evaluates `f` at its variables' current values.
fn eval(f: &mut GraphFunction) -> (Vec<f64>, DMatrix<f64>) {
    let vars = f.graph_variables();
    let vals: Vec<Vec<f64>> = vars.iter().map(|v| v.value()).collect();
    let mut x = Vec::new();
    let mut ranges: Vec<Range<usize>> = Vec::new();
    for v in &vals {
        ranges.push(x.len()..x.len() + v.len());
        x.extend_from_slice(v);
    }
    let cols: usize = vars.iter().map(|v| v.manifold().tangent_size()).sum();
    let mut value = vec![0.0; f.output_size()];
    // Garbage in the output: every entry must be written.
    let mut j = DMatrix::from_element(f.output_size(), cols, f64::NAN);
    f.evaluate(Args::new(&x, &ranges), &mut value, Some(j.as_view_mut()));
    (value, j)
}

fn close(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs() / (1.0 + x.abs()))
        .fold(0.0, f64::max)
}

/// Fused vs unfused, both against finite differences, and `diff` against the function.
fn check_rows(ctx: &Context, fused: &[Scalar], plain: &[Scalar], extra: &[&dyn VectorLike]) {
    let stack = |r: &[Scalar]| {
        let mut parts: Vec<&dyn VectorLike> = r.iter().map(|s| s as &dyn VectorLike).collect();
        parts.extend_from_slice(extra);
        ctx.stack(&parts).unwrap()
    };
    let (ef, ep) = (stack(fused), stack(plain));
    let mut f = ctx.to_function(&ef, "fused").unwrap();
    let mut p = ctx.to_function(&ep, "unfused").unwrap();
    assert_eq!(f.graph_variables().len(), p.graph_variables().len());
    // The unfused version really takes the generic kernels (one per dot product).
    assert!(p.evaluated_nodes() >= f.evaluated_nodes() + fused.len() - 1);
    let ((vf, jf), (vp, jp)) = (eval(&mut f), eval(&mut p));
    assert!(jf.iter().all(|v| v.is_finite()), "unwritten Jacobian entry");
    assert!(close(&vf, &vp) < 1e-12, "values differ");
    let dj = close(jf.as_slice(), jp.as_slice());
    assert!(dj < 1e-12, "fused and unfused Jacobians differ by {dj:e}");
    // `diff` (workspace rows) against the function (direct rows), per variable.
    let mut c0 = 0;
    for v in f.graph_variables() {
        let d = ef.diff(&v);
        let w = d.ncols();
        let part = jf.columns(c0, w).into_owned();
        assert!(close(d.as_slice(), part.as_slice()) < 1e-12, "diff differs");
        c0 += w;
    }
    for g in [&mut f, &mut p] {
        let vars: Vec<Variable> = g.graph_variables();
        let manifolds: Vec<_> = vars.iter().map(|v| v.manifold()).collect();
        let values: Vec<Vec<f64>> = vars.iter().map(|v| v.value()).collect();
        let args: Vec<&[f64]> = values.iter().map(|v| v.as_slice()).collect();
        let rep = check_function_derivatives(g, &manifolds, &args, 1e-6).unwrap();
        assert!(
            rep.passes(1e-6),
            "max rel error {:.3e} at {:?}",
            rep.max_rel_error,
            rep.worst
        );
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 12, ..ProptestConfig::default() })]

    /// Base: a pose variable (and, mixed in, rows on another base and generic rows).
    #[test]
    fn fused_on_a_pose_variable(seed in 0u64..1_000_000) {
        let fx = Fixture::new(seed);
        let t1 = fx.t1.as_transformation().unwrap();
        let u = fx.u.as_coordinate().unwrap();
        let p = fx.p.as_coordinate().unwrap();
        let (a, b) = (rows(&fx.ctx, &t1, seed, true), rows(&fx.ctx, &t1, seed, false));
        // Generic rows in the same stack: copied rows next to direct ones.
        let z = (&t1 * &pose(&fx.ctx, seed, 0.3)).rotate(fx.ctx.coordinate([0.0, 0.0, 1.0]));
        let cross = z.cross(&u);
        check_rows(&fx.ctx, &a, &b, &[&cross, &p]);
        // Two bases in one function: rows on t2 too.
        let t2 = fx.t2.as_transformation().unwrap();
        let mut a2 = a.clone();
        a2.extend(rows(&fx.ctx, &t2, seed + 1, true));
        let mut b2 = b.clone();
        b2.extend(rows(&fx.ctx, &t2, seed + 1, false));
        check_rows(&fx.ctx, &a2, &b2, &[]);
    }

    /// Base: a rotation variable (vectors fixed in a rotating frame).
    #[test]
    fn fused_on_a_rotation_variable(seed in 0u64..1_000_000) {
        let fx = Fixture::new(seed);
        let r = fx.r.as_rotation().unwrap();
        let (c, d) = (fx.ctx.coordinate([0.3, -0.4, 0.8]), fx.ctx.coordinate([-1.0, 0.2, 0.5]));
        let (rc, rd) = (&r * &c, &r * &d);
        let a = vec![rc.dot(&d), d.dot(&rc), rc.dot(&rd), (&rc * -2.0).dot(&c)];
        let b = vec![
            unfused(&rc).dot(&d),
            d.dot(unfused(&rc)),
            unfused(&rc).dot(unfused(&rd)),
            (&unfused(&rc) * -2.0).dot(&c),
        ];
        check_rows(&fx.ctx, &a, &b, &[]);
    }

    /// Base: dense Jacobians, from a composition of two pose variables.
    #[test]
    fn fused_on_a_composed_pose(seed in 0u64..1_000_000) {
        let fx = Fixture::new(seed);
        let t = &fx.t1.as_transformation().unwrap() * &fx.t2.as_transformation().unwrap();
        let (a, b) = (rows(&fx.ctx, &t, seed, true), rows(&fx.ctx, &t, seed, false));
        check_rows(&fx.ctx, &a, &b, &[]);
    }
}

/// Base: a user function node q ↦ T(q) (6-joint leg, Jacobian in q's tangent space).
#[test]
fn fused_on_a_user_function_pose() {
    for (k, q) in shared::leg_iterates().iter().enumerate() {
        let ctx = Context::new();
        let qv = ctx
            .variable(VariableId(0), "q", make::real(shared::JOINTS), q)
            .unwrap();
        let foot: Transformation = ctx
            .variable_function(
                shared::LegNode(shared::Leg::new(), Matrix6xX::zeros(shared::JOINTS)),
                &[&qv],
            )
            .unwrap();
        let seed = k as u64 * 17;
        let (a, b) = (
            rows(&ctx, &foot, seed, true),
            rows(&ctx, &foot, seed, false),
        );
        check_rows(&ctx, &a, &b, &[]);
    }
}

/// The benchmark's graph functions against the hand-written constraint (eq. 25).
#[test]
fn planar_contact_matches_the_hand_written_one() {
    let check = |g: &mut dyn Function, h: &mut dyn Function, x: &[f64], cols: usize| {
        let ranges: Vec<Range<usize>> = std::iter::once(0..x.len()).collect();
        let (mut vg, mut vh) = (vec![0.0; 4], vec![0.0; 4]);
        let (mut jg, mut jh) = (DMatrix::zeros(4, cols), DMatrix::zeros(4, cols));
        g.evaluate(Args::new(x, &ranges), &mut vg, Some(jg.as_view_mut()));
        h.evaluate(Args::new(x, &ranges), &mut vh, Some(jh.as_view_mut()));
        assert!(close(&vg, &vh) < 1e-12);
        assert!(close(jg.as_slice(), jh.as_slice()) < 1e-12);
    };
    let xs = shared::pose_iterates();
    let mut g = shared::graph_on_pose(&xs[0]);
    let mut h = shared::HandWritten::new();
    for x in &xs {
        check(&mut g, &mut h, x, 6);
    }
    let qs = shared::leg_iterates();
    let mut g = shared::graph_on_leg(&qs[0]);
    let mut h = shared::HandLeg::new();
    for q in &qs {
        check(&mut g, &mut h, q, shared::JOINTS);
    }
}

/// A geometric function is evaluated from its arguments alone (the graph's values are
/// left as set); a function with user function nodes publishes its arguments to the
/// shared cache, and stays right when the two are interleaved.
#[test]
fn pure_functions_leave_the_graph_values() {
    let xs = shared::pose_iterates();
    let ctx = Context::new();
    let foot = ctx
        .variable(VariableId(0), "foot", make::pose(), &xs[0])
        .unwrap();
    let qs = shared::leg_iterates();
    let q = ctx
        .variable(VariableId(1), "q", make::real(shared::JOINTS), &qs[0])
        .unwrap();
    let leg: Transformation = ctx
        .variable_function(
            shared::LegNode(shared::Leg::new(), Matrix6xX::zeros(shared::JOINTS)),
            &[&q],
        )
        .unwrap();
    let mut pure = shared::graph_contact(&ctx, &foot.as_transformation().unwrap());
    let mut user = shared::graph_contact(&ctx, &leg);
    let mut hand = shared::HandLeg::new();
    let run = |f: &mut dyn Function, x: &[f64]| {
        let ranges: Vec<Range<usize>> = std::iter::once(0..x.len()).collect();
        let cols = if x.len() == 12 { 6 } else { x.len() };
        let mut v = vec![0.0; 4];
        let mut j = DMatrix::zeros(4, cols);
        f.evaluate(Args::new(x, &ranges), &mut v, Some(j.as_view_mut()));
        (v, j)
    };
    let before = foot.value();
    run(&mut pure, &xs[1]);
    assert_eq!(foot.value(), before);
    for k in [1, 0, 0, 1] {
        let (v, j) = run(&mut user, &qs[k]);
        assert_eq!(q.value(), qs[k]);
        run(&mut pure, &xs[k]);
        let (vh, jh) = run(&mut hand, &qs[k]);
        assert!(close(&v, &vh) < 1e-12 && close(j.as_slice(), jh.as_slice()) < 1e-12);
    }
}
