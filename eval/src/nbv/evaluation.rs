//! NBV-XP's results in memory: every run's goals, the summary per policy and world type with
//! the intervals of its measures and its differences from the best baseline (SPEC §11), and
//! the comparisons; the files are written from it.

use super::{EvalNbvConfig, Job};
use crate::compare::{Against, Bootstrap, Bounds, ComparisonRow, Estimate, Paired};
use crate::curve::{auc_by, value_at_by};
use crate::records::{self, d3, d6, round_to};
use serde::Serialize;
use serde::ser::SerializeStruct;
use std::collections::BTreeMap;
use std::io::Write;
use sylva_env::error::Result;
use sylva_env::explore::StepRow;
use sylva_env::goal::PolicyKind;
use sylva_env::io::{OutDir, write_atomic};

/// NBV-XP's results.
#[derive(Clone, Debug)]
pub struct NbvEvaluation {
    /// The experiment.
    pub cfg: EvalNbvConfig,
    /// The file or preset it came from.
    pub label: String,
    /// The policies, in order.
    pub kinds: Vec<PolicyKind>,
    /// The runs of the grid.
    pub jobs: Vec<Job>,
    /// Each run's rows, one per goal (step 0: the start), in `jobs`' order.
    pub runs: Vec<Vec<StepRow>>,
    /// One row per world type and policy.
    pub summary: Vec<NbvSummaryRow>,
    /// Every policy against the best baseline of each measure in each world type.
    pub comparisons: Vec<ComparisonRow>,
}

/// What pairs the runs of two policies: (spatial distribution, noise level, run).
type RunKey = (u64, usize, usize);

/// The two values a paired measure takes from a pair of runs.
type PairOf<'a> = &'a dyn Fn(&[StepRow], &[StepRow]) -> (f64, f64);

/// A measure of an NBV-XP run, as the summary averages and compares it.
struct Measure {
    name: &'static str,
    columns: [&'static str; 5],
    of: fn(&[StepRow], f64) -> f64,
}

/// The compared measures: `q_auc`, the final Q, and `q_auc` of Q's two parts.
const MEASURES: [Measure; 4] = [
    Measure {
        name: "q_auc",
        columns: ["q_auc_lo", "q_auc_hi", "diff_q_auc", "diff_q_auc_lo", "diff_q_auc_hi"],
        of: q_auc,
    },
    Measure {
        name: "final_q",
        columns: ["final_q_lo", "final_q_hi", "diff_final_q", "diff_final_q_lo", "diff_final_q_hi"],
        of: |r, _| r.last().map_or(0.0, |s| s.q),
    },
    Measure {
        name: "q_auc_occ",
        columns: ["q_auc_occ_lo", "q_auc_occ_hi", "diff_q_auc_occ", "diff_q_auc_occ_lo", "diff_q_auc_occ_hi"],
        of: |r, stop| auc(r, stop, |s| s.q_occ),
    },
    Measure {
        name: "q_auc_empty",
        columns: [
            "q_auc_empty_lo",
            "q_auc_empty_hi",
            "diff_q_auc_empty",
            "diff_q_auc_empty_lo",
            "diff_q_auc_empty_hi",
        ],
        of: |r, stop| auc(r, stop, |s| s.q_empty),
    },
];

/// `q_auc` (SPEC §9): the area under Q against the discovered ratio on [0, stop], divided by
/// `stop` (trapezoids on the resampled curve).
pub fn q_auc(rows: &[StepRow], stop: f64) -> f64 {
    auc(rows, stop, |r| r.q)
}

/// `q_auc_common`: the `q_auc` of two runs over the discovered range both reached, [0, d*]
/// with d* = min(stop, the largest discovered ratio of each) — the like-for-like comparison of
/// a pair where one run stops short of `stop` and `q_auc` would carry its final Q.
pub fn q_auc_common(a: &[StepRow], b: &[StepRow], stop: f64) -> (f64, f64) {
    let reach = |r: &[StepRow]| r.iter().map(|s| s.discovered).fold(0.0, f64::max);
    let d = stop.min(reach(a)).min(reach(b));
    let d = if d > 0.0 { d } else { stop };
    (q_auc(a, d), q_auc(b, d))
}

/// The comparisons' measure of `q_auc_common`.
pub(crate) const Q_AUC_COMMON: &str = "q_auc_common";

/// `q_auc` of any per-step value.
fn auc(rows: &[StepRow], stop: f64, q: fn(&StepRow) -> f64) -> f64 {
    auc_by(rows, stop, |r| r.discovered, q)
}

/// Q of a run at discovered ratio x: linear between its steps, flat before the first and
/// after the last (a run that stops early keeps its final Q).
pub(crate) fn q_at(rows: &[StepRow], x: f64) -> f64 {
    value_at_by(rows, x, |r| r.discovered, |r| r.q)
}

impl NbvEvaluation {
    /// The evaluation of `runs`, the rows of every job of `jobs`.
    pub fn new(
        cfg: EvalNbvConfig,
        label: String,
        kinds: Vec<PolicyKind>,
        jobs: Vec<Job>,
        runs: Vec<Vec<StepRow>>,
    ) -> NbvEvaluation {
        let stop = cfg.explore.stop_discovered;
        let boot = Bootstrap::default();
        let (mut summary, mut comparisons) = (Vec::new(), Vec::new());
        for (a, world) in cfg.worlds.iter().enumerate() {
            // Each policy's runs here in the jobs' order, and keyed by (seed, noise, run).
            let ordered: Vec<Vec<(RunKey, &Vec<StepRow>)>> = kinds
                .iter()
                .map(|k| {
                    jobs.iter()
                        .zip(&runs)
                        .filter(|(j, _)| j.asset == a && j.policy == *k)
                        .map(|(j, r)| ((j.seed, j.noise, j.run), r))
                        .collect()
                })
                .collect();
            let keyed: Vec<BTreeMap<RunKey, &Vec<StepRow>>> =
                ordered.iter().map(|v| v.iter().copied().collect()).collect();
            let values = |p: usize, m: &Measure| -> Vec<f64> {
                ordered[p].iter().map(|(_, r)| (m.of)(r, stop)).collect()
            };
            let best: Vec<Option<usize>> = MEASURES
                .iter()
                .map(|m| {
                    let mut best: Option<(usize, f64)> = None;
                    for p in (0..kinds.len()).filter(|&p| kinds[p].is_baseline() && !keyed[p].is_empty()) {
                        let v = values(p, m);
                        let mean = v.iter().sum::<f64>() / v.len() as f64;
                        if best.is_none_or(|(_, b)| mean > b) {
                            best = Some((p, mean));
                        }
                    }
                    best.map(|(p, _)| p)
                })
                .collect();
            // Policy p against q over the runs both made, each pair's two values from `of`.
            let paired_by = |p: usize, q: usize, of: PairOf| {
                let (x, y): (Vec<f64>, Vec<f64>) =
                    ordered[p].iter().filter_map(|(key, r)| keyed[q].get(key).map(|s| of(r, s))).unzip();
                boot.paired(&x, &y, true)
            };
            let paired = |m: &Measure, p: usize, q: usize| -> Option<Paired> {
                paired_by(p, q, &|r, s| ((m.of)(r, stop), (m.of)(s, stop)))
            };
            let paired_common = |p: usize, q: usize| paired_by(p, q, &|r, s| q_auc_common(r, s, stop));
            for (p, k) in kinds.iter().enumerate() {
                let mine: Vec<&Vec<StepRow>> = ordered[p].iter().map(|(_, r)| *r).collect();
                let n = mine.len().max(1) as f64;
                let reached: Vec<f64> = mine
                    .iter()
                    .filter_map(|r| r.iter().find(|s| s.discovered >= stop).map(|s| s.step as f64))
                    .collect();
                let decisions: Vec<f64> =
                    mine.iter().flat_map(|r| r.iter().skip(1).map(|s| s.decision_ms)).collect();
                let mean = |f: &dyn Fn(&[StepRow]) -> f64| mine.iter().map(|r| f(r)).sum::<f64>() / n;
                let intervals = std::array::from_fn(|i| {
                    let e = boot.mean(&values(p, &MEASURES[i]));
                    Bounds { lo: e.map(|e| e.lo), hi: e.map(|e| e.hi) }
                });
                let diffs = std::array::from_fn(|i| {
                    best[i].filter(|&b| b != p).and_then(|b| paired(&MEASURES[i], p, b)).map(|x| x.diff)
                });
                summary.push(NbvSummaryRow {
                    policy: k.name().to_string(),
                    world: world.clone(),
                    runs: mine.len(),
                    q_auc: mean(&|r| q_auc(r, stop)),
                    q_auc_minmax: mean(&|r| auc(r, stop, |s| s.q_minmax)),
                    q_auc_occ: mean(&|r| (MEASURES[2].of)(r, stop)),
                    q_auc_empty: mean(&|r| (MEASURES[3].of)(r, stop)),
                    occ_share: mean(&|r| {
                        r.last().map_or(0.0, |s| s.n_occ as f64 / (s.n_occ + s.n_empty).max(1) as f64)
                    }),
                    final_q: mean(&|r| r.last().unwrap().q),
                    goals_to_70: (!reached.is_empty())
                        .then(|| reached.iter().sum::<f64>() / reached.len() as f64),
                    reached: reached.len(),
                    decision_ms: decisions.iter().sum::<f64>() / decisions.len().max(1) as f64 + 0.0,
                    intervals,
                    diffs,
                });
            }
            for (i, m) in MEASURES.iter().enumerate() {
                let Some(b) = best[i] else { continue };
                for p in (0..kinds.len()).filter(|&p| p != b) {
                    if let Some(x) = paired(m, p, b) {
                        let (pn, bn) = (kinds[p].name(), kinds[b].name());
                        comparisons.push(ComparisonRow::new(
                            pn,
                            world,
                            m.name,
                            bn,
                            Against::BestBaseline,
                            true,
                            &x,
                        ));
                        if i == 0
                            && let Some(c) = paired_common(p, b)
                        {
                            comparisons.push(ComparisonRow::new(
                                pn,
                                world,
                                Q_AUC_COMMON,
                                bn,
                                Against::BestBaseline,
                                true,
                                &c,
                            ));
                        }
                    }
                }
            }
            // Each next-best-trajectory policy against its one-step form, when both ran.
            for (p, k) in kinds.iter().enumerate() {
                let Some(o) = k.one_step().and_then(|o| kinds.iter().position(|&q| q == o)) else { continue };
                let (pn, on) = (k.name(), kinds[o].name());
                let rows = MEASURES.iter().map(|m| (m.name, paired(m, p, o)));
                for (m, x) in rows.chain([(Q_AUC_COMMON, paired_common(p, o))]) {
                    if let Some(x) = x {
                        comparisons.push(ComparisonRow::new(pn, world, m, on, Against::OneStep, true, &x));
                    }
                }
            }
        }
        NbvEvaluation { cfg, label, kinds, jobs, runs, summary, comparisons }
    }

    /// Write the files into `dir`.
    pub fn write_into(&self, dir: &OutDir) -> Result<()> {
        let steps: Vec<NbvStepRow> = self
            .jobs
            .iter()
            .zip(&self.runs)
            .flat_map(|(j, rows)| rows.iter().map(move |r| NbvStepRow::new(&self.cfg, j, r)))
            .collect();
        records::write(&dir.path("steps.csv"), &steps)?;
        records::write(&dir.path("summary.csv"), &self.summary)?;
        records::write(&dir.path("comparisons.csv"), &self.comparisons)?;
        for (a, name) in self.cfg.worlds.iter().enumerate() {
            super::report::curves(self, &dir.path(&format!("curves_{name}.png")), name, a)?;
        }
        let report = super::report::markdown(self);
        write_atomic(&dir.path("report.md"), |w| w.write_all(report.as_bytes()))
    }
}

/// One line of NBV-XP's `steps.csv`: a goal of one run.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct NbvStepRow {
    /// Policy name.
    pub policy: String,
    /// World type (the asset).
    pub world: String,
    /// Spatial distribution.
    pub seed: u64,
    /// Localization-noise level.
    pub noise: usize,
    /// Run.
    pub run: usize,
    /// Goals so far (0: the start).
    pub step: usize,
    /// Discovered ratio.
    #[serde(serialize_with = "d6")]
    pub discovered: f64,
    /// Q (eq 6.5).
    #[serde(serialize_with = "d6")]
    pub q: f64,
    /// Q_AHD.
    #[serde(serialize_with = "d6")]
    pub q_ahd: f64,
    /// Q_all.
    #[serde(serialize_with = "d6")]
    pub q_all: f64,
    /// Distance travelled, metres.
    #[serde(serialize_with = "d3")]
    pub path_m: f64,
    /// The goal decision's wall-clock milliseconds.
    #[serde(serialize_with = "d3")]
    pub decision_ms: f64,
    /// Q with the thesis's min–max normalization.
    #[serde(serialize_with = "d6")]
    pub q_minmax: f64,
    /// Mean COV over the observed U_occ cuboids.
    #[serde(serialize_with = "d6")]
    pub q_occ: f64,
    /// Observed U_occ cuboids.
    pub n_occ: usize,
    /// Mean 1 − L1/N over the observed U_empty cuboids.
    #[serde(serialize_with = "d6")]
    pub q_empty: f64,
    /// Observed U_empty cuboids.
    pub n_empty: usize,
}

impl NbvStepRow {
    fn new(cfg: &EvalNbvConfig, j: &Job, r: &StepRow) -> NbvStepRow {
        NbvStepRow {
            policy: j.policy.name().to_string(),
            world: cfg.worlds[j.asset].clone(),
            seed: j.seed,
            noise: j.noise,
            run: j.run,
            step: r.step,
            discovered: r.discovered,
            q: r.q,
            q_ahd: r.q_ahd,
            q_all: r.q_all,
            path_m: r.path_m,
            decision_ms: r.decision_ms,
            q_minmax: r.q_minmax,
            q_occ: r.q_occ,
            n_occ: r.n_occ,
            q_empty: r.q_empty,
            n_empty: r.n_empty,
        }
    }
}

/// One line of NBV-XP's summary.csv: a policy in a world type, its means over the runs, the
/// intervals of `q_auc` and `final_q` and its differences from the best baseline there.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct NbvSummaryRow {
    /// Policy name (`nbv-nobs`, `closest-frontier`, ...).
    pub policy: String,
    /// World type: the asset (`rect`, `cross`, `helicoid`, `tree`), over all its seeds.
    pub world: String,
    /// Runs of the policy in this world type: seeds × noise levels × runs.
    pub runs: usize,
    /// Mean `q_auc` over the runs: the area under Q against the discovered ratio on [0, `stop_discovered`],
    /// divided by `stop_discovered` (Fig 6.2).
    pub q_auc: f64,
    /// Mean Q (eq 6.5) after the runs' last goal.
    pub final_q: f64,
    /// Mean goals to 70 % discovered over the runs that got there (`None`: no run did).
    pub goals_to_70: Option<f64>,
    /// How many runs got there.
    pub reached: usize,
    /// Mean wall-clock milliseconds of one goal decision, over every goal of the runs (step 0 excluded).
    pub decision_ms: f64,
    /// `q_auc` of the thesis's min–max normalized Q (report only).
    pub q_auc_minmax: f64,
    /// `q_auc` of Q's U_occ part, mean COV over the observed U_occ cuboids.
    pub q_auc_occ: f64,
    /// `q_auc` of Q's U_empty part, mean 1 − L1/N over the observed U_empty cuboids.
    pub q_auc_empty: f64,
    /// Mean share of U_occ among the observed cuboids at the end of a run.
    pub occ_share: f64,
    /// The intervals of the means of `q_auc`, `final_q`, `q_auc_occ`, `q_auc_empty`.
    pub intervals: [Bounds; MEASURES.len()],
    /// Their paired differences from the best baseline.
    pub diffs: [Option<Estimate>; MEASURES.len()],
}

impl Serialize for NbvSummaryRow {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        let mut st = s.serialize_struct("NbvSummaryRow", 9 + 5 * MEASURES.len())?;
        st.serialize_field("policy", &self.policy)?;
        st.serialize_field("world", &self.world)?;
        st.serialize_field("runs", &self.runs)?;
        st.serialize_field("q_auc", &round_to(self.q_auc, 6))?;
        st.serialize_field("final_q", &round_to(self.final_q, 6))?;
        st.serialize_field("goals_to_70", &self.goals_to_70.map(|v| round_to(v, 2)))?;
        st.serialize_field("decision_ms", &round_to(self.decision_ms, 3))?;
        st.serialize_field("q_auc_occ", &round_to(self.q_auc_occ, 6))?;
        st.serialize_field("q_auc_empty", &round_to(self.q_auc_empty, 6))?;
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

#[cfg(test)]
mod tests {
    use super::*;

    fn run(points: &[(f64, f64)]) -> Vec<StepRow> {
        let row = |(step, &(discovered, q)): (usize, &(f64, f64))| StepRow {
            step,
            discovered,
            q,
            q_ahd: q,
            q_all: q,
            q_minmax: q,
            q_occ: 0.0,
            n_occ: 0,
            q_empty: 0.0,
            n_empty: 0,
            path_m: 0.0,
            decision_ms: 0.0,
            goal_x: 0.0,
            goal_y: 0.0,
            candidates: 0,
        };
        points.iter().enumerate().map(row).collect()
    }

    #[test]
    fn q_auc_common_integrates_both_runs_to_the_ratio_both_reached() {
        // `a` stops at 0.28 discovered; `b` holds Q = 0.5 to 0.7. (0.28 puts 0.1 on the grid.)
        let a = run(&[(0.1, 0.4), (0.28, 0.58)]);
        let b = run(&[(0.1, 0.5), (0.5, 0.5), (0.7, 0.5)]);
        // Over [0, 0.28]: a is 0.4 to 0.1, then linear to 0.58: (0.04 + 0.18 · 0.49) / 0.28.
        let want = (0.04 + 0.18 * 0.49) / 0.28;
        let (x, y) = q_auc_common(&a, &b, 0.7);
        assert!((x - want).abs() < 1e-12 && (y - 0.5).abs() < 1e-12, "{x} {y}");
        assert_eq!(q_auc_common(&b, &a, 0.7), (y, x));
        // q_auc instead carries a's 0.58 from 0.28 to 0.7.
        let carried = (0.04 + 0.18 * 0.49 + 0.42 * 0.58) / 0.7;
        assert!((q_auc(&a, 0.7) - carried).abs() < 1e-12);
        // Both past the stop: the plain q_auc.
        assert_eq!(q_auc_common(&b, &b, 0.6), (q_auc(&b, 0.6), q_auc(&b, 0.6)));
    }
}
