//! The assessment of SPEC §12.4: scans and poses → the map, the viewpoint statistics, and each
//! cuboid's predicted quality, point count, MME and MPV.

use crate::bag::Topic;
use crate::cloud::{Cloud, ScanFormat};
use crate::entropy::{EntropyConfig, binned_entropy};
use crate::trajectory::{Pose, Trajectory};
use glamx::DVec3;
use std::path::{Path, PathBuf};
use sylva_core::error::{Error, Result};
use sylva_env::grid::{GridSpec, MapConfig, OccupancyMap, ScanPoint};
use sylva_env::predictor::Predictor;
use sylva_env::quality::field::CuboidField;
use sylva_env::sensor::{Lidar, LidarConfig};
use sylva_env::stats::ViewpointStats;

/// What `assess` does with the scans (SPEC §12.4); every field has a flag.
#[derive(Clone, Debug)]
pub struct AssessConfig {
    /// The map's sensor model, resolution and cuboid size (`[map]` of a `--config` file).
    pub map: MapConfig,
    /// Returns farther than this from the sensor are dropped, metres; also the range that
    /// caps a never-seen cuboid's r_min for the predictor.
    pub max_range: f32,
    /// Points outside [lo, hi] in map-frame z are dropped.
    pub z_range: Option<(f32, f32)>,
    /// A scan farther than this from every pose is skipped, seconds.
    pub max_pose_gap: f64,
    /// The sensor's pose in the body frame of the trajectory.
    pub extrinsic: Pose,
    /// MME / MPV neighbourhood.
    pub entropy: EntropyConfig,
    /// The map grid; by default the box of every origin and point, aligned to the cuboids.
    pub grid: Option<GridSpec<3>>,
    /// A scan taken while the robot turns faster than this, degrees per second, is skipped
    /// (thesis §3.2.2: orientation errors are largest while turning).
    pub skip_turning: Option<f64>,
    /// Only the cuboids whose centre lies in this ground box `[x0, y0, x1, y1]` (map frame,
    /// metres) are reported, summed and correlated; the map is built from every scan.
    pub roi: Option<[f32; 4]>,
    /// The lidar that took the scans: with `max_range_clears`, the no-return entries of its
    /// organized clouds are clearing rays along its beams (SPEC §12.3).
    pub lidar: LidarConfig,
    /// The views to suggest (SPEC §12.7).
    pub suggest: crate::suggest::SuggestConfig,
}

/// A scan that was not integrated, and why.
#[derive(Clone, Debug, PartialEq)]
pub struct Skipped {
    /// The file's name.
    pub file: String,
    /// Why (one line).
    pub why: String,
}

/// Counts of what the scans held and what was dropped.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Counts {
    /// Scans integrated.
    pub scans: usize,
    /// Points integrated.
    pub points: usize,
    /// Non-finite entries of unorganized clouds.
    pub non_finite: usize,
    /// Entries at the origin of unorganized clouds, and no-return entries of organized ones.
    pub no_return: usize,
    /// Returns beyond `max_range`.
    pub beyond_range: usize,
    /// Points outside `z_range`.
    pub outside_z: usize,
    /// Points outside the map grid (`--grid` only; their rays are integrated inside it).
    pub outside_grid: usize,
    /// No-return entries integrated as clearing rays (a `max_range_clears` lidar).
    pub clearing: usize,
}

/// Per cuboid of the statistics grid (C order): what `quality.csv` holds.
#[derive(Clone, Debug, PartialEq)]
pub struct CuboidRow {
    /// Cuboid index.
    pub ijk: [usize; 3],
    /// Centre, map frame, metres.
    pub centre: [f32; 3],
    /// Whether a ray crossed it (n_obs > 0).
    pub observed: bool,
    /// Map points inside it.
    pub n_points: usize,
    /// The predictor's estimate (SPEC §8); None where not observed.
    pub predicted: Option<f32>,
    /// Mean entropy of its points (SPEC §12.2); None where none has one.
    pub mme: Option<f64>,
    /// Mean plane variance of its points; None where none has one.
    pub mpv: Option<f64>,
}

/// The result: the map, the statistics and the per-cuboid table.
pub struct Assessment {
    /// The occupancy map (SPEC §3).
    pub map: OccupancyMap<3>,
    /// The viewpoint statistics (SPEC §7), one cell per cuboid.
    pub stats: ViewpointStats<3>,
    /// One row per cuboid (in the region of interest, if one is given), C order.
    pub cuboids: Vec<CuboidRow>,
    /// The predicted quality of every cuboid (the `predicted` column as a field).
    pub predicted: CuboidField<3>,
    /// The sensor origin of every integrated scan, in order.
    pub origins: Vec<[f32; 3]>,
    /// The map's MME and MPV over all its points.
    pub mme: Option<f64>,
    /// See `mme`.
    pub mpv: Option<f64>,
    /// The predicted Q: the mean predicted quality of the observed cuboids of `cuboids`.
    pub predicted_q: Option<f64>,
    /// What was read and dropped.
    pub counts: Counts,
    /// Scans not integrated.
    pub skipped: Vec<Skipped>,
    /// How scan times were found (`file stamps`, `file names`, `order`).
    pub timing: &'static str,
    /// Seconds per phase: read, place, map, stats, entropy, predictor, cuboids.
    pub seconds: Vec<(&'static str, f64)>,
}

/// The scan files of `dir` (known extensions), sorted by name.
pub fn scan_files(dir: &Path, format: Option<ScanFormat>) -> Result<Vec<PathBuf>> {
    let rd = std::fs::read_dir(dir).map_err(|e| Error::user_io(dir, e))?;
    let mut files: Vec<PathBuf> = rd
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file() && ScanFormat::of(p).is_some_and(|f| format.is_none_or(|g| g == f)))
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(Error::input(format!(
            "--scans {}: no scan files (.pcd, .ply, .las, .laz, .npy) in the folder",
            dir.display()
        )));
    }
    Ok(files)
}

/// A time in a file name: a stem of digits with a decimal point is seconds
/// (`1629212345.123456`), one of more than 15 digits nanoseconds (a ROS stamp,
/// `1629212345123456789`), one of 9 to 15 digits whole seconds; a shorter number is an index
/// (`000012`), not a time.
pub fn time_of_name(path: &Path) -> Option<f64> {
    let stem = path.file_stem()?.to_str()?;
    let (int, frac) = stem.split_once('.').unwrap_or((stem, ""));
    let digits = |s: &str| s.bytes().all(|b| b.is_ascii_digit());
    if int.is_empty() || !digits(int) || !digits(frac) {
        return None;
    }
    match (int.len(), frac.is_empty()) {
        (16.., true) => stem.parse::<u64>().ok().map(|ns| ns as f64 * 1e-9),
        (9.., true) | (_, false) => stem.parse::<f64>().ok(),
        _ => None,
    }
}

/// Read every scan, place it with its pose, and build the map, the statistics and the table.
pub fn assess(
    files: &[PathBuf],
    traj: &Trajectory,
    cfg: &AssessConfig,
    predictor: &Predictor,
) -> Result<Assessment> {
    let mut seconds = Vec::new();
    let mut clock = std::time::Instant::now();
    let mut lap = |name: &'static str, seconds: &mut Vec<(&'static str, f64)>| {
        seconds.push((name, clock.elapsed().as_secs_f64()));
        clock = std::time::Instant::now();
    };
    let mut clouds = Vec::with_capacity(files.len());
    for f in files {
        clouds.push(Cloud::read(f, None)?);
    }
    lap("read", &mut seconds);
    // Scan times: the files' stamps, else their names, else by order.
    let stamps: Option<Vec<f64>> = clouds.iter().map(|c| c.stamp).collect();
    let names: Option<Vec<f64>> = files.iter().map(|f| time_of_name(f)).collect();
    let by_order = traj.poses.len() == files.len();
    if cfg.skip_turning.is_some() && traj.times.is_none() {
        return Err(Error::input(
            "--skip-turning needs pose times to measure turning (TUM or CSV poses, not KITTI)",
        ));
    }
    let (times, timing) = match (stamps, names, &traj.times) {
        (Some(t), _, Some(_)) => (Some(t), "file stamps"),
        (_, Some(t), Some(_)) => (Some(t), "file names"),
        _ if by_order => (None, "order"),
        _ => {
            return Err(Error::input(format!(
                "cannot tell the scans' times: {} scans, {} poses{}; give the scans time stamps (LAS) or times as file names (e.g. 1629212345.123456.pcd), or as many poses as scans",
                files.len(),
                traj.poses.len(),
                if traj.times.is_none() { " without times (KITTI)" } else { "" }
            )));
        }
    };
    let mut skipped = Vec::new();
    let mut counts = Counts::default();
    let mut placed: Vec<Placed> = Vec::new();
    let clearing = Clearing::of(cfg);
    let name = |f: &PathBuf| f.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    for (k, (f, cloud)) in files.iter().zip(&clouds).enumerate() {
        let body = match &times {
            Some(t) => match traj.at(t[k], cfg.max_pose_gap) {
                Some(p) => p,
                None => {
                    skipped.push(Skipped {
                        file: name(f),
                        why: format!("no pose within {} s of its time {}", cfg.max_pose_gap, t[k]),
                    });
                    continue;
                }
            },
            None => traj.poses[k],
        };
        // A scan taken by order is at its pose's time.
        let t_scan = times.as_ref().map(|t| t[k]).or_else(|| traj.times.as_ref().map(|t| t[k]));
        if let (Some(limit), Some(t)) = (cfg.skip_turning, t_scan)
            && let Some(rate) = traj.turn_rate(t).filter(|&r| r > limit)
        {
            skipped.push(Skipped {
                file: name(f),
                why: format!("taken while turning at {rate:.1}°/s (--skip-turning {limit})"),
            });
            continue;
        }
        placed.push(place(
            cloud,
            &body.compose(&cfg.extrinsic),
            cfg,
            clearing.as_ref(),
            &mut counts,
            &name(f),
        )?);
    }
    lap("place", &mut seconds);
    build(placed, skipped, counts, timing, seconds, cfg, predictor)
}

/// One scan placed in the map frame.
struct Placed {
    /// The sensor's origin.
    origin: [f32; 3],
    /// The returns kept by the filters.
    points: Vec<[f32; 3]>,
    /// The ends of the clearing rays (misses all the way).
    clearing: Vec<[f32; 3]>,
}

/// The beams of a `max_range_clears` lidar: the direction of each organized entry.
struct Clearing {
    dirs: Vec<[f32; 3]>,
    width: usize,
    height: usize,
    /// The clearing rays' length: the lidar's range, at most `max_range`.
    range: f32,
    name: String,
}

impl Clearing {
    fn of(cfg: &AssessConfig) -> Option<Clearing> {
        let l = &cfg.lidar;
        l.max_range_clears.then(|| Clearing {
            dirs: Lidar::new(l.clone()).dirs().to_vec(),
            width: l.azimuth_samples,
            height: l.channels,
            range: l.max_range.min(cfg.max_range),
            name: l.name.clone(),
        })
    }
}

/// A cloud (sensor frame) placed in the map frame by the sensor's `pose`, with the range and
/// height filters; what they dropped is counted. With `clearing`, an organized cloud's
/// no-return entries become clearing rays along the lidar's beams (an organized cloud of
/// another shape is an error naming `scan`).
fn place(
    cloud: &Cloud,
    pose: &Pose,
    cfg: &AssessConfig,
    clearing: Option<&Clearing>,
    counts: &mut Counts,
    scan: &str,
) -> Result<Placed> {
    let origin = pose.t.as_vec3().to_array();
    counts.non_finite += cloud.non_finite;
    counts.no_return += cloud.at_origin + cloud.organized.as_ref().map_or(0, |o| o.no_return.len());
    let in_z = |q: &[f32; 3]| cfg.z_range.is_none_or(|(lo, hi)| (lo..=hi).contains(&q[2]));
    let mut points = Vec::with_capacity(cloud.points.len());
    for p in &cloud.points {
        let ps = DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64);
        if ps.length() > cfg.max_range as f64 {
            counts.beyond_range += 1;
            continue;
        }
        let q = pose.apply(ps).as_vec3().to_array();
        if !in_z(&q) {
            counts.outside_z += 1;
            continue;
        }
        points.push(q);
    }
    // The filters can drop most of a scan; the map keeps only what is left.
    points.shrink_to_fit();
    let mut ends = Vec::new();
    if let (Some(c), Some(o)) = (clearing, &cloud.organized) {
        if (o.width, o.height) != (c.width, c.height) {
            return Err(Error::input(format!(
                "{scan}: an organized cloud of {} rows × {} columns, but --lidar {} has {} × {} beams",
                o.height, o.width, c.name, c.height, c.width
            )));
        }
        for &i in &o.no_return {
            let d = c.dirs[i as usize];
            let ps = DVec3::new(d[0] as f64, d[1] as f64, d[2] as f64) * c.range as f64;
            let q = pose.apply(ps).as_vec3().to_array();
            // Like a return, a ray ending outside the height band is left out.
            if in_z(&q) {
                ends.push(q);
            }
        }
        counts.clearing += ends.len();
    }
    Ok(Placed { origin, points, clearing: ends })
}

/// The map, the statistics and the table from the placed scans.
fn build(
    placed: Vec<Placed>,
    skipped: Vec<Skipped>,
    mut counts: Counts,
    timing: &'static str,
    mut seconds: Vec<(&'static str, f64)>,
    cfg: &AssessConfig,
    predictor: &Predictor,
) -> Result<Assessment> {
    let mut clock = std::time::Instant::now();
    let mut lap = |name: &'static str, seconds: &mut Vec<(&'static str, f64)>| {
        seconds.push((name, clock.elapsed().as_secs_f64()));
        clock = std::time::Instant::now();
    };
    if placed.is_empty() {
        return Err(Error::input(format!(
            "no scan could be placed ({} skipped; first: {} — {})",
            skipped.len(),
            skipped.first().map_or("", |s| s.file.as_str()),
            skipped.first().map_or("", |s| s.why.as_str())
        )));
    }
    let cub = cfg.map.cuboid_size();
    let spec = match cfg.grid {
        Some(g) => g,
        None => {
            let mut lo = [f32::INFINITY; 3];
            let mut hi = [f32::NEG_INFINITY; 3];
            // The clearing rays' ends do not widen the box: they mark nothing occupied.
            for pl in &placed {
                for p in std::iter::once(&pl.origin).chain(&pl.points) {
                    for a in 0..3 {
                        lo[a] = lo[a].min(p[a]);
                        hi[a] = hi[a].max(p[a]);
                    }
                }
            }
            // hi + res: a point exactly on a cuboid boundary still gets its own voxel.
            GridSpec::covering(lo, hi.map(|v| v + cfg.map.res), cfg.map.res, cub)
        }
    };
    // A point outside the grid still clears the voxels its ray crosses inside it (the map and
    // the statistics clip rays), as in `simulate`; it is counted.
    counts.outside_grid =
        placed.iter().map(|pl| pl.points.iter().filter(|p| spec.index_of(**p).is_none()).count()).sum();
    let n = cfg.map.cuboid;
    let sspec = GridSpec::new(spec.origin, cub, spec.shape.map(|s| s / n));
    let mut map = OccupancyMap::new(spec, &cfg.map);
    let mut stats = ViewpointStats::new(sspec, cfg.map.rays_per_task);
    let mut sp = Vec::new();
    let (mut map_s, mut stats_s) = (0.0, 0.0);
    for pl in &placed {
        sp.clear();
        sp.extend(pl.points.iter().map(|&p| ScanPoint { p, ground: p[2] < cfg.map.ground_filter_z }));
        // A clearing ray is flagged like a ground return: misses only (as `simulate` has it).
        sp.extend(pl.clearing.iter().map(|&p| ScanPoint { p, ground: true }));
        let t = std::time::Instant::now();
        map.integrate(pl.origin, &sp);
        map_s += t.elapsed().as_secs_f64();
        let t = std::time::Instant::now();
        stats.integrate(pl.origin, &sp);
        stats_s += t.elapsed().as_secs_f64();
        counts.scans += 1;
        counts.points += pl.points.len();
    }
    // One pass builds each scan's points once for both; `lap` restarts the clock, the two
    // phases' own times replace its total.
    lap("map", &mut seconds);
    *seconds.last_mut().expect("a lap was taken") = ("map", map_s);
    seconds.push(("stats", stats_s));
    let origins: Vec<[f32; 3]> = placed.iter().map(|pl| pl.origin).collect();
    // One contiguous cloud for the neighbour search, each scan freed once copied.
    let mut cloud: Vec<[f32; 3]> = Vec::with_capacity(counts.points);
    for pl in placed {
        cloud.extend_from_slice(&pl.points);
    }
    let pe = binned_entropy(&mut cloud, &cfg.entropy, sspec.len(), |p| sspec.index_of(*p));
    drop(cloud);
    lap("entropy", &mut seconds);
    let field = CuboidField::predicted(&stats, &map, predictor, cfg.map.display_threshold, cfg.max_range);
    lap("predictor", &mut seconds);
    let in_roi =
        |c: [f32; 3]| cfg.roi.is_none_or(|r| c[0] >= r[0] && c[0] < r[2] && c[1] >= r[1] && c[1] < r[3]);
    let cuboids: Vec<CuboidRow> = (0..sspec.len())
        .filter(|&i| in_roi(sspec.centre(sspec.unlinear(i))))
        .map(|i| {
            let ijk = sspec.unlinear(i);
            let a = &pe.bins[i];
            CuboidRow {
                ijk,
                centre: sspec.centre(ijk),
                observed: stats.get(i).n_obs > 0,
                n_points: a.points,
                predicted: field.values[i],
                mme: a.mme(),
                mpv: a.mpv(),
            }
        })
        .collect();
    lap("cuboids", &mut seconds);
    let pred: Vec<f64> = cuboids.iter().filter_map(|c| c.predicted).map(|v| v as f64).collect();
    let predicted_q = (!pred.is_empty()).then(|| pred.iter().sum::<f64>() / pred.len() as f64);
    Ok(Assessment {
        map,
        stats,
        cuboids,
        predicted: field,
        origins,
        mme: pe.total.mme(),
        mpv: pe.total.mpv(),
        predicted_q,
        counts,
        skipped,
        timing,
        seconds,
    })
}

/// A grid.json (`simulate`, `assess`): the grid and its voxels per cuboid side; `--grid` in
/// its messages.
pub fn read_grid(path: &Path) -> Result<(GridSpec<3>, usize)> {
    let with_flag = |e: Error| Error::input(format!("--grid {e}"));
    let (o, res, sh, cub) = sylva_env::mapfiles::read_grid_any(path).map_err(with_flag)?;
    if o.len() != 3 {
        return Err(Error::input(format!(
            "--grid {}: expected a 3D grid.json (origin, res, shape and cuboid)",
            path.display()
        )));
    }
    Ok((GridSpec::new([o[0], o[1], o[2]], res, [sh[0], sh[1], sh[2]]), cub))
}

/// Where a bag's sensor poses come from.
#[derive(Clone, Debug, PartialEq)]
pub enum BagPoses {
    /// A `geometry_msgs/PoseStamped` or `nav_msgs/Odometry` topic: the body's poses (the
    /// extrinsic places the sensor on the body).
    Topic(String),
    /// The `/tf` and `/tf_static` chain from this map frame to each cloud's frame.
    Tf(String),
}

/// The bag's topic named `name` (by name), or an error listing the bag's topics.
pub fn find_topic<'a>(topics: &'a [Topic], name: &str, flag: &str, bag: &Path) -> Result<&'a Topic> {
    topics.iter().find(|t| t.name == name).ok_or_else(|| {
        Error::input(format!("{flag} {name}: not in {} (topics: {})", bag.display(), list_topics(topics)))
    })
}

/// `name (type, count)` for each topic, for messages.
pub fn list_topics(topics: &[Topic]) -> String {
    topics
        .iter()
        .map(|t| format!("{} ({}, {})", t.name, t.short_kind(), t.count))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The assessment of a ROS bag (SPEC §12.6): clouds from `cloud_topic`, placed with `poses`,
/// each at its header stamp; `topics` are `bag.topics()` (read once by the caller). Two passes
/// over the bag, poses first; only the placed points are kept, so memory holds the map's points,
/// not the bag.
pub fn assess_bag(
    bag: &crate::bag::Bag,
    topics: &[Topic],
    path: &Path,
    cloud_topic: &str,
    poses: &BagPoses,
    cfg: &AssessConfig,
    predictor: &Predictor,
) -> Result<Assessment> {
    use crate::bag::{tf::TfTree, wire};
    let t0 = std::time::Instant::now();
    let cloud = find_topic(topics, cloud_topic, "--cloud-topic", path)?;
    if cloud.short_kind() != "sensor_msgs/PointCloud2" {
        return Err(Error::input(format!(
            "--cloud-topic {cloud_topic}: a {} topic; expected sensor_msgs/PointCloud2",
            cloud.short_kind()
        )));
    }
    let bad = |topic: &str, k: usize, e: String| {
        Error::input(format!("--bag {}: {topic} message {k}: {e}", path.display()))
    };
    let mut traj = None;
    let mut tree = TfTree::default();
    match poses {
        BagPoses::Topic(name) => {
            let t = find_topic(topics, name, "--pose-topic", path)?;
            let odometry = match t.short_kind().as_str() {
                "geometry_msgs/PoseStamped" => false,
                "nav_msgs/Odometry" => true,
                k => {
                    return Err(Error::input(format!(
                        "--pose-topic {name}: a {k} topic; expected geometry_msgs/PoseStamped or nav_msgs/Odometry"
                    )));
                }
            };
            let mut stamped: Vec<(f64, Pose)> = Vec::new();
            bag.each(&[name.as_str()], &mut |m| {
                let r = if odometry {
                    wire::odometry(m.data, m.wire)
                } else {
                    wire::pose_stamped(m.data, m.wire)
                };
                let (h, p) = r.map_err(|e| bad(m.topic, stamped.len(), e))?;
                stamped.push((h.stamp, p));
                Ok(())
            })?;
            traj = Some(Trajectory::from_stamped(stamped).ok_or_else(|| {
                Error::input(format!("--pose-topic {name}: no poses in {}", path.display()))
            })?);
        }
        BagPoses::Tf(_) => {
            let names: Vec<&str> =
                ["/tf", "/tf_static"].into_iter().filter(|n| topics.iter().any(|t| t.name == *n)).collect();
            if names.is_empty() {
                return Err(Error::input(format!(
                    "--tf: {} has no /tf or /tf_static topic (topics: {})",
                    path.display(),
                    list_topics(topics)
                )));
            }
            let mut k = 0;
            bag.each(&names, &mut |m| {
                for t in wire::tf_message(m.data, m.wire).map_err(|e| bad(m.topic, k, e))? {
                    tree.add(t, m.topic == "/tf_static");
                }
                k += 1;
                Ok(())
            })?;
            tree.finish();
        }
    }
    let mut seconds = vec![("poses", t0.elapsed().as_secs_f64())];
    let t1 = std::time::Instant::now();
    let mut placed = Vec::new();
    let mut skipped = Vec::new();
    let mut counts = Counts::default();
    let clearing = Clearing::of(cfg);
    let mut k = 0usize;
    let gap = cfg.max_pose_gap;
    bag.each(&[cloud_topic], &mut |m| {
        let (h, c) = wire::point_cloud2(m.data, m.wire).map_err(|e| bad(m.topic, k, e))?;
        let name = format!("{cloud_topic} #{k} ({:.3} s)", h.stamp);
        k += 1;
        let at = |t: f64| -> Result<Option<Pose>> {
            match (poses, &traj) {
                (BagPoses::Topic(_), Some(tr)) => Ok(tr.at(t, gap).map(|b| b.compose(&cfg.extrinsic))),
                (BagPoses::Tf(map), _) => {
                    let p = tree
                        .pose(map, &h.frame_id, t, gap)
                        .map_err(|e| Error::input(format!("--tf {map}: {e}")))?;
                    Ok(p.map(|s| s.compose(&cfg.extrinsic)))
                }
                _ => unreachable!("a trajectory is read for a pose topic"),
            }
        };
        let Some(pose) = at(h.stamp)? else {
            skipped.push(Skipped { file: name, why: format!("no pose within {gap} s of its stamp") });
            return Ok(());
        };
        if let Some(limit) = cfg.skip_turning {
            let rate = match (at(h.stamp - 0.1)?, at(h.stamp + 0.1)?) {
                (Some(a), Some(b)) => Some(crate::trajectory::heading_rate(&a, &b, 0.2)),
                _ => traj.as_ref().and_then(|t| t.turn_rate(h.stamp)),
            };
            if let Some(rate) = rate.filter(|&r| r > limit) {
                skipped.push(Skipped {
                    file: name,
                    why: format!("taken while turning at {rate:.1}°/s (--skip-turning {limit})"),
                });
                return Ok(());
            }
        }
        placed.push(place(&c, &pose, cfg, clearing.as_ref(), &mut counts, &name)?);
        Ok(())
    })?;
    seconds.push(("read and place", t1.elapsed().as_secs_f64()));
    build(placed, skipped, counts, "message stamps", seconds, cfg, predictor)
}
