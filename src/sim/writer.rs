//! `simulate`: runs a mode and writes its files under OUT.

use glam::DAffine3;
use std::path::Path;
use std::time::Instant;

use super::output::{
    kitti_row, sci, velo_to_cam, write_calib, write_npy_1d, write_npy_f32, write_poses, write_text, write_times, write_velodyne,
};
use super::{flying, FlyingConfig, Hdl64, SimConfig, SimMode, SimSummary, Street, StreetConfig};
use crate::{Error, Result};

fn make_dir(path: &Path) -> Result<()> {
    std::fs::create_dir_all(path).map_err(|e| Error::io(path, e))
}

/// Refuses an OUT that is a file, or that already holds a run (unless overwrite).
fn prepare_out(out: &Path, marker: &str, overwrite: bool) -> Result<()> {
    if out.exists() && !out.is_dir() {
        return Err(Error::file(out, "exists and is not a directory"));
    }
    if !overwrite && out.join(marker).exists() {
        return Err(Error::file(out, format!("already holds a simulation ({marker} exists); pass --overwrite to replace it")));
    }
    make_dir(out)?;
    // Fail early (and with the right name) when OUT is not writable.
    let probe = tempfile::NamedTempFile::new_in(out).map_err(|e| Error::io(out, e))?;
    drop(probe);
    Ok(())
}

/// Generates the configured data set into `out`, calling
/// `progress(done, total)` after each scan or pair.
pub fn simulate(cfg: &SimConfig, out: &Path, progress: impl FnMut(usize, usize)) -> Result<SimSummary> {
    cfg.validate()?;
    match cfg.mode {
        SimMode::Street => simulate_street(cfg, out, progress),
        SimMode::Flying => simulate_flying(cfg, out, progress),
    }
}

fn simulate_street(cfg: &SimConfig, out: &Path, mut progress: impl FnMut(usize, usize)) -> Result<SimSummary> {
    prepare_out(out, "poses.txt", cfg.overwrite)?;
    let start = Instant::now();
    let dirs = ["velodyne", "flow", "labels", "semantic", "ring"];
    for d in dirs {
        make_dir(&out.join(d))?;
    }
    let scfg = StreetConfig { frames: cfg.frames, seed: cfg.seed, moving_cars: cfg.moving_cars, pedestrians: cfg.pedestrians };
    let street = Street::generate(&scfg);
    let sensor = Hdl64::new(cfg.seed, cfg.columns, cfg.kitti_bias);
    let mut summary = SimSummary { points_min: usize::MAX, moving_objects: street.movers.len(), ..Default::default() };
    for k in 0..cfg.frames {
        let t0 = Instant::now();
        let scan = super::scan_street(&street, &sensor, k);
        summary.cast_seconds += t0.elapsed().as_secs_f64();
        let name = format!("{k:06}");
        write_velodyne(&out.join("velodyne").join(format!("{name}.bin")), &scan.points)?;
        if k + 1 < cfg.frames {
            let flow = street.scene_flow(k, &scan.points, &scan.labels);
            write_npy_f32(&out.join("flow").join(format!("{name}.npy")), bytemuck::cast_slice(&flow), Some(3))?;
        }
        write_npy_1d(&out.join("labels").join(format!("{name}.npy")), &scan.labels)?;
        write_npy_1d(&out.join("semantic").join(format!("{name}.npy")), &scan.semantic)?;
        write_npy_1d(&out.join("ring").join(format!("{name}.npy")), &scan.ring)?;
        let n = scan.points.len();
        summary.points_total += n;
        summary.points_min = summary.points_min.min(n);
        summary.points_max = summary.points_max.max(n);
        summary.frames += 1;
        progress(k + 1, cfg.frames);
    }
    let t0_inv = street.lidar_poses[0].inverse();
    // Frame 0 is exactly identity (not T0^-1 T0 with rounding).
    let poses: Vec<DAffine3> = street.lidar_poses[..cfg.frames]
        .iter()
        .enumerate()
        .map(|(k, t)| if k == 0 { DAffine3::IDENTITY } else { t0_inv * *t })
        .collect();
    let tr = velo_to_cam();
    let cam: Vec<DAffine3> = poses.iter().map(|p| tr * *p * tr.inverse()).collect();
    write_poses(&out.join("poses.txt"), &poses)?;
    write_poses(&out.join("poses_cam.txt"), &cam)?;
    write_times(&out.join("times.txt"), cfg.frames)?;
    write_calib(&out.join("calib.txt"))?;
    write_objects(&out.join("objects.txt"), &street, &t0_inv, cfg.frames)?;
    write_text(&out.join("README.txt"), &street_readme(cfg, &street))?;
    summary.distance_m = street.ego_s[cfg.frames - 1] - street.ego_s[0];
    summary.turns = street.road.turns.iter().filter(|t| t.s_start < street.ego_s[cfg.frames - 1]).count();
    summary.total_seconds = start.elapsed().as_secs_f64();
    Ok(summary)
}

/// One line per (frame, object): frame, id, kind, then the 12 numbers of
/// T_lidar0_object(k).
fn write_objects(path: &Path, street: &Street, t0_inv: &DAffine3, frames: usize) -> Result<()> {
    let mut text = String::new();
    for k in 0..frames {
        for m in &street.movers {
            let row: Vec<String> = kitti_row(&(*t0_inv * m.poses[k])).iter().map(|v| sci(*v)).collect();
            text.push_str(&format!("{k} {} {:?} {}\n", m.id, m.kind, row.join(" ")));
        }
    }
    write_text(path, &text)
}

fn street_readme(cfg: &SimConfig, street: &Street) -> String {
    let ids: Vec<String> = street.movers.iter().map(|m| format!("{}={:?}", m.id, m.kind)).collect();
    format!(
        "halflow simulate: synthetic KITTI-style LiDAR sequence (seed {seed}, {frames} scans at 10 Hz,\n\
         HDL-64E-like: 64 rings x {cols} columns, kitti-bias {bias}).\n\n\
         velodyne/%06d.bin  float32 LE rows x, y, z, reflectance in the Velodyne frame of scan k\n\
         \x20                  (x forward, y left, z up). Ring-major: ring 0 (top laser, +2.0 deg) first,\n\
         \x20                  each ring in increasing azimuth from -180 deg (behind the car).\n\
         flow/%06d.npy      float32 (N, 3): ground-truth scene flow from scan k to k+1 for every point of\n\
         \x20                  scan k, in scan k's frame: p + f is where that physical point is at k+1,\n\
         \x20                  expressed in scan k+1's frame. Static: f = T_(k+1)^-1 T_k p - p;\n\
         \x20                  object c: f = T_(k+1)^-1 O_c(k+1) O_c(k)^-1 T_k p - p (T = world_from_lidar).\n\
         \x20                  The last scan has no successor, so it has no flow file.\n\
         labels/%06d.npy    uint32 (N,): 0 = static, otherwise the moving-object id (see below).\n\
         semantic/%06d.npy  uint16 (N,): SemanticKITTI class ids (40 road, 60 lane marking, 48 sidewalk,\n\
         \x20                  72 terrain, 50 building, 51 fence, 80 pole, 71 trunk, 70 vegetation,\n\
         \x20                  10 parked car, 252 moving car, 254 moving person).\n\
         ring/%06d.npy      uint8 (N,): laser ring of each point (0 = top).\n\
         poses.txt          KITTI 12 numbers a line: T_lidar0_lidar_k (Velodyne frame), first identity.\n\
         poses_cam.txt      the same in the camera frame, like KITTI ground truth: Tr * P * Tr^-1.\n\
         calib.txt          P0..P3 (KITTI sequence 00's) and Tr: velo -> cam0 axis permutation\n\
         \x20                  (cam x = -y_velo, y = -z_velo, z = x_velo), no lever arm.\n\
         times.txt          scan times in seconds.\n\
         objects.txt        frame, object id, kind, then T_lidar0_object(k) as 12 numbers.\n\n\
         Moving objects: {ids}.\n\
         Noise: range sigma 2 cm, per-laser elevation error N(0, 0.03 deg) fixed per sequence (rays cast\n\
         along the true elevation, points reported along the nominal one), dropouts, porous tree crowns.\n\
         Flow is defined on the reported (noisy) point as if it were physical.\n",
        seed = cfg.seed,
        frames = cfg.frames,
        cols = cfg.columns,
        bias = cfg.kitti_bias,
        ids = ids.join(", "),
    )
}

fn simulate_flying(cfg: &SimConfig, out: &Path, mut progress: impl FnMut(usize, usize)) -> Result<SimSummary> {
    prepare_out(out, "README.txt", cfg.overwrite)?;
    let start = Instant::now();
    let fcfg = FlyingConfig { seed: cfg.seed, width: cfg.flying_width, height: cfg.flying_height, ..Default::default() };
    let mut summary = SimSummary { points_min: usize::MAX, ..Default::default() };
    for i in 0..cfg.frames {
        let t0 = Instant::now();
        let pair = flying::flying_pair(&fcfg, i);
        summary.cast_seconds += t0.elapsed().as_secs_f64();
        let dir = out.join(format!("{i:06}"));
        make_dir(&dir)?;
        let pc2: Vec<[f32; 3]> = pair.pc1.iter().zip(&pair.flow).map(|(p, f)| [p[0] + f[0], p[1] + f[1], p[2] + f[2]]).collect();
        write_npy_f32(&dir.join("pc1.npy"), bytemuck::cast_slice(&pair.pc1), Some(3))?;
        write_npy_f32(&dir.join("pc2.npy"), bytemuck::cast_slice(&pc2), Some(3))?;
        write_npy_f32(&dir.join("flow.npy"), bytemuck::cast_slice(&pair.flow), Some(3))?;
        let n = pair.pc1.len();
        summary.points_total += n;
        summary.points_min = summary.points_min.min(n);
        summary.points_max = summary.points_max.max(n);
        summary.frames += 1;
        progress(i + 1, cfg.frames);
    }
    let readme = format!(
        "halflow simulate --mode flying: {n} FlyingThings3D-like pairs (seed {seed}) in HPLFlowNet's layout.\n\n\
         %06d/pc1.npy   float32 (N, 3): points of frame 1, network frame (x left, y up, z forward), depth < {depth} m,\n\
         \x20              one per pixel of a jittered {w}x{h} pinhole grid ({fov} deg horizontal field of view).\n\
         %06d/pc2.npy   float32 (N, 3): pc1 + flow, row for row (like HPLFlowNet's pc2, not an independent sampling).\n\
         %06d/flow.npy  float32 (N, 3): ground truth, the point's position at frame 2 in camera-2 coordinates minus\n\
         \x20              its position at frame 1 (object rigid motion and camera motion).\n\n\
         Scenes: 12-25 random boxes, spheres, cylinders, ellipsoids and tori (tori by sphere tracing their exact\n\
         signed distance), plus 4-8 large background slabs, each under a random rigid motion; no sensor noise.\n",
        n = cfg.frames,
        seed = cfg.seed,
        depth = fcfg.max_depth,
        w = fcfg.width,
        h = fcfg.height,
        fov = fcfg.hfov_deg,
    );
    write_text(&out.join("README.txt"), &readme)?;
    summary.total_seconds = start.elapsed().as_secs_f64();
    Ok(summary)
}
