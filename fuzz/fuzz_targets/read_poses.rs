//! A KITTI pose file (12 numbers a line) from arbitrary text.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = halflow::io::poses::parse_poses(text, "fuzz-poses.txt");
    }
});
