//! Where the ground of a LiDAR scan is, for `halflow flow --ground-height
//! auto` and for the note when the fixed KITTI threshold does not fit the
//! sensor (a robot's LiDAR half a metre up keeps all its ground at -1.35 m,
//! and ground points, which carry no forward motion, pull the flow down).

use super::GROUND_Y;

/// KITTI's sensor height (HDL-64E, metres above the road): the ground the
/// paper's threshold [`GROUND_Y`] was set for.
pub const KITTI_GROUND: f32 = -1.73;

/// Ground threshold for a scan whose ground is at `ground` (net y): KITTI's
/// margin above its ground, `GROUND_Y - KITTI_GROUND` (0.38 m), kept.
pub fn threshold_for(ground: f32) -> f32 {
    ground + (GROUND_Y as f32 - KITTI_GROUND)
}

const BIN: f32 = 0.05;
const LOWEST: f32 = -4.0;
const HIGHEST: f32 = -0.2;

/// The ground's height (network y, metres; the sensor at 0) of a scan in the
/// network frame: the most populated 5 cm band of heights between 4 m and
/// 0.2 m below the sensor among points 3 to 25 m away horizontally (the
/// road dominates there on a street scan). `None` when fewer than 50 points,
/// or under 5 % of them, are in that band: no ground to speak of.
pub fn ground_height(net: &[[f32; 3]]) -> Option<f32> {
    let bins = ((HIGHEST - LOWEST) / BIN).round() as usize;
    let mut counts = vec![0u32; bins];
    let mut considered = 0u32;
    for &[x, y, z] in net {
        let r2 = x * x + z * z;
        if (9.0..625.0).contains(&r2) && (LOWEST..HIGHEST).contains(&y) {
            counts[(((y - LOWEST) / BIN) as usize).min(bins - 1)] += 1;
            considered += 1;
        }
    }
    // The first of equal counts: the lowest band, deterministic.
    let (best, &count) = counts.iter().enumerate().rev().max_by_key(|(_, &c)| c)?;
    (count >= 50 && count * 20 >= considered).then_some(LOWEST + (best as f32 + 0.5) * BIN)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn street(ground: f32) -> Vec<[f32; 3]> {
        let mut pts = Vec::new();
        for i in 0..2000 {
            let (a, r) = (i as f32 * 0.37, 3.5 + (i % 200) as f32 * 0.1);
            pts.push([r * a.cos(), ground + (i % 3) as f32 * 0.01, r * a.sin()]);
            // A wall at 10 m, 3 m tall: many points, spread over many heights.
            pts.push([10.0, ground + (i % 60) as f32 * 0.05, (i % 40) as f32 * 0.5 - 10.0]);
        }
        pts
    }

    #[test]
    fn finds_the_road_under_walls_and_keeps_kittis_margin() {
        for ground in [-1.73f32, -0.55, -2.5] {
            let got = ground_height(&street(ground)).unwrap();
            assert!((got - ground).abs() <= 0.05, "{ground}: {got}");
        }
        assert!((threshold_for(KITTI_GROUND) - GROUND_Y as f32).abs() < 1e-6);
        assert_eq!(ground_height(&[[5.0, -1.7, 5.0]; 49]), None, "too few points");
        assert_eq!(ground_height(&[]), None);
    }
}
