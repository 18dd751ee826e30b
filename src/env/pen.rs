//! Adroit pen (docs/ALGORITHM.md section 12): a 24-actuator hand turns a
//! pen to a target orientation, in D4RL's rules (`pen-v0/v1`) and
//! gymnasium-robotics 1.4.2's `AdroitHandPen-v1`, which share the dynamics
//! (`adroit_pen.xml`, frame skip 5, dt 0.01).
//!
//! With `p` the pen body's position, `e` the fixed site `eps_ball`,
//! `o = (top - bottom) / L_pen` the pen's and `g = (top - bottom) / L_tar`
//! the target's orientation (sites at both ends; the lengths measured at
//! reset):
//!
//! ```text
//! observation = (qpos[0:24], p, qvel[24:30], o, g, p - e, o - g)     (45)
//! ctrl        = mid + clip(a, -1, 1) * half_range     (actuator_ctrlrange)
//! d = |p - e|,  c = o . g
//! reward      = -d + c + 10 [d < 0.075, c > 0.9] + 50 [d < 0.075, c > 0.95]
//!               - 5 [p_z < 0.075]
//! success     = d < 0.075 and c > 0.95
//! ```
//!
//! Positions are read as the last `mj_step` leaves them (no extra
//! `mj_forward`), as both implementations do. D4RL ends an episode when
//! the pen drops (`p_z < 0.075`) and cuts it at 100 steps;
//! gymnasium-robotics never terminates and cuts at 200.
//!
//! Reset: MuJoCo's default data, `qpos = qvel = 0`, and the target body's
//! orientation `euler2quat(U(-1, 1), U(-1, 1), 0)`. The target is part of
//! the model (its cylinder collides), so every environment owns a copy of
//! the model compiled once.

use anyhow::{Context, Result, bail};
use mujoco_rs::prelude::MjModel;

use super::mujoco::{SimState, load_model_file};
use super::{Env, EnvSnapshot, Step, Task, check_action};
use crate::task::manipulation::PenSpec;

/// The model file, inside the assets folder.
pub const PEN_XML: &str = "gymnasium_robotics/adroit_hand/adroit_pen.xml";

/// Height under which the pen counts as dropped.
const DROP_Z: f64 = 0.075;

/// The model's indices the task reads.
#[derive(Clone, Copy, Debug)]
struct PenIds {
    target: usize,
    object: usize,
    eps_ball: usize,
    obj_top: usize,
    obj_bottom: usize,
    tar_top: usize,
    tar_bottom: usize,
}

/// An Adroit pen environment.
#[derive(Debug)]
pub struct Pen {
    spec: PenSpec,
    sim: SimState<Box<MjModel>>,
    ids: PenIds,
    act_mid: Vec<f64>,
    act_half: Vec<f64>,
    pen_length: f64,
    tar_length: f64,
}

/// What the reward and the observation read of the current state.
struct Reading {
    pos: [f64; 3],
    orien: [f64; 3],
    target: [f64; 3],
    dist: f64,
    similarity: f64,
}

/// Euler angles (x, y, z) to a quaternion (w, x, y, z), as
/// gymnasium-robotics' and D4RL's `euler2quat`.
pub fn euler2quat(e: [f64; 3]) -> [f64; 4] {
    let (ai, aj, ak) = (e[2] / 2.0, -e[1] / 2.0, e[0] / 2.0);
    let (si, sj, sk) = (ai.sin(), aj.sin(), ak.sin());
    let (ci, cj, ck) = (ai.cos(), aj.cos(), ak.cos());
    let (cc, cs, sc, ss) = (ci * ck, ci * sk, si * ck, si * sk);
    [
        cj * cc + sj * ss,
        cj * cs - sj * sc,
        -(cj * ss + sj * cc),
        cj * sc - sj * cs,
    ]
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn norm(a: [f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

impl Pen {
    /// `n` environments of `spec`, each with its copy of the model.
    pub fn many(spec: PenSpec, n: usize) -> Result<Vec<Pen>> {
        if spec.max_episode_steps == 0 {
            bail!("pen: the time limit must be at least 1 step");
        }
        let model = load_model_file(PEN_XML)?;
        let (nq, nv, nu) = {
            let m = model.ffi();
            (m.nq as usize, m.nv as usize, m.nu as usize)
        };
        if (nq, nv, nu) != (30, 30, 24) {
            bail!(
                "{PEN_XML}: the model has nq {nq}, nv {nv}, nu {nu}; the pen task needs 30, 30, \
                 24: is it gymnasium-robotics 1.4.2's file?"
            );
        }
        let body = |name: &str| {
            model
                .body(name)
                .map(|b| b.id)
                .with_context(|| format!("{PEN_XML}: no body '{name}'"))
        };
        let site = |name: &str| {
            model
                .site(name)
                .map(|s| s.id)
                .with_context(|| format!("{PEN_XML}: no site '{name}'"))
        };
        let ids = PenIds {
            target: body("target")?,
            object: body("Object")?,
            eps_ball: site("eps_ball")?,
            obj_top: site("object_top")?,
            obj_bottom: site("object_bottom")?,
            tar_top: site("target_top")?,
            tar_bottom: site("target_bottom")?,
        };
        let range = model.actuator_ctrlrange();
        let act_mid: Vec<f64> = range.iter().map(|r| 0.5 * (r[0] + r[1])).collect();
        let act_half: Vec<f64> = range.iter().map(|r| 0.5 * (r[1] - r[0])).collect();
        (0..n)
            .map(|_| {
                let mut sim = SimState::new(Box::new(model.clone()), "pen")?;
                sim.data.forward();
                let mut env = Pen {
                    spec,
                    sim,
                    ids,
                    act_mid: act_mid.clone(),
                    act_half: act_half.clone(),
                    pen_length: 1.0,
                    tar_length: 1.0,
                };
                env.measure_lengths();
                Ok(env)
            })
            .collect()
    }

    /// The task definition this environment follows.
    pub fn spec(&self) -> &PenSpec {
        &self.spec
    }

    /// The model (this environment's copy).
    pub fn model(&self) -> &MjModel {
        self.sim.data.model()
    }

    /// The target's orientation (the `target` body's quaternion, w x y z).
    pub fn target_quat(&self) -> [f64; 4] {
        self.model().body_quat()[self.ids.target]
    }

    /// Sets the target's orientation (as gymnasium-robotics'
    /// `set_env_state` does with `desired_orien`); the positions are
    /// recomputed (`mj_forward`).
    pub fn set_target_quat(&mut self, q: [f64; 4]) -> Result<()> {
        if q.iter().any(|x| !x.is_finite()) || q.iter().all(|&x| x == 0.0) {
            bail!("pen: the target quaternion {q:?} is not a rotation");
        }
        // SAFETY: only the target body's orientation changes; MuJoCo
        // reads it in the next kinematics pass, and no other reference to
        // this environment's own model exists.
        unsafe { self.sim.data.model_mut() }.body_quat_mut()[self.ids.target] = q;
        self.sim.data.forward();
        Ok(())
    }

    /// `L_pen` and `L_tar`, measured from the sites as both
    /// implementations do at reset.
    fn measure_lengths(&mut self) {
        let s = self.sim.data.site_xpos();
        self.pen_length = norm(sub(s[self.ids.obj_top], s[self.ids.obj_bottom]));
        self.tar_length = norm(sub(s[self.ids.tar_top], s[self.ids.tar_bottom]));
    }

    fn read(&self) -> Reading {
        let d = &self.sim.data;
        let s = d.site_xpos();
        let pos = d.xpos()[self.ids.object];
        let o = sub(s[self.ids.obj_top], s[self.ids.obj_bottom]);
        let g = sub(s[self.ids.tar_top], s[self.ids.tar_bottom]);
        let orien = o.map(|x| x / self.pen_length);
        let target = g.map(|x| x / self.tar_length);
        let dist = norm(sub(pos, s[self.ids.eps_ball]));
        let similarity = orien[0] * target[0] + orien[1] * target[1] + orien[2] * target[2];
        Reading {
            pos,
            orien,
            target,
            dist,
            similarity,
        }
    }

    /// The 45-d observation of a reading of the current state.
    fn observation_of(&self, r: &Reading) -> Vec<f64> {
        let d = &self.sim.data;
        let eps = d.site_xpos()[self.ids.eps_ball];
        let mut obs = Vec::with_capacity(45);
        obs.extend_from_slice(&d.qpos()[..24]);
        obs.extend_from_slice(&r.pos);
        obs.extend_from_slice(&d.qvel()[24..]);
        obs.extend_from_slice(&r.orien);
        obs.extend_from_slice(&r.target);
        obs.extend_from_slice(&sub(r.pos, eps));
        obs.extend_from_slice(&sub(r.orien, r.target));
        obs
    }

    /// Whether the pen is within 0.075 of the point with orientation
    /// similarity above 0.95 in the current state.
    pub fn goal_achieved(&self) -> bool {
        let r = self.read();
        r.dist < 0.075 && r.similarity > 0.95
    }
}

impl Env for Pen {
    fn task(&self) -> Task {
        Task::Pen
    }
    fn obs_dim(&self) -> usize {
        45
    }
    fn act_dim(&self) -> usize {
        24
    }
    fn max_episode_steps(&self) -> usize {
        self.spec.max_episode_steps
    }
    fn elapsed_steps(&self) -> usize {
        self.sim.steps
    }

    fn reset(&mut self, seed: u64) -> Vec<f64> {
        self.sim.begin_reset(seed);
        let roll = self.sim.rng.uniform(-1.0, 1.0);
        let pitch = self.sim.rng.uniform(-1.0, 1.0);
        let q = euler2quat([roll, pitch, 0.0]);
        // SAFETY: as in set_target_quat.
        unsafe { self.sim.data.model_mut() }.body_quat_mut()[self.ids.target] = q;
        self.sim.start(&[0.0; 30], &[0.0; 30]);
        self.measure_lengths();
        self.observation()
    }

    fn step(&mut self, action: &[f64]) -> Result<Step> {
        check_action(Task::Pen, action, 24)?;
        if !self.sim.running {
            bail!("pen: step without a running episode (call reset first)");
        }
        for (i, c) in self.sim.data.ctrl_mut().iter_mut().enumerate() {
            *c = self.act_mid[i] + action[i].clamp(-1.0, 1.0) * self.act_half[i];
        }
        for _ in 0..5 {
            self.sim.data.step();
        }
        let r = self.read();
        let mut reward = -r.dist + r.similarity;
        if r.dist < 0.075 && r.similarity > 0.9 {
            reward += 10.0;
        }
        if r.dist < 0.075 && r.similarity > 0.95 {
            reward += 50.0;
        }
        let dropped = r.pos[2] < DROP_Z;
        if dropped {
            reward -= 5.0;
        }
        let terminated = dropped && self.spec.terminates_on_drop();
        self.sim.steps += 1;
        let truncated = !terminated && self.sim.steps >= self.spec.max_episode_steps;
        self.sim.running = !(terminated || truncated);
        Ok(Step {
            obs: self.observation_of(&r),
            reward,
            terminated,
            truncated,
            success: r.dist < 0.075 && r.similarity > 0.95,
        })
    }

    fn observation(&self) -> Vec<f64> {
        self.observation_of(&self.read())
    }

    fn qpos(&self) -> &[f64] {
        self.sim.data.qpos()
    }
    fn qvel(&self) -> &[f64] {
        self.sim.data.qvel()
    }

    fn set_state(&mut self, qpos: &[f64], qvel: &[f64]) -> Result<Vec<f64>> {
        self.sim.set_state(Task::Pen, qpos, qvel)?;
        Ok(self.observation())
    }

    /// The target quaternion and the two lengths are the task's own state.
    fn snapshot(&self) -> EnvSnapshot {
        let mut extra = self.target_quat().to_vec();
        extra.extend([self.pen_length, self.tar_length]);
        self.sim.snapshot(extra)
    }

    fn draw<'c>(&mut self, canvas: &'c mut super::render::Canvas) -> Result<&'c [u8]> {
        canvas.draw(&mut self.sim.data, &super::render::View::pen(), &[])
    }

    fn restore(&mut self, snap: &EnvSnapshot) -> Result<()> {
        let [w, x, y, z, pen, tar] = snap.extra[..] else {
            bail!(
                "pen: the snapshot has {} task values, a pen snapshot has 6 (target quaternion, \
                 two lengths)",
                snap.extra.len()
            );
        };
        self.set_target_quat([w, x, y, z])?;
        self.sim.restore(Task::Pen, snap)?;
        self.pen_length = pen;
        self.tar_length = tar;
        Ok(())
    }
}
