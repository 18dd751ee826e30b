//! D4RL-layout HDF5 files, read and written.
//!
//! A D4RL file holds one row per environment step, episodes back to back:
//!
//! | key | dtype | shape |
//! |---|---|---|
//! | `observations` | float32 | (N, obs_dim) |
//! | `actions` | float32 | (N, act_dim) |
//! | `rewards` | float32 | (N,) |
//! | `terminals` | bool (h5py's enum FALSE=0, TRUE=1) | (N,) |
//! | `timeouts` | bool | (N,) |
//! | `next_observations` | float32 | (N, obs_dim), optional |
//! | `infos/qpos`, `infos/qvel` | float32 | (N, nq), (N, nv), optional |
//! | `metadata/*` | scalars, strings or arrays | optional |
//!
//! [`load`] accepts other numeric dtypes (float64 rewards, 0/1 integer or
//! float flags) and `(N, 1)` columns; it checks every row count against
//! `observations` and rejects NaN or infinite values, naming key and row.
//! [`write`] produces exactly the dtypes above, gzip-compressed (level 4,
//! h5py's default for `compression="gzip"`).

use std::path::Path;

use anyhow::{Result, bail};
use hdf5::types::VarLenUnicode;

use super::h5;

/// The per-step arrays of an offline dataset, as stored (row-major).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RawDataset {
    /// Observation size.
    pub obs_dim: usize,
    /// Action size.
    pub act_dim: usize,
    /// Number of steps N.
    pub len: usize,
    /// (N, obs_dim).
    pub observations: Vec<f32>,
    /// (N, act_dim).
    pub actions: Vec<f32>,
    /// (N,).
    pub rewards: Vec<f32>,
    /// (N,): the episode ended in a terminal state (no bootstrap).
    pub terminals: Vec<bool>,
    /// (N,): the episode was cut by the time limit after this step.
    pub timeouts: Vec<bool>,
    /// (N, obs_dim) when the file stores it.
    pub next_observations: Option<Vec<f32>>,
    /// Where the next state of step i comes from in the Q-learning view.
    pub next_obs_source: NextObsSource,
}

impl RawDataset {
    /// Undiscounted returns (sums of rewards) of the episodes that end with
    /// a terminal or a timeout, in order; rows after the last such flag
    /// belong to an unfinished episode and are left out.
    pub fn episode_returns(&self) -> Vec<f64> {
        let mut out = Vec::new();
        let mut acc = 0.0f64;
        for i in 0..self.len {
            acc += self.rewards[i] as f64;
            if self.terminals[i] || self.timeouts[i] {
                out.push(acc);
                acc = 0.0;
            }
        }
        out
    }
}

/// Where the Q-learning view takes the next state of step i from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum NextObsSource {
    /// `observations[i + 1]`, as D4RL's `qlearning_dataset` does (the file's
    /// `next_observations`, if any, is not used); the last row is dropped.
    #[default]
    FollowingRow,
    /// `next_observations[i]` (Minari episodes, which store the final state).
    Stored,
}

/// A matrix with one row per step, for the optional `infos/*` entries.
#[derive(Clone, Debug, PartialEq)]
pub struct Columns {
    /// Columns per row.
    pub cols: usize,
    /// Row-major values, `len * cols` of them.
    pub data: Vec<f32>,
}

/// A `metadata/*` entry.
#[derive(Clone, Debug, PartialEq)]
pub enum MetaValue {
    /// A UTF-8 string (h5py reads it as `bytes`/`str`).
    Str(String),
    /// A float64 scalar.
    F64(f64),
    /// An int64 scalar.
    I64(i64),
    /// A float32 vector.
    F32s(Vec<f32>),
    /// A float32 matrix of shape (rows, cols), row-major (D4RL stores
    /// policy weights this way, e.g. `metadata/policy/fc0/weight`).
    F32Mat {
        /// Rows.
        rows: usize,
        /// Columns.
        cols: usize,
        /// `rows * cols` values, row-major.
        data: Vec<f32>,
    },
}

/// What the writer adds beside the main arrays.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Extras {
    /// `infos/qpos`, one row per step.
    pub qpos: Option<Columns>,
    /// `infos/qvel`, one row per step.
    pub qvel: Option<Columns>,
    /// `metadata/<key>` entries; a key may hold `/` for nested groups.
    pub metadata: Vec<(String, MetaValue)>,
}

/// A file whose `metadata/` holds this key (written by
/// [`RawDataset`]s that came from arrays with their own next states, as
/// the Python API's `Dataset.from_arrays` makes) keeps its
/// `next_observations` as the next states ([`NextObsSource::Stored`]);
/// D4RL's files do not have it and take the following row.
pub const STORED_NEXT_KEY: &str = "next_observations_stored";

/// Reads a D4RL-layout file.
pub fn load(path: &Path) -> Result<RawDataset> {
    read(&h5::open(path)?, path)
}

/// Reads the D4RL-layout file `file`, opened from `path` (named in
/// errors).
pub fn read(file: &hdf5::File, path: &Path) -> Result<RawDataset> {
    let p = path.display();
    let key = |k: &str| format!("{p}: key '{k}'");

    let (obs_dim, observations) = h5::read_matrix(file, "observations", &key("observations"))?;
    if obs_dim == 0 {
        bail!("{}: has zero columns", key("observations"));
    }
    let len = observations.len() / obs_dim;
    if len == 0 {
        bail!("{p}: the dataset is empty (key 'observations' has 0 rows)");
    }
    let (act_dim, actions) = h5::read_matrix(file, "actions", &key("actions"))?;
    check_rows(&key("actions"), actions.len(), act_dim, len)?;
    let rewards = h5::read_column(file, "rewards", &key("rewards"))?;
    check_rows(&key("rewards"), rewards.len(), 1, len)?;
    let terminals = h5::read_flag_column(file, "terminals", &key("terminals"))?;
    check_rows(&key("terminals"), terminals.len(), 1, len)?;
    let timeouts = if h5::has(file, "timeouts") {
        let t = h5::read_flag_column(file, "timeouts", &key("timeouts"))?;
        check_rows(&key("timeouts"), t.len(), 1, len)?;
        t
    } else {
        vec![false; len]
    };
    let next_observations = if h5::has(file, "next_observations") {
        let (c, v) = h5::read_matrix(file, "next_observations", &key("next_observations"))?;
        if c != obs_dim {
            bail!(
                "{}: {c} columns, but observations have {obs_dim}",
                key("next_observations")
            );
        }
        check_rows(&key("next_observations"), v.len(), c, len)?;
        Some(v)
    } else {
        None
    };
    let raw = RawDataset {
        obs_dim,
        act_dim,
        len,
        observations,
        actions,
        rewards,
        terminals,
        timeouts,
        next_obs_source: if next_observations.is_some()
            && h5::has(file, &format!("metadata/{STORED_NEXT_KEY}"))
        {
            NextObsSource::Stored
        } else {
            NextObsSource::FollowingRow
        },
        next_observations,
    };
    check_finite(&raw, &p.to_string())?;
    Ok(raw)
}

fn check_rows(what: &str, n: usize, cols: usize, len: usize) -> Result<()> {
    if cols == 0 {
        bail!("{what}: has zero columns");
    }
    if n / cols != len {
        bail!("{what}: {} rows, but observations have {len}", n / cols);
    }
    Ok(())
}

/// Rejects NaN or infinite values, naming the key and the first bad row.
pub fn check_finite(raw: &RawDataset, file: &str) -> Result<()> {
    let mut arrays = vec![
        ("observations", raw.obs_dim, &raw.observations),
        ("actions", raw.act_dim, &raw.actions),
        ("rewards", 1, &raw.rewards),
    ];
    if let Some(n) = &raw.next_observations {
        arrays.push(("next_observations", raw.obs_dim, n));
    }
    for (name, cols, v) in arrays {
        if let Some(i) = v.iter().position(|x| !x.is_finite()) {
            bail!(
                "{file}: key '{name}': row {} column {} is {} (expected finite numbers)",
                i / cols,
                i % cols,
                v[i]
            );
        }
    }
    Ok(())
}

/// Writes `raw` (and `extras`) as a D4RL-layout file, replacing `path`.
/// Sizes are checked first; the dtypes are those in the module table.
pub fn write(path: &Path, raw: &RawDataset, extras: &Extras) -> Result<()> {
    let p = path.display();
    let n = raw.len;
    let sizes = [
        ("observations", raw.observations.len(), n * raw.obs_dim),
        ("actions", raw.actions.len(), n * raw.act_dim),
        ("rewards", raw.rewards.len(), n),
        ("terminals", raw.terminals.len(), n),
        ("timeouts", raw.timeouts.len(), n),
    ];
    for (name, got, want) in sizes {
        if got != want {
            bail!("{p}: cannot write '{name}': {got} values, expected {want}");
        }
    }
    if let Some(v) = &raw.next_observations
        && v.len() != n * raw.obs_dim
    {
        bail!(
            "{p}: cannot write 'next_observations': {} values, expected {}",
            v.len(),
            n * raw.obs_dim
        );
    }
    for (name, c) in [("infos/qpos", &extras.qpos), ("infos/qvel", &extras.qvel)] {
        if let Some(c) = c
            && c.data.len() != n * c.cols
        {
            bail!(
                "{p}: cannot write '{name}': {} values, expected {}",
                c.data.len(),
                n * c.cols
            );
        }
    }

    hdf5::silence_errors(true);
    let what = format!("{p}: writing");
    let err = |e| h5::h5_error(&what, e);
    let file = hdf5::File::create(path).map_err(err)?;
    write_f32(&file, "observations", &raw.observations, n, raw.obs_dim).map_err(err)?;
    write_f32(&file, "actions", &raw.actions, n, raw.act_dim).map_err(err)?;
    write_f32(&file, "rewards", &raw.rewards, n, 0).map_err(err)?;
    write_bool(&file, "terminals", &raw.terminals).map_err(err)?;
    write_bool(&file, "timeouts", &raw.timeouts).map_err(err)?;
    if let Some(v) = &raw.next_observations {
        write_f32(&file, "next_observations", v, n, raw.obs_dim).map_err(err)?;
    }
    if extras.qpos.is_some() || extras.qvel.is_some() {
        let infos = file.create_group("infos").map_err(err)?;
        for (name, c) in [("qpos", &extras.qpos), ("qvel", &extras.qvel)] {
            if let Some(c) = c {
                write_f32(&infos, name, &c.data, n, c.cols).map_err(err)?;
            }
        }
    }
    if !extras.metadata.is_empty() {
        let meta = file.create_group("metadata").map_err(err)?;
        for (key, value) in &extras.metadata {
            write_meta(&meta, key, value)
                .map_err(|e| h5::h5_error(&format!("{p}: writing metadata/{key}"), e))?;
        }
    }
    file.close().map_err(err)?;
    Ok(())
}

/// `cols == 0` writes a rank-1 `(rows,)` dataset.
fn write_f32(g: &hdf5::Group, name: &str, v: &[f32], rows: usize, cols: usize) -> hdf5::Result<()> {
    let b = g.new_dataset::<f32>();
    // A zero-row chunked dataset cannot be made; compress only real data.
    let b = if rows > 0 { b.deflate(4) } else { b };
    let ds = if cols == 0 {
        b.shape(rows).create(name)?
    } else {
        b.shape((rows, cols)).create(name)?
    };
    if !v.is_empty() {
        ds.write_raw(v)?;
    }
    Ok(())
}

fn write_bool(g: &hdf5::Group, name: &str, v: &[bool]) -> hdf5::Result<()> {
    let b = g.new_dataset::<bool>();
    let b = if v.is_empty() { b } else { b.deflate(4) };
    let ds = b.shape(v.len()).create(name)?;
    if !v.is_empty() {
        ds.write_raw(v)?;
    }
    Ok(())
}

fn write_meta(meta: &hdf5::Group, key: &str, value: &MetaValue) -> hdf5::Result<()> {
    // Nested keys (`policy/fc0/weight`) get their groups made on the way.
    let mut group = meta.clone();
    let mut parts: Vec<&str> = key.split('/').filter(|s| !s.is_empty()).collect();
    let leaf = parts.pop().unwrap_or("value");
    for part in parts {
        group = if group.link_exists(part) {
            group.group(part)?
        } else {
            group.create_group(part)?
        };
    }
    match value {
        MetaValue::Str(s) => {
            let v: VarLenUnicode = s
                .parse()
                .map_err(|_| hdf5::Error::from("string holds a NUL byte"))?;
            group
                .new_dataset::<VarLenUnicode>()
                .create(leaf)?
                .write_scalar(&v)
        }
        MetaValue::F64(x) => group.new_dataset::<f64>().create(leaf)?.write_scalar(x),
        MetaValue::I64(x) => group.new_dataset::<i64>().create(leaf)?.write_scalar(x),
        MetaValue::F32s(v) => {
            let ds = group.new_dataset::<f32>().shape(v.len()).create(leaf)?;
            if v.is_empty() {
                Ok(())
            } else {
                ds.write_raw(v)
            }
        }
        MetaValue::F32Mat { rows, cols, data } => {
            if data.len() != rows * cols {
                return Err(hdf5::Error::from("matrix size does not match its shape"));
            }
            let ds = group
                .new_dataset::<f32>()
                .shape((*rows, *cols))
                .create(leaf)?;
            if data.is_empty() {
                Ok(())
            } else {
                ds.write_raw(data)
            }
        }
    }
}

/// The simulator states a D4RL-layout file may carry: `infos/qpos` and
/// `infos/qvel` (and antmaze's `infos/goal`), read as `f64` whatever their
/// stored float type.
#[derive(Clone, Debug, PartialEq)]
pub struct States {
    /// Positions per row.
    pub nq: usize,
    /// Velocities per row.
    pub nv: usize,
    /// (N, nq), row-major.
    pub qpos: Vec<f64>,
    /// (N, nv), row-major.
    pub qvel: Vec<f64>,
    /// (N, 2), antmaze's goal per row, when stored.
    pub goal: Option<Vec<f64>>,
    /// Whether the states are stored as float32 (so a state put back is
    /// the recorded one rounded to about 7 digits).
    pub f32_stored: bool,
}

/// Reads the states of a D4RL-layout file with `rows` rows; `None` when
/// it has no `infos/qpos` and `infos/qvel`.
pub fn read_states(path: &Path, rows: usize) -> Result<Option<States>> {
    let file = h5::open(path)?;
    if !h5::has(&file, "infos/qpos") || !h5::has(&file, "infos/qvel") {
        return Ok(None);
    }
    let p = path.display();
    let read = |name: &str| -> Result<(usize, Vec<f64>, bool)> {
        let what = format!("{p}: key '{name}'");
        let ds = h5::dataset(&file, name, &what)?;
        let f32_stored = ds.dtype().map(|t| t.size() == 4).unwrap_or(false);
        let shape = ds.shape();
        let cols = match shape.as_slice() {
            [r, c] if *r == rows => *c,
            s => bail!("{what}: shape {s:?}, expected ({rows}, columns)"),
        };
        h5::check_declared(&ds, &what, 8)?;
        let v = ds.read_raw::<f64>().map_err(|e| h5::h5_error(&what, e))?;
        if let Some(i) = v.iter().position(|x| !x.is_finite()) {
            bail!("{what}: row {} has a non-finite value", i / cols.max(1));
        }
        Ok((cols, v, f32_stored))
    };
    let (nq, qpos, f1) = read("infos/qpos")?;
    let (nv, qvel, f2) = read("infos/qvel")?;
    let goal = if h5::has(&file, "infos/goal") {
        let (c, g, _) = read("infos/goal")?;
        if c != 2 {
            bail!("{p}: key 'infos/goal' has {c} columns, expected 2");
        }
        Some(g)
    } else {
        None
    };
    Ok(Some(States {
        nq,
        nv,
        qpos,
        qvel,
        goal,
        f32_stored: f1 || f2,
    }))
}
