//! `sylva eval nbv | task | merge`, and the spellings without a subcommand (`sylva eval [NBV-XP
//! flags]`, `sylva eval --task …`, `sylva eval --task T --merge …`) turned into them.

use super::*;
use sylva_eval::task::{Spelling, TaskEval, TaskEvalOptions};

pub(super) fn eval(cmd: EvalCmd) -> Result<()> {
    match cmd.what {
        Some(EvalSub::Nbv(a)) => nbv(&a),
        Some(EvalSub::Task(a)) => task(&a),
        Some(EvalSub::Merge(a)) => merge(&a),
        None => legacy(cmd.legacy),
    }
}

fn nbv(a: &NbvArgs) -> Result<()> {
    let (cfg, label) = nbv_config(a)?;
    let pb = bar(1, "eval");
    let dest = sylva_eval::nbv::run(&cfg, &label, &a.out, |k, n| {
        pb.set_length(n as u64);
        pb.set_position(k as u64);
    })?;
    pb.finish_and_clear();
    println!("{}", dest.join("report.md").display());
    Ok(())
}

fn task(a: &TaskArgs) -> Result<()> {
    let defaults = TaskEvalOptions::default();
    let o = TaskEvalOptions {
        task: a.task.clone(),
        policies: a.policies.clone().unwrap_or(defaults.policies),
        seeds: match &a.seeds {
            Some(v) => sylva_eval::task::parse_seeds(v, Spelling::Cli)?,
            None => defaults.seeds,
        },
        episodes_per_seed: a.episodes_per_seed,
        max_steps: a.max_steps,
        sims: a.sims,
        recovery_policy: a.recovery_policy.clone(),
        recovery_window: a.recovery_window,
        record: a.record.unwrap_or(0),
        record_states: match &a.record_states {
            Some(v) => sylva_eval::task::parse_steps(v)?,
            None => Vec::new(),
        },
        reference: a.reference.clone(),
        extra: Vec::new(),
    };
    let ev = TaskEval::from_options(&o, Spelling::Cli)?;
    let pb = bar(1, "eval");
    ev.run(&a.out, |k, n| {
        pb.set_length(n as u64);
        pb.set_position(k as u64);
    })?;
    pb.finish_and_clear();
    println!("{}", a.out.join("report.md").display());
    Ok(())
}

fn merge(a: &MergeArgs) -> Result<()> {
    let task = match &a.task {
        Some(t) => t.clone(),
        None => folder_task(&a.dirs[0])?,
    };
    let (cfg, label) = sylva_env::rl::load(&task)?;
    let ev = sylva_eval::task::merge(cfg, label, &a.dirs, a.reference.clone())?;
    let dest = ev.write(&a.out)?;
    println!("{}", dest.join("report.md").display());
    Ok(())
}

/// The task an evaluation folder's first episode names.
fn folder_task(dir: &std::path::Path) -> Result<String> {
    let rows: Vec<sylva_eval::task::EpisodeRow> = sylva_eval::records::read(&dir.join("episodes.csv"))?;
    rows.first()
        .map(|r| r.task.clone())
        .ok_or_else(|| Error::input(format!("{}: no episodes", dir.join("episodes.csv").display())))
}

/// `sylva eval` without a subcommand: its flags as before.
fn legacy(a: LegacyEvalArgs) -> Result<()> {
    let Some(out) = a.out.clone() else {
        return Err(Error::input(
            "sylva eval: give a subcommand (nbv, task, merge; `sylva eval --help`), or --out with the NBV-XP flags",
        ));
    };
    let nbv_flags = [
        ("--config", a.config.is_some()),
        ("--worlds", a.worlds.is_some()),
        ("--sparsity", a.sparsity.is_some()),
        ("--noise", a.noise.is_some()),
        ("--runs", a.runs.is_some()),
        ("--mode", a.mode.is_some()),
        ("--dims", a.dims.is_some()),
        ("--max-goals", a.max_goals.is_some()),
    ];
    match (a.task, a.merge) {
        (Some(task), Some(dirs)) => {
            refuse_flags(&nbv_flags, "--task")?;
            refuse_flags(
                &[
                    ("--seeds", a.seeds.is_some()),
                    ("--policies", a.policies.is_some()),
                    ("--max-steps", a.max_steps.is_some()),
                    ("--sims", a.sims.is_some()),
                    ("--recovery-policy", a.recovery_policy.is_some()),
                    ("--recovery-window", a.recovery_window.is_some()),
                    ("--record", a.record.is_some()),
                    ("--record-states", a.record_states.is_some()),
                ],
                "--merge (the merged folders' episodes are used as they are)",
            )?;
            let dirs =
                dirs.split(',').filter(|d| !d.trim().is_empty()).map(|d| PathBuf::from(d.trim())).collect();
            merge(&MergeArgs { task: Some(task), dirs, out, reference: a.reference })
        }
        (Some(task), None) => {
            refuse_flags(
                &nbv_flags,
                "--task (allowed there: --seeds, --policies, --episodes-per-seed, --max-steps, --sims, --recovery-policy, --recovery-window, --record, --record-states, --reference, --merge; the task file holds the rest)",
            )?;
            self::task(&TaskArgs {
                task,
                out,
                seeds: a.seeds,
                policies: a.policies,
                episodes_per_seed: a.episodes_per_seed.unwrap_or(1),
                sims: a.sims,
                max_steps: a.max_steps,
                recovery_policy: a.recovery_policy,
                recovery_window: a.recovery_window,
                record: a.record,
                record_states: a.record_states,
                reference: a.reference,
            })
        }
        (None, merge) => {
            let task_only = [
                ("--merge", merge.is_some()),
                ("--record", a.record.is_some()),
                ("--record-states", a.record_states.is_some()),
                ("--episodes-per-seed", a.episodes_per_seed.is_some()),
                ("--sims", a.sims.is_some()),
                ("--max-steps", a.max_steps.is_some()),
                ("--recovery-policy", a.recovery_policy.is_some()),
                ("--recovery-window", a.recovery_window.is_some()),
                ("--reference", a.reference.is_some()),
            ];
            if let Some((flag, _)) = task_only.iter().find(|(_, set)| *set) {
                return Err(Error::input(format!("{flag} needs --task (it applies to RL-env evaluations)")));
            }
            nbv(&NbvArgs {
                config: a.config,
                out,
                worlds: a.worlds,
                sparsity: a.sparsity,
                seeds: a.seeds,
                noise: a.noise,
                runs: a.runs,
                policies: a.policies,
                mode: a.mode,
                dims: a.dims,
                max_goals: a.max_goals,
            })
        }
    }
}

fn nbv_config(a: &NbvArgs) -> Result<(sylva_eval::nbv::EvalNbvConfig, String)> {
    use config::Validate;
    let (mut cfg, label) = sylva_eval::nbv::EvalNbvConfig::load(a.config.as_deref())?;
    let list = |v: &str| -> Vec<String> {
        v.split(',').map(|s| s.trim().to_string()).filter(|s| !s.is_empty()).collect()
    };
    let nums = |flag: &str, v: &str| -> Result<Vec<u64>> {
        list(v)
            .iter()
            .map(|s| {
                s.parse::<u64>()
                    .map_err(|_| Error::input(format!("--{flag} `{v}`: expected comma-separated integers")))
            })
            .collect()
    };
    if let Some(v) = &a.worlds {
        cfg.worlds = list(v);
    }
    if let Some(v) = &a.sparsity {
        cfg.sparsity = v.clone();
    }
    if let Some(v) = &a.seeds {
        cfg.seeds = nums("seeds", v)?;
    }
    if let Some(v) = &a.noise {
        cfg.noise = nums("noise", v)?.into_iter().map(|z| z as usize).collect();
    }
    if let Some(v) = a.runs {
        cfg.runs = v;
    }
    if let Some(v) = &a.policies {
        cfg.policies = list(v);
    }
    if let Some(v) = &a.mode {
        cfg.mode = v.parse().map_err(|_| Error::input(format!("--mode `{v}`: allowed teleport, husky")))?;
    }
    if let Some(v) = a.dims {
        cfg.dims = v;
    }
    if let Some(v) = a.max_goals {
        cfg.explore.max_goals = v;
    }
    let shown = format!("{label} with command-line overrides");
    cfg.validate(&shown)?;
    Ok((cfg, label))
}
