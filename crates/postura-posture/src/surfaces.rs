//! Contacts located on parametric surfaces (paper Sec. V-A, eq. 26): a contact of type
//! [`ContactGeometry::OnSurface`] brings a contact-location variable u on the surface's
//! manifold (R² for a plane or a cylinder, S² for a sphere, a superellipsoid or a capsule,
//! R for a segment), moved by the solver with that manifold's retraction; its frame F(u)
//! is a frame of the geometric layer ([`postura_expr::surface_frame`]) and the contact is
//! written between the robot's contact frame and F(u):
//! - `O_C = O(u)`: the rows `(O_C − O(u))·x(u)`, `·y(u)`, `·z(u)` = 0;
//! - except on a segment, eq. (25) with F(u): `x_C·z(u) = 0`, `y_C·z(u) = 0`,
//!   `z_C·z(u) ≥ 0`;
//! - on a bounded plane with corners, every corner inside the bounds.
//!
//! On a curved surface the friction cone of the single contact force is written along the
//! robot's contact frame axes (z_C along the normal at the solution), on the graph.

use crate::assembly::Assembly;
use crate::entity::isometry;
use crate::features::Feature;
use crate::problem::*;
use nalgebra::{Isometry3, Matrix3, Point3, Vector3};
use postura_expr::{surface_frame, Array, Frame, Surface};
use postura_robot::{ConvexShape, Data};

/// The parametric surface of environment object `oi` and its frame in world: a plane
/// (its axes u, v, normal), a sphere, a capsule (z along its axis, origin at its middle) or
/// a [`EnvShape::Surface`].
pub fn contact_surface(spec: &PostureSpec, oi: usize) -> Result<(Surface, Isometry3<f64>), String> {
    let Some(o) = spec.environment.get(oi) else {
        return Err(format!("surface index {oi} out of range"));
    };
    let not = |what: &str| {
        Err(format!(
            "object '{}' is {what}, not a contact surface (plane, sphere, capsule, superellipsoid, cylinder, segment)",
            o.name
        ))
    };
    match &o.shape {
        EnvShape::Plane(p) => Ok((
            Surface::Plane {
                half_extents: p.half_extents,
            },
            isometry(&Matrix3::from_columns(&[p.u, p.v, p.normal]), &p.origin),
        )),
        EnvShape::Solid(w) => match &w.shape {
            ConvexShape::Sphere { center, radius } => Ok((
                Surface::Sphere { radius: *radius },
                isometry(&w.rotation, &(w.translation + w.rotation * center)),
            )),
            ConvexShape::Capsule { a, b, radius } => {
                let axis = b - a;
                let h = 0.5 * axis.norm();
                if h <= 0.0 {
                    return not("a capsule of zero length");
                }
                let r = postura_expr::surface::rotation_from_z(&(w.rotation * axis / (2.0 * h)));
                let mid = w.translation + w.rotation * (0.5 * (a + b));
                Ok((
                    Surface::Capsule {
                        radius: *radius,
                        half_length: h,
                    },
                    isometry(&r, &mid),
                ))
            }
            ConvexShape::Box { .. } => not("a box"),
            ConvexShape::Hull(_) => not("a convex mesh"),
        },
        EnvShape::Surface { surface, placement } => Ok((surface.clone(), *placement)),
    }
}

/// The contact surface of a surface contact on object `oi` (on its `face` for a box): a
/// box face is the bounded plane of that face, in world.
pub fn contact_surface_at(
    spec: &PostureSpec,
    oi: usize,
    face: Option<BoxFace>,
) -> Result<(Surface, Isometry3<f64>), String> {
    let Some(face) = face else {
        return contact_surface(spec, oi);
    };
    let Some(o) = spec.environment.get(oi) else {
        return Err(format!("surface index {oi} out of range"));
    };
    let EnvShape::Solid(w) = &o.shape else {
        return Err(format!(
            "object '{}' is not a box: `face` applies to boxes",
            o.name
        ));
    };
    let ConvexShape::Box { half_extents } = &w.shape else {
        return Err(format!(
            "object '{}' is not a box: `face` applies to boxes",
            o.name
        ));
    };
    let (r, p, h) = face.plane(half_extents);
    let box_place = isometry(&w.rotation, &w.translation);
    Ok((
        Surface::Plane {
            half_extents: Some(h),
        },
        box_place * isometry(&r, &p),
    ))
}

impl PostureSpec {
    /// The starting u of every surface contact (the parameter nearest its frame's origin
    /// in the initial posture, unless given) and its support normal there (world), which
    /// sets the starting forces.
    pub(crate) fn start_surface_contacts(&mut self) -> Result<(), PostureError> {
        for ci in 0..self.contacts.len() {
            let c = &self.contacts[ci];
            let ContactGeometry::OnSurface {
                surface,
                start,
                face,
            } = &c.geometry
            else {
                continue;
            };
            let (surface, start, face) = (*surface, start.clone(), *face);
            let item = format!("contact '{}'", c.name);
            let (s, place) =
                contact_surface_at(self, surface, face).map_err(|m| invalid(&item, m))?;
            s.validate().map_err(|m| invalid(&item, m))?;
            let u = match start {
                Some(u) => u,
                None => {
                    let rs = &self.robots[c.robot];
                    let mut data = Data::new(&rs.model);
                    rs.model
                        .forward_kinematics(&mut data, &rs.initial)
                        .map_err(|source| PostureError::Robot {
                            item: item.clone(),
                            source,
                        })?;
                    let p = rs.model.link_point_world(&data, c.link, &c.frame.1);
                    s.parameter_near(&place.inverse_transform_point(&Point3::from(p)).coords)
                }
            };
            let m = s.manifold();
            postura_manifold::CheckedManifold::validate_point(m.as_ref(), &u, 1e-6)
                .map_err(|e| invalid(&item, format!("starting location: {e}")))?;
            let n = place.rotation * s.frame(&u).rotation.column(2).into_owned();
            let c = &mut self.contacts[ci];
            c.geometry = ContactGeometry::OnSurface {
                surface,
                start: Some(u),
                face,
            };
            if let Support::Unilateral { normal, .. } = &mut c.support {
                *normal = n;
            }
        }
        Ok(())
    }
}

impl Assembly<'_> {
    /// Each surface contact's location variable u (bounded on the surface's edges) and
    /// its frame F(u) in the graph.
    pub(crate) fn add_surface_variables(&mut self) -> Result<(), PostureError> {
        let spec = self.spec;
        for (ci, c) in spec.contacts.iter().enumerate() {
            let ContactGeometry::OnSurface {
                surface,
                start,
                face,
            } = &c.geometry
            else {
                self.surface_vars.push(None);
                continue;
            };
            let item = format!("contact '{}'", c.name);
            let (s, place) =
                contact_surface_at(spec, *surface, *face).map_err(|m| invalid(&item, m))?;
            let u0 = start
                .clone()
                .ok_or_else(|| invalid(&item, "no starting location"))?;
            let m = s.manifold();
            let name = format!("{} location", c.name);
            let step = if m.repr_size() == 3 { 0.1 } else { 0.05 };
            let (v, var) = self.graph_variable(&item, &name, m, &u0, step, s.bounds())?;
            let sf = self.surface_parent(*surface, &place)?;
            let f =
                surface_frame(&sf, &name, &s, &var).map_err(|e| invalid(&item, e.to_string()))?;
            self.graph.add_surface_point(ci, f);
            self.surface_vars.push(Some(v));
        }
        Ok(())
    }

    /// The frame of a contact surface at world placement `place` on object `oi`: a child
    /// of the World, or of the object's frame when the object is free (the surface moves
    /// with it).
    fn surface_parent(&mut self, oi: usize, place: &Isometry3<f64>) -> Result<Frame, PostureError> {
        let ctx = self.graph.context().clone();
        let object = &self.spec.environment[oi];
        let (parent, offset) = match object.free.and(object.placement()) {
            Some(x) => (self.graph.object_frame(oi)?, x.inverse() * place),
            None => (ctx.world(), *place),
        };
        Ok(parent.child(&object.name, &ctx.transformation(&offset)))
    }

    /// The geometry of a surface contact between the robot's contact frame and F(u).
    pub(crate) fn add_surface_contact(
        &mut self,
        ci: usize,
        fc: &Frame,
        fu: &Frame,
    ) -> Result<(), PostureError> {
        let spec = self.spec;
        let c = &spec.contacts[ci];
        let ContactGeometry::OnSurface { surface, face, .. } = &c.geometry else {
            return Ok(());
        };
        let item = format!("contact '{}'", c.name);
        let (s, place) =
            contact_surface_at(spec, *surface, *face).map_err(|m| invalid(&item, m))?;
        let orient = !matches!(s, Surface::Segment { .. });
        let mut feature = surface_contact(fc, fu, orient)?;
        if let (
            Surface::Plane {
                half_extents: Some(h),
            },
            WrenchModel::Corners(cs),
        ) = (s, &c.wrench)
        {
            let pf = self.surface_parent(*surface, &place)?;
            let corners = corners_in_bounds(fc, &pf, h, cs)?;
            feature = join(fc, feature, corners)?;
        }
        let name = format!("{} surface contact", c.name);
        self.graph.add_constraint(&mut self.b, &feature, &name)
    }

    /// The friction cone of a unilateral contact on a curved surface, along the robot's
    /// contact frame (its z along the surface normal at the solution).
    pub(crate) fn add_surface_friction(
        &mut self,
        ci: usize,
        fc: &Frame,
    ) -> Result<(), PostureError> {
        let spec = self.spec;
        let c = &spec.contacts[ci];
        let Support::Unilateral { friction, .. } = c.support else {
            return Ok(());
        };
        let item = format!("contact '{}'", c.name);
        let var = self.graph.force_variable(ci)?;
        let f = var.as_array().map_err(|e| invalid(&item, e.to_string()))?;
        let feature = friction_in_frame(&f, f.len() / 3, fc, friction)?;
        let name = format!("{} friction on the surface", c.name);
        self.graph.add_constraint(&mut self.b, &feature, &name)
    }
}

/// `O_C = O(u)` (three rows along F(u)'s axes) and, with `orient`, eq. (25) with F(u):
/// `x_C·z(u) = 0`, `y_C·z(u) = 0`, `z_C·z(u) ≥ 0`.
pub fn surface_contact(c: &Frame, fu: &Frame, orient: bool) -> Result<Feature, PostureError> {
    let d = &c.origin() - &fu.origin();
    let zu = fu.z_axis();
    let mut rows = vec![
        (d.dot(fu.x_axis()), 0.0, 0.0),
        (d.dot(fu.y_axis()), 0.0, 0.0),
        (d.dot(&zu), 0.0, 0.0),
    ];
    if orient {
        rows.push((c.x_axis().dot(&zu), 0.0, 0.0));
        rows.push((c.y_axis().dot(&zu), 0.0, 0.0));
        rows.push((c.z_axis().dot(&zu), 0.0, f64::INFINITY));
    }
    Feature::from_rows(c.context(), &rows)
}

/// Every corner k (in the contact frame C) inside the plane frame S's bounds:
/// `(P_k − O_S)·x_S ∈ [−a, a]`, `(P_k − O_S)·y_S ∈ [−b, b]`.
pub fn corners_in_bounds(
    c: &Frame,
    s: &Frame,
    [a, b]: [f64; 2],
    corners: &[Vector3<f64>],
) -> Result<Feature, PostureError> {
    let ctx = c.context();
    let os = s.origin();
    let mut rows = Vec::new();
    for k in corners {
        let d = &c.point(&ctx.coordinate(*k)) - &os;
        rows.push((d.dot(s.x_axis()), -a, a));
        rows.push((d.dot(s.y_axis()), -b, b));
    }
    Feature::from_rows(ctx, &rows)
}

fn join(c: &Frame, a: Feature, b: Feature) -> Result<Feature, PostureError> {
    let expr = c
        .context()
        .stack(&[&a.expr, &b.expr])
        .map_err(|e| invalid("feature", e.to_string()))?;
    Ok(Feature {
        expr,
        lower: [a.lower, b.lower].concat(),
        upper: [a.upper, b.upper].concat(),
    })
}

/// Friction cones (7) of the `points` point forces in `f` (world, 3 numbers each) along
/// the axes of frame C (normal z_C): the inscribed k-face pyramid
/// `μ cos(π/k) (f·z_C) − f·d_j ≥ 0`, d_j = cos(2πj/k) x_C + sin(2πj/k) y_C, or the exact
/// cone `f·z_C ≥ 0`, `μ² (f·z_C)² − (f·x_C)² − (f·y_C)² ≥ 0`; frictionless: `f·z_C ≥ 0`
/// and `f·x_C = f·y_C = 0`.
pub fn friction_in_frame(
    f: &Array,
    points: usize,
    c: &Frame,
    friction: Option<(f64, ConeModel)>,
) -> Result<Feature, PostureError> {
    let world = c.context().world();
    let (x, y, z) = (c.x_axis(), c.y_axis(), c.z_axis());
    let mut rows = Vec::new();
    for p in 0..points {
        let fp = world.vector(&f.coordinate(3 * p).expect("three numbers per point"));
        let (fx, fy, fz) = (fp.dot(&x), fp.dot(&y), fp.dot(&z));
        rows.push((fz.clone(), 0.0, f64::INFINITY));
        match friction {
            None => {
                rows.push((fx, 0.0, 0.0));
                rows.push((fy, 0.0, 0.0));
            }
            Some((mu, ConeModel::Exact)) => {
                let e = &(&(&fz * &fz) * (mu * mu)) - &(&(&fx * &fx) + &(&fy * &fy));
                rows.push((e, 0.0, f64::INFINITY));
            }
            Some((mu, ConeModel::Pyramid(k))) => {
                let apothem = mu * (std::f64::consts::PI / k as f64).cos();
                for j in 0..k {
                    let a = 2.0 * std::f64::consts::PI * j as f64 / k as f64;
                    let e = &(&fz * apothem) - &(&(&fx * a.cos()) + &(&fy * a.sin()));
                    rows.push((e, 0.0, f64::INFINITY));
                }
            }
        }
    }
    Feature::from_rows(c.context(), &rows)
}

/// The location of a surface contact at a solution: u and F(u) in world.
pub(crate) fn location(
    spec: &PostureSpec,
    surface: usize,
    face: Option<BoxFace>,
    u: &[f64],
) -> Option<(Vector3<f64>, Matrix3<f64>)> {
    let (s, place) = contact_surface_at(spec, surface, face).ok()?;
    let f = s.frame(u);
    let r = place.rotation.to_rotation_matrix().into_inner() * f.rotation;
    Some((place * Point3::from(f.origin)).coords).map(|p| (p, r))
}
