//! The burn-free runtime as a robot's build has it: `sylva-agent` without its `burn` feature
//! (agent/examples/robot.rs) loads a shipped policy from its ONNX files and chooses, step after
//! step of an episode, the actions that burn's player chooses; its dependency tree holds no
//! burn crate. And `sylva bench runtime` finds the two backends agreeing.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use sylva_agent::exported::{Backend, Player};
use sylva_env::rl::{AnyEnv, Env, ResetOptions, TaskConfig, TaskShared};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn cargo() -> Command {
    let mut c = Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()));
    c.current_dir(root());
    c
}

/// One episode of `policy` played by burn's player: the steps as the example reads them (mask
/// bytes, observation) and the actions chosen.
fn episode(policy: &Path, seed: u64, steps: usize) -> (Vec<u8>, Vec<usize>) {
    let mut player = Player::open(policy, None, Backend::Burn).unwrap();
    let cfg: TaskConfig = sylva_env::config::parse(&player.spec.task_config, "task_config").unwrap();
    let mut env = AnyEnv::new(TaskShared::new(cfg).unwrap()).unwrap();
    let (mut obs, mut info) = env.reset(Some(seed), &ResetOptions::default()).unwrap();
    let (mut stream, mut actions) = (Vec::new(), Vec::new());
    player.reset(&obs).unwrap();
    for t in 0..steps {
        if t > 0 {
            player.observe(&obs);
        }
        stream.extend(info.action_mask.iter().map(|&m| m as u8));
        stream.extend(obs.iter().flat_map(|v| v.to_le_bytes()));
        let a = player.act(&info.action_mask);
        actions.push(a);
        let (o, _, terminated, truncated, i) = env.step(a).unwrap();
        (obs, info) = (o, i);
        if terminated || truncated {
            break;
        }
    }
    (stream, actions)
}

#[test]
fn a_build_without_burn_runs_a_shipped_policy_as_burn_does() {
    let target = root().join("target/runtime");
    let o = cargo()
        .args(["build", "--release", "-p", "sylva-agent", "--no-default-features", "--example", "robot"])
        .arg("--target-dir")
        .arg(&target)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let tree = cargo()
        .args(["tree", "-p", "sylva-agent", "--no-default-features", "-e", "normal", "--prefix", "none"])
        .output()
        .unwrap();
    let tree = String::from_utf8_lossy(&tree.stdout);
    assert!(tree.contains("prost") && tree.contains("rayon"), "{tree}");
    assert!(!tree.lines().any(|l| l.starts_with("burn") || l.starts_with("onnx-ir")), "{tree}");
    let robot = target.join("release/examples/robot");
    for name in ["quality-2d", "coverage-3d"] {
        let policy = root().join("policies").join(name);
        let (stream, actions) = episode(&policy, 1001, 40);
        assert!(actions.len() >= 20, "{name}: {} steps", actions.len());
        let mut child =
            Command::new(&robot).arg(&policy).stdin(Stdio::piped()).stdout(Stdio::piped()).spawn().unwrap();
        child.stdin.take().unwrap().write_all(&stream).unwrap();
        let out = child.wait_with_output().unwrap();
        assert!(out.status.success(), "{name}: {}", String::from_utf8_lossy(&out.stderr));
        let got: Vec<usize> =
            String::from_utf8_lossy(&out.stdout).lines().map(|l| l.parse().unwrap()).collect();
        assert_eq!(got, actions, "{name}");
        // A stream cut inside a step is refused.
        let mut child = Command::new(&robot)
            .arg(&policy)
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        child.stdin.take().unwrap().write_all(&stream[..stream.len() - 3]).unwrap();
        let out = child.wait_with_output().unwrap();
        assert_eq!(out.status.code(), Some(2));
        assert!(String::from_utf8_lossy(&out.stderr).contains("ends inside a step"));
    }
}

#[test]
fn bench_runtime_finds_the_backends_agreeing_on_evaluation_episodes() {
    let o = Command::new(env!("CARGO_BIN_EXE_sylva"))
        .args(["bench", "runtime", "--policy", "policies/quality-2d", "--episodes", "2", "--json"])
        .current_dir(root())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let steps = v["steps"].as_u64().unwrap();
    assert!(steps >= 40, "{v}");
    assert_eq!(v["same_action"].as_u64(), Some(steps), "{v}");
    assert_eq!(v["task"], "quality-2d");
    for k in ["max_latent_diff", "max_policy_logit_diff", "max_next_latent_diff", "max_reward_diff"] {
        assert!(v[k].as_f64().unwrap() < 1e-5, "{k}: {v}");
    }
    // Values are decoded from a support of ±20 on the h-scale (values up to ~440): 1e-5 relative.
    assert!(v["max_value_diff"].as_f64().unwrap() < 1e-2, "{v}");
    assert!(v["burn_decision_ms"].as_f64().unwrap() > 0.0 && v["native_decision_ms"].as_f64().unwrap() > 0.0);
}
