//! Tape-free fused paths for the work of a DAC step that needs no weight
//! gradient, and for acting. Each one is pinned by tests against the simple
//! path it replaces (`tests/it/fused_paths.rs`); [`super::engine::Paths::Reference`]
//! keeps the simple paths selectable at run time.
//!
//! **Repeated states.** The critic target evaluates the target actor and
//! the target ensemble on S' = repeat(s', N_q), whose row k B + i holds
//! state i (acting does the same with N_a candidates). The first layer of
//! either network splits by input blocks,
//!
//! ```text
//! z_1 = [s, x, e] W_1 + b_1 = s W_1^s + x W_1^x + (e W_1^e + b_1),
//! ```
//!
//! so P = s W_1^s is computed once per distinct state (B rows, not N_q B),
//! and for the actor, whose rows share the diffusion step t, the time
//! embedding's share c_t = emb(t) W_1^e + b_1 is one row per step (for the
//! critic, whose input is [s, a], c = b_1). Only x W_1^x, with d = act_dim
//! inputs, runs on every row. Row r then adds P[r mod B] and c, and bias +
//! Mish run fused in one pass per column; the hidden layers use the fused
//! bias + Mish kernel too.
//!
//! **Input gradient of the ensemble mean.** Guidance needs
//! g = d/dx mean_h Q_h(s, x) on B rows for all H members. Each member runs
//! forward keeping Mish'(z_l) of every hidden layer, then the input-only
//! backward
//!
//! ```text
//! delta_L = (1/H) w_out^T ⊙ Mish'(z_L)           (w_out: the last layer, hidden x 1)
//! delta_l = (delta_{l+1} W_{l+1}^T) ⊙ Mish'(z_l)
//! g_h     = delta_1 (W_1^x)^T
//! ```
//!
//! with no weight gradient and no tape; g = sum_h g_h in member order.
//!
//! **Workspaces.** The activations (up to N_q B x hidden floats per buffer)
//! live in a [`Workspaces`] pool owned by the agent: a thread takes a set,
//! uses it and gives it back, so after the first step the activation
//! buffers are not allocated again (only per-step outputs of a few
//! kilobytes are). Every buffer is fully written before it is read, so a
//! result never depends on which set a thread got; parallel work is split
//! by ensemble member or by the fixed row blocks of
//! [`SAMPLE_BLOCK_ROWS`], so results do not depend on the thread count.
//!
//! Networks with LayerNorm take the reference paths ([`fusable`]).

use std::any::Any;
use std::sync::Mutex;

use faer::{Accum, MatRef, Par};
use rayon::prelude::*;

use super::nets::{Actor, Critic};
use super::nets::{TIME_DIM, fourier_features};
use super::sampler::{ChainNoise, SAMPLE_BLOCK_ROWS, SamplerOpts, chain_step};
use super::schedule::NoiseSchedule;
use crate::nn::Mlp;
use crate::tensor::bf16::chain::{PackedLhs, PackedRhs, Shared, mish_layer_packed, product_packed};
use crate::tensor::{Float, Precision, Rng, Tensor};

/// Whether `mlp` can take the fused paths: Mish, no LayerNorm, at least one
/// hidden layer, every hidden layer of the same width.
pub fn fusable<T: Float>(mlp: &Mlp<T>) -> bool {
    let n = mlp.layers.len();
    mlp.norms.is_none()
        && mlp.activation == crate::nn::Activation::Mish
        && n >= 2
        && mlp.layers[..n - 1]
            .iter()
            .all(|l| l.fan_out() == mlp.layers[0].fan_out())
}

/// The scratch buffers one thread uses for one fused pass.
#[derive(Debug)]
pub struct Scratch<T> {
    a: Tensor<T>,
    b: Tensor<T>,
    p: Tensor<T>,
    out: Tensor<T>,
    x: Tensor<T>,
    x0: Tensor<T>,
    d: Vec<Tensor<T>>,
    packs: Packs,
    /// Buffers of other passes (the tape-free denoised chain).
    pub(crate) extra: Vec<Tensor<T>>,
}

/// The packed activations of a bf16 chain ([`forward_block`]): the current and
/// the next layer's left operand, and the stored epilogue's scratch.
#[derive(Debug, Default)]
struct Packs {
    a: PackedLhs,
    b: PackedLhs,
    tmp: Vec<f32>,
}

impl<T: Float> Default for Scratch<T> {
    fn default() -> Self {
        let e = || Tensor::zeros(0, 0);
        Scratch {
            a: e(),
            b: e(),
            p: e(),
            out: e(),
            x: e(),
            x0: e(),
            d: Vec::new(),
            packs: Packs::default(),
            extra: Vec::new(),
        }
    }
}

impl<T: Float> Scratch<T> {
    /// Total floats held (for tests of reuse).
    pub fn capacity(&self) -> usize {
        [&self.a, &self.b, &self.p, &self.out, &self.x, &self.x0]
            .iter()
            .map(|t| t.data().len())
            .sum::<usize>()
            + self.d.iter().map(|t| t.data().len()).sum::<usize>()
            + self.extra.iter().map(|t| t.data().len()).sum::<usize>()
    }

    /// At least `n` extra buffers (contents unspecified).
    pub(crate) fn extra(&mut self, n: usize) -> &mut [Tensor<T>] {
        if self.extra.len() < n {
            self.extra.resize_with(n, || Tensor::zeros(0, 0));
        }
        &mut self.extra[..n]
    }
}

/// A pool of [`Scratch`] sets shared by the threads of a pass. Not part of
/// an agent's state: cloning gives an empty pool and any two pools compare
/// equal.
#[derive(Debug)]
pub struct Workspaces<T> {
    pool: Mutex<Vec<Scratch<T>>>,
}

impl<T> Default for Workspaces<T> {
    fn default() -> Self {
        Workspaces {
            pool: Mutex::new(Vec::new()),
        }
    }
}

impl<T: Float> Workspaces<T> {
    /// Takes a set from the pool (a fresh one when the pool is empty).
    pub fn take(&self) -> Scratch<T> {
        self.pool
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .pop()
            .unwrap_or_default()
    }

    /// Gives a set back.
    pub fn give(&self, s: Scratch<T>) {
        self.pool.lock().unwrap_or_else(|e| e.into_inner()).push(s);
    }

    /// Sets in the pool and the floats they hold, for tests of reuse.
    pub fn footprint(&self) -> (usize, usize) {
        let p = self.pool.lock().unwrap_or_else(|e| e.into_inner());
        (p.len(), p.iter().map(Scratch::capacity).sum())
    }

    /// Frees every set.
    pub fn clear(&self) {
        self.pool.lock().unwrap_or_else(|e| e.into_inner()).clear();
    }
}

impl<T> Clone for Workspaces<T> {
    fn clone(&self) -> Self {
        Workspaces::default()
    }
}

impl<T> PartialEq for Workspaces<T> {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

/// Rows `lo .. lo + n` of the first layer's weights (the block of inputs
/// that starts at `lo`).
fn w_rows<T: Float>(mlp: &Mlp<T>, lo: usize, n: usize) -> MatRef<'_, T> {
    mlp.layers[0].w.as_mat().subrows(lo, n)
}

/// `dst = lhs rhs` (or `+=` with `accumulate`) with `dst` first resized to
/// fit, sequential.
fn product<T: Float>(
    precision: Precision,
    dst: &mut Tensor<T>,
    lhs: MatRef<'_, T>,
    rhs: MatRef<'_, T>,
    accumulate: bool,
) {
    let acc = if accumulate {
        Accum::Add
    } else {
        Accum::Replace
    };
    dst.resize(lhs.nrows(), rhs.ncols());
    crate::tensor::product_in(precision, dst.as_mat_mut(), acc, lhs, rhs, Par::Seq);
}

/// `col[r] += p[(row0 + r) mod B]` for B = `p.len()`: the per-state share
/// of the first layer added to rows of a repeated batch.
fn add_wrapped<T: Float>(col: &mut [T], p: &[T], row0: usize) {
    let b = p.len();
    if b < 16 {
        // Runs of fewer than 16 rows gain nothing from the SIMD kernel.
        for (r, v) in col.iter_mut().enumerate() {
            *v += p[(row0 + r) % b];
        }
        return;
    }
    let (mut r, mut idx) = (0, row0 % b);
    while r < col.len() {
        let len = (col.len() - r).min(b - idx);
        T::k_add_assign(&mut col[r..r + len], &p[idx..idx + len]);
        r += len;
        idx = 0;
    }
}

/// The first hidden activation of a repeated batch: `z = x W_x`, then per
/// column j, `z[r, j] += P[(row0 + r) mod B, j]` and `mish(z + c[j])` in
/// place.
fn first_layer<T: Float>(
    precision: Precision,
    z: &mut Tensor<T>,
    x: &Tensor<T>,
    w_x: MatRef<'_, T>,
    p: &Tensor<T>,
    row0: usize,
    c: &[T],
) {
    product(precision, z, x.as_mat(), w_x, false);
    if p.rows() == 1 {
        // One state (acting on a single observation): its share is a bias.
        for (j, &cj) in c.iter().enumerate() {
            T::k_add_scalar(z.col_mut(j), p.get(0, j) + cj);
        }
        bias_mish(z, None);
        return;
    }
    for j in 0..c.len() {
        add_wrapped(z.col_mut(j), p.col(j), row0);
    }
    bias_mish(z, Some(c));
}

/// Rows below which [`bias_mish`] adds the bias column by column and then
/// runs Mish once over the whole buffer: short columns waste SIMD lanes
/// and call overhead.
const SHORT_COLUMNS: usize = 64;

/// `h[r, j] = mish(h[r, j] + c[j])` (no bias with `None`).
fn bias_mish<T: Float>(h: &mut Tensor<T>, c: Option<&[T]>) {
    if h.rows() < SHORT_COLUMNS {
        if let Some(c) = c {
            for (j, &cj) in c.iter().enumerate() {
                T::k_add_scalar(h.col_mut(j), cj);
            }
        }
        T::k_bias_mish(h.data_mut(), T::ZERO);
        return;
    }
    for j in 0..h.cols() {
        T::k_bias_mish(h.col_mut(j), c.map_or(T::ZERO, |c| c[j]));
    }
}

/// The weights of a bf16 network in f32 packed once for a pass that runs
/// it on many blocks or steps (`bf16::chain`): the first layer's rows for
/// the per-row input `x`, and layers 2..L.
struct PackedLayers {
    w_x: PackedRhs,
    w: Vec<PackedRhs>,
}

/// [`PackedLayers`] of `mlp` with `x` its inputs `lo .. lo + d`, or `None`
/// where the network runs layer by layer: f32 products, and f64 networks
/// (whose bf16 precision only rounds the operands).
fn packed_layers<T: Float>(mlp: &Mlp<T>, lo: usize, d: usize) -> Option<PackedLayers> {
    if mlp.precision != Precision::Bf16 {
        return None;
    }
    let m = (mlp as &dyn Any).downcast_ref::<Mlp<f32>>()?;
    let w = m.layers[1..]
        .iter()
        .map(|l| PackedRhs::new(l.w.as_mat()))
        .collect();
    let w_x = PackedRhs::new(w_rows(m, lo, d));
    Some(PackedLayers { w_x, w })
}

/// A fusable MLP on a block of a repeated batch into `sc.out`: the first
/// layer of `x` with the shared `p` from row `row0` and `c`
/// ([`first_layer`]), then layers 2..L ([`finish`]). With `packed` (a bf16
/// network in f32, more than one state) the activations stay packed from
/// the first layer to the last (`bf16::chain`): the same values.
#[allow(clippy::too_many_arguments)]
fn forward_block<T: Float>(
    mlp: &Mlp<T>,
    packed: Option<&PackedLayers>,
    x: &Tensor<T>,
    w_x: MatRef<'_, T>,
    p: &Tensor<T>,
    row0: usize,
    c: &[T],
    (a, b, out, packs): (&mut Tensor<T>, &mut Tensor<T>, &mut Tensor<T>, &mut Packs),
) {
    if let Some(w) = packed
        && p.rows() > 1
    {
        let m = (mlp as &dyn Any).downcast_ref::<Mlp<f32>>();
        let x = (x as &dyn Any).downcast_ref::<Tensor<f32>>();
        let p = (p as &dyn Any).downcast_ref::<Tensor<f32>>();
        let out = (&mut *out as &mut dyn Any).downcast_mut::<Tensor<f32>>();
        if let (Some(m), Some(x), Some(p), Some(out)) = (m, x, p, out) {
            // T is f32 here (the downcasts succeeded), so the cast is 1:1.
            let c: &[f32] = bytemuck::cast_slice(c);
            packs.b.pack(x.as_mat());
            let shared = Shared {
                p: p.data(),
                states: p.rows(),
                row0,
            };
            mish_layer_packed(
                &packs.b,
                &w.w_x,
                Some(shared),
                c,
                &mut packs.a,
                &mut packs.tmp,
            );
            finish_packed(m, w, out, packs);
            return;
        }
    }
    first_layer(mlp.precision, a, x, w_x, p, row0, c);
    finish(mlp, a, b, out);
}

/// Layers 2..L of a bf16 network from the packed first hidden activation
/// in `packs.a`; the output lands in `out`.
fn finish_packed(m: &Mlp<f32>, w: &PackedLayers, out: &mut Tensor<f32>, packs: &mut Packs) {
    let n = m.layers.len();
    for (l, layer) in m.layers[1..n - 1].iter().enumerate() {
        let (a, b) = (&packs.a, &mut packs.b);
        mish_layer_packed(a, &w.w[l], None, layer.b.data(), b, &mut packs.tmp);
        std::mem::swap(&mut packs.a, &mut packs.b);
    }
    let last = &m.layers[n - 1];
    out.resize(packs.a.shape().0, last.fan_out());
    product_packed(out.as_mat_mut(), &packs.a, &w.w[n - 2]);
    out.add_bias(&last.b);
}

/// Layers 2..L of a fusable MLP from its first hidden activation in `h`
/// (`tmp` is scratch); the output lands in `out`.
fn finish<T: Float>(mlp: &Mlp<T>, h: &mut Tensor<T>, tmp: &mut Tensor<T>, out: &mut Tensor<T>) {
    let n = mlp.layers.len();
    let (mut cur, mut nxt) = (h, tmp);
    for layer in &mlp.layers[1..n - 1] {
        product(mlp.precision, nxt, cur.as_mat(), layer.w.as_mat(), false);
        bias_mish(nxt, Some(layer.b.data()));
        std::mem::swap(&mut cur, &mut nxt);
    }
    let last = &mlp.layers[n - 1];
    product(mlp.precision, out, cur.as_mat(), last.w.as_mat(), false);
    out.add_bias(&last.b);
}

/// Copies rows `lo..hi` of `src` into `dst` (resized to `hi - lo` rows).
fn copy_rows<T: Float>(dst: &mut Tensor<T>, src: &Tensor<T>, lo: usize, hi: usize) {
    dst.resize(hi - lo, src.cols());
    for j in 0..src.cols() {
        dst.col_mut(j).copy_from_slice(&src.col(j)[lo..hi]);
    }
}

/// One action per row of repeat(`s`, `reps`) (row k B + i is state i) from
/// `actor`, equal to [`super::sampler::sample`] on the repeated states with
/// the same `rng`: the same noise in the same order, the same row blocks.
pub fn sample_repeated<T: Float>(
    actor: &Actor<T>,
    sched: &NoiseSchedule,
    s: &Tensor<T>,
    reps: usize,
    opts: SamplerOpts,
    rng: &mut Rng,
    ws: &Workspaces<T>,
) -> Tensor<T> {
    let noise = ChainNoise::draw(s.rows() * reps, actor.act_dim(), sched, opts.kind, rng);
    sample_repeated_with(actor, sched, s, reps, opts, &noise, ws)
}

/// [`sample_repeated`] with the chain's noise given (`B reps` rows).
pub fn sample_repeated_with<T: Float>(
    actor: &Actor<T>,
    sched: &NoiseSchedule,
    s: &Tensor<T>,
    reps: usize,
    opts: SamplerOpts,
    noise: &ChainNoise<T>,
    ws: &Workspaces<T>,
) -> Tensor<T> {
    let (b, obs) = s.shape();
    let d = actor.act_dim();
    let rows = b * reps;
    assert_eq!(
        noise.start.shape(),
        (rows, d),
        "the chain's noise has other rows"
    );
    let net = &actor.net;
    let hidden = net.layers[0].fan_out();

    // Shared by every block and step: P = s W_1^s and c_t = emb(t) W_1^e + b_1.
    let mut shared = ws.take();
    product(
        net.precision,
        &mut shared.p,
        s.as_mat(),
        w_rows(net, 0, obs),
        false,
    );
    let steps: Vec<f64> = (1..=sched.steps).map(|t| t as f64).collect();
    let emb = actor.time.mlp.forward(&fourier_features(&steps));
    product(
        net.precision,
        &mut shared.out,
        emb.as_mat(),
        w_rows(net, obs + d, TIME_DIM),
        false,
    );
    shared.out.add_bias(&net.layers[0].b);
    let (p, c) = (&shared.p, &shared.out);
    let packed = packed_layers(net, obs, d);

    let blocks: Vec<(usize, usize)> = (0..rows)
        .step_by(SAMPLE_BLOCK_ROWS)
        .map(|lo| (lo, (lo + SAMPLE_BLOCK_ROWS).min(rows)))
        .collect();
    let run = |&(lo, hi): &(usize, usize)| -> Scratch<T> {
        let mut sc = ws.take();
        copy_rows(&mut sc.x, &noise.start, lo, hi);
        sc.x0.resize(hi - lo, d);
        let mut ct = vec![T::ZERO; hidden];
        for t in (1..=sched.steps).rev() {
            for (j, v) in ct.iter_mut().enumerate() {
                *v = c.get(t - 1, j);
            }
            let bufs = (&mut sc.a, &mut sc.b, &mut sc.out, &mut sc.packs);
            let w_x = w_rows(net, obs, d);
            forward_block(net, packed.as_ref(), &sc.x, w_x, p, lo, &ct, bufs);
            let z = noise.z.get(sched.steps - t);
            for j in 0..d {
                let zj = z.map(|z| &z.col(j)[lo..hi]);
                chain_step(
                    sched,
                    t,
                    opts,
                    sc.x.col_mut(j),
                    sc.out.col(j),
                    sc.x0.col_mut(j),
                    zj,
                );
            }
        }
        sc
    };
    let mut out = Tensor::zeros(rows, d);
    let parts: Vec<Scratch<T>> = if blocks.len() == 1 {
        vec![run(&blocks[0])]
    } else {
        blocks.par_iter().map(run).collect()
    };
    for (&(lo, hi), sc) in blocks.iter().zip(parts) {
        for j in 0..d {
            out.col_mut(j)[lo..hi].copy_from_slice(sc.x.col(j));
        }
        ws.give(sc);
    }
    ws.give(shared);
    out
}

/// Q_h(s_i, a_r) for every member, with `a` holding `reps` rows per state
/// (row k B + i pairs with state i): equal to
/// [`Critic::q_values`] on repeat(`s`, reps). Members run in parallel.
pub fn q_values_repeated<T: Float>(
    critic: &Critic<T>,
    s: &Tensor<T>,
    a: &Tensor<T>,
    ws: &Workspaces<T>,
) -> Vec<Tensor<T>> {
    let obs = s.cols();
    let d = a.cols();
    assert!(
        a.rows().is_multiple_of(s.rows()),
        "q_values_repeated: {} action rows for {} states",
        a.rows(),
        s.rows()
    );
    critic
        .ens
        .members
        .par_iter()
        .map(|m| {
            let mut sc = ws.take();
            product(m.precision, &mut sc.p, s.as_mat(), w_rows(m, 0, obs), false);
            let packed = packed_layers(m, obs, d);
            let bufs = (&mut sc.a, &mut sc.b, &mut sc.out, &mut sc.packs);
            let (w_x, c) = (w_rows(m, obs, d), m.layers[0].b.data());
            forward_block(m, packed.as_ref(), a, w_x, &sc.p, 0, c, bufs);
            let q = sc.out.clone();
            ws.give(sc);
            q
        })
        .collect()
}

/// The input gradient d/dx of sum_rows mean_h Q_h(s, x) (each row's
/// gradient of its own mean Q) and the per-member values Q_h(s, x), by the
/// hand-written input-only backward of the module docs: equal to
/// [`Critic::mean_q_input_grad`].
pub fn mean_q_input_grad<T: Float>(
    critic: &Critic<T>,
    s: &Tensor<T>,
    x: &Tensor<T>,
    ws: &Workspaces<T>,
) -> (Tensor<T>, Vec<Tensor<T>>) {
    let (rows, obs) = s.shape();
    let d = x.cols();
    let inv_h = T::ONE / T::from_f64(critic.len() as f64);
    let per: Vec<(Tensor<T>, Tensor<T>)> = critic
        .ens
        .members
        .par_iter()
        .map(|m| {
            let mut sc = ws.take();
            let n = m.layers.len();
            sc.d.resize_with(n - 1, || Tensor::zeros(0, 0));
            // Forward: a holds z_l, b holds y_l = mish(z_l), d[l] = mish'(z_l).
            product(m.precision, &mut sc.a, s.as_mat(), w_rows(m, 0, obs), false);
            product(m.precision, &mut sc.a, x.as_mat(), w_rows(m, obs, d), true);
            sc.a.add_bias(&m.layers[0].b);
            for l in 0..n - 1 {
                if l > 0 {
                    let layer = &m.layers[l];
                    product(
                        m.precision,
                        &mut sc.a,
                        sc.b.as_mat(),
                        layer.w.as_mat(),
                        false,
                    );
                    sc.a.add_bias(&layer.b);
                }
                let (r, c) = sc.a.shape();
                sc.b.resize(r, c);
                sc.d[l].resize(r, c);
                T::k_mish_with_grad(sc.b.data_mut(), sc.d[l].data_mut(), sc.a.data());
            }
            let last = &m.layers[n - 1];
            let mut q = Tensor::zeros(rows, 1);
            product(m.precision, &mut q, sc.b.as_mat(), last.w.as_mat(), false);
            q.add_bias(&last.b);

            // Backward, input only: a holds delta_l.
            let top = &sc.d[n - 2];
            sc.a.resize(rows, top.cols());
            for (j, &w) in last.w.data().iter().enumerate() {
                T::k_scale(sc.a.col_mut(j), top.col(j), w * inv_h);
            }
            for l in (1..n - 1).rev() {
                let layer = &m.layers[l];
                product(
                    m.precision,
                    &mut sc.b,
                    sc.a.as_mat(),
                    layer.w.as_mat().transpose(),
                    false,
                );
                T::k_mul(sc.a.data_mut(), sc.b.data(), sc.d[l - 1].data());
            }
            let mut g = Tensor::zeros(rows, d);
            product(
                m.precision,
                &mut g,
                sc.a.as_mat(),
                w_rows(m, obs, d).transpose(),
                false,
            );
            ws.give(sc);
            (g, q)
        })
        .collect();
    let mut grad = Tensor::zeros(rows, d);
    for (g, _) in &per {
        T::k_add_assign(grad.data_mut(), g.data());
    }
    (grad, per.into_iter().map(|(_, q)| q).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A block of a repeated batch through the packed chain (weights packed
    /// once, activations packed from the first layer to the last) equals
    /// the layer-by-layer path, for a bf16 network in f32: row counts below
    /// and above [`SHORT_COLUMNS`], an odd width, states that wrap inside
    /// a tile, a block starting past row 0, one state (the unpacked path).
    #[test]
    fn packed_chain_equals_the_layer_by_layer_chain() {
        let mut rng = Rng::new(4);
        let (obs, d) = (5, 3);
        for &(rows, states, row0, hidden, out_dim) in &[
            (10, 10, 0, 256, 3),
            (300, 7, 40, 64, 1),
            (97, 97, 0, 33, 6),
            (64, 1, 0, 32, 1),
        ] {
            let sizes = [obs + d, hidden, hidden, hidden, out_dim];
            let mut mlp = Mlp::<f32>::new(&sizes, false, &mut rng);
            mlp.precision = Precision::Bf16;
            for l in &mut mlp.layers {
                l.b = Tensor::randn(1, l.fan_out(), &mut rng); // zero at start
            }
            let x = Tensor::<f32>::randn(rows, d, &mut rng);
            let p = Tensor::<f32>::randn(states, hidden, &mut rng);
            let c: Vec<f32> = (0..hidden).map(|_| rng.normal() as f32).collect();
            let run = |packed: Option<&PackedLayers>| {
                let (mut a, mut b, mut out) = (
                    Tensor::zeros(0, 0),
                    Tensor::zeros(0, 0),
                    Tensor::zeros(0, 0),
                );
                let bufs = (&mut a, &mut b, &mut out, &mut Packs::default());
                forward_block(&mlp, packed, &x, w_rows(&mlp, obs, d), &p, row0, &c, bufs);
                out
            };
            let packed = packed_layers(&mlp, obs, d);
            assert!(packed.is_some());
            let (want, got) = (run(None), run(packed.as_ref()));
            assert_eq!(got.shape(), (rows, out_dim));
            assert_eq!(got, want, "{rows} rows of {states} states, width {hidden}");
        }
    }
}
