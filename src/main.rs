//! `sylva`: the command-line interface. Thin: parses flags, calls the crates, reports.

use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;
use std::process::ExitCode;
use sylva_env::config;
use sylva_env::error::{Error, Result};
use sylva_env::io::OutDir;
use sylva_env::robot::Mode;
use sylva_env::sensor::LidarConfig;
use sylva_env::sim::{Route, Sim, SimConfig, SimFile};
use sylva_env::world::{World, WorldConfig};

#[derive(Parser)]
#[command(
    name = "sylva",
    version,
    about = "Learning where a robot should go next so that its 3D map is as good as possible"
)]
struct Cli {
    /// Worker threads (default: all cores). Results do not depend on it.
    #[arg(long, global = true)]
    threads: Option<usize>,
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Drive a robot with a lidar through a world; write the map, ground truth, statistics.
    Simulate(SimulateArgs),
    /// Integrate saved scans (`simulate --scans`) into a fresh map.
    Map(MapArgs),
    /// The main job on built-in defaults: writes a report folder and prints its path.
    Demo {
        #[arg(long, default_value = "sylva-demo")]
        out: PathBuf,
        /// Random teleport goals per run.
        #[arg(long, default_value_t = 40)]
        goals: usize,
    },
    /// Compare exploration policies on the same worlds and seeds (NBV-XP, thesis §6.3).
    Eval(EvalArgs),
    /// Train a MuZero agent in the RL env (self-play + learner); logs to TensorBoard and CSV.
    Train {
        /// Training config: a file, a preset name (smoke, coverage-2d, quality-2d) or
        /// configs/train/<name>.toml. With --resume, default: the run's config.toml.
        #[arg(long)]
        config: Option<String>,
        /// Run folder (must not exist, or be empty, unless --resume).
        #[arg(long)]
        out: PathBuf,
        /// Continue the run's newest valid checkpoint.
        #[arg(long)]
        resume: bool,
        /// Override the config's seed.
        #[arg(long)]
        seed: Option<u64>,
        /// Override the config's learner_steps.
        #[arg(long)]
        steps: Option<u64>,
    },
    /// Export a run's checkpoint as an inference-only policy folder (for `muzero:PATH`).
    Export {
        /// The run folder (runs/NAME).
        run: PathBuf,
        /// Checkpoint step (default: the newest valid one).
        #[arg(long)]
        step: Option<u64>,
        #[arg(long)]
        out: PathBuf,
    },
    /// Map quality per cuboid (COV, ACC, AHD, KAP, DKL, WD_occ, L1) and Q of a reconstruction
    /// against its ground truth.
    Quality(QualityArgs),
    /// Studies of the thesis, end to end (figures, tables, report).
    Study {
        #[command(subcommand)]
        what: StudyCmd,
    },
    /// The map-quality predictor file: train it (runs the viewpoints study) or inspect one.
    Predictor {
        #[command(subcommand)]
        what: PredictorCmd,
    },
    /// Measure throughput.
    Bench {
        #[command(subcommand)]
        what: BenchCmd,
    },
}

#[derive(clap::Args)]
struct SimulateArgs {
    /// World preset (configs/worlds/, e.g. tree-sparse-1, cross-single) or a .toml path.
    #[arg(long, default_value = "tree-sparse-1")]
    world: String,
    /// Re-draw the asset placement with this seed (default: the preset's distribution).
    #[arg(long)]
    seed: Option<u64>,
    /// Localization-noise level (Table 3.2).
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u8).range(0..=2))]
    noise: u8,
    #[arg(long, default_value = "teleport", value_parser = ["teleport", "husky"])]
    mode: String,
    /// random:N | waypoints:FILE.csv | front:ID | lat:ID
    #[arg(long, default_value = "random:20")]
    route: String,
    /// Also write every scan's points (scans/scan_00000.npy ...) and origins.npy.
    #[arg(long)]
    scans: bool,
    /// 3 (os1-16 lidar, 3D map) or 2 (planar-360 lidar, 2D map of the world sliced at lidar height).
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u8).range(2..=3))]
    dims: u8,
    /// Lidar preset (configs/lidars/) or .toml path; default os1-16 in 3D, planar-360 in 2D.
    #[arg(long)]
    lidar: Option<String>,
    /// TOML with [map] and [robot] tables overriding the defaults.
    #[arg(long)]
    config: Option<String>,
    /// Seed of the run's randomness (range and localization noise, random goals).
    #[arg(long, default_value_t = 0)]
    run_seed: u64,
    /// Output folder (must not exist, or be empty).
    #[arg(long)]
    out: PathBuf,
}

#[derive(clap::Args)]
struct QualityArgs {
    /// Ground truth .npy (uint8 / bool / float; non-zero = occupied), 2D or 3D.
    #[arg(long)]
    gt: PathBuf,
    /// Reconstruction .npy: float32/float64 probabilities (0.5 = unknown), or uint8 as v/255.
    #[arg(long)]
    rec: PathBuf,
    /// Voxel size, metres.
    #[arg(long, default_value_t = 0.1)]
    res: f32,
    /// Voxels per cuboid side.
    #[arg(long, default_value_t = 10)]
    cuboid: usize,
    /// Occupancy threshold p̂ (U_rec = voxels with p > p̂).
    #[arg(long, default_value_t = 0.8)]
    threshold: f32,
    /// Registration distance d_r, metres.
    #[arg(long, default_value_t = 0.1)]
    reg_dist: f64,
    /// One JSON object per cuboid per line, then a summary line.
    #[arg(long, conflicts_with = "csv")]
    json: bool,
    /// Write the per-cuboid metrics to this CSV file (and print the summary table).
    #[arg(long)]
    csv: Option<PathBuf>,
}

#[derive(clap::Args)]
struct MapArgs {
    /// A `scans/` folder written by `simulate --scans`.
    #[arg(long)]
    scans: PathBuf,
    /// Voxel size, metres.
    #[arg(long, default_value_t = 0.1)]
    res: f32,
    /// TOML with a [map] table (sensor model, ground filter).
    #[arg(long)]
    config: Option<String>,
    /// Output array M.npy (M.json is written beside it).
    #[arg(long)]
    out: PathBuf,
}

#[derive(Subcommand)]
enum PredictorCmd {
    /// Run the viewpoints study and write its distilled predictor to FILE.
    Train {
        #[arg(long, default_value = "configs/study-viewpoints.toml")]
        config: String,
        #[arg(long)]
        out: PathBuf,
    },
    /// Print a predictor file's settings, provenance and scores.
    Inspect { file: PathBuf },
}

#[derive(Subcommand)]
enum StudyCmd {
    /// Chapter 5: WAYPOINTS / RANDOM experiments, the dataset of viewpoint statistics and
    /// quality, the Mann–Whitney tests of Table 5.3, the predictor study.
    Viewpoints {
        #[arg(long, default_value = "configs/study-viewpoints.toml")]
        config: String,
        #[arg(long)]
        out: PathBuf,
    },
    /// Chapter 4: metrics under controlled degradation, precision–recall, sensitivity,
    /// experimental comparison, timing.
    Metrics {
        #[arg(long, default_value = "configs/study-metrics.toml")]
        config: String,
        #[arg(long)]
        out: PathBuf,
    },
}

#[derive(clap::Args)]
struct EvalArgs {
    /// Experiment config (default: the built-in configs/eval-nbv.toml).
    #[arg(long)]
    config: Option<String>,
    #[arg(long)]
    out: PathBuf,
    /// Asset types, comma-separated: rect,cross,helicoid,tree.
    #[arg(long)]
    worlds: Option<String>,
    /// sparse or dense.
    #[arg(long)]
    sparsity: Option<String>,
    /// Spatial distributions (world seeds), comma-separated.
    #[arg(long)]
    seeds: Option<String>,
    /// Localization-noise levels, comma-separated (0, 1, 2).
    #[arg(long)]
    noise: Option<String>,
    #[arg(long)]
    runs: Option<usize>,
    /// all, or policy names comma-separated.
    #[arg(long)]
    policies: Option<String>,
    /// teleport or husky.
    #[arg(long)]
    mode: Option<String>,
    /// 2 or 3.
    #[arg(long)]
    dims: Option<usize>,
    /// Stop a run after this many goals.
    #[arg(long)]
    max_goals: Option<usize>,
    /// Run policies in the RL env instead: a task preset (coverage-2d, quality-2d,
    /// coverage-3d, quality-3d) or a task file. `--seeds` are then episode seeds.
    #[arg(long)]
    task: Option<String>,
    /// With --task: episodes per seed.
    #[arg(long, default_value_t = 1)]
    episodes_per_seed: usize,
    /// With --task: simulations per search of `muzero:PATH` policies (default: the policy's)
    #[arg(long)]
    sims: Option<usize>,
    /// With --task: override the task's max_steps.
    #[arg(long)]
    max_steps: Option<usize>,
    /// With --task: the step policy that drives `muzero+recovery:PATH` policies out of a
    /// stall (default closest-frontier).
    #[arg(long)]
    recovery_policy: Option<String>,
    /// With --task: the steps without 0.005 of new ground after which a
    /// `muzero+recovery:PATH` policy's recovery starts (1-1000, default 20).
    #[arg(long)]
    recovery_window: Option<usize>,
    /// With --task: instead of running, merge earlier `eval --task` folders of that task
    /// (comma-separated) into one evaluation of all their policies.
    #[arg(long)]
    merge: Option<String>,
}

#[derive(Subcommand)]
enum BenchCmd {
    /// Heatmap inference per ground cuboid with a predictor file, amortized over a drive.
    Predictor {
        #[arg(long)]
        json: bool,
        #[arg(long, default_value = "predictors/default-3d.json")]
        predictor: PathBuf,
        #[arg(long, default_value_t = 300)]
        scans: usize,
    },
    /// Per-cuboid microseconds of each quality metric, and a whole-map evaluation.
    Metrics {
        #[arg(long)]
        json: bool,
        #[arg(long, default_value_t = 1000)]
        cuboids: usize,
    },
    /// RL env steps per second: N envs stepped in parallel under random allowed actions.
    Env {
        #[arg(long)]
        json: bool,
        /// `coverage` or `quality`, or a task preset / file (`quality-2d`, my-task.toml).
        #[arg(long, default_value = "quality")]
        task: String,
        /// `2d` or `3d` (with a task kind).
        #[arg(long, default_value = "2d")]
        dim: String,
        #[arg(long, default_value_t = 64)]
        envs: usize,
        /// Env steps to time (over all envs).
        #[arg(long, default_value_t = 20_000)]
        steps: usize,
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
    /// MCTS throughput (simulations per second) on a random-weight dense MuZero network.
    Mcts {
        #[arg(long)]
        json: bool,
        /// Searches run side by side (one network call per simulation step for all of them).
        #[arg(long, default_value_t = 64)]
        batch: usize,
        /// Simulations per search.
        #[arg(long, default_value_t = 50)]
        sims: usize,
        #[arg(long, default_value_t = 9)]
        actions: usize,
        /// `mlpN`: representation, dynamics and prediction N units wide.
        #[arg(long, default_value = "mlp64")]
        net: String,
        /// Gumbel MuZero root (sequential halving) instead of pUCT.
        #[arg(long)]
        gumbel: bool,
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
    /// Time of one Next-Best-View decision over all candidates within the search range.
    Nbv {
        #[arg(long)]
        json: bool,
        #[arg(long, default_value = "tree-sparse-1")]
        world: String,
        #[arg(long, default_value_t = 5)]
        repeats: usize,
    },
    /// Scans per second, 3D (os1-16) and 2D (planar-360), end to end.
    Sim {
        #[arg(long)]
        json: bool,
        #[arg(long, default_value = "tree-sparse-1")]
        world: String,
        #[arg(long, default_value_t = 300)]
        scans_3d: usize,
        #[arg(long, default_value_t = 5000)]
        scans_2d: usize,
    },
}

fn main() -> ExitCode {
    // `sylva … | head` must end quietly, like other Unix tools, not panic inside println!.
    #[cfg(unix)]
    // SAFETY: called first, before any thread exists; SIG_DFL is a valid disposition.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            if matches!(
                e.kind(),
                clap::error::ErrorKind::DisplayHelp | clap::error::ErrorKind::DisplayVersion
            ) {
                print!("{e}");
                return ExitCode::SUCCESS;
            }
            // One line: clap's first line names the flag and what is allowed.
            let text = e.render().to_string();
            eprintln!("{}", text.lines().next().unwrap_or("error: bad arguments"));
            return ExitCode::from(2);
        }
    };
    if let Some(n) = cli.threads
        && (n == 0 || rayon::ThreadPoolBuilder::new().num_threads(n).build_global().is_err())
    {
        eprintln!("error: --threads {n}: must be at least 1");
        return ExitCode::from(2);
    }
    // Every command computes with subnormals flushed, on all threads (see sylva_agent::fp).
    sylva_agent::fp::flush_denormals();
    match run(cli.cmd) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(if e.is_input() { 2 } else { 1 })
        }
    }
}

fn bar(len: usize, what: &str) -> ProgressBar {
    let pb = ProgressBar::new(len as u64);
    pb.set_style(
        ProgressStyle::with_template("{msg:>10} [{bar:30}] {pos}/{len} {elapsed}<{eta}")
            .unwrap()
            .progress_chars("=> "),
    );
    pb.set_message(what.to_string());
    pb
}

fn run(cmd: Cmd) -> Result<()> {
    match cmd {
        Cmd::Simulate(a) => simulate(a),
        Cmd::Map(a) => map(a),
        Cmd::Quality(a) => quality(a),
        Cmd::Study { what: StudyCmd::Viewpoints { config: path, out } } => {
            let cfg: sylva_eval::study_viewpoints::StudyViewpointsConfig = load_config(&path)?;
            let pb = bar(1, "study");
            let dest = sylva_eval::study_viewpoints::run(&cfg, &path, &out, on_bar(&pb))?;
            pb.finish_and_clear();
            println!("{}", dest.join("report.md").display());
            Ok(())
        }
        Cmd::Predictor { what: PredictorCmd::Inspect { file } } => {
            let p = sylva_env::predictor::Predictor::load(&file)?;
            println!(
                "{} version {}: {}D, cuboid {} × {} m, features {}",
                p.format,
                p.version,
                p.dims,
                p.cuboid,
                p.res,
                p.features.join(", ")
            );
            for (set, t) in [("occ (AHD)", &p.occ), ("empty (L1)", &p.empty)] {
                let bins: Vec<String> = t.edges.iter().map(|e| (e.len() - 1).to_string()).collect();
                println!(
                    "  {set:<11} table {} bins ({} cells); R² vs forest {:.3}, R² test {:.3}",
                    bins.join("×"),
                    t.values.len(),
                    t.r2_vs_forest,
                    t.r2_test
                );
            }
            let v = &p.provenance;
            println!(
                "  trained by {} from {} ({} experiments, {} occ / {} empty cuboids; forest R² test {:.3} / {:.3})",
                v.created_by,
                v.study_config,
                v.experiments,
                v.samples_occ,
                v.samples_empty,
                v.forest_r2_test_occ,
                v.forest_r2_test_empty
            );
            Ok(())
        }
        Cmd::Predictor { what: PredictorCmd::Train { config: path, out } } => {
            if out.exists() {
                return Err(Error::input(format!("--out {}: exists (give a new path)", out.display())));
            }
            let cfg: sylva_eval::study_viewpoints::StudyViewpointsConfig = load_config(&path)?;
            let tmp = std::env::temp_dir().join(format!("sylva-predictor-{}", std::process::id()));
            let _ = std::fs::remove_dir_all(&tmp);
            let pb = bar(1, "train");
            let res = sylva_eval::study_viewpoints::run(&cfg, &path, &tmp, on_bar(&pb));
            pb.finish_and_clear();
            let dir = res?;
            let src = dir.join("predictor.json");
            let p = sylva_env::predictor::Predictor::load(&src)?;
            p.save(&out)?;
            let _ = std::fs::remove_dir_all(&dir);
            println!("{} (R² test: occ {:.3}, empty {:.3})", out.display(), p.occ.r2_test, p.empty.r2_test);
            Ok(())
        }
        Cmd::Study { what: StudyCmd::Metrics { config: path, out } } => {
            let cfg: sylva_eval::study_metrics::StudyMetricsConfig = load_config(&path)?;
            let pb = bar(1, "study");
            let dest = sylva_eval::study_metrics::run(&cfg, &out, on_bar(&pb))?;
            pb.finish_and_clear();
            println!("{}", dest.join("report.md").display());
            Ok(())
        }
        Cmd::Train { config, out, resume, seed, steps } => {
            use config::Validate;
            let config = match (config, resume) {
                (Some(c), _) => c,
                (None, true) => out.join("config.toml").display().to_string(),
                (None, false) => return Err(Error::input("--config is required (unless --resume)")),
            };
            if resume && !out.join("config.toml").is_file() {
                return Err(Error::input(format!(
                    "--resume: {} is not a run folder (no config.toml)",
                    out.display()
                )));
            }
            let (mut cfg, label) = sylva_train::load_config(&config)?;
            if let Some(s) = seed {
                cfg.seed = s;
            }
            if let Some(n) = steps {
                cfg.learner_steps = n;
            }
            cfg.validate(&label)?;
            let pb = ProgressBar::new(cfg.learner_steps);
            pb.set_style(
                ProgressStyle::with_template("train [{bar:30}] {pos}/{len} {elapsed}<{eta} {msg}")
                    .unwrap()
                    .progress_chars("=> "),
            );
            let show = |k: u64, _: u64, row: &sylva_train::Row| {
                pb.set_position(k);
                let v = &row.values;
                pb.set_message(format!("loss {:.3} return {:.2} env {:.0}/s", v[0], v[4], v[9]));
            };
            let dir = if resume {
                sylva_train::resume(
                    &cfg,
                    &out,
                    |n| {
                        pb.set_position(n);
                        // Also when stderr is not a terminal (a hidden bar prints nothing).
                        pb.suspend(|| eprintln!("resumed from step {n}"));
                    },
                    |w| pb.suspend(|| eprintln!("{w}")),
                    show,
                )?
            } else {
                sylva_train::train(&cfg, &out, show)?
            };
            pb.finish_and_clear();
            sylva_eval::training::curves(&dir.metrics())?;
            println!("{}", dir.metrics().display());
            Ok(())
        }
        Cmd::Export { run, step, out } => {
            let dir = sylva_train::export::export(&run, step, &out)?;
            println!("{}", dir.display());
            Ok(())
        }
        Cmd::Eval(a) if a.task.is_some() && a.merge.is_some() => {
            let (cfg, label) = sylva_env::task::load(a.task.as_deref().unwrap())?;
            refuse_flags(
                &[
                    ("--seeds", a.seeds.is_some()),
                    ("--policies", a.policies.is_some()),
                    ("--max-steps", a.max_steps.is_some()),
                    ("--sims", a.sims.is_some()),
                    ("--recovery-policy", a.recovery_policy.is_some()),
                    ("--recovery-window", a.recovery_window.is_some()),
                ],
                "--merge (the merged folders' episodes are used as they are)",
            )?;
            let dirs: Vec<PathBuf> = a
                .merge
                .as_deref()
                .unwrap()
                .split(',')
                .filter(|d| !d.trim().is_empty())
                .map(|d| PathBuf::from(d.trim()))
                .collect();
            let dest = sylva_eval::task::merge(cfg, label, &dirs, &a.out)?;
            println!("{}", dest.join("report.md").display());
            Ok(())
        }
        Cmd::Eval(a) if a.task.is_some() => {
            let ev = task_eval(&a)?;
            let pb = bar(1, "eval");
            let dest = sylva_eval::task::run(&ev, &a.out, |k, n| {
                pb.set_length(n as u64);
                pb.set_position(k as u64);
            })?;
            pb.finish_and_clear();
            println!("{}", dest.join("report.md").display());
            Ok(())
        }
        Cmd::Eval(a) => {
            let (cfg, label) = eval_config(&a)?;
            let pb = bar(1, "eval");
            let dest = sylva_eval::nbv::run(&cfg, &label, &a.out, |k, n| {
                pb.set_length(n as u64);
                pb.set_position(k as u64);
            })?;
            pb.finish_and_clear();
            println!("{}", dest.join("report.md").display());
            Ok(())
        }
        Cmd::Demo { out, goals } => {
            let pb = bar(goals + 1, "demo");
            let path = sylva_env::demo::run(&out, goals, on_bar(&pb), |dir| {
                pb.set_message("policies");
                let progress = |k: usize, n: usize| {
                    pb.set_length(n as u64);
                    pb.set_position(k as u64);
                };
                let nbv = sylva_eval::nbv::demo_section(&dir.join("nbv"), progress)?;
                pb.set_message("learned");
                // The shipped policies: from the working folder, else from the source tree.
                let mut shipped = PathBuf::from("policies");
                if !shipped.is_dir() {
                    shipped = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/policies"));
                }
                let learned =
                    sylva_eval::task::demo_section(&dir.join("tasks"), &shipped, &[101, 102], progress)?;
                Ok(format!("{nbv}\n{learned}"))
            })?;
            pb.finish_and_clear();
            println!("{}", path.join("demo.md").display());
            Ok(())
        }
        Cmd::Bench { what: BenchCmd::Sim { json, world, scans_3d, scans_2d } } => {
            print_json(
                &sylva_env::bench::bench_sim(
                    &world,
                    in_range("bench sim", "--scans-3d", scans_3d, 1, 100_000)?,
                    in_range("bench sim", "--scans-2d", scans_2d, 1, 1_000_000)?,
                )?,
                json,
            );
            Ok(())
        }
        Cmd::Bench { what: BenchCmd::Predictor { json, predictor, scans } } => {
            print_json(
                &sylva_env::bench::bench_predictor(
                    &predictor,
                    in_range("bench predictor", "--scans", scans, 1, 100_000)?,
                )?,
                json,
            );
            Ok(())
        }
        Cmd::Bench { what: BenchCmd::Nbv { json, world, repeats } } => {
            print_json(&sylva_env::bench::bench_nbv(&world, repeats)?, json);
            Ok(())
        }
        Cmd::Bench { what: BenchCmd::Env { json, task, dim, envs, steps, seed } } => {
            let name = task_name(&task, &dim)?;
            print_json(
                &sylva_env::bench::bench_env(
                    &name,
                    in_range("bench env", "--envs", envs, 1, 256)?,
                    in_range("bench env", "--steps", steps, 1, 100_000_000)?,
                    seed,
                )?,
                json,
            );
            Ok(())
        }
        Cmd::Bench { what: BenchCmd::Mcts { json, batch, sims, actions, net, gumbel, seed } } => {
            print_json(&sylva_agent::bench::bench_mcts(batch, sims, actions, &net, gumbel, seed)?, json);
            Ok(())
        }
        Cmd::Bench { what: BenchCmd::Metrics { json, cuboids } } => {
            print_json(
                &sylva_env::bench::bench_metrics(in_range(
                    "bench metrics",
                    "--cuboids",
                    cuboids,
                    1,
                    100_000,
                )?)?,
                json,
            );
            Ok(())
        }
    }
}

/// Read and validate a TOML config file named on the command line.
fn load_config<T: serde::de::DeserializeOwned + config::Validate>(path: &str) -> Result<T> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::user_io(std::path::Path::new(path), e))?;
    config::parse(&text, path)
}

/// The eval config with the command line's overrides applied, validated again.
/// `sylva eval --task`: the task, its overrides, seeds and step policies.
/// A one-line error naming the first of `flags` that is set, which does not apply `with`.
fn refuse_flags(flags: &[(&str, bool)], with: &str) -> Result<()> {
    match flags.iter().find(|(_, set)| *set) {
        Some((flag, _)) => Err(Error::input(format!("{flag} does not apply with {with}"))),
        None => Ok(()),
    }
}

fn task_eval(a: &EvalArgs) -> Result<sylva_eval::task::TaskEval> {
    use config::Validate;
    let name = a.task.as_deref().unwrap_or_default();
    let (mut cfg, label) = sylva_env::task::load(name)?;
    refuse_flags(
        &[
            ("--config", a.config.is_some()),
            ("--worlds", a.worlds.is_some()),
            ("--sparsity", a.sparsity.is_some()),
            ("--noise", a.noise.is_some()),
            ("--runs", a.runs.is_some()),
            ("--mode", a.mode.is_some()),
            ("--dims", a.dims.is_some()),
            ("--max-goals", a.max_goals.is_some()),
        ],
        "--task (allowed there: --seeds, --policies, --episodes-per-seed, --max-steps, --sims, --recovery-policy, --recovery-window, --merge; the task file holds the rest)",
    )?;
    if let Some(v) = a.max_steps {
        cfg.max_steps = v;
    }
    cfg.validate(&label)?;
    let seeds: Vec<u64> = match &a.seeds {
        Some(v) => v
            .split(',')
            .map(str::trim)
            .filter(|s| !s.is_empty())
            .map(|s| {
                s.parse::<u64>()
                    .map_err(|_| Error::input(format!("--seeds `{v}`: expected comma-separated integers")))
            })
            .collect::<Result<_>>()?,
        None => vec![1, 2, 3],
    };
    if seeds.is_empty() {
        return Err(Error::input("--seeds: empty list"));
    }
    if a.episodes_per_seed == 0 {
        return Err(Error::input("--episodes-per-seed 0: must be at least 1"));
    }
    if a.sims == Some(0) {
        return Err(Error::input("--sims 0: must be at least 1"));
    }
    let mut recovery = sylva_eval::task::Recovery::default();
    if let Some(p) = &a.recovery_policy {
        recovery.policy = sylva_env::task::StepPolicyKind::parse(p)
            .map_err(|e| Error::input(format!("--recovery-policy: {e}")))?;
    }
    if let Some(w) = a.recovery_window {
        if !(1..=1000).contains(&w) {
            return Err(Error::input(format!("--recovery-window {w}: allowed 1 to 1000")));
        }
        recovery.window = w;
    }
    let policies =
        sylva_eval::task::parse_policies(a.policies.as_deref().unwrap_or("all"), a.sims, recovery)?;
    Ok(sylva_eval::task::TaskEval {
        cfg,
        label,
        seeds,
        policies,
        episodes_per_seed: a.episodes_per_seed,
        stall: Default::default(),
    })
}

fn eval_config(a: &EvalArgs) -> Result<(sylva_eval::nbv::EvalNbvConfig, String)> {
    use config::Validate;
    if a.merge.is_some() {
        return Err(Error::input("--merge needs --task (it merges `sylva eval --task` folders)"));
    }
    let (mut cfg, label) = sylva_eval::nbv::EvalNbvConfig::load(a.config.as_deref())?;
    let list = |v: &str| -> Vec<String> {
        v.split(',').map(|s| s.trim().to_string()).filter(|s| !s.is_empty()).collect()
    };
    let nums = |flag: &str, v: &str| -> Result<Vec<u64>> {
        list(v)
            .iter()
            .map(|s| {
                s.parse::<u64>()
                    .map_err(|_| Error::input(format!("--{flag} `{v}`: expected comma-separated integers")))
            })
            .collect()
    };
    if let Some(v) = &a.worlds {
        cfg.worlds = list(v);
    }
    if let Some(v) = &a.sparsity {
        cfg.sparsity = v.clone();
    }
    if let Some(v) = &a.seeds {
        cfg.seeds = nums("seeds", v)?;
    }
    if let Some(v) = &a.noise {
        cfg.noise = nums("noise", v)?.into_iter().map(|z| z as usize).collect();
    }
    if let Some(v) = a.runs {
        cfg.runs = v;
    }
    if let Some(v) = &a.policies {
        cfg.policies = list(v);
    }
    if let Some(v) = &a.mode {
        cfg.mode = v.parse().map_err(|_| Error::input(format!("--mode `{v}`: allowed teleport, husky")))?;
    }
    if let Some(v) = a.dims {
        cfg.dims = v;
    }
    if let Some(v) = a.max_goals {
        cfg.explore.max_goals = v;
    }
    let shown = format!("{label} with command-line overrides");
    cfg.validate(&shown)?;
    Ok((cfg, label))
}

/// A progress callback `(stage, done, total)` drawing on `pb`.
fn on_bar(pb: &ProgressBar) -> impl FnMut(&str, usize, usize) + Send + '_ {
    move |stage, k, n| {
        pb.set_message(stage.to_string());
        pb.set_length(n as u64);
        pb.set_position(k as u64);
    }
}

/// One line with `--json`, pretty otherwise.
fn print_json<T: serde::Serialize>(v: &T, one_line: bool) {
    let text = if one_line { serde_json::to_string(v) } else { serde_json::to_string_pretty(v) };
    println!("{}", text.expect("serializable"));
}

fn load_sim_file(path: &Option<String>) -> Result<SimFile> {
    match path {
        None => Ok(SimFile::default()),
        Some(p) => {
            let text = std::fs::read_to_string(p).map_err(|e| Error::user_io(std::path::Path::new(p), e))?;
            config::parse::<SimFile>(&text, p)
        }
    }
}

fn simulate(a: SimulateArgs) -> Result<()> {
    let (wc, world_label) = config::load::<WorldConfig>("worlds", &a.world)?;
    let file = load_sim_file(&a.config)?;
    let lidar_name =
        a.lidar.clone().unwrap_or_else(|| if a.dims == 2 { "planar-360".into() } else { "os1-16".into() });
    let (lidar, _) = config::load::<LidarConfig>("lidars", &lidar_name)?;
    let route: Route = a.route.parse()?;
    let mode: Mode = a.mode.parse().map_err(Error::input)?;
    let out = OutDir::create(&a.out, false)?;
    let world = std::sync::Arc::new(World::build(&wc, a.seed)?);
    let cfg = SimConfig {
        lidar,
        map: file.map,
        robot: file.robot,
        noise: a.noise as usize,
        mode,
        seed: a.run_seed,
        keep_scans: a.scans,
    };
    let pb = bar(1, "simulate");
    let progress = |k: usize, n: usize| {
        pb.set_length(n as u64);
        pb.set_position(k as u64);
    };
    let name = a.world.clone();
    let summary = if a.dims == 3 {
        let mut sim = Sim::<3>::new(&world, cfg)?;
        sim.run(&route, progress)?;
        pb.set_message("writing");
        sylva_env::export::write_sim(&sim, &sim.ground_truth(), &name, &out.tmp)?
    } else {
        let mut sim = Sim::<2>::new(&world, cfg)?;
        sim.run(&route, progress)?;
        pb.set_message("writing");
        sylva_env::export::write_sim(&sim, &sim.ground_truth(), &name, &out.tmp)?
    };
    pb.finish_and_clear();
    let dest = out.commit()?;
    println!(
        "{}: {} ({world_label}), {} scans, discovered {:.1} %, {} occupied voxels -> {}",
        if a.dims == 3 { "3D" } else { "2D" },
        summary.world,
        summary.scans,
        100.0 * summary.discovered_ratio,
        summary.occupied_voxels,
        dest.display()
    );
    Ok(())
}

fn map(a: MapArgs) -> Result<()> {
    if !(a.res > 0.0 && a.res <= 10.0) {
        return Err(Error::input(format!("--res {}: must be in (0, 10] metres", a.res)));
    }
    if a.out.extension().is_none_or(|e| e != "npy") {
        return Err(Error::input(format!("--out {}: expected a path ending in .npy", a.out.display())));
    }
    if a.out.exists() {
        return Err(Error::input(format!("--out {}: exists (give a new path)", a.out.display())));
    }
    let mut file = load_sim_file(&a.config)?;
    file.map.res = a.res;
    let scans = sylva_env::scans::SavedScans::read(&a.scans)?;
    let spec = scans.bounds(a.res);
    let mut m = sylva_env::grid::OccupancyMap::new(spec, &file.map);
    // Integration time only: allocating the dense grid (page faults) is not mapping work.
    let t = std::time::Instant::now();
    scans.integrate(&mut m, &file.map);
    let secs = t.elapsed().as_secs_f64();
    if let Some(dir) = a.out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| Error::user_io(dir, e))?;
    }
    let json_path = a.out.with_extension("json");
    let mut meta = sylva_env::export::grid_json(&spec, file.map.cuboid);
    meta["scans"] = scans.scans.len().into();
    meta["points"] = scans.scans.iter().map(|s| s.len()).sum::<usize>().into();
    meta["integrate_s"] = secs.into();
    sylva_env::export::write_json(&json_path, &meta)?;
    sylva_env::io::write_npy_iter(&a.out, &spec.shape, m.probabilities_iter())?;
    println!("{} scans integrated in {:.3} s -> {}", scans.scans.len(), secs, a.out.display());
    Ok(())
}

fn quality(a: QualityArgs) -> Result<()> {
    use sylva_env::config::Validate;
    use sylva_env::io::{ArrayRole, read_array};
    use sylva_env::quality::{QualityConfig, evaluate_arrays};
    if !(a.res > 0.0 && a.res.is_finite()) {
        return Err(Error::input(format!("--res {}: must be a positive number of metres", a.res)));
    }
    let cfg = QualityConfig { threshold: a.threshold, reg_dist: a.reg_dist, ..QualityConfig::default() };
    cfg.validate("flags").map_err(|e| {
        Error::input(
            e.to_string()
                .replace("flags: `threshold`", "--threshold")
                .replace("flags: `reg_dist`", "--reg-dist"),
        )
    })?;
    let (gshape, gt) = read_array(&a.gt, ArrayRole::GroundTruth)?;
    let (rshape, rec) = read_array(&a.rec, ArrayRole::Probability)?;
    if gshape != rshape {
        return Err(Error::input(format!(
            "--gt {} has shape {gshape:?} but --rec {} has shape {rshape:?}: they must be the same grid",
            a.gt.display(),
            a.rec.display()
        )));
    }
    let (cubs, sum) = evaluate_arrays(&gshape, gt, rec, a.res, a.cuboid, &cfg)
        .map_err(|e| Error::input(format!("{}: {e}", a.gt.display())))?;
    if a.json {
        let mut out = std::io::BufWriter::new(std::io::stdout().lock());
        use std::io::Write;
        for c in &cubs {
            writeln!(out, "{}", serde_json::to_string(c).unwrap()).map_err(|e| Error::io("stdout", e))?;
        }
        #[derive(serde::Serialize)]
        struct Line {
            summary: bool,
            #[serde(flatten)]
            s: sylva_env::quality::Summary,
        }
        let line = serde_json::to_string(&Line { summary: true, s: sum }).unwrap();
        writeln!(out, "{line}").map_err(|e| Error::io("stdout", e))?;
        return Ok(());
    }
    if let Some(path) = &a.csv {
        sylva_env::io::write_atomic(path, |w| {
            use std::io::Write;
            let axes = ["i", "j", "k"];
            let dims = gshape.len();
            let names = sylva_env::quality::Metrics::NAMES;
            writeln!(w, "{},set,observed,{}", axes[..dims].join(","), names.join(","))?;
            for c in &cubs {
                let idx: Vec<String> = c.index.iter().map(|v| v.to_string()).collect();
                let vals: Vec<String> =
                    c.metrics.values().iter().map(|v| v.map(|x| x.to_string()).unwrap_or_default()).collect();
                writeln!(w, "{},{},{},{}", idx.join(","), c.set.name(), c.observed as u8, vals.join(","))?;
            }
            Ok(())
        })
        .map_err(|e| match e {
            Error::Io { source, .. } => Error::input(format!("--csv {}: {source}", path.display())),
            other => other,
        })?;
    }
    print!("{}", sylva_env::quality::table(&cubs, &sum));
    Ok(())
}

/// A task preset from `--task KIND --dim 2d|3d`, or `--task` a preset name / file as is.
fn task_name(task: &str, dim: &str) -> sylva_env::Result<String> {
    if task == "coverage" || task == "quality" {
        match dim {
            "2d" | "3d" => Ok(format!("{task}-{dim}")),
            _ => Err(sylva_env::Error::input(format!("--dim {dim}: allowed 2d, 3d"))),
        }
    } else {
        Ok(task.to_string())
    }
}

/// A count flag checked against its stated range (one-line error, exit 2, outside it).
fn in_range(cmd: &str, flag: &str, v: usize, lo: usize, hi: usize) -> Result<usize> {
    sylva_env::error::check_range(&format!("sylva {cmd}"), flag, v, lo, hi).map(|_| v)
}
