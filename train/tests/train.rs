//! The smoke training run end to end: outputs, TensorBoard records, falling loss, determinism.

use std::path::PathBuf;
use sylva_train::{METRICS, TrainConfig, load_config, tb, train};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sylva-train-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// metrics.csv's rows after the header, as numbers (NaN for an empty field).
fn numeric_rows(csv: &str) -> Vec<Vec<f64>> {
    csv.lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse::<f64>().unwrap_or(f64::NAN)).collect())
        .collect()
}

fn smoke() -> TrainConfig {
    load_config("smoke").unwrap().0
}

/// metrics.csv without the wall-clock columns (time_s and the speeds).
fn deterministic_part(csv: &str) -> Vec<Vec<String>> {
    csv.lines()
        .map(|l| {
            l.split(',')
                .enumerate()
                .filter(|(i, _)| *i != 2 && *i < 3 + METRICS.len() - 2)
                .map(|(_, v)| v.to_string())
                .collect()
        })
        .collect()
}

#[test]
fn smoke_run_writes_logs_and_lowers_the_loss() {
    let out = tmp("smoke");
    let cfg = TrainConfig { learner_steps: 80, ..smoke() };
    let dir = train(&cfg, &out, |_, _, _| {}).unwrap();
    let csv = std::fs::read_to_string(dir.metrics()).unwrap();
    let header = format!("step,env_steps,time_s,{}", METRICS.join(","));
    assert_eq!(csv.lines().next().unwrap(), header);
    let rows = numeric_rows(&csv);
    assert_eq!(rows.len(), 8);
    assert_eq!(rows.last().unwrap()[0], 80.0);
    let (first, last) = (rows[0][3], rows.last().unwrap()[3]);
    assert!(last < 0.8 * first, "loss/total {first} → {last}");
    // Some episode ended and was measured: coverage and Q are ratios.
    let ep: Vec<&Vec<f64>> = rows.iter().filter(|r| r[10] >= 1.0).collect();
    assert!(!ep.is_empty());
    assert!(ep.iter().all(|r| (0.0..=1.0).contains(&r[8]) && (0.0..=1.0).contains(&r[9])));
    // TensorBoard: every record's CRCs check, the scalars are the CSV's.
    let events: Vec<_> = std::fs::read_dir(dir.tb()).unwrap().flatten().collect();
    assert_eq!(events.len(), 1);
    assert!(events[0].file_name().to_string_lossy().starts_with("events.out.tfevents."));
    let scalars = tb::read_scalars(&events[0].path()).unwrap();
    for tag in METRICS {
        assert!(scalars.iter().any(|(t, _, _)| t == tag), "{tag} missing");
    }
    let loss: Vec<(u64, f32)> =
        scalars.iter().filter(|(t, _, _)| t == "loss/total").map(|(_, s, v)| (*s, *v)).collect();
    assert_eq!(loss.len(), 8);
    assert_eq!(loss[0], (10, rows[0][3] as f32));
    // The resolved configs read back.
    let text = std::fs::read_to_string(out.join("config.toml")).unwrap();
    let back: TrainConfig = toml::from_str(&text).unwrap();
    assert_eq!(back, cfg);
    assert!(out.join("task.toml").is_file());
    // A run folder that is not empty is refused.
    let err = train(&cfg, &out, |_, _, _| {}).err().unwrap();
    assert!(err.to_string().contains("not empty"), "{err}");
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn the_same_seed_gives_the_same_run_on_any_thread_count() {
    let cfg = TrainConfig { learner_steps: 30, ..smoke() };
    let run = |threads: usize, name: &str| {
        let out = tmp(name);
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        let dir = pool.install(|| train(&cfg, &out, |_, _, _| {})).unwrap();
        let csv = std::fs::read_to_string(dir.metrics()).unwrap();
        let _ = std::fs::remove_dir_all(&out);
        deterministic_part(&csv)
    };
    let a = run(1, "t1");
    assert_eq!(a, run(2, "t2"));
    assert_eq!(a, run(2, "t2b"));
}

#[test]
fn bad_configs_name_the_key() {
    let bad = |text: &str, needle: &str| {
        let e = sylva_env::config::parse::<TrainConfig>(text, "t.toml").err().unwrap().to_string();
        assert!(e.contains(needle), "{e}");
        assert_eq!(e.lines().count(), 1);
    };
    bad("task = \"coverage-2d\"\nlearner_steps = 10\nbogus = 1\n", "bogus");
    bad("task = \"coverage-2d\"\nlearner_steps = 0\n", "learner_steps");
    bad("task = \"coverage-2d\"\nlearner_steps = 5\n[search]\nsimulations = 0\n", "search.simulations");
    bad("task = \"coverage-2d\"\nlearner_steps = 5\n[learner]\nlr = 2.0\n", "learner.lr");
    bad("task = \"coverage-2d\"\nlearner_steps = 5\n[net]\nframes = 0\n", "net.frames");
    let e = load_config("nope").err().unwrap().to_string();
    assert!(e.contains("unknown train preset `nope`"), "{e}");
}

fn ckpt_cfg() -> TrainConfig {
    TrainConfig { checkpoint_every: 20, keep_checkpoints: 2, ..smoke() }
}

fn weights(dir: &std::path::Path, cfg: &TrainConfig) -> Vec<f32> {
    use burn::module::Module;
    let meta = sylva_train::checkpoint::read_meta(dir).unwrap();
    let device = burn::tensor::Device::flex();
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0);
    let net = sylva_agent::net::MuZeroNet::new(&cfg.net, &meta.io, &device, &mut rng).unwrap();
    net.try_load_file(dir.join("model.bpk")).unwrap().flat_weights()
}

#[test]
fn resume_is_exact_and_damaged_checkpoints_fall_back() {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    pool.install(|| {
        let (a, b) = (tmp("resume-a"), tmp("resume-b"));
        let half = TrainConfig { learner_steps: 40, ..ckpt_cfg() };
        let full = TrainConfig { learner_steps: 80, ..ckpt_cfg() };
        train(&half, &a, |_, _, _| {}).unwrap();
        // Keeps the last 2: the one near 20 and the final one at 40.
        let kept: Vec<u64> = sylva_train::checkpoint::list(&a).iter().map(|c| c.0).collect();
        assert_eq!(kept.len(), 2);
        assert_eq!(kept[0], 40);
        let mut said = None;
        sylva_train::resume(&full, &a, |n| said = Some(n), |w| panic!("{w}"), |_, _, _| {}).unwrap();
        assert_eq!(said, Some(40));
        train(&full, &b, |_, _, _| {}).unwrap();
        let ca = std::fs::read_to_string(a.join("metrics.csv")).unwrap();
        let cb = std::fs::read_to_string(b.join("metrics.csv")).unwrap();
        assert_eq!(deterministic_part(&ca), deterministic_part(&cb));
        let (wa, wb) =
            (weights(&a.join("checkpoints/step-80"), &full), weights(&b.join("checkpoints/step-80"), &full));
        assert_eq!(wa.len(), wb.len());
        assert!(wa == wb, "weights differ after resume");
        // Damage the newest checkpoint: resume warns and continues from the previous one.
        let newest = sylva_train::checkpoint::list(&a)[0].1.clone();
        let f = newest.join("replay.bin");
        let mut bytes = std::fs::read(&f).unwrap();
        let k = bytes.len() / 2;
        bytes[k] ^= 0xff;
        std::fs::write(&f, bytes).unwrap();
        let mut warned = Vec::new();
        let mut said = None;
        let more = TrainConfig { learner_steps: 90, ..ckpt_cfg() };
        sylva_train::resume(&more, &a, |n| said = Some(n), |w| warned.push(w.to_string()), |_, _, _| {})
            .unwrap();
        assert_eq!(warned.len(), 1, "{warned:?}");
        assert!(warned[0].contains("checksum"), "{warned:?}");
        assert!(said.unwrap() < 80);
        // Another network: a one-line error naming what differs.
        let mut other = more.clone();
        other.net.latent = 48;
        let e = sylva_train::resume(&other, &a, |_| {}, |_| {}, |_, _, _| {}).err().unwrap().to_string();
        assert!(e.contains("[net]") && e.lines().count() == 1, "{e}");
        // No checkpoint at all: an error.
        let c = tmp("resume-c");
        std::fs::create_dir_all(&c).unwrap();
        let e = sylva_train::resume(&more, &c, |_| {}, |_| {}, |_, _, _| {}).err().unwrap().to_string();
        assert!(e.contains("no checkpoint"), "{e}");
        for d in [a, b, c] {
            let _ = std::fs::remove_dir_all(d);
        }
    });
}

#[test]
fn demonstration_games_are_the_baselines_own_episodes() {
    use sylva_env::rl::{Env, ExploreEnv, ResetOptions, StepPolicyKind, TaskShared, make_step_policy};
    let out = tmp("demo");
    let demo = sylva_train::DemoConfig { policy: "closest-frontier".into(), envs: 2, until_step: 1 << 30 };
    let cfg = TrainConfig { learner_steps: 20, checkpoint_every: 20, demo: Some(demo), ..smoke() };
    train(&cfg, &out, |_, _, _| {}).unwrap();
    let ckpt = sylva_train::checkpoint::list(&out)[0].1.clone();
    let mut r = std::io::BufReader::new(std::fs::File::open(ckpt.join("replay.bin")).unwrap());
    let replay = sylva_agent::replay::codec::read_replay(&mut r).unwrap();
    let games: Vec<&sylva_agent::replay::Game> =
        (0..replay.games() as u64).filter_map(|id| replay.game(id)).collect();
    assert!(games.len() >= 8, "{} games", games.len());
    // A demonstration's policy target is the one-hot of its action at every step; the search's
    // games spread their targets.
    let one_hot = |g: &sylva_agent::replay::Game| {
        (0..g.len()).all(|t| {
            let p = &g.policies[t * 9..(t + 1) * 9];
            p[g.actions[t] as usize] == 1.0 && p.iter().sum::<f32>() == 1.0
        })
    };
    let demos: Vec<&&sylva_agent::replay::Game> = games.iter().filter(|g| one_hot(g)).collect();
    assert!(!demos.is_empty() && demos.len() < games.len(), "{} of {}", demos.len(), games.len());
    // Env 0's first episode, played by closest-frontier from the same seeds, is one of them.
    let (task, _) = sylva_train::task_config(&cfg).unwrap();
    let mut env = ExploreEnv::<2>::new(TaskShared::new(task).unwrap()).unwrap();
    let (mut obs, mut info) =
        env.reset(Some(sylva_env::seeds::vec_env(cfg.seed, 0, 0)), &ResetOptions::default()).unwrap();
    let kind = StepPolicyKind::parse("closest-frontier").unwrap();
    let mut p = make_step_policy::<2>(kind, sylva_env::seeds::demonstrator(cfg.seed, 0));
    let mut actions = Vec::new();
    loop {
        let a = p.act(&env.turn(&obs).unwrap()).unwrap();
        assert!(info.action_mask[a]);
        actions.push(a as u8);
        let (o, _, term, trunc, i) = env.step(a).unwrap();
        (obs, info) = (o, i);
        if term || trunc {
            break;
        }
    }
    assert!(demos.iter().any(|g| g.actions == actions), "closest-frontier's episode {actions:?}");
    let _ = std::fs::remove_dir_all(&out);
}

/// Train `cfg(20)`, resume it to `cfg(60)` and train `cfg(60)` uninterrupted (one thread): the
/// same metrics (wall-clock columns aside) and bit-identical weights.
fn assert_resume_exact(name: &str, cfg: impl Fn(u64) -> TrainConfig + Sync) {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    pool.install(|| {
        let (a, b) = (tmp(&format!("{name}-a")), tmp(&format!("{name}-b")));
        train(&cfg(20), &a, |_, _, _| {}).unwrap();
        sylva_train::resume(&cfg(60), &a, |_| {}, |w| panic!("{w}"), |_, _, _| {}).unwrap();
        train(&cfg(60), &b, |_, _, _| {}).unwrap();
        let ca = std::fs::read_to_string(a.join("metrics.csv")).unwrap();
        let cb = std::fs::read_to_string(b.join("metrics.csv")).unwrap();
        assert_eq!(deterministic_part(&ca), deterministic_part(&cb));
        let w = |d: &std::path::Path| weights(&d.join("checkpoints/step-60"), &cfg(60));
        assert!(w(&a) == w(&b), "weights differ after resume");
        for d in [a, b] {
            let _ = std::fs::remove_dir_all(d);
        }
    });
}

#[test]
fn resume_is_exact_with_demonstrations_in_progress() {
    // Stopped at step 20 while the demonstrators' games are half played (24-step episodes).
    let demo = sylva_train::DemoConfig { policy: "closest-frontier".into(), envs: 3, until_step: 50 };
    assert_resume_exact("demo-resume", |steps| TrainConfig {
        learner_steps: steps,
        demo: Some(demo.clone()),
        ..ckpt_cfg()
    });
}

#[test]
fn a_stalled_self_play_game_is_driven_by_the_recovery() {
    use sylva_env::rl::make_step_policy;
    use sylva_env::rl::{Env, ExploreEnv, RecoveryConfig, ResetOptions, StepPolicyKind, TaskShared};
    // min_gain 1: every game counts as stalled once it has `window` = 12 steps, so the closest
    // frontier drives steps 13..=24 of the smoke config's 24-step episodes (an escalation would
    // come after 12 more).
    let out = tmp("recovery");
    let rule = RecoveryConfig { window: 12, min_gain: 1.0, ..Default::default() };
    let cfg = TrainConfig { learner_steps: 20, checkpoint_every: 20, recovery: Some(rule), ..smoke() };
    train(&cfg, &out, |_, _, _| {}).unwrap();
    let ckpt = sylva_train::checkpoint::list(&out)[0].1.clone();
    let mut r = std::io::BufReader::new(std::fs::File::open(ckpt.join("replay.bin")).unwrap());
    let replay = sylva_agent::replay::codec::read_replay(&mut r).unwrap();
    let games: Vec<&sylva_agent::replay::Game> =
        (0..replay.games() as u64).filter_map(|id| replay.game(id)).collect();
    assert!(games.len() >= 8, "{} games", games.len());
    let one_hot = |g: &sylva_agent::replay::Game, t: usize| {
        let p = &g.policies[t * 9..(t + 1) * 9];
        p[g.actions[t] as usize] == 1.0 && p.iter().sum::<f32>() == 1.0
    };
    // The first 12 actions are the search's (targets spread), the later ones the planner's.
    assert!(games.iter().all(|g| (12..g.len()).all(|t| one_hot(g, t))));
    assert!(games.iter().all(|g| (0..12.min(g.len())).any(|t| !one_hot(g, t))));
    assert!(games.iter().any(|g| g.len() > 12));
    // Env 0's first game: the search's 12 actions, then closest-frontier's moves from there.
    let (task, _) = sylva_train::task_config(&cfg).unwrap();
    let mut env = ExploreEnv::<2>::new(TaskShared::new(task).unwrap()).unwrap();
    let kind = StepPolicyKind::parse("closest-frontier").unwrap();
    let mut replayed = |g: &sylva_agent::replay::Game| {
        let (mut obs, _) =
            env.reset(Some(sylva_env::seeds::vec_env(cfg.seed, 0, 0)), &ResetOptions::default()).unwrap();
        let mut actions = Vec::new();
        let mut p = make_step_policy::<2>(kind, sylva_env::seeds::recovery(cfg.seed, 0, 0));
        loop {
            let a = if actions.len() < 12 {
                *g.actions.get(actions.len())? as usize
            } else {
                p.act(&env.turn(&obs).unwrap()).unwrap()
            };
            actions.push(a as u8);
            let (o, _, term, trunc, _) = env.step(a).unwrap();
            obs = o;
            if term || trunc {
                return Some(actions);
            }
        }
    };
    let found = games.iter().filter(|g| g.len() > 12).any(|g| replayed(g).as_ref() == Some(&g.actions));
    assert!(found, "no game is env 0's first episode under the recovery");
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn resume_is_exact_with_recoveries_in_progress() {
    // Stopped at step 20 with every self-play game in a recovery (min_gain 1), some of them
    // escalated to random frontiers (whose draws must be restored too).
    let rule = sylva_env::rl::RecoveryConfig { window: 3, min_gain: 1.0, ..Default::default() };
    assert_resume_exact("recovery-resume", |steps| TrainConfig {
        learner_steps: steps,
        recovery: Some(rule.clone()),
        ..ckpt_cfg()
    });
}

#[test]
fn a_stop_request_checkpoints_where_the_run_is_and_resume_continues_exactly() {
    use std::sync::atomic::{AtomicBool, Ordering};
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    pool.install(|| {
        let (a, b) = (tmp("stop-a"), tmp("stop-b"));
        // No regular checkpoint before the end: the stop's is the only one.
        let cfg = TrainConfig { learner_steps: 60, checkpoint_every: 1000, ..smoke() };
        let stop = AtomicBool::new(false);
        let dir = sylva_train::train_until(&cfg, &a, &stop, |step, _, _| {
            if step >= 30 {
                stop.store(true, Ordering::SeqCst);
            }
        })
        .unwrap();
        let at = dir.stopped_at.expect("stopped");
        assert!((30..60).contains(&at), "stopped at {at}");
        let kept: Vec<u64> = sylva_train::checkpoint::list(&a).iter().map(|c| c.0).collect();
        assert_eq!(kept, [at]);
        let mut said = None;
        let end = sylva_train::resume(&cfg, &a, |n| said = Some(n), |w| panic!("{w}"), |_, _, _| {}).unwrap();
        assert_eq!((said, end.stopped_at), (Some(at), None));
        train(&cfg, &b, |_, _, _| {}).unwrap();
        let ca = std::fs::read_to_string(a.join("metrics.csv")).unwrap();
        let cb = std::fs::read_to_string(b.join("metrics.csv")).unwrap();
        assert_eq!(deterministic_part(&ca), deterministic_part(&cb));
        let w = |d: &std::path::Path| weights(&d.join("checkpoints/step-60"), &cfg);
        assert!(w(&a) == w(&b), "weights differ after a stop and resume");
        for d in [a, b] {
            let _ = std::fs::remove_dir_all(d);
        }
    });
}

#[test]
fn actors_feed_a_remote_learner_whose_loss_falls_and_whose_policy_loads() {
    use sylva_train::distributed::{Actor, RemoteLearner};
    let out = tmp("remote");
    let cfg = TrainConfig { learner_steps: 80, ..smoke() };
    let mut learner = RemoteLearner::new(&cfg, &out).unwrap();
    let mut actors: Vec<Actor> = (0..2).map(|i| Actor::new(&cfg, i).unwrap()).collect();
    let err = actors[0].play(1).err().unwrap();
    assert!(err.to_string().contains("set_weights"), "{err}");
    assert!(actors[0].set_weights(b"not weights", 0).is_err());
    let mut first_games: Vec<Option<Vec<u8>>> = vec![None, None];
    while !learner.finished() {
        let w = learner.weights().unwrap();
        for (i, a) in actors.iter_mut().enumerate() {
            a.set_weights(&w, learner.steps()).unwrap();
            let played = a.play(6).unwrap();
            assert_eq!(played.env_steps, 6 * cfg.envs as u64);
            if first_games[i].is_none() && !played.stats.is_empty() {
                first_games[i] = Some(played.games.clone());
            }
            learner.add(&played).unwrap();
        }
        learner.train_due().unwrap();
    }
    // Each actor plays its own episodes.
    assert!(first_games[0].is_some() && first_games[0] != first_games[1]);
    assert_eq!(learner.steps(), 80);
    let csv = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
    assert_eq!(csv.lines().next().unwrap(), format!("step,env_steps,time_s,{}", METRICS.join(",")));
    let rows = numeric_rows(&csv);
    assert_eq!(rows.len(), 8);
    let (first, last) = (rows[0][3], rows.last().unwrap()[3]);
    assert!(last < 0.8 * first, "loss/total {first} → {last}");
    assert!(rows.iter().any(|r| r[10] >= 1.0), "no episode ended");
    // The exported policy plays.
    let policy = learner.export(&out.join("policy")).unwrap();
    let mut player = sylva_agent::exported::Player::load(&policy, None).unwrap();
    let io = player.spec.io;
    player.reset(&vec![0.5; io.channels * io.height * io.width]).unwrap();
    assert!(player.act(&[true; 9]) < 9);
    assert_eq!(player.spec.provenance.learner_steps, 80);
    // A second learner in a folder with a run is refused.
    let err = RemoteLearner::new(&cfg, &out).err().unwrap();
    assert!(err.to_string().contains("not empty"), "{err}");
    let _ = std::fs::remove_dir_all(&out);
}
