//! The marks drawn over the rasterized views (force arrows and their values, soles,
//! cone rims, centre of mass, support polygon, surface outlines), the captions, the
//! title and the legend.

use crate::draw::{colors, RenderOptions};
use crate::error::RenderError;
use crate::mesh::{self, Tri};
use crate::scene::Scene;
use crate::view::{Panel, View};
use nalgebra::Vector3;
use plotters::coord::Shift;
use plotters::prelude::*;

type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;

fn rgb(c: [u8; 3]) -> RGBColor {
    RGBColor(c[0], c[1], c[2])
}

fn fail<E: std::fmt::Debug>(e: E) -> RenderError {
    RenderError::Image(format!("drawing failed: {e:?}"))
}

fn text(
    area: &Area<'_>,
    s: &str,
    at: (i32, i32),
    size: u32,
    color: RGBColor,
    on: bool,
) -> Result<(), RenderError> {
    if !on {
        return Ok(());
    }
    area.draw(&Text::new(
        s.to_string(),
        at,
        ("sans-serif", size).into_font().color(&color),
    ))
    .map_err(fail)
}

fn line(
    area: &Area<'_>,
    pts: Vec<(i32, i32)>,
    color: RGBColor,
    width: u32,
) -> Result<(), RenderError> {
    area.draw(&PathElement::new(pts, color.stroke_width(width)))
        .map_err(fail)
}

/// A dashed segment of `dash` pixels on, `dash` off.
fn dashed(
    area: &Area<'_>,
    a: (i32, i32),
    b: (i32, i32),
    color: RGBColor,
    dash: f64,
) -> Result<(), RenderError> {
    let (dx, dy) = ((b.0 - a.0) as f64, (b.1 - a.1) as f64);
    let len = dx.hypot(dy);
    let n = (len / dash).ceil() as usize;
    for k in (0..n).step_by(2) {
        let t0 = k as f64 / n as f64;
        let t1 = ((k + 1) as f64 / n as f64).min(1.0);
        let p = |t: f64| {
            (
                (a.0 as f64 + dx * t).round() as i32,
                (a.1 as f64 + dy * t).round() as i32,
            )
        };
        line(area, vec![p(t0), p(t1)], color, 2)?;
    }
    Ok(())
}

/// An arrow from `a` to `b` (panel pixels); one shorter than a few pixels points at or
/// away from the viewer and is drawn as ⊙ (towards) or ⊗ (away). Returns where its
/// label goes.
fn arrow(
    area: &Area<'_>,
    a: (f64, f64),
    b: (f64, f64),
    toward: bool,
    color: RGBColor,
    width: u32,
) -> Result<(i32, i32), RenderError> {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let len = dx.hypot(dy);
    let ai = (a.0.round() as i32, a.1.round() as i32);
    if len < 6.0 {
        let style = color.stroke_width(2);
        area.draw(&Circle::new(ai, 8, style)).map_err(fail)?;
        if toward {
            area.draw(&Circle::new(ai, 3, color.filled()))
                .map_err(fail)?;
        } else {
            line(
                area,
                vec![(ai.0 - 5, ai.1 - 5), (ai.0 + 5, ai.1 + 5)],
                color,
                2,
            )?;
            line(
                area,
                vec![(ai.0 - 5, ai.1 + 5), (ai.0 + 5, ai.1 - 5)],
                color,
                2,
            )?;
        }
        return Ok((ai.0 + 10, ai.1 - 18));
    }
    let (ux, uy) = (dx / len, dy / len);
    let head = 14.0f64.min(0.5 * len);
    let base = (b.0 - ux * head, b.1 - uy * head);
    let bi = (b.0.round() as i32, b.1.round() as i32);
    line(
        area,
        vec![ai, (base.0.round() as i32, base.1.round() as i32)],
        color,
        width,
    )?;
    let side = |s: f64| {
        (
            (base.0 - uy * 6.0 * s).round() as i32,
            (base.1 + ux * 6.0 * s).round() as i32,
        )
    };
    area.draw(&Polygon::new(
        vec![bi, side(1.0), side(-1.0)],
        color.filled(),
    ))
    .map_err(fail)?;
    Ok((
        (b.0 + ux * 8.0 - 16.0).round() as i32,
        (b.1 + uy * 8.0 - 8.0).round() as i32,
    ))
}

/// The marks of one panel.
pub(crate) fn draw_marks(
    root: &Area<'_>,
    panel: &Panel,
    scene: &Scene,
    patches: &[(Vec<Vector3<f64>>, [Tri; 2])],
    fscale: f64,
    cone_h: f64,
    on: bool,
) -> Result<(), RenderError> {
    let area = root.clone().shrink(
        (panel.x0 as i32, panel.y0 as i32),
        (panel.width as u32, panel.height as u32),
    );
    let p = |x: &Vector3<f64>| panel.local(x);
    // Surface outlines.
    for (corners, _) in patches {
        let mut pts: Vec<(i32, i32)> = corners.iter().map(p).collect();
        pts.push(pts[0]);
        line(&area, pts, RGBColor(90, 105, 140), 1)?;
    }
    // Support polygon, on the ground.
    let support = scene.support_polygon();
    if support.len() >= 3 {
        let pts: Vec<(i32, i32)> = support.iter().map(p).collect();
        area.draw(&Polygon::new(
            pts.clone(),
            rgb(colors::SUPPORT).mix(0.18).filled(),
        ))
        .map_err(fail)?;
        let mut closed = pts;
        closed.push(closed[0]);
        line(&area, closed, rgb(colors::SUPPORT), 2)?;
    }
    // Soles and cone rims.
    for c in &scene.contacts {
        if c.corners.len() > 1 {
            let mut pts: Vec<(i32, i32)> = c.corners.iter().map(|(x, _)| p(x)).collect();
            pts.push(pts[0]);
            line(&area, pts, RGBColor(40, 40, 40), 1)?;
        }
        if let (Some(n), Some(mu)) = (c.normal, c.friction) {
            if mu > 0.0 {
                let rim: Vec<(i32, i32)> = mesh::cone(&c.point, &n, mu, cone_h)
                    .1
                    .iter()
                    .map(p)
                    .collect();
                line(&area, rim, RGBColor(0, 120, 150), 1)?;
            }
        }
    }
    draw_com(&area, panel, scene)?;
    draw_forces(&area, panel, scene, fscale, on)?;
    text(
        &area,
        panel.view.caption(),
        (10, 8),
        18,
        RGBColor(30, 30, 30),
        on,
    )
}

fn draw_com(area: &Area<'_>, panel: &Panel, scene: &Scene) -> Result<(), RenderError> {
    let up = scene.up();
    let h = scene.ground_height();
    let com_c = rgb(colors::COM);
    for r in &scene.robots {
        let proj = r.com - up * (r.com.dot(&up) - h);
        let (a, b) = (panel.local(&r.com), panel.local(&proj));
        if panel.view != View::Top {
            dashed(area, a, b, com_c, 6.0)?;
        }
        let s = 7;
        line(area, vec![(b.0 - s, b.1 - s), (b.0 + s, b.1 + s)], com_c, 3)?;
        line(area, vec![(b.0 - s, b.1 + s), (b.0 + s, b.1 - s)], com_c, 3)?;
        area.draw(&Circle::new(a, 7, com_c.filled()))
            .map_err(fail)?;
        area.draw(&Circle::new(a, 7, BLACK.stroke_width(1)))
            .map_err(fail)?;
    }
    Ok(())
}

fn draw_forces(
    area: &Area<'_>,
    panel: &Panel,
    scene: &Scene,
    fscale: f64,
    on: bool,
) -> Result<(), RenderError> {
    let (_, _, toward) = panel.view.axes();
    let fc = rgb(colors::FORCE);
    let local = |x: &Vector3<f64>| {
        let (a, b, _) = panel.project(x);
        (a - panel.x0 as f64, b - panel.y0 as f64)
    };
    for c in &scene.contacts {
        // Corner forces thin, the resultant at the contact frame origin thick.
        if c.corners.len() > 1 {
            for (q, f) in &c.corners {
                let (a, b) = (local(q), local(&(q + f * fscale)));
                if (b.0 - a.0).hypot(b.1 - a.1) >= 6.0 {
                    line(
                        area,
                        vec![(a.0 as i32, a.1 as i32), (b.0 as i32, b.1 as i32)],
                        fc,
                        1,
                    )?;
                }
            }
        }
        let (a, b) = (local(&c.point), local(&(c.point + c.force * fscale)));
        area.draw(&Circle::new(
            (a.0.round() as i32, a.1.round() as i32),
            3,
            BLACK.filled(),
        ))
        .map_err(fail)?;
        let at = arrow(area, a, b, c.force.dot(&toward) >= 0.0, fc, 3)?;
        let mut label = format!("{:.0} N", c.force.norm());
        if c.normal.is_none() && c.torque.norm() >= 0.05 {
            label.push_str(&format!(", {:.1} N·m", c.torque.norm()));
        }
        text(area, &label, at, 16, RGBColor(0, 100, 40), on)?;
    }
    Ok(())
}

/// A round value near `x` (1, 2 or 5 times a power of ten, at most `x`).
fn round_down(x: f64) -> f64 {
    if x.is_nan() || x <= 0.0 {
        return 0.0;
    }
    let p = 10f64.powf(x.log10().floor());
    [5.0, 2.0, 1.0]
        .into_iter()
        .map(|m| m * p)
        .find(|v| *v <= x)
        .unwrap_or(p)
}

/// Title, panel separators and the legend.
pub(crate) fn draw_frame(
    root: &Area<'_>,
    panels: &[Panel; 3],
    scene: &Scene,
    options: &RenderOptions,
    fscale: f64,
    on: bool,
) -> Result<(), RenderError> {
    let mut title = options
        .caption
        .clone()
        .map_or(String::new(), |c| format!("{c} — "));
    title.push_str(&scene.title);
    let names: Vec<String> = scene
        .robots
        .iter()
        .map(|r| format!("{} ({:.1} kg)", r.name, r.mass))
        .collect();
    if !names.is_empty() {
        title.push_str(&format!(" — {}", names.join(", ")));
    }
    text(root, &title, (12, 10), 22, BLACK, on)?;
    let grey = RGBColor(200, 200, 200);
    for p in &panels[1..] {
        line(
            root,
            vec![
                (p.x0 as i32, p.y0 as i32),
                (p.x0 as i32, (p.y0 + p.height) as i32),
            ],
            grey,
            1,
        )?;
    }
    let y = (panels[0].y0 + panels[0].height) as i32;
    line(root, vec![(0, y), (options.width as i32, y)], grey, 1)?;
    let ink = RGBColor(30, 30, 30);
    let swatch = |x: i32, y: i32, style: ShapeStyle| {
        root.draw(&Rectangle::new([(x, y), (x + 22, y + 14)], style))
            .map_err(fail)
    };
    let (x0, y1, y2) = (16, y + 18, y + 52);
    swatch(x0, y1, rgb(colors::ROBOT).filled())?;
    text(
        root,
        &format!("robot collision shapes ({})", options.shapes_label),
        (x0 + 30, y1 - 1),
        16,
        ink,
        on,
    )?;
    swatch(x0 + 360, y1, rgb(colors::OBJECT).filled())?;
    text(root, "objects", (x0 + 390, y1 - 1), 16, ink, on)?;
    swatch(x0 + 480, y1, rgb(colors::SURFACE).mix(0.5).filled())?;
    text(root, "surfaces (planes)", (x0 + 510, y1 - 1), 16, ink, on)?;
    swatch(x0 + 700, y1, rgb(colors::CONE).mix(0.6).filled())?;
    text(
        root,
        "friction cones (|f_t| ≤ μ f_n)",
        (x0 + 730, y1 - 1),
        16,
        ink,
        on,
    )?;
    root.draw(&Circle::new(
        (x0 + 1040, y1 + 7),
        7,
        rgb(colors::COM).filled(),
    ))
    .map_err(fail)?;
    text(
        root,
        "centre of mass,  × its ground projection",
        (x0 + 1056, y1 - 1),
        16,
        ink,
        on,
    )?;
    // Second row: forces with their scale, the support polygon, the length scale.
    let fc = rgb(colors::FORCE);
    let px_per_n = fscale * panels[0].scale;
    let mut xs = x0;
    if px_per_n > 0.0 {
        let n = round_down(140.0 / px_per_n);
        let len = (n * px_per_n).round() as i32;
        line(root, vec![(xs, y2 + 7), (xs + len - 10, y2 + 7)], fc, 3)?;
        root.draw(&Polygon::new(
            vec![
                (xs + len, y2 + 7),
                (xs + len - 12, y2 + 1),
                (xs + len - 12, y2 + 13),
            ],
            fc.filled(),
        ))
        .map_err(fail)?;
        xs += len + 10;
        text(root, &format!("{n} N: contact force on the robot (thin: sole corners; ⊙/⊗ towards/away from the viewer)"), (xs, y2 - 1), 16, ink, on)?;
    }
    let xp = x0 + 880;
    root.draw(&Rectangle::new(
        [(xp, y2), (xp + 22, y2 + 14)],
        rgb(colors::SUPPORT).stroke_width(2),
    ))
    .map_err(fail)?;
    text(
        root,
        "support polygon (contacts facing up)",
        (xp + 30, y2 - 1),
        16,
        ink,
        on,
    )?;
    let metres = round_down(120.0 / panels[0].scale);
    let len = (metres * panels[0].scale).round() as i32;
    let xm = x0 + 1230;
    line(
        root,
        vec![
            (xm, y2 + 12),
            (xm, y2 + 4),
            (xm, y2 + 8),
            (xm + len, y2 + 8),
            (xm + len, y2 + 4),
            (xm + len, y2 + 12),
        ],
        ink,
        2,
    )?;
    text(
        root,
        &format!("{metres} m"),
        (xm + len + 8, y2 - 1),
        16,
        ink,
        on,
    )
}
