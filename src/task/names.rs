//! What a dataset's path says about it: the DAC preset (docs/ALGORITHM.md
//! section 7), the task, and for antmaze the maze and flavour. These are the
//! rules for D4RL files and for Minari folders without metadata; a Minari
//! dataset's `metadata.json` says more ([`super::minari`]), and
//! [`super::identify`] combines both.

use std::path::Path;

use super::Task;
use super::manipulation::{KitchenSpec, KitchenTask, ManipFlavour};
use super::maze::{Flavour, Maze};

/// The datasets with published settings (section 7), by name.
pub const PRESETS: [&str; 20] = [
    "halfcheetah-medium",
    "halfcheetah-medium-replay",
    "halfcheetah-medium-expert",
    "hopper-medium",
    "hopper-medium-replay",
    "hopper-medium-expert",
    "walker2d-medium",
    "walker2d-medium-replay",
    "walker2d-medium-expert",
    "antmaze-umaze",
    "antmaze-umaze-diverse",
    "antmaze-medium-play",
    "antmaze-medium-diverse",
    "antmaze-large-play",
    "antmaze-large-diverse",
    "pen-human",
    "pen-cloned",
    "kitchen-complete",
    "kitchen-partial",
    "kitchen-mixed",
];

/// The normalised score the paper reports for a preset's dataset (its
/// Table 1; the appendix's Table 5 for pen and kitchen; docs/ALGORITHM.md
/// sections 7 and 12), D4RL's scores in D4RL's environments.
pub fn paper_score(preset: &str) -> Option<f64> {
    Some(match preset {
        "halfcheetah-medium" => 59.1,
        "halfcheetah-medium-replay" => 55.0,
        "halfcheetah-medium-expert" => 99.1,
        "hopper-medium" => 101.2,
        "hopper-medium-replay" => 103.1,
        "hopper-medium-expert" => 111.7,
        "walker2d-medium" => 96.8,
        "walker2d-medium-replay" => 96.8,
        "walker2d-medium-expert" => 113.6,
        "antmaze-umaze" => 99.5,
        "antmaze-umaze-diverse" => 85.0,
        "antmaze-medium-play" => 85.8,
        "antmaze-medium-diverse" => 84.0,
        "antmaze-large-play" => 50.3,
        "antmaze-large-diverse" => 55.3,
        "pen-human" => 81.3,
        "pen-cloned" => 63.9,
        "kitchen-complete" => 77.4,
        "kitchen-partial" => 50.0,
        "kitchen-mixed" => 60.5,
        _ => return None,
    })
}

/// The task of a preset or dataset name ([`preset_key`]).
pub fn preset_task(name: &str) -> Option<Task> {
    preset_key(name)
        .and_then(|k| k.split('-').next())
        .and_then(Task::parse)
}

/// Normalises a preset or dataset name: lowercase, no directory, no
/// `.hdf5`, no `-v0`/`-v2` suffix; `None` if it names no preset. D4RL's
/// antmaze basenames and Minari antmaze folders are recognised too
/// ([`identify_antmaze`]).
pub fn preset_key(name: &str) -> Option<&'static str> {
    let base = name
        .rsplit(['/', '\\'])
        .next()
        .unwrap_or(name)
        .to_ascii_lowercase();
    let base = base.strip_suffix(".hdf5").unwrap_or(&base).to_string();
    let mut base = base.as_str();
    for v in ["-v0", "-v1", "-v2", "-v3", "-v4"] {
        if let Some(b) = base.strip_suffix(v) {
            base = b;
        }
    }
    PRESETS
        .iter()
        .copied()
        .find(|p| *p == base)
        .or_else(|| identify_antmaze(Path::new(name)).map(|a| a.preset))
        .or_else(|| identify_manipulation(Path::new(name)).and_then(|m| m.preset))
}

/// The part of a path that names the dataset: a file's name, or for a
/// Minari dataset (a folder, or its `data/main_data.hdf5`) the folder and
/// its two parents (`mujoco/hopper/medium-v0`), so that the folders a
/// dataset happens to sit in say nothing.
pub fn dataset_name(path: &Path) -> String {
    let mut parts: Vec<String> = path
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect();
    let minari = parts.last().is_some_and(|l| l == "main_data.hdf5") || path.is_dir();
    if parts.last().is_some_and(|l| l == "main_data.hdf5") {
        parts.pop();
    }
    if parts.last().is_some_and(|l| l == "data") {
        parts.pop();
    }
    let keep = if minari { 3 } else { 1 };
    let from = parts.len().saturating_sub(keep);
    parts[from..].join("/")
}

/// Guesses the task from a path: an antmaze name ([`identify_antmaze`]),
/// else the first word of the dataset's name ([`dataset_name`], split at
/// `-`, `_`, `.` or `/`) that names one, as in `hopper-medium-v2.hdf5` or
/// `mujoco/hopper/medium-v0`.
pub fn guess_task(path: &Path) -> Option<Task> {
    if identify_antmaze(path).is_some() {
        return Some(Task::Antmaze);
    }
    let s = dataset_name(path).to_ascii_lowercase();
    s.split(['/', '\\', '-', '.', '_']).find_map(Task::parse)
}

/// What a pen or kitchen dataset's name says about it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ManipDataset {
    /// [`Task::Pen`] or [`Task::Kitchen`].
    pub task: Task,
    /// The preset, if the name is one of the appendix's datasets.
    pub preset: Option<&'static str>,
    /// `d4rl` for D4RL's names (`pen-human-v1`, `kitchen-mixed-v0`),
    /// `gym-v1` for Minari's folders (`D4RL/pen/human-v2`).
    pub flavour: ManipFlavour,
    /// The kitchen tasks the name stands for (complete, partial, mixed).
    pub kitchen_tasks: Option<&'static [KitchenTask]>,
}

/// Recognises a pen or kitchen dataset from its path: D4RL names
/// (`pen-human-v1[.hdf5]`, `pen-cloned`, `pen-expert`,
/// `kitchen-{complete,partial,mixed}-v0`) and Minari folders
/// (`.../pen/human-v2`, `.../kitchen/mixed-v2`, as the folder or its
/// `data/main_data.hdf5`).
pub fn identify_manipulation(path: &Path) -> Option<ManipDataset> {
    let mut parts: Vec<String> = path
        .components()
        .map(|c| c.as_os_str().to_string_lossy().to_ascii_lowercase())
        .collect();
    if parts.last().is_some_and(|l| l == "main_data.hdf5") {
        parts.pop();
        if parts.last().is_some_and(|l| l == "data") {
            parts.pop();
        }
    }
    let strip = |s: &str| -> String {
        let s = s.strip_suffix(".hdf5").unwrap_or(s);
        match s.rsplit_once("-v") {
            Some((b, v)) if !v.is_empty() && v.bytes().all(|c| c.is_ascii_digit()) => b.into(),
            _ => s.into(),
        }
    };
    let make = |task: Task, name: &str, flavour: ManipFlavour| -> Option<ManipDataset> {
        let kitchen_tasks = match task {
            Task::Kitchen => Some(KitchenSpec::tasks_of(name)?),
            _ => None,
        };
        if task == Task::Pen && !["human", "cloned", "expert"].contains(&name) {
            return None;
        }
        Some(ManipDataset {
            task,
            preset: {
                let key = format!("{task}-{name}");
                PRESETS.iter().copied().find(|p| *p == key)
            },
            flavour,
            kitchen_tasks,
        })
    };
    // Minari: a folder `<task>/<name>-v<k>` (a file name is D4RL's).
    if parts.len() >= 2 && !parts[parts.len() - 1].ends_with(".hdf5") {
        let (dir, name) = (&parts[parts.len() - 2], strip(&parts[parts.len() - 1]));
        if let Some(t @ (Task::Pen | Task::Kitchen)) = Task::parse(dir) {
            return make(t, &name, ManipFlavour::GymV1);
        }
    }
    // D4RL: `pen-human-v1`, `kitchen-complete-v0`.
    let stem = strip(parts.last()?);
    let (task, name) = stem.split_once('-')?;
    match Task::parse(task)? {
        t @ (Task::Pen | Task::Kitchen) => make(t, name, ManipFlavour::D4rl),
        _ => None,
    }
}

/// What a dataset's name says about it: the DAC preset, the maze and the
/// flavour it was recorded in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct AntMazeDataset {
    /// The preset (`antmaze-umaze`, ..., `antmaze-large-diverse`).
    pub preset: &'static str,
    /// The maze.
    pub maze: Maze,
    /// The flavour: `d4rl-v0` for D4RL's v0 files and names (and names
    /// without a version), `d4rl-v2` for `-v2` names and `_fixed` files,
    /// `gym-v4` for Minari's `antmaze/<name>-v1` folders.
    pub flavour: Flavour,
    /// Where that came from, for messages.
    pub source: &'static str,
}

/// The presets by D4RL layout and goal setting: (maze, multigoal) ->
/// preset. D4RL's umaze file without multigoal is `antmaze-umaze`, with it
/// `-umaze-diverse`; the others are `-play` without and `-diverse` with.
pub fn antmaze_preset(maze: Maze, diverse: bool) -> &'static str {
    match (maze, diverse) {
        (Maze::Umaze, false) => "antmaze-umaze",
        (Maze::Umaze, true) => "antmaze-umaze-diverse",
        (Maze::Medium, false) => "antmaze-medium-play",
        (Maze::Medium, true) => "antmaze-medium-diverse",
        (Maze::Large, false) => "antmaze-large-play",
        (Maze::Large, true) => "antmaze-large-diverse",
    }
}

/// Recognises an antmaze dataset from its path: D4RL's file basenames
/// (`Ant_maze_u-maze_noisy_multistart_False_multigoal_False_sparse.hdf5`,
/// v2 with `_fixed`; v1's `Ant_maze_umaze_...`, `Ant_maze_medium_...`,
/// `Ant_maze_large_...`), D4RL names (`antmaze-medium-play-v2[.hdf5]`) and
/// Minari folders (`.../antmaze/large-diverse-v1[/data/main_data.hdf5]`).
pub fn identify_antmaze(path: &Path) -> Option<AntMazeDataset> {
    let parts: Vec<String> = path
        .components()
        .map(|c| c.as_os_str().to_string_lossy().to_ascii_lowercase())
        .collect();
    let last = parts.last()?.clone();
    let stem = last.strip_suffix(".hdf5").unwrap_or(&last).to_string();
    // D4RL's original basenames.
    if let Some(rest) = stem.strip_prefix("ant_maze_") {
        // v0/v2 name the mazes u-maze, big-maze and hardest-maze; v1's
        // files (D4RL's deprecated antmaze-*-v1, the v0 rules) umaze,
        // medium and large.
        let maze = if rest.starts_with("u-maze_") || rest.starts_with("umaze_") {
            Maze::Umaze
        } else if rest.starts_with("big-maze_") || rest.starts_with("medium_") {
            Maze::Medium
        } else if rest.starts_with("hardest-maze_") || rest.starts_with("large_") {
            Maze::Large
        } else {
            return None;
        };
        let diverse = rest.contains("multigoal_true");
        let fixed = rest.ends_with("_fixed");
        return Some(AntMazeDataset {
            preset: antmaze_preset(maze, diverse),
            maze,
            flavour: if fixed {
                Flavour::D4rlV2
            } else {
                Flavour::D4rlV0
            },
            source: "D4RL's file name",
        });
    }
    let named = |name: &str| -> Option<(Maze, bool)> {
        let (maze, rest) = match name.split_once('-') {
            Some((m, r)) => (Maze::parse(m)?, r),
            None => (Maze::parse(name)?, ""),
        };
        let diverse = match (maze, rest) {
            (Maze::Umaze, "") => false,
            (_, "diverse") => true,
            (Maze::Medium | Maze::Large, "play") => false,
            _ => return None,
        };
        Some((maze, diverse))
    };
    let split_version = |s: &str| -> (String, Option<String>) {
        match s.rsplit_once("-v") {
            Some((b, v)) if !v.is_empty() && v.bytes().all(|c| c.is_ascii_digit()) => {
                (b.to_string(), Some(v.to_string()))
            }
            _ => (s.to_string(), None),
        }
    };
    // D4RL names.
    if let Some(rest) = stem.strip_prefix("antmaze-") {
        let (base, version) = split_version(rest);
        let (maze, diverse) = named(&base)?;
        return Some(AntMazeDataset {
            preset: antmaze_preset(maze, diverse),
            maze,
            flavour: if version.as_deref() == Some("2") {
                Flavour::D4rlV2
            } else {
                Flavour::D4rlV0
            },
            source: "the D4RL dataset name",
        });
    }
    // Minari: a folder `<name>-v<k>` under `antmaze`, given as the folder
    // or as its data file.
    let i = parts.iter().rposition(|p| p == "antmaze")?;
    let (base, _) = split_version(parts.get(i + 1)?);
    let (maze, diverse) = named(&base)?;
    Some(AntMazeDataset {
        preset: antmaze_preset(maze, diverse),
        maze,
        flavour: if diverse && maze != Maze::Umaze {
            Flavour::GymV4DiverseGr
        } else {
            Flavour::GymV4 {
                continuing: true,
                reset_target: false,
            }
        },
        source: "the Minari dataset folder",
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn d4rl_antmaze_basenames_of_every_version() {
        for (name, maze, flavour, preset) in [
            (
                "Ant_maze_u-maze_noisy_multistart_False_multigoal_False_sparse.hdf5",
                Maze::Umaze,
                Flavour::D4rlV0,
                "antmaze-umaze",
            ),
            (
                "Ant_maze_big-maze_noisy_multistart_True_multigoal_True_sparse_fixed.hdf5",
                Maze::Medium,
                Flavour::D4rlV2,
                "antmaze-medium-diverse",
            ),
            (
                "Ant_maze_umaze_noisy_multistart_True_multigoal_True_sparse.hdf5",
                Maze::Umaze,
                Flavour::D4rlV0,
                "antmaze-umaze-diverse",
            ),
            (
                "Ant_maze_medium_noisy_multistart_True_multigoal_False_sparse.hdf5",
                Maze::Medium,
                Flavour::D4rlV0,
                "antmaze-medium-play",
            ),
            (
                "Ant_maze_large_noisy_multistart_True_multigoal_True_sparse.hdf5",
                Maze::Large,
                Flavour::D4rlV0,
                "antmaze-large-diverse",
            ),
        ] {
            let a = identify_antmaze(Path::new(name)).unwrap_or_else(|| panic!("{name}"));
            assert_eq!(
                (a.maze, a.flavour, a.preset),
                (maze, flavour, preset),
                "{name}"
            );
            assert_eq!(preset_key(name), Some(preset));
        }
        assert!(identify_antmaze(Path::new("Ant_maze_huge_noisy.hdf5")).is_none());
    }

    #[test]
    fn the_name_is_the_file_or_the_minari_folder() {
        assert_eq!(
            dataset_name(Path::new("/data/hopper-runs/walker2d-medium-v2.hdf5")),
            "walker2d-medium-v2.hdf5"
        );
        assert_eq!(
            guess_task(Path::new("/data/hopper-runs/walker2d-medium-v2.hdf5")),
            Some(Task::Walker2d)
        );
        assert_eq!(
            dataset_name(Path::new(
                "/x/hopper/mujoco/walker2d/medium-v0/data/main_data.hdf5"
            )),
            "mujoco/walker2d/medium-v0"
        );
        // A folder the dataset sits in says nothing.
        assert_eq!(guess_task(Path::new("/tmp/hopper-tests/data.hdf5")), None);
    }

    #[test]
    fn pen_and_kitchen_names() {
        let m = identify_manipulation(Path::new("/d/pen-human-v1.hdf5")).unwrap();
        assert_eq!(
            (m.task, m.preset, m.flavour),
            (Task::Pen, Some("pen-human"), ManipFlavour::D4rl)
        );
        let m = identify_manipulation(Path::new("/x/D4RL/kitchen/mixed-v2/data/main_data.hdf5"))
            .unwrap();
        assert_eq!(
            (m.task, m.preset, m.flavour, m.kitchen_tasks),
            (
                Task::Kitchen,
                Some("kitchen-mixed"),
                ManipFlavour::GymV1,
                Some(&super::super::manipulation::KITCHEN_MIXED_TASKS[..])
            )
        );
        let m = identify_manipulation(Path::new("kitchen-partial-v0.hdf5")).unwrap();
        assert_eq!(m.preset, Some("kitchen-partial"));
        // pen-expert has no preset; kitchen-unknown is no kitchen dataset.
        assert_eq!(
            identify_manipulation(Path::new("pen-expert-v1.hdf5"))
                .unwrap()
                .preset,
            None
        );
        assert!(identify_manipulation(Path::new("kitchen-unknown-v0.hdf5")).is_none());
        assert_eq!(preset_key("D4RL/pen/cloned-v2"), Some("pen-cloned"));
        assert_eq!(
            guess_task(Path::new("/d/kitchen-complete-v0.hdf5")),
            Some(Task::Kitchen)
        );
    }
}
