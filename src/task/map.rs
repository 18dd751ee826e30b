//! Maze maps: rows of cells, as D4RL's layouts and Minari's `maze_map`
//! give them (docs/ALGORITHM.md sections 10 and 11), with gymnasium-robotics
//! 1.4.2's rules for the goal and start cells of the gym flavours (the
//! module docs of [`super::maze`]).

use serde::{Deserialize, Serialize};

/// A cell's (row, column).
pub type CellIndex = (usize, usize);

/// One cell of a [`MazeMap`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Cell {
    /// A wall block (`#`, Minari's `1`).
    Wall,
    /// A free cell (`.`, `0`).
    Free,
    /// A start cell (`R`, `"r"`).
    Reset,
    /// A goal cell (`G`, `"g"`).
    Goal,
    /// Both (`C`, `"c"`).
    Combined,
}

impl Cell {
    fn of_char(c: char) -> Option<Cell> {
        Some(match c {
            '#' => Cell::Wall,
            '.' => Cell::Free,
            'R' => Cell::Reset,
            'G' => Cell::Goal,
            'C' => Cell::Combined,
            _ => return None,
        })
    }

    fn char(self) -> char {
        match self {
            Cell::Wall => '#',
            Cell::Free => '.',
            Cell::Reset => 'R',
            Cell::Goal => 'G',
            Cell::Combined => 'C',
        }
    }
}

/// A maze map: rows of [`Cell`]s, every row the same length, at least one
/// cell that is not a wall. Written in configs as a list of strings (module
/// docs).
#[derive(Clone, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(into = "Vec<String>", try_from = "Vec<String>")]
pub struct MazeMap {
    cells: Vec<Vec<Cell>>,
}

impl MazeMap {
    /// A map from its rows of cells; fails on an empty or ragged map or one
    /// without a free cell.
    pub fn new(cells: Vec<Vec<Cell>>) -> Result<MazeMap, String> {
        let Some(first) = cells.first() else {
            return Err("the maze map has no rows".into());
        };
        if first.is_empty() {
            return Err("the maze map's first row is empty".into());
        }
        if let Some(i) = cells.iter().position(|r| r.len() != first.len()) {
            return Err(format!(
                "the maze map's row {i} has {} cells, row 0 has {}",
                cells[i].len(),
                first.len()
            ));
        }
        if cells.iter().flatten().all(|&c| c == Cell::Wall) {
            return Err("the maze map has no free cell".into());
        }
        Ok(MazeMap { cells })
    }

    /// Parses rows written with the characters of the module docs.
    pub fn parse(rows: &[impl AsRef<str>]) -> Result<MazeMap, String> {
        let cells = rows
            .iter()
            .enumerate()
            .map(|(i, r)| {
                r.as_ref()
                    .chars()
                    .map(|c| {
                        Cell::of_char(c).ok_or_else(|| {
                            format!("the maze map's row {i} has '{c}' (cells are # . R G C)")
                        })
                    })
                    .collect::<Result<Vec<Cell>, String>>()
            })
            .collect::<Result<Vec<_>, String>>()?;
        MazeMap::new(cells)
    }

    /// The rows as strings (module docs).
    pub fn rows(&self) -> Vec<String> {
        self.cells
            .iter()
            .map(|r| r.iter().map(|c| c.char()).collect())
            .collect()
    }

    /// Rows and columns.
    pub fn shape(&self) -> (usize, usize) {
        (self.cells.len(), self.cells[0].len())
    }

    /// The cell at (i, j).
    pub fn cell(&self, i: usize, j: usize) -> Cell {
        self.cells[i][j]
    }

    /// Sets cell (i, j) (a map stays valid only with its walls kept).
    pub(crate) fn set_cell(&mut self, i: usize, j: usize, cell: Cell) {
        self.cells[i][j] = cell;
    }

    /// Whether cell (i, j) is a wall.
    pub fn is_wall(&self, i: usize, j: usize) -> bool {
        self.cells[i][j] == Cell::Wall
    }

    /// The cells of `kind` in row-major order.
    pub fn cells_of(&self, kind: Cell) -> Vec<(usize, usize)> {
        let (r, c) = self.shape();
        (0..r)
            .flat_map(|i| (0..c).map(move |j| (i, j)))
            .filter(|&(i, j)| self.cells[i][j] == kind)
            .collect()
    }

    /// The wall cells in row-major order (the order the blocks are added).
    pub fn walls(&self) -> Vec<(usize, usize)> {
        self.cells_of(Cell::Wall)
    }

    /// Every cell that is not a wall, row-major.
    pub fn open_cells(&self) -> Vec<(usize, usize)> {
        let (r, c) = self.shape();
        (0..r)
            .flat_map(|i| (0..c).map(move |j| (i, j)))
            .filter(|&(i, j)| !self.is_wall(i, j))
            .collect()
    }

    /// The gym flavours' goal cells and start cells (module docs).
    pub fn gym_goal_and_reset_cells(&self) -> (Vec<CellIndex>, Vec<CellIndex>) {
        let mut goals = self.cells_of(Cell::Goal);
        let mut resets = self.cells_of(Cell::Reset);
        let mut combined = self.cells_of(Cell::Combined);
        let free = self.cells_of(Cell::Free);
        if goals.is_empty() && resets.is_empty() && combined.is_empty() {
            combined = free;
        } else if resets.is_empty() && combined.is_empty() {
            resets = free;
        } else if goals.is_empty() && combined.is_empty() {
            goals = free;
        }
        goals.extend_from_slice(&combined);
        resets.extend_from_slice(&combined);
        (goals, resets)
    }

    /// The map with every mark turned into a free cell.
    pub fn unmarked(&self) -> MazeMap {
        MazeMap {
            cells: self
                .cells
                .iter()
                .map(|r| {
                    r.iter()
                        .map(|&c| if c == Cell::Wall { c } else { Cell::Free })
                        .collect()
                })
                .collect(),
        }
    }

    /// Whether both maps have the same walls.
    pub fn same_walls(&self, other: &MazeMap) -> bool {
        self.unmarked() == other.unmarked()
    }

    /// The one cell of `kind`, if exactly one.
    pub fn single(&self, kind: Cell) -> Option<(usize, usize)> {
        match self.cells_of(kind).as_slice() {
            [c] => Some(*c),
            _ => None,
        }
    }
}

impl From<MazeMap> for Vec<String> {
    fn from(m: MazeMap) -> Vec<String> {
        m.rows()
    }
}

impl TryFrom<Vec<String>> for MazeMap {
    type Error = String;
    fn try_from(rows: Vec<String>) -> Result<MazeMap, String> {
        MazeMap::parse(&rows)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cells(rows: &[&str]) -> (Vec<CellIndex>, Vec<CellIndex>) {
        MazeMap::parse(rows).unwrap().gym_goal_and_reset_cells()
    }

    /// gymnasium-robotics' four cases of marks.
    #[test]
    fn goal_and_start_cells_follow_the_marks() {
        let free = vec![(1, 1), (1, 2), (1, 3)];
        assert_eq!(cells(&["#####", "#...#", "#####"]), (free.clone(), free));
        assert_eq!(
            cells(&["#####", "#G..#", "#####"]),
            (vec![(1, 1)], vec![(1, 2), (1, 3)])
        );
        assert_eq!(
            cells(&["#####", "#.R.#", "#####"]),
            (vec![(1, 1), (1, 3)], vec![(1, 2)])
        );
        // Combined cells join both lists after the unique ones; free cells
        // are then in neither.
        assert_eq!(
            cells(&["#####", "#RCG#", "#.C.#", "#####"]),
            (vec![(1, 3), (1, 2), (2, 2)], vec![(1, 1), (1, 2), (2, 2)])
        );
    }

    #[test]
    fn bad_maps_are_refused() {
        assert!(
            MazeMap::parse(&["###", "##"])
                .unwrap_err()
                .contains("row 1")
        );
        assert!(
            MazeMap::parse(&["###", "###"])
                .unwrap_err()
                .contains("no free cell")
        );
        assert!(MazeMap::parse(&["#x#"]).unwrap_err().contains("'x'"));
        assert!(MazeMap::parse(&[] as &[&str]).is_err());
    }
}
