//! Diffusion Actor-Critic (docs/ALGORITHM.md sections 1-5).
//!
//! - [`schedule`]: noise schedules (vp, linear, cosine) with index 0 prepended.
//! - [`nets`]: the actor eps_theta(s, x_t, t) and the critic ensemble.
//! - [`sampler`]: DDPM with x0 clipping, DDIM, Q-guided sampling, and the
//!   chain on a tape for the `denoised` guidance.
//! - [`engine`]: the dispatcher between the fused paths and the simple ones.
//! - [`fused`]: tape-free fused paths for the no-gradient work (targets,
//!   guidance gradient, acting), with reusable workspaces.
//! - [`policy`]: a frozen acting-only copy in a layout for a few states.
//! - [`agent`]: the whole learner state, one training step, acting.
//! - [`config`]: settings with the spec's defaults and the published presets.
//! - [`bc`]: plain diffusion behaviour cloning (the bandit's BC learner).
//! - [`denoised`]: the `denoised` guidance's chain and its reverse pass, tape-free.

pub mod agent;
pub mod bc;
pub mod config;
pub mod denoised;
pub mod engine;
pub mod fused;
pub mod nets;
pub mod policy;
pub mod sampler;
pub mod schedule;

pub use agent::{Agent, StepStats};
pub use config::DacConfig;
