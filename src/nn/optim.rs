//! Optimisation: Adam, clipping by global norm, the cosine decay schedule
//! and Polyak/EMA target updates, matching optax.
//!
//! Adam (optax `scale_by_adam`, b1 = 0.9, b2 = 0.999, eps = 1e-8, eps_root = 0),
//! at update number k = 1, 2, ... with learning rate lr_k:
//!
//! ```text
//! m = b1 m + (1 - b1) g,    v = b2 v + (1 - b2) g^2
//! p -= lr_k * (m / (1 - b1^k)) / (sqrt(v / (1 - b2^k)) + eps)
//! ```
//!
//! Cosine decay (optax `cosine_decay_schedule`, alpha = 0), evaluated at the
//! count of updates already applied (0 for the first):
//!
//! ```text
//! lr(c) = lr0 * 0.5 * (1 + cos(pi * min(c, N) / N))
//! ```
//!
//! Global-norm clipping (optax `clip_by_global_norm`): with
//! n = sqrt(sum of all squared gradient entries), gradients are scaled by
//! max_norm / n when n > max_norm and left alone otherwise.
//!
//! Polyak update (optax `incremental_update`): target = tau p + (1 - tau) target.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::tensor::{Float, Tensor};

/// Learning rate as a function of the number of updates already applied.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Schedule {
    /// A constant rate.
    Constant {
        /// The rate.
        lr: f64,
    },
    /// optax's `cosine_decay_schedule(lr, decay_steps, alpha = 0)`.
    Cosine {
        /// Initial rate.
        lr: f64,
        /// Steps over which it decays to zero.
        decay_steps: u64,
    },
}

impl Schedule {
    /// The rate after `count` updates.
    pub fn at(&self, count: u64) -> f64 {
        match *self {
            Schedule::Constant { lr } => lr,
            Schedule::Cosine { lr, decay_steps } => {
                if decay_steps == 0 {
                    return lr;
                }
                let c = count.min(decay_steps) as f64;
                lr * 0.5 * (1.0 + (std::f64::consts::PI * c / decay_steps as f64).cos())
            }
        }
    }
}

/// Adam's hyper-parameters.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Adam {
    /// The learning-rate schedule.
    pub schedule: Schedule,
    /// First-moment decay.
    pub b1: f64,
    /// Second-moment decay.
    pub b2: f64,
    /// Added to the root of the second moment.
    pub eps: f64,
}

impl Adam {
    /// optax defaults (b1 0.9, b2 0.999, eps 1e-8) with the given schedule.
    pub fn new(schedule: Schedule) -> Self {
        Adam {
            schedule,
            b1: 0.9,
            b2: 0.999,
            eps: 1e-8,
        }
    }

    /// Zero moments for parameters of these shapes.
    pub fn init<T: Float>(&self, shapes: &[(usize, usize)]) -> AdamState<T> {
        AdamState {
            m: shapes.iter().map(|&(r, c)| Tensor::zeros(r, c)).collect(),
            v: shapes.iter().map(|&(r, c)| Tensor::zeros(r, c)).collect(),
            count: 0,
        }
    }

    /// One update of `params` with `grads` (same order and shapes as the
    /// state). Returns the learning rate used.
    pub fn step<T: Float>(
        &self,
        state: &mut AdamState<T>,
        params: Vec<&mut Tensor<T>>,
        grads: &[Tensor<T>],
    ) -> f64 {
        assert_eq!(
            params.len(),
            grads.len(),
            "Adam: {} params, {} grads",
            params.len(),
            grads.len()
        );
        assert_eq!(
            params.len(),
            state.m.len(),
            "Adam: state is for another parameter set"
        );
        let lr = self.schedule.at(state.count);
        state.count += 1;
        let k = state.count as i32;
        let bc1 = 1.0 - self.b1.powi(k);
        let bc2 = 1.0 - self.b2.powi(k);
        let (b1, b2, eps) = (
            T::from_f64(self.b1),
            T::from_f64(self.b2),
            T::from_f64(self.eps),
        );
        let (c1, c2) = (T::from_f64(1.0 - self.b1), T::from_f64(1.0 - self.b2));
        let (inv_bc1, inv_bc2) = (T::from_f64(1.0 / bc1), T::from_f64(1.0 / bc2));
        let lr_t = T::from_f64(lr);
        // Elementwise, so parameter tensors run in parallel with results
        // independent of the thread count.
        let work: Vec<_> = params
            .into_iter()
            .zip(grads)
            .zip(state.m.iter_mut())
            .zip(state.v.iter_mut())
            .collect();
        work.into_par_iter().for_each(|(((p, g), m), v)| {
            assert_eq!(p.shape(), g.shape(), "Adam: gradient shape");
            for (((p, &g), m), v) in p
                .data_mut()
                .iter_mut()
                .zip(g.data())
                .zip(m.data_mut())
                .zip(v.data_mut())
            {
                *m = b1 * *m + c1 * g;
                *v = b2 * *v + c2 * g * g;
                let mhat = *m * inv_bc1;
                let vhat = *v * inv_bc2;
                *p -= lr_t * mhat / (vhat.sqrt() + eps);
            }
        });
        lr
    }
}

/// Adam's moments and update count for one parameter set.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(bound = "T: Float")]
pub struct AdamState<T> {
    /// First moments.
    pub m: Vec<Tensor<T>>,
    /// Second moments.
    pub v: Vec<Tensor<T>>,
    /// Updates applied so far.
    pub count: u64,
}

/// The global L2 norm over a set of gradients (accumulated in f64).
pub fn global_norm<T: Float>(grads: &[Tensor<T>]) -> f64 {
    grads
        .iter()
        .map(|g| g.sum_sq().to_f64())
        .sum::<f64>()
        .sqrt()
}

/// Clips `grads` to global norm `max_norm`; returns the norm before clipping.
pub fn clip_by_global_norm<T: Float>(grads: &mut [Tensor<T>], max_norm: f64) -> f64 {
    let n = global_norm(grads);
    if n > max_norm {
        let s = T::from_f64(max_norm / n);
        for g in grads.iter_mut() {
            g.scale_inplace(s);
        }
    }
    n
}

/// Polyak update: `target = tau * online + (1 - tau) * target`.
pub fn polyak_update<T: Float>(target: Vec<&mut Tensor<T>>, online: Vec<&Tensor<T>>, tau: f64) {
    assert_eq!(
        target.len(),
        online.len(),
        "polyak_update: parameter sets differ"
    );
    let (a, b) = (T::from_f64(tau), T::from_f64(1.0 - tau));
    let work: Vec<_> = target.into_iter().zip(online).collect();
    work.into_par_iter().for_each(|(t, p)| {
        assert_eq!(t.shape(), p.shape(), "polyak_update: shapes differ");
        for (t, &p) in t.data_mut().iter_mut().zip(p.data()) {
            *t = a * p + b * *t;
        }
    });
}
