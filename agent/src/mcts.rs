//! Batched Monte-Carlo tree search over hidden states: MuZero's pUCT (Schrittwieser et al. 2020,
//! appendix B and its pseudocode) and the Gumbel MuZero root (Danihelka et al. 2022, as in
//! DeepMind's mctx). Every env of the batch advances one simulation at a time, so each
//! simulation step is a single `Model::recurrent` call for the whole batch. All trees live in
//! flat arrays preallocated for `simulations + 1` nodes per env and reused by every search.

use crate::model::{Inference, Model};
use rand::{Rng, RngExt};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Gamma, Gumbel};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use sylva_core::Validate;
use sylva_core::error::{Result, check_range};
use sylva_core::phases::{Phase, timed};

/// Search constants (defaults: the MuZero paper's pUCT, mctx's Gumbel settings).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SearchConfig {
    /// Simulations per tree and search (each adds one node).
    pub simulations: usize,
    /// γ of the backups.
    pub discount: f64,
    /// Gumbel MuZero root (Gumbel-top-k, sequential halving, completed-Q policy target)
    /// instead of pUCT with Dirichlet noise.
    pub gumbel: bool,
    /// pUCT c₁: the exploration weight is ln((N + c₂ + 1)/c₂) + c₁ (paper: 1.25).
    pub pb_c_init: f64,
    /// pUCT c₂ of that weight (paper: 19652).
    pub pb_c_base: f64,
    /// Concentration α of the Dirichlet noise on the root prior (pUCT, when `noise` is on).
    pub dirichlet_alpha: f64,
    /// Share of the root prior replaced by Dirichlet noise (pUCT, when `noise` is on).
    pub exploration_fraction: f64,
    /// Gumbel: actions sampled at the root (m of the paper).
    pub max_considered: usize,
    /// Gumbel: factor on the Gumbel noise drawn for the root actions when `noise` is on (0: none).
    pub gumbel_scale: f64,
    /// σ(q) = (c_visit + max N) · c_scale · q (Gumbel MuZero eq. 8).
    pub c_visit: f64,
    /// c_scale of σ(q) (mctx's 0.1).
    pub c_scale: f64,
}

impl Default for SearchConfig {
    fn default() -> Self {
        SearchConfig {
            simulations: 50,
            discount: 0.997,
            gumbel: false,
            pb_c_init: 1.25,
            pb_c_base: 19652.0,
            dirichlet_alpha: 0.25,
            exploration_fraction: 0.25,
            max_considered: 16,
            gumbel_scale: 1.0,
            c_visit: 50.0,
            c_scale: 0.1,
        }
    }
}

impl Validate for SearchConfig {
    fn validate(&self, file: &str) -> Result<()> {
        check_range(file, "search.simulations", self.simulations, 1, 100_000)?;
        check_range(file, "search.discount", self.discount, 0.0, 1.0)?;
        check_range(file, "search.pb_c_init", self.pb_c_init, 0.0, 100.0)?;
        check_range(file, "search.pb_c_base", self.pb_c_base, 1e-6, 1e12)?;
        check_range(file, "search.dirichlet_alpha", self.dirichlet_alpha, 1e-6, 100.0)?;
        check_range(file, "search.exploration_fraction", self.exploration_fraction, 0.0, 1.0)?;
        check_range(file, "search.max_considered", self.max_considered, 1, MAX_ACTIONS)?;
        check_range(file, "search.gumbel_scale", self.gumbel_scale, 0.0, 100.0)?;
        check_range(file, "search.c_visit", self.c_visit, 0.0, 1e6)?;
        check_range(file, "search.c_scale", self.c_scale, 0.0, 1e6)
    }
}

/// What a search returns per env (rows of B).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SearchResult {
    /// The action to take (Gumbel: the sequential-halving winner; pUCT: drawn from the visit
    /// counts at the given temperature).
    pub action: Vec<usize>,
    /// B × A policy targets: visit distribution (pUCT) or softmax(logits + σ(completed Q))
    /// (Gumbel); 0 on masked actions.
    pub policy: Vec<f32>,
    /// B × A root visit counts.
    pub visits: Vec<u32>,
    /// B root values: the search's mean value.
    pub value: Vec<f32>,
    /// B network values at the root (before search).
    pub raw_value: Vec<f32>,
}

/// Per-tree min–max of the Q values seen (the paper's MinMaxStats).
#[derive(Clone, Copy, Debug)]
struct MinMax {
    lo: f64,
    hi: f64,
}

impl MinMax {
    const EMPTY: MinMax = MinMax { lo: f64::INFINITY, hi: f64::NEG_INFINITY };
    fn update(&mut self, v: f64) {
        self.lo = self.lo.min(v);
        self.hi = self.hi.max(v);
    }
    fn normalize(&self, v: f64) -> f64 {
        if self.hi > self.lo { (v - self.lo) / (self.hi - self.lo) } else { v }
    }
}

const NONE: u32 = 0; // the root is node 0 and never a child

/// Per-node scratch lives on the stack (no allocation inside a simulation).
pub const MAX_ACTIONS: usize = 32;

/// One env's tree: up to `simulations + 1` nodes in flat arrays (node 0 = the root).
struct Tree {
    visits: Vec<u32>,
    value_sum: Vec<f64>,
    reward: Vec<f32>,
    raw_value: Vec<f32>,
    // Per node × action: child index (NONE if unexpanded), prior probability, logit (the
    // root's masked).
    children: Vec<u32>,
    prior: Vec<f32>,
    logits: Vec<f32>,
    state: Vec<f32>,
    minmax: MinMax,
    gumbel: [f64; MAX_ACTIONS],
    mask: [bool; MAX_ACTIONS],
    considered: usize,
    path: Vec<u32>,
    /// Nodes in use.
    len: usize,
}

/// What a tree needs of the search's settings.
struct Ctx<'a> {
    cfg: &'a SearchConfig,
    table: &'a [Vec<u32>],
    actions: usize,
    hidden: usize,
}

impl Tree {
    fn new(nodes: usize, hidden: usize, actions: usize) -> Self {
        Tree {
            visits: vec![0; nodes],
            value_sum: vec![0.0; nodes],
            reward: vec![0.0; nodes],
            raw_value: vec![0.0; nodes],
            children: vec![NONE; nodes * actions],
            prior: vec![0.0; nodes * actions],
            logits: vec![0.0; nodes * actions],
            state: vec![0.0; nodes * hidden],
            minmax: MinMax::EMPTY,
            gumbel: [0.0; MAX_ACTIONS],
            mask: [false; MAX_ACTIONS],
            considered: 0,
            path: Vec::with_capacity(nodes),
            len: 0,
        }
    }

    /// Forget the previous search (only the used part is cleared).
    fn reset(&mut self, a_n: usize) {
        self.visits[..self.len].fill(0);
        self.value_sum[..self.len].fill(0.0);
        self.reward[..self.len].fill(0.0);
        self.children[..self.len * a_n].fill(NONE);
        self.minmax = MinMax::EMPTY;
        self.len = 0;
    }

    /// Store a new node from row `r` of a network output; returns its index.
    fn push(&mut self, ctx: &Ctx, out: &Inference, r: usize) -> u32 {
        let (a_n, h_n, n) = (ctx.actions, ctx.hidden, self.len);
        self.len += 1;
        self.state[n * h_n..(n + 1) * h_n].copy_from_slice(&out.hidden[r * h_n..(r + 1) * h_n]);
        self.reward[n] = out.reward[r];
        self.raw_value[n] = out.value[r];
        let l = &mut self.logits[n * a_n..(n + 1) * a_n];
        l.copy_from_slice(&out.logits[r * a_n..(r + 1) * a_n]);
        if n == 0 {
            for (a, v) in l.iter_mut().enumerate() {
                if !self.mask[a] {
                    *v = f32::NEG_INFINITY;
                }
            }
        }
        softmax_into(l, &mut self.prior[n * a_n..(n + 1) * a_n]);
        n as u32
    }

    fn child_q(&self, discount: f64, c: u32) -> f64 {
        let c = c as usize;
        self.reward[c] as f64 + discount * self.value_sum[c] / self.visits[c] as f64
    }

    fn edge_visits(&self, a_n: usize, node: u32, a: usize) -> u32 {
        match self.children[node as usize * a_n + a] {
            NONE => 0,
            c => self.visits[c as usize],
        }
    }

    /// Walk down from the root to an unexpanded edge: (parent node, action); the path is kept.
    fn select(&mut self, ctx: &Ctx) -> (u32, usize) {
        let a_n = ctx.actions;
        self.path.clear();
        let mut node = 0u32;
        self.path.push(0);
        loop {
            let a = if node == 0 && ctx.cfg.gumbel {
                self.select_root_gumbel(ctx)
            } else if ctx.cfg.gumbel {
                self.select_interior_gumbel(ctx, node)
            } else {
                self.select_puct(ctx, node)
            };
            let child = self.children[node as usize * a_n + a];
            if child == NONE {
                return (node, a);
            }
            node = child;
            self.path.push(node);
        }
    }

    /// pUCT (the paper's `ucb_score`): Q normalized by the tree's min–max, 0 when unvisited;
    /// masked actions excluded at the root.
    fn select_puct(&self, ctx: &Ctx, node: u32) -> usize {
        let (a_n, cfg) = (ctx.actions, ctx.cfg);
        let g = node as usize;
        let n_parent = self.visits[g] as f64;
        let pb_c = ((n_parent + cfg.pb_c_base + 1.0) / cfg.pb_c_base).ln() + cfg.pb_c_init;
        let explore = pb_c * n_parent.sqrt();
        let mut best = (f64::NEG_INFINITY, usize::MAX);
        for a in 0..a_n {
            if node == 0 && !self.mask[a] {
                continue;
            }
            let (n, q) = match self.children[g * a_n + a] {
                NONE => (0.0, 0.0),
                c => (self.visits[c as usize] as f64, self.minmax.normalize(self.child_q(cfg.discount, c))),
            };
            let s = q + explore / (n + 1.0) * self.prior[g * a_n + a] as f64;
            if s > best.0 || best.1 == usize::MAX {
                best = (s, a);
            }
        }
        best.1
    }

    /// Gumbel MuZero's root (mctx `gumbel_muzero_root_action_selection`): among the allowed
    /// actions whose visit count is the sequential-halving schedule's, the one maximising
    /// g + logits + σ(completed Q).
    fn select_root_gumbel(&self, ctx: &Ctx) -> usize {
        let a_n = ctx.actions;
        let mut visits = [0u32; MAX_ACTIONS];
        for (a, v) in visits.iter_mut().enumerate().take(a_n) {
            *v = self.edge_visits(a_n, 0, a);
        }
        let sim: u32 = visits.iter().sum();
        let target = ctx.table[self.considered][sim as usize];
        match self.score_considered(ctx, &visits, target) {
            usize::MAX => (0..a_n).filter(|&a| self.mask[a]).min_by_key(|&a| visits[a]).unwrap(),
            a => a,
        }
    }

    /// mctx `score_considered` + masked argmax: allowed actions with `visits == target` only.
    fn score_considered(&self, ctx: &Ctx, visits: &[u32; MAX_ACTIONS], target: u32) -> usize {
        let a_n = ctx.actions;
        let q = self.completed_q(ctx, 0);
        let logits = &self.logits[..a_n];
        let max_l = logits.iter().cloned().fold(f32::NEG_INFINITY, f32::max) as f64;
        let mut best = (f64::NEG_INFINITY, usize::MAX);
        for a in 0..a_n {
            if !self.mask[a] || visits[a] != target {
                continue;
            }
            let s = (self.gumbel[a] + logits[a] as f64 - max_l + q[a]).max(-1e9);
            if s > best.0 || best.1 == usize::MAX {
                best = (s, a);
            }
        }
        best.1
    }

    /// Gumbel MuZero's interior rule: argmax of π'(a) − N(a) / (1 + Σ N), with π' =
    /// softmax(logits + σ(completed Q)).
    fn select_interior_gumbel(&self, ctx: &Ctx, node: u32) -> usize {
        let a_n = ctx.actions;
        let g = node as usize;
        let q = self.completed_q(ctx, node);
        let logits = &self.logits[g * a_n..(g + 1) * a_n];
        let mut z = [0.0f32; MAX_ACTIONS];
        let mut visits = [0u32; MAX_ACTIONS];
        for a in 0..a_n {
            z[a] = logits[a] + q[a] as f32;
            visits[a] = self.edge_visits(a_n, node, a);
        }
        let mut pi = [0.0f32; MAX_ACTIONS];
        softmax_into(&z[..a_n], &mut pi[..a_n]);
        let total: u32 = visits.iter().sum();
        let mut best = (f64::NEG_INFINITY, 0usize);
        for a in 0..a_n {
            let s = pi[a] as f64 - visits[a] as f64 / (1.0 + total as f64);
            if s > best.0 {
                best = (s, a);
            }
        }
        best.1
    }

    /// σ(completed Q) of a node's actions (mctx `qtransform_completed_by_mix_value`): visited
    /// actions keep their Q, the others the mixed value; min–max rescaled over the actions, then
    /// scaled by (c_visit + max N) · c_scale.
    fn completed_q(&self, ctx: &Ctx, node: u32) -> [f64; MAX_ACTIONS] {
        let (a_n, cfg) = (ctx.actions, ctx.cfg);
        let g = node as usize;
        let prior = &self.prior[g * a_n..(g + 1) * a_n];
        let mut q = [0.0f64; MAX_ACTIONS];
        let mut n = [0u32; MAX_ACTIONS];
        let (mut sum_n, mut sum_p, mut wq) = (0.0f64, 0.0f64, 0.0f64);
        for a in 0..a_n {
            let c = self.children[g * a_n + a];
            if c != NONE {
                n[a] = self.visits[c as usize];
                q[a] = self.child_q(cfg.discount, c);
                let p = (prior[a] as f64).max(f64::MIN_POSITIVE);
                sum_n += n[a] as f64;
                sum_p += p;
                wq += p * q[a];
            }
        }
        let raw = self.raw_value[g] as f64;
        let mixed = if sum_n > 0.0 { (raw + sum_n * wq / sum_p) / (sum_n + 1.0) } else { raw };
        for a in 0..a_n {
            if n[a] == 0 {
                q[a] = mixed;
            }
        }
        let lo = q[..a_n].iter().cloned().fold(f64::INFINITY, f64::min);
        let hi = q[..a_n].iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let max_n = n.iter().copied().max().unwrap_or(0) as f64;
        let scale = (cfg.c_visit + max_n) * cfg.c_scale;
        for v in q[..a_n].iter_mut() {
            *v = scale * (*v - lo) / (hi - lo).max(1e-8);
        }
        q
    }

    /// Attach the new node below the selected edge and back its value up the path (the
    /// paper's `backpropagate`).
    fn expand_and_backup(&mut self, ctx: &Ctx, parent: u32, action: usize, out: &Inference, r: usize) {
        let n = self.push(ctx, out, r);
        self.children[parent as usize * ctx.actions + action] = n;
        self.path.push(n);
        self.backup(ctx.cfg.discount, out.value[r] as f64);
    }

    fn backup(&mut self, discount: f64, leaf_value: f64) {
        let mut value = leaf_value;
        for &n in self.path.iter().rev() {
            let g = n as usize;
            self.value_sum[g] += value;
            self.visits[g] += 1;
            let r = self.reward[g] as f64;
            self.minmax.update(r + discount * self.value_sum[g] / self.visits[g] as f64);
            value = r + discount * value;
        }
    }
}

/// The search's reusable state: B trees of up to `simulations + 1` nodes, reset by every
/// `run` (nothing carries over between searches). Trees are selected, expanded and backed up
/// in parallel (rayon); the noise is drawn serially, so results do not depend on the threads.
pub struct Search {
    /// Search constants; `simulations` and `max_considered` size the preallocated trees and
    /// must not change after `new`.
    pub cfg: SearchConfig,
    actions: usize,
    hidden: usize,
    trees: Vec<Tree>,
    leaf_hidden: Vec<f32>,
    leaf_action: Vec<u8>,
    leaf_parent: Vec<u32>,
    out: Inference,
    table: Vec<Vec<u32>>,
}

/// Trees per rayon task at least: below this the tree work is too small to split (measured:
/// with 64 trees of 50 simulations, two tasks on this machine's 2 vCPUs run slower than one).
const TREES_PER_TASK: usize = 64;

impl Search {
    /// Preallocated trees for `batch` envs, latents of `hidden` values and `actions` actions.
    /// Panics if `actions` exceeds `MAX_ACTIONS`.
    pub fn new(cfg: SearchConfig, batch: usize, hidden: usize, actions: usize) -> Self {
        assert!(actions <= MAX_ACTIONS, "at most {MAX_ACTIONS} actions");
        let nodes = cfg.simulations + 1;
        Search {
            actions,
            hidden,
            trees: (0..batch).map(|_| Tree::new(nodes, hidden, actions)).collect(),
            leaf_hidden: vec![0.0; batch * hidden],
            leaf_action: vec![0; batch],
            leaf_parent: vec![0; batch],
            out: Inference::default(),
            table: considered_visit_table(cfg.max_considered.min(actions), cfg.simulations),
            cfg,
        }
    }

    /// Number of trees B, the batch each `run` searches.
    pub fn batch(&self) -> usize {
        self.trees.len()
    }

    /// Search from B observations. `masks` (B × A, true = allowed; at least one per row) are
    /// honoured at the root; `noise` adds Dirichlet noise (pUCT) or samples Gumbel noise
    /// (Gumbel; without it the noise is 0 and the search deterministic); `temperature` picks the
    /// pUCT action from visit counts (0 = most visited, lowest index on ties).
    pub fn run<M: Model + Send>(
        &mut self,
        model: &mut M,
        obs: &[f32],
        masks: &[bool],
        noise: bool,
        temperature: f64,
        rng: &mut ChaCha8Rng,
    ) -> SearchResult {
        // On a pool thread, the per-simulation parallel loops below start without the
        // cross-thread hand-off that a call from outside the pool pays each time.
        timed(Phase::Search, || {
            rayon::scope(|_| self.run_in_pool(model, obs, masks, noise, temperature, rng))
        })
    }

    fn run_in_pool<M: Model>(
        &mut self,
        model: &mut M,
        obs: &[f32],
        masks: &[bool],
        noise: bool,
        temperature: f64,
        rng: &mut ChaCha8Rng,
    ) -> SearchResult {
        let (b_n, a_n, h_n) = (self.batch(), self.actions, self.hidden);
        assert_eq!(model.hidden_size(), h_n);
        assert_eq!(model.actions(), a_n);
        assert_eq!(masks.len(), b_n * a_n);
        self.out.resize(b_n, h_n, a_n);
        model.initial(obs, b_n, &mut self.out);
        let ctx = Ctx { cfg: &self.cfg, table: &self.table, actions: a_n, hidden: h_n };
        for (b, t) in self.trees.iter_mut().enumerate() {
            t.reset(a_n);
            let mask = &masks[b * a_n..(b + 1) * a_n];
            assert!(mask.iter().any(|&m| m), "env {b}: every action masked");
            t.mask[..a_n].copy_from_slice(mask);
            t.push(&ctx, &self.out, b);
            let cfg = ctx.cfg;
            if cfg.gumbel {
                t.considered = cfg.max_considered.min(mask.iter().filter(|&&m| m).count());
                let g = Gumbel::new(0.0, 1.0).unwrap();
                for a in 0..a_n {
                    t.gumbel[a] = if noise { cfg.gumbel_scale * g.sample(rng) } else { 0.0 };
                }
            } else if noise && cfg.exploration_fraction > 0.0 {
                let gamma = Gamma::new(cfg.dirichlet_alpha, 1.0).unwrap();
                let mut d = [0.0f64; MAX_ACTIONS];
                for a in 0..a_n {
                    if mask[a] {
                        d[a] = gamma.sample(rng);
                    }
                }
                let sum: f64 = d.iter().sum();
                let f = cfg.exploration_fraction;
                for a in 0..a_n {
                    if mask[a] && sum > 0.0 {
                        t.prior[a] = ((1.0 - f) * t.prior[a] as f64 + f * d[a] / sum) as f32;
                    }
                }
            }
            // The root counts as visited once with its network value (the paper's expansion).
            t.visits[0] = 1;
            t.value_sum[0] = t.raw_value[0] as f64;
        }
        // One task per thread (each simulation step is microseconds of tree work).
        let chunk = b_n.div_ceil(rayon::current_num_threads().max(1)).max(TREES_PER_TASK).min(b_n.max(1));
        for _ in 0..self.cfg.simulations {
            self.trees
                .par_chunks_mut(chunk)
                .zip(self.leaf_hidden.par_chunks_mut(chunk * h_n))
                .zip(self.leaf_action.par_chunks_mut(chunk).zip(self.leaf_parent.par_chunks_mut(chunk)))
                .for_each(|((trees, hid), (act, par))| {
                    for (i, t) in trees.iter_mut().enumerate() {
                        let (p, a) = t.select(&ctx);
                        (par[i], act[i]) = (p, a as u8);
                        let p = p as usize;
                        hid[i * h_n..(i + 1) * h_n].copy_from_slice(&t.state[p * h_n..(p + 1) * h_n]);
                    }
                });
            model.recurrent(&self.leaf_hidden, &self.leaf_action, &mut self.out);
            let (out, par, act) = (&self.out, &self.leaf_parent, &self.leaf_action);
            self.trees.par_chunks_mut(chunk).enumerate().for_each(|(k, trees)| {
                for (i, t) in trees.iter_mut().enumerate() {
                    let b = k * chunk + i;
                    t.expand_and_backup(&ctx, par[b], act[b] as usize, out, b);
                }
            });
        }
        self.result(temperature, rng)
    }

    fn result(&mut self, temperature: f64, rng: &mut ChaCha8Rng) -> SearchResult {
        let (b_n, a_n) = (self.batch(), self.actions);
        let ctx = Ctx { cfg: &self.cfg, table: &self.table, actions: a_n, hidden: self.hidden };
        let mut res = SearchResult {
            action: vec![0; b_n],
            policy: vec![0.0; b_n * a_n],
            visits: vec![0; b_n * a_n],
            value: vec![0.0; b_n],
            raw_value: vec![0.0; b_n],
        };
        for (b, t) in self.trees.iter().enumerate() {
            let mut visits = [0u32; MAX_ACTIONS];
            for a in 0..a_n {
                visits[a] = t.edge_visits(a_n, 0, a);
                res.visits[b * a_n + a] = visits[a];
            }
            res.value[b] = (t.value_sum[0] / t.visits[0] as f64) as f32;
            res.raw_value[b] = t.raw_value[0];
            let policy = &mut res.policy[b * a_n..(b + 1) * a_n];
            if ctx.cfg.gumbel {
                // Policy target: softmax(logits + σ(completed Q)) over the allowed actions; the
                // action: the best-scored among the most visited (mctx `gumbel_muzero_policy`).
                let q = t.completed_q(&ctx, 0);
                let mut z = [f32::NEG_INFINITY; MAX_ACTIONS];
                for a in 0..a_n {
                    if t.mask[a] {
                        z[a] = t.logits[a] + q[a] as f32;
                    }
                }
                softmax_into(&z[..a_n], policy);
                let top = *visits[..a_n].iter().max().unwrap();
                res.action[b] = t.score_considered(&ctx, &visits, top);
            } else {
                let total: u32 = visits.iter().sum();
                for a in 0..a_n {
                    policy[a] = visits[a] as f32 / total.max(1) as f32;
                }
                res.action[b] = select_by_temperature(&visits[..a_n], &t.mask[..a_n], temperature, rng);
            }
        }
        res
    }

    /// Per node of tree `b`: (visits, value sum, reward); for tests.
    pub fn tree_summary(&self, b: usize) -> Vec<(u32, f64, f32)> {
        let t = &self.trees[b];
        (0..t.len).map(|n| (t.visits[n], t.value_sum[n], t.reward[n])).collect()
    }
}

/// An action from root visit counts: argmax at temperature 0 (lowest index on ties), else
/// drawn ∝ N^(1/T) among allowed actions.
pub fn select_by_temperature(visits: &[u32], mask: &[bool], temperature: f64, rng: &mut impl Rng) -> usize {
    let allowed = |a: &usize| mask[*a];
    if temperature <= 0.0 {
        let top = (0..visits.len()).filter(allowed).map(|a| visits[a]).max().unwrap();
        return (0..visits.len()).filter(allowed).find(|&a| visits[a] == top).unwrap();
    }
    let top = (0..visits.len()).filter(allowed).map(|a| visits[a]).max().unwrap().max(1) as f64;
    let w: Vec<f64> = (0..visits.len())
        .map(|a| if mask[a] { (visits[a] as f64 / top).powf(1.0 / temperature) } else { 0.0 })
        .collect();
    let sum: f64 = w.iter().sum();
    if sum <= 0.0 {
        return (0..visits.len()).find(|&a| mask[a]).unwrap();
    }
    let mut u = rng.random::<f64>() * sum;
    for (a, &x) in w.iter().enumerate() {
        if x > 0.0 {
            if u < x {
                return a;
            }
            u -= x;
        }
    }
    (0..visits.len()).rev().find(|&a| w[a] > 0.0).unwrap()
}

/// Softmax of `x` into `out` (−∞ entries get 0).
pub fn softmax_into(x: &[f32], out: &mut [f32]) {
    let m = x.iter().cloned().fold(f32::NEG_INFINITY, f32::max);
    let mut z = 0.0f32;
    for (o, &v) in out.iter_mut().zip(x) {
        *o = if v == f32::NEG_INFINITY { 0.0 } else { (v - m).exp() };
        z += *o;
    }
    for o in out.iter_mut() {
        *o /= z;
    }
}

/// mctx's `get_table_of_considered_visits`: for m considered actions (0..=max_m) and each
/// simulation index, the visit count an action must have to be picked next (sequential halving).
pub fn considered_visit_table(max_m: usize, simulations: usize) -> Vec<Vec<u32>> {
    (0..=max_m).map(|m| considered_visits(m, simulations)).collect()
}

fn considered_visits(m: usize, simulations: usize) -> Vec<u32> {
    if m <= 1 {
        return (0..simulations as u32).collect();
    }
    let log2max = (m as f64).log2().ceil() as usize;
    let mut seq = Vec::with_capacity(simulations);
    let mut visits = vec![0u32; m];
    let mut considered = m;
    while seq.len() < simulations {
        let extra = (simulations / (log2max * considered)).max(1);
        for _ in 0..extra {
            seq.extend_from_slice(&visits[..considered]);
            for v in visits.iter_mut().take(considered) {
                *v += 1;
            }
        }
        considered = (considered / 2).max(2);
    }
    seq.truncate(simulations);
    seq
}
