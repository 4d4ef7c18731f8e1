//! `[[object]]`: environment objects (plane, box, sphere, capsule, convex mesh, and the
//! contact-only surfaces superellipsoid, cylinder and segment), their collision threshold
//! and the links they do not collide with.

use super::toml_types::ObjectToml;
use super::{quat, v, Ctx, ScenarioError};
use crate::functions::Plane;
use crate::problem::{EnvObject, EnvShape, FreeBody, RobotSpec};
use nalgebra::{Matrix3, Vector3};
use postura_robot::{ConvexShape, WorldShape};

/// One object table being read: where its errors point and what they name.
struct Obj<'a> {
    ctx: &'a Ctx<'a>,
    o: &'a ObjectToml,
    /// The table's name in errors (`object[i] 'name'`).
    f: String,
    /// Offset of its `type`, where its errors point.
    at: usize,
}

impl Obj<'_> {
    fn err<T>(&self, key: &str, message: impl Into<String>) -> Result<T, ScenarioError> {
        self.ctx.err(self.at, format!("{}.{key}", self.f), message)
    }

    /// A required finite 3-vector.
    fn need3(&self, x: Option<[f64; 3]>, name: &str) -> Result<Vector3<f64>, ScenarioError> {
        match x {
            Some(a) if a.iter().all(|c| c.is_finite()) => Ok(v(a)),
            Some(_) => self.err(name, "must be finite"),
            None => self.err(name, format!("required for a {}", self.o.kind.get_ref())),
        }
    }

    /// A required positive finite number.
    fn positive(&self, x: Option<f64>, name: &str) -> Result<f64, ScenarioError> {
        match x {
            Some(r) if r.is_finite() && r > 0.0 => Ok(r),
            Some(r) => self.err(name, format!("must be positive, got {r}")),
            None => self.err(name, format!("required for a {}", self.o.kind.get_ref())),
        }
    }
}

/// The object of table `i`; `robots` resolve `ignore_links`, `environment` holds the
/// objects read before it (names are unique).
pub(super) fn parse_object(
    ctx: &Ctx<'_>,
    i: usize,
    o: &ObjectToml,
    robots: &[RobotSpec],
    environment: &[EnvObject],
) -> Result<EnvObject, ScenarioError> {
    let obj = Obj {
        ctx,
        o,
        f: format!("object[{i}] '{}'", o.name.get_ref()),
        at: o.kind.span().start,
    };
    let rotation = match o.rotation_wxyz {
        Some(q) => match quat(q) {
            Some(r) => r,
            None => return obj.err("rotation_wxyz", "zero or non-finite quaternion"),
        },
        None => Matrix3::identity(),
    };
    let solid = |shape: ConvexShape, center: Vector3<f64>| {
        EnvShape::Solid(WorldShape {
            shape,
            rotation,
            translation: center,
        })
    };
    if let Some(field) = inapplicable_object_field(o) {
        return obj.err(field, format!("does not apply to a {}", o.kind.get_ref()));
    }
    let shape = match o.kind.get_ref().as_str() {
        "plane" => plane(&obj)?,
        "box" => {
            let (shape, center) = box_shape(&obj)?;
            solid(shape, center)
        }
        "sphere" => {
            let (shape, center) = sphere(&obj)?;
            solid(shape, center)
        }
        "capsule" => {
            let (shape, center) = capsule(&obj)?;
            solid(shape, center)
        }
        "mesh" => {
            let (shape, center) = mesh(&obj)?;
            solid(shape, center)
        }
        "smooth_mesh" => {
            if o.collision.is_some() {
                return obj.err(
                    "collision",
                    "a smooth mesh is a contact surface only (its shape need not be convex); add box or mesh objects for collision",
                );
            }
            smooth_mesh(&obj, rotation)?
        }
        "superellipsoid" | "cylinder" | "segment" => {
            if o.collision.is_some() && o.kind.get_ref() == "segment" {
                return obj.err(
                    "collision",
                    "a segment is a contact surface only (no collision shape); add a capsule object for collision",
                );
            }
            parametric(&obj, rotation)?
        }
        other => {
            return obj.err(
                "type",
                format!("unknown object type '{other}' (plane, box, sphere, capsule, mesh, superellipsoid, cylinder, segment, smooth_mesh)"),
            )
        }
    };
    let ignore = ignored_links(&obj, robots)?;
    if let Some(m) = o.collision {
        if !(m.is_finite() && m >= 0.0) {
            return obj.err(
                "collision",
                format!("margin must be finite and >= 0, got {m}"),
            );
        }
    }
    let free = free_body(&obj)?;
    if environment.iter().any(|x| &x.name == o.name.get_ref()) {
        return ctx.err(
            o.name.span().start,
            format!("{}.name", obj.f),
            "duplicate object name",
        );
    }
    Ok(EnvObject {
        name: o.name.get_ref().clone(),
        shape,
        collision_margin: o.collision,
        ignore,
        free,
    })
}

/// The free body of an object with a `mass` (its placement then a variable), with its
/// centre of mass in the object's frame (default: the frame's origin).
fn free_body(obj: &Obj<'_>) -> Result<Option<FreeBody>, ScenarioError> {
    let o = obj.o;
    let Some(mass) = o.mass else {
        if o.center_of_mass.is_some() {
            return obj.err(
                "center_of_mass",
                "applies to a free object only (give its mass)",
            );
        }
        return Ok(None);
    };
    let kind = o.kind.get_ref().as_str();
    if matches!(kind, "plane" | "segment") {
        return obj.err(
            "mass",
            format!("a {kind} cannot be a free object (box, sphere, capsule, mesh, superellipsoid and cylinder can)"),
        );
    }
    if !(mass.is_finite() && mass > 0.0) {
        return obj.err("mass", format!("must be positive and finite, got {mass}"));
    }
    let center_of_mass = match o.center_of_mass {
        Some(c) if c.iter().all(|x| x.is_finite()) => v(c),
        Some(_) => return obj.err("center_of_mass", "must be finite"),
        None => Vector3::zeros(),
    };
    Ok(Some(FreeBody {
        mass,
        center_of_mass,
    }))
}

/// The first shape field given to an object whose type does not take it (such a field
/// would be ignored); None for an unknown type (reported later).
fn inapplicable_object_field(o: &ObjectToml) -> Option<&'static str> {
    let allowed: &[&str] = match o.kind.get_ref().as_str() {
        "plane" => &["point", "normal", "x_axis", "half_extents"],
        "box" => &["half_extents", "center", "rotation_wxyz"],
        "sphere" => &["radius", "center", "rotation_wxyz"],
        "capsule" => &["a", "b", "radius", "center", "rotation_wxyz"],
        "mesh" => &["vertices", "file", "center", "rotation_wxyz"],
        "superellipsoid" => &["half_extents", "exponents", "center", "rotation_wxyz"],
        "cylinder" => &["a", "b", "radius"],
        "segment" => &["a", "b"],
        "smooth_mesh" => &[
            "vertices",
            "faces",
            "file",
            "center",
            "rotation_wxyz",
            "star_center",
        ],
        _ => return None,
    };
    let given = [
        ("point", o.point.is_some()),
        ("normal", o.normal.is_some()),
        ("x_axis", o.x_axis.is_some()),
        ("half_extents", o.half_extents.is_some()),
        ("center", o.center.is_some()),
        ("rotation_wxyz", o.rotation_wxyz.is_some()),
        ("radius", o.radius.is_some()),
        ("a", o.a.is_some()),
        ("b", o.b.is_some()),
        ("vertices", o.vertices.is_some()),
        ("file", o.file.is_some()),
        ("exponents", o.exponents.is_some()),
        ("faces", o.faces.is_some()),
        ("star_center", o.star_center.is_some()),
    ];
    given
        .into_iter()
        .find(|(name, set)| *set && !allowed.contains(name))
        .map(|(name, _)| name)
}

/// A plane through `point` with `normal`, bounded by `half_extents = [a, b]` along
/// `x_axis` and normal × x_axis when given.
fn plane(obj: &Obj<'_>) -> Result<EnvShape, ScenarioError> {
    let o = obj.o;
    let he = match &o.half_extents {
        None => None,
        Some(h) if h.len() == 2 && h.iter().all(|x| x.is_finite() && *x > 0.0) => {
            Some([h[0], h[1]])
        }
        Some(_) => {
            return obj.err(
                "half_extents",
                "a plane takes 2 positive half extents [a, b]",
            )
        }
    };
    let p = Plane::new(
        obj.need3(o.point, "point")?,
        obj.need3(o.normal, "normal")?,
        o.x_axis.map(v),
        he,
    );
    match p {
        Some(p) => Ok(EnvShape::Plane(p)),
        None => obj.err("normal", "zero normal"),
    }
}

/// A box of 3 `half_extents` at `center`.
fn box_shape(obj: &Obj<'_>) -> Result<(ConvexShape, Vector3<f64>), ScenarioError> {
    let o = obj.o;
    let he = match &o.half_extents {
        Some(h) if h.len() == 3 && h.iter().all(|x| x.is_finite() && *x > 0.0) => {
            Vector3::new(h[0], h[1], h[2])
        }
        _ => return obj.err("half_extents", "a box takes 3 positive half extents"),
    };
    Ok((
        ConvexShape::Box { half_extents: he },
        obj.need3(o.center, "center")?,
    ))
}

/// A sphere of `radius` at `center`.
fn sphere(obj: &Obj<'_>) -> Result<(ConvexShape, Vector3<f64>), ScenarioError> {
    let o = obj.o;
    Ok((
        ConvexShape::Sphere {
            center: Vector3::zeros(),
            radius: obj.positive(o.radius, "radius")?,
        },
        obj.need3(o.center, "center")?,
    ))
}

/// A capsule of `radius` around the segment `a`–`b`, placed at `center` (default 0).
fn capsule(obj: &Obj<'_>) -> Result<(ConvexShape, Vector3<f64>), ScenarioError> {
    let o = obj.o;
    let c = o.center.map(v).unwrap_or_else(Vector3::zeros);
    Ok((
        ConvexShape::Capsule {
            a: obj.need3(o.a, "a")?,
            b: obj.need3(o.b, "b")?,
            radius: obj.positive(o.radius, "radius")?,
        },
        c,
    ))
}

/// The convex hull of `vertices` or of an STL `file`'s vertices, placed at `center`
/// (default 0).
fn mesh(obj: &Obj<'_>) -> Result<(ConvexShape, Vector3<f64>), ScenarioError> {
    let (ctx, o, f) = (obj.ctx, obj.o, &obj.f);
    let pts: Vec<Vector3<f64>> = match (&o.vertices, &o.file) {
        (Some(vs), None) => vs.iter().map(|p| v(*p)).collect(),
        (None, Some(file)) => {
            let path = ctx.resolve(file.get_ref());
            let bytes = std::fs::read(&path).or_else(|e| {
                ctx.err(
                    file.span().start,
                    format!("{f}.file"),
                    format!("{}: {e}", path.display()),
                )
            })?;
            postura_robot::read_stl_vertices(&bytes).or_else(|e| {
                ctx.err(
                    file.span().start,
                    format!("{f}.file"),
                    format!("{}: {e}", path.display()),
                )
            })?
        }
        _ => {
            return obj.err(
                "vertices",
                "a mesh takes `vertices` or an STL `file` (one of them)",
            )
        }
    };
    match ConvexShape::hull(&pts) {
        Some(h) => Ok((h, o.center.map(v).unwrap_or_else(Vector3::zeros))),
        None => obj.err("vertices", "degenerate point set (no 3-D convex hull)"),
    }
}

/// A closed mesh as a smooth contact surface (Sec. V-A): the Catmull–Clark limit surface
/// of `vertices` and `faces` (or of an OBJ or STL `file`, polygons kept), parametrized on
/// S² by rays from `star_center` (mesh frame; default: the mean of the vertices), placed
/// at `center` (default 0) turned by `rotation_wxyz`. A mesh that is not closed or not
/// star-convex from that centre is refused, naming the first offending face.
fn smooth_mesh(obj: &Obj<'_>, rotation: Matrix3<f64>) -> Result<EnvShape, ScenarioError> {
    let (ctx, o, f) = (obj.ctx, obj.o, &obj.f);
    let (vertices, faces) = match (&o.vertices, &o.faces, &o.file) {
        (Some(vs), Some(fs), None) => (vs.iter().map(|p| v(*p)).collect::<Vec<_>>(), fs.clone()),
        (None, None, Some(file)) => {
            let path = ctx.resolve(file.get_ref());
            let m = postura_robot::read_polygon_mesh(&path).or_else(|e| {
                ctx.err(
                    file.span().start,
                    format!("{f}.file"),
                    format!("{}: {e}", path.display()),
                )
            })?;
            (m.vertices, m.faces)
        }
        _ => {
            return obj.err(
                "vertices",
                "a smooth mesh takes `vertices` and `faces`, or an OBJ or STL `file`",
            )
        }
    };
    if vertices.iter().any(|p| !p.iter().all(|x| x.is_finite())) {
        return obj.err("vertices", "must be finite");
    }
    let centre = match o.star_center {
        Some(c) if c.iter().all(|x| x.is_finite()) => v(c),
        Some(_) => return obj.err("star_center", "must be finite"),
        None if vertices.is_empty() => return obj.err("vertices", "no vertex"),
        None => vertices.iter().sum::<Vector3<f64>>() / vertices.len() as f64,
    };
    let mesh = postura_expr::StarMesh::new(vertices, faces, centre).or_else(|e| {
        let key = if o.file.is_some() { "file" } else { "faces" };
        obj.err(key, e.to_string())
    })?;
    let placement =
        crate::entity::isometry(&rotation, &o.center.map(v).unwrap_or_else(Vector3::zeros));
    Ok(EnvShape::Surface {
        surface: postura_expr::Surface::Mesh(postura_expr::MeshSurface(std::sync::Arc::new(mesh))),
        placement,
    })
}

/// A contact-only parametric surface (Sec. V-A): a superellipsoid (eq. 33) of
/// `half_extents = [A, B, C]` and `exponents = [r, t]` at `center`, or the cylinder of
/// `radius` or the segment around the axis `a`–`b`.
fn parametric(obj: &Obj<'_>, rotation: Matrix3<f64>) -> Result<EnvShape, ScenarioError> {
    let o = obj.o;
    let (surface, r, origin) = match o.kind.get_ref().as_str() {
        "superellipsoid" => {
            let radii = match &o.half_extents {
                Some(h) if h.len() == 3 && h.iter().all(|x| x.is_finite() && *x > 0.0) => {
                    [h[0], h[1], h[2]]
                }
                _ => {
                    return obj.err(
                        "half_extents",
                        "a superellipsoid takes 3 positive half axes [A, B, C]",
                    )
                }
            };
            let [r, t] = match o.exponents {
                Some(e) if e.iter().all(|x| x.is_finite() && *x >= 2.0) => e,
                Some(_) => return obj.err("exponents", "exponents [r, t] must be finite and ≥ 2"),
                None => return obj.err("exponents", "required for a superellipsoid ([r, t])"),
            };
            let s = postura_expr::Surface::Superellipsoid { radii, r, t };
            (s, rotation, obj.need3(o.center, "center")?)
        }
        kind => {
            let (a, b) = (obj.need3(o.a, "a")?, obj.need3(o.b, "b")?);
            let axis = b - a;
            let h = 0.5 * axis.norm();
            if h.is_nan() || h <= 0.0 {
                return obj.err("b", "the axis a–b has zero length");
            }
            let s = if kind == "cylinder" {
                postura_expr::Surface::Cylinder {
                    radius: obj.positive(o.radius, "radius")?,
                    half_length: h,
                }
            } else {
                postura_expr::Surface::Segment { half_length: h }
            };
            // The cylinder's axis is its frame's z, the segment's its x.
            let r = if kind == "cylinder" {
                postura_expr::surface::rotation_from_z(&(axis / (2.0 * h)))
            } else {
                let z = postura_expr::surface::rotation_from_z(&(axis / (2.0 * h)));
                Matrix3::from_columns(&[
                    z.column(2).into_owned(),
                    z.column(0).into_owned(),
                    z.column(1).into_owned(),
                ])
            };
            (s, r, 0.5 * (a + b))
        }
    };
    Ok(EnvShape::Surface {
        surface,
        placement: crate::entity::isometry(&r, &origin),
    })
}

/// The (robot, link) pairs of `ignore_links`: each name is looked up in every robot
/// and must exist in at least one.
fn ignored_links(
    obj: &Obj<'_>,
    robots: &[RobotSpec],
) -> Result<Vec<(usize, usize)>, ScenarioError> {
    let mut ignore = Vec::new();
    for l in &obj.o.ignore_links {
        let mut found = false;
        for (ri, r) in robots.iter().enumerate() {
            if let Ok(li) = r.model.link_index(l.get_ref()) {
                ignore.push((ri, li));
                found = true;
            }
        }
        if !found {
            return obj.ctx.err(
                l.span().start,
                format!("{}.ignore_links", obj.f),
                format!("no robot has a link '{}'", l.get_ref()),
            );
        }
    }
    Ok(ignore)
}
