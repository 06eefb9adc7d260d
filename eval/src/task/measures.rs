//! What an episode of a task evaluation measures (SPEC §10): its row of `episodes.csv` from
//! its step records, the stall rule, and the measures the summary averages and compares.

use super::play::{StepRec, Trace};
use crate::curve::auc_by;
use crate::records::{any_flag, d4, d6, flag01};
use serde::{Deserialize, Serialize};

/// The discovered ratio `q_auc` integrates up to and `steps_to_70` counts the steps to (SPEC
/// §10, Fig 6.2): the thesis's 70 %, also in the tasks that play on past it (the `-long` ones,
/// `stop_discovered` 1), so that the columns mean one thing in every task.
pub const MEASURED_RATIO: f64 = 0.7;

/// One episode's outcome: a line of `episodes.csv` (the fields in its column order).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRow {
    /// Policy name (`EvalPolicy::name`).
    pub policy: String,
    /// The evaluated task (`TaskConfig::preset_name`).
    pub task: String,
    /// The `--seeds` seed the episode belongs to.
    pub seed: u64,
    /// Episode index within its seed; the env seed is `seeds::eval_episode(seed, episode)`.
    pub episode: usize,
    /// The episode's world: `<asset>-<placement seed, 16 hex digits>`.
    pub world: String,
    /// Steps taken before the episode ended (at most `max_steps`).
    pub steps: usize,
    /// The episode's return, the sum of its rewards (the `return` column).
    #[serde(rename = "return", serialize_with = "d6")]
    pub ret: f64,
    /// `coverage_auc` (SPEC §10): the discovered ratio summed over steps 1..=max_steps, / max_steps.
    #[serde(serialize_with = "d6")]
    pub coverage_auc: f64,
    /// `q_auc` (SPEC §10): the area under Q against the discovered ratio on [0, 0.7]
    /// (`MEASURED_RATIO`), divided by 0.7, whatever the task's `stop_discovered`.
    #[serde(serialize_with = "d6")]
    pub q_auc: f64,
    /// First step at which the discovered ratio reached 0.7 (`MEASURED_RATIO`; the column
    /// `steps_to_70`), whatever the task's `stop_discovered`; `None`: none did.
    pub steps_to_70: Option<usize>,
    /// Discovered ratio at the episode's end.
    #[serde(serialize_with = "d6")]
    pub final_discovered: f64,
    /// Q at the episode's end.
    #[serde(serialize_with = "d6")]
    pub final_q: f64,
    /// Steps whose move was refused as a collision.
    pub collisions: usize,
    /// The episode reached `stop_discovered` (false: it was truncated at `max_steps`).
    #[serde(deserialize_with = "any_flag")]
    pub terminated: bool,
    /// `qroi_auc` (SPEC §10): qroi summed over steps 1..=max_steps, / max_steps.
    #[serde(serialize_with = "d6")]
    pub qroi_auc: f64,
    /// qroi at the episode's end (SPEC §10).
    #[serde(serialize_with = "d6")]
    pub final_qroi: f64,
    /// 50 consecutive steps with less than 0.005 of new ground (SPEC §10, `StallRule`); 1/0.
    #[serde(serialize_with = "flag01", deserialize_with = "any_flag")]
    pub stalled: bool,
    /// Wall-clock milliseconds spent choosing actions, per step.
    #[serde(serialize_with = "d4")]
    pub decision_ms: f64,
    /// `qocc_auc`: qroi's U_occ part (`StepRec::qocc`) summed over steps 1..=max_steps, /
    /// max_steps (NaN in a folder written without it).
    #[serde(serialize_with = "d6", default = "crate::records::nan")]
    pub qocc_auc: f64,
    /// `qempty_auc`: qroi's U_empty part summed the same way.
    #[serde(serialize_with = "d6", default = "crate::records::nan")]
    pub qempty_auc: f64,
}

impl EpisodeRow {
    /// The row of `trace`, policy `policy`'s episode `episode` of seed `seed` in a task
    /// (`task`: its name) of `max_steps` steps, stalls judged by `stall`.
    pub fn measure(
        policy: &str,
        task: &str,
        seed: u64,
        episode: usize,
        trace: &Trace,
        max_steps: usize,
        stall: &StallRule,
    ) -> EpisodeRow {
        let recs = &trace.recs;
        let last = recs.last().expect("an episode has its first step");
        EpisodeRow {
            policy: policy.to_string(),
            task: task.to_string(),
            seed,
            episode,
            world: trace.world.clone(),
            steps: last.step,
            ret: recs.iter().map(|r| r.reward).sum(),
            coverage_auc: coverage_auc(recs, max_steps),
            q_auc: auc_by(recs, MEASURED_RATIO, |r| r.discovered, |r| r.q),
            steps_to_70: recs.iter().find(|r| r.discovered >= MEASURED_RATIO).map(|r| r.step),
            final_discovered: last.discovered,
            final_q: last.q,
            qroi_auc: qroi_auc(recs, max_steps),
            final_qroi: last.qroi,
            stalled: stall.stalled(&recs.iter().map(|r| r.discovered).collect::<Vec<_>>()),
            decision_ms: trace.decision_ms,
            qocc_auc: time_auc(recs, max_steps, |r| r.qocc),
            qempty_auc: time_auc(recs, max_steps, |r| r.qempty),
            collisions: recs.iter().filter(|r| r.collision).count(),
            terminated: trace.terminated,
        }
    }
}

/// A measure the summary averages over episodes and compares between policies (SPEC §11).
#[derive(Clone, Copy, Debug)]
pub struct Measure {
    /// Its summary column (`qroi_auc`, …); its interval is `<name>_lo`, `<name>_hi`, its
    /// difference from the best baseline `diff_<name>`, `diff_<name>_lo`, `diff_<name>_hi`.
    pub name: &'static str,
    /// Whether a larger value is better (not for `stalled_share`).
    pub higher_is_better: bool,
    /// The episode's value.
    pub of: fn(&EpisodeRow) -> f64,
    pub(crate) columns: [&'static str; 5],
}

macro_rules! measure {
    ($name:literal, $higher:expr, $of:expr) => {
        Measure {
            name: $name,
            higher_is_better: $higher,
            of: $of,
            columns: [
                concat!($name, "_lo"),
                concat!($name, "_hi"),
                concat!("diff_", $name),
                concat!("diff_", $name, "_lo"),
                concat!("diff_", $name, "_hi"),
            ],
        }
    };
}

/// The measures of a task evaluation, in the summary's order.
pub const MEASURES: [Measure; 7] = [
    measure!("return_mean", true, |r| r.ret),
    measure!("coverage_auc", true, |r| r.coverage_auc),
    measure!("q_auc", true, |r| r.q_auc),
    measure!("qroi_auc", true, |r| r.qroi_auc),
    measure!("stalled_share", false, |r| r.stalled as u8 as f64),
    measure!("qocc_auc", true, |r| r.qocc_auc),
    measure!("qempty_auc", true, |r| r.qempty_auc),
];

/// When an episode counts as `stalled` (SPEC §10): `window` consecutive steps, all inside the
/// episode, starting below `covered` discovered, over which the discovered ratio grows by less
/// than `min_gain`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StallRule {
    /// Steps in a window (SPEC §10: 50).
    pub window: usize,
    /// Growth of the discovered ratio below which a window stalls (SPEC §10: 0.005).
    pub min_gain: f64,
    /// A window that starts at this discovered ratio or above is no stall: the region is
    /// covered, there is little new ground left to gain (SPEC §10: 0.9; the `-long` tasks go
    /// on after it, the others stop at 0.7 before it).
    pub covered: f64,
}

impl Default for StallRule {
    fn default() -> Self {
        StallRule { window: 50, min_gain: 0.005, covered: 0.9 }
    }
}

impl StallRule {
    /// Whether the episode's discovered ratio (one value per step, step 0 first) stalls.
    pub fn stalled(&self, discovered: &[f64]) -> bool {
        discovered
            .windows(self.window + 1)
            .any(|w| w[0] < self.covered && w[self.window] - w[0] < self.min_gain)
    }
}

/// `coverage_auc` (SPEC §10): the discovered ratio summed over the steps 1..=max_steps, an
/// episode that ended early keeping its final value, divided by max_steps.
pub fn coverage_auc(recs: &[StepRec], max_steps: usize) -> f64 {
    time_auc(recs, max_steps, |r| r.discovered)
}

/// `qroi_auc` (SPEC §10): qroi summed over the steps 1..=max_steps the same way.
pub fn qroi_auc(recs: &[StepRec], max_steps: usize) -> f64 {
    time_auc(recs, max_steps, |r| r.qroi)
}

/// A per-step value summed over the steps 1..=max_steps, an episode that ended early keeping
/// its final value, divided by max_steps.
fn time_auc(recs: &[StepRec], max_steps: usize, v: impl Fn(&StepRec) -> f64) -> f64 {
    let last = recs.last().map_or(0.0, &v);
    (1..=max_steps).map(|t| recs.get(t).map_or(last, &v)).sum::<f64>() / max_steps.max(1) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(step: usize, discovered: f64, qroi: f64) -> StepRec {
        StepRec {
            step,
            action: 1,
            reward: 0.0,
            discovered,
            q: 0.5,
            qroi,
            // Two parts of which qroi is the mean weighted 1 : 3 (a quarter of U_occ cuboids).
            qocc: 2.0 * qroi,
            qempty: 2.0 * qroi / 3.0,
            heatmap_total: 0.0,
            collision: false,
        }
    }

    #[test]
    fn qroi_auc_sums_the_steps_and_carries_an_early_end() {
        // Three steps of an episode of budget 5 that ended at step 3: steps 4 and 5 keep
        // step 3's value. (0.1 + 0.2 + 0.4 + 0.4 + 0.4) / 5 = 0.3; step 0 does not count.
        let recs: Vec<StepRec> =
            [0.05, 0.1, 0.2, 0.4].iter().enumerate().map(|(t, &q)| rec(t, 0.0, q)).collect();
        assert!((qroi_auc(&recs, 5) - 0.3).abs() < 1e-12);
        assert!((qroi_auc(&recs, 3) - 0.7 / 3.0).abs() < 1e-12);
        // An episode row's parts, summed the same way.
        let trace = Trace { recs: recs.clone(), ..Default::default() };
        let row = EpisodeRow::measure("p", "t", 1, 0, &trace, 5, &StallRule::default());
        assert!((row.qocc_auc - 0.6).abs() < 1e-12 && (row.qempty_auc - 0.2).abs() < 1e-12, "{row:?}");
        assert!((row.qroi_auc - (row.qocc_auc + 3.0 * row.qempty_auc) / 4.0).abs() < 1e-12);
        let recs: Vec<StepRec> =
            [0.0, 0.1, 0.3, 0.6].iter().enumerate().map(|(t, &d)| rec(t, d, 0.0)).collect();
        assert!((coverage_auc(&recs, 4) - 1.6 / 4.0).abs() < 1e-12);
    }

    #[test]
    fn steps_to_70_and_q_auc_stop_at_70_percent_in_a_task_that_plays_on() {
        // Q = 0.5 up to 70 % discovered (reached at step 2), then 1.0: q_auc over [0, 0.7] is
        // 0.5 and steps_to_70 is 2, whatever comes after (a `-long` task stops at 1.0).
        let mut recs: Vec<StepRec> =
            [0.0, 0.4, 0.7, 0.9, 1.0].iter().enumerate().map(|(t, &d)| rec(t, d, 0.0)).collect();
        for r in recs.iter_mut().skip(3) {
            r.q = 1.0;
        }
        let trace = Trace { recs, ..Default::default() };
        let row = EpisodeRow::measure("p", "t", 1, 0, &trace, 4, &StallRule::default());
        assert_eq!(row.steps_to_70, Some(2));
        assert!((row.q_auc - 0.5).abs() < 1e-12, "{}", row.q_auc);
        // Never at 70 %: no steps_to_70, and the last Q carried flat to 0.7.
        let trace = Trace { recs: trace.recs[..2].to_vec(), ..Default::default() };
        let row = EpisodeRow::measure("p", "t", 1, 0, &trace, 4, &StallRule::default());
        assert_eq!(row.steps_to_70, None);
        assert!((row.q_auc - 0.5).abs() < 1e-12, "{}", row.q_auc);
    }

    #[test]
    fn stalled_needs_a_whole_window_inside_the_episode() {
        let rule = StallRule { window: 3, min_gain: 0.005, covered: 0.9 };
        // 0.01 a step: never stalled.
        let steady: Vec<f64> = (0..10).map(|t| 0.01 * t as f64).collect();
        assert!(!rule.stalled(&steady));
        // Steps 4..7 gain 0.004 in all (< 0.005 over 3 steps): stalled.
        let mut flat = steady.clone();
        for (k, v) in flat.iter_mut().enumerate().skip(5) {
            *v = 0.04 + 0.001 * (k as f64 - 4.0).min(3.0) + if k >= 8 { 0.05 } else { 0.0 };
        }
        assert!(rule.stalled(&flat), "{flat:?}");
        // A flat stretch of only 2 steps at the end is not a whole window.
        let short = [0.0, 0.1, 0.2, 0.3, 0.3, 0.3];
        assert!(!rule.stalled(&short));
        let long = [0.0, 0.1, 0.2, 0.3, 0.3, 0.3, 0.3];
        assert!(rule.stalled(&long));
        // Exactly min_gain over the window is progress.
        assert!(!rule.stalled(&[0.0, 0.0, 0.0, 0.005]));
        // Flat once covered: no stall; flat just below: a stall.
        assert!(!rule.stalled(&[0.5, 0.9, 0.9, 0.9, 0.9]));
        assert!(rule.stalled(&[0.5, 0.89, 0.89, 0.89, 0.89]));
        assert!(!StallRule::default().stalled(&vec![0.0; 50]), "50 values are only 49 steps");
        assert!(StallRule::default().stalled(&vec![0.0; 51]));
    }

    #[test]
    fn the_episode_columns_are_the_files() {
        assert_eq!(
            crate::records::columns::<EpisodeRow>().join(","),
            "policy,task,seed,episode,world,steps,return,coverage_auc,q_auc,steps_to_70,final_discovered,final_q,collisions,terminated,qroi_auc,final_qroi,stalled,decision_ms,qocc_auc,qempty_auc"
        );
        assert_eq!(
            MEASURES[4].columns,
            [
                "stalled_share_lo",
                "stalled_share_hi",
                "diff_stalled_share",
                "diff_stalled_share_lo",
                "diff_stalled_share_hi"
            ]
        );
    }
}
