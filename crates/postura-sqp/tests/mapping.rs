//! The automatic mapping (Sec. IV-B) and the tangent-space Jacobian of a whole problem,
//! against finite differences through the product retraction.

mod common;

use common::DualFn;
use nalgebra::{DMatrix, DMatrixViewMut};
use postura_manifold::{make, Manifold};
use postura_sqp::*;
use rand::SeedableRng;

/// f(R, n) = R n (3 outputs) with its Jacobian given directly in tangent space:
/// d(R exp([ω]×) n)/dω = −R [n]×, d(R n')/dn along P z: R P.
struct RotateNormal;
impl Function for RotateNormal {
    fn name(&self) -> &str {
        "rotate normal"
    }
    fn output_size(&self) -> usize {
        3
    }
    fn jacobian_space(&self) -> JacobianSpace {
        JacobianSpace::Tangent
    }
    fn evaluate(&mut self, a: Args<'_>, v: &mut [f64], j: Option<DMatrixViewMut<'_, f64>>) {
        let r = nalgebra::Matrix3::from_column_slice(a.get(0));
        let n = nalgebra::Vector3::from_column_slice(a.get(1));
        let y = r * n;
        v.copy_from_slice(y.as_slice());
        if let Some(mut j) = j {
            let dw = -r * n.cross_matrix();
            let p = nalgebra::Matrix3::identity() - n * n.transpose();
            let dn = r * p;
            j.view_mut((0, 0), (3, 3)).copy_from(&dw);
            j.view_mut((0, 3), (3, 3)).copy_from(&dn);
        }
    }
}

#[test]
fn problem_jacobian_matches_finite_differences_on_a_product() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let mut b = ProblemBuilder::new();
    let mut pt = |m: &postura_manifold::ManifoldRef| {
        let mut x = vec![0.0; m.repr_size()];
        m.random_point(&mut rng, &mut x);
        x
    };
    let (mr, mn, mx) = (make::so3(), make::s2_embedded(), make::real(2));
    let r = b.add_variable("R", mr.clone(), &pt(&mr)).unwrap();
    let x = b.add_variable("x", mx.clone(), &pt(&mx)).unwrap();
    let n = b.add_variable("n", mn.clone(), &pt(&mn)).unwrap();
    // Functions written on subsets of the variables, in both Jacobian spaces, in an
    // order different from the variables' (Fig. 6).
    b.add_constraint(RotateNormal, &[r, n], &[-1.0; 3], &[1.0; 3])
        .unwrap();
    b.add_constraint(
        DualFn::new("mixed", 2, |v| {
            // v = [n (3), x (2)]
            vec![
                v[0].clone() * v[3].clone() + v[4].sin(),
                v[1].clone() * v[2].clone() - v[3].powi(2),
            ]
        }),
        &[n, x],
        &[-10.0; 2],
        &[10.0; 2],
    )
    .unwrap();
    b.add_cost(
        DualFn::new("cost", 1, |v| {
            vec![v[0].powi(2) + v[4].clone() * v[8].clone()]
        }),
        &[r],
    )
    .unwrap();
    b.add_constraint(
        LinearFunction::new(
            "linear",
            DMatrix::from_row_slice(1, 2, &[2.0, -1.0]),
            vec![0.5],
        ),
        &[x],
        &[-1.0],
        &[1.0],
    )
    .unwrap();
    let mut p = b.build().unwrap();
    let man = p.manifold().clone();
    let x0 = p.initial_point().to_vec();
    let (nt, m) = (man.tangent_size(), p.constraint_rows());
    let mut c = vec![0.0; m];
    let mut g = vec![0.0; nt];
    let mut jac = DMatrix::zeros(m, nt);
    p.evaluate_all(&x0, &mut c, &mut g, &mut jac, None);
    let h = 1e-6;
    let mut xp = vec![0.0; man.repr_size()];
    let mut xm = xp.clone();
    let (mut cp, mut cm) = (vec![0.0; m], vec![0.0; m]);
    for j in 0..nt {
        let mut e = vec![0.0; nt];
        e[j] = 1.0;
        man.project_tangent(&x0, &mut e);
        let ep: Vec<f64> = e.iter().map(|v| v * h).collect();
        let em: Vec<f64> = e.iter().map(|v| -v * h).collect();
        man.retract(&x0, &ep, &mut xp);
        man.retract(&x0, &em, &mut xm);
        let fp = p.evaluate_values(&xp, &mut cp);
        let fm = p.evaluate_values(&xm, &mut cm);
        let gd: f64 = (0..nt).map(|k| g[k] * e[k]).sum();
        assert!(
            ((fp - fm) / (2.0 * h) - gd).abs() < 1e-6,
            "gradient column {j}"
        );
        for i in 0..m {
            let jd: f64 = (0..nt).map(|k| jac[(i, k)] * e[k]).sum();
            assert!(
                ((cp[i] - cm[i]) / (2.0 * h) - jd).abs() < 1e-6,
                "row {i} column {j}"
            );
        }
    }
    // The blocks of variables a function does not use are exactly zero.
    let xr = man.tangent_range(x.0);
    assert!(jac
        .view((0, xr.start), (3, xr.len()))
        .iter()
        .all(|v| *v == 0.0));
    assert_eq!(p.constraint_name_of_row(5), Some("linear"));
}
