//! What a dataset is (docs/ALGORITHM.md section 11): the task, the exact
//! environment it was recorded in and the one it is evaluated in (version,
//! maze map, flavour, time limit), the DAC preset and the normalisation.
//!
//! A Minari dataset with metadata ([`super::minari`]) is what its metadata
//! says: `env_spec` is the recording environment, `eval_env_spec` (else
//! `env_spec`) the evaluation one, `ref_min_score` / `ref_max_score` the
//! normalisation, `dataset_id` the preset (`D4RL/antmaze/medium-play-v1`
//! is `antmaze-medium-play`, `mujoco/hopper/medium-v0` is `hopper-medium`).
//! Without metadata the path decides ([`super::names`]): D4RL names and
//! basenames, Minari folder names (a `mujoco/<task>/` folder is Gymnasium
//! v5, everything else v4; `D4RL/pen/` and `D4RL/kitchen/` folders are
//! gymnasium-robotics' flavour, D4RL's file names D4RL's), D4RL's
//! reference returns.

use std::path::Path;

use super::manipulation::{KITCHEN_COMPLETE_TASKS, KitchenSpec, ManipFlavour, PenSpec};
use super::maze::AntMazeSpec;
use super::minari::{MinariMetadata, SimSpec};
use super::names::{guess_task, identify_antmaze, identify_manipulation, preset_key};
use super::{EnvVersion, RefScores, Scoring, Task};

/// Everything `dac` knows about a dataset before reading its arrays.
#[derive(Clone, Debug, PartialEq)]
pub struct DatasetIdentity {
    /// The task, if known.
    pub task: Option<Task>,
    /// The environment to evaluate in.
    pub eval: Option<SimSpec>,
    /// The environment the data were recorded in (the same as `eval`
    /// unless the metadata has an `eval_env_spec`).
    pub recorded: Option<SimSpec>,
    /// The DAC preset.
    pub preset: Option<&'static str>,
    /// Minari's reference returns, if the metadata has them.
    pub ref_scores: Option<RefScores>,
    /// The recording environment's Gymnasium id (metadata only).
    pub env_id: Option<String>,
    /// The evaluation environment's id, when the metadata names one.
    pub eval_env_id: Option<String>,
    /// Minari's `dataset_id`.
    pub dataset_id: Option<String>,
    /// Where the task came from, for messages: the metadata file, or "the
    /// file name".
    pub source: String,
    /// Whether the metadata (not the path) decided.
    pub from_metadata: bool,
}

impl DatasetIdentity {
    /// The evaluation environment's antmaze spec, if it is one.
    pub fn antmaze(&self) -> Option<&AntMazeSpec> {
        match &self.eval {
            Some(SimSpec::AntMaze(a)) => Some(a),
            _ => None,
        }
    }

    /// The locomotion version of the evaluation environment, if it is one.
    pub fn version(&self) -> Option<EnvVersion> {
        match &self.eval {
            Some(SimSpec::Locomotion { version, .. }) => Some(*version),
            _ => None,
        }
    }

    /// How scores are normalised, and a phrase saying so.
    pub fn scoring(&self, task: Task) -> (Scoring, String) {
        match self.ref_scores {
            Some(r) => (
                Scoring::Returns(r),
                format!(
                    "Minari's ref_min_score {} / ref_max_score {} ({})",
                    r.min, r.max, self.source
                ),
            ),
            None => match Scoring::of_task(task) {
                Scoring::Success => (
                    Scoring::Success,
                    "100 per episode that reached the goal (a success rate)".into(),
                ),
                s @ Scoring::Returns(_) => (s, format!("D4RL's {task} reference returns")),
                s @ Scoring::Unscored => (s, "none".into()),
            },
        }
    }
}

/// The preset of a Minari `dataset_id`: its last two parts joined
/// (`D4RL/antmaze/medium-play-v1` -> `antmaze-medium-play`).
pub fn preset_of_dataset_id(id: &str) -> Option<&'static str> {
    let parts: Vec<&str> = id.split('/').collect();
    if parts.len() < 2 {
        return preset_key(id);
    }
    let joined = format!("{}-{}", parts[parts.len() - 2], parts[parts.len() - 1]);
    preset_key(&joined)
}

/// Identifies the dataset at `path` from its metadata (`meta`, read by the
/// caller with [`MinariMetadata::read_json`] or from HDF5 attributes), else
/// from its path. Errors are one line naming the metadata file.
pub fn identify(path: &Path, meta: Option<&MinariMetadata>) -> Result<DatasetIdentity, String> {
    let Some(m) = meta else {
        return Ok(from_path(path));
    };
    let source = m.source.display().to_string();
    let recorded = m
        .env_spec
        .as_ref()
        .map(|s| s.sim(&format!("{source}: env_spec")))
        .transpose()?;
    let eval_named = m
        .eval_env_spec
        .as_ref()
        .map(|s| s.sim(&format!("{source}: eval_env_spec")))
        .transpose()?;
    if let (Some(r), Some(e)) = (&recorded, &eval_named)
        && r.task() != e.task()
    {
        return Err(format!(
            "{source}: env_spec is a {} environment ({}) but eval_env_spec a {} one ({})",
            r.task(),
            m.env_spec.as_ref().map_or("", |s| s.id.as_str()),
            e.task(),
            m.eval_env_spec.as_ref().map_or("", |s| s.id.as_str())
        ));
    }
    if let (Some(SimSpec::AntMaze(r)), Some(SimSpec::AntMaze(e))) = (&recorded, &eval_named)
        && r.maze != e.maze
    {
        return Err(format!(
            "{source}: env_spec is the {} maze ({}) but eval_env_spec the {} maze ({}): a \
             dataset is evaluated in the maze it was recorded in",
            r.maze,
            m.env_spec.as_ref().map_or("", |s| s.id.as_str()),
            e.maze,
            m.eval_env_spec.as_ref().map_or("", |s| s.id.as_str())
        ));
    }
    let eval = eval_named.or_else(|| recorded.clone());
    let ref_scores = match (m.ref_min_score, m.ref_max_score) {
        (Some(min), Some(max)) => Some(RefScores { min, max }),
        (None, None) => None,
        (Some(_), None) => return Err(format!("{source}: ref_min_score without ref_max_score")),
        (None, Some(_)) => return Err(format!("{source}: ref_max_score without ref_min_score")),
    };
    let by_id = m.dataset_id.as_deref().and_then(preset_of_dataset_id);
    let mut task = eval.as_ref().map(SimSpec::task);
    if task.is_none() {
        // Metadata without an env_spec: the dataset id, else the path.
        task = m
            .dataset_id
            .as_deref()
            .and_then(|id| guess_task(Path::new(id)))
            .or_else(|| guess_task(path));
    }
    let preset = by_id
        .or_else(|| preset_key(&path.to_string_lossy()))
        .filter(|p| task.is_none_or(|t| p.starts_with(t.name())));
    Ok(DatasetIdentity {
        task,
        eval,
        recorded,
        preset,
        ref_scores,
        env_id: m.env_spec.as_ref().map(|s| s.id.clone()),
        eval_env_id: m.eval_env_spec.as_ref().map(|s| s.id.clone()),
        dataset_id: m.dataset_id.clone(),
        source,
        from_metadata: true,
    })
}

/// The path's rules (module docs).
fn from_path(path: &Path) -> DatasetIdentity {
    let task = guess_task(path);
    let lower: Vec<String> = path
        .components()
        .map(|c| c.as_os_str().to_string_lossy().to_ascii_lowercase())
        .collect();
    let minari_mujoco = lower
        .windows(2)
        .any(|w| w[0] == "mujoco" && Task::parse(&w[1]).is_some());
    let sim = match task {
        Some(Task::Antmaze) => {
            identify_antmaze(path).map(|a| SimSpec::AntMaze(AntMazeSpec::new(a.maze, a.flavour)))
        }
        Some(t @ (Task::Hopper | Task::Walker2d | Task::Halfcheetah)) => {
            Some(SimSpec::Locomotion {
                task: t,
                version: if minari_mujoco {
                    EnvVersion::V5
                } else {
                    EnvVersion::V4
                },
                max_episode_steps: 1000,
            })
        }
        Some(Task::Pen) => {
            let flavour = identify_manipulation(path).map_or(ManipFlavour::D4rl, |m| m.flavour);
            Some(SimSpec::Pen(PenSpec::new(flavour)))
        }
        Some(Task::Kitchen) => {
            let m = identify_manipulation(path);
            Some(SimSpec::Kitchen(KitchenSpec::new(
                m.map_or(ManipFlavour::D4rl, |m| m.flavour),
                m.and_then(|m| m.kitchen_tasks)
                    .unwrap_or(&KITCHEN_COMPLETE_TASKS),
            )))
        }
        _ => None,
    };
    let preset = preset_key(&path.to_string_lossy()).or_else(|| {
        // A Minari folder `mujoco/<task>/<name>-v0`.
        let n = lower.len();
        (minari_mujoco && n >= 2).then(|| {
            let i = lower
                .iter()
                .rposition(|p| Task::parse(p).is_some())
                .unwrap_or(0);
            lower
                .get(i + 1)
                .and_then(|name| preset_key(&format!("{}-{name}", lower[i])))
        })?
    });
    DatasetIdentity {
        task,
        eval: sim.clone(),
        recorded: sim,
        preset,
        ref_scores: None,
        env_id: None,
        eval_env_id: None,
        dataset_id: None,
        source: "the file name".into(),
        from_metadata: false,
    }
}
