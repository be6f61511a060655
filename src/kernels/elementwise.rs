//! `elementwise`: `add` (warping: xyz + flow) and `copy_channels` (writing one
//! part of a channel concatenation into its slice of the destination).

/// CPU reference of `add`: `out = a + b`.
pub fn add_cpu(a: &[f32], b: &[f32]) -> Vec<f32> {
    a.iter().zip(b).map(|(x, y)| x + y).collect()
}

/// CPU reference of `copy_channels`: `dst[r][offset + ch] = src[r][ch]` for
/// `src [rows][cs]`, `dst [rows][cd]`.
pub fn copy_channels_cpu(src: &[f32], dst: &mut [f32], rows: usize, cs: usize, cd: usize, offset: usize) {
    for r in 0..rows {
        dst[r * cd + offset..r * cd + offset + cs].copy_from_slice(&src[r * cs..(r + 1) * cs]);
    }
}
