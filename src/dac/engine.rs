//! The fused-or-reference dispatcher of a DAC step's no-gradient work:
//! [`Engine`] picks, for each piece (sampling repeated states, the
//! ensemble's values, the guidance gradient, a critic member's step, the
//! `denoised` chain), the tape-free path of [`super::fused`] /
//! [`super::denoised`] or the simple path it replaces ([`Paths`]); both
//! leaves stay free of each other.

use super::denoised::{CriticGrad, chain_value_and_grad, chain_value_and_grad_tape};
use super::fused::{self, Workspaces, fusable};
use super::nets::{Actor, Critic};
use super::sampler::{ChainNoise, SamplerOpts};
use super::schedule::NoiseSchedule;
use crate::nn::Mlp;
use crate::tensor::{Float, Rng, Tensor};

/// Which implementation of the no-gradient work an agent uses.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Paths {
    /// The fused, tape-free paths of this module (the default).
    #[default]
    Fused,
    /// The simple paths: concatenated inputs, repeated rows, the tape for
    /// the guidance gradient. The oracle in tests.
    Reference,
}

/// The one place that chooses between the fused paths of [`super::fused`]
/// and the simple ones ([`Paths`]) for each piece of no-gradient (or
/// tape-free) work of a DAC step and of acting, and owns the fused paths'
/// [`Workspaces`]. A run-time engine: not part of an agent's saved state
/// (a clone or a loaded agent gets a fresh one on the fused paths).
#[derive(Debug, Default)]
pub struct Engine<T> {
    /// Fused or reference paths.
    pub paths: Paths,
    /// The fused paths' buffers.
    pub ws: Workspaces<T>,
}

impl<T> Clone for Engine<T> {
    fn clone(&self) -> Self {
        Engine {
            paths: self.paths,
            ws: Workspaces::default(),
        }
    }
}

impl<T> PartialEq for Engine<T> {
    /// Engines never make two agents differ.
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

impl<T: Float> Engine<T> {
    /// Whether `actor` takes the fused paths.
    pub fn fuses_actor(&self, actor: &Actor<T>) -> bool {
        self.paths == Paths::Fused && fusable(&actor.net)
    }

    /// Whether `critic` takes the fused paths.
    pub fn fuses_critic(&self, critic: &Critic<T>) -> bool {
        self.paths == Paths::Fused && critic.ens.members.iter().all(fusable)
    }

    /// `reps` actions per state of `s` from `actor` (rows k B + i for state
    /// i), equal on both paths to sampling repeat(`s`, reps).
    #[allow(clippy::too_many_arguments)]
    pub fn sample_repeated(
        &self,
        actor: &Actor<T>,
        sched: &NoiseSchedule,
        s: &Tensor<T>,
        reps: usize,
        opts: SamplerOpts,
        rng: &mut Rng,
        guide: Option<super::sampler::Guide<'_, T>>,
    ) -> Tensor<T> {
        if guide.is_none() {
            let noise = super::sampler::ChainNoise::draw(
                s.rows() * reps,
                actor.act_dim(),
                sched,
                opts.kind,
                rng,
            );
            return self.sample_repeated_with(actor, sched, s, reps, opts, &noise);
        }
        super::sampler::sample(actor, sched, &s.repeat_rows(reps), opts, rng, guide)
    }

    /// [`Self::sample_repeated`] without guidance, with the chain's noise
    /// given (as [`super::sampler::ChainNoise::draw`] draws it for `B reps`
    /// rows).
    pub fn sample_repeated_with(
        &self,
        actor: &Actor<T>,
        sched: &NoiseSchedule,
        s: &Tensor<T>,
        reps: usize,
        opts: SamplerOpts,
        noise: &super::sampler::ChainNoise<T>,
    ) -> Tensor<T> {
        if self.fuses_actor(actor) {
            return fused::sample_repeated_with(actor, sched, s, reps, opts, noise, &self.ws);
        }
        super::sampler::sample_given(actor, sched, &s.repeat_rows(reps), opts, noise, None)
    }

    /// Q_h(s_i, a_r) for every member, `a` holding rows k B + i for state i.
    pub fn q_values(&self, critic: &Critic<T>, s: &Tensor<T>, a: &Tensor<T>) -> Vec<Tensor<T>> {
        if self.fuses_critic(critic) {
            return fused::q_values_repeated(critic, s, a, &self.ws);
        }
        critic.q_values(&s.repeat_rows(a.rows() / s.rows()), a)
    }

    /// d/dx of sum_rows mean_h Q_h(s, x), and the members' values at x.
    pub fn mean_q_input_grad(
        &self,
        critic: &Critic<T>,
        s: &Tensor<T>,
        x: &Tensor<T>,
    ) -> (Tensor<T>, Vec<Tensor<T>>) {
        if self.fuses_critic(critic) {
            return fused::mean_q_input_grad(critic, s, x, &self.ws);
        }
        critic.mean_q_input_grad(s, x)
    }

    /// One critic member's share mean_batch (Q_h(x) - y)^2 / H of the
    /// critic loss, its values and its parameter gradient: the tape-free
    /// pass of [`crate::nn::backprop`] (dL/dQ = 2 (Q - y) / (B H)) or the tape.
    pub fn critic_member_step(
        &self,
        m: &Mlp<T>,
        x: &Tensor<T>,
        y: &Tensor<T>,
        h: usize,
    ) -> (f64, Tensor<T>, Vec<Tensor<T>>) {
        if self.paths == Paths::Fused && fusable(m) {
            let mut cache = crate::nn::MlpCache::default();
            m.forward_cached(x, &mut cache);
            let q = cache.out.clone();
            let bh = (q.rows() * h) as f64;
            let mut g = Tensor::zeros(q.rows(), 1);
            let mut sum = 0.0;
            for ((gi, &qi), &yi) in g.data_mut().iter_mut().zip(q.data()).zip(y.data()) {
                let d = qi - yi;
                sum += d.to_f64() * d.to_f64();
                *gi = d * T::from_f64(2.0 / bh);
            }
            let (grads, _) = m.backward_cached(&mut cache, &g, false);
            return (sum / bh, q, grads);
        }
        use crate::nn::ParamSet;
        let mut tape = crate::autograd::Tape::new();
        let xv = tape.leaf_ref(x, false);
        let yv = tape.leaf_ref(y, false);
        let (q, vars) = m.forward_tape(&mut tape, xv, true);
        let d = tape.sub(q, yv);
        let sq = tape.square(d);
        let mse = tape.mean(sq);
        let loss = tape.scale(mse, 1.0 / h as f64);
        let mut g = tape.backward(loss);
        (
            tape.value(loss).get(0, 0).to_f64(),
            tape.value(q).clone(),
            g.take_or_zeros(&vars, &m.shapes()),
        )
    }

    /// The `denoised` guidance of one row block: `scale * sum_rows mean_h
    /// Q_h(s, a0)` with a0 the chain of `actor` from `noise`, and its actor
    /// gradient: the tape-free chain of [`super::denoised`] or the tape.
    #[allow(clippy::too_many_arguments)]
    pub fn denoised(
        &self,
        actor: &Actor<T>,
        critic: &Critic<T>,
        sched: &NoiseSchedule,
        s: &Tensor<T>,
        opts: SamplerOpts,
        noise: &ChainNoise<T>,
        scale: f64,
    ) -> (f64, Vec<Tensor<T>>) {
        if self.paths == Paths::Fused {
            let cg = if self.fuses_critic(critic) {
                CriticGrad::Fused
            } else {
                CriticGrad::Tape
            };
            return chain_value_and_grad(actor, critic, cg, sched, s, opts, noise, scale, &self.ws);
        }
        chain_value_and_grad_tape(actor, critic, sched, s, opts, noise, scale)
    }
}
