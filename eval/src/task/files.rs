//! A task evaluation's folder: `episodes.csv`, `steps.csv`, `summary.csv`, `comparisons.csv`,
//! `curves.png` and `report.md`, written from an [`Evaluation`]; the first two read back by
//! `merge`.

use super::evaluation::Evaluation;
use super::measures::EpisodeRow;
use super::play::StepRec;
use crate::records::{self, any_flag, d4, d6};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::Path;
use sylva_env::error::Result;
use sylva_env::io::{OutDir, write_atomic};

/// One line of `steps.csv`: a step of one policy's episode.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StepRow {
    /// Policy name.
    pub policy: String,
    /// The `--seeds` seed.
    pub seed: u64,
    /// The episode of that seed.
    pub episode: usize,
    /// Steps taken (0: after the reset's first scan).
    pub step: usize,
    /// The action taken (0 at step 0).
    pub action: usize,
    /// The step's reward.
    #[serde(serialize_with = "d6")]
    pub reward: f64,
    /// Discovered ratio after the step.
    #[serde(serialize_with = "d6")]
    pub discovered: f64,
    /// Q after the step.
    #[serde(serialize_with = "d6")]
    pub q: f64,
    /// Sum of the predicted-quality heatmap after the step.
    #[serde(serialize_with = "d4")]
    pub heatmap_total: f64,
    /// The step's move was refused as a collision.
    #[serde(deserialize_with = "any_flag")]
    pub collision: bool,
    /// qroi after the step.
    #[serde(serialize_with = "d6")]
    pub qroi: f64,
    /// qroi's U_occ part after the step (NaN in a folder written without it).
    #[serde(serialize_with = "d6", default = "crate::records::nan")]
    pub qocc: f64,
    /// qroi's U_empty part after the step (NaN in a folder written without it).
    #[serde(serialize_with = "d6", default = "crate::records::nan")]
    pub qempty: f64,
}

impl StepRow {
    /// Step `r` of policy `policy`'s episode `episode` of seed `seed`.
    pub fn new(policy: &str, seed: u64, episode: usize, r: &StepRec) -> StepRow {
        StepRow {
            policy: policy.to_string(),
            seed,
            episode,
            step: r.step,
            action: r.action,
            reward: r.reward,
            discovered: r.discovered,
            q: r.q,
            heatmap_total: r.heatmap_total,
            collision: r.collision,
            qroi: r.qroi,
            qocc: r.qocc,
            qempty: r.qempty,
        }
    }

    /// The step record it holds.
    pub fn rec(&self) -> StepRec {
        StepRec {
            step: self.step,
            action: self.action,
            reward: self.reward,
            discovered: self.discovered,
            q: self.q,
            qroi: self.qroi,
            qocc: self.qocc,
            qempty: self.qempty,
            heatmap_total: self.heatmap_total,
            collision: self.collision,
        }
    }
}

/// Write every file of `ev` into `dir`.
pub fn write(ev: &Evaluation, dir: &OutDir) -> Result<()> {
    records::write(&dir.path("episodes.csv"), &ev.episodes)?;
    let steps: Vec<StepRow> = ev
        .episodes
        .iter()
        .zip(&ev.steps)
        .flat_map(|(e, recs)| recs.iter().map(|r| StepRow::new(&e.policy, e.seed, e.episode, r)))
        .collect();
    records::write(&dir.path("steps.csv"), &steps)?;
    records::write(&dir.path("summary.csv"), &ev.summary)?;
    records::write(&dir.path("comparisons.csv"), &ev.comparisons)?;
    super::report::curves(ev, &dir.path("curves.png"))?;
    let report = super::report::markdown(ev);
    write_atomic(&dir.path("report.md"), |w| w.write_all(report.as_bytes()))
}

/// The episodes and steps of the evaluation folder `dir`.
pub fn read(dir: &Path) -> Result<(Vec<EpisodeRow>, Vec<StepRow>)> {
    Ok((records::read(&dir.join("episodes.csv"))?, records::read(&dir.join("steps.csv"))?))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_columns_of_each_file() {
        assert_eq!(
            records::columns::<StepRow>().join(","),
            "policy,seed,episode,step,action,reward,discovered,q,heatmap_total,collision,qroi,qocc,qempty"
        );
        let summary = records::columns::<super::super::SummaryRow>().join(",");
        assert!(
            summary.starts_with("policy,task,episodes,return_mean,coverage_auc,q_auc,steps_to_70,qroi_auc,stalled_share,decision_ms,qocc_auc,qempty_auc,return_mean_lo,return_mean_hi,coverage_auc_lo,"),
            "{summary}"
        );
        assert!(
            summary.ends_with(",diff_stalled_share,diff_stalled_share_lo,diff_stalled_share_hi,diff_qocc_auc,diff_qocc_auc_lo,diff_qocc_auc_hi,diff_qempty_auc,diff_qempty_auc_lo,diff_qempty_auc_hi"),
            "{summary}"
        );
        assert_eq!(
            records::columns::<crate::compare::ComparisonRow>().join(","),
            "policy,group,measure,reference,against,pairs,diff,diff_lo,diff_hi,p_improve,p_improve_lo,p_improve_hi,verdict"
        );
    }
}
