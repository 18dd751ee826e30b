//! The pen or kitchen environment of a run (docs/ALGORITHM.md section 12):
//! the dataset's (its Minari metadata, else its name: D4RL's names are
//! D4RL's rules, Minari's `D4RL/pen/` and `D4RL/kitchen/` folders
//! gymnasium-robotics'), with `--flavour` choosing the rules where neither
//! says, and contradicting the metadata as an error.

use std::path::Path;

use anyhow::{Result, bail};

use crate::task::manipulation::{KITCHEN_COMPLETE_TASKS, KitchenSpec, ManipFlavour, PenSpec};
use crate::task::{DatasetIdentity, SimSpec, Task};

/// Parses `--flavour`.
pub fn parse_flavour(f: &str) -> Result<ManipFlavour> {
    ManipFlavour::parse(f)
        .ok_or_else(|| anyhow::anyhow!("unknown --flavour '{f}' (choose d4rl or gym-v1)"))
}

/// The pen or kitchen spec of a new run of task `env` (none for the other
/// tasks, which refuse `--flavour`).
pub fn resolve_manip(
    id: &DatasetIdentity,
    env: Task,
    flavour: Option<&str>,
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
    Ok(match (env, &id.eval) {
        (Task::Pen, Some(SimSpec::Pen(p))) if p.flavour == flavour => (Some(*p), None),
        (Task::Pen, _) => (Some(PenSpec::new(flavour)), None),
        (Task::Kitchen, Some(SimSpec::Kitchen(k))) if k.flavour == flavour => {
            (None, Some(k.clone()))
        }
        (Task::Kitchen, Some(SimSpec::Kitchen(k))) => {
            (None, Some(KitchenSpec::new(flavour, &k.tasks)))
        }
        (Task::Kitchen, _) => (
            None,
            Some(KitchenSpec::new(flavour, &KITCHEN_COMPLETE_TASKS)),
        ),
        _ => unreachable!("pen or kitchen"),
    })
}

/// Checks the data's observation size against the run's environment (the
/// kitchen's two flavours differ: 60 against 81 or 83).
pub fn check_obs_dim(sim: &SimSpec, obs_dim: usize, dataset: &Path) -> Result<()> {
    let want = sim.obs_dim();
    if obs_dim != want {
        let hint = match sim {
            SimSpec::Kitchen(k) if k.flavour == ManipFlavour::GymV1 && obs_dim == 60 => {
                " (a D4RL-layout kitchen file: --flavour d4rl)"
            }
            SimSpec::Kitchen(k) if k.flavour == ManipFlavour::D4rl && obs_dim != 60 => {
                " (Minari's flattened kitchen observations: --flavour gym-v1)"
            }
            _ => "",
        };
        bail!(
            "{}: the dataset's observations have {obs_dim} entries, the run's environment ({}) \
             gives {want}{hint}",
            dataset.display(),
            sim.describe()
        );
    }
    Ok(())
}
