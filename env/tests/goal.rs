//! NBV policies and baselines (SPEC §9): BFS costs and frontiers on hand-made grids, the gain of
//! never-seen cuboids, arcs, visibility against the walk through G, legal goals for every
//! policy, reproducible runs, and the incremental Q against a fresh evaluation.

use sylva_env::config;
use sylva_env::explore::{ExploreConfig, PlanningState, explore};
use sylva_env::goal::{self, Aggregate, Costmap, NbvConfig, PolicyKind, Stat, View, nbv, path_to_actions};
use sylva_env::grid::{Cell, GridSpec, MapConfig, OccupancyMap};
use sylva_env::predictor::Predictor;
use sylva_env::quality::{QTracker, QualityConfig};
use sylva_env::robot::{Mode, RobotConfig};
use sylva_env::roi::Roi;
use sylva_env::sensor::LidarConfig;
use sylva_env::sim::{Project, Sim, SimConfig};
use sylva_env::stats::ViewpointStats;
use sylva_env::world::{World, WorldConfig};

/// A costmap from a picture: `.` free, `#` lethal, `?` unknown; row = first index.
fn costmap(rows: &[&str]) -> Costmap {
    let spec = GridSpec::new([0.0, 0.0], 1.0, [rows.len(), rows[0].len()]);
    let cells = rows
        .iter()
        .flat_map(|r| {
            r.chars().map(|c| match c {
                '.' => Cell::Free,
                '#' => Cell::Occupied,
                _ => Cell::Unknown,
            })
        })
        .collect();
    Costmap { spec, cells }
}

#[test]
fn bfs_costs_on_a_hand_made_grid() {
    let cm = costmap(&["....", ".##.", "...?", "#..."]);
    let d = cm.bfs([0, 0]);
    let at = |i: usize, j: usize| d[cm.spec.linear([i, j])];
    // 8-connected, every move costs one: around the wall.
    assert_eq!((at(0, 1), at(0, 3), at(1, 3), at(2, 2), at(3, 3), at(2, 0)), (1, 3, 3, 3, 4, 2));
    assert_eq!(at(3, 1), 3);
    // Walls and unknown cells are not entered.
    assert_eq!((at(1, 1), at(2, 3), at(3, 0)), (u32::MAX, u32::MAX, u32::MAX));
    // Frontiers: free cells next to the unknown one.
    let fr: Vec<[usize; 2]> =
        (0..cm.cells.len()).filter(|&i| cm.is_frontier(i)).map(|i| cm.spec.unlinear(i)).collect();
    assert_eq!(fr, vec![[1, 3], [2, 2], [3, 2], [3, 3]]);
    // Candidates need 8 free neighbours inside the grid: none in a 4×4 grid with walls.
    assert!((0..cm.cells.len()).all(|i| !cm.is_candidate(i)));
    let open = costmap(&["...", "...", "..."]);
    assert!(open.is_candidate(open.spec.linear([1, 1])) && !open.is_candidate(0));
}

#[test]
fn arcs_and_actions() {
    assert_eq!(nbv::arc_bits(0, 2), 0b111);
    assert_eq!(nbv::arc_bits(2, 0), 0b111);
    assert_eq!(nbv::arc_bits(31, 1), 1 << 31 | 0b11);
    assert_eq!(nbv::arc_bits(5, 5), 1 << 5);
    assert_eq!(nbv::arc_bits(0, 16).count_ones(), 17);
    // NEIGHBOURS8 order: (-1,-1) (-1,0) (-1,1) (0,-1) (0,1) (1,-1) (1,0) (1,1); 0 = stay.
    assert_eq!(path_to_actions(&[[2, 2], [3, 3], [3, 2], [3, 2], [2, 1]]), vec![8, 4, 0, 1]);
}

#[test]
fn never_seen_cuboids_have_the_clamped_surprisal_gain() {
    // An empty 2D map: 5×5 cuboids of 1 m, none seen; every one visible from the centre.
    let mc = MapConfig { res: 0.1, ..MapConfig::default() };
    let map = OccupancyMap::<2>::new(GridSpec::new([0.0, 0.0], 0.1, [50, 50]), &mc);
    let stats = ViewpointStats::<2>::new(GridSpec::new([0.0, 0.0], 1.0, [5, 5]), 64);
    let cm = costmap(&["....."; 5]);
    let dist = cm.bfs([2, 2]);
    let mut cfg = NbvConfig::default();
    let no_go = sylva_env::grid::Grid::from_fn(map.spec, |_| false);
    let lidar = config::load::<LidarConfig>("lidars", "planar-360").unwrap().0;
    let view = |cfg: &NbvConfig| -> f64 {
        let v = View {
            costmap: &cm,
            dist: &dist,
            robot_cell: [2, 2],
            robot: [2.5, 2.5],
            sensor_z: 0.42,
            map: &map,
            stats: &stats,
            predictor: None,
            cfg,
            no_go: &no_go,
            lidar: &lidar,
        };
        let blockers = nbv::blocker_cells(&map, &stats.spec, cfg.occupied_threshold);
        nbv::expected_gain(&v, Stat::NObs, [2.5, 2.5], &blockers)
    };
    // n_obs 0 → 1: ln 1 − ln 1e-3 for each of the 25 cuboids; the mean is the same.
    let g = (1e-3f64).ln().abs();
    assert!((view(&cfg) - g).abs() < 1e-12, "{} vs {g}", view(&cfg));
    cfg.aggregate = Aggregate::Sum;
    assert!((view(&cfg) - 25.0 * g).abs() < 1e-9);
    // r_min of a never-seen cuboid counts as the sensor range: the predicted one is the distance.
    let (s0, hat) =
        nbv::predicted(&stats, stats.spec.linear([4, 2]), [4.5, 2.5], [2.5, 2.5], [2.5, 2.5], 20.0);
    assert_eq!((s0.r_min, hat.r_min, hat.n_obs, s0.n_obs), (20.0, 2.0, 1, 0));
    assert_eq!(hat.n_omega, 1, "no displacement: one sector");
    assert_eq!(hat.sigma_theta, 0.0, "one viewpoint");
}

fn world(name: &str) -> std::sync::Arc<World> {
    std::sync::Arc::new(World::build(&config::load::<WorldConfig>("worlds", name).unwrap().0, None).unwrap())
}

fn sim_cfg(seed: u64) -> SimConfig {
    SimConfig {
        lidar: config::load::<LidarConfig>("lidars", "os1-16").unwrap().0,
        map: MapConfig { height: 3.0, ..MapConfig::default() },
        robot: RobotConfig::default(),
        noise: 1,
        mode: Mode::Teleport,
        seed,
        keep_scans: false,
    }
}

#[test]
fn every_policy_picks_known_free_goals_and_visibility_matches_the_walk() {
    let w = world("tree-sparse-1");
    let cfg = NbvConfig::default();
    let pred = Predictor::builtin(3);
    let tq = OccupancyMap::<3>::quantize(cfg.occupied_threshold);
    for (k, kind) in PolicyKind::ALL.iter().enumerate() {
        let mut sim = Sim::<3>::new(&w, sim_cfg(4)).unwrap();
        sim.map.track_above(10, cfg.occupied_threshold);
        sim.scan();
        let mut p = goal::make::<3>(*kind, 11);
        for step in 0..3 {
            let proj = sim.project();
            let plan = PlanningState::new(&sim, &proj, &cfg).unwrap();
            let view = plan.view(&sim, &cfg, Some(&pred));
            let d = p.choose(&view).unwrap_or_else(|| {
                let free = plan.costmap.cells.iter().filter(|c| **c == Cell::Free).count();
                let reach = plan.dist.iter().filter(|d| **d != u32::MAX).count();
                panic!(
                    "{} found no goal at step {step}: {free} free, {reach} reachable, robot {:?} {:?}",
                    kind.name(),
                    plan.robot_cell,
                    plan.costmap.cells[plan.costmap.spec.linear(plan.robot_cell)]
                )
            });
            let i = plan.costmap.spec.linear(d.cell);
            assert_ne!(d.cell, plan.robot_cell);
            let tree = matches!(kind, PolicyKind::Nbt(_) | PolicyKind::RhNbv);
            if tree {
                // The tree planners go through the known free ground at map resolution.
                assert!(view.is_free([d.goal[0] as f64, d.goal[1] as f64]), "{} step {step}", kind.name());
                assert_eq!(plan.costmap.cell_at(d.goal), Some(d.cell));
            } else {
                assert_eq!(plan.costmap.cells[i], Cell::Free, "{} step {step}", kind.name());
                assert!(plan.dist[i] != u32::MAX, "reachable");
            }
            if let PolicyKind::Nbv(_) = kind {
                assert!(plan.costmap.is_candidate(i));
                let dx = d.goal[0] - sim.pose.x;
                let dy = d.goal[1] - sim.pose.y;
                assert!((dx * dx + dy * dy).sqrt() <= cfg.search_range + 1e-3);
            }
            if k == 0 && step == 2 {
                // The bucketed visibility equals the walk through G, from several candidates.
                let blockers = nbv::blocker_cells(&sim.map, &sim.stats.spec, cfg.occupied_threshold);
                for &c in nbv::candidates(&view).iter().step_by(7) {
                    let ctr = plan.costmap.spec.centre(plan.costmap.spec.unlinear(c));
                    let o = [ctr[0], ctr[1], 0.42];
                    let mut fast = Vec::new();
                    nbv::for_each_visible(&sim.map, &sim.stats.spec, o, 20.0, tq, &blockers, |i, _| {
                        fast.push(i)
                    });
                    assert_eq!(fast, nbv::visible_by_walk(&sim.map, &sim.stats.spec, o, 20.0, tq, &blockers));
                    assert!(fast.len() > 1000 && fast.len() < sim.stats.spec.len());
                }
            }
            sim.teleport(d.goal);
        }
    }
}

#[test]
fn a_seeded_run_is_reproducible_for_any_thread_count_and_q_is_incremental() {
    let w = world("tree-sparse-1");
    let (pc, qc) = (NbvConfig::default(), QualityConfig::default());
    let ec = ExploreConfig { max_goals: 4, ..ExploreConfig::default() };
    let mut sim = Sim::<3>::new(&w, sim_cfg(9)).unwrap();
    let gt = sim.ground_truth();
    let gt = sylva_env::grid::Grid { spec: gt.spec, data: gt.data.iter().map(|&v| v as f32).collect() };
    for kind in [PolicyKind::RandomFrontier, PolicyKind::Nbv(Stat::NObs)] {
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| {
                let mut p = goal::make::<3>(kind, 5);
                explore(&w, sim_cfg(9), p.as_mut(), &pc, &ec, &qc, None, &gt).unwrap()
            })
        };
        let (a, b) = (run(1), run(2));
        assert_eq!(a.len(), 5, "{}: the start and 4 goals", kind.name());
        for (x, y) in a.iter().zip(&b) {
            assert_eq!(
                (x.discovered, x.q, x.q_ahd, x.q_all, x.path_m, x.goal_x, x.goal_y),
                (y.discovered, y.q, y.q_ahd, y.q_all, y.path_m, y.goal_x, y.goal_y)
            );
        }
        assert!(a.windows(2).all(|w| w[1].discovered >= w[0].discovered && w[1].path_m > w[0].path_m));
    }
    // The incremental Q (only cuboids the scans touched recomputed) equals a fresh tracker's.
    sim.scan();
    let counts = sim.stats.spec.shape;
    let mut inc = QTracker::<3>::new(counts, 10, 0.1, qc.clone(), Roi::of_counts(counts).filter());
    inc.update(&sim.map, &sim.stats, &gt);
    for g in [[3.0, 1.0], [6.0, -2.0], [-4.0, 5.0]] {
        sim.teleport(g);
        let s = inc.update(&sim.map, &sim.stats, &gt);
        let fresh = QTracker::<3>::new(counts, 10, 0.1, qc.clone(), Roi::of_counts(counts).filter())
            .update(&sim.map, &sim.stats, &gt);
        assert_eq!(s, fresh);
        assert!(s.observed > 100 && s.q > 0.0);
    }
}

#[test]
fn husky_mode_drives_a_planned_path_to_each_goal() {
    let w = world("tree-sparse-1");
    let (pc, qc) = (NbvConfig::default(), QualityConfig::default());
    let ec = ExploreConfig { max_goals: 2, ..ExploreConfig::default() };
    let gt = Sim::<3>::new(&w, sim_cfg(2)).unwrap().ground_truth();
    let gt = sylva_env::grid::Grid { spec: gt.spec, data: gt.data.iter().map(|&v| v as f32).collect() };
    let cfg = SimConfig { mode: Mode::Husky, ..sim_cfg(2) };
    let mut p = goal::make::<3>(PolicyKind::ClosestFrontier, 1);
    let rows = explore(&w, cfg, p.as_mut(), &pc, &ec, &qc, None, &gt).unwrap();
    assert_eq!(rows.len(), 3);
    for r in &rows[1..] {
        // Driven along a planned path: the distance grows with every goal.
        assert!(r.path_m > 0.5, "{r:?}");
    }
    assert!(rows[2].discovered >= rows[0].discovered && rows[2].path_m > rows[1].path_m);
}
