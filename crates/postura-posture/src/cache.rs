//! Robot models and their collision shapes shared by the scenarios of one process.
//!
//! Why: loading Talos (URDF and SRDF parsing, collision meshes read) and building its
//! convex collision shapes takes tens of milliseconds, as long as a whole posture solve;
//! a process that parses many scenarios of the same robot (Python `solve_many` on edited
//! scenarios, `postura solve --batch` lines with inline TOML) paid it for every one.
//! A model is loaded deterministically from its files and options, so sharing it changes
//! no result.
//!
//! A model is kept by its URDF path, SRDF path, load options and gravity, and by the size
//! and modification time of the URDF and SRDF files, so an edited file is loaded anew
//! (the mesh files are not watched). Collision shapes are kept per model (by its `Arc`),
//! built with the default options. Both caches hold a few entries at most.
use postura_robot::{CollisionModel, CollisionOptions, Model, RobotError};
use std::collections::HashMap;
use std::path::Path;
use std::sync::{Arc, Mutex, OnceLock, Weak};
use std::time::SystemTime;

/// Entries past which a cache is emptied before the next insertion.
const CAPACITY: usize = 16;

type Stamp = Option<(u64, Option<SystemTime>)>;

fn stamp(path: &Path) -> Stamp {
    std::fs::metadata(path)
        .ok()
        .map(|m| (m.len(), m.modified().ok()))
}

/// What a loaded model depends on: `what` (the URDF path or builtin name, the SRDF path,
/// the load options and gravity, as text) and the stamps of the files it reads.
#[derive(PartialEq, Eq, Hash, Clone)]
pub(crate) struct ModelKey {
    what: String,
    files: Vec<Stamp>,
}

impl ModelKey {
    pub(crate) fn new(what: String, files: &[&Path]) -> ModelKey {
        ModelKey {
            what,
            files: files.iter().map(|p| stamp(p)).collect(),
        }
    }
}

fn models() -> &'static Mutex<HashMap<ModelKey, Arc<Model>>> {
    static MODELS: OnceLock<Mutex<HashMap<ModelKey, Arc<Model>>>> = OnceLock::new();
    MODELS.get_or_init(Default::default)
}

/// The model of `key`, loaded by `load` unless a scenario of this process loaded it
/// already. Errors are not kept. Threads that miss at once each load it (the lock is
/// not held while loading); one of their models is kept.
pub(crate) fn model<E>(
    key: ModelKey,
    load: impl FnOnce() -> Result<Model, E>,
) -> Result<Arc<Model>, E> {
    let lock = || models().lock().unwrap_or_else(|e| e.into_inner());
    if let Some(m) = lock().get(&key) {
        return Ok(Arc::clone(m));
    }
    let m = Arc::new(load()?);
    let mut cache = lock();
    if cache.len() >= CAPACITY {
        cache.clear();
    }
    Ok(Arc::clone(cache.entry(key).or_insert(m)))
}

type CollisionEntry = (Weak<Model>, Arc<CollisionModel>);

fn collisions() -> &'static Mutex<Vec<CollisionEntry>> {
    static COLLISIONS: OnceLock<Mutex<Vec<CollisionEntry>>> = OnceLock::new();
    COLLISIONS.get_or_init(Default::default)
}

/// The collision shapes of `model` (default options), built once per model in this
/// process and shared.
pub fn shared_collision_model(model: &Arc<Model>) -> Result<Arc<CollisionModel>, RobotError> {
    let lock = || collisions().lock().unwrap_or_else(|e| e.into_inner());
    let find = |list: &[CollisionEntry]| {
        list.iter()
            .find(|(w, _)| std::ptr::eq(w.as_ptr(), Arc::as_ptr(model)))
            .map(|(_, c)| Arc::clone(c))
    };
    if let Some(c) = find(&lock()) {
        return Ok(c);
    }
    let built = Arc::new(CollisionModel::build(model, CollisionOptions::default())?);
    let mut list = lock();
    if let Some(c) = find(&list) {
        return Ok(c);
    }
    list.retain(|(w, _)| w.strong_count() > 0);
    if list.len() >= CAPACITY {
        list.clear();
    }
    list.push((Arc::downgrade(model), Arc::clone(&built)));
    Ok(built)
}
