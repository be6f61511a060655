use halflow::kernels::matmul::{
    matmul, matmul_cpu, matmul_maxpool, matmul_maxpool_cpu, pack_weights, variant_for, MatmulShape, Variant, Weights,
};

use halflow::gpu::Gpu;

use crate::{buffer_gpu, gpu, portable_gpu, random_f32};

/// `matmul` on `g`: the outputs plus one sentinel row (NaN-filled before).
fn run_matmul(g: &Gpu, s: MatmulShape, x: &[f32], w: &[f32], b: Option<&[f32]>) -> Vec<f32> {
    let (cin, cout) = (s.cin as usize, s.cout as usize);
    let (bx, bw) = (g.upload("x", x), g.upload("w", &pack_weights(w, cin, cout)));
    let bb = b.map(|b| g.upload("b", b));
    let n = s.rows as usize * cout;
    let by = g.upload("y", &vec![f32::NAN; n + cout]);
    g.run_actions(&matmul(g, s, &bx, Weights::Buffer(&bw), bb.as_ref(), &by).unwrap()).unwrap();
    g.read(&by, n + cout).unwrap()
}

/// Bit-for-bit equality (NaN sentinels included) of two kernel variants.
fn assert_same_bits(what: &str, a: &[f32], b: &[f32]) {
    let first = a.iter().zip(b).position(|(x, y)| x.to_bits() != y.to_bits());
    assert!(first.is_none(), "{what}: the kernel variants differ at {first:?}");
}

/// The kernel each test device runs for `s`: the default device's differs
/// from the others' only where it has subgroups of 8 (textures on).
fn variants(s: MatmulShape, pool_k: Option<u32>) -> [Variant; 3] {
    [gpu(), buffer_gpu(), portable_gpu()].map(|g| variant_for(g, s, pool_k))
}

/// Runs the GPU matmul and compares every output with the CPU reference. The
/// output buffer starts as NaN and is one row longer than needed: an output the
/// kernel skips stays NaN and fails, a write past the end changes the sentinel.
fn check(rows: usize, cin: usize, cout: usize, relu: bool, with_bias: bool, seed: u64) {
    let x = random_f32(seed, rows * cin, -1.0, 1.0);
    let w = random_f32(seed + 1, cin * cout, -1.0, 1.0);
    let b = random_f32(seed + 2, cout, -0.5, 0.5);
    let n = rows * cout;
    let s = MatmulShape { rows: rows as u32, cin: cin as u32, cout: cout as u32, relu };
    let bias = with_bias.then_some(&b[..]);
    let got = run_matmul(gpu(), s, &x, &w, bias);
    let at = format!("matmul {s:?} {:?}", variants(s, None));
    assert_same_bits(&at, &got, &run_matmul(buffer_gpu(), s, &x, &w, bias));
    assert_same_bits(&at, &got, &run_matmul(portable_gpu(), s, &x, &w, bias));
    let want = matmul_cpu(&x, &w, bias, rows, cin, cout, relu);
    // Error scale per output: the sum of |x_i w_i| (+|bias|); accumulation-order
    // (and FMA) differences grow at most like sqrt(cin) ulps of it.
    let ax: Vec<f32> = x.iter().map(|v| v.abs()).collect();
    let aw: Vec<f32> = w.iter().map(|v| v.abs()).collect();
    let ab: Vec<f32> = b.iter().map(|v| v.abs()).collect();
    let scale = matmul_cpu(&ax, &aw, Some(&ab), rows, cin, cout, false);
    let tol_per_unit = 4e-7 * (cin as f32).sqrt();
    for i in 0..n {
        let d = (got[i] - want[i]).abs();
        assert!(
            d <= tol_per_unit * (1.0 + scale[i]),
            "matmul {s:?} bias={with_bias}: y[{}][{}] = {} want {} (|d| {d})",
            i / cout,
            i % cout,
            got[i],
            want[i]
        );
    }
    assert!(got[n..].iter().all(|v| v.is_nan()), "matmul {s:?} wrote past rows x cout");
}

#[test]
fn matmul_awkward_shapes() {
    check(1, 1, 1, false, false, 1);
    check(1, 1, 1, true, true, 2);
    check(5, 3, 3, true, true, 3);
    check(7, 1027, 3, false, true, 4);
    check(13, 259, 5, true, false, 5);
    check(9, 6, 12, false, true, 6); // cout4 = 3: odd number of vec4 columns
    check(3, 2, 20, true, true, 7);
    check(1, 1027, 512, true, true, 8);
    check(33, 643, 256, false, false, 9);
    check(30, 387, 129, true, true, 10);
}

/// Where the default device reads operands from textures (lavapipe), the
/// shapes that reach the texture kernel do: cin of one texel, a round of 8
/// texels plus a remainder, whole rounds; x and W over several texture rows,
/// ending inside a row and exactly at its end; layers narrower than 8 vec4
/// columns, whose lanes split into row sets (16 channels: 2 sets of 4, 8: 4 of
/// 2, 3: 8 of 1), with the last tile's sets partly or wholly past the end.
#[test]
fn matmul_texture_kernel_shapes() {
    let on = gpu().textures && gpu().subgroup_size == Some(8);
    for (i, &(rows, cin, cout)) in [
        (5, 4, 3),
        (1000, 36, 20),
        (256, 32, 64),
        (777, 64, 129),
        (300, 512, 256),
        (70, 260, 8),
        (17, 1028, 7),
        (4099, 16, 16),
        (333, 128, 3),
        (1000, 64, 8),
        (97, 48, 13),
    ]
    .iter()
    .enumerate()
    {
        let s = MatmulShape { rows, cin, cout, relu: i % 2 == 0 };
        if on {
            assert_eq!(variant_for(gpu(), s, None), Variant::Texture, "{s:?}");
            assert_eq!(variant_for(buffer_gpu(), s, None), Variant::Subgroup, "{s:?}");
        }
        check(rows as usize, cin as usize, cout as usize, i % 2 == 0, i % 3 != 1, 400 + i as u64);
    }
    // Pooled: k within one chunk, over several chunks, with a short last chunk.
    for (i, &(groups, k, cin, cout)) in [(100, 8, 4, 12), (33, 24, 36, 40), (9, 64, 128, 36), (7, 33, 8, 16)].iter().enumerate() {
        let s = MatmulShape { rows: (groups * k) as u32, cin: cin as u32, cout: cout as u32, relu: true };
        if on {
            assert_eq!(variant_for(gpu(), s, Some(k as u32)), Variant::Texture, "{s:?}");
        }
        check_pooled(groups, k, cin, cout, true, i != 1, 420 + i as u64);
    }
}

#[test]
fn matmul_relu_and_bias_combinations() {
    for (i, (relu, bias)) in [(false, false), (false, true), (true, false), (true, true)].into_iter().enumerate() {
        check(67, 35, 32, relu, bias, 20 + i as u64);
    }
}

#[test]
fn matmul_network_shapes() {
    // (rows, cin, cout) of the set-conv, cost-volume and upconv layers (ft3d preset).
    for (i, &(rows, cin, cout)) in [
        (65536, 6, 16),
        (65536, 16, 32),
        (24576, 35, 32),
        (24576, 32, 64),
        (4096, 67, 64),
        (8192, 266, 256),
        (8192, 256, 128),
        (1536, 515, 256),
        (2048, 160, 256),
        (64, 1027, 512),
        (2048, 128, 3),
    ]
    .iter()
    .enumerate()
    {
        check(rows, cin, cout, i % 3 != 2, i % 2 == 0, 100 + i as u64);
    }
}

#[test]
fn matmul_two_cloud_layer0_rows() {
    // Both clouds' layer-0 groups at once: 2 x 8192 x 32 = 524,288 rows, 16 -> 32.
    // (The 2-D fold needs over 4M blocks, more than a 128 MiB binding holds here.)
    check(524_288, 16, 32, true, true, 200);
}

#[test]
fn matmul_rejects_short_buffers() {
    let g = gpu();
    let small = g.storage("small", 16);
    let s = MatmulShape { rows: 10, cin: 3, cout: 4, relu: false };
    let err = matmul(g, s, &small, Weights::Buffer(&small), None, &small).err().expect("short buffers must be refused");
    assert!(err.to_string().contains("matmul x"), "{err}");
}

/// `matmul_maxpool` on `g`: the outputs plus one sentinel row.
fn run_pooled(g: &Gpu, s: MatmulShape, k: usize, x: &[f32], w: &[f32], b: Option<&[f32]>) -> Vec<f32> {
    let (cin, cout) = (s.cin as usize, s.cout as usize);
    let (bx, bw) = (g.upload("x", x), g.upload("w", &pack_weights(w, cin, cout)));
    let bb = b.map(|b| g.upload("b", b));
    let n = s.rows as usize / k * cout;
    let by = g.upload("y", &vec![f32::NAN; n + cout]);
    g.run_actions(&matmul_maxpool(g, s, k as u32, &bx, Weights::Buffer(&bw), bb.as_ref(), &by).unwrap()).unwrap();
    g.read(&by, n + cout).unwrap()
}

fn check_pooled(groups: usize, k: usize, cin: usize, cout: usize, relu: bool, with_bias: bool, seed: u64) {
    let rows = groups * k;
    let x = random_f32(seed, rows * cin, -1.0, 1.0);
    let w = random_f32(seed + 1, cin * cout, -1.0, 1.0);
    let b = random_f32(seed + 2, cout, -0.5, 0.5);
    let n = groups * cout;
    let s = MatmulShape { rows: rows as u32, cin: cin as u32, cout: cout as u32, relu };
    let got = run_pooled(gpu(), s, k, &x, &w, with_bias.then_some(&b[..]));
    let at = format!("matmul_maxpool {s:?} k={k} {:?}", variants(s, Some(k as u32)));
    for other in [buffer_gpu(), portable_gpu()] {
        assert_same_bits(&at, &got, &run_pooled(other, s, k, &x, &w, with_bias.then_some(&b[..])));
    }
    let want = matmul_maxpool_cpu(&x, &w, with_bias.then_some(&b[..]), rows, k, cin, cout, relu);
    // |max(a) - max(b)| <= max |a - b|: the matmul's bound, with the largest scale.
    let tol = 4e-7 * (cin as f32).sqrt() * (1.0 + cin as f32 + 0.5);
    for i in 0..n {
        assert!(
            (got[i] - want[i]).abs() <= tol,
            "matmul_maxpool {s:?} k={k}: y[{}][{}] = {} want {}",
            i / cout,
            i % cout,
            got[i],
            want[i]
        );
    }
    assert!(got[n..].iter().all(|v| v.is_nan()), "matmul_maxpool {s:?} wrote past groups x cout");
}

#[test]
fn matmul_maxpool_matches_matmul_then_maxpool() {
    check_pooled(1, 1, 1, 1, false, false, 300);
    check_pooled(3, 5, 7, 3, true, true, 301); // k not a multiple of the 4-row block
    check_pooled(7, 6, 35, 12, false, true, 302);
    check_pooled(4096, 32, 16, 32, true, true, 303); // layer 0, both clouds
    check_pooled(2048, 24, 32, 64, true, true, 304); // layer 1
    check_pooled(64, 16, 128, 256, true, true, 305); // layer 3
    check_pooled(16, 8, 256, 512, false, false, 306); // layer 4
    check_pooled(5, 17, 9, 40, true, true, 307); // k just past one 16-row chunk, cin past a chunk of 8
    check_pooled(9, 64, 19, 36, false, true, 308); // kitti's K = 64: four chunks
                                                   // Several whole groups per tile, the last tile short (groups past the end not stored).
    check_pooled(7, 8, 64, 40, true, true, 309); // 4 per 32-row tile
    check_pooled(13, 16, 32, 16, true, true, 310); // 2 per tile
    check_pooled(10, 4, 12, 8, false, true, 311); // 8 per tile
    check_pooled(5, 12, 20, 36, true, false, 312); // two chunks of 8 rows, the second short
    check_pooled(300, 24, 32, 64, true, true, 314); // layer 1 (K = 24): three chunks of 8
    check_pooled(1023, 8, 128, 128, true, true, 313); // up_sa_layer1_folw's last layer, one group short
}

#[test]
fn matmul_maxpool_rejects_partial_groups() {
    let g = gpu();
    let buf = g.storage("buf", 4096);
    let s = MatmulShape { rows: 10, cin: 1, cout: 1, relu: false };
    assert!(matmul_maxpool(g, s, 4, &buf, Weights::Buffer(&buf), None, &buf).is_err());
}
