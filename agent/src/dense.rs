//! The search's inference path for the vector part of the network (dynamics and prediction):
//! plain dense layers over flat f32 rows, allocation-free once warm. Measured against burn
//! (flex) on the same network, decoding included (`sylva bench mcts`: `dense_recurrent_us`,
//! `burn_recurrent_us`): 16 µs vs 24 µs per g + f call at the self-play batch of 16 rows, about
//! equal at 64 rows. The weights are copied from the burn modules (`net::MuZeroNet::heads`), and
//! tests check that both give the same outputs.

use crate::model::{Inference, Model};
use crate::support::Support;
use rand::{Rng, RngExt};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use sylva_core::phases::{Phase, timed};

/// y = x·W + b for a batch of rows; W is `inp × out`, row-major (burn's `Linear` layout).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Dense {
    /// Input width (rows of W).
    pub inp: usize,
    /// Output width (columns of W).
    pub out: usize,
    /// W, `inp × out` row-major.
    pub w: Vec<f32>,
    /// b, `out` biases.
    pub b: Vec<f32>,
}

impl Dense {
    /// Uniform ±1/√inp weights and biases (burn's default Kaiming-uniform scale).
    pub fn random(inp: usize, out: usize, rng: &mut impl Rng) -> Self {
        let k = 1.0 / (inp as f32).sqrt();
        Dense {
            inp,
            out,
            w: (0..inp * out).map(|_| rng.random_range(-k..k)).collect(),
            b: (0..out).map(|_| rng.random_range(-k..k)).collect(),
        }
    }

    /// `y` (batch × out) = `x` (batch × inp) · W + b, then ReLU if `relu`.
    pub fn forward(&self, x: &[f32], batch: usize, y: &mut [f32], relu: bool) {
        debug_assert!(x.len() >= batch * self.inp && y.len() >= batch * self.out);
        gemm_bias(&x[..batch * self.inp], self.inp, &self.w, &self.b, &mut y[..batch * self.out]);
        if relu {
            y[..batch * self.out].iter_mut().for_each(|v| *v = v.max(0.0));
        }
    }

    /// Like `forward` on the row [x, one_hot(index)]: the first `inp − n` weight rows take x,
    /// weight row `inp − n + index` is added for the one-hot part.
    pub fn forward_onehot(&self, x: &[f32], index: &[u8], n: usize, y: &mut [f32], relu: bool) {
        let (k, batch) = (self.inp - n, index.len());
        gemm_bias(&x[..batch * k], k, &self.w[..k * self.out], &self.b, &mut y[..batch * self.out]);
        for (r, &a) in index.iter().enumerate() {
            let row = &mut y[r * self.out..(r + 1) * self.out];
            let wa = &self.w[(k + a as usize) * self.out..(k + a as usize + 1) * self.out];
            row.iter_mut().zip(wa).for_each(|(v, w)| *v += w);
            if relu {
                row.iter_mut().for_each(|v| *v = v.max(0.0));
            }
        }
    }
}

/// Output columns per register block: 2 rows × 32 columns = 8 AVX accumulators.
const BLOCK: usize = 32;

/// y (rows × out) = x (rows × inp) · W (inp × out) + b, register-blocked: two rows and 32
/// columns accumulate in registers over the whole input, so W is streamed once per row pair.
#[multiversion::multiversion(targets("x86_64+avx2+fma"))]
fn gemm_bias(x: &[f32], inp: usize, w: &[f32], b: &[f32], y: &mut [f32]) {
    let out = b.len();
    let rows = x.len().checked_div(inp).unwrap_or(y.len() / out);
    let mut r = 0;
    while r < rows {
        let two = r + 1 < rows;
        let mut j0 = 0;
        while j0 < out {
            let width = BLOCK.min(out - j0);
            let mut a0 = [0.0f32; BLOCK];
            let mut a1 = [0.0f32; BLOCK];
            a0[..width].copy_from_slice(&b[j0..j0 + width]);
            a1[..width].copy_from_slice(&b[j0..j0 + width]);
            if width == BLOCK {
                for i in 0..inp {
                    let wi: &[f32; BLOCK] = w[i * out + j0..i * out + j0 + BLOCK].try_into().unwrap();
                    let x0 = x[r * inp + i];
                    let x1 = if two { x[(r + 1) * inp + i] } else { 0.0 };
                    for k in 0..BLOCK {
                        a0[k] = x0.mul_add(wi[k], a0[k]);
                        a1[k] = x1.mul_add(wi[k], a1[k]);
                    }
                }
            } else {
                for i in 0..inp {
                    let wi = &w[i * out + j0..i * out + j0 + width];
                    let x0 = x[r * inp + i];
                    let x1 = if two { x[(r + 1) * inp + i] } else { 0.0 };
                    for k in 0..width {
                        a0[k] = x0.mul_add(wi[k], a0[k]);
                        a1[k] = x1.mul_add(wi[k], a1[k]);
                    }
                }
            }
            y[r * out + j0..r * out + j0 + width].copy_from_slice(&a0[..width]);
            if two {
                y[(r + 1) * out + j0..(r + 1) * out + j0 + width].copy_from_slice(&a1[..width]);
            }
            j0 += width;
        }
        r += 2;
    }
}

/// Min–max scale each row of a hidden state to [0, 1] (MuZero appendix G).
pub fn scale_rows(h: &mut [f32], width: usize) {
    for row in h.chunks_mut(width) {
        let lo = row.iter().cloned().fold(f32::INFINITY, f32::min);
        let hi = row.iter().cloned().fold(f32::NEG_INFINITY, f32::max);
        let d = (hi - lo).max(1e-5);
        row.iter_mut().for_each(|v| *v = (*v - lo) / d);
    }
}

/// Dynamics g and prediction f on a vector latent, as dense layers:
/// x = relu(D1·[s, a]); s' = scale(D2·x); r = decode(R·x);
/// y = relu(P1·s); logits = P·y; v = decode(V·y).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Heads {
    /// Number of discrete actions (width of the one-hot input of D1 and of the policy logits).
    pub actions: usize,
    /// Value support.
    pub support: Support,
    /// Reward support (the value's unless set by `with_reward_support`).
    pub reward_support: Support,
    /// D1 of g: [s, one_hot(a)] (hidden + actions) → units, ReLU.
    pub dyn1: Dense,
    /// D2 of g: units → hidden, the next latent before min–max scaling.
    pub dyn2: Dense,
    /// R of g: units → reward support bins (logits).
    pub reward: Dense,
    /// P1 of f: hidden → units, ReLU.
    pub pred1: Dense,
    /// P of f: units → action logits.
    pub policy: Dense,
    /// V of f: units → value support bins (logits).
    pub value: Dense,
    #[serde(skip)]
    scratch: Vec<Scratch>,
}

#[derive(Clone, Debug, Default, PartialEq)]
struct Scratch {
    x: Vec<f32>,
    y: Vec<f32>,
    bins: Vec<f32>,
}

/// Rows per parallel task of one network call: fewer would cost more in hand-offs than the
/// arithmetic they split (the dense kernels are FMA-bound: this machine's two vCPUs give them
/// 1.2× at 4096 rows, and less than nothing at 64).
const ROWS_PER_TASK: usize = 128;

/// Split `batch` rows into equal tasks of at least `ROWS_PER_TASK` (one per thread at most).
fn rows_per_task(batch: usize) -> usize {
    let threads = rayon::current_num_threads().max(1);
    batch.div_ceil(threads).max(ROWS_PER_TASK).min(batch.max(1))
}

impl Heads {
    /// Heads from their layers; `support` serves both the value and the reward head.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        actions: usize,
        support: Support,
        dyn1: Dense,
        dyn2: Dense,
        reward: Dense,
        pred1: Dense,
        policy: Dense,
        value: Dense,
    ) -> Self {
        Heads {
            actions,
            support,
            reward_support: support,
            dyn1,
            dyn2,
            reward,
            pred1,
            policy,
            value,
            scratch: Vec::new(),
        }
    }

    /// A reward support other than the value's.
    pub fn with_reward_support(mut self, s: Support) -> Self {
        assert_eq!(self.reward.out, s.bins(), "reward head width");
        self.reward_support = s;
        self
    }

    /// Random weights: latent `hidden`, every hidden layer `units` wide.
    pub fn random(hidden: usize, units: usize, actions: usize, support: Support, rng: &mut impl Rng) -> Self {
        let bins = support.bins();
        Heads::new(
            actions,
            support,
            Dense::random(hidden + actions, units, rng),
            Dense::random(units, hidden, rng),
            Dense::random(units, bins, rng),
            Dense::random(hidden, units, rng),
            Dense::random(units, actions, rng),
            Dense::random(units, bins, rng),
        )
    }

    /// Length of a latent (D2's output width).
    pub fn hidden_size(&self) -> usize {
        self.dyn2.out
    }

    /// f on a block of rows.
    fn predict_rows(&self, s: &[f32], sc: &mut Scratch, logits: &mut [f32], value: &mut [f32]) {
        let batch = value.len();
        sc.y.resize(batch * self.pred1.out, 0.0);
        self.pred1.forward(s, batch, &mut sc.y, true);
        self.policy.forward(&sc.y, batch, logits, false);
        let bins = self.support.bins();
        sc.bins.resize(batch * bins, 0.0);
        self.value.forward(&sc.y, batch, &mut sc.bins, false);
        for (r, v) in value.iter_mut().enumerate() {
            *v = self.support.decode_logits_f32(&sc.bins[r * bins..(r + 1) * bins]);
        }
    }

    /// g then f on a block of rows.
    fn recurrent_rows(&self, s: &[f32], actions: &[u8], sc: &mut Scratch, out: OutRows) {
        let batch = actions.len();
        let h = self.hidden_size();
        sc.x.resize(batch * self.dyn1.out, 0.0);
        self.dyn1.forward_onehot(s, actions, self.actions, &mut sc.x, true);
        self.dyn2.forward(&sc.x, batch, out.hidden, false);
        scale_rows(out.hidden, h);
        let bins = self.reward_support.bins();
        sc.bins.resize(batch * bins, 0.0);
        self.reward.forward(&sc.x, batch, &mut sc.bins, false);
        for (r, v) in out.reward.iter_mut().enumerate() {
            *v = self.reward_support.decode_logits_f32(&sc.bins[r * bins..(r + 1) * bins]);
        }
        self.predict_rows(out.hidden, sc, out.logits, out.value);
    }

    /// f: logits and values of `batch` hidden states into `out` (rows split over threads).
    pub fn predict(&mut self, s: &[f32], batch: usize, out: &mut Inference) {
        let (h, a_n) = (self.hidden_size(), self.actions);
        let k = rows_per_task(batch);
        let tasks = batch.div_ceil(k);
        let mut scratch = std::mem::take(&mut self.scratch);
        scratch.resize(tasks.max(scratch.len()), Scratch::default());
        let this = &*self;
        scratch[..tasks]
            .par_iter_mut()
            .zip(s[..batch * h].par_chunks(k * h))
            .zip(out.logits[..batch * a_n].par_chunks_mut(k * a_n).zip(out.value[..batch].par_chunks_mut(k)))
            .for_each(|((sc, s), (logits, value))| this.predict_rows(s, sc, logits, value));
        self.scratch = scratch;
    }

    /// g then f (rows split over threads).
    pub fn recurrent(&mut self, s: &[f32], actions: &[u8], out: &mut Inference) {
        let batch = actions.len();
        let (h, a_n) = (self.hidden_size(), self.actions);
        out.resize(batch, h, a_n);
        let k = rows_per_task(batch);
        let tasks = batch.div_ceil(k);
        let mut scratch = std::mem::take(&mut self.scratch);
        scratch.resize(tasks.max(scratch.len()), Scratch::default());
        let this = &*self;
        scratch[..tasks]
            .par_iter_mut()
            .zip(s[..batch * h].par_chunks(k * h).zip(actions.par_chunks(k)))
            .zip(
                out.hidden[..batch * h].par_chunks_mut(k * h).zip(out.reward[..batch].par_chunks_mut(k)).zip(
                    out.value[..batch]
                        .par_chunks_mut(k)
                        .zip(out.logits[..batch * a_n].par_chunks_mut(k * a_n)),
                ),
            )
            .for_each(|((sc, (s, act)), ((hidden, reward), (value, logits)))| {
                this.recurrent_rows(s, act, sc, OutRows { hidden, reward, value, logits })
            });
        self.scratch = scratch;
    }
}

/// A block of rows of an `Inference`.
struct OutRows<'a> {
    hidden: &'a mut [f32],
    reward: &'a mut [f32],
    value: &'a mut [f32],
    logits: &'a mut [f32],
}

/// The representation h as the search sees it: a batch of network inputs to latents.
pub trait Encoder {
    /// Encode `batch` network inputs (`obs`, batch × input length) into `hidden`
    /// (batch × hidden size).
    fn encode(&mut self, obs: &[f32], batch: usize, hidden: &mut [f32]);
}

/// A model for the search: an encoder for h, dense heads for g and f.
pub struct SearchModel<E> {
    /// h: observations to latents.
    pub encoder: E,
    /// g and f on the latents.
    pub heads: Heads,
}

impl<E: Encoder> Model for SearchModel<E> {
    fn hidden_size(&self) -> usize {
        self.heads.hidden_size()
    }
    fn actions(&self) -> usize {
        self.heads.actions
    }
    fn initial(&mut self, obs: &[f32], batch: usize, out: &mut Inference) {
        timed(Phase::Network, || {
            let h = self.hidden_size();
            out.resize(batch, h, self.heads.actions);
            self.encoder.encode(obs, batch, &mut out.hidden[..batch * h]);
            out.reward[..batch].fill(0.0);
            let hidden = std::mem::take(&mut out.hidden);
            self.heads.predict(&hidden, batch, out);
            out.hidden = hidden;
        })
    }
    fn recurrent(&mut self, hidden: &[f32], actions: &[u8], out: &mut Inference) {
        timed(Phase::Network, || self.heads.recurrent(hidden, actions, out))
    }
}

/// h as one dense layer + scaling: the network of `sylva bench mcts --net mlpN`.
pub struct DenseEncoder(pub Dense);

impl Encoder for DenseEncoder {
    fn encode(&mut self, obs: &[f32], batch: usize, hidden: &mut [f32]) {
        self.0.forward(obs, batch, hidden, false);
        scale_rows(hidden, self.0.out);
    }
}

/// An all-dense MuZero model with random weights.
pub type MlpModel = SearchModel<DenseEncoder>;

impl MlpModel {
    /// Random weights: an `obs_len` → `units` encoder and heads whose latent and hidden layers
    /// are all `units` wide.
    pub fn random(
        obs_len: usize,
        units: usize,
        actions: usize,
        support: Support,
        rng: &mut impl Rng,
    ) -> Self {
        SearchModel {
            encoder: DenseEncoder(Dense::random(obs_len, units, rng)),
            heads: Heads::random(units, units, actions, support, rng),
        }
    }
}
