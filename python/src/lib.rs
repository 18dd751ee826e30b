//! `dac._dac`: the Rust core of `dac` as a Python extension (pyo3). The
//! Python package `dac` (python/dac/__init__.py) wraps it; everything
//! numerical and every file is the Rust crate's: a `fit` is `dac train`
//! run in chunks ([`dac::train::run::train_until`]), its folder the CLI's
//! run folder, acting the CLI's acting rule (docs/ALGORITHM.md section 5).
//!
//! Errors: the CLI's one-line message (`{e:#}`) as `FileNotFoundError`
//! (a missing file), `ValueError` (shapes, dtypes, NaN, settings) or
//! `dac.DacError` (the rest). Rust work runs with the GIL released; a
//! `fit` trains on its own thread while the calling thread waits, checks
//! Python's signals every 50 ms, and on Ctrl-C stops the run at its next
//! step (every checkpoint on disk is whole: they are written atomically)
//! and raises `KeyboardInterrupt`.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;

use numpy::{PyArray1, PyArray2, PyArray3, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::create_exception;
use pyo3::exceptions::{PyException, PyFileNotFoundError, PyKeyboardInterrupt, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use dac::dac::DacConfig;
use dac::dac::policy::{FrozenPolicy, act_with};
use dac::data::d4rl::{self, Extras, MetaValue, NextObsSource, RawDataset, STORED_NEXT_KEY};
use dac::env::{Env, EnvSnapshot, Step};
use dac::task::Task;
use dac::task::names::{PRESETS, preset_key};
use dac::tensor::{Rng, Tensor};
use dac::train::checkpoint;
use dac::train::protocol::ProtocolArgs;
use dac::train::run::{Trained, train_until};
use dac::train::settings::{EnvMaker, EvalHook, RunConfig, TrainArgs, config_text, read_config};

create_exception!(
    _dac,
    DacError,
    PyException,
    "An error of dac's Rust core (the CLI's message)."
);

/// The CLI's one-line message of an error, in the Python API's words
/// ([`python_words`]).
fn line(e: &anyhow::Error) -> String {
    python_words(&format!("{e:#}"))
}

/// A core message with the command line's flags named as the Python API
/// names them: `--env X` is `env="X"`, `--preset` `preset=`, `--out`
/// `log_dir`, `--reward-shaping` `reward_shaping=`; advice to `--resume`
/// points to `DAC.load`.
fn python_words(msg: &str) -> String {
    let mut s = msg.replace(
        "pass --resume to continue it, or choose another --out",
        "choose another log_dir (DAC.load(log_dir) reads the run there)",
    );
    for (flag, key) in [
        ("--reward-shaping", "reward_shaping"),
        ("--preset ", "preset="),
        ("--env ", "env="),
        ("--out DIR", "log_dir"),
        ("--out", "log_dir"),
    ] {
        s = s.replace(flag, key);
    }
    s
}

fn dac_err(e: anyhow::Error) -> PyErr {
    DacError::new_err(line(&e))
}

fn value_err(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// A fresh folder `dac-<kind>-<pid>-<n>` under the system's temporary
/// directory, removed when dropped. Folders of processes that are gone
/// (killed before they could remove theirs) are removed when a new one is
/// made.
struct TempFolder(PathBuf);

impl TempFolder {
    fn new(kind: &str) -> PyResult<TempFolder> {
        static N: AtomicU64 = AtomicU64::new(0);
        let root = std::env::temp_dir();
        let prefix = format!("dac-{kind}-");
        if let Ok(entries) = std::fs::read_dir(&root) {
            for e in entries.flatten() {
                let name = e.file_name().to_string_lossy().into_owned();
                let pid = name
                    .strip_prefix(&prefix)
                    .and_then(|rest| rest.split('-').next())
                    .and_then(|p| p.parse::<u32>().ok());
                if let Some(pid) = pid
                    && pid != std::process::id()
                    && !Path::new(&format!("/proc/{pid}")).exists()
                {
                    let _ = std::fs::remove_dir_all(e.path());
                }
            }
        }
        let d = root.join(format!(
            "{prefix}{}-{}",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        std::fs::create_dir_all(&d)
            .map_err(|e| DacError::new_err(format!("creating {}: {e}", d.display())))?;
        Ok(TempFolder(d))
    }
}

impl Drop for TempFolder {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A Python environment as a [`dac::env::Env`]: `adapter` is the package's
/// `dac._EnvAdapter` around a Gymnasium environment (flat float64
/// observations, `reset(seed)`, `step(action) -> (obs, reward, terminated,
/// truncated, success)`). Every call takes the GIL; a Python error ends
/// the run with its message.
struct PyEnv {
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

/// Set when a Python environment's step raised KeyboardInterrupt (Ctrl-C
/// during an evaluation), so that the evaluation's error is raised as
/// KeyboardInterrupt rather than DacError ([`eval_err`]).
static INTERRUPTED: AtomicBool = AtomicBool::new(false);

/// The error of an evaluation in Python environments: KeyboardInterrupt
/// if Ctrl-C stopped it, else [`dac_err`].
fn eval_err(e: anyhow::Error) -> PyErr {
    if INTERRUPTED.swap(false, Ordering::SeqCst) {
        PyKeyboardInterrupt::new_err(format!("evaluation interrupted ({})", line(&e)))
    } else {
        dac_err(e)
    }
}

fn py_line(py: Python<'_>, e: PyErr) -> String {
    let tb = e.value(py).to_string();
    format!(
        "{}: {tb}",
        e.get_type(py)
            .name()
            .map(|n| n.to_string())
            .unwrap_or_default()
    )
}

impl PyEnv {
    fn new(py: Python<'_>, adapter: Py<PyAny>, task: Task) -> PyResult<PyEnv> {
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
fn env_maker(make: Py<PyAny>, task: Task) -> EnvMaker {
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

/// A dataset: a D4RL or Minari file on disk (arrays are written to one).
#[pyclass(module = "dac._dac", frozen)]
struct Dataset {
    path: PathBuf,
    /// The temporary folder `from_arrays` wrote the file into, removed
    /// when the last dataset and model using it are gone.
    temp: Option<Arc<TempFolder>>,
    env: Option<String>,
    /// The pen's or kitchen's rules (`d4rl`, `gym-v1`), when given.
    flavour: Option<String>,
    rows: usize,
    obs_dim: usize,
    act_dim: usize,
}

#[pymethods]
impl Dataset {
    /// Reads a D4RL HDF5 file or a Minari dataset folder, as `dac train` does.
    #[staticmethod]
    #[pyo3(signature = (path, env=None))]
    fn from_file(py: Python<'_>, path: PathBuf, env: Option<String>) -> PyResult<Dataset> {
        if !path.exists() {
            return Err(PyFileNotFoundError::new_err(format!(
                "{}: no such file or directory",
                path.display()
            )));
        }
        let raw = py.detach(|| dac::data::load(&path)).map_err(dac_err)?;
        Ok(Dataset {
            rows: raw.len,
            obs_dim: raw.obs_dim,
            act_dim: raw.act_dim,
            path,
            temp: None,
            env,
            flavour: None,
        })
    }

    /// Arrays of one dataset (float32 rows; the Python layer converts
    /// float64), written to a D4RL-layout file in `folder`.
    #[staticmethod]
    #[pyo3(signature = (observations, actions, rewards, next_observations, terminals, timeouts, env, name, folder))]
    #[allow(clippy::too_many_arguments)]
    fn from_arrays(
        py: Python<'_>,
        observations: PyReadonlyArray2<'_, f32>,
        actions: PyReadonlyArray2<'_, f32>,
        rewards: PyReadonlyArray1<'_, f32>,
        next_observations: PyReadonlyArray2<'_, f32>,
        terminals: PyReadonlyArray1<'_, bool>,
        timeouts: PyReadonlyArray1<'_, bool>,
        env: Option<String>,
        name: String,
        folder: Option<PathBuf>,
    ) -> PyResult<Dataset> {
        let (n, obs_dim) = observations.as_array().dim();
        let (na, act_dim) = actions.as_array().dim();
        let (nn, no) = next_observations.as_array().dim();
        if n == 0 {
            return Err(value_err("observations: the dataset is empty (0 rows)"));
        }
        if obs_dim == 0 || act_dim == 0 {
            return Err(value_err(
                "observations and actions need at least one column",
            ));
        }
        for (what, got) in [
            ("actions", na),
            ("rewards", rewards.as_array().len()),
            ("next_observations", nn),
            ("terminals", terminals.as_array().len()),
            ("timeouts", timeouts.as_array().len()),
        ] {
            if got != n {
                return Err(value_err(format!(
                    "{what}: {got} rows, but observations have {n}"
                )));
            }
        }
        if no != obs_dim {
            return Err(value_err(format!(
                "next_observations: {no} columns, but observations have {obs_dim}"
            )));
        }
        let rows =
            |a: &PyReadonlyArray2<'_, f32>| -> Vec<f32> { a.as_array().iter().copied().collect() };
        let raw = RawDataset {
            obs_dim,
            act_dim,
            len: n,
            observations: rows(&observations),
            actions: rows(&actions),
            rewards: rewards.as_array().iter().copied().collect(),
            terminals: terminals.as_array().iter().copied().collect(),
            timeouts: timeouts.as_array().iter().copied().collect(),
            next_observations: Some(rows(&next_observations)),
            next_obs_source: NextObsSource::Stored,
        };
        for (what, v) in [
            ("observations", &raw.observations),
            ("actions", &raw.actions),
            ("rewards", &raw.rewards),
            (
                "next_observations",
                raw.next_observations.as_ref().expect("set"),
            ),
        ] {
            if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                return Err(value_err(format!(
                    "{what}: a value that is not finite ({}) at flat index {i}",
                    v[i]
                )));
            }
        }
        if name.is_empty() || name == "." || name == ".." || name.contains(['/', '\\', '\0']) {
            return Err(value_err(format!(
                "name: {name:?} must be a plain file name (no '/' or '..'): the file is \
                 folder/<name>.hdf5"
            )));
        }
        let (dir, temp) = match folder {
            Some(d) => {
                std::fs::create_dir_all(&d)
                    .map_err(|e| DacError::new_err(format!("creating {}: {e}", d.display())))?;
                (d, None)
            }
            None => {
                let t = TempFolder::new("arrays")?;
                (t.0.clone(), Some(Arc::new(t)))
            }
        };
        let path = dir.join(format!("{name}.hdf5"));
        let extras = Extras {
            metadata: vec![(STORED_NEXT_KEY.to_string(), MetaValue::I64(1))],
            ..Extras::default()
        };
        py.detach(|| d4rl::write(&path, &raw, &extras))
            .map_err(dac_err)?;
        Ok(Dataset {
            path,
            temp,
            env,
            flavour: None,
            rows: n,
            obs_dim,
            act_dim,
        })
    }

    /// The same dataset evaluated in the pen's or kitchen's `flavour`
    /// (`d4rl` or `gym-v1`; `dac train --flavour`).
    fn with_flavour(&self, flavour: String) -> PyResult<Dataset> {
        if dac::task::manipulation::ManipFlavour::parse(&flavour).is_none() {
            return Err(value_err(format!(
                "unknown flavour '{flavour}' (choose d4rl or gym-v1)"
            )));
        }
        Ok(Dataset {
            path: self.path.clone(),
            temp: self.temp.clone(),
            env: self.env.clone(),
            flavour: Some(flavour),
            rows: self.rows,
            obs_dim: self.obs_dim,
            act_dim: self.act_dim,
        })
    }

    /// The flavour given, if any.
    #[getter]
    fn flavour(&self) -> Option<String> {
        self.flavour.clone()
    }

    /// What `dac dataset info --json` prints, as a JSON string.
    fn info_json(&self, py: Python<'_>) -> PyResult<String> {
        let args = dac::data::cli::InfoArgs {
            path: self.path.clone(),
            env: self.env.as_deref().and_then(dac::task::Task::parse),
            reward_shaping: None,
            json: true,
        };
        py.detach(|| dac::data::cli::info(&args)).map_err(dac_err)
    }

    /// The file read.
    #[getter]
    fn path(&self) -> PathBuf {
        self.path.clone()
    }

    /// The task given (`env=`), if any.
    #[getter]
    fn env(&self) -> Option<String> {
        self.env.clone()
    }

    /// Observation size.
    #[getter]
    fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Action size.
    #[getter]
    fn act_dim(&self) -> usize {
        self.act_dim
    }

    fn __len__(&self) -> usize {
        self.rows
    }

    fn __repr__(&self) -> String {
        format!(
            "Dataset({}, rows={}, obs_dim={}, act_dim={})",
            self.path.display(),
            self.rows,
            self.obs_dim,
            self.act_dim
        )
    }
}

/// What the training thread of a `fit` tells the caller.
enum Msg {
    /// An evaluation and its checkpoint are done; the run waits for `go`.
    Eval(u64),
    /// The run ended.
    Done(anyhow::Result<Trained>),
}

/// A `fit` under way: the run's options until it starts, then its thread,
/// which pauses after every evaluation until the caller asks for more.
struct Fitting {
    out: PathBuf,
    cancel: Arc<AtomicBool>,
    tx: std::sync::mpsc::Sender<Msg>,
    rx: std::sync::Mutex<std::sync::mpsc::Receiver<Msg>>,
    go: Option<std::sync::mpsc::SyncSender<()>>,
    handle: Option<std::thread::JoinHandle<()>>,
    args: Option<TrainArgs>,
}

impl Drop for Fitting {
    /// An abandoned fit (a generator dropped half-way) stops at its next
    /// step; its thread ends.
    fn drop(&mut self) {
        self.cancel.store(true, Ordering::SeqCst);
        self.go = None; // a run waiting after an evaluation gets an error and stops
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

/// A trained model: a run folder's settings and newest checkpoint, with
/// the frozen copy of its networks acting uses (made once per load).
struct Model {
    dir: PathBuf,
    cfg: RunConfig,
    ck: checkpoint::Checkpoint,
    policy: Option<FrozenPolicy<f32>>,
}

impl Model {
    /// The acting rule on `s` ([`act_with`], as an evaluation acts).
    fn act(&self, s: &Tensor<f32>, rng: &mut Rng) -> Tensor<f32> {
        act_with(&self.ck.agent, self.policy.as_ref(), s, rng)
    }
}

/// The learner: settings before `fit`, a run folder and its newest
/// checkpoint after.
#[pyclass(module = "dac._dac")]
struct Learner {
    preset: Option<String>,
    seed: u64,
    threads: Option<usize>,
    overrides: toml::Table,
    model: Option<Model>,
    fitting: Option<Fitting>,
    rng: Rng,
    /// The worker threads acting runs on (`threads`, as a run's pool).
    pool: Arc<rayon::ThreadPool>,
    /// The temporary folder of the arrays the model trains on, kept while
    /// the model lives ([`TempFolder`]).
    data_folder: Option<Arc<TempFolder>>,
}

/// The acting threads: `threads` workers (default: all cores), the calling
/// (Python) thread one of them when it is in no pool yet, so that acting
/// from it runs without handing the work to another thread; else a pool of
/// its own.
fn pool(threads: Option<usize>) -> PyResult<Arc<rayon::ThreadPool>> {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let n = threads.unwrap_or(cores).max(1);
    if let Ok(p) = rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .use_current_thread()
        .build()
    {
        return Ok(Arc::new(p));
    }
    dac::runtime::thread_pool(Some(n))
        .map(Arc::new)
        .map_err(|e| value_err(line(&e)))
}

/// Python keyword values as the TOML values `DacConfig` keys take.
fn toml_value(key: &str, v: &Bound<'_, PyAny>) -> PyResult<toml::Value> {
    if let Ok(b) = v.extract::<bool>() {
        return Ok(toml::Value::Boolean(b));
    }
    if let Ok(i) = v.extract::<i64>() {
        return Ok(toml::Value::Integer(i));
    }
    if let Ok(f) = v.extract::<f64>() {
        return Ok(toml::Value::Float(f));
    }
    if let Ok(s) = v.extract::<String>() {
        return Ok(toml::Value::String(s));
    }
    Err(value_err(format!(
        "setting `{key}`: a bool, int, float or str, got {}",
        v.get_type().name()?
    )))
}

fn tensor(a: &PyReadonlyArray2<'_, f32>, what: &str, cols: usize) -> PyResult<Tensor<f32>> {
    let (n, c) = a.as_array().dim();
    if c != cols {
        return Err(value_err(format!(
            "{what}: {c} columns, the model's are {cols}"
        )));
    }
    let v: Vec<f32> = a.as_array().iter().copied().collect();
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err(value_err(format!(
            "{what}: a value that is not finite ({}) at flat index {i}",
            v[i]
        )));
    }
    Ok(Tensor::from_row_major(n, c, &v))
}

impl Learner {
    fn model(&self) -> PyResult<&Model> {
        self.model.as_ref().ok_or_else(|| {
            DacError::new_err("the model is not trained: call fit() or DAC.load(dir) first")
        })
    }
}

#[pymethods]
impl Learner {
    #[new]
    #[pyo3(signature = (preset=None, seed=0, threads=None, settings=None))]
    fn new(
        preset: Option<String>,
        seed: u64,
        threads: Option<usize>,
        settings: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Learner> {
        let preset = preset
            .map(|p| {
                preset_key(&p).map(str::to_string).ok_or_else(|| {
                    value_err(format!(
                        "unknown preset '{p}' (choose one of {})",
                        PRESETS.join(", ")
                    ))
                })
            })
            .transpose()?;
        if threads == Some(0) {
            return Err(value_err("threads must be at least 1"));
        }
        let mut overrides = toml::Table::new();
        if let Some(s) = settings {
            for (k, v) in s.iter() {
                let k: String = k.extract()?;
                if ["obs_dim", "act_dim", "total_steps"].contains(&k.as_str()) {
                    return Err(value_err(format!(
                        "setting `{k}` cannot be set: obs_dim and act_dim come from the dataset, \
                         total_steps from n_steps"
                    )));
                }
                let val = toml_value(&k, &v)?;
                overrides.insert(k, val);
            }
        }
        let base = match &preset {
            Some(p) => {
                DacConfig::preset(p).ok_or_else(|| value_err(format!("unknown preset {p}")))?
            }
            None => DacConfig::default(),
        };
        base.with_overrides(&overrides)
            .map_err(value_err)?
            .validate()
            .map_err(value_err)?;
        Ok(Learner {
            preset,
            seed,
            threads,
            overrides,
            model: None,
            fitting: None,
            rng: Rng::new(seed ^ 0x9e37_79b9),
            pool: pool(threads)?,
            data_folder: None,
        })
    }

    /// Sets up `dac train` on `dataset` into `out` (nothing runs yet; each
    /// [`Learner::fit_next`] trains to the next evaluation). `envs`, a
    /// callable `make(n) -> [adapter, ...]`, replaces dac's simulators for
    /// the evaluations and the fine-tuning.
    #[pyo3(signature = (dataset, n_steps, out, eval_every, eval_episodes, log_every, finetune_at=None, buffer_size=None, envs=None, reward_shaping=None))]
    #[allow(clippy::too_many_arguments)]
    fn fit_begin(
        &mut self,
        dataset: &Dataset,
        n_steps: u64,
        out: PathBuf,
        eval_every: u64,
        eval_episodes: usize,
        log_every: u64,
        finetune_at: Option<u64>,
        buffer_size: Option<usize>,
        envs: Option<Py<PyAny>>,
        reward_shaping: Option<String>,
    ) -> PyResult<()> {
        let reward_shaping = reward_shaping
            .map(|r| {
                r.parse::<dac::data::RewardShaping>()
                    .map_err(|e| value_err(format!("reward_shaping: {}", line(&e))))
            })
            .transpose()?;
        let protocol = ProtocolArgs {
            steps: Some(n_steps),
            eval_every: Some(eval_every),
            eval_episodes: Some(eval_episodes),
            log_every: Some(log_every),
            seed: Some(self.seed),
            finetune_at,
            buffer_size,
        };
        protocol
            .resolve(dac::train::protocol::Spelling::Key)
            .map_err(|e| value_err(line(&e)))?;
        let task = dataset
            .env
            .as_deref()
            .and_then(Task::parse)
            .unwrap_or(Task::Custom);
        self.fitting = None; // an earlier one, abandoned, stops here
        self.data_folder = dataset.temp.clone();
        let cancel = Arc::new(AtomicBool::new(false));
        let (tx, rx) = std::sync::mpsc::channel();
        let (go_tx, go_rx) = std::sync::mpsc::sync_channel::<()>(0);
        let go_rx = std::sync::Mutex::new(go_rx);
        let to_main = tx.clone();
        let hook = EvalHook(Arc::new(move |step: u64| {
            if step >= n_steps {
                return Ok(());
            }
            to_main
                .send(Msg::Eval(step))
                .map_err(|_| anyhow::anyhow!("the fit was abandoned"))?;
            go_rx
                .lock()
                .map_err(|_| anyhow::anyhow!("the fit was abandoned"))?
                .recv()
                .map_err(|_| anyhow::anyhow!("the fit was abandoned"))
        }));
        let args = TrainArgs {
            dataset: Some(dataset.path.clone()),
            env: dataset.env.clone(),
            flavour: dataset.flavour.clone(),
            preset: self.preset.clone(),
            protocol,
            threads: self.threads,
            out: Some(out.clone()),
            overrides: (!self.overrides.is_empty()).then(|| self.overrides.clone()),
            quiet: true,
            envs: envs.map(|m| env_maker(m, task)),
            reward_shaping,
            on_eval: Some(hook),
            cancel: Some(cancel.clone()),
            ..TrainArgs::default()
        };
        self.fitting = Some(Fitting {
            out,
            cancel,
            tx,
            rx: std::sync::Mutex::new(rx),
            go: Some(go_tx),
            handle: None,
            args: Some(args),
        });
        Ok(())
    }

    /// Trains the set-up run to its next evaluation (or its end): returns
    /// (steps done, finished); the model is then that step's checkpoint.
    /// Ctrl-C stops the run at its next step and raises KeyboardInterrupt;
    /// the checkpoints on disk are whole.
    fn fit_next(&mut self, py: Python<'_>) -> PyResult<(u64, bool)> {
        let f = self
            .fitting
            .as_mut()
            .ok_or_else(|| DacError::new_err("no fit is set up, or it has ended"))?;
        if let Some(args) = f.args.take() {
            let tx = f.tx.clone();
            f.handle = Some(std::thread::spawn(move || {
                let _ = tx.send(Msg::Done(train_until(&args)));
            }));
        } else if let Some(go) = &f.go {
            let _ = go.send(());
        }
        loop {
            let rx = std::mem::replace(
                f.rx.get_mut().expect("one user"),
                std::sync::mpsc::channel().1,
            );
            let (back, got) = py.detach(move || {
                let got = rx.recv_timeout(Duration::from_millis(50));
                (rx, got)
            });
            *f.rx.get_mut().expect("one user") = back;
            match got {
                Ok(Msg::Eval(step)) if f.cancel.load(Ordering::SeqCst) => {
                    // Interrupted: let the run go on to its next step, which stops it.
                    let _ = step;
                    if let Some(go) = &f.go {
                        let _ = go.send(());
                    }
                }
                Ok(Msg::Eval(step)) => {
                    let out = f.out.clone();
                    self.model = Some(load_model(py, &out)?);
                    py.check_signals().inspect_err(|_| {
                        if let Some(f) = &self.fitting {
                            f.cancel.store(true, Ordering::SeqCst);
                        }
                    })?;
                    return Ok((step, false));
                }
                Ok(Msg::Done(r)) => {
                    if let Some(h) = f.handle.take() {
                        let _ = h.join();
                    }
                    let out = f.out.clone();
                    let cancelled = f.cancel.load(Ordering::SeqCst);
                    self.fitting = None;
                    let r = r.map_err(|e| {
                        let msg = line(&e);
                        if msg.contains("must be")
                            || msg.contains("unknown")
                            || msg.contains("is smaller than")
                        {
                            value_err(msg)
                        } else {
                            DacError::new_err(msg)
                        }
                    });
                    if out.join("checkpoints").exists() {
                        self.model = load_model(py, &out).ok().or(self.model.take());
                    }
                    return match r? {
                        Trained::Finished(s) => Ok((s.steps, true)),
                        Trained::Cancelled { step } if cancelled => {
                            // The signal's own exception (KeyboardInterrupt).
                            py.check_signals()?;
                            Err(PyKeyboardInterrupt::new_err(format!(
                                "fit stopped at step {step}"
                            )))
                        }
                        Trained::Cancelled { step } => Err(PyKeyboardInterrupt::new_err(format!(
                            "fit stopped at step {step}"
                        ))),
                    };
                }
                Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
                    self.fitting = None;
                    return Err(DacError::new_err(
                        "the training thread stopped without a result",
                    ));
                }
                Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {
                    if let Err(e) = py.check_signals() {
                        // Stop at the next step; wait for the run to end.
                        f.cancel.store(true, Ordering::SeqCst);
                        let rx = std::mem::replace(
                            f.rx.get_mut().expect("one user"),
                            std::sync::mpsc::channel().1,
                        );
                        let go = f.go.take();
                        let handle = f.handle.take();
                        py.detach(move || {
                            for m in rx.iter() {
                                match m {
                                    Msg::Eval(_) => {
                                        if let Some(g) = &go {
                                            let _ = g.send(());
                                        }
                                    }
                                    Msg::Done(_) => break,
                                }
                            }
                            if let Some(h) = handle {
                                let _ = h.join();
                            }
                        });
                        let out = f.out.clone();
                        self.fitting = None;
                        if out.join("checkpoints").exists()
                            && let Ok(m) = load_model(py, &out)
                        {
                            self.model = Some(m);
                        }
                        return Err(e);
                    }
                }
            }
        }
    }

    /// Reads a run folder (any `dac train` run): its settings and newest
    /// checkpoint.
    #[staticmethod]
    fn load(py: Python<'_>, dir: PathBuf) -> PyResult<Learner> {
        let m = load_model(py, &dir)?;
        let seed = m.cfg.run.protocol.seed;
        Ok(Learner {
            preset: Some(m.cfg.run.preset.clone()).filter(|p| p != "default"),
            seed,
            threads: None,
            overrides: toml::Table::new(),
            model: Some(m),
            fitting: None,
            rng: Rng::new(seed ^ 0x9e37_79b9),
            pool: pool(None)?,
            data_folder: None,
        })
    }

    /// Writes the run folder `dir`: config.toml and the newest checkpoint
    /// (checkpoints/step-N.safetensors and .json, latest).
    fn save(&self, py: Python<'_>, dir: PathBuf) -> PyResult<()> {
        let m = self.model()?;
        py.detach(|| -> anyhow::Result<()> {
            if dir.join("config.toml").exists() && dir != m.dir {
                anyhow::bail!(
                    "{} already holds a run: choose another folder",
                    dir.display()
                );
            }
            std::fs::create_dir_all(&dir)?;
            if dir != m.dir {
                // The logs as they stand with the newest checkpoint, so
                // `dac train --resume` continues them.
                let events = m.ck.state.events_file.clone();
                for f in ["metrics.csv", "eval.csv", "online.csv", "curve.png"]
                    .into_iter()
                    .map(String::from)
                    .chain(events)
                {
                    let src = m.dir.join(&f);
                    if src.exists() {
                        std::fs::copy(&src, dir.join(&f))?;
                    }
                }
            }
            dac::atomic::write_atomic(&dir.join("config.toml"), config_text(&m.cfg)?.as_bytes())?;
            checkpoint::save(
                &dir,
                &m.ck.agent,
                &m.ck.batcher,
                &m.ck.state,
                m.ck.online_rows.as_ref(),
            )
        })
        .map_err(dac_err)
    }

    /// Actions for a batch of states: the acting rule (N_a candidates, the
    /// argmax of the target ensemble's mean Q), clipped to [-1, 1].
    fn predict<'py>(
        &mut self,
        py: Python<'py>,
        obs: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let m = self.model.as_ref().ok_or_else(|| {
            DacError::new_err("the model is not trained: call fit() or DAC.load(dir) first")
        })?;
        let s = tensor(&obs, "observations", m.cfg.dac.obs_dim)?;
        let rng = &mut self.rng;
        let pool = &self.pool;
        let a = py.detach(|| pool.install(|| m.act(&s, rng)));
        Ok(clipped_actions(py, &a))
    }

    /// `n` raw diffusion samples of the online actor per state: (B, n, act).
    fn sample<'py>(
        &mut self,
        py: Python<'py>,
        obs: PyReadonlyArray2<'py, f32>,
        n: usize,
    ) -> PyResult<Bound<'py, PyArray3<f32>>> {
        if n == 0 {
            return Err(value_err("n must be at least 1"));
        }
        let m = self.model.as_ref().ok_or_else(|| {
            DacError::new_err("the model is not trained: call fit() or DAC.load(dir) first")
        })?;
        let s = tensor(&obs, "observations", m.cfg.dac.obs_dim)?;
        let (b, d) = (s.rows(), m.cfg.dac.act_dim);
        let rng = &mut self.rng;
        let pool = &self.pool;
        let out = py.detach(|| {
            pool.install(|| {
                let agent = &m.ck.agent;
                // Row i * n + k is sample k of state i.
                let mut rep = Tensor::zeros(b * n, s.cols());
                for i in 0..b {
                    for k in 0..n {
                        for j in 0..s.cols() {
                            rep.set(i * n + k, j, s.get(i, j));
                        }
                    }
                }
                dac::dac::sampler::sample(
                    &agent.actor,
                    &agent.schedule(),
                    &rep,
                    agent.sampler_opts(),
                    rng,
                    None,
                )
            })
        });
        let flat = out.to_row_major();
        let arr = numpy::ndarray::Array3::from_shape_vec((b, n, d), flat)
            .map_err(|e| DacError::new_err(e.to_string()))?;
        Ok(PyArray3::from_owned_array(py, arr))
    }

    /// The target ensemble's values of (state, action) rows: (mean, std,
    /// LCB = mean - rho * std), each (B,).
    #[allow(clippy::type_complexity)]
    fn predict_value<'py>(
        &self,
        py: Python<'py>,
        obs: PyReadonlyArray2<'py, f32>,
        actions: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<(
        Bound<'py, PyArray1<f64>>,
        Bound<'py, PyArray1<f64>>,
        Bound<'py, PyArray1<f64>>,
    )> {
        let m = self.model()?;
        let s = tensor(&obs, "observations", m.cfg.dac.obs_dim)?;
        let a = tensor(&actions, "actions", m.cfg.dac.act_dim)?;
        if s.rows() != a.rows() {
            return Err(value_err(format!(
                "actions: {} rows, observations {}",
                a.rows(),
                s.rows()
            )));
        }
        let rho = m.cfg.dac.rho;
        let (mean, std) = py.detach(|| {
            let qs = m.ck.agent.critic_tar.q_values(&s, &a);
            let h = qs.len() as f64;
            let mut mean = vec![0.0; s.rows()];
            let mut std = vec![0.0; s.rows()];
            for i in 0..s.rows() {
                let mu = qs.iter().map(|q| q.get(i, 0) as f64).sum::<f64>() / h;
                let var = qs
                    .iter()
                    .map(|q| (q.get(i, 0) as f64 - mu).powi(2))
                    .sum::<f64>()
                    / h;
                mean[i] = mu;
                std[i] = var.sqrt();
            }
            (mean, std)
        });
        let lcb: Vec<f64> = mean.iter().zip(&std).map(|(m, s)| m - rho * s).collect();
        Ok((
            PyArray1::from_vec(py, mean),
            PyArray1::from_vec(py, std),
            PyArray1::from_vec(py, lcb),
        ))
    }

    /// `dac eval` on the model's own task: `n_episodes` episodes (default:
    /// the run's) seeded as the run's evaluation at this step; a dict of
    /// the report.
    #[pyo3(signature = (n_episodes=None))]
    fn evaluate_native(&self, py: Python<'_>, n_episodes: Option<usize>) -> PyResult<String> {
        let m = self.model()?;
        if n_episodes == Some(0) {
            return Err(value_err("n_episodes must be at least 1"));
        }
        let threads = self.threads;
        let dir = m.dir.clone();
        let r = py
            .detach(|| dac::train::eval_run(&dir, n_episodes, threads))
            .map_err(dac_err)?;
        serde_json::to_string(&r).map_err(|e| DacError::new_err(e.to_string()))
    }

    /// Episodes in the caller's environments (one adapter per episode),
    /// episode i reset with `seeds[i]` and acting with its own generator,
    /// as the run's evaluation (lockstep, one batched policy call per
    /// step); scored as the run scores. The stats as JSON.
    fn evaluate_envs(
        &self,
        py: Python<'_>,
        adapters: Vec<Py<PyAny>>,
        seeds: Vec<u64>,
    ) -> PyResult<String> {
        let m = self.model()?;
        if seeds.is_empty() || adapters.len() < seeds.len() {
            return Err(value_err(format!(
                "{} environments for {} episodes",
                adapters.len(),
                seeds.len()
            )));
        }
        let task = m.cfg.run.env;
        let mut envs: Vec<Box<dyn Env>> = adapters
            .into_iter()
            .map(|a| PyEnv::new(py, a, task).map(|e| Box::new(e) as Box<dyn Env>))
            .collect::<PyResult<_>>()?;
        if envs[0].obs_dim() != m.cfg.dac.obs_dim || envs[0].act_dim() != m.cfg.dac.act_dim {
            return Err(value_err(format!(
                "the environment has observations of {} and actions of {} values, the model {} and {}",
                envs[0].obs_dim(),
                envs[0].act_dim(),
                m.cfg.dac.obs_dim,
                m.cfg.dac.act_dim
            )));
        }
        let scoring = m.cfg.run.scoring();
        let stats = py
            .detach(|| {
                self.pool.install(|| {
                    dac::train::eval::evaluate_scored(&m.ck.agent, &mut envs, &seeds, scoring)
                })
            })
            .map_err(eval_err)?;
        serde_json::to_string(&stats).map_err(|e| DacError::new_err(e.to_string()))
    }

    /// The acting rule with the generator of the evaluation episode seeded
    /// `seed` ([`dac::train::eval::policy_rng`]): a hand-written episode
    /// loop calling `act` on each state acts as `evaluate` does.
    fn episode_policy(slf: Py<Learner>, py: Python<'_>, seed: u64) -> PyResult<EpisodePolicy> {
        slf.borrow(py).model()?;
        Ok(EpisodePolicy {
            learner: slf,
            rng: dac::train::eval::policy_rng(seed),
        })
    }

    /// The worker threads asked for (`None`: all cores).
    #[getter]
    fn threads(&self) -> Option<usize> {
        self.threads
    }

    /// The run's seed (the model's folder's, else the one given).
    #[getter]
    fn run_seed(&self) -> u64 {
        self.model
            .as_ref()
            .map_or(self.seed, |m| m.cfg.run.protocol.seed)
    }

    /// Steps of the newest checkpoint (0 before `fit`).
    #[getter]
    fn step(&self) -> u64 {
        self.model.as_ref().map_or(0, |m| m.ck.agent.step)
    }

    /// The run folder of the model, once there is one.
    #[getter]
    fn run_dir(&self) -> Option<PathBuf> {
        self.model.as_ref().map(|m| m.dir.clone())
    }

    /// The learner's settings (`config.toml`'s `[dac]`) as a JSON string.
    fn config_json(&self) -> PyResult<String> {
        let cfg = match &self.model {
            Some(m) => m.cfg.dac.clone(),
            None => {
                let base = match &self.preset {
                    Some(p) => DacConfig::preset(p).expect("checked"),
                    None => DacConfig::default(),
                };
                base.with_overrides(&self.overrides).map_err(value_err)?
            }
        };
        serde_json::to_string(&cfg).map_err(|e| DacError::new_err(e.to_string()))
    }
}

/// One evaluation episode's policy (see `Learner.episode_policy`).
#[pyclass(module = "dac._dac")]
struct EpisodePolicy {
    learner: Py<Learner>,
    rng: Rng,
}

#[pymethods]
impl EpisodePolicy {
    /// The action for one state (obs_dim,), clipped to [-1, 1] as the
    /// evaluation clips it.
    fn act(&mut self, py: Python<'_>, obs: Vec<f64>) -> PyResult<Vec<f64>> {
        let l = self.learner.borrow(py);
        let m = l.model()?;
        if obs.len() != m.cfg.dac.obs_dim {
            return Err(value_err(format!(
                "observation: {} values, the model's are {}",
                obs.len(),
                m.cfg.dac.obs_dim
            )));
        }
        let s = Tensor::from_fn(1, obs.len(), |_, j| obs[j] as f32);
        let rng = &mut self.rng;
        let pool = &l.pool;
        let a = py.detach(|| pool.install(|| m.act(&s, rng)));
        Ok((0..a.cols())
            .map(|j| (a.get(0, j) as f64).clamp(-1.0, 1.0))
            .collect())
    }
}

/// Where dac's own simulator of a locomotion task (`hopper`, `walker2d`,
/// `halfcheetah`; Gymnasium `v4` or `v5`) starts the episode reset with
/// `seed`: (qpos, qvel). dac draws reset noise from its own generator, so
/// a Gymnasium env put in this state runs the episode dac runs.
#[pyfunction]
fn reset_state(task: &str, version: &str, seed: u64) -> PyResult<(Vec<f64>, Vec<f64>)> {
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
fn eval_seeds(seed: u64, step: u64, n: usize) -> Vec<u64> {
    dac::train::eval::eval_seeds(seed, step, n)
}

/// `dac record` on the run folder `run_dir`: films its newest
/// checkpoint's evaluation episodes (or those seeded `seed`, `seed + 1`,
/// ...); the recording's JSON (what the sidecar file holds).
#[pyfunction]
#[pyo3(signature = (run_dir, out=None, episodes=1, seed=None, format=None, width=480, height=480, fps=50, caption=true, shadows=true, threads=None, force=false))]
#[allow(clippy::too_many_arguments)]
fn record(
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
        threads,
    };
    let rec = py.detach(|| dac::record::record(&args)).map_err(dac_err)?;
    serde_json::to_string(&rec).map_err(|e| DacError::new_err(e.to_string()))
}

/// Actions (rows x act) as a numpy array, clipped to [-1, 1] as the
/// evaluation clips them.
fn clipped_actions<'py>(py: Python<'py>, t: &Tensor<f32>) -> Bound<'py, PyArray2<f32>> {
    let mut v = t.to_row_major();
    for x in &mut v {
        *x = x.clamp(-1.0, 1.0);
    }
    let arr = numpy::ndarray::Array2::from_shape_vec((t.rows(), t.cols()), v).expect("shape");
    PyArray2::from_owned_array(py, arr)
}

fn load_model(py: Python<'_>, dir: &Path) -> PyResult<Model> {
    if !dir.exists() {
        return Err(PyFileNotFoundError::new_err(format!(
            "{}: no such directory",
            dir.display()
        )));
    }
    let dir = dir.to_path_buf();
    py.detach(|| -> anyhow::Result<Model> {
        let cfg = read_config(&dir)?;
        let ck = checkpoint::load_latest(&dir)?;
        let policy = FrozenPolicy::new(&ck.agent);
        Ok(Model {
            dir,
            cfg,
            ck,
            policy,
        })
    })
    .map_err(dac_err)
}

/// The eval.csv / metrics.csv rows of a run folder as a list of dicts.
#[pyfunction]
fn read_csv(py: Python<'_>, path: PathBuf) -> PyResult<Py<PyList>> {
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

#[pymodule]
fn _dac(m: &Bound<'_, PyModule>) -> PyResult<()> {
    // As the `dac` binaries do: freed tensor buffers stay in the process
    // (no page faults and zeroing on every update's activations).
    dac::runtime::keep_freed_memory();
    m.add("DacError", m.py().get_type::<DacError>())?;
    m.add("MAX_EPISODE_STEPS", dac::task::MAX_EPISODE_STEPS)?;
    m.add(
        "DEFAULT_MAX_EPISODE_STEPS",
        dac::task::DEFAULT_MAX_EPISODE_STEPS,
    )?;
    m.add_class::<Dataset>()?;
    m.add_class::<Learner>()?;
    m.add_function(wrap_pyfunction!(read_csv, m)?)?;
    m.add_function(wrap_pyfunction!(eval_seeds, m)?)?;
    m.add_function(wrap_pyfunction!(reset_state, m)?)?;
    m.add_function(wrap_pyfunction!(record, m)?)?;
    m.add_class::<EpisodePolicy>()?;
    Ok(())
}
