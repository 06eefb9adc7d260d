//! The baselines and exported policies as Python agents: `Agent` (any `sylva eval --task`
//! policy, reading the robot's map through the env it is bound to) and `Policy` (an exported
//! MuZero policy, which needs only the observations and the action masks).

use crate::{Env, VecEnv, py_err};
use numpy::{PyReadonlyArray2, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use rayon::prelude::*;
use std::path::Path;
use sylva_agent::exported::{Backend, Player, PolicySpec};
use sylva_env::error::Result;
use sylva_env::rl::{Agent as RustAgent, AnyEnv, ExploreEnv, N_ACTIONS};
use sylva_eval::task::{EvalPolicy, Recovery, parse_policies};

/// One env's agent for its current episode (None until its first step 0), and whether it was
/// made at the current step 0 already.
struct Slot<const D: usize> {
    agent: Option<Box<dyn RustAgent<D>>>,
    started: bool,
}

impl<const D: usize> Slot<D> {
    fn new() -> Self {
        Slot { agent: None, started: false }
    }

    /// The agent's step in `env` whose observation is `obs`: at an episode's step 0 a new agent
    /// (`make(episode seed)`) is reset first, once; 0 (stay) on an ended episode.
    fn act(
        &mut self,
        make: impl Fn(u64) -> Result<Box<dyn RustAgent<D>>>,
        env: &ExploreEnv<D>,
        obs: &[f32],
    ) -> Result<usize> {
        let (Some(turn), Some(seed)) = (env.turn(obs), env.episode_seed()) else {
            return Err(sylva_env::error::Error::input("the env has no episode yet: reset it first"));
        };
        if env.episode().is_some_and(|e| e.done()) {
            return Ok(0);
        }
        if turn.info.step == 0 {
            if !self.started || self.agent.is_none() {
                let mut a = make(seed)?;
                a.reset(&turn)?;
                self.agent = Some(a);
                self.started = true;
            }
        } else {
            self.started = false;
        }
        match &mut self.agent {
            Some(a) => a.act(&turn),
            None => Err(sylva_env::error::Error::input(
                "the agent joins an episode at its step 0: give it the env right after a reset",
            )),
        }
    }
}

/// Every env's slot, of the envs' dimension.
enum Slots {
    D2(Vec<Slot<2>>),
    D3(Vec<Slot<3>>),
}

/// The actions of `envs` (observations `obs`, `obs_len` values each), one slot each, in
/// parallel.
fn act_each<const D: usize>(
    slots: &mut [Slot<D>],
    envs: &[AnyEnv],
    obs: &[f32],
    obs_len: usize,
    make: impl Fn(u64) -> Result<Box<dyn RustAgent<D>>> + Sync,
) -> Result<Vec<usize>> {
    slots
        .par_iter_mut()
        .enumerate()
        .map(|(i, slot)| slot.act(&make, envs[i].get::<D>()?, &obs[i * obs_len..(i + 1) * obs_len]))
        .collect()
}

/// A `sylva eval --task` policy (`closest-frontier`, `nbv-rmin`, `random`, `muzero:PATH`,
/// `muzero+recovery:PATH`, …) choosing the actions of one env or of each env of a VecEnv. Each
/// episode gets a new agent whose random choices are seeded as the evaluator seeds them
/// (from the episode's seed), or from `seed` and the episode's seed when one is given.
#[pyclass(module = "sylva._sylva", unsendable)]
pub struct Agent {
    policy: EvalPolicy,
    seed: Option<u64>,
    slots: Option<Slots>,
}

impl Agent {
    /// The actions of `envs` (observations `obs`, `obs_len` values each), in parallel.
    fn act_all(
        &mut self,
        py: Python<'_>,
        envs: &[AnyEnv],
        obs: &[f32],
        obs_len: usize,
    ) -> PyResult<Vec<usize>> {
        let n = envs.len();
        let fits = match (&self.slots, &envs[0]) {
            (Some(Slots::D2(s)), AnyEnv::D2(_)) => s.len() == n,
            (Some(Slots::D3(s)), AnyEnv::D3(_)) => s.len() == n,
            _ => false,
        };
        if !fits {
            self.slots = Some(match &envs[0] {
                AnyEnv::D2(_) => Slots::D2((0..n).map(|_| Slot::new()).collect()),
                AnyEnv::D3(_) => Slots::D3((0..n).map(|_| Slot::new()).collect()),
            });
        }
        let (policy, user_seed) = (&self.policy, self.seed);
        let seed_of = move |s: u64| match user_seed {
            None => sylva_env::seeds::eval_agent(s),
            Some(u) => sylva_env::seeds::user_agent(u, s),
        };
        let slots = self.slots.as_mut().expect("made above");
        crate::native(py, || match slots {
            Slots::D2(s) => act_each(s, envs, obs, obs_len, |k| policy.agent_of::<2>(seed_of(k))),
            Slots::D3(s) => act_each(s, envs, obs, obs_len, |k| policy.agent_of::<3>(seed_of(k))),
        })
        .map_err(py_err)
    }
}

#[pymethods]
impl Agent {
    #[new]
    #[pyo3(signature = (name, sims=None, seed=None))]
    fn new(name: &str, sims: Option<usize>, seed: Option<u64>) -> PyResult<Self> {
        if name.contains(',') || name.trim() == "all" {
            return Err(PyValueError::new_err(format!("agent `{name}`: one policy name, not a list")));
        }
        if let Some(s) = sims {
            sylva_env::error::check_range("sylva.agent", "sims", s, 1, sylva_eval::task::MAX_SIMS)
                .map_err(py_err)?;
        }
        let mut policies = parse_policies(name, sims, Recovery::default()).map_err(py_err)?;
        Ok(Agent { policy: policies.remove(0), seed, slots: None })
    }

    /// The policy's name (`sylva eval --task`'s `policy` column).
    #[getter]
    fn name(&self) -> String {
        self.policy.name()
    }

    /// The action of `env`'s next step.
    fn act_env(&mut self, py: Python<'_>, env: PyRef<'_, Env>) -> PyResult<usize> {
        let env = &*env;
        let a = self.act_all(py, std::slice::from_ref(&env.env), &env.obs, env.obs.len())?;
        Ok(a[0])
    }

    /// The action of each env of `venv`'s next step (one agent per env, chosen in parallel).
    fn act_vec(&mut self, py: Python<'_>, venv: PyRef<'_, VecEnv>) -> PyResult<Vec<usize>> {
        let v = &venv.venv;
        let len = v.obs.len() / v.len();
        self.act_all(py, &v.envs, &v.obs, len)
    }
}

/// Policy folder `dir` on `backend`: `burn` (model.bpk), `native` (the burn-free runtime on
/// the ONNX files) or `onnx` (the ONNX files on onnxruntime).
fn player(py: Python<'_>, dir: &Path, sims: Option<usize>, backend: &str) -> PyResult<Player> {
    match backend {
        "onnx" => {
            let spec = PolicySpec::read(dir).map_err(py_err)?;
            let model = crate::onnxruntime::OrtModel::new(py, dir, &spec)?;
            Ok(Player::with_model(spec, Box::new(model), sims))
        }
        _ => {
            let b = Backend::parse(backend, "sylva.load_policy(backend=…)").map_err(|_| {
                PyValueError::new_err(format!(
                    "sylva.load_policy: backend `{backend}` (allowed: burn, native, onnx)"
                ))
            })?;
            Player::open(dir, sims, b).map_err(py_err)
        }
    }
}

/// An exported MuZero policy (`sylva export`'s folder) playing N envs from their
/// observations: the frames stacked as in training, one search per step without noise.
#[pyclass(module = "sylva._sylva", unsendable)]
pub struct Policy {
    dir: std::path::PathBuf,
    sims: Option<usize>,
    backend: String,
    players: Vec<Player>,
    started: Vec<bool>,
    obs_shape: (usize, usize, usize),
}

#[pymethods]
impl Policy {
    #[new]
    #[pyo3(signature = (path, sims=None, backend="burn"))]
    fn new(py: Python<'_>, path: std::path::PathBuf, sims: Option<usize>, backend: &str) -> PyResult<Self> {
        if let Some(s) = sims {
            sylva_env::error::check_range("sylva.load_policy", "sims", s, 1, sylva_eval::task::MAX_SIMS)
                .map_err(py_err)?;
        }
        let p = player(py, &path, sims, backend)?;
        let io = p.spec.io;
        Ok(Policy {
            dir: path,
            sims,
            backend: backend.to_string(),
            obs_shape: (io.channels, io.height, io.width),
            players: vec![p],
            started: vec![false],
        })
    }

    /// The observation shape the policy was trained on, (C, H, W).
    #[getter]
    fn obs_shape(&self) -> (usize, usize, usize) {
        self.obs_shape
    }

    /// The policy's task (preset name or file).
    #[getter]
    fn task(&self) -> String {
        self.players[0].spec.task.clone()
    }

    /// `policy.json` as JSON text.
    #[getter]
    fn spec_json(&self) -> String {
        serde_json::to_string(&self.players[0].spec).unwrap_or_default()
    }

    /// The actions of N envs: `obs` (N, C, H, W) float32, `steps` each env's step count
    /// (`info["step"]`: 0 starts an episode), `masks` (N, 9) the allowed actions.
    fn act(
        &mut self,
        py: Python<'_>,
        obs: PyReadonlyArrayDyn<'_, f32>,
        steps: Vec<usize>,
        masks: PyReadonlyArray2<'_, bool>,
    ) -> PyResult<Vec<usize>> {
        let (c, h, w) = self.obs_shape;
        let n = steps.len();
        let shape = obs.shape().to_vec();
        if shape != [n, c, h, w] {
            return Err(PyValueError::new_err(format!(
                "observations of shape {shape:?}: the policy takes ({c}, {h}, {w}) observations, one per env"
            )));
        }
        if masks.shape() != [n, N_ACTIONS] {
            return Err(PyValueError::new_err(format!(
                "action masks of shape {:?}: allowed ({n}, {N_ACTIONS})",
                masks.shape()
            )));
        }
        while self.players.len() < n {
            self.players.push(player(py, &self.dir, self.sims, &self.backend)?);
            self.started.push(false);
        }
        let obs = obs.as_slice().map_err(|e| PyValueError::new_err(e.to_string()))?;
        let masks = masks.as_slice().map_err(|e| PyValueError::new_err(e.to_string()))?;
        let len = c * h * w;
        let (players, started) = (&mut self.players[..n], &mut self.started[..n]);
        crate::native(py, || {
            players
                .par_iter_mut()
                .zip(started.par_iter_mut())
                .enumerate()
                .map(|(i, (p, s))| {
                    let o = &obs[i * len..(i + 1) * len];
                    if steps[i] == 0 {
                        if !*s {
                            p.reset(o)?;
                            *s = true;
                        }
                    } else {
                        *s = false;
                        p.observe(o);
                    }
                    Ok(p.act(&masks[i * N_ACTIONS..(i + 1) * N_ACTIONS]))
                })
                .collect::<Result<Vec<_>>>()
        })
        .map_err(py_err)
    }
}
