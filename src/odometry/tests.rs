use super::*;
use crate::rng::SplitMix64;

fn random_rotation(rng: &mut SplitMix64) -> Rigid {
    // Uniform unit quaternion (Shoemake).
    let (u1, u2, u3) = (rng.next_f64(), rng.next_f64(), rng.next_f64());
    let tau = std::f64::consts::TAU;
    let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
    let (w, x, y, z) = (a * (tau * u2).sin(), a * (tau * u2).cos(), b * (tau * u3).sin(), b * (tau * u3).cos());
    Rigid::new(
        [
            [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
            [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
            [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)],
        ],
        [0.0; 3],
    )
}

fn random_points(rng: &mut SplitMix64, n: usize, scale: f64) -> Vec<[f32; 3]> {
    (0..n).map(|_| [0; 3].map(|_: i32| ((rng.next_f64() * 2.0 - 1.0) * scale) as f32)).collect()
}

fn transform(t: &Rigid, pts: &[[f32; 3]]) -> Vec<[f32; 3]> {
    pts.iter().map(|p| t.apply([p[0] as f64, p[1] as f64, p[2] as f64]).map(|v| v as f32)).collect()
}

fn max_diff(a: &Rigid, b: &Rigid) -> f64 {
    let (ma, mb) = (a.to_matrix(), b.to_matrix());
    (0..3).flat_map(|i| (0..4).map(move |j| (i, j))).map(|(i, j)| (ma[i][j] - mb[i][j]).abs()).fold(0.0, f64::max)
}

#[test]
fn rigid_compose_inverse_roundtrip() {
    let mut rng = SplitMix64::new(1);
    let mut a = random_rotation(&mut rng);
    a.translation = [1.0, -2.0, 3.0];
    assert!(max_diff(&a.compose(&a.inverse()), &Rigid::identity()) < 1e-12);
    let row = a.to_kitti_row();
    assert!(max_diff(&Rigid::from_kitti_row(&row), &a) == 0.0);
    // compose applies the right operand first.
    let b = Rigid::translation([0.5, 0.0, 0.0]);
    let p = a.compose(&b).apply([1.0, 2.0, 3.0]);
    let q = a.apply(b.apply([1.0, 2.0, 3.0]));
    assert!((0..3).all(|i| (p[i] - q[i]).abs() < 1e-12));
}

#[test]
fn kabsch_recovers_random_transform_exactly() {
    let mut rng = SplitMix64::new(7);
    for _ in 0..5 {
        let mut t = random_rotation(&mut rng);
        t.translation = [rng.next_f64() * 10.0 - 5.0, rng.next_f64() * 4.0, -rng.next_f64()];
        let src = random_points(&mut rng, 500, 20.0);
        let dst = transform(&t, &src);
        let fit = kabsch(&src, &dst, None).unwrap();
        // dst was rounded to f32 (relative 6e-8 of ~25 m); the fit itself is exact in f64.
        assert!(max_diff(&fit, &t) < 1e-6, "{}", max_diff(&fit, &t));
    }
    // With data that is exact in f32 (a rotation by 90° about z and integer shift) the
    // recovery is exact to 1e-9.
    let t = Rigid::rot_z(std::f64::consts::FRAC_PI_2).compose(&Rigid::translation([3.0, -1.0, 2.0]));
    let src: Vec<[f32; 3]> = random_points(&mut rng, 200, 10.0).iter().map(|p| p.map(|v| v.round())).collect();
    let dst = transform(&t, &src);
    let fit = kabsch(&src, &dst, None).unwrap();
    assert!(max_diff(&fit, &t) < 1e-9, "{}", max_diff(&fit, &t));
}

#[test]
fn kabsch_never_returns_a_reflection() {
    let mut rng = SplitMix64::new(3);
    let src = random_points(&mut rng, 100, 5.0);
    let mirrored: Vec<[f32; 3]> = src.iter().map(|p| [p[0], p[1], -p[2]]).collect();
    let fit = kabsch(&src, &mirrored, None).unwrap();
    let m = fit.to_matrix();
    let det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
    assert!((det - 1.0).abs() < 1e-9, "det {det}");
}

#[test]
fn kabsch_rejects_bad_input() {
    let a = [[0.0f32, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]];
    assert!(kabsch(&a, &a[..2], None).is_err());
    assert!(kabsch(&a, &a, Some(&[1.0, 1.0])).is_err());
    assert!(kabsch(&a, &a, Some(&[1.0, -1.0, 1.0])).is_err());
    assert!(kabsch(&a, &a, Some(&[0.0, 0.0, 0.0])).is_err());
    let msg = kabsch(&a, &a, None).unwrap_err().to_string();
    assert!(msg.contains("collinear"), "{msg}");
}

#[test]
fn cauchy_beats_plain_with_gross_outliers() {
    let mut rng = SplitMix64::new(11);
    let mut t = random_rotation(&mut rng);
    t.translation = [0.8, 0.1, -0.05];
    let src = random_points(&mut rng, 2000, 15.0);
    let mut dst = transform(&t, &src);
    for (i, d) in dst.iter_mut().enumerate() {
        if i % 100 == 0 {
            // 1 % gross outliers, 3-8 m off.
            for v in d.iter_mut() {
                *v += (3.0 + 5.0 * rng.next_f64()) as f32;
            }
        }
    }
    let plain = solve(&src, &dst, Solver::Plain).unwrap();
    let robust = solve(&src, &dst, Solver::cauchy_default()).unwrap();
    let (ep, er) = (max_diff(&plain, &t), max_diff(&robust, &t));
    assert!(ep > 1e-2, "plain error {ep}");
    assert!(er < ep / 100.0, "plain {ep} cauchy {er}");
}

#[test]
fn increment_from_gt_flow_is_the_pose_increment() {
    // T_k and T_{k+1}: world_from_sensor poses; static flow f = T_{k+1}⁻¹ T_k p − p.
    let mut rng = SplitMix64::new(5);
    let tk = Rigid::rot_z(0.3).compose(&Rigid::translation([10.0, 5.0, 0.2]));
    let tk1 = tk.compose(&Rigid::rot_z(0.02)).compose(&Rigid::translation([1.0, 0.01, 0.0]));
    let pts = random_points(&mut rng, 300, 20.0);
    let moved = transform(&tk1.inverse().compose(&tk), &pts);
    let flow: Vec<[f32; 3]> = pts.iter().zip(&moved).map(|(p, q)| [q[0] - p[0], q[1] - p[1], q[2] - p[2]]).collect();
    let inc = increment_from_flow(&pts, &flow, None, Solver::Plain).unwrap();
    let want = tk.inverse().compose(&tk1);
    assert!(max_diff(&inc, &want) < 1e-5, "{}", max_diff(&inc, &want));
    // Chaining increments reproduces poses relative to the first.
    let poses = [tk, tk1, tk1.compose(&Rigid::translation([1.0, 0.0, 0.0]))];
    let rel = relative_to_first(&poses);
    let chained = chain_increments(&increments_of(&poses));
    assert_eq!(chained.len(), 3);
    assert!(max_diff(&chained[0], &Rigid::identity()) == 0.0);
    for (a, b) in chained.iter().zip(&rel) {
        assert!(max_diff(a, b) < 1e-12);
    }
}

#[test]
fn camera_frame_conversion_matches_kitti_fixture() {
    // Fixture README: ego-motion of frame j in frame i's Velodyne coords = Tr⁻¹ P_i⁻¹ P_j Tr.
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/fixtures/kitti-odometry-00");
    let Ok(poses_txt) = std::fs::read_to_string(format!("{dir}/poses.txt")) else {
        eprintln!("fixture not found, skipped");
        return;
    };
    let row = |line: &str| -> [f64; 12] {
        let v: Vec<f64> = line.split_whitespace().map(|x| x.parse().unwrap()).collect();
        v.try_into().unwrap()
    };
    let cam: Vec<Rigid> = poses_txt.lines().map(|l| Rigid::from_kitti_row(&row(l))).collect();
    let calib = std::fs::read_to_string(format!("{dir}/calib.txt")).unwrap();
    let tr_line = calib.lines().find_map(|l| l.strip_prefix("Tr:")).unwrap();
    let tr = Rigid::from_kitti_row(&row(tr_line));
    let velo = to_sensor_frame(&cam, &tr);
    let inc = increments_of(&velo);
    let want = tr.inverse().compose(&cam[0].inverse()).compose(&cam[1]).compose(&tr);
    // KITTI's Tr rotation is orthonormal only to ~1e-7, so Tr · Tr⁻¹ (inverse by
    // transpose) is the identity only to that.
    assert!(max_diff(&inc[0], &want) < 1e-6, "{}", max_diff(&inc[0], &want));
    // Forward motion along Velodyne x, about 0.86 m per frame.
    assert!((inc[0].translation[0] - 0.86).abs() < 0.02, "{:?}", inc[0].translation);
    let back = to_camera_frame(&velo, &tr);
    for (a, b) in back.iter().zip(&cam) {
        assert!(max_diff(a, b) < 1e-6);
    }
}
