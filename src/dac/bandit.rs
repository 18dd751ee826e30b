//! The paper's 2-D bandit (DAC-SPEC section 8): a check of the guidance
//! terms that needs no simulator.
//!
//! The state is a constant 0 (obs dim 1), actions are 2-D, every step is
//! terminal (mask 0), so the critic regresses the reward
//!
//! ```text
//! r(a) = -||a - (0.4, -0.4)|| + N(0, 0.5^2).
//! ```
//!
//! Behaviour data: dataset 0 has 400 points around each of (-0.6, 0.6) and
//! (0.4, 0.2); dataset 1 around (-0.6, 0.6), (0.4, 0.4) and (-0.4, -0.4);
//! points are N(centre, 0.1^2 I) clipped to [-1, 1]. Datasets 2 and 3 are the
//! authors' "moons" and "circles" shapes: 40 centres along two interleaved
//! half circles or two concentric circles, 10 points each, N(centre,
//! 0.05^2 I).
//!
//! Four learners train on the same data with the same networks: diffusion
//! behaviour cloning (no guidance), hard, denoised and soft guidance.

use serde::{Deserialize, Serialize};

use super::agent::{Agent, Batch, StepStats};
use super::config::{DacConfig, Guidance};
use crate::plot::Grid;
use crate::tensor::{Rng, Tensor};

/// The point the reward is centred on.
pub const REWARD_CENTRE: [f64; 2] = [0.4, -0.4];
/// Standard deviation of the reward noise.
pub const REWARD_NOISE: f64 = 0.5;
/// Distance within which a sample counts as on the behaviour support.
pub const SUPPORT_RADIUS: f64 = 0.1;

/// The noise-free reward -||a - (0.4, -0.4)||.
pub fn true_reward(a: [f64; 2]) -> f64 {
    -((a[0] - REWARD_CENTRE[0]).powi(2) + (a[1] - REWARD_CENTRE[1]).powi(2)).sqrt()
}

/// The behaviour data of one bandit dataset.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BanditData {
    /// Behaviour actions.
    pub actions: Vec<[f64; 2]>,
    /// Their noisy rewards.
    pub rewards: Vec<f64>,
}

/// The cluster centres and per-point spread of dataset `which` (0..=3).
pub fn centres(which: usize) -> Option<(Vec<[f64; 2]>, usize, f64)> {
    match which {
        0 => Some((vec![[-0.6, 0.6], [0.4, 0.2]], 400, 0.1)),
        1 => Some((vec![[-0.6, 0.6], [0.4, 0.4], [-0.4, -0.4]], 400, 0.1)),
        2 => {
            // Two interleaved half circles (radius 0.5) fitted into [-1, 1]^2.
            let c = (0..40)
                .map(|k| {
                    let (half, i) = (k / 20, k % 20);
                    let th = std::f64::consts::PI * i as f64 / 19.0;
                    if half == 0 {
                        [-0.25 + 0.5 * th.cos(), -0.1 + 0.5 * th.sin()]
                    } else {
                        [0.25 - 0.5 * th.cos(), 0.1 - 0.5 * th.sin()]
                    }
                })
                .collect();
            Some((c, 10, 0.05))
        }
        3 => {
            // Two concentric circles, radii 0.8 and 0.4, 20 centres each.
            let c = (0..40)
                .map(|k| {
                    let (ring, i) = (k / 20, k % 20);
                    let r = if ring == 0 { 0.8 } else { 0.4 };
                    let th = std::f64::consts::TAU * i as f64 / 20.0;
                    [r * th.cos(), r * th.sin()]
                })
                .collect();
            Some((c, 10, 0.05))
        }
        _ => None,
    }
}

/// Draws dataset `which` (0..=3) from `rng`.
pub fn make_dataset(which: usize, rng: &mut Rng) -> Option<BanditData> {
    let (cs, per, spread) = centres(which)?;
    let mut actions = Vec::with_capacity(cs.len() * per);
    let mut rewards = Vec::with_capacity(cs.len() * per);
    for c in &cs {
        for _ in 0..per {
            let a = [
                (c[0] + spread * rng.normal()).clamp(-1.0, 1.0),
                (c[1] + spread * rng.normal()).clamp(-1.0, 1.0),
            ];
            actions.push(a);
            rewards.push(true_reward(a) + REWARD_NOISE * rng.normal());
        }
    }
    Some(BanditData { actions, rewards })
}

/// The four learners, in the order they are reported.
pub const LEARNERS: [(&str, Guidance); 4] = [
    ("bc", Guidance::None),
    ("hard", Guidance::Hard),
    ("denoised", Guidance::Denoised),
    ("soft", Guidance::Soft),
];

/// What one learner's samples look like.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LearnerResult {
    /// Mean noise-free reward of the samples.
    pub mean_true_reward: f64,
    /// Fraction of samples within 0.1 of their nearest behaviour point.
    pub in_support: f64,
    /// The sampled actions.
    pub samples: Vec<[f64; 2]>,
    /// How many samples are NaN or infinite (a diverged learner).
    pub non_finite_samples: usize,
    /// The first training step whose statistics were not finite, if any.
    pub diverged_at_step: Option<u64>,
}

/// Mean true reward and support fraction of `samples` against `data`.
pub fn score_samples(data: &BanditData, samples: &[[f64; 2]]) -> (f64, f64) {
    let mean = samples.iter().map(|&a| true_reward(a)).sum::<f64>() / samples.len() as f64;
    let near = samples
        .iter()
        .filter(|a| {
            data.actions.iter().any(|b| {
                (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) <= SUPPORT_RADIUS * SUPPORT_RADIUS
            })
        })
        .count();
    (mean, near as f64 / samples.len() as f64)
}

/// Trains one learner for `steps` steps on `data` (batches drawn as
/// shuffled passes without replacement); returns it with the first step
/// whose statistics were not finite, if any. Calls `progress(step)` every
/// 100 steps with that step's statistics. The settings are [`DacConfig::bandit`] with `total_steps`
/// set to `steps`.
pub fn train_learner(
    data: &BanditData,
    guidance: Guidance,
    steps: u64,
    seed: u64,
    progress: &dyn Fn(u64, &StepStats),
) -> (Agent<f32>, Option<u64>) {
    let first_bad = std::cell::Cell::new(None);
    let mut cfg = DacConfig::bandit(guidance);
    cfg.total_steps = steps;
    let mut agent = Agent::<f32>::new(cfg, seed).expect("the bandit settings are valid");
    let bsz = agent.cfg.batch_size;
    let n = data.actions.len();
    let mut order: Vec<usize> = (0..n).collect();
    let mut pos = n;
    let mut batch_rng = Rng::new(seed ^ 0xb47c4);
    let mut batch = Batch {
        s: Tensor::zeros(bsz, 1),
        a: Tensor::zeros(bsz, 2),
        r: Tensor::zeros(bsz, 1),
        s2: Tensor::zeros(bsz, 1),
        mask: Tensor::zeros(bsz, 1),
    };
    for step in 0..steps {
        for i in 0..bsz {
            if pos == n {
                batch_rng.shuffle(&mut order);
                pos = 0;
            }
            let k = order[pos];
            pos += 1;
            batch.a.set(i, 0, data.actions[k][0] as f32);
            batch.a.set(i, 1, data.actions[k][1] as f32);
            batch.r.set(i, 0, data.rewards[k] as f32);
        }
        let st = agent.update(&batch);
        if first_bad.get().is_none() && !st.all_finite() {
            first_bad.set(Some(step + 1));
        }
        if (step + 1) % 100 == 0 || step + 1 == steps {
            progress(step + 1, &st);
        }
    }
    (agent, first_bad.get())
}

/// Samples `n` actions from a trained learner (N_a = 1: straight from the actor).
pub fn sample_actions(agent: &Agent<f32>, n: usize, seed: u64) -> Vec<[f64; 2]> {
    let s = Tensor::<f32>::zeros(n, 1);
    let a = agent.act(&s, &mut Rng::new(seed));
    (0..n)
        .map(|i| [a.get(i, 0) as f64, a.get(i, 1) as f64])
        .collect()
}

/// The mean target-critic value on a regular `res` x `res` grid over
/// [-1, 1]^2 (row-major: `values[iy * res + ix]`).
pub fn critic_grid(agent: &Agent<f32>, res: usize) -> Grid {
    let xs: Vec<f64> = (0..res)
        .map(|i| -1.0 + 2.0 * i as f64 / (res - 1) as f64)
        .collect();
    let n = res * res;
    let s = Tensor::<f32>::zeros(n, 1);
    let a = Tensor::from_fn(n, 2, |k, j| {
        if j == 0 {
            xs[k % res] as f32
        } else {
            xs[k / res] as f32
        }
    });
    let q = agent.critic_tar.mean_q(&s, &a);
    Grid {
        xs: xs.clone(),
        ys: xs,
        values: (0..n).map(|k| q.get(k, 0) as f64).collect(),
    }
}
