//! The environment of a new run beyond its task (docs/ALGORITHM.md
//! section 11): antmaze's maze and flavour, a locomotion task's Gymnasium
//! version and time limit, the pen's or kitchen's flavour (section 12).
//! Each is the dataset's (its Minari metadata, else its name: D4RL's names
//! are D4RL's rules, Minari's folders gymnasium-robotics'), with the
//! command line's `--maze`, `--antmaze-flavour`, `--env-version` and
//! `--flavour` filling what neither says; one that contradicts the
//! metadata is an error naming both.

use std::path::Path;

use anyhow::{Context, Result, bail};

use crate::task::manipulation::{KITCHEN_COMPLETE_TASKS, KitchenSpec, ManipFlavour, PenSpec};
use crate::task::names::{identify_manipulation, preset_key};
use crate::task::{AntMazeSpec, DatasetIdentity, EnvVersion, Flavour, Maze, SimSpec, Task};

/// Parses `--flavour`.
pub fn parse_flavour(f: &str) -> Result<ManipFlavour> {
    ManipFlavour::parse(f)
        .ok_or_else(|| anyhow::anyhow!("unknown --flavour '{f}' (choose d4rl or gym-v1)"))
}

/// The pen or kitchen spec of a new run of task `env` (none for the other
/// tasks, which refuse `--flavour`). The kitchen's tasks are the
/// metadata's, else those the file's name says (`kitchen-mixed-v0`), else
/// those of `--preset` (`kitchen-mixed`), else the complete/partial ones.
pub fn resolve_manip(
    dataset: &Path,
    id: &DatasetIdentity,
    env: Task,
    flavour: Option<&str>,
    preset: Option<&str>,
) -> Result<(Option<PenSpec>, Option<KitchenSpec>)> {
    let given = flavour.map(parse_flavour).transpose()?;
    if !matches!(env, Task::Pen | Task::Kitchen) {
        if given.is_some() {
            bail!("--flavour is for --env pen and kitchen (antmaze: --antmaze-flavour)");
        }
        return Ok((None, None));
    }
    let named = match &id.eval {
        Some(SimSpec::Pen(p)) => Some(p.flavour),
        Some(SimSpec::Kitchen(k)) => Some(k.flavour),
        _ => None,
    };
    if let (Some(g), Some(n), true) = (given, named, id.from_metadata)
        && g != n
    {
        bail!(
            "--flavour {g} contradicts the metadata ({}): its environment{} is {n}",
            id.source,
            id.eval_env_id
                .as_ref()
                .or(id.env_id.as_ref())
                .map_or(String::new(), |i| format!(" {i}"))
        );
    }
    let flavour = given.or(named).unwrap_or_default();
    if env == Task::Pen {
        return Ok(match &id.eval {
            Some(SimSpec::Pen(p)) if p.flavour == flavour => (Some(*p), None),
            _ => (Some(PenSpec::new(flavour)), None),
        });
    }
    if let Some(SimSpec::Kitchen(k)) = &id.eval
        && id.from_metadata
    {
        return Ok((None, Some(k.clone())));
    }
    let tasks = identify_manipulation(dataset)
        .and_then(|m| m.kitchen_tasks)
        .or_else(|| {
            preset
                .and_then(preset_key)
                .and_then(|k| k.strip_prefix("kitchen-"))
                .and_then(KitchenSpec::tasks_of)
        })
        .unwrap_or(&KITCHEN_COMPLETE_TASKS);
    Ok((None, Some(KitchenSpec::new(flavour, tasks))))
}

/// Checks the data's observation size against the run's environment
/// ([`SimSpec::check_obs_dim`]), naming the dataset.
pub fn check_obs_dim(sim: &SimSpec, obs_dim: usize, dataset: &Path) -> Result<()> {
    sim.check_obs_dim(obs_dim)
        .map_err(|e| anyhow::anyhow!("{}: {e}", dataset.display()))
}

/// The maze and flavour of an antmaze run. With metadata, the metadata's
/// evaluation environment, and `--maze` / `--antmaze-flavour` must agree
/// with it. Otherwise `--maze` and `--antmaze-flavour` if given (the maze
/// checked against what the file's name says), else what the name says,
/// the flavour defaulting to d4rl-v0.
pub fn resolve_antmaze(
    dataset: &Path,
    id: &DatasetIdentity,
    maze: Option<&str>,
    flavour: Option<&str>,
) -> Result<AntMazeSpec> {
    let given = maze
        .map(|m| {
            Maze::parse(m)
                .with_context(|| format!("unknown --maze '{m}' (choose umaze, medium or large)"))
        })
        .transpose()?;
    let given_flavour = flavour
        .map(|f| {
            Flavour::parse(f).with_context(|| {
                format!(
                    "unknown --antmaze-flavour '{f}' (choose {})",
                    Flavour::NAMES.join(", ")
                )
            })
        })
        .transpose()?;
    let named = id.antmaze();
    if id.from_metadata {
        let Some(spec) = named else {
            bail!(
                "{}: the metadata ({}) names no AntMaze environment",
                dataset.display(),
                id.source
            );
        };
        let env_id = id.eval_env_id.as_ref().or(id.env_id.as_ref());
        let env_id = env_id.map_or(String::new(), |i| format!(" {i}"));
        if let Some(g) = given
            && g != spec.maze
        {
            bail!(
                "--maze {g} contradicts the metadata ({}): its environment{env_id} is the {} maze",
                id.source,
                spec.maze
            );
        }
        if let Some(f) = given_flavour
            && f != spec.flavour
        {
            bail!(
                "--antmaze-flavour {f} contradicts the metadata ({}): its environment{env_id} is {}",
                id.source,
                spec.flavour
            );
        }
        return Ok(spec.clone());
    }
    let maze = match (given, named) {
        (Some(g), Some(n)) if g != n.maze => bail!(
            "--maze {g} does not fit {}: {} says {} ({})",
            dataset.display(),
            id.source,
            n.maze,
            id.preset.unwrap_or("no preset")
        ),
        (Some(g), _) => g,
        (None, Some(n)) => n.maze,
        (None, None) => bail!(
            "{}: the file name does not say which maze it is: pass --maze umaze|medium|large",
            dataset.display()
        ),
    };
    let flavour = given_flavour.unwrap_or(named.map_or(Flavour::D4rlV0, |n| n.flavour));
    let spec = AntMazeSpec::new(maze, flavour);
    if flavour == Flavour::GymV4DiverseGr && maze.diverse_gr_cells().is_none() {
        bail!("gymnasium-robotics has no Diverse_GR umaze: use --antmaze-flavour gym-v4");
    }
    Ok(spec)
}

/// The maze and flavour of a new antmaze run ([`resolve_antmaze`]), with
/// `--preset` checked against the maze; for the other tasks, none (and
/// `--maze` / `--antmaze-flavour` refused).
pub(crate) fn resolve_antmaze_run(
    dataset: &Path,
    id: &DatasetIdentity,
    env: Task,
    maze: Option<&str>,
    flavour: Option<&str>,
    preset: Option<&str>,
) -> Result<Option<AntMazeSpec>> {
    if env != Task::Antmaze {
        if maze.is_some() || flavour.is_some() {
            bail!("--maze and --antmaze-flavour are for --env antmaze");
        }
        return Ok(None);
    }
    let spec = resolve_antmaze(dataset, id, maze, flavour)?;
    if let Some(p) = preset.and_then(preset_key)
        && p.starts_with("antmaze-")
        && !p.starts_with(&format!("antmaze-{}", spec.maze))
    {
        bail!("--preset {p} is for another maze than {}", spec.maze);
    }
    Ok(Some(spec))
}

/// Gymnasium's version and a time limit other than 1000 steps of a
/// locomotion run: `--env-version` (checked against the metadata), else the
/// metadata's or the folder's, else v4. None for antmaze.
pub(crate) fn resolve_version(
    id: &DatasetIdentity,
    antmaze: bool,
    env_version: Option<&str>,
) -> Result<(Option<EnvVersion>, Option<usize>)> {
    if antmaze {
        if env_version.is_some() {
            bail!("--env-version is for the locomotion tasks (hopper, walker2d, halfcheetah)");
        }
        return Ok((None, None));
    }
    let named = id.version();
    let given = env_version
        .map(|v| {
            EnvVersion::parse(v)
                .with_context(|| format!("unknown --env-version '{v}' (choose v4 or v5)"))
        })
        .transpose()?;
    if let (Some(g), Some(n), true) = (given, named, id.from_metadata)
        && g != n
    {
        bail!(
            "--env-version {g} contradicts the metadata ({}): its environment {} is {n}",
            id.source,
            id.eval_env_id
                .as_ref()
                .or(id.env_id.as_ref())
                .map_or("", |s| s.as_str())
        );
    }
    let limit = match &id.eval {
        Some(SimSpec::Locomotion {
            max_episode_steps, ..
        }) if *max_episode_steps != 1000 => Some(*max_episode_steps),
        _ => None,
    };
    Ok((Some(given.or(named).unwrap_or_default()), limit))
}
