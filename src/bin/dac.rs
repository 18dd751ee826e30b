//! `dac`: the command line. Each subcommand is a thin call into the
//! library, which holds the logic.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "dac",
    version,
    about = "Diffusion Actor-Critic for offline RL, on the CPU"
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Inspect offline datasets (D4RL HDF5 files, Minari datasets).
    Dataset {
        #[command(subcommand)]
        cmd: dac::data::cli::DatasetCommand,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match &cli.command {
        Some(Command::Dataset { cmd }) => dac::data::cli::run(cmd),
        None => Ok(()),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
