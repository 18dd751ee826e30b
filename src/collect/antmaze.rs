//! `dac collect --env antmaze-MAZE`: the scripted navigator
//! ([`crate::env::navigator`]) recorded as a small D4RL-layout antmaze file
//! (docs/ALGORITHM.md section 10).
//!
//! Episodes in the `d4rl-v0` maze whose goal is drawn from the seed; half
//! start at D4RL's start (the environment's reset), half at a uniformly
//! drawn free cell ("multistart"); the navigator heads for the goal in half
//! the episodes and otherwise for a random free cell (a new one each time
//! it gets there). Actions get `N(0, 0.1^2)` noise and are clipped to
//! [-1, 1]. Rewards are those of the goal (1 within 0.5 of it), a goal step
//! is terminal, and an episode is cut at the maze's time limit (a timeout)
//! or when the file is full.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

use crate::atomic::write_atomic_with;
use crate::data::d4rl::{self, MetaValue};
use crate::env::Env;
use crate::env::antmaze::AntMaze;
use crate::env::navigator::Navigator;
use crate::sac::replay::Replay;
use crate::task::{AntMazeSpec, Flavour, Maze};
use crate::tensor::Rng;

/// Std of the action noise.
const ACTION_NOISE: f64 = 0.1;

/// What a collection made.
#[derive(Clone, Debug, PartialEq)]
pub struct AntMazeCollection {
    /// The file written.
    pub file: PathBuf,
    /// Rows.
    pub rows: usize,
    /// Episodes (the last may be cut by the row budget).
    pub episodes: usize,
    /// Episodes that reached the goal.
    pub successes: usize,
    /// The goal the rewards are relabelled to.
    pub goal: [f64; 2],
}

/// The collected file's name for `maze`: a D4RL name (`play` for the
/// multistart, single-goal data of the larger mazes), so `dac train`
/// finds the preset and the `d4rl-v0` flavour from it.
pub fn collection_name(maze: Maze) -> &'static str {
    match maze {
        Maze::Umaze => "antmaze-umaze-v0.hdf5",
        Maze::Medium => "antmaze-medium-play-v0.hdf5",
        Maze::Large => "antmaze-large-play-v0.hdf5",
    }
}

/// `dac collect --env antmaze-MAZE`: `rows` steps of the navigator (module
/// docs) written to `out/<collection_name>`, atomically.
pub fn collect_antmaze(
    maze: Maze,
    rows: usize,
    seed: u64,
    out: &Path,
) -> Result<AntMazeCollection> {
    if rows == 0 {
        bail!("--rows must be at least 1");
    }
    let spec = AntMazeSpec::new(maze, Flavour::D4rlV0);
    let mut env = AntMaze::many(spec.clone(), seed, 1)?.remove(0);
    let goal = env.goal();
    let mut nav = Navigator::new(&env)?;
    let mut rng = Rng::new(seed ^ 0xa17_3a2e);
    let cells = maze.free_cells();
    let mut rec = Replay::new(29, 8, env.qpos().len(), env.qvel().len());
    let (mut episodes, mut successes) = (0usize, 0usize);
    while rec.len < rows {
        let mut obs = env.reset(rng.next_u64());
        if rng.uniform(0.0, 1.0) < 0.5 {
            let c = spec.cell_centre(cells[rng.below(cells.len())]);
            let mut q = env.qpos().to_vec();
            q[0] = c[0] + rng.uniform(-1.0, 1.0);
            q[1] = c[1] + rng.uniform(-1.0, 1.0);
            let v = env.qvel().to_vec();
            obs = env.set_state(&q, &v)?;
        }
        let to_goal = rng.uniform(0.0, 1.0) < 0.5;
        let mut target = goal;
        if !to_goal {
            target = spec.cell_centre(cells[rng.below(cells.len())]);
        }
        episodes += 1;
        while rec.len < rows {
            if !to_goal {
                let xy = env.xy();
                if ((xy[0] - target[0]).powi(2) + (xy[1] - target[1]).powi(2)).sqrt() < 1.0 {
                    target = spec.cell_centre(cells[rng.below(cells.len())]);
                }
            }
            let mut a = nav.act(env.qpos(), env.qvel(), target);
            for x in &mut a {
                *x = (*x + ACTION_NOISE * rng.normal()).clamp(-1.0, 1.0);
            }
            let st = super::step_recorded(&mut env, &mut rec, &obs, &a)?;
            successes += st.terminated as usize;
            if st.done() {
                break;
            }
            obs = st.obs;
        }
    }
    // The row budget's cut: the last row a timeout unless terminal.
    let (raw, mut extras) = rec.to_d4rl(rec.len);
    extras.metadata = vec![
        (
            "algorithm".into(),
            MetaValue::Str("dac scripted navigator (trot gait, BFS waypoints)".into()),
        ),
        ("maze".into(), MetaValue::Str(maze.name().into())),
        ("flavour".into(), MetaValue::Str(spec.flavour.name().into())),
        (
            "goal".into(),
            MetaValue::F32s(vec![goal[0] as f32, goal[1] as f32]),
        ),
        ("seed".into(), MetaValue::I64(seed as i64)),
    ];
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let file = out.join(collection_name(maze));
    write_atomic_with(&file, |tmp| d4rl::write(tmp, &raw, &extras))?;
    Ok(AntMazeCollection {
        file,
        rows: raw.len,
        episodes,
        successes,
        goal,
    })
}

/// Parses `antmaze-MAZE` of `dac collect --env`.
pub fn parse_collect_maze(env: &str) -> Option<Maze> {
    env.strip_prefix("antmaze-").and_then(Maze::parse)
}
