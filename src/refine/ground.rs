//! Which points of a scan are ground: the lowest layer of each 2 m column,
//! where that layer lies near the ground found for the whole scan (so a
//! car roof over an unseen road is not ground; roads may climb or dip).

use super::voxel::{key, CellMap};
use crate::scan_flow::ground_height;

/// Column side (metres, horizontal).
const COLUMN: f32 = 2.0;
/// Thickness of the ground layer above a column's lowest point.
const LAYER: f32 = 0.25;
/// How far above the scan's ground a column's lowest point may be and still be ground.
const SLOPE: f32 = 0.8;

/// One flag per point (network frame, y up): ground or not. No flags set
/// when the scan has no ground to speak of ([`ground_height`] finds none).
pub fn ground_mask(points: &[[f32; 3]]) -> Vec<bool> {
    let Some(ground) = ground_height(points) else { return vec![false; points.len()] };
    let column = |p: &[f32; 3]| key([(p[0] / COLUMN).floor() as i32, 0, (p[2] / COLUMN).floor() as i32]);
    let mut lowest: CellMap<f32> = CellMap::default();
    for p in points {
        let low = lowest.entry(column(p)).or_insert(f32::INFINITY);
        *low = low.min(p[1]);
    }
    points
        .iter()
        .map(|p| {
            let low = lowest[&column(p)];
            low <= ground + SLOPE && low >= ground - 2.0 * SLOPE && p[1] - low < LAYER
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_road_is_ground_and_a_car_on_it_is_not() {
        let mut pts: Vec<[f32; 3]> = Vec::new();
        for i in 0..60 {
            for j in 0..60 {
                pts.push([i as f32 * 0.5 - 15.0, -1.73, j as f32 * 0.5 + 2.0]);
            }
        }
        let road = pts.len();
        // A car body 0.3-1.5 m above the road at 8 m ahead, and a roof-only column.
        for i in 0..200 {
            pts.push([(i % 10) as f32 * 0.2, -1.43 + (i / 10) as f32 * 0.06, 8.0]);
        }
        pts.push([40.0, -0.3, 40.0]);
        let m = ground_mask(&pts);
        assert!(m[..road].iter().all(|g| *g));
        assert!(m[road..].iter().all(|g| !*g));
    }
}
