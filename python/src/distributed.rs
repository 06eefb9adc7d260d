//! What `sylva.ray` spreads over processes: an evaluation's jobs (`EvalPlan`), self-play
//! (`Actor`) and its learner (`Learner`). Everything that crosses between them is plain Python
//! data (floats stay exact) or bytes.

use crate::py_err;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyBytes;
use std::path::PathBuf;
use sylva_eval::task::{Evaluation, Plan, Spelling, TaskEval, TaskEvalOptions, Trace};
use sylva_train::EpisodeStats;
use sylva_train::distributed::{Actor as RustActor, Played, RemoteLearner};

/// `sylva eval task`'s evaluation as jobs (policy, seed, episode) that can be played in any
/// process, and the output folder written from their episodes.
#[pyclass(module = "sylva._sylva")]
pub struct EvalPlan {
    plan: Plan,
}

/// The evaluation `sylva.evaluate` and `EvalPlan` run: the CLI's options, checked where the
/// CLI's are.
#[allow(clippy::too_many_arguments)]
pub fn task_eval(
    task: &str,
    policies: &str,
    seeds: Vec<u64>,
    episodes_per_seed: usize,
    max_steps: Option<usize>,
    sims: Option<usize>,
    reference: Option<String>,
    extra: Vec<sylva_eval::task::EvalPolicy>,
) -> PyResult<TaskEval> {
    let o = TaskEvalOptions {
        task: task.to_string(),
        policies: policies.to_string(),
        seeds,
        episodes_per_seed,
        max_steps,
        sims,
        reference,
        extra,
        ..TaskEvalOptions::default()
    };
    TaskEval::from_options(&o, Spelling::Python).map_err(py_err)
}

/// Rows as Python dicts.
pub type Rows<'py> = Vec<Bound<'py, PyAny>>;

/// The summary rows of `ev`, one dict per policy keyed by summary.csv's columns, each value
/// typed (int, float, str, None) as the row holds it.
pub fn summary_rows<'py>(py: Python<'py>, ev: &Evaluation) -> PyResult<Rows<'py>> {
    ev.summary
        .iter()
        .map(|r| pythonize::pythonize(py, r).map_err(|e| PyValueError::new_err(e.to_string())))
        .collect()
}

/// The comparisons of `ev`, one dict per comparisons.csv row.
pub fn comparison_rows<'py>(py: Python<'py>, ev: &Evaluation) -> PyResult<Rows<'py>> {
    ev.comparisons
        .iter()
        .map(|r| pythonize::pythonize(py, r).map_err(|e| PyValueError::new_err(e.to_string())))
        .collect()
}

#[pymethods]
impl EvalPlan {
    #[new]
    #[pyo3(signature = (task, policies, seeds, episodes_per_seed=1, max_steps=None, sims=None, reference=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        task: &str,
        policies: &str,
        seeds: Vec<u64>,
        episodes_per_seed: usize,
        max_steps: Option<usize>,
        sims: Option<usize>,
        reference: Option<String>,
    ) -> PyResult<Self> {
        let ev = task_eval(task, policies, seeds, episodes_per_seed, max_steps, sims, reference, Vec::new())?;
        Ok(EvalPlan { plan: crate::native(py, || Plan::new(ev)).map_err(py_err)? })
    }

    /// The jobs, (policy name, seed, episode) each, in the output files' order.
    fn jobs(&self) -> Vec<(String, u64, usize)> {
        self.plan.jobs().iter().map(|j| (self.plan.names[j.policy].clone(), j.seed, j.episode)).collect()
    }

    /// Play job `j` (an index into `jobs()`): a dict of the episode's `Trace` (world,
    /// terminated, decision_ms, recs: one dict per step).
    fn play<'py>(&self, py: Python<'py>, j: usize) -> PyResult<Bound<'py, PyAny>> {
        let t = crate::native(py, || self.plan.play(j)).map_err(py_err)?;
        pythonize::pythonize(py, &t).map_err(|e| PyValueError::new_err(e.to_string()))
    }

    /// Check that `out` can receive the folder (the CLI's `--out` rules), before any job runs.
    fn check_out(&self, out: PathBuf) -> PyResult<()> {
        sylva_env::io::OutDir::create(&out, false).map(drop).map_err(py_err)
    }

    /// Write the evaluation's folder `out` (the CLI's files) from `episodes`, `play`'s result
    /// for every job in order; returns its summary rows (as `sylva.evaluate`).
    fn write<'py>(&self, py: Python<'py>, episodes: Rows<'py>, out: PathBuf) -> PyResult<Rows<'py>> {
        let traces = episodes
            .iter()
            .map(|e| {
                pythonize::depythonize::<Trace>(e).map_err(|e| PyValueError::new_err(format!("episode: {e}")))
            })
            .collect::<PyResult<Vec<Trace>>>()?;
        let ev = crate::native(py, || {
            let ev = self.plan.evaluation(traces)?;
            ev.write(&out).map(|_| ev)
        })
        .map_err(py_err)?;
        summary_rows(py, &ev)
    }
}

fn train_config(config: &str) -> PyResult<sylva_train::TrainConfig> {
    Ok(sylva_train::load_config(config).map_err(py_err)?.0)
}

/// A self-play game that ended, as `Actor.play` reports it.
#[derive(IntoPyObject, FromPyObject)]
#[pyo3(from_item_all)]
struct EndedGame {
    ret: f64,
    coverage: f64,
    q: f64,
}

/// What `Actor.play` returns and `Learner.add` takes back, a dict: the games as bytes (`G`),
/// the games that ended, env steps, simulations and search seconds.
#[derive(IntoPyObject, FromPyObject)]
#[pyo3(from_item_all)]
struct PlayedGames<G> {
    games: G,
    ended: Vec<EndedGame>,
    env_steps: u64,
    sims: u64,
    search_secs: f64,
}

/// A self-play actor of a training config (preset or file): its envs, games in progress and
/// search, playing with the weights it was last sent.
#[pyclass(module = "sylva._sylva", unsendable)]
pub struct Actor {
    actor: RustActor,
}

#[pymethods]
impl Actor {
    #[new]
    fn new(py: Python<'_>, config: &str, index: usize) -> PyResult<Self> {
        let cfg = train_config(config)?;
        Ok(Actor { actor: crate::native(py, || RustActor::new(&cfg, index)).map_err(py_err)? })
    }

    /// Play with `weights` (a `Learner.weights()`) from now on.
    fn set_weights(&mut self, py: Python<'_>, weights: &[u8], learner_steps: u64) -> PyResult<()> {
        let actor = &mut self.actor;
        crate::native(py, || actor.set_weights(weights, learner_steps)).map_err(py_err)
    }

    /// Step every env `steps` times.
    fn play<'py>(&mut self, py: Python<'py>, steps: usize) -> PyResult<PlayedGames<Bound<'py, PyBytes>>> {
        if !(1..=100_000).contains(&steps) {
            return Err(PyValueError::new_err(format!(
                "steps = {steps} is out of range (allowed 1 ..= 100000)"
            )));
        }
        let actor = &mut self.actor;
        let p = crate::native(py, || actor.play(steps)).map_err(py_err)?;
        let ended = p.stats.iter().map(|s| EndedGame { ret: s.ret, coverage: s.coverage, q: s.q }).collect();
        Ok(PlayedGames {
            games: PyBytes::new(py, &p.games),
            ended,
            env_steps: p.env_steps,
            sims: p.sims,
            search_secs: p.search_secs,
        })
    }
}

/// The learner of a run whose self-play happens in `Actor`s, writing the run folder `out`.
#[pyclass(module = "sylva._sylva", unsendable)]
pub struct Learner {
    learner: RemoteLearner,
}

#[pymethods]
impl Learner {
    #[new]
    fn new(py: Python<'_>, config: &str, out: PathBuf) -> PyResult<Self> {
        let cfg = train_config(config)?;
        Ok(Learner { learner: crate::native(py, || RemoteLearner::new(&cfg, &out)).map_err(py_err)? })
    }

    /// The current weights (bytes), for `Actor.set_weights`.
    fn weights<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        let l = &self.learner;
        Ok(PyBytes::new(py, &crate::native(py, || l.weights()).map_err(py_err)?))
    }

    /// Gradient steps taken.
    #[getter]
    fn steps(&self) -> u64 {
        self.learner.steps()
    }

    /// Env steps the actors reported.
    #[getter]
    fn env_steps(&self) -> u64 {
        self.learner.env_steps()
    }

    /// Whether the run has taken its `learner_steps`.
    #[getter]
    fn finished(&self) -> bool {
        self.learner.finished()
    }

    /// Take one `Actor.play` result into the replay buffer.
    fn add(&mut self, py: Python<'_>, played: PlayedGames<Vec<u8>>) -> PyResult<()> {
        let PlayedGames { games, ended, env_steps, sims, search_secs } = played;
        let stats =
            ended.into_iter().map(|g| EpisodeStats { ret: g.ret, coverage: g.coverage, q: g.q }).collect();
        let l = &mut self.learner;
        crate::native(py, || l.add(&Played { games, stats, env_steps, sims, search_secs })).map_err(py_err)
    }

    /// Take the gradient steps now due; returns how many.
    fn train(&mut self, py: Python<'_>) -> PyResult<u64> {
        let l = &mut self.learner;
        crate::native(py, || l.train_due()).map_err(py_err)
    }

    /// Write the current network as a policy folder to `out`; returns its path.
    fn export(&self, py: Python<'_>, out: PathBuf) -> PyResult<String> {
        let l = &self.learner;
        Ok(crate::native(py, || l.export(&out)).map_err(py_err)?.display().to_string())
    }
}
