//! A posture problem built in Rust code, without a scenario file: the built-in humanoid
//! standing with both soles flat on the ground and its centre of mass above a given point,
//! under joint and torque limits, balance, friction and self-collision.
//!
//! ```sh
//! cargo run --release -p postura-posture --example build_in_rust
//! ```

use nalgebra::{Matrix3, Vector3};
use postura_posture::{
    ConeModel, ContactGeometry, ContactSpec, CostSpec, EnvObject, EnvShape, Plane, PostureSpec,
    RobotSpec, Support, TaskSpec, WrenchModel,
};
use postura_robot::{load_robot, RootKind};
use std::sync::Arc;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let model = Arc::new(load_robot("builtin:humanoid", None, RootKind::FreeFlyer)?);
    let initial = model
        .reference_posture("half_sitting")
        .map(<[f64]>::to_vec)
        .unwrap_or_else(|| model.neutral_configuration());

    let ground =
        Plane::new(Vector3::zeros(), Vector3::z(), None, None).ok_or("degenerate plane")?;
    let mut spec = PostureSpec {
        robots: vec![RobotSpec {
            name: "humanoid".into(),
            source: "builtin:humanoid".into(),
            model: Arc::clone(&model),
            initial: initial.clone(),
            initial_base_given: false,
            torque_limits: true,
            torque_bounds: Vec::new(),
            self_collision: Some(0.005),
            self_collision_activation: None,
            collision: None,
        }],
        environment: vec![EnvObject {
            name: "ground".into(),
            shape: EnvShape::Plane(ground),
            collision_margin: None,
            ignore: Vec::new(),
            free: None,
        }],
        ..PostureSpec::default()
    };

    // Each sole: a 0.2 m × 0.1 m rectangle, one point force per corner, friction 0.7.
    let corners: Vec<Vector3<f64>> = [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)]
        .iter()
        .map(|(sx, sy)| Vector3::new(0.1 * sx, 0.05 * sy, 0.0))
        .collect();
    for (name, link) in [("left_foot", "left_sole"), ("right_foot", "right_sole")] {
        spec.contacts.push(ContactSpec {
            name: name.into(),
            robot: 0,
            link: model.link_index(link)?,
            frame: (Matrix3::identity(), Vector3::zeros()),
            geometry: ContactGeometry::Planar { surface: 0 },
            wrench: WrenchModel::Corners(corners.clone()),
            support: Support::Unilateral {
                normal: Vector3::z(),
                friction: Some((0.7, ConeModel::Pyramid(4))),
            },
        });
    }
    // The centre of mass 2 cm in front of the feet's midpoint, at any height.
    spec.tasks.push(TaskSpec::Com {
        robot: 0,
        lower: [0.02, -0.01, f64::NEG_INFINITY],
        upper: [0.02, 0.01, f64::INFINITY],
    });
    spec.costs.push(CostSpec::Posture {
        robot: 0,
        weight: 1.0,
        base_weight: 0.0,
        reference: initial,
    });
    spec.costs.push(CostSpec::Forces { weight: 1e-5 });

    let mut problem = spec.build()?;
    let solution = problem.solve();
    print!("{}", solution.summary());
    if !solution.status.is_converged() {
        return Err(format!("the solve failed: {}", solution.status).into());
    }
    Ok(())
}
