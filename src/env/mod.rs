//! Environments a policy acts in: the paper's 2-D bandit (docs/ALGORITHM.md section 8),
//! the MuJoCo locomotion tasks Hopper, Walker2d and HalfCheetah with
//! Gymnasium v4 semantics (the task definitions behind D4RL's `*-v2` data)
//! and v5 semantics (Minari's `mujoco/*` data),
//! and AntMaze in D4RL's and gymnasium-robotics' versions ([`antmaze`],
//! section 10; made with [`AntMaze::many`], as they need a maze and a goal
//! seed) with its scripted navigator ([`navigator`]), and the appendix's
//! Adroit pen ([`pen`]) and Franka Kitchen ([`kitchen`]) in D4RL's and
//! gymnasium-robotics' rules (section 12).
//!
//! Every environment implements [`Env`]: `reset(seed)` starts an episode and
//! returns the first observation; `step(action)` advances it and returns a
//! [`Step`] `(obs, reward, terminated, truncated)`. An episode ends when
//! `terminated` (the task's own end, e.g. the hopper fell) or `truncated`
//! (the time limit, 1000 steps for the locomotion tasks) is set; stepping an
//! ended episode is an error until the next `reset`.
//!
//! Observations and actions are `f64`, and so is the physics. Environments
//! are `Send` and independent of each other, so an evaluator can keep
//! `Vec<Box<dyn Env>>` (see [`make_envs`]) and step them in lockstep, from one
//! thread or several:
//!
//! ```no_run
//! use dac::env::make_envs;
//! use dac::task::Task;
//! # fn main() -> anyhow::Result<()> {
//! let mut envs = make_envs(Task::Hopper, 10)?;
//! let mut obs: Vec<Vec<f64>> = envs.iter_mut().zip(0u64..).map(|(e, s)| e.reset(s)).collect();
//! let mut live = vec![true; envs.len()];
//! while live.iter().any(|&l| l) {
//!     for (i, env) in envs.iter_mut().enumerate() {
//!         if !live[i] {
//!             continue;
//!         }
//!         let action = vec![0.0; env.act_dim()]; // one batched policy call in practice
//!         let step = env.step(&action)?;
//!         live[i] = !step.done();
//!         obs[i] = step.obs;
//!     }
//! }
//! # Ok(())
//! # }
//! ```

pub mod antmaze;
pub mod bandit;
pub mod kitchen;
pub mod mujoco;
pub mod navigator;
pub mod pen;
pub mod render;

use anyhow::{Result, bail};
use serde::{Deserialize, Serialize};

use crate::task::manipulation::{KITCHEN_COMPLETE_TASKS, KitchenSpec, ManipFlavour, PenSpec};
use crate::task::{SimSpec, Task};
use crate::tensor::Rng;
pub use antmaze::AntMaze;
pub use bandit::Bandit;
pub use kitchen::Kitchen;
pub use mujoco::{Locomotion, LocomotionSpec, MUJOCO_ASSETS_VAR, mujoco_assets_dir};
pub use pen::Pen;

/// The outcome of one environment step.
#[derive(Clone, Debug, PartialEq)]
pub struct Step {
    /// Observation after the step (`obs_dim` entries).
    pub obs: Vec<f64>,
    /// Reward of the transition.
    pub reward: f64,
    /// The task ended on its own (a terminal state: mask 0 for the critic).
    pub terminated: bool,
    /// The time limit cut the episode (not a terminal state).
    pub truncated: bool,
    /// The task's goal is reached in the new state (antmaze; always false
    /// for tasks without a goal).
    pub success: bool,
}

impl Step {
    /// `terminated || truncated`: the episode is over and needs a `reset`.
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

/// Everything that decides an environment's future: restoring it into an
/// environment of the same task continues the episode exactly as the
/// original would (the online phase of `dac train` checkpoints its
/// fine-tuning environment this way).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EnvSnapshot {
    /// The simulator's integration state (MuJoCo's `mjSTATE_INTEGRATION`:
    /// time, qpos, qvel, actuator activations, the solver's warm start,
    /// controls and applied forces); empty for the bandit.
    pub physics: Vec<f64>,
    /// Steps taken in the current episode.
    pub steps: usize,
    /// Whether an episode is running.
    pub running: bool,
    /// The environment's own generator (reset noise).
    pub rng: Rng,
    /// Task state outside the simulator (antmaze: the goal), empty otherwise.
    #[serde(default)]
    pub extra: Vec<f64>,
}

/// An episodic environment with `f64` observations and actions.
pub trait Env: Send + std::fmt::Debug {
    /// The task this environment simulates.
    fn task(&self) -> Task;

    /// Observation length.
    fn obs_dim(&self) -> usize;

    /// Action length.
    fn act_dim(&self) -> usize;

    /// Steps after which an episode is truncated (1000 for the locomotion
    /// tasks; 1 for the bandit, whose every step is terminal).
    fn max_episode_steps(&self) -> usize;

    /// Steps taken in the current episode.
    fn elapsed_steps(&self) -> usize;

    /// Starts a new episode with its randomness drawn from `seed` (the same
    /// seed gives the same episode start) and returns the first observation.
    fn reset(&mut self, seed: u64) -> Vec<f64>;

    /// Applies `action` (`act_dim` finite entries). Fails if the action has
    /// the wrong length or a non-finite entry, or if no episode is running
    /// (before the first `reset`, or after `terminated`/`truncated`).
    /// Actions are not clipped here (as in Gymnasium): MuJoCo clamps the
    /// controls to the model's range, while the control cost uses the action
    /// as given, so callers clip to [-1, 1] first.
    fn step(&mut self, action: &[f64]) -> Result<Step>;

    /// The observation of the current state.
    fn observation(&self) -> Vec<f64>;

    /// Generalised positions of the simulator (empty for the bandit).
    fn qpos(&self) -> &[f64];

    /// Generalised velocities of the simulator (empty for the bandit).
    fn qvel(&self) -> &[f64];

    /// Puts the simulator in the exact state `(qpos, qvel)` and returns the
    /// observation there. Leaves the step counter and the episode status as
    /// they are (call it right after `reset` to start an episode from an
    /// explicit state). Fails for the bandit, which has no such state.
    fn set_state(&mut self, qpos: &[f64], qvel: &[f64]) -> Result<Vec<f64>>;

    /// The whole state ([`EnvSnapshot`]).
    fn snapshot(&self) -> EnvSnapshot;

    /// Puts the environment in the state `snap` (taken from an environment
    /// of the same task); fails if it does not fit this environment.
    fn restore(&mut self, snap: &EnvSnapshot) -> Result<()>;

    /// Tasks done so far in this episode, for tasks made of several (the
    /// kitchen); `None` for the others.
    fn tasks_completed(&self) -> Option<usize> {
        None
    }

    /// Draws the current state on `canvas` with the task's camera
    /// ([`render`]) and returns the picture (rows of RGB pixels, top
    /// first); fails for the bandit, which has no scene.
    fn draw<'c>(&mut self, canvas: &'c mut render::Canvas) -> Result<&'c [u8]> {
        let _ = canvas;
        bail!("{} has no MuJoCo scene to draw", self.task())
    }

    /// Sets the goal of a goal-reaching task (antmaze); fails for tasks
    /// without one.
    fn set_goal(&mut self, goal: [f64; 2]) -> Result<()> {
        let _ = goal;
        bail!("{} has no goal to set", self.task())
    }
}

/// A fresh environment for `task`. The MuJoCo tasks load their model file
/// (see [`mujoco_assets_dir`]); antmaze needs its maze ([`AntMaze::many`]).
pub fn make_env(task: Task) -> Result<Box<dyn Env>> {
    Ok(make_envs(task, 1)?.pop().expect("one environment"))
}

/// `n` independent environments for `task`, for lockstep evaluation. MuJoCo
/// tasks share one loaded model (read-only) and own their simulation data
/// (the pen, whose target is in the model, owns a copy). Pen and kitchen
/// get D4RL's rules (the kitchen with the complete/partial tasks).
pub fn make_envs(task: Task, n: usize) -> Result<Vec<Box<dyn Env>>> {
    match task {
        Task::Bandit => Ok((0..n)
            .map(|_| Box::new(Bandit::new()) as Box<dyn Env>)
            .collect()),
        Task::Hopper | Task::Walker2d | Task::Halfcheetah => Ok(Locomotion::many(task, n)?
            .into_iter()
            .map(|e| Box::new(e) as Box<dyn Env>)
            .collect()),
        Task::Antmaze => bail!(
            "an antmaze environment needs its maze and flavour: use AntMaze::many (dac train \
             takes them from the file name, --maze and --antmaze-flavour)"
        ),
        Task::Pen => make_sim_envs(&SimSpec::Pen(PenSpec::new(ManipFlavour::D4rl)), n, 0),
        Task::Kitchen => make_sim_envs(
            &SimSpec::Kitchen(KitchenSpec::new(
                ManipFlavour::D4rl,
                &KITCHEN_COMPLETE_TASKS,
            )),
            n,
            0,
        ),
        Task::Custom => bail!(
            "a custom task has no simulator in dac: evaluate it in your own environment (the \
             Python API's eval_env)"
        ),
    }
}

/// `n` environments of exactly `sim` (version, time limit, maze map,
/// flavour); an antmaze v0 goal is drawn from `goal_seed`.
pub fn make_sim_envs(sim: &SimSpec, n: usize, goal_seed: u64) -> Result<Vec<Box<dyn Env>>> {
    match sim {
        SimSpec::Locomotion {
            task,
            version,
            max_episode_steps,
        } => {
            let Some(mut spec) = LocomotionSpec::of_version(*task, *version) else {
                bail!("{task} is not a MuJoCo locomotion task");
            };
            spec.max_episode_steps = *max_episode_steps;
            Ok(Locomotion::many_of(spec, n)?
                .into_iter()
                .map(|e| Box::new(e) as Box<dyn Env>)
                .collect())
        }
        SimSpec::AntMaze(spec) => Ok(AntMaze::many(spec.clone(), goal_seed, n)?
            .into_iter()
            .map(|e| Box::new(e) as Box<dyn Env>)
            .collect()),
        SimSpec::Pen(spec) => Ok(Pen::many(*spec, n)?
            .into_iter()
            .map(|e| Box::new(e) as Box<dyn Env>)
            .collect()),
        SimSpec::Kitchen(spec) => Ok(Kitchen::many(spec.clone(), n)?
            .into_iter()
            .map(|e| Box::new(e) as Box<dyn Env>)
            .collect()),
    }
}

/// Checks an action's length and values; shared by the environments.
pub(crate) fn check_action(task: Task, action: &[f64], act_dim: usize) -> Result<()> {
    if action.len() != act_dim {
        bail!(
            "{task}: the action has {} entries, the task takes {act_dim}",
            action.len()
        );
    }
    if let Some(i) = action.iter().position(|a| !a.is_finite()) {
        bail!("{task}: action entry {i} is {} (not finite)", action[i]);
    }
    Ok(())
}
