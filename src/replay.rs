//! `dac dataset replay FILE`: does `dac`'s simulator reproduce a dataset's
//! transitions? (docs/ALGORITHM.md section 11.)
//!
//! For a file that carries its simulator states (`infos/qpos`,
//! `infos/qvel`: D4RL's files and the ones `dac collect` writes), each
//! sampled row i is put back into the simulator (`set_state(qpos_i,
//! qvel_i)`, antmaze's goal from `infos/goal` when stored), row i's action
//! is stepped, and the outcome is compared with the file:
//!
//! ```text
//! e_obs(i)    = max_k |obs(state_i)_k - observations[i]_k|
//! e_next(i)   = max_k |obs(step)_k - next_observations[i]_k|
//! e_reward(i) = |r(step) - rewards[i]|
//! ```
//!
//! with the next observation taken from `next_observations` when stored,
//! else from row i + 1 inside an episode (rows ending an episode are then
//! not sampled). The simulator's values are rounded to float32 first, as
//! the file stores them. Per environment version (v4 and v5 for the
//! locomotion tasks, the dataset's own flavour for antmaze) it prints the
//! median, 99th percentile and maximum of each error and the fraction of
//! rows whose errors are all within 1e-6 and within 1e-3. States stored as
//! float32 are already rounded, so a faithful simulator shows errors at
//! float32 precision (about 1e-7 of the values, more where contacts amplify
//! them), not zero; another MuJoCo or another version shows far larger ones.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use serde::Serialize;

use crate::data::d4rl::{RawDataset, read_states};
use crate::data::{self, Format};
use crate::env::{Env, make_sim_envs};
use crate::task::{EnvVersion, SimSpec, Task};
use crate::tensor::Rng;

/// Arguments of `dac dataset replay`.
#[derive(Debug, clap::Args)]
pub struct ReplayArgs {
    /// A D4RL-layout HDF5 file with `infos/qpos` and `infos/qvel`.
    pub path: PathBuf,
    /// The task (hopper, walker2d, halfcheetah, antmaze) [default: from the
    /// metadata or the file name].
    #[arg(long)]
    pub env: Option<String>,
    /// Replay in this version only (v4 or v5) [default: both, for the
    /// locomotion tasks].
    #[arg(long)]
    pub env_version: Option<String>,
    /// Rows to sample (uniformly, without replacement; all if fewer).
    #[arg(long, default_value_t = 1000)]
    pub rows: usize,
    /// Seed of the row sample.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Median, 99th percentile and maximum of one error.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ErrorStats {
    /// The median (mean of the middle two for an even count).
    pub median: f64,
    /// The 99th percentile (nearest rank).
    pub p99: f64,
    /// The largest.
    pub max: f64,
}

impl ErrorStats {
    fn of(v: &[f64]) -> ErrorStats {
        let mut s = v.to_vec();
        s.sort_by(f64::total_cmp);
        let n = s.len();
        if n == 0 {
            return ErrorStats {
                median: f64::NAN,
                p99: f64::NAN,
                max: f64::NAN,
            };
        }
        let median = if n % 2 == 1 {
            s[n / 2]
        } else {
            0.5 * (s[n / 2 - 1] + s[n / 2])
        };
        let rank = ((0.99 * n as f64).ceil() as usize).clamp(1, n);
        ErrorStats {
            median,
            p99: s[rank - 1],
            max: s[n - 1],
        }
    }
}

/// The agreement in one environment version.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct VersionReplay {
    /// `hopper v4`, or the maze's description.
    pub env: String,
    /// The error of the observation at the put-back state.
    pub obs_at_state: ErrorStats,
    /// The error of the next observation.
    pub next_obs: ErrorStats,
    /// The error of the reward (`None` for antmaze files without goals).
    pub reward: Option<ErrorStats>,
    /// Rows whose errors are all within 1e-6.
    pub within_1e6: f64,
    /// Rows whose errors are all within 1e-3.
    pub within_1e3: f64,
}

/// `dac dataset replay`'s result.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Replay {
    /// The file.
    pub file: PathBuf,
    /// The task.
    pub task: Task,
    /// Rows compared.
    pub rows: usize,
    /// Whether the states are stored as float32.
    pub f32_states: bool,
    /// One entry per version replayed.
    pub versions: Vec<VersionReplay>,
}

/// Runs `dac dataset replay`, printing the report.
pub fn run(args: &ReplayArgs) -> Result<()> {
    let r = replay(args)?;
    if args.json {
        println!("{}", serde_json::to_string(&r)?);
    } else {
        print!("{}", text(&r));
    }
    Ok(())
}

/// The report as text.
pub fn text(r: &Replay) -> String {
    let mut out = format!(
        "{}: {} rows of {} replayed ({} states)\n",
        r.file.display(),
        r.rows,
        r.task,
        if r.f32_states { "float32" } else { "float64" }
    );
    let e = |s: &ErrorStats| {
        format!(
            "median {:.2e}, p99 {:.2e}, max {:.2e}",
            s.median, s.p99, s.max
        )
    };
    for v in &r.versions {
        out.push_str(&format!("{}\n", v.env));
        out.push_str(&format!("  obs at state  {}\n", e(&v.obs_at_state)));
        out.push_str(&format!("  next obs      {}\n", e(&v.next_obs)));
        match &v.reward {
            Some(s) => out.push_str(&format!("  reward        {}\n", e(s))),
            None => out.push_str("  reward        not compared (the file stores no goals)\n"),
        }
        out.push_str(&format!(
            "  rows within 1e-6: {:.1}%, within 1e-3: {:.1}%\n",
            100.0 * v.within_1e6,
            100.0 * v.within_1e3
        ));
    }
    out
}

/// Replays the file (module docs).
pub fn replay(args: &ReplayArgs) -> Result<Replay> {
    let path = &args.path;
    let p = path.display();
    if data::detect_format(path)? != Format::D4rl {
        bail!(
            "{p}: a Minari dataset stores no simulator states (infos/qpos, infos/qvel): replay \
             needs a D4RL-layout file that has them"
        );
    }
    if args.rows == 0 {
        bail!("--rows must be at least 1");
    }
    let id = data::identify(path)?;
    let task = match (args.env.as_deref(), id.task) {
        (Some(e), t) => {
            let g = Task::parse(e).with_context(|| {
                format!("unknown --env '{e}' (choose hopper, walker2d, halfcheetah or antmaze)")
            })?;
            if let Some(t) = t
                && t != g
                && id.from_metadata
            {
                bail!(
                    "--env {g} contradicts the metadata ({}), which says {t}",
                    id.source
                );
            }
            g
        }
        (None, Some(t)) => t,
        (None, None) => bail!("{p}: the file name does not say the task: pass --env"),
    };
    let raw = data::load(path)?;
    let states = read_states(path, raw.len)?.with_context(|| {
        format!("{p}: no simulator states (infos/qpos and infos/qvel): nothing to replay")
    })?;
    let sims: Vec<SimSpec> = match task {
        Task::Hopper | Task::Walker2d | Task::Halfcheetah => {
            let versions =
                match args.env_version.as_deref() {
                    Some(v) => vec![EnvVersion::parse(v).with_context(|| {
                        format!("unknown --env-version '{v}' (choose v4 or v5)")
                    })?],
                    None => vec![EnvVersion::V4, EnvVersion::V5],
                };
            versions
                .into_iter()
                .map(|version| SimSpec::Locomotion {
                    task,
                    version,
                    max_episode_steps: 1000,
                })
                .collect()
        }
        Task::Antmaze => {
            if args.env_version.is_some() {
                bail!("--env-version is for the locomotion tasks");
            }
            let spec = id
                .recorded
                .clone()
                .with_context(|| format!("{p}: the file name does not say which maze it is"))?;
            vec![spec]
        }
        Task::Pen | Task::Kitchen => bail!(
            "dataset replay covers the locomotion and antmaze tasks; {task} (its target \
             orientation or observation noise is not in the states) is not replayed"
        ),
        Task::Bandit => bail!("the bandit has no simulator states to replay"),
        Task::Custom => bail!("a custom task has no simulator in dac to replay in"),
    };
    let rows = sample_rows(&raw, args.rows, args.seed);
    if rows.is_empty() {
        bail!("{p}: no row has a next observation to compare with");
    }
    let mut versions = Vec::new();
    for sim in &sims {
        let mut env = make_sim_envs(sim, 1, 0)?.pop().expect("one environment");
        if env.qpos().len() != states.nq || env.qvel().len() != states.nv {
            bail!(
                "{p}: infos/qpos has {} and infos/qvel {} columns, {} has {} and {}",
                states.nq,
                states.nv,
                sim.describe(),
                env.qpos().len(),
                env.qvel().len()
            );
        }
        versions.push(replay_in(env.as_mut(), sim, &raw, &states, &rows)?);
    }
    Ok(Replay {
        file: path.clone(),
        task,
        rows: rows.len(),
        f32_states: states.f32_stored,
        versions,
    })
}

/// Row i and its next observation (module docs), for up to `n` rows drawn
/// without replacement in increasing order.
fn sample_rows(raw: &RawDataset, n: usize, seed: u64) -> Vec<(usize, Vec<f32>)> {
    let od = raw.obs_dim;
    let next = |i: usize| -> Option<Vec<f32>> {
        match &raw.next_observations {
            Some(nx) => Some(nx[i * od..(i + 1) * od].to_vec()),
            None if i + 1 < raw.len && !raw.terminals[i] && !raw.timeouts[i] => {
                Some(raw.observations[(i + 1) * od..(i + 2) * od].to_vec())
            }
            None => None,
        }
    };
    let mut candidates: Vec<usize> = (0..raw.len).filter(|&i| next(i).is_some()).collect();
    if candidates.len() > n {
        // A partial Fisher-Yates shuffle, then the chosen rows in order.
        let mut rng = Rng::new(seed ^ 0x4e_91a7);
        for k in 0..n {
            let j = k + rng.below(candidates.len() - k);
            candidates.swap(k, j);
        }
        candidates.truncate(n);
        candidates.sort_unstable();
    }
    candidates
        .into_iter()
        .map(|i| (i, next(i).expect("filtered above")))
        .collect()
}

fn replay_in(
    env: &mut dyn Env,
    sim: &SimSpec,
    raw: &RawDataset,
    states: &data::d4rl::States,
    rows: &[(usize, Vec<f32>)],
) -> Result<VersionReplay> {
    let (od, ad, nq, nv) = (raw.obs_dim, raw.act_dim, states.nq, states.nv);
    if env.obs_dim() != od || env.act_dim() != ad {
        bail!(
            "the file has observations of {od} and actions of {ad}, {} has {} and {}",
            sim.describe(),
            env.obs_dim(),
            env.act_dim()
        );
    }
    let err = |a: &[f64], b: &[f32]| -> f64 {
        a.iter()
            .zip(b)
            .map(|(&x, &y)| ((x as f32) as f64 - y as f64).abs())
            .fold(0.0, f64::max)
    };
    let rewards_known = !matches!(sim, SimSpec::AntMaze(_)) || states.goal.is_some();
    let (mut e_obs, mut e_next, mut e_rew) = (Vec::new(), Vec::new(), Vec::new());
    let (mut ok6, mut ok3) = (0usize, 0usize);
    for (i, next_obs) in rows {
        let i = *i;
        env.reset(0);
        if let (Some(g), SimSpec::AntMaze(_)) = (&states.goal, sim) {
            env.set_goal([g[2 * i], g[2 * i + 1]])?;
        }
        let obs = env.set_state(
            &states.qpos[i * nq..(i + 1) * nq],
            &states.qvel[i * nv..(i + 1) * nv],
        )?;
        let a: Vec<f64> = raw.actions[i * ad..(i + 1) * ad]
            .iter()
            .map(|&x| x as f64)
            .collect();
        let st = env.step(&a)?;
        let eo = err(&obs, &raw.observations[i * od..(i + 1) * od]);
        let en = err(&st.obs, next_obs);
        let er = ((st.reward as f32) as f64 - raw.rewards[i] as f64).abs();
        let worst = if rewards_known {
            eo.max(en).max(er)
        } else {
            eo.max(en)
        };
        ok6 += usize::from(worst <= 1e-6);
        ok3 += usize::from(worst <= 1e-3);
        e_obs.push(eo);
        e_next.push(en);
        e_rew.push(er);
    }
    let n = rows.len() as f64;
    Ok(VersionReplay {
        env: sim.describe(),
        obs_at_state: ErrorStats::of(&e_obs),
        next_obs: ErrorStats::of(&e_next),
        reward: rewards_known.then(|| ErrorStats::of(&e_rew)),
        within_1e6: ok6 as f64 / n,
        within_1e3: ok3 as f64 / n,
    })
}
