//! `rh-nbv`: the receding-horizon next-best-view planner (Bircher et al., ICRA 2016; SPEC §9).
//! A rapidly-exploring random tree grows from the robot through its known free ground (the
//! inflated costmap), each node's gain the unknown map volume the lidar would see from there;
//! a node's score is its parent's plus its gain × exp(−λ · path length), so a branch scores
//! Σ gain(n)·exp(−λ·cost(n)). The robot executes the first edge of the best branch, and the
//! next tree starts from the rest of that branch (receding horizon). As in the `nbvplanner`
//! package, the tree is a plain RRT (each node joined to its nearest), the root scores 0, and
//! the exploration ends when no node of a full tree has any gain.

use super::rrt::{RrtConfig, Tree, sample};
use super::{Decision, Policy, PolicyKind, View};
use crate::error::{Result, check_range};
use crate::grid::{OccupancyMap, layer_at, traverse};
use crate::sensor::Lidar;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// `[policy.rh_nbv]`: the planner's parameters (configs/planners/rh-nbv.toml, cited there).
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RhNbvConfig {
    /// λ of the score Σ gain(n)·exp(−λ·cost(n)), 1/m.
    pub lambda: f64,
    /// The tree's edge length, m; one edge is executed per decision.
    pub extension_range: f64,
    /// The tree grows to at least this many nodes, and on until one has a gain (N_max^T).
    pub min_nodes: usize,
    /// No gain after this many nodes ends the exploration (N_TOL).
    pub max_nodes: usize,
    /// Range of a node's gain, m (without it: the lidar's mapping range).
    pub gain_range: Option<f32>,
    /// In 3D, only the unknown voxels below this height (m, map frame: the ground at 0) count
    /// towards a node's gain, as nbvplanner counts only its exploration box (`bbx/maxZ`);
    /// without it or above the map, every voxel of the map.
    pub gain_max_z: Option<f32>,
    /// Azimuths cast per lidar channel for a node's gain.
    pub gain_azimuths: usize,
    /// Spacing of the collision checks along an edge, m.
    pub check_step: f64,
}

impl crate::config::Preset for RhNbvConfig {
    const KIND: &'static str = "planners";
    const NAME: &'static str = "rh-nbv";
}

impl Default for RhNbvConfig {
    fn default() -> Self {
        crate::config::Preset::preset()
    }
}

impl crate::config::Validate for RhNbvConfig {
    /// Every parameter in its range: a one-line error naming `file` and the key otherwise.
    fn validate(&self, file: &str) -> Result<()> {
        let k = |key: &str| format!("policy.rh_nbv.{key}");
        check_range(file, &k("lambda"), self.lambda, 0.0, 100.0)?;
        check_range(file, &k("extension_range"), self.extension_range, 0.05, 100.0)?;
        check_range(file, &k("min_nodes"), self.min_nodes, 1, 100_000)?;
        check_range(file, &k("max_nodes"), self.max_nodes, self.min_nodes, 1_000_000)?;
        if let Some(r) = self.gain_range {
            check_range(file, &k("gain_range"), r, 0.1, 1000.0)?;
        }
        if let Some(z) = self.gain_max_z {
            check_range(file, &k("gain_max_z"), z, 0.01, 1000.0)?;
        }
        check_range(file, &k("gain_azimuths"), self.gain_azimuths, 4, 4096)?;
        check_range(file, &k("check_step"), self.check_step, 1e-3, self.extension_range)
    }
}

impl RhNbvConfig {
    /// The tree's RRT settings: edges of `extension_range`, no rewiring.
    fn rrt(&self) -> RrtConfig {
        RrtConfig { samples: 0, step: self.extension_range, gamma: 1.0, check_step: self.check_step }
    }
}

/// Extension attempts per node of `max_nodes` before a boxed-in robot gives up.
const ATTEMPTS_PER_NODE: usize = 20;

/// The receding-horizon planner: its random stream and the rest of the last best branch.
pub struct RhNbv {
    rng: ChaCha8Rng,
    /// The best branch's nodes after its first edge, root side first.
    memory: Vec<[f64; 2]>,
}

impl RhNbv {
    /// A planner whose samples are seeded by `seed`.
    pub fn new(seed: u64) -> RhNbv {
        RhNbv { rng: ChaCha8Rng::seed_from_u64(seed), memory: Vec::new() }
    }
}

/// The best branch of one planning round.
#[derive(Clone, Debug, PartialEq)]
pub struct ScoredTree {
    /// The tree.
    pub tree: Tree,
    /// Each node's score: its parent's plus its gain × exp(−λ · its path length).
    pub score: Vec<f64>,
    /// The node of the highest score (the root when no node has a gain).
    pub best: usize,
}

impl ScoredTree {
    /// The best branch's points from the root.
    pub fn branch(&self) -> Vec<[f64; 2]> {
        self.tree.path(self.best)
    }
}

/// Grow the tree from the robot, the `memory` branch first, and score it (SPEC §9): the
/// nbvplanner loop, with the gains of each batch of new nodes computed in parallel (the same
/// tree and scores for any thread count; the tree may hold up to `min_nodes` more nodes than
/// the one-at-a-time loop would).
pub fn plan<const D: usize>(
    view: &View<'_, D>,
    memory: &[[f64; 2]],
    rng: &mut ChaCha8Rng,
    gain: impl Fn([f32; 2]) -> f64 + Sync,
) -> ScoredTree {
    let cfg = &view.cfg.rh_nbv;
    let rrt = cfg.rrt();
    let free = |p: [f64; 2]| view.is_free(p);
    let mut tree = Tree::new([view.robot[0] as f64, view.robot[1] as f64]);
    let mut score = vec![0.0f64];
    for &p in memory {
        tree.extend(p, &free, &rrt, false);
    }
    let (lo, hi) = view.ground_box();
    let mut attempts = 0usize;
    loop {
        // Score the new nodes: a node's parent comes before it, so one pass in order.
        let fresh = score.len()..tree.nodes.len();
        let gains: Vec<f64> =
            tree.nodes[fresh.clone()].par_iter().map(|n| gain([n.p[0] as f32, n.p[1] as f32])).collect();
        for (i, g) in fresh.zip(gains) {
            let n = &tree.nodes[i];
            let parent = n.parent.expect("only the root has no parent");
            score.push(score[parent] + g * (-cfg.lambda * n.cost).exp());
        }
        let nodes = tree.nodes.len() - 1;
        let found = score.iter().any(|&s| s > 0.0);
        if (nodes >= cfg.min_nodes && found)
            || nodes >= cfg.max_nodes
            || attempts >= ATTEMPTS_PER_NODE * cfg.max_nodes
        {
            break;
        }
        let target =
            if nodes < cfg.min_nodes { cfg.min_nodes } else { nodes + cfg.min_nodes }.min(cfg.max_nodes);
        while tree.nodes.len() - 1 < target && attempts < ATTEMPTS_PER_NODE * cfg.max_nodes {
            attempts += 1;
            tree.extend(sample(lo, hi, rng), &free, &rrt, false);
        }
    }
    // The highest score; ties keep the lower index.
    let best = (1..score.len()).fold(0, |b, i| if score[i] > score[b] { i } else { b });
    ScoredTree { tree, score, best }
}

/// The unknown volume (m³ in 3D, m² in 2D) the lidar sees from ground position `p` (SPEC §9):
/// `dirs` cast from the sensor origin to `range` through the map, each stopping at its first
/// voxel above `tq`, the distinct never-observed voxels they cross counted — in 3D only those
/// whose layer lies below `max_z` (`f32::INFINITY`: all). (nbvplanner tests
/// every voxel of a camera frustum with a ray of its own; for a 360° lidar of 20 m that is
/// millions of voxels a node, so the lidar's own beams, fewer azimuths, stand in.)
pub fn unknown_volume<const D: usize>(
    map: &OccupancyMap<D>,
    p: [f32; 2],
    sensor_z: f32,
    dirs: &[[f32; 3]],
    range: f32,
    tq: i32,
    max_z: f32,
) -> f64 {
    let o: [f32; D] = std::array::from_fn(|a| if a < 2 { p[a] } else { sensor_z });
    // The first layer not counted (all of them: the map's top), and its height.
    let k_max = if D < 3 { usize::MAX } else { layer_at(&map.spec, max_z) };
    let top = if D < 3 { f32::INFINITY } else { map.spec.origin[2] + k_max as f32 * map.spec.res };
    SEEN.with_borrow_mut(|seen| {
        // One bit per voxel, the words set listed to clear them after.
        seen.bits.resize(map.spec.len().div_ceil(64), 0);
        let mut count = 0usize;
        for d in dirs {
            // A rising beam counts nothing once above the counted layers: it ends there.
            let r = if d[2] > 0.0 { range.min(((top - sensor_z) / d[2]).max(0.0)) } else { range };
            let e: [f32; D] = std::array::from_fn(|a| o[a] + r * d[a]);
            traverse(&map.spec, o, e, |lin, cell, _| match map.observed_at(cell) {
                Some(l) => l <= tq,
                None => {
                    let (w, b) = (lin / 64, 1u64 << (lin % 64));
                    if cell.get(2).is_none_or(|&k| k < k_max) && seen.bits[w] & b == 0 {
                        if seen.bits[w] == 0 {
                            seen.words.push(w);
                        }
                        seen.bits[w] |= b;
                        count += 1;
                    }
                    true
                }
            });
        }
        for w in seen.words.drain(..) {
            seen.bits[w] = 0;
        }
        count as f64 * (map.spec.res as f64).powi(D as i32)
    })
}

/// A thread's scratch of `unknown_volume`: the voxels counted, as bits, and the words set.
#[derive(Default)]
struct Seen {
    bits: Vec<u64>,
    words: Vec<usize>,
}

thread_local! {
    static SEEN: std::cell::RefCell<Seen> = std::cell::RefCell::new(Seen::default());
}

/// The lidar's beam directions for the gain: its channels, `azimuths` each.
pub fn gain_dirs(lidar: &crate::sensor::LidarConfig, azimuths: usize) -> Vec<[f32; 3]> {
    Lidar::new(crate::sensor::LidarConfig { azimuth_samples: azimuths, ..lidar.clone() }).dirs().to_vec()
}

impl<const D: usize> Policy<D> for RhNbv {
    fn kind(&self) -> PolicyKind {
        PolicyKind::RhNbv
    }

    fn choose(&mut self, view: &View<'_, D>) -> Option<Decision> {
        let cfg = &view.cfg.rh_nbv;
        let dirs = gain_dirs(view.lidar, cfg.gain_azimuths);
        let range = cfg.gain_range.unwrap_or(view.lidar.max_range);
        let max_z = cfg.gain_max_z.unwrap_or(f32::INFINITY);
        let tq = OccupancyMap::<D>::quantize(view.cfg.occupied_threshold);
        let memory = std::mem::take(&mut self.memory);
        let plan = plan(view, &memory, &mut self.rng, |p| {
            unknown_volume(view.map, p, view.sensor_z, &dirs, range, tq, max_z)
        });
        if plan.best == 0 {
            // No gain anywhere in a full tree: the planner's end of the exploration.
            return None;
        }
        // The first edge; in a 1 m grid world, on along the branch until it leaves the robot's
        // cell (a move of the RL task).
        let rest = &plan.branch()[1..];
        let j = view.first_off_robot_cell(rest).unwrap_or(rest.len() - 1);
        self.memory = rest[j + 1..].to_vec();
        view.decision_at(rest[j], plan.score[plan.best], plan.tree.nodes.len() - 1)
    }
}
