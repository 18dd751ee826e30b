//! The run state and its checkpoint (through `crate::codec`).

use super::{
    CollectSettings, GaussianPolicy, HashMap, Path, Replay, Rng, Sac, Snapshot, TensorReader,
    TensorWriter, Visit, check_format, read_metadata, visit_adam, visit_indexed,
};
use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};

/// Everything of a run besides its tensors.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub(super) struct LoopState {
    /// Environment steps done.
    pub(super) step: u64,
    /// Episodes started.
    pub(super) episodes: u64,
    /// Step of the last checkpoint.
    pub(super) last_checkpoint: u64,
    /// Generator of exploration actions.
    pub(super) act_rng: Rng,
    /// Generator of batch indices.
    pub(super) batch_rng: Rng,
    /// The snapshots so far.
    pub(super) snapshots: Vec<Snapshot>,
    /// Training wall-clock seconds so far.
    pub(super) wall_s: f64,
    /// The TensorBoard event file of the SAC training (its name in the
    /// output folder), if it writes one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) events_file: Option<String>,
    /// Bytes of the event file at the checkpoint.
    #[serde(default)]
    pub(super) events_len: u64,
}

/// The whole run state.
pub(super) struct RunState {
    pub(super) settings: CollectSettings,
    pub(super) sac: Sac<f32>,
    pub(super) replay: Replay,
    pub(super) policies: Vec<GaussianPolicy<f32>>,
    pub(super) state: LoopState,
}

/// The checkpoint's JSON part.
#[derive(Serialize, Deserialize)]
pub(super) struct Hollow {
    pub(super) format: u32,
    pub(super) settings: CollectSettings,
    pub(super) sac: Sac<f32>,
    pub(super) replay: Replay,
    pub(super) policies: Vec<GaussianPolicy<f32>>,
    pub(super) state: LoopState,
}

/// 2: networks carry their activation (format 1's are all ReLU).
pub(super) const CHECKPOINT_FORMAT: u32 = 2;
/// The checkpoint file inside the output directory.
pub const CHECKPOINT_FILE: &str = "checkpoint.safetensors";
/// The report inside the output directory.
pub const REPORT_FILE: &str = "collect.json";

impl Hollow {
    /// Marks every network ReLU (reading a format-1 checkpoint).
    fn set_relu(&mut self) {
        let relu = crate::nn::Activation::Relu;
        self.sac.policy.net.activation = relu;
        for c in self
            .sac
            .critics
            .iter_mut()
            .chain(self.sac.targets.iter_mut())
        {
            c.net.activation = relu;
        }
        for p in &mut self.policies {
            p.net.activation = relu;
        }
    }
}

pub(super) const EPISODE_SALT: u64 = 0xc011_ec7e_e915_0de5;
pub(super) const EVAL_SALT: u64 = 0xe7a1_c011_ec75;
pub(super) const ACT_SALT: u64 = 0xac75_0000_1234;
pub(super) const BATCH_SALT: u64 = 0xba7c_4000_5678;
pub(super) const ROLLOUT_SALT: u64 = 0x5011_0a7a_9abc;

pub(super) fn episode_seed(seed: u64, episode: u64) -> u64 {
    Rng::new(seed ^ EPISODE_SALT ^ episode.rotate_left(29)).next_u64()
}

pub(super) fn visit_tensors(
    sac: &mut Sac<f32>,
    policies: &mut [GaussianPolicy<f32>],
    f: &mut Visit<'_>,
) {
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
pub(super) fn checkpoint_bytes(run: &RunState) -> Result<Vec<u8>> {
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

pub(super) fn load_checkpoint(path: &Path) -> Result<RunState> {
    let p = path.display();
    let bytes = std::fs::read(path).with_context(|| format!("reading {p}"))?;
    let meta = read_metadata(&bytes, path)
        .with_context(|| format!("{p}: not a readable checkpoint (safetensors) file"))?;
    let json = meta
        .get("state")
        .with_context(|| format!("{p}: not a dac collect checkpoint (no state)"))?;
    let mut h: Hollow =
        serde_json::from_str(json).with_context(|| format!("{p}: unreadable run state"))?;
    if h.format == 1 {
        // Format 1 predates the activation field: every SAC network is ReLU.
        h.set_relu();
    } else {
        check_format(path, "collect checkpoint", h.format, CHECKPOINT_FORMAT)?;
    }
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
