//! A frozen, acting-only copy of an agent, laid out for a few states at a
//! time (docs/ALGORITHM.md section 5's acting rule, as [`Agent::act`] computes it).
//!
//! Acting on one state runs the actor chain and the target ensemble on
//! N_a rows (10 by default). In the training layout (rows x features) a
//! product on 10 rows fills a fraction of the SIMD kernel's row tile. Here
//! activations are stored feature-major (one row's features contiguous)
//! and every layer's weights are transposed once, when the policy is made,
//! so a layer is
//!
//! ```text
//! Z^T = W^T H^T        (m = the layer's width, k = its input width, n = rows)
//! ```
//!
//! and the tile runs along the 256 features instead. The first layer splits
//! as in [`super::fused`]: z_1 = W_1^x^T x + P[state] + c, with P = W_1^s^T s
//! once per state and, for the actor, c_t = W_1^e^T emb(t) + b_1 once per
//! step. The chain's noise is drawn exactly as [`Agent::act`] draws it and
//! the candidate is chosen by the same rule, so the two agree to rounding
//! (`tests/it/fused_paths.rs`).
//!
//! Make one policy per evaluation ([`FrozenPolicy::new`] copies the weights):
//! it does not see later updates of the agent.

use rayon::prelude::*;

use super::agent::{Agent, choose_candidate};
use super::fused::fusable;
use super::nets::{TIME_DIM, fourier_features};
use super::sampler::{ChainNoise, SamplerOpts, chain_step};
use super::schedule::NoiseSchedule;
use crate::nn::Mlp;
use crate::runtime::FlushDenormals;
use crate::tensor::{Float, Rng, Tensor, product};
use faer::{Accum, Par};

/// Rows `lo .. lo + n` of `w` (in x out), transposed: out x n.
fn transposed_rows<T: Float>(w: &Tensor<T>, lo: usize, n: usize) -> Tensor<T> {
    Tensor::from_fn(w.cols(), n, |i, j| w.get(lo + j, i))
}

/// One network in the feature-major layout.
#[derive(Clone, Debug)]
struct Net<T> {
    /// W_1^s transposed: hidden x obs.
    w_s: Tensor<T>,
    /// W_1^x transposed: hidden x d.
    w_x: Tensor<T>,
    /// b_1.
    b1: Tensor<T>,
    /// Layers 2..L: (W^T (out x in), b as out x 1).
    layers: Vec<(Tensor<T>, Tensor<T>)>,
}

impl<T: Float> Net<T> {
    fn new(mlp: &Mlp<T>, obs: usize, d: usize) -> Self {
        let w1 = &mlp.layers[0].w;
        Net {
            w_s: transposed_rows(w1, 0, obs),
            w_x: transposed_rows(w1, obs, d),
            b1: mlp.layers[0].b.transpose(),
            layers: mlp.layers[1..]
                .iter()
                .map(|l| (l.w.transpose(), l.b.transpose()))
                .collect(),
        }
    }

    /// P = W_1^s^T s^T for states `s_t` (obs x B): hidden x B.
    fn state_share(&self, s_t: &Tensor<T>) -> Tensor<T> {
        let mut p = Tensor::zeros(self.w_s.rows(), s_t.cols());
        product(
            p.as_mat_mut(),
            Accum::Replace,
            self.w_s.as_mat(),
            s_t.as_mat(),
            Par::Seq,
        );
        p
    }

    /// The network on rows `x_t` (d x n, feature-major) whose column r
    /// belongs to state r mod B of `p` (hidden x B), with `c` (hidden x 1)
    /// added to the first layer; returns out x n.
    fn forward(&self, x_t: &Tensor<T>, p: &Tensor<T>, c: &Tensor<T>) -> Tensor<T> {
        let (h, n) = (self.w_x.rows(), x_t.cols());
        let b = p.cols();
        let mut z = Tensor::zeros(h, n);
        product(
            z.as_mat_mut(),
            Accum::Replace,
            self.w_x.as_mat(),
            x_t.as_mat(),
            Par::Seq,
        );
        for r in 0..n {
            let col = z.col_mut(r);
            T::k_add_assign(col, p.col(r % b));
            T::k_add_assign(col, c.data());
        }
        T::k_bias_mish(z.data_mut(), T::ZERO);
        let last = self.layers.len() - 1;
        for (l, (wt, bias)) in self.layers.iter().enumerate() {
            let mut next = Tensor::zeros(wt.rows(), n);
            product(
                next.as_mat_mut(),
                Accum::Replace,
                wt.as_mat(),
                z.as_mat(),
                Par::Seq,
            );
            for r in 0..n {
                T::k_add_assign(next.col_mut(r), bias.data());
            }
            if l < last {
                T::k_bias_mish(next.data_mut(), T::ZERO);
            }
            z = next;
        }
        z
    }
}

/// The acting networks of an agent, frozen, in the feature-major layout.
#[derive(Clone, Debug)]
pub struct FrozenPolicy<T> {
    actor: Net<T>,
    /// c_t = W_1^e^T emb(t) + b_1 for t = 1..T: hidden x T.
    time_share: Tensor<T>,
    critics: Vec<Net<T>>,
    sched: NoiseSchedule,
    opts: SamplerOpts,
    n_a: usize,
    temperature: f64,
    obs_dim: usize,
    act_dim: usize,
}

impl<T: Float> FrozenPolicy<T> {
    /// A frozen copy of `agent`'s online actor and target critic; `None`
    /// when the settings need [`Agent::act`] itself (Q-guided sampling, or
    /// networks with LayerNorm). Its products are f32 whatever the agent's
    /// precision: for a few states at a time they are faster than bf16's
    /// (BENCHMARKS.md), so acting is the same function of the weights in
    /// both precisions (docs/ALGORITHM.md section 14).
    pub fn new(agent: &Agent<T>) -> Option<Self> {
        let cfg = &agent.cfg;
        let members = &agent.critic_tar.ens.members;
        if cfg.guided_sampling || !fusable(&agent.actor.net) || !members.iter().all(fusable) {
            return None;
        }
        let (obs, d) = (cfg.obs_dim, cfg.act_dim);
        let net = &agent.actor.net;
        let sched = agent.schedule();
        let steps: Vec<f64> = (1..=sched.steps).map(|t| t as f64).collect();
        let emb = agent.actor.time.mlp.forward(&fourier_features(&steps));
        let w_e = transposed_rows(&net.layers[0].w, obs + d, TIME_DIM);
        let mut time_share = Tensor::zeros(w_e.rows(), steps.len());
        product(
            time_share.as_mat_mut(),
            Accum::Replace,
            w_e.as_mat(),
            emb.as_mat().transpose(),
            Par::Seq,
        );
        let b1 = &net.layers[0].b;
        for t in 0..steps.len() {
            T::k_add_assign(time_share.col_mut(t), b1.data());
        }
        Some(FrozenPolicy {
            actor: Net::new(net, obs, d),
            time_share,
            critics: members.iter().map(|m| Net::new(m, obs, d)).collect(),
            opts: agent.sampler_opts(),
            sched,
            n_a: cfg.n_a,
            temperature: cfg.act_temperature,
            obs_dim: obs,
            act_dim: d,
        })
    }

    /// Actions for `states` (n x obs) by the rule of [`Agent::act`], drawing
    /// the same random numbers from `rng`: N_a candidates per state from the
    /// actor, scored by the mean target Q. Not clipped.
    pub fn act(&self, states: &Tensor<T>, rng: &mut Rng) -> Tensor<T> {
        let _ftz = FlushDenormals::new();
        assert_eq!(
            states.cols(),
            self.obs_dim,
            "policy: states of size {}, the agent's are {}",
            states.cols(),
            self.obs_dim
        );
        let n = states.rows();
        let (na, d) = (self.n_a, self.act_dim);
        let rows = n * na;
        let noise = ChainNoise::draw(rows, d, &self.sched, self.opts.kind, rng);
        let s_t = states.transpose();

        // The chain, feature-major: x is d x rows.
        let p = self.actor.state_share(&s_t);
        let mut x = noise.start.transpose();
        let mut x0 = Tensor::zeros(d, rows);
        for t in (1..=self.sched.steps).rev() {
            let c = self.time_share.cols_range(t - 1, t);
            let e = self.actor.forward(&x, &p, &c);
            let z = noise.z.get(self.sched.steps - t).map(Tensor::transpose);
            chain_step(
                &self.sched,
                t,
                self.opts,
                x.data_mut(),
                e.data(),
                x0.data_mut(),
                z.as_ref().map(|z| z.data()),
            );
        }
        let cands = x.transpose();
        if na == 1 {
            return cands;
        }

        // Mean target Q of every candidate, members in parallel, summed in
        // member order as [`super::nets::mean_of`] does.
        let qs: Vec<Tensor<T>> = self
            .critics
            .par_iter()
            .map(|m| m.forward(&x, &m.state_share(&s_t), &m.b1))
            .collect();
        let mut q = qs[0].clone();
        for other in &qs[1..] {
            T::k_add_assign(q.data_mut(), other.data());
        }
        q.scale_inplace(T::ONE / T::from_f64(qs.len() as f64));

        let mut out = Tensor::zeros(n, d);
        for i in 0..n {
            let qi: Vec<f64> = (0..na).map(|k| q.get(0, k * n + i).to_f64()).collect();
            let k = choose_candidate(&qi, self.temperature, rng);
            for j in 0..d {
                out.set(i, j, cands.get(k * n + i, j));
            }
        }
        out
    }
}

/// Rows (states x N_a) up to which [`Acting`] uses the frozen policy; above
/// it the training layout's fused paths, which split the chain into row
/// blocks across threads, are faster.
pub const POLICY_MAX_ROWS: usize = 640;

/// The one dispatch of acting: `policy` (the agent's frozen copy, made
/// once by a caller that keeps it, as [`Acting`] does) for up to
/// [`POLICY_MAX_ROWS`] candidate rows, else [`Agent::act`].
pub fn act_with<T: Float>(
    agent: &Agent<T>,
    policy: Option<&FrozenPolicy<T>>,
    states: &Tensor<T>,
    rng: &mut Rng,
) -> Tensor<T> {
    match policy {
        Some(p) if states.rows() * p.n_a <= POLICY_MAX_ROWS => p.act(states, rng),
        _ => agent.act(states, rng),
    }
}

/// What acting calls: the frozen [`FrozenPolicy`] for a few states when the
/// settings allow one, else [`Agent::act`]. Make one per evaluation.
#[derive(Clone, Debug)]
pub struct Acting<'a, T> {
    agent: &'a Agent<T>,
    policy: Option<Box<FrozenPolicy<T>>>,
}

impl<'a, T: Float> Acting<'a, T> {
    /// The fastest exact way to act with `agent`'s current weights.
    pub fn of(agent: &'a Agent<T>) -> Self {
        Acting {
            agent,
            policy: FrozenPolicy::new(agent).map(Box::new),
        }
    }

    /// [`Agent::act`] only, never the frozen policy (for comparisons).
    pub fn agent_only(agent: &'a Agent<T>) -> Self {
        Acting {
            agent,
            policy: None,
        }
    }

    /// Actions for `states` (n x obs), as [`Agent::act`].
    pub fn act(&self, states: &Tensor<T>, rng: &mut Rng) -> Tensor<T> {
        act_with(self.agent, self.policy.as_deref(), states, rng)
    }

    /// Action size d.
    pub fn act_dim(&self) -> usize {
        self.agent.cfg.act_dim
    }
}
