//! The settings of a run and how they are resolved: `config.toml`'s
//! [`RunConfig`] (its `[run]` table [`RunSettings`] and `[dac]`), the typed
//! options of `dac train` ([`TrainArgs`]), and what a new run or a
//! `--resume` makes of them (the task and environment from the dataset,
//! docs/ALGORITHM.md section 11; the preset; the protocol of section 7).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};

use super::protocol::{Protocol, ProtocolArgs, Spelling};
use super::sim::{check_obs_dim, resolve_antmaze_run, resolve_manip, resolve_version};
use crate::dac::DacConfig;
use crate::data::{self, RewardShaping, Transitions, ViewOptions};
use crate::env::{Env, make_sim_envs};
use crate::task::Task;
use crate::task::manipulation::{KitchenSpec, PenSpec};
use crate::task::{
    AntMazeSpec, DatasetIdentity, EnvVersion, PRESETS, RefScores, Scoring, SimSpec, preset_key,
};

/// The run settings of `config.toml`'s `[run]` table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunSettings {
    /// The dataset file.
    pub dataset: PathBuf,
    /// The task (hopper, walker2d, halfcheetah, antmaze).
    pub env: Task,
    /// The maze and flavour of an antmaze run (with the map, time limit
    /// and reward when a dataset's metadata gives other ones).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub antmaze: Option<AntMazeSpec>,
    /// The pen's flavour and time limit.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pen: Option<PenSpec>,
    /// The kitchen's flavour, tasks and time limit.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kitchen: Option<KitchenSpec>,
    /// Gymnasium's version of a locomotion task (absent: v4, as in runs
    /// made before v5 was simulated).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub env_version: Option<EnvVersion>,
    /// A locomotion time limit other than 1000 steps (from the metadata).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_episode_steps: Option<usize>,
    /// Minari's reference returns for the normalised score (absent:
    /// D4RL's, or the success rate for antmaze).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ref_scores: Option<RefScores>,
    /// The identity of the data trained on ([`Transitions::fingerprint`]:
    /// its size and a hash of its arrays); `--resume` refuses other data.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dataset_fingerprint: Option<String>,
    /// Every dataset the run has trained on, each from the step it started
    /// at, once the data changed (`--allow-other-dataset`) or moved
    /// (`--resume --dataset NEW` with the same fingerprint); empty while
    /// the run has only ever trained on `dataset`. `dataset` and
    /// `dataset_fingerprint` are the newest entry.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub dataset_history: Vec<DatasetUse>,
    /// The preset used, or `default` for the spec's defaults.
    pub preset: String,
    /// Steps, evaluation and logging cadence, seed, fine-tuning (the
    /// `[run]` keys `steps` ... `buffer_size`).
    #[serde(flatten)]
    pub protocol: Protocol,
    /// Reward shaping of the dataset view.
    pub reward_shaping: RewardShaping,
    /// Every change of the run's length by `--resume --steps N`, oldest
    /// first (empty: the length it was started with).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub length_history: Vec<LengthChange>,
}

/// A change of a run's length (and cosine horizon) by `dac train --resume
/// --steps N`, in `config.toml`'s `[[run.length_history]]`.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct LengthChange {
    /// The step the run continued from.
    pub at_step: u64,
    /// Its length before.
    pub from_steps: u64,
    /// Its length after.
    pub to_steps: u64,
}

/// One dataset a run trained on, in `config.toml`'s
/// `[[run.dataset_history]]` and `summary.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DatasetUse {
    /// The step from which the run trained on it.
    pub from_step: u64,
    /// The file.
    pub path: PathBuf,
    /// Its [`Transitions::fingerprint`].
    pub fingerprint: String,
}

impl RunSettings {
    /// Makes `path` (of fingerprint `fingerprint`) the run's dataset from
    /// step `step` on, in the history (which first gets the dataset the
    /// run started with, from step 0). Nothing changes if it already is.
    pub fn use_dataset(&mut self, step: u64, path: &Path, fingerprint: &str) {
        if self.dataset == path
            && self
                .dataset_fingerprint
                .as_deref()
                .is_none_or(|f| f == fingerprint)
        {
            return;
        }
        if self.dataset_history.is_empty() {
            self.dataset_history.push(DatasetUse {
                from_step: 0,
                path: self.dataset.clone(),
                fingerprint: self.dataset_fingerprint.clone().unwrap_or_default(),
            });
        }
        self.dataset_history.push(DatasetUse {
            from_step: step,
            path: path.to_path_buf(),
            fingerprint: fingerprint.to_string(),
        });
        self.dataset = path.to_path_buf();
        self.dataset_fingerprint = Some(fingerprint.to_string());
    }
}

/// The keys of `config.toml`'s `[run]` table other than the protocol's
/// ([`super::protocol::KEYS`], which come after `preset`). [`RunSettings`]
/// flattens its [`Protocol`], which serde's `deny_unknown_fields` does not
/// support, so [`read_config`] checks the keys against [`run_keys`] (a
/// unit test keeps the list equal to the fields).
const OWN_RUN_KEYS: [&str; 13] = [
    "dataset",
    "env",
    "antmaze",
    "pen",
    "kitchen",
    "env_version",
    "max_episode_steps",
    "ref_scores",
    "dataset_fingerprint",
    "dataset_history",
    "preset",
    "reward_shaping",
    "length_history",
];

/// Every key of `config.toml`'s `[run]` table.
pub fn run_keys() -> Vec<&'static str> {
    let protocol = super::protocol::KEYS.iter().map(|k| k.name);
    let (before, after) = OWN_RUN_KEYS.split_at(11);
    before
        .iter()
        .copied()
        .chain(protocol)
        .chain(after.iter().copied())
        .collect()
}

impl RunSettings {
    /// The environment the run evaluates (and fine-tunes) in.
    pub fn sim(&self) -> Result<SimSpec> {
        match (self.env, &self.antmaze) {
            (Task::Antmaze, Some(spec)) => Ok(SimSpec::AntMaze(spec.clone())),
            (Task::Antmaze, None) => {
                bail!("an antmaze run needs its maze and flavour (config.toml [run.antmaze])")
            }
            (t @ (Task::Hopper | Task::Walker2d | Task::Halfcheetah), _) => {
                Ok(SimSpec::Locomotion {
                    task: t,
                    version: self.env_version.unwrap_or_default(),
                    max_episode_steps: self.max_episode_steps.unwrap_or(1000),
                })
            }
            (Task::Pen, _) => Ok(SimSpec::Pen(
                self.pen.unwrap_or(PenSpec::new(Default::default())),
            )),
            (Task::Kitchen, _) => match &self.kitchen {
                Some(k) => Ok(SimSpec::Kitchen(k.clone())),
                None => {
                    bail!("a kitchen run needs its tasks and flavour (config.toml [run.kitchen])")
                }
            },
            (Task::Custom, _) => bail!(
                "the run's task is custom: dac has no simulator for it (evaluate it from Python \
                 with its own environment)"
            ),
            (t, _) => bail!("{t} is not a task dac train runs"),
        }
    }

    /// How the run's episodes are scored.
    pub fn scoring(&self) -> Scoring {
        Scoring::with_refs(self.env, self.ref_scores)
    }

    /// Whether the figure in eval.csv is a success rate in percent rather
    /// than a normalised return (antmaze without Minari references).
    pub fn scores_success(&self) -> bool {
        self.scoring() == Scoring::Success
    }
}

/// `config.toml`: the effective settings of a run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// How the run goes.
    pub run: RunSettings,
    /// The learner's settings.
    pub dac: DacConfig,
}

/// Options of `dac train` as typed; `None` means "not given". The binary
/// derives its flags from this type.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct TrainArgs {
    /// The dataset (a D4RL-layout HDF5 file, e.g. hopper-medium-replay-v2.hdf5).
    #[arg(long)]
    pub dataset: Option<PathBuf>,
    /// The task: hopper, walker2d, halfcheetah, antmaze, pen or kitchen
    /// [default: from the dataset's Minari metadata, else its file name].
    #[arg(long)]
    pub env: Option<String>,
    /// Reward shaping of the dataset view: iql_locomotion (the task's rule,
    /// the default), antmaze_minus_one, antmaze_scaled, antmaze_minus_quarter,
    /// antmaze_x100 or none.
    #[arg(long)]
    pub reward_shaping: Option<RewardShaping>,
    /// With --resume: go on although the dataset is not the one the run
    /// trained on (its fingerprint differs).
    #[arg(long)]
    pub allow_other_dataset: bool,
    /// Gymnasium's version of a locomotion task: v4 or v5 [default: from the
    /// metadata, else v5 for Minari `mujoco/` folders, else v4].
    #[arg(long)]
    pub env_version: Option<String>,
    /// The maze of an antmaze run: umaze, medium or large [default: from the file name].
    #[arg(long)]
    pub maze: Option<String>,
    /// The AntMaze version evaluated in: d4rl-v0, d4rl-v2, gym-v4,
    /// gym-v4-reset-target, gym-v4-episodic, gym-v4-diverse-gr [default: from the file name, else d4rl-v0].
    #[arg(long)]
    pub antmaze_flavour: Option<String>,
    /// The rules of a pen or kitchen run: d4rl or gym-v1 [default: from the
    /// metadata, else gym-v1 for Minari `D4RL/pen/` and `D4RL/kitchen/`
    /// folders, else d4rl].
    #[arg(long)]
    pub flavour: Option<String>,
    /// A preset of docs/ALGORITHM.md section 7 (default: inferred from the file name).
    #[arg(long)]
    pub preset: Option<String>,
    /// A TOML file of DacConfig keys overriding the preset (e.g. `hidden = 32`).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Steps, evaluation cadence, seed and fine-tuning.
    #[command(flatten)]
    pub protocol: ProtocolArgs,
    #[command(flatten)]
    pub threads: crate::runtime::ThreadArgs,
    /// Output directory [default: runs/<dataset>-s<seed>].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Continue the run in --out from its newest checkpoint.
    #[arg(long)]
    pub resume: bool,
    /// Write no TensorBoard event file (`events.out.tfevents.*`) beside
    /// the CSV logs.
    #[arg(long)]
    pub no_tensorboard: bool,
    /// Stop once this many steps are done, as if killed (for tests).
    #[arg(long, hide = true)]
    pub halt_at: Option<u64>,
    /// Show the progress bar (on a terminal; the binary sets it).
    #[arg(skip)]
    pub progress: bool,
    /// [`DacConfig`] keys applied after `--config` (the Python keywords).
    #[arg(skip)]
    pub overrides: Option<toml::Table>,
    /// Called after every evaluation, once its checkpoint is on disk, with
    /// the step (the Python API's callbacks and generator); an error stops
    /// the run with it.
    #[arg(skip)]
    pub on_eval: Option<EvalHook>,
    /// Print nothing (the Python API reads the files instead).
    #[arg(skip)]
    pub quiet: bool,
    /// Set from another thread to stop the run before its next step
    /// ([`super::run::Trained::Cancelled`]; the Python API's Ctrl-C).
    #[arg(skip)]
    pub cancel: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>,
    /// The run's environments in place of dac's simulators (the Python
    /// API's Gymnasium environments); needed for `--env custom`.
    #[arg(skip)]
    pub envs: Option<EnvMaker>,
}

/// See [`TrainArgs::on_eval`].
#[derive(Clone)]
pub struct EvalHook(pub std::sync::Arc<dyn Fn(u64) -> Result<()> + Send + Sync>);

impl std::fmt::Debug for EvalHook {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("EvalHook(..)")
    }
}

/// Makes `n` environments for a run (its evaluation's `eval_episodes`, or
/// the one of fine-tuning) given the goal seed, in place of
/// [`make_run_envs`].
#[derive(Clone)]
pub struct EnvMaker(pub std::sync::Arc<MakeEnvs>);

/// `(n, goal_seed) -> n environments`.
pub type MakeEnvs = dyn Fn(usize, u64) -> Result<Vec<Box<dyn Env>>> + Send + Sync;

impl std::fmt::Debug for EnvMaker {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("EnvMaker(..)")
    }
}

/// `n` environments of a run: the caller's ([`TrainArgs::envs`]) when it
/// gave some, else dac's simulators ([`make_run_envs`]).
pub fn run_envs(
    args: &TrainArgs,
    run: &RunSettings,
    n: usize,
    goal_seed: u64,
) -> Result<Vec<Box<dyn Env>>> {
    match &args.envs {
        Some(m) => {
            let envs = (m.0)(n, goal_seed)?;
            if envs.len() < n {
                bail!("the environments given are {} for {n} episodes", envs.len());
            }
            Ok(envs)
        }
        None => make_run_envs(run, n, goal_seed),
    }
}

/// The final score averages this many last evaluations.
pub const FINAL_EVALS: usize = 5;

/// Parses `--env`: the three locomotion tasks, antmaze, pen and kitchen.
pub fn parse_env(name: &str) -> Result<Task> {
    match Task::parse(name) {
        Some(t @ (Task::Hopper | Task::Walker2d | Task::Halfcheetah | Task::Antmaze))
        | Some(t @ (Task::Pen | Task::Kitchen)) => Ok(t),
        _ => bail!("unknown --env '{name}' (choose {ENV_NAMES})"),
    }
}

/// The tasks `dac train` runs, for messages.
const ENV_NAMES: &str = "hopper, walker2d, halfcheetah, antmaze, pen or kitchen";

/// The task a run's `env` names: [`parse_env`]'s, or `custom` (a task dac
/// does not simulate, run only with [`TrainArgs::envs`]).
pub(super) fn given_task(name: &str) -> Result<Task> {
    if name == "custom" {
        Ok(Task::Custom)
    } else {
        parse_env(name)
    }
}

/// `n` evaluation (or fine-tuning) environments of a run; an antmaze v0
/// goal is drawn from `goal_seed`.
pub fn make_run_envs(run: &RunSettings, n: usize, goal_seed: u64) -> Result<Vec<Box<dyn Env>>> {
    make_sim_envs(&run.sim()?, n, goal_seed)
}

/// Applies the keys of the TOML file `path` on top of `base`.
pub fn apply_overrides(base: &DacConfig, path: &Path) -> Result<DacConfig> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let over: toml::Table =
        toml::from_str(&text).with_context(|| format!("{}: not valid TOML", path.display()))?;
    base.with_overrides(&over)
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
}

/// The task of a new run: `--env`, checked against the metadata or the
/// file name, else what they say.
pub(crate) fn resolve_task(
    dataset: &Path,
    id: &DatasetIdentity,
    env: Option<&str>,
) -> Result<Task> {
    let given = env.map(parse_env).transpose()?;
    match (given, id.task) {
        (Some(g), Some(t)) if g != t => {
            if id.from_metadata {
                bail!(
                    "--env {g} contradicts the metadata ({}): its environment{} is {t}",
                    id.source,
                    id.env_id
                        .as_ref()
                        .map_or(String::new(), |i| format!(" {i}"))
                )
            }
            bail!(
                "{}: the file name says a {t} dataset but --env is {g}",
                dataset.display()
            )
        }
        (Some(g), _) => Ok(g),
        (None, Some(t)) => parse_env(t.name()),
        (None, None) => bail!(
            "{}: neither Minari metadata nor the file name says the task: pass --env \
             hopper|walker2d|halfcheetah|antmaze|pen|kitchen",
            dataset.display()
        ),
    }
}

/// The preset of a new run (`--preset`, checked against the task, else the
/// dataset's, else `default`) and its settings with `--config` applied.
fn resolve_learner(
    args: &TrainArgs,
    env: Task,
    from_data: Option<&str>,
) -> Result<(String, DacConfig)> {
    let preset = match &args.preset {
        Some(p) => {
            let k = preset_key(p).with_context(|| {
                format!(
                    "unknown --preset '{p}' (choose one of {})",
                    PRESETS.join(", ")
                )
            })?;
            if !k.starts_with(env.name()) {
                bail!("--preset {k} is for another task than --env {env}");
            }
            k.to_string()
        }
        None => from_data.map_or_else(|| "default".to_string(), |k| k.to_string()),
    };
    let mut dac = if preset == "default" {
        DacConfig::default()
    } else {
        DacConfig::preset(&preset).expect("a known preset")
    };
    if let Some(c) = &args.config {
        dac = apply_overrides(&dac, c)?;
    }
    if let Some(over) = &args.overrides {
        dac = dac
            .with_overrides(over)
            .map_err(|e| anyhow::anyhow!("{e}"))?;
    }
    Ok((preset, dac))
}

/// Resolves the settings of a new run from the typed options: what the
/// dataset is (section 11), the task, the maze or the version, the preset
/// and its settings, the protocol.
pub fn resolve_new(args: &TrainArgs) -> Result<RunConfig> {
    let dataset = args.dataset.clone().context("--dataset FILE is required")?;
    let id = data::identify(&dataset)?;
    let env = match args.env.as_deref().map(given_task).transpose()? {
        Some(Task::Custom) if args.envs.is_none() => {
            bail!("--env custom needs environments of its own (the Python API's eval_env)")
        }
        Some(Task::Custom) => Task::Custom,
        _ => resolve_task(&dataset, &id, args.env.as_deref())?,
    };
    let antmaze = resolve_antmaze_run(
        &dataset,
        &id,
        env,
        args.maze.as_deref(),
        args.antmaze_flavour.as_deref(),
        args.preset.as_deref(),
    )?;
    let (pen, kitchen) = resolve_manip(
        &dataset,
        &id,
        env,
        args.flavour.as_deref(),
        args.preset.as_deref(),
    )?;
    let (env_version, max_episode_steps) = resolve_version(
        &id,
        antmaze.is_some() || pen.is_some() || kitchen.is_some(),
        args.env_version.as_deref(),
    )?;
    let (preset, mut dac) = resolve_learner(args, env, id.preset)?;
    let protocol = args.protocol.resolve(Spelling::Flag)?;
    protocol.check_batch(dac.batch_size, Spelling::Flag)?;
    dac.total_steps = protocol.steps;
    dac.validate().map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok(RunConfig {
        run: RunSettings {
            dataset,
            env,
            antmaze,
            pen,
            kitchen,
            env_version,
            max_episode_steps,
            ref_scores: id.ref_scores,
            dataset_fingerprint: None,
            dataset_history: Vec::new(),
            preset,
            protocol,
            reward_shaping: args
                .reward_shaping
                .unwrap_or(RewardShaping::default_for(env)),
            length_history: Vec::new(),
        },
        dac,
    })
}

/// The output directory of the typed options.
pub fn out_dir(args: &TrainArgs) -> Result<PathBuf> {
    if let Some(o) = &args.out {
        return Ok(o.clone());
    }
    let d = args
        .dataset
        .as_ref()
        .context("--out DIR (or --dataset) is required")?;
    let stem = preset_key(&d.to_string_lossy())
        .map(str::to_string)
        .unwrap_or_else(|| {
            d.file_stem()
                .map_or("run".into(), |s| s.to_string_lossy().into_owned())
        });
    Ok(PathBuf::from("runs").join(format!("{stem}-s{}", args.protocol.seed.unwrap_or(0))))
}

/// The last line of a `config.toml` `dac` writes: a TOML comment with the
/// [`crate::checksum`] of everything above it.
pub(crate) const CONFIG_CHECKSUM: &str = "# dac checksum ";

/// `config.toml`'s text: the settings, then their checksum line.
pub fn config_text(cfg: &RunConfig) -> Result<String> {
    let mut text = toml::to_string(cfg).context("writing the settings as TOML")?;
    let sum = crate::checksum::hex(text.as_bytes());
    text.push_str(&format!(
        "{CONFIG_CHECKSUM}{sum} (of the lines above; do not edit)\n"
    ));
    Ok(text)
}

/// Reads a run's `config.toml`, verifying its checksum line when it has
/// one (every file `dac` 0.1 wrote since the checksums: a hand edit is an
/// error, not a different run).
pub fn read_config(run: &Path) -> Result<RunConfig> {
    let p = run.join("config.toml");
    let text = std::fs::read_to_string(&p).with_context(|| {
        format!(
            "{}: no config.toml here, so this is not a dac run directory",
            run.display()
        )
    })?;
    let body = text.trim_end_matches('\n');
    let mut checked = false;
    if let Some(at) = body.rfind('\n').map(|i| i + 1).or(Some(0))
        && let Some(rest) = body[at..].strip_prefix(CONFIG_CHECKSUM)
    {
        let want = rest.split_whitespace().next().unwrap_or("");
        if crate::checksum::hex(&text.as_bytes()[..at]) != want {
            bail!(
                "{}: the settings do not match their checksum: the file was edited or damaged \
                 (a run's settings cannot change; start a new run with --out elsewhere)",
                p.display()
            );
        }
        checked = true;
    }
    let table: toml::Table =
        toml::from_str(&text).map_err(|e| anyhow::anyhow!("{}: {}", p.display(), e.message()))?;
    // The checksum line and `dataset_fingerprint` came in the same
    // version: a file with the fingerprint and no checksum had its line
    // deleted, which would make a hand edit trusted again.
    if !checked
        && let Some(toml::Value::Table(run)) = table.get("run")
        && run.contains_key("dataset_fingerprint")
    {
        bail!(
            "{}: its checksum line is missing, though the dac that wrote it (it records \
             dataset_fingerprint) always writes one: the file was edited (a run's settings cannot \
             change; start a new run with --out elsewhere)",
            p.display()
        );
    }
    if let Some(toml::Value::Table(run)) = table.get("run")
        && let Some(k) = run.keys().find(|k| !run_keys().contains(&k.as_str()))
    {
        bail!(
            "{}: unknown key `{k}` in [run]; the keys are {}",
            p.display(),
            run_keys().join(", ")
        );
    }
    toml::Value::Table(table)
        .try_into()
        .map_err(|e: toml::de::Error| anyhow::anyhow!("{}: {}", p.display(), e.message()))
}

/// Loads the dataset's Q-learning view, checked against the task.
pub fn load_data(run: &RunSettings) -> Result<Transitions> {
    let opts = ViewOptions {
        shaping: run.reward_shaping,
        clip_actions: true,
    };
    let t = data::load_transitions(&run.dataset, &opts, Some(run.env))?;
    if matches!(run.env, Task::Pen | Task::Kitchen) {
        check_obs_dim(&run.sim()?, t.obs_dim, &run.dataset)?;
    }
    Ok(t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::task::{Flavour, Maze};

    #[test]
    fn run_keys_are_the_fields() {
        let run = RunSettings {
            dataset: "d.hdf5".into(),
            env: Task::Antmaze,
            antmaze: Some(AntMazeSpec::new(Maze::Umaze, Flavour::D4rlV0)),
            pen: Some(PenSpec::new(Default::default())),
            kitchen: Some(KitchenSpec::new(
                Default::default(),
                &crate::task::manipulation::KITCHEN_MIXED_TASKS,
            )),
            env_version: Some(EnvVersion::V5),
            max_episode_steps: Some(500),
            ref_scores: Some(RefScores { min: 0.0, max: 1.0 }),
            dataset_fingerprint: Some("f".into()),
            dataset_history: vec![DatasetUse {
                from_step: 0,
                path: "d.hdf5".into(),
                fingerprint: "f".into(),
            }],
            preset: "default".into(),
            protocol: Protocol {
                finetune_at: Some(3),
                ..Protocol::default()
            },
            reward_shaping: RewardShaping::None,
            length_history: vec![LengthChange {
                at_step: 7,
                from_steps: 9,
                to_steps: 20,
            }],
        };
        let t = toml::Table::try_from(&run).unwrap();
        let mut have: Vec<&str> = t.keys().map(String::as_str).collect();
        let mut want = run_keys();
        have.sort_unstable();
        want.sort_unstable();
        assert_eq!(have, want);
        let back: RunSettings = toml::Value::Table(t).try_into().unwrap();
        assert_eq!(back, run);
    }
}
