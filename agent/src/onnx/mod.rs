//! A policy's networks as ONNX files (docs/onnx.md): `representation.onnx` (h),
//! `dynamics.onnx` (g) and `prediction.onnx` (f), opset 18, the batch dimension dynamic,
//! inputs and outputs named and described here and in `policy.json`.
//!
//! `export` writes them (burn); `read` loads their weights into the burn-free runtime.

use crate::arch::{IoSpec, NetConfig};
use serde::{Deserialize, Serialize};

#[cfg(feature = "burn")]
mod export;
mod proto;
mod read;

#[cfg(feature = "burn")]
pub use export::{export, reference};
pub use read::load;

/// The operator set of the files.
pub const OPSET: u32 = 18;

/// One dimension of an input or output: fixed, or named (`batch`, dynamic).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq, Eq)]
#[serde(untagged)]
pub enum Dim {
    /// A fixed size.
    Fixed(usize),
    /// A dynamic size, by name.
    Named(String),
}

/// An input or output of one file.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct OnnxTensor {
    /// Its name in the graph.
    pub name: String,
    /// float32, of this shape.
    pub shape: Vec<Dim>,
    /// What it holds.
    pub description: String,
}

/// One ONNX file of a policy folder.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct OnnxFile {
    /// The file's name in the policy folder.
    pub file: String,
    /// The MuZero function it computes (`h`, `g`, `f`).
    pub function: String,
    /// Inputs, in order.
    pub inputs: Vec<OnnxTensor>,
    /// Outputs, in order.
    pub outputs: Vec<OnnxTensor>,
}

/// The `onnx` section of `policy.json`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct OnnxSpec {
    /// ONNX operator set.
    pub opset: u32,
    /// The three files.
    pub files: Vec<OnnxFile>,
}

fn t(name: &str, shape: Vec<Dim>, description: &str) -> OnnxTensor {
    OnnxTensor { name: name.into(), shape, description: description.into() }
}

/// What the three files take and give, for a network `cfg` on observations `io`.
pub fn spec(cfg: &NetConfig, io: &IoSpec) -> OnnxSpec {
    let b = || Dim::Named("batch".into());
    let latent = || vec![b(), Dim::Fixed(cfg.latent)];
    let planes = cfg.input_planes(io);
    let (v, r) = (2 * cfg.value_support + 1, 2 * cfg.reward_support + 1);
    let lat = "latent state, each row min–max scaled to [0, 1]";
    OnnxSpec {
        opset: OPSET,
        files: vec![
            OnnxFile {
                file: "representation.onnx".into(),
                function: "h".into(),
                inputs: vec![t(
                    "observation",
                    vec![b(), Dim::Fixed(planes), Dim::Fixed(io.height), Dim::Fixed(io.width)],
                    "the player's stacked input: the last `net.frames` observations (io.channels planes each) and one action plane per frame",
                )],
                outputs: vec![t("latent", latent(), lat)],
            },
            OnnxFile {
                file: "dynamics.onnx".into(),
                function: "g".into(),
                inputs: vec![
                    t("latent", latent(), lat),
                    t("action", vec![b(), Dim::Fixed(io.actions)], "the action, one-hot"),
                ],
                outputs: vec![
                    t("next_latent", latent(), lat),
                    t(
                        "reward_logits",
                        vec![b(), Dim::Fixed(r)],
                        "logits over the reward support −net.reward_support … +net.reward_support (MuZero appendix F: h(x) = sign(x)(√(|x|+1) − 1) + 0.001 x)",
                    ),
                ],
            },
            OnnxFile {
                file: "prediction.onnx".into(),
                function: "f".into(),
                inputs: vec![t("latent", latent(), lat)],
                outputs: vec![
                    t(
                        "policy_logits",
                        vec![b(), Dim::Fixed(io.actions)],
                        "logits of the policy over the actions",
                    ),
                    t(
                        "value_logits",
                        vec![b(), Dim::Fixed(v)],
                        "logits over the value support −net.value_support … +net.value_support (as the reward's)",
                    ),
                ],
            },
        ],
    }
}
