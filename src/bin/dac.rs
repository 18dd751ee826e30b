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
    Bandit(BanditArgs),
    /// Inspect offline datasets (D4RL HDF5 files, Minari datasets).
    Dataset {
        #[command(subcommand)]
        cmd: DatasetCmd,
    },
    /// Train on a D4RL dataset with the paper's protocol (evaluations,
    /// checkpoints, logs, curve) into --out DIR.
    Train(TrainCli),
    /// Evaluate the newest checkpoint of a run directory.
    Eval(EvalCli),
    /// Run a plan's grid of `dac train` cells: --local N workers, or one Slurm array job (--slurm).
    Sweep(dac::sweep::SweepCli),
    /// Mean ± std over seeds per dataset and setting from run folders (Markdown, CSV, PNG).
    Report(dac::report::ReportCli),
    /// Make D4RL-style datasets (medium, medium-replay, expert,
    /// medium-expert) with an online SAC into --out DIR.
    Collect(dac::collect::CollectArgs),
}

#[derive(Subcommand)]
enum DatasetCmd {
    #[command(flatten)]
    Data(dac::data::cli::DatasetCommand),
    /// Replay a file's recorded states in dac's simulator (each version) and
    /// report how closely its next observations and rewards are reproduced.
    Replay(dac::env::replay::ReplayArgs),
}

#[derive(clap::Args)]
struct TrainCli {
    /// The dataset (a D4RL-layout HDF5 file, e.g. hopper-medium-replay-v2.hdf5).
    #[arg(long)]
    dataset: Option<PathBuf>,
    /// The task: hopper, walker2d, halfcheetah or antmaze [default: from the
    /// dataset's Minari metadata, else its file name].
    #[arg(long)]
    env: Option<String>,
    /// Reward shaping of the dataset view: iql_locomotion (the task's rule,
    /// the default), antmaze_minus_one, antmaze_scaled, antmaze_minus_quarter,
    /// antmaze_x100 or none.
    #[arg(long)]
    reward_shaping: Option<dac::data::RewardShaping>,
    /// With --resume: go on although the dataset is not the one the run
    /// trained on (its fingerprint differs).
    #[arg(long)]
    allow_other_dataset: bool,
    /// Gymnasium's version of a locomotion task: v4 or v5 [default: from the
    /// metadata, else v5 for Minari `mujoco/` folders, else v4].
    #[arg(long)]
    env_version: Option<String>,
    /// The maze of an antmaze run: umaze, medium or large [default: from the file name].
    #[arg(long)]
    maze: Option<String>,
    /// The AntMaze version evaluated in: d4rl-v0, d4rl-v2, gym-v4,
    /// gym-v4-reset-target, gym-v4-episodic, gym-v4-diverse-gr [default: from the file name, else d4rl-v0].
    #[arg(long)]
    antmaze_flavour: Option<String>,
    /// A preset of docs/ALGORITHM.md section 7 (default: inferred from the file name).
    #[arg(long)]
    preset: Option<String>,
    /// A TOML file of DacConfig keys overriding the preset (e.g. `hidden = 32`).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Training steps [default: 2000000].
    #[arg(long)]
    steps: Option<u64>,
    /// Evaluate and checkpoint every K steps [default: 10000].
    #[arg(long)]
    eval_every: Option<u64>,
    /// Episodes per evaluation [default: 10].
    #[arg(long)]
    eval_episodes: Option<usize>,
    /// A metrics.csv row every K steps [default: 1000].
    #[arg(long)]
    log_every: Option<u64>,
    /// Random seed [default: 0].
    #[arg(long)]
    seed: Option<u64>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Output directory [default: runs/<dataset>-s<seed>].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Continue the run in --out from its newest checkpoint.
    #[arg(long)]
    resume: bool,
    /// Fine-tune online from update K on: one environment step before each
    /// update, batches from a ring buffer holding the offline data and the
    /// online transitions [default: off]; 0 = online from the start.
    #[arg(long, value_name = "K")]
    finetune_at: Option<u64>,
    /// Capacity of the fine-tuning buffer (with --finetune-at) [default: 1000000].
    #[arg(long, value_name = "C")]
    buffer_size: Option<usize>,
    /// Stop once this many steps are done, as if killed (for tests).
    #[arg(long, hide = true)]
    halt_at: Option<u64>,
}

#[derive(clap::Args)]
struct EvalCli {
    /// The run directory (the --out of `dac train`).
    #[arg(long)]
    run: PathBuf,
    /// Episodes (default: the run's --eval-episodes).
    #[arg(long)]
    episodes: Option<usize>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Print the result as JSON.
    #[arg(long)]
    json: bool,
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
    /// The picture: `learners` (one panel per learner on --dataset) or
    /// `paper` (the paper's Figure 2: datasets 0-3, one panel each, hard,
    /// denoised and soft samples overlaid; trains on all four datasets).
    #[arg(long, value_enum, default_value_t = FigureArg::Learners)]
    figure: FigureArg,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum FigureArg {
    Learners,
    Paper,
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
        Cmd::Bandit(a) => dac::bandit::bandit(dac::bandit::BanditOpts {
            dataset: a.dataset as usize,
            steps: a.steps,
            seed: a.seed,
            out: a.out,
            threads: a.threads,
            learners: a.learners,
            figure: match a.figure {
                FigureArg::Learners => dac::bandit::FigureLayout::Learners,
                FigureArg::Paper => dac::bandit::FigureLayout::Paper,
            },
        }),
        Cmd::Dataset {
            cmd: DatasetCmd::Data(cmd),
        } => dac::data::cli::run(&cmd),
        Cmd::Dataset {
            cmd: DatasetCmd::Replay(a),
        } => dac::env::replay::run(&a),
        Cmd::Train(a) => dac::train::train(&dac::train::TrainArgs {
            dataset: a.dataset,
            env: a.env,
            preset: a.preset,
            config: a.config,
            steps: a.steps,
            eval_every: a.eval_every,
            eval_episodes: a.eval_episodes,
            log_every: a.log_every,
            seed: a.seed,
            threads: a.threads,
            out: a.out,
            resume: a.resume,
            finetune_at: a.finetune_at,
            buffer_size: a.buffer_size,
            maze: a.maze,
            antmaze_flavour: a.antmaze_flavour,
            env_version: a.env_version,
            allow_other_dataset: a.allow_other_dataset,
            reward_shaping: a.reward_shaping,
            halt_at: a.halt_at,
            progress: true,
        })
        .map(|_| ()),
        Cmd::Eval(a) => dac::train::eval_run(&a.run, a.episodes, a.threads).and_then(|r| {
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
    };
    match res {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
