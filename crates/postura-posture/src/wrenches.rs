//! Contact wrenches on the geometric layer, and the static equilibrium written with them.
//!
//! A contact's force variable holds, in units of the robot's force unit s, the world
//! coordinates of one point force per application point (the corners of a sole, or the
//! contact point) or of a force and a couple at the contact point ([`WrenchModel`]). The
//! application points are points of the contact's robot-side frame C (its
//! [`FrameRef`]); the force on each is a World vector. [`FeatureGraph::contact_wrench`]
//! gives the contact's resultant as a [`Wrench`] of the geometric layer, at C's origin,
//! and [`FeatureGraph::equilibrium`] writes the Newton–Euler equilibrium of a robot
//! (paper eq. 6) from the same points and vectors: Σ f + m g = 0 and
//! Σ (P − G) × f + Σ couples = 0 about the centre of mass G.
//!
//! The robot layer's inverse statics ([`crate::functions::Statics`]) reads the same
//! points: its wrench layout ([`PostureSpec::wrench_layout`]) is the contact frame's
//! offset on its link applied to the same application points.

use crate::entity::FrameRef;
use crate::features::{Feature, FeatureGraph};
use crate::problem::{invalid, ForceFeature, PostureError, PostureSpec, WrenchModel};
use nalgebra::Vector3;
use postura_expr::{Coordinate, Point, Variable, VectorLike, Wrench};

/// A contact's force variable in the graph and where its forces act.
#[derive(Debug, Clone)]
pub struct ContactForce {
    /// Robot index.
    pub robot: usize,
    /// The robot-side contact frame C.
    pub frame: FrameRef,
    /// The application points, in C.
    pub points: Vec<Vector3<f64>>,
    /// Whether the variable is a force and a couple (R^6) at C's origin.
    pub with_couple: bool,
    /// The force unit s (N): the variable holds forces divided by s.
    pub scale: f64,
    /// The graph variable.
    pub var: Variable,
}

impl ContactForce {
    /// The application points and the force model of contact `c` of `spec`.
    pub(crate) fn of_contact(
        spec: &PostureSpec,
        contact: usize,
        frame: FrameRef,
        var: Variable,
    ) -> Self {
        let c = &spec.contacts[contact];
        let (points, with_couple) = match &c.wrench {
            WrenchModel::Corners(cs) => (cs.clone(), false),
            WrenchModel::Force => (vec![Vector3::zeros()], false),
            WrenchModel::Wrench => (vec![Vector3::zeros()], true),
        };
        Self {
            robot: c.robot,
            frame,
            points,
            with_couple,
            scale: spec.force_unit(c.robot),
            var,
        }
    }
}

/// The force of one application point: the point and the force on it (World).
pub struct PointForce {
    /// The application point (World coordinates).
    pub point: Point,
    /// The force (World coordinates, N).
    pub force: postura_expr::Vector,
}

impl FeatureGraph {
    /// Registers contact `contact`'s force variable (see [`ContactForce`]).
    pub(crate) fn add_contact_force(&mut self, contact: usize, force: ContactForce) {
        self.forces.insert(contact, force);
    }

    fn contact_force(&self, contact: usize) -> Result<ContactForce, PostureError> {
        self.forces.get(&contact).cloned().ok_or_else(|| {
            invalid(
                "contact wrench",
                format!("contact index {contact} has no force variable"),
            )
        })
    }

    /// The force variable of contact `contact` (its graph variable, in force units).
    pub fn force_variable(&self, contact: usize) -> Result<Variable, PostureError> {
        Ok(self.contact_force(contact)?.var)
    }

    /// The point forces of a contact (one per application point), in N, and its couple
    /// (N·m, World) for a force-and-couple contact.
    pub fn point_forces(
        &mut self,
        contact: usize,
    ) -> Result<(Vec<PointForce>, Option<postura_expr::Vector>), PostureError> {
        let cf = self.contact_force(contact)?;
        let frame = self.frame(&cf.frame)?;
        let world = self.world();
        let item = "contact wrench";
        let f = cf
            .var
            .as_array()
            .map_err(|e| invalid(item, e.to_string()))?;
        let part = |k: usize| -> Result<Coordinate, PostureError> {
            f.coordinate(3 * k)
                .map(|x| x * cf.scale)
                .ok_or_else(|| invalid(item, "force variable too short"))
        };
        let mut out = Vec::with_capacity(cf.points.len());
        for (k, p) in cf.points.iter().enumerate() {
            out.push(PointForce {
                point: frame.point_at((*p).into()).express_in(&world),
                force: world.vector(&part(k)?),
            });
        }
        let couple = if cf.with_couple {
            Some(world.vector(&part(1)?))
        } else {
            None
        };
        Ok((out, couple))
    }

    /// The wrench that contact `contact` applies to its robot, at the origin of its
    /// contact frame, in World coordinates (N, N·m).
    pub fn contact_wrench(&mut self, contact: usize) -> Result<Wrench, PostureError> {
        let cf = self.contact_force(contact)?;
        let world = self.world();
        let origin = self.frame(&cf.frame)?.origin().express_in(&world);
        let (forces, couple) = self.point_forces(contact)?;
        let mut force = None::<postura_expr::Vector>;
        let mut moment = couple;
        for pf in forces {
            let arm = &pf.point - &origin;
            let m = arm.cross(&pf.force);
            force = Some(match force {
                None => pf.force,
                Some(f) => &f + &pf.force,
            });
            moment = Some(match moment {
                None => m,
                Some(x) => &x + &m,
            });
        }
        let zero = || world.vector_along([0.0; 3]);
        Ok(Wrench::new(
            &force.unwrap_or_else(zero),
            &moment.unwrap_or_else(zero),
            &origin,
        ))
    }

    /// The static equilibrium of robot `robot` (paper eq. 6) under its contacts' wrenches
    /// and its weight `m g`, about its centre of mass G, divided by `unit` (N):
    /// `(Σ f + m g) / unit = 0` and `(Σ (P − G) × f + Σ couples) / unit = 0` (World
    /// coordinates). `contacts` lists the robot's contacts, `reactions` the contacts of
    /// other robots on it, whose point forces act on it with the opposite sign (at the
    /// points of their contact frames, which coincide with its own frames at a solution).
    pub fn equilibrium(
        &mut self,
        robot: usize,
        contacts: &[usize],
        reactions: &[usize],
        weight: Vector3<f64>,
        unit: f64,
    ) -> Result<Feature, PostureError> {
        let com = self.com(robot)?;
        let signed: Vec<(usize, f64)> = contacts
            .iter()
            .map(|&c| (c, 1.0))
            .chain(reactions.iter().map(|&c| (c, -1.0)))
            .collect();
        self.newton_euler(&com, &signed, weight, unit)
    }

    /// The static equilibrium of free object `object` ([`crate::objects`]) under its
    /// weight `m g` and the reactions of `contacts` (the contacts placed on it): each
    /// contact's point forces f on the robot act on the object as −f at the same points,
    /// so `(m g − Σ f) / unit = 0` and `(−Σ (P − G) × f − Σ couples) / unit = 0` about its
    /// centre of mass G (`center_of_mass` in the object's frame).
    pub fn object_equilibrium(
        &mut self,
        object: usize,
        contacts: &[usize],
        weight: Vector3<f64>,
        center_of_mass: Vector3<f64>,
        unit: f64,
    ) -> Result<Feature, PostureError> {
        let world = self.world();
        let g = self
            .object_frame(object)?
            .point_at(center_of_mass.into())
            .express_in(&world);
        let signed: Vec<(usize, f64)> = contacts.iter().map(|&c| (c, -1.0)).collect();
        self.newton_euler(&g, &signed, weight, unit)
    }

    /// `(Σ s f + m g) / unit` and `(Σ (P − G) × s f + Σ s couples) / unit` over the point
    /// forces of `contacts`, each with its sign `s = ±1` on the body.
    fn newton_euler(
        &mut self,
        center: &Point,
        contacts: &[(usize, f64)],
        weight: Vector3<f64>,
        unit: f64,
    ) -> Result<Feature, PostureError> {
        let world = self.world();
        let ctx = self.context().clone();
        let mut force = ctx.coordinate(weight);
        let mut moment: Option<Coordinate> = None;
        let mut add_moment = |m: Coordinate| {
            moment = Some(match moment.take() {
                None => m,
                Some(x) => &x + &m,
            });
        };
        for &(ci, sign) in contacts {
            let (forces, couple) = self.point_forces(ci)?;
            for pf in forces {
                let f = &pf.force.coords_in(&world) * sign;
                let m = (&pf.point - center).coords_in(&world).cross(&f);
                force = &force + &f;
                add_moment(m);
            }
            if let Some(c) = couple {
                add_moment(&c.coords_in(&world) * sign);
            }
        }
        let moment = moment.unwrap_or_else(|| ctx.coordinate(Vector3::zeros()));
        let k = 1.0 / unit;
        let rows: [&dyn VectorLike; 2] = [&(&force * k), &(&moment * k)];
        let expr = ctx
            .stack(&rows)
            .map_err(|e| invalid("equilibrium", e.to_string()))?;
        Ok(Feature {
            expr,
            lower: vec![0.0; 6],
            upper: vec![0.0; 6],
        })
    }

    /// The quantity q of contact `contact`'s wrench that `feature` names (N, or N·m for a
    /// couple): the force along a direction, its magnitude ‖f‖ (`squared`: ‖f‖²), or the
    /// couple about an axis through C's origin.
    fn force_quantity(
        &mut self,
        contact: usize,
        feature: &ForceFeature,
        squared: bool,
    ) -> Result<postura_expr::Scalar, PostureError> {
        let cf = self.contact_force(contact)?;
        let world = self.world();
        let w = self.contact_wrench(contact)?;
        let frame = self.frame(&cf.frame)?;
        let along = |d: &Vector3<f64>, in_c: bool| {
            if in_c {
                frame.vector_along((*d).into())
            } else {
                world.vector_along((*d).into())
            }
        };
        Ok(match feature {
            ForceFeature::Along {
                direction,
                in_contact_frame,
            } => w.force().dot(along(direction, *in_contact_frame)),
            ForceFeature::Magnitude if squared => w.force().squared_norm(),
            ForceFeature::Magnitude => w.force().norm(),
            ForceFeature::Couple {
                axis,
                in_contact_frame,
            } => {
                if cf.points.len() < 2 && !cf.with_couple {
                    return Err(invalid(
                        "couple",
                        "the contact exerts a single point force, which has no couple about its point: give the contact `wrench = \"wrench\"` (a force and a couple) or a sole",
                    ));
                }
                w.moment().dot(along(axis, *in_contact_frame))
            }
        })
    }

    /// `lower ≤ q ≤ upper` for a quantity q of contact `contact`'s wrench
    /// ([`ForceFeature`]), divided by the force unit `unit` (the magnitude as
    /// `‖f‖² / unit²` within the squared bounds, a negative lower bound counting as 0).
    pub fn force_feature(
        &mut self,
        contact: usize,
        feature: &ForceFeature,
        lower: f64,
        upper: f64,
        unit: f64,
    ) -> Result<Feature, PostureError> {
        let ctx = self.context().clone();
        let q = self.force_quantity(contact, feature, true)?;
        let k = 1.0 / unit;
        let (row, lo, hi) = match feature {
            ForceFeature::Magnitude => {
                let lo = lower.max(0.0) * k;
                (q * (k * k), lo * lo, (upper * k).powi(2))
            }
            _ => (q * k, lower * k, upper * k),
        };
        Feature::from_rows(&ctx, &[(row, lo, hi)])
    }

    /// The cost `w (q − value)²` on a quantity q of contact `contact`'s wrench
    /// ([`ForceFeature`]; the magnitude as ‖f‖), per N² (or (N·m)²).
    pub fn force_cost(
        &mut self,
        contact: usize,
        feature: &ForceFeature,
        value: f64,
        weight: f64,
    ) -> Result<postura_expr::Scalar, PostureError> {
        let q = self.force_quantity(contact, feature, false)?;
        let e = &q - &self.context().scalar(value);
        Ok((&e * &e) * weight)
    }
}
