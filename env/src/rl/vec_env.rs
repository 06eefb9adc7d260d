//! N envs stepped in parallel (rayon), observations in one contiguous f32 buffer
//! (N × C × H × W), with Gymnasium's autoreset modes. Each env owns its randomness (its episode
//! seeds derive from the VecEnv's seed and its index), so results do not depend on the thread
//! count.

use super::{Env, Info, ResetOptions, Transition};
use crate::error::{Error, Result};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// When a finished env starts its next episode (Gymnasium ≥ 1.0 `AutoresetMode`).
#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum AutoReset {
    /// The step that ends an episode returns its last observation; the next `step` resets that
    /// env (its action is ignored) and returns the first observation, reward 0, not done.
    #[default]
    NextStep,
    /// The step that ends an episode resets the env at once: the buffer holds the new episode's
    /// first observation, `final_obs`/`final_info` the ended one's.
    SameStep,
}

/// One env's part of a [`VecStep`]: its reward, end flags and info, and under
/// [`AutoReset::SameStep`] the ended episode's last observation and info.
struct EnvStep {
    reward: f64,
    terminated: bool,
    truncated: bool,
    info: Info,
    final_obs: Option<Vec<f32>>,
    final_info: Option<Info>,
}

impl EnvStep {
    /// A step after which the episode goes on (or the reset that begins one).
    fn going(reward: f64, info: Info) -> Self {
        EnvStep { reward, terminated: false, truncated: false, info, final_obs: None, final_info: None }
    }
}

/// What one vectorised step returns besides the observation buffer.
#[derive(Clone, Debug, Default)]
pub struct VecStep {
    /// Each env's reward.
    pub rewards: Vec<f64>,
    /// Each env's `terminated` flag.
    pub terminated: Vec<bool>,
    /// Each env's `truncated` flag.
    pub truncated: Vec<bool>,
    /// Each env's info.
    pub infos: Vec<Info>,
    /// SAME_STEP only: the ended episodes' last observation (C×H×W each) and info.
    pub final_obs: Vec<Option<Vec<f32>>>,
    /// SAME_STEP only: the ended episodes' last info.
    pub final_info: Vec<Option<Info>>,
}

/// N envs sharing one observation space, stepped in parallel, their observations in one
/// buffer (Gymnasium's vector env).
pub struct VecEnv<E: Env> {
    /// The envs, in index order.
    pub envs: Vec<E>,
    /// When a finished env starts its next episode.
    pub mode: AutoReset,
    /// N × C × H × W.
    pub obs: Vec<f32>,
    seed: u64,
    episodes: Vec<u64>,
    needs_reset: Vec<bool>,
    obs_len: usize,
}

impl<E: Env> VecEnv<E> {
    /// A VecEnv over `envs`, not yet reset; errors when `envs` is empty or their observation
    /// lengths differ.
    pub fn new(envs: Vec<E>, mode: AutoReset) -> Result<Self> {
        let Some(first) = envs.first() else { return Err(Error::input("a VecEnv needs at least one env")) };
        let obs_len = first.observation_space().len();
        if envs.iter().any(|e| e.observation_space().len() != obs_len) {
            return Err(Error::input("the envs of a VecEnv must share their observation space"));
        }
        let n = envs.len();
        Ok(VecEnv {
            obs: vec![0.0; n * obs_len],
            envs,
            mode,
            seed: 0,
            episodes: vec![0; n],
            needs_reset: vec![false; n],
            obs_len,
        })
    }

    /// Number of envs.
    pub fn len(&self) -> usize {
        self.envs.len()
    }

    /// Whether there is no env.
    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }

    /// Observation length of one env (C × H × W).
    pub fn obs_len(&self) -> usize {
        self.obs_len
    }

    /// The observation of env `i`.
    pub fn obs_of(&self, i: usize) -> &[f32] {
        &self.obs[i * self.obs_len..(i + 1) * self.obs_len]
    }

    /// Reset every env: env `i` starts episode 0 of `seeds::vec_env(seed, i, 0)`.
    pub fn reset(&mut self, seed: u64) -> Result<Vec<Info>> {
        self.seed = seed;
        self.episodes.fill(0);
        self.needs_reset.fill(false);
        let n = self.obs_len;
        self.envs
            .par_iter_mut()
            .zip(self.obs.par_chunks_mut(n))
            .enumerate()
            .map(|(i, (e, o))| {
                e.reset_into(Some(crate::seeds::vec_env(seed, i, 0)), &ResetOptions::default(), o)
            })
            .collect()
    }

    /// Where every env is: the VecEnv seed, each env's episode index and whether its next step
    /// is a reset. With each current episode's actions this is all a checkpoint needs: envs are
    /// deterministic given their seeds and actions.
    pub fn state(&self) -> (u64, Vec<u64>, Vec<bool>) {
        (self.seed, self.episodes.clone(), self.needs_reset.clone())
    }

    /// The index of env `i`'s current episode (0 after `reset`).
    pub fn episode(&self, i: usize) -> u64 {
        self.episodes[i]
    }

    /// The seed `reset` was given.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// Rebuild a saved state: env `i` restarts episode `episodes[i]` and replays `actions[i]`
    /// (in parallel). Returns each env's latest info.
    pub fn restore(
        &mut self,
        seed: u64,
        episodes: &[u64],
        needs_reset: &[bool],
        actions: &[Vec<usize>],
    ) -> Result<Vec<Info>> {
        let n = self.envs.len();
        if episodes.len() != n || needs_reset.len() != n || actions.len() != n {
            return Err(Error::input(format!("saved state is for {} envs, not {n}", episodes.len())));
        }
        self.seed = seed;
        self.episodes.copy_from_slice(episodes);
        self.needs_reset.copy_from_slice(needs_reset);
        let len = self.obs_len;
        self.envs
            .par_iter_mut()
            .zip(self.obs.par_chunks_mut(len))
            .enumerate()
            .map(|(i, (e, o))| {
                let mut info = e.reset_into(
                    Some(crate::seeds::vec_env(seed, i, episodes[i])),
                    &ResetOptions::default(),
                    o,
                )?;
                for &a in &actions[i] {
                    info = e.step_into(a, o)?.info;
                }
                Ok(info)
            })
            .collect()
    }

    /// Step every env with its action.
    pub fn step(&mut self, actions: &[usize]) -> Result<VecStep> {
        if actions.len() != self.envs.len() {
            return Err(Error::input(format!("{} actions for {} envs", actions.len(), self.envs.len())));
        }
        let (n, seed, mode) = (self.obs_len, self.seed, self.mode);
        let outs: Vec<EnvStep> = self
            .envs
            .par_iter_mut()
            .zip(self.obs.par_chunks_mut(n))
            .zip(self.episodes.par_iter_mut().zip(self.needs_reset.par_iter_mut()))
            .zip(actions.par_iter())
            .enumerate()
            .map(|(i, (((e, o), (ep, reset)), &a))| -> Result<EnvStep> {
                let fresh = |e: &mut E, o: &mut [f32], ep: &mut u64| {
                    *ep += 1;
                    e.reset_into(Some(crate::seeds::vec_env(seed, i, *ep)), &ResetOptions::default(), o)
                };
                if *reset {
                    *reset = false;
                    let info = fresh(e, o, ep)?;
                    return Ok(EnvStep::going(0.0, info));
                }
                let Transition { reward, terminated, truncated, info } = e.step_into(a, o)?;
                if !(terminated || truncated) {
                    return Ok(EnvStep::going(reward, info));
                }
                match mode {
                    AutoReset::NextStep => {
                        *reset = true;
                        Ok(EnvStep { reward, terminated, truncated, info, final_obs: None, final_info: None })
                    }
                    AutoReset::SameStep => {
                        let last = o.to_vec();
                        let first = fresh(e, o, ep)?;
                        Ok(EnvStep {
                            reward,
                            terminated,
                            truncated,
                            info: first,
                            final_obs: Some(last),
                            final_info: Some(info),
                        })
                    }
                }
            })
            .collect::<Result<_>>()?;
        let mut s = VecStep::default();
        for o in outs {
            s.rewards.push(o.reward);
            s.terminated.push(o.terminated);
            s.truncated.push(o.truncated);
            s.infos.push(o.info);
            s.final_obs.push(o.final_obs);
            s.final_info.push(o.final_info);
        }
        Ok(s)
    }
}
