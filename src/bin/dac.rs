//! `dac`: the command line. With no subcommand it runs the 2-D bandit demo.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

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
    Bandit(dac::bandit::command::BanditArgs),
    /// Inspect offline datasets (D4RL HDF5 files, Minari datasets).
    Dataset {
        #[command(subcommand)]
        cmd: DatasetCmd,
    },
    /// Train on a D4RL dataset with the paper's protocol (evaluations,
    /// checkpoints, logs, curve) into --out DIR.
    Train(dac::train::TrainArgs),
    /// Evaluate the newest checkpoint of a run directory.
    Eval(EvalCli),
    /// Run a plan's grid of `dac train` cells: --local N workers, or one Slurm array job (--slurm).
    Sweep(dac::sweep::SweepCli),
    /// Mean ± std over seeds per dataset and setting from run folders (Markdown, CSV, PNG).
    Report(dac::report::ReportCli),
    /// Make D4RL-style datasets (medium, medium-replay, expert,
    /// medium-expert) with an online SAC into --out DIR.
    Collect(dac::collect::CollectArgs),
    /// Film the newest checkpoint of a run acting in its MuJoCo task
    /// (its evaluation episodes, offscreen) as a GIF or mp4.
    Record(dac::record::RecordArgs),
}

#[derive(Subcommand)]
enum DatasetCmd {
    #[command(flatten)]
    Data(dac::data::cli::DatasetCommand),
    /// Replay a file's recorded states in dac's simulator (each version) and
    /// report how closely its next observations and rewards are reproduced.
    Replay(dac::replay::ReplayArgs),
}

#[derive(clap::Args)]
struct EvalCli {
    /// The run directory (the --out of `dac train`).
    #[arg(long)]
    run: PathBuf,
    /// Episodes (default: the run's --eval-episodes).
    #[arg(long)]
    episodes: Option<usize>,
    #[command(flatten)]
    threads: dac::runtime::ThreadArgs,
    /// Print the result as JSON.
    #[arg(long)]
    json: bool,
}

fn main() -> ExitCode {
    dac::runtime::keep_freed_memory();
    let cli = Cli::parse();
    // No subcommand: `dac bandit` with its own defaults.
    let cmd = cli.cmd.unwrap_or_else(|| {
        Cli::parse_from(["dac", "bandit"])
            .cmd
            .expect("bandit parses")
    });
    let res = match cmd {
        Cmd::Bandit(a) => dac::bandit::bandit(a.opts()),
        Cmd::Dataset {
            cmd: DatasetCmd::Data(cmd),
        } => dac::data::cli::run(&cmd),
        Cmd::Dataset {
            cmd: DatasetCmd::Replay(a),
        } => dac::replay::run(&a),
        Cmd::Train(a) => dac::train::train(&dac::train::TrainArgs {
            progress: true,
            ..a
        })
        .map(|_| ()),
        Cmd::Eval(a) => dac::train::eval_run(&a.run, a.episodes, a.threads.threads).and_then(|r| {
            if a.json {
                println!("{}", serde_json::to_string_pretty(&r)?);
            } else {
                dac::train::run::print_eval(&r);
            }
            Ok(())
        }),
        Cmd::Sweep(a) => dac::sweep::run(&a),
        Cmd::Report(a) => dac::report::run(&a),
        Cmd::Collect(a) => dac::collect::run(&a),
        Cmd::Record(a) => dac::record::run(&a),
    };
    match res {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
