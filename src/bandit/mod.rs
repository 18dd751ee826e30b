//! The paper's 2-D bandit demo (docs/ALGORITHM.md section 8), `dac`'s
//! main job: a check of the guidance terms that needs no simulator.
//!
//! - [`data`]: the reward, the four behaviour datasets, batches of
//!   distinct rows with fresh reward noise.
//! - [`learner`]: the four learners (BC, hard, denoised, soft), training,
//!   sampling and scoring.
//! - [`command`]: `dac bandit`, its scheduling, progress, report and
//!   pictures.

pub mod command;
pub mod data;
pub mod learner;

pub use command::{BANDIT_SAMPLES, BanditOpts, BanditReport, FigureLayout, bandit};
pub use data::BanditData;
pub use learner::{LEARNERS, Learner, LearnerResult, train_learner};
