//! Locating the project's shared data (robots, reference data, benchmark instances).

use std::path::PathBuf;

/// The folder of shared data, or `None` if it is absent. The one place that reads
/// `POSTURA_SHARED` (default `../shared` next to the workspace) is
/// [`postura_robot::shared_dir`], the lowest layer that needs it.
pub fn shared_dir() -> Option<PathBuf> {
    let dir = postura_robot::shared_dir();
    dir.is_dir().then_some(dir)
}
