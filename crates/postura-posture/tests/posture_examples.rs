//! Every example scenario solves, and its result passes an independent check written
//! here from the result JSON, the scenario text and the robot model only (not the
//! solver's constraint code): equilibrium from the forces at their world points and
//! the robot's mass and centre of mass, joint torques by inverse statics within the
//! effort limits, joint limits, contact geometry by forward kinematics, friction cones,
//! collision margins. The infeasible example fails with a clear status.
use nalgebra::{Matrix3, Vector3};
use postura_posture::{load_scenario, ScenarioOptions};
use postura_robot::{
    load_robot, CollisionModel, CollisionOptions, ConvexShape, Data, ExternalWrench, Model,
    RootKind,
};
use serde_json::Value;
use std::path::{Path, PathBuf};

fn examples_dir() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../examples"))
}

fn robots_root() -> Option<PathBuf> {
    match std::env::var_os("POSTURA_ROBOTS") {
        Some(r) => Some(PathBuf::from(r)),
        None => postura_robot::shared_data_for_tests("robots"),
    }
}

fn v3(v: &Value) -> Vector3<f64> {
    let a = v.as_array().expect("array of 3");
    Vector3::new(
        a[0].as_f64().unwrap(),
        a[1].as_f64().unwrap(),
        a[2].as_f64().unwrap(),
    )
}

fn tv3(v: &toml::Value) -> Vector3<f64> {
    let a = v.as_array().expect("array of 3");
    let f = |x: &toml::Value| x.as_float().or(x.as_integer().map(|i| i as f64)).unwrap();
    Vector3::new(f(&a[0]), f(&a[1]), f(&a[2]))
}

fn tf(v: &toml::Value) -> f64 {
    v.as_float().or(v.as_integer().map(|i| i as f64)).unwrap()
}

fn quat(q: [f64; 4]) -> Matrix3<f64> {
    postura_robot::spatial::quat_wxyz_to_matrix(q)
}

/// Loads the robot of a scenario table as the checker's own model.
fn load_model(robot: &toml::Value, root: &Path) -> Model {
    let urdf = robot["urdf"].as_str().unwrap();
    let fixed = robot
        .get("fixed_base")
        .and_then(|b| b.as_bool())
        .unwrap_or(false);
    let kind = if fixed {
        RootKind::Fixed
    } else {
        RootKind::FreeFlyer
    };
    let srdf = robot.get("srdf").map(|s| root.join(s.as_str().unwrap()));
    let path = if urdf.starts_with("builtin:") {
        urdf.to_string()
    } else {
        root.join(urdf).to_string_lossy().into_owned()
    };
    load_robot(&path, srdf.as_deref(), kind).unwrap()
}

struct Plane {
    o: Vector3<f64>,
    n: Vector3<f64>,
    bounds: Option<(Vector3<f64>, Vector3<f64>, f64, f64)>,
}

fn plane_of(obj: &toml::Value) -> Plane {
    let o = tv3(&obj["point"]);
    let n = tv3(&obj["normal"]).normalize();
    let bounds = obj.get("half_extents").map(|h| {
        let h = h.as_array().unwrap();
        let guess = obj.get("x_axis").map(tv3).unwrap_or_else(|| {
            if n.x.abs() < 0.9 {
                Vector3::x()
            } else {
                Vector3::y()
            }
        });
        let u = (guess - n * n.dot(&guess)).normalize();
        (u, n.cross(&u), tf(&h[0]), tf(&h[1]))
    });
    Plane { o, n, bounds }
}

/// Independent check of a result against its scenario. Panics with a message on failure.
fn check_result(scenario: &toml::Value, result: &Value, root: &Path) {
    assert_eq!(result["status"], "converged", "{result:#}");
    let tol_geom = 1e-6;
    let robots = scenario["robot"].as_array().unwrap();
    let objects: Vec<toml::Value> = scenario
        .get("object")
        .and_then(|o| o.as_array().cloned())
        .unwrap_or_default();
    let find_obj = |name: &str| {
        objects
            .iter()
            .find(|o| o["name"].as_str() == Some(name))
            .unwrap()
    };
    let contacts_s: Vec<toml::Value> = scenario
        .get("contact")
        .and_then(|o| o.as_array().cloned())
        .unwrap_or_default();
    let g = Vector3::new(0.0, 0.0, -9.81);
    for (ri, rt) in robots.iter().enumerate() {
        let model = load_model(rt, root);
        let rname = rt["name"].as_str().unwrap();
        let rr = &result["robots"][ri];
        assert_eq!(rr["name"], rname);
        // Configuration from the result.
        let base = &rr["base"];
        let t = v3(&base["translation"]);
        let qa = base["rotation_wxyz"].as_array().unwrap();
        let qw = [0, 1, 2, 3].map(|k| qa[k].as_f64().unwrap());
        let qn = qw.iter().map(|a| a * a).sum::<f64>().sqrt();
        assert!((qn - 1.0).abs() < 1e-9, "unit quaternion");
        let joints: Vec<(String, f64)> = rr["joints"]
            .as_object()
            .unwrap()
            .iter()
            .map(|(k, v)| (k.clone(), v.as_f64().unwrap()))
            .collect();
        assert_eq!(joints.len(), model.nq());
        let x = model
            .configuration_from_named([t.x, t.y, t.z], qw, &joints)
            .unwrap();
        // Joint limits (2).
        for (name, q) in &joints {
            let j = &model.joints()[model.joint_index(name).unwrap()];
            assert!(
                *q >= j.lower - 1e-9 && *q <= j.upper + 1e-9,
                "{rname}: joint {name} = {q} outside [{}, {}]",
                j.lower,
                j.upper
            );
        }
        let mut data = Data::new(&model);
        model.forward_kinematics(&mut data, &x).unwrap();
        let com = model.center_of_mass(&mut data).unwrap();
        let mg = model.total_mass() * g.norm();
        // Contacts of this robot: geometry, friction, wrenches.
        let mut wrenches = Vec::new();
        let mut total_f = model.total_mass() * g;
        let mut total_m = com.cross(&(model.total_mass() * g));
        for (ci, cs) in contacts_s.iter().enumerate() {
            if let Some(r) = cs.get("robot") {
                if r.as_str() != Some(rname) {
                    continue;
                }
            }
            let cr = &result["contacts"][ci];
            let cname = cs["name"].as_str().unwrap();
            assert_eq!(cr["name"], cname);
            let link = model.link_index(cs["link"].as_str().unwrap()).unwrap();
            let (lr, lp) = model.link_placement(&data, link);
            let offset = cs.get("offset").map(tv3).unwrap_or_else(Vector3::zeros);
            let frot = cs
                .get("frame_rotation_wxyz")
                .map(|q| {
                    let a = q.as_array().unwrap();
                    quat([tf(&a[0]), tf(&a[1]), tf(&a[2]), tf(&a[3])])
                })
                .unwrap_or_else(Matrix3::identity);
            let origin = lp + lr * offset;
            let frame = lr * frot;
            let p = v3(&cr["point_world"]);
            assert!(
                (p - origin).norm() < tol_geom,
                "{cname}: reported point is not the contact frame origin"
            );
            let kind = cs["type"].as_str().unwrap();
            // Point forces (world) of the contact.
            let mut pts: Vec<(Vector3<f64>, Vector3<f64>)> = Vec::new();
            if let Some(pf) = cr.get("point_forces") {
                for e in pf.as_array().unwrap() {
                    pts.push((v3(&e["point_world"]), v3(&e["force_world"])));
                }
            }
            match kind {
                "planar" => {
                    let pl = plane_of(find_obj(cs["surface"].as_str().unwrap()));
                    assert!(
                        ((origin - pl.o).dot(&pl.n)).abs() < tol_geom,
                        "{cname}: frame not on the plane"
                    );
                    assert!(
                        frame.column(0).dot(&pl.n).abs() < tol_geom,
                        "{cname}: sole x not in the plane"
                    );
                    assert!(
                        frame.column(1).dot(&pl.n).abs() < tol_geom,
                        "{cname}: sole y not in the plane"
                    );
                    assert!(
                        frame.column(2).dot(&pl.n) > 0.0,
                        "{cname}: sole upside down"
                    );
                    let sole = cs["sole"].as_array().unwrap();
                    let (a, b) = (tf(&sole[0]), tf(&sole[1]));
                    assert_eq!(pts.len(), 4);
                    for (k, (a2, b2)) in [(a, b), (-a, b), (-a, -b), (a, -b)].iter().enumerate() {
                        let c = origin + frame * Vector3::new(*a2, *b2, 0.0);
                        assert!(
                            (pts[k].0 - c).norm() < tol_geom,
                            "{cname}: corner {k} position"
                        );
                        assert!(
                            ((c - pl.o).dot(&pl.n)).abs() < tol_geom,
                            "{cname}: corner {k} off the plane"
                        );
                        if let Some((u, v, ha, hb)) = pl.bounds {
                            assert!(
                                (c - pl.o).dot(&u).abs() <= ha + tol_geom
                                    && (c - pl.o).dot(&v).abs() <= hb + tol_geom,
                                "{cname}: corner {k} outside the surface"
                            );
                        }
                    }
                }
                "point" => {
                    let pl = plane_of(find_obj(cs["surface"].as_str().unwrap()));
                    assert!(
                        ((origin - pl.o).dot(&pl.n)).abs() < tol_geom,
                        "{cname}: point not on the plane"
                    );
                    if let Some((u, v, ha, hb)) = pl.bounds {
                        assert!(
                            (origin - pl.o).dot(&u).abs() <= ha + tol_geom
                                && (origin - pl.o).dot(&v).abs() <= hb + tol_geom,
                            "{cname}: point outside the surface"
                        );
                    }
                }
                "fixed" => {
                    let target = tv3(&cs["position"]);
                    assert!(
                        (origin - target).norm() < tol_geom,
                        "{cname}: {origin:?} is not at the target {target:?}"
                    );
                }
                other => panic!("unknown contact type {other}"),
            }
            let f = v3(&cr["force_world"]);
            let tq = v3(&cr["torque_world"]);
            // Friction cones (7) on every point force of a unilateral contact.
            if let Some(n) = cr.get("normal_world") {
                let n = v3(n).normalize();
                let mu = cr["friction_coefficient"].as_f64().unwrap();
                let forces: Vec<Vector3<f64>> = if pts.is_empty() {
                    vec![f]
                } else {
                    pts.iter().map(|(_, f)| *f).collect()
                };
                for fk in forces {
                    let fnn = n.dot(&fk);
                    let ft = (fk - n * fnn).norm();
                    assert!(fnn >= -1e-6, "{cname}: pulling force {fnn}");
                    assert!(
                        ft <= mu * fnn + 1e-6 * mg,
                        "{cname}: outside the friction cone: |ft| = {ft}, mu fn = {}",
                        mu * fnn
                    );
                }
            }
            // Wrenches at their world points.
            if pts.is_empty() {
                total_f += f;
                total_m += p.cross(&f) + tq;
                wrenches
                    .push(ExternalWrench::from_world_point(&model, &data, link, p, f, tq).unwrap());
            } else {
                let mut sf = Vector3::zeros();
                let mut sm = Vector3::zeros();
                for (pk, fk) in &pts {
                    total_f += fk;
                    total_m += pk.cross(fk);
                    sf += fk;
                    sm += (pk - p).cross(fk);
                    wrenches.push(
                        ExternalWrench::from_world_point(
                            &model,
                            &data,
                            link,
                            *pk,
                            *fk,
                            Vector3::zeros(),
                        )
                        .unwrap(),
                    );
                }
                assert!(
                    (sf - f).norm() < 1e-9 * mg && (sm - tq).norm() < 1e-9 * mg,
                    "{cname}: resultant"
                );
            }
        }
        // Static equilibrium (6), recomputed from scratch.
        if model.is_free_flyer() {
            assert!(
                total_f.norm() <= 1e-6 * mg,
                "{rname}: force residual {total_f:?} (mg = {mg})"
            );
            assert!(
                total_m.norm() <= 1e-6 * mg,
                "{rname}: moment residual {total_m:?}"
            );
        }
        // Torque limits (3) by inverse statics.
        let tau = model.static_torques(&mut data, &wrenches).unwrap().to_vec();
        let b = model.base_nv();
        let torque_limits = rt
            .get("torque_limits")
            .and_then(|v| v.as_bool())
            .unwrap_or(true);
        if torque_limits {
            for (j, info) in model.joints().iter().enumerate() {
                assert!(
                    tau[b + j].abs() <= info.effort * (1.0 + 1e-6) + 1e-6,
                    "{rname}: joint {} torque {} over its effort limit {}",
                    info.name,
                    tau[b + j],
                    info.effort
                );
            }
        }
        // Collisions: self (4) on the pairs separated at the initial posture (base
        // placement does not matter for them), environment (5) for the planes.
        let cm = CollisionModel::build(
            &model,
            CollisionOptions {
                skip_unusable_meshes: true,
                ..CollisionOptions::default()
            },
        )
        .unwrap();
        if let Some(eps) = rt.get("self_collision").map(tf) {
            let mut x0 = match rt.get("initial_posture").and_then(|p| p.as_str()) {
                Some(n) => model.reference_posture(n).unwrap().to_vec(),
                None => model
                    .reference_posture("half_sitting")
                    .map(<[f64]>::to_vec)
                    .unwrap_or_else(|| model.neutral_configuration()),
            };
            if let Some(js) = rt.get("initial_joints").and_then(|v| v.as_table()) {
                for (k, v) in js {
                    x0[model.base_repr() + model.joint_index(k).unwrap()] = tf(v);
                }
            }
            let mut d0 = Data::new(&model);
            model.forward_kinematics(&mut d0, &x0).unwrap();
            let mut checked = 0;
            for &(a, c) in cm.self_collision_pairs() {
                if cm.distance(&model, &d0, a, c).unwrap().distance < eps {
                    continue;
                }
                let d = cm.distance(&model, &data, a, c).unwrap().distance;
                assert!(
                    d >= eps - 1e-6,
                    "{rname}: self-collision {a}-{c} distance {d} < {eps}"
                );
                checked += 1;
            }
            assert!(checked > 0, "{rname}: no self-collision pair checked");
        }
        for o in &objects {
            let Some(eps) = o.get("collision").map(tf) else {
                continue;
            };
            let ignore: Vec<usize> = o
                .get("ignore_links")
                .and_then(|v| v.as_array().cloned())
                .unwrap_or_default()
                .iter()
                .filter_map(|l| model.link_index(l.as_str().unwrap()).ok())
                .collect();
            let oname = o["name"].as_str().unwrap();
            let contact_nodes: Vec<usize> = contacts_s
                .iter()
                .filter(|c| c.get("surface").and_then(|s| s.as_str()) == Some(oname))
                .map(|c| model.links()[model.link_index(c["link"].as_str().unwrap()).unwrap()].node)
                .collect();
            for s in cm.shapes() {
                if ignore.contains(&s.link) || contact_nodes.contains(&model.links()[s.link].node) {
                    continue;
                }
                let (r, t) = model.link_placement(&data, s.link);
                let d = match o["type"].as_str().unwrap() {
                    "plane" => {
                        let pl = plane_of(o);
                        match &s.shape {
                            ConvexShape::Sphere { center, radius } => {
                                (t + r * center - pl.o).dot(&pl.n) - radius
                            }
                            ConvexShape::Capsule { a, b, radius } => {
                                ((t + r * a - pl.o).dot(&pl.n)).min((t + r * b - pl.o).dot(&pl.n))
                                    - radius
                            }
                            _ => continue,
                        }
                    }
                    _ => {
                        let he = o["half_extents"].as_array().unwrap();
                        let w = postura_robot::WorldShape {
                            shape: ConvexShape::Box {
                                half_extents: Vector3::new(tf(&he[0]), tf(&he[1]), tf(&he[2])),
                            },
                            rotation: Matrix3::identity(),
                            translation: tv3(&o["center"]),
                        };
                        postura_robot::shape_distance(
                            &s.shape,
                            &r,
                            &t,
                            &w.shape,
                            &w.rotation,
                            &w.translation,
                        )
                        .unwrap()
                        .distance
                    }
                };
                assert!(
                    d >= eps - 1e-6,
                    "{rname}: link {} at distance {d} from {oname} (< {eps})",
                    model.links()[s.link].name
                );
            }
        }
    }
    let v = result["max_constraint_violation"].as_f64().unwrap();
    assert!(v < 1e-6, "max violation {v}");
}

fn solve_example(name: &str, root: &Path) -> (toml::Value, Value) {
    let path = examples_dir().join(name);
    let text = std::fs::read_to_string(&path).unwrap();
    let scenario: toml::Value = toml::from_str(&text).unwrap();
    let opts = ScenarioOptions {
        robots_root: Some(root.to_path_buf()),
    };
    let spec = load_scenario(&path, &opts).unwrap_or_else(|e| panic!("{e}"));
    let mut problem = spec.build().unwrap_or_else(|e| panic!("{name}: {e}"));
    let sol = problem.solve();
    eprintln!(
        "{name}: {} in {} iterations, {:.1} ms",
        sol.status,
        sol.iterations,
        sol.solve_time_s * 1e3
    );
    (scenario, sol.to_json())
}

fn builtin_root() -> PathBuf {
    robots_root().unwrap_or_else(examples_dir)
}

#[test]
fn humanoid_wall_solves_and_checks() {
    let root = builtin_root();
    let (s, r) = solve_example("humanoid_wall.toml", &root);
    check_result(&s, &r, &root);
    // The hand pushes on the wall (unilateral) and the feet carry the weight.
    assert!(r["contacts"][2]["force_world"][1].as_f64().unwrap() >= -1e-9);
}

#[test]
fn humanoid_two_hands_solves_and_checks() {
    let root = builtin_root();
    let (s, r) = solve_example("humanoid_two_hands.toml", &root);
    check_result(&s, &r, &root);
}

#[test]
fn shared_robot_examples_solve_and_check() {
    let Some(root) = robots_root() else {
        return;
    };
    for name in [
        "talos_four_contacts.toml",
        "talos_table.toml",
        "g1_standing.toml",
    ] {
        let (s, r) = solve_example(name, &root);
        check_result(&s, &r, &root);
    }
}

#[test]
fn every_example_is_covered() {
    let mut names: Vec<String> = std::fs::read_dir(examples_dir())
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".toml"))
        .collect();
    names.sort();
    let covered = [
        "g1_standing.toml",
        "humanoid_two_hands.toml",
        "humanoid_wall.toml",
        "infeasible_two_walls.toml",
        "talos_four_contacts.toml",
        "talos_table.toml",
    ];
    assert_eq!(names, covered, "a new example needs a test");
}

#[test]
fn infeasible_example_fails_with_a_clear_status() {
    let root = builtin_root();
    let (_, r) = solve_example("infeasible_two_walls.toml", &root);
    assert_ne!(r["status"], "converged");
    let msg = r["message"].as_str().unwrap();
    assert!(!msg.is_empty());
    assert!(r["max_constraint_violation"].as_f64().unwrap() > 1e-3);
}

#[test]
fn default_scenario_is_the_wall_example() {
    let text = std::fs::read_to_string(examples_dir().join("humanoid_wall.toml")).unwrap();
    assert_eq!(text, postura_posture::DEFAULT_SCENARIO);
}
