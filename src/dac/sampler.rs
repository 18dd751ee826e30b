//! Sampling actions from the diffusion policy (docs/ALGORITHM.md section 3).
//!
//! DDPM with x0 clipping, from x_T ~ N(0, I), for t = T down to 1:
//!
//! ```text
//! e       = eps(s, x_t, t)
//! x0_hat  = (x_t - sqrt(1 - abar_t) e) / sqrt(abar_t),  clipped to [-1, 1]
//! x_{t-1} = ( sqrt(abar_{t-1}) (1 - alpha_t) x0_hat
//!           + sqrt(alpha_t) (1 - abar_{t-1}) x_t ) / (1 - abar_t)
//! x_{t-1} += sqrt(1 - alpha_t) temperature z,  z ~ N(0, I),  if t > 1
//! ```
//!
//! returning x_0 unclipped. DDIM (deterministic, over the same T steps) uses
//! the same x0_hat, re-derives the noise it implies,
//! e' = (x_t - sqrt(abar_t) x0_hat) / sqrt(1 - abar_t), and sets
//! x_{t-1} = sqrt(abar_{t-1}) x0_hat + sqrt(1 - abar_{t-1}) e'.
//!
//! Q-guided sampling (an option) replaces e by
//! e - (1 / eta) sqrt(1 - abar_t) grad_x mean_h Q_h(s, x_t) before the step.
//!
//! [`sample_tape`] builds the same DDPM chain on a tape so a loss on x_0 can
//! be differentiated through every step (the `denoised` guidance).

use super::config::SamplerKind;
use super::nets::{Actor, Critic};
use super::schedule::NoiseSchedule;
use crate::autograd::{Tape, Var};
use crate::tensor::{Float, Rng, Tensor};
use rayon::prelude::*;

/// How to sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SamplerOpts {
    /// DDPM or DDIM.
    pub kind: SamplerKind,
    /// Clip x0_hat to [-1, 1].
    pub clip: bool,
    /// Scale of the noise added at each DDPM step.
    pub temperature: f64,
}

/// Q-guidance inside the sampling loop.
#[derive(Clone, Copy)]
pub struct Guide<'a, T> {
    /// The critic whose mean Q guides.
    pub critic: &'a Critic<T>,
    /// The guidance is scaled by 1 / eta.
    pub eta: f64,
}

/// The coefficients of one step: x0_hat = a x_t - b e; DDPM mean
/// = c0 x0_hat + ct x_t; noise scale sigma (0 at t = 1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepCoefs {
    /// 1 / sqrt(abar_t).
    pub a: f64,
    /// sqrt(1 - abar_t) / sqrt(abar_t).
    pub b: f64,
    /// sqrt(abar_{t-1}) (1 - alpha_t) / (1 - abar_t).
    pub c0: f64,
    /// sqrt(alpha_t) (1 - abar_{t-1}) / (1 - abar_t).
    pub ct: f64,
    /// sqrt(1 - alpha_t) for t > 1, else 0.
    pub sigma: f64,
}

impl StepCoefs {
    /// The coefficients of step `t` (1..=T).
    pub fn new(s: &NoiseSchedule, t: usize) -> Self {
        assert!(
            (1..=s.steps).contains(&t),
            "step {t} outside 1..={}",
            s.steps
        );
        let (ab, ab1, al) = (s.alpha_bar[t], s.alpha_bar[t - 1], s.alpha[t]);
        StepCoefs {
            a: 1.0 / ab.sqrt(),
            b: (1.0 - ab).sqrt() / ab.sqrt(),
            c0: ab1.sqrt() * (1.0 - al) / (1.0 - ab),
            ct: al.sqrt() * (1.0 - ab1) / (1.0 - ab),
            sigma: if t > 1 { (1.0 - al).sqrt() } else { 0.0 },
        }
    }
}

/// x0_hat = (x_t - sqrt(1 - abar_t) e) / sqrt(abar_t), optionally clipped.
pub fn x0_hat<T: Float>(
    s: &NoiseSchedule,
    t: usize,
    x_t: &Tensor<T>,
    e: &Tensor<T>,
    clip: bool,
) -> Tensor<T> {
    let mut x0 = Tensor::zeros(x_t.rows(), x_t.cols());
    x0_hat_into(s, t, x0.data_mut(), x_t.data(), e.data(), clip);
    x0
}

/// [`x0_hat`] elementwise into `x0`.
fn x0_hat_into<T: Float>(s: &NoiseSchedule, t: usize, x0: &mut [T], x: &[T], e: &[T], clip: bool) {
    let c = StepCoefs::new(s, t);
    T::k_scale(x0, x, T::from_f64(c.a));
    T::k_axpy(x0, T::from_f64(-c.b), e);
    if clip {
        T::k_clip_inplace(x0, -T::ONE, T::ONE);
    }
}

/// One step of the chain from `t` to `t - 1` with no noise added: the
/// DDPM posterior mean, or the deterministic DDIM step.
pub fn noise_free_step<T: Float>(
    s: &NoiseSchedule,
    t: usize,
    kind: SamplerKind,
    x_t: &Tensor<T>,
    e: &Tensor<T>,
    clip: bool,
) -> Tensor<T> {
    let opts = SamplerOpts {
        kind,
        clip,
        temperature: 1.0,
    };
    step_new(s, t, opts, x_t, e)
}

/// [`chain_step`] into a new tensor, with zero DDPM noise (the mean).
fn step_new<T: Float>(
    s: &NoiseSchedule,
    t: usize,
    opts: SamplerOpts,
    x_t: &Tensor<T>,
    e: &Tensor<T>,
) -> Tensor<T> {
    let mut x = x_t.clone();
    let mut x0 = Tensor::zeros(x.rows(), x.cols());
    let zero = vec![T::ZERO; x.len()];
    chain_step(
        s,
        t,
        opts,
        x.data_mut(),
        e.data(),
        x0.data_mut(),
        Some(&zero),
    );
    x
}

/// Rows per block when [`sample`] splits a large batch across threads.
pub const SAMPLE_BLOCK_ROWS: usize = 1280;

/// Samples one action per row of `s` from `actor`.
///
/// The chain's noise is drawn first (x_T, then z_T .. z_2); batches of more
/// than [`SAMPLE_BLOCK_ROWS`] rows are then cut into blocks of that many
/// rows that run in parallel. The split depends only on the row count, so
/// results do not depend on the thread count.
pub fn sample<T: Float>(
    actor: &Actor<T>,
    sched: &NoiseSchedule,
    s: &Tensor<T>,
    opts: SamplerOpts,
    rng: &mut Rng,
    guide: Option<Guide<'_, T>>,
) -> Tensor<T> {
    let noise = ChainNoise::draw(s.rows(), actor.act_dim(), sched, opts.kind, rng);
    sample_given(actor, sched, s, opts, &noise, guide)
}

/// [`sample`] with the chain's noise given: one block on the calling
/// thread, or blocks of [`SAMPLE_BLOCK_ROWS`] rows in parallel.
pub fn sample_given<T: Float>(
    actor: &Actor<T>,
    sched: &NoiseSchedule,
    s: &Tensor<T>,
    opts: SamplerOpts,
    noise: &ChainNoise<T>,
    guide: Option<Guide<'_, T>>,
) -> Tensor<T> {
    if s.rows() <= SAMPLE_BLOCK_ROWS {
        return sample_with(actor, sched, s, opts, noise, guide);
    }
    sample_blocks(actor, sched, s, opts, noise, guide)
}

fn sample_blocks<T: Float>(
    actor: &Actor<T>,
    sched: &NoiseSchedule,
    s: &Tensor<T>,
    opts: SamplerOpts,
    noise: &ChainNoise<T>,
    guide: Option<Guide<'_, T>>,
) -> Tensor<T> {
    let rows = s.rows();
    let blocks: Vec<(usize, usize)> = (0..rows)
        .step_by(SAMPLE_BLOCK_ROWS)
        .map(|lo| (lo, (lo + SAMPLE_BLOCK_ROWS).min(rows)))
        .collect();
    let parts: Vec<Tensor<T>> = blocks
        .par_iter()
        .map(|&(lo, hi)| {
            sample_with(
                actor,
                sched,
                &s.rows_range(lo, hi),
                opts,
                &noise.rows(lo, hi),
                guide,
            )
        })
        .collect();
    let mut out = Tensor::zeros(rows, actor.act_dim());
    for (&(lo, hi), p) in blocks.iter().zip(&parts) {
        for j in 0..out.cols() {
            out.col_mut(j)[lo..hi].copy_from_slice(p.col(j));
        }
    }
    out
}

/// [`sample`] with the chain's noise given, on the calling thread.
pub fn sample_with<T: Float>(
    actor: &Actor<T>,
    sched: &NoiseSchedule,
    s: &Tensor<T>,
    opts: SamplerOpts,
    noise: &ChainNoise<T>,
    guide: Option<Guide<'_, T>>,
) -> Tensor<T> {
    let mut x = noise.start.clone();
    let mut x0 = Tensor::zeros(x.rows(), x.cols());
    for t in (1..=sched.steps).rev() {
        let mut e = actor.forward(s, &x, t);
        if let Some(g) = guide {
            let (grad, _) = g.critic.mean_q_input_grad(s, &x);
            let c = -(1.0 - sched.alpha_bar[t]).sqrt() / g.eta;
            T::k_axpy(e.data_mut(), T::from_f64(c), grad.data());
        }
        let z = noise.z.get(sched.steps - t).map(|z| z.data());
        chain_step(sched, t, opts, x.data_mut(), e.data(), x0.data_mut(), z);
    }
    x
}

/// One step of the chain in place, elementwise: `x` holds x_t on entry
/// and x_{t-1} on return, `e` is the (possibly guided) noise prediction,
/// `x0` is scratch of the same length and `z` the step's DDPM noise (used
/// when t > 1). Every tape-free sampler step goes through here.
pub fn chain_step<T: Float>(
    sched: &NoiseSchedule,
    t: usize,
    opts: SamplerOpts,
    x: &mut [T],
    e: &[T],
    x0: &mut [T],
    z: Option<&[T]>,
) {
    let c = StepCoefs::new(sched, t);
    x0_hat_into(sched, t, x0, x, e, opts.clip);
    match opts.kind {
        SamplerKind::Ddpm => {
            T::k_scale_inplace(x0, T::from_f64(c.c0));
            T::k_axpy(x0, T::from_f64(c.ct), x);
            if t > 1 {
                let z = z.expect("DDPM steps t > 1 need their noise");
                T::k_axpy(x0, T::from_f64(c.sigma * opts.temperature), z);
            }
        }
        SamplerKind::Ddim => {
            let (ab, ab1) = (sched.alpha_bar[t], sched.alpha_bar[t - 1]);
            // x <- e' = (x_t - sqrt(abar_t) x0) / sqrt(1 - abar_t)
            T::k_scale_inplace(x, T::from_f64(1.0 / (1.0 - ab).sqrt()));
            T::k_axpy(x, T::from_f64(-ab.sqrt() / (1.0 - ab).sqrt()), x0);
            T::k_scale_inplace(x0, T::from_f64(ab1.sqrt()));
            T::k_axpy(x0, T::from_f64((1.0 - ab1).sqrt()), x);
        }
    }
    x.copy_from_slice(x0);
}

/// The noise one sampling chain uses: the start x_T and, for DDPM, the
/// z of steps t = T, ..., 2 (`z[k]` is step T - k), in the order [`sample`]
/// draws them.
#[derive(Clone, Debug, PartialEq)]
pub struct ChainNoise<T> {
    /// x_T ~ N(0, I).
    pub start: Tensor<T>,
    /// Per-step noise (empty for DDIM).
    pub z: Vec<Tensor<T>>,
}

impl<T: Float> ChainNoise<T> {
    /// Draws the noise of a `rows x d` chain.
    pub fn draw(
        rows: usize,
        d: usize,
        sched: &NoiseSchedule,
        kind: SamplerKind,
        rng: &mut Rng,
    ) -> Self {
        let start = Tensor::randn(rows, d, rng);
        let z = match kind {
            SamplerKind::Ddpm => (2..=sched.steps)
                .rev()
                .map(|_| Tensor::randn(rows, d, rng))
                .collect(),
            SamplerKind::Ddim => Vec::new(),
        };
        ChainNoise { start, z }
    }

    /// The noise of rows `lo..hi` only.
    pub fn rows(&self, lo: usize, hi: usize) -> Self {
        ChainNoise {
            start: self.start.rows_range(lo, hi),
            z: self.z.iter().map(|z| z.rows_range(lo, hi)).collect(),
        }
    }
}

/// The DDPM chain on a tape, with the actor's parameters bound once as
/// `actor_vars` (so gradients from every step accumulate into them). The
/// starting noise and per-step noises are drawn from `rng` as in [`sample`].
pub fn sample_tape<T: Float>(
    actor: &Actor<T>,
    tape: &mut Tape<'_, T>,
    actor_vars: &[Var],
    sched: &NoiseSchedule,
    s: Var,
    opts: SamplerOpts,
    rng: &mut Rng,
) -> Var {
    let noise = ChainNoise::draw(tape.value(s).rows(), actor.act_dim(), sched, opts.kind, rng);
    sample_tape_with(actor, tape, actor_vars, sched, s, opts, &noise)
}

/// [`sample_tape`] with the chain's noise given.
pub fn sample_tape_with<T: Float>(
    actor: &Actor<T>,
    tape: &mut Tape<'_, T>,
    actor_vars: &[Var],
    sched: &NoiseSchedule,
    s: Var,
    opts: SamplerOpts,
    noise: &ChainNoise<T>,
) -> Var {
    let mut x = tape.leaf(noise.start.clone(), false);
    for t in (1..=sched.steps).rev() {
        let e = actor.apply_same_t(tape, s, x, t, actor_vars);
        let c = StepCoefs::new(sched, t);
        let xa = tape.scale(x, c.a);
        let eb = tape.scale(e, c.b);
        let mut x0 = tape.sub(xa, eb);
        if opts.clip {
            x0 = tape.clip(x0, -1.0, 1.0);
        }
        let next = match opts.kind {
            SamplerKind::Ddpm => {
                let p0 = tape.scale(x0, c.c0);
                let pt = tape.scale(x, c.ct);
                let mut m = tape.add(p0, pt);
                if t > 1 {
                    let mut z = noise.z[sched.steps - t].clone();
                    z.scale_inplace(T::from_f64(c.sigma * opts.temperature));
                    let zv = tape.leaf(z, false);
                    m = tape.add(m, zv);
                }
                m
            }
            SamplerKind::Ddim => {
                let (ab, ab1) = (sched.alpha_bar[t], sched.alpha_bar[t - 1]);
                let e1 = tape.scale(x, 1.0 / (1.0 - ab).sqrt());
                let e2 = tape.scale(x0, -ab.sqrt() / (1.0 - ab).sqrt());
                let e_implied = tape.add(e1, e2);
                let p0 = tape.scale(x0, ab1.sqrt());
                let pe = tape.scale(e_implied, (1.0 - ab1).sqrt());
                tape.add(p0, pe)
            }
        };
        x = next;
    }
    x
}
