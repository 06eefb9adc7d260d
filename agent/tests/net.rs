//! The burn networks, their dense copy, the learner and the replay buffer.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sylva_agent::learner::{Learner, LearnerConfig};
use sylva_agent::model::{Inference, Model};
use sylva_agent::net::{tensor2, tensor4, to_vec};
use sylva_agent::replay::{Game, Replay};
use sylva_agent::support::Support;

mod common;
use common::{IO, tiny};

#[test]
fn dense_heads_equal_the_burn_network() {
    let learner = Learner::new(LearnerConfig::default(), tiny(), IO, 3).unwrap();
    let mut model = learner.inference();
    let dev = learner.device.clone().inner();
    let net = &learner.inference().encoder.net;
    let n = 5;
    let len = tiny().input_planes(&IO) * 12 * 12;
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let obs: Vec<f32> = (0..n * len).map(|_| rng.random::<f32>()).collect();
    // Initial inference: burn h + f against the model (h in burn, f dense).
    let s = net.represent(tensor4(obs.clone(), [n, tiny().input_planes(&IO), 12, 12], &dev));
    let p = net.predict(s.clone());
    let (s_v, logits, vlog) = (to_vec(s.clone()), to_vec(p.policy), to_vec(p.value));
    let mut out = Inference::default();
    model.initial(&obs, n, &mut out);
    let vs = Support::new(5);
    for i in 0..n {
        for j in 0..16 {
            assert!((out.hidden[i * 16 + j] - s_v[i * 16 + j]).abs() < 1e-5);
        }
        for a in 0..9 {
            assert!(
                (out.logits[i * 9 + a] - logits[i * 9 + a]).abs() < 1e-4,
                "{} {}",
                out.logits[i * 9 + a],
                logits[i * 9 + a]
            );
        }
        let v = vs.decode_logits(&vlog[i * 11..(i + 1) * 11]) as f32;
        assert!((out.value[i] - v).abs() < 1e-4);
        // Latents are min–max scaled.
        let row = &out.hidden[i * 16..(i + 1) * 16];
        assert!(row.iter().all(|&x| (0.0..=1.0 + 1e-6).contains(&x)));
        assert!(row.contains(&0.0) && row.iter().any(|&x| (x - 1.0).abs() < 1e-6));
    }
    // Recurrent: burn g + f against the dense heads.
    let actions: Vec<u8> = (0..n as u8).map(|i| (i * 2) % 9).collect();
    let mut onehot = vec![0.0; n * 9];
    for (i, &a) in actions.iter().enumerate() {
        onehot[i * 9 + a as usize] = 1.0;
    }
    let (s2, r) = net.dynamics(s, tensor2(onehot, n, 9, &dev));
    let p2 = net.predict(s2.clone());
    let (s2v, rl, pl) = (to_vec(s2), to_vec(r), to_vec(p2.policy));
    let hidden = out.hidden.clone();
    model.recurrent(&hidden, &actions, &mut out);
    let rs = Support::new(3);
    for i in 0..n {
        for j in 0..16 {
            assert!((out.hidden[i * 16 + j] - s2v[i * 16 + j]).abs() < 1e-5);
        }
        for a in 0..9 {
            assert!((out.logits[i * 9 + a] - pl[i * 9 + a]).abs() < 1e-4);
        }
        assert!((out.reward[i] - rs.decode_logits(&rl[i * 7..(i + 1) * 7]) as f32).abs() < 1e-4);
    }
}

/// A game where the reward is 1 exactly when the action equals the brightest channel-0 cell's
/// row mod 9 — learnable from the observation.
fn synthetic_game(rng: &mut ChaCha8Rng, len: usize) -> Game {
    let frame = 3 * 12 * 12;
    let mut g = Game::new(frame, 9);
    for _ in 0..len {
        let mut obs = vec![0.0f32; frame];
        let cell = rng.random_range(0..144);
        obs[cell] = 1.0;
        let good = (cell / 12) % 9;
        let a = if rng.random::<f32>() < 0.5 { good } else { rng.random_range(0..9) };
        let mut policy = vec![0.0; 9];
        policy[good] = 1.0;
        g.push(&obs, &[true; 9], &policy, 0.5, a, if a == good { 1.0 } else { 0.0 });
    }
    g.terminated = true;
    g
}

#[test]
fn training_lowers_the_loss_and_is_reproducible() {
    let run = || {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let cfg = LearnerConfig {
            batch: 32,
            unroll: 3,
            td_steps: 3,
            lr: 3e-3,
            reanalyse_fraction: 0.25,
            ..Default::default()
        };
        let mut replay = Replay::new(10_000, cfg.priority_alpha, cfg.priority_beta);
        for _ in 0..8 {
            replay.push(synthetic_game(&mut rng, 40), cfg.td_steps, cfg.discount);
        }
        let mut learner = Learner::new(cfg, tiny(), IO, 9).unwrap();
        let mut losses = Vec::new();
        for _ in 0..120 {
            losses.push(learner.train_step(&mut replay, None, &mut rng));
        }
        losses
    };
    let l = run();
    let first: f64 = l[..10].iter().map(|x| x.total).sum::<f64>() / 10.0;
    let last: f64 = l[l.len() - 10..].iter().map(|x| x.total).sum::<f64>() / 10.0;
    assert!(last < 0.8 * first, "loss {first} → {last}");
    assert!(l.iter().all(|x| x.total.is_finite() && x.value >= 0.0 && x.policy >= 0.0 && x.reward >= 0.0));
    // The same seed, the same losses.
    assert_eq!(l, run());
}

#[test]
fn replay_stays_within_its_bound_and_samples_by_priority() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let mut replay = Replay::new(100, 1.0, 1.0);
    for i in 0..30 {
        replay.push(synthetic_game(&mut rng, 7 + i % 5), 3, 0.99);
        assert!(replay.positions() <= 100, "{}", replay.positions());
    }
    // Whole games are evicted: at most one game (≤ 11 positions) below the bound.
    assert!(replay.positions() >= 100 - 11, "{}", replay.positions());
    let bytes = replay.bytes();
    assert!(bytes < 100 * (3 * 144 + 4 * 14) + 1, "{bytes} bytes");
    // Priorities: make one position 100× the others and sample.
    let s = replay.sample(1, &mut rng)[0];
    replay.update_priorities(&[s], &[1e3]);
    let draws = replay.sample(4000, &mut rng);
    let hits = draws.iter().filter(|d| d.game == s.game && d.t == s.t).count() as f64 / 4000.0;
    // Others: their initial priorities |0.5 − z| (small); the boosted one dominates.
    assert!(hits > 0.5, "{hits}");
    // Its weight is the smallest (most over-sampled): the normalised minimum.
    let w = draws.iter().find(|d| d.game == s.game && d.t == s.t).unwrap().weight;
    assert!(
        draws.iter().all(|d| d.weight >= w - 1e-6) && draws.iter().any(|d| (d.weight - 1.0).abs() < 1e-6)
    );
}

#[test]
fn value_targets_by_hand() {
    let mut g = Game::new(1, 2);
    for (r, v) in [(1.0, 10.0), (2.0, 20.0), (3.0, 30.0), (4.0, 40.0)] {
        g.push(&[0.0], &[true, true], &[0.5, 0.5], v, 0, r);
    }
    let rv = g.root_values.clone();
    let boot = move |i: usize| rv[i] as f64;
    let d = 0.5;
    // n = 2 from t = 0: 1 + 0.5·2 + 0.25·ν₂ = 2 + 7.5.
    assert_eq!(g.value_target(0, 2, d, &boot), 9.5);
    // Terminated: from t = 2 with n = 5: 3 + 0.5·4, nothing beyond.
    g.terminated = true;
    assert_eq!(g.value_target(2, 5, d, &boot), 5.0);
    assert_eq!(g.value_target(4, 5, d, &boot), 0.0);
    // Truncated: the last root value bootstraps beyond the end.
    g.terminated = false;
    assert_eq!(g.value_target(2, 5, d, &boot), 3.0 + 0.5 * 4.0 + 0.25 * 40.0);
    // Stacking: 2 frames at t = 1 = [frame 0, plane 0][frame 1, plane (a₀ + 1)/2].
    let mut out = vec![9.0; 4];
    g.stacked(1, 2, &mut out);
    assert_eq!(out, vec![0.0, 0.0, 0.0, 0.5]);
}

#[cfg(any(target_arch = "x86_64", target_arch = "aarch64"))]
#[test]
fn subnormals_are_flushed_on_every_pool_thread() {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
    pool.install(|| {
        assert!(!rayon::broadcast(|_| sylva_agent::fp::flushing_here()).iter().any(|&f| f));
        sylva_agent::fp::flush_denormals();
        assert!(sylva_agent::fp::flushing_here());
        assert!(rayon::broadcast(|_| sylva_agent::fp::flushing_here()).iter().all(|&f| f));
    });
}
