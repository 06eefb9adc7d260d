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

/// A 2D test world for the tree planners: a 20 m × 10 m map at 0.1 m, known free within 6 m of
/// (2.5, 5.5) (one scan of clearing rays), unknown elsewhere, and `wall` (points hit twice:
/// p above the threshold).
struct Plane {
    map: OccupancyMap<2>,
    stats: ViewpointStats<2>,
    costmap: Costmap,
    dist: Vec<u32>,
    no_go: sylva_env::grid::Grid<bool, 2>,
    lidar: LidarConfig,
}

const START: [f32; 2] = [2.5, 5.5];

impl Plane {
    fn new(known_radius: f32, wall: &[[f32; 2]]) -> Plane {
        use sylva_env::grid::ScanPoint;
        let mc = MapConfig { res: 0.1, ..MapConfig::default() };
        let mut map = OccupancyMap::<2>::new(GridSpec::new([0.0, 0.0], 0.1, [200, 100]), &mc);
        let fan: Vec<ScanPoint<2>> = (0..3600)
            .map(|k| {
                let a = k as f32 * std::f32::consts::TAU / 3600.0;
                ScanPoint {
                    p: [START[0] + known_radius * a.cos(), START[1] + known_radius * a.sin()],
                    ground: true,
                }
            })
            .collect();
        map.integrate(START, &fan);
        let hits: Vec<ScanPoint<2>> = wall.iter().map(|&p| ScanPoint { p, ground: false }).collect();
        for _ in 0..3 {
            map.integrate(START, &hits);
        }
        let stats = ViewpointStats::<2>::new(GridSpec::new([0.0, 0.0], 1.0, [20, 10]), 64);
        let costmap = costmap(&[".........."; 20]);
        let dist = costmap.bfs([2, 5]);
        let tq = OccupancyMap::<2>::quantize(0.8);
        let no_go = sylva_env::grid::Grid::from_fn(map.spec, |i| {
            let c = map.spec.unlinear(i);
            !map.is_known_at(c) || map.exceeds_at(c, tq)
        });
        let lidar = config::load::<LidarConfig>("lidars", "planar-360").unwrap().0;
        Plane { map, stats, costmap, dist, no_go, lidar }
    }

    fn view<'a>(&'a self, cfg: &'a NbvConfig) -> View<'a, 2> {
        self.view_from(START, cfg)
    }

    fn view_from<'a>(&'a self, robot: [f32; 2], cfg: &'a NbvConfig) -> View<'a, 2> {
        View {
            costmap: &self.costmap,
            dist: &self.dist,
            robot_cell: self.costmap.cell_at(robot).unwrap(),
            robot,
            sensor_z: 0.42,
            map: &self.map,
            stats: &self.stats,
            predictor: None,
            cfg,
            no_go: &self.no_go,
            lidar: &self.lidar,
        }
    }
}

#[test]
fn the_unknown_volume_is_the_area_the_rays_reach_before_an_obstacle() {
    use goal::rh_nbv::{gain_dirs, unknown_volume};
    let p = Plane::new(0.5, &[]);
    let lidar = config::load::<LidarConfig>("lidars", "planar-360").unwrap().0;
    let dirs = gain_dirs(&lidar, 360);
    let tq = OccupancyMap::<2>::quantize(0.8);
    // Far from the known disc: every voxel within 2 m is unknown, π·2² m² (the rays, 1° apart,
    // miss a few voxels at the rim).
    let open = unknown_volume(&p.map, [12.5, 5.5], 0.42, &dirs, 2.0, tq, f32::INFINITY);
    let disc = std::f64::consts::PI * 4.0;
    assert!(open > 0.95 * disc && open < 1.1 * disc, "{open} against {disc}");
    // Inside the known disc, only the ring between 0.5 m (known) and 2 m.
    let ring = unknown_volume(&p.map, START, 0.42, &dirs, 2.0, tq, f32::INFINITY);
    let expect = std::f64::consts::PI * (4.0 - 0.25);
    assert!((ring - expect).abs() < 0.08 * expect, "{ring} against {expect}");
    // A wall 1 m east of the start, from y = 3.5 to 7.5, stops the rays that reach it.
    let wall: Vec<[f32; 2]> = (0..40).map(|k| [START[0] + 1.05, 3.55 + k as f32 * 0.1]).collect();
    let w = Plane::new(0.5, &wall);
    let blocked = unknown_volume(&w.map, START, 0.42, &dirs, 2.0, tq, f32::INFINITY);
    // Behind the wall: the disc's segment beyond the wall, 2.29 m², is hidden; the hits'
    // rays have cleared the triangle before it, at most 2.05 m² more.
    assert!(blocked < ring - 2.0 && blocked > ring - 4.6, "{blocked} against {ring}");
}

#[test]
fn in_3d_the_gain_counts_only_the_unknown_voxels_below_gain_max_z() {
    use goal::rh_nbv::unknown_volume;
    // A never-observed 3D map of 0.1 m voxels; one beam east and one straight up, 1 m each, from
    // (0.55, 0.55, 0.42): voxel x-columns 5..=15 of layer 4, and layers 4..=14 of column (5, 5).
    let mc = MapConfig { res: 0.1, ..MapConfig::default() };
    let map = OccupancyMap::<3>::new(GridSpec::new([0.0, 0.0, 0.0], 0.1, [30, 30, 20]), &mc);
    let dirs = [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]];
    let tq = OccupancyMap::<3>::quantize(0.8);
    let v = |max_z: f32| unknown_volume(&map, [0.55, 0.55], 0.42, &dirs, 1.0, tq, max_z);
    // 11 + 11 voxels, the origin's counted once.
    assert!((v(f32::INFINITY) - 21e-3).abs() < 1e-9, "{}", v(f32::INFINITY));
    // Below 0.8 m: layers 0..8, so the whole east beam and layers 4..=7 of the upward one.
    assert!((v(0.8) - 14e-3).abs() < 1e-9, "{}", v(0.8));
    // Below 0.4 m: nothing the beams cross.
    assert_eq!(v(0.4), 0.0);
}

#[test]
fn rh_nbv_executes_the_first_edge_of_the_best_branch_and_seeds_the_next_tree_with_the_rest() {
    use goal::rh_nbv::{gain_dirs, plan, unknown_volume};
    use rand::SeedableRng;
    let p = Plane::new(6.0, &[]);
    let mut cfg = NbvConfig::default();
    cfg.rh_nbv.gain_range = Some(3.0);
    let view = p.view(&cfg);
    let dirs = gain_dirs(&p.lidar, cfg.rh_nbv.gain_azimuths);
    let tq = OccupancyMap::<2>::quantize(cfg.occupied_threshold);
    let gain = |q: [f32; 2]| unknown_volume(&p.map, q, 0.42, &dirs, 3.0, tq, f32::INFINITY);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let t = plan(&view, &[], &mut rng, gain);
    // Every score is the parent's plus the node's gain discounted by exp(−λ · path length).
    for (i, n) in t.tree.nodes.iter().enumerate().skip(1) {
        let own = gain([n.p[0] as f32, n.p[1] as f32]) * (-0.5 * n.cost).exp();
        assert!((t.score[i] - t.score[n.parent.unwrap()] - own).abs() < 1e-9);
    }
    assert!(t.tree.nodes.len() > cfg.rh_nbv.min_nodes, "grown to min_nodes and past them to a gain");
    let best = (1..t.score.len()).max_by(|&a, &b| t.score[a].total_cmp(&t.score[b]).then(b.cmp(&a))).unwrap();
    assert_eq!(t.best, best);
    // The only unknown ground within 3 m of the known disc lies east (the map ends at x = 0):
    // the best branch heads there.
    let branch = t.branch();
    assert!(branch.last().unwrap()[0] > START[0] as f64 + 1.0, "{branch:?}");
    // The policy: the same tree for the same seed; the goal is the first edge's end, 1 m away.
    let mut policy = goal::make::<2>(PolicyKind::RhNbv, 0);
    let d = policy.choose(&view).expect("a goal");
    let first = {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let t = plan(&view, &[], &mut rng, gain);
        t.branch()
    };
    assert_eq!(d.goal, [first[1][0] as f32, first[1][1] as f32]);
    let step = ((d.goal[0] - START[0]).powi(2) + (d.goal[1] - START[1]).powi(2)).sqrt();
    assert!((step - 1.0).abs() < 1e-5, "one edge of extension_range: {step}");
    // The next tree starts with the rest of the branch: from the first edge's end, its points
    // are the tree's first nodes.
    let rest = &first[2..];
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let next = plan(&p.view_from(d.goal, &cfg), rest, &mut rng, gain);
    assert!(!rest.is_empty());
    for (k, q) in rest.iter().enumerate() {
        let n = next.tree.nodes[1 + k].p;
        assert!((n[0] - q[0]).abs() < 1e-9 && (n[1] - q[1]).abs() < 1e-9, "remembered node {k}");
    }
    // Known everywhere: no gain in a full tree ends the exploration.
    let all = Plane::new(30.0, &[]);
    assert!(goal::make::<2>(PolicyKind::RhNbv, 0).choose(&all.view(&cfg)).is_none());
}

#[test]
#[allow(clippy::needless_range_loop)]
fn nbt_path_utilities_equal_each_path_scored_on_its_own_at_any_thread_count() {
    use goal::nbt::{grow, path_utilities};
    use goal::nbv::{arc_bits, blocker_cells, for_each_visible, stat_gain};
    use rand::SeedableRng;
    use sylva_env::stats::{CellStats, sector};
    let w = world("tree-sparse-1");
    let mut cfg = NbvConfig::default();
    cfg.nbt.samples = 40;
    cfg.nbt.aggregate = goal::nbt::PerStat::all(Aggregate::Mean);
    let pred = Predictor::builtin(3);
    let mut sim = Sim::<3>::new(&w, sim_cfg(4)).unwrap();
    sim.map.track_above(10, cfg.occupied_threshold);
    sim.scan();
    sim.teleport([3.0, 0.0]);
    let proj = sim.project();
    let plan = PlanningState::new(&sim, &proj, &cfg).unwrap();
    let view = plan.view(&sim, &cfg, Some(&pred));
    let tree = grow(&view, &mut rand_chacha::ChaCha8Rng::seed_from_u64(3));
    assert!(tree.nodes.len() > 20);
    let g = &sim.stats.spec;
    let blockers = blocker_cells(&sim.map, g, cfg.occupied_threshold);
    let tq = OccupancyMap::<3>::quantize(cfg.occupied_threshold);
    let visible: Vec<Vec<(usize, [f32; 3])>> = tree
        .nodes
        .iter()
        .map(|n| {
            let mut v = Vec::new();
            let o = [n.p[0] as f32, n.p[1] as f32, 0.42];
            for_each_visible(&sim.map, g, o, cfg.sensor_range, tq, &blockers, |i, c| v.push((i, c)));
            v
        })
        .collect();
    let pool = |n| rayon::ThreadPoolBuilder::new().num_threads(n).build().unwrap();
    // The same tree's utilities with the gains summed instead of averaged.
    let sum_cfg = {
        let mut c = cfg.clone();
        c.nbt.aggregate = goal::nbt::PerStat::all(Aggregate::Sum);
        c
    };
    let sum_view = plan.view(&sim, &sum_cfg, Some(&pred));
    for stat in [Stat::NObs, Stat::RMin, Stat::NOmega, Stat::Sigma, Stat::Quality] {
        let fast = path_utilities(&view, stat, &tree);
        assert_eq!(fast, pool(1).install(|| path_utilities(&view, stat, &tree)), "1 thread");
        assert_eq!(fast, pool(2).install(|| path_utilities(&view, stat, &tree)), "2 threads");
        assert_eq!(fast[0], f64::NEG_INFINITY);
        let summed = path_utilities(&sum_view, stat, &tree);
        for n in 1..tree.nodes.len() {
            // The path's nodes, root excluded, and each cuboid's views along it.
            let mut path = vec![n];
            while let Some(p) = tree.nodes[*path.last().unwrap()].parent {
                path.push(p);
            }
            path.reverse();
            let mut views: std::collections::BTreeMap<usize, (u32, f32, u32, [f32; 3])> = Default::default();
            for w in path.windows(2) {
                let (from, at) = (tree.nodes[w[0]].p, tree.nodes[w[1]].p);
                for &(i, c) in &visible[w[1]] {
                    let e = views.entry(i).or_insert((0, f32::INFINITY, 0, [0.0; 3]));
                    let v = [at[0] as f32 - c[0], at[1] as f32 - c[1], 0.42 - c[2]];
                    let r = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
                    e.0 += 1;
                    e.1 = e.1.min(r);
                    e.2 |= arc_bits(sector(from[0] as f32 - c[0], from[1] as f32 - c[1]), sector(v[0], v[1]));
                    for d in 0..3 {
                        e.3[d] += v[d] / r;
                    }
                }
            }
            let mut total = 0.0;
            for (&i, &(m, r, bits, sum)) in &views {
                let s = sim.stats.get(i);
                let s0 =
                    CellStats { r_min: if s.r_min.is_finite() { s.r_min } else { cfg.sensor_range }, ..s };
                let u = sim.stats.sum_u(i);
                let k = s.n_obs + m;
                let len = (0..3).map(|d| (u[d] + sum[d]).powi(2)).sum::<f32>().sqrt();
                let hat = CellStats {
                    n_obs: k,
                    r_min: s0.r_min.min(r),
                    n_omega: (sim.stats.omega_bits(i) | bits).count_ones(),
                    sigma_theta: if k <= 1 { 0.0 } else { (1.0 - len / k as f32).max(0.0) },
                };
                total += stat_gain(&cfg, Some(&pred), stat, &s0, &hat, blockers[i].is_some());
            }
            let e = if views.is_empty() { 0.0 } else { total / views.len() as f64 };
            let cost = cfg.alpha * tree.nodes[n].cost / cfg.search_range as f64;
            for (got, u, how) in [(fast[n], e - cost, "mean"), (summed[n], total - cost, "sum")] {
                assert!(
                    (got - u).abs() < 1e-9 * u.abs().max(1.0),
                    "{stat:?} node {n} ({how}): {got} against {u}"
                );
            }
        }
    }
    // The policy's first goal is the first viewpoint of the best path, at any thread count.
    let goal_of = |threads| {
        pool(threads)
            .install(|| goal::make::<3>(PolicyKind::Nbt(Stat::NObs), 9).choose(&view).map(|d| d.goal))
    };
    assert_eq!(goal_of(1), goal_of(2));
    let rh = |threads| {
        pool(threads)
            .install(|| goal::make::<3>(PolicyKind::RhNbv, 9).choose(&view).map(|d| (d.goal, d.utility)))
    };
    assert_eq!(rh(1), rh(2));
}
