//! What `dac dataset info` (and `dac collect`'s report) says of a dataset
//! file: its layout, sizes, flags, and the returns of its finished
//! episodes, with their normalised score when the task is known:
//!
//! ```text
//! score = 100 * (R - R_random) / (R_expert - R_random),
//! ```
//!
//! (D4RL's reference returns, or Minari's `ref_min_score` /
//! `ref_max_score` when the metadata has them), and for antmaze without
//! Minari references the success-based score, 100 for an episode that
//! reached the goal (a positive return) and 0 otherwise; with what the
//! metadata or the file's name says it is ([`crate::task::identify`]).

use std::path::Path;

use anyhow::{Result, anyhow};
use serde::Serialize;

use super::d4rl::RawDataset;
use super::qlearning::{RewardShaping, Transitions, ViewOptions, check_task};
use super::{Format, detect_format, load};
use crate::task::{DatasetIdentity, Scoring, SimSpec, Task};

/// The maze a dataset is evaluated in.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AntMazeNaming {
    /// The DAC preset (absent when nothing names one).
    pub preset: Option<String>,
    /// umaze, medium or large (for a map of its own: its env id's layout).
    pub maze: String,
    /// The flavour (d4rl-v0, d4rl-v2, gym-v4, ...).
    pub flavour: String,
    /// The map's rows (`#` wall, `.` free, `R` start, `G` goal, `C` both).
    pub map: Vec<String>,
    /// The cells goals are drawn from (gym flavours) or D4RL's goal cell.
    pub goal_cells: Vec<(usize, usize)>,
    /// The cells starts are drawn from (gym flavours) or D4RL's start cell.
    pub start_cells: Vec<(usize, usize)>,
    /// The time limit.
    pub max_episode_steps: usize,
}

/// What the dataset is and where that came from.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct IdentityInfo {
    /// The task (`--env`, else the metadata's or the name's).
    pub task: Option<Task>,
    /// `metadata` or `file name` (or `--env` when only that says it).
    pub from: String,
    /// The metadata file, when there is one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub metadata: Option<String>,
    /// Minari's `dataset_id`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dataset_id: Option<String>,
    /// The recording environment's id.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub env_id: Option<String>,
    /// The evaluation environment's id (metadata's `eval_env_spec`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub eval_env_id: Option<String>,
    /// The locomotion version evaluated in (`v4`, `v5`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub version: Option<String>,
    /// The evaluation environment's time limit.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_episode_steps: Option<usize>,
    /// The DAC preset.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub preset: Option<String>,
    /// How scores are normalised.
    pub normalisation: String,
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
    /// antmaze: the maze, flavour, cells and preset it is evaluated in.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub antmaze: Option<AntMazeNaming>,
    /// What the dataset is ([`crate::task::identify`]).
    pub identity: IdentityInfo,
}

/// Reads `path` and computes its [`DatasetSummary`]; with `env` (or a task
/// the metadata names), also checks the sizes against the task and adds
/// the normalised score. Without metadata, a task guessed from the name
/// is reported but not used for scores (`--env` confirms it). An `env`
/// that contradicts the metadata is an error. Errors are one line naming
/// the file.
pub fn summarize(
    path: &Path,
    env: Option<Task>,
) -> Result<(DatasetSummary, RawDataset, Transitions)> {
    let p = path.display();
    let format = detect_format(path)?;
    let id = super::identify(path)?;
    if let (Some(e), Some(t), true) = (env, id.task, id.from_metadata)
        && e != t
    {
        return Err(anyhow!(
            "{p}: --env {e} contradicts the metadata ({}), which says {t}{}",
            id.source,
            id.env_id
                .as_deref()
                .map_or(String::new(), |i| format!(" ({i})"))
        ));
    }
    let env = env.or(if id.from_metadata { id.task } else { None });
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
        // The metadata's environment fixes the size exactly (a kitchen's
        // depends on its task list): the check `train` makes.
        if let Some(sim) = id
            .eval
            .as_ref()
            .filter(|s| id.from_metadata && s.task() == t)
        {
            sim.check_obs_dim(view.obs_dim)
                .map_err(|e| anyhow!("{p}: {e}"))?;
        }
    }
    let count = |v: &[bool]| v.iter().filter(|&&b| b).count();
    let returns = raw.episode_returns();
    let episode_return = MinMeanMax::of(&returns);
    let antmaze = env == Some(Task::Antmaze);
    let scoring = env.map(|t| id.scoring(t));
    let normalized_score = match (scoring.as_ref().map(|s| s.0), episode_return) {
        (Some(Scoring::Success), Some(_)) => {
            let success: Vec<f64> = returns
                .iter()
                .map(|&r| if r > 0.0 { 100.0 } else { 0.0 })
                .collect();
            MinMeanMax::of(&success)
        }
        (Some(sc @ Scoring::Returns(_)), Some(s)) => {
            Some(s.map(|r| sc.score(r, false).unwrap_or(f64::NAN)))
        }
        _ => None,
    };
    let success_rate = (antmaze && !returns.is_empty())
        .then(|| returns.iter().filter(|&&r| r > 0.0).count() as f64 / returns.len() as f64);
    let naming = if antmaze { antmaze_naming(&id) } else { None };
    let identity = identity_info(&id, env, scoring.map(|s| s.1));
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
        identity,
    };
    Ok((summary, raw, view))
}

fn antmaze_naming(id: &DatasetIdentity) -> Option<AntMazeNaming> {
    let a = id.antmaze()?;
    let (goal_cells, start_cells) = if a.flavour.is_d4rl() {
        (vec![a.maze.goal_cell()], vec![a.maze.start_cell()])
    } else {
        a.map.gym_goal_and_reset_cells()
    };
    Some(AntMazeNaming {
        preset: id.preset.map(str::to_string),
        maze: a.maze.name().to_string(),
        flavour: a.flavour.name().to_string(),
        map: a.map.rows(),
        goal_cells,
        start_cells,
        max_episode_steps: a.max_episode_steps,
    })
}

fn identity_info(id: &DatasetIdentity, env: Option<Task>, norm: Option<String>) -> IdentityInfo {
    let (version, max_episode_steps) = match &id.eval {
        Some(SimSpec::Locomotion {
            version,
            max_episode_steps,
            ..
        }) => (Some(version.name().to_string()), Some(*max_episode_steps)),
        Some(SimSpec::AntMaze(a)) => (None, Some(a.max_episode_steps)),
        Some(SimSpec::Pen(p)) => (
            Some(p.flavour.name().to_string()),
            Some(p.max_episode_steps),
        ),
        Some(SimSpec::Kitchen(k)) => (
            Some(k.flavour.name().to_string()),
            Some(k.max_episode_steps),
        ),
        None => (None, None),
    };
    let from = if id.from_metadata {
        "metadata"
    } else if id.task.is_some() {
        "file name"
    } else if env.is_some() {
        "--env"
    } else {
        "unknown"
    };
    IdentityInfo {
        task: env.or(id.task),
        from: from.to_string(),
        metadata: id.from_metadata.then(|| id.source.clone()),
        dataset_id: id.dataset_id.clone(),
        env_id: id.env_id.clone(),
        eval_env_id: id.eval_env_id.clone(),
        version,
        max_episode_steps,
        preset: id.preset.map(str::to_string),
        normalisation: norm.unwrap_or_else(|| "none (the task is not given: pass --env)".into()),
    }
}

/// The smallest and largest of `v` (infinities when it is empty).
pub(crate) fn min_max(v: impl Iterator<Item = f64>) -> (f64, f64) {
    v.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
        (a.min(x), b.max(x))
    })
}
