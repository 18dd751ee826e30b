//! `dac collect --env pen|kitchen [--flavour d4rl|gym-v1]`: a small
//! D4RL-layout file of a noisy scripted policy in a flavour of the task
//! (docs/ALGORITHM.md section 12; the kitchen with the complete/partial
//! tasks), for tests and for users without D4RL's files.
//!
//! The policy is an Ornstein-Uhlenbeck process per action entry,
//!
//! ```text
//! x <- x - theta x + sigma N(0, 1),   a = clip(x, -1, 1)
//! ```
//!
//! with `theta = 0.15`, `sigma = 0.2` (stationary std about 0.38), reset to
//! 0 at each episode: smooth motions of the hand or the arm around their
//! rest positions. Episodes end as the flavour's do: the pen when it drops
//! (D4RL, terminal) or at its time limit (timeout), the kitchen at 280
//! steps (timeout) or when every task is done (terminal). An episode cut by the row budget
//! ends in a timeout. `infos/qpos` and `infos/qvel` hold the simulator
//! states.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

use crate::atomic::write_atomic_with;
use crate::data::d4rl::{self, MetaValue};
use crate::env::make_sim_envs;
use crate::sac::replay::Replay;
use crate::task::manipulation::{KITCHEN_COMPLETE_TASKS, KitchenSpec, ManipFlavour, PenSpec};
use crate::task::{SimSpec, Task};
use crate::tensor::Rng;

/// Mean reversion of the action process.
const THETA: f64 = 0.15;
/// Noise of the action process.
const SIGMA: f64 = 0.2;

/// What a collection made.
#[derive(Clone, Debug, PartialEq)]
pub struct ScriptedCollection {
    /// The file written.
    pub file: PathBuf,
    /// Rows.
    pub rows: usize,
    /// Episodes (the last may be cut by the row budget).
    pub episodes: usize,
    /// Episodes that ended in a terminal state (a drop, every task done).
    pub terminals: usize,
    /// Rows with a success (the pen at the target; a kitchen step that
    /// completed a task).
    pub successes: usize,
}

/// The collected file's name: `pen-scripted-v1.hdf5`,
/// `kitchen-scripted-v0.hdf5` (the task and D4RL's flavour from the name;
/// no preset), and `pen-scripted-gym-v1.hdf5`,
/// `kitchen-scripted-gym-v1.hdf5` for the gym flavour (trained with
/// `--flavour gym-v1`).
pub fn scripted_name(task: Task, flavour: ManipFlavour) -> &'static str {
    match (task, flavour) {
        (Task::Pen, ManipFlavour::D4rl) => "pen-scripted-v1.hdf5",
        (Task::Pen, ManipFlavour::GymV1) => "pen-scripted-gym-v1.hdf5",
        (_, ManipFlavour::D4rl) => "kitchen-scripted-v0.hdf5",
        (_, ManipFlavour::GymV1) => "kitchen-scripted-gym-v1.hdf5",
    }
}

/// `rows` steps of the scripted policy (module docs) in `task`'s
/// `flavour`, written to `out/<scripted_name>` atomically.
pub fn collect_scripted(
    task: Task,
    flavour: ManipFlavour,
    rows: usize,
    seed: u64,
    out: &Path,
) -> Result<ScriptedCollection> {
    if !matches!(task, Task::Pen | Task::Kitchen) {
        bail!("the scripted collection is for pen and kitchen, not {task}");
    }
    if rows == 0 {
        bail!("--rows must be at least 1");
    }
    let sim = match task {
        Task::Pen => SimSpec::Pen(PenSpec::new(flavour)),
        _ => SimSpec::Kitchen(KitchenSpec::new(flavour, &KITCHEN_COMPLETE_TASKS)),
    };
    let mut env = make_sim_envs(&sim, 1, 0)?.remove(0);
    let ad = env.act_dim();
    let mut rng = Rng::new(seed ^ 0x5c41_97ed);
    let mut rec = Replay::new(env.obs_dim(), ad, env.qpos().len(), env.qvel().len());
    let (mut episodes, mut terminals, mut successes) = (0, 0, 0);
    while rec.len < rows {
        let mut obs = env.reset(rng.next_u64());
        let mut x = vec![0.0; ad];
        episodes += 1;
        while rec.len < rows {
            for v in &mut x {
                *v += -THETA * *v + SIGMA * rng.normal();
            }
            let a: Vec<f64> = x.iter().map(|v| v.clamp(-1.0, 1.0)).collect();
            let st = super::step_recorded(&mut *env, &mut rec, &obs, &a)?;
            terminals += st.terminated as usize;
            successes += match task {
                Task::Kitchen => (st.reward > 0.0) as usize,
                _ => st.success as usize,
            };
            if st.done() {
                break;
            }
            obs = st.obs;
        }
    }
    // The row budget's cut: the last row a timeout unless terminal.
    let (raw, mut extras) = rec.to_d4rl(rec.len);
    extras.metadata = vec![
        (
            "algorithm".into(),
            MetaValue::Str(format!(
                "dac scripted policy (Ornstein-Uhlenbeck actions, theta {THETA}, sigma {SIGMA})"
            )),
        ),
        ("flavour".into(), MetaValue::Str(flavour.name().into())),
        ("seed".into(), MetaValue::I64(seed as i64)),
    ];
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let file = out.join(scripted_name(task, flavour));
    write_atomic_with(&file, |tmp| d4rl::write(tmp, &raw, &extras))?;
    Ok(ScriptedCollection {
        file,
        rows: raw.len,
        episodes,
        terminals,
        successes,
    })
}
