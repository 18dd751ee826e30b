//! A scripted AntMaze navigator (docs/ALGORITHM.md section 10), which
//! `dac collect --env antmaze-MAZE` records ([`crate::collect::antmaze`]).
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

use std::collections::VecDeque;

use anyhow::{Result, bail};

use super::antmaze::AntMaze;
use crate::task::{AntMazeSpec, Maze};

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
