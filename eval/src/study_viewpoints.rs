//! `sylva study viewpoints` (thesis chapter 5, SPEC §7–§8): the experiments (WAYPOINTS driven
//! in husky mode, RANDOM teleports), the per-cuboid dataset of viewpoint statistics and
//! quality, the Mann–Whitney tests of Table 5.3, and the predictor study (random forests, R²,
//! importance, Spearman, confusion) with its distilled predictor file.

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

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct StudyViewpointsConfig {
    /// 3 (OS1-16, 3D map and cuboids) or 2 (planar-360, the world sliced at lidar height,
    /// 10×10-pixel cuboids): the predictor is trained for that dimension.
    #[serde(default = "d_dims")]
    pub dims: usize,
    #[serde(default)]
    pub metrics: QualityConfig,
    pub waypoints: WaypointsConfig,
    pub random: RandomConfig,
    #[serde(default)]
    pub predictor: PredictorStudyConfig,
}

/// The predictor study (thesis §5.3): forest settings and whether z is an input.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct PredictorStudyConfig {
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

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct WaypointsConfig {
    pub worlds: Vec<String>,
    pub noise: Vec<usize>,
    /// The nominal route, the same in every world; each waypoint moves to the nearest free
    /// cell reachable from the start (the thesis drove one list of waypoints by hand).
    pub route: Vec<[f32; 2]>,
    #[serde(default)]
    pub seed: u64,
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RandomConfig {
    pub worlds: Vec<String>,
    pub noise: Vec<usize>,
    pub goals: usize,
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
    pub experiment: usize,
    pub kind: &'static str,
    pub world: String,
    /// The world's asset type (`tree`, `rect`, ...).
    pub world_type: &'static str,
    pub noise: usize,
    pub index: [usize; 3],
    pub z: f64,
    pub occ: bool,
    pub observed: bool,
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
fn figures(dir: &OutDir, rows: &[Row], _r2: &serde_json::Value, importance: &[String]) -> Result<()> {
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
    let imp_groups: Vec<(String, Vec<(String, f64)>)> = ["occ", "empty"]
        .iter()
        .map(|set| {
            let vals = importance
                .iter()
                .filter_map(|l| {
                    let f: Vec<&str> = l.split(',').collect();
                    (f[0] == *set).then(|| (f[1].to_string(), f[2].parse().unwrap_or(0.0)))
                })
                .collect();
            (format!("U_{set}"), vals)
        })
        .collect();
    plot::bars(&dir.path("importance.png"), "Permutation importance (test split, drop of R²)", &imp_groups)?;
    for set in ["occ", "empty"] {
        let read = |name: &str| -> Vec<Vec<f64>> {
            std::fs::read_to_string(dir.path(name))
                .unwrap_or_default()
                .lines()
                .skip(1)
                .map(|l| l.split(',').skip(1).map(|v| v.parse().unwrap_or(f64::NAN)).collect())
                .collect()
        };
        let sp = read(&format!("spearman_{set}.csv"));
        if !sp.is_empty() {
            let q = if set == "occ" { "AHD" } else { "L1" };
            plot::matrix(
                &dir.path(&format!("spearman_{set}.png")),
                &format!("Spearman, U_{set}"),
                &["n_obs", "r_min", "n_Ω", "σ_θ", q],
                &sp,
            )?;
        }
        let conf = read(&format!("confusion_{set}.csv"));
        if !conf.is_empty() {
            // Each true class normalized to 1 so that the diagonal reads as recall per class.
            let norm: Vec<Vec<f64>> = conf
                .iter()
                .map(|r| {
                    let s: f64 = r.iter().sum();
                    r.iter().map(|v| if s > 0.0 { v / s } else { 0.0 }).collect()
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
    pub experiment: usize,
    pub occ: bool,
    pub statistic: &'static str,
    pub n_a: usize,
    pub n_b: usize,
    pub u: f64,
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

/// Run the experiments and write dataset.csv, tests.csv, table_5_3.md and report.md.
pub fn run(
    cfg: &StudyViewpointsConfig,
    cfg_label: &str,
    out: &Path,
    mut progress: impl FnMut(&str, usize, usize) + Send,
) -> Result<std::path::PathBuf> {
    let dir = OutDir::create(out, false)?;
    let q = &cfg.metrics;
    let mut plan: Vec<Plan> = Vec::new();
    for w in &cfg.waypoints.worlds {
        for &noise in &cfg.waypoints.noise {
            let route = Route::Waypoints(cfg.waypoints.route.clone());
            plan.push(Plan {
                kind: "waypoints",
                world: w.clone(),
                noise,
                route,
                mode: Mode::Husky,
                seed: cfg.waypoints.seed,
            });
        }
    }
    for w in &cfg.random.worlds {
        for &noise in &cfg.random.noise {
            let route = Route::Random(cfg.random.goals);
            plan.push(Plan {
                kind: "random",
                world: w.clone(),
                noise,
                route,
                mode: Mode::Teleport,
                seed: cfg.random.seed,
            });
        }
    }
    // Experiments in parallel (each simulation also uses the pool); collected in plan order.
    let done = std::sync::atomic::AtomicUsize::new(0);
    let progress = std::sync::Mutex::new(&mut progress);
    let per: Vec<Result<Vec<Row>>> = plan
        .par_iter()
        .enumerate()
        .map(|(id, p)| {
            let r = experiment(id, &Plan { seed: p.seed + id as u64, ..p.clone() }, q, cfg.dims);
            let k = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            if let Ok(mut f) = progress.lock() {
                (*f)("experiments", k, plan.len());
            }
            r
        })
        .collect();
    let progress = progress.into_inner().unwrap();
    let mut rows = Vec::new();
    for r in per {
        rows.extend(r?);
    }
    write_atomic(&dir.path("dataset.csv"), |f| {
        writeln!(f, "experiment,world,noise,i,j,k,z,set,observed,n_obs,r_min,n_omega,sigma_theta,ahd,l1")?;
        for r in &rows {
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
    let mut all_tests = Vec::new();
    for id in 0..plan.len() {
        let exp: Vec<&Row> = rows.iter().filter(|r| r.experiment == id).collect();
        for occ in [true, false] {
            all_tests.extend(tests(&exp, id, occ));
        }
    }
    write_atomic(&dir.path("tests.csv"), |f| {
        writeln!(f, "experiment,set,statistic,n_a,n_b,u,p")?;
        for t in &all_tests {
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
    // Table 5.3: share of WAYPOINTS experiments with p < 0.05.
    let thesis = [("occ", [0.83, 0.62, 0.67, 0.81]), ("empty", [1.0, 1.0, 1.0, 1.0])];
    let waypoint_ids: Vec<usize> =
        plan.iter().enumerate().filter(|(_, p)| p.kind == "waypoints").map(|(i, _)| i).collect();
    let share = |occ: bool, stat: &str, ids: &[usize]| -> (usize, usize) {
        let ts: Vec<&Test> = all_tests
            .iter()
            .filter(|t| t.occ == occ && t.statistic == stat && ids.contains(&t.experiment))
            .collect();
        (ts.iter().filter(|t| t.p < 0.05).count(), ts.len())
    };
    let random_ids: Vec<usize> =
        plan.iter().enumerate().filter(|(_, p)| p.kind == "random").map(|(i, _)| i).collect();
    let table = |f: &mut dyn Write| -> std::io::Result<()> {
        writeln!(f, "| set | statistic | WAYPOINTS: p < 0.05 | thesis | RANDOM: p < 0.05 |")?;
        writeln!(f, "|---|---|---|---|---|")?;
        for (set, th) in &thesis {
            for (si, (stat, _)) in STATISTICS.iter().enumerate() {
                let (k, n) = share(*set == "occ", stat, &waypoint_ids);
                let (kr, nr) = share(*set == "occ", stat, &random_ids);
                let frac = |k: usize, n: usize| {
                    if n == 0 { "-".to_string() } else { format!("{:.2} ({k}/{n})", k as f64 / n as f64) }
                };
                writeln!(f, "| U_{set} | {stat} | {} | {:.2} | {} |", frac(k, n), th[si], frac(kr, nr))?;
            }
        }
        Ok(())
    };
    write_atomic(&dir.path("table_5_3.md"), |f| {
        writeln!(f, "# Table 5.3: share of experiments where the statistic indicates the quality\n")?;
        writeln!(
            f,
            "One-sided Mann–Whitney U (normal approximation, tie and continuity corrections, as SciPy's `asymptotic`), median split, over the observed cuboids of each experiment; quality = AHD in U_occ, L1 in U_empty.\n"
        )?;
        table(f)
    })?;
    // The predictor study: a forest per set, R² on train and test, per world type too,
    // permutation importance on the test split, Spearman matrices, 10-class confusion.
    progress("predictor", 0, 1);
    let fc = &cfg.predictor.forest;
    let mut feature_names: Vec<&str> = STATISTICS.iter().map(|s| s.0).collect();
    if cfg.predictor.with_z {
        feature_names.push("z");
    }
    let features = |r: &Row| -> Vec<f64> {
        let mut v = r.stats.to_vec();
        if cfg.predictor.with_z {
            v.push(r.z);
        }
        v
    };
    let mut r2s = serde_json::Map::new();
    let mut tables: Vec<(&str, Table, usize, f64)> = Vec::new();
    let mut importance_rows = Vec::new();
    let mut by_world = serde_json::Map::new();
    for (set, occ) in [("occ", true), ("empty", false)] {
        let mut sel: Vec<&Row> = rows.iter().filter(|r| r.observed && r.occ == occ).collect();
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
        let total = sel.len();
        match fit(&mut sel, occ as u64)? {
            Some((forest, xt, yt, pred, train, test)) => {
                r2s.insert(set.into(), serde_json::json!({"train": train, "test": test, "samples": sel.len(), "observed": total}));
                if !cfg.predictor.with_z {
                    let n_train = sel.len() - xt.len();
                    let xtrain: Vec<Vec<f64>> = sel[..n_train].iter().map(|r| features(r)).collect();
                    tables.push((
                        set,
                        distill(&forest, &xtrain, &xt, &yt, &pred, cfg.predictor.bins)?,
                        total,
                        test,
                    ));
                }
                let imp = crate::forest::permutation_importance(&forest, &xt, &yt, fc.permutations, fc.seed)?;
                for (name, v) in feature_names.iter().zip(&imp) {
                    importance_rows.push(format!("{set},{name},{v}"));
                }
                // 10 equal-width classes over the test targets' range.
                let (lo, hi) = (quantile(&yt, 0.0), quantile(&yt, 1.0));
                let class =
                    |v: f64| if hi > lo { (((v - lo) / (hi - lo) * 10.0) as usize).min(9) } else { 0 };
                let mut conf = vec![vec![0usize; 10]; 10];
                for (t, p) in yt.iter().zip(&pred) {
                    conf[class(*t)][class(*p)] += 1;
                }
                write_atomic(&dir.path(&format!("confusion_{set}.csv")), |f| {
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
            None => {
                r2s.insert(
                    set.into(),
                    serde_json::json!({"train": null, "test": null, "samples": sel.len(), "observed": total}),
                );
            }
        }
        // Spearman correlation of the statistics and the quality over the set.
        let cols: Vec<Vec<f64>> = (0..5)
            .map(|k| {
                let v: Vec<f64> = sel.iter().map(|r| if k < 4 { r.stats[k] } else { r.quality }).collect();
                crate::stats::ranks(&v).0
            })
            .collect();
        write_atomic(&dir.path(&format!("spearman_{set}.csv")), |f| {
            let names = ["n_obs", "r_min", "n_omega", "sigma_theta", if occ { "ahd" } else { "l1" }];
            writeln!(f, "variable,{}", names.join(","))?;
            for (a, name) in names.iter().enumerate() {
                let v: Vec<String> =
                    (0..5).map(|b| format!("{:.4}", crate::stats::pearson(&cols[a], &cols[b]))).collect();
                writeln!(f, "{name},{}", v.join(","))?;
            }
            Ok(())
        })?;
        // Per world type.
        let mut kinds: Vec<&str> = rows.iter().map(|r| r.world_type).collect();
        kinds.sort();
        kinds.dedup();
        for kind in kinds {
            let mut sub: Vec<&Row> =
                rows.iter().filter(|r| r.observed && r.occ == occ && r.world_type == kind).collect();
            let entry = by_world.entry(kind).or_insert_with(|| serde_json::json!({}));
            entry[set] = match fit(&mut sub, 17 + occ as u64)? {
                Some((_, _, _, _, train, test)) => {
                    serde_json::json!({"train": train, "test": test, "samples": sub.len()})
                }
                None => serde_json::json!({"train": null, "test": null, "samples": sub.len()}),
            };
        }
    }
    r2s.insert("by_world".into(), serde_json::Value::Object(by_world));
    let r2s = serde_json::Value::Object(r2s);
    sylva_env::export::write_json(&dir.path("r2.json"), &r2s)?;
    write_atomic(&dir.path("importance.csv"), |f| {
        writeln!(f, "set,feature,importance")?;
        for l in &importance_rows {
            writeln!(f, "{l}")?;
        }
        Ok(())
    })?;
    progress("predictor", 1, 1);
    figures(&dir, &rows, &r2s, &importance_rows)?;
    if let [(_, occ, n_occ, f_occ), (_, empty, n_empty, f_empty)] = &tables[..] {
        let p = Predictor {
            format: sylva_env::predictor::FORMAT.into(),
            version: sylva_env::predictor::VERSION,
            dims: cfg.dims,
            features: sylva_env::predictor::FEATURES.iter().map(|s| s.to_string()).collect(),
            cuboid: MapConfig::default().cuboid,
            res: MapConfig::default().res,
            occ: occ.clone(),
            empty: empty.clone(),
            provenance: Provenance {
                created_by: format!("sylva {} study viewpoints", env!("CARGO_PKG_VERSION")),
                study_config: cfg_label.to_string(),
                experiments: plan.len(),
                samples_occ: *n_occ,
                samples_empty: *n_empty,
                forest_r2_test_occ: *f_occ,
                forest_r2_test_empty: *f_empty,
            },
            prepared: Default::default(),
        };
        p.save(&dir.path("predictor.json"))?;
    }

    write_atomic(&dir.path("report.md"), |f| {
        writeln!(f, "# Viewpoint statistics study (thesis chapter 5)\n")?;
        writeln!(
            f,
            "{} experiments ({} WAYPOINTS in husky mode along the route {:?} snapped to free space, {} RANDOM with {} teleport goals), {} cuboids in the region of interest, {} observed.\n",
            plan.len(),
            waypoint_ids.len(),
            cfg.waypoints.route,
            random_ids.len(),
            cfg.random.goals,
            rows.len(),
            rows.iter().filter(|r| r.observed).count()
        )?;
        writeln!(f, "## Table 5.3\n")?;
        table(f)?;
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
        for (set, th) in [("occ", "0.92 / 0.42"), ("empty", "-")] {
            let r = &r2s[set];
            let t = tables
                .iter()
                .find(|t| t.0 == set)
                .map(|t| format!("{:.3} / {:.3}", t.1.r2_vs_forest, t.1.r2_test))
                .unwrap_or("-".into());
            let v = |k: &str| r[k].as_f64().map(|x| format!("{x:.3}")).unwrap_or("-".into());
            writeln!(f, "| U_{set} | {} | {} | {} | {th} | {t} |", r["samples"], v("train"), v("test"))?;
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
    })?;
    dir.commit()
}
