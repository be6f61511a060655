//! Any bytes as a recording container, through the public API (which opens
//! paths: the `rosbag` crate memory-maps its file, SQLite reads files): written
//! to `fuzz.mcap`, `fuzz.bag` and `fuzz.db3` in a temporary folder of this
//! process, then each opened, its
//! topics listed, every message of each topic decoded as a PointCloud2
//! (`Recording::clouds`, and `Recording::stream` on the first topic), and a
//! topic that is not there asked for. Ok or a one-line Err, never a panic, a
//! hang or a runaway allocation.
#![no_main]

use std::path::PathBuf;
use std::sync::OnceLock;

use halflow::recording::Recording;
use libfuzzer_sys::fuzz_target;

/// Topics decoded per input (each pass reads the whole file).
const MAX_TOPICS: usize = 16;

fn check<T>(result: halflow::Result<T>) -> Option<T> {
    result.map_err(|e| assert!(!e.to_string().contains('\n'), "multi-line error: {e}")).ok()
}

static DIR: OnceLock<PathBuf> = OnceLock::new();

fuzz_target!(|data: &[u8]| {
    let dir = DIR.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("halflow-fuzz-recording-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir
    });
    for name in ["fuzz.mcap", "fuzz.bag", "fuzz.db3"] {
        let path = dir.join(name);
        std::fs::write(&path, data).unwrap();
        let Some(rec) = check(Recording::open(&path)) else { continue };
        let Some(topics) = check(rec.topics()) else { continue };
        for topic in topics.iter().take(MAX_TOPICS) {
            check(rec.clouds(&topic.name));
        }
        if let Some(first) = topics.first() {
            // Drained to the end: the stream's thread has closed the file before the next input rewrites it.
            for cloud in rec.stream(&first.name, 1) {
                check(cloud);
            }
        }
        check(rec.clouds("/not-a-topic-of-this-recording"));
    }
});
