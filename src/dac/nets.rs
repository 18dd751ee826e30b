//! DAC's networks (docs/ALGORITHM.md section 2).
//!
//! - Time embedding: t -> 16 Fourier features -> 32 -> Mish -> 32 ([`TimeEmbedding`]).
//!
//! - Actor: eps_theta(s, x_t, t) = MLP(concat[s, x_t, emb(t)]), with emb the
//!   Fourier time embedding (16 features -> 32 -> Mish -> 32) and the MLP
//!   `hidden` wide, `layers` deep, Mish between layers, output d.
//! - Critic: H independent MLPs Q_h(s, a) = MLP_h(concat[s, a]) -> 1.

use serde::{Deserialize, Serialize};

use super::config::DacConfig;
use crate::autograd::{Tape, Var};
use crate::nn::{EnsembleMlp, Mlp, ParamSet, mlp_sizes};
use crate::tensor::{Float, Rng, Tensor};
use rayon::prelude::*;

/// The noise-prediction network eps_theta(s, x_t, t).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(bound = "T: Float")]
pub struct Actor<T> {
    /// The time embedding.
    pub time: TimeEmbedding<T>,
    /// The MLP on concat[s, x_t, emb(t)].
    pub net: Mlp<T>,
}

impl<T: Float> Actor<T> {
    /// A fresh actor for `cfg`'s shapes.
    pub fn new(cfg: &DacConfig, rng: &mut Rng) -> Self {
        let time = TimeEmbedding::new(rng);
        let mut net = Mlp::new(
            &mlp_sizes(
                cfg.obs_dim + cfg.act_dim + TIME_DIM,
                cfg.hidden,
                cfg.layers,
                cfg.act_dim,
            ),
            false,
            rng,
        );
        net.precision = cfg.precision;
        Actor { time, net }
    }

    /// Action size d.
    pub fn act_dim(&self) -> usize {
        self.net.out_dim()
    }

    /// Observation size.
    pub fn obs_dim(&self) -> usize {
        self.net.in_dim() - self.act_dim() - TIME_DIM
    }

    /// Puts the parameters on a tape, in [`ParamSet::params`] order.
    pub fn bind<'a>(&'a self, tape: &mut Tape<'a, T>, requires_grad: bool) -> Vec<Var> {
        let mut vars = self.time.mlp.bind(tape, requires_grad);
        vars.extend(self.net.bind(tape, requires_grad));
        vars
    }

    /// eps_theta on a tape with bound parameters: `s` (B x obs), `x`
    /// (B x d), `t` the diffusion step of each row.
    pub fn apply(&self, tape: &mut Tape<'_, T>, s: Var, x: Var, t: &[f64], vars: &[Var]) -> Var {
        let nt = self.time.mlp.params().len();
        let feats = tape.leaf(fourier_features(t), false);
        let emb = self.time.mlp.apply(tape, feats, &vars[..nt]);
        let inp = tape.concat(&[s, x, emb]);
        self.net.apply(tape, inp, &vars[nt..])
    }

    /// eps_theta on a tape with bound parameters, every row at the same
    /// step `t`: the time embedding is computed once and repeated.
    pub fn apply_same_t(
        &self,
        tape: &mut Tape<'_, T>,
        s: Var,
        x: Var,
        t: usize,
        vars: &[Var],
    ) -> Var {
        let nt = self.time.mlp.params().len();
        let feats = tape.leaf(fourier_features(&[t as f64]), false);
        let emb1 = self.time.mlp.apply(tape, feats, &vars[..nt]);
        let rows = tape.value(s).rows();
        let emb = tape.repeat_rows(emb1, rows);
        let inp = tape.concat(&[s, x, emb]);
        self.net.apply(tape, inp, &vars[nt..])
    }

    /// eps_theta on a tape; returns the prediction and the parameter leaves.
    pub fn forward_tape<'a>(
        &'a self,
        tape: &mut Tape<'a, T>,
        s: Var,
        x: Var,
        t: &[f64],
        requires_grad: bool,
    ) -> (Var, Vec<Var>) {
        let vars = self.bind(tape, requires_grad);
        (self.apply(tape, s, x, t, &vars), vars)
    }

    /// eps_theta without a tape, every row at the same step `t`.
    pub fn forward(&self, s: &Tensor<T>, x: &Tensor<T>, t: usize) -> Tensor<T> {
        let emb1 = self.time.mlp.forward(&fourier_features(&[t as f64]));
        let emb = emb1.repeat_rows(s.rows());
        self.net.forward(&Tensor::hcat(&[s, x, &emb]))
    }
}

impl<T: Float> ParamSet<T> for Actor<T> {
    fn params(&self) -> Vec<&Tensor<T>> {
        let mut p = self.time.params();
        p.extend(self.net.params());
        p
    }
    fn params_mut(&mut self) -> Vec<&mut Tensor<T>> {
        let mut p = self.time.params_mut();
        p.extend(self.net.params_mut());
        p
    }
}

/// The critic ensemble Q_h(s, a), h = 1..H.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(bound = "T: Float")]
pub struct Critic<T> {
    /// H members on concat[s, a].
    pub ens: EnsembleMlp<T>,
}

impl<T: Float> Critic<T> {
    /// A fresh ensemble for `cfg`'s shapes.
    pub fn new(cfg: &DacConfig, rng: &mut Rng) -> Self {
        let mut ens = EnsembleMlp::new(
            cfg.ensemble,
            &mlp_sizes(cfg.obs_dim + cfg.act_dim, cfg.hidden, cfg.layers, 1),
            cfg.critic_layer_norm,
            rng,
        );
        for m in &mut ens.members {
            m.precision = cfg.precision;
        }
        Critic { ens }
    }

    /// Ensemble size H.
    pub fn len(&self) -> usize {
        self.ens.len()
    }

    /// Whether the ensemble is empty.
    pub fn is_empty(&self) -> bool {
        self.ens.is_empty()
    }

    /// Every member on a tape: per-member B x 1 outputs and parameter leaves.
    pub fn forward_tape<'a>(
        &'a self,
        tape: &mut Tape<'a, T>,
        s: Var,
        a: Var,
        requires_grad: bool,
    ) -> (Vec<Var>, Vec<Var>) {
        let inp = tape.concat(&[s, a]);
        self.ens.forward_tape(tape, inp, requires_grad)
    }

    /// Q_h(s, a) for every member without a tape (B x 1 each); members run
    /// in parallel on the current rayon pool, each on its own thread, so
    /// the values do not depend on the thread count.
    pub fn q_values(&self, s: &Tensor<T>, a: &Tensor<T>) -> Vec<Tensor<T>> {
        let x = Tensor::hcat(&[s, a]);
        self.ens.members.par_iter().map(|m| m.forward(&x)).collect()
    }

    /// mean_h Q_h(s, a) per row (B x 1).
    pub fn mean_q(&self, s: &Tensor<T>, a: &Tensor<T>) -> Tensor<T> {
        mean_of(&self.q_values(s, a))
    }

    /// The input gradient d/da of sum_rows mean_h Q_h(s, a), i.e. each
    /// row's gradient of its own mean Q, with no weight gradient computed;
    /// also returns the per-member values at `a`. Each member runs forward
    /// and input-only backward on its own tape (in parallel); the member
    /// gradients are averaged in member order.
    pub fn mean_q_input_grad(&self, s: &Tensor<T>, a: &Tensor<T>) -> (Tensor<T>, Vec<Tensor<T>>) {
        let x = Tensor::hcat(&[s, a]);
        let obs = s.cols();
        let per: Vec<(Tensor<T>, Tensor<T>)> = self
            .ens
            .members
            .par_iter()
            .map(|m| {
                let mut tape = Tape::new();
                let xv = tape.leaf_ref(&x, true);
                let (q, _) = m.forward_tape(&mut tape, xv, false);
                let total = tape.sum(q);
                let mut g = tape.backward(total);
                let gx = g.take(xv).expect("the input needs a gradient");
                let ga = Tensor::from_col_major(
                    gx.rows(),
                    gx.cols() - obs,
                    gx.cols_slice(obs, gx.cols()).to_vec(),
                );
                (ga, tape.value(q).clone())
            })
            .collect();
        let inv = T::ONE / T::from_f64(per.len() as f64);
        let mut grad = Tensor::zeros(a.rows(), a.cols());
        for (g, _) in &per {
            T::k_axpy(grad.data_mut(), inv, g.data());
        }
        (grad, per.into_iter().map(|(_, q)| q).collect())
    }
}

impl<T: Float> ParamSet<T> for Critic<T> {
    fn params(&self) -> Vec<&Tensor<T>> {
        self.ens.params()
    }
    fn params_mut(&mut self) -> Vec<&mut Tensor<T>> {
        self.ens.params_mut()
    }
}

/// The elementwise mean of equally shaped tensors.
pub fn mean_of<T: Float>(xs: &[Tensor<T>]) -> Tensor<T> {
    let mut acc = xs[0].clone();
    for x in &xs[1..] {
        T::k_add_assign(acc.data_mut(), x.data());
    }
    acc.scale_inplace(T::ONE / T::from_f64(xs.len() as f64));
    acc
}

/// The mean of tape nodes.
pub fn mean_vars<T: Float>(tape: &mut Tape<'_, T>, xs: &[Var]) -> Var {
    let mut acc = xs[0];
    for &x in &xs[1..] {
        acc = tape.add(acc, x);
    }
    tape.scale(acc, 1.0 / xs.len() as f64)
}

/// Number of Fourier features of the time embedding.
pub const FOURIER_DIM: usize = 16;

/// The Fourier features of docs/ALGORITHM.md section 2: with half = 8,
/// `f_k = exp(-k ln(10000) / (half - 1))`, k = 0..7, and the row for time t
/// is `[cos(t f_0..7), sin(t f_0..7)]`.
pub fn fourier_features<T: Float>(t: &[f64]) -> Tensor<T> {
    let half = FOURIER_DIM / 2;
    let scale = (10000f64).ln() / (half as f64 - 1.0);
    Tensor::from_fn(t.len(), FOURIER_DIM, |i, j| {
        let k = j % half;
        let arg = t[i] * (-(k as f64) * scale).exp();
        T::from_f64(if j < half { arg.cos() } else { arg.sin() })
    })
}

/// The time embedding: Fourier features -> 32 -> Mish -> 32.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(bound = "T: Float")]
pub struct TimeEmbedding<T> {
    /// The 16 -> 32 -> Mish -> 32 network.
    pub mlp: Mlp<T>,
}

/// Width of the time embedding's output.
pub const TIME_DIM: usize = 32;

impl<T: Float> TimeEmbedding<T> {
    /// A fresh embedding network.
    pub fn new(rng: &mut Rng) -> Self {
        TimeEmbedding {
            mlp: Mlp::new(&[FOURIER_DIM, TIME_DIM, TIME_DIM], false, rng),
        }
    }
}

impl<T: Float> ParamSet<T> for TimeEmbedding<T> {
    fn params(&self) -> Vec<&Tensor<T>> {
        self.mlp.params()
    }
    fn params_mut(&mut self) -> Vec<&mut Tensor<T>> {
        self.mlp.params_mut()
    }
}
