use halflow::kernels::maxpool::{maxpool, maxpool_cpu};

use crate::{gpu, random_f32};

fn check(groups: usize, k: usize, c: usize, seed: u64) {
    let gp = gpu();
    let x = random_f32(seed, groups * k * c, -10.0, 10.0);
    let bx = gp.upload("x", &x);
    let out = gp.upload("out", &vec![f32::NAN; groups * c + 1]);
    let step = maxpool(gp, groups as u32, k as u32, c as u32, &bx, &out).unwrap();
    gp.run(&[&step]).unwrap();
    let got: Vec<f32> = gp.read(&out, groups * c + 1).unwrap();
    assert_eq!(&got[..groups * c], &maxpool_cpu(&x, groups, k, c)[..], "maxpool g={groups} k={k} c={c}");
    assert!(got[groups * c].is_nan(), "maxpool wrote past the end");
}

#[test]
fn maxpool_shapes() {
    check(1, 1, 1, 1);
    check(3, 5, 7, 2);
    check(2 * 2048, 32, 32, 3); // layer 0, both clouds
    check(64, 16, 256, 4);
    check(16, 8, 512, 5);
}

#[test]
fn maxpool_folds_dispatch() {
    // 65,536 x 128 outputs = 131,072 workgroups of 64: exercises the 2-D fold.
    check(65536, 2, 128, 6);
}

#[test]
fn maxpool_all_negative_and_ties() {
    let gp = gpu();
    let x = vec![-3.0f32, -1.0, -2.0, -1.0, -5.0, -7.0];
    let bx = gp.upload("x", &x);
    let out = gp.storage("out", 8);
    gp.run(&[&maxpool(gp, 1, 3, 2, &bx, &out).unwrap()]).unwrap();
    assert_eq!(gp.read::<f32>(&out, 2).unwrap(), vec![-2.0, -1.0]);
}
