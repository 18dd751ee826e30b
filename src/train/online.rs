//! Online fine-tuning, the second phase of `dac train --finetune-at K`
//! (docs/ALGORITHM.md section 9).
//!
//! Updates `0..K` are offline as usual. Update `i >= K` is preceded by one
//! step of a fine-tuning environment (its own, not an evaluation
//! environment, with reset seeds [`finetune_reset_seed`] from the run seed
//! + 100, and for antmaze its own v0 goal drawn from the run seed + 100):
//!
//! ```text
//! a       = act(s)                      N_a candidates, argmax of mean_h Q_tar_h
//! s', r   = env.step(clip(a, -1, 1))
//! buffer <- (s, a, map(r), s', mask)    mask = 0 only for a true termination
//! batch   = 256 distinct rows, uniform over the whole buffer
//! ```
//!
//! where `map` is the offline data's reward shaping fixed to the offline
//! trajectory returns ([`crate::data::RewardShaping::map`]), the buffer
//! the ring of [`crate::data::ring`] (the shaped offline transitions
//! first), and the stored action the agent's own, before the clip, as the
//! authors store it. When an episode ends, the environment is reset and the
//! episode is recorded ([`OnlineEpisode`], a row of `online.csv`).
//!
//! Everything the phase depends on is in [`OnlineState`] (JSON side of a
//! checkpoint) plus the buffer's online rows ([`OnlineRows`], tensor side),
//! so a resumed run continues bit for bit.

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};

use crate::dac::Agent;
use crate::dac::policy::Acting;
use crate::data::{Batch, OnlineRows, RewardMap, RingBuffer, Transitions, online_mask};
use crate::env::{Env, EnvSnapshot};
use crate::task::Scoring;
use crate::tensor::{Rng, Tensor};

/// Mixed into the run seed to seed the buffer's offline subset.
const BUFFER_SALT: u64 = 0xb0ff_e125;
/// Mixed into the run seed to seed the fine-tuning batches.
const SAMPLE_SALT: u64 = 0x5a3b_1e50;
/// Mixed into the run seed to seed the acting noise.
const ACT_SALT: u64 = 0xac7_0f1e;
/// Mixed into the fine-tuning environment's seed per episode.
const RESET_SALT: u64 = 0xf1e7_0e5e;

/// The reset seed of online episode `episode` (0, 1, ...) of a run seeded
/// `run_seed`: drawn from `run_seed + 100`, the authors' fine-tuning
/// environment seed, so it never repeats an evaluation episode's start.
pub fn finetune_reset_seed(run_seed: u64, episode: u64) -> u64 {
    Rng::new(run_seed.wrapping_add(100) ^ RESET_SALT ^ episode.rotate_left(32)).next_u64()
}

/// One finished online episode (a row of `online.csv`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OnlineEpisode {
    /// Updates done when it ended (its last environment step preceded the
    /// update with this count).
    pub step: u64,
    /// Its index (0, 1, ...).
    pub episode: u64,
    /// Undiscounted raw return.
    pub ret: f64,
    /// Normalised D4RL score of the return.
    pub score: Option<f64>,
    /// Environment steps.
    pub length: usize,
    /// Ended by a true termination (not the time limit).
    pub terminated: bool,
    /// Reached the goal at some step (antmaze).
    #[serde(default)]
    pub success: bool,
}

/// The state of the online phase besides the buffer's rows.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OnlineState {
    /// The fine-tuning environment.
    pub env: EnvSnapshot,
    /// Its current observation.
    pub obs: Vec<f64>,
    /// Index of the running episode.
    pub episode: u64,
    /// Raw return of the running episode so far.
    pub ret: f64,
    /// The running episode reached the goal so far (antmaze).
    #[serde(default)]
    pub success: bool,
    /// Environment steps of the running episode so far.
    pub length: usize,
    /// Environment steps in total.
    pub env_steps: u64,
    /// The acting noise.
    pub act_rng: Rng,
    /// The batch draws.
    pub sample_rng: Rng,
    /// Every finished episode.
    pub episodes: Vec<OnlineEpisode>,
    /// Seconds spent in online iterations (environment step + update),
    /// evaluations excluded.
    pub wall_s: f64,
}

/// The online phase: the buffer, the fine-tuning environment, the reward
/// map and [`OnlineState`].
#[derive(Debug)]
pub struct Online {
    /// The ring buffer.
    pub buffer: RingBuffer,
    /// The fine-tuning environment.
    pub env: Box<dyn Env>,
    /// The offline data's reward shaping, as a map.
    pub map: RewardMap,
    /// The rest of the state.
    pub state: OnlineState,
    /// How the online episodes are scored (the run's [`Scoring`]).
    scoring: Scoring,
    run_seed: u64,
}

impl Online {
    /// Starts the phase: the buffer filled with the shaped offline `data`,
    /// the fresh fine-tuning environment `env` reset for episode 0 (`seed`
    /// is the run seed); episodes are scored by `scoring`.
    pub fn start(
        data: &Transitions,
        mut env: Box<dyn Env>,
        seed: u64,
        capacity: usize,
        scoring: Scoring,
    ) -> Result<Online> {
        let buffer = RingBuffer::from_offline(data, capacity, seed ^ BUFFER_SALT)?;
        let map = data.shaping.map(&data.trajectory_returns)?;
        let obs = env.reset(finetune_reset_seed(seed, 0));
        let state = OnlineState {
            env: env.snapshot(),
            obs,
            episode: 0,
            ret: 0.0,
            success: false,
            length: 0,
            env_steps: 0,
            act_rng: Rng::new(seed ^ ACT_SALT),
            sample_rng: Rng::new(seed ^ SAMPLE_SALT),
            episodes: Vec::new(),
            wall_s: 0.0,
        };
        Ok(Online {
            buffer,
            env,
            map,
            state,
            scoring,
            run_seed: seed,
        })
    }

    /// Continues a phase from a checkpoint: the offline part of the buffer
    /// rebuilt from `data` and the seed, the online `rows` put back, the
    /// environment restored; episodes scored by `scoring`.
    pub fn resume(
        data: &Transitions,
        env: Box<dyn Env>,
        seed: u64,
        capacity: usize,
        state: OnlineState,
        rows: &OnlineRows,
        scoring: Scoring,
    ) -> Result<Online> {
        let task = env.task();
        let mut o = Online::start(data, env, seed, capacity, scoring)?;
        o.buffer.restore_online(rows)?;
        o.env
            .restore(&state.env)
            .context("restoring the fine-tuning environment")?;
        if state.obs.len() != o.env.obs_dim() {
            bail!(
                "the checkpoint's fine-tuning observation has {} entries, {task} has {}",
                state.obs.len(),
                o.env.obs_dim()
            );
        }
        o.state = state;
        Ok(o)
    }

    /// One environment step with the agent's acting rule, its transition
    /// written into the buffer; `step` is the count of updates done once
    /// the update this step precedes is done. Returns the episode if it
    /// ended (the environment is then reset for the next).
    pub fn env_step(&mut self, agent: &Agent<f32>, step: u64) -> Result<Option<OnlineEpisode>> {
        let st = &mut self.state;
        let s: Vec<f32> = st.obs.iter().map(|&x| x as f32).collect();
        let states = Tensor::from_row_major(1, s.len(), &s);
        let a = Acting::of(agent).act(&states, &mut st.act_rng);
        let a: Vec<f32> = (0..a.cols()).map(|j| a.get(0, j)).collect();
        let clipped: Vec<f64> = a.iter().map(|&x| (x as f64).clamp(-1.0, 1.0)).collect();
        let out = self
            .env
            .step(&clipped)
            .with_context(|| format!("fine-tuning episode {}", st.episode))?;
        if out.obs.iter().any(|x| !x.is_finite()) || !out.reward.is_finite() {
            bail!(
                "fine-tuning episode {}: the environment returned a non-finite observation or reward",
                st.episode
            );
        }
        let s2: Vec<f32> = out.obs.iter().map(|&x| x as f32).collect();
        let r = self.map.apply(out.reward as f32);
        self.buffer
            .push(&s, &a, r, &s2, online_mask(out.terminated, out.truncated));
        st.ret += out.reward;
        st.success |= out.success;
        st.length += 1;
        st.env_steps += 1;
        let done = out.done();
        st.obs = out.obs;
        if !done {
            return Ok(None);
        }
        let ep = OnlineEpisode {
            step,
            episode: st.episode,
            ret: st.ret,
            score: self.scoring.score(st.ret, st.success),
            success: st.success,
            length: st.length,
            terminated: out.terminated && !out.truncated,
        };
        st.episodes.push(ep.clone());
        st.episode += 1;
        st.ret = 0.0;
        st.success = false;
        st.length = 0;
        st.obs = self
            .env
            .reset(finetune_reset_seed(self.run_seed, st.episode));
        Ok(Some(ep))
    }

    /// A batch of `n` distinct rows drawn uniformly from the buffer;
    /// returns their slots.
    pub fn sample(&mut self, n: usize, out: &mut Batch<f32>) -> Vec<usize> {
        self.buffer.sample(n, &mut self.state.sample_rng, out)
    }

    /// The state to checkpoint: [`OnlineState`] with the environment's
    /// current snapshot.
    pub fn snapshot(&self) -> OnlineState {
        OnlineState {
            env: self.env.snapshot(),
            ..self.state.clone()
        }
    }
}
