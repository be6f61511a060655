//! KITTI odometry poses (`poses.txt`: 12 numbers a line, the top 3 rows of a
//! 4x4 row-major matrix) and calibration (`calib.txt`: `KEY: numbers...`).

use std::path::Path;

use super::atomic_write;
use crate::{Error, Result};

/// A rigid transform as a row-major 4x4 matrix (last row 0 0 0 1).
pub type Pose = [[f64; 4]; 4];

/// Parses `words` as numbers; errors name what they came from.
fn parse_numbers(path: &Path, where_: &str, words: &[&str]) -> Result<Vec<f64>> {
    words.iter().map(|w| w.parse::<f64>().map_err(|_| Error::file(path, format!("{where_}: bad number {w:?}")))).collect()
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

/// Reads a KITTI pose file: one pose per non-empty line, 12 numbers each.
/// Errors name the line number (1-based).
pub fn read_poses(path: &Path) -> Result<Vec<Pose>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let mut poses = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let words: Vec<&str> = line.split_ascii_whitespace().collect();
        if words.is_empty() {
            continue;
        }
        let where_ = format!("line {}", i + 1);
        if words.len() != 12 {
            return Err(Error::file(path, format!("{where_}: expected 12 numbers, found {}", words.len())));
        }
        poses.push(to_pose(&parse_numbers(path, &where_, &words)?));
    }
    if poses.is_empty() {
        return Err(Error::file(path, "no poses (empty file)"));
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
pub fn read_calib_matrix(path: &Path, key: &str) -> Result<Vec<f64>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    calib_values(path, &text, key)?.ok_or_else(|| Error::file(path, format!("no {key}: line")))
}

/// The values of the first `key:` line, or `None` when there is none.
fn calib_values(path: &Path, text: &str, key: &str) -> Result<Option<Vec<f64>>> {
    for (i, line) in text.lines().enumerate() {
        let Some((k, rest)) = line.split_once(':') else {
            continue;
        };
        if k.trim() == key {
            let words: Vec<&str> = rest.split_ascii_whitespace().collect();
            return parse_numbers(path, &format!("line {} ({key})", i + 1), &words).map(Some);
        }
    }
    Ok(None)
}

/// The Velodyne-to-camera-0 transform: the `Tr:` line (odometry calib.txt) or
/// `Tr_velo_to_cam:` (raw / object calib files), 12 numbers, as a 4x4 matrix.
pub fn read_calib_tr(path: &Path) -> Result<Pose> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let values = match calib_values(path, &text, "Tr")? {
        Some(v) => v,
        None => {
            calib_values(path, &text, "Tr_velo_to_cam")?.ok_or_else(|| Error::file(path, "no Tr: or Tr_velo_to_cam: line"))?
        }
    };
    if values.len() != 12 {
        return Err(Error::file(path, format!("Tr has {} numbers, expected 12", values.len())));
    }
    Ok(to_pose(&values))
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
}
