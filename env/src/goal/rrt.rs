//! RRT* in the plane (Karaman & Frazzoli 2011, "Sampling-based algorithms for optimal motion
//! planning", Algorithm 6): a tree of collision-free straight edges from a start, grown by
//! uniform samples, each new node joined to the neighbour that gives it the shortest path and
//! the neighbours rewired through it when that shortens theirs. Path costs converge to the
//! shortest collision-free path as samples grow. The planners of the receding-horizon and
//! next-best-trajectory policies grow it over the robot's known free ground.
//!
//! Hand-rolled: the tree is small (a replanning decision grows a few hundred to a few thousand
//! nodes), single-threaded (the same tree for any thread count) and needs its rewiring to
//! reach the planners' per-node gains; neighbours are found by a linear scan, which at these
//! sizes costs less than keeping a k-d tree balanced under insertion.

use crate::error::{Result, check_range};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// RRT*'s parameters.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct RrtConfig {
    /// Samples drawn; the tree has at most `samples + 1` nodes.
    pub samples: usize,
    /// The longest edge, m (the steering function's η).
    pub step: f64,
    /// γ of the rewiring radius r(n) = min(γ (ln n / n)^½, η) (Karaman & Frazzoli's
    /// γ_RRT* > 2 (1 + ½)^½ (μ(X_free) / π)^½ makes RRT* asymptotically optimal).
    pub gamma: f64,
    /// Spacing of the collision checks along an edge, m.
    pub check_step: f64,
}

impl Default for RrtConfig {
    fn default() -> Self {
        RrtConfig { samples: 1000, step: 2.0, gamma: 30.0, check_step: 0.1 }
    }
}

impl RrtConfig {
    /// Every parameter in its range: a one-line error naming `file` and the key (in the table
    /// `table`) otherwise.
    pub fn validate(&self, file: &str, table: &str) -> Result<()> {
        check_range(file, &format!("{table}.samples"), self.samples, 1, 1_000_000)?;
        check_range(file, &format!("{table}.step"), self.step, 1e-3, 1e3)?;
        check_range(file, &format!("{table}.gamma"), self.gamma, 1e-3, 1e6)?;
        check_range(file, &format!("{table}.check_step"), self.check_step, 1e-4, self.step)?;
        Ok(())
    }
}

/// One node of the tree: its point, its parent (None for the start) and the length of its path
/// from the start.
#[derive(Clone, Debug, PartialEq)]
pub struct Node {
    /// The point, m.
    pub p: [f64; 2],
    /// The parent's index.
    pub parent: Option<usize>,
    /// Path length from the start, m.
    pub cost: f64,
}

/// An RRT* tree; node 0 is the start.
#[derive(Clone, Debug, PartialEq)]
pub struct Tree {
    /// The nodes in the order they were added.
    pub nodes: Vec<Node>,
    children: Vec<Vec<usize>>,
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// A uniform sample of the box [`lo`, `hi`].
pub fn sample(lo: [f64; 2], hi: [f64; 2], rng: &mut ChaCha8Rng) -> [f64; 2] {
    [rng.random_range(lo[0]..=hi[0]), rng.random_range(lo[1]..=hi[1])]
}

/// Whether every point along the segment `a`–`b`, every `check` m and both ends, is free.
pub fn segment_free(a: [f64; 2], b: [f64; 2], check: f64, free: &impl Fn([f64; 2]) -> bool) -> bool {
    let n = (dist(a, b) / check).ceil().max(1.0) as usize;
    (0..=n).all(|k| {
        let t = k as f64 / n as f64;
        free([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])])
    })
}

impl Tree {
    /// A tree of the start alone.
    pub fn new(start: [f64; 2]) -> Tree {
        Tree { nodes: vec![Node { p: start, parent: None, cost: 0.0 }], children: vec![Vec::new()] }
    }

    /// The tree RRT* grows from `start` with `cfg.samples` uniform samples of the box
    /// [`lo`, `hi`]; `free(p)` says whether the point `p` may be on an edge.
    pub fn grow(
        start: [f64; 2],
        lo: [f64; 2],
        hi: [f64; 2],
        free: &impl Fn([f64; 2]) -> bool,
        cfg: &RrtConfig,
        rng: &mut ChaCha8Rng,
    ) -> Tree {
        let mut t = Tree::new(start);
        if !free(start) {
            return t;
        }
        for _ in 0..cfg.samples {
            let s = sample(lo, hi, rng);
            t.extend(s, free, cfg, true);
        }
        t
    }

    /// One extension towards `s`: steer from the nearest node by at most `cfg.step`, and add
    /// the new point if the edge is free. With `rewire` (RRT*), the new node's parent is the
    /// neighbour within the rewiring radius that gives it the shortest path, and neighbours
    /// whose path is shorter through it move under it; without (RRT), its parent is the
    /// nearest node. Returns the new node's index.
    pub fn extend(
        &mut self,
        s: [f64; 2],
        free: &impl Fn([f64; 2]) -> bool,
        cfg: &RrtConfig,
        rewire: bool,
    ) -> Option<usize> {
        let edge_free = |a, b| segment_free(a, b, cfg.check_step, free);
        let near = self.nearest(s);
        let q = self.nodes[near].p;
        let d = dist(q, s);
        if d < 1e-9 {
            return None;
        }
        let new = if d <= cfg.step {
            s
        } else {
            [q[0] + (s[0] - q[0]) * cfg.step / d, q[1] + (s[1] - q[1]) * cfg.step / d]
        };
        if !edge_free(q, new) {
            return None;
        }
        let (mut parent, mut cost) = (near, self.nodes[near].cost + dist(q, new));
        let around: Vec<usize> = if rewire {
            let n = self.nodes.len() as f64 + 1.0;
            let r = (cfg.gamma * (n.ln() / n).sqrt()).min(cfg.step);
            (0..self.nodes.len()).filter(|&i| dist(self.nodes[i].p, new) <= r).collect()
        } else {
            Vec::new()
        };
        // The parent giving the shortest path; ties keep the lower index (determinism).
        for &i in &around {
            let c = self.nodes[i].cost + dist(self.nodes[i].p, new);
            if c < cost && edge_free(self.nodes[i].p, new) {
                (parent, cost) = (i, c);
            }
        }
        let id = self.nodes.len();
        self.nodes.push(Node { p: new, parent: Some(parent), cost });
        self.children.push(Vec::new());
        self.children[parent].push(id);
        // Rewire: a neighbour whose path is shorter through the new node moves under it.
        for &i in &around {
            let c = cost + dist(new, self.nodes[i].p);
            if i != parent && c < self.nodes[i].cost && edge_free(new, self.nodes[i].p) {
                let old = self.nodes[i].parent.expect("only the start has no parent, and it costs 0");
                self.children[old].retain(|&k| k != i);
                self.children[id].push(i);
                self.nodes[i].parent = Some(id);
                self.shift(i, c - self.nodes[i].cost);
            }
        }
        Some(id)
    }

    /// The children of node `i`.
    pub fn children(&self, i: usize) -> &[usize] {
        &self.children[i]
    }

    /// Add `delta` to the cost of node `i` and of everything below it.
    fn shift(&mut self, i: usize, delta: f64) {
        let mut stack = vec![i];
        while let Some(k) = stack.pop() {
            self.nodes[k].cost += delta;
            stack.extend_from_slice(&self.children[k]);
        }
    }

    /// The node nearest to `p` (the lowest index among equals).
    pub fn nearest(&self, p: [f64; 2]) -> usize {
        let mut best = (0, f64::INFINITY);
        for (i, n) in self.nodes.iter().enumerate() {
            let d = dist(n.p, p);
            if d < best.1 {
                best = (i, d);
            }
        }
        best.0
    }

    /// The points of the path from the start to node `i`, the start first.
    pub fn path(&self, i: usize) -> Vec<[f64; 2]> {
        let mut out = vec![self.nodes[i].p];
        let mut k = i;
        while let Some(p) = self.nodes[k].parent {
            out.push(self.nodes[p].p);
            k = p;
        }
        out.reverse();
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// The shortest path the tree offers to `goal`: a node within `tol` m of it, plus the
    /// straight rest.
    fn reach(t: &Tree, goal: [f64; 2], tol: f64) -> Option<(usize, f64)> {
        (0..t.nodes.len())
            .filter(|&i| dist(t.nodes[i].p, goal) <= tol)
            .map(|i| (i, t.nodes[i].cost + dist(t.nodes[i].p, goal)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
    }

    fn check_path(t: &Tree, i: usize, free: &impl Fn([f64; 2]) -> bool) {
        let p = t.path(i);
        let len: f64 = p.windows(2).map(|w| dist(w[0], w[1])).sum();
        assert!((len - t.nodes[i].cost).abs() < 1e-9, "cost {} is the path's length {len}", t.nodes[i].cost);
        assert!(p.windows(2).all(|w| segment_free(w[0], w[1], 0.01, free)), "every edge is free");
    }

    #[test]
    fn on_an_open_map_the_path_converges_to_the_straight_line() {
        let free = |p: [f64; 2]| (0.0..=20.0).contains(&p[0]) && (0.0..=20.0).contains(&p[1]);
        let (start, goal) = ([1.0, 1.0], [19.0, 19.0]);
        let cfg = RrtConfig { samples: 4000, ..RrtConfig::default() };
        let t = Tree::grow(start, [0.0; 2], [20.0; 2], &free, &cfg, &mut ChaCha8Rng::seed_from_u64(1));
        let (i, c) = reach(&t, goal, 1.0).expect("the tree reaches the goal");
        let best = dist(start, goal);
        assert!(c >= best - 1e-9 && c <= 1.05 * best, "cost {c} against the straight line's {best}");
        check_path(&t, i, &free);
        // Fewer samples give a longer path: the cost falls as the tree grows.
        let few = RrtConfig { samples: 300, ..cfg };
        let t0 = Tree::grow(start, [0.0; 2], [20.0; 2], &free, &few, &mut ChaCha8Rng::seed_from_u64(1));
        assert!(reach(&t0, goal, 1.0).map_or(f64::INFINITY, |r| r.1) > c);
    }

    #[test]
    fn around_a_wall_the_path_converges_to_the_shortest_one() {
        // A 1 m thick wall x ∈ [9.5, 10.5], y ∈ [0, 15] between start and goal: the shortest
        // path passes the wall's two top corners, 2 √(4.5² + 10²) + 1 m.
        let free = |p: [f64; 2]| {
            (0.0..=20.0).contains(&p[0])
                && (0.0..=20.0).contains(&p[1])
                && !((9.5..=10.5).contains(&p[0]) && p[1] <= 15.0)
        };
        let (start, goal) = ([5.0, 5.0], [15.0, 5.0]);
        let best = 2.0 * (4.5f64 * 4.5 + 100.0).sqrt() + 1.0;
        let cfg = RrtConfig { samples: 6000, check_step: 0.05, ..RrtConfig::default() };
        let t = Tree::grow(start, [0.0; 2], [20.0; 2], &free, &cfg, &mut ChaCha8Rng::seed_from_u64(2));
        let (i, c) = reach(&t, goal, 1.0).expect("the tree reaches the goal");
        // The checks every 0.05 m may cut a corner by less than that.
        assert!(c >= best - 0.1 && c <= 1.05 * best, "cost {c} against the shortest path's {best}");
        check_path(&t, i, &|p| free(p) || (9.5..=10.5).contains(&p[0]) && p[1] > 14.9);
        assert!(t.path(i).iter().any(|p| p[1] > 14.0), "the path goes around the wall's end");
    }

    #[test]
    fn the_same_seed_grows_the_same_tree_and_another_seed_another() {
        let free = |p: [f64; 2]| (p[0] - 5.0).hypot(p[1] - 5.0) > 2.0;
        let cfg = RrtConfig { samples: 500, ..RrtConfig::default() };
        let grow =
            |s| Tree::grow([0.5, 0.5], [0.0; 2], [10.0; 2], &free, &cfg, &mut ChaCha8Rng::seed_from_u64(s));
        assert_eq!(grow(3), grow(3));
        assert_ne!(grow(3).nodes, grow(4).nodes);
        // Costs stay the path lengths after every rewiring.
        let t = grow(3);
        for i in 0..t.nodes.len() {
            let len: f64 = t.path(i).windows(2).map(|w| dist(w[0], w[1])).sum();
            assert!((len - t.nodes[i].cost).abs() < 1e-9);
        }
        // A start that is not free grows nothing.
        let t = Tree::grow([5.0, 5.0], [0.0; 2], [10.0; 2], &free, &cfg, &mut ChaCha8Rng::seed_from_u64(3));
        assert_eq!(t.nodes.len(), 1);
    }

    #[test]
    fn out_of_range_parameters_are_one_line_errors_naming_the_key() {
        assert!(RrtConfig::default().validate("t.toml", "rrt").is_ok());
        for (cfg, key) in [
            (RrtConfig { samples: 0, ..RrtConfig::default() }, "rrt.samples"),
            (RrtConfig { step: 0.0, ..RrtConfig::default() }, "rrt.step"),
            (RrtConfig { gamma: -1.0, ..RrtConfig::default() }, "rrt.gamma"),
            (RrtConfig { check_step: 5.0, ..RrtConfig::default() }, "rrt.check_step"),
        ] {
            let e = cfg.validate("t.toml", "rrt").unwrap_err().to_string();
            assert!(e.contains(key) && e.contains("t.toml") && !e.contains('\n'), "{e}");
        }
    }
}
