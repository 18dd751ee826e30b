//! The seeded random-number generator of the engine.
//!
//! PCG64 (`rand_pcg::Pcg64`, serialisable, so a saved run resumes with the
//! exact stream). Uniforms use the top 53 bits of a 64-bit draw; normals use
//! the Box-Muller transform, z = sqrt(-2 ln u1) cos(2 pi u2), keeping the
//! second variate sin(...) for the next call. Everything is computed in f64
//! so a seed gives the same numbers for f32 and f64 networks.

use rand::{Rng as _, SeedableRng};
use rand_pcg::Pcg64;
use serde::{Deserialize, Serialize};

/// A seeded, serialisable random-number generator.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Rng {
    inner: Pcg64,
    spare_normal: Option<f64>,
}

impl Rng {
    /// A generator from a 64-bit seed.
    pub fn new(seed: u64) -> Self {
        Rng {
            inner: Pcg64::seed_from_u64(seed),
            spare_normal: None,
        }
    }

    /// An independent generator derived from this one (for a sub-task such
    /// as one learner or one environment), advancing this one by one draw.
    pub fn fork(&mut self) -> Self {
        let s = self.next_u64();
        Rng::new(s ^ 0x9e37_79b9_7f4a_7c15)
    }

    /// A raw 64-bit draw.
    pub fn next_u64(&mut self) -> u64 {
        self.inner.next_u64()
    }

    /// U[0, 1).
    pub fn uniform01(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// U[lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform01()
    }

    /// N(0, 1).
    pub fn normal(&mut self) -> f64 {
        if let Some(z) = self.spare_normal.take() {
            return z;
        }
        // u1 in (0, 1] so the logarithm is finite.
        let u1 = 1.0 - self.uniform01();
        let u2 = self.uniform01();
        let r = (-2.0 * u1.ln()).sqrt();
        let (s, c) = (std::f64::consts::TAU * u2).sin_cos();
        self.spare_normal = Some(r * s);
        r * c
    }

    /// A uniform integer in `0..n` (unbiased, by rejection). `n > 0`.
    pub fn below(&mut self, n: usize) -> usize {
        assert!(n > 0, "Rng::below(0)");
        let n = n as u64;
        let zone = u64::MAX - (u64::MAX % n);
        loop {
            let x = self.next_u64();
            if x < zone {
                return (x % n) as usize;
            }
        }
    }

    /// Shuffles a slice in place (Fisher-Yates).
    pub fn shuffle<T>(&mut self, xs: &mut [T]) {
        for i in (1..xs.len()).rev() {
            let j = self.below(i + 1);
            xs.swap(i, j);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_stream_and_moments() {
        let mut a = Rng::new(7);
        let mut b = Rng::new(7);
        let xs: Vec<f64> = (0..20000).map(|_| a.normal()).collect();
        let ys: Vec<f64> = (0..20000).map(|_| b.normal()).collect();
        assert_eq!(xs, ys);
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / xs.len() as f64;
        assert!(mean.abs() < 0.03, "mean {mean}");
        assert!((var - 1.0).abs() < 0.05, "var {var}");
        let us: Vec<f64> = (0..20000).map(|_| a.uniform(-1.0, 3.0)).collect();
        assert!(us.iter().all(|&u| (-1.0..3.0).contains(&u)));
        let m = us.iter().sum::<f64>() / us.len() as f64;
        assert!((m - 1.0).abs() < 0.05);
    }

    #[test]
    fn serde_round_trip_resumes_the_stream() {
        let mut a = Rng::new(3);
        a.normal();
        let saved = serde_json::to_string(&a).unwrap();
        let mut b: Rng = serde_json::from_str(&saved).unwrap();
        for _ in 0..10 {
            assert_eq!(a.normal().to_bits(), b.normal().to_bits());
        }
    }

    #[test]
    fn below_and_shuffle_cover_everything() {
        let mut r = Rng::new(5);
        let mut counts = [0usize; 7];
        for _ in 0..7000 {
            counts[r.below(7)] += 1;
        }
        assert!(counts.iter().all(|&c| c > 800 && c < 1200), "{counts:?}");
        let mut v: Vec<usize> = (0..50).collect();
        r.shuffle(&mut v);
        let mut s = v.clone();
        s.sort();
        assert_eq!(s, (0..50).collect::<Vec<_>>());
        assert_ne!(v, s);
    }
}
