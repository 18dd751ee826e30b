//! `dac train` and `dac eval`: the protocol of docs/ALGORITHM.md section 7 on one
//! dataset, with its files (see [`crate::train`]).

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::progress;
use crate::runlock::{self, RunLock};
use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};

use super::checkpoint::{self, EvalRow, LoopState};
use super::eval::{EvalStats, eval_seeds, evaluate_scored};
use super::online::{DEFAULT_BUFFER_SIZE, Online, OnlineEpisode};
use crate::atomic::write_atomic;
use crate::dac::{Agent, Batch, DacConfig, StepStats};
use crate::data::{self, Batcher, RewardShaping, Sampling, Transitions, ViewOptions};
use crate::env::{Env, Task, make_sim_envs};
use crate::plot::{CurvesFigure, Panel, Series, curves_figure};
use crate::runtime::thread_pool;
use crate::task::{
    AntMazeSpec, DatasetIdentity, EnvVersion, Flavour, Maze, PRESETS, RefScores, Scoring, SimSpec,
    preset_key,
};

/// Mixed into the run seed to seed the batch sampler.
const BATCHER_SALT: u64 = 0xba7c_4e55;

/// The run settings of `config.toml`'s `[run]` table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSettings {
    /// The dataset file.
    pub dataset: PathBuf,
    /// The task (hopper, walker2d, halfcheetah, antmaze).
    pub env: Task,
    /// The maze and flavour of an antmaze run (with the map, time limit
    /// and reward when a dataset's metadata gives other ones).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub antmaze: Option<AntMazeSpec>,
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
    /// The preset used, or `default` for the spec's defaults.
    pub preset: String,
    /// Training steps.
    pub steps: u64,
    /// Evaluate (and checkpoint) every this many steps.
    pub eval_every: u64,
    /// Episodes per evaluation.
    pub eval_episodes: usize,
    /// Write a `metrics.csv` row every this many steps.
    pub log_every: u64,
    /// The run seed.
    pub seed: u64,
    /// Reward shaping of the dataset view.
    pub reward_shaping: RewardShaping,
    /// Online fine-tuning from this update on (`--finetune-at`); none =
    /// offline only (docs/ALGORITHM.md section 9).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub finetune_at: Option<u64>,
    /// Capacity of the fine-tuning buffer (`--buffer-size`).
    #[serde(default = "default_buffer_size")]
    pub buffer_size: usize,
}

fn default_buffer_size() -> usize {
    DEFAULT_BUFFER_SIZE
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

/// `summary.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Mean normalised score of the last 5 evaluations (fewer if fewer).
    pub final_score: f64,
    /// Best normalised score of any evaluation.
    pub best_score: f64,
    /// Training steps done.
    pub steps: u64,
    /// Wall time of the whole run (over resumes), seconds.
    pub wall_s: f64,
    /// steps / wall_s.
    pub updates_per_s: f64,
    /// Number of evaluations.
    pub evaluations: usize,
    /// The task.
    pub env: Task,
    /// The preset used.
    pub preset: String,
    /// The online phase, for runs with `--finetune-at`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub online: Option<OnlineSummary>,
}

/// The online phase's figures in `summary.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OnlineSummary {
    /// The update online fine-tuning started at.
    pub finetune_at: u64,
    /// Environment steps taken (one per online update).
    pub env_steps: u64,
    /// Online episodes finished.
    pub episodes: usize,
    /// Mean raw return of the last 10 finished episodes (NaN-free: absent
    /// when none finished).
    pub last10_return: Option<f64>,
    /// Mean normalised score of the last 10 finished episodes.
    pub last10_score: Option<f64>,
    /// Online iterations (environment step + update) per second,
    /// evaluations excluded.
    pub online_steps_per_s: f64,
    /// Offline iterations (batch + update) per second in the same run,
    /// evaluations excluded (absent with `--finetune-at 0`).
    pub offline_updates_per_s: Option<f64>,
}

/// Options of `dac train` as typed; `None` means "not given".
#[derive(Clone, Debug, Default)]
pub struct TrainArgs {
    /// `--dataset`.
    pub dataset: Option<PathBuf>,
    /// `--env`.
    pub env: Option<String>,
    /// `--preset`.
    pub preset: Option<String>,
    /// `--config`: a TOML file of [`DacConfig`] keys overriding the preset.
    pub config: Option<PathBuf>,
    /// `--steps` (default 2,000,000).
    pub steps: Option<u64>,
    /// `--eval-every` (default 10,000).
    pub eval_every: Option<u64>,
    /// `--eval-episodes` (default 10).
    pub eval_episodes: Option<usize>,
    /// `--log-every` (default 1,000).
    pub log_every: Option<u64>,
    /// `--seed` (default 0).
    pub seed: Option<u64>,
    /// `--threads` (default all cores).
    pub threads: Option<usize>,
    /// `--out` (default `runs/<dataset name>-s<seed>`).
    pub out: Option<PathBuf>,
    /// `--resume`.
    pub resume: bool,
    /// `--finetune-at` (default: offline only).
    pub finetune_at: Option<u64>,
    /// `--buffer-size` (default 1,000,000).
    pub buffer_size: Option<usize>,
    /// `--maze` (antmaze; default from the file name).
    pub maze: Option<String>,
    /// `--antmaze-flavour` (antmaze; default from the file name, else d4rl-v0).
    pub antmaze_flavour: Option<String>,
    /// `--env-version` (locomotion: v4 or v5; default from the metadata or
    /// the folder, else v4).
    pub env_version: Option<String>,
    /// `--reward-shaping` (default: the task's rule, docs/ALGORITHM.md
    /// section 6).
    pub reward_shaping: Option<RewardShaping>,
    /// `--allow-other-dataset`: resume on data whose fingerprint differs.
    pub allow_other_dataset: bool,
    /// Stop (as if killed) once this many steps are done; for tests.
    pub halt_at: Option<u64>,
    /// Show the progress bar (on a terminal).
    pub progress: bool,
}

/// The spec's protocol: 2M steps.
pub const DEFAULT_STEPS: u64 = 2_000_000;
/// Evaluate every 10k steps.
pub const DEFAULT_EVAL_EVERY: u64 = 10_000;
/// 10 episodes per evaluation.
pub const DEFAULT_EVAL_EPISODES: usize = 10;
/// A metrics row every 1k steps.
pub const DEFAULT_LOG_EVERY: u64 = 1_000;
/// The final score averages this many last evaluations.
pub const FINAL_EVALS: usize = 5;

/// Parses `--env`: the three locomotion tasks and antmaze.
pub fn parse_env(name: &str) -> Result<Task> {
    match Task::parse(name) {
        Some(t @ (Task::Hopper | Task::Walker2d | Task::Halfcheetah | Task::Antmaze)) => Ok(t),
        _ => bail!("unknown --env '{name}' (choose hopper, walker2d, halfcheetah or antmaze)"),
    }
}

/// The maze and flavour of an antmaze run. With metadata, the metadata's
/// evaluation environment, and `--maze` / `--antmaze-flavour` must agree
/// with it. Otherwise `--maze` and `--antmaze-flavour` if given (the maze
/// checked against what the file's name says), else what the name says,
/// the flavour defaulting to d4rl-v0.
pub fn resolve_antmaze(
    dataset: &Path,
    id: &DatasetIdentity,
    maze: Option<&str>,
    flavour: Option<&str>,
) -> Result<AntMazeSpec> {
    let given = maze
        .map(|m| {
            Maze::parse(m)
                .with_context(|| format!("unknown --maze '{m}' (choose umaze, medium or large)"))
        })
        .transpose()?;
    let given_flavour = flavour
        .map(|f| {
            Flavour::parse(f).with_context(|| {
                format!(
                    "unknown --antmaze-flavour '{f}' (choose {})",
                    Flavour::NAMES.join(", ")
                )
            })
        })
        .transpose()?;
    let named = id.antmaze();
    if id.from_metadata {
        let Some(spec) = named else {
            bail!(
                "{}: the metadata ({}) names no AntMaze environment",
                dataset.display(),
                id.source
            );
        };
        let env_id = id.eval_env_id.as_ref().or(id.env_id.as_ref());
        let env_id = env_id.map_or(String::new(), |i| format!(" {i}"));
        if let Some(g) = given
            && g != spec.maze
        {
            bail!(
                "--maze {g} contradicts the metadata ({}): its environment{env_id} is the {} maze",
                id.source,
                spec.maze
            );
        }
        if let Some(f) = given_flavour
            && f != spec.flavour
        {
            bail!(
                "--antmaze-flavour {f} contradicts the metadata ({}): its environment{env_id} is {}",
                id.source,
                spec.flavour
            );
        }
        return Ok(spec.clone());
    }
    let maze = match (given, named) {
        (Some(g), Some(n)) if g != n.maze => bail!(
            "--maze {g} does not fit {}: {} says {} ({})",
            dataset.display(),
            id.source,
            n.maze,
            id.preset.unwrap_or("no preset")
        ),
        (Some(g), _) => g,
        (None, Some(n)) => n.maze,
        (None, None) => bail!(
            "{}: the file name does not say which maze it is: pass --maze umaze|medium|large",
            dataset.display()
        ),
    };
    let flavour = given_flavour.unwrap_or(named.map_or(Flavour::D4rlV0, |n| n.flavour));
    let spec = AntMazeSpec::new(maze, flavour);
    if flavour == Flavour::GymV4DiverseGr && maze.diverse_gr_cells().is_none() {
        bail!("gymnasium-robotics has no Diverse_GR umaze: use --antmaze-flavour gym-v4");
    }
    Ok(spec)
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
fn resolve_task(dataset: &Path, id: &DatasetIdentity, env: Option<&str>) -> Result<Task> {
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
             hopper|walker2d|halfcheetah|antmaze",
            dataset.display()
        ),
    }
}

/// Resolves the settings of a new run from the typed options.
pub fn resolve_new(args: &TrainArgs) -> Result<RunConfig> {
    let dataset = args.dataset.clone().context("--dataset FILE is required")?;
    let id = data::identify(&dataset)?;
    let env = resolve_task(&dataset, &id, args.env.as_deref())?;
    let antmaze = if env == Task::Antmaze {
        let spec = resolve_antmaze(
            &dataset,
            &id,
            args.maze.as_deref(),
            args.antmaze_flavour.as_deref(),
        )?;
        if let Some(p) = args.preset.as_deref().and_then(preset_key)
            && p.starts_with("antmaze-")
            && !p.starts_with(&format!("antmaze-{}", spec.maze))
        {
            bail!("--preset {p} is for another maze than {}", spec.maze);
        }
        Some(spec)
    } else {
        if args.maze.is_some() || args.antmaze_flavour.is_some() {
            bail!("--maze and --antmaze-flavour are for --env antmaze");
        }
        None
    };
    let (env_version, max_episode_steps) = if antmaze.is_none() {
        let named = id.version();
        let given = args
            .env_version
            .as_deref()
            .map(|v| {
                EnvVersion::parse(v)
                    .with_context(|| format!("unknown --env-version '{v}' (choose v4 or v5)"))
            })
            .transpose()?;
        if let (Some(g), Some(n), true) = (given, named, id.from_metadata)
            && g != n
        {
            bail!(
                "--env-version {g} contradicts the metadata ({}): its environment {} is {n}",
                id.source,
                id.eval_env_id
                    .as_ref()
                    .or(id.env_id.as_ref())
                    .map_or("", |s| s.as_str())
            );
        }
        let limit = match &id.eval {
            Some(SimSpec::Locomotion {
                max_episode_steps, ..
            }) if *max_episode_steps != 1000 => Some(*max_episode_steps),
            _ => None,
        };
        (Some(given.or(named).unwrap_or_default()), limit)
    } else {
        if args.env_version.is_some() {
            bail!("--env-version is for the locomotion tasks (hopper, walker2d, halfcheetah)");
        }
        (None, None)
    };
    let from_file = id.preset;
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
        None => from_file.map_or_else(|| "default".to_string(), |k| k.to_string()),
    };
    let mut dac = if preset == "default" {
        DacConfig::default()
    } else {
        DacConfig::preset(&preset).expect("a known preset")
    };
    if let Some(c) = &args.config {
        dac = apply_overrides(&dac, c)?;
    }
    let steps = args.steps.unwrap_or(DEFAULT_STEPS);
    let eval_every = args.eval_every.unwrap_or(DEFAULT_EVAL_EVERY);
    let eval_episodes = args.eval_episodes.unwrap_or(DEFAULT_EVAL_EPISODES);
    let log_every = args.log_every.unwrap_or(DEFAULT_LOG_EVERY);
    if steps == 0 || eval_every == 0 || eval_episodes == 0 || log_every == 0 {
        bail!("--steps, --eval-every, --eval-episodes and --log-every must be at least 1");
    }
    dac.total_steps = steps;
    dac.validate().map_err(|e| anyhow::anyhow!("{e}"))?;
    let buffer_size = args.buffer_size.unwrap_or(DEFAULT_BUFFER_SIZE);
    if args.buffer_size.is_some() && args.finetune_at.is_none() {
        bail!("--buffer-size is the fine-tuning buffer's: it needs --finetune-at");
    }
    if let Some(k) = args.finetune_at {
        if k >= steps {
            bail!(
                "--finetune-at {k}: online fine-tuning would never start, the run has --steps {steps}"
            );
        }
        if buffer_size < dac.batch_size {
            bail!(
                "--buffer-size {buffer_size} is smaller than a batch ({} rows)",
                dac.batch_size
            );
        }
    }
    Ok(RunConfig {
        run: RunSettings {
            dataset,
            env,
            antmaze,
            env_version,
            max_episode_steps,
            ref_scores: id.ref_scores,
            dataset_fingerprint: None,
            preset,
            steps,
            eval_every,
            eval_episodes,
            log_every,
            seed: args.seed.unwrap_or(0),
            reward_shaping: args
                .reward_shaping
                .unwrap_or(RewardShaping::default_for(env)),
            finetune_at: args.finetune_at,
            buffer_size,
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
    Ok(PathBuf::from("runs").join(format!("{stem}-s{}", args.seed.unwrap_or(0))))
}

/// The last line of a `config.toml` `dac` writes: a TOML comment with the
/// [`crate::checksum`] of everything above it.
const CONFIG_CHECKSUM: &str = "# dac checksum ";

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
    }
    toml::from_str(&text).map_err(|e| anyhow::anyhow!("{}: {}", p.display(), e.message()))
}

/// With `--resume`: the saved settings, checked against any option given.
fn resolve_resume(args: &TrainArgs, out: &Path) -> Result<RunConfig> {
    let cfg = read_config(out)?;
    let r = &cfg.run;
    let differs = |name: &str| {
        anyhow::anyhow!(
            "--resume: {name} differs from the run's {} (leave it out to use the saved value)",
            out.join("config.toml").display()
        )
    };
    if args.dataset.as_ref().is_some_and(|d| *d != r.dataset) {
        return Err(differs("--dataset"));
    }
    if let Some(e) = &args.env
        && parse_env(e)? != r.env
    {
        return Err(differs("--env"));
    }
    if let Some(m) = &args.maze
        && r.antmaze
            .as_ref()
            .is_none_or(|a| a.maze.name() != m.as_str())
    {
        return Err(differs("--maze"));
    }
    if let Some(f) = &args.antmaze_flavour
        && r.antmaze
            .as_ref()
            .is_none_or(|a| a.flavour.name() != f.as_str())
    {
        return Err(differs("--antmaze-flavour"));
    }
    if let Some(v) = &args.env_version
        && (r.env == Task::Antmaze
            || EnvVersion::parse(v) != Some(r.env_version.unwrap_or_default()))
    {
        return Err(differs("--env-version"));
    }
    let checks = [
        ("--steps", args.steps.map(|v| v != r.steps)),
        ("--eval-every", args.eval_every.map(|v| v != r.eval_every)),
        (
            "--eval-episodes",
            args.eval_episodes.map(|v| v != r.eval_episodes),
        ),
        ("--log-every", args.log_every.map(|v| v != r.log_every)),
        ("--seed", args.seed.map(|v| v != r.seed)),
        (
            "--finetune-at",
            args.finetune_at.map(|v| Some(v) != r.finetune_at),
        ),
        (
            "--buffer-size",
            args.buffer_size.map(|v| v != r.buffer_size),
        ),
    ];
    for (name, d) in checks {
        if d == Some(true) {
            return Err(differs(name));
        }
    }
    if args.reward_shaping.is_some_and(|s| s != r.reward_shaping) {
        return Err(differs("--reward-shaping"));
    }
    if args.preset.is_some() || args.config.is_some() {
        bail!(
            "--resume takes the settings from the run's config.toml: leave out --preset and --config"
        );
    }
    Ok(cfg)
}

/// Loads the dataset's Q-learning view, checked against the task.
pub fn load_data(run: &RunSettings) -> Result<Transitions> {
    let opts = ViewOptions {
        shaping: run.reward_shaping,
        clip_actions: true,
    };
    data::load_transitions(&run.dataset, &opts, Some(run.env))
}

/// `metrics.csv`'s header: the step, then [`StepStats::named`]'s names.
fn metrics_header() -> String {
    let mut h = String::from("step");
    for (name, _) in StepStats::default().named() {
        h.push(',');
        h.push_str(name);
    }
    h.push('\n');
    h
}
const EVAL_HEADER: &str =
    "step,mean_return,median_return,std_return,min_return,max_return,normalized_score\n";
/// antmaze's `eval.csv` header: the success rate added.
const EVAL_HEADER_ANTMAZE: &str = "step,mean_return,median_return,std_return,min_return,max_return,normalized_score,success_rate\n";
/// The gym flavours' header without Minari references: the figure is 100 x
/// the success rate, not a D4RL normalised score, and is named so.
const EVAL_HEADER_GYM_SUCCESS: &str = "step,mean_return,median_return,std_return,min_return,max_return,success_percent,success_rate\n";

fn eval_header(run: &RunSettings) -> &'static str {
    match &run.antmaze {
        Some(a) if !a.flavour.is_d4rl() && run.scores_success() => EVAL_HEADER_GYM_SUCCESS,
        Some(_) => EVAL_HEADER_ANTMAZE,
        None => EVAL_HEADER,
    }
}

/// The name of the score figure in curves and messages.
fn score_label(run: &RunSettings) -> &'static str {
    match &run.antmaze {
        Some(a) if !a.flavour.is_d4rl() && run.scores_success() => "success (%)",
        _ => "normalised score",
    }
}
const ONLINE_HEADER: &str = "step,episode,return,normalized_score,length,terminated\n";

fn online_line(e: &OnlineEpisode) -> String {
    format!(
        "{},{},{},{},{},{}\n",
        e.step,
        e.episode,
        e.ret,
        e.score.map_or("".into(), |s| s.to_string()),
        e.length,
        e.terminated as u8
    )
}

fn metrics_line(step: u64, s: &StepStats) -> String {
    let mut line = step.to_string();
    for (_, x) in s.named() {
        write!(line, ",{x}").unwrap();
    }
    line.push('\n');
    line
}

fn eval_line(e: &EvalRow) -> String {
    let mut l = format!(
        "{},{},{},{},{},{},{}",
        e.step, e.mean, e.median, e.std, e.min, e.max, e.score
    );
    if let Some(s) = e.success_rate {
        write!(l, ",{s}").unwrap();
    }
    l.push('\n');
    l
}

/// An append-only CSV file that can be cut back to a saved length.
struct Csv {
    file: std::fs::File,
    path: PathBuf,
}

impl Csv {
    fn create(path: PathBuf, header: &str) -> Result<Csv> {
        let mut file =
            std::fs::File::create(&path).with_context(|| format!("creating {}", path.display()))?;
        file.write_all(header.as_bytes())?;
        Ok(Csv { file, path })
    }

    /// Opens for appending after cutting to `len` bytes (rows written
    /// after the checkpoint a resumed run starts from are dropped).
    fn resume(path: PathBuf, len: u64) -> Result<Csv> {
        let file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .open(&path)
            .with_context(|| format!("opening {}", path.display()))?;
        let have = file.metadata()?.len();
        if have < len {
            bail!(
                "{}: {have} bytes, shorter than the {len} recorded in the checkpoint",
                path.display()
            );
        }
        file.set_len(len)?;
        let mut c = Csv { file, path };
        use std::io::Seek;
        c.file.seek(std::io::SeekFrom::End(0))?;
        Ok(c)
    }

    fn append(&mut self, line: &str) -> Result<()> {
        self.file
            .write_all(line.as_bytes())
            .with_context(|| format!("writing {}", self.path.display()))
    }

    /// Flushes to disk and returns the length.
    fn sync(&mut self) -> Result<u64> {
        self.file.sync_data()?;
        Ok(self.file.metadata()?.len())
    }
}

/// The final score: mean of the last [`FINAL_EVALS`] evaluations' scores.
pub fn final_score(evals: &[EvalRow]) -> f64 {
    let k = evals.len().clamp(1, FINAL_EVALS);
    let tail = &evals[evals.len().saturating_sub(FINAL_EVALS)..];
    tail.iter().map(|e| e.score).sum::<f64>() / k as f64
}

fn summary(cfg: &RunConfig, state: &LoopState, online: Option<&Online>, steps: u64) -> Summary {
    let online = cfg.run.finetune_at.map(|k| {
        let st = online.map(|o| &o.state);
        let eps = st.map_or(&[][..], |s| &s.episodes[..]);
        let tail = &eps[eps.len().saturating_sub(10)..];
        let mean = |f: &dyn Fn(&OnlineEpisode) -> Option<f64>| {
            let v: Option<Vec<f64>> = tail.iter().map(f).collect();
            v.filter(|v| !v.is_empty())
                .map(|v| v.iter().sum::<f64>() / v.len() as f64)
        };
        let env_steps = st.map_or(0, |s| s.env_steps);
        OnlineSummary {
            finetune_at: k,
            env_steps,
            episodes: eps.len(),
            last10_return: mean(&|e| Some(e.ret)),
            last10_score: mean(&|e| e.score),
            online_steps_per_s: env_steps as f64 / st.map_or(0.0, |s| s.wall_s).max(1e-9),
            offline_updates_per_s: (k > 0 && state.offline_s > 0.0)
                .then(|| k.min(steps) as f64 / state.offline_s),
        }
    });
    Summary {
        final_score: final_score(&state.evals),
        best_score: state
            .evals
            .iter()
            .map(|e| e.score)
            .fold(f64::NEG_INFINITY, f64::max),
        steps,
        wall_s: state.wall_s,
        updates_per_s: steps as f64 / state.wall_s.max(1e-9),
        evaluations: state.evals.len(),
        env: cfg.run.env,
        preset: cfg.run.preset.clone(),
        online,
    }
}

fn write_curve(
    path: &Path,
    cfg: &RunConfig,
    state: &LoopState,
    online: Option<&Online>,
) -> Result<()> {
    let score = Series::new(
        "evaluation",
        state
            .evals
            .iter()
            .map(|e| (e.step as f64, e.score))
            .collect(),
    );
    let mut score_series = vec![score];
    if let Some(k) = cfg.run.finetune_at {
        let eps: &[OnlineEpisode] = online.map_or(&[], |o| &o.state.episodes);
        let online_pts: Vec<(f64, f64)> = eps
            .iter()
            .filter_map(|e| Some((e.step as f64, e.score?)))
            .collect();
        let ys = state
            .evals
            .iter()
            .map(|e| e.score)
            .chain(online_pts.iter().map(|p| p.1))
            .filter(|y| y.is_finite());
        let (lo, hi) = ys.fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), y| {
            (l.min(y), h.max(y))
        });
        score_series.push(Series::new("online episodes", online_pts));
        if lo.is_finite() {
            score_series.push(Series::new(
                format!("online from step {k}"),
                vec![(k as f64, lo), (k as f64, hi)],
            ));
        }
    }
    let loss = Series::new(
        "critic loss",
        state
            .critic_loss
            .iter()
            .map(|&(s, l)| (s as f64, l))
            .collect(),
    );
    let fig = CurvesFigure {
        title: format!(
            "{} ({}), seed {}",
            cfg.run
                .dataset
                .file_name()
                .map_or("".into(), |s| s.to_string_lossy()),
            cfg.run.preset,
            cfg.run.seed
        ),
        panels: vec![
            Panel {
                y_label: score_label(&cfg.run).into(),
                series: score_series,
                ..Panel::default()
            },
            Panel {
                y_label: "critic loss".into(),
                series: vec![loss],
                log_y: true,
                ..Panel::default()
            },
        ],
        ..CurvesFigure::default()
    };
    curves_figure(path, &fig)
}

/// Evaluates `agent` the way the run does after `agent.step` steps.
pub fn evaluate_run(agent: &Agent<f32>, run: &RunSettings, episodes: usize) -> Result<EvalStats> {
    let mut envs = make_run_envs(run, episodes, run.seed)?;
    evaluate_scored(
        agent,
        &mut envs,
        &eval_seeds(run.seed, agent.step, episodes),
        run.scoring(),
    )
}

/// `dac train`: trains (or with `--resume` continues) a run and returns its
/// summary. See the module docs of [`crate::train`] for the files.
pub fn train(args: &TrainArgs) -> Result<Summary> {
    let (out, cfg, data, _lock) = prepare(args)?;
    let run = &cfg.run;
    // The environments are made before training so a missing MuJoCo set-up
    // fails now, not at the first evaluation.
    let mut envs = make_run_envs(run, run.eval_episodes, run.seed)?;
    let mut lp = start_or_resume(args, &out, &cfg, &data)?;
    if lp.agent.step >= run.steps {
        println!(
            "{}: already trained for {} steps",
            out.display(),
            lp.agent.step
        );
    }

    let pool = thread_pool(args.threads)?;
    let pb = progress::bar(
        run.steps,
        args.progress,
        "steps, {per_sec}, score {msg}, eta {eta}",
    );
    pb.set_position(lp.agent.step);
    pb.reset_eta();
    pb.set_message(
        lp.state
            .evals
            .last()
            .map_or("-".into(), |e| format!("{:.1}", e.score)),
    );
    let start = Instant::now();
    let wall0 = lp.state.wall_s;
    let bsz = cfg.dac.batch_size;
    let mut batch = Batch::zeros(bsz, data.obs_dim, data.act_dim);
    let halted = pool.install(|| -> Result<bool> {
        while lp.agent.step < run.steps {
            let t0 = Instant::now();
            let online_now = run.finetune_at.is_some_and(|k| lp.agent.step >= k);
            if online_now {
                if lp.online.is_none() {
                    pb.println(format!(
                        "step {}: online fine-tuning starts (buffer of {} rows)",
                        lp.agent.step, run.buffer_size
                    ));
                    let env = make_run_envs(run, 1, run.seed.wrapping_add(100))?.remove(0);
                    let mut o = Online::start(&data, env, run.seed, run.buffer_size)?;
                    o.scoring = run.scoring();
                    lp.online = Some(o);
                }
                let o = lp.online.as_mut().expect("started above");
                if let Some(ep) = o.env_step(&lp.agent, lp.agent.step + 1)? {
                    lp.online_csv
                        .as_mut()
                        .expect("online.csv of a fine-tuning run")
                        .append(&online_line(&ep))?;
                }
                o.sample(bsz, &mut batch);
            } else {
                data.gather(lp.batcher.next_indices(bsz), &mut batch);
            }
            let st = lp.agent.update(&batch);
            let dt = t0.elapsed().as_secs_f64();
            match (&mut lp.online, online_now) {
                (Some(o), true) => o.state.wall_s += dt,
                _ => lp.state.offline_s += dt,
            }
            let step = lp.agent.step;
            if !st.all_finite() {
                pb.abandon();
                return Err(diverged(&out, step, &st));
            }
            lp.state.acc.add(&st);
            let eval_now = step % run.eval_every == 0 || step == run.steps;
            if step % run.log_every == 0 || eval_now {
                let m = lp.state.acc.take_mean();
                lp.metrics.append(&metrics_line(step, &m))?;
                lp.state.critic_loss.push((step, m.critic_loss));
            }
            if eval_now {
                let score = evaluate_and_checkpoint(&mut lp, &mut envs, &out, &cfg, || {
                    wall0 + start.elapsed().as_secs_f64()
                })?;
                pb.set_message(format!("{score:.1}"));
            }
            pb.set_position(step);
            if args.halt_at == Some(step) {
                return Ok(true);
            }
        }
        Ok(false)
    })?;
    pb.finish_and_clear();
    if halted {
        bail!("halted at step {} (--halt-at)", lp.agent.step);
    }
    lp.state.wall_s = wall0 + start.elapsed().as_secs_f64();
    finish(&out, &cfg, &lp)
}

/// The run folder, its settings (new or from `config.toml` on `--resume`)
/// and the dataset's Q-learning view, with the sizes set from the data.
/// The files a start writes before its first checkpoint; a folder holding
/// only these (and no checkpoint) is a start that failed or was killed,
/// and a new start clears them and begins again.
pub const START_FILES: [&str; 6] = [
    "config.toml",
    "metrics.csv",
    "eval.csv",
    "online.csv",
    "curve.png",
    "summary.json",
];

/// Settings, data and the folder's lock of a run about to train. A new
/// run's settings and data are checked before anything is written; then
/// the folder is locked ([`crate::runlock`]) and its state looked at
/// under the lock.
fn prepare(args: &TrainArgs) -> Result<(PathBuf, RunConfig, Transitions, RunLock)> {
    let out = out_dir(args)?;
    if let Some(t) = args.threads {
        crate::runtime::check_threads(t)?;
    }
    let fresh = if args.resume {
        None
    } else {
        let cfg = resolve_new(args)?;
        crate::runtime::check_fits(
            "the networks and one update of these settings",
            cfg.dac.memory_estimate(),
        )?;
        // Every evaluation episode has its own simulator (MuJoCo data of
        // about a megabyte for the largest task).
        crate::runtime::check_fits(
            &format!("{} evaluation environments", cfg.run.eval_episodes),
            cfg.run.eval_episodes as f64 * 1.0e6,
        )?;
        let data = load_data(&cfg.run)?;
        Some((cfg, data))
    };
    let lock = runlock::acquire(&out, "dac train")?;
    let have_ckpt = checkpoint::latest_step(&out)?.is_some();
    let (cfg, data) = match fresh {
        None => {
            if !have_ckpt {
                if out.join("config.toml").exists() {
                    bail!(
                        "{}: the run stopped before its first checkpoint, so there is nothing to \
                         resume: start it again without --resume (same options)",
                        out.display()
                    );
                }
                checkpoint::load_latest(&out)?;
            }
            let cfg = resolve_resume(args, &out)?;
            let data = load_data(&cfg.run)?;
            (cfg, data)
        }
        Some((mut cfg, data)) => {
            if have_ckpt {
                bail!(
                    "{} already holds a run: pass --resume to continue it, or choose another --out",
                    out.display()
                );
            }
            if out.join("config.toml").exists() {
                // A start that never reached its first checkpoint.
                for f in START_FILES {
                    let p = out.join(f);
                    if p.exists() {
                        std::fs::remove_file(&p)
                            .with_context(|| format!("removing {}", p.display()))?;
                    }
                }
                println!(
                    "{}: the earlier start wrote no checkpoint; starting again",
                    out.display()
                );
            }
            cfg.run.dataset_fingerprint = Some(data.fingerprint());
            (cfg, data)
        }
    };
    let mut dac = cfg.dac.clone();
    dac.obs_dim = data.obs_dim;
    dac.act_dim = data.act_dim;
    Ok((out, RunConfig { dac, ..cfg }, data, lock))
}

/// What the training loop carries: the learner, the batch sampler, the
/// loop's state, the CSV files and, once started, the online phase.
struct Loop {
    agent: Agent<f32>,
    batcher: Batcher,
    state: LoopState,
    metrics: Csv,
    evalf: Csv,
    /// `online.csv`, for runs with `--finetune-at`.
    online_csv: Option<Csv>,
    online: Option<Online>,
}

/// A fresh run (folder, `config.toml`, agent, sampler, CSV headers) or,
/// with `--resume`, the newest checkpoint, checked against the settings
/// and the dataset.
fn start_or_resume(
    args: &TrainArgs,
    out: &Path,
    cfg: &RunConfig,
    data: &Transitions,
) -> Result<Loop> {
    let run = &cfg.run;
    if args.resume {
        let ck = checkpoint::load_latest(out)?;
        if ck.agent.cfg != cfg.dac {
            bail!(
                "{}: the checkpoint's settings differ from config.toml",
                out.display()
            );
        }
        if let Some(want) = &run.dataset_fingerprint {
            let got = data.fingerprint();
            if got != *want && !args.allow_other_dataset {
                bail!(
                    "{}: {} is not the data this run trained on (fingerprint {got}, the run's {want}): \
                     point --dataset at the original file, or pass --allow-other-dataset to go on anyway",
                    out.display(),
                    run.dataset.display()
                );
            }
        }
        if ck.batcher.len() != data.len {
            bail!(
                "{}: the checkpoint was trained on {} transitions, {} has {}",
                out.display(),
                ck.batcher.len(),
                run.dataset.display(),
                data.len
            );
        }
        println!("resuming {} from step {}", out.display(), ck.agent.step);
        let metrics = Csv::resume(out.join("metrics.csv"), ck.state.metrics_len)?;
        let evalf = Csv::resume(out.join("eval.csv"), ck.state.eval_len)?;
        let online_csv = match run.finetune_at {
            Some(_) if ck.state.online_len > 0 => {
                Some(Csv::resume(out.join("online.csv"), ck.state.online_len)?)
            }
            Some(_) => Some(Csv::create(out.join("online.csv"), ONLINE_HEADER)?),
            None => None,
        };
        let online = match (ck.state.online.clone(), &ck.online_rows) {
            (Some(st), Some(rows)) => Some(
                Online::resume(
                    data,
                    make_run_envs(run, 1, run.seed.wrapping_add(100))?.remove(0),
                    run.seed,
                    run.buffer_size,
                    st,
                    rows,
                )
                .with_context(|| format!("{}: resuming the online phase", out.display()))
                .map(|mut o| {
                    o.scoring = run.scoring();
                    o
                })?,
            ),
            _ => None,
        };
        return Ok(Loop {
            agent: ck.agent,
            batcher: ck.batcher,
            state: ck.state,
            metrics,
            evalf,
            online_csv,
            online,
        });
    }
    println!(
        "dataset {} ({} transitions), env {}, preset {}{}",
        run.dataset.display(),
        data.len,
        run.env,
        run.preset,
        if args.preset.is_some() {
            " (given)"
        } else if run.preset == "default" {
            " (no preset matches the file name: the spec's defaults)"
        } else {
            " (from the file name)"
        }
    );
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    write_atomic(&out.join("config.toml"), config_text(cfg)?.as_bytes())?;
    Ok(Loop {
        agent: Agent::new(cfg.dac.clone(), run.seed).map_err(|e| anyhow::anyhow!("{e}"))?,
        batcher: Batcher::new(data.len, Sampling::Shuffled, run.seed ^ BATCHER_SALT)?,
        state: LoopState::default(),
        metrics: Csv::create(out.join("metrics.csv"), &metrics_header())?,
        evalf: Csv::create(out.join("eval.csv"), eval_header(run))?,
        online_csv: run
            .finetune_at
            .map(|_| Csv::create(out.join("online.csv"), ONLINE_HEADER))
            .transpose()?,
        online: None,
    })
}

/// The error of a step whose statistics are not finite: which ones, and
/// which checkpoint is kept.
fn diverged(out: &Path, step: u64, st: &StepStats) -> anyhow::Error {
    let kept = match checkpoint::latest_step(out) {
        Ok(Some(s)) => format!(
            "the last good checkpoint (step {s}) is kept in {}",
            checkpoint::checkpoint_dir(out).display()
        ),
        _ => "no checkpoint was written yet".to_string(),
    };
    let bad: Vec<String> = st
        .named()
        .iter()
        .filter(|(_, v)| !v.is_finite())
        .map(|(k, v)| format!("{k} = {v}"))
        .collect();
    anyhow::anyhow!(
        "training diverged at step {step}: non-finite statistics ({}); {kept}",
        bad.join(", ")
    )
}

/// The evaluation of the protocol at the agent's step: `eval.csv`, the
/// curve, then the checkpoint (with the CSV lengths and the wall time from
/// `wall`). Returns the normalised score.
fn evaluate_and_checkpoint(
    lp: &mut Loop,
    envs: &mut [Box<dyn Env>],
    out: &Path,
    cfg: &RunConfig,
    wall: impl Fn() -> f64,
) -> Result<f64> {
    let run = &cfg.run;
    let step = lp.agent.step;
    let ev = evaluate_scored(
        &lp.agent,
        envs,
        &eval_seeds(run.seed, step, run.eval_episodes),
        run.scoring(),
    )?;
    let row = EvalRow {
        step,
        mean: ev.mean,
        median: ev.median,
        std: ev.std,
        min: ev.min,
        max: ev.max,
        score: ev.score.unwrap_or(f64::NAN),
        success_rate: ev.success_rate,
    };
    lp.evalf.append(&eval_line(&row))?;
    lp.state.evals.push(row);
    write_curve(&out.join("curve.png"), cfg, &lp.state, lp.online.as_ref())?;
    lp.state.metrics_len = lp.metrics.sync()?;
    lp.state.eval_len = lp.evalf.sync()?;
    if let Some(c) = &mut lp.online_csv {
        lp.state.online_len = c.sync()?;
    }
    lp.state.online = lp.online.as_ref().map(Online::snapshot);
    let rows = lp.online.as_ref().map(|o| o.buffer.online_rows());
    lp.state.wall_s = wall();
    checkpoint::save(out, &lp.agent, &lp.batcher, &lp.state, rows.as_ref())?;
    Ok(ev.score.unwrap_or(f64::NAN))
}

/// `summary.json` and the closing lines.
fn finish(out: &Path, cfg: &RunConfig, lp: &Loop) -> Result<Summary> {
    let s = summary(cfg, &lp.state, lp.online.as_ref(), lp.agent.step);
    write_atomic(
        &out.join("summary.json"),
        serde_json::to_string_pretty(&s)?.as_bytes(),
    )?;
    println!(
        "trained {} steps in {:.1} s ({:.1} steps/s): final score {:.2}, best {:.2}",
        s.steps, s.wall_s, s.updates_per_s, s.final_score, s.best_score
    );
    if let Some(o) = &s.online {
        println!(
            "online from step {}: {} environment steps, {} episodes, {:.1} online steps/s{}",
            o.finetune_at,
            o.env_steps,
            o.episodes,
            o.online_steps_per_s,
            o.last10_score.map_or(String::new(), |v| format!(
                ", last 10 episodes' score {v:.2}"
            ))
        );
    }
    println!("wrote {}", out.display());
    Ok(s)
}

/// The report of `dac eval`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct EvalReport {
    /// The run directory.
    pub run: PathBuf,
    /// Steps of the checkpoint evaluated.
    pub step: u64,
    /// The evaluation.
    pub eval: EvalStats,
    /// What the score is: `normalised score`, or `success (%)` in the gym
    /// mazes without Minari references.
    #[serde(default)]
    pub score_name: String,
}

/// `dac eval`: evaluates the run's newest checkpoint with `episodes`
/// episodes (the run's count by default), seeded as the run's own
/// evaluation at that step.
pub fn eval_run(
    run_dir: &Path,
    episodes: Option<usize>,
    threads: Option<usize>,
) -> Result<EvalReport> {
    let cfg = read_config(run_dir)?;
    let ck = checkpoint::load_latest(run_dir)?;
    let n = episodes.unwrap_or(cfg.run.eval_episodes);
    if n == 0 {
        bail!("--episodes must be at least 1");
    }
    let pool = thread_pool(threads)?;
    let eval = pool.install(|| evaluate_run(&ck.agent, &cfg.run, n))?;
    Ok(EvalReport {
        run: run_dir.to_path_buf(),
        step: ck.agent.step,
        eval,
        score_name: score_label(&cfg.run).to_string(),
    })
}

/// Prints an [`EvalReport`] as text.
pub fn print_eval(r: &EvalReport) {
    let e = &r.eval;
    println!(
        "{}: checkpoint at step {}, {} episodes on {}",
        r.run.display(),
        r.step,
        e.episodes.len(),
        e.task
    );
    println!(
        "return mean {:.2} median {:.2} std {:.2} min {:.2} max {:.2}",
        e.mean, e.median, e.std, e.min, e.max
    );
    if let Some(s) = e.score {
        println!("{} {s:.2}", r.score_name);
    }
    if let Some(r) = e.success_rate {
        println!("success rate {r:.3}");
    }
}
