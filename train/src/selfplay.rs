//! Self-play: the envs of a run, its games in progress, the batched search, the
//! demonstrators (`[demo]`) and the recoveries of stalled games (`[recovery]`).

use super::*;
use sylva_env::rl::{ExploreEnv, N_ACTIONS, Turn};

/// A demonstrator for one env (its dimension's step policy).
enum Demonstrator {
    D2(StepAgent<2>),
    D3(StepAgent<3>),
}

impl Demonstrator {
    pub(crate) fn new(kind: StepPolicyKind, dims: usize, seed: u64) -> Demonstrator {
        if dims == 2 {
            Demonstrator::D2(StepAgent::new(kind, seed))
        } else {
            Demonstrator::D3(StepAgent::new(kind, seed))
        }
    }

    /// The demonstrator's action in `env`, whose observation is `obs`.
    pub(crate) fn act(&mut self, env: &AnyEnv, obs: &[f32]) -> Result<usize> {
        match self {
            Demonstrator::D2(p) => p.act(&turn(env.get::<2>()?, obs)?),
            Demonstrator::D3(p) => p.act(&turn(env.get::<3>()?, obs)?),
        }
    }

    pub(crate) fn reset(&mut self) {
        match self {
            Demonstrator::D2(p) => p.forget(),
            Demonstrator::D3(p) => p.forget(),
        }
    }
}

/// The recovery of one self-play game (its env's dimension).
enum Rescue {
    D2(Recovering<2>),
    D3(Recovering<3>),
}

impl Rescue {
    pub(crate) fn new(rule: Recovery, dims: usize, seed: u64) -> Rescue {
        if dims == 2 {
            Rescue::D2(Recovering::new(rule, seed))
        } else {
            Rescue::D3(Recovering::new(rule, seed))
        }
    }

    /// The planner's action for the game's next step, if a recovery drives it (`discovered`:
    /// the game's discovered ratio after each step so far).
    pub(crate) fn act(&mut self, env: &AnyEnv, obs: &[f32], discovered: &[f64]) -> Result<Option<usize>> {
        let t = discovered.len() - 1;
        match self {
            Rescue::D2(r) => {
                let e = env.get::<2>()?;
                r.active(t, |k| discovered[k]).map(|p| p.act(&turn(e, obs)?)).transpose()
            }
            Rescue::D3(r) => {
                let e = env.get::<3>()?;
                r.active(t, |k| discovered[k]).map(|p| p.act(&turn(e, obs)?)).transpose()
            }
        }
    }
}

/// The turn of `env`'s episode in progress whose observation is `obs`.
fn turn<'a, const D: usize>(env: &'a ExploreEnv<D>, obs: &'a [f32]) -> Result<Turn<'a, D>> {
    env.turn(obs)
        .ok_or_else(|| sylva_env::error::Error::input("a self-play env has no episode: reset it first"))
}

/// Self-play: the envs, the games in progress and the search.
pub(crate) struct SelfPlay {
    pub(crate) venv: VecEnv<AnyEnv>,
    pub(crate) games: Vec<Game>,
    /// The env's next step is its reset (NEXT_STEP autoreset) after an ended episode.
    pub(crate) resetting: Vec<bool>,
    pub(crate) masks: Vec<[bool; N_ACTIONS]>,
    pub(crate) search: Search,
    pub(crate) frames: usize,
    pub(crate) frame_len: usize,
    pub(crate) input_len: usize,
    pub(crate) stacked: Vec<f32>,
    pub(crate) sims: u64,
    pub(crate) search_secs: f64,
    /// The demonstrators of the first `demo.envs` envs, and which games in progress are theirs.
    demos: Vec<Demonstrator>,
    pub(crate) in_demo: Vec<bool>,
    pub(crate) demo_until: u64,
    /// The recovery rule, each self-play game's recovery and discovered ratio after each step.
    pub(crate) recovery: Option<Recovery>,
    rescues: Vec<Option<Rescue>>,
    pub(crate) discovered: Vec<Vec<f64>>,
    pub(crate) dims: usize,
}

impl SelfPlay {
    pub(crate) fn new(shared: std::sync::Arc<TaskShared>, cfg: &TrainConfig, io: IoSpec) -> Result<Self> {
        let envs = (0..cfg.envs).map(|_| AnyEnv::new(shared.clone())).collect::<Result<Vec<_>>>()?;
        let mut venv = VecEnv::new(envs, AutoReset::NextStep)?;
        let infos = venv.reset(cfg.seed)?;
        let frame_len = io.channels * io.height * io.width;
        let input_len = cfg.net.input_planes(&io) * io.height * io.width;
        let mut games: Vec<Game> = (0..cfg.envs).map(|_| Game::new(frame_len, io.actions)).collect();
        for (i, g) in games.iter_mut().enumerate() {
            g.push_frame(&venv.obs[i * frame_len..(i + 1) * frame_len]);
        }
        let dims = venv.envs[0].shared().cfg.dims;
        let demos: Vec<Demonstrator> = match &cfg.demo {
            Some(d) => {
                let kind = StepPolicyKind::parse(&d.policy)?;
                (0..d.envs)
                    .map(|i| Demonstrator::new(kind, dims, sylva_env::seeds::demonstrator(cfg.seed, i)))
                    .collect()
            }
            None => Vec::new(),
        };
        let demo_until = cfg.demo.as_ref().map_or(0, |d| d.until_step);
        let recovery = cfg.recovery.as_ref().map(|r| r.rule("train config", "recovery")).transpose()?;
        let mut sp = SelfPlay {
            in_demo: (0..cfg.envs).map(|i| i < demos.len() && demo_until > 0).collect(),
            demos,
            demo_until,
            recovery,
            rescues: (0..cfg.envs).map(|_| None).collect(),
            discovered: infos.iter().map(|i| vec![i.discovered]).collect(),
            dims,
            masks: infos.iter().map(|i| i.action_mask).collect(),
            venv,
            games,
            resetting: vec![false; cfg.envs],
            search: Search::new(cfg.search.clone(), cfg.envs, cfg.net.latent, io.actions),
            frames: cfg.net.frames,
            frame_len,
            input_len,
            stacked: vec![0.0; cfg.envs * input_len],
            sims: 0,
            search_secs: 0.0,
        };
        for i in 0..cfg.envs {
            sp.rescue_for(i);
        }
        Ok(sp)
    }

    /// Replay a restored game whose chooser holds a plan (a demonstration, or a self-play game
    /// with a recovery): env `i` is at its episode's start; the demonstrator, or the recovery
    /// when it drives, chooses each step again (so that its plan is what it was) and must
    /// choose the recorded action.
    pub(crate) fn replay_game(&mut self, i: usize, start_discovered: f64, actions: &[u8]) -> Result<()> {
        let demo = self.in_demo[i] && i < self.demos.len();
        if demo {
            self.demos[i].reset();
        }
        let mut discovered = vec![start_discovered];
        for &a in actions {
            let env = &self.venv.envs[i];
            let obs = self.venv.obs_of(i);
            let again = if demo {
                Some(self.demos[i].act(env, obs)?)
            } else {
                self.rescues[i].as_mut().map(|r| r.act(env, obs, &discovered)).transpose()?.flatten()
            };
            if let Some(again) = again.filter(|&b| b != a as usize) {
                return Err(Error::input(format!(
                    "env {i}: the {} chose {again} where the saved game has {a}",
                    if demo { "demonstrator" } else { "recovery" }
                )));
            }
            let obs = &mut self.venv.obs[i * self.frame_len..(i + 1) * self.frame_len];
            discovered.push(self.venv.envs[i].step_into(a as usize, obs)?.info.discovered);
        }
        self.discovered[i] = discovered;
        Ok(())
    }

    /// A new game of env `i` starts (its chooser and recovery with it).
    pub(crate) fn start_game(&mut self, i: usize, discovered: f64, learner_steps: u64) {
        if let Some(d) = self.demos.get_mut(i) {
            d.reset();
            self.in_demo[i] = learner_steps < self.demo_until;
        }
        self.rescue_for(i);
        self.discovered[i] = vec![discovered];
    }

    /// Env `i`'s game gets its recovery (none for a demonstration), seeded by where the env is.
    pub(crate) fn rescue_for(&mut self, i: usize) {
        let seed = sylva_env::seeds::recovery(self.venv.seed(), i, self.venv.episode(i));
        self.rescues[i] = self.recovery.filter(|_| !self.in_demo[i]).map(|r| Rescue::new(r, self.dims, seed));
    }

    /// Whether env `i`'s game in progress is replayed through its chooser on a restore.
    pub(crate) fn replays_through_chooser(&self, i: usize) -> bool {
        (self.in_demo[i] && i < self.demos.len()) || (self.recovery.is_some() && !self.in_demo[i])
    }

    /// One step of every env: search, act, record; returns the games that ended.
    pub(crate) fn step(
        &mut self,
        model: &mut sylva_agent::learner::AgentModel,
        temperature: f64,
        rng: &mut ChaCha8Rng,
        learner_steps: u64,
    ) -> Result<Vec<(Game, EpisodeStats)>> {
        let (n, a_n) = (self.games.len(), N_ACTIONS);
        for (i, g) in self.games.iter().enumerate() {
            let out = &mut self.stacked[i * self.input_len..(i + 1) * self.input_len];
            match g.frames_len() {
                // Resetting (its action is ignored): nothing to stack.
                0 => out.fill(0.0),
                f => g.stacked(f - 1, self.frames, out),
            }
        }
        let masks: Vec<bool> = self.masks.iter().flat_map(|m| m.iter().copied()).collect();
        let t0 = Instant::now();
        let mut res = self.search.run(model, &self.stacked, &masks, true, temperature, rng);
        self.search_secs += t0.elapsed().as_secs_f64();
        self.sims += (n * self.search.cfg.simulations) as u64;
        if !self.demos.is_empty() {
            // The demonstrators choose in parallel (an NBV decision takes tens of ms in 3D).
            use rayon::prelude::*;
            let (venv, in_demo, resetting) = (&self.venv, &self.in_demo, &self.resetting);
            let acts: Vec<Option<usize>> = self
                .demos
                .par_iter_mut()
                .enumerate()
                .map(|(i, d)| {
                    (in_demo[i] && !resetting[i]).then(|| d.act(&venv.envs[i], venv.obs_of(i))).transpose()
                })
                .collect::<Result<_>>()?;
            for (i, a) in acts.into_iter().enumerate() {
                if let Some(a) = a {
                    res.action[i] = a;
                    let p = &mut res.policy[i * a_n..(i + 1) * a_n];
                    p.fill(0.0);
                    p[a] = 1.0;
                }
            }
        }
        // A recovery drives a stalled self-play game (the planner is fast: in sequence).
        for i in 0..n {
            if self.resetting[i] {
                continue;
            }
            let (venv, discovered) = (&self.venv, &self.discovered);
            let a = self.rescues[i]
                .as_mut()
                .map(|r| r.act(&venv.envs[i], venv.obs_of(i), &discovered[i]))
                .transpose()?
                .flatten();
            if let Some(a) = a {
                res.action[i] = a;
                let p = &mut res.policy[i * a_n..(i + 1) * a_n];
                p.fill(0.0);
                p[a] = 1.0;
            }
        }
        let step = self.venv.step(&res.action)?;
        let mut ended = Vec::new();
        for i in 0..n {
            let obs = &self.venv.obs[i * self.frame_len..(i + 1) * self.frame_len];
            if self.resetting[i] {
                // This step was the reset: a new game from its first observation.
                self.resetting[i] = false;
                self.games[i] = Game::new(self.frame_len, a_n);
                self.games[i].push_frame(obs);
                self.start_game(i, step.infos[i].discovered, learner_steps);
            } else {
                let g = &mut self.games[i];
                g.push_step(
                    &masks[i * a_n..(i + 1) * a_n],
                    &res.policy[i * a_n..(i + 1) * a_n],
                    res.value[i],
                    res.action[i],
                    step.rewards[i] as f32,
                );
                g.push_frame(obs);
                self.discovered[i].push(step.infos[i].discovered);
                if step.terminated[i] || step.truncated[i] {
                    g.terminated = step.terminated[i];
                    let info = &step.infos[i];
                    let q = self.venv.envs[i].measure_q().unwrap_or(f64::NAN);
                    let stats = EpisodeStats { ret: info.episode_return, coverage: info.discovered, q };
                    ended.push((std::mem::replace(g, Game::new(self.frame_len, a_n)), stats));
                    self.resetting[i] = true;
                }
            }
            self.masks[i] = step.infos[i].action_mask;
        }
        Ok(ended)
    }
}
