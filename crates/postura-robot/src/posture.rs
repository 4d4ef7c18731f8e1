//! JSON documents of the `postura robot statics` command and of the reference files
//! (`reference/*.json` of the shared data; docs/formats.md): postures, wrench lists and the
//! statics report.
//!
//! Conventions (those of the reference files): the base is the placement of the URDF
//! root link (translation, unit quaternion w, x, y, z); link placements are world
//! translation and the 3 × 3 rotation (rows) mapping link to world coordinates;
//! wrenches are exerted ON the robot (force at a world point plus a couple, world);
//! joint torques are `g(q) − Jᵀ w_ext` per actuated joint, by URDF name.
use crate::error::RobotError;
use crate::kinematics::Data;
use crate::model::Model;
use crate::statics::ExternalWrench;
use nalgebra::Vector3;
use serde::ser::SerializeMap;
use serde::{Deserialize, Serialize, Serializer};
use std::collections::BTreeMap;

/// Base placement in a posture file.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BasePlacement {
    /// World translation of the root link.
    pub translation: [f64; 3],
    /// Rotation as a quaternion (w, x, y, z).
    pub rotation_wxyz: [f64; 4],
}

/// A posture file: `{"base": {...}, "joints": {name: value}, "ball_joints": {name:
/// [w, x, y, z]}}` (base optional, ignored for a fixed base; ball joints optional).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PostureFile {
    /// Base placement (identity when absent).
    #[serde(default)]
    pub base: Option<BasePlacement>,
    /// Joint values by name (missing joints take their neutral value).
    #[serde(default)]
    pub joints: BTreeMap<String, f64>,
    /// Ball-joint rotations by name, unit quaternions (w, x, y, z) of the child frame in
    /// the joint's rest frame (missing ones at the identity).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub ball_joints: BTreeMap<String, [f64; 4]>,
}

/// One external wrench in a file.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WrenchSpec {
    /// Link name.
    pub link: String,
    /// Application point (world).
    pub point_world: [f64; 3],
    /// Force (world), exerted on the robot.
    pub force_world: [f64; 3],
    /// Couple (world), exerted on the robot.
    #[serde(default)]
    pub torque_world: [f64; 3],
}

/// World placement of a link in a report.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct LinkPlacement {
    /// World translation of the link frame origin.
    pub translation: [f64; 3],
    /// Rotation rows (link → world).
    pub rotation: [[f64; 3]; 3],
}

/// An ordered string-keyed map serialized as a JSON object in insertion order.
#[derive(Debug, Clone)]
pub struct Ordered<T>(pub Vec<(String, T)>);

impl<T: Serialize> Serialize for Ordered<T> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut m = s.serialize_map(Some(self.0.len()))?;
        for (k, v) in &self.0 {
            m.serialize_entry(k, v)?;
        }
        m.end()
    }
}

/// The output of `postura robot statics`.
#[derive(Debug, Clone, Serialize)]
pub struct StaticsReport {
    /// Every URDF link, in model order.
    pub link_placements_world: Ordered<LinkPlacement>,
    /// Every movable joint, in model order.
    pub joint_torques: Ordered<f64>,
    /// Every ball joint, in model order: the torque about the child frame's x, y, z.
    #[serde(skip_serializing_if = "ball_torques_empty")]
    pub ball_joint_torques: Ordered<[f64; 3]>,
    /// Warnings for the caller to print (joints outside their limits); not serialized.
    #[serde(skip)]
    pub warnings: Vec<String>,
}

fn ball_torques_empty(t: &Ordered<[f64; 3]>) -> bool {
    t.0.is_empty()
}

/// A unit quaternion (within [`QUATERNION_NORM_TOLERANCE`]) or an error naming `field`.
fn check_unit_quaternion(field: &str, q: &[f64; 4]) -> Result<(), RobotError> {
    let n = q.iter().map(|a| a * a).sum::<f64>().sqrt();
    if (n - 1.0).abs().is_nan() || (n - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
        return Err(RobotError::InvalidValue {
            field: format!("{field} (must be a unit quaternion)"),
            value: format!("{q:?} (norm {n})"),
        });
    }
    Ok(())
}

/// Largest unit-norm error accepted in a posture file's quaternion.
const QUATERNION_NORM_TOLERANCE: f64 = 1e-3;

impl PostureFile {
    /// Parses a posture document.
    pub fn from_json(text: &str) -> Result<PostureFile, RobotError> {
        serde_json::from_str(text).map_err(|e| RobotError::BadJson {
            what: "posture",
            reason: e.to_string(),
        })
    }
    /// Checks the posture against `model`: a unit quaternion (within
    /// 1e-3), known joints; returns one warning per joint outside its limits.
    pub fn check(&self, model: &Model) -> Result<Vec<String>, RobotError> {
        if let Some(b) = &self.base {
            check_unit_quaternion("base.rotation_wxyz", &b.rotation_wxyz)?;
        }
        let mut warnings = Vec::new();
        for (name, q) in &self.ball_joints {
            let b = &model.ball_joints()[model.ball_index(name)?];
            check_unit_quaternion(&format!("ball_joints.{name}"), q)?;
            let angle = 2.0 * q[0].abs().min(1.0).acos();
            if angle > b.max_angle {
                warnings.push(format!(
                    "ball joint `{name}` turns by {angle} rad, beyond its largest angle {}",
                    b.max_angle
                ));
            }
        }
        for (name, &v) in &self.joints {
            let j = &model.joints()[model.joint_index(name)?];
            if v < j.lower || v > j.upper {
                warnings.push(format!(
                    "joint `{name}` = {v} is outside its limits [{}, {}]",
                    j.lower, j.upper
                ));
            }
        }
        Ok(warnings)
    }

    /// The configuration vector of this posture for `model`.
    pub fn configuration(&self, model: &Model) -> Result<Vec<f64>, RobotError> {
        let (t, q) = match &self.base {
            Some(b) => (b.translation, b.rotation_wxyz),
            None => ([0.0; 3], [1.0, 0.0, 0.0, 0.0]),
        };
        let joints: Vec<(String, f64)> = self.joints.iter().map(|(k, v)| (k.clone(), *v)).collect();
        let mut x = model.configuration_from_named(t, q, &joints)?;
        for (name, q) in &self.ball_joints {
            check_unit_quaternion(&format!("ball_joints.{name}"), q)?;
            let b = model.ball_index(name)?;
            model.set_ball_rotation(&mut x, b, &crate::spatial::quat_wxyz_to_matrix(*q));
        }
        Ok(x)
    }
}

/// Parses a wrench list document.
pub fn wrenches_from_json(text: &str) -> Result<Vec<WrenchSpec>, RobotError> {
    serde_json::from_str(text).map_err(|e| RobotError::BadJson {
        what: "wrench list",
        reason: e.to_string(),
    })
}

/// A report whose numbers overflowed (inputs near the largest `f64`) is an error: JSON
/// would print `null`.
fn check_report_finite(r: &StaticsReport) -> Result<(), RobotError> {
    let overflow = |what: &str, name: &str| RobotError::InvalidValue {
        field: format!("{what} `{name}`"),
        value: "not finite: the posture or wrenches overflow (values too large)".into(),
    };
    for (name, p) in &r.link_placements_world.0 {
        let all = p.translation.iter().chain(p.rotation.iter().flatten());
        if !all.into_iter().all(|v| v.is_finite()) {
            return Err(overflow("placement of link", name));
        }
    }
    for (name, t) in &r.joint_torques.0 {
        if !t.is_finite() {
            return Err(overflow("torque of joint", name));
        }
    }
    for (name, t) in &r.ball_joint_torques.0 {
        if !t.iter().all(|v| v.is_finite()) {
            return Err(overflow("torque of ball joint", name));
        }
    }
    Ok(())
}

/// Forward kinematics and inverse statics for a posture and world wrenches.
pub fn evaluate_statics(
    model: &Model,
    posture: &PostureFile,
    wrenches: &[WrenchSpec],
) -> Result<StaticsReport, RobotError> {
    let warnings = posture.check(model)?;
    let x = posture.configuration(model)?;
    let mut data = Data::new(model);
    model.forward_kinematics(&mut data, &x)?;
    let mut ext = Vec::with_capacity(wrenches.len());
    for w in wrenches {
        let link = model.link_index(&w.link)?;
        ext.push(ExternalWrench::from_world_point(
            model,
            &data,
            link,
            Vector3::from(w.point_world),
            Vector3::from(w.force_world),
            Vector3::from(w.torque_world),
        )?);
    }
    let tau = model.static_torques(&mut data, &ext)?.to_vec();
    let mut placements = Vec::with_capacity(model.links().len());
    for (i, l) in model.links().iter().enumerate() {
        let (r, p) = model.link_placement(&data, i);
        placements.push((
            l.name.clone(),
            LinkPlacement {
                translation: [p.x, p.y, p.z],
                rotation: [
                    [r[(0, 0)], r[(0, 1)], r[(0, 2)]],
                    [r[(1, 0)], r[(1, 1)], r[(1, 2)]],
                    [r[(2, 0)], r[(2, 1)], r[(2, 2)]],
                ],
            },
        ));
    }
    let b = model.base_nv();
    let torques = model
        .joints()
        .iter()
        .enumerate()
        .map(|(j, info)| (info.name.clone(), tau[b + j]))
        .collect();
    let ball_torques = model
        .ball_joints()
        .iter()
        .enumerate()
        .map(|(k, info)| {
            let c = model.ball_tangent_index(k);
            (info.name.clone(), [tau[c], tau[c + 1], tau[c + 2]])
        })
        .collect();
    let report = StaticsReport {
        link_placements_world: Ordered(placements),
        joint_torques: Ordered(torques),
        ball_joint_torques: Ordered(ball_torques),
        warnings,
    };
    check_report_finite(&report)?;
    Ok(report)
}
