//! Writing the ONNX files: burn's own exporter (burn-onnx, forward capture) run on the forms of
//! h, g and f that it can lower (`MuZeroNet::represent_onnx` and its kin); the files' input and
//! output names are then set on the protobuf (onnx-ir's ONNX messages, which keep every field).

use super::{OnnxFile, OnnxSpec, spec};
use crate::arch::{IoSpec, NetConfig};
use crate::net::MuZeroNet;
use burn::tensor::{Device, Tensor};
use burn_onnx::export::{AxisSpec, InputSpec, OnnxExporter};
use onnx_ir::{Message, ModelProto};
use std::path::Path;
use sylva_core::error::{Error, Result};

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

/// What the three files must compute, by burn's training forms of h, g and f: on `n` stacked
/// inputs `obs` and one action each, the latents h(obs), g's next latents and reward logits on
/// them, f's policy and value logits on both the latents and the next latents. The names are
/// the files' output names (`next_` before f's on the next latents).
pub fn reference(
    net: &MuZeroNet,
    cfg: &NetConfig,
    io: &IoSpec,
    obs: &[f32],
    actions: &[u8],
) -> Vec<(String, Vec<f32>)> {
    use crate::net::{tensor2, tensor4, to_vec};
    let device = Device::flex();
    let n = actions.len();
    let planes = cfg.input_planes(io);
    let latent = net.represent(tensor4(
        obs[..n * planes * io.height * io.width].to_vec(),
        [n, planes, io.height, io.width],
        &device,
    ));
    let mut onehot = vec![0.0; n * io.actions];
    for (r, &a) in actions.iter().enumerate() {
        onehot[r * io.actions + a as usize] = 1.0;
    }
    let (next, reward) = net.dynamics(latent.clone(), tensor2(onehot, n, io.actions, &device));
    let p = net.predict(latent.clone());
    let q = net.predict(next.clone());
    [
        ("latent", latent),
        ("next_latent", next),
        ("reward_logits", reward),
        ("policy_logits", p.policy),
        ("value_logits", p.value),
        ("next_policy_logits", q.policy),
        ("next_value_logits", q.value),
    ]
    .into_iter()
    .map(|(k, t)| (k.to_string(), to_vec(t)))
    .collect()
}
