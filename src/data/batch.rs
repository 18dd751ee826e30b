//! Mini-batch indices over a dataset of `len` transitions (docs/ALGORITHM.md
//! section 6).
//!
//! - [`Sampling::Shuffled`] (default): a random permutation of `0..len` is
//!   read front to back; when it runs out a fresh permutation is drawn and
//!   reading goes on, so every batch is full and each pass visits every
//!   transition exactly once.
//! - [`Sampling::WithReplacement`]: every index independently uniform.
//!
//! The whole state (a `Pcg64` generator and the position in the pass) is
//! serialisable, so a resumed run draws bit-exactly the batches the
//! uninterrupted one would have. The current permutation is not stored:
//! it is re-drawn on resume from the generator state saved at the start
//! of the pass.

use anyhow::{Result, bail};

use crate::tensor::{Float, Tensor};
use rand::seq::SliceRandom;
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;
use serde::{Deserialize, Serialize};

/// How batch indices are drawn.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Sampling {
    /// Shuffled passes without replacement.
    #[default]
    Shuffled,
    /// Independent uniform draws.
    WithReplacement,
}

/// Draws mini-batch indices; see the module docs.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Batcher {
    len: usize,
    sampling: Sampling,
    /// Generator state at the start of the current pass (shuffled) or now
    /// (with replacement).
    rng: Pcg64,
    /// Generator state after drawing the current permutation.
    rng_after: Pcg64,
    /// Next position in the current pass.
    pos: usize,
    /// Passes begun so far.
    passes: u64,
    #[serde(skip)]
    perm: Vec<usize>,
    #[serde(skip)]
    out: Vec<usize>,
}

impl PartialEq for Batcher {
    /// Equal when they will draw the same batches from now on.
    fn eq(&self, other: &Self) -> bool {
        self.len == other.len
            && self.sampling == other.sampling
            && self.rng == other.rng
            && self.rng_after == other.rng_after
            && self.pos == other.pos
            && self.passes == other.passes
    }
}

impl Batcher {
    /// A batcher over `0..len` seeded with `seed`; an error when `len == 0`
    /// (there would be nothing to draw).
    pub fn new(len: usize, sampling: Sampling, seed: u64) -> Result<Batcher> {
        if len == 0 {
            bail!("cannot draw batches from an empty dataset (0 transitions)");
        }
        let rng = Pcg64::seed_from_u64(seed);
        Ok(Batcher {
            len,
            sampling,
            rng_after: rng.clone(),
            rng,
            pos: len, // forces a fresh pass on first use
            passes: 0,
            perm: Vec::new(),
            out: Vec::new(),
        })
    }

    /// Number of items batched over.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Always false: a batcher has at least one item.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// The sampling mode.
    pub fn sampling(&self) -> Sampling {
        self.sampling
    }

    /// Shuffled passes begun so far (0 before the first batch).
    pub fn passes(&self) -> u64 {
        self.passes
    }

    /// The next `batch` indices. The slice is valid until the next call.
    pub fn next_indices(&mut self, batch: usize) -> &[usize] {
        self.out.clear();
        match self.sampling {
            Sampling::WithReplacement => {
                for _ in 0..batch {
                    let i = self.rng.random_range(0..self.len);
                    self.out.push(i);
                }
            }
            Sampling::Shuffled => {
                while self.out.len() < batch {
                    if self.pos >= self.len {
                        self.start_pass();
                    } else if self.perm.is_empty() {
                        // Resumed from a saved state: re-draw this pass.
                        self.draw_perm();
                    }
                    let take = (batch - self.out.len()).min(self.len - self.pos);
                    self.out
                        .extend_from_slice(&self.perm[self.pos..self.pos + take]);
                    self.pos += take;
                }
            }
        }
        &self.out
    }

    fn start_pass(&mut self) {
        self.rng = self.rng_after.clone();
        self.draw_perm();
        self.pos = 0;
        self.passes += 1;
    }

    /// Draws the permutation of this pass from `rng` (left untouched).
    fn draw_perm(&mut self) {
        let mut g = self.rng.clone();
        self.perm.clear();
        self.perm.extend(0..self.len);
        self.perm.shuffle(&mut g);
        self.rng_after = g;
    }
}

/// One batch of transitions `(s, a, r, s', mask)`, one row each: the one
/// batch type of the crate (DAC's update, SAC's update, the datasets'
/// gather and the replay buffer all use it).
#[derive(Clone, Debug, PartialEq)]
pub struct Batch<T> {
    /// States s, B x obs_dim.
    pub s: Tensor<T>,
    /// Actions a, B x act_dim.
    pub a: Tensor<T>,
    /// Rewards r, B x 1.
    pub r: Tensor<T>,
    /// Next states s', B x obs_dim.
    pub s2: Tensor<T>,
    /// mask = 1 - terminal, B x 1: 0 where s' is terminal.
    pub mask: Tensor<T>,
}

impl<T: Float> Batch<T> {
    /// A zero batch of `rows` rows.
    pub fn zeros(rows: usize, obs_dim: usize, act_dim: usize) -> Self {
        Batch {
            s: Tensor::zeros(rows, obs_dim),
            a: Tensor::zeros(rows, act_dim),
            r: Tensor::zeros(rows, 1),
            s2: Tensor::zeros(rows, obs_dim),
            mask: Tensor::zeros(rows, 1),
        }
    }

    /// Rows in the batch.
    pub fn len(&self) -> usize {
        self.s.rows()
    }

    /// Whether the batch has no rows.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}
