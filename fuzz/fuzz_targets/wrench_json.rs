//! Wrench-list JSON of `postura robot statics`: any text gives a report or an error.
#![no_main]
use libfuzzer_sys::fuzz_target;
use postura_robot::posture::wrenches_from_json;
use postura_robot::{evaluate_statics, humanoid, Model, PostureFile, RootKind};
use std::sync::OnceLock;

fn model() -> &'static Model {
    static M: OnceLock<Model> = OnceLock::new();
    M.get_or_init(|| humanoid::model(RootKind::FreeFlyer).expect("built-in humanoid"))
}

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(w) = wrenches_from_json(text) {
        let p = PostureFile::from_json("{}").expect("empty posture");
        let _ = evaluate_statics(model(), &p, &w);
    }
});
