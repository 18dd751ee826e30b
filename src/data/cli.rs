//! `dac dataset ...`: the dataset subcommands.
//!
//! `dac dataset info FILE [--env NAME] [--json]` reports a [`super::DatasetSummary`]:
//! `format`, `rows`, `transitions` (size of the Q-learning view),
//! `episodes` (those ending with a terminal or a timeout), `obs_dim`,
//! `act_dim`, `terminals`, `timeouts`, `return` {min, mean, max} over those
//! episodes and, with `--env`, their `normalized_score` {min, mean, max},
//!
//! ```text
//! score = 100 * (R - R_random) / (R_expert - R_random).
//! ```
//!
//! `--json` prints exactly those keys as one object; the text form adds
//! the file's keys and dtypes, the task check, the view's trajectories and
//! the reward and action ranges. Any bad input is one error line naming
//! the file.

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::Result;

use super::qlearning::{ACTION_CLIP, RewardShaping, check_task};
use super::summary::{MinMeanMax, min_max, summarize};
use super::{Format, h5};
use crate::task::Task;
use crate::task::guess_task;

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
    /// antmaze_scaled, antmaze_minus_quarter, antmaze_x100, none); the
    /// task's default when left out.
    #[arg(long)]
    pub reward_shaping: Option<RewardShaping>,
    /// Print the summary as one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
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

/// The `dataset info` report: one JSON object with `--json`, else text
/// whose first lines are the [`super::DatasetSummary`] fields (`name  value`), followed
/// by more detail (keys and dtypes, task check, trajectories of the view,
/// reward and action ranges).
pub fn info(args: &InfoArgs) -> Result<String> {
    let path = &args.path;
    let p = path.display();
    let (s, raw, view) = summarize(path, args.env)?;
    if args.json {
        let mut out = serde_json::to_string(&s)?;
        out.push('\n');
        return Ok(out);
    }
    let mut out = String::new();
    let stats = |s: Option<MinMeanMax>, prec: usize| match s {
        Some(s) => format!(
            "min {:.prec$}, mean {:.prec$}, max {:.prec$}",
            s.min, s.mean, s.max
        ),
        None => "none (no episode ends with a terminal or a timeout)".to_string(),
    };
    writeln!(out, "format        {}", s.format.name())?;
    writeln!(out, "rows          {}", s.rows)?;
    writeln!(out, "transitions   {}", s.transitions)?;
    writeln!(out, "episodes      {}", s.episodes)?;
    writeln!(out, "obs_dim       {}", s.obs_dim)?;
    writeln!(out, "act_dim       {}", s.act_dim)?;
    writeln!(out, "terminals     {}", s.terminals)?;
    writeln!(out, "timeouts      {}", s.timeouts)?;
    writeln!(out, "return        {}", stats(s.episode_return, 3))?;
    let id = &s.identity;
    if s.normalized_score.is_some() {
        let rate = s
            .success_rate
            .map_or(String::new(), |r| format!("; success rate {r:.3}"));
        writeln!(
            out,
            "normalized_score {} ({}{rate})",
            stats(s.normalized_score, 1),
            id.normalisation
        )?;
    }
    match (&id.metadata, &id.env_id) {
        (Some(m), Some(e)) => writeln!(out, "metadata      {m}: env_spec {e}")?,
        (Some(m), None) => writeln!(out, "metadata      {m} (no env_spec)")?,
        _ => {}
    }
    if let Some(d) = &id.dataset_id {
        writeln!(out, "dataset_id    {d}")?;
    }
    if let Some(e) = &id.eval_env_id {
        writeln!(out, "eval env      {e} (the metadata's eval_env_spec)")?;
    }
    if let Some(v) = &id.version {
        writeln!(
            out,
            "environment   {} {v}, {} steps (from the {})",
            id.task.map_or("?", |t| t.name()),
            id.max_episode_steps.unwrap_or(0),
            id.from
        )?;
    }
    if let Some(a) = &s.antmaze {
        let cells = |c: &[(usize, usize)]| {
            if c.len() > 6 {
                format!("{} cells", c.len())
            } else {
                c.iter()
                    .map(|(i, j)| format!("({i},{j})"))
                    .collect::<Vec<_>>()
                    .join(" ")
            }
        };
        writeln!(
            out,
            "antmaze       {} maze, {}, {} steps (preset {}, from the {}); goals {}, starts {}",
            a.maze,
            a.flavour,
            a.max_episode_steps,
            a.preset.as_deref().unwrap_or("none"),
            id.from,
            cells(&a.goal_cells),
            cells(&a.start_cells)
        )?;
        for row in &a.map {
            writeln!(out, "  {row}")?;
        }
    } else if let Some(p) = &id.preset {
        writeln!(out, "preset        {p} (from the {})", id.from)?;
    }

    let size = std::fs::metadata(super::minari::data_file(path))
        .map(|m| m.len())
        .unwrap_or(0);
    writeln!(out, "file          {p} ({:.1} MB)", size as f64 / 1e6)?;
    if s.format == Format::D4rl {
        let f = h5::open(path)?;
        for line in list_keys(&f, "") {
            writeln!(out, "  {line}")?;
        }
    }
    let task = args.env.or(id.task).or_else(|| guess_task(path));
    match (args.env, task) {
        (Some(t), _) => writeln!(out, "task          {t} (--env): sizes match")?,
        (None, Some(t)) if id.from == "metadata" => {
            writeln!(out, "task          {t} (from the metadata): sizes match")?
        }
        (None, Some(t)) => match check_task(&view, t) {
            Ok(()) => writeln!(
                out,
                "task          {t} (guessed from the path): sizes match"
            )?,
            Err(e) => writeln!(
                out,
                "task          {t} (guessed from the path): warning: {e}"
            )?,
        },
        (None, None) => writeln!(out, "task          unknown (pass --env to check sizes)")?,
    }
    let ret = &view.trajectory_returns;
    writeln!(
        out,
        "view          {} trajectories (split at terminals and at gaps between s' and the next s), {} terminal transitions",
        view.num_trajectories(),
        view.masks.iter().filter(|&&m| m == 0.0).count()
    )?;
    writeln!(out, "trajectory returns {}", stats(MinMeanMax::of(ret), 3))?;
    let (rlo, rhi) = min_max(raw.rewards.iter().map(|&r| r as f64));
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
