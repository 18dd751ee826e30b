//! The bandit's behaviour data and batches (docs/ALGORITHM.md section 8).
//!
//! Reward of an action a in [-1, 1]^2, with noise drawn afresh for every
//! row each time a batch is drawn (the labels are not fixed per point):
//!
//! ```text
//! r(a) = -||a - (0.4, -0.4)|| + nu,   nu ~ N(0, 0.5^2)
//! ```
//!
//! Datasets: 0 has 400 points around each of (-0.6, 0.6) and (0.4, 0.2);
//! 1 around (-0.6, 0.6), (0.4, 0.4) and (-0.4, -0.4), points N(centre,
//! 0.1^2 I); 2 and 3 have 10 points N(centre, 0.05^2 I) around each of the
//! 40 centres of scikit-learn's `make_moons` / `make_circles` (40 samples,
//! no noise; circles with factor 0.8), each axis min-max scaled to
//! [0, 1.1] and shifted by (-0.8, -0.2). Every point is clipped to [-1, 1].
//! A batch is 128 distinct rows drawn uniformly.

use crate::env::bandit::{REWARD_NOISE, true_reward};
use crate::tensor::Rng;

/// `n` evenly spaced points from `lo` to `hi`, `hi` included or not
/// (numpy's `linspace` with `endpoint`).
fn linspace(lo: f64, hi: f64, n: usize, endpoint: bool) -> Vec<f64> {
    let div = if endpoint { n - 1 } else { n } as f64;
    let step = (hi - lo) / div;
    (0..n).map(|i| lo + i as f64 * step).collect()
}

/// scikit-learn's `make_moons(n_samples=40, noise=None)` without shuffling:
/// 20 points on the upper half circle, then 20 on the lower one shifted by
/// (1, -0.5).
fn moons() -> Vec<[f64; 2]> {
    let th = linspace(0.0, std::f64::consts::PI, 20, true);
    let outer = th.iter().map(|t| [t.cos(), t.sin()]);
    let inner = th.iter().map(|t| [1.0 - t.cos(), 1.0 - t.sin() - 0.5]);
    outer.chain(inner).collect()
}

/// scikit-learn's `make_circles(n_samples=40, noise=None, factor=0.8)`
/// without shuffling: 20 points on the unit circle, then 20 on the circle
/// of radius 0.8, at the same 20 angles from 0 (2 pi excluded).
fn circles() -> Vec<[f64; 2]> {
    let th = linspace(0.0, std::f64::consts::TAU, 20, false);
    let outer = th.iter().map(|t| [t.cos(), t.sin()]);
    let inner = th.iter().map(|t| [0.8 * t.cos(), 0.8 * t.sin()]);
    outer.chain(inner).collect()
}

/// Each axis min-max scaled to [0, 1.1], then shifted by (-0.8, -0.2).
fn fit_to_plot(points: Vec<[f64; 2]>) -> Vec<[f64; 2]> {
    let shift = [-0.8, -0.2];
    let mut out = points.clone();
    for k in 0..2 {
        let lo = points.iter().map(|p| p[k]).fold(f64::INFINITY, f64::min);
        let hi = points
            .iter()
            .map(|p| p[k])
            .fold(f64::NEG_INFINITY, f64::max);
        for (o, p) in out.iter_mut().zip(&points) {
            o[k] = (p[k] - lo) / (hi - lo) * 1.1 + shift[k];
        }
    }
    out
}

/// The cluster centres, points per centre and per-point spread of dataset
/// `which` (0..=3).
pub fn centres(which: usize) -> Option<(Vec<[f64; 2]>, usize, f64)> {
    match which {
        0 => Some((vec![[-0.6, 0.6], [0.4, 0.2]], 400, 0.1)),
        1 => Some((vec![[-0.6, 0.6], [0.4, 0.4], [-0.4, -0.4]], 400, 0.1)),
        2 => Some((fit_to_plot(moons()), 10, 0.05)),
        3 => Some((fit_to_plot(circles()), 10, 0.05)),
        _ => None,
    }
}

/// The behaviour actions of one bandit dataset (the state is the constant 0
/// and every step is terminal, so the actions are the whole dataset).
#[derive(Clone, Debug, PartialEq)]
pub struct BanditData {
    /// Behaviour actions, centre after centre.
    pub actions: Vec<[f64; 2]>,
}

impl BanditData {
    /// Draws dataset `which` (0..=3) from `rng`; `None` for another number.
    pub fn generate(which: usize, rng: &mut Rng) -> Option<BanditData> {
        let (cs, per, spread) = centres(which)?;
        let mut actions = Vec::with_capacity(cs.len() * per);
        for c in &cs {
            for _ in 0..per {
                actions.push([
                    (c[0] + spread * rng.normal()).clamp(-1.0, 1.0),
                    (c[1] + spread * rng.normal()).clamp(-1.0, 1.0),
                ]);
            }
        }
        Some(BanditData { actions })
    }

    /// Number of behaviour points.
    pub fn len(&self) -> usize {
        self.actions.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }

    /// The noise-free reward of every behaviour point.
    pub fn true_rewards(&self) -> Vec<f64> {
        self.actions.iter().map(|&a| true_reward(a)).collect()
    }

    /// Noisy rewards of `rows`, with fresh noise for each from `rng`.
    pub fn noisy_rewards(&self, rows: &[usize], rng: &mut Rng) -> Vec<f64> {
        rows.iter()
            .map(|&k| true_reward(self.actions[k]) + REWARD_NOISE * rng.normal())
            .collect()
    }
}

/// Draws batches of distinct rows, uniformly: a partial Fisher-Yates
/// shuffle of a persistent permutation, so each draw is a uniform
/// `k`-subset in a uniform order, in O(k).
#[derive(Clone, Debug)]
pub struct DistinctRows {
    perm: Vec<usize>,
    rng: Rng,
}

impl DistinctRows {
    /// Batches from rows `0..n`, drawn with `rng`.
    pub fn new(n: usize, rng: Rng) -> Self {
        DistinctRows {
            perm: (0..n).collect(),
            rng,
        }
    }

    /// `k` distinct rows (`k` <= n).
    pub fn draw(&mut self, k: usize) -> &[usize] {
        let n = self.perm.len();
        assert!(k <= n, "a batch of {k} distinct rows from {n}");
        for i in 0..k {
            let j = i + self.rng.below(n - i);
            self.perm.swap(i, j);
        }
        &self.perm[..k]
    }

    /// A batch of `k` distinct rows with fresh noisy rewards.
    pub fn draw_with_rewards(&mut self, data: &BanditData, k: usize) -> (Vec<usize>, Vec<f64>) {
        let rows = self.draw(k).to_vec();
        let rewards = data.noisy_rewards(&rows, &mut self.rng);
        (rows, rewards)
    }
}
