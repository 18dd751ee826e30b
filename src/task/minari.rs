//! Minari's dataset metadata, and the simulator it names.
//!
//! Minari 0.5 writes `data/metadata.json` beside `data/main_data.hdf5`;
//! older versions put the same keys into the attributes of
//! `main_data.hdf5`. The keys read here:
//!
//! - `dataset_id`, e.g. `D4RL/antmaze/medium-play-v1` or
//!   `mujoco/hopper/expert-v0`;
//! - `env_spec`: the Gymnasium `EnvSpec` the data were recorded with, as
//!   Gymnasium's `EnvSpec.to_json()` string (or that JSON as an object):
//!   `id`, `kwargs`, `max_episode_steps`;
//! - `eval_env_spec`: the same for the environment to evaluate in, when it
//!   is not the recording one;
//! - `ref_min_score`, `ref_max_score`: the returns of a random and an expert
//!   policy in the evaluation environment, for
//!   `score = 100 (R - ref_min) / (ref_max - ref_min)`.
//!
//! [`GymSpec::sim`] turns an `EnvSpec` into a [`SimSpec`], the exact task
//! `dac` simulates, or a one-line error naming what it cannot simulate. The
//! ids simulated are Hopper, Walker2d and HalfCheetah in v4 and v5, and
//! gymnasium-robotics' `AntMaze_{UMaze,Medium,Large}[_Diverse_G|_Diverse_GR][Dense]-v4`
//! with any `maze_map`, `continuing_task`, `reset_target`, `reward_type`
//! and time limit, `AdroitHandPen-v1` (dense reward) and
//! `FrankaKitchen-v1` with any `tasks_to_complete`,
//! `remove_task_when_completed` and `terminate_on_tasks_completed`.

use std::path::{Path, PathBuf};

use serde_json::{Map, Value};

use super::manipulation::{KitchenSpec, KitchenTask, ManipFlavour, PenSpec};
use super::map::{Cell, MazeMap};
use super::maze::{AntMazeSpec, Flavour, Maze, RewardType};
use super::{EnvVersion, Task};

/// A Gymnasium `EnvSpec` as Minari stores it.
#[derive(Clone, Debug, PartialEq)]
pub struct GymSpec {
    /// The environment id (`AntMaze_Medium-v4`, `Hopper-v5`).
    pub id: String,
    /// The keyword arguments of `gym.make`.
    pub kwargs: Map<String, Value>,
    /// The time limit, if the spec has one.
    pub max_episode_steps: Option<usize>,
}

/// The keys of a Minari dataset's metadata that decide what it is.
#[derive(Clone, Debug, PartialEq)]
pub struct MinariMetadata {
    /// Where they were read (`.../data/metadata.json`, or the HDF5 file).
    pub source: PathBuf,
    /// `dataset_id`.
    pub dataset_id: Option<String>,
    /// `env_spec`.
    pub env_spec: Option<GymSpec>,
    /// `eval_env_spec`.
    pub eval_env_spec: Option<GymSpec>,
    /// `ref_min_score`.
    pub ref_min_score: Option<f64>,
    /// `ref_max_score`.
    pub ref_max_score: Option<f64>,
}

/// A task exactly as `dac` simulates it.
#[derive(Clone, Debug, PartialEq)]
pub enum SimSpec {
    /// Hopper, Walker2d or HalfCheetah.
    Locomotion {
        /// The task.
        task: Task,
        /// Gymnasium's v4 or v5 definition.
        version: EnvVersion,
        /// The time limit.
        max_episode_steps: usize,
    },
    /// AntMaze.
    AntMaze(AntMazeSpec),
    /// Adroit pen.
    Pen(PenSpec),
    /// Franka Kitchen.
    Kitchen(KitchenSpec),
}

impl SimSpec {
    /// The task.
    pub fn task(&self) -> Task {
        match self {
            SimSpec::Locomotion { task, .. } => *task,
            SimSpec::AntMaze(_) => Task::Antmaze,
            SimSpec::Pen(_) => Task::Pen,
            SimSpec::Kitchen(_) => Task::Kitchen,
        }
    }

    /// The observation size of the environment.
    pub fn obs_dim(&self) -> usize {
        match self {
            SimSpec::Kitchen(k) => k.obs_dim(),
            s => s.task().obs_dim(),
        }
    }

    /// One line: `hopper v5, 1000 steps`, or the maze's description.
    pub fn describe(&self) -> String {
        match self {
            SimSpec::Locomotion {
                task,
                version,
                max_episode_steps,
            } => format!("{task} {version}, {max_episode_steps} steps"),
            SimSpec::AntMaze(a) => a.describe(),
            SimSpec::Pen(p) => p.describe(),
            SimSpec::Kitchen(k) => k.describe(),
        }
    }

    /// Checks a dataset's observation size against this environment's
    /// (the kitchen's sizes depend on its flavour and its task list: 60
    /// for D4RL's rules, 59 + 3 per task for gymnasium-robotics'). The one
    /// check `dataset info` and `train` share.
    pub fn check_obs_dim(&self, obs_dim: usize) -> Result<(), String> {
        let want = self.obs_dim();
        if obs_dim == want {
            return Ok(());
        }
        let hint = match self {
            SimSpec::Kitchen(k) if k.flavour == ManipFlavour::GymV1 && obs_dim == 60 => {
                " (a D4RL-layout kitchen file: --flavour d4rl)"
            }
            SimSpec::Kitchen(k) if k.flavour == ManipFlavour::D4rl && obs_dim != 60 => {
                " (Minari's flattened kitchen observations: --flavour gym-v1)"
            }
            _ => "",
        };
        Err(format!(
            "the dataset's observations have {obs_dim} entries, the run's environment ({}) \
             gives {want}{hint}",
            self.describe()
        ))
    }
}

/// The environment ids `dac` simulates, for messages.
pub const SIMULATED_IDS: &str = "Hopper-v4, Hopper-v5, Walker2d-v4, Walker2d-v5, HalfCheetah-v4, \
     HalfCheetah-v5, AntMaze_{UMaze,Medium,Large}[_Diverse_G|_Diverse_GR][Dense]-v4, \
     AdroitHandPen-v1, FrankaKitchen-v1";

/// The message of metadata JSON that does not parse; Python's `json`
/// writes non-finite floats as the bare words `NaN` and `Infinity`, which
/// JSON does not have, so those are named.
fn json_error(shown: &impl std::fmt::Display, text: &str, e: &serde_json::Error) -> String {
    let line = text.lines().nth(e.line().saturating_sub(1)).unwrap_or("");
    let at = line
        .char_indices()
        .nth(e.column().saturating_sub(1))
        .map_or("", |(i, _)| &line[i..]);
    let at = at.trim_start_matches('-');
    match ["NaN", "Infinity"].into_iter().find(|w| at.starts_with(w)) {
        Some(w) => format!(
            "{shown}: line {}: {w} is not JSON (Python's json writes non-finite floats so); \
             write a number, or null where the value may be absent",
            e.line()
        ),
        None => format!("{shown}: not valid JSON ({e})"),
    }
}

impl GymSpec {
    /// Reads an `EnvSpec` value: a JSON string (what Minari writes) or an
    /// object.
    pub fn from_value(v: &Value, what: &str) -> Result<GymSpec, String> {
        let obj = match v {
            Value::String(s) => serde_json::from_str::<Value>(s)
                .map_err(|e| format!("{what} is not valid JSON: {e}"))?,
            Value::Object(_) => v.clone(),
            other => return Err(format!("{what} is {other}, expected an EnvSpec object")),
        };
        let Value::Object(o) = obj else {
            return Err(format!("{what} is not an EnvSpec object"));
        };
        let id = match o.get("id") {
            Some(Value::String(s)) if !s.is_empty() => s.clone(),
            None => return Err(format!("{what} has no environment id")),
            Some(other) => {
                return Err(format!(
                    "{what}'s id is {other}, not an environment id (a string such as \
                     \"Hopper-v5\")"
                ));
            }
        };
        let kwargs = match o.get("kwargs") {
            None | Some(Value::Null) => Map::new(),
            Some(Value::Object(k)) => k.clone(),
            Some(other) => return Err(format!("{what}: kwargs is {other}, expected an object")),
        };
        let max_episode_steps = match o.get("max_episode_steps") {
            None | Some(Value::Null) => None,
            Some(v) => match v.as_u64() {
                Some(n) if n > super::MAX_EPISODE_STEPS as u64 => {
                    return Err(format!(
                        "{what}: max_episode_steps is {n}, more than the {} steps dac simulates \
                         in an episode",
                        super::MAX_EPISODE_STEPS
                    ));
                }
                Some(n) if n >= 1 => Some(n as usize),
                _ => {
                    return Err(format!(
                        "{what}: max_episode_steps is {v}, expected a count"
                    ));
                }
            },
        };
        Ok(GymSpec {
            id,
            kwargs,
            max_episode_steps,
        })
    }

    /// The task `dac` simulates for this spec; `what` names it in errors.
    pub fn sim(&self, what: &str) -> Result<SimSpec, String> {
        let unsimulated = || {
            format!(
                "{what}: dac does not simulate the environment '{}' (it simulates {SIMULATED_IDS})",
                self.id
            )
        };
        let (name, version) = self.id.rsplit_once("-v").ok_or_else(unsimulated)?;
        let loco = match name {
            "Hopper" => Some(Task::Hopper),
            "Walker2d" => Some(Task::Walker2d),
            "HalfCheetah" => Some(Task::Halfcheetah),
            _ => None,
        };
        if let Some(task) = loco {
            let version = match version {
                "4" => EnvVersion::V4,
                "5" => EnvVersion::V5,
                _ => return Err(unsimulated()),
            };
            self.check_locomotion_kwargs(task, version, what)?;
            return Ok(SimSpec::Locomotion {
                task,
                version,
                max_episode_steps: self.max_episode_steps.unwrap_or(1000),
            });
        }
        match (name, version) {
            ("AdroitHandPen", "1") => return self.pen(what),
            ("FrankaKitchen", "1") => return self.kitchen(what),
            _ => {}
        }
        let Some(rest) = name.strip_prefix("AntMaze_") else {
            return Err(unsimulated());
        };
        if version != "4" {
            return Err(unsimulated());
        }
        let (rest, dense_id) = match rest.strip_suffix("Dense") {
            Some(r) => (r, true),
            None => (rest, false),
        };
        let (layout, marks) = match rest.split_once('_') {
            Some((l, m)) => (l, m),
            None => (rest, ""),
        };
        let maze = match layout {
            "UMaze" => Maze::Umaze,
            "Medium" => Maze::Medium,
            "Large" => Maze::Large,
            _ => return Err(unsimulated()),
        };
        let flavour_default = match (maze, marks) {
            (_, "") => Flavour::GymV4 {
                continuing: true,
                reset_target: false,
            },
            (Maze::Medium | Maze::Large, "Diverse_GR") => Flavour::GymV4DiverseGr,
            (Maze::Medium | Maze::Large, "Diverse_G") => Flavour::GymV4 {
                continuing: true,
                reset_target: false,
            },
            _ => return Err(unsimulated()),
        };
        let mut spec = AntMazeSpec::new(maze, flavour_default);
        if marks == "Diverse_G" {
            spec = spec
                .with_map(diverse_g_map(maze))
                .map_err(|e| format!("{what}: {e}"))?;
        }
        let mut continuing = true;
        let mut reset_target = false;
        let mut reward = if dense_id {
            RewardType::Dense
        } else {
            RewardType::Sparse
        };
        for (k, v) in &self.kwargs {
            match k.as_str() {
                "maze_map" => {
                    let map = parse_maze_map(v).map_err(|e| format!("{what}: maze_map: {e}"))?;
                    // A built-in layout is the maze the id names: another
                    // one's contradicts it (presets and time limits follow
                    // the id). A layout of its own runs under the id's.
                    if let Some(other) = Maze::ALL
                        .into_iter()
                        .find(|m| *m != maze && m.gym_map(false) == map.unmarked())
                    {
                        return Err(format!(
                            "{what}: maze_map is the {other} maze's layout but {} names the {maze} \
                             maze",
                            self.id
                        ));
                    }
                    spec = spec.with_map(map).map_err(|e| format!("{what}: {e}"))?;
                }
                "continuing_task" => continuing = bool_kwarg(k, v, what)?,
                "reset_target" => reset_target = bool_kwarg(k, v, what)?,
                "reward_type" => {
                    reward = match v.as_str() {
                        Some("sparse") => RewardType::Sparse,
                        Some("dense") => RewardType::Dense,
                        _ => {
                            return Err(format!(
                                "{what}: reward_type {v} is not simulated (sparse or dense)"
                            ));
                        }
                    }
                }
                "render_mode" => {}
                _ => {
                    return Err(format!(
                        "{what}: the keyword {k}={v} of {} is not simulated by dac \
                         (it simulates maze_map, continuing_task, reset_target, reward_type)",
                        self.id
                    ));
                }
            }
        }
        // gymnasium-robotics redraws reached goals only in continuing tasks.
        let reset_target = reset_target && continuing;
        // The flavour: the Diverse_GR flavour is the continuing task on its
        // map; anything else is the plain gym flavour with its flags.
        let map = spec.map.clone();
        spec.flavour = if continuing
            && !reset_target
            && maze.diverse_gr_cells().is_some()
            && map == maze.gym_map(true)
        {
            Flavour::GymV4DiverseGr
        } else {
            Flavour::GymV4 {
                continuing,
                reset_target,
            }
        };
        spec.map = map;
        spec = spec
            .with_reward(reward)
            .map_err(|e| format!("{what}: {e}"))?;
        if let Some(t) = self.max_episode_steps {
            spec = spec
                .with_max_episode_steps(t)
                .map_err(|e| format!("{what}: {e}"))?;
        }
        Ok(SimSpec::AntMaze(spec))
    }

    /// `AdroitHandPen-v1`: the dense reward (the default) and any time
    /// limit.
    fn pen(&self, what: &str) -> Result<SimSpec, String> {
        for (k, v) in &self.kwargs {
            match (k.as_str(), v.as_str()) {
                ("render_mode" | "width" | "height" | "camera_id" | "camera_name", _) => {}
                ("reward_type", Some(r)) if r.eq_ignore_ascii_case("dense") => {}
                _ => {
                    return Err(format!(
                        "{what}: the keyword {k}={v} of {} is not simulated by dac (it \
                         simulates the dense reward)",
                        self.id
                    ));
                }
            }
        }
        let mut spec = PenSpec::new(ManipFlavour::GymV1);
        if let Some(t) = self.max_episode_steps {
            spec.max_episode_steps = t;
        }
        Ok(SimSpec::Pen(spec))
    }

    /// `FrankaKitchen-v1`: `tasks_to_complete` (default all seven),
    /// `remove_task_when_completed`, `terminate_on_tasks_completed`, the
    /// default noise ratios, any time limit (default 280).
    fn kitchen(&self, what: &str) -> Result<SimSpec, String> {
        let mut spec = KitchenSpec::new(ManipFlavour::GymV1, &KitchenTask::ALL);
        for (k, v) in &self.kwargs {
            match k.as_str() {
                "render_mode" | "width" | "height" | "camera_id" | "camera_name" => {}
                "tasks_to_complete" => {
                    let names = v.as_array().ok_or_else(|| {
                        format!("{what}: tasks_to_complete is {v}, expected a list of task names")
                    })?;
                    let mut tasks = Vec::new();
                    for n in names {
                        let t = n.as_str().and_then(KitchenTask::parse).ok_or_else(|| {
                            format!(
                                "{what}: tasks_to_complete names {n}, not a kitchen task (one of {})",
                                KitchenTask::ALL.map(|t| t.name()).join(", ")
                            )
                        })?;
                        // gymnasium-robotics keeps the tasks as a set: a
                        // task named twice is one task.
                        if !tasks.contains(&t) {
                            tasks.push(t);
                        }
                    }
                    if tasks.is_empty() {
                        return Err(format!("{what}: tasks_to_complete is empty"));
                    }
                    spec.tasks = tasks;
                }
                "remove_task_when_completed" => spec.remove_completed = bool_kwarg(k, v, what)?,
                "terminate_on_tasks_completed" => {
                    spec.terminate_on_completion = bool_kwarg(k, v, what)?
                }
                "object_noise_ratio" | "robot_noise_ratio"
                    if v.as_f64()
                        == Some(if k == "object_noise_ratio" {
                            0.0005
                        } else {
                            0.01
                        }) => {}
                _ => {
                    return Err(format!(
                        "{what}: the keyword {k}={v} of {} is not simulated by dac (it simulates \
                         tasks_to_complete, remove_task_when_completed, \
                         terminate_on_tasks_completed and the default noise)",
                        self.id
                    ));
                }
            }
        }
        if let Some(t) = self.max_episode_steps {
            spec.max_episode_steps = t;
        }
        Ok(SimSpec::Kitchen(spec))
    }

    /// Locomotion kwargs: `render_mode`, and the defaults `dac` simulates
    /// (any other value is refused).
    fn check_locomotion_kwargs(
        &self,
        task: Task,
        version: EnvVersion,
        what: &str,
    ) -> Result<(), String> {
        let health = matches!(task, Task::Hopper | Task::Walker2d);
        let (ctrl, noise, frame_skip) = match task {
            Task::Halfcheetah => (0.1, 0.1, 5.0),
            _ => (1e-3, 5e-3, 4.0),
        };
        for (k, v) in &self.kwargs {
            let default = match k.as_str() {
                "render_mode"
                | "width"
                | "height"
                | "camera_id"
                | "camera_name"
                | "default_camera_config" => continue,
                "forward_reward_weight" => Value::from(1.0),
                "ctrl_cost_weight" => Value::from(ctrl),
                "reset_noise_scale" => Value::from(noise),
                "frame_skip" => Value::from(frame_skip),
                "exclude_current_positions_from_observation" => Value::Bool(true),
                "terminate_when_unhealthy" if health => Value::Bool(true),
                "healthy_reward" if health => Value::from(1.0),
                "xml_file" => Value::from(match (task, version) {
                    (Task::Hopper, _) => "hopper.xml",
                    (Task::Walker2d, EnvVersion::V4) => "walker2d.xml",
                    (Task::Walker2d, EnvVersion::V5) => "walker2d_v5.xml",
                    _ => "half_cheetah.xml",
                }),
                _ => Value::Null,
            };
            let same = match (v, &default) {
                (Value::Number(a), Value::Number(b)) => a.as_f64() == b.as_f64(),
                (a, b) => !b.is_null() && a == b,
            };
            if !same {
                return Err(format!(
                    "{what}: the keyword {k}={v} of {} is not simulated by dac (it simulates the \
                     environment's defaults)",
                    self.id
                ));
            }
        }
        Ok(())
    }
}

fn bool_kwarg(k: &str, v: &Value, what: &str) -> Result<bool, String> {
    v.as_bool()
        .ok_or_else(|| format!("{what}: {k} is {v}, expected true or false"))
}

/// gymnasium-robotics' `*_Diverse_G` maps: D4RL's start cell `R` and the
/// `Diverse_GR` map's other marked cells as goals.
fn diverse_g_map(maze: Maze) -> MazeMap {
    let gr = maze.gym_map(true);
    let (rows, cols) = gr.shape();
    let start = maze.start_cell();
    let cells = (0..rows)
        .map(|i| {
            (0..cols)
                .map(|j| match gr.cell(i, j) {
                    Cell::Combined if (i, j) == start => Cell::Reset,
                    Cell::Combined => Cell::Goal,
                    c => c,
                })
                .collect()
        })
        .collect();
    MazeMap::new(cells).expect("a valid map")
}

/// Minari's `maze_map`: rows of `1` (wall), `0` (free), `"r"`, `"g"`,
/// `"c"` (also spelled `"reset"`, `"goal"`, `"combined"`).
pub fn parse_maze_map(v: &Value) -> Result<MazeMap, String> {
    let rows = v
        .as_array()
        .ok_or_else(|| format!("{v} is not a list of rows"))?;
    let cells = rows
        .iter()
        .enumerate()
        .map(|(i, r)| {
            let r = r
                .as_array()
                .ok_or_else(|| format!("row {i} is not a list"))?;
            r.iter()
                .map(|c| match c {
                    Value::Number(n) if n.as_f64() == Some(1.0) => Ok(Cell::Wall),
                    Value::Number(n) if n.as_f64() == Some(0.0) => Ok(Cell::Free),
                    Value::String(s) => match s.as_str() {
                        "r" | "reset" => Ok(Cell::Reset),
                        "g" | "goal" => Ok(Cell::Goal),
                        "c" | "combined" => Ok(Cell::Combined),
                        _ => Err(format!(
                            "row {i} has the cell {c} (cells are 0, 1, r, g, c)"
                        )),
                    },
                    _ => Err(format!(
                        "row {i} has the cell {c} (cells are 0, 1, r, g, c)"
                    )),
                })
                .collect::<Result<Vec<Cell>, String>>()
        })
        .collect::<Result<Vec<_>, String>>()?;
    MazeMap::new(cells)
}

/// A value of an HDF5 attribute, as older Minari versions stored the
/// metadata.
#[derive(Clone, Debug, PartialEq)]
pub enum AttrValue {
    /// A string attribute.
    Text(String),
    /// A number.
    Number(f64),
}

impl MinariMetadata {
    /// `data/metadata.json` of the dataset at `path` (the dataset folder,
    /// its `data` folder or `main_data.hdf5`), if there is one.
    pub fn json_path(path: &Path) -> Option<PathBuf> {
        let candidates = if path.is_dir() {
            vec![
                path.join("data").join("metadata.json"),
                path.join("metadata.json"),
            ]
        } else if path.file_name().is_some_and(|n| n == "main_data.hdf5") {
            vec![path.with_file_name("metadata.json")]
        } else {
            Vec::new()
        };
        candidates.into_iter().find(|p| p.exists())
    }

    /// Reads `metadata.json` at `file`.
    pub fn read_json(file: &Path) -> Result<MinariMetadata, String> {
        let shown = file.display();
        let text =
            std::fs::read_to_string(file).map_err(|e| format!("{shown}: cannot read: {e}"))?;
        // A byte-order mark (some editors write one) is not JSON's.
        let text = text.strip_prefix('\u{feff}').unwrap_or(&text);
        let v: Value = serde_json::from_str(text).map_err(|e| json_error(&shown, text, &e))?;
        let Value::Object(o) = v else {
            return Err(format!("{shown}: not a JSON object"));
        };
        MinariMetadata::from_object(file, &o)
    }

    /// The metadata from the attributes of an HDF5 file (older Minari).
    /// `None` when none of the keys is there.
    pub fn from_attrs(
        file: &Path,
        attrs: &[(String, AttrValue)],
    ) -> Result<Option<MinariMetadata>, String> {
        let mut o = Map::new();
        for (k, v) in attrs {
            let v = match v {
                AttrValue::Text(s) => Value::String(s.clone()),
                AttrValue::Number(x) => Value::from(*x),
            };
            o.insert(k.clone(), v);
        }
        if !["dataset_id", "env_spec", "eval_env_spec"]
            .iter()
            .any(|k| o.contains_key(*k))
        {
            return Ok(None);
        }
        MinariMetadata::from_object(file, &o).map(Some)
    }

    fn from_object(file: &Path, o: &Map<String, Value>) -> Result<MinariMetadata, String> {
        let shown = file.display().to_string();
        let spec = |key: &str| -> Result<Option<GymSpec>, String> {
            match o.get(key) {
                None | Some(Value::Null) => Ok(None),
                Some(v) => GymSpec::from_value(v, &format!("{shown}: {key}")).map(Some),
            }
        };
        let score = |key: &str| -> Result<Option<f64>, String> {
            match o.get(key) {
                None | Some(Value::Null) => Ok(None),
                Some(v) => match v.as_f64() {
                    Some(x) if x.is_finite() => Ok(Some(x)),
                    _ => Err(format!("{shown}: {key} is {v}, expected a finite number")),
                },
            }
        };
        let dataset_id = match o.get("dataset_id") {
            None | Some(Value::Null) => None,
            Some(Value::String(s)) => Some(s.clone()),
            Some(v) => return Err(format!("{shown}: dataset_id is {v}, expected a string")),
        };
        let m = MinariMetadata {
            source: file.to_path_buf(),
            dataset_id,
            env_spec: spec("env_spec")?,
            eval_env_spec: spec("eval_env_spec")?,
            ref_min_score: score("ref_min_score")?,
            ref_max_score: score("ref_max_score")?,
        };
        if let (Some(lo), Some(hi)) = (m.ref_min_score, m.ref_max_score) {
            if lo == hi {
                return Err(format!(
                    "{shown}: ref_min_score and ref_max_score are both {lo}: no score can be \
                     normalised"
                ));
            }
            if lo > hi {
                return Err(format!(
                    "{shown}: ref_min_score {lo} is above ref_max_score {hi}: the random \
                     policy's return must be the lower one"
                ));
            }
            if !(hi - lo).is_finite() {
                return Err(format!(
                    "{shown}: ref_min_score {lo} and ref_max_score {hi} are too far apart to \
                     normalise a score (their difference is not a finite number)"
                ));
            }
        }
        Ok(m)
    }
}
