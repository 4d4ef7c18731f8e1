//! Free objects (paper Sec. V-A, VI-C): an environment object with a [`FreeBody`] has its
//! placement X = (t, R) as a variable on R^3 × SO(3). Its frame in the geometric layer is
//! the World's child at X ([`Entity::Object`](crate::Entity::Object)); the contact
//! surfaces on it, and so the contact-location frames F(u), are children of that frame.
//!
//! A contact between a robot link and a free object carries one wrench variable: the
//! wrench the object applies to the robot (robot-side frame C). The object receives the
//! opposite point forces at the same points, and is in static equilibrium under them and
//! its weight ([`crate::FeatureGraph::object_equilibrium`]).
//!
//! Collision avoidance (eq. 5) of a free object with the robot links and with the fixed
//! environment uses the object's collision solid ([`EnvObject::collision_solid`]) and the
//! functions of [`collision`].

pub mod collision;

pub use collision::{ObjectEnvironmentCollision, ObjectObstacle, ObjectRobotCollision};

use crate::assembly::{pb, Assembly};
use crate::problem::{
    invalid, ContactGeometry, ContactSpec, EnvObject, EnvShape, PostureError, PostureSpec,
};
use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use postura_expr::Surface;
use postura_manifold::make;
use postura_robot::{ConvexShape, WorldShape};
use postura_sqp::VariableId;

/// Directions sampled on S² for the collision hull of a closed parametric surface.
const HULL_DIRECTIONS: usize = 400;

impl EnvObject {
    /// The placement of the object's frame in world: a solid's pose, a parametric
    /// surface's placement; `None` for a plane (which cannot be free).
    pub fn placement(&self) -> Option<Isometry3<f64>> {
        match &self.shape {
            EnvShape::Plane(_) => None,
            EnvShape::Solid(w) => Some(crate::entity::isometry(&w.rotation, &w.translation)),
            EnvShape::Surface { placement, .. } => Some(*placement),
        }
    }

    /// Moves the object's frame to `placement` (a plane does not move).
    pub fn set_placement(&mut self, placement: &Isometry3<f64>) {
        match &mut self.shape {
            EnvShape::Plane(_) => {}
            EnvShape::Solid(w) => {
                w.rotation = placement.rotation.to_rotation_matrix().into_inner();
                w.translation = placement.translation.vector;
            }
            EnvShape::Surface { placement: p, .. } => *p = *placement,
        }
    }

    /// The convex solid used for collision avoidance: a solid itself; a closed parametric
    /// surface (sphere, superellipsoid, capsule, cylinder) as the convex hull of points
    /// sampled on it (inscribed in it); `None` for a plane (a half-space, handled apart)
    /// and a segment.
    pub fn collision_solid(&self) -> Option<WorldShape> {
        match &self.shape {
            EnvShape::Plane(_) => None,
            EnvShape::Solid(w) => Some(w.clone()),
            EnvShape::Surface { surface, placement } => {
                let shape = surface_hull(surface)?;
                Some(WorldShape {
                    shape,
                    rotation: placement.rotation.to_rotation_matrix().into_inner(),
                    translation: placement.translation.vector,
                })
            }
        }
    }
}

/// The convex hull of points sampled on a closed surface, in the surface's frame.
fn surface_hull(surface: &Surface) -> Option<ConvexShape> {
    let points: Vec<Vector3<f64>> = match surface {
        Surface::Sphere { .. } | Surface::Superellipsoid { .. } | Surface::Capsule { .. } => {
            fibonacci_directions(HULL_DIRECTIONS)
                .iter()
                .map(|d| surface.frame(d.as_slice()).origin)
                .collect()
        }
        Surface::Cylinder {
            radius,
            half_length,
        } => (0..64)
            .flat_map(|k| {
                let a = 2.0 * std::f64::consts::PI * k as f64 / 64.0;
                [-1.0, 1.0]
                    .map(|s| Vector3::new(radius * a.cos(), radius * a.sin(), s * half_length))
            })
            .collect(),
        Surface::Mesh(m) => m.0.sample_points(HULL_DIRECTIONS),
        Surface::Plane { .. } | Surface::Segment { .. } => return None,
    };
    ConvexShape::hull(&points)
}

/// `n` unit vectors spread evenly on S² (a Fibonacci lattice).
fn fibonacci_directions(n: usize) -> Vec<Vector3<f64>> {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    (0..n)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
            let r = (1.0 - z * z).max(0.0).sqrt();
            let a = golden * i as f64;
            Vector3::new(r * a.cos(), r * a.sin(), z)
        })
        .collect()
}

impl PostureSpec {
    /// The environment object a contact is placed on (its surface), if any.
    pub fn contact_object(&self, c: &ContactSpec) -> Option<usize> {
        match c.geometry {
            ContactGeometry::Planar { surface }
            | ContactGeometry::PointOnPlane { surface }
            | ContactGeometry::OnSurface { surface, .. } => Some(surface),
            ContactGeometry::Fixed { .. } | ContactGeometry::OnRobot { .. } => None,
        }
    }

    /// The free object a contact is placed on, if any.
    pub fn contact_free_object(&self, c: &ContactSpec) -> Option<usize> {
        self.contact_object(c)
            .filter(|&o| self.environment.get(o).is_some_and(|o| o.free.is_some()))
    }

    /// The contacts placed on environment object `object`.
    pub fn contacts_on(&self, object: usize) -> Vec<usize> {
        (0..self.contacts.len())
            .filter(|&ci| self.contact_object(&self.contacts[ci]) == Some(object))
            .collect()
    }

    /// Gravity (the first robot's; the standard one without robots).
    pub fn gravity(&self) -> Vector3<f64> {
        self.robots
            .first()
            .map_or(Vector3::new(0.0, 0.0, -9.81), |r| r.model.gravity())
    }
}

/// The isometry of a free object's variables (t, R column-major).
pub fn object_isometry(t: &[f64], r: &[f64]) -> Isometry3<f64> {
    let m = Matrix3::from_column_slice(r);
    Isometry3::from_parts(
        Translation3::new(t[0], t[1], t[2]),
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m)),
    )
}

/// The point of a free object's frame at `p` (object coordinates) in world.
pub fn object_point(placement: &Isometry3<f64>, p: &Vector3<f64>) -> Vector3<f64> {
    (placement * Point3::from(*p)).coords
}

impl PostureSpec {
    /// Checks the free objects: each is held by at least one contact, by no fixed
    /// contact, and has a placement.
    pub(crate) fn validate_objects(&self) -> Result<(), crate::problem::PostureError> {
        for (oi, o) in self.environment.iter().enumerate() {
            let Some(body) = o.free else { continue };
            let item = format!("object '{}'", o.name);
            if o.placement().is_none() {
                return Err(invalid(&item, "a plane cannot be a free object"));
            }
            if !(body.mass.is_finite() && body.mass > 0.0) {
                return Err(invalid(
                    &item,
                    format!("mass must be positive and finite, got {}", body.mass),
                ));
            }
            if self.contacts_on(oi).is_empty() {
                return Err(invalid(
                    &item,
                    "a free object needs at least one contact on it: nothing holds it against gravity",
                ));
            }
            if self.robots.is_empty() {
                return Err(invalid(&item, "a free object needs a robot to hold it"));
            }
        }
        Ok(())
    }
}

impl Assembly<'_> {
    /// Each free object's placement variables, t on R^3 and R on SO(3), and its frame in
    /// the graph: the World's child at (t, R).
    pub(crate) fn add_object_variables(&mut self) -> Result<(), PostureError> {
        let spec = self.spec;
        for (oi, o) in spec.environment.iter().enumerate() {
            if o.free.is_none() {
                self.object_vars.push(None);
                continue;
            }
            let item = format!("object '{}'", o.name);
            let place = o
                .placement()
                .ok_or_else(|| invalid(&item, "a plane cannot be a free object"))?;
            let t0 = place.translation.vector;
            let r0 = place.rotation.to_rotation_matrix().into_inner();
            let mut ids = [VariableId(0); 2];
            let mut vars = Vec::new();
            for (k, (what, m, x, step)) in [
                ("translation", make::real(3), t0.as_slice().to_vec(), 0.05),
                ("rotation", make::so3(), r0.as_slice().to_vec(), 0.1),
            ]
            .into_iter()
            .enumerate()
            {
                let name = format!("{} {what}", o.name);
                let (v, var) = self.graph_variable(&item, &name, m, &x, step, None)?;
                ids[k] = v;
                vars.push(var);
            }
            let err = |e: postura_expr::ExprError| invalid(&item, e.to_string());
            let pose = postura_expr::Transformation::from_parts(
                &vars[1].as_rotation().map_err(err)?,
                &vars[0].as_coordinate().map_err(err)?,
            );
            let frame = self.graph.world().child(&o.name, &pose);
            self.graph.add_object(oi, frame);
            self.object_vars.push(Some(ids));
        }
        Ok(())
    }

    /// The static equilibrium of a free object under its weight and the reactions of the
    /// contacts on it ([`FeatureGraph::object_equilibrium`]), in units of its weight / 60
    /// (at least 1 N).
    pub(crate) fn add_object_equilibrium(&mut self, oi: usize) -> Result<(), PostureError> {
        let spec = self.spec;
        let o = &spec.environment[oi];
        let Some(body) = o.free else { return Ok(()) };
        let g = spec.gravity();
        let unit = (body.mass * g.norm() / 60.0).max(1.0);
        let contacts = spec.contacts_on(oi);
        let feature = self.graph.object_equilibrium(
            oi,
            &contacts,
            body.mass * g,
            body.center_of_mass,
            unit,
        )?;
        let name = format!("{} equilibrium", o.name);
        self.graph.add_constraint(&mut self.b, &feature, &name)
    }

    /// Collision avoidance (5) of a free object with a collision margin: with every
    /// robot shape except the links in contact with it and its ignored links, and with
    /// every fixed object that has a collision shape.
    pub(crate) fn add_object_collision(&mut self, oi: usize) -> Result<(), PostureError> {
        let spec = self.spec;
        let o = &spec.environment[oi];
        let (Some(eps), Some(ids)) = (o.collision_margin, self.object_vars[oi]) else {
            return Ok(());
        };
        let item = format!("object '{}' collision", o.name);
        let solid = o
            .collision_solid()
            .ok_or_else(|| invalid(&item, "the object has no collision shape"))?
            .shape;
        for (ri, rs) in spec.robots.iter().enumerate() {
            let Some(cm) = rs.collision.clone() else {
                continue;
            };
            let shapes: Vec<usize> = (0..cm.shapes().len())
                .filter(|&si| {
                    let link = cm.shapes()[si].link;
                    !spec.touches(ri, link, oi) && !o.ignore.contains(&(ri, link))
                })
                .collect();
            if shapes.is_empty() {
                continue;
            }
            let m = shapes.len();
            let rv = &self.robot_vars[ri];
            let mut args = rv.vars.clone();
            args.extend(ids);
            let f = ObjectRobotCollision::new(rv.state.clone(), cm, shapes, solid.clone());
            self.b
                .add_constraint(f, &args, &vec![eps; m], &vec![f64::INFINITY; m])
                .map_err(pb(&item))?;
        }
        let mut obstacles = Vec::new();
        for (k, other) in spec.environment.iter().enumerate() {
            if k == oi || other.free.is_some() || other.collision_margin.is_none() {
                continue;
            }
            match &other.shape {
                EnvShape::Plane(p) => obstacles.push(ObjectObstacle::Plane(*p)),
                _ => {
                    if let Some(w) = other.collision_solid() {
                        obstacles.push(ObjectObstacle::Solid(w));
                    }
                }
            }
        }
        if !obstacles.is_empty() {
            let m = obstacles.len();
            let f = ObjectEnvironmentCollision::new(solid, obstacles);
            self.b
                .add_constraint(f, &ids, &vec![eps; m], &vec![f64::INFINITY; m])
                .map_err(pb(&item))?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The support of a point set along d: max d·p.
    fn support(points: impl Iterator<Item = Vector3<f64>>, d: &Vector3<f64>) -> f64 {
        points.map(|p| d.dot(&p)).fold(f64::NEG_INFINITY, f64::max)
    }

    #[test]
    fn closed_surfaces_get_an_inscribed_hull_close_to_them() {
        let surfaces = [
            Surface::Sphere { radius: 0.3 },
            Surface::Superellipsoid {
                radii: [0.2, 0.3, 0.1],
                r: 4.0,
                t: 6.0,
            },
            Surface::Capsule {
                radius: 0.1,
                half_length: 0.2,
            },
        ];
        // The surfaces' supports, from a sampling 12 times denser than the hull's.
        let dense = fibonacci_directions(5_000);
        for s in surfaces {
            let Some(ConvexShape::Hull(h)) = surface_hull(&s) else {
                panic!("{}: a closed surface has a hull", s.kind_name())
            };
            let hull = || h.points().iter().map(|p| Vector3::new(p.x, p.y, p.z));
            for d in fibonacci_directions(100) {
                let surface = support(dense.iter().map(|u| s.frame(u.as_slice()).origin), &d);
                let of_hull = support(hull(), &d);
                // Within 1 cm of the surface in every direction.
                assert!(
                    (surface - of_hull).abs() < 0.01,
                    "{}: {surface} vs {of_hull}",
                    s.kind_name()
                );
            }
            // Inscribed: its vertices lie on the convex surface (its implicit equation).
            for p in hull() {
                let (off, _, _) = crate::verify_surface::implicit(&s, &p);
                assert!(off < 1e-9, "{}: vertex {p:?} off by {off}", s.kind_name());
            }
        }
        let Some(ConvexShape::Hull(c)) = surface_hull(&Surface::Cylinder {
            radius: 0.1,
            half_length: 0.2,
        }) else {
            panic!("a cylinder has a hull")
        };
        for p in c.points() {
            let r = (p.x * p.x + p.y * p.y).sqrt();
            assert!((r - 0.1).abs() < 1e-12 && (p.z.abs() - 0.2).abs() < 1e-12);
        }
        assert!(surface_hull(&Surface::Segment { half_length: 1.0 }).is_none());
    }
}
