//! The recovery behaviour of a learned policy (`muzero+recovery:PATH` in `sylva eval --task`,
//! `[recovery]` in a training config), as a navigation stack's recovery behaviours: when the
//! robot's own discovered ratio has grown by less than `min_gain` over the last `window` steps,
//! the planner drives it towards a step policy's goals until the ratio has grown by `min_gain`.

use super::{StepAgent, StepPolicyKind};
use crate::error::{Error, Result, check_range};
use serde::{Deserialize, Serialize};

/// When a recovery starts and who drives it: `policy`'s goals (the closest frontier) until the
/// discovered ratio has grown by `min_gain`, then the network decides again; a recovery that
/// has found nothing after another `window` steps turns to `escalate`'s goals (a random
/// frontier: the closest one can be a frontier that no view resolves). It reads only the
/// robot's map, like the policy itself.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Recovery {
    /// Steps without `min_gain` of new ground before a recovery starts (and before it escalates).
    pub window: usize,
    /// Growth of the discovered ratio that counts as progress.
    pub min_gain: f64,
    /// The step policy that drives a recovery.
    pub policy: StepPolicyKind,
    /// The step policy that takes over a recovery that found nothing in `window` steps.
    pub escalate: StepPolicyKind,
}

impl Recovery {
    /// The longest `window` a user may set (the shortest is 1).
    pub const MAX_WINDOW: usize = 1000;
}

impl Default for Recovery {
    fn default() -> Self {
        let kind = |name| StepPolicyKind::parse(name).expect("a step policy");
        Recovery {
            window: 20,
            min_gain: 0.005,
            policy: kind("closest-frontier"),
            escalate: kind("random-frontier"),
        }
    }
}

/// `[recovery]` of a training config: a `Recovery` by its policies' names.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecoveryConfig {
    /// Steps without `min_gain` of new ground before a recovery starts (1–1000).
    pub window: usize,
    /// New ground (share of the ground plane) that counts as progress (0–1).
    pub min_gain: f64,
    /// The step policy that drives a recovery.
    pub policy: String,
    /// The step policy that takes over a recovery that found nothing in `window` steps.
    pub escalate: String,
}

impl Default for RecoveryConfig {
    fn default() -> Self {
        let r = Recovery::default();
        RecoveryConfig {
            window: r.window,
            min_gain: r.min_gain,
            policy: r.policy.name().into(),
            escalate: r.escalate.name().into(),
        }
    }
}

impl RecoveryConfig {
    /// The rule, checked (`file` and `key` name it in errors).
    pub fn rule(&self, file: &str, key: &str) -> Result<Recovery> {
        check_range(file, &format!("{key}.window"), self.window, 1, Recovery::MAX_WINDOW)?;
        if !(0.0..=1.0).contains(&self.min_gain) {
            return Err(Error::input(format!(
                "{file}: `{key}.min_gain` = {}: allowed 0 to 1",
                self.min_gain
            )));
        }
        let kind = |k: &str, v: &str| {
            StepPolicyKind::parse(v).map_err(|e| Error::input(format!("{file}: `{key}.{k}`: {e}")))
        };
        Ok(Recovery {
            window: self.window,
            min_gain: self.min_gain,
            policy: kind("policy", &self.policy)?,
            escalate: kind("escalate", &self.escalate)?,
        })
    }
}

/// A `Recovery` in one episode: its two fallback policies, and the discovered ratio and step
/// where the current recovery began (`None`: the network decides).
pub struct Recovering<const D: usize> {
    rule: Recovery,
    fallback: StepAgent<D>,
    escalate: StepAgent<D>,
    since: Option<(f64, usize)>,
}

impl<const D: usize> Recovering<D> {
    /// A fresh episode's recovery, the fallbacks' random choices seeded by `seed`.
    pub fn new(rule: Recovery, seed: u64) -> Self {
        Recovering {
            rule,
            fallback: StepAgent::new(rule.policy, seed),
            escalate: StepAgent::new(rule.escalate, crate::seeds::escalation(seed)),
            since: None,
        }
    }

    /// The fallback that picks the action of step `t + 1` (`None`: the network), given the
    /// episode's discovered ratio after each step 0..=t (`discovered(k)`). Called once per step,
    /// in order.
    pub fn active(&mut self, t: usize, discovered: impl Fn(usize) -> f64) -> Option<&mut StepAgent<D>> {
        let now = discovered(t);
        let w = self.rule.window;
        match self.since {
            Some((d0, _)) if now - d0 >= self.rule.min_gain => self.since = None,
            Some(_) => {}
            None => {
                if t >= w && now - discovered(t - w) < self.rule.min_gain {
                    self.fallback.forget();
                    self.escalate.forget();
                    self.since = Some((now, t));
                }
            }
        }
        match self.since {
            None => None,
            Some((_, t0)) if t - t0 < w => Some(&mut self.fallback),
            Some(_) => Some(&mut self.escalate),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovery_starts_after_a_flat_window_escalates_and_ends_once_new_ground_is_seen() {
        let (fallback, escalate) =
            (StepPolicyKind::Random, StepPolicyKind::parse("closest-frontier").unwrap());
        let rule = Recovery { window: 3, min_gain: 0.005, policy: fallback, escalate };
        let mut r = Recovering::<2>::new(rule, 1);
        // (discovered ratio after each step, who picks the next action: None the network)
        let (n, f, e) = (None, Some(fallback), Some(escalate));
        let script = [
            (0.10, n), // step 0
            (0.12, n),
            (0.121, n),
            (0.122, n),  // 0.022 over the last 3 steps
            (0.123, f),  // 0.003 over the last 3: recovery from 0.123
            (0.126, f),  // +0.003 since then
            (0.130, n),  // +0.007: the network again
            (0.131, n),  // the window holds the recovery's gain (0.008)
            (0.132, n),  // 0.006
            (0.1335, f), // 0.0035 over the last 3: recovery again, from step 9
            (0.134, f),  // step 10
            (0.135, f),  // step 11: +0.0015 since step 9
            (0.136, e),  // step 12: 3 steps of recovery without the gain: escalated
            (0.137, e),  //
            (0.1386, n), // +0.0051 since step 9: the network
        ];
        let mut seen = Vec::new();
        for (k, &(d, want)) in script.iter().enumerate() {
            seen.push(d);
            assert_eq!(r.active(k, |i| seen[i]).map(|p| p.kind()), want, "after step {k} ({d})");
        }
    }

    #[test]
    fn a_config_names_its_bad_key() {
        let bad = RecoveryConfig { window: 0, ..Default::default() };
        let e = bad.rule("t.toml", "recovery").unwrap_err().to_string();
        assert!(e.contains("t.toml") && e.contains("recovery.window"), "{e}");
        let bad = RecoveryConfig { policy: "nope".into(), ..Default::default() };
        let e = bad.rule("t.toml", "recovery").unwrap_err().to_string();
        assert!(e.contains("recovery.policy") && e.contains("closest-frontier"), "{e}");
        assert_eq!(RecoveryConfig::default().rule("t.toml", "recovery").unwrap(), Recovery::default());
    }
}
