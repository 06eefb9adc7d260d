//! The exploration env of SPEC §10: a robot on the 1 m ground cells of a procedural world, its
//! lidar building the map and the viewpoint statistics, the predicted-quality heatmap as the
//! `quality` reward and newly discovered ground as the `coverage` reward.
//!
//! The 1 m view (unknown / free / lethal, as `policy::Costmap` defines it) and the discovered
//! ratio are kept incrementally: after a step only the ground cells where a map voxel was seen
//! for the first time or changed side of p = 0.5 (the map stamps its cuboids when that
//! happens) are recomputed, with their neighbours for the inflation. Tests check it against
//! the full projection.

use super::agent::{RobotMap, Turn};
use super::{BoxSpace, Discrete, Env, Info, N_ACTIONS, ResetOptions, TaskConfig, TaskKind, Transition};
use crate::config;
use crate::error::{Error, Result};
use crate::grid::{Cell, Grid, GridSpec, NEIGHBOURS8, OccupancyMap, ground_band, ground_cell};
use crate::predictor::{Heatmap, Predictor};
use crate::quality::QTracker;
use crate::robot::Mode;
use crate::roi::Roi;
use crate::sensor::LidarConfig;
use crate::sim::{Sim, SimConfig};
use crate::stats::ViewpointStats;
use crate::world::{World, WorldConfig};
use std::sync::Arc;
use sylva_core::phases::{Phase, timed};

/// Heights (m) at which a move's samples are tested against the world's true obstacles.
const BODY_Z: [f32; 3] = [0.15, 0.45, 0.75];

/// Everything an env needs that does not change between episodes; shared by a VecEnv's envs.
pub struct TaskShared {
    /// The task configuration.
    pub cfg: TaskConfig,
    /// The task's lidar, loaded from `cfg.lidar`.
    pub lidar: LidarConfig,
    /// The world presets an episode draws from, one per entry of `TaskConfig::worlds`.
    pub worlds: Vec<WorldConfig>,
    /// The heatmap's predictor.
    pub predictor: Predictor,
}

impl TaskShared {
    /// Load the task's lidar, worlds and predictor; errors when one cannot be loaded or the lidar
    /// or predictor does not fit the task's dimension.
    pub fn new(cfg: TaskConfig) -> Result<Arc<TaskShared>> {
        let lidar = config::load::<LidarConfig>("lidars", &cfg.lidar)?.0;
        if (cfg.dims == 2) != lidar.planar {
            return Err(Error::input(format!(
                "task `lidar` = `{}`: a {}D task needs a {} lidar",
                cfg.lidar,
                cfg.dims,
                if cfg.dims == 2 { "planar" } else { "3D (non-planar)" }
            )));
        }
        let worlds = cfg
            .worlds
            .iter()
            .map(|w| Ok(config::load::<WorldConfig>("worlds", &format!("{w}-{}-1", cfg.sparsity))?.0))
            .collect::<Result<Vec<_>>>()?;
        let predictor = match &cfg.predictor {
            Some(name) => Predictor::load_named(name)?,
            None => Predictor::builtin(cfg.dims),
        };
        if predictor.dims != cfg.dims {
            return Err(Error::input(format!(
                "task `predictor`: a {}D predictor for a {}D task",
                predictor.dims, cfg.dims
            )));
        }
        Ok(Arc::new(TaskShared { cfg, lidar, worlds, predictor }))
    }
}

/// The 1 m ground view, kept up to date incrementally.
#[derive(Clone)]
pub struct GroundView {
    /// The 1 m ground grid (the ground layer of the statistics grid).
    pub spec: GridSpec<2>,
    /// Per 1 m cell: `Occupied` = lethal (the robot cannot stand at its centre), `Free` (at
    /// least `min_known` of its map cells known), else `Unknown` — `policy::Costmap`'s rule.
    pub cells: Vec<Cell>,
    /// The map's ground projection (SPEC §3), cached.
    pub fine: Grid<Cell, 2>,
    known: Vec<u32>,
    occupied: Vec<u32>,
    seen: Vec<u32>,
    mark: Vec<u32>,
    /// Per 1 m cell, the update that last changed one of its map cells (from the change log).
    touched: Vec<u32>,
    epoch: u32,
    /// The 1 m row of each map row and the 1 m column of each map column (no division per
    /// logged map cell).
    coarse: [Vec<u32>; 2],
    /// Scratch for the map's change log (`OccupancyMap::take_changes`).
    log: Vec<u32>,
    k: usize,
    band: [usize; 2],
    disk: Vec<(i64, i64)>,
    /// How many rings of 1 m cells an occupied map cell's inflation reaches.
    reach: i64,
    min_known: f64,
    roi: Roi,
    /// Known map cells in the region of interest.
    roi_known: u64,
    roi_total: u64,
}

impl GroundView {
    pub(crate) fn new<const D: usize>(
        map: &OccupancyMap<D>,
        stats: &ViewpointStats<D>,
        cfg: &TaskConfig,
    ) -> Self {
        let spec = stats.spec.ground();
        let fine_spec = map.spec.ground();
        let k = (spec.res / fine_spec.res).round() as usize;
        let r = cfg.robot.radius / fine_spec.res;
        let ri = r.floor() as i64;
        // The same offsets as `TernaryGrid::inflate`.
        let disk = (-ri..=ri)
            .flat_map(|di| (-ri..=ri).map(move |dj| (di, dj)))
            .filter(|&(di, dj)| ((di * di + dj * dj) as f32) <= r * r + 1e-4)
            .collect();
        let roi = Roi::new(&spec);
        GroundView {
            spec,
            cells: vec![Cell::Unknown; spec.len()],
            fine: Grid::filled(fine_spec, Cell::Unknown),
            known: vec![0; spec.len()],
            occupied: vec![0; spec.len()],
            seen: vec![u32::MAX; spec.len()],
            mark: vec![0; spec.len()],
            touched: vec![0; spec.len()],
            epoch: 0,
            coarse: [0, 1].map(|a| (0..fine_spec.shape[a]).map(|v| (v / k) as u32).collect()),
            log: Vec::new(),
            k,
            band: ground_band(map, &cfg.map),
            disk,
            reach: ri / k as i64 + 1,
            min_known: cfg.policy.min_known,
            roi,
            roi_known: 0,
            roi_total: (roi.columns() * k * k) as u64,
        }
    }

    /// Recompute the cells where a map voxel changed state since the last update: from the
    /// map's change log when it is complete (2D: only the listed map cells), else every map
    /// cell of each 1 m cell whose `changed_in` stamp moved (3D). Same result either way.
    pub(crate) fn update<const D: usize>(&mut self, map: &mut OccupancyMap<D>) {
        self.epoch += 1;
        let mut dirty = Vec::new();
        let mut log = std::mem::take(&mut self.log);
        if map.take_changes(&mut log) {
            let fy = self.fine.spec.shape[1];
            let ny = self.spec.shape[1];
            for &col in &log {
                let (a, b) = ((col >> 16) as usize, (col & 0xffff) as usize);
                let v = ground_cell(map, a, b, self.band);
                let old = std::mem::replace(&mut self.fine.data[a * fy + b], v);
                if old == v {
                    continue;
                }
                let (i, j) = (self.coarse[0][a] as usize, self.coarse[1][b] as usize);
                let c = i * ny + j;
                let known = self.known[c] + (v != Cell::Unknown) as u32 - (old != Cell::Unknown) as u32;
                self.occupied[c] =
                    self.occupied[c] + (v == Cell::Occupied) as u32 - (old == Cell::Occupied) as u32;
                self.set_known(i, j, known);
                if self.touched[c] != self.epoch {
                    self.touched[c] = self.epoch;
                    self.mark_around(i, j, &mut dirty);
                }
            }
        } else {
            let (k, [fx, fy]) = (self.k, self.fine.spec.shape);
            let [nx, ny] = self.spec.shape;
            // Nested, not `unlinear` per cell: that divides, for every cell, every step.
            for (c, (i, j)) in (0..nx).flat_map(|i| (0..ny).map(move |j| (i, j))).enumerate() {
                let sc: [usize; D] = std::array::from_fn(|a| [i, j, 0][a]);
                let changed = map.changed_in(sc).expect("the env's map tracks its cuboids");
                if changed == self.seen[c] {
                    continue;
                }
                self.seen[c] = changed;
                let (mut known, mut occupied) = (0u32, 0u32);
                for a in i * k..((i + 1) * k).min(fx) {
                    for b in j * k..((j + 1) * k).min(fy) {
                        let v = ground_cell(map, a, b, self.band);
                        self.fine.data[a * fy + b] = v;
                        known += (v != Cell::Unknown) as u32;
                        occupied += (v == Cell::Occupied) as u32;
                    }
                }
                self.set_known(i, j, known);
                self.occupied[c] = occupied;
                self.mark_around(i, j, &mut dirty);
            }
        }
        self.log = log;
        for c in dirty {
            self.cells[c] = self.state(c);
        }
    }

    /// Set the known map cells of 1 m cell (i, j), keeping the region's count.
    #[inline]
    fn set_known(&mut self, i: usize, j: usize, known: u32) {
        let c = i * self.spec.shape[1] + j;
        if self.roi.contains(&[i, j]) {
            self.roi_known = self.roi_known - self.known[c] as u64 + known as u64;
        }
        self.known[c] = known;
    }

    /// List, once per update, the 1 m cells whose state may depend on 1 m cell (i, j).
    fn mark_around(&mut self, i: usize, j: usize, dirty: &mut Vec<usize>) {
        let [nx, ny] = self.spec.shape.map(|v| v as i64);
        for di in -self.reach..=self.reach {
            for dj in -self.reach..=self.reach {
                let (a, b) = (i as i64 + di, j as i64 + dj);
                if a >= 0 && b >= 0 && a < nx && b < ny {
                    let n = (a * ny + b) as usize;
                    if self.mark[n] != self.epoch {
                        self.mark[n] = self.epoch;
                        dirty.push(n);
                    }
                }
            }
        }
    }

    /// Map cells in 1 m cell (i, j).
    fn cell_len(&self, i: usize, j: usize) -> usize {
        let (k, [fx, fy]) = (self.k, self.fine.spec.shape);
        (((i + 1) * k).min(fx) - i * k) * (((j + 1) * k).min(fy) - j * k)
    }

    fn state(&self, c: usize) -> Cell {
        let [i, j] = self.spec.unlinear(c);
        let k = self.k;
        let [fx, fy] = self.fine.spec.shape;
        let centre = [(i * k + k / 2).min(fx - 1) as i64, (j * k + k / 2).min(fy - 1) as i64];
        // Lethal needs an occupied map cell nearby: skip the disk where none is.
        let [nx, ny] = self.spec.shape.map(|v| v as i64);
        let mut near = false;
        for di in -self.reach..=self.reach {
            for dj in -self.reach..=self.reach {
                let (a, b) = (i as i64 + di, j as i64 + dj);
                near |= a >= 0 && b >= 0 && a < nx && b < ny && self.occupied[(a * ny + b) as usize] > 0;
            }
        }
        if near {
            let lethal = self.disk.iter().any(|&(di, dj)| {
                let (a, b) = (centre[0] + di, centre[1] + dj);
                a >= 0
                    && b >= 0
                    && a < fx as i64
                    && b < fy as i64
                    && self.fine.data[(a * fy as i64 + b) as usize] == Cell::Occupied
            });
            if lethal {
                return Cell::Occupied;
            }
        }
        let total = self.cell_len(i, j);
        if total > 0 && self.known[c] as f64 >= self.min_known * total as f64 {
            Cell::Free
        } else {
            Cell::Unknown
        }
    }

    /// Share of the region of interest's ground known (equals
    /// `TernaryGrid::discovered_ratio` over `Roi::ground_box`).
    pub fn discovered(&self) -> f64 {
        if self.roi_total == 0 { 0.0 } else { self.roi_known as f64 / self.roi_total as f64 }
    }

    /// Known map cells of the region of interest.
    pub fn roi_known(&self) -> u64 {
        self.roi_known
    }
}

/// One episode's state.
pub struct Episode<const D: usize> {
    pub(crate) sim: Sim<D>,
    pub(crate) heat: Heatmap,
    /// The heatmaps of the cuboid layers above the ground (3D, when `reward.all_layers` or
    /// `observation.layer_channels` asks for them).
    pub(crate) upper: Vec<Heatmap>,
    pub(crate) view: GroundView,
    pub(crate) cell: [usize; 2],
    pub(crate) step: usize,
    pub(crate) done: bool,
    pub(crate) ret: f64,
    pub(crate) asset: usize,
    pub(crate) world_seed: u64,
    /// The robot's cells, one per step (the start first).
    pub(crate) trail: Vec<[usize; 2]>,
    pub(crate) collision: bool,
    /// Moves refused this episode, by (cell, action): the world's true obstacles block them
    /// though the map shows free space. The mask leaves them out from then on (a refused move
    /// changes nothing, so a policy that picked it once would pick it forever).
    pub(crate) refused: std::collections::HashSet<([usize; 2], u8)>,
    /// Per ground cuboid, the heatmap value of the previous step and the steps in which it
    /// rose (`reward.revisit`).
    revisit: Option<(Vec<f32>, Vec<u32>)>,
}

impl<const D: usize> Clone for Episode<D> {
    fn clone(&self) -> Self {
        let mut e = Episode {
            sim: self.sim.clone(),
            heat: self.heat.clone(),
            upper: Vec::new(),
            view: self.view.clone(),
            cell: self.cell,
            step: 0,
            done: false,
            ret: 0.0,
            asset: 0,
            world_seed: 0,
            trail: Vec::new(),
            collision: false,
            refused: Default::default(),
            revisit: None,
        };
        e.clone_from(self);
        e
    }

    /// `clone`, reusing the storage of the map, the statistics and the views.
    fn clone_from(&mut self, src: &Self) {
        let Episode {
            sim,
            heat,
            upper,
            view,
            cell,
            step,
            done,
            ret,
            asset,
            world_seed,
            trail,
            collision,
            refused,
            revisit,
        } = src;
        self.sim.clone_from(sim);
        self.heat.clone_from(heat);
        self.upper.clone_from(upper);
        self.view.clone_from(view);
        (self.cell, self.step, self.done, self.ret) = (*cell, *step, *done, *ret);
        (self.asset, self.world_seed, self.collision) = (*asset, *world_seed, *collision);
        self.trail.clone_from(trail);
        self.refused.clone_from(refused);
        self.revisit.clone_from(revisit);
    }
}

/// The exploration env in `D` dimensions (2 or 3).
pub struct ExploreEnv<const D: usize> {
    /// The task data shared with the other envs.
    pub shared: Arc<TaskShared>,
    /// Episodes started; `reset(None)` derives the next seed from the last one and this.
    episodes: u64,
    last_seed: u64,
    pub(crate) ep: Option<Episode<D>>,
}

impl<const D: usize> Episode<D> {
    /// The robot's probabilistic map (SPEC §3).
    pub fn map(&self) -> &OccupancyMap<D> {
        &self.sim.map
    }

    /// The viewpoint statistics per cuboid (SPEC §7).
    pub fn stats(&self) -> &ViewpointStats<D> {
        &self.sim.stats
    }

    /// The ground truth on the map's grid (1 = an asset surface passes through the voxel,
    /// SPEC §1): what evaluation measures against, never shown to an agent.
    pub fn ground_truth(&self) -> Grid<u8, D> {
        self.sim.ground_truth()
    }

    /// The whole simulation: world, lidar, pose, trajectory, map and statistics.
    pub fn sim(&self) -> &Sim<D> {
        &self.sim
    }

    /// The 1 m ground view and the map's ground projection.
    pub fn view(&self) -> &GroundView {
        &self.view
    }

    /// The predicted-quality heatmap of the ground layer (SPEC §8).
    pub fn heatmap(&self) -> &Heatmap {
        &self.heat
    }

    /// The robot's ground cells, one per step (the start first).
    pub fn trail(&self) -> &[[usize; 2]] {
        &self.trail
    }

    /// Steps taken, and whether the episode has ended.
    pub fn step(&self) -> usize {
        self.step
    }

    /// Whether the episode has ended (terminated or truncated).
    pub fn done(&self) -> bool {
        self.done
    }
}

impl<const D: usize> ExploreEnv<D> {
    /// The current episode's ground truth (0/1 floats on the map grid) and a Q tracker over
    /// its region of interest (SPEC §5, eq 6.5): what evaluation measures and the agent never
    /// sees. None before the first reset.
    pub fn q_tracker(&self) -> Option<(Grid<f32, D>, QTracker<D>)> {
        Some(super::oracle::truth_tracker(&self.ep.as_ref()?.sim, self.shared.cfg.map.cuboid))
    }

    /// An env playing a copy of episode `ep` of the task: what the oracles step on.
    pub(crate) fn of_episode(shared: Arc<TaskShared>, ep: &Episode<D>) -> Self {
        ExploreEnv { shared, episodes: 0, last_seed: 0, ep: Some(ep.clone()) }
    }

    /// Make this env a copy of episode `ep` again, reusing its storage.
    pub(crate) fn copy_episode(&mut self, ep: &Episode<D>) {
        match &mut self.ep {
            Some(e) => e.clone_from(ep),
            None => self.ep = Some(ep.clone()),
        }
    }

    /// An env for the task, with no episode until the first reset; errors when the task's
    /// `dims` is not `D`.
    pub fn new(shared: Arc<TaskShared>) -> Result<Self> {
        if shared.cfg.dims != D {
            return Err(Error::input(format!("a {}D task in a {D}D env", shared.cfg.dims)));
        }
        Ok(ExploreEnv { shared, episodes: 0, last_seed: 0, ep: None })
    }

    /// The task configuration.
    pub fn cfg(&self) -> &TaskConfig {
        &self.shared.cfg
    }

    /// The current episode (None before the first reset).
    pub fn episode(&self) -> Option<&Episode<D>> {
        self.ep.as_ref()
    }

    /// The seed of the current episode (the last reset's, given or derived); None before the
    /// first reset.
    pub fn episode_seed(&self) -> Option<u64> {
        self.ep.as_ref().map(|_| self.last_seed)
    }

    /// What an [`Agent`](super::Agent) is shown now: the observation `obs` (as the last
    /// `reset_into` / `step_into` wrote it), the current info and the robot's map. None before
    /// the first reset.
    pub fn turn<'a>(&'a self, obs: &'a [f32]) -> Option<Turn<'a, D>> {
        let ep = self.ep.as_ref()?;
        Some(Turn { obs, info: self.info(), map: RobotMap { ep, shared: &self.shared } })
    }

    fn spec(&self) -> GridSpec<2> {
        match &self.ep {
            Some(e) => e.view.spec,
            None => {
                let w = &self.shared.worlds[0];
                let n = (w.size / self.shared.cfg.map.cuboid_size()).round() as usize;
                GridSpec::new([-w.size / 2.0; 2], self.shared.cfg.map.cuboid_size(), [n, n])
            }
        }
    }

    /// The info of the current state (as the last reset or step returned it).
    ///
    /// # Panics
    /// Before the first reset.
    pub fn info(&self) -> Info {
        let e = self.ep.as_ref().expect("an episode");
        Info {
            action_mask: self.action_mask(),
            discovered: e.view.discovered(),
            heatmap_total: e.heat.total(),
            collision: e.collision,
            step: e.step,
            cell: e.cell,
            position: [e.sim.pose.x, e.sim.pose.y],
            asset: e.asset,
            world_seed: e.world_seed,
            episode_return: e.ret,
        }
    }

    /// The target cell of move `a` (1..=8) from the robot's cell, if inside the grid.
    fn target(&self, a: usize) -> Option<[usize; 2]> {
        let e = self.ep.as_ref()?;
        move_target(&e.view.spec, e.cell, a)
    }

    /// Stay, and every move into a known free 1 m cell.
    pub fn action_mask(&self) -> [bool; N_ACTIONS] {
        let mut m = [false; N_ACTIONS];
        m[0] = true;
        if let Some(e) = &self.ep {
            for a in 1..N_ACTIONS {
                m[a] = !e.refused.contains(&(e.cell, a as u8))
                    && self.target(a).is_some_and(|t| e.view.cells[e.view.spec.linear(t)] == Cell::Free);
            }
        }
        m
    }

    fn refresh(&mut self) {
        let e = self.ep.as_mut().expect("an episode");
        refresh(&self.shared, &mut e.view, (&mut e.heat, &mut e.upper), &mut e.sim.map, &e.sim.stats);
    }

    /// Write the observation (C × H × W, row = x index, column = y index).
    pub fn observe(&self, out: &mut [f32]) {
        let e = self.ep.as_ref().expect("an episode");
        let parts = Observed { view: &e.view, heat: &e.heat, upper: &e.upper, stats: &e.sim.stats };
        write_observation(&self.shared, &parts, e.cell, e.step, out);
    }

    /// The robot at `p` is clear of the world's true obstacles.
    fn clear(&self, p: [f32; 2]) -> bool {
        let e = self.ep.as_ref().expect("an episode");
        e.sim.world.scene.clear_of(p, self.shared.cfg.robot.radius, &BODY_Z)
    }

    /// The increase of the task's measure since `before` (its value before the step), with the
    /// per-cuboid diminishing returns of `reward.revisit` when they are on.
    fn gain(&mut self, before: f64) -> f64 {
        let revisit = self.shared.cfg.reward.revisit;
        let e = self.ep.as_mut().expect("an episode");
        let Some((prev, rises)) = e.revisit.as_mut() else {
            return self.measure() - before;
        };
        let mut g = 0.0;
        let layers = if self.shared.cfg.reward.all_layers { &e.upper[..] } else { &[] };
        let values = std::iter::once(&e.heat).chain(layers).flat_map(|h| h.values());
        for ((p, k), &v) in prev.iter_mut().zip(rises.iter_mut()).zip(values) {
            if v != *p {
                g += revisit.powi(*k as i32) * (v - *p) as f64;
                *k += (v > *p) as u32;
                *p = v;
            }
        }
        g
    }

    /// The task's measure of the current state (its increase is the reward).
    fn measure(&self) -> f64 {
        let e = self.ep.as_ref().expect("an episode");
        match self.shared.cfg.task {
            TaskKind::Quality if self.shared.cfg.reward.all_layers => {
                e.heat.total() + e.upper.iter().map(|h| h.total()).sum::<f64>()
            }
            TaskKind::Quality => e.heat.total(),
            TaskKind::Coverage => {
                let r = crate::grid::decimal_f64(e.view.fine.spec.res);
                e.view.roi_known() as f64 * r * r
            }
        }
    }
}

impl<const D: usize> Env for ExploreEnv<D> {
    fn action_space(&self) -> Discrete {
        Discrete { n: N_ACTIONS }
    }

    fn observation_space(&self) -> BoxSpace {
        let s = self.spec();
        BoxSpace { shape: vec![self.shared.cfg.channels(), s.shape[0], s.shape[1]], low: 0.0, high: 1.0 }
    }

    fn reset_into(&mut self, seed: Option<u64>, options: &ResetOptions, obs: &mut [f32]) -> Result<Info> {
        let seed = seed.unwrap_or_else(|| crate::seeds::next_episode(self.last_seed, self.episodes));
        self.episodes += 1;
        self.last_seed = seed;
        let sh = self.shared.clone();
        let cfg = &sh.cfg;
        let started = sylva_core::phases::start();
        let asset = match options.asset {
            Some(a) if a < sh.worlds.len() => a,
            Some(a) => {
                return Err(Error::input(format!(
                    "reset option asset = {a} (allowed 0..{}: {:?})",
                    sh.worlds.len(),
                    cfg.worlds
                )));
            }
            None => (crate::seeds::world_asset(seed) % sh.worlds.len() as u64) as usize,
        };
        // A placement seed whose cluster process fails to place every asset is skipped for the
        // next one derived from the episode seed (deterministic).
        let (world_seed, world) = match options.world_seed {
            Some(s) => (s, World::build(&sh.worlds[asset], Some(s))?),
            None => {
                let mut tries = (0..64u64).map(|k| crate::seeds::placement(seed, k));
                loop {
                    let Some(s) = tries.next() else {
                        return Err(Error::input(format!(
                            "no placement of world `{}` succeeded for episode seed {seed}",
                            cfg.worlds[asset]
                        )));
                    };
                    if let Ok(w) = World::build(&sh.worlds[asset], Some(s)) {
                        break (s, w);
                    }
                }
            }
        };
        let world = Arc::new(world);
        let sim_cfg = SimConfig {
            lidar: sh.lidar.clone(),
            map: cfg.map.clone(),
            robot: cfg.robot.clone(),
            noise: cfg.noise,
            mode: cfg.control,
            seed: crate::seeds::simulation(seed),
            keep_scans: false,
        };
        let mut sim = Sim::<D>::new(&world, sim_cfg)?;
        sim.map.track_above(cfg.map.cuboid, cfg.policy.occupied_threshold);
        sim.map.log_changes();
        let (heat, upper) = heatmaps(cfg, &sim.stats.spec)?;
        let view = GroundView::new(&sim.map, &sim.stats, cfg);
        let cell = crate::grid::projection_cell(&view.spec, [sim.pose.x, sim.pose.y])
            .ok_or_else(|| Error::input("the world's start lies outside its grid"))?;
        // Start at the cell's centre, so that every step moves between centres.
        let c = view.spec.centre(cell);
        sim.pose.x = c[0];
        sim.pose.y = c[1];
        sylva_core::phases::stop(Phase::Reset, started);
        sim.scan();
        self.ep = Some(Episode {
            sim,
            heat,
            upper,
            view,
            cell,
            step: 0,
            done: false,
            ret: 0.0,
            asset,
            world_seed,
            trail: vec![cell],
            collision: false,
            refused: Default::default(),
            revisit: None,
        });
        self.refresh();
        if cfg.reward.revisit < 1.0 && cfg.task == TaskKind::Quality {
            let e = self.ep.as_mut().unwrap();
            let layers = if cfg.reward.all_layers { &e.upper[..] } else { &[] };
            let values: Vec<f32> =
                std::iter::once(&e.heat).chain(layers).flat_map(|h| h.values()).copied().collect();
            let rises = vec![0; values.len()];
            e.revisit = Some((values, rises));
        }
        self.observe(obs);
        Ok(self.info())
    }

    fn step_into(&mut self, action: usize, obs: &mut [f32]) -> Result<Transition> {
        if action >= N_ACTIONS {
            return Err(Error::input(format!("action {action} is out of range (allowed 0..{N_ACTIONS})")));
        }
        match &self.ep {
            None => return Err(Error::input("step before reset")),
            Some(e) if e.done => return Err(Error::input("step after the episode ended: call reset")),
            _ => {}
        }
        let before = self.measure();
        let allowed = self.action_mask()[action];
        let target = if action == 0 { None } else { self.target(action) };
        let sh = self.shared.clone();
        let cfg = &sh.cfg;
        // The move's samples, every `teleport_step` along the segment between cell centres.
        let mut collision = !allowed;
        let mut samples = Vec::new();
        if let (true, Some(t)) = (allowed, target) {
            let e = self.ep.as_ref().unwrap();
            let from = [e.sim.pose.x, e.sim.pose.y];
            let to = e.view.spec.centre(t);
            let len = crate::robot::husky::dist(from, to);
            let n = (len / cfg.robot.teleport_step).ceil().max(1.0) as usize;
            samples = (1..=n)
                .map(|s| {
                    let f = s as f32 / n as f32;
                    [from[0] + f * (to[0] - from[0]), from[1] + f * (to[1] - from[1])]
                })
                .collect();
            collision = !samples.iter().all(|&p| self.clear(p));
        }
        {
            let e = self.ep.as_mut().unwrap();
            e.collision = collision;
            if collision && action != 0 {
                e.refused.insert((e.cell, action as u8));
            }
            match (collision, target) {
                (false, Some(t)) if action != 0 => {
                    match cfg.control {
                        Mode::Teleport => samples.iter().for_each(|&p| e.sim.teleport(p)),
                        Mode::Husky => {
                            let from = [e.sim.pose.x, e.sim.pose.y];
                            e.sim.drive(vec![from, *samples.last().unwrap()]);
                        }
                    }
                    e.cell =
                        crate::grid::projection_cell(&e.view.spec, [e.sim.pose.x, e.sim.pose.y]).unwrap_or(t);
                }
                // Standing still (a stay or a refused move), the lidar scans once.
                _ => e.sim.scan(),
            }
            e.step += 1;
            let c = e.cell;
            e.trail.push(c);
        }
        timed(Phase::Heatmap, || self.refresh());
        let r = &cfg.reward;
        let gain = self.gain(before);
        let e = self.ep.as_mut().unwrap();
        let weight = if r.remaining_weight {
            (cfg.max_steps.saturating_sub(e.step) + 1) as f64 / cfg.max_steps as f64
        } else {
            1.0
        };
        let mut reward = r.scale * gain * weight - r.time_cost;
        if action == 0 {
            reward -= r.stay_penalty;
        }
        if collision {
            reward -= r.collision_penalty;
        }
        e.ret += reward;
        let terminated = e.view.discovered() >= cfg.stop_discovered;
        let truncated = !terminated && e.step >= cfg.max_steps;
        e.done = terminated || truncated;
        timed(Phase::Observation, || self.observe(obs));
        Ok(Transition { reward, terminated, truncated, info: self.info() })
    }

    fn render(&self) -> image::RgbImage {
        super::render::render(self)
    }
}

/// An env of either dimension, chosen by the task's `dims`.
pub enum AnyEnv {
    /// A 2D env.
    D2(ExploreEnv<2>),
    /// A 3D env.
    D3(ExploreEnv<3>),
}

macro_rules! each {
    ($s:expr, $e:ident => $body:expr) => {
        match $s {
            AnyEnv::D2($e) => $body,
            AnyEnv::D3($e) => $body,
        }
    };
}

impl AnyEnv {
    /// The env of the task's dimension; errors as `ExploreEnv::new`.
    pub fn new(shared: Arc<TaskShared>) -> Result<AnyEnv> {
        Ok(if shared.cfg.dims == 2 {
            AnyEnv::D2(ExploreEnv::new(shared)?)
        } else {
            AnyEnv::D3(ExploreEnv::new(shared)?)
        })
    }

    /// The env as its dimension's type: an error naming both dimensions when the env is of the
    /// other one (an agent or a planner of `D`-dimensional episodes given this env).
    pub fn get<const D: usize>(&self) -> Result<&ExploreEnv<D>> {
        let (any, dims): (&dyn std::any::Any, usize) = match self {
            AnyEnv::D2(e) => (e, 2),
            AnyEnv::D3(e) => (e, 3),
        };
        any.downcast_ref().ok_or_else(|| {
            Error::input(format!("a {D}D agent cannot act in a {dims}D env: the task has dims = {dims}"))
        })
    }

    /// The task data shared with the other envs.
    pub fn shared(&self) -> &Arc<TaskShared> {
        match self {
            AnyEnv::D2(e) => &e.shared,
            AnyEnv::D3(e) => &e.shared,
        }
    }

    /// Lidar scans of the episode in progress (its reset's first scan included; 0 before the
    /// first reset).
    pub fn episode_scans(&self) -> usize {
        each!(self, e => e.ep.as_ref().map_or(0, |ep| ep.sim.trajectory.len()))
    }

    /// Q (eq 6.5) of the current episode's map against the ground truth, measured now (None
    /// before the first reset).
    pub fn measure_q(&self) -> Option<f64> {
        timed(Phase::EpisodeQ, || {
            each!(self, e => {
                let (gt, mut t) = e.q_tracker()?;
                let sim = &e.ep.as_ref()?.sim;
                Some(t.update(&sim.map, &sim.stats, &gt).q)
            })
        })
    }
}

impl Env for AnyEnv {
    fn action_space(&self) -> Discrete {
        each!(self, e => e.action_space())
    }
    fn observation_space(&self) -> BoxSpace {
        each!(self, e => e.observation_space())
    }
    fn reset_into(&mut self, seed: Option<u64>, options: &ResetOptions, obs: &mut [f32]) -> Result<Info> {
        each!(self, e => e.reset_into(seed, options, obs))
    }
    fn step_into(&mut self, action: usize, obs: &mut [f32]) -> Result<Transition> {
        each!(self, e => e.step_into(action, obs))
    }
    fn render(&self) -> image::RgbImage {
        each!(self, e => e.render())
    }
}

/// What an observation is made of besides the robot's cell and the step: the 1 m ground view,
/// the heatmaps and the statistics (an episode's, or a saved map's: `rl::saved`).
pub(crate) struct Observed<'a, const D: usize> {
    pub(crate) view: &'a GroundView,
    pub(crate) heat: &'a Heatmap,
    pub(crate) upper: &'a [Heatmap],
    pub(crate) stats: &'a ViewpointStats<D>,
}

/// The observation (SPEC §10; C × H × W, row = x index, column = y index) of the robot at
/// `cell` after `step` steps.
pub(crate) fn write_observation<const D: usize>(
    shared: &TaskShared,
    o: &Observed<'_, D>,
    cell: [usize; 2],
    step: usize,
    out: &mut [f32],
) {
    let n = o.view.spec.len();
    assert_eq!(out.len(), shared.cfg.channels() * n, "observation buffer size");
    out[..n].copy_from_slice(o.heat.values());
    for (v, c) in out[n..2 * n].iter_mut().zip(&o.view.cells) {
        *v = match c {
            Cell::Free => 0.0,
            Cell::Unknown => 0.5,
            Cell::Occupied => 1.0,
        };
    }
    out[2 * n..3 * n].fill(0.0);
    out[2 * n + o.view.spec.linear(cell)] = 1.0;
    let mut next = 3 * n;
    if shared.cfg.observation.stat_channels {
        let stats = &o.stats;
        let ln_max = (1.0 + shared.cfg.observation.n_obs_max).ln();
        let range = shared.lidar.max_range;
        for c in 0..n {
            let [i, j] = o.view.spec.unlinear(c);
            let sc: [usize; D] = std::array::from_fn(|a| [i, j, 0][a]);
            let s = stats.get(stats.spec.linear(sc));
            out[3 * n + c] = ((1.0 + s.n_obs as f32).ln() / ln_max).min(1.0);
            out[4 * n + c] = if s.r_min.is_finite() { (s.r_min / range).min(1.0) } else { 1.0 };
            out[5 * n + c] = s.n_omega as f32 / 32.0;
            out[6 * n + c] = s.sigma_theta.clamp(0.0, 1.0);
        }
        next += 4 * n;
    }
    if shared.cfg.observation.layer_channels {
        for h in o.upper {
            out[next..next + n].copy_from_slice(h.values());
            next += n;
        }
    }
    if shared.cfg.observation.time_channel {
        out[next..next + n].fill((step as f32 / shared.cfg.max_steps as f32).min(1.0));
        next += n;
    }
    if shared.cfg.observation.frontier_channel {
        let cm = crate::goal::costmap::Costmap { spec: o.view.spec, cells: o.view.cells.clone() };
        let dist = cm.bfs_from((0..n).filter(|&i| cm.is_frontier(i)));
        let side = o.view.spec.shape[0].max(o.view.spec.shape[1]) as f32;
        for ((o, &d), c) in out[next..next + n].iter_mut().zip(&dist).zip(&cm.cells) {
            *o = if *c == Cell::Free && d != u32::MAX { (d as f32 / side).min(1.0) } else { 1.0 };
        }
    }
}

/// The cell move `a` (1..=8) leads to from `cell` on the 1 m grid `spec`, if inside it.
pub(crate) fn move_target(spec: &GridSpec<2>, cell: [usize; 2], a: usize) -> Option<[usize; 2]> {
    let (di, dj) = NEIGHBOURS8[a - 1];
    let (x, y) = (cell[0] as i64 + di, cell[1] as i64 + dj);
    let [nx, ny] = spec.shape.map(|v| v as i64);
    (x >= 0 && y >= 0 && x < nx && y < ny).then_some([x as usize, y as usize])
}

/// The ground heatmap and, when the task observes or rewards them (3D), those of the cuboid
/// layers above it, over the statistics grid `stats`; errors when its layers are not the task's.
pub(crate) fn heatmaps<const D: usize>(
    cfg: &TaskConfig,
    stats: &GridSpec<D>,
) -> Result<(Heatmap, Vec<Heatmap>)> {
    let upper = if D == 3 && (cfg.reward.all_layers || cfg.observation.layer_channels) {
        let layers = stats.shape[D - 1];
        if layers != cfg.layers() {
            return Err(Error::input(format!(
                "the statistics grid has {layers} cuboid layers, the task's map height {} m gives {}",
                cfg.map.height,
                cfg.layers()
            )));
        }
        (1..layers).map(|k| Heatmap::new_layer(stats, k)).collect()
    } else {
        Vec::new()
    };
    Ok((Heatmap::new(stats), upper))
}

/// Bring the ground view and the heatmaps up to date with `map` and `stats` (after a scan, or
/// once for a saved map).
pub(crate) fn refresh<const D: usize>(
    shared: &TaskShared,
    view: &mut GroundView,
    (heat, upper): (&mut Heatmap, &mut [Heatmap]),
    map: &mut OccupancyMap<D>,
    stats: &ViewpointStats<D>,
) {
    view.update(map);
    for h in std::iter::once(heat).chain(upper) {
        h.update(&shared.predictor, stats, map, shared.cfg.policy.occupied_threshold, shared.lidar.max_range);
    }
}
