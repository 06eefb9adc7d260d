//! One assessment as a user asks for it (SPEC §12): the sources (scan files and poses, or a
//! bag), the settings with their preset, and a reference — what `sylva assess` and Python's
//! `sylva.assess` both call, so the two resolve flags and defaults alike.

use crate::entropy::EntropyConfig;
use crate::pipeline::{
    AssessConfig, Assessment, BagPoses, assess, assess_bag, find_topic, list_topics, scan_files,
};
use crate::preset::AssessPreset;
use crate::reference::{Measured, measure, parse_transform, transform};
use crate::suggest::{SuggestConfig, Suggestions, suggest};
use crate::trajectory::{Pose, PoseFormat, Trajectory};
use std::path::{Path, PathBuf};
use sylva_core::error::{Error, Result};
use sylva_env::goal::{NbvConfig, PolicyKind};
use sylva_env::predictor::Predictor;
use sylva_env::sensor::LidarConfig;

/// The settings of `sylva assess`, as given (None: the preset's value, else the default).
#[derive(Clone, Debug, Default)]
pub struct Settings {
    /// `--preset`: a name of configs/assess/ or a .toml path.
    pub preset: Option<String>,
    /// `--extrinsic` x,y,z,qx,qy,qz,qw.
    pub extrinsic: Option<String>,
    /// `--z-range` LO,HI.
    pub z_range: Option<String>,
    /// `--max-pose-gap`, seconds.
    pub max_pose_gap: Option<f64>,
    /// `--max-range`, metres.
    pub max_range: Option<f32>,
    /// `--skip-turning`, degrees per second.
    pub skip_turning: Option<f64>,
    /// `--roi` X0,Y0,X1,Y1.
    pub roi: Option<String>,
    /// `--res`, metres.
    pub res: Option<f32>,
    /// `--cuboid`, voxels per side.
    pub cuboid: Option<usize>,
    /// `--grid` grid.json.
    pub grid: Option<PathBuf>,
    /// `--config` TOML with a `[map]` table (and `[robot]`: the radius of suggested views).
    pub config: Option<String>,
    /// `--suggest-policy`: a goal policy of `sylva eval` [default: nbv-rmin].
    pub suggest_policy: Option<String>,
    /// `--suggest`: how many views [default: 5; 0: none].
    pub suggest: Option<usize>,
    /// `--suggest-spacing`, metres [default: 3].
    pub suggest_spacing: Option<f32>,
    /// `--lidar`: the lidar that took the scans, a preset or .toml [default: os1-16].
    pub lidar: Option<String>,
}

/// One assessment to make.
#[derive(Clone, Debug, Default)]
pub struct Request {
    /// `--scans` folder (with `poses`), or
    pub scans: Option<PathBuf>,
    /// `--poses` file.
    pub poses: Option<PathBuf>,
    /// `--pose-format`.
    pub pose_format: Option<String>,
    /// `--bag` (instead of scans and poses).
    pub bag: Option<PathBuf>,
    /// `--cloud-topic`.
    pub cloud_topic: Option<String>,
    /// `--pose-topic`.
    pub pose_topic: Option<String>,
    /// `--tf` MAP_FRAME.
    pub tf: Option<String>,
    /// `--reference` cloud.
    pub reference: Option<PathBuf>,
    /// `--reference-transform`.
    pub reference_transform: Option<String>,
    /// The rest.
    pub settings: Settings,
}

/// An assessment made.
pub struct Outcome {
    /// The map, statistics and per-cuboid table.
    pub assessment: Assessment,
    /// Against the reference, if one was given.
    pub measured: Option<Measured>,
    /// The settings as resolved.
    pub config: AssessConfig,
    /// Scans (files or cloud messages) offered.
    pub offered: usize,
    /// One line naming the sources.
    pub source: String,
    /// The views to take next (SPEC §12.7); None with `--suggest 0`.
    pub suggestions: Option<Suggestions>,
    /// Seconds, the reference's measurement and the suggestions included.
    pub seconds: f64,
}

/// Make the assessment `req` asks for. Every input is read and checked before the map is built.
pub fn run(req: &Request) -> Result<Outcome> {
    let cfg = req.settings.resolve()?;
    let transform_m = req.reference_transform.as_deref().map(parse_transform).transpose()?;
    let format = req.pose_format.as_deref().map(PoseFormat::from_name).transpose()?;
    let source = match (&req.bag, &req.scans, &req.poses) {
        (Some(path), None, None) => {
            let bag = crate::bag::Bag::open(path)?;
            let topics = bag.topics()?;
            let chosen = bag_topics(req, path, &topics)?;
            Source::Bag(path.clone(), bag, topics, chosen)
        }
        (None, Some(scans), Some(poses)) => {
            Source::Files(scan_files(scans, None)?, Trajectory::read(poses, format)?)
        }
        _ => return Err(Error::input("give --scans and --poses, or --bag")),
    };
    let reference = match &req.reference {
        Some(path) => {
            let mut points = crate::cloud::Cloud::read(path, None)?.points;
            if let Some(m) = &transform_m {
                transform(&mut points, m);
            }
            Some((path, points))
        }
        None => None,
    };
    let t = std::time::Instant::now();
    let predictor = Predictor::builtin(3);
    let (r, offered, line) = match &source {
        Source::Files(files, traj) => (
            assess(files, traj, &cfg, &predictor)?,
            files.len(),
            format!(
                "Scans: {} ({} files), poses: {}",
                req.scans.as_ref().expect("matched").display(),
                files.len(),
                req.poses.as_ref().expect("matched").display()
            ),
        ),
        Source::Bag(bag, opened, topics, (cloud, poses, n)) => (
            assess_bag(opened, topics, bag, cloud, poses, &cfg, &predictor)?,
            *n as usize,
            format!(
                "Bag: {}, clouds {cloud} ({n} messages), poses {}",
                bag.display(),
                match poses {
                    BagPoses::Topic(t) => t.clone(),
                    BagPoses::Tf(m) => format!("the /tf chain from {m}"),
                }
            ),
        ),
    };
    let measured = match &reference {
        Some((path, points)) => Some(measure(
            &r,
            points,
            cfg.map.ground_filter_z,
            &sylva_env::quality::QualityConfig::default(),
            &path.display().to_string(),
        )?),
        None => None,
    };
    let suggestions = match cfg.suggest.count {
        0 => None,
        _ => Some(suggest(&r, &cfg.map, &cfg.suggest, &predictor)?),
    };
    Ok(Outcome {
        assessment: r,
        measured,
        config: cfg,
        offered,
        source: line,
        suggestions,
        seconds: t.elapsed().as_secs_f64(),
    })
}

/// quality.csv's columns (SPEC §12.4–12.5) as numbers, one per cuboid; NaN where a cell is empty.
pub fn table(o: &Outcome) -> Vec<(&'static str, Vec<f64>)> {
    let rows = &o.assessment.cuboids;
    let nan = |v: Option<f64>| v.unwrap_or(f64::NAN);
    let mut cols: Vec<(&'static str, Vec<f64>)> = vec![
        ("i", rows.iter().map(|c| c.ijk[0] as f64).collect()),
        ("j", rows.iter().map(|c| c.ijk[1] as f64).collect()),
        ("k", rows.iter().map(|c| c.ijk[2] as f64).collect()),
        ("x", rows.iter().map(|c| sylva_env::grid::decimal_f64(c.centre[0])).collect()),
        ("y", rows.iter().map(|c| sylva_env::grid::decimal_f64(c.centre[1])).collect()),
        ("z", rows.iter().map(|c| sylva_env::grid::decimal_f64(c.centre[2])).collect()),
        ("observed", rows.iter().map(|c| c.observed as u8 as f64).collect()),
        ("n_points", rows.iter().map(|c| c.n_points as f64).collect()),
        ("predicted", rows.iter().map(|c| nan(c.predicted.map(f64::from))).collect()),
        ("mme", rows.iter().map(|c| nan(c.mme)).collect()),
        ("mpv", rows.iter().map(|c| nan(c.mpv)).collect()),
    ];
    if let Some(m) = &o.measured {
        cols.push((
            "gt_occupied",
            m.cuboids.iter().map(|c| nan(c.as_ref().map(|c| c.gt_occupied as u8 as f64))).collect(),
        ));
        for (k, name) in sylva_env::quality::Metrics::NAMES.iter().enumerate() {
            cols.push((
                name,
                m.cuboids.iter().map(|c| nan(c.as_ref().and_then(|c| c.metrics.values()[k]))).collect(),
            ));
        }
        cols.push(("q_term", m.cuboids.iter().map(|c| nan(c.as_ref().and_then(|c| c.q_term))).collect()));
    }
    cols
}

fn parse_z_range(text: &str) -> Result<(f32, f32)> {
    let v: Vec<f32> =
        text.split(',').filter_map(|s| s.trim().parse().ok()).filter(|v: &f32| v.is_finite()).collect();
    match v[..] {
        [lo, hi] if lo < hi => Ok((lo, hi)),
        _ => Err(Error::input(format!("--z-range `{text}`: expected LO,HI in metres with LO < HI"))),
    }
}

fn parse_roi(text: &str) -> Result<[f32; 4]> {
    let v: Vec<f32> =
        text.split(',').filter_map(|s| s.trim().parse().ok()).filter(|v: &f32| v.is_finite()).collect();
    match v[..] {
        [x0, y0, x1, y1] if x0 < x1 && y0 < y1 => Ok([x0, y0, x1, y1]),
        _ => Err(Error::input(format!(
            "--roi `{text}`: expected X0,Y0,X1,Y1 in metres (map frame) with X0 < X1 and Y0 < Y1"
        ))),
    }
}

/// The settings: a flag given, else the preset's value, else the default.
impl Settings {
    /// The assessment's settings: each given value, else the preset's, else the default; the
    /// errors name the flags.
    pub fn resolve(&self) -> Result<AssessConfig> {
        use sylva_env::config::Validate;
        let a = self;
        let preset = match &a.preset {
            Some(p) => sylva_env::config::load::<AssessPreset>("assess", p)?.0,
            None => AssessPreset::default(),
        };
        let extrinsic = match &a.extrinsic {
            Some(e) => Pose::parse_xyzq(e, "--extrinsic")?,
            None => Pose::IDENTITY,
        };
        let z_range = match &a.z_range {
            Some(z) => Some(parse_z_range(z)?),
            None => preset.z_range.map(|[lo, hi]| (lo, hi)),
        };
        let max_pose_gap = a.max_pose_gap.or(preset.max_pose_gap).unwrap_or(0.1);
        if !(0.0..=3600.0).contains(&max_pose_gap) {
            return Err(Error::input(format!("--max-pose-gap {max_pose_gap}: allowed 0 ..= 3600 seconds")));
        }
        let max_range = a.max_range.or(preset.max_range).unwrap_or(20.0);
        if !(max_range > 0.0 && max_range <= 1000.0) {
            return Err(Error::input(format!("--max-range {max_range}: allowed (0, 1000] metres")));
        }
        let skip_turning = a.skip_turning.or(preset.skip_turning);
        if let Some(v) = skip_turning
            && !(0.0..=10_000.0).contains(&v)
        {
            return Err(Error::input(format!("--skip-turning {v}: allowed 0 ..= 10000 degrees per second")));
        }
        let mut file = match &a.config {
            None => sylva_env::sim::SimFile::default(),
            Some(p) => {
                let text = std::fs::read_to_string(p).map_err(|e| Error::user_io(Path::new(p), e))?;
                sylva_env::config::parse::<sylva_env::sim::SimFile>(&text, p)?
            }
        };
        file.map.res = a.res.or(preset.res).unwrap_or(file.map.res);
        file.map.cuboid = a.cuboid.or(preset.cuboid).unwrap_or(file.map.cuboid);
        let grid = match &a.grid {
            Some(g) => {
                let (spec, cub) = crate::pipeline::read_grid(g)?;
                file.map.res = spec.res;
                file.map.cuboid = cub;
                Some(spec)
            }
            None => None,
        };
        file.map.validate("flags").map_err(|e| {
            Error::input(
                e.to_string().replace("flags: `res`", "--res").replace("flags: `cuboid`", "--cuboid"),
            )
        })?;
        let lidar = sylva_env::config::load::<LidarConfig>("lidars", a.lidar.as_deref().unwrap_or("os1-16"))
            .map_err(|e| Error::input(format!("--lidar: {e}")))?
            .0;
        if lidar.planar {
            return Err(Error::input(format!(
                "--lidar {}: a planar lidar; assess builds 3D maps",
                lidar.name
            )));
        }
        let cfg = AssessConfig {
            map: file.map.clone(),
            max_range,
            z_range,
            max_pose_gap,
            extrinsic,
            entropy: EntropyConfig::default(),
            grid,
            skip_turning,
            roi: a.roi.as_deref().map(parse_roi).transpose()?,
            suggest: a.suggest_config(max_range, file.robot.radius, &lidar)?,
            lidar,
        };
        Ok(cfg)
    }
}

impl Settings {
    fn suggest_config(
        &self,
        max_range: f32,
        robot_radius: f32,
        lidar: &LidarConfig,
    ) -> Result<SuggestConfig> {
        let name = self.suggest_policy.as_deref().unwrap_or("nbv-rmin");
        let policy = PolicyKind::parse(name).map_err(|_| {
            Error::input(format!(
                "--suggest-policy `{name}`: allowed {}",
                PolicyKind::ALL.map(|k| k.name()).join(", ")
            ))
        })?;
        let count = self.suggest.unwrap_or(5);
        if count > 100 {
            return Err(Error::input(format!("--suggest {count}: allowed 0 ..= 100 views")));
        }
        let spacing = self.suggest_spacing.unwrap_or(3.0);
        if !(0.0..=1000.0).contains(&spacing) {
            return Err(Error::input(format!("--suggest-spacing {spacing}: allowed 0 ..= 1000 metres")));
        }
        let nbv = NbvConfig { sensor_range: max_range.max(0.5), ..NbvConfig::default() };
        Ok(SuggestConfig { policy, count, spacing, robot_radius, lidar: lidar.clone(), nbv })
    }
}

/// Where the scans come from, resolved.
enum Source {
    Files(Vec<PathBuf>, Trajectory),
    /// The bag, its cloud topic, pose source and cloud count.
    Bag(PathBuf, crate::bag::Bag, Vec<crate::bag::Topic>, (String, BagPoses, u64)),
}

/// The bag's cloud topic and pose source: the flags', else the only topic of the right type.
fn bag_topics(a: &Request, bag: &Path, topics: &[crate::bag::Topic]) -> Result<(String, BagPoses, u64)> {
    let of = |kinds: &[&str]| -> Vec<&crate::bag::Topic> {
        topics.iter().filter(|t| kinds.contains(&t.short_kind().as_str())).collect()
    };
    let only = |kinds: &[&str], flag: &str| -> Result<String> {
        match of(kinds)[..] {
            [t] => Ok(t.name.clone()),
            _ => Err(Error::input(format!(
                "{}: name the {} topic with {flag} (topics: {})",
                bag.display(),
                kinds.join(" or "),
                list_topics(topics)
            ))),
        }
    };
    let cloud = match &a.cloud_topic {
        Some(c) => c.clone(),
        None => only(&["sensor_msgs/PointCloud2"], "--cloud-topic")?,
    };
    let n = find_topic(topics, &cloud, "--cloud-topic", bag)?.count;
    let poses = match (&a.pose_topic, &a.tf) {
        (_, Some(map)) => BagPoses::Tf(map.clone()),
        (Some(p), None) => BagPoses::Topic(p.clone()),
        (None, None) => BagPoses::Topic(only(
            &["geometry_msgs/PoseStamped", "nav_msgs/Odometry"],
            "--pose-topic (or use --tf MAP_FRAME)",
        )?),
    };
    Ok((cloud, poses, n))
}
