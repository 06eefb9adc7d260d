//! The policies a task evaluation runs, and the agent each makes for an episode: step policies,
//! exported MuZero policies (alone or with the recovery behaviour) and a caller's own agents.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use sylva_agent::exported::{Player, PolicySpec};
use sylva_env::error::{Error, Result};
use sylva_env::rl::{
    Agent, AnyAgent, ObservationConfig, OracleKind, Recovering, Recovery, StepPolicyKind, Turn, make_oracle,
    make_step_policy,
};

/// A policy `sylva eval task` can run: a step policy (`random`, a goal policy through the
/// planner), an exported MuZero policy (`muzero:PATH`, searched with `sims` simulations or the
/// policy's own setting; `muzero+recovery:PATH` adds the `Recovery` behaviour), or any
/// [`Agent`] of the caller's ([`EvalPolicy::custom`]).
#[derive(Clone, Debug, PartialEq)]
pub enum EvalPolicy {
    /// `random` or a goal policy of `sylva eval nbv`, driven through the planner.
    Step(StepPolicyKind),
    /// An exported policy: `muzero:PATH`, or `muzero+recovery:PATH` with a recovery.
    MuZero {
        /// The policy folder `sylva export` wrote (`policy.json`, `model.bpk`).
        path: PathBuf,
        /// The folder as the policy's name shows it (as the user wrote it; `path` may be
        /// where it was found).
        shown: PathBuf,
        /// Simulations per search (`--sims`); `None`: the policy's own setting.
        sims: Option<usize>,
        /// The recovery behaviour of `muzero+recovery:PATH`; `None` for `muzero:PATH`.
        recovery: Option<Recovery>,
    },
    /// An evaluation-only oracle (`oracle-1`, `oracle-nbv`): it reads the ground truth, so it
    /// is never a baseline and `all` leaves it out.
    Oracle(OracleKind),
    /// A caller's agent (`EvalPolicy::custom`).
    Custom(CustomAgent),
}

/// Makes a caller's agent for each episode, given the episode's agent seed; implemented for
/// every `Fn(u64) -> A` whose `A` is an [`Agent`] in both dimensions.
pub trait MakeAgent: Send + Sync {
    /// The agent of one 2D episode, its random choices seeded by `seed`.
    fn make_2d(&self, seed: u64) -> Result<Box<dyn Agent<2>>>;
    /// The agent of one 3D episode, its random choices seeded by `seed`.
    fn make_3d(&self, seed: u64) -> Result<Box<dyn Agent<3>>>;
}

impl<F, A> MakeAgent for F
where
    F: Fn(u64) -> A + Send + Sync,
    A: Agent<2> + Agent<3> + 'static,
{
    fn make_2d(&self, seed: u64) -> Result<Box<dyn Agent<2>>> {
        Ok(Box::new(self(seed)))
    }
    fn make_3d(&self, seed: u64) -> Result<Box<dyn Agent<3>>> {
        Ok(Box::new(self(seed)))
    }
}

/// A caller's agent in an evaluation: its name (the `policy` column), its maker and the
/// observation it sees (`None`: the evaluated task's).
#[derive(Clone)]
pub struct CustomAgent {
    name: String,
    make: Arc<dyn MakeAgent>,
    observation: Option<ObservationConfig>,
}

impl std::fmt::Debug for CustomAgent {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "CustomAgent({})", self.name)
    }
}

impl PartialEq for CustomAgent {
    fn eq(&self, other: &Self) -> bool {
        self.name == other.name
            && Arc::ptr_eq(&self.make, &other.make)
            && self.observation == other.observation
    }
}

impl EvalPolicy {
    /// A caller's agent named `name` (a CSV field: no comma, quote or line break; not a built-in
    /// policy's name), one made by `make(seed)` for each episode.
    pub fn custom(name: &str, make: impl MakeAgent + 'static) -> Result<EvalPolicy> {
        if name.is_empty() || name.contains([',', '"', '\n', '\r']) {
            return Err(Error::input(format!(
                "agent name `{name}`: allowed a non-empty name without commas, quotes or line breaks"
            )));
        }
        // A built-in's name would make the reports take the agent for that policy.
        if StepPolicyKind::parse(name).is_ok()
            || OracleKind::parse(name).is_some()
            || name.starts_with("muzero:")
            || name.starts_with("muzero+recovery:")
        {
            return Err(Error::input(format!(
                "agent name `{name}`: a built-in policy's name (choose another)"
            )));
        }
        Ok(EvalPolicy::Custom(CustomAgent {
            name: name.to_string(),
            make: Arc::new(make),
            observation: None,
        }))
    }

    /// A caller's agent (as [`EvalPolicy::custom`]) that sees `observation` (e.g. the one it was
    /// trained with) instead of the evaluated task's; the episodes, rewards and measures stay
    /// the task's, as for a `muzero:PATH` policy.
    pub fn custom_seeing(
        name: &str,
        make: impl MakeAgent + 'static,
        observation: ObservationConfig,
    ) -> Result<EvalPolicy> {
        let mut p = EvalPolicy::custom(name, make)?;
        if let EvalPolicy::Custom(c) = &mut p {
            c.observation = Some(observation);
        }
        Ok(p)
    }

    /// The observation the policy sees when it is not the evaluated task's: a `muzero:PATH`
    /// policy's training task's (read from its `policy.json`), a caller's agent's own.
    pub fn own_observation(&self) -> Result<Option<ObservationConfig>> {
        match self {
            EvalPolicy::MuZero { path, .. } => {
                let spec = PolicySpec::read(path)?;
                let label = format!("{} (task_config)", path.join("policy.json").display());
                let own: sylva_env::rl::TaskConfig = sylva_env::config::parse(&spec.task_config, &label)?;
                Ok(Some(own.observation))
            }
            EvalPolicy::Custom(c) => Ok(c.observation.clone()),
            EvalPolicy::Step(_) | EvalPolicy::Oracle(_) => Ok(None),
        }
    }

    /// An exported policy in folder `path`, named by that path (`muzero:PATH`), searched with
    /// `sims` simulations (`None`: its own), with a recovery behaviour or not.
    pub fn muzero(path: &Path, sims: Option<usize>, recovery: Option<Recovery>) -> EvalPolicy {
        EvalPolicy::MuZero { path: path.to_path_buf(), shown: path.to_path_buf(), sims, recovery }
    }

    /// The name in the CSVs' `policy` column: the step policy's name, `muzero:PATH`,
    /// `muzero+recovery:PATH` or the caller's name.
    pub fn name(&self) -> String {
        match self {
            EvalPolicy::Step(k) => k.name().to_string(),
            EvalPolicy::MuZero { shown, recovery: None, .. } => format!("muzero:{}", shown.display()),
            EvalPolicy::MuZero { shown, recovery: Some(_), .. } => {
                format!("muzero+recovery:{}", shown.display())
            }
            EvalPolicy::Oracle(k) => k.name().to_string(),
            EvalPolicy::Custom(c) => c.name.clone(),
        }
    }

    /// Whether it is a baseline: a step policy (the comparisons' best baseline is one).
    pub fn is_baseline(name: &str) -> bool {
        StepPolicyKind::parse(name).is_ok()
    }

    /// Whether it is an oracle (`oracle-1`, `oracle-nbv`): a ceiling, read from the ground truth.
    pub fn is_oracle(name: &str) -> bool {
        OracleKind::parse(name).is_some()
    }

    /// The agent of one episode of a task in `dims` dimensions, its random choices seeded by
    /// `seed`.
    pub fn agent(&self, dims: usize, seed: u64) -> Result<AnyAgent> {
        Ok(if dims == 2 {
            AnyAgent::D2(self.agent_of::<2>(seed)?)
        } else {
            AnyAgent::D3(self.agent_of::<3>(seed)?)
        })
    }

    /// The agent of one `D`-dimensional episode (D = 2 or 3), its random choices seeded by
    /// `seed`.
    pub fn agent_of<const D: usize>(&self, seed: u64) -> Result<Box<dyn Agent<D>>> {
        match self {
            EvalPolicy::Step(k) => Ok(make_step_policy::<D>(*k, seed)),
            EvalPolicy::Oracle(k) => Ok(make_oracle::<D>(*k, seed)),
            EvalPolicy::MuZero { path, sims, recovery, .. } => {
                Ok(Box::new(MuZeroAgent::<D>::load(path, *sims, *recovery, seed)?))
            }
            EvalPolicy::Custom(c) => {
                // A caller's maker is a trait object, so it has one method per dimension; the
                // one of D is picked by its type.
                let made: Box<dyn std::any::Any> = match D {
                    2 => Box::new(c.make.make_2d(seed)?),
                    _ => Box::new(c.make.make_3d(seed)?),
                };
                made.downcast::<Box<dyn Agent<D>>>().map(|b| *b).map_err(|_| {
                    Error::input(format!("agent `{}`: a task has 2 or 3 dimensions, not {D}", c.name))
                })
            }
        }
    }
}

/// An exported MuZero policy as an [`Agent`]: the last `frames` observations stacked as in
/// training, one search per step without noise; with a [`Recovery`], the planner's moves while
/// the robot's own discovered ratio stalls (they enter the policy's history as its own).
pub struct MuZeroAgent<const D: usize> {
    player: Player,
    rule: Option<Recovery>,
    seed: u64,
    recovery: Option<Recovering<D>>,
    /// The discovered ratio after each step of the episode (step 0 first).
    discovered: Vec<f64>,
}

impl<const D: usize> MuZeroAgent<D> {
    /// The policy folder `path` (`sims` overrides its simulations), the recovery's random
    /// choices seeded by `seed`.
    pub fn load(path: &Path, sims: Option<usize>, rule: Option<Recovery>, seed: u64) -> Result<Self> {
        Ok(MuZeroAgent {
            player: Player::load(path, sims)?,
            rule,
            seed,
            recovery: None,
            discovered: Vec::new(),
        })
    }
}

impl<const D: usize> Agent<D> for MuZeroAgent<D> {
    fn reset(&mut self, turn: &Turn<'_, D>) -> Result<()> {
        self.player.reset(turn.obs)?;
        self.recovery = self.rule.map(|rule| Recovering::new(rule, self.seed));
        self.discovered = vec![turn.info.discovered];
        Ok(())
    }

    fn act(&mut self, turn: &Turn<'_, D>) -> Result<usize> {
        if self.discovered.len() == turn.info.step {
            // A step since the last turn: its observation enters the history.
            self.player.observe(turn.obs);
            self.discovered.push(turn.info.discovered);
        }
        let mask = &turn.info.action_mask;
        let t = self.discovered.len() - 1;
        let discovered = &self.discovered;
        match self.recovery.as_mut().and_then(|r| r.active(t, |k| discovered[k])) {
            Some(f) => {
                let a = f.act(turn)?;
                self.player.follow(mask, a);
                Ok(a)
            }
            None => Ok(self.player.act(mask)),
        }
    }

    fn name(&self) -> String {
        "muzero".to_string()
    }
}

/// A comma-separated list of step policy names, `all` (every step policy, in its place) and
/// `muzero:PATH`s; each policy folder is checked now (one-line errors).
pub fn parse_policies(list: &str, sims: Option<usize>, recovery: Recovery) -> Result<Vec<EvalPolicy>> {
    let every: Vec<String> =
        StepPolicyKind::parse_list("all")?.into_iter().map(|k| k.name().to_string()).collect();
    let list: Vec<String> = list
        .split(',')
        .map(str::trim)
        .flat_map(|n| if n == "all" { every.clone() } else { vec![n.to_string()] })
        .collect();
    sylva_env::goal::parse_names(&list.join(","), |name| {
        let (path, recovery) = match (name.strip_prefix("muzero:"), name.strip_prefix("muzero+recovery:")) {
            (Some(p), _) => (p, None),
            (_, Some(p)) => (p, Some(recovery)),
            _ if OracleKind::parse(name).is_some() => {
                return Ok(EvalPolicy::Oracle(OracleKind::parse(name).expect("an oracle")));
            }
            _ => {
                return StepPolicyKind::parse(name).map(EvalPolicy::Step).map_err(|e| {
                    Error::input(format!("{e}, oracle-1, oracle-nbv, muzero:PATH, muzero+recovery:PATH"))
                });
            }
        };
        let path = PathBuf::from(path);
        PolicySpec::read(&path)?;
        Ok(EvalPolicy::muzero(&path, sims, recovery))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn all_expands_in_its_place_in_a_policy_list() {
        let names = |list: &str| -> Vec<String> {
            parse_policies(list, None, Recovery::default()).unwrap().iter().map(EvalPolicy::name).collect()
        };
        let every = names("all");
        assert_eq!(every.len(), 15, "{every:?}");
        assert_eq!(every.last().map(String::as_str), Some("random"));
        let mixed = names("random,all");
        assert_eq!(mixed[0], "random");
        assert_eq!(mixed.len(), 15, "no policy twice: {mixed:?}");
        assert_eq!(names("closest-frontier"), ["closest-frontier"]);
        assert!(every.iter().all(|n| !EvalPolicy::is_oracle(n)), "`all` holds no oracle");
        assert_eq!(names("oracle-nbv,all,oracle-1")[..2], ["oracle-nbv".to_string(), "nbv-nobs".into()]);
        assert!(!EvalPolicy::is_baseline("oracle-1") && EvalPolicy::is_oracle("oracle-1"));
    }

    #[test]
    fn a_custom_agent_is_named_like_no_built_in_and_fits_a_csv_field() {
        let make = |seed: u64| make_step_policy::<2>(StepPolicyKind::Random, seed);
        struct Wrap(Box<dyn Agent<2>>);
        impl Agent<2> for Wrap {
            fn reset(&mut self, t: &Turn<'_, 2>) -> Result<()> {
                self.0.reset(t)
            }
            fn act(&mut self, t: &Turn<'_, 2>) -> Result<usize> {
                self.0.act(t)
            }
        }
        impl Agent<3> for Wrap {
            fn reset(&mut self, _: &Turn<'_, 3>) -> Result<()> {
                Ok(())
            }
            fn act(&mut self, _: &Turn<'_, 3>) -> Result<usize> {
                Ok(0)
            }
        }
        let ok = EvalPolicy::custom("mine", move |s| Wrap(make(s))).unwrap();
        assert_eq!(ok.name(), "mine");
        assert_eq!(ok.agent(3, 1).unwrap().dims(), 3);
        assert_eq!(ok.agent(2, 1).unwrap().dims(), 2);
        assert!(ok.agent_of::<2>(1).is_ok() && ok.agent_of::<3>(1).is_ok());
        let e = ok.agent_of::<4>(1).err().expect("no 4D agent").to_string();
        assert_eq!(e, "agent `mine`: a task has 2 or 3 dimensions, not 4");
        // Its own observation, when it has one, is what the evaluation shows it.
        assert_eq!(ok.own_observation().unwrap(), None);
        let own = ObservationConfig { time_channel: true, ..ObservationConfig::default() };
        let seeing = EvalPolicy::custom_seeing("mine", move |s| Wrap(make(s)), own.clone()).unwrap();
        assert_eq!(seeing.own_observation().unwrap(), Some(own));
        assert_eq!(EvalPolicy::Step(StepPolicyKind::Random).own_observation().unwrap(), None);
        for bad in ["", "a,b", "closest-frontier", "random", "oracle-1", "muzero:x", "muzero+recovery:x"] {
            let e = EvalPolicy::custom(bad, move |s| Wrap(make(s))).unwrap_err().to_string();
            assert!(e.contains("agent name"), "{bad}: {e}");
        }
    }
}
