//! `sylva study viewpoints` (thesis chapter 5, SPEC §7–§8): the experiments (WAYPOINTS driven
//! in husky mode, RANDOM teleports), the per-cuboid dataset of viewpoint statistics and
//! quality, the Mann–Whitney tests of Table 5.3, and the predictor study (random forests, R²,
//! importance, Spearman, confusion) with its distilled predictor file.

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

fn snap(world: &World, map: &MapConfig, robot: &RobotConfig, route: &[[f32; 2]]) -> Result<Vec<[f32; 2]>> {
    let blocked = free_space(world, map, robot.radius);
    let cells = reachable_cells(&blocked, world.config.start)?;
    let spec = blocked.spec;
    Ok(route
        .iter()
        .map(|p| {
            let best = cells
                .iter()
                .map(|&c| spec.centre(spec.unlinear(c)))
                .min_by(|a, b| {
                    let da = (a[0] - p[0]).powi(2) + (a[1] - p[1]).powi(2);
                    let db = (b[0] - p[0]).powi(2) + (b[1] - p[1]).powi(2);
                    da.total_cmp(&db)
                })
                .unwrap();
            [best[0], best[1]]
        })
        .collect())
}

/// One planned experiment.
#[derive(Clone, Debug)]
struct Plan {
    kind: &'static str,
    world: String,
    noise: usize,
    route: Route,
    mode: Mode,
    seed: u64,
}

/// Run one experiment and return its region-of-interest cuboids (the map is 3 m tall, so
/// every layer belongs to it).
fn experiment(id: usize, plan: &Plan, q: &QualityConfig, dims: usize) -> Result<Vec<Row>> {
    if dims == 2 { experiment_d::<2>(id, plan, q) } else { experiment_d::<3>(id, plan, q) }
}

fn experiment_d<const D: usize>(id: usize, plan: &Plan, q: &QualityConfig) -> Result<Vec<Row>> {
    let Plan { kind, world: name, noise, route, mode, seed } = plan.clone();
    let (wc, _) = config::load::<WorldConfig>("worlds", &name)?;
    let w = std::sync::Arc::new(World::build(&wc, None)?);
    let map = MapConfig { height: 3.0, ..MapConfig::default() };
    let robot = RobotConfig::default();
    let route = match route {
        Route::Waypoints(p) => Route::Waypoints(snap(&w, &map, &robot, &p)?),
        r => r,
    };
    let lidar = if D == 3 { "os1-16" } else { "planar-360" };
    let sc = SimConfig {
        lidar: config::load::<LidarConfig>("lidars", lidar)?.0,
        map: map.clone(),
        robot,
        noise,
        mode,
        seed,
        keep_scans: false,
    };
    let mut sim = Sim::<D>::new(&w, sc)?;
    sim.run(&route, |_, _| {})?;
    let rec = sim.map.to_grid();
    let gtu = sim.ground_truth();
    let gt = Grid { spec: rec.spec, data: gtu.data.iter().map(|&v| v as f32).collect() };
    let n = map.cuboid;
    let shape = [n; D];
    let c = CuboidShape { shape: &shape, res: decimal_f64(map.res) };
    let sspec = sim.stats.spec;
    let roi = Roi::new(&sspec);
    let mut rows = Vec::new();
    for ci in 0..sspec.len() {
        let idx = sspec.unlinear(ci);
        if !roi.contains(&idx) {
            continue;
        }
        let (r, g) = (quality::extract(&rec, idx, n), quality::extract(&gt, idx, n));
        let occ = g.iter().any(|&v| v > 0.5);
        let observed = quality::is_observed(&r, q.observed_delta);
        let s = sim.stats.get(ci);
        let r_min = if s.r_min.is_finite() { s.r_min as f64 } else { sim.cfg.lidar.max_range as f64 };
        let quality = if occ { quality::ahd(&r, &g, c, q) } else { quality::l1(&r) };
        let k = if D == 3 { idx[2] } else { 0 };
        rows.push(Row {
            experiment: id,
            kind,
            world: name.clone(),
            world_type: w.config.asset.name(),
            noise,
            index: [idx[0], idx[1], k],
            z: if D == 3 {
                (k as f64 + 0.5) * decimal_f64(map.cuboid_size())
            } else {
                sim.cfg.lidar.height as f64
            },
            occ,
            observed,
            stats: [s.n_obs as f64, r_min, s.n_omega as f64, s.sigma_theta as f64],
            quality,
        });
    }
    Ok(rows)
}

/// Fig 5.2 (quality against each statistic: median and IQR over statistic bins), Fig 5.3
/// (quality by z layer), Fig 5.5 (importance), Fig 5.6 (Spearman), Fig 5.7 (confusion).
fn figures(dir: &OutDir, rows: &[Row], sets: &[SetFit]) -> Result<()> {
    use crate::plot::{self, Band, PALETTE};
    let mut panels = Vec::new();
    for (set, occ) in [("U_occ: AHD", true), ("U_empty: L1", false)] {
        let sel: Vec<&Row> = rows.iter().filter(|r| r.observed && r.occ == occ).collect();
        for (si, (stat, _)) in STATISTICS.iter().enumerate() {
            let vals: Vec<f64> = sel.iter().map(|r| r.stats[si]).collect();
            // 12 bins at the statistic's quantiles (ties merge bins).
            let mut edges: Vec<f64> = (0..=12).map(|k| quantile(&vals, k as f64 / 12.0)).collect();
            edges.dedup();
            let (mut x, mut mid, mut lo, mut hi) = (vec![], vec![], vec![], vec![]);
            for w in edges.windows(2) {
                let last = w[1] == *edges.last().unwrap();
                let q: Vec<f64> = sel
                    .iter()
                    .filter(|r| r.stats[si] >= w[0] && (r.stats[si] < w[1] || last && r.stats[si] <= w[1]))
                    .map(|r| r.quality)
                    .collect();
                if q.is_empty() {
                    continue;
                }
                x.push(0.5 * (w[0] + w[1]));
                mid.push(quantile(&q, 0.5));
                lo.push(quantile(&q, 0.25));
                hi.push(quantile(&q, 0.75));
            }
            let band = Band { label: String::new(), x, mid, lo, hi, color: PALETTE[if occ { 0 } else { 1 }] };
            panels.push((format!("{set} vs {stat}"), stat.to_string(), vec![band]));
        }
    }
    plot::band_grid(
        &dir.path("quality_vs_statistics.png"),
        "Quality against the viewpoint statistics (median, IQR)",
        2,
        4,
        &panels,
    )?;
    let mut z_panels = Vec::new();
    for (set, occ) in [("U_occ: AHD", true), ("U_empty: L1", false)] {
        let mut layers: Vec<f64> = rows.iter().map(|r| r.z).collect();
        layers.sort_by(|a, b| a.total_cmp(b));
        layers.dedup();
        let groups = layers
            .iter()
            .map(|&z| {
                (
                    format!("z = {z} m"),
                    rows.iter()
                        .filter(|r| r.observed && r.occ == occ && r.z == z)
                        .map(|r| r.quality)
                        .collect(),
                )
            })
            .collect();
        z_panels.push((set.to_string(), groups));
    }
    plot::histogram_grid(&dir.path("z_layers.png"), "Quality per cuboid layer", 2, &z_panels, 30)?;
    let imp_groups: Vec<(String, Vec<(String, f64)>)> = sets
        .iter()
        .map(|s| (format!("U_{}", s.set), s.importance.iter().map(|(n, v)| (n.to_string(), *v)).collect()))
        .collect();
    plot::bars(&dir.path("importance.png"), "Permutation importance (test split, drop of R²)", &imp_groups)?;
    for fit in sets {
        let set = fit.set;
        // The values as spearman_<set>.csv holds them (4 decimals).
        let sp: Vec<Vec<f64>> = fit
            .spearman
            .iter()
            .map(|r| r.iter().map(|v| format!("{v:.4}").parse().unwrap_or(f64::NAN)).collect())
            .collect();
        let q = if set == "occ" { "AHD" } else { "L1" };
        plot::matrix(
            &dir.path(&format!("spearman_{set}.png")),
            &format!("Spearman, U_{set}"),
            &["n_obs", "r_min", "n_Ω", "σ_θ", q],
            &sp,
        )?;
        if let Some(conf) = &fit.confusion {
            // Each true class normalized to 1 so that the diagonal reads as recall per class.
            let norm: Vec<Vec<f64>> = conf
                .iter()
                .map(|r| {
                    let s = r.iter().sum::<usize>() as f64;
                    r.iter().map(|&v| if s > 0.0 { v as f64 / s } else { 0.0 }).collect()
                })
                .collect();
            let labels: Vec<String> = (0..10).map(|k| k.to_string()).collect();
            let labels: Vec<&str> = labels.iter().map(|s| s.as_str()).collect();
            plot::matrix(
                &dir.path(&format!("confusion_{set}.png")),
                &format!("Confusion, U_{set} (rows: true class, row-normalized)"),
                &labels,
                &norm,
            )?;
        }
    }
    Ok(())
}

/// Distil a forest into a lookup table over `bins` quantile bins per feature (edges from the
/// training inputs), and score it on the test split against the forest and against the truth.
fn distill(
    forest: &crate::forest::Forest,
    xtrain: &[Vec<f64>],
    xt: &[Vec<f64>],
    yt: &[f64],
    forest_pred: &[f64],
    bins: usize,
) -> Result<Table> {
    let d = xtrain[0].len();
    let edges: Vec<Vec<f64>> = (0..d)
        .map(|f| {
            let v: Vec<f64> = xtrain.iter().map(|r| r[f]).collect();
            let mut e: Vec<f64> = (0..=bins).map(|k| quantile(&v, k as f64 / bins as f64)).collect();
            e.dedup();
            if e.len() < 2 {
                e.push(e[0] + 1.0);
            }
            e
        })
        .collect();
    let counts: Vec<usize> = edges.iter().map(|e| e.len() - 1).collect();
    let total: usize = counts.iter().product();
    let centres: Vec<Vec<f64>> = (0..total)
        .map(|mut lin| {
            let mut x = vec![0.0; d];
            for f in (0..d).rev() {
                let b = lin % counts[f];
                lin /= counts[f];
                x[f] = 0.5 * (edges[f][b] + edges[f][b + 1]);
            }
            x
        })
        .collect();
    // A cell holds the mean forest prediction over the training samples that fall in it (the
    // forest's average where the data are), else the prediction at its centre.
    let centre_pred = forest.predict(&centres)?;
    let mut t = Table {
        norm_min: forest.lo.clone(),
        norm_max: forest.hi.clone(),
        edges,
        values: vec![0.0; total],
        r2_vs_forest: 0.0,
        r2_test: 0.0,
    };
    let train_pred = forest.predict(xtrain)?;
    let (mut sum, mut cnt) = (vec![0.0f64; total], vec![0usize; total]);
    for (x, p) in xtrain.iter().zip(&train_pred) {
        let c = t.cell(x);
        sum[c] += p;
        cnt[c] += 1;
    }
    t.values =
        (0..total).map(|c| if cnt[c] > 0 { sum[c] / cnt[c] as f64 } else { centre_pred[c] } as f32).collect();
    let tp: Vec<f64> = xt.iter().map(|x| t.predict(x) as f64).collect();
    t.r2_vs_forest = crate::forest::r2(forest_pred, &tp);
    t.r2_test = crate::forest::r2(yt, &tp);
    Ok(t)
}

/// A fitted forest with its test split (inputs, targets, predictions) and R² train / test.
type Fitted = (crate::forest::Forest, Vec<Vec<f64>>, Vec<f64>, Vec<f64>, f64, f64);

/// One row of `tests.csv`.
pub struct Test {
    /// The experiment's place in the plan (as `Row::experiment`).
    pub experiment: usize,
    /// The set tested: U_occ (quality AHD) or U_empty (quality L1).
    pub occ: bool,
    /// The statistic split at its median (a name of `STATISTICS`).
    pub statistic: &'static str,
    /// Observed cuboids in group A, the statistic's better side of the median.
    pub n_a: usize,
    /// Observed cuboids in group B, the other side.
    pub n_b: usize,
    /// Mann–Whitney U of group A as SciPy reports it (NaN when a group is empty).
    pub u: f64,
    /// One-sided asymptotic p of H₁, A's quality smaller (NaN when a group is empty).
    pub p: f64,
}

/// The median-split tests of SPEC §8 over the observed cuboids of one experiment and set:
/// group A = the "better" side of the median (s ≥ s* for n_obs, n_Ω, σ_θ; s < s* for r_min),
/// H₁: A's quality (AHD or L1, lower is better) is stochastically smaller.
pub fn tests(rows: &[&Row], experiment: usize, occ: bool) -> Vec<Test> {
    let set: Vec<&&Row> = rows.iter().filter(|r| r.observed && r.occ == occ).collect();
    STATISTICS
        .iter()
        .enumerate()
        .map(|(si, (name, larger_better))| {
            let vals: Vec<f64> = set.iter().map(|r| r.stats[si]).collect();
            let med = quantile(&vals, 0.5);
            let in_a = |v: f64| if *larger_better { v >= med } else { v < med };
            let a: Vec<f64> = set.iter().filter(|r| in_a(r.stats[si])).map(|r| r.quality).collect();
            let b: Vec<f64> = set.iter().filter(|r| !in_a(r.stats[si])).map(|r| r.quality).collect();
            let (u, p) = mann_whitney_less(&a, &b);
            Test { experiment, occ, statistic: name, n_a: a.len(), n_b: b.len(), u, p }
        })
        .collect()
}

/// What the predictor study found for one set (U_occ or U_empty).
pub struct SetFit {
    /// `occ` or `empty`.
    pub set: &'static str,
    /// Observed cuboids of the set.
    pub observed: usize,
    /// Cuboids the forest used (after `max_samples`).
    pub samples: usize,
    /// R² on the train and the test split; None when the set is too small to fit.
    pub r2: Option<(f64, f64)>,
    /// The distilled lookup table (not with `with_z`).
    pub table: Option<Table>,
    /// Permutation importance per feature on the test split.
    pub importance: Vec<(&'static str, f64)>,
    /// 10-class confusion counts on the test split (rows: true class).
    pub confusion: Option<Vec<Vec<usize>>>,
    /// Spearman correlation of the four statistics and the quality (5 × 5).
    pub spearman: Vec<Vec<f64>>,
}

/// R² of one world type's forest per set (`occ`, `empty`): (train, test) or None, and samples.
type WorldFit = (&'static str, [(Option<(f64, f64)>, usize); 2]);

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

    /// `dataset.csv`, `tests.csv`, `confusion_<set>.csv`, `spearman_<set>.csv`, `r2.json`,
    /// `importance.csv` and `predictor.json`.
    pub fn write_data(&self, dir: &OutDir) -> Result<()> {
        write_atomic(&dir.path("dataset.csv"), |f| {
            writeln!(
                f,
                "experiment,world,noise,i,j,k,z,set,observed,n_obs,r_min,n_omega,sigma_theta,ahd,l1"
            )?;
            for r in &self.rows {
                let (ahd, l1) = if r.occ {
                    (r.quality.to_string(), String::new())
                } else {
                    (String::new(), r.quality.to_string())
                };
                writeln!(
                    f,
                    "{},{},{},{},{},{},{},{},{},{},{},{},{},{ahd},{l1}",
                    r.experiment,
                    r.world,
                    r.noise,
                    r.index[0],
                    r.index[1],
                    r.index[2],
                    r.z,
                    if r.occ { "occ" } else { "empty" },
                    r.observed as u8,
                    r.stats[0],
                    r.stats[1],
                    r.stats[2],
                    r.stats[3]
                )?;
            }
            Ok(())
        })?;
        write_atomic(&dir.path("tests.csv"), |f| {
            writeln!(f, "experiment,set,statistic,n_a,n_b,u,p")?;
            for t in &self.tests {
                writeln!(
                    f,
                    "{},{},{},{},{},{},{}",
                    t.experiment,
                    if t.occ { "occ" } else { "empty" },
                    t.statistic,
                    t.n_a,
                    t.n_b,
                    t.u,
                    t.p
                )?;
            }
            Ok(())
        })?;
        let mut r2s = serde_json::Map::new();
        for s in &self.sets {
            let (train, test) = match s.r2 {
                Some((a, b)) => (serde_json::json!(a), serde_json::json!(b)),
                None => (serde_json::Value::Null, serde_json::Value::Null),
            };
            r2s.insert(
                s.set.into(),
                serde_json::json!({"train": train, "test": test, "samples": s.samples, "observed": s.observed}),
            );
            if let Some(conf) = &s.confusion {
                write_atomic(&dir.path(&format!("confusion_{}.csv", s.set)), |f| {
                    writeln!(
                        f,
                        "true_class,{}",
                        (0..10).map(|k| format!("pred_{k}")).collect::<Vec<_>>().join(",")
                    )?;
                    for (k, row) in conf.iter().enumerate() {
                        writeln!(
                            f,
                            "{k},{}",
                            row.iter().map(|v| v.to_string()).collect::<Vec<_>>().join(",")
                        )?;
                    }
                    Ok(())
                })?;
            }
            write_atomic(&dir.path(&format!("spearman_{}.csv", s.set)), |f| {
                let names =
                    ["n_obs", "r_min", "n_omega", "sigma_theta", if s.set == "occ" { "ahd" } else { "l1" }];
                writeln!(f, "variable,{}", names.join(","))?;
                for (name, row) in names.iter().zip(&s.spearman) {
                    let v: Vec<String> = row.iter().map(|x| format!("{x:.4}")).collect();
                    writeln!(f, "{name},{}", v.join(","))?;
                }
                Ok(())
            })?;
        }
        let mut by_world = serde_json::Map::new();
        for (kind, fits) in &self.by_world {
            let mut entry = serde_json::Map::new();
            for (set, (r2, samples)) in ["occ", "empty"].iter().zip(fits) {
                let v = match r2 {
                    Some((train, test)) => {
                        serde_json::json!({"train": train, "test": test, "samples": samples})
                    }
                    None => serde_json::json!({"train": null, "test": null, "samples": samples}),
                };
                entry.insert(set.to_string(), v);
            }
            by_world.insert(kind.to_string(), serde_json::Value::Object(entry));
        }
        r2s.insert("by_world".into(), serde_json::Value::Object(by_world));
        sylva_env::io::write_json(&dir.path("r2.json"), &serde_json::Value::Object(r2s))?;
        write_atomic(&dir.path("importance.csv"), |f| {
            writeln!(f, "set,feature,importance")?;
            for s in &self.sets {
                for (name, v) in &s.importance {
                    writeln!(f, "{},{name},{v}", s.set)?;
                }
            }
            Ok(())
        })?;
        if let Some(p) = self.predictor() {
            p.save(&dir.path("predictor.json"))?;
        }
        Ok(())
    }

    /// Table 5.3 as markdown: the share of experiments with p < 0.05 per set and statistic,
    /// WAYPOINTS and RANDOM, the thesis's WAYPOINTS share beside.
    fn table_5_3(&self, f: &mut dyn Write, thesis: &Thesis) -> std::io::Result<()> {
        let (waypoint_ids, random_ids) = (self.ids("waypoints"), self.ids("random"));
        let share = |occ: bool, stat: &str, ids: &[usize]| -> (usize, usize) {
            let ts: Vec<&Test> = self
                .tests
                .iter()
                .filter(|t| t.occ == occ && t.statistic == stat && ids.contains(&t.experiment))
                .collect();
            (ts.iter().filter(|t| t.p < 0.05).count(), ts.len())
        };
        writeln!(f, "| set | statistic | WAYPOINTS: p < 0.05 | thesis | RANDOM: p < 0.05 |")?;
        writeln!(f, "|---|---|---|---|---|")?;
        for set in ["occ", "empty"] {
            for (stat, _) in STATISTICS.iter() {
                let (k, n) = share(set == "occ", stat, &waypoint_ids);
                let (kr, nr) = share(set == "occ", stat, &random_ids);
                let frac = |k: usize, n: usize| {
                    if n == 0 { "-".to_string() } else { format!("{:.2} ({k}/{n})", k as f64 / n as f64) }
                };
                let th = thesis.viewpoints.indicates.get(set).and_then(|m| m.get(*stat));
                let th = th.map_or("-".to_string(), |v| format!("{v:.2}"));
                writeln!(f, "| U_{set} | {stat} | {} | {th} | {} |", frac(k, n), frac(kr, nr))?;
            }
        }
        Ok(())
    }

    /// table_5_3.md and report.md, with the thesis's values beside sylva's.
    pub fn report(&self, dir: &OutDir, thesis: &Thesis) -> Result<()> {
        let cfg = &self.cfg;
        write_atomic(&dir.path("table_5_3.md"), |f| {
            writeln!(f, "# Table 5.3: share of experiments where the statistic indicates the quality\n")?;
            writeln!(
                f,
                "One-sided Mann–Whitney U (normal approximation, tie and continuity corrections, as SciPy's `asymptotic`), median split, over the observed cuboids of each experiment; quality = AHD in U_occ, L1 in U_empty.\n"
            )?;
            self.table_5_3(f, thesis)
        })?;
        let fc = &cfg.predictor.forest;
        let feature_names = feature_names(cfg);
        write_atomic(&dir.path("report.md"), |f| {
            writeln!(f, "# Viewpoint statistics study (thesis chapter 5)\n")?;
            writeln!(
                f,
                "{} experiments ({} WAYPOINTS in husky mode along the route {:?} snapped to free space, {} RANDOM with {} teleport goals), {} cuboids in the region of interest, {} observed.\n",
                self.plan.len(),
                self.ids("waypoints").len(),
                cfg.waypoints.route,
                self.ids("random").len(),
                cfg.random.goals,
                self.rows.len(),
                self.rows.iter().filter(|r| r.observed).count()
            )?;
            writeln!(f, "## Table 5.3\n")?;
            self.table_5_3(f, thesis)?;
            writeln!(
                f,
                "\nData: `dataset.csv` (one row per cuboid per experiment), `tests.csv` (one row per experiment, set and statistic).\n"
            )?;
            writeln!(f, "## Predictor (thesis §5.3)\n")?;
            writeln!(
                f,
                "Random forest per set ({} trees, max_features {}, min_samples_leaf {}, unlimited depth), inputs {}, min–max normalization fitted on the {:.0} % training split{}.\n",
                fc.trees,
                fc.max_features,
                fc.min_samples_leaf,
                feature_names.join(", "),
                100.0 * fc.train_share,
                if fc.max_samples > 0 {
                    format!(", at most {} samples per set", fc.max_samples)
                } else {
                    String::new()
                }
            )?;
            writeln!(
                f,
                "| set | samples | R² train | R² test | thesis (train / test) | lookup table: R² vs forest / vs truth |"
            )?;
            writeln!(f, "|---|---|---|---|---|---|")?;
            let th_occ = thesis.viewpoints.predictor_occ_r2;
            for s in &self.sets {
                let th = if s.set == "occ" {
                    format!("{:.2} / {:.2}", th_occ.train, th_occ.test)
                } else {
                    "-".into()
                };
                let t = s
                    .table
                    .as_ref()
                    .map_or("-".into(), |t| format!("{:.3} / {:.3}", t.r2_vs_forest, t.r2_test));
                let v = |x: Option<f64>| x.map_or("-".into(), |x| format!("{x:.3}"));
                writeln!(
                    f,
                    "| U_{} | {} | {} | {} | {th} | {t} |",
                    s.set,
                    s.samples,
                    v(s.r2.map(|r| r.0)),
                    v(s.r2.map(|r| r.1))
                )?;
            }
            writeln!(
                f,
                "\nPer world type: `r2.json`. Permutation importance (test split): `importance.csv`. Spearman: `spearman_<set>.csv`. 10-class confusion: `confusion_<set>.csv`. The distilled predictor: `predictor.json` (`sylva predictor inspect`).\n"
            )?;
            writeln!(
                f,
                "![quality vs statistics](quality_vs_statistics.png)\n\n![z layers](z_layers.png)\n\n![importance](importance.png)\n"
            )?;
            writeln!(
                f,
                "![spearman occ](spearman_occ.png) ![spearman empty](spearman_empty.png)\n\n![confusion occ](confusion_occ.png) ![confusion empty](confusion_empty.png)"
            )
        })
    }
}

/// The experiments of a config: WAYPOINTS (husky) then RANDOM (teleport), each world × noise.
fn plan(cfg: &StudyViewpointsConfig) -> Vec<Plan> {
    let mut plan: Vec<Plan> = Vec::new();
    for w in &cfg.waypoints.worlds {
        for &noise in &cfg.waypoints.noise {
            plan.push(Plan {
                kind: "waypoints",
                world: w.clone(),
                noise,
                route: Route::Waypoints(cfg.waypoints.route.clone()),
                mode: Mode::Husky,
                seed: cfg.waypoints.seed,
            });
        }
    }
    for w in &cfg.random.worlds {
        for &noise in &cfg.random.noise {
            plan.push(Plan {
                kind: "random",
                world: w.clone(),
                noise,
                route: Route::Random(cfg.random.goals),
                mode: Mode::Teleport,
                seed: cfg.random.seed,
            });
        }
    }
    plan
}

/// The predictor's inputs: the four statistics, and z with `with_z`.
fn feature_names(cfg: &StudyViewpointsConfig) -> Vec<&'static str> {
    let mut names: Vec<&'static str> = STATISTICS.iter().map(|s| s.0).collect();
    if cfg.predictor.with_z {
        names.push("z");
    }
    names
}

/// The predictor study (thesis §5.3): per set, a forest on a shuffled train/test split, R²,
/// the distilled table, permutation importance, Spearman and the 10-class confusion; then a
/// forest per world type.
fn predictor_study(cfg: &StudyViewpointsConfig, rows: &[Row]) -> Result<(Vec<SetFit>, Vec<WorldFit>)> {
    let fc = &cfg.predictor.forest;
    let feature_names = feature_names(cfg);
    let features = |r: &Row| -> Vec<f64> {
        let mut v = r.stats.to_vec();
        if cfg.predictor.with_z {
            v.push(r.z);
        }
        v
    };
    let fit = |sel: &mut Vec<&Row>, salt: u64| -> Result<Option<Fitted>> {
        let mut rng = ChaCha8Rng::seed_from_u64(fc.seed ^ salt);
        for i in (1..sel.len()).rev() {
            sel.swap(i, rng.random_range(0..=i));
        }
        if fc.max_samples > 0 {
            sel.truncate(fc.max_samples);
        }
        let n_train = ((sel.len() as f64) * fc.train_share).round() as usize;
        if n_train < 10 || sel.len() - n_train < 5 {
            return Ok(None);
        }
        let x: Vec<Vec<f64>> = sel.iter().map(|r| features(r)).collect();
        let y: Vec<f64> = sel.iter().map(|r| r.quality).collect();
        let forest = crate::forest::Forest::fit(&x[..n_train], &y[..n_train], fc)?;
        let train = crate::forest::r2(&y[..n_train], &forest.predict(&x[..n_train])?);
        let pred = forest.predict(&x[n_train..])?;
        let test = crate::forest::r2(&y[n_train..], &pred);
        Ok(Some((forest, x[n_train..].to_vec(), y[n_train..].to_vec(), pred, train, test)))
    };
    let mut kinds: Vec<&'static str> = rows.iter().map(|r| r.world_type).collect();
    kinds.sort();
    kinds.dedup();
    let mut by_world: Vec<WorldFit> = kinds.iter().map(|&k| (k, [(None, 0), (None, 0)])).collect();
    let mut sets = Vec::new();
    for (si, (set, occ)) in [("occ", true), ("empty", false)].into_iter().enumerate() {
        let mut sel: Vec<&Row> = rows.iter().filter(|r| r.observed && r.occ == occ).collect();
        let observed = sel.len();
        let mut out = SetFit {
            set,
            observed,
            samples: 0,
            r2: None,
            table: None,
            importance: Vec::new(),
            confusion: None,
            spearman: Vec::new(),
        };
        if let Some((forest, xt, yt, pred, train, test)) = fit(&mut sel, occ as u64)? {
            out.r2 = Some((train, test));
            if !cfg.predictor.with_z {
                let n_train = sel.len() - xt.len();
                let xtrain: Vec<Vec<f64>> = sel[..n_train].iter().map(|r| features(r)).collect();
                out.table = Some(distill(&forest, &xtrain, &xt, &yt, &pred, cfg.predictor.bins)?);
            }
            let imp = crate::forest::permutation_importance(&forest, &xt, &yt, fc.permutations, fc.seed)?;
            out.importance = feature_names.iter().copied().zip(imp).collect();
            // 10 equal-width classes over the test targets' range.
            let (lo, hi) = (quantile(&yt, 0.0), quantile(&yt, 1.0));
            let class = |v: f64| if hi > lo { (((v - lo) / (hi - lo) * 10.0) as usize).min(9) } else { 0 };
            let mut conf = vec![vec![0usize; 10]; 10];
            for (t, p) in yt.iter().zip(&pred) {
                conf[class(*t)][class(*p)] += 1;
            }
            out.confusion = Some(conf);
        }
        out.samples = sel.len();
        // Spearman correlation of the statistics and the quality over the set.
        let cols: Vec<Vec<f64>> = (0..5)
            .map(|k| {
                let v: Vec<f64> = sel.iter().map(|r| if k < 4 { r.stats[k] } else { r.quality }).collect();
                crate::stats::ranks(&v).0
            })
            .collect();
        out.spearman =
            (0..5).map(|a| (0..5).map(|b| crate::stats::pearson(&cols[a], &cols[b])).collect()).collect();
        for (kind, fits) in by_world.iter_mut() {
            let mut sub: Vec<&Row> =
                rows.iter().filter(|r| r.observed && r.occ == occ && r.world_type == *kind).collect();
            let r2 = fit(&mut sub, 17 + occ as u64)?.map(|f| (f.4, f.5));
            fits[si] = (r2, sub.len());
        }
        sets.push(out);
    }
    Ok((sets, by_world))
}
