//! Collision shapes with continuous distance gradients.
//!
//! Each link with collision geometry gets one convex shape in its frame: a sphere or a
//! capsule fitted to all its collision elements ([`ShapeKind::Capsules`], the main use:
//! cheap and with smooth distances), or the convex hull of their vertices
//! ([`ShapeKind::ConvexHulls`], via parry3d-f64). Distances are signed (negative when
//! penetrating) with world witness points `point_a`, `point_b` and the unit normal `n`
//! from a to b; the gradient with respect to the configuration (tangent columns) is
//! `∇d = nᵀ (J_b(point_b) − J_a(point_a))`, the witness points taken as fixed on their
//! links (exact for the smooth parts of the distance between convex shapes).
use crate::error::RobotError;
use crate::kinematics::Data;
use crate::model::{CollisionMeshes, GeometrySpec, Model};
use nalgebra::{Matrix3, SymmetricEigen, Vector3};
use parry3d_f64::math::{Matrix as PMat3, Pose as PPose, Rotation as PRot, Vector as PVec};
use parry3d_f64::shape::{Ball, Capsule, ConvexPolyhedron, Cuboid, Shape};
use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Arc;

/// Which shape to build for each link.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ShapeKind {
    /// A sphere or capsule covering all the link's collision geometry.
    Capsules,
    /// The convex hull of all the link's collision geometry.
    ConvexHulls,
}

/// Options of [`CollisionModel::build`].
#[derive(Debug, Clone, Copy)]
pub struct CollisionOptions {
    /// Shape family.
    pub kind: ShapeKind,
    /// Skip links whose meshes cannot be used instead of failing (as
    /// [`crate::CollisionMeshes::Skip`] in the load options does); the skipped links are
    /// listed in [`CollisionModel::skipped`].
    pub skip_unusable_meshes: bool,
}

impl Default for CollisionOptions {
    fn default() -> Self {
        CollisionOptions {
            kind: ShapeKind::Capsules,
            skip_unusable_meshes: false,
        }
    }
}

/// A convex shape in some local frame.
#[derive(Debug, Clone)]
pub enum ConvexShape {
    /// Ball.
    Sphere {
        /// Centre.
        center: Vector3<f64>,
        /// Radius.
        radius: f64,
    },
    /// Segment [a, b] swept by a ball.
    Capsule {
        /// First end.
        a: Vector3<f64>,
        /// Second end.
        b: Vector3<f64>,
        /// Radius.
        radius: f64,
    },
    /// Box centred at the origin of its frame.
    Box {
        /// Half extents.
        half_extents: Vector3<f64>,
    },
    /// Convex polyhedron (local vertices kept for information).
    Hull(Arc<ConvexPolyhedron>),
}

impl ConvexShape {
    /// The convex hull of a point set, or `None` when the points span no volume.
    pub fn hull(points: &[Vector3<f64>]) -> Option<ConvexShape> {
        let pts: Vec<PVec> = points.iter().map(|p| PVec::new(p.x, p.y, p.z)).collect();
        ConvexPolyhedron::from_convex_hull(&pts).map(|h| ConvexShape::Hull(Arc::new(h)))
    }

    /// Calls `f` with the parry3d view of the shape (built on the stack: no allocation).
    fn with_parry<R>(&self, f: impl FnOnce(&dyn Shape) -> R) -> R {
        match self {
            ConvexShape::Sphere { radius, .. } => f(&Ball::new(*radius)),
            ConvexShape::Capsule { a, b, radius } => f(&Capsule::new(pv(a), pv(b), *radius)),
            ConvexShape::Box { half_extents } => f(&Cuboid::new(pv(half_extents))),
            ConvexShape::Hull(h) => f(h.as_ref()),
        }
    }
}

/// A shape attached to a link.
#[derive(Debug, Clone)]
pub struct LinkShape {
    /// Link index.
    pub link: usize,
    /// The shape, in the link frame.
    pub shape: ConvexShape,
}

/// A shape fixed in the world (environment), with its world placement.
#[derive(Debug, Clone)]
pub struct WorldShape {
    /// The shape in its own frame.
    pub shape: ConvexShape,
    /// Rotation of the shape frame (world).
    pub rotation: Matrix3<f64>,
    /// Origin of the shape frame (world).
    pub translation: Vector3<f64>,
}

/// Result of a distance query.
#[derive(Debug, Clone, Copy)]
pub struct DistanceResult {
    /// Signed distance (negative: penetration depth).
    pub distance: f64,
    /// Witness point on shape a (world).
    pub point_a: Vector3<f64>,
    /// Witness point on shape b (world).
    pub point_b: Vector3<f64>,
    /// Unit normal from a to b (world).
    pub normal: Vector3<f64>,
}

/// The collision shapes of a robot and its self-collision pairs.
#[derive(Debug, Clone)]
pub struct CollisionModel {
    shapes: Vec<LinkShape>,
    pairs: Vec<(usize, usize)>,
    skipped: Vec<String>,
}

fn pv(v: &Vector3<f64>) -> PVec {
    PVec::new(v.x, v.y, v.z)
}
fn nv3(v: PVec) -> Vector3<f64> {
    Vector3::new(v.x, v.y, v.z)
}
fn ppose(r: &Matrix3<f64>, t: &Vector3<f64>) -> PPose {
    let m = PMat3::from_cols_array(&[
        r[(0, 0)],
        r[(1, 0)],
        r[(2, 0)],
        r[(0, 1)],
        r[(1, 1)],
        r[(2, 1)],
        r[(0, 2)],
        r[(1, 2)],
        r[(2, 2)],
    ]);
    PPose::from_parts(pv(t), PRot::from_mat3(&m).normalize())
}

/// Reads the vertices of the mesh `uri` of `link`: any mesh that cannot be used is a
/// [`RobotError::MissingMesh`] or [`RobotError::BadMesh`] naming the link and the path.
fn read_mesh(model: &Model, link: &str, uri: &str) -> Result<Vec<Vector3<f64>>, RobotError> {
    let bad = |path: PathBuf, reason: String| RobotError::BadMesh {
        link: link.to_string(),
        path,
        reason,
    };
    if let Some((scheme, _)) = uri.split_once("://") {
        if !matches!(scheme, "package" | "file") {
            return Err(bad(
                uri.into(),
                format!("`{scheme}://` URIs are not fetched (give a local file)"),
            ));
        }
    }
    let path = model.resolve_mesh(link, uri)?;
    if path.is_dir() {
        return Err(bad(path, "is a directory, not a mesh file".into()));
    }
    crate::mesh::read_mesh_file(&path)
        .map(|m| m.vertices)
        .map_err(|reason| bad(path, reason))
}

/// Points sampling a collision element (element geometry mapped to the link frame).
fn element_points(
    model: &Model,
    link: &str,
    rot: &Matrix3<f64>,
    trans: &Vector3<f64>,
    g: &GeometrySpec,
    out: &mut Vec<Vector3<f64>>,
) -> Result<(), RobotError> {
    let mut local = Vec::new();
    let ball = |c: Vector3<f64>, r: f64, local: &mut Vec<Vector3<f64>>| {
        // Points on the sphere (icosahedron-like sampling, 26 directions).
        for i in -1i32..=1 {
            for j in -1i32..=1 {
                for k in -1i32..=1 {
                    if i == 0 && j == 0 && k == 0 {
                        continue;
                    }
                    let d = Vector3::new(i as f64, j as f64, k as f64).normalize();
                    local.push(c + r * d);
                }
            }
        }
    };
    match g {
        GeometrySpec::Box { half_extents: h } => {
            for sx in [-1.0, 1.0] {
                for sy in [-1.0, 1.0] {
                    for sz in [-1.0, 1.0] {
                        local.push(Vector3::new(sx * h.x, sy * h.y, sz * h.z));
                    }
                }
            }
        }
        GeometrySpec::Cylinder { radius, length } => {
            for k in 0..24 {
                let a = k as f64 * std::f64::consts::TAU / 24.0;
                for z in [-0.5 * length, 0.5 * length] {
                    local.push(Vector3::new(radius * a.cos(), radius * a.sin(), z));
                }
            }
        }
        GeometrySpec::Capsule { radius, length } => {
            ball(Vector3::new(0.0, 0.0, -0.5 * length), *radius, &mut local);
            ball(Vector3::new(0.0, 0.0, 0.5 * length), *radius, &mut local);
        }
        GeometrySpec::Sphere { radius } => ball(Vector3::zeros(), *radius, &mut local),
        GeometrySpec::Mesh { uri, scale } => {
            let v = read_mesh(model, link, uri)?;
            // Deduplicate (STL repeats every shared vertex).
            let mut seen = HashMap::new();
            for p in v {
                let key = (p.x.to_bits(), p.y.to_bits(), p.z.to_bits());
                if seen.insert(key, ()).is_none() {
                    local.push(p.component_mul(scale));
                }
            }
        }
    }
    out.extend(local.into_iter().map(|p| trans + rot * p));
    Ok(())
}

/// Fits a capsule (or a sphere when the cloud is round) covering all `points`.
pub fn fit_capsule(points: &[Vector3<f64>]) -> ConvexShape {
    let n = points.len().max(1) as f64;
    let c = points.iter().fold(Vector3::zeros(), |a, p| a + p) / n;
    let mut cov = Matrix3::zeros();
    for p in points {
        let d = p - c;
        cov += d * d.transpose();
    }
    let eig = SymmetricEigen::new(cov / n);
    let imax = eig.eigenvalues.imax();
    let axis: Vector3<f64> = eig.eigenvectors.column(imax).into_owned();
    let axis = if axis.norm() > 0.0 {
        axis.normalize()
    } else {
        Vector3::z()
    };
    let mut radius: f64 = 0.0;
    let proj: Vec<(f64, f64)> = points
        .iter()
        .map(|p| {
            let d = p - c;
            let s = d.dot(&axis);
            let r = (d - s * axis).norm();
            (s, r)
        })
        .collect();
    for &(_, r) in &proj {
        radius = radius.max(r);
    }
    // Segment [s0, s1] so that every point lies within `radius` of it.
    let mut s0 = f64::INFINITY;
    let mut s1 = f64::NEG_INFINITY;
    for &(s, r) in &proj {
        let h = (radius * radius - r * r).max(0.0).sqrt();
        s0 = s0.min(s + h);
        s1 = s1.max(s - h);
    }
    if !(s0.is_finite() && s1.is_finite()) || s0 >= s1 {
        // Round cloud: a covering sphere about the centroid.
        let r = points.iter().map(|p| (p - c).norm()).fold(0.0, f64::max);
        return ConvexShape::Sphere {
            center: c,
            radius: r,
        };
    }
    ConvexShape::Capsule {
        a: c + s0 * axis,
        b: c + s1 * axis,
        radius,
    }
}

/// Closest points between segments [p1, q1] and [p2, q2] (Ericson, Real-Time Collision
/// Detection, 5.1.9): returns the parameters (s, t).
fn closest_segment_segment(
    p1: &Vector3<f64>,
    q1: &Vector3<f64>,
    p2: &Vector3<f64>,
    q2: &Vector3<f64>,
) -> (f64, f64) {
    let d1 = q1 - p1;
    let d2 = q2 - p2;
    let r = p1 - p2;
    let a = d1.dot(&d1);
    let e = d2.dot(&d2);
    let f = d2.dot(&r);
    let eps = 1e-18;
    if a <= eps && e <= eps {
        return (0.0, 0.0);
    }
    if a <= eps {
        return (0.0, (f / e).clamp(0.0, 1.0));
    }
    let c = d1.dot(&r);
    if e <= eps {
        return ((-c / a).clamp(0.0, 1.0), 0.0);
    }
    let b = d1.dot(&d2);
    let denom = a * e - b * b;
    let mut s = if denom > eps * a * e {
        ((b * f - c * e) / denom).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let mut t = (b * s + f) / e;
    if t < 0.0 {
        t = 0.0;
        s = (-c / a).clamp(0.0, 1.0);
    } else if t > 1.0 {
        t = 1.0;
        s = ((b - c) / a).clamp(0.0, 1.0);
    }
    (s, t)
}

/// A segment + radius view of spheres and capsules, in world coordinates.
fn as_swept(
    shape: &ConvexShape,
    r: &Matrix3<f64>,
    t: &Vector3<f64>,
) -> Option<(Vector3<f64>, Vector3<f64>, f64)> {
    match shape {
        ConvexShape::Sphere { center, radius } => {
            let c = t + r * center;
            Some((c, c, *radius))
        }
        ConvexShape::Capsule { a, b, radius } => Some((t + r * a, t + r * b, *radius)),
        _ => None,
    }
}

/// Signed distance between two posed convex shapes.
pub fn shape_distance(
    sa: &ConvexShape,
    ra: &Matrix3<f64>,
    ta: &Vector3<f64>,
    sb: &ConvexShape,
    rb: &Matrix3<f64>,
    tb: &Vector3<f64>,
) -> Result<DistanceResult, RobotError> {
    if let (Some((a0, a1, rad_a)), Some((b0, b1, rad_b))) =
        (as_swept(sa, ra, ta), as_swept(sb, rb, tb))
    {
        let (s, t) = closest_segment_segment(&a0, &a1, &b0, &b1);
        let pa = a0 + s * (a1 - a0);
        let pb = b0 + t * (b1 - b0);
        let d = pb - pa;
        let len = d.norm();
        let normal = if len > 1e-12 { d / len } else { Vector3::z() };
        return Ok(DistanceResult {
            distance: len - rad_a - rad_b,
            point_a: pa + rad_a * normal,
            point_b: pb - rad_b * normal,
            normal,
        });
    }
    let (pa, pb) = (
        match sa {
            ConvexShape::Sphere { center, .. } => ppose(ra, &(ta + ra * center)),
            _ => ppose(ra, ta),
        },
        match sb {
            ConvexShape::Sphere { center, .. } => ppose(rb, &(tb + rb * center)),
            _ => ppose(rb, tb),
        },
    );
    let c = sa
        .with_parry(|ga| sb.with_parry(|gb| parry3d_f64::query::contact(&pa, ga, &pb, gb, 1e6)))
        .map_err(|e| RobotError::Collision(format!("{e:?}")))?
        .ok_or_else(|| RobotError::Collision("shapes farther apart than 1e6".into()))?;
    Ok(DistanceResult {
        distance: c.dist,
        point_a: nv3(c.point1),
        point_b: nv3(c.point2),
        normal: nv3(c.normal1),
    })
}

impl CollisionModel {
    /// Builds one shape per link that has collision geometry, and the self-collision
    /// pairs: all pairs of shapes except links on the same node or on adjacent nodes
    /// (one joint apart) and the SRDF-disabled pairs.
    pub fn build(model: &Model, options: CollisionOptions) -> Result<CollisionModel, RobotError> {
        let mut shapes = Vec::new();
        let mut skipped = Vec::new();
        for (li, l) in model.links().iter().enumerate() {
            if l.collisions.is_empty() {
                continue;
            }
            let mut pts = Vec::new();
            let mut failed = None;
            for e in &l.collisions {
                if let Err(err) = element_points(
                    model,
                    &l.name,
                    &e.rotation,
                    &e.translation,
                    &e.geometry,
                    &mut pts,
                ) {
                    failed = Some(err);
                    break;
                }
            }
            if let Some(err) = failed {
                let unusable = matches!(
                    err,
                    RobotError::MissingMesh { .. } | RobotError::BadMesh { .. }
                );
                let skip = options.skip_unusable_meshes
                    || model.collision_meshes() == CollisionMeshes::Skip;
                if skip && unusable {
                    skipped.push(format!(
                        "collision meshes skipped: link `{}` has no collision shape ({err})",
                        l.name
                    ));
                    continue;
                }
                return Err(err);
            }
            // A lone sphere stays an exact sphere.
            let exact_sphere = match (l.collisions.len(), &l.collisions[0].geometry) {
                (1, GeometrySpec::Sphere { radius }) => Some(ConvexShape::Sphere {
                    center: l.collisions[0].translation,
                    radius: *radius,
                }),
                _ => None,
            };
            let shape = match (exact_sphere, options.kind) {
                (Some(s), _) => s,
                (None, ShapeKind::Capsules) => fit_capsule(&pts),
                (None, ShapeKind::ConvexHulls) => {
                    let pp: Vec<PVec> = pts.iter().map(pv).collect();
                    match ConvexPolyhedron::from_convex_hull(&pp) {
                        Some(h) => ConvexShape::Hull(Arc::new(h)),
                        None => fit_capsule(&pts), // degenerate (flat) cloud
                    }
                }
            };
            shapes.push(LinkShape { link: li, shape });
        }
        let mut cm = Self::from_shapes(model, shapes);
        cm.skipped = skipped;
        Ok(cm)
    }

    /// One warning per link left out of collision because its meshes cannot be used
    /// (only under [`crate::CollisionMeshes::Skip`] or
    /// [`CollisionOptions::skip_unusable_meshes`]), naming the link and the mesh path.
    pub fn skipped(&self) -> &[String] {
        &self.skipped
    }

    /// A collision model from given link shapes (pairs computed as in [`CollisionModel::build`]).
    pub fn from_shapes(model: &Model, shapes: Vec<LinkShape>) -> CollisionModel {
        let mut pairs = Vec::new();
        for i in 0..shapes.len() {
            for j in (i + 1)..shapes.len() {
                let (a, b) = (shapes[i].link, shapes[j].link);
                if model.links_adjacent(a, b) {
                    continue;
                }
                if model
                    .disabled_collision_pairs()
                    .binary_search(&(a.min(b), a.max(b)))
                    .is_ok()
                {
                    continue;
                }
                pairs.push((i, j));
            }
        }
        CollisionModel {
            shapes,
            pairs,
            skipped: Vec::new(),
        }
    }

    /// The shapes.
    pub fn shapes(&self) -> &[LinkShape] {
        &self.shapes
    }
    /// Self-collision pairs (indices into [`CollisionModel::shapes`]).
    pub fn self_collision_pairs(&self) -> &[(usize, usize)] {
        &self.pairs
    }
    /// Index of the shape of a link, if it has one.
    pub fn shape_of_link(&self, link: usize) -> Option<usize> {
        self.shapes.iter().position(|s| s.link == link)
    }

    fn world_pose(&self, model: &Model, data: &Data, i: usize) -> (Matrix3<f64>, Vector3<f64>) {
        model.link_placement(data, self.shapes[i].link)
    }

    /// Signed distance between shapes `i` and `j` (after forward kinematics).
    pub fn distance(
        &self,
        model: &Model,
        data: &Data,
        i: usize,
        j: usize,
    ) -> Result<DistanceResult, RobotError> {
        self.check(i)?;
        self.check(j)?;
        let (ra, ta) = self.world_pose(model, data, i);
        let (rb, tb) = self.world_pose(model, data, j);
        shape_distance(
            &self.shapes[i].shape,
            &ra,
            &ta,
            &self.shapes[j].shape,
            &rb,
            &tb,
        )
    }

    /// Shape `i` posed in world at the configuration of `data`.
    pub fn shape_in_world(&self, model: &Model, data: &Data, i: usize) -> WorldShape {
        let (rotation, translation) = self.world_pose(model, data, i);
        WorldShape {
            shape: self.shapes[i].shape.clone(),
            rotation,
            translation,
        }
    }

    /// Signed distance from shape `i` (a) to a world shape (b).
    pub fn distance_to_world(
        &self,
        model: &Model,
        data: &Data,
        i: usize,
        world: &WorldShape,
    ) -> Result<DistanceResult, RobotError> {
        self.check(i)?;
        let (ra, ta) = self.world_pose(model, data, i);
        shape_distance(
            &self.shapes[i].shape,
            &ra,
            &ta,
            &world.shape,
            &world.rotation,
            &world.translation,
        )
    }

    /// Gradient (nv numbers, tangent columns) of a distance between shapes `i` (a) and
    /// `j` (b), or between shape `i` and the world when `j` is None: `nᵀ(J_b − J_a)`.
    pub fn distance_gradient(
        &self,
        model: &Model,
        data: &mut Data,
        result: &DistanceResult,
        i: usize,
        j: Option<usize>,
        out: &mut [f64],
    ) -> Result<(), RobotError> {
        self.check(i)?;
        crate::error::check_len("distance gradient", model.nv(), out.len())?;
        model.compute_joint_jacobians(data)?;
        out.fill(0.0);
        model.add_point_jacobian_transpose(
            data,
            self.shapes[i].link,
            &result.point_a,
            &result.normal,
            -1.0,
            out,
        );
        if let Some(j) = j {
            self.check(j)?;
            model.add_point_jacobian_transpose(
                data,
                self.shapes[j].link,
                &result.point_b,
                &result.normal,
                1.0,
                out,
            );
        }
        Ok(())
    }

    fn check(&self, i: usize) -> Result<(), RobotError> {
        if i < self.shapes.len() {
            Ok(())
        } else {
            Err(RobotError::Collision(format!(
                "shape index {i} out of range ({} shapes)",
                self.shapes.len()
            )))
        }
    }
}
