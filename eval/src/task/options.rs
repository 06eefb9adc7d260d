//! The options of a task evaluation as a caller gives them (`sylva eval task`'s flags, the
//! arguments of Python's `sylva.evaluate` and `sylva.ray`), checked into a [`TaskEval`]: the
//! one place that states each limit and its message.

use super::TaskEval;
use super::agents::{EvalPolicy, parse_policies};
use sylva_env::config::Validate;
use sylva_env::error::{Error, Result, check_range};
use sylva_env::rl::{Recovery, StepPolicyKind};

/// Seeds in one evaluation at most.
pub const MAX_SEEDS: usize = 100_000;
/// Episodes per seed at most.
pub const MAX_EPISODES_PER_SEED: usize = 10_000;
/// Simulations per search at most (`--sims`).
pub const MAX_SIMS: usize = 10_000;
/// Recorded states per episode at most (`--record-states`: each a map folder of the size of
/// `simulate`'s).
pub const MAX_RECORD_STATES: usize = 16;

/// `--record-states`: comma-separated step numbers (blank items skipped).
pub fn parse_steps(text: &str) -> Result<Vec<usize>> {
    text.split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| {
            s.parse::<usize>().map_err(|_| {
                Error::input(format!("--record-states `{text}`: expected comma-separated step numbers"))
            })
        })
        .collect()
}

/// Episodes of each policy recorded at most (`--record`).
pub const MAX_RECORD: usize = 1000;

/// Who gives the options, for the messages: the CLI names flags (`--episodes-per-seed`),
/// Python its arguments (`episodes_per_seed`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Spelling {
    /// `sylva eval task`.
    Cli,
    /// `sylva.evaluate` and `sylva.ray`.
    Python,
}

impl Spelling {
    /// The option `name` (snake case) as this caller spells it.
    pub fn key(self, name: &str) -> String {
        match self {
            Spelling::Cli => format!("--{}", name.replace('_', "-")),
            Spelling::Python => name.to_string(),
        }
    }

    /// The caller, as messages name it.
    fn source(self) -> &'static str {
        match self {
            Spelling::Cli => "sylva eval",
            Spelling::Python => "sylva.evaluate",
        }
    }
}

/// A task evaluation's options, unchecked; [`TaskEval::from_options`] checks them.
#[derive(Clone, Debug, PartialEq)]
pub struct TaskEvalOptions {
    /// The task: a preset name or a task file.
    pub task: String,
    /// The policies: a comma-separated list (`all`, step policy names, `muzero:PATH`,
    /// `muzero+recovery:PATH`).
    pub policies: String,
    /// Episode seeds.
    pub seeds: Vec<u64>,
    /// Episodes per seed.
    pub episodes_per_seed: usize,
    /// Overrides the task's `max_steps`.
    pub max_steps: Option<usize>,
    /// Simulations per search of the `muzero:` policies (`None`: each policy's own).
    pub sims: Option<usize>,
    /// The step policy of `muzero+recovery:` policies' recoveries (default closest-frontier).
    pub recovery_policy: Option<String>,
    /// Steps without new ground before a recovery starts (default 20).
    pub recovery_window: Option<usize>,
    /// Episodes of each policy to record.
    pub record: usize,
    /// Steps of each recorded episode whose state to record (`--record-states`).
    pub record_states: Vec<usize>,
    /// A policy every other is compared with, beside the best baseline.
    pub reference: Option<String>,
    /// Policies beside `policies` (a caller's agents, [`EvalPolicy::custom`]); `policies` may
    /// then be empty.
    pub extra: Vec<EvalPolicy>,
}

impl Default for TaskEvalOptions {
    fn default() -> Self {
        TaskEvalOptions {
            task: String::new(),
            policies: "all".into(),
            seeds: vec![1, 2, 3],
            episodes_per_seed: 1,
            max_steps: None,
            sims: None,
            recovery_policy: None,
            recovery_window: None,
            record: 0,
            record_states: Vec::new(),
            reference: None,
            extra: Vec::new(),
        }
    }
}

/// `--seeds`: comma-separated integers (blank items skipped), at least one.
pub fn parse_seeds(text: &str, spelling: Spelling) -> Result<Vec<u64>> {
    let key = spelling.key("seeds");
    let seeds = text
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| {
            s.parse::<u64>()
                .map_err(|_| Error::input(format!("{key} `{text}`: expected comma-separated integers")))
        })
        .collect::<Result<Vec<u64>>>()?;
    check_seed_count(seeds.len(), spelling)?;
    Ok(seeds)
}

fn check_seed_count(n: usize, spelling: Spelling) -> Result<()> {
    let key = spelling.key("seeds");
    if n == 0 {
        return Err(Error::input(format!("{key}: empty list")));
    }
    if n > MAX_SEEDS {
        return Err(Error::input(format!("{key}: {n} seeds (allowed 1 ..= {MAX_SEEDS})")));
    }
    Ok(())
}

impl TaskEval {
    /// The evaluation `o` asks for, every option checked (one-line errors that name the option
    /// as `spelling` writes it); policy folders are read now.
    pub fn from_options(o: &TaskEvalOptions, spelling: Spelling) -> Result<TaskEval> {
        let (src, key) = (spelling.source(), |n: &str| spelling.key(n));
        let (mut cfg, label) = sylva_env::rl::load(&o.task)?;
        if let Some(v) = o.max_steps {
            cfg.max_steps = v;
        }
        cfg.validate(&label)?;
        check_seed_count(o.seeds.len(), spelling)?;
        check_range(src, &key("episodes_per_seed"), o.episodes_per_seed, 1, MAX_EPISODES_PER_SEED)?;
        if let Some(s) = o.sims {
            check_range(src, &key("sims"), s, 1, MAX_SIMS)?;
        }
        check_range(src, &key("record"), o.record, 0, MAX_RECORD)?;
        let mut recovery = Recovery::default();
        if let Some(p) = &o.recovery_policy {
            recovery.policy = StepPolicyKind::parse(p)
                .map_err(|e| Error::input(format!("{}: {e}", key("recovery_policy"))))?;
        }
        if let Some(w) = o.recovery_window {
            if !(1..=Recovery::MAX_WINDOW).contains(&w) {
                return Err(Error::input(format!(
                    "{} {w}: allowed 1 to {}",
                    key("recovery_window"),
                    Recovery::MAX_WINDOW
                )));
            }
            recovery.window = w;
        }
        let mut policies = match o.policies.trim() {
            "" if !o.extra.is_empty() => Vec::new(),
            list => parse_policies(list, o.sims, recovery)?,
        };
        policies.extend(o.extra.iter().cloned());
        let mut ev = TaskEval::new(cfg, &label, o.seeds.clone(), policies);
        ev.episodes_per_seed = o.episodes_per_seed;
        ev.record = o.record;
        if !o.record_states.is_empty() && o.record == 0 {
            return Err(Error::input(format!(
                "{}: records the states of recorded episodes; give {} ≥ 1 too",
                key("record_states"),
                key("record")
            )));
        }
        if o.record_states.len() > MAX_RECORD_STATES || o.record_states.iter().any(|&t| t >= ev.cfg.max_steps)
        {
            return Err(Error::input(format!(
                "{} {:?}: allowed up to {MAX_RECORD_STATES} steps, each below the task's max_steps {}",
                key("record_states"),
                o.record_states,
                ev.cfg.max_steps
            )));
        }
        ev.record_states = o.record_states.clone();
        ev.reference = o.reference.clone();
        super::evaluation::check_reference(
            ev.reference.as_deref(),
            &ev.policies.iter().map(|p| p.name()).collect::<Vec<_>>(),
        )
        .map_err(|e| Error::input(e.to_string().replacen("--reference", &key("reference"), 1)))?;
        Ok(ev)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_limit_is_stated_once_for_every_caller() {
        let o = |f: fn(&mut TaskEvalOptions)| {
            let mut o = TaskEvalOptions {
                task: "coverage-2d".into(),
                policies: "random".into(),
                ..Default::default()
            };
            f(&mut o);
            o
        };
        let err = |o: &TaskEvalOptions, s| {
            TaskEval::from_options(o, s).err().map(|e| e.to_string()).unwrap_or_default()
        };
        let e = o(|o| o.episodes_per_seed = 0);
        assert_eq!(
            err(&e, Spelling::Cli),
            "sylva eval: `--episodes-per-seed` = 0 is out of range (allowed 1 ..= 10000)"
        );
        assert_eq!(
            err(&e, Spelling::Python),
            "sylva.evaluate: `episodes_per_seed` = 0 is out of range (allowed 1 ..= 10000)"
        );
        assert!(err(&o(|o| o.sims = Some(0)), Spelling::Python).contains("`sims` = 0 is out of range"));
        assert!(err(&o(|o| o.record = 1001), Spelling::Cli).contains("`--record` = 1001 is out of range"));
        assert_eq!(
            err(&o(|o| o.recovery_window = Some(0)), Spelling::Cli),
            "--recovery-window 0: allowed 1 to 1000"
        );
        assert_eq!(err(&o(|o| o.seeds.clear()), Spelling::Python), "seeds: empty list");
        assert!(
            err(&o(|o| o.reference = Some("nbv-rmin".into())), Spelling::Cli)
                .starts_with("--reference `nbv-rmin`: not one of")
        );
        assert!(err(&o(|o| o.max_steps = Some(0)), Spelling::Cli).contains("max_steps"));
        let ok = TaskEval::from_options(&o(|o| o.reference = Some("random".into())), Spelling::Cli).unwrap();
        assert_eq!((ok.seeds.clone(), ok.reference.as_deref()), (vec![1, 2, 3], Some("random")));
        assert_eq!(parse_seeds(" 5, 6,7,", Spelling::Cli).unwrap(), [5, 6, 7]);
        assert_eq!(
            parse_seeds("1..3", Spelling::Cli).unwrap_err().to_string(),
            "--seeds `1..3`: expected comma-separated integers"
        );
        assert_eq!(parse_seeds(" , ", Spelling::Cli).unwrap_err().to_string(), "--seeds: empty list");
    }
}
