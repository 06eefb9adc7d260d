//! The representation h without burn: the conv stack of `net::MuZeroNet` (valid convolutions
//! whose stride equals their kernel, each followed by ReLU), the dense layer to the latent and
//! its min–max scaling, on flat f32 rows. A conv whose stride is its kernel reads each input
//! cell once, so gathering its patches is a permutation and the conv one matrix product on the
//! dense path's kernel (`dense::Dense`): patches × (C·k·k) times (C·k·k) × C_out.

use crate::dense::{Dense, Encoder, scale_rows};
use rayon::prelude::*;

/// One conv layer: `cin` → `cout` channels, kernel = stride = `k`, no padding.
#[derive(Clone, Debug, PartialEq)]
pub struct PatchConv {
    /// Input channels.
    pub cin: usize,
    /// Kernel size and stride.
    pub k: usize,
    /// The kernel as a dense layer: input (c, ky, kx) of one patch, output the channels.
    pub dense: Dense,
}

impl PatchConv {
    /// From ONNX/burn weights `w` [cout, cin, k, k] and biases `b` [cout].
    pub fn from_weights(cin: usize, k: usize, w: &[f32], b: &[f32]) -> Self {
        let (cout, inp) = (b.len(), cin * k * k);
        assert_eq!(w.len(), cout * inp, "conv weights");
        let mut t = vec![0.0; inp * cout];
        for co in 0..cout {
            for i in 0..inp {
                t[i * cout + co] = w[co * inp + i];
            }
        }
        PatchConv { cin, k, dense: Dense { inp, out: cout, w: t, b: b.to_vec() } }
    }

    /// Output channels.
    pub fn cout(&self) -> usize {
        self.dense.out
    }

    /// relu(conv(x)) for one input `x` [cin, h, w] into `y` [cout, h / k, w / k] (the cells a
    /// full patch does not cover are not read, as a valid convolution leaves them);
    /// `patches` and `cols` are scratch.
    fn forward(&self, x: &[f32], [h, w]: [usize; 2], y: &mut Vec<f32>, sc: &mut ConvScratch) {
        let (k, cin, cout) = (self.k, self.cin, self.cout());
        let (oh, ow) = (h / k, w / k);
        let (n, inp) = (oh * ow, cin * k * k);
        sc.patches.resize(n * inp, 0.0);
        for oy in 0..oh {
            for ox in 0..ow {
                let row = &mut sc.patches[(oy * ow + ox) * inp..(oy * ow + ox + 1) * inp];
                for c in 0..cin {
                    for ky in 0..k {
                        let src = c * h * w + (oy * k + ky) * w + ox * k;
                        row[(c * k + ky) * k..(c * k + ky + 1) * k].copy_from_slice(&x[src..src + k]);
                    }
                }
            }
        }
        sc.cols.resize(n * cout, 0.0);
        self.dense.forward(&sc.patches, n, &mut sc.cols, true);
        // Patch-major to channel-major ([C, H, W], the layout the next layer and burn's flatten
        // read).
        y.resize(cout * n, 0.0);
        for p in 0..n {
            for c in 0..cout {
                y[c * n + p] = sc.cols[p * cout + c];
            }
        }
    }
}

#[derive(Clone, Debug, Default)]
struct ConvScratch {
    patches: Vec<f32>,
    cols: Vec<f32>,
    a: Vec<f32>,
    b: Vec<f32>,
}

/// h: the conv stack, then `out` (flattened C·H·W → latent), then min–max scaling.
#[derive(Clone, Debug)]
pub struct ConvEncoder {
    /// Input planes and grid, [planes, H, W].
    pub input: [usize; 3],
    /// The conv layers, in order.
    pub convs: Vec<PatchConv>,
    /// The dense layer to the latent.
    pub out: Dense,
    scratch: Vec<ConvScratch>,
}

impl ConvEncoder {
    /// From its layers; errors name what does not fit (`out`'s input must be the flattened
    /// output of the convs).
    pub fn new(input: [usize; 3], convs: Vec<PatchConv>, out: Dense) -> Result<Self, String> {
        let [mut c, mut h, mut w] = input;
        for (i, conv) in convs.iter().enumerate() {
            if conv.cin != c || h < conv.k || w < conv.k {
                return Err(format!(
                    "conv {i} takes {} channels with kernel {} on a {c} × {h} × {w} input",
                    conv.cin, conv.k
                ));
            }
            (c, h, w) = (conv.cout(), h / conv.k, w / conv.k);
        }
        if out.inp != c * h * w {
            return Err(format!("the latent layer takes {} inputs, the convs give {c} × {h} × {w}", out.inp));
        }
        Ok(ConvEncoder { input, convs, out, scratch: Vec::new() })
    }

    fn encode_one(&self, x: &[f32], sc: &mut ConvScratch, hidden: &mut [f32]) {
        let [_, mut h, mut w] = self.input;
        let mut cur = std::mem::take(&mut sc.a);
        let mut next = std::mem::take(&mut sc.b);
        cur.clear();
        cur.extend_from_slice(x);
        for conv in &self.convs {
            conv.forward(&cur, [h, w], &mut next, sc);
            std::mem::swap(&mut cur, &mut next);
            (h, w) = (h / conv.k, w / conv.k);
        }
        self.out.forward(&cur, 1, hidden, false);
        (sc.a, sc.b) = (cur, next);
    }
}

impl Encoder for ConvEncoder {
    fn encode(&mut self, obs: &[f32], batch: usize, hidden: &mut [f32]) {
        let len = self.input.iter().product::<usize>();
        let l = self.out.out;
        // One observation is about a million multiply-adds: one task each.
        let mut scratch = std::mem::take(&mut self.scratch);
        scratch.resize(batch.max(scratch.len()), ConvScratch::default());
        let this = &*self;
        scratch[..batch]
            .par_iter_mut()
            .zip(obs[..batch * len].par_chunks(len).zip(hidden[..batch * l].par_chunks_mut(l)))
            .for_each(|(sc, (x, hid))| this.encode_one(x, sc, hid));
        self.scratch = scratch;
        scale_rows(&mut hidden[..batch * l], l);
    }
}
