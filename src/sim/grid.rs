//! Static primitives bucketed in a 2-D uniform grid over x-y, walked with a
//! 2-D DDA (Amanatides-Woo) that stops at the first cell whose exit lies
//! beyond the nearest hit found so far. Each cell keeps its z range, so rays
//! passing above (sky) or below a cell's contents skip its primitives.

use glam::DVec3;

use super::geom::Primitive;

/// Nearest surface found along a ray.
#[derive(Clone, Copy, Debug)]
pub struct SurfaceHit {
    /// Distance along the ray (metres).
    pub t: f64,
    /// Unit normal in the world frame (either side).
    pub normal: DVec3,
    /// Index of the primitive in its scene (static) or object part list.
    pub prim: u32,
}

/// Static scene: primitives plus the grid that indexes them.
pub struct StaticScene {
    /// Every static primitive (world frame).
    pub prims: Vec<Primitive>,
    x0: f64,
    y0: f64,
    cell: f64,
    nx: usize,
    ny: usize,
    /// CSR: cell c holds items[offsets[c]..offsets[c+1]].
    offsets: Vec<u32>,
    items: Vec<u32>,
    zmin: Vec<f32>,
    zmax: Vec<f32>,
    /// World AABB per primitive: a cheap slab test before the exact one.
    bounds: Vec<(DVec3, DVec3)>,
}

/// Slab test of a ray (origin, 1/direction) against an AABB within (0, t_max).
#[inline]
fn hits_aabb(o: DVec3, inv_d: DVec3, lo: DVec3, hi: DVec3, t_max: f64) -> bool {
    let a = (lo - o) * inv_d;
    let b = (hi - o) * inv_d;
    let t0 = a.min(b).max_element();
    let t1 = a.max(b).min_element();
    t0 <= t1 && t1 >= 0.0 && t0 <= t_max
}

impl StaticScene {
    /// Buckets `prims` in cells of `cell` metres covering all their footprints.
    pub fn new(prims: Vec<Primitive>, cell: f64) -> Self {
        let boxes: Vec<(DVec3, DVec3)> = prims.iter().map(|p| p.aabb()).collect();
        let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
        for (a, b) in &boxes {
            lo = lo.min(*a);
            hi = hi.max(*b);
        }
        if boxes.is_empty() {
            lo = DVec3::ZERO;
            hi = DVec3::ONE;
        }
        let nx = (((hi.x - lo.x) / cell).ceil() as usize).max(1);
        let ny = (((hi.y - lo.y) / cell).ceil() as usize).max(1);
        let cell_range = |a: &DVec3, b: &DVec3| {
            let ix0 = (((a.x - lo.x) / cell).floor() as isize).clamp(0, nx as isize - 1) as usize;
            let ix1 = (((b.x - lo.x) / cell).floor() as isize).clamp(0, nx as isize - 1) as usize;
            let iy0 = (((a.y - lo.y) / cell).floor() as isize).clamp(0, ny as isize - 1) as usize;
            let iy1 = (((b.y - lo.y) / cell).floor() as isize).clamp(0, ny as isize - 1) as usize;
            (ix0, ix1, iy0, iy1)
        };
        let mut counts = vec![0u32; nx * ny + 1];
        let mut zmin = vec![f32::INFINITY; nx * ny];
        let mut zmax = vec![f32::NEG_INFINITY; nx * ny];
        for (a, b) in &boxes {
            let (ix0, ix1, iy0, iy1) = cell_range(a, b);
            for iy in iy0..=iy1 {
                for ix in ix0..=ix1 {
                    let c = iy * nx + ix;
                    counts[c + 1] += 1;
                    zmin[c] = zmin[c].min(a.z as f32);
                    zmax[c] = zmax[c].max(b.z as f32);
                }
            }
        }
        for c in 0..nx * ny {
            counts[c + 1] += counts[c];
        }
        let offsets = counts;
        let mut fill = offsets.clone();
        let mut items = vec![0u32; offsets[nx * ny] as usize];
        for (i, (a, b)) in boxes.iter().enumerate() {
            let (ix0, ix1, iy0, iy1) = cell_range(a, b);
            for iy in iy0..=iy1 {
                for ix in ix0..=ix1 {
                    let c = iy * nx + ix;
                    items[fill[c] as usize] = i as u32;
                    fill[c] += 1;
                }
            }
        }
        Self { prims, x0: lo.x, y0: lo.y, cell, nx, ny, offsets, items, zmin, zmax, bounds: boxes }
    }

    /// Nearest hit with t < t_max (unit direction d).
    pub fn cast(&self, o: DVec3, d: DVec3, t_max: f64) -> Option<SurfaceHit> {
        let (x1, y1) = (self.x0 + self.nx as f64 * self.cell, self.y0 + self.ny as f64 * self.cell);
        // Clip the ray to the grid rectangle.
        let (mut t_in, mut t_out) = (0.0f64, t_max);
        for (oi, di, lo, hi) in [(o.x, d.x, self.x0, x1), (o.y, d.y, self.y0, y1)] {
            if di.abs() < 1e-15 {
                if oi < lo || oi > hi {
                    return None;
                }
            } else {
                let (mut a, mut b) = ((lo - oi) / di, (hi - oi) / di);
                if a > b {
                    std::mem::swap(&mut a, &mut b);
                }
                t_in = t_in.max(a);
                t_out = t_out.min(b);
            }
        }
        if t_in >= t_out {
            return None;
        }
        let p = o + d * t_in;
        // Clamp before truncating: then truncation is floor (no libm call).
        let clampi = |v: f64, n: usize| v.clamp(0.0, n as f64 - 1.0) as isize;
        let mut ix = clampi((p.x - self.x0) / self.cell, self.nx);
        let mut iy = clampi((p.y - self.y0) / self.cell, self.ny);
        let axis = |di: f64, i: isize, origin: f64, oi: f64| -> (isize, f64, f64) {
            if di > 1e-15 {
                (1, (origin + (i + 1) as f64 * self.cell - oi) / di, self.cell / di)
            } else if di < -1e-15 {
                (-1, (origin + i as f64 * self.cell - oi) / di, -self.cell / di)
            } else {
                (0, f64::INFINITY, f64::INFINITY)
            }
        };
        let (sx, mut tx, dtx) = axis(d.x, ix, self.x0, o.x);
        let (sy, mut ty, dty) = axis(d.y, iy, self.y0, o.y);
        let mut best: Option<SurfaceHit> = None;
        let mut t_enter = t_in;
        // Infinite components (axis-parallel rays) give +-inf slabs, which the
        // min/max logic handles; 0 * inf = NaN only when o lies on a face.
        let inv_d = DVec3::ONE / d;
        loop {
            let t_exit = tx.min(ty).min(t_out);
            let limit = best.map_or(t_max, |b| b.t);
            let c = iy as usize * self.nx + ix as usize;
            // z interval the ray spans inside this cell.
            let (za, zb) = (o.z + d.z * t_enter, o.z + d.z * t_exit.min(limit));
            let (zlo, zhi) = if za < zb { (za, zb) } else { (zb, za) };
            if zhi >= self.zmin[c] as f64 && zlo <= self.zmax[c] as f64 {
                for &i in &self.items[self.offsets[c] as usize..self.offsets[c + 1] as usize] {
                    let limit = best.map_or(t_max, |b| b.t);
                    let (lo, hi) = self.bounds[i as usize];
                    if !hits_aabb(o, inv_d, lo, hi, limit) {
                        continue;
                    }
                    if let Some((t, n)) = self.prims[i as usize].intersect(o, d, limit) {
                        best = Some(SurfaceHit { t, normal: n, prim: i });
                    }
                }
            }
            if let Some(b) = best {
                if b.t <= t_exit {
                    return best;
                }
            }
            if t_exit >= t_out {
                return best;
            }
            t_enter = t_exit;
            if tx < ty {
                ix += sx;
                tx += dtx;
                if ix < 0 || ix >= self.nx as isize {
                    return best;
                }
            } else {
                iy += sy;
                ty += dty;
                if iy < 0 || iy >= self.ny as isize {
                    return best;
                }
            }
        }
    }

    /// Reference: every primitive tested (for tests).
    pub fn cast_brute_force(&self, o: DVec3, d: DVec3, t_max: f64) -> Option<SurfaceHit> {
        let mut best: Option<SurfaceHit> = None;
        for (i, p) in self.prims.iter().enumerate() {
            let limit = best.map_or(t_max, |b| b.t);
            if let Some((t, n)) = p.intersect(o, d, limit) {
                best = Some(SurfaceHit { t, normal: n, prim: i as u32 });
            }
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::geom::{Material, Shape};
    use crate::sim::random::Rng;
    use glam::{DAffine3, DMat3};

    #[test]
    fn grid_matches_brute_force() {
        let mut rng = Rng::new(3);
        let prims: Vec<Primitive> = (0..400)
            .map(|i| {
                let c = DVec3::new(rng.range(-60.0, 60.0), rng.range(-60.0, 60.0), rng.range(-1.0, 6.0));
                let pose = DAffine3::from_mat3_translation(DMat3::from_rotation_z(rng.range(0.0, 3.0)), c);
                let shape = match i % 3 {
                    0 => Shape::Cuboid { half: DVec3::new(rng.range(0.2, 4.0), rng.range(0.2, 2.0), rng.range(0.2, 3.0)) },
                    1 => Shape::Cylinder { radius: rng.range(0.1, 1.0), half_height: rng.range(0.5, 4.0) },
                    _ => Shape::Ellipsoid { radii: DVec3::new(rng.range(0.5, 3.0), rng.range(0.5, 3.0), rng.range(0.5, 2.0)) },
                };
                Primitive::new(shape, pose, Material::Building, 0.3)
            })
            .collect();
        let scene = StaticScene::new(prims, 5.0);
        let mut hits = 0;
        for _ in 0..3000 {
            let o = DVec3::new(rng.range(-70.0, 70.0), rng.range(-70.0, 70.0), rng.range(0.0, 3.0));
            let d = DVec3::new(rng.gaussian(), rng.gaussian(), 0.3 * rng.gaussian()).normalize();
            let a = scene.cast(o, d, 120.0);
            let b = scene.cast_brute_force(o, d, 120.0);
            match (a, b) {
                (None, None) => {}
                (Some(a), Some(b)) => {
                    assert!((a.t - b.t).abs() < 1e-9, "{} vs {}", a.t, b.t);
                    hits += 1;
                }
                _ => panic!("grid {:?} vs brute force {:?}", a.map(|h| h.t), b.map(|h| h.t)),
            }
        }
        assert!(hits > 500, "too few hits to be a test: {hits}");
    }
}
