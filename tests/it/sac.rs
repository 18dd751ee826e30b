//! SAC's pieces against values worked out by hand and finite differences:
//! the tanh-Gaussian log-probability (closed form, clamping, and that the
//! density integrates to one over (-1, 1)), the critic targets and losses,
//! the policy loss, their gradients (central differences in f64), and one
//! whole update (temperature step, Polyak targets).

#![allow(clippy::needless_range_loop)]

use dac::data::Batch;
use dac::nn::Mlp;
use dac::nn::ParamSet;
use dac::sac::nets::{GaussianPolicy, LOG_STD_MAX, relu_mlp};
use dac::sac::{Sac, SacConfig};
use dac::tensor::{Rng, Tensor};

/// `log N(u; mu, sigma) - ln(1 - tanh(u)^2)` for one coordinate, directly.
fn log_prob_1d(mu: f64, log_std: f64, eps: f64) -> f64 {
    let sigma = log_std.exp();
    let u = mu + sigma * eps;
    let gauss =
        -0.5 * ((u - mu) / sigma).powi(2) - sigma.ln() - 0.5 * (2.0 * std::f64::consts::PI).ln();
    // 1 - tanh(u)^2 = 1 / cosh(u)^2 (no cancellation for large |u|).
    gauss + 2.0 * u.cosh().ln()
}

/// A policy whose network is one linear layer: out = obs W + b.
fn linear_policy(w: &[f64], b: &[f64], od: usize, ad: usize) -> GaussianPolicy<f64> {
    let mut net = relu_mlp::<f64>(&[od, 2 * ad], &mut Rng::new(0));
    net.layers[0].w = Tensor::from_row_major(od, 2 * ad, w);
    net.layers[0].b = Tensor::from_row_major(1, 2 * ad, b);
    GaussianPolicy { net }
}

#[test]
fn tanh_gaussian_log_prob_matches_the_closed_form() {
    // obs = [1, 2]; mu = (0.3, -0.5), raw log-std = (-0.7, 3.0): the second
    // is clamped to LOG_STD_MAX = 2.
    let w = [0.1, -0.2, 0.3, 1.0, 0.05, 0.0, -0.5, 1.0];
    let b = [0.0, -0.1, -0.7, 1.0];
    let p = linear_policy(&w, &b, 2, 2);
    let obs = Tensor::from_row_major(1, 2, &[1.0, 2.0]);
    let mu = [0.1 + 2.0 * 0.05, -0.2 - 0.1];
    let ls = [0.3 - 1.0 - 0.7, (1.0 + 2.0 + 1.0f64).min(LOG_STD_MAX)];
    let eps = Tensor::from_row_major(1, 2, &[0.4, -1.3]);
    let (a, logp) = p.sample(&obs, &eps);
    let mut want = 0.0;
    for j in 0..2 {
        let e = eps.get(0, j);
        want += log_prob_1d(mu[j], ls[j], e);
        let u: f64 = mu[j] + ls[j].exp() * e;
        assert!((a.get(0, j) - u.tanh()).abs() < 1e-14, "action {j}");
    }
    assert!(
        (logp.get(0, 0) - want).abs() < 1e-12,
        "log pi {} vs {want}",
        logp.get(0, 0)
    );
    // A hand value: mu = 0, sigma = 1, eps = 0 gives -ln(2 pi) / 2 per coordinate.
    let z = linear_policy(&[0.0; 2], &[0.0, 0.0], 1, 1);
    let (_, l0) = z.sample(
        &Tensor::from_row_major(1, 1, &[0.0]),
        &Tensor::from_row_major(1, 1, &[0.0]),
    );
    assert!((l0.get(0, 0) + 0.5 * (2.0 * std::f64::consts::PI).ln()).abs() < 1e-15);
    // The deterministic action is tanh(mu).
    let m = p.mean_action(&obs);
    assert!(
        (m.get(0, 0) - mu[0].tanh()).abs() < 1e-14 && (m.get(0, 1) - mu[1].tanh()).abs() < 1e-14
    );
}

#[test]
fn tanh_gaussian_density_integrates_to_one() {
    // p(a) on a grid of a in (-1, 1): eps = (atanh(a) - mu) / sigma. The
    // grid's ends, |a| < 1 - 1e-5, leave out |u| > 6.1: mass below 1e-4
    // for these (mu, sigma).
    for &(mu, ls) in &[(0.0, 0.0), (0.8, -0.5), (-0.8, 0.2)] {
        let p = linear_policy(&[0.0, 0.0], &[mu, ls], 1, 1);
        let n = 200_000;
        let obs = Tensor::<f64>::zeros(n - 1, 1);
        let eps = Tensor::from_fn(n - 1, 1, |i, _| {
            let a: f64 = -1.0 + 2.0 * (i + 1) as f64 / n as f64;
            (a.atanh() - mu) / ls.exp()
        });
        let (_, logp) = p.sample(&obs, &eps);
        let da = 2.0 / n as f64;
        let total: f64 = logp.data().iter().map(|l| l.exp() * da).sum();
        assert!(
            (total - 1.0).abs() < 2e-3,
            "mu {mu} log-std {ls}: integral {total}"
        );
    }
}

/// A ReLU MLP forward written out with loops, as the hand reference.
fn mlp_ref(net: &Mlp<f64>, x: &[f64]) -> Vec<f64> {
    let mut h = x.to_vec();
    let n = net.layers.len();
    for (l, layer) in net.layers.iter().enumerate() {
        let mut out = vec![0.0; layer.fan_out()];
        for o in 0..out.len() {
            out[o] =
                layer.b.get(0, o) + (0..h.len()).map(|i| h[i] * layer.w.get(i, o)).sum::<f64>();
            if l + 1 < n {
                out[o] = out[o].max(0.0);
            }
        }
        h = out;
    }
    h
}

fn small() -> (Sac<f64>, Batch<f64>) {
    let mut cfg = SacConfig::new(3, 2);
    cfg.hidden = 8;
    cfg.init_alpha = 0.3;
    let mut sac = Sac::<f64>::new(cfg, 5);
    // Make the targets differ from the critics, as after some training.
    let mut rng = Rng::new(11);
    for t in &mut sac.targets {
        for p in t.params_mut() {
            for v in p.data_mut() {
                *v += 0.05 * rng.normal();
            }
        }
    }
    let n = 6;
    let mut r = Rng::new(3);
    let b = Batch {
        s: Tensor::randn(n, 3, &mut r),
        a: Tensor::rand_uniform(n, 2, -1.0, 1.0, &mut r),
        r: Tensor::randn(n, 1, &mut r),
        s2: Tensor::randn(n, 3, &mut r),
        // Every third next state is terminal.
        mask: Tensor::from_fn(n, 1, |i, _| if i % 3 == 0 { 0.0 } else { 1.0 }),
    };
    (sac, b)
}

/// `(a, log pi)` of row i, by hand: mu, log-std from the reference forward.
fn sample_ref(p: &GaussianPolicy<f64>, obs: &[f64], eps: &[f64]) -> (Vec<f64>, f64) {
    let out = mlp_ref(&p.net, obs);
    let ad = eps.len();
    let mut a = vec![0.0; ad];
    let mut lp = 0.0;
    for j in 0..ad {
        let ls = out[ad + j].clamp(-20.0, 2.0);
        let u = out[j] + ls.exp() * eps[j];
        a[j] = u.tanh();
        lp += log_prob_1d(out[j], ls, eps[j]);
    }
    (a, lp)
}

fn row(t: &Tensor<f64>, i: usize) -> Vec<f64> {
    (0..t.cols()).map(|j| t.get(i, j)).collect()
}

#[test]
fn critic_targets_and_losses_match_hand_values() {
    let (sac, b) = small();
    let eps_next = Tensor::randn(6, 2, &mut Rng::new(21));
    let y = sac.critic_targets(&b, &eps_next);
    let alpha = 0.3f64;
    for i in 0..6 {
        let s2 = row(&b.s2, i);
        let (a2, lp2) = sample_ref(&sac.policy, &s2, &row(&eps_next, i));
        let x: Vec<f64> = s2.iter().chain(&a2).copied().collect();
        let q1 = mlp_ref(&sac.targets[0].net, &x)[0];
        let q2 = mlp_ref(&sac.targets[1].net, &x)[0];
        let want = b.r.get(i, 0) + 0.99 * b.mask.get(i, 0) * (q1.min(q2) - alpha * lp2);
        assert!(
            (y.get(i, 0) - want).abs() < 1e-12,
            "target {i}: {} vs {want}",
            y.get(i, 0)
        );
    }
    for k in 0..2 {
        let (loss, _, q_mean) = sac.critic_loss_grads(k, &b, &y);
        let mut want = 0.0;
        let mut qm = 0.0;
        for i in 0..6 {
            let x: Vec<f64> = row(&b.s, i).into_iter().chain(row(&b.a, i)).collect();
            let q = mlp_ref(&sac.critics[k].net, &x)[0];
            want += 0.5 * (q - y.get(i, 0)).powi(2) / 6.0;
            qm += q / 6.0;
        }
        assert!(
            (loss - want).abs() < 1e-12,
            "critic {k} loss {loss} vs {want}"
        );
        assert!((q_mean - qm).abs() < 1e-12);
    }
}

#[test]
fn policy_loss_matches_hand_value() {
    let (sac, b) = small();
    let eps = Tensor::randn(6, 2, &mut Rng::new(22));
    let (loss, _, logp_mean) = sac.policy_loss_grads(&b, &eps, 0.3);
    let (mut want, mut lpm) = (0.0, 0.0);
    for i in 0..6 {
        let s = row(&b.s, i);
        let (a, lp) = sample_ref(&sac.policy, &s, &row(&eps, i));
        let x: Vec<f64> = s.iter().chain(&a).copied().collect();
        let q1 = mlp_ref(&sac.critics[0].net, &x)[0];
        let q2 = mlp_ref(&sac.critics[1].net, &x)[0];
        want += (0.3 * lp - q1.min(q2)) / 6.0;
        lpm += lp / 6.0;
    }
    assert!((loss - want).abs() < 1e-12, "policy loss {loss} vs {want}");
    assert!((logp_mean - lpm).abs() < 1e-12);
}

const H: f64 = 1e-6;

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / a.abs().max(b.abs()).max(1e-3)
}

#[test]
fn critic_gradients_match_finite_differences() {
    let (sac, b) = small();
    let y = sac.critic_targets(&b, &Tensor::randn(6, 2, &mut Rng::new(23)));
    for k in 0..2 {
        let (_, grads, _) = sac.critic_loss_grads(k, &b, &y);
        let mut worst = 0.0f64;
        for (pi, g) in grads.iter().enumerate() {
            for e in 0..g.len() {
                let f = |d: f64| {
                    let mut s = sac.clone();
                    s.critics[k].params_mut()[pi].data_mut()[e] += d;
                    s.critic_loss_grads(k, &b, &y).0
                };
                let fd = (f(H) - f(-H)) / (2.0 * H);
                worst = worst.max(rel(g.data()[e], fd));
            }
        }
        assert!(worst < 1e-5, "critic {k}: worst relative error {worst:e}");
    }
}

#[test]
fn policy_gradients_match_finite_differences() {
    let (sac, b) = small();
    let eps = Tensor::randn(6, 2, &mut Rng::new(24));
    let (_, grads, _) = sac.policy_loss_grads(&b, &eps, 0.3);
    let mut worst = 0.0f64;
    let mut nonzero = 0;
    for (pi, g) in grads.iter().enumerate() {
        for e in 0..g.len() {
            let f = |d: f64| {
                let mut s = sac.clone();
                s.policy.params_mut()[pi].data_mut()[e] += d;
                s.policy_loss_grads(&b, &eps, 0.3).0
            };
            let fd = (f(H) - f(-H)) / (2.0 * H);
            worst = worst.max(rel(g.data()[e], fd));
            nonzero += (g.data()[e] != 0.0) as usize;
        }
    }
    assert!(worst < 1e-5, "policy: worst relative error {worst:e}");
    assert!(
        nonzero > 50,
        "only {nonzero} non-zero policy gradient entries"
    );
}

#[test]
fn one_update_steps_temperature_and_targets_as_specified() {
    let (sac, b) = small();
    let eps_next = Tensor::randn(6, 2, &mut Rng::new(25));
    let eps = Tensor::randn(6, 2, &mut Rng::new(26));
    let mut s = sac.clone();
    let st = s.update_with_noise(&b, &eps_next, &eps);
    assert_eq!(st.alpha, 0.3f64.ln().exp());
    // The policy loss is taken with the critics after their step.
    let mut after_critics = sac.clone();
    after_critics.critics = s.critics.clone();
    let (pl, _, lpm) = after_critics.policy_loss_grads(&b, &eps, st.alpha);
    assert!((st.policy_loss - pl).abs() < 1e-12);
    assert!((st.entropy + lpm).abs() < 1e-12);
    // Adam's first step moves ln alpha by lr against the gradient's sign;
    // the gradient is -(mean log pi + H_target), H_target = -act_dim.
    let g = -(lpm - 2.0);
    let want = 0.3f64.ln() - 3e-4 * g.signum();
    assert!(
        (s.log_alpha - want).abs() < 1e-10,
        "{} vs {want}",
        s.log_alpha
    );
    assert!((st.alpha_loss - (-(0.3f64.ln()) * (lpm - 2.0))).abs() < 1e-12);
    // Targets: tau * new critic + (1 - tau) * old target.
    for k in 0..2 {
        for ((t, c), t0) in s.targets[k]
            .params()
            .iter()
            .zip(s.critics[k].params())
            .zip(sac.targets[k].params())
        {
            for e in 0..t.len() {
                let w = 0.005 * c.data()[e] + 0.995 * t0.data()[e];
                assert!((t.data()[e] - w).abs() < 1e-14);
            }
        }
    }
    // The critics moved, the targets only by tau.
    assert!(s.critics[0].params()[0].max_abs_diff(sac.critics[0].params()[0]) > 1e-5);
    // The same update twice gives the same result (no hidden state).
    let mut s2 = sac.clone();
    s2.update_with_noise(&b, &eps_next, &eps);
    assert_eq!(s, s2);
}
