//! The replay buffer of online fine-tuning (the authors' offline-to-online
//! loop, `dac train --finetune-at`): a ring of
//! capacity C (docs/ALGORITHM.md section 9).
//!
//! - Filled first with the shaped offline transitions: all of them, in
//!   order, when they fit; otherwise the first C of a seeded uniform
//!   permutation (a uniform subset of C).
//! - Online transitions (shaped with the same map as the offline data,
//!   [`crate::data::RewardShaping::map`]) are written at the insert
//!   position, which then moves on by one and wraps to 0 at C, so once the
//!   buffer is full they overwrite the oldest rows, offline rows first.
//! - Batches: `n` distinct rows drawn uniformly from the rows held.
//! - [`online_mask`]: mask = 0 only for a true termination; an episode cut
//!   by the time limit (even one that terminates on the last allowed step)
//!   keeps mask 1.

use anyhow::{Result, bail};
use serde::{Deserialize, Serialize};

use super::batch::Batch;
use super::qlearning::Transitions;
use crate::tensor::{Rng, Tensor};

/// The fine-tuning ring buffer (module docs). Rows are stored row-major.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RingBuffer {
    /// Capacity C.
    pub capacity: usize,
    /// Observation size.
    pub obs_dim: usize,
    /// Action size.
    pub act_dim: usize,
    /// Rows held (at most C).
    pub len: usize,
    /// Where the next online row goes.
    pub insert: usize,
    /// Online transitions pushed so far (the newest `min(pushed, C)` of
    /// them are still held).
    pub pushed: u64,
    obs: Vec<f32>,
    actions: Vec<f32>,
    rewards: Vec<f32>,
    next_obs: Vec<f32>,
    masks: Vec<f32>,
}

/// The online part of a [`RingBuffer`]: the newest `min(pushed, C)`
/// online transitions, oldest first, row-major.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct OnlineRows {
    /// Online transitions pushed in total.
    pub pushed: u64,
    /// Observations s (rows x obs).
    pub obs: Vec<f32>,
    /// Actions a (rows x act).
    pub actions: Vec<f32>,
    /// Shaped rewards.
    pub rewards: Vec<f32>,
    /// Next observations s' (rows x obs).
    pub next_obs: Vec<f32>,
    /// Masks.
    pub masks: Vec<f32>,
}

/// mask of an online step: 0 only when the episode really terminated, 1
/// when it goes on or the time limit ended it (`truncated`), including a
/// termination on the last allowed step.
pub fn online_mask(terminated: bool, truncated: bool) -> f32 {
    if terminated && !truncated { 0.0 } else { 1.0 }
}

impl RingBuffer {
    /// A buffer of capacity `capacity` holding the offline transitions of
    /// `view` (already shaped): all, in order, if they fit; else the first
    /// `capacity` of a uniform permutation drawn from `seed`.
    pub fn from_offline(view: &Transitions, capacity: usize, seed: u64) -> Result<Self> {
        if capacity == 0 {
            bail!("--buffer-size must be at least 1");
        }
        let (od, ad) = (view.obs_dim, view.act_dim);
        let n = view.len.min(capacity);
        let rows: Vec<usize> = if view.len <= capacity {
            (0..view.len).collect()
        } else {
            let mut perm: Vec<usize> = (0..view.len).collect();
            Rng::new(seed).shuffle(&mut perm);
            perm.truncate(capacity);
            perm
        };
        let mut b = RingBuffer {
            capacity,
            obs_dim: od,
            act_dim: ad,
            len: 0,
            insert: 0,
            pushed: 0,
            obs: vec![0.0; capacity * od],
            actions: vec![0.0; capacity * ad],
            rewards: vec![0.0; capacity],
            next_obs: vec![0.0; capacity * od],
            masks: vec![0.0; capacity],
        };
        for (slot, &k) in rows.iter().enumerate() {
            b.write(
                slot,
                &view.obs[k * od..(k + 1) * od],
                &view.actions[k * ad..(k + 1) * ad],
                view.rewards[k],
                &view.next_obs[k * od..(k + 1) * od],
                view.masks[k],
            );
        }
        b.len = n;
        b.insert = n % capacity;
        Ok(b)
    }

    fn write(&mut self, slot: usize, s: &[f32], a: &[f32], r: f32, s2: &[f32], mask: f32) {
        let (od, ad) = (self.obs_dim, self.act_dim);
        self.obs[slot * od..(slot + 1) * od].copy_from_slice(s);
        self.actions[slot * ad..(slot + 1) * ad].copy_from_slice(a);
        self.rewards[slot] = r;
        self.next_obs[slot * od..(slot + 1) * od].copy_from_slice(s2);
        self.masks[slot] = mask;
    }

    /// Writes one (shaped) online transition at the insert position and
    /// moves it on, wrapping at the capacity.
    pub fn push(&mut self, s: &[f32], a: &[f32], r: f32, s2: &[f32], mask: f32) {
        assert!(
            s.len() == self.obs_dim && s2.len() == self.obs_dim && a.len() == self.act_dim,
            "push: a transition of the wrong size"
        );
        self.write(self.insert, s, a, r, s2, mask);
        self.insert = (self.insert + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
        self.pushed += 1;
    }

    /// The online transitions still held, oldest first: the newest
    /// `min(pushed, C)` pushes (what a checkpoint saves; the offline rows
    /// are rebuilt from the dataset and the seed).
    pub fn online_rows(&self) -> OnlineRows {
        let c = self.capacity;
        let m = (self.pushed.min(c as u64)) as usize;
        let (od, ad) = (self.obs_dim, self.act_dim);
        let mut rows = OnlineRows {
            pushed: self.pushed,
            ..OnlineRows::default()
        };
        for j in 0..m {
            let (s, a, r, s2, mask) = self.row((self.insert + c - m + j) % c);
            rows.obs.extend_from_slice(s);
            rows.actions.extend_from_slice(a);
            rows.rewards.push(r);
            rows.next_obs.extend_from_slice(s2);
            rows.masks.push(mask);
        }
        debug_assert_eq!(rows.obs.len(), m * od);
        debug_assert_eq!(rows.actions.len(), m * ad);
        rows
    }

    /// Puts back the online transitions `rows` (from [`Self::online_rows`])
    /// into a buffer just built by [`Self::from_offline`] from the same
    /// data, capacity and seed, so it equals the buffer they were taken
    /// from.
    pub fn restore_online(&mut self, rows: &OnlineRows) -> Result<()> {
        let c = self.capacity;
        let m = rows.rewards.len();
        let (od, ad) = (self.obs_dim, self.act_dim);
        if self.pushed != 0 {
            bail!("restore_online: the buffer already holds online rows");
        }
        if m as u64 != rows.pushed.min(c as u64)
            || rows.obs.len() != m * od
            || rows.next_obs.len() != m * od
            || rows.actions.len() != m * ad
            || rows.masks.len() != m
        {
            bail!(
                "the checkpoint's online rows do not fit a buffer of capacity {c} with                  observations of {od} and actions of {ad} ({m} rows of {} pushed)",
                rows.pushed
            );
        }
        let offline = self.len as u64;
        let skipped = ((rows.pushed - m as u64) % c as u64) as usize;
        self.insert = (self.insert + skipped) % c;
        for j in 0..m {
            self.push(
                &rows.obs[j * od..(j + 1) * od],
                &rows.actions[j * ad..(j + 1) * ad],
                rows.rewards[j],
                &rows.next_obs[j * od..(j + 1) * od],
                rows.masks[j],
            );
        }
        self.pushed = rows.pushed;
        self.len = ((offline + rows.pushed).min(c as u64)) as usize;
        Ok(())
    }

    /// The transition in slot `k`: (s, a, r, s', mask).
    pub fn row(&self, k: usize) -> (&[f32], &[f32], f32, &[f32], f32) {
        let (od, ad) = (self.obs_dim, self.act_dim);
        (
            &self.obs[k * od..(k + 1) * od],
            &self.actions[k * ad..(k + 1) * ad],
            self.rewards[k],
            &self.next_obs[k * od..(k + 1) * od],
            self.masks[k],
        )
    }

    /// `n` distinct rows drawn uniformly from the rows held (Floyd's
    /// algorithm: each `n`-subset equally likely), into `out`.
    pub fn sample(&self, n: usize, rng: &mut Rng, out: &mut Batch<f32>) -> Vec<usize> {
        assert!(
            n <= self.len,
            "a batch of {n} distinct rows from {} held",
            self.len
        );
        let mut chosen: Vec<usize> = Vec::with_capacity(n);
        for j in self.len - n..self.len {
            let t = rng.below(j + 1);
            if chosen.contains(&t) {
                chosen.push(j);
            } else {
                chosen.push(t);
            }
        }
        let (od, ad) = (self.obs_dim, self.act_dim);
        let fill = |dst: &mut Tensor<f32>, src: &[f32], cols: usize| {
            dst.resize(n, cols);
            for (i, &k) in chosen.iter().enumerate() {
                for (j, &v) in src[k * cols..(k + 1) * cols].iter().enumerate() {
                    dst.set(i, j, v);
                }
            }
        };
        fill(&mut out.s, &self.obs, od);
        fill(&mut out.a, &self.actions, ad);
        fill(&mut out.r, &self.rewards, 1);
        fill(&mut out.s2, &self.next_obs, od);
        fill(&mut out.mask, &self.masks, 1);
        chosen
    }
}
