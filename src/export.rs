//! The `simulate` output folder: arrays, statistics, trajectory, top view, point cloud, summary.

use std::io::Write;
use std::path::Path;
use sylva_env::error::Result;
use sylva_env::grid::{Cell, Grid, TernaryGrid};
use sylva_env::io::{Image, write_atomic, write_json, write_npy, write_npy_iter, write_ply};
use sylva_env::predictor::Predictor;
use sylva_env::sim::{Project, Sim};
use sylva_eval::scene::Scene;

/// A per-cuboid value drawn over a top view: one value in [0, 1] per ground cuboid (C order
/// over `counts`), None where there is none.
pub(crate) struct Overlay<'a> {
    /// The values, one per ground cuboid.
    pub(crate) values: &'a [Option<f32>],
    /// Ground cuboids per axis.
    pub(crate) counts: [usize; 2],
    /// What the values are (the legend's title).
    pub(crate) label: &'a str,
}

/// The quality colour ramp, 0 → 1: red, yellow, green (the viewer's).
pub(crate) fn quality_colour(q: f32) -> [u8; 3] {
    const STOPS: [[f32; 3]; 3] = [[214.0, 26.0, 26.0], [242.0, 204.0, 38.0], [26.0, 166.0, 64.0]];
    let t = q.clamp(0.0, 1.0) * 2.0;
    let k = (t as usize).min(1);
    let f = t - k as f32;
    std::array::from_fn(|c| (STOPS[k][c] + (STOPS[k + 1][c] - STOPS[k][c]) * f).round() as u8)
}

/// Top view: the ground projection, +y up, one pixel per map cell — unknown grey, free white,
/// occupied black (grown by a pixel on every side so that a trunk reads as a dot) — with the scan positions
/// (red dots) joined in order by the trajectory (solid where the robot drove, faint where it
/// teleported), the start (green), a legend and a 10 m scale bar. With an `overlay`, each
/// cuboid that has a value is tinted by the quality ramp (half the pixel's colour). `views`
/// (`assess`'s suggested views, best first) are blue rings numbered by rank.
pub(crate) fn topview(
    proj: &TernaryGrid,
    trajectory: &[[f32; 2]],
    overlay: Option<&Overlay>,
    views: &[[f32; 2]],
) -> Result<Image> {
    let [nx, ny] = proj.spec.shape;
    let mut img = Image::new(nx, ny, [150, 150, 150]);
    for i in 0..nx {
        for j in 0..ny {
            let mut c = match proj.get([i, j]) {
                Cell::Unknown => [150, 150, 150],
                Cell::Free => [255, 255, 255],
                Cell::Occupied => continue,
            };
            if let Some(o) = overlay {
                let cub = (i * o.counts[0] / nx) * o.counts[1] + j * o.counts[1] / ny;
                if let Some(q) = o.values[cub] {
                    let t = quality_colour(q);
                    c = std::array::from_fn(|k| ((c[k] as u16 + t[k] as u16) / 2) as u8);
                }
            }
            img.put(i, ny - 1 - j, c);
        }
    }
    for i in 0..nx {
        for j in 0..ny {
            if *proj.get([i, j]) == Cell::Occupied {
                for di in 0..3 {
                    for dj in 0..3 {
                        img.put((i + di).saturating_sub(1), (ny + dj).saturating_sub(j + 2), [0, 0, 0]);
                    }
                }
            }
        }
    }
    let spec = proj.spec;
    let px = |p: [f32; 2]| -> (i32, i32) {
        (((p[0] - spec.origin[0]) / spec.res) as i32, ny as i32 - ((p[1] - spec.origin[1]) / spec.res) as i32)
    };
    sylva_eval::plot::init_font();
    let (w, h) = (img.width as u32, img.height as u32);
    {
        use plotters::prelude::*;
        let root = BitMapBackend::with_buffer(&mut img.rgb, (w, h)).into_drawing_area();
        let draw = |e: DrawingAreaErrorKind<_>| {
            sylva_env::Error::io("drawing the top view", std::io::Error::other(e.to_string()))
        };
        let (red, faint) = (RGBColor(220, 30, 30), RGBColor(240, 150, 150));
        for seg in trajectory.windows(2) {
            let drove = sylva_env::robot::husky::dist(seg[0], seg[1]) < 1.0;
            let style = if drove { red.stroke_width(2) } else { faint.stroke_width(1) };
            root.draw(&PathElement::new(vec![px(seg[0]), px(seg[1])], style)).map_err(draw)?;
        }
        // Scan dots only where they stand apart (driving scans every 0.1 s form the line).
        let mut last: Option<[f32; 2]> = None;
        for &p in trajectory {
            if last.is_none_or(|q| sylva_env::robot::husky::dist(p, q) >= 1.0) {
                root.draw(&Circle::new(px(p), 3, red.filled())).map_err(draw)?;
                last = Some(p);
            }
        }
        if let Some(&p) = trajectory.first() {
            root.draw(&Circle::new(px(p), 6, RGBColor(30, 170, 60).filled())).map_err(draw)?;
            root.draw(&Circle::new(px(p), 6, BLACK.stroke_width(1))).map_err(draw)?;
        }
        let blue = RGBColor(30, 90, 220);
        let font = ("sans-serif", 12).into_font().color(&BLACK);
        for (k, &p) in views.iter().enumerate() {
            let (x, y) = px(p);
            root.draw(&Circle::new((x, y), 7, WHITE.filled())).map_err(draw)?;
            root.draw(&Circle::new((x, y), 7, blue.stroke_width(2))).map_err(draw)?;
            root.draw_text(&(k + 1).to_string(), &font.color(&blue), (x - 3, y - 6)).map_err(draw)?;
        }
        // Legend (top left) and a 10 m scale bar (bottom left).
        let extra = if views.is_empty() { 0 } else { 16 };
        let bottom = extra + if overlay.is_some() { 140 } else { 92 };
        let right = if overlay.is_some() { 150 } else { 118 };
        root.draw(&Rectangle::new([(6, 6), (right, bottom)], RGBColor(255, 255, 255).mix(0.85).filled()))
            .map_err(draw)?;
        root.draw(&Rectangle::new([(6, 6), (right, bottom)], BLACK.stroke_width(1))).map_err(draw)?;
        if !views.is_empty() {
            root.draw(&Circle::new((18, 98), 6, blue.stroke_width(2))).map_err(draw)?;
            root.draw_text("suggested views", &font, (30, 92)).map_err(draw)?;
        }
        if let Some(o) = overlay {
            root.draw_text(o.label, &font, (12, 94 + extra)).map_err(draw)?;
            let (x0, x1, y) = (12, right - 12, 110 + extra);
            for x in x0..x1 {
                let [r, g, b] = quality_colour((x - x0) as f32 / (x1 - x0 - 1) as f32);
                root.draw(&PathElement::new(vec![(x, y), (x, y + 9)], RGBColor(r, g, b))).map_err(draw)?;
            }
            root.draw(&Rectangle::new([(x0, y), (x1, y + 10)], BLACK.stroke_width(1))).map_err(draw)?;
            root.draw_text("0", &font, (x0, y + 12)).map_err(draw)?;
            root.draw_text("1", &font, (x1 - 6, y + 12)).map_err(draw)?;
        }
        for (k, (label, colour)) in [
            ("occupied", RGBColor(0, 0, 0)),
            ("free", RGBColor(255, 255, 255)),
            ("unknown", RGBColor(150, 150, 150)),
            ("scans, path", red),
            ("start", RGBColor(30, 170, 60)),
        ]
        .into_iter()
        .enumerate()
        {
            let y = 12 + 16 * k as i32;
            root.draw(&Rectangle::new([(12, y), (24, y + 11)], colour.filled())).map_err(draw)?;
            root.draw(&Rectangle::new([(12, y), (24, y + 11)], BLACK.stroke_width(1))).map_err(draw)?;
            root.draw_text(label, &font, (30, y)).map_err(draw)?;
        }
        let bar = (10.0 / spec.res).round() as i32;
        let y = h as i32 - 14;
        root.draw(&Rectangle::new([(10, y - 4), (10 + bar, y + 4)], BLACK.filled())).map_err(draw)?;
        root.draw_text("10 m", &font, (14 + bar, y - 6)).map_err(draw)?;
        root.present().map_err(draw)?;
    }
    Ok(img)
}

/// Counts reported by `simulate` (and printed as `summary.json`).
#[derive(Debug, serde::Serialize)]
pub(crate) struct SimSummary {
    /// World name as given to `simulate` (preset name or path).
    pub(crate) world: String,
    /// Placement seed of the world (`World::seed`).
    pub(crate) seed: u64,
    /// Dimension of the simulation (2 or 3).
    pub(crate) dims: usize,
    /// Scans taken (rows of `trajectory.csv`).
    pub(crate) scans: usize,
    /// Points integrated into the map (`Sim::points`, clearing rays included).
    pub(crate) points: usize,
    /// Map voxels ever updated (`OccupancyMap::known_count`).
    pub(crate) known_voxels: usize,
    /// Map voxels with p > `display_threshold` (the points of `map.ply`).
    pub(crate) occupied_voxels: usize,
    /// Occupied voxels of the ground truth on the map grid.
    pub(crate) gt_voxels: usize,
    /// Statistics cells (cuboids) crossed by at least one ray (n_obs > 0).
    pub(crate) observed_cuboids: usize,
    /// Discovered ratio of the region of interest's ground cells (SPEC §3).
    pub(crate) discovered_ratio: f64,
    /// Length of the polyline through the true scan positions, metres.
    pub(crate) path_m: f32,
    /// Simulated time at the end of the run, seconds.
    pub(crate) sim_time_s: f32,
}

/// Write every `simulate` output into the folder `dir` (see README: simulate).
pub(crate) fn write_sim<const D: usize>(
    sim: &Sim<D>,
    gt: &Grid<u8, D>,
    world_name: &str,
    dir: &Path,
) -> Result<SimSummary>
where
    Sim<D>: Project,
{
    let spec = sim.map.spec;
    let cfg = &sim.cfg.map;
    write_npy_iter(&dir.join("map.npy"), &spec.shape, sim.map.probabilities_iter())?;
    write_npy(&dir.join("gt.npy"), &gt.spec.shape, &gt.data)?;
    write_json(&dir.join("grid.json"), &sylva_env::mapfiles::grid_json(&spec, cfg.cuboid))?;

    sylva_env::mapfiles::write_stats_csv(&dir.join("stats.csv"), &sim.stats, sim.cfg.lidar.max_range)?;

    write_atomic(&dir.join("trajectory.csv"), |w| {
        writeln!(w, "scan,t,x,y,z,yaw,est_x,est_y,est_z,est_yaw")?;
        for r in &sim.trajectory {
            let (a, b) = (r.truth, r.est);
            writeln!(
                w,
                "{},{:.3},{},{},{},{},{},{},{},{}",
                r.scan, r.t, a.x, a.y, a.z, a.yaw, b.x, b.y, b.z, b.yaw
            )?;
        }
        Ok(())
    })?;

    write_atomic(&dir.join("assets.csv"), |w| {
        writeln!(w, "id,kind,model,x,y,yaw,scale_xy,scale_z")?;
        for (id, a) in sim.world.assets.iter().enumerate() {
            let p = a.placement;
            writeln!(
                w,
                "{id},{},{},{},{},{},{},{}",
                a.kind.name(),
                a.model,
                p.x,
                p.y,
                p.yaw,
                p.scale_xy,
                p.scale_z
            )?;
        }
        Ok(())
    })?;

    let proj = sim.project();
    let traj: Vec<[f32; 2]> = sim.trajectory.iter().map(|r| [r.truth.x, r.truth.y]).collect();
    topview(&proj, &traj, None, &[])?.save(&dir.join("topview.png"))?;
    // The ground truth as the quality metrics read it (0/1 floats), once for both uses.
    let gt01 = Grid { spec: gt.spec, data: gt.data.iter().map(|&v| v as f32).collect::<Vec<f32>>() };
    let (measured, predicted) = sylva_eval::scene::fields(sim, &gt01, &Predictor::builtin(D));
    let counts = sim.stats.spec.ground().shape;
    for (field, label, file) in [
        (&measured, "cuboid Q, measured", "topview-measured.png"),
        (&predicted, "cuboid Q, predicted", "topview-predicted.png"),
    ] {
        let values = field.columns();
        let o = Overlay { values: &values, counts, label };
        topview(&proj, &traj, Some(&o), &[])?.save(&dir.join(file))?;
    }

    let z2d = sim.cfg.lidar.height;
    let occupied: Vec<[f32; 3]> = sim
        .map
        .probabilities_iter()
        .enumerate()
        .filter(|&(_, p)| p > cfg.display_threshold)
        .map(|(i, _)| {
            let c = spec.centre(spec.unlinear(i));
            if D == 3 { [c[0], c[1], c[2]] } else { [c[0], c[1], z2d] }
        })
        .collect();
    write_ply(&dir.join("map.ply"), &occupied, "sylva occupied voxel centres")?;

    if sim.cfg.keep_scans {
        let dir = dir.join("scans");
        std::fs::create_dir_all(&dir)
            .map_err(|e| sylva_env::Error::io(format!("creating {}", dir.display()), e))?;
        let mut origins = Vec::with_capacity(sim.scans.len() * 3);
        for (k, s) in sim.scans.iter().enumerate() {
            let flat: Vec<f32> = s.points.iter().flat_map(|p| p.p).collect();
            write_npy(&dir.join(format!("scan_{k:05}.npy")), &[s.points.len(), 3], &flat)?;
            origins.extend_from_slice(&s.origin);
        }
        write_npy(&dir.join("origins.npy"), &[sim.scans.len(), 3], &origins)?;
    }

    let roi = sylva_env::roi::Roi::new(&sim.stats.spec).ground_box();
    let path_m = traj.windows(2).map(|w| sylva_env::robot::husky::dist(w[0], w[1])).sum();
    let summary = SimSummary {
        world: world_name.to_string(),
        seed: sim.world.seed,
        dims: D,
        scans: sim.trajectory.len(),
        points: sim.points,
        known_voxels: sim.map.known_count(),
        occupied_voxels: occupied.len(),
        gt_voxels: gt.data.iter().filter(|&&v| v != 0).count(),
        observed_cuboids: sim.stats.observed().len(),
        discovered_ratio: proj.discovered_ratio(roi),
        path_m,
        sim_time_s: sim.time,
    };
    write_json(&dir.join("summary.json"), &serde_json::to_value(&summary).unwrap())?;
    let facts = [
        ("scans", summary.scans as f64),
        ("discovered", summary.discovered_ratio),
        ("path_m", summary.path_m as f64),
    ];
    let title = format!("{world_name} ({}D, seed {})", D, sim.world.seed);
    let facts = facts.into_iter().map(|(k, v)| (k.to_string(), v)).collect();
    Scene::new(title, sim, &gt01, (&measured, &predicted), facts).save(&dir.join("scene.json"))?;
    Ok(summary)
}

/// `simulate --scans --scan-format F`: every scan in the sensor frame (beam i's return at
/// range r is r · dᵢ, dᵢ its direction; a beam without return is `None`), as
/// scans/scan_NNNNN.<ext>, and poses.tum with the pose each scan was placed with (the
/// estimated pose, the lidar's height above it, its yaw), replacing the map-frame scans/.
pub(crate) fn write_sensor_scans(
    sim: &Sim<3>,
    format: sylva_assess::cloud::ScanFormat,
    dir: &Path,
) -> Result<()> {
    let scans = dir.join("scans");
    let _ = std::fs::remove_dir_all(&scans);
    std::fs::create_dir_all(&scans)
        .map_err(|e| sylva_env::Error::io(format!("creating {}", scans.display()), e))?;
    let dirs = sim.lidar.dirs();
    let width = sim.cfg.lidar.azimuth_samples;
    for (k, (ranges, row)) in sim.scan_ranges.iter().zip(&sim.trajectory).enumerate() {
        let entries: Vec<Option<[f32; 3]>> =
            dirs.iter().zip(ranges).map(|(d, &r)| r.is_finite().then(|| d.map(|v| r * v))).collect();
        let path = scans.join(format!("scan_{k:05}.{}", format.extension()));
        sylva_assess::cloud::write_scan(&path, format, &entries, width, row.t as f64)?;
    }
    let height = sim.cfg.lidar.height;
    write_atomic(&dir.join("poses.tum"), |w| {
        writeln!(w, "# t x y z qx qy qz qw: the lidar's pose (map frame) of each scan in scans/, in order")?;
        for r in &sim.trajectory {
            let e = r.est;
            let half = e.yaw as f64 / 2.0;
            writeln!(
                w,
                "{} {} {} {} 0 0 {} {}",
                r.t as f64,
                e.x as f64,
                e.y as f64,
                (e.z + height) as f64,
                half.sin(),
                half.cos()
            )?;
        }
        Ok(())
    })
}
