//! `sylva._sylva`: the RL environment of `sylva-env` for Python. The Gymnasium classes are in
//! `sylva/__init__.py`; this module holds the envs themselves: `Env` (one env) and `VecEnv` (N
//! envs stepped in parallel with the GIL released, their observations in one NumPy array).
//! Bad arguments raise `ValueError` with the CLI's message; a failure of the environment (a
//! file that cannot be written) raises `OSError`.

mod agents;
mod distributed;
mod external;
mod onnxruntime;

use numpy::{PyArray1, PyArray2, PyArray3, PyArray4, PyArrayMethods, PyReadonlyArray1};
use pyo3::exceptions::{PyOSError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::sync::{Arc, Mutex};
use sylva_env::error::Error;
use sylva_env::rl::{
    AnyEnv, AutoReset, Env as _, Info, ResetOptions, TaskConfig, TaskShared, VecEnv as RustVecEnv,
};

pub(crate) fn py_err(e: Error) -> PyErr {
    if e.is_input() { PyValueError::new_err(e.to_string()) } else { PyOSError::new_err(e.to_string()) }
}

/// Merge `over` into `base` (tables key by key, anything else replaced).
fn merge(base: &mut toml::Value, over: toml::Value) {
    match (base, over) {
        (toml::Value::Table(b), toml::Value::Table(o)) => {
            for (k, v) in o {
                match b.get_mut(&k) {
                    Some(slot) => merge(slot, v),
                    None => {
                        b.insert(k, v);
                    }
                }
            }
        }
        (b, o) => *b = o,
    }
}

/// The task preset or file `task`, with `overrides` (a JSON object of task keys, nested tables
/// as objects) applied and the result validated as the CLI validates a task file.
fn task_config(task: &str, overrides: Option<&str>) -> PyResult<TaskConfig> {
    let (cfg, label) = sylva_env::rl::load(task).map_err(py_err)?;
    let Some(json) = overrides else { return Ok(cfg) };
    let over: serde_json::Value = serde_json::from_str(json)
        .map_err(|e| PyValueError::new_err(format!("task overrides: not JSON ({e})")))?;
    let over: toml::Value = serde_json::from_value(over)
        .map_err(|e| PyValueError::new_err(format!("task overrides: {e} (None has no TOML form)")))?;
    let mut value = toml::Value::try_from(&cfg).map_err(|e| PyValueError::new_err(e.to_string()))?;
    merge(&mut value, over);
    let text = toml::to_string(&value).map_err(|e| PyValueError::new_err(e.to_string()))?;
    sylva_env::config::parse::<TaskConfig>(&text, &format!("{label} with keyword overrides")).map_err(py_err)
}

fn env_of(cfg: TaskConfig) -> PyResult<AnyEnv> {
    AnyEnv::new(TaskShared::new(cfg).map_err(py_err)?).map_err(py_err)
}

/// This process's thread pool. Rayon's global pool does not survive a fork (a forked child has
/// none of its threads, and its first parallel call would wait for them forever: Python's
/// `multiprocessing` forks by default), so every native call runs in a pool of the current
/// process, made anew in a child.
fn pool() -> Arc<rayon::ThreadPool> {
    static POOL: Mutex<Option<(u32, Arc<rayon::ThreadPool>)>> = Mutex::new(None);
    let pid = std::process::id();
    let mut held = POOL.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((p, pool)) = held.as_ref()
        && *p == pid
    {
        return pool.clone();
    }
    // A parent's pool: its threads are not in this process, so it must not be dropped (that
    // would wait for them).
    std::mem::forget(held.take());
    let pool = Arc::new(rayon::ThreadPoolBuilder::new().build().expect("a thread pool"));
    *held = Some((pid, pool.clone()));
    pool
}

/// Run `f` with the GIL released, in this process's thread pool.
pub(crate) fn native<T: Send>(py: Python<'_>, f: impl FnOnce() -> T + Send) -> T {
    let pool = pool();
    py.detach(|| pool.install(f))
}

/// One env's info as a dict (Gymnasium's `info`). Every value fits one of NumPy's standard
/// dtypes (`world_seed`, a u64, is a `numpy.uint64`: Gymnasium's vector envs gather a Python
/// int into an int64 array, where half of all seeds do not fit).
fn info_dict<'py>(py: Python<'py>, info: &Info) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("action_mask", PyArray1::from_slice(py, &info.action_mask))?;
    d.set_item("discovered", info.discovered)?;
    d.set_item("heatmap_total", info.heatmap_total)?;
    d.set_item("collision", info.collision)?;
    d.set_item("step", info.step)?;
    d.set_item("cell", info.cell.to_vec())?;
    d.set_item("position", info.position.to_vec())?;
    d.set_item("asset", info.asset)?;
    d.set_item("world_seed", PyArray1::from_slice(py, &[info.world_seed]).get_item(0)?)?;
    d.set_item("episode_return", info.episode_return)?;
    Ok(d)
}

/// The infos of N envs as one dict of arrays (Gymnasium's vector `info`, every key present for
/// every env).
fn infos_dict<'py>(py: Python<'py>, infos: &[Info]) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let masks: Vec<Vec<bool>> = infos.iter().map(|i| i.action_mask.to_vec()).collect();
    d.set_item(
        "action_mask",
        PyArray2::from_vec2(py, &masks).map_err(|e| PyValueError::new_err(e.to_string()))?,
    )?;
    let col = |f: fn(&Info) -> f64| PyArray1::from_vec(py, infos.iter().map(f).collect());
    d.set_item("discovered", col(|i| i.discovered))?;
    d.set_item("heatmap_total", col(|i| i.heatmap_total))?;
    d.set_item("episode_return", col(|i| i.episode_return))?;
    d.set_item("collision", PyArray1::from_vec(py, infos.iter().map(|i| i.collision).collect()))?;
    d.set_item("step", PyArray1::from_vec(py, infos.iter().map(|i| i.step as i64).collect()))?;
    d.set_item("asset", PyArray1::from_vec(py, infos.iter().map(|i| i.asset as i64).collect()))?;
    d.set_item("world_seed", PyArray1::from_vec(py, infos.iter().map(|i| i.world_seed).collect()))?;
    Ok(d)
}

fn rgb<'py>(py: Python<'py>, img: &image::RgbImage) -> PyResult<Bound<'py, PyArray3<u8>>> {
    let (w, h) = (img.width() as usize, img.height() as usize);
    PyArray1::from_slice(py, img.as_raw()).reshape([h, w, 3])
}

/// One exploration env (SPEC §10) of a task preset or file.
#[pyclass(module = "sylva._sylva", unsendable)]
pub(crate) struct Env {
    pub(crate) env: AnyEnv,
    shape: [usize; 3],
    pub(crate) obs: Vec<f32>,
}

#[pymethods]
impl Env {
    #[new]
    #[pyo3(signature = (task, overrides=None))]
    fn new(py: Python<'_>, task: &str, overrides: Option<&str>) -> PyResult<Self> {
        let cfg = task_config(task, overrides)?;
        let env = native(py, || env_of(cfg))?;
        let s = env.observation_space().shape;
        let shape = [s[0], s[1], s[2]];
        Ok(Env { obs: vec![0.0; shape.iter().product()], env, shape })
    }

    /// The observation's shape, (C, H, W).
    #[getter]
    fn obs_shape(&self) -> (usize, usize, usize) {
        (self.shape[0], self.shape[1], self.shape[2])
    }

    /// The task's `[observation] dtype`: `float32` or `uint8` (the Python env converts).
    #[getter]
    fn obs_dtype(&self) -> &'static str {
        self.env.shared().cfg.observation.dtype.name()
    }

    /// The number of actions (9).
    #[getter]
    fn n_actions(&self) -> usize {
        self.env.action_space().n
    }

    /// Start an episode: with `seed`, that episode; without, the env's next one.
    #[pyo3(signature = (seed=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: Option<u64>,
    ) -> PyResult<(Bound<'py, PyArray3<f32>>, Bound<'py, PyDict>)> {
        let (env, obs) = (&mut self.env, &mut self.obs);
        let info = native(py, || env.reset_into(seed, &ResetOptions::default(), obs)).map_err(py_err)?;
        Ok((self.observation(py)?, info_dict(py, &info)?))
    }

    /// Take `action`: (observation, reward, terminated, truncated, info).
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: i64,
    ) -> PyResult<(Bound<'py, PyArray3<f32>>, f64, bool, bool, Bound<'py, PyDict>)> {
        let n = self.env.action_space().n;
        let a = usize::try_from(action)
            .ok()
            .filter(|&a| a < n)
            .ok_or_else(|| PyValueError::new_err(format!("action {action}: allowed 0 ..= {}", n - 1)))?;
        let (env, obs) = (&mut self.env, &mut self.obs);
        let t = native(py, || env.step_into(a, obs)).map_err(py_err)?;
        Ok((self.observation(py)?, t.reward, t.terminated, t.truncated, info_dict(py, &t.info)?))
    }

    /// The env's picture (H × W × 3 uint8): the robot's map and trajectory beside the
    /// predicted-quality heatmap.
    fn render<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<u8>>> {
        let env = &self.env;
        rgb(py, &native(py, || env.render()))
    }
}

impl Env {
    fn observation<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<f32>>> {
        PyArray1::from_slice(py, &self.obs).reshape(self.shape)
    }
}

/// N envs of one task stepped in parallel (threads, the GIL released), their observations in
/// one (N, C, H, W) float32 array that each step overwrites.
#[pyclass(module = "sylva._sylva", unsendable)]
pub(crate) struct VecEnv {
    pub(crate) venv: RustVecEnv<AnyEnv>,
    obs: Py<PyArray4<f32>>,
}

#[pymethods]
impl VecEnv {
    #[new]
    #[pyo3(signature = (task, num_envs, autoreset_mode="next-step", overrides=None))]
    fn new(
        py: Python<'_>,
        task: &str,
        num_envs: usize,
        autoreset_mode: &str,
        overrides: Option<&str>,
    ) -> PyResult<Self> {
        if !(1..=1024).contains(&num_envs) {
            return Err(PyValueError::new_err(format!(
                "num_envs = {num_envs} is out of range (allowed 1 ..= 1024)"
            )));
        }
        let mode = match autoreset_mode {
            "next-step" => AutoReset::NextStep,
            "same-step" => AutoReset::SameStep,
            m => {
                return Err(PyValueError::new_err(format!(
                    "autoreset_mode `{m}`: allowed next-step, same-step (Gymnasium's NEXT_STEP, SAME_STEP)"
                )));
            }
        };
        let cfg = task_config(task, overrides)?;
        let venv = native(py, || {
            let shared = TaskShared::new(cfg)?;
            let envs = (0..num_envs).map(|_| AnyEnv::new(shared.clone())).collect::<Result<Vec<_>, _>>()?;
            RustVecEnv::new(envs, mode)
        })
        .map_err(py_err)?;
        let s = venv.envs[0].observation_space().shape;
        let obs = PyArray4::<f32>::zeros(py, [num_envs, s[0], s[1], s[2]], false).unbind();
        Ok(VecEnv { venv, obs })
    }

    /// The number of envs.
    #[getter]
    fn num_envs(&self) -> usize {
        self.venv.len()
    }

    /// One observation's shape, (C, H, W).
    #[getter]
    fn obs_shape(&self) -> (usize, usize, usize) {
        let s = self.venv.envs[0].observation_space().shape;
        (s[0], s[1], s[2])
    }

    /// The task's `[observation] dtype`: `float32` or `uint8` (the Python env converts).
    #[getter]
    fn obs_dtype(&self) -> &'static str {
        self.venv.envs[0].shared().cfg.observation.dtype.name()
    }

    /// Reset every env: env i plays episodes `derive_seed(seed, i, k)`, k = 0, 1, …
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: u64,
    ) -> PyResult<(Bound<'py, PyArray4<f32>>, Bound<'py, PyDict>)> {
        let venv = &mut self.venv;
        let infos = native(py, || venv.reset(seed)).map_err(py_err)?;
        self.publish(py)?;
        Ok((self.obs.bind(py).clone(), infos_dict(py, &infos)?))
    }

    /// Step every env: (observations, rewards, terminated, truncated, infos, final
    /// observations, final infos); the last two hold, in same-step mode, the ended episodes'
    /// last observation and info (None for the others).
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray1<'py, i64>,
    ) -> PyResult<(
        Bound<'py, PyArray4<f32>>,
        Bound<'py, PyArray1<f64>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyDict>,
        Vec<Option<Bound<'py, PyArray3<f32>>>>,
        Vec<Option<Bound<'py, PyDict>>>,
    )> {
        let actions = actions.as_slice().map_err(|e| PyValueError::new_err(e.to_string()))?;
        let n = self.venv.envs[0].action_space().n;
        if let Some(a) = actions.iter().find(|&&a| a < 0 || a as usize >= n) {
            return Err(PyValueError::new_err(format!("action {a}: allowed 0 ..= {}", n - 1)));
        }
        let actions: Vec<usize> = actions.iter().map(|&a| a as usize).collect();
        let venv = &mut self.venv;
        let s = native(py, || venv.step(&actions)).map_err(py_err)?;
        self.publish(py)?;
        let shape = self.obs_shape();
        let final_obs = s
            .final_obs
            .iter()
            .map(|o| {
                o.as_ref()
                    .map(|o| PyArray1::from_slice(py, o).reshape([shape.0, shape.1, shape.2]))
                    .transpose()
            })
            .collect::<PyResult<Vec<_>>>()?;
        let final_info = s
            .final_info
            .iter()
            .map(|i| i.as_ref().map(|i| info_dict(py, i)).transpose())
            .collect::<PyResult<Vec<_>>>()?;
        Ok((
            self.obs.bind(py).clone(),
            PyArray1::from_vec(py, s.rewards),
            PyArray1::from_vec(py, s.terminated),
            PyArray1::from_vec(py, s.truncated),
            infos_dict(py, &s.infos)?,
            final_obs,
            final_info,
        ))
    }

    /// Each env's picture (H × W × 3 uint8).
    fn render<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyArray3<u8>>>> {
        let envs = &self.venv.envs;
        let pictures = native(py, || envs.iter().map(|e| e.render()).collect::<Vec<_>>());
        pictures.iter().map(|p| rgb(py, p)).collect()
    }
}

impl VecEnv {
    /// Copy the envs' observation buffer into the NumPy array (no allocation).
    fn publish(&self, py: Python<'_>) -> PyResult<()> {
        let arr = self.obs.bind(py);
        let mut w = arr.try_readwrite().map_err(|e| PyValueError::new_err(e.to_string()))?;
        w.as_slice_mut().map_err(|e| PyValueError::new_err(e.to_string()))?.copy_from_slice(&self.venv.obs);
        Ok(())
    }
}

/// The seed of episode `episode` of env `index` of a VecEnv reset with `seed`.
#[pyfunction]
fn derive_seed(seed: u64, index: usize, episode: u64) -> u64 {
    sylva_env::seeds::vec_env(seed, index, episode)
}

/// The env seed of episode `episode` of seed `seed` in `sylva eval task` (every policy plays
/// that episode from `reset(seed=...)` with this seed).
#[pyfunction]
fn eval_episode_seed(seed: u64, episode: usize) -> u64 {
    sylva_env::seeds::eval_episode(seed, episode)
}

/// Run `sylva eval task`'s evaluation: `policies` (the CLI's `--policies` list) and
/// `externals` (Python agents: name, `act(obs, info) -> int`, the JSON of `[observation]` keys
/// they see differently from the task, or None) on `episodes_per_seed` episodes of each seed;
/// with `out`, its folder is written there (which must not exist or be empty). Returns (summary
/// rows, comparison rows), dicts typed by the files' columns.
#[pyfunction]
#[pyo3(signature = (task, policies, seeds, out=None, episodes_per_seed=1, max_steps=None, sims=None, reference=None, externals=Vec::new()))]
#[allow(clippy::too_many_arguments)]
fn evaluate<'py>(
    py: Python<'py>,
    task: &str,
    policies: &str,
    seeds: Vec<u64>,
    out: Option<std::path::PathBuf>,
    episodes_per_seed: usize,
    max_steps: Option<usize>,
    sims: Option<usize>,
    reference: Option<String>,
    externals: Vec<(String, Py<PyAny>, Option<String>)>,
) -> PyResult<(distributed::Rows<'py>, distributed::Rows<'py>)> {
    let extra = externals
        .into_iter()
        .map(|(name, act, observation)| external_policy(task, &name, act, observation.as_deref()))
        .collect::<PyResult<Vec<_>>>()?;
    let ev =
        distributed::task_eval(task, policies, seeds, episodes_per_seed, max_steps, sims, reference, extra)?;
    let result = native(py, || match &out {
        Some(out) => ev.run(out, |_, _| {}),
        None => ev.evaluate(|_, _| {}),
    })
    .map_err(py_err)?;
    Ok((distributed::summary_rows(py, &result)?, distributed::comparison_rows(py, &result)?))
}

/// A Python agent of `task` as an evaluated policy: `act` sees the task's observation with the
/// `[observation]` keys of the JSON object `observation` changed.
fn external_policy(
    task: &str,
    name: &str,
    act: Py<PyAny>,
    observation: Option<&str>,
) -> PyResult<sylva_eval::task::EvalPolicy> {
    let over = observation.map(|o| format!("{{\"observation\": {o}}}"));
    let cfg = task_config(task, over.as_deref())?;
    let (act, label) = (Arc::new(Mutex::new(act)), name.to_string());
    let make = move |_seed: u64| external::External::new(&label, act.clone());
    sylva_eval::task::EvalPolicy::custom_seeing(name, make, cfg.observation).map_err(py_err)
}

/// `--seeds` as the CLI reads it (comma-separated integers), with its messages.
#[pyfunction]
fn parse_seeds(text: &str) -> PyResult<Vec<u64>> {
    sylva_eval::task::parse_seeds(text, sylva_eval::task::Spelling::Cli).map_err(py_err)
}

/// `sylva assess`'s per-cuboid table (its quality.csv columns, SPEC §12) for scan files and
/// poses or a bag: a dict of float64 arrays, NaN where the file's cell is empty. Keywords are
/// the CLI's flags (`z_range=(lo, hi)`, `roi=(x0, y0, x1, y1)`, `extrinsic=(x, y, z, qx, qy,
/// qz, qw)`); nothing is written.
#[pyfunction]
#[pyo3(signature = (scans=None, poses=None, *, bag=None, cloud_topic=None, pose_topic=None, tf=None, pose_format=None, preset=None, extrinsic=None, z_range=None, max_pose_gap=None, max_range=None, skip_turning=None, roi=None, res=None, cuboid=None, grid=None, config=None, lidar=None, reference=None, reference_transform=None))]
#[allow(clippy::too_many_arguments)]
fn assess<'py>(
    py: Python<'py>,
    scans: Option<std::path::PathBuf>,
    poses: Option<std::path::PathBuf>,
    bag: Option<std::path::PathBuf>,
    cloud_topic: Option<String>,
    pose_topic: Option<String>,
    tf: Option<String>,
    pose_format: Option<String>,
    preset: Option<String>,
    extrinsic: Option<Vec<f64>>,
    z_range: Option<(f32, f32)>,
    max_pose_gap: Option<f64>,
    max_range: Option<f32>,
    skip_turning: Option<f64>,
    roi: Option<(f32, f32, f32, f32)>,
    res: Option<f32>,
    cuboid: Option<usize>,
    grid: Option<std::path::PathBuf>,
    config: Option<String>,
    lidar: Option<String>,
    reference: Option<std::path::PathBuf>,
    reference_transform: Option<Vec<f64>>,
) -> PyResult<Bound<'py, PyDict>> {
    use sylva_assess::request::{Request, Settings, run, table};
    let join = |v: &[f64]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>().join(",");
    let req = Request {
        scans,
        poses,
        pose_format,
        bag,
        cloud_topic,
        pose_topic,
        tf,
        reference,
        reference_transform: reference_transform.as_deref().map(join),
        settings: Settings {
            preset,
            extrinsic: extrinsic.as_deref().map(join),
            z_range: z_range.map(|(lo, hi)| format!("{lo},{hi}")),
            max_pose_gap,
            max_range,
            skip_turning,
            roi: roi.map(|(a, b, c, d)| format!("{a},{b},{c},{d}")),
            res,
            cuboid,
            grid,
            config,
            lidar,
            // The table holds no suggestions: none are planned.
            suggest: Some(0),
            ..Settings::default()
        },
    };
    let outcome = native(py, || run(&req)).map_err(py_err)?;
    let d = PyDict::new(py);
    for (name, col) in table(&outcome) {
        d.set_item(name, PyArray1::from_vec(py, col))?;
    }
    Ok(d)
}

/// `sylva plan`: one decision on a map folder for a robot at `pose` (x, y; metres), as a dict
/// of the command's JSON fields.
#[pyfunction]
#[pyo3(signature = (map, policy, pose, steps=1, step=None, task=None, sims=None))]
#[allow(clippy::too_many_arguments)]
fn plan<'py>(
    py: Python<'py>,
    map: std::path::PathBuf,
    policy: String,
    pose: (f32, f32),
    steps: usize,
    step: Option<usize>,
    task: Option<String>,
    sims: Option<usize>,
) -> PyResult<Bound<'py, PyAny>> {
    if let Some(s) = sims {
        sylva_env::error::check_range("sylva.plan", "sims", s, 1, sylva_eval::task::MAX_SIMS)
            .map_err(py_err)?;
    }
    let req = sylva_eval::plan::PlanRequest { map, policy, pose: [pose.0, pose.1], steps, step, task, sims };
    let r = native(py, || sylva_eval::plan::plan(&req)).map_err(py_err)?;
    pythonize::pythonize(py, &r).map_err(|e| PyValueError::new_err(e.to_string()))
}

/// The task presets.
#[pyfunction]
fn task_presets() -> Vec<String> {
    sylva_env::config::preset_names("tasks").into_iter().map(String::from).collect()
}

#[pymodule]
fn _sylva(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Env>()?;
    m.add_class::<VecEnv>()?;
    m.add_class::<agents::Agent>()?;
    m.add_class::<agents::Policy>()?;
    m.add_class::<distributed::EvalPlan>()?;
    m.add_class::<distributed::Actor>()?;
    m.add_class::<distributed::Learner>()?;
    m.add_function(wrap_pyfunction!(derive_seed, m)?)?;
    m.add_function(wrap_pyfunction!(eval_episode_seed, m)?)?;
    m.add_function(wrap_pyfunction!(task_presets, m)?)?;
    m.add_function(wrap_pyfunction!(plan, m)?)?;
    m.add_function(wrap_pyfunction!(evaluate, m)?)?;
    m.add_function(wrap_pyfunction!(parse_seeds, m)?)?;
    m.add_function(wrap_pyfunction!(assess, m)?)?;
    Ok(())
}
