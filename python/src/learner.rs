//! `Learner`: the settings before `fit`, then a run folder and its newest
//! checkpoint; `fit` is `dac train` run in chunks on its own thread.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

use numpy::{PyArray1, PyArray2, PyArray3, PyReadonlyArray2};
use pyo3::exceptions::PyKeyboardInterrupt;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use dac::dac::DacConfig;
use dac::env::Env;
use dac::task::Task;
use dac::task::names::{PRESETS, preset_key};
use dac::tensor::{Rng, Tensor};
use dac::train::checkpoint;
use dac::train::protocol::ProtocolArgs;
use dac::train::run::{Trained, train_until};
use dac::train::settings::{TrainArgs, config_text};

use crate::dataset::{Dataset, TempFolder};
use crate::errors::{DacError, dac_err, error_of, eval_err, line, value_err};
use crate::fitting::{Fitting, Msg};
use crate::gym_env::{PyEnv, env_maker};
use crate::model::{Model, clipped_actions, load_model, tensor};
use crate::policy::EpisodePolicy;

/// The learner: settings before `fit`, a run folder and its newest
/// checkpoint after.
#[pyclass(module = "dac._dac")]
pub(crate) struct Learner {
    pub(crate) preset: Option<String>,
    pub(crate) seed: u64,
    pub(crate) threads: Option<usize>,
    pub(crate) overrides: toml::Table,
    pub(crate) model: Option<Model>,
    pub(crate) fitting: Option<Fitting>,
    pub(crate) rng: Rng,
    /// The worker threads acting runs on (`threads`, as a run's pool).
    pub(crate) pool: Arc<rayon::ThreadPool>,
    /// The temporary folder of the arrays the model trains on, kept while
    /// the model lives ([`TempFolder`]).
    pub(crate) data_folder: Option<Arc<TempFolder>>,
}

/// The acting threads: `threads` workers (default: all cores), the calling
/// (Python) thread one of them when it is in no pool yet, so that acting
/// from it runs without handing the work to another thread; else a pool of
/// its own.
pub(crate) fn pool(threads: Option<usize>) -> PyResult<Arc<rayon::ThreadPool>> {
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
pub(crate) fn toml_value(key: &str, v: &Bound<'_, PyAny>) -> PyResult<toml::Value> {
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

impl Learner {
    pub(crate) fn model(&self) -> PyResult<&Model> {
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
    /// Takes the trained model's own settings (its preset and every
    /// `DacConfig` key but the sizes and the horizon) for a new run.
    fn adopt_model_settings(&mut self) -> PyResult<()> {
        let m = self.model()?;
        let mut t =
            toml::Table::try_from(&m.cfg.dac).map_err(|e| DacError::new_err(e.to_string()))?;
        for k in ["obs_dim", "act_dim", "total_steps"] {
            t.remove(k);
        }
        self.preset = Some(m.cfg.run.preset.clone()).filter(|p| p != "default");
        self.overrides = t;
        Ok(())
    }

    /// Starts a new run. The protocol's values not given (`None`) are
    /// `dac train`'s defaults, except `eval_every`: a tenth of `n_steps`
    /// (at least 1), so that a short fit evaluates.
    #[pyo3(signature = (dataset, n_steps, out, eval_every=None, eval_episodes=None, log_every=None, finetune_at=None, buffer_size=None, envs=None, reward_shaping=None, tensorboard=true))]
    #[allow(clippy::too_many_arguments)]
    fn fit_begin(
        &mut self,
        dataset: &Dataset,
        n_steps: u64,
        out: PathBuf,
        eval_every: Option<u64>,
        eval_episodes: Option<usize>,
        log_every: Option<u64>,
        finetune_at: Option<u64>,
        buffer_size: Option<usize>,
        envs: Option<Py<PyAny>>,
        reward_shaping: Option<String>,
        tensorboard: bool,
    ) -> PyResult<()> {
        let reward_shaping = reward_shaping
            .map(|r| {
                r.parse::<dac::data::RewardShaping>()
                    .map_err(|e| value_err(format!("reward_shaping: {}", line(&e))))
            })
            .transpose()?;
        let protocol = ProtocolArgs {
            steps: Some(n_steps),
            eval_every: Some(eval_every.unwrap_or((n_steps / 10).max(1))),
            eval_episodes,
            log_every,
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
        let args = TrainArgs {
            dataset: Some(dataset.path.clone()),
            env: dataset.env.clone(),
            flavour: dataset.flavour.clone(),
            preset: self.preset.clone(),
            protocol,
            threads: dac::runtime::ThreadArgs::new(self.threads),
            out: Some(out.clone()),
            overrides: (!self.overrides.is_empty()).then(|| self.overrides.clone()),
            quiet: true,
            envs: envs.map(|m| env_maker(m, task)),
            reward_shaping,
            no_tensorboard: !tensorboard,
            ..TrainArgs::default()
        };
        self.start_fitting(args, n_steps, out);
        Ok(())
    }

    /// Sets up the trained model's own run to go on for `n_steps` more
    /// updates (`dac train --resume --steps STEP+n`: its settings, folder
    /// and protocol; docs/ALGORITHM.md section 7 on the cosine horizon),
    /// on `dataset` (the recorded one, or the same data moved). Returns
    /// the run's new length.
    #[pyo3(signature = (dataset, n_steps, envs=None))]
    fn fit_continue(
        &mut self,
        dataset: &Dataset,
        n_steps: u64,
        envs: Option<Py<PyAny>>,
    ) -> PyResult<u64> {
        if n_steps == 0 {
            return Err(value_err("n_steps must be at least 1"));
        }
        let m = self.model()?;
        let total = m.ck.agent.step + n_steps;
        let out = m.dir.clone();
        let task = m.cfg.run.env;
        self.fitting = None;
        self.data_folder = dataset.temp.clone().or(self.data_folder.take());
        let args = TrainArgs {
            dataset: Some(dataset.path.clone()),
            protocol: ProtocolArgs {
                steps: Some(total),
                ..ProtocolArgs::default()
            },
            threads: dac::runtime::ThreadArgs::new(self.threads),
            out: Some(out.clone()),
            resume: true,
            quiet: true,
            envs: envs.map(|m| env_maker(m, task)),
            ..TrainArgs::default()
        };
        self.start_fitting(args, total, out);
        Ok(total)
    }

    /// Trains the set-up run to its next evaluation (or its end): returns
    /// (steps done, finished); the model is then that step's checkpoint.
    /// Ctrl-C stops the run at its next step and raises KeyboardInterrupt;
    /// the checkpoints on disk are whole.
    #[pyo3(signature = (on_wait=None))]
    fn fit_next(&mut self, py: Python<'_>, on_wait: Option<Py<PyAny>>) -> PyResult<(u64, bool)> {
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
        let mut waits = 0u32;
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
                            error_of(msg)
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
                    // The progress display, every half second of training.
                    waits += 1;
                    let shown = match &on_wait {
                        Some(cb) if waits.is_multiple_of(10) => cb.call0(py).map(|_| ()),
                        _ => Ok(()),
                    };
                    if let Err(e) = shown.and_then(|()| py.check_signals()) {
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
    /// checkpoint; `threads` workers act and train (default: all cores).
    #[staticmethod]
    #[pyo3(signature = (dir, threads=None))]
    fn load(py: Python<'_>, dir: PathBuf, threads: Option<usize>) -> PyResult<Learner> {
        if threads == Some(0) {
            return Err(value_err("threads must be at least 1"));
        }
        let m = load_model(py, &dir)?;
        let seed = m.cfg.run.protocol.seed;
        Ok(Learner {
            preset: Some(m.cfg.run.preset.clone()).filter(|p| p != "default"),
            seed,
            threads,
            overrides: toml::Table::new(),
            model: Some(m),
            fitting: None,
            rng: Rng::new(seed ^ 0x9e37_79b9),
            pool: pool(threads)?,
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
    #[pyo3(signature = (obs, deterministic=true, seed=None))]
    fn predict<'py>(
        &mut self,
        py: Python<'py>,
        obs: PyReadonlyArray2<'py, f32>,
        deterministic: bool,
        seed: Option<u64>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let m = self.model.as_ref().ok_or_else(|| {
            DacError::new_err("the model is not trained: call fit() or DAC.load(dir) first")
        })?;
        let s = tensor(&obs, "observations", m.cfg.dac.obs_dim)?;
        let pool = &self.pool;
        let a = match (deterministic, seed) {
            (true, seed) => {
                py.detach(|| pool.install(|| m.act_deterministic(&s, seed.unwrap_or(0))))
            }
            (false, Some(seed)) => {
                let mut rng = Rng::new(seed);
                py.detach(|| pool.install(|| m.act(&s, &mut rng)))
            }
            (false, None) => {
                let rng = &mut self.rng;
                py.detach(|| pool.install(|| m.act(&s, rng)))
            }
        };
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
