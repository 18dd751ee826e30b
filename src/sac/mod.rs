//! Soft Actor-Critic (Haarnoja et al., 2018, with automatic entropy
//! tuning) on the crate's own engine; `dac collect` ([`crate::collect`])
//! uses it to make D4RL-style datasets.
//!
//! - [`nets`]: ReLU MLPs, the tanh-Gaussian policy and its log-probability,
//!   the Q critic.
//! - [`agent`]: [`Sac`], the update (twin critics with Polyak targets,
//!   policy, temperature) and its losses.
//! - [`replay`]: [`Replay`], every environment step of a run.

pub mod agent;
pub mod nets;
pub mod replay;

pub use agent::{Sac, SacConfig, SacStats};
pub use nets::{GaussianPolicy, QNetwork, relu_mlp};
pub use replay::{Replay, Transition};
