//! A task evaluation's results in memory: every episode and step, the summary per policy with
//! the intervals of its measures and its differences from the best baseline (SPEC §11), the
//! comparisons, and the per-episode best of the baselines. Files, report and demo are written
//! from it.

use super::EvalPolicy;
use super::measures::{EpisodeRow, MEASURES, Measure, StallRule};
use super::play::{Job, StepRec};
use crate::compare::{Against, Bootstrap, Bounds, ComparisonRow, Estimate};
use crate::records::round_to;
use serde::ser::SerializeStruct;
use serde::{Serialize, Serializer};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use sylva_env::error::{Error, Result};
use sylva_env::goal::PolicyKind;
use sylva_env::rl::TaskConfig;

/// What an evaluation ran, as its report states it.
#[derive(Clone, Debug)]
pub struct Setup {
    /// The evaluated task.
    pub cfg: TaskConfig,
    /// The file or preset it came from.
    pub label: String,
    /// The `--seeds`.
    pub seeds: Vec<u64>,
    /// Episodes per seed.
    pub episodes_per_seed: usize,
    /// When an episode counts as stalled.
    pub stall: StallRule,
    /// The policy every other is also compared with (`--reference`).
    pub reference: Option<String>,
    /// The intervals' resampling.
    pub bootstrap: Bootstrap,
}

/// A task evaluation's results.
#[derive(Clone, Debug)]
pub struct Evaluation {
    /// What ran.
    pub setup: Setup,
    /// The policies' names, in the evaluation's order.
    pub policies: Vec<String>,
    /// One row per episode: policies outermost, then seeds, then episodes.
    pub episodes: Vec<EpisodeRow>,
    /// Each episode's step records, in `episodes`' order.
    pub steps: Vec<Vec<StepRec>>,
    /// One row per policy.
    pub summary: Vec<SummaryRow>,
    /// Every policy against the best baseline of each measure, and against the reference.
    pub comparisons: Vec<ComparisonRow>,
    /// The per-episode best of the step policies, with two or more of them.
    pub hindsight: Option<HindsightBest>,
}

/// An error unless `reference` is one of `names` (or none).
pub(crate) fn check_reference(reference: Option<&str>, names: &[String]) -> Result<()> {
    match reference {
        Some(r) if !names.iter().any(|n| n == r) => Err(Error::input(format!(
            "--reference `{r}`: not one of the evaluated policies ({})",
            names.join(", ")
        ))),
        _ => Ok(()),
    }
}

impl Evaluation {
    /// The evaluation of `episodes` (one row per job) and their `steps`, the policies named
    /// `policies` in their order: the summary, the comparisons and the hindsight best follow.
    pub fn new(
        setup: Setup,
        policies: Vec<String>,
        episodes: Vec<EpisodeRow>,
        steps: Vec<Vec<StepRec>>,
    ) -> Result<Evaluation> {
        check_reference(setup.reference.as_deref(), &policies)?;
        let task = setup.cfg.preset_name();
        let by = Episodes::new(&policies, &episodes);
        let best: Vec<Option<usize>> = MEASURES.iter().map(|m| by.best_baseline(m)).collect();
        let summary = policies
            .iter()
            .enumerate()
            .map(|(p, name)| {
                let mine = &by.of[p];
                let n = mine.len().max(1) as f64;
                let mean = |f: fn(&EpisodeRow) -> f64| mine.iter().map(|r| f(r)).sum::<f64>() / n;
                let reached: Vec<f64> = mine.iter().filter_map(|r| r.steps_to_70.map(|s| s as f64)).collect();
                let intervals = MEASURES.map(|m| {
                    let e = setup.bootstrap.mean(&mine.iter().map(|r| (m.of)(r)).collect::<Vec<_>>());
                    Bounds { lo: e.map(|e| e.lo), hi: e.map(|e| e.hi) }
                });
                let mut diffs = [None; MEASURES.len()];
                for (k, m) in MEASURES.iter().enumerate() {
                    diffs[k] = best[k]
                        .filter(|&b| b != p)
                        .and_then(|b| by.paired(&setup.bootstrap, m, p, b))
                        .map(|x| x.diff);
                }
                SummaryRow {
                    policy: name.clone(),
                    task: task.clone(),
                    episodes: mine.len(),
                    return_mean: mean(|r| r.ret),
                    coverage_auc: mean(|r| r.coverage_auc),
                    q_auc: mean(|r| r.q_auc),
                    steps_to_70: (!reached.is_empty())
                        .then(|| reached.iter().sum::<f64>() / reached.len() as f64),
                    reached: reached.len(),
                    qroi_auc: mean(|r| r.qroi_auc),
                    stalled_share: mine.iter().filter(|r| r.stalled).count() as f64 / n,
                    decision_ms: mean(|r| r.decision_ms),
                    qocc_auc: mean(|r| r.qocc_auc),
                    qempty_auc: mean(|r| r.qempty_auc),
                    intervals,
                    diffs,
                }
            })
            .collect();
        let mut comparisons = Vec::new();
        for (k, m) in MEASURES.iter().enumerate() {
            let Some(b) = best[k] else { continue };
            for p in (0..policies.len()).filter(|&p| p != b) {
                if let Some(x) = by.paired(&setup.bootstrap, m, p, b) {
                    let (pn, bn) = (&policies[p], &policies[b]);
                    comparisons.push(ComparisonRow::new(
                        pn,
                        &task,
                        m.name,
                        bn,
                        Against::BestBaseline,
                        m.higher_is_better,
                        &x,
                    ));
                }
            }
        }
        if let Some(r) = setup.reference.as_deref().and_then(|r| policies.iter().position(|n| n == r)) {
            for m in &MEASURES {
                for p in (0..policies.len()).filter(|&p| p != r) {
                    if let Some(x) = by.paired(&setup.bootstrap, m, p, r) {
                        let (pn, rn) = (&policies[p], &policies[r]);
                        comparisons.push(ComparisonRow::new(
                            pn,
                            &task,
                            m.name,
                            rn,
                            Against::Reference,
                            m.higher_is_better,
                            &x,
                        ));
                    }
                }
            }
        }
        // Each next-best-trajectory policy against its one-step form, when both ran.
        for (p, name) in policies.iter().enumerate() {
            let one_step = PolicyKind::parse(name).ok().and_then(|k| k.one_step());
            let Some(o) = one_step.and_then(|o| policies.iter().position(|n| n == o.name())) else {
                continue;
            };
            for m in &MEASURES {
                if let Some(x) = by.paired(&setup.bootstrap, m, p, o) {
                    comparisons.push(ComparisonRow::new(
                        name,
                        &task,
                        m.name,
                        &policies[o],
                        Against::OneStep,
                        m.higher_is_better,
                        &x,
                    ));
                }
            }
        }
        let baselines: Vec<&str> =
            policies.iter().filter(|n| EvalPolicy::is_baseline(n)).map(String::as_str).collect();
        let hindsight = hindsight_best(&episodes, &baselines);
        Ok(Evaluation { setup, policies, episodes, steps, summary, comparisons, hindsight })
    }

    /// The jobs of the episodes (policy index, seed, episode), in their order.
    pub fn jobs(&self) -> Vec<Job> {
        self.episodes
            .iter()
            .map(|r| Job {
                policy: self.policies.iter().position(|n| n == &r.policy).expect("a listed policy"),
                seed: r.seed,
                episode: r.episode,
            })
            .collect()
    }

    /// The best baseline of `measure` (the step policy with its best mean), if any.
    pub fn best_baseline(&self, measure: &str) -> Option<&str> {
        self.comparisons
            .iter()
            .find(|c| c.measure == measure && c.against == Against::BestBaseline)
            .map(|c| c.reference.as_str())
    }

    /// How far `policy`'s mean of `measure` (one where higher is better) goes from the best
    /// baseline's (0) to the best oracle's (1); None without an oracle above the best baseline.
    pub fn oracle_share(&self, policy: &str, measure: &str) -> Option<f64> {
        let mean = |n: &str| self.summary.iter().find(|r| r.policy == n).map(|r| r.mean(measure));
        let base = mean(self.best_baseline(measure)?)?;
        let top = self
            .summary
            .iter()
            .filter(|r| EvalPolicy::is_oracle(&r.policy))
            .map(|r| r.mean(measure))
            .fold(f64::NEG_INFINITY, f64::max);
        (top > base).then(|| mean(policy).map(|m| (m - base) / (top - base))).flatten()
    }

    /// Write the evaluation's files into `out` (which must not exist, or be empty): see
    /// [`super::files::write`].
    pub fn write(&self, out: &Path) -> Result<PathBuf> {
        let dir = sylva_env::io::OutDir::create(out, false)?;
        super::files::write(self, &dir)?;
        dir.commit()
    }
}

/// The episodes of each policy, and their pairs by (seed, episode).
struct Episodes<'a> {
    of: Vec<Vec<&'a EpisodeRow>>,
    keyed: Vec<BTreeMap<(u64, usize), &'a EpisodeRow>>,
}

impl<'a> Episodes<'a> {
    fn new(policies: &[String], episodes: &'a [EpisodeRow]) -> Episodes<'a> {
        let of: Vec<Vec<&EpisodeRow>> =
            policies.iter().map(|p| episodes.iter().filter(|r| &r.policy == p).collect()).collect();
        let keyed = of.iter().map(|v| v.iter().map(|r| ((r.seed, r.episode), *r)).collect()).collect();
        Episodes { of, keyed }
    }

    /// The baseline whose mean of `m` is best (the first of equals), if any baseline played.
    fn best_baseline(&self, m: &Measure) -> Option<usize> {
        let mut best: Option<(usize, f64)> = None;
        for (p, rows) in self.of.iter().enumerate() {
            let Some(first) = rows.first() else { continue };
            if !EvalPolicy::is_baseline(&first.policy) {
                continue;
            }
            let mean = rows.iter().map(|r| (m.of)(r)).sum::<f64>() / rows.len() as f64;
            let better = |b: f64| if m.higher_is_better { mean > b } else { mean < b };
            if best.is_none_or(|(_, b)| better(b)) {
                best = Some((p, mean));
            }
        }
        best.map(|(p, _)| p)
    }

    /// Policy `p` against policy `q` in measure `m` over the episodes both played.
    fn paired(&self, b: &Bootstrap, m: &Measure, p: usize, q: usize) -> Option<crate::compare::Paired> {
        let (x, y): (Vec<f64>, Vec<f64>) = self.keyed[p]
            .iter()
            .filter_map(|(k, r)| self.keyed[q].get(k).map(|s| ((m.of)(r), (m.of)(s))))
            .unzip();
        b.paired(&x, &y, m.higher_is_better)
    }
}

/// One line of summary.csv: a policy's means over its episodes, the intervals of the measures
/// (`<measure>_lo`, `<measure>_hi`) and its paired differences from the best baseline of each
/// measure (`diff_<measure>`, `diff_<measure>_lo`, `diff_<measure>_hi`; empty for that
/// baseline itself, or without baselines).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SummaryRow {
    /// Policy name (`EvalPolicy::name`).
    pub policy: String,
    /// The evaluated task.
    pub task: String,
    /// Episodes the policy played.
    pub episodes: usize,
    /// Mean return over the episodes.
    pub return_mean: f64,
    /// Mean `coverage_auc` over the episodes.
    pub coverage_auc: f64,
    /// Mean `q_auc` over the episodes.
    pub q_auc: f64,
    /// Mean steps to 0.7 discovered (`MEASURED_RATIO`) over the episodes that reached it.
    pub steps_to_70: Option<f64>,
    /// Episodes that reached 0.7 discovered (those `steps_to_70` averages).
    pub reached: usize,
    /// Mean `qroi_auc` over the episodes.
    pub qroi_auc: f64,
    /// Share of the episodes that stalled.
    pub stalled_share: f64,
    /// Mean over the episodes of their `decision_ms`, wall-clock milliseconds per step.
    pub decision_ms: f64,
    /// Mean `qocc_auc` over the episodes.
    pub qocc_auc: f64,
    /// Mean `qempty_auc` over the episodes.
    pub qempty_auc: f64,
    /// The interval of each measure's mean, in `MEASURES` order.
    pub intervals: [Bounds; MEASURES.len()],
    /// The paired difference from each measure's best baseline, in `MEASURES` order.
    pub diffs: [Option<Estimate>; MEASURES.len()],
}

impl SummaryRow {
    /// The mean of measure `m` (a `MEASURES` name).
    pub fn mean(&self, m: &str) -> f64 {
        match m {
            "return_mean" => self.return_mean,
            "coverage_auc" => self.coverage_auc,
            "q_auc" => self.q_auc,
            "qroi_auc" => self.qroi_auc,
            "stalled_share" => self.stalled_share,
            "qocc_auc" => self.qocc_auc,
            "qempty_auc" => self.qempty_auc,
            _ => f64::NAN,
        }
    }
}

impl Serialize for SummaryRow {
    fn serialize<S: Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        let mut st = s.serialize_struct("SummaryRow", 12 + 5 * MEASURES.len())?;
        st.serialize_field("policy", &self.policy)?;
        st.serialize_field("task", &self.task)?;
        st.serialize_field("episodes", &self.episodes)?;
        st.serialize_field("return_mean", &round_to(self.return_mean, 6))?;
        st.serialize_field("coverage_auc", &round_to(self.coverage_auc, 6))?;
        st.serialize_field("q_auc", &round_to(self.q_auc, 6))?;
        st.serialize_field("steps_to_70", &self.steps_to_70.map(|v| round_to(v, 2)))?;
        st.serialize_field("qroi_auc", &round_to(self.qroi_auc, 6))?;
        st.serialize_field("stalled_share", &round_to(self.stalled_share, 4))?;
        st.serialize_field("decision_ms", &round_to(self.decision_ms, 4))?;
        st.serialize_field("qocc_auc", &round_to(self.qocc_auc, 6))?;
        st.serialize_field("qempty_auc", &round_to(self.qempty_auc, 6))?;
        for (m, b) in MEASURES.iter().zip(&self.intervals) {
            st.serialize_field(m.columns[0], &b.lo.map(|v| round_to(v, 6)))?;
            st.serialize_field(m.columns[1], &b.hi.map(|v| round_to(v, 6)))?;
        }
        for (m, d) in MEASURES.iter().zip(&self.diffs) {
            st.serialize_field(m.columns[2], &d.map(|d| round_to(d.mean, 6)))?;
            st.serialize_field(m.columns[3], &d.map(|d| round_to(d.lo, 6)))?;
            st.serialize_field(m.columns[4], &d.map(|d| round_to(d.hi, 6)))?;
        }
        st.end()
    }
}

/// The mean over episodes of each measure's best value among some policies in that episode:
/// what choosing the best of them for every episode in hindsight would score (a reference for
/// how far above the best single policy a measure can be).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HindsightBest {
    /// Episodes that every one of the policies played: the means run over these.
    pub episodes: usize,
    /// Mean over those episodes of the best `qroi_auc` among the policies.
    pub qroi_auc: f64,
    /// Mean over those episodes of the best `q_auc` among the policies.
    pub q_auc: f64,
    /// Mean over those episodes of the best `coverage_auc` among the policies.
    pub coverage_auc: f64,
}

/// The per-episode best of `policies` in `episodes` (`HindsightBest`); `None` with fewer than two
/// policies or no episode that all of them played.
pub fn hindsight_best(episodes: &[EpisodeRow], policies: &[&str]) -> Option<HindsightBest> {
    if policies.len() < 2 {
        return None;
    }
    let mut by: BTreeMap<(u64, usize), Vec<&EpisodeRow>> = Default::default();
    for r in episodes.iter().filter(|r| policies.contains(&r.policy.as_str())) {
        by.entry((r.seed, r.episode)).or_default().push(r);
    }
    let full: Vec<&Vec<&EpisodeRow>> = by.values().filter(|v| v.len() == policies.len()).collect();
    if full.is_empty() {
        return None;
    }
    let n = full.len() as f64;
    let best = |f: fn(&EpisodeRow) -> f64| {
        full.iter().map(|v| v.iter().map(|r| f(r)).fold(f64::NEG_INFINITY, f64::max)).sum::<f64>() / n
    };
    Some(HindsightBest {
        episodes: full.len(),
        qroi_auc: best(|r| r.qroi_auc),
        q_auc: best(|r| r.q_auc),
        coverage_auc: best(|r| r.coverage_auc),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(policy: &str, seed: u64, qroi_auc: f64, q_auc: f64, coverage_auc: f64) -> EpisodeRow {
        EpisodeRow {
            policy: policy.into(),
            seed,
            steps: 1,
            qroi_auc,
            q_auc,
            coverage_auc,
            ..Default::default()
        }
    }

    #[test]
    fn hindsight_best_takes_each_episodes_best_per_measure() {
        let rows = [
            row("a", 1, 0.30, 0.50, 0.60),
            row("b", 1, 0.20, 0.55, 0.70),
            row("a", 2, 0.10, 0.40, 0.50),
            row("b", 2, 0.40, 0.45, 0.40),
            row("c", 2, 0.90, 0.90, 0.90), // not asked for
            row("a", 3, 0.50, 0.50, 0.50), // b did not play seed 3
        ];
        let b = hindsight_best(&rows, &["a", "b"]).unwrap();
        assert_eq!(b.episodes, 2);
        assert!((b.qroi_auc - (0.30 + 0.40) / 2.0).abs() < 1e-12);
        assert!((b.q_auc - (0.55 + 0.45) / 2.0).abs() < 1e-12);
        assert!((b.coverage_auc - (0.70 + 0.50) / 2.0).abs() < 1e-12);
        assert_eq!(hindsight_best(&rows, &["a"]), None);
    }

    #[test]
    fn oracles_are_no_baseline_and_set_the_far_end_of_the_share() {
        // qroi_auc means: random 0.4, closest-frontier 0.3, muzero 0.5, oracle-1 0.6 (above
        // every baseline, yet never the best baseline), oracle-nbv 0.55.
        let names: Vec<String> =
            ["muzero:p", "closest-frontier", "random", "oracle-1", "oracle-nbv"].map(String::from).to_vec();
        let qroi = [0.5, 0.3, 0.4, 0.6, 0.55];
        let cov = [0.6, 0.7, 0.5, 0.65, 0.8];
        let episodes: Vec<EpisodeRow> = (0..5)
            .flat_map(|p| (1..=4).map(move |s| (p, s)))
            .map(|(p, s)| row(&names[p], s, qroi[p], 0.5, cov[p]))
            .collect();
        let ev = Evaluation::new(setup(None), names, episodes, vec![vec![]; 20]).unwrap();
        assert_eq!(ev.best_baseline("qroi_auc"), Some("random"));
        assert_eq!(ev.best_baseline("coverage_auc"), Some("closest-frontier"));
        let share = |p: &str, m: &str| ev.oracle_share(p, m).unwrap();
        // (0.5 − 0.4) / (0.6 − 0.4) and (0.6 − 0.7) / (0.8 − 0.7).
        assert!((share("muzero:p", "qroi_auc") - 0.5).abs() < 1e-9);
        assert!((share("random", "qroi_auc")).abs() < 1e-9);
        assert!((share("muzero:p", "coverage_auc") + 1.0).abs() < 1e-9);
        // q_auc: every policy 0.5, no oracle above the best baseline.
        assert_eq!(ev.oracle_share("muzero:p", "q_auc"), None);
        let h = ev.hindsight.unwrap();
        assert!((h.qroi_auc - 0.4).abs() < 1e-12, "the hindsight best is of the baselines only");
        let md = super::super::report::markdown(&ev);
        assert!(
            md.contains("## Share of the way to the oracles") && md.contains("| muzero:p | 0.50 |"),
            "{md}"
        );
    }

    fn setup(reference: Option<&str>) -> Setup {
        Setup {
            cfg: sylva_env::rl::load("quality-2d").unwrap().0,
            label: "quality-2d".into(),
            seeds: vec![1, 2, 3, 4],
            episodes_per_seed: 1,
            stall: StallRule::default(),
            reference: reference.map(str::to_string),
            bootstrap: Bootstrap::default(),
        }
    }

    #[test]
    fn the_summary_compares_each_policy_with_the_best_baseline_of_each_measure() {
        // Two baselines and a learned policy over four episodes; `random` has the better
        // qroi_auc, `closest-frontier` the better coverage_auc.
        let names: Vec<String> = ["muzero:p", "closest-frontier", "random"].map(String::from).to_vec();
        let qroi = [[0.5, 0.6, 0.7, 0.8], [0.3, 0.3, 0.3, 0.3], [0.4, 0.41, 0.39, 0.4]];
        let cov = [[0.6, 0.6, 0.6, 0.6], [0.7, 0.7, 0.7, 0.7], [0.5, 0.5, 0.5, 0.5]];
        let mut episodes = Vec::new();
        for p in 0..3 {
            for s in 0..4 {
                episodes.push(EpisodeRow {
                    stalled: p == 2 && s == 0,
                    ..row(&names[p], s as u64 + 1, qroi[p][s], 0.5, cov[p][s])
                });
            }
        }
        let ev = Evaluation::new(setup(None), names.clone(), episodes.clone(), vec![vec![]; 12]).unwrap();
        assert_eq!(ev.best_baseline("qroi_auc"), Some("random"));
        assert_eq!(ev.best_baseline("coverage_auc"), Some("closest-frontier"));
        // Ties (all q_auc are 0.5): the first baseline; smaller is better for stalled_share.
        assert_eq!(ev.best_baseline("q_auc"), Some("closest-frontier"));
        assert_eq!(ev.best_baseline("stalled_share"), Some("closest-frontier"));
        let s = &ev.summary[0];
        // qroi_auc: muzero − random per episode = 0.1, 0.19, 0.31, 0.4: mean 0.25, all > 0.
        let d = s.diffs[3].unwrap();
        assert!((d.mean - 0.25).abs() < 1e-12 && d.lo >= 0.1 - 1e-12 && d.hi <= 0.4 + 1e-12, "{d:?}");
        // coverage_auc: −0.1 in every episode: a point interval, worse.
        let d = s.diffs[1].unwrap();
        assert!((d.mean + 0.1).abs() < 1e-9 && (d.hi - d.lo).abs() < 1e-9, "{d:?}");
        let cmp = |p: &str, m: &str| ev.comparisons.iter().find(|c| c.policy == p && c.measure == m).unwrap();
        assert_eq!(cmp("muzero:p", "qroi_auc").verdict, "better");
        assert_eq!(cmp("muzero:p", "qroi_auc").p_improve, 1.0);
        assert_eq!(cmp("muzero:p", "coverage_auc").verdict, "worse");
        assert_eq!(cmp("muzero:p", "q_auc").verdict, "tied");
        assert_eq!(cmp("random", "stalled_share").verdict, "tied", "one stall in four");
        // The best baseline has no difference from itself.
        assert_eq!(ev.summary[2].diffs[3], None);
        assert!(ev.summary[2].diffs[1].is_some());
        // Its mean's interval: qroi of `closest-frontier` is constant.
        assert_eq!(ev.summary[1].intervals[3], Bounds { lo: Some(0.3), hi: Some(0.3) });
        // The same episodes give the same numbers; a reference adds its rows.
        let again = Evaluation::new(setup(None), names.clone(), episodes.clone(), vec![vec![]; 12]).unwrap();
        assert_eq!(again.summary, ev.summary);
        let r = Evaluation::new(
            setup(Some("closest-frontier")),
            names.clone(),
            episodes.clone(),
            vec![vec![]; 12],
        )
        .unwrap();
        let against: Vec<&ComparisonRow> =
            r.comparisons.iter().filter(|c| c.against == Against::Reference).collect();
        assert_eq!(against.len(), 2 * MEASURES.len());
        assert!(against.iter().all(|c| c.reference == "closest-frontier" && c.policy != "closest-frontier"));
        let e = Evaluation::new(setup(Some("nbv-foo")), names, episodes, vec![vec![]; 12]).unwrap_err();
        assert!(e.to_string().contains("--reference `nbv-foo`: not one of"), "{e}");
    }
}
