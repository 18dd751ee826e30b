//! The evaluation protocol (docs/ALGORITHM.md section 7): N episodes (10 by default)
//! run in lockstep, one batched policy call per step for all live episodes,
//! the action clipped to [-1, 1] before the environment; per-episode return
//! and normalised D4RL score, and their summary statistics.
//!
//! Randomness is per episode. Episode i has its own seed `seeds[i]`: the
//! environment is reset with it, and a policy generator
//! `Rng::new(seeds[i] ^ POLICY_SALT)` draws that episode's sampling noise
//! (the N_a candidate chains of each step) and its candidate choice. The
//! batched call ([`act_per_episode`]) takes all live states and computes
//! each episode's block of N_a candidates on its own (in parallel), with
//! that episode's generator. So an episode's trajectory depends only on its
//! seed, and evaluating the N episodes in lockstep gives bit-identical
//! returns to evaluating them one by one (tests/it/train_eval.rs).
//!
//! Statistics: mean, median (mean of the two middle values for an even
//! count), population standard deviation, min and max of the returns; the
//! normalised score is the run's [`Scoring`] of the mean return (D4RL's
//! reference returns, or Minari's `ref_min_score` / `ref_max_score`; equal
//! to the mean of the per-episode scores, the map being affine), or for
//! antmaze without Minari references 100 x the success rate.

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};

use rayon::prelude::*;

use crate::dac::Agent;
use crate::dac::policy::Acting;
use crate::env::Env;
use crate::task::Scoring;
use crate::task::Task;
use crate::tensor::{Float, Rng, Tensor};

/// Mixed into an episode's seed to seed its policy generator (so the
/// policy noise is not the environment's reset noise stream).
pub const POLICY_SALT: u64 = 0x5eed_0fa0_7105_u64;

/// One evaluated episode.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Episode {
    /// The episode's seed (environment reset and policy noise).
    pub seed: u64,
    /// Undiscounted return.
    pub ret: f64,
    /// Steps taken.
    pub length: usize,
    /// Normalised D4RL score (`None` for the bandit): of the return, or
    /// for antmaze 100 if the goal was reached, else 0.
    pub score: Option<f64>,
    /// The goal was reached at some step (antmaze, pen; the kitchen: every
    /// task done; false for tasks without a goal).
    #[serde(default)]
    pub success: bool,
    /// Tasks done in the episode (the kitchen).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tasks_completed: Option<usize>,
}

/// How one episode of [`run_episodes`] went.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EpisodeEnd {
    /// Undiscounted return.
    pub ret: f64,
    /// Steps taken.
    pub length: usize,
    /// The goal was reached at some step.
    pub success: bool,
    /// Tasks done, for tasks made of several ([`Env::tasks_completed`]).
    pub tasks_completed: Option<usize>,
}

/// Whether a task's episodes have a goal whose rate `eval.csv` reports.
pub fn has_success(task: Task) -> bool {
    matches!(task, Task::Antmaze | Task::Pen | Task::Kitchen)
}

/// The normalised score of one episode: antmaze's is 100 x success (its
/// D4RL references are 0 and 1 and success is what they measure),
/// otherwise [`Task::normalized_score`] of the return.
pub fn episode_score(task: Task, ret: f64, success: bool) -> Option<f64> {
    Scoring::of_task(task).score(ret, success)
}

/// Summary of an evaluation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvalStats {
    /// The task evaluated in.
    pub task: Task,
    /// Every episode, in seed order.
    pub episodes: Vec<Episode>,
    /// Mean return.
    pub mean: f64,
    /// Median return.
    pub median: f64,
    /// Population standard deviation of the returns.
    pub std: f64,
    /// Smallest return.
    pub min: f64,
    /// Largest return.
    pub max: f64,
    /// Normalised score (`None` for the bandit): of the mean return, or
    /// for antmaze 100 x the success rate.
    pub score: Option<f64>,
    /// Fraction of episodes that reached the goal (antmaze, pen, kitchen).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub success_rate: Option<f64>,
    /// Mean number of tasks done per episode (the kitchen).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tasks_completed: Option<f64>,
}

impl EvalStats {
    /// The statistics of `episodes` (at least one), scored by the task's
    /// default ([`Scoring::of_task`]).
    pub fn from_episodes(task: Task, episodes: Vec<Episode>) -> Result<EvalStats> {
        EvalStats::from_episodes_scored(task, Scoring::of_task(task), episodes)
    }

    /// The statistics of `episodes` (at least one), scored by `scoring`.
    pub fn from_episodes_scored(
        task: Task,
        scoring: Scoring,
        episodes: Vec<Episode>,
    ) -> Result<EvalStats> {
        if episodes.is_empty() {
            bail!("an evaluation needs at least one episode");
        }
        let r: Vec<f64> = episodes.iter().map(|e| e.ret).collect();
        let n = r.len() as f64;
        let mean = r.iter().sum::<f64>() / n;
        let std = (r.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
        let mut sorted = r.clone();
        sorted.sort_by(f64::total_cmp);
        let m = sorted.len();
        let median = if m % 2 == 1 {
            sorted[m / 2]
        } else {
            0.5 * (sorted[m / 2 - 1] + sorted[m / 2])
        };
        let success_rate =
            has_success(task).then(|| episodes.iter().filter(|e| e.success).count() as f64 / n);
        let tasks_completed = episodes
            .iter()
            .map(|e| e.tasks_completed.map(|t| t as f64))
            .sum::<Option<f64>>()
            .map(|t| t / n);
        let score = match (scoring, success_rate) {
            (Scoring::Success, Some(s)) => Some(100.0 * s),
            (Scoring::Success, None) => None,
            (sc, _) => sc.score(mean, false),
        };
        Ok(EvalStats {
            task,
            mean,
            median,
            std,
            min: sorted[0],
            max: sorted[m - 1],
            score,
            success_rate,
            tasks_completed,
            episodes,
        })
    }
}

/// `n` episode seeds for the evaluation of a run seeded `run_seed` after
/// `step` training steps: a fixed function of both, so `dac eval` on a
/// checkpoint repeats the evaluation made when it was written.
pub fn eval_seeds(run_seed: u64, step: u64, n: usize) -> Vec<u64> {
    let mut rng = Rng::new(run_seed ^ 0xe7a1_5eed ^ step.rotate_left(32));
    (0..n).map(|_| rng.next_u64()).collect()
}

/// The policy generator of the episode seeded `seed`.
pub fn policy_rng(seed: u64) -> Rng {
    Rng::new(seed ^ POLICY_SALT)
}

/// Actions for `n` states (n x obs), row i drawing all its randomness from
/// `rngs[i]`: row i's action is [`Agent::act`] on that state alone with
/// `rngs[i]` (its N_a candidate chains as one block), computed by `acting`
/// (the frozen [`crate::dac::policy::FrozenPolicy`] when there is one). The rows' blocks are
/// computed in parallel; each depends only on its own state and generator,
/// never on the other rows (a dense product over a batch of rows does not
/// give bit-identical rows for different batch sizes, so the rows are not
/// stacked into one product). Not clipped.
pub fn act_per_episode<T: Float>(
    acting: &Acting<'_, T>,
    states: &Tensor<T>,
    rngs: &mut [Rng],
) -> Tensor<T> {
    let n = states.rows();
    assert_eq!(rngs.len(), n, "one generator per state");
    let rows: Vec<Tensor<T>> = rngs
        .par_iter_mut()
        .enumerate()
        .map(|(i, rng)| acting.act(&states.rows_range(i, i + 1), rng))
        .collect();
    let d = acting.act_dim();
    Tensor::from_fn(n, d, |i, j| rows[i].get(0, j))
}

/// What the watcher of [`run_episodes_watched`] is shown: one episode
/// right after its reset (`length` 0) or right after one of its steps.
pub struct Moment<'a> {
    /// The episode's index in the seeds.
    pub episode: usize,
    /// Its environment, in the state reached.
    pub env: &'a mut dyn Env,
    /// Steps taken so far.
    pub length: usize,
    /// Return so far.
    pub ret: f64,
    /// The goal was reached at some step so far.
    pub success: bool,
    /// The episode just ended.
    pub done: bool,
}

/// Runs one episode per seed in lockstep, episode i in `envs[i]` (at
/// least as many environments as seeds): each step, `act(live, states)`
/// gets the live episodes' indices and their states (one row each) and
/// returns one action row per live episode; the actions are clipped to
/// [-1, 1] and those environments stepped. Returns each episode's return,
/// length and whether it reached the goal at some step. The one episode
/// runner of `dac` (evaluation here, the
/// snapshots' evaluation of `dac collect`, the videos of `dac record`).
pub fn run_episodes<T: Float>(
    envs: &mut [Box<dyn Env>],
    seeds: &[u64],
    act: impl FnMut(&[usize], &Tensor<T>) -> Tensor<T>,
) -> Result<Vec<EpisodeEnd>> {
    run_episodes_watched(envs, seeds, act, |_| Ok(()))
}

/// Seconds between two progress lines of a long evaluation (on stderr).
const PROGRESS_EVERY_S: u64 = 30;

/// [`run_episodes`], showing `watch` every episode after its reset and
/// after each of its steps ([`Moment`]); an error from `watch` ends the
/// run with it. Watching changes nothing in the episodes.
pub fn run_episodes_watched<T: Float>(
    envs: &mut [Box<dyn Env>],
    seeds: &[u64],
    mut act: impl FnMut(&[usize], &Tensor<T>) -> Tensor<T>,
    mut watch: impl FnMut(Moment<'_>) -> Result<()>,
) -> Result<Vec<EpisodeEnd>> {
    let n = seeds.len();
    if n == 0 {
        bail!("an evaluation needs at least one episode");
    }
    if envs.len() < n {
        bail!("{} environments for {n} episodes", envs.len());
    }
    let od = envs[0].obs_dim();
    let mut obs: Vec<Vec<f64>> = Vec::with_capacity(n);
    for (i, (e, &s)) in envs.iter_mut().zip(seeds).enumerate() {
        obs.push(e.reset(s));
        watch(Moment {
            episode: i,
            env: &mut **e,
            length: 0,
            ret: 0.0,
            success: false,
            done: false,
        })?;
    }
    let mut ret = vec![0.0f64; n];
    let mut len = vec![0usize; n];
    let mut success = vec![false; n];
    let mut tasks = vec![None; n];
    let mut live: Vec<usize> = (0..n).collect();
    let started = std::time::Instant::now();
    let mut told = 0u64;
    while !live.is_empty() {
        // A long evaluation says how far it is, every PROGRESS_EVERY_S.
        let t = started.elapsed().as_secs();
        if t >= (told + 1) * PROGRESS_EVERY_S {
            told = t / PROGRESS_EVERY_S;
            eprintln!(
                "evaluation: {t} s, {} of {n} episodes ended, the others at step {} of at most {}",
                n - live.len(),
                len[live[0]],
                envs[live[0]].max_episode_steps()
            );
        }
        let states = Tensor::from_fn(live.len(), od, |r, j| T::from_f64(obs[live[r]][j]));
        let actions = act(&live, &states);
        let mut still = Vec::with_capacity(live.len());
        for (r, &i) in live.iter().enumerate() {
            let a: Vec<f64> = (0..actions.cols())
                .map(|j| actions.get(r, j).to_f64().clamp(-1.0, 1.0))
                .collect();
            let step = envs[i]
                .step(&a)
                .with_context(|| format!("evaluation episode {i} (seed {})", seeds[i]))?;
            if !step.reward.is_finite() || step.obs.iter().any(|x| !x.is_finite()) {
                bail!(
                    "evaluation episode {i} (seed {}): the environment returned a non-finite {} \
                     at step {}",
                    seeds[i],
                    if step.reward.is_finite() {
                        "observation"
                    } else {
                        "reward"
                    },
                    len[i] + 1
                );
            }
            ret[i] += step.reward;
            len[i] += 1;
            success[i] |= step.success;
            let done = step.done();
            obs[i] = step.obs;
            if done {
                tasks[i] = envs[i].tasks_completed();
            } else {
                still.push(i);
            }
            watch(Moment {
                episode: i,
                env: &mut *envs[i],
                length: len[i],
                ret: ret[i],
                success: success[i],
                done,
            })?;
        }
        live = still;
    }
    Ok((0..n)
        .map(|i| EpisodeEnd {
            ret: ret[i],
            length: len[i],
            success: success[i],
            tasks_completed: tasks[i],
        })
        .collect())
}

/// The evaluation's acting rule for the episodes seeded `seeds`, as the
/// `act` of [`run_episodes`]: each episode draws from its own policy
/// generator ([`policy_rng`]), the live ones in one call of
/// [`act_per_episode`].
pub fn policy_actor<'a, T: Float>(
    acting: &'a Acting<'a, T>,
    seeds: &[u64],
) -> impl FnMut(&[usize], &Tensor<T>) -> Tensor<T> + 'a {
    let mut rngs: Vec<Rng> = seeds.iter().map(|&s| policy_rng(s)).collect();
    move |live, states| {
        let mut live_rngs: Vec<Rng> = live.iter().map(|&i| rngs[i].clone()).collect();
        let actions = act_per_episode(acting, states, &mut live_rngs);
        for (r, &i) in live.iter().enumerate() {
            rngs[i] = live_rngs[r].clone();
        }
        actions
    }
}

/// Evaluates `agent` on one episode per seed ([`run_episodes`]), each step
/// one batched policy call ([`act_per_episode`]) for the live episodes, and
/// summarises them with the task's default scoring.
pub fn evaluate<T: Float>(
    agent: &Agent<T>,
    envs: &mut [Box<dyn Env>],
    seeds: &[u64],
) -> Result<EvalStats> {
    let Some(first) = envs.first() else {
        bail!("an evaluation needs at least one environment");
    };
    let scoring = Scoring::of_task(first.task());
    evaluate_scored(agent, envs, seeds, scoring)
}

/// [`evaluate`] with the scores of `scoring`.
pub fn evaluate_scored<T: Float>(
    agent: &Agent<T>,
    envs: &mut [Box<dyn Env>],
    seeds: &[u64],
    scoring: Scoring,
) -> Result<EvalStats> {
    let Some(first) = envs.first() else {
        bail!("an evaluation needs at least one environment");
    };
    let task = first.task();
    let od = first.obs_dim();
    if od != agent.cfg.obs_dim || first.act_dim() != agent.cfg.act_dim {
        bail!(
            "{task} has observations of size {od} and actions of size {}, the agent {} and {}",
            first.act_dim(),
            agent.cfg.obs_dim,
            agent.cfg.act_dim
        );
    }
    let acting = Acting::of(agent);
    let results = run_episodes(envs, seeds, policy_actor(&acting, seeds))?;
    let episodes = results
        .into_iter()
        .zip(seeds)
        .map(|(e, &seed)| Episode {
            seed,
            ret: e.ret,
            length: e.length,
            score: scoring.score(e.ret, e.success),
            success: e.success,
            tasks_completed: e.tasks_completed,
        })
        .collect();
    EvalStats::from_episodes_scored(task, scoring, episodes)
}
