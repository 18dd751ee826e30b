//! `dac`: the command line. With no subcommand it runs the 2-D bandit demo.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

use dac::cli;

#[derive(Parser)]
#[command(
    name = "dac",
    version,
    about = "Diffusion Actor-Critic for offline RL, on CPUs"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Option<Cmd>,
}

#[derive(Subcommand)]
enum Cmd {
    /// The paper's 2-D bandit: four learners (bc, hard, denoised, soft
    /// guidance) on the same data; writes bandit.png and bandit.json.
    Bandit(BanditArgs),
    /// Inspect offline datasets (D4RL HDF5 files, Minari datasets).
    Dataset {
        #[command(subcommand)]
        cmd: dac::data::cli::DatasetCommand,
    },
}

#[derive(clap::Args)]
struct BanditArgs {
    /// Which behaviour dataset: 0 (two clusters), 1 (three), 2 (moons), 3 (circles).
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u8).range(0..=3))]
    dataset: u8,
    /// Training steps per learner (the spec's 20,000 by default).
    #[arg(long, default_value_t = 20_000)]
    steps: u64,
    /// Random seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output directory.
    #[arg(long, default_value = "runs/bandit")]
    out: PathBuf,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Train only these learners (comma-separated: bc,hard,denoised,soft).
    #[arg(long, value_delimiter = ',')]
    learners: Vec<String>,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let res = match cli.cmd.unwrap_or(Cmd::Bandit(BanditArgs {
        dataset: 0,
        steps: 20_000,
        seed: 0,
        out: PathBuf::from("runs/bandit"),
        threads: None,
        learners: Vec::new(),
    })) {
        Cmd::Bandit(a) => cli::bandit(cli::BanditOpts {
            dataset: a.dataset as usize,
            steps: a.steps,
            seed: a.seed,
            out: a.out,
            threads: a.threads,
            learners: a.learners,
        }),
        Cmd::Dataset { cmd } => dac::data::cli::run(&cmd),
    };
    match res {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
