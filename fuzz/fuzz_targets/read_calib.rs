//! A KITTI calibration file (`KEY: numbers...` lines) from arbitrary text:
//! the Velodyne-to-camera Tr and plain matrices.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = halflow::io::poses::parse_calib_tr(text, "fuzz-calib.txt");
        for key in ["P0", "P_rect_02", "R0_rect"] {
            let _ = halflow::io::poses::parse_calib_matrix(text, "fuzz-calib.txt", key);
        }
    }
});
