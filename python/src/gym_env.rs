//! A Gymnasium environment (the package's `dac._EnvAdapter`) as a
//! [`dac::env::Env`] the core's evaluations and fine-tuning step.

use std::sync::Arc;
use std::sync::atomic::Ordering;

use pyo3::exceptions::PyKeyboardInterrupt;
use pyo3::prelude::*;

use dac::env::{Env, EnvSnapshot, Step};
use dac::task::Task;
use dac::tensor::Rng;
use dac::train::settings::EnvMaker;

use crate::errors::{INTERRUPTED, py_line};

/// A Python environment as a [`dac::env::Env`]: `adapter` is the package's
/// `dac._EnvAdapter` around a Gymnasium environment (flat float64
/// observations, `reset(seed)`, `step(action) -> (obs, reward, terminated,
/// truncated, success)`). Every call takes the GIL; a Python error ends
/// the run with its message.
pub(crate) struct PyEnv {
    adapter: Py<PyAny>,
    task: Task,
    obs_dim: usize,
    act_dim: usize,
    max_steps: usize,
    steps: usize,
    running: bool,
    obs: Vec<f64>,
    /// An error of `reset` (which cannot fail in the trait), reported by
    /// the next `step`.
    failed: Option<String>,
}

impl std::fmt::Debug for PyEnv {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "PyEnv({}, obs {}, act {})",
            self.task, self.obs_dim, self.act_dim
        )
    }
}

impl PyEnv {
    pub(crate) fn new(py: Python<'_>, adapter: Py<PyAny>, task: Task) -> PyResult<PyEnv> {
        let a = adapter.bind(py);
        Ok(PyEnv {
            obs_dim: a.getattr("obs_dim")?.extract()?,
            act_dim: a.getattr("act_dim")?.extract()?,
            max_steps: a.getattr("max_episode_steps")?.extract()?,
            adapter,
            task,
            steps: 0,
            running: false,
            obs: Vec::new(),
            failed: None,
        })
    }
}

impl Env for PyEnv {
    fn task(&self) -> Task {
        self.task
    }
    fn obs_dim(&self) -> usize {
        self.obs_dim
    }
    fn act_dim(&self) -> usize {
        self.act_dim
    }
    fn max_episode_steps(&self) -> usize {
        self.max_steps
    }
    fn elapsed_steps(&self) -> usize {
        self.steps
    }
    fn reset(&mut self, seed: u64) -> Vec<f64> {
        let got = Python::attach(|py| -> Result<Vec<f64>, String> {
            let o = self
                .adapter
                .call_method1(py, "reset", (seed,))
                .map_err(|e| py_line(py, e))?;
            o.extract::<Vec<f64>>(py).map_err(|e| py_line(py, e))
        });
        self.steps = 0;
        match got {
            Ok(o) => {
                self.running = true;
                self.failed = None;
                self.obs = o;
            }
            Err(e) => {
                self.running = false;
                self.failed = Some(format!("the environment's reset failed: {e}"));
                self.obs = vec![0.0; self.obs_dim];
            }
        }
        self.obs.clone()
    }
    fn step(&mut self, action: &[f64]) -> anyhow::Result<Step> {
        if let Some(e) = &self.failed {
            anyhow::bail!("{e}");
        }
        if !self.running {
            anyhow::bail!("step() without a running episode: reset first");
        }
        let (obs, reward, terminated, truncated, success) = Python::attach(|py| {
            let interrupted = |py: Python<'_>, e: PyErr| {
                if e.is_instance_of::<PyKeyboardInterrupt>(py) {
                    INTERRUPTED.store(true, Ordering::SeqCst);
                }
                py_line(py, e)
            };
            py.check_signals().map_err(|e| interrupted(py, e))?;
            let r = self
                .adapter
                .call_method1(py, "step", (action.to_vec(),))
                .map_err(|e| interrupted(py, e))?;
            r.extract::<(Vec<f64>, f64, bool, bool, bool)>(py)
                .map_err(|e| py_line(py, e))
        })
        .map_err(|e| anyhow::anyhow!("the environment's step failed: {e}"))?;
        if obs.len() != self.obs_dim {
            anyhow::bail!(
                "the environment returned {} observation values, the data has {}",
                obs.len(),
                self.obs_dim
            );
        }
        self.steps += 1;
        let truncated = truncated || self.steps >= self.max_steps;
        self.running = !(terminated || truncated);
        self.obs = obs.clone();
        Ok(Step {
            obs,
            reward,
            terminated,
            truncated,
            success,
        })
    }
    fn observation(&self) -> Vec<f64> {
        self.obs.clone()
    }
    fn qpos(&self) -> &[f64] {
        &[]
    }
    fn qvel(&self) -> &[f64] {
        &[]
    }
    fn set_state(&mut self, _qpos: &[f64], _qvel: &[f64]) -> anyhow::Result<Vec<f64>> {
        anyhow::bail!("a Python environment has no simulator state dac can set")
    }
    fn snapshot(&self) -> EnvSnapshot {
        EnvSnapshot {
            physics: Vec::new(),
            steps: self.steps,
            running: self.running,
            rng: Rng::new(0),
            extra: Vec::new(),
        }
    }
    fn restore(&mut self, _snap: &EnvSnapshot) -> anyhow::Result<()> {
        anyhow::bail!(
            "a Python environment cannot be put back into a saved state: resuming a fine-tuning \
             run mid-episode needs dac's own simulator"
        )
    }
}

/// [`EnvMaker`] over a Python callable `make(n) -> [adapter, ...]`.
pub(crate) fn env_maker(make: Py<PyAny>, task: Task) -> EnvMaker {
    let make = Arc::new(make);
    EnvMaker(Arc::new(move |n: usize, _goal_seed: u64| {
        Python::attach(|py| -> anyhow::Result<Vec<Box<dyn Env>>> {
            let list = make
                .call1(py, (n,))
                .map_err(|e| anyhow::anyhow!("making the environments: {}", py_line(py, e)))?;
            let items: Vec<Py<PyAny>> = list
                .extract(py)
                .map_err(|e| anyhow::anyhow!("making the environments: {}", py_line(py, e)))?;
            items
                .into_iter()
                .map(|a| {
                    PyEnv::new(py, a, task)
                        .map(|e| Box::new(e) as Box<dyn Env>)
                        .map_err(|e| anyhow::anyhow!("an environment: {}", py_line(py, e)))
                })
                .collect()
        })
    }))
}
