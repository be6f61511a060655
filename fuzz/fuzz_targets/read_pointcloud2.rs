//! One sensor_msgs/PointCloud2 message body from any bytes, in both wire
//! encodings (ROS 1 serialization, CDR): a decoded cloud or a one-line
//! error, never a panic or an allocation beyond what the bytes can hold.
#![no_main]

use halflow::recording::{decode_pointcloud2, Encoding};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    for encoding in [Encoding::Ros1, Encoding::Cdr] {
        if let Err(e) = decode_pointcloud2(data, encoding, std::path::Path::new("fuzz.msg")) {
            assert!(!e.to_string().contains('\n'), "multi-line error: {e}");
        }
    }
});
