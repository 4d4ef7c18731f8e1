//! Contact frames F(u) on parametric surfaces (eq. 26, 33): points on the surface, normals
//! against finite differences of the implicit function, and the frame's derivative
//! against central finite differences through the parameter manifold's retraction
//! (on S² at points of both charts of its tangent basis, near the equator).

mod common;

use common::{fd_error, Layout};
use nalgebra::{Isometry3, Vector3};
use postura_expr::{surface_frame, Context, Surface};
use postura_sqp::VariableId;

/// The implicit function of each surface (zero on it, growing outwards), written
/// independently of the parametrization.
fn implicit(s: &Surface, p: &Vector3<f64>) -> f64 {
    match *s {
        Surface::Plane { .. } => p.z,
        Surface::Sphere { radius } => p.norm() - radius,
        Surface::Superellipsoid { radii, r, t } => {
            let x = (p.x / radii[0]).abs().powf(r) + (p.y / radii[1]).abs().powf(r);
            x.powf(t / r) + (p.z / radii[2]).abs().powf(t) - 1.0
        }
        Surface::Capsule {
            radius,
            half_length,
        } => {
            let z = p.z.clamp(-half_length, half_length);
            (p - Vector3::new(0.0, 0.0, z)).norm() - radius
        }
        Surface::Cylinder { radius, .. } => p.x.hypot(p.y) - radius,
        Surface::Segment { .. } => p.y.hypot(p.z),
        Surface::Mesh(_) => unreachable!("a mesh has no closed-form implicit function"),
    }
}

fn implicit_normal(s: &Surface, p: &Vector3<f64>) -> Vector3<f64> {
    let h = 1e-6;
    let g = Vector3::from_fn(|i, _| {
        let mut e = Vector3::zeros();
        e[i] = h;
        (implicit(s, &(p + e)) - implicit(s, &(p - e))) / (2.0 * h)
    });
    g.normalize()
}

fn surfaces() -> Vec<Surface> {
    vec![
        Surface::Plane {
            half_extents: Some([0.5, 0.3]),
        },
        Surface::Sphere { radius: 0.7 },
        Surface::Superellipsoid {
            radii: [0.2, 0.3, 0.25],
            r: 8.0,
            t: 6.0,
        },
        Surface::Superellipsoid {
            radii: [0.4, 0.4, 0.4],
            r: 2.0,
            t: 2.0,
        },
        Surface::Capsule {
            radius: 0.1,
            half_length: 0.3,
        },
        Surface::Cylinder {
            radius: 0.05,
            half_length: 0.6,
        },
        Surface::Segment { half_length: 0.4 },
    ]
}

/// Parameters to test at: S² points on both sides of the equator (the two charts of the
/// tangent basis), near the poles and generic ones; interior points of the others.
fn parameters(s: &Surface) -> Vec<Vec<f64>> {
    let unit = |v: [f64; 3]| Vector3::from(v).normalize().as_slice().to_vec();
    match s {
        Surface::Plane { .. } => vec![vec![0.1, -0.2], vec![-0.4, 0.25]],
        Surface::Cylinder { .. } => vec![vec![0.1, 0.3], vec![-0.5, 2.9]],
        Surface::Segment { .. } => vec![vec![0.1], vec![-0.35]],
        _ => vec![
            unit([0.6, 0.8, 1e-4]),
            unit([0.6, -0.8, -1e-4]),
            unit([0.3, 0.2, 0.9]),
            unit([-0.2, 0.5, -0.7]),
            unit([0.05, -0.02, 1.0]),
            unit([0.9, 0.1, 0.35]),
        ],
    }
}

#[test]
fn surface_points_lie_on_the_surface_and_normals_match_the_implicit_gradient() {
    for s in surfaces() {
        s.validate().unwrap();
        for u in parameters(&s) {
            let f = s.frame(&u);
            let r = f.rotation;
            assert!((r.transpose() * r - nalgebra::Matrix3::identity()).norm() < 1e-12);
            assert!((r.determinant() - 1.0).abs() < 1e-12);
            let e = implicit(&s, &f.origin).abs();
            assert!(
                e < 1e-10,
                "{}: point off the surface by {e:e} at {u:?}",
                s.kind_name()
            );
            if !matches!(s, Surface::Segment { .. }) {
                let n = implicit_normal(&s, &f.origin);
                let z = r.column(2).into_owned();
                assert!(
                    (n - z).norm() < 1e-6,
                    "{}: normal {z:?} against ∇S/‖∇S‖ {n:?} at {u:?}",
                    s.kind_name()
                );
            }
        }
    }
}

/// The Catmull–Clark limit surface of a cube of half side 0.3 with one corner pulled out
/// (irregular, valence-3 corners), cast from a centre off its middle.
fn rounded_cube() -> Surface {
    let mut v: Vec<Vector3<f64>> = (0..8)
        .map(|k| {
            let s = |b: usize| if k & b == 0 { -0.3 } else { 0.3 };
            Vector3::new(s(1), s(2), s(4))
        })
        .collect();
    v[7] *= 1.4;
    let faces = vec![
        vec![0, 2, 3, 1],
        vec![4, 5, 7, 6],
        vec![0, 1, 5, 4],
        vec![2, 6, 7, 3],
        vec![0, 4, 6, 2],
        vec![1, 3, 7, 5],
    ];
    let m = postura_expr::StarMesh::new(v, faces, Vector3::new(0.02, -0.03, 0.01)).unwrap();
    Surface::Mesh(postura_expr::MeshSurface(std::sync::Arc::new(m)))
}

#[test]
fn mesh_surface_points_are_on_their_rays_and_normals_are_outward() {
    let s = rounded_cube();
    assert_eq!(s.kind_name(), "smooth_mesh");
    let Surface::Mesh(m) = &s else { unreachable!() };
    let c = m.0.centre();
    for u in parameters(&s) {
        let f = s.frame(&u);
        let d = f.origin - c;
        let v = Vector3::new(u[0], u[1], u[2]);
        assert!(d.cross(&v).norm() < 1e-10 && d.dot(&v) > 0.0, "{u:?}");
        assert!(d.dot(&f.rotation.column(2)) > 0.0, "{u:?}: normal inward");
        // The starting parameter of a point is its ray.
        let back = s.parameter_near(&f.origin);
        assert!((Vector3::new(back[0], back[1], back[2]) - v).norm() < 1e-9);
    }
}

#[test]
fn surface_frames_match_finite_differences_through_the_retraction() {
    for s in surfaces().into_iter().chain([rounded_cube()]) {
        for u in parameters(&s) {
            let ctx = Context::new();
            let v = ctx.variable(VariableId(0), "u", s.manifold(), &u).unwrap();
            // The surface placed somewhere in the world.
            let place = ctx.transformation(&Isometry3::new(
                Vector3::new(0.3, -0.1, 0.8),
                Vector3::new(0.2, -0.4, 0.7),
            ));
            let sf = ctx.world().child("surface", &place);
            let f = surface_frame(&sf, "contact", &s, &v).unwrap();
            let pose = f.pose_in(&ctx.world());
            let e = fd_error(
                Layout::Tf,
                &|| pose.raw_value(),
                &|x| pose.diff(x),
                std::slice::from_ref(&v),
            );
            assert!(
                e < 1e-6,
                "{} at {u:?}: relative error {e:.3e}",
                s.kind_name()
            );
            // A contact-style row through the frame's axes and origin, as an SQP function.
            let p = ctx.world().point_at([0.2, 0.1, 0.4]);
            let row = (&p - &f.origin()).dot(f.z_axis());
            let e = fd_error(
                Layout::Plain,
                &|| row.raw_value(),
                &|x| row.diff(x),
                std::slice::from_ref(&v),
            );
            assert!(
                e < 1e-6,
                "{} row at {u:?}: relative error {e:.3e}",
                s.kind_name()
            );
        }
    }
}

#[test]
fn a_parameter_on_the_wrong_manifold_is_refused() {
    let ctx = Context::new();
    let v = ctx
        .variable(
            VariableId(0),
            "u",
            postura_manifold::make::real(2),
            &[0.0, 0.0],
        )
        .unwrap();
    let s = Surface::Sphere { radius: 1.0 };
    let err = surface_frame(&ctx.world(), "c", &s, &v).unwrap_err();
    assert!(err.to_string().contains("'u'"), "{err}");
    assert!(Surface::Superellipsoid {
        radii: [1.0; 3],
        r: 1.5,
        t: 2.0
    }
    .validate()
    .is_err());
}
