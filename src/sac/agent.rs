//! The SAC update: twin critics with Polyak targets, the tanh-Gaussian
//! policy and the automatically tuned entropy temperature.
//!
//! One update on a batch `(s, a, r, s', d)` (d = 1 on terminal states, not
//! on time-limit truncations), with `alpha = exp(log_alpha)` taken before
//! the update:
//!
//! ```text
//! critics:     a' ~ pi(s'),  y = r + gamma (1 - d) (min_k Q'_k(s', a') - alpha log pi(a' | s'))
//!              L_Q_k = 0.5 mean_i (Q_k(s_i, a_i) - y_i)^2              (k = 1, 2; separate Adam)
//! policy:      a~ ~ pi(s) (reparameterised), with the critics just updated,
//!              L_pi = mean_i (alpha log pi(a~_i | s_i) - min_k Q_k(s_i, a~_i))
//! temperature: L_alpha = -log_alpha mean_i (log pi(a~_i | s_i) + H_target),  H_target = -act_dim
//!              dL_alpha / dlog_alpha = -mean_i (log pi(a~_i | s_i) + H_target)
//! targets:     Q'_k <- tau Q_k + (1 - tau) Q'_k
//! ```
//!
//! `min(x, y)` on the tape is `(x + y) / 2 - |x - y| / 2`. All four losses
//! use Adam (lr 3e-4 by default). The two critics' gradients are computed
//! in parallel (`rayon::join`), each on its own tape, so the result does
//! not depend on the number of threads.

use serde::{Deserialize, Serialize};

use super::nets::{GaussianPolicy, QNetwork};
use crate::autograd::Tape;
use crate::nn::ParamSet;
use crate::nn::optim::{Adam, AdamState, Schedule, polyak_update};
use crate::tensor::{Float, Rng, Tensor};

/// SAC's settings (the defaults are the usual ones).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SacConfig {
    /// State size.
    pub obs_dim: usize,
    /// Action size.
    pub act_dim: usize,
    /// Hidden width of every network (256).
    pub hidden: usize,
    /// Hidden layers of every network (2).
    pub layers: usize,
    /// Adam learning rate of all four losses (3e-4).
    pub lr: f64,
    /// Batch size (256).
    pub batch_size: usize,
    /// Discount (0.99).
    pub gamma: f64,
    /// Polyak rate of the target critics (0.005).
    pub tau: f64,
    /// Initial temperature alpha (1.0).
    pub init_alpha: f64,
    /// Target entropy; `None` means `-act_dim`.
    pub target_entropy: Option<f64>,
}

impl SacConfig {
    /// The defaults for a task of these sizes.
    pub fn new(obs_dim: usize, act_dim: usize) -> Self {
        SacConfig {
            obs_dim,
            act_dim,
            hidden: 256,
            layers: 2,
            lr: 3e-4,
            batch_size: 256,
            gamma: 0.99,
            tau: 0.005,
            init_alpha: 1.0,
            target_entropy: None,
        }
    }

    /// The target entropy in use.
    pub fn target_entropy(&self) -> f64 {
        self.target_entropy.unwrap_or(-(self.act_dim as f64))
    }
}

use crate::data::Batch;

/// Statistics of one update.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SacStats {
    /// `L_Q_1 + L_Q_2`.
    pub critic_loss: f64,
    /// `L_pi`.
    pub policy_loss: f64,
    /// The temperature used in this update.
    pub alpha: f64,
    /// `L_alpha`.
    pub alpha_loss: f64,
    /// `-mean log pi(a~ | s)`, the policy's entropy estimate.
    pub entropy: f64,
    /// Mean of `Q_1(s, a)` on the batch.
    pub q_mean: f64,
}

impl SacStats {
    /// Whether every statistic is finite.
    pub fn all_finite(&self) -> bool {
        [
            self.critic_loss,
            self.policy_loss,
            self.alpha,
            self.alpha_loss,
            self.entropy,
            self.q_mean,
        ]
        .iter()
        .all(|v| v.is_finite())
    }
}

/// The whole learner state: networks, targets, optimiser moments, the
/// temperature and the generator of the update noise.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(bound = "T: Float")]
pub struct Sac<T> {
    /// Settings.
    pub cfg: SacConfig,
    /// The policy.
    pub policy: GaussianPolicy<T>,
    /// The twin critics.
    pub critics: Vec<QNetwork<T>>,
    /// Their Polyak targets.
    pub targets: Vec<QNetwork<T>>,
    /// `ln alpha`.
    pub log_alpha: f64,
    /// Adam moments of the policy.
    pub policy_opt: AdamState<T>,
    /// Adam moments of each critic.
    pub critic_opt: Vec<AdamState<T>>,
    /// Adam moments of `ln alpha` (1 x 1).
    pub alpha_opt: AdamState<f64>,
    /// Generator of the update noise (target and policy samples).
    pub rng: Rng,
    /// Updates done.
    pub updates: u64,
}

impl<T: Float> Sac<T> {
    /// A fresh learner; all initial weights are drawn from `seed`.
    pub fn new(cfg: SacConfig, seed: u64) -> Self {
        let mut rng = Rng::new(seed);
        let (od, ad, h, l) = (cfg.obs_dim, cfg.act_dim, cfg.hidden, cfg.layers);
        let policy = GaussianPolicy::new(od, ad, h, l, &mut rng);
        let critics: Vec<QNetwork<T>> = (0..2)
            .map(|_| QNetwork::new(od, ad, h, l, &mut rng))
            .collect();
        let targets = critics.clone();
        let adam = Adam::new(Schedule::Constant { lr: cfg.lr });
        Sac {
            policy_opt: adam.init(&policy.shapes()),
            critic_opt: critics.iter().map(|c| adam.init(&c.shapes())).collect(),
            alpha_opt: adam.init(&[(1, 1)]),
            log_alpha: cfg.init_alpha.ln(),
            policy,
            critics,
            targets,
            rng: rng.fork(),
            updates: 0,
            cfg,
        }
    }

    /// The current temperature.
    pub fn alpha(&self) -> f64 {
        self.log_alpha.exp()
    }

    fn adam(&self) -> Adam {
        Adam::new(Schedule::Constant { lr: self.cfg.lr })
    }

    /// The critics' regression targets `y` (B x 1) for next-state policy
    /// noise `eps_next` (B x act_dim).
    pub fn critic_targets(&self, b: &Batch<T>, eps_next: &Tensor<T>) -> Tensor<T> {
        let (a2, logp2) = self.policy.sample(&b.s2, eps_next);
        let q1 = self.targets[0].q(&b.s2, &a2);
        let q2 = self.targets[1].q(&b.s2, &a2);
        let (alpha, gamma) = (self.alpha(), self.cfg.gamma);
        Tensor::from_fn(b.s.rows(), 1, |i, _| {
            let minq = q1.get(i, 0).to_f64().min(q2.get(i, 0).to_f64());
            let v = minq - alpha * logp2.get(i, 0).to_f64();
            let r = b.r.get(i, 0).to_f64();
            let m = b.mask.get(i, 0).to_f64();
            T::from_f64(r + gamma * m * v)
        })
    }

    /// Critic k's loss `0.5 mean (Q_k(s, a) - y)^2`, its gradients (in
    /// parameter order) and the mean of `Q_k(s, a)`.
    pub fn critic_loss_grads(
        &self,
        k: usize,
        b: &Batch<T>,
        y: &Tensor<T>,
    ) -> (f64, Vec<Tensor<T>>, f64) {
        let critic = &self.critics[k];
        let mut tape = Tape::new();
        let x = tape.leaf(Tensor::hcat(&[&b.s, &b.a]), false);
        let params = critic.net.bind(&mut tape, true);
        let q = critic.net.apply(&mut tape, x, &params);
        let yv = tape.leaf(y.clone(), false);
        let diff = tape.sub(q, yv);
        let sq = tape.square(diff);
        let m = tape.mean(sq);
        let loss = tape.scale(m, 0.5);
        let lv = tape.value(loss).get(0, 0).to_f64();
        let q_mean = tape.value(q).mean().to_f64();
        let mut g = tape.backward(loss);
        let grads = g.take_or_zeros(&params, &critic.shapes());
        (lv, grads, q_mean)
    }

    /// The policy loss `mean (alpha log pi(a~ | s) - min_k Q_k(s, a~))` for
    /// policy noise `eps` (B x act_dim) and temperature `alpha`, its
    /// gradients (in parameter order) and `mean log pi(a~ | s)`.
    pub fn policy_loss_grads(
        &self,
        b: &Batch<T>,
        eps: &Tensor<T>,
        alpha: f64,
    ) -> (f64, Vec<Tensor<T>>, f64) {
        let mut tape = Tape::new();
        let obs = tape.leaf(b.s.clone(), false);
        let s = self.policy.sample_tape(&mut tape, obs, eps, true);
        let x = tape.concat(&[obs, s.action]);
        let mut qs = Vec::with_capacity(2);
        for c in &self.critics {
            let p = c.net.bind(&mut tape, false);
            qs.push(c.net.apply(&mut tape, x, &p));
        }
        // min(q1, q2) = (q1 + q2) / 2 - |q1 - q2| / 2
        let sum = tape.add(qs[0], qs[1]);
        let half_sum = tape.scale(sum, 0.5);
        let d = tape.sub(qs[0], qs[1]);
        let ad = tape.abs(d);
        let half_abs = tape.scale(ad, 0.5);
        let minq = tape.sub(half_sum, half_abs);
        let alogp = tape.scale(s.log_prob, alpha);
        let per_row = tape.sub(alogp, minq);
        let loss = tape.mean(per_row);
        let lv = tape.value(loss).get(0, 0).to_f64();
        let logp_mean = tape.value(s.log_prob).mean().to_f64();
        let mut g = tape.backward(loss);
        let grads = g.take_or_zeros(&s.params, &self.policy.shapes());
        (lv, grads, logp_mean)
    }

    /// One update with its noise drawn from the learner's generator.
    pub fn update(&mut self, b: &Batch<T>) -> SacStats {
        let (n, ad) = (b.s.rows(), self.cfg.act_dim);
        let eps_next = Tensor::randn(n, ad, &mut self.rng);
        let eps = Tensor::randn(n, ad, &mut self.rng);
        self.update_with_noise(b, &eps_next, &eps)
    }

    /// One update (module docs) with the given next-state and policy noise.
    pub fn update_with_noise(
        &mut self,
        b: &Batch<T>,
        eps_next: &Tensor<T>,
        eps: &Tensor<T>,
    ) -> SacStats {
        let adam = self.adam();
        let alpha = self.alpha();
        let y = self.critic_targets(b, eps_next);
        let ((l1, g1, q_mean), (l2, g2, _)) = rayon::join(
            || self.critic_loss_grads(0, b, &y),
            || self.critic_loss_grads(1, b, &y),
        );
        for (k, g) in [g1, g2].into_iter().enumerate() {
            adam.step(&mut self.critic_opt[k], self.critics[k].params_mut(), &g);
        }
        let (policy_loss, gp, logp_mean) = self.policy_loss_grads(b, eps, alpha);
        adam.step(&mut self.policy_opt, self.policy.params_mut(), &gp);
        let h_target = self.cfg.target_entropy();
        let alpha_loss = -self.log_alpha * (logp_mean + h_target);
        let ga = Tensor::scalar(-(logp_mean + h_target));
        let mut la = Tensor::scalar(self.log_alpha);
        adam.step(&mut self.alpha_opt, vec![&mut la], &[ga]);
        self.log_alpha = la.get(0, 0);
        for k in 0..2 {
            polyak_update(
                self.targets[k].params_mut(),
                self.critics[k].params(),
                self.cfg.tau,
            );
        }
        self.updates += 1;
        SacStats {
            critic_loss: l1 + l2,
            policy_loss,
            alpha,
            alpha_loss,
            entropy: -logp_mean,
            q_mean,
        }
    }
}
