//! `sylva study viewpoints` (thesis chapter 5, SPEC §7–§8), first part: the experiments
//! (WAYPOINTS driven in husky mode, RANDOM teleports), the per-cuboid dataset of viewpoint
//! statistics and quality, and the Mann–Whitney tests of Table 5.3. The predictor study
//! (random forests, importance, Spearman, confusion) is issue #4's next step.

use crate::stats::{mann_whitney_less, quantile};
use rayon::prelude::*;
use serde::Deserialize;
use std::io::Write;
use std::path::Path;
use sylva_env::config::{self, Validate};
use sylva_env::error::{Error, Result, check_range};
use sylva_env::grid::{Grid, MapConfig, decimal_f64};
use sylva_env::io::{OutDir, write_atomic};
use sylva_env::quality::{self, CuboidShape, QualityConfig};
use sylva_env::robot::{Mode, RobotConfig};
use sylva_env::sensor::LidarConfig;
use sylva_env::sim::{Route, Sim, SimConfig, free_space, reachable_cells};
use sylva_env::world::{World, WorldConfig};

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StudyViewpointsConfig {
    #[serde(default)]
    pub metrics: QualityConfig,
    pub waypoints: WaypointsConfig,
    pub random: RandomConfig,
}

#[derive(Clone, Debug, Deserialize)]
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

#[derive(Clone, Debug, Deserialize)]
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

/// Run one experiment and return its cuboids (region of interest: 1 cuboid from the walls,
/// the layers below 3 m).
fn experiment(id: usize, plan: &Plan, q: &QualityConfig) -> Result<Vec<Row>> {
    let Plan { kind, world: name, noise, route, mode, seed } = plan.clone();
    let (wc, _) = config::load::<WorldConfig>("worlds", &name)?;
    let w = World::build(&wc, None)?;
    let map = MapConfig { height: 3.0, ..MapConfig::default() };
    let robot = RobotConfig::default();
    let route = match route {
        Route::Waypoints(p) => Route::Waypoints(snap(&w, &map, &robot, &p)?),
        r => r,
    };
    let sc = SimConfig {
        lidar: config::load::<LidarConfig>("lidars", "os1-16")?.0,
        map: map.clone(),
        robot,
        noise,
        mode,
        seed,
        keep_scans: false,
    };
    let mut sim = Sim::<3>::new(&w, sc)?;
    sim.run(&route, |_, _| {})?;
    let rec = sim.map.to_grid();
    let gtu = w.ground_truth(&sim.map.spec);
    let gt = Grid { spec: gtu.spec, data: gtu.data.iter().map(|&v| v as f32).collect() };
    let n = map.cuboid;
    let shape = [n; 3];
    let c = CuboidShape { shape: &shape, res: decimal_f64(map.res) };
    let counts = sim.stats.spec.shape;
    let mut rows = Vec::new();
    for i in 1..counts[0] - 1 {
        for j in 1..counts[1] - 1 {
            for k in 0..counts[2] {
                let (r, g) = (quality::extract(&rec, [i, j, k], n), quality::extract(&gt, [i, j, k], n));
                let occ = g.iter().any(|&v| v > 0.5);
                let observed = quality::is_observed(&r, q.observed_delta);
                let s = sim.stats.get(sim.stats.spec.linear([i, j, k]));
                let r_min = if s.r_min.is_finite() { s.r_min as f64 } else { sim.cfg.lidar.max_range as f64 };
                let quality = if occ { quality::ahd(&r, &g, c, q) } else { quality::l1(&r) };
                rows.push(Row {
                    experiment: id,
                    kind,
                    world: name.clone(),
                    noise,
                    index: [i, j, k],
                    z: (k as f64 + 0.5) * decimal_f64(map.cuboid_size()),
                    occ,
                    observed,
                    stats: [s.n_obs as f64, r_min, s.n_omega as f64, s.sigma_theta as f64],
                    quality,
                });
            }
        }
    }
    Ok(rows)
}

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
            let r = experiment(id, &Plan { seed: p.seed + id as u64, ..p.clone() }, q);
            let k = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            if let Ok(mut f) = progress.lock() {
                (*f)("experiments", k, plan.len());
            }
            r
        })
        .collect();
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
    write_atomic(&dir.path("report.md"), |f| {
        writeln!(f, "# Viewpoint statistics study (thesis chapter 5) — part 1\n")?;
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
        writeln!(
            f,
            "Not yet produced (issue #4, next step): the quality-vs-statistic plots (Fig 5.2, 5.3) and the predictor study (R², importance, Spearman, confusion)."
        )
    })?;
    dir.commit()
}
