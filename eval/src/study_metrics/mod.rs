//! `sylva study metrics`: the chapter-4 methodology (thesis §4.2.2–§4.3, SPEC §6). Controlled
//! degradation of ground-truth cuboids with the six models, precision–recall of every metric
//! at n̂ = 20 %, the sensitivity table computed from the curves, the experimental comparison on
//! simulated reconstructions, the timing table, and a report.

mod report;

use crate::plot::{self, Band, PALETTE};
use crate::reference::Thesis;
use crate::stats::{pearson, quantile};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::Path;
use sylva_env::config::{self, Validate};
use sylva_env::error::{Error, Result, check_range};
use sylva_env::grid::{Grid, MapConfig};
use sylva_env::io::{OutDir, write_atomic};
use sylva_env::quality::{self, CuboidShape, QualityConfig, Set, degrade::Degradation, degrade::Model};
use sylva_env::robot::{Mode, RobotConfig};
use sylva_env::roi::Roi;
use sylva_env::sensor::LidarConfig;
use sylva_env::sim::{Route, Sim, SimConfig};
use sylva_env::world::{World, WorldConfig};

/// The metrics the degradation study evaluates (thesis Table 4.1) and whether higher is better.
pub const METRICS: [(&str, bool); 6] =
    [("cov", true), ("acc", true), ("ahd", false), ("kap", true), ("dkl", false), ("wd_occ", false)];

/// configs/study-metrics.toml: the settings of `sylva study metrics` (thesis chapter 4, SPEC §6).
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct StudyMetricsConfig {
    /// `[metrics]`: the metric constants (p̂, d_r, DKL margin, observed test, Sinkhorn; SPEC §5).
    #[serde(default)]
    pub metrics: QualityConfig,
    /// `[degradation]`: the controlled degradation and its precision–recall (Fig 4.2, Fig 4.3).
    pub degradation: DegradationConfig,
    /// `[experimental]`: the comparison on simulated RANDOM reconstructions (Fig 4.4, Fig 4.5).
    pub experimental: ExperimentalConfig,
    /// `[timing]`: the timing table (Table 4.7).
    #[serde(default)]
    pub timing: TimingConfig,
}

/// The controlled degradation of ground-truth U_occ cuboids with the six models (SPEC §6).
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct DegradationConfig {
    /// World presets to sample U_occ cuboids from (one world type each).
    pub worlds: Vec<String>,
    /// U_occ cuboids sampled from each world's region of interest (fewer if it holds fewer).
    pub cuboids_per_world: usize,
    /// A sampled cuboid holds at least this many ground-truth voxels.
    #[serde(default = "d_min_gt")]
    pub min_gt_voxels: usize,
    /// Iterations between two metric records (1 = every iteration, as the thesis).
    pub record_every: usize,
    /// "Good" reconstructions: degradation level ≤ this share of the voxels (n̂).
    #[serde(default = "d_good")]
    pub good_level: f64,
    /// Thresholds θ̂ per metric for precision–recall.
    #[serde(default = "d_thresholds")]
    pub thresholds: usize,
    /// Seeds the cuboid sampling (one stream per world) and the degradation orders.
    #[serde(default)]
    pub seed: u64,
    /// Voxel size of the ground truth and of the experimental maps, metres (default: the map's, 0.1).
    #[serde(default = "d_res")]
    pub res: f32,
    /// Voxels per cuboid side, also for the experimental comparison (default: the map's, 10).
    #[serde(default = "d_cuboid")]
    pub cuboid: usize,
}

/// The experimental comparison: RANDOM teleport reconstructions and the metrics of their observed
/// U_occ cuboids (Fig 4.4, Fig 4.5).
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentalConfig {
    /// World presets for the RANDOM reconstructions (`simulate --route random:goals`).
    pub worlds: Vec<String>,
    /// Localization-noise levels (0, 1, 2; Table 3.2): one reconstruction per world and level.
    pub noise: Vec<usize>,
    /// Random teleport goals per reconstruction, one scan each.
    pub goals: usize,
    /// Simulation seed: the k-th (world, noise) reconstruction uses `seed + k`.
    #[serde(default)]
    pub seed: u64,
}

/// The timing table (Table 4.7).
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct TimingConfig {
    /// Observed U_occ cuboids of a simulated tree-world map that each metric is timed on (default 300).
    pub cuboids: usize,
}

impl Default for TimingConfig {
    fn default() -> Self {
        TimingConfig { cuboids: 300 }
    }
}

fn d_min_gt() -> usize {
    10
}
fn d_good() -> f64 {
    0.2
}
fn d_thresholds() -> usize {
    10
}
fn d_res() -> f32 {
    MapConfig::default().res
}
fn d_cuboid() -> usize {
    MapConfig::default().cuboid
}

impl Validate for StudyMetricsConfig {
    fn validate(&self, f: &str) -> Result<()> {
        self.metrics.validate(f)?;
        let d = &self.degradation;
        if d.worlds.is_empty() {
            return Err(Error::input(format!("{f}: `degradation.worlds` is empty (give world presets)")));
        }
        check_range(f, "degradation.cuboids_per_world", d.cuboids_per_world, 1, 100_000)?;
        check_range(f, "degradation.record_every", d.record_every, 1, 1_000_000)?;
        check_range(f, "degradation.good_level", d.good_level, 0.0, 1.0)?;
        check_range(f, "degradation.thresholds", d.thresholds, 1, 1000)?;
        check_range(f, "degradation.res", d.res, 0.01, 2.0)?;
        check_range(f, "degradation.cuboid", d.cuboid, 2, 64)?;
        check_range(f, "degradation.min_gt_voxels", d.min_gt_voxels, 1, d.cuboid.pow(3))?;
        let e = &self.experimental;
        check_range(f, "experimental.goals", e.goals, 1, 100_000)?;
        for &n in &e.noise {
            check_range(f, "experimental.noise[]", n, 0, 2)?;
        }
        check_range(f, "timing.cuboids", self.timing.cuboids, 1, 1_000_000)?;
        // Every world must be a loadable preset or file.
        for w in d.worlds.iter().chain(&e.worlds) {
            config::load::<WorldConfig>("worlds", w).map_err(|e| Error::input(format!("{f}: {e}")))?;
        }
        Ok(())
    }
}

/// One observed U_occ cuboid of the experimental comparison: world type, noise, index, n_rec,
/// metrics.
type ExpRow = (String, usize, Vec<usize>, usize, [f64; 6]);

/// One record of a degradation curve.
struct Record {
    world: usize,
    cuboid: usize,
    model: Model,
    iteration: usize,
    level: f64,
    values: [f64; 6],
}

fn metric_values(rec: &[f32], gt: &[f32], c: CuboidShape, cfg: &QualityConfig) -> [f64; 6] {
    [
        quality::cov(rec, gt, c, cfg),
        quality::acc(rec, gt, c, cfg),
        quality::ahd(rec, gt, c, cfg),
        quality::kap(rec, gt, cfg),
        quality::dkl(rec, gt, cfg),
        quality::wd_occ(rec, gt, c, cfg),
    ]
}

/// Sample `k` U_occ cuboids (ground truth, C order) from the region of interest of `world`.
fn sample_cuboids(world: &World, d: &DegradationConfig, k: usize, rng: &mut ChaCha8Rng) -> Vec<Vec<f32>> {
    let n = d.cuboid;
    let size = d.res * n as f32;
    let spec = world.grid3(d.res, 3.0, size);
    let gt = world.ground_truth(&spec);
    let gtf = Grid { spec, data: gt.data.iter().map(|&v| v as f32).collect() };
    let counts = spec.shape.map(|s| s / n);
    let roi = Roi::of_counts(counts);
    let mut candidates = Vec::new();
    for i in 0..counts[0] {
        for j in 0..counts[1] {
            for kz in (0..counts[2]).filter(|&kz| roi.contains(&[i, j, kz])) {
                let c = quality::extract(&gtf, [i, j, kz], n);
                if c.iter().filter(|&&v| v > 0.5).count() >= d.min_gt_voxels {
                    candidates.push(c);
                }
            }
        }
    }
    use rand::RngExt;
    for i in (1..candidates.len()).rev() {
        candidates.swap(i, rng.random_range(0..=i));
    }
    candidates.truncate(k);
    candidates
}

/// Precision–recall counts of one metric at one threshold θ̂, over one group of cuboids.
pub struct PrPoint {
    /// `all`, or a world type.
    pub world: String,
    /// The metric's name (`METRICS`).
    pub metric: &'static str,
    /// θ̂.
    pub threshold: f64,
    /// Good and predicted good.
    pub tp: usize,
    /// Not good, predicted good.
    pub fp: usize,
    /// Good, predicted not good.
    pub fnn: usize,
    /// Not good, predicted not good.
    pub tn: usize,
}

/// Everything the metric study computes, before it is written (CSV, plots, report).
pub struct MetricStudy {
    cfg: StudyMetricsConfig,
    /// World type of each world of `degradation.worlds`.
    worlds: Vec<String>,
    /// World types in first-seen order, with the index of their first world.
    types: Vec<(usize, String)>,
    /// Sampled U_occ cuboids.
    cuboids: usize,
    records: Vec<Record>,
    prs: Vec<PrPoint>,
    /// Per metric and model: the verdict (`-`, `?`, `x`) and the relative spread behind it.
    sensitivity: Vec<Vec<(char, f64)>>,
    exp_rows: Vec<ExpRow>,
    correlation: Vec<Vec<f64>>,
    timing: quality::timing::MetricsBench,
}

/// Run the whole study into `out`; `progress(stage, done, total)`.
pub fn run(
    cfg: &StudyMetricsConfig,
    out: &Path,
    progress: impl FnMut(&str, usize, usize) + Send,
) -> Result<std::path::PathBuf> {
    let dir = OutDir::create(out, false)?;
    let thesis = Thesis::load()?;
    let study = MetricStudy::compute(cfg, progress)?;
    study.write_csv(&dir)?;
    study.plot(&dir)?;
    study.report(&dir, &thesis)?;
    dir.commit()
}

impl MetricStudy {
    /// Every stage of the study: degradation curves (Fig 4.2), precision–recall (Fig 4.3),
    /// sensitivity (Table 4.5), the experimental comparison (Fig 4.4, 4.5) and timing (Table 4.7).
    pub fn compute(
        cfg: &StudyMetricsConfig,
        mut progress: impl FnMut(&str, usize, usize) + Send,
    ) -> Result<Self> {
        let d = &cfg.degradation;
        let (worlds, cuboids, records) = degrade(cfg, &mut progress)?;
        let mut types: Vec<(usize, String)> = worlds.iter().cloned().enumerate().collect();
        types.dedup_by(|a, b| a.1 == b.1);
        let prs = precision_recall(&records, &worlds, &groups(&types), d);
        let sensitivity = sensitivity(&records);
        let exp_rows = experimental(cfg, &mut progress)?;
        let correlation = correlation(&exp_rows);
        progress("timing", 0, 1);
        let timing = quality::bench_metrics(cfg.timing.cuboids)?;
        Ok(MetricStudy {
            cfg: cfg.clone(),
            worlds,
            types,
            cuboids,
            records,
            prs,
            sensitivity,
            exp_rows,
            correlation,
            timing,
        })
    }

    /// curves.csv, pr.csv, experimental.csv, correlation.csv.
    pub fn write_csv(&self, dir: &OutDir) -> Result<()> {
        write_atomic(&dir.path("curves.csv"), |w| {
            writeln!(w, "world,cuboid,model,iteration,level,{}", METRICS.map(|m| m.0).join(","))?;
            for r in &self.records {
                let v: Vec<String> = r.values.iter().map(|x| x.to_string()).collect();
                writeln!(
                    w,
                    "{},{},{},{},{},{}",
                    self.worlds[r.world],
                    r.cuboid,
                    r.model.name(),
                    r.iteration,
                    r.level,
                    v.join(",")
                )?;
            }
            Ok(())
        })?;
        write_atomic(&dir.path("pr.csv"), |w| {
            writeln!(w, "world,metric,threshold,tp,fp,fn,tn,precision,recall")?;
            for p in &self.prs {
                writeln!(
                    w,
                    "{},{},{},{},{},{},{},{},{}",
                    p.world,
                    p.metric,
                    p.threshold,
                    p.tp,
                    p.fp,
                    p.fnn,
                    p.tn,
                    ratio(p.tp, p.fp),
                    ratio(p.tp, p.fnn)
                )?;
            }
            Ok(())
        })?;
        write_atomic(&dir.path("experimental.csv"), |w| {
            writeln!(w, "world,noise,i,j,k,n_rec,{}", METRICS.map(|m| m.0).join(","))?;
            for (wn, z, idx, nr, v) in &self.exp_rows {
                let v: Vec<String> = v.iter().map(|x| x.to_string()).collect();
                writeln!(w, "{wn},{z},{},{},{},{nr},{}", idx[0], idx[1], idx[2], v.join(","))?;
            }
            Ok(())
        })?;
        let labels = METRICS.map(|m| m.0);
        write_atomic(&dir.path("correlation.csv"), |w| {
            writeln!(w, "metric,{}", labels.join(","))?;
            for (a, row) in self.correlation.iter().enumerate() {
                let v: Vec<String> = row.iter().map(|x| format!("{x:.4}")).collect();
                writeln!(w, "{},{}", labels[a], v.join(","))?;
            }
            Ok(())
        })
    }

    /// World types of the experimental comparison, in first-seen order.
    fn exp_types(&self) -> Vec<String> {
        let mut t: Vec<String> = self.exp_rows.iter().map(|r| r.0.clone()).collect();
        t.dedup();
        t
    }
}

/// Precision–recall at n̂ (Table 4.2): good = level ≤ n̂; predicted good = θ > θ̂ for a
/// score, θ ≤ θ̂ for a distance; θ̂ spread evenly over each metric's observed range.
fn precision_recall(
    records: &[Record],
    worlds: &[String],
    groups: &[(String, Option<usize>)],
    d: &DegradationConfig,
) -> Vec<PrPoint> {
    let mut prs = Vec::new();
    for (mi, (mname, score)) in METRICS.iter().enumerate() {
        let vals: Vec<f64> = records.iter().map(|r| r.values[mi]).filter(|v| v.is_finite()).collect();
        let (lo, hi) = (quantile(&vals, 0.0), quantile(&vals, 1.0));
        for t in 0..d.thresholds {
            let th = lo + (t as f64 + 0.5) / d.thresholds as f64 * (hi - lo);
            for (gname, gw) in groups {
                let (mut tp, mut fp, mut fnn, mut tn) = (0, 0, 0, 0);
                for r in records.iter().filter(|r| gw.is_none_or(|w| worlds[r.world] == worlds[w])) {
                    let good = r.level <= d.good_level;
                    let v = r.values[mi];
                    let pred = if *score { v > th } else { v <= th };
                    match (good, pred) {
                        (true, true) => tp += 1,
                        (false, true) => fp += 1,
                        (true, false) => fnn += 1,
                        (false, false) => tn += 1,
                    }
                }
                prs.push(PrPoint { world: gname.clone(), metric: mname, threshold: th, tp, fp, fnn, tn });
            }
        }
    }
    prs
}

/// Sensitivity (Table 4.5), by a stated rule on the pooled median curves: the spread of the
/// median over the metric's 1–99 % range, below 0.05 `-`, below 0.25 `?`, else `x`.
fn sensitivity(records: &[Record]) -> Vec<Vec<(char, f64)>> {
    (0..METRICS.len())
        .map(|mi| {
            let vals: Vec<f64> = records.iter().map(|r| r.values[mi]).filter(|v| v.is_finite()).collect();
            let scale = (quantile(&vals, 0.99) - quantile(&vals, 0.01)).max(1e-12);
            Model::ALL
                .iter()
                .map(|model| {
                    let (_, mid, _, _) = band(records, None, mi, *model);
                    let rel = (quantile(&mid, 1.0) - quantile(&mid, 0.0)) / scale;
                    (
                        if rel < 0.05 {
                            '-'
                        } else if rel < 0.25 {
                            '?'
                        } else {
                            'x'
                        },
                        rel,
                    )
                })
                .collect()
        })
        .collect()
}

/// Median and 10–90 % band per iteration over the cuboids of `world` (None: all) for one metric
/// and model: (iterations, median, 10 %, 90 %).
fn band(
    records: &[Record],
    world: Option<usize>,
    metric: usize,
    model: Model,
) -> (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>) {
    let mut by_it: std::collections::BTreeMap<usize, Vec<f64>> = Default::default();
    for r in records.iter().filter(|r| r.model == model && world.is_none_or(|w| r.world == w)) {
        by_it.entry(r.iteration).or_default().push(r.values[metric]);
    }
    let x = by_it.keys().map(|&i| i as f64).collect();
    let mid = by_it.values().map(|v| quantile(v, 0.5)).collect();
    let lo = by_it.values().map(|v| quantile(v, 0.1)).collect();
    let hi = by_it.values().map(|v| quantile(v, 0.9)).collect();
    (x, mid, lo, hi)
}

/// `all` and each world type, with the world index a type is matched by.
fn groups(types: &[(usize, String)]) -> Vec<(String, Option<usize>)> {
    std::iter::once(("all".to_string(), None))
        .chain(types.iter().map(|(i, n)| (n.clone(), Some(*i))))
        .collect()
}

/// `a / (a + b)`, NaN when both are 0 (precision, recall).
fn ratio(a: usize, b: usize) -> f64 {
    if a + b == 0 { f64::NAN } else { a as f64 / (a + b) as f64 }
}

/// Controlled degradation (Fig 4.2): sample U_occ cuboids per world, degrade each with every
/// model and record the metrics. Returns the world types, the cuboid count and the records.
fn degrade(
    cfg: &StudyMetricsConfig,
    progress: &mut (impl FnMut(&str, usize, usize) + Send),
) -> Result<(Vec<String>, usize, Vec<Record>)> {
    let q = &cfg.metrics;
    let d = &cfg.degradation;
    let n = d.cuboid;
    let shape = vec![n; 3];
    let c = CuboidShape { shape: &shape, res: sylva_env::grid::decimal_f64(d.res) };
    let mut worlds = Vec::new();
    let mut cuboids: Vec<(usize, Vec<f32>)> = Vec::new();
    for (wi, name) in d.worlds.iter().enumerate() {
        let (wc, _) = config::load::<WorldConfig>("worlds", name)?;
        let w = std::sync::Arc::new(World::build(&wc, None)?);
        let mut rng = ChaCha8Rng::seed_from_u64(d.seed);
        rng.set_stream(wi as u64);
        for cub in sample_cuboids(&w, d, d.cuboids_per_world, &mut rng) {
            cuboids.push((wi, cub));
        }
        worlds.push(w.config.asset.name().to_string());
    }
    let tasks: Vec<(usize, Model)> = (0..cuboids.len()).flat_map(|ci| Model::ALL.map(|m| (ci, m))).collect();
    let done = std::sync::atomic::AtomicUsize::new(0);
    let total = tasks.len();
    let progress = std::sync::Mutex::new(progress);
    let records: Vec<Record> = tasks
        .par_iter()
        .flat_map_iter(|&(ci, model)| {
            let (wi, gt) = &cuboids[ci];
            let mut rng = ChaCha8Rng::seed_from_u64(d.seed ^ sylva_env::seeds::DEGRADATION);
            rng.set_stream((ci * 8 + model as usize) as u64);
            let mut deg = Degradation::new(gt, &shape, model, &mut rng);
            let len = deg.len();
            let mut recs = Vec::new();
            loop {
                if deg.step.is_multiple_of(d.record_every) || deg.step == len {
                    recs.push(Record {
                        world: *wi,
                        cuboid: ci,
                        model,
                        iteration: deg.step,
                        level: deg.step as f64 / len as f64,
                        values: metric_values(&deg.values, gt, c, q),
                    });
                }
                if !deg.next(&mut rng) {
                    break;
                }
            }
            let k = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            if let Ok(mut p) = progress.lock() {
                (*p)("degrade", k, total);
            }
            recs
        })
        .collect();
    Ok((worlds, cuboids.len(), records))
}

/// The experimental comparison (Fig 4.4, 4.5): RANDOM teleport reconstructions of every world
/// at every noise level, and the metrics of their observed U_occ cuboids.
fn experimental(
    cfg: &StudyMetricsConfig,
    progress: &mut impl FnMut(&str, usize, usize),
) -> Result<Vec<ExpRow>> {
    let q = &cfg.metrics;
    let d = &cfg.degradation;
    let n = d.cuboid;
    let e = &cfg.experimental;
    let mut exp_rows: Vec<ExpRow> = Vec::new();
    let runs: Vec<(String, usize)> =
        e.worlds.iter().flat_map(|w| e.noise.iter().map(move |&z| (w.clone(), z))).collect();
    for (k, (wname, noise)) in runs.iter().enumerate() {
        progress("simulate", k, runs.len());
        let (wc, _) = config::load::<WorldConfig>("worlds", wname)?;
        let w = std::sync::Arc::new(World::build(&wc, None)?);
        let map = MapConfig { res: d.res, cuboid: n, height: 3.0, ..MapConfig::default() };
        let sc = SimConfig {
            lidar: config::load::<LidarConfig>("lidars", "os1-16")?.0,
            map,
            robot: RobotConfig::default(),
            noise: *noise,
            mode: Mode::Teleport,
            seed: e.seed + k as u64,
            keep_scans: false,
        };
        let mut sim = Sim::<3>::new(&w, sc)?;
        sim.run(&Route::Random(e.goals), |_, _| {})?;
        let rec = sim.map.to_grid();
        let gt = w.ground_truth(&sim.map.spec);
        let gtf = Grid { spec: gt.spec, data: gt.data.iter().map(|&v| v as f32).collect() };
        let counts = rec.spec.shape.map(|s| s / n);
        let cubs = quality::evaluate(&rec, &gtf, n, q, Roi::of_counts(counts).filter());
        for cq in cubs.iter().filter(|c| c.observed && c.set == Set::Occ) {
            let idx = [cq.index[0], cq.index[1], cq.index[2]];
            let r = quality::extract(&rec, idx, n);
            let n_rec = r.iter().filter(|&&p| p > q.threshold).count();
            let m = &cq.metrics;
            let v = [m.cov, m.acc, m.ahd, m.kap, m.dkl, m.wd_occ].map(|x| x.unwrap_or(f64::NAN));
            exp_rows.push((w.config.asset.name().to_string(), *noise, cq.index.clone(), n_rec, v));
        }
    }
    progress("simulate", runs.len(), runs.len());
    Ok(exp_rows)
}

/// Pearson correlation matrix of the metrics over the observed U_occ cuboids with n_rec > 0.
fn correlation(exp_rows: &[ExpRow]) -> Vec<Vec<f64>> {
    let with_rec: Vec<&ExpRow> = exp_rows.iter().filter(|r| r.3 > 0).collect();
    (0..6)
        .map(|a| {
            (0..6)
                .map(|b| {
                    let xa: Vec<f64> = with_rec.iter().map(|r| r.4[a]).collect();
                    let xb: Vec<f64> = with_rec.iter().map(|r| r.4[b]).collect();
                    if xa.len() > 2 { pearson(&xa, &xb) } else { f64::NAN }
                })
                .collect()
        })
        .collect()
}
