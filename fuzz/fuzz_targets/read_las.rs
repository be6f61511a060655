//! Any bytes given to the .las/.laz reader: Ok or a one-line Err, never a
//! panic, a hang or a runaway allocation.
//!
//! The `laz` crate's arithmetic decoder has `debug_assert!`s that fire on any
//! corrupt compressed data (fuzz builds have debug assertions on; release
//! builds do not, and halflow turns a decoder panic into the file's error).
//! Those assertion failures inside `laz` are let through to halflow's
//! `catch_unwind`; every other panic aborts as usual and is a finding.
#![no_main]

use libfuzzer_sys::fuzz_target;

static HOOK: std::sync::Once = std::sync::Once::new();

fuzz_target!(|data: &[u8]| {
    HOOK.call_once(|| {
        let abort_hook = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            let in_laz = info.location().is_some_and(|l| l.file().contains("/laz-"));
            let message = info.payload().downcast_ref::<&str>().copied().unwrap_or("");
            if !(in_laz && message.starts_with("assertion failed")) {
                abort_hook(info);
            }
        }));
    });
    let name = std::path::Path::new("fuzz.las");
    if let Err(e) = halflow::io::parse_cloud(data, "las", name) {
        assert!(!e.to_string().contains('\n'), "multi-line error: {e}");
    }
});
