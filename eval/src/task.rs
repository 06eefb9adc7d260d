//! `sylva eval --task`: policies run in the RL env (SPEC §10, issue #6) on the same episode
//! seeds, the map's quality Q measured against the ground truth after every step. Writes
//! `episodes.csv`, `steps.csv`, `summary.csv`, `curves.png` and `report.md`.

use crate::nbv::{auc_by, value_at_by, x_grid};
use crate::plot::{self, Band};
use rayon::prelude::*;
use serde::Serialize;
use std::io::Write;
use std::path::{Path, PathBuf};
use sylva_agent::policy::{Player, PolicySpec};
use sylva_env::error::Result;
use sylva_env::io::{OutDir, write_atomic};
use sylva_env::task::{
    Env, ExploreEnv, ResetOptions, StepPolicyKind, TaskConfig, TaskShared, derive_seed, make_step_policy,
};

/// One step of an episode (step 0: after the first scan).
#[derive(Clone, Copy, Debug, Serialize)]
pub struct StepRec {
    pub step: usize,
    pub action: usize,
    pub reward: f64,
    pub discovered: f64,
    pub q: f64,
    pub heatmap_total: f64,
    pub collision: bool,
}

/// One episode's outcome.
#[derive(Clone, Debug, Serialize)]
pub struct EpisodeRow {
    pub policy: String,
    pub seed: u64,
    pub episode: usize,
    pub world: String,
    pub steps: usize,
    pub ret: f64,
    pub coverage_auc: f64,
    pub q_auc: f64,
    pub steps_to_70: Option<usize>,
    pub final_discovered: f64,
    pub final_q: f64,
    pub collisions: usize,
    pub terminated: bool,
}

/// A policy `sylva eval --task` can run: a step policy of #5/#6 or an exported MuZero policy
/// (`muzero:PATH`, searched with `sims` simulations or the policy's own setting).
#[derive(Clone, Debug, PartialEq)]
pub enum EvalPolicy {
    Step(StepPolicyKind),
    MuZero { path: PathBuf, sims: Option<usize> },
}

impl EvalPolicy {
    pub fn name(&self) -> String {
        match self {
            EvalPolicy::Step(k) => k.name().to_string(),
            EvalPolicy::MuZero { path, .. } => format!("muzero:{}", path.display()),
        }
    }
}

/// `all` (every step policy) or a comma-separated list of names and `muzero:PATH`s; each
/// policy folder is checked now (one-line errors).
pub fn parse_policies(list: &str, sims: Option<usize>) -> Result<Vec<EvalPolicy>> {
    if list == "all" {
        return Ok(StepPolicyKind::parse_list("all")?.into_iter().map(EvalPolicy::Step).collect());
    }
    sylva_env::policy::parse_names(list, |name| match name.strip_prefix("muzero:") {
        Some(path) => {
            let path = PathBuf::from(path);
            PolicySpec::read(&path)?;
            Ok(EvalPolicy::MuZero { path, sims })
        }
        None => StepPolicyKind::parse(name).map(EvalPolicy::Step),
    })
}

/// What to run.
pub struct TaskEval {
    pub cfg: TaskConfig,
    pub label: String,
    pub seeds: Vec<u64>,
    pub policies: Vec<EvalPolicy>,
    pub episodes_per_seed: usize,
}

/// What picks the actions of one episode.
enum Actor<const D: usize> {
    Step(Box<dyn sylva_env::task::StepPolicy<D>>),
    MuZero(Box<Player>),
}

/// The seed of episode `e` of seed `s`: `s` itself for the first.
pub fn episode_seed(s: u64, e: usize) -> u64 {
    if e == 0 { s } else { derive_seed(s, 0, e as u64) }
}

/// `coverage_auc` (issue #6): the discovered ratio summed over the steps 1..=max_steps, an
/// episode that ended early keeping its final value, divided by max_steps.
pub fn coverage_auc(recs: &[StepRec], max_steps: usize) -> f64 {
    let last = recs.last().map_or(0.0, |r| r.discovered);
    (1..=max_steps).map(|t| recs.get(t).map_or(last, |r| r.discovered)).sum::<f64>() / max_steps as f64
}

fn run_episode<const D: usize>(
    shared: &std::sync::Arc<TaskShared>,
    kind: &EvalPolicy,
    seed: u64,
) -> Result<(Vec<StepRec>, String, bool)> {
    let cfg = &shared.cfg;
    let mut env = ExploreEnv::<D>::new(shared.clone())?;
    let mut obs = vec![0.0f32; env.observation_space().len()];
    let info = env.reset_into(Some(seed), &ResetOptions::default(), &mut obs)?;
    let world = format!("{}-{:016x}", cfg.worlds[info.asset], info.world_seed);
    let mut actor = match kind {
        EvalPolicy::Step(k) => Actor::Step(make_step_policy::<D>(*k, seed ^ 0x9071C7)),
        EvalPolicy::MuZero { path, sims } => {
            let mut p = Player::load(path, *sims)?;
            p.reset(&obs)?;
            Actor::MuZero(Box::new(p))
        }
    };
    let mut mask = info.action_mask;
    let (gt, mut tracker) = env.q_tracker().expect("reset");
    let mut q_now = |env: &ExploreEnv<D>| {
        let sim = &env.ep.as_ref().unwrap().sim;
        tracker.update(&sim.map, &sim.stats, &gt).q
    };
    let mut recs = vec![StepRec {
        step: 0,
        action: 0,
        reward: 0.0,
        discovered: info.discovered,
        q: q_now(&env),
        heatmap_total: info.heatmap_total,
        collision: false,
    }];
    loop {
        let a = match &mut actor {
            Actor::Step(p) => p.act(&env),
            Actor::MuZero(p) => p.act(&mask),
        };
        let t = env.step_into(a, &mut obs)?;
        mask = t.info.action_mask;
        if let Actor::MuZero(p) = &mut actor {
            p.observe(&obs);
        }
        recs.push(StepRec {
            step: t.info.step,
            action: a,
            reward: t.reward,
            discovered: t.info.discovered,
            q: q_now(&env),
            heatmap_total: t.info.heatmap_total,
            collision: t.info.collision,
        });
        if t.terminated || t.truncated {
            return Ok((recs, world, t.terminated));
        }
    }
}

/// Run every (policy, seed, episode) in parallel; `progress(done, total)` after each.
pub fn run(ev: &TaskEval, out: &Path, progress: impl Fn(usize, usize) + Sync) -> Result<PathBuf> {
    let shared = TaskShared::new(ev.cfg.clone())?;
    let dir = OutDir::create(out, false)?;
    let jobs: Vec<(&EvalPolicy, u64, usize)> = ev
        .policies
        .iter()
        .flat_map(|p| ev.seeds.iter().flat_map(move |&s| (0..ev.episodes_per_seed).map(move |e| (p, s, e))))
        .collect();
    let done = std::sync::atomic::AtomicUsize::new(0);
    let results: Vec<(Vec<StepRec>, String, bool)> = jobs
        .par_iter()
        .map(|&(p, s, e)| {
            let seed = episode_seed(s, e);
            let r = if ev.cfg.dims == 2 {
                run_episode::<2>(&shared, p, seed)
            } else {
                run_episode::<3>(&shared, p, seed)
            };
            progress(done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1, jobs.len());
            r
        })
        .collect::<Result<_>>()?;
    let (stop, max_steps) = (ev.cfg.stop_discovered, ev.cfg.max_steps);
    let episodes: Vec<EpisodeRow> = jobs
        .iter()
        .zip(&results)
        .map(|(&(p, s, e), (recs, world, terminated))| {
            let last = recs.last().unwrap();
            EpisodeRow {
                policy: p.name(),
                seed: s,
                episode: e,
                world: world.clone(),
                steps: last.step,
                ret: recs.iter().map(|r| r.reward).sum(),
                coverage_auc: coverage_auc(recs, max_steps),
                q_auc: auc_by(recs, stop, |r| r.discovered, |r| r.q),
                steps_to_70: recs.iter().find(|r| r.discovered >= stop).map(|r| r.step),
                final_discovered: last.discovered,
                final_q: last.q,
                collisions: recs.iter().filter(|r| r.collision).count(),
                terminated: *terminated,
            }
        })
        .collect();
    let task = ev.cfg.preset_name();
    write_atomic(&dir.path("episodes.csv"), |w| {
        writeln!(
            w,
            "policy,task,seed,episode,world,steps,return,coverage_auc,q_auc,steps_to_70,final_discovered,final_q,collisions,terminated"
        )?;
        for r in &episodes {
            writeln!(
                w,
                "{},{task},{},{},{},{},{:.6},{:.6},{:.6},{},{:.6},{:.6},{},{}",
                r.policy,
                r.seed,
                r.episode,
                r.world,
                r.steps,
                r.ret,
                r.coverage_auc,
                r.q_auc,
                r.steps_to_70.map_or(String::new(), |s| s.to_string()),
                r.final_discovered,
                r.final_q,
                r.collisions,
                r.terminated
            )?;
        }
        Ok(())
    })?;
    write_atomic(&dir.path("steps.csv"), |w| {
        writeln!(w, "policy,seed,episode,step,action,reward,discovered,q,heatmap_total,collision")?;
        for (&(p, s, e), (recs, _, _)) in jobs.iter().zip(&results) {
            for r in recs {
                writeln!(
                    w,
                    "{},{s},{e},{},{},{:.6},{:.6},{:.6},{:.4},{}",
                    p.name(),
                    r.step,
                    r.action,
                    r.reward,
                    r.discovered,
                    r.q,
                    r.heatmap_total,
                    r.collision
                )?;
            }
        }
        Ok(())
    })?;
    let summary = summarize(ev, &episodes);
    write_atomic(&dir.path("summary.csv"), |w| {
        writeln!(w, "policy,task,episodes,return_mean,coverage_auc,q_auc,steps_to_70")?;
        for r in &summary {
            let s70 = r.steps_to_70.map_or(String::new(), |v| format!("{v:.2}"));
            writeln!(
                w,
                "{},{task},{},{:.6},{:.6},{:.6},{s70}",
                r.policy, r.episodes, r.return_mean, r.coverage_auc, r.q_auc
            )?;
        }
        Ok(())
    })?;
    curves(&dir.path("curves.png"), ev, &jobs, &results)?;
    let report = report(ev, &summary);
    write_atomic(&dir.path("report.md"), |w| w.write_all(report.as_bytes()))?;
    dir.commit()
}

/// One line of summary.csv.
pub struct SummaryRow {
    pub policy: String,
    pub episodes: usize,
    pub return_mean: f64,
    pub coverage_auc: f64,
    pub q_auc: f64,
    /// Mean over the episodes that reached the stop ratio.
    pub steps_to_70: Option<f64>,
    pub reached: usize,
}

fn summarize(ev: &TaskEval, episodes: &[EpisodeRow]) -> Vec<SummaryRow> {
    ev.policies
        .iter()
        .map(|p| {
            let mine: Vec<&EpisodeRow> = episodes.iter().filter(|r| r.policy == p.name()).collect();
            let n = mine.len().max(1) as f64;
            let reached: Vec<f64> = mine.iter().filter_map(|r| r.steps_to_70.map(|s| s as f64)).collect();
            SummaryRow {
                policy: p.name(),
                episodes: mine.len(),
                return_mean: mine.iter().map(|r| r.ret).sum::<f64>() / n,
                coverage_auc: mine.iter().map(|r| r.coverage_auc).sum::<f64>() / n,
                q_auc: mine.iter().map(|r| r.q_auc).sum::<f64>() / n,
                steps_to_70: (!reached.is_empty())
                    .then(|| reached.iter().sum::<f64>() / reached.len() as f64),
                reached: reached.len(),
            }
        })
        .collect()
}

fn curves(
    path: &Path,
    ev: &TaskEval,
    jobs: &[(&EvalPolicy, u64, usize)],
    results: &[(Vec<StepRec>, String, bool)],
) -> Result<()> {
    let steps: Vec<f64> = (0..=ev.cfg.max_steps).map(|s| s as f64).collect();
    let xs = x_grid(ev.cfg.stop_discovered);
    let band = |label: &str, color, x: &[f64], at: Vec<Vec<f64>>| Band {
        label: label.to_string(),
        x: x.to_vec(),
        mid: at.iter().map(|v| v.iter().sum::<f64>() / v.len().max(1) as f64).collect(),
        lo: at.iter().map(|v| v.iter().copied().fold(f64::INFINITY, f64::min)).collect(),
        hi: at.iter().map(|v| v.iter().copied().fold(f64::NEG_INFINITY, f64::max)).collect(),
        color,
    };
    let (mut cov, mut qual) = (Vec::new(), Vec::new());
    for (k, p) in ev.policies.iter().enumerate() {
        let runs: Vec<&Vec<StepRec>> =
            jobs.iter().zip(results).filter(|(j, _)| j.0 == p).map(|(_, r)| &r.0).collect();
        let color = plot::PALETTE[k % plot::PALETTE.len()];
        let at_step: Vec<Vec<f64>> = steps
            .iter()
            .map(|&t| {
                runs.iter()
                    .map(|r| r.get(t as usize).map_or(r.last().unwrap().discovered, |s| s.discovered))
                    .collect()
            })
            .collect();
        cov.push(band(&p.name(), color, &steps, at_step));
        let at_x: Vec<Vec<f64>> = xs
            .iter()
            .map(|&x| runs.iter().map(|r| value_at_by(r, x, |s| s.discovered, |s| s.q)).collect())
            .collect();
        qual.push(band(&p.name(), color, &xs, at_x));
    }
    plot::band_grid_sized(
        path,
        &format!("{}: {} episodes per policy", ev.cfg.preset_name(), ev.seeds.len() * ev.episodes_per_seed),
        1,
        2,
        (640, 460),
        &[
            ("discovered ratio against steps".into(), "step".into(), cov),
            ("Q against discovered ground".into(), "discovered ratio".into(), qual),
        ],
    )
}

fn report(ev: &TaskEval, rows: &[SummaryRow]) -> String {
    let c = &ev.cfg;
    let mut s = format!(
        "# RL env evaluation: `{}`\n\nTask `{}` ({}), {}D, {} control, worlds {:?} ({}), lidar `{}`, noise {}; \
         max {} steps, terminated at {:.0} % discovered. Seeds {:?}, {} episode(s) per seed. `coverage_auc` \
         = the discovered ratio summed over steps 1..={} (an episode that ended keeps its last value) / {}; \
         `q_auc` = area under Q against the discovered ratio on [0, {}] / {}.\n\n",
        c.preset_name(),
        ev.label,
        c.task.name(),
        c.dims,
        match c.control {
            sylva_env::robot::Mode::Teleport => "teleport",
            sylva_env::robot::Mode::Husky => "husky",
        },
        c.worlds,
        c.sparsity,
        c.lidar,
        c.noise,
        c.max_steps,
        100.0 * c.stop_discovered,
        ev.seeds,
        ev.episodes_per_seed,
        c.max_steps,
        c.max_steps,
        c.stop_discovered,
        c.stop_discovered
    );
    s += "| policy | episodes | return | coverage_auc | q_auc | steps to 70 % (reached) |\n|---|---|---|---|---|---|\n";
    for r in rows {
        let g = r.steps_to_70.map_or("–".to_string(), |g| format!("{g:.1}"));
        s += &format!(
            "| {} | {} | {:.3} | {:.4} | {:.4} | {} ({}/{}) |\n",
            r.policy, r.episodes, r.return_mean, r.coverage_auc, r.q_auc, g, r.reached, r.episodes
        );
    }
    s += "\n![curves](curves.png)\n";
    s
}

/// The demo's learned-versus-baseline section: for each task with a shipped policy under
/// `policies/<task>`, the policy beside `closest-frontier` and `nbv-nobs` on held-out seeds
/// (`seeds`; training never uses them), each task's folder under `out`; markdown for the report.
pub fn demo_section(
    out: &Path,
    policies: &Path,
    seeds: &[u64],
    progress: impl Fn(usize, usize) + Sync,
) -> Result<String> {
    let mut md = String::from("## Learned policies against the baselines (RL env, `sylva eval --task`)\n\n");
    for task in ["coverage-2d", "quality-2d"] {
        let pol = policies.join(task);
        if !pol.join("policy.json").is_file() {
            md += &format!(
                "- `{task}`: no shipped policy at `{}` (train and export one: README, `sylva train`).\n",
                pol.display()
            );
            continue;
        }
        let (cfg, label) = sylva_env::task::load(task)?;
        let ev = TaskEval {
            cfg,
            label,
            seeds: seeds.to_vec(),
            policies: vec![
                EvalPolicy::MuZero { path: pol.clone(), sims: None },
                EvalPolicy::Step(StepPolicyKind::parse("closest-frontier")?),
                EvalPolicy::Step(StepPolicyKind::parse("nbv-nobs")?),
            ],
            episodes_per_seed: 1,
        };
        let t = std::time::Instant::now();
        run(&ev, &out.join(task), &progress)?;
        let summary = std::fs::read_to_string(out.join(task).join("summary.csv"))
            .map_err(|e| sylva_env::error::Error::io(format!("reading {task} summary"), e))?;
        md += &format!(
            "### `{task}`: `{}` beside two baselines, seeds {:?} ({:.1} s)\n\n![curves]({}/{task}/curves.png)\n\n",
            pol.display(),
            seeds,
            t.elapsed().as_secs_f64(),
            out.file_name().map_or("tasks".into(), |n| n.to_string_lossy().into_owned())
        );
        let mut lines = summary.lines();
        if let Some(h) = lines.next() {
            md += &format!("| {} |\n|{}\n", h.replace(',', " | "), "---|".repeat(h.split(',').count()));
        }
        for l in lines {
            md += &format!("| {} |\n", l.replace(',', " | "));
        }
        md += "\n";
    }
    Ok(md)
}
