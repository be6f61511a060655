use halflow::kernels::attention::{attention, attention_cpu};

use crate::{gpu, random_f32};

fn check(groups: usize, k: usize, c: usize, logit_range: f32, seed: u64) {
    let gp = gpu();
    let n = groups * k * c;
    let logits = random_f32(seed, n, -logit_range, logit_range);
    let values = random_f32(seed + 1, n, -3.0, 3.0);
    let (bl, bv) = (gp.upload("logits", &logits), gp.upload("values", &values));
    let out = gp.upload("out", &vec![f32::NAN; groups * c + 1]);
    let step = attention(gp, groups as u32, k as u32, c as u32, &bl, &bv, &out).unwrap();
    gp.run(&[&step]).unwrap();
    let got: Vec<f32> = gp.read(&out, groups * c + 1).unwrap();
    let want = attention_cpu(&logits, &values, groups, k, c);
    // exp differs between the shader's and Rust's implementations by a few ulps.
    for (i, (g, w)) in got.iter().zip(&want).enumerate() {
        assert!((g - w).abs() <= 1e-5 * (1.0 + w.abs()), "attention g={groups} k={k} c={c}: out[{i}] = {g}, want {w}");
    }
    assert!(got[groups * c].is_nan(), "attention wrote past the end");
}

#[test]
fn attention_shapes() {
    check(1, 1, 1, 5.0, 1);
    check(3, 5, 7, 5.0, 2);
    check(1024, 32, 128, 10.0, 3); // level-2 cost volume: 256 x 4 x K=32, 128 channels
    check(256, 4, 128, 10.0, 4); // second attention over M = 4
    check(64 * 4, 6, 256, 10.0, 5);
    check(16, 8, 512, 5.0, 6);
}

#[test]
fn attention_large_logits_do_not_overflow() {
    // Without the maximum subtracted, exp(300) overflows f32 and gives NaN.
    check(37, 9, 13, 300.0, 7);
}
