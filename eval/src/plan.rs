//! `sylva plan`: one decision on a map that exists — a `simulate` or `assess` folder, or a state
//! an evaluation recorded (`--record-states`) — for a robot at a given pose. The observation is
//! built exactly as the env builds it (`rl::SavedMap`), the policy decides as it does in the env
//! (a `muzero:` player's search; a goal policy's planner), and the answer is the next move, the
//! cell K moves ahead and the heatmap there.

use crate::states::{StateFile, read_state};
use serde::Serialize;
use std::path::Path;
use std::time::Instant;
use sylva_agent::exported::{Backend, Player, PolicySpec};
use sylva_env::error::{Error, Result};
use sylva_env::explore::PlanningState;
use sylva_env::goal::costmap::path_to_actions;
use sylva_env::grid::{GridSpec, NEIGHBOURS8, OccupancyMap};
use sylva_env::io::{ArrayRole, read_array};
use sylva_env::rl::{N_ACTIONS, SavedMap, StepPolicyKind, TaskConfig, TaskShared};
use sylva_env::stats::ViewpointStats;

/// What to plan.
#[derive(Clone, Debug)]
pub struct PlanRequest {
    /// The map folder: `grid.json`, `map.npy`, `stats.csv` (and `state.json` when recorded).
    pub map: std::path::PathBuf,
    /// `muzero:DIR`, `muzero+recovery:DIR` or a step policy's name.
    pub policy: String,
    /// The robot's ground position, metres in the map frame.
    pub pose: [f32; 2],
    /// Moves to look ahead for the goal cell (≥ 1).
    pub steps: usize,
    /// The episode step of the map (the time channel); default: the recorded state's, else 0.
    pub step: Option<usize>,
    /// The task (preset or file) of a step policy on a folder without `state.json`.
    pub task: Option<String>,
    /// Simulations of a `muzero:` search (default: the policy's own).
    pub sims: Option<usize>,
}

/// `sylva plan`'s answer (`--json`).
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct PlanResult {
    /// The policy.
    pub policy: String,
    /// The map folder.
    pub map: String,
    /// The robot's 1 m cell.
    pub cell: [usize; 2],
    /// The episode step the observation was built for.
    pub step: usize,
    /// Earlier observations stacked into a learned policy's input (from the recorded state).
    pub history: usize,
    /// The action: 0 = stay, 1..=8 the moves of SPEC §10.
    pub action: usize,
    /// The move in cells along the grid's x and y axes.
    pub delta: [i64; 2],
    /// The cell after the move, and its centre in metres.
    pub next_cell: [usize; 2],
    /// See `next_cell`.
    pub next_position: [f32; 2],
    /// The cell `steps` moves ahead: along the policy's own rollout in its model (learned), or
    /// along the planner's path to its goal (a goal policy), and its centre.
    pub goal_cell: [usize; 2],
    /// See `goal_cell`.
    pub goal_position: [f32; 2],
    /// The cells from the robot's to `goal_cell`, the robot's first.
    pub path: Vec<[usize; 2]>,
    /// A goal policy's goal (the planner's target cell; `None` for a learned policy).
    pub planner_goal: Option<[usize; 2]>,
    /// The ground heatmap (predicted quality, SPEC §8) at the robot's cell and at `goal_cell`.
    pub heat_here: f32,
    /// See `heat_here`.
    pub heat_at_goal: f32,
    /// The decision's milliseconds (the search, or the goal policy and the path).
    pub decision_ms: f64,
}

/// The map folder's task: its recorded state's, else `fallback`'s.
fn task_of(
    state: Option<&StateFile>,
    dir: &Path,
    fallback: impl FnOnce() -> Result<TaskConfig>,
) -> Result<TaskConfig> {
    match state {
        Some(s) => sylva_env::config::parse(
            &s.task_config,
            &format!("{} (task_config)", dir.join("state.json").display()),
        ),
        None => fallback(),
    }
}

/// One decision of `req`.
pub fn plan(req: &PlanRequest) -> Result<PlanResult> {
    if req.steps == 0 || req.steps > 1000 {
        return Err(Error::input(format!("--steps {}: allowed 1 ..= 1000", req.steps)));
    }
    let dir = &req.map;
    if !dir.is_dir() {
        return Err(Error::input(format!("--map {}: not a folder", dir.display())));
    }
    for f in ["grid.json", "map.npy", "stats.csv"] {
        if !dir.join(f).is_file() {
            return Err(Error::input(format!(
                "--map {}: no {f} (a map folder holds grid.json, map.npy and stats.csv: sylva simulate, sylva assess, sylva eval --record-states)",
                dir.display()
            )));
        }
    }
    let state = read_state(dir)?;
    let learned = req.policy.strip_prefix("muzero:").or_else(|| req.policy.strip_prefix("muzero+recovery:"));
    let (cfg, spec) = match learned {
        Some(p) => {
            let spec = PolicySpec::read(Path::new(p))?;
            let label = format!("{} (task_config)", Path::new(p).join("policy.json").display());
            let own: TaskConfig = sylva_env::config::parse(&spec.task_config, &label)?;
            // The policy sees its own training task's observation, as in `sylva eval`.
            let mut cfg = task_of(state.as_ref(), dir, || Ok(own.clone()))?;
            cfg.observation = own.observation;
            (cfg, Some((p, spec)))
        }
        None => {
            StepPolicyKind::parse(&req.policy)?;
            let dims = sylva_env::mapfiles::read_grid_any(&dir.join("grid.json"))?.0.len();
            let cfg = task_of(state.as_ref(), dir, || {
                let name = req.task.clone().unwrap_or_else(|| format!("quality-{dims}d"));
                Ok(sylva_env::rl::load(&name)?.0)
            })?;
            (cfg, None)
        }
    };
    let shared = TaskShared::new(cfg)?;
    match shared.cfg.dims {
        2 => plan_in::<2>(req, &shared, state.as_ref(), spec),
        _ => plan_in::<3>(req, &shared, state.as_ref(), spec),
    }
}

/// The map folder as a `SavedMap` of task `shared`.
fn read_folder<const D: usize>(dir: &Path, shared: &TaskShared) -> Result<SavedMap<D>> {
    let grid = dir.join("grid.json");
    let (origin, res, shape, cuboid) = sylva_env::mapfiles::read_grid_any(&grid)?;
    let cfg = &shared.cfg;
    if origin.len() != D || (res - cfg.map.res).abs() > 1e-6 || cuboid != cfg.map.cuboid {
        return Err(Error::input(format!(
            "{}: a {}D grid at {res} m with {cuboid}-voxel cuboids; the task maps {D}D at {} m with {}-voxel cuboids",
            grid.display(),
            origin.len(),
            cfg.map.res,
            cfg.map.cuboid
        )));
    }
    let spec = GridSpec::<D>::new(std::array::from_fn(|a| origin[a]), res, std::array::from_fn(|a| shape[a]));
    let npy = dir.join("map.npy");
    let (got, probs) = read_array(&npy, ArrayRole::Probability)?;
    if got != shape {
        return Err(Error::input(format!("{}: shape {got:?}, grid.json says {shape:?}", npy.display())));
    }
    let map = OccupancyMap::<D>::from_probabilities(spec, &cfg.map, &probs);
    let cuboids: [usize; D] = std::array::from_fn(|a| shape[a] / cuboid);
    let csv = dir.join("stats.csv");
    let rows = sylva_env::mapfiles::read_stats_csv::<D>(&csv, cuboids)?;
    let stats_spec = GridSpec::<D>::new(spec.origin, res * cuboid as f32, cuboids);
    let stats = ViewpointStats::from_cells(stats_spec, cfg.map.rays_per_task, &rows)
        .map_err(|e| Error::input(format!("{}: {e}", csv.display())))?;
    SavedMap::new(shared, map, stats)
}

fn plan_in<const D: usize>(
    req: &PlanRequest,
    shared: &TaskShared,
    state: Option<&StateFile>,
    learned: Option<(&str, PolicySpec)>,
) -> Result<PlanResult> {
    let saved = read_folder::<D>(&req.map, shared)?;
    let cell = saved.cell_of(req.pose)?;
    let step = req.step.or(state.map(|s| s.step)).unwrap_or(0);
    let mask = saved.action_mask(cell);
    let spec = saved.view().spec;
    let heat = |c: [usize; 2]| saved.heat()[spec.linear(c)];
    let walk = |from: [usize; 2], actions: &[usize]| -> Vec<[usize; 2]> {
        let mut path = vec![from];
        for &a in actions {
            let here = *path.last().unwrap();
            path.push(if a == 0 { here } else { saved.target(here, a).unwrap_or(here) });
        }
        path
    };
    let (actions, planner_goal, history, ms) = match learned {
        Some((dir, _)) => {
            let mut player = Player::open(Path::new(dir), req.sims, Backend::DEFAULT)?;
            let io = player.spec.io;
            let len = io.channels * io.height * io.width;
            if spec.shape != [io.height, io.width] || shared.cfg.channels() != io.channels {
                return Err(Error::input(format!(
                    "the map's {:?} ground cells with the task's {} channels do not fit the policy's {} × {} × {} observations",
                    spec.shape,
                    shared.cfg.channels(),
                    io.channels,
                    io.height,
                    io.width
                )));
            }
            let mut obs = vec![0.0f32; len];
            saved.observe(shared, cell, step, &mut obs);
            // The recorded observations before this one, when the robot stands where it was
            // recorded: the frames and actions the policy stacks.
            let frames = player.spec.net.frames;
            let hist = match state {
                Some(s) if s.cell == cell && frames > 1 => read_history(&req.map, s, len)?,
                _ => Vec::new(),
            };
            if !hist.is_empty() && hist.len() < frames.saturating_sub(1).min(step) {
                return Err(Error::input(format!(
                    "{}: the policy stacks {frames} frames, the recorded state holds {} earlier observations",
                    req.map.display(),
                    hist.len()
                )));
            }
            let used = &hist[hist.len().saturating_sub(frames)..];
            let all = [true; N_ACTIONS];
            match used.first() {
                Some((o, _)) => player.reset(o)?,
                None => player.reset(&obs)?,
            }
            for (k, (o, a)) in used.iter().enumerate() {
                if k > 0 {
                    player.observe(o);
                }
                player.follow(&all, *a);
            }
            if !used.is_empty() {
                player.observe(&obs);
            }
            let t = Instant::now();
            let r = player.decide(&mask);
            let ms = 1e3 * t.elapsed().as_secs_f64();
            // The policy's own rollout in its model: g from the root latent, f's most likely
            // action among the moves the map allows at each predicted cell.
            let mut actions = vec![r.action[0]];
            let mut latent = player.initial().hidden;
            let mut at = walk(cell, &actions)[1];
            while actions.len() < req.steps {
                let out = player.recurrent(&latent, &[*actions.last().unwrap() as u8]);
                let allowed = saved.action_mask(at);
                let a = (0..N_ACTIONS)
                    .filter(|&a| allowed[a])
                    .max_by(|&x, &y| out.logits[x].total_cmp(&out.logits[y]).then(y.cmp(&x)))
                    .unwrap_or(0);
                actions.push(a);
                at = walk(at, &[a])[1];
                latent = out.hidden;
            }
            (actions, None, used.len(), ms)
        }
        None => {
            let kind = StepPolicyKind::parse(&req.policy)?;
            let StepPolicyKind::Goal(kind) = kind else {
                return Err(Error::input(
                    "--policy random: a random move is no plan (allowed: muzero:DIR, muzero+recovery:DIR, or a goal policy)",
                ));
            };
            let seed =
                sylva_env::seeds::goal_policy(sylva_env::seeds::eval_agent(state.map_or(0, |s| s.env_seed)));
            let cfg = &shared.cfg;
            let t = Instant::now();
            let plan = PlanningState::at(
                &saved.view().fine,
                spec,
                req.pose,
                cfg.robot.radius,
                &shared.lidar,
                &cfg.policy,
            )
            .ok_or_else(|| Error::input("the pose lies outside the map"))?;
            let view = plan.view_on(
                &saved.map,
                &saved.stats,
                req.pose,
                &shared.lidar,
                &cfg.policy,
                Some(&shared.predictor),
            );
            let mut policy = sylva_env::goal::make::<D>(kind, seed);
            let decision = policy.choose(&view);
            let path = decision.as_ref().and_then(|d| plan.costmap.path(plan.robot_cell, d.cell));
            let ms = 1e3 * t.elapsed().as_secs_f64();
            let moves: Vec<usize> = path
                .as_deref()
                .map(path_to_actions)
                .unwrap_or_default()
                .into_iter()
                .map(usize::from)
                .collect();
            // The first move is taken only if the mask allows it (the env's planner drops the plan
            // otherwise and moves at random; a plan has no random move to offer).
            let Some(&first) = moves.first().filter(|&&a| a != 0 && mask[a]) else {
                return Err(Error::input(format!(
                    "{}: no goal with a path from cell {cell:?} (the map leaves it nowhere to go)",
                    req.policy
                )));
            };
            let mut actions = vec![first];
            actions.extend(moves.iter().skip(1).take(req.steps - 1));
            (actions, decision.map(|d| d.cell), 0, ms)
        }
    };
    let path = walk(cell, &actions);
    let (next, goal) = (path[1], *path.last().unwrap());
    let a = actions[0];
    let delta = if a == 0 {
        [0, 0]
    } else {
        let (x, y) = NEIGHBOURS8[a - 1];
        [x, y]
    };
    Ok(PlanResult {
        policy: req.policy.clone(),
        map: req.map.display().to_string(),
        cell,
        step,
        history,
        action: a,
        delta,
        next_cell: next,
        next_position: spec.centre(next),
        goal_cell: goal,
        goal_position: spec.centre(goal),
        path,
        planner_goal,
        heat_here: heat(cell),
        heat_at_goal: heat(goal),
        decision_ms: ms,
    })
}

/// `history.npy` of a recorded state with the action after each observation; none when its
/// observations are not of `len` values (recorded with another policy's observation).
fn read_history(dir: &Path, s: &StateFile, len: usize) -> Result<Vec<(Vec<f32>, usize)>> {
    let p = dir.join("history.npy");
    let n = s.history_actions.len();
    if n == 0 {
        return Ok(Vec::new());
    }
    let (_, values) = read_array(&p, ArrayRole::Probability)?;
    if values.len() != n * len {
        // Another observation than the policy's (a state recorded for another policy).
        return Ok(Vec::new());
    }
    if s.history_actions.iter().any(|&a| a >= N_ACTIONS) {
        return Err(Error::input(format!(
            "{}: history_actions outside 0 ..= 8",
            dir.join("state.json").display()
        )));
    }
    Ok(values.chunks(len).map(<[f32]>::to_vec).zip(s.history_actions.iter().copied()).collect())
}
