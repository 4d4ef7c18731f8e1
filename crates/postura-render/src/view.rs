//! The three orthographic views and the picture's layout: one scale (pixels per metre)
//! for all views, each centred on the scene.

use nalgebra::Vector3;

/// An orthographic view direction.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum View {
    /// From the front (+x), looking along −x: y to the right, z up.
    Front,
    /// From the right side (−y), looking along +y: x to the right, z up.
    Side,
    /// From above (+z), looking down: −y to the right, x up.
    Top,
}

impl View {
    /// The three views, left to right in the picture.
    pub const ALL: [View; 3] = [View::Front, View::Side, View::Top];

    /// The screen's right and up directions and the direction towards the viewer (world).
    pub fn axes(self) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
        match self {
            View::Front => (Vector3::y(), Vector3::z(), Vector3::x()),
            View::Side => (Vector3::x(), Vector3::z(), -Vector3::y()),
            View::Top => (-Vector3::y(), Vector3::x(), Vector3::z()),
        }
    }

    /// The caption of the view's panel.
    pub fn caption(self) -> &'static str {
        match self {
            View::Front => "front (from +x: y right, z up)",
            View::Side => "side (from −y: x right, z up)",
            View::Top => "top (from +z: −y right, x up)",
        }
    }
}

/// One view's panel of the picture.
#[derive(Debug, Clone, Copy)]
pub struct Panel {
    /// The view.
    pub view: View,
    /// Left edge (pixels).
    pub x0: usize,
    /// Top edge (pixels).
    pub y0: usize,
    /// Width (pixels).
    pub width: usize,
    /// Height (pixels).
    pub height: usize,
    /// World point drawn at the panel's centre.
    pub center: Vector3<f64>,
    /// Pixels per metre.
    pub scale: f64,
}

impl Panel {
    /// Pixel coordinates in the whole picture (x right, y down) and depth (larger is
    /// nearer the viewer) of a world point.
    pub fn project(&self, p: &Vector3<f64>) -> (f64, f64, f64) {
        let (r, u, t) = self.view.axes();
        let d = p - self.center;
        (
            self.x0 as f64 + 0.5 * self.width as f64 + self.scale * d.dot(&r),
            self.y0 as f64 + 0.5 * self.height as f64 - self.scale * d.dot(&u),
            d.dot(&t),
        )
    }

    /// Pixel coordinates relative to the panel's corner (for drawing inside it).
    pub fn local(&self, p: &Vector3<f64>) -> (i32, i32) {
        let (x, y, _) = self.project(p);
        (
            (x - self.x0 as f64).round() as i32,
            (y - self.y0 as f64).round() as i32,
        )
    }

    /// Whether a picture pixel lies in the panel.
    pub fn contains(&self, x: f64, y: f64) -> bool {
        x >= self.x0 as f64
            && y >= self.y0 as f64
            && x < (self.x0 + self.width) as f64
            && y < (self.y0 + self.height) as f64
    }
}

/// An axis-aligned box of world points.
#[derive(Debug, Clone, Copy)]
pub struct Bounds {
    /// Lower corner.
    pub min: Vector3<f64>,
    /// Upper corner.
    pub max: Vector3<f64>,
}

impl Bounds {
    /// The empty box.
    pub fn empty() -> Bounds {
        Bounds {
            min: Vector3::repeat(f64::INFINITY),
            max: Vector3::repeat(f64::NEG_INFINITY),
        }
    }

    /// Grows the box to hold `p` (non-finite points are ignored).
    pub fn add(&mut self, p: &Vector3<f64>) {
        if p.iter().all(|c| c.is_finite()) {
            self.min = self.min.inf(p);
            self.max = self.max.sup(p);
        }
    }

    /// Whether nothing was added.
    pub fn is_empty(&self) -> bool {
        self.min.x > self.max.x
    }

    /// Centre.
    pub fn center(&self) -> Vector3<f64> {
        0.5 * (self.min + self.max)
    }

    /// Largest side.
    pub fn extent(&self) -> f64 {
        (self.max - self.min).max()
    }

    /// Its eight corners.
    pub fn corners(&self) -> Vec<Vector3<f64>> {
        let mut c = Vec::with_capacity(8);
        for &x in &[self.min.x, self.max.x] {
            for &y in &[self.min.y, self.max.y] {
                for &z in &[self.min.z, self.max.z] {
                    c.push(Vector3::new(x, y, z));
                }
            }
        }
        c
    }
}

/// The panels of a picture `width` × `height` with a title strip of `top` pixels and a
/// legend strip of `bottom` pixels, fitted to `bounds` with a margin.
pub fn panels(
    width: usize,
    height: usize,
    top: usize,
    bottom: usize,
    bounds: &Bounds,
) -> [Panel; 3] {
    let pw = width / 3;
    let ph = height.saturating_sub(top + bottom);
    // Room for the caption at the top of each panel and a margin around the scene.
    let (cap, pad) = (30.0, 24.0);
    let center = bounds.center();
    let mut scale = f64::INFINITY;
    for v in View::ALL {
        let (r, u, _) = v.axes();
        let (mut er, mut eu) = (0.0f64, 0.0f64);
        for c in bounds.corners() {
            er = er.max((c - center).dot(&r).abs());
            eu = eu.max((c - center).dot(&u).abs());
        }
        scale = scale
            .min((pw as f64 - 2.0 * pad) / (2.0 * er).max(1e-6))
            .min((ph as f64 - 2.0 * pad - 2.0 * cap) / (2.0 * eu).max(1e-6));
    }
    if !scale.is_finite() || scale <= 0.0 {
        scale = 100.0;
    }
    View::ALL.map(|v| {
        let i = View::ALL.iter().position(|w| *w == v).unwrap_or(0);
        Panel {
            view: v,
            x0: i * pw,
            y0: top,
            width: pw,
            height: ph,
            center,
            scale,
        }
    })
}
