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

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::codec::{
    TensorReader, TensorWriter, Visit, check_format, read_metadata, visit_adam, visit_indexed,
};
use anyhow::{Context, Result, bail};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::agent::{Sac, SacConfig, SacStats};
use super::nets::Policy;
use super::replay::{Replay, Transition};
use crate::cli::{thread_pool, write_atomic};
use crate::data::cli::{Summary, summarize};
use crate::data::{MetaValue, d4rl};
use crate::env::{Task, make_env, make_envs};
use crate::tensor::{Rng, Tensor};

/// Arguments of `dac collect`.
#[derive(Clone, Debug, clap::Args)]
pub struct CollectArgs {
    /// The task: hopper, walker2d or halfcheetah.
    #[arg(long)]
    pub env: String,
    /// SAC environment steps [default: 1000000].
    #[arg(long)]
    pub train_steps: Option<u64>,
    /// Rows of the medium and expert files [default: 1000000].
    #[arg(long)]
    pub rows: Option<usize>,
    /// Random seed [default: 0].
    #[arg(long)]
    pub seed: Option<u64>,
    /// Output directory [default: runs/collect-<env>-s<seed>].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Continue the run in --out from its checkpoint.
    #[arg(long)]
    pub resume: bool,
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
        let env = crate::train::run::parse_env(&args.env)?;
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
        Ok(s)
    }

    /// Checks that flags given with `--resume` agree with the run's
    /// settings, and applies the two that may change: `--train-steps` (to
    /// shorten or extend an unfinished run, not below the steps done) and
    /// `--rows`. Neither changes anything before the end of training, so
    /// the result is that of a fresh run with the new values.
    fn resume_with(&mut self, args: &CollectArgs, steps_done: u64) -> Result<()> {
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

/// One snapshot of the policy.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Snapshot {
    /// Environment steps done when it was taken.
    pub step: u64,
    /// Undiscounted return of each deterministic evaluation episode.
    pub returns: Vec<f64>,
    /// Their mean.
    pub mean_return: f64,
    /// D4RL normalised score of the mean return.
    pub normalized_score: f64,
}

/// Everything of a run besides its tensors.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct LoopState {
    /// Environment steps done.
    step: u64,
    /// Episodes started.
    episodes: u64,
    /// Step of the last checkpoint.
    last_checkpoint: u64,
    /// Generator of exploration actions.
    act_rng: Rng,
    /// Generator of batch indices.
    batch_rng: Rng,
    /// The snapshots so far.
    snapshots: Vec<Snapshot>,
    /// Training wall-clock seconds so far.
    wall_s: f64,
}

/// The whole run state.
struct RunState {
    settings: CollectSettings,
    sac: Sac<f32>,
    replay: Replay,
    policies: Vec<Policy<f32>>,
    state: LoopState,
}

/// The checkpoint's JSON part.
#[derive(Serialize, Deserialize)]
struct Hollow {
    format: u32,
    settings: CollectSettings,
    sac: Sac<f32>,
    replay: Replay,
    policies: Vec<Policy<f32>>,
    state: LoopState,
}

const CHECKPOINT_FORMAT: u32 = 1;
/// The checkpoint file inside the output directory.
pub const CHECKPOINT_FILE: &str = "checkpoint.safetensors";
/// The report inside the output directory.
pub const REPORT_FILE: &str = "collect.json";

const EPISODE_SALT: u64 = 0xc011_ec7e_e915_0de5;
const EVAL_SALT: u64 = 0xe7a1_c011_ec75;
const ACT_SALT: u64 = 0xac75_0000_1234;
const BATCH_SALT: u64 = 0xba7c_4000_5678;
const ROLLOUT_SALT: u64 = 0x5011_0a7a_9abc;

fn episode_seed(seed: u64, episode: u64) -> u64 {
    Rng::new(seed ^ EPISODE_SALT ^ episode.rotate_left(29)).next_u64()
}

/// The evaluation episode seeds of a run (the same for every snapshot).
pub fn eval_seeds(seed: u64, n: usize) -> Vec<u64> {
    let mut rng = Rng::new(seed ^ EVAL_SALT);
    (0..n).map(|_| rng.next_u64()).collect()
}

fn visit_tensors(sac: &mut Sac<f32>, policies: &mut [Policy<f32>], f: &mut Visit<'_>) {
    visit_indexed("policy", &mut sac.policy, f);
    for k in 0..sac.critics.len() {
        visit_indexed(&format!("critic{k}"), &mut sac.critics[k], f);
        visit_indexed(&format!("target{k}"), &mut sac.targets[k], f);
    }
    visit_adam("policy_opt", &mut sac.policy_opt, f);
    for (k, st) in sac.critic_opt.iter_mut().enumerate() {
        visit_adam(&format!("critic{k}_opt"), st, f);
    }
    for (s, p) in policies.iter_mut().enumerate() {
        visit_indexed(&format!("snapshot{s}"), p, f);
    }
}

/// Serialises the run state: the tensors and the buffer as safetensors, the
/// rest as JSON under the metadata key `state`.
fn checkpoint_bytes(run: &RunState) -> Result<Vec<u8>> {
    let mut sac = run.sac.clone();
    let mut policies = run.policies.clone();
    let mut w = TensorWriter::new();
    visit_tensors(&mut sac, &mut policies, &mut w.take());
    let r = &run.replay;
    for (name, v, cols) in [
        ("replay.obs", &r.obs, r.obs_dim),
        ("replay.act", &r.act, r.act_dim),
        ("replay.rew", &r.rew, 1),
        ("replay.next_obs", &r.next_obs, r.obs_dim),
        ("replay.qpos", &r.qpos, r.nq),
        ("replay.qvel", &r.qvel, r.nv),
    ] {
        w.f32_matrix(name.into(), r.len, cols, v);
    }
    w.bools("replay.terminated".into(), &r.terminated);
    w.bools("replay.truncated".into(), &r.truncated);
    let hollow = Hollow {
        format: CHECKPOINT_FORMAT,
        settings: run.settings.clone(),
        sac,
        replay: Replay {
            len: r.len,
            ..Replay::new(r.obs_dim, r.act_dim, r.nq, r.nv)
        },
        policies,
        state: run.state.clone(),
    };
    let mut info = HashMap::new();
    info.insert("format".to_string(), "dac-collect-checkpoint".to_string());
    info.insert(
        "state".to_string(),
        serde_json::to_string(&hollow).context("serialising the run state")?,
    );
    w.encode(info)
}

fn load_checkpoint(path: &Path) -> Result<RunState> {
    let p = path.display();
    let bytes = std::fs::read(path).with_context(|| format!("reading {p}"))?;
    let meta = read_metadata(&bytes, path)
        .with_context(|| format!("{p}: not a readable checkpoint (safetensors) file"))?;
    let json = meta
        .get("state")
        .with_context(|| format!("{p}: not a dac collect checkpoint (no state)"))?;
    let mut h: Hollow =
        serde_json::from_str(json).with_context(|| format!("{p}: unreadable run state"))?;
    check_format(path, "collect checkpoint", h.format, CHECKPOINT_FORMAT)?;
    let rd = TensorReader::new(&bytes, path)?;
    rd.fill(|f| visit_tensors(&mut h.sac, &mut h.policies, f))?;
    let r = &mut h.replay;
    let n = r.len;
    r.obs = rd.f32_values("replay.obs", n * r.obs_dim)?;
    r.act = rd.f32_values("replay.act", n * r.act_dim)?;
    r.rew = rd.f32_values("replay.rew", n)?;
    r.next_obs = rd.f32_values("replay.next_obs", n * r.obs_dim)?;
    r.qpos = rd.f32_values("replay.qpos", n * r.nq)?;
    r.qvel = rd.f32_values("replay.qvel", n * r.nv)?;
    r.terminated = rd.bools("replay.terminated", n)?;
    r.truncated = rd.bools("replay.truncated", n)?;
    Ok(RunState {
        settings: h.settings,
        sac: h.sac,
        replay: h.replay,
        policies: h.policies,
        state: h.state,
    })
}

/// The chosen snapshots.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Chosen {
    /// Index of the expert snapshot (highest evaluation return).
    pub expert: usize,
    /// Index of the medium snapshot.
    pub medium: usize,
    /// A third of the expert's return, what medium aims at.
    pub medium_target_return: f64,
}

/// Picks expert and medium (module docs, step 3) for a run whose first
/// update came after `warmup` steps; `None` without snapshots.
pub fn choose(snapshots: &[Snapshot], warmup: u64) -> Option<Chosen> {
    let mut expert = 0;
    for (i, s) in snapshots.iter().enumerate() {
        if s.mean_return > snapshots[expert].mean_return {
            expert = i;
        }
    }
    let target = snapshots.get(expert)?.mean_return / 3.0;
    let trained = |s: &Snapshot| s.step > warmup;
    let any_trained = snapshots[..=expert].iter().any(trained);
    let mut medium: Option<usize> = None;
    for (i, s) in snapshots.iter().enumerate().take(expert + 1) {
        if any_trained && !trained(s) {
            continue;
        }
        let better = medium.is_none_or(|m| {
            (s.mean_return - target).abs() < (snapshots[m].mean_return - target).abs()
        });
        if better {
            medium = Some(i);
        }
    }
    let medium = medium.expect("the expert itself is a candidate");
    Some(Chosen {
        expert,
        medium,
        medium_target_return: target,
    })
}

/// Mean return of deterministic episodes of `policy`, one per seed, run in
/// parallel (each in its own environment).
pub fn evaluate(task: Task, policy: &Policy<f32>, seeds: &[u64]) -> Result<Vec<f64>> {
    let mut envs = make_envs(task, seeds.len())?;
    envs.par_iter_mut()
        .zip(seeds)
        .map(|(env, &s)| {
            let mut obs = env.reset(s);
            let mut ret = 0.0;
            loop {
                let a = policy.mean_action(&row(&obs));
                let a: Vec<f64> = a
                    .data()
                    .iter()
                    .map(|&v| (v as f64).clamp(-1.0, 1.0))
                    .collect();
                let st = env.step(&a)?;
                ret += st.reward;
                if st.done() {
                    return Ok(ret);
                }
                obs = st.obs;
            }
        })
        .collect()
}

fn row(obs: &[f64]) -> Tensor<f32> {
    Tensor::from_fn(1, obs.len(), |_, j| obs[j] as f32)
}

/// A stochastic action of `policy` in state `obs`.
fn sample_action(policy: &Policy<f32>, obs: &[f64], rng: &mut Rng) -> Vec<f64> {
    let eps = Tensor::randn(1, policy.act_dim(), rng);
    let (a, _) = policy.sample(&row(obs), &eps);
    a.data().iter().map(|&v| v as f64).collect()
}

/// `rows` steps of `policy` with stochastic actions, episodes seeded from
/// `seed` one after another.
pub fn rollout(task: Task, policy: &Policy<f32>, rows: usize, seed: u64) -> Result<Replay> {
    let mut env = make_env(task)?;
    let mut rng = Rng::new(seed);
    let mut out = Replay::new(
        task.obs_dim(),
        task.act_dim(),
        env.qpos().len(),
        env.qvel().len(),
    );
    let mut episode = 0;
    while out.len < rows {
        let mut obs = env.reset(episode_seed(seed, episode));
        episode += 1;
        while out.len < rows {
            let a = sample_action(policy, &obs, &mut rng);
            let (qpos, qvel) = (env.qpos().to_vec(), env.qvel().to_vec());
            let st = env.step(&a)?;
            out.push(&Transition {
                obs: &obs,
                act: &a,
                rew: st.reward,
                next_obs: &st.obs,
                terminated: st.terminated,
                truncated: st.truncated,
                qpos: &qpos,
                qvel: &qvel,
            });
            if st.done() {
                break;
            }
            obs = st.obs;
        }
    }
    Ok(out)
}

/// The D4RL `metadata/policy/*` entries of a policy.
pub fn policy_metadata(policy: &Policy<f32>) -> Vec<(String, MetaValue)> {
    let mut out = Vec::new();
    let layers = &policy.net.layers;
    let ad = policy.act_dim();
    let torch = |w: &Tensor<f32>, cols: std::ops::Range<usize>| {
        // (out x in), row-major: row o is column o of our (in x out) W.
        let mut data = Vec::with_capacity(w.rows() * cols.len());
        for o in cols.clone() {
            data.extend_from_slice(w.col(o));
        }
        MetaValue::F32Mat {
            rows: cols.len(),
            cols: w.rows(),
            data,
        }
    };
    for (l, layer) in layers.iter().enumerate() {
        let n = layer.fan_out();
        let heads: Vec<(String, std::ops::Range<usize>)> = if l + 1 < layers.len() {
            vec![(format!("fc{l}"), 0..n)]
        } else {
            vec![
                ("last_fc".into(), 0..ad),
                ("last_fc_log_std".into(), ad..2 * ad),
            ]
        };
        for (name, cols) in heads {
            out.push((
                format!("policy/{name}/weight"),
                torch(&layer.w, cols.clone()),
            ));
            out.push((
                format!("policy/{name}/bias"),
                MetaValue::F32s(layer.b.data()[cols].to_vec()),
            ));
        }
    }
    out.push(("policy/nonlinearity".into(), MetaValue::Str("relu".into())));
    out.push((
        "policy/output_distribution".into(),
        MetaValue::Str("tanh_gaussian".into()),
    ));
    out
}

/// Writes a D4RL file atomically (a temporary name in the same folder,
/// then a rename).
fn write_d4rl_atomic(path: &Path, raw: &d4rl::RawDataset, extras: &d4rl::Extras) -> Result<()> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let name = path.file_name().context("a file name")?.to_string_lossy();
    let tmp = dir.join(format!(".{name}.tmp{}", std::process::id()));
    d4rl::write(&tmp, raw, extras)?;
    std::fs::rename(&tmp, path)
        .with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))?;
    if let Ok(d) = std::fs::File::open(dir) {
        let _ = d.sync_all();
    }
    Ok(())
}

/// One written file in `collect.json`.
#[derive(Clone, Debug, Serialize)]
pub struct DatasetEntry {
    /// File name inside the output directory.
    pub file: String,
    /// Its `dac dataset info --env ENV` summary.
    pub info: Summary,
}

/// `collect.json`.
#[derive(Clone, Debug, Serialize)]
pub struct CollectReport {
    /// The run's settings.
    pub settings: CollectSettings,
    /// Every snapshot.
    pub snapshots: Vec<Snapshot>,
    /// Which were chosen (indices into `snapshots`).
    pub chosen: Chosen,
    /// Step of the medium snapshot.
    pub medium_step: u64,
    /// Step of the expert snapshot.
    pub expert_step: u64,
    /// The written files.
    pub datasets: Vec<DatasetEntry>,
    /// SAC training wall-clock seconds (summed over resumes).
    pub train_seconds: f64,
    /// Seconds spent writing the datasets in the final session.
    pub dataset_seconds: f64,
}

/// The output directory `args` name.
pub fn out_dir(args: &CollectArgs) -> Result<PathBuf> {
    Ok(match &args.out {
        Some(d) => d.clone(),
        None => {
            let env = crate::train::run::parse_env(&args.env)?;
            PathBuf::from(format!("runs/collect-{env}-s{}", args.seed.unwrap_or(0)))
        }
    })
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
        let settings = CollectSettings::from_args(args)?;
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
            },
            settings,
        }
    };
    let pool = thread_pool(args.threads)?;
    pool.install(|| -> Result<Outcome> {
        if let Some(h) = train(&mut run, &out, args.halt_at, progress)? {
            return Ok(Outcome::Halted(h));
        }
        write_datasets(&run, &out).map(|r| Outcome::Done(Box::new(r)))
    })
}

/// SAC training with snapshots and checkpoints; `Some(step)` when halted.
fn train(
    run: &mut RunState,
    out: &Path,
    halt_at: Option<u64>,
    progress: bool,
) -> Result<Option<u64>> {
    let s = run.settings.clone();
    let task = s.env;
    let ckpt = out.join(CHECKPOINT_FILE);
    let seeds = eval_seeds(s.seed, s.eval_episodes);
    let pb = ProgressBar::with_draw_target(
        Some(s.train_steps),
        if progress {
            ProgressDrawTarget::stderr()
        } else {
            ProgressDrawTarget::hidden()
        },
    );
    pb.set_style(
        ProgressStyle::with_template(
            "[{bar:30}] {pos}/{len} SAC steps, {per_sec}, eval {msg}, eta {eta}",
        )
        .expect("valid template")
        .progress_chars("=> "),
    );
    pb.set_position(run.state.step);
    pb.reset_eta();
    let msg = |snaps: &[Snapshot]| {
        snaps.last().map_or("-".to_string(), |x| {
            format!("{:.0} ({:.1})", x.mean_return, x.normalized_score)
        })
    };
    pb.set_message(msg(&run.state.snapshots));
    let mut env = make_env(task)?;
    let t0 = Instant::now();
    let wall0 = run.state.wall_s;
    let mut obs = Vec::new();
    let mut fresh = true;
    let ad = task.act_dim();
    let mut last_stats: Option<SacStats> = None;
    while run.state.step < s.train_steps {
        if fresh {
            obs = env.reset(episode_seed(s.seed, run.state.episodes));
            run.state.episodes += 1;
            fresh = false;
        }
        let st = &mut run.state;
        let a: Vec<f64> = if st.step < s.warmup {
            (0..ad).map(|_| st.act_rng.uniform(-1.0, 1.0)).collect()
        } else {
            sample_action(&run.sac.policy, &obs, &mut st.act_rng)
        };
        let (qpos, qvel) = (env.qpos().to_vec(), env.qvel().to_vec());
        let step = env
            .step(&a)
            .with_context(|| format!("environment step {}", st.step))?;
        run.replay.push(&Transition {
            obs: &obs,
            act: &a,
            rew: step.reward,
            next_obs: &step.obs,
            terminated: step.terminated,
            truncated: step.truncated,
            qpos: &qpos,
            qvel: &qvel,
        });
        st.step += 1;
        let n = st.step;
        if n >= s.warmup {
            let batch = run.replay.sample(s.sac.batch_size, &mut st.batch_rng);
            let stats = run.sac.update(&batch);
            last_stats = Some(stats);
            if !stats.all_finite() {
                pb.abandon();
                bail!(
                    "SAC diverged at step {n}: non-finite statistics {stats:?}; \
                     the last checkpoint (step {}) is kept in {}",
                    st.last_checkpoint,
                    ckpt.display()
                );
            }
        }
        if n.is_multiple_of(s.snapshot_every) || n == s.train_steps {
            let returns = evaluate(task, &run.sac.policy, &seeds)?;
            let mean = returns.iter().sum::<f64>() / returns.len() as f64;
            st.snapshots.push(Snapshot {
                step: n,
                returns,
                mean_return: mean,
                normalized_score: task.normalized_score(mean).unwrap_or(f64::NAN),
            });
            run.policies.push(run.sac.policy.clone());
            pb.set_message(msg(&st.snapshots));
            if progress && pb.is_hidden() {
                println!(
                    "step {n}: eval return {} after {:.0} s",
                    msg(&st.snapshots),
                    wall0 + t0.elapsed().as_secs_f64()
                );
            }
        }
        pb.set_position(n);
        let done = step.done();
        obs = step.obs;
        if done {
            fresh = true;
        }
        let end = n == s.train_steps;
        if end || (done && n - st.last_checkpoint >= s.checkpoint_every) {
            st.last_checkpoint = n;
            st.wall_s = wall0 + t0.elapsed().as_secs_f64();
            write_atomic(&ckpt, &checkpoint_bytes(run)?)?;
            if halt_at.is_some_and(|h| n >= h) && !end {
                pb.abandon();
                return Ok(Some(n));
            }
        }
    }
    pb.finish();
    if let Some(st) = last_stats {
        println!(
            "SAC: {} steps, {} updates; last update: alpha {:.4}, entropy {:.3}, critic loss {:.3}",
            run.state.step, run.sac.updates, st.alpha, st.entropy, st.critic_loss
        );
    }
    Ok(None)
}

/// Rolls out the chosen snapshots and writes the four files and
/// `collect.json`.
fn write_datasets(run: &RunState, out: &Path) -> Result<CollectReport> {
    let t0 = Instant::now();
    let s = &run.settings;
    let task = s.env;
    let snaps = &run.state.snapshots;
    let chosen = choose(snaps, s.warmup).context("no snapshot was taken")?;
    let (med, exp) = (&snaps[chosen.medium], &snaps[chosen.expert]);
    println!(
        "expert: step {} return {:.1} (score {:.1}); medium: step {} return {:.1} (score {:.1}), target {:.1}",
        exp.step,
        exp.mean_return,
        exp.normalized_score,
        med.step,
        med.mean_return,
        med.normalized_score,
        chosen.medium_target_return
    );
    let (pm, pe) = (&run.policies[chosen.medium], &run.policies[chosen.expert]);
    let base = |name: &str, snap: Option<&Snapshot>| {
        let mut m = vec![
            ("algorithm".to_string(), MetaValue::Str("SAC".into())),
            (
                "environment".into(),
                MetaValue::Str(format!("{}-v4", gym_name(task))),
            ),
            ("dataset".into(), MetaValue::Str(format!("{task}-{name}"))),
            ("seed".into(), MetaValue::I64(s.seed as i64)),
        ];
        if let Some(sn) = snap {
            m.push(("iteration".into(), MetaValue::I64(sn.step as i64)));
            m.push(("eval_return".into(), MetaValue::F64(sn.mean_return)));
            m.push((
                "normalized_score".into(),
                MetaValue::F64(sn.normalized_score),
            ));
        }
        m
    };
    let mut entries = Vec::new();
    let mut write = |name: &str, raw: d4rl::RawDataset, ex: d4rl::Extras| -> Result<()> {
        let file = format!("{task}-{name}.hdf5");
        let path = out.join(&file);
        write_d4rl_atomic(&path, &raw, &ex)?;
        let (info, _, _) = summarize(&path, Some(task))?;
        println!(
            "wrote {} ({} rows, {} episodes, mean normalised return {})",
            path.display(),
            info.rows,
            info.episodes,
            info.normalized_score
                .map_or("-".to_string(), |x| format!("{:.1}", x.mean))
        );
        entries.push(DatasetEntry { file, info });
        Ok(())
    };
    let with_meta = |(raw, mut ex): (d4rl::RawDataset, d4rl::Extras),
                     meta: Vec<(String, MetaValue)>| {
        ex.metadata = meta;
        (raw, ex)
    };
    // The replay file first: it needs no rollout.
    let mut meta_r = base("medium-replay", Some(med));
    meta_r.extend(policy_metadata(pm));
    let (raw_r, ex_r) = with_meta(run.replay.to_d4rl(med.step as usize), meta_r);
    write("medium-replay", raw_r, ex_r)?;
    let (medium, expert) = rayon::join(
        || rollout(task, pm, s.rows, s.seed ^ ROLLOUT_SALT ^ 1),
        || rollout(task, pe, s.rows, s.seed ^ ROLLOUT_SALT ^ 2),
    );
    let (medium, expert) = (medium?, expert?);
    let mut meta_m = base("medium", Some(med));
    meta_m.extend(policy_metadata(pm));
    let (raw_m, ex_m) = with_meta(medium.to_d4rl(medium.len), meta_m.clone());
    write("medium", raw_m.clone(), ex_m.clone())?;
    let mut meta_e = base("expert", Some(exp));
    meta_e.extend(policy_metadata(pe));
    let (raw_e, ex_e) = with_meta(expert.to_d4rl(expert.len), meta_e);
    write("expert", raw_e.clone(), ex_e.clone())?;
    let mut meta_me = base("medium-expert", None);
    meta_me.push(("medium_iteration".into(), MetaValue::I64(med.step as i64)));
    meta_me.push(("expert_iteration".into(), MetaValue::I64(exp.step as i64)));
    let (raw_me, ex_me) = concat(&raw_m, &ex_m, &raw_e, &ex_e);
    write(
        "medium-expert",
        raw_me,
        d4rl::Extras {
            metadata: meta_me,
            ..ex_me
        },
    )?;

    let report = CollectReport {
        settings: s.clone(),
        snapshots: snaps.clone(),
        medium_step: med.step,
        expert_step: exp.step,
        chosen,
        datasets: entries,
        train_seconds: run.state.wall_s,
        dataset_seconds: t0.elapsed().as_secs_f64(),
    };
    let json = serde_json::to_string_pretty(&report).context("writing collect.json")?;
    write_atomic(&out.join(REPORT_FILE), json.as_bytes())?;
    println!("wrote {}", out.join(REPORT_FILE).display());
    Ok(report)
}

/// Gymnasium's name of a task (`Hopper`, `Walker2d`, `HalfCheetah`).
fn gym_name(task: Task) -> &'static str {
    match task {
        Task::Hopper => "Hopper",
        Task::Walker2d => "Walker2d",
        Task::Halfcheetah => "HalfCheetah",
        Task::Antmaze => "AntMaze",
        Task::Bandit => "Bandit",
    }
}

/// Two datasets one after the other (with their `infos`).
fn concat(
    a: &d4rl::RawDataset,
    ea: &d4rl::Extras,
    b: &d4rl::RawDataset,
    eb: &d4rl::Extras,
) -> (d4rl::RawDataset, d4rl::Extras) {
    let cat = |x: &[f32], y: &[f32]| [x, y].concat();
    let catb = |x: &[bool], y: &[bool]| [x, y].concat();
    let next = match (&a.next_observations, &b.next_observations) {
        (Some(x), Some(y)) => Some(cat(x, y)),
        _ => None,
    };
    let raw = d4rl::RawDataset {
        obs_dim: a.obs_dim,
        act_dim: a.act_dim,
        len: a.len + b.len,
        observations: cat(&a.observations, &b.observations),
        actions: cat(&a.actions, &b.actions),
        rewards: cat(&a.rewards, &b.rewards),
        terminals: catb(&a.terminals, &b.terminals),
        timeouts: catb(&a.timeouts, &b.timeouts),
        next_observations: next,
        next_obs_source: a.next_obs_source,
    };
    let cols = |x: &Option<d4rl::Columns>, y: &Option<d4rl::Columns>| match (x, y) {
        (Some(x), Some(y)) => Some(d4rl::Columns {
            cols: x.cols,
            data: cat(&x.data, &y.data),
        }),
        _ => None,
    };
    let ex = d4rl::Extras {
        qpos: cols(&ea.qpos, &eb.qpos),
        qvel: cols(&ea.qvel, &eb.qvel),
        metadata: Vec::new(),
    };
    (raw, ex)
}

/// `dac collect` from the command line, with a progress bar.
pub fn run(args: &CollectArgs) -> Result<()> {
    match collect(args, true)? {
        Outcome::Done(_) => Ok(()),
        Outcome::Halted(step) => {
            println!("halted after the checkpoint at step {step} (--halt-at)");
            Ok(())
        }
    }
}
