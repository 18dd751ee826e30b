//! The plan file of `dac sweep` and its parsing into a [`Plan`]: the keys
//! (see the module docs of [`crate::sweep`]), their types and ranges, the
//! dataset entries (files, D4RL names, globs, Minari folders), the grid of
//! cells and what each cell's dataset is.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use serde::Deserialize;

use super::{Cell, Plan, SlurmOptions};
use crate::dac::DacConfig;
use crate::task::Task;
use crate::task::names::{PRESETS, preset_key};
use crate::train::protocol::{KEYS, Key, ProtocolArgs, Spelling};
use crate::train::settings::parse_env;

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
    let mut keys = rest
        .split_once("expected one of ")
        .map_or(String::new(), |(_, l)| l.replace('`', ""));
    if place.is_empty() {
        // The protocol's keys are taken out before serde sees the table.
        let protocol: Vec<&str> = plan_protocol_keys().map(|k| k.name).collect();
        keys = format!("{keys}, {}", protocol.join(", "));
    }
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
pub(super) fn with_overrides(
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

    /// Parses and expands plan text; `name` is the plan's name. The steps:
    /// the TOML and its keys, the output root and datasets, the seeds, the
    /// protocol ([`ProtocolArgs::resolve`], as `dac train` checks it), the
    /// workers, `[slurm]`, the `[dac]` axes, the preset axis, then the
    /// grid of cells and the check that no two share a folder.
    pub fn parse(text: &str, name: &str) -> Result<Plan> {
        let known = dac_keys();
        let mut table = parse_toml(text)?;
        let mut given = ProtocolArgs::default();
        for k in plan_protocol_keys() {
            let v = table.remove(k.name);
            let v = if k.positive {
                get_pos(&v, k.name)?
            } else {
                get_count(&v, k.name)?
            };
            if let Some(v) = v {
                given.give(k.name, v);
            }
        }
        let keys: PlanKeys = toml::Value::Table(table)
            .try_into()
            .map_err(|e| unknown_key(e, "", &known))?;
        let out =
            get_str(&keys.out, "out", "")?.context("plan: `out` (the output root) is required")?;
        let out = absolute(Path::new(&out))?;
        let data_dir = get_str(&keys.data_dir, "data_dir", "")?.map(PathBuf::from);
        let entries = get_strs(&keys.datasets, "datasets", "")?
            .context("plan: `datasets` (a list of files, D4RL names or globs) is required")?;
        let seeds = parse_seeds(&keys.seeds)?;
        let env = get_str(&keys.env, "env", "")?
            .map(|e| parse_env(&e).map_err(|err| anyhow::anyhow!("plan: `env`: {err}")))
            .transpose()?;
        let protocol = given
            .resolve(Spelling::Key)
            .map_err(|e| anyhow::anyhow!("plan: {e}"))?;
        let threads = get_pos(&keys.threads, "threads")?;
        let cpus = get_pos(&keys.cpus_per_task, "cpus_per_task")?;
        let threads = threads.or(cpus).unwrap_or(1) as usize;
        let cpus_per_task = cpus.map_or(threads, |c| c as usize);
        let slurm = parse_slurm(&keys.slurm, &known)?;
        let axes = parse_axes(&keys.dac, &known)?;
        let presets = parse_presets(&get_strs(&keys.preset, "preset", "")?)?;
        let (files, missing) = resolve_datasets(&entries, data_dir.as_deref())?;
        let grid = Grid {
            out: &out,
            env,
            presets: &presets,
            axes: &axes,
            seeds: &seeds,
        };
        grid.check_size(files.len())?;
        grid.check_distinct()?;
        let mut cells = Vec::new();
        for file in &files {
            grid.cells_of(file, &mut cells)?;
        }
        check_unique_names(&cells)?;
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

/// The plan text as a TOML table; a syntax error names its line.
fn parse_toml(text: &str) -> Result<toml::Table> {
    toml::from_str(text).map_err(|e| {
        let line = e
            .span()
            .map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1);
        match line {
            Some(l) => anyhow::anyhow!("plan: not valid TOML (line {l}): {}", e.message()),
            None => anyhow::anyhow!("plan: not valid TOML: {}", e.message()),
        }
    })
}

/// `seeds`: a count `n` (0..n) or a list of distinct seeds.
fn parse_seeds(v: &Option<toml::Value>) -> Result<Vec<u64>> {
    Ok(match v {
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
        Some(v) => {
            bail!("plan: `seeds` must be a positive count or a non-empty list of seeds, got {v}")
        }
    })
}

/// A plan's protocol keys: every protocol key but the seed (each cell's),
/// typed by [`Plan::parse`] and resolved (defaults, checks) by
/// [`ProtocolArgs::resolve`].
fn plan_protocol_keys() -> impl Iterator<Item = &'static Key> {
    KEYS.iter().filter(|k| k.name != "seed")
}

/// The `[slurm]` table.
fn parse_slurm(v: &Option<toml::Value>, known: &toml::Table) -> Result<SlurmOptions> {
    let slurm = match v {
        None => SlurmOptions::default(),
        Some(v @ toml::Value::Table(_)) => {
            let t: SlurmKeys = v
                .clone()
                .try_into()
                .map_err(|e| unknown_key(e, "[slurm]", known))?;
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
        bail!("plan: [slurm] `extra` entries are sbatch options like \"--qos=long\", got {bad:?}");
    }
    Ok(slurm)
}

/// `[dac]`: each key a value or a list of values (a grid axis), every
/// value checked on the default settings so the error names the key.
fn parse_axes(
    v: &Option<toml::Value>,
    known: &toml::Table,
) -> Result<Vec<(String, Vec<toml::Value>)>> {
    let mut axes: Vec<(String, Vec<toml::Value>)> = Vec::new();
    match v {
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
                        bail!("plan: [dac] `{k}`: a list entry must be a single value, got {x}");
                    }
                    let one = BTreeMap::from([(k.clone(), x.clone())]);
                    with_overrides(&DacConfig::default(), &one, &format!("[dac] {k} = {x}"))?;
                }
                axes.push((k.clone(), vals));
            }
        }
        Some(v) => bail!("plan: `dac` must be a table ([dac]), got {v}"),
    }
    Ok(axes)
}

/// The preset axis: `[None]` (each dataset's own) or the listed presets.
fn parse_presets(presets: &Option<Vec<String>>) -> Result<Vec<Option<String>>> {
    Ok(match presets {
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
    })
}

/// What every dataset's cells are made of.
struct Grid<'a> {
    out: &'a Path,
    env: Option<Task>,
    presets: &'a [Option<String>],
    axes: &'a [(String, Vec<toml::Value>)],
    seeds: &'a [u64],
}

impl Grid<'_> {
    /// Fails when the grid over `files` datasets would have more than
    /// [`MAX_CELLS`] cells, counted before any is made.
    fn check_size(&self, files: usize) -> Result<()> {
        let mut counts = [files, self.presets.len(), self.seeds.len()]
            .into_iter()
            .chain(self.axes.iter().map(|(_, v)| v.len()));
        let cells = counts.try_fold(1usize, |a, n| a.checked_mul(n));
        if cells.is_none_or(|c| c > MAX_CELLS) {
            let axes: Vec<String> = self
                .axes
                .iter()
                .map(|(k, v)| format!("{} {k}", v.len()))
                .collect();
            bail!(
                "plan: the grid has {} cells ({files} datasets x {} presets x {} seeds{}{}), more \
                 than the {MAX_CELLS} one sweep runs; split it into several plans",
                cells.map_or("too many".to_string(), |c| c.to_string()),
                self.presets.len(),
                self.seeds.len(),
                if axes.is_empty() { "" } else { " x " },
                axes.join(" x ")
            );
        }
        Ok(())
    }

    /// Fails when a list names one value twice (`rho = [1, 1.0]`, a preset
    /// listed twice): its cells would be one run folder.
    fn check_distinct(&self) -> Result<()> {
        for (k, vals) in self.axes {
            for (i, a) in vals.iter().enumerate() {
                if let Some(b) = vals[..i].iter().find(|b| value_text(b) == value_text(a)) {
                    bail!(
                        "plan: `[dac] {k}` lists {} twice ({b} and {a}): each value of a list \
                         is its own cells",
                        value_text(a)
                    );
                }
            }
        }
        for (i, p) in self.presets.iter().enumerate() {
            if let Some(p) = p
                && self.presets[..i].contains(&Some(p.clone()))
            {
                bail!("plan: `preset` lists {p} twice");
            }
        }
        Ok(())
    }

    /// The product of the `[dac]` axes, the last varying fastest.
    fn combos(&self) -> Vec<Vec<(String, toml::Value)>> {
        let mut combos: Vec<Vec<(String, toml::Value)>> = vec![Vec::new()];
        for (k, vals) in self.axes {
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
        combos
    }

    /// Appends the cells of dataset `file` (presets x axes x seeds, seeds
    /// fastest), each cell's settings validated.
    fn cells_of(&self, file: &Path, cells: &mut Vec<Cell>) -> Result<()> {
        let combos = self.combos();
        let stem = dataset_stem(file);
        let task = resolve_task(file, self.env)?;
        for preset in self.presets {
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
                if let (Some(p), true) = (preset, self.presets.len() > 1) {
                    label.push_str(&format!("__preset={p}"));
                }
                for ((k, vals), (_, v)) in self.axes.iter().zip(combo) {
                    if vals.len() > 1 {
                        label.push_str(&format!("__{k}={}", path_safe(&value_text(v))));
                    }
                }
                let base = effective_base(file, preset.as_deref());
                let cfg = with_overrides(&base, &settings, &label)?;
                cfg.validate()
                    .map_err(|e| anyhow::anyhow!("plan: cell {label}: {e}"))?;
                for &seed in self.seeds {
                    let name = format!("{label}__seed={seed}");
                    cells.push(Cell {
                        index: cells.len(),
                        dir: self.out.join(&name),
                        name,
                        dataset: file.to_path_buf(),
                        env: task,
                        preset: preset.clone(),
                        settings: settings.clone(),
                        seed,
                    });
                }
            }
        }
        Ok(())
    }
}

/// Two cells may not share a run folder (two files of one name in
/// different folders would).
fn check_unique_names(cells: &[Cell]) -> Result<()> {
    let mut names = std::collections::HashMap::new();
    for c in cells {
        if let Some(prev) = names.insert(c.name.clone(), c.dataset.clone()) {
            bail!(
                "plan: two cells share the run folder {} (datasets {} and {}): rename one file",
                c.name,
                prev.display(),
                c.dataset.display()
            );
        }
    }
    Ok(())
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

/// The most cells one plan may have (datasets x presets x axes x seeds):
/// each trains a whole run, so more is a typo or a grid to split.
pub const MAX_CELLS: usize = 10_000;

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
             `env` (hopper, walker2d, halfcheetah, antmaze, pen or kitchen; an antmaze file's name must also \
             say its maze)",
            file.display()
        ),
    }
}

/// The settings `dac train` starts a cell from before `[dac]`: the given
/// preset, else the dataset's (metadata or name), else the defaults.
pub(super) fn effective_base(file: &Path, preset: Option<&str>) -> DacConfig {
    preset
        .or_else(|| identify_file(file).ok().and_then(|id| id.preset))
        .and_then(DacConfig::preset)
        .unwrap_or_default()
}
