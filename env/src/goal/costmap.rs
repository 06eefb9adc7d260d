//! The 1 m planning grid of the NBV policies (SPEC §9, thesis §6.2.1): the ground projection of
//! the statistics grid G, each cell unknown, free or lethal, and the breadth-first costs.

use super::Decision;
use crate::grid::{Cell, Cell2, Grid, GridSpec, NEIGHBOURS8, TernaryGrid};
use std::collections::VecDeque;

/// One state per ground cell of G.
#[derive(Clone, Debug)]
pub struct Costmap {
    /// The 1 m ground grid of G.
    pub spec: GridSpec<2>,
    /// `Occupied` = lethal: some map cell inside is an obstacle inflated by the robot radius.
    pub cells: Vec<Cell>,
}

impl Costmap {
    /// Coarsen the map's ground projection `fine` (with `blocked`, its obstacles inflated by the
    /// robot radius) onto `spec`, whose cells are whole blocks of fine cells: lethal if the robot
    /// could not stand at the cell's centre (its fine cell is blocked), else free if at least
    /// `min_known` of its fine cells are known, else unknown. (Lethal when any fine cell is
    /// blocked would close every cell a trunk's inflation touches, and could leave a robot that
    /// just found a trunk beside it without one free neighbour.)
    pub fn from_projection(
        fine: &TernaryGrid,
        blocked: &Grid<bool, 2>,
        spec: GridSpec<2>,
        min_known: f64,
    ) -> Self {
        let k = (spec.res / fine.spec.res).round() as usize;
        let cells = (0..spec.len())
            .map(|ci| {
                let [i, j] = spec.unlinear(ci);
                let (mut known, mut total) = (0usize, 0usize);
                for a in i * k..((i + 1) * k).min(fine.spec.shape[0]) {
                    for b in j * k..((j + 1) * k).min(fine.spec.shape[1]) {
                        total += 1;
                        known += (*fine.get([a, b]) != Cell::Unknown) as usize;
                    }
                }
                let centre = [
                    (i * k + k / 2).min(fine.spec.shape[0] - 1),
                    (j * k + k / 2).min(fine.spec.shape[1] - 1),
                ];
                if *blocked.get(centre) {
                    Cell::Occupied
                } else if total > 0 && known as f64 >= min_known * total as f64 {
                    Cell::Free
                } else {
                    Cell::Unknown
                }
            })
            .collect();
        Costmap { spec, cells }
    }

    /// In-grid 8-neighbours of linear cell `i`.
    pub fn neighbours(&self, i: usize) -> impl Iterator<Item = usize> + '_ {
        let [x, y] = self.spec.unlinear(i).map(|v| v as i64);
        let [nx, ny] = self.spec.shape.map(|v| v as i64);
        NEIGHBOURS8.iter().filter_map(move |&(dx, dy)| {
            let (a, b) = (x + dx, y + dy);
            (a >= 0 && b >= 0 && a < nx && b < ny).then(|| self.spec.linear([a as usize, b as usize]))
        })
    }

    /// Breadth-first steps from `from` over 8-connected free cells, every move costing one
    /// (thesis §6.2.1); `u32::MAX` where unreachable. The start counts as reachable whatever
    /// its state (the robot may stand in a cell that an inflated obstacle touches).
    pub fn bfs(&self, from: Cell2) -> Vec<u32> {
        self.bfs_from([self.spec.linear(from)])
    }

    /// Breadth-first steps from the nearest of the linear cells `from` (each at 0 whatever its
    /// state), over 8-connected free cells; `u32::MAX` where unreachable.
    pub fn bfs_from(&self, from: impl IntoIterator<Item = usize>) -> Vec<u32> {
        let mut dist = vec![u32::MAX; self.cells.len()];
        let mut queue = VecDeque::new();
        for start in from {
            if dist[start] == u32::MAX {
                dist[start] = 0;
                queue.push_back(start);
            }
        }
        while let Some(i) = queue.pop_front() {
            for n in self.neighbours(i) {
                if dist[n] == u32::MAX && self.cells[n] == Cell::Free {
                    dist[n] = dist[i] + 1;
                    queue.push_back(n);
                }
            }
        }
        dist
    }

    /// Frontier cell: free with at least one unknown 8-neighbour (SPEC §9).
    pub fn is_frontier(&self, i: usize) -> bool {
        self.cells[i] == Cell::Free && self.neighbours(i).any(|n| self.cells[n] == Cell::Unknown)
    }

    /// An NBV candidate: free, and all 8 neighbours free (none outside the grid either).
    pub fn is_candidate(&self, i: usize) -> bool {
        self.cells[i] == Cell::Free
            && self.neighbours(i).count() == 8
            && self.neighbours(i).all(|n| self.cells[n] == Cell::Free)
    }

    /// The costmap cell of a position, if inside.
    pub fn cell_at(&self, p: [f32; 2]) -> Option<Cell2> {
        crate::grid::projection_cell(&self.spec, p)
    }

    pub(crate) fn decision(&self, i: usize, utility: f64, candidates: usize) -> Decision {
        let cell = self.spec.unlinear(i);
        let c = self.spec.centre(cell);
        Decision { cell, goal: [c[0], c[1]], utility, candidates }
    }

    /// A shortest 8-connected path of free cells from `from` to `to` (both included).
    pub fn path(&self, from: Cell2, to: Cell2) -> Option<Vec<Cell2>> {
        let mut blocked =
            Grid { spec: self.spec, data: self.cells.iter().map(|&c| c != Cell::Free).collect() };
        *blocked.get_mut(from) = false;
        crate::robot::planner::astar(&blocked, from, to)
    }
}

/// The 9 discrete actions of the RL task (SPEC §10) along a path of neighbouring cells:
/// 0 = stay, 1 + k = move by `NEIGHBOURS8[k]`.
pub fn path_to_actions(path: &[Cell2]) -> Vec<u8> {
    path.windows(2)
        .map(|w| {
            let d = (w[1][0] as i64 - w[0][0] as i64, w[1][1] as i64 - w[0][1] as i64);
            NEIGHBOURS8.iter().position(|&n| n == d).map_or(0, |k| k as u8 + 1)
        })
        .collect()
}
