//! `sylva simulate`, `sylva map` and `sylva quality`.

use super::*;
use sylva_env::io::OutDir;
use sylva_env::robot::Mode;
use sylva_env::sensor::LidarConfig;
use sylva_env::sim::{Route, Sim, SimConfig, SimFile};
use sylva_env::world::{World, WorldConfig};

fn load_sim_file(path: &Option<String>) -> Result<SimFile> {
    match path {
        None => Ok(SimFile::default()),
        Some(p) => {
            let text = std::fs::read_to_string(p).map_err(|e| Error::user_io(std::path::Path::new(p), e))?;
            config::parse::<SimFile>(&text, p)
        }
    }
}

pub(super) fn simulate(a: SimulateArgs) -> Result<()> {
    let (wc, world_label) = config::load::<WorldConfig>("worlds", &a.world)?;
    let mut file = load_sim_file(&a.config)?;
    if let Some(deg) = a.frame_error {
        file.robot.frame_error_deg = deg;
        config::Validate::validate(&file.robot, "flags").map_err(|e| {
            Error::input(e.to_string().replace("flags: `robot.frame_error_deg`", "--frame-error"))
        })?;
    }
    let lidar_name =
        a.lidar.clone().unwrap_or_else(|| if a.dims == 2 { "planar-360".into() } else { "os1-16".into() });
    let (lidar, _) = config::load::<LidarConfig>("lidars", &lidar_name)?;
    let route: Route = a.route.parse()?;
    let mode: Mode = a.mode.parse().map_err(Error::input)?;
    let scan_format = a.scan_format.as_deref().map(sylva_assess::cloud::ScanFormat::from_name).transpose()?;
    let tls = match a.tls {
        Some(n) if a.dims == 3 => Some((n as usize, config::load::<LidarConfig>("lidars", &a.tls_lidar)?)),
        Some(_) => return Err(Error::input("--tls: a survey is made of 3D worlds (--dims 3)")),
        None => None,
    };
    if scan_format.is_some() && a.dims != 3 {
        return Err(Error::input("--scan-format: sensor-frame scans are written for 3D runs (--dims 3)"));
    }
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
        let summary = crate::export::write_sim(&sim, &sim.ground_truth(), &name, &out.tmp)?;
        if let Some(f) = scan_format {
            crate::export::write_sensor_scans(&sim, f, &out.tmp)?;
        }
        if let Some((n, (tls, label))) = &tls {
            pb.set_message("surveying");
            write_survey(&world, tls, label, *n, a.run_seed, &out.tmp)?;
        }
        summary
    } else {
        let mut sim = Sim::<2>::new(&world, cfg)?;
        sim.run(&route, progress)?;
        pb.set_message("writing");
        crate::export::write_sim(&sim, &sim.ground_truth(), &name, &out.tmp)?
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

/// reference.ply and reference.json: the survey of `world` from `n` stations with `tls`.
fn write_survey(
    world: &World,
    tls: &LidarConfig,
    label: &str,
    n: usize,
    seed: u64,
    dir: &std::path::Path,
) -> Result<()> {
    use sylva_env::sensor::tls;
    let t = std::time::Instant::now();
    let stations = tls::stations(&world.scene, world.half(), n, tls.height)?;
    // The survey's noise stream is its own: salted so it shares no stream with the lidar's.
    let points = tls::survey(&world.scene, tls, &stations, seed ^ 0x7153_7572_7665_7900);
    sylva_env::io::write_ply(
        &dir.join("reference.ply"),
        &points,
        "sylva simulate --tls: asset returns of a terrestrial laser scanner survey, map frame",
    )?;
    sylva_env::io::write_json(
        &dir.join("reference.json"),
        &serde_json::json!({
            "scanner": label,
            "step_deg": [360.0 / tls.azimuth_samples as f64, (tls.fov_max_deg - tls.fov_min_deg) as f64 / (tls.channels.max(2) - 1) as f64],
            "stations": stations,
            "points": points.len(),
            "content": "asset returns only (no ground, no walls), map frame, metres",
            "seconds": t.elapsed().as_secs_f64(),
        }),
    )
}

pub(super) fn map(a: MapArgs) -> Result<()> {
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
    let mut meta = sylva_env::mapfiles::grid_json(&spec, file.map.cuboid);
    meta["scans"] = scans.scans.len().into();
    meta["points"] = scans.scans.iter().map(|s| s.len()).sum::<usize>().into();
    meta["integrate_s"] = secs.into();
    sylva_env::io::write_json(&json_path, &meta)?;
    sylva_env::io::write_npy_iter(&a.out, &spec.shape, m.probabilities_iter())?;
    println!("{} scans integrated in {:.3} s -> {}", scans.scans.len(), secs, a.out.display());
    Ok(())
}

pub(super) fn quality(a: QualityArgs) -> Result<()> {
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
    let (cubs, sum) = evaluate_arrays(&gshape, gt, rec, sylva_env::grid::decimal_f64(a.res), a.cuboid, &cfg)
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
