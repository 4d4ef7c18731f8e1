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

/// A posture file: `{"base": {...}, "joints": {name: value}}` (base optional; ignored
/// for a fixed base).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PostureFile {
    /// Base placement (identity when absent).
    #[serde(default)]
    pub base: Option<BasePlacement>,
    /// Joint values by name (missing joints take their neutral value).
    #[serde(default)]
    pub joints: BTreeMap<String, f64>,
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
    /// Warnings for the caller to print (joints outside their limits); not serialized.
    #[serde(skip)]
    pub warnings: Vec<String>,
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
            let n = b.rotation_wxyz.iter().map(|a| a * a).sum::<f64>().sqrt();
            if (n - 1.0).abs().is_nan() || (n - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
                return Err(RobotError::InvalidValue {
                    field: "base.rotation_wxyz (must be a unit quaternion)".into(),
                    value: format!("{:?} (norm {n})", b.rotation_wxyz),
                });
            }
        }
        let mut warnings = Vec::new();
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
        model.configuration_from_named(t, q, &joints)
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
    let report = StaticsReport {
        link_placements_world: Ordered(placements),
        joint_torques: Ordered(torques),
        warnings,
    };
    check_report_finite(&report)?;
    Ok(report)
}
