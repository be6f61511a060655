//! Ground: a smooth height field (two sinusoids), flattened across every road
//! corridor (road height = the field's height at the nearest centreline
//! sample, blended back to the raw field between 9 and 21 m off the road),
//! rasterised once. Also answers "where is the nearest road" for lane
//! markings, labels and object placement.

use glam::{DVec2, DVec3};
use std::f64::consts::TAU;

use super::random::Rng;
use super::road::Road;

/// Spacing of the road samples used for flattening and lookups.
const SAMPLE_STEP: f64 = 0.2;
/// Road influence ends this far from a centreline.
const SPLAT_HALF_WIDTH: f64 = 22.0;

/// The raw terrain: two sinusoidal waves, 0.8 m and 0.25 m, 90-230 m long.
#[derive(Clone, Debug)]
pub struct HeightField {
    waves: [(f64, DVec2, f64); 2],
}

impl HeightField {
    /// Two waves of random direction, wavelength and phase.
    pub fn random(rng: &mut Rng) -> Self {
        let mut wave = |amp: f64| {
            let k = TAU / rng.range(90.0, 230.0);
            let a = rng.range(0.0, TAU);
            (amp, DVec2::new(a.cos(), a.sin()) * k, rng.range(0.0, TAU))
        };
        Self { waves: [wave(0.8), wave(0.25)] }
    }

    /// Terrain height (metres) at horizontal position `p`, before roads flatten it.
    pub fn raw(&self, p: DVec2) -> f64 {
        self.waves.iter().map(|(amp, k, ph)| amp * (k.dot(p) + ph).sin()).sum()
    }
}

/// A centreline sample: position, unit tangent, arc length (main road only).
#[derive(Clone, Copy, Debug)]
pub struct RoadSample {
    /// Position on the centreline (world x, y; metres).
    pub pos: DVec2,
    /// Unit direction of travel.
    pub tangent: DVec2,
    /// Arc length along the main road (metres).
    pub s: f64,
    /// Whether the sample is on the main road (else a cross street).
    pub main: bool,
    /// Road surface height here.
    pub height: f64,
}

/// Where a point lies relative to its nearest road.
#[derive(Clone, Copy, Debug)]
pub struct RoadCoords {
    /// Arc length along the main road (meaningless on cross streets).
    pub s: f64,
    /// Signed lateral offset (positive = left of the road direction).
    pub offset: f64,
    /// Whether the nearest road is the main road.
    pub main: bool,
}

/// Rasterised, flattened ground plus the nearest-road-sample raster.
pub struct Ground {
    x0: f64,
    y0: f64,
    cell: f64,
    inv_cell: f64,
    /// Largest cell coordinates with a right/upper neighbour.
    u_max: f64,
    v_max: f64,
    nx: usize,
    ny: usize,
    heights: Vec<f32>,
    nearest: Vec<u32>,
    samples: Vec<RoadSample>,
    /// Per tile of TILE x TILE cells: a bound on |grad h| over the tile and
    /// its 8 neighbours, so a step that stays within one tile width of its
    /// start can trust it (flat road: one step lands on the ground).
    tile_slope: Vec<f32>,
    tiles_x: usize,
    tiles_y: usize,
    /// 1 / tile edge in metres.
    inv_tile: f64,
    h_max: f64,
    h_min: f64,
}

/// Tile edge in cells for the marching slope bounds.
const TILE: usize = 8;

impl Ground {
    /// Rasterises the ground over [lo, hi] (cells of about 1 m, coarser for
    /// very large areas to bound memory).
    pub fn build(road: &Road, field: &HeightField, lo: DVec2, hi: DVec2) -> Self {
        let area = (hi.x - lo.x) * (hi.y - lo.y);
        let cell = (area / 8.0e6).sqrt().max(1.0);
        let nx = ((hi.x - lo.x) / cell).ceil() as usize + 1;
        let ny = ((hi.y - lo.y) / cell).ceil() as usize + 1;
        let samples = road_samples(road, field);
        let mut dist = vec![f32::INFINITY; nx * ny];
        let mut nearest = vec![u32::MAX; nx * ny];
        let steps = (SPLAT_HALF_WIDTH / (0.5 * cell)).ceil() as i64;
        for (i, smp) in samples.iter().enumerate() {
            let normal = DVec2::new(-smp.tangent.y, smp.tangent.x);
            for j in -steps..=steps {
                let p = smp.pos + normal * (j as f64 * 0.5 * cell);
                let (ix, iy) = (((p.x - lo.x) / cell).round(), ((p.y - lo.y) / cell).round());
                if ix < 0.0 || iy < 0.0 || ix >= nx as f64 || iy >= ny as f64 {
                    continue;
                }
                let c = iy as usize * nx + ix as usize;
                let centre = DVec2::new(lo.x + ix * cell, lo.y + iy * cell);
                let d = (centre - smp.pos).length() as f32;
                if d < dist[c] {
                    dist[c] = d;
                    nearest[c] = i as u32;
                }
            }
        }
        let mut heights = vec![0f32; nx * ny];
        for iy in 0..ny {
            for ix in 0..nx {
                let c = iy * nx + ix;
                let p = DVec2::new(lo.x + ix as f64 * cell, lo.y + iy as f64 * cell);
                let raw = field.raw(p);
                heights[c] = if nearest[c] == u32::MAX {
                    raw as f32
                } else {
                    let road_h = samples[nearest[c] as usize].height;
                    let w = smooth((dist[c] as f64 - 9.0) / 12.0);
                    (road_h + (raw - road_h) * w) as f32
                };
            }
        }
        // Two box-blur passes remove the small steps where two roads' corridors meet.
        for _ in 0..2 {
            heights = blur3(&heights, nx, ny);
        }
        let h_max = heights.iter().fold(f64::NEG_INFINITY, |m, &h| m.max(h as f64));
        let h_min = heights.iter().fold(f64::INFINITY, |m, &h| m.min(h as f64));
        let (tiles_x, tiles_y) = (nx.div_ceil(TILE), ny.div_ceil(TILE));
        // Steepest bilinear gradient per tile: per cell |grad| <= hypot of its
        // steepest x and y edge differences.
        let mut own = vec![0f32; tiles_x * tiles_y];
        for iy in 0..ny - 1 {
            for ix in 0..nx - 1 {
                let c = iy * nx + ix;
                let gx = (heights[c + 1] - heights[c]).abs().max((heights[c + nx + 1] - heights[c + nx]).abs());
                let gy = (heights[c + nx] - heights[c]).abs().max((heights[c + nx + 1] - heights[c + 1]).abs());
                let g = (gx * gx + gy * gy).sqrt() / cell as f32;
                let t = (iy / TILE) * tiles_x + ix / TILE;
                own[t] = own[t].max(g);
            }
        }
        let mut tile_slope = vec![0f32; tiles_x * tiles_y];
        for ty in 0..tiles_y {
            for tx in 0..tiles_x {
                let mut m = 0f32;
                for jy in ty.saturating_sub(1)..=(ty + 1).min(tiles_y - 1) {
                    for jx in tx.saturating_sub(1)..=(tx + 1).min(tiles_x - 1) {
                        m = m.max(own[jy * tiles_x + jx]);
                    }
                }
                tile_slope[ty * tiles_x + tx] = m * 1.01 + 1e-5;
            }
        }
        Self {
            x0: lo.x,
            y0: lo.y,
            cell,
            inv_cell: 1.0 / cell,
            u_max: (nx - 1) as f64 - 1e-9,
            v_max: (ny - 1) as f64 - 1e-9,
            nx,
            ny,
            heights,
            nearest,
            samples,
            tile_slope,
            tiles_x,
            tiles_y,
            inv_tile: 1.0 / (cell * TILE as f64),
            h_max,
            h_min,
        }
    }

    #[inline(always)]
    fn cell_coords(&self, x: f64, y: f64) -> (usize, usize, f64, f64) {
        let u = ((x - self.x0) * self.inv_cell).clamp(0.0, self.u_max);
        let v = ((y - self.y0) * self.inv_cell).clamp(0.0, self.v_max);
        // Truncation is floor here (u, v >= 0) and avoids a libm call.
        let (i, j) = (u as usize, v as usize);
        (i, j, u - i as f64, v - j as f64)
    }

    /// Bilinear height (clamped to the raster's edge outside it).
    #[inline(always)]
    pub fn height(&self, x: f64, y: f64) -> f64 {
        let (i, j, fu, fv) = self.cell_coords(x, y);
        let c = j * self.nx + i;
        let h = &self.heights;
        let (h00, h10, h01, h11) = (h[c] as f64, h[c + 1] as f64, h[c + self.nx] as f64, h[c + self.nx + 1] as f64);
        let a = h00 + fu * (h10 - h00);
        let b = h01 + fu * (h11 - h01);
        a + fv * (b - a)
    }

    /// Unit normal of the bilinear surface at (x, y).
    pub fn normal(&self, x: f64, y: f64) -> DVec3 {
        let (i, j, fu, fv) = self.cell_coords(x, y);
        let c = j * self.nx + i;
        let h = &self.heights;
        let (h00, h10, h01, h11) = (h[c] as f64, h[c + 1] as f64, h[c + self.nx] as f64, h[c + self.nx + 1] as f64);
        let gx = ((h10 - h00) * (1.0 - fv) + (h11 - h01) * fv) / self.cell;
        let gy = ((h01 - h00) * (1.0 - fu) + (h11 - h10) * fu) / self.cell;
        DVec3::new(-gx, -gy, 1.0).normalize()
    }

    /// Normal from central differences over +-`step` m: smooth, for vehicle attitude.
    pub fn smooth_normal(&self, x: f64, y: f64, step: f64) -> DVec3 {
        let gx = (self.height(x + step, y) - self.height(x - step, y)) / (2.0 * step);
        let gy = (self.height(x, y + step) - self.height(x, y - step)) / (2.0 * step);
        DVec3::new(-gx, -gy, 1.0).normalize()
    }

    /// A distance along a unit ray beyond which it is surely below the
    /// ground (it has dropped under the raster's lowest height), so nothing
    /// farther can be visible; `t_max` when the ray never drops that low.
    pub fn below_ground_t(&self, o: DVec3, d: DVec3, t_max: f64) -> f64 {
        if d.z < -1e-9 {
            // Margin: the cast accepts hits up to a few cm from the surface.
            t_max.min(((self.h_min - 0.1 - o.z) / d.z).max(0.0))
        } else {
            t_max
        }
    }

    /// Nearest road (main or cross street) to (x, y), if within ~22 m.
    pub fn road_coords(&self, x: f64, y: f64) -> Option<RoadCoords> {
        let u = (x - self.x0) / self.cell + 0.5;
        let v = (y - self.y0) / self.cell + 0.5;
        if u < 0.0 || v < 0.0 || u >= self.nx as f64 || v >= self.ny as f64 {
            return None;
        }
        // Truncating u + 0.5 >= 0 rounds to the nearest cell centre.
        let idx = self.nearest[v as usize * self.nx + u as usize];
        if idx == u32::MAX {
            return None;
        }
        let smp = &self.samples[idx as usize];
        let rel = DVec2::new(x, y) - smp.pos;
        let along = rel.dot(smp.tangent);
        let offset = -rel.perp_dot(smp.tangent);
        Some(RoadCoords { s: smp.s + along, offset, main: smp.main })
    }

    /// Distance to the nearest road centreline (infinite beyond ~22 m).
    pub fn distance_to_road(&self, x: f64, y: f64) -> f64 {
        self.road_coords(x, y).map_or(f64::INFINITY, |c| c.offset.abs())
    }

    /// Bilinear height and its gradient at (x, y), from one cell lookup
    /// (the marching loop needs both at every point).
    #[inline(always)]
    fn sample(&self, x: f64, y: f64) -> (f64, f64, f64) {
        let (i, j, fu, fv) = self.cell_coords(x, y);
        let c = j * self.nx + i;
        let h = &self.heights;
        let (h00, h10, h01, h11) = (h[c] as f64, h[c + 1] as f64, h[c + self.nx] as f64, h[c + self.nx + 1] as f64);
        let a = h00 + fu * (h10 - h00);
        let b = h01 + fu * (h11 - h01);
        let gx = ((h10 - h00) * (1.0 - fv) + (h11 - h01) * fv) * self.inv_cell;
        (a + fv * (b - a), gx, (b - a) * self.inv_cell)
    }

    /// Newton from an above-ground point at t (gap > 0, ground gradient
    /// `grad` below it). Some(result) when it settles (a crossing, or the ray
    /// leaving the range), None to go on with safe steps (the tangent plane
    /// is not approaching).
    fn refine(&self, o: DVec3, d: DVec3, t_safe: f64, gap: f64, grad: (f64, f64), t_max: f64) -> Option<Option<(f64, DVec3)>> {
        let (mut t_above, mut g, mut grad) = (t_safe, gap, grad);
        for _ in 0..6 {
            // Rate at which the gap closes along the ray: -(d . n) / n.z.
            let rate = d.x * grad.0 + d.y * grad.1 - d.z;
            if rate <= 1e-6 {
                return None;
            }
            let t_new = t_above + g / rate;
            if t_new >= t_max {
                return None;
            }
            let q = o + d * t_new;
            let (hq, qx, qy) = self.sample(q.x, q.y);
            let g_new = q.z - hq;
            if g_new.abs() < 5e-4 {
                return Some(Some((t_new, surface_normal(qx, qy))));
            }
            if g_new < 0.0 {
                // Overshot: bisect the bracket [t_above, t_new].
                let (mut a, mut b) = (t_above, t_new);
                for _ in 0..40 {
                    let m = 0.5 * (a + b);
                    let r = o + d * m;
                    let (hm, mx, my) = self.sample(r.x, r.y);
                    let gm = r.z - hm;
                    if gm.abs() < 5e-4 {
                        return Some(Some((m, surface_normal(mx, my))));
                    }
                    if gm > 0.0 {
                        a = m;
                    } else {
                        b = m;
                    }
                }
                let r = o + d * a;
                return Some(Some((a, self.normal(r.x, r.y))));
            }
            if g_new > g {
                return None;
            }
            t_above = t_new;
            g = g_new;
            grad = (qx, qy);
        }
        None
    }

    /// Slope bound valid within one tile width of (x, y).
    #[inline(always)]
    fn local_slope(&self, x: f64, y: f64) -> f64 {
        let u = ((x - self.x0) * self.inv_tile).clamp(0.0, (self.tiles_x - 1) as f64);
        let v = ((y - self.y0) * self.inv_tile).clamp(0.0, (self.tiles_y - 1) as f64);
        self.tile_slope[v as usize * self.tiles_x + u as usize] as f64
    }

    /// First ground crossing of a unit ray, by slope-bounded marching: from a
    /// point `gap` above the ground, the ray cannot reach the surface before
    /// gap / (L |d_xy| - d_z), with L the slope bound of the neighbourhood;
    /// steps are capped at one tile width so that bound stays valid.
    pub fn cast(&self, o: DVec3, d: DVec3, t_max: f64) -> Option<(f64, DVec3)> {
        // A rising ray above the highest ground point can never come down to it.
        let t_max = if d.z > 1e-9 && o.z < self.h_max { t_max.min((self.h_max - o.z) / d.z + 1e-3) } else { t_max };
        let dxy = (d.x * d.x + d.y * d.y).sqrt();
        let max_step = if dxy > 1e-9 { self.cell * TILE as f64 / dxy } else { f64::INFINITY };
        let mut t = 0.0;
        for _ in 0..128 {
            let p = o + d * t;
            let (h, gx, gy) = self.sample(p.x, p.y);
            let gap = p.z - h;
            if gap < 5e-4 {
                if gap < -0.05 && t == 0.0 {
                    return None; // origin below ground: not a sensor position
                }
                return Some((t, surface_normal(gx, gy)));
            }
            if p.z > self.h_max && d.z >= 0.0 {
                return None;
            }
            if gap < 0.3 {
                // Close to the surface: Newton on the local tangent plane
                // converges in a few steps where safe steps crawl.
                if let Some(hit) = self.refine(o, d, t, gap, (gx, gy), t_max) {
                    return hit;
                }
            }
            let closing = self.local_slope(p.x, p.y) * dxy - d.z;
            let step = if closing > 0.0 { (gap / closing).min(max_step) } else { max_step };
            if !step.is_finite() {
                return None;
            }
            t += step;
            if t >= t_max {
                return None;
            }
        }
        // Grazing rays converge slowly; accept when the remaining gap is
        // within the range noise, reject otherwise.
        let p = o + d * t;
        let (h, gx, gy) = self.sample(p.x, p.y);
        ((p.z - h).abs() < 0.02).then(|| (t, surface_normal(gx, gy)))
    }
}

/// Unit normal of a height field with gradient (gx, gy).
#[inline(always)]
fn surface_normal(gx: f64, gy: f64) -> DVec3 {
    DVec3::new(-gx, -gy, 1.0).normalize()
}

fn smooth(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

fn blur3(h: &[f32], nx: usize, ny: usize) -> Vec<f32> {
    let mut out = vec![0f32; h.len()];
    for iy in 0..ny {
        for ix in 0..nx {
            let (mut sum, mut n) = (0f32, 0f32);
            for jy in iy.saturating_sub(1)..=(iy + 1).min(ny - 1) {
                for jx in ix.saturating_sub(1)..=(ix + 1).min(nx - 1) {
                    sum += h[jy * nx + jx];
                    n += 1.0;
                }
            }
            out[iy * nx + ix] = sum / n;
        }
    }
    out
}

/// Main-road samples (every 0.2 m) followed by cross-street samples. Road
/// height is the raw field's, except around junctions: flat within 20 m of a
/// junction centre, blended back over the next 30 m, so crossing roads meet
/// without a cross slope.
fn road_samples(road: &Road, field: &HeightField) -> Vec<RoadSample> {
    let centres: Vec<DVec2> = road
        .turns
        .iter()
        .filter(|t| t.s_start + super::road::TURN_LENGTH < road.s_max())
        .map(|t| road.point(t.s_start + super::road::TURN_LENGTH / 2.0, 0.0))
        .collect();
    let height = |pos: DVec2| {
        let mut h = field.raw(pos);
        for c in &centres {
            let w = smooth(((pos - *c).length() - 20.0) / 30.0);
            h = field.raw(*c) + (h - field.raw(*c)) * w;
        }
        h
    };
    let mut out = Vec::new();
    let mut s = super::road::S_MIN;
    while s <= road.s_max() {
        let (pos, tangent) = road.frame(s);
        out.push(RoadSample { pos, tangent, s, main: true, height: height(pos) });
        s += SAMPLE_STEP;
    }
    for cs in &road.cross_streets {
        let mut a = 0.0;
        while a <= cs.length {
            let pos = cs.start + cs.dir * a;
            out.push(RoadSample { pos, tangent: cs.dir, s: a, main: false, height: height(pos) });
            a += SAMPLE_STEP;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::road::Road;

    fn ground(seed: u64) -> (Road, Ground) {
        let mut rng = Rng::new(seed);
        let (turns, ph) = Road::plan(&mut rng, 400.0);
        let road = Road::build(turns, ph, 450.0);
        let field = HeightField::random(&mut rng);
        let g = Ground::build(&road, &field, DVec2::new(-300.0, -400.0), DVec2::new(500.0, 400.0));
        (road, g)
    }

    #[test]
    fn road_is_flat_across() {
        let (road, g) = ground(5);
        for s in [0.0, 50.0, 123.0, 300.0] {
            let l = road.point(s, -5.0);
            let r = road.point(s, 5.0);
            let c = road.point(s, 0.0);
            let (hl, hr, hc) = (g.height(l.x, l.y), g.height(r.x, r.y), g.height(c.x, c.y));
            assert!((hl - hc).abs() < 0.03 && (hr - hc).abs() < 0.03, "s {s}: {hl} {hc} {hr}");
        }
    }

    #[test]
    fn road_coords_recover_offset() {
        let (road, g) = ground(6);
        for (s, off) in [(10.0, 1.75), (40.0, -3.5), (200.0, 7.0)] {
            let p = road.point(s, off);
            let c = g.road_coords(p.x, p.y).unwrap();
            if c.main {
                assert!((c.offset - off).abs() < 0.03, "{} vs {off}", c.offset);
                assert!((c.s - s).abs() < 0.1);
            }
        }
    }

    #[test]
    fn ground_cast_lands_on_surface() {
        let (road, g) = ground(7);
        let c = road.point(30.0, -1.75);
        let o = DVec3::new(c.x, c.y, g.height(c.x, c.y) + 1.73);
        let mut rng = Rng::new(1);
        for _ in 0..500 {
            let az = rng.range(0.0, TAU);
            let el = rng.range(-25.0f64, -1.0).to_radians();
            let d = DVec3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
            if let Some((t, n)) = g.cast(o, d, 120.0) {
                let p = o + d * t;
                assert!((p.z - g.height(p.x, p.y)).abs() < 0.02);
                assert!(n.z > 0.9);
            }
        }
        assert!(g.cast(o, DVec3::Z, 120.0).is_none());
        assert!(g.cast(o, -DVec3::Z, 120.0).map(|(t, _)| (t - 1.73).abs() < 1e-3).unwrap());
    }
}
