//! The predictor file and the heatmap (SPEC §8).

use sylva_env::config;
use sylva_env::grid::MapConfig;
use sylva_env::predictor::{FEATURES, FORMAT, Heatmap, Predictor, Provenance, Table, VERSION};
use sylva_env::robot::{Mode, RobotConfig};
use sylva_env::sensor::LidarConfig;
use sylva_env::sim::{Route, Sim, SimConfig};
use sylva_env::world::{World, WorldConfig};

/// A table whose prediction falls with n_obs (bins [0, 5), [5, 20), [20, ∞)) and ignores the rest.
fn table(values: [f32; 3]) -> Table {
    Table {
        norm_min: vec![0.0; 4],
        norm_max: vec![1.0; 4],
        edges: vec![vec![0.0, 5.0, 20.0, 1e9], vec![0.0, 100.0], vec![0.0, 33.0], vec![0.0, 1.0]],
        values: values.to_vec(),
        r2_vs_forest: 1.0,
        r2_test: 0.5,
    }
}

fn predictor() -> Predictor {
    Predictor {
        format: FORMAT.into(),
        version: VERSION,
        dims: 3,
        features: FEATURES.iter().map(|s| s.to_string()).collect(),
        cuboid: 10,
        res: 0.1,
        occ: table([1.5, 0.5, 0.1]),
        empty: table([500.0, 300.0, 100.0]),
        provenance: Provenance {
            created_by: "test".into(),
            study_config: "none".into(),
            experiments: 0,
            samples_occ: 0,
            samples_empty: 0,
            forest_r2_test_occ: 0.0,
            forest_r2_test_empty: 0.0,
        },
        prepared: Default::default(),
    }
}

#[test]
fn table_bins_and_quality() {
    let p = predictor();
    assert_eq!(p.occ.predict(&[0.0, 1.0, 1.0, 0.0]), 1.5);
    assert_eq!(p.occ.predict(&[5.0, 1.0, 1.0, 0.0]), 0.5, "an edge starts its bin");
    assert_eq!(p.occ.predict(&[1e12, -3.0, 99.0, 7.0]), 0.1, "outside the edges: the end bins");
    let s = sylva_env::stats::CellStats { n_obs: 30, r_min: 2.0, n_omega: 4, sigma_theta: 0.2 };
    // 1 − AHD / (√3 · 1 m) and 1 − L1 / 1000.
    assert!((p.quality(&s, true, 20.0) - (1.0 - 0.1 / 3f32.sqrt())).abs() < 1e-6);
    assert!((p.quality(&s, false, 20.0) - 0.9).abs() < 1e-6);
    let unseen = sylva_env::stats::CellStats { n_obs: 0, r_min: f32::INFINITY, n_omega: 0, sigma_theta: 0.0 };
    assert_eq!(p.quality(&unseen, false, 20.0), 0.0);
}

#[test]
fn file_round_trip_and_bad_files() {
    let dir = std::env::temp_dir().join(format!("sylva-pred-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let f = dir.join("p.json");
    let p = predictor();
    p.save(&f).unwrap();
    assert_eq!(Predictor::load(&f).unwrap(), p);
    let text = std::fs::read_to_string(&f).unwrap();
    let bad = |name: &str, t: String, needle: &str| {
        let g = dir.join(name);
        std::fs::write(&g, t).unwrap();
        let e = Predictor::load(&g).unwrap_err();
        assert!(e.is_input() && e.to_string().contains(needle), "{name}: {e}");
        assert_eq!(e.to_string().lines().count(), 1);
    };
    bad("v.json", text.replace("\"version\": 1", "\"version\": 2"), "version 2");
    bad("f.json", text.replace("\"sigma_theta\"\n", "\"z\"\n"), "features");
    bad("t.json", text[..text.len() / 2].to_string(), "not a sylva predictor file");
    bad("n.json", text.replacen("1.5", "\"x\"", 1), "not a sylva predictor file");
    let mut short = p.clone();
    short.occ.values.pop();
    std::fs::write(dir.join("s.json"), serde_json::to_string(&short).unwrap()).unwrap();
    assert!(Predictor::load(&dir.join("s.json")).unwrap_err().to_string().contains("2 values, expected 3"));
    assert!(Predictor::load(&dir.join("missing.json")).unwrap_err().is_input());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn incremental_heatmap_equals_a_full_recomputation() {
    let w = std::sync::Arc::new(
        World::build(&config::load::<WorldConfig>("worlds", "tree-sparse-1").unwrap().0, None).unwrap(),
    );
    let cfg = SimConfig {
        lidar: config::load::<LidarConfig>("lidars", "os1-16").unwrap().0,
        map: MapConfig { height: 3.0, ..MapConfig::default() },
        robot: RobotConfig::default(),
        noise: 1,
        mode: Mode::Teleport,
        seed: 3,
        keep_scans: false,
    };
    let p = predictor();
    let mut sim = Sim::<3>::new(&w, cfg).unwrap();
    let mut inc = Heatmap::new(&sim.stats.spec);
    let mut recomputed = Vec::new();
    for k in 0..6 {
        sim.run(&Route::Random(1), |_, _| {}).unwrap();
        recomputed.push(inc.update(&p, &sim.stats, &sim.map, 0.8, 20.0));
        if k == 0 {
            assert!(inc.total() > 0.0);
        }
    }
    let mut full = Heatmap::new(&sim.stats.spec);
    full.update(&p, &sim.stats, &sim.map, 0.8, 20.0);
    assert_eq!(inc.values(), full.values());
    let sum: f64 = full.values().iter().map(|&v| v as f64).sum();
    assert_eq!((inc.total(), full.total()), (sum, sum), "the totals are the values' sum in order");
    // Tracking the threshold in the map gives the same heatmap as scanning the voxels.
    sim.map.track_above(10, 0.8);
    let mut tracked = Heatmap::new(&sim.stats.spec);
    tracked.update(&p, &sim.stats, &sim.map, 0.8, 20.0);
    assert_eq!(tracked.values(), full.values());
    // Later updates touch only the cuboids the new scans reached.
    assert!(recomputed[1..].iter().all(|&n| n < inc.values().len()), "{recomputed:?}");
    assert_eq!(full.update(&p, &sim.stats, &sim.map, 0.8, 20.0), 0, "nothing changed");
}

/// The scorer's bin lookups (integer features by value, f32 ones against edges rounded up to
/// f32) against `Table::predict`'s f64 comparisons: the same quality, bit for bit, on the
/// shipped predictors and the test table, at every edge, one f32 step either side of it, and
/// at random, NaN, ±∞ and huge values.
#[test]
fn scorer_lookups_equal_the_tables_comparisons() {
    use rand::{RngExt, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let max_range = 20.0;
    for p in [Predictor::builtin(2), Predictor::builtin(3), predictor()] {
        let scorer = p.scorer(max_range);
        let mut checked = 0;
        for (occupied, t) in [(true, &p.occ), (false, &p.empty)] {
            // Candidate values per feature: each edge, its f32 neighbours, and extremes.
            let around = |f: usize| -> Vec<f64> {
                let mut v: Vec<f64> = vec![0.0, -1.0, 1e30, f64::INFINITY, f64::NEG_INFINITY];
                for &e in &t.edges[f] {
                    let r = e as f32;
                    v.extend([
                        e,
                        r as f64,
                        r.next_up() as f64,
                        r.next_down() as f64,
                        e.floor(),
                        e.ceil() + 1.0,
                    ]);
                }
                v
            };
            let cand: [Vec<f64>; 4] = std::array::from_fn(around);
            for k in 0..20_000 {
                let pick = |f: usize, rng: &mut rand_chacha::ChaCha8Rng| -> f64 {
                    if k % 3 == 0 {
                        rng.random_range(-0.5..1.5) * t.edges[f].last().unwrap()
                    } else {
                        cand[f][rng.random_range(0..cand[f].len())]
                    }
                };
                let int = |v: f64| if v.is_nan() { 0 } else { v.clamp(0.0, u32::MAX as f64) as u32 };
                let mut s = sylva_env::stats::CellStats {
                    n_obs: int(pick(0, &mut rng)).max(1),
                    r_min: pick(1, &mut rng) as f32,
                    n_omega: int(pick(2, &mut rng)),
                    sigma_theta: pick(3, &mut rng) as f32,
                };
                if k % 97 == 0 {
                    s.sigma_theta = f32::NAN;
                }
                if k % 89 == 0 {
                    s.n_obs = u32::MAX - k as u32;
                }
                let r = if s.r_min.is_finite() { s.r_min } else { max_range };
                let x = [s.n_obs as f64, r as f64, s.n_omega as f64, s.sigma_theta as f64];
                let norm = if occupied { p.worst_ahd() } else { p.voxels() as f64 };
                let want = (1.0 - t.predict(&x) as f64 / norm).clamp(0.0, 1.0) as f32;
                let got = scorer.quality(&s, occupied);
                assert_eq!(got.to_bits(), want.to_bits(), "{s:?} occupied {occupied}: {got} vs {want}");
                checked += 1;
            }
        }
        assert_eq!(checked, 40_000);
    }
}
