//! A Python function as an agent of `sylva.evaluate`: the evaluator plays it on the same
//! episodes as the built-in policies and measures it with the same code, so a policy trained
//! elsewhere (Stable-Baselines3, JAX, a robot stack's model) enters the same tables.

use crate::info_dict;
use numpy::{PyArray1, PyArrayMethods};
use pyo3::prelude::*;
use std::sync::Arc;
use sylva_env::error::{Error, Result};
use sylva_env::rl::{Agent, ObsDtype, Turn};

/// `act(obs, info) -> int` for each step: `obs` the (C, H, W) observation in the agent's dtype,
/// `info` the env's info dict. Episodes play in parallel threads, each call taking the GIL.
pub struct External {
    name: String,
    act: Arc<Py<PyAny>>,
    shape: [usize; 3],
    dtype: ObsDtype,
}

impl External {
    /// The agent `name` calling `act` with observations of `shape` in `dtype`.
    pub fn new(name: &str, act: Arc<Py<PyAny>>, shape: [usize; 3], dtype: ObsDtype) -> External {
        External { name: name.to_string(), act, shape, dtype }
    }

    fn call<const D: usize>(&self, turn: &Turn<'_, D>) -> Result<usize> {
        let fail = |e: PyErr| Error::input(format!("agent `{}`: `act` raised {e}", self.name));
        Python::attach(|py| {
            let obs = match self.dtype {
                ObsDtype::Float32 => PyArray1::from_slice(py, turn.obs).reshape(self.shape)?.into_any(),
                // The Python envs' conversion (`sylva._to_uint8`): the value × 255, rounded half
                // to even as NumPy's `rint`.
                ObsDtype::Uint8 => {
                    let q: Vec<u8> =
                        turn.obs.iter().map(|v| (v * 255.0f32).round_ties_even() as u8).collect();
                    PyArray1::from_vec(py, q).reshape(self.shape)?.into_any()
                }
            };
            let out = self.act.call1(py, (obs, info_dict(py, &turn.info)?))?;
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
