//! SRDF reader: any text applied to the built-in humanoid gives a model or an error.
#![no_main]
use libfuzzer_sys::fuzz_target;
use postura_robot::{humanoid, LoadOptions, Model};

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let _ = postura_robot::srdf::Srdf::parse(text);
    let opts = LoadOptions {
        srdf_xml: Some(text.to_string()),
        ..LoadOptions::default()
    };
    let _ = Model::from_urdf_str(&humanoid::urdf(), &opts);
});
