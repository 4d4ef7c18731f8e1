//! Parametric contact surfaces (paper Sec. V-A, eq. 26 and 33): a surface S with a
//! parameter u_S on its own manifold M_S and the contact frame
//! F(u_S) = {O(u_S), (x(u_S), y(u_S), z(u_S))} on it, O on the surface and z its outward
//! unit normal, as a node of the expression graph with its exact derivative.
//!
//! | surface | M_S | u_S | O(u) in the surface frame |
//! |---|---|---|---|
//! | [`Surface::Plane`] | R² (boxed by the half extents when bounded) | (a, b) | (a, b, 0) |
//! | [`Surface::Sphere`] | S² | unit v | ρ v |
//! | [`Surface::Superellipsoid`] | S² | unit v | α(v) v with S(α v) = 0 (eq. 33) |
//! | [`Surface::Capsule`] | S² | unit v | the ray from the centre along v on the capsule |
//! | [`Surface::Cylinder`] | R² (s boxed in [−h, h]) | (s, θ) | (ρ cos θ, ρ sin θ, s) |
//! | [`Surface::Segment`] | R (boxed in [−h, h]) | s | (s, 0, 0) |
//! | [`Surface::Mesh`] | S² | unit v | the ray from the star centre c along v on the Catmull–Clark limit surface ([`StarMesh`]) |
//!
//! On the S² surfaces (closed and star-convex from the origin of their frame) the point is
//! where the ray from the origin along v meets the surface and the normal is ∇S/‖∇S‖
//! there; the tangent axes (x, y) are the images of the frame's own x and y under the
//! smallest rotation taking its z axis to the normal, smooth everywhere except at the
//! normal −z (the one point where that rotation is not unique). On the plane the frame
//! has the plane's axes; on the cylinder x runs along the axis (the frame's z) and z is
//! radial; on the segment the frame has the segment's axes (x along the segment).
//!
//! [`surface_frame`] makes F(u) a child of the surface's frame, its pose a user node of
//! the graph on the parameter variable (derivative columns: the variable's delta; on S²
//! the graph applies the tangent basis).

use crate::error::ExprError;
use crate::expr::{AsNode, Transformation, Variable};
use crate::function::ExprFunction;
use crate::geometry::Frame;
use crate::graph::Kind;
use crate::star_mesh::StarMesh;
use nalgebra::{DMatrixViewMut, Matrix3, Vector3};
use postura_manifold::{make, ManifoldRef};
use postura_sqp::Args;
use std::sync::Arc;

/// A parametric surface, written in its own frame (see the module table).
#[derive(Debug, Clone, PartialEq)]
pub enum Surface {
    /// The plane z = 0, bounded to |a| ≤ half_extents[0], |b| ≤ half_extents[1] if given.
    Plane {
        /// Half extents along x and y (`None`: unbounded).
        half_extents: Option<[f64; 2]>,
    },
    /// The sphere of radius ρ centred at the origin.
    Sphere {
        /// Radius ρ.
        radius: f64,
    },
    /// The superellipsoid of eq. (33): (|x/A|^r + |y/B|^r)^(t/r) + |z/C|^t = 1.
    Superellipsoid {
        /// Half axes (A, B, C).
        radii: [f64; 3],
        /// Exponent r (x–y), at least 2 so that the normal is differentiable.
        r: f64,
        /// Exponent t (z), at least 2.
        t: f64,
    },
    /// The capsule of radius ρ around the segment from (0, 0, −h) to (0, 0, h).
    Capsule {
        /// Radius ρ.
        radius: f64,
        /// Half length h of its axis segment.
        half_length: f64,
    },
    /// The lateral surface of the cylinder of radius ρ around the z axis, |z| ≤ h.
    Cylinder {
        /// Radius ρ.
        radius: f64,
        /// Half length h.
        half_length: f64,
    },
    /// The segment from (−h, 0, 0) to (h, 0, 0) (a bar, a ladder rung).
    Segment {
        /// Half length h.
        half_length: f64,
    },
    /// The Catmull–Clark limit surface of a closed mesh, star-convex from its centre
    /// ([`StarMesh`]): the point is where the ray from the centre along v meets it.
    Mesh(MeshSurface),
}

/// A shared [`StarMesh`] as a surface (compared by identity: two surfaces are equal when
/// they are the same mesh).
#[derive(Debug, Clone)]
pub struct MeshSurface(pub Arc<StarMesh>);

impl PartialEq for MeshSurface {
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.0, &other.0)
    }
}

/// The value of F(u) and its derivative: the origin O and rotation [x y z] (surface
/// frame) and, per parameter coordinate k (the representation coordinates of u), the
/// derivative (dO/du_k, ω_k) with dR/du_k = [ω_k]× R.
#[derive(Debug, Clone, PartialEq)]
pub struct SurfaceFrameValue {
    /// Origin O(u).
    pub origin: Vector3<f64>,
    /// Rotation R(u) = [x y z], z the outward normal.
    pub rotation: Matrix3<f64>,
    /// Per parameter coordinate: (dO/du_k, ω_k).
    pub derivative: Vec<(Vector3<f64>, Vector3<f64>)>,
}

impl Surface {
    /// The type's name, for messages.
    pub fn kind_name(&self) -> &'static str {
        match self {
            Surface::Plane { .. } => "plane",
            Surface::Sphere { .. } => "sphere",
            Surface::Superellipsoid { .. } => "superellipsoid",
            Surface::Capsule { .. } => "capsule",
            Surface::Cylinder { .. } => "cylinder",
            Surface::Segment { .. } => "segment",
            Surface::Mesh(_) => "smooth_mesh",
        }
    }

    /// Checks the dimensions (positive and finite, exponents ≥ 2).
    pub fn validate(&self) -> Result<(), String> {
        let pos = |x: f64, what: &str| {
            if x.is_finite() && x > 0.0 {
                Ok(())
            } else {
                Err(format!("{what} must be positive and finite, got {x}"))
            }
        };
        match self.clone() {
            Surface::Plane { half_extents } => {
                if let Some([a, b]) = half_extents {
                    pos(a, "half extent")?;
                    pos(b, "half extent")?;
                }
                Ok(())
            }
            Surface::Sphere { radius } => pos(radius, "radius"),
            Surface::Superellipsoid { radii, r, t } => {
                for a in radii {
                    pos(a, "radius")?;
                }
                for (e, n) in [(r, "r"), (t, "t")] {
                    if !(e.is_finite() && e >= 2.0) {
                        return Err(format!("exponent {n} must be finite and ≥ 2, got {e}"));
                    }
                }
                Ok(())
            }
            Surface::Capsule {
                radius,
                half_length,
            }
            | Surface::Cylinder {
                radius,
                half_length,
            } => {
                pos(radius, "radius")?;
                pos(half_length, "half length")
            }
            Surface::Segment { half_length } => pos(half_length, "half length"),
            Surface::Mesh(_) => Ok(()),
        }
    }

    /// The parameter manifold M_S.
    pub fn manifold(&self) -> ManifoldRef {
        match self {
            Surface::Plane { .. } | Surface::Cylinder { .. } => make::real(2),
            Surface::Segment { .. } => make::real(1),
            _ => make::s2(),
        }
    }

    /// Simple bounds on u (lower, upper), when the surface has edges.
    pub fn bounds(&self) -> Option<(Vec<f64>, Vec<f64>)> {
        let inf = f64::INFINITY;
        match self.clone() {
            Surface::Plane {
                half_extents: Some([a, b]),
            } => Some((vec![-a, -b], vec![a, b])),
            Surface::Cylinder { half_length, .. } => {
                Some((vec![-half_length, -inf], vec![half_length, inf]))
            }
            Surface::Segment { half_length } => Some((vec![-half_length], vec![half_length])),
            _ => None,
        }
    }

    /// The parameter whose point is nearest `p` (surface frame) on the plane, cylinder
    /// and segment, and the ray through `p` on the S² surfaces: a starting value for u.
    pub fn parameter_near(&self, p: &Vector3<f64>) -> Vec<f64> {
        match self.clone() {
            Surface::Plane { half_extents } => match half_extents {
                Some([a, b]) => vec![p.x.clamp(-a, a), p.y.clamp(-b, b)],
                None => vec![p.x, p.y],
            },
            Surface::Cylinder { half_length, .. } => {
                let th = if p.x == 0.0 && p.y == 0.0 {
                    0.0
                } else {
                    p.y.atan2(p.x)
                };
                vec![p.z.clamp(-half_length, half_length), th]
            }
            Surface::Segment { half_length } => vec![p.x.clamp(-half_length, half_length)],
            Surface::Mesh(m) => {
                let d = p - m.0.centre();
                let n = d.norm();
                if n > 1e-12 && n.is_finite() {
                    (d / n).as_slice().to_vec()
                } else {
                    vec![0.0, 0.0, 1.0]
                }
            }
            _ => {
                let n = p.norm();
                if n > 1e-12 && n.is_finite() {
                    (p / n).as_slice().to_vec()
                } else {
                    vec![0.0, 0.0, 1.0]
                }
            }
        }
    }

    /// F(u) and its derivative with respect to the representation coordinates of u (for
    /// S², the ambient R³ coordinates of v; only its tangent directions matter).
    pub fn frame(&self, u: &[f64]) -> SurfaceFrameValue {
        match self.clone() {
            Surface::Plane { .. } => SurfaceFrameValue {
                origin: Vector3::new(u[0], u[1], 0.0),
                rotation: Matrix3::identity(),
                derivative: vec![
                    (Vector3::x(), Vector3::zeros()),
                    (Vector3::y(), Vector3::zeros()),
                ],
            },
            Surface::Segment { .. } => SurfaceFrameValue {
                origin: Vector3::new(u[0], 0.0, 0.0),
                rotation: Matrix3::identity(),
                derivative: vec![(Vector3::x(), Vector3::zeros())],
            },
            Surface::Cylinder { radius, .. } => {
                let (s, c) = u[1].sin_cos();
                let n = Vector3::new(c, s, 0.0);
                let x = Vector3::z();
                SurfaceFrameValue {
                    origin: Vector3::new(radius * c, radius * s, u[0]),
                    rotation: Matrix3::from_columns(&[x, n.cross(&x), n]),
                    derivative: vec![
                        (Vector3::z(), Vector3::zeros()),
                        (Vector3::new(-radius * s, radius * c, 0.0), Vector3::z()),
                    ],
                }
            }
            _ => self.star_frame(&Vector3::new(u[0], u[1], u[2])),
        }
    }

    /// The frame of an S² surface at v (any non-zero vector; its direction is used).
    fn star_frame(&self, v: &Vector3<f64>) -> SurfaceFrameValue {
        let nv = v.norm();
        let vh = v / nv;
        // d v̂ / d v = (I − v̂ v̂ᵀ) / ‖v‖.
        let dvh = (Matrix3::identity() - vh * vh.transpose()) / nv;
        let (p, dp, n, dn) = self.ray_point(&vh);
        let (dp, dn) = (dp * dvh, dn * dvh);
        let rotation = rotation_from_z(&n);
        let derivative = (0..3)
            .map(|k| {
                let dnk = dn.column(k).into_owned();
                (dp.column(k).into_owned(), rotation_from_z_rate(&n, &dnk))
            })
            .collect();
        SurfaceFrameValue {
            origin: p,
            rotation,
            derivative,
        }
    }

    /// Point p(v̂), normal n(v̂) and their Jacobians with respect to v̂ (unit).
    fn ray_point(&self, v: &Vector3<f64>) -> PointNormal {
        if let Surface::Mesh(m) = self {
            return m.0.ray_point(v);
        }
        let id = Matrix3::identity();
        match self.clone() {
            Surface::Sphere { radius } => (v * radius, id * radius, *v, id),
            Surface::Superellipsoid { radii, r, t } => {
                let se = SuperG { radii, r, t };
                // G(α v) = α^t G(v): α = G(v)^(−1/t).
                let (g, grad, _) = se.eval(v);
                let alpha = g.powf(-1.0 / t);
                let dalpha = -alpha / (t * g) * grad;
                let p = v * alpha;
                let dp = id * alpha + v * dalpha.transpose();
                let (_, gp, hp) = se.eval(&p);
                let gn = gp.norm();
                let n = gp / gn;
                let dn = (id - n * n.transpose()) * hp * dp / gn;
                (p, dp, n, dn)
            }
            Surface::Capsule {
                radius,
                half_length: h,
            } => capsule_ray(v, radius, h),
            _ => unreachable!("ray_point is only called on the S² surfaces"),
        }
    }
}

/// A point p and normal n of a surface with their Jacobians dp, dn.
type PointNormal = (Vector3<f64>, Matrix3<f64>, Vector3<f64>, Matrix3<f64>);

/// The capsule's ray point: on the cylinder part when |z| ≤ h there, else on a cap.
fn capsule_ray(v: &Vector3<f64>, rho: f64, h: f64) -> PointNormal {
    let pxy = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, 0.0));
    let rxy = v.x.hypot(v.y);
    if rxy > 0.0 && (rho / rxy * v.z).abs() <= h {
        let alpha = rho / rxy;
        let dalpha = -rho / (rxy * rxy * rxy) * Vector3::new(v.x, v.y, 0.0);
        let p = v * alpha;
        let dp = Matrix3::identity() * alpha + v * dalpha.transpose();
        let n = Vector3::new(p.x, p.y, 0.0) / rho;
        (p, dp, n, pxy * dp / rho)
    } else {
        let c = Vector3::new(0.0, 0.0, h.copysign(v.z));
        let b = v.dot(&c);
        let d = (b * b - h * h + rho * rho).sqrt();
        let alpha = b + d;
        let dalpha = c * (1.0 + b / d);
        let p = v * alpha;
        let dp = Matrix3::identity() * alpha + v * dalpha.transpose();
        (p, dp, (p - c) / rho, dp / rho)
    }
}

/// G(x) = (|x/A|^r + |y/B|^r)^(t/r) + |z/C|^t, with its gradient and Hessian.
struct SuperG {
    radii: [f64; 3],
    r: f64,
    t: f64,
}

impl SuperG {
    fn eval(&self, p: &Vector3<f64>) -> (f64, Vector3<f64>, Matrix3<f64>) {
        let [a, b, c] = self.radii;
        let (r, t) = (self.r, self.t);
        let (ax, ay, az) = ((p.x / a).abs(), (p.y / b).abs(), (p.z / c).abs());
        let (sx, sy, sz) = (p.x.signum(), p.y.signum(), p.z.signum());
        let x = ax.powf(r) + ay.powf(r);
        let g = x.powf(t / r) + az.powf(t);
        let mut grad = Vector3::zeros();
        let mut hess = Matrix3::zeros();
        grad.z = t * az.powf(t - 1.0) * sz / c;
        hess[(2, 2)] = t * (t - 1.0) * az.powf(t - 2.0) / (c * c);
        if x > 0.0 {
            let x1 = x.powf(t / r - 1.0);
            let x2 = x.powf(t / r - 2.0);
            let (ex, ey) = (ax.powf(r - 1.0), ay.powf(r - 1.0));
            grad.x = t * x1 * ex * sx / a;
            grad.y = t * x1 * ey * sy / b;
            let k = t * (t - r) * x2;
            hess[(0, 0)] = k * ex * ex / (a * a) + t * (r - 1.0) * x1 * ax.powf(r - 2.0) / (a * a);
            hess[(1, 1)] = k * ey * ey / (b * b) + t * (r - 1.0) * x1 * ay.powf(r - 2.0) / (b * b);
            let hxy = k * ex * ey * sx * sy / (a * b);
            hess[(0, 1)] = hxy;
            hess[(1, 0)] = hxy;
        }
        (g, grad, hess)
    }
}

/// The smallest rotation taking e_z to the unit vector n: R = c I + [w]× + w wᵀ/(1 + c),
/// w = e_z × n, c = n_z (not unique at n = −e_z, where it is singular).
pub fn rotation_from_z(n: &Vector3<f64>) -> Matrix3<f64> {
    let w = Vector3::z().cross(n);
    let c = n.z;
    Matrix3::identity() * c + w.cross_matrix() + w * w.transpose() / (1.0 + c)
}

/// The angular velocity ω of [`rotation_from_z`] at n along dn: dR = [ω]× R.
pub fn rotation_from_z_rate(n: &Vector3<f64>, dn: &Vector3<f64>) -> Vector3<f64> {
    let w = Vector3::z().cross(n);
    let dw = Vector3::z().cross(dn);
    let (c, dc) = (n.z, dn.z);
    let k = 1.0 + c;
    let dr = Matrix3::identity() * dc
        + dw.cross_matrix()
        + (dw * w.transpose() + w * dw.transpose()) / k
        - w * w.transpose() * (dc / (k * k));
    let m = dr * rotation_from_z(n).transpose();
    Vector3::new(
        0.5 * (m[(2, 1)] - m[(1, 2)]),
        0.5 * (m[(0, 2)] - m[(2, 0)]),
        0.5 * (m[(1, 0)] - m[(0, 1)]),
    )
}

/// The graph node u ↦ F(u) (a Transformation, in the surface's frame).
struct SurfaceFrameNode {
    name: String,
    surface: Surface,
}

impl ExprFunction for SurfaceFrameNode {
    fn name(&self) -> &str {
        &self.name
    }
    fn output_kind(&self) -> Kind {
        Kind::Transformation
    }
    fn evaluate(
        &mut self,
        inputs: Args<'_>,
        value: &mut [f64],
        jacobian: Option<DMatrixViewMut<'_, f64>>,
    ) {
        let u = inputs.get(0);
        let f = self.surface.frame(u);
        value[..3].copy_from_slice(f.origin.as_slice());
        value[3..12].copy_from_slice(f.rotation.as_slice());
        if let Some(mut j) = jacobian {
            for (k, (dp, w)) in f.derivative.iter().enumerate() {
                for i in 0..3 {
                    j[(i, k)] = dp[i];
                    j[(3 + i, k)] = w[i];
                }
            }
        }
    }
}

/// The contact frame F(u) of eq. (26) on `surface`, written in `surface_frame` (the
/// surface's own frame), for the parameter variable `u` (on [`Surface::manifold`]).
pub fn surface_frame(
    surface_frame: &Frame,
    name: &str,
    surface: &Surface,
    u: &Variable,
) -> Result<Frame, ExprError> {
    let m = surface.manifold();
    if u.manifold().name() != m.name() || u.manifold().repr_size() != m.repr_size() {
        return Err(ExprError::WrongVariableType {
            variable: u.name(),
            manifold: u.manifold().name(),
            requested: "surface parameter (the surface's manifold)",
        });
    }
    let ctx = surface_frame.context();
    let node = SurfaceFrameNode {
        name: name.to_string(),
        surface: surface.clone(),
    };
    let pose: Transformation = match m.repr_size() {
        1 => ctx.function(node, &[&u.as_scalar()? as &dyn AsNode])?,
        2 => ctx.function(node, &[&u.as_array()? as &dyn AsNode])?,
        _ => ctx.function(node, &[&u.as_coordinate()? as &dyn AsNode])?,
    };
    Ok(surface_frame.child(name, &pose))
}
