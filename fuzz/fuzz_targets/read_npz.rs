//! Any bytes given to the .npz readers: the point-cloud reader
//! (`parse_cloud`) and the evaluation reader (`Npz`: pos1/points1,
//! pos2/points2, gt/flow, valid_mask1 in one archive, sharing its inflation
//! budget). Ok or a one-line Err, never a panic, a hang or a runaway
//! allocation.
#![no_main]

use libfuzzer_sys::fuzz_target;

fn one_line<T>(r: halflow::Result<T>) -> Option<T> {
    r.map_err(|e| assert!(!e.to_string().contains('\n'), "multi-line error: {e}")).ok()
}

fuzz_target!(|data: &[u8]| {
    let name = std::path::Path::new("fuzz.npz");
    one_line(halflow::io::parse_cloud(data, "npz", name));
    let Some(mut npz) = one_line(halflow::io::Npz::from_bytes(data.to_vec(), name)) else { return };
    for names in [&["pos1", "points1"][..], &["pos2", "points2"], &["gt", "flow"]] {
        one_line(npz.points(names));
    }
    one_line(npz.flags("valid_mask1"));
});
