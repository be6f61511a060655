//! The street's centreline (arc-length parameterised, with occasional sharp
//! intersection turns and their cross streets) and the ego speed profile.

use glam::DVec2;
use std::f64::consts::{PI, TAU};

use super::random::Rng;

/// Street behind the start, so the first scans see a full street.
pub const S_MIN: f64 = -150.0;
/// Integration step of the centreline.
const DS: f64 = 0.05;
/// Length of the curved part of an intersection turn.
pub const TURN_LENGTH: f64 = 30.0;
/// Length of each cross-street arm drawn at a turn.
pub const CROSS_ARM: f64 = 70.0;

fn smoothstep(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// A near-90-degree turn spread over `TURN_LENGTH` with a raised-cosine
/// curvature bump (zero curvature and zero curvature rate at both ends).
#[derive(Clone, Copy, Debug)]
pub struct Turn {
    /// Arc length where the turn begins (metres).
    pub s_start: f64,
    /// Signed heading change in radians (+ = left).
    pub angle: f64,
}

/// A straight road arm (cross street): start point, unit direction, length.
#[derive(Clone, Copy, Debug)]
pub struct CrossStreet {
    /// Where the arm starts (world x, y; metres).
    pub start: DVec2,
    /// Unit direction.
    pub dir: DVec2,
    /// Length (metres).
    pub length: f64,
}

/// Centreline samples every `DS` metres from `S_MIN` to `s_max`.
pub struct Road {
    xs: Vec<f64>,
    ys: Vec<f64>,
    headings: Vec<f64>,
    /// The main road's turns, in order of arc length.
    pub turns: Vec<Turn>,
    /// Cross-street arms drawn at the turns.
    pub cross_streets: Vec<CrossStreet>,
    phases: [f64; 2],
}

impl Road {
    /// Draws the turns and curvature phases (road shape only, no geometry yet).
    pub fn plan(rng: &mut Rng, s_horizon: f64) -> (Vec<Turn>, [f64; 2]) {
        let phases = [rng.range(0.0, TAU), rng.range(0.0, TAU)];
        let mut turns = Vec::new();
        let mut s = rng.range(50.0, 80.0);
        while s < s_horizon {
            let angle = rng.sign() * rng.range(80.0, 95.0).to_radians();
            turns.push(Turn { s_start: s, angle });
            s += TURN_LENGTH + rng.range(130.0, 260.0);
        }
        (turns, phases)
    }

    /// Integrates the curvature from S_MIN to s_max.
    pub fn build(turns: Vec<Turn>, phases: [f64; 2], s_max: f64) -> Self {
        let n = ((s_max - S_MIN) / DS).ceil() as usize + 2;
        let (mut xs, mut ys, mut headings) = (Vec::with_capacity(n), Vec::with_capacity(n), Vec::with_capacity(n));
        let (mut x, mut y, mut h) = (0.0f64, 0.0f64, 0.0f64);
        // Start so that s = 0 sits at the origin heading +x.
        x -= -S_MIN;
        for i in 0..n {
            xs.push(x);
            ys.push(y);
            headings.push(h);
            // Midpoint rule for the heading, exact enough at 5 cm steps.
            let s = S_MIN + i as f64 * DS;
            let k = curvature(&turns, phases, s + 0.5 * DS);
            let h_mid = h + 0.5 * k * DS;
            x += DS * h_mid.cos();
            y += DS * h_mid.sin();
            h += k * DS;
        }
        let mut road = Self { xs, ys, headings, turns, cross_streets: Vec::new(), phases };
        road.cross_streets = road.make_cross_streets();
        road
    }

    /// Last arc length covered by the samples.
    pub fn s_max(&self) -> f64 {
        S_MIN + (self.xs.len() - 1) as f64 * DS
    }

    /// Signed curvature at arc length `s` (1/m, + = left).
    pub fn curvature(&self, s: f64) -> f64 {
        curvature(&self.turns, self.phases, s)
    }

    /// Centreline position and unit tangent at s (clamped to the sampled range).
    pub fn frame(&self, s: f64) -> (DVec2, DVec2) {
        let u = ((s - S_MIN) / DS).clamp(0.0, (self.xs.len() - 2) as f64);
        let i = u as usize; // u >= 0: truncation is floor
        let f = u - i as f64;
        let pos = DVec2::new(self.xs[i] + f * (self.xs[i + 1] - self.xs[i]), self.ys[i] + f * (self.ys[i + 1] - self.ys[i]));
        let h = self.headings[i] + f * (self.headings[i + 1] - self.headings[i]);
        (pos, DVec2::new(h.cos(), h.sin()))
    }

    /// Heading at arc length `s` (radians from world +x, counter-clockwise).
    pub fn heading(&self, s: f64) -> f64 {
        let t = self.frame(s).1;
        t.y.atan2(t.x)
    }

    /// Point at arc length s and lateral offset (positive = left).
    pub fn point(&self, s: f64, offset: f64) -> DVec2 {
        let (p, t) = self.frame(s);
        p + DVec2::new(-t.y, t.x) * offset
    }

    /// Speed factor: traffic slows to about half speed through a turn.
    pub fn slowdown(&self, s: f64) -> f64 {
        slowdown(&self.turns, s)
    }

    /// Two arms per turn: the straight continuation of the incoming leg and
    /// the backward continuation of the outgoing leg; with the two legs of the
    /// road itself they make a four-way junction.
    fn make_cross_streets(&self) -> Vec<CrossStreet> {
        let mut out = Vec::new();
        for t in self.turns.iter().filter(|t| t.s_start + TURN_LENGTH < self.s_max()) {
            let (a, ta) = self.frame(t.s_start);
            let (b, tb) = self.frame(t.s_start + TURN_LENGTH);
            out.push(CrossStreet { start: a, dir: ta, length: CROSS_ARM });
            out.push(CrossStreet { start: b, dir: -tb, length: CROSS_ARM });
        }
        out
    }
}

/// Speed factor: traffic slows to about half speed through a turn.
pub fn slowdown(turns: &[Turn], s: f64) -> f64 {
    let mut f: f64 = 1.0;
    for t in turns {
        let before = smoothstep((s - (t.s_start - 25.0)) / 20.0);
        let after = 1.0 - smoothstep((s - (t.s_start + TURN_LENGTH)) / 20.0);
        f = f.min(1.0 - 0.5 * before * after);
    }
    f
}

fn curvature(turns: &[Turn], phases: [f64; 2], s: f64) -> f64 {
    // Straight for the first 20 m, then ramped in over 20 m.
    let ramp = smoothstep((s - 20.0) / 20.0);
    let mut k = ramp * (0.012 * (TAU * s / 160.0 + phases[0]).sin() + 0.008 * (TAU * s / 70.0 + phases[1]).sin());
    for t in turns {
        let u = (s - t.s_start) / TURN_LENGTH;
        if (0.0..1.0).contains(&u) {
            k += t.angle / TURN_LENGTH * (1.0 - (2.0 * PI * u).cos());
        }
    }
    k
}

/// Ego arc length per frame (frames + 1 values so the last scan has a next
/// pose): standstill at frame 0, accelerating over about 2 s to about
/// 1 m/frame, varying by +-15 %, slowing in turns.
pub fn ego_arc_lengths(turns: &[Turn], frames: usize, rng: &mut Rng) -> Vec<f64> {
    let period = rng.range(120.0, 220.0);
    let phase = rng.range(0.0, TAU);
    let mut s = 0.0;
    let mut out = Vec::with_capacity(frames + 1);
    for k in 0..=frames {
        out.push(s);
        let kh = k as f64 + 0.5;
        let v = (1.0 + 0.15 * (TAU * kh / period + phase).sin()) * smoothstep(kh / 20.0);
        s += v * slowdown(turns, s);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn turn_changes_heading_by_its_angle() {
        let turns = vec![Turn { s_start: 100.0, angle: 1.5 }];
        let road = Road::build(turns, [0.0, 0.0], 400.0);
        let expected_other = road.heading(99.0) + 1.5;
        // The sinusoidal part also turns the road a little: compare with the
        // same road without the turn.
        let plain = Road::build(vec![], [0.0, 0.0], 400.0);
        let d0 = road.heading(99.0) - plain.heading(99.0);
        let d1 = road.heading(131.0) - plain.heading(131.0);
        assert!(d0.abs() < 1e-9);
        assert!((d1 - 1.5).abs() < 1e-3, "{d1}");
        assert!(expected_other.is_finite());
        assert_eq!(road.cross_streets.len(), 2);
    }

    #[test]
    fn frame_is_unit_and_continuous() {
        let mut rng = Rng::new(1);
        let (turns, ph) = Road::plan(&mut rng, 600.0);
        let road = Road::build(turns, ph, 600.0);
        let mut prev = road.frame(S_MIN).0;
        let mut s = S_MIN + 0.5;
        while s < 590.0 {
            let (p, t) = road.frame(s);
            assert!((t.length() - 1.0).abs() < 1e-9);
            assert!(((p - prev).length() - 0.5).abs() < 1e-3);
            prev = p;
            s += 0.5;
        }
    }

    #[test]
    fn ego_starts_from_standstill() {
        let mut rng = Rng::new(2);
        let (turns, ph) = Road::plan(&mut rng, 400.0);
        let road = Road::build(turns, ph, 400.0);
        let s = ego_arc_lengths(&road.turns, 100, &mut rng);
        assert_eq!(s.len(), 101);
        assert!(s[1] - s[0] < 0.01);
        let v50 = s[51] - s[50];
        assert!(v50 > 0.4 && v50 < 1.2, "{v50}");
        assert!(s.windows(2).all(|w| w[1] >= w[0]));
    }
}
