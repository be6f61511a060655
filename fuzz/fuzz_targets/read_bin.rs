//! Any bytes given to the .bin reader: Ok or a one-line Err, never a panic,
//! a hang or a runaway allocation.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let name = std::path::Path::new("fuzz.bin");
    if let Err(e) = halflow::io::parse_cloud(data, "bin", name) {
        assert!(!e.to_string().contains('\n'), "multi-line error: {e}");
    }
});
