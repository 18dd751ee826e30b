//! The DAC learner: one training step (docs/ALGORITHM.md section 4) and acting
//! (section 5).
//!
//! Critic, with targets from the target actor and target critic:
//!
//! ```text
//! a'_k ~ actor_tar(s'), k = 1..N_q;  v_h = reduce_k Q_tar_h(s', a'_k)  (mean, or max)
//! v = lcb: mean_h v_h - rho std_h v_h | min_h v_h | rho min + (1 - rho) max | random convex
//! y = r + gamma mask v;   L_Q = mean_{h, batch} (Q_h(s, a) - y)^2
//! clip to global norm, Adam (cosine decay), critic_tar <- tau critic + (1 - tau) critic_tar
//! ```
//!
//! Actor, with the critic target just updated:
//!
//! ```text
//! t ~ U{1..T}, eps ~ N(0, I), x_t = sqrt(abar_t) a + sqrt(1 - abar_t) eps
//! q_norm = mean_{h, batch} |Q_tar_h(s, a)|
//! g = grad_{x_t} mean_h Q_tar_h(s, x_t) / (q_norm + 1e-6)          (held constant)
//! bc = mean (eps_theta(s, x_t, t) - eps)^2
//! guidance = soft: mean sqrt(1 - abar_t) g p | hard: mean g p
//!          | denoised: -mean_h Q_tar_h(s, a0) / (q_norm + 1e-6), a0 ~ actor (through the chain)
//! L_pi = eta bc + guidance; clip, Adam (cosine)
//! eta <- clip(eta + eta_lr clip(bc' - b, -1, 1), eta_min, eta_max)
//! every `actor_ema_every` steps once more than `actor_ema_start` steps are done:
//!     actor_tar <- tau actor + (1 - tau) actor_tar
//! ```
//!
//! When every mask of a batch is 0 the target is y = r whatever the next
//! actions are, so they are not sampled (exact).
//!
//! The no-gradient work (target sampling and values, q_norm, g, acting),
//! the critic members' backward and the denoised chain go through the
//! agent's [`Engine`], the one place that chooses the fused tape-free
//! paths or the simple reference ones; the code here is the equations in
//! order.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::config::{DacConfig, EtaUpdate, Guidance, QTarget, SampleReduce};
use super::engine::Engine;
use super::nets::{Actor, Critic, mean_of};
use super::sampler::{ChainNoise, Guide, SamplerOpts};
use super::schedule::NoiseSchedule;
use crate::autograd::Tape;
use crate::nn::ParamSet;
use crate::nn::optim::{Adam, AdamState, Schedule, clip_by_global_norm, polyak_update};
use crate::runtime::FlushDenormals;
use crate::tensor::{Float, Rng, Tensor};

use crate::data::Batch;

/// Training statistics of one step, like the official logs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StepStats {
    /// mean_{h, batch} (Q_h(s, a) - y)^2 before the update.
    pub critic_loss: f64,
    /// mean_{h, batch} Q_h(s, a) of the online critic.
    pub q_mean: f64,
    /// mean over the batch of the ensemble's population std of Q_h(s, a).
    pub q_std: f64,
    /// Mean of the critic targets y.
    pub target_mean: f64,
    /// The noise-regression loss bc.
    pub bc_loss: f64,
    /// The guidance term's value.
    pub guidance_loss: f64,
    /// eta after this step's dual ascent.
    pub eta: f64,
    /// q_norm = mean_{h, batch} |Q_tar_h(s, a)|.
    pub q_norm: f64,
    /// mean |g| of the normalised guidance gradient.
    pub grad_abs_mean: f64,
    /// Global gradient norm of the critic before clipping.
    pub critic_grad_norm: f64,
    /// Global gradient norm of the actor before clipping.
    pub actor_grad_norm: f64,
}

impl StepStats {
    /// Every statistic with its name (the `metrics.csv` column), in order.
    pub fn named(&self) -> [(&'static str, f64); 11] {
        [
            ("critic_loss", self.critic_loss),
            ("q_mean", self.q_mean),
            ("q_std", self.q_std),
            ("target_mean", self.target_mean),
            ("bc_loss", self.bc_loss),
            ("guidance_loss", self.guidance_loss),
            ("eta", self.eta),
            ("q_norm", self.q_norm),
            ("grad_abs_mean", self.grad_abs_mean),
            ("critic_grad_norm", self.critic_grad_norm),
            ("actor_grad_norm", self.actor_grad_norm),
        ]
    }

    /// Whether every statistic is finite (the divergence guard).
    pub fn all_finite(&self) -> bool {
        self.named().iter().all(|(_, v)| v.is_finite())
    }
}

/// The whole state of a DAC learner: networks, targets, optimiser moments,
/// eta, the step counter and the RNG. Serialising it and loading it back
/// resumes training bit-exactly.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(bound = "T: Float")]
pub struct Agent<T> {
    /// The settings.
    pub cfg: DacConfig,
    /// The online actor eps_theta.
    pub actor: Actor<T>,
    /// The actor target (used for critic targets).
    pub actor_tar: Actor<T>,
    /// The online critic ensemble.
    pub critic: Critic<T>,
    /// The critic target ensemble (guidance, q_norm, acting).
    pub critic_tar: Critic<T>,
    /// Adam moments of the actor.
    pub actor_opt: AdamState<T>,
    /// Adam moments of the critic.
    pub critic_opt: AdamState<T>,
    /// The current eta.
    pub eta: f64,
    /// Training steps taken.
    pub step: u64,
    /// The training RNG.
    pub rng: Rng,
    /// Which paths the no-gradient work takes, and their buffers: a
    /// run-time engine, not saved (a loaded agent takes the fused paths).
    #[serde(skip)]
    pub engine: Engine<T>,
}

/// A check of the settings failed.
#[derive(Debug)]
pub struct ConfigError(pub String);

impl std::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ConfigError {}

impl<T: Float> Agent<T> {
    /// A fresh learner: networks from `seed`, targets equal to them.
    pub fn new(cfg: DacConfig, seed: u64) -> Result<Self, ConfigError> {
        cfg.validate().map_err(ConfigError)?;
        let mut rng = Rng::new(seed);
        let mut init = rng.fork();
        let actor = Actor::new(&cfg, &mut init);
        let critic = Critic::new(&cfg, &mut init);
        let actor_opt = Self::adam(&cfg, cfg.actor_lr).init(&actor.shapes());
        let critic_opt = Self::adam(&cfg, cfg.critic_lr).init(&critic.shapes());
        Ok(Agent {
            eta: cfg.eta,
            actor_tar: actor.clone(),
            critic_tar: critic.clone(),
            actor,
            critic,
            actor_opt,
            critic_opt,
            step: 0,
            rng,
            cfg,
            engine: Engine::default(),
        })
    }

    fn adam(cfg: &DacConfig, lr: f64) -> Adam {
        Adam::new(if cfg.cosine_decay {
            Schedule::Cosine {
                lr,
                decay_steps: cfg.total_steps,
            }
        } else {
            Schedule::Constant { lr }
        })
    }

    /// The noise schedule of the settings.
    pub fn schedule(&self) -> NoiseSchedule {
        NoiseSchedule::new(self.cfg.schedule, self.cfg.diffusion_steps)
    }

    /// The sampler settings.
    pub fn sampler_opts(&self) -> SamplerOpts {
        SamplerOpts {
            kind: self.cfg.sampler,
            clip: self.cfg.clip_sample,
            temperature: self.cfg.temperature,
        }
    }

    /// One training step: critic, then actor, with the step's random
    /// draws from the agent's generator ([`Self::draw_step`]).
    pub fn update(&mut self, batch: &Batch<T>) -> StepStats {
        let draws = self.draw_step(batch);
        self.update_drawn(batch, &draws)
    }

    /// The random draws of one training step on `batch`, from the agent's
    /// generator in the order the step uses them: the target sampler's
    /// chain noise (none when every mask is 0), `rand_convex`'s ensemble
    /// weights, the actor's `t` and `eps`, then the `denoised` chain's
    /// generator.
    pub fn draw_step(&mut self, batch: &Batch<T>) -> StepDraws<T> {
        let b = batch.s.rows();
        let target = (!batch.mask.data().iter().all(|&m| m == T::ZERO)).then(|| {
            ChainNoise::draw(
                b * self.cfg.n_q,
                self.cfg.act_dim,
                &self.schedule(),
                self.cfg.sampler,
                &mut self.rng,
            )
        });
        let convex_weights = match (&target, self.cfg.q_target) {
            (Some(_), QTarget::RandConvex) => (0..b * self.cfg.ensemble)
                .map(|_| self.rng.uniform01())
                .collect(),
            _ => Vec::new(),
        };
        let actor = self.draw_actor_inputs(&batch.a);
        let chain_rng = self.rng.fork();
        StepDraws {
            target,
            convex_weights,
            actor,
            chain_rng,
        }
    }

    /// One training step on `batch` with the random draws `draws` (those
    /// of [`Self::draw_step`], or another learner's, which is how a step is
    /// compared with the authors' code).
    pub fn update_drawn(&mut self, batch: &Batch<T>, draws: &StepDraws<T>) -> StepStats {
        let _ftz = FlushDenormals::new();
        let mut st = StepStats::default();
        self.update_critic(batch, draws, &mut st);
        self.update_actor(batch, draws, &mut st);
        self.step += 1;
        st
    }

    /// The critic targets y (B x 1) from the target networks, with the
    /// target sampler's noise and `rand_convex`'s weights of `draws`.
    pub fn critic_target(&self, batch: &Batch<T>, draws: &StepDraws<T>) -> Tensor<T> {
        let b = batch.s.rows();
        let mut y = batch.r.clone();
        let Some(noise) = &draws.target else {
            return y;
        };
        let nq = self.cfg.n_q;
        let sched = self.schedule();
        let opts = self.sampler_opts();
        let e = &self.engine;
        let a2 = e.sample_repeated_with(&self.actor_tar, &sched, &batch.s2, nq, opts, noise);
        let qs = e.q_values(&self.critic_tar, &batch.s2, &a2);
        // v[h][i]: reduce over the N_q samples of row i (rows k * B + i).
        let v: Vec<Vec<f64>> = qs
            .iter()
            .map(|q| reduce_samples(q, nq, self.cfg.sample_reduce))
            .collect();
        let h = v.len();
        for i in 0..b {
            let vals: Vec<f64> = v.iter().map(|vh| vh[i]).collect();
            let w = draws.convex_weights.get(i * h..(i + 1) * h).unwrap_or(&[]);
            let vi = reduce_ensemble_with(&vals, self.cfg.q_target, self.cfg.rho, w);
            let yi =
                batch.r.get(i, 0).to_f64() + self.cfg.gamma * batch.mask.get(i, 0).to_f64() * vi;
            y.set(i, 0, T::from_f64(yi));
        }
        y
    }

    fn update_critic(&mut self, batch: &Batch<T>, draws: &StepDraws<T>, st: &mut StepStats) {
        let y = self.critic_target(batch, draws);
        let h = self.critic.len();
        let x = Tensor::hcat(&[&batch.s, &batch.a]);
        // Each member's (Q_h - y)^2 / H on its own, in parallel: the loss
        // is a sum over members, so the gradients are independent.
        let per: Vec<(f64, Tensor<T>, Vec<Tensor<T>>)> = self
            .critic
            .ens
            .members
            .par_iter()
            .map(|m| self.engine.critic_member_step(m, &x, &y, h))
            .collect();
        st.critic_loss = per.iter().map(|p| p.0).sum();
        let qvals: Vec<Tensor<T>> = per.iter().map(|p| p.1.clone()).collect();
        let mut g: Vec<Tensor<T>> = per.into_iter().flat_map(|p| p.2).collect();
        st.critic_grad_norm = clip_by_global_norm(&mut g, self.cfg.grad_clip);
        Self::adam(&self.cfg, self.cfg.critic_lr).step(
            &mut self.critic_opt,
            self.critic.params_mut(),
            &g,
        );
        polyak_update(
            self.critic_tar.params_mut(),
            self.critic.params(),
            self.cfg.tau,
        );

        let (qm, qs) = ensemble_mean_std(&qvals);
        st.q_mean = qm;
        st.q_std = qs;
        st.target_mean = y.mean().to_f64();
    }

    /// Draws the actor step's diffusion inputs for actions `a`
    /// ([`draw_actor_inputs`] from the agent's RNG).
    pub fn draw_actor_inputs(&mut self, a: &Tensor<T>) -> ActorInputs<T> {
        draw_actor_inputs(&self.schedule(), a, &mut self.rng)
    }

    /// The actor's loss eta bc + guidance at the current parameters and its
    /// gradient with respect to the actor's parameters (the critic target
    /// only supplies constants: g, q_norm, and for `denoised` a critic
    /// whose weights need no gradient). `chain_rng` draws the `denoised`
    /// sampling chain's noise.
    pub fn actor_loss(
        &self,
        batch: &Batch<T>,
        inp: &ActorInputs<T>,
        chain_rng: &mut Rng,
    ) -> ActorLoss<T> {
        let cfg = &self.cfg;
        let sched = self.schedule();
        let (b, d) = batch.a.shape();
        let tf: Vec<f64> = inp.t.iter().map(|&t| t as f64).collect();

        let q_data = self.engine.q_values(&self.critic_tar, &batch.s, &batch.a);
        let q_norm = q_data
            .iter()
            .map(|q| q.data().iter().map(|v| v.to_f64().abs()).sum::<f64>())
            .sum::<f64>()
            / (q_data.len() * b) as f64;
        let norm = 1.0 / (q_norm + 1e-6);

        // g: the input gradient of the mean target ensemble at x_t, normalised;
        // the soft term's constant is sqrt(1 - abar_t) g.
        let mut grad_abs_mean = 0.0;
        let coef = match cfg.guidance {
            Guidance::Soft | Guidance::Hard => {
                let (mut g, _) =
                    self.engine
                        .mean_q_input_grad(&self.critic_tar, &batch.s, &inp.x_t);
                g.scale_inplace(T::from_f64(norm));
                grad_abs_mean =
                    g.data().iter().map(|v| v.to_f64().abs()).sum::<f64>() / g.len() as f64;
                if cfg.guidance == Guidance::Soft {
                    for i in 0..b {
                        let c = T::from_f64((1.0 - sched.alpha_bar[inp.t[i]]).sqrt());
                        for j in 0..d {
                            g.set(i, j, g.get(i, j) * c);
                        }
                    }
                }
                Some(g)
            }
            Guidance::Denoised | Guidance::None => None,
        };

        let mut tape = Tape::new();
        let sv = tape.leaf_ref(&batch.s, false);
        let xv = tape.leaf_ref(&inp.x_t, false);
        let ev = tape.leaf_ref(&inp.eps, false);
        let vars = self.actor.bind(&mut tape, true);
        let p = self.actor.apply(&mut tape, sv, xv, &tf, &vars);
        let diff = tape.sub(p, ev);
        let sq = tape.square(diff);
        let bc = tape.mean(sq);
        let guidance = match (&coef, cfg.guidance) {
            (Some(c), _) => {
                let cv = tape.leaf_ref(c, false);
                let gp = tape.mul(cv, p);
                Some(tape.mean(gp))
            }
            _ => None,
        };
        let bc_term = tape.scale(bc, self.eta);
        let loss = match guidance {
            Some(gd) => tape.add(bc_term, gd),
            None => bc_term,
        };
        let mut g = tape.backward(loss);
        let mut grads = g.take_or_zeros(&vars, &self.actor.shapes());
        let mut guidance = guidance.map_or(0.0, |g| tape.value(g).get(0, 0).to_f64());
        if cfg.guidance == Guidance::Denoised {
            let (value, chain_grads) = self.denoised_guidance(&batch.s, norm, chain_rng);
            guidance = value;
            for (g, c) in grads.iter_mut().zip(&chain_grads) {
                T::k_add_assign(g.data_mut(), c.data());
            }
        }
        let bc = tape.value(bc).get(0, 0).to_f64();
        ActorLoss {
            bc,
            guidance,
            total: self.eta * bc + guidance,
            q_norm,
            grad_abs_mean,
            grads,
        }
    }

    /// The `denoised` guidance -mean_h Q_tar_h(s, a0) / (q_norm + 1e-6), a0
    /// sampled by the online actor, and its gradient through the whole chain.
    /// The differentiated chain always clips x0_hat to [-1, 1] at every step,
    /// whatever `clip_sample` says (docs/ALGORITHM.md section 4, as the
    /// authors' code does); `clip_sample` governs targets and acting only.
    ///
    /// The chain's noise is drawn first; the batch is then cut into two row
    /// halves whose chains run separately (in parallel when a core is free)
    /// and whose gradients are summed in a fixed order, so the result does
    /// not depend on the thread count. The fused paths run the tape-free
    /// chain of [`denoised`]; the reference paths the chain on a tape.
    fn denoised_guidance(&self, s: &Tensor<T>, norm: f64, rng: &mut Rng) -> (f64, Vec<Tensor<T>>) {
        let sched = self.schedule();
        let opts = SamplerOpts {
            clip: true,
            ..self.sampler_opts()
        };
        let b = s.rows();
        let noise = ChainNoise::draw(b, self.cfg.act_dim, &sched, opts.kind, rng);
        let scale = -norm / b as f64;
        let part = |lo: usize, hi: usize| -> (f64, Vec<Tensor<T>>) {
            let s_part = s.rows_range(lo, hi);
            let noise_part = noise.rows(lo, hi);
            self.engine.denoised(
                &self.actor,
                &self.critic_tar,
                &sched,
                &s_part,
                opts,
                &noise_part,
                scale,
            )
        };
        let half = b / 2;
        if half == 0 {
            return part(0, b);
        }
        let ((v1, mut g1), (v2, g2)) = rayon::join(|| part(0, half), || part(half, b));
        for (a, c) in g1.iter_mut().zip(&g2) {
            T::k_add_assign(a.data_mut(), c.data());
        }
        (v1 + v2, g1)
    }

    fn update_actor(&mut self, batch: &Batch<T>, draws: &StepDraws<T>, st: &mut StepStats) {
        let inp = &draws.actor;
        let mut chain_rng = draws.chain_rng.clone();
        let ActorLoss {
            bc,
            guidance,
            q_norm,
            grad_abs_mean,
            mut grads,
            ..
        } = self.actor_loss(batch, inp, &mut chain_rng);
        st.bc_loss = bc;
        st.guidance_loss = guidance;
        st.q_norm = q_norm;
        st.grad_abs_mean = grad_abs_mean;
        let cfg = self.cfg.clone();
        st.actor_grad_norm = clip_by_global_norm(&mut grads, cfg.grad_clip);
        Self::adam(&cfg, cfg.actor_lr).step(&mut self.actor_opt, self.actor.params_mut(), &grads);

        // Dual ascent on eta.
        if cfg.eta_lr > 0.0 {
            let bc_prime = match cfg.eta_update {
                EtaUpdate::PreUpdate => bc,
                EtaUpdate::PostUpdate => {
                    let tf: Vec<f64> = inp.t.iter().map(|&t| t as f64).collect();
                    self.bc_loss(&batch.s, &inp.x_t, &tf, &inp.eps)
                }
            };
            self.eta = dual_ascent(self.eta, bc_prime, &cfg);
        }
        st.eta = self.eta;

        // Actor target: every `actor_ema_every` steps once more than `actor_ema_start` are done
        // (`self.step` counts the steps completed before this one).
        if self.step > cfg.actor_ema_start && self.step.is_multiple_of(cfg.actor_ema_every) {
            polyak_update(self.actor_tar.params_mut(), self.actor.params(), cfg.tau);
        }
    }

    /// The noise-regression loss mean (eps_theta(s, x_t, t) - eps)^2 under
    /// the current online actor.
    pub fn bc_loss(&self, s: &Tensor<T>, x_t: &Tensor<T>, t: &[f64], eps: &Tensor<T>) -> f64 {
        let mut tape = Tape::new();
        let sv = tape.leaf_ref(s, false);
        let xv = tape.leaf_ref(x_t, false);
        let (p, _) = self.actor.forward_tape(&mut tape, sv, xv, t, false);
        let pv = tape.value(p);
        pv.data()
            .iter()
            .zip(eps.data())
            .map(|(a, b)| (a.to_f64() - b.to_f64()).powi(2))
            .sum::<f64>()
            / pv.len() as f64
    }

    /// Actions for a batch of states (N x obs): N_a candidates each from the
    /// online actor, scored by the mean target Q; the argmax, or a softmax
    /// draw at `act_temperature > 0`. Not clipped (the environment clips).
    pub fn act(&self, states: &Tensor<T>, rng: &mut Rng) -> Tensor<T> {
        let _ftz = FlushDenormals::new();
        let n = states.rows();
        let na = self.cfg.n_a;
        let sched = self.schedule();
        let opts = self.sampler_opts();
        let guide = self.cfg.guided_sampling.then_some(Guide {
            critic: &self.critic_tar,
            eta: self.eta,
        });
        let cands = self
            .engine
            .sample_repeated(&self.actor, &sched, states, na, opts, rng, guide);
        if na == 1 {
            return cands;
        }
        let q = mean_of(&self.engine.q_values(&self.critic_tar, states, &cands));
        let d = cands.cols();
        let mut out = Tensor::zeros(n, d);
        for i in 0..n {
            let qs: Vec<f64> = (0..na).map(|k| q.get(k * n + i, 0).to_f64()).collect();
            let k = choose_candidate(&qs, self.cfg.act_temperature, rng);
            for j in 0..d {
                out.set(i, j, cands.get(k * n + i, j));
            }
        }
        out
    }
}

/// Draws the diffusion inputs of a noise-regression step for actions `a`:
/// t ~ U{1..T} per row, eps ~ N(0, I), x_t = sqrt(abar_t) a + sqrt(1 - abar_t) eps
/// (t for every row first, then eps).
pub fn draw_actor_inputs<T: Float>(
    sched: &NoiseSchedule,
    a: &Tensor<T>,
    rng: &mut Rng,
) -> ActorInputs<T> {
    let (b, d) = a.shape();
    let t: Vec<usize> = (0..b).map(|_| 1 + rng.below(sched.steps)).collect();
    let eps = Tensor::<T>::randn(b, d, rng);
    actor_inputs(sched, a, t, eps)
}

/// The diffusion inputs of actions `a` for given `t` (1..=T per row) and
/// `eps`: x_t = sqrt(abar_t) a + sqrt(1 - abar_t) eps.
pub fn actor_inputs<T: Float>(
    sched: &NoiseSchedule,
    a: &Tensor<T>,
    t: Vec<usize>,
    eps: Tensor<T>,
) -> ActorInputs<T> {
    let (b, d) = a.shape();
    let x_t = Tensor::from_fn(b, d, |i, j| {
        let ab = sched.alpha_bar[t[i]];
        T::from_f64(ab.sqrt() * a.get(i, j).to_f64() + (1.0 - ab).sqrt() * eps.get(i, j).to_f64())
    });
    ActorInputs { t, eps, x_t }
}

/// The random draws of one training step ([`Agent::draw_step`]).
#[derive(Clone, Debug)]
pub struct StepDraws<T> {
    /// The target sampler's chain noise for the `B N_q` next actions (row
    /// `k B + i` is next state `i`); `None` when every mask is 0 (`y = r`).
    pub target: Option<ChainNoise<T>>,
    /// `rand_convex`'s weights `u_h ~ U(0, 1)`, `H` per transition
    /// (transition-major); empty for the other rules.
    pub convex_weights: Vec<f64>,
    /// The actor step's `t`, `eps` and `x_t`.
    pub actor: ActorInputs<T>,
    /// The generator of the `denoised` guidance chain's noise.
    pub chain_rng: Rng,
}

/// The diffusion inputs of one actor step.
#[derive(Clone, Debug)]
pub struct ActorInputs<T> {
    /// The diffusion step of each row, 1..=T.
    pub t: Vec<usize>,
    /// The noise, B x d.
    pub eps: Tensor<T>,
    /// x_t = sqrt(abar_t) a + sqrt(1 - abar_t) eps.
    pub x_t: Tensor<T>,
}

/// The actor's loss terms and gradient.
#[derive(Clone, Debug)]
pub struct ActorLoss<T> {
    /// The noise-regression loss bc.
    pub bc: f64,
    /// The guidance term.
    pub guidance: f64,
    /// eta bc + guidance.
    pub total: f64,
    /// q_norm.
    pub q_norm: f64,
    /// mean |g| (0 for `denoised` and `none`).
    pub grad_abs_mean: f64,
    /// d total / d actor parameters, in [`ParamSet::params`] order.
    pub grads: Vec<Tensor<T>>,
}

/// One dual-ascent step: clip(eta + eta_lr clip(bc' - b, -1, 1), eta_min, eta_max).
pub fn dual_ascent(eta: f64, bc_prime: f64, cfg: &DacConfig) -> f64 {
    let step = (bc_prime - cfg.bc_threshold).clamp(-1.0, 1.0);
    (eta + cfg.eta_lr * step).clamp(cfg.eta_min, cfg.eta_max)
}

/// Picks a candidate: the argmax of `q` at temperature 0 (first on ties),
/// otherwise a draw from softmax(z / temperature) with z the candidates'
/// standardised values (q - mean) / (std + 1e-6).
pub fn choose_candidate(q: &[f64], temperature: f64, rng: &mut Rng) -> usize {
    if temperature <= 0.0 {
        let mut best = 0;
        for (k, &v) in q.iter().enumerate() {
            if v > q[best] {
                best = k;
            }
        }
        return best;
    }
    let n = q.len() as f64;
    let mean = q.iter().sum::<f64>() / n;
    let std = (q.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt();
    let z: Vec<f64> = q
        .iter()
        .map(|v| (v - mean) / (std + 1e-6) / temperature)
        .collect();
    let zmax = z.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let w: Vec<f64> = z.iter().map(|v| (v - zmax).exp()).collect();
    let total: f64 = w.iter().sum();
    let mut u = rng.uniform01() * total;
    for (k, wk) in w.iter().enumerate() {
        if u < *wk {
            return k;
        }
        u -= wk;
    }
    q.len() - 1
}

/// Reduces a member's values at the N_q samples of each next state, laid out
/// as rows `k * B + i` (sample k of state i), to one value per state.
pub fn reduce_samples<T: Float>(q: &Tensor<T>, nq: usize, how: SampleReduce) -> Vec<f64> {
    let b = q.rows() / nq;
    (0..b)
        .map(|i| {
            let it = (0..nq).map(|k| q.get(k * b + i, 0).to_f64());
            match how {
                SampleReduce::Mean => it.sum::<f64>() / nq as f64,
                SampleReduce::Max => it.fold(f64::NEG_INFINITY, f64::max),
            }
        })
        .collect()
}

/// Reduces the H target values of one transition (section 4, critic 3).
pub fn reduce_ensemble(v: &[f64], how: QTarget, rho: f64, rng: &mut Rng) -> f64 {
    let w: Vec<f64> = match how {
        QTarget::RandConvex => v.iter().map(|_| rng.uniform01()).collect(),
        _ => Vec::new(),
    };
    reduce_ensemble_with(v, how, rho, &w)
}

/// [`reduce_ensemble`] with `rand_convex`'s weights `u_h` given (unused by
/// the other rules).
pub fn reduce_ensemble_with(v: &[f64], how: QTarget, rho: f64, u: &[f64]) -> f64 {
    let h = v.len() as f64;
    let min = v.iter().cloned().fold(f64::INFINITY, f64::min);
    let max = v.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    match how {
        QTarget::Lcb => {
            let mean = v.iter().sum::<f64>() / h;
            let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / h;
            mean - rho * var.sqrt()
        }
        QTarget::Min => min,
        QTarget::Convex => rho * min + (1.0 - rho) * max,
        QTarget::RandConvex => {
            let total: f64 = u.iter().sum();
            v.iter().zip(u).map(|(x, w)| x * w).sum::<f64>() / total
        }
    }
}

/// (mean over members and rows, mean over rows of the members' population std).
fn ensemble_mean_std<T: Float>(qs: &[Tensor<T>]) -> (f64, f64) {
    let m = mean_of(qs);
    let rows = m.rows();
    let h = qs.len() as f64;
    let mut std_sum = 0.0;
    for i in 0..rows {
        let mu = m.get(i, 0).to_f64();
        let var = qs
            .iter()
            .map(|q| (q.get(i, 0).to_f64() - mu).powi(2))
            .sum::<f64>()
            / h;
        std_sum += var.sqrt();
    }
    (m.mean().to_f64(), std_sum / rows as f64)
}
