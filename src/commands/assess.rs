//! `sylva assess`: a real map's quality per cuboid from the robot's scans and poses (SPEC §12).

use super::*;
use crate::cli::AssessArgs;
use std::io::Write;
use std::path::Path;
use sylva_assess::pipeline::{Assessment, assess as run, scan_files};
use sylva_assess::reference::Measured;
use sylva_assess::request::{Outcome, Request, Settings};
use sylva_assess::suggest::Suggestions;
use sylva_assess::trajectory::Trajectory;
use sylva_env::io::{OutDir, write_atomic, write_json, write_npy_iter};
use sylva_env::predictor::Predictor;

/// The library's request for these flags.
fn request(a: &AssessArgs) -> Request {
    Request {
        scans: a.scans.clone(),
        poses: a.poses.clone(),
        pose_format: a.pose_format.clone(),
        bag: a.bag.clone(),
        cloud_topic: a.cloud_topic.clone(),
        pose_topic: a.pose_topic.clone(),
        tf: a.tf.clone(),
        reference: a.reference.clone(),
        reference_transform: a.reference_transform.clone(),
        settings: Settings {
            preset: a.preset.clone(),
            extrinsic: a.extrinsic.clone(),
            z_range: a.z_range.clone(),
            max_pose_gap: a.max_pose_gap,
            max_range: a.max_range,
            skip_turning: a.skip_turning,
            roi: a.roi.clone(),
            res: a.res,
            cuboid: a.cuboid,
            grid: a.grid.clone(),
            config: a.config.clone(),
            suggest_policy: a.suggest_policy.clone(),
            suggest: a.suggest,
            suggest_spacing: a.suggest_spacing,
            lidar: a.lidar.clone(),
        },
    }
}

pub(super) fn assess(a: AssessArgs) -> Result<()> {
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
    let o = sylva_assess::request::run(&request(&a))?;
    let (r, measured, cfg, total, line) = (&o.assessment, &o.measured, &o.config, o.offered, &o.source);
    let secs = o.seconds;
    let out = OutDir::create(&out_path, false)?;
    let dir = &out.tmp;
    let spec = r.map.spec;
    write_npy_iter(&dir.join("map.npy"), &spec.shape, r.map.probabilities_iter())?;
    write_json(&dir.join("grid.json"), &sylva_env::mapfiles::grid_json(&spec, cfg.map.cuboid))?;
    sylva_env::mapfiles::write_stats_csv(&dir.join("stats.csv"), &r.stats, cfg.max_range)?;
    write_quality_csv(&dir.join("quality.csv"), r, measured.as_ref())?;
    if let Some(m) = measured {
        write_npy_iter(&dir.join("reference.npy"), &spec.shape, m.raster.gt.data.iter().map(|&v| v as u8))?;
        write_json(&dir.join("measured.json"), &measured_json(m))?;
    }
    if let Some(s) = &o.suggestions {
        write_suggest_csv(&dir.join("suggest.csv"), s)?;
    }
    write_report(&dir.join("report.md"), &a, &o, total, secs)?;
    write_views(dir, r, &cfg.map, o.suggestions.as_ref())?;
    write_scene(&dir.join("scene.json"), line, r, measured.as_ref(), &cfg.map)?;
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
fn write_report(path: &Path, a: &AssessArgs, o: &Outcome, files: usize, secs: f64) -> Result<()> {
    let (source, cfg, r, measured) = (&o.source, &o.config, &o.assessment, o.measured.as_ref());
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
        if c.clearing > 0 {
            writeln!(
                w,
                "| no-return beams integrated as clearing rays ({}) | {} |",
                cfg.lidar.name, c.clearing
            )?;
        }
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
        if let Some(s) = &o.suggestions {
            write_suggested(w, s)?;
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

/// suggest.csv: the views to take next, best first (SPEC §12.7).
fn write_suggest_csv(path: &Path, s: &Suggestions) -> Result<()> {
    write_atomic(path, |w| {
        writeln!(w, "rank,x,y,z,utility,path_m,visible,unobserved,mean_predicted")?;
        for v in &s.views {
            writeln!(
                w,
                "{},{},{},{},{:.6},{:.3},{},{},{}",
                v.rank,
                v.goal[0],
                v.goal[1],
                v.goal[2],
                v.utility,
                v.path_m,
                v.visible,
                v.unobserved,
                opt(v.mean_predicted.map(|q| format!("{q:.4}")))
            )?;
        }
        Ok(())
    })
}

/// report.md's section on the suggested views.
fn write_suggested(w: &mut dyn Write, s: &Suggestions) -> std::io::Result<()> {
    writeln!(
        w,
        "## Suggested views

Where `{}` would drive next from the last scan's position ({:.1}, {:.1}), \
         chosen among {} candidates (suggest.csv):
",
        s.policy, s.from[0], s.from[1], s.candidates
    )?;
    if s.views.is_empty() {
        return writeln!(w, "No goal is reachable on this map's known free ground.\n");
    }
    writeln!(
        w,
        "| rank | goal (m) | E[U] | path (m) | visible cuboids | not yet observed | their mean predicted |\n|---|---|---|---|---|---|---|"
    )?;
    for v in &s.views {
        writeln!(
            w,
            "| {} | ({:.1}, {:.1}) | {:.4} | {:.1} | {} | {} | {} |",
            v.rank,
            v.goal[0],
            v.goal[1],
            v.utility,
            v.path_m,
            v.visible,
            v.unobserved,
            v.mean_predicted.map_or("–".into(), |q| format!("{q:.3}"))
        )?;
    }
    writeln!(w)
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
fn write_views(
    dir: &Path,
    r: &Assessment,
    map_cfg: &sylva_env::grid::MapConfig,
    suggestions: Option<&Suggestions>,
) -> Result<()> {
    use crate::export::{Overlay, quality_colour, topview};
    let proj = sylva_env::grid::TernaryGrid::from_map3(&r.map, map_cfg);
    let traj: Vec<[f32; 2]> = r.origins.iter().map(|o| [o[0], o[1]]).collect();
    let views: Vec<[f32; 2]> =
        suggestions.map_or(Vec::new(), |s| s.views.iter().map(|v| [v.goal[0], v.goal[1]]).collect());
    topview(&proj, &traj, None, &views)?.save(&dir.join("topview.png"))?;
    let values = r.predicted.columns();
    let o = Overlay { values: &values, counts: r.stats.spec.ground().shape, label: "cuboid Q, predicted" };
    topview(&proj, &traj, Some(&o), &views)?.save(&dir.join("topview-predicted.png"))?;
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

/// scene.json for `sylva view`: the map, the rasterized reference as the ground truth (none
/// without one), each cuboid's predicted quality and, with a reference, its measured term of Q.
fn write_scene(
    path: &Path,
    title: &str,
    r: &Assessment,
    measured: Option<&Measured>,
    map_cfg: &sylva_env::grid::MapConfig,
) -> Result<()> {
    use sylva_env::quality::field::CuboidField;
    let sspec = r.stats.spec;
    let mut values = vec![None; sspec.len()];
    if let Some(m) = measured {
        for (row, c) in r.cuboids.iter().zip(&m.cuboids) {
            values[sspec.linear(row.ijk)] = c.as_ref().and_then(|c| c.q_term).map(|q| q as f32);
        }
    }
    let field = CuboidField { spec: sspec, values };
    let mut facts = std::collections::BTreeMap::new();
    facts.insert("scans".to_string(), r.counts.scans as f64);
    facts.insert("points".to_string(), r.counts.points as f64);
    if let Some(q) = r.predicted_q {
        facts.insert("predicted Q".to_string(), q);
    }
    if let Some(m) = measured {
        facts.insert("measured Q".to_string(), m.summary.q);
    }
    sylva_eval::scene::Scene::of_map(
        title.to_string(),
        &r.map,
        (map_cfg.cuboid, map_cfg.display_threshold),
        measured.map(|m| &m.raster.gt),
        (&field, &r.predicted),
        &r.origins,
        facts,
    )
    .save(path)
}

/// `sylva bench assess`: the pipeline on `scans` and `poses` with the defaults.
pub(super) fn bench(scans: &Path, poses: &Path) -> Result<serde_json::Value> {
    let files = scan_files(scans, None)?;
    let traj = Trajectory::read(poses, None)?;
    let cfg = Settings::default().resolve()?;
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
