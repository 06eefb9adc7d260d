//! The ONNX files of a network: the forms of h, g and f that burn's exporter lowers equal the
//! training forms; the files are opset 18, named and described as the spec says, with a
//! dynamic batch, and keep only the weights their nodes use. The burn-free runtime computes
//! burn's outputs from them, and refuses files that do not fit `policy.json`. With `SYLVA_ONNX_PYTHON` set to
//! a Python that has `onnx` and `onnxruntime`, tests/clients/onnx_check.py also runs the files
//! there against burn's outputs (tests/clients.rs does so for the shipped policies).

use burn::tensor::Device;
use npyz::WriterBuilder;
use onnx_ir::{Message, ModelProto};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sylva_agent::arch::{IoSpec, NetConfig};
use sylva_agent::exported::{Backend, FORMAT_VERSION, Player, PolicySpec, Provenance, write_spec};
use sylva_agent::mcts::SearchConfig;
use sylva_agent::net::{MuZeroNet, tensor2, tensor4, to_vec};
use sylva_agent::onnx::{Dim, export};

mod common;
use common::{IO, tiny};

fn close(a: &[f32], b: &[f32], tol: f32, what: &str) {
    assert_eq!(a.len(), b.len(), "{what}");
    let worst = a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0f32, f32::max);
    assert!(worst <= tol, "{what}: max |Δ| = {worst}");
}

#[test]
fn onnx_forms_equal_the_networks_and_the_files_are_named_and_pruned() {
    let dev = Device::flex();
    let net = MuZeroNet::new(&tiny(), &IO, &dev, &mut ChaCha8Rng::seed_from_u64(4)).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let n = 7;
    let planes = tiny().input_planes(&IO);
    let obs: Vec<f32> = (0..n * planes * 144).map(|_| rng.random::<f32>()).collect();
    let x = || tensor4(obs.clone(), [n, planes, 12, 12], &dev);
    let s = net.represent(x());
    close(&to_vec(net.represent_onnx(x())), &to_vec(s.clone()), 1e-6, "h");
    let mut a = vec![0.0f32; n * IO.actions];
    for r in 0..n {
        a[r * IO.actions + r % IO.actions] = 1.0;
    }
    let act = tensor2(a.clone(), n, IO.actions, &dev);
    let (s1, r1) = net.dynamics(s.clone(), act.clone());
    let (s2, r2) = net.dynamics_onnx((s.clone(), act));
    close(&to_vec(s2), &to_vec(s1), 1e-6, "g latent");
    close(&to_vec(r2), &to_vec(r1), 0.0, "g reward");
    let p = net.predict(s.clone());
    let (pl, vl) = net.predict_onnx(s.clone());
    close(&to_vec(pl), &to_vec(p.policy.clone()), 0.0, "f policy");
    close(&to_vec(vl), &to_vec(p.value.clone()), 0.0, "f value");

    let dir = std::env::temp_dir().join(format!("sylva-onnx-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let spec = export(&net, &tiny(), &IO, &dir).unwrap();
    assert_eq!(spec.opset, 18);
    let names: Vec<&str> = spec.files.iter().map(|f| f.file.as_str()).collect();
    assert_eq!(names, ["representation.onnx", "dynamics.onnx", "prediction.onnx"]);
    let mut weights = 0;
    for f in &spec.files {
        let m = ModelProto::parse_from_bytes(&std::fs::read(dir.join(&f.file)).unwrap()).unwrap();
        assert_eq!(m.producer_name, "sylva");
        assert!(m.opset_import.iter().any(|o| o.domain.is_empty() && o.version == 18), "{}", f.file);
        let g = m.graph.as_ref().unwrap();
        for (v, want) in g.input.iter().zip(&f.inputs).chain(g.output.iter().zip(&f.outputs)) {
            assert_eq!(v.name, want.name, "{}", f.file);
            assert!(!v.doc_string.is_empty());
            let dims = &v.type_.as_ref().unwrap().tensor_type().shape.dim;
            assert_eq!(dims.len(), want.shape.len(), "{} {}", f.file, v.name);
            assert_eq!(dims[0].dim_param(), "batch", "{} {}: a dynamic batch", f.file, v.name);
            for (d, w) in dims.iter().zip(&want.shape).skip(1) {
                assert_eq!(Dim::Fixed(d.dim_value() as usize), *w, "{} {}", f.file, v.name);
            }
        }
        assert_eq!((g.input.len(), g.output.len()), (f.inputs.len(), f.outputs.len()));
        let used: std::collections::HashSet<&str> =
            g.node.iter().flat_map(|n| n.input.iter().map(String::as_str)).collect();
        assert!(g.initializer.iter().all(|t| used.contains(t.name.as_str())), "{}: unused weights", f.file);
        weights += g.initializer.iter().map(|t| t.float_data.len().max(t.raw_data.len() / 4)).sum::<usize>();
    }
    // Every weight of the network is in exactly one file (the scalar constants aside).
    let params = tiny().parameters(&IO) as usize;
    assert!(weights >= params && weights < params + 64, "{weights} stored, {params} parameters");

    if let Ok(python) = std::env::var("SYLVA_ONNX_PYTHON") {
        // The folder as `sylva bench runtime --dump` writes one (tests/clients/onnx_check.py).
        let write = |name: &str, shape: &[u64], v: &[f32]| {
            let f = std::fs::File::create(dir.join(format!("{name}.npy"))).unwrap();
            let mut w = npyz::WriteOptions::new().default_dtype().shape(shape).writer(f).begin_nd().unwrap();
            w.extend(v.iter().copied()).unwrap();
            w.finish().unwrap();
        };
        let rows = n as u64;
        write("observation", &[rows, planes as u64, 12, 12], &obs);
        let actions: Vec<i64> = (0..n).map(|r| (r % IO.actions) as i64).collect();
        let f = std::fs::File::create(dir.join("action.npy")).unwrap();
        let mut w = npyz::WriteOptions::new().default_dtype().shape(&[rows]).writer(f).begin_nd().unwrap();
        w.extend(actions).unwrap();
        w.finish().unwrap();
        let acts: Vec<u8> = (0..n).map(|r| (r % IO.actions) as u8).collect();
        for (name, values) in sylva_agent::onnx::reference(&net, &tiny(), &IO, &obs, &acts) {
            let width = (values.len() / n) as u64;
            write(&name, &[rows, width], &values);
        }
        let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/clients/onnx_check.py");
        let o = std::process::Command::new(python).arg(script).arg(&dir).arg(&dir).output().unwrap();
        assert!(
            o.status.success(),
            "{}{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
        println!("{}", String::from_utf8_lossy(&o.stdout));
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// A policy folder holding only `policy.json` and the ONNX files of `net` (network `cfg` on
/// observations `io`).
fn onnx_folder(net: &MuZeroNet, cfg: &NetConfig, io: &IoSpec, dir: &std::path::Path) -> PolicySpec {
    std::fs::create_dir_all(dir).unwrap();
    let onnx = export(net, cfg, io, dir).unwrap();
    let spec = PolicySpec {
        format: "sylva-policy".into(),
        version: FORMAT_VERSION,
        task: "test".into(),
        task_config: String::new(),
        net: cfg.clone(),
        io: *io,
        search: SearchConfig::default(),
        provenance: Provenance::default(),
        onnx: Some(onnx),
    };
    write_spec(dir, &spec).unwrap();
    spec
}

#[test]
fn the_runtime_runs_the_onnx_weights_as_burn_does_and_refuses_files_that_do_not_fit() {
    // Sizes the kernels do not divide: a valid convolution leaves the last row and columns.
    let io = IoSpec { channels: 3, height: 13, width: 14, actions: 9 };
    let dev = Device::flex();
    let net = MuZeroNet::new(&tiny(), &io, &dev, &mut ChaCha8Rng::seed_from_u64(6)).unwrap();
    let dir = std::env::temp_dir().join(format!("sylva-runtime-{}", std::process::id()));
    let spec = onnx_folder(&net, &tiny(), &io, &dir);
    let mut player = Player::open(&dir, None, Backend::Native).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let len = io.channels * io.height * io.width;
    let planes = tiny().input_planes(&io);
    let mut obs = || (0..len).map(|_| rng.random::<f32>()).collect::<Vec<f32>>();
    player.reset(&obs()).unwrap();
    let heads = net.heads(&tiny(), io.actions);
    for step in 0..4 {
        if step > 0 {
            player.observe(&obs());
        }
        let input = player.stacked_input().to_vec();
        let got = player.initial();
        let s = net.represent(tensor4(input, [1, planes, io.height, io.width], &dev));
        close(&got.hidden, &to_vec(s.clone()), 1e-6, "h");
        let p = net.predict(s.clone());
        close(&got.logits, &to_vec(p.policy), 1e-5, "f policy");
        let a = player.act(&[true; 9]) as u8;
        let g = player.recurrent(&got.hidden, &[a]);
        let mut want = sylva_agent::Inference::default();
        let mut h = heads.clone();
        h.recurrent(&got.hidden, &[a], &mut want);
        assert_eq!((g.hidden, g.reward, g.logits), (want.hidden, want.reward, want.logits), "g + f");
        player.follow(&[true; 9], a as usize);
    }

    // Files that do not fit policy.json.
    let err =
        |dir: &std::path::Path| Player::open(dir, None, Backend::Native).err().expect("an error").to_string();
    let mut other = spec.clone();
    other.net.units = 20;
    write_spec(&dir, &other).unwrap();
    let e = err(&dir);
    assert!(e.contains("dynamics.onnx: weight `dyn1.weight` is [25, 24]") && e.contains("[25, 20]"), "{e}");
    let mut other = spec.clone();
    other.onnx = None;
    write_spec(&dir, &other).unwrap();
    assert!(err(&dir).contains("no `onnx` section"), "{}", err(&dir));
    write_spec(&dir, &spec).unwrap();
    std::fs::copy(dir.join("prediction.onnx"), dir.join("dynamics.onnx")).unwrap();
    let e = err(&dir);
    assert!(e.contains("dynamics.onnx: inputs [latent], policy.json says [latent, action]"), "{e}");
    std::fs::write(dir.join("dynamics.onnx"), b"\x08\x07garbage").unwrap();
    assert!(err(&dir).contains("dynamics.onnx: not an ONNX model"), "{}", err(&dir));
    std::fs::remove_file(dir.join("dynamics.onnx")).unwrap();
    assert!(err(&dir).contains("dynamics.onnx"), "{}", err(&dir));
    // Another network's files (other conv strides) under this policy.json.
    let cfg2 = NetConfig { conv: vec![[8, 2], [8, 3]], ..tiny() };
    let net2 = MuZeroNet::new(&cfg2, &io, &dev, &mut ChaCha8Rng::seed_from_u64(8)).unwrap();
    let dir2 = dir.join("other");
    onnx_folder(&net2, &cfg2, &io, &dir2);
    std::fs::copy(dir2.join("representation.onnx"), dir.join("representation.onnx")).unwrap();
    std::fs::copy(dir2.join("dynamics.onnx"), dir.join("dynamics.onnx")).unwrap();
    let e = err(&dir);
    assert!(e.contains("representation.onnx: Conv node 0 is not conv 0"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}
