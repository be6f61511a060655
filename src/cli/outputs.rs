//! Outputs checked before any work: never an input (same path, symlink or hard
//! link), never a folder or a device, never written twice, and in a folder
//! that exists and takes a new file. Every command that writes a file calls
//! [`check_outputs`] first, so a bad `-o` fails in a second, not after the run.

use std::path::{Path, PathBuf};

use halflow::{Error, Result};

/// Device and inode: the file itself, whatever path (link) names it.
#[cfg(unix)]
fn file_id(path: &Path) -> Option<(u64, u64)> {
    use std::os::unix::fs::MetadataExt;
    std::fs::metadata(path).ok().map(|m| (m.dev(), m.ino()))
}

/// Elsewhere the canonical path (below) has to do: it misses hard links.
#[cfg(not(unix))]
fn file_id(_path: &Path) -> Option<(u64, u64)> {
    None
}

#[cfg(unix)]
fn is_special(kind: std::fs::FileType) -> bool {
    use std::os::unix::fs::FileTypeExt;
    kind.is_block_device() || kind.is_char_device() || kind.is_fifo() || kind.is_socket()
}

#[cfg(not(unix))]
fn is_special(_kind: std::fs::FileType) -> bool {
    false
}

/// Where `path` points once its folder is resolved: an output that does not
/// exist yet has no inode, but two spellings of it still name one place.
fn resolved(path: &Path) -> Option<PathBuf> {
    if let Ok(p) = std::fs::canonicalize(path) {
        return Some(p);
    }
    let name = path.file_name()?;
    Some(std::fs::canonicalize(folder_of(path)).ok()?.join(name))
}

fn folder_of(path: &Path) -> &Path {
    match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    }
}

fn same_file(a: &Path, b: &Path) -> bool {
    if let (Some(x), Some(y)) = (file_id(a), file_id(b)) {
        return x == y;
    }
    matches!((resolved(a), resolved(b)), (Some(x), Some(y)) if x == y)
}

/// Fails when `path` cannot be created: its folder is missing, is not a folder,
/// or refuses a new file (probed with a temporary file, removed at once).
pub fn check_writable(path: &Path) -> Result<()> {
    let dir = folder_of(path);
    if !dir.is_dir() {
        return Err(Error::file(path, "cannot write: the folder does not exist"));
    }
    tempfile::NamedTempFile::new_in(dir).map(drop).map_err(|e| Error::file(path, format!("cannot write: {e}")))
}

/// One output file: not a folder, not a device or pipe (an atomic rename would
/// replace it), writable.
fn check_one(output: &Path) -> Result<()> {
    // `-o ""`, `-o dir/..` or `-o name/` would pass the folder probe and fail at the rename.
    if output.file_name().is_none() || output.as_os_str().to_string_lossy().ends_with('/') {
        return Err(Error::file(output, "is not a file name; give a file name for the output"));
    }
    if let Ok(meta) = std::fs::metadata(output) {
        let kind = meta.file_type();
        if kind.is_dir() {
            return Err(Error::file(output, "is a folder; give a file name for the output"));
        }
        if is_special(kind) {
            return Err(Error::file(output, "is not a regular file; refusing to replace it"));
        }
    }
    check_writable(output)
}

/// Checks every output against every input (and the other outputs), before any
/// work. An input that does not exist cannot be overwritten and is skipped.
pub fn check_outputs(outputs: &[&Path], inputs: &[&Path]) -> Result<()> {
    for (i, out) in outputs.iter().enumerate() {
        check_one(out)?;
        if let Some(input) = inputs.iter().find(|input| same_file(out, input)) {
            let how = if out == input { String::new() } else { " (the same file through another path or link)".to_string() };
            return Err(Error::file(out, format!("is the input {}{how}; refusing to overwrite an input", input.display())));
        }
        if let Some(other) = outputs[..i].iter().find(|other| same_file(out, other)) {
            return Err(Error::file(out, format!("is also the output {}; give each output its own file", other.display())));
        }
    }
    Ok(())
}

/// An output folder (created if missing): not an existing file, and its
/// nearest existing ancestor a folder.
pub fn check_output_folder(out: &Path) -> Result<()> {
    if out.exists() && !out.is_dir() {
        return Err(Error::file(out, "exists and is not a directory"));
    }
    let mut ancestor = out;
    while !ancestor.exists() {
        ancestor = match ancestor.parent() {
            Some(p) if !p.as_os_str().is_empty() => p,
            _ => Path::new("."),
        };
    }
    if !ancestor.is_dir() {
        return Err(Error::file(out, format!("cannot create: {} is not a folder", ancestor.display())));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn links_and_spellings_are_the_same_file() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        let a = d.join("a.bin");
        std::fs::write(&a, b"scan").unwrap();
        std::os::unix::fs::symlink(&a, d.join("soft.bin")).unwrap();
        std::fs::hard_link(&a, d.join("hard.bin")).unwrap();
        std::fs::create_dir(d.join("sub")).unwrap();
        for alias in ["soft.bin", "hard.bin", "sub/../a.bin", "./a.bin"] {
            let err = check_outputs(&[&d.join(alias)], &[&a]).unwrap_err().to_string();
            assert!(err.contains("is the input") && err.contains("a.bin"), "{alias}: {err}");
        }
        assert!(check_outputs(&[&d.join("new.bin")], &[&a]).is_ok());
        // Not yet existing, written twice under two spellings.
        let err = check_outputs(&[&d.join("x.txt"), &d.join("sub/../x.txt")], &[]).unwrap_err().to_string();
        assert!(err.contains("also the output"), "{err}");
        let err = check_outputs(&[&d.join("sub")], &[]).unwrap_err().to_string();
        assert!(err.contains("is a folder"), "{err}");
        for bad in ["", "sub/..", "new.json/"] {
            let err = check_outputs(&[Path::new(bad)], &[]).unwrap_err().to_string();
            assert!(err.contains("not a file name"), "{bad:?}: {err}");
        }
        let err = check_outputs(&[&d.join("nodir/x.txt")], &[]).unwrap_err().to_string();
        assert!(err.contains("does not exist"), "{err}");
        assert!(check_output_folder(&d.join("new/deeper")).is_ok());
        assert!(check_output_folder(&a).is_err());
        assert!(check_output_folder(&a.join("below")).is_err());
    }
}
