//! Real runs (docs/ALGORITHM.md section 7): the evaluation protocol, `dac train` and
//! `dac eval`, checkpoints, logs and curves.
//!
//! - [`eval`]: N episodes in lockstep with one batched policy call per step,
//!   actions clipped to [-1, 1], returns and normalised D4RL scores.
//! - [`checkpoint`]: the whole run state as safetensors (weights, optimiser
//!   moments) plus JSON (the rest), written atomically every evaluation.
//! - [`protocol`]: the run protocol (steps, cadences, seed, fine-tuning), its
//!   defaults, validation, flags and comparison with a started run.
//! - [`settings`]: the run's settings and their resolution (new runs, `--resume`).
//! - [`sim`]: the environment of a run beyond its task (maze, version, flavour).
//! - [`files`]: the CSV logs, `summary.json` and `curve.png`.
//! - [`run`]: the run folder's lock and state, the training loop.
//! - [`online`]: online fine-tuning after `--finetune-at K` steps.
//!
//! The protocol's defaults: 2,000,000 gradient steps, an evaluation of 10
//! episodes every 10,000 steps, final score = the mean normalised score of
//! the last 5 evaluations. A run directory holds
//!
//! | file | content |
//! |---|---|
//! | `config.toml` | `[run]` (dataset, env, `env_version`, preset, steps, intervals, seed, reward shaping, `finetune_at` and `buffer_size`, Minari's `ref_scores`, `dataset_fingerprint`, antmaze's `[run.antmaze]` maze and flavour, with the map, time limit and reward when not the defaults; `[run.pen]` / `[run.kitchen]` flavour, time limit and the kitchen's tasks) and `[dac]` (every [`crate::dac::DacConfig`] field); its last line is the checksum of the rest, verified on every read |
//! | `.lock` | the lock of the one process writing the folder, with its pid ([`crate::runlock`]) |
//! | `metrics.csv` | every `log_every` steps and at each evaluation: the step and every [`crate::dac::StepStats`] field averaged over the steps since the previous row |
//! | `eval.csv` | step, mean, median, std, min and max return, normalised score (antmaze: 100 x the success rate, and a `success_rate` column; the gym mazes without Minari references call that figure `success_percent`; the pen: `success_rate`; the kitchen: `success_rate` (every task done) and `tasks_completed` (the mean per episode)) |
//! | `online.csv` | with `--finetune-at`: per finished online episode, the step, episode index, return, normalised score, length, terminated (docs/ALGORITHM.md section 9) |
//! | `curve.png` | normalised score (evaluations; with `--finetune-at` also the online episodes and the switch) and critic loss against steps |
//! | `summary.json` | `final_score`, `best_score`, `steps`, `wall_s`, `updates_per_s` (written at the end); with `--finetune-at` also `online`: environment steps, episodes, the last 10 episodes' mean return and score, online and offline iterations per second |
//! | `checkpoints/` | the newest two checkpoints (each with its checksums) and `latest`; a damaged newest one falls back to the other |
//!
//! `--config FILE.toml` overrides any [`crate::dac::DacConfig`] key of the
//! preset (e.g. `hidden = 32` for a small test network); `obs_dim` and
//! `act_dim` always come from the dataset and `total_steps` from `--steps`.
//!
//! Evaluation `k` (after `step` steps) uses episode seeds
//! [`eval::eval_seeds`]`(seed, step, n)`, so `dac eval` on a checkpoint
//! repeats the evaluation the run logged for it.

pub mod checkpoint;
pub mod eval;
pub mod files;
pub mod online;
pub mod protocol;
mod resume;
pub mod run;
pub mod settings;
pub mod sim;

pub use eval::{
    Episode, EpisodeEnd, EvalStats, act_per_episode, eval_seeds, evaluate, run_episodes,
};
pub use files::Summary;
pub use run::{EvalReport, eval_run, train};
pub use settings::{RunConfig, RunSettings, TrainArgs};
