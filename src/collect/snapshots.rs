//! Policy snapshots: their evaluation and the choice of medium and expert.

use super::{EVAL_SALT, GaussianPolicy, Rng, Task, Tensor, make_envs};
use anyhow::Result;
use rayon::iter::{IntoParallelIterator, ParallelIterator};
use serde::{Deserialize, Serialize};

/// One snapshot of the policy.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Snapshot {
    /// Environment steps done when it was taken.
    pub step: u64,
    /// Undiscounted return of each deterministic evaluation episode.
    pub returns: Vec<f64>,
    /// Their mean.
    pub mean_return: f64,
    /// D4RL normalised score of the mean return.
    pub normalized_score: f64,
}

/// The evaluation episode seeds of a run (the same for every snapshot).
pub fn eval_seeds(seed: u64, n: usize) -> Vec<u64> {
    let mut rng = Rng::new(seed ^ EVAL_SALT);
    (0..n).map(|_| rng.next_u64()).collect()
}

/// The chosen snapshots.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Chosen {
    /// Index of the expert snapshot (highest evaluation return).
    pub expert: usize,
    /// Index of the medium snapshot.
    pub medium: usize,
    /// A third of the expert's return, what medium aims at.
    pub medium_target_return: f64,
}

/// Picks expert and medium (module docs, step 3) for a run whose first
/// update came after `warmup` steps; `None` without snapshots.
pub fn choose(snapshots: &[Snapshot], warmup: u64) -> Option<Chosen> {
    let mut expert = 0;
    for (i, s) in snapshots.iter().enumerate() {
        if s.mean_return > snapshots[expert].mean_return {
            expert = i;
        }
    }
    let target = snapshots.get(expert)?.mean_return / 3.0;
    let trained = |s: &Snapshot| s.step > warmup;
    let any_trained = snapshots[..=expert].iter().any(trained);
    let mut medium: Option<usize> = None;
    for (i, s) in snapshots.iter().enumerate().take(expert + 1) {
        if any_trained && !trained(s) {
            continue;
        }
        let better = medium.is_none_or(|m| {
            (s.mean_return - target).abs() < (snapshots[m].mean_return - target).abs()
        });
        if better {
            medium = Some(i);
        }
    }
    let medium = medium.expect("the expert itself is a candidate");
    Some(Chosen {
        expert,
        medium,
        medium_target_return: target,
    })
}

/// The returns of deterministic episodes of `policy` (action `tanh(mu)`),
/// one per seed, by the shared episode runner
/// ([`crate::train::run_episodes`]); each live episode's action is computed
/// from its own state alone (in parallel), so a return does not depend on
/// which other episodes are still running.
pub fn evaluate(task: Task, policy: &GaussianPolicy<f32>, seeds: &[u64]) -> Result<Vec<f64>> {
    let mut envs = make_envs(task, seeds.len())?;
    let results = crate::train::run_episodes::<f32>(&mut envs, seeds, |_, states| {
        let rows: Vec<Tensor<f32>> = (0..states.rows())
            .into_par_iter()
            .map(|r| policy.mean_action(&states.rows_range(r, r + 1)))
            .collect();
        Tensor::from_fn(states.rows(), rows[0].cols(), |r, j| rows[r].get(0, j))
    })?;
    Ok(results.into_iter().map(|e| e.ret).collect())
}
