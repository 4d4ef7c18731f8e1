//! `[[contact]]`: a robot link on a plane (`planar`, `point`), at a world placement
//! (`fixed`) or anywhere on an object's surface (`surface`, the solver choosing where),
//! with its contact points, friction cone and wrench variable.

use super::toml_types::ContactToml;
use super::{link_frame, link_index, quat, robot_index, v, Ctx, ScenarioError};
use crate::functions::Plane;
use crate::problem::*;
use nalgebra::{Matrix3, Vector3};
use std::sync::Arc;

/// The keys every contact type reads.
const COMMON: [&str; 11] = [
    "name",
    "robot",
    "link",
    "offset",
    "frame_rotation_wxyz",
    "friction",
    "cone",
    "faces",
    "wrench",
    "sole",
    "corners",
];

/// The keys each contact type reads besides `type` (docs/scenario.md).
pub(super) const KEYS: super::KeysByType = &[
    (
        &["planar", "point"],
        &concat_keys::<13>(&COMMON, &["surface", "bilateral"]),
    ),
    (
        &["surface"],
        &concat_keys::<14>(&COMMON, &["surface", "bilateral", "face"]),
    ),
    (
        &["fixed"],
        &concat_keys::<15>(
            &COMMON,
            &["position", "rotation_wxyz", "bilateral", "normal"],
        ),
    ),
    (
        &["robot"],
        &concat_keys::<18>(
            &COMMON,
            &[
                "other_robot",
                "other_link",
                "other_offset",
                "other_frame_rotation_wxyz",
                "orientation",
                "slide",
                "bilateral",
            ],
        ),
    ),
];

/// `a` followed by `b` (N = their lengths' sum), at compile time.
const fn concat_keys<const N: usize>(a: &[&'static str], b: &[&'static str]) -> [&'static str; N] {
    let mut out = [""; N];
    let mut i = 0;
    while i < a.len() {
        out[i] = a[i];
        i += 1;
    }
    while i < N {
        out[i] = b[i - a.len()];
        i += 1;
    }
    out
}

/// One contact table being read: where its errors point and what they name.
struct Cnt<'a> {
    ctx: &'a Ctx<'a>,
    c: &'a ContactToml,
    /// The table's name in errors (`contact[i] 'name'`).
    f: String,
    /// Offset of its `type`, where most of its errors point.
    at: usize,
}

impl Cnt<'_> {
    fn err<T>(&self, key: &str, message: impl Into<String>) -> Result<T, ScenarioError> {
        self.ctx.err(self.at, format!("{}.{key}", self.f), message)
    }
}

/// Largest number of faces of a linearized friction cone: each face is one constraint
/// row per contact point, and the solver's storage is dense.
pub const MAX_PYRAMID_FACES: usize = 64;

/// True when the points (contact-frame corners) span a non-zero area.
fn spans_area(p: &[Vector3<f64>]) -> bool {
    let Some(first) = p.first() else {
        return false;
    };
    let scale = p.iter().map(|q| (q - first).norm()).fold(0.0, f64::max);
    if scale == 0.0 {
        return false;
    }
    p.iter().any(|a| {
        p.iter()
            .any(|b| (a - first).cross(&(b - first)).norm() > 1e-9 * scale * scale)
    })
}

/// What a contact type makes of its table.
type Parts = (ContactGeometry, WrenchModel, Support);

/// The contact of table `i` on the robots and objects of `spec` (its contacts are the
/// ones read before; names are unique).
pub(super) fn parse_contact(
    ctx: &Ctx<'_>,
    i: usize,
    c: &ContactToml,
    spec: &PostureSpec,
) -> Result<ContactSpec, ScenarioError> {
    let cn = Cnt {
        ctx,
        c,
        f: format!("contact[{i}] '{}'", c.name.get_ref()),
        at: c.kind.span().start,
    };
    let f = &cn.f;
    let ri = robot_index(ctx, &spec.robots, &format!("{f}.robot"), &c.robot, cn.at)?;
    let model = Arc::clone(&spec.robots[ri].model);
    let link = link_index(ctx, &format!("{f}.link"), &model, &c.link)?;
    let frame = link_frame(ctx, cn.at, f, c.frame_rotation_wxyz, c.offset)?;
    let corners = corners(&cn)?;
    let friction = friction(&cn)?;
    let wrench_kind = wrench_choice(&cn)?;
    let (geometry, wrench, support) = match c.kind.get_ref().as_str() {
        "planar" => planar(&cn, &spec.environment, corners, friction)?,
        "point" => point(&cn, &spec.environment, friction)?,
        "fixed" => fixed(&cn, corners, friction, &wrench_kind)?,
        "surface" => on_surface(&cn, spec, corners, friction, &wrench_kind)?,
        "robot" => on_robot(&cn, spec, ri, corners, friction, &wrench_kind)?,
        other => {
            return cn.err(
                "type",
                format!("unknown contact type '{other}' (planar, point, fixed, surface, robot)"),
            )
        }
    };
    if let Some((w, p)) = &wrench_kind {
        let same = std::mem::discriminant(w) == std::mem::discriminant(&wrench);
        if !same {
            return ctx.err(
                *p,
                format!("{f}.wrench"),
                format!(
                    "this contact uses the '{}' wrench model",
                    match wrench {
                        WrenchModel::Corners(_) => "corners",
                        WrenchModel::Force => "force",
                        WrenchModel::Wrench => "wrench",
                    }
                ),
            );
        }
    }
    if spec.contacts.iter().any(|x| &x.name == c.name.get_ref()) {
        return ctx.err(
            c.name.span().start,
            format!("{f}.name"),
            "duplicate contact name",
        );
    }
    Ok(ContactSpec {
        name: c.name.get_ref().clone(),
        robot: ri,
        link,
        frame,
        geometry,
        wrench,
        support,
    })
}

/// The contact points in the contact frame: the 4 corners of `sole = [a, b]` (a
/// rectangle of half extents a, b) or the listed `corners` ([x, y] or [x, y, z]).
fn corners(cn: &Cnt<'_>) -> Result<Option<Vec<Vector3<f64>>>, ScenarioError> {
    match (&cn.c.sole, &cn.c.corners) {
        (Some(_), Some(_)) => cn.err("sole", "give `sole` or `corners`, not both"),
        (Some([a, b]), None) => {
            if !(a.is_finite() && b.is_finite() && *a > 0.0 && *b > 0.0) {
                return cn.err("sole", "half extents must be positive");
            }
            Ok(Some(vec![
                Vector3::new(*a, *b, 0.0),
                Vector3::new(-a, *b, 0.0),
                Vector3::new(-a, -b, 0.0),
                Vector3::new(*a, -b, 0.0),
            ]))
        }
        (None, Some(cs)) => {
            let mut out = Vec::new();
            for (k, p) in cs.iter().enumerate() {
                if !(p.len() == 2 || p.len() == 3) || !p.iter().all(|x| x.is_finite()) {
                    return cn.err(
                        &format!("corners[{k}]"),
                        "a corner is [x, y] or [x, y, z] (contact frame), finite",
                    );
                }
                out.push(Vector3::new(
                    p[0],
                    p[1],
                    if p.len() == 3 { p[2] } else { 0.0 },
                ));
            }
            if !spans_area(&out) {
                return cn.err(
                    "corners",
                    "degenerate support polygon: give at least 3 corners that are not on one line",
                );
            }
            Ok(Some(out))
        }
        (None, None) => Ok(None),
    }
}

/// The friction coefficient (default 0.7; 0: none) and its cone model (`cone`,
/// `faces`), for the unilateral supports.
fn friction(cn: &Cnt<'_>) -> Result<Option<(f64, ConeModel)>, ScenarioError> {
    let c = cn.c;
    let friction = c.friction.unwrap_or(0.7);
    if !(friction.is_finite() && friction >= 0.0) {
        return cn.err(
            "friction",
            format!("must be finite and ≥ 0, got {friction}"),
        );
    }
    let cone = match c
        .cone
        .as_ref()
        .map(|s| (s.get_ref().as_str(), s.span().start))
    {
        None | Some(("pyramid", _)) => ConeModel::Pyramid(c.faces.unwrap_or(4)),
        Some(("exact", _)) => ConeModel::Exact,
        Some((other, p)) => {
            return cn.ctx.err(
                p,
                format!("{}.cone", cn.f),
                format!("unknown cone '{other}' (pyramid, exact)"),
            )
        }
    };
    if let ConeModel::Pyramid(k) = cone {
        if k < 3 {
            return cn.err("faces", "a pyramid needs at least 3 faces");
        }
        if k > MAX_PYRAMID_FACES {
            return cn.err(
                "faces",
                format!(
                    "{k} faces is too large (at most {MAX_PYRAMID_FACES}; cone = \"exact\" is the limit of many faces)"
                ),
            );
        }
    }
    Ok(if friction > 0.0 {
        Some((friction, cone))
    } else {
        None
    })
}

/// The wrench model asked for by `wrench` (checked against the one the contact type
/// makes), with its offset.
fn wrench_choice(cn: &Cnt<'_>) -> Result<Option<(WrenchModel, usize)>, ScenarioError> {
    match cn
        .c
        .wrench
        .as_ref()
        .map(|s| (s.get_ref().as_str(), s.span().start))
    {
        None => Ok(None),
        Some(("corners", p)) => Ok(Some((WrenchModel::Corners(Vec::new()), p))),
        Some(("force", p)) => Ok(Some((WrenchModel::Force, p))),
        Some(("wrench", p)) => Ok(Some((WrenchModel::Wrench, p))),
        Some((other, p)) => cn.ctx.err(
            p,
            format!("{}.wrench", cn.f),
            format!("unknown wrench model '{other}' (corners, force, wrench)"),
        ),
    }
}

/// The plane object named by `surface` (required for `planar` and `point`).
fn surface(cn: &Cnt<'_>, environment: &[EnvObject]) -> Result<(usize, Plane), ScenarioError> {
    let (ctx, c, f) = (cn.ctx, cn.c, &cn.f);
    match &c.surface {
        None => cn.err(
            "surface",
            format!("required for a {} contact", c.kind.get_ref()),
        ),
        Some(s) => match environment.iter().position(|o| &o.name == s.get_ref()) {
            None => ctx.err(
                s.span().start,
                format!("{f}.surface"),
                format!("unknown object '{}'", s.get_ref()),
            ),
            Some(k) => match &environment[k].shape {
                EnvShape::Plane(p) => Ok((k, *p)),
                _ => ctx.err(
                    s.span().start,
                    format!("{f}.surface"),
                    format!("object '{}' is not a plane", s.get_ref()),
                ),
            },
        },
    }
}

/// `planar`: the sole's corners on the surface, one unilateral force per corner.
fn planar(
    cn: &Cnt<'_>,
    environment: &[EnvObject],
    corners: Option<Vec<Vector3<f64>>>,
    friction: Option<(f64, ConeModel)>,
) -> Result<Parts, ScenarioError> {
    let (s, pl) = surface(cn, environment)?;
    let Some(cs) = corners else {
        return cn.err(
            "sole",
            "a planar contact needs `sole = [a, b]` or `corners`",
        );
    };
    if cn.c.bilateral == Some(true) {
        return cn.err("bilateral", "a planar contact is unilateral");
    }
    Ok((
        ContactGeometry::Planar { surface: s },
        WrenchModel::Corners(cs),
        Support::Unilateral {
            normal: pl.normal,
            friction,
        },
    ))
}

/// `point`: the contact point on the surface, one force, unilateral unless `bilateral`.
fn point(
    cn: &Cnt<'_>,
    environment: &[EnvObject],
    friction: Option<(f64, ConeModel)>,
) -> Result<Parts, ScenarioError> {
    let (s, pl) = surface(cn, environment)?;
    let support = if cn.c.bilateral == Some(true) {
        Support::Bilateral
    } else {
        Support::Unilateral {
            normal: pl.normal,
            friction,
        }
    };
    Ok((
        ContactGeometry::PointOnPlane { surface: s },
        WrenchModel::Force,
        support,
    ))
}

/// `fixed`: the contact frame at `position` (and `rotation_wxyz`); bilateral by default
/// without corners (a 6-D wrench, or a force when asked), else unilateral along
/// `normal` (default: the target rotation's z).
fn fixed(
    cn: &Cnt<'_>,
    corners: Option<Vec<Vector3<f64>>>,
    friction: Option<(f64, ConeModel)>,
    wrench_kind: &Option<(WrenchModel, usize)>,
) -> Result<Parts, ScenarioError> {
    let c = cn.c;
    let Some(p) = c.position else {
        return cn.err("position", "a fixed contact needs a target `position`");
    };
    let rot: Option<Matrix3<f64>> = match c.rotation_wxyz {
        Some(q) => Some(quat(q).map_or_else(|| cn.err("rotation_wxyz", "zero quaternion"), Ok)?),
        None => None,
    };
    let bilateral = c.bilateral.unwrap_or(corners.is_none());
    let (wrench, support) = if bilateral {
        let w = match (wrench_kind, &corners) {
            (Some((WrenchModel::Force, _)), _) => WrenchModel::Force,
            (_, Some(cs)) => WrenchModel::Corners(cs.clone()),
            _ => WrenchModel::Wrench,
        };
        (w, Support::Bilateral)
    } else {
        let normal = match (c.normal, rot) {
            (Some(n), _) => v(n),
            (None, Some(r)) => r.column(2).into_owned(),
            (None, None) => {
                return cn.err(
                    "normal",
                    "a unilateral fixed contact needs a `normal` or a target `rotation_wxyz`",
                )
            }
        };
        if normal.norm().is_nan() || normal.norm() <= 1e-9 {
            return cn.err("normal", "zero normal");
        }
        let w = match corners {
            Some(cs) => WrenchModel::Corners(cs),
            None => WrenchModel::Force,
        };
        (
            w,
            Support::Unilateral {
                normal: normal.normalize(),
                friction,
            },
        )
    };
    Ok((
        ContactGeometry::Fixed {
            position: v(p),
            rotation: rot,
        },
        wrench,
        support,
    ))
}

/// `robot`: the contact frame at the frame `other_offset`/`other_frame_rotation_wxyz` of
/// link `other_link` of robot `other_robot` (with its orientation unless `orientation =
/// false`), or anywhere within ±`slide` of it along that frame's x axis. Unilateral with
/// friction along the contact frame's z unless `bilateral`; one force (corners need no
/// sliding), or a force and couple with `wrench = "wrench"` (bilateral, no sliding).
fn on_robot(
    cn: &Cnt<'_>,
    spec: &PostureSpec,
    own: usize,
    corners: Option<Vec<Vector3<f64>>>,
    friction: Option<(f64, ConeModel)>,
    wrench_kind: &Option<(WrenchModel, usize)>,
) -> Result<Parts, ScenarioError> {
    let (ctx, c, f) = (cn.ctx, cn.c, &cn.f);
    let Some(other) = &c.other_robot else {
        return cn.err("other_robot", "required for a contact between robots");
    };
    let ro = robot_index(
        ctx,
        &spec.robots,
        &format!("{f}.other_robot"),
        &Some(other.clone()),
        cn.at,
    )?;
    if ro == own {
        return cn.err(
            "other_robot",
            "a contact between two links of the same robot is not supported (use its self-collision)",
        );
    }
    let Some(ol) = &c.other_link else {
        return cn.err("other_link", "required for a contact between robots");
    };
    let link = link_index(ctx, &format!("{f}.other_link"), &spec.robots[ro].model, ol)?;
    let frame = match c.other_frame_rotation_wxyz {
        Some(q) => match quat(q) {
            Some(r) => (r, v(c.other_offset.unwrap_or([0.0; 3]))),
            None => return cn.err("other_frame_rotation_wxyz", "zero quaternion"),
        },
        None => (Matrix3::identity(), v(c.other_offset.unwrap_or([0.0; 3]))),
    };
    if !frame.1.iter().all(|x| x.is_finite()) {
        return cn.err("other_offset", "must be finite");
    }
    if let Some(h) = c.slide {
        if !(h.is_finite() && h > 0.0) {
            return cn.err(
                "slide",
                format!("half length must be positive and finite, got {h}"),
            );
        }
        if corners.is_some() {
            return cn.err(
                if c.sole.is_some() { "sole" } else { "corners" },
                "a sliding contact exerts one force",
            );
        }
    }
    let bilateral = c.bilateral.unwrap_or(false);
    let wrench = match (wrench_kind, corners) {
        (Some((WrenchModel::Wrench, _)), _) => {
            if !bilateral {
                return cn.err(
                    "bilateral",
                    "a force-and-couple contact is bilateral (bilateral = true)",
                );
            }
            if c.slide.is_some() {
                return cn.err("slide", "a sliding contact exerts one force, not a couple");
            }
            WrenchModel::Wrench
        }
        (_, Some(cs)) => WrenchModel::Corners(cs),
        _ => WrenchModel::Force,
    };
    let support = if bilateral {
        Support::Bilateral
    } else {
        // Replaced by the other frame's z at the initial posture when the problem is built.
        Support::Unilateral {
            normal: Vector3::z(),
            friction,
        }
    };
    Ok((
        ContactGeometry::OnRobot {
            robot: ro,
            link,
            frame,
            orientation: c.orientation.unwrap_or(true),
            slide: c.slide,
        },
        wrench,
        support,
    ))
}

/// `surface`: the contact frame anywhere on the object `surface` (a plane, sphere,
/// capsule, superellipsoid, cylinder or segment), located by a variable on the surface's
/// manifold. With `sole`/`corners` (planes only), one unilateral force per corner;
/// otherwise one force, unilateral with friction unless `bilateral` (a segment is always
/// bilateral), or a force and couple with `wrench = "wrench"` (bilateral).
fn on_surface(
    cn: &Cnt<'_>,
    spec: &PostureSpec,
    corners: Option<Vec<Vector3<f64>>>,
    friction: Option<(f64, ConeModel)>,
    wrench_kind: &Option<(WrenchModel, usize)>,
) -> Result<Parts, ScenarioError> {
    let (ctx, c, f) = (cn.ctx, cn.c, &cn.f);
    let Some(name) = &c.surface else {
        return cn.err("surface", "required for a surface contact");
    };
    let at = name.span().start;
    let Some(k) = spec
        .environment
        .iter()
        .position(|o| &o.name == name.get_ref())
    else {
        return ctx.err(
            at,
            format!("{f}.surface"),
            format!("unknown object '{}'", name.get_ref()),
        );
    };
    let face = match &c.face {
        None => None,
        Some(n) => match BoxFace::parse(n.get_ref()) {
            Some(x) => Some(x),
            None => {
                return ctx.err(
                    n.span().start,
                    format!("{f}.face"),
                    format!("unknown face '{}' (+x, -x, +y, -y, +z, -z)", n.get_ref()),
                )
            }
        },
    };
    let (s, place) = match crate::surfaces::contact_surface_at(spec, k, face) {
        Ok(x) => x,
        Err(m) => {
            let key = if face.is_some() { "face" } else { "surface" };
            return ctx.err(at, format!("{f}.{key}"), m);
        }
    };
    let segment = matches!(s, postura_expr::Surface::Segment { .. });
    let bilateral = c.bilateral.unwrap_or(segment);
    if segment && !bilateral {
        return cn.err(
            "bilateral",
            "a contact on a segment is bilateral (a segment has no normal)",
        );
    }
    let geometry = ContactGeometry::OnSurface {
        surface: k,
        start: None,
        face,
    };
    if let Some(cs) = corners {
        if !matches!(s, postura_expr::Surface::Plane { .. }) {
            return cn.err(
                if c.sole.is_some() { "sole" } else { "corners" },
                format!(
                    "corners need a plane surface, '{}' is a {}",
                    name.get_ref(),
                    s.kind_name()
                ),
            );
        }
        if bilateral {
            return cn.err("bilateral", "a surface contact with corners is unilateral");
        }
        let normal = place.rotation * Vector3::z();
        let support = Support::Unilateral { normal, friction };
        return Ok((geometry, WrenchModel::Corners(cs), support));
    }
    if bilateral {
        let w = match wrench_kind {
            Some((WrenchModel::Wrench, _)) => WrenchModel::Wrench,
            _ => WrenchModel::Force,
        };
        return Ok((geometry, w, Support::Bilateral));
    }
    // The normal at the starting location replaces this one when the problem is built.
    let normal = place.rotation * Vector3::z();
    Ok((
        geometry,
        WrenchModel::Force,
        Support::Unilateral { normal, friction },
    ))
}
