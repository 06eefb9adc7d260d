//! The RL env (SPEC §10): spaces, reproducibility, terminated vs truncated, autoreset, the
//! incremental 1 m view against the full projection, step policies, invariants under random
//! actions.

use proptest::prelude::*;
use std::sync::Arc;
use sylva_env::goal::{Costmap, PolicyKind};
use sylva_env::grid::Cell;
use sylva_env::rl::{
    AutoReset, Env, ExploreEnv, ResetOptions, StepPolicyKind, TaskConfig, TaskShared, VecEnv, load,
    make_step_policy,
};
use sylva_env::sim::Project;

fn shared(name: &str, edit: impl FnOnce(&mut TaskConfig)) -> Arc<TaskShared> {
    let (mut cfg, _) = load(name).unwrap();
    edit(&mut cfg);
    TaskShared::new(cfg).unwrap()
}

fn env2(edit: impl FnOnce(&mut TaskConfig)) -> ExploreEnv<2> {
    ExploreEnv::<2>::new(shared("quality-2d", edit)).unwrap()
}

/// The env's incremental view equals the full ground projection and `policy::Costmap`.
fn check_view<const D: usize>(env: &ExploreEnv<D>)
where
    sylva_env::sim::Sim<D>: Project,
{
    let e = env.episode().unwrap();
    let proj = e.sim().project();
    assert!(proj.data == e.view().fine.data, "cached projection differs");
    let blocked = proj.inflate(env.cfg().robot.radius);
    let cm = Costmap::from_projection(&proj, &blocked, e.view().spec, env.cfg().policy.min_known);
    assert_eq!(cm.cells, e.view().cells, "1 m view differs from the costmap");
    let roi = sylva_env::roi::Roi::new(&e.sim().stats.spec).ground_box();
    assert!((proj.discovered_ratio(roi) - e.view().discovered()).abs() < 1e-12);
}

#[test]
fn spaces_contain_what_the_env_returns_and_the_view_is_the_projection() {
    let mut env = env2(|c| c.observation.stat_channels = true);
    let (obs, info) = env.reset(Some(7), &ResetOptions::default()).unwrap();
    let space = env.observation_space();
    assert_eq!(space.shape, vec![7, 60, 60]);
    assert!(space.contains(&obs));
    assert!(info.action_mask[0], "stay is always allowed");
    // The robot channel is one-hot at the robot's cell.
    let robot = &obs[2 * 3600..3 * 3600];
    assert_eq!(robot.iter().sum::<f32>(), 1.0);
    assert_eq!(robot[info.cell[0] * 60 + info.cell[1]], 1.0);
    check_view(&env);
    let mut policy = make_step_policy::<2>(StepPolicyKind::Goal(PolicyKind::RandomFrontier), 3);
    let mut obs = obs;
    policy.reset(&env.turn(&obs).unwrap()).unwrap();
    for _ in 0..25 {
        let a = policy.act(&env.turn(&obs).unwrap()).unwrap();
        assert!(env.action_mask()[a], "a step policy picks allowed actions only");
        let (o, r, _, _, info) = env.step(a).unwrap();
        obs = o;
        assert!(space.contains(&obs) && env.action_space().contains(a) && r.is_finite());
        assert!(!info.collision, "allowed moves in known free space do not collide");
    }
    check_view(&env);
    let img = env.render();
    assert_eq!((img.width(), img.height()), (2 * 600 + 8, 600));
    // Out-of-range actions are errors, not panics.
    assert!(env.step(9).is_err());
}

#[test]
fn the_view_stays_the_projection_along_random_episodes() {
    // Random allowed moves over an episode of the clearing 2D lidar: voxels first seen by rays
    // without a return, obstacles appearing and clearing; the view must follow all of them.
    use rand::{RngExt, SeedableRng};
    let mut env = env2(|c| c.stop_discovered = 1.0);
    for seed in [3u64, 11] {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let (_, mut info) = env.reset(Some(seed), &ResetOptions::default()).unwrap();
        for step in 0..120 {
            let ok: Vec<usize> = (0..9).filter(|&a| info.action_mask[a]).collect();
            info = env.step(ok[rng.random_range(0..ok.len())]).unwrap().4;
            if step % 8 == 0 {
                check_view(&env);
            }
        }
    }
}

#[test]
fn the_3d_view_is_the_projection_too() {
    let sh = shared("coverage-3d", |c| c.worlds = vec!["tree".into()]);
    let mut env = ExploreEnv::<3>::new(sh).unwrap();
    let (mut obs, _) = env.reset(Some(2), &ResetOptions::default()).unwrap();
    let mut policy = make_step_policy::<3>(StepPolicyKind::Goal(PolicyKind::ClosestFrontier), 1);
    for _ in 0..6 {
        let a = policy.act(&env.turn(&obs).unwrap()).unwrap();
        obs = env.step(a).unwrap().0;
    }
    check_view(&env);
    assert!(env.observation_space().contains(&{
        let mut o = vec![0.0; env.observation_space().len()];
        env.observe(&mut o);
        o
    }));
}

#[test]
fn the_same_seed_reproduces_an_episode() {
    let run = |seed: u64| {
        let mut env = env2(|_| {});
        let (obs0, _) = env.reset(Some(seed), &ResetOptions::default()).unwrap();
        let mut policy = make_step_policy::<2>(StepPolicyKind::Random, 5);
        let mut trace = vec![obs0.iter().map(|v| v.to_bits()).collect::<Vec<u32>>()];
        let mut rewards = Vec::new();
        let mut obs = obs0;
        for _ in 0..20 {
            let a = policy.act(&env.turn(&obs).unwrap()).unwrap();
            let (o, r, _, _, _) = env.step(a).unwrap();
            trace.push(o.iter().map(|v| v.to_bits()).collect());
            obs = o;
            rewards.push(r.to_bits());
        }
        (trace, rewards)
    };
    let (a, b, c) = (run(11), run(11), run(12));
    assert!(a == b, "same seed, same episode");
    assert!(a.0[0] != c.0[0] || a.1 != c.1, "another seed, another episode");
}

#[test]
fn terminated_and_truncated() {
    // max_steps = 3 and an unreachable ratio: truncated at step 3, never terminated.
    let mut env = env2(|c| {
        c.max_steps = 3;
        c.stop_discovered = 1.0;
    });
    env.reset(Some(1), &ResetOptions::default()).unwrap();
    for k in 1..=3 {
        let (_, _, te, tr, info) = env.step(0).unwrap();
        assert_eq!(info.step, k);
        assert!(!te);
        assert_eq!(tr, k == 3);
    }
    assert!(env.step(0).is_err(), "stepping a finished episode is an error");
    // A ratio already reached by the first scan: terminated on the first step, not truncated.
    let mut env = env2(|c| c.stop_discovered = 0.01);
    let (_, info) = env.reset(Some(1), &ResetOptions::default()).unwrap();
    assert!(info.discovered >= 0.01);
    let (_, _, te, tr, _) = env.step(0).unwrap();
    assert!(te && !tr);
}

#[test]
fn rewards_are_the_task_measure_minus_penalties() {
    let mut env = env2(|c| {
        c.reward.stay_penalty = 0.25;
        c.reward.collision_penalty = 2.0;
    });
    let (_, info) = env.reset(Some(3), &ResetOptions::default()).unwrap();
    // Quality: the reward is the increase of the heatmap total, minus the stay penalty.
    let (_, r, _, _, after) = env.step(0).unwrap();
    assert!((r - (after.heatmap_total - info.heatmap_total - 0.25)).abs() < 1e-9);
    // A masked move is refused: the robot stays and pays the collision penalty.
    if let Some(a) = (1..9).find(|&a| !after.action_mask[a]) {
        let (_, r, _, _, i) = env.step(a).unwrap();
        assert!(i.collision && i.cell == after.cell);
        assert!((r - (i.heatmap_total - after.heatmap_total - 2.0)).abs() < 1e-9);
    }
    // Coverage: newly discovered m² times the scale.
    let mut env = ExploreEnv::<2>::new(shared("coverage-2d", |c| c.reward.scale = 1.0)).unwrap();
    let (_, i0) = env.reset(Some(3), &ResetOptions::default()).unwrap();
    let a = (1..9).find(|&a| i0.action_mask[a]).expect("a free neighbour at the start");
    let (_, r, _, _, i1) = env.step(a).unwrap();
    let roi_m2 = 58.0 * 58.0;
    assert!((r - (i1.discovered - i0.discovered) * roi_m2).abs() < 1e-6, "{r}");
}

#[test]
fn autoreset_next_step_and_same_step() {
    let mk = |mode| {
        let sh = shared("quality-2d", |c| c.max_steps = 2);
        let envs = (0..3).map(|_| ExploreEnv::<2>::new(sh.clone()).unwrap()).collect();
        VecEnv::new(envs, mode).unwrap()
    };
    // NEXT_STEP: the step that ends returns the last observation; the next one resets.
    let mut v = mk(AutoReset::NextStep);
    v.reset(4).unwrap();
    let first: Vec<f32> = v.obs_of(1).to_vec();
    v.step(&[0, 0, 0]).unwrap();
    let s = v.step(&[0, 0, 0]).unwrap();
    assert!(s.truncated.iter().all(|&t| t) && s.infos.iter().all(|i| i.step == 2));
    let s = v.step(&[5, 5, 5]).unwrap();
    assert!(s.infos.iter().all(|i| i.step == 0), "reset, action ignored");
    assert!(s.rewards.iter().all(|&r| r == 0.0) && !s.truncated[0] && !s.terminated[0]);
    assert!(v.obs_of(1) != first.as_slice(), "episode 1 of env 1 is another world than episode 0");
    // SAME_STEP: the ending step returns the next episode's first observation, and the final one.
    let mut w = mk(AutoReset::SameStep);
    w.reset(4).unwrap();
    w.step(&[0, 0, 0]).unwrap();
    let s = w.step(&[0, 0, 0]).unwrap();
    assert!(s.truncated.iter().all(|&t| t));
    assert!(s.infos.iter().all(|i| i.step == 0) && s.final_info.iter().all(|i| i.unwrap().step == 2));
    assert!(s.final_obs.iter().all(|o| o.as_ref().unwrap().len() == w.obs_len()));
    // The new episodes are those NEXT_STEP starts one step later.
    let s2 = v.step(&[0, 0, 0]).unwrap();
    assert!(s2.infos.iter().all(|i| i.step == 1));
    let mut next = mk(AutoReset::NextStep);
    next.reset(4).unwrap();
    for _ in 0..3 {
        next.step(&[0, 0, 0]).unwrap();
    }
    assert_eq!(next.obs, w.obs, "SAME_STEP's fresh observation = NEXT_STEP's after its reset step");
}

#[test]
fn a_vec_env_gives_the_same_results_for_any_thread_count() {
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let sh = shared("quality-2d", |c| c.max_steps = 6);
            let envs = (0..4).map(|_| ExploreEnv::<2>::new(sh.clone()).unwrap()).collect();
            let mut v = VecEnv::new(envs, AutoReset::NextStep).unwrap();
            let mut infos = v.reset(9).unwrap();
            let mut rewards = Vec::new();
            for t in 0..10 {
                let acts: Vec<usize> = infos
                    .iter()
                    .enumerate()
                    .map(|(i, info)| (0..9).filter(|&a| info.action_mask[a]).nth((i + t) % 2).unwrap_or(0))
                    .collect();
                let s = v.step(&acts).unwrap();
                rewards.extend(s.rewards.iter().map(|r| r.to_bits()));
                infos = s.infos;
            }
            (v.obs.iter().map(|x| x.to_bits()).collect::<Vec<_>>(), rewards)
        })
    };
    assert!(run(1) == run(2));
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 6, ..ProptestConfig::default() })]

    /// Random actions, masked or not: no panic, discovered never decreases, rewards finite, the
    /// robot never inside an obstacle (clear of the world's true surfaces by its radius).
    #[test]
    fn invariants_under_random_actions(seed in 0u64..1000, actions in prop::collection::vec(0usize..9, 40)) {
        let mut env = env2(|c| c.max_steps = 40);
        let (_, mut last) = env.reset(Some(seed), &ResetOptions::default()).unwrap();
        for a in actions {
            let (obs, r, te, tr, info) = env.step(a).unwrap();
            prop_assert!(r.is_finite());
            prop_assert!(info.discovered >= last.discovered - 1e-12);
            prop_assert!(env.observation_space().contains(&obs));
            let e = env.episode().unwrap();
            prop_assert!(e.sim().world.scene.clear_of(info.position, env.cfg().robot.radius, &[0.45]));
            let c = e.view().cells[e.view().spec.linear(info.cell)];
            prop_assert!(c != Cell::Unknown || info.step == 0 || info.cell == last.cell);
            // A refused move is masked from then on, from the same cell.
            if info.collision && a != 0 {
                prop_assert_eq!(info.cell, last.cell);
                prop_assert!(!info.action_mask[a]);
            }
            last = info;
            if te || tr {
                break;
            }
        }
    }
}

/// Runs `actions` (the first allowed one of each list entry's preference) from seed `seed` and
/// returns each step's reward and the heatmap values after the reset and after each step.
fn rollout(env: &mut ExploreEnv<2>, seed: u64, steps: usize) -> (Vec<f64>, Vec<Vec<f32>>, Vec<usize>) {
    use rand::{RngExt, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x77);
    let (_, mut info) = env.reset(Some(seed), &ResetOptions::default()).unwrap();
    let (mut rewards, mut heat, mut acts) = (Vec::new(), Vec::new(), Vec::new());
    heat.push(env.episode().unwrap().heatmap().values().to_vec());
    for _ in 0..steps {
        let ok: Vec<usize> = (0..9).filter(|&a| info.action_mask[a]).collect();
        let a = ok[rng.random_range(0..ok.len())];
        let (_, r, term, trunc, i) = env.step(a).unwrap();
        info = i;
        rewards.push(r);
        acts.push(a);
        heat.push(env.episode().unwrap().heatmap().values().to_vec());
        if term || trunc {
            break;
        }
    }
    (rewards, heat, acts)
}

#[test]
fn reward_variants_pay_what_their_keys_say() {
    // The same seed and (random, seeded) actions in the thesis's reward and in each variant:
    // the dynamics are the same, so every variant's reward follows from the thesis's gains.
    let seed = 5;
    let mut base = env2(|c| c.max_steps = 40);
    let (r0, heat, acts) = rollout(&mut base, seed, 40);
    let pen = |a: usize| if a == 0 { 0.1 } else { 0.0 };
    assert!(r0.iter().any(|&r| r > 1.0), "the episode gains predicted quality");

    // remaining_weight + time_cost: gain × (T − t + 1)/T − cost.
    let mut rw = env2(|c| {
        c.max_steps = 40;
        c.reward.remaining_weight = true;
        c.reward.time_cost = 0.25;
    });
    let (r1, _, acts1) = rollout(&mut rw, seed, 40);
    assert_eq!(acts, acts1);
    for (t, ((&a, &b), &act)) in r0.iter().zip(&r1).zip(&acts).enumerate() {
        let gain = a + pen(act);
        let want = gain * (40 - (t + 1) + 1) as f64 / 40.0 - 0.25 - pen(act);
        assert!((b - want).abs() < 1e-9, "step {}: {b} vs {want}", t + 1);
    }

    // revisit = 0.5: each cuboid's change × 0.5^(earlier steps in which it rose), worked out
    // here from the heatmap snapshots.
    let mut rv = env2(|c| {
        c.max_steps = 40;
        c.reward.revisit = 0.5;
    });
    let (r2, _, acts2) = rollout(&mut rv, seed, 40);
    assert_eq!(acts, acts2);
    let mut rises = vec![0i32; heat[0].len()];
    let mut diminished = false;
    for (t, (&b, &act)) in r2.iter().zip(&acts).enumerate() {
        let mut want = -pen(act);
        for c in 0..rises.len() {
            let d = (heat[t + 1][c] - heat[t][c]) as f64;
            if d != 0.0 {
                want += 0.5f64.powi(rises[c]) * d;
                diminished |= rises[c] > 0;
                rises[c] += (d > 0.0) as i32;
            }
        }
        assert!((b - want).abs() < 1e-6, "step {}: {b} vs {want}", t + 1);
    }
    assert!(diminished, "some cuboid rose twice, so its second change was paid less");
    assert!(r2.iter().sum::<f64>() < r0.iter().sum::<f64>(), "diminishing returns pay less in all");
}

#[test]
fn the_time_channel_holds_the_share_of_the_step_budget() {
    let mut env = env2(|c| {
        c.max_steps = 20;
        c.observation.time_channel = true;
    });
    let (obs, _) = env.reset(Some(3), &ResetOptions::default()).unwrap();
    assert_eq!(env.observation_space().shape, vec![4, 60, 60]);
    assert!(obs[3 * 3600..].iter().all(|&v| v == 0.0));
    for t in 1..=5 {
        let (obs, ..) = env.step(0).unwrap();
        assert!(obs[3 * 3600..].iter().all(|&v| v == t as f32 / 20.0), "step {t}");
    }
    let mut env = env2(|c| {
        c.observation.stat_channels = true;
        c.observation.time_channel = true;
    });
    env.reset(Some(3), &ResetOptions::default()).unwrap();
    let (obs, ..) = env.step(0).unwrap();
    assert_eq!(obs.len(), 8 * 3600, "the time channel comes after the statistics");
    assert!(obs[7 * 3600..].iter().all(|&v| v == 1.0 / 300.0));
}

#[test]
fn qroi_is_q_times_observed_over_the_region_on_a_real_episode() {
    // After a few random moves: the tracker's qroi equals Q × observed / region cuboids and
    // the sum of every observed region cuboid's Q term (COV in U_occ, 1 − L1/N in U_empty)
    // over the region's cuboid count, computed here from a whole-map evaluation.
    use sylva_env::quality::{QualityConfig, Set, evaluate};
    let mut env = env2(|_| {});
    rollout(&mut env, 9, 30);
    let (gt, mut tracker) = env.q_tracker().unwrap();
    let e = env.episode().unwrap();
    let s = tracker.update(&e.sim().map, &e.sim().stats, &gt);
    assert!(s.observed > 20 && s.observed < s.cuboids, "a partly observed region");
    assert!((s.qroi - s.q * s.observed as f64 / s.cuboids as f64).abs() < 1e-12);
    let counts = e.sim().stats.spec.shape;
    let n = env.cfg().map.cuboid;
    let cubs = evaluate(&e.sim().map.to_grid(), &gt, n, &QualityConfig::default(), |c| {
        c[0] >= 1 && c[1] >= 1 && c[0] + 1 < counts[0] && c[1] + 1 < counts[1]
    });
    assert_eq!(cubs.len(), s.cuboids);
    let voxels = (n * n) as f64;
    let sum: f64 = cubs
        .iter()
        .filter(|c| c.observed)
        .map(|c| match c.set {
            Set::Occ => c.metrics.cov.unwrap(),
            Set::Empty => 1.0 - c.metrics.l1.unwrap() / voxels,
        })
        .sum();
    assert!((s.qroi - sum / cubs.len() as f64).abs() < 1e-9, "{} vs {}", s.qroi, sum / cubs.len() as f64);
    // The split: each set's observed terms over that set's cuboids (by the ground truth), and
    // qroi their weighted sum.
    let occ: Vec<_> = cubs.iter().filter(|c| c.set == Set::Occ).collect();
    let empty: Vec<_> = cubs.iter().filter(|c| c.set == Set::Empty).collect();
    assert!(!occ.is_empty() && !empty.is_empty(), "both sets in the region");
    assert_eq!(s.cuboids_occ, occ.len());
    let occ_sum: f64 = occ.iter().filter(|c| c.observed).map(|c| c.metrics.cov.unwrap()).sum();
    let empty_sum: f64 =
        empty.iter().filter(|c| c.observed).map(|c| 1.0 - c.metrics.l1.unwrap() / voxels).sum();
    assert!((s.qocc - occ_sum / occ.len() as f64).abs() < 1e-9, "qocc {}", s.qocc);
    assert!((s.qempty - empty_sum / empty.len() as f64).abs() < 1e-9, "qempty {}", s.qempty);
    let weighted = (s.qocc * occ.len() as f64 + s.qempty * empty.len() as f64) / cubs.len() as f64;
    assert!((s.qroi - weighted).abs() < 1e-12);
}

#[test]
fn the_all_layers_reward_pays_the_predicted_quality_of_every_layer() {
    // 3D: the observation's heatmap channel (ground) and layer channels (1 m and 2 m layers)
    // sum to the measure whose increase `all_layers` pays.
    let sh = shared("quality-3d", |c| {
        c.max_steps = 6;
        c.reward.all_layers = true;
        c.observation.layer_channels = true;
    });
    let mut env = ExploreEnv::<3>::new(sh).unwrap();
    assert_eq!(env.observation_space().shape, vec![5, 60, 60]);
    let (obs, mut info) = env.reset(Some(4), &ResetOptions::default()).unwrap();
    let total = |obs: &[f32]| -> f64 {
        [0usize, 3, 4]
            .iter()
            .map(|&c| obs[c * 3600..(c + 1) * 3600].iter().map(|&v| v as f64).sum::<f64>())
            .sum()
    };
    let (mut before, ground0) = (total(&obs), info.heatmap_total);
    assert!(obs[3 * 3600..5 * 3600].iter().all(|v| (0.0..=1.0).contains(v)));
    let upper0: f64 = obs[3 * 3600..5 * 3600].iter().map(|&v| v as f64).sum();
    assert!(upper0 > 1.0, "the first scan sees cuboids above the ground layer");
    assert!(ground0 > 1.0);
    for _ in 0..4 {
        let a = (1..9).find(|&a| info.action_mask[a]).unwrap_or(0);
        let (obs, r, _, _, i) = env.step(a).unwrap();
        info = i;
        let pen = if a == 0 { 0.1 } else { 0.0 };
        let now = total(&obs);
        assert!((r + pen - (now - before)).abs() < 1e-2, "{r} vs {}", now - before);
        before = now;
    }
    // 2D tasks have one layer: the keys are refused.
    let (mut c2, _) = load("quality-2d").unwrap();
    c2.reward.all_layers = true;
    use sylva_env::config::Validate;
    let e = c2.validate("t.toml").err().unwrap().to_string();
    assert!(e.contains("all_layers") && e.lines().count() == 1, "{e}");
}

#[test]
fn the_frontier_channel_is_the_free_path_distance_to_the_nearest_frontier() {
    // Checked against a brute-force relaxation over the observation's own occupancy channel
    // (free 0, unknown 0.5, occupied 1), after the time channel.
    let sh = shared("quality-2d", |c| {
        c.max_steps = 20;
        c.observation.time_channel = true;
        c.observation.frontier_channel = true;
    });
    let mut env = ExploreEnv::<2>::new(sh).unwrap();
    assert_eq!(env.observation_space().shape, vec![5, 60, 60]);
    let (mut obs, mut info) = env.reset(Some(7), &ResetOptions::default()).unwrap();
    let (nx, ny) = (60i64, 60i64);
    for step in 0..6 {
        let occ = &obs[3600..7200];
        let free = |i: i64, j: i64| occ[(i * ny + j) as usize] == 0.0;
        let unknown = |i: i64, j: i64| occ[(i * ny + j) as usize] == 0.5;
        let around = |i: i64, j: i64| {
            (-1..=1i64)
                .flat_map(move |a| (-1..=1i64).map(move |b| (i + a, j + b)))
                .filter(move |&(a, b)| (a, b) != (i, j) && a >= 0 && b >= 0 && a < nx && b < ny)
        };
        let mut d = vec![u32::MAX; 3600];
        for i in 0..nx {
            for j in 0..ny {
                if free(i, j) && around(i, j).any(|(a, b)| unknown(a, b)) {
                    d[(i * ny + j) as usize] = 0;
                }
            }
        }
        let mut changed = true;
        while changed {
            changed = false;
            for i in 0..nx {
                for j in 0..ny {
                    let c = (i * ny + j) as usize;
                    if !free(i, j) {
                        continue;
                    }
                    let best = around(i, j).map(|(a, b)| d[(a * ny + b) as usize]).min().unwrap();
                    if best != u32::MAX && best + 1 < d[c] {
                        d[c] = best + 1;
                        changed = true;
                    }
                }
            }
        }
        assert!(d.iter().filter(|&&v| v == 0).count() > 0, "step {step}: some frontier");
        let time = &obs[3 * 3600..4 * 3600];
        assert!(time.iter().all(|&t| t == step as f32 / 20.0));
        for (c, &v) in obs[4 * 3600..].iter().enumerate() {
            let want = if d[c] == u32::MAX { 1.0 } else { (d[c] as f32 / 60.0).min(1.0) };
            assert_eq!(v, want, "step {step} cell {c}");
        }
        let a = (1..9).find(|&a| info.action_mask[a]).unwrap_or(0);
        let (o, _, _, _, i) = env.step(a).unwrap();
        (obs, info) = (o, i);
    }
}

#[test]
fn the_tree_planners_drive_the_rl_env_through_the_planner() {
    // `all` holds them, and the trainer's `[demo]`/`[recovery]` names parse.
    let all = StepPolicyKind::parse_list("all").unwrap();
    for name in ["rh-nbv", "nbt-nobs", "nbt-quality"] {
        let k = StepPolicyKind::parse(name).unwrap();
        assert!(all.contains(&k) && k.name() == name);
    }
    for name in ["rh-nbv", "nbt-nomega"] {
        let mut env = env2(|_| {});
        let (mut obs, info) = env.reset(Some(5), &ResetOptions::default()).unwrap();
        let start = info.cell;
        let mut policy = make_step_policy::<2>(StepPolicyKind::parse(name).unwrap(), 2);
        policy.reset(&env.turn(&obs).unwrap()).unwrap();
        let mut moved = 0;
        for _ in 0..20 {
            let a = policy.act(&env.turn(&obs).unwrap()).unwrap();
            assert!(env.action_mask()[a], "{name}: allowed actions only");
            let (o, _, _, _, info) = env.step(a).unwrap();
            obs = o;
            moved += (a != 0 && !info.collision) as usize;
        }
        assert!(moved >= 15, "{name}: {moved} of 20 steps moved");
        assert_ne!(env.turn(&obs).unwrap().info.cell, start, "{name} left its start");
    }
}
