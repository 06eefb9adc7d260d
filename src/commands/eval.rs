//! `sylva eval`: the flags of an NBV-XP grid or an RL-task evaluation, checked and merged into
//! their configs.

use super::*;

pub(super) fn task_eval(a: &EvalArgs) -> Result<sylva_eval::task::TaskEval> {
    use config::Validate;
    let name = a.task.as_deref().unwrap_or_default();
    let (mut cfg, label) = sylva_env::task::load(name)?;
    refuse_flags(
        &[
            ("--config", a.config.is_some()),
            ("--worlds", a.worlds.is_some()),
            ("--sparsity", a.sparsity.is_some()),
            ("--noise", a.noise.is_some()),
            ("--runs", a.runs.is_some()),
            ("--mode", a.mode.is_some()),
            ("--dims", a.dims.is_some()),
            ("--max-goals", a.max_goals.is_some()),
        ],
        "--task (allowed there: --seeds, --policies, --episodes-per-seed, --max-steps, --sims, --recovery-policy, --recovery-window, --record, --merge; the task file holds the rest)",
    )?;
    if let Some(v) = a.max_steps {
        cfg.max_steps = v;
    }
    cfg.validate(&label)?;
    let seeds: Vec<u64> = match &a.seeds {
        Some(v) => v
            .split(',')
            .map(str::trim)
            .filter(|s| !s.is_empty())
            .map(|s| {
                s.parse::<u64>()
                    .map_err(|_| Error::input(format!("--seeds `{v}`: expected comma-separated integers")))
            })
            .collect::<Result<_>>()?,
        None => vec![1, 2, 3],
    };
    if seeds.is_empty() {
        return Err(Error::input("--seeds: empty list"));
    }
    if seeds.len() > 100_000 {
        return Err(Error::input(format!("--seeds: {} seeds (allowed 1 ..= 100000)", seeds.len())));
    }
    super::in_range("eval", "--episodes-per-seed", a.episodes_per_seed, 1, 10_000)?;
    if let Some(s) = a.sims {
        super::in_range("eval", "--sims", s, 1, 10_000)?;
    }
    let mut recovery = sylva_eval::task::Recovery::default();
    if let Some(p) = &a.recovery_policy {
        recovery.policy = sylva_env::task::StepPolicyKind::parse(p)
            .map_err(|e| Error::input(format!("--recovery-policy: {e}")))?;
    }
    if let Some(w) = a.recovery_window {
        let max = sylva_eval::task::Recovery::MAX_WINDOW;
        if !(1..=max).contains(&w) {
            return Err(Error::input(format!("--recovery-window {w}: allowed 1 to {max}")));
        }
        recovery.window = w;
    }
    let policies =
        sylva_eval::task::parse_policies(a.policies.as_deref().unwrap_or("all"), a.sims, recovery)?;
    Ok(sylva_eval::task::TaskEval {
        cfg,
        label,
        seeds,
        policies,
        episodes_per_seed: a.episodes_per_seed,
        stall: Default::default(),
        record: match a.record {
            Some(n) => super::in_range("eval", "--record", n, 0, 1000)?,
            None => 0,
        },
    })
}

pub(super) fn eval_config(a: &EvalArgs) -> Result<(sylva_eval::nbv::EvalNbvConfig, String)> {
    use config::Validate;
    if a.merge.is_some() {
        return Err(Error::input("--merge needs --task (it merges `sylva eval --task` folders)"));
    }
    if a.record.is_some() {
        return Err(Error::input("--record needs --task (it records RL-env episodes)"));
    }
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
