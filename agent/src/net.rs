//! The MuZero networks in burn (flex CPU backend; autodiff for training):
//! representation h — a strided conv encoder over the last `frames` observations plus one
//! action plane per frame, downsampling early, then a dense layer to a vector latent; dynamics
//! g — a residual-free MLP on [s, one_hot(a)] with a reward head; prediction f — an MLP with
//! policy and value heads. Latents are min–max scaled to [0, 1]; value and reward heads are
//! categorical over `support::Support` (MuZero appendices F and G).
//!
//! The vector part (g and f) has the exact layout of `dense::Heads`, which the search uses for
//! inference (`MuZeroNet::heads`).

use crate::arch::{IoSpec, NetConfig};
use crate::dense::{Dense, Heads};
use crate::support::Support;
use burn::module::{Module, Param};
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{Linear, LinearConfig};
/// The device the networks run on (`Device::flex()`), for callers without burn of their own.
pub use burn::tensor::Device;
use burn::tensor::activation::relu;
use burn::tensor::{Tensor, TensorData};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use sylva_core::error::Result;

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
