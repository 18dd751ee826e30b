//! `dac`: Diffusion Actor-Critic (Fang et al., ICLR 2025) for offline RL,
//! written for CPUs.
//!
//! The crate follows the data: [`tensor`] holds dense matrices and SIMD
//! element kernels, [`autograd`] the reverse-mode tape, [`nn`] layers and
//! optimisers, [`dac`] the algorithm of `DAC-SPEC.md`; [`sac`] the online SAC behind
//! `dac collect`.

pub mod autograd;
pub mod bandit;
pub mod cli;
pub mod dac;
pub mod data;
pub mod env;
pub mod nn;
pub mod plot;
pub mod report;
pub mod sac;
pub mod sweep;
pub mod task;
pub mod tensor;
pub mod train;
