//! MJCF loader: any text gives a model or an error; a model that loads evaluates its
//! kinematics, statics and collision shapes at the neutral configuration without panicking.
#![no_main]
use libfuzzer_sys::fuzz_target;
use postura_robot::{CollisionModel, CollisionOptions, Data, LoadOptions, Model};

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(model) =
        Model::from_mjcf_str(text, "/nonexistent-postura-fuzz", &LoadOptions::default())
    else {
        return;
    };
    let mut d = Data::new(&model);
    let x = model.neutral_configuration();
    if model.forward_kinematics(&mut d, &x).is_ok() {
        let _ = model.static_torques(&mut d, &[]);
    }
    let _ = CollisionModel::build(&model, CollisionOptions::default());
    let _ = model.to_mjcf();
});
