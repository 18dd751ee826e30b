//! The free functions of `dac._dac`: the simulator's reset states, the
//! evaluation seeds, `record`, and the run folders' CSV rows.

use std::path::PathBuf;

use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use dac::task::Task;

use crate::errors::{DacError, dac_err, value_err};

/// Where dac's own simulator of a locomotion task (`hopper`, `walker2d`,
/// `halfcheetah`; Gymnasium `v4` or `v5`) starts the episode reset with
/// `seed`: (qpos, qvel). dac draws reset noise from its own generator, so
/// a Gymnasium env put in this state runs the episode dac runs.
#[pyfunction]
pub(crate) fn reset_state(task: &str, version: &str, seed: u64) -> PyResult<(Vec<f64>, Vec<f64>)> {
    let task = match Task::parse(task) {
        Some(t @ (Task::Hopper | Task::Walker2d | Task::Halfcheetah)) => t,
        _ => {
            return Err(value_err(format!(
                "{task}: hopper, walker2d or halfcheetah expected"
            )));
        }
    };
    let version = dac::task::EnvVersion::parse(version)
        .ok_or_else(|| value_err(format!("unknown version '{version}' (v4 or v5)")))?;
    let spec = dac::task::SimSpec::Locomotion {
        task,
        version,
        max_episode_steps: 1000,
    };
    let mut env = dac::env::make_sim_envs(&spec, 1, 0)
        .map_err(dac_err)?
        .remove(0);
    env.reset(seed);
    Ok((env.qpos().to_vec(), env.qvel().to_vec()))
}

/// The episode seeds of a run seeded `seed`'s evaluation after `step`
/// steps (`dac eval` repeats them).
#[pyfunction]
pub(crate) fn eval_seeds(seed: u64, step: u64, n: usize) -> Vec<u64> {
    dac::train::eval::eval_seeds(seed, step, n)
}

/// `dac record` on the run folder `run_dir`: films its newest
/// checkpoint's evaluation episodes (or those seeded `seed`, `seed + 1`,
/// ...); the recording's JSON (what the sidecar file holds).
#[pyfunction]
#[pyo3(signature = (run_dir, out=None, episodes=1, seed=None, format=None, width=480, height=480, fps=50, caption=true, shadows=true, threads=None, force=false))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn record(
    py: Python<'_>,
    run_dir: PathBuf,
    out: Option<PathBuf>,
    episodes: usize,
    seed: Option<u64>,
    format: Option<String>,
    width: u32,
    height: u32,
    fps: u32,
    caption: bool,
    shadows: bool,
    threads: Option<usize>,
    force: bool,
) -> PyResult<String> {
    let args = dac::record::RecordArgs {
        run: run_dir,
        episodes,
        seed,
        out,
        format,
        size: format!("{width}x{height}"),
        fps,
        no_caption: !caption,
        no_shadows: !shadows,
        force,
        threads: dac::runtime::ThreadArgs::new(threads),
    };
    let rec = py.detach(|| dac::record::record(&args)).map_err(dac_err)?;
    serde_json::to_string(&rec).map_err(|e| DacError::new_err(e.to_string()))
}

/// The eval.csv / metrics.csv rows of a run folder as a list of dicts.
#[pyfunction]
pub(crate) fn read_csv(py: Python<'_>, path: PathBuf) -> PyResult<Py<PyList>> {
    let text = std::fs::read_to_string(&path)
        .map_err(|e| DacError::new_err(format!("reading {}: {e}", path.display())))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let out = PyList::empty(py);
    for l in lines {
        let d = PyDict::new(py);
        for (k, v) in header.iter().zip(l.split(',')) {
            match v.parse::<f64>() {
                Ok(x) => d.set_item(k, x)?,
                Err(_) => d.set_item(k, v)?,
            }
        }
        out.append(d)?;
    }
    Ok(out.unbind())
}
