//! Tape-free training passes of a Mish [`Mlp`] without LayerNorm: a forward
//! that keeps what the backward needs, and the backward to every
//! parameter (and optionally the input).
//!
//! ```text
//! forward:  h_0 = x,  z_l = h_{l-1} W_l + b_l,  h_l = mish(z_l) (hidden),  y = z_L
//! backward: delta_L = dL/dy
//!           dW_l = h_{l-1}^T delta_l,  db_l = colsum(delta_l)
//!           delta_{l-1} = (delta_l W_l^T) ⊙ mish'(z_{l-1})
//!           dL/dx = delta_1 W_1^T
//! ```
//!
//! The cache keeps h_{l-1} and mish'(z_l) of every layer. The tape
//! (`Mlp::forward_tape` and `Tape::backward`) is the simple path these
//! are pinned against (`tests/it/gradcheck.rs`).

use faer::{Accum, Par};

use super::Mlp;
use crate::tensor::{Float, Tensor, product_in};

/// What [`Mlp::forward_cached`] keeps: the output and, per layer, its input
/// and (hidden layers) Mish' of its pre-activation. Reusable across calls.
#[derive(Clone, Debug)]
pub struct MlpCache<T> {
    /// The network's output.
    pub out: Tensor<T>,
    /// `h[l]` is the input of layer l (`h[0]` the network's input).
    h: Vec<Tensor<T>>,
    /// `d[l]` is mish'(z_l) of hidden layer l, then delta_l in the backward.
    d: Vec<Tensor<T>>,
    tmp: Tensor<T>,
}

impl<T: Float> Default for MlpCache<T> {
    fn default() -> Self {
        MlpCache {
            out: Tensor::zeros(0, 0),
            h: Vec::new(),
            d: Vec::new(),
            tmp: Tensor::zeros(0, 0),
        }
    }
}

impl<T: Float> Mlp<T> {
    /// The forward pass of the module docs, keeping its activations in
    /// `cache`; the output is `cache.out`. Panics on a LayerNorm network.
    pub fn forward_cached(&self, x: &Tensor<T>, cache: &mut MlpCache<T>) {
        assert!(
            self.norms.is_none() && self.activation == super::Activation::Mish,
            "forward_cached: Mish networks without LayerNorm only (others take the tape)"
        );
        let n = self.layers.len();
        cache.h.resize_with(n, || Tensor::zeros(0, 0));
        cache.d.resize_with(n - 1, || Tensor::zeros(0, 0));
        cache.h[0].resize(x.rows(), x.cols());
        cache.h[0].data_mut().copy_from_slice(x.data());
        let rows = x.rows();
        for (l, layer) in self.layers.iter().enumerate() {
            let z = &mut cache.tmp;
            z.resize(rows, layer.fan_out());
            product_in(
                self.precision,
                z.as_mat_mut(),
                Accum::Replace,
                cache.h[l].as_mat(),
                layer.w.as_mat(),
                Par::Seq,
            );
            z.add_bias(&layer.b);
            if l + 1 == n {
                cache.out.resize(rows, layer.fan_out());
                cache.out.data_mut().copy_from_slice(z.data());
            } else {
                let (hn, dn) = (&mut cache.h[l + 1], &mut cache.d[l]);
                hn.resize(rows, layer.fan_out());
                dn.resize(rows, layer.fan_out());
                T::k_mish_with_grad(hn.data_mut(), dn.data_mut(), z.data());
            }
        }
    }

    /// The backward pass of the module docs from `g_out` = dL/dy after
    /// [`Mlp::forward_cached`] (which it consumes: the cache's Mish' turns
    /// into deltas). Returns the parameter gradients in
    /// [`super::ParamSet::params`] order and, with `input_grad`, dL/dx.
    pub fn backward_cached(
        &self,
        cache: &mut MlpCache<T>,
        g_out: &Tensor<T>,
        input_grad: bool,
    ) -> (Vec<Tensor<T>>, Option<Tensor<T>>) {
        let n = self.layers.len();
        let rows = g_out.rows();
        let mut grads: Vec<Tensor<T>> = Vec::with_capacity(2 * n);
        let mut per_layer: Vec<(Tensor<T>, Tensor<T>)> = Vec::with_capacity(n);
        let mut gx = None;
        for l in (0..n).rev() {
            let layer = &self.layers[l];
            let delta: &Tensor<T> = if l + 1 == n { g_out } else { &cache.d[l] };
            let mut gw = Tensor::zeros(layer.fan_in(), layer.fan_out());
            product_in(
                self.precision,
                gw.as_mat_mut(),
                Accum::Replace,
                cache.h[l].as_mat().transpose(),
                delta.as_mat(),
                Par::Seq,
            );
            let gb = Tensor::from_col_major(
                1,
                layer.fan_out(),
                (0..layer.fan_out())
                    .map(|j| T::k_sum(delta.col(j)))
                    .collect(),
            );
            if l > 0 || input_grad {
                let back = &mut cache.tmp;
                back.resize(rows, layer.fan_in());
                product_in(
                    self.precision,
                    back.as_mat_mut(),
                    Accum::Replace,
                    delta.as_mat(),
                    layer.w.as_mat().transpose(),
                    Par::Seq,
                );
                if l > 0 {
                    T::k_mul_assign(cache.d[l - 1].data_mut(), back.data());
                } else {
                    gx = Some(back.clone());
                }
            }
            per_layer.push((gw, gb));
        }
        for (gw, gb) in per_layer.into_iter().rev() {
            grads.push(gw);
            grads.push(gb);
        }
        (grads, gx)
    }
}
