//! Noise schedules (docs/ALGORITHM.md section 1), with index 0 prepended.
//!
//! VP (default), for t = 1..T:
//!
//! ```text
//! alpha_t = exp(-beta_min / T - 0.5 (beta_max - beta_min) (2t - 1) / T^2),
//! beta_min = 0.1, beta_max = 10,  beta_t = 1 - alpha_t
//! ```
//!
//! linear: beta_t evenly spaced from 1e-4 to 2e-2 (beta_1 = 1e-4, beta_T = 2e-2).
//! cosine (s = 0.008): f(u) = cos((u + s) / (1 + s) * pi / 2)^2,
//! beta_t = 1 - f(t / T) / f((t - 1) / T), clipped to [0, 0.999].
//!
//! Index 0 has beta_0 = 0, so alpha_bar_0 = 1, and
//! alpha_bar_t = prod_{k <= t} alpha_k.

use serde::{Deserialize, Serialize};

/// Which schedule.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum ScheduleKind {
    /// Variance preserving (the default).
    #[default]
    Vp,
    /// Linear betas from 1e-4 to 2e-2.
    Linear,
    /// The cosine schedule with s = 0.008.
    Cosine,
}

/// The per-step coefficients of a T-step schedule, indexed 0..=T.
#[derive(Clone, Debug, PartialEq)]
pub struct NoiseSchedule {
    /// Number of diffusion steps T.
    pub steps: usize,
    /// beta_t (beta_0 = 0).
    pub beta: Vec<f64>,
    /// alpha_t = 1 - beta_t.
    pub alpha: Vec<f64>,
    /// alpha_bar_t = prod_{k <= t} alpha_k.
    pub alpha_bar: Vec<f64>,
}

impl NoiseSchedule {
    /// Builds the schedule of `kind` with `steps` = T >= 1 steps.
    pub fn new(kind: ScheduleKind, steps: usize) -> Self {
        assert!(steps >= 1, "a schedule needs at least one step");
        let tf = steps as f64;
        let betas: Vec<f64> = match kind {
            ScheduleKind::Vp => {
                let (bmin, bmax) = (0.1, 10.0);
                (1..=steps)
                    .map(|t| {
                        let a = (-bmin / tf
                            - 0.5 * (bmax - bmin) * (2.0 * t as f64 - 1.0) / (tf * tf))
                            .exp();
                        1.0 - a
                    })
                    .collect()
            }
            ScheduleKind::Linear => (1..=steps)
                .map(|t| {
                    if steps == 1 {
                        1e-4
                    } else {
                        1e-4 + (2e-2 - 1e-4) * (t - 1) as f64 / (tf - 1.0)
                    }
                })
                .collect(),
            ScheduleKind::Cosine => {
                let s = 0.008;
                let f = |u: f64| {
                    ((u + s) / (1.0 + s) * std::f64::consts::FRAC_PI_2)
                        .cos()
                        .powi(2)
                };
                (1..=steps)
                    .map(|t| (1.0 - f(t as f64 / tf) / f((t - 1) as f64 / tf)).clamp(0.0, 0.999))
                    .collect()
            }
        };
        let mut beta = vec![0.0];
        beta.extend(betas);
        let alpha: Vec<f64> = beta.iter().map(|b| 1.0 - b).collect();
        let mut alpha_bar = Vec::with_capacity(steps + 1);
        let mut acc = 1.0;
        for &a in &alpha {
            acc *= a;
            alpha_bar.push(acc);
        }
        NoiseSchedule {
            steps,
            beta,
            alpha,
            alpha_bar,
        }
    }
}
