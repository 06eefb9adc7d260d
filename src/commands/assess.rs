//! `sylva assess`: a real map's quality per cuboid from the robot's scans and poses (SPEC §12).

use super::*;
use crate::cli::AssessArgs;
use std::io::Write;
use std::path::Path;
use sylva_assess::entropy::EntropyConfig;
use sylva_assess::pipeline::{AssessConfig, Assessment, BagPoses, assess as run, scan_files};
use sylva_assess::preset::AssessPreset;
use sylva_assess::reference::{Measured, parse_transform};
use sylva_assess::trajectory::{Pose, PoseFormat, Trajectory};
use sylva_env::io::{OutDir, write_atomic, write_json, write_npy_iter};
use sylva_env::predictor::Predictor;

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
fn settings(a: &AssessArgs) -> Result<AssessConfig> {
    use sylva_env::config::Validate;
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
            let (spec, cub) = sylva_assess::pipeline::read_grid(g)?;
            file.map.res = spec.res;
            file.map.cuboid = cub;
            Some(spec)
        }
        None => None,
    };
    file.map.validate("flags").map_err(|e| {
        Error::input(e.to_string().replace("flags: `res`", "--res").replace("flags: `cuboid`", "--cuboid"))
    })?;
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
    };
    Ok(cfg)
}

/// Where the scans come from.
enum Source {
    Files(Vec<std::path::PathBuf>, Trajectory),
    /// The bag, its cloud topic, pose source and cloud count.
    Bag(std::path::PathBuf, (String, BagPoses, u64)),
}

/// The bag's cloud topic and pose source: the flags', else the only topic of the right type.
fn bag_topics(a: &AssessArgs, bag: &Path) -> Result<(String, BagPoses, u64)> {
    use sylva_assess::pipeline::{find_topic, list_topics};
    let topics = sylva_assess::bag::Bag::open(bag)?.topics()?;
    let of = |kinds: &[&str]| -> Vec<&sylva_assess::bag::Topic> {
        topics.iter().filter(|t| kinds.contains(&t.short_kind().as_str())).collect()
    };
    let only = |kinds: &[&str], flag: &str| -> Result<String> {
        match of(kinds)[..] {
            [t] => Ok(t.name.clone()),
            _ => Err(Error::input(format!(
                "{}: name the {} topic with {flag} (topics: {})",
                bag.display(),
                kinds.join(" or "),
                list_topics(&topics)
            ))),
        }
    };
    let cloud = match &a.cloud_topic {
        Some(c) => c.clone(),
        None => only(&["sensor_msgs/PointCloud2"], "--cloud-topic")?,
    };
    let n = find_topic(&topics, &cloud, "--cloud-topic", bag)?.count;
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

pub(super) fn assess(a: AssessArgs) -> Result<()> {
    let format = a.pose_format.as_deref().map(PoseFormat::from_name).transpose()?;
    let cfg = settings(&a)?;
    let transform = a.reference_transform.as_deref().map(parse_transform).transpose()?;
    if a.list {
        let bag = a.bag.as_ref().expect("clap: --list requires --bag");
        let topics = sylva_assess::bag::Bag::open(bag)?.topics()?;
        println!("topic\ttype\tmessages");
        for t in &topics {
            println!("{}\t{}\t{}", t.name, t.kind, t.count);
        }
        return Ok(());
    }
    let out_path = a.out.clone().expect("clap: --out is required without --list");
    let source = match &a.bag {
        Some(bag) => Source::Bag(bag.clone(), bag_topics(&a, bag)?),
        None => {
            let (scans, poses) = (a.scans.clone().expect("clap"), a.poses.clone().expect("clap"));
            let files = scan_files(&scans, None)?;
            let traj = Trajectory::read(&poses, format)?;
            Source::Files(files, traj)
        }
    };
    // The reference is read before anything is written, so a bad one leaves nothing behind.
    let reference = match &a.reference {
        Some(path) => {
            let mut points = sylva_assess::cloud::Cloud::read(path, None)?.points;
            if let Some(m) = &transform {
                sylva_assess::reference::transform(&mut points, m);
            }
            Some((path, points))
        }
        None => None,
    };
    let t = std::time::Instant::now();
    let predictor = Predictor::builtin(3);
    let (r, total, line) = match &source {
        Source::Files(files, traj) => (
            run(files, traj, &cfg, &predictor)?,
            files.len(),
            format!(
                "Scans: {} ({} files), poses: {}",
                a.scans.as_ref().expect("clap").display(),
                files.len(),
                a.poses.as_ref().expect("clap").display()
            ),
        ),
        Source::Bag(bag, (cloud, poses, n)) => (
            sylva_assess::pipeline::assess_bag(bag, cloud, poses, &cfg, &predictor)?,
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
        Some((path, points)) => Some(sylva_assess::reference::measure(
            &r,
            points,
            cfg.map.ground_filter_z,
            &sylva_env::quality::QualityConfig::default(),
            &path.display().to_string(),
        )?),
        None => None,
    };
    let secs = t.elapsed().as_secs_f64();
    let out = OutDir::create(&out_path, false)?;
    let dir = &out.tmp;
    let spec = r.map.spec;
    write_npy_iter(&dir.join("map.npy"), &spec.shape, r.map.probabilities_iter())?;
    write_json(&dir.join("grid.json"), &crate::export::grid_json(&spec, cfg.map.cuboid))?;
    crate::export::write_stats_csv(&dir.join("stats.csv"), &r.stats, cfg.max_range)?;
    write_quality_csv(&dir.join("quality.csv"), &r, measured.as_ref())?;
    if let Some(m) = &measured {
        write_npy_iter(&dir.join("reference.npy"), &spec.shape, m.raster.gt.data.iter().map(|&v| v as u8))?;
        write_json(&dir.join("measured.json"), &measured_json(m))?;
    }
    write_report(&dir.join("report.md"), &a, &line, &cfg, &r, measured.as_ref(), total, secs)?;
    write_views(dir, &r, &cfg.map)?;
    let dest = out.commit()?;
    println!(
        "{} of {} scans, {} points, predicted Q {}{} -> {}",
        r.counts.scans,
        total,
        r.counts.points,
        r.predicted_q.map_or("–".into(), |q| format!("{q:.4}")),
        measured.as_ref().map_or(String::new(), |m| format!(", measured Q {:.4}", m.summary.q)),
        dest.display()
    );
    Ok(())
}

fn opt<T: std::fmt::Display>(v: Option<T>) -> String {
    v.map_or(String::new(), |v| v.to_string())
}

/// quality.csv: one row per cuboid of the statistics grid (C order); with a reference, its
/// measured metrics and term of Q after the estimates (empty outside the reference's box).
fn write_quality_csv(path: &Path, r: &Assessment, measured: Option<&Measured>) -> Result<()> {
    use sylva_env::quality::Metrics;
    write_atomic(path, |w| {
        write!(w, "i,j,k,x,y,z,observed,n_points,predicted,mme,mpv")?;
        if measured.is_some() {
            write!(w, ",gt_occupied,{},q_term", Metrics::NAMES.join(","))?;
        }
        writeln!(w)?;
        for (row, c) in r.cuboids.iter().enumerate() {
            write!(
                w,
                "{},{},{},{},{},{},{},{},{},{},{}",
                c.ijk[0],
                c.ijk[1],
                c.ijk[2],
                sylva_env::grid::decimal_f64(c.centre[0]),
                sylva_env::grid::decimal_f64(c.centre[1]),
                sylva_env::grid::decimal_f64(c.centre[2]),
                c.observed as u8,
                c.n_points,
                opt(c.predicted.map(|v| format!("{v:.6}"))),
                opt(c.mme.map(|v| format!("{v:.6}"))),
                opt(c.mpv.map(|v| format!("{v:.8}"))),
            )?;
            if let Some(m) = measured {
                match &m.cuboids[row] {
                    Some(q) => {
                        let vals: Vec<String> = q.metrics.values().iter().map(|v| opt(*v)).collect();
                        write!(w, ",{},{},{}", q.gt_occupied as u8, vals.join(","), opt(q.q_term))?;
                    }
                    None => write!(w, "{}", ",".repeat(Metrics::NAMES.len() + 2))?,
                }
            }
            writeln!(w)?;
        }
        Ok(())
    })
}

#[allow(clippy::too_many_arguments)]
fn write_report(
    path: &Path,
    a: &AssessArgs,
    source: &str,
    cfg: &AssessConfig,
    r: &Assessment,
    measured: Option<&Measured>,
    files: usize,
    secs: f64,
) -> Result<()> {
    let c = &r.counts;
    let spec = r.map.spec;
    let top = spec.shape.map(|s| s as f32 * spec.res);
    let observed: Vec<&sylva_assess::pipeline::CuboidRow> =
        r.cuboids.iter().filter(|c| c.predicted.is_some()).collect();
    let mut worst = observed.clone();
    worst.sort_by(|x, y| x.predicted.partial_cmp(&y.predicted).unwrap().then(x.ijk.cmp(&y.ijk)));
    let mut hist = [0usize; 10];
    for o in &observed {
        hist[((o.predicted.unwrap() * 10.0) as usize).min(9)] += 1;
    }
    write_atomic(path, |w| {
        writeln!(w, "# Map assessment\n")?;
        writeln!(w, "{source}; scan times from {}.\n", r.timing)?;
        writeln!(w, "| | |\n|---|---|")?;
        writeln!(w, "| scans integrated | {} of {files} |", c.scans)?;
        writeln!(w, "| points integrated | {} |", c.points)?;
        writeln!(
            w,
            "| dropped: not finite / no return / beyond {} m / outside z / outside the grid | {} / {} / {} / {} / {} |",
            cfg.max_range, c.non_finite, c.no_return, c.beyond_range, c.outside_z, c.outside_grid
        )?;
        writeln!(
            w,
            "| settings | {}max range {} m, z {}, {}, {} m voxels, {} m cuboids{} |",
            a.preset.as_ref().map_or(String::new(), |p| format!("preset {p}: ")),
            cfg.max_range,
            cfg.z_range.map_or("not limited".into(), |(lo, hi)| format!("{lo}–{hi} m")),
            cfg.skip_turning.map_or("every scan kept while turning".into(), |v| format!(
                "scans turning > {v}°/s skipped"
            )),
            cfg.map.res,
            cfg.map.cuboid_size(),
            cfg.roi.map_or(String::new(), |b| format!(
                ", cuboids in x {}–{}, y {}–{} m",
                b[0], b[2], b[1], b[3]
            ))
        )?;
        writeln!(
            w,
            "| map | origin ({}, {}, {}) m, {} × {} × {} m, {} m voxels |",
            spec.origin[0], spec.origin[1], spec.origin[2], top[0], top[1], top[2], spec.res
        )?;
        writeln!(w, "| observed cuboids | {} of {} |", observed.len(), r.cuboids.len())?;
        writeln!(
            w,
            "| predicted Q (mean over observed cuboids) | {} |",
            r.predicted_q.map_or("–".into(), |q| format!("{q:.4}"))
        )?;
        writeln!(
            w,
            "| MME / MPV (all points) | {} / {} |",
            r.mme.map_or("–".into(), |v| format!("{v:.4}")),
            r.mpv.map_or("–".into(), |v| format!("{v:.3e}"))
        )?;
        let phases: Vec<String> = r.seconds.iter().map(|(k, v)| format!("{k} {v:.1}")).collect();
        writeln!(w, "| time | {secs:.1} s ({} s) |\n", phases.join(", "))?;
        if !r.skipped.is_empty() {
            writeln!(w, "## Skipped scans ({})\n", r.skipped.len())?;
            for s in r.skipped.iter().take(20) {
                writeln!(w, "- {}: {}", s.file, s.why)?;
            }
            writeln!(w)?;
        }
        if let Some(m) = measured {
            write_measured(w, a, m)?;
        }
        writeln!(w, "## Predicted quality of the observed cuboids\n")?;
        writeln!(w, "| predicted | cuboids |\n|---|---|")?;
        for (k, n) in hist.iter().enumerate() {
            writeln!(w, "| {:.1}–{:.1} | {n} |", k as f32 / 10.0, (k + 1) as f32 / 10.0)?;
        }
        writeln!(w, "\n## The worst cuboids\n")?;
        writeln!(w, "| i, j, k | centre (m) | predicted | points | MME | MPV |\n|---|---|---|---|---|---|")?;
        for o in worst.iter().take(10) {
            writeln!(
                w,
                "| {}, {}, {} | ({:.1}, {:.1}, {:.1}) | {:.3} | {} | {} | {} |",
                o.ijk[0],
                o.ijk[1],
                o.ijk[2],
                o.centre[0],
                o.centre[1],
                o.centre[2],
                o.predicted.unwrap(),
                o.n_points,
                o.mme.map_or("–".into(), |v| format!("{v:.3}")),
                o.mpv.map_or("–".into(), |v| format!("{v:.2e}"))
            )?;
        }
        Ok(())
    })
}

/// measured.json: report.md's section on the reference, for scripts.
fn measured_json(m: &Measured) -> serde_json::Value {
    let num = |v: f64| if v.is_finite() { serde_json::json!(v) } else { serde_json::Value::Null };
    let rho: Vec<serde_json::Value> = m
        .rho
        .iter()
        .map(|r| {
            serde_json::json!({
                "set": r.set.name(),
                "estimate": r.estimate,
                "rho": num(r.rho),
                "n": r.n,
                "predicted_same": r.predicted_same.map(num),
                "difference_95": r.difference.map(|(lo, hi)| [num(lo), num(hi)]),
            })
        })
        .collect();
    let ra = &m.raster;
    serde_json::json!({
        "summary": m.summary,
        "rho": rho,
        "reference": {"points": ra.points, "rasterized": ra.inside, "outside": ra.outside, "below_ground_filter": ra.ground},
    })
}

/// report.md's section on the reference: what rasterizing it did, the measured Q, and the rank
/// correlations of the estimates with the measured terms.
fn write_measured(w: &mut dyn Write, a: &AssessArgs, m: &Measured) -> std::io::Result<()> {
    let ra = &m.raster;
    let s = &m.summary;
    writeln!(w, "## Measured against the reference\n")?;
    writeln!(
        w,
        "Reference: {}{}; {} points, {} rasterized into the map's voxels (reference.npy), {} outside the map, {} below the ground filter. Cuboids measured: the {} in the box of the rasterized points, ({:.1}, {:.1}, {:.1})–({:.1}, {:.1}, {:.1}) m.\n",
        a.reference.as_ref().map_or(String::new(), |p| p.display().to_string()),
        if a.reference_transform.is_some() { " (with --reference-transform)" } else { "" },
        ra.points,
        ra.inside,
        ra.outside,
        ra.ground,
        s.cuboids,
        ra.lo[0],
        ra.lo[1],
        ra.lo[2],
        ra.hi[0],
        ra.hi[1],
        ra.hi[2]
    )?;
    writeln!(w, "| | |\n|---|---|")?;
    writeln!(w, "| measured Q (eq 6.5, observed cuboids) | {:.4} over {} |", s.q, s.observed)?;
    writeln!(w, "| occupied part (mean COV) | {:.4} over {} |", s.q_occ, s.n_occ)?;
    writeln!(w, "| empty part (mean 1 − L1/N) | {:.4} over {} |", s.q_empty, s.n_empty)?;
    writeln!(w, "| Q_AHD / Q_all | {:.4} / {:.4} |\n", s.q_ahd, s.q_all)?;
    writeln!(
        w,
        "Spearman ρ of each no-ground-truth estimate with the measured term of Q (higher is better for each):\n"
    )?;
    writeln!(
        w,
        "| cuboids | estimate | ρ | n | predicted's ρ on the same cuboids | difference, 95 % interval | the predictor is |\n|---|---|---|---|---|---|---|"
    )?;
    let fmt = |v: f64| if v.is_nan() { "–".to_string() } else { format!("{v:+.3}") };
    for r in &m.rho {
        let set = if r.set == sylva_env::quality::Set::Occ { "occupied" } else { "empty" };
        let same = r.predicted_same.map_or(String::new(), fmt);
        let (interval, verdict) = match r.difference {
            Some((lo, hi)) if lo.is_finite() => (
                format!("[{}, {}]", fmt(lo), fmt(hi)),
                if lo > 0.0 {
                    "better"
                } else if hi < 0.0 {
                    "worse"
                } else {
                    "tied"
                },
            ),
            _ => (String::new(), ""),
        };
        writeln!(
            w,
            "| {set} | {} | {} | {} | {same} | {interval} | {verdict} |",
            r.estimate,
            fmt(r.rho),
            r.n
        )?;
    }
    writeln!(w)
}

/// topview.png, topview-predicted.png (as `simulate` draws them; the ground projection takes
/// the map frame's z = 0 as the ground) and map.ply: the voxels with p > 0.8 coloured by their
/// cuboid's predicted quality (grey where it has none).
fn write_views(dir: &Path, r: &Assessment, map_cfg: &sylva_env::grid::MapConfig) -> Result<()> {
    use crate::export::{Overlay, quality_colour, topview};
    let proj = sylva_env::grid::TernaryGrid::from_map3(&r.map, map_cfg);
    let traj: Vec<[f32; 2]> = r.origins.iter().map(|o| [o[0], o[1]]).collect();
    topview(&proj, &traj, None)?.save(&dir.join("topview.png"))?;
    let values = r.predicted.columns();
    let o = Overlay { values: &values, counts: r.stats.spec.ground().shape, label: "cuboid Q, predicted" };
    topview(&proj, &traj, Some(&o))?.save(&dir.join("topview-predicted.png"))?;
    let spec = r.map.spec;
    let n = map_cfg.cuboid;
    let sspec = r.stats.spec;
    let points: Vec<([f32; 3], [u8; 3])> = r
        .map
        .probabilities_iter()
        .enumerate()
        .filter(|&(_, p)| p > map_cfg.display_threshold)
        .map(|(i, _)| {
            let c = spec.unlinear(i);
            let q = r.predicted.values[sspec.linear(c.map(|v| v / n))];
            (spec.centre(c), q.map_or([128, 128, 128], quality_colour))
        })
        .collect();
    sylva_env::io::write_ply_rgb(
        &dir.join("map.ply"),
        &points,
        "sylva assess: occupied voxel centres, coloured by predicted cuboid quality",
    )
}

/// `sylva bench assess`: the pipeline on `scans` and `poses` with the defaults.
pub(super) fn bench(scans: &Path, poses: &Path) -> Result<serde_json::Value> {
    let files = scan_files(scans, None)?;
    let traj = Trajectory::read(poses, None)?;
    let map = sylva_env::grid::MapConfig::default();
    let cfg = AssessConfig {
        map,
        max_range: 20.0,
        z_range: None,
        max_pose_gap: 0.1,
        extrinsic: Pose::IDENTITY,
        entropy: EntropyConfig::default(),
        grid: None,
        skip_turning: None,
        roi: None,
    };
    let t = std::time::Instant::now();
    let r = run(&files, &traj, &cfg, &Predictor::builtin(3))?;
    let total = t.elapsed().as_secs_f64();
    let seconds: serde_json::Map<String, serde_json::Value> =
        r.seconds.iter().map(|(k, v)| (k.to_string(), (*v).into())).collect();
    Ok(serde_json::json!({
        "scans": r.counts.scans,
        "points": r.counts.points,
        "threads": rayon::current_num_threads(),
        "seconds": seconds,
        "total_s": total,
        "points_per_s": r.counts.points as f64 / total,
        "mme": r.mme,
        "mpv": r.mpv,
    }))
}
