//! Reproducible randomness for the simulator: keyed streams so that a ray's
//! draws depend only on (seed, frame, beam, column), never on which thread ran
//! it, plus Gaussian (Box-Muller) and exponential variates on SplitMix64.

use crate::rng::SplitMix64;

/// Stream tags keep the world, the sensor calibration and the per-ray draws
/// statistically independent even when they share a seed.
pub const STREAM_WORLD: u64 = 0x5752_4c44; // "WRLD"
/// The sensor's beam calibration.
pub const STREAM_CALIB: u64 = 0x4341_4c42; // "CALB"
/// Per-frame draws.
pub const STREAM_FRAME: u64 = 0x4652_4d45; // "FRME"
/// Per-ray draws (noise, dropouts).
pub const STREAM_RAY: u64 = 0x5241_5953; // "RAYS"
/// Flying-objects pairs.
pub const STREAM_FLYING: u64 = 0x464c_5947; // "FLYG"

/// SplitMix64's finaliser: a good 64-bit mixer.
pub fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A generator whose state is a hash of the seed, a stream tag and up to
/// three indices (e.g. frame, beam, column).
pub fn keyed(seed: u64, stream: u64, a: u64, b: u64, c: u64) -> Rng {
    let mut h = mix64(seed ^ 0x9E37_79B9_7F4A_7C15);
    for v in [stream, a, b, c] {
        h = mix64(h ^ v.wrapping_mul(0xD6E8_FEB8_6659_FD93));
    }
    Rng::new(h)
}

/// SplitMix64 with the continuous distributions the simulator needs.
#[derive(Clone, Debug)]
pub struct Rng {
    inner: SplitMix64,
}

impl Rng {
    /// A generator seeded with `seed` (see [`keyed`] for per-ray streams).
    pub fn new(seed: u64) -> Self {
        Self { inner: SplitMix64::new(seed) }
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.inner.next_u64()
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        self.inner.next_f64()
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// True with probability p.
    pub fn chance(&mut self, p: f64) -> bool {
        self.uniform() < p
    }

    /// Uniform integer in [0, n).
    pub fn below(&mut self, n: u64) -> u64 {
        self.inner.below(n)
    }

    /// +1 or -1 with equal probability.
    pub fn sign(&mut self) -> f64 {
        if self.next_u64() & 1 == 0 {
            1.0
        } else {
            -1.0
        }
    }

    /// Standard normal by Box-Muller (one of the pair is used: simpler and
    /// keeps the draw count per call fixed, which keeps streams aligned).
    pub fn gaussian(&mut self) -> f64 {
        // 1 - u lies in (0, 1], so the log is finite.
        let u1 = 1.0 - self.uniform();
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    /// Two independent standard normals from one Box-Muller draw; the
    /// first equals what [`Rng::gaussian`] would have returned.
    pub fn gaussian_pair(&mut self) -> (f64, f64) {
        let u1 = 1.0 - self.uniform();
        let u2 = self.uniform();
        let radius = (-2.0 * u1.ln()).sqrt();
        let (s, c) = (std::f64::consts::TAU * u2).sin_cos();
        (radius * c, radius * s)
    }

    /// Normal with mean 0 and standard deviation sigma.
    pub fn normal(&mut self, sigma: f64) -> f64 {
        sigma * self.gaussian()
    }

    /// Exponential with the given mean.
    pub fn exponential(&mut self, mean: f64) -> f64 {
        -mean * (1.0 - self.uniform()).ln()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keyed_streams_differ_and_repeat() {
        let a = keyed(1, STREAM_RAY, 0, 5, 7).next_u64();
        assert_eq!(a, keyed(1, STREAM_RAY, 0, 5, 7).next_u64());
        assert_ne!(a, keyed(1, STREAM_RAY, 0, 7, 5).next_u64());
        assert_ne!(a, keyed(2, STREAM_RAY, 0, 5, 7).next_u64());
        assert_ne!(a, keyed(1, STREAM_FRAME, 0, 5, 7).next_u64());
    }

    #[test]
    fn gaussian_moments() {
        let mut r = Rng::new(42);
        let n = 200_000;
        let (mut s, mut s2) = (0.0, 0.0);
        for _ in 0..n {
            let g = r.gaussian();
            s += g;
            s2 += g * g;
        }
        let mean = s / n as f64;
        let var = s2 / n as f64 - mean * mean;
        assert!(mean.abs() < 0.01, "mean {mean}");
        assert!((var - 1.0).abs() < 0.02, "var {var}");
    }

    #[test]
    fn gaussian_pair_is_uncorrelated_unit_normal() {
        let mut r = Rng::new(9);
        let n = 200_000;
        let (mut sa, mut sb, mut sab, mut sbb) = (0.0, 0.0, 0.0, 0.0);
        for _ in 0..n {
            let (a, b) = r.gaussian_pair();
            sa += a;
            sb += b;
            sab += a * b;
            sbb += b * b;
        }
        let nf = n as f64;
        assert!((sa / nf).abs() < 0.01 && (sb / nf).abs() < 0.01);
        assert!((sbb / nf - 1.0).abs() < 0.02, "var {}", sbb / nf);
        assert!((sab / nf).abs() < 0.01, "cov {}", sab / nf);
        let (mut p, mut q) = (Rng::new(4), Rng::new(4));
        assert_eq!(p.gaussian_pair().0, q.gaussian());
    }

    #[test]
    fn exponential_mean() {
        let mut r = Rng::new(7);
        let n = 100_000;
        let m: f64 = (0..n).map(|_| r.exponential(0.3)).sum::<f64>() / n as f64;
        assert!((m - 0.3).abs() < 0.01, "mean {m}");
    }
}
