//! The paper's region of interest, in ONE place: the depth limit and the
//! ground height of NETWORK.md ("Input preparation" 5), used by the scan
//! pipeline here, by `eval::protocol` and by `halflow flow`'s defaults.

/// Depth (network z, metres) below which points are kept: the paper's 35 m.
pub const MAX_DEPTH: f64 = 35.0;
/// Depth above which points are kept: in front of the sensor.
pub const MIN_DEPTH: f64 = 0.0;
/// KITTI ground removal: points lower than this (network y, metres; the sensor at 0) are ground.
pub const GROUND_Y: f64 = -1.35;

/// Which points of a LiDAR scan the network sees (network frame: x left, y up, z forward).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Region {
    /// Keep `min_depth < z < max_depth` (the paper: 0 < z < 35 m, in front of the sensor).
    pub min_depth: Option<f32>,
    /// Upper bound of the depth (net z, metres).
    pub max_depth: Option<f32>,
    /// Drop ground: points with `y < ground_y` (NETWORK.md: -1.35 m for KITTI).
    pub ground_y: Option<f32>,
    /// Keep points within this horizontal distance `sqrt(x² + z²)`.
    pub max_radius: Option<f32>,
}

impl Region {
    /// The paper's KITTI protocol.
    pub const LIDAR: Region = Region {
        min_depth: Some(MIN_DEPTH as f32),
        max_depth: Some(MAX_DEPTH as f32),
        ground_y: Some(GROUND_Y as f32),
        max_radius: None,
    };
    /// Keep everything.
    pub const ALL: Region = Region { min_depth: None, max_depth: None, ground_y: None, max_radius: None };

    /// Whether network-frame point `p` is inside the region.
    pub fn keeps(&self, p: [f32; 3]) -> bool {
        let [x, y, z] = p;
        self.min_depth.is_none_or(|d| z > d)
            && self.max_depth.is_none_or(|d| z < d)
            && self.ground_y.is_none_or(|g| y >= g)
            && self.max_radius.is_none_or(|r| x * x + z * z <= r * r)
    }

    /// Why `net` (network-frame points of a cloud read in `frame`) cannot be
    /// used: fewer than 3 of its points inside the region. The text says the
    /// rules and where the points lie, for an error; `None` when enough are in.
    /// Such a cloud is usually in another frame (a PCD with depth along its x,
    /// a survey with z up) rather than empty.
    pub fn shortfall(&self, net: &[[f32; 3]], frame: crate::io::Frame) -> Option<String> {
        let kept = net.iter().filter(|p| self.keeps(**p)).count();
        if kept >= 3 {
            return None;
        }
        let span = |k: usize| {
            let (lo, hi) = net.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), p| (lo.min(p[k]), hi.max(p[k])));
            format!("{lo:.1}..{hi:.1}")
        };
        Some(format!(
            "only {kept} of {} points are inside the region the network sees ({}; network frame: x left, y up, z \
             forward); read in the {} frame, they span x {}, y {}, z {} m there",
            net.len(),
            self.describe(),
            frame.name(),
            span(0),
            span(1),
            span(2)
        ))
    }

    /// The rules in words (network frame), for messages: "0 < depth z < 35 m, y >= -1.35 m".
    pub fn describe(&self) -> String {
        let depth = match (self.min_depth, self.max_depth) {
            (Some(a), Some(b)) => Some(format!("{a} < depth z < {b} m")),
            (Some(a), None) => Some(format!("depth z > {a} m")),
            (None, Some(b)) => Some(format!("depth z < {b} m")),
            (None, None) => None,
        };
        let rules: Vec<String> = depth
            .into_iter()
            .chain(self.ground_y.map(|g| format!("y >= {g} m (ground removed)")))
            .chain(self.max_radius.map(|r| format!("sqrt(x² + z²) <= {r} m")))
            .collect();
        if rules.is_empty() {
            "every point".into()
        } else {
            rules.join(", ")
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn region_follows_the_protocol() {
        let r = Region::LIDAR;
        assert!(r.keeps([0.0, 0.0, 10.0]));
        assert!(!r.keeps([0.0, 0.0, 36.0]));
        assert!(!r.keeps([0.0, 0.0, -5.0]));
        assert!(!r.keeps([0.0, -1.5, 10.0]));
        assert!(Region::ALL.keeps([0.0, -100.0, -100.0]));
        assert_eq!(r.describe(), "0 < depth z < 35 m, y >= -1.35 m (ground removed)");
        assert_eq!(Region::ALL.describe(), "every point");
    }

    #[test]
    fn shortfall_says_where_the_points_are() {
        let behind: Vec<[f32; 3]> = (0..10).map(|i| [i as f32, 0.0, -1.0 - i as f32]).collect();
        let why = Region::LIDAR.shortfall(&behind, crate::io::Frame::Net).unwrap();
        assert!(why.starts_with("only 0 of 10 points are inside the region the network sees (0 < depth z"), "{why}");
        assert!(why.ends_with("read in the net frame, they span x 0.0..9.0, y 0.0..0.0, z -10.0..-1.0 m there"), "{why}");
        let front = [[0.0, 0.0, 5.0]; 3];
        assert_eq!(Region::LIDAR.shortfall(&front, crate::io::Frame::Velodyne), None);
        assert!(Region::LIDAR.shortfall(&front[..2], crate::io::Frame::Velodyne).unwrap().starts_with("only 2 of 2"));
    }
}
