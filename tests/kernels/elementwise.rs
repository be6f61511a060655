use halflow::kernels::elementwise::{add, add_cpu, copy_channels, copy_channels_cpu};

use crate::{gpu, random_f32};

fn check_add(n: usize, seed: u64) {
    let g = gpu();
    let a = random_f32(seed, n, -5.0, 5.0);
    let b = random_f32(seed + 1, n, -5.0, 5.0);
    let (ba, bb) = (g.upload("a", &a), g.upload("b", &b));
    let out = g.upload("out", &vec![f32::NAN; n + 1]);
    g.run(&[&add(g, &ba, &bb, &out, n as u32).unwrap()]).unwrap();
    let got: Vec<f32> = g.read(&out, n + 1).unwrap();
    assert_eq!(&got[..n], &add_cpu(&a, &b)[..], "add n={n}");
    assert!(got[n].is_nan(), "add wrote past the end");
}

#[test]
fn add_sizes() {
    check_add(1, 1);
    check_add(3 * 2048, 2);
    // 17M elements: 66,407 workgroups of 256, past the 65,535 one-dimension limit.
    check_add(17_000_000, 3);
}

fn check_copy(rows: usize, cs: usize, cd: usize, offset: usize, seed: u64) {
    let g = gpu();
    let src = random_f32(seed, rows * cs, -5.0, 5.0);
    let init = random_f32(seed + 1, rows * cd, 10.0, 20.0);
    let (bs, bd) = (g.upload("src", &src), g.upload("dst", &init));
    g.run(&[&copy_channels(g, &bs, &bd, rows as u32, cs as u32, cd as u32, offset as u32).unwrap()]).unwrap();
    let got: Vec<f32> = g.read(&bd, rows * cd).unwrap();
    let mut want = init.clone();
    copy_channels_cpu(&src, &mut want, rows, cs, cd, offset);
    assert_eq!(got, want, "copy_channels rows={rows} cs={cs} cd={cd} offset={offset}");
}

#[test]
fn copy_channels_builds_a_concatenation() {
    check_copy(1, 1, 1, 0, 1);
    check_copy(64, 3, 515, 0, 2); // coarse flow at the front of l3_finer's input
    check_copy(64, 256, 515, 3, 3);
    check_copy(64, 256, 515, 259, 4);
    check_copy(2048, 32, 160, 128, 5); // aligned: four channels at a time
    check_copy(8192, 128, 256, 0, 7);
    check_copy(3, 4, 12, 8, 8);
    check_copy(5, 8, 12, 2, 9); // cs and cd multiples of 4, offset not
    check_copy(2 * 8192 * 32, 4, 8, 4, 10);
    // 2 x 8192 x 32 x 35 = 18M elements: 2-D dispatch.
    check_copy(2 * 8192 * 32, 32, 35, 3, 6);
}

#[test]
fn copy_channels_rejects_overflowing_slice() {
    let g = gpu();
    let buf = g.storage("buf", 4096);
    let err = copy_channels(g, &buf, &buf, 4, 8, 10, 3).err().unwrap();
    assert!(err.to_string().contains("do not fit"), "{err}");
}
