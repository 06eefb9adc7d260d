//! `sylva assess`: a real map's quality per cuboid from the robot's scans and poses (SPEC §12).

use super::*;
use crate::cli::AssessArgs;
use std::io::Write;
use std::path::Path;
use sylva_assess::entropy::EntropyConfig;
use sylva_assess::pipeline::{AssessConfig, Assessment, assess as run, scan_files};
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

pub(super) fn assess(a: AssessArgs) -> Result<()> {
    use sylva_env::config::Validate;
    let format = a.pose_format.as_deref().map(PoseFormat::from_name).transpose()?;
    let extrinsic = match &a.extrinsic {
        Some(e) => Pose::parse_xyzq(e, "--extrinsic")?,
        None => Pose::IDENTITY,
    };
    let z_range = a.z_range.as_deref().map(parse_z_range).transpose()?;
    if !(a.max_pose_gap >= 0.0 && a.max_pose_gap <= 3600.0) {
        return Err(Error::input(format!("--max-pose-gap {}: allowed 0 ..= 3600 seconds", a.max_pose_gap)));
    }
    if !(a.max_range > 0.0 && a.max_range <= 1000.0) {
        return Err(Error::input(format!("--max-range {}: allowed (0, 1000] metres", a.max_range)));
    }
    let mut file = match &a.config {
        None => sylva_env::sim::SimFile::default(),
        Some(p) => {
            let text = std::fs::read_to_string(p).map_err(|e| Error::user_io(Path::new(p), e))?;
            sylva_env::config::parse::<sylva_env::sim::SimFile>(&text, p)?
        }
    };
    file.map.res = a.res;
    file.map.cuboid = a.cuboid;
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
    let files = scan_files(&a.scans, None)?;
    let traj = Trajectory::read(&a.poses, format)?;
    let out = OutDir::create(&a.out, false)?;
    let cfg = AssessConfig {
        map: file.map.clone(),
        max_range: a.max_range,
        z_range,
        max_pose_gap: a.max_pose_gap,
        extrinsic,
        entropy: EntropyConfig::default(),
        grid,
    };
    let t = std::time::Instant::now();
    let r = run(&files, &traj, &cfg, &Predictor::builtin(3))?;
    let secs = t.elapsed().as_secs_f64();
    let dir = &out.tmp;
    let spec = r.map.spec;
    write_npy_iter(&dir.join("map.npy"), &spec.shape, r.map.probabilities_iter())?;
    write_json(&dir.join("grid.json"), &crate::export::grid_json(&spec, cfg.map.cuboid))?;
    crate::export::write_stats_csv(&dir.join("stats.csv"), &r.stats, cfg.max_range)?;
    write_quality_csv(&dir.join("quality.csv"), &r)?;
    write_report(&dir.join("report.md"), &a, &r, files.len(), secs)?;
    write_views(dir, &r, &cfg.map)?;
    let dest = out.commit()?;
    println!(
        "{} of {} scans, {} points, predicted Q {} -> {}",
        r.counts.scans,
        files.len(),
        r.counts.points,
        r.predicted_q.map_or("–".into(), |q| format!("{q:.4}")),
        dest.display()
    );
    Ok(())
}

fn opt<T: std::fmt::Display>(v: Option<T>) -> String {
    v.map_or(String::new(), |v| v.to_string())
}

/// quality.csv: one row per cuboid of the statistics grid (C order).
fn write_quality_csv(path: &Path, r: &Assessment) -> Result<()> {
    write_atomic(path, |w| {
        writeln!(w, "i,j,k,x,y,z,observed,n_points,predicted,mme,mpv")?;
        for c in &r.cuboids {
            writeln!(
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
        }
        Ok(())
    })
}

fn write_report(path: &Path, a: &AssessArgs, r: &Assessment, files: usize, secs: f64) -> Result<()> {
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
        writeln!(
            w,
            "Scans: {} ({} files), poses: {}; scan times from {}.\n",
            a.scans.display(),
            files,
            a.poses.display(),
            r.timing
        )?;
        writeln!(w, "| | |\n|---|---|")?;
        writeln!(w, "| scans integrated | {} of {files} |", c.scans)?;
        writeln!(w, "| points integrated | {} |", c.points)?;
        writeln!(
            w,
            "| dropped: not finite / no return / beyond {} m / outside z / outside the grid | {} / {} / {} / {} / {} |",
            a.max_range, c.non_finite, c.no_return, c.beyond_range, c.outside_z, c.outside_grid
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
