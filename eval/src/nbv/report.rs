//! NBV-XP's `report.md` and `curves_<world>.png`, and the demo's section, from the
//! [`NbvEvaluation`].

use super::EvalNbvConfig;
use super::evaluation::{NbvEvaluation, NbvSummaryRow, Q_AUC_COMMON, q_at};
use crate::compare::Against;
use crate::curve::x_grid;
use crate::plot::{self, Band};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;
use sylva_env::config;
use sylva_env::error::Result;

/// `curves_<world>.png` of world type `world` (index `asset`): Q against the discovered ratio,
/// the mean and the min–max band of each policy (Fig 6.2).
pub(super) fn curves(ev: &NbvEvaluation, path: &Path, world: &str, asset: usize) -> Result<()> {
    let xs = x_grid(ev.cfg.explore.stop_discovered);
    let runs_per_policy =
        ev.jobs.iter().filter(|j| j.asset == asset && Some(&j.policy) == ev.kinds.first()).count();
    let bands: Vec<Band> = ev
        .kinds
        .iter()
        .enumerate()
        .map(|(ki, k)| {
            let runs: Vec<&Vec<_>> = ev
                .jobs
                .iter()
                .zip(&ev.runs)
                .filter(|(j, _)| j.asset == asset && j.policy == *k)
                .map(|(_, r)| r)
                .collect();
            let at: Vec<Vec<f64>> = xs.iter().map(|&x| runs.iter().map(|r| q_at(r, x)).collect()).collect();
            Band {
                label: k.name().to_string(),
                x: xs.clone(),
                mid: at.iter().map(|v| v.iter().sum::<f64>() / v.len().max(1) as f64).collect(),
                lo: at.iter().map(|v| v.iter().copied().fold(f64::INFINITY, f64::min)).collect(),
                hi: at.iter().map(|v| v.iter().copied().fold(f64::NEG_INFINITY, f64::max)).collect(),
                color: plot::PALETTE[ki % plot::PALETTE.len()],
            }
        })
        .collect();
    plot::band_grid_sized(
        path,
        &format!(
            "Q against discovered ground ({world}, {runs_per_policy} run{} per policy)",
            if runs_per_policy == 1 { "" } else { "s" }
        ),
        1,
        1,
        (720, 480),
        &[(String::new(), "discovered ratio".to_string(), bands)],
    )
}

/// `report.md`: the table, how many runs reached 70 %, every policy against the best
/// baseline with intervals, NBV against baselines per world type with Q split into its parts.
pub(super) fn markdown(ev: &NbvEvaluation) -> String {
    let (cfg, rows) = (&ev.cfg, &ev.summary);
    let mut s = String::new();
    let _ = writeln!(s, "# NBV-XP: exploration policies against map quality\n");
    let _ = writeln!(
        s,
        "Config `{}`: worlds {:?} ({}), seeds {:?}, noise {:?}, {} runs, mode {:?}, {}D; stop at {:.0} % \
         discovered or {} goals. Q is eq 6.5 over the observed cuboids of the region of interest \
         (COV in U_occ, 1 − L1/N in U_empty); `q_auc` is the area under Q against the discovered \
         ratio on [0, {}], divided by {}. Brackets: 95 % percentile-bootstrap intervals over the runs.\n",
        ev.label,
        cfg.worlds,
        cfg.sparsity,
        cfg.seeds,
        cfg.noise,
        cfg.runs,
        cfg.mode,
        cfg.dims,
        100.0 * cfg.explore.stop_discovered,
        cfg.explore.max_goals,
        cfg.explore.stop_discovered,
        cfg.explore.stop_discovered
    );
    let _ =
        writeln!(s, "| world | policy | runs | q_auc | final Q | goals to 70 % (reached) | decision ms |");
    let _ = writeln!(s, "|---|---|---|---|---|---|---|");
    for r in rows {
        let g = r.goals_to_70.map_or("–".to_string(), |g| format!("{g:.1}"));
        let iv = |v: f64, i: usize| match (r.intervals[i].lo, r.intervals[i].hi) {
            (Some(lo), Some(hi)) => format!("{v:.4} [{lo:.4}, {hi:.4}]"),
            _ => format!("{v:.4}"),
        };
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} ({}/{}) | {:.1} |",
            r.world,
            r.policy,
            r.runs,
            iv(r.q_auc, 0),
            iv(r.final_q, 1),
            g,
            r.reached,
            r.runs,
            r.decision_ms
        );
    }
    let _ = writeln!(
        s,
        "\n## Against the best baseline\n\nIn each world type, every policy against the baseline (frontier, \
         random or rh-nbv) with the best mean of the measure, over the runs both made (the same world, noise \
         level and run): the mean paired difference, its 95 % interval, the verdict (`better` or `worse` \
         only where the interval excludes 0, `tied` otherwise) and P = P(X > Y), the share of runs where \
         the policy's value is the larger.\n"
    );
    s += &against_table(ev, Against::BestBaseline);
    if ev.comparisons.iter().any(|c| c.against == Against::OneStep) {
        let _ = writeln!(
            s,
            "\n## Next-best trajectory against one-step NBV\n\nAs above, each `nbt-<stat>` against its \
             `nbv-<stat>`.\n"
        );
        s += &against_table(ev, Against::OneStep);
    }
    let _ = writeln!(s, "\n## Statistics-based NBV against the baselines (thesis Fig 6.2)\n");
    let _ = writeln!(
        s,
        "| world | best NBV (q_auc) | best baseline (q_auc) | mean NBV − mean baseline | the same with the thesis's min–max Q | U_occ part (mean COV): NBV, baseline | U_empty part (1 − L1/N): NBV, baseline | observed U_occ share |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|");
    let stat_policies: BTreeMap<&str, bool> = ev.kinds.iter().map(|k| (k.name(), k.is_baseline())).collect();
    for w in &cfg.worlds {
        let here: Vec<&NbvSummaryRow> = rows.iter().filter(|r| &r.world == w).collect();
        let nbv: Vec<&&NbvSummaryRow> =
            here.iter().filter(|r| stat_policies.get(r.policy.as_str()) == Some(&false)).collect();
        let base: Vec<&&NbvSummaryRow> =
            here.iter().filter(|r| stat_policies.get(r.policy.as_str()) == Some(&true)).collect();
        if nbv.is_empty() || base.is_empty() {
            continue;
        }
        let best = |v: &[&&NbvSummaryRow]| {
            v.iter().max_by(|a, b| a.q_auc.total_cmp(&b.q_auc)).map(|r| (r.policy.clone(), r.q_auc)).unwrap()
        };
        let mean = |v: &[&&NbvSummaryRow], f: fn(&NbvSummaryRow) -> f64| {
            v.iter().map(|r| f(r)).sum::<f64>() / v.len() as f64
        };
        let (bn, bq) = best(&nbv);
        let (bb, bbq) = best(&base);
        let _ = writeln!(
            s,
            "| {w} | {bn} ({bq:.4}) | {bb} ({bbq:.4}) | {:+.4} | {:+.4} | {:.4}, {:.4} | {:.4}, {:.4} | {:.1} % |",
            mean(&nbv, |r| r.q_auc) - mean(&base, |r| r.q_auc),
            mean(&nbv, |r| r.q_auc_minmax) - mean(&base, |r| r.q_auc_minmax),
            mean(&nbv, |r| r.q_auc_occ),
            mean(&base, |r| r.q_auc_occ),
            mean(&nbv, |r| r.q_auc_empty),
            mean(&base, |r| r.q_auc_empty),
            100.0 * here.iter().map(|r| r.occ_share).sum::<f64>() / here.len() as f64,
        );
    }
    let _ = writeln!(
        s,
        "\nCurves: {}.",
        cfg.worlds.iter().map(|w| format!("![{w}](curves_{w}.png)")).collect::<Vec<_>>().join(" ")
    );
    s
}

/// The summary columns the demo's table shows.
const SHOWN: usize = 7;

/// `sylva demo`'s policy comparison: configs/eval-nbv-quick.toml (two one-step NBV policies,
/// the next-best trajectory, rh-nbv and two baselines in the default tree world) into `out`;
/// returns the report section.
pub fn demo_section(out: &Path, progress: impl Fn(usize, usize) + Sync) -> Result<String> {
    let label = "configs/eval-nbv-quick.toml (built in)";
    let text = config::PRESETS.iter().find(|(k, _)| *k == "eval-nbv-quick").expect("embedded").1;
    let cfg: EvalNbvConfig = config::parse(text, label)?;
    let t = std::time::Instant::now();
    let dir = sylva_env::io::OutDir::create(out, false)?;
    let ev = super::evaluate(&cfg, label, progress)?;
    ev.write_into(&dir)?;
    dir.commit()?;
    let secs = t.elapsed().as_secs_f64();
    let name = out.file_name().map_or("nbv".into(), |n| n.to_string_lossy().into_owned());
    let mut s = format!(
        "## Exploration policies (NBV-XP, thesis Fig 6.2)\n\n`{label}`: {} in `tree-sparse-1`, {}D, \
         teleport, at most {} goals ({secs:.1} s). Q against the discovered ratio, and the summary \
         (`sylva eval nbv` writes the same for any grid):\n\n![curves]({name}/curves_tree.png)\n\n",
        cfg.policies.join(", "),
        cfg.dims,
        cfg.explore.max_goals
    );
    s += &crate::records::markdown_table(&ev.summary, SHOWN);
    Ok(s)
}

/// The rows of the comparisons `against` one kind of reference: one per world type and policy.
fn against_table(ev: &NbvEvaluation, against: Against) -> String {
    let mut s = String::from(
        "| world | policy | q_auc | final Q | q_auc to the discovered ratio both reached |\n|---|---|---|---|---|\n",
    );
    for w in &ev.cfg.worlds {
        for k in &ev.kinds {
            let cell = |m: &str| {
                ev.comparisons
                    .iter()
                    .find(|c| &c.group == w && c.policy == k.name() && c.measure == m && c.against == against)
                    .map(|c| format!("{} (P {:.2}) vs {}", c.text(), c.p_improve, c.reference))
            };
            let (q, f, c) = (cell("q_auc"), cell("final_q"), cell(Q_AUC_COMMON));
            if against == Against::BestBaseline || q.is_some() {
                let dash = || "–".to_string();
                let _ = writeln!(
                    s,
                    "| {w} | {} | {} | {} | {} |",
                    k.name(),
                    q.unwrap_or_else(dash),
                    f.unwrap_or_else(dash),
                    c.unwrap_or_else(dash)
                );
            }
        }
    }
    s
}
