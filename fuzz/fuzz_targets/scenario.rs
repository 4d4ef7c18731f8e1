//! Scenario parser: any TOML text gives a posture problem (parsed and built, not
//! solved) or an error naming the file, line and field.
#![no_main]
use libfuzzer_sys::fuzz_target;
use postura_posture::{parse_scenario, ScenarioOptions};

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let opts = ScenarioOptions {
        robots_root: Some("/nonexistent-postura-fuzz".into()),
    };
    if let Ok(spec) = parse_scenario(text, "fuzz.toml", &opts) {
        let _ = spec.build();
    }
});
