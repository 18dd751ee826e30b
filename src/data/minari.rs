//! Minari datasets (the Gymnasium-era re-creations of D4RL), read into the
//! same per-step arrays as a D4RL file.
//!
//! A Minari dataset is a folder whose `data/main_data.hdf5` holds one group
//! per episode, `episode_<id>`, each with
//! `observations` (T + 1 rows: the final state is stored), `actions` (T),
//! `rewards` (T), `terminations` (T, bool) and `truncations` (T, bool).
//! Episodes are concatenated in id order; step t of an episode becomes
//! `observations = obs[t]`, `next_observations = obs[t + 1]`,
//! `terminals = terminations[t]`, `timeouts = truncations[t]`, and the
//! Q-learning view takes s' from the stored next observation. Rows named
//! in later error messages (NaN, actions out of range) count steps across
//! the episodes in that order.
//!
//! Dictionary observations (a group instead of a dataset) are flattened to
//! `[achieved_goal, observation]` when `achieved_goal` is one array, which
//! for the antmaze datasets gives D4RL's 29-dimensional layout (x, y, then
//! the rest of qpos and qvel; `desired_goal` is left out, as D4RL left the
//! goal out). Any other dictionary (the kitchen's, whose goals are
//! dictionaries of tasks) is flattened as Minari and gymnasium flatten a
//! `Dict` space: every array, keys sorted at every level
//! (`achieved_goal/kettle`, ..., `desired_goal/...`, `observation`).

use std::path::{Path, PathBuf};

use anyhow::{Result, anyhow, bail};

use super::d4rl::{NextObsSource, RawDataset, check_finite};
use super::h5;
use crate::task::minari::{AttrValue, MinariMetadata};

/// The HDF5 file of a Minari dataset given its folder (or the file itself).
pub fn data_file(path: &Path) -> PathBuf {
    if path.is_dir() {
        let nested = path.join("data").join("main_data.hdf5");
        if nested.exists() {
            nested
        } else {
            path.join("main_data.hdf5")
        }
    } else {
        path.to_path_buf()
    }
}

/// The Minari metadata of the dataset at `path` (folder or
/// `main_data.hdf5`): `data/metadata.json` if it exists, else the
/// attributes of `main_data.hdf5` that older Minari versions wrote; `None`
/// when neither has any (see [`crate::task::minari`] for the keys). A
/// garbled file is an error naming it.
pub fn metadata(path: &Path) -> Result<Option<MinariMetadata>> {
    if let Some(json) = MinariMetadata::json_path(path) {
        return MinariMetadata::read_json(&json)
            .map(Some)
            .map_err(|e| anyhow!(e));
    }
    let file = data_file(path);
    if !file.is_file() {
        return Ok(None);
    }
    // A file HDF5 cannot open has no metadata to give; reading its arrays
    // reports what is wrong with it.
    let Ok(f) = h5::open(&file) else {
        return Ok(None);
    };
    if !is_minari(&f) {
        return Ok(None);
    }
    let mut attrs = Vec::new();
    for name in f.attr_names().unwrap_or_default() {
        let Ok(a) = f.attr(&name) else { continue };
        let value = if let Ok(s) = a.read_scalar::<hdf5::types::VarLenUnicode>() {
            AttrValue::Text(s.as_str().to_string())
        } else if let Ok(s) = a.read_scalar::<hdf5::types::VarLenAscii>() {
            AttrValue::Text(s.as_str().to_string())
        } else if let Ok(x) = a.read_scalar::<f64>() {
            AttrValue::Number(x)
        } else {
            continue;
        };
        attrs.push((name, value));
    }
    MinariMetadata::from_attrs(&file, &attrs).map_err(|e| anyhow!(e))
}

/// Whether an open file looks like Minari's layout (episode groups, no
/// top-level `observations`).
pub fn is_minari(file: &hdf5::File) -> bool {
    !h5::has(file, "observations")
        && file
            .member_names()
            .map(|names| names.iter().any(|n| n.starts_with("episode_")))
            .unwrap_or(false)
}

/// Reads a Minari dataset (folder or `main_data.hdf5`).
pub fn load(path: &Path) -> Result<RawDataset> {
    let path = data_file(path);
    read(&h5::open(&path)?, &path)
}

/// Reads the Minari data file `file`, opened from `path` (its
/// `main_data.hdf5`, named in errors).
pub fn read(file: &hdf5::File, path: &Path) -> Result<RawDataset> {
    let p = path.display().to_string();
    let names = file.member_names().map_err(|e| h5::h5_error(&p, e))?;
    let mut episodes: Vec<(u64, String)> = names
        .into_iter()
        .filter_map(|n| {
            n.strip_prefix("episode_")
                .and_then(|id| id.parse().ok())
                .map(|id| (id, n.clone()))
        })
        .collect();
    if episodes.is_empty() {
        bail!("{p}: no episode_* groups (not a Minari dataset?)");
    }
    episodes.sort();

    let mut raw = RawDataset {
        next_obs_source: NextObsSource::Stored,
        ..Default::default()
    };
    let mut next = Vec::new();
    for (_, name) in &episodes {
        let g = file
            .group(name)
            .map_err(|e| h5::h5_error(&format!("{p}: {name}"), e))?;
        let what = |k: &str| format!("{p}: {name}/{k}");
        let (od, obs) = read_observations(&g, &what("observations"))?;
        let (ad, actions) = h5::read_matrix(&g, "actions", &what("actions"))?;
        let t = actions.len().checked_div(ad).unwrap_or(0);
        if od == 0 || ad == 0 || t == 0 {
            bail!("{}: empty episode", what("actions"));
        }
        if obs.len() / od != t + 1 {
            bail!(
                "{}: {} rows, expected {} (one more than actions)",
                what("observations"),
                obs.len() / od,
                t + 1
            );
        }
        if raw.len == 0 {
            raw.obs_dim = od;
            raw.act_dim = ad;
        } else if (od, ad) != (raw.obs_dim, raw.act_dim) {
            bail!(
                "{p}: {name} has sizes ({od}, {ad}), earlier episodes ({}, {})",
                raw.obs_dim,
                raw.act_dim
            );
        }
        let rewards = h5::read_column(&g, "rewards", &what("rewards"))?;
        let terms = h5::read_flag_column(&g, "terminations", &what("terminations"))?;
        let truncs = h5::read_flag_column(&g, "truncations", &what("truncations"))?;
        for (k, n) in [
            ("rewards", rewards.len()),
            ("terminations", terms.len()),
            ("truncations", truncs.len()),
        ] {
            if n != t {
                bail!("{}: {n} rows, but actions have {t}", what(k));
            }
        }
        raw.observations.extend_from_slice(&obs[..t * od]);
        next.extend_from_slice(&obs[od..]);
        raw.actions.extend_from_slice(&actions);
        raw.rewards.extend_from_slice(&rewards);
        raw.terminals.extend_from_slice(&terms);
        raw.timeouts.extend_from_slice(&truncs);
        raw.len += t;
    }
    raw.next_observations = Some(next);
    check_finite(&raw, &p)?;
    Ok(raw)
}

/// `observations` of one episode: a dataset, or a dictionary group
/// (module docs).
fn read_observations(g: &hdf5::Group, what: &str) -> Result<(usize, Vec<f32>)> {
    if g.dataset("observations").is_ok() {
        return h5::read_matrix(g, "observations", what);
    }
    if !h5::has(g, "observations") {
        bail!("{what}: missing");
    }
    if !h5::has(g, "observations/observation") {
        let found = g
            .group("observations")
            .and_then(|o| o.member_names())
            .unwrap_or_default();
        bail!("{what}: a dictionary without an 'observation' entry (has {found:?})");
    }
    let keys: Vec<String> = if g.dataset("observations/achieved_goal").is_ok() {
        // AntMaze: D4RL's layout, the goal left out.
        vec!["achieved_goal".into(), "observation".into()]
    } else {
        let mut leaves = Vec::new();
        dict_leaves(g, "observations", &mut leaves)?;
        leaves
            .into_iter()
            .map(|l| l["observations/".len()..].to_string())
            .collect()
    };
    let parts: Vec<(usize, Vec<f32>)> = keys
        .iter()
        .map(|k| h5::read_matrix(g, &format!("observations/{k}"), &format!("{what}/{k}")))
        .collect::<Result<_>>()?;
    let rows = parts[0].1.len() / parts[0].0;
    if parts.iter().any(|(c, v)| v.len() / c != rows) {
        bail!("{what}: entries have different row counts");
    }
    let cols: usize = parts.iter().map(|(c, _)| c).sum();
    let mut out = Vec::with_capacity(rows * cols);
    for r in 0..rows {
        for (c, v) in &parts {
            out.extend_from_slice(&v[r * c..(r + 1) * c]);
        }
    }
    Ok((cols, out))
}

/// The arrays under the group `path`, depth first with the keys of every
/// group sorted, as gymnasium orders a `Dict` space's entries when it
/// flattens one.
fn dict_leaves(g: &hdf5::Group, path: &str, out: &mut Vec<String>) -> Result<()> {
    let group = g
        .group(path)
        .map_err(|e| h5::h5_error(&format!("{path}: not a group"), e))?;
    let mut names = group.member_names().map_err(|e| h5::h5_error(path, e))?;
    names.sort();
    for n in names {
        let full = format!("{path}/{n}");
        if g.dataset(&full).is_ok() {
            out.push(full);
        } else {
            dict_leaves(g, &full, out)?;
        }
    }
    Ok(())
}
