//! The verifier's checks of a contact on a parametric surface (Sec. V-A), from the
//! surfaces' implicit equations S(p) = 0 and normals ∇S/‖∇S‖, never through the
//! parametrization F(u) the constraints use: the contact frame's origin (forward
//! kinematics) on the surface and within its edges, its z axis along the surface normal
//! there (the link's outward normal −z_C opposite the surface's), and the reported
//! location at that point with that normal.

use crate::problem::PostureSpec;
use crate::solution::SurfaceLocation;
use crate::verify::{Check, CheckKind, VerifyTolerances};
use nalgebra::{Point3, Vector3};
use postura_expr::Surface;

/// Distance off the surface (first order for the superellipsoid), the excess past its
/// edges, and the outward unit normal (`None` on a segment), at `p` in the surface frame.
pub(crate) fn implicit(s: &Surface, p: &Vector3<f64>) -> (f64, f64, Option<Vector3<f64>>) {
    if let Surface::Mesh(m) = s {
        // The limit surface where the ray from the star centre through p meets it: the
        // distance from p along that ray (an upper bound of the distance to the surface,
        // zero on it), and the normal there.
        let (q, _, n, _) = m.0.ray_point(&(p - m.0.centre()));
        return ((p - q).norm(), f64::NEG_INFINITY, Some(n));
    }
    match s.clone() {
        Surface::Plane { half_extents } => {
            let out = half_extents.map_or(f64::NEG_INFINITY, |[a, b]| {
                (p.x.abs() - a).max(p.y.abs() - b)
            });
            (p.z.abs(), out, Some(Vector3::z()))
        }
        Surface::Sphere { radius } => (
            (p.norm() - radius).abs(),
            f64::NEG_INFINITY,
            Some(p.normalize()),
        ),
        Surface::Superellipsoid { radii, r, t } => {
            let [a, b, c] = radii;
            let (ax, ay, az) = ((p.x / a).abs(), (p.y / b).abs(), (p.z / c).abs());
            let x = ax.powf(r) + ay.powf(r);
            let g = x.powf(t / r) + az.powf(t);
            let k = if x > 0.0 {
                t * x.powf(t / r - 1.0)
            } else {
                0.0
            };
            let grad = Vector3::new(
                k * ax.powf(r - 1.0) * p.x.signum() / a,
                k * ay.powf(r - 1.0) * p.y.signum() / b,
                t * az.powf(t - 1.0) * p.z.signum() / c,
            );
            (
                (g - 1.0).abs() / grad.norm(),
                f64::NEG_INFINITY,
                Some(grad.normalize()),
            )
        }
        Surface::Capsule {
            radius,
            half_length,
        } => {
            let d = p - Vector3::new(0.0, 0.0, p.z.clamp(-half_length, half_length));
            (
                (d.norm() - radius).abs(),
                f64::NEG_INFINITY,
                Some(d.normalize()),
            )
        }
        Surface::Cylinder {
            radius,
            half_length,
        } => {
            let rxy = p.x.hypot(p.y);
            let n = Vector3::new(p.x / rxy, p.y / rxy, 0.0);
            ((rxy - radius).abs(), p.z.abs() - half_length, Some(n))
        }
        Surface::Segment { half_length } => {
            let c = Vector3::new(p.x.clamp(-half_length, half_length), 0.0, 0.0);
            ((p - c).norm(), f64::NEG_INFINITY, None)
        }
        Surface::Mesh(_) => unreachable!("handled above"),
    }
}

/// The checks of a surface contact whose frame is at `origin` with z axis `z` (world,
/// forward kinematics), reported at `reported`. Returns the surface normal at the contact
/// (world) for the force checks.
pub(crate) fn surface_checks(
    spec: &PostureSpec,
    (surface, face): (usize, Option<crate::problem::BoxFace>),
    subject: &str,
    (origin, z): (&Vector3<f64>, &Vector3<f64>),
    reported: Option<&SurfaceLocation>,
    tol: &VerifyTolerances,
    out: &mut Vec<Check>,
) -> Option<Vector3<f64>> {
    let (s, place) = match crate::surfaces::contact_surface_at(spec, surface, face) {
        Ok(x) => x,
        Err(m) => {
            out.push(Check::failed(CheckKind::ContactOnSurface, subject, m));
            return None;
        }
    };
    let local = place.inverse_transform_point(&Point3::from(*origin)).coords;
    let (dist, outside, n) = implicit(&s, &local);
    let n = n.map(|n| place.rotation * n);
    let mut on = Check::new(
        CheckKind::ContactOnSurface,
        subject,
        "frame origin",
        dist,
        tol.position,
        "m",
    );
    on.note = format!("implicit equation of the {}", s.kind_name());
    out.push(on);
    if outside > f64::NEG_INFINITY {
        out.push(Check::new(
            CheckKind::ContactInBounds,
            subject,
            "frame origin",
            outside,
            tol.position,
            "m",
        ));
    }
    if let Some(n) = n {
        let angle = z.cross(&n).norm().atan2(z.dot(&n));
        out.push(Check::new(
            CheckKind::ContactOrientation,
            subject,
            "frame z against the surface normal ∇S/‖∇S‖",
            angle,
            tol.angle,
            "rad",
        ));
    }
    match reported {
        None => out.push(Check::failed(
            CheckKind::ContactReport,
            subject,
            "no surface location reported",
        )),
        Some(r) => {
            let mut worst = ((r.point_world - origin).norm(), "surface point".to_string());
            if let Some(n) = n {
                let e = (r.normal_world - n).norm();
                if e > worst.0 || e.is_nan() {
                    worst = (e, "surface normal".into());
                }
            }
            out.push(Check::new(
                CheckKind::ContactReport,
                subject,
                worst.1,
                worst.0,
                tol.position,
                "m",
            ));
        }
    }
    n
}
