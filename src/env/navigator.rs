//! A scripted AntMaze navigator, and `dac collect --env antmaze-MAZE`,
//! which records it as a small D4RL-layout antmaze file (docs/ALGORITHM.md
//! section 10).
//!
//! The navigator walks D4RL's ant (the `d4rl-*` flavours) with a trot: the
//! two diagonal leg pairs swing in antiphase,
//!
//! ```text
//! hip_k*   = mid(hip_k)   + s_k A sin(phi + p_k)
//! ankle_k* = mid(ankle_k) + sign(mid(ankle_k)) B cos(phi + p_k)
//! tau      = clip(kp (q* - q) - kd qdot, -30, 30),   a = tau / 30
//! ```
//!
//! with `p = (0, pi, 0, pi)` over the actuators' legs (4, 1, 2, 3), `A = 0.5`,
//! `B = 0.4`, `kp = 30`, `kd = 2`. The hip signs `s` choose the body axis
//! the trot moves along (`(1, -1, -1, 1)`: x, `(1, 1, -1, -1)`: y) and the
//! direction of the phase `phi` (advanced by `+-0.4` per step) the way
//! along it (`+0.4` moves towards -x or -y), about 6 cm per step. Each step
//! it picks, in the torso's frame, the axis and way that most reduce the
//! distance to the next waypoint: the centre of the next cell on a
//! breadth-first shortest path through the free cells, or the target
//! itself in its own cell.
//!
//! A collection (module [`collect_antmaze`]): episodes in the `d4rl-v0`
//! maze whose goal is drawn from the seed; half start at D4RL's start (the
//! environment's reset), half at a uniformly drawn free cell ("multistart");
//! the navigator heads for the goal in half the episodes and otherwise for
//! a random free cell (a new one each time it gets there). Actions get
//! `N(0, 0.1^2)` noise and are clipped to [-1, 1]. Rewards are those of
//! the goal (1 within 0.5 of it), a goal step is terminal, and an episode
//! is cut at the maze's time limit (a timeout) or when the file is full.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

use super::Env;
use super::antmaze::{AntMaze, AntMazeSpec, Flavour, Maze};
use crate::atomic::write_atomic_with;
use crate::data::d4rl::{self, Columns, Extras, MetaValue, RawDataset};
use crate::tensor::Rng;

/// Hip amplitude A (rad).
const HIP_AMPLITUDE: f64 = 0.5;
/// Ankle amplitude B (rad).
const ANKLE_AMPLITUDE: f64 = 0.4;
/// Phase advance per step (rad).
const PHASE_STEP: f64 = 0.4;
/// PD gains on the joint targets.
const KP: f64 = 30.0;
const KD: f64 = 2.0;
/// Leg phases over the actuator pairs.
const LEG_PHASE: [f64; 4] = [0.0, std::f64::consts::PI, 0.0, std::f64::consts::PI];
/// Hip signs of the trot along the body x and y axes.
const HIP_SIGNS_X: [f64; 4] = [1.0, -1.0, -1.0, 1.0];
const HIP_SIGNS_Y: [f64; 4] = [1.0, 1.0, -1.0, -1.0];
/// Std of the action noise.
const ACTION_NOISE: f64 = 0.1;

/// The scripted navigator of one ant (module docs).
#[derive(Clone, Debug)]
pub struct Navigator {
    spec: AntMazeSpec,
    /// (qpos index, qvel index, joint middle) per actuator.
    joints: Vec<(usize, usize, f64)>,
    phase: f64,
}

impl Navigator {
    /// A navigator for the ant in `env` (a `d4rl-*` flavour).
    pub fn new(env: &AntMaze) -> Result<Navigator> {
        let spec = env.spec().clone();
        if !spec.flavour.is_d4rl() {
            bail!(
                "the scripted navigator walks D4RL's ant (a d4rl-* flavour), not {}",
                spec.flavour
            );
        }
        let m = env.model();
        let joints = m
            .actuator_trnid()
            .iter()
            .map(|t| {
                let j = t[0] as usize;
                let r = m.jnt_range()[j];
                (
                    m.jnt_qposadr()[j] as usize,
                    m.jnt_dofadr()[j] as usize,
                    0.5 * (r[0] + r[1]),
                )
            })
            .collect();
        Ok(Navigator {
            spec,
            joints,
            phase: 0.0,
        })
    }

    /// The next point to walk to on the way from the ant's cell to
    /// `target`.
    pub fn waypoint(&self, xy: [f64; 2], target: [f64; 2]) -> [f64; 2] {
        let here = self.cell_of(xy);
        let goal = self.cell_of(target);
        match shortest_path(self.spec.maze, here, goal) {
            Some(path) if path.len() >= 2 => self.spec.cell_centre(path[1]),
            _ => target,
        }
    }

    /// The cell holding `xy` (D4RL frame), clamped to the map.
    pub fn cell_of(&self, [x, y]: [f64; 2]) -> (usize, usize) {
        let (si, sj) = self.spec.maze.start_cell();
        let (rows, cols) = self.spec.maze.shape();
        let i = ((y / 4.0).round() + si as f64).clamp(0.0, rows as f64 - 1.0);
        let j = ((x / 4.0).round() + sj as f64).clamp(0.0, cols as f64 - 1.0);
        (i as usize, j as usize)
    }

    /// The action (in [-1, 1]) that walks the ant towards `target`.
    pub fn act(&mut self, qpos: &[f64], qvel: &[f64], target: [f64; 2]) -> Vec<f64> {
        let xy = [qpos[0], qpos[1]];
        let w = self.waypoint(xy, target);
        let (ex, ey) = (w[0] - xy[0], w[1] - xy[1]);
        let (qw, qx, qy, qz) = (qpos[3], qpos[4], qpos[5], qpos[6]);
        let yaw = (2.0 * (qw * qz + qx * qy)).atan2(1.0 - 2.0 * (qy * qy + qz * qz));
        let (c, s) = (yaw.cos(), yaw.sin());
        let (bx, by) = (c * ex + s * ey, -s * ex + c * ey);
        let (signs, toward) = if bx.abs() >= by.abs() {
            (HIP_SIGNS_X, bx)
        } else {
            (HIP_SIGNS_Y, by)
        };
        // A positive phase advance walks towards the negative axis.
        self.phase += if toward < 0.0 {
            PHASE_STEP
        } else {
            -PHASE_STEP
        };
        let mut a = vec![0.0; self.joints.len()];
        for (k, &(qi, vi, mid)) in self.joints.iter().enumerate() {
            let leg = k / 2;
            let ph = self.phase + LEG_PHASE[leg];
            let target = if k % 2 == 0 {
                mid + signs[leg] * HIP_AMPLITUDE * ph.sin()
            } else {
                mid + mid.signum() * ANKLE_AMPLITUDE * ph.cos()
            };
            let tau = (KP * (target - qpos[qi]) - KD * qvel[vi]).clamp(-30.0, 30.0);
            a[k] = tau / 30.0;
        }
        a
    }
}

/// A shortest path of free cells from `from` to `to` (both ends included),
/// 4-connected; `None` if either is a wall or they are not connected.
pub fn shortest_path(
    maze: Maze,
    from: (usize, usize),
    to: (usize, usize),
) -> Option<Vec<(usize, usize)>> {
    let (rows, cols) = maze.shape();
    if maze.is_wall(from.0, from.1) || maze.is_wall(to.0, to.1) {
        return None;
    }
    let mut prev = vec![vec![None; cols]; rows];
    let mut seen = vec![vec![false; cols]; rows];
    let mut q = VecDeque::from([from]);
    seen[from.0][from.1] = true;
    while let Some((i, j)) = q.pop_front() {
        if (i, j) == to {
            let mut path = vec![to];
            let mut c = to;
            while let Some(p) = prev[c.0][c.1] {
                path.push(p);
                c = p;
            }
            path.reverse();
            return Some(path);
        }
        let next = [
            (i.wrapping_sub(1), j),
            (i + 1, j),
            (i, j.wrapping_sub(1)),
            (i, j + 1),
        ];
        for (a, b) in next {
            if a < rows && b < cols && !seen[a][b] && !maze.is_wall(a, b) {
                seen[a][b] = true;
                prev[a][b] = Some((i, j));
                q.push_back((a, b));
            }
        }
    }
    None
}

/// What a collection made.
#[derive(Clone, Debug, PartialEq)]
pub struct AntMazeCollection {
    /// The file written.
    pub file: PathBuf,
    /// Rows.
    pub rows: usize,
    /// Episodes (the last may be cut by the row budget).
    pub episodes: usize,
    /// Episodes that reached the goal.
    pub successes: usize,
    /// The goal the rewards are relabelled to.
    pub goal: [f64; 2],
}

/// The collected file's name for `maze`: a D4RL name (`play` for the
/// multistart, single-goal data of the larger mazes), so `dac train`
/// finds the preset and the `d4rl-v0` flavour from it.
pub fn collection_name(maze: Maze) -> &'static str {
    match maze {
        Maze::Umaze => "antmaze-umaze-v0.hdf5",
        Maze::Medium => "antmaze-medium-play-v0.hdf5",
        Maze::Large => "antmaze-large-play-v0.hdf5",
    }
}

/// `dac collect --env antmaze-MAZE`: `rows` steps of the navigator (module
/// docs) written to `out/<collection_name>`, atomically.
pub fn collect_antmaze(
    maze: Maze,
    rows: usize,
    seed: u64,
    out: &Path,
) -> Result<AntMazeCollection> {
    if rows == 0 {
        bail!("--rows must be at least 1");
    }
    let spec = AntMazeSpec::new(maze, Flavour::D4rlV0);
    let mut env = AntMaze::many(spec.clone(), seed, 1)?.remove(0);
    let goal = env.goal();
    let mut nav = Navigator::new(&env)?;
    let mut rng = Rng::new(seed ^ 0xa17_3a2e);
    let cells = maze.free_cells();
    let mut raw = RawDataset {
        obs_dim: 29,
        act_dim: 8,
        ..RawDataset::default()
    };
    let mut next_obs = Vec::new();
    let (mut qpos_rows, mut qvel_rows) = (Vec::new(), Vec::new());
    let (mut episodes, mut successes) = (0usize, 0usize);
    while raw.len < rows {
        let mut obs = env.reset(rng.next_u64());
        if rng.uniform(0.0, 1.0) < 0.5 {
            let c = spec.cell_centre(cells[rng.below(cells.len())]);
            let mut q = env.qpos().to_vec();
            q[0] = c[0] + rng.uniform(-1.0, 1.0);
            q[1] = c[1] + rng.uniform(-1.0, 1.0);
            let v = env.qvel().to_vec();
            obs = env.set_state(&q, &v)?;
        }
        let to_goal = rng.uniform(0.0, 1.0) < 0.5;
        let mut target = goal;
        if !to_goal {
            target = spec.cell_centre(cells[rng.below(cells.len())]);
        }
        episodes += 1;
        loop {
            if !to_goal {
                let xy = env.xy();
                if ((xy[0] - target[0]).powi(2) + (xy[1] - target[1]).powi(2)).sqrt() < 1.0 {
                    target = spec.cell_centre(cells[rng.below(cells.len())]);
                }
            }
            let mut a = nav.act(env.qpos(), env.qvel(), target);
            for x in &mut a {
                *x = (*x + ACTION_NOISE * rng.normal()).clamp(-1.0, 1.0);
            }
            qpos_rows.extend(env.qpos().iter().map(|&v| v as f32));
            qvel_rows.extend(env.qvel().iter().map(|&v| v as f32));
            let st = env.step(&a)?;
            raw.observations.extend(obs.iter().map(|&v| v as f32));
            raw.actions.extend(a.iter().map(|&v| v as f32));
            raw.rewards.push(st.reward as f32);
            next_obs.extend(st.obs.iter().map(|&v| v as f32));
            raw.len += 1;
            let full = raw.len >= rows;
            raw.terminals.push(st.terminated);
            raw.timeouts.push(!st.terminated && (st.truncated || full));
            successes += st.terminated as usize;
            let done = st.done();
            obs = st.obs;
            if done || full {
                break;
            }
        }
    }
    raw.next_observations = Some(next_obs);
    let extras = Extras {
        qpos: Some(Columns {
            cols: 15,
            data: qpos_rows,
        }),
        qvel: Some(Columns {
            cols: 14,
            data: qvel_rows,
        }),
        metadata: vec![
            (
                "algorithm".into(),
                MetaValue::Str("dac scripted navigator (trot gait, BFS waypoints)".into()),
            ),
            ("maze".into(), MetaValue::Str(maze.name().into())),
            ("flavour".into(), MetaValue::Str(spec.flavour.name().into())),
            (
                "goal".into(),
                MetaValue::F32s(vec![goal[0] as f32, goal[1] as f32]),
            ),
            ("seed".into(), MetaValue::I64(seed as i64)),
        ],
    };
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let file = out.join(collection_name(maze));
    write_atomic_with(&file, |tmp| d4rl::write(tmp, &raw, &extras))?;
    Ok(AntMazeCollection {
        file,
        rows: raw.len,
        episodes,
        successes,
        goal,
    })
}

/// Parses `antmaze-MAZE` of `dac collect --env`.
pub fn parse_collect_maze(env: &str) -> Option<Maze> {
    env.strip_prefix("antmaze-").and_then(Maze::parse)
}
