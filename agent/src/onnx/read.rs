//! Loading a policy folder's ONNX files into the burn-free runtime: the weights of h, g and f
//! onto the dense path (`conv::ConvEncoder`, `dense::Heads`).
//!
//! The runtime computes sylva's own architecture (the one `policy.json`'s `net` declares); it
//! is not a general ONNX interpreter. So it checks that each file holds that architecture —
//! the inputs and outputs `policy.json` names, with their shapes; only the operators the
//! exporter writes; one Conv per conv layer with stride = kernel, no padding, no dilation, one
//! group; one MatMul per dense layer; every weight of the declared shape — and refuses a file
//! that does not, naming the file and what differs.

use super::proto::{self, FLOAT};
use super::{Dim, OnnxFile, OnnxTensor};
use crate::conv::{ConvEncoder, PatchConv};
use crate::dense::{Dense, Heads, SearchModel};
use crate::exported::PolicySpec;
use crate::support::Support;
use prost::Message;
use std::collections::HashMap;
use std::path::Path;
use sylva_core::error::{Error, Result};

/// The operators of the exported graphs: the layers' own and the shape arithmetic around them.
const OPERATORS: [&str; 11] =
    ["Conv", "Relu", "MatMul", "Add", "Sub", "Div", "TopK", "Reshape", "Shape", "Gather", "Concat"];

/// One decoded file: its weights by name.
struct File<'a> {
    path: String,
    weights: HashMap<&'a str, &'a proto::Tensor>,
}

impl<'a> File<'a> {
    fn of(dir: &Path, graph: &'a proto::Graph, f: &OnnxFile) -> Self {
        File {
            path: dir.join(&f.file).display().to_string(),
            weights: graph.initializer.iter().map(|t| (t.name.as_str(), t)).collect(),
        }
    }

    /// Weight `name` of shape `dims`, as f32 values.
    fn weight(&self, name: &str, dims: &[usize]) -> Result<Vec<f32>> {
        let t = self.weights.get(name).ok_or_else(|| {
            Error::input(format!("{}: no weight `{name}` (policy.json's network has it)", self.path))
        })?;
        let shape: Vec<i64> = dims.iter().map(|&d| d as i64).collect();
        if t.dims != shape || t.data_type != FLOAT {
            return Err(Error::input(format!(
                "{}: weight `{name}` is {:?} of ONNX type {}, policy.json's network needs {shape:?} float32",
                self.path, t.dims, t.data_type
            )));
        }
        let n: usize = dims.iter().product();
        let values: Vec<f32> = if t.raw_data.is_empty() {
            t.float_data.clone()
        } else {
            t.raw_data.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect()
        };
        if values.len() != n || values.iter().any(|v| !v.is_finite()) {
            return Err(Error::input(format!(
                "{}: weight `{name}` holds {} values ({} expected, all finite)",
                self.path,
                values.len(),
                n
            )));
        }
        Ok(values)
    }

    /// Dense layer `name` (`name.weight` [inp, out], `name.bias` [out]).
    fn dense(&self, name: &str, inp: usize, out: usize) -> Result<Dense> {
        Ok(Dense {
            inp,
            out,
            w: self.weight(&format!("{name}.weight"), &[inp, out])?,
            b: self.weight(&format!("{name}.bias"), &[out])?,
        })
    }
}

/// Read and check one file against its entry `want` of `policy.json`; `matmuls` and `convs`
/// are the dense and conv layers it must hold.
fn decode(
    dir: &Path,
    want: &OnnxFile,
    opset: u32,
    convs: &[[usize; 2]],
    matmuls: usize,
) -> Result<proto::Graph> {
    let p = dir.join(&want.file);
    let path = p.display().to_string();
    let bytes = std::fs::read(&p).map_err(|e| Error::user_io(&p, e))?;
    let model = proto::Model::decode(bytes.as_slice())
        .map_err(|e| Error::input(format!("{path}: not an ONNX model ({e})")))?;
    let bad = |what: String| Error::input(format!("{path}: {what}"));
    let version = model.opset_import.iter().find(|o| o.domain.is_empty() || o.domain == "ai.onnx");
    if version.map(|o| o.version) != Some(opset as i64) {
        return Err(bad(format!("operator set {:?}, policy.json says {opset}", version.map(|o| o.version))));
    }
    let graph = model.graph.ok_or_else(|| bad("no graph".into()))?;
    check_values(&graph.input, &want.inputs, "inputs").map_err(&bad)?;
    check_values(&graph.output, &want.outputs, "outputs").map_err(&bad)?;
    let mut conv_nodes = Vec::new();
    let mut n_matmul = 0;
    for n in &graph.node {
        if !(n.domain.is_empty() || n.domain == "ai.onnx") || !OPERATORS.contains(&n.op_type.as_str()) {
            return Err(bad(format!(
                "operator {}{} is not one of the network's ({})",
                if n.domain.is_empty() { String::new() } else { format!("{}.", n.domain) },
                n.op_type,
                OPERATORS.join(", ")
            )));
        }
        match n.op_type.as_str() {
            "Conv" => conv_nodes.push(n),
            "MatMul" => n_matmul += 1,
            _ => {}
        }
    }
    if conv_nodes.len() != convs.len() || n_matmul != matmuls {
        return Err(bad(format!(
            "{} Conv and {n_matmul} MatMul nodes, policy.json's network has {} conv and {matmuls} dense layers",
            conv_nodes.len(),
            convs.len()
        )));
    }
    for (i, (n, [_, k])) in conv_nodes.iter().zip(convs).enumerate() {
        let attr = |name: &str| n.attribute.iter().find(|a| a.name == name);
        let ints = |name: &str, default: Vec<i64>| attr(name).map(|a| a.ints.clone()).unwrap_or(default);
        let k = *k as i64;
        let ok = ints("strides", vec![1, 1]) == [k, k]
            && ints("pads", vec![0; 4]).iter().all(|&p| p == 0)
            && ints("dilations", vec![1, 1]) == [1, 1]
            && attr("group").map_or(1, |a| a.i) == 1
            && attr("auto_pad").is_none()
            && n.input.get(1).map(String::as_str) == Some(format!("convs.{i}.weight").as_str());
        if !ok {
            return Err(bad(format!(
                "Conv node {i} is not conv {i} of policy.json's network (weights convs.{i}.weight, stride = kernel = {k}, no padding, dilation 1, one group)"
            )));
        }
    }
    Ok(graph)
}

/// The graph's inputs or outputs against `policy.json`'s: names, float32, shapes.
fn check_values(
    got: &[proto::ValueInfo],
    want: &[OnnxTensor],
    what: &str,
) -> std::result::Result<(), String> {
    let names = |v: Vec<&str>| v.join(", ");
    if got.len() != want.len() || got.iter().zip(want).any(|(g, w)| g.name != w.name) {
        return Err(format!(
            "{what} [{}], policy.json says [{}]",
            names(got.iter().map(|g| g.name.as_str()).collect()),
            names(want.iter().map(|w| w.name.as_str()).collect())
        ));
    }
    for (g, w) in got.iter().zip(want) {
        let t = g.r#type.as_ref().and_then(|t| t.tensor_type.as_ref());
        let dims: Option<Vec<Dim>> = t.and_then(|t| t.shape.as_ref()).map(|s| {
            s.dim
                .iter()
                .map(|d| match (&d.dim_value, &d.dim_param) {
                    (Some(v), _) => Dim::Fixed(*v as usize),
                    (None, Some(p)) => Dim::Named(p.clone()),
                    (None, None) => Dim::Named(String::new()),
                })
                .collect()
        });
        // A dynamic dimension may carry any name; a fixed one must be the declared size.
        let fits = |d: &Vec<Dim>| {
            d.len() == w.shape.len()
                && d.iter().zip(&w.shape).all(|(a, b)| match (a, b) {
                    (Dim::Fixed(x), Dim::Fixed(y)) => x == y,
                    (Dim::Named(_), Dim::Named(_)) => true,
                    _ => false,
                })
        };
        if t.map(|t| t.elem_type) != Some(FLOAT) || !dims.as_ref().is_some_and(fits) {
            return Err(format!(
                "{what}: `{}` is {:?} of ONNX type {:?}, policy.json says {:?} float32",
                g.name,
                dims,
                t.map(|t| t.elem_type),
                w.shape
            ));
        }
    }
    Ok(())
}

/// The search model of policy folder `dir` (its `policy.json` is `spec`) from its ONNX files,
/// without burn: h on `ConvEncoder`, g and f on `Heads`.
pub fn load(dir: &Path, spec: &PolicySpec) -> Result<SearchModel<ConvEncoder>> {
    let json = dir.join("policy.json").display().to_string();
    let onnx = spec.onnx.as_ref().ok_or_else(|| {
        Error::input(format!(
            "{json}: no `onnx` section, the folder has no ONNX files (add them: sylva export --onnx {})",
            dir.display()
        ))
    })?;
    let (net, io) = (&spec.net, &spec.io);
    let expected = super::spec(net, io);
    if onnx.opset != expected.opset || onnx.files.len() != expected.files.len() {
        return Err(Error::input(format!(
            "{json}: `onnx` lists {} files at opset {}, this sylva reads {} at opset {}",
            onnx.files.len(),
            onnx.opset,
            expected.files.len(),
            expected.opset
        )));
    }
    for (got, want) in onnx.files.iter().zip(&expected.files) {
        if got.file != want.file
            || got.function != want.function
            || got.inputs.iter().zip(&want.inputs).any(|(a, b)| a.name != b.name || a.shape != b.shape)
            || got.outputs.iter().zip(&want.outputs).any(|(a, b)| a.name != b.name || a.shape != b.shape)
            || got.inputs.len() != want.inputs.len()
            || got.outputs.len() != want.outputs.len()
        {
            return Err(Error::input(format!(
                "{json}: `onnx` entry {} does not describe {} of the network in `net` and `io`",
                got.file, want.file
            )));
        }
    }
    let [h_file, g_file, f_file] = [0, 1, 2].map(|i| &onnx.files[i]);
    let h_graph = decode(dir, h_file, onnx.opset, &net.conv, 1)?;
    let g_graph = decode(dir, g_file, onnx.opset, &[], 3)?;
    let f_graph = decode(dir, f_file, onnx.opset, &[], 3)?;
    let (h, g, f) =
        (File::of(dir, &h_graph, h_file), File::of(dir, &g_graph, g_file), File::of(dir, &f_graph, f_file));
    let planes = net.input_planes(io);
    let mut convs = Vec::new();
    let mut cin = planes;
    for (i, [ch, k]) in net.conv.iter().enumerate() {
        let w = h.weight(&format!("convs.{i}.weight"), &[*ch, cin, *k, *k])?;
        let b = h.weight(&format!("convs.{i}.bias"), &[*ch])?;
        convs.push(PatchConv::from_weights(cin, *k, &w, &b));
        cin = *ch;
    }
    let [c, eh, ew] = net.encoded(io)?;
    let out = h.dense("repr_out", c * eh * ew, net.latent)?;
    let encoder = ConvEncoder::new([planes, io.height, io.width], convs, out)
        .map_err(|e| Error::input(format!("{}: {e}", h.path)))?;
    let (l, u, a) = (net.latent, net.units, io.actions);
    let (v, r) = (2 * net.value_support + 1, 2 * net.reward_support + 1);
    let heads = Heads::new(
        a,
        Support::new(net.value_support),
        g.dense("dyn1", l + a, u)?,
        g.dense("dyn2", u, l)?,
        g.dense("reward", u, r)?,
        f.dense("pred1", l, u)?,
        f.dense("policy", u, a)?,
        f.dense("value", u, v)?,
    )
    .with_reward_support(Support::new(net.reward_support));
    Ok(SearchModel { encoder, heads })
}
