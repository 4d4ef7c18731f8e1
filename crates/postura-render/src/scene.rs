//! The scene of a posture result (docs/formats.md, "Posture result"): the robots posed
//! with their collision shapes and centres of mass, the environment objects, and the
//! contacts with their forces, normals and friction coefficients.

use crate::error::{field, RenderError};
use crate::mesh::{self, Tri};
use nalgebra::Vector3;
use postura_robot::{
    load_robot_with, CollisionMeshes, CollisionModel, CollisionOptions, ConvexShape, Data,
    LoadOptions, RootKind, ShapeKind,
};
use serde_json::Value;
use std::path::{Path, PathBuf};

/// Height (m) above the lowest upward contact point within which contact points count in
/// the support polygon.
pub const SUPPORT_LEVEL: f64 = 0.02;

/// Where robot files are found and which shapes stand for the links.
#[derive(Debug, Clone)]
pub struct SceneOptions {
    /// Root folder for relative robot paths (as `postura solve --robots`).
    pub robots_root: Option<PathBuf>,
    /// The result file's folder, the second place relative robot paths are looked for.
    pub result_dir: Option<PathBuf>,
    /// Capsules (the shapes the solver keeps apart) or convex hulls of the collision
    /// geometry.
    pub shapes: ShapeKind,
}

impl Default for SceneOptions {
    fn default() -> Self {
        SceneOptions {
            robots_root: None,
            result_dir: None,
            shapes: ShapeKind::Capsules,
        }
    }
}

/// A robot of the scene, posed.
#[derive(Debug, Clone)]
pub struct SceneRobot {
    /// Name in the result.
    pub name: String,
    /// Its collision shapes' triangles (world).
    pub triangles: Vec<Tri>,
    /// Centre of mass (world).
    pub com: Vector3<f64>,
    /// Total mass (kg).
    pub mass: f64,
}

/// A plane of the environment.
#[derive(Debug, Clone)]
pub struct ScenePlane {
    /// Object name.
    pub name: String,
    /// A point of the plane (the centre of a bounded one).
    pub origin: Vector3<f64>,
    /// Unit normal.
    pub normal: Vector3<f64>,
    /// In-plane unit axes.
    pub axes: (Vector3<f64>, Vector3<f64>),
    /// Half extents along the axes; `None` for an unbounded plane.
    pub half_extents: Option<[f64; 2]>,
}

/// A contact of the result.
#[derive(Debug, Clone)]
pub struct SceneContact {
    /// Contact name.
    pub name: String,
    /// Contact frame origin (world).
    pub point: Vector3<f64>,
    /// Resultant force on the robot (world, N).
    pub force: Vector3<f64>,
    /// Couple about `point` (world, N·m).
    pub torque: Vector3<f64>,
    /// Unit normal into the robot, for unilateral contacts.
    pub normal: Option<Vector3<f64>>,
    /// Friction coefficient where friction applies.
    pub friction: Option<f64>,
    /// Corner (point, force) pairs of a planar contact.
    pub corners: Vec<(Vector3<f64>, Vector3<f64>)>,
}

/// Everything drawn for a result.
#[derive(Debug, Clone)]
pub struct Scene {
    /// One line saying what the result is (status, iterations, verification).
    pub title: String,
    /// Gravity (world).
    pub gravity: Vector3<f64>,
    /// Robots.
    pub robots: Vec<SceneRobot>,
    /// Environment planes.
    pub planes: Vec<ScenePlane>,
    /// Environment solids (name, triangles).
    pub solids: Vec<(String, Vec<Tri>)>,
    /// Contacts.
    pub contacts: Vec<SceneContact>,
    /// Notices met while building the scene (links without a usable shape).
    pub warnings: Vec<String>,
}

fn get<'a>(v: &'a Value, key: &str, at: &str) -> Result<&'a Value, RenderError> {
    v.get(key)
        .ok_or_else(|| field(format!("{at}.{key}"), "missing"))
}

fn num(v: &Value, at: &str) -> Result<f64, RenderError> {
    v.as_f64()
        .filter(|x| x.is_finite())
        .ok_or_else(|| field(at, format!("expected a finite number, got {v}")))
}

fn vec3(v: &Value, at: &str) -> Result<Vector3<f64>, RenderError> {
    match v.as_array() {
        Some(a) if a.len() == 3 => Ok(Vector3::new(
            num(&a[0], &format!("{at}[0]"))?,
            num(&a[1], &format!("{at}[1]"))?,
            num(&a[2], &format!("{at}[2]"))?,
        )),
        _ => Err(field(at, format!("expected 3 numbers, got {v}"))),
    }
}

fn opt_vec3(v: &Value, key: &str, at: &str) -> Result<Option<Vector3<f64>>, RenderError> {
    match v.get(key) {
        None | Some(Value::Null) => Ok(None),
        Some(x) => vec3(x, &format!("{at}.{key}")).map(Some),
    }
}

fn quat(v: &Value, at: &str) -> Result<[f64; 4], RenderError> {
    match v.as_array() {
        Some(a) if a.len() == 4 => {
            let mut q = [0.0; 4];
            for (k, x) in a.iter().enumerate() {
                q[k] = num(x, &format!("{at}[{k}]"))?;
            }
            Ok(q)
        }
        _ => Err(field(
            at,
            format!("expected 4 numbers (w, x, y, z), got {v}"),
        )),
    }
}

fn rotation(q: [f64; 4], at: &str) -> Result<nalgebra::Matrix3<f64>, RenderError> {
    let q = nalgebra::Quaternion::new(q[0], q[1], q[2], q[3]);
    if q.norm().is_nan() || q.norm() <= 1e-9 {
        return Err(field(at, "zero quaternion"));
    }
    Ok(*nalgebra::UnitQuaternion::from_quaternion(q)
        .to_rotation_matrix()
        .matrix())
}

impl Scene {
    /// The scene of a result JSON: loads each robot from its `urdf` (a `builtin:` name,
    /// an absolute path, or a path under `robots_root`, the result's folder or the
    /// working directory), poses it, and reads the environment and the contacts.
    pub fn from_result(result: &Value, options: &SceneOptions) -> Result<Scene, RenderError> {
        let mut warnings = Vec::new();
        let gravity = match result.get("gravity_world") {
            Some(g) => vec3(g, "gravity_world")?,
            None => Vector3::new(0.0, 0.0, -9.81),
        };
        let robots_json = get(result, "robots", "result")?
            .as_array()
            .ok_or_else(|| field("robots", "expected a list"))?;
        let mut robots = Vec::new();
        for (i, r) in robots_json.iter().enumerate() {
            robots.push(robot(r, i, gravity, options, &mut warnings)?);
        }
        let (planes, solids) = match result.get("environment") {
            Some(env) => environment(env)?,
            None => (Vec::new(), Vec::new()),
        };
        let contacts = match result.get("contacts") {
            Some(Value::Array(cs)) => cs
                .iter()
                .enumerate()
                .map(|(i, c)| contact(c, &format!("contacts[{i}]")))
                .collect::<Result<Vec<_>, _>>()?,
            Some(_) => return Err(field("contacts", "expected a list")),
            None => Vec::new(),
        };
        Ok(Scene {
            title: title(result),
            gravity,
            robots,
            planes,
            solids,
            contacts,
            warnings,
        })
    }

    /// The unit vertical (against gravity; +z without gravity).
    pub fn up(&self) -> Vector3<f64> {
        (-self.gravity)
            .try_normalize(1e-12)
            .unwrap_or_else(Vector3::z)
    }

    /// The support polygon: the convex hull, in the horizontal plane, of the points of
    /// the contacts whose normal points up (within 30°) — their corners for planar
    /// contacts — at the lowest such level (within [`SUPPORT_LEVEL`] of the lowest
    /// point), drawn at that height. Empty without such contacts.
    pub fn support_polygon(&self) -> Vec<Vector3<f64>> {
        let up = self.up();
        let pts: Vec<Vector3<f64>> = self
            .contacts
            .iter()
            .filter(|c| {
                c.normal
                    .is_some_and(|n| n.dot(&up) > 30f64.to_radians().cos())
            })
            .flat_map(|c| {
                if c.corners.len() > 1 {
                    c.corners.iter().map(|(p, _)| *p).collect()
                } else {
                    vec![c.point]
                }
            })
            .collect();
        // The lowest level only: a hand on a table is no ground support.
        let Some(h) = pts.iter().map(|p| p.dot(&up)).min_by(f64::total_cmp) else {
            return Vec::new();
        };
        let pts: Vec<Vector3<f64>> = pts
            .into_iter()
            .filter(|p| p.dot(&up) <= h + SUPPORT_LEVEL)
            .collect();
        let (e1, e2) = mesh::orthonormal_pair(&up);
        let flat: Vec<(f64, f64)> = pts.iter().map(|p| (p.dot(&e1), p.dot(&e2))).collect();
        convex_hull_2d(flat)
            .into_iter()
            .map(|(a, b)| e1 * a + e2 * b + up * h)
            .collect()
    }

    /// The height (along [`Scene::up`]) of the ground: the support polygon's, else the
    /// lowest plane facing up, else 0.
    pub fn ground_height(&self) -> f64 {
        let up = self.up();
        if let Some(p) = self.support_polygon().first() {
            return p.dot(&up);
        }
        self.planes
            .iter()
            .filter(|p| p.normal.dot(&up) > 0.9)
            .map(|p| p.origin.dot(&up))
            .fold(None, |m: Option<f64>, h| Some(m.map_or(h, |m| m.min(h))))
            .unwrap_or(0.0)
    }
}

/// Andrew's monotone chain; counter-clockwise, without repeated or collinear points.
fn convex_hull_2d(mut p: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    p.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    p.dedup_by(|a, b| (a.0 - b.0).abs() < 1e-12 && (a.1 - b.1).abs() < 1e-12);
    if p.len() < 3 {
        return p;
    }
    let cross = |o: (f64, f64), a: (f64, f64), b: (f64, f64)| {
        (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0)
    };
    let mut hull: Vec<(f64, f64)> = Vec::new();
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &(f64, f64)>> = if pass == 0 {
            Box::new(p.iter())
        } else {
            Box::new(p.iter().rev())
        };
        for &q in iter {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], q) <= 0.0
            {
                hull.pop();
            }
            hull.push(q);
        }
        hull.pop();
    }
    hull
}

fn title(result: &Value) -> String {
    let status = result.get("status").and_then(Value::as_str).unwrap_or("?");
    let mut t = format!("status {status}");
    if let Some(it) = result.get("iterations").and_then(Value::as_u64) {
        t.push_str(&format!(", {it} iterations"));
    }
    match result
        .get("verification")
        .and_then(|v| v.get("verified"))
        .and_then(Value::as_bool)
    {
        Some(true) => t.push_str(", verified"),
        Some(false) => t.push_str(", does not verify"),
        None => {}
    }
    t
}

/// The robot file of `source`: a `builtin:` name as is, else the first existing path.
fn resolve_source(source: &str, at: &str, options: &SceneOptions) -> Result<String, RenderError> {
    if source.starts_with("builtin:") {
        return Ok(source.to_string());
    }
    let p = Path::new(source);
    let mut candidates = Vec::new();
    if p.is_absolute() {
        candidates.push(p.to_path_buf());
    } else {
        candidates.extend(options.robots_root.iter().map(|r| r.join(p)));
        candidates.extend(options.result_dir.iter().map(|r| r.join(p)));
        candidates.push(p.to_path_buf());
    }
    match candidates.iter().find(|c| c.is_file()) {
        Some(c) => Ok(c.to_string_lossy().into_owned()),
        None => {
            let looked: Vec<String> = candidates.iter().map(|c| c.display().to_string()).collect();
            Err(field(
                at,
                format!(
                    "robot file not found (looked for {}; give --robots DIR)",
                    looked.join(", ")
                ),
            ))
        }
    }
}

fn robot(
    r: &Value,
    i: usize,
    gravity: Vector3<f64>,
    options: &SceneOptions,
    warnings: &mut Vec<String>,
) -> Result<SceneRobot, RenderError> {
    let at = format!("robots[{i}]");
    let name = get(r, "name", &at)?.as_str().unwrap_or("?").to_string();
    let source = get(r, "urdf", &at)?
        .as_str()
        .ok_or_else(|| field(format!("{at}.urdf"), "expected a string"))?;
    let fixed = r
        .get("fixed_base")
        .and_then(Value::as_bool)
        .unwrap_or(false);
    let path = resolve_source(source, &format!("{at}.urdf"), options)?;
    let load = LoadOptions {
        root: if fixed {
            RootKind::Fixed
        } else {
            RootKind::FreeFlyer
        },
        collision_meshes: CollisionMeshes::Skip,
        ..LoadOptions::default()
    };
    let err = |source| RenderError::Robot {
        robot: name.clone(),
        source,
    };
    let model = load_robot_with(&path, None, &load)
        .and_then(|m| {
            if m.gravity() != gravity {
                m.with_gravity(gravity)
            } else {
                Ok(m)
            }
        })
        .map_err(err)?;
    let (t, q) = match r.get("base") {
        Some(b) if !fixed => (
            vec3(
                get(b, "translation", &format!("{at}.base"))?,
                &format!("{at}.base.translation"),
            )?,
            quat(
                get(b, "rotation_wxyz", &format!("{at}.base"))?,
                &format!("{at}.base.rotation_wxyz"),
            )?,
        ),
        _ => (Vector3::zeros(), [1.0, 0.0, 0.0, 0.0]),
    };
    let joints_at = format!("{at}.joints");
    let mut joints = Vec::new();
    if let Some(js) = r.get("joints") {
        let js = js
            .as_object()
            .ok_or_else(|| field(&joints_at, "expected an object"))?;
        for (k, v) in js {
            joints.push((k.clone(), num(v, &format!("{joints_at}.{k}"))?));
        }
    }
    let mut x = model
        .configuration_from_named([t.x, t.y, t.z], q, &joints)
        .map_err(err)?;
    if let Some(bs) = r.get("ball_joints") {
        let balls_at = format!("{at}.ball_joints");
        let bs = bs
            .as_object()
            .ok_or_else(|| field(&balls_at, "expected an object"))?;
        for (k, v) in bs {
            let at_k = format!("{balls_at}.{k}");
            let q = quat(v, &at_k)?;
            let n2: f64 = q.iter().map(|a| a * a).sum();
            if n2.is_nan() || n2 <= 1e-18 {
                return Err(field(&at_k, "zero or non-finite quaternion"));
            }
            let b = model.ball_index(k).map_err(err)?;
            model.set_ball_rotation(&mut x, b, &postura_robot::spatial::quat_wxyz_to_matrix(q));
        }
    }
    let mut data = Data::new(&model);
    model.forward_kinematics(&mut data, &x).map_err(err)?;
    let com = model.center_of_mass(&mut data).map_err(err)?;
    let cm = CollisionModel::build(
        &model,
        CollisionOptions {
            kind: options.shapes,
            skip_unusable_meshes: true,
        },
    )
    .map_err(err)?;
    warnings.extend(cm.skipped().iter().map(|w| format!("robot '{name}': {w}")));
    let mut triangles = Vec::new();
    for s in cm.shapes() {
        let (rot, tr) = model.link_placement(&data, s.link);
        triangles.extend(mesh::shape_triangles(&s.shape, &rot, &tr));
    }
    Ok(SceneRobot {
        name,
        triangles,
        com,
        mass: model.total_mass(),
    })
}

/// The planes and the solids (name, triangles) of the environment.
type Environment = (Vec<ScenePlane>, Vec<(String, Vec<Tri>)>);

fn environment(env: &Value) -> Result<Environment, RenderError> {
    let list = env
        .as_array()
        .ok_or_else(|| field("environment", "expected a list"))?;
    let mut planes = Vec::new();
    let mut solids = Vec::new();
    for (i, o) in list.iter().enumerate() {
        let at = format!("environment[{i}]");
        let name = o
            .get("name")
            .and_then(Value::as_str)
            .unwrap_or("?")
            .to_string();
        let kind = get(o, "type", &at)?.as_str().unwrap_or("");
        let v = |key: &str| -> Result<Vector3<f64>, RenderError> {
            vec3(get(o, key, &at)?, &format!("{at}.{key}"))
        };
        let pos = |key: &str| -> Result<f64, RenderError> {
            let x = num(get(o, key, &at)?, &format!("{at}.{key}"))?;
            if x > 0.0 {
                Ok(x)
            } else {
                Err(field(format!("{at}.{key}"), "must be positive"))
            }
        };
        if kind == "plane" {
            let normal = v("normal")?
                .try_normalize(1e-12)
                .ok_or_else(|| field(format!("{at}.normal"), "zero normal"))?;
            let guess =
                opt_vec3(o, "x_axis", &at)?.unwrap_or_else(|| mesh::orthonormal_pair(&normal).0);
            let u = (guess - normal * normal.dot(&guess))
                .try_normalize(1e-9)
                .unwrap_or_else(|| mesh::orthonormal_pair(&normal).0);
            let half_extents = match o.get("half_extents") {
                None | Some(Value::Null) => None,
                Some(h) => {
                    let a = h
                        .as_array()
                        .filter(|a| a.len() == 2)
                        .ok_or_else(|| field(format!("{at}.half_extents"), "expected 2 numbers"))?;
                    Some([
                        num(&a[0], &format!("{at}.half_extents[0]"))?,
                        num(&a[1], &format!("{at}.half_extents[1]"))?,
                    ])
                }
            };
            planes.push(ScenePlane {
                name,
                origin: v("point")?,
                normal,
                axes: (u, normal.cross(&u)),
                half_extents,
            });
            continue;
        }
        let r = rotation(
            quat(
                get(o, "rotation_wxyz", &at)?,
                &format!("{at}.rotation_wxyz"),
            )?,
            &format!("{at}.rotation_wxyz"),
        )?;
        if kind == "smooth_mesh" {
            // The limit surface's patches as quads (object frame), two triangles each.
            let t = v("translation")?;
            let quads = get(o, "quads", &at)?
                .as_array()
                .ok_or_else(|| field(format!("{at}.quads"), "expected a list"))?;
            let mut tris = Vec::with_capacity(2 * quads.len());
            for (k, q) in quads.iter().enumerate() {
                let qa = format!("{at}.quads[{k}]");
                let c = q
                    .as_array()
                    .filter(|c| c.len() == 4)
                    .ok_or_else(|| field(qa.clone(), "expected 4 points"))?;
                let p: Vec<Vector3<f64>> = c
                    .iter()
                    .enumerate()
                    .map(|(i, x)| vec3(x, &format!("{qa}[{i}]")).map(|x| t + r * x))
                    .collect::<Result<_, _>>()?;
                tris.push([p[0], p[1], p[2]]);
                tris.push([p[0], p[2], p[3]]);
            }
            solids.push((name, tris));
            continue;
        }
        let shape = match kind {
            "sphere" => ConvexShape::Sphere {
                center: opt_vec3(o, "center", &at)?.unwrap_or_else(Vector3::zeros),
                radius: pos("radius")?,
            },
            "capsule" => ConvexShape::Capsule {
                a: v("a")?,
                b: v("b")?,
                radius: pos("radius")?,
            },
            "box" => ConvexShape::Box {
                half_extents: v("half_extents")?,
            },
            "superellipsoid" | "cylinder" | "segment" => {
                let pts = surface_points(o, kind, &at)?;
                ConvexShape::hull(&pts)
                    .ok_or_else(|| field(format!("{at}.type"), "degenerate surface"))?
            }
            "mesh" => {
                let pts = get(o, "vertices", &at)?
                    .as_array()
                    .ok_or_else(|| field(format!("{at}.vertices"), "expected a list"))?
                    .iter()
                    .enumerate()
                    .map(|(k, p)| vec3(p, &format!("{at}.vertices[{k}]")))
                    .collect::<Result<Vec<_>, _>>()?;
                ConvexShape::hull(&pts)
                    .ok_or_else(|| field(format!("{at}.vertices"), "degenerate point set"))?
            }
            other => {
                return Err(field(
                    format!("{at}.type"),
                    format!("unknown object type '{other}' (plane, sphere, capsule, box, mesh, superellipsoid, cylinder, segment, smooth_mesh)"),
                ))
            }
        };
        let t = v("translation")?;
        solids.push((name, mesh::shape_triangles(&shape, &r, &t)));
    }
    Ok((planes, solids))
}

fn contact(c: &Value, at: &str) -> Result<SceneContact, RenderError> {
    let v = |key: &str| -> Result<Vector3<f64>, RenderError> {
        vec3(get(c, key, at)?, &format!("{at}.{key}"))
    };
    let mut corners = Vec::new();
    if let Some(Value::Array(pf)) = c.get("point_forces") {
        for (k, p) in pf.iter().enumerate() {
            let pa = format!("{at}.point_forces[{k}]");
            corners.push((
                vec3(get(p, "point_world", &pa)?, &format!("{pa}.point_world"))?,
                vec3(get(p, "force_world", &pa)?, &format!("{pa}.force_world"))?,
            ));
        }
    }
    Ok(SceneContact {
        name: c
            .get("name")
            .and_then(Value::as_str)
            .unwrap_or("?")
            .to_string(),
        point: v("point_world")?,
        force: v("force_world")?,
        torque: opt_vec3(c, "torque_world", at)?.unwrap_or_else(Vector3::zeros),
        normal: opt_vec3(c, "normal_world", at)?.and_then(|n| n.try_normalize(1e-12)),
        friction: c.get("friction_coefficient").and_then(Value::as_f64),
        corners,
    })
}

/// Points sampled on a contact-only surface of the result (docs/formats.md,
/// "environment"), in its own frame, whose convex hull draws it: a superellipsoid
/// (eq. 33) on a latitude–longitude grid, a cylinder's two rims, a segment as a thin bar.
fn surface_points(o: &Value, kind: &str, at: &str) -> Result<Vec<Vector3<f64>>, RenderError> {
    let numbers = |key: &str, n: usize| -> Result<Vec<f64>, RenderError> {
        let a = get(o, key, at)?
            .as_array()
            .filter(|a| a.len() == n)
            .ok_or_else(|| field(format!("{at}.{key}"), format!("expected {n} numbers")))?;
        a.iter()
            .enumerate()
            .map(|(k, x)| num(x, &format!("{at}.{key}[{k}]")))
            .collect()
    };
    let scalar = |key: &str| num(get(o, key, at)?, &format!("{at}.{key}"));
    // sign(c)|c|^e, the signed power of the superquadric parametrization.
    let spow = |c: f64, e: f64| c.signum() * c.abs().powf(e);
    let tau = std::f64::consts::TAU;
    let mut pts = Vec::new();
    match kind {
        "superellipsoid" => {
            let (radii, ex) = (numbers("radii", 3)?, numbers("exponents", 2)?);
            for i in 0..=12 {
                let eta = std::f64::consts::PI * (i as f64 / 12.0 - 0.5);
                for k in 0..24 {
                    let w = tau * k as f64 / 24.0;
                    let (ce, se) = (spow(eta.cos(), 2.0 / ex[1]), spow(eta.sin(), 2.0 / ex[1]));
                    pts.push(Vector3::new(
                        radii[0] * ce * spow(w.cos(), 2.0 / ex[0]),
                        radii[1] * ce * spow(w.sin(), 2.0 / ex[0]),
                        radii[2] * se,
                    ));
                }
            }
        }
        "cylinder" => {
            let (r, h) = (scalar("radius")?, scalar("half_length")?);
            for k in 0..32 {
                let w = tau * k as f64 / 32.0;
                for z in [-h, h] {
                    pts.push(Vector3::new(r * w.cos(), r * w.sin(), z));
                }
            }
        }
        _ => {
            let (h, r) = (scalar("half_length")?, 0.01);
            for k in 0..8 {
                let w = tau * k as f64 / 8.0;
                for x in [-h, h] {
                    pts.push(Vector3::new(x, r * w.cos(), r * w.sin()));
                }
            }
        }
    }
    Ok(pts)
}

#[cfg(test)]
mod tests {
    use super::{convex_hull_2d, surface_points};

    /// The sampled points lie on the surfaces: the superellipsoid's implicit function
    /// (eq. 33) is 1, the cylinder's rims at radius ρ and ±h.
    #[test]
    fn surface_samples_lie_on_their_surfaces() {
        let o = serde_json::json!({"radii": [0.3, 0.2, 0.4], "exponents": [4.0, 2.5]});
        let pts = surface_points(&o, "superellipsoid", "e").unwrap();
        for p in &pts {
            let (x, y, z) = (p.x / 0.3, p.y / 0.2, p.z / 0.4);
            let f = (x.abs().powf(4.0) + y.abs().powf(4.0)).powf(2.5 / 4.0) + z.abs().powf(2.5);
            assert!((f - 1.0).abs() < 1e-9, "S = {f} at {p:?}");
        }
        let o = serde_json::json!({"radius": 0.05, "half_length": 0.4});
        for p in surface_points(&o, "cylinder", "c").unwrap() {
            assert!(((p.x * p.x + p.y * p.y).sqrt() - 0.05).abs() < 1e-12);
            assert!((p.z.abs() - 0.4).abs() < 1e-12);
        }
        assert!(
            surface_points(&serde_json::json!({"radii": [1, 2]}), "superellipsoid", "e").is_err()
        );
    }

    #[test]
    fn hull_of_a_square_with_an_inner_point() {
        let h = convex_hull_2d(vec![
            (0.0, 0.0),
            (1.0, 0.0),
            (0.5, 0.5),
            (1.0, 1.0),
            (0.0, 1.0),
        ]);
        assert_eq!(h, vec![(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]);
    }
}
