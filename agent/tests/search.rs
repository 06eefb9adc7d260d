//! Search on small known MDPs, masks, determinism; the value transform and supports.
#![allow(clippy::needless_range_loop)]

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use sylva_agent::mcts::considered_visit_table;
use sylva_agent::{Inference, Model, Search, SearchConfig, Support, h, h_inv};

/// A deterministic 4-state MDP as a perfect model: hidden = one-hot state; uninformative
/// priors (uniform) and values (0), exact rewards.
/// s0: a0 → T (r 1), a1 → s1 (r 0), a2 → T (r 0.5); s1: a0 → T (r 2), else → T (r 0); T absorbs.
/// Optimal at s0: a1 (γ·2 = 1.99 > 1), which a one-step greedy search misses.
struct Chain;

const T: usize = 2;

fn step(s: usize, a: usize) -> (usize, f32) {
    match (s, a) {
        (0, 0) => (T, 1.0),
        (0, 1) => (1, 0.0),
        (0, _) => (T, 0.5),
        (1, 0) => (T, 2.0),
        _ => (T, 0.0),
    }
}

impl Model for Chain {
    fn hidden_size(&self) -> usize {
        3
    }
    fn actions(&self) -> usize {
        3
    }
    fn initial(&mut self, obs: &[f32], batch: usize, out: &mut Inference) {
        out.resize(batch, 3, 3);
        for b in 0..batch {
            out.hidden[b * 3..b * 3 + 3].fill(0.0);
            out.hidden[b * 3 + obs[b] as usize] = 1.0;
            out.value[b] = 0.0;
            out.reward[b] = 0.0;
        }
        out.logits.fill(0.0);
    }
    fn recurrent(&mut self, hidden: &[f32], actions: &[u8], out: &mut Inference) {
        let batch = actions.len();
        out.resize(batch, 3, 3);
        for b in 0..batch {
            let s = (0..3).find(|&i| hidden[b * 3 + i] == 1.0).unwrap();
            let (s2, r) = step(s, actions[b] as usize);
            out.hidden[b * 3..b * 3 + 3].fill(0.0);
            out.hidden[b * 3 + s2] = 1.0;
            out.reward[b] = r;
            out.value[b] = 0.0;
        }
        out.logits.fill(0.0);
    }
}

fn cfg(gumbel: bool, sims: usize) -> SearchConfig {
    SearchConfig { simulations: sims, discount: 0.995, gumbel, max_considered: 3, ..Default::default() }
}

#[test]
fn search_on_a_known_mdp_picks_the_optimal_action() {
    // pUCT needs more simulations than Gumbel's sequential halving to overturn the early
    // visits of the greedy action.
    for (gumbel, sims) in [(false, 200), (true, 40)] {
        let mut s = Search::new(cfg(gumbel, sims), 2, 3, 3);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        // Env 0 at s0, env 1 at s1.
        let r = s.run(&mut Chain, &[0.0, 1.0], &[true; 6], false, 0.0, &mut rng);
        assert_eq!(r.action, vec![1, 0], "gumbel {gumbel}: {r:?}");
        // The root value approaches the optimal return's backed-up mean (positive, ≤ 1.99).
        assert!(r.value[0] > 0.5 && r.value[0] <= 1.99 + 1e-6, "{r:?}");
        let p: f32 = r.policy[0..3].iter().sum();
        assert!((p - 1.0).abs() < 1e-5);
        assert!(r.policy[1] > r.policy[0] && r.policy[1] > r.policy[2], "gumbel {gumbel}: {r:?}");
        // Every simulation adds one node below the root.
        assert_eq!(r.visits[0..3].iter().sum::<u32>(), sims as u32);
    }
}

#[test]
fn puct_backs_up_exact_values_on_one_step() {
    // One simulation from s1 under pUCT: the first edge (lowest index on equal scores) gets
    // the visit; the root holds its network value (0) and the backed-up 2 + γ·0 over 2 visits.
    let mut s = Search::new(cfg(false, 1), 1, 3, 3);
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let r = s.run(&mut Chain, &[1.0], &[true; 3], false, 0.0, &mut rng);
    assert_eq!(r.visits, vec![1, 0, 0]);
    assert!((r.value[0] - 1.0).abs() < 1e-6, "{r:?}");
    let tree = s.tree_summary(0);
    assert_eq!(tree[0].0, 2);
    assert_eq!((tree[1].0, tree[1].1, tree[1].2), (1, 0.0, 2.0));
}

#[test]
fn masked_actions_are_never_chosen() {
    for gumbel in [false, true] {
        for noise in [false, true] {
            let mut s = Search::new(cfg(gumbel, 30), 1, 3, 3);
            let mut rng = ChaCha8Rng::seed_from_u64(7);
            for t in [0.0, 1.0] {
                let r = s.run(&mut Chain, &[0.0], &[true, false, true], noise, t, &mut rng);
                assert_ne!(r.action[0], 1);
                assert_eq!(r.visits[1], 0);
                assert_eq!(r.policy[1], 0.0);
                // Without a1 the best is a0 (r 1).
                if !noise {
                    assert_eq!(r.action[0], 0, "gumbel {gumbel}");
                }
            }
        }
    }
}

#[test]
fn the_same_seed_gives_the_same_search_tree() {
    for gumbel in [false, true] {
        let run = || {
            let mut s = Search::new(cfg(gumbel, 25), 2, 3, 3);
            let mut rng = ChaCha8Rng::seed_from_u64(42);
            let mut out = Vec::new();
            for _ in 0..3 {
                let r = s.run(&mut Chain, &[0.0, 1.0], &[true; 6], true, 1.0, &mut rng);
                out.push((r, s.tree_summary(0), s.tree_summary(1)));
            }
            out
        };
        assert_eq!(run(), run());
    }
    // And the search state is fully reset: a search after others equals a fresh one.
    let mut a = Search::new(cfg(true, 25), 1, 3, 3);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    a.run(&mut Chain, &[1.0], &[true; 3], true, 1.0, &mut rng);
    let ra = a.run(&mut Chain, &[0.0], &[true; 3], false, 0.0, &mut rng);
    let mut b = Search::new(cfg(true, 25), 1, 3, 3);
    let rb = b.run(&mut Chain, &[0.0], &[true; 3], false, 0.0, &mut rng);
    assert_eq!(ra, rb);
    assert_eq!(a.tree_summary(0), b.tree_summary(0));
}

#[test]
fn sequential_halving_schedule_matches_mctx() {
    let t = considered_visit_table(4, 8);
    assert_eq!(t[1], vec![0, 1, 2, 3, 4, 5, 6, 7]);
    assert_eq!(t[2], vec![0, 0, 1, 1, 2, 2, 3, 3]);
    assert_eq!(t[4], vec![0, 0, 0, 0, 1, 1, 2, 2]);
}

#[test]
fn value_transform_round_trips() {
    for &x in &[0.0, 1e-6, -1e-6, 0.5, -0.5, 1.0, 3.7, -12.0, 300.0, -1e4, 1e6] {
        let y = h(x);
        assert!((h_inv(y) - x).abs() <= 1e-9 * x.abs().max(1.0), "{x}: {}", h_inv(y));
    }
    // Hand values: h(3) = √4 − 1 + 0.003 = 1.003; h(−8) = −(3 − 1) − 0.008.
    assert!((h(3.0) - 1.003).abs() < 1e-12);
    assert!((h(-8.0) + 2.008).abs() < 1e-12);
}

#[test]
fn support_encode_decode_round_trips() {
    let s = Support::new(10);
    assert_eq!(s.bins(), 21);
    for &x in &[0.0, 0.3, -0.3, 1.0, 2.5, -7.25, 40.0, -90.0] {
        let p = s.encode(x);
        assert!((p.iter().sum::<f32>() - 1.0).abs() < 1e-6);
        assert!(p.iter().filter(|&&v| v > 0.0).count() <= 2);
        assert!((s.decode(&p) - x).abs() < 1e-4 * x.abs().max(1.0), "{x}: {}", s.decode(&p));
    }
    // Clamped beyond the support: h⁻¹(10).
    assert!((s.decode(&s.encode(1e6)) - h_inv(10.0)).abs() < 1e-6);
    // Two-hot by hand: h(3) = 1.003 → bins 11 and 12 (value 1 and 2) with 0.997 / 0.003.
    let p = s.encode(3.0);
    assert!((p[11] - 0.997).abs() < 1e-6 && (p[12] - 0.003).abs() < 1e-6);
    // decode_logits = decode(softmax).
    let logits: Vec<f32> = (0..21).map(|i| (i as f32 * 0.37).sin()).collect();
    let m = logits.iter().cloned().fold(f32::MIN, f32::max);
    let e: Vec<f32> = logits.iter().map(|l| (l - m).exp()).collect();
    let z: f32 = e.iter().sum();
    let probs: Vec<f32> = e.iter().map(|v| v / z).collect();
    assert!((s.decode_logits(&logits) - s.decode(&probs)).abs() < 1e-5);
}
