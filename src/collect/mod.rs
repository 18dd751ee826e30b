//! `dac collect`: D4RL-style datasets made with an online SAC on our own
//! MuJoCo tasks.
//!
//! The recipe of D4RL's locomotion data:
//!
//! 1. Train SAC for `--train-steps` environment steps: the first
//!    `--warmup` (10,000) steps take uniform random actions in [-1, 1]^A,
//!    later ones a stochastic action of the current policy; from step
//!    `--warmup` on, each step is followed by one SAC update on a batch
//!    drawn uniformly from every step so far (see [`super::agent`]).
//! 2. Every `--snapshot-every` steps (and at the end) the policy is kept as
//!    a snapshot, with the mean undiscounted return of `--eval-episodes`
//!    deterministic episodes (action `tanh(mu)`, the same episode seeds for
//!    every snapshot) and its D4RL normalised score.
//! 3. **expert** = the snapshot with the highest evaluation return;
//!    **medium** = among the snapshots of a trained policy (taken after the
//!    warm-up; all snapshots if there is none) up to the expert's, the one
//!    whose return is closest to a third of the expert's (the earliest on
//!    ties). Snapshots during the warm-up hold the untrained initial policy,
//!    which can score near a third of a weak expert but is no medium policy.
//! 4. Files, each in the D4RL layout with `infos/qpos`, `infos/qvel` and
//!    `metadata/*`:
//!    - `ENV-medium.hdf5`: `--rows` steps of the medium snapshot, stochastic
//!      actions;
//!    - `ENV-medium-replay.hdf5`: the replay buffer (every training step)
//!      up to the medium snapshot's step;
//!    - `ENV-expert.hdf5`: `--rows` steps of the expert snapshot;
//!    - `ENV-medium-expert.hdf5`: medium's rows followed by expert's.
//!
//!    Episodes end on a terminal state or at the 1000-step limit
//!    (`timeouts`); a file's last row is also marked as a timeout when its
//!    episode is cut there (the row budget or the snapshot step), since the
//!    state after it is not in the file. `metadata/algorithm` is `SAC`,
//!    `metadata/iteration` the snapshot's step, and the policy's weights are
//!    under `metadata/policy/` as D4RL stores them: `fc0`, `fc1`, ...,
//!    `last_fc` (the mean head) and `last_fc_log_std`, each with `weight`
//!    (out x in) and `bias`.
//! 5. `collect.json`: the settings, every snapshot's returns and score, the
//!    two chosen snapshots, and each file's `dac dataset info` summary.
//!
//! Resuming. The whole run state (SAC networks, targets, Adam moments,
//! temperature, the replay buffer, the snapshots, the generators and the
//! counters) is written atomically to `DIR/checkpoint.safetensors` (tensors
//! and buffer as safetensors, the rest as JSON in its metadata) at the end
//! of the first episode after every `--checkpoint-every` steps, and when
//! training ends. Checkpoints sit at episode boundaries, so no simulator
//! state needs saving, and a resumed run (`--resume`) repeats exactly what
//! an uninterrupted run does; a killed run loses the steps since its last
//! checkpoint.
//!
//! Determinism: every random draw comes from generators seeded by
//! `--seed`; the two critics' gradients, the evaluation episodes and the
//! two rollouts run in parallel but each on its own data, so the output is
//! the same for any `--threads`.

pub mod antmaze;
mod checkpoint;
mod datasets;
mod rollout;
pub mod scripted;
mod settings;
mod snapshots;
mod training;

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::codec::{
    TensorReader, TensorWriter, Visit, check_format, read_metadata, visit_adam, visit_indexed,
};
use crate::progress;
use anyhow::{Context, Result, bail};

use crate::atomic::{write_atomic, write_atomic_with};
use crate::data::summary::{DatasetSummary, summarize};
use crate::data::{MetaValue, d4rl};
use crate::env::{make_env, make_envs};
use crate::sac::agent::{Sac, SacConfig, SacStats};
use crate::sac::nets::GaussianPolicy;
use crate::sac::replay::Replay;
use crate::task::Task;
use crate::tensor::{Rng, Tensor};

use checkpoint::{
    ACT_SALT, BATCH_SALT, EVAL_SALT, LoopState, ROLLOUT_SALT, RunState, checkpoint_bytes,
    episode_seed, load_checkpoint,
};
pub use checkpoint::{CHECKPOINT_FILE, REPORT_FILE};
use datasets::write_datasets;
pub use datasets::{CollectReport, DatasetEntry};
use rollout::sample_action;
pub use rollout::{policy_metadata, rollout};
pub use settings::{CollectArgs, CollectSettings};
pub use snapshots::{Chosen, Snapshot, choose, eval_seeds, evaluate};
use training::train;

/// The output directory `args` name.
pub fn out_dir(args: &CollectArgs) -> Result<PathBuf> {
    Ok(match &args.out {
        Some(d) => d.clone(),
        None => {
            let env = parse_sac_env(&args.env)?;
            PathBuf::from(format!("runs/collect-{env}-s{}", args.seed.unwrap_or(0)))
        }
    })
}

/// The task of a SAC collection: hopper, walker2d or halfcheetah.
pub fn parse_sac_env(name: &str) -> Result<Task> {
    match Task::parse(name) {
        Some(t @ (Task::Hopper | Task::Walker2d | Task::Halfcheetah)) => Ok(t),
        Some(Task::Antmaze) => bail!(
            "--env antmaze: name the maze, as in --env antmaze-umaze, antmaze-medium or antmaze-large \
             (the scripted navigator)"
        ),
        _ => bail!(
            "unknown --env '{name}' (choose hopper, walker2d, halfcheetah, antmaze-umaze, \
             antmaze-medium, antmaze-large, pen or kitchen)"
        ),
    }
}

/// What a call of [`collect`] ended with.
#[derive(Debug)]
pub enum Outcome {
    /// All files and `collect.json` written.
    Done(Box<CollectReport>),
    /// Stopped by `--halt-at` after a checkpoint.
    Halted(u64),
}

/// `dac collect` (module docs).
pub fn collect(args: &CollectArgs, progress: bool) -> Result<Outcome> {
    let out = out_dir(args)?;
    let ckpt = out.join(CHECKPOINT_FILE);
    // New settings are checked before anything is written; then one writer
    // per folder.
    let fresh = if args.resume {
        None
    } else {
        Some(CollectSettings::from_args(args)?)
    };
    let _lock = crate::runlock::acquire(&out, "dac collect")?;
    let mut run = if args.resume {
        if !ckpt.exists() {
            bail!(
                "{}: no checkpoint to resume ({} is missing)",
                out.display(),
                ckpt.display()
            );
        }
        let mut run = load_checkpoint(&ckpt)?;
        run.settings.resume_with(args, run.state.step)?;
        println!("resuming {} from step {}", out.display(), run.state.step);
        run
    } else {
        let settings = fresh.expect("checked above");
        if ckpt.exists() || out.join(REPORT_FILE).exists() {
            bail!(
                "{} already holds a collect run: pass --resume to continue it, or choose another --out",
                out.display()
            );
        }
        std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
        let env = make_env(settings.env)?;
        let seed = settings.seed;
        RunState {
            sac: Sac::new(settings.sac.clone(), seed),
            replay: Replay::new(
                env.obs_dim(),
                env.act_dim(),
                env.qpos().len(),
                env.qvel().len(),
            ),
            policies: Vec::new(),
            state: LoopState {
                step: 0,
                episodes: 0,
                last_checkpoint: 0,
                act_rng: Rng::new(seed ^ ACT_SALT),
                batch_rng: Rng::new(seed ^ BATCH_SALT),
                snapshots: Vec::new(),
                wall_s: 0.0,
                events_file: None,
                events_len: 0,
            },
            settings,
        }
    };
    let pool = args.threads.pool()?;
    pool.install(|| -> Result<Outcome> {
        if let Some(h) = train(&mut run, &out, args.halt_at, progress, !args.no_tensorboard)? {
            return Ok(Outcome::Halted(h));
        }
        write_datasets(&run, &out).map(|r| Outcome::Done(Box::new(r)))
    })
}

/// Refuses the SAC-only flags for a scripted collection (`what`), which
/// takes `--rows`, `--seed` and `--out` only.
/// Steps `env` with `a` from the observation `obs` and records the
/// transition in `rec`, with the simulator state before the step: the
/// scripted collectors' (antmaze navigator, pen, kitchen) one recording
/// step. A terminal row is no timeout (gym-v1's last kitchen step can be
/// both).
fn step_recorded(
    env: &mut dyn crate::env::Env,
    rec: &mut Replay,
    obs: &[f64],
    a: &[f64],
) -> Result<crate::env::Step> {
    let (qpos, qvel) = (env.qpos().to_vec(), env.qvel().to_vec());
    let st = env.step(a)?;
    rec.push(&crate::sac::replay::Transition {
        obs,
        act: a,
        rew: st.reward,
        next_obs: &st.obs,
        terminated: st.terminated,
        truncated: st.truncated && !st.terminated,
        qpos: &qpos,
        qvel: &qvel,
    });
    Ok(st)
}

fn refuse_sac_flags(args: &CollectArgs, what: &str) -> Result<()> {
    let sac_only = [
        ("--train-steps", args.train_steps.is_some()),
        ("--resume", args.resume),
        ("--warmup", args.warmup.is_some()),
        ("--snapshot-every", args.snapshot_every.is_some()),
        ("--checkpoint-every", args.checkpoint_every.is_some()),
        ("--eval-episodes", args.eval_episodes.is_some()),
        ("--hidden", args.hidden.is_some()),
    ];
    if let Some((flag, _)) = sac_only.iter().find(|(_, given)| *given) {
        bail!(
            "{flag} is for SAC collection; `dac collect --env {}` ({what}) takes --rows, --seed and --out",
            args.env
        );
    }
    Ok(())
}

/// The output folder of a scripted collection.
fn scripted_out(args: &CollectArgs) -> PathBuf {
    args.out.clone().unwrap_or_else(|| {
        PathBuf::from(format!(
            "runs/collect-{}-s{}",
            args.env,
            args.seed.unwrap_or(0)
        ))
    })
}

/// `dac collect --env antmaze-MAZE`: the scripted navigator's file
/// ([`crate::env::navigator`]); only `--rows` (default 100,000), `--seed`
/// and `--out` apply.
fn run_antmaze(args: &CollectArgs, maze: crate::task::Maze) -> Result<()> {
    refuse_sac_flags(args, "the scripted navigator")?;
    if args.flavour.is_some() {
        bail!("--flavour is for --env pen and kitchen");
    }
    let seed = args.seed.unwrap_or(0);
    let rows = args.rows.unwrap_or(100_000);
    crate::runlock::refuse_other_run(&scripted_out(args), "dac collect")?;
    let t = Instant::now();
    let c = antmaze::collect_antmaze(maze, rows, seed, &scripted_out(args))?;
    println!(
        "wrote {} ({} rows, {} episodes, {} reached the goal ({:.3}, {:.3})) in {:.1} s",
        c.file.display(),
        c.rows,
        c.episodes,
        c.successes,
        c.goal[0],
        c.goal[1],
        t.elapsed().as_secs_f64()
    );
    Ok(())
}

/// `dac collect --env pen|kitchen`: the noisy scripted policy's file
/// ([`scripted`]); only `--rows` (default 10,000), `--seed` and `--out`.
fn run_scripted(args: &CollectArgs, task: Task) -> Result<()> {
    refuse_sac_flags(args, "a scripted policy")?;
    let rows = args.rows.unwrap_or(10_000);
    let flavour = match args.flavour.as_deref() {
        Some(f) => crate::task::manipulation::ManipFlavour::parse(f)
            .with_context(|| format!("unknown --flavour '{f}' (choose d4rl or gym-v1)"))?,
        None => Default::default(),
    };
    crate::runlock::refuse_other_run(&scripted_out(args), "dac collect")?;
    let t = Instant::now();
    let c = scripted::collect_scripted(
        task,
        flavour,
        rows,
        args.seed.unwrap_or(0),
        &scripted_out(args),
    )?;
    println!(
        "wrote {} ({} rows, {} episodes, {} terminal, {} success rows) in {:.1} s",
        c.file.display(),
        c.rows,
        c.episodes,
        c.terminals,
        c.successes,
        t.elapsed().as_secs_f64()
    );
    Ok(())
}

/// `dac collect` from the command line, with a progress bar.
pub fn run(args: &CollectArgs) -> Result<()> {
    if let Some(maze) = antmaze::parse_collect_maze(&args.env) {
        return run_antmaze(args, maze);
    }
    if let Some(t @ (Task::Pen | Task::Kitchen)) = Task::parse(&args.env) {
        return run_scripted(args, t);
    }
    match collect(args, true)? {
        Outcome::Done(_) => Ok(()),
        Outcome::Halted(step) => {
            println!("halted after the checkpoint at step {step} (--halt-at)");
            Ok(())
        }
    }
}
