//! AntMaze: an ant robot walking to a goal in a maze of wall blocks, in
//! the two versions that exist (docs/ALGORITHM.md section 10):
//!
//! - [`Flavour::D4rlV0`] / [`Flavour::D4rlV2`]: D4RL's maze on D4RL's ant
//!   model (timestep 0.02, RK4, motors with ctrlrange +-30), what DAC's
//!   antmaze numbers are on. The start cell is the origin and the row index
//!   grows along y: wall cell (i, j) is a box at `(4j - 4, 4i - 4, 1)` of
//!   half-sizes `(2, 2, 1)`. Actions map to
//!   `ctrl = clip(-30 + (a + 1) / 2 * 60, -30, 30)`. Reset:
//!   `qpos = qpos0 + U(-0.1, 0.1)`, `qvel = 0.1 N(0, 1)`. Goal: the goal
//!   cell's position `4 (j - 1, i - 1)` plus `U(0, 1) + U(0, 0.5)` per
//!   axis, floored at 0; v0 draws it once per environment (from the goal
//!   seed), v2 at every reset. Reward 1 and termination when
//!   `||xy - goal|| <= 0.5`.
//! - [`Flavour::GymV4`]: gymnasium-robotics 1.4.2's `AntMaze_*-v4` on
//!   Gymnasium's ant model (timestep 0.01, ctrlrange +-1, gear 150;
//!   actions are the controls). The maze is centred on the origin with y
//!   mirrored: cell (i, j) has centre `((j + 0.5) 4 - 2 ncols, 2 nrows -
//!   (i + 0.5) 4)`. Reset: goal = a goal cell's centre + `U(-1, 1)^2`; the
//!   start cell is redrawn while its centre is within 2 of the goal; start
//!   = its centre + `U(-1, 1)^2`, other coordinates at `qpos0`, `qvel = 0`.
//!   Goal and start cells follow the map's marks
//!   ([`crate::task::maze`]: without marks, every free cell). Reward 1
//!   when `||xy - goal|| <= 0.45` (or `exp(-||xy - goal||)` with the dense
//!   reward); the episode terminates there only if `continuing` is off;
//!   with `continuing` and `reset_target` a reached goal is redrawn (until
//!   it is farther than 0.45) after the step's reward, when the map has
//!   more than one goal cell.
//!
//! - The Diverse_GR mazes ([`Flavour::GymV4DiverseGr`]) are
//!   gymnasium-robotics' `AntMaze_{Medium,Large}_Diverse_GR-v4`: the
//!   continuing gym flavour on the map whose marked (combined) cells are
//!   the only goals and starts.
//!
//! All: 5 MuJoCo steps per environment step, observation `qpos (15) ++
//! qvel (14)` (the gym flavour's `[achieved_goal, observation]`), time
//! limit the spec's (700 steps in umaze and 1000 in medium and large unless
//! a dataset's metadata says otherwise), success = the goal within the
//! radius in the new state.
//!
//! The task descriptions (maps, flavours, goal and start draws) are in
//! [`crate::task::maze`]; this module simulates them.

use std::sync::Arc;

use anyhow::{Result, bail};
use mujoco_rs::prelude::MjModel;

use super::mujoco::{SimState, asset_path, load_model_text};
use super::{Env, EnvSnapshot, Step, check_action};
use crate::task::Task;
use crate::task::maze::{AntMazeSpec, CELL, Flavour, GYM_GOAL_RADIUS, RewardType, dist};
use crate::tensor::Rng;

/// The MJCF text of the task: the flavour's ant model with a box per
/// wall cell (row-major) appended to the worldbody, and for the gym
/// flavour the `target` site.
pub fn mjcf(spec: &AntMazeSpec) -> Result<String> {
    let path = asset_path(spec.flavour.model_file())?;
    let text = std::fs::read_to_string(&path)
        .map_err(|e| anyhow::anyhow!("reading {}: {e}", path.display()))?;
    let Some(at) = text.rfind("</worldbody>") else {
        bail!("{}: no </worldbody> to add the maze to", path.display());
    };
    let h = 0.5 / 2.0 * CELL;
    let half = 0.5 * CELL;
    let mut maze = String::new();
    for (i, j) in spec.map.walls() {
        let [x, y] = spec.cell_centre((i, j));
        maze.push_str(&format!(
            "    <geom name=\"block_{i}_{j}\" pos=\"{x:?} {y:?} {h:?}\" size=\"{half:?} {half:?} {h:?}\" \
             type=\"box\" contype=\"1\" conaffinity=\"1\" rgba=\"0.7 0.5 0.3 1.0\"/>\n"
        ));
    }
    if !spec.flavour.is_d4rl() {
        maze.push_str(&format!(
            "    <site name=\"target\" pos=\"0 0 {h:?}\" size=\"{:?}\" rgba=\"1 0 0 0.7\" type=\"sphere\"/>\n",
            0.2 * CELL
        ));
    }
    Ok(format!("{}{maze}{}", &text[..at], &text[at..]))
}

/// An AntMaze environment (module docs).
#[derive(Debug)]
pub struct AntMaze {
    spec: AntMazeSpec,
    sim: SimState,
    goal: [f64; 2],
}

impl AntMaze {
    /// `n` environments of `spec` sharing one compiled model. The v0 goal
    /// is drawn from `goal_seed` (the same in all `n`); the other
    /// flavours draw theirs at every reset.
    pub fn many(spec: AntMazeSpec, goal_seed: u64, n: usize) -> Result<Vec<AntMaze>> {
        let what = format!("antmaze {}", spec.describe());
        if spec.flavour == Flavour::GymV4DiverseGr && spec.maze.diverse_gr_cells().is_none() {
            bail!("{what}: gymnasium-robotics has no Diverse_GR umaze (use gym-v4)");
        }
        let text = mjcf(&spec)?;
        let model = Arc::new(load_model_text(&text, &what)?);
        let (nq, nv, nu) = {
            let m = model.ffi();
            (m.nq as usize, m.nv as usize, m.nu as usize)
        };
        if nq != 15 || nv != 14 || nu != 8 {
            bail!(
                "{what}: the model has nq {nq}, nv {nv}, nu {nu}, not the ant's 15, 14, 8: \
                 is {} the right ant model?",
                spec.flavour.model_file()
            );
        }
        let goal = spec.draw_goal(&mut Rng::new(goal_seed));
        (0..n)
            .map(|_| {
                Ok(AntMaze {
                    spec: spec.clone(),
                    sim: SimState::new(model.clone(), &what)?,
                    goal,
                })
            })
            .collect()
    }

    /// The task.
    pub fn spec(&self) -> &AntMazeSpec {
        &self.spec
    }

    /// The current goal.
    pub fn goal(&self) -> [f64; 2] {
        self.goal
    }

    /// Sets the goal (as the parity tests and the gym flavour's options do).
    pub fn set_goal(&mut self, goal: [f64; 2]) {
        self.goal = goal;
    }

    /// `qpos0` of the model.
    pub fn init_qpos(&self) -> &[f64] {
        &self.sim.init_qpos
    }

    /// The compiled model (for structure checks).
    pub fn model(&self) -> &MjModel {
        self.sim.data.model()
    }

    /// The torso's (x, y).
    pub fn xy(&self) -> [f64; 2] {
        let q = self.sim.data.qpos();
        [q[0], q[1]]
    }

    /// Whether the torso is within the success radius of the goal.
    pub fn at_goal(&self) -> bool {
        dist(self.xy(), self.goal) <= self.spec.flavour.goal_radius()
    }
}

impl Env for AntMaze {
    fn task(&self) -> Task {
        Task::Antmaze
    }
    fn obs_dim(&self) -> usize {
        29
    }
    fn act_dim(&self) -> usize {
        8
    }
    fn max_episode_steps(&self) -> usize {
        self.spec.max_episode_steps
    }
    fn elapsed_steps(&self) -> usize {
        self.sim.steps
    }

    fn reset(&mut self, seed: u64) -> Vec<f64> {
        self.sim.begin_reset(seed);
        let nv = self.sim.data.qvel().len();
        let (qpos, qvel) = match self.spec.flavour {
            Flavour::D4rlV0 | Flavour::D4rlV2 => {
                if self.spec.flavour == Flavour::D4rlV2 {
                    self.goal = self.spec.draw_goal(&mut self.sim.rng);
                }
                let qpos: Vec<f64> = self
                    .sim
                    .init_qpos
                    .iter()
                    .map(|&q| q + self.sim.rng.uniform(-0.1, 0.1))
                    .collect();
                let qvel: Vec<f64> = (0..nv).map(|_| 0.1 * self.sim.rng.normal()).collect();
                (qpos, qvel)
            }
            Flavour::GymV4 { .. } | Flavour::GymV4DiverseGr => {
                self.goal = self.spec.draw_goal(&mut self.sim.rng);
                let start = self.spec.gym_start(self.goal, &mut self.sim.rng);
                let mut qpos = self.sim.init_qpos.clone();
                qpos[0] = start[0];
                qpos[1] = start[1];
                (qpos, vec![0.0; nv])
            }
        };
        self.sim.start(&qpos, &qvel);
        self.observation()
    }

    fn step(&mut self, action: &[f64]) -> Result<Step> {
        check_action(Task::Antmaze, action, 8)?;
        if !self.sim.running {
            bail!("antmaze: step without a running episode (call reset first)");
        }
        let d4rl = self.spec.flavour.is_d4rl();
        {
            let ctrl = self.sim.data.ctrl_mut();
            for (c, &a) in ctrl.iter_mut().zip(action) {
                *c = if d4rl {
                    (-30.0 + (a + 1.0) / 2.0 * 60.0).clamp(-30.0, 30.0)
                } else {
                    a
                };
            }
        }
        for _ in 0..5 {
            self.sim.data.step();
        }
        self.sim.steps += 1;
        let success = self.at_goal();
        let reward = match self.spec.reward {
            RewardType::Sparse => f64::from(u8::from(success)),
            RewardType::Dense => (-dist(self.xy(), self.goal)).exp(),
        };
        let terminated = match self.spec.flavour {
            Flavour::D4rlV0 | Flavour::D4rlV2 => success,
            Flavour::GymV4 { continuing, .. } => !continuing && success,
            Flavour::GymV4DiverseGr => false,
        };
        let truncated = self.sim.steps >= self.max_episode_steps();
        let obs = self.observation();
        if let Flavour::GymV4 {
            continuing: true,
            reset_target: true,
        } = self.spec.flavour
            && success
            && self.spec.gym_goal_cells().len() > 1
        {
            // gymnasium-robotics redraws only when there is another goal
            // cell to draw.
            let xy = self.xy();
            while dist(xy, self.goal) <= GYM_GOAL_RADIUS {
                self.goal = self.spec.draw_goal(&mut self.sim.rng);
            }
        }
        self.sim.running = !(terminated || truncated);
        Ok(Step {
            obs,
            reward,
            terminated,
            truncated,
            success,
        })
    }

    fn observation(&self) -> Vec<f64> {
        let mut obs = Vec::with_capacity(29);
        obs.extend_from_slice(self.sim.data.qpos());
        obs.extend_from_slice(self.sim.data.qvel());
        obs
    }

    fn qpos(&self) -> &[f64] {
        self.sim.data.qpos()
    }
    fn qvel(&self) -> &[f64] {
        self.sim.data.qvel()
    }

    fn set_state(&mut self, qpos: &[f64], qvel: &[f64]) -> Result<Vec<f64>> {
        self.sim.set_state(Task::Antmaze, qpos, qvel)?;
        Ok(self.observation())
    }

    fn snapshot(&self) -> EnvSnapshot {
        self.sim.snapshot(self.goal.to_vec())
    }

    fn set_goal(&mut self, goal: [f64; 2]) -> Result<()> {
        if goal.iter().any(|g| !g.is_finite()) {
            bail!("antmaze: the goal {goal:?} is not finite");
        }
        self.goal = goal;
        Ok(())
    }

    fn draw<'c>(&mut self, canvas: &'c mut super::render::Canvas) -> Result<&'c [u8]> {
        let view = super::render::View::maze_from_above(&self.spec);
        let goal = super::render::maze_goal_marker(self.goal);
        canvas.draw(&mut self.sim.data, &view, &[goal])
    }

    fn restore(&mut self, snap: &EnvSnapshot) -> Result<()> {
        if snap.extra.len() != 2 || snap.extra.iter().any(|x| !x.is_finite()) {
            bail!(
                "antmaze: the snapshot's goal has {} values, expected 2 finite ones",
                snap.extra.len()
            );
        }
        self.sim.restore(Task::Antmaze, snap)?;
        self.goal = [snap.extra[0], snap.extra[1]];
        Ok(())
    }
}
