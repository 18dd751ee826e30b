//! Layers, networks and optimisers.
//!
//! - [`Linear`]: `y = x W + b`, W (in x out) Xavier-uniform, b zero.
//! - [`Mlp`]: Linear -> [LayerNorm] -> Mish or ReLU -> ... -> Linear (no
//!   activation on the output).
//! - [`EnsembleMlp`]: H independent [`Mlp`] members on the same input.
//! - [`backprop`]: tape-free forward-with-cache and backward of an [`Mlp`].
//! - [`optim`]: Adam (optax defaults), clipping by global norm, the cosine
//!   decay schedule, Polyak/EMA target updates.
//!
//! Every network is a plain serialisable struct of [`Tensor`]s and
//! implements [`ParamSet`]: its parameters in one fixed order, which is the
//! order of gradients, optimiser moments and target copies.

pub mod backprop;
pub mod optim;

pub use backprop::MlpCache;

use serde::{Deserialize, Serialize};

use crate::autograd::{Tape, Var};
use crate::tensor::{Float, Precision, Rng, Tensor, product_in};
use faer::{Accum, Par};

/// A set of parameter tensors in a fixed order.
pub trait ParamSet<T: Float> {
    /// The parameters, in order.
    fn params(&self) -> Vec<&Tensor<T>>;
    /// The parameters, mutable, in the same order.
    fn params_mut(&mut self) -> Vec<&mut Tensor<T>>;
    /// Their shapes.
    fn shapes(&self) -> Vec<(usize, usize)> {
        self.params().iter().map(|p| p.shape()).collect()
    }
    /// Total number of scalars.
    fn num_params(&self) -> usize {
        self.params().iter().map(|p| p.len()).sum()
    }
}

/// `y = x W + b`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(bound = "T: Float")]
pub struct Linear<T> {
    /// Weights, `in x out`.
    pub w: Tensor<T>,
    /// Bias, `1 x out`.
    pub b: Tensor<T>,
}

/// The Xavier (Glorot) uniform bound `sqrt(6 / (fan_in + fan_out))`.
pub fn xavier_bound(fan_in: usize, fan_out: usize) -> f64 {
    (6.0 / (fan_in + fan_out) as f64).sqrt()
}

impl<T: Float> Linear<T> {
    /// Xavier-uniform weights, zero bias.
    pub fn new(fan_in: usize, fan_out: usize, rng: &mut Rng) -> Self {
        let a = xavier_bound(fan_in, fan_out);
        Linear {
            w: Tensor::rand_uniform(fan_in, fan_out, -a, a, rng),
            b: Tensor::zeros(1, fan_out),
        }
    }

    /// Input width.
    pub fn fan_in(&self) -> usize {
        self.w.rows()
    }

    /// Output width.
    pub fn fan_out(&self) -> usize {
        self.w.cols()
    }

    /// `x W + b` on a tape; returns the output and the (w, b) leaves.
    pub fn forward_tape<'a>(
        &'a self,
        tape: &mut Tape<'a, T>,
        x: Var,
        requires_grad: bool,
    ) -> (Var, [Var; 2]) {
        let w = tape.leaf_ref(&self.w, requires_grad);
        let b = tape.leaf_ref(&self.b, requires_grad);
        let xw = tape.matmul(x, w);
        (tape.bias_add(xw, b), [w, b])
    }
}

/// Per-feature affine parameters of a LayerNorm: `y = xhat * scale + bias`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(bound = "T: Float")]
pub struct LayerNorm<T> {
    /// 1 x width, initialised to ones.
    pub scale: Tensor<T>,
    /// 1 x width, initialised to zeros.
    pub bias: Tensor<T>,
}

/// The epsilon of [`LayerNorm`] (flax's default).
pub const LAYER_NORM_EPS: f64 = 1e-6;

impl<T: Float> LayerNorm<T> {
    /// Identity affine parameters.
    pub fn new(width: usize) -> Self {
        LayerNorm {
            scale: Tensor::full(1, width, T::ONE),
            bias: Tensor::zeros(1, width),
        }
    }
}

/// The activation between an MLP's layers.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Activation {
    /// `x tanh(softplus(x))` (DAC's networks; the default, and what a
    /// saved network without the field has).
    #[default]
    Mish,
    /// `max(x, 0)` (SAC's networks).
    Relu,
}

/// `sizes` of a network with `layers` hidden layers of width `hidden`:
/// `[input, hidden, ..., hidden, output]`.
pub fn mlp_sizes(input: usize, hidden: usize, layers: usize, output: usize) -> Vec<usize> {
    let mut s = vec![input];
    s.extend(std::iter::repeat_n(hidden, layers));
    s.push(output);
    s
}

/// A multilayer perceptron: Linear -> [LayerNorm] -> activation between
/// layers, none on the output.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(bound = "T: Float")]
pub struct Mlp<T> {
    /// The linear layers, first to last.
    pub layers: Vec<Linear<T>>,
    /// One LayerNorm per hidden layer, when enabled.
    pub norms: Option<Vec<LayerNorm<T>>>,
    /// The activation between layers.
    #[serde(default)]
    pub activation: Activation,
    /// The number format of the layers' products (docs/ALGORITHM.md
    /// section 14): every `x W`, its backward `dY W^T` and `X^T dY`.
    #[serde(default)]
    pub precision: Precision,
}

impl<T: Float> Mlp<T> {
    /// `sizes = [in, h1, ..., out]`, Mish between layers.
    pub fn new(sizes: &[usize], layer_norm: bool, rng: &mut Rng) -> Self {
        Self::with_activation(sizes, layer_norm, Activation::Mish, rng)
    }

    /// `sizes = [in, h1, ..., out]` with `activation` between layers;
    /// Xavier-uniform weights, zero biases.
    pub fn with_activation(
        sizes: &[usize],
        layer_norm: bool,
        activation: Activation,
        rng: &mut Rng,
    ) -> Self {
        assert!(sizes.len() >= 2, "an MLP needs an input and an output size");
        let layers: Vec<Linear<T>> = sizes
            .windows(2)
            .map(|w| Linear::new(w[0], w[1], rng))
            .collect();
        let norms = layer_norm.then(|| {
            sizes[1..sizes.len() - 1]
                .iter()
                .map(|&w| LayerNorm::new(w))
                .collect()
        });
        Mlp {
            layers,
            norms,
            activation,
            precision: Precision::F32,
        }
    }

    /// Input width.
    pub fn in_dim(&self) -> usize {
        self.layers[0].fan_in()
    }

    /// Output width.
    pub fn out_dim(&self) -> usize {
        self.layers.last().expect("non-empty MLP").fan_out()
    }

    /// Puts the parameters on a tape as leaves, in [`ParamSet::params`] order.
    pub fn bind<'a>(&'a self, tape: &mut Tape<'a, T>, requires_grad: bool) -> Vec<Var> {
        self.params()
            .into_iter()
            .map(|p| tape.leaf_ref(p, requires_grad))
            .collect()
    }

    /// The network on a tape with parameters already bound by [`Mlp::bind`]
    /// (a network applied several times, as in a sampling chain, shares them).
    pub fn apply(&self, tape: &mut Tape<'_, T>, x: Var, vars: &[Var]) -> Var {
        let mut h = x;
        let n = self.layers.len();
        let per = if self.norms.is_some() { 4 } else { 2 };
        for l in 0..n {
            let k = l * per;
            let xw = tape.matmul_in(self.precision, h, vars[k]);
            h = tape.bias_add(xw, vars[k + 1]);
            if l + 1 < n {
                if self.norms.is_some() {
                    let xhat = tape.layer_norm(h, LAYER_NORM_EPS);
                    let scaled = tape.scale_cols(xhat, vars[k + 2]);
                    h = tape.bias_add(scaled, vars[k + 3]);
                }
                h = match self.activation {
                    Activation::Mish => tape.mish(h),
                    Activation::Relu => tape.relu(h),
                };
            }
        }
        h
    }

    /// Forward on a tape. Returns the output and the parameter leaves in
    /// [`ParamSet::params`] order.
    pub fn forward_tape<'a>(
        &'a self,
        tape: &mut Tape<'a, T>,
        x: Var,
        requires_grad: bool,
    ) -> (Var, Vec<Var>) {
        let vars = self.bind(tape, requires_grad);
        (self.apply(tape, x, &vars), vars)
    }

    /// Forward without a tape, with bias and Mish fused per column.
    pub fn forward(&self, x: &Tensor<T>) -> Tensor<T> {
        let mut a = Tensor::zeros(0, 0);
        let mut b = Tensor::zeros(0, 0);
        self.forward_ws(x, &mut a, &mut b);
        a
    }

    /// Forward without a tape into reusable buffers; the result is left in
    /// `out` (`tmp` is scratch).
    pub fn forward_ws(&self, x: &Tensor<T>, out: &mut Tensor<T>, tmp: &mut Tensor<T>) {
        let n = self.layers.len();
        // Ping-pong between the two buffers so the last layer lands in `out`.
        let (mut cur, mut nxt): (&mut Tensor<T>, &mut Tensor<T>) =
            if n % 2 == 1 { (tmp, out) } else { (out, tmp) };
        for (l, layer) in self.layers.iter().enumerate() {
            let input: &Tensor<T> = if l == 0 { x } else { cur };
            nxt.resize(input.rows(), layer.fan_out());
            product_in(
                self.precision,
                nxt.as_mat_mut(),
                Accum::Replace,
                input.as_mat(),
                layer.w.as_mat(),
                Par::Seq,
            );
            let last = l + 1 == n;
            match (&self.norms, last, self.activation) {
                (_, true, _) => nxt.add_bias(&layer.b),
                (None, false, Activation::Mish) => {
                    for j in 0..nxt.cols() {
                        T::k_bias_mish(nxt.col_mut(j), layer.b.data()[j]);
                    }
                }
                (None, false, Activation::Relu) => {
                    nxt.add_bias(&layer.b);
                    for v in nxt.data_mut() {
                        *v = v.max(T::ZERO);
                    }
                }
                (Some(norms), false, act) => {
                    nxt.add_bias(&layer.b);
                    layer_norm_affine(nxt, &norms[l]);
                    match act {
                        Activation::Mish => {
                            let tmp = nxt.clone();
                            T::k_mish(nxt.data_mut(), tmp.data());
                        }
                        Activation::Relu => {
                            for v in nxt.data_mut() {
                                *v = v.max(T::ZERO);
                            }
                        }
                    }
                }
            }
            std::mem::swap(&mut cur, &mut nxt);
        }
    }
}

/// In place: per-row LayerNorm, then the affine map (the tape-free path).
fn layer_norm_affine<T: Float>(x: &mut Tensor<T>, ln: &LayerNorm<T>) {
    let (r, c) = x.shape();
    for i in 0..r {
        let mean = (0..c).map(|j| x.get(i, j).to_f64()).sum::<f64>() / c as f64;
        let var = (0..c)
            .map(|j| (x.get(i, j).to_f64() - mean).powi(2))
            .sum::<f64>()
            / c as f64;
        let inv = 1.0 / (var + LAYER_NORM_EPS).sqrt();
        for j in 0..c {
            let xhat = T::from_f64((x.get(i, j).to_f64() - mean) * inv);
            x.set(i, j, xhat * ln.scale.data()[j] + ln.bias.data()[j]);
        }
    }
}

impl<T: Float> ParamSet<T> for Mlp<T> {
    fn params(&self) -> Vec<&Tensor<T>> {
        let mut out = Vec::new();
        for (l, layer) in self.layers.iter().enumerate() {
            out.push(&layer.w);
            out.push(&layer.b);
            if let Some(ln) = self.norms.as_ref().and_then(|n| n.get(l)) {
                out.push(&ln.scale);
                out.push(&ln.bias);
            }
        }
        out
    }

    fn params_mut(&mut self) -> Vec<&mut Tensor<T>> {
        let mut out = Vec::new();
        let mut norms = self.norms.as_mut().map(|n| n.iter_mut());
        for layer in self.layers.iter_mut() {
            out.push(&mut layer.w);
            out.push(&mut layer.b);
            if let Some(ln) = norms.as_mut().and_then(|it| it.next()) {
                out.push(&mut ln.scale);
                out.push(&mut ln.bias);
            }
        }
        out
    }
}

/// H independent MLPs evaluated on the same input.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(bound = "T: Float")]
pub struct EnsembleMlp<T> {
    /// The members.
    pub members: Vec<Mlp<T>>,
}

impl<T: Float> EnsembleMlp<T> {
    /// `h` members of shape `sizes`, initialised one after another from `rng`.
    pub fn new(h: usize, sizes: &[usize], layer_norm: bool, rng: &mut Rng) -> Self {
        EnsembleMlp {
            members: (0..h).map(|_| Mlp::new(sizes, layer_norm, rng)).collect(),
        }
    }

    /// Number of members H.
    pub fn len(&self) -> usize {
        self.members.len()
    }

    /// Whether there are no members.
    pub fn is_empty(&self) -> bool {
        self.members.is_empty()
    }

    /// Every member on a tape: per-member outputs and all parameter leaves
    /// (member after member, in [`ParamSet::params`] order).
    pub fn forward_tape<'a>(
        &'a self,
        tape: &mut Tape<'a, T>,
        x: Var,
        requires_grad: bool,
    ) -> (Vec<Var>, Vec<Var>) {
        let mut outs = Vec::with_capacity(self.members.len());
        let mut vars = Vec::new();
        for m in &self.members {
            let (y, v) = m.forward_tape(tape, x, requires_grad);
            outs.push(y);
            vars.extend(v);
        }
        (outs, vars)
    }

    /// Every member without a tape; one output tensor per member.
    pub fn forward(&self, x: &Tensor<T>) -> Vec<Tensor<T>> {
        self.members.iter().map(|m| m.forward(x)).collect()
    }
}

impl<T: Float> ParamSet<T> for EnsembleMlp<T> {
    fn params(&self) -> Vec<&Tensor<T>> {
        self.members.iter().flat_map(|m| m.params()).collect()
    }
    fn params_mut(&mut self) -> Vec<&mut Tensor<T>> {
        self.members
            .iter_mut()
            .flat_map(|m| m.params_mut())
            .collect()
    }
}
