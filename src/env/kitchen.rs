//! Franka Kitchen (docs/ALGORITHM.md section 12): a 9-joint arm with a
//! gripper does four household tasks, in D4RL's rules (`kitchen-*-v0`) and
//! gymnasium-robotics 1.4.2's `FrankaKitchen-v1`.
//!
//! qpos: 0-6 arm, 7-8 fingers, 9-29 the objects (knobs, burners, light,
//! cabinets, microwave, the kettle's free joint). An action is a joint
//! velocity; with `q~` the robot positions of the last (noisy) observation
//! and `dt = 40 * timestep = 0.08`,
//!
//! ```text
//! v    = clip(2 clip(a, -1, 1), -10, 10)
//! ctrl = clip(q~ + v dt, pos_lo, pos_hi)     (the position actuators' targets)
//! ```
//!
//! then 40 MuJoCo steps. Every observation is noisy: each entry gets
//! `ratio * amp * u` with `u ~ U(-1, 1)`, the amplitudes of the robot's
//! configuration file ([`POS_NOISE_AMP`], [`VEL_NOISE_AMP`]). Per
//! observation the draws are, in this order: robot qpos (9), robot qvel
//! (9), object qpos (21), object qvel (D4RL 21 = `qvel[8..29]`,
//! gymnasium-robotics 20 = `qvel[9..29]`).
//!
//! - D4RL: ratio 0.1 everywhere; observation (60) = noisy robot qpos |
//!   noisy object qpos | the goal vector (30 zeros but the tasks' goals at
//!   their indices); a task counts as done on the *noisy* positions.
//! - gymnasium-robotics: ratio 0.01 for the robot and 0.0005 for the
//!   objects (whose qpos amplitudes it takes one index early,
//!   `amp[8..29]`); the Dict observation flattened in gymnasium's sorted-key
//!   order: `achieved_goal` (the tasks in name order, their clean qpos) |
//!   `desired_goal` (their goals) | `observation` (noisy robot qpos, qvel,
//!   object qpos, qvel: 59); a task counts as done on the clean positions.
//!
//! Reward = the number of remaining tasks done after the step; done tasks
//! are removed (unless the spec keeps them, as Minari's recordings did);
//! the episode terminates once every task has been done; 280 steps.
//! Success = every task done. Reset: MuJoCo's default data, the fixed
//! [`INIT_QPOS`], zero velocities.

use std::sync::Arc;

use anyhow::{Result, bail};
use mujoco_rs::prelude::MjModel;

use super::mujoco::{SimState, load_model_file};
use super::{Env, EnvSnapshot, Step, Task, check_action};
use crate::task::manipulation::{KitchenSpec, KitchenTask, ManipFlavour};

/// gymnasium-robotics' model file, inside the assets folder.
pub const KITCHEN_XML: &str =
    "gymnasium_robotics/kitchen_franka/kitchen_assets/kitchen_env_model.xml";

/// The D4RL flavour's model: the same file with the robot's pedestal
/// visual only, as in D4RL's own model (`scripts/setup.sh` writes it).
pub const KITCHEN_D4RL_XML: &str =
    "gymnasium_robotics/kitchen_franka/kitchen_assets/kitchen_env_model_d4rl.xml";

/// The start state of every episode (both flavours).
pub const INIT_QPOS: [f64; 30] = [
    1.48388023e-01,
    -1.76848573e00,
    1.84390296e00,
    -2.47685760e00,
    2.60252026e-01,
    7.12533105e-01,
    1.59515394e00,
    4.79267505e-02,
    3.71350919e-02,
    -2.66279850e-04,
    -5.18043486e-05,
    3.12877220e-05,
    -4.51199853e-05,
    -3.90842156e-06,
    -4.22629655e-05,
    6.28065475e-05,
    4.04984708e-05,
    4.62730939e-04,
    -2.26906415e-04,
    -4.65501369e-04,
    -6.44129196e-03,
    -1.77048263e-03,
    1.08009684e-03,
    -2.69397440e-01,
    3.50383255e-01,
    1.61944683e00,
    1.00618764e00,
    4.06395120e-03,
    -6.62095997e-03,
    -2.68278933e-04,
];

/// Position noise amplitudes of `qpos0` ... `qpos29` (franka_config.xml,
/// the same numbers in D4RL and gymnasium-robotics).
pub const POS_NOISE_AMP: [f64; 30] = [
    0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, // robot
    0.005, 0.005, // desk slides
    0.0005, 0.0005, 0.0005, 0.0005, 0.0005, 0.0005, // buttons, lights
    0.005, 0.005, 0.005, 0.1, 0.1, 0.1, 0.005, 0.005, 0.005, 0.1, 0.1, 0.1, 0.005,
];

/// Velocity noise amplitudes of `qpos0` ... `qpos29`.
pub const VEL_NOISE_AMP: [f64; 30] = [
    0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, // robot
    0.005, 0.005, 0.005, 0.005, 0.005, 0.005, 0.005, 0.005, // desk, buttons, lights
    0.005, 0.005, 0.005, 0.1, 0.1, 0.1, 0.005, 0.005, 0.005, 0.1, 0.1, 0.1, 0.005,
];

/// Position bounds of the nine robot joints.
pub const ROBOT_POS_BOUND: [(f64, f64); 9] = [
    (-2.9, 2.9),
    (-1.8, 1.8),
    (-2.9, 2.9),
    (-3.1, 0.0),
    (-2.9, 2.9),
    (0.0, 3.8),
    (-2.9, 2.9),
    (0.0, 0.04),
    (0.0, 0.04),
];

/// Velocity bound of the robot joints.
pub const ROBOT_VEL_BOUND: f64 = 10.0;

/// MuJoCo steps per environment step.
const FRAME_SKIP: usize = 40;

/// A Franka Kitchen environment.
#[derive(Debug)]
pub struct Kitchen {
    spec: KitchenSpec,
    sim: SimState,
    /// Per task of the spec: still to do.
    remaining: Vec<bool>,
    /// Per task of the spec: done in this episode.
    done: Vec<bool>,
    /// The robot positions of the last observation (noisy): the base of
    /// the next action.
    last_robot_qpos: [f64; 9],
    /// The current observation (its noise drawn once).
    obs: Vec<f64>,
    /// The `U(-1, 1)` draws of the current observation.
    noise: Vec<f64>,
    dt: f64,
}

impl Kitchen {
    /// `n` environments of `spec` sharing one loaded model.
    pub fn many(spec: KitchenSpec, n: usize) -> Result<Vec<Kitchen>> {
        if spec.max_episode_steps == 0 {
            bail!("kitchen: the time limit must be at least 1 step");
        }
        if spec.tasks.is_empty() {
            bail!("kitchen: an episode needs at least one task");
        }
        let xml = match spec.flavour {
            ManipFlavour::D4rl => KITCHEN_D4RL_XML,
            ManipFlavour::GymV1 => KITCHEN_XML,
        };
        let model = Arc::new(load_model_file(xml)?);
        let (nq, nv, nu) = {
            let m = model.ffi();
            (m.nq as usize, m.nv as usize, m.nu as usize)
        };
        if (nq, nv, nu) != (30, 29, 9) {
            bail!(
                "{xml}: the model has nq {nq}, nv {nv}, nu {nu}; the kitchen needs 30, 29, 9: \
                 is it gymnasium-robotics 1.4.2's file?"
            );
        }
        let dt = model.ffi().opt.timestep * FRAME_SKIP as f64;
        let k = spec.tasks.len();
        (0..n)
            .map(|_| {
                Ok(Kitchen {
                    spec: spec.clone(),
                    sim: SimState::new(model.clone(), "kitchen")?,
                    remaining: vec![true; k],
                    done: vec![false; k],
                    last_robot_qpos: [0.0; 9],
                    obs: Vec::new(),
                    noise: Vec::new(),
                    dt,
                })
            })
            .collect()
    }

    /// The task definition this environment follows.
    pub fn spec(&self) -> &KitchenSpec {
        &self.spec
    }

    /// The shared model.
    pub fn model(&self) -> &MjModel {
        self.sim.data.model()
    }

    /// The `U(-1, 1)` draws of the current observation, in the order of
    /// the module docs (60 for D4RL, 59 for gymnasium-robotics).
    pub fn noise(&self) -> &[f64] {
        &self.noise
    }

    /// The tasks not yet done (in the spec's order).
    pub fn remaining(&self) -> Vec<KitchenTask> {
        self.pick(&self.remaining)
    }

    /// The tasks done in this episode.
    pub fn completed(&self) -> Vec<KitchenTask> {
        self.pick(&self.done)
    }

    fn pick(&self, flags: &[bool]) -> Vec<KitchenTask> {
        self.spec
            .tasks
            .iter()
            .zip(flags)
            .filter(|(_, f)| **f)
            .map(|(t, _)| *t)
            .collect()
    }

    /// Draws per observation: robot qpos and qvel (9 + 9), object qpos
    /// (21), object qvel (D4RL 21, gymnasium-robotics 20).
    fn noise_len(&self) -> usize {
        match self.spec.flavour {
            ManipFlavour::D4rl => 60,
            ManipFlavour::GymV1 => 59,
        }
    }

    /// Draws the noise of a new observation and builds it.
    fn observe(&mut self) {
        let d4rl = self.spec.flavour == ManipFlavour::D4rl;
        let (robot_ratio, obj_ratio) = if d4rl { (0.1, 0.1) } else { (0.01, 0.0005) };
        let draws = self.noise_len();
        let rng = &mut self.sim.rng;
        self.noise = (0..draws).map(|_| rng.uniform(-1.0, 1.0)).collect();
        let u = &self.noise;
        let (qpos, qvel) = (self.sim.data.qpos(), self.sim.data.qvel());
        let robot_qpos: Vec<f64> = (0..9)
            .map(|i| qpos[i] + robot_ratio * POS_NOISE_AMP[i] * u[i])
            .collect();
        let robot_qvel: Vec<f64> = (0..9)
            .map(|i| qvel[i] + robot_ratio * VEL_NOISE_AMP[i] * u[9 + i])
            .collect();
        // gymnasium-robotics takes the object amplitudes one index early.
        let pos_amp = |i: usize| {
            if d4rl {
                POS_NOISE_AMP[i]
            } else {
                POS_NOISE_AMP[i - 1]
            }
        };
        let obj_qpos: Vec<f64> = (9..30)
            .map(|i| qpos[i] + obj_ratio * pos_amp(i) * u[18 + i - 9])
            .collect();
        let obj_qvel: Vec<f64> = if d4rl {
            (8..29)
                .map(|i| qvel[i] + obj_ratio * VEL_NOISE_AMP[i + 1] * u[39 + i - 8])
                .collect()
        } else {
            (9..29)
                .map(|i| qvel[i] + obj_ratio * VEL_NOISE_AMP[i] * u[39 + i - 9])
                .collect()
        };
        self.last_robot_qpos.copy_from_slice(&robot_qpos);
        let mut obs = Vec::with_capacity(self.spec.obs_dim());
        if d4rl {
            obs.extend_from_slice(&robot_qpos);
            obs.extend_from_slice(&obj_qpos);
            let mut goal = [0.0; 30];
            for t in &self.spec.tasks {
                goal[t.indices()].copy_from_slice(t.goal());
            }
            obs.extend_from_slice(&goal);
        } else {
            let sorted = self.spec.sorted_tasks();
            for t in &sorted {
                obs.extend_from_slice(&qpos[t.indices()]);
            }
            for t in &sorted {
                obs.extend_from_slice(t.goal());
            }
            obs.extend_from_slice(&robot_qpos);
            obs.extend_from_slice(&robot_qvel);
            obs.extend_from_slice(&obj_qpos);
            obs.extend_from_slice(&obj_qvel);
        }
        self.obs = obs;
    }
}

impl Env for Kitchen {
    fn task(&self) -> Task {
        Task::Kitchen
    }
    fn obs_dim(&self) -> usize {
        self.spec.obs_dim()
    }
    fn act_dim(&self) -> usize {
        9
    }
    fn max_episode_steps(&self) -> usize {
        self.spec.max_episode_steps
    }
    fn elapsed_steps(&self) -> usize {
        self.sim.steps
    }

    fn reset(&mut self, seed: u64) -> Vec<f64> {
        self.sim.begin_reset(seed);
        self.sim.start(&INIT_QPOS, &[0.0; 29]);
        self.remaining.iter_mut().for_each(|r| *r = true);
        self.done.iter_mut().for_each(|d| *d = false);
        self.observe();
        self.obs.clone()
    }

    fn step(&mut self, action: &[f64]) -> Result<Step> {
        check_action(Task::Kitchen, action, 9)?;
        if !self.sim.running {
            bail!("kitchen: step without a running episode (call reset first)");
        }
        for (i, c) in self.sim.data.ctrl_mut().iter_mut().enumerate() {
            let v = (2.0 * action[i].clamp(-1.0, 1.0)).clamp(-ROBOT_VEL_BOUND, ROBOT_VEL_BOUND);
            let (lo, hi) = ROBOT_POS_BOUND[i];
            *c = (self.last_robot_qpos[i] + v * self.dt).clamp(lo, hi);
        }
        for _ in 0..FRAME_SKIP {
            self.sim.data.step();
        }
        self.observe();
        // The positions tasks are judged on: the noisy observed ones
        // (D4RL) or the simulator's (gymnasium-robotics).
        let judged: &[f64] = match self.spec.flavour {
            ManipFlavour::D4rl => &self.obs[..30],
            ManipFlavour::GymV1 => self.sim.data.qpos(),
        };
        let mut reward = 0.0;
        for (k, t) in self.spec.tasks.iter().enumerate() {
            if self.remaining[k] && t.done_in(judged) {
                reward += 1.0;
                self.done[k] = true;
                if self.spec.remove_completed {
                    self.remaining[k] = false;
                }
            }
        }
        let all_done = self.done.iter().all(|&d| d);
        let terminated = self.spec.terminate_on_completion && all_done;
        self.sim.steps += 1;
        let at_limit = self.sim.steps >= self.spec.max_episode_steps;
        // gymnasium's TimeLimit marks the last step truncated even when it
        // terminates; D4RL's gym counted it as terminal only.
        let truncated = at_limit && (self.spec.flavour == ManipFlavour::GymV1 || !terminated);
        self.sim.running = !(terminated || truncated);
        Ok(Step {
            obs: self.obs.clone(),
            reward,
            terminated,
            truncated,
            success: all_done,
        })
    }

    fn observation(&self) -> Vec<f64> {
        self.obs.clone()
    }

    fn tasks_completed(&self) -> Option<usize> {
        Some(self.done.iter().filter(|&&d| d).count())
    }

    fn qpos(&self) -> &[f64] {
        self.sim.data.qpos()
    }
    fn qvel(&self) -> &[f64] {
        self.sim.data.qvel()
    }

    /// Puts the state in place and observes it (a fresh noise draw, which
    /// the next action is relative to).
    fn set_state(&mut self, qpos: &[f64], qvel: &[f64]) -> Result<Vec<f64>> {
        self.sim.set_state(Task::Kitchen, qpos, qvel)?;
        self.observe();
        Ok(self.obs.clone())
    }

    /// The task flags, the last robot positions and the observation are
    /// the task's own state.
    fn snapshot(&self) -> EnvSnapshot {
        let flag = |b: &bool| if *b { 1.0 } else { 0.0 };
        let mut extra: Vec<f64> = self.remaining.iter().map(flag).collect();
        extra.extend(self.done.iter().map(flag));
        extra.extend_from_slice(&self.last_robot_qpos);
        extra.extend_from_slice(&self.obs);
        extra.extend_from_slice(&self.noise);
        self.sim.snapshot(extra)
    }

    fn draw<'c>(&mut self, canvas: &'c mut super::render::Canvas) -> Result<&'c [u8]> {
        canvas.draw(&mut self.sim.data, &super::render::View::kitchen(), &[])
    }

    fn restore(&mut self, snap: &EnvSnapshot) -> Result<()> {
        let k = self.spec.tasks.len();
        let noise = self.noise_len();
        let want = 2 * k + 9 + self.spec.obs_dim() + noise;
        if snap.extra.len() != want {
            bail!(
                "kitchen: the snapshot has {} task values, this kitchen's have {want} (is it of \
                 another task list or flavour?)",
                snap.extra.len()
            );
        }
        self.sim.restore(Task::Kitchen, snap)?;
        let e = &snap.extra;
        self.remaining = e[..k].iter().map(|&x| x != 0.0).collect();
        self.done = e[k..2 * k].iter().map(|&x| x != 0.0).collect();
        self.last_robot_qpos.copy_from_slice(&e[2 * k..2 * k + 9]);
        let o = 2 * k + 9;
        self.obs = e[o..o + self.spec.obs_dim()].to_vec();
        self.noise = e[o + self.spec.obs_dim()..].to_vec();
        Ok(())
    }
}
