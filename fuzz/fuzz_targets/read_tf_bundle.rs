//! A whole TF tensor bundle from arbitrary bytes: a u32 LE length, that many
//! bytes of `.index`, the rest is the one data shard. Every entry is read from
//! the shard, then the bundle is converted.
#![no_main]

use halflow::weights::tf_bundle::{parse_index, parse_tensor};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some((len, rest)) = data.split_first_chunk::<4>() else {
        return;
    };
    let split = (u32::from_le_bytes(*len) as usize).min(rest.len());
    let (index, shard) = rest.split_at(split);
    if let Ok(parsed) = parse_index(index, "fuzz.index") {
        for entry in parsed.entries.iter().take(256) {
            let _ = parse_tensor("fuzz.data-00000-of-00001", shard, entry);
        }
    }
    let _ = halflow::weights::convert_bundle_bytes(index, shard, "fuzz");
});
