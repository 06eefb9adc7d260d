//! The command line: every subcommand, flag and default (clap derive). Parsing only; the
//! commands module runs them.

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use sylva_env::grid::MapConfig;
use sylva_env::quality::QualityConfig;

#[derive(Parser)]
#[command(
    name = "sylva",
    version,
    about = "Learning where a robot should go next so that its 3D map is as good as possible"
)]
pub(crate) struct Cli {
    /// Worker threads (default: all cores). Results do not depend on it.
    #[arg(long, global = true)]
    pub(crate) threads: Option<usize>,
    #[command(subcommand)]
    pub(crate) cmd: Cmd,
}

/// The kinds of config `sylva config` prints.
pub(crate) const CONFIG_KINDS: [&str; 9] =
    ["world", "lidar", "task", "train", "planner", "assess", "eval-nbv", "study-metrics", "study-viewpoints"];

#[derive(Subcommand)]
pub(crate) enum Cmd {
    /// Drive a robot with a lidar through a world; write the map, ground truth, statistics.
    Simulate(SimulateArgs),
    /// Integrate saved scans (`simulate --scans`) into a fresh map.
    Map(MapArgs),
    /// How good a real lidar map is, cuboid by cuboid, without ground truth: scans and poses
    /// in; the map, viewpoint statistics, predicted quality, MME and MPV per cuboid out
    /// (docs/assess.md).
    Assess(Box<AssessArgs>),
    /// The main job on built-in defaults: writes a report folder and prints its path.
    Demo {
        #[arg(long, default_value = "sylva-demo")]
        out: PathBuf,
        /// Random teleport goals per run.
        #[arg(long, default_value_t = 40)]
        goals: usize,
    },
    /// Compare exploration policies on the same episodes: `eval nbv` (NBV-XP, thesis §6.3),
    /// `eval task` (learned policies and baselines in the RL env), `eval merge`.
    Eval(Box<EvalCmd>),
    /// Train a MuZero agent in the RL env (self-play + learner); logs to TensorBoard and CSV.
    Train {
        /// Training config: a file, a preset name (smoke, coverage-2d, quality-2d) or
        /// `configs/train/<name>.toml`. With --resume, default: the run's config.toml.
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
    /// One decision on a map that exists: the next move of a robot at --pose, the cell
    /// --steps moves ahead and the heatmap there (docs/plan.md).
    Plan {
        /// A map folder: `simulate`'s, `assess`'s or a state `eval --record-states` wrote.
        #[arg(long)]
        map: PathBuf,
        /// `muzero:DIR`, `muzero+recovery:DIR` or a goal policy (`nbv-rmin`, `closest-frontier`, …).
        #[arg(long)]
        policy: String,
        /// The robot's position `x,y` (metres, the map frame; a yaw `,yaw` may follow, unused:
        /// the policies decide from the position).
        #[arg(long, allow_hyphen_values = true)]
        pose: String,
        /// Moves to look ahead for the goal cell (1-1000).
        #[arg(long, default_value_t = 1)]
        steps: usize,
        /// The episode step of the map (the observation's time channel; default: the recorded
        /// state's, else 0).
        #[arg(long)]
        step: Option<usize>,
        /// The task of a goal policy on a folder without `state.json` (default quality-2d or
        /// quality-3d, by the map's dimension).
        #[arg(long)]
        task: Option<String>,
        /// Simulations of a muzero search (default: the policy's own).
        #[arg(long)]
        sims: Option<usize>,
        #[arg(long)]
        json: bool,
    },
    /// Export a run's checkpoint as an inference-only policy folder (for `muzero:PATH`).
    Export {
        /// The run folder (runs/NAME).
        #[arg(required_unless_present = "onnx")]
        run: Option<PathBuf>,
        /// Checkpoint step (default: the newest valid one).
        #[arg(long, conflicts_with = "onnx")]
        step: Option<u64>,
        /// The policy folder to write (with model.bpk, policy.json and the ONNX files).
        #[arg(long, required_unless_present = "onnx", conflicts_with = "onnx")]
        out: Option<PathBuf>,
        /// Add the ONNX files of its networks to this existing policy folder instead.
        #[arg(long, value_name = "POLICY_DIR", conflicts_with = "run")]
        onnx: Option<PathBuf>,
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
    /// Print a config with every key, defaults filled in (a preset or a .toml file), or list
    /// a kind's presets.
    Config {
        #[arg(value_parser = CONFIG_KINDS)]
        kind: String,
        /// A preset name or a .toml path; without it, the kind's presets are listed.
        name: Option<String>,
    },
    /// A 3D view of a `simulate` or `eval --record` output folder: writes DIR/view.html, one
    /// self-contained page (three.js inlined) that opens offline in any browser.
    View {
        /// The folder: `scene.json` (simulate) and/or `record/*.scene.json` (eval --record).
        dir: PathBuf,
        /// The page to write (default: DIR/view.html).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Measure throughput.
    Bench {
        #[command(subcommand)]
        what: BenchCmd,
    },
}

#[derive(clap::Args)]
pub(crate) struct SimulateArgs {
    /// World preset (configs/worlds/, e.g. tree-sparse-1, cross-single) or a .toml path.
    #[arg(long, default_value = "tree-sparse-1")]
    pub(crate) world: String,
    /// Re-draw the asset placement with this seed (default: the preset's distribution).
    #[arg(long)]
    pub(crate) seed: Option<u64>,
    /// Localization-noise level (Table 3.2).
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u8).range(0..=2))]
    pub(crate) noise: u8,
    #[arg(long, default_value = "teleport", value_parser = ["teleport", "husky"])]
    pub(crate) mode: String,
    /// random:N | waypoints:FILE.csv | front:ID | lat:ID
    #[arg(long, default_value = "random:20")]
    pub(crate) route: String,
    /// Also write every scan's points (scans/scan_00000.npy ...) and origins.npy.
    #[arg(long)]
    pub(crate) scans: bool,
    /// With --scans: write the scans in the sensor frame instead, as a robot logs them
    /// (scans/scan_NNNNN.<pcd|ply|las|npy>; PCD and NPY organized, rows × columns of beams), and
    /// poses.tum (the poses the map was built with, localization noise included): the input of
    /// `sylva assess --scans DIR/scans --poses DIR/poses.tum`.
    #[arg(long, value_name = "pcd|ply|las|npy", requires = "scans")]
    pub(crate) scan_format: Option<String>,
    /// Place the scans with poses in a misaligned map frame: rotated by DEG degrees about an
    /// axis through the world's centre drawn from --run-seed (a localization error that grows
    /// with the distance from the centre, as a GPS-to-site transform error leaves it); added to
    /// --noise's.
    #[arg(long, value_name = "DEG")]
    pub(crate) frame_error: Option<f32>,
    /// Also survey the world with a terrestrial laser scanner from N stations (the thesis's REAL
    /// ground truth): reference.ply (the asset returns, map frame) and reference.json (stations,
    /// scanner, points), the `--reference` of `sylva assess`. 3D only.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u8).range(1..=16))]
    pub(crate) tls: Option<u8>,
    /// The scanner of `--tls`: a lidar preset (configs/lidars/) or .toml path.
    #[arg(long, default_value = "tls-ts60", requires = "tls")]
    pub(crate) tls_lidar: String,
    /// 3 (os1-16 lidar, 3D map) or 2 (planar-360 lidar, 2D map of the world sliced at lidar height).
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u8).range(2..=3))]
    pub(crate) dims: u8,
    /// Lidar preset (configs/lidars/) or .toml path; default os1-16 in 3D, planar-360 in 2D.
    #[arg(long)]
    pub(crate) lidar: Option<String>,
    /// TOML with `[map]` and `[robot]` tables overriding the defaults.
    #[arg(long)]
    pub(crate) config: Option<String>,
    /// Seed of the run's randomness (range and localization noise, random goals).
    #[arg(long, default_value_t = 0)]
    pub(crate) run_seed: u64,
    /// Output folder (must not exist, or be empty).
    #[arg(long)]
    pub(crate) out: PathBuf,
}

#[derive(clap::Args)]
pub(crate) struct QualityArgs {
    /// Ground truth .npy (uint8 / bool / float; non-zero = occupied), 2D or 3D.
    #[arg(long)]
    pub(crate) gt: PathBuf,
    /// Reconstruction .npy: float32/float64 probabilities (0.5 = unknown), or uint8 as v/255.
    #[arg(long)]
    pub(crate) rec: PathBuf,
    /// Voxel size, metres.
    #[arg(long, default_value_t = MapConfig::default().res)]
    pub(crate) res: f32,
    /// Voxels per cuboid side.
    #[arg(long, default_value_t = MapConfig::default().cuboid)]
    pub(crate) cuboid: usize,
    /// Occupancy threshold p̂ (U_rec = voxels with p > p̂).
    #[arg(long, default_value_t = QualityConfig::default().threshold)]
    pub(crate) threshold: f32,
    /// Registration distance d_r, metres.
    #[arg(long, default_value_t = QualityConfig::default().reg_dist)]
    pub(crate) reg_dist: f64,
    /// One JSON object per cuboid per line, then a summary line.
    #[arg(long, conflicts_with = "csv")]
    pub(crate) json: bool,
    /// Write the per-cuboid metrics to this CSV file (and print the summary table).
    #[arg(long)]
    pub(crate) csv: Option<PathBuf>,
}

#[derive(clap::Args)]
pub(crate) struct MapArgs {
    /// A `scans/` folder written by `simulate --scans`.
    #[arg(long)]
    pub(crate) scans: PathBuf,
    /// Voxel size, metres.
    #[arg(long, default_value_t = MapConfig::default().res)]
    pub(crate) res: f32,
    /// TOML with a `[map]` table (sensor model, ground filter).
    #[arg(long)]
    pub(crate) config: Option<String>,
    /// Output array M.npy (M.json is written beside it).
    #[arg(long)]
    pub(crate) out: PathBuf,
}

#[derive(clap::Args)]
pub(crate) struct AssessArgs {
    /// A folder of scans, one per file in the sensor frame (.pcd, .ply, .las, .laz, .npy),
    /// taken in file-name order.
    #[arg(long, required_unless_present = "bag", conflicts_with = "bag")]
    pub(crate) scans: Option<PathBuf>,
    /// The trajectory: TUM (`t x y z qx qy qz qw`), KITTI (3 × 4 per line, by order) or CSV
    /// with a `timestamp,x,y,z,qx,qy,qz,qw` header.
    #[arg(long, required_unless_present = "bag", conflicts_with = "bag")]
    pub(crate) poses: Option<PathBuf>,
    /// A ROS 2 (.mcap) or ROS 1 (.bag) bag holding the clouds (sensor_msgs/PointCloud2) and
    /// the poses, read as a stream.
    #[arg(long)]
    pub(crate) bag: Option<PathBuf>,
    /// With --bag: the cloud topic [default: the bag's only PointCloud2 topic].
    #[arg(long, requires = "bag")]
    pub(crate) cloud_topic: Option<String>,
    /// With --bag: a geometry_msgs/PoseStamped or nav_msgs/Odometry topic of the body's poses
    /// [default: the bag's only such topic].
    #[arg(long, requires = "bag", conflicts_with = "tf")]
    pub(crate) pose_topic: Option<String>,
    /// With --bag: place each cloud by the /tf and /tf_static chain from this map frame to the
    /// cloud's frame.
    #[arg(long, value_name = "MAP_FRAME", requires = "bag")]
    pub(crate) tf: Option<String>,
    /// With --bag: print the bag's topics with their types and message counts, and stop.
    #[arg(long, requires = "bag")]
    pub(crate) list: bool,
    /// tum | kitti | csv; default: .csv files are CSV, else the first line's field count.
    #[arg(long)]
    pub(crate) pose_format: Option<String>,
    /// The sensor's pose in the trajectory's body frame: x,y,z,qx,qy,qz,qw.
    #[arg(long, allow_hyphen_values = true)]
    pub(crate) extrinsic: Option<String>,
    /// A scan farther than this from every pose is skipped, seconds [default: 0.1].
    #[arg(long)]
    pub(crate) max_pose_gap: Option<f64>,
    /// Returns farther than this from the sensor are dropped, metres (also the range the
    /// predictor assumes for a cuboid never seen closer) [default: 20; `--preset real`: 10].
    #[arg(long)]
    pub(crate) max_range: Option<f32>,
    /// Keep points with map-frame z in LO,HI only, metres [`--preset real`: 0,6].
    #[arg(long, allow_hyphen_values = true, value_name = "LO,HI")]
    pub(crate) z_range: Option<String>,
    /// Skip the scans taken while the robot turns faster than this, degrees per second (the
    /// heading's change over 0.2 s of the trajectory) [`--preset real`: 10].
    #[arg(long, value_name = "DEG_PER_S")]
    pub(crate) skip_turning: Option<f64>,
    /// Report only the cuboids whose centre lies in this ground box, map frame, metres.
    #[arg(long, allow_hyphen_values = true, value_name = "X0,Y0,X1,Y1")]
    pub(crate) roi: Option<String>,
    /// Settings preset (configs/assess/, e.g. `real`: the thesis's REAL experiment) or a .toml
    /// path; flags given override it.
    #[arg(long)]
    pub(crate) preset: Option<String>,
    /// Voxel size, metres [default: 0.1].
    #[arg(long)]
    pub(crate) res: Option<f32>,
    /// Voxels per cuboid side (cuboid size = res · cuboid) [default: 10].
    #[arg(long)]
    pub(crate) cuboid: Option<usize>,
    /// A reference cloud of the site (PLY, PCD, LAS/LAZ, NPY; e.g. a Total Station scan) in the
    /// map frame: rasterized into the ground truth, every cuboid is measured against it.
    #[arg(long)]
    pub(crate) reference: Option<PathBuf>,
    /// The reference's frame → map frame: a rigid 4 × 4 matrix, 16 numbers row by row, inline
    /// (comma-separated) or a file holding them.
    #[arg(long, requires = "reference", allow_hyphen_values = true, value_name = "MATRIX|FILE")]
    pub(crate) reference_transform: Option<String>,
    /// Build the map on this grid (a grid.json of `simulate` or `assess`) instead of the box
    /// around the scans.
    #[arg(long)]
    pub(crate) grid: Option<PathBuf>,
    /// TOML with a `[map]` table (sensor model, ground filter) and a `[robot]` table (its
    /// `radius` for the suggested views).
    #[arg(long)]
    pub(crate) config: Option<String>,
    /// The goal policy whose next views suggest.csv lists (a `sylva eval` policy name)
    /// [default: nbv-rmin].
    #[arg(long, value_name = "POLICY")]
    pub(crate) suggest_policy: Option<String>,
    /// How many views suggest.csv lists (NBV policies; other policies give one) [default: 5;
    /// 0: no suggestions].
    #[arg(long, value_name = "N")]
    pub(crate) suggest: Option<usize>,
    /// The fewest metres between two suggested views [default: 3].
    #[arg(long, value_name = "METRES")]
    pub(crate) suggest_spacing: Option<f32>,
    /// The lidar that took the scans (preset of configs/lidars/ or .toml): with
    /// `max_range_clears`, the no-return entries of its organized clouds clear the map along
    /// its beams; also the suggested views' lidar [default: os1-16].
    #[arg(long)]
    pub(crate) lidar: Option<String>,
    /// Output folder (must not exist).
    #[arg(long, required_unless_present = "list")]
    pub(crate) out: Option<PathBuf>,
}

#[derive(Subcommand)]
pub(crate) enum PredictorCmd {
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
pub(crate) enum StudyCmd {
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

/// `sylva eval`: its three subcommands, and the spellings they replace (the flags of
/// `sylva eval` itself: NBV-XP, with `--task` a task evaluation, with `--merge` a merge).
#[derive(clap::Args)]
#[command(
    args_conflicts_with_subcommands = true,
    after_help = "The earlier spellings keep working: `sylva eval [NBV-XP flags] --out DIR` is `sylva eval nbv`, \
`sylva eval --task TASK …` is `sylva eval task`, `sylva eval --task TASK --merge DIR,DIR --out DIR` is `sylva eval merge`."
)]
pub(crate) struct EvalCmd {
    #[command(subcommand)]
    pub(crate) what: Option<EvalSub>,
    #[command(flatten)]
    pub(crate) legacy: LegacyEvalArgs,
}

#[derive(Subcommand)]
pub(crate) enum EvalSub {
    /// NBV-XP (thesis §6.3): every goal policy explores every world at every noise level, Q
    /// after each goal; policies compared with the best baseline per world type.
    Nbv(NbvArgs),
    /// Policies in the RL env (learned ones, step policies) on the same episodes of a task,
    /// compared with intervals.
    Task(TaskArgs),
    /// Earlier `eval task` folders of one task as one evaluation of all their policies.
    Merge(MergeArgs),
}

#[derive(clap::Args, Default)]
pub(crate) struct NbvArgs {
    /// Experiment config (default: the built-in configs/eval-nbv.toml).
    #[arg(long)]
    pub(crate) config: Option<String>,
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// Asset types, comma-separated: rect,cross,helicoid,tree.
    #[arg(long)]
    pub(crate) worlds: Option<String>,
    /// sparse or dense.
    #[arg(long)]
    pub(crate) sparsity: Option<String>,
    /// Spatial distributions (world seeds), comma-separated.
    #[arg(long)]
    pub(crate) seeds: Option<String>,
    /// Localization-noise levels, comma-separated (0, 1, 2).
    #[arg(long)]
    pub(crate) noise: Option<String>,
    #[arg(long)]
    pub(crate) runs: Option<usize>,
    /// all, or policy names comma-separated.
    #[arg(long)]
    pub(crate) policies: Option<String>,
    /// teleport or husky.
    #[arg(long)]
    pub(crate) mode: Option<String>,
    /// 2 or 3.
    #[arg(long)]
    pub(crate) dims: Option<usize>,
    /// Stop a run after this many goals.
    #[arg(long)]
    pub(crate) max_goals: Option<usize>,
}

#[derive(clap::Args, Default)]
pub(crate) struct TaskArgs {
    /// A task preset (coverage-2d, quality-2d, coverage-3d, quality-3d) or a task file.
    #[arg(long)]
    pub(crate) task: String,
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// Episode seeds, comma-separated (1-100000 of them; default 1,2,3).
    #[arg(long)]
    pub(crate) seeds: Option<String>,
    /// all, step policy names, muzero:PATH, muzero+recovery:PATH, comma-separated (default all).
    #[arg(long)]
    pub(crate) policies: Option<String>,
    /// Episodes per seed (1-10000).
    #[arg(long, default_value_t = 1)]
    pub(crate) episodes_per_seed: usize,
    /// Simulations per search of `muzero:PATH` policies (1-10000; default: the policy's).
    #[arg(long)]
    pub(crate) sims: Option<usize>,
    /// Override the task's max_steps.
    #[arg(long)]
    pub(crate) max_steps: Option<usize>,
    /// The step policy that drives `muzero+recovery:PATH` policies out of a stall (default
    /// closest-frontier).
    #[arg(long)]
    pub(crate) recovery_policy: Option<String>,
    /// The steps without 0.005 of new ground after which a `muzero+recovery:PATH` policy's
    /// recovery starts (1-1000, default 20).
    #[arg(long)]
    pub(crate) recovery_window: Option<usize>,
    /// Record the first N episodes of each policy as animated GIFs in
    /// `record/<policy>-<seed>-<episode>.gif` (0-1000, default 0).
    #[arg(long)]
    pub(crate) record: Option<usize>,
    /// With --record: also write the state of each recorded episode at these steps
    /// (comma-separated) as map folders `record/<policy>-<seed>-<episode>-stepT/` for
    /// `sylva plan`.
    #[arg(long)]
    pub(crate) record_states: Option<String>,
    /// Also compare every policy with this one (one of --policies), beside the best baseline.
    #[arg(long)]
    pub(crate) reference: Option<String>,
}

#[derive(clap::Args, Default)]
pub(crate) struct MergeArgs {
    /// The task the folders evaluated (a preset or a task file; default: the task their
    /// episodes.csv names, as a preset).
    #[arg(long)]
    pub(crate) task: Option<String>,
    /// `eval task` folders of that task.
    #[arg(required = true)]
    pub(crate) dirs: Vec<PathBuf>,
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// Also compare every policy with this one, beside the best baseline.
    #[arg(long)]
    pub(crate) reference: Option<String>,
}

/// The flags of `sylva eval` without a subcommand (hidden: `eval nbv`, `eval task` and `eval
/// merge` show them).
#[derive(clap::Args)]
pub(crate) struct LegacyEvalArgs {
    #[arg(long, hide = true)]
    pub(crate) config: Option<String>,
    #[arg(long, hide = true)]
    pub(crate) out: Option<PathBuf>,
    #[arg(long, hide = true)]
    pub(crate) worlds: Option<String>,
    #[arg(long, hide = true)]
    pub(crate) sparsity: Option<String>,
    #[arg(long, hide = true)]
    pub(crate) seeds: Option<String>,
    #[arg(long, hide = true)]
    pub(crate) noise: Option<String>,
    #[arg(long, hide = true)]
    pub(crate) runs: Option<usize>,
    #[arg(long, hide = true)]
    pub(crate) policies: Option<String>,
    #[arg(long, hide = true)]
    pub(crate) mode: Option<String>,
    #[arg(long, hide = true)]
    pub(crate) dims: Option<usize>,
    #[arg(long, hide = true)]
    pub(crate) max_goals: Option<usize>,
    #[arg(long, hide = true)]
    pub(crate) task: Option<String>,
    #[arg(long, hide = true)]
    pub(crate) episodes_per_seed: Option<usize>,
    #[arg(long, hide = true)]
    pub(crate) sims: Option<usize>,
    #[arg(long, hide = true)]
    pub(crate) max_steps: Option<usize>,
    #[arg(long, hide = true)]
    pub(crate) recovery_policy: Option<String>,
    #[arg(long, hide = true)]
    pub(crate) recovery_window: Option<usize>,
    #[arg(long, hide = true)]
    pub(crate) record: Option<usize>,
    #[arg(long, hide = true)]
    pub(crate) record_states: Option<String>,
    #[arg(long, hide = true)]
    pub(crate) merge: Option<String>,
    #[arg(long, hide = true)]
    pub(crate) reference: Option<String>,
}

#[derive(Subcommand)]
pub(crate) enum BenchCmd {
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
    /// An exported policy on burn and on the burn-free runtime (its ONNX files), side by side
    /// on the same evaluation episodes: steps where the actions differ, output differences,
    /// decision time; `--dump DIR` also writes the inputs and burn's outputs for onnxruntime.
    Runtime {
        #[arg(long)]
        json: bool,
        /// The policy folder (`policy.json`, `model.bpk`, the ONNX files).
        #[arg(long)]
        policy: PathBuf,
        /// Task preset or file (default: the task of the policy's evaluation, else its
        /// training task).
        #[arg(long)]
        task: Option<String>,
        /// Episodes, on seeds `--seed`, `--seed` + 1, …
        #[arg(long, default_value_t = 20)]
        episodes: usize,
        #[arg(long, default_value_t = 1001)]
        seed: u64,
        /// Simulations per search (default: the policy's own).
        #[arg(long)]
        sims: Option<usize>,
        /// Steps per episode at most (default: the task's).
        #[arg(long)]
        max_steps: Option<usize>,
        /// Folder to write the dump into (must not exist, or be empty).
        #[arg(long)]
        dump: Option<PathBuf>,
        /// Steps to dump at most: the first ones, episode after episode in seed order.
        #[arg(long, default_value_t = 1000)]
        dump_rows: usize,
    },
    /// Time of one goal decision (a replanning one for the tree planners) in a tree world after
    /// a few goals.
    Nbv {
        #[arg(long)]
        json: bool,
        #[arg(long, default_value = "tree-sparse-1")]
        world: String,
        #[arg(long, default_value_t = 5)]
        repeats: usize,
        /// Goal policies to time, comma-separated, or all (default: the five one-step NBV policies).
        #[arg(long, default_value = "nbv-nobs,nbv-rmin,nbv-nomega,nbv-sigma,nbv-quality")]
        policy: String,
    },
    /// Self-play env steps per second of a training config (fresh network, demonstrations and
    /// recoveries off), with the thread-seconds of each phase: scan, map, stats, heatmap,
    /// observation, search, network, other. The per-core figure divides by the threads
    /// (`--threads`).
    Selfplay {
        #[arg(long)]
        json: bool,
        /// Training config: preset (`quality-3d`) or file.
        #[arg(long, default_value = "quality-3d")]
        config: String,
        /// Timed steps of every env (one batched search each).
        #[arg(long, default_value_t = 40)]
        steps: usize,
        /// Untimed steps first.
        #[arg(long, default_value_t = 5)]
        warmup: usize,
    },
    /// Learner steps per second of a training config (its network, batch and unroll) on
    /// synthetic games, with the batch and gradient thread-seconds.
    Learner {
        #[arg(long)]
        json: bool,
        /// Training config: preset (`quality-3d`) or file.
        #[arg(long, default_value = "quality-3d")]
        config: String,
        /// Timed learner steps.
        #[arg(long, default_value_t = 30)]
        steps: usize,
        /// Untimed steps first.
        #[arg(long, default_value_t = 3)]
        warmup: usize,
    },
    /// Scans per second, 3D (os1-16) and 2D (planar-360), end to end.
    /// `sylva assess`'s pipeline on a folder of scans (nothing written): seconds per phase
    /// (read, place, map, stats, entropy, predictor, cuboids) and points per second.
    Assess {
        #[arg(long)]
        json: bool,
        /// A folder of scans, as `sylva assess --scans`.
        #[arg(long)]
        scans: PathBuf,
        /// Their poses, as `sylva assess --poses`.
        #[arg(long)]
        poses: PathBuf,
    },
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
