//! `postura render RESULT.json --png OUT.png`: a picture of a posture result (front,
//! side and top views with the contact forces, friction cones, centre of mass and
//! support polygon), drawn by [`postura_render`].
use postura_posture::ScenarioOptions;
use postura_render::{render_result, result_at_iterate, RenderOptions, SceneOptions};
use postura_robot::ShapeKind;
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `postura render`.
#[derive(Debug, clap::Args)]
pub struct RenderArgs {
    /// Result JSON written by `postura solve --out` (docs/formats.md, "Posture result").
    pub result: PathBuf,
    /// Write the picture here (PNG).
    #[arg(long)]
    pub png: PathBuf,
    /// Root folder for relative robot paths (default: $POSTURA_ROBOTS, else <shared>/robots).
    #[arg(long)]
    pub robots: Option<PathBuf>,
    /// Shapes drawn for the links: capsules (those the solver keeps apart) or hulls
    /// (convex hulls of the collision geometry).
    #[arg(long, default_value = "capsules")]
    pub shapes: String,
    /// Picture width (pixels).
    #[arg(long, default_value_t = 1600)]
    pub width: u32,
    /// Picture height (pixels).
    #[arg(long, default_value_t = 900)]
    pub height: u32,
    /// Draw the robots and free objects at this iterate of the result's `trace` (a result
    /// of `postura solve --trace`; 0 is the start), without the solution's contacts
    /// except at the last iterate.
    #[arg(long)]
    pub iterate: Option<usize>,
}

/// Runs `postura render`.
pub fn run(args: &RenderArgs) -> anyhow::Result<ExitCode> {
    let bad = |msg: String| {
        eprintln!("error: {msg}");
        Ok(ExitCode::from(2))
    };
    let (shapes, label) = match args.shapes.as_str() {
        "capsules" => (ShapeKind::Capsules, "capsules"),
        "hulls" => (ShapeKind::ConvexHulls, "convex hulls"),
        other => {
            return bad(format!(
                "--shapes: unknown value '{other}' (capsules, hulls)"
            ))
        }
    };
    let text = match std::fs::read_to_string(&args.result) {
        Ok(t) => t,
        Err(e) => return bad(format!("cannot read {}: {e}", args.result.display())),
    };
    let mut result: serde_json::Value = match serde_json::from_str(&text) {
        Ok(v) => v,
        Err(e) => return bad(format!("{}: not JSON: {e}", args.result.display())),
    };
    let mut caption = args
        .result
        .file_name()
        .map(|n| n.to_string_lossy().into_owned());
    if let Some(k) = args.iterate {
        result = match result_at_iterate(&result, k) {
            Ok(r) => r,
            Err(e) => return bad(format!("{}: --iterate {k}: {e}", args.result.display())),
        };
        let frame = &result["trace"][k];
        let n = result["trace"].as_array().map_or(0, Vec::len);
        let what = format!(
            "iterate {k} of {} (iteration {}, {})",
            n.saturating_sub(1),
            frame["iteration"],
            frame["phase"].as_str().unwrap_or("?")
        );
        caption = Some(caption.map_or(what.clone(), |c| format!("{c}, {what}")));
    }
    let scene_options = SceneOptions {
        robots_root: ScenarioOptions::resolve(args.robots.clone()).robots_root,
        result_dir: args.result.parent().map(PathBuf::from),
        shapes,
    };
    let options = RenderOptions {
        width: args.width,
        height: args.height,
        caption,
        shapes_label: label.into(),
    };
    let picture = match render_result(&result, &scene_options, &options) {
        Ok(p) => p,
        Err(e) => return bad(format!("{}: {e}", args.result.display())),
    };
    for w in &picture.warnings {
        eprintln!("warning: {w}");
    }
    picture
        .write_png(&args.png)
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    println!(
        "wrote {} ({}×{})",
        args.png.display(),
        picture.width,
        picture.height
    );
    Ok(ExitCode::SUCCESS)
}
