//! Load an exported policy (`sylva export`, here the shipped `policies/quality-2d`) and act with
//! it in its own task: one episode, the network and its search choosing every step.
//!
//! `cargo run --release --example load_policy [POLICY_DIR]`; `cargo test` runs it too.

use std::path::{Path, PathBuf};
use sylva_agent::exported::PolicySpec;
use sylva_env::error::Result;
use sylva_env::rl::{Agent, Env, ExploreEnv, ResetOptions, TaskConfig, TaskShared};
use sylva_eval::task::MuZeroAgent;

/// Play one episode of seed `seed` with the policy in `dir`, at most `max_steps` steps; returns
/// the actions and the final discovered ratio.
fn play(dir: &Path, seed: u64, max_steps: usize) -> Result<(Vec<usize>, f64)> {
    // The policy folder holds the task it was trained in (observation channels included).
    let spec = PolicySpec::read(dir)?;
    let mut task: TaskConfig = sylva_env::config::parse(&spec.task_config, "policy.json task_config")?;
    task.max_steps = max_steps;
    let mut env = ExploreEnv::<2>::new(TaskShared::new(task)?)?;
    let mut agent = MuZeroAgent::<2>::load(dir, None, None, seed)?;
    let (mut obs, _) = env.reset(Some(seed), &ResetOptions::default())?;
    agent.reset(&env.turn(&obs).expect("after reset"))?;
    let mut actions = Vec::new();
    loop {
        let a = agent.act(&env.turn(&obs).expect("after reset"))?;
        actions.push(a);
        let (o, _reward, terminated, truncated, info) = env.step(a)?;
        obs = o;
        if terminated || truncated {
            return Ok((actions, info.discovered));
        }
    }
}

fn main() -> Result<()> {
    let dir = std::env::args()
        .nth(1)
        .map_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("policies/quality-2d"), PathBuf::from);
    let (actions, discovered) = play(&dir, 1001, 100)?;
    println!(
        "{} steps, {:.1} % of the ground discovered; actions {actions:?}",
        actions.len(),
        100.0 * discovered
    );
    Ok(())
}

#[test]
fn example_runs() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("policies/quality-2d");
    let (a, d) = play(&dir, 1001, 20).unwrap();
    assert_eq!(a.len(), 20, "a 20-step episode that does not reach 70 %");
    assert!(d > 0.05 && d < 0.7, "{d}");
    // The search runs without noise: the same episode twice.
    assert_eq!(play(&dir, 1001, 20).unwrap().0, a);
}
