//! The bandit's four learners (docs/ALGORITHM.md section 8): plain
//! diffusion behaviour cloning ([`DiffusionBc`]) and DAC with hard,
//! denoised and soft guidance ([`Agent`] with [`DacConfig::bandit`]), all
//! trained on batches of 128 distinct rows with fresh reward noise, then
//! scored by the true reward and the behaviour support of their samples.

use serde::{Deserialize, Serialize};

use super::data::{BanditData, DistinctRows};
use crate::dac::Agent;
use crate::dac::bc::DiffusionBc;
use crate::dac::config::{DacConfig, Guidance};
use crate::data::Batch;
use crate::env::bandit::true_reward;
use crate::plot::Grid;
use crate::tensor::{Rng, Tensor};

/// Distance within which a sample counts as on the behaviour support.
pub const SUPPORT_RADIUS: f64 = 0.1;

/// The four learners, in the order they are reported.
pub const LEARNERS: [(&str, Guidance); 4] = [
    ("bc", Guidance::None),
    ("hard", Guidance::Hard),
    ("denoised", Guidance::Denoised),
    ("soft", Guidance::Soft),
];

/// A trained bandit learner.
#[derive(Clone, Debug)]
pub enum Learner {
    /// The behaviour-cloning learner.
    Bc(Box<DiffusionBc<f32>>),
    /// A DAC learner (hard, denoised or soft guidance).
    Dac(Box<Agent<f32>>),
}

impl Learner {
    /// A fresh learner for `guidance` (`None`: behaviour cloning) for a run
    /// of `steps` steps (the horizon of BC's learning-rate decay).
    pub fn new(guidance: Guidance, steps: u64, seed: u64) -> Self {
        match guidance {
            Guidance::None => Learner::Bc(Box::new(
                DiffusionBc::new(DacConfig::bandit_bc(steps), seed)
                    .expect("the bandit's BC settings are valid"),
            )),
            g => Learner::Dac(Box::new(
                Agent::new(DacConfig::bandit(g), seed).expect("the bandit settings are valid"),
            )),
        }
    }

    /// Batch size of the settings.
    pub fn batch_size(&self) -> usize {
        match self {
            Learner::Bc(l) => l.cfg.batch_size,
            Learner::Dac(a) => a.cfg.batch_size,
        }
    }

    /// One training step; returns the step's loss to report (the critic's
    /// for DAC, the noise regression's for BC) and whether every statistic
    /// of the step is finite.
    pub fn update(&mut self, batch: &Batch<f32>) -> (f64, bool) {
        match self {
            Learner::Bc(l) => {
                let v = l.update(&batch.s, &batch.a);
                (v, v.is_finite())
            }
            Learner::Dac(a) => {
                let st = a.update(batch);
                (st.critic_loss, st.all_finite())
            }
        }
    }

    /// Samples `n` actions (N_a = 1: straight from the actor).
    pub fn sample(&self, n: usize, seed: u64) -> Vec<[f64; 2]> {
        let s = Tensor::<f32>::zeros(n, 1);
        let mut rng = Rng::new(seed);
        let a = match self {
            Learner::Bc(l) => l.act(&s, &mut rng),
            Learner::Dac(a) => a.act(&s, &mut rng),
        };
        (0..n)
            .map(|i| [a.get(i, 0) as f64, a.get(i, 1) as f64])
            .collect()
    }

    /// The DAC agent, if this is one.
    pub fn agent(&self) -> Option<&Agent<f32>> {
        match self {
            Learner::Dac(a) => Some(a),
            Learner::Bc(_) => None,
        }
    }
}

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

/// Progress of a training run, reported every `min(100, steps / 10)` steps
/// (at least every step) and at the end.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Progress {
    /// Steps done.
    pub step: u64,
    /// The last step's loss (critic loss for DAC, noise regression for BC).
    pub loss: f64,
}

/// Trains the learner for `guidance` for `steps` steps on `data`, each
/// batch 128 distinct rows with fresh reward noise; returns it with the
/// first step whose statistics were not finite, if any.
pub fn train_learner(
    data: &BanditData,
    guidance: Guidance,
    steps: u64,
    seed: u64,
    progress: &dyn Fn(Progress),
) -> (Learner, Option<u64>) {
    train_learner_with(data, guidance, steps, seed, progress, &mut |_, _| {})
}

/// [`train_learner`], calling `after` with the step count and the learner
/// after every step (the animation's frames).
pub fn train_learner_with(
    data: &BanditData,
    guidance: Guidance,
    steps: u64,
    seed: u64,
    progress: &dyn Fn(Progress),
    after: &mut dyn FnMut(u64, &Learner),
) -> (Learner, Option<u64>) {
    let mut learner = Learner::new(guidance, steps, seed);
    let bsz = learner.batch_size();
    let mut rows = DistinctRows::new(data.len(), Rng::new(seed ^ 0xb47c4));
    let mut batch = Batch {
        s: Tensor::zeros(bsz, 1),
        a: Tensor::zeros(bsz, 2),
        r: Tensor::zeros(bsz, 1),
        s2: Tensor::zeros(bsz, 1),
        mask: Tensor::zeros(bsz, 1),
    };
    let mut first_bad = None;
    let every = (steps / 10).clamp(1, 100);
    after(0, &learner);
    for step in 0..steps {
        let (idx, rewards) = rows.draw_with_rewards(data, bsz);
        for (i, (&k, &r)) in idx.iter().zip(&rewards).enumerate() {
            batch.a.set(i, 0, data.actions[k][0] as f32);
            batch.a.set(i, 1, data.actions[k][1] as f32);
            batch.r.set(i, 0, r as f32);
        }
        let (loss, finite) = learner.update(&batch);
        if first_bad.is_none() && !finite {
            first_bad = Some(step + 1);
        }
        after(step + 1, &learner);
        if (step + 1).is_multiple_of(every) || step + 1 == steps {
            progress(Progress {
                step: step + 1,
                loss,
            });
        }
    }
    (learner, first_bad)
}

/// The mean target-critic value on a regular `res` x `res` grid over
/// [lo, hi]^2 (row-major: `values[iy * res + ix]`).
pub fn critic_grid(agent: &Agent<f32>, res: usize, lo: f64, hi: f64) -> Grid {
    let xs: Vec<f64> = (0..res)
        .map(|i| lo + (hi - lo) * i as f64 / (res - 1) as f64)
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
