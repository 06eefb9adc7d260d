//! Recorded states (`sylva eval --task … --record N --record-states T,…`): at step T of a
//! recorded episode, the robot's map folder as the env holds it before the policy acts —
//! `map.npy`, `grid.json`, `stats.csv` (the schemas of `sylva simulate`'s), and `state.json`
//! with the pose, the step, the task, the action the policy took and the previous
//! observations' actions, the observations themselves in `history.npy` ([n·C, H, W], the n
//! observations' channels one after another) — what `sylva plan`
//! reads to take the same decision again.

use serde::{Deserialize, Serialize};
use std::path::Path;
use sylva_env::error::{Error, Result};
use sylva_env::io::{write_json, write_npy};
use sylva_env::rl::Episode;
use sylva_env::stats::CellStats;

/// Observations before the recorded step kept in `history.npy` (enough for policies that
/// stack up to this many frames and one more).
pub const HISTORY: usize = 4;

/// `state.json`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct StateFile {
    /// Always `sylva-state`.
    pub format: String,
    /// The policy that played (the `policy` column's name).
    pub policy: String,
    /// The env seed of the episode (`seeds::eval_episode` of its seed and index).
    pub env_seed: u64,
    /// The step recorded: the policy's decision at this step is `action`.
    pub step: usize,
    /// The robot's pose: x, y (metres, the map frame) and yaw (radians).
    pub pose: [f32; 3],
    /// Its 1 m cell.
    pub cell: [usize; 2],
    /// The action the policy took at `step`.
    pub action: usize,
    /// The task the policy played (its TOML, observation included).
    pub task_config: String,
    /// The actions taken after each observation of `history.npy` (the last one led to the
    /// recorded step's observation).
    pub history_actions: Vec<usize>,
}

/// One state being recorded.
pub(crate) struct Captured {
    file: StateFile,
    probs: Vec<f32>,
    grid: serde_json::Value,
    stats: Vec<([usize; 3], CellStats)>,
    history: Vec<f32>,
    obs_shape: Vec<usize>,
}

impl Captured {
    /// The state of episode `ep` now (before the policy acts), with `history`: the earlier
    /// observations and the action after each, oldest first.
    pub(crate) fn new<const D: usize>(
        ep: &Episode<D>,
        policy: &str,
        env_seed: u64,
        task_config: String,
        cuboid: usize,
        history: &[(Vec<f32>, usize)],
        obs_shape: Vec<usize>,
    ) -> Captured {
        let sim = ep.sim();
        let stats = ep.stats();
        let rows = sylva_env::mapfiles::stats_rows(stats, sim.cfg.lidar.max_range);
        Captured {
            file: StateFile {
                format: "sylva-state".into(),
                policy: policy.into(),
                env_seed,
                step: ep.step(),
                pose: [sim.pose.x, sim.pose.y, sim.pose.yaw],
                cell: *ep.trail().last().expect("a trail"),
                action: 0,
                task_config,
                history_actions: history.iter().map(|h| h.1).collect(),
            },
            probs: ep.map().probabilities(),
            grid: sylva_env::mapfiles::grid_json(&ep.map().spec, cuboid),
            stats: rows,
            history: history.iter().flat_map(|h| h.0.iter().copied()).collect(),
            obs_shape,
        }
    }

    /// The step recorded.
    pub(crate) fn step(&self) -> usize {
        self.file.step
    }

    /// Note the action the policy took.
    pub(crate) fn took(&mut self, action: usize) {
        self.file.action = action;
    }

    /// Write the folder `dir` (created; it must not exist, or be empty).
    pub(crate) fn save(&self, dir: &Path, map_shape: &[usize]) -> Result<()> {
        let out = sylva_env::io::OutDir::create(dir, false)?;
        write_npy(&out.path("map.npy"), map_shape, &self.probs)?;
        write_json(&out.path("grid.json"), &self.grid)?;
        sylva_env::mapfiles::write_stats_rows(&out.path("stats.csv"), &self.stats)?;
        // 3D, [n·C, H, W]: the n observations' channels one after another.
        let n = self.file.history_actions.len();
        let shape = vec![n * self.obs_shape[0], self.obs_shape[1], self.obs_shape[2]];
        write_npy(&out.path("history.npy"), &shape, &self.history)?;
        let json = serde_json::to_value(&self.file).map_err(|e| Error::input(format!("state.json: {e}")))?;
        write_json(&out.path("state.json"), &json)?;
        out.commit().map(|_| ())
    }
}

/// Read `dir/state.json` (a recorded state), if the folder has one.
pub fn read_state(dir: &Path) -> Result<Option<StateFile>> {
    let p = dir.join("state.json");
    if !p.exists() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&p).map_err(|e| Error::user_io(&p, e))?;
    let s: StateFile =
        serde_json::from_str(&text).map_err(|e| Error::input(format!("{}: {e}", p.display())))?;
    if s.format != "sylva-state" || s.history_actions.len() > HISTORY {
        return Err(Error::input(format!(
            "{}: expected format `sylva-state` with at most {HISTORY} history actions",
            p.display()
        )));
    }
    Ok(Some(s))
}
