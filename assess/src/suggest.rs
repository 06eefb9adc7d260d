//! Suggested views (SPEC §12.7): where a goal policy of SPEC §9 would send the robot next on
//! an assessed map — the places to drive to, to improve it.
//!
//! The policy sees the assessed map as it sees a simulated one (`PlanningState::at`): the
//! map's ground projection, the 1 m costmap, the breadth-first costs from the robot's last
//! position, the viewpoint statistics, and the predictor for `nbv-quality`. Its decision is the
//! first view. An NBV policy scores every candidate (E\[U\], eq 6.3); the next views are the
//! best-scored candidates at least `spacing` from every view taken before them, so the list
//! names distinct places, not the neighbours of the first. Other policies give one view.

use crate::pipeline::Assessment;
use sylva_core::error::{Error, Result};
use sylva_env::explore::PlanningState;
use sylva_env::goal::nbv::{blocker_cells, for_each_visible, score_candidates};
use sylva_env::goal::{NbvConfig, PolicyKind, make};
use sylva_env::grid::{Cell2, MapConfig, OccupancyMap, TernaryGrid};
use sylva_env::predictor::Predictor;
use sylva_env::quality::field::CuboidField;
use sylva_env::sensor::LidarConfig;
use sylva_env::stats::ViewpointStats;

/// What `suggest` needs besides the assessment (SPEC §12.7); flags `--suggest*`.
#[derive(Clone, Debug)]
pub struct SuggestConfig {
    /// The goal policy (`nbv-rmin` by default).
    pub policy: PolicyKind,
    /// How many views at most (0: none, no suggest.csv).
    pub count: usize,
    /// The fewest metres between two suggested views.
    pub spacing: f32,
    /// The robot's collision radius, metres (obstacles are inflated by it).
    pub robot_radius: f32,
    /// The lidar (`--lidar`): the blind radius around the robot, `rh-nbv`'s rays; its height
    /// is set to the sensor's median height in the map frame.
    pub lidar: LidarConfig,
    /// The policies' constants; `sensor_range` is the assessment's `max_range` (a cuboid
    /// farther than what the map keeps would gain nothing from a view).
    pub nbv: NbvConfig,
}

/// One suggested view.
#[derive(Clone, Debug, PartialEq)]
pub struct View {
    /// 1 = the policy's decision.
    pub rank: usize,
    /// The goal (a costmap cell's centre, map frame, metres) and the sensor's z there.
    pub goal: [f32; 3],
    /// E\[U\] of the view (NBV policies); 0 for the others.
    pub utility: f64,
    /// The length of the 8-connected path of free 1 m cells from the robot, metres.
    pub path_m: f64,
    /// Cuboids visible from the view (SPEC §9 visibility, within `sensor_range`).
    pub visible: usize,
    /// Of those, the ones no ray has crossed yet.
    pub unobserved: usize,
    /// The mean predicted quality of the visible observed cuboids.
    pub mean_predicted: Option<f64>,
}

/// The suggested views and where they are planned from.
#[derive(Clone, Debug, PartialEq)]
pub struct Suggestions {
    /// The policy's name.
    pub policy: &'static str,
    /// The robot's position (the last integrated scan's sensor), map frame.
    pub from: [f32; 3],
    /// The candidates the policy chose among.
    pub candidates: usize,
    /// The views, best first; empty when no goal is reachable.
    pub views: Vec<View>,
}

/// The views `cfg.policy` would choose next on `a`'s map (built with `map_cfg`), from its last
/// scan's position.
pub fn suggest(
    a: &Assessment,
    map_cfg: &MapConfig,
    cfg: &SuggestConfig,
    predictor: &Predictor,
) -> Result<Suggestions> {
    let s = Surveyed { map: &a.map, stats: &a.stats, predicted: &a.predicted, origins: &a.origins };
    suggest_on(&s, map_cfg, cfg, predictor)
}

/// A map and what was measured on it: what `suggest_on` plans on.
pub struct Surveyed<'a> {
    /// The occupancy map (SPEC §3).
    pub map: &'a OccupancyMap<3>,
    /// Its viewpoint statistics (SPEC §7).
    pub stats: &'a ViewpointStats<3>,
    /// The predicted quality of each cuboid of `stats` (SPEC §8).
    pub predicted: &'a CuboidField<3>,
    /// The sensor origin of every scan, in order: the last is where the robot is.
    pub origins: &'a [[f32; 3]],
}

/// `suggest` on any map: a simulated robot's, a recorded scene's, or an assessed one.
pub fn suggest_on(
    a: &Surveyed<'_>,
    map_cfg: &MapConfig,
    cfg: &SuggestConfig,
    predictor: &Predictor,
) -> Result<Suggestions> {
    let from = *a.origins.last().ok_or_else(|| Error::input("no scan was integrated"))?;
    // The views' height: the sensor's median height over the trajectory (the ground at z = 0
    // of the map frame, as the ground filter and the projection assume).
    let mut zs: Vec<f32> = a.origins.iter().map(|o| o[2]).collect();
    zs.sort_by(f32::total_cmp);
    let mut lidar = cfg.lidar.clone();
    lidar.height = zs[zs.len() / 2];
    let proj = TernaryGrid::from_map3(a.map, map_cfg);
    let robot = [from[0], from[1]];
    let none = |candidates| Suggestions { policy: cfg.policy.name(), from, candidates, views: Vec::new() };
    let Some(plan) =
        PlanningState::at(&proj, a.stats.spec.ground(), robot, cfg.robot_radius, &lidar, &cfg.nbv)
    else {
        return Ok(none(0));
    };
    let view = plan.view_on(a.map, a.stats, robot, &lidar, &cfg.nbv, Some(predictor));
    let cm = &plan.costmap;
    if cfg.count == 0 {
        return Ok(none(0));
    }
    // An NBV policy's decision is its best-scored candidate (ties by cell index, as
    // `Nbv::choose` breaks them), so its candidates are scored once for every view.
    let (chosen, candidates): (Vec<(Cell2, [f32; 2], f64)>, usize) = match cfg.policy {
        PolicyKind::Nbv(stat) => {
            let mut scored = score_candidates(&view, stat);
            scored.sort_by(|x, y| y.1.total_cmp(&x.1).then(x.0.cmp(&y.0)));
            let mut chosen: Vec<(Cell2, [f32; 2], f64)> = Vec::new();
            for &(i, u) in &scored {
                if chosen.len() >= cfg.count {
                    break;
                }
                let cell = cm.spec.unlinear(i);
                let c = cm.spec.centre(cell);
                if chosen.iter().all(|v| (v.1[0] - c[0]).hypot(v.1[1] - c[1]) >= cfg.spacing) {
                    chosen.push((cell, [c[0], c[1]], u));
                }
            }
            (chosen, scored.len())
        }
        _ => match make::<3>(cfg.policy, 0).choose(&view) {
            Some(d) => (vec![(d.cell, d.goal, d.utility)], d.candidates),
            None => (Vec::new(), 0),
        },
    };
    if chosen.is_empty() {
        return Ok(none(0));
    }
    let blockers = blocker_cells(a.map, &a.stats.spec, cfg.nbv.occupied_threshold);
    let tq = OccupancyMap::<3>::quantize(cfg.nbv.occupied_threshold);
    let views = chosen
        .iter()
        .enumerate()
        .map(|(k, &(cell, goal, utility))| {
            let path = cm.path(plan.robot_cell, cell).unwrap_or_default();
            let path_m = path
                .windows(2)
                .map(|w| {
                    ((w[1][0] as f64 - w[0][0] as f64) * cm.spec.res as f64)
                        .hypot((w[1][1] as f64 - w[0][1] as f64) * cm.spec.res as f64)
                })
                .sum();
            let o = [goal[0], goal[1], lidar.height];
            let (mut visible, mut unobserved, mut sum, mut n) = (0, 0, 0.0, 0);
            for_each_visible(a.map, &a.stats.spec, o, cfg.nbv.sensor_range, tq, &blockers, |i, _| {
                visible += 1;
                match a.predicted.values[i] {
                    Some(q) if a.stats.get(i).n_obs > 0 => {
                        sum += q as f64;
                        n += 1;
                    }
                    _ => unobserved += 1,
                }
            });
            View {
                rank: k + 1,
                goal: o,
                utility,
                path_m,
                visible,
                unobserved,
                mean_predicted: (n > 0).then(|| sum / n as f64),
            }
        })
        .collect();
    Ok(Suggestions { policy: cfg.policy.name(), from, candidates, views })
}
