//! MuJoCo locomotion tasks with Gymnasium's v4 semantics (Hopper-v4,
//! Walker2d-v4, HalfCheetah-v4; D4RL's `*-v2` datasets were recorded on the
//! same definitions) and v5 semantics (Minari's `mujoco/*` datasets),
//! simulated by the MuJoCo 3.17.0 library through `mujoco-rs`.
//!
//! One environment step applies the action as the control for `frame_skip`
//! MuJoCo steps (hopper 4, walker2d 4, halfcheetah 5), so
//! `dt = timestep * frame_skip`. With `x` the root's horizontal position,
//!
//! ```text
//! x_velocity = (x_after - x_before) / dt
//! reward     = w_fwd * x_velocity + healthy_reward - w_ctrl * sum_i a_i^2
//! ```
//!
//! with `w_fwd = 1` and `w_ctrl = 1e-3` (hopper, walker2d) or `0.1`
//! (halfcheetah); the healthy reward is 1 for hopper and walker2d and
//! absent for halfcheetah. v4 gives it on every step, the terminal
//! (unhealthy) one included; v5 only in a healthy state, so the step that
//! falls gets none. v5's walker2d loads `walker2d_v5.xml` (both feet with
//! friction 1.9; v4's right foot has 0.9); everything else is the same in
//! both versions.
//!
//! Health (all bounds strict; unhealthy = terminated):
//! - hopper: every entry of `(qpos, qvel)[2..]` in (-100, 100),
//!   `z = qpos[1]` in (0.7, inf), `angle = qpos[2]` in (-0.2, 0.2);
//! - walker2d: `z` in (0.8, 2.0), `angle` in (-1, 1);
//! - halfcheetah never terminates.
//!
//! Observation: `(qpos[1..], qvel)`, the x position left out; hopper and
//! walker2d clip the velocities to [-10, 10] in the observation (not in the
//! simulation). Episodes are truncated after 1000 steps (or a dataset's
//! `max_episode_steps`).
//!
//! Reset: MuJoCo's default data (`mj_resetData`), then
//! `qpos = qpos0 + U(-c, c)` and `qvel = U(-c, c)` with `c = 5e-3`
//! (hopper, walker2d), or `qpos = qpos0 + U(-0.1, 0.1)` and
//! `qvel = 0.1 * N(0, 1)` (halfcheetah); then `mj_forward`.
//!
//! Set-up: the MuJoCo library and the model files come from
//! `bash scripts/setup.sh` (into `.deps/mujoco/{lib,assets}`). The model
//! files are looked up in `$DAC_MUJOCO_ASSETS` if set, else in the
//! repository's `.deps/mujoco/assets`.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Once};

use anyhow::{Context, Result, bail};
use mujoco_rs::logging::set_log_handler;
use mujoco_rs::mujoco_c::{mj_version, mjVERSION_HEADER};
use mujoco_rs::prelude::{MjData, MjModel};
use mujoco_rs::wrappers::mj_logging::{MjLogMessage, MjtLogLevel};
use mujoco_rs::wrappers::mj_model::traits::ModelType;

use super::{Env, EnvSnapshot, Step, Task, check_action};
use crate::task::EnvVersion;
use crate::tensor::Rng;

/// Environment variable naming the folder that holds hopper.xml,
/// walker2d.xml and half_cheetah.xml.
pub const MUJOCO_ASSETS_VAR: &str = "DAC_MUJOCO_ASSETS";

/// The model folder the repository's set-up fills.
const DEFAULT_ASSETS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/.deps/mujoco/assets");

/// Where the model files are looked up: `$DAC_MUJOCO_ASSETS`, else the
/// repository's `.deps/mujoco/assets`.
pub fn mujoco_assets_dir() -> PathBuf {
    match std::env::var_os(MUJOCO_ASSETS_VAR) {
        Some(dir) if !dir.is_empty() => PathBuf::from(dir),
        _ => PathBuf::from(DEFAULT_ASSETS),
    }
}

/// How a reset perturbs the initial state `(qpos0, 0)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ResetNoise {
    /// `qpos += U(-c, c)`, `qvel += U(-c, c)`.
    Uniform(f64),
    /// `qpos += U(-c, c)`, `qvel += c * N(0, 1)`.
    UniformQposNormalQvel(f64),
}

/// Health rules of hopper and walker2d (open intervals).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HealthRules {
    /// Bonus added to every step's reward.
    pub healthy_reward: f64,
    /// Range of the torso height `qpos[1]`.
    pub z_range: (f64, f64),
    /// Range of the torso angle `qpos[2]`.
    pub angle_range: (f64, f64),
    /// Range of every entry of `(qpos, qvel)[2..]`, if checked (hopper).
    pub state_range: Option<(f64, f64)>,
}

/// The v4 or v5 definition of one locomotion task.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LocomotionSpec {
    /// The task.
    pub task: Task,
    /// Gymnasium's version of it.
    pub version: EnvVersion,
    /// Model file name inside the assets folder.
    pub xml: &'static str,
    /// MuJoCo steps per environment step.
    pub frame_skip: usize,
    /// Weight of the forward velocity in the reward.
    pub forward_reward_weight: f64,
    /// Weight of the control cost `sum a^2`.
    pub ctrl_cost_weight: f64,
    /// Health rules; `None` = never terminates (halfcheetah).
    pub health: Option<HealthRules>,
    /// Reset noise.
    pub reset_noise: ResetNoise,
    /// Bound of the velocities in the observation, if clipped.
    pub obs_qvel_clip: Option<f64>,
    /// Steps after which an episode is truncated.
    pub max_episode_steps: usize,
}

impl LocomotionSpec {
    /// The Gymnasium v4 definition of `task`; `None` for non-MuJoCo tasks.
    pub fn of(task: Task) -> Option<LocomotionSpec> {
        LocomotionSpec::of_version(task, EnvVersion::V4)
    }

    /// The Gymnasium definition of `task` in `version`; `None` for
    /// non-MuJoCo tasks.
    pub fn of_version(task: Task, version: EnvVersion) -> Option<LocomotionSpec> {
        let base = LocomotionSpec {
            task,
            version,
            xml: "",
            frame_skip: 4,
            forward_reward_weight: 1.0,
            ctrl_cost_weight: 1e-3,
            health: None,
            reset_noise: ResetNoise::Uniform(5e-3),
            obs_qvel_clip: Some(10.0),
            max_episode_steps: 1000,
        };
        match task {
            Task::Hopper => Some(LocomotionSpec {
                xml: "hopper.xml",
                health: Some(HealthRules {
                    healthy_reward: 1.0,
                    z_range: (0.7, f64::INFINITY),
                    angle_range: (-0.2, 0.2),
                    state_range: Some((-100.0, 100.0)),
                }),
                ..base
            }),
            Task::Walker2d => Some(LocomotionSpec {
                xml: match version {
                    EnvVersion::V4 => "walker2d.xml",
                    EnvVersion::V5 => "walker2d_v5.xml",
                },
                health: Some(HealthRules {
                    healthy_reward: 1.0,
                    z_range: (0.8, 2.0),
                    angle_range: (-1.0, 1.0),
                    state_range: None,
                }),
                ..base
            }),
            Task::Halfcheetah => Some(LocomotionSpec {
                xml: "half_cheetah.xml",
                frame_skip: 5,
                ctrl_cost_weight: 0.1,
                reset_noise: ResetNoise::UniformQposNormalQvel(0.1),
                obs_qvel_clip: None,
                ..base
            }),
            Task::Antmaze | Task::Bandit | Task::Pen | Task::Kitchen | Task::Custom => None,
        }
    }
}

/// Fails with a clear message unless the loaded MuJoCo library is the
/// version the bindings were generated for (mujoco-rs would panic).
fn check_library_version() -> Result<()> {
    // SAFETY: mj_version only reads a constant of the loaded library.
    check_version(unsafe { mj_version() } as u32, mjVERSION_HEADER)
}

/// Compares MuJoCo version numbers (`major * 1e6 + minor * 1e3 + patch`).
fn check_version(linked: u32, wanted: u32) -> Result<()> {
    if linked != wanted {
        let v = |n: u32| format!("{}.{}.{}", n / 1_000_000, n / 1000 % 1000, n % 1000);
        bail!(
            "the MuJoCo library loaded at run time is version {}, but dac needs {}: \
             run `bash scripts/setup.sh` and rebuild (and check LD_LIBRARY_PATH for another libmujoco)",
            v(linked),
            v(wanted)
        );
    }
    Ok(())
}

/// MuJoCo's own message handler prints to stdout and appends to
/// `MUJOCO_LOG.TXT` in the working directory; route messages to stderr
/// instead, as one line each.
fn mujoco_message(message: &MjLogMessage) {
    let level = match message.level() {
        MjtLogLevel::mjLOG_ERROR => "error",
        MjtLogLevel::mjLOG_WARNING => "warning",
        _ => return,
    };
    let subject = message.subject();
    // Gymnasium's half_cheetah.xml uses this attribute; MuJoCo 3.17 still
    // applies it and warns on every load.
    if subject.contains("'settotalmass' is deprecated") {
        return;
    }
    match message.body() {
        Some(body) if !body.is_empty() => eprintln!("MuJoCo {level}: {subject}: {body}"),
        _ => eprintln!("MuJoCo {level}: {subject}"),
    }
}

static LOG_ROUTING: Once = Once::new();

/// Checks the library version and routes MuJoCo's messages; every model
/// load in `dac` goes through here first.
fn prepare_mujoco() -> Result<()> {
    check_library_version()?;
    // All MuJoCo use in `dac` starts with a model load, so no other thread
    // runs MuJoCo while the first caller installs the handler (later
    // callers wait on the `Once`).
    // SAFETY: see above; the handler is thread-safe (it only writes stderr).
    LOG_ROUTING.call_once(|| unsafe { set_log_handler(mujoco_message) });
    Ok(())
}

/// The path of the model file `xml` in the assets folder, with a clear
/// error when it is missing.
pub(crate) fn asset_path(xml: &str) -> Result<PathBuf> {
    let dir = mujoco_assets_dir();
    let path = dir.join(xml);
    if !path.is_file() {
        let from = if std::env::var_os(MUJOCO_ASSETS_VAR).is_some_and(|d| !d.is_empty()) {
            format!("${MUJOCO_ASSETS_VAR}")
        } else {
            "the repository's .deps (override with $DAC_MUJOCO_ASSETS)".to_string()
        };
        bail!(
            "MuJoCo model file {} is missing (looked in {from}): run `bash scripts/setup.sh`",
            path.display()
        );
    }
    Ok(path)
}

/// Loads the model file `xml` from the assets folder.
pub(crate) fn load_model_file(xml: &str) -> Result<MjModel> {
    prepare_mujoco()?;
    let path = asset_path(xml)?;
    MjModel::from_xml(&path)
        .map_err(|e| anyhow::anyhow!("{}: cannot load the model: {e}", path.display()))
}

/// Compiles a model from MJCF text built in memory (`what` names it in
/// errors).
pub(crate) fn load_model_text(text: &str, what: &str) -> Result<MjModel> {
    prepare_mujoco()?;
    MjModel::from_xml_string(text)
        .map_err(|e| anyhow::anyhow!("{what}: cannot load the model: {e}"))
}

/// The bookkeeping every MuJoCo environment of `dac` shares: the
/// simulation data on a shared model (or, for the pen, whose target lives
/// in the model, an own copy `M = Box<MjModel>`), `qpos0`, the reset
/// generator, the step count and whether an episode runs; with the checked
/// `set_state` and the snapshot / restore of [`EnvSnapshot`], written once
/// here.
#[derive(Debug)]
pub(crate) struct SimState<M: ModelType = Arc<MjModel>> {
    /// MuJoCo's data on the model.
    pub data: MjData<M>,
    /// `qpos0` of the model: the state every reset perturbs.
    pub init_qpos: Vec<f64>,
    /// The environment's own generator (reset noise, goals).
    pub rng: Rng,
    /// Steps taken in the current episode.
    pub steps: usize,
    /// Whether an episode is running.
    pub running: bool,
}

impl<M: ModelType + std::fmt::Debug> SimState<M> {
    /// Fresh data on `model`; `what` names the environment in errors.
    pub fn new(model: M, what: &str) -> Result<SimState<M>> {
        let data = MjData::try_new(model)
            .map_err(|e| anyhow::anyhow!("{what}: cannot allocate MuJoCo data: {e}"))?;
        let init_qpos = data.qpos().to_vec();
        Ok(SimState {
            data,
            init_qpos,
            rng: Rng::new(0),
            steps: 0,
            running: false,
        })
    }

    /// The first half of a reset: the generator from `seed`, MuJoCo's
    /// default data.
    pub fn begin_reset(&mut self, seed: u64) {
        self.rng = Rng::new(seed);
        self.data.reset();
    }

    /// The second half: the start state written, a new episode running.
    pub fn start(&mut self, qpos: &[f64], qvel: &[f64]) {
        self.steps = 0;
        self.running = true;
        write_state(&mut self.data, qpos, qvel);
    }

    /// [`Env::set_state`]: checked, the counters left alone.
    pub fn set_state(&mut self, task: Task, qpos: &[f64], qvel: &[f64]) -> Result<()> {
        put_checked_state(&mut self.data, task, qpos, qvel)
    }

    /// [`Env::snapshot`], with the task's own state `extra`.
    pub fn snapshot(&self, extra: Vec<f64>) -> EnvSnapshot {
        EnvSnapshot {
            physics: self.data.state(INTEGRATION_STATE).into_vec(),
            steps: self.steps,
            running: self.running,
            rng: self.rng.clone(),
            extra,
        }
    }

    /// [`Env::restore`] of everything but the task's own state.
    pub fn restore(&mut self, task: Task, snap: &EnvSnapshot) -> Result<()> {
        restore_physics(&mut self.data, task, &snap.physics)?;
        self.steps = snap.steps;
        self.running = snap.running;
        self.rng = snap.rng.clone();
        Ok(())
    }
}

/// A Hopper, Walker2d or HalfCheetah environment (Gymnasium v4 or v5).
#[derive(Debug)]
pub struct Locomotion {
    spec: LocomotionSpec,
    sim: SimState,
    /// Seconds per environment step, `timestep * frame_skip`.
    dt: f64,
}

impl Locomotion {
    /// A fresh v4 environment for `task` (needs a `reset` before stepping).
    pub fn new(task: Task) -> Result<Locomotion> {
        Ok(Self::many(task, 1)?.pop().expect("one environment"))
    }

    /// `n` v4 environments sharing one loaded model.
    pub fn many(task: Task, n: usize) -> Result<Vec<Locomotion>> {
        let spec = LocomotionSpec::of(task)
            .with_context(|| format!("{task} is not a MuJoCo locomotion task"))?;
        Self::many_of(spec, n)
    }

    /// `n` environments of `spec` sharing one loaded model.
    pub fn many_of(spec: LocomotionSpec, n: usize) -> Result<Vec<Locomotion>> {
        let task = spec.task;
        if spec.max_episode_steps == 0 {
            bail!("{task}: the time limit must be at least 1 step");
        }
        let model = Arc::new(load_model_file(spec.xml)?);
        let (nq, nv, nu) = {
            let m = model.ffi();
            (m.nq as usize, m.nv as usize, m.nu as usize)
        };
        if nq + nv != task.obs_dim() + 1 || nu != task.act_dim() {
            bail!(
                "{}: the model has nq {nq}, nv {nv}, nu {nu}, which does not fit {task} \
                 (observation {}, action {}): is it the Gymnasium {} model file?",
                Path::new(spec.xml).display(),
                task.obs_dim(),
                task.act_dim(),
                spec.version
            );
        }
        let dt = model.ffi().opt.timestep * spec.frame_skip as f64;
        (0..n)
            .map(|_| {
                Ok(Locomotion {
                    spec,
                    sim: SimState::new(model.clone(), task.name())?,
                    dt,
                })
            })
            .collect()
    }

    /// The task definition this environment follows.
    pub fn spec(&self) -> &LocomotionSpec {
        &self.spec
    }

    /// The initial positions `qpos0` that resets perturb.
    pub fn init_qpos(&self) -> &[f64] {
        &self.sim.init_qpos
    }

    /// Seconds of simulated time per environment step.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Whether the current state is healthy (always true for halfcheetah).
    pub fn is_healthy(&self) -> bool {
        let Some(h) = self.spec.health else {
            return true;
        };
        let inside = |x: f64, (lo, hi): (f64, f64)| lo < x && x < hi;
        let (qpos, qvel) = (self.sim.data.qpos(), self.sim.data.qvel());
        let state_ok = h
            .state_range
            .is_none_or(|r| qpos[2..].iter().chain(qvel).all(|&s| inside(s, r)));
        state_ok && inside(qpos[1], h.z_range) && inside(qpos[2], h.angle_range)
    }
}

impl Env for Locomotion {
    fn task(&self) -> Task {
        self.spec.task
    }
    fn obs_dim(&self) -> usize {
        self.spec.task.obs_dim()
    }
    fn act_dim(&self) -> usize {
        self.spec.task.act_dim()
    }
    fn max_episode_steps(&self) -> usize {
        self.spec.max_episode_steps
    }
    fn elapsed_steps(&self) -> usize {
        self.sim.steps
    }

    fn reset(&mut self, seed: u64) -> Vec<f64> {
        self.sim.begin_reset(seed);
        let uniform = |rng: &mut Rng, c: f64| rng.uniform(-c, c);
        let mut qpos = self.sim.init_qpos.clone();
        let mut qvel = vec![0.0; self.sim.data.qvel().len()];
        match self.spec.reset_noise {
            ResetNoise::Uniform(c) => {
                qpos.iter_mut()
                    .for_each(|q| *q += uniform(&mut self.sim.rng, c));
                qvel.iter_mut()
                    .for_each(|v| *v += uniform(&mut self.sim.rng, c));
            }
            ResetNoise::UniformQposNormalQvel(c) => {
                qpos.iter_mut()
                    .for_each(|q| *q += uniform(&mut self.sim.rng, c));
                qvel.iter_mut()
                    .for_each(|v| *v += c * self.sim.rng.normal());
            }
        }
        self.sim.start(&qpos, &qvel);
        self.observation()
    }

    fn step(&mut self, action: &[f64]) -> Result<Step> {
        let task = self.spec.task;
        check_action(task, action, self.act_dim())?;
        if !self.sim.running {
            bail!("{task}: step without a running episode (call reset first)");
        }
        let x_before = self.sim.data.qpos()[0];
        self.sim.data.ctrl_mut().copy_from_slice(action);
        for _ in 0..self.spec.frame_skip {
            self.sim.data.step();
        }
        let x_after = self.sim.data.qpos()[0];
        let x_velocity = (x_after - x_before) / self.dt;
        let ctrl_cost = self.spec.ctrl_cost_weight * action.iter().fold(0.0, |s, a| s + a * a);
        let forward_reward = self.spec.forward_reward_weight * x_velocity;
        let healthy = self.is_healthy();
        let reward = match self.spec.health {
            // v4 pays the healthy reward on the falling step too, v5 not.
            Some(h) if healthy || self.spec.version == EnvVersion::V4 => {
                (forward_reward + h.healthy_reward) - ctrl_cost
            }
            Some(_) => (forward_reward + 0.0) - ctrl_cost,
            None => forward_reward - ctrl_cost,
        };
        let terminated = !healthy;
        self.sim.steps += 1;
        let truncated = self.sim.steps >= self.spec.max_episode_steps;
        self.sim.running = !(terminated || truncated);
        Ok(Step {
            obs: self.observation(),
            reward,
            terminated,
            truncated,
            success: false,
        })
    }

    fn observation(&self) -> Vec<f64> {
        let qpos = &self.sim.data.qpos()[1..];
        let qvel = self.sim.data.qvel();
        let mut obs = Vec::with_capacity(qpos.len() + qvel.len());
        obs.extend_from_slice(qpos);
        match self.spec.obs_qvel_clip {
            Some(c) => obs.extend(qvel.iter().map(|v| v.clamp(-c, c))),
            None => obs.extend_from_slice(qvel),
        }
        obs
    }

    fn qpos(&self) -> &[f64] {
        self.sim.data.qpos()
    }
    fn qvel(&self) -> &[f64] {
        self.sim.data.qvel()
    }

    fn set_state(&mut self, qpos: &[f64], qvel: &[f64]) -> Result<Vec<f64>> {
        self.sim.set_state(self.spec.task, qpos, qvel)?;
        Ok(self.observation())
    }

    fn snapshot(&self) -> EnvSnapshot {
        self.sim.snapshot(Vec::new())
    }

    fn draw<'c>(&mut self, canvas: &'c mut super::render::Canvas) -> Result<&'c [u8]> {
        let view = super::render::View::locomotion(self.spec.task);
        canvas.draw(&mut self.sim.data, &view, &[])
    }

    fn restore(&mut self, snap: &EnvSnapshot) -> Result<()> {
        if !snap.extra.is_empty() {
            bail!(
                "{}: the snapshot is of another task (it has a goal)",
                self.spec.task
            );
        }
        self.sim.restore(self.spec.task, snap)
    }
}

/// Writes `(qpos, qvel)` into `data` after checking their sizes and
/// values, and recomputes the derived quantities (`mj_forward`), as
/// Gymnasium's `set_state` does. Shared by the MuJoCo environments.
pub(crate) fn put_checked_state<M: ModelType>(
    data: &mut MjData<M>,
    task: Task,
    qpos: &[f64],
    qvel: &[f64],
) -> Result<()> {
    let (nq, nv) = (data.qpos().len(), data.qvel().len());
    if qpos.len() != nq || qvel.len() != nv {
        bail!(
            "{task}: set_state got qpos of {} and qvel of {} entries, the model has {nq} and {nv}",
            qpos.len(),
            qvel.len()
        );
    }
    if qpos.iter().chain(qvel).any(|x| !x.is_finite()) {
        bail!("{task}: set_state got a non-finite qpos/qvel entry");
    }
    write_state(data, qpos, qvel);
    Ok(())
}

/// Writes `(qpos, qvel)` (of the model's sizes) and runs `mj_forward`.
pub(crate) fn write_state<M: ModelType>(data: &mut MjData<M>, qpos: &[f64], qvel: &[f64]) {
    data.qpos_mut().copy_from_slice(qpos);
    data.qvel_mut().copy_from_slice(qvel);
    data.forward();
}

/// Puts a snapshot's integration state ([`INTEGRATION_STATE`]) back into
/// `data`, checked against the model. Shared by the MuJoCo environments.
pub(crate) fn restore_physics<M: ModelType>(
    data: &mut MjData<M>,
    task: Task,
    physics: &[f64],
) -> Result<()> {
    let want = data.model().state_size(INTEGRATION_STATE);
    if physics.len() != want {
        bail!(
            "{task}: the snapshot has {} physics values, this model's integration state has {want}",
            physics.len()
        );
    }
    if physics.iter().any(|x| !x.is_finite()) {
        bail!("{task}: the snapshot has a non-finite physics value");
    }
    data.set_state(physics, INTEGRATION_STATE)
        .map_err(|e| anyhow::anyhow!("{task}: cannot restore the snapshot: {e}"))?;
    // Positions of bodies etc. follow from the restored state; the next
    // step recomputes them anyway, and the observation reads qpos/qvel.
    data.forward();
    Ok(())
}

/// MuJoCo's `mjSTATE_INTEGRATION`: everything `mj_step` reads, the
/// solver's warm start included, so a restored simulation steps exactly as
/// the original.
pub(crate) const INTEGRATION_STATE: u32 = mujoco_rs::mujoco_c::mjtState::mjSTATE_INTEGRATION as u32;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn version_mismatch_is_a_clear_error() {
        assert!(check_version(3_017_000, 3_017_000).is_ok());
        let err = check_version(4_001_002, 3_017_000).unwrap_err().to_string();
        assert!(
            err.contains("version 4.1.2") && err.contains("needs 3.17.0"),
            "{err}"
        );
        assert!(err.contains("scripts/setup.sh"), "{err}");
        // The library this crate was built against is the one loaded.
        assert!(check_library_version().is_ok());
    }
}
