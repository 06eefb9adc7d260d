//! `sylva demo`: the main job on built-in defaults. Today it explores the default tree world in
//! 3D and in 2D with random teleport goals and reports maps, statistics and speed; later issues
//! add policies and learned agents to it.

use crate::export::{self, SimSummary};
use sylva_env::config;
use sylva_env::error::Result;

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;
use sylva_env::io::OutDir;
use sylva_env::robot::{Mode, RobotConfig};
use sylva_env::sensor::LidarConfig;
use sylva_env::sim::{Route, Sim, SimConfig};
use sylva_env::stats::observed_means;
use sylva_env::world::{World, WorldConfig};

pub const DEFAULT_WORLD: &str = "tree-sparse-1";

/// Run the demo into `out` (replacing an earlier demo report there).
///
/// `extra(dir)` runs last with the staging folder: it may write there (e.g. a policy
/// comparison, which lives in a crate above this one) and returns markdown for the report.
pub fn run(
    out: &Path,
    goals: usize,
    mut progress: impl FnMut(&str, usize, usize),
    extra: impl FnOnce(&Path) -> Result<String>,
) -> Result<PathBuf> {
    let marker = out.join("demo.md");
    let replace = out.is_dir() && marker.is_file();
    let dir = OutDir::create(out, replace)?;
    let (wc, _) = config::load::<WorldConfig>("worlds", DEFAULT_WORLD)?;
    let world = std::sync::Arc::new(World::build(&wc, None)?);
    let map = sylva_env::grid::MapConfig::default();
    let mk = |lidar: &str| -> Result<SimConfig> {
        Ok(SimConfig {
            lidar: config::load::<LidarConfig>("lidars", lidar)?.0,
            map: map.clone(),
            robot: RobotConfig::default(),
            noise: 1,
            mode: Mode::Teleport,
            seed: 7,
            keep_scans: false,
        })
    };
    let route = Route::Random(goals);
    let mut rows: Vec<(SimSummary, f64)> = Vec::new();

    let t = Instant::now();
    let mut sim3 = Sim::<3>::new(&world, mk("os1-16")?)?;
    sim3.run(&route, |k, n| progress("3D", k, n))?;
    let secs3 = t.elapsed().as_secs_f64();
    std::fs::create_dir_all(dir.path("3d")).map_err(|e| sylva_env::Error::io("demo", e))?;
    rows.push((export::write_sim(&sim3, &sim3.ground_truth(), DEFAULT_WORLD, &dir.path("3d"))?, secs3));
    crate::commands::view::view(&dir.path("3d"), None)?;
    drop(sim3);

    let t = Instant::now();
    let mut sim2 = Sim::<2>::new(&world, mk("planar-360")?)?;
    sim2.run(&route, |k, n| progress("2D", k, n))?;
    let secs2 = t.elapsed().as_secs_f64();
    std::fs::create_dir_all(dir.path("2d")).map_err(|e| sylva_env::Error::io("demo", e))?;
    rows.push((export::write_sim(&sim2, &sim2.ground_truth(), DEFAULT_WORLD, &dir.path("2d"))?, secs2));
    crate::commands::view::view(&dir.path("2d"), None)?;

    // FRONT vs LAT on the single cross (thesis Fig 5.1): the same 13 m, driven in husky mode.
    let (cw, _) = config::load::<WorldConfig>("worlds", "cross-single")?;
    let cross = std::sync::Arc::new(World::build(&cw, None)?);
    let mut fig51 = Vec::new();
    for (name, route) in [("FRONT", Route::Front(0)), ("LAT", Route::Lat(0))] {
        let mut sim = Sim::<3>::new(&cross, SimConfig { mode: Mode::Husky, noise: 0, ..mk("os1-16")? })?;
        sim.run(&route, |k, n| progress(name, k, n))?;
        let gt = sim.ground_truth();
        fig51.push((name, sim.trajectory.len(), observed_means(&sim.stats.occupied_cells(&gt))));
    }

    let extra_md = extra(&dir.tmp)?;
    sylva_env::io::write_atomic(&dir.path("demo.md"), |w| {
        writeln!(w, "# sylva demo\n")?;
        writeln!(
            w,
            "World `{DEFAULT_WORLD}` ({} trees, seed {}), {} random teleport goals, localization noise level 1.\n",
            world.assets.len(),
            world.seed,
            goals
        )?;
        writeln!(
            w,
            "| dims | scans | discovered | known voxels | occupied (p>0.8) | GT voxels | observed cuboids | wall time (s) |"
        )?;
        writeln!(w, "|---|---|---|---|---|---|---|---|")?;
        for (s, secs) in &rows {
            writeln!(
                w,
                "| {}D | {} | {:.1} % | {} | {} | {} | {} | {:.2} |",
                s.dims,
                s.scans,
                100.0 * s.discovered_ratio,
                s.known_voxels,
                s.occupied_voxels,
                s.gt_voxels,
                s.observed_cuboids,
                secs
            )?;
        }
        writeln!(
            w,
            "\n## 3D top view (ground projection; red: scans and trajectory, green: start)\n\n![3D](3d/topview.png)\n"
        )?;
        writeln!(
            w,
            "The same top view with each cuboid tinted by its quality (red 0, yellow 0.5, green 1; the mean over the column), measured against the ground truth and predicted from the viewpoint statistics:\n\n| measured | predicted |\n|---|---|\n| ![measured](3d/topview-measured.png) | ![predicted](3d/topview-predicted.png) |\n"
        )?;
        writeln!(
            w,
            "The map in 3D (orbit, zoom, colour by height or cuboid quality, ground truth): open [`3d/view.html`](3d/view.html) in a browser.\n"
        )?;
        writeln!(w, "## 2D map\n\n![2D](2d/topview.png)\n")?;
        writeln!(w, "## Viewpoint statistics: FRONT vs LAT (thesis Fig 5.1)\n")?;
        writeln!(
            w,
            "`cross-single`, husky mode, 13 m at up to 1 m/s: straight at the cross from 15 m to 2 m (FRONT), or along a line 3 m beside it (LAT). Means over the cross's observed cuboids:\n"
        )?;
        writeln!(w, "| route | scans | cuboids | n_obs | n_Ω | σ_θ |")?;
        writeln!(w, "|---|---|---|---|---|---|")?;
        for (name, scans, (m, n)) in &fig51 {
            writeln!(w, "| {name} | {scans} | {n} | {:.1} | {:.2} | {:.3} |", m[0], m[1], m[2])?;
        }
        let (f, l) = (fig51[0].2.0, fig51[1].2.0);
        let verdict = if l[1] > f[1] && l[2] > f[2] {
            "LAT sees the cross from more directions (larger n_Ω and σ_θ), as in the thesis"
        } else {
            "Unlike the thesis, LAT does not see the cross from more directions here"
        };
        writeln!(w, "\n{verdict}; n_obs ratio LAT/FRONT = {:.2}.\n", l[0] / f[0].max(1e-9))?;
        writeln!(
            w,
            "Each folder holds the full `simulate` output (map.npy, gt.npy, stats.csv, map.ply, ...).\n"
        )?;
        w.write_all(extra_md.as_bytes())
    })?;
    dir.commit()
}
