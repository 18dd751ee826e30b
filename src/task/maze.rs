//! AntMaze as a task description, without the simulator: the three
//! built-in layouts ([`Maze`]), any map ([`MazeMap`], as Minari datasets
//! carry them in `maze_map`), the flavours ([`Flavour`]) and one whole task
//! ([`AntMazeSpec`]: layout, map, flavour, time limit, reward), with the
//! geometry and the random draws of goals and starts (docs/ALGORITHM.md
//! section 10). The simulator that runs a spec is [`crate::env::AntMaze`].
//!
//! Cells of a map: `#` wall, `.` free, and gymnasium-robotics' marks `R`
//! (reset: a start cell), `G` (goal cell) and `C` (combined: both). The
//! gym flavours draw goals and starts as gymnasium-robotics 1.4.2 does:
//! with no mark at all, every free cell is both; with goal marks but no
//! reset or combined mark, starts come from the free cells; with reset
//! marks but no goal or combined mark, goals come from the free cells;
//! then the combined cells are added to both lists (goal, reset, free and
//! combined cells each in row-major order). D4RL's flavours read `R` as
//! their start cell (the frame's origin) and `G` as their goal cell.

use serde::{Deserialize, Serialize};

use super::map::{Cell, MazeMap};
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

/// The gym flavour's reward.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RewardType {
    /// 1 within the goal radius, else 0 (every dataset's).
    #[default]
    Sparse,
    /// `exp(-distance)`.
    Dense,
}

/// One AntMaze task: a layout in a flavour, with its map, time limit and
/// reward. In `config.toml` (`[run.antmaze]`) as `maze` and `flavour`,
/// plus `map`, `max_episode_steps` and `reward` only where they are not the
/// layout's and flavour's defaults.
#[derive(Clone, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(into = "SpecRepr", try_from = "SpecRepr")]
pub struct AntMazeSpec {
    /// The layout (for a map read from a dataset: the environment id's).
    pub maze: Maze,
    /// The version.
    pub flavour: Flavour,
    /// The map: the layout's default for the flavour unless a dataset's
    /// metadata gives another one (gym flavours only).
    pub map: MazeMap,
    /// Steps after which an episode is truncated.
    pub max_episode_steps: usize,
    /// Sparse or dense reward (gym flavours only).
    pub reward: RewardType,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SpecRepr {
    maze: Maze,
    flavour: Flavour,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    map: Option<MazeMap>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    max_episode_steps: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    reward: Option<RewardType>,
}

impl From<AntMazeSpec> for SpecRepr {
    fn from(s: AntMazeSpec) -> SpecRepr {
        let d = AntMazeSpec::new(s.maze, s.flavour);
        SpecRepr {
            maze: s.maze,
            flavour: s.flavour,
            map: (s.map != d.map).then_some(s.map),
            max_episode_steps: (s.max_episode_steps != d.max_episode_steps)
                .then_some(s.max_episode_steps),
            reward: (s.reward != d.reward).then_some(s.reward),
        }
    }
}

impl TryFrom<SpecRepr> for AntMazeSpec {
    type Error = String;
    fn try_from(r: SpecRepr) -> Result<AntMazeSpec, String> {
        let mut s = AntMazeSpec::new(r.maze, r.flavour);
        if let Some(m) = r.map {
            s = s.with_map(m)?;
        }
        if let Some(t) = r.max_episode_steps {
            s = s.with_max_episode_steps(t)?;
        }
        if let Some(rt) = r.reward {
            s = s.with_reward(rt)?;
        }
        Ok(s)
    }
}

impl AntMazeSpec {
    /// The layout in the flavour with its defaults: the layout's map (the
    /// `Diverse_GR` one for [`Flavour::GymV4DiverseGr`]), its time limit
    /// (700 in umaze, else 1000) and the sparse reward.
    pub fn new(maze: Maze, flavour: Flavour) -> AntMazeSpec {
        let map = if flavour.is_d4rl() {
            maze.d4rl_map()
        } else {
            maze.gym_map(flavour == Flavour::GymV4DiverseGr)
        };
        AntMazeSpec {
            maze,
            flavour,
            map,
            max_episode_steps: maze.max_episode_steps(),
            reward: RewardType::Sparse,
        }
    }

    /// The same task on another map (gym flavours only; D4RL's frame is
    /// tied to its built-in maps).
    pub fn with_map(mut self, map: MazeMap) -> Result<AntMazeSpec, String> {
        if self.flavour.is_d4rl() && map != self.maze.d4rl_map() {
            return Err(format!(
                "the {} flavour runs only D4RL's built-in maps (a map of its own needs a gym flavour)",
                self.flavour
            ));
        }
        let (goals, resets) = map.gym_goal_and_reset_cells();
        if !self.flavour.is_d4rl() {
            if goals.is_empty() || resets.is_empty() {
                return Err("the maze map has no goal or no start cell".into());
            }
            let (rows, cols) = map.shape();
            if let Some((i, j)) =
                (0..rows)
                    .flat_map(|i| (0..cols).map(move |j| (i, j)))
                    .find(|&(i, j)| {
                        (i == 0 || j == 0 || i + 1 == rows || j + 1 == cols) && !map.is_wall(i, j)
                    })
            {
                return Err(format!(
                    "the maze map's border is open at row {i}, column {j} (the ant could walk \
                     out of the maze): the outer rows and columns must be walls"
                ));
            }
            // The start is redrawn while it is the goal's cell: a goal
            // cell with no other start cell starts every episode at its
            // goal (gymnasium-robotics draws for ever).
            if let Some(&(i, j)) = goals.iter().find(|g| resets.iter().all(|r| r == *g)) {
                return Err(format!(
                    "the maze map's goal cell ({i},{j}) is its only start cell: an episode \
                     drawing that goal would start on it (a map needs a start cell apart from \
                     every goal)"
                ));
            }
        }
        self.map = map;
        Ok(self)
    }

    /// The same task with another time limit (at least 1).
    pub fn with_max_episode_steps(mut self, steps: usize) -> Result<AntMazeSpec, String> {
        if steps == 0 {
            return Err("max_episode_steps must be at least 1".into());
        }
        if steps > super::MAX_EPISODE_STEPS {
            return Err(format!(
                "max_episode_steps {steps} is more than the {} steps dac simulates in an episode",
                super::MAX_EPISODE_STEPS
            ));
        }
        self.max_episode_steps = steps;
        Ok(self)
    }

    /// The same task with another reward (gym flavours only).
    pub fn with_reward(mut self, reward: RewardType) -> Result<AntMazeSpec, String> {
        if self.flavour.is_d4rl() && reward != RewardType::Sparse {
            return Err(format!(
                "the {} flavour has only the sparse reward",
                self.flavour
            ));
        }
        self.reward = reward;
        Ok(self)
    }

    /// Whether the map is not the layout's default one.
    pub fn custom_map(&self) -> bool {
        self.map != AntMazeSpec::new(self.maze, self.flavour).map
    }

    /// A one-line description: `medium maze, gym-v4 (map with 1 goal and 1
    /// start cell), 1000 steps`.
    pub fn describe(&self) -> String {
        let mut s = format!("{} maze, {}", self.maze, self.flavour);
        if self.custom_map() {
            let (g, r) = self.map.gym_goal_and_reset_cells();
            let (rows, cols) = self.map.shape();
            s.push_str(&format!(
                " (a {rows}x{cols} map of its own: {} goal and {} start cells)",
                g.len(),
                r.len()
            ));
        }
        s.push_str(&format!(", {} steps", self.max_episode_steps));
        if self.reward == RewardType::Dense {
            s.push_str(", dense reward");
        }
        s
    }

    /// The centre of cell (i, j) in the flavour's frame.
    pub fn cell_centre(&self, (i, j): (usize, usize)) -> [f64; 2] {
        let (rows, cols) = self.map.shape();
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

    /// Draws a goal (module docs of [`crate::env::antmaze`]) from `rng`.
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
            let cells = self.gym_goal_cells();
            let c = self.cell_centre(cells[rng.below(cells.len())]);
            self.gym_noise(c, rng)
        }
    }

    /// The gym flavours' goal cells (module docs).
    pub fn gym_goal_cells(&self) -> Vec<(usize, usize)> {
        self.map.gym_goal_and_reset_cells().0
    }

    /// The gym flavours' start cells (module docs).
    pub fn gym_reset_cells(&self) -> Vec<(usize, usize)> {
        self.map.gym_goal_and_reset_cells().1
    }

    /// The gym flavour's position noise: `U(-1, 1)` per axis.
    fn gym_noise(&self, [x, y]: [f64; 2], rng: &mut Rng) -> [f64; 2] {
        let r = 0.25 * CELL;
        let nx = rng.uniform(-r, r);
        let ny = rng.uniform(-r, r);
        [x + nx, y + ny]
    }

    /// The gym flavour's start position for `goal`: a start cell's centre
    /// redrawn while within 2 of the goal, plus noise. Gives up (keeping
    /// the last cell drawn) after 10,000 draws when every start cell is
    /// that close, where gymnasium-robotics would loop for ever.
    pub fn gym_start(&self, goal: [f64; 2], rng: &mut Rng) -> [f64; 2] {
        let cells = self.gym_reset_cells();
        let mut c = goal;
        let mut draws = 0;
        while dist(c, goal) <= 0.5 * CELL && draws < 10_000 {
            c = self.cell_centre(cells[rng.below(cells.len())]);
            draws += 1;
        }
        self.gym_noise(c, rng)
    }
}

/// Euclidean distance in the plane.
pub fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

impl Maze {
    /// D4RL's map of the layout (`R` its start, `G` its evaluation goal).
    pub fn d4rl_map(self) -> MazeMap {
        MazeMap::parse(self.rows()).expect("the built-in maps are valid")
    }

    /// gymnasium-robotics' map of the layout: unmarked, or with the
    /// `Diverse_GR` map's combined cells.
    pub fn gym_map(self, diverse_gr: bool) -> MazeMap {
        let mut m = self.d4rl_map().unmarked();
        if diverse_gr && let Some(cells) = self.diverse_gr_cells() {
            for &(i, j) in cells {
                m.set_cell(i, j, Cell::Combined);
            }
        }
        m
    }

    /// The built-in layout with the walls of `map`, if any.
    pub fn with_walls(map: &MazeMap) -> Option<Maze> {
        Maze::ALL.into_iter().find(|m| m.d4rl_map().same_walls(map))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn d4rl_flavours_keep_their_built_in_maps() {
        let spec = AntMazeSpec::new(Maze::Umaze, Flavour::D4rlV0);
        assert!(spec.with_map(Maze::Medium.d4rl_map()).is_err());
    }

    /// config.toml: the defaults stay two keys (as before maps existed), a
    /// map of its own is written and read back.
    #[test]
    fn specs_round_trip_through_toml() {
        #[derive(Serialize, Deserialize, PartialEq, Debug)]
        struct T {
            antmaze: AntMazeSpec,
        }
        let d = T {
            antmaze: AntMazeSpec::new(Maze::Medium, Flavour::GymV4DiverseGr),
        };
        let text = toml::to_string(&d).unwrap();
        assert_eq!(
            text,
            "[antmaze]\nmaze = \"medium\"\nflavour = \"gym-v4-diverse-gr\"\n"
        );
        assert_eq!(toml::from_str::<T>(&text).unwrap(), d);
        let own = T {
            antmaze: AntMazeSpec::new(
                Maze::Umaze,
                Flavour::GymV4 {
                    continuing: false,
                    reset_target: false,
                },
            )
            .with_map(MazeMap::parse(&["#####", "#R.G#", "#####"]).unwrap())
            .unwrap()
            .with_max_episode_steps(50)
            .unwrap()
            .with_reward(RewardType::Dense)
            .unwrap(),
        };
        let text = toml::to_string(&own).unwrap();
        assert!(
            text.contains("map = [") && text.contains("max_episode_steps = 50"),
            "{text}"
        );
        assert_eq!(toml::from_str::<T>(&text).unwrap(), own);
        assert!(
            toml::from_str::<T>(
                "[antmaze]\nmaze = \"umaze\"\nflavour = \"gym-v4\"\nmap = [\"##\"]\n"
            )
            .is_err()
        );
    }
}
