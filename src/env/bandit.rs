//! The paper's 2-D bandit (docs/ALGORITHM.md section 8): one state (the constant
//! observation `[0]`), 2-D actions, and one-step episodes (every step is
//! terminal, so the critic regresses the reward). The reward is
//!
//! ```text
//! r(a) = -||a - (0.4, -0.4)||_2 + eps,   eps ~ N(0, 0.5^2),
//! ```
//!
//! with the noise drawn from the episode's seeded generator.

use anyhow::{Result, bail};

use super::{Env, EnvSnapshot, Step, Task, check_action};
use crate::tensor::Rng;

/// The point the reward is centred on.
pub const REWARD_CENTRE: [f64; 2] = [0.4, -0.4];
/// Standard deviation of the reward noise.
pub const REWARD_NOISE: f64 = 0.5;

/// The noise-free reward -||a - (0.4, -0.4)||.
pub fn true_reward(a: [f64; 2]) -> f64 {
    -((a[0] - REWARD_CENTRE[0]).powi(2) + (a[1] - REWARD_CENTRE[1]).powi(2)).sqrt()
}

/// The 2-D bandit environment.
#[derive(Clone, Debug)]
pub struct Bandit {
    rng: Rng,
    running: bool,
    steps: usize,
}

impl Bandit {
    /// A bandit that needs a `reset` before its first step.
    pub fn new() -> Self {
        Bandit {
            rng: Rng::new(0),
            running: false,
            steps: 0,
        }
    }
}

impl Default for Bandit {
    fn default() -> Self {
        Self::new()
    }
}

impl Env for Bandit {
    fn task(&self) -> Task {
        Task::Bandit
    }
    fn obs_dim(&self) -> usize {
        1
    }
    fn act_dim(&self) -> usize {
        2
    }
    fn max_episode_steps(&self) -> usize {
        1
    }
    fn elapsed_steps(&self) -> usize {
        self.steps
    }

    fn reset(&mut self, seed: u64) -> Vec<f64> {
        self.rng = Rng::new(seed);
        self.running = true;
        self.steps = 0;
        vec![0.0]
    }

    fn step(&mut self, action: &[f64]) -> Result<Step> {
        check_action(Task::Bandit, action, 2)?;
        if !self.running {
            bail!("bandit: step without a running episode (every step is terminal: call reset)");
        }
        self.running = false;
        self.steps += 1;
        let reward = true_reward([action[0], action[1]]) + REWARD_NOISE * self.rng.normal();
        Ok(Step {
            obs: vec![0.0],
            reward,
            terminated: true,
            truncated: false,
            success: false,
        })
    }

    fn observation(&self) -> Vec<f64> {
        vec![0.0]
    }
    fn qpos(&self) -> &[f64] {
        &[]
    }
    fn qvel(&self) -> &[f64] {
        &[]
    }
    fn set_state(&mut self, _qpos: &[f64], _qvel: &[f64]) -> Result<Vec<f64>> {
        bail!("bandit: there is no simulator state to set (the state is the constant 0)")
    }
    fn snapshot(&self) -> EnvSnapshot {
        EnvSnapshot {
            physics: Vec::new(),
            steps: self.steps,
            running: self.running,
            rng: self.rng.clone(),
            extra: Vec::new(),
        }
    }
    fn restore(&mut self, snap: &EnvSnapshot) -> Result<()> {
        if !snap.physics.is_empty() {
            bail!(
                "bandit: the snapshot has {} physics values, a bandit has none",
                snap.physics.len()
            );
        }
        self.steps = snap.steps;
        self.running = snap.running;
        self.rng = snap.rng.clone();
        Ok(())
    }
}
