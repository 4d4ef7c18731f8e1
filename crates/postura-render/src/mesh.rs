//! Triangles of the convex shapes (robot collision shapes, environment solids) and of
//! plane patches and friction cones, for the rasterizer.

use nalgebra::{Matrix3, Vector3};
use postura_robot::ConvexShape;

/// A triangle in world coordinates.
pub type Tri = [Vector3<f64>; 3];

/// Segments around a capsule, sphere or cone.
const AROUND: usize = 16;
/// Latitude steps of each half sphere of a capsule.
const HALF_LAT: usize = 5;

/// Two unit vectors orthogonal to `w` (unit) and to each other.
pub fn orthonormal_pair(w: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let guess = if w.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let e1 = (guess - w * w.dot(&guess)).normalize();
    (e1, w.cross(&e1))
}

/// The triangles of a shape in its own frame, placed by `(rotation, translation)`.
pub fn shape_triangles(
    shape: &ConvexShape,
    rotation: &Matrix3<f64>,
    translation: &Vector3<f64>,
) -> Vec<Tri> {
    let local = match shape {
        ConvexShape::Sphere { center, radius } => capsule(center, center, *radius),
        ConvexShape::Capsule { a, b, radius } => capsule(a, b, *radius),
        ConvexShape::Box { half_extents } => cuboid(half_extents),
        ConvexShape::Hull(h) => {
            let (pts, idx) = h.to_trimesh();
            let p: Vec<Vector3<f64>> = pts.iter().map(|p| Vector3::new(p.x, p.y, p.z)).collect();
            idx.iter()
                .map(|t| [p[t[0] as usize], p[t[1] as usize], p[t[2] as usize]])
                .collect()
        }
    };
    local
        .into_iter()
        .map(|t| t.map(|p| translation + rotation * p))
        .collect()
}

/// A capsule around the segment `a`–`b` (a sphere when `a = b`): rings from the pole
/// beyond `b` to the pole beyond `a`, the equator ring repeated at each end.
fn capsule(a: &Vector3<f64>, b: &Vector3<f64>, r: f64) -> Vec<Tri> {
    let axis = b - a;
    let w = axis.try_normalize(1e-12).unwrap_or_else(Vector3::z);
    let (e1, e2) = orthonormal_pair(&w);
    let mut rings: Vec<Vec<Vector3<f64>>> = Vec::new();
    let ring = |c: &Vector3<f64>, theta: f64| -> Vec<Vector3<f64>> {
        (0..AROUND)
            .map(|k| {
                let phi = k as f64 * std::f64::consts::TAU / AROUND as f64;
                let rho = r * theta.sin();
                c + w * (r * theta.cos()) + (e1 * phi.cos() + e2 * phi.sin()) * rho
            })
            .collect()
    };
    let half = std::f64::consts::FRAC_PI_2;
    for i in 0..=HALF_LAT {
        rings.push(ring(b, half * i as f64 / HALF_LAT as f64));
    }
    for i in 0..=HALF_LAT {
        rings.push(ring(a, half + half * i as f64 / HALF_LAT as f64));
    }
    let mut out = Vec::new();
    for pair in rings.windows(2) {
        for k in 0..AROUND {
            let k1 = (k + 1) % AROUND;
            out.push([pair[0][k], pair[1][k], pair[1][k1]]);
            out.push([pair[0][k], pair[1][k1], pair[0][k1]]);
        }
    }
    out
}

/// A box centred at the origin.
fn cuboid(h: &Vector3<f64>) -> Vec<Tri> {
    let c = |sx: f64, sy: f64, sz: f64| Vector3::new(sx * h.x, sy * h.y, sz * h.z);
    let mut out = Vec::new();
    for axis in 0..3 {
        for s in [-1.0, 1.0] {
            // The face at coordinate `axis` = s, its corners around it.
            let corner = |u: f64, v: f64| {
                let mut p = [0.0; 3];
                p[axis] = s;
                p[(axis + 1) % 3] = u;
                p[(axis + 2) % 3] = v;
                c(p[0], p[1], p[2])
            };
            let q = [
                corner(-1.0, -1.0),
                corner(1.0, -1.0),
                corner(1.0, 1.0),
                corner(-1.0, 1.0),
            ];
            out.push([q[0], q[1], q[2]]);
            out.push([q[0], q[2], q[3]]);
        }
    }
    out
}

/// The rectangle `origin ± u a ± v b` as two triangles.
pub fn rectangle(
    origin: &Vector3<f64>,
    u: &Vector3<f64>,
    v: &Vector3<f64>,
    a: f64,
    b: f64,
) -> [Tri; 2] {
    let q = rectangle_corners(origin, u, v, a, b);
    [[q[0], q[1], q[2]], [q[0], q[2], q[3]]]
}

/// The corners of the rectangle `origin ± u a ± v b`, in order around it.
pub fn rectangle_corners(
    origin: &Vector3<f64>,
    u: &Vector3<f64>,
    v: &Vector3<f64>,
    a: f64,
    b: f64,
) -> [Vector3<f64>; 4] {
    [
        origin - u * a - v * b,
        origin + u * a - v * b,
        origin + u * a + v * b,
        origin - u * a + v * b,
    ]
}

/// The friction cone {f : ‖f_t‖ ≤ μ f_n} at `apex` around the unit `normal`, cut at
/// `height` along the normal: its side as triangles and its rim.
pub fn cone(
    apex: &Vector3<f64>,
    normal: &Vector3<f64>,
    mu: f64,
    height: f64,
) -> (Vec<Tri>, Vec<Vector3<f64>>) {
    let (e1, e2) = orthonormal_pair(normal);
    let rim: Vec<Vector3<f64>> = (0..=AROUND)
        .map(|k| {
            let phi = k as f64 * std::f64::consts::TAU / AROUND as f64;
            apex + normal * height + (e1 * phi.cos() + e2 * phi.sin()) * (mu * height)
        })
        .collect();
    let tris = rim.windows(2).map(|w| [*apex, w[0], w[1]]).collect();
    (tris, rim)
}
