//! The learner: batches from the replay buffer (with reanalyse), the MuZero loss over a K-step
//! unroll (policy, value and reward cross-entropies; each unrolled step's loss scaled by 1/K
//! and the latent's gradient halved at each dynamics step, as in the paper's pseudocode), Adam
//! with L2 weight decay; and the inference model the search uses.

use crate::arch::{IoSpec, NetConfig};
use crate::dense::{Encoder, SearchModel};
use crate::mcts::{Search, SearchConfig};
use crate::model::{Inference, Model};
use crate::net::{MuZeroNet, tensor2, tensor4, to_vec};
use crate::replay::{Replay, Sampled};
use crate::support::Support;
use burn::module::Module;
use burn::optim::decay::WeightDecayConfig;
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::activation::log_softmax;
use burn::tensor::{Device, Tensor};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use sylva_core::Validate;
use sylva_core::error::{Result, check_range};
use sylva_core::phases::{Phase, timed};

/// Salt of the initial network weights' stream, from the learner's seed (the run seed; this
/// crate sits below sylva-env, whose `seeds` module holds the other streams).
const NET_INIT: u64 = 0x4E_E7;

/// The `[learner]` table of a training config.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct LearnerConfig {
    /// Positions sampled per gradient step.
    pub batch: usize,
    /// Unroll steps K.
    pub unroll: usize,
    /// n of the n-step value targets.
    pub td_steps: usize,
    /// Discount γ of the n-step value targets, in [0, 1].
    pub discount: f64,
    /// Initial Adam learning rate.
    pub lr: f64,
    /// Learning rate × `lr_decay`^(step / `lr_decay_steps`).
    pub lr_decay: f64,
    /// Learner steps over which the learning rate is multiplied by `lr_decay`.
    pub lr_decay_steps: u64,
    /// L2 penalty (Adam's weight decay).
    pub weight_decay: f64,
    /// Weight of the value loss (the MuZero Reanalyse paper's 0.25).
    pub value_loss_weight: f64,
    /// Share of each batch whose targets are recomputed with the latest network: fresh
    /// bootstrap values and a new search for the policy targets.
    pub reanalyse_fraction: f64,
    /// Prioritised replay exponents.
    pub priority_alpha: f64,
    /// Importance-sampling exponent β of the sampled positions' weights.
    pub priority_beta: f64,
    /// Positions the replay buffer holds at most.
    pub replay_capacity: usize,
}

impl Default for LearnerConfig {
    fn default() -> Self {
        LearnerConfig {
            batch: 64,
            unroll: 5,
            td_steps: 10,
            discount: 0.997,
            lr: 3e-3,
            lr_decay: 0.5,
            lr_decay_steps: 20_000,
            weight_decay: 1e-4,
            value_loss_weight: 0.25,
            reanalyse_fraction: 0.0,
            priority_alpha: 1.0,
            priority_beta: 1.0,
            replay_capacity: 20_000,
        }
    }
}

impl Validate for LearnerConfig {
    fn validate(&self, file: &str) -> Result<()> {
        check_range(file, "learner.batch", self.batch, 1, 4096)?;
        check_range(file, "learner.unroll", self.unroll, 1, 20)?;
        check_range(file, "learner.td_steps", self.td_steps, 1, 1000)?;
        check_range(file, "learner.discount", self.discount, 0.0, 1.0)?;
        check_range(file, "learner.lr", self.lr, 1e-8, 1.0)?;
        check_range(file, "learner.lr_decay", self.lr_decay, 1e-6, 1.0)?;
        check_range(file, "learner.lr_decay_steps", self.lr_decay_steps, 1, u64::MAX)?;
        check_range(file, "learner.weight_decay", self.weight_decay, 0.0, 1.0)?;
        check_range(file, "learner.value_loss_weight", self.value_loss_weight, 0.0, 10.0)?;
        check_range(file, "learner.reanalyse_fraction", self.reanalyse_fraction, 0.0, 1.0)?;
        check_range(file, "learner.priority_alpha", self.priority_alpha, 0.0, 2.0)?;
        check_range(file, "learner.priority_beta", self.priority_beta, 0.0, 2.0)?;
        check_range(file, "learner.replay_capacity", self.replay_capacity, 1, 10_000_000)
    }
}

/// Loss components of one step (means over the batch).
#[derive(Clone, Copy, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct Losses {
    /// The optimised loss: importance-weighted mean of value_loss_weight × value + policy + reward.
    pub total: f64,
    /// Value cross-entropy, summed over the unroll (each step k ≥ 1 scaled by 1/K).
    pub value: f64,
    /// Policy cross-entropy against the search policies, summed over the unroll like `value`.
    pub policy: f64,
    /// Reward cross-entropy over the K unrolled steps, each scaled by 1/K.
    pub reward: f64,
}

/// A training batch as flat arrays (built on the CPU).
struct Batch {
    n: usize,
    obs: Vec<f32>,
    /// K × N one-hot actions.
    actions: Vec<Vec<f32>>,
    /// (K+1) × N × value bins.
    values: Vec<Vec<f32>>,
    /// K × N × reward bins.
    rewards: Vec<Vec<f32>>,
    /// (K+1) × N × A.
    policies: Vec<Vec<f32>>,
    /// (K+1) × N: 1 where the value / policy target exists.
    value_mask: Vec<Vec<f32>>,
    policy_mask: Vec<Vec<f32>>,
    weights: Vec<f32>,
    /// Scalar value targets at k = 0 (for priorities).
    z0: Vec<f64>,
}

/// The MuZero learner (SPEC §10): the network under training, its Adam state and step count.
pub struct Learner {
    /// Training hyperparameters.
    pub cfg: LearnerConfig,
    /// Network sizes.
    pub net_cfg: NetConfig,
    /// Observation and action shape the network is built for.
    pub io: IoSpec,
    /// burn device the network trains on (flex CPU with autodiff).
    pub device: Device,
    /// The network being trained.
    pub net: MuZeroNet,
    /// Adam (with L2 weight decay when `weight_decay` > 0) and its moments.
    pub optim: ModuleOptimizer,
    /// Gradient steps taken so far (drives the learning-rate decay).
    pub steps: u64,
}

impl Learner {
    /// A learner with fresh weights drawn from `seed`; flushes subnormals on every thread first.
    /// Errors when `net_cfg`'s conv stack does not fit `io`'s map.
    pub fn new(cfg: LearnerConfig, net_cfg: NetConfig, io: IoSpec, seed: u64) -> Result<Self> {
        crate::fp::flush_denormals();
        let device = Device::flex().autodiff();
        let net = MuZeroNet::new(&net_cfg, &io, &device, &mut ChaCha8Rng::seed_from_u64(seed ^ NET_INIT))?;
        let mut adam = AdamConfig::new();
        if cfg.weight_decay > 0.0 {
            adam = adam.with_weight_decay(Some(WeightDecayConfig::new(cfg.weight_decay as f32)));
        }
        Ok(Learner { cfg, net_cfg, io, device, net, optim: adam.init(), steps: 0 })
    }

    /// Input values per network input (stacked frames and action planes).
    pub fn input_len(&self) -> usize {
        self.net_cfg.input_planes(&self.io) * self.io.height * self.io.width
    }

    /// The current learning rate.
    pub fn lr(&self) -> f64 {
        self.cfg.lr * self.cfg.lr_decay.powf(self.steps as f64 / self.cfg.lr_decay_steps as f64)
    }

    /// The search's model with the current weights (no autodiff).
    pub fn inference(&self) -> AgentModel {
        SearchModel {
            encoder: BurnEncoder {
                net: self.net.valid(),
                device: self.device.clone().inner(),
                shape: [self.net_cfg.input_planes(&self.io), self.io.height, self.io.width],
            },
            heads: self.net.heads(&self.net_cfg, self.io.actions),
        }
    }

    /// One gradient step on a prioritised batch; updates the sampled positions' priorities.
    pub fn train_step(
        &mut self,
        replay: &mut Replay,
        search: Option<&SearchConfig>,
        rng: &mut ChaCha8Rng,
    ) -> Losses {
        let (samples, batch) = timed(Phase::Batch, || {
            let samples = replay.sample(self.cfg.batch, rng);
            let batch = self.make_batch(replay, &samples, search, rng);
            (samples, batch)
        });
        let (losses, v0) = timed(Phase::Gradient, || self.step_on(&batch));
        let pr: Vec<f32> = v0.iter().zip(&batch.z0).map(|(v, z)| ((v - z).abs() + 1e-6) as f32).collect();
        replay.update_priorities(&samples, &pr);
        losses
    }

    fn make_batch(
        &self,
        replay: &Replay,
        samples: &[Sampled],
        search: Option<&SearchConfig>,
        rng: &mut ChaCha8Rng,
    ) -> Batch {
        let (k_n, a_n, n) = (self.cfg.unroll, self.io.actions, samples.len());
        let vs = Support::new(self.net_cfg.value_support);
        let rs = Support::new(self.net_cfg.reward_support);
        let len = self.input_len();
        let frames = self.net_cfg.frames;
        let mut b = Batch {
            n,
            obs: vec![0.0; n * len],
            actions: vec![vec![0.0; n * a_n]; k_n],
            values: vec![vec![0.0; n * vs.bins()]; k_n + 1],
            rewards: vec![vec![0.0; n * rs.bins()]; k_n],
            policies: vec![vec![0.0; n * a_n]; k_n + 1],
            value_mask: vec![vec![0.0; n]; k_n + 1],
            policy_mask: vec![vec![0.0; n]; k_n + 1],
            weights: samples.iter().map(|s| s.weight).collect(),
            z0: vec![0.0; n],
        };
        // Reanalyse: the first ⌈fraction · N⌉ samples get fresh values and policies.
        let fresh = (self.cfg.reanalyse_fraction * n as f64).ceil() as usize;
        let fresh_targets =
            if fresh > 0 { self.reanalyse(replay, &samples[..fresh], search, rng) } else { Vec::new() };
        for (i, s) in samples.iter().enumerate() {
            let g = replay.game(s.game).expect("sampled game is held");
            g.stacked(s.t, frames, &mut b.obs[i * len..(i + 1) * len]);
            let (values, policies): (Vec<f32>, Option<&Vec<Vec<f32>>>) = match fresh_targets.get(i) {
                Some((v, p)) => (v.clone(), Some(p)),
                None => (g.root_values.clone(), None),
            };
            let boot = |j: usize| values[j] as f64;
            for k in 0..=k_n {
                let t = s.t + k;
                let beyond = t >= g.len();
                // Values: a terminated game's absorbing state is 0; beyond a truncated game's
                // end there is no target.
                if !beyond || g.terminated {
                    let z = g.value_target(t, self.cfg.td_steps, self.cfg.discount, &boot);
                    if k == 0 {
                        b.z0[i] = z;
                    }
                    vs.encode_into(z, &mut b.values[k][i * vs.bins()..(i + 1) * vs.bins()]);
                    b.value_mask[k][i] = 1.0;
                }
                if !beyond {
                    let p = match policies {
                        Some(p) => &p[k][..],
                        None => &g.policies[t * a_n..(t + 1) * a_n],
                    };
                    b.policies[k][i * a_n..(i + 1) * a_n].copy_from_slice(p);
                    b.policy_mask[k][i] = 1.0;
                }
                if k > 0 {
                    let prev = t - 1;
                    let (a, r) = if prev < g.len() {
                        (g.actions[prev] as usize, g.rewards[prev] as f64)
                    } else {
                        (rng.random_range(0..a_n), 0.0)
                    };
                    b.actions[k - 1][i * a_n + a] = 1.0;
                    rs.encode_into(r, &mut b.rewards[k - 1][i * rs.bins()..(i + 1) * rs.bins()]);
                }
            }
        }
        b
    }

    /// Fresh targets for `samples` with the latest network: per sample the bootstrap values of
    /// every position of its game that the targets use (root values of a new search where it
    /// re-searches, else the network's value) and new policies for positions t..=t+K.
    fn reanalyse(
        &self,
        replay: &Replay,
        samples: &[Sampled],
        search: Option<&SearchConfig>,
        rng: &mut ChaCha8Rng,
    ) -> Vec<(Vec<f32>, Vec<Vec<f32>>)> {
        let mut model = self.inference();
        let (k_n, a_n, len, frames) =
            (self.cfg.unroll, self.io.actions, self.input_len(), self.net_cfg.frames);
        let mut out = Vec::new();
        for s in samples {
            let g = replay.game(s.game).expect("sampled game is held");
            // Positions whose value or policy is used: t..=t+K and their bootstraps t+n..=t+K+n.
            let mut pos: Vec<usize> = (s.t..=s.t + k_n)
                .chain(s.t + self.cfg.td_steps..=s.t + k_n + self.cfg.td_steps)
                .filter(|&j| j < g.len())
                .collect();
            pos.sort_unstable();
            pos.dedup();
            let mut obs = vec![0.0; pos.len() * len];
            let mut masks = vec![false; pos.len() * a_n];
            for (r, &j) in pos.iter().enumerate() {
                g.stacked(j, frames, &mut obs[r * len..(r + 1) * len]);
                masks[r * a_n..(r + 1) * a_n].copy_from_slice(&g.mask(j));
            }
            let mut values = g.root_values.clone();
            let mut policies: Vec<Vec<f32>> = (0..=k_n).map(|_| vec![0.0; a_n]).collect();
            if let Some(sc) = search {
                let mut srch = Search::new(sc.clone(), pos.len(), model.hidden_size(), a_n);
                let res = srch.run(&mut model, &obs, &masks, false, 0.0, rng);
                for (r, &j) in pos.iter().enumerate() {
                    values[j] = res.value[r];
                    if (s.t..=s.t + k_n).contains(&j) {
                        policies[j - s.t].copy_from_slice(&res.policy[r * a_n..(r + 1) * a_n]);
                    }
                }
            } else {
                let mut inf = Inference::default();
                model.initial(&obs, pos.len(), &mut inf);
                for (r, &j) in pos.iter().enumerate() {
                    values[j] = inf.value[r];
                    if (s.t..=s.t + k_n).contains(&j) {
                        policies[j - s.t].copy_from_slice(&g.policies[j * a_n..(j + 1) * a_n]);
                    }
                }
            }
            out.push((values, policies));
        }
        out
    }

    /// Forward, loss, backward and Adam on one batch; returns the losses and the decoded
    /// k = 0 values (for the priorities).
    fn step_on(&mut self, b: &Batch) -> (Losses, Vec<f64>) {
        let dev = &self.device;
        let (n, a_n, k_n) = (b.n, self.io.actions, self.cfg.unroll);
        let vs = Support::new(self.net_cfg.value_support);
        let rs = Support::new(self.net_cfg.reward_support);
        let planes = self.net_cfg.input_planes(&self.io);
        let net = &self.net;
        let obs = tensor4(b.obs.clone(), [n, planes, self.io.height, self.io.width], dev);
        let weights = tensor2(b.weights.clone(), n, 1, dev);
        let ce = |logits: Tensor<2>, target: &[f32], bins: usize| -> Tensor<2> {
            -(log_softmax(logits, 1) * tensor2(target.to_vec(), n, bins, dev)).sum_dim(1)
        };
        let col = |v: &[f32]| tensor2(v.to_vec(), n, 1, dev);
        let mut s = net.represent(obs);
        let p0 = net.predict(s.clone());
        let v0_logits = to_vec(p0.value.clone().detach());
        let mut value_loss = ce(p0.value, &b.values[0], vs.bins()) * col(&b.value_mask[0]);
        let mut policy_loss = ce(p0.policy, &b.policies[0], a_n) * col(&b.policy_mask[0]);
        let mut reward_loss = Tensor::<2>::zeros([n, 1], dev);
        let scale = 1.0 / k_n as f32;
        for k in 1..=k_n {
            let (s2, r) = net.dynamics(s, tensor2(b.actions[k - 1].clone(), n, a_n, dev));
            // Halve the gradient flowing back through each dynamics step.
            s = s2.clone() * 0.5 + s2.detach() * 0.5;
            let p = net.predict(s.clone());
            value_loss = value_loss + ce(p.value, &b.values[k], vs.bins()) * col(&b.value_mask[k]) * scale;
            policy_loss = policy_loss + ce(p.policy, &b.policies[k], a_n) * col(&b.policy_mask[k]) * scale;
            reward_loss = reward_loss + ce(r, &b.rewards[k - 1], rs.bins()) * scale;
        }
        let vw = self.cfg.value_loss_weight as f32;
        let total = ((value_loss.clone() * vw + policy_loss.clone() + reward_loss.clone()) * weights).mean();
        let mean = |t: Tensor<2>| to_vec(t.detach().mean())[0] as f64;
        let losses = Losses {
            total: to_vec(total.clone().detach())[0] as f64,
            value: mean(value_loss),
            policy: mean(policy_loss),
            reward: mean(reward_loss),
        };
        let grads = GradientsParams::from_grads(total.backward(), &self.net);
        let lr = self.lr();
        self.net = self.optim.step(lr, self.net.clone(), grads);
        self.steps += 1;
        let bins = vs.bins();
        let v0 = (0..n).map(|i| vs.decode_logits(&v0_logits[i * bins..(i + 1) * bins])).collect();
        (losses, v0)
    }
}

/// h in burn (no autodiff; one call per env step for the whole batch).
pub struct BurnEncoder {
    /// The network, of which only h is used.
    pub net: MuZeroNet,
    /// burn device of `net` (no autodiff).
    pub device: Device,
    /// [planes, height, width] of one input.
    pub shape: [usize; 3],
}

impl Encoder for BurnEncoder {
    fn encode(&mut self, obs: &[f32], batch: usize, hidden: &mut [f32]) {
        let [p, h, w] = self.shape;
        let x = tensor4(obs[..batch * p * h * w].to_vec(), [batch, p, h, w], &self.device);
        hidden.copy_from_slice(&to_vec(self.net.represent(x)));
    }
}

/// The model the search runs: h in burn, g and f as dense layers.
pub type AgentModel = SearchModel<BurnEncoder>;
