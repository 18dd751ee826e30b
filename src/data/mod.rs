//! Offline datasets: D4RL and Minari HDF5 files, the Q-learning view the
//! learner trains on, and mini-batch sampling (docs/ALGORITHM.md section 6).
//!
//! - [`d4rl`]: the D4RL file layout, read ([`d4rl::load`]) and written
//!   ([`d4rl::write`]), into and from [`RawDataset`] (one row per step).
//! - [`minari`]: Minari's one-group-per-episode layout, read into the same.
//! - [`qlearning`]: [`Transitions`], the `(s, a, r, s', mask)` view, with
//!   action clipping, trajectory boundaries and [`RewardShaping`].
//! - [`ring`]: the fine-tuning ring buffer and the online mask rule.
//! - [`batch`]: [`Batcher`], shuffled passes or sampling with replacement,
//!   resumable bit-exactly.
//! - [`summary`]: [`DatasetSummary`], what a file holds (used by `dac dataset
//!   info` and `dac collect`).
//! - [`cli`]: the `dac dataset info` command.

pub mod batch;
pub mod cli;
pub mod d4rl;
mod h5;
pub mod minari;
pub mod qlearning;
pub mod ring;
pub mod summary;

use std::path::Path;

use anyhow::Result;

pub use batch::{Batch, Batcher, Sampling};
pub use d4rl::{Columns, Extras, MetaValue, NextObsSource, RawDataset};
pub use h5::TRUNCATED_HINT;
pub use qlearning::{RewardMap, RewardShaping, Transitions, ViewOptions, check_task};
pub use ring::{OnlineRows, RingBuffer, online_mask};
pub use summary::{DatasetSummary, MinMeanMax, summarize};

/// The two file layouts understood.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Format {
    /// Flat arrays, one row per step (D4RL).
    D4rl,
    /// One group per episode (Minari).
    Minari,
}

impl Format {
    /// `d4rl` or `minari`, as `dataset info` prints it.
    pub fn name(self) -> &'static str {
        match self {
            Format::D4rl => "d4rl",
            Format::Minari => "minari",
        }
    }
}

/// Tells the layout of `path` (a file, or a Minari dataset folder).
pub fn detect_format(path: &Path) -> Result<Format> {
    let file = minari::data_file(path);
    let f = h5::open(&file)?;
    Ok(if minari::is_minari(&f) {
        Format::Minari
    } else {
        Format::D4rl
    })
}

/// What the dataset at `path` is ([`crate::task::identify`]): from its
/// Minari metadata where it has some, else from its path.
pub fn identify(path: &Path) -> Result<crate::task::DatasetIdentity> {
    let meta = minari::metadata(path)?;
    crate::task::identify(path, meta.as_ref()).map_err(|e| anyhow::anyhow!(e))
}

/// Reads a D4RL file or a Minari dataset, whichever `path` is, opening
/// the HDF5 file once.
pub fn load(path: &Path) -> Result<RawDataset> {
    let data = minari::data_file(path);
    let f = h5::open(&data)?;
    if minari::is_minari(&f) {
        minari::read(&f, &data)
    } else {
        d4rl::read(&f, path)
    }
}

/// Reads `path` and builds its Q-learning view; with a task, checks the
/// sizes against it. Errors name the file.
pub fn load_transitions(
    path: &Path,
    opts: &ViewOptions,
    task: Option<crate::task::Task>,
) -> Result<Transitions> {
    let raw = load(path)?;
    let t = Transitions::from_raw(&raw, opts)
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    if let Some(task) = task {
        check_task(&t, task).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    }
    Ok(t)
}
