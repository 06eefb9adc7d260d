//! A Python function as an agent of `sylva.evaluate`: the evaluator plays it on the same
//! episodes as the built-in policies and measures it with the same code, so a policy trained
//! elsewhere (Stable-Baselines3, JAX, a robot stack's model) enters the same tables.

use crate::info_dict;
use numpy::{PyArray1, PyArrayMethods};
use pyo3::prelude::*;
use std::sync::{Arc, Mutex};
use sylva_env::error::{Error, Result};
use sylva_env::rl::{Agent, ObsDtype, Turn};

/// `act(obs, info) -> int` for each step: `obs` the (C, H, W) observation in the dtype of the
/// agent's own `[observation]` (the task the evaluation plays it in, `turn.map.task()`), `info`
/// the env's info dict. Episodes play in parallel threads; the calls of one `act` are taken one
/// at a time (the lock), because the GIL alone does not serialize them: torch and NumPy release
/// it inside, and concurrent torch inference gave different actions from run to run.
pub struct External {
    name: String,
    act: Arc<Mutex<Py<PyAny>>>,
}

impl External {
    /// The agent `name` calling `act`.
    pub fn new(name: &str, act: Arc<Mutex<Py<PyAny>>>) -> External {
        External { name: name.to_string(), act }
    }

    fn call<const D: usize>(&self, turn: &Turn<'_, D>) -> Result<usize> {
        let fail = |e: PyErr| Error::input(format!("agent `{}`: `act` raised {e}", self.name));
        let cfg = turn.map.task();
        // The env's observation_space: channels × the ground grid.
        let grid = turn.map.ground().spec.shape;
        let shape = [cfg.channels(), grid[0], grid[1]];
        // The lock first, then the GIL: a thread waiting for the lock holds no GIL.
        let act = self.act.lock().unwrap_or_else(|e| e.into_inner());
        Python::attach(|py| {
            let obs = match cfg.observation.dtype {
                ObsDtype::Float32 => PyArray1::from_slice(py, turn.obs).reshape(shape)?.into_any(),
                // The Python envs' conversion (`sylva._to_uint8`): the value × 255, rounded half
                // to even as NumPy's `rint`.
                ObsDtype::Uint8 => {
                    let q: Vec<u8> =
                        turn.obs.iter().map(|v| (v * 255.0f32).round_ties_even() as u8).collect();
                    PyArray1::from_vec(py, q).reshape(shape)?.into_any()
                }
            };
            let out = act.call1(py, (obs, info_dict(py, &turn.info)?))?;
            let a: i64 = out.extract(py).map_err(|_| {
                pyo3::exceptions::PyTypeError::new_err(format!(
                    "returned {}, not an int",
                    out.bind(py).repr().map(|r| r.to_string()).unwrap_or_default()
                ))
            })?;
            Ok(a)
        })
        .map_err(fail)
        .and_then(|a| {
            usize::try_from(a).ok().filter(|&a| a < turn.info.action_mask.len()).ok_or_else(|| {
                Error::input(format!(
                    "agent `{}`: `act` returned {a} (allowed 0 ..= {})",
                    self.name,
                    turn.info.action_mask.len() - 1
                ))
            })
        })
    }
}

impl<const D: usize> Agent<D> for External {
    fn reset(&mut self, _turn: &Turn<'_, D>) -> Result<()> {
        Ok(())
    }

    fn act(&mut self, turn: &Turn<'_, D>) -> Result<usize> {
        self.call(turn)
    }

    fn name(&self) -> String {
        self.name.clone()
    }
}
