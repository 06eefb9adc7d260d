//! `sylva eval nbv` — the NBV-XP experiment (thesis §6.3, SPEC §9): every policy explores every
//! world (asset × spatial distribution) at every noise level, several runs each, on the same
//! seeds; Q is measured against the ground truth after each goal, and the policies compared
//! with intervals (SPEC §11). [`evaluate`] gives an [`NbvEvaluation`] in memory; [`run`] also
//! writes its folder: `steps.csv`, `summary.csv`, `comparisons.csv`, one
//! `curves_<world>.png` per world type (Fig 6.2) and `report.md`.

mod evaluation;
mod report;

pub use evaluation::{NbvEvaluation, NbvStepRow, NbvSummaryRow};
pub use report::demo_section;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use sylva_env::config::{self, Validate};
use sylva_env::error::{Error, Result, check_range};
use sylva_env::explore::{ExploreConfig, StepRow, explore};
use sylva_env::goal::{self, NbvConfig, PolicyKind};
use sylva_env::grid::{Grid, MapConfig};
use sylva_env::io::OutDir;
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
    pub policy: NbvConfig,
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
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Job {
    /// Index into the world list (asset × seed).
    pub world: usize,
    /// The policy.
    pub policy: PolicyKind,
    /// Index of the asset type in `worlds`.
    pub asset: usize,
    /// The spatial distribution.
    pub seed: u64,
    /// The localization-noise level.
    pub noise: usize,
    /// The run.
    pub run: usize,
}

/// Run the experiment into `out` (which must not exist, or be empty); `progress(done,
/// total)` after each run. Returns the folder.
pub fn run(
    cfg: &EvalNbvConfig,
    label: &str,
    out: &Path,
    progress: impl Fn(usize, usize) + Sync,
) -> Result<PathBuf> {
    cfg.kinds()?;
    let dir = OutDir::create(out, false)?;
    let ev = evaluate(cfg, label, progress)?;
    ev.write_into(&dir)?;
    dir.commit()
}

/// Run the experiment; `progress(done, total)` after each run.
pub fn evaluate(
    cfg: &EvalNbvConfig,
    label: &str,
    progress: impl Fn(usize, usize) + Sync,
) -> Result<NbvEvaluation> {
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
    let results: Vec<Vec<StepRow>> = crate::rounds::try_map(jobs.len(), |k| -> Result<Vec<StepRow>> {
        let j = &jobs[k];
        let (w, gt) = &*worlds[j.world];
        // The same simulation seed for every policy of a (world, noise, run).
        let sim_seed = sylva_env::seeds::nbv_run(cfg.seed, j.seed, j.asset, j.noise, j.run);
        let sc = sim_config(cfg, &lidar, j.noise, sim_seed);
        let rows = match gt {
            GroundTruth::D3(g) => {
                let mut p = goal::make::<3>(j.policy, sim_seed);
                explore(w, sc, p.as_mut(), &cfg.policy, &cfg.explore, &cfg.quality, Some(&predictor), g)?
            }
            GroundTruth::D2(g) => {
                let mut p = goal::make::<2>(j.policy, sim_seed);
                explore(w, sc, p.as_mut(), &cfg.policy, &cfg.explore, &cfg.quality, Some(&predictor), g)?
            }
        };
        progress(done.fetch_add(1, Ordering::Relaxed) + 1, jobs.len());
        Ok(rows)
    })?;
    Ok(NbvEvaluation::new(cfg.clone(), label.to_string(), kinds, jobs, results))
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
