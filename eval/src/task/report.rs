//! A task evaluation's `report.md` and `curves.png`, from the [`Evaluation`].

use super::evaluation::{Evaluation, SummaryRow};
use super::measures::MEASURES;
use super::play::StepRec;
use crate::compare::Against;
use crate::curve::{value_at_by, x_grid};
use crate::plot::{self, Band};
use std::path::Path;
use sylva_env::error::Result;

/// `report.md`: what ran, the summary with each measure's interval, every policy against the
/// best baseline of each measure (and against the reference), the per-episode best.
pub fn markdown(ev: &Evaluation) -> String {
    let (c, st) = (&ev.setup.cfg, &ev.setup);
    let mut s = format!(
        "# RL env evaluation: `{}`\n\nTask `{}` ({}), {}D, {} control, worlds {:?} ({}), lidar `{}`, noise {}; \
         max {} steps, terminated at {:.0} % discovered. Seeds {:?}, {} episode(s) per seed. `coverage_auc` \
         = the discovered ratio summed over steps 1..={} (an episode that ended keeps its last value) / {}; \
         `q_auc` = area under Q against the discovered ratio on [0, {}] / {}.\n\n",
        c.preset_name(),
        st.label,
        c.task.name(),
        c.dims,
        match c.control {
            sylva_env::robot::Mode::Teleport => "teleport",
            sylva_env::robot::Mode::Husky => "husky",
        },
        c.worlds,
        c.sparsity,
        c.lidar,
        c.noise,
        c.max_steps,
        100.0 * c.stop_discovered,
        st.seeds,
        st.episodes_per_seed,
        c.max_steps,
        c.max_steps,
        c.stop_discovered,
        c.stop_discovered
    );
    s += &format!(
        "`qroi_auc` = qroi (Q × observed / region cuboids) summed over steps 1..={} the same way / {}; \
         `stalled` = an episode with {} consecutive steps, starting below {} discovered, gaining less than {} of discovered ratio; \
         `qocc_auc`, `qempty_auc` = qroi's parts summed the same way: the observed occupied cuboids' COV \
         over the region's occupied cuboids (by the ground truth), and the observed empty cuboids' \
         1 − L1/N over its empty ones; \
         `decision ms` = the policy's wall-clock time per step. Brackets: {:.0} % percentile-bootstrap \
         intervals over the episodes ({} resamples).\n\n",
        c.max_steps,
        c.max_steps,
        st.stall.window,
        st.stall.covered,
        st.stall.min_gain,
        100.0 * st.bootstrap.level,
        st.bootstrap.resamples
    );
    s += "| policy | episodes | return | qroi_auc | qocc_auc | qempty_auc | q_auc | coverage_auc | stalled | decision ms | steps to 70 % (reached) |\n|---|---|---|---|---|---|---|---|---|---|---|\n";
    for r in &ev.summary {
        let g = r.steps_to_70.map_or("–".to_string(), |g| format!("{g:.1}"));
        s += &format!(
            "| {} | {} | {:.3} | {} | {} | {} | {} | {} | {} | {:.3} | {} ({}/{}) |\n",
            r.policy,
            r.episodes,
            r.return_mean,
            with_interval(r, 3, 4),
            with_interval(r, 5, 4),
            with_interval(r, 6, 4),
            with_interval(r, 2, 4),
            with_interval(r, 1, 4),
            with_interval(r, 4, 2),
            r.decision_ms,
            g,
            r.reached,
            r.episodes
        );
    }
    s += &comparisons(ev, Against::BestBaseline);
    s += &comparisons(ev, Against::Reference);
    s += &comparisons(ev, Against::OneStep);
    s += &oracle_shares(ev);
    if let Some(b) = &ev.hindsight {
        let n = ev.policies.iter().filter(|n| super::EvalPolicy::is_baseline(n)).count();
        s += &format!(
            "\nPer-episode best of the {n} step policies (in hindsight, the best of them in each episode \
             and measure, which no single policy can be): qroi_auc {:.4}, q_auc {:.4}, coverage_auc {:.4}.\n",
            b.qroi_auc, b.q_auc, b.coverage_auc
        );
    }
    s += "\n![curves](curves.png)\n";
    s
}

/// The section of each policy's share of the way from the best baseline to the best oracle,
/// when the evaluation ran an oracle.
fn oracle_shares(ev: &Evaluation) -> String {
    if !ev.policies.iter().any(|p| super::EvalPolicy::is_oracle(p)) {
        return String::new();
    }
    let measures = ["qroi_auc", "qocc_auc", "qempty_auc", "q_auc", "coverage_auc"];
    let mut s = "\n## Share of the way to the oracles\n\nThe oracles (`oracle-1`, `oracle-nbv`) read the ground \
                 truth to choose (SPEC §11): they are ceilings, never baselines. Each cell: the policy's mean as \
                 a share of the way from the best baseline's mean (0) to the best oracle's (1); – where no \
                 oracle's mean is above the best baseline's.\n\n"
        .to_string();
    s += &format!("| policy | {} |\n|---|{}\n", measures.join(" | "), "---|".repeat(measures.len()));
    for p in ev.policies.iter().filter(|p| !super::EvalPolicy::is_oracle(p)) {
        let cells: Vec<String> = measures
            .iter()
            .map(|m| ev.oracle_share(p, m).map_or("–".to_string(), |v| format!("{v:.2}")))
            .collect();
        s += &format!("| {p} | {} |\n", cells.join(" | "));
    }
    s
}

/// `mean [lo, hi]` of measure `k` of `r`, with `d` decimals.
fn with_interval(r: &SummaryRow, k: usize, d: usize) -> String {
    let m = r.mean(MEASURES[k].name);
    match (r.intervals[k].lo, r.intervals[k].hi) {
        (Some(lo), Some(hi)) => format!("{m:.d$} [{lo:.d$}, {hi:.d$}]"),
        _ => format!("{m:.d$}"),
    }
}

/// The section of the comparisons `against` the best baseline or the reference: one row per
/// policy, a cell per measure.
fn comparisons(ev: &Evaluation, against: Against) -> String {
    let rows: Vec<_> = ev.comparisons.iter().filter(|c| c.against == against).collect();
    if rows.is_empty() {
        return String::new();
    }
    let measures =
        ["qroi_auc", "qocc_auc", "qempty_auc", "q_auc", "coverage_auc", "stalled_share", "return_mean"];
    let mut s = match against {
        Against::BestBaseline => {
            let best: Vec<String> =
                measures.iter().filter_map(|m| ev.best_baseline(m).map(|b| format!("{m} `{b}`"))).collect();
            format!(
                "\n## Against the best baseline\n\nThe best step policy of each measure (by its mean): {}. Each \
                 cell: the mean paired difference over the episodes both played, its {:.0} % interval, and the \
                 verdict — `better` or `worse` only where the interval excludes 0, `tied` otherwise (for \
                 stalled_share, lower is better); P = the probability of improvement P(X > Y), the share of \
                 episodes where the policy's value is the better one (the larger; for stalled_share the \
                 smaller), ties counting ½.\n\n",
                best.join(", "),
                100.0 * ev.setup.bootstrap.level
            )
        }
        Against::Reference => format!(
            "\n## Against `{}` (`--reference`)\n\nAs above, every policy against the reference.\n\n",
            ev.setup.reference.as_deref().unwrap_or_default()
        ),
        Against::OneStep => "\n## Next-best trajectory against one-step NBV\n\nAs above, each `nbt-<stat>` \
                             against its `nbv-<stat>`.\n\n"
            .to_string(),
    };
    s += &format!("| policy | {} |\n|---|{}\n", measures.join(" | "), "---|".repeat(measures.len()));
    for p in &ev.policies {
        let cells: Vec<String> = measures
            .iter()
            .map(|m| {
                rows.iter()
                    .find(|c| &c.policy == p && c.measure == *m)
                    .map_or("–".to_string(), |c| format!("{} (P {:.2})", c.text(), c.p_improve))
            })
            .collect();
        if cells.iter().any(|c| c != "–") {
            s += &format!("| {p} | {} |\n", cells.join(" | "));
        }
    }
    s
}

/// `curves.png`: the mean and the min–max band per policy of the discovered ratio and of qroi
/// against steps, of Q against the discovered ratio, and of qroi's parts (qocc, qempty)
/// against steps.
pub fn curves(ev: &Evaluation, path: &Path) -> Result<()> {
    let cfg = &ev.setup.cfg;
    let steps: Vec<f64> = (0..=cfg.max_steps).map(|s| s as f64).collect();
    let xs = x_grid(cfg.stop_discovered);
    let band = |label: &str, color, x: &[f64], at: Vec<Vec<f64>>| Band {
        label: label.to_string(),
        x: x.to_vec(),
        mid: at.iter().map(|v| v.iter().sum::<f64>() / v.len().max(1) as f64).collect(),
        lo: at.iter().map(|v| v.iter().copied().fold(f64::INFINITY, f64::min)).collect(),
        hi: at.iter().map(|v| v.iter().copied().fold(f64::NEG_INFINITY, f64::max)).collect(),
        color,
    };
    let jobs = ev.jobs();
    let (mut cov, mut qual, mut qroi) = (Vec::new(), Vec::new(), Vec::new());
    let (mut qocc, mut qempty) = (Vec::new(), Vec::new());
    for (k, p) in ev.policies.iter().enumerate() {
        let runs: Vec<&[StepRec]> =
            jobs.iter().zip(&ev.steps).filter(|(j, _)| j.policy == k).map(|(_, r)| &r[..]).collect();
        let color = plot::PALETTE[k % plot::PALETTE.len()];
        let at_step = |v: fn(&StepRec) -> f64| -> Vec<Vec<f64>> {
            steps
                .iter()
                .map(|&t| runs.iter().map(|r| r.get(t as usize).map_or(v(r.last().unwrap()), v)).collect())
                .collect()
        };
        cov.push(band(p, color, &steps, at_step(|s| s.discovered)));
        qroi.push(band(p, color, &steps, at_step(|s| s.qroi)));
        qocc.push(band(p, color, &steps, at_step(|s| s.qocc)));
        qempty.push(band(p, color, &steps, at_step(|s| s.qempty)));
        let at_x: Vec<Vec<f64>> = xs
            .iter()
            .map(|&x| runs.iter().map(|r| value_at_by(r, x, |s| s.discovered, |s| s.q)).collect())
            .collect();
        qual.push(band(p, color, &xs, at_x));
    }
    plot::band_grid_sized(
        path,
        &format!(
            "{}: {} episodes per policy",
            cfg.preset_name(),
            ev.setup.seeds.len() * ev.setup.episodes_per_seed
        ),
        2,
        3,
        (640, 460),
        &[
            ("discovered ratio against steps".into(), "step".into(), cov),
            ("qroi (good map built) against steps".into(), "step".into(), qroi),
            ("Q against discovered ground".into(), "discovered ratio".into(), qual),
            ("qocc (occupied cuboids' part of qroi) against steps".into(), "step".into(), qocc),
            ("qempty (empty cuboids' part of qroi) against steps".into(), "step".into(), qempty),
        ],
    )
}
