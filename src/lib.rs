//! `dac`: Diffusion Actor-Critic (Fang et al., ICLR 2025) for offline RL,
//! written for CPUs. `docs/ALGORITHM.md` states what it computes; modules
//! cite its sections.
//!
//! The modules stand on floors, listed from the lowest up. The rule the
//! crate keeps (pinned by `tests/it/house.rs`): a module imports only
//! modules on lower floors, never one on its own floor or above; and every
//! public item has one path (a module may list its own files' main items,
//! nothing is re-exported from another module or under another name).
//!
//! Floor 0 (imports nothing of the crate):
//! - [`atomic`]: atomic file writes (checkpoints, reports, datasets).
//! - [`checksum`]: the content hash of run files and dataset fingerprints.
//! - [`progress`]: the commands' progress bars.
//! - [`runlock`]: one writer per run folder.
//! - [`runtime`]: the thread pool, freed-memory and subnormal settings.
//! - [`tensor`]: dense column-major matrices on faer, SIMD element kernels, the RNG.
//!
//! Floor 1:
//! - [`autograd`]: the reverse-mode tape and its ops.
//! - [`plot`]: the PNG figures.
//! - [`task`]: the tasks `dac` knows, their sizes and score references, and what a
//!   dataset is (Minari metadata, D4RL names, maze maps; section 11).
//! - [`tboard`]: TensorBoard event files (the CSV logs' scalars).
//!
//! Floor 2:
//! - [`data`]: D4RL and Minari files, the Q-learning view, batches (section 6).
//! - [`env`]: environments: the bandit, the MuJoCo locomotion tasks, AntMaze in
//!   its D4RL and gymnasium-robotics flavours (section 10), the scripted navigator,
//!   Adroit pen and Franka Kitchen (section 12).
//! - [`nn`]: layers, MLPs, tape-free backprop, Adam and friends.
//!
//! Floor 3:
//! - [`codec`]: the one checkpoint codec (named tensors in safetensors, the rest JSON).
//! - [`dac`]: the algorithm (sections 1-5): schedule, networks, sampler, the update, acting.
//!
//! Floor 4:
//! - [`bandit`]: the paper's 2-D bandit (section 8), `dac`'s main job.
//! - [`sac`]: online SAC on the same engine.
//!
//! Floor 5:
//! - [`train`]: `dac train` and `dac eval`: the protocol of section 7, checkpoints,
//!   online fine-tuning (section 9).
//!
//! Floor 6:
//! - [`collect`]: `dac collect`: D4RL-style datasets from SAC runs and the antmaze navigator.
//! - [`record`]: `dac record`: videos of a run's policy in its MuJoCo task.
//! - [`replay`]: `dac dataset replay`: a dataset's transitions against the simulator.
//! - [`sweep`]: `dac sweep`: grids of runs, locally or on Slurm.
//!
//! Floor 7:
//! - [`report`]: `dac report`: the results table of run folders.

// Floor 0.
pub mod atomic;
pub mod checksum;
pub mod progress;
pub mod runlock;
pub mod runtime;
pub mod tensor;

// Floor 1.
pub mod autograd;
pub mod plot;
pub mod task;
pub mod tboard;

// Floor 2.
pub mod data;
pub mod env;
pub mod nn;

// Floor 3.
pub mod codec;
pub mod dac;

// Floor 4.
pub mod bandit;
pub mod sac;

// Floor 5.
pub mod train;

// Floor 6.
pub mod collect;
pub mod record;
pub mod replay;
pub mod sweep;

// Floor 7.
pub mod report;
