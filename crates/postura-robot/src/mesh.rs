//! Triangle meshes from files: STL (binary and ASCII), COLLADA (`.dae`) and Wavefront
//! OBJ, for collision hulls and pictures.
//!
//! COLLADA is read with `roxmltree` (a tree of the document) and the subset that robot
//! descriptions use: the geometries' `<triangles>`, `<polylist>` and `<polygons>`
//! (polygons fanned into triangles), the scene's node hierarchy with its `<matrix>`,
//! `<translate>`, `<rotate>` and `<scale>` transforms and `<instance_node>` references,
//! and the asset's `<unit meter=...>` and `<up_axis>` (the result is in metres, Z up,
//! as ROS tools show it). OBJ is read with `tobj` (faces triangulated).
use crate::stl::read_stl_vertices;
use nalgebra::{Matrix3, Matrix4, Vector3};
use std::collections::HashMap;
use std::path::Path;

/// A triangle mesh: vertices and triangles indexing them.
#[derive(Debug, Clone, Default)]
pub struct TriangleMesh {
    /// Vertex positions (metres, in the file's frame, Z up).
    pub vertices: Vec<Vector3<f64>>,
    /// Triangles as vertex indices (counter-clockwise as written).
    pub triangles: Vec<[u32; 3]>,
}

impl TriangleMesh {
    /// The mesh with every vertex scaled per axis.
    pub fn scaled(mut self, s: &Vector3<f64>) -> TriangleMesh {
        for v in &mut self.vertices {
            *v = v.component_mul(s);
        }
        self
    }
}

/// The mesh formats recognised by their file extension (case-insensitive).
pub const MESH_EXTENSIONS: &[&str] = &["stl", "dae", "obj"];

/// Reads a mesh file (STL, COLLADA or OBJ, by extension). Errors say what is wrong
/// without the path: callers add it.
pub fn read_mesh_file(path: &Path) -> Result<TriangleMesh, String> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    let read = || std::fs::read(path).map_err(|e| format!("cannot read: {e}"));
    let mesh = match ext.as_str() {
        "stl" => {
            let v = read_stl_vertices(&read()?)?;
            let n = v.len() as u32 / 3;
            TriangleMesh {
                vertices: v,
                triangles: (0..n).map(|t| [3 * t, 3 * t + 1, 3 * t + 2]).collect(),
            }
        }
        "dae" => {
            let bytes = read()?;
            let text = std::str::from_utf8(&bytes).map_err(|_| "COLLADA file is not UTF-8")?;
            check(read_collada(text)?)?
        }
        "obj" => read_obj(path)?,
        _ => {
            return Err(format!(
                "unsupported mesh format `.{ext}` (read: {})",
                MESH_EXTENSIONS.join(", ")
            ))
        }
    };
    check(mesh)
}

fn check(m: TriangleMesh) -> Result<TriangleMesh, String> {
    if m.triangles.is_empty() {
        return Err("no triangles".into());
    }
    if m.vertices.iter().any(|p| !p.iter().all(|a| a.is_finite())) {
        return Err("non-finite vertex".into());
    }
    let n = m.vertices.len() as u32;
    if m.triangles.iter().flatten().any(|&i| i >= n) {
        return Err("a triangle indexes a vertex that does not exist".into());
    }
    Ok(m)
}

/// A polygon mesh: vertices and faces (each a list of vertex indices, as written).
#[derive(Debug, Clone, Default)]
pub struct PolygonMesh {
    /// Vertex positions (metres, in the file's frame).
    pub vertices: Vec<Vector3<f64>>,
    /// Faces as vertex indices (counter-clockwise seen from outside, as written).
    pub faces: Vec<Vec<usize>>,
}

/// Reads a mesh with its polygons kept: an OBJ file's faces as written (quads stay quads),
/// or an STL file's triangles with the vertices of equal coordinates merged (STL stores
/// every triangle's corners apart). Errors say what is wrong without the path.
pub fn read_polygon_mesh(path: &Path) -> Result<PolygonMesh, String> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .unwrap_or_default();
    match ext.as_str() {
        "obj" => read_obj_polygons(path),
        "stl" => {
            let bytes = std::fs::read(path).map_err(|e| format!("cannot read: {e}"))?;
            let corners = read_stl_vertices(&bytes)?;
            Ok(weld_triangles(&corners))
        }
        other => Err(format!(
            "a polygon mesh is read from OBJ or STL, not '{other}'"
        )),
    }
}

/// The triangles of `corners` (three per triangle) with equal vertices merged.
fn weld_triangles(corners: &[Vector3<f64>]) -> PolygonMesh {
    let mut index: HashMap<[u64; 3], usize> = HashMap::new();
    let mut out = PolygonMesh::default();
    for t in corners.chunks_exact(3) {
        let face = t
            .iter()
            .map(|p| {
                let key = [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()];
                *index.entry(key).or_insert_with(|| {
                    out.vertices.push(*p);
                    out.vertices.len() - 1
                })
            })
            .collect();
        out.faces.push(face);
    }
    out
}

fn read_obj_polygons(path: &Path) -> Result<PolygonMesh, String> {
    let opts = tobj::LoadOptions {
        triangulate: false,
        single_index: false,
        ..Default::default()
    };
    let file = std::fs::File::open(path).map_err(|e| format!("cannot read: {e}"))?;
    let mut reader = std::io::BufReader::new(file);
    let (models, _) = tobj::load_obj_buf(&mut reader, &opts, |_| Ok((Vec::new(), HashMap::new())))
        .map_err(|e| format!("OBJ: {e}"))?;
    let mut out = PolygonMesh::default();
    for m in models {
        let base = out.vertices.len();
        let p = &m.mesh.positions;
        out.vertices
            .extend(p.chunks_exact(3).map(|c| Vector3::new(c[0], c[1], c[2])));
        let idx = &m.mesh.indices;
        let arities: Vec<usize> = if m.mesh.face_arities.is_empty() {
            vec![3; idx.len() / 3]
        } else {
            m.mesh.face_arities.iter().map(|a| *a as usize).collect()
        };
        let mut at = 0;
        for a in arities {
            let Some(face) = idx.get(at..at + a) else {
                return Err("OBJ: a face indexes past the index list".into());
            };
            out.faces
                .push(face.iter().map(|i| base + *i as usize).collect());
            at += a;
        }
    }
    if out.faces.iter().flatten().any(|&i| i >= out.vertices.len()) {
        return Err("a face indexes a vertex that does not exist".into());
    }
    Ok(out)
}

/// Reads a Wavefront OBJ file (all its objects, faces triangulated; materials ignored).
fn read_obj(path: &Path) -> Result<TriangleMesh, String> {
    let opts = tobj::LoadOptions {
        triangulate: true,
        ..Default::default()
    };
    let file = std::fs::File::open(path).map_err(|e| format!("cannot read: {e}"))?;
    let mut reader = std::io::BufReader::new(file);
    let (models, _) = tobj::load_obj_buf(&mut reader, &opts, |_| Ok((Vec::new(), HashMap::new())))
        .map_err(|e| format!("OBJ: {e}"))?;
    let mut out = TriangleMesh::default();
    for m in models {
        let base = out.vertices.len() as u32;
        let p = &m.mesh.positions;
        out.vertices
            .extend(p.chunks_exact(3).map(|c| Vector3::new(c[0], c[1], c[2])));
        for t in m.mesh.indices.chunks_exact(3) {
            out.triangles.push([base + t[0], base + t[1], base + t[2]]);
        }
    }
    Ok(out)
}

type Node<'a, 'i> = roxmltree::Node<'a, 'i>;

fn child<'a, 'i>(n: Node<'a, 'i>, name: &str) -> Option<Node<'a, 'i>> {
    n.children().find(|c| c.has_tag_name(name))
}

fn children<'a, 'i: 'a>(n: Node<'a, 'i>, name: &'a str) -> impl Iterator<Item = Node<'a, 'i>> {
    n.children().filter(move |c| c.has_tag_name(name))
}

fn numbers<T: std::str::FromStr>(n: Node<'_, '_>, what: &str) -> Result<Vec<T>, String> {
    n.text()
        .unwrap_or("")
        .split_whitespace()
        .map(|s| {
            s.parse::<T>().map_err(|_| {
                format!(
                    "COLLADA <{what}> (line {}): bad number `{s}`",
                    n.document().text_pos_at(n.range().start).row
                )
            })
        })
        .collect()
}

/// The local transform of a `<node>`: its transform elements composed in order.
fn node_transform(n: Node<'_, '_>) -> Result<Matrix4<f64>, String> {
    let mut t = Matrix4::identity();
    for c in n.children().filter(|c| c.is_element()) {
        let name = c.tag_name().name();
        let m = match name {
            "matrix" => {
                let v: Vec<f64> = numbers(c, name)?;
                if v.len() != 16 {
                    return Err(format!("COLLADA <matrix> with {} numbers, not 16", v.len()));
                }
                Matrix4::from_row_slice(&v)
            }
            "translate" | "scale" | "rotate" => {
                let v: Vec<f64> = numbers(c, name)?;
                let want = if name == "rotate" { 4 } else { 3 };
                if v.len() != want {
                    return Err(format!("COLLADA <{name}> with {} numbers", v.len()));
                }
                let a = Vector3::new(v[0], v[1], v[2]);
                match name {
                    "translate" => Matrix4::new_translation(&a),
                    "scale" => Matrix4::new_nonuniform_scaling(&a),
                    _ => {
                        let axis = a
                            .try_normalize(1e-300)
                            .ok_or("COLLADA <rotate> zero axis")?;
                        Matrix4::from_scaled_axis(axis * v[3].to_radians())
                    }
                }
            }
            "lookat" | "skew" => return Err(format!("COLLADA <{name}> transform not supported")),
            _ => continue,
        };
        t *= m;
    }
    Ok(t)
}

/// The rotation that takes the file's up axis to Z (`<up_axis>`).
fn up_axis_rotation(root: Node<'_, '_>) -> Result<Matrix3<f64>, String> {
    let up = child(root, "asset")
        .and_then(|a| child(a, "up_axis"))
        .and_then(|u| u.text())
        .map(str::trim)
        .unwrap_or("Y_UP");
    Ok(match up {
        "Z_UP" => Matrix3::identity(),
        // (x, y, z) → (x, −z, y).
        "Y_UP" => Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0),
        // (x, y, z) → (−y, −z, x).
        "X_UP" => Matrix3::new(0.0, -1.0, 0.0, 0.0, 0.0, -1.0, 1.0, 0.0, 0.0),
        other => return Err(format!("COLLADA <up_axis> `{other}` (X_UP, Y_UP or Z_UP)")),
    })
}

/// Reads the triangles of a COLLADA document, placed by its visual scene (metres, Z up).
pub fn read_collada(text: &str) -> Result<TriangleMesh, String> {
    let doc = roxmltree::Document::parse(text).map_err(|e| format!("COLLADA XML: {e}"))?;
    let root = doc.root_element();
    if root.tag_name().name() != "COLLADA" {
        return Err(format!(
            "not a COLLADA document (root <{}>)",
            root.tag_name().name()
        ));
    }
    let meter = match child(root, "asset").and_then(|a| child(a, "unit")) {
        Some(u) => u
            .attribute("meter")
            .unwrap_or("1")
            .parse::<f64>()
            .ok()
            .filter(|m| m.is_finite() && *m > 0.0)
            .ok_or("COLLADA <unit meter> is not a positive number")?,
        None => 1.0,
    };
    let global = Matrix4::from(up_axis_rotation(root)?.to_homogeneous()) * meter;
    let by_id: HashMap<&str, Node<'_, '_>> = doc
        .descendants()
        .filter_map(|n| n.attribute("id").map(|id| (id, n)))
        .collect();
    let mut out = TriangleMesh::default();
    let scene = child(root, "scene")
        .and_then(|s| child(s, "instance_visual_scene"))
        .and_then(|i| i.attribute("url"))
        .and_then(|u| by_id.get(u.trim_start_matches('#')).copied());
    let mut g = global;
    g[(3, 3)] = 1.0;
    match scene {
        Some(vs) => {
            for n in children(vs, "node") {
                add_node(n, &g, &by_id, &mut out, 0)?;
            }
        }
        // No scene: every geometry as written.
        None => {
            for geo in doc.descendants().filter(|n| n.has_tag_name("geometry")) {
                add_geometry(geo, &g, &mut out)?;
            }
        }
    }
    Ok(out)
}

fn add_node(
    n: Node<'_, '_>,
    parent: &Matrix4<f64>,
    by_id: &HashMap<&str, Node<'_, '_>>,
    out: &mut TriangleMesh,
    depth: usize,
) -> Result<(), String> {
    if depth > 64 {
        return Err("COLLADA node hierarchy deeper than 64 (cyclic <instance_node>?)".into());
    }
    let t = parent * node_transform(n)?;
    let lookup = |c: Node<'_, '_>| {
        let url = c.attribute("url").unwrap_or("");
        by_id
            .get(url.trim_start_matches('#'))
            .copied()
            .ok_or_else(|| format!("COLLADA <{}> url `{url}` not found", c.tag_name().name()))
    };
    for c in n.children().filter(|c| c.is_element()) {
        match c.tag_name().name() {
            "node" => add_node(c, &t, by_id, out, depth + 1)?,
            "instance_node" => add_node(lookup(c)?, &t, by_id, out, depth + 1)?,
            "instance_geometry" => add_geometry(lookup(c)?, &t, out)?,
            _ => {}
        }
    }
    Ok(())
}

/// The `[x y z]` positions of a `<source>` (its accessor's stride and offset honoured).
fn source_positions(src: Node<'_, '_>) -> Result<Vec<Vector3<f64>>, String> {
    let arr = child(src, "float_array").ok_or("COLLADA position <source> without <float_array>")?;
    let v: Vec<f64> = numbers(arr, "float_array")?;
    let acc = child(src, "technique_common").and_then(|t| child(t, "accessor"));
    let attr = |k: &str, d: usize| {
        acc.and_then(|a| a.attribute(k))
            .and_then(|s| s.parse::<usize>().ok())
            .unwrap_or(d)
    };
    let (stride, offset) = (attr("stride", 3).max(3), attr("offset", 0));
    let count = attr("count", v.len().saturating_sub(offset) / stride);
    if offset + count * stride > v.len() + stride - 3 {
        return Err("COLLADA position accessor runs past its <float_array>".into());
    }
    Ok((0..count)
        .map(|i| {
            let o = offset + i * stride;
            Vector3::new(v[o], v[o + 1], v[o + 2])
        })
        .collect())
}

/// Adds the triangles of a `<geometry>`'s `<mesh>` transformed by `t`.
fn add_geometry(geo: Node<'_, '_>, t: &Matrix4<f64>, out: &mut TriangleMesh) -> Result<(), String> {
    let gid = geo.attribute("id").unwrap_or("?");
    let Some(mesh) = child(geo, "mesh") else {
        return Ok(()); // splines and other non-mesh geometry carry no triangles
    };
    let sources: HashMap<&str, Node<'_, '_>> = children(mesh, "source")
        .filter_map(|s| s.attribute("id").map(|id| (id, s)))
        .collect();
    let verts = child(mesh, "vertices")
        .ok_or_else(|| format!("COLLADA geometry `{gid}` without <vertices>"))?;
    let pos_src = children(verts, "input")
        .find(|i| i.attribute("semantic") == Some("POSITION"))
        .and_then(|i| i.attribute("source"))
        .and_then(|s| sources.get(s.trim_start_matches('#')))
        .ok_or_else(|| format!("COLLADA geometry `{gid}`: no POSITION source"))?;
    let base = out.vertices.len() as u32;
    let positions = source_positions(*pos_src)?;
    let np = positions.len() as u32;
    out.vertices
        .extend(positions.iter().map(|p| (t * p.push(1.0)).xyz()));
    for prim in mesh.children().filter(|c| c.is_element()) {
        let kind = prim.tag_name().name();
        if !matches!(kind, "triangles" | "polylist" | "polygons") {
            if matches!(kind, "tristrips" | "trifans") {
                return Err(format!(
                    "COLLADA <{kind}> in geometry `{gid}` not supported"
                ));
            }
            continue;
        }
        let inputs: Vec<Node<'_, '_>> = children(prim, "input").collect();
        let stride = inputs
            .iter()
            .filter_map(|i| i.attribute("offset")?.parse::<usize>().ok())
            .max()
            .map_or(1, |m| m + 1);
        let voff = inputs
            .iter()
            .find(|i| i.attribute("semantic") == Some("VERTEX"))
            .and_then(|i| i.attribute("offset")?.parse::<usize>().ok())
            .ok_or_else(|| format!("COLLADA <{kind}> in `{gid}` without a VERTEX input"))?;
        let mut polys: Vec<Vec<u32>> = Vec::new();
        let idx = |p: &[u32], k: usize| -> Result<u32, String> {
            let i = p[k * stride + voff];
            if i >= np {
                return Err(format!(
                    "COLLADA <{kind}> in `{gid}`: vertex index {i} ≥ {np}"
                ));
            }
            Ok(base + i)
        };
        match kind {
            "triangles" => {
                for p in children(prim, "p") {
                    let p: Vec<u32> = numbers(p, "p")?;
                    for tri in p.chunks_exact(3 * stride) {
                        polys.push((0..3).map(|k| idx(tri, k)).collect::<Result<_, _>>()?);
                    }
                }
            }
            "polylist" => {
                let vc: Vec<usize> = match child(prim, "vcount") {
                    Some(v) => numbers(v, "vcount")?,
                    None => Vec::new(),
                };
                let p: Vec<u32> = match child(prim, "p") {
                    Some(p) => numbers(p, "p")?,
                    None => Vec::new(),
                };
                let mut at = 0;
                for n in vc {
                    let end = at + n * stride;
                    if end > p.len() {
                        return Err(format!(
                            "COLLADA <polylist> in `{gid}`: <vcount> exceeds <p>"
                        ));
                    }
                    polys.push(
                        (0..n)
                            .map(|k| idx(&p[at..end], k))
                            .collect::<Result<_, _>>()?,
                    );
                    at = end;
                }
            }
            _ => {
                for p in children(prim, "p") {
                    let p: Vec<u32> = numbers(p, "p")?;
                    let n = p.len() / stride;
                    polys.push((0..n).map(|k| idx(&p, k)).collect::<Result<_, _>>()?);
                }
            }
        }
        for poly in polys {
            for k in 1..poly.len().saturating_sub(1) {
                out.triangles.push([poly[0], poly[k], poly[k + 1]]);
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn doc(up: &str, meter: f64, prims: &str, node: &str) -> String {
        format!(
            r##"<?xml version="1.0"?>
<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">
<asset><unit meter="{meter}"/><up_axis>{up}</up_axis></asset>
<library_geometries><geometry id="g"><mesh>
<source id="p"><float_array id="pa" count="12">0 0 0 1 0 0 0 1 0 0 0 1</float_array>
<technique_common><accessor source="#pa" count="4" stride="3"/></technique_common></source>
<vertices id="v"><input semantic="POSITION" source="#p"/></vertices>
{prims}
</mesh></geometry></library_geometries>
<library_visual_scenes><visual_scene id="s"><node>{node}<instance_geometry url="#g"/></node></visual_scene></library_visual_scenes>
<scene><instance_visual_scene url="#s"/></scene></COLLADA>"##
        )
    }

    #[test]
    fn collada_triangles_polylist_units_up_axis_and_transforms() {
        // Two inputs (VERTEX at offset 0, NORMAL at 1): stride 2.
        let tri = r##"<triangles count="2"><input semantic="VERTEX" source="#v" offset="0"/><input semantic="NORMAL" source="#n" offset="1"/><p>0 0 1 0 2 0 0 0 1 0 3 0</p></triangles>"##;
        let m = read_collada(&doc("Z_UP", 1.0, tri, "")).unwrap();
        assert_eq!(m.triangles, vec![[0, 1, 2], [0, 1, 3]]);
        // A quad in a polylist fans into two triangles.
        let pl = r##"<polylist count="1"><input semantic="VERTEX" source="#v" offset="0"/><vcount>4</vcount><p>0 1 2 3</p></polylist>"##;
        let m = read_collada(&doc("Z_UP", 1.0, pl, "")).unwrap();
        assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3]]);
        // Centimetres, Y up, and a node translation of 10 units along x.
        let m = read_collada(&doc(
            "Y_UP",
            0.01,
            tri,
            "<translate>10 0 0</translate><rotate>0 0 1 90</rotate>",
        ))
        .unwrap();
        // Vertex 1 = (1, 0, 0): rotated about z by 90° → (0, 1, 0), + (10, 0, 0) →
        // (10, 1, 0) cm, Y up → (10, 0, 1) cm in Z-up metres.
        let v = m.vertices[1];
        assert!((v - Vector3::new(0.1, 0.0, 0.01)).norm() < 1e-12, "{v}");
        assert!(read_collada("<a/>").unwrap_err().contains("not a COLLADA"));
    }
}

#[cfg(test)]
mod polygon_tests {
    use super::*;

    #[test]
    fn obj_quads_stay_quads_and_stl_triangles_share_vertices() {
        let dir = std::env::temp_dir().join(format!("postura-poly-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let obj = dir.join("q.obj");
        std::fs::write(
            &obj,
            "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nf 1 2 3 4\nf 1 2 5\n",
        )
        .unwrap();
        let m = read_polygon_mesh(&obj).unwrap();
        assert_eq!(m.vertices.len(), 5);
        assert_eq!(m.faces, vec![vec![0, 1, 2, 3], vec![0, 1, 4]]);
        // Two ASCII STL triangles sharing an edge: 4 distinct vertices.
        let stl = dir.join("t.stl");
        std::fs::write(
            &stl,
            "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 1 1 0\nendloop\nendfacet\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 1 0\nvertex 0 1 0\nendloop\nendfacet\nendsolid t\n",
        )
        .unwrap();
        let m = read_polygon_mesh(&stl).unwrap();
        assert_eq!(m.vertices.len(), 4);
        assert_eq!(m.faces.len(), 2);
        assert_eq!(m.faces[0][0], m.faces[1][0]);
        assert!(read_polygon_mesh(&dir.join("x.dae")).is_err());
        std::fs::remove_dir_all(&dir).ok();
    }
}
