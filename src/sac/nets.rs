//! SAC's networks: the tanh-Gaussian policy and the Q critic, ReLU
//! [`Mlp`]s.
//!
//! Policy. The network maps a state s to `[mu | l]` (2 x act_dim outputs);
//! `log_sigma = clip(l, LOG_STD_MIN, LOG_STD_MAX)`, and with noise
//! `eps ~ N(0, I)`
//!
//! ```text
//! u = mu + sigma * eps,      a = tanh(u)
//! log pi(a | s) = sum_j [ -eps_j^2 / 2 - log_sigma_j - ln(2 pi) / 2 - ln(1 - tanh(u_j)^2) ]
//! ln(1 - tanh(u)^2) = 2 (ln 2 - u - softplus(-2 u))
//! ```
//!
//! (the density of u, a Gaussian, times the Jacobian of the squashing; the
//! second form of the correction is exact and stays finite when |u| is
//! large). The deterministic action is `tanh(mu)`.
//!
//! Critic. `Q(s, a)` is a ReLU MLP on the concatenation `[s | a]` with one
//! output.

use serde::{Deserialize, Serialize};

use crate::autograd::{Tape, Var};
use crate::nn::{Activation, Mlp, ParamSet, mlp_sizes};
use crate::tensor::{Float, Rng, Tensor};

/// Lower clamp of the policy's log standard deviation.
pub const LOG_STD_MIN: f64 = -20.0;
/// Upper clamp of the policy's log standard deviation.
pub const LOG_STD_MAX: f64 = 2.0;

/// A ReLU MLP of `sizes`, Xavier-uniform weights, zero biases.
pub fn relu_mlp<T: Float>(sizes: &[usize], rng: &mut Rng) -> Mlp<T> {
    Mlp::with_activation(sizes, false, Activation::Relu, rng)
}

/// The tanh-Gaussian policy: a ReLU MLP from states to `[mu | log_sigma]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(bound = "T: Float")]
pub struct GaussianPolicy<T> {
    /// The network, `obs_dim -> hidden ... -> 2 act_dim`.
    pub net: Mlp<T>,
}

/// The policy's sample on a tape.
pub struct PolicySample {
    /// The squashed action `tanh(u)`, B x act_dim.
    pub action: Var,
    /// `log pi(a | s)` per row, B x 1.
    pub log_prob: Var,
    /// The network's parameter leaves.
    pub params: Vec<Var>,
}

impl<T: Float> GaussianPolicy<T> {
    /// A fresh policy with `layers` hidden layers of `hidden` units.
    pub fn new(
        obs_dim: usize,
        act_dim: usize,
        hidden: usize,
        layers: usize,
        rng: &mut Rng,
    ) -> Self {
        GaussianPolicy {
            net: relu_mlp(&mlp_sizes(obs_dim, hidden, layers, 2 * act_dim), rng),
        }
    }

    /// Action size.
    pub fn act_dim(&self) -> usize {
        self.net.out_dim() / 2
    }

    /// `a = tanh(mu + sigma eps)` and `log pi(a | s)` on a tape, for the
    /// states `obs` (a leaf or node) and the noise `eps` (B x act_dim).
    pub fn sample_tape<'a>(
        &'a self,
        tape: &mut Tape<'a, T>,
        obs: Var,
        eps: &Tensor<T>,
        requires_grad: bool,
    ) -> PolicySample {
        let ad = self.act_dim();
        let params = self.net.bind(tape, requires_grad);
        let out = self.net.apply(tape, obs, &params);
        let mu = tape.slice_cols(out, 0, ad);
        let raw_log_std = tape.slice_cols(out, ad, 2 * ad);
        let log_std = tape.clip(raw_log_std, LOG_STD_MIN, LOG_STD_MAX);
        let std = tape.exp(log_std);
        let eps_v = tape.leaf(eps.clone(), false);
        let noise = tape.mul(std, eps_v);
        let u = tape.add(mu, noise);
        let action = tape.tanh(u);
        // Per entry: k - log_sigma + 2 u + 2 softplus(-2 u), with the
        // constant k = -eps^2 / 2 - ln(2 pi) / 2 - 2 ln 2.
        let half_ln_2pi = 0.5 * (2.0 * std::f64::consts::PI).ln();
        let ln2 = std::f64::consts::LN_2;
        let k = Tensor::from_fn(eps.rows(), eps.cols(), |i, j| {
            let e = eps.get(i, j).to_f64();
            T::from_f64(-0.5 * e * e - half_ln_2pi - 2.0 * ln2)
        });
        let k = tape.leaf(k, false);
        let m2u = tape.scale(u, -2.0);
        let sp = tape.softplus(m2u);
        let two_sp = tape.scale(sp, 2.0);
        let two_u = tape.scale(u, 2.0);
        let a1 = tape.sub(k, log_std);
        let a2 = tape.add(a1, two_u);
        let per_entry = tape.add(a2, two_sp);
        let log_prob = tape.sum_rows(per_entry);
        PolicySample {
            action,
            log_prob,
            params,
        }
    }

    /// Sampled actions and their log-probabilities, without gradients.
    pub fn sample(&self, obs: &Tensor<T>, eps: &Tensor<T>) -> (Tensor<T>, Tensor<T>) {
        let mut tape = Tape::new();
        let o = tape.leaf(obs.clone(), false);
        let s = self.sample_tape(&mut tape, o, eps, false);
        (tape.value(s.action).clone(), tape.value(s.log_prob).clone())
    }

    /// The deterministic action `tanh(mu)` for each state.
    pub fn mean_action(&self, obs: &Tensor<T>) -> Tensor<T> {
        let out = self.net.forward(obs);
        let ad = self.act_dim();
        Tensor::from_fn(out.rows(), ad, |i, j| {
            T::from_f64(out.get(i, j).to_f64().tanh())
        })
    }
}

/// A Q network on `[s | a]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(bound = "T: Float")]
pub struct QNetwork<T> {
    /// The network, `obs_dim + act_dim -> hidden ... -> 1`.
    pub net: Mlp<T>,
}

impl<T: Float> QNetwork<T> {
    /// A fresh critic with `layers` hidden layers of `hidden` units.
    pub fn new(
        obs_dim: usize,
        act_dim: usize,
        hidden: usize,
        layers: usize,
        rng: &mut Rng,
    ) -> Self {
        QNetwork {
            net: relu_mlp(&mlp_sizes(obs_dim + act_dim, hidden, layers, 1), rng),
        }
    }

    /// `Q(s, a)` without a tape, B x 1.
    pub fn q(&self, obs: &Tensor<T>, act: &Tensor<T>) -> Tensor<T> {
        self.net.forward(&Tensor::hcat(&[obs, act]))
    }
}

impl<T: Float> ParamSet<T> for GaussianPolicy<T> {
    fn params(&self) -> Vec<&Tensor<T>> {
        self.net.params()
    }
    fn params_mut(&mut self) -> Vec<&mut Tensor<T>> {
        self.net.params_mut()
    }
}

impl<T: Float> ParamSet<T> for QNetwork<T> {
    fn params(&self) -> Vec<&Tensor<T>> {
        self.net.params()
    }
    fn params_mut(&mut self) -> Vec<&mut Tensor<T>> {
        self.net.params_mut()
    }
}
