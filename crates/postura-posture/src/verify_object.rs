//! The verifier's checks of a free object (Sec. V-A) at its solved placement: its static
//! equilibrium under its weight and the reactions of the contacts on it (each contact's
//! reported point forces, which the contact checks hold against the robot's forward
//! kinematics, act on the object with the opposite sign), and its distances to the
//! fixed objects with a collision shape. Its distances to the robots' links are the
//! robots' environment-collision checks, on the problem posed at the solution.

use crate::problem::EnvShape;
use crate::solution::PostureSolution;
use crate::verify::{equilibrium_checks, Check, CheckKind, VerifyTolerances};
use nalgebra::Vector3;
use postura_robot::shape_distance;

/// The checks of free object `oi` of the solution's (posed) problem.
pub(crate) fn object_checks(
    sol: &PostureSolution,
    oi: usize,
    tol: &VerifyTolerances,
    out: &mut Vec<Check>,
) {
    let spec = &*sol.spec;
    let o = &spec.environment[oi];
    let Some(body) = o.free else { return };
    let subject = format!("object '{}'", o.name);
    let Some(place) = o.placement() else {
        out.push(Check::failed(
            CheckKind::EquilibriumForce,
            subject,
            "a plane cannot be a free object",
        ));
        return;
    };
    let com = crate::objects::object_point(&place, &body.center_of_mass);
    let mut wrenches = Vec::new();
    for ci in spec.contacts_on(oi) {
        let c = &sol.contacts[ci];
        if c.point_forces.is_empty() {
            wrenches.push((c.point_world, -c.force_world, -c.torque_world));
        } else {
            for (p, f) in &c.point_forces {
                wrenches.push((*p, -f, Vector3::zeros()));
            }
        }
    }
    out.extend(equilibrium_checks(
        &subject,
        body.mass,
        sol.gravity,
        com,
        &wrenches,
        tol,
    ));
    let (Some(eps), Some(solid)) = (o.collision_margin, o.collision_solid()) else {
        return;
    };
    for (k, other) in spec.environment.iter().enumerate() {
        if k == oi || other.free.is_some() || other.collision_margin.is_none() {
            continue;
        }
        let sub = format!("object '{}', object '{}'", o.name, other.name);
        let (d, w) = match &other.shape {
            EnvShape::Plane(pl) => {
                let (p, h) = crate::functions::support_below(
                    &solid.shape,
                    &solid.rotation,
                    &solid.translation,
                    &pl.normal,
                );
                let h = h - pl.normal.dot(&pl.origin);
                (h, [p, p - pl.normal * h])
            }
            _ => {
                let Some(ws) = other.collision_solid() else {
                    continue;
                };
                match shape_distance(
                    &solid.shape,
                    &solid.rotation,
                    &solid.translation,
                    &ws.shape,
                    &ws.rotation,
                    &ws.translation,
                ) {
                    Ok(d) => (d.distance, [d.point_a, d.point_b]),
                    Err(e) => {
                        out.push(Check::failed(
                            CheckKind::EnvironmentCollision,
                            sub,
                            e.to_string(),
                        ));
                        continue;
                    }
                }
            }
        };
        let mut c = Check::new(
            CheckKind::EnvironmentCollision,
            sub,
            format!("at {d:.5} m"),
            eps - d,
            tol.distance,
            "m",
        );
        c.witness = Some(w);
        c.note = format!("ε − distance, ε = {eps} m");
        out.push(c);
    }
}
