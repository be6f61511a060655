use super::*;
use npyz::WriterBuilder;
use std::path::Path;

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-6
}

#[test]
fn thresholds_absolute_and_relative() {
    let pc1 = vec![[0.0f32, 0.0, 10.0]; 5];
    // (gt along x, error along y): A strict by e; B relax only; C strict by ratio but an
    // outlier by e > 0.3; D neither (r = 0.4); E relax by e yet an outlier by r.
    let cases = [(1.0f32, 0.04f32), (1.0, 0.07), (10.0, 0.4), (0.5, 0.2), (0.01, 0.06)];
    let gt: Vec<[f32; 3]> = cases.iter().map(|(g, _)| [*g, 0.0, 0.0]).collect();
    let pred: Vec<[f32; 3]> = cases.iter().map(|(g, e)| [*g, *e, 0.0]).collect();
    let m = flow_metrics(&pred, &gt, &pc1, &Camera::default()).unwrap();
    assert_eq!(m.n, 5);
    assert!(close(m.epe3d, (0.04 + 0.07 + 0.4 + 0.2 + 0.06) / 5.0), "{}", m.epe3d);
    assert!(close(m.acc3d_strict, 2.0 / 5.0), "{m:?}");
    assert!(close(m.acc3d_relax, 4.0 / 5.0), "{m:?}");
    assert!(close(m.outliers3d, 3.0 / 5.0), "{m:?}");
    assert!(flow_metrics(&pred[..4], &gt, &pc1, &Camera::default()).is_err());
}

#[test]
fn projection_and_2d_metrics() {
    let cam = Camera::FLYINGTHINGS3D;
    let uv = cam.project([1.0, 2.0, 10.0]).unwrap();
    assert!(close(uv[0], 374.5) && close(uv[1], 479.5), "{uv:?}");
    assert!(cam.project([1.0, 2.0, 0.0]).is_none());
    // gt 2D flow is 105 px (x 1 m at 10 m) and 1050 px (x 10 m).
    let pc1 = vec![[0.0f32, 0.0, 10.0], [0.0, 0.0, 10.0], [0.0, 0.0, 10.0], [0.0, 0.0, -1.0]];
    let gt = vec![[1.0f32, 0.0, 0.0], [1.0, 0.0, 0.0], [10.0, 0.0, 0.0], [1.0, 0.0, 0.0]];
    let pred = vec![[1.02f32, 0.0, 0.0], [1.1, 0.0, 0.0], [10.4, 0.0, 0.0], [1.0, 0.0, 0.0]];
    let m = flow_metrics(&pred, &gt, &pc1, &cam).unwrap();
    assert_eq!((m.n, m.n2d), (4, 3)); // the point behind the camera has no 2D error
                                      // e2 = 2.1 px (acc), 10.5 px with r2 = 0.1 (not), 42 px with r2 = 0.04 (acc).
    assert!((m.epe2d - (2.1 + 10.5 + 42.0) / 3.0).abs() < 1e-3, "{}", m.epe2d);
    assert!(close(m.acc2d, 2.0 / 3.0));
}

#[test]
fn points_outside_the_image_have_no_2d_error() {
    // A LiDAR sweep's point beside the sensor (z = 0.01 m, 10 m to the side) projects a
    // million pixels out: counted, its error would be the whole mean.
    let cam = Camera::FLYINGTHINGS3D;
    let pc1 = vec![[0.0f32, 0.0, 10.0], [10.0, 0.0, 0.01], [0.0, 10.0, 10.0]];
    let gt = vec![[1.0f32, 0.0, 0.0]; 3];
    let pred = vec![[1.02f32, 0.0, 0.0]; 3];
    let m = flow_metrics(&pred, &gt, &pc1, &cam).unwrap();
    assert_eq!((m.n, m.n2d), (3, 1), "{m:?}");
    assert!((m.epe2d - 2.1).abs() < 1e-3, "{}", m.epe2d);
    assert!(cam.in_image([0.0, 0.0]) && cam.in_image([960.0, 540.0]) && cam.in_image([-0.5, 270.0]));
    assert!(!cam.in_image([-1.5, 270.0]) && !cam.in_image([480.0, 541.5]));
}

#[test]
fn kitti_camera_from_calibration() {
    let p = "P_rect_02: 721.5 0 609.5 44.8 0 721.5 172.8 0.2 0 0 1 0.003\n";
    let cam = Camera::from_kitti_calib(&format!("S_02: 1 2\n{p}"), "c.txt").unwrap();
    assert_eq!(cam, Camera { f: 721.5, cx: 609.5, cy: 172.8, width: 1242.0, height: 375.0 });
    let sized = Camera::from_kitti_calib(&format!("S_rect_02: 1.224e+03 3.7e+02\n{p}"), "c.txt").unwrap();
    assert_eq!((sized.width, sized.height), (1224.0, 370.0));
    // An odometry sequence's calib.txt: P2 (the left colour camera).
    let odometry =
        Camera::from_kitti_calib("P0: 7 0 6 0 0 7 1 0 0 0 1 0\nP2: 718.9 0 607.2 45.4 0 718.9 185.2 -0.1 0 0 1 0.004\n", "c.txt");
    assert_eq!(odometry.unwrap(), Camera { f: 718.9, cx: 607.2, cy: 185.2, width: 1242.0, height: 375.0 });
    for bad in ["P_rect_02: 1 2 3", "P2: 1 0 2 0 0 1 3 0 0 0 1 nan", "P2: 0 0 2 0 0 1 3 0 0 0 1 0", "no camera here"] {
        let e = Camera::from_kitti_calib(bad, "c.txt").unwrap_err().to_string();
        assert!(e.starts_with("c.txt: ") && !e.contains('\n'), "{bad}: {e}");
    }
    assert!(Camera::from_kitti_calib(&format!("S_rect_02: 1242\n{p}"), "c.txt").is_err());
    assert!(Camera::from_kitti_calib(&format!("S_rect_02: -3 375\n{p}"), "c.txt").is_err());
}

#[test]
fn summary_is_mean_of_pair_means() {
    let pc1 = vec![[0.0f32, 0.0, 10.0]; 3];
    let cam = Camera::default();
    let a = PairResult::score("a", &[[0.0, 0.0, 0.0]], &[[0.0, 0.0, 0.0]], &pc1[..1], &cam).unwrap();
    let b = PairResult::score("b", &[[1.0, 0.0, 0.0]; 3], &[[0.0, 0.0, 0.0]; 3], &pc1, &cam).unwrap();
    let empty = PairResult::score("c", &[], &[], &[], &cam).unwrap();
    assert!(empty.metrics.epe3d.is_nan() && empty.metrics.epe3d_median.is_nan());
    assert_eq!((a.metrics.epe3d_median, b.metrics.epe3d_median), (0.0, 1.0));
    let s = EvalSummary::from_pairs(vec![a.clone(), b.clone(), empty]);
    assert_eq!((s.pairs, s.pairs_empty, s.mean.n), (3, 1, 4));
    assert!(close(s.mean.epe3d, 0.5)); // pooled per point would be 0.75
    assert!(close(s.mean.acc3d_relax, 0.5));
    // The median pools the points (0, 1, 1, 1); a mean of pair medians would be 0.5.
    assert_eq!(s.mean.epe3d_median, 1.0);
    let without_errors = EvalSummary::from_pairs(vec![PairResult::new("a", a.metrics), b]);
    assert!(without_errors.mean.epe3d_median.is_nan());
    let table = format_summary("test", &s);
    assert!(table.contains("EPE3D(m)") && table.contains("0.5000") && table.contains("mean over 2 pairs"), "{table}");
    let v: serde_json::Value = serde_json::from_str(&to_json(&s).unwrap()).unwrap();
    assert_eq!(v["mean"]["epe3d"], 0.5);
    assert!(v["per_pair"][2]["metrics"]["epe3d"].is_null());
    assert_eq!(v["mean"]["epe3d_median"], 1.0);
    assert!(v["per_pair"][0].get("epe3d").is_none(), "per-point errors are not written");
}

#[test]
fn median_of_odd_even_and_empty() {
    assert_eq!(median(&mut [3.0, 1.0, 2.0]), 2.0);
    assert_eq!(median(&mut [4.0, 1.0, 3.0, 2.0]), 2.5);
    assert_eq!(median(&mut [7.0]), 7.0);
    assert!(median(&mut []).is_nan());
}

#[test]
fn baselines_predict_zero_and_the_mean() {
    let gt = [[1.0f32, 0.0, 2.0], [3.0, 0.0, 0.0]];
    assert_eq!(Baseline::Zero.predict(&gt), vec![[0.0; 3]; 2]);
    assert_eq!(Baseline::MeanTranslation.predict(&gt), vec![[2.0, 0.0, 1.0]; 2]);
    assert!(Baseline::MeanTranslation.predict(&[]).is_empty());
}

#[test]
fn protocol_depth_and_ground() {
    let pc1 = vec![[0.0f32, 0.0, 34.0], [0.0, 0.0, 34.0], [0.0, -1.5, 10.0], [0.0, -1.5, 10.0], [0.0, 0.0, 36.0]];
    let gt = vec![[0.0f32, 0.0, 0.5], [0.0, 0.0, 1.5], [0.0, 0.0, 0.0], [0.0, 0.5, 0.0], [0.0, 0.0, -2.0]];
    assert_eq!(Protocol::FT3D.keep_indices(&pc1, &gt, None), vec![0, 2, 3]);
    // Ground needs both ends below −1.35 (row 3 ends at y = −1.0).
    assert_eq!(Protocol::KITTI.keep_indices(&pc1, &gt, None), vec![0, 3]);
    // KITTI drops points behind the sensor (either end at z <= 0), as on raw scans.
    let behind = [[0.0f32, 0.0, -5.0], [0.0, 0.0, 0.5], [0.0, 0.0, 2.0]];
    let moved = [[0.0f32, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 0.0, -1.0]];
    assert_eq!(Protocol::KITTI.keep_indices(&behind, &moved, None), vec![2]);
    assert_eq!(Protocol::FT3D.keep_indices(&behind, &moved, None), vec![0, 1, 2]);
    assert_eq!(Protocol::NONE.keep_indices(&pc1, &gt, Some(&[true, false, true, true, true])), vec![0, 2, 3, 4]);
}

fn write_npy(path: &Path, pts: &[[f32; 3]]) {
    let file = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut w = npyz::WriteOptions::new().default_dtype().shape(&[pts.len() as u64, 3]).writer(file).begin_nd().unwrap();
    w.extend(pts.iter().flatten().copied()).unwrap();
    w.finish().unwrap();
}

#[test]
fn discovers_hplflownet_layout() {
    let dir = tempfile::tempdir().unwrap();
    for (name, dz) in [("0000001", 1.0f32), ("0000000", 0.5)] {
        let d = dir.path().join("val").join(name);
        std::fs::create_dir_all(&d).unwrap();
        let pc1 = [[0.0f32, 0.0, 5.0], [1.0, 2.0, 3.0]];
        write_npy(&d.join("pc1.npy"), &pc1);
        write_npy(&d.join("pc2.npy"), &pc1.map(|p| [p[0], p[1], p[2] + dz]));
    }
    let pairs = discover_pairs(dir.path()).unwrap();
    assert_eq!(pairs.iter().map(|p| p.name()).collect::<Vec<_>>(), ["val/0000000", "val/0000001"]);
    let p = pairs[1].load().unwrap();
    assert_eq!(p.flow, vec![[0.0, 0.0, 1.0]; 2]);
    assert!(p.pc2_corresponds && p.frame == Frame::Net);
    let empty = tempfile::tempdir().unwrap();
    let msg = discover_pairs(empty.path()).unwrap_err().to_string();
    assert!(msg.contains("no scene-flow pairs found"), "{msg}");
}

#[test]
fn discovers_flownet3d_npz() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("000007.npz");
    let mut npz = npyz::npz::NpzWriter::create(&path).unwrap();
    let arrays: [(&str, Vec<f64>); 3] =
        [("pos1", vec![0.0, 0.0, 5.0, 1.0, 1.0, 6.0]), ("pos2", vec![0.0, 0.0, 5.5]), ("gt", vec![0.0, 0.0, 0.5, 0.1, 0.0, 0.0])];
    for (name, data) in arrays {
        let rows = data.len() as u64 / 3;
        let mut w = npz.array::<f64>(name, Default::default()).unwrap().default_dtype().shape(&[rows, 3]).begin_nd().unwrap();
        w.extend(data).unwrap();
        w.finish().unwrap();
    }
    let mut w = npz.array::<bool>("valid_mask1", Default::default()).unwrap().default_dtype().shape(&[2]).begin_nd().unwrap();
    w.extend([true, false]).unwrap();
    w.finish().unwrap();
    drop(npz);
    let pairs = discover_pairs(dir.path()).unwrap();
    assert_eq!(pairs.len(), 1);
    let p = pairs[0].load().unwrap();
    assert_eq!((p.pc1.len(), p.pc2.len()), (2, 1));
    assert_eq!(p.flow[1], [0.1, 0.0, 0.0]);
    assert_eq!(p.valid, Some(vec![true, false]));
    assert_eq!(Protocol::FT3D.apply(&p).pc1.len(), 1);
}

#[test]
fn discovers_simulated_sequence() {
    let dir = tempfile::tempdir().unwrap();
    let (velo, flow) = (dir.path().join("velodyne"), dir.path().join("flow"));
    std::fs::create_dir_all(&velo).unwrap();
    std::fs::create_dir_all(&flow).unwrap();
    let scan: Vec<u8> = [10.0f32, 2.0, -1.0, 0.5, 20.0, -3.0, 0.5, 0.1].iter().flat_map(|v| v.to_le_bytes()).collect();
    for k in 0..3 {
        std::fs::write(velo.join(format!("{k:06}.bin")), &scan).unwrap();
    }
    write_npy(&flow.join("000000.npy"), &[[1.0, 0.0, 0.0], [1.0, 0.1, 0.0]]);
    let raw: Vec<u8> = [1.0f32, 0.0, 0.0, 2.0, 0.0, 0.0].iter().flat_map(|v| v.to_le_bytes()).collect();
    std::fs::write(flow.join("000001.bin"), raw).unwrap();
    let pairs = discover_pairs(dir.path()).unwrap();
    assert_eq!(pairs.iter().map(|p| p.name()).collect::<Vec<_>>(), ["000000", "000001"]);
    let p = pairs[0].load().unwrap();
    assert_eq!((p.frame, p.pc1[0]), (Frame::Velodyne, [10.0, 2.0, -1.0]));
    let n = p.to_network_frame();
    assert_eq!((n.pc1[0], n.flow[1]), ([2.0, -1.0, 10.0], [0.1, 0.0, 1.0]));
    assert_eq!(pairs[1].load().unwrap().flow[1], [2.0, 0.0, 0.0]);
    // A bad .bin names the file and the cause.
    std::fs::write(velo.join("000000.bin"), [0u8; 1001]).unwrap();
    let msg = pairs[0].load().unwrap_err().to_string();
    assert!(msg.contains("000000.bin") && msg.contains("not a multiple of 16"), "{msg}");
}

/// A camera-0 pose: rotation about the camera's vertical axis (y) and a translation.
fn cam_pose(yaw: f64, t: [f64; 3]) -> crate::odometry::Rigid {
    crate::odometry::Rigid::translation(t).compose(&crate::odometry::Rigid::rot_y(yaw))
}

/// A Velodyne → camera-0 calibration like KITTI's (axes permuted, small offsets).
fn calib_tr() -> crate::odometry::Rigid {
    crate::odometry::Rigid::new([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]], [-0.01, -0.05, -0.29])
        .compose(&crate::odometry::Rigid::rot_z(0.01))
}

#[test]
fn ego_motion_flow_of_a_static_scene_is_the_known_motion() {
    // Static world points (camera-0 coordinates of frame 0), seen from two poses: in
    // frame k's Velodyne coordinates a world point X is Tr⁻¹ P_k⁻¹ X.
    let (tr, p_i, p_j) = (calib_tr(), cam_pose(0.02, [0.1, -0.03, 5.0]), cam_pose(0.07, [0.15, -0.05, 5.9]));
    let mut rng = crate::rng::SplitMix64::new(3);
    let mut u = |a: f64, b: f64| a + (b - a) * rng.next_f64();
    let world: Vec<[f64; 3]> = (0..200).map(|_| [u(-20.0, 20.0), u(-3.0, 1.0), u(0.0, 40.0)]).collect();
    let in_frame = |p: &crate::odometry::Rigid, x: &[f64; 3]| tr.inverse().compose(&p.inverse()).apply(*x);
    let x_i: Vec<[f32; 3]> = world.iter().map(|x| in_frame(&p_i, x).map(|v| v as f32)).collect();
    let x_j: Vec<[f64; 3]> = world.iter().map(|x| in_frame(&p_j, x)).collect();
    let flow = ego_motion::rigid_flow(&x_i, &ego_motion::static_point_motion(&tr, &p_i, &p_j));
    for k in 0..world.len() {
        for c in 0..3 {
            let want = x_j[k][c] - x_i[k][c] as f64;
            assert!((flow[k][c] as f64 - want).abs() < 1e-5, "point {k}: {:?} vs {:?}", flow[k], x_j[k]);
        }
    }
    // The same through discovery and loading: scan 1 plus its flow is scan 2, row by row.
    let dir = tempfile::tempdir().unwrap();
    let bin = |pts: &[[f32; 3]]| pts.iter().flat_map(|p| [p[0], p[1], p[2], 0.0]).flat_map(f32::to_le_bytes).collect::<Vec<u8>>();
    let x_j32: Vec<[f32; 3]> = x_j.iter().map(|p| p.map(|v| v as f32)).collect();
    std::fs::write(dir.path().join("000004.bin"), bin(&x_i)).unwrap();
    std::fs::write(dir.path().join("000005.bin"), bin(&x_j32)).unwrap();
    let poses: Vec<crate::io::Pose> = [cam_pose(0.0, [0.0; 3]); 4].iter().chain(&[p_i, p_j]).map(|p| p.to_matrix()).collect();
    crate::io::write_poses(&dir.path().join("poses.txt"), &poses).unwrap();
    let row = tr.to_kitti_row().map(|v| format!("{v:e}")).join(" ");
    std::fs::write(dir.path().join("calib.txt"), format!("P0: 1 0 0 0 0 1 0 0 0 0 1 0\nTr: {row}\n")).unwrap();
    let pairs = discover_pairs(dir.path()).unwrap();
    assert_eq!((pairs.len(), pairs[0].name(), pairs[0].ground_truth()), (1, "000004", GroundTruth::EgoMotion));
    let pair = pairs[0].load().unwrap();
    assert_eq!(pair.frame, Frame::Velodyne);
    for k in 0..world.len() {
        let moved = [0, 1, 2].map(|c| pair.pc1[k][c] + pair.flow[k][c]);
        assert!((0..3).all(|c| (moved[c] - pair.pc2[k][c]).abs() < 1e-4), "row {k}: {moved:?} vs {:?}", pair.pc2[k]);
    }
    // Too few poses: the error names poses.txt.
    crate::io::write_poses(&dir.path().join("poses.txt"), &poses[..5]).unwrap();
    let msg = discover_pairs(dir.path()).unwrap_err().to_string();
    assert!(msg.contains("poses.txt") && msg.contains("000005.bin"), "{msg}");
}

#[test]
fn kitti_odometry_zero_flow_median_is_the_forward_motion() {
    // A property of the data (about 0.86 m of forward motion a frame), not of weights.
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/kitti-00");
    let pairs = discover_pairs(&dir).unwrap();
    let names: Vec<&str> = pairs.iter().map(|p| p.name()).collect();
    assert_eq!(names, ["000000", "000001", "000002"]);
    assert!(pairs.iter().all(|p| p.ground_truth() == GroundTruth::EgoMotion));
    let pair = Protocol::KITTI.apply(&pairs[0].load().unwrap().to_network_frame());
    assert!(pair.pc1.len() > 10_000, "{} points kept", pair.pc1.len());
    let cam = Camera::default();
    let score = |b: Baseline| PairResult::score("0", &b.predict(&pair.flow), &pair.flow, &pair.pc1, &cam).unwrap().metrics;
    let (zero, shift) = (score(Baseline::Zero), score(Baseline::MeanTranslation));
    assert!((0.7..1.0).contains(&zero.epe3d_median), "zero-flow median {}", zero.epe3d_median);
    // Forward motion is net +z, so static points flow towards -z.
    let mean_z = pair.flow.iter().map(|f| f[2] as f64).sum::<f64>() / pair.flow.len() as f64;
    assert!(mean_z < -0.7, "mean flow z {mean_z}");
    assert!(shift.epe3d_median < 0.2 * zero.epe3d_median, "one translation: median {}", shift.epe3d_median);
}

#[test]
fn the_kitti_protocol_is_the_networks_lidar_region() {
    assert_eq!(Protocol::KITTI.region(), crate::scan_flow::Region::LIDAR);
    assert_eq!(Protocol::NONE.region(), crate::scan_flow::Region::ALL);
}
