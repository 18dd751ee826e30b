//! The `denoised` guidance term without a tape (docs/ALGORITHM.md section 4):
//! the value
//!
//! ```text
//! L = scale * sum_rows mean_h Q_h(s, a0),   a0 = the T-step chain of the online actor
//! ```
//!
//! and its gradient with respect to the actor's parameters only, by a
//! hand-written forward that keeps what the reverse pass needs and the
//! reverse pass over the T steps.
//!
//! **Forward.** Step k = 0..T-1 runs diffusion step t = T - k on x_t:
//!
//! ```text
//! z_0 = s W_0^s + x_t W_0^x + (emb(t) W_0^e + b_0),  h_l = mish(z_l),
//! z_l = h_{l-1} W_l + b_l (l = 1..n-1),  e = h_{n-1} W_n + b_n,
//! u   = a x_t - b e,  x0 = clip(u, -1, 1) (when clipping),
//! x_{t-1} = k0 x0 + kt x_t + sigma temperature z_t
//! ```
//!
//! with a, b, k0, kt, sigma the step's coefficients (DDPM: k0 = c0, kt = ct
//! of [`StepCoefs`]; DDIM: k0 = sqrt(abar_{t-1}) - sqrt(1 - abar_{t-1})
//! sqrt(abar_t) / sqrt(1 - abar_t), kt = sqrt(1 - abar_{t-1}) /
//! sqrt(1 - abar_t), no noise). s W_0^s is computed once, emb(t) W_0^e + b_0
//! once per step (one row). Every step's x_t, h_l and mish'(z_l) are kept,
//! each a contiguous B-row block, together with the clip mask
//! m = [-1 < u < 1] (the tape's clip rule).
//!
//! **Reverse pass.** With gamma = dL/dx_0 = scale * (1/H) sum_h dQ_h/da at
//! a0 (the critic's input gradient), for k = T-1 down to 0:
//!
//! ```text
//! g_x0 = k0 gamma ⊙ m,   g_e = -b g_x0,   gamma <- kt gamma + a g_x0
//! delta_{n-1} = (g_e W_n^T) ⊙ mish'(z_{n-1}),  delta_{l-1} = (delta_l W_l^T) ⊙ mish'(z_{l-1})
//! gamma += delta_0 (W_0^x)^T,   g_emb(t) = colsum(delta_0) (W_0^e)^T
//! ```
//!
//! The weight gradients are sums over the steps, accumulated as the pass
//! goes: dW_n += H_{n-1}^T g_e, dW_l += H_{l-1}^T delta_l,
//! dW_0^x += x_t^T delta_0; biases add column sums. The state and time
//! rows of W_0 are one product each at the end: dW_0^s = s^T sum_k delta_0,
//! dW_0^e = Emb^T C with C[k] = colsum(delta_0 of step k). The time
//! embedding's MLP (16 -> 32 -> Mish -> 32) then back-propagates
//! g_emb = C (W_0^e)^T over its T rows.
//!
//! The simple path is the chain on the tape ([`super::sampler::sample_tape_with`]);
//! `tests/it/denoised_chain.rs` pins this one against it.

use faer::{Accum, Par};

use super::config::SamplerKind;
use super::nets::mean_vars;
use super::nets::{Actor, Critic};
use super::nets::{TIME_DIM, fourier_features};
use super::sampler::{ChainNoise, SamplerOpts, StepCoefs, sample_tape_with};
use super::schedule::NoiseSchedule;
use crate::autograd::Tape;
use crate::nn::ParamSet;
use crate::tensor::{Float, Tensor, product_in};

/// Column sums of rows `lo..hi` of `m` (1 x cols).
fn col_sums<T: Float>(m: &Tensor<T>, lo: usize, hi: usize) -> Vec<T> {
    (0..m.cols()).map(|j| T::k_sum(&m.col(j)[lo..hi])).collect()
}

/// The chain step's coefficients `(a, b, k0, kt, sigma)` of the module docs.
fn step_coefficients(
    sched: &NoiseSchedule,
    t: usize,
    kind: SamplerKind,
) -> (f64, f64, f64, f64, f64) {
    let c = StepCoefs::new(sched, t);
    match kind {
        SamplerKind::Ddpm => (c.a, c.b, c.c0, c.ct, c.sigma),
        SamplerKind::Ddim => {
            let (ab, ab1) = (sched.alpha_bar[t], sched.alpha_bar[t - 1]);
            let r = (1.0 - ab1).sqrt() / (1.0 - ab).sqrt();
            (c.a, c.b, ab1.sqrt() - r * ab.sqrt(), r, 0.0)
        }
    }
}

/// How the critic's input gradient at a0 is computed: the fused kernel or
/// the tape (networks with LayerNorm).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CriticGrad {
    /// [`super::fused::mean_q_input_grad`].
    Fused,
    /// [`Critic::mean_q_input_grad`].
    Tape,
}

/// The sizes of one chain: batch B, state and action sizes, the actor's
/// hidden width and number of hidden layers n, the steps T, and the
/// number of kept blocks per step (x_t, the clip mask, H_0..H_{n-1},
/// D_0..D_{n-1}).
#[derive(Clone, Copy)]
struct Sizes {
    b: usize,
    obs: usize,
    d: usize,
    width: usize,
    nh: usize,
    steps: usize,
    per: usize,
}

/// The time embedding of every step t = T..1 (row k is t = T - k): the
/// Fourier features, the hidden activation and its Mish' (kept for the
/// reverse pass) and the embedding.
struct TimeRows<T: Float> {
    feats: Tensor<T>,
    th: Tensor<T>,
    td: Tensor<T>,
    emb: Tensor<T>,
}

/// The time embedding's MLP (16 -> 32 -> Mish -> 32) on the T step times.
fn time_rows<T: Float>(actor: &Actor<T>, steps: usize) -> TimeRows<T> {
    let times: Vec<f64> = (0..steps).map(|k| (steps - k) as f64).collect();
    let feats = fourier_features::<T>(&times);
    let tl = &actor.time.mlp.layers;
    assert!(
        tl.len() == 2 && actor.time.mlp.norms.is_none(),
        "the time embedding is 16 -> 32 -> Mish -> 32"
    );
    let mut tz = Tensor::zeros(steps, tl[0].fan_out());
    product_in(
        actor.time.mlp.precision,
        tz.as_mat_mut(),
        Accum::Replace,
        feats.as_mat(),
        tl[0].w.as_mat(),
        Par::Seq,
    );
    tz.add_bias(&tl[0].b);
    let mut th = Tensor::zeros(steps, tl[0].fan_out());
    let mut td = Tensor::zeros(steps, tl[0].fan_out());
    T::k_mish_with_grad(th.data_mut(), td.data_mut(), tz.data());
    let mut emb = Tensor::zeros(steps, TIME_DIM);
    product_in(
        actor.time.mlp.precision,
        emb.as_mat_mut(),
        Accum::Replace,
        th.as_mat(),
        tl[1].w.as_mat(),
        Par::Seq,
    );
    emb.add_bias(&tl[1].b);
    TimeRows { feats, th, td, emb }
}

/// The chain step's coefficients `(a, b, k0, kt)` as `T`.
fn step_coefficients_t<T: Float>(sched: &NoiseSchedule, t: usize, kind: SamplerKind) -> [T; 4] {
    let (ca, cb, k0, kt, _) = step_coefficients(sched, t, kind);
    [ca, cb, k0, kt].map(T::from_f64)
}

/// The forward pass of the module docs: runs the T steps from
/// `noise.start`, writing step k's x_t, clip mask, H_l and D_l into
/// `bufs[k * per..(k + 1) * per]`, and returns a0. `p` = s W_0^s and
/// `c[k]` = emb(t) W_0^e + b_0.
#[allow(clippy::too_many_arguments)] // the forward's inputs, each named as in the docs
fn forward_record<T: Float>(
    actor: &Actor<T>,
    sz: Sizes,
    sched: &NoiseSchedule,
    opts: SamplerOpts,
    noise: &ChainNoise<T>,
    p: &Tensor<T>,
    c: &Tensor<T>,
    bufs: &mut [Tensor<T>],
) -> Tensor<T> {
    let net = &actor.net;
    let Sizes {
        b,
        obs,
        d,
        width,
        nh,
        steps,
        per,
    } = sz;
    let w0_x = net.layers[0].w.as_mat().subrows(obs, d);
    for k in 0..steps {
        bufs[k * per].resize(b, d);
        bufs[k * per + 1].resize(b, d);
        for l in 0..2 * nh {
            bufs[k * per + 2 + l].resize(b, width);
        }
    }
    let mut x = noise.start.clone();
    let mut z = Tensor::zeros(b, width);
    let mut e = Tensor::zeros(b, d);
    let (lo, hi) = (-T::ONE, T::ONE);
    for k in 0..steps {
        let t = steps - k;
        let blk = &mut bufs[k * per..(k + 1) * per];
        let (xk, rest) = blk.split_first_mut().expect("buffers");
        let (mk, rest) = rest.split_first_mut().expect("buffers");
        let (hk, dk) = rest.split_at_mut(nh);
        xk.data_mut().copy_from_slice(x.data());
        for l in 0..nh {
            if l == 0 {
                product_in(
                    actor.net.precision,
                    z.as_mat_mut(),
                    Accum::Replace,
                    x.as_mat(),
                    w0_x,
                    Par::Seq,
                );
                T::k_add_assign(z.data_mut(), p.data());
                for j in 0..width {
                    T::k_add_scalar(z.col_mut(j), c.get(k, j));
                }
            } else {
                let layer = &net.layers[l];
                product_in(
                    actor.net.precision,
                    z.as_mat_mut(),
                    Accum::Replace,
                    hk[l - 1].as_mat(),
                    layer.w.as_mat(),
                    Par::Seq,
                );
                for (j, &bj) in layer.b.data().iter().enumerate() {
                    T::k_add_scalar(z.col_mut(j), bj);
                }
            }
            T::k_mish_with_grad(hk[l].data_mut(), dk[l].data_mut(), z.data());
        }
        let last = &net.layers[nh];
        product_in(
            actor.net.precision,
            e.as_mat_mut(),
            Accum::Replace,
            hk[nh - 1].as_mat(),
            last.w.as_mat(),
            Par::Seq,
        );
        e.add_bias(&last.b);
        // The chain step, elementwise in the tape's order of operations.
        let (ca, cb, k0, kt, sigma) = step_coefficients(sched, t, opts.kind);
        let [ca, cb, k0, kt] = [ca, cb, k0, kt].map(T::from_f64);
        let zs = T::from_f64(sigma * opts.temperature);
        let noise_t = (opts.kind == SamplerKind::Ddpm && t > 1).then(|| &noise.z[steps - t]);
        let mask = mk.data_mut();
        for (idx, ((xv, &ev), mv)) in x
            .data_mut()
            .iter_mut()
            .zip(e.data())
            .zip(mask.iter_mut())
            .enumerate()
        {
            let u = *xv * ca - ev * cb;
            let x0 = if opts.clip {
                *mv = if u > lo && u < hi { T::ONE } else { T::ZERO };
                if u < lo {
                    lo
                } else if u > hi {
                    hi
                } else {
                    u
                }
            } else {
                *mv = T::ONE;
                u
            };
            let mut next = x0 * k0 + *xv * kt;
            if let Some(nz) = noise_t {
                next += nz.data()[idx] * zs;
            }
            *xv = next;
        }
    }
    x
}

/// What the reverse pass sums over the steps: the actor network's weight
/// and bias gradients (the first layer's x_t rows only), C[k] =
/// colsum(Delta_0 of step k) and sum_k Delta_0.
struct ReverseSums<T: Float> {
    gw: Vec<Tensor<T>>,
    gb: Vec<Vec<T>>,
    c_grad: Tensor<T>,
    delta0_sum: Tensor<T>,
}

/// The reverse pass of the module docs over the recorded steps, from
/// gamma = dL/da0; Delta_l overwrites D_l in `bufs`.
fn reverse<T: Float>(
    actor: &Actor<T>,
    sz: Sizes,
    sched: &NoiseSchedule,
    kind: SamplerKind,
    mut gamma: Tensor<T>,
    bufs: &mut [Tensor<T>],
) -> ReverseSums<T> {
    let net = &actor.net;
    let Sizes {
        b,
        obs,
        d,
        width,
        nh,
        steps,
        per,
    } = sz;
    let w0_x = net.layers[0].w.as_mat().subrows(obs, d);
    let mut gw: Vec<Tensor<T>> = net
        .layers
        .iter()
        .map(|l| Tensor::zeros(l.fan_in(), l.fan_out()))
        .collect();
    let mut gb: Vec<Vec<T>> = net
        .layers
        .iter()
        .map(|l| vec![T::ZERO; l.fan_out()])
        .collect();
    let mut ge = Tensor::zeros(b, d);
    let mut tmp = Tensor::zeros(b, width);
    let mut c_grad = Tensor::zeros(steps, width); // C[k] = colsum(Delta_0[k])
    let mut delta0_sum = Tensor::zeros(b, width);
    let add_col_sums = |acc: &mut [T], m: &Tensor<T>| {
        for (j, a) in acc.iter_mut().enumerate() {
            *a += T::k_sum(m.col(j));
        }
    };
    for k in (0..steps).rev() {
        let t = steps - k;
        let [ca, cb, k0, kt] = step_coefficients_t::<T>(sched, t, kind);
        let blk = &mut bufs[k * per..(k + 1) * per];
        let (xk, rest) = blk.split_first_mut().expect("buffers");
        let (mk, rest) = rest.split_first_mut().expect("buffers");
        let (hk, dk) = rest.split_at_mut(nh);
        for ((gc, &mc), gev) in gamma
            .data_mut()
            .iter_mut()
            .zip(mk.data())
            .zip(ge.data_mut().iter_mut())
        {
            let g0 = *gc * k0 * mc;
            *gev = -(g0 * cb);
            *gc = *gc * kt + g0 * ca;
        }
        // The output layer, then delta_{n-1} = (g_e W_n^T) ⊙ D_{n-1}.
        product_in(
            actor.net.precision,
            gw[nh].as_mat_mut(),
            Accum::Add,
            hk[nh - 1].as_mat().transpose(),
            ge.as_mat(),
            Par::Seq,
        );
        add_col_sums(&mut gb[nh], &ge);
        product_in(
            actor.net.precision,
            tmp.as_mat_mut(),
            Accum::Replace,
            ge.as_mat(),
            net.layers[nh].w.as_mat().transpose(),
            Par::Seq,
        );
        for l in (0..nh).rev() {
            T::k_mul_assign(dk[l].data_mut(), tmp.data());
            let delta = &dk[l];
            add_col_sums(&mut gb[l], delta);
            if l > 0 {
                product_in(
                    actor.net.precision,
                    gw[l].as_mat_mut(),
                    Accum::Add,
                    hk[l - 1].as_mat().transpose(),
                    delta.as_mat(),
                    Par::Seq,
                );
                product_in(
                    actor.net.precision,
                    tmp.as_mat_mut(),
                    Accum::Replace,
                    delta.as_mat(),
                    net.layers[l].w.as_mat().transpose(),
                    Par::Seq,
                );
            }
        }
        let delta0 = &dk[0];
        product_in(
            actor.net.precision,
            gw[0].as_mat_mut().subrows_mut(obs, d),
            Accum::Add,
            xk.as_mat().transpose(),
            delta0.as_mat(),
            Par::Seq,
        );
        product_in(
            actor.net.precision,
            gamma.as_mat_mut(),
            Accum::Add,
            delta0.as_mat(),
            w0_x.transpose(),
            Par::Seq,
        );
        for j in 0..width {
            c_grad.set(k, j, T::k_sum(delta0.col(j)));
        }
        T::k_add_assign(delta0_sum.data_mut(), delta0.data());
    }
    ReverseSums {
        gw,
        gb,
        c_grad,
        delta0_sum,
    }
}

/// The time embedding MLP's gradients `[dW_0, db_0, dW_1, db_1]` from
/// g_emb = C (W_0^e)^T over its T rows.
fn time_grads<T: Float>(
    actor: &Actor<T>,
    rows: &TimeRows<T>,
    c_grad: &Tensor<T>,
    w0_e: faer::MatRef<'_, T>,
) -> Vec<Tensor<T>> {
    let tl = &actor.time.mlp.layers;
    let steps = c_grad.rows();
    let mut g_emb = Tensor::zeros(steps, TIME_DIM);
    product_in(
        actor.net.precision,
        g_emb.as_mat_mut(),
        Accum::Replace,
        c_grad.as_mat(),
        w0_e.transpose(),
        Par::Seq,
    );
    let mut gw_t1 = Tensor::zeros(tl[1].fan_in(), TIME_DIM);
    product_in(
        actor.time.mlp.precision,
        gw_t1.as_mat_mut(),
        Accum::Replace,
        rows.th.as_mat().transpose(),
        g_emb.as_mat(),
        Par::Seq,
    );
    let gb_t1 = Tensor::from_col_major(1, TIME_DIM, col_sums(&g_emb, 0, steps));
    let mut du = Tensor::zeros(steps, tl[0].fan_out());
    product_in(
        actor.time.mlp.precision,
        du.as_mat_mut(),
        Accum::Replace,
        g_emb.as_mat(),
        tl[1].w.as_mat().transpose(),
        Par::Seq,
    );
    let du_data = du.data().to_vec();
    T::k_mul(du.data_mut(), &du_data, rows.td.data());
    let mut gw_t0 = Tensor::zeros(tl[0].fan_in(), tl[0].fan_out());
    product_in(
        actor.time.mlp.precision,
        gw_t0.as_mat_mut(),
        Accum::Replace,
        rows.feats.as_mat().transpose(),
        du.as_mat(),
        Par::Seq,
    );
    let gb_t0 = Tensor::from_col_major(1, tl[0].fan_out(), col_sums(&du, 0, steps));
    vec![gw_t0, gb_t0, gw_t1, gb_t1]
}

/// The value `scale * sum_rows mean_h Q_h(s, a0)` with a0 the chain of
/// `actor` from `noise`, and its gradient with respect to the actor's
/// parameters in [`ParamSet::params`] order (module docs): the time rows,
/// the recording forward, the critic's gamma, the reverse pass, then the
/// first layer's state and time rows and the time MLP. The actor must
/// have no LayerNorm and equal hidden widths (every actor does).
#[allow(clippy::too_many_arguments)] // the chain's inputs, each named as in the docs
pub fn chain_value_and_grad<T: Float>(
    actor: &Actor<T>,
    critic: &Critic<T>,
    critic_grad: CriticGrad,
    sched: &NoiseSchedule,
    s: &Tensor<T>,
    opts: SamplerOpts,
    noise: &ChainNoise<T>,
    scale: f64,
    ws: &super::fused::Workspaces<T>,
) -> (f64, Vec<Tensor<T>>) {
    let net = &actor.net;
    let nl = net.layers.len(); // n + 1 linear layers: n hidden
    let nh = nl - 1;
    assert!(
        net.norms.is_none() && net.activation == crate::nn::Activation::Mish && nh >= 1,
        "the tape-free chain needs an actor without LayerNorm"
    );
    let (b, obs) = s.shape();
    let d = actor.act_dim();
    let width = net.layers[0].fan_out();
    let steps = sched.steps;
    let sz = Sizes {
        b,
        obs,
        d,
        width,
        nh,
        steps,
        per: 2 + 2 * nh,
    };
    let w0 = &net.layers[0].w;
    let w0_s = w0.as_mat().subrows(0, obs);
    let w0_e = w0.as_mat().subrows(obs + d, TIME_DIM);

    let rows = time_rows(actor, steps);
    // c[k] = emb(t) W_0^e + b_0.
    let mut c = Tensor::zeros(steps, width);
    product_in(
        actor.net.precision,
        c.as_mat_mut(),
        Accum::Replace,
        rows.emb.as_mat(),
        w0_e,
        Par::Seq,
    );
    c.add_bias(&net.layers[0].b);
    // P = s W_0^s.
    let mut p = Tensor::zeros(b, width);
    product_in(
        actor.net.precision,
        p.as_mat_mut(),
        Accum::Replace,
        s.as_mat(),
        w0_s,
        Par::Seq,
    );

    // The kept blocks come from the workspace pool; every entry is written
    // before it is read.
    let mut scratch = ws.take();
    let bufs = scratch.extra(sz.per * steps);
    let a0 = forward_record(actor, sz, sched, opts, noise, &p, &c, bufs);

    // gamma = dL/da0 from the critic.
    let (qgrad, qs) = match critic_grad {
        CriticGrad::Fused => super::fused::mean_q_input_grad(critic, s, &a0, ws),
        CriticGrad::Tape => critic.mean_q_input_grad(s, &a0),
    };
    let h = qs.len() as f64;
    let value = scale
        * qs.iter()
            .map(|q| q.data().iter().map(|v| v.to_f64()).sum::<f64>())
            .sum::<f64>()
        / h;
    let mut gamma = qgrad;
    gamma.scale_inplace(T::from_f64(scale));
    let ReverseSums {
        mut gw,
        gb,
        c_grad,
        delta0_sum,
    } = reverse(actor, sz, sched, opts.kind, gamma, bufs);
    ws.give(scratch);

    // The first layer's state and time-embedding rows.
    product_in(
        actor.net.precision,
        gw[0].as_mat_mut().subrows_mut(0, obs),
        Accum::Replace,
        s.as_mat().transpose(),
        delta0_sum.as_mat(),
        Par::Seq,
    );
    product_in(
        actor.net.precision,
        gw[0].as_mat_mut().subrows_mut(obs + d, TIME_DIM),
        Accum::Replace,
        rows.emb.as_mat().transpose(),
        c_grad.as_mat(),
        Par::Seq,
    );
    debug_assert_eq!(gw[0].rows(), net.layers[0].fan_in());
    let mut grads = time_grads(actor, &rows, &c_grad, w0_e);
    for (w, bias) in gw.into_iter().zip(gb) {
        let n = bias.len();
        grads.push(w);
        grads.push(Tensor::from_col_major(1, n, bias));
    }
    debug_assert_eq!(
        grads.iter().map(|g| g.shape()).collect::<Vec<_>>(),
        actor.shapes()
    );
    (value, grads)
}

/// The simple path of [`chain_value_and_grad`]: the chain and the ensemble
/// on one tape, differentiated with respect to the actor's parameters.
pub fn chain_value_and_grad_tape<T: Float>(
    actor: &Actor<T>,
    critic: &Critic<T>,
    sched: &NoiseSchedule,
    s: &Tensor<T>,
    opts: SamplerOpts,
    noise: &ChainNoise<T>,
    scale: f64,
) -> (f64, Vec<Tensor<T>>) {
    let mut tape = Tape::new();
    let sv = tape.leaf(s.clone(), false);
    let vars = actor.bind(&mut tape, true);
    let a0 = sample_tape_with(actor, &mut tape, &vars, sched, sv, opts, noise);
    let (outs, _) = critic.forward_tape(&mut tape, sv, a0, false);
    let q = mean_vars(&mut tape, &outs);
    let qs = tape.sum(q);
    let loss = tape.scale(qs, scale);
    let mut g = tape.backward(loss);
    let value = tape.value(loss).get(0, 0).to_f64();
    (value, g.take_or_zeros(&vars, &actor.shapes()))
}
