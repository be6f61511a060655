//! Halflow weights (safetensors with our names) and TF-named safetensors for
//! `convert`, from arbitrary bytes: any input gives Ok or an error, never a panic.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = halflow::weights::parse_safetensors(data, "fuzz.safetensors");
    let _ = halflow::weights::convert_tf_safetensors_bytes(data, "fuzz-tf.safetensors");
});
