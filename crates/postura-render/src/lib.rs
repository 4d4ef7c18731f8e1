//! Pictures of posture results (docs/formats.md, "Posture result"): the front, side and
//! top orthographic views side by side, with the robots' collision shapes flat-shaded in
//! depth order, the environment's objects and surfaces, each contact's force as an arrow
//! scaled by its magnitude and labelled in newtons, the friction cones, the centre of
//! mass with its ground projection, the support polygon and a legend.
//!
//! ```no_run
//! use postura_render::{render_result, RenderOptions, SceneOptions};
//! let text = std::fs::read_to_string("result.json").unwrap();
//! let result: serde_json::Value = serde_json::from_str(&text).unwrap();
//! let picture = render_result(&result, &SceneOptions::default(), &RenderOptions::default()).unwrap();
//! picture.write_png("result.png".as_ref()).unwrap();
//! ```
#![warn(missing_docs)]

pub mod draw;
pub mod error;
pub mod font;
mod iterate;
mod marks;
pub mod mesh;
pub mod raster;
pub mod scene;
pub mod view;

pub use draw::{colors, render, RenderOptions, Rendering};
pub use error::RenderError;
pub use font::ensure_font;
pub use iterate::result_at_iterate;
pub use scene::{Scene, SceneOptions};
pub use view::{Panel, View};

/// Reads a result JSON into a [`Scene`] and draws it.
pub fn render_result(
    result: &serde_json::Value,
    scene_options: &SceneOptions,
    options: &RenderOptions,
) -> Result<Rendering, RenderError> {
    let scene = Scene::from_result(result, scene_options)?;
    render(&scene, options)
}
