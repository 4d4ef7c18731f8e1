//! Mesh files: COLLADA and OBJ read as triangles (units, up axis, scale), and ANYmal C's
//! COLLADA visual meshes as its self-collision geometry (shared data).
use nalgebra::Vector3;
use postura_robot::{
    read_mesh_file, shared_data_for_tests, CollisionModel, CollisionOptions, CollisionSource, Data,
    GeometrySpec, LoadOptions, Model, ShapeKind,
};

#[test]
fn obj_and_collada_give_the_same_tetrahedron() {
    let dir = std::env::temp_dir().join(format!("postura-meshes-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // A tetrahedron, the OBJ with one quad face split by the reader.
    let obj = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n";
    std::fs::write(dir.join("t.obj"), obj).unwrap();
    let dae = r##"<?xml version="1.0"?><COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">
<asset><unit meter="0.5"/><up_axis>Y_UP</up_axis></asset>
<library_geometries><geometry id="g"><mesh>
<source id="p"><float_array id="a" count="12">0 0 0 2 0 0 0 0 -2 0 2 0</float_array><technique_common><accessor source="#a" count="4" stride="3"/></technique_common></source>
<vertices id="v"><input semantic="POSITION" source="#p"/></vertices>
<polylist count="4"><input semantic="VERTEX" source="#v" offset="0"/><vcount>3 3 3 3</vcount><p>0 2 1 0 1 3 0 3 2 1 2 3</p></polylist>
</mesh></geometry></library_geometries>
<library_visual_scenes><visual_scene id="s"><node><instance_geometry url="#g"/></node></visual_scene></library_visual_scenes>
<scene><instance_visual_scene url="#s"/></scene></COLLADA>"##;
    std::fs::write(dir.join("t.dae"), dae).unwrap();
    let a = read_mesh_file(&dir.join("t.obj")).unwrap();
    let b = read_mesh_file(&dir.join("t.dae")).unwrap();
    // The same oriented triangles (as point triples, from their smallest vertex).
    let tris = |m: &postura_robot::TriangleMesh| {
        let mut v: Vec<Vec<[i64; 3]>> = m
            .triangles
            .iter()
            .map(|t| {
                let p: Vec<[i64; 3]> = t
                    .iter()
                    .map(|&i| {
                        m.vertices[i as usize]
                            .map(|c| (c * 1e9).round() as i64)
                            .into()
                    })
                    .collect();
                let k = (0..3).min_by_key(|&k| p[k]).unwrap();
                (0..3).map(|i| p[(k + i) % 3]).collect()
            })
            .collect();
        v.sort();
        v
    };
    assert_eq!(a.triangles.len(), 4);
    assert_eq!(tris(&a), tris(&b));
    let volume = |m: &postura_robot::TriangleMesh| {
        m.triangles
            .iter()
            .map(|t| {
                let [p, q, r] = t.map(|i| m.vertices[i as usize]);
                p.dot(&q.cross(&r)) / 6.0
            })
            .sum::<f64>()
    };
    assert!(
        (volume(&b) - 1.0 / 6.0).abs() < 1e-12,
        "outward triangles, unit legs"
    );
    let s = b.scaled(&Vector3::new(2.0, 1.0, 1.0));
    assert!((volume(&s) - 2.0 / 6.0).abs() < 1e-12);
    // Errors say what is wrong; callers add the file.
    std::fs::write(dir.join("bad.dae"), "<COLLADA><library_geometries><geometry id=\"g\"><mesh/></geometry></library_geometries></COLLADA>").unwrap();
    let e = read_mesh_file(&dir.join("bad.dae")).unwrap_err();
    assert!(e.contains("<vertices>"), "{e}");
    assert!(read_mesh_file(&dir.join("x.ply"))
        .unwrap_err()
        .contains(".ply"));
}

#[test]
fn anymal_self_collision_from_its_collada_meshes() {
    let Some(dir) = shared_data_for_tests("robots/anymal_c_simple_description") else {
        return;
    };
    let opts = LoadOptions {
        collision_source: CollisionSource::Visual,
        mesh_root: Some(dir.join("../..")),
        ..LoadOptions::default()
    }
    .with_srdf_file(dir.join("srdf/anymal.srdf"))
    .unwrap();
    let m = Model::from_file(dir.join("urdf/anymal.urdf"), &opts).unwrap();
    let meshes = m
        .links()
        .iter()
        .flat_map(|l| &l.collisions)
        .filter(|c| matches!(&c.geometry, GeometrySpec::Mesh { uri, .. } if uri.ends_with(".dae")))
        .count();
    assert!(meshes >= 20, "{meshes} COLLADA collision meshes");
    let x = m.reference_posture("standing").unwrap().to_vec();
    let mut d = Data::new(&m);
    m.forward_kinematics(&mut d, &x).unwrap();
    for kind in [ShapeKind::Capsules, ShapeKind::ConvexHulls] {
        let cm = CollisionModel::build(
            &m,
            CollisionOptions {
                kind,
                skip_unusable_meshes: false,
            },
        )
        .unwrap();
        assert!(cm.skipped().is_empty());
        // The foot mesh (a shank adapter and a ball) spans about 0.2 m in z.
        let foot = m.link_index("LF_FOOT").unwrap();
        let s = cm.shape_of_link(foot).unwrap();
        let (r, t) = m.link_placement(&d, foot);
        let probe = postura_robot::WorldShape {
            shape: postura_robot::ConvexShape::Sphere {
                center: Vector3::zeros(),
                radius: 1e-3,
            },
            rotation: r,
            translation: t + r * Vector3::new(0.0, 0.0, 0.5),
        };
        let dist = cm.distance_to_world(&m, &d, s, &probe).unwrap().distance;
        assert!(
            dist > 0.1 && dist < 0.45,
            "{kind:?}: foot top at {dist} below z = 0.5"
        );
        // In the standing posture no pair of hulls penetrates (the capsules fitted around
        // the meshes are larger and some overlap).
        if kind == ShapeKind::Capsules {
            continue;
        }
        for &(i, j) in cm.self_collision_pairs() {
            let dd = cm.distance(&m, &d, i, j).unwrap().distance;
            assert!(
                dd > -1e-3,
                "{kind:?}: {} and {} at {dd}",
                m.links()[cm.shapes()[i].link].name,
                m.links()[cm.shapes()[j].link].name
            );
        }
    }
}
