//! The demo's learned-versus-baseline section.

use super::{EvalPolicy, TaskEval};
use crate::record::file_stems;
use std::path::Path;
use sylva_env::error::Result;
use sylva_env::rl::{Recovery, StepPolicyKind};

/// The summary columns the demo's tables show.
const SHOWN: usize = 10;

/// The demo's learned-versus-baseline section: for each task with a shipped policy under
/// `policies/<task>`, the policy beside `closest-frontier` (and `nbv-nobs` in 2D) on held-out
/// seeds (`seeds` in 2D, the first of them in 3D, whose episodes take longer; training never
/// uses them), each task's folder under `out`; markdown for the report. The policies are named
/// `muzero:policies/<task>` wherever `policies` is.
pub fn demo_section(
    out: &Path,
    policies: &Path,
    seeds: &[u64],
    progress: impl Fn(usize, usize) + Sync,
) -> Result<String> {
    let mut md = String::from("## Learned policies against the baselines (RL env, `sylva eval task`)\n\n");
    for task in ["coverage-2d", "quality-2d", "coverage-3d", "quality-3d"] {
        let pol = policies.join(task);
        let shown = Path::new("policies").join(task);
        if !pol.join("policy.json").is_file() {
            md += &format!(
                "- `{task}`: no shipped policy at `{}` (train and export one: README, `sylva train`).\n",
                shown.display()
            );
            continue;
        }
        let (cfg, label) = sylva_env::rl::load(task)?;
        let muzero =
            |recovery| EvalPolicy::MuZero { path: pol.clone(), shown: shown.clone(), sims: None, recovery };
        let mut policies = vec![
            muzero(None),
            muzero(Some(Recovery::default())),
            EvalPolicy::Step(StepPolicyKind::parse("closest-frontier")?),
        ];
        let seeds = if cfg.dims == 2 {
            policies.push(EvalPolicy::Step(StepPolicyKind::parse("nbv-nobs")?));
            seeds
        } else {
            &seeds[..1.min(seeds.len())]
        };
        let mut ev = TaskEval::new(cfg, &label, seeds.to_vec(), policies);
        ev.record = 1;
        let baselines = match ev.policies.len() - 2 {
            1 => "one baseline".to_string(),
            n => format!("{n} baselines"),
        };
        let t = std::time::Instant::now();
        let result = ev.run(&out.join(task), &progress)?;
        let sub = out.file_name().map_or("tasks".into(), |n| n.to_string_lossy().into_owned());
        md += &format!(
            "### `{task}`: `{}`, alone and with its recovery behaviour, beside {baselines}, seeds {:?} ({:.1} s)\n\n![curves]({sub}/{task}/curves.png)\n\n",
            shown.display(),
            seeds,
            t.elapsed().as_secs_f64(),
        );
        md += &crate::records::markdown_table(&result.summary, SHOWN);
        let stems = file_stems(&result.policies);
        md += &format!(
            "\nThe same episode (seed {}) as each policy played it (`--record 1`):\n\n",
            ev.seeds[0]
        );
        md += &format!("| {} |\n|{}\n", result.policies.join(" | "), "---|".repeat(result.policies.len()));
        let gifs: Vec<String> = result
            .policies
            .iter()
            .zip(&stems)
            .map(|(n, stem)| format!("![{n}]({sub}/{task}/record/{stem}-{}-0.gif)", ev.seeds[0]))
            .collect();
        md += &format!("| {} |\n\n", gifs.join(" | "));
    }
    Ok(md)
}
