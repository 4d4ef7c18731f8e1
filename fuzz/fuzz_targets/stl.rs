//! STL reader (binary and ASCII): any bytes give vertices or an error.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(v) = postura_robot::read_stl_vertices(data) {
        let _ = postura_robot::fit_capsule(&v);
    }
});
