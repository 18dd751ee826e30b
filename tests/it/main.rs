//! The integration tests, one binary for all areas (one build and one link
//! of HDF5 and MuJoCo instead of one per file); each module is one area.
//! Two tests that set process-wide environment variables keep binaries of
//! their own: tests/env_assets.rs and tests/plot_font.rs.
//!
//! Run one area with `cargo test --release --test it gradcheck::`.

#[path = "../support/mod.rs"]
mod support;

mod antmaze_parity;
mod antmaze_train;
mod authors_parity;
mod bandit_demo;
mod bench_cli;
mod bf16_precision;
mod checkpoint_format;
mod collect;
mod dac_algorithm;
mod data_batch;
mod data_cli;
mod data_parity;
mod data_view;
mod denoised_chain;
mod disk_full;
mod env_bandit;
mod env_mujoco;
mod env_parity;
mod finetune_buffer;
mod finetune_run;
mod fused_paths;
mod gradcheck;
mod house;
mod minari_meta;
mod pen_kitchen_parity;
mod pen_kitchen_train;
mod plot_figures;
mod record;
mod report;
mod run_folders;
mod sac;
mod sac_ops;
mod sweep_local;
mod sweep_slurm;
mod tensorboard;
mod train_eval;
mod train_run;
