//! The Q-learning view of a step dataset (docs/ALGORITHM.md section 6), the
//! transitions `(s, a, r, s', mask)` the critic and actor train on.
//!
//! From the N rows of a [`RawDataset`], as D4RL's `qlearning_dataset` does:
//! - row i becomes the transition `s = obs[i]`, `s' = obs[i + 1]` (or the
//!   stored `next_observations[i]` for Minari episodes), `r = rewards[i]`,
//!   `mask = 1 - terminals[i]`;
//! - a row with `timeouts[i]` set is dropped (its successor belongs to
//!   another episode and it is not terminal, so there is no target), and so
//!   is the last row when `s'` comes from the following row;
//! - terminal rows are kept, with mask 0.
//!
//! A stored action more than [`ACTION_RANGE_TOL`] outside `[-1, 1]` is an
//! error (the policy cannot produce it); the rest are clipped to
//! `[-(1 - 1e-5), 1 - 1e-5]`. A transition k ends a
//! trajectory when `||obs[k + 1] - next_obs[k]||_2 > 1e-6` or it is terminal,
//! and the last one always does; trajectory returns are sums of the raw
//! rewards between those ends. Reward shaping ([`RewardShaping`]) is then
//! applied; the default, IQL's locomotion rule, is
//!
//! ```text
//! r <- r * 1000 / (max_return - min_return).
//! ```

use std::fmt;
use std::str::FromStr;

use anyhow::{Result, bail};
use serde::{Deserialize, Serialize};

use super::batch::Batch;
use super::d4rl::{NextObsSource, RawDataset};
use crate::task::Task;
use crate::tensor::Tensor;

/// Bound on action magnitude after clipping: `1 - 1e-5`.
pub const ACTION_CLIP: f32 = 1.0 - 1e-5;

/// How far beyond `[-1, 1]` a stored action may lie before the view
/// refuses the dataset: the policy's actions lie in `[-1, 1]`, so it could
/// not represent such data (small excesses are only clipped).
pub const ACTION_RANGE_TOL: f32 = 1e-3;

/// Distance between `obs[k + 1]` and `next_obs[k]` above which a
/// trajectory is taken to end at k.
pub const BOUNDARY_TOL: f32 = 1e-6;

/// How rewards are transformed when building the view.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RewardShaping {
    /// `r * 1000 / (max trajectory return - min trajectory return)` (IQL's
    /// locomotion rule; DAC's default on locomotion and antmaze).
    #[default]
    IqlLocomotion,
    /// `r - 1` (IQL's antmaze rule).
    AntmazeMinusOne,
    /// `(r - 0.5) * 4`.
    AntmazeScaled,
    /// `(r - 0.25) * 2`.
    AntmazeMinusQuarter,
    /// `r * 100`.
    AntmazeX100,
    /// Rewards as stored.
    None,
}

impl RewardShaping {
    /// Every rule, in a fixed order.
    pub const ALL: [RewardShaping; 6] = [
        RewardShaping::IqlLocomotion,
        RewardShaping::AntmazeMinusOne,
        RewardShaping::AntmazeScaled,
        RewardShaping::AntmazeMinusQuarter,
        RewardShaping::AntmazeX100,
        RewardShaping::None,
    ];

    /// The name used on the command line and in configs.
    pub fn name(self) -> &'static str {
        match self {
            RewardShaping::IqlLocomotion => "iql_locomotion",
            RewardShaping::AntmazeMinusOne => "antmaze_minus_one",
            RewardShaping::AntmazeScaled => "antmaze_scaled",
            RewardShaping::AntmazeMinusQuarter => "antmaze_minus_quarter",
            RewardShaping::AntmazeX100 => "antmaze_x100",
            RewardShaping::None => "none",
        }
    }

    /// The rule DAC uses for a task: `none` on the bandit, on tasks `dac`
    /// does not know and on the kitchen (its rewards are task counts, and
    /// kitchen-complete's demonstrations all have return 4, which
    /// `iql_locomotion` cannot scale; docs/ALGORITHM.md section 12),
    /// otherwise `iql_locomotion` (on antmaze too: the authors' published
    /// runs passed no other rule; on the pen our choice).
    pub fn default_for(task: Task) -> RewardShaping {
        match task {
            Task::Bandit | Task::Custom | Task::Kitchen => RewardShaping::None,
            Task::Hopper | Task::Walker2d | Task::Halfcheetah | Task::Antmaze | Task::Pen => {
                RewardShaping::IqlLocomotion
            }
        }
    }

    /// The rule as the map `r -> (r + shift) * scale` it applies, fixed by
    /// the raw trajectory `returns` of the offline data (used by
    /// `iql_locomotion` only), so online rewards can be shaped exactly as
    /// the offline ones were.
    pub fn map(self, returns: &[f64]) -> Result<RewardMap> {
        let (shift, scale) = match self {
            RewardShaping::IqlLocomotion => {
                let lo = returns.iter().copied().fold(f64::INFINITY, f64::min);
                let hi = returns.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                let span = hi - lo;
                if !(span > 0.0 && span.is_finite()) {
                    bail!(
                        "reward shaping iql_locomotion needs trajectories with different returns, \
                         but all {} have return {lo}; choose another --reward-shaping (e.g. none)",
                        returns.len()
                    );
                }
                (0.0, (1000.0 / span) as f32)
            }
            RewardShaping::AntmazeMinusOne => (-1.0, 1.0),
            RewardShaping::AntmazeScaled => (-0.5, 4.0),
            RewardShaping::AntmazeMinusQuarter => (-0.25, 2.0),
            RewardShaping::AntmazeX100 => (0.0, 100.0),
            RewardShaping::None => (0.0, 1.0),
        };
        Ok(RewardMap { shift, scale })
    }

    /// Applies the rule in place; `returns` are the raw trajectory returns
    /// (used by `iql_locomotion` only).
    pub fn apply(self, rewards: &mut [f32], returns: &[f64]) -> Result<()> {
        let m = self.map(returns)?;
        for r in rewards.iter_mut() {
            *r = m.apply(*r);
        }
        Ok(())
    }
}

/// A reward rule fixed to its data: `r -> (r + shift) * scale`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RewardMap {
    /// Added first.
    pub shift: f32,
    /// Then multiplied.
    pub scale: f32,
}

impl RewardMap {
    /// The shaped reward.
    pub fn apply(self, r: f32) -> f32 {
        (r + self.shift) * self.scale
    }
}

impl fmt::Display for RewardShaping {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for RewardShaping {
    type Err = anyhow::Error;
    fn from_str(s: &str) -> Result<Self> {
        let s = s.trim().to_ascii_lowercase().replace('-', "_");
        RewardShaping::ALL
            .into_iter()
            .find(|r| r.name() == s)
            .ok_or_else(|| {
                let names: Vec<_> = RewardShaping::ALL.iter().map(|r| r.name()).collect();
                anyhow::anyhow!(
                    "unknown reward shaping '{s}'; choose one of {}",
                    names.join(", ")
                )
            })
    }
}

/// Choices made when building the view.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ViewOptions {
    /// Reward transform.
    pub shaping: RewardShaping,
    /// Clip actions to `+-ACTION_CLIP`.
    pub clip_actions: bool,
}

impl Default for ViewOptions {
    fn default() -> Self {
        ViewOptions {
            shaping: RewardShaping::default(),
            clip_actions: true,
        }
    }
}

/// The Q-learning view: `len` transitions as row-major f32 buffers.
#[derive(Clone, Debug, PartialEq)]
pub struct Transitions {
    /// Observation size.
    pub obs_dim: usize,
    /// Action size.
    pub act_dim: usize,
    /// Number of transitions.
    pub len: usize,
    /// (len, obs_dim): s.
    pub obs: Vec<f32>,
    /// (len, act_dim): a, clipped unless the options said not to.
    pub actions: Vec<f32>,
    /// (len,): shaped r.
    pub rewards: Vec<f32>,
    /// (len, obs_dim): s'.
    pub next_obs: Vec<f32>,
    /// (len,): 1 - terminal.
    pub masks: Vec<f32>,
    /// (len,): transition k is the last of its trajectory.
    pub trajectory_ends: Vec<bool>,
    /// Raw (unshaped) return of each trajectory, in order.
    pub trajectory_returns: Vec<f64>,
    /// (len,): the dataset row each transition came from.
    pub rows: Vec<usize>,
    /// The reward rule that was applied.
    pub shaping: RewardShaping,
}

impl Transitions {
    /// The data's identity, `rows x obs_dim x act_dim:hash`: the size and
    /// [`crate::checksum`] of the arrays the learner trains on (states,
    /// actions, shaped rewards, next states, masks), so another file with
    /// the same row count, or the same file shaped another way, differs.
    pub fn fingerprint(&self) -> String {
        let mut h = crate::checksum::Hasher::new();
        for v in [
            &self.obs,
            &self.actions,
            &self.rewards,
            &self.next_obs,
            &self.masks,
        ] {
            h.update(bytemuck::cast_slice(v));
        }
        format!(
            "{}x{}x{}:{:016x}",
            self.len,
            self.obs_dim,
            self.act_dim,
            h.finish()
        )
    }

    /// Builds the view of `raw` (see the module docs). Errors (without the
    /// file name, which callers add) when an action lies more than
    /// [`ACTION_RANGE_TOL`] outside `[-1, 1]` or when no transition is left.
    pub fn from_raw(raw: &RawDataset, opts: &ViewOptions) -> Result<Transitions> {
        let (od, ad, n) = (raw.obs_dim, raw.act_dim, raw.len);
        check_action_range(raw)?;
        let stored = match raw.next_obs_source {
            NextObsSource::FollowingRow => None,
            NextObsSource::Stored => match &raw.next_observations {
                Some(v) => Some(v.as_slice()),
                None => bail!("the dataset has no next_observations to take s' from"),
            },
        };
        let mut t = Transitions {
            obs_dim: od,
            act_dim: ad,
            len: 0,
            obs: Vec::with_capacity(n * od),
            actions: Vec::with_capacity(n * ad),
            rewards: Vec::with_capacity(n),
            next_obs: Vec::with_capacity(n * od),
            masks: Vec::with_capacity(n),
            trajectory_ends: Vec::with_capacity(n),
            trajectory_returns: Vec::new(),
            rows: Vec::with_capacity(n),
            shaping: opts.shaping,
        };
        for i in 0..n {
            if raw.timeouts[i] {
                continue;
            }
            let next = match stored {
                Some(v) => &v[i * od..(i + 1) * od],
                None if i + 1 < n => &raw.observations[(i + 1) * od..(i + 2) * od],
                None => continue,
            };
            t.obs
                .extend_from_slice(&raw.observations[i * od..(i + 1) * od]);
            t.next_obs.extend_from_slice(next);
            let a = &raw.actions[i * ad..(i + 1) * ad];
            if opts.clip_actions {
                t.actions
                    .extend(a.iter().map(|x| x.clamp(-ACTION_CLIP, ACTION_CLIP)));
            } else {
                t.actions.extend_from_slice(a);
            }
            t.rewards.push(raw.rewards[i]);
            t.masks.push(if raw.terminals[i] { 0.0 } else { 1.0 });
            t.rows.push(i);
        }
        t.len = t.rows.len();
        if t.len == 0 {
            bail!(
                "the Q-learning view is empty: none of the {n} rows has a next state \
                 (each is a timeout or the last row)"
            );
        }
        for k in 0..t.len {
            let end = k + 1 == t.len
                || t.masks[k] == 0.0
                || l2_distance(
                    &t.obs[(k + 1) * od..(k + 2) * od],
                    &t.next_obs[k * od..(k + 1) * od],
                ) > BOUNDARY_TOL;
            t.trajectory_ends.push(end);
        }
        let mut ret = 0.0f64;
        for k in 0..t.len {
            ret += t.rewards[k] as f64;
            if t.trajectory_ends[k] {
                t.trajectory_returns.push(ret);
                ret = 0.0;
            }
        }
        opts.shaping.apply(&mut t.rewards, &t.trajectory_returns)?;
        Ok(t)
    }

    /// Number of trajectories.
    pub fn num_trajectories(&self) -> usize {
        self.trajectory_returns.len()
    }

    /// Copies the transitions at `indices` into `out` (resized to
    /// `indices.len()` rows), reusing its buffers.
    pub fn gather(&self, indices: &[usize], out: &mut Batch<f32>) {
        let (od, ad, n) = (self.obs_dim, self.act_dim, indices.len());
        let rows = |dst: &mut Tensor<f32>, src: &[f32], cols: usize| {
            dst.resize(n, cols);
            for (i, &k) in indices.iter().enumerate() {
                for (j, &v) in src[k * cols..(k + 1) * cols].iter().enumerate() {
                    dst.set(i, j, v);
                }
            }
        };
        rows(&mut out.s, &self.obs, od);
        rows(&mut out.a, &self.actions, ad);
        rows(&mut out.r, &self.rewards, 1);
        rows(&mut out.s2, &self.next_obs, od);
        rows(&mut out.mask, &self.masks, 1);
    }
}

/// Rejects actions more than [`ACTION_RANGE_TOL`] outside `[-1, 1]`,
/// naming the first bad row and column.
pub fn check_action_range(raw: &RawDataset) -> Result<()> {
    let ad = raw.act_dim.max(1);
    let limit = 1.0 + ACTION_RANGE_TOL;
    if let Some(i) = raw.actions.iter().position(|a| a.abs() > limit) {
        bail!(
            "key 'actions': row {} column {} is {}, more than 1e-3 outside [-1, 1]; \
             the policy's actions lie in [-1, 1], so rescale the actions first",
            i / ad,
            i % ad,
            raw.actions[i]
        );
    }
    Ok(())
}

fn l2_distance(a: &[f32], b: &[f32]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f32>()
        .sqrt()
}

/// Checks that the view's sizes are those of `task`.
pub fn check_task(t: &Transitions, task: Task) -> Result<()> {
    if task == crate::task::Task::Custom {
        return Ok(());
    }
    let dims = task.obs_dims();
    if !dims.contains(&t.obs_dim) || t.act_dim != task.act_dim() {
        let sizes: Vec<String> = dims.iter().map(|d| d.to_string()).collect();
        bail!(
            "the dataset has observations of size {} and actions of size {}, but {task} needs {} and {}",
            t.obs_dim,
            t.act_dim,
            sizes.join(" or "),
            task.act_dim()
        );
    }
    Ok(())
}
