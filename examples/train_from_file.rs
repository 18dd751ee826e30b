//! Trains DAC on a dataset file through the library, as `dac train` does,
//! and prints the run's summary.
//!
//! ```text
//! cargo run --release --example train_from_file -- DATASET [STEPS] [OUT]
//! ```
//!
//! `DATASET` is a D4RL-layout HDF5 file or a Minari dataset folder (the task,
//! preset and environment come from its metadata or name, docs/ALGORITHM.md
//! section 11); `STEPS` defaults to 2,000 and `OUT` to `runs/example`. For a
//! file to try it on: `dac collect --env hopper --out runs/collect-hopper`.
use std::path::PathBuf;
use std::process::ExitCode;

use dac::train::TrainArgs;
use dac::train::protocol::ProtocolArgs;

fn main() -> ExitCode {
    let mut argv = std::env::args().skip(1);
    let Some(dataset) = argv.next() else {
        eprintln!("usage: train_from_file DATASET [STEPS] [OUT]");
        return ExitCode::FAILURE;
    };
    let steps = match argv.next().map(|s| s.parse::<u64>()) {
        None => 2_000,
        Some(Ok(n)) => n,
        Some(Err(_)) => {
            eprintln!("error: STEPS must be a whole number");
            return ExitCode::FAILURE;
        }
    };
    let out = argv.next().unwrap_or_else(|| "runs/example".into());
    let args = TrainArgs {
        dataset: Some(PathBuf::from(dataset)),
        out: Some(PathBuf::from(out)),
        protocol: ProtocolArgs {
            steps: Some(steps),
            eval_every: Some(steps.div_ceil(4).max(1)),
            eval_episodes: Some(5),
            ..ProtocolArgs::default()
        },
        ..TrainArgs::default()
    };
    match dac::train::train(&args) {
        Ok(s) => {
            println!(
                "final score {:.2}, best {:.2}, {} steps at {:.1} updates/s",
                s.final_score, s.best_score, s.steps, s.updates_per_s
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
