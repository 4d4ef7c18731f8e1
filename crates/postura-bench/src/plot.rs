//! Helpers shared by the benchmark figures (plotters).

/// The font of the figures' text: the same registration as the pictures' (`postura-render`).
pub use postura_render::ensure_font;
