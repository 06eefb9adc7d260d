//! Robot data written by the libraries robots and their tools use, read by `sylva assess`: ROS 1
//! and ROS 2 (MCAP) bags written by `rosbags`, an MCAP by `mcap-ros2-support`, PCD by `pypcd4`,
//! LAS by `laspy`, PLY by `plyfile` (tests/clients/write.py), each into the same map as the
//! native files. The libraries come from PyPI into target/clients-venv
//! (tests/clients/setup.sh); runs where `python3` with `venv` exists, and `.ci/run`'s
//! `SYLVA_PYTHON_TEST=1` makes a missing Python a failure.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn sylva(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_sylva")).args(args).output().expect("run sylva")
}

fn read_f32_npy(path: &Path) -> Vec<f32> {
    let b = std::fs::read(path).unwrap();
    npyz::NpyFile::new(&b[..]).unwrap().into_vec::<f32>().unwrap()
}

/// The venv's Python (tests/clients/setup.sh, run once per process), or `None` where there is
/// no `python3` with `venv` (a failure under `SYLVA_PYTHON_TEST=1`).
fn venv_python() -> Option<String> {
    static PYTHON: std::sync::OnceLock<Option<String>> = std::sync::OnceLock::new();
    PYTHON
        .get_or_init(|| {
            let required = std::env::var("SYLVA_PYTHON_TEST").is_ok_and(|v| v == "1");
            let has_python = Command::new("python3")
                .args(["-c", "import venv, ensurepip"])
                .output()
                .is_ok_and(|o| o.status.success());
            if !has_python {
                assert!(!required, "SYLVA_PYTHON_TEST=1 but python3 with venv is not available");
                eprintln!("clients: python3 with venv not found, the robot-library files are not tested");
                return None;
            }
            let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
            let o = Command::new("bash")
                .arg(root.join("tests/clients/setup.sh"))
                .arg(root.join("target/clients-venv"))
                .output()
                .expect("run setup.sh");
            assert!(o.status.success(), "tests/clients/setup.sh: {}", String::from_utf8_lossy(&o.stderr));
            Some(String::from_utf8_lossy(&o.stdout).trim().to_string())
        })
        .clone()
}

#[test]
fn bags_and_scan_files_written_by_robot_libraries_give_the_native_map() {
    let Some(python) = venv_python() else { return };
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let dir = std::env::temp_dir().join(format!("sylva-clients-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let p = |s: &str| dir.join(s).to_str().unwrap().to_string();
    let o = sylva(&[
        "simulate",
        "--route",
        "random:4",
        "--noise",
        "1",
        "--scans",
        "--scan-format",
        "npy",
        "--out",
        &p("sim"),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = Command::new(&python)
        .arg(root.join("tests/clients/write.py"))
        .args([p("sim"), p("out")])
        .output()
        .unwrap();
    assert!(o.status.success(), "write.py: {}", String::from_utf8_lossy(&o.stderr));
    let common = ["--grid", &p("sim/grid.json"), "--max-range", "25"];
    let run = |args: &[&str], out: &str| {
        let o = sylva(&[&["assess"], args, &common[..], &["--out", &p(out)]].concat());
        assert!(o.status.success(), "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
        assert!(String::from_utf8_lossy(&o.stdout).starts_with("5 of 5 scans"), "{args:?}");
        read_f32_npy(&dir.join(out).join("map.npy"))
    };
    let native = run(&["--scans", &p("sim/scans"), "--poses", &p("sim/poses.tum")], "native");
    let stats = std::fs::read_to_string(dir.join("native/stats.csv")).unwrap();
    let mut k = 0;
    let mut check = |args: &[&str], differ_at_most: usize| {
        k += 1;
        let out = format!("a{k}");
        let m = run(args, &out);
        let differ = m.iter().zip(&native).filter(|(a, b)| (**a - **b).abs() > 1e-6).count();
        assert!(differ <= differ_at_most, "{args:?}: {differ} voxels differ");
        assert_eq!(std::fs::read_to_string(dir.join(&out).join("stats.csv")).unwrap(), stats, "{args:?}");
    };
    for bag in ["out/run.bag", "out/run2/run2.mcap"] {
        for poses in [["--pose-topic", "/pose"], ["--pose-topic", "/odom"], ["--tf", "map"]] {
            check(&[&["--bag", &p(bag), "--cloud-topic", "/ouster/points"], &poses[..]].concat(), 0);
        }
    }
    // One cloud topic and one pose topic: found without flags.
    check(&["--bag", &p("out/support.mcap")], 0);
    for f in ["pcd", "ply"] {
        check(&["--scans", &p(&format!("out/{f}")), "--poses", &p("out/poses.tum")], 0);
    }
    // LAS stores integers of 1 µm: a point within a micrometre of a voxel boundary may cross it.
    check(&["--scans", &p("out/las"), "--poses", &p("out/poses.tum")], 20);
    // --list; a topic the bag does not have, and no pose source to pick: the error lists the topics.
    let o = sylva(&["assess", "--bag", &p("out/run.bag"), "--list"]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("/ouster/points\tsensor_msgs/PointCloud2\t5")
            && text.contains("/tf\ttf2_msgs/TFMessage\t5"),
        "{text}"
    );
    for (args, needle) in [
        (vec!["--cloud-topic", "/velodyne_points"], "--cloud-topic /velodyne_points: not in"),
        (
            vec!["--cloud-topic", "/ouster/points"],
            "name the geometry_msgs/PoseStamped or nav_msgs/Odometry topic",
        ),
        (
            vec!["--cloud-topic", "/ouster/points", "--tf", "odom"],
            "no transform chain from `os_sensor` to `odom`",
        ),
    ] {
        let out = dir.join("bad");
        let o = sylva(
            &[&["assess", "--bag", &p("out/run2/run2.mcap")], &args[..], &["--out", out.to_str().unwrap()]]
                .concat(),
        );
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle) && err.trim_end().lines().count() == 1, "{args:?}: {err}");
        if needle.contains("not in") || needle.contains("name the") {
            assert!(err.contains("/ouster/points (sensor_msgs/PointCloud2, 5)"), "{err}");
        }
        assert!(!out.exists(), "{args:?} wrote its folder");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// onnxruntime runs the shipped policies' ONNX files as burn runs their networks: on the inputs
/// of 1,000 steps of evaluation episodes of each (`sylva bench runtime --dump`), h, g and f
/// within 1e-5 of burn, every file passing onnx's checker (tests/clients/onnx_check.py).
#[test]
fn onnxruntime_equals_burn_on_evaluation_steps_of_the_shipped_policies() {
    let Some(python) = venv_python() else { return };
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let dir = std::env::temp_dir().join(format!("sylva-onnxruntime-{}", std::process::id()));
    // Episodes enough for 1,000 steps (the 2D coverage episodes of seeds 1001-1020 end sooner).
    for (name, episodes) in
        [("quality-2d", "20"), ("coverage-2d", "30"), ("quality-3d", "20"), ("coverage-3d", "20")]
    {
        let policy = root.join("policies").join(name);
        let dump = dir.join(name);
        let o = sylva(&[
            "bench",
            "runtime",
            "--policy",
            policy.to_str().unwrap(),
            "--episodes",
            episodes,
            "--dump",
            dump.to_str().unwrap(),
            "--json",
        ]);
        assert!(o.status.success(), "{name}: {}", String::from_utf8_lossy(&o.stderr));
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(v["dumped_rows"].as_u64(), Some(1000), "{name}: {v}");
        assert_eq!(v["different_action"].as_u64(), Some(0), "{name}: {v}");
        let o = Command::new(&python)
            .arg(root.join("tests/clients/onnx_check.py"))
            .arg(&policy)
            .arg(&dump)
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "{name}: {}{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
        let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(r["rows"].as_u64(), Some(1000), "{name}: {r}");
        eprintln!("{name}: {r}");
        let _ = std::fs::remove_dir_all(&dump);
    }
    let _ = std::fs::remove_dir_all(&dir);
}
