//! SRDF reader: any text applied to the built-in humanoid gives a model or an error.
#![no_main]
use libfuzzer_sys::fuzz_target;
use postura_robot::{humanoid, LoadOptions, Model};
use std::sync::OnceLock;

fn model() -> &'static Model {
    static M: OnceLock<Model> = OnceLock::new();
    M.get_or_init(|| {
        Model::from_urdf_str(&humanoid::urdf(), &LoadOptions::default()).expect("humanoid")
    })
}

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let _ = model().clone().with_srdf(text);
});
