//! A policy's networks as ONNX files (docs/onnx.md): `representation.onnx` (h),
//! `dynamics.onnx` (g) and `prediction.onnx` (f), opset 18, the batch dimension dynamic,
//! inputs and outputs named and described here and in `policy.json`.
//!
//! The graphs come from burn's own exporter (burn-onnx, forward capture) run on the forms of
//! h, g and f that it can lower (`MuZeroNet::represent_onnx` and its kin); the files' input
//! and output names are then set on the protobuf (onnx-ir's ONNX messages).

use crate::net::{IoSpec, MuZeroNet, NetConfig};
use burn::tensor::{Device, Tensor};
use burn_onnx::export::{AxisSpec, InputSpec, OnnxExporter};
use onnx_ir::{Message, ModelProto};
use serde::{Deserialize, Serialize};
use std::path::Path;
use sylva_core::error::{Error, Result};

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

/// Export h, g and f of `net` (network `cfg`, observations `io`) into `dir`, returning the
/// section `policy.json` records.
pub fn export(net: &MuZeroNet, cfg: &NetConfig, io: &IoSpec, dir: &Path) -> Result<OnnxSpec> {
    let spec = spec(cfg, io);
    let device = Device::flex();
    let planes = cfg.input_planes(io);
    let batch = || InputSpec::new([AxisSpec::dynamic("batch"), AxisSpec::Static]);
    let failed =
        |what: &str, e: burn_onnx::export::ExportError| Error::input(format!("exporting {what}: {e}"));
    let obs = |n: usize| Tensor::<4>::zeros([n, planes, io.height, io.width], &device);
    let lat = |n: usize| Tensor::<2>::zeros([n, cfg.latent], &device);
    let act = |n: usize| Tensor::<2>::zeros([n, io.actions], &device);
    let exporter = OnnxExporter::new();
    let h = exporter
        .export_dynamic(
            net,
            obs(2),
            obs(3),
            &[InputSpec::new([
                AxisSpec::dynamic("batch"),
                AxisSpec::Static,
                AxisSpec::Static,
                AxisSpec::Static,
            ])],
            MuZeroNet::represent_onnx,
        )
        .map_err(|e| failed("h", e))?;
    let g = exporter
        .export_dynamic(
            net,
            (lat(2), act(2)),
            (lat(3), act(3)),
            &[batch(), batch()],
            MuZeroNet::dynamics_onnx,
        )
        .map_err(|e| failed("g", e))?;
    let f = exporter
        .export_dynamic(net, lat(2), lat(3), &[batch()], MuZeroNet::predict_onnx)
        .map_err(|e| failed("f", e))?;
    for (bytes, file) in [h.into_bytes(), g.into_bytes(), f.into_bytes()].iter().zip(&spec.files) {
        let named = name(bytes, file)?;
        let path = dir.join(&file.file);
        sylva_core::out::write_atomic(&path, |w| std::io::Write::write_all(w, &named))?;
    }
    Ok(spec)
}

/// The exporter's model with its graph inputs and outputs renamed and described as `file`
/// says (by position), the weights it does not use dropped, and sylva as its producer.
fn name(bytes: &[u8], file: &OnnxFile) -> Result<Vec<u8>> {
    let bad = |e: String| Error::input(format!("{}: {e}", file.file));
    let mut m = ModelProto::parse_from_bytes(bytes).map_err(|e| bad(e.to_string()))?;
    m.producer_name = "sylva".into();
    m.producer_version = env!("CARGO_PKG_VERSION").into();
    m.doc_string = format!("sylva MuZero {}: {}", file.function, file.file);
    let g = m.graph.mut_or_insert_default();
    if g.input.len() != file.inputs.len() || g.output.len() != file.outputs.len() {
        return Err(bad(format!(
            "the exporter gave {} inputs and {} outputs, expected {} and {}",
            g.input.len(),
            g.output.len(),
            file.inputs.len(),
            file.outputs.len()
        )));
    }
    let mut renames = Vec::new();
    for (v, want) in
        g.input.iter_mut().chain(g.output.iter_mut()).zip(file.inputs.iter().chain(&file.outputs))
    {
        renames.push((v.name.clone(), want.name.clone()));
        v.name = want.name.clone();
        v.doc_string = want.description.clone();
    }
    for v in g.value_info.iter_mut() {
        if let Some((_, new)) = renames.iter().find(|(old, _)| *old == v.name) {
            v.name = new.clone();
        }
    }
    for n in g.node.iter_mut() {
        for s in n.input.iter_mut().chain(n.output.iter_mut()) {
            if let Some((_, new)) = renames.iter().find(|(old, _)| old == s) {
                *s = new.clone();
            }
        }
    }
    // The exporter embeds every parameter of the module; each file keeps those its nodes read.
    let used: std::collections::HashSet<String> =
        g.node.iter().flat_map(|n| n.input.iter().cloned()).collect();
    g.initializer.retain(|t| used.contains(&t.name));
    g.name = file.function.clone();
    m.write_to_bytes().map_err(|e| bad(e.to_string()))
}
