//! The picture of a scene: the three views rasterized (robots, objects, surfaces,
//! friction cones), then the marks drawn over them (force arrows with their values in
//! newtons, contact soles, centre of mass and its ground projection, support polygon),
//! captions, a title and a legend.

use crate::error::RenderError;
use crate::mesh::{self, Tri};
use crate::raster::{Canvas, Clip};
use crate::scene::Scene;
use crate::view::{panels, Bounds, Panel};
use nalgebra::Vector3;
use plotters::prelude::*;

/// The picture's size and title.
#[derive(Debug, Clone)]
pub struct RenderOptions {
    /// Width (pixels).
    pub width: u32,
    /// Height (pixels).
    pub height: u32,
    /// Text before the scene's own title line (e.g. the result file's name).
    pub caption: Option<String>,
    /// The name of the shapes drawn for the robots, for the legend.
    pub shapes_label: String,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            width: 1600,
            height: 900,
            caption: None,
            shapes_label: "capsules".into(),
        }
    }
}

/// Colours of the picture. The test of the renderer tells robot and arrow pixels by
/// them, so they stay apart from each other and from the rest.
pub mod colors {
    /// Robot shapes (lit; shading scales it down).
    pub const ROBOT: [u8; 3] = [232, 128, 36];
    /// Environment solids.
    pub const OBJECT: [u8; 3] = [150, 150, 150];
    /// Surfaces (planes), translucent.
    pub const SURFACE: [u8; 3] = [110, 130, 170];
    /// Friction cones, translucent.
    pub const CONE: [u8; 3] = [0, 185, 215];
    /// Force arrows.
    pub const FORCE: [u8; 3] = [0, 150, 60];
    /// Centre of mass.
    pub const COM: [u8; 3] = [200, 0, 200];
    /// Support polygon.
    pub const SUPPORT: [u8; 3] = [30, 80, 220];
    /// Background.
    pub const BACKGROUND: [u8; 3] = [252, 252, 252];
}

const TITLE_H: usize = 44;
const LEGEND_H: usize = 100;
const SURFACE_ALPHA: f32 = 0.25;
const CONE_ALPHA: f32 = 0.35;

/// A rendered picture: RGB pixels, and the panels that say where world points land.
pub struct Rendering {
    /// Width (pixels).
    pub width: u32,
    /// Height (pixels).
    pub height: u32,
    /// Row-major RGB bytes.
    pub rgb: Vec<u8>,
    /// The front, side and top panels.
    pub panels: [Panel; 3],
    /// Metres of arrow per newton.
    pub force_scale: f64,
    /// Notices from building the scene.
    pub warnings: Vec<String>,
}

impl Rendering {
    /// Writes the picture as a PNG file.
    pub fn write_png(&self, path: &std::path::Path) -> Result<(), RenderError> {
        image::save_buffer_with_format(
            path,
            &self.rgb,
            self.width,
            self.height,
            image::ColorType::Rgb8,
            image::ImageFormat::Png,
        )
        .map_err(|e| RenderError::Image(format!("cannot write {}: {e}", path.display())))
    }
}

/// What the scene's extent is measured on: robots and contacts, then the solids and
/// bounded planes near them (within half the robots' extent, at least 0.3 m), so that a
/// large object (a dome under the feet, a long wall) does not shrink the robots to a dot;
/// with no robot, every object.
fn core_bounds(scene: &Scene) -> Bounds {
    let mut b = Bounds::empty();
    for r in &scene.robots {
        r.triangles.iter().flatten().for_each(|p| b.add(p));
        b.add(&r.com);
    }
    for c in &scene.contacts {
        b.add(&c.point);
    }
    let near = if b.is_empty() {
        None
    } else {
        let m = 0.5 * b.extent() + 0.3;
        Some((b.min.add_scalar(-m), b.max.add_scalar(m)))
    };
    let add = |b: &mut Bounds, p: &Vector3<f64>| match near {
        Some((lo, hi)) if (0..3).any(|k| p[k] < lo[k] || p[k] > hi[k]) => {}
        _ => b.add(p),
    };
    for (_, t) in &scene.solids {
        t.iter().flatten().for_each(|p| add(&mut b, p));
    }
    for p in &scene.planes {
        if let Some([a, c]) = p.half_extents {
            for q in mesh::rectangle_corners(&p.origin, &p.axes.0, &p.axes.1, a, c) {
                add(&mut b, &q);
            }
        }
    }
    if b.is_empty() {
        b.add(&Vector3::zeros());
    }
    b
}

/// The triangles of every plane: bounded ones as they are, unbounded ones as the patch
/// under the scene (its bounds projected on the plane, with a margin).
fn plane_patches(scene: &Scene, bounds: &Bounds) -> Vec<(Vec<Vector3<f64>>, [Tri; 2])> {
    let margin = 0.15 * bounds.extent() + 0.1;
    scene
        .planes
        .iter()
        .map(|p| {
            let (u, v) = p.axes;
            let (c, a, b) = match p.half_extents {
                Some([a, b]) => (p.origin, a, b),
                None => {
                    let m = bounds.center();
                    let c = m - p.normal * (m - p.origin).dot(&p.normal);
                    let (mut a, mut b) = (0.0f64, 0.0f64);
                    for q in bounds.corners() {
                        a = a.max((q - c).dot(&u).abs());
                        b = b.max((q - c).dot(&v).abs());
                    }
                    (c, a + margin, b + margin)
                }
            };
            let corners = mesh::rectangle_corners(&c, &u, &v, a, b).to_vec();
            (corners, mesh::rectangle(&c, &u, &v, a, b))
        })
        .collect()
}

/// Newtons drawn per metre of arrow: the largest force is a third of the scene's size.
fn force_scale(scene: &Scene, extent: f64) -> f64 {
    let fmax = scene
        .contacts
        .iter()
        .map(|c| c.force.norm())
        .fold(0.0, f64::max);
    if fmax > 1e-9 {
        0.33 * extent / fmax
    } else {
        0.0
    }
}

/// The friction cones' height: a tenth of the scene.
fn cone_height(extent: f64) -> f64 {
    0.1 * extent
}

/// Draws a scene.
pub fn render(scene: &Scene, options: &RenderOptions) -> Result<Rendering, RenderError> {
    let (w, h) = (options.width as usize, options.height as usize);
    if w < 300 || h < 300 {
        return Err(RenderError::Image(format!(
            "picture too small: {w}×{h} (at least 300×300)"
        )));
    }
    let core = core_bounds(scene);
    let extent = core.extent().max(0.2);
    let fscale = force_scale(scene, extent);
    let hc = cone_height(extent);
    let mut bounds = core;
    for c in &scene.contacts {
        bounds.add(&(c.point + c.force * fscale));
        if let Some(n) = c.normal {
            let mu = c.friction.unwrap_or(0.0);
            bounds.add(&(c.point + n * hc * (1.0 + mu)));
        }
    }
    let panels = panels(w, h, TITLE_H, LEGEND_H, &bounds);
    let patches = plane_patches(scene, &bounds);
    let mut canvas = Canvas::new(w, h, colors::BACKGROUND);
    for p in &panels {
        rasterize(&mut canvas, p, scene, &patches, hc);
    }
    let mut rgb = std::mem::take(&mut canvas.rgb);
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (options.width, options.height))
            .into_drawing_area();
        let text = crate::font::ensure_font();
        for p in &panels {
            crate::marks::draw_marks(&root, p, scene, &patches, fscale, hc, text)?;
        }
        crate::marks::draw_frame(&root, &panels, scene, options, fscale, text)?;
        root.present()
            .map_err(|e| RenderError::Image(format!("drawing failed: {e}")))?;
    }
    Ok(Rendering {
        width: options.width,
        height: options.height,
        rgb,
        panels,
        force_scale: fscale,
        warnings: scene.warnings.clone(),
    })
}

/// Flat shading: the colour scaled by how much the face turns to a light beside the
/// viewer.
fn shade(color: [u8; 3], t: &Tri, panel: &Panel) -> [u8; 3] {
    let (r, u, toward) = panel.view.axes();
    let light = (toward + 0.6 * u + 0.35 * r).normalize();
    let n = (t[1] - t[0]).cross(&(t[2] - t[0]));
    let k = match n.try_normalize(1e-18) {
        Some(n) => 0.38 + 0.62 * n.dot(&light).abs(),
        None => 1.0,
    };
    color.map(|c| (c as f64 * k).round().min(255.0) as u8)
}

fn rasterize(
    canvas: &mut Canvas,
    panel: &Panel,
    scene: &Scene,
    patches: &[(Vec<Vector3<f64>>, [Tri; 2])],
    cone_h: f64,
) {
    let clip = Clip {
        x0: panel.x0,
        y0: panel.y0,
        x1: (panel.x0 + panel.width).min(canvas.width),
        y1: (panel.y0 + panel.height).min(canvas.height),
    };
    let project = |t: &Tri| t.map(|p| panel.project(&p));
    for r in &scene.robots {
        for t in &r.triangles {
            canvas.triangle(clip, &project(t), shade(colors::ROBOT, t, panel), None);
        }
    }
    for (_, tris) in &scene.solids {
        for t in tris {
            canvas.triangle(clip, &project(t), shade(colors::OBJECT, t, panel), None);
        }
    }
    // Translucent surfaces and cones, far to near. A surface is filled only where its
    // front (the side its normal points to) faces the viewer: seen from behind or edge-on
    // it is only outlined, so that a wall between the viewer and the robot hides nothing.
    let (_, _, toward) = panel.view.axes();
    let mut glass: Vec<(f64, Tri, [u8; 3], f32)> = Vec::new();
    for ((_, tris), plane) in patches.iter().zip(&scene.planes) {
        if plane.normal.dot(&toward) > 0.05 {
            for t in tris {
                glass.push((0.0, *t, colors::SURFACE, SURFACE_ALPHA));
            }
        }
    }
    for c in &scene.contacts {
        if let (Some(n), Some(mu)) = (c.normal, c.friction) {
            if mu > 0.0 {
                for t in mesh::cone(&c.point, &n, mu, cone_h).0 {
                    glass.push((0.0, t, colors::CONE, CONE_ALPHA));
                }
            }
        }
    }
    for g in &mut glass {
        g.0 = g.1.iter().map(|p| panel.project(p).2).sum::<f64>() / 3.0;
    }
    glass.sort_by(|a, b| a.0.total_cmp(&b.0));
    for (_, t, color, alpha) in &glass {
        canvas.triangle(clip, &project(t), *color, Some(*alpha));
    }
}
