//! A policy's networks on onnxruntime (`sylva.load_policy(path, backend="onnx")`): its three
//! ONNX files as `onnxruntime.InferenceSession`s behind the search's `Model`, so that the same
//! search (sylva's, in Rust) runs on onnxruntime's outputs. Values and rewards are decoded from
//! the files' logits by the policy's supports, as the dense path decodes them.

use numpy::{PyArray1, PyArrayMethods, PyReadonlyArrayDyn};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::Path;
use sylva_agent::Support;
use sylva_agent::exported::PolicySpec;
use sylva_agent::model::{Inference, Model};

/// h, g and f as onnxruntime sessions.
pub(crate) struct OrtModel {
    sessions: [Py<PyAny>; 3],
    input: [usize; 3],
    latent: usize,
    actions: usize,
    value: Support,
    reward: Support,
}

impl OrtModel {
    /// The sessions of policy folder `dir` (`spec` its `policy.json`), after the burn-free
    /// runtime's check that the files hold the network `policy.json` declares.
    pub(crate) fn new(py: Python<'_>, dir: &Path, spec: &PolicySpec) -> PyResult<OrtModel> {
        sylva_agent::onnx::load(dir, spec).map_err(crate::py_err)?;
        let ort = py.import("onnxruntime").map_err(|e| {
            PyValueError::new_err(format!(
                "sylva.load_policy(backend=\"onnx\") runs the networks on onnxruntime, which does not import here ({e}); pip install onnxruntime"
            ))
        })?;
        let files = &spec.onnx.as_ref().expect("checked by onnx::load").files;
        let session = |i: usize| -> PyResult<Py<PyAny>> {
            let kw = PyDict::new(py);
            kw.set_item("providers", vec!["CPUExecutionProvider"])?;
            let path = dir.join(&files[i].file).display().to_string();
            Ok(ort.call_method("InferenceSession", (path,), Some(&kw))?.unbind())
        };
        let io = spec.io;
        Ok(OrtModel {
            sessions: [session(0)?, session(1)?, session(2)?],
            input: [spec.net.input_planes(&io), io.height, io.width],
            latent: spec.net.latent,
            actions: io.actions,
            value: Support::new(spec.net.value_support),
            reward: Support::new(spec.net.reward_support),
        })
    }
}

/// `session.run(None, feeds)`'s outputs as flat f32 rows.
fn run(py: Python<'_>, session: &Py<PyAny>, feeds: &[(&str, Bound<'_, PyAny>)]) -> PyResult<Vec<Vec<f32>>> {
    let d = PyDict::new(py);
    for (k, v) in feeds {
        d.set_item(k, v)?;
    }
    let outs = session.bind(py).call_method1("run", (py.None(), d))?;
    let mut rows = Vec::new();
    for o in outs.try_iter()? {
        let a: PyReadonlyArrayDyn<'_, f32> = o?.extract()?;
        rows.push(
            a.as_slice().map(<[f32]>::to_vec).unwrap_or_else(|_| a.as_array().iter().copied().collect()),
        );
    }
    Ok(rows)
}

impl OrtModel {
    /// f on `batch` latents into `out` (policy logits, decoded values).
    fn predict(&self, py: Python<'_>, latent: &[f32], batch: usize, out: &mut Inference) -> PyResult<()> {
        let s = PyArray1::from_slice(py, latent).reshape([batch, self.latent])?.into_any();
        let r = run(py, &self.sessions[2], &[("latent", s)])?;
        out.logits[..batch * self.actions].copy_from_slice(&r[0]);
        let bins = self.value.bins();
        for b in 0..batch {
            out.value[b] = self.value.decode_logits_f32(&r[1][b * bins..(b + 1) * bins]);
        }
        Ok(())
    }

    fn initial_py(&self, py: Python<'_>, obs: &[f32], batch: usize, out: &mut Inference) -> PyResult<()> {
        let len: usize = self.input.iter().product();
        let [c, h, w] = self.input;
        let x = PyArray1::from_slice(py, &obs[..batch * len]).reshape([batch, c, h, w])?.into_any();
        let r = run(py, &self.sessions[0], &[("observation", x)])?;
        out.resize(batch, self.latent, self.actions);
        out.hidden[..batch * self.latent].copy_from_slice(&r[0]);
        out.reward[..batch].fill(0.0);
        let hidden = out.hidden[..batch * self.latent].to_vec();
        self.predict(py, &hidden, batch, out)
    }

    fn recurrent_py(
        &self,
        py: Python<'_>,
        hidden: &[f32],
        actions: &[u8],
        out: &mut Inference,
    ) -> PyResult<()> {
        let batch = actions.len();
        let mut onehot = vec![0.0f32; batch * self.actions];
        for (r, &a) in actions.iter().enumerate() {
            onehot[r * self.actions + a as usize] = 1.0;
        }
        let s = PyArray1::from_slice(py, &hidden[..batch * self.latent])
            .reshape([batch, self.latent])?
            .into_any();
        let a = PyArray1::from_vec(py, onehot).reshape([batch, self.actions])?.into_any();
        let r = run(py, &self.sessions[1], &[("latent", s), ("action", a)])?;
        out.resize(batch, self.latent, self.actions);
        out.hidden[..batch * self.latent].copy_from_slice(&r[0]);
        let bins = self.reward.bins();
        for b in 0..batch {
            out.reward[b] = self.reward.decode_logits_f32(&r[1][b * bins..(b + 1) * bins]);
        }
        self.predict(py, &r[0], batch, out)
    }
}

/// The search cannot return an error from a network call: a failing session (which the load
/// checks make unlikely) stops the program with onnxruntime's message.
impl Model for OrtModel {
    fn hidden_size(&self) -> usize {
        self.latent
    }
    fn actions(&self) -> usize {
        self.actions
    }
    fn initial(&mut self, obs: &[f32], batch: usize, out: &mut Inference) {
        Python::attach(|py| self.initial_py(py, obs, batch, out))
            .unwrap_or_else(|e| panic!("onnxruntime (representation, prediction): {e}"))
    }
    fn recurrent(&mut self, hidden: &[f32], actions: &[u8], out: &mut Inference) {
        Python::attach(|py| self.recurrent_py(py, hidden, actions, out))
            .unwrap_or_else(|e| panic!("onnxruntime (dynamics, prediction): {e}"))
    }
}
