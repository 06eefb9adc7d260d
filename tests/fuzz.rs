//! Every reader a user can feed, fed random and mutated inputs: `.npy` arrays (quality inputs,
//! saved scans), TOML configs (worlds, lidars, tasks, training, NBV-XP), exported policies
//! (`policy.json` + `model.bpk`, and the ONNX files the burn-free runtime reads), checkpoint
//! files (`meta.json`, `replay.bin`, `games.bin`), waypoint CSV, map folders (`stats.csv`, `state.json`), pose files (TUM, KITTI, CSV), scans (PCD, PLY, LAS/LAZ, NPY), grid.json, viewer scenes and evaluation folders (`eval merge`). Each input is a valid file mutated (truncated, bits flipped,
//! bytes overwritten, a size field inflated, ranges inserted, deleted or repeated) or random
//! bytes. A reader must never panic, must answer a bad input with a one-line error, and must
//! never make an allocation larger than the input justifies (a declared size is checked
//! against the file before anything is reserved for it): this binary's allocator refuses any
//! single allocation over 64 × the input + 16 MiB while a reader runs.
//!
//! `SYLVA_FUZZ_CASES=100000 cargo test --release --test fuzz` runs 10⁵ cases per reader; the
//! default is 3,000 (cargo test's run). The cases are drawn from a fixed seed
//! (`SYLVA_FUZZ_SEED` changes it); a failing input is kept under the system's temp folder and
//! its path printed.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::path::{Path, PathBuf};

/// The system allocator, refusing (with a null pointer, which aborts the process and so fails
/// the test) any single allocation over the thread's current limit.
struct Bounded;

thread_local! {
    static LIMIT: Cell<usize> = const { Cell::new(usize::MAX) };
    static LARGEST: Cell<usize> = const { Cell::new(0) };
}

// SAFETY: defers to the system allocator; the thread-locals are const-initialized `Cell`s,
// which neither allocate nor lock.
unsafe impl GlobalAlloc for Bounded {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let size = layout.size();
        let over = LIMIT.try_with(|l| size > l.get()).unwrap_or(false);
        let _ = LARGEST.try_with(|m| m.set(m.get().max(size)));
        if over {
            return std::ptr::null_mut();
        }
        // SAFETY: the caller's layout, passed on.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `System.alloc` with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let over = LIMIT.try_with(|l| new_size > l.get()).unwrap_or(false);
        let _ = LARGEST.try_with(|m| m.set(m.get().max(new_size)));
        if over {
            return std::ptr::null_mut();
        }
        // SAFETY: as in `alloc`.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOC: Bounded = Bounded;

fn cases() -> usize {
    std::env::var("SYLVA_FUZZ_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(3000)
}

fn seed() -> u64 {
    std::env::var("SYLVA_FUZZ_SEED").ok().and_then(|v| v.parse().ok()).unwrap_or(20261220)
}

fn work_dir(reader: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sylva-fuzz-{}-{reader}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Numbers that break size and range checks when written over a field.
const BIG: [u64; 8] = [u64::MAX, u64::MAX / 2, 1 << 40, 1 << 32, u32::MAX as u64, 1 << 31, 1 << 20, 0];

/// Text that breaks number and key parsing when put in a config or CSV.
const TOKENS: [&str; 12] = [
    "1e308",
    "-1",
    "0",
    "nan",
    "inf",
    "18446744073709551615",
    "99999999999",
    "\"\"",
    "[",
    "]]",
    "=",
    "\n[x]\n",
];

/// One mutated copy of `base`.
fn mutate(base: &[u8], rng: &mut ChaCha8Rng) -> Vec<u8> {
    if rng.random_range(0..20) == 0 {
        let n = rng.random_range(0..256);
        return (0..n).map(|_| rng.random()).collect();
    }
    let mut v = base.to_vec();
    for _ in 0..rng.random_range(1..=4) {
        let len = v.len();
        match rng.random_range(0..8) {
            0 if len > 0 => v.truncate(rng.random_range(0..len)),
            1 if len > 0 => {
                for _ in 0..rng.random_range(1..=8) {
                    let i = rng.random_range(0..len);
                    v[i] ^= 1 << rng.random_range(0..8);
                }
            }
            2 if len > 0 => {
                let i = rng.random_range(0..len);
                v[i] = [0u8, 0xff, 0x7f, 0x80, b'9', b'-', b'.', b'"'][rng.random_range(0..8)];
            }
            // A size field inflated: an 8- or 4-byte little-endian word overwritten.
            3 if len >= 8 => {
                let w = if rng.random() { 8 } else { 4 };
                let i = rng.random_range(0..=len - w);
                let big = BIG[rng.random_range(0..BIG.len())].to_le_bytes();
                v[i..i + w].copy_from_slice(&big[..w]);
            }
            4 => {
                let i = rng.random_range(0..=len);
                let t = TOKENS[rng.random_range(0..TOKENS.len())];
                v.splice(i..i, t.bytes());
            }
            5 if len > 0 => {
                let a = rng.random_range(0..len);
                let b = rng.random_range(a..=len.min(a + 64));
                v.drain(a..b);
            }
            6 if len > 0 => {
                let a = rng.random_range(0..len);
                let b = rng.random_range(a..=len.min(a + 64));
                let piece = v[a..b].to_vec();
                let at = rng.random_range(0..=v.len());
                v.splice(at..at, piece);
            }
            // A number in a text file replaced by an extreme one.
            _ => {
                if let Some(i) =
                    (0..len).map(|_| rng.random_range(0..len.max(1))).find(|&i| v[i].is_ascii_digit())
                {
                    let mut j = i;
                    while j < v.len() && (v[j].is_ascii_digit() || v[j] == b'.') {
                        j += 1;
                    }
                    let t = TOKENS[rng.random_range(0..7)];
                    v.splice(i..j, t.bytes());
                }
            }
        }
    }
    v
}

/// What a reader made of an input: accepted, or a one-line error.
type Outcome = Result<(), String>;

/// Feed `cases()` inputs mutated from `corpus` to `read` (which gets the input's bytes, already
/// written to `file` inside the reader's work folder). Fails on a panic, a multi-line error or
/// an oversized allocation (the last aborts the binary; the input is then left in `file`).
fn fuzz(reader: &str, corpus: &[Vec<u8>], file: &str, read: impl Fn(&Path, &[u8]) -> Outcome) {
    let dir = work_dir(reader);
    let path = dir.join(file);
    let mut rng =
        ChaCha8Rng::seed_from_u64(seed() ^ reader.bytes().fold(0u64, |h, b| h.wrapping_mul(31) + b as u64));
    let (mut accepted, mut refused) = (0usize, 0usize);
    let mut failures: Vec<String> = vec![];
    for case in 0..cases() {
        let base = &corpus[case % corpus.len()];
        let input = if case < corpus.len() { base.clone() } else { mutate(base, &mut rng) };
        std::fs::write(&path, &input).unwrap();
        LIMIT.with(|l| l.set(64 * input.len() + (16 << 20)));
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| read(&path, &input)));
        LIMIT.with(|l| l.set(usize::MAX));
        let keep = |why: String, failures: &mut Vec<String>| {
            let kept = std::env::temp_dir().join(format!("sylva-fuzz-failure-{reader}-{case}"));
            std::fs::write(&kept, &input).unwrap();
            failures.push(format!("case {case}: {why} (input: {})", kept.display()));
        };
        match r {
            Ok(Ok(())) => accepted += 1,
            Ok(Err(msg)) if msg.trim_end().lines().count() == 1 => refused += 1,
            Ok(Err(msg)) => keep(format!("a {}-line error: {msg:?}", msg.lines().count()), &mut failures),
            Err(p) => {
                let what = p
                    .downcast_ref::<String>()
                    .cloned()
                    .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()));
                keep(format!("panic: {}", what.unwrap_or_default()), &mut failures)
            }
        }
        if case < corpus.len() {
            assert!(failures.is_empty(), "{reader}: a corpus file fails: {failures:?}");
        }
    }
    eprintln!("fuzz {reader}: {} cases, {accepted} accepted, {refused} refused", cases());
    let _ = std::fs::remove_dir_all(&dir);
    assert!(failures.is_empty(), "{reader}: {} failures:\n{}", failures.len(), failures.join("\n"));
}

fn err(e: impl std::fmt::Display) -> String {
    e.to_string()
}

fn npy(header_dtype: &str, shape: &[usize], fortran: bool, data: &[u8]) -> Vec<u8> {
    let shape_txt = match shape.len() {
        1 => format!("({},)", shape[0]),
        _ => format!("({})", shape.iter().map(|s| s.to_string()).collect::<Vec<_>>().join(", ")),
    };
    let mut h = format!(
        "{{'descr': '{header_dtype}', 'fortran_order': {}, 'shape': {shape_txt}, }}",
        if fortran { "True" } else { "False" }
    );
    while (10 + h.len() + 1) % 64 != 0 {
        h.push(' ');
    }
    h.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&(h.len() as u16).to_le_bytes());
    out.extend_from_slice(h.as_bytes());
    out.extend_from_slice(data);
    out
}

#[test]
fn npy_arrays() {
    let f32s: Vec<u8> = (0..24).flat_map(|i| (i as f32 / 24.0).to_le_bytes()).collect();
    let f64s: Vec<u8> = (0..24).flat_map(|i| (i as f64 / 24.0).to_le_bytes()).collect();
    let u8s: Vec<u8> = (0..24).map(|i| (i % 2) as u8).collect();
    let corpus = vec![
        npy("<f4", &[2, 3, 4], false, &f32s),
        npy("<f4", &[4, 6], true, &f32s),
        npy("<f8", &[2, 3, 4], false, &f64s),
        npy("|u1", &[6, 4], false, &u8s),
        npy("|b1", &[2, 12], false, &u8s),
    ];
    use sylva_env::io::{ArrayRole, read_array};
    fuzz("npy", &corpus, "a.npy", |p, _| {
        read_array(p, ArrayRole::GroundTruth).map_err(err)?;
        read_array(p, ArrayRole::Probability).map(|_| ()).map_err(err)
    });
    let pts: Vec<u8> = (0..30).flat_map(|i| (i as f32).to_le_bytes()).collect();
    let corpus = vec![npy("<f4", &[10, 3], false, &pts), npy("<f4", &[0], false, &[])];
    fuzz("npy-scan", &corpus, "scan.npy", |p, _| sylva_env::io::read_points_npy(p).map(|_| ()).map_err(err));
}

fn presets(dir: &str) -> Vec<Vec<u8>> {
    let mut v: Vec<Vec<u8>> = std::fs::read_dir(Path::new("configs").join(dir))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .map(|p| std::fs::read(p).unwrap())
        .collect();
    v.sort();
    v
}

#[test]
fn toml_configs() {
    use sylva_env::config::load;
    let p = |path: &Path| path.to_str().unwrap().to_string();
    fuzz("world", &presets("worlds"), "w.toml", |f, _| {
        load::<sylva_env::world::WorldConfig>("worlds", &p(f)).map(|_| ()).map_err(err)
    });
    fuzz("lidar", &presets("lidars"), "l.toml", |f, _| {
        load::<sylva_env::sensor::LidarConfig>("lidars", &p(f)).map(|_| ()).map_err(err)
    });
    fuzz("assess-preset", &presets("assess"), "a.toml", |f, _| {
        load::<sylva_assess::preset::AssessPreset>("assess", &p(f)).map(|_| ()).map_err(err)
    });
    fuzz("task", &presets("tasks"), "t.toml", |f, _| {
        load::<sylva_env::rl::TaskConfig>("tasks", &p(f)).map(|_| ()).map_err(err)
    });
    fuzz("train", &presets("train"), "c.toml", |f, _| {
        sylva_train::load_config(&p(f)).map(|_| ()).map_err(err)
    });
    let nbv = vec![
        std::fs::read("configs/eval-nbv.toml").unwrap(),
        std::fs::read("configs/eval-nbv-quick.toml").unwrap(),
        // The tree planners' tables over their presets.
        [
            std::fs::read("configs/eval-nbv-quick.toml").unwrap(),
            b"\n[policy.rh_nbv]\nlambda = 0.25\nmax_nodes = 50\n[policy.nbt]\nsamples = 80\nreplan_every = 2\n"
                .to_vec(),
        ]
        .concat(),
    ];
    fuzz("eval-nbv", &nbv, "e.toml", |f, _| {
        load::<sylva_eval::nbv::EvalNbvConfig>("", &p(f)).map(|_| ()).map_err(err)
    });
}

#[test]
fn waypoint_csv() {
    let corpus = vec![b"x,y\n1.5,2\n-3,4.25\n".to_vec(), b"# goals\n0,0,extra\n10,10\n".to_vec()];
    fuzz("waypoints", &corpus, "w.csv", |f, _| {
        sylva_env::sim::read_waypoints(f.to_str().unwrap()).map(|_| ()).map_err(err)
    });
}

#[test]
fn pose_files() {
    let corpus = vec![
        b"# t x y z qx qy qz qw\n10.0 0 0 0 0 0 0 1\n11.5 2 0.5 0 0 0 0.7071068 0.7071068\n".to_vec(),
        b"1 0 0 0 0 1 0 0 0 0 1 0\n0 -1 0 2 1 0 0 0 0 0 1 0\n".to_vec(),
        b"timestamp,x,y,z,qx,qy,qz,qw\n1.0,0,0,0,0,0,0,1\n1.1,0.1,0,0,0,0,0,1\n".to_vec(),
    ];
    // Every input through the format detection and through each of the three parsers.
    use sylva_assess::trajectory::{PoseFormat, Trajectory};
    fuzz("poses", &corpus, "poses.txt", |f, _| {
        let mut out = Trajectory::read(f, None).map(|_| ()).map_err(err);
        for fmt in [PoseFormat::Tum, PoseFormat::Kitti, PoseFormat::Csv] {
            out = out.and(Trajectory::read(f, Some(fmt)).map(|_| ()).map_err(err));
        }
        out
    });
}

#[test]
fn reference_transform_files() {
    let corpus = vec![
        b"1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n".to_vec(),
        b"[[0,-1,0,12.5],[1,0,0,-3],[0,0,1,0.25],[0,0,0,1]]".to_vec(),
    ];
    fuzz("transform", &corpus, "transform.txt", |f, _| {
        sylva_assess::reference::parse_transform(f.to_str().unwrap()).map(|_| ()).map_err(err)
    });
}

/// Read a whole bag as `assess` does: its topics, then every message decoded by its type.
fn read_bag(path: &Path) -> Outcome {
    use sylva_assess::bag::{Bag, wire};
    let bag = Bag::open(path).map_err(err)?;
    let topics = bag.topics().map_err(err)?;
    let names: Vec<&str> = topics.iter().map(|t| t.name.as_str()).collect();
    let kinds: std::collections::HashMap<&str, String> =
        topics.iter().map(|t| (t.name.as_str(), t.short_kind())).collect();
    bag.each(&names, &mut |m| {
        let r = match kinds[m.topic].as_str() {
            "sensor_msgs/PointCloud2" => wire::point_cloud2(m.data, m.wire).map(|_| ()),
            "geometry_msgs/PoseStamped" => wire::pose_stamped(m.data, m.wire).map(|_| ()),
            "nav_msgs/Odometry" => wire::odometry(m.data, m.wire).map(|_| ()),
            _ => wire::tf_message(m.data, m.wire).map(|_| ()),
        };
        r.map_err(sylva_env::Error::input)
    })
    .map_err(err)
}

#[test]
fn bag_files() {
    use sylva_assess::bag::wire::{Wire, encode};
    let msgs = |wire: Wire| -> Vec<(&'static str, &'static str, u64, Vec<u8>)> {
        let mut pose = encode::Writer::new(wire);
        pose.header(1.0, "map");
        pose.pose([1.0, 2.0, 0.5], [0.0, 0.0, 0.0, 1.0]);
        let mut tf = encode::Writer::new(wire);
        tf.u32(1);
        tf.header(1.0, "map");
        tf.string("lidar");
        tf.pose([0.0, 0.0, 0.4], [0.0, 0.0, 0.0, 1.0]);
        let pts = [[1.0f32, 0.0, 0.5], [2.0, 1.0, 0.0], [0.0, 0.0, 0.0], [3.0, -1.0, 0.25]];
        vec![
            ("/pose", "geometry_msgs/PoseStamped", 1_000_000_000, pose.buf),
            ("/points", "sensor_msgs/PointCloud2", 1_500_000_000, encode::cloud(wire, 1.5, "lidar", 2, &pts)),
            ("/tf", "tf2_msgs/TFMessage", 1_600_000_000, tf.buf),
        ]
    };
    let ros1 = vec![encode::ros1_bag(&msgs(Wire::Ros1))];
    fuzz("bag-ros1", &ros1, "b.bag", |f, _| read_bag(f));
    let mut buf = std::io::Cursor::new(Vec::new());
    {
        let mut w = mcap::Writer::new(&mut buf).unwrap();
        for (k, (topic, kind, t, data)) in msgs(Wire::Cdr).into_iter().enumerate() {
            let s = w.add_schema(&kind.replace('/', "/msg/"), "ros2msg", b"").unwrap();
            let c = w.add_channel(s, topic, "cdr", &Default::default()).unwrap();
            let h = mcap::records::MessageHeader {
                channel_id: c,
                sequence: k as u32,
                log_time: t,
                publish_time: t,
            };
            w.write_to_known_channel(&h, &data).unwrap();
        }
        w.finish().unwrap();
    }
    fuzz("bag-mcap", &[buf.into_inner()], "b.mcap", |f, _| read_bag(f));
}

/// A small scan in each encoding of `format`, written by the libraries that write them.
fn scan_corpus(format: &str) -> Vec<Vec<u8>> {
    use pcd_rs::{DataKind, DynRecord, DynWriter, Field, Schema, ValueKind, WriterInit};
    let dir = work_dir(&format!("corpus-{format}"));
    let pts: Vec<[f32; 3]> = (0..40).map(|i| [i as f32 * 0.25, (i % 7) as f32, -(i as f32) / 9.0]).collect();
    let mut out = Vec::new();
    match format {
        "pcd" => {
            for (k, kind) in
                [DataKind::Ascii, DataKind::Binary, DataKind::BinaryCompressed].into_iter().enumerate()
            {
                let p = dir.join(format!("{k}.pcd"));
                let schema = Schema::from_iter([
                    ("x", ValueKind::F32, 1),
                    ("y", ValueKind::F32, 1),
                    ("z", ValueKind::F32, 1),
                ]);
                let init = WriterInit {
                    width: 8,
                    height: 5,
                    viewpoint: Default::default(),
                    data_kind: kind,
                    schema: Some(schema),
                    version: None,
                };
                let mut w: DynWriter<_> = init.create(&p).unwrap();
                for q in &pts {
                    w.push(&DynRecord(q.iter().map(|&v| Field::F32(vec![v])).collect())).unwrap();
                }
                w.finish().unwrap();
                out.push(std::fs::read(&p).unwrap());
            }
        }
        "ply" => {
            for enc in ["ascii", "binary_little_endian", "binary_big_endian"] {
                let mut b = format!("ply\nformat {enc} 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nproperty list uchar int idx\nend_header\n", pts.len()).into_bytes();
                for q in &pts {
                    match enc {
                        "ascii" => b.extend(format!("{} {} {} 1 5\n", q[0], q[1], q[2]).bytes()),
                        "binary_little_endian" => {
                            q.iter().for_each(|v| b.extend(v.to_le_bytes()));
                            b.push(1);
                            b.extend(5i32.to_le_bytes());
                        }
                        _ => {
                            q.iter().for_each(|v| b.extend(v.to_be_bytes()));
                            b.push(1);
                            b.extend(5i32.to_be_bytes());
                        }
                    }
                }
                out.push(b);
            }
        }
        "las" => {
            for (minor, compressed) in [(2, false), (4, false), (2, true)] {
                let p = dir.join(format!("{minor}-{compressed}.las"));
                let mut h = las::Builder::from((1, minor));
                h.point_format = las::point::Format::new(1).unwrap();
                h.point_format.is_compressed = compressed;
                let mut w = las::Writer::from_path(&p, h.into_header().unwrap()).unwrap();
                for (i, q) in pts.iter().enumerate() {
                    let (x, y, z) = (q[0] as f64, q[1] as f64, q[2] as f64);
                    w.write_point(las::Point { x, y, z, gps_time: Some(i as f64), ..Default::default() })
                        .unwrap();
                }
                w.close().unwrap();
                out.push(std::fs::read(&p).unwrap());
            }
        }
        _ => {
            let p = dir.join("a.npy");
            let flat: Vec<f32> = pts.iter().flatten().copied().collect();
            sylva_env::io::write_npy(&p, &[40, 3], &flat).unwrap();
            out.push(std::fs::read(&p).unwrap());
            let flat: Vec<f64> = flat.iter().map(|&v| v as f64).collect();
            sylva_env::io::write_npy(&p, &[5, 8, 3], &flat).unwrap();
            out.push(std::fs::read(&p).unwrap());
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    out
}

#[test]
fn grid_files() {
    let corpus = vec![
        br#"{"axes":"x,y,z","cuboid":10,"order":"C","origin":[-30.0,-30.0,0.0],"res":0.1,"shape":[600,600,60]}"#.to_vec(),
        br#"{"origin":[1.5,-2,0],"res":0.05,"shape":[40,20,20],"cuboid":20}"#.to_vec(),
    ];
    fuzz("grid", &corpus, "grid.json", |f, _| sylva_assess::pipeline::read_grid(f).map(|_| ()).map_err(err));
}

/// The files `sylva plan` reads from a map folder besides the arrays: stats.csv and a recorded
/// state's state.json (grid.json: `grid_files`).
#[test]
fn map_folder_files() {
    let stats = b"i,j,k,n_obs,r_min,n_omega,sigma_theta\n3,4,0,12,2.5,7,0.41\n5,5,1,1,19.999,1,0\n0,0,2,3,0.75,2,0.125\n".to_vec();
    fuzz("stats-csv", &[stats], "stats.csv", |f, _| {
        sylva_env::mapfiles::read_stats_csv::<3>(f, [6, 6, 3]).map(|_| ()).map_err(err)
    });
    let state = br#"{"format":"sylva-state","policy":"nbv-rmin","env_seed":1001,"step":5,"pose":[-4.5,-4.5,0.3],"cell":[25,25],"action":1,"task_config":"task = \"quality\"\n","history_actions":[1,1,3]}"#.to_vec();
    fuzz("state-json", &[state], "state.json", |f, _| {
        sylva_eval::states::read_state(f.parent().unwrap()).map(|_| ()).map_err(err)
    });
    let grid =
        br#"{"axes":"x,y","cuboid":10,"order":"C","origin":[-30.0,-30.0],"res":0.1,"shape":[600,600]}"#
            .to_vec();
    fuzz("grid-any", &[grid], "grid.json", |f, _| {
        sylva_env::mapfiles::read_grid_any(f).map(|_| ()).map_err(err)
    });
}

#[test]
fn scan_files() {
    for format in ["pcd", "ply", "las", "npy"] {
        let corpus = scan_corpus(format);
        fuzz(&format!("scan-{format}"), &corpus, &format!("scan.{format}"), |f, _| {
            sylva_assess::cloud::Cloud::read(f, None).map(|_| ()).map_err(err)
        });
    }
}

#[test]
fn exported_policies() {
    // policy.json mutated beside the shipped weights, then model.bpk mutated beside its policy.json.
    let src = Path::new("policies/coverage-2d");
    let spec = std::fs::read(src.join("policy.json")).unwrap();
    let model = std::fs::read(src.join("model.bpk")).unwrap();
    let load = |dir: &Path| sylva_agent::exported::Player::load(dir, None).map(|_| ()).map_err(err);
    let dir = work_dir("policy-pair");
    std::fs::write(dir.join("model.bpk"), &model).unwrap();
    fuzz("policy-json", std::slice::from_ref(&spec), "policy.json", |f, _| {
        std::fs::copy(dir.join("model.bpk"), f.with_file_name("model.bpk")).unwrap();
        load(f.parent().unwrap())
    });
    fuzz("policy-model", &[model], "model.bpk", |f, _| {
        std::fs::write(f.with_file_name("policy.json"), &spec).unwrap();
        load(f.parent().unwrap())
    });
    let _ = std::fs::remove_dir_all(&dir);
    // The burn-free runtime's readers: policy.json beside the ONNX files, then each ONNX file
    // mutated beside the others.
    use sylva_agent::exported::{Backend, Player};
    let files = ["representation.onnx", "dynamics.onnx", "prediction.onnx"];
    let native = |dir: &Path| Player::open(dir, None, Backend::Native).map(|_| ()).map_err(err);
    let copy_all = |to: &Path, except: &str| {
        for name in files.iter().chain(&["policy.json"]).filter(|n| **n != except) {
            std::fs::copy(src.join(name), to.join(name)).unwrap();
        }
    };
    fuzz("policy-json-onnx", std::slice::from_ref(&spec), "policy.json", |f, _| {
        copy_all(f.parent().unwrap(), "policy.json");
        native(f.parent().unwrap())
    });
    for name in files {
        let bytes = std::fs::read(src.join(name)).unwrap();
        fuzz(&format!("onnx-{name}"), &[bytes], name, |f, _| {
            copy_all(f.parent().unwrap(), name);
            native(f.parent().unwrap())
        });
    }
}

/// A small run's checkpoint, made once for the checkpoint readers.
fn checkpoint() -> PathBuf {
    let run = std::env::temp_dir().join(format!("sylva-fuzz-{}-run", std::process::id()));
    let _ = std::fs::remove_dir_all(&run);
    let (cfg, _) = sylva_train::load_config("smoke").unwrap();
    let cfg = sylva_train::TrainConfig { learner_steps: 12, ..cfg };
    sylva_train::train(&cfg, &run, |_, _, _| {}).unwrap();
    sylva_train::checkpoint::list(&run)[0].1.clone()
}

#[test]
fn checkpoint_files() {
    let ck = checkpoint();
    let read = |name: &str| std::fs::read(ck.join(name)).unwrap();
    use sylva_agent::replay::codec;
    fuzz("replay-bin", &[read("replay.bin")], "replay.bin", |_, b| {
        codec::read_replay(&mut &b[..]).map(|_| ()).map_err(err)
    });
    fuzz("games-bin", &[read("games.bin")], "games.bin", |_, b| {
        codec::read_games(&mut &b[..]).map(|_| ()).map_err(err)
    });
    // meta.json in a copy of the checkpoint (the other files' checksums are then checked).
    let meta = read("meta.json");
    fuzz("meta-json", &[meta], "meta.json", |f, _| {
        let d = f.parent().unwrap();
        for name in ["model.bpk", "optim.bpk", "replay.bin", "games.bin"] {
            if !d.join(name).exists() {
                std::fs::copy(ck.join(name), d.join(name)).unwrap();
            }
        }
        sylva_train::checkpoint::read_meta(d).map(|_| ())
    });
    let _ = std::fs::remove_dir_all(ck.parent().unwrap().parent().unwrap());
}

#[test]
fn viewer_scenes() {
    let dir = std::env::temp_dir().join(format!("sylva-fuzz-{}-sim", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_sylva"))
        .args(["simulate", "--world", "cross-single", "--dims", "2", "--route", "random:3", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let scene = std::fs::read(dir.join("scene.json")).unwrap();
    fuzz("scene", &[scene], "x.scene.json", |f, _| {
        sylva_eval::scene::Scene::load(f).map(|_| ()).map_err(err)
    });
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn evaluation_folders() {
    // `sylva eval merge` reads a folder's episodes.csv and steps.csv: each mutated beside the
    // other one intact.
    let dir = std::env::temp_dir().join(format!("sylva-fuzz-{}-eval", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let (mut cfg, label) = sylva_env::rl::load("coverage-2d").unwrap();
    cfg.max_steps = 6;
    let policies =
        sylva_eval::task::parse_policies("random,closest-frontier", None, Default::default()).unwrap();
    sylva_eval::task::TaskEval::new(cfg.clone(), &label, vec![1, 2], policies).run(&dir, |_, _| {}).unwrap();
    let merge = |d: &Path| {
        sylva_eval::task::merge(cfg.clone(), label.clone(), &[d.to_path_buf()], None).map(|_| ()).map_err(err)
    };
    for (file, other) in [("episodes.csv", "steps.csv"), ("steps.csv", "episodes.csv")] {
        let corpus = vec![std::fs::read(dir.join(file)).unwrap()];
        let kept = std::fs::read(dir.join(other)).unwrap();
        fuzz(&format!("eval-{file}"), &corpus, file, |f, _| {
            let d = f.parent().unwrap();
            std::fs::write(d.join(other), &kept).unwrap();
            merge(d)
        });
    }
    let _ = std::fs::remove_dir_all(&dir);
}
