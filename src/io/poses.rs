//! KITTI odometry poses (`poses.txt`: 12 numbers a line, the top 3 rows of a
//! 4x4 row-major matrix) and calibration (`calib.txt`: `KEY: numbers...`).

use std::path::Path;

use super::atomic_write;
use crate::{Error, Result};

/// A rigid transform as a row-major 4x4 matrix (last row 0 0 0 1).
pub type Pose = [[f64; 4]; 4];

/// Largest pose file read: KITTI's longest sequence is 0.7 MB, so this only
/// stops the wrong file (or a runaway writer's) from being read whole.
pub const MAX_POSES_BYTES: u64 = 256 << 20;

/// Largest calibration file read (KITTI's are under 1 KB).
pub const MAX_CALIB_BYTES: u64 = 1 << 20;

/// How far a pose's rotation may be from orthonormal: max |R^T R - I| and
/// |det R - 1|. KITTI's ground truth is written with 7 significant digits
/// (errors near 1e-6); a pose off by more than 1e-4 is not a rigid motion.
pub const ROTATION_TOLERANCE: f64 = 1e-4;

/// Most numbers read from one calibration line (KITTI's have 9 or 12).
const MAX_CALIB_VALUES: usize = 64;

/// Reads a whole file of at most `limit` bytes (`what` names the kind in the
/// error). A regular file's size is checked before reading; a pipe (FIFO)
/// is read as bytes arrive and stops past the limit; a folder or a device
/// such as /dev/zero is refused unread ([`super::limits::open_input`]).
/// (Used by the weights readers too; a candidate for io/mod.rs.)
pub(crate) fn read_capped(path: &Path, limit: u64, what: &str) -> Result<Vec<u8>> {
    let too_large = |len: u64| Error::file(path, format!("{len} bytes is too large for {what} (limit {limit} bytes)"));
    let (mut file, len) = super::limits::open_input(path)?;
    if let Some(len) = len.filter(|&len| len > limit) {
        return Err(too_large(len));
    }
    let mut bytes = Vec::with_capacity(len.unwrap_or(0) as usize);
    if !super::limits::read_rest_capped(&mut file, &mut bytes, limit).map_err(|e| Error::io(path, e))? {
        return Err(too_large(bytes.len() as u64));
    }
    Ok(bytes)
}

/// Reads a UTF-8 text file of at most `limit` bytes.
fn read_text_capped(path: &Path, limit: u64, what: &str) -> Result<String> {
    String::from_utf8(read_capped(path, limit, what)?)
        .map_err(|e| Error::file(path, format!("not a text file (invalid UTF-8 at byte {})", e.utf8_error().valid_up_to())))
}

/// Parses `words` as finite numbers; errors name `name` and `where_`.
fn parse_numbers(name: &str, where_: &str, words: &[&str]) -> Result<Vec<f64>> {
    words
        .iter()
        .map(|w| match w.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            Ok(_) => Err(Error::file(name, format!("{where_}: {w:?} is not a finite number"))),
            Err(_) => Err(Error::file(name, format!("{where_}: bad number {w:?}"))),
        })
        .collect()
}

/// 12 numbers (3x4 row-major) to a 4x4 matrix.
fn to_pose(v: &[f64]) -> Pose {
    let mut m = [[0.0; 4]; 4];
    for (r, row) in m.iter_mut().take(3).enumerate() {
        row.copy_from_slice(&v[4 * r..4 * r + 4]);
    }
    m[3][3] = 1.0;
    m
}

/// Checks that the top-left 3x3 of `m` is a rotation within
/// [`ROTATION_TOLERANCE`]: orthonormal (max |R^T R - I|) with det R = +1.
pub fn check_rotation(m: &Pose) -> std::result::Result<(), String> {
    let mut off = 0f64;
    for i in 0..3 {
        for j in 0..3 {
            let dot: f64 = (0..3).map(|k| m[k][i] * m[k][j]).sum();
            off = off.max((dot - if i == j { 1.0 } else { 0.0 }).abs());
        }
    }
    let det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
    // Written so that a NaN (huge entries overflowing) fails too.
    if !(off <= ROTATION_TOLERANCE && (det - 1.0).abs() <= ROTATION_TOLERANCE) {
        return Err(format!(
            "not a rigid transform: max |R^T R - I| = {off:.3e}, det R = {det:.6} (tolerance {ROTATION_TOLERANCE:e})"
        ));
    }
    Ok(())
}

/// Reads a KITTI pose file: one pose per non-empty line, 12 finite numbers
/// each, whose rotation passes [`check_rotation`]. Errors name the line
/// number (1-based).
pub fn read_poses(path: &Path) -> Result<Vec<Pose>> {
    let text = read_text_capped(path, MAX_POSES_BYTES, "a pose file")?;
    parse_poses(&text, &path.display().to_string())
}

/// [`read_poses`] on text held in memory; `name` (a file name) prefixes errors.
pub fn parse_poses(text: &str, name: &str) -> Result<Vec<Pose>> {
    let mut poses = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let count = line.split_ascii_whitespace().count();
        if count == 0 {
            continue;
        }
        let where_ = format!("line {}", i + 1);
        if count != 12 {
            return Err(Error::file(name, format!("{where_}: expected 12 numbers, found {count}")));
        }
        let words: Vec<&str> = line.split_ascii_whitespace().collect();
        let pose = to_pose(&parse_numbers(name, &where_, &words)?);
        check_rotation(&pose).map_err(|e| Error::file(name, format!("{where_}: {e}")))?;
        poses.push(pose);
    }
    if poses.is_empty() {
        return Err(Error::file(name, "no poses (empty file)"));
    }
    Ok(poses)
}

/// Formats like C's `%.16e` (e.g. `-1.2500000000000000e-03`): 17 significant
/// digits, so every f64 reads back bit-exact, in the layout KITTI tools expect.
fn format_e(x: f64) -> String {
    let s = format!("{x:.16e}");
    match s.split_once('e') {
        Some((mantissa, exp)) => {
            let (sign, digits) = match exp.strip_prefix('-') {
                Some(d) => ('-', d),
                None => ('+', exp),
            };
            format!("{mantissa}e{sign}{digits:0>2}")
        }
        None => s, // inf / NaN
    }
}

/// Writes poses in KITTI format (top 3 rows, 12 numbers a line), atomically.
pub fn write_poses(path: &Path, poses: &[Pose]) -> Result<()> {
    atomic_write(path, |w| {
        for pose in poses {
            let line: Vec<String> = pose[..3].iter().flatten().map(|&v| format_e(v)).collect();
            writeln!(w, "{}", line.join(" "))?;
        }
        Ok(())
    })
}

/// Reads the numbers after `KEY:` in a KITTI calibration file (e.g. `P0`,
/// `Tr`, `R0_rect`, `Tr_velo_to_cam`); the key is given without the colon.
/// Every number must be finite.
pub fn read_calib_matrix(path: &Path, key: &str) -> Result<Vec<f64>> {
    let text = read_calib_text(path)?;
    parse_calib_matrix(&text, &path.display().to_string(), key)
}

/// [`read_calib_matrix`] on text held in memory; `name` prefixes errors.
pub fn parse_calib_matrix(text: &str, name: &str, key: &str) -> Result<Vec<f64>> {
    find_calib_matrix(text, name, key)?.ok_or_else(|| Error::file(name, format!("no {key}: line")))
}

/// [`parse_calib_matrix`], with `None` when the text has no `key:` line.
pub fn find_calib_matrix(text: &str, name: &str, key: &str) -> Result<Option<Vec<f64>>> {
    Ok(calib_values(name, text, key)?.map(|(_, values)| values))
}

/// A calibration file's text (at most [`MAX_CALIB_BYTES`], UTF-8).
pub fn read_calib_text(path: &Path) -> Result<String> {
    read_text_capped(path, MAX_CALIB_BYTES, "a calibration file")
}

/// The line number and values of the first `key:` line, or `None` when there is none.
fn calib_values(name: &str, text: &str, key: &str) -> Result<Option<(usize, Vec<f64>)>> {
    for (i, line) in text.lines().enumerate() {
        let Some((k, rest)) = line.split_once(':') else {
            continue;
        };
        if k.trim() == key {
            let where_ = format!("line {} ({key})", i + 1);
            let words: Vec<&str> = rest.split_ascii_whitespace().take(MAX_CALIB_VALUES + 1).collect();
            if words.len() > MAX_CALIB_VALUES {
                return Err(Error::file(name, format!("{where_}: more than {MAX_CALIB_VALUES} numbers")));
            }
            return parse_numbers(name, &where_, &words).map(|v| Some((i + 1, v)));
        }
    }
    Ok(None)
}

/// The Velodyne-to-camera-0 transform: the `Tr:` line (odometry calib.txt) or
/// `Tr_velo_to_cam:` (raw / object calib files), 12 finite numbers whose
/// rotation passes [`check_rotation`], as a 4x4 matrix.
pub fn read_calib_tr(path: &Path) -> Result<Pose> {
    let text = read_calib_text(path)?;
    parse_calib_tr(&text, &path.display().to_string())
}

/// [`read_calib_tr`] on text held in memory; `name` prefixes errors.
pub fn parse_calib_tr(text: &str, name: &str) -> Result<Pose> {
    let (line, values) = match calib_values(name, text, "Tr")? {
        Some(v) => v,
        None => calib_values(name, text, "Tr_velo_to_cam")?.ok_or_else(|| Error::file(name, "no Tr: or Tr_velo_to_cam: line"))?,
    };
    if values.len() != 12 {
        return Err(Error::file(name, format!("line {line}: Tr has {} numbers, expected 12", values.len())));
    }
    let tr = to_pose(&values);
    check_rotation(&tr).map_err(|e| Error::file(name, format!("line {line}: Tr is {e}")))?;
    Ok(tr)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn format_e_is_c_like_and_exact() {
        assert_eq!(format_e(1.0), "1.0000000000000000e+00");
        assert_eq!(format_e(-0.00125), "-1.2500000000000000e-03");
        for x in [0.1, 1.0 / 3.0, -7.2e-310, 123456.789e200] {
            assert_eq!(format_e(x).parse::<f64>().unwrap(), x);
        }
    }

    const IDENTITY: &str = "1 0 0 0 0 1 0 0 0 0 1 0";

    #[test]
    fn poses_must_be_finite_rotations() {
        assert_eq!(parse_poses(&format!("{IDENTITY}\n\n{IDENTITY}\n"), "p.txt").unwrap().len(), 2);
        let e = parse_poses(&format!("{IDENTITY}\n1 0 0 NaN 0 1 0 0 0 0 1 0\n"), "p.txt").unwrap_err().to_string();
        assert_eq!(e, r#"p.txt: line 2: "NaN" is not a finite number"#);
        let e = parse_poses("1 0 0 0 0 1 0 0 0 0 inf 0", "p.txt").unwrap_err().to_string();
        assert!(e.starts_with("p.txt: line 1: \"inf\" is not a finite number"), "{e}");
        // A scaled rotation, a shear and a reflection are not rigid motions.
        for bad in [
            "2 0 0 0 0 2 0 0 0 0 2 0",
            "1 0.1 0 0 0 1 0 0 0 0 1 0",
            "-1 0 0 0 0 1 0 0 0 0 1 0",
            "1e300 0 1e300 0 0 1 0 0 1e300 0 1e300 0",
        ] {
            let e = parse_poses(bad, "p.txt").unwrap_err().to_string();
            assert!(e.starts_with("p.txt: line 1: not a rigid transform"), "{bad}: {e}");
        }
        // 7 significant digits (KITTI's layout) of a real rotation pass.
        let (c, s) = (0.3f64.cos(), 0.3f64.sin());
        let line = format!("{c:.6e} 0 {s:.6e} 1 0 1 0 2 {:.6e} 0 {c:.6e} 3", -s);
        assert!(parse_poses(&line, "p.txt").is_ok());
        assert!(parse_poses("1 2 3", "p.txt").unwrap_err().to_string().contains("line 1: expected 12 numbers, found 3"));
    }

    #[test]
    fn reads_stop_at_the_cap_even_when_the_size_lies() {
        let dev = Path::new("/dev/zero"); // size 0, endless: refused unread
        if dev.exists() {
            let e = read_capped(dev, 1000, "a test file").unwrap_err().to_string();
            assert_eq!(e, "/dev/zero: is a character device, not a file; refusing to read it");
        }
        let dir = tempfile::tempdir().unwrap();
        // A pipe that never ends: read as it comes, stopped one byte past the cap.
        let fifo = dir.path().join("endless.txt");
        if std::process::Command::new("mkfifo").arg(&fifo).status().is_ok_and(|s| s.success()) {
            let writer = fifo.clone();
            let feed = std::thread::spawn(move || {
                use std::io::Write;
                let mut w = std::fs::OpenOptions::new().write(true).open(writer).unwrap();
                while w.write_all(&[b'1'; 4096]).is_ok() {} // ends when the reader closes (EPIPE)
            });
            let e = read_capped(&fifo, 1000, "a test file").unwrap_err().to_string();
            assert!(e.ends_with(": 1001 bytes is too large for a test file (limit 1000 bytes)"), "{e}");
            feed.join().unwrap();
        }
        let big = dir.path().join("big.txt");
        std::fs::File::create(&big).unwrap().set_len(MAX_POSES_BYTES + 1).unwrap(); // sparse
        let e = read_poses(&big).unwrap_err().to_string();
        assert!(
            e.ends_with(&format!("{} bytes is too large for a pose file (limit {MAX_POSES_BYTES} bytes)", MAX_POSES_BYTES + 1)),
            "{e}"
        );
    }

    #[test]
    fn calib_tr_must_be_finite_and_rigid() {
        let tr = parse_calib_tr(&format!("P0: 1 2 3\nTr: {IDENTITY}\n"), "c.txt").unwrap();
        assert_eq!(tr[3], [0.0, 0.0, 0.0, 1.0]);
        let e = parse_calib_tr("P0: 1\nTr: 2 0 0 0 0 2 0 0 0 0 2 0\n", "c.txt").unwrap_err().to_string();
        assert!(e.starts_with("c.txt: line 2: Tr is not a rigid transform"), "{e}");
        let e = parse_calib_tr("Tr_velo_to_cam: 1 0 0 0 0 1 0 0 0 0 1 nan\n", "c.txt").unwrap_err().to_string();
        assert_eq!(e, r#"c.txt: line 1 (Tr_velo_to_cam): "nan" is not a finite number"#);
        let e = parse_calib_matrix("P2: 1 2 -inf\n", "c.txt", "P2").unwrap_err().to_string();
        assert!(e.contains("\"-inf\" is not a finite number"), "{e}");
        assert!(parse_calib_tr("Tr: 1 0 0\n", "c.txt").unwrap_err().to_string().contains("line 1: Tr has 3 numbers"));
    }
}
