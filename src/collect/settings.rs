//! `dac collect`'s arguments and the settings a run keeps.

use super::{PathBuf, SacConfig, Task, parse_sac_env};
use anyhow::{Result, bail};
use serde::{Deserialize, Serialize};

/// Arguments of `dac collect`.
#[derive(Clone, Debug, clap::Args)]
pub struct CollectArgs {
    /// The task: hopper, walker2d or halfcheetah (SAC), or antmaze-umaze,
    /// antmaze-medium, antmaze-large (the scripted navigator), or pen,
    /// kitchen (a noisy scripted policy).
    #[arg(long)]
    pub env: String,
    /// The rules of a pen or kitchen collection: d4rl or gym-v1 [default: d4rl].
    #[arg(long)]
    pub flavour: Option<String>,
    /// SAC environment steps [default: 1000000].
    #[arg(long)]
    pub train_steps: Option<u64>,
    /// Rows of the medium and expert files [default: 1000000]; of the
    /// antmaze file [default: 100000]; of the pen or kitchen file
    /// [default: 10000].
    #[arg(long)]
    pub rows: Option<usize>,
    /// Random seed [default: 0].
    #[arg(long)]
    pub seed: Option<u64>,
    /// Output directory [default: runs/collect-<env>-s<seed>].
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[command(flatten)]
    pub threads: crate::runtime::ThreadArgs,
    /// Continue the run in --out from its checkpoint.
    #[arg(long)]
    pub resume: bool,
    /// Write no TensorBoard event file of the SAC training.
    #[arg(long)]
    pub no_tensorboard: bool,
    /// Uniform-random steps before SAC starts [default: 10000].
    #[arg(long)]
    pub warmup: Option<u64>,
    /// Take a snapshot every K steps [default: 5000].
    #[arg(long)]
    pub snapshot_every: Option<u64>,
    /// Checkpoint at the first episode end after every K steps [default: 10000].
    #[arg(long)]
    pub checkpoint_every: Option<u64>,
    /// Deterministic evaluation episodes per snapshot [default: 5].
    #[arg(long)]
    pub eval_episodes: Option<usize>,
    /// Hidden width of the SAC networks [default: 256].
    #[arg(long)]
    pub hidden: Option<usize>,
    /// Stop after the first checkpoint at or after this step, as if killed (for tests).
    #[arg(long, hide = true)]
    pub halt_at: Option<u64>,
}

/// The settings of a collection run (stored in the checkpoint and in
/// `collect.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CollectSettings {
    /// The task.
    pub env: Task,
    /// SAC environment steps.
    pub train_steps: u64,
    /// Rows of the medium and expert files.
    pub rows: usize,
    /// Seed.
    pub seed: u64,
    /// Uniform-random steps first.
    pub warmup: u64,
    /// Steps between snapshots.
    pub snapshot_every: u64,
    /// Steps between checkpoints (taken at the next episode end).
    pub checkpoint_every: u64,
    /// Evaluation episodes per snapshot.
    pub eval_episodes: usize,
    /// SAC's settings.
    pub sac: SacConfig,
}

impl CollectSettings {
    /// The settings `args` ask for (defaults filled in), checked.
    pub fn from_args(args: &CollectArgs) -> Result<CollectSettings> {
        let env = parse_sac_env(&args.env)?;
        if args.flavour.is_some() {
            bail!("--flavour is for --env pen and kitchen");
        }
        let mut sac = SacConfig::new(env.obs_dim(), env.act_dim());
        if let Some(h) = args.hidden {
            sac.hidden = h;
        }
        let s = CollectSettings {
            env,
            train_steps: args.train_steps.unwrap_or(1_000_000),
            rows: args.rows.unwrap_or(1_000_000),
            seed: args.seed.unwrap_or(0),
            warmup: args.warmup.unwrap_or(10_000),
            snapshot_every: args.snapshot_every.unwrap_or(5_000),
            checkpoint_every: args.checkpoint_every.unwrap_or(10_000),
            eval_episodes: args.eval_episodes.unwrap_or(5),
            sac,
        };
        for (name, v) in [
            ("--train-steps", s.train_steps),
            ("--rows", s.rows as u64),
            ("--snapshot-every", s.snapshot_every),
            ("--checkpoint-every", s.checkpoint_every),
            ("--eval-episodes", s.eval_episodes as u64),
            ("--hidden", s.sac.hidden as u64),
        ] {
            if v == 0 {
                bail!("{name} must be at least 1");
            }
        }
        if s.warmup < 1 {
            bail!("--warmup must be at least 1 (the first update needs a stored step)");
        }
        if s.warmup >= s.train_steps {
            bail!(
                "--warmup ({}) must be below --train-steps ({}): SAC would never update",
                s.warmup,
                s.train_steps
            );
        }
        // The replay buffer holds every training step and each file `rows`
        // (observations, next observations, actions, states, flags; f32).
        let task = s.env;
        let per_row = 4.0 * (2 * task.obs_dim() + task.act_dim() + 2 * task.obs_dim() + 4) as f64;
        crate::runtime::check_fits(
            "the replay buffer and the datasets of these --train-steps and --rows",
            per_row * (s.train_steps as f64 + 2.0 * s.rows as f64),
        )?;
        let h = s.sac.hidden as f64;
        crate::runtime::check_fits(
            &format!("--hidden {}", s.sac.hidden),
            4.0 * 4.0 * 3.0 * h * h,
        )?;
        Ok(s)
    }

    /// Checks that flags given with `--resume` agree with the run's
    /// settings, and applies the two that may change: `--train-steps` (to
    /// shorten or extend an unfinished run, not below the steps done) and
    /// `--rows`. Neither changes anything before the end of training, so
    /// the result is that of a fresh run with the new values.
    pub(super) fn resume_with(&mut self, args: &CollectArgs, steps_done: u64) -> Result<()> {
        let given = CollectSettings::from_args(args)?;
        if let Some(n) = args.train_steps
            && n != self.train_steps
        {
            if steps_done >= self.train_steps {
                bail!(
                    "--resume: the run finished its {} steps; --train-steps cannot change now",
                    self.train_steps
                );
            }
            if n < steps_done {
                bail!("--resume: --train-steps {n} is below the {steps_done} steps already done");
            }
            self.train_steps = n;
        }
        if let Some(r) = args.rows {
            self.rows = r;
        }
        let mut diffs = Vec::new();
        let mut cmp = |name: &str, set: bool, same: bool| {
            if set && !same {
                diffs.push(name.to_string());
            }
        };
        cmp("--env", true, given.env == self.env);
        cmp("--seed", args.seed.is_some(), given.seed == self.seed);
        cmp(
            "--warmup",
            args.warmup.is_some(),
            given.warmup == self.warmup,
        );
        cmp(
            "--snapshot-every",
            args.snapshot_every.is_some(),
            given.snapshot_every == self.snapshot_every,
        );
        cmp(
            "--checkpoint-every",
            args.checkpoint_every.is_some(),
            given.checkpoint_every == self.checkpoint_every,
        );
        cmp(
            "--eval-episodes",
            args.eval_episodes.is_some(),
            given.eval_episodes == self.eval_episodes,
        );
        cmp(
            "--hidden",
            args.hidden.is_some(),
            given.sac.hidden == self.sac.hidden,
        );
        if !diffs.is_empty() {
            bail!(
                "--resume: {} differ from the run's settings (leave them out to continue it)",
                diffs.join(", ")
            );
        }
        Ok(())
    }
}
