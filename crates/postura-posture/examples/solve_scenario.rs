//! Loads a scenario file, solves it and writes the result JSON.
//!
//! ```sh
//! cargo run --release -p postura-posture --example solve_scenario -- examples/humanoid_wall.toml result.json
//! ```
//!
//! Robot paths in the scenario are relative to `--robots`-like root: `POSTURA_ROBOTS`, else the
//! shared data's `robots/` folder when present, else the scenario's folder.

use postura_posture::{load_scenario, ScenarioOptions};
use std::path::PathBuf;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let scenario = PathBuf::from(
        args.next()
            .unwrap_or_else(|| "examples/humanoid_wall.toml".into()),
    );
    let out = PathBuf::from(args.next().unwrap_or_else(|| "result.json".into()));

    let spec = load_scenario(&scenario, &ScenarioOptions::resolve(None))?;
    let mut problem = spec.build()?;
    let solution = problem.solve();
    print!("{}", solution.summary());

    std::fs::write(&out, serde_json::to_string_pretty(&solution.to_json())?)?;
    println!("result written to {}", out.display());
    if !solution.status.is_converged() {
        return Err(format!("the solve failed: {}", solution.status).into());
    }
    Ok(())
}
