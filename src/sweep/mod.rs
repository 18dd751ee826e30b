//! `dac sweep PLAN.toml [--local N | --slurm] [--dry-run]`: many `dac train`
//! runs from one plan file, handed to a pool of local workers ([`local`]) or
//! to Slurm as one array job ([`slurm`]).
//!
//! A plan is a grid. Its cells are the product
//!
//! ```text
//! cells = datasets x presets x dac[key_1] x ... x dac[key_k] x seeds
//! ```
//!
//! in that order (the seed varies fastest), and every cell is one
//! `dac train` into its own run folder `out/NAME`, where
//!
//! ```text
//! NAME = <dataset stem>[__preset=P][__key=value ...]__seed=S
//! ```
//!
//! names the dataset file without `.hdf5`, every setting that takes more than
//! one value in the plan (in the order above, `[dac]` keys alphabetically)
//! and the seed. Values are written as in TOML without quotes (`rho=1.5`,
//! `q_target=min`); characters other than letters, digits and `.+-_` become
//! `_`. The same plan always gives the same names, so a second `dac sweep`
//! finds the runs of the first: a folder with `summary.json` is finished and
//! skipped, one with a checkpoint is continued with `dac train --resume`, one
//! that started but wrote no checkpoint yet is started again.
//!
//! # The plan file
//!
//! ```toml
//! out = "runs/ablation"              # output root (required)
//! data_dir = "data/d4rl"             # where dataset names are looked up
//! datasets = ["hopper-medium-replay-v2", "walker2d-*-v2.hdf5"]   # required
//! seeds = 8                          # 0..=7; or a list: [0, 3, 5]
//! # preset = "hopper-medium-replay"  # default: from the file name; a list is a grid axis
//! # env = "hopper"                   # default: from the file name
//! steps = 2000000                    # dac train's protocol keys; the
//! eval_every = 10000                 # defaults are dac train's
//! eval_episodes = 10
//! log_every = 1000
//! # finetune_at = 1000000            # online fine-tuning from this step (dac train --finetune-at)
//! # buffer_size = 1000000            # its buffer (dac train --buffer-size)
//! threads = 1                        # dac train --threads (default: cpus_per_task, else 1)
//! cpus_per_task = 1                  # Slurm's --cpus-per-task (default: threads)
//!
//! [dac]                              # any DacConfig key; a list is a grid axis
//! rho = [0, 1, 1.5]
//! q_target = ["lcb", "min"]
//! hidden = 256                       # a single value applies to every cell
//!
//! [slurm]                            # all optional
//! partition = "cpu"
//! time = "3-00:00:00"
//! mem = "8G"
//! extra = ["--account=rl", "--qos=long"]   # more #SBATCH lines
//! job_name = "dac-ablation"          # default: dac-<plan file stem>
//! dac = "/shared/bin/dac"            # the binary jobs run (default: this one)
//! ```
//!
//! Relative paths (`out`, `data_dir`, datasets) are taken from the current
//! directory. A dataset entry is a file, or a D4RL name looked up as
//! `<data_dir>/<name>.hdf5`, or a glob with `*` and `?` in its file name
//! (matched in sorted order; a glob matching nothing is an error). The task
//! of each dataset comes from its D4RL file name (or `env`); the preset too,
//! unless `preset` is given. `obs_dim` and `act_dim` come from the dataset
//! and `total_steps` from `steps`, so these three cannot be set in `[dac]`.
//! Unknown keys, values of the wrong type, values `DacConfig::validate`
//! rejects and presets for another task are errors naming the key.
//!
//! Each cell's `[dac]` values are written to `cell.toml` in its run folder
//! (passed to `dac train --config`), and `dac train`'s output is appended to
//! `train.log` there.

pub mod local;
pub mod slurm;

use std::collections::BTreeMap;
use std::ffi::OsString;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use serde::Deserialize;

use crate::atomic::write_atomic;
use crate::dac::DacConfig;
use crate::dac::config::{PRESETS, preset_key};
use crate::task::Task;
use crate::train::checkpoint;
use crate::train::online::DEFAULT_BUFFER_SIZE;
use crate::train::run::{
    DEFAULT_EVAL_EPISODES, DEFAULT_EVAL_EVERY, DEFAULT_LOG_EVERY, DEFAULT_STEPS, RunConfig,
    parse_env, read_config,
};

/// Options of `dac sweep`.
#[derive(clap::Args, Clone, Debug)]
pub struct SweepCli {
    /// The plan file (TOML: datasets, seeds, settings; see the README).
    pub plan: PathBuf,
    /// Run the cells on this machine with N concurrent workers.
    #[arg(long, value_name = "N", conflicts_with = "slurm")]
    pub local: Option<usize>,
    /// Write one Slurm array-job script for all cells and submit it with sbatch.
    #[arg(long)]
    pub slurm: bool,
    /// Print the commands without running them (with --slurm: write the script only).
    #[arg(long)]
    pub dry_run: bool,
}

/// The training protocol every cell shares (`dac train`'s flags).
#[derive(Clone, Debug, PartialEq)]
pub struct Protocol {
    /// `--steps`.
    pub steps: u64,
    /// `--eval-every`.
    pub eval_every: u64,
    /// `--eval-episodes`.
    pub eval_episodes: usize,
    /// `--log-every`.
    pub log_every: u64,
    /// `--finetune-at` (online fine-tuning), if set.
    pub finetune_at: Option<u64>,
    /// `--buffer-size`, if set.
    pub buffer_size: Option<u64>,
}

/// The `[slurm]` table of a plan.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SlurmOptions {
    /// `--partition`.
    pub partition: Option<String>,
    /// `--time`.
    pub time: Option<String>,
    /// `--mem`.
    pub mem: Option<String>,
    /// Further `#SBATCH` options, each as typed (`--qos=long`).
    pub extra: Vec<String>,
    /// `--job-name` (default `dac-<plan stem>`).
    pub job_name: Option<String>,
    /// The `dac` binary the jobs run (default: the running one).
    pub dac: Option<PathBuf>,
}

/// One grid cell: one `dac train`.
#[derive(Clone, Debug, PartialEq)]
pub struct Cell {
    /// Position in the grid (the Slurm array index).
    pub index: usize,
    /// The run folder's name.
    pub name: String,
    /// The run folder, `out/name`.
    pub dir: PathBuf,
    /// The dataset file.
    pub dataset: PathBuf,
    /// Its task.
    pub env: Task,
    /// `--preset`, when the plan names one.
    pub preset: Option<String>,
    /// The `[dac]` values of this cell (fixed ones and this cell's grid values).
    pub settings: BTreeMap<String, toml::Value>,
    /// `--seed`.
    pub seed: u64,
}

/// An expanded plan.
#[derive(Clone, Debug)]
pub struct Plan {
    /// The plan file's stem (names the Slurm job and script).
    pub name: String,
    /// The output root (absolute).
    pub out: PathBuf,
    /// Shared protocol.
    pub protocol: Protocol,
    /// `dac train --threads` of every cell.
    pub threads: usize,
    /// Slurm's `--cpus-per-task`.
    pub cpus_per_task: usize,
    /// The `[slurm]` table.
    pub slurm: SlurmOptions,
    /// The grid, in order.
    pub cells: Vec<Cell>,
    /// Dataset entries that name no existing file (only a dry run goes on).
    pub missing: Vec<String>,
}

/// Where a cell's run stands.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Status {
    /// `summary.json` exists: nothing to do.
    Finished,
    /// A checkpoint after this many steps: `dac train --resume`.
    Resume(u64),
    /// Nothing usable yet: a new `dac train`.
    New,
}

/// `[dac]` keys a plan may not set: the dataset and `steps` decide them.
const FIXED_DAC_KEYS: [&str; 3] = ["obs_dim", "act_dim", "total_steps"];

/// A TOML value as it appears in a folder name or report column.
pub fn value_text(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => s.clone(),
        toml::Value::Integer(i) => i.to_string(),
        toml::Value::Float(f) => f.to_string(),
        toml::Value::Boolean(b) => b.to_string(),
        other => other.to_string(),
    }
}

/// `text` with every character other than `[A-Za-z0-9.+_-]` replaced by `_`.
fn path_safe(text: &str) -> String {
    text.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "._+-".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect()
}

fn type_name(v: &toml::Value) -> &'static str {
    v.type_str()
}

fn get_str(v: &Option<toml::Value>, key: &str, ctx: &str) -> Result<Option<String>> {
    match v {
        None => Ok(None),
        Some(toml::Value::String(s)) if !s.is_empty() => Ok(Some(s.clone())),
        Some(v) => bail!(
            "plan: {ctx}`{key}` must be a non-empty string, got {} {}",
            type_name(v),
            v
        ),
    }
}

fn get_count(v: &Option<toml::Value>, key: &str) -> Result<Option<u64>> {
    match v {
        None => Ok(None),
        Some(toml::Value::Integer(i)) if *i >= 0 => Ok(Some(*i as u64)),
        Some(v) => bail!("plan: `{key}` must be a non-negative integer, got {v}"),
    }
}

fn get_pos(v: &Option<toml::Value>, key: &str) -> Result<Option<u64>> {
    match v {
        None => Ok(None),
        Some(toml::Value::Integer(i)) if *i >= 1 => Ok(Some(*i as u64)),
        Some(v) => bail!("plan: `{key}` must be a positive integer, got {v}"),
    }
}

/// A string or a non-empty list of strings.
fn get_strs(v: &Option<toml::Value>, key: &str, ctx: &str) -> Result<Option<Vec<String>>> {
    let bad = |v: &toml::Value| {
        anyhow::anyhow!("plan: {ctx}`{key}` must be a string or a list of strings, got {v}")
    };
    match v {
        None => Ok(None),
        Some(toml::Value::String(s)) => Ok(Some(vec![s.clone()])),
        Some(v @ toml::Value::Array(a)) => {
            if a.is_empty() {
                bail!("plan: {ctx}`{key}` is an empty list");
            }
            a.iter()
                .map(|x| x.as_str().map(str::to_string).ok_or_else(|| bad(v)))
                .collect::<Result<Vec<_>>>()
                .map(Some)
        }
        Some(v) => Err(bad(v)),
    }
}

fn absolute(p: &Path) -> Result<PathBuf> {
    if p.is_absolute() {
        Ok(p.to_path_buf())
    } else {
        Ok(std::env::current_dir()
            .context("reading the current directory")?
            .join(p))
    }
}

/// `*` (any run of characters) and `?` (one character) against `name`.
fn glob_match(pattern: &[char], name: &[char]) -> bool {
    match pattern.split_first() {
        None => name.is_empty(),
        Some(('*', rest)) => (0..=name.len()).any(|k| glob_match(rest, &name[k..])),
        Some(('?', rest)) => !name.is_empty() && glob_match(rest, &name[1..]),
        Some((c, rest)) => name.first() == Some(c) && glob_match(rest, &name[1..]),
    }
}

/// Resolves the `datasets` entries to files: (found files, missing entries).
/// A missing plain entry still yields its would-be path so a dry run can
/// show the cells.
fn resolve_datasets(
    entries: &[String],
    data_dir: Option<&Path>,
) -> Result<(Vec<PathBuf>, Vec<String>)> {
    let base = match data_dir {
        Some(d) => absolute(d)?,
        None => absolute(Path::new("."))?,
    };
    let mut files: Vec<PathBuf> = Vec::new();
    let mut missing = Vec::new();
    for e in entries {
        let p = Path::new(e);
        let p = if p.is_absolute() {
            p.to_path_buf()
        } else {
            base.join(p)
        };
        let fname = p
            .file_name()
            .map(|s| s.to_string_lossy().into_owned())
            .with_context(|| format!("plan: dataset `{e}` has no file name"))?;
        let parent = p.parent().unwrap_or(Path::new("/")).to_path_buf();
        if fname.contains(['*', '?']) {
            if parent.to_string_lossy().contains(['*', '?']) {
                bail!("plan: dataset `{e}`: wildcards may only appear in the file name");
            }
            let pat: Vec<char> = fname.chars().collect();
            let mut hits: Vec<PathBuf> = match std::fs::read_dir(&parent) {
                Ok(rd) => rd
                    .filter_map(|d| d.ok())
                    .filter(|d| {
                        let n: Vec<char> = d.file_name().to_string_lossy().chars().collect();
                        glob_match(&pat, &n)
                    })
                    .map(|d| d.path())
                    .collect(),
                Err(_) => Vec::new(),
            };
            hits.sort();
            if hits.is_empty() {
                missing.push(format!("`{e}` matches no file in {}", parent.display()));
            }
            files.extend(hits);
        } else if p.exists() {
            files.push(p);
        } else {
            let with_ext = if p.extension().is_none() {
                p.with_file_name(format!("{fname}.hdf5"))
            } else {
                p.clone()
            };
            if !with_ext.exists() {
                missing.push(format!("`{e}`: no file {}", with_ext.display()));
            }
            files.push(with_ext);
        }
    }
    let mut seen = std::collections::HashSet::new();
    files.retain(|f| seen.insert(f.clone()));
    Ok((files, missing))
}

/// The dataset's name in run folders: the file name without `.hdf5`.
pub fn dataset_stem(path: &Path) -> String {
    let n = path
        .file_name()
        .map_or("dataset".into(), |s| s.to_string_lossy().into_owned());
    n.strip_suffix(".hdf5").map_or(n.clone(), str::to_string)
}

/// The default settings as a TOML table (the key set of [`DacConfig`]).
/// The keys a plan may have. Each value stays a TOML value here and is
/// checked by the `get_*` helpers, whose errors name the key; serde only
/// refuses keys that are not fields ([`unknown_key`] words the error).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PlanKeys {
    out: Option<toml::Value>,
    data_dir: Option<toml::Value>,
    datasets: Option<toml::Value>,
    seeds: Option<toml::Value>,
    preset: Option<toml::Value>,
    env: Option<toml::Value>,
    steps: Option<toml::Value>,
    eval_every: Option<toml::Value>,
    eval_episodes: Option<toml::Value>,
    log_every: Option<toml::Value>,
    finetune_at: Option<toml::Value>,
    buffer_size: Option<toml::Value>,
    threads: Option<toml::Value>,
    cpus_per_task: Option<toml::Value>,
    dac: Option<toml::Value>,
    slurm: Option<toml::Value>,
}

/// The keys of a plan's `[slurm]` table (see [`PlanKeys`]).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SlurmKeys {
    partition: Option<toml::Value>,
    time: Option<toml::Value>,
    mem: Option<toml::Value>,
    extra: Option<toml::Value>,
    job_name: Option<toml::Value>,
    dac: Option<toml::Value>,
}

/// serde's refusal of a key, as one line naming the key and the keys there
/// are: "plan: unknown key `k`{where}{hint}; the keys are a, b, ...".
fn unknown_key(e: toml::de::Error, place: &str, known_dac: &toml::Table) -> anyhow::Error {
    let msg = e.message();
    let Some(rest) = msg.strip_prefix("unknown field `") else {
        return anyhow::anyhow!("plan: {place}{msg}");
    };
    let key = rest.split('`').next().unwrap_or("");
    let keys = rest
        .split_once("expected one of ")
        .map_or(String::new(), |(_, l)| l.replace('`', ""));
    let hint = if place.is_empty() && known_dac.contains_key(key) {
        " (DacConfig settings go in the [dac] table)"
    } else {
        ""
    };
    let place = if place.is_empty() {
        String::new()
    } else {
        format!(" in {place}")
    };
    anyhow::anyhow!("plan: unknown key `{key}`{place}{hint}; the keys are {keys}")
}

fn dac_keys() -> toml::Table {
    toml::Table::try_from(DacConfig::default()).expect("DacConfig is TOML")
}

/// `base` with the `[dac]` values `over` applied; `ctx` names the source.
fn with_overrides(
    base: &DacConfig,
    over: &BTreeMap<String, toml::Value>,
    ctx: &str,
) -> Result<DacConfig> {
    base.with_overrides(over)
        .map_err(|e| anyhow::anyhow!("plan: {ctx}: {e}"))
}

impl Plan {
    /// Reads and expands the plan file `path`.
    pub fn from_file(path: &Path) -> Result<Plan> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("reading the plan {}", path.display()))?;
        let name = path
            .file_stem()
            .map_or("sweep".into(), |s| s.to_string_lossy().into_owned());
        Plan::parse(&text, &name).with_context(|| format!("{}", path.display()))
    }

    /// Parses and expands plan text; `name` is the plan's name.
    pub fn parse(text: &str, name: &str) -> Result<Plan> {
        let top: toml::Table = toml::from_str(text).map_err(|e| {
            let line = e
                .span()
                .map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1);
            match line {
                Some(l) => anyhow::anyhow!("plan: not valid TOML (line {l}): {}", e.message()),
                None => anyhow::anyhow!("plan: not valid TOML: {}", e.message()),
            }
        })?;
        let known = dac_keys();
        let keys: PlanKeys = toml::Value::Table(top)
            .try_into()
            .map_err(|e| unknown_key(e, "", &known))?;
        let out =
            get_str(&keys.out, "out", "")?.context("plan: `out` (the output root) is required")?;
        let out = absolute(Path::new(&out))?;
        let data_dir = get_str(&keys.data_dir, "data_dir", "")?.map(PathBuf::from);
        let entries = get_strs(&keys.datasets, "datasets", "")?
            .context("plan: `datasets` (a list of files, D4RL names or globs) is required")?;
        let seeds: Vec<u64> = match &keys.seeds {
            None => bail!("plan: `seeds` is required (a count like 8, or a list like [0, 1, 2])"),
            Some(toml::Value::Integer(n)) if *n > MAX_SEEDS as i64 => bail!(
                "plan: `seeds = {n}` is more than {MAX_SEEDS} seeds; a plan's cells each train a \
                 whole run"
            ),
            Some(toml::Value::Integer(n)) if *n >= 1 => (0..*n as u64).collect(),
            Some(v @ toml::Value::Array(a)) if !a.is_empty() => {
                let s: Option<Vec<u64>> = a
                    .iter()
                    .map(|x| x.as_integer().filter(|&i| i >= 0).map(|i| i as u64))
                    .collect();
                let s = s.with_context(|| {
                    format!("plan: `seeds` must be a list of non-negative integers, got {v}")
                })?;
                let mut u = s.clone();
                u.sort_unstable();
                u.dedup();
                if u.len() != s.len() {
                    bail!("plan: `seeds` lists a seed twice: {v}");
                }
                s
            }
            Some(v) => bail!(
                "plan: `seeds` must be a positive count or a non-empty list of seeds, got {v}"
            ),
        };
        let env = get_str(&keys.env, "env", "")?
            .map(|e| parse_env(&e).map_err(|err| anyhow::anyhow!("plan: `env`: {err}")))
            .transpose()?;
        let presets = get_strs(&keys.preset, "preset", "")?;
        let protocol = Protocol {
            steps: get_pos(&keys.steps, "steps")?.unwrap_or(DEFAULT_STEPS),
            eval_every: get_pos(&keys.eval_every, "eval_every")?.unwrap_or(DEFAULT_EVAL_EVERY),
            eval_episodes: get_pos(&keys.eval_episodes, "eval_episodes")?
                .map_or(DEFAULT_EVAL_EPISODES, |v| v as usize),
            log_every: get_pos(&keys.log_every, "log_every")?.unwrap_or(DEFAULT_LOG_EVERY),
            finetune_at: get_count(&keys.finetune_at, "finetune_at")?,
            buffer_size: get_pos(&keys.buffer_size, "buffer_size")?,
        };
        if let Some(k) = protocol.finetune_at
            && k >= protocol.steps
        {
            bail!(
                "plan: `finetune_at` {k} must be below `steps` {}: online fine-tuning would never start",
                protocol.steps
            );
        }
        if protocol.buffer_size.is_some() && protocol.finetune_at.is_none() {
            bail!("plan: `buffer_size` is the fine-tuning buffer's: it needs `finetune_at`");
        }
        let threads = get_pos(&keys.threads, "threads")?;
        let cpus = get_pos(&keys.cpus_per_task, "cpus_per_task")?;
        let threads = threads.or(cpus).unwrap_or(1) as usize;
        let cpus_per_task = cpus.map_or(threads, |c| c as usize);

        let slurm = match &keys.slurm {
            None => SlurmOptions::default(),
            Some(v @ toml::Value::Table(_)) => {
                let t: SlurmKeys = v
                    .clone()
                    .try_into()
                    .map_err(|e| unknown_key(e, "[slurm]", &known))?;
                SlurmOptions {
                    partition: get_str(&t.partition, "partition", "[slurm] ")?,
                    time: get_str(&t.time, "time", "[slurm] ")?,
                    mem: get_str(&t.mem, "mem", "[slurm] ")?,
                    extra: get_strs(&t.extra, "extra", "[slurm] ")?.unwrap_or_default(),
                    job_name: get_str(&t.job_name, "job_name", "[slurm] ")?,
                    dac: get_str(&t.dac, "dac", "[slurm] ")?
                        .map(|p| absolute(Path::new(&p)))
                        .transpose()?,
                }
            }
            Some(v) => bail!("plan: `slurm` must be a table ([slurm]), got {v}"),
        };
        if let Some(bad) = slurm.extra.iter().find(|x| !x.starts_with('-')) {
            bail!(
                "plan: [slurm] `extra` entries are sbatch options like \"--qos=long\", got {bad:?}"
            );
        }

        // [dac]: each key a value or a list of values (a grid axis).
        let mut axes: Vec<(String, Vec<toml::Value>)> = Vec::new();
        match &keys.dac {
            None => {}
            Some(toml::Value::Table(t)) => {
                for (k, v) in t {
                    if FIXED_DAC_KEYS.contains(&k.as_str()) {
                        bail!(
                            "plan: [dac] `{k}` cannot be set: obs_dim and act_dim come from the \
                             dataset, total_steps from `steps`"
                        );
                    }
                    if !known.contains_key(k) {
                        let keys: Vec<&str> = known
                            .keys()
                            .map(String::as_str)
                            .filter(|k| !FIXED_DAC_KEYS.contains(k))
                            .collect();
                        bail!(
                            "plan: unknown [dac] setting `{k}`; DacConfig has {}",
                            keys.join(", ")
                        );
                    }
                    let vals = match v {
                        toml::Value::Array(a) if a.is_empty() => {
                            bail!("plan: [dac] `{k}` is an empty list")
                        }
                        toml::Value::Array(a) => a.clone(),
                        other => vec![other.clone()],
                    };
                    for x in &vals {
                        if matches!(x, toml::Value::Array(_) | toml::Value::Table(_)) {
                            bail!(
                                "plan: [dac] `{k}`: a list entry must be a single value, got {x}"
                            );
                        }
                        let one = BTreeMap::from([(k.clone(), x.clone())]);
                        with_overrides(&DacConfig::default(), &one, &format!("[dac] {k} = {x}"))?;
                    }
                    axes.push((k.clone(), vals));
                }
            }
            Some(v) => bail!("plan: `dac` must be a table ([dac]), got {v}"),
        }

        let (files, missing) = resolve_datasets(&entries, data_dir.as_deref())?;
        let preset_axis: Vec<Option<String>> = match &presets {
            None => vec![None],
            Some(ps) => ps
                .iter()
                .map(|p| {
                    preset_key(p).map(|k| Some(k.to_string())).with_context(|| {
                        format!(
                            "plan: unknown preset `{p}` (choose one of {})",
                            PRESETS.join(", ")
                        )
                    })
                })
                .collect::<Result<_>>()?,
        };

        // The grid, seeds fastest.
        let mut combos: Vec<Vec<(String, toml::Value)>> = vec![Vec::new()];
        for (k, vals) in &axes {
            combos = combos
                .iter()
                .flat_map(|c| {
                    vals.iter().map(move |v| {
                        let mut c = c.clone();
                        c.push((k.clone(), v.clone()));
                        c
                    })
                })
                .collect();
        }
        let mut cells = Vec::new();
        for file in &files {
            let stem = dataset_stem(file);
            let task = resolve_task(file, env)?;
            for preset in &preset_axis {
                if let Some(p) = preset
                    && !p.starts_with(&format!("{}-", task.name()))
                {
                    bail!(
                        "plan: preset `{p}` is for another task than dataset {} ({task})",
                        file.display()
                    );
                }
                for combo in &combos {
                    let settings: BTreeMap<String, toml::Value> = combo.iter().cloned().collect();
                    let mut label = stem.clone();
                    if let (Some(p), true) = (preset, preset_axis.len() > 1) {
                        label.push_str(&format!("__preset={p}"));
                    }
                    for ((k, vals), (_, v)) in axes.iter().zip(combo) {
                        if vals.len() > 1 {
                            label.push_str(&format!("__{k}={}", path_safe(&value_text(v))));
                        }
                    }
                    let base = effective_base(file, preset.as_deref());
                    let cfg = with_overrides(&base, &settings, &label)?;
                    cfg.validate()
                        .map_err(|e| anyhow::anyhow!("plan: cell {label}: {e}"))?;
                    for &seed in &seeds {
                        let name = format!("{label}__seed={seed}");
                        cells.push(Cell {
                            index: cells.len(),
                            dir: out.join(&name),
                            name,
                            dataset: file.clone(),
                            env: task,
                            preset: preset.clone(),
                            settings: settings.clone(),
                            seed,
                        });
                    }
                }
            }
        }
        let mut names = std::collections::HashMap::new();
        for c in &cells {
            if let Some(prev) = names.insert(c.name.clone(), c.dataset.clone()) {
                bail!(
                    "plan: two cells share the run folder {} (datasets {} and {}): rename one file",
                    c.name,
                    prev.display(),
                    c.dataset.display()
                );
            }
        }
        if cells.is_empty() && missing.is_empty() {
            bail!("plan: the grid is empty");
        }
        Ok(Plan {
            name: name.to_string(),
            out,
            protocol,
            threads,
            cpus_per_task,
            slurm,
            cells,
            missing,
        })
    }
}

/// What a dataset file is ([`crate::task::identify`]): its Minari metadata
/// when it exists and has some, else its name.
fn identify_file(file: &Path) -> Result<crate::task::DatasetIdentity> {
    if file.exists() {
        crate::data::identify(file)
    } else {
        crate::task::identify(file, None).map_err(|e| anyhow::anyhow!(e))
    }
}

/// The most seeds a plan may ask for.
pub const MAX_SEEDS: usize = 10_000;

/// The task of a dataset file: from its metadata or name, else the plan's
/// `env`.
fn resolve_task(file: &Path, env: Option<Task>) -> Result<Task> {
    let id = identify_file(file)?;
    match (id.task, env) {
        (Some(t), Some(e)) if t != e => bail!(
            "plan: dataset {} is a {t} dataset but `env` is {e} (the task is from {})",
            file.display(),
            id.source
        ),
        (Some(t), _) => parse_env(t.name()),
        (None, Some(e)) => Ok(e),
        (None, None) => bail!(
            "plan: neither Minari metadata nor the file name of dataset {} says its task: set \
             `env` (hopper, walker2d, halfcheetah or antmaze; an antmaze file's name must also \
             say its maze)",
            file.display()
        ),
    }
}

/// The settings `dac train` starts a cell from before `[dac]`: the given
/// preset, else the dataset's (metadata or name), else the defaults.
fn effective_base(file: &Path, preset: Option<&str>) -> DacConfig {
    preset
        .or_else(|| identify_file(file).ok().and_then(|id| id.preset))
        .and_then(DacConfig::preset)
        .unwrap_or_default()
}

impl Cell {
    /// Where the run stands (see [`Status`]).
    pub fn status(&self) -> Result<Status> {
        if self.dir.join("summary.json").exists() {
            return Ok(Status::Finished);
        }
        Ok(match checkpoint::latest_step(&self.dir)? {
            Some(s) => Status::Resume(s),
            None => Status::New,
        })
    }

    /// The cell's `--config` file.
    pub fn config_file(&self) -> PathBuf {
        self.dir.join("cell.toml")
    }

    /// The log `dac train`'s output is appended to.
    pub fn log_file(&self) -> PathBuf {
        self.dir.join("train.log")
    }

    /// The `dac train` arguments of a new run of this cell.
    pub fn train_args(&self, plan: &Plan) -> Vec<OsString> {
        let p = &plan.protocol;
        let mut a: Vec<OsString> = vec!["train".into(), "--dataset".into()];
        a.push(self.dataset.clone().into());
        a.extend(["--env".into(), self.env.name().into()]);
        if let Some(pr) = &self.preset {
            a.extend(["--preset".into(), pr.into()]);
        }
        a.push("--config".into());
        a.push(self.config_file().into());
        for (flag, v) in [
            ("--steps", p.steps.to_string()),
            ("--eval-every", p.eval_every.to_string()),
            ("--eval-episodes", p.eval_episodes.to_string()),
            ("--log-every", p.log_every.to_string()),
            ("--seed", self.seed.to_string()),
            ("--threads", plan.threads.to_string()),
        ] {
            a.extend([flag.into(), v.into()]);
        }
        for (flag, v) in [
            ("--finetune-at", p.finetune_at),
            ("--buffer-size", p.buffer_size),
        ] {
            if let Some(v) = v {
                a.extend([flag.into(), v.to_string().into()]);
            }
        }
        a.push("--out".into());
        a.push(self.dir.clone().into());
        a
    }

    /// The `dac train` arguments that continue this cell's run.
    pub fn resume_args(&self, plan: &Plan) -> Vec<OsString> {
        let mut a: Vec<OsString> = vec!["train".into(), "--out".into()];
        a.push(self.dir.clone().into());
        a.extend([
            "--resume".into(),
            "--threads".into(),
            plan.threads.to_string().into(),
        ]);
        a
    }

    /// The `[dac]` values as the text of `cell.toml`.
    pub fn config_text(&self) -> String {
        let mut s = format!("# [dac] settings of sweep cell {}\n", self.name);
        for (k, v) in &self.settings {
            s.push_str(&format!("{k} = {v}\n"));
        }
        s
    }

    /// The `[dac]` values on one line (`hidden = 32, rho = 1.5`).
    pub fn settings_text(&self) -> String {
        let v: Vec<String> = self
            .settings
            .iter()
            .map(|(k, v)| format!("{k} = {v}"))
            .collect();
        v.join(", ")
    }

    /// The settings `dac train` will record for this cell (`obs_dim` and
    /// `act_dim` as the preset's task has them).
    pub fn expected_config(&self, plan: &Plan) -> Result<DacConfig> {
        let mut c = with_overrides(
            &effective_base(&self.dataset, self.preset.as_deref()),
            &self.settings,
            &self.name,
        )?;
        c.total_steps = plan.protocol.steps;
        Ok(c)
    }

    /// Makes the run folder ready for the executors: writes `cell.toml` for
    /// a run that has not started; for one that has, checks that its
    /// `config.toml` matches the plan (a changed plan would otherwise mix
    /// settings under one name).
    pub fn prepare(&self, plan: &Plan) -> Result<()> {
        std::fs::create_dir_all(&self.dir)
            .with_context(|| format!("creating {}", self.dir.display()))?;
        if self.dir.join("config.toml").exists() && self.status()? != Status::New {
            return self.check_started(plan);
        }
        write_atomic(&self.config_file(), self.config_text().as_bytes())
    }

    /// The differences between a started run's `config.toml` and the plan.
    fn check_started(&self, plan: &Plan) -> Result<()> {
        let saved: RunConfig = read_config(&self.dir)?;
        let r = &saved.run;
        let p = &plan.protocol;
        let mut diffs = Vec::new();
        if dataset_stem(&r.dataset) != dataset_stem(&self.dataset) {
            diffs.push(format!(
                "dataset {} (plan: {})",
                r.dataset.display(),
                self.dataset.display()
            ));
        }
        let pairs = [
            ("steps", r.steps, p.steps),
            ("eval_every", r.eval_every, p.eval_every),
            (
                "eval_episodes",
                r.eval_episodes as u64,
                p.eval_episodes as u64,
            ),
            ("log_every", r.log_every, p.log_every),
            ("seed", r.seed, self.seed),
        ];
        for (k, have, want) in pairs {
            if have != want {
                diffs.push(format!("{k} {have} (plan: {want})"));
            }
        }
        let show = |v: Option<u64>| v.map_or("off".to_string(), |v| v.to_string());
        if r.finetune_at != p.finetune_at {
            diffs.push(format!(
                "finetune_at {} (plan: {})",
                show(r.finetune_at),
                show(p.finetune_at)
            ));
        }
        if p.finetune_at.is_some() {
            let want = p.buffer_size.unwrap_or(DEFAULT_BUFFER_SIZE as u64);
            if r.buffer_size as u64 != want {
                diffs.push(format!("buffer_size {} (plan: {want})", r.buffer_size));
            }
        }
        let mut want = self.expected_config(plan)?;
        want.obs_dim = saved.dac.obs_dim;
        want.act_dim = saved.dac.act_dim;
        let (a, b) = (
            toml::Table::try_from(&saved.dac)?,
            toml::Table::try_from(&want)?,
        );
        for (k, v) in &a {
            if b.get(k) != Some(v) {
                diffs.push(format!(
                    "{k} {v} (plan: {})",
                    b.get(k).map_or("-".into(), |x| x.to_string())
                ));
            }
        }
        if !diffs.is_empty() {
            bail!(
                "{} was started with other settings than the plan: {}; move it away or change `out`",
                self.dir.display(),
                diffs.join(", ")
            );
        }
        Ok(())
    }
}

/// Quotes `s` for a POSIX shell.
pub fn shell_quote(s: &str) -> String {
    if !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_./=+:,@%".contains(c))
    {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

/// A command line as a shell would take it.
pub fn shell_line(exe: &Path, args: &[OsString]) -> String {
    std::iter::once(exe.as_os_str())
        .chain(args.iter().map(|a| a.as_os_str()))
        .map(|a| shell_quote(&a.to_string_lossy()))
        .collect::<Vec<_>>()
        .join(" ")
}

/// The `dac` binary the cells run: this one.
pub fn this_exe() -> Result<PathBuf> {
    std::env::current_exe().context("finding the path of the running dac binary")
}

/// `dac sweep`.
pub fn run(cli: &SweepCli) -> Result<()> {
    let plan = Plan::from_file(&cli.plan)?;
    for m in &plan.missing {
        eprintln!("warning: dataset {m}");
    }
    let executing = !cli.dry_run;
    if executing && !plan.missing.is_empty() {
        bail!(
            "{} dataset {} of the plan {} no file (listed above)",
            plan.missing.len(),
            if plan.missing.len() == 1 {
                "entry"
            } else {
                "entries"
            },
            if plan.missing.len() == 1 {
                "names"
            } else {
                "name"
            }
        );
    }
    if cli.slurm {
        return slurm::run(&plan, cli.dry_run);
    }
    match cli.local {
        Some(0) => bail!("--local N needs at least one worker"),
        Some(n) if executing => local::run(&plan, n),
        _ if executing => bail!(
            "choose an executor: --local N (workers on this machine) or --slurm; --dry-run prints the commands"
        ),
        _ => {
            dry_run(&plan)?;
            Ok(())
        }
    }
}

/// Prints every cell's status and command without running anything.
pub fn dry_run(plan: &Plan) -> Result<()> {
    let exe = this_exe()?;
    println!(
        "{} cells into {} ({} steps, eval every {} x {} episodes)",
        plan.cells.len(),
        plan.out.display(),
        plan.protocol.steps,
        plan.protocol.eval_every,
        plan.protocol.eval_episodes
    );
    for c in &plan.cells {
        let status = c.status()?;
        if status != Status::New
            && c.dir.join("config.toml").exists()
            && let Err(e) = c.check_started(plan)
        {
            println!("# {} [refused: {e}]", c.name);
            continue;
        }
        let (what, args) = match status {
            Status::Finished => ("finished", None),
            Status::Resume(s) => ("resume", Some((s, c.resume_args(plan)))),
            Status::New => ("new", Some((0, c.train_args(plan)))),
        };
        match args {
            None => println!("# {} [{what}: skipped]", c.name),
            Some((s, a)) => {
                if what == "resume" {
                    println!("# {} [{what} from step {s}]", c.name);
                } else {
                    let preset = c
                        .preset
                        .clone()
                        .or_else(|| preset_key(&c.dataset.to_string_lossy()).map(str::to_string))
                        .unwrap_or_else(|| "default".into());
                    let mut line = format!("# {} [{what}] preset {preset}", c.name);
                    if !c.settings.is_empty() {
                        line.push_str(&format!("; {}", c.settings_text()));
                    }
                    println!("{line}");
                }
                println!("{}", shell_line(&exe, &a));
            }
        }
    }
    Ok(())
}
