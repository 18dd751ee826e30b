//! The tape-free `denoised` chain (`dac::dac::denoised`) against the chain
//! on the tape it replaces: the value scale * sum_rows mean_h Q_h(s, a0) and
//! its gradient with respect to every actor parameter, for DDPM and DDIM,
//! with and without clipping, fused and tape critics; to 1e-9 relative in
//! f64 and 1e-5 in f32. Also: the agent's denoised guidance clips x0_hat
//! in its differentiated chain even when `clip_sample` is off.

use dac::dac::Agent;
use dac::dac::config::{DacConfig, Guidance, SamplerKind};
use dac::dac::denoised::chain_value_and_grad_tape as denoised_part_tape;
use dac::dac::denoised::{CriticGrad, chain_value_and_grad};
use dac::dac::fused::Workspaces;
use dac::dac::nets::{Actor, Critic};
use dac::dac::sampler::{ChainNoise, SamplerOpts, sample_with};
use dac::dac::schedule::{NoiseSchedule, ScheduleKind};
use dac::data::Batch;
use dac::nn::ParamSet;
use dac::tensor::{Float, Rng, Tensor};

use crate::support::{central_difference, rel};

fn cfg(layer_norm: bool) -> DacConfig {
    DacConfig {
        obs_dim: 3,
        act_dim: 2,
        hidden: 16,
        layers: 3,
        diffusion_steps: 7,
        ensemble: 3,
        critic_layer_norm: layer_norm,
        ..DacConfig::default()
    }
}

/// Random nonzero biases so the bias terms are exercised too.
fn randomise<T: Float, P: ParamSet<T>>(net: &mut P, rng: &mut Rng) {
    for p in net.params_mut() {
        if p.rows() == 1 {
            p.fill_uniform(rng, -0.5, 0.5);
        }
    }
}

struct Case<T> {
    actor: Actor<T>,
    critic: Critic<T>,
    s: Tensor<T>,
    noise: ChainNoise<T>,
    sched: NoiseSchedule,
}

fn case<T: Float>(layer_norm: bool, kind: SamplerKind, seed: u64) -> Case<T> {
    let c = cfg(layer_norm);
    let mut rng = Rng::new(seed);
    let mut actor = Actor::<T>::new(&c, &mut rng);
    let mut critic = Critic::<T>::new(&c, &mut rng);
    randomise(&mut actor, &mut rng);
    randomise(&mut critic, &mut rng);
    let sched = NoiseSchedule::new(ScheduleKind::Vp, c.diffusion_steps);
    let b = 9;
    let s = Tensor::rand_uniform(b, c.obs_dim, -1.0, 1.0, &mut rng);
    let noise = ChainNoise::draw(b, c.act_dim, &sched, kind, &mut rng);
    Case {
        actor,
        critic,
        s,
        noise,
        sched,
    }
}

/// Compares the two paths; returns (value rel error, max grad rel error).
fn compare<T: Float>(c: &Case<T>, opts: SamplerOpts, critic_grad: CriticGrad) -> (f64, f64) {
    let scale = -0.37;
    let ws = Workspaces::default();
    let (v_fast, g_fast) = chain_value_and_grad(
        &c.actor,
        &c.critic,
        critic_grad,
        &c.sched,
        &c.s,
        opts,
        &c.noise,
        scale,
        &ws,
    );
    let (v_ref, g_ref) =
        denoised_part_tape(&c.actor, &c.critic, &c.sched, &c.s, opts, &c.noise, scale);
    assert_eq!(g_fast.len(), g_ref.len());
    let dv = (v_fast - v_ref).abs() / v_ref.abs().max(1e-30);
    let dg = g_fast
        .iter()
        .zip(&g_ref)
        .map(|(a, b)| rel(a, b))
        .fold(0.0, f64::max);
    // Every parameter gets a gradient (none of the references is all zero),
    // except for clipped DDIM: its deterministic chain from N(0, I) keeps
    // x0_hat on the clip bounds at every step for an untrained actor, so
    // every gradient is zero on both paths.
    let all_clipped = opts.clip && opts.kind == SamplerKind::Ddim;
    for (k, g) in g_ref.iter().enumerate().filter(|_| !all_clipped) {
        assert!(
            g.data().iter().any(|v| v.to_f64() != 0.0),
            "parameter {k} has a zero reference gradient"
        );
    }
    (dv, dg)
}

/// How many entries of the unclipped chain's x0_hat leave [-1, 1] (to
/// show the clipped cases really clip).
fn unclipped_excursions<T: Float>(c: &Case<T>) -> usize {
    // The first step's x0_hat, recomputed here.
    let t = c.sched.steps;
    let e = c.actor.forward(&c.s, &c.noise.start, t);
    let x0 = dac::dac::sampler::x0_hat(&c.sched, t, &c.noise.start, &e, false);
    x0.data().iter().filter(|v| v.to_f64().abs() > 1.0).count()
}

fn opts(kind: SamplerKind, clip: bool) -> SamplerOpts {
    SamplerOpts {
        kind,
        clip,
        temperature: 1.0,
    }
}

#[test]
fn tape_free_chain_equals_the_tape_in_f64() {
    for (kind, seed) in [(SamplerKind::Ddpm, 3), (SamplerKind::Ddim, 30)] {
        for clip in [true, false] {
            for (layer_norm, cg) in [(false, CriticGrad::Fused), (true, CriticGrad::Tape)] {
                let c = case::<f64>(layer_norm, kind, seed + clip as u64);
                if clip {
                    assert!(
                        unclipped_excursions(&c) > 0,
                        "the clipped case must clip something"
                    );
                }
                let (dv, dg) = compare(&c, opts(kind, clip), cg);
                assert!(
                    dv < 1e-9 && dg < 1e-9,
                    "{kind:?} clip {clip} ln {layer_norm}: value {dv:e}, grads {dg:e}"
                );
            }
        }
    }
}

#[test]
fn tape_free_chain_equals_the_tape_in_f32() {
    for kind in [SamplerKind::Ddpm, SamplerKind::Ddim] {
        for clip in [true, false] {
            let c = case::<f32>(false, kind, 11 + clip as u64);
            let (dv, dg) = compare(&c, opts(kind, clip), CriticGrad::Fused);
            assert!(
                dv < 1e-5 && dg < 1e-5,
                "{kind:?} clip {clip}: value {dv:e}, grads {dg:e}"
            );
        }
    }
}

#[test]
fn tape_free_chain_gradient_matches_central_differences() {
    // One parameter entry of every tensor, against central differences of
    // the value in f64 (clipping off: the value is smooth).
    let c = case::<f64>(false, SamplerKind::Ddpm, 21);
    let o = opts(SamplerKind::Ddpm, false);
    let ws = Workspaces::default();
    let scale = 0.5;
    let value = |a: &Actor<f64>| {
        chain_value_and_grad(
            a,
            &c.critic,
            CriticGrad::Fused,
            &c.sched,
            &c.s,
            o,
            &c.noise,
            scale,
            &ws,
        )
    };
    let (_, g) = value(&c.actor);
    for (k, gk) in g.iter().enumerate() {
        let idx = (7 * k + 3) % gk.len();
        let fd = central_difference(
            |dx| {
                let mut a = c.actor.clone();
                a.params_mut()[k].data_mut()[idx] += dx;
                value(&a).0
            },
            1e-6,
        );
        let an = gk.data()[idx];
        assert!(
            (fd - an).abs() <= 1e-6 * (1.0 + an.abs()),
            "parameter {k}[{idx}]: analytic {an}, central difference {fd}"
        );
    }
}

#[test]
fn agent_denoised_chain_clips_x0_even_without_sampler_clipping() {
    let mut cfg = DacConfig::bandit(Guidance::Denoised);
    cfg.diffusion_steps = 6;
    cfg.hidden = 16;
    cfg.batch_size = 8;
    assert!(!cfg.clip_sample, "the bandit turns sampler clipping off");
    let mut agent = Agent::<f64>::new(cfg.clone(), 5).unwrap();
    // A large output layer makes the chain's x0_hat leave [-1, 1].
    let last = agent.actor.net.layers.len() - 1;
    agent.actor.net.layers[last].w.scale_inplace(20.0);
    let b = cfg.batch_size;
    let mut rng = Rng::new(9);
    let batch = Batch {
        s: Tensor::zeros(b, 1),
        a: Tensor::rand_uniform(b, 2, -1.0, 1.0, &mut rng),
        r: Tensor::rand_uniform(b, 1, -1.0, 0.0, &mut rng),
        s2: Tensor::zeros(b, 1),
        mask: Tensor::zeros(b, 1),
    };
    let inp = agent.draw_actor_inputs(&batch.a);
    let chain_rng = Rng::new(77);
    let loss = agent.actor_loss(&batch, &inp, &mut chain_rng.clone());
    let sched = agent.schedule();
    let noise = ChainNoise::draw(b, 2, &sched, SamplerKind::Ddpm, &mut chain_rng.clone());
    let scale = -1.0 / (loss.q_norm + 1e-6) / b as f64;
    let with = |clip: bool| {
        let o = opts(SamplerKind::Ddpm, clip);
        let half = b / 2;
        let part = |lo: usize, hi: usize| {
            denoised_part_tape(
                &agent.actor,
                &agent.critic_tar,
                &sched,
                &agent_rows(&batch.s, lo, hi),
                o,
                &noise.rows(lo, hi),
                scale,
            )
            .0
        };
        part(0, half) + part(half, b)
    };
    let (clipped, unclipped) = (with(true), with(false));
    // The unclipped chain leaves [-1, 1] ...
    let a0 = sample_with(
        &agent.actor,
        &sched,
        &batch.s,
        opts(SamplerKind::Ddpm, false),
        &noise,
        None,
    );
    assert!(
        a0.data().iter().any(|v| v.abs() > 1.0),
        "the unclipped chain should leave [-1, 1]"
    );
    // ... and the agent's guidance is the clipped chain's value.
    assert!(
        (loss.guidance - clipped).abs() < 1e-9 * clipped.abs().max(1.0),
        "guidance {} vs clipped {clipped}",
        loss.guidance
    );
    assert!(
        (loss.guidance - unclipped).abs() > 1e-6,
        "guidance {} equals the unclipped chain's {unclipped}",
        loss.guidance
    );
}

fn agent_rows(s: &Tensor<f64>, lo: usize, hi: usize) -> Tensor<f64> {
    s.rows_range(lo, hi)
}
