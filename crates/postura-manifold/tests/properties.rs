//! Property tests of every manifold, products included.

use nalgebra::DMatrix;
use postura_manifold::*;
use proptest::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn manifolds() -> Vec<ManifoldRef> {
    use make::*;
    vec![
        real(4),
        so3(),
        s2(),
        s2_embedded(),
        pose(),
        product(vec![real(2), so3(), s2()]),
        product(vec![pose(), product(vec![real(1), s2()]), so3()]),
        power(product(vec![real(1), s2()]), 3),
        product(vec![s2_embedded(), real(2), s2()]),
    ]
}

/// A random point and a random tangent vector inside `scale` times the validity box.
fn sample(m: &dyn Manifold, seed: u64, scale: f64) -> (Vec<f64>, Vec<f64>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut x = vec![0.0; m.repr_size()];
    m.random_point(&mut rng, &mut x);
    let n = m.tangent_size();
    let (mut lo, mut hi) = (vec![0.0; n], vec![0.0; n]);
    m.validity_box(&x, &mut lo, &mut hi);
    let mut z = vec![0.0; n];
    use rand::Rng;
    for i in 0..n {
        let w = hi[i].min(3.0).min(-lo[i]);
        z[i] = scale * w * rng.gen_range(-1.0..1.0);
    }
    m.project_tangent(&x, &mut z);
    // Projection can leave the box only by shrinking, so z stays inside it.
    (x, z)
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(p, q)| (p - q).abs())
        .fold(0.0, f64::max)
}

fn retract(m: &dyn Manifold, x: &[f64], z: &[f64]) -> Vec<f64> {
    let mut y = vec![0.0; m.repr_size()];
    m.retract(x, z, &mut y);
    y
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn retraction_at_zero_is_identity(seed in any::<u64>()) {
        for m in manifolds() {
            let (x, _) = sample(&*m, seed, 1.0);
            let y = retract(&*m, &x, &vec![0.0; m.tangent_size()]);
            prop_assert!(max_abs_diff(&x, &y) < 1e-14, "{}", m.name());
        }
    }

    #[test]
    fn retraction_lands_on_manifold(seed in any::<u64>()) {
        for m in manifolds() {
            let (x, z) = sample(&*m, seed, 1.0);
            let y = retract(&*m, &x, &z);
            prop_assert!(m.validate_point(&y, 1e-12).is_ok(), "{}: {:?}", m.name(), m.check_point(&y, 1e-12));
        }
    }

    #[test]
    fn local_rigidity(seed in any::<u64>()) {
        // d/dt φ_x(t z)|₀ = z, read in the representation space through the retraction
        // Jacobian D: (φ_x(hz) − φ_x(−hz)) / 2h = D z.
        for m in manifolds() {
            let (x, z) = sample(&*m, seed, 0.5);
            let h = 1e-6;
            let zp: Vec<f64> = z.iter().map(|v| v * h).collect();
            let zm: Vec<f64> = z.iter().map(|v| -v * h).collect();
            let (yp, ym) = (retract(&*m, &x, &zp), retract(&*m, &x, &zm));
            let fd: Vec<f64> = yp.iter().zip(&ym).map(|(a, b)| (a - b) / (2.0 * h)).collect();
            let d = m.try_retraction_jacobian(&x).unwrap();
            let dz = &d * nalgebra::DVector::from_column_slice(&z);
            prop_assert!(max_abs_diff(&fd, dz.as_slice()) < 1e-7, "{}", m.name());
            // And the velocity read back in the tangent space through the pseudo-log is z.
            let back = m.try_log(&x, &yp).unwrap();
            let back: Vec<f64> = back.iter().map(|v| v / h).collect();
            prop_assert!(max_abs_diff(&back, &z) < 1e-6, "{}", m.name());
        }
    }

    #[test]
    fn retraction_jacobian_matches_finite_differences(seed in any::<u64>()) {
        for m in manifolds() {
            let (x, _) = sample(&*m, seed, 1.0);
            let n = m.tangent_size();
            let d = m.try_retraction_jacobian(&x).unwrap();
            let h = 1e-6;
            for j in 0..n {
                let mut e = vec![0.0; n];
                e[j] = h;
                let yp = retract(&*m, &x, &e);
                e[j] = -h;
                let ym = retract(&*m, &x, &e);
                for i in 0..m.repr_size() {
                    let fd = (yp[i] - ym[i]) / (2.0 * h);
                    prop_assert!((fd - d[(i, j)]).abs() < 1e-7, "{} ({i},{j})", m.name());
                }
            }
        }
    }

    #[test]
    fn applied_jacobian_equals_product_with_d(seed in any::<u64>()) {
        for m in manifolds() {
            let (x, _) = sample(&*m, seed, 1.0);
            let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5555);
            use rand::Rng;
            let rows = 5;
            let jac = DMatrix::from_fn(rows, m.repr_size(), |_, _| rng.gen_range(-1.0..1.0));
            let d = m.try_retraction_jacobian(&x).unwrap();
            let expected = &jac * &d;
            let mut out = DMatrix::zeros(rows, m.tangent_size());
            m.apply_retraction_jacobian(&x, jac.as_view(), out.as_view_mut());
            prop_assert!((out - expected).amax() < 1e-12, "{}", m.name());
        }
    }

    #[test]
    fn transport_then_inverse_is_identity(seed in any::<u64>()) {
        for m in manifolds() {
            let (x, z) = sample(&*m, seed, 1.0);
            let (_, mut v) = sample(&*m, seed.wrapping_add(1), 1.0);
            m.project_tangent(&x, &mut v);
            let v0 = v.clone();
            m.transport(&x, &z, &mut v);
            // The transported vector is tangent at y = x ⊕ z, with the same norm (isometry).
            let y = retract(&*m, &x, &z);
            let mut vt = v.clone();
            m.project_tangent(&y, &mut vt);
            prop_assert!(max_abs_diff(&vt, &v) < 1e-12, "{}: not tangent at y", m.name());
            let n0: f64 = v0.iter().map(|a| a * a).sum();
            let n1: f64 = v.iter().map(|a| a * a).sum();
            prop_assert!((n0 - n1).abs() < 1e-12 * (1.0 + n0), "{}", m.name());
            m.inverse_transport(&x, &z, &mut v);
            prop_assert!(max_abs_diff(&v, &v0) < 1e-12, "{}", m.name());
        }
    }

    #[test]
    fn matrix_transport_matches_vector_transport(seed in any::<u64>()) {
        // H̃ u = T(H T⁻¹ u) for u at y.
        for m in manifolds() {
            let (x, z) = sample(&*m, seed, 1.0);
            let n = m.tangent_size();
            let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xabc);
            use rand::Rng;
            let h = DMatrix::from_fn(n, n, |_, _| rng.gen_range(-1.0..1.0));
            let mut ht = h.clone();
            let mut scratch = vec![0.0; n];
            transport_matrix(&*m, &x, &z, &mut ht, &mut scratch);
            let u: Vec<f64> = (0..n).map(|_| rng.gen_range(-1.0..1.0)).collect();
            let mut w = u.clone();
            m.inverse_transport(&x, &z, &mut w);
            let hw = &h * nalgebra::DVector::from_column_slice(&w);
            let mut expected = hw.as_slice().to_vec();
            m.transport(&x, &z, &mut expected);
            let got = &ht * nalgebra::DVector::from_column_slice(&u);
            prop_assert!(max_abs_diff(got.as_slice(), &expected) < 1e-11, "{}", m.name());
        }
    }

    #[test]
    fn blockwise_matrix_transport_matches_whole_vector_transport(seed in any::<u64>()) {
        // A nested, heterogeneous product: identity and non-identity transports side by side.
        use make::*;
        let p = CartesianProduct::new(vec![
            real(2),
            s2(),
            pose(),
            product(vec![s2(), real(1), so3()]),
            s2_embedded(),
            s2(),
        ]);
        let (x, z) = sample(&p, seed, 1.0);
        let n = p.tangent_size();
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed);
        use rand::Rng;
        let h = DMatrix::from_fn(n, n, |_, _| rng.gen_range(-1.0..1.0));
        let mut whole = h.clone();
        let mut scratch = vec![0.0; n];
        transport_matrix(&p, &x, &z, &mut whole, &mut scratch);
        let mut blocks = h.clone();
        let mut scratch = Vec::new();
        p.transport_matrix_blockwise(&x, &z, &mut blocks, &mut scratch);
        prop_assert!((&whole - &blocks).abs().max() < 1e-12);
        prop_assert!((&blocks - &h).abs().max() > 1e-6, "the transport moved nothing");
    }

    #[test]
    fn row_transport_of_an_inverse_factor_gives_the_transported_inverse(seed in any::<u64>()) {
        // J Jᵀ = H⁻¹ and isometric transports: (T J)(T J)ᵀ = (T H Tᵀ)⁻¹.
        use make::*;
        let p = CartesianProduct::new(vec![
            s2(),
            real(2),
            pose(),
            product(vec![s2(), real(1), so3()]),
            s2(),
        ]);
        let (x, z) = sample(&p, seed, 1.0);
        let n = p.tangent_size();
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xfac7);
        use rand::Rng;
        let j = DMatrix::from_fn(n, n, |r, c| {
            rng.gen_range(-0.3..0.3) + if r == c { 2.0 } else { 0.0 }
        });
        let h = (&j * j.transpose()).try_inverse().unwrap();
        let mut th = h.clone();
        let mut scratch = Vec::new();
        p.transport_matrix_blockwise(&x, &z, &mut th, &mut scratch);
        let mut tj = j.clone();
        p.transport_rows_blockwise(&x, &z, &mut tj, &mut scratch);
        let back = (&tj * tj.transpose()) * &th;
        prop_assert!((back - DMatrix::identity(n, n)).abs().max() < 1e-9);
        prop_assert!((&tj - &j).abs().max() > 1e-6, "the transport moved nothing");
    }

    #[test]
    fn log_inverts_retraction_in_validity_box(seed in any::<u64>()) {
        for m in manifolds() {
            let (x, z) = sample(&*m, seed, 0.999);
            let y = retract(&*m, &x, &z);
            let back = m.try_log(&x, &y).unwrap();
            prop_assert!(max_abs_diff(&back, &z) < 1e-9, "{}: {:?} vs {:?}", m.name(), back, z);
            let d = m.try_distance(&x, &y).unwrap();
            prop_assert!(d >= 0.0 && d.is_finite());
            prop_assert!(m.try_distance(&x, &x).unwrap() < 1e-7);
        }
    }

    #[test]
    fn projection_is_idempotent_and_lands_on_manifold(seed in any::<u64>()) {
        for m in manifolds() {
            let (x, _) = sample(&*m, seed, 1.0);
            let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x77);
            use rand::Rng;
            let e: Vec<f64> = x.iter().map(|v| v + 0.1 * rng.gen_range(-1.0..1.0)).collect();
            let p = m.try_project(&e).unwrap();
            prop_assert!(m.validate_point(&p, 1e-12).is_ok(), "{}", m.name());
            let pp = m.try_project(&p).unwrap();
            prop_assert!(max_abs_diff(&p, &pp) < 1e-12, "{}", m.name());
            let px = m.try_project(&x).unwrap();
            prop_assert!(max_abs_diff(&px, &x) < 1e-12, "{}", m.name());
        }
    }

    #[test]
    fn tangent_constraints_hold_for_tangent_vectors(seed in any::<u64>()) {
        for m in manifolds() {
            let (x, z) = sample(&*m, seed, 1.0);
            let k = m.tangent_constraint_count();
            prop_assert_eq!(m.dim() + k, m.tangent_size());
            let mut c = DMatrix::zeros(k, m.tangent_size());
            m.tangent_constraints(&x, c.as_view_mut());
            let r = &c * nalgebra::DVector::from_column_slice(&z);
            prop_assert!(r.amax() < 1e-12, "{}", m.name());
        }
    }
}

#[test]
fn product_views_address_the_right_slices() {
    let p = CartesianProduct::new(vec![
        make::real(2),
        make::so3(),
        make::s2_embedded(),
        make::real(1),
    ]);
    assert_eq!(p.repr_size(), 2 + 9 + 3 + 1);
    assert_eq!(p.tangent_size(), 2 + 3 + 3 + 1);
    assert_eq!(p.dim(), 2 + 3 + 2 + 1);
    assert_eq!(p.tangent_constraint_count(), 1);
    let x: Vec<f64> = (0..p.repr_size()).map(|i| i as f64).collect();
    assert_eq!(p.sub_point(&x, 0), &[0.0, 1.0]);
    assert_eq!(p.sub_point(&x, 1), &x[2..11]);
    assert_eq!(p.sub_point(&x, 2), &[11.0, 12.0, 13.0]);
    assert_eq!(p.sub_point(&x, 3), &[14.0]);
    assert_eq!(p.tangent_range(2), 5..8);
    assert_eq!(p.tangent_constraint_range(2), 0..1);
    // A step on one factor moves only that factor.
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut x = vec![0.0; p.repr_size()];
    p.random_point(&mut rng, &mut x);
    let mut z = vec![0.0; p.tangent_size()];
    z[3] = 0.3;
    let y = p.try_retract(&x, &z).unwrap();
    assert_eq!(p.sub_point(&y, 0), p.sub_point(&x, 0));
    assert_ne!(p.sub_point(&y, 1), p.sub_point(&x, 1));
    assert_eq!(p.sub_point(&y, 2), p.sub_point(&x, 2));
    assert_eq!(p.sub_point(&y, 3), p.sub_point(&x, 3));
    assert_eq!(p.name(), "R^2 x SO(3) x S^2[R^3] x R^1");
    let q = CartesianProduct::new(vec![make::real(2), make::s2(), make::so3()]);
    assert_eq!(
        (q.repr_size(), q.tangent_size(), q.dim()),
        (2 + 3 + 9, 2 + 2 + 3, 7)
    );
    assert_eq!(q.tangent_constraint_count(), 0);
    assert_eq!(q.tangent_range(1), 2..4);
}

#[test]
fn bad_sizes_and_points_give_typed_errors() {
    let m = make::pose();
    let err = m.try_retract(&[0.0; 5], &[0.0; 6]).unwrap_err();
    assert_eq!(
        err,
        ManifoldError::BadSize {
            manifold: "R^3 x SO(3)".into(),
            what: "point x",
            expected: 12,
            got: 5
        }
    );
    assert!(err.to_string().contains("expected 12"));
    let mut x = vec![0.0; 12];
    m.identity(&mut x);
    assert!(m.try_retract(&x, &[0.0; 4]).is_err());
    assert!(m
        .try_retract(&x, &[0.0, 0.0, f64::NAN, 0.0, 0.0, 0.0])
        .is_err());
    x[3] = 2.0; // R[0][0] = 2: not a rotation
    let err = m.validate_point(&x, 1e-9).unwrap_err();
    assert!(matches!(err, ManifoldError::NotOnManifold { .. }), "{err}");
    assert!(make::s2().validate_point(&[1.0, 1.0, 0.0], 1e-9).is_err());
    assert!(make::s2().validate_point(&[1.0, 0.0], 1e-9).is_err());
}

#[test]
fn so3_log_is_accurate_near_pi_and_zero() {
    let m = SO3;
    let mut id = vec![0.0; 9];
    m.identity(&mut id);
    for &theta in &[1e-9, 1e-5, 0.5, 3.0, std::f64::consts::PI - 1e-7] {
        let axis = nalgebra::Vector3::new(0.3, -0.5, 0.8).normalize();
        let w = axis * theta;
        let y = m.try_retract(&id, w.as_slice()).unwrap();
        let back = m.try_log(&id, &y).unwrap();
        let err = max_abs_diff(&back, w.as_slice());
        assert!(err < 1e-7 * (1.0 + theta), "theta {theta}: err {err}");
    }
}

#[test]
fn random_rotations_look_uniform() {
    // The mean of a uniform rotation matrix is 0; a biased sampler shows up here.
    let m = SO3;
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut mean = [0.0; 9];
    let k = 4000;
    let mut x = [0.0; 9];
    for _ in 0..k {
        m.random_point(&mut rng, &mut x);
        for (a, b) in mean.iter_mut().zip(&x) {
            *a += b / k as f64;
        }
    }
    assert!(mean.iter().all(|v| v.abs() < 0.05), "{mean:?}");
}
