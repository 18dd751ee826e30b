//! DAC's settings: the defaults of docs/ALGORITHM.md (sections 2-5), and
//! [`DacConfig::preset`] gives the per-dataset rows of section 7.

use serde::{Deserialize, Serialize};

use super::schedule::ScheduleKind;
use crate::tensor::Precision;

/// How the N_q target values of one next state are reduced (section 4, critic 2).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum SampleReduce {
    /// Mean over the samples (default).
    #[default]
    Mean,
    /// Max over the samples (antmaze's `maxQ`).
    Max,
}

/// How the H target values are reduced to one (section 4, critic 3).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum QTarget {
    /// Lower confidence bound mean_h - rho std_h (population std); default.
    #[default]
    Lcb,
    /// min_h.
    Min,
    /// rho min_h + (1 - rho) max_h.
    Convex,
    /// A random convex combination: weights u_h / sum u, u_h ~ U(0, 1),
    /// drawn per transition.
    RandConvex,
}

/// The actor's guidance term (section 4, actor 4).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Guidance {
    /// mean of sqrt(1 - abar_t) g p (default).
    #[default]
    Soft,
    /// mean of g p.
    Hard,
    /// -mean_h Q_tar_h(s, a0) / (q_norm + 1e-6), a0 sampled by the online
    /// actor, gradient through the whole chain.
    Denoised,
    /// No guidance: diffusion behaviour cloning.
    None,
}

/// When dual ascent evaluates the noise-regression loss bc' (section 4, actor 6).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum EtaUpdate {
    /// With this step's pre-update parameters, so bc' = bc (authors' code).
    #[default]
    PreUpdate,
    /// With the parameters after this step's Adam update.
    PostUpdate,
}

/// The sampler (section 3).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum SamplerKind {
    /// DDPM with x0 clipping (default).
    #[default]
    Ddpm,
    /// Deterministic DDIM over the same T steps.
    Ddim,
}

/// Every setting of a DAC learner.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DacConfig {
    /// Observation size (taken from the dataset).
    pub obs_dim: usize,
    /// Action size (taken from the dataset).
    pub act_dim: usize,
    /// Hidden width of actor and critic.
    pub hidden: usize,
    /// Number of hidden layers of actor and critic.
    pub layers: usize,
    /// LayerNorm in the critic's hidden layers (off in the spec).
    pub critic_layer_norm: bool,
    /// Diffusion steps T.
    pub diffusion_steps: usize,
    /// Noise schedule.
    pub schedule: ScheduleKind,
    /// Critic ensemble size H.
    pub ensemble: usize,
    /// Target samples per next state N_q.
    pub n_q: usize,
    /// Reduction over the N_q samples.
    pub sample_reduce: SampleReduce,
    /// Reduction over the ensemble.
    pub q_target: QTarget,
    /// rho of `lcb` and `convex`.
    pub rho: f64,
    /// Discount.
    pub gamma: f64,
    /// Polyak rate of both targets.
    pub tau: f64,
    /// Actor learning rate.
    pub actor_lr: f64,
    /// Critic learning rate.
    pub critic_lr: f64,
    /// Decay both learning rates to 0 by a cosine over `total_steps`.
    pub cosine_decay: bool,
    /// Global-norm clip of each gradient.
    pub grad_clip: f64,
    /// The guidance term.
    pub guidance: Guidance,
    /// Initial eta (weight of the noise-regression loss).
    pub eta: f64,
    /// Dual-ascent rate of eta; 0 keeps eta fixed.
    pub eta_lr: f64,
    /// Noise-regression threshold b of dual ascent.
    pub bc_threshold: f64,
    /// Lower clip of eta.
    pub eta_min: f64,
    /// Upper clip of eta.
    pub eta_max: f64,
    /// Which parameters bc' is evaluated with.
    pub eta_update: EtaUpdate,
    /// Actor-target Polyak update every this many steps ...
    pub actor_ema_every: u64,
    /// ... once this many steps have been taken.
    pub actor_ema_start: u64,
    /// Sampler for targets and acting.
    pub sampler: SamplerKind,
    /// Clip x0_hat to [-1, 1] in the sampler.
    pub clip_sample: bool,
    /// Temperature of the sampler's noise.
    pub temperature: f64,
    /// Q-guidance inside the sampling loop when acting.
    pub guided_sampling: bool,
    /// Candidates per state when acting, N_a.
    pub n_a: usize,
    /// 0: argmax of the mean target Q; > 0: softmax temperature over the
    /// candidates' standardised Q values.
    pub act_temperature: f64,
    /// Batch size B.
    pub batch_size: usize,
    /// Gradient steps of the run (the cosine decay horizon).
    pub total_steps: u64,
    /// The number format of the actor's and the critics' matrix products
    /// (docs/ALGORITHM.md section 14): `f32` (default) or `bf16` operands
    /// with f32 accumulation.
    pub precision: Precision,
}

impl Default for DacConfig {
    fn default() -> Self {
        DacConfig {
            obs_dim: 17,
            act_dim: 6,
            hidden: 256,
            layers: 3,
            critic_layer_norm: false,
            diffusion_steps: 5,
            schedule: ScheduleKind::Vp,
            ensemble: 10,
            n_q: 10,
            sample_reduce: SampleReduce::Mean,
            q_target: QTarget::Lcb,
            rho: 1.0,
            gamma: 0.99,
            tau: 0.005,
            actor_lr: 3e-4,
            critic_lr: 3e-4,
            cosine_decay: true,
            grad_clip: 1.0,
            guidance: Guidance::Soft,
            eta: 1.0,
            eta_lr: 0.001,
            bc_threshold: 1.0,
            eta_min: 0.001,
            eta_max: 100.0,
            eta_update: EtaUpdate::PreUpdate,
            actor_ema_every: 5,
            actor_ema_start: 1000,
            sampler: SamplerKind::Ddpm,
            clip_sample: true,
            temperature: 1.0,
            guided_sampling: false,
            n_a: 10,
            act_temperature: 0.0,
            batch_size: 256,
            total_steps: 2_000_000,
            precision: Precision::F32,
        }
    }
}

use crate::task::names::preset_key;

impl DacConfig {
    /// The published settings of one dataset (section 7), by name such as
    /// `hopper-medium-replay`; a D4RL file or dataset name
    /// (`hopper-medium-replay-v2.hdf5`) is accepted too. Observation and
    /// action sizes are those of the task.
    pub fn preset(name: &str) -> Option<DacConfig> {
        let key = preset_key(name)?;
        let mut c = DacConfig::default();
        let (task, rest) = key.split_once('-')?;
        let t = crate::task::Task::parse(task)?;
        c.obs_dim = t.obs_dim();
        c.act_dim = t.act_dim();
        match task {
            "walker2d" => c.rho = 1.0,
            "hopper" => {
                c.rho = 1.5;
                if rest == "medium-expert" {
                    c.bc_threshold = 0.05;
                }
            }
            "halfcheetah" => {
                c.rho = 0.0;
                if rest == "medium-expert" {
                    c.bc_threshold = 0.1;
                }
            }
            "antmaze" => {
                c.eta = 0.1;
                c.eta_lr = 0.0;
                c.sample_reduce = SampleReduce::Max;
                c.rho = if rest == "large-play" { 1.1 } else { 1.0 };
                if rest.starts_with("large") {
                    c.critic_lr = 1e-3;
                }
            }
            // The appendix's tasks (section 12): T = 50 on kitchen-complete
            // is the authors'; every other value is ours, mapped from
            // Diffusion-QL's settings (its Q weight is about 1 / eta here).
            "pen" => {
                c.actor_lr = 3e-5;
                c.critic_lr = 3e-5;
                c.eta = if rest == "human" { 6.7 } else { 10.0 };
                c.eta_lr = 0.0;
            }
            "kitchen" => {
                c.eta = 100.0;
                c.eta_lr = 0.0;
                if rest == "complete" {
                    c.diffusion_steps = 50;
                }
            }
            _ => return None,
        }
        Some(c)
    }

    /// The settings of the paper's 2-D bandit (docs/ALGORITHM.md section 8)
    /// for one DAC learner (`Hard`, `Denoised` or `Soft`): T = 50, 64 x 3
    /// networks, H = 5, batch 128, both rates 1e-3 with the cosine decay
    /// over the spec's 2M steps (so about 1e-3 throughout a 20k-step demo),
    /// eta 1 with dual ascent at 0.01 towards b = 1.3, N_a = 1, the actor
    /// target from step 10, no sampler clipping.
    pub fn bandit(guidance: Guidance) -> DacConfig {
        DacConfig {
            obs_dim: 1,
            act_dim: 2,
            hidden: 64,
            layers: 3,
            diffusion_steps: 50,
            ensemble: 5,
            actor_lr: 1e-3,
            critic_lr: 1e-3,
            batch_size: 128,
            eta: 1.0,
            eta_lr: 0.01,
            bc_threshold: 1.3,
            clip_sample: false,
            n_a: 1,
            actor_ema_start: 10,
            guidance,
            ..DacConfig::default()
        }
    }

    /// The settings of the bandit's behaviour-cloning learner
    /// ([`super::bc::DiffusionBc`]) for a run of `steps` steps: the same
    /// actor and diffusion as [`DacConfig::bandit`], lr 1e-3 with the
    /// cosine decay over the run, sampler clipping on, no guidance and no
    /// dual ascent.
    pub fn bandit_bc(steps: u64) -> DacConfig {
        DacConfig {
            guidance: Guidance::None,
            eta_lr: 0.0,
            clip_sample: true,
            total_steps: steps,
            ..DacConfig::bandit(Guidance::None)
        }
    }

    /// These settings with the keys of `over` put on top (every key a
    /// `DacConfig` field, checked by serde: an unknown key or a value of the
    /// wrong type is an error naming it). The one override routine of
    /// `dac train --config` and `dac sweep`'s `[dac]` table.
    pub fn with_overrides<'a>(
        &self,
        over: impl IntoIterator<Item = (&'a String, &'a toml::Value)>,
    ) -> Result<DacConfig, String> {
        let base = toml::Table::try_from(self).map_err(|e| e.to_string())?;
        let over: Vec<(&String, &toml::Value)> = over.into_iter().collect();
        let apply = |keys: &[(&String, &toml::Value)]| -> Result<DacConfig, toml::de::Error> {
            let mut t = base.clone();
            for (k, v) in keys {
                t.insert((*k).clone(), (*v).clone());
            }
            toml::Value::Table(t).try_into()
        };
        apply(&over).map_err(|e| {
            // Name the setting whose value does not fit (serde's message
            // alone says only what was expected).
            match over
                .iter()
                .find(|kv| apply(std::slice::from_ref(kv)).is_err())
            {
                Some((k, _)) => format!("setting `{k}`: {}", e.message()),
                None => e.message().to_string(),
            }
        })
    }

    /// A rough lower bound of the memory one update needs, in bytes: the
    /// networks four times over (weights, targets, two Adam moments) and
    /// the activations of the largest batched pass, the `batch x N_a`
    /// next actions through `T` actor steps and the `E` critics. Used to
    /// refuse sizes the machine cannot hold before anything is allocated.
    pub fn memory_estimate(&self) -> f64 {
        let (h, l) = (self.hidden as f64, self.layers as f64);
        let (o, a) = (self.obs_dim as f64, self.act_dim as f64);
        let member = (o + a) * h + (l - 1.0).max(0.0) * h * h + h;
        let actor = (o + a + h) * h + (l - 1.0).max(0.0) * h * h + h * a;
        let params = actor + self.ensemble as f64 * member;
        let rows = (self.batch_size * self.n_a) as f64;
        let acts = rows * h * l * (self.diffusion_steps as f64 + self.ensemble as f64);
        4.0 * (4.0 * params + acts)
    }

    /// Checks that the settings make sense; the message names the field.
    pub fn validate(&self) -> Result<(), String> {
        let pos = [
            ("obs_dim", self.obs_dim),
            ("act_dim", self.act_dim),
            ("hidden", self.hidden),
            ("layers", self.layers),
            ("diffusion_steps", self.diffusion_steps),
            ("ensemble", self.ensemble),
            ("n_q", self.n_q),
            ("n_a", self.n_a),
            ("batch_size", self.batch_size),
        ];
        for (k, v) in pos {
            if v == 0 {
                return Err(format!("config: `{k}` must be at least 1"));
            }
        }
        let finite = [
            ("rho", self.rho),
            ("gamma", self.gamma),
            ("tau", self.tau),
            ("actor_lr", self.actor_lr),
            ("critic_lr", self.critic_lr),
            ("grad_clip", self.grad_clip),
            ("eta", self.eta),
            ("eta_lr", self.eta_lr),
            ("bc_threshold", self.bc_threshold),
            ("temperature", self.temperature),
            ("act_temperature", self.act_temperature),
        ];
        for (k, v) in finite {
            if !v.is_finite() || v < 0.0 {
                return Err(format!(
                    "config: `{k}` must be a finite non-negative number, got {v}"
                ));
            }
        }
        if !(self.eta_min > 0.0 && self.eta_min <= self.eta_max) {
            return Err(format!(
                "config: need 0 < eta_min <= eta_max, got {} and {}",
                self.eta_min, self.eta_max
            ));
        }
        if self.tau > 1.0 {
            return Err(format!("config: `tau` must be in [0, 1], got {}", self.tau));
        }
        if self.gamma > 1.0 {
            return Err(format!(
                "config: `gamma` must be in [0, 1], got {}",
                self.gamma
            ));
        }
        if !self.eta_max.is_finite() {
            return Err(format!(
                "config: `eta_max` must be finite, got {}",
                self.eta_max
            ));
        }
        if self.actor_ema_every == 0 {
            return Err("config: `actor_ema_every` must be at least 1".into());
        }
        Ok(())
    }
}
