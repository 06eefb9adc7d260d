//! End-to-end tests of the `sylva` binary: outputs, bad input, determinism.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn sylva(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_sylva")).args(args).output().expect("run sylva")
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sylva-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// Exit 2, exactly one line on stderr naming `needle`, no panic, nothing written at `out`.
fn assert_bad(args: &[&str], needle: &str, out: Option<&Path>) {
    let o = sylva(args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: one line, got: {err}");
    assert!(err.contains(needle), "{args:?}: `{needle}` not in: {err}");
    assert!(!err.contains("panicked") && !err.contains("backtrace"));
    if let Some(out) = out {
        assert!(!out.exists(), "{} was written", out.display());
    }
}

fn npy_header(path: &Path) -> String {
    let b = std::fs::read(path).unwrap();
    assert_eq!(&b[..6], b"\x93NUMPY");
    let len = u16::from_le_bytes([b[8], b[9]]) as usize;
    String::from_utf8_lossy(&b[10..10 + len]).into_owned()
}

#[test]
fn bad_input_is_one_line_exit_2_and_writes_nothing() {
    let out = tmp("bad");
    let o = out.to_str().unwrap();
    assert_bad(&["simulate", "--world", "nowhere", "--out", o], "unknown world preset `nowhere`", Some(&out));
    assert_bad(&["simulate", "--noise", "7", "--out", o], "--noise", Some(&out));
    assert_bad(&["simulate", "--route", "spiral:3", "--out", o], "--route", Some(&out));
    assert_bad(
        &["simulate", "--route", "front:99", "--world", "cross-single", "--out", o],
        "asset id 99",
        Some(&out),
    );
    assert_bad(&["simulate", "--lidar", "vlp-99", "--out", o], "unknown lidar preset", Some(&out));
    let dir = tmp("cfg");
    std::fs::create_dir_all(&dir).unwrap();
    let unknown_key = dir.join("w.toml");
    std::fs::write(&unknown_key, "asset = \"tree\"\nn_trees = 3\n").unwrap();
    assert_bad(
        &["simulate", "--world", unknown_key.to_str().unwrap(), "--out", o],
        "unknown field `n_trees`",
        Some(&out),
    );
    let malformed = dir.join("m.toml");
    std::fs::write(&malformed, "asset = \"tree\nn_assets = 3\n").unwrap();
    assert_bad(&["simulate", "--world", malformed.to_str().unwrap(), "--out", o], "m.toml:", Some(&out));
    let range = dir.join("r.toml");
    std::fs::write(&range, "asset = \"rect\"\nn_assets = 0\n").unwrap();
    assert_bad(
        &["simulate", "--world", range.to_str().unwrap(), "--out", o],
        "`n_assets` = 0 is out of range",
        Some(&out),
    );
    let badkind = dir.join("k.toml");
    std::fs::write(&badkind, "asset = \"rock\"\n").unwrap();
    assert_bad(&["simulate", "--world", badkind.to_str().unwrap(), "--out", o], "rock", Some(&out));
    let simcfg = dir.join("s.toml");
    std::fs::write(&simcfg, "[map]\nres = 0.0\n").unwrap();
    assert_bad(&["simulate", "--config", simcfg.to_str().unwrap(), "--out", o], "map.res", Some(&out));
    // An existing file as --out, and a path that cannot be created.
    let file = dir.join("file");
    std::fs::write(&file, "x").unwrap();
    assert_bad(&["simulate", "--out", file.to_str().unwrap()], "exists and is a file", None);
    assert_eq!(std::fs::read(&file).unwrap(), b"x");
    assert_bad(&["simulate", "--out", "/proc/sylva/x"], "--out /proc/sylva/x", None);
    assert_bad(
        &["map", "--scans", "/nonexistent", "--out", dir.join("m.npy").to_str().unwrap()],
        "--scans /nonexistent",
        None,
    );
    assert_bad(&["bench", "sim", "--world", "nope"], "unknown world preset", None);
    // The tree planners' parameters: each out of its range, or unknown, is a one-line error.
    let ev = dir.join("planners.toml");
    let base = std::fs::read_to_string("configs/eval-nbv-quick.toml").unwrap();
    for (table, bad) in [
        ("[policy.rh_nbv]\nlambda = -1.0\n", "`policy.rh_nbv.lambda` = -1 is out of range"),
        ("[policy.rh_nbv]\nmin_nodes = 0\n", "`policy.rh_nbv.min_nodes` = 0 is out of range"),
        ("[policy.rh_nbv]\nmax_nodes = 3\n", "`policy.rh_nbv.max_nodes` = 3 is out of range"),
        ("[policy.rh_nbv]\nextension_range = 0.0\n", "`policy.rh_nbv.extension_range` = 0 is out of range"),
        ("[policy.rh_nbv]\ngain_max_z = 0.0\n", "`policy.rh_nbv.gain_max_z` = 0 is out of range"),
        ("[policy.rh_nbv]\nnodes = 10\n", "unknown field `nodes`"),
        ("[policy.nbt]\nsamples = 0\n", "`policy.nbt.samples` = 0 is out of range"),
        ("[policy.nbt]\nstep = -2.0\n", "`policy.nbt.step` = -2 is out of range"),
        ("[policy.nbt]\nreplan_every = 0\n", "`policy.nbt.replan_every` = 0 is out of range"),
    ] {
        std::fs::write(&ev, format!("{base}\n{table}")).unwrap();
        assert_bad(&["eval", "nbv", "--config", ev.to_str().unwrap(), "--out", o], bad, Some(&out));
    }
}

#[test]
fn simulate_writes_every_output_and_map_replays_the_scans() {
    let out = tmp("sim");
    let o = sylva(&[
        "simulate",
        "--world",
        "cross-sparse-1",
        "--route",
        "random:3",
        "--noise",
        "1",
        "--scans",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in [
        "map.npy",
        "gt.npy",
        "grid.json",
        "stats.csv",
        "trajectory.csv",
        "topview.png",
        "map.ply",
        "assets.csv",
        "summary.json",
        "scans/origins.npy",
        "scans/scan_00000.npy",
        "scans/scan_00003.npy",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let grid: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("grid.json")).unwrap()).unwrap();
    assert_eq!(grid["origin"], serde_json::json!([-30.0, -30.0, 0.0]));
    assert_eq!(grid["shape"], serde_json::json!([600, 600, 60]));
    assert_eq!(grid["cuboid"], 10);
    assert!((grid["res"].as_f64().unwrap() - 0.1).abs() < 1e-6);
    let h = npy_header(&out.join("map.npy"));
    assert!(
        h.contains("'descr': '<f4'") && h.contains("'fortran_order': False") && h.contains("(600, 600, 60,"),
        "{h}"
    );
    assert!(npy_header(&out.join("gt.npy")).contains("'|u1'"));
    assert!(npy_header(&out.join("scans/origins.npy")).contains("(4, 3,"));
    let stats = std::fs::read_to_string(out.join("stats.csv")).unwrap();
    assert_eq!(stats.lines().next().unwrap(), "i,j,k,n_obs,r_min,n_omega,sigma_theta");
    assert!(stats.lines().count() > 100);
    let ply = std::fs::read(out.join("map.ply")).unwrap();
    assert!(ply.starts_with(b"ply\nformat binary_little_endian 1.0\n"));
    assert_eq!(std::fs::read_to_string(out.join("trajectory.csv")).unwrap().lines().count(), 5);

    // `sylva map` on the saved scans gives the same map where the two grids overlap.
    let m = out.join("replay.npy");
    let o = sylva(&[
        "map",
        "--scans",
        out.join("scans").to_str().unwrap(),
        "--res",
        "0.1",
        "--out",
        m.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("replay.json")).unwrap()).unwrap();
    let origin: Vec<f64> = meta["origin"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    let shape: Vec<usize> =
        meta["shape"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap() as usize).collect();
    for a in 0..3 {
        let k = origin[a] / 0.1;
        assert!((k - k.round()).abs() < 1e-3, "origin {origin:?} not a multiple of res");
    }
    let read = |p: &Path| -> Vec<f32> {
        let b = std::fs::read(p).unwrap();
        let len = u16::from_le_bytes([b[8], b[9]]) as usize;
        b[10 + len..].chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect()
    };
    let (sim_map, replay) = (read(&out.join("map.npy")), read(&m));
    let off: Vec<i64> =
        (0..3).map(|a| ((-30.0f64 * (a < 2) as i32 as f64 - origin[a]) / 0.1).round() as i64).collect();
    let (mut same, mut known) = (0usize, 0usize);
    for i in 0..600i64 {
        for j in 0..600i64 {
            for k in 0..60i64 {
                let (x, y, z) = (i + off[0], j + off[1], k + off[2]);
                if x < 0
                    || y < 0
                    || z < 0
                    || x >= shape[0] as i64
                    || y >= shape[1] as i64
                    || z >= shape[2] as i64
                {
                    continue;
                }
                let a = sim_map[((i * 600 + j) * 60 + k) as usize];
                let b = replay[((x * shape[1] as i64 + y) * shape[2] as i64 + z) as usize];
                if a != 0.5 || b != 0.5 {
                    known += 1;
                    same += ((a > 0.5) == (b > 0.5) && (a < 0.5) == (b < 0.5)) as usize;
                }
            }
        }
    }
    assert!(known > 100_000);
    assert!(same as f64 / known as f64 > 0.999, "{same}/{known}");
    // A second run into the same folder is refused.
    let again = sylva(&["simulate", "--route", "random:1", "--out", out.to_str().unwrap()]);
    assert_eq!(again.status.code(), Some(2));
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn same_seed_gives_byte_identical_maps_for_any_thread_count() {
    let (a, b) = (tmp("det1"), tmp("det2"));
    for (out, threads) in [(&a, "1"), (&b, "2")] {
        let o = sylva(&[
            "--threads",
            threads,
            "simulate",
            "--world",
            "tree-sparse-1",
            "--route",
            "random:3",
            "--noise",
            "2",
            "--seed",
            "4",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    for f in ["map.npy", "stats.csv", "trajectory.csv", "gt.npy"] {
        assert!(std::fs::read(a.join(f)).unwrap() == std::fs::read(b.join(f)).unwrap(), "{f} differs");
    }
    let _ = (std::fs::remove_dir_all(&a), std::fs::remove_dir_all(&b));
}

#[test]
fn two_dimensional_simulation_and_husky_mode() {
    let out = tmp("2d");
    let o = sylva(&[
        "simulate",
        "--dims",
        "2",
        "--world",
        "rect-single",
        "--mode",
        "husky",
        "--route",
        "lat:0",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(npy_header(&out.join("map.npy")).contains("(600, 600,"));
    let traj = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    // 13 m at ≤ 1 m/s with a scan every 0.1 s: at least 130 scans.
    assert!(traj.lines().count() > 130, "{}", traj.lines().count());
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn demo_writes_a_report_and_prints_its_path() {
    let out = tmp("demo");
    let o = sylva(&["demo", "--goals", "3", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let printed = String::from_utf8_lossy(&o.stdout).trim().to_string();
    assert!(Path::new(&printed).is_file(), "printed {printed}");
    assert!(out.join("3d/topview.png").is_file() && out.join("2d/topview.png").is_file());
    assert!(out.join("nbv/curves_tree.png").is_file() && out.join("nbv/summary.csv").is_file());
    assert!(std::fs::read_to_string(&printed).unwrap().contains("| closest-frontier | tree | 1 |"));
    // One recording (a GIF and its final map) of the same episode per policy of each shipped
    // policy's comparison, and a 3D view of them.
    for (task, policies) in [("quality-2d", 4), ("quality-3d", 3)] {
        let names: Vec<String> = std::fs::read_dir(out.join("tasks").join(task).join("record"))
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names.iter().filter(|n| n.ends_with(".gif")).count(), policies, "{task}");
        assert_eq!(names.iter().filter(|n| n.ends_with(".scene.json")).count(), policies, "{task}");
        assert!(out.join("tasks").join(task).join("view.html").is_file());
    }
    assert!(out.join("3d/view.html").is_file() && out.join("2d/view.html").is_file());
    // Running it again replaces the earlier report.
    assert!(sylva(&["demo", "--goals", "2", "--out", out.to_str().unwrap()]).status.success());
    let _ = std::fs::remove_dir_all(&out);
}

fn write_npy<T: npyz::AutoSerialize + Copy>(path: &Path, shape: &[u64], data: &[T]) {
    use npyz::WriterBuilder;
    let mut buf = Vec::new();
    let mut w = npyz::WriteOptions::new().default_dtype().shape(shape).writer(&mut buf).begin_nd().unwrap();
    w.extend(data.iter().copied()).unwrap();
    w.finish().unwrap();
    std::fs::write(path, buf).unwrap();
}

#[test]
fn quality_on_one_cuboid_pair_json_and_table() {
    let dir = tmp("quality");
    std::fs::create_dir_all(&dir).unwrap();
    // A 10×10×10 pair: a plane x = 4 in the ground truth, reconstructed one voxel off (x = 5).
    let mut gt = vec![0u8; 1000];
    let mut rec = vec![0.3f32; 1000];
    for j in 0..10 {
        for k in 0..10 {
            gt[(4 * 10 + j) * 10 + k] = 1;
            rec[(5 * 10 + j) * 10 + k] = 0.9;
        }
    }
    let (g, r) = (dir.join("gt.npy"), dir.join("rec.npy"));
    write_npy(&g, &[10, 10, 10], &gt);
    write_npy(&r, &[10, 10, 10], &rec);
    let o = sylva(&["quality", "--gt", g.to_str().unwrap(), "--rec", r.to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    let lines: Vec<serde_json::Value> = text.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(lines.len(), 2);
    let c = &lines[0];
    assert_eq!(c["index"], serde_json::json!([0, 0, 0]));
    assert_eq!((c["set"].as_str(), c["observed"].as_bool()), (Some("occ"), Some(true)));
    // One voxel (0.1 m = d_r) apart: all covered and accurate, AHD = 0.1 m.
    assert_eq!((c["cov"].as_f64(), c["acc"].as_f64()), (Some(1.0), Some(1.0)));
    assert!((c["ahd"].as_f64().unwrap() - 0.1).abs() < 1e-9);
    // KAP: TP 0, FP 100, FN 100, TN 800 → f_c = (900·900 + 100·100)/1000 = 820, KAP = −20/180.
    assert!((c["kap"].as_f64().unwrap() + 20.0 / 180.0).abs() < 1e-9);
    assert!(c["l1"].is_null() && c["wd_occ"].as_f64().unwrap() > 0.0);
    let s = &lines[1];
    assert_eq!(
        (s["summary"].as_bool(), s["cuboids"].as_u64(), s["observed"].as_u64()),
        (Some(true), Some(1), Some(1))
    );
    assert!((s["q"].as_f64().unwrap() - 1.0).abs() < 1e-9, "Q = COV = 1");
    // Table and CSV.
    let csv = dir.join("q.csv");
    let o = sylva(&[
        "quality",
        "--gt",
        g.to_str().unwrap(),
        "--rec",
        r.to_str().unwrap(),
        "--csv",
        csv.to_str().unwrap(),
    ]);
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stdout).contains("Q 1.0000"));
    let c = std::fs::read_to_string(&csv).unwrap();
    assert!(c.starts_with("i,j,k,set,observed,cov,acc,ahd,kap,dkl,wd_occ,l1\n0,0,0,occ,1,1,1,"), "{c}");
    // A stricter registration distance: nothing is within 0.05 m.
    let o = sylva(&[
        "quality",
        "--gt",
        g.to_str().unwrap(),
        "--rec",
        r.to_str().unwrap(),
        "--reg-dist",
        "0.05",
        "--json",
    ]);
    let first: serde_json::Value =
        serde_json::from_str(String::from_utf8_lossy(&o.stdout).lines().next().unwrap()).unwrap();
    assert_eq!(first["cov"].as_f64(), Some(0.0));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn quality_2d_uint8_reconstruction_and_bad_arrays() {
    let dir = tmp("quality-bad");
    std::fs::create_dir_all(&dir).unwrap();
    let p = |n: &str| dir.join(n);
    // 2D, 20×10 at 5-pixel cuboids: 8 cuboids; uint8 reconstruction read as v / 255.
    write_npy(&p("g2.npy"), &[20, 10], &[0u8; 200]);
    write_npy(&p("r2.npy"), &[20, 10], &[51u8; 200]); // p = 0.2 everywhere: observed empty
    let o = sylva(&[
        "quality",
        "--gt",
        p("g2.npy").to_str().unwrap(),
        "--rec",
        p("r2.npy").to_str().unwrap(),
        "--cuboid",
        "5",
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    let last: serde_json::Value = serde_json::from_str(text.lines().last().unwrap()).unwrap();
    assert_eq!(last["cuboids"].as_u64(), Some(8));
    assert!((last["q"].as_f64().unwrap() - 0.8).abs() < 1e-6, "1 − L1/N = 1 − 0.2");
    // Bad arrays: one line, exit 2.
    write_npy(&p("i4.npy"), &[10, 10], &vec![0i32; 100]);
    write_npy(&p("f3.npy"), &[10, 10, 10], &vec![0.5f32; 1000]);
    let mut nan = vec![0.5f32; 100];
    nan[7] = f32::NAN;
    write_npy(&p("nan.npy"), &[10, 10], &nan);
    write_npy(&p("big.npy"), &[10, 10], &vec![1.5f32; 100]);
    write_npy(&p("odd.npy"), &[10, 15], &[0u8; 150]);
    write_npy(&p("oddr.npy"), &[10, 15], &vec![0.5f32; 150]);
    let good = std::fs::read(p("r2.npy")).unwrap();
    std::fs::write(p("trunc.npy"), &good[..good.len() - 50]).unwrap();
    std::fs::write(p("text.npy"), "not an array").unwrap();
    let g = p("g2.npy");
    let gs = g.to_str().unwrap();
    let q = |gt: &str, rec: &Path| -> Vec<String> {
        vec![
            "quality".into(),
            "--gt".into(),
            gt.into(),
            "--rec".into(),
            rec.to_str().unwrap().into(),
            "--cuboid".into(),
            "5".into(),
        ]
    };
    let run = |args: Vec<String>, needle: &str| {
        let a: Vec<&str> = args.iter().map(|s| s.as_str()).collect();
        assert_bad(&a, needle, None);
    };
    run(q(gs, &p("f3.npy")), "must be the same grid");
    run(q(gs, &p("i4.npy")), "dtype <i4 is not supported");
    run(q(gs, &p("nan.npy")), "not finite");
    run(q(gs, &p("big.npy")), "not a probability");
    run(q(gs, &p("trunc.npy")), "truncated");
    run(q(gs, &p("text.npy")), "not a .npy file");
    run(q(gs, &p("missing.npy")), "missing.npy");
    let mut odd = q(p("odd.npy").to_str().unwrap(), &p("oddr.npy"));
    odd[6] = "10".into();
    run(odd, "not a multiple of the cuboid side");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn study_metrics_quick_writes_every_output() {
    let out = tmp("study");
    let o = sylva(&[
        "study",
        "metrics",
        "--config",
        "configs/study-metrics-quick.toml",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in [
        "curves.csv",
        "curves_rect.png",
        "curves_tree.png",
        "pr.csv",
        "pr.png",
        "experimental.csv",
        "hist_cross.png",
        "correlation.csv",
        "correlation.png",
        "report.md",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let curves = std::fs::read_to_string(out.join("curves.csv")).unwrap();
    assert_eq!(
        curves.lines().next().unwrap(),
        "world,cuboid,model,iteration,level,cov,acc,ahd,kap,dkl,wd_occ"
    );
    // 2 worlds × 3 cuboids × 6 models × (0, 100, ..., 1000) = 11 records each.
    assert_eq!(curves.lines().count() - 1, 2 * 3 * 6 * 11);
    // Iteration 0 is the ground truth itself: COV = ACC = KAP = 1, AHD = 0.
    for l in curves.lines().skip(1).filter(|l| l.split(',').nth(3) == Some("0")) {
        let v: Vec<f64> = l.split(',').skip(5).map(|x| x.parse().unwrap()).collect();
        assert_eq!((v[0], v[1], v[2], v[3]), (1.0, 1.0, 0.0, 1.0), "{l}");
    }
    let pr = std::fs::read_to_string(out.join("pr.csv")).unwrap();
    // 6 metrics × 10 thresholds × (all + 2 world types).
    assert_eq!(pr.lines().count() - 1, 6 * 10 * 3);
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("| AHD |") && report.contains("Table 4.7"));
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn study_config_errors_name_the_key() {
    let dir = tmp("study-bad");
    std::fs::create_dir_all(&dir).unwrap();
    let cfg = dir.join("s.toml");
    std::fs::write(&cfg, "[degradation]\nworlds = [\"rect-sparse-1\"]\ncuboids_per_world = 0\nrecord_every = 10\n[experimental]\nworlds = []\nnoise = [0]\ngoals = 1\n").unwrap();
    let out = dir.join("out");
    assert_bad(
        &["study", "metrics", "--config", cfg.to_str().unwrap(), "--out", out.to_str().unwrap()],
        "degradation.cuboids_per_world",
        Some(&out),
    );
    std::fs::write(&cfg, "[degradation]\nworlds = [\"moon-1\"]\ncuboids_per_world = 1\nrecord_every = 10\n[experimental]\nworlds = []\nnoise = [0]\ngoals = 1\n").unwrap();
    assert_bad(
        &["study", "metrics", "--config", cfg.to_str().unwrap(), "--out", out.to_str().unwrap()],
        "unknown world preset `moon-1`",
        Some(&out),
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn study_viewpoints_quick_dataset_and_tests() {
    let out = tmp("viewpoints");
    let o = sylva(&[
        "study",
        "viewpoints",
        "--config",
        "configs/study-viewpoints-quick.toml",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let data = std::fs::read_to_string(out.join("dataset.csv")).unwrap();
    assert_eq!(
        data.lines().next().unwrap(),
        "experiment,world,noise,i,j,k,z,set,observed,n_obs,r_min,n_omega,sigma_theta,ahd,l1"
    );
    // 3 experiments × 58 × 58 × 3 cuboids of the region of interest.
    assert_eq!(data.lines().count() - 1, 3 * 58 * 58 * 3);
    for l in data.lines().skip(1) {
        let f: Vec<&str> = l.split(',').collect();
        // Exactly one of AHD (occ) and L1 (empty); unobserved cuboids were never seen by a ray.
        assert_eq!(f[7] == "occ", !f[13].is_empty());
        assert_eq!(f[7] == "empty", !f[14].is_empty());
    }
    let tests = std::fs::read_to_string(out.join("tests.csv")).unwrap();
    // 3 experiments × 2 sets × 4 statistics.
    assert_eq!(tests.lines().count() - 1, 24);
    for l in tests.lines().skip(1) {
        let p: f64 = l.rsplit(',').next().unwrap().parse().unwrap();
        assert!((0.0..=1.0).contains(&p), "{l}");
    }
    assert!(std::fs::read_to_string(out.join("table_5_3.md")).unwrap().contains("| U_occ | n_obs |"));
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("## Predictor") && report.contains("| U_occ |"), "{report}");
    let r2: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("r2.json")).unwrap()).unwrap();
    for set in ["occ", "empty"] {
        let (train, test) = (r2[set]["train"].as_f64().unwrap(), r2[set]["test"].as_f64().unwrap());
        assert!(train > test && train > 0.5, "{set}: {train} {test}");
    }
    assert!(r2["by_world"]["tree"]["occ"]["test"].is_number());
    let imp = std::fs::read_to_string(out.join("importance.csv")).unwrap();
    assert_eq!(imp.lines().count(), 1 + 2 * 4);
    for f in [
        "spearman_occ.csv",
        "spearman_empty.csv",
        "confusion_occ.csv",
        "confusion_empty.csv",
        "quality_vs_statistics.png",
        "z_layers.png",
        "importance.png",
        "spearman_occ.png",
        "confusion_empty.png",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn predictor_train_and_inspect() {
    let dir = tmp("predictor");
    std::fs::create_dir_all(&dir).unwrap();
    let f = dir.join("p.json");
    let o = sylva(&[
        "predictor",
        "train",
        "--config",
        "configs/study-viewpoints-quick.toml",
        "--out",
        f.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = sylva(&["predictor", "inspect", f.to_str().unwrap()]);
    assert!(o.status.success());
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("sylva-predictor version 1: 3D") && text.contains("R² vs forest"), "{text}");
    // The shipped default loads too.
    assert!(sylva(&["predictor", "inspect", "predictors/default-3d.json"]).status.success());
    std::fs::write(dir.join("bad.json"), "{\"format\": 3}").unwrap();
    assert_bad(
        &["predictor", "inspect", dir.join("bad.json").to_str().unwrap()],
        "not a sylva predictor file",
        None,
    );
    assert_bad(&["predictor", "inspect", dir.join("none.json").to_str().unwrap()], "none.json", None);
    assert_bad(
        &[
            "predictor",
            "train",
            "--config",
            "configs/study-viewpoints-quick.toml",
            "--out",
            f.to_str().unwrap(),
        ],
        "exists",
        None,
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// A CSV file's rows, each a map from column name to text.
fn rows(path: &Path) -> Vec<std::collections::HashMap<String, String>> {
    csv::Reader::from_path(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .deserialize()
        .map(|r| r.unwrap())
        .collect()
}

/// A CSV file's header.
fn header(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap().lines().next().unwrap_or_default().to_string()
}

/// The number in column `c` of `row`.
fn num(row: &std::collections::HashMap<String, String>, c: &str) -> f64 {
    row[c].parse().unwrap_or_else(|_| panic!("{c} = `{}` is not a number", row[c]))
}

/// A CSV file without its wall-clock column `decision_ms`.
fn timeless(path: &Path) -> Vec<std::collections::HashMap<String, String>> {
    rows(path)
        .into_iter()
        .map(|mut r| {
            r.remove("decision_ms");
            r
        })
        .collect()
}

/// Two tables with the same cells: equal text, or numbers within `tol` (a merge reads the
/// episodes as the files hold them, to 6 decimals).
fn assert_close(
    a: &[std::collections::HashMap<String, String>],
    b: &[std::collections::HashMap<String, String>],
    tol: f64,
) {
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(b) {
        assert_eq!(x.len(), y.len());
        for (k, v) in x {
            let w = &y[k];
            let near = matches!((v.parse::<f64>(), w.parse::<f64>()), (Ok(p), Ok(q)) if (p - q).abs() <= tol);
            assert!(v == w || near, "{k}: {v} against {w}");
        }
    }
}

#[test]
fn eval_nbv_quick_writes_steps_summary_curves_and_report() {
    let out = tmp("eval");
    let args = [
        "eval",
        "nbv",
        "--config",
        "configs/eval-nbv-quick.toml",
        "--max-goals",
        "4",
        "--policies",
        "nbv-nobs,closest-frontier,random-free",
        "--out",
        out.to_str().unwrap(),
    ];
    let o = sylva(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary = rows(&out.join("summary.csv"));
    assert!(
        header(&out.join("summary.csv"))
            .starts_with("policy,world,runs,q_auc,final_q,goals_to_70,decision_ms,")
    );
    assert_eq!(summary.len(), 3);
    assert_eq!(
        (summary[0]["policy"].as_str(), summary[0]["world"].as_str(), summary[0]["runs"].as_str()),
        ("nbv-nobs", "tree", "1")
    );
    // One run per policy: the interval of a mean is the point; the NBV policy is compared with
    // the better of the two baselines, over the one run.
    for r in &summary {
        assert_eq!(num(r, "q_auc_lo"), num(r, "q_auc"));
        assert_eq!(num(r, "q_auc_hi"), num(r, "q_auc"));
        // Q's parts, with their intervals.
        assert!((0.0..=1.0).contains(&num(r, "q_auc_occ")) && (0.0..=1.0).contains(&num(r, "q_auc_empty")));
        assert_eq!(
            (num(r, "q_auc_occ_lo"), num(r, "q_auc_occ_hi")),
            (num(r, "q_auc_occ"), num(r, "q_auc_occ"))
        );
    }
    let best = if num(&summary[1], "q_auc") >= num(&summary[2], "q_auc") { 1 } else { 2 };
    let d = num(&summary[0], "diff_q_auc");
    assert!((d - (num(&summary[0], "q_auc") - num(&summary[best], "q_auc"))).abs() < 2e-6, "{d}");
    assert_eq!(summary[best]["diff_q_auc"], "", "the best baseline is not compared with itself");
    let cmp = rows(&out.join("comparisons.csv"));
    assert!(cmp.iter().any(|c| c["policy"] == "nbv-nobs"
        && c["measure"] == "q_auc"
        && c["group"] == "tree"
        && c["pairs"] == "1"));
    assert!(header(&out.join("steps.csv")).starts_with(
        "policy,world,seed,noise,run,step,discovered,q,q_ahd,q_all,path_m,decision_ms,q_minmax,q_occ,n_occ,q_empty,n_empty"
    ));
    // The start and up to 4 goals per policy.
    let steps = rows(&out.join("steps.csv"));
    assert!((3..=15).contains(&steps.len()), "{} step rows", steps.len());
    // The tree planners: a next-best-trajectory policy is also compared with its one-step form.
    let trees = tmp("eval-trees");
    let o = sylva(&[
        "eval",
        "nbv",
        "--config",
        "configs/eval-nbv-quick.toml",
        "--max-goals",
        "3",
        "--policies",
        "nbv-nobs,nbt-nobs,rh-nbv",
        "--out",
        trees.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary = rows(&trees.join("summary.csv"));
    let q = |p: &str| num(summary.iter().find(|r| r["policy"] == p).unwrap(), "q_auc");
    let one_step: Vec<_> =
        rows(&trees.join("comparisons.csv")).into_iter().filter(|c| c["against"] == "one-step").collect();
    assert_eq!(one_step.len(), 5, "q_auc, final_q, q_auc_occ, q_auc_empty and q_auc_common");
    assert!(one_step.iter().any(|c| c["measure"] == "q_auc_common" && c["pairs"] == "1"));
    let c = one_step.iter().find(|c| c["measure"] == "q_auc").unwrap();
    assert_eq!((c["policy"].as_str(), c["reference"].as_str()), ("nbt-nobs", "nbv-nobs"));
    assert!((num(c, "diff") - (q("nbt-nobs") - q("nbv-nobs"))).abs() < 2e-6);
    let report = std::fs::read_to_string(trees.join("report.md")).unwrap();
    assert!(report.contains("## Next-best trajectory against one-step NBV"));
    for r in &steps {
        assert!((0.0..=1.0).contains(&num(r, "discovered")) && (0.0..=1.0).contains(&num(r, "q")), "{r:?}");
    }
    assert!(out.join("curves_tree.png").is_file() && out.join("report.md").is_file());
    // The spelling without the subcommand writes the same folder.
    let alias = tmp("eval-alias");
    let mut a: Vec<&str> = args.iter().copied().filter(|&a| a != "nbv").collect();
    let n = a.len();
    a[n - 1] = alias.to_str().unwrap();
    assert!(sylva(&a).status.success());
    assert_eq!(timeless(&alias.join("summary.csv")), timeless(&out.join("summary.csv")));
    assert_eq!(timeless(&alias.join("steps.csv")), timeless(&out.join("steps.csv")));
    let _ = std::fs::remove_dir_all(&out);
    let _ = std::fs::remove_dir_all(&alias);
    // Bad input: one line, exit 2, nothing written.
    let bad = tmp("eval-bad");
    let b = bad.to_str().unwrap();
    assert_bad(&["eval", "nbv", "--policies", "nbv-foo", "--out", b], "unknown policy `nbv-foo`", Some(&bad));
    assert_bad(&["eval", "--noise", "0,5", "--out", b], "noise level 5", Some(&bad));
    assert_bad(&["eval", "nbv", "--worlds", "pine", "--out", b], "unknown asset `pine`", Some(&bad));
    assert_bad(&["eval", "--seeds", "x", "--out", b], "--seeds", Some(&bad));
    assert_bad(&["eval", "nbv", "--config", "nope.toml", "--out", b], "nope.toml", Some(&bad));
    assert_bad(&["eval"], "give a subcommand (nbv, task, merge", None);
    assert_bad(&["eval", "nbv", "--task", "quality-2d", "--out", b], "--task", Some(&bad));
    // The help lists the three subcommands.
    let help = String::from_utf8_lossy(&sylva(&["eval", "--help"]).stdout).into_owned();
    for sub in ["nbv", "task", "merge"] {
        assert!(help.lines().any(|l| l.trim_start().starts_with(sub)), "{help}");
    }
}

#[test]
fn eval_task_runs_policies_in_the_rl_env() {
    let out = tmp("eval-task");
    let args = [
        "eval",
        "task",
        "--task",
        "coverage-2d",
        "--seeds",
        "1",
        "--max-steps",
        "12",
        "--policies",
        "random,closest-frontier",
        "--out",
        out.to_str().unwrap(),
    ];
    let (pol, dest) = (9, 11);
    let o = sylva(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary = rows(&out.join("summary.csv"));
    assert!(header(&out.join("summary.csv")).starts_with(
        "policy,task,episodes,return_mean,coverage_auc,q_auc,steps_to_70,qroi_auc,stalled_share,decision_ms,"
    ));
    assert_eq!(summary.len(), 2);
    assert_eq!(
        (summary[0]["policy"].as_str(), summary[0]["task"].as_str(), summary[0]["episodes"].as_str()),
        ("random", "coverage-2d", "1")
    );
    assert_eq!(summary[1]["policy"], "closest-frontier");
    let episodes = rows(&out.join("episodes.csv"));
    assert!(
        header(&out.join("episodes.csv"))
            .starts_with("policy,task,seed,episode,world,steps,return,coverage_auc,q_auc,steps_to_70,")
    );
    for r in &episodes {
        // 12 steps at most, coverage_auc a ratio.
        assert!(num(r, "steps") <= 12.0, "{r:?}");
        assert!((0.0..=1.0).contains(&num(r, "coverage_auc")), "{r:?}");
        // qroi's parts: ratios, and qroi their weighted mean (so between them).
        let (occ, empty, qroi) = (num(r, "qocc_auc"), num(r, "qempty_auc"), num(r, "qroi_auc"));
        assert!((0.0..=1.0).contains(&occ) && (0.0..=1.0).contains(&empty), "{r:?}");
        assert!(qroi >= occ.min(empty) - 1e-6 && qroi <= occ.max(empty) + 1e-6, "{r:?}");
    }
    for (s, e) in summary.iter().zip(&episodes) {
        assert_eq!(num(s, "qocc_auc"), num(e, "qocc_auc"), "one episode: its value");
        assert_eq!(num(s, "qempty_auc"), num(e, "qempty_auc"));
    }
    // Both policies saw the same episode: the same world.
    assert_eq!(episodes[0]["world"], episodes[1]["world"]);
    // The summary's means, intervals and differences follow from the episodes (one each: the
    // interval of a mean is its point; the better baseline is compared with nobody).
    let best = if num(&episodes[0], "qroi_auc") >= num(&episodes[1], "qroi_auc") { 0 } else { 1 };
    let tie = num(&episodes[0], "qroi_auc") == num(&episodes[1], "qroi_auc");
    for (s, e) in summary.iter().zip(&episodes) {
        assert_eq!(num(s, "qroi_auc"), num(e, "qroi_auc"));
        assert_eq!((num(s, "qroi_auc_lo"), num(s, "qroi_auc_hi")), (num(e, "qroi_auc"), num(e, "qroi_auc")));
    }
    let other = 1 - best;
    assert_eq!(summary[best]["diff_qroi_auc"], "");
    let d = num(&summary[other], "diff_qroi_auc");
    assert!((d - (num(&episodes[other], "qroi_auc") - num(&episodes[best], "qroi_auc"))).abs() < 2e-6);
    let cmp = rows(&out.join("comparisons.csv"));
    let c = cmp.iter().find(|c| c["measure"] == "qroi_auc").unwrap();
    assert_eq!(
        (c["policy"].as_str(), c["reference"].as_str(), c["against"].as_str()),
        (summary[other]["policy"].as_str(), summary[best]["policy"].as_str(), "best-baseline")
    );
    assert_eq!(c["p_improve"], if tie { "0.5" } else { "0.0" }, "{c:?}");
    assert!(["worse", "tied"].contains(&c["verdict"].as_str()));
    assert!(
        header(&out.join("steps.csv"))
            == "policy,seed,episode,step,action,reward,discovered,q,heatmap_total,collision,qroi,qocc,qempty"
    );
    assert!(out.join("curves.png").is_file() && out.join("report.md").is_file());
    // The report's per-episode best of the two: the larger qroi_auc of their one episode.
    let top = episodes.iter().map(|r| num(r, "qroi_auc")).fold(f64::NEG_INFINITY, f64::max);
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        report.contains("Per-episode best of the 2 step policies")
            && report.contains(&format!("qroi_auc {top:.4}")),
        "{report}"
    );
    assert!(report.contains("## Against the best baseline"), "{report}");
    // Reproducible: a second run gives the same episodes (all but the wall-clock column), and
    // so does the spelling without the subcommand.
    let again = tmp("eval-task-2");
    let mut a: Vec<&str> = args.iter().copied().filter(|&a| a != "task").collect();
    a[dest - 1] = again.to_str().unwrap();
    assert!(sylva(&a).status.success());
    assert_eq!(timeless(&again.join("episodes.csv")), timeless(&out.join("episodes.csv")));
    assert_eq!(timeless(&again.join("summary.csv")), timeless(&out.join("summary.csv")));
    // --reference: every policy against it too.
    let refd = tmp("eval-task-ref");
    let mut a = args.to_vec();
    a[dest] = refd.to_str().unwrap();
    a.extend(["--reference", "random"]);
    assert!(sylva(&a).status.success());
    let cmp = rows(&refd.join("comparisons.csv"));
    assert!(cmp.iter().any(|c| c["against"] == "reference"
        && c["reference"] == "random"
        && c["policy"] == "closest-frontier"));
    let _ = std::fs::remove_dir_all(&refd);
    // --record 1: one GIF per policy with a frame per step (12 steps keep every step), the
    // episodes unchanged.
    let rec = tmp("eval-task-rec");
    let mut a = args.to_vec();
    a[dest] = rec.to_str().unwrap();
    a.extend(["--record", "1"]);
    assert!(sylva(&a).status.success());
    assert_eq!(timeless(&rec.join("episodes.csv")), timeless(&out.join("episodes.csv")));
    for r in &episodes {
        let gif = rec.join(format!("record/{}-1-0.gif", r["policy"]));
        let mut d = gif::DecodeOptions::new().read_info(std::fs::File::open(&gif).unwrap()).unwrap();
        let mut frames = 0;
        while d.read_next_frame().unwrap().is_some() {
            frames += 1;
        }
        assert_eq!(frames as f64, num(r, "steps") + 1.0, "{}", gif.display());
    }
    let bad_rec = tmp("eval-task-rec-bad");
    let mut a = args.to_vec();
    a[dest] = bad_rec.to_str().unwrap();
    a.extend(["--record", "2000"]);
    assert_bad(&a, "`--record` = 2000 is out of range", Some(&bad_rec));
    assert_bad(
        &["eval", "--record", "1", "--out", bad_rec.to_str().unwrap()],
        "--record needs --task",
        Some(&bad_rec),
    );
    // Each policy evaluated alone, then merged: the joint evaluation's files.
    let (one, two, merged, legacy) =
        (tmp("eval-task-one"), tmp("eval-task-two"), tmp("eval-task-merged"), tmp("eval-task-merged-2"));
    for (dir, p) in [(&one, "random"), (&two, "closest-frontier")] {
        let mut a = args;
        a[pol] = p;
        a[dest] = dir.to_str().unwrap();
        assert!(sylva(&a).status.success());
    }
    let (o1, o2, m) = (one.to_str().unwrap(), two.to_str().unwrap(), merged.to_str().unwrap());
    let o = sylva(&["eval", "merge", o1, o2, "--out", m]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let read = |d: &Path, f: &str| std::fs::read_to_string(d.join(f)).unwrap();
    assert_eq!(timeless(&merged.join("episodes.csv")), timeless(&out.join("episodes.csv")));
    assert_eq!(read(&merged, "steps.csv"), read(&out, "steps.csv"));
    assert_close(&timeless(&merged.join("summary.csv")), &timeless(&out.join("summary.csv")), 2e-6);
    assert_close(&rows(&merged.join("comparisons.csv")), &rows(&out.join("comparisons.csv")), 2e-6);
    assert!(merged.join("curves.png").is_file() && merged.join("report.md").is_file());
    // The spelling with --merge writes the same.
    let both = format!("{o1},{o2}");
    let o = sylva(&["eval", "--task", "coverage-2d", "--merge", &both, "--out", legacy.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(read(&legacy, "summary.csv"), read(&merged, "summary.csv"));
    // A policy twice, or another task's folder: one-line errors, nothing written.
    let bad = tmp("eval-task-merge-bad");
    let b = bad.to_str().unwrap();
    let o0 = out.to_str().unwrap();
    assert_bad(&["eval", "merge", o1, o0, "--out", b], "earlier folder", Some(&bad));
    assert_bad(
        &["eval", "merge", "--task", "quality-2d", o1, o2, "--out", b],
        "not `quality-2d`",
        Some(&bad),
    );
    assert_bad(
        &["eval", "--task", "coverage-2d", "--merge", &both, "--seeds", "3", "--out", b],
        "--seeds does not apply",
        Some(&bad),
    );
    assert_bad(&["eval", "merge", o1, "/nowhere/x", "--out", b], "/nowhere/x", Some(&bad));
    // A damaged folder: the file, line and column.
    std::fs::write(
        one.join("episodes.csv"),
        read(&one, "episodes.csv").replacen(",coverage-2d,1,0,", ",coverage-2d,one,0,", 1),
    )
    .unwrap();
    assert_bad(&["eval", "merge", o1, o2, "--out", b], "episodes.csv: line 2: column `seed`", Some(&bad));
    for d in [&out, &again, &one, &two, &merged, &legacy] {
        let _ = std::fs::remove_dir_all(d);
    }
    let bad = tmp("eval-task-bad");
    let b = bad.to_str().unwrap();
    assert_bad(&["eval", "task", "--task", "swim-2d", "--out", b], "swim-2d", Some(&bad));
    assert_bad(
        &["eval", "--task", "coverage-2d", "--noise", "1", "--out", b],
        "--noise does not apply",
        Some(&bad),
    );
    assert_bad(
        &["eval", "task", "--task", "coverage-2d", "--policies", "nbv-foo", "--out", b],
        "nbv-foo",
        Some(&bad),
    );
    assert_bad(
        &["eval", "task", "--task", "coverage-2d", "--episodes-per-seed", "0", "--out", b],
        "--episodes-per-seed",
        Some(&bad),
    );
    assert_bad(
        &[
            "eval",
            "task",
            "--task",
            "coverage-2d",
            "--policies",
            "random",
            "--reference",
            "nbv-rmin",
            "--out",
            b,
        ],
        "--reference `nbv-rmin`: not one of",
        Some(&bad),
    );
    assert_bad(&["eval", "task", "--task", "coverage-2d", "--noise", "1", "--out", b], "--noise", Some(&bad));
}

#[test]
fn bench_env_reports_json() {
    let o = sylva(&[
        "bench", "env", "--task", "coverage", "--dim", "2d", "--envs", "2", "--steps", "6", "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(v["steps_per_s"].as_f64().unwrap() > 0.0);
    assert_eq!(v["task"], "coverage-2d");
    assert_eq!(v["envs"], 2);
    assert!(v["scans_per_step"].as_f64().unwrap() >= 1.0);
    assert_bad(&["bench", "env", "--dim", "4d", "--json"], "--dim", None);
    // Counts outside their stated ranges: one-line errors (not a clamp, not a failed allocation).
    assert_bad(
        &["bench", "env", "--envs", "0", "--json"],
        "`--envs` = 0 is out of range (allowed 1 ..= 256)",
        None,
    );
    assert_bad(&["bench", "env", "--envs", "100000000", "--json"], "--envs", None);
    assert_bad(&["bench", "env", "--steps", "0", "--json"], "--steps", None);
    assert_bad(&["bench", "metrics", "--cuboids", "0", "--json"], "--cuboids", None);
    assert_bad(&["bench", "sim", "--scans-3d", "0", "--json"], "--scans-3d", None);
    assert_bad(&["bench", "predictor", "--scans", "1000000", "--json"], "--scans", None);
}

#[test]
fn bench_selfplay_and_learner_report_phases() {
    // smoke: 8 envs, episodes of 24 steps, so 30 timed steps hold resets and episode ends.
    let o = sylva(&["bench", "selfplay", "--config", "smoke", "--steps", "30", "--warmup", "0", "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["envs"], 8);
    assert_eq!(v["env_steps"], 240);
    let (secs, threads) = (v["seconds"].as_f64().unwrap(), v["threads"].as_f64().unwrap());
    let rate = v["env_steps_per_s"].as_f64().unwrap();
    assert!((rate - 240.0 / secs).abs() < 1e-6 * rate);
    assert!((v["env_steps_per_s_per_core"].as_f64().unwrap() - rate / threads).abs() < 1e-6 * rate);
    assert!(v["scans_per_step"].as_f64().unwrap() >= 1.0);
    let phases = v["phases"].as_array().unwrap();
    let names: Vec<&str> = phases.iter().map(|p| p["phase"].as_str().unwrap()).collect();
    assert_eq!(
        names,
        [
            "scan",
            "map",
            "stats",
            "heatmap",
            "observation",
            "search",
            "network",
            "reset",
            "episode_q",
            "other"
        ]
    );
    let total: f64 = phases.iter().map(|p| p["thread_s"].as_f64().unwrap()).sum();
    for p in phases {
        let t = p["thread_s"].as_f64().unwrap();
        assert!(t >= 0.0 && t <= secs * threads * 1.01, "{p}");
        assert!((p["ms_per_step"].as_f64().unwrap() - t * 1e3 / 240.0).abs() < 1e-9, "{p}");
        if !matches!(p["phase"].as_str(), Some("observation" | "other")) {
            assert!(t > 0.0, "every timed phase ran: {p}");
        }
    }
    // The phases and `other` add up to the wall clock on every thread.
    assert!(total >= secs * threads * 0.99, "{total} thread-s of {secs} s × {threads}");
    let o = sylva(&["bench", "learner", "--config", "smoke", "--steps", "3", "--warmup", "1", "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(
        (v["batch"].as_u64(), v["unroll"].as_u64(), v["learner_steps"].as_u64()),
        (Some(32), Some(3), Some(3))
    );
    // Two frames of 3 planes and 2 action planes (smoke's net) on the 60 × 60 map of coverage-2d.
    assert_eq!(v["input"][1], 60);
    let secs = v["seconds"].as_f64().unwrap();
    assert!((v["steps_per_s"].as_f64().unwrap() - 3.0 / secs).abs() < 1e-6 / secs);
    let phases = v["phases"].as_array().unwrap();
    assert_eq!(
        phases.iter().map(|p| p["phase"].as_str().unwrap()).collect::<Vec<_>>(),
        ["batch", "gradient"]
    );
    assert!(phases.iter().all(|p| p["thread_s"].as_f64().unwrap() > 0.0));
    assert!(v["median_ms"].as_f64().unwrap() * 1e-3 <= secs);
    assert_bad(&["bench", "selfplay", "--config", "smoke", "--steps", "0"], "--steps", None);
    assert_bad(&["bench", "learner", "--config", "nope"], "unknown train preset `nope`", None);
}

#[test]
fn train_smoke_and_bench_mcts() {
    let out = tmp("train");
    let o = sylva(&[
        "train",
        "--config",
        "configs/train/smoke.toml",
        "--steps",
        "20",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(String::from_utf8_lossy(&o.stdout).trim(), out.join("metrics.csv").to_str().unwrap());
    let csv = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
    assert_eq!(csv.lines().count(), 3, "{csv}");
    assert!(csv.lines().nth(2).unwrap().starts_with("20,"));
    assert!(out.join("config.toml").is_file() && out.join("task.toml").is_file() && out.join("tb").is_dir());
    // The run folder is not empty now: refused, nothing changed.
    assert_bad(&["train", "--config", "smoke", "--out", out.to_str().unwrap()], "not empty", None);
    assert_eq!(std::fs::read_to_string(out.join("metrics.csv")).unwrap(), csv);
    let _ = std::fs::remove_dir_all(&out);
    let bad = tmp("train-bad");
    let b = bad.to_str().unwrap();
    assert_bad(&["train", "--config", "nope", "--out", b], "unknown train preset `nope`", Some(&bad));
    assert_bad(&["train", "--config", "smoke", "--steps", "0", "--out", b], "learner_steps", Some(&bad));
    let o = sylva(&["bench", "mcts", "--batch", "4", "--sims", "8", "--gumbel", "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(v["sims_per_s"].as_f64().unwrap() > 0.0);
    assert_eq!(v["gumbel"], true);
    assert_bad(&["bench", "mcts", "--net", "cnn", "--json"], "--net", None);
    assert_bad(&["bench", "mcts", "--actions", "99", "--json"], "--actions", None);
    assert_bad(&["bench", "mcts", "--batch", "0", "--json"], "--batch 0: allowed 1 to 4096", None);
    assert_bad(&["bench", "mcts", "--sims", "20000", "--json"], "--sims 20000: allowed 1 to 10000", None);
    assert_bad(&["bench", "mcts", "--batch", "4096", "--sims", "1000"], "at most 1000000", None);
    assert_bad(&["bench", "nbv", "--repeats", "0", "--json"], "`--repeats` = 0 is out of range", None);
    assert_bad(&["--threads", "5000", "bench", "nbv"], "--threads 5000: allowed 1 ..= 1024", None);
    let demo = tmp("demo-goals");
    assert_bad(
        &["demo", "--goals", "0", "--out", demo.to_str().unwrap()],
        "`--goals` = 0 is out of range",
        Some(&demo),
    );
    let ev = tmp("eval-range");
    let e = ev.to_str().unwrap();
    assert_bad(
        &["eval", "--task", "quality-2d", "--episodes-per-seed", "20000", "--out", e],
        "--episodes-per-seed",
        Some(&ev),
    );
    assert_bad(
        &["eval", "--task", "quality-2d", "--sims", "0", "--out", e],
        "`--sims` = 0 is out of range",
        Some(&ev),
    );
}

#[test]
fn train_killed_and_resumed_matches_an_uninterrupted_run() {
    let cfg = tmp("kill-cfg.toml");
    let text = std::fs::read_to_string("configs/train/smoke.toml").unwrap();
    // A top-level key goes before the first table.
    std::fs::write(&cfg, format!("checkpoint_every = 20\n{text}")).unwrap();
    let (a, b) = (tmp("kill-a"), tmp("kill-b"));
    let c = cfg.to_str().unwrap();
    let args = |out: &Path| -> Vec<String> {
        ["--threads", "1", "train", "--config", c, "--steps", "120", "--out", out.to_str().unwrap()]
            .iter()
            .map(|s| s.to_string())
            .collect()
    };
    // Kill -9 as soon as a first checkpoint exists (or whenever the run is further along).
    let mut child = Command::new(env!("CARGO_BIN_EXE_sylva")).args(args(&a)).spawn().unwrap();
    let t0 = std::time::Instant::now();
    while !a
        .join("checkpoints")
        .read_dir()
        .is_ok_and(|mut d| d.any(|e| e.is_ok_and(|e| e.file_name().to_string_lossy().starts_with("step-"))))
    {
        if child.try_wait().unwrap().is_some() || t0.elapsed().as_secs() > 120 {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let mut resume = args(&a);
    resume.push("--resume".into());
    let o = Command::new(env!("CARGO_BIN_EXE_sylva")).args(&resume).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("resumed from step "),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let o = Command::new(env!("CARGO_BIN_EXE_sylva")).args(args(&b)).output().unwrap();
    assert!(o.status.success());
    // Same rows (wall-clock columns aside).
    assert_eq!(metric_rows(&a), metric_rows(&b));
    // --resume without a checkpoint, or of a folder that is no run: exit 2, one line.
    let e = tmp("kill-empty");
    std::fs::create_dir_all(&e).unwrap();
    assert_bad(&["train", "--out", e.to_str().unwrap(), "--resume"], "not a run folder", None);
    for d in [a, b, e] {
        let _ = std::fs::remove_dir_all(d);
    }
    let _ = std::fs::remove_file(cfg);
}

/// Rows of a run's metrics.csv, the wall-clock columns aside.
fn metric_rows(p: &Path) -> Vec<String> {
    std::fs::read_to_string(p.join("metrics.csv"))
        .unwrap()
        .lines()
        .map(|l| {
            l.split(',')
                .enumerate()
                .filter(|(i, _)| *i != 2 && *i < 11)
                .map(|(_, v)| v)
                .collect::<Vec<_>>()
                .join(",")
        })
        .collect()
}

/// Wait (≤ 120 s) until the run in `dir` has logged step `step`; false if `child` ended first.
#[cfg(unix)]
fn wait_for_step(child: &mut std::process::Child, dir: &Path, step: u64) -> bool {
    let t0 = std::time::Instant::now();
    loop {
        let last = std::fs::read_to_string(dir.join("metrics.csv"))
            .ok()
            .and_then(|t| t.lines().last().and_then(|l| l.split(',').next()?.parse::<u64>().ok()));
        if last.is_some_and(|s| s >= step) {
            return true;
        }
        if child.try_wait().unwrap().is_some() || t0.elapsed().as_secs() > 120 {
            return false;
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
}

#[cfg(unix)]
#[test]
fn train_stops_on_sigint_with_a_checkpoint_holds_its_folder_and_resumes_exactly() {
    let (a, b) = (tmp("sigint-a"), tmp("sigint-b"));
    let args = |out: &Path| -> Vec<String> {
        ["--threads", "1", "train", "--config", "smoke", "--steps", "300", "--out", out.to_str().unwrap()]
            .iter()
            .map(|s| s.to_string())
            .collect()
    };
    let mut child = Command::new(env!("CARGO_BIN_EXE_sylva"))
        .args(args(&a))
        .stderr(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    assert!(wait_for_step(&mut child, &a, 10), "the run ended before step 10");
    // One trainer per run folder: a second one (a resume here) is refused, naming the holder.
    let mut again = args(&a);
    again.push("--resume".into());
    let o = Command::new(env!("CARGO_BIN_EXE_sylva")).args(&again).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains(&format!("in use by another sylva train (pid {})", child.id())), "{err}");
    // SIGINT: the run finishes its step, writes a checkpoint there and exits 0.
    assert!(wait_for_step(&mut child, &a, 40), "the run ended before step 40");
    // SAFETY: kill(2) on our own child's pid.
    assert_eq!(unsafe { libc::kill(child.id() as i32, libc::SIGINT) }, 0);
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    let line = err.lines().find(|l| l.starts_with("stopped at step ")).unwrap_or_else(|| panic!("{err}"));
    let step: u64 = line["stopped at step ".len()..].split(';').next().unwrap().parse().unwrap();
    assert!(line.ends_with("; continue with --resume") && (40..300).contains(&step), "{line}");
    let ckpts: Vec<String> = std::fs::read_dir(a.join("checkpoints"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(ckpts, [format!("step-{step}")]);
    // --resume continues exactly: the same rows as a run never stopped.
    let o = Command::new(env!("CARGO_BIN_EXE_sylva")).args(&again).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stderr).contains(&format!("resumed from step {step}")));
    let o = Command::new(env!("CARGO_BIN_EXE_sylva")).args(args(&b)).output().unwrap();
    assert!(o.status.success());
    assert_eq!(metric_rows(&a), metric_rows(&b));
    for d in [a, b] {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[cfg(unix)]
#[test]
fn a_signal_ends_other_commands_at_once_leaving_nothing_behind() {
    let parent = tmp("sigint-eval");
    std::fs::create_dir_all(&parent).unwrap();
    let out = parent.join("ev");
    let mut child = Command::new(env!("CARGO_BIN_EXE_sylva"))
        .args(["eval", "--task", "quality-3d", "--seeds", "1,2,3,4,5,6,7,8", "--policies", "nbv-rmin"])
        .arg("--out")
        .arg(&out)
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Until the staging folder exists (the evaluation is under way).
    let t0 = std::time::Instant::now();
    while std::fs::read_dir(&parent).unwrap().next().is_none() && t0.elapsed().as_secs() < 60 {
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    std::thread::sleep(std::time::Duration::from_millis(300));
    // SAFETY: kill(2) on our own child's pid.
    assert_eq!(unsafe { libc::kill(child.id() as i32, libc::SIGTERM) }, 0);
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(128 + libc::SIGTERM), "{status:?}");
    let left: Vec<_> = std::fs::read_dir(&parent).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert!(left.is_empty(), "left behind: {left:?}");
    let _ = std::fs::remove_dir_all(&parent);
}

#[test]
fn export_and_evaluate_a_trained_policy() {
    let run = tmp("exp-run");
    let o = sylva(&["train", "--config", "smoke", "--steps", "20", "--out", run.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let pol = tmp("exp-pol");
    let o = sylva(&["export", run.to_str().unwrap(), "--out", pol.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let spec: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(pol.join("policy.json")).unwrap()).unwrap();
    assert_eq!(spec["format"], "sylva-policy");
    assert_eq!(spec["task"], "coverage-2d");
    assert_eq!(spec["provenance"]["learner_steps"], 20);
    // The run by its name, not by where it was on this machine, and its config.
    assert_eq!(spec["provenance"]["run"], run.file_name().unwrap().to_str().unwrap());
    assert!(spec["provenance"]["config"].as_str().unwrap().contains("task = \"coverage-2d\""));
    assert!(pol.join("model.bpk").is_file());
    // The networks as ONNX files, listed in policy.json; --onnx rewrites them identically.
    let files: Vec<&str> =
        spec["onnx"]["files"].as_array().unwrap().iter().map(|f| f["file"].as_str().unwrap()).collect();
    assert_eq!(files, ["representation.onnx", "dynamics.onnx", "prediction.onnx"]);
    assert_eq!(spec["onnx"]["files"][1]["inputs"][1]["name"], "action");
    let before: Vec<Vec<u8>> = files.iter().map(|f| std::fs::read(pol.join(f)).unwrap()).collect();
    let o = sylva(&["export", "--onnx", pol.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for (f, b) in files.iter().zip(&before) {
        assert_eq!(&std::fs::read(pol.join(f)).unwrap(), b, "{f}");
    }
    let missing = tmp("exp-none");
    assert_bad(&["export", "--onnx", missing.to_str().unwrap()], "does not exist", Some(&missing));
    let ev = tmp("exp-eval");
    let name = format!("muzero:{},random", pol.display());
    let o = sylva(&[
        "eval",
        "--task",
        "coverage-2d",
        "--seeds",
        "5",
        "--max-steps",
        "8",
        "--policies",
        &name,
        "--sims",
        "4",
        "--out",
        ev.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary = rows(&ev.join("summary.csv"));
    assert_eq!(summary[0]["policy"], format!("muzero:{}", pol.display()));
    assert_eq!((summary[0]["task"].as_str(), summary[0]["episodes"].as_str()), ("coverage-2d", "1"));
    // With a recovery window longer than the episode, the recovery never starts: the same
    // actions as the network alone. With a window of 2 steps on a 30-step episode it does.
    for (window, same) in [("1000", true), ("2", false)] {
        let evr = tmp(&format!("exp-eval-rec{window}"));
        let names = format!("muzero:{p},muzero+recovery:{p}", p = pol.display());
        let o = sylva(&[
            "eval",
            "--task",
            "coverage-2d",
            "--seeds",
            "5",
            "--max-steps",
            "30",
            "--policies",
            &names,
            "--sims",
            "4",
            "--recovery-window",
            window,
            "--out",
            evr.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let steps = rows(&evr.join("steps.csv"));
        let actions = |prefix: &str| -> Vec<String> {
            let name = format!("{prefix}:{}", pol.display());
            steps.iter().filter(|r| r["policy"] == name).map(|r| r["action"].clone()).collect()
        };
        let (alone, recovering) = (actions("muzero"), actions("muzero+recovery"));
        assert!(!alone.is_empty());
        assert_eq!(alone == recovering, same, "window {window}: {alone:?} against {recovering:?}");
        let _ = std::fs::remove_dir_all(evr);
    }
    // Bad input: one line, exit 2.
    let b = tmp("exp-bad");
    for (flag, value, needle) in [
        ("--recovery-window", "0", "allowed 1 to 1000"),
        ("--recovery-policy", "nbv-x", "--recovery-policy: unknown policy"),
    ] {
        let names = format!("muzero+recovery:{}", pol.display());
        assert_bad(
            &[
                "eval",
                "--task",
                "coverage-2d",
                "--policies",
                &names,
                flag,
                value,
                "--out",
                b.to_str().unwrap(),
            ],
            needle,
            Some(&b),
        );
    }
    assert_bad(&["export", ev.to_str().unwrap(), "--out", b.to_str().unwrap()], "not a run folder", Some(&b));
    assert_bad(
        &["export", run.to_str().unwrap(), "--step", "7", "--out", b.to_str().unwrap()],
        "no such checkpoint",
        Some(&b),
    );
    assert_bad(
        &["eval", "--task", "coverage-2d", "--policies", "muzero:/nowhere/x", "--out", b.to_str().unwrap()],
        "does not exist",
        Some(&b),
    );
    // A policy whose weights do not fit its network config: a larger network is refused
    // before it is built (the weights file is too small for it), a smaller one when loaded.
    let text = std::fs::read_to_string(pol.join("policy.json")).unwrap();
    let args = [
        "eval",
        "--task",
        "coverage-2d",
        "--seeds",
        "5",
        "--max-steps",
        "4",
        "--policies",
        &name,
        "--out",
        b.to_str().unwrap(),
    ];
    for (latent, needle) in [("40", "more than the"), ("24", "weights do not fit")] {
        let changed = text.replace("\"latent\": 32", &format!("\"latent\": {latent}"));
        assert_ne!(changed, text);
        std::fs::write(pol.join("policy.json"), changed).unwrap();
        assert_bad(&args, needle, Some(&b));
    }
    for d in [run, pol, ev] {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn config_prints_every_key_and_lists_presets() {
    let o = sylva(&["config", "task", "quality-3d"]);
    assert!(o.status.success());
    let text = String::from_utf8(o.stdout).unwrap();
    // Keys the preset leaves to their defaults are printed with the default's value.
    for line in ["max_steps = 200", "stay_penalty = 0.1", "collision_penalty = 1.0", "control = \"teleport\""]
    {
        assert!(text.lines().any(|l| l == line), "`{line}` not in:\n{text}");
    }
    // The printout is itself a task file that loads (from any directory).
    let dir = tmp("config");
    std::fs::create_dir_all(&dir).unwrap();
    let f = dir.join("full.toml");
    std::fs::write(&f, &text).unwrap();
    let again = sylva(&["config", "task", f.to_str().unwrap()]);
    assert!(again.status.success());
    let tail = |s: &str| s.lines().skip(1).collect::<Vec<_>>().join("\n");
    assert_eq!(tail(&String::from_utf8(again.stdout).unwrap()), tail(&text));
    let list = String::from_utf8(sylva(&["config", "study-viewpoints"]).stdout).unwrap();
    assert_eq!(
        list.lines().collect::<Vec<_>>(),
        ["study-viewpoints", "study-viewpoints-2d", "study-viewpoints-quick"]
    );
    assert_bad(&["config", "world", "nowhere"], "unknown world preset `nowhere`", None);
    assert_bad(&["config", "mesh", "x"], "invalid value 'mesh'", None);
    // Every count and size in a config has a stated range.
    let w = dir.join("w.toml");
    std::fs::write(&w, "asset = \"tree\"\n[tree]\nmax_iterations = 0\n").unwrap();
    assert_bad(&["config", "world", w.to_str().unwrap()], "`tree.max_iterations` = 0 is out of range", None);
    let v = dir.join("v.toml");
    let text = std::fs::read_to_string("configs/study-viewpoints-quick.toml").unwrap();
    std::fs::write(&v, format!("{text}\n[predictor.forest]\nmax_features = 9\n")).unwrap();
    assert_bad(
        &["config", "study-viewpoints", v.to_str().unwrap()],
        "`predictor.forest.max_features` = 9",
        None,
    );
}

fn read_f32_npy(path: &Path) -> Vec<f32> {
    let b = std::fs::read(path).unwrap();
    npyz::NpyFile::new(&b[..]).unwrap().into_vec::<f32>().unwrap()
}

#[test]
fn assess_replays_simulated_sensor_frame_scans_in_every_format() {
    // simulate writes its scans in the sensor frame with the poses it placed them with; assess
    // on the same grid rebuilds the same map up to f32 rounding of the placement (a point
    // within a few micrometres of a voxel boundary can land in the neighbour). --max-range 25
    // keeps the returns that range noise put beyond the lidar's 20 m, which simulate maps.
    for format in ["pcd", "ply", "las", "npy"] {
        let sim = tmp(&format!("as-sim-{format}"));
        let out = tmp(&format!("as-out-{format}"));
        let o = sylva(&[
            "simulate",
            "--route",
            "random:4",
            "--scans",
            "--scan-format",
            format,
            "--out",
            sim.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert_eq!(std::fs::read_dir(sim.join("scans")).unwrap().count(), 5);
        let s = |p: &str| sim.join(p).to_str().unwrap().to_string();
        let o = sylva(&[
            "assess",
            "--scans",
            &s("scans"),
            "--poses",
            &s("poses.tum"),
            "--grid",
            &s("grid.json"),
            "--max-range",
            "25",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert!(String::from_utf8_lossy(&o.stdout).starts_with("5 of 5 scans"));
        let (a, b) = (read_f32_npy(&sim.join("map.npy")), read_f32_npy(&out.join("map.npy")));
        assert_eq!(a.len(), b.len());
        let same = a.iter().zip(&b).filter(|(x, y)| (*x - *y).abs() <= 1e-6).count();
        assert!(
            same as f64 >= 0.99999 * a.len() as f64,
            "{format}: {} of {} voxels differ",
            a.len() - same,
            a.len()
        );
        let (sa, sb) = (
            std::fs::read_to_string(sim.join("stats.csv")).unwrap(),
            std::fs::read_to_string(out.join("stats.csv")).unwrap(),
        );
        let differ = sa.lines().zip(sb.lines()).filter(|(x, y)| x != y).count();
        assert_eq!(sa.lines().count(), sb.lines().count());
        assert!(differ * 1000 <= sa.lines().count(), "{format}: {differ} statistics rows differ");
        let q = std::fs::read_to_string(out.join("quality.csv")).unwrap();
        assert!(q.starts_with("i,j,k,x,y,z,observed,n_points,predicted,mme,mpv\n"));
        assert_eq!(q.lines().count(), 1 + 60 * 60 * 6, "one row per cuboid");
        for f in ["grid.json", "map.ply", "topview.png", "topview-predicted.png"] {
            assert!(out.join(f).is_file(), "{format}: {f}");
        }
        let ply = std::fs::read(out.join("map.ply")).unwrap();
        assert!(String::from_utf8_lossy(&ply[..300]).contains("property uchar red"));
        let report = std::fs::read_to_string(out.join("report.md")).unwrap();
        assert!(report.contains("| scans integrated | 5 of 5 |"), "{report}");
        let suggest = std::fs::read_to_string(out.join("suggest.csv")).unwrap();
        let mut rows = suggest.lines();
        assert_eq!(rows.next(), Some("rank,x,y,z,utility,path_m,visible,unobserved,mean_predicted"));
        assert_eq!(rows.count(), 5, "{format}: five views by default\n{suggest}");
        assert!(report.contains("## Suggested views\n\nWhere `nbv-rmin` would drive next"), "{report}");
        if format == "npy" {
            let o = sylva(&["bench", "assess", "--json", "--scans", &s("scans"), "--poses", &s("poses.tum")]);
            let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
            assert_eq!(v["scans"], 5);
            assert!(
                v["seconds"]["entropy"].as_f64().unwrap() > 0.0 && v["points_per_s"].as_f64().unwrap() > 0.0
            );
        }
        let _ = std::fs::remove_dir_all(&sim);
        let _ = std::fs::remove_dir_all(&out);
    }
    // Bad input: one line, exit 2, nothing written.
    let out = tmp("as-bad");
    let o = out.to_str().unwrap();
    let sim = tmp("as-sim-bad");
    assert!(
        sylva(&[
            "simulate",
            "--route",
            "random:1",
            "--scans",
            "--scan-format",
            "npy",
            "--out",
            sim.to_str().unwrap()
        ])
        .status
        .success()
    );
    let scans = sim.join("scans");
    let sc = scans.to_str().unwrap();
    let poses = sim.join("bad.tum");
    std::fs::write(&poses, "0 0 0 0 0 0 0 1\n1 nan 0 0 0 0 0 1\n").unwrap();
    assert_bad(
        &["assess", "--scans", sc, "--poses", poses.to_str().unwrap(), "--out", o],
        "bad.tum:2: `nan` is not a finite number",
        Some(&out),
    );
    std::fs::write(&poses, "5 0 0 0 0 0 0 1\n").unwrap();
    assert_bad(
        &["assess", "--scans", sc, "--poses", poses.to_str().unwrap(), "--out", o],
        "cannot tell the scans' times: 2 scans, 1 poses",
        Some(&out),
    );
    let p = sim.join("poses.tum");
    let p = p.to_str().unwrap();
    let empty = sim.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    assert_bad(
        &["assess", "--scans", empty.to_str().unwrap(), "--poses", p, "--out", o],
        "no scan files",
        Some(&out),
    );
    assert_bad(
        &["assess", "--scans", sc, "--poses", p, "--z-range", "3,1", "--out", o],
        "--z-range `3,1`",
        Some(&out),
    );
    assert_bad(
        &["assess", "--scans", sc, "--poses", p, "--extrinsic", "0,0,0,0,0,0,3", "--out", o],
        "--extrinsic: quaternion",
        Some(&out),
    );
    assert_bad(
        &["assess", "--scans", sc, "--poses", p, "--pose-format", "g2o", "--out", o],
        "--pose-format `g2o`",
        Some(&out),
    );
    assert_bad(&["assess", "--scans", sc, "--poses", p, "--grid", p, "--out", o], "--grid", Some(&out));
    assert_bad(
        &["assess", "--scans", sc, "--poses", p, "--suggest-policy", "muzero:x", "--out", o],
        "--suggest-policy `muzero:x`: allowed nbv-nobs, nbv-rmin,",
        Some(&out),
    );
    assert_bad(
        &["assess", "--scans", sc, "--poses", p, "--suggest", "101", "--out", o],
        "--suggest 101: allowed 0 ..= 100 views",
        Some(&out),
    );
    assert_bad(
        &["assess", "--scans", sc, "--poses", p, "--lidar", "os9", "--out", o],
        "--lidar: unknown lidar preset `os9`",
        Some(&out),
    );
    // --suggest 0: no suggestions.
    let o2 = sylva(&["assess", "--scans", sc, "--poses", p, "--suggest", "0", "--out", o]);
    assert!(o2.status.success(), "{}", String::from_utf8_lossy(&o2.stderr));
    assert!(!out.join("suggest.csv").exists());
    assert!(!std::fs::read_to_string(out.join("report.md")).unwrap().contains("Suggested"));
    let _ = std::fs::remove_dir_all(&out);
    let _ = std::fs::remove_dir_all(&sim);
}

#[test]
fn assess_clears_along_the_no_return_beams_of_a_clearing_lidar() {
    // A lidar whose beams without a return clear the map: simulate maps them as misses up to
    // the max range, and its organized scans keep them at the origin; assess with the same
    // --lidar rebuilds the same map, without it every such beam is left out.
    let sim = tmp("as-clear-sim");
    let lidar = sim.with_extension("toml");
    let os1 =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/lidars/os1-16.toml"))
            .unwrap();
    std::fs::write(
        &lidar,
        os1.replace("name = \"os1-16\"", "name = \"os1-16-clearing\"") + "max_range_clears = true\n",
    )
    .unwrap();
    let l = lidar.to_str().unwrap();
    let o = sylva(&[
        "simulate",
        "--lidar",
        l,
        "--route",
        "random:4",
        "--scans",
        "--scan-format",
        "npy",
        "--out",
        sim.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = |p: &str| sim.join(p).to_str().unwrap().to_string();
    let map = read_f32_npy(&sim.join("map.npy"));
    let (scans, poses, grid) = (s("scans"), s("poses.tum"), s("grid.json"));
    for (with, differ_at_most) in [(true, map.len() / 100_000), (false, usize::MAX)] {
        let out = tmp(&format!("as-clear-{with}"));
        let mut args = vec!["assess", "--scans", &scans, "--poses", &poses, "--grid", &grid];
        args.extend(["--max-range", "25", "--suggest", "0", "--out", out.to_str().unwrap()]);
        if with {
            args.extend(["--lidar", l]);
        }
        let o = sylva(&args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let b = read_f32_npy(&out.join("map.npy"));
        let differ = map.iter().zip(&b).filter(|(x, y)| (*x - *y).abs() > 1e-6).count();
        let report = std::fs::read_to_string(out.join("report.md")).unwrap();
        if with {
            assert!(differ <= differ_at_most, "{differ} of {} voxels differ", map.len());
            assert_eq!(
                std::fs::read_to_string(sim.join("stats.csv")).unwrap(),
                std::fs::read_to_string(out.join("stats.csv")).unwrap()
            );
            assert!(
                report.contains("| no-return beams integrated as clearing rays (os1-16-clearing) |"),
                "{report}"
            );
        } else {
            assert!(differ > map.len() / 100, "without the lidar's clearing rays the map differs: {differ}");
            assert!(!report.contains("clearing rays"));
        }
        let _ = std::fs::remove_dir_all(&out);
    }
    // An organized cloud of another shape than the lidar's beams: one line, exit 2.
    let out = tmp("as-clear-bad");
    let wide = sim.with_extension("wide.toml");
    std::fs::write(
        &wide,
        std::fs::read_to_string(&lidar).unwrap().replace("azimuth_samples = 512", "azimuth_samples = 1024"),
    )
    .unwrap();
    assert_bad(
        &[
            "assess",
            "--scans",
            &s("scans"),
            "--poses",
            &s("poses.tum"),
            "--lidar",
            wide.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
        "scan_00000.npy: an organized cloud of 16 rows × 512 columns, but --lidar os1-16-clearing has 16 × 1024 beams",
        Some(&out),
    );
    let _ = std::fs::remove_dir_all(&sim);
    let _ = std::fs::remove_file(&lidar);
    let _ = std::fs::remove_file(&wide);
}

fn read_u8_npy(path: &Path) -> Vec<u8> {
    let b = std::fs::read(path).unwrap();
    npyz::NpyFile::new(&b[..]).unwrap().into_vec::<u8>().unwrap()
}

#[test]
fn assess_measures_a_simulated_survey_as_quality_measures_the_ground_truth() {
    // simulate --tls 3 surveys the world; assess --reference rasterizes the survey on the
    // simulation's grid and measures the map against it. Where the rasterized reference equals
    // gt.npy in a cuboid, the cuboid's metrics equal `sylva quality`'s against gt.npy.
    let sim = tmp("tls-sim");
    let out = tmp("tls-out");
    let s = |p: &str| sim.join(p).to_str().unwrap().to_string();
    let o = sylva(&[
        "simulate",
        "--route",
        "random:6",
        "--scans",
        "--scan-format",
        "npy",
        "--tls",
        "3",
        "--out",
        sim.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let meta: serde_json::Value =
        serde_json::from_slice(&std::fs::read(sim.join("reference.json")).unwrap()).unwrap();
    assert_eq!(meta["stations"].as_array().unwrap().len(), 3);
    assert_eq!(meta["step_deg"], serde_json::json!([0.05, 0.05]));
    let o = sylva(&[
        "assess",
        "--scans",
        &s("scans"),
        "--poses",
        &s("poses.tum"),
        "--grid",
        &s("grid.json"),
        "--max-range",
        "25",
        "--reference",
        &s("reference.ply"),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("measured Q 0."),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    let qcsv = out.join("peer.csv");
    let o = sylva(&[
        "quality",
        "--gt",
        &s("gt.npy"),
        "--rec",
        out.join("map.npy").to_str().unwrap(),
        "--csv",
        qcsv.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (gt, reference) = (read_u8_npy(&sim.join("gt.npy")), read_u8_npy(&out.join("reference.npy")));
    assert_eq!(gt.len(), reference.len());
    assert!(gt.iter().zip(&reference).all(|(g, r)| *r == 0 || *g == 1), "a reference voxel outside gt.npy");
    let (ny, nz) = (600usize, 60usize);
    let cuboid_equal = |i: usize, j: usize, k: usize| {
        (0..10).all(|a| {
            (0..10).all(|b| {
                let at = ((i * 10 + a) * ny + j * 10 + b) * nz + k * 10;
                gt[at..at + 10] == reference[at..at + 10]
            })
        })
    };
    let ours = rows(&out.join("quality.csv"));
    let peer = rows(&qcsv);
    assert_eq!(ours.len(), peer.len());
    let (mut compared, mut occupied) = (0, 0);
    for (a, b) in ours.iter().zip(&peer) {
        assert_eq!((&a["i"], &a["j"], &a["k"]), (&b["i"], &b["j"], &b["k"]));
        let [i, j, k] = ["i", "j", "k"].map(|c| a[c].parse::<usize>().unwrap());
        if a["gt_occupied"].is_empty() || !cuboid_equal(i, j, k) {
            continue;
        }
        compared += 1;
        occupied += (a["gt_occupied"] == "1") as usize;
        assert_eq!(a["gt_occupied"] == "1", b["set"] == "occ");
        for m in ["cov", "acc", "ahd", "kap", "dkl", "wd_occ", "l1"] {
            assert_eq!(a[m], b[m], "cuboid {i},{j},{k}: {m}");
        }
        if b["observed"] == "1" {
            let term = if b["set"] == "occ" { num(b, "cov") } else { 1.0 - num(b, "l1") / 1000.0 };
            assert!((num(a, "q_term") - term).abs() < 1e-12);
        } else {
            assert!(a["q_term"].is_empty());
        }
    }
    assert!(compared > 1000 && occupied > 50, "{compared} cuboids compared, {occupied} occupied");
    // scene.json: sylva view draws the assessed map, the rasterized reference as its ground
    // truth, and both quality fields.
    let scene: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("scene.json")).unwrap()).unwrap();
    assert!(
        scene["ground_truth"].as_str().is_some_and(|g| !g.is_empty())
            && scene["facts"]["measured Q"].is_number()
    );
    let o = sylva(&["view", out.to_str().unwrap()]);
    assert!(o.status.success() && out.join("view.html").is_file(), "{}", String::from_utf8_lossy(&o.stderr));
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    for needle in ["## Measured against the reference", "| occupied | predicted |", "| empty | -mme |"] {
        assert!(report.contains(needle), "{needle}: {report}");
    }
    // The thesis's settings as a preset; a flag overrides the preset's value; --roi narrows
    // the table.
    let roi = tmp("tls-roi");
    let o = sylva(&[
        "assess",
        "--scans",
        &s("scans"),
        "--poses",
        &s("poses.tum"),
        "--preset",
        "real",
        "--skip-turning",
        "10000",
        "--roi",
        "-5,-5,5,5",
        "--out",
        roi.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report = std::fs::read_to_string(roi.join("report.md")).unwrap();
    assert!(
        report
            .contains("| settings | preset real: max range 10 m, z 0–6 m, scans turning > 10000°/s skipped"),
        "{report}"
    );
    let table = rows(&roi.join("quality.csv"));
    let columns: std::collections::BTreeSet<(String, String)> =
        table.iter().map(|r| (r["x"].clone(), r["y"].clone())).collect();
    assert_eq!(columns.len(), 10 * 10, "the cuboid columns of the 10 × 10 m box");
    assert!(table.iter().all(|r| num(r, "x").abs() < 5.0 && num(r, "y").abs() < 5.0));
    // Teleported scans are 1 s apart with any heading between them: every scan but the
    // first turns faster than 10°/s.
    let turn = tmp("tls-turn");
    let o = sylva(&[
        "assess",
        "--scans",
        &s("scans"),
        "--poses",
        &s("poses.tum"),
        "--skip-turning",
        "10",
        "--out",
        turn.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report = std::fs::read_to_string(turn.join("report.md")).unwrap();
    assert!(report.contains("taken while turning at"), "{report}");
    // A reference elsewhere, a bad transform: one line, exit 2, nothing written.
    let bad = tmp("tls-bad");
    let b = bad.to_str().unwrap();
    let base =
        ["assess", "--scans", &s("scans"), "--poses", &s("poses.tum"), "--reference", &s("reference.ply")];
    let far = "1,0,0,1000, 0,1,0,0, 0,0,1,0, 0,0,0,1";
    assert_bad(&[&base[..], &["--reference-transform", far, "--out", b]].concat(), "none of its", Some(&bad));
    assert_bad(
        &[&base[..], &["--reference-transform", "2,0,0,0,0,2,0,0,0,0,2,0,0,0,0,1", "--out", b]].concat(),
        "is not a rotation",
        Some(&bad),
    );
    assert_bad(
        &["assess", "--scans", &s("scans"), "--poses", &s("poses.tum"), "--preset", "moon", "--out", b],
        "moon",
        Some(&bad),
    );
    for d in [sim, out, roi, turn] {
        let _ = std::fs::remove_dir_all(d);
    }
}

/// `sylva plan` on the states an evaluation recorded (`--record-states`) decides as the
/// evaluated policy did at that step: a learned policy at every recorded step (its history
/// stacked from the state), a goal policy where it plans afresh (step 0; later it may still be
/// following an older plan). Bad input is a one-line error.
#[test]
fn plan_decides_as_the_evaluation_did_on_its_recorded_states() {
    let out = tmp("plan-eval");
    let o = sylva(&[
        "eval",
        "--task",
        "quality-2d",
        "--policies",
        "muzero:policies/quality-2d,nbv-rmin",
        "--seeds",
        "1001",
        "--record",
        "1",
        "--record-states",
        "0,1,5,12",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let plan = |dir: &Path, policy: &str, steps: &str| -> (serde_json::Value, serde_json::Value) {
        let state: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("state.json")).unwrap()).unwrap();
        let pose = format!("{},{}", state["pose"][0], state["pose"][1]);
        let o = sylva(&[
            "plan",
            "--map",
            dir.to_str().unwrap(),
            "--policy",
            policy,
            "--pose",
            &pose,
            "--steps",
            steps,
            "--json",
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        (serde_json::from_slice(&o.stdout).unwrap(), state)
    };
    for t in [0, 1, 5, 12] {
        let dir = out.join(format!("record/muzero-quality-2d-1001-0-step{t}"));
        let (r, state) = plan(&dir, "muzero:policies/quality-2d", "4");
        assert_eq!(r["action"], state["action"], "step {t}: {r}");
        assert_eq!(r["step"].as_u64(), Some(t));
        assert_eq!(r["history"].as_u64(), Some(t.min(2)), "the policy stacks 2 frames");
        assert_eq!(r["cell"], state["cell"]);
        assert_eq!(r["path"].as_array().unwrap().len(), 5, "{r}");
        assert_eq!(r["path"][1], r["next_cell"]);
        assert!(r["planner_goal"].is_null());
    }
    let dir = out.join("record/nbv-rmin-1001-0-step0");
    let (r, state) = plan(&dir, "nbv-rmin", "3");
    assert_eq!(r["action"], state["action"], "{r}");
    assert!(r["planner_goal"].is_array() && r["decision_ms"].as_f64().unwrap() > 0.0);
    // The text form.
    let s = sylva(&[
        "plan",
        "--map",
        dir.to_str().unwrap(),
        "--policy",
        "nbv-rmin",
        "--pose",
        &format!("{},{}", state["pose"][0], state["pose"][1]),
    ]);
    let text = String::from_utf8_lossy(&s.stdout);
    assert!(text.starts_with("next move: action ") && text.contains("the planner's goal"), "{text}");

    // Bad input.
    let d = dir.to_str().unwrap();
    assert_bad(
        &["plan", "--map", d, "--policy", "nbv-rmin", "--pose", "1000,0"],
        "lies outside the map",
        None,
    );
    assert_bad(&["plan", "--map", d, "--policy", "nbv-rmin", "--pose", "1,x"], "--pose `1,x`", None);
    assert_bad(&["plan", "--map", d, "--policy", "nbv-everything", "--pose", "0,0"], "unknown policy", None);
    // Inside an obstacle: the centre of the 1 m cell nearest to which a voxel seen occupied
    // again and again (p > 0.8, at step 12) lies.
    let dir12 = out.join("record/nbv-rmin-1001-0-step12");
    let b = std::fs::read(dir12.join("map.npy")).unwrap();
    let probs = npyz::NpyFile::new(&b[..]).unwrap().into_vec::<f32>().unwrap();
    let grid: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir12.join("grid.json")).unwrap()).unwrap();
    let (res, ny) = (grid["res"].as_f64().unwrap(), grid["shape"][1].as_u64().unwrap() as usize);
    let origin = [0, 1].map(|a| grid["origin"][a].as_f64().unwrap());
    let centre = |i: usize| [0, 1].map(|a| origin[a] + res * ([i / ny, i % ny][a] as f64 + 0.5));
    let cell_centre = |p: [f64; 2]| [0, 1].map(|a| origin[a] + ((p[a] - origin[a]).floor() + 0.5));
    let off = |i: usize| {
        let (p, c) = (centre(i), cell_centre(centre(i)));
        (p[0] - c[0]).hypot(p[1] - c[1])
    };
    let i = (0..probs.len()).filter(|&i| probs[i] > 0.8).min_by(|&a, &b| off(a).total_cmp(&off(b))).unwrap();
    let xy = cell_centre(centre(i));
    let d12 = dir12.to_str().unwrap();
    let pose = format!("{},{}", xy[0], xy[1]);
    assert_bad(&["plan", "--map", d12, "--policy", "nbv-rmin", "--pose", &pose], "inside an obstacle", None);
    let bare = tmp("plan-bare");
    std::fs::create_dir_all(&bare).unwrap();
    for f in ["grid.json", "map.npy"] {
        std::fs::copy(dir.join(f), bare.join(f)).unwrap();
    }
    assert_bad(
        &["plan", "--map", bare.to_str().unwrap(), "--policy", "nbv-rmin", "--pose", "0,0"],
        "no stats.csv",
        None,
    );
    std::fs::write(bare.join("stats.csv"), "i,j,k,n_obs,r_min,n_omega,sigma_theta\n1,2,0,3,4.5,40,0.2\n")
        .unwrap();
    assert_bad(
        &["plan", "--map", bare.to_str().unwrap(), "--policy", "nbv-rmin", "--pose", "0,0"],
        "stats.csv line 2",
        None,
    );
    let _ = std::fs::remove_dir_all(&bare);
    let _ = std::fs::remove_dir_all(&out);
}
