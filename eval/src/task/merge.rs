//! `sylva eval merge`: the policies of several earlier evaluations of one task, read back from
//! their `episodes.csv` and `steps.csv`, as one [`Evaluation`] (as if run together).

use super::evaluation::{Evaluation, Setup};
use super::files;
use super::measures::{EpisodeRow, StallRule};
use super::play::StepRec;
use crate::compare::Bootstrap;
use std::collections::HashMap;
use std::path::PathBuf;
use sylva_env::error::{Error, Result};
use sylva_env::rl::TaskConfig;

/// One evaluation of the policies of the folders `dirs` (e.g. a new policy beside baselines
/// evaluated before). Each folder must be an evaluation of `cfg`'s task, no policy may appear
/// in two, and every policy must have the same (seed, episode) set, so that all are measured on
/// the same episodes. `reference`: as `--reference`.
pub fn merge(
    cfg: TaskConfig,
    label: String,
    dirs: &[PathBuf],
    reference: Option<String>,
) -> Result<Evaluation> {
    let task = cfg.preset_name();
    let (mut names, mut episodes, mut steps) =
        (Vec::<String>::new(), Vec::<EpisodeRow>::new(), Vec::<Vec<StepRec>>::new());
    for d in dirs {
        if !d.join("episodes.csv").is_file() {
            return Err(Error::input(format!(
                "merge {}: no episodes.csv (give folders `sylva eval task` wrote)",
                d.display()
            )));
        }
        let (rows, step_rows) = files::read(d)?;
        let at = |k: usize| format!("{}: line {}", d.join("episodes.csv").display(), k + 2);
        let mut mine: Vec<String> = Vec::new();
        let mut index = HashMap::new();
        let first = episodes.len();
        for (k, row) in rows.into_iter().enumerate() {
            if row.task != task {
                return Err(Error::input(format!(
                    "{}: task `{}`, not `{task}` (merge evaluations of one task)",
                    at(k),
                    row.task
                )));
            }
            if !mine.contains(&row.policy) {
                if names.contains(&row.policy) {
                    return Err(Error::input(format!(
                        "{}: policy `{}` is in an earlier folder too",
                        at(k),
                        row.policy
                    )));
                }
                mine.push(row.policy.clone());
            }
            if index.insert((row.policy.clone(), row.seed, row.episode), episodes.len()).is_some() {
                return Err(Error::input(format!("{}: this (policy, seed, episode) is listed twice", at(k))));
            }
            episodes.push(row);
            steps.push(Vec::new());
        }
        for (k, s) in step_rows.iter().enumerate() {
            let j = *index.get(&(s.policy.clone(), s.seed, s.episode)).ok_or_else(|| {
                Error::input(format!(
                    "{}: line {}: an episode episodes.csv does not list",
                    d.join("steps.csv").display(),
                    k + 2
                ))
            })?;
            steps[j].push(s.rec());
        }
        if let Some(j) = (first..episodes.len()).find(|&j| steps[j].is_empty()) {
            let r = &episodes[j];
            return Err(Error::input(format!(
                "{}: no steps of {} seed {} episode {}",
                d.join("steps.csv").display(),
                r.policy,
                r.seed,
                r.episode
            )));
        }
        names.extend(mine);
    }
    if names.is_empty() {
        return Err(Error::input("merge: the folders hold no episodes"));
    }
    let set = |p: &str| {
        let mut v: Vec<(u64, usize)> =
            episodes.iter().filter(|r| r.policy == p).map(|r| (r.seed, r.episode)).collect();
        v.sort_unstable();
        v
    };
    let first = set(&names[0]);
    if let Some(p) = names.iter().skip(1).find(|p| set(p) != first) {
        return Err(Error::input(format!(
            "merge: `{}` and `{p}` were not evaluated on the same (seed, episode) set",
            names[0]
        )));
    }
    let mut seeds: Vec<u64> = Vec::new();
    for &(s, _) in &first {
        if !seeds.contains(&s) {
            seeds.push(s);
        }
    }
    let setup = Setup {
        episodes_per_seed: first.len() / seeds.len(),
        cfg,
        label,
        seeds,
        stall: StallRule::default(),
        reference,
        bootstrap: Bootstrap::default(),
    };
    Evaluation::new(setup, names, episodes, steps)
}
