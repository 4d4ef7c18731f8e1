//! COLLADA reader: any text gives triangles or an error; the triangles' vertices give a
//! capsule fit.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(m) = postura_robot::read_collada(text) {
        if !m.vertices.is_empty() {
            let _ = postura_robot::fit_capsule(&m.vertices);
        }
    }
});
