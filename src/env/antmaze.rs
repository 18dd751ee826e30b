//! AntMaze: an ant robot walking to a goal in a maze of wall blocks, in
//! the two versions that exist (docs/ALGORITHM.md section 10):
//!
//! - [`Flavour::D4rlV0`] / [`Flavour::D4rlV2`]: D4RL's maze on D4RL's ant
//!   model (timestep 0.02, RK4, motors with ctrlrange +-30), what DAC's
//!   antmaze numbers are on. The start cell is the origin and the row index
//!   grows along y: wall cell (i, j) is a box at `(4j - 4, 4i - 4, 1)` of
//!   half-sizes `(2, 2, 1)`. Actions map to
//!   `ctrl = clip(-30 + (a + 1) / 2 * 60, -30, 30)`. Reset:
//!   `qpos = qpos0 + U(-0.1, 0.1)`, `qvel = 0.1 N(0, 1)`. Goal: the goal
//!   cell's position `4 (j - 1, i - 1)` plus `U(0, 1) + U(0, 0.5)` per
//!   axis, floored at 0; v0 draws it once per environment (from the goal
//!   seed), v2 at every reset. Reward 1 and termination when
//!   `||xy - goal|| <= 0.5`.
//! - [`Flavour::GymV4`]: gymnasium-robotics 1.4.2's `AntMaze_*-v4` on
//!   Gymnasium's ant model (timestep 0.01, ctrlrange +-1, gear 150;
//!   actions are the controls). The maze is centred on the origin with y
//!   mirrored: cell (i, j) has centre `((j + 0.5) 4 - 2 ncols, 2 nrows -
//!   (i + 0.5) 4)`. Reset: goal = a free cell's centre + `U(-1, 1)^2`; the
//!   start cell is redrawn while its centre is within 2 of the goal; start
//!   = its centre + `U(-1, 1)^2`, other coordinates at `qpos0`, `qvel = 0`.
//!   Reward 1 when `||xy - goal|| <= 0.45`; the episode terminates there
//!   only if `continuing` is off; with `continuing` and `reset_target` a
//!   reached goal is redrawn (until it is farther than 0.45) after the
//!   step's reward.
//!
//! - The Diverse_GR mazes ([`Flavour::GymV4DiverseGr`]) are
//!   gymnasium-robotics' `AntMaze_{Medium,Large}_Diverse_GR-v4`: the
//!   continuing gym flavour with goals and starts drawn from the map's
//!   marked cells only.
//!
//! All: 5 MuJoCo steps per environment step, observation `qpos (15) ++
//! qvel (14)` (the gym flavour's `[achieved_goal, observation]`), time
//! limit 700 steps in umaze and 1000 in medium and large, success = the
//! reward condition in the new state.

use std::sync::Arc;

use anyhow::{Result, bail};
use mujoco_rs::prelude::{MjData, MjModel};
use serde::{Deserialize, Serialize};

use super::mujoco::{
    INTEGRATION_STATE, asset_path, load_model_text, put_checked_state, restore_physics, write_state,
};
use super::{Env, EnvSnapshot, Step, Task, check_action};
use crate::tensor::Rng;

/// The three maze layouts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Maze {
    /// 5 x 5, 18 wall blocks.
    Umaze,
    /// 8 x 8, 38 wall blocks (D4RL's "big-maze").
    Medium,
    /// 9 x 12, 62 wall blocks (D4RL's "hardest-maze").
    Large,
}

/// Which AntMaze (module docs). Written in configs as its
/// [`Flavour::name`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(into = "String", try_from = "String")]
pub enum Flavour {
    /// D4RL v0: the goal drawn once per environment.
    D4rlV0,
    /// D4RL v2: a goal per reset.
    D4rlV2,
    /// gymnasium-robotics `AntMaze_*-v4`.
    GymV4 {
        /// Reaching the goal does not end the episode (the default).
        continuing: bool,
        /// With `continuing`: a reached goal is redrawn.
        reset_target: bool,
    },
    /// gymnasium-robotics `AntMaze_{Medium,Large}_Diverse_GR-v4` (what
    /// Minari's medium-diverse and large-diverse data were recorded on):
    /// `GymV4` continuing, with goals and starts drawn only from the
    /// map's marked cells ([`Maze::diverse_gr_cells`]).
    GymV4DiverseGr,
}

/// The D4RL flavour's success radius.
pub const D4RL_GOAL_RADIUS: f64 = 0.5;
/// The gym flavour's success radius.
pub const GYM_GOAL_RADIUS: f64 = 0.45;
/// Cell size of both flavours (`maze_size_scaling`).
pub const CELL: f64 = 4.0;

impl Maze {
    /// Every maze, in size order.
    pub const ALL: [Maze; 3] = [Maze::Umaze, Maze::Medium, Maze::Large];

    /// The map, a row per string: `#` wall, `.` free, `R` D4RL's start,
    /// `G` D4RL's evaluation goal.
    pub fn rows(self) -> &'static [&'static str] {
        match self {
            Maze::Umaze => &["#####", "#R..#", "###.#", "#G..#", "#####"],
            Maze::Medium => &[
                "########", "#R.##..#", "#..#...#", "##...###", "#..#...#", "#.#..#.#", "#...#.G#",
                "########",
            ],
            Maze::Large => &[
                "############",
                "#R...#.....#",
                "#.##.#.#.#.#",
                "#......#...#",
                "#.####.###.#",
                "#..#.#.....#",
                "##.#.#.#.###",
                "#..#...#.G.#",
                "############",
            ],
        }
    }

    /// The name used on the command line (`umaze`, `medium`, `large`).
    pub fn name(self) -> &'static str {
        match self {
            Maze::Umaze => "umaze",
            Maze::Medium => "medium",
            Maze::Large => "large",
        }
    }

    /// Parses a name of [`Maze::name`].
    pub fn parse(s: &str) -> Option<Maze> {
        Maze::ALL.into_iter().find(|m| m.name() == s)
    }

    /// Rows and columns.
    pub fn shape(self) -> (usize, usize) {
        let r = self.rows();
        (r.len(), r[0].len())
    }

    /// Whether cell (i, j) is a wall.
    pub fn is_wall(self, i: usize, j: usize) -> bool {
        self.rows()[i].as_bytes()[j] == b'#'
    }

    /// The wall cells in row-major order (the order the blocks are added).
    pub fn walls(self) -> Vec<(usize, usize)> {
        let (r, c) = self.shape();
        (0..r)
            .flat_map(|i| (0..c).map(move |j| (i, j)))
            .filter(|&(i, j)| self.is_wall(i, j))
            .collect()
    }

    /// The free cells in row-major order.
    pub fn free_cells(self) -> Vec<(usize, usize)> {
        let (r, c) = self.shape();
        (0..r)
            .flat_map(|i| (0..c).map(move |j| (i, j)))
            .filter(|&(i, j)| !self.is_wall(i, j))
            .collect()
    }

    /// D4RL's evaluation goal cell (`G`).
    pub fn goal_cell(self) -> (usize, usize) {
        self.find(b'G')
    }

    /// D4RL's start cell (`R`; (1, 1) in every map).
    pub fn start_cell(self) -> (usize, usize) {
        self.find(b'R')
    }

    fn find(self, ch: u8) -> (usize, usize) {
        for (i, row) in self.rows().iter().enumerate() {
            if let Some(j) = row.bytes().position(|b| b == ch) {
                return (i, j);
            }
        }
        unreachable!("every map has its R and G")
    }

    /// The cells gymnasium-robotics' `*_Diverse_GR` maps mark as both goal
    /// and start cells (row-major), for medium and large; umaze has no such
    /// map.
    pub fn diverse_gr_cells(self) -> Option<&'static [(usize, usize)]> {
        match self {
            Maze::Umaze => None,
            Maze::Medium => Some(&[(1, 1), (2, 6), (5, 1), (6, 5)]),
            Maze::Large => Some(&[
                (1, 1),
                (1, 6),
                (3, 5),
                (3, 10),
                (5, 2),
                (7, 4),
                (7, 6),
                (7, 9),
            ]),
        }
    }

    /// Steps after which an episode is truncated: 700 in umaze, else 1000.
    pub fn max_episode_steps(self) -> usize {
        match self {
            Maze::Umaze => 700,
            Maze::Medium | Maze::Large => 1000,
        }
    }
}

impl std::fmt::Display for Maze {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl Flavour {
    /// The name used on the command line: `d4rl-v0`, `d4rl-v2`, `gym-v4`
    /// (continuing, goal kept) or `gym-v4-episodic` (ends at the goal).
    pub fn name(self) -> &'static str {
        match self {
            Flavour::D4rlV0 => "d4rl-v0",
            Flavour::D4rlV2 => "d4rl-v2",
            Flavour::GymV4 {
                continuing: false, ..
            } => "gym-v4-episodic",
            Flavour::GymV4 {
                reset_target: true, ..
            } => "gym-v4-reset-target",
            Flavour::GymV4 { .. } => "gym-v4",
            Flavour::GymV4DiverseGr => "gym-v4-diverse-gr",
        }
    }

    /// Parses a name of [`Flavour::name`].
    pub fn parse(s: &str) -> Option<Flavour> {
        Some(match s {
            "d4rl-v0" => Flavour::D4rlV0,
            "d4rl-v2" => Flavour::D4rlV2,
            "gym-v4" => Flavour::GymV4 {
                continuing: true,
                reset_target: false,
            },
            "gym-v4-reset-target" => Flavour::GymV4 {
                continuing: true,
                reset_target: true,
            },
            "gym-v4-episodic" => Flavour::GymV4 {
                continuing: false,
                reset_target: false,
            },
            "gym-v4-diverse-gr" => Flavour::GymV4DiverseGr,
            _ => return None,
        })
    }

    /// Every name [`Flavour::parse`] takes.
    pub const NAMES: [&'static str; 6] = [
        "d4rl-v0",
        "d4rl-v2",
        "gym-v4",
        "gym-v4-reset-target",
        "gym-v4-episodic",
        "gym-v4-diverse-gr",
    ];

    /// D4RL's flavours (D4RL's ant model and frame).
    pub fn is_d4rl(self) -> bool {
        matches!(self, Flavour::D4rlV0 | Flavour::D4rlV2)
    }

    /// The success radius.
    pub fn goal_radius(self) -> f64 {
        if self.is_d4rl() {
            D4RL_GOAL_RADIUS
        } else {
            GYM_GOAL_RADIUS
        }
    }

    /// The model file in the assets folder.
    pub fn model_file(self) -> &'static str {
        if self.is_d4rl() {
            "d4rl_ant.xml"
        } else {
            "ant.xml"
        }
    }
}

impl From<Flavour> for String {
    fn from(f: Flavour) -> String {
        f.name().to_string()
    }
}

impl TryFrom<String> for Flavour {
    type Error = String;
    fn try_from(s: String) -> Result<Flavour, String> {
        Flavour::parse(&s).ok_or_else(|| {
            format!(
                "unknown antmaze flavour '{s}' (choose {})",
                Flavour::NAMES.join(", ")
            )
        })
    }
}

impl std::fmt::Display for Flavour {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// What a dataset's name says about it: the DAC preset, the maze and the
/// flavour it was recorded in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct AntMazeDataset {
    /// The preset (`antmaze-umaze`, ..., `antmaze-large-diverse`).
    pub preset: &'static str,
    /// The maze.
    pub maze: Maze,
    /// The flavour: `d4rl-v0` for D4RL's v0 files and names (and names
    /// without a version), `d4rl-v2` for `-v2` names and `_fixed` files,
    /// `gym-v4` for Minari's `antmaze/<name>-v1` folders.
    pub flavour: Flavour,
    /// Where that came from, for messages.
    pub source: &'static str,
}

/// The presets by D4RL layout and goal setting: (maze, multigoal) ->
/// preset. D4RL's umaze file without multigoal is `antmaze-umaze`, with it
/// `-umaze-diverse`; the others are `-play` without and `-diverse` with.
fn preset_of(maze: Maze, diverse: bool) -> &'static str {
    match (maze, diverse) {
        (Maze::Umaze, false) => "antmaze-umaze",
        (Maze::Umaze, true) => "antmaze-umaze-diverse",
        (Maze::Medium, false) => "antmaze-medium-play",
        (Maze::Medium, true) => "antmaze-medium-diverse",
        (Maze::Large, false) => "antmaze-large-play",
        (Maze::Large, true) => "antmaze-large-diverse",
    }
}

/// Recognises an antmaze dataset from its path: D4RL's file basenames
/// (`Ant_maze_u-maze_noisy_multistart_False_multigoal_False_sparse.hdf5`,
/// v2 with `_fixed`), D4RL names (`antmaze-medium-play-v2[.hdf5]`) and
/// Minari folders (`.../antmaze/large-diverse-v1[/data/main_data.hdf5]`).
pub fn identify(path: &std::path::Path) -> Option<AntMazeDataset> {
    let parts: Vec<String> = path
        .components()
        .map(|c| c.as_os_str().to_string_lossy().to_ascii_lowercase())
        .collect();
    let last = parts.last()?.clone();
    let stem = last.strip_suffix(".hdf5").unwrap_or(&last).to_string();
    // D4RL's original basenames.
    if let Some(rest) = stem.strip_prefix("ant_maze_") {
        let maze = if rest.starts_with("u-maze") {
            Maze::Umaze
        } else if rest.starts_with("big-maze") {
            Maze::Medium
        } else if rest.starts_with("hardest-maze") {
            Maze::Large
        } else {
            return None;
        };
        let diverse = rest.contains("multigoal_true");
        let fixed = rest.ends_with("_fixed");
        return Some(AntMazeDataset {
            preset: preset_of(maze, diverse),
            maze,
            flavour: if fixed {
                Flavour::D4rlV2
            } else {
                Flavour::D4rlV0
            },
            source: "D4RL's file name",
        });
    }
    let named = |name: &str| -> Option<(Maze, bool)> {
        let (maze, rest) = match name.split_once('-') {
            Some((m, r)) => (Maze::parse(m)?, r),
            None => (Maze::parse(name)?, ""),
        };
        let diverse = match (maze, rest) {
            (Maze::Umaze, "") => false,
            (_, "diverse") => true,
            (Maze::Medium | Maze::Large, "play") => false,
            _ => return None,
        };
        Some((maze, diverse))
    };
    let split_version = |s: &str| -> (String, Option<String>) {
        match s.rsplit_once("-v") {
            Some((b, v)) if !v.is_empty() && v.bytes().all(|c| c.is_ascii_digit()) => {
                (b.to_string(), Some(v.to_string()))
            }
            _ => (s.to_string(), None),
        }
    };
    // D4RL names.
    if let Some(rest) = stem.strip_prefix("antmaze-") {
        let (base, version) = split_version(rest);
        let (maze, diverse) = named(&base)?;
        return Some(AntMazeDataset {
            preset: preset_of(maze, diverse),
            maze,
            flavour: if version.as_deref() == Some("2") {
                Flavour::D4rlV2
            } else {
                Flavour::D4rlV0
            },
            source: "the D4RL dataset name",
        });
    }
    // Minari: a folder `<name>-v<k>` under `antmaze`, given as the folder
    // or as its data file.
    let i = parts.iter().rposition(|p| p == "antmaze")?;
    let (base, _) = split_version(parts.get(i + 1)?);
    let (maze, diverse) = named(&base)?;
    Some(AntMazeDataset {
        preset: preset_of(maze, diverse),
        maze,
        flavour: if diverse && maze != Maze::Umaze {
            Flavour::GymV4DiverseGr
        } else {
            Flavour::GymV4 {
                continuing: true,
                reset_target: false,
            }
        },
        source: "the Minari dataset folder",
    })
}

/// One AntMaze task: a maze in a flavour.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct AntMazeSpec {
    /// The layout.
    pub maze: Maze,
    /// The version.
    pub flavour: Flavour,
}

impl AntMazeSpec {
    /// The centre of cell (i, j) in the flavour's frame.
    pub fn cell_centre(&self, (i, j): (usize, usize)) -> [f64; 2] {
        let (rows, cols) = self.maze.shape();
        if self.flavour.is_d4rl() {
            let (si, sj) = self.maze.start_cell();
            [
                j as f64 * CELL - sj as f64 * CELL,
                i as f64 * CELL - si as f64 * CELL,
            ]
        } else {
            [
                (j as f64 + 0.5) * CELL - cols as f64 / 2.0 * CELL,
                rows as f64 / 2.0 * CELL - (i as f64 + 0.5) * CELL,
            ]
        }
    }

    /// The MJCF text of the task: the flavour's ant model with a box per
    /// wall cell (row-major) appended to the worldbody, and for the gym
    /// flavour the `target` site.
    pub fn mjcf(&self) -> Result<String> {
        let path = asset_path(self.flavour.model_file())?;
        let text = std::fs::read_to_string(&path)
            .map_err(|e| anyhow::anyhow!("reading {}: {e}", path.display()))?;
        let Some(at) = text.rfind("</worldbody>") else {
            bail!("{}: no </worldbody> to add the maze to", path.display());
        };
        let h = 0.5 / 2.0 * CELL;
        let half = 0.5 * CELL;
        let mut maze = String::new();
        for (i, j) in self.maze.walls() {
            let [x, y] = self.cell_centre((i, j));
            maze.push_str(&format!(
                "    <geom name=\"block_{i}_{j}\" pos=\"{x:?} {y:?} {h:?}\" size=\"{half:?} {half:?} {h:?}\" \
                 type=\"box\" contype=\"1\" conaffinity=\"1\" rgba=\"0.7 0.5 0.3 1.0\"/>\n"
            ));
        }
        if !self.flavour.is_d4rl() {
            maze.push_str(&format!(
                "    <site name=\"target\" pos=\"0 0 {h:?}\" size=\"{:?}\" rgba=\"1 0 0 0.7\" type=\"sphere\"/>\n",
                0.2 * CELL
            ));
        }
        Ok(format!("{}{maze}{}", &text[..at], &text[at..]))
    }

    /// Draws a goal (module docs) from `rng`.
    pub fn draw_goal(&self, rng: &mut Rng) -> [f64; 2] {
        if self.flavour.is_d4rl() {
            let [cx, cy] = self.cell_centre(self.maze.goal_cell());
            // Per axis, in D4RL's order: the cell noise on x and y, then
            // the second noise on x and y.
            let (nx, ny) = (rng.uniform(0.0, CELL * 0.25), rng.uniform(0.0, CELL * 0.25));
            let (mx, my) = (
                rng.uniform(0.0, 0.5) * 0.25 * CELL,
                rng.uniform(0.0, 0.5) * 0.25 * CELL,
            );
            [(cx + nx + mx).max(0.0), (cy + ny + my).max(0.0)]
        } else {
            let cells = self.gym_cells();
            let c = self.cell_centre(cells[rng.below(cells.len())]);
            self.gym_noise(c, rng)
        }
    }

    /// The gym flavours' goal and start cells: every free cell, or the
    /// `Diverse_GR` map's marked ones.
    pub fn gym_cells(&self) -> Vec<(usize, usize)> {
        match (self.flavour, self.maze.diverse_gr_cells()) {
            (Flavour::GymV4DiverseGr, Some(c)) => c.to_vec(),
            _ => self.maze.free_cells(),
        }
    }

    /// The gym flavour's position noise: `U(-1, 1)` per axis.
    fn gym_noise(&self, [x, y]: [f64; 2], rng: &mut Rng) -> [f64; 2] {
        let r = 0.25 * CELL;
        let nx = rng.uniform(-r, r);
        let ny = rng.uniform(-r, r);
        [x + nx, y + ny]
    }

    /// The gym flavour's start position for `goal`: a free cell's centre
    /// redrawn while within 2 of the goal, plus noise.
    fn gym_start(&self, goal: [f64; 2], rng: &mut Rng) -> [f64; 2] {
        let cells = self.gym_cells();
        let mut c = goal;
        while dist(c, goal) <= 0.5 * CELL {
            c = self.cell_centre(cells[rng.below(cells.len())]);
        }
        self.gym_noise(c, rng)
    }
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// An AntMaze environment (module docs).
#[derive(Debug)]
pub struct AntMaze {
    spec: AntMazeSpec,
    data: MjData<Arc<MjModel>>,
    init_qpos: Vec<f64>,
    goal: [f64; 2],
    rng: Rng,
    steps: usize,
    running: bool,
}

impl AntMaze {
    /// `n` environments of `spec` sharing one compiled model. The v0 goal
    /// is drawn from `goal_seed` (the same in all `n`); the other
    /// flavours draw theirs at every reset.
    pub fn many(spec: AntMazeSpec, goal_seed: u64, n: usize) -> Result<Vec<AntMaze>> {
        let what = format!("antmaze {} ({})", spec.maze, spec.flavour);
        if spec.flavour == Flavour::GymV4DiverseGr && spec.maze.diverse_gr_cells().is_none() {
            bail!("{what}: gymnasium-robotics has no Diverse_GR umaze (use gym-v4)");
        }
        let text = spec.mjcf()?;
        let model = Arc::new(load_model_text(&text, &what)?);
        let (nq, nv, nu) = {
            let m = model.ffi();
            (m.nq as usize, m.nv as usize, m.nu as usize)
        };
        if nq != 15 || nv != 14 || nu != 8 {
            bail!(
                "{what}: the model has nq {nq}, nv {nv}, nu {nu}, not the ant's 15, 14, 8: \
                 is {} the right ant model?",
                spec.flavour.model_file()
            );
        }
        let goal = spec.draw_goal(&mut Rng::new(goal_seed));
        (0..n)
            .map(|_| {
                let data = MjData::try_new(model.clone())
                    .map_err(|e| anyhow::anyhow!("{what}: cannot allocate MuJoCo data: {e}"))?;
                let init_qpos = data.qpos().to_vec();
                Ok(AntMaze {
                    spec,
                    data,
                    init_qpos,
                    goal,
                    rng: Rng::new(0),
                    steps: 0,
                    running: false,
                })
            })
            .collect()
    }

    /// The task.
    pub fn spec(&self) -> AntMazeSpec {
        self.spec
    }

    /// The current goal.
    pub fn goal(&self) -> [f64; 2] {
        self.goal
    }

    /// Sets the goal (as the parity tests and the gym flavour's options do).
    pub fn set_goal(&mut self, goal: [f64; 2]) {
        self.goal = goal;
    }

    /// `qpos0` of the model.
    pub fn init_qpos(&self) -> &[f64] {
        &self.init_qpos
    }

    /// The compiled model (for structure checks).
    pub fn model(&self) -> &MjModel {
        self.data.model()
    }

    /// The torso's (x, y).
    pub fn xy(&self) -> [f64; 2] {
        let q = self.data.qpos();
        [q[0], q[1]]
    }

    /// Whether the torso is within the success radius of the goal.
    pub fn at_goal(&self) -> bool {
        dist(self.xy(), self.goal) <= self.spec.flavour.goal_radius()
    }
}

impl Env for AntMaze {
    fn task(&self) -> Task {
        Task::Antmaze
    }
    fn obs_dim(&self) -> usize {
        29
    }
    fn act_dim(&self) -> usize {
        8
    }
    fn max_episode_steps(&self) -> usize {
        self.spec.maze.max_episode_steps()
    }
    fn elapsed_steps(&self) -> usize {
        self.steps
    }

    fn reset(&mut self, seed: u64) -> Vec<f64> {
        self.rng = Rng::new(seed);
        self.data.reset();
        let nv = self.data.qvel().len();
        let (qpos, qvel) = match self.spec.flavour {
            Flavour::D4rlV0 | Flavour::D4rlV2 => {
                if self.spec.flavour == Flavour::D4rlV2 {
                    self.goal = self.spec.draw_goal(&mut self.rng);
                }
                let qpos: Vec<f64> = self
                    .init_qpos
                    .iter()
                    .map(|&q| q + self.rng.uniform(-0.1, 0.1))
                    .collect();
                let qvel: Vec<f64> = (0..nv).map(|_| 0.1 * self.rng.normal()).collect();
                (qpos, qvel)
            }
            Flavour::GymV4 { .. } | Flavour::GymV4DiverseGr => {
                self.goal = self.spec.draw_goal(&mut self.rng);
                let start = self.spec.gym_start(self.goal, &mut self.rng);
                let mut qpos = self.init_qpos.clone();
                qpos[0] = start[0];
                qpos[1] = start[1];
                (qpos, vec![0.0; nv])
            }
        };
        self.steps = 0;
        self.running = true;
        write_state(&mut self.data, &qpos, &qvel);
        self.observation()
    }

    fn step(&mut self, action: &[f64]) -> Result<Step> {
        check_action(Task::Antmaze, action, 8)?;
        if !self.running {
            bail!("antmaze: step without a running episode (call reset first)");
        }
        let d4rl = self.spec.flavour.is_d4rl();
        {
            let ctrl = self.data.ctrl_mut();
            for (c, &a) in ctrl.iter_mut().zip(action) {
                *c = if d4rl {
                    (-30.0 + (a + 1.0) / 2.0 * 60.0).clamp(-30.0, 30.0)
                } else {
                    a
                };
            }
        }
        for _ in 0..5 {
            self.data.step();
        }
        self.steps += 1;
        let success = self.at_goal();
        let reward = if success { 1.0 } else { 0.0 };
        let terminated = match self.spec.flavour {
            Flavour::D4rlV0 | Flavour::D4rlV2 => success,
            Flavour::GymV4 { continuing, .. } => !continuing && success,
            Flavour::GymV4DiverseGr => false,
        };
        let truncated = self.steps >= self.max_episode_steps();
        let obs = self.observation();
        if let Flavour::GymV4 {
            continuing: true,
            reset_target: true,
        } = self.spec.flavour
            && success
        {
            let xy = self.xy();
            while dist(xy, self.goal) <= GYM_GOAL_RADIUS {
                self.goal = self.spec.draw_goal(&mut self.rng);
            }
        }
        self.running = !(terminated || truncated);
        Ok(Step {
            obs,
            reward,
            terminated,
            truncated,
            success,
        })
    }

    fn observation(&self) -> Vec<f64> {
        let mut obs = Vec::with_capacity(29);
        obs.extend_from_slice(self.data.qpos());
        obs.extend_from_slice(self.data.qvel());
        obs
    }

    fn qpos(&self) -> &[f64] {
        self.data.qpos()
    }
    fn qvel(&self) -> &[f64] {
        self.data.qvel()
    }

    fn set_state(&mut self, qpos: &[f64], qvel: &[f64]) -> Result<Vec<f64>> {
        put_checked_state(&mut self.data, Task::Antmaze, qpos, qvel)?;
        Ok(self.observation())
    }

    fn snapshot(&self) -> EnvSnapshot {
        EnvSnapshot {
            physics: self.data.state(INTEGRATION_STATE).into_vec(),
            steps: self.steps,
            running: self.running,
            rng: self.rng.clone(),
            extra: self.goal.to_vec(),
        }
    }

    fn restore(&mut self, snap: &EnvSnapshot) -> Result<()> {
        if snap.extra.len() != 2 || snap.extra.iter().any(|x| !x.is_finite()) {
            bail!(
                "antmaze: the snapshot's goal has {} values, expected 2 finite ones",
                snap.extra.len()
            );
        }
        restore_physics(&mut self.data, Task::Antmaze, &snap.physics)?;
        self.steps = snap.steps;
        self.running = snap.running;
        self.rng = snap.rng.clone();
        self.goal = [snap.extra[0], snap.extra[1]];
        Ok(())
    }
}
