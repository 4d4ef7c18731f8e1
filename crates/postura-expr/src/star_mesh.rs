//! Smooth contact surfaces from closed polygon meshes (paper Sec. V-A): the Catmull–Clark
//! limit surface of a closed, star-convex mesh, parametrized over the unit sphere S² by ray
//! casting from a star centre c.
//!
//! For a unit direction v the contact point p(v) is where the ray c + α v (α > 0) meets the
//! limit surface, and n(v) is the surface's unit outward normal there. The limit surface is
//! C² except at extraordinary vertices (valence ≠ 4), where it is C¹; p(v) and n(v) are
//! therefore continuous everywhere and smooth away from the directions of extraordinary
//! vertices.
//!
//! **Construction** ([`StarMesh::new`]):
//! 1. the mesh is validated: indices in range, no degenerate face, closed and manifold
//!    (every edge in exactly two faces, in opposite directions, and the faces around every
//!    vertex forming one fan), valence at least 3;
//! 2. one Catmull–Clark step makes every face a quad; a second step is applied when a quad
//!    still has two extraordinary corners, so that every quad has at most one;
//! 3. every quad is a patch over (u, w) ∈ [0, 1]²: with four regular corners it is the
//!    uniform bicubic B-spline patch of its 4 × 4 neighbourhood; with one extraordinary
//!    corner of valence N (placed at (u, w) = (0, 0)) it is evaluated exactly from its
//!    2N + 8 control points by subdividing around that vertex until (u, w) falls in a
//!    regular sub-patch (the subdivision form of Stam 1998, "Exact evaluation of
//!    Catmull–Clark subdivision surfaces at arbitrary parameter values"); at the vertex
//!    itself the limit-position and limit-tangent masks give the point and the normal;
//! 4. star-convexity from c is checked on the subdivided control mesh (every fan triangle
//!    of every quad is seen from its front side) and on a tessellation of the limit
//!    surface (the normal at every sample faces away from c, every tessellation triangle is
//!    seen from its front side and the tessellation wraps c exactly once, so every ray
//!    meets it once); a failure names the first offending face of the input mesh;
//! 5. a cube-map lookup of directions lists, per cell, the patches whose tessellation
//!    cone reaches it.
//!
//! **Ray casting** ([`StarMesh::ray_point`]): the ray is tested against the tessellation
//! triangles of the candidate patches of its cell, which gives a patch, (u, w) and α to
//! start from; Newton's method on P(u, w) − α v = c,
//! [P_u P_w −v] (du, dw, dα) = c + α v − P(u, w), then converges (to 10⁻¹² of the bounding
//! radius), moving to the neighbouring patch with the corresponding parameters when (u, w)
//! leaves [0, 1]².
//!
//! **Derivatives** by the implicit function theorem: differentiating P(u, w) − α v = c,
//! [P_u P_w −v] d(u, w, α)/dv = α I, so dp/dv = α (I − v nᵀ / (n·v)) (the displacement of
//! α v projected along v onto the tangent plane) and dn/dv = n_u du/dv + n_w dw/dv
//! = W dp/dv, with n_u, n_w from the exact second derivatives of the patch and W the
//! shape operator (dp ↦ dn on the tangent plane). Both vanish along v, so they are the
//! derivatives of p(v/|v|) and n(v/|v|).
//!
//! **Limits**: the star-convexity check samples the limit surface (5 × 5 points per patch
//! and the triangles between them); it is not a proof. Within 2⁻²⁴ in patch parameter of an
//! extraordinary vertex the second derivatives computed by subdivision lose precision, so
//! the shape operator there is taken at the point 2⁻²⁴ away on the same parametric ray
//! (at the vertex itself, where the surface is only C¹ and dn/dv does not exist, on the
//! diagonal); the point, the normal and dp/dv stay exact there.

use nalgebra::{Matrix3, Vector3};
use std::collections::HashMap;
use std::f64::consts::PI;

type V3 = Vector3<f64>;

/// Sub-intervals per patch side of the limit-surface tessellation.
const TESS: usize = 4;
/// Samples per patch side of the tessellation.
const TESS_SIDE: usize = TESS + 1;
/// Deepest subdivision level around an extraordinary vertex; below 2^-MAX_DEPTH in
/// parameter the point is the vertex's limit point to far below rounding (the subdominant
/// eigenvalue of Catmull–Clark is below 0.66 for every valence).
const MAX_DEPTH: i32 = 100;
/// Deepest level around an extraordinary vertex at which second derivatives (the normal's
/// derivative) are evaluated, see [`eval_ring`].
const CURV_DEPTH: i32 = 24;
/// Newton iterations before a ray cast gives up and returns its best iterate.
const MAX_NEWTON: usize = 100;
/// Newton tolerance on |P(u, w) − c − α v|, relative to the bounding radius.
const NEWTON_TOL: f64 = 1e-12;

/// An error while building a [`StarMesh`], naming the offending face or vertices.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StarMeshError {
    /// The mesh has no faces.
    #[error("the mesh has no faces")]
    NoFaces,
    /// The centre has a non-finite coordinate.
    #[error("the centre is not finite")]
    NonFiniteCentre,
    /// A vertex has a non-finite coordinate.
    #[error("vertex {vertex} is not finite")]
    NonFiniteVertex {
        /// The vertex index.
        vertex: usize,
    },
    /// A face has fewer than three vertices.
    #[error("face {face} has {len} vertices; a face needs at least 3")]
    TooFewVertices {
        /// The face index.
        face: usize,
        /// Its number of vertices.
        len: usize,
    },
    /// A face refers to a vertex that does not exist.
    #[error("face {face} refers to vertex {index}, but there are only {count} vertices")]
    IndexOutOfRange {
        /// The face index.
        face: usize,
        /// The offending vertex index.
        index: usize,
        /// The number of vertices.
        count: usize,
    },
    /// A face lists a vertex twice.
    #[error("face {face} lists vertex {vertex} twice")]
    RepeatedVertex {
        /// The face index.
        face: usize,
        /// The repeated vertex.
        vertex: usize,
    },
    /// A face has (nearly) zero area or two consecutive vertices at the same place.
    #[error("face {face} (vertices {vertices:?}) is degenerate: {reason}")]
    DegenerateFace {
        /// The face index.
        face: usize,
        /// Its vertices.
        vertices: Vec<usize>,
        /// What is degenerate.
        reason: String,
    },
    /// A directed edge appears in two faces: inconsistent orientation, or an edge shared by
    /// more than two faces.
    #[error(
        "edge {from} → {to} of face {face} is also an edge of face {other} in the same \
         direction: the faces are not consistently oriented, or the edge has more than two faces"
    )]
    DuplicateEdge {
        /// The face index.
        face: usize,
        /// The earlier face with the same directed edge.
        other: usize,
        /// The edge's first vertex.
        from: usize,
        /// The edge's second vertex.
        to: usize,
    },
    /// An edge has a face on one side only: the mesh is not closed.
    #[error(
        "edge {from} → {to} of face {face} has no face on its other side: the mesh is not closed"
    )]
    OpenEdge {
        /// The face index.
        face: usize,
        /// The edge's first vertex.
        from: usize,
        /// The edge's second vertex.
        to: usize,
    },
    /// The faces around a vertex form more than one fan.
    #[error("vertex {vertex} of face {face} is not manifold: its faces form more than one fan")]
    NonManifoldVertex {
        /// The first face holding the vertex.
        face: usize,
        /// The vertex.
        vertex: usize,
    },
    /// A vertex lies in only two faces (Catmull–Clark evaluation needs valence ≥ 3).
    #[error("vertex {vertex} of face {face} lies in only two faces; valence 3 or more is needed")]
    LowValence {
        /// The first face holding the vertex.
        face: usize,
        /// The vertex.
        vertex: usize,
    },
    /// The limit surface (or its subdivided control mesh) over a face is not seen from its
    /// front side from the centre: the mesh is not star-convex from the centre.
    #[error("face {face} (vertices {vertices:?}) is not star-convex from the centre: {reason}")]
    NotStarConvex {
        /// The first offending face (index in the input faces).
        face: usize,
        /// Its vertices.
        vertices: Vec<usize>,
        /// What was seen from behind.
        reason: String,
    },
    /// Every part of the surface faces the centre, but the surface wraps around it more
    /// than once (several components, or a self-overlapping surface).
    #[error("the surface wraps {turns:.3} times around the centre (total solid angle / 4π) instead of once")]
    NotSimple {
        /// The total solid angle of the surface seen from the centre, over 4π.
        turns: f64,
    },
}

/// The smooth surface of a closed, star-convex polygon mesh (Catmull–Clark limit surface)
/// parametrized over S² by rays from its star centre (paper Sec. V-A; module docs).
/// Immutable after construction.
#[derive(Debug, Clone)]
pub struct StarMesh {
    centre: V3,
    points: Vec<V3>,
    patches: Vec<Patch>,
    /// Tessellation samples, TESS_SIDE² per patch, row-major in (u, w).
    tess: Vec<V3>,
    lookup: DirectionGrid,
    radius: f64,
    tol: f64,
}

/// One quad patch of the subdivided mesh.
#[derive(Debug, Clone)]
struct Patch {
    /// 4 for a regular (B-spline) patch, else the valence N of the extraordinary corner.
    valence: usize,
    /// Regular: the 4 × 4 grid g(i, j) at i + 4 j (i along u, the patch at i, j ∈ [1, 2]).
    /// Extraordinary: 2N + 8 points, see [`ring_index`].
    ctrl: Vec<usize>,
    /// Neighbours across the edges w = 0, u = 1, w = 1, u = 0.
    links: [Link; 4],
    /// The input face the patch comes from.
    face: usize,
}

/// The patch across an edge and the quarter turn r of its (u, w) frame: a point (s, t) of
/// the neighbouring cell laid out in this patch's frame is at `rotate(r, s, t)` in the
/// neighbour's own frame.
#[derive(Debug, Clone, Copy)]
struct Link {
    patch: usize,
    rot: u8,
}

/// A patch evaluation: the point, its first and second derivatives in (u, w), the unit
/// normal (P_u × P_w normalized, or the limit-tangent normal at an extraordinary vertex)
/// and the shape operator W, the linear map dp ↦ dn of tangent displacements
/// (W = [n_u n_w] (GᵀG)⁻¹ Gᵀ, G = [P_u P_w]).
#[derive(Debug, Clone, Copy)]
struct Eval {
    p: V3,
    du: V3,
    dw: V3,
    duu: V3,
    duw: V3,
    dww: V3,
    normal: V3,
    shape: Matrix3<f64>,
}

/// A ray's intersection with the limit surface.
#[derive(Debug, Clone, Copy)]
struct Hit {
    patch: usize,
    u: f64,
    w: f64,
    alpha: f64,
    eval: Eval,
    converged: bool,
}

impl StarMesh {
    /// Builds the limit surface of the closed mesh `faces` (each a list of vertex indices,
    /// counter-clockwise seen from outside; triangles, quads or larger polygons) over
    /// `vertices`, seen from `centre`; refuses a mesh that is not closed and manifold, or
    /// not star-convex from `centre`, naming the first offending face.
    pub fn new(
        vertices: Vec<Vector3<f64>>,
        faces: Vec<Vec<usize>>,
        centre: Vector3<f64>,
    ) -> Result<StarMesh, StarMeshError> {
        validate(&vertices, &faces, &centre)?;
        let (mut points, mut quads, mut parent) = catmull_clark(&vertices, &faces);
        let patches = match build_patches(&points, &quads, &parent) {
            Some(p) => p,
            None => {
                let polys: Vec<Vec<usize>> = quads.iter().map(|q| q.to_vec()).collect();
                let (p2, q2, par2) = catmull_clark(&points, &polys);
                parent = par2.iter().map(|&i| parent[i]).collect();
                points = p2;
                quads = q2;
                build_patches(&points, &quads, &parent)
                    .expect("two Catmull–Clark steps isolate extraordinary vertices")
            }
        };
        let radius = quads
            .iter()
            .flatten()
            .map(|&i| (points[i] - centre).norm())
            .fold(0.0, f64::max);
        let mut mesh = StarMesh {
            centre,
            points,
            patches,
            tess: Vec::new(),
            lookup: DirectionGrid::default(),
            radius,
            tol: NEWTON_TOL * radius,
        };
        let samples: Vec<Eval> = (0..mesh.patches.len())
            .flat_map(|pi| {
                let m = &mesh;
                (0..TESS_SIDE * TESS_SIDE).map(move |k| {
                    let (u, w) = tess_param(k);
                    m.eval(pi, u, w)
                })
            })
            .collect();
        mesh.tess = samples.iter().map(|e| e.p).collect();
        if let Some((face, reason)) = mesh.star_convexity_failure(&quads, &parent, &samples) {
            return Err(StarMeshError::NotStarConvex {
                face,
                vertices: faces[face].clone(),
                reason,
            });
        }
        let turns = mesh.solid_angle() / (4.0 * PI);
        if (turns - 1.0).abs() > 1e-6 {
            return Err(StarMeshError::NotSimple { turns });
        }
        mesh.lookup = DirectionGrid::build(&mesh);
        Ok(mesh)
    }

    /// The star centre c (mesh frame).
    pub fn centre(&self) -> Vector3<f64> {
        self.centre
    }

    /// The point p(v) on the limit surface along v from the centre (mesh frame), the
    /// outward unit normal n(v) there, and their 3 × 3 Jacobians dp/dv and dn/dv.
    ///
    /// Only the direction of v matters (v nonzero; a zero or non-finite v gives NaN): the
    /// Jacobians are those of p(v/|v|) and n(v/|v|), so they vanish along v and, for a
    /// unit v, act on its tangent directions as the derivative on the sphere. At the
    /// direction of an extraordinary vertex itself the surface is only C¹ and dn/dv does
    /// not exist; the one returned there (and within 2⁻²⁴ in patch parameter of it) uses
    /// the curvature of a point 2⁻²⁴ away (module docs, Limits).
    pub fn ray_point(
        &self,
        v: &Vector3<f64>,
    ) -> (Vector3<f64>, Matrix3<f64>, Vector3<f64>, Matrix3<f64>) {
        let len = v.norm();
        if !(len.is_finite() && len > 0.0) {
            let nan = V3::repeat(f64::NAN);
            let nan_m = Matrix3::repeat(f64::NAN);
            return (nan, nan_m, nan, nan_m);
        }
        let d = v / len;
        let hit = self.cast(&d);
        let (jp, jn) = jacobians(&d, &hit);
        (hit.eval.p, jp / len, hit.eval.normal, jn / len)
    }

    /// A bounding radius: no point of the limit surface is farther than this from the
    /// centre (the largest distance of a subdivided control point, by the convex-hull
    /// property of the nonnegative Catmull–Clark masks), for collision hulls.
    pub fn bounding_radius(&self) -> f64 {
        self.radius
    }

    /// `n` points on the limit surface: the ray points along a Fibonacci lattice of
    /// directions, for a convex collision hull and tests.
    pub fn sample_points(&self, n: usize) -> Vec<Vector3<f64>> {
        let golden = PI * (3.0 - 5f64.sqrt());
        (0..n)
            .map(|i| {
                let z = 1.0 - (2 * i + 1) as f64 / n as f64;
                let r = (1.0 - z * z).max(0.0).sqrt();
                let phi = golden * i as f64;
                self.cast(&V3::new(r * phi.cos(), r * phi.sin(), z)).eval.p
            })
            .collect()
    }

    /// The limit surface as quads for drawing: each patch's corners, (0, 0), (1, 0),
    /// (1, 1), (0, 1) in its (u, w), counter-clockwise seen from outside.
    pub fn patch_corners(&self) -> Vec<[Vector3<f64>; 4]> {
        (0..self.patches.len())
            .map(|pi| {
                [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)].map(|(u, w)| self.eval(pi, u, w).p)
            })
            .collect()
    }

    /// Evaluates patch `pi` at (u, w) ∈ [0, 1]².
    fn eval(&self, pi: usize, u: f64, w: f64) -> Eval {
        let patch = &self.patches[pi];
        if patch.valence == 4 {
            let g: [V3; 16] = std::array::from_fn(|k| self.points[patch.ctrl[k]]);
            bspline(&g, u, w)
        } else {
            let pts: Vec<V3> = patch.ctrl.iter().map(|&i| self.points[i]).collect();
            eval_ring(patch.valence, &pts, u, w)
        }
    }

    /// The first input face (smallest index) over which the subdivided control mesh or the
    /// tessellated limit surface (evaluations `samples` at the tessellation points) is seen
    /// from behind, with the reason.
    fn star_convexity_failure(
        &self,
        quads: &[[usize; 4]],
        parent: &[usize],
        samples: &[Eval],
    ) -> Option<(usize, String)> {
        let c = self.centre;
        let mut first: Option<(usize, String)> = None;
        let mut note = |face: usize, reason: &dyn Fn() -> String| {
            if first.as_ref().is_none_or(|(f, _)| face < *f) {
                first = Some((face, reason()));
            }
        };
        for (qi, q) in quads.iter().enumerate() {
            let p = q.map(|i| self.points[i]);
            for [a, b, d] in [[0, 1, 2], [0, 2, 3]] {
                if !front_facing(&c, &p[a], &p[b], &p[d]) {
                    note(parent[qi], &|| {
                        "its subdivided control mesh has a face seen from behind".to_string()
                    });
                }
            }
        }
        for (pi, patch) in self.patches.iter().enumerate() {
            let per = TESS_SIDE * TESS_SIDE;
            for e in &samples[pi * per..(pi + 1) * per] {
                let r = e.p - c;
                if r.dot(&e.normal) <= 1e-9 * r.norm() {
                    note(patch.face, &|| {
                        format!(
                            "the normal of its limit surface at {:?} points away from (or across) the \
                             ray from the centre",
                            e.p.as_slice()
                        )
                    });
                }
            }
            for [a, b, d] in self.tess_triangles(pi) {
                if !front_facing(&c, &self.tess[a], &self.tess[b], &self.tess[d]) {
                    note(patch.face, &|| {
                        "its limit surface is seen from behind".to_string()
                    });
                }
            }
        }
        first
    }

    /// The total signed solid angle of the tessellation seen from the centre.
    fn solid_angle(&self) -> f64 {
        let c = self.centre;
        (0..self.patches.len())
            .flat_map(|pi| self.tess_triangles(pi))
            .map(|[a, b, d]| {
                let (x, y, z) = (self.tess[a] - c, self.tess[b] - c, self.tess[d] - c);
                let (lx, ly, lz) = (x.norm(), y.norm(), z.norm());
                let num = x.dot(&y.cross(&z));
                let den = lx * ly * lz + x.dot(&y) * lz + x.dot(&z) * ly + y.dot(&z) * lx;
                2.0 * num.atan2(den)
            })
            .sum()
    }

    /// The tessellation triangles of patch `pi` (indices into `tess`), counter-clockwise
    /// in (u, w).
    fn tess_triangles(&self, pi: usize) -> impl Iterator<Item = [usize; 3]> {
        let base = pi * TESS_SIDE * TESS_SIDE;
        (0..TESS * TESS).flat_map(move |k| {
            let (i, j) = (k % TESS, k / TESS);
            let at = |a: usize, b: usize| base + a + TESS_SIDE * b;
            [
                [at(i, j), at(i + 1, j), at(i + 1, j + 1)],
                [at(i, j), at(i + 1, j + 1), at(i, j + 1)],
            ]
        })
    }

    /// Casts the ray from the centre along unit `d`.
    fn cast(&self, d: &V3) -> Hit {
        let (mut pi, mut u, mut w, mut alpha) = self.initial(d);
        let mut best: Option<(f64, Hit)> = None;
        for _ in 0..MAX_NEWTON {
            let e = self.eval(pi, u, w);
            let r = self.centre + alpha * d - e.p;
            let rn = r.norm();
            let hit = Hit {
                patch: pi,
                u,
                w,
                alpha,
                eval: e,
                converged: rn <= self.tol,
            };
            if hit.converged {
                return self.polish(d, hit, &r);
            }
            if best.as_ref().is_none_or(|(b, _)| rn < *b) {
                best = Some((rn, hit));
            }
            let m = Matrix3::from_columns(&[e.du, e.dw, -d]);
            let Some(x) = m.lu().solve(&r) else { break };
            if !x.iter().all(|v| v.is_finite()) {
                break;
            }
            let step = x[0].abs().max(x[1].abs());
            let scale = if step > 0.5 { 0.5 / step } else { 1.0 };
            (pi, u, w) = self.wrap(pi, u + scale * x[0], w + scale * x[1]);
            alpha += scale * x[2];
        }
        best.map(|(_, h)| h).expect("at least one Newton iteration")
    }

    /// One more Newton step from a converged hit with residual `r`, kept if it reduces
    /// the residual (the last quadratic step takes it to rounding level).
    fn polish(&self, d: &V3, hit: Hit, r: &V3) -> Hit {
        let e = &hit.eval;
        let m = Matrix3::from_columns(&[e.du, e.dw, -d]);
        let Some(x) = m.lu().solve(r) else {
            return hit;
        };
        let (pi, u, w) = self.wrap(hit.patch, hit.u + x[0], hit.w + x[1]);
        let alpha = hit.alpha + x[2];
        let eval = self.eval(pi, u, w);
        if (self.centre + alpha * d - eval.p).norm() < r.norm() {
            Hit {
                patch: pi,
                u,
                w,
                alpha,
                eval,
                converged: true,
            }
        } else {
            hit
        }
    }

    /// Moves (u, w) outside [0, 1]² of patch `pi` into the neighbouring patches.
    fn wrap(&self, mut pi: usize, mut u: f64, mut w: f64) -> (usize, f64, f64) {
        for _ in 0..16 {
            let viol = [-w, u - 1.0, w - 1.0, -u];
            let mut k = 0;
            for (j, v) in viol.iter().enumerate() {
                if *v > viol[k] {
                    k = j;
                }
            }
            if viol[k] <= 0.0 || viol[k].is_nan() {
                break;
            }
            let (s, t) = match k {
                0 => (u, w + 1.0),
                1 => (u - 1.0, w),
                2 => (u, w - 1.0),
                _ => (u + 1.0, w),
            };
            let link = self.patches[pi].links[k];
            (u, w) = rotate(link.rot, s, t);
            pi = link.patch;
        }
        (pi, u.clamp(0.0, 1.0), w.clamp(0.0, 1.0))
    }

    /// A starting patch, (u, w) and α for the ray along unit `d`: its intersection with the
    /// tessellation triangles of the candidate patches of its direction cell (the most
    /// interior one when rounding leaves cracks or overlaps).
    fn initial(&self, d: &V3) -> (usize, f64, f64, f64) {
        let mut best = (f64::NEG_INFINITY, 0, 0.5, 0.5, self.radius);
        let cell = self.lookup.cell_of(d);
        for &pi in &self.lookup.cells[cell] {
            self.scan_patch(pi, d, &mut best);
        }
        if best.0 < -1e-6 {
            for pi in 0..self.patches.len() {
                self.scan_patch(pi, d, &mut best);
            }
        }
        (best.1, best.2, best.3, best.4)
    }

    /// Intersects the ray along `d` with the tessellation of patch `pi`, keeping in `best`
    /// (score, patch, u, w, α) the hit with the largest smallest barycentric coordinate.
    fn scan_patch(&self, pi: usize, d: &V3, best: &mut (f64, usize, f64, f64, f64)) {
        let base = pi * TESS_SIDE * TESS_SIDE;
        for [a, b, c] in self.tess_triangles(pi) {
            let (pa, pb, pc) = (self.tess[a], self.tess[b], self.tess[c]);
            let e1 = pb - pa;
            let e2 = pc - pa;
            let pv = d.cross(&e2);
            let det = e1.dot(&pv);
            if det == 0.0 || !det.is_finite() {
                continue;
            }
            let tv = self.centre - pa;
            let beta = tv.dot(&pv) / det;
            let qv = tv.cross(&e1);
            let gamma = d.dot(&qv) / det;
            let t = e2.dot(&qv) / det;
            if t <= 0.0 {
                continue;
            }
            let score = beta.min(gamma).min(1.0 - beta - gamma);
            if score > best.0 {
                let ((ua, wa), (ub, wb), (uc, wc)) = (
                    tess_param(a - base),
                    tess_param(b - base),
                    tess_param(c - base),
                );
                let la = 1.0 - beta - gamma;
                let u = (la * ua + beta * ub + gamma * uc).clamp(0.0, 1.0);
                let w = (la * wa + beta * wb + gamma * wc).clamp(0.0, 1.0);
                *best = (score, pi, u, w, t);
            }
        }
    }
}

/// dp/dv and dn/dv at a hit along unit `d` (module docs): dp/dv = α (I − d nᵀ / (n·d)),
/// the solution of [P_u P_w −d] d(u, w, α)/dv = α I mapped by [P_u P_w 0], and
/// dn/dv = W dp/dv = n_u du/dv + n_w dw/dv.
fn jacobians(d: &V3, hit: &Hit) -> (Matrix3<f64>, Matrix3<f64>) {
    let e = &hit.eval;
    let n = e.normal;
    let jp = hit.alpha * (Matrix3::identity() - d * n.transpose() / n.dot(d));
    (jp, e.shape * jp)
}

/// The shape operator W = [n_u n_w] (GᵀG)⁻¹ Gᵀ (G = [P_u P_w]) from the first and second
/// derivatives, n_u = (I − n nᵀ)(P_uu × P_w + P_u × P_uw)/|P_u × P_w| and likewise n_w.
fn shape_operator(du: &V3, dw: &V3, duu: &V3, duw: &V3, dww: &V3) -> Matrix3<f64> {
    let cross = du.cross(dw);
    let len = cross.norm();
    let nh = cross / len;
    let proj = Matrix3::identity() - nh * nh.transpose();
    let n_u = proj * (duu.cross(dw) + du.cross(duw)) / len;
    let n_w = proj * (duw.cross(dw) + du.cross(dww)) / len;
    let (a, b, c) = (du.dot(du), du.dot(dw), dw.dot(dw));
    let det = a * c - b * b;
    if det <= 0.0 || det.is_nan() {
        return Matrix3::zeros();
    }
    // (GᵀG)⁻¹ Gᵀ, row by row.
    let r_u = (du * c - dw * b) / det;
    let r_w = (dw * a - du * b) / det;
    n_u * r_u.transpose() + n_w * r_w.transpose()
}

/// (u, w) of tessellation sample k of a patch.
fn tess_param(k: usize) -> (f64, f64) {
    (
        (k % TESS_SIDE) as f64 / TESS as f64,
        (k / TESS_SIDE) as f64 / TESS as f64,
    )
}

/// Whether the triangle (a, b, d), counter-clockwise seen from outside, is seen from its
/// front side from c: (centroid − c) · ((b − a) × (d − a)) > 0.
fn front_facing(c: &V3, a: &V3, b: &V3, d: &V3) -> bool {
    let n = (b - a).cross(&(d - a));
    let g = (a + b + d) / 3.0 - c;
    g.dot(&n) > 1e-12 * g.norm() * n.norm()
}

/// (s, t) turned by r quarter turns of the unit square: the point of a neighbouring cell
/// at (s, t) in its layout frame, in the neighbour's own frame.
fn rotate(r: u8, s: f64, t: f64) -> (f64, f64) {
    match r % 4 {
        0 => (s, t),
        1 => (1.0 - t, s),
        2 => (1.0 - s, 1.0 - t),
        _ => (t, 1.0 - s),
    }
}

/// Checks indices, degeneracy, closedness and manifoldness.
fn validate(vertices: &[V3], faces: &[Vec<usize>], centre: &V3) -> Result<(), StarMeshError> {
    if faces.is_empty() {
        return Err(StarMeshError::NoFaces);
    }
    if !centre.iter().all(|x| x.is_finite()) {
        return Err(StarMeshError::NonFiniteCentre);
    }
    if let Some(vertex) = vertices
        .iter()
        .position(|v| !v.iter().all(|x| x.is_finite()))
    {
        return Err(StarMeshError::NonFiniteVertex { vertex });
    }
    for (fi, f) in faces.iter().enumerate() {
        if f.len() < 3 {
            return Err(StarMeshError::TooFewVertices {
                face: fi,
                len: f.len(),
            });
        }
        if let Some(&index) = f.iter().find(|&&i| i >= vertices.len()) {
            return Err(StarMeshError::IndexOutOfRange {
                face: fi,
                index,
                count: vertices.len(),
            });
        }
        for (k, &i) in f.iter().enumerate() {
            if f[..k].contains(&i) {
                return Err(StarMeshError::RepeatedVertex {
                    face: fi,
                    vertex: i,
                });
            }
        }
        let degenerate = |reason: String| StarMeshError::DegenerateFace {
            face: fi,
            vertices: f.clone(),
            reason,
        };
        let mut area = V3::zeros();
        let mut longest: f64 = 0.0;
        for (k, &i) in f.iter().enumerate() {
            let j = f[(k + 1) % f.len()];
            let (a, b) = (vertices[i], vertices[j]);
            if a == b {
                return Err(degenerate(format!(
                    "vertices {i} and {j} are at the same place"
                )));
            }
            area += a.cross(&b);
            longest = longest.max((b - a).norm());
        }
        if area.norm() <= 1e-12 * longest * longest {
            return Err(degenerate("its area is zero".to_string()));
        }
    }
    // Directed edge (a, b) -> (face, position of a in it).
    let mut owner: HashMap<(usize, usize), (usize, usize)> = HashMap::new();
    for (fi, f) in faces.iter().enumerate() {
        for (k, &a) in f.iter().enumerate() {
            let b = f[(k + 1) % f.len()];
            if let Some(&(other, _)) = owner.get(&(a, b)) {
                return Err(StarMeshError::DuplicateEdge {
                    face: fi,
                    other,
                    from: a,
                    to: b,
                });
            }
            owner.insert((a, b), (fi, k));
        }
    }
    for (fi, f) in faces.iter().enumerate() {
        for (k, &a) in f.iter().enumerate() {
            let b = f[(k + 1) % f.len()];
            if !owner.contains_key(&(b, a)) {
                return Err(StarMeshError::OpenEdge {
                    face: fi,
                    from: a,
                    to: b,
                });
            }
        }
    }
    // The faces around each vertex must form one fan.
    let mut count = vec![0usize; vertices.len()];
    let mut first: Vec<Option<(usize, usize)>> = vec![None; vertices.len()];
    for (fi, f) in faces.iter().enumerate() {
        for (k, &v) in f.iter().enumerate() {
            count[v] += 1;
            first[v].get_or_insert((fi, k));
        }
    }
    for (v, start) in first.iter().enumerate() {
        let Some((f0, k0)) = *start else { continue };
        let (mut fc, mut kc) = (f0, k0);
        let mut steps = 0;
        loop {
            let f = &faces[fc];
            let prev = f[(kc + f.len() - 1) % f.len()];
            (fc, kc) = owner[&(v, prev)];
            steps += 1;
            if fc == f0 || steps > count[v] {
                break;
            }
        }
        if steps != count[v] || fc != f0 {
            return Err(StarMeshError::NonManifoldVertex {
                face: f0,
                vertex: v,
            });
        }
        if count[v] < 3 {
            return Err(StarMeshError::LowValence {
                face: f0,
                vertex: v,
            });
        }
    }
    Ok(())
}

/// One Catmull–Clark step on a closed manifold polygon mesh: the new points (old vertices,
/// then face points, then edge points), the quads (counter-clockwise like their faces) and
/// the face each quad comes from.
fn catmull_clark(points: &[V3], faces: &[Vec<usize>]) -> (Vec<V3>, Vec<[usize; 4]>, Vec<usize>) {
    let nv = points.len();
    let nf = faces.len();
    let face_pts: Vec<V3> = faces
        .iter()
        .map(|f| f.iter().map(|&i| points[i]).sum::<V3>() / f.len() as f64)
        .collect();
    let mut edge_id: HashMap<(usize, usize), usize> = HashMap::new();
    let mut edges: Vec<(usize, usize)> = Vec::new();
    let mut edge_faces: Vec<V3> = Vec::new();
    let mut valence = vec![0usize; nv];
    let mut around_faces = vec![V3::zeros(); nv];
    for (fi, f) in faces.iter().enumerate() {
        for (k, &a) in f.iter().enumerate() {
            let b = f[(k + 1) % f.len()];
            let key = (a.min(b), a.max(b));
            let id = *edge_id.entry(key).or_insert_with(|| {
                edges.push(key);
                edge_faces.push(V3::zeros());
                edges.len() - 1
            });
            edge_faces[id] += face_pts[fi];
            valence[a] += 1;
            around_faces[a] += face_pts[fi];
        }
    }
    let mut around_nbrs = vec![V3::zeros(); nv];
    for &(a, b) in &edges {
        around_nbrs[a] += points[b];
        around_nbrs[b] += points[a];
    }
    let mut out: Vec<V3> = Vec::with_capacity(nv + nf + edges.len());
    for (v, p) in points.iter().enumerate() {
        let n = valence[v] as f64;
        if valence[v] == 0 {
            out.push(*p);
        } else {
            out.push(p * ((n - 2.0) / n) + (around_nbrs[v] + around_faces[v]) / (n * n));
        }
    }
    out.extend_from_slice(&face_pts);
    for (id, &(a, b)) in edges.iter().enumerate() {
        out.push((points[a] + points[b] + edge_faces[id]) / 4.0);
    }
    let mut quads = Vec::new();
    let mut parent = Vec::new();
    for (fi, f) in faces.iter().enumerate() {
        let len = f.len();
        let edge_pt = |a: usize, b: usize| nv + nf + edge_id[&(a.min(b), a.max(b))];
        for k in 0..len {
            let (prev, cur, next) = (f[(k + len - 1) % len], f[k], f[(k + 1) % len]);
            quads.push([cur, edge_pt(cur, next), nv + fi, edge_pt(prev, cur)]);
            parent.push(fi);
        }
    }
    (out, quads, parent)
}

/// Quad adjacency: a cell placement (quad, rot) lays the quad out with its corner
/// `quad[(rot + c) % 4]` at cell corner c (0: (0, 0), 1: (1, 0), 2: (1, 1), 3: (0, 1)).
struct Topology<'a> {
    quads: &'a [[usize; 4]],
    /// twin[q][j]: the quad and edge on the other side of edge j (quad[j] → quad[j + 1]).
    twin: Vec<[(usize, usize); 4]>,
}

impl Topology<'_> {
    /// The placement of the cell across edge k (0 bottom, 1 right, 2 top, 3 left) of `cell`.
    fn across(&self, (q, rot): (usize, usize), k: usize) -> (usize, usize) {
        let (q2, j2) = self.twin[q][(rot + k) % 4];
        (q2, (j2 + 4 - (k + 2) % 4) % 4)
    }

    /// The vertex at corner c of a placed cell.
    fn corner(&self, (q, rot): (usize, usize), c: usize) -> usize {
        self.quads[q][(rot + c) % 4]
    }
}

/// The patches of a closed quad mesh, or `None` when some quad has two extraordinary
/// corners (another subdivision step is needed).
fn build_patches(points: &[V3], quads: &[[usize; 4]], parent: &[usize]) -> Option<Vec<Patch>> {
    let mut valence = vec![0usize; points.len()];
    for q in quads {
        for &v in q {
            valence[v] += 1;
        }
    }
    let mut rot = vec![0usize; quads.len()];
    for (qi, q) in quads.iter().enumerate() {
        let ev: Vec<usize> = (0..4).filter(|&c| valence[q[c]] != 4).collect();
        if ev.len() > 1 {
            return None;
        }
        rot[qi] = ev.first().copied().unwrap_or(0);
    }
    let mut half: HashMap<(usize, usize), (usize, usize)> = HashMap::new();
    for (qi, q) in quads.iter().enumerate() {
        for j in 0..4 {
            half.insert((q[j], q[(j + 1) % 4]), (qi, j));
        }
    }
    let twin = quads
        .iter()
        .map(|q| std::array::from_fn(|j| half[&(q[(j + 1) % 4], q[j])]))
        .collect();
    let topo = Topology { quads, twin };
    let patches = (0..quads.len())
        .map(|qi| {
            let place = (qi, rot[qi]);
            let ev = topo.corner(place, 0);
            let n = valence[ev];
            // Cells (a, b) of the 3 × 3 block around the patch (the patch is (1, 1)).
            let c11 = place;
            let c21 = topo.across(c11, 1);
            let c01 = topo.across(c11, 3);
            let c12 = topo.across(c11, 2);
            let c10 = topo.across(c11, 0);
            let mut cells = vec![
                ((1, 1), c11),
                ((2, 1), c21),
                ((0, 1), c01),
                ((1, 2), c12),
                ((1, 0), c10),
                ((2, 2), topo.across(c21, 2)),
                ((2, 0), topo.across(c21, 0)),
                ((0, 2), topo.across(c12, 3)),
            ];
            if n == 4 {
                cells.push(((0, 0), topo.across(c10, 3)));
            }
            let mut grid = [usize::MAX; 16];
            for ((a, b), cell) in cells {
                for (c, (da, db)) in [(0, 0), (1, 0), (1, 1), (0, 1)].into_iter().enumerate() {
                    let slot = &mut grid[a + da + 4 * (b + db)];
                    let v = topo.corner(cell, c);
                    debug_assert!(*slot == usize::MAX || *slot == v, "inconsistent grid");
                    *slot = v;
                }
            }
            let ctrl = if n == 4 {
                grid.to_vec()
            } else {
                let mut ctrl = vec![ev];
                let mut sector = place;
                for _ in 0..n {
                    debug_assert_eq!(topo.corner(sector, 0), ev);
                    ctrl.push(topo.corner(sector, 1));
                    ctrl.push(topo.corner(sector, 2));
                    let (q2, r2) = topo.across(sector, 3);
                    sector = (q2, (r2 + 1) % 4);
                }
                debug_assert_eq!(sector, place);
                for (i, j) in [(3, 0), (3, 1), (3, 2), (3, 3), (2, 3), (1, 3), (0, 3)] {
                    ctrl.push(grid[i + 4 * j]);
                }
                ctrl
            };
            let links = std::array::from_fn(|k| {
                let (q2, r2) = topo.across(place, k);
                Link {
                    patch: q2,
                    rot: ((r2 + 4 - rot[q2]) % 4) as u8,
                }
            });
            Patch {
                valence: n,
                ctrl,
                links,
                face: parent[qi],
            }
        })
        .collect();
    Some(patches)
}

/// Uniform cubic B-spline basis functions at t and their first and second derivatives.
fn basis(t: f64) -> [[f64; 4]; 3] {
    let s = 1.0 - t;
    let t2 = t * t;
    let t3 = t2 * t;
    [
        [
            s * s * s / 6.0,
            (3.0 * t3 - 6.0 * t2 + 4.0) / 6.0,
            (-3.0 * t3 + 3.0 * t2 + 3.0 * t + 1.0) / 6.0,
            t3 / 6.0,
        ],
        [
            -s * s / 2.0,
            (3.0 * t2 - 4.0 * t) / 2.0,
            (-3.0 * t2 + 2.0 * t + 1.0) / 2.0,
            t2 / 2.0,
        ],
        [s, 3.0 * t - 2.0, 1.0 - 3.0 * t, t],
    ]
}

/// The uniform bicubic B-spline patch of the 4 × 4 grid g (g[i + 4 j], i along s) at
/// (s, t), with exact first and second derivatives.
fn bspline(g: &[V3; 16], s: f64, t: f64) -> Eval {
    let bs = basis(s);
    let bt = basis(t);
    let mut e = Eval {
        p: V3::zeros(),
        du: V3::zeros(),
        dw: V3::zeros(),
        duu: V3::zeros(),
        duw: V3::zeros(),
        dww: V3::zeros(),
        normal: V3::zeros(),
        shape: Matrix3::zeros(),
    };
    for (k, x) in g.iter().enumerate() {
        let (i, j) = (k % 4, k / 4);
        e.p += x * (bs[0][i] * bt[0][j]);
        e.du += x * (bs[1][i] * bt[0][j]);
        e.dw += x * (bs[0][i] * bt[1][j]);
        e.duu += x * (bs[2][i] * bt[0][j]);
        e.duw += x * (bs[1][i] * bt[1][j]);
        e.dww += x * (bs[0][i] * bt[2][j]);
    }
    e.normal = e.du.cross(&e.dw).normalize();
    e.shape = shape_operator(&e.du, &e.dw, &e.duu, &e.duw, &e.dww);
    e
}

/// Index, in the 2N + 8 points of an extraordinary patch, of grid point g(i, j) of its
/// 4 × 4 layout (i along u; the extraordinary vertex at g(1, 1), the patch over
/// i, j ∈ [1, 2]; g(0, 0) exists only for N = 4). The points are: the vertex x₀ (0), then
/// per sector s = 0..N its edge neighbour e_s (1 + 2s) and face vertex f_s (2 + 2s), sector
/// s being the quad (x₀, e_s, f_s, e_{s+1}) and sector 0 the patch; then g(3, 0), g(3, 1),
/// g(3, 2), g(3, 3), g(2, 3), g(1, 3), g(0, 3).
fn ring_index(n: usize, i: usize, j: usize) -> usize {
    match (i, j) {
        (1, 1) => 0,
        (2, 1) => 1,
        (2, 2) => 2,
        (1, 2) => 3,
        (0, 2) => 4,
        (0, 1) => 1 + 2 * (2 % n),
        (1, 0) => 2 * n - 1,
        (2, 0) => 2 * n,
        (0, 0) => 2 + 2 * (2 % n),
        (3, 0) => 2 * n + 1,
        (3, 1) => 2 * n + 2,
        (3, 2) => 2 * n + 3,
        (3, 3) => 2 * n + 4,
        (2, 3) => 2 * n + 5,
        (1, 3) => 2 * n + 6,
        (0, 3) => 2 * n + 7,
        _ => unreachable!("grid point ({i}, {j}) outside the 4 × 4 layout"),
    }
}

/// Catmull–Clark face point of grid cell (a, b).
fn cc_face(g: &dyn Fn(usize, usize) -> V3, a: usize, b: usize) -> V3 {
    (g(a, b) + g(a + 1, b) + g(a + 1, b + 1) + g(a, b + 1)) / 4.0
}

/// Catmull–Clark edge point of the edge g(i, j) – g(i + 1, j).
fn cc_edge_u(g: &dyn Fn(usize, usize) -> V3, i: usize, j: usize) -> V3 {
    (g(i, j) + g(i + 1, j) + cc_face(g, i, j - 1) + cc_face(g, i, j)) / 4.0
}

/// Catmull–Clark edge point of the edge g(i, j) – g(i, j + 1).
fn cc_edge_w(g: &dyn Fn(usize, usize) -> V3, i: usize, j: usize) -> V3 {
    (g(i, j) + g(i, j + 1) + cc_face(g, i - 1, j) + cc_face(g, i, j)) / 4.0
}

/// Catmull–Clark vertex point of the regular (valence 4) grid vertex g(i, j).
fn cc_vertex(g: &dyn Fn(usize, usize) -> V3, i: usize, j: usize) -> V3 {
    let nbrs = g(i - 1, j) + g(i + 1, j) + g(i, j - 1) + g(i, j + 1);
    let faces =
        cc_face(g, i - 1, j - 1) + cc_face(g, i, j - 1) + cc_face(g, i - 1, j) + cc_face(g, i, j);
    g(i, j) / 2.0 + (nbrs + faces) / 16.0
}

/// One Catmull–Clark step of the 2N + 8 points of an extraordinary patch: the 2N + 8
/// points of its sub-patch at the extraordinary vertex (over [0, ½]²).
fn subdivide_ring(n: usize, p: &[V3]) -> Vec<V3> {
    let g = |i: usize, j: usize| p[ring_index(n, i, j)];
    let e = |s: usize| p[1 + 2 * (s % n)];
    let f = |s: usize| p[2 + 2 * (s % n)];
    let fc: Vec<V3> = (0..n)
        .map(|s| (p[0] + e(s) + f(s) + e(s + 1)) / 4.0)
        .collect();
    let nf = n as f64;
    let sum_e: V3 = (0..n).map(e).sum();
    let sum_f: V3 = fc.iter().sum();
    let mut out = Vec::with_capacity(2 * n + 8);
    out.push(p[0] * ((nf - 2.0) / nf) + (sum_e + sum_f) / (nf * nf));
    for s in 0..n {
        out.push((p[0] + e(s) + fc[(s + n - 1) % n] + fc[s]) / 4.0);
        out.push(fc[s]);
    }
    out.push(cc_edge_w(&g, 2, 0));
    out.push(cc_vertex(&g, 2, 1));
    out.push(cc_edge_w(&g, 2, 1));
    out.push(cc_vertex(&g, 2, 2));
    out.push(cc_edge_u(&g, 1, 2));
    out.push(cc_vertex(&g, 1, 2));
    out.push(cc_edge_u(&g, 0, 2));
    out
}

/// The 9 points of the next level outside the 2N + 8 of [`subdivide_ring`] that the three
/// regular sub-patches need: H(4, 0..=4), H(3, 4), H(2, 4), H(1, 4), H(0, 4) of the next
/// level's grid H (same layout as g, at half the spacing).
fn outer_ring(n: usize, p: &[V3]) -> [V3; 9] {
    let g = |i: usize, j: usize| p[ring_index(n, i, j)];
    [
        cc_face(&g, 2, 0),
        cc_edge_u(&g, 2, 1),
        cc_face(&g, 2, 1),
        cc_edge_u(&g, 2, 2),
        cc_face(&g, 2, 2),
        cc_edge_w(&g, 2, 2),
        cc_face(&g, 1, 2),
        cc_edge_w(&g, 1, 2),
        cc_face(&g, 0, 2),
    ]
}

/// Grid point H(i, j), i, j ∈ 0..=4 except (0, 0), of a level from its 2N + 8 points and
/// its 9 outer points.
fn level_point(n: usize, ring: &[V3], outer: &[V3; 9], i: usize, j: usize) -> V3 {
    match (i, j) {
        (4, j) => outer[j],
        (i, 4) => outer[8 - i],
        _ => ring[ring_index(n, i, j)],
    }
}

/// The limit position of the extraordinary vertex of 2N + 8 points:
/// (N² x₀ + 4 Σ e_s + Σ f_s) / (N (N + 5)).
fn limit_position(n: usize, p: &[V3]) -> V3 {
    let nf = n as f64;
    let mut acc = p[0] * (nf * nf);
    for s in 0..n {
        acc += p[1 + 2 * s] * 4.0 + p[2 + 2 * s];
    }
    acc / (nf * (nf + 5.0))
}

/// The unit normal at the extraordinary vertex of 2N + 8 points from the limit-tangent
/// masks t₁ = Σ_s A cos θ_s e_s + (cos θ_s + cos θ_{s+1}) f_s and t₂ (the same with sin),
/// θ_s = 2πs/N, A = 1 + cos(2π/N) + cos(π/N) √(2 (9 + cos(2π/N))): t₁ × t₂ normalized (t₁
/// along u, t₂ along w of sector 0).
fn limit_normal(n: usize, p: &[V3]) -> V3 {
    let nf = n as f64;
    let c = (2.0 * PI / nf).cos();
    let a = 1.0 + c + (PI / nf).cos() * (2.0 * (9.0 + c)).sqrt();
    let mut t1 = V3::zeros();
    let mut t2 = V3::zeros();
    for s in 0..n {
        let th0 = 2.0 * PI * s as f64 / nf;
        let th1 = 2.0 * PI * (s + 1) as f64 / nf;
        t1 += p[1 + 2 * s] * (a * th0.cos()) + p[2 + 2 * s] * (th0.cos() + th1.cos());
        t2 += p[1 + 2 * s] * (a * th0.sin()) + p[2 + 2 * s] * (th0.sin() + th1.sin());
    }
    t1.cross(&t2).normalize()
}

/// Exact evaluation of the extraordinary patch of 2N + 8 points `ctrl` (valence-N vertex
/// at (0, 0)) at (u, w) ∈ [0, 1]²: subdivides around the vertex k times, k = ⌊−log₂
/// max(u, w)⌋, and evaluates the regular sub-patch of level k + 1 holding (u, w)
/// (derivatives scaled by 2^(k+1)). The points are re-centred on the vertex's limit point
/// at every level so that the shrinking neighbourhoods keep the relative precision of the
/// point, the first derivatives and the normal.
///
/// At the vertex itself (u = w = 0) the point is its limit position and the normal the
/// limit-tangent normal (masks); below 2^-MAX_DEPTH the point is the innermost level's
/// sub-patch extended to (u, w) (the limit point to far below rounding) with the
/// limit-tangent normal. The parametrization is singular at the vertex (P_u, P_w → 0 or
/// ∞ unless N = 4); P_u, P_w there are those of the extended sub-patch, spanning the
/// tangent plane, for Newton's method.
///
/// The second derivatives lose relative precision like 2^k at depth k (they are of a
/// smaller order than the points they are computed from), so beyond depth CURV_DEPTH the
/// shape operator is the one at the point of depth CURV_DEPTH on the same parametric ray
/// ((1, 1) at the vertex itself), where it is still precise to ~10⁻⁸: the normal's
/// derivative is not exact within 2^-CURV_DEPTH (in parameter) of an extraordinary vertex,
/// where it is not continuous anyway.
fn eval_ring(n: usize, ctrl: &[V3], u: f64, w: f64) -> Eval {
    let mut pts = ctrl.to_vec();
    let mut offset = V3::zeros();
    let recentre = |pts: &mut Vec<V3>, offset: &mut V3| {
        let l = limit_position(n, pts);
        for p in pts.iter_mut() {
            *p -= l;
        }
        *offset += l;
    };
    recentre(&mut pts, &mut offset);
    let at_vertex = u.max(w) <= 0.0;
    let max_depth = if at_vertex { CURV_DEPTH } else { MAX_DEPTH };
    let (mut su, mut sw) = (u, w);
    let mut depth = 0;
    let mut curv_level: Option<(Vec<V3>, f64, f64)> = None;
    while su.max(sw) < 0.5 && depth < max_depth {
        if depth == CURV_DEPTH {
            let m = su.max(sw);
            curv_level = Some((pts.clone(), 0.75 * su / m, 0.75 * sw / m));
        }
        pts = subdivide_ring(n, &pts);
        recentre(&mut pts, &mut offset);
        su *= 2.0;
        sw *= 2.0;
        depth += 1;
    }
    let mut e = eval_sub_patch(n, &pts, su, sw, depth);
    if at_vertex {
        // The points are re-centred on the limit point: it is the offset.
        e.p = offset;
        e.normal = limit_normal(n, &pts);
        e.shape = eval_sub_patch(n, &pts, 0.75, 0.75, depth).shape;
        return e;
    }
    e.p += offset;
    if su.max(sw) < 0.5 {
        e.normal = limit_normal(n, &pts);
    }
    if let Some((cpts, cu, cw)) = curv_level {
        e.shape = eval_sub_patch(n, &cpts, cu, cw, CURV_DEPTH).shape;
    }
    e
}

/// The regular sub-patch evaluation of an extraordinary patch at depth `depth` with
/// points `pts` at (su, sw) = 2^depth (u, w), max(su, sw) ∈ [½, 1] (smaller only at
/// MAX_DEPTH, then extended): one more subdivision step, the sub-patch of level depth + 1
/// holding the point, derivatives in (u, w).
fn eval_sub_patch(n: usize, pts: &[V3], su: f64, sw: f64, depth: i32) -> Eval {
    let next = subdivide_ring(n, pts);
    let outer = outer_ring(n, pts);
    let (su, sw) = (2.0 * su, 2.0 * sw);
    let (di, dj) = if su >= 1.0 {
        if sw >= 1.0 {
            (1, 1)
        } else {
            (1, 0)
        }
    } else if sw >= 1.0 || sw > su {
        (0, 1)
    } else {
        (1, 0)
    };
    let g: [V3; 16] =
        std::array::from_fn(|k| level_point(n, &next, &outer, k % 4 + di, k / 4 + dj));
    let mut e = bspline(&g, su - di as f64, sw - dj as f64);
    let sc = 2f64.powi(depth + 1);
    e.du *= sc;
    e.dw *= sc;
    e.duu *= sc * sc;
    e.duw *= sc * sc;
    e.dww *= sc * sc;
    // The shape operator does not depend on the parametrization's scale.
    e
}

/// A cube-map of directions: per cell, the patches whose tessellation cone reaches it.
#[derive(Debug, Clone, Default)]
struct DirectionGrid {
    res: usize,
    cells: Vec<Vec<usize>>,
}

/// The two in-face axes of cube-map face axis k.
const FACE_AXES: [(usize, usize); 3] = [(1, 2), (2, 0), (0, 1)];

impl DirectionGrid {
    /// The lookup of a mesh whose tessellation is computed: one cone per patch (the cap of
    /// its tessellation directions, which holds the directions of its triangles) and one
    /// per cell (the cap through its corners), a patch listed in a cell when they meet.
    fn build(mesh: &StarMesh) -> DirectionGrid {
        let np = mesh.patches.len();
        let res = ((2.0 * (np as f64 / 6.0).sqrt()).ceil() as usize).clamp(2, 64);
        let per = TESS_SIDE * TESS_SIDE;
        let cones: Vec<(V3, f64)> = (0..np)
            .map(|pi| {
                let dirs: Vec<V3> = mesh.tess[pi * per..(pi + 1) * per]
                    .iter()
                    .map(|p| (p - mesh.centre).normalize())
                    .collect();
                let axis = dirs.iter().sum::<V3>().normalize();
                let r = dirs
                    .iter()
                    .map(|d| d.dot(&axis).clamp(-1.0, 1.0).acos())
                    .fold(0.0, f64::max);
                if r.is_finite() && r < 1.2 {
                    (axis, r + 1e-9)
                } else {
                    (axis, PI)
                }
            })
            .collect();
        // Per patch, a search over neighbouring cells from the cell of its axis: the cells
        // meeting its cap are connected and all pass the test.
        let ncell = 6 * res * res;
        let cell_cones: Vec<(V3, f64)> = (0..ncell).map(|ci| Self::cell_cone(res, ci)).collect();
        let mut cells = vec![Vec::new(); ncell];
        let mut seen = vec![usize::MAX; ncell];
        let mut stack = Vec::new();
        for (pi, &(pa, pr)) in cones.iter().enumerate() {
            if pr >= PI {
                cells.iter_mut().for_each(|c| c.push(pi));
                continue;
            }
            let start = Self::cell_index(res, &pa);
            seen[start] = pi;
            stack.push(start);
            while let Some(ci) = stack.pop() {
                let (ca, cr) = cell_cones[ci];
                let sum = cr + pr;
                if sum < PI && ca.dot(&pa) < sum.cos() {
                    continue;
                }
                cells[ci].push(pi);
                for nb in Self::neighbours(res, ci) {
                    if seen[nb] != pi {
                        seen[nb] = pi;
                        stack.push(nb);
                    }
                }
            }
        }
        DirectionGrid { res, cells }
    }

    /// The four cells across the edges of cell `ci` (across cube faces too).
    fn neighbours(res: usize, ci: usize) -> [usize; 4] {
        let face = ci / (res * res);
        let (i, j) = (ci % res, (ci / res) % res);
        let step = 2.0 / res as f64;
        let s = -1.0 + (i as f64 + 0.5) * step;
        let t = -1.0 + (j as f64 + 0.5) * step;
        [(s + step, t), (s - step, t), (s, t + step), (s, t - step)]
            .map(|(a, b)| Self::cell_index(res, &Self::face_dir(face, a, b)))
    }

    /// The direction of point (s, t) ∈ [−1, 1]² of cube face `face` (2k + 1 when negative
    /// along axis k).
    fn face_dir(face: usize, s: f64, t: f64) -> V3 {
        let k = face / 2;
        let (a, b) = FACE_AXES[k];
        let mut d = V3::zeros();
        d[k] = if face % 2 == 0 { 1.0 } else { -1.0 };
        d[a] = s;
        d[b] = t;
        d.normalize()
    }

    /// The cap (axis, radius) holding cell `ci`.
    fn cell_cone(res: usize, ci: usize) -> (V3, f64) {
        let face = ci / (res * res);
        let (i, j) = (ci % res, (ci / res) % res);
        let at = |x: usize| -1.0 + 2.0 * x as f64 / res as f64;
        let mid = |x: usize| -1.0 + (2.0 * x as f64 + 1.0) / res as f64;
        let axis = Self::face_dir(face, mid(i), mid(j));
        let r = [(i, j), (i + 1, j), (i + 1, j + 1), (i, j + 1)]
            .iter()
            .map(|&(a, b)| {
                Self::face_dir(face, at(a), at(b))
                    .dot(&axis)
                    .clamp(-1.0, 1.0)
                    .acos()
            })
            .fold(0.0, f64::max);
        (axis, r + 1e-9)
    }

    /// The cell of unit direction d.
    fn cell_of(&self, d: &V3) -> usize {
        Self::cell_index(self.res, d)
    }

    /// The cell of unit direction d in a cube map of res × res cells per face.
    fn cell_index(res: usize, d: &V3) -> usize {
        let a = d.abs();
        let k = if a.x >= a.y && a.x >= a.z {
            0
        } else if a.y >= a.z {
            1
        } else {
            2
        };
        let (ia, ib) = FACE_AXES[k];
        let face = 2 * k + usize::from(d[k] < 0.0);
        let m = a[k];
        let idx = |x: f64| (((x / m + 1.0) / 2.0 * res as f64) as usize).min(res - 1);
        face * res * res + idx(d[ib]) * res + idx(d[ia])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    type Mesh = (Vec<V3>, Vec<Vec<usize>>);

    /// Reverses the faces of a convex mesh whose Newell normal points towards `inside`.
    fn orient(vertices: &[V3], faces: Vec<Vec<usize>>, inside: V3) -> Vec<Vec<usize>> {
        faces
            .into_iter()
            .map(|mut f| {
                let area: V3 = (0..f.len())
                    .map(|k| vertices[f[k]].cross(&vertices[f[(k + 1) % f.len()]]))
                    .sum();
                let cen = f.iter().map(|&i| vertices[i]).sum::<V3>() / f.len() as f64;
                if (cen - inside).dot(&area) < 0.0 {
                    f.reverse();
                }
                f
            })
            .collect()
    }

    /// The cube [−1, 1]³, faces −z, +z, −y, +y, −x, +x.
    fn cube() -> Mesh {
        let s = |b: usize| if b != 0 { 1.0 } else { -1.0 };
        let v = (0..8)
            .map(|i| V3::new(s(i & 1), s(i & 2), s(i & 4)))
            .collect();
        let f = vec![
            vec![0, 2, 3, 1],
            vec![4, 5, 7, 6],
            vec![0, 1, 5, 4],
            vec![2, 6, 7, 3],
            vec![0, 4, 6, 2],
            vec![1, 3, 7, 5],
        ];
        (v, f)
    }

    fn octahedron() -> Mesh {
        let mut v = Vec::new();
        for k in 0..3 {
            for s in [1.0, -1.0] {
                let mut p = V3::zeros();
                p[k] = s;
                v.push(p);
            }
        }
        let mut f = Vec::new();
        for sx in 0..2 {
            for sy in 0..2 {
                for sz in 0..2 {
                    f.push(vec![sx, 2 + sy, 4 + sz]);
                }
            }
        }
        let f = orient(&v, f, V3::zeros());
        (v, f)
    }

    fn icosahedron() -> Mesh {
        let phi = (1.0 + 5f64.sqrt()) / 2.0;
        let mut v = Vec::new();
        for a in [-1.0, 1.0] {
            for b in [-phi, phi] {
                v.push(V3::new(0.0, a, b));
                v.push(V3::new(a, b, 0.0));
                v.push(V3::new(b, 0.0, a));
            }
        }
        let mut f = Vec::new();
        let edge = |i: usize, j: usize| ((v[i] - v[j]).norm() - 2.0).abs() < 1e-9;
        for i in 0..12 {
            for j in i + 1..12 {
                for k in j + 1..12 {
                    if edge(i, j) && edge(j, k) && edge(i, k) {
                        f.push(vec![i, j, k]);
                    }
                }
            }
        }
        assert_eq!(f.len(), 20);
        let f = orient(&v, f, V3::zeros());
        (v, f)
    }

    /// A pentagonal prism capped by a pentagonal pyramid: a pentagon, five quads and five
    /// triangles; valences 3 (bottom), 4 (top ring) and 5 (apex).
    fn tower() -> Mesh {
        let mut v = Vec::new();
        for z in [-1.0, 0.5] {
            for k in 0..5 {
                let a = 2.0 * PI * k as f64 / 5.0;
                v.push(V3::new(a.cos(), a.sin(), z));
            }
        }
        v.push(V3::new(0.0, 0.0, 1.3));
        let mut f = vec![(0..5).collect::<Vec<_>>()];
        for k in 0..5 {
            let k1 = (k + 1) % 5;
            f.push(vec![k, k1, 5 + k1, 5 + k]);
        }
        for k in 0..5 {
            f.push(vec![5 + k, 5 + (k + 1) % 5, 10]);
        }
        let f = orient(&v, f, V3::zeros());
        (v, f)
    }

    /// The cube [−1, 1]³ with its top face split into 3 × 3 quads, the four inner top
    /// vertices at height `z`: faces bottom (0), sides −y, +x, +y, −x (1–4, hexagons),
    /// then the top quads row by row (5–13).
    fn dented_cube(z: f64) -> Mesh {
        let mut v = Vec::new();
        for (x, y) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
            v.push(V3::new(x, y, -1.0));
        }
        let t = |i: usize, j: usize| 4 + i + 4 * j;
        for j in 0..4 {
            for i in 0..4 {
                let inner = (1..3).contains(&i) && (1..3).contains(&j);
                let h = if inner { z } else { 1.0 };
                v.push(V3::new(
                    -1.0 + 2.0 * i as f64 / 3.0,
                    -1.0 + 2.0 * j as f64 / 3.0,
                    h,
                ));
            }
        }
        let (b00, b10, b11, b01) = (0, 1, 2, 3);
        let mut f = vec![
            vec![b00, b01, b11, b10],
            vec![b00, b10, t(3, 0), t(2, 0), t(1, 0), t(0, 0)],
            vec![b10, b11, t(3, 3), t(3, 2), t(3, 1), t(3, 0)],
            vec![b01, t(0, 3), t(1, 3), t(2, 3), t(3, 3), b11],
            vec![b00, t(0, 0), t(0, 1), t(0, 2), t(0, 3), b01],
        ];
        for j in 0..3 {
            for i in 0..3 {
                f.push(vec![t(i, j), t(i + 1, j), t(i + 1, j + 1), t(i, j + 1)]);
            }
        }
        (v, f)
    }

    fn fibonacci(n: usize) -> Vec<V3> {
        let golden = PI * (3.0 - 5f64.sqrt());
        (0..n)
            .map(|i| {
                let z = 1.0 - (2 * i + 1) as f64 / n as f64;
                let r = (1.0 - z * z).sqrt();
                let a = golden * i as f64;
                V3::new(r * a.cos(), r * a.sin(), z)
            })
            .collect()
    }

    fn random_unit(rng: &mut ChaCha8Rng) -> V3 {
        loop {
            let v = V3::new(
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
            );
            let n = v.norm();
            if n > 0.1 && n < 1.0 {
                return v / n;
            }
        }
    }

    /// Two unit tangents of the sphere at unit d.
    fn tangents(d: &V3) -> (V3, V3) {
        let a = if d.x.abs() < 0.9 { V3::x() } else { V3::y() };
        let t1 = d.cross(&a).normalize();
        (t1, d.cross(&t1))
    }

    fn build(m: Mesh, centre: V3) -> StarMesh {
        StarMesh::new(m.0, m.1, centre).expect("valid star-convex mesh")
    }

    fn test_meshes() -> Vec<(&'static str, StarMesh)> {
        vec![
            ("cube", build(cube(), V3::zeros())),
            ("octahedron", build(octahedron(), V3::new(0.1, -0.05, 0.02))),
            ("icosahedron", build(icosahedron(), V3::zeros())),
            ("tower", build(tower(), V3::new(0.05, 0.0, 0.1))),
            ("dented cube", build(dented_cube(0.3), V3::zeros())),
        ]
    }

    /// Directions from the centre through points of the patch borders (the edges of the
    /// subdivided control mesh's quads on the limit surface).
    fn border_directions(m: &StarMesh, per_edge: usize) -> Vec<V3> {
        let mut out = Vec::new();
        for pi in 0..m.patches.len() {
            for k in 0..per_edge {
                let t = (k as f64 + 0.37) / per_edge as f64;
                for (u, w) in [(t, 0.0), (1.0, t)] {
                    out.push((m.eval(pi, u, w).p - m.centre).normalize());
                }
            }
        }
        out
    }

    #[test]
    fn ring_evaluation_matches_bspline_at_valence_4() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let g: [V3; 16] = std::array::from_fn(|k| {
            V3::new(
                (k % 4) as f64 + rng.gen_range(-0.3..0.3),
                (k / 4) as f64 + rng.gen_range(-0.3..0.3),
                rng.gen_range(-0.5..0.5),
            )
        });
        let mut ring = vec![V3::zeros(); 16];
        for (k, x) in g.iter().enumerate() {
            ring[ring_index(4, k % 4, k / 4)] = *x;
        }
        let params = [
            (0.3, 0.7),
            (0.9, 0.1),
            (0.01, 0.002),
            (1e-7, 3e-8),
            (0.5, 0.5),
            (0.0, 0.4),
            (0.26, 0.0),
            (1.0, 1.0),
            (0.0, 0.0),
        ];
        for (u, w) in params {
            let a = bspline(&g, u, w);
            let b = eval_ring(4, &ring, u, w);
            let close = |x: V3, y: V3, tol: f64, what: &str| {
                assert!(
                    (x - y).norm() <= tol * (1.0 + x.norm()),
                    "{what} at ({u}, {w}): {x:?} vs {y:?}"
                );
            };
            close(a.p, b.p, 1e-12, "p");
            close(a.du, b.du, 1e-12, "du");
            close(a.dw, b.dw, 1e-12, "dw");
            close(a.normal, b.normal, 1e-12, "normal");
            // Second derivatives: precise to ~1e-16 × 2^depth, and beyond CURV_DEPTH the
            // shape operator is taken elsewhere on the ray.
            let m = f64::max(u, w);
            if m > 2f64.powi(-CURV_DEPTH) {
                let tol = 1e-12 / m;
                close(a.duu, b.duu, tol, "duu");
                close(a.duw, b.duw, tol, "duw");
                close(a.dww, b.dww, tol, "dww");
                assert!((a.shape - b.shape).norm() <= tol * (1.0 + a.shape.norm()));
            }
        }
    }

    #[test]
    fn limit_masks_match_deep_subdivision() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        for n in [3, 5, 6, 7] {
            let mut ring = vec![V3::new(0.0, 0.0, 0.1)];
            for s in 0..n {
                let a = 2.0 * PI * s as f64 / n as f64;
                let b = a + PI / n as f64;
                ring.push(V3::new(a.cos(), a.sin(), rng.gen_range(-0.2..0.2)));
                ring.push(V3::new(
                    1.4 * b.cos(),
                    1.4 * b.sin(),
                    rng.gen_range(-0.3..0.3),
                ));
            }
            for (i, j) in [(3, 0), (3, 1), (3, 2), (3, 3), (2, 3), (1, 3), (0, 3)] {
                // Outer points near where a regular grid would put them (rotated into the
                // sector-0 frame of e_0 and e_1).
                let (e0, e1) = (ring[1], ring[3]);
                let x =
                    ring[0] + (e0 - ring[0]) * (i as f64 - 1.0) + (e1 - ring[0]) * (j as f64 - 1.0);
                ring.push(x + V3::new(0.0, 0.0, rng.gen_range(-0.2..0.2)));
            }
            let lim = limit_position(n, &ring);
            let nrm = limit_normal(n, &ring);
            for (u, w) in [(1e-25, 2e-25), (3e-26, 1e-26), (1e-25, 0.0), (0.0, 1e-25)] {
                let e = eval_ring(n, &ring, u, w);
                assert!(
                    (e.p - lim).norm() < 1e-12,
                    "valence {n}: {:?} vs {lim:?}",
                    e.p
                );
                let from_patch = e.du.cross(&e.dw).normalize();
                assert!(
                    (from_patch - nrm).norm() < 1e-8,
                    "valence {n} at ({u}, {w}): {from_patch:?} vs mask {nrm:?}"
                );
            }
            let e = eval_ring(n, &ring, 0.0, 0.0);
            assert!((e.p - lim).norm() < 1e-12);
            assert!((e.normal - nrm).norm() < 1e-15);
        }
    }

    #[test]
    fn points_lie_on_the_surface() {
        for (name, m) in test_meshes() {
            let mut dirs = fibonacci(300);
            dirs.extend(border_directions(&m, 2));
            for d in dirs {
                let hit = m.cast(&d);
                assert!(hit.converged, "{name}: ray {d:?} did not converge");
                let (p, _, n, _) = m.ray_point(&d);
                let r = p - m.centre;
                assert!(
                    r.cross(&d).norm() < 1e-10,
                    "{name}: {p:?} is off the ray {d:?}"
                );
                assert!(r.dot(&d) > 0.0);
                assert!((0.0..=1.0).contains(&hit.u) && (0.0..=1.0).contains(&hit.w));
                let e = m.eval(hit.patch, hit.u, hit.w);
                assert!((e.p - p).norm() < 1e-10, "{name}: {p:?} vs patch {:?}", e.p);
                assert!((e.normal - n).norm() < 1e-12);
                assert!((hit.alpha * d + m.centre - p).norm() < 1e-10);
                // Rays through the same direction with another length give the same point.
                let (p2, ..) = m.ray_point(&(d * 3.7));
                assert!((p2 - p).norm() < 1e-12);
            }
        }
    }

    /// Parameter of a point of edge k (0: w = 0, 1: u = 1, 2: w = 1, 3: u = 0) at t, in the
    /// patch and in the layout frame of the neighbouring cell.
    fn edge_params(k: usize, t: f64) -> ((f64, f64), (f64, f64)) {
        match k {
            0 => ((t, 0.0), (t, 1.0)),
            1 => ((1.0, t), (0.0, t)),
            2 => ((t, 1.0), (t, 0.0)),
            _ => ((0.0, t), (1.0, t)),
        }
    }

    /// d(u', w')/ds and d(u', w')/dt of [`rotate`].
    fn rotate_jacobian(r: u8) -> ((f64, f64), (f64, f64)) {
        match r % 4 {
            0 => ((1.0, 0.0), (0.0, 1.0)),
            1 => ((0.0, 1.0), (-1.0, 0.0)),
            2 => ((-1.0, 0.0), (0.0, -1.0)),
            _ => ((0.0, -1.0), (1.0, 0.0)),
        }
    }

    #[test]
    fn borders_are_continuous() {
        let meshes = [
            ("cube", build(cube(), V3::zeros())),
            ("tower", build(tower(), V3::new(0.05, 0.0, 0.1))),
            ("octahedron", build(octahedron(), V3::zeros())),
        ];
        for (name, m) in meshes {
            let mut worst = [0.0f64; 4];
            for (pi, patch) in m.patches.iter().enumerate() {
                for k in 0..4 {
                    let link = patch.links[k];
                    let back = m.patches[link.patch].links.iter().filter(|l| l.patch == pi);
                    assert!(
                        back.count() >= 1,
                        "{name}: patch {pi} edge {k} not linked back"
                    );
                    for t in [0.0, 1e-9, 0.013, 0.25, 0.5, 0.77, 0.999, 1.0] {
                        let ((u, w), (s, tt)) = edge_params(k, t);
                        let (u2, w2) = rotate(link.rot, s, tt);
                        let a = m.eval(pi, u, w);
                        let b = m.eval(link.patch, u2, w2);
                        let dp = (a.p - b.p).norm();
                        let dn = (a.normal - b.normal).norm();
                        assert!(
                            dp < 1e-12,
                            "{name}: point jump {dp} at patch {pi} edge {k} t {t}"
                        );
                        assert!(
                            dn < 1e-9,
                            "{name}: normal jump {dn} at patch {pi} edge {k} t {t}"
                        );
                        worst[0] = worst[0].max(dp);
                        worst[1] = worst[1].max(dn);
                        // Derivatives (C¹, and C² away from extraordinary vertices) except
                        // at an extraordinary vertex, where the parametrization is singular.
                        let at_ev = |pa: usize, u: f64, w: f64| {
                            m.patches[pa].valence != 4 && u.max(w) < 1e-6
                        };
                        if at_ev(pi, u, w) || at_ev(link.patch, u2, w2) {
                            continue;
                        }
                        let ((us, ws), (ut, wt)) = rotate_jacobian(link.rot);
                        let b_s = b.du * us + b.dw * ws;
                        let b_t = b.du * ut + b.dw * wt;
                        let d1 = (a.du - b_s).norm().max((a.dw - b_t).norm())
                            / a.du.norm().max(a.dw.norm());
                        assert!(
                            d1 < 1e-9,
                            "{name}: derivative jump {d1} at patch {pi} edge {k} t {t}"
                        );
                        let b_ss = b.duu * (us * us) + b.duw * (2.0 * us * ws) + b.dww * (ws * ws);
                        let b_st =
                            b.duu * (us * ut) + b.duw * (us * wt + ws * ut) + b.dww * (ws * wt);
                        let b_tt = b.duu * (ut * ut) + b.duw * (2.0 * ut * wt) + b.dww * (wt * wt);
                        let scale = a.duu.norm().max(a.duw.norm()).max(a.dww.norm()).max(1.0);
                        let d2 = [(a.duu - b_ss), (a.duw - b_st), (a.dww - b_tt)]
                            .iter()
                            .map(|x| x.norm())
                            .fold(0.0, f64::max)
                            / scale;
                        assert!(
                            d2 < 1e-7,
                            "{name}: second derivative jump {d2} at patch {pi} edge {k} t {t}"
                        );
                        let ds = (a.shape - b.shape).norm() / a.shape.norm().max(1.0);
                        assert!(
                            ds < 1e-7,
                            "{name}: shape operator jump {ds} at patch {pi} edge {k} t {t}"
                        );
                        worst[2] = worst[2].max(d1);
                        worst[3] = worst[3].max(d2);
                    }
                }
            }
            eprintln!(
                "{name}: worst jumps point {:.1e} normal {:.1e} d1 {:.1e} d2 {:.1e}",
                worst[0], worst[1], worst[2], worst[3]
            );
        }
    }

    #[test]
    fn normals_are_outward_and_normal_to_the_surface() {
        let h = 1e-5;
        for (name, m) in test_meshes() {
            let mut dirs = fibonacci(150);
            dirs.extend(border_directions(&m, 1));
            let mut worst: f64 = 0.0;
            for d in dirs {
                let (p, _, n, _) = m.ray_point(&d);
                assert!((n.norm() - 1.0).abs() < 1e-12);
                assert!(
                    (p - m.centre).dot(&n) > 0.0,
                    "{name}: inward normal at {p:?}"
                );
                let (t1, t2) = tangents(&d);
                for t in [t1, t2, (t1 + t2).normalize()] {
                    let (pp, ..) = m.ray_point(&(d + h * t));
                    let (pm, ..) = m.ray_point(&(d - h * t));
                    let slope = n.dot(&(pp - pm)).abs() / (2.0 * h);
                    worst = worst.max(slope);
                    assert!(slope < 1e-6, "{name}: normal not normal at {p:?}: {slope}");
                }
            }
            eprintln!("{name}: worst |n · dp| {worst:.1e}");
        }
    }

    #[test]
    fn jacobians_match_finite_differences() {
        // Across a patch border (a knot line of the C² surface) the third derivatives jump,
        // so the central difference of n there is off by O(h): h is kept small.
        let h = 1e-7;
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for (name, m) in test_meshes() {
            let mut dirs: Vec<V3> = (0..60).map(|_| random_unit(&mut rng)).collect();
            dirs.extend(border_directions(&m, 1).into_iter().step_by(3));
            let (mut worst_p, mut worst_n): (f64, f64) = (0.0, 0.0);
            for d in dirs {
                let (_, jp, _, jn) = m.ray_point(&d);
                // The same as solving [P_u P_w −v] d(u, w, α)/dv = α I directly.
                let hit = m.cast(&d);
                let e = hit.eval;
                let mi = Matrix3::from_columns(&[e.du, e.dw, -d])
                    .try_inverse()
                    .unwrap();
                let (du_dv, dw_dv) = (hit.alpha * mi.row(0), hit.alpha * mi.row(1));
                let n = e.du.cross(&e.dw);
                let proj = Matrix3::identity() - n * n.transpose() / n.norm_squared();
                let n_u = proj * (e.duu.cross(&e.dw) + e.du.cross(&e.duw)) / n.norm();
                let n_w = proj * (e.duw.cross(&e.dw) + e.du.cross(&e.dww)) / n.norm();
                assert!((e.du * du_dv + e.dw * dw_dv - jp).norm() < 1e-9 * jp.norm());
                assert!((n_u * du_dv + n_w * dw_dv - jn).norm() < 1e-9 * jn.norm().max(1.0));
                assert!(
                    (jp * d).norm() < 1e-9 * jp.norm()
                        && (jn * d).norm() < 1e-9 * jn.norm().max(1.0)
                );
                for _ in 0..2 {
                    let delta = random_unit(&mut rng);
                    let (pp, _, np, _) = m.ray_point(&(d + h * delta).normalize());
                    let (pm, _, nm, _) = m.ray_point(&(d - h * delta).normalize());
                    let fd_p = (pp - pm) / (2.0 * h);
                    let fd_n = (np - nm) / (2.0 * h);
                    let ep = (fd_p - jp * delta).norm() / jp.norm();
                    let en = (fd_n - jn * delta).norm() / jn.norm().max(1e-3);
                    worst_p = worst_p.max(ep);
                    worst_n = worst_n.max(en);
                    assert!(ep < 1e-6, "{name}: dp/dv off by {ep} at {d:?}");
                    assert!(en < 1e-6, "{name}: dn/dv off by {en} at {d:?}");
                }
            }
            eprintln!("{name}: worst relative Jacobian errors p {worst_p:.1e} n {worst_n:.1e}");
        }
    }

    #[test]
    fn cube_limit_surface_lies_inside_the_cube() {
        let m = build(cube(), V3::zeros());
        let pts = m.sample_points(2000);
        assert_eq!(pts.len(), 2000);
        let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
        for p in &pts {
            let r = p.norm();
            lo = lo.min(r);
            hi = hi.max(r);
            assert!(p.amax() < 1.0, "{p:?} outside the cube");
        }
        assert!(lo > 0.5 && hi < 3f64.sqrt(), "radii in [{lo}, {hi}]");
        assert!(m.bounding_radius() >= hi && m.bounding_radius() <= 3f64.sqrt());
        eprintln!(
            "cube limit radii in [{lo}, {hi}], bounding radius {}",
            m.bounding_radius()
        );
        // Symmetry, and the corner direction (an extraordinary vertex of valence 3).
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        for _ in 0..20 {
            let d = random_unit(&mut rng);
            let (p, _, n, _) = m.ray_point(&d);
            let (q, _, nq, _) = m.ray_point(&-d);
            assert!((p + q).norm() < 1e-10 && (n + nq).norm() < 1e-10);
            let (r, _, nr, _) = m.ray_point(&V3::new(d.y, d.z, d.x));
            assert!((r - V3::new(p.y, p.z, p.x)).norm() < 1e-10);
            assert!((nr - V3::new(n.y, n.z, n.x)).norm() < 1e-10);
        }
        let diag = V3::new(1.0, 1.0, 1.0).normalize();
        let (p, jp, n, jn) = m.ray_point(&diag);
        assert!((n - diag).norm() < 1e-12, "normal at the corner {n:?}");
        assert!(p.cross(&diag).norm() < 1e-12);
        assert!(jp.iter().all(|x| x.is_finite()) && jn.iter().all(|x| x.is_finite()));
        // Near the corner the point and the normal approach their values at it.
        for eps in [1e-3, 1e-6, 1e-9] {
            let (t1, _) = tangents(&diag);
            let (q, _, nq, _) = m.ray_point(&(diag + eps * t1));
            assert!((q - p).norm() < 10.0 * eps && (nq - n).norm() < 10.0 * eps.sqrt());
        }
        let (p, _, n, _) = m.ray_point(&V3::x());
        assert!((n - V3::x()).norm() < 1e-12 && p.y.abs() < 1e-12 && p.z.abs() < 1e-12);
        eprintln!(
            "cube limit at the face centre {}, at the corner {}",
            p.x,
            m.ray_point(&diag).0.x
        );
    }

    #[test]
    fn non_star_convex_meshes_are_refused() {
        let (v, f) = dented_cube(1.0);
        assert_eq!(
            orient(&v, f.clone(), V3::zeros()),
            f,
            "dented_cube faces are outward"
        );
        // The dent's floor at the centre's height: the first top quad (5), a corner quad
        // sloping down into the dent, is the first face seen from behind.
        let (v, f) = dented_cube(0.0);
        let err = StarMesh::new(v, f, V3::zeros()).unwrap_err();
        eprintln!("{err}");
        assert!(
            matches!(err, StarMeshError::NotStarConvex { face: 5, .. }),
            "{err}"
        );
        assert!(err.to_string().contains("face 5"));
        // A dent past the centre pulls the limit surface over the top of the sides too: the
        // −y side (face 1) is then seen from behind near its top edge.
        let (v, f) = dented_cube(-0.5);
        let err = StarMesh::new(v, f, V3::zeros()).unwrap_err();
        eprintln!("{err}");
        assert!(
            matches!(err, StarMeshError::NotStarConvex { face: 1, .. }),
            "{err}"
        );
        // The centre outside the cube: the +x face (index 1 here) is the first seen from
        // behind; −x (index 0) faces the centre everywhere.
        let (v, f) = cube();
        let f = vec![
            f[4].clone(),
            f[5].clone(),
            f[2].clone(),
            f[3].clone(),
            f[0].clone(),
            f[1].clone(),
        ];
        let err = StarMesh::new(v, f, V3::new(3.0, 0.0, 0.0)).unwrap_err();
        eprintln!("{err}");
        assert!(
            matches!(err, StarMeshError::NotStarConvex { face: 1, .. }),
            "{err}"
        );
        // A shallower dent is concave (its control mesh is not even star-convex) but its
        // limit surface is: it is accepted (and tested with the other meshes).
        let (v, f) = dented_cube(0.3);
        assert!(StarMesh::new(v, f, V3::zeros()).is_ok());
    }

    #[test]
    fn invalid_meshes_are_refused() {
        let (v, f) = cube();
        let new = |f: Vec<Vec<usize>>| StarMesh::new(v.clone(), f, V3::zeros()).unwrap_err();
        // Open: the +z face removed.
        let mut open = f.clone();
        open.remove(1);
        let e = new(open);
        assert_eq!(
            e,
            StarMeshError::OpenEdge {
                face: 1,
                from: 5,
                to: 4
            }
        );
        assert!(e.to_string().contains("face 1"));
        // One face flipped.
        let mut flipped = f.clone();
        flipped[3].reverse();
        assert_eq!(
            new(flipped),
            StarMeshError::DuplicateEdge {
                face: 3,
                other: 1,
                from: 7,
                to: 6
            }
        );
        let mut bad = f.clone();
        bad[2][1] = 8;
        assert!(matches!(
            new(bad),
            StarMeshError::IndexOutOfRange {
                face: 2,
                index: 8,
                count: 8
            }
        ));
        let mut bad = f.clone();
        bad[4] = vec![0, 4];
        assert!(matches!(
            new(bad),
            StarMeshError::TooFewVertices { face: 4, len: 2 }
        ));
        let mut bad = f.clone();
        bad[0][2] = 0;
        assert!(matches!(
            new(bad),
            StarMeshError::RepeatedVertex { face: 0, vertex: 0 }
        ));
        assert_eq!(new(Vec::new()), StarMeshError::NoFaces);
        // Vertex 7 moved onto vertex 6: the +z face (1) has a zero-length edge.
        let mut v2 = v.clone();
        v2[7] = v2[6];
        let e = StarMesh::new(v2, f.clone(), V3::zeros()).unwrap_err();
        assert!(
            matches!(e, StarMeshError::DegenerateFace { face: 1, .. }),
            "{e}"
        );
        // Collinear face.
        let line = vec![V3::zeros(), V3::x(), V3::x() * 2.0, V3::y()];
        let e = StarMesh::new(line, vec![vec![0, 1, 2], vec![2, 1, 0]], V3::zeros()).unwrap_err();
        assert!(
            matches!(e, StarMeshError::DegenerateFace { face: 0, .. }),
            "{e}"
        );
        // Two quads back to back: closed, but every vertex has valence 2.
        let e = StarMesh::new(
            v.clone(),
            vec![vec![0, 1, 3, 2], vec![2, 3, 1, 0]],
            V3::zeros(),
        )
        .unwrap_err();
        assert_eq!(e, StarMeshError::LowValence { face: 0, vertex: 0 });
        // Two octahedra sharing a vertex: closed, but that vertex has two fans.
        let (ov, of) = octahedron();
        let mut v2 = ov.clone();
        v2.extend(ov.iter().map(|p| p + V3::new(2.0, 0.0, 0.0)));
        let mut f2 = of.clone();
        // The second copy's vertex −x (index 1 + 6) is replaced by the first's +x (index 0).
        f2.extend(of.iter().map(|face| {
            face.iter()
                .map(|&i| if i == 1 { 0 } else { i + 6 })
                .collect::<Vec<_>>()
        }));
        let e = StarMesh::new(v2, f2, V3::zeros()).unwrap_err();
        assert!(
            matches!(e, StarMeshError::NonManifoldVertex { vertex: 0, .. }),
            "{e}"
        );
        let e = StarMesh::new(v.clone(), f.clone(), V3::new(f64::NAN, 0.0, 0.0)).unwrap_err();
        assert_eq!(e, StarMeshError::NonFiniteCentre);
        // Two nested cubes, both facing outward: every face faces the centre, but the
        // surface wraps it twice.
        let mut v2 = v.clone();
        v2.extend(v.iter().map(|p| p * 0.5));
        let mut f2 = f.clone();
        f2.extend(
            f.iter()
                .map(|face| face.iter().map(|&i| i + 8).collect::<Vec<_>>()),
        );
        match StarMesh::new(v2, f2, V3::zeros()).unwrap_err() {
            StarMeshError::NotSimple { turns } => assert!((turns - 2.0).abs() < 1e-6),
            e => panic!("{e}"),
        }
    }

    #[test]
    fn two_level_meshes_and_zero_direction() {
        // The icosahedron's quads after one step have two extraordinary corners (valence 5
        // vertices and valence 3 face points): two steps are needed.
        let m = build(icosahedron(), V3::zeros());
        assert_eq!(m.patches.len(), 20 * 3 * 4);
        let m1 = build(cube(), V3::zeros());
        assert_eq!(m1.patches.len(), 24);
        let (p, jp, n, jn) = m.ray_point(&V3::zeros());
        assert!(p.x.is_nan() && jp[0].is_nan() && n.x.is_nan() && jn[0].is_nan());
        let pts = m.sample_points(50);
        assert!(pts.iter().all(|p| p.norm() <= m.bounding_radius()));
    }

    /// The icosahedron with every triangle split `level` times into four, projected on the
    /// unit sphere.
    fn icosphere(level: usize) -> Mesh {
        let (mut v, mut f) = icosahedron();
        for p in v.iter_mut() {
            *p = p.normalize();
        }
        for _ in 0..level {
            let mut mid: HashMap<(usize, usize), usize> = HashMap::new();
            let mut nf = Vec::new();
            for t in &f {
                let mut m = [0; 3];
                for k in 0..3 {
                    let (a, b) = (t[k], t[(k + 1) % 3]);
                    m[k] = *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
                        v.push((v[a] + v[b]).normalize());
                        v.len() - 1
                    });
                }
                nf.push(vec![t[0], m[0], m[2]]);
                nf.push(vec![t[1], m[1], m[0]]);
                nf.push(vec![t[2], m[2], m[1]]);
                nf.push(vec![m[0], m[1], m[2]]);
            }
            f = nf;
        }
        (v, f)
    }

    #[test]
    fn lookup_is_conservative_and_larger_meshes_work() {
        let start = std::time::Instant::now();
        let (v, f) = icosphere(2);
        assert_eq!(f.len(), 320);
        let m = build((v, f), V3::new(0.01, 0.02, -0.03));
        let built = start.elapsed();
        assert_eq!(m.patches.len(), 320 * 3 * 4);
        for (name, m) in test_meshes().into_iter().chain([("icosphere", m)]) {
            for d in fibonacci(400) {
                let mut best = (f64::NEG_INFINITY, 0, 0.0, 0.0, 0.0);
                for &pi in &m.lookup.cells[m.lookup.cell_of(&d)] {
                    m.scan_patch(pi, &d, &mut best);
                }
                assert!(best.0 > -1e-9, "{name}: no candidate triangle for {d:?}");
                let hit = m.cast(&d);
                assert!(hit.converged, "{name}: {d:?}");
            }
            if name == "icosphere" {
                // The limit of a sphere-like mesh stays inside and close to the sphere
                // (Catmull–Clark shrinks a coarse triangle mesh by a few per cent).
                for p in m.sample_points(300) {
                    assert!(p.norm() < 1.0 && p.norm() > 0.95, "{}", p.norm());
                }
            }
        }
        eprintln!("icosphere (320 triangles, 3840 patches) built in {built:?}");
    }

    #[test]
    fn rays_converge_everywhere() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        // A long box seen from near one end, besides the test meshes.
        let (mut v, f) = cube();
        for p in v.iter_mut() {
            p.x *= 8.0;
            p.y *= 0.5;
        }
        let mut meshes = test_meshes();
        meshes.push(("long box", build((v, f), V3::new(6.0, 0.1, 0.3))));
        for (name, m) in meshes {
            let mut dirs: Vec<V3> = (0..2000).map(|_| random_unit(&mut rng)).collect();
            // Directions at and around the extraordinary vertices.
            for pi in 0..m.patches.len() {
                if m.patches[pi].valence == 4 {
                    continue;
                }
                let d0 = (m.eval(pi, 0.0, 0.0).p - m.centre).normalize();
                let (t1, t2) = tangents(&d0);
                for eps in [1e-2, 1e-4, 1e-7, 1e-10, 1e-13, 0.0] {
                    let a: f64 = rng.gen_range(0.0..2.0 * PI);
                    dirs.push((d0 + eps * (a.cos() * t1 + a.sin() * t2)).normalize());
                }
            }
            for d in dirs {
                let h = m.cast(&d);
                assert!(h.converged, "{name}: {d:?}");
                assert!((m.centre + h.alpha * d - h.eval.p).norm() <= 1e-12 * m.radius);
            }
        }
    }

    #[test]
    fn jacobians_match_finite_differences_near_extraordinary_vertices() {
        let mut rng = ChaCha8Rng::seed_from_u64(12);
        for (name, m) in test_meshes() {
            let mut worst = [0.0f64; 2];
            for pi in 0..m.patches.len() {
                if m.patches[pi].valence == 4 {
                    continue;
                }
                let d0 = (m.eval(pi, 0.0, 0.0).p - m.centre).normalize();
                let (t1, t2) = tangents(&d0);
                for eps in [1e-1, 1e-2, 1e-3] {
                    let a: f64 = rng.gen_range(0.0..2.0 * PI);
                    let d = (d0 + eps * (a.cos() * t1 + a.sin() * t2)).normalize();
                    let (_, jp, _, jn) = m.ray_point(&d);
                    // The step shrinks with the distance to the vertex, the scale on which
                    // the curvature varies there.
                    let h = eps * 1e-4;
                    let delta = random_unit(&mut rng);
                    let (pp, _, np, _) = m.ray_point(&(d + h * delta).normalize());
                    let (pm, _, nm, _) = m.ray_point(&(d - h * delta).normalize());
                    let ep = ((pp - pm) / (2.0 * h) - jp * delta).norm() / jp.norm();
                    let en = ((np - nm) / (2.0 * h) - jn * delta).norm() / jn.norm().max(1e-3);
                    assert!(
                        ep < 1e-6 && en < 1e-6,
                        "{name}: {ep} {en} at {eps} from a vertex"
                    );
                    worst = [worst[0].max(ep), worst[1].max(en)];
                }
            }
            eprintln!(
                "{name}: near extraordinary vertices, worst Jacobian errors p {:.1e} n {:.1e}",
                worst[0], worst[1]
            );
        }
    }
}
