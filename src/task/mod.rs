//! The tasks `dac` knows: their observation and action sizes and the D4RL
//! reference returns used for normalised scores,
//!
//! ```text
//! score = 100 * (R - R_random) / (R_expert - R_random)
//! ```
//!
//! (docs/ALGORITHM.md section 7), and what a dataset is: the one place
//! that answers which task, environment version, maze, flavour, preset and
//! normalisation a file stands for (docs/ALGORITHM.md section 11), below
//! `env`, `data` and `dac`:
//!
//! - [`maze`]: AntMaze as a description (layouts, flavours, specs);
//! - [`map`]: maze maps and their goal and start cells;
//! - [`names`]: what a path says (D4RL names and basenames, Minari folders);
//! - [`minari`]: Minari's metadata and the simulator it names;
//! - [`manipulation`]: Adroit pen and Franka Kitchen as descriptions;
//! - [`identify`]: both combined into a [`DatasetIdentity`].

pub mod identify;
pub mod manipulation;
pub mod map;
pub mod maze;
pub mod minari;
pub mod names;

use serde::{Deserialize, Serialize};

pub use identify::{DatasetIdentity, identify};
pub use map::MazeMap;
pub use maze::{AntMazeSpec, Flavour, Maze, RewardType};
pub use minari::{GymSpec, MinariMetadata, SimSpec};
pub use names::{PRESETS, guess_task, preset_key, preset_task};

/// The longest episode `dac` simulates: 100 times the longest time limit
/// of the paper's tasks (1,000 steps). A dataset's metadata asking for more
/// is refused, since an evaluation of such episodes would not end in
/// reasonable time (a hopper step with acting takes about 0.5 ms, so one
/// episode at the bound is about a minute).
pub const MAX_EPISODE_STEPS: usize = 100_000;

/// The time limit of an environment that states none (a Python
/// environment without a spec's `max_episode_steps`): the locomotion
/// tasks' 1,000 steps.
pub const DEFAULT_MAX_EPISODE_STEPS: usize = 1000;

/// A task a dataset is recorded on and a policy is evaluated in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Task {
    /// Gymnasium Hopper-v4 (D4RL hopper-*-v2).
    Hopper,
    /// Gymnasium Walker2d-v4 (D4RL walker2d-*-v2).
    Walker2d,
    /// Gymnasium HalfCheetah-v4 (D4RL halfcheetah-*-v2).
    Halfcheetah,
    /// D4RL antmaze-*-v0 (no simulator in `dac` yet).
    Antmaze,
    /// The paper's 2-D bandit (docs/ALGORITHM.md section 8): constant state 0.
    Bandit,
    /// Adroit pen (D4RL pen-*-v1, gymnasium-robotics AdroitHandPen-v1).
    Pen,
    /// Franka Kitchen (D4RL kitchen-*-v0, gymnasium-robotics FrankaKitchen-v1).
    Kitchen,
    /// A task `dac` does not simulate (the Python API's own Gymnasium
    /// environments): sizes from the data, returns unnormalised, evaluated
    /// only in environments the caller gives.
    Custom,
}

impl Task {
    /// Every task, in a fixed order.
    pub const ALL: [Task; 7] = [
        Task::Hopper,
        Task::Walker2d,
        Task::Halfcheetah,
        Task::Antmaze,
        Task::Bandit,
        Task::Pen,
        Task::Kitchen,
    ];

    /// Parses the names users type (`hopper`, `walker2d`, `halfcheetah`,
    /// `antmaze`, `bandit`, `pen`, `kitchen`, case-insensitive;
    /// `half_cheetah` too).
    pub fn parse(name: &str) -> Option<Task> {
        match name.to_ascii_lowercase().as_str() {
            "hopper" => Some(Task::Hopper),
            "walker2d" | "walker" => Some(Task::Walker2d),
            "halfcheetah" | "half_cheetah" | "cheetah" => Some(Task::Halfcheetah),
            "antmaze" => Some(Task::Antmaze),
            "bandit" => Some(Task::Bandit),
            "pen" => Some(Task::Pen),
            "kitchen" => Some(Task::Kitchen),
            "custom" => Some(Task::Custom),
            _ => None,
        }
    }

    /// The lowercase name, as used in dataset names (`hopper-medium-v2`).
    pub fn name(self) -> &'static str {
        match self {
            Task::Hopper => "hopper",
            Task::Walker2d => "walker2d",
            Task::Halfcheetah => "halfcheetah",
            Task::Antmaze => "antmaze",
            Task::Bandit => "bandit",
            Task::Pen => "pen",
            Task::Kitchen => "kitchen",
            Task::Custom => "custom",
        }
    }

    /// Observation dimension (0 for [`Task::Custom`]: the data's); for
    /// the kitchen D4RL's 60 (gymnasium-robotics' flattened observation
    /// has 81 or 83 entries: [`Task::obs_dims`]).
    pub fn obs_dim(self) -> usize {
        match self {
            Task::Hopper => 11,
            Task::Walker2d | Task::Halfcheetah => 17,
            Task::Antmaze => 29,
            Task::Bandit => 1,
            Task::Pen => 45,
            Task::Kitchen => 60,
            Task::Custom => 0,
        }
    }

    /// Every observation size a dataset of the task may have: the kitchen's
    /// D4RL 60 and Minari's flattened 81 (complete, partial) and 83
    /// (mixed); one size for the others.
    pub fn obs_dims(self) -> Vec<usize> {
        match self {
            Task::Kitchen => vec![60, 81, 83],
            t => vec![t.obs_dim()],
        }
    }

    /// Action dimension (0 for [`Task::Custom`]: the data's).
    pub fn act_dim(self) -> usize {
        match self {
            Task::Hopper => 3,
            Task::Walker2d | Task::Halfcheetah => 6,
            Task::Antmaze => 8,
            Task::Bandit => 2,
            Task::Pen => 24,
            Task::Kitchen => 9,
            Task::Custom => 0,
        }
    }

    /// D4RL reference returns `(R_random, R_expert)`; `None` for the bandit.
    pub fn ref_returns(self) -> Option<(f64, f64)> {
        match self {
            Task::Hopper => Some((-20.272305, 3234.3)),
            Task::Halfcheetah => Some((-280.178953, 12135.0)),
            Task::Walker2d => Some((1.629008, 4592.3)),
            Task::Antmaze => Some((0.0, 1.0)),
            Task::Pen => Some((96.262799, 3076.8331017826877)),
            Task::Kitchen => Some((0.0, 4.0)),
            Task::Bandit | Task::Custom => None,
        }
    }

    /// Normalised D4RL score of an episode return, `None` for the bandit.
    pub fn normalized_score(self, ret: f64) -> Option<f64> {
        self.ref_returns()
            .map(|(lo, hi)| 100.0 * (ret - lo) / (hi - lo))
    }
}

/// Gymnasium's version of a locomotion task: v4 (D4RL's `*-v2` data) or
/// v5 (Minari's `mujoco/*` data). v5 gives the healthy reward only while
/// healthy (hopper, walker2d; v4 also on the step that falls) and walker2d
/// gets a new model file (`walker2d_v5.xml`: both feet with friction 1.9);
/// halfcheetah is the same in both.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EnvVersion {
    /// Hopper-v4, Walker2d-v4, HalfCheetah-v4.
    #[default]
    V4,
    /// Hopper-v5, Walker2d-v5, HalfCheetah-v5.
    V5,
}

impl EnvVersion {
    /// `v4` or `v5`.
    pub fn name(self) -> &'static str {
        match self {
            EnvVersion::V4 => "v4",
            EnvVersion::V5 => "v5",
        }
    }

    /// Parses `v4` / `v5` (also `4` / `5`).
    pub fn parse(s: &str) -> Option<EnvVersion> {
        match s.to_ascii_lowercase().as_str() {
            "v4" | "4" => Some(EnvVersion::V4),
            "v5" | "5" => Some(EnvVersion::V5),
            _ => None,
        }
    }
}

impl std::fmt::Display for EnvVersion {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Reference returns of a dataset's task, `score = 100 (R - min) / (max -
/// min)`, with where they came from.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RefScores {
    /// The random policy's return.
    pub min: f64,
    /// The expert's return.
    pub max: f64,
}

/// How an episode is scored.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Scoring {
    /// `100 (R - min) / (max - min)` of the return: D4RL's table or
    /// Minari's `ref_min_score` / `ref_max_score`.
    Returns(RefScores),
    /// 100 if the goal was reached, else 0 (antmaze without reference
    /// returns; D4RL's antmaze references are 0 and 1, so this is D4RL's
    /// normalised score there).
    Success,
    /// No score (the bandit).
    Unscored,
}

impl Scoring {
    /// The default of a task: D4RL's reference returns, success for
    /// antmaze, none for the bandit.
    pub fn of_task(task: Task) -> Scoring {
        match task {
            Task::Antmaze => Scoring::Success,
            t => t.ref_returns().map_or(Scoring::Unscored, |(min, max)| {
                Scoring::Returns(RefScores { min, max })
            }),
        }
    }

    /// With Minari's reference returns if given, else [`Scoring::of_task`].
    pub fn with_refs(task: Task, refs: Option<RefScores>) -> Scoring {
        refs.map_or(Scoring::of_task(task), Scoring::Returns)
    }

    /// The score of an episode with return `ret` that reached the goal or
    /// not.
    pub fn score(self, ret: f64, success: bool) -> Option<f64> {
        match self {
            Scoring::Returns(r) => Some(100.0 * (ret - r.min) / (r.max - r.min)),
            Scoring::Success => Some(if success { 100.0 } else { 0.0 }),
            Scoring::Unscored => None,
        }
    }
}

impl std::fmt::Display for Task {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normalised_scores_hit_the_reference_points() {
        for t in [
            Task::Hopper,
            Task::Walker2d,
            Task::Halfcheetah,
            Task::Antmaze,
            Task::Pen,
            Task::Kitchen,
        ] {
            let (lo, hi) = t.ref_returns().unwrap();
            assert!((t.normalized_score(lo).unwrap()).abs() < 1e-12);
            assert!((t.normalized_score(hi).unwrap() - 100.0).abs() < 1e-9);
        }
        // hopper: halfway between the references is 50.
        let mid = 0.5 * (-20.272305 + 3234.3);
        assert!((Task::Hopper.normalized_score(mid).unwrap() - 50.0).abs() < 1e-9);
        assert_eq!(Task::Bandit.normalized_score(1.0), None);
    }

    #[test]
    fn names_round_trip() {
        for t in Task::ALL {
            assert_eq!(Task::parse(t.name()), Some(t));
        }
        assert_eq!(Task::parse("Ant"), None);
    }
}
