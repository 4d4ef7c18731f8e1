//! A small depth-buffered triangle rasterizer: opaque triangles flat-shaded with a depth
//! test, then translucent ones blended back to front over them.

/// An RGB image with a depth per pixel (larger is nearer the viewer).
pub struct Canvas {
    /// Width (pixels).
    pub width: usize,
    /// Height (pixels).
    pub height: usize,
    /// Row-major RGB bytes.
    pub rgb: Vec<u8>,
    depth: Vec<f32>,
}

/// A triangle projected on the image: pixel x, pixel y (down) and depth per vertex.
pub type ScreenTri = [(f64, f64, f64); 3];

/// A pixel rectangle `[x0, x1) × [y0, y1)` the drawing is clipped to.
#[derive(Debug, Clone, Copy)]
pub struct Clip {
    /// Left.
    pub x0: usize,
    /// Top.
    pub y0: usize,
    /// Right (excluded).
    pub x1: usize,
    /// Bottom (excluded).
    pub y1: usize,
}

impl Canvas {
    /// A canvas filled with `background`, every depth at −∞.
    pub fn new(width: usize, height: usize, background: [u8; 3]) -> Canvas {
        let mut rgb = Vec::with_capacity(width * height * 3);
        for _ in 0..width * height {
            rgb.extend_from_slice(&background);
        }
        Canvas {
            width,
            height,
            rgb,
            depth: vec![f32::NEG_INFINITY; width * height],
        }
    }

    /// Fills a triangle inside `clip`: where it is nearer than what is drawn, writes
    /// `color` and its depth (`alpha` = None), or blends `color` with weight `alpha`
    /// without writing the depth (translucent).
    pub fn triangle(&mut self, clip: Clip, t: &ScreenTri, color: [u8; 3], alpha: Option<f32>) {
        let edge = |a: (f64, f64, f64), b: (f64, f64, f64), x: f64, y: f64| {
            (b.0 - a.0) * (y - a.1) - (b.1 - a.1) * (x - a.0)
        };
        let area = edge(t[0], t[1], t[2].0, t[2].1);
        if area.is_nan() || area.abs() <= 1e-9 {
            return;
        }
        let fx = |f: fn(f64, f64) -> f64| f(f(t[0].0, t[1].0), t[2].0);
        let fy = |f: fn(f64, f64) -> f64| f(f(t[0].1, t[1].1), t[2].1);
        let xa = fx(f64::min).floor().max(clip.x0 as f64) as usize;
        let xb = (fx(f64::max).ceil().min(clip.x1 as f64)).max(0.0) as usize;
        let ya = fy(f64::min).floor().max(clip.y0 as f64) as usize;
        let yb = (fy(f64::max).ceil().min(clip.y1 as f64)).max(0.0) as usize;
        for y in ya..yb {
            let py = y as f64 + 0.5;
            for x in xa..xb {
                let px = x as f64 + 0.5;
                let w0 = edge(t[1], t[2], px, py) / area;
                let w1 = edge(t[2], t[0], px, py) / area;
                let w2 = 1.0 - w0 - w1;
                if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
                    continue;
                }
                let z = (w0 * t[0].2 + w1 * t[1].2 + w2 * t[2].2) as f32;
                let i = y * self.width + x;
                if z <= self.depth[i] {
                    continue;
                }
                let px = &mut self.rgb[3 * i..3 * i + 3];
                match alpha {
                    None => {
                        px.copy_from_slice(&color);
                        self.depth[i] = z;
                    }
                    Some(a) => {
                        for k in 0..3 {
                            px[k] = (px[k] as f32 * (1.0 - a) + color[k] as f32 * a).round() as u8;
                        }
                    }
                }
            }
        }
    }
}
