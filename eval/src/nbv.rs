//! `sylva eval` — the NBV-XP experiment (thesis §6.3, SPEC §9): every policy explores every
//! world (asset × spatial distribution) at every noise level, several runs each, on the same
//! seeds; Q is measured against the ground truth after each goal. Writes `steps.csv`,
//! `summary.csv`, one `curves_<world>.png` per world type (Fig 6.2) and `report.md`.

use crate::plot::{self, Band};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use sylva_env::config::{self, Validate};
use sylva_env::error::{Error, Result, check_range};
use sylva_env::explore::{ExploreConfig, StepRow, explore};
use sylva_env::grid::{Grid, MapConfig};
use sylva_env::io::{OutDir, write_atomic};
use sylva_env::policy::{self, PolicyConfig, PolicyKind};
use sylva_env::predictor::Predictor;
use sylva_env::quality::QualityConfig;
use sylva_env::robot::{Mode, RobotConfig};
use sylva_env::sensor::LidarConfig;
use sylva_env::sim::{Sim, SimConfig};
use sylva_env::world::{World, WorldConfig};

/// configs/eval-nbv.toml.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct EvalNbvConfig {
    /// Asset types: rect, cross, helicoid, tree.
    pub worlds: Vec<String>,
    /// `sparse` or `dense`: with a seed s, the world preset is `<asset>-<sparsity>-1` placed
    /// with spatial distribution s (seeds 1, 2, 3 are the thesis's worlds).
    pub sparsity: String,
    /// Spatial distributions: seed s places the world `<asset>-<sparsity>-1` with distribution s.
    pub seeds: Vec<u64>,
    /// Localization-noise levels (0, 1, 2).
    pub noise: Vec<usize>,
    /// Runs per (world, seed, noise, policy); run r uses simulation seed `seed + r`-derived.
    pub runs: usize,
    /// Policy names, or ["all"].
    pub policies: Vec<String>,
    /// Robot control: `teleport` (the default; one scan per goal) or `husky` (driven along A* paths).
    #[serde(default = "d_mode")]
    pub mode: Mode,
    /// 3 (OS1-16, 3D map) or 2 (planar-360, the world sliced at lidar height).
    #[serde(default = "d_dims")]
    pub dims: usize,
    /// Base of every simulation seed.
    #[serde(default)]
    pub seed: u64,
    /// `[map]`: resolution, cuboid size, map height, sensor model and thresholds (SPEC §3–§4).
    #[serde(default)]
    pub map: MapConfig,
    /// `[robot]`: footprint, radius, kinematic limits, scan rates and localization-noise levels (SPEC §2).
    #[serde(default)]
    pub robot: RobotConfig,
    /// `[policy]`: the NBV settings (search range, α, gain variants, `nbv-quality`'s predictor; SPEC §9).
    #[serde(default)]
    pub policy: PolicyConfig,
    /// `[explore]`: the stopping rule, `stop_discovered` (0.7) and `max_goals` (100).
    #[serde(default)]
    pub explore: ExploreConfig,
    /// `[quality]`: the metric constants behind Q (p̂, d_r, the observed test, Sinkhorn; SPEC §5).
    #[serde(default)]
    pub quality: QualityConfig,
}

fn d_mode() -> Mode {
    Mode::Teleport
}

fn d_dims() -> usize {
    3
}

const ASSETS: [&str; 4] = ["rect", "cross", "helicoid", "tree"];

impl Validate for EvalNbvConfig {
    fn validate(&self, f: &str) -> Result<()> {
        for w in &self.worlds {
            if !ASSETS.contains(&w.as_str()) {
                return Err(Error::input(format!(
                    "{f}: worlds: unknown asset `{w}` (allowed: {})",
                    ASSETS.join(", ")
                )));
            }
        }
        if self.worlds.is_empty() || self.seeds.is_empty() || self.noise.is_empty() {
            return Err(Error::input(format!("{f}: worlds, seeds and noise must not be empty")));
        }
        if !["sparse", "dense"].contains(&self.sparsity.as_str()) {
            return Err(Error::input(format!("{f}: sparsity `{}`: allowed sparse, dense", self.sparsity)));
        }
        if let Some(&z) = self.noise.iter().find(|&&z| z > 2) {
            return Err(Error::input(format!("{f}: noise level {z}: allowed 0, 1, 2")));
        }
        if self.dims != 2 && self.dims != 3 {
            return Err(Error::input(format!("{f}: dims {}: allowed 2, 3", self.dims)));
        }
        check_range(f, "runs", self.runs, 1, 1000)?;
        self.kinds()?;
        self.map.validate(f)?;
        self.robot.validate(f)?;
        self.policy.validate(f)?;
        self.explore.validate(f)?;
        self.quality.validate(f)
    }
}

impl EvalNbvConfig {
    /// The built-in configs/eval-nbv.toml, or a file.
    pub fn load(path: Option<&str>) -> Result<(EvalNbvConfig, String)> {
        match path {
            Some(p) => {
                let text = std::fs::read_to_string(p).map_err(|e| Error::user_io(Path::new(p), e))?;
                Ok((config::parse(&text, p)?, p.to_string()))
            }
            None => {
                let label = "configs/eval-nbv.toml (built in)";
                let text = config::PRESETS.iter().find(|(k, _)| *k == "eval-nbv").expect("embedded").1;
                Ok((config::parse(text, label)?, label.to_string()))
            }
        }
    }

    /// The policies `policies` names (`all`: every policy, in order); an input error for an unknown name.
    pub fn kinds(&self) -> Result<Vec<PolicyKind>> {
        PolicyKind::parse_list(&self.policies.join(","))
    }
}

/// One run of the grid.
#[derive(Clone, Debug)]
struct Job {
    /// Index into the world list (`world_keys`).
    world: usize,
    policy: PolicyKind,
    asset: usize,
    seed: u64,
    noise: usize,
    run: usize,
}

/// Run the experiment into `out`; `progress(done, total)` after each run.
pub fn run(
    cfg: &EvalNbvConfig,
    label: &str,
    out: &Path,
    progress: impl Fn(usize, usize) + Sync,
) -> Result<PathBuf> {
    let kinds = cfg.kinds()?;
    let predictor = match &cfg.policy.predictor {
        Some(name) => Predictor::load_named(name)?,
        None => Predictor::builtin(cfg.dims),
    };
    if predictor.dims != cfg.dims {
        return Err(Error::input(format!(
            "policy.predictor: a {}D predictor for a {}D evaluation",
            predictor.dims, cfg.dims
        )));
    }
    let lidar_name = if cfg.dims == 3 { "os1-16" } else { "planar-360" };
    let lidar = config::load::<LidarConfig>("lidars", lidar_name)?.0;
    let dir = OutDir::create(out, false)?;

    // Worlds and their ground truth, once each.
    let world_keys: Vec<(usize, u64)> =
        (0..cfg.worlds.len()).flat_map(|a| cfg.seeds.iter().map(move |&s| (a, s))).collect();
    let worlds: Vec<Arc<(Arc<World>, GroundTruth)>> = world_keys
        .par_iter()
        .map(|&(a, s)| -> Result<Arc<(Arc<World>, GroundTruth)>> {
            let (wc, _) =
                config::load::<WorldConfig>("worlds", &format!("{}-{}-1", cfg.worlds[a], cfg.sparsity))?;
            let w = Arc::new(World::build(&wc, Some(s))?);
            let sc = sim_config(cfg, &lidar, 0, 0);
            let gt = if cfg.dims == 3 {
                GroundTruth::D3(to_f32(Sim::<3>::new(&w, sc)?.ground_truth()))
            } else {
                GroundTruth::D2(to_f32(Sim::<2>::new(&w, sc)?.ground_truth()))
            };
            Ok(Arc::new((w, gt)))
        })
        .collect::<Result<_>>()?;

    let mut jobs = Vec::new();
    for (world, &(asset, seed)) in world_keys.iter().enumerate() {
        for &noise in &cfg.noise {
            for run in 0..cfg.runs {
                for &policy in &kinds {
                    jobs.push(Job { world, policy, asset, seed, noise, run });
                }
            }
        }
    }
    let done = AtomicUsize::new(0);
    progress(0, jobs.len());
    let results: Vec<Vec<StepRow>> = jobs
        .par_iter()
        .map(|j| -> Result<Vec<StepRow>> {
            let (w, gt) = &*worlds[j.world];
            // The same simulation seed for every policy of a (world, noise, run).
            let sim_seed = cfg.seed
                ^ (j.seed << 32)
                ^ ((j.asset as u64) << 24)
                ^ ((j.noise as u64) << 16)
                ^ j.run as u64;
            let sc = sim_config(cfg, &lidar, j.noise, sim_seed);
            let rows = match gt {
                GroundTruth::D3(g) => {
                    let mut p = policy::make::<3>(j.policy, sim_seed);
                    explore(w, sc, p.as_mut(), &cfg.policy, &cfg.explore, &cfg.quality, Some(&predictor), g)?
                }
                GroundTruth::D2(g) => {
                    let mut p = policy::make::<2>(j.policy, sim_seed);
                    explore(w, sc, p.as_mut(), &cfg.policy, &cfg.explore, &cfg.quality, Some(&predictor), g)?
                }
            };
            progress(done.fetch_add(1, Ordering::Relaxed) + 1, jobs.len());
            Ok(rows)
        })
        .collect::<Result<_>>()?;

    write_steps(&dir.path("steps.csv"), cfg, &jobs, &results)?;
    let summary = summarize(cfg, &kinds, &jobs, &results);
    write_summary(&dir.path("summary.csv"), &summary)?;
    for (a, name) in cfg.worlds.iter().enumerate() {
        curves(&dir.path(&format!("curves_{name}.png")), cfg, name, a, &kinds, &jobs, &results)?;
    }
    let report = report(cfg, label, &kinds, &summary);
    write_atomic(&dir.path("report.md"), |w| w.write_all(report.as_bytes()))?;
    dir.commit()
}

enum GroundTruth {
    D2(Grid<f32, 2>),
    D3(Grid<f32, 3>),
}

fn to_f32<const D: usize>(g: Grid<u8, D>) -> Grid<f32, D> {
    Grid { spec: g.spec, data: g.data.iter().map(|&v| v as f32).collect() }
}

fn sim_config(cfg: &EvalNbvConfig, lidar: &LidarConfig, noise: usize, seed: u64) -> SimConfig {
    SimConfig {
        lidar: lidar.clone(),
        map: cfg.map.clone(),
        robot: cfg.robot.clone(),
        noise,
        mode: cfg.mode,
        seed,
        keep_scans: false,
    }
}

fn write_steps(path: &Path, cfg: &EvalNbvConfig, jobs: &[Job], results: &[Vec<StepRow>]) -> Result<()> {
    write_atomic(path, |w| {
        writeln!(
            w,
            "policy,world,seed,noise,run,step,discovered,q,q_ahd,q_all,path_m,decision_ms,q_minmax,q_occ,n_occ,q_empty,n_empty"
        )?;
        for (j, rows) in jobs.iter().zip(results) {
            for r in rows {
                writeln!(
                    w,
                    "{},{},{},{},{},{},{:.6},{:.6},{:.6},{:.6},{:.3},{:.3},{:.6},{:.6},{},{:.6},{}",
                    j.policy.name(),
                    cfg.worlds[j.asset],
                    j.seed,
                    j.noise,
                    j.run,
                    r.step,
                    r.discovered,
                    r.q,
                    r.q_ahd,
                    r.q_all,
                    r.path_m,
                    r.decision_ms,
                    r.q_minmax,
                    r.q_occ,
                    r.n_occ,
                    r.q_empty,
                    r.n_empty
                )?;
            }
        }
        Ok(())
    })
}

/// The discovered-ratio grid the curves are resampled on, [0, stop].
pub fn x_grid(stop: f64) -> Vec<f64> {
    let n = 140;
    (0..=n).map(|k| stop * k as f64 / n as f64).collect()
}

/// Q of a run at discovered ratio x: linear between its steps, flat before the first and
/// after the last (a run that stops early keeps its final Q).
fn q_at(rows: &[StepRow], x: f64) -> f64 {
    value_at(rows, x, |r| r.q)
}

/// `q_at` for any per-step value.
fn value_at(rows: &[StepRow], x: f64, q: fn(&StepRow) -> f64) -> f64 {
    value_at_by(rows, x, |r| r.discovered, q)
}

/// The value `q` of a run at discovered ratio x (`disc` of each row): linear between rows, flat
/// before the first and after the last.
pub fn value_at_by<T>(rows: &[T], x: f64, disc: impl Fn(&T) -> f64, q: impl Fn(&T) -> f64) -> f64 {
    let first = rows.first().expect("a run has its first scan");
    if x <= disc(first) {
        return q(first);
    }
    for w in rows.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        if x <= disc(b) && disc(b) > disc(a) {
            return q(a) + (q(b) - q(a)) * (x - disc(a)) / (disc(b) - disc(a));
        }
    }
    q(rows.last().unwrap())
}

/// `q_auc` (SPEC §9): the area under Q against the discovered ratio on [0, stop], divided by
/// `stop` (trapezoids on the resampled curve).
pub fn q_auc(rows: &[StepRow], stop: f64) -> f64 {
    auc(rows, stop, |r| r.q)
}

/// `q_auc` of any per-step value.
fn auc(rows: &[StepRow], stop: f64, q: fn(&StepRow) -> f64) -> f64 {
    auc_by(rows, stop, |r| r.discovered, q)
}

/// The area under `q` against `disc` on [0, stop], divided by `stop`, for any row type.
pub fn auc_by<T>(
    rows: &[T],
    stop: f64,
    disc: impl Fn(&T) -> f64 + Copy,
    q: impl Fn(&T) -> f64 + Copy,
) -> f64 {
    let xs = x_grid(stop);
    let ys: Vec<f64> = xs.iter().map(|&x| value_at_by(rows, x, disc, q)).collect();
    let area: f64 = xs.windows(2).zip(ys.windows(2)).map(|(x, y)| (x[1] - x[0]) * (y[0] + y[1]) / 2.0).sum();
    area / stop
}

/// One line of summary.csv.
#[derive(Clone, Debug, Serialize)]
pub struct SummaryRow {
    /// Policy name (`nbv-nobs`, `closest-frontier`, ...).
    pub policy: String,
    /// World type: the asset (`rect`, `cross`, `helicoid`, `tree`), over all its seeds.
    pub world: String,
    /// Runs of the policy in this world type: seeds × noise levels × runs.
    pub runs: usize,
    /// Mean `q_auc` over the runs: the area under Q against the discovered ratio on [0, `stop_discovered`],
    /// divided by `stop_discovered` (Fig 6.2).
    pub q_auc: f64,
    /// Mean Q (eq 6.5) after the runs' last goal.
    pub final_q: f64,
    /// Mean goals to 70 % discovered over the runs that got there (`None`: no run did).
    pub goals_to_70: Option<f64>,
    /// How many runs got there.
    pub reached: usize,
    /// Mean wall-clock milliseconds of one goal decision, over every goal of the runs (step 0 excluded).
    pub decision_ms: f64,
    /// `q_auc` of the thesis's min–max normalized Q (report only).
    pub q_auc_minmax: f64,
    /// `q_auc` of Q's two parts, mean COV over the observed U_occ cuboids and mean 1 − L1/N
    /// over the observed U_empty ones (report only).
    pub q_auc_occ: f64,
    /// `q_auc` of Q's U_empty part, mean 1 − L1/N over the observed U_empty cuboids (report only).
    pub q_auc_empty: f64,
    /// Mean share of U_occ among the observed cuboids at the end of a run.
    pub occ_share: f64,
}

fn summarize(
    cfg: &EvalNbvConfig,
    kinds: &[PolicyKind],
    jobs: &[Job],
    results: &[Vec<StepRow>],
) -> Vec<SummaryRow> {
    let stop = cfg.explore.stop_discovered;
    let mut out = Vec::new();
    for (a, world) in cfg.worlds.iter().enumerate() {
        for k in kinds {
            let runs: Vec<&Vec<StepRow>> = jobs
                .iter()
                .zip(results)
                .filter(|(j, _)| j.asset == a && j.policy == *k)
                .map(|(_, r)| r)
                .collect();
            let n = runs.len().max(1) as f64;
            let reached: Vec<f64> = runs
                .iter()
                .filter_map(|r| r.iter().find(|s| s.discovered >= stop).map(|s| s.step as f64))
                .collect();
            let decisions: Vec<f64> =
                runs.iter().flat_map(|r| r.iter().skip(1).map(|s| s.decision_ms)).collect();
            out.push(SummaryRow {
                policy: k.name().to_string(),
                world: world.clone(),
                runs: runs.len(),
                q_auc: runs.iter().map(|r| q_auc(r, stop)).sum::<f64>() / n,
                q_auc_minmax: runs.iter().map(|r| auc(r, stop, |s| s.q_minmax)).sum::<f64>() / n,
                q_auc_occ: runs.iter().map(|r| auc(r, stop, |s| s.q_occ)).sum::<f64>() / n,
                q_auc_empty: runs.iter().map(|r| auc(r, stop, |s| s.q_empty)).sum::<f64>() / n,
                occ_share: runs
                    .iter()
                    .map(|r| r.last().map_or(0.0, |s| s.n_occ as f64 / (s.n_occ + s.n_empty).max(1) as f64))
                    .sum::<f64>()
                    / n,
                final_q: runs.iter().map(|r| r.last().unwrap().q).sum::<f64>() / n,
                goals_to_70: (!reached.is_empty())
                    .then(|| reached.iter().sum::<f64>() / reached.len() as f64),
                reached: reached.len(),
                decision_ms: decisions.iter().sum::<f64>() / decisions.len().max(1) as f64 + 0.0,
            });
        }
    }
    out
}

fn write_summary(path: &Path, rows: &[SummaryRow]) -> Result<()> {
    write_atomic(path, |w| {
        writeln!(w, "policy,world,runs,q_auc,final_q,goals_to_70,decision_ms")?;
        for r in rows {
            let g = r.goals_to_70.map_or(String::new(), |g| format!("{g:.2}"));
            writeln!(
                w,
                "{},{},{},{:.6},{:.6},{},{:.3}",
                r.policy, r.world, r.runs, r.q_auc, r.final_q, g, r.decision_ms
            )?;
        }
        Ok(())
    })
}

fn curves(
    path: &Path,
    cfg: &EvalNbvConfig,
    world: &str,
    asset: usize,
    kinds: &[PolicyKind],
    jobs: &[Job],
    results: &[Vec<StepRow>],
) -> Result<()> {
    let xs = x_grid(cfg.explore.stop_discovered);
    let runs_per_policy =
        jobs.iter().filter(|j| j.asset == asset && Some(&j.policy) == kinds.first()).count();
    let bands: Vec<Band> = kinds
        .iter()
        .enumerate()
        .map(|(ki, k)| {
            let runs: Vec<&Vec<StepRow>> = jobs
                .iter()
                .zip(results)
                .filter(|(j, _)| j.asset == asset && j.policy == *k)
                .map(|(_, r)| r)
                .collect();
            let at: Vec<Vec<f64>> = xs.iter().map(|&x| runs.iter().map(|r| q_at(r, x)).collect()).collect();
            Band {
                label: k.name().to_string(),
                x: xs.clone(),
                mid: at.iter().map(|v| v.iter().sum::<f64>() / v.len().max(1) as f64).collect(),
                lo: at.iter().map(|v| v.iter().copied().fold(f64::INFINITY, f64::min)).collect(),
                hi: at.iter().map(|v| v.iter().copied().fold(f64::NEG_INFINITY, f64::max)).collect(),
                color: plot::PALETTE[ki % plot::PALETTE.len()],
            }
        })
        .collect();
    plot::band_grid_sized(
        path,
        &format!(
            "Q against discovered ground ({world}, {runs_per_policy} run{} per policy)",
            if runs_per_policy == 1 { "" } else { "s" }
        ),
        1,
        1,
        (720, 480),
        &[(String::new(), "discovered ratio".to_string(), bands)],
    )
}

fn report(cfg: &EvalNbvConfig, label: &str, kinds: &[PolicyKind], rows: &[SummaryRow]) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let _ = writeln!(s, "# NBV-XP: exploration policies against map quality\n");
    let _ = writeln!(
        s,
        "Config `{label}`: worlds {:?} ({}), seeds {:?}, noise {:?}, {} runs, mode {:?}, {}D; stop at {:.0} % \
         discovered or {} goals. Q is eq 6.5 over the observed cuboids of the region of interest \
         (COV in U_occ, 1 − L1/N in U_empty); `q_auc` is the area under Q against the discovered \
         ratio on [0, {}], divided by {}.\n",
        cfg.worlds,
        cfg.sparsity,
        cfg.seeds,
        cfg.noise,
        cfg.runs,
        cfg.mode,
        cfg.dims,
        100.0 * cfg.explore.stop_discovered,
        cfg.explore.max_goals,
        cfg.explore.stop_discovered,
        cfg.explore.stop_discovered
    );
    let _ =
        writeln!(s, "| world | policy | runs | q_auc | final Q | goals to 70 % (reached) | decision ms |");
    let _ = writeln!(s, "|---|---|---|---|---|---|---|");
    for r in rows {
        let g = r.goals_to_70.map_or("–".to_string(), |g| format!("{g:.1}"));
        let _ = writeln!(
            s,
            "| {} | {} | {} | {:.4} | {:.4} | {} ({}/{}) | {:.1} |",
            r.world, r.policy, r.runs, r.q_auc, r.final_q, g, r.reached, r.runs, r.decision_ms
        );
    }
    let _ = writeln!(s, "\n## Statistics-based NBV against the baselines (thesis Fig 6.2)\n");
    let _ = writeln!(
        s,
        "| world | best NBV (q_auc) | best baseline (q_auc) | mean NBV − mean baseline | the same with the thesis's min–max Q | U_occ part (mean COV): NBV, baseline | U_empty part (1 − L1/N): NBV, baseline | observed U_occ share |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|");
    let stat_policies: BTreeMap<&str, bool> = kinds.iter().map(|k| (k.name(), k.is_baseline())).collect();
    for w in &cfg.worlds {
        let here: Vec<&SummaryRow> = rows.iter().filter(|r| &r.world == w).collect();
        let nbv: Vec<&&SummaryRow> =
            here.iter().filter(|r| stat_policies.get(r.policy.as_str()) == Some(&false)).collect();
        let base: Vec<&&SummaryRow> =
            here.iter().filter(|r| stat_policies.get(r.policy.as_str()) == Some(&true)).collect();
        if nbv.is_empty() || base.is_empty() {
            continue;
        }
        let best = |v: &[&&SummaryRow]| {
            v.iter().max_by(|a, b| a.q_auc.total_cmp(&b.q_auc)).map(|r| (r.policy.clone(), r.q_auc)).unwrap()
        };
        let mean = |v: &[&&SummaryRow], f: fn(&SummaryRow) -> f64| {
            v.iter().map(|r| f(r)).sum::<f64>() / v.len() as f64
        };
        let (bn, bq) = best(&nbv);
        let (bb, bbq) = best(&base);
        let _ = writeln!(
            s,
            "| {w} | {bn} ({bq:.4}) | {bb} ({bbq:.4}) | {:+.4} | {:+.4} | {:.4}, {:.4} | {:.4}, {:.4} | {:.1} % |",
            mean(&nbv, |r| r.q_auc) - mean(&base, |r| r.q_auc),
            mean(&nbv, |r| r.q_auc_minmax) - mean(&base, |r| r.q_auc_minmax),
            mean(&nbv, |r| r.q_auc_occ),
            mean(&base, |r| r.q_auc_occ),
            mean(&nbv, |r| r.q_auc_empty),
            mean(&base, |r| r.q_auc_empty),
            100.0 * here.iter().map(|r| r.occ_share).sum::<f64>() / here.len() as f64,
        );
    }
    let _ = writeln!(
        s,
        "\nCurves: {}.",
        cfg.worlds.iter().map(|w| format!("![{w}](curves_{w}.png)")).collect::<Vec<_>>().join(" ")
    );
    s
}

/// `sylva demo`'s policy comparison: configs/eval-nbv-quick.toml (two NBV policies and two
/// baselines in the default tree world) into `out`; returns the report section.
pub fn demo_section(out: &Path, progress: impl Fn(usize, usize) + Sync) -> Result<String> {
    let label = "configs/eval-nbv-quick.toml (built in)";
    let text = config::PRESETS.iter().find(|(k, _)| *k == "eval-nbv-quick").expect("embedded").1;
    let cfg: EvalNbvConfig = config::parse(text, label)?;
    let t = std::time::Instant::now();
    run(&cfg, label, out, progress)?;
    let secs = t.elapsed().as_secs_f64();
    let summary = std::fs::read_to_string(out.join("summary.csv"))
        .map_err(|e| Error::io(format!("reading {}", out.join("summary.csv").display()), e))?;
    let name = out.file_name().map_or("nbv".into(), |n| n.to_string_lossy().into_owned());
    let mut s = format!(
        "## Exploration policies (NBV-XP, thesis Fig 6.2)\n\n`{label}`: {} in `tree-sparse-1`, {}D, \
         teleport, at most {} goals ({secs:.1} s). Q against the discovered ratio, and the summary \
         (`sylva eval` writes the same for any grid):\n\n![curves]({name}/curves_tree.png)\n\n",
        cfg.policies.join(", "),
        cfg.dims,
        cfg.explore.max_goals
    );
    let mut lines = summary.lines();
    if let Some(h) = lines.next() {
        s += &format!("| {} |\n|{}\n", h.replace(',', " | "), "---|".repeat(h.split(',').count()));
    }
    for l in lines {
        s += &format!("| {} |\n", l.replace(',', " | "));
    }
    Ok(s)
}
