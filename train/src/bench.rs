//! `sylva bench selfplay` and `sylva bench learner`: a training config's self-play and
//! gradient steps timed apart, with where the time goes (`sylva_core::phases`).

use super::*;
use sylva_core::phases::{self, PHASES, Phase};

/// Thread-seconds of one phase, and per env step (or per learner step).
#[derive(Clone, Debug, Serialize)]
pub struct PhaseTime {
    /// The phase (`scan`, `map`, `stats`, `heatmap`, `observation`, `search`, `network`,
    /// `reset`, `episode_q`, `other`; the learner's `batch`, `gradient`).
    pub phase: String,
    /// Thread-seconds spent in it over the timed steps.
    pub thread_s: f64,
    /// Milliseconds of one thread per env step (selfplay) or per learner step (learner).
    pub ms_per_step: f64,
}

impl PhaseTime {
    fn new(phase: &str, thread_s: f64, steps: u64) -> PhaseTime {
        PhaseTime { phase: phase.into(), thread_s, ms_per_step: thread_s * 1e3 / steps as f64 }
    }
}

/// `sylva bench selfplay`'s figures.
#[derive(Clone, Debug, Serialize)]
pub struct SelfPlayBench {
    /// The training config.
    pub config: String,
    /// Its task.
    pub task: String,
    /// Envs stepped together (one batched search per step).
    pub envs: usize,
    /// Threads of the pool everything ran on.
    pub threads: usize,
    /// Env steps timed (over all envs), after the warm-up.
    pub env_steps: u64,
    /// Wall-clock seconds of the timed steps.
    pub seconds: f64,
    /// Env steps per second (wall clock).
    pub env_steps_per_s: f64,
    /// `env_steps_per_s` / `threads`.
    pub env_steps_per_s_per_core: f64,
    /// Lidar scans per env step.
    pub scans_per_step: f64,
    /// Thread-seconds per phase. `search` is the search without its network calls; `other` is
    /// the rest of the wall clock × threads (moves, collision checks, rewards, stacking, idle
    /// threads while one thread searches).
    pub phases: Vec<PhaseTime>,
}

/// `sylva bench learner`'s figures.
#[derive(Clone, Debug, Serialize)]
pub struct LearnerBench {
    /// The training config.
    pub config: String,
    /// Threads of the pool the steps ran on.
    pub threads: usize,
    /// Positions per batch and unroll steps K.
    pub batch: usize,
    /// Unroll steps K.
    pub unroll: usize,
    /// Network input: planes × height × width.
    pub input: [usize; 3],
    /// Learner steps timed, after the warm-up.
    pub learner_steps: u64,
    /// Wall-clock seconds of the timed steps.
    pub seconds: f64,
    /// Median wall-clock milliseconds of one step.
    pub median_ms: f64,
    /// Learner steps per second.
    pub steps_per_s: f64,
    /// Thread-seconds of the batch (`batch`) and of the gradient step (`gradient`).
    pub phases: Vec<PhaseTime>,
}

fn phase_name(p: Phase) -> &'static str {
    match p {
        Phase::Scan => "scan",
        Phase::Map => "map",
        Phase::Stats => "stats",
        Phase::Heatmap => "heatmap",
        Phase::Observation => "observation",
        Phase::Search => "search",
        Phase::Network => "network",
        Phase::Reset => "reset",
        Phase::EpisodeQ => "episode_q",
        Phase::Batch => "batch",
        Phase::Gradient => "gradient",
    }
}

/// Self-play of `cfg` (demonstrations and recoveries off: the search chooses every move) with
/// a fresh network: `warmup` steps of every env, then `steps` timed ones, on the current rayon
/// pool.
pub fn bench_selfplay(cfg: &TrainConfig, label: &str, steps: usize, warmup: usize) -> Result<SelfPlayBench> {
    let threads = rayon::current_num_threads();
    let cfg = TrainConfig { demo: None, recovery: None, ..cfg.clone() };
    let (task, task_label) = task_config(&cfg)?;
    let shared = TaskShared::new(task)?;
    let io = io_of(&shared)?;
    cfg.net.encoded(&io)?;
    let learner = Learner::new(cfg.learner.clone(), cfg.net.clone(), io, cfg.seed)?;
    let mut model = learner.inference();
    let mut sp = SelfPlay::new(shared, &cfg, io)?;
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let temp = cfg.temperature_at(0);
    for _ in 0..warmup {
        sp.step(&mut model, temp, &mut rng, 0)?;
    }
    phases::enable(true);
    let mut scanned = 0;
    let t0 = Instant::now();
    for _ in 0..steps {
        let before = scans(&sp);
        sp.step(&mut model, temp, &mut rng, 0)?;
        // A reset episode's scans are all new.
        scanned +=
            scans(&sp).iter().zip(&before).map(|(&a, &b)| if a < b { a } else { a - b }).sum::<usize>();
    }
    let seconds = t0.elapsed().as_secs_f64();
    let mut spent = phases::take();
    phases::enable(false);
    // The search's time holds its network calls: report them apart.
    spent[Phase::Search as usize] -= spent[Phase::Network as usize];
    let env_steps = (steps * cfg.envs) as u64;
    let mut rows: Vec<PhaseTime> = PHASES
        .iter()
        .filter(|p| !matches!(p, Phase::Batch | Phase::Gradient))
        .map(|&p| PhaseTime::new(phase_name(p), spent[p as usize], env_steps))
        .collect();
    let other = (seconds * threads as f64 - rows.iter().map(|r| r.thread_s).sum::<f64>()).max(0.0);
    rows.push(PhaseTime::new("other", other, env_steps));
    let rate = env_steps as f64 / seconds;
    Ok(SelfPlayBench {
        config: label.to_string(),
        task: task_label,
        envs: cfg.envs,
        threads,
        env_steps,
        seconds,
        env_steps_per_s: rate,
        env_steps_per_s_per_core: rate / threads as f64,
        scans_per_step: scanned as f64 / env_steps as f64,
        phases: rows,
    })
}

/// Lidar scans of each env's episode in progress.
fn scans(sp: &SelfPlay) -> Vec<usize> {
    sp.venv.envs.iter().map(|e| e.episode_scans()).collect()
}

/// Gradient steps of `cfg`'s learner on a replay buffer of synthetic games (4 batches of
/// positions at least) of the task's `max_steps`, at most 50, positions each: frames, policies and rewards drawn from a seeded
/// RNG (a step's cost depends on the shapes, not the values). `warmup` steps, then `steps`
/// timed ones, on the current rayon pool.
pub fn bench_learner(cfg: &TrainConfig, label: &str, steps: usize, warmup: usize) -> Result<LearnerBench> {
    use rand::RngExt;
    let threads = rayon::current_num_threads();
    let (task, _) = task_config(cfg)?;
    let io = io_of(&TaskShared::new(task.clone())?)?;
    cfg.net.encoded(&io)?;
    let mut learner = Learner::new(cfg.learner.clone(), cfg.net.clone(), io, cfg.seed)?;
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let mut replay =
        Replay::new(cfg.learner.replay_capacity, cfg.learner.priority_alpha, cfg.learner.priority_beta);
    let frame_len = io.channels * io.height * io.width;
    let len = task.max_steps.min(50);
    let games = (cfg.learner.batch * 4).div_ceil(len).max(4);
    let mut obs = vec![0.0f32; frame_len];
    for _ in 0..games {
        let mut g = Game::new(frame_len, io.actions);
        for t in 0..=len {
            obs.iter_mut().for_each(|v| *v = rng.random::<f32>());
            if t == len {
                g.push_frame(&obs);
                break;
            }
            let mut policy: Vec<f32> = (0..io.actions).map(|_| rng.random::<f32>()).collect();
            let sum: f32 = policy.iter().sum();
            policy.iter_mut().for_each(|p| *p /= sum);
            let mask = vec![true; io.actions];
            let action = rng.random_range(0..io.actions);
            g.push(&obs, &mask, &policy, rng.random::<f32>(), action, rng.random::<f32>());
        }
        replay.push(g, cfg.learner.td_steps, cfg.learner.discount);
    }
    let search = (cfg.learner.reanalyse_fraction > 0.0).then_some(&cfg.search);
    for _ in 0..warmup {
        learner.train_step(&mut replay, search, &mut rng);
    }
    phases::enable(true);
    let mut times = Vec::with_capacity(steps);
    let t0 = Instant::now();
    for _ in 0..steps {
        let t = Instant::now();
        learner.train_step(&mut replay, search, &mut rng);
        times.push(t.elapsed().as_secs_f64());
    }
    let seconds = t0.elapsed().as_secs_f64();
    let spent = phases::take();
    phases::enable(false);
    times.sort_by(f64::total_cmp);
    let rows = [Phase::Batch, Phase::Gradient]
        .iter()
        .map(|&p| PhaseTime::new(phase_name(p), spent[p as usize], steps as u64))
        .collect();
    Ok(LearnerBench {
        config: label.to_string(),
        threads,
        batch: cfg.learner.batch,
        unroll: cfg.learner.unroll,
        input: [cfg.net.input_planes(&io), io.height, io.width],
        learner_steps: steps as u64,
        seconds,
        median_ms: times[times.len() / 2] * 1e3,
        steps_per_s: steps as f64 / seconds,
        phases: rows,
    })
}
