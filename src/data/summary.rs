//! What `dac dataset info` (and `dac collect`'s report) says of a dataset
//! file: its layout, sizes, flags, and the returns of its finished
//! episodes, with their normalised score when the task is known:
//!
//! ```text
//! score = 100 * (R - R_random) / (R_expert - R_random),
//! ```
//!
//! and for antmaze the success-based score, 100 for an episode that
//! reached the goal (a positive return) and 0 otherwise, with what the
//! file's name says of its maze and version.

use std::path::Path;

use anyhow::{Result, anyhow};
use serde::Serialize;

use super::d4rl::RawDataset;
use super::qlearning::{RewardShaping, Transitions, ViewOptions, check_task};
use super::{Format, detect_format, load};
use crate::task::Task;

/// Guesses the task from a path: the first component (split at `-`, `_`
/// or `/`) that names one, as in `hopper-medium-v2.hdf5` or
/// `mujoco/hopper/medium-v0`.
pub fn guess_task(path: &Path) -> Option<Task> {
    if crate::env::antmaze::identify(path).is_some() {
        return Some(Task::Antmaze);
    }
    let s = path.to_string_lossy().to_ascii_lowercase();
    s.split(['/', '\\', '-', '.', '_']).find_map(Task::parse)
}

/// What an antmaze file's name says ([`crate::env::antmaze::identify`]).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AntMazeNaming {
    /// The DAC preset.
    pub preset: String,
    /// umaze, medium or large.
    pub maze: String,
    /// The version the data was recorded in (d4rl-v0, d4rl-v2, gym-v4).
    pub flavour: String,
}

/// Minimum, mean and maximum of a set of values.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct MinMeanMax {
    /// Smallest value.
    pub min: f64,
    /// Arithmetic mean.
    pub mean: f64,
    /// Largest value.
    pub max: f64,
}

impl MinMeanMax {
    /// The statistics of `v`; `None` when it is empty.
    pub fn of(v: &[f64]) -> Option<MinMeanMax> {
        if v.is_empty() {
            return None;
        }
        let (min, max) = min_max(v.iter().copied());
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        Some(MinMeanMax { min, mean, max })
    }

    /// Applies an increasing map (such as a normalised score) to each.
    fn map(self, f: impl Fn(f64) -> f64) -> MinMeanMax {
        MinMeanMax {
            min: f(self.min),
            mean: f(self.mean),
            max: f(self.max),
        }
    }
}

/// The fields `dac dataset info` reports, and exactly the keys of its
/// `--json` object.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct DatasetSummary {
    /// `d4rl` or `minari`.
    pub format: Format,
    /// Rows in the file: steps (for Minari, action rows summed over
    /// episodes; observations have one row more per episode).
    pub rows: usize,
    /// Size of the Q-learning view.
    pub transitions: usize,
    /// Episodes that end with a terminal or a timeout (rows after the last
    /// such flag form an unfinished episode and are not counted).
    pub episodes: usize,
    /// Observation size.
    pub obs_dim: usize,
    /// Action size.
    pub act_dim: usize,
    /// Rows flagged terminal.
    pub terminals: usize,
    /// Rows flagged timeout (Minari: truncation).
    pub timeouts: usize,
    /// Undiscounted return over the counted episodes; `null` when there
    /// are none.
    #[serde(rename = "return")]
    pub episode_return: Option<MinMeanMax>,
    /// D4RL normalised score of those returns ([`Task::normalized_score`]);
    /// present only when `--env` names a task with reference returns
    /// (every task but the bandit) and there are episodes.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub normalized_score: Option<MinMeanMax>,
    /// antmaze: the fraction of counted episodes that reached the goal
    /// (positive return).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub success_rate: Option<f64>,
    /// antmaze: the maze, version and preset the file's name says.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub antmaze: Option<AntMazeNaming>,
}

/// Reads `path` and computes its [`DatasetSummary`]; with `env`, also checks the
/// sizes against the task and adds the normalised score. Errors are one
/// line naming the file.
pub fn summarize(
    path: &Path,
    env: Option<Task>,
) -> Result<(DatasetSummary, RawDataset, Transitions)> {
    let p = path.display();
    let format = detect_format(path)?;
    let raw = load(path)?;
    let view = Transitions::from_raw(
        &raw,
        &ViewOptions {
            shaping: RewardShaping::None,
            clip_actions: false,
        },
    )
    .map_err(|e| anyhow!("{p}: {e}"))?;
    if let Some(t) = env {
        check_task(&view, t).map_err(|e| anyhow!("{p}: {e}"))?;
    }
    let count = |v: &[bool]| v.iter().filter(|&&b| b).count();
    let returns = raw.episode_returns();
    let episode_return = MinMeanMax::of(&returns);
    let antmaze = env == Some(Task::Antmaze);
    let success: Vec<f64> = returns
        .iter()
        .map(|&r| if r > 0.0 { 100.0 } else { 0.0 })
        .collect();
    let normalized_score = match (env, episode_return) {
        (Some(Task::Antmaze), Some(_)) => MinMeanMax::of(&success),
        (Some(t), Some(s)) if t.ref_returns().is_some() => {
            Some(s.map(|r| t.normalized_score(r).unwrap_or(f64::NAN)))
        }
        _ => None,
    };
    let success_rate = (antmaze && !returns.is_empty())
        .then(|| success.iter().filter(|&&v| v > 0.0).count() as f64 / returns.len() as f64);
    let naming = if antmaze {
        crate::env::antmaze::identify(path).map(|a| AntMazeNaming {
            preset: a.preset.to_string(),
            maze: a.maze.name().to_string(),
            flavour: a.flavour.name().to_string(),
        })
    } else {
        None
    };
    let summary = DatasetSummary {
        format,
        rows: raw.len,
        transitions: view.len,
        episodes: returns.len(),
        obs_dim: raw.obs_dim,
        act_dim: raw.act_dim,
        terminals: count(&raw.terminals),
        timeouts: count(&raw.timeouts),
        episode_return,
        normalized_score,
        success_rate,
        antmaze: naming,
    };
    Ok((summary, raw, view))
}

/// The smallest and largest of `v` (infinities when it is empty).
pub(crate) fn min_max(v: impl Iterator<Item = f64>) -> (f64, f64) {
    v.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
        (a.min(x), b.max(x))
    })
}
