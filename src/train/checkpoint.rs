//! Checkpoints: the whole state of a training run, so `--resume` continues
//! it bit-exactly.
//!
//! A checkpoint after `step` training steps is a pair of files in
//! `DIR/checkpoints/`:
//!
//! - `step-<step>.safetensors`: every tensor of the agent, f32, shape
//!   `[rows, cols]` in row-major order, named by where it lives:
//!   `actor.time.<l>.w|b` (time embedding), `actor.net.<l>.w|b`,
//!   `critic.<h>.<l>.w|b` (member h, layer l; `critic.<h>.norm<l>.scale|bias`
//!   with LayerNorm), the same under `actor_tar.` and `critic_tar.`, and the
//!   Adam moments `actor_opt.m.<i>`, `actor_opt.v.<i>`, `critic_opt.m.<i>`,
//!   `critic_opt.v.<i>` (i in the networks' parameter order). Python opens it
//!   with `safetensors.numpy.load_file`.
//!   Once online fine-tuning started (`--finetune-at`), also the buffer's
//!   online rows, oldest first: `online.s`, `online.a`, `online.r`,
//!   `online.s2`, `online.mask` (the offline rows are rebuilt from the
//!   dataset and the seed).
//! - `step-<step>.json`: everything else: the agent with its tensors
//!   emptied (settings, eta, step, Adam counts, RNG state), the batcher
//!   state and the training loop's own state ([`LoopState`]).
//!
//! `DIR/checkpoints/latest` holds the step of the newest complete pair.
//! Each file is written to a temporary name, fsynced and renamed (atomic),
//! tensors first, then the JSON, then `latest`; so a run killed at any
//! moment leaves `latest` naming a complete, readable pair. The previous
//! pair is kept too; older ones are removed.
//!
//! The JSON carries two checksums ([`crate::checksum`]): of the tensor
//! file's bytes (`tensors_checksum`), and of itself (`checksum`, over the
//! JSON as written with that field left out), both verified on load, so
//! flipped bytes, a truncation or a hand edit is an error naming the file,
//! never a different run. [`load_latest`] falls back from a damaged newest
//! pair (or a garbled or missing `latest`) to the newest intact one, with a
//! warning naming both. Checkpoints written before the checksums (format 1
//! without them, as the fixture in tests/fixtures) still load, unverified.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use crate::codec::{TensorReader, TensorWriter, Visit, check_format, visit_adam, visit_mlp};
use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};

use super::online::OnlineState;
use crate::dac::{Agent, StepStats};
use crate::data::{Batcher, OnlineRows};

/// Format version written in the JSON.
pub const FORMAT: u32 = 1;

/// Environment variable of the fault-injection hook used by the tests:
/// `STEP:STAGE`, STAGE one of `tensors`, `json`, `latest`, aborts the
/// process half-way through writing that file of the checkpoint at STEP
/// (as a kill would).
pub const FAULT_VAR: &str = "DAC_TEST_CHECKPOINT_FAULT";

/// One row of `eval.csv`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvalRow {
    /// Training steps done.
    pub step: u64,
    /// Mean return.
    pub mean: f64,
    /// Median return.
    pub median: f64,
    /// Standard deviation of the returns.
    pub std: f64,
    /// Smallest return.
    pub min: f64,
    /// Largest return.
    pub max: f64,
    /// Normalised score of the mean return (antmaze: 100 x success rate);
    /// NaN for tasks without references (written as JSON `null`).
    #[serde(deserialize_with = "nan_if_null")]
    pub score: f64,
    /// Fraction of episodes that reached the goal (antmaze, pen, kitchen).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub success_rate: Option<f64>,
    /// Mean number of tasks done per episode (the kitchen).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tasks_completed: Option<f64>,
}

/// A float that JSON wrote as `null` (serde_json writes every non-finite
/// float so) reads back as NaN.
pub(crate) fn nan_if_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// Running sums of the statistics since the last `metrics.csv` row.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Accumulator {
    /// Steps summed.
    pub count: u64,
    /// Field-wise sums.
    pub sum: StepStats,
}

impl Accumulator {
    /// Adds one step's statistics.
    pub fn add(&mut self, s: &StepStats) {
        let a = &mut self.sum;
        a.critic_loss += s.critic_loss;
        a.q_mean += s.q_mean;
        a.q_std += s.q_std;
        a.target_mean += s.target_mean;
        a.bc_loss += s.bc_loss;
        a.guidance_loss += s.guidance_loss;
        a.eta += s.eta;
        a.q_norm += s.q_norm;
        a.grad_abs_mean += s.grad_abs_mean;
        a.critic_grad_norm += s.critic_grad_norm;
        a.actor_grad_norm += s.actor_grad_norm;
        self.count += 1;
    }

    /// The field-wise means, and a reset.
    pub fn take_mean(&mut self) -> StepStats {
        let n = self.count.max(1) as f64;
        let s = self.sum;
        *self = Accumulator::default();
        StepStats {
            critic_loss: s.critic_loss / n,
            q_mean: s.q_mean / n,
            q_std: s.q_std / n,
            target_mean: s.target_mean / n,
            bc_loss: s.bc_loss / n,
            guidance_loss: s.guidance_loss / n,
            eta: s.eta / n,
            q_norm: s.q_norm / n,
            grad_abs_mean: s.grad_abs_mean / n,
            critic_grad_norm: s.critic_grad_norm / n,
            actor_grad_norm: s.actor_grad_norm / n,
        }
    }
}

fn is_zero(x: &u64) -> bool {
    *x == 0
}

fn is_zero_f64(x: &f64) -> bool {
    *x == 0.0
}

/// The training loop's state besides agent and batcher. The fields of the
/// online phase are left out of the JSON while unused, so checkpoints of
/// offline runs read and write as before.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LoopState {
    /// Every evaluation so far.
    pub evals: Vec<EvalRow>,
    /// (step, mean critic loss) of every `metrics.csv` row so far.
    pub critic_loss: Vec<(u64, f64)>,
    /// Statistics not yet logged.
    pub acc: Accumulator,
    /// Bytes of `metrics.csv` when the checkpoint was written.
    pub metrics_len: u64,
    /// Bytes of `eval.csv` when the checkpoint was written.
    pub eval_len: u64,
    /// Wall time of the run so far, seconds.
    pub wall_s: f64,
    /// Seconds spent in offline iterations (batch + update), evaluations
    /// excluded.
    #[serde(default, skip_serializing_if = "is_zero_f64")]
    pub offline_s: f64,
    /// The online phase ([`crate::train::online`]), once started.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub online: Option<OnlineState>,
    /// Bytes of `online.csv` when the checkpoint was written.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub online_len: u64,
    /// The run's TensorBoard event file (its name in the run folder), if
    /// it writes one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub events_file: Option<String>,
    /// Bytes of the event file when the checkpoint was written.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub events_len: u64,
    /// The hash of those bytes ([`crate::tboard::prefix_hash`]): a file of
    /// the same name that another run wrote is not resumed (absent in
    /// checkpoints written before it was recorded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub events_hash: Option<String>,
}

/// The JSON side of a checkpoint.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct CheckpointMeta {
    /// [`FORMAT`].
    pub format: u32,
    /// Training steps done.
    pub step: u64,
    /// The agent with every tensor emptied (0 x 0).
    pub agent: Agent<f32>,
    /// The batch sampler.
    pub batcher: Batcher,
    /// The loop's state.
    pub state: LoopState,
    /// Online transitions pushed into the fine-tuning buffer (the newest of
    /// them are the `online.*` tensors), once the online phase started.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub online_pushed: Option<u64>,
    /// [`crate::checksum::hex`] of the tensor file's bytes.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tensors_checksum: Option<String>,
    /// [`crate::checksum::hex`] of this JSON as serialised without this
    /// field.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub checksum: Option<String>,
}

impl CheckpointMeta {
    /// The checksum of the JSON without its `checksum` field.
    fn own_checksum(&self) -> Result<String> {
        let bare = CheckpointMeta {
            checksum: None,
            ..self.clone()
        };
        Ok(crate::checksum::hex(
            &serde_json::to_vec(&bare).context("serialising the checkpoint")?,
        ))
    }
}

/// A loaded checkpoint.
#[derive(Clone, Debug)]
pub struct Checkpoint {
    /// The agent, exactly as saved.
    pub agent: Agent<f32>,
    /// The batch sampler.
    pub batcher: Batcher,
    /// The loop's state.
    pub state: LoopState,
    /// The fine-tuning buffer's online rows, once the online phase started.
    pub online_rows: Option<OnlineRows>,
}

/// Calls `f` on every tensor of `agent` with its checkpoint name (see the
/// module docs), in a fixed order.
pub fn visit_tensors(agent: &mut Agent<f32>, f: &mut Visit<'_>) {
    for (name, actor) in [
        ("actor", &mut agent.actor),
        ("actor_tar", &mut agent.actor_tar),
    ] {
        visit_mlp(&format!("{name}.time"), &mut actor.time.mlp, f);
        visit_mlp(&format!("{name}.net"), &mut actor.net, f);
    }
    for (name, critic) in [
        ("critic", &mut agent.critic),
        ("critic_tar", &mut agent.critic_tar),
    ] {
        for (h, m) in critic.ens.members.iter_mut().enumerate() {
            visit_mlp(&format!("{name}.{h}"), m, f);
        }
    }
    visit_adam("actor_opt", &mut agent.actor_opt, f);
    visit_adam("critic_opt", &mut agent.critic_opt, f);
}

/// Names of the online rows' tensors: s, a, r, s', mask.
const ONLINE_TENSORS: [&str; 5] = [
    "online.s",
    "online.a",
    "online.r",
    "online.s2",
    "online.mask",
];

/// Splits `agent` into the safetensors bytes of its tensors (and of the
/// fine-tuning buffer's online rows, if given) and the agent with those
/// tensors emptied.
pub fn tensors_to_bytes(
    agent: &Agent<f32>,
    online: Option<&OnlineRows>,
) -> Result<(Vec<u8>, Agent<f32>)> {
    let mut hollow = agent.clone();
    let mut w = TensorWriter::new();
    visit_tensors(&mut hollow, &mut w.take());
    if let Some(rows) = online {
        let m = rows.rewards.len();
        let (od, ad) = (agent.cfg.obs_dim, agent.cfg.act_dim);
        for (name, cols, v) in [
            (ONLINE_TENSORS[0], od, &rows.obs),
            (ONLINE_TENSORS[1], ad, &rows.actions),
            (ONLINE_TENSORS[2], 1, &rows.rewards),
            (ONLINE_TENSORS[3], od, &rows.next_obs),
            (ONLINE_TENSORS[4], 1, &rows.masks),
        ] {
            w.f32_matrix(name.to_string(), m, cols, v);
        }
    }
    let mut info = HashMap::new();
    info.insert("format".to_string(), "dac-checkpoint".to_string());
    Ok((w.encode(info)?, hollow))
}

/// Fills the emptied tensors of `hollow` from safetensors `bytes`; errors
/// name `file` and the tensor.
pub fn tensors_from_bytes(hollow: &mut Agent<f32>, bytes: &[u8], file: &Path) -> Result<()> {
    TensorReader::new(bytes, file)?.fill(|f| visit_tensors(hollow, f))
}

/// Reads the online rows (`pushed` in total) from safetensors `bytes`.
fn online_from_bytes(
    bytes: &[u8],
    file: &Path,
    pushed: u64,
    obs_dim: usize,
    act_dim: usize,
) -> Result<OnlineRows> {
    let r = TensorReader::new(bytes, file)?;
    let rewards = r.f32_tensor(ONLINE_TENSORS[2])?;
    let m = rewards.rows();
    let get = |name: &str, cols: usize| r.f32_values(name, m * cols);
    Ok(OnlineRows {
        pushed,
        obs: get(ONLINE_TENSORS[0], obs_dim)?,
        actions: get(ONLINE_TENSORS[1], act_dim)?,
        rewards: get(ONLINE_TENSORS[2], 1)?,
        next_obs: get(ONLINE_TENSORS[3], obs_dim)?,
        masks: get(ONLINE_TENSORS[4], 1)?,
    })
}

/// Where the checkpoints of a run directory live.
pub fn checkpoint_dir(run: &Path) -> PathBuf {
    run.join("checkpoints")
}

fn pair(dir: &Path, step: u64) -> (PathBuf, PathBuf) {
    (
        dir.join(format!("step-{step:010}.safetensors")),
        dir.join(format!("step-{step:010}.json")),
    )
}

fn fault_stage(step: u64) -> Option<String> {
    let v = std::env::var(FAULT_VAR).ok()?;
    let (s, stage) = v.split_once(':')?;
    (s.parse::<u64>().ok()? == step).then(|| stage.to_string())
}

use crate::atomic::write_atomic_or_abort as write_atomic;

/// Saves a checkpoint of `agent` (after `agent.step` steps) into the run
/// directory `run`, with the fine-tuning buffer's `online` rows once the
/// online phase started, then points `latest` at it and removes all but
/// the newest two.
pub fn save(
    run: &Path,
    agent: &Agent<f32>,
    batcher: &Batcher,
    state: &LoopState,
    online: Option<&OnlineRows>,
) -> Result<()> {
    let dir = checkpoint_dir(run);
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let step = agent.step;
    let fault = fault_stage(step);
    let (tpath, jpath) = pair(&dir, step);
    let (tbytes, hollow) = tensors_to_bytes(agent, online)?;
    write_atomic(&tpath, &tbytes, fault.as_deref() == Some("tensors"))?;
    let mut meta = CheckpointMeta {
        format: FORMAT,
        step,
        agent: hollow,
        batcher: batcher.clone(),
        state: state.clone(),
        online_pushed: online.map(|r| r.pushed),
        tensors_checksum: Some(crate::checksum::hex(&tbytes)),
        checksum: None,
    };
    meta.checksum = Some(meta.own_checksum()?);
    let json = serde_json::to_vec(&meta).context("serialising the checkpoint")?;
    write_atomic(&jpath, &json, fault.as_deref() == Some("json"))?;
    write_atomic(
        &dir.join("latest"),
        format!("{step}\n").as_bytes(),
        fault.as_deref() == Some("latest"),
    )?;
    // Keep this pair and the previous one.
    let mut steps = list_steps(&dir)?;
    steps.sort_unstable();
    if steps.len() > 2 {
        for &s in &steps[..steps.len() - 2] {
            let (t, j) = pair(&dir, s);
            let _ = std::fs::remove_file(t);
            let _ = std::fs::remove_file(j);
        }
    }
    Ok(())
}

fn list_steps(dir: &Path) -> Result<Vec<u64>> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).with_context(|| format!("reading {}", dir.display()))? {
        let name = e?.file_name().to_string_lossy().into_owned();
        if let Some(s) = name
            .strip_prefix("step-")
            .and_then(|r| r.strip_suffix(".json"))
            .and_then(|s| s.parse().ok())
        {
            out.push(s);
        }
    }
    Ok(out)
}

/// The step of the run's newest checkpoint, `None` if there is none: what
/// `latest` names, or when `latest` is missing or garbled the newest pair
/// in the folder (loading it may still find it damaged: [`load_latest`]).
pub fn latest_step(run: &Path) -> Result<Option<u64>> {
    let p = checkpoint_dir(run).join("latest");
    let named = std::fs::read_to_string(&p)
        .ok()
        .and_then(|s| s.trim().parse::<u64>().ok());
    if named.is_some() {
        return Ok(named);
    }
    let dir = checkpoint_dir(run);
    if !dir.is_dir() {
        return Ok(None);
    }
    Ok(list_steps(&dir)?.into_iter().max())
}

/// Loads the checkpoint written after `step` steps.
pub fn load(run: &Path, step: u64) -> Result<Checkpoint> {
    let (tpath, jpath) = pair(&checkpoint_dir(run), step);
    let json = std::fs::read(&jpath).with_context(|| format!("reading {}", jpath.display()))?;
    let meta: CheckpointMeta = serde_json::from_slice(&json).map_err(|e| {
        anyhow::anyhow!(
            "{}: not a readable dac checkpoint (damaged or truncated?): {e}",
            jpath.display()
        )
    })?;
    check_format(&jpath, "checkpoint", meta.format, FORMAT)?;
    if let Some(want) = &meta.checksum
        && meta.own_checksum()? != *want
    {
        bail!(
            "{}: its checksum does not match: the file was edited or damaged",
            jpath.display()
        );
    }
    if meta.step != step {
        bail!(
            "{}: holds step {}, expected step {step}",
            jpath.display(),
            meta.step
        );
    }
    let bytes = std::fs::read(&tpath).with_context(|| format!("reading {}", tpath.display()))?;
    if let Some(want) = &meta.tensors_checksum
        && crate::checksum::hex(&bytes) != *want
    {
        bail!(
            "{}: its checksum does not match the one in {}: the tensors are damaged",
            tpath.display(),
            jpath
                .file_name()
                .map_or(String::new(), |n| n.to_string_lossy().into_owned())
        );
    }
    let mut agent = meta.agent;
    tensors_from_bytes(&mut agent, &bytes, &tpath)?;
    let online_rows = match meta.online_pushed {
        Some(p) => Some(online_from_bytes(
            &bytes,
            &tpath,
            p,
            agent.cfg.obs_dim,
            agent.cfg.act_dim,
        )?),
        None => None,
    };
    if online_rows.is_some() != meta.state.online.is_some() {
        bail!(
            "{}: the online phase's state and its buffer rows are not both there",
            jpath.display()
        );
    }
    Ok(Checkpoint {
        agent,
        batcher: meta.batcher,
        state: meta.state,
        online_rows,
    })
}

/// Loads the run's newest intact checkpoint: the one `latest` names, or
/// when that one is damaged (or `latest` is garbled or missing) the newest
/// pair that loads, with a warning on stderr naming both. An error when
/// none is intact, or when there is none.
pub fn load_latest(run: &Path) -> Result<Checkpoint> {
    let dir = checkpoint_dir(run);
    let named = std::fs::read_to_string(dir.join("latest"))
        .ok()
        .and_then(|s| s.trim().parse::<u64>().ok());
    let mut steps = if dir.is_dir() {
        list_steps(&dir)?
    } else {
        Vec::new()
    };
    steps.sort_unstable_by(|a, b| b.cmp(a));
    let mut order: Vec<u64> = named.into_iter().collect();
    order.extend(steps.into_iter().filter(|s| Some(*s) != named));
    if order.is_empty() {
        bail!(
            "{}: no checkpoint found (expected {}); train first with `dac train --out {}`",
            run.display(),
            dir.join("latest").display(),
            run.display()
        );
    }
    let mut failed: Vec<(u64, anyhow::Error)> = Vec::new();
    for s in order {
        match load(run, s) {
            Ok(ck) => {
                if let Some((bad, e)) = failed.first() {
                    eprintln!(
                        "warning: {}: the checkpoint at step {bad} is not usable ({e:#}); using the \
                         one at step {s}",
                        run.display()
                    );
                } else if named.is_none() {
                    eprintln!(
                        "warning: {}: checkpoints/latest is missing or garbled; using the newest \
                         checkpoint, step {s}",
                        run.display()
                    );
                }
                return Ok(ck);
            }
            Err(e) => failed.push((s, e)),
        }
    }
    let (s, e) = &failed[0];
    bail!(
        "{}: no intact checkpoint ({} tried; the newest, step {s}: {e:#})",
        run.display(),
        failed.len()
    )
}
