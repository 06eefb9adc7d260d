//! `sylva bench runtime`: an exported policy on its two backends — burn on `model.bpk`, and
//! the burn-free runtime on its ONNX files — side by side on the same evaluation episodes. At
//! every step both search the same input (the episode goes on with burn's action); the bench
//! counts the steps where they choose differently, measures how far apart their networks'
//! outputs are, and times each decision. With a dump folder it also writes the steps' network
//! inputs and burn's outputs of h, g and f on them, for a check by another runtime
//! (onnxruntime: docs/onnx.md).

use super::agents::{EvalPolicy, MakeAgent};
use super::{Plan, TaskEval};
use serde::Serialize;
use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::Instant;
use sylva_agent::exported::{Backend, Player, PolicySpec};
use sylva_agent::mcts::SearchResult;
use sylva_env::config::Validate;
use sylva_env::error::{Error, Result};
use sylva_env::rl::{Agent, Turn};

/// A step where the backends chose different actions.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Disagreement {
    /// The episode's seed.
    pub seed: u64,
    /// Its step.
    pub step: usize,
    /// burn's action (the one taken).
    pub burn_action: usize,
    /// The runtime's.
    pub native_action: usize,
    /// ln p(burn's) − ln p(the runtime's) in burn's search: the gap of the two actions'
    /// final scores (noise-free Gumbel: logits + σ(completed Q)), 0 for an exact tie.
    pub burn_score_gap: f64,
    /// The same gap in the runtime's search (negative: it scores its own action higher).
    pub native_score_gap: f64,
}

/// What `sylva bench runtime` prints.
#[derive(Clone, Debug, Serialize)]
pub struct RuntimeBench {
    /// The policy folder.
    pub policy: String,
    /// The evaluated task.
    pub task: String,
    /// Episode seeds.
    pub seeds: Vec<u64>,
    /// Simulations per search.
    pub simulations: usize,
    /// Steps (decisions) compared.
    pub steps: usize,
    /// Steps where both chose the same action.
    pub same_action: usize,
    /// Steps where they did not (each listed in `disagreements`).
    pub different_action: usize,
    /// Of those, the ones whose two actions burn's search scores within 10⁻⁴ of each other.
    pub near_ties: usize,
    /// Largest |burn − runtime| over the steps: latents of h, policy logits and values of f
    /// at the root; next latents, rewards and values of g + f for the action taken.
    pub max_latent_diff: f64,
    /// See `max_latent_diff`.
    pub max_policy_logit_diff: f64,
    /// See `max_latent_diff`.
    pub max_value_diff: f64,
    /// See `max_latent_diff`.
    pub max_next_latent_diff: f64,
    /// See `max_latent_diff`.
    pub max_reward_diff: f64,
    /// Median milliseconds of one decision (a whole search), burn.
    pub burn_decision_ms: f64,
    /// Median milliseconds of one decision, the burn-free runtime.
    pub native_decision_ms: f64,
    /// Median milliseconds of h + f on one input (the search's first network call; its other
    /// calls, g + f, run on the same dense layers in both), burn.
    pub burn_initial_ms: f64,
    /// The same, the burn-free runtime.
    pub native_initial_ms: f64,
    /// Rayon threads of the process.
    pub threads: usize,
    /// Rows written to the dump folder (0 without one).
    pub dumped_rows: usize,
    /// The steps where the actions differ.
    pub disagreements: Vec<Disagreement>,
}

/// One compared step.
#[derive(Clone, Debug, Default)]
struct StepCheck {
    seed: u64,
    step: usize,
    burn_action: usize,
    native_action: usize,
    gaps: (f64, f64),
    diffs: [f64; 5],
    burn_ms: f64,
    native_ms: f64,
    /// h + f at the root, burn and the runtime.
    h_ms: (f64, f64),
    /// The stacked input, kept for the dump.
    input: Option<Vec<f32>>,
}

struct Shared {
    policy: std::path::PathBuf,
    sims: Option<usize>,
    /// Inputs kept per episode for the dump (its first steps; the dump takes the first of all
    /// in seed order).
    keep: usize,
    steps: Mutex<Vec<StepCheck>>,
}

struct Maker(Arc<Shared>);

impl MakeAgent for Maker {
    fn make_2d(&self, seed: u64) -> Result<Box<dyn Agent<2>>> {
        Ok(Box::new(Both::new(self.0.clone(), seed)?))
    }
    fn make_3d(&self, seed: u64) -> Result<Box<dyn Agent<3>>> {
        Ok(Box::new(Both::new(self.0.clone(), seed)?))
    }
}

/// The two players of one episode.
struct Both {
    shared: Arc<Shared>,
    burn: Player,
    native: Player,
    seed: u64,
    steps: usize,
    checks: Vec<StepCheck>,
}

impl Both {
    fn new(shared: Arc<Shared>, seed: u64) -> Result<Both> {
        Ok(Both {
            burn: Player::open(&shared.policy, shared.sims, Backend::Burn)?,
            native: Player::open(&shared.policy, shared.sims, Backend::Native)?,
            shared,
            seed,
            steps: 0,
            checks: Vec::new(),
        })
    }
}

impl Drop for Both {
    fn drop(&mut self) {
        if let Ok(mut all) = self.shared.steps.lock() {
            all.append(&mut self.checks);
        }
    }
}

fn max_diff(a: &[f32], b: &[f32]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs() as f64).fold(0.0, f64::max)
}

/// ln p(a) − ln p(b) of a search's policy target.
fn gap(r: &SearchResult, a: usize, b: usize) -> f64 {
    (r.policy[a] as f64).ln() - (r.policy[b] as f64).ln()
}

impl<const D: usize> Agent<D> for Both {
    fn reset(&mut self, turn: &Turn<'_, D>) -> Result<()> {
        self.burn.reset(turn.obs)?;
        self.native.reset(turn.obs)?;
        self.steps = 0;
        Ok(())
    }

    fn act(&mut self, turn: &Turn<'_, D>) -> Result<usize> {
        if turn.info.step > self.steps {
            self.burn.observe(turn.obs);
            self.native.observe(turn.obs);
            self.steps = turn.info.step;
        }
        let mask = &turn.info.action_mask;
        // Alternate which backend goes first, so that neither always finds the caches warm.
        let time = |p: &mut Player| {
            let t = Instant::now();
            let r = p.decide(mask);
            (r, 1e3 * t.elapsed().as_secs_f64())
        };
        let ((rb, tb), (rn, tn)) = if self.steps.is_multiple_of(2) {
            let b = time(&mut self.burn);
            (b, time(&mut self.native))
        } else {
            let n = time(&mut self.native);
            (time(&mut self.burn), n)
        };
        let (ab, an) = (rb.action[0], rn.action[0]);
        let t = Instant::now();
        let ib = self.burn.initial();
        let hb = 1e3 * t.elapsed().as_secs_f64();
        let t = Instant::now();
        let inn = self.native.initial();
        let hn = 1e3 * t.elapsed().as_secs_f64();
        // g + f of both on burn's latent, for the action taken.
        let gb = self.burn.recurrent(&ib.hidden, &[ab as u8]);
        let gn = self.native.recurrent(&ib.hidden, &[ab as u8]);
        let input = (self.checks.len() < self.shared.keep).then(|| self.burn.stacked_input().to_vec());
        self.checks.push(StepCheck {
            seed: self.seed,
            step: self.steps,
            burn_action: ab,
            native_action: an,
            gaps: (gap(&rb, ab, an), gap(&rn, ab, an)),
            diffs: [
                max_diff(&ib.hidden, &inn.hidden),
                max_diff(&ib.logits, &inn.logits),
                max_diff(&ib.value, &inn.value),
                max_diff(&gb.hidden, &gn.hidden),
                max_diff(&gb.reward, &gn.reward),
            ],
            burn_ms: tb,
            native_ms: tn,
            h_ms: (hb, hn),
            input,
        });
        self.burn.follow(mask, ab);
        self.native.follow(mask, ab);
        Ok(ab)
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Compare the backends of policy folder `policy` on one episode per seed of `seeds` of task
/// `task` (preset or file; `None`: the one it was evaluated on, else its training task),
/// searched with `sims` simulations (`None`: its own), episodes of at most `max_steps` steps;
/// with `dump`, write the inputs and burn's outputs of up to `dump_rows` steps there.
pub fn bench_runtime(
    policy: &Path,
    task: Option<&str>,
    seeds: Vec<u64>,
    sims: Option<usize>,
    max_steps: Option<usize>,
    dump: Option<(&Path, usize)>,
) -> Result<RuntimeBench> {
    let spec = PolicySpec::read(policy)?;
    // Both backends must load before any episode runs (one-line errors).
    Player::open(policy, sims, Backend::Native)?;
    let task = match task {
        Some(t) => t.to_string(),
        None => spec.provenance.eval.get("task").and_then(|t| t.as_str()).unwrap_or(&spec.task).to_string(),
    };
    let (mut cfg, label) = sylva_env::rl::load(&task)?;
    if let Some(m) = max_steps {
        cfg.max_steps = m;
    }
    cfg.validate(&label)?;
    let out_dir = match dump {
        Some((dir, _)) => Some(sylva_env::io::OutDir::create(dir, false)?),
        None => None,
    };
    let rows = dump.map_or(0, |(_, n)| n);
    let shared =
        Arc::new(Shared { policy: policy.to_path_buf(), sims, keep: rows, steps: Mutex::new(Vec::new()) });
    let own = EvalPolicy::muzero(policy, sims, None).own_observation()?.expect("a policy's own observation");
    let agent = EvalPolicy::custom_seeing("backends", Maker(shared.clone()), own)?;
    let ev = TaskEval::new(cfg, &label, seeds.clone(), vec![agent]);
    Plan::new(ev)?.play_all(None, |_, _| {})?;
    let mut steps =
        std::mem::take(&mut *shared.steps.lock().map_err(|_| Error::input("a bench thread panicked"))?);
    steps.sort_by_key(|s| (seeds.iter().position(|&x| x == s.seed), s.step));
    let max = |k: usize| steps.iter().map(|s| s.diffs[k]).fold(0.0, f64::max);
    let disagreements: Vec<Disagreement> = steps
        .iter()
        .filter(|s| s.burn_action != s.native_action)
        .map(|s| Disagreement {
            seed: s.seed,
            step: s.step,
            burn_action: s.burn_action,
            native_action: s.native_action,
            burn_score_gap: s.gaps.0,
            native_score_gap: s.gaps.1,
        })
        .collect();
    let mut dumped_rows = 0;
    if let (Some(out), Some((_, n))) = (out_dir, dump) {
        let kept: Vec<&StepCheck> = steps.iter().filter(|s| s.input.is_some()).take(n).collect();
        dumped_rows = kept.len();
        write_dump(&out, policy, &spec, &kept)?;
        out.commit()?;
    }
    let sims = sims.unwrap_or(spec.search.simulations);
    Ok(RuntimeBench {
        policy: policy.display().to_string(),
        task,
        seeds,
        simulations: sims,
        steps: steps.len(),
        same_action: steps.len() - disagreements.len(),
        different_action: disagreements.len(),
        near_ties: disagreements.iter().filter(|d| d.burn_score_gap.abs() < 1e-4).count(),
        max_latent_diff: max(0),
        max_policy_logit_diff: max(1),
        max_value_diff: max(2),
        max_next_latent_diff: max(3),
        max_reward_diff: max(4),
        burn_decision_ms: median(steps.iter().map(|s| s.burn_ms).collect()),
        native_decision_ms: median(steps.iter().map(|s| s.native_ms).collect()),
        burn_initial_ms: median(steps.iter().map(|s| s.h_ms.0).collect()),
        native_initial_ms: median(steps.iter().map(|s| s.h_ms.1).collect()),
        threads: rayon::current_num_threads(),
        dumped_rows,
        disagreements,
    })
}

/// The dump: `observation.npy` [N, planes, H, W] (the stacked inputs), `action.npy` [N]
/// (int64, the action taken) and burn's outputs on them (`onnx::reference`), one `.npy` each.
fn write_dump(
    out: &sylva_env::io::OutDir,
    policy: &Path,
    spec: &PolicySpec,
    kept: &[&StepCheck],
) -> Result<()> {
    use sylva_env::io::write_npy;
    let io = spec.io;
    let planes = spec.net.input_planes(&io);
    let n = kept.len();
    let obs: Vec<f32> = kept.iter().flat_map(|s| s.input.as_deref().unwrap_or(&[]).iter().copied()).collect();
    let actions: Vec<u8> = kept.iter().map(|s| s.burn_action as u8).collect();
    write_npy(&out.path("observation.npy"), &[n, planes, io.height, io.width], &obs)?;
    write_npy(&out.path("action.npy"), &[n], &actions.iter().map(|&a| a as i64).collect::<Vec<_>>())?;
    let net = sylva_agent::exported::load_net(policy, spec, &sylva_agent::net::Device::flex())?;
    // In blocks, so that burn's intermediate tensors stay small.
    let mut outputs: Vec<(String, Vec<f32>)> = Vec::new();
    for (k, block) in actions.chunks(100).enumerate() {
        let len = planes * io.height * io.width;
        let o = &obs[k * 100 * len..(k * 100 + block.len()) * len];
        let part = sylva_agent::onnx::reference(&net, &spec.net, &io, o, block);
        if outputs.is_empty() {
            outputs = part;
        } else {
            for ((_, all), (_, p)) in outputs.iter_mut().zip(part) {
                all.extend(p);
            }
        }
    }
    for (name, values) in outputs {
        let width = values.len() / n.max(1);
        write_npy(&out.path(&format!("{name}.npy")), &[n, width], &values)?;
    }
    Ok(())
}
