//! Bare (winter) trees grown by space colonization (Runions, Lane & Prusinkiewicz 2007), the
//! thesis's `tree` asset: trunk and branches as tapered tubes, radii from the pipe model.

use super::mesh::{Mesh, normalize, tube};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Growth parameters; every model of the library uses the same ones with its own seed.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct TreeParams {
    /// Distinct models in the library (SPEC: ≥ 15); an asset picks one at random.
    pub models: usize,
    /// Total height range of a model before the per-asset scaling, metres.
    pub height: [f32; 2],
    /// Trunk (clear bole) share of the height.
    pub trunk_share: [f32; 2],
    /// Crown half-width as a share of the height.
    pub crown_share: [f32; 2],
    /// Attraction points drawn uniformly in the crown ellipsoid.
    pub attractors: usize,
    /// Growth step: how far a new node lies from its parent, metres.
    pub step: f32,
    /// Influence radius: an attractor pulls the nearest node within it, metres.
    pub influence: f32,
    /// Kill distance: an attractor this close to a new node is removed, metres (≤ `influence`).
    pub kill: f32,
    /// Upward tropism added to each growth direction.
    pub tropism: f32,
    /// Radius of the thinnest twigs, metres.
    pub tip_radius: f32,
    /// Pipe-model exponent n of r^n = Σ r_child^n.
    pub pipe_exponent: f32,
    /// Maximum growth iterations of the crown (growth stops earlier once no node grows).
    pub max_iterations: usize,
}

impl Default for TreeParams {
    fn default() -> Self {
        TreeParams {
            models: 16,
            height: [4.0, 7.0],
            trunk_share: [0.25, 0.4],
            crown_share: [0.22, 0.32],
            attractors: 220,
            step: 0.3,
            influence: 1.6,
            kill: 0.5,
            tropism: 0.25,
            tip_radius: 0.015,
            pipe_exponent: 2.5,
            max_iterations: 120,
        }
    }
}

impl TreeParams {
    /// A bush's growth: 1–2.2 m high, no clear bole, a crown about as wide as high, short
    /// steps and thin twigs (the `bush` table's defaults).
    pub fn bush() -> TreeParams {
        TreeParams {
            models: 8,
            height: [1.0, 2.2],
            trunk_share: [0.02, 0.08],
            crown_share: [0.4, 0.55],
            attractors: 160,
            step: 0.15,
            influence: 0.8,
            kill: 0.25,
            tropism: 0.1,
            tip_radius: 0.008,
            pipe_exponent: 2.5,
            max_iterations: 120,
        }
    }
}

/// Grow tree model `seed` and mesh it (base at the origin, growing up +z).
pub fn tree(seed: u64, p: &TreeParams) -> Mesh {
    let mut rng = ChaCha8Rng::seed_from_u64(crate::seeds::tree_model(seed));
    let height = rng.random_range(p.height[0]..=p.height[1]);
    let trunk_h = height * rng.random_range(p.trunk_share[0]..=p.trunk_share[1]);
    let half_w = height * rng.random_range(p.crown_share[0]..=p.crown_share[1]);
    let (zc, rz) = ((trunk_h + height) / 2.0, (height - trunk_h) / 2.0);
    // Attraction points uniform in the crown ellipsoid (rejection sampling).
    let mut attractors: Vec<[f32; 3]> = Vec::with_capacity(p.attractors);
    while attractors.len() < p.attractors {
        let u: [f32; 3] = std::array::from_fn(|_| rng.random_range(-1.0f32..=1.0));
        if u[0] * u[0] + u[1] * u[1] + u[2] * u[2] <= 1.0 {
            attractors.push([u[0] * half_w, u[1] * half_w, zc + u[2] * rz]);
        }
    }
    let mut pos: Vec<[f32; 3]> = vec![[0.0, 0.0, 0.0]];
    let mut parent: Vec<usize> = vec![usize::MAX];
    // Trunk: grow straight up until the crown's attractors are within reach.
    loop {
        let tip = *pos.last().unwrap();
        let near = attractors.iter().any(|a| dist2(*a, tip) < p.influence * p.influence);
        if near || tip[2] >= height {
            break;
        }
        pos.push([tip[0], tip[1], tip[2] + p.step]);
        parent.push(pos.len() - 2);
    }
    for _ in 0..p.max_iterations {
        if attractors.is_empty() {
            break;
        }
        let mut pull: Vec<[f32; 3]> = vec![[0.0; 3]; pos.len()];
        let mut pulled = vec![false; pos.len()];
        for a in &attractors {
            let (mut best, mut best_d) = (usize::MAX, p.influence * p.influence);
            for (i, q) in pos.iter().enumerate() {
                let d = dist2(*a, *q);
                if d < best_d {
                    best = i;
                    best_d = d;
                }
            }
            if best != usize::MAX {
                let dir = normalize([a[0] - pos[best][0], a[1] - pos[best][1], a[2] - pos[best][2]]);
                for k in 0..3 {
                    pull[best][k] += dir[k];
                }
                pulled[best] = true;
            }
        }
        let before = pos.len();
        for i in 0..before {
            if !pulled[i] {
                continue;
            }
            let mut d = normalize(pull[i]);
            d[2] += p.tropism;
            let d = normalize(d);
            let q = std::array::from_fn(|k| pos[i][k] + p.step * d[k]);
            // Two attractors pulling in opposite directions can cancel: skip degenerate growth.
            if pos.iter().any(|o| dist2(*o, q) < 0.01 * p.step * p.step) {
                continue;
            }
            pos.push(q);
            parent.push(i);
        }
        if pos.len() == before {
            break;
        }
        attractors.retain(|a| pos[before..].iter().all(|q| dist2(*a, *q) > p.kill * p.kill));
    }
    // Pipe model: children are created after their parent, so a reverse sweep sees every
    // child's radius before its parent's.
    let n = p.pipe_exponent;
    let mut acc = vec![0.0f32; pos.len()];
    let mut radius = vec![0.0f32; pos.len()];
    let mut widest_child = vec![0.0f32; pos.len()];
    for i in (0..pos.len()).rev() {
        radius[i] = if acc[i] == 0.0 { p.tip_radius } else { acc[i].powf(1.0 / n) };
        if parent[i] != usize::MAX {
            acc[parent[i]] += radius[i].powf(n);
            widest_child[parent[i]] = widest_child[parent[i]].max(radius[i]);
        }
    }
    let mut mesh = Mesh::default();
    for i in 1..pos.len() {
        let j = parent[i];
        let sides = if radius[i] > 0.05 { 8 } else { 5 };
        // The segment parent → child tapers from the child's pipe radius to its own tip.
        let tip = if widest_child[i] > 0.0 { widest_child[i] } else { radius[i] };
        tube(&mut mesh, pos[j], pos[i], radius[i], tip, sides);
    }
    mesh
}

fn dist2(a: [f32; 3], b: [f32; 3]) -> f32 {
    (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)
}
