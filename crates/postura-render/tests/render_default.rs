//! The picture of the default scenario's result: it decodes as a 1600×900 PNG, the robot
//! covers a plausible part of each view, and a force arrow is drawn where each contact
//! projects in each view.

use postura_posture::{parse_scenario, ScenarioOptions, DEFAULT_SCENARIO};
use postura_render::{colors, render_result, result_at_iterate, RenderOptions, SceneOptions};

/// A robot pixel: the robot's orange at any shading (its channel ratios).
fn is_robot(p: &[u8]) -> bool {
    let (r, g, b) = (p[0] as f32, p[1] as f32, p[2] as f32);
    let (cr, cg, cb) = (
        colors::ROBOT[0] as f32,
        colors::ROBOT[1] as f32,
        colors::ROBOT[2] as f32,
    );
    r >= 0.3 * cr && (g / r - cg / cr).abs() < 0.08 && (b / r - cb / cr).abs() < 0.08
}

/// A force-arrow pixel: the arrows' green.
fn is_force(p: &[u8]) -> bool {
    let c = colors::FORCE;
    p.iter()
        .zip(c)
        .all(|(a, b)| (*a as i32 - b as i32).abs() <= 12)
}

#[test]
fn default_result_renders_robot_and_force_arrows_in_each_view() {
    let spec = parse_scenario(DEFAULT_SCENARIO, "default", &ScenarioOptions::default())
        .expect("default scenario");
    let mut problem = spec.build().expect("build");
    let solution = problem.solve();
    assert!(solution.status.is_converged(), "{}", solution.summary());
    let result = solution.to_json();
    assert!(result["environment"]
        .as_array()
        .is_some_and(|e| e.len() == 2));
    let picture = render_result(&result, &SceneOptions::default(), &RenderOptions::default())
        .expect("render");
    let dir = std::env::temp_dir().join(format!("postura-render-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("default.png");
    picture.write_png(&path).expect("write png");
    if let Some(keep) = std::env::var_os("POSTURA_KEEP_RENDER") {
        std::fs::copy(&path, &keep).expect("copy the picture");
    }
    let img = image::open(&path).expect("the PNG decodes").to_rgb8();
    assert_eq!(img.dimensions(), (1600, 900));
    let contacts = result["contacts"].as_array().unwrap();
    assert_eq!(contacts.len(), 3);
    for panel in &picture.panels {
        let mut robot = 0usize;
        for y in panel.y0..panel.y0 + panel.height {
            for x in panel.x0..panel.x0 + panel.width {
                robot += is_robot(&img.get_pixel(x as u32, y as u32).0) as usize;
            }
        }
        let fraction = robot as f64 / (panel.width * panel.height) as f64;
        assert!(
            (0.01..0.6).contains(&fraction),
            "{:?}: robot pixels cover {:.2}% of the panel",
            panel.view,
            100.0 * fraction
        );
        for c in contacts {
            let p: Vec<f64> = c["point_world"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect();
            let (px, py, _) = panel.project(&nalgebra::Vector3::new(p[0], p[1], p[2]));
            assert!(
                panel.contains(px, py),
                "{:?}: contact {} off the panel",
                panel.view,
                c["name"]
            );
            let mut green = 0;
            for y in (py as i64 - 12)..=(py as i64 + 12) {
                for x in (px as i64 - 12)..=(px as i64 + 12) {
                    green += is_force(&img.get_pixel(x as u32, y as u32).0) as usize;
                }
            }
            assert!(
                green >= 6,
                "{:?}: no force arrow at contact {} ({px:.0}, {py:.0}): {green} pixels",
                panel.view,
                c["name"]
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Pixels of a picture matching `pred`.
fn count(picture: &postura_render::Rendering, pred: fn(&[u8]) -> bool, name: &str) -> usize {
    let dir = std::env::temp_dir().join(format!("postura-render-trace-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    picture.write_png(&path).expect("write png");
    let img = image::open(&path).expect("the PNG decodes").to_rgb8();
    img.pixels().filter(|p| pred(&p.0)).count()
}

#[test]
fn a_traced_result_renders_at_each_iterate() {
    let mut spec = parse_scenario(DEFAULT_SCENARIO, "default", &ScenarioOptions::default())
        .expect("default scenario");
    for s in spec.settings.attempts_mut() {
        s.record_iterates = true;
    }
    let solution = spec.build().expect("build").solve();
    assert!(solution.status.is_converged(), "{}", solution.summary());
    let result = solution.to_json();
    let n = result["trace"].as_array().unwrap().len();
    assert!(n > 2);
    let draw = |k: usize| {
        let posed = result_at_iterate(&result, k).expect("an iterate of the trace");
        let picture = render_result(&posed, &SceneOptions::default(), &RenderOptions::default())
            .expect("render");
        (posed, picture)
    };
    // The start: the robots as the trace has them, no contacts (they are the solution's).
    let (start, first) = draw(0);
    assert_eq!(
        start["robots"][0]["joints"],
        result["trace"][0]["robots"][0]["joints"]
    );
    assert_ne!(start["robots"][0]["joints"], result["robots"][0]["joints"]);
    assert!(start["contacts"].as_array().unwrap().is_empty());
    assert!(count(&first, is_robot, "first.png") > 10_000);
    assert_eq!(
        count(&first, is_force, "first.png"),
        0,
        "no force arrows at the start"
    );
    // The last iterate is the solution, with its forces.
    let (end, last) = draw(n - 1);
    assert_eq!(end["robots"], result["robots"]);
    assert!(count(&last, is_force, "last.png") > 100);
    // Past the end, or without a trace: an error naming the trace.
    let e = result_at_iterate(&result, n).unwrap_err().to_string();
    assert!(e.contains("trace") && e.contains(&n.to_string()), "{e}");
    let mut plain = result.clone();
    plain.as_object_mut().unwrap().remove("trace");
    let e = result_at_iterate(&plain, 0).unwrap_err().to_string();
    assert!(e.contains("--trace"), "{e}");
}
