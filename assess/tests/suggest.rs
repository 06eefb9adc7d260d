//! Suggested views (SPEC §12.7) on a simulated robot's map: the first is the decision the
//! exploration loop's policy makes there, the others are distinct, best-scored candidates, and
//! what each view sees is the walk-checked visibility.

use std::sync::Arc;
use sylva_assess::suggest::{SuggestConfig, Surveyed, suggest_on};
use sylva_env::config;
use sylva_env::explore::PlanningState;
use sylva_env::goal::{NbvConfig, PolicyKind, make, nbv};
use sylva_env::grid::{MapConfig, OccupancyMap};
use sylva_env::predictor::Predictor;
use sylva_env::quality::field::CuboidField;
use sylva_env::robot::{Mode, RobotConfig};
use sylva_env::sensor::LidarConfig;
use sylva_env::sim::{Project, Sim, SimConfig};
use sylva_env::world::{World, WorldConfig};

#[test]
fn the_first_view_is_the_policys_decision_and_the_others_are_spaced_and_ranked() {
    let w = Arc::new(
        World::build(&config::load::<WorldConfig>("worlds", "tree-sparse-1").unwrap().0, None).unwrap(),
    );
    let lidar = config::load::<LidarConfig>("lidars", "os1-16").unwrap().0;
    let map_cfg = MapConfig { height: 3.0, ..MapConfig::default() };
    let sim_cfg = SimConfig {
        lidar: lidar.clone(),
        map: map_cfg.clone(),
        robot: RobotConfig::default(),
        noise: 1,
        mode: Mode::Teleport,
        seed: 3,
        keep_scans: false,
    };
    let mut sim = Sim::<3>::new(&w, sim_cfg).unwrap();
    sim.scan();
    let start = [sim.pose.x, sim.pose.y];
    sim.teleport([start[0] + 3.0, start[1] + 1.0]);
    let pred = Predictor::builtin(3);
    let nbv_cfg = NbvConfig { sensor_range: 20.0, ..NbvConfig::default() };
    let field = CuboidField::predicted(&sim.stats, &sim.map, &pred, map_cfg.display_threshold, 20.0);
    let origins = [[start[0], start[1], lidar.height], [sim.pose.x, sim.pose.y, lidar.height]];
    let surveyed = Surveyed { map: &sim.map, stats: &sim.stats, predicted: &field, origins: &origins };
    let proj = sim.project();
    let plan = PlanningState::new(&sim, &proj, &nbv_cfg).unwrap();
    let view = plan.view(&sim, &nbv_cfg, Some(&pred));
    for name in ["nbv-rmin", "nbv-quality", "closest-frontier"] {
        let kind = PolicyKind::parse(name).unwrap();
        let cfg = SuggestConfig {
            policy: kind,
            count: 6,
            spacing: 4.0,
            robot_radius: sim.cfg.robot.radius,
            lidar: lidar.clone(),
            nbv: nbv_cfg.clone(),
        };
        let s = suggest_on(&surveyed, &map_cfg, &cfg, &pred).unwrap();
        let d = make::<3>(kind, 0).choose(&view).unwrap();
        assert_eq!(s.from, origins[1]);
        assert_eq!(s.candidates, d.candidates, "{name}");
        let v = &s.views;
        assert_eq!((v[0].rank, [v[0].goal[0], v[0].goal[1]], v[0].utility), (1, d.goal, d.utility), "{name}");
        assert_eq!(v[0].goal[2], lidar.height);
        if let PolicyKind::Nbv(stat) = kind {
            assert_eq!(v.len(), 6, "{name}: enough candidates for six views 4 m apart");
            let scored = nbv::score_candidates(&view, stat);
            for (k, a) in v.iter().enumerate() {
                assert_eq!(a.rank, k + 1);
                for b in &v[..k] {
                    assert!((a.goal[0] - b.goal[0]).hypot(a.goal[1] - b.goal[1]) >= 4.0, "{name}: spaced");
                    assert!(a.utility <= b.utility, "{name}: best first");
                }
                // No skipped candidate scores above a view while lying 4 m from those before it.
                for &(i, u) in &scored {
                    let c = plan.costmap.spec.centre(plan.costmap.spec.unlinear(i));
                    let free = v[..k].iter().all(|b| (c[0] - b.goal[0]).hypot(c[1] - b.goal[1]) >= 4.0);
                    assert!(!free || u <= a.utility, "{name}: view {} passed over a better candidate", k + 1);
                }
            }
        } else {
            assert_eq!(v.len(), 1, "{name}: one decision");
        }
        // What a view sees: the walk-checked visibility, split by whether a ray crossed each cuboid.
        let tq = OccupancyMap::<3>::quantize(nbv_cfg.occupied_threshold);
        let blockers = nbv::blocker_cells(&sim.map, &sim.stats.spec, nbv_cfg.occupied_threshold);
        let seen = nbv::visible_by_walk(&sim.map, &sim.stats.spec, v[0].goal, 20.0, tq, &blockers);
        let unobserved = seen.iter().filter(|&&i| sim.stats.get(i).n_obs == 0).count();
        assert_eq!((v[0].visible, v[0].unobserved), (seen.len(), unobserved), "{name}");
        let q: Vec<f64> = seen.iter().filter_map(|&i| field.values[i]).map(f64::from).collect();
        let mean = q.iter().sum::<f64>() / q.len() as f64;
        assert!((v[0].mean_predicted.unwrap() - mean).abs() < 1e-9, "{name}");
        let path = plan.costmap.path(plan.robot_cell, d.cell).unwrap();
        assert!(
            v[0].path_m >= (path.len() - 1) as f64 - 1e-9 && v[0].path_m <= 1.5 * (path.len() - 1) as f64
        );
    }
}
