//! Replays every input the fuzz targets found (tests/regressions/<target>/):
//! the reader returns Ok or a one-line Err and does not panic.

use std::path::Path;

#[test]
fn every_fuzz_regression_is_handled() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/regressions");
    let mut replayed = 0;
    for target in ["read_bin", "read_npy", "read_npz", "read_ply", "read_pcd", "read_las"] {
        let ext = target.trim_start_matches("read_");
        let Ok(dir) = std::fs::read_dir(root.join(target)) else { continue };
        let mut files: Vec<_> = dir.map(|e| e.unwrap().path()).collect();
        files.sort();
        for file in files {
            let bytes = std::fs::read(&file).unwrap();
            let name = Path::new("regression").with_extension(ext);
            let outcome = std::panic::catch_unwind(|| halflow::io::parse_cloud(&bytes, ext, &name));
            match outcome {
                Ok(Ok(_)) => {}
                Ok(Err(e)) => assert!(!e.to_string().contains('\n'), "{}: multi-line error {e}", file.display()),
                Err(_) => panic!("{}: the {ext} reader panicked", file.display()),
            }
            replayed += 1;
        }
    }
    // The folder exists (README.md), so a moved folder cannot make this pass unseen.
    assert!(root.join("README.md").is_file());
    eprintln!("replayed {replayed} fuzz regression inputs");
}
