use halflow::gpu::Gpu;
use halflow::kernels::dist2;
use halflow::kernels::fps::{fps, fps_cpu, FpsShape};

use crate::{gpu, portable_gpu, random_f32};

/// Relative gap under which two distances count as a near-tie that a GPU with
/// fused multiply-add may resolve differently from the CPU.
const NEAR_TIE: f32 = 1e-5;

fn run_fps(g: &Gpu, s: FpsShape, xyz: &[f32]) -> Vec<u32> {
    let bx = g.upload("xyz", xyz);
    // A sentinel fill: an index the kernel never wrote cannot pass for a real one.
    let bi = g.upload("idx", &vec![0xDEAD_BEEFu32; (s.batch * s.m) as usize]);
    let steps = fps(g, s, &bx, &bi).unwrap();
    g.run(&steps.iter().collect::<Vec<_>>()).unwrap();
    g.read(&bi, (s.batch * s.m) as usize).unwrap()
}

/// `fps` on the default device and on the one without subgroups: where the
/// default runs the subgroup kernel (lavapipe), both kernels must give the
/// same picks.
fn run_both(s: FpsShape, xyz: &[f32]) -> Vec<u32> {
    let got = run_fps(gpu(), s, xyz);
    let barriers = run_fps(portable_gpu(), s, xyz);
    assert_eq!(got, barriers, "{s:?}: the subgroup and workgroup kernels pick differently");
    got
}

/// Replays the GPU's picks on the CPU: every pick must be the farthest point
/// (lowest index on exact ties). A differing pick is accepted only at a
/// near-tie; then the rest of the sequence is checked by distance along the
/// GPU's own path. Without near-ties the result must equal `fps_cpu` exactly.
fn check(s: FpsShape, xyz: &[f32]) {
    let got = run_both(s, xyz);
    let want = fps_cpu(xyz, s.batch as usize, s.n as usize, s.m as usize).unwrap();
    let (n, m) = (s.n as usize, s.m as usize);
    let mut diverged = false;
    for b in 0..s.batch as usize {
        let pts = &xyz[b * n * 3..(b + 1) * n * 3];
        let picks = &got[b * m..(b + 1) * m];
        assert_eq!(picks[0], 0, "{s:?} cloud {b}: must start at index 0");
        let mut best = vec![f32::INFINITY; n];
        let mut last = 0usize;
        for (step, &pick) in picks.iter().enumerate().skip(1) {
            assert!((pick as usize) < n, "{s:?} cloud {b} step {step}: index {pick:#x} out of range");
            let mut far = (-1.0f32, 0usize);
            for j in 0..n {
                best[j] = best[j].min(dist2(&pts[last * 3..last * 3 + 3], &pts[j * 3..j * 3 + 3]));
                if best[j] > far.0 {
                    far = (best[j], j);
                }
            }
            let p = pick as usize;
            if p != far.1 {
                let gap = far.0 - best[p];
                assert!(
                    gap > 0.0 && gap <= NEAR_TIE * far.0,
                    "{s:?} cloud {b} step {step}: picked {p} at {} but {} is at {} (exact ties go to the lower index)",
                    best[p],
                    far.1,
                    far.0
                );
                diverged = true;
            }
            last = p;
        }
    }
    if !diverged {
        assert_eq!(got, want, "{s:?}");
    }
}

fn cloud(seed: u64, s: FpsShape) -> Vec<f32> {
    random_f32(seed, (s.batch * s.n * 3) as usize, -20.0, 20.0)
}

#[test]
fn fps_real_sizes_two_clouds() {
    for (i, (n, m)) in [(2048, 1024), (4096, 1024), (1024, 256), (256, 64), (64, 16)].into_iter().enumerate() {
        let s = FpsShape { batch: 2, n, m };
        check(s, &cloud(10 + i as u64, s));
    }
}

#[test]
fn fps_largest_supported_cloud() {
    let s = FpsShape { batch: 1, n: 8192, m: 2048 };
    check(s, &cloud(20, s));
}

#[test]
fn fps_ties_go_to_the_lower_index() {
    // 8 distinct positions, each repeated: after those 8, every distance is 0 and the
    // pick must be index 0 again and again.
    let corners: Vec<[f32; 3]> = (0..8).map(|c| [(c & 1) as f32, ((c >> 1) & 1) as f32, (c >> 2) as f32]).collect();
    let xyz: Vec<f32> = (0..1000).flat_map(|i| corners[(i * 7 + i / 8) % 8]).collect();
    let s = FpsShape { batch: 1, n: 1000, m: 40 };
    check(s, &xyz);
    let got = run_fps(gpu(), s, &xyz);
    assert!(got[8..].iter().all(|&i| i == 0), "after the distinct points every pick is 0: {got:?}");

    // An integer grid: distances are exact and equal in many directions.
    let grid: Vec<f32> = (0..4096).flat_map(|i| [(i % 16) as f32, ((i / 16) % 16) as f32, (i / 256) as f32]).collect();
    check(FpsShape { batch: 2, n: 2048, m: 1024 }, &grid);
    check(FpsShape { batch: 1, n: 4096, m: 1024 }, &grid);

    // All points identical.
    check(FpsShape { batch: 2, n: 300, m: 7 }, &vec![1.5; 2 * 300 * 3]);
}

#[test]
fn fps_single_point_and_full_sample() {
    check(FpsShape { batch: 1, n: 1, m: 1 }, &[1.0, 2.0, 3.0]);
    let s = FpsShape { batch: 2, n: 300, m: 300 };
    check(s, &cloud(30, s));
}

#[test]
fn fps_rejects_bad_shapes() {
    let g = gpu();
    let buf = g.storage("buf", 1 << 20);
    for (s, what) in [
        (FpsShape { batch: 1, n: 10, m: 11 }, "cannot sample"),
        (FpsShape { batch: 1, n: 10, m: 0 }, "cannot sample"),
        (FpsShape { batch: 1, n: 9000, m: 10 }, "at most"),
        (FpsShape { batch: 1, n: 100000, m: 10 }, "at most"),
    ] {
        let err = fps(g, s, &buf, &buf).err().expect("bad shape must be refused");
        assert!(err.to_string().contains(what), "{s:?}: {err}");
    }
    let small = g.storage("small", 16);
    let err = fps(g, FpsShape { batch: 1, n: 100, m: 10 }, &small, &buf).err().expect("short buffer");
    assert!(err.to_string().contains("fps xyz"), "{err}");
}
