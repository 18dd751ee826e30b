//! The tasks `dac` knows: their observation and action sizes and the D4RL
//! reference returns used for normalised scores,
//!
//! ```text
//! score = 100 * (R - R_random) / (R_expert - R_random)
//! ```
//!
//! (docs/ALGORITHM.md section 7).

use serde::{Deserialize, Serialize};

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
}

impl Task {
    /// Every task, in a fixed order.
    pub const ALL: [Task; 5] = [
        Task::Hopper,
        Task::Walker2d,
        Task::Halfcheetah,
        Task::Antmaze,
        Task::Bandit,
    ];

    /// Parses the names users type (`hopper`, `walker2d`, `halfcheetah`,
    /// `antmaze`, `bandit`, case-insensitive; `half_cheetah` too).
    pub fn parse(name: &str) -> Option<Task> {
        match name.to_ascii_lowercase().as_str() {
            "hopper" => Some(Task::Hopper),
            "walker2d" | "walker" => Some(Task::Walker2d),
            "halfcheetah" | "half_cheetah" | "cheetah" => Some(Task::Halfcheetah),
            "antmaze" => Some(Task::Antmaze),
            "bandit" => Some(Task::Bandit),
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
        }
    }

    /// Observation dimension.
    pub fn obs_dim(self) -> usize {
        match self {
            Task::Hopper => 11,
            Task::Walker2d | Task::Halfcheetah => 17,
            Task::Antmaze => 29,
            Task::Bandit => 1,
        }
    }

    /// Action dimension.
    pub fn act_dim(self) -> usize {
        match self {
            Task::Hopper => 3,
            Task::Walker2d | Task::Halfcheetah => 6,
            Task::Antmaze => 8,
            Task::Bandit => 2,
        }
    }

    /// D4RL reference returns `(R_random, R_expert)`; `None` for the bandit.
    pub fn ref_returns(self) -> Option<(f64, f64)> {
        match self {
            Task::Hopper => Some((-20.272305, 3234.3)),
            Task::Halfcheetah => Some((-280.178953, 12135.0)),
            Task::Walker2d => Some((1.629008, 4592.3)),
            Task::Antmaze => Some((0.0, 1.0)),
            Task::Bandit => None,
        }
    }

    /// Normalised D4RL score of an episode return, `None` for the bandit.
    pub fn normalized_score(self, ret: f64) -> Option<f64> {
        self.ref_returns()
            .map(|(lo, hi)| 100.0 * (ret - lo) / (hi - lo))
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
