//! The refinement stage on hard scenes, without the GPU: the network's flow
//! is stood in for by the truth plus noise (or is missing), as the stage
//! only ever sees arrays.

use halflow::odometry::Rigid;
use halflow::refine::{refine, EgoSource, Label, RefineOptions};
use halflow::rng::SplitMix64;
use halflow::scan_flow::read_velodyne_scan;

fn kitti(k: usize) -> Vec<[f32; 3]> {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("data/kitti-00/{k:06}.bin"));
    read_velodyne_scan(&path).unwrap()
}

fn moved(points: &[[f32; 3]], t: &Rigid) -> Vec<[f32; 3]> {
    points.iter().map(|p| t.apply(p.map(|v| v as f64)).map(|v| v as f32)).collect()
}

/// `truth` with 8 cm of noise per axis (about the network's error on static points).
fn noisy(truth: &[[f32; 3]], seed: u64) -> Vec<[f32; 3]> {
    let mut rng = SplitMix64::new(seed);
    truth.iter().map(|f| f.map(|v| v + 0.08 * (2.0 * rng.next_f64() as f32 - 1.0))).collect()
}

fn flow_of(points: &[[f32; 3]], t: &Rigid) -> Vec<[f32; 3]> {
    points.iter().zip(moved(points, t)).map(|(p, q)| [q[0] - p[0], q[1] - p[1], q[2] - p[2]]).collect()
}

fn median(mut v: Vec<f32>) -> f32 {
    v.sort_by(f32::total_cmp);
    v[v.len() / 2]
}

fn epe(a: &[[f32; 3]], b: &[[f32; 3]]) -> Vec<f32> {
    a.iter().zip(b).map(|(x, y)| (0..3).map(|k| (x[k] - y[k]).powi(2)).sum::<f32>().sqrt()).collect()
}

fn mean(v: &[f32]) -> f32 {
    v.iter().sum::<f32>() / v.len() as f32
}

fn all_finite(flow: &[[f32; 3]]) -> bool {
    flow.iter().all(|f| f.iter().all(|v| v.is_finite()))
}

/// The network only sees the paper's region: NaN elsewhere, as dense flow gives it.
fn in_region_only(pc1: &[[f32; 3]], flow: Vec<[f32; 3]>) -> Vec<[f32; 3]> {
    let r = halflow::scan_flow::Region::LIDAR;
    pc1.iter().zip(flow).map(|(p, f)| if r.keeps(*p) { f } else { [f32::NAN; 3] }).collect()
}

/// A KITTI-like step: 0.7 m forward (network z), a slight turn.
fn step() -> Rigid {
    Rigid::translation([0.02, 0.0, -0.7]).compose(&Rigid::new([[1.0, 0.0, 0.004], [0.0, 1.0, 0.0], [-0.004, 0.0, 1.0]], [0.0; 3]))
}

#[test]
fn the_same_scan_twice_has_no_flow() {
    let pc = kitti(0);
    let net = in_region_only(&pc, noisy(&vec![[0.0; 3]; pc.len()], 1));
    let out = refine(&pc, &pc, &net, None, &RefineOptions::default());
    assert!(all_finite(&out.flow));
    let size = median(out.flow.iter().map(|f| (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt()).collect());
    assert!(size <= 0.01, "median |flow| {size}");
    assert_eq!(out.ego.source, EgoSource::Registration);
}

#[test]
fn a_real_pair_and_its_reverse_give_inverse_motions() {
    let (pc1, pc2) = (kitti(0), kitti(1));
    let none = vec![[f32::NAN; 3]; pc1.len()];
    let forward = refine(&pc1, &pc2, &none, None, &RefineOptions::default());
    let none2 = vec![[f32::NAN; 3]; pc2.len()];
    let back = refine(&pc2, &pc1, &none2, None, &RefineOptions::default());
    let round = forward.ego.transform.compose(&back.ego.transform);
    assert!(round.translation_norm() < 0.02, "{round:?}");
    assert!(round.rotation_angle() < 0.1f64.to_radians());
    // The car moved 0.69 m forward (network -z for static points).
    assert!((forward.ego.transform.translation[2] + 0.69).abs() < 0.03, "{:?}", forward.ego.transform);
}

#[test]
fn every_point_gets_flow_and_static_points_follow_the_ego_motion() {
    let pc1 = kitti(1);
    let t = step();
    let pc2 = moved(&pc1, &t);
    let truth = flow_of(&pc1, &t);
    let net = in_region_only(&pc1, noisy(&truth, 2));
    let out = refine(&pc1, &pc2, &net, None, &RefineOptions::default());
    assert!(all_finite(&out.flow), "every finite point gets flow");
    assert_eq!(out.flow.len(), pc1.len());
    let e = epe(&out.flow, &truth);
    assert!(median(e.clone()) < 0.01, "median {}", median(e.clone()));
    let counts = out.label_counts();
    assert!(counts[Label::Static as usize] > pc1.len() * 9 / 10, "{counts:?}");
    assert!(out.notes.is_empty(), "{:?}", out.notes);
}

#[test]
fn half_of_pc2_gone_still_registers() {
    let pc1 = kitti(2);
    let t = step();
    let pc2: Vec<[f32; 3]> = moved(&pc1, &t).into_iter().step_by(2).collect();
    let truth = flow_of(&pc1, &t);
    let net = in_region_only(&pc1, noisy(&truth, 3));
    let out = refine(&pc1, &pc2, &net, None, &RefineOptions::default());
    let e = epe(&rigid_flow(&pc1, &out.ego.transform), &truth);
    assert!(median(e.clone()) < 0.02, "{}", median(e));
}

fn rigid_flow(points: &[[f32; 3]], t: &Rigid) -> Vec<[f32; 3]> {
    flow_of(points, t)
}

/// Two long walls and a floor along z: nothing fixes the motion along the corridor.
fn corridor() -> Vec<[f32; 3]> {
    let mut pts = Vec::new();
    for i in 0..400 {
        for j in 0..20 {
            let z = i as f32 * 0.1 - 20.0;
            let h = j as f32 * 0.15 - 1.5;
            pts.push([-3.0, h, z]);
            pts.push([3.0, h, z]);
            pts.push([j as f32 * 0.3 - 3.0, -1.7, z]);
        }
    }
    pts
}

#[test]
fn a_corridor_keeps_the_networks_motion_along_it_with_a_note() {
    let pc1 = corridor();
    let t = Rigid::translation([0.05, 0.0, -0.8]);
    let pc2 = moved(&pc1, &t);
    let truth = flow_of(&pc1, &t);
    // The network's guess along the corridor: 0.75 m where the truth is 0.8.
    let guess = vec![[0.0, 0.0, -0.75]; pc1.len()];
    let out = refine(&pc1, &pc2, &guess, None, &RefineOptions::default());
    assert!(all_finite(&out.flow));
    assert!(out.ego.degenerate >= 1, "{:?}", out.ego);
    assert!(out.notes.iter().any(|n| n.contains("unconstrained")), "{:?}", out.notes);
    let along = out.ego.transform.translation[2];
    assert!((along + 0.75).abs() < 0.02, "kept the guess along the corridor: {along}");
    // Across it the walls fix the motion.
    assert!((out.ego.transform.translation[0] - 0.05).abs() < 0.01, "{:?}", out.ego.transform);
    let _ = truth;
}

#[test]
fn a_ten_metre_jump_registers_from_the_networks_guess_and_falls_back_without_one() {
    let pc1 = kitti(0);
    let t = Rigid::translation([0.0, 0.0, -10.0]);
    let pc2 = moved(&pc1, &t);
    let truth = flow_of(&pc1, &t);
    let net = in_region_only(&pc1, noisy(&truth, 4));
    let out = refine(&pc1, &pc2, &net, None, &RefineOptions::default());
    assert!((out.ego.transform.translation[2] + 10.0).abs() < 0.02, "{:?}", out.ego);
    // Without the network the registration from no motion cannot find 10 m.
    let none = vec![[f32::NAN; 3]; pc1.len()];
    let lost = refine(&pc1, &pc2, &none, None, &RefineOptions::default());
    assert!(all_finite(&lost.flow));
    assert!(lost.ego.source != EgoSource::Registration || (lost.ego.transform.translation[2] + 10.0).abs() < 0.05);
    if lost.ego.source != EgoSource::Registration {
        assert_eq!(lost.notes.len(), 1, "{:?}", lost.notes);
    }
}

#[test]
fn no_overlap_falls_back_with_one_note() {
    let pc1 = kitti(3);
    let far = Rigid::translation([500.0, 0.0, 0.0]);
    let pc2 = moved(&pc1, &far);
    let net = vec![[0.0, 0.0, -0.7]; pc1.len()];
    let out = refine(&pc1, &pc2, &net, None, &RefineOptions::default());
    assert!(all_finite(&out.flow));
    assert_eq!(out.ego.source, EgoSource::NetworkFit);
    assert!(out.notes.iter().any(|n| n.contains("not trustworthy")), "{:?}", out.notes);
    assert!(out.objects.is_empty());
}

/// A street where most points are on moving boxes and the static backdrop
/// (a floor and a wall) fixes nothing along the street: the registration
/// follows the movers (nothing in the scans says otherwise). The output
/// stays finite and the movers' flow is right.
#[test]
fn most_points_moving_gives_finite_flow() {
    let mut pc1 = Vec::new();
    let mut truth = Vec::new();
    let ego = Rigid::translation([0.0, 0.0, -0.5]);
    for i in 0..120 {
        for j in 0..30 {
            let z = i as f32 * 0.25 + 2.0;
            pc1.push([j as f32 * 0.4 - 6.0, -1.7, z]);
            pc1.push([-7.0, j as f32 * 0.1 - 1.6, z]);
        }
    }
    let statics = pc1.len();
    // Boxes 4 x 1.5 x 2 m, all moving 1 m forward against the sensor.
    for b in 0..12 {
        let (x0, z0) = ((b % 3) as f32 * 3.5 - 4.0, (b / 3) as f32 * 7.0 + 5.0);
        for i in 0..40 {
            for j in 0..30 {
                let (x, h) = (x0 + (j % 15) as f32 * 0.1, -1.6 + (j / 15) as f32 * 0.7 + i as f32 * 0.02);
                pc1.push([x, h, z0]);
                pc1.push([x0, h, z0 + i as f32 * 0.1]);
            }
        }
    }
    let object = Rigid::translation([0.0, 0.0, 1.0]).compose(&ego);
    for (k, p) in pc1.iter().enumerate() {
        let t = if k < statics { &ego } else { &object };
        let q = t.apply(p.map(|v| v as f64));
        truth.push([0, 1, 2].map(|i| (q[i] - p[i] as f64) as f32));
    }
    let pc2: Vec<[f32; 3]> = pc1.iter().zip(&truth).map(|(p, f)| [p[0] + f[0], p[1] + f[1], p[2] + f[2]]).collect();
    assert!(pc1.len() - statics > statics, "most points move");
    let net = noisy(&truth, 5);
    let out = refine(&pc1, &pc2, &net, None, &RefineOptions::default());
    assert!(all_finite(&out.flow));
    let movers = mean(&epe(&out.flow[statics..], &truth[statics..]));
    assert!(movers < 0.05, "{movers}");
    assert_eq!(out.flow.len(), pc1.len());
}

#[test]
fn refinement_is_deterministic() {
    let (pc1, pc2) = (kitti(0), kitti(1));
    let t = step();
    let net = in_region_only(&pc1, noisy(&flow_of(&pc1, &t), 6));
    let a = refine(&pc1, &pc2, &net, None, &RefineOptions::default());
    let b = refine(&pc1, &pc2, &net, None, &RefineOptions::default());
    assert_eq!(
        a.flow.iter().map(|f| f.map(f32::to_bits)).collect::<Vec<_>>(),
        b.flow.iter().map(|f| f.map(f32::to_bits)).collect::<Vec<_>>()
    );
    assert_eq!(a.labels, b.labels);
}
