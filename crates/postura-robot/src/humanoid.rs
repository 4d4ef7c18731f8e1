//! The built-in humanoid (`builtin:humanoid`): 30 joints (legs 6 + 6, torso 2, arms
//! 7 + 7, neck 2), free-flyer, about 67 kg, human-like proportions (pelvis ≈ 0.86 m
//! high in the half-sitting posture), joint and torque limits, cylinder/box/sphere
//! collision geometry (fitted to capsules by [`crate::CollisionModel`]), and named frames
//! `left_sole`, `right_sole` (sole centre, z up, x forward) and `left_hand`,
//! `right_hand` (palm centre). It is generated as standard URDF text ([`urdf`]) plus an
//! SRDF ([`srdf`]) with the `half_sitting` posture and disabled collision pairs, so
//! any URDF tool can load it.
use crate::error::RobotError;
use crate::model::{LoadOptions, Model, RootKind};
use std::fmt::Write;

struct Builder {
    out: String,
}

/// Collision geometry of a generated link.
enum Geo {
    None,
    /// Cylinder (radius, length) at xyz with rpy.
    Cyl(f64, f64, [f64; 3], [f64; 3]),
    /// Box (size) at xyz.
    Box([f64; 3], [f64; 3]),
    /// Sphere (radius) at xyz.
    Sphere(f64, [f64; 3]),
}

fn v3(v: [f64; 3]) -> String {
    format!("{} {} {}", v[0], v[1], v[2])
}

impl Builder {
    /// A link with a box-shaped mass distribution `dims` centred at `com`.
    fn link(&mut self, name: &str, mass: f64, com: [f64; 3], dims: [f64; 3], geo: Geo) {
        let [a, b, c] = dims;
        let k = mass / 12.0;
        let (ixx, iyy, izz) = (
            k * (b * b + c * c),
            k * (a * a + c * c),
            k * (a * a + b * b),
        );
        let _ = write!(
            self.out,
            "  <link name=\"{name}\">\n    <inertial>\n      <origin xyz=\"{}\" rpy=\"0 0 0\"/>\n      <mass value=\"{mass}\"/>\n      <inertia ixx=\"{ixx:.6}\" ixy=\"0\" ixz=\"0\" iyy=\"{iyy:.6}\" iyz=\"0\" izz=\"{izz:.6}\"/>\n    </inertial>\n",
            v3(com)
        );
        let geom = match geo {
            Geo::None => None,
            Geo::Cyl(r, l, xyz, rpy) => Some((
                xyz,
                rpy,
                format!("<cylinder radius=\"{r}\" length=\"{l}\"/>"),
            )),
            Geo::Box(s, xyz) => Some((xyz, [0.0; 3], format!("<box size=\"{}\"/>", v3(s)))),
            Geo::Sphere(r, xyz) => Some((xyz, [0.0; 3], format!("<sphere radius=\"{r}\"/>"))),
        };
        if let Some((xyz, rpy, g)) = geom {
            for tag in ["visual", "collision"] {
                let _ = write!(
                    self.out,
                    "    <{tag}>\n      <origin xyz=\"{}\" rpy=\"{}\"/>\n      <geometry>{g}</geometry>\n    </{tag}>\n",
                    v3(xyz),
                    v3(rpy)
                );
            }
        }
        self.out.push_str("  </link>\n");
    }
    /// A frame link without mass.
    fn frame(&mut self, name: &str) {
        let _ = writeln!(self.out, "  <link name=\"{name}\"/>");
    }
    /// A revolute joint between `links` (parent, child) at `xyz` in the parent, with its
    /// position limits `lim` and its (effort, velocity) limits.
    fn joint(
        &mut self,
        name: &str,
        (parent, child): (&str, &str),
        xyz: [f64; 3],
        axis: [f64; 3],
        lim: (f64, f64),
        (effort, vel): (f64, f64),
    ) {
        let _ = write!(
            self.out,
            "  <joint name=\"{name}\" type=\"revolute\">\n    <parent link=\"{parent}\"/>\n    <child link=\"{child}\"/>\n    <origin xyz=\"{}\" rpy=\"0 0 0\"/>\n    <axis xyz=\"{}\"/>\n    <limit lower=\"{}\" upper=\"{}\" effort=\"{effort}\" velocity=\"{vel}\"/>\n  </joint>\n",
            v3(xyz),
            v3(axis),
            lim.0,
            lim.1
        );
    }
    fn fixed(&mut self, name: &str, parent: &str, child: &str, xyz: [f64; 3]) {
        let _ = write!(
            self.out,
            "  <joint name=\"{name}\" type=\"fixed\">\n    <parent link=\"{parent}\"/>\n    <child link=\"{child}\"/>\n    <origin xyz=\"{}\" rpy=\"0 0 0\"/>\n  </joint>\n",
            v3(xyz)
        );
    }
}

const X: [f64; 3] = [1.0, 0.0, 0.0];
const Y: [f64; 3] = [0.0, 1.0, 0.0];
const Z: [f64; 3] = [0.0, 0.0, 1.0];

/// The URDF text of the built-in humanoid.
pub fn urdf() -> String {
    let mut b = Builder {
        out: String::from("<?xml version=\"1.0\"?>\n<!-- Postura built-in humanoid (generated). -->\n<robot name=\"postura_humanoid\">\n"),
    };
    let half_pi = std::f64::consts::FRAC_PI_2;
    b.link(
        "pelvis",
        10.0,
        [0.0, 0.0, 0.02],
        [0.2, 0.3, 0.15],
        Geo::Cyl(0.1, 0.12, [0.0, 0.0, 0.0], [half_pi, 0.0, 0.0]),
    );
    add_legs(&mut b);
    add_torso_and_head(&mut b);
    add_arms(&mut b);
    b.out.push_str("</robot>\n");
    b.out
}

/// Both legs: hip yaw, roll and pitch, knee, ankle pitch and roll, and the sole frame.
fn add_legs(b: &mut Builder) {
    for (side, s) in [("left", 1.0), ("right", -1.0)] {
        let n = |x: &str| format!("{side}_{x}");
        // Leg: hip yaw, roll, pitch (one point), knee, ankle pitch, roll.
        b.link(
            &n("hip_yaw_link"),
            1.0,
            [0.0, 0.0, -0.02],
            [0.08, 0.08, 0.06],
            Geo::None,
        );
        b.link(
            &n("hip_roll_link"),
            1.0,
            [0.0, 0.0, 0.0],
            [0.08, 0.08, 0.08],
            Geo::None,
        );
        b.link(
            &n("thigh"),
            6.0,
            [0.0, 0.0, -0.18],
            [0.12, 0.12, 0.4],
            Geo::Cyl(0.065, 0.26, [0.0, 0.0, -0.2], [0.0; 3]),
        );
        b.link(
            &n("shank"),
            3.5,
            [0.0, 0.0, -0.17],
            [0.09, 0.09, 0.4],
            Geo::Cyl(0.05, 0.26, [0.0, 0.0, -0.2], [0.0; 3]),
        );
        b.link(
            &n("ankle_link"),
            0.3,
            [0.0, 0.0, 0.0],
            [0.05, 0.05, 0.05],
            Geo::None,
        );
        b.link(
            &n("foot"),
            1.2,
            [0.02, 0.0, -0.05],
            [0.22, 0.12, 0.05],
            Geo::Box([0.22, 0.12, 0.05], [0.02, 0.0, -0.055]),
        );
        b.frame(&n("sole"));
        let (roll_lo, roll_hi) = if s > 0.0 { (-0.5, 0.8) } else { (-0.8, 0.5) };
        let (yaw_lo, yaw_hi) = if s > 0.0 { (-0.5, 0.9) } else { (-0.9, 0.5) };
        b.joint(
            &n("hip_yaw_joint"),
            ("pelvis", &n("hip_yaw_link")),
            [0.0, s * 0.09, -0.05],
            Z,
            (yaw_lo, yaw_hi),
            (100.0, 6.0),
        );
        b.joint(
            &n("hip_roll_joint"),
            (&n("hip_yaw_link"), &n("hip_roll_link")),
            [0.0, 0.0, 0.0],
            X,
            (roll_lo, roll_hi),
            (150.0, 6.0),
        );
        b.joint(
            &n("hip_pitch_joint"),
            (&n("hip_roll_link"), &n("thigh")),
            [0.0, 0.0, 0.0],
            Y,
            (-2.0, 0.6),
            (200.0, 6.0),
        );
        b.joint(
            &n("knee_joint"),
            (&n("thigh"), &n("shank")),
            [0.0, 0.0, -0.4],
            Y,
            (0.0, 2.4),
            (250.0, 8.0),
        );
        b.joint(
            &n("ankle_pitch_joint"),
            (&n("shank"), &n("ankle_link")),
            [0.0, 0.0, -0.4],
            Y,
            (-1.2, 0.8),
            (150.0, 6.0),
        );
        b.joint(
            &n("ankle_roll_joint"),
            (&n("ankle_link"), &n("foot")),
            [0.0, 0.0, 0.0],
            X,
            (-0.5, 0.5),
            (80.0, 6.0),
        );
        b.fixed(&n("sole_joint"), &n("foot"), &n("sole"), [0.02, 0.0, -0.08]);
    }
}

/// The torso (yaw, pitch: the chest) and the head (neck yaw, pitch) above the pelvis.
fn add_torso_and_head(b: &mut Builder) {
    // Torso and head.
    b.link(
        "torso_yaw_link",
        2.0,
        [0.0, 0.0, 0.03],
        [0.15, 0.2, 0.08],
        Geo::None,
    );
    b.link(
        "chest",
        12.0,
        [0.0, 0.0, 0.2],
        [0.22, 0.32, 0.38],
        Geo::Cyl(0.13, 0.22, [0.0, 0.0, 0.23], [0.0; 3]),
    );
    b.link(
        "neck_yaw_link",
        0.5,
        [0.0, 0.0, 0.03],
        [0.06, 0.06, 0.06],
        Geo::None,
    );
    b.link(
        "head",
        4.0,
        [0.01, 0.0, 0.1],
        [0.18, 0.16, 0.22],
        Geo::Sphere(0.11, [0.01, 0.0, 0.11]),
    );
    b.joint(
        "torso_yaw_joint",
        ("pelvis", "torso_yaw_link"),
        [0.0, 0.0, 0.1],
        Z,
        (-0.8, 0.8),
        (150.0, 5.0),
    );
    b.joint(
        "torso_pitch_joint",
        ("torso_yaw_link", "chest"),
        [0.0, 0.0, 0.06],
        Y,
        (-0.3, 1.1),
        (200.0, 5.0),
    );
    b.joint(
        "neck_yaw_joint",
        ("chest", "neck_yaw_link"),
        [0.0, 0.0, 0.42],
        Z,
        (-1.3, 1.3),
        (10.0, 6.0),
    );
    b.joint(
        "neck_pitch_joint",
        ("neck_yaw_link", "head"),
        [0.0, 0.0, 0.05],
        Y,
        (-0.5, 0.8),
        (10.0, 6.0),
    );
}

/// Both arms: shoulder pitch, roll and yaw, elbow, wrist yaw, pitch and roll, and the hand
/// with its palm frame.
fn add_arms(b: &mut Builder) {
    // Arms.
    for (side, s) in [("left", 1.0), ("right", -1.0)] {
        let n = |x: &str| format!("{side}_{x}");
        b.link(
            &n("shoulder_pitch_link"),
            0.8,
            [0.0, s * 0.02, 0.0],
            [0.08, 0.08, 0.08],
            Geo::None,
        );
        b.link(
            &n("shoulder_roll_link"),
            0.8,
            [0.0, 0.0, -0.03],
            [0.08, 0.08, 0.08],
            Geo::None,
        );
        b.link(
            &n("upper_arm"),
            2.0,
            [0.0, 0.0, -0.14],
            [0.08, 0.08, 0.28],
            Geo::Cyl(0.045, 0.18, [0.0, 0.0, -0.15], [0.0; 3]),
        );
        b.link(
            &n("forearm"),
            1.3,
            [0.0, 0.0, -0.12],
            [0.07, 0.07, 0.25],
            Geo::Cyl(0.04, 0.17, [0.0, 0.0, -0.13], [0.0; 3]),
        );
        b.link(
            &n("wrist_yaw_link"),
            0.3,
            [0.0, 0.0, 0.0],
            [0.05, 0.05, 0.05],
            Geo::None,
        );
        b.link(
            &n("wrist_pitch_link"),
            0.3,
            [0.0, 0.0, 0.0],
            [0.05, 0.05, 0.05],
            Geo::None,
        );
        b.link(
            &n("palm"),
            0.6,
            [0.0, 0.0, -0.07],
            [0.05, 0.09, 0.14],
            Geo::Box([0.04, 0.09, 0.12], [0.0, 0.0, -0.08]),
        );
        b.frame(&n("hand"));
        let (roll_lo, roll_hi) = if s > 0.0 { (-0.3, 2.8) } else { (-2.8, 0.3) };
        b.joint(
            &n("shoulder_pitch_joint"),
            ("chest", &n("shoulder_pitch_link")),
            [0.0, s * 0.2, 0.35],
            Y,
            (-3.1, 1.0),
            (60.0, 6.0),
        );
        b.joint(
            &n("shoulder_roll_joint"),
            (&n("shoulder_pitch_link"), &n("shoulder_roll_link")),
            [0.0, 0.0, 0.0],
            X,
            (roll_lo, roll_hi),
            (60.0, 6.0),
        );
        b.joint(
            &n("shoulder_yaw_joint"),
            (&n("shoulder_roll_link"), &n("upper_arm")),
            [0.0, 0.0, 0.0],
            Z,
            (-1.8, 1.8),
            (40.0, 6.0),
        );
        b.joint(
            &n("elbow_joint"),
            (&n("upper_arm"), &n("forearm")),
            [0.0, 0.0, -0.28],
            Y,
            (-2.4, 0.05),
            (40.0, 6.0),
        );
        b.joint(
            &n("wrist_yaw_joint"),
            (&n("forearm"), &n("wrist_yaw_link")),
            [0.0, 0.0, -0.25],
            Z,
            (-1.8, 1.8),
            (15.0, 6.0),
        );
        b.joint(
            &n("wrist_pitch_joint"),
            (&n("wrist_yaw_link"), &n("wrist_pitch_link")),
            [0.0, 0.0, 0.0],
            Y,
            (-1.2, 1.2),
            (15.0, 6.0),
        );
        b.joint(
            &n("wrist_roll_joint"),
            (&n("wrist_pitch_link"), &n("palm")),
            [0.0, 0.0, 0.0],
            X,
            (-1.0, 1.0),
            (15.0, 6.0),
        );
        b.fixed(&n("hand_joint"), &n("palm"), &n("hand"), [0.0, 0.0, -0.08]);
    }
}

/// The half-sitting posture of the built-in humanoid (joint name, value).
pub fn half_sitting() -> Vec<(String, f64)> {
    let mut v = Vec::new();
    for side in ["left", "right"] {
        let s = if side == "left" { 1.0 } else { -1.0 };
        let leg = [
            ("hip_pitch_joint", -0.4),
            ("knee_joint", 0.8),
            ("ankle_pitch_joint", -0.4),
        ];
        let arm = [
            ("shoulder_pitch_joint", 0.1),
            ("shoulder_roll_joint", s * 0.2),
            ("elbow_joint", -0.5),
        ];
        for (j, x) in leg.iter().chain(arm.iter()) {
            v.push((format!("{side}_{j}"), *x));
        }
    }
    v
}

/// The SRDF text of the built-in humanoid (half_sitting posture, disabled pairs).
pub fn srdf() -> String {
    let mut s = String::from("<?xml version=\"1.0\"?>\n<robot name=\"postura_humanoid\">\n  <group_state name=\"half_sitting\" group=\"all\">\n");
    for (j, x) in half_sitting() {
        let _ = writeln!(s, "    <joint name=\"{j}\" value=\"{x}\"/>");
    }
    s.push_str("  </group_state>\n");
    let mut pairs = vec![
        ("pelvis", "chest".to_string()),
        ("chest", "head".to_string()),
    ];
    for side in ["left", "right"] {
        pairs.push(("pelvis", format!("{side}_thigh")));
        pairs.push(("chest", format!("{side}_upper_arm")));
    }
    for (a, b2) in &pairs {
        let _ = writeln!(
            s,
            "  <disable_collisions link1=\"{a}\" link2=\"{b2}\" reason=\"Adjacent\"/>"
        );
    }
    for side in ["left", "right"] {
        let _ = writeln!(s, "  <disable_collisions link1=\"{side}_shank\" link2=\"{side}_foot\" reason=\"Adjacent\"/>");
        let _ = writeln!(s, "  <disable_collisions link1=\"{side}_forearm\" link2=\"{side}_palm\" reason=\"Adjacent\"/>");
    }
    s.push_str("</robot>\n");
    s
}

/// Loads the built-in humanoid (free-flyer unless `root` says otherwise) with its SRDF.
pub fn model(root: RootKind) -> Result<Model, RobotError> {
    let opts = LoadOptions {
        root,
        srdf_xml: Some(srdf()),
        ..LoadOptions::default()
    };
    Model::from_urdf_str(&urdf(), &opts)
}
