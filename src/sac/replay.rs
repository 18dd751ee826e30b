//! The replay buffer: every environment step of the run, in order, kept in
//! full (no eviction), so a prefix of it is the D4RL "replay" dataset of
//! the policy up to that step.
//!
//! Row i holds the state s_i (as the observation and as the simulator's
//! `qpos`, `qvel`), the action a_i, the reward r_i, the next observation
//! s'_i, and whether the step ended the episode by a terminal state or by
//! the time limit. Values are stored as f32, the precision of a D4RL file.
//! Uniform sampling draws row indices with replacement.

use serde::{Deserialize, Serialize};

use crate::data::Batch;
use crate::data::{Columns, Extras, RawDataset};
use crate::tensor::{Float, Rng, Tensor};

/// Every step of a run.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Replay {
    /// Observation size.
    pub obs_dim: usize,
    /// Action size.
    pub act_dim: usize,
    /// `qpos` size.
    pub nq: usize,
    /// `qvel` size.
    pub nv: usize,
    /// Rows stored.
    pub len: usize,
    /// (len, obs_dim), row-major.
    pub obs: Vec<f32>,
    /// (len, act_dim).
    pub act: Vec<f32>,
    /// (len,).
    pub rew: Vec<f32>,
    /// (len, obs_dim).
    pub next_obs: Vec<f32>,
    /// (len,): the next state is terminal.
    pub terminated: Vec<bool>,
    /// (len,): the time limit ended the episode after this step.
    pub truncated: Vec<bool>,
    /// (len, nq): the simulator's positions at s_i.
    pub qpos: Vec<f32>,
    /// (len, nv): the simulator's velocities at s_i.
    pub qvel: Vec<f32>,
}

/// One step to store.
pub struct Transition<'a> {
    /// s.
    pub obs: &'a [f64],
    /// a.
    pub act: &'a [f64],
    /// r.
    pub rew: f64,
    /// s'.
    pub next_obs: &'a [f64],
    /// The next state is terminal.
    pub terminated: bool,
    /// The time limit ended the episode.
    pub truncated: bool,
    /// `qpos` at s.
    pub qpos: &'a [f64],
    /// `qvel` at s.
    pub qvel: &'a [f64],
}

fn ext(v: &mut Vec<f32>, x: &[f64]) {
    v.extend(x.iter().map(|&x| x as f32));
}

impl Replay {
    /// An empty buffer for these sizes.
    pub fn new(obs_dim: usize, act_dim: usize, nq: usize, nv: usize) -> Self {
        Replay {
            obs_dim,
            act_dim,
            nq,
            nv,
            ..Default::default()
        }
    }

    /// Appends one step (sizes are checked).
    pub fn push(&mut self, t: &Transition<'_>) {
        assert_eq!(t.obs.len(), self.obs_dim, "replay: observation size");
        assert_eq!(
            t.next_obs.len(),
            self.obs_dim,
            "replay: next observation size"
        );
        assert_eq!(t.act.len(), self.act_dim, "replay: action size");
        assert_eq!(t.qpos.len(), self.nq, "replay: qpos size");
        assert_eq!(t.qvel.len(), self.nv, "replay: qvel size");
        ext(&mut self.obs, t.obs);
        ext(&mut self.act, t.act);
        self.rew.push(t.rew as f32);
        ext(&mut self.next_obs, t.next_obs);
        self.terminated.push(t.terminated);
        self.truncated.push(t.truncated);
        ext(&mut self.qpos, t.qpos);
        ext(&mut self.qvel, t.qvel);
        self.len += 1;
    }

    /// A batch of `n` rows drawn uniformly with replacement.
    pub fn sample<T: Float>(&self, n: usize, rng: &mut Rng) -> Batch<T> {
        let idx: Vec<usize> = (0..n).map(|_| rng.below(self.len)).collect();
        self.gather(&idx)
    }

    /// The rows `idx` as a batch.
    pub fn gather<T: Float>(&self, idx: &[usize]) -> Batch<T> {
        let (od, ad) = (self.obs_dim, self.act_dim);
        let rows = |v: &[f32], c: usize| {
            Tensor::from_fn(idx.len(), c, |i, j| T::from_f64(v[idx[i] * c + j] as f64))
        };
        Batch {
            s: rows(&self.obs, od),
            a: rows(&self.act, ad),
            r: rows(&self.rew, 1),
            s2: rows(&self.next_obs, od),
            mask: Tensor::from_fn(idx.len(), 1, |i, _| {
                if self.terminated[idx[i]] {
                    T::ZERO
                } else {
                    T::ONE
                }
            }),
        }
    }

    /// The first `n` rows as a D4RL dataset (with `infos/qpos`, `infos/qvel`).
    /// The last row is marked as a timeout unless it ends its episode already:
    /// the file ends there, so its next state is not in the file.
    pub fn to_d4rl(&self, n: usize) -> (RawDataset, Extras) {
        assert!(n <= self.len, "replay: {n} rows asked, {} stored", self.len);
        let (od, ad) = (self.obs_dim, self.act_dim);
        let mut timeouts = self.truncated[..n].to_vec();
        if n > 0 && !self.terminated[n - 1] {
            timeouts[n - 1] = true;
        }
        let raw = RawDataset {
            obs_dim: od,
            act_dim: ad,
            len: n,
            observations: self.obs[..n * od].to_vec(),
            actions: self.act[..n * ad].to_vec(),
            rewards: self.rew[..n].to_vec(),
            terminals: self.terminated[..n].to_vec(),
            timeouts,
            next_observations: Some(self.next_obs[..n * od].to_vec()),
            next_obs_source: Default::default(),
        };
        let extras = Extras {
            qpos: Some(Columns {
                cols: self.nq,
                data: self.qpos[..n * self.nq].to_vec(),
            }),
            qvel: Some(Columns {
                cols: self.nv,
                data: self.qvel[..n * self.nv].to_vec(),
            }),
            metadata: Vec::new(),
        };
        (raw, extras)
    }
}
