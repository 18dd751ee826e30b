//! DAC's pieces against hand-worked values and finite differences
//! (docs/ALGORITHM.md sections 1-5): schedules, sampler steps, critic targets, the
//! actor loss and its gradients, dual ascent, the EMA schedule, presets,
//! determinism and bit-exact resume.

use dac::autograd::Tape;
use dac::dac::Agent;
use dac::dac::agent::{
    ActorInputs, choose_candidate, dual_ascent, reduce_ensemble, reduce_samples,
};
use dac::dac::config::{DacConfig, EtaUpdate, Guidance, QTarget, SampleReduce, SamplerKind};
use dac::dac::sampler::{SamplerOpts, StepCoefs, noise_free_step, sample, sample_tape, x0_hat};
use dac::dac::schedule::{NoiseSchedule, ScheduleKind};
use dac::data::Batch;
use dac::nn::ParamSet;
use dac::task::names::PRESETS;
use dac::tensor::{Rng, Tensor};

fn tiny_cfg(guidance: Guidance) -> DacConfig {
    DacConfig {
        obs_dim: 2,
        act_dim: 2,
        hidden: 8,
        layers: 2,
        diffusion_steps: 3,
        ensemble: 3,
        n_q: 2,
        batch_size: 5,
        total_steps: 100,
        guidance,
        ..DacConfig::default()
    }
}

fn batch<T: dac::tensor::Float>(
    b: usize,
    obs: usize,
    act: usize,
    seed: u64,
    masks: f64,
) -> Batch<T> {
    let mut rng = Rng::new(seed);
    let mut a = Tensor::rand_uniform(b, act, -0.9, 0.9, &mut rng);
    a.fill_uniform(&mut rng, -0.9, 0.9);
    Batch {
        s: Tensor::randn(b, obs, &mut rng),
        a,
        r: Tensor::randn(b, 1, &mut rng),
        s2: Tensor::randn(b, obs, &mut rng),
        mask: Tensor::full(b, 1, T::from_f64(masks)),
    }
}

#[test]
fn vp_schedule_matches_hand_values() {
    for t_steps in [5usize, 50] {
        let s = NoiseSchedule::new(ScheduleKind::Vp, t_steps);
        let tf = t_steps as f64;
        assert_eq!(s.alpha_bar.len(), t_steps + 1);
        assert_eq!((s.beta[0], s.alpha[0], s.alpha_bar[0]), (0.0, 1.0, 1.0));
        // alpha_1 = exp(-0.1/T - 0.5 * 9.9 / T^2)
        let a1 = (-0.1 / tf - 0.5 * 9.9 / (tf * tf)).exp();
        assert!((s.alpha[1] - a1).abs() < 1e-15);
        // sum_{t=1..T} (2t - 1) = T^2, so abar_T = exp(-0.1 - 4.95) whatever T is.
        assert!((s.alpha_bar[t_steps] - (-5.05f64).exp()).abs() < 1e-14);
        for t in 1..=t_steps {
            assert!((s.beta[t] - (1.0 - s.alpha[t])).abs() < 1e-15);
            assert!(s.alpha_bar[t] < s.alpha_bar[t - 1]);
        }
    }
    // Independently computed (Python, float64) values for T = 5 and 50.
    let s5 = NoiseSchedule::new(ScheduleKind::Vp, 5);
    assert!((s5.alpha[1] - 0.8041254416665596).abs() < 1e-15);
    assert!((s5.alpha[2] - 0.5411818066152029).abs() < 1e-15);
    assert!((s5.alpha[5] - 0.1649686208226314).abs() < 1e-15);
    let s50 = NoiseSchedule::new(ScheduleKind::Vp, 50);
    assert!((s50.alpha[1] - 0.9960279097029813).abs() < 1e-15);
    assert!((s50.alpha[50] - 0.8203534459048412).abs() < 1e-15);
}

#[test]
fn linear_and_cosine_schedules() {
    let l = NoiseSchedule::new(ScheduleKind::Linear, 5);
    let want = [0.0, 1e-4, 0.005075, 0.01005, 0.015025, 0.02];
    for (b, w) in l.beta.iter().zip(want) {
        assert!((b - w).abs() < 1e-15, "{b} vs {w}");
    }
    let c = NoiseSchedule::new(ScheduleKind::Cosine, 5);
    let want = [
        0.0,
        0.10129407940049107,
        0.27954384598403004,
        0.4736353534494311,
        0.7240523691082572,
        0.999,
    ];
    for (b, w) in c.beta.iter().zip(want) {
        assert!((b - w).abs() < 1e-14, "{b} vs {w}");
    }
    assert_eq!(c.beta[5], 0.999, "the last cosine beta is clipped");
}

#[test]
fn ddpm_step_closed_form() {
    let s = NoiseSchedule::new(ScheduleKind::Vp, 5);
    let t = 3;
    let (ab, ab1, al) = (s.alpha_bar[3], s.alpha_bar[2], s.alpha[3]);
    let x = Tensor::<f64>::from_row_major(1, 2, &[0.3, -0.2]);
    let e = Tensor::<f64>::from_row_major(1, 2, &[0.5, 0.1]);
    let m = noise_free_step(&s, t, SamplerKind::Ddpm, &x, &e, false);
    for j in 0..2 {
        let x0 = (x.get(0, j) - (1.0 - ab).sqrt() * e.get(0, j)) / ab.sqrt();
        let want =
            (ab1.sqrt() * (1.0 - al) * x0 + al.sqrt() * (1.0 - ab1) * x.get(0, j)) / (1.0 - ab);
        assert!((m.get(0, j) - want).abs() < 1e-14);
    }
    let c = StepCoefs::new(&s, 3);
    assert!((c.sigma - (1.0 - al).sqrt()).abs() < 1e-15);
    assert_eq!(
        StepCoefs::new(&s, 1).sigma,
        0.0,
        "no noise at the last step"
    );
}

#[test]
fn sampler_clips_x0_hat() {
    let s = NoiseSchedule::new(ScheduleKind::Vp, 5);
    let x = Tensor::<f64>::from_row_major(1, 2, &[0.2, 0.2]);
    // A large noise prediction sends x0_hat far outside [-1, 1] in both directions.
    let e = Tensor::<f64>::from_row_major(1, 2, &[5.0, -5.0]);
    let raw = x0_hat(&s, 4, &x, &e, false);
    assert!(raw.get(0, 0) < -1.0 && raw.get(0, 1) > 1.0);
    let clipped = x0_hat(&s, 4, &x, &e, true);
    assert_eq!(clipped.data(), &[-1.0, 1.0]);
    let m = noise_free_step(&s, 4, SamplerKind::Ddpm, &x, &e, true);
    let c = StepCoefs::new(&s, 4);
    assert!((m.get(0, 0) - (-c.c0 + c.ct * 0.2)).abs() < 1e-15);
    assert!((m.get(0, 1) - (c.c0 + c.ct * 0.2)).abs() < 1e-15);
}

#[test]
fn ddim_step_closed_form() {
    let s = NoiseSchedule::new(ScheduleKind::Vp, 5);
    let (ab, ab1) = (s.alpha_bar[2], s.alpha_bar[1]);
    let x = Tensor::<f64>::from_row_major(1, 1, &[0.4]);
    let e = Tensor::<f64>::from_row_major(1, 1, &[0.3]);
    // Without clipping the implied noise is e itself:
    // x_{t-1} = sqrt(abar_{t-1}) x0 + sqrt(1 - abar_{t-1}) e.
    let x0 = (0.4 - (1.0 - ab).sqrt() * 0.3) / ab.sqrt();
    let want = ab1.sqrt() * x0 + (1.0 - ab1).sqrt() * 0.3;
    assert!(
        (noise_free_step(&s, 2, SamplerKind::Ddim, &x, &e, false).get(0, 0) - want).abs() < 1e-14
    );
    // At t = 1 with abar_0 = 1 the step returns x0_hat.
    let a1 = noise_free_step(&s, 1, SamplerKind::Ddim, &x, &e, false).get(0, 0);
    assert!((a1 - x0_hat(&s, 1, &x, &e, false).get(0, 0)).abs() < 1e-15);
}

#[test]
fn tape_chain_equals_the_sampler() {
    for kind in [SamplerKind::Ddpm, SamplerKind::Ddim] {
        let mut cfg = tiny_cfg(Guidance::Denoised);
        cfg.sampler = kind;
        let agent = Agent::<f64>::new(cfg, 3).unwrap();
        let sched = agent.schedule();
        let s = Tensor::<f64>::randn(6, 2, &mut Rng::new(4));
        let opts = agent.sampler_opts();
        let a = sample(&agent.actor, &sched, &s, opts, &mut Rng::new(5), None);
        let mut tape = Tape::new();
        let sv = tape.leaf(s.clone(), false);
        let vars = agent.actor.bind(&mut tape, true);
        let av = sample_tape(
            &agent.actor,
            &mut tape,
            &vars,
            &sched,
            sv,
            opts,
            &mut Rng::new(5),
        );
        assert!(tape.value(av).max_abs_diff(&a) < 1e-12, "{kind:?}");
    }
}

#[test]
fn ensemble_reductions_by_hand() {
    let v = [1.0, 2.0, 4.0, 5.0];
    let mut rng = Rng::new(0);
    // mean 3, population std sqrt((4 + 1 + 1 + 4) / 4) = sqrt(2.5)
    let lcb = reduce_ensemble(&v, QTarget::Lcb, 1.5, &mut rng);
    assert!((lcb - (3.0 - 1.5 * 2.5f64.sqrt())).abs() < 1e-15);
    assert_eq!(reduce_ensemble(&v, QTarget::Min, 1.5, &mut rng), 1.0);
    let cv = reduce_ensemble(&v, QTarget::Convex, 0.75, &mut rng);
    assert!((cv - (0.75 * 1.0 + 0.25 * 5.0)).abs() < 1e-15);
    for _ in 0..100 {
        let r = reduce_ensemble(&v, QTarget::RandConvex, 0.0, &mut rng);
        assert!((1.0..=5.0).contains(&r));
    }
    // rho = 0: lcb is the mean.
    assert_eq!(reduce_ensemble(&v, QTarget::Lcb, 0.0, &mut rng), 3.0);
}

#[test]
fn sample_reductions_mean_and_max() {
    // B = 2 states, N_q = 3 samples each, rows k * B + i.
    let q = Tensor::<f64>::from_row_major(6, 1, &[1.0, 10.0, 2.0, 20.0, 6.0, 30.0]);
    assert_eq!(reduce_samples(&q, 3, SampleReduce::Mean), vec![3.0, 20.0]);
    assert_eq!(reduce_samples(&q, 3, SampleReduce::Max), vec![6.0, 30.0]);
}

/// A critic whose member h outputs the constant c_h: every weight zero
/// and the last bias c_h.
fn constant_critic(agent: &mut Agent<f64>, cs: &[f64]) {
    for (m, &c) in agent.critic_tar.ens.members.iter_mut().zip(cs) {
        for p in m.params_mut() {
            p.fill(0.0);
        }
        m.layers.last_mut().unwrap().b.set(0, 0, c);
    }
}

#[test]
fn critic_target_lcb_min_convex_and_masks() {
    let cs = [1.0, 2.0, 6.0];
    let mean = 3.0;
    let std = ((4.0 + 1.0 + 9.0) / 3.0f64).sqrt();
    for (how, rho, v) in [
        (QTarget::Lcb, 1.5, mean - 1.5 * std),
        (QTarget::Min, 1.0, 1.0),
        (QTarget::Convex, 0.25, 0.25 * 1.0 + 0.75 * 6.0),
    ] {
        let mut cfg = tiny_cfg(Guidance::Soft);
        cfg.q_target = how;
        cfg.rho = rho;
        let mut agent = Agent::<f64>::new(cfg, 1).unwrap();
        constant_critic(&mut agent, &cs);
        let mut b = batch::<f64>(5, 2, 2, 2, 1.0);
        b.mask.set(3, 0, 0.0);
        let d = agent.draw_step(&b);
        let y = agent.critic_target(&b, &d);
        for i in 0..5 {
            let m = if i == 3 { 0.0 } else { 1.0 };
            let want = b.r.get(i, 0) + 0.99 * m * v;
            assert!(
                (y.get(i, 0) - want).abs() < 1e-12,
                "{how:?} row {i}: {} vs {want}",
                y.get(i, 0)
            );
        }
    }
}

#[test]
fn all_terminal_batches_skip_next_action_sampling() {
    let mut agent = Agent::<f64>::new(tiny_cfg(Guidance::Soft), 1).unwrap();
    let b = batch::<f64>(5, 2, 2, 3, 0.0);
    let before = agent.rng.clone();
    let d = agent.draw_step(&b);
    assert!(d.target.is_none(), "no next actions are drawn");
    let y = agent.critic_target(&b, &d);
    assert_eq!(y, b.r, "y = r when every mask is 0");
    // The generator moved by the actor's draws alone (t, eps, the chain's fork).
    let mut only_actor = before.clone();
    dac::dac::agent::draw_actor_inputs(&agent.schedule(), &b.a, &mut only_actor);
    only_actor.fork();
    assert_eq!(agent.rng, only_actor);
    let mut b1 = b.clone();
    b1.mask.set(0, 0, 1.0);
    let d1 = agent.draw_step(&b1);
    let noise = d1
        .target
        .expect("with a live mask the target actor samples");
    assert_eq!(noise.start.shape(), (5 * agent.cfg.n_q, agent.cfg.act_dim));
}

fn inputs(agent: &mut Agent<f64>, b: &Batch<f64>) -> ActorInputs<f64> {
    agent.draw_actor_inputs(&b.a)
}

#[test]
fn soft_and_hard_terms_equal_their_definitions() {
    for g in [Guidance::Soft, Guidance::Hard] {
        let mut agent = Agent::<f64>::new(tiny_cfg(g), 7).unwrap();
        // Make the target critic differ from zero-bias init.
        for p in agent.critic_tar.params_mut() {
            for x in p.data_mut() {
                *x += 0.05;
            }
        }
        let b = batch::<f64>(5, 2, 2, 8, 1.0);
        let inp = inputs(&mut agent, &b);
        let loss = agent.actor_loss(&b, &inp, &mut Rng::new(0));
        // Recompute by hand: q_norm, g, p.
        let qs = agent.critic_tar.q_values(&b.s, &b.a);
        let q_norm = qs
            .iter()
            .flat_map(|q| q.data().iter().map(|v| v.abs()))
            .sum::<f64>()
            / 15.0;
        assert!((loss.q_norm - q_norm).abs() < 1e-14);
        let (graw, _) = agent.critic_tar.mean_q_input_grad(&b.s, &inp.x_t);
        let sched = agent.schedule();
        let mut tape = Tape::new();
        let sv = tape.leaf(b.s.clone(), false);
        let xv = tape.leaf(inp.x_t.clone(), false);
        let tf: Vec<f64> = inp.t.iter().map(|&t| t as f64).collect();
        let (p, _) = agent.actor.forward_tape(&mut tape, sv, xv, &tf, false);
        let p = tape.value(p).clone();
        let mut want = 0.0;
        let mut bc = 0.0;
        for i in 0..5 {
            let c = if g == Guidance::Soft {
                (1.0 - sched.alpha_bar[inp.t[i]]).sqrt()
            } else {
                1.0
            };
            for j in 0..2 {
                want += c * graw.get(i, j) / (q_norm + 1e-6) * p.get(i, j);
                bc += (p.get(i, j) - inp.eps.get(i, j)).powi(2);
            }
        }
        want /= 10.0;
        bc /= 10.0;
        assert!(
            (loss.guidance - want).abs() < 1e-13,
            "{g:?}: {} vs {want}",
            loss.guidance
        );
        assert!((loss.bc - bc).abs() < 1e-13);
        assert!((loss.total - (agent.eta * bc + want)).abs() < 1e-13);
        assert!(loss.grad_abs_mean > 0.0);
    }
}

/// Central differences of `actor_loss(...).total` over a sample of actor
/// parameters, with the same inputs and chain noise each time.
fn fd_check_actor(guidance: Guidance, clip: bool) {
    let mut cfg = tiny_cfg(guidance);
    cfg.clip_sample = clip;
    let mut agent = Agent::<f64>::new(cfg, 11).unwrap();
    for p in agent.critic_tar.params_mut() {
        for x in p.data_mut() {
            *x += 0.05;
        }
    }
    let b = batch::<f64>(5, 2, 2, 12, 1.0);
    let inp = inputs(&mut agent, &b);
    let loss = agent.actor_loss(&b, &inp, &mut Rng::new(99));
    let h = 1e-6;
    let mut worst = 0.0f64;
    let n = agent.actor.params().len();
    for k in 0..n {
        let len = agent.actor.params()[k].len();
        for idx in (0..len).step_by((len / 6).max(1)) {
            let mut a2 = agent.clone();
            a2.actor.params_mut()[k].data_mut()[idx] += h;
            let lp = a2.actor_loss(&b, &inp, &mut Rng::new(99)).total;
            a2.actor.params_mut()[k].data_mut()[idx] -= 2.0 * h;
            let lm = a2.actor_loss(&b, &inp, &mut Rng::new(99)).total;
            let fd = (lp - lm) / (2.0 * h);
            let got = loss.grads[k].data()[idx];
            let e = (got - fd).abs() / got.abs().max(fd.abs()).max(1e-3);
            worst = worst.max(e);
            assert!(
                e < 1e-5,
                "{guidance:?} clip={clip}: param {k}[{idx}] {got} vs fd {fd}"
            );
        }
    }
    eprintln!("{guidance:?} clip={clip}: worst relative error {worst:.2e}");
}

#[test]
fn denoised_gradient_through_the_chain_matches_finite_differences() {
    fd_check_actor(Guidance::Denoised, false);
    fd_check_actor(Guidance::Denoised, true);
}

#[test]
fn soft_hard_and_bc_gradients_match_finite_differences() {
    // g is held constant: its value does not depend on the actor, so the
    // difference quotient of the whole loss checks the actor gradient.
    fd_check_actor(Guidance::Soft, true);
    fd_check_actor(Guidance::Hard, true);
    fd_check_actor(Guidance::None, true);
}

#[test]
fn actor_update_leaves_the_critics_alone() {
    for g in [Guidance::Soft, Guidance::Hard, Guidance::Denoised] {
        let mut agent = Agent::<f64>::new(tiny_cfg(g), 13).unwrap();
        let b = batch::<f64>(5, 2, 2, 14, 1.0);
        let critic_tar_before = agent.critic_tar.clone();
        let actor_before = agent.actor.clone();
        let inp = inputs(&mut agent, &b);
        let loss = agent.actor_loss(&b, &inp, &mut Rng::new(1));
        assert_eq!(loss.grads.len(), agent.actor.params().len());
        assert!(
            loss.grads.iter().any(|g| g.sum_sq() > 0.0),
            "{g:?}: the actor gets a gradient"
        );
        assert_eq!(agent.critic_tar, critic_tar_before);
        assert_eq!(agent.actor, actor_before);
        // A full step moves the critic only through its own loss and Polyak.
        agent.update(&b);
        assert_ne!(agent.actor, actor_before);
    }
}

#[test]
fn dual_ascent_rules_and_clips() {
    let cfg = DacConfig {
        eta_lr: 0.1,
        bc_threshold: 1.0,
        eta_min: 0.001,
        eta_max: 100.0,
        ..DacConfig::default()
    };
    // bc' - b = 0.5 -> +0.05
    assert!((dual_ascent(1.0, 1.5, &cfg) - 1.05).abs() < 1e-15);
    // bc' - b = 4 is clipped to 1 -> +0.1
    assert!((dual_ascent(1.0, 5.0, &cfg) - 1.1).abs() < 1e-15);
    // bc' - b = -3 is clipped to -1 -> -0.1
    assert!((dual_ascent(1.0, -2.0, &cfg) - 0.9).abs() < 1e-15);
    // eta's own clips.
    assert_eq!(dual_ascent(0.001, 0.0, &cfg), 0.001);
    assert_eq!(dual_ascent(99.99, 5.0, &cfg), 100.0);
}

#[test]
fn dual_ascent_pre_update_default_and_post_update_option() {
    let b = batch::<f64>(5, 2, 2, 15, 1.0);
    let run = |mode: EtaUpdate| {
        let mut cfg = tiny_cfg(Guidance::Soft);
        cfg.eta_update = mode;
        cfg.eta_lr = 0.5;
        cfg.bc_threshold = 0.0;
        cfg.actor_lr = 1e-2;
        let mut agent = Agent::<f64>::new(cfg, 16).unwrap();
        let st = agent.update(&b);
        (st, agent.eta)
    };
    assert_eq!(DacConfig::default().eta_update, EtaUpdate::PreUpdate);
    let (pre, eta_pre) = run(EtaUpdate::PreUpdate);
    let (_post, eta_post) = run(EtaUpdate::PostUpdate);
    // Default: bc' is this step's bc.
    let want = (1.0 + 0.5 * pre.bc_loss.clamp(-1.0, 1.0)).clamp(0.001, 100.0);
    assert!((eta_pre - want).abs() < 1e-14);
    // Option: bc' under the updated parameters differs after a real update.
    assert!(
        (eta_post - eta_pre).abs() > 1e-9,
        "pre {eta_pre} post {eta_post}"
    );
}

#[test]
fn actor_target_ema_schedule() {
    let mut cfg = tiny_cfg(Guidance::Soft);
    // Past the start, as the authors' code does: a start on a multiple of
    // the period does not update at the start itself.
    cfg.actor_ema_start = 15;
    cfg.actor_ema_every = 5;
    let mut agent = Agent::<f64>::new(cfg, 17).unwrap();
    let b = batch::<f64>(5, 2, 2, 18, 0.0);
    let mut last = agent.actor_tar.clone();
    let init = last.clone();
    let mut changed_at = Vec::new();
    for _ in 0..26 {
        let k = agent.step; // steps completed before this one
        agent.update(&b);
        if agent.actor_tar != last {
            changed_at.push(k);
            last = agent.actor_tar.clone();
        }
        if k <= 15 {
            assert_eq!(agent.actor_tar, init, "unchanged up to the start");
        }
    }
    assert_eq!(changed_at, vec![20, 25]);
    // The bandit preset starts at 10; the spec's default at 1000.
    assert_eq!(DacConfig::default().actor_ema_start, 1000);
    assert_eq!(DacConfig::bandit(Guidance::Soft).actor_ema_start, 10);
}

#[test]
fn critic_target_polyak_every_step() {
    let mut agent = Agent::<f64>::new(tiny_cfg(Guidance::Soft), 19).unwrap();
    let b = batch::<f64>(5, 2, 2, 20, 1.0);
    let old_tar = agent.critic_tar.clone();
    agent.update(&b);
    // critic_tar = tau critic_new + (1 - tau) critic_tar_old
    for ((t, o), p) in agent
        .critic_tar
        .params()
        .iter()
        .zip(old_tar.params())
        .zip(agent.critic.params())
    {
        for ((t, o), p) in t.data().iter().zip(o.data()).zip(p.data()) {
            assert!((t - (0.005 * p + 0.995 * o)).abs() < 1e-14);
        }
    }
}

#[test]
fn acting_picks_the_argmax_candidate() {
    let q = [0.1, 0.7, -0.2, 0.7];
    assert_eq!(choose_candidate(&q, 0.0, &mut Rng::new(0)), 1);
    // Softmax at a high temperature visits several candidates; at a low one
    // it concentrates on the best.
    let mut rng = Rng::new(1);
    let mut seen = [0usize; 4];
    for _ in 0..2000 {
        seen[choose_candidate(&q, 10.0, &mut rng)] += 1;
    }
    assert!(seen.iter().all(|&c| c > 300), "{seen:?}");
    let mut seen = [0usize; 4];
    for _ in 0..2000 {
        seen[choose_candidate(&[0.0, 1.0, 0.0, 0.0], 0.05, &mut rng)] += 1;
    }
    assert!(seen[1] > 1990, "{seen:?}");

    // End to end: a critic that prefers larger first coordinates picks, for
    // each state, the candidate with the largest mean Q.
    let mut cfg = tiny_cfg(Guidance::Soft);
    cfg.n_a = 6;
    let agent = Agent::<f64>::new(cfg, 21).unwrap();
    let states = Tensor::<f64>::randn(4, 2, &mut Rng::new(22));
    let acts = agent.act(&states, &mut Rng::new(23));
    assert_eq!(acts.shape(), (4, 2));
    // Re-draw the same candidates and check the choice.
    let rep = states.repeat_rows(6);
    let cands = sample(
        &agent.actor,
        &agent.schedule(),
        &rep,
        agent.sampler_opts(),
        &mut Rng::new(23),
        None,
    );
    let qm = agent.critic_tar.mean_q(&rep, &cands);
    for i in 0..4 {
        let best = (0..6)
            .max_by(|&a, &b| qm.get(a * 4 + i, 0).total_cmp(&qm.get(b * 4 + i, 0)))
            .unwrap();
        // `act` takes the fused paths, which round differently (f64).
        for j in 0..2 {
            let (a, c) = (acts.get(i, j), cands.get(best * 4 + i, j));
            assert!((a - c).abs() <= 1e-12, "state {i}: {a} vs {c}");
        }
    }
}

#[test]
fn guided_sampling_moves_samples_uphill() {
    // With the same noise, Q-guided samples have a higher mean Q than plain ones.
    let mut cfg = tiny_cfg(Guidance::Soft);
    cfg.clip_sample = false;
    let mut agent = Agent::<f64>::new(cfg, 24).unwrap();
    for p in agent.critic_tar.params_mut() {
        for x in p.data_mut() {
            *x += 0.1;
        }
    }
    let s = Tensor::<f64>::randn(64, 2, &mut Rng::new(25));
    let sched = agent.schedule();
    let opts = SamplerOpts {
        kind: SamplerKind::Ddpm,
        clip: false,
        temperature: 1.0,
    };
    let plain = sample(&agent.actor, &sched, &s, opts, &mut Rng::new(26), None);
    let guide = dac::dac::sampler::Guide {
        critic: &agent.critic_tar,
        eta: 0.1,
    };
    let guided = sample(
        &agent.actor,
        &sched,
        &s,
        opts,
        &mut Rng::new(26),
        Some(guide),
    );
    let qp = agent.critic_tar.mean_q(&s, &plain).mean();
    let qg = agent.critic_tar.mean_q(&s, &guided).mean();
    assert!(qg > qp, "guided {qg} vs plain {qp}");
}

#[test]
fn presets_follow_the_table() {
    assert_eq!(PRESETS.len(), 20);
    for name in PRESETS {
        let c = DacConfig::preset(name).unwrap();
        c.validate().unwrap();
    }
    let h = DacConfig::preset("hopper-medium-replay").unwrap();
    assert_eq!(
        (h.rho, h.bc_threshold, h.eta, h.eta_lr, h.obs_dim, h.act_dim),
        (1.5, 1.0, 1.0, 0.001, 11, 3)
    );
    assert_eq!(
        DacConfig::preset("hopper-medium-expert")
            .unwrap()
            .bc_threshold,
        0.05
    );
    assert_eq!(
        DacConfig::preset("halfcheetah-medium-expert")
            .unwrap()
            .bc_threshold,
        0.1
    );
    assert_eq!(DacConfig::preset("halfcheetah-medium").unwrap().rho, 0.0);
    assert_eq!(
        DacConfig::preset("walker2d-medium-expert").unwrap().rho,
        1.0
    );
    let al = DacConfig::preset("antmaze-large-play").unwrap();
    assert_eq!(
        (al.rho, al.eta, al.eta_lr, al.critic_lr),
        (1.1, 0.1, 0.0, 1e-3)
    );
    assert_eq!(al.sample_reduce, SampleReduce::Max);
    let au = DacConfig::preset("antmaze-umaze").unwrap();
    assert_eq!(
        (au.rho, au.critic_lr, au.obs_dim, au.act_dim),
        (1.0, 3e-4, 29, 8)
    );
    // The appendix: T = 50 on kitchen-complete only (the authors'), the
    // rest ours (section 12).
    let kc = DacConfig::preset("kitchen-complete-v0").unwrap();
    assert_eq!(
        (
            kc.diffusion_steps,
            kc.eta,
            kc.eta_lr,
            kc.obs_dim,
            kc.act_dim
        ),
        (50, 100.0, 0.0, 60, 9)
    );
    for k in ["kitchen-partial", "kitchen-mixed"] {
        assert_eq!(DacConfig::preset(k).unwrap().diffusion_steps, 5, "{k}");
    }
    let ph = DacConfig::preset("pen-human-v1").unwrap();
    assert_eq!(
        (
            ph.diffusion_steps,
            ph.eta,
            ph.eta_lr,
            ph.actor_lr,
            ph.critic_lr,
            ph.obs_dim,
            ph.act_dim
        ),
        (5, 6.7, 0.0, 3e-5, 3e-5, 45, 24)
    );
    assert_eq!(DacConfig::preset("D4RL/pen/cloned-v2").unwrap().eta, 10.0);
    // D4RL file names map to presets.
    assert_eq!(
        DacConfig::preset("/data/hopper-medium-replay-v2.hdf5"),
        DacConfig::preset("hopper-medium-replay")
    );
    assert!(DacConfig::preset("hopper-random").is_none());
    // TOML round trip, and unknown keys are refused with their name.
    let s = toml::to_string(&h).unwrap();
    assert_eq!(toml::from_str::<DacConfig>(&s).unwrap(), h);
    let err = toml::from_str::<DacConfig>("rhoo = 1.0")
        .unwrap_err()
        .to_string();
    assert!(err.contains("rhoo"), "{err}");
}

#[test]
fn invalid_settings_are_refused_with_their_name() {
    let cfg = DacConfig {
        ensemble: 0,
        ..DacConfig::default()
    };
    let e = Agent::<f32>::new(cfg, 0).unwrap_err().to_string();
    assert!(e.contains("ensemble"), "{e}");
    let cfg = DacConfig {
        gamma: f64::NAN,
        ..DacConfig::default()
    };
    assert!(
        Agent::<f32>::new(cfg, 0)
            .unwrap_err()
            .to_string()
            .contains("gamma")
    );
}

#[test]
fn same_seed_same_statistics_and_resume_is_bit_exact() {
    let b = batch::<f32>(5, 2, 2, 30, 1.0);
    let run = |n: usize| {
        let mut a = Agent::<f32>::new(tiny_cfg(Guidance::Soft), 31).unwrap();
        (0..n).map(|_| a.update(&b)).collect::<Vec<_>>()
    };
    assert_eq!(run(6), run(6));
    // Save after 3 steps, load, continue: the same as 6 steps straight.
    let mut a = Agent::<f32>::new(tiny_cfg(Guidance::Soft), 31).unwrap();
    for _ in 0..3 {
        a.update(&b);
    }
    let saved = serde_json::to_string(&a).unwrap();
    let mut resumed: Agent<f32> = serde_json::from_str(&saved).unwrap();
    assert_eq!(resumed, a);
    let tail: Vec<_> = (0..3).map(|_| resumed.update(&b)).collect();
    assert_eq!(tail, run(6)[3..].to_vec());
}

#[test]
fn a_real_step_reduces_the_critic_loss_on_a_fixed_batch() {
    let mut cfg = tiny_cfg(Guidance::Soft);
    cfg.critic_lr = 1e-2;
    cfg.cosine_decay = false;
    let mut a = Agent::<f64>::new(cfg, 32).unwrap();
    let b = batch::<f64>(5, 2, 2, 33, 0.0);
    let first = a.update(&b).critic_loss;
    let mut last = first;
    for _ in 0..200 {
        last = a.update(&b).critic_loss;
    }
    assert!(last < 0.1 * first, "critic loss {first} -> {last}");
}
