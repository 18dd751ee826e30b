//! Plain diffusion behaviour cloning (docs/ALGORITHM.md section 8): the
//! bandit's behaviour-cloning learner, an actor eps_theta trained by noise
//! regression alone, with no critic, no eta and no dual ascent:
//!
//! ```text
//! t ~ U{1..T}, eps ~ N(0, I), x_t = sqrt(abar_t) a + sqrt(1 - abar_t) eps
//! L_bc = mean_batch sum_{j=1..d} (eps_theta(s, x_t, t)_j - eps_j)^2
//! ```
//!
//! (summed over the action dimensions, so d times the mean the DAC actor's
//! bc term uses), clipped to global norm `grad_clip`, Adam with the cosine
//! decay over `total_steps`. Samples come from the sampler of section 3 with
//! the settings' clipping and temperature.

use super::agent::draw_actor_inputs;
use super::config::DacConfig;
use super::nets::Actor;
use super::sampler::{SamplerOpts, sample};
use super::schedule::NoiseSchedule;
use crate::autograd::Tape;
use crate::nn::ParamSet;
use crate::nn::optim::{Adam, AdamState, Schedule, clip_by_global_norm};
use crate::runtime::FlushDenormals;
use crate::tensor::{Float, Rng, Tensor};

/// A diffusion behaviour-cloning learner: the actor, its Adam moments and
/// the training RNG. Of [`DacConfig`] it uses the network and diffusion
/// sizes, `actor_lr`, `cosine_decay`, `total_steps`, `grad_clip` and the
/// sampler settings.
#[derive(Clone, Debug, PartialEq)]
pub struct DiffusionBc<T> {
    /// The settings.
    pub cfg: DacConfig,
    /// The noise-prediction network eps_theta.
    pub actor: Actor<T>,
    /// Adam moments.
    pub opt: AdamState<T>,
    /// Training steps taken.
    pub step: u64,
    /// The training RNG.
    pub rng: Rng,
}

impl<T: Float> DiffusionBc<T> {
    /// A fresh learner with its actor initialised from `seed`.
    pub fn new(cfg: DacConfig, seed: u64) -> Result<Self, String> {
        cfg.validate()?;
        let mut rng = Rng::new(seed);
        let mut init = rng.fork();
        let actor = Actor::new(&cfg, &mut init);
        let opt = Self::adam(&cfg).init(&actor.shapes());
        Ok(DiffusionBc {
            cfg,
            actor,
            opt,
            step: 0,
            rng,
        })
    }

    fn adam(cfg: &DacConfig) -> Adam {
        Adam::new(if cfg.cosine_decay {
            Schedule::Cosine {
                lr: cfg.actor_lr,
                decay_steps: cfg.total_steps,
            }
        } else {
            Schedule::Constant { lr: cfg.actor_lr }
        })
    }

    /// The noise schedule of the settings.
    pub fn schedule(&self) -> NoiseSchedule {
        NoiseSchedule::new(self.cfg.schedule, self.cfg.diffusion_steps)
    }

    /// L_bc at the current parameters for states `s`, diffusion steps `t`,
    /// noisy actions `x_t` and noise `eps`, and its gradient with respect
    /// to the actor's parameters.
    pub fn loss(
        &self,
        s: &Tensor<T>,
        t: &[usize],
        x_t: &Tensor<T>,
        eps: &Tensor<T>,
    ) -> (f64, Vec<Tensor<T>>) {
        let tf: Vec<f64> = t.iter().map(|&t| t as f64).collect();
        let mut tape = Tape::new();
        let sv = tape.leaf_ref(s, false);
        let xv = tape.leaf_ref(x_t, false);
        let ev = tape.leaf_ref(eps, false);
        let vars = self.actor.bind(&mut tape, true);
        let p = self.actor.apply(&mut tape, sv, xv, &tf, &vars);
        let diff = tape.sub(p, ev);
        let sq = tape.square(diff);
        let mean = tape.mean(sq);
        // mean over batch of the sum over d = d x the mean over all entries.
        let loss = tape.scale(mean, eps.cols() as f64);
        let mut g = tape.backward(loss);
        let value = tape.value(loss).get(0, 0).to_f64();
        (value, g.take_or_zeros(&vars, &self.actor.shapes()))
    }

    /// One training step on states `s` with behaviour actions `a`; returns
    /// the loss before the update.
    pub fn update(&mut self, s: &Tensor<T>, a: &Tensor<T>) -> f64 {
        let _ftz = FlushDenormals::new();
        let inp = draw_actor_inputs(&self.schedule(), a, &mut self.rng);
        let (value, mut grads) = self.loss(s, &inp.t, &inp.x_t, &inp.eps);
        clip_by_global_norm(&mut grads, self.cfg.grad_clip);
        Self::adam(&self.cfg).step(&mut self.opt, self.actor.params_mut(), &grads);
        self.step += 1;
        value
    }

    /// One action per row of `states`, sampled by the actor.
    pub fn act(&self, states: &Tensor<T>, rng: &mut Rng) -> Tensor<T> {
        let _ftz = FlushDenormals::new();
        let opts = SamplerOpts {
            kind: self.cfg.sampler,
            clip: self.cfg.clip_sample,
            temperature: self.cfg.temperature,
        };
        sample(&self.actor, &self.schedule(), states, opts, rng, None)
    }
}
