//! `postura robot ...`: export the built-in humanoid as URDF, print model information,
//! run inverse statics on a posture (conventions of docs/formats.md, "Postures and wrenches").
use anyhow::Context;
use postura_robot::{
    evaluate_statics, humanoid, load_robot, posture, Model, NodeJoint, PostureFile, RootKind,
};
use std::path::PathBuf;
use std::process::ExitCode;

/// `postura robot` subcommands.
#[derive(Debug, clap::Subcommand)]
pub enum RobotCommand {
    /// Writes a robot as standard URDF (only `builtin:humanoid` is generated).
    Urdf {
        /// `builtin:humanoid`.
        robot: String,
        /// Output file (stdout when absent).
        #[arg(long, short)]
        output: Option<PathBuf>,
        /// Also write the SRDF (half-sitting posture, disabled collision pairs) here.
        #[arg(long)]
        srdf: Option<PathBuf>,
    },
    /// Writes a robot as MJCF (MuJoCo XML): `builtin:humanoid` (with its SRDF's postures
    /// as keyframes and disabled pairs as contact exclusions) or any URDF or MJCF file.
    Mjcf {
        /// `builtin:humanoid`, a URDF path or an MJCF (.xml) path.
        robot: String,
        /// Output file (stdout when absent).
        #[arg(long, short)]
        output: Option<PathBuf>,
        /// Fixed base instead of a free-flyer.
        #[arg(long)]
        fixed_base: bool,
    },
    /// Prints information on a robot: joints with limits, links, mass, degrees of freedom.
    Info {
        /// URDF path, MJCF (.xml) path or `builtin:humanoid`.
        urdf: String,
        /// SRDF file (disabled collision pairs, named postures).
        #[arg(long)]
        srdf: Option<PathBuf>,
        /// Fixed base instead of a free-flyer.
        #[arg(long)]
        fixed_base: bool,
    },
    /// Forward kinematics and static joint torques (g(q) − Jᵀ w_ext) for a posture,
    /// printed as {"link_placements_world": …, "joint_torques": …}.
    Statics {
        /// URDF path, MJCF (.xml) path or `builtin:humanoid`.
        urdf: String,
        /// Posture JSON: {"base": {"translation", "rotation_wxyz"}, "joints": {name: value}}.
        #[arg(long)]
        posture: Option<PathBuf>,
        /// Wrench list JSON: [{"link", "point_world", "force_world", "torque_world"}] (on the robot, world).
        #[arg(long)]
        wrenches: Option<PathBuf>,
        /// Fixed base instead of a free-flyer.
        #[arg(long)]
        fixed_base: bool,
        /// Gravity vector "gx,gy,gz" (default 0,0,-9.81).
        #[arg(long, allow_hyphen_values = true)]
        gravity: Option<String>,
    },
}

fn root(fixed: bool) -> RootKind {
    if fixed {
        RootKind::Fixed
    } else {
        RootKind::FreeFlyer
    }
}

fn load(spec: &str, srdf: Option<&PathBuf>, fixed: bool) -> anyhow::Result<Model> {
    let m = load_robot(spec, srdf.map(|p| p.as_path()), root(fixed))
        .with_context(|| format!("loading robot `{spec}`"))?;
    for w in m.warnings() {
        eprintln!("warning: {w}");
    }
    Ok(m)
}

fn fmt_limit(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.4}")
    } else if v > 0.0 {
        "inf".into()
    } else {
        "-inf".into()
    }
}

/// Runs a robot subcommand.
pub fn run(cmd: RobotCommand) -> anyhow::Result<ExitCode> {
    match cmd {
        RobotCommand::Urdf {
            robot,
            output,
            srdf,
        } => {
            if robot != "builtin:humanoid" {
                anyhow::bail!("only `builtin:humanoid` can be exported (got `{robot}`)");
            }
            let text = humanoid::urdf();
            match output {
                Some(p) => super::write_atomic(&p, &text)
                    .with_context(|| format!("writing {}", p.display()))?,
                None => print!("{text}"),
            }
            if let Some(p) = srdf {
                super::write_atomic(&p, &humanoid::srdf())
                    .with_context(|| format!("writing {}", p.display()))?;
            }
            Ok(ExitCode::SUCCESS)
        }
        RobotCommand::Mjcf {
            robot,
            output,
            fixed_base,
        } => {
            let text = load(&robot, None, fixed_base)?
                .to_mjcf()
                .with_context(|| format!("writing `{robot}` as MJCF"))?;
            match output {
                Some(p) => super::write_atomic(&p, &text)
                    .with_context(|| format!("writing {}", p.display()))?,
                None => print!("{text}"),
            }
            Ok(ExitCode::SUCCESS)
        }
        RobotCommand::Info {
            urdf,
            srdf,
            fixed_base,
        } => {
            let m = load(&urdf, srdf.as_ref(), fixed_base)?;
            println!("robot: {}", m.name());
            println!(
                "root: {}",
                if m.is_free_flyer() {
                    "free-flyer (R^3 x SO(3))"
                } else {
                    "fixed base"
                }
            );
            println!("mass: {:.6} kg", m.total_mass());
            let balls = if m.ball_count() > 0 {
                format!(" and {} ball joints", m.ball_count())
            } else {
                String::new()
            };
            println!(
                "degrees of freedom: {} joints{balls}, configuration size {}, tangent size {}",
                m.nq(),
                m.repr_size(),
                m.nv()
            );
            println!("joints ({}):", m.nq());
            println!(
                "  {:<28} {:<10} {:>10} {:>10} {:>9} {:>8}",
                "name", "type", "lower", "upper", "effort", "velocity"
            );
            for j in m.joints() {
                println!(
                    "  {:<28} {:<10} {:>10} {:>10} {:>9} {:>8}",
                    j.name,
                    j.kind.urdf_name(),
                    fmt_limit(j.lower),
                    fmt_limit(j.upper),
                    fmt_limit(j.effort),
                    fmt_limit(j.velocity)
                );
            }
            if m.ball_count() > 0 {
                println!("ball joints ({}):", m.ball_count());
                println!(
                    "  {:<28} {:>10} {:>29}",
                    "name", "max angle", "effort (x, y, z)"
                );
                for b in m.ball_joints() {
                    let e: Vec<String> = b.effort.iter().map(|e| fmt_limit(*e)).collect();
                    println!(
                        "  {:<28} {:>10} {:>29}",
                        b.name,
                        fmt_limit(b.max_angle),
                        e.join(", ")
                    );
                }
            }
            println!("links ({}):", m.links().len());
            for l in m.links() {
                let body = match m.node_joint(l.node) {
                    NodeJoint::Scalar(j) => m.joints()[j].name.clone(),
                    NodeJoint::Ball(j) => m.ball_joints()[j].name.clone(),
                    NodeJoint::Root => "root".into(),
                };
                println!(
                    "  {:<34} mass {:>9.4} kg  moves with {}",
                    l.name, l.inertial.mass, body
                );
            }
            if m.reference_postures().next().is_some() {
                let names: Vec<&str> = m.reference_postures().map(|(n, _)| n).collect();
                println!("reference postures: {}", names.join(", "));
            }
            if !m.disabled_collision_pairs().is_empty() {
                println!(
                    "SRDF-disabled collision pairs: {}",
                    m.disabled_collision_pairs().len()
                );
            }
            Ok(ExitCode::SUCCESS)
        }
        RobotCommand::Statics {
            urdf,
            posture,
            wrenches,
            fixed_base,
            gravity,
        } => {
            let mut m = load(&urdf, None, fixed_base)?;
            if let Some(g) = gravity {
                let v: Vec<f64> = g
                    .split(',')
                    .map(|s| s.trim().parse::<f64>())
                    .collect::<Result<_, _>>()
                    .with_context(|| format!("bad --gravity `{g}`"))?;
                if v.len() != 3 {
                    anyhow::bail!("--gravity needs three numbers, got {}", v.len());
                }
                m = m.with_gravity(nalgebra::Vector3::new(v[0], v[1], v[2]))?;
            }
            let p = match posture {
                Some(path) => {
                    let text = std::fs::read_to_string(&path)
                        .with_context(|| format!("reading {}", path.display()))?;
                    PostureFile::from_json(&text)
                        .with_context(|| format!("in {}", path.display()))?
                }
                None => PostureFile {
                    base: None,
                    joints: Default::default(),
                    ball_joints: Default::default(),
                },
            };
            let w = match wrenches {
                Some(path) => {
                    let text = std::fs::read_to_string(&path)
                        .with_context(|| format!("reading {}", path.display()))?;
                    posture::wrenches_from_json(&text)
                        .with_context(|| format!("in {}", path.display()))?
                }
                None => Vec::new(),
            };
            let report = evaluate_statics(&m, &p, &w)?;
            for warning in &report.warnings {
                eprintln!("warning: {warning}");
            }
            println!("{}", serde_json::to_string_pretty(&report)?);
            Ok(ExitCode::SUCCESS)
        }
    }
}
