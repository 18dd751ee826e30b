//! `dac`: Diffusion Actor-Critic (Fang et al., ICLR 2025) for offline RL,
//! written for CPUs. `docs/ALGORITHM.md` states what it computes; modules
//! cite its sections.
//!
//! The crate follows the data, each module depending only on those above it:
//!
//! - [`tensor`]: dense column-major matrices on faer, SIMD element kernels, the RNG.
//! - [`autograd`]: the reverse-mode tape and its ops.
//! - [`nn`]: layers, MLPs, tape-free backprop, Adam and friends.
//! - [`dac`]: the algorithm (sections 1-5): schedule, networks, sampler, the update, acting.
//! - [`bandit`]: the paper's 2-D bandit (section 8), `dac`'s main job.
//! - [`task`]: the tasks `dac` knows, their sizes and score references, and what a
//!   dataset is (Minari metadata, D4RL names, maze maps; section 11).
//! - [`data`]: D4RL and Minari files, the Q-learning view, batches (section 6).
//! - [`env`]: environments: the bandit, the MuJoCo locomotion tasks, AntMaze in
//!   its D4RL and gymnasium-robotics flavours (section 10), the scripted navigator.
//! - [`train`]: `dac train` and `dac eval`: the protocol of section 7, checkpoints,
//!   online fine-tuning (section 9).
//! - [`sac`]: online SAC on the same engine.
//! - [`collect`]: `dac collect`: D4RL-style datasets from SAC runs and the antmaze navigator.
//! - [`sweep`]: `dac sweep`: grids of runs, locally or on Slurm.
//! - [`report`]: `dac report`: the results table of run folders.
//! - [`plot`]: the PNG figures.
//! - [`progress`]: the commands' progress bars.
//! - [`codec`]: the one checkpoint codec (named tensors in safetensors, the rest JSON).
//! - [`atomic`]: atomic file writes (checkpoints, reports, datasets).
//! - [`checksum`]: the content hash of run files and dataset fingerprints.
//! - [`runlock`]: one writer per run folder.
//! - [`runtime`]: the thread pool, freed-memory and subnormal settings.

pub mod atomic;
pub mod autograd;
pub mod bandit;
pub mod checksum;
pub mod codec;
pub mod collect;
pub mod dac;
pub mod data;
pub mod env;
pub mod nn;
pub mod plot;
pub mod progress;
pub mod report;
pub mod runlock;
pub mod runtime;
pub mod sac;
pub mod sweep;
pub mod task;
pub mod tensor;
pub mod train;
