//! Atomic writers for the simulator's files: every file is written to a
//! temporary file in its directory and renamed, so an interrupted run leaves
//! only whole files.

use glam::{DAffine3, DMat3, DVec3};
use std::io::{BufWriter, Write};
use std::path::Path;

use crate::{Error, Result};
use npyz::WriterBuilder;

/// Writes `path` through `fill`, atomically.
pub fn write_atomic(path: &Path, fill: impl FnOnce(&mut dyn Write) -> std::io::Result<()>) -> Result<()> {
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let tmp = tempfile::NamedTempFile::new_in(dir).map_err(|e| Error::io(path, e))?;
    {
        let mut w = BufWriter::with_capacity(1 << 20, tmp.as_file());
        fill(&mut w).and_then(|_| w.flush()).map_err(|e| Error::io(path, e))?;
    }
    tmp.persist(path).map_err(|e| Error::io(path, e.error))?;
    Ok(())
}

/// float32 LE rows (x, y, z, reflectance): the KITTI velodyne layout.
pub fn write_velodyne(path: &Path, points: &[[f32; 4]]) -> Result<()> {
    write_atomic(path, |w| w.write_all(bytemuck::cast_slice(points)))
}

/// An .npy array of f32 rows with `cols` columns (or 1-D when cols is None).
pub fn write_npy_f32(path: &Path, data: &[f32], cols: Option<usize>) -> Result<()> {
    let shape: Vec<u64> = match cols {
        Some(c) => vec![(data.len() / c) as u64, c as u64],
        None => vec![data.len() as u64],
    };
    write_atomic(path, |w| {
        let mut npy = npyz::WriteOptions::<f32>::new().default_dtype().shape(&shape).writer(w).begin_nd()?;
        npy.extend(data.iter().copied())?;
        npy.finish()
    })
}

/// A 1-D .npy array of integers (u8, u16, u32, ...).
pub fn write_npy_1d<T: npyz::AutoSerialize + Copy>(path: &Path, data: &[T]) -> Result<()> {
    write_atomic(path, |w| {
        let mut npy = npyz::WriteOptions::<T>::new().default_dtype().shape(&[data.len() as u64]).writer(w).begin_nd()?;
        npy.extend(data.iter().copied())?;
        npy.finish()
    })
}

/// The 12 numbers of a KITTI pose row (row-major 3x4).
pub fn kitti_row(t: &DAffine3) -> [f64; 12] {
    let m = t.matrix3;
    let c = t.translation;
    [m.x_axis.x, m.y_axis.x, m.z_axis.x, c.x, m.x_axis.y, m.y_axis.y, m.z_axis.y, c.y, m.x_axis.z, m.y_axis.z, m.z_axis.z, c.z]
}

/// C-style "%.12e" (KITTI writes %e; 12 digits keep sub-micrometre poses).
pub fn sci(v: f64) -> String {
    if v == 0.0 {
        return "0.000000000000e+00".to_string();
    }
    let s = format!("{:.12e}", v);
    let (mant, exp) = s.split_once('e').unwrap_or((&s, "0"));
    let e: i32 = exp.parse().unwrap_or(0);
    format!("{mant}e{}{:02}", if e < 0 { '-' } else { '+' }, e.abs())
}

/// A KITTI pose file: one pose per scan as a row-major 3x4 row (`%.12e`).
pub fn write_poses(path: &Path, poses: &[DAffine3]) -> Result<()> {
    write_atomic(path, |w| {
        for p in poses {
            let row: Vec<String> = kitti_row(p).iter().map(|v| sci(*v)).collect();
            writeln!(w, "{}", row.join(" "))?;
        }
        Ok(())
    })
}

/// KITTI `times.txt`: the scan times at 10 Hz (seconds).
pub fn write_times(path: &Path, frames: usize) -> Result<()> {
    write_atomic(path, |w| {
        for k in 0..frames {
            writeln!(w, "{}", sci(k as f64 * 0.1))?;
        }
        Ok(())
    })
}

/// Nominal velo -> cam0 axis permutation: cam x = -y, y = -z, z = x.
pub fn velo_to_cam() -> DAffine3 {
    DAffine3::from_mat3_translation(
        DMat3::from_cols(DVec3::new(0.0, 0.0, 1.0), DVec3::new(-1.0, 0.0, 0.0), DVec3::new(0.0, -1.0, 0.0)),
        DVec3::ZERO,
    )
}

/// KITTI-style calib.txt: P0..P3 of KITTI odometry sequence 00 (a plausible
/// rectified stereo rig) and Tr = the nominal axis permutation.
pub fn write_calib(path: &Path) -> Result<()> {
    const P: [(&str, [f64; 4]); 4] = [
        ("P0", [0.0, 0.0, 0.0, 0.0]),
        ("P1", [-3.861448e+02, 0.0, 0.0, 0.0]),
        ("P2", [4.538225e+01, -1.130887e-01, 3.779761e-03, 0.0]),
        ("P3", [-3.372877e+02, 2.369057e+00, 4.915215e-03, 0.0]),
    ];
    write_atomic(path, |w| {
        for (name, [tx, ty, tz, _]) in P {
            let row = [7.188560e+02, 0.0, 6.071928e+02, tx, 0.0, 7.188560e+02, 1.852157e+02, ty, 0.0, 0.0, 1.0, tz];
            let row: Vec<String> = row.iter().map(|v| sci(*v)).collect();
            writeln!(w, "{name}: {}", row.join(" "))?;
        }
        let tr: Vec<String> = kitti_row(&velo_to_cam()).iter().map(|v| sci(*v)).collect();
        writeln!(w, "Tr: {}", tr.join(" "))
    })
}

/// `text` written to `path` atomically (temp file, then rename).
pub fn write_text(path: &Path, text: &str) -> Result<()> {
    write_atomic(path, |w| w.write_all(text.as_bytes()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sci_matches_c_printf() {
        assert_eq!(sci(0.0), "0.000000000000e+00");
        assert_eq!(sci(0.1), "1.000000000000e-01");
        assert_eq!(sci(-1234.5), "-1.234500000000e+03");
        assert_eq!(sci(1.0), "1.000000000000e+00");
    }

    #[test]
    fn velo_to_cam_permutes_axes() {
        let t = velo_to_cam();
        let p = t.transform_point3(DVec3::new(1.0, 2.0, 3.0));
        assert_eq!(p, DVec3::new(-2.0, -3.0, 1.0));
    }
}
