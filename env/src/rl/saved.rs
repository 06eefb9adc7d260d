//! A saved map as the env sees it: a map and its viewpoint statistics read back from files
//! (`simulate`, `assess`, an evaluation's recorded state), with the 1 m ground view and the
//! heatmaps the env derives from them, so that the observation and the action mask of a robot
//! standing on it are the env's (`sylva plan`).

use super::N_ACTIONS;
use super::env::{GroundView, Observed, TaskShared, heatmaps, move_target, refresh, write_observation};
use crate::error::{Error, Result};
use crate::grid::{Cell, OccupancyMap};
use crate::predictor::Heatmap;
use crate::stats::ViewpointStats;

/// A map and its statistics with what the env derives from them.
pub struct SavedMap<const D: usize> {
    /// The map (tracking the task's occupied threshold per cuboid, as the env's does).
    pub map: OccupancyMap<D>,
    /// The statistics, one cell per cuboid.
    pub stats: ViewpointStats<D>,
    view: GroundView,
    heat: Heatmap,
    upper: Vec<Heatmap>,
}

impl<const D: usize> SavedMap<D> {
    /// The env's ground view and heatmaps of `map` and `stats` under task `shared` (its map,
    /// policy and predictor settings). Errors when the statistics grid is not the map's
    /// cuboid grid or its layers are not the task's.
    pub fn new(shared: &TaskShared, mut map: OccupancyMap<D>, stats: ViewpointStats<D>) -> Result<Self> {
        let cfg = &shared.cfg;
        let side = cfg.map.cuboid;
        if (0..D).any(|a| stats.spec.shape[a] != map.spec.shape[a].div_ceil(side)) {
            return Err(Error::input(format!(
                "the statistics grid {:?} is not the {side}-voxel cuboid grid of the {:?} map",
                stats.spec.shape, map.spec.shape
            )));
        }
        map.track_above(side, cfg.policy.occupied_threshold);
        map.log_changes();
        let (mut heat, mut upper) = heatmaps(cfg, &stats.spec)?;
        let mut view = GroundView::new(&map, &stats, cfg);
        refresh(shared, &mut view, (&mut heat, &mut upper), &mut map, &stats);
        Ok(SavedMap { map, stats, view, heat, upper })
    }

    /// The 1 m ground view (Free / Unknown / Occupied = lethal for the robot).
    pub fn view(&self) -> &GroundView {
        &self.view
    }

    /// The ground layer's predicted quality per 1 m cell (C order over the view).
    pub fn heat(&self) -> &[f32] {
        self.heat.values()
    }

    /// The 1 m cell of position `xy` (map frame, metres): an error when it lies outside the map
    /// or where the robot cannot stand (a lethal cell of the view).
    pub fn cell_of(&self, xy: [f32; 2]) -> Result<[usize; 2]> {
        let spec = &self.view.spec;
        let cell = crate::grid::projection_cell(spec, xy).ok_or_else(|| {
            let hi: [f32; 2] = std::array::from_fn(|a| spec.origin[a] + spec.res * spec.shape[a] as f32);
            Error::input(format!(
                "pose ({}, {}) lies outside the map (x {} … {}, y {} … {})",
                xy[0], xy[1], spec.origin[0], hi[0], spec.origin[1], hi[1]
            ))
        })?;
        if self.view.cells[spec.linear(cell)] == Cell::Occupied {
            return Err(Error::input(format!(
                "pose ({}, {}) is inside an obstacle: its 1 m cell {cell:?} is lethal for the robot",
                xy[0], xy[1]
            )));
        }
        Ok(cell)
    }

    /// The env's action mask at `cell`: stay, and every move into a known free 1 m cell (the
    /// env also drops moves it saw refused by a true obstacle this episode; a saved map knows
    /// none).
    pub fn action_mask(&self, cell: [usize; 2]) -> [bool; N_ACTIONS] {
        let mut m = [false; N_ACTIONS];
        m[0] = true;
        for a in 1..N_ACTIONS {
            m[a] =
                self.target(cell, a).is_some_and(|t| self.view.cells[self.view.spec.linear(t)] == Cell::Free);
        }
        m
    }

    /// The cell move `a` (1..=8) leads to from `cell`, if inside the grid.
    pub fn target(&self, cell: [usize; 2], a: usize) -> Option<[usize; 2]> {
        move_target(&self.view.spec, cell, a)
    }

    /// The observation of the robot at `cell` after `step` steps of an episode of task
    /// `shared`, written into `out` (the env's `observe`).
    pub fn observe(&self, shared: &TaskShared, cell: [usize; 2], step: usize, out: &mut [f32]) {
        let parts = Observed { view: &self.view, heat: &self.heat, upper: &self.upper, stats: &self.stats };
        write_observation(shared, &parts, cell, step, out);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rl::{Env, ExploreEnv, ResetOptions};
    use crate::stats::CellStats;

    /// The env's map and statistics after some steps, read back as `map.npy` and `stats.csv`
    /// hold them (probabilities; the statistics as decimal text, r_min = the range where
    /// infinite), give the env's observation and mask.
    fn check<const D: usize>(task: &str, steps: usize) {
        let (cfg, _) = crate::rl::load(task).unwrap();
        let shared = TaskShared::new(cfg).unwrap();
        let mut env = ExploreEnv::<D>::new(shared.clone()).unwrap();
        let mut obs = vec![0.0; shared.cfg.channels() * 3600];
        env.reset_into(Some(7), &ResetOptions::default(), &mut obs).unwrap();
        for t in 0..steps {
            let mask = env.action_mask();
            let a = (1..N_ACTIONS).filter(|&a| mask[a]).nth(t % 3).unwrap_or(0);
            env.step_into(a, &mut obs).unwrap();
        }
        let e = env.ep.as_ref().unwrap();
        let probs = e.sim.map.probabilities();
        let map = OccupancyMap::<D>::from_probabilities(e.sim.map.spec, &shared.cfg.map, &probs);
        assert_eq!(map.probabilities(), probs);
        let range = shared.lidar.max_range;
        let cells: Vec<([usize; D], CellStats)> = e
            .sim
            .stats
            .observed()
            .into_iter()
            .map(|(c, s)| {
                let text = format!(
                    "{},{},{},{}",
                    s.n_obs,
                    if s.r_min.is_finite() { s.r_min } else { range },
                    s.n_omega,
                    s.sigma_theta
                );
                let v: Vec<&str> = text.split(',').collect();
                let back = CellStats {
                    n_obs: v[0].parse().unwrap(),
                    r_min: v[1].parse().unwrap(),
                    n_omega: v[2].parse().unwrap(),
                    sigma_theta: v[3].parse().unwrap(),
                };
                (c, back)
            })
            .collect();
        assert!(cells.len() > 20, "{task}: {} cuboids observed", cells.len());
        let stats = ViewpointStats::from_cells(e.sim.stats.spec, 64, &cells).unwrap();
        for (c, s) in &cells {
            assert_eq!(stats.get(stats.spec.linear(*c)), *s);
        }
        let saved = SavedMap::new(&shared, map, stats).unwrap();
        let mut got = vec![0.0; obs.len()];
        saved.observe(&shared, e.cell, e.step, &mut got);
        let differ = got.iter().zip(&obs).filter(|(a, b)| a.to_bits() != b.to_bits()).count();
        assert_eq!(differ, 0, "{task}: {differ} observation values differ");
        if e.refused.is_empty() {
            assert_eq!(saved.action_mask(e.cell), env.action_mask(), "{task}");
        }
        let xy = saved.view().spec.centre(e.cell);
        assert_eq!(saved.cell_of(xy).unwrap(), e.cell);
        assert!(saved.cell_of([-1e4, 0.0]).unwrap_err().to_string().contains("outside the map"));
    }

    #[test]
    fn a_saved_map_gives_the_envs_observation_2d() {
        check::<2>("quality-2d", 12);
    }

    #[test]
    fn a_saved_map_gives_the_envs_observation_3d() {
        check::<3>("quality-3d-region", 4);
    }
}
