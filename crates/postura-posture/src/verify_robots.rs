//! The verifier's checks of contacts between robots (Sec. V-B), from each robot's own
//! forward kinematics: the contact frame C of the first robot at the frame D of the
//! second (or on D's x axis within the sliding range), its rotation against D's, a sliding
//! contact's force orthogonal to the axis; and the reactions the second robot receives —
//! the first robot's point forces at the points its kinematics puts them, opposite —
//! which enter the second robot's equilibrium and inverse statics.

use crate::problem::{ContactGeometry, ContactSpec};
use crate::solution::PostureSolution;
use crate::verify::{
    contact_state, rotation_angle, Check, CheckKind, ContactState, VerifyTolerances,
};
use nalgebra::{Matrix3, Vector3};
use postura_robot::Data;

/// The world placement (rotation, origin) of frame `(r, p)` on `link` of robot `robot`
/// at the solution.
fn frame_at(
    sol: &PostureSolution,
    robot: usize,
    link: usize,
    frame: &(Matrix3<f64>, Vector3<f64>),
) -> Result<(Matrix3<f64>, Vector3<f64>), String> {
    let rs = sol
        .spec
        .robots
        .get(robot)
        .ok_or_else(|| format!("robot index {robot} out of range"))?;
    let x = &sol.robots[robot].configuration;
    let mut data = Data::new(&rs.model);
    rs.model
        .forward_kinematics(&mut data, x)
        .map_err(|e| e.to_string())?;
    if link >= rs.model.links().len() {
        return Err(format!("link index {link} out of range"));
    }
    let (lr, lp) = rs.model.link_placement(&data, link);
    Ok((lr * frame.0, lp + lr * frame.1))
}

/// The reaction of robot–robot contact `ci` on the other robot: the contact's point
/// forces recomputed from its own robot's kinematics, with the opposite sign.
pub(crate) fn reaction_state(
    sol: &PostureSolution,
    ci: usize,
    tol: &VerifyTolerances,
) -> Result<ContactState, String> {
    let c = &sol.spec.contacts[ci];
    let rs = &sol.spec.robots[c.robot];
    let mut data = Data::new(&rs.model);
    rs.model
        .forward_kinematics(&mut data, &sol.robots[c.robot].configuration)
        .map_err(|e| e.to_string())?;
    let mut scratch = Vec::new();
    let mut s = contact_state(sol, ci, &rs.model, &data, tol, &mut scratch)
        .ok_or_else(|| "its report does not match the contact".to_string())?;
    for (_, f) in &mut s.forces {
        *f = -*f;
    }
    s.couple = -s.couple;
    Ok(s)
}

/// The geometry checks of robot–robot contact `c` (state `s` of its own robot); returns
/// the support normal z_D (world) of a unilateral contact.
pub(crate) fn robot_contact_checks(
    sol: &PostureSolution,
    c: &ContactSpec,
    s: &ContactState,
    tol: &VerifyTolerances,
    out: &mut Vec<Check>,
) -> Option<Vector3<f64>> {
    let ContactGeometry::OnRobot {
        robot,
        link,
        frame,
        orientation,
        slide,
    } = &c.geometry
    else {
        return None;
    };
    let subject = format!("contact '{}'", c.name);
    let (rd, od) = match frame_at(sol, *robot, *link, frame) {
        Ok(x) => x,
        Err(e) => {
            out.push(Check::failed(CheckKind::ContactPosition, subject, e));
            return None;
        }
    };
    let other = &sol.spec.robots[*robot].name;
    let d = s.origin - od;
    let x = rd.column(0).into_owned();
    let (off_axis, what) = match slide {
        Some(h) => {
            let sigma = d.dot(&x);
            let mut b = Check::new(
                CheckKind::ContactInBounds,
                &subject,
                "along the sliding axis",
                sigma.abs() - h,
                tol.position,
                "m",
            );
            b.note = format!("at σ = {sigma:.6} m on [−{h}, {h}] of robot '{other}'");
            out.push(b);
            let force: Vector3<f64> = s.forces.iter().map(|(_, f)| f).sum();
            let model = &sol.spec.robots[c.robot].model;
            let weight = (model.total_mass() * model.gravity().norm()).max(1.0);
            out.push(Check::new(
                CheckKind::ContactSlidingForce,
                &subject,
                "force along the axis",
                force.dot(&x).abs(),
                tol.wrench * weight,
                "N",
            ));
            ((d - x * sigma).norm(), "distance off the sliding axis")
        }
        None => (d.norm(), "distance to the other robot's frame"),
    };
    out.push(Check::new(
        CheckKind::ContactPosition,
        &subject,
        what,
        off_axis,
        tol.position,
        "m",
    ));
    if *orientation {
        out.push(Check::new(
            CheckKind::ContactRotation,
            &subject,
            "against the other robot's frame",
            rotation_angle(&(rd.transpose() * s.rotation)),
            tol.angle,
            "rad",
        ));
    }
    Some(rd.column(2).into_owned())
}

/// Collision between robots `a` < `b` (eq. 4 between robots): the smallest distance of
/// their shape pairs, except the pairs the problem leaves out (links in contact with each
/// other and the links downstream of them, [`crate::PostureSpec::robots_touch`]), against the
/// larger of their self-collision thresholds, as in the problem.
pub(crate) fn robot_collision_check(
    sol: &PostureSolution,
    a: usize,
    b: usize,
    tol: &VerifyTolerances,
) -> Option<Check> {
    let spec = &*sol.spec;
    let (ra, rb) = (&spec.robots[a], &spec.robots[b]);
    let eps = match (ra.self_collision, rb.self_collision) {
        (None, None) => return None,
        (x, y) => x.unwrap_or(0.0).max(y.unwrap_or(0.0)),
    };
    let subject = format!("robots '{}' and '{}'", ra.name, rb.name);
    let (Some(ca), Some(cb)) = (ra.collision.as_deref(), rb.collision.as_deref()) else {
        return Some(Check::failed(
            CheckKind::RobotCollision,
            subject,
            "the problem has no collision model (not built)",
        ));
    };
    let data = |ri: usize| -> Result<Data, String> {
        let rs = &spec.robots[ri];
        let mut d = Data::new(&rs.model);
        rs.model
            .forward_kinematics(&mut d, &sol.robots[ri].configuration)
            .map_err(|e| e.to_string())?;
        Ok(d)
    };
    let (da, db) = match (data(a), data(b)) {
        (Ok(x), Ok(y)) => (x, y),
        (Err(e), _) | (_, Err(e)) => {
            return Some(Check::failed(CheckKind::RobotCollision, subject, e))
        }
    };
    let (la, lb) = (ra.model.links(), rb.model.links());
    let mut worst: Option<(f64, String, [Vector3<f64>; 2])> = None;
    for (i, si) in ca.shapes().iter().enumerate() {
        for (j, sj) in cb.shapes().iter().enumerate() {
            if spec.robots_touch(a, b, si.link, sj.link) {
                continue;
            }
            let other = cb.shape_in_world(&rb.model, &db, j);
            let d = match ca.distance_to_world(&ra.model, &da, i, &other) {
                Ok(d) => d,
                Err(e) => {
                    return Some(Check::failed(
                        CheckKind::RobotCollision,
                        subject,
                        e.to_string(),
                    ))
                }
            };
            let v = eps - d.distance;
            if worst.as_ref().is_none_or(|w| v > w.0 || v.is_nan()) {
                let name = format!(
                    "'{}' / '{}' at {:.5} m",
                    la[si.link].name, lb[sj.link].name, d.distance
                );
                worst = Some((v, name, [d.point_a, d.point_b]));
            }
        }
    }
    let (v, name, w) = worst?;
    let mut c = Check::new(
        CheckKind::RobotCollision,
        subject,
        name,
        v,
        tol.distance,
        "m",
    );
    c.witness = Some(w);
    c.note = format!("ε − distance, ε = {eps} m");
    Some(c)
}
