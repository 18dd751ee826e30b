//! The fused, tape-free paths (`dac::dac::fused`) against the simple paths
//! they replace, on random networks: target-actor sampling over repeated
//! states, the target ensemble on repeated states, the guidance input
//! gradient (also against central differences in f64), acting, and whole
//! training steps; workspace reuse (the second and tenth step equal a fresh
//! computation); independence of the thread count.
//!
//! Tolerances: f64 comparisons at 1e-10 relative (the paths differ only in
//! summation order); f32 forward values and gradients at 1e-5 relative to
//! the largest magnitude of the reference, whole-step statistics at 1e-4.

use dac::dac::config::{DacConfig, SamplerKind};
use dac::dac::engine::Paths;
use dac::dac::fused::{self, Workspaces};
use dac::dac::nets::{Actor, Critic};
use dac::dac::policy::FrozenPolicy;
use dac::dac::sampler::{SAMPLE_BLOCK_ROWS, SamplerOpts, sample};
use dac::dac::schedule::{NoiseSchedule, ScheduleKind};
use dac::dac::{Agent, StepStats};
use dac::data::Batch;
use dac::nn::ParamSet;
use dac::tensor::{Float, Rng, Tensor};

use crate::support::{rel, stats_rel};

fn cfg(obs: usize, act: usize, hidden: usize) -> DacConfig {
    DacConfig {
        obs_dim: obs,
        act_dim: act,
        hidden,
        layers: 3,
        diffusion_steps: 5,
        ensemble: 4,
        n_q: 10,
        n_a: 10,
        batch_size: 64,
        total_steps: 1000,
        ..DacConfig::default()
    }
}

/// Random nonzero biases so the bias terms are exercised too.
fn randomise_biases<T: Float, P: ParamSet<T>>(net: &mut P, rng: &mut Rng) {
    for p in net.params_mut() {
        if p.rows() == 1 {
            p.fill_uniform(rng, -0.5, 0.5);
        }
    }
}

fn nets<T: Float>(c: &DacConfig, seed: u64) -> (Actor<T>, Critic<T>) {
    let mut rng = Rng::new(seed);
    let mut actor = Actor::new(c, &mut rng);
    let mut critic = Critic::new(c, &mut rng);
    randomise_biases(&mut actor, &mut rng);
    randomise_biases(&mut critic, &mut rng);
    (actor, critic)
}

fn opts(kind: SamplerKind) -> SamplerOpts {
    SamplerOpts {
        kind,
        clip: true,
        temperature: 1.0,
    }
}

fn check_sampling<T: Float>(tol: f64) {
    // 300 states x 10 = 3000 rows: three row blocks, the last one partial,
    // and block edges that fall inside a copy of the batch.
    const { assert!(3000 > 2 * SAMPLE_BLOCK_ROWS) };
    let c = cfg(17, 6, 64);
    let (actor, _) = nets::<T>(&c, 1);
    let sched = NoiseSchedule::new(ScheduleKind::Vp, 5);
    let ws = Workspaces::default();
    for kind in [SamplerKind::Ddpm, SamplerKind::Ddim] {
        let mut rng = Rng::new(2);
        let s = Tensor::<T>::randn(300, 17, &mut rng);
        let mut r1 = Rng::new(3);
        let mut r2 = Rng::new(3);
        let want = sample(
            &actor,
            &sched,
            &s.repeat_rows(10),
            opts(kind),
            &mut r1,
            None,
        );
        let got = fused::sample_repeated(&actor, &sched, &s, 10, opts(kind), &mut r2, &ws);
        let e = rel(&got, &want);
        assert!(e <= tol, "{kind:?}: fused sampling differs by {e:e}");
        assert_eq!(r1, r2, "the two paths must draw the same noise");
    }
}

#[test]
fn fused_sampling_equals_sampling_the_repeated_states() {
    check_sampling::<f64>(1e-10);
    check_sampling::<f32>(1e-5);
}

fn check_ensemble<T: Float>(tol: f64) {
    let c = cfg(17, 6, 64);
    let (_, critic) = nets::<T>(&c, 4);
    let mut rng = Rng::new(5);
    let s = Tensor::<T>::randn(37, 17, &mut rng);
    let a = Tensor::<T>::rand_uniform(37 * 7, 6, -1.0, 1.0, &mut rng);
    let ws = Workspaces::default();
    let want = critic.q_values(&s.repeat_rows(7), &a);
    let got = fused::q_values_repeated(&critic, &s, &a, &ws);
    assert_eq!(got.len(), want.len());
    for (h, (g, w)) in got.iter().zip(&want).enumerate() {
        let e = rel(g, w);
        assert!(e <= tol, "member {h}: fused Q differs by {e:e}");
    }
}

#[test]
fn fused_ensemble_equals_the_ensemble_on_repeated_states() {
    check_ensemble::<f64>(1e-10);
    check_ensemble::<f32>(1e-5);
}

fn check_guidance<T: Float>(tol: f64) {
    let c = cfg(17, 6, 64);
    let (_, critic) = nets::<T>(&c, 6);
    let mut rng = Rng::new(7);
    let s = Tensor::<T>::randn(45, 17, &mut rng);
    let x = Tensor::<T>::randn(45, 6, &mut rng);
    let ws = Workspaces::default();
    let (gw, qw) = critic.mean_q_input_grad(&s, &x);
    let (gg, qg) = fused::mean_q_input_grad(&critic, &s, &x, &ws);
    let e = rel(&gg, &gw);
    assert!(e <= tol, "fused guidance gradient differs by {e:e}");
    for (g, w) in qg.iter().zip(&qw) {
        let e = rel(g, w);
        assert!(e <= tol, "fused guidance Q differs by {e:e}");
    }
}

#[test]
fn fused_guidance_gradient_equals_the_tape() {
    check_guidance::<f64>(1e-10);
    check_guidance::<f32>(1e-5);
}

#[test]
fn fused_guidance_gradient_matches_central_differences() {
    let c = cfg(5, 3, 16);
    let (_, critic) = nets::<f64>(&c, 8);
    let mut rng = Rng::new(9);
    let s = Tensor::<f64>::randn(6, 5, &mut rng);
    let x = Tensor::<f64>::randn(6, 3, &mut rng);
    let ws = Workspaces::default();
    let (g, _) = fused::mean_q_input_grad(&critic, &s, &x, &ws);
    let total = |x: &Tensor<f64>| -> f64 { critic.mean_q(&s, x).data().iter().sum() };
    let h = 1e-6;
    for i in 0..6 {
        for j in 0..3 {
            let mut xp = x.clone();
            xp.set(i, j, x.get(i, j) + h);
            let mut xm = x.clone();
            xm.set(i, j, x.get(i, j) - h);
            let fd = (total(&xp) - total(&xm)) / (2.0 * h);
            let an = g.get(i, j);
            assert!(
                (fd - an).abs() <= 1e-6 * (1.0 + fd.abs()),
                "d/dx[{i},{j}]: fused {an}, central difference {fd}"
            );
        }
    }
}

fn batch(b: usize, obs: usize, act: usize, seed: u64) -> Batch<f32> {
    let mut rng = Rng::new(seed);
    Batch {
        s: Tensor::randn(b, obs, &mut rng),
        a: Tensor::rand_uniform(b, act, -0.95, 0.95, &mut rng),
        r: Tensor::randn(b, 1, &mut rng),
        s2: Tensor::randn(b, obs, &mut rng),
        mask: Tensor::from_fn(b, 1, |i, _| if i % 7 == 0 { 0.0 } else { 1.0 }),
    }
}

fn max_param_rel(a: &Agent<f32>, b: &Agent<f32>) -> f64 {
    let pa = [
        a.actor.params(),
        a.critic.params(),
        a.actor_tar.params(),
        a.critic_tar.params(),
    ]
    .concat();
    let pb = [
        b.actor.params(),
        b.critic.params(),
        b.actor_tar.params(),
        b.critic_tar.params(),
    ]
    .concat();
    pa.iter()
        .zip(&pb)
        .map(|(x, y)| rel(x, y))
        .fold(0.0, f64::max)
}

#[test]
fn whole_training_steps_agree_with_the_reference_paths() {
    let c = cfg(17, 6, 64);
    let mut fast = Agent::<f32>::new(c.clone(), 11).unwrap();
    let mut slow = Agent::<f32>::new(c, 11).unwrap();
    slow.engine.paths = Paths::Reference;
    for k in 0..5 {
        let b = batch(64, 17, 6, 100 + k);
        let sf = fast.update(&b);
        let ss = slow.update(&b);
        let e = stats_rel(&sf, &ss, 1e-3);
        assert!(
            e <= 1e-4,
            "step {k}: statistics differ by {e:e}\n{sf:?}\n{ss:?}"
        );
    }
    let e = max_param_rel(&fast, &slow);
    assert!(e <= 1e-4, "parameters after 5 steps differ by {e:e}");
    assert_eq!(
        fast.rng, slow.rng,
        "both paths draw the same random numbers"
    );

    let mut rng = Rng::new(12);
    let states = Tensor::<f32>::randn(9, 17, &mut rng);
    let (mut r1, mut r2) = (Rng::new(13), Rng::new(13));
    let af = fast.act(&states, &mut r1);
    let asl = slow.act(&states, &mut r2);
    let e = rel(&af, &asl);
    assert!(e <= 1e-4, "actions differ by {e:e}");
}

#[test]
fn warm_workspaces_give_the_same_step_as_fresh_ones() {
    let c = cfg(17, 6, 64);
    let mut agent = Agent::<f32>::new(c, 21).unwrap();
    let mut footprint = None;
    for k in 1..=10u64 {
        let b = batch(64, 17, 6, 200 + k);
        if k == 2 || k == 10 {
            // A clone carries the state but an empty pool: a fresh computation.
            let mut fresh = agent.clone();
            assert_eq!(fresh.engine.ws.footprint(), (0, 0));
            let sf = fresh.update(&b);
            let sw = agent.update(&b);
            assert_eq!(sw, sf, "step {k}: warm workspaces changed the statistics");
            assert_eq!(agent, fresh, "step {k}: warm workspaces changed the state");
            // The pool holds one set per concurrent user, reused every step.
            let (sets, _) = agent.engine.ws.footprint();
            assert!(sets >= 1);
            match footprint {
                None => footprint = Some(sets),
                Some(f) => assert_eq!(sets, f, "the pool grew between step 2 and step 10"),
            }
        } else {
            agent.update(&b);
        }
    }
}

#[test]
fn steps_do_not_depend_on_the_thread_count() {
    let run = |threads: usize| -> (Vec<StepStats>, Agent<f32>) {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut agent = Agent::<f32>::new(cfg(17, 6, 64), 31).unwrap();
            let st = (0..3)
                .map(|k| agent.update(&batch(64, 17, 6, 300 + k)))
                .collect();
            (st, agent)
        })
    };
    let (s1, a1) = run(1);
    let (s2, a2) = run(2);
    let (s2b, a2b) = run(2);
    assert_eq!(s2, s2b, "two runs with 2 threads differ");
    assert_eq!(a2, a2b);
    assert_eq!(s1, s2, "1 and 2 threads differ");
    assert_eq!(a1, a2);
}

fn check_policy<T: Float>(tol: f64) {
    let mut c = cfg(17, 6, 64);
    c.batch_size = 32;
    let mut agent = Agent::<T>::new(c, 41).unwrap();
    // Two updates so the target critic differs from the online one.
    for k in 0..2 {
        let mut rng = Rng::new(400 + k);
        let b = Batch {
            s: Tensor::randn(32, 17, &mut rng),
            a: Tensor::rand_uniform(32, 6, -0.9, 0.9, &mut rng),
            r: Tensor::randn(32, 1, &mut rng),
            s2: Tensor::randn(32, 17, &mut rng),
            mask: Tensor::full(32, 1, T::ONE),
        };
        agent.update(&b);
    }
    let policy = FrozenPolicy::new(&agent).expect("no guided sampling, no LayerNorm");
    for n in [1usize, 3] {
        let states = Tensor::<T>::randn(n, 17, &mut Rng::new(42));
        let (mut r1, mut r2) = (Rng::new(43), Rng::new(43));
        let want = agent.act(&states, &mut r1);
        let got = policy.act(&states, &mut r2);
        let e = rel(&got, &want);
        assert!(e <= tol, "{n} states: the policy's actions differ by {e:e}");
        assert_eq!(r1, r2, "the policy draws the same random numbers");
    }
    // Softmax choice at a temperature uses the generator the same way.
    agent.cfg.act_temperature = 0.5;
    let policy = FrozenPolicy::new(&agent).unwrap();
    let states = Tensor::<T>::randn(2, 17, &mut Rng::new(44));
    let (mut r1, mut r2) = (Rng::new(45), Rng::new(45));
    let e = rel(&policy.act(&states, &mut r2), &agent.act(&states, &mut r1));
    assert!(e <= tol, "softmax acting differs by {e:e}");
    // Q-guided sampling has no frozen policy.
    agent.cfg.guided_sampling = true;
    assert!(FrozenPolicy::new(&agent).is_none());
}

#[test]
fn the_frozen_policy_acts_like_the_agent() {
    check_policy::<f64>(1e-10);
    check_policy::<f32>(1e-5);
}
