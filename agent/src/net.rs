//! The MuZero networks in burn (flex CPU backend; autodiff for training):
//! representation h — a strided conv encoder over the last `frames` observations plus one
//! action plane per frame, downsampling early, then a dense layer to a vector latent; dynamics
//! g — a residual-free MLP on [s, one_hot(a)] with a reward head; prediction f — an MLP with
//! policy and value heads. Latents are min–max scaled to [0, 1]; value and reward heads are
//! categorical over `support::Support` (MuZero appendices F and G).
//!
//! The vector part (g and f) has the exact layout of `dense::Heads`, which the search uses for
//! inference (`MuZeroNet::heads`).

use crate::dense::{Dense, Heads};
use crate::support::Support;
use burn::module::{Module, Param};
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{Linear, LinearConfig};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor, TensorData};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use sylva_core::Validate;
use sylva_core::error::{Error, Result, check_range};

/// Network sizes (the `[net]` table of a training config).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct NetConfig {
    /// Observations stacked (the current one and `frames − 1` before it).
    pub frames: usize,
    /// Conv layers of h: (out channels, kernel = stride). Non-overlapping patches downsample
    /// early: 60 × 60 → 15 × 15 → 5 × 5 with the default [[16, 4], [32, 3]].
    pub conv: Vec<[usize; 2]>,
    /// Latent (hidden state) width.
    pub latent: usize,
    /// Width of the dynamics and prediction MLPs' hidden layer.
    pub units: usize,
    /// Categorical supports: −size..=size on the h-transformed scale.
    pub value_support: usize,
    /// Size S of the reward head's support −S..=S (2S + 1 bins).
    pub reward_support: usize,
}

impl Default for NetConfig {
    fn default() -> Self {
        NetConfig {
            frames: 4,
            conv: vec![[16, 4], [32, 3]],
            latent: 64,
            units: 64,
            value_support: 20,
            reward_support: 10,
        }
    }
}

impl Validate for NetConfig {
    fn validate(&self, file: &str) -> Result<()> {
        check_range(file, "net.frames", self.frames, 1, 64)?;
        check_range(file, "net.latent", self.latent, 1, 4096)?;
        check_range(file, "net.units", self.units, 1, 4096)?;
        check_range(file, "net.value_support", self.value_support, 1, 1000)?;
        check_range(file, "net.reward_support", self.reward_support, 1, 1000)?;
        if self.conv.len() > 4 {
            return Err(Error::input(format!(
                "{file}: `net.conv` has {} layers (allowed 0 ..= 4)",
                self.conv.len()
            )));
        }
        for (i, [c, k]) in self.conv.iter().enumerate() {
            check_range(file, &format!("net.conv[{i}] channels"), *c, 1, 512)?;
            check_range(file, &format!("net.conv[{i}] kernel"), *k, 1, 16)?;
        }
        Ok(())
    }
}

/// What the network sees: `channels` observation channels on `height × width` and `actions`.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq)]
pub struct IoSpec {
    /// Channels C of one observation (SPEC §10: heatmap, occupancy, robot and the options).
    pub channels: usize,
    /// Rows H of the observation grid (ground cells).
    pub height: usize,
    /// Columns W of the observation grid (ground cells).
    pub width: usize,
    /// Number of discrete actions (9 in SPEC §10's tasks).
    pub actions: usize,
}

impl NetConfig {
    /// Input planes of h: the stacked observations and one action plane per frame.
    pub fn input_planes(&self, io: &IoSpec) -> usize {
        self.frames * (io.channels + 1)
    }

    /// The number of weights and biases of the network for `io` (what `MuZeroNet::new`
    /// allocates), saturating: to check a declared network against its weights file before
    /// building it.
    pub fn parameters(&self, io: &IoSpec) -> u64 {
        let m = |a: u64, b: u64| a.saturating_mul(b);
        let lin = |i: u64, o: u64| m(i, o).saturating_add(o);
        let mut total = 0u64;
        let (mut cin, mut h, mut w) = (self.input_planes(io) as u64, io.height as u64, io.width as u64);
        for [ch, k] in &self.conv {
            let (ch, k) = (*ch as u64, (*k as u64).max(1));
            total = total.saturating_add(m(m(ch, cin), k * k)).saturating_add(ch);
            (cin, h, w) = (ch, h / k, w / k);
        }
        let (l, u, a) = (self.latent as u64, self.units as u64, io.actions as u64);
        let (v, r) = (2 * self.value_support as u64 + 1, 2 * self.reward_support as u64 + 1);
        [lin(m(m(cin, h), w), l), lin(l + a, u), lin(u, l), lin(u, r), lin(l, u), lin(u, a), lin(u, v)]
            .into_iter()
            .fold(total, u64::saturating_add)
    }

    /// Spatial size after the conv stack (valid convolutions, stride = kernel).
    pub fn encoded(&self, io: &IoSpec) -> Result<[usize; 3]> {
        let (mut c, mut h, mut w) = (self.input_planes(io), io.height, io.width);
        for (i, [ch, k]) in self.conv.iter().enumerate() {
            if h < *k || w < *k {
                return Err(Error::input(format!(
                    "net.conv[{i}]: kernel {k} does not fit the {h} × {w} map left by the layers before"
                )));
            }
            (c, h, w) = (*ch, (h - k) / k + 1, (w - k) / k + 1);
        }
        Ok([c, h, w])
    }
}

/// h, g and f.
#[derive(Module, Debug)]
pub struct MuZeroNet {
    convs: Vec<Conv2d>,
    repr_out: Linear,
    dyn1: Linear,
    dyn2: Linear,
    reward: Linear,
    pred1: Linear,
    policy: Linear,
    value: Linear,
}

/// Outputs of f (logits, not probabilities).
pub struct Prediction {
    /// Policy logits [N, actions].
    pub policy: Tensor<2>,
    /// Value logits over the value support [N, 2·value_support + 1].
    pub value: Tensor<2>,
}

/// Min–max scale each row of a batch of latents to [0, 1].
pub fn scale_latent(s: Tensor<2>) -> Tensor<2> {
    let lo = s.clone().min_dim(1);
    let hi = s.clone().max_dim(1);
    (s - lo.clone()) / (hi - lo).clamp_min(1e-5)
}

/// `scale_latent` with the operations burn's ONNX exporter lowers (`MuZeroNet::represent_onnx`).
fn scale_latent_onnx(s: Tensor<2>) -> Tensor<2> {
    let lo = s.clone().min_dim_with_indices(1).0;
    let hi = s.clone().max_dim_with_indices(1).0;
    (s - lo.clone()) / (relu(hi - lo - 1e-5) + 1e-5)
}

impl MuZeroNet {
    /// Fresh weights: burn's default scheme (uniform ±1/√fan_in for weights and biases), drawn
    /// from `rng` — burn's own generator is one per process, so concurrent runs would share it.
    pub fn new(cfg: &NetConfig, io: &IoSpec, device: &Device, rng: &mut ChaCha8Rng) -> Result<Self> {
        let [c, h, w] = cfg.encoded(io)?;
        let mut uniform = |n: usize, fan_in: usize| -> Vec<f32> {
            let k = 1.0 / (fan_in as f32).sqrt();
            (0..n).map(|_| rng.random_range(-k..k)).collect()
        };
        let mut convs = Vec::new();
        let mut cin = cfg.input_planes(io);
        for [ch, k] in &cfg.conv {
            let mut conv = Conv2dConfig::new([cin, *ch], [*k, *k]).with_stride([*k, *k]).init(device);
            let fan_in = cin * k * k;
            let wv = uniform(ch * fan_in, fan_in);
            conv.weight =
                Param::from_tensor(Tensor::from_data(TensorData::new(wv, [*ch, cin, *k, *k]), device));
            conv.bias = Some(Param::from_tensor(Tensor::from_data(
                TensorData::new(uniform(*ch, fan_in), [*ch]),
                device,
            )));
            convs.push(conv);
            cin = *ch;
        }
        let (v_bins, r_bins) = (2 * cfg.value_support + 1, 2 * cfg.reward_support + 1);
        let mut lin = |i: usize, o: usize| {
            let mut l = LinearConfig::new(i, o).init(device);
            l.weight =
                Param::from_tensor(Tensor::from_data(TensorData::new(uniform(i * o, i), [i, o]), device));
            l.bias = Some(Param::from_tensor(Tensor::from_data(TensorData::new(uniform(o, i), [o]), device)));
            l
        };
        Ok(MuZeroNet {
            convs,
            repr_out: lin(c * h * w, cfg.latent),
            dyn1: lin(cfg.latent + io.actions, cfg.units),
            dyn2: lin(cfg.units, cfg.latent),
            reward: lin(cfg.units, r_bins),
            pred1: lin(cfg.latent, cfg.units),
            policy: lin(cfg.units, io.actions),
            value: lin(cfg.units, v_bins),
        })
    }

    /// h: [N, planes, H, W] → scaled latent [N, latent].
    pub fn represent(&self, x: Tensor<4>) -> Tensor<2> {
        let mut x = x;
        for c in &self.convs {
            x = relu(c.forward(x));
        }
        scale_latent(self.repr_out.forward(x.flatten::<2>(1, 3)))
    }

    /// g: (latent [N, L], one-hot actions [N, A]) → (scaled next latent, reward logits).
    pub fn dynamics(&self, s: Tensor<2>, a: Tensor<2>) -> (Tensor<2>, Tensor<2>) {
        let x = relu(self.dyn1.forward(Tensor::cat(vec![s, a], 1)));
        (scale_latent(self.dyn2.forward(x.clone())), self.reward.forward(x))
    }

    /// f: latent → (policy logits, value logits).
    pub fn predict(&self, s: Tensor<2>) -> Prediction {
        let y = relu(self.pred1.forward(s));
        Prediction { policy: self.policy.forward(y.clone()), value: self.value.forward(y) }
    }

    /// h, g and f as the ONNX files hold them (`crate::onnx`): the same functions spelled with
    /// the operations burn's exporter lowers — a row's min and max by the reductions that
    /// also return indices, and max(d, 10⁻⁵) as relu(d − 10⁻⁵) + 10⁻⁵ (equal to within a
    /// rounding of d). Tests hold them to the training forms within 10⁻⁶.
    pub fn represent_onnx(&self, x: Tensor<4>) -> Tensor<2> {
        let mut x = x;
        for c in &self.convs {
            x = relu(c.forward(x));
        }
        scale_latent_onnx(self.repr_out.forward(x.flatten::<2>(1, 3)))
    }

    /// g of `represent_onnx`'s kind: (latent, one-hot action) → (next latent, reward logits).
    pub fn dynamics_onnx(&self, (s, a): (Tensor<2>, Tensor<2>)) -> (Tensor<2>, Tensor<2>) {
        let x = relu(self.dyn1.forward(Tensor::cat(vec![s, a], 1)));
        (scale_latent_onnx(self.dyn2.forward(x.clone())), self.reward.forward(x))
    }

    /// f of `represent_onnx`'s kind: latent → (policy logits, value logits).
    pub fn predict_onnx(&self, s: Tensor<2>) -> (Tensor<2>, Tensor<2>) {
        let p = self.predict(s);
        (p.policy, p.value)
    }

    /// Every parameter, in a fixed order (convs, then the dense layers): for comparisons.
    pub fn flat_weights(&self) -> Vec<f32> {
        let mut v = Vec::new();
        for c in &self.convs {
            v.extend(to_vec(c.weight.val()));
            if let Some(b) = &c.bias {
                v.extend(to_vec(b.val()));
            }
        }
        for l in
            [&self.repr_out, &self.dyn1, &self.dyn2, &self.reward, &self.pred1, &self.policy, &self.value]
        {
            let d = dense(l);
            v.extend(d.w);
            v.extend(d.b);
        }
        v
    }

    /// g and f as dense layers for the search (weights copied).
    pub fn heads(&self, cfg: &NetConfig, actions: usize) -> Heads {
        Heads::new(
            actions,
            Support::new(cfg.value_support),
            dense(&self.dyn1),
            dense(&self.dyn2),
            dense(&self.reward),
            dense(&self.pred1),
            dense(&self.policy),
            dense(&self.value),
        )
        .with_reward_support(Support::new(cfg.reward_support))
    }
}

/// A burn `Linear` (row layout: weight [in, out]) as a `Dense`.
pub fn dense(l: &Linear) -> Dense {
    let w = l.weight.val();
    let [inp, out] = w.dims();
    let b = match &l.bias {
        Some(b) => to_vec(b.val()),
        None => vec![0.0; out],
    };
    Dense { inp, out, w: to_vec(w), b }
}

/// A tensor's values, row-major.
pub fn to_vec<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().convert::<f32>().as_slice::<f32>().expect("f32 data").to_vec()
}

/// A [rows, cols] tensor from row-major values.
pub fn tensor2(v: Vec<f32>, rows: usize, cols: usize, device: &Device) -> Tensor<2> {
    Tensor::from_data(TensorData::new(v, [rows, cols]), device)
}

/// A [n, c, h, w] tensor from row-major values.
pub fn tensor4(v: Vec<f32>, shape: [usize; 4], device: &Device) -> Tensor<4> {
    Tensor::from_data(TensorData::new(v, shape), device)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn parameters_counts_what_new_allocates() {
        let io = IoSpec { channels: 5, height: 24, width: 20, actions: 9 };
        let device = Device::flex();
        for conv in [vec![], vec![[8, 4]], vec![[8, 4], [16, 3]]] {
            let cfg = NetConfig { conv, ..NetConfig::default() };
            let net = MuZeroNet::new(&cfg, &io, &device, &mut ChaCha8Rng::seed_from_u64(1)).unwrap();
            assert_eq!(cfg.parameters(&io), net.flat_weights().len() as u64, "{:?}", cfg.conv);
        }
        let huge = IoSpec { channels: 64, height: 1 << 20, width: 1 << 20, actions: 9 };
        assert!(NetConfig::default().parameters(&huge) > 1 << 40);
    }
}
