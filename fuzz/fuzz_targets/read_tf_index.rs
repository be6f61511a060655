//! A TF tensor bundle `.index` (SSTable of BundleEntryProto) from arbitrary bytes.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(index) = halflow::weights::tf_bundle::parse_index(data, "fuzz.index") {
        for entry in &index.entries {
            let _ = (entry.num_elements(), entry.f32_bytes());
        }
    }
});
