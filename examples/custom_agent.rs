//! A user's own agent evaluated against `closest-frontier`, exactly as `sylva eval task`
//! measures the built-in policies: the same episodes, Q against the ground truth after every
//! step, the results in memory (an `Evaluation`: summary, comparisons with intervals) and the
//! same output files (`episodes.csv`, `steps.csv`, `summary.csv`, `comparisons.csv`,
//! `curves.png`, `report.md`).
//!
//! The agent moves to the allowed neighbouring cell with the most unknown ground within 3 m of
//! it (ties broken at random), reading only its own map through `Turn::map`.
//!
//! `cargo run --release --example custom_agent [OUT]`; `cargo test` runs it too.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sylva_env::error::Result;
use sylva_env::grid::{Cell, NEIGHBOURS8};
use sylva_env::rl::{Agent, StepPolicyKind, Turn};
use sylva_eval::task::{EvalPolicy, Evaluation, TaskEval};

/// Greedy for unknown ground near the next cell.
struct UnknownSeeker {
    rng: ChaCha8Rng,
}

impl<const D: usize> Agent<D> for UnknownSeeker {
    fn reset(&mut self, _turn: &Turn<'_, D>) -> Result<()> {
        Ok(())
    }

    fn act(&mut self, turn: &Turn<'_, D>) -> Result<usize> {
        let ground = turn.map.ground();
        let [nx, ny] = ground.spec.shape.map(|n| n as i64);
        let unknown_near = |x: i64, y: i64| {
            let mut n = 0;
            for (dx, dy) in (-3..=3).flat_map(|dx| (-3..=3).map(move |dy| (dx, dy))) {
                let (cx, cy) = (x + dx, y + dy);
                if cx >= 0 && cy >= 0 && cx < nx && cy < ny {
                    n += (ground.cells[ground.spec.linear([cx as usize, cy as usize])] == Cell::Unknown)
                        as u32;
                }
            }
            n
        };
        let [x, y] = turn.info.cell.map(|v| v as i64);
        let scored: Vec<(u32, usize)> = (1..9)
            .filter(|&a| turn.info.action_mask[a])
            .map(|a| {
                let (dx, dy) = NEIGHBOURS8[a - 1];
                (unknown_near(x + dx, y + dy), a)
            })
            .collect();
        let Some(best) = scored.iter().map(|s| s.0).max() else { return Ok(0) };
        let top: Vec<usize> = scored.iter().filter(|s| s.0 == best).map(|s| s.1).collect();
        Ok(top[self.rng.random_range(0..top.len())])
    }

    fn name(&self) -> String {
        "unknown-seeker".into()
    }
}

/// The agent beside closest-frontier, on one episode of each of `seeds`, `max_steps` steps at
/// most, written to `out`; returns the results.
fn evaluate(out: &std::path::Path, seeds: Vec<u64>, max_steps: usize) -> Result<Evaluation> {
    let (mut task, label) = sylva_env::rl::load("quality-2d")?;
    task.max_steps = max_steps;
    let policies = vec![
        EvalPolicy::custom("unknown-seeker", |seed| UnknownSeeker { rng: ChaCha8Rng::seed_from_u64(seed) })?,
        EvalPolicy::Step(StepPolicyKind::parse("closest-frontier")?),
    ];
    TaskEval::new(task, &label, seeds, policies).run(out, |_, _| {})
}

fn main() -> Result<()> {
    let out = std::env::args().nth(1).map_or_else(
        || std::env::temp_dir().join(format!("sylva-custom-agent-{}", std::process::id())),
        std::path::PathBuf::from,
    );
    let result = evaluate(&out, vec![1001, 1002], 60)?;
    for r in &result.summary {
        println!("{}: qroi_auc {:.4}, coverage_auc {:.4}", r.policy, r.qroi_auc, r.coverage_auc);
    }
    for c in result.comparisons.iter().filter(|c| c.measure == "qroi_auc") {
        println!("{} against {} in qroi_auc: {}", c.policy, c.reference, c.text());
    }
    println!("written to {}", out.display());
    Ok(())
}

#[test]
fn example_runs() {
    let out = std::env::temp_dir().join(format!("sylva-example-custom-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let result = evaluate(&out, vec![1001], 30).unwrap();
    let names: Vec<&str> = result.summary.iter().map(|r| r.policy.as_str()).collect();
    assert_eq!(names, ["unknown-seeker", "closest-frontier"]);
    // The folder holds what the evaluation holds.
    let summary: Vec<std::collections::HashMap<String, String>> =
        csv::Reader::from_path(out.join("summary.csv")).unwrap().deserialize().map(|r| r.unwrap()).collect();
    assert_eq!(summary[0]["policy"], "unknown-seeker");
    assert_eq!(
        summary[0]["qroi_auc"].parse::<f64>().unwrap(),
        sylva_eval::records::round_to(result.summary[0].qroi_auc, 6)
    );
    // The agent is compared with the one baseline, on the one episode.
    let c = result.comparisons.iter().find(|c| c.measure == "qroi_auc").unwrap();
    assert_eq!((c.policy.as_str(), c.reference.as_str(), c.pairs), ("unknown-seeker", "closest-frontier", 1));
    let _ = std::fs::remove_dir_all(&out);
}
