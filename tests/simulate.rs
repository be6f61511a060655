//! End-to-end checks of `halflow simulate` and the `halflow::sim` pieces:
//! ground truth by construction and by re-casting, determinism, scan
//! structure and argument checks. Small frame and column counts keep it fast.

use glam::{DAffine3, DMat3, DVec3};
use std::path::Path;

use halflow::sim::sensor::{cast_street, FrameMovers, BEAMS};
use halflow::sim::{self, flying_pair, FlyingConfig, Hdl64, MoverKind, SimConfig, SimMode, Street, StreetConfig};

fn small_cfg(frames: usize, seed: u64) -> SimConfig {
    SimConfig { frames, seed, columns: 400, moving_cars: 4, pedestrians: 30, ..SimConfig::default() }
}

fn read_npy<T: npyz::Deserialize>(path: &Path) -> (Vec<u64>, Vec<T>) {
    let f = npyz::NpyFile::new(std::fs::File::open(path).unwrap()).unwrap();
    let shape = f.shape().to_vec();
    (shape, f.into_vec().unwrap())
}

fn read_bin(path: &Path) -> Vec<[f32; 4]> {
    let bytes = std::fs::read(path).unwrap();
    assert_eq!(bytes.len() % 16, 0);
    bytes.chunks_exact(16).map(|c| std::array::from_fn(|i| f32::from_le_bytes(c[4 * i..4 * i + 4].try_into().unwrap()))).collect()
}

fn parse_pose(nums: &[f64]) -> DAffine3 {
    let m = DMat3::from_cols(
        DVec3::new(nums[0], nums[4], nums[8]),
        DVec3::new(nums[1], nums[5], nums[9]),
        DVec3::new(nums[2], nums[6], nums[10]),
    );
    DAffine3::from_mat3_translation(m, DVec3::new(nums[3], nums[7], nums[11]))
}

fn read_poses(path: &Path) -> Vec<DAffine3> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| parse_pose(&l.split_whitespace().map(|v| v.parse().unwrap()).collect::<Vec<f64>>()))
        .collect()
}

/// objects.txt: (frame, id) -> T_lidar0_object.
fn read_objects(path: &Path) -> std::collections::HashMap<(usize, u32), DAffine3> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| {
            let f: Vec<&str> = l.split_whitespace().collect();
            let nums: Vec<f64> = f[3..].iter().map(|v| v.parse().unwrap()).collect();
            ((f[0].parse().unwrap(), f[1].parse().unwrap()), parse_pose(&nums))
        })
        .collect()
}

fn v3(p: &[f32]) -> DVec3 {
    DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64)
}

#[test]
fn files_carry_exact_ground_truth_flow() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("seq");
    let summary = sim::simulate(&small_cfg(3, 11), &out, |_, _| {}).unwrap();
    assert_eq!(summary.frames, 3);
    let poses = read_poses(&out.join("poses.txt"));
    assert_eq!(poses.len(), 3);
    assert!(poses[0].abs_diff_eq(DAffine3::IDENTITY, 1e-12));
    let objects = read_objects(&out.join("objects.txt"));
    let (mut n_static, mut n_moving) = (0, 0);
    for k in 0..2 {
        let pts = read_bin(&out.join(format!("velodyne/{k:06}.bin")));
        let (fshape, flow) = read_npy::<f32>(&out.join(format!("flow/{k:06}.npy")));
        let (_, labels) = read_npy::<u32>(&out.join(format!("labels/{k:06}.npy")));
        assert_eq!(fshape, vec![pts.len() as u64, 3]);
        assert_eq!(labels.len(), pts.len());
        let ego = poses[k + 1].inverse() * poses[k];
        for (i, p) in pts.iter().enumerate() {
            let p = v3(p);
            let moved = p + v3(&flow[3 * i..3 * i + 3]);
            let expected = if labels[i] == 0 {
                n_static += 1;
                ego.transform_point3(p)
            } else {
                n_moving += 1;
                let (o0, o1) = (objects[&(k, labels[i])], objects[&(k + 1, labels[i])]);
                (poses[k + 1].inverse() * o1 * o0.inverse() * poses[k]).transform_point3(p)
            };
            assert!((moved - expected).length() < 1e-4, "frame {k} point {i} label {}", labels[i]);
        }
    }
    assert!(n_static > 10_000 && n_moving > 20, "static {n_static}, moving {n_moving}");
    // The last scan has no successor and so no flow file.
    assert!(!out.join("flow/000002.npy").exists());
    // Camera-frame poses are Tr P Tr^-1 with Tr the axis permutation.
    let cam = read_poses(&out.join("poses_cam.txt"));
    let tr = sim::output::velo_to_cam();
    assert!(cam[2].abs_diff_eq(tr * poses[2] * tr.inverse(), 1e-9));
    for f in ["calib.txt", "times.txt", "README.txt"] {
        assert!(out.join(f).is_file(), "{f}");
    }
    assert!(std::fs::read_to_string(out.join("calib.txt")).unwrap().contains("Tr: 0.000000000000e+00 -1.000000000000e+00"));
}

/// Re-casting from the next sensor pose towards p + f finds a surface at
/// that distance: the flow moves points onto where their surface really is.
#[test]
fn flowed_points_land_on_surfaces_of_the_next_frame() {
    let street = Street::generate(&StreetConfig { frames: 40, seed: 5, moving_cars: 6, pedestrians: 40 });
    let sensor = Hdl64::new(5, 500, false);
    let k = 30;
    let scan = sim::scan_street(&street, &sensor, k);
    let flow = street.scene_flow(k, &scan.points, &scan.labels);
    let next = street.lidar_poses[k + 1];
    let movers = FrameMovers::new(&street, k + 1);
    let (mut ok, mut total, mut ok_moving, mut moving) = (0, 0, 0, 0);
    for (i, (p, f)) in scan.points.iter().zip(&flow).enumerate() {
        if i % 7 != 0 && scan.labels[i] == 0 {
            continue;
        }
        let q = v3(p) + v3(f);
        let d = next.transform_vector3(q.normalize());
        let good = cast_street(&street, &movers, next.translation, d).is_some_and(|h| (h.t - q.length()).abs() < 0.15);
        total += 1;
        ok += good as usize;
        if scan.labels[i] != 0 {
            moving += 1;
            ok_moving += good as usize;
        }
    }
    assert!(ok as f64 > 0.85 * total as f64, "{ok}/{total}");
    assert!(moving > 50, "only {moving} moving points");
    assert!(ok_moving as f64 > 0.8 * moving as f64, "{ok_moving}/{moving}");
}

#[test]
fn full_scan_has_kitti_like_size_and_64_rings() {
    let street = Street::generate(&StreetConfig { frames: 40, seed: 1, moving_cars: 6, pedestrians: 12 });
    let sensor = Hdl64::new(1, 2000, false);
    let scan = sim::scan_street(&street, &sensor, 35);
    let n = scan.points.len();
    assert!((100_000..=130_000).contains(&n), "{n} points");
    assert!(scan.ring.windows(2).all(|w| w[0] <= w[1]), "not ring-major");
    let mut per_ring = [0usize; BEAMS];
    for &r in &scan.ring {
        per_ring[r as usize] += 1;
    }
    assert!(per_ring.iter().all(|&c| c > 0 && c <= 2000), "{per_ring:?}");
    // Reported elevation of each ring is its nominal one (no bias), so rings
    // are recoverable from the points themselves.
    for (p, &r) in scan.points.iter().zip(&scan.ring).step_by(97) {
        let e = (p[2] as f64).atan2((p[0] as f64).hypot(p[1] as f64));
        assert!((e - sensor.elevation_nominal[r as usize]).abs() < 1e-5);
        let range = v3(p).length();
        assert!(range > 1.0 && range < 120.0);
        assert!((0.0..=0.99).contains(&p[3]));
    }
    // Azimuth increases within a ring.
    let ring0: Vec<f64> =
        scan.points.iter().zip(&scan.ring).filter(|(_, &r)| r == 40).map(|(p, _)| (p[1] as f64).atan2(p[0] as f64)).collect();
    assert!(ring0.windows(2).all(|w| w[1] > w[0]));
    let moving = scan.labels.iter().filter(|&&l| l != 0).count();
    assert!(moving > 0 && moving < n / 5, "{moving} moving points");
}

#[test]
fn same_seed_same_bytes_other_seed_differs() {
    let dir = tempfile::tempdir().unwrap();
    let run = |name: &str, seed: u64| {
        let out = dir.path().join(name);
        sim::simulate(&small_cfg(2, seed), &out, |_, _| {}).unwrap();
        out
    };
    let (a, b, c) = (run("a", 3), run("b", 3), run("c", 4));
    for f in ["velodyne/000001.bin", "flow/000000.npy", "labels/000001.npy", "poses.txt", "objects.txt", "ring/000000.npy"] {
        assert_eq!(std::fs::read(a.join(f)).unwrap(), std::fs::read(b.join(f)).unwrap(), "{f}");
    }
    assert_ne!(std::fs::read(a.join("velodyne/000001.bin")).unwrap(), std::fs::read(c.join("velodyne/000001.bin")).unwrap());
    // No temporary files are left behind.
    let leftovers = std::fs::read_dir(a.join("velodyne")).unwrap().count();
    assert_eq!(leftovers, 2);
}

#[test]
fn trajectory_starts_still_turns_sharply_and_traffic_keeps_clear() {
    let street = Street::generate(&StreetConfig { frames: 200, seed: 1, moving_cars: 8, pedestrians: 0 });
    let p = &street.lidar_poses;
    let step = |k: usize| (p[k + 1].translation - p[k].translation).length();
    assert!(step(0) < 0.01, "first step {}", step(0));
    assert!((0.7..1.3).contains(&step(40)), "speed {}", step(40));
    let yaw = |k: usize| p[k].matrix3.x_axis.y.atan2(p[k].matrix3.x_axis.x);
    // Traffic slows to about half speed in turns, so a turn takes ~60 frames.
    let max_turn = (0..100)
        .map(|k| {
            let d = yaw(k + 100) - yaw(k);
            d.sin().atan2(d.cos()).abs()
        })
        .fold(0.0, f64::max);
    assert!(max_turn > 70f64.to_radians(), "largest 10 s heading change {max_turn} rad");
    // Roll stays small: the road is flat across.
    let max_roll = p.iter().map(|t| t.matrix3.y_axis.z.abs().asin()).fold(0.0, f64::max);
    assert!(max_roll < 1f64.to_radians(), "roll {max_roll}");
    for m in street.movers.iter().filter(|m| m.kind != MoverKind::OncomingCar) {
        for (k, (mp, ep)) in m.poses.iter().zip(p.iter()).enumerate() {
            let d = (mp.translation - ep.translation).length();
            assert!(d > 10.0, "{:?} {} within {d} m of ego at frame {k}", m.kind, m.id);
        }
    }
}

#[test]
fn flying_pairs_are_rigid_per_object() {
    let cfg = FlyingConfig { seed: 9, width: 96, height: 54, ..FlyingConfig::default() };
    let pair = flying_pair(&cfg, 0);
    assert!(pair.pc1.len() > 1000, "{} points", pair.pc1.len());
    assert!(pair.pc1.iter().all(|p| p[2] > 0.0 && p[2] < 35.0));
    // Rigid motion preserves distances between points of one object.
    let mut checked = 0;
    for i in (0..pair.pc1.len()).step_by(13) {
        for j in (i + 1..pair.pc1.len()).step_by(101) {
            if pair.object[i] != pair.object[j] {
                continue;
            }
            let (a, b) = (v3(&pair.pc1[i]), v3(&pair.pc1[j]));
            let (a2, b2) = (a + v3(&pair.flow[i]), b + v3(&pair.flow[j]));
            assert!(((a - b).length() - (a2 - b2).length()).abs() < 1e-4);
            checked += 1;
        }
    }
    assert!(checked > 100);
    assert_ne!(flying_pair(&cfg, 1).pc1, pair.pc1);
}

#[test]
fn flying_mode_writes_hplflownet_pairs() {
    let dir = tempfile::tempdir().unwrap();
    let cfg =
        SimConfig { mode: SimMode::Flying, frames: 2, seed: 2, flying_width: 64, flying_height: 36, ..SimConfig::default() };
    sim::simulate(&cfg, dir.path(), |_, _| {}).unwrap();
    let d = dir.path().join("000001");
    let (s1, pc1) = read_npy::<f32>(&d.join("pc1.npy"));
    let (s2, pc2) = read_npy::<f32>(&d.join("pc2.npy"));
    let (_, flow) = read_npy::<f32>(&d.join("flow.npy"));
    assert_eq!(s1, s2);
    assert_eq!(s1[1], 3);
    for i in 0..pc1.len() {
        assert_eq!(pc2[i], pc1[i] + flow[i]);
    }
}

#[test]
fn bad_arguments_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let err = sim::simulate(&small_cfg(0, 1), &dir.path().join("x"), |_, _| {}).unwrap_err();
    assert!(err.to_string().contains("--frames"), "{err}");
    let cfg = SimConfig { columns: 0, ..small_cfg(1, 1) };
    assert!(sim::simulate(&cfg, &dir.path().join("y"), |_, _| {}).is_err());
    // OUT below a regular file cannot be created.
    let file = dir.path().join("file");
    std::fs::write(&file, b"x").unwrap();
    let err = sim::simulate(&small_cfg(1, 1), &file.join("out"), |_, _| {}).unwrap_err();
    assert!(err.to_string().contains("file"), "{err}");
    let err = sim::simulate(&small_cfg(1, 1), &file, |_, _| {}).unwrap_err();
    assert!(err.to_string().contains("not a directory"), "{err}");
    // A finished run is not overwritten without asking.
    let out = dir.path().join("run");
    sim::simulate(&small_cfg(1, 1), &out, |_, _| {}).unwrap();
    let err = sim::simulate(&small_cfg(1, 1), &out, |_, _| {}).unwrap_err();
    assert!(err.to_string().contains("--overwrite"), "{err}");
    sim::simulate(&SimConfig { overwrite: true, ..small_cfg(1, 1) }, &out, |_, _| {}).unwrap();
}

#[test]
fn cli_runs_and_refuses() {
    let exe = env!("CARGO_BIN_EXE_halflow");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("cli");
    let ok = std::process::Command::new(exe)
        .args(["simulate", out.to_str().unwrap(), "--frames", "2", "--seed", "1", "--columns", "200", "--quiet"])
        .output()
        .unwrap();
    assert!(ok.status.success(), "{}", String::from_utf8_lossy(&ok.stderr));
    assert!(out.join("velodyne/000001.bin").is_file());
    let bad = std::process::Command::new(exe).args(["simulate", out.to_str().unwrap(), "--frames", "0"]).output().unwrap();
    assert!(!bad.status.success());
    let msg = String::from_utf8_lossy(&bad.stderr);
    assert_eq!(msg.trim().lines().count(), 1, "{msg}");
}
