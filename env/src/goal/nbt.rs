//! `nbt-<stat>`: the next-best-trajectory statistics policies (thesis §6.4.4, SPEC §9). An
//! RRT* (Karaman & Frazzoli 2011) grows over the known free ground around the robot; the
//! viewpoints of the path to a node are the nodes along it, and its utility is E\[I\] (eq 6.2)
//! over every cuboid they see, each cuboid's statistics predicted after all of its views (eq
//! 6.1's surprisal, or Δ predicted quality), less α times the path's length over
//! `search_range` (eq 6.3–6.4, the one-step policies' trade). The robot follows the best path,
//! one viewpoint per decision, and replans every `replan_every` decisions, at the path's end,
//! or when its next viewpoint is no longer known free.

use super::nbv::{Blocker, arc_bits, blocker_cells, for_each_visible, origin, stat_gain};
use super::rrt::{RrtConfig, Tree, sample};
use super::{Aggregate, Decision, Policy, PolicyKind, Stat, View};
use crate::error::Result;
use crate::grid::OccupancyMap;
use crate::stats::{CellStats, sector};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// `[policy.nbt]`: the planner's parameters (configs/planners/nbt.toml).
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct NbtConfig {
    /// RRT* samples of the square of side 2·`search_range` around the robot.
    pub samples: usize,
    /// RRT*'s steering length η, m: the spacing of the viewpoints.
    pub step: f64,
    /// γ of RRT*'s rewiring radius.
    pub gamma: f64,
    /// Spacing of the collision checks along an edge, m.
    pub check_step: f64,
    /// How each statistic's path utility aggregates the gains of the cuboids its viewpoints
    /// see (the one-step policies' `policy.aggregate` does not apply here).
    pub aggregate: PerStat<Aggregate>,
    /// Decisions between replans.
    pub replan_every: usize,
}

/// One value per statistic of the `nbt-<stat>` policies.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct PerStat<T> {
    /// `nbt-nobs`.
    pub nobs: T,
    /// `nbt-rmin`.
    pub rmin: T,
    /// `nbt-nomega`.
    pub nomega: T,
    /// `nbt-sigma`.
    pub sigma: T,
    /// `nbt-quality`.
    pub quality: T,
}

impl<T: Copy> PerStat<T> {
    /// The value for `stat`.
    pub fn of(&self, stat: Stat) -> T {
        match stat {
            Stat::NObs => self.nobs,
            Stat::RMin => self.rmin,
            Stat::NOmega => self.nomega,
            Stat::Sigma => self.sigma,
            Stat::Quality => self.quality,
        }
    }

    /// Every statistic set to `v`.
    pub fn all(v: T) -> PerStat<T> {
        PerStat { nobs: v, rmin: v, nomega: v, sigma: v, quality: v }
    }
}

impl crate::config::Preset for NbtConfig {
    const KIND: &'static str = "planners";
    const NAME: &'static str = "nbt";
}

impl Default for NbtConfig {
    fn default() -> Self {
        crate::config::Preset::preset()
    }
}

impl crate::config::Validate for NbtConfig {
    /// Every parameter in its range: a one-line error naming `file` and the key otherwise.
    fn validate(&self, file: &str) -> Result<()> {
        self.rrt().validate(file, "policy.nbt")?;
        crate::error::check_range(file, "policy.nbt.replan_every", self.replan_every, 1, 10_000)
    }
}

impl NbtConfig {
    /// The RRT* settings.
    pub fn rrt(&self) -> RrtConfig {
        RrtConfig { samples: self.samples, step: self.step, gamma: self.gamma, check_step: self.check_step }
    }
}

/// A next-best-trajectory policy: its statistic, random stream and the path it follows.
pub struct Nbt {
    stat: Stat,
    rng: ChaCha8Rng,
    /// The viewpoints still ahead on the path.
    path: VecDeque<[f64; 2]>,
    /// The path's utility, and the tree's size when it was planned.
    utility: f64,
    nodes: usize,
    /// Decisions since the last replan.
    since: usize,
}

impl Nbt {
    /// The policy for `stat`, its samples seeded by `seed`.
    pub fn new(stat: Stat, seed: u64) -> Nbt {
        Nbt {
            stat,
            rng: ChaCha8Rng::seed_from_u64(seed),
            path: VecDeque::new(),
            utility: 0.0,
            nodes: 0,
            since: 0,
        }
    }
}

/// What a cuboid's views along a path add to its statistics.
#[derive(Clone, Copy, Debug)]
struct Added<const D: usize> {
    /// Views.
    m: u32,
    /// The closest of them, m.
    r: f32,
    /// Azimuth sectors swept (each view's arc from its parent's sector, eq 5.3).
    bits: u32,
    /// Σ of the unit vectors towards them (eq 5.5).
    sum: [f32; D],
}

impl<const D: usize> Default for Added<D> {
    fn default() -> Self {
        Added { m: 0, r: f32::INFINITY, bits: 0, sum: [0.0; D] }
    }
}

/// A cuboid's statistics now (r_min of a never-seen one: the sensor range), with the two parts
/// of them the predictions add to.
#[derive(Clone, Copy, Debug)]
struct Base<const D: usize> {
    s0: CellStats,
    sum_u: [f32; D],
    omega: u32,
}

impl<const D: usize> Base<D> {
    fn of(stats: &crate::stats::ViewpointStats<D>, i: usize, max_range: f32) -> Base<D> {
        let s0 = stats.get(i);
        let r_min = if s0.r_min.is_finite() { s0.r_min } else { max_range };
        Base { s0: CellStats { r_min, ..s0 }, sum_u: stats.sum_u(i), omega: stats.omega_bits(i) }
    }

    /// The statistics predicted after the views `a`: `nbv::predicted` for any number of views.
    fn after(&self, a: &Added<D>) -> CellStats {
        let k = self.s0.n_obs + a.m;
        let len = (0..D).map(|d| (self.sum_u[d] + a.sum[d]).powi(2)).sum::<f32>().sqrt();
        CellStats {
            n_obs: k,
            r_min: self.s0.r_min.min(a.r),
            n_omega: (self.omega | a.bits).count_ones(),
            sigma_theta: if k <= 1 { 0.0 } else { (1.0 - len / k as f32).max(0.0) },
        }
    }
}

/// The utility of the path to every node of `tree` (SPEC §9; the root: −∞): one depth-first
/// walk adds each node's views to the cuboids it sees on the way down and takes them back on
/// the way up, so every node's visibility is computed once.
pub fn path_utilities<const D: usize>(view: &View<'_, D>, stat: Stat, tree: &Tree) -> Vec<f64> {
    let cfg = view.cfg;
    let g = &view.stats.spec;
    let blockers: Vec<Blocker<D>> = blocker_cells(view.map, g, cfg.occupied_threshold);
    let tq = OccupancyMap::<D>::quantize(cfg.occupied_threshold);
    let at = |p: [f64; 2]| -> [f32; D] { origin([p[0] as f32, p[1] as f32], view.sensor_z) };
    let visible: Vec<Vec<(u32, [f32; D])>> = tree.nodes[1..]
        .par_iter()
        .map(|n| {
            let mut v = Vec::new();
            for_each_visible(view.map, g, at(n.p), cfg.sensor_range, tq, &blockers, |i, c| {
                v.push((i as u32, c))
            });
            v
        })
        .collect();
    let sectors = matches!(stat, Stat::NOmega | Stat::Quality);
    let base: Vec<Base<D>> = (0..g.len()).map(|i| Base::of(view.stats, i, cfg.sensor_range)).collect();
    let mut added = vec![Added::<D>::default(); g.len()];
    let mut current = vec![0.0f64; g.len()];
    let (mut total, mut seen) = (0.0f64, 0usize);
    let mut undo: Vec<(u32, Added<D>, f64)> = Vec::new();
    let mut utility = vec![f64::NEG_INFINITY; tree.nodes.len()];
    // (node, undo length at its entry; usize::MAX: entering).
    let mut stack = vec![(0usize, usize::MAX)];
    while let Some((k, mark)) = stack.pop() {
        if mark != usize::MAX {
            while undo.len() > mark {
                let (i, old, g_old) = undo.pop().expect("above the mark");
                let i = i as usize;
                if old.m == 0 {
                    seen -= 1;
                }
                total += g_old - current[i];
                (added[i], current[i]) = (old, g_old);
            }
            continue;
        }
        stack.push((k, undo.len()));
        if k != 0 {
            let node = &tree.nodes[k];
            let o = at(node.p);
            let from = tree.nodes[node.parent.expect("not the root")].p;
            for &(i, c) in &visible[k - 1] {
                let i = i as usize;
                undo.push((i as u32, added[i], current[i]));
                let a = &mut added[i];
                if a.m == 0 {
                    seen += 1;
                }
                a.m += 1;
                let v: [f32; D] = std::array::from_fn(|d| o[d] - c[d]);
                let r = v.iter().map(|x| x * x).sum::<f32>().sqrt();
                a.r = a.r.min(r);
                if r > 0.0 {
                    for d in 0..D {
                        a.sum[d] += v[d] / r;
                    }
                }
                if sectors {
                    let before = sector(from[0] as f32 - c[0], from[1] as f32 - c[1]);
                    a.bits |= arc_bits(before, sector(v[0], v[1]));
                }
                let b = &base[i];
                let gain = stat_gain(cfg, view.predictor, stat, &b.s0, &b.after(a), blockers[i].is_some());
                total += gain - current[i];
                current[i] = gain;
            }
            let e = match cfg.nbt.aggregate.of(stat) {
                Aggregate::Sum => total,
                Aggregate::Mean if seen == 0 => 0.0,
                Aggregate::Mean => total / seen as f64,
            };
            utility[k] = e - cfg.alpha * node.cost / cfg.search_range as f64;
        }
        for &child in tree.children(k).iter().rev() {
            stack.push((child, usize::MAX));
        }
    }
    utility
}

/// The RRT* of a replanning decision: from the robot over its known free ground, samples in
/// the square of side 2·`search_range` around it.
pub fn grow<const D: usize>(view: &View<'_, D>, rng: &mut ChaCha8Rng) -> Tree {
    let rrt = view.cfg.nbt.rrt();
    let (lo, hi) = view.ground_box();
    let r = view.cfg.search_range as f64;
    let c = [view.robot[0] as f64, view.robot[1] as f64];
    let lo = [(c[0] - r).max(lo[0]), (c[1] - r).max(lo[1])];
    let hi = [(c[0] + r).min(hi[0]), (c[1] + r).min(hi[1])];
    let free = |p: [f64; 2]| view.is_free(p);
    let mut tree = Tree::new(c);
    for _ in 0..rrt.samples {
        tree.extend(sample(lo, hi, rng), &free, &rrt, true);
    }
    tree
}

impl<const D: usize> Policy<D> for Nbt {
    fn kind(&self) -> PolicyKind {
        PolicyKind::Nbt(self.stat)
    }

    fn choose(&mut self, view: &View<'_, D>) -> Option<Decision> {
        let follow = self.since < view.cfg.nbt.replan_every
            && self.path.front().is_some_and(|&p| view.is_free(p))
            && view.first_off_robot_cell(self.path.make_contiguous()).is_some();
        if follow {
            self.since += 1;
        } else {
            let tree = grow(view, &mut self.rng);
            let utility = path_utilities(view, self.stat, &tree);
            // The best path; ties keep the lower index.
            let best = (1..utility.len()).fold(None, |b: Option<usize>, i| match b {
                Some(j) if utility[j] >= utility[i] => Some(j),
                _ => Some(i),
            })?;
            self.path = tree.path(best).into_iter().skip(1).collect();
            (self.utility, self.nodes, self.since) = (utility[best], tree.nodes.len() - 1, 1);
        }
        let j = view.first_off_robot_cell(self.path.make_contiguous()).unwrap_or(self.path.len() - 1);
        let goal = self.path.drain(..=j).next_back().expect("a path of at least one viewpoint");
        view.decision_at(goal, self.utility, self.nodes)
    }
}
