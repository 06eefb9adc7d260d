//! A random agent on a vectorised env: 8 quality-2d envs stepped together, each choosing
//! uniformly among its allowed actions (`info.action_mask`), with Gymnasium's NEXT_STEP
//! autoreset. Prints the steps per second and the mean return of the finished episodes.
//!
//! `cargo run --release --example random_agent`; `cargo test` runs it too.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sylva_env::error::Result;
use sylva_env::rl::{AutoReset, ExploreEnv, TaskShared, VecEnv};

fn main() -> Result<()> {
    let (mut task, _label) = sylva_env::rl::load("quality-2d")?;
    task.max_steps = 40;
    let shared = TaskShared::new(task)?;
    let envs = (0..8).map(|_| ExploreEnv::<2>::new(shared.clone())).collect::<Result<Vec<_>>>()?;
    let mut venv = VecEnv::new(envs, AutoReset::NextStep)?;
    let mut infos = venv.reset(7)?;
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let (mut returns, t0) = (Vec::new(), std::time::Instant::now());
    let steps = 100;
    for _ in 0..steps {
        let actions: Vec<usize> = infos
            .iter()
            .map(|info| {
                let allowed: Vec<usize> = (0..9).filter(|&a| info.action_mask[a]).collect();
                allowed[rng.random_range(0..allowed.len())]
            })
            .collect();
        let step = venv.step(&actions)?;
        for (i, info) in step.infos.iter().enumerate() {
            if step.terminated[i] || step.truncated[i] {
                returns.push(info.episode_return);
            }
        }
        infos = step.infos;
    }
    let secs = t0.elapsed().as_secs_f64();
    let mean = returns.iter().sum::<f64>() / returns.len().max(1) as f64;
    println!(
        "{} env steps in {secs:.2} s ({:.0} steps/s); {} episodes ended, mean return {mean:.2}",
        steps * venv.len(),
        (steps * venv.len()) as f64 / secs,
        returns.len()
    );
    assert!(!returns.is_empty(), "40-step episodes end within 100 steps");
    Ok(())
}

#[test]
fn example_runs() {
    main().unwrap();
}
