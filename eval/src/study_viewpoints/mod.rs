//! `sylva study viewpoints` (thesis chapter 5, SPEC §7–§8): the experiments (WAYPOINTS driven
//! in husky mode, RANDOM teleports), the per-cuboid dataset of viewpoint statistics and
//! quality, the Mann–Whitney tests of Table 5.3, and the predictor study (random forests, R²,
//! importance, Spearman, confusion) with its distilled predictor file.

mod experiment;
mod fit;
mod median_split;
mod report;

use experiment::{Plan, experiment, plan};
pub use fit::SetFit;
use fit::{WorldFit, feature_names, predictor_study};
pub use median_split::{Test, tests};
use report::figures;

use crate::reference::Thesis;
use crate::stats::{mann_whitney_less, quantile};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::Path;
use sylva_env::config::{self, Validate};
use sylva_env::error::{Error, Result, check_range};
use sylva_env::grid::{Grid, MapConfig, decimal_f64};
use sylva_env::io::{OutDir, write_atomic};
use sylva_env::predictor::{Predictor, Provenance, Table};
use sylva_env::quality::{self, CuboidShape, QualityConfig};
use sylva_env::robot::{Mode, RobotConfig};
use sylva_env::roi::Roi;
use sylva_env::sensor::LidarConfig;
use sylva_env::sim::{Route, Sim, SimConfig, free_space, reachable_cells};
use sylva_env::world::{World, WorldConfig};

/// configs/study-viewpoints.toml: the settings of `sylva study viewpoints` (thesis chapter 5,
/// SPEC §7–§8).
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct StudyViewpointsConfig {
    /// 3 (OS1-16, 3D map and cuboids) or 2 (planar-360, the world sliced at lidar height,
    /// 10×10-pixel cuboids): the predictor is trained for that dimension.
    #[serde(default = "d_dims")]
    pub dims: usize,
    /// `[metrics]`: the constants of AHD, L1 and the observed test (SPEC §4–§5).
    #[serde(default)]
    pub metrics: QualityConfig,
    /// `[waypoints]`: the WAYPOINTS experiments, driven in husky mode.
    pub waypoints: WaypointsConfig,
    /// `[random]`: the RANDOM teleport experiments.
    pub random: RandomConfig,
    /// `[predictor]`: the predictor study (thesis §5.3).
    #[serde(default)]
    pub predictor: PredictorStudyConfig,
}

/// The predictor study (thesis §5.3): forest settings and whether z is an input.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct PredictorStudyConfig {
    /// `[predictor.forest]`: the random forests and their train/test split.
    #[serde(default)]
    pub forest: crate::forest::ForestConfig,
    /// Add the cuboid's height z to the four statistics (then no predictor file is written:
    /// the shipped predictor uses the four statistics).
    #[serde(default)]
    pub with_z: bool,
    /// Quantile bins per feature of the distilled lookup table.
    #[serde(default = "d_bins")]
    pub bins: usize,
}

fn d_dims() -> usize {
    3
}

fn d_bins() -> usize {
    12
}

impl Default for PredictorStudyConfig {
    fn default() -> Self {
        PredictorStudyConfig { forest: Default::default(), with_z: false, bins: d_bins() }
    }
}

/// The WAYPOINTS experiments: `route` driven in husky mode in each world at each noise level.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct WaypointsConfig {
    /// World presets (or files), one experiment per world and noise level.
    pub worlds: Vec<String>,
    /// Localization-noise levels (0, 1, 2; Table 3.2).
    pub noise: Vec<usize>,
    /// The nominal route, the same in every world; each waypoint moves to the nearest free
    /// cell reachable from the start (the thesis drove one list of waypoints by hand).
    pub route: Vec<[f32; 2]>,
    /// Base simulation seed: the experiment at place `id` of the plan uses `seed + id`.
    #[serde(default)]
    pub seed: u64,
}

/// The RANDOM experiments: teleports to random goals in each world at each noise level.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RandomConfig {
    /// World presets (or files), one experiment per world and noise level.
    pub worlds: Vec<String>,
    /// Localization-noise levels (0, 1, 2; Table 3.2).
    pub noise: Vec<usize>,
    /// Teleport goals per experiment, drawn uniformly from the reachable free space, one scan each.
    pub goals: usize,
    /// Base simulation seed: the experiment at place `id` of the plan uses `seed + id`.
    #[serde(default)]
    pub seed: u64,
}

impl Validate for StudyViewpointsConfig {
    fn validate(&self, f: &str) -> Result<()> {
        self.metrics.validate(f)?;
        check_range(f, "dims", self.dims, 2, 3)?;
        if self.waypoints.route.len() < 2 {
            return Err(Error::input(format!("{f}: `waypoints.route` needs at least 2 points")));
        }
        check_range(f, "random.goals", self.random.goals, 1, 100_000)?;
        self.predictor.forest.validate(f, feature_names(self).len())?;
        check_range(f, "predictor.bins", self.predictor.bins, 2, 64)?;
        for &n in self.waypoints.noise.iter().chain(&self.random.noise) {
            check_range(f, "noise[]", n, 0, 2)?;
        }
        for w in self.waypoints.worlds.iter().chain(&self.random.worlds) {
            config::load::<WorldConfig>("worlds", w).map_err(|e| Error::input(format!("{f}: {e}")))?;
        }
        Ok(())
    }
}

/// Statistic names in dataset order, and whether "better" means larger (n_obs, n_Ω, σ_θ) or
/// smaller (r_min) — SPEC §8's direction of H₁.
pub const STATISTICS: [(&str, bool); 4] =
    [("n_obs", true), ("r_min", false), ("n_omega", true), ("sigma_theta", true)];

/// One cuboid of one experiment.
pub struct Row {
    /// The experiment's place in the plan (WAYPOINTS first, then RANDOM; the `experiment` column).
    pub experiment: usize,
    /// `waypoints` or `random`.
    pub kind: &'static str,
    /// The experiment's world preset (or file).
    pub world: String,
    /// The world's asset type (`tree`, `rect`, ...).
    pub world_type: &'static str,
    /// Localization-noise level, 0–2 (Table 3.2).
    pub noise: usize,
    /// Cuboid index (i, j, k) in the cuboid grid; k = 0 in 2D.
    pub index: [usize; 3],
    /// Height of the cuboid's centre, metres (in 2D: the lidar's height).
    pub z: f64,
    /// U_occ (the ground truth holds an occupied voxel) rather than U_empty.
    pub occ: bool,
    /// Some voxel of the reconstruction has |p − 0.5| ≥ `observed_delta` (SPEC §4).
    pub observed: bool,
    /// n_obs, r_min (metres; the lidar's maximum range if never seen), n_Ω and σ_θ, in `STATISTICS`
    /// order (SPEC §7).
    pub stats: [f64; 4],
    /// AHD for U_occ, L1 for U_empty.
    pub quality: f64,
}

/// Everything the viewpoint study computes, before it is written (CSV, plots, report).
pub struct ViewpointStudy {
    cfg: StudyViewpointsConfig,
    label: String,
    plan: Vec<Plan>,
    /// Every region-of-interest cuboid of every experiment.
    pub rows: Vec<Row>,
    /// The median-split tests of every experiment and set (Table 5.3).
    pub tests: Vec<Test>,
    /// The predictor study per set (occ, empty).
    pub sets: Vec<SetFit>,
    by_world: Vec<WorldFit>,
}

/// Run the study into `out`: dataset.csv, tests.csv, table_5_3.md, the predictor's files and
/// figures, predictor.json and report.md.
pub fn run(
    cfg: &StudyViewpointsConfig,
    cfg_label: &str,
    out: &Path,
    progress: impl FnMut(&str, usize, usize) + Send,
) -> Result<std::path::PathBuf> {
    let dir = OutDir::create(out, false)?;
    let thesis = Thesis::load()?;
    let study = ViewpointStudy::compute(cfg, cfg_label, progress)?;
    study.write_data(&dir)?;
    figures(&dir, &study.rows, &study.sets)?;
    study.report(&dir, &thesis)?;
    dir.commit()
}

impl ViewpointStudy {
    /// Run the experiments (in parallel, collected in plan order), the tests of Table 5.3 and
    /// the predictor study (thesis §5.3). `cfg_label` names the config in the predictor's
    /// provenance.
    pub fn compute(
        cfg: &StudyViewpointsConfig,
        cfg_label: &str,
        mut progress: impl FnMut(&str, usize, usize) + Send,
    ) -> Result<Self> {
        let plan = plan(cfg);
        let done = std::sync::atomic::AtomicUsize::new(0);
        let shared = std::sync::Mutex::new(&mut progress);
        let per: Vec<Result<Vec<Row>>> = plan
            .par_iter()
            .enumerate()
            .map(|(id, p)| {
                let r =
                    experiment(id, &Plan { seed: p.seed + id as u64, ..p.clone() }, &cfg.metrics, cfg.dims);
                let k = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
                if let Ok(mut f) = shared.lock() {
                    (*f)("experiments", k, plan.len());
                }
                r
            })
            .collect();
        let mut rows = Vec::new();
        for r in per {
            rows.extend(r?);
        }
        let mut all_tests = Vec::new();
        for id in 0..plan.len() {
            let exp: Vec<&Row> = rows.iter().filter(|r| r.experiment == id).collect();
            for occ in [true, false] {
                all_tests.extend(tests(&exp, id, occ));
            }
        }
        progress("predictor", 0, 1);
        let (sets, by_world) = predictor_study(cfg, &rows)?;
        progress("predictor", 1, 1);
        Ok(ViewpointStudy {
            cfg: cfg.clone(),
            label: cfg_label.to_string(),
            plan,
            rows,
            tests: all_tests,
            sets,
            by_world,
        })
    }

    /// Experiments of one kind (`waypoints`, `random`).
    fn ids(&self, kind: &str) -> Vec<usize> {
        self.plan.iter().enumerate().filter(|(_, p)| p.kind == kind).map(|(i, _)| i).collect()
    }

    /// The distilled predictor (SPEC §8), when both sets were fitted without z.
    pub fn predictor(&self) -> Option<Predictor> {
        let [occ, empty] = &self.sets[..] else { return None };
        let (Some(t_occ), Some(t_empty)) = (&occ.table, &empty.table) else { return None };
        Some(Predictor {
            format: sylva_env::predictor::FORMAT.into(),
            version: sylva_env::predictor::VERSION,
            dims: self.cfg.dims,
            features: sylva_env::predictor::FEATURES.iter().map(|s| s.to_string()).collect(),
            cuboid: MapConfig::default().cuboid,
            res: MapConfig::default().res,
            occ: t_occ.clone(),
            empty: t_empty.clone(),
            provenance: Provenance {
                created_by: format!("sylva {} study viewpoints", env!("CARGO_PKG_VERSION")),
                study_config: self.label.clone(),
                experiments: self.plan.len(),
                samples_occ: occ.observed,
                samples_empty: empty.observed,
                forest_r2_test_occ: occ.r2.map_or(f64::NAN, |r| r.1),
                forest_r2_test_empty: empty.r2.map_or(f64::NAN, |r| r.1),
            },
            prepared: Default::default(),
        })
    }
}
