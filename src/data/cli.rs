//! `dac dataset ...`: the dataset subcommands. `info` prints what a file
//! holds (keys, dtypes, shapes), what the Q-learning view makes of it
//! (transitions, trajectories, returns, shaped rewards) and whether its
//! sizes fit a task.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Result, bail};

use super::qlearning::{ACTION_CLIP, RewardShaping, Transitions, ViewOptions, check_task};
use super::{Format, detect_format, h5, load};
use crate::task::Task;

/// `dac dataset <command>`.
#[derive(Debug, clap::Subcommand)]
pub enum DatasetCommand {
    /// Describe a D4RL HDF5 file or a Minari dataset folder.
    Info(InfoArgs),
}

/// Arguments of `dac dataset info`.
#[derive(Debug, clap::Args)]
pub struct InfoArgs {
    /// D4RL `.hdf5` file, or a Minari dataset folder / `main_data.hdf5`.
    pub path: PathBuf,
    /// Task whose sizes the data must have (hopper, walker2d, halfcheetah,
    /// antmaze, bandit); guessed from the file name when left out.
    #[arg(long, value_parser = parse_task)]
    pub env: Option<Task>,
    /// Reward shaping to report (iql_locomotion, antmaze_minus_one,
    /// antmaze_scaled, antmaze_x100, none); the task's default when left out.
    #[arg(long)]
    pub reward_shaping: Option<RewardShaping>,
}

fn parse_task(s: &str) -> Result<Task, String> {
    Task::parse(s).ok_or_else(|| {
        let names: Vec<_> = Task::ALL.iter().map(|t| t.name()).collect();
        format!("unknown task '{s}'; choose one of {}", names.join(", "))
    })
}

/// Runs a dataset subcommand, printing to stdout.
pub fn run(cmd: &DatasetCommand) -> Result<()> {
    match cmd {
        DatasetCommand::Info(args) => {
            print!("{}", info(args)?);
            Ok(())
        }
    }
}

/// Guesses the task from a path: the first component (split at `-`, `_`
/// or `/`) that names one, as in `hopper-medium-v2.hdf5` or
/// `mujoco/hopper/medium-v0`.
pub fn guess_task(path: &Path) -> Option<Task> {
    let s = path.to_string_lossy().to_ascii_lowercase();
    s.split(['/', '\\', '-', '.', '_']).find_map(Task::parse)
}

/// The `dataset info` report as text.
pub fn info(args: &InfoArgs) -> Result<String> {
    let path = &args.path;
    let p = path.display();
    let format = detect_format(path)?;
    let raw = load(path)?;
    let mut out = String::new();
    let size = std::fs::metadata(super::minari::data_file(path))
        .map(|m| m.len())
        .unwrap_or(0);
    let layout = match format {
        Format::D4rl => "D4RL layout",
        Format::Minari => "Minari layout",
    };
    writeln!(
        out,
        "file          {p} ({layout}, {:.1} MB)",
        size as f64 / 1e6
    )?;
    if format == Format::D4rl {
        let f = h5::open(path)?;
        for line in list_keys(&f, "") {
            writeln!(out, "  {line}")?;
        }
    }
    let count = |v: &[bool]| v.iter().filter(|&&b| b).count();
    writeln!(
        out,
        "steps         {} (observation size {}, action size {}); {} terminals, {} timeouts",
        raw.len,
        raw.obs_dim,
        raw.act_dim,
        count(&raw.terminals),
        count(&raw.timeouts)
    )?;

    let (task, how) = match args.env {
        Some(t) => (Some(t), "--env"),
        None => (guess_task(path), "guessed from the path"),
    };
    let view = Transitions::from_raw(
        &raw,
        &ViewOptions {
            shaping: RewardShaping::None,
            clip_actions: false,
        },
    )
    .map_err(|e| anyhow::anyhow!("{p}: {e}"))?;
    match task {
        Some(t) => match check_task(&view, t) {
            Ok(()) => writeln!(out, "task          {t} ({how}): sizes match")?,
            Err(e) if args.env.is_some() => bail!("{p}: {e}"),
            Err(e) => writeln!(out, "task          {t} ({how}): warning: {e}")?,
        },
        None => writeln!(out, "task          unknown (pass --env to check sizes)")?,
    }

    let ret = &view.trajectory_returns;
    let (lo, hi) = min_max(ret.iter().copied());
    let mean = ret.iter().sum::<f64>() / ret.len() as f64;
    writeln!(
        out,
        "view          {} transitions, {} trajectories, {} terminal",
        view.len,
        view.num_trajectories(),
        view.masks.iter().filter(|&&m| m == 0.0).count()
    )?;
    writeln!(
        out,
        "returns       min {lo:.3}, mean {mean:.3}, max {hi:.3}"
    )?;
    if let Some(t) = task
        && let (Some(a), Some(b), Some(c)) = (
            t.normalized_score(lo),
            t.normalized_score(mean),
            t.normalized_score(hi),
        )
    {
        writeln!(
            out,
            "normalised    min {a:.1}, mean {b:.1}, max {c:.1} ({t} reference returns)"
        )?;
    }
    let (rlo, rhi) = min_max(view.rewards.iter().map(|&r| r as f64));
    writeln!(out, "rewards       min {rlo:.4}, max {rhi:.4} (as stored)")?;
    let shaping = args
        .reward_shaping
        .or(task.map(RewardShaping::default_for))
        .unwrap_or_default();
    let mut shaped = view.rewards.clone();
    match shaping.apply(&mut shaped, ret) {
        Ok(()) => {
            let (slo, shi) = min_max(shaped.iter().map(|&r| r as f64));
            writeln!(out, "shaped        min {slo:.4}, max {shi:.4} ({shaping})")?;
        }
        Err(e) => writeln!(out, "shaped        not possible: {e}")?,
    }
    let (alo, ahi) = min_max(view.actions.iter().map(|&a| a as f64));
    let clipped = view
        .actions
        .iter()
        .filter(|a| a.abs() > ACTION_CLIP)
        .count();
    writeln!(
        out,
        "actions       min {alo:.4}, max {ahi:.4}; {clipped} values beyond +-(1 - 1e-5) get clipped"
    )?;
    Ok(out)
}

fn min_max(v: impl Iterator<Item = f64>) -> (f64, f64) {
    v.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
        (a.min(x), b.max(x))
    })
}

/// `name: dtype shape` for every dataset under `g`, groups expanded.
fn list_keys(g: &hdf5::Group, prefix: &str) -> Vec<String> {
    let mut lines = Vec::new();
    let mut names = g.member_names().unwrap_or_default();
    names.sort();
    for n in names {
        let full = format!("{prefix}{n}");
        if let Ok(ds) = g.dataset(&n) {
            lines.push(format!("{full}: {}", h5::describe(&ds)));
        } else if let Ok(sub) = g.group(&n) {
            lines.extend(list_keys(&sub, &format!("{full}/")));
        }
    }
    lines
}
