//! `sylva bench mcts`: search throughput on a random-weight all-dense MuZero network, so that
//! it compares with other MCTS libraries (mctx) on equal terms.

use crate::dense::MlpModel;
use crate::mcts::{Search, SearchConfig};
use crate::support::Support;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use std::time::Instant;
use sylva_core::error::{Error, Result};

/// Result of `sylva bench mcts`, serialized as its JSON report.
#[derive(Debug, Serialize)]
pub struct MctsBench {
    /// Simulations per second over the whole batch (B × S per search).
    pub sims_per_s: f64,
    /// B: trees searched together, one per env.
    pub batch: usize,
    /// S: simulations per tree and search.
    pub sims: usize,
    /// Number of discrete actions of the random network.
    pub actions: usize,
    /// The `--net` argument, `mlpN`.
    pub net: String,
    /// Whether the Gumbel root (sequential halving) was used instead of pUCT.
    pub gumbel: bool,
    /// Threads of the rayon pool the search ran on.
    pub threads: usize,
    /// Number of timed searches (at least 5, then until 1 s or 1000 searches).
    pub searches: usize,
    /// Median milliseconds of one batched search.
    pub search_ms: f64,
    /// Share of the search's time spent in network calls.
    pub network_share: f64,
    /// One batched recurrent call (g + f) on the dense inference path, and the same network
    /// run by burn (flex, no autodiff): why the search uses the former.
    pub dense_recurrent_us: f64,
    /// Median µs of the same recurrent call run by burn, outputs read back and decoded.
    pub burn_recurrent_us: f64,
}

/// Parse `mlpN` (N hidden units everywhere).
pub fn parse_net(net: &str) -> Result<usize> {
    net.strip_prefix("mlp")
        .and_then(|n| n.parse::<usize>().ok())
        .filter(|&n| (1..=4096).contains(&n))
        .ok_or_else(|| Error::input(format!("--net `{net}`: expected mlpN with N in 1..=4096 (e.g. mlp64)")))
}

/// The largest `--batch` and `--sims` of `sylva bench mcts` (the trees' arrays are allocated up
/// front: B × (S + 1) nodes).
pub const MAX_BATCH: usize = 4096;
/// The largest `--sims` of `sylva bench mcts`.
pub const MAX_SIMS: usize = 10_000;
/// The largest `--batch` × `--sims` (the nodes of one batched search).
pub const MAX_NODES: usize = 1_000_000;

/// Times batched searches of `sims` simulations over `batch` trees on a random `net` (`mlpN`)
/// with `actions` actions, seeded by `seed`. Errors on an invalid `net` or on `actions`, `batch`,
/// `sims` or their product out of range.
pub fn bench_mcts(
    batch: usize,
    sims: usize,
    actions: usize,
    net: &str,
    gumbel: bool,
    seed: u64,
) -> Result<MctsBench> {
    let units = parse_net(net)?;
    if !(2..=crate::mcts::MAX_ACTIONS).contains(&actions) {
        return Err(Error::input(format!(
            "--actions {actions}: must be in 2..={}",
            crate::mcts::MAX_ACTIONS
        )));
    }
    if !(1..=MAX_BATCH).contains(&batch) {
        return Err(Error::input(format!("bench mcts --batch {batch}: allowed 1 to {MAX_BATCH}")));
    }
    if !(1..=MAX_SIMS).contains(&sims) {
        return Err(Error::input(format!("bench mcts --sims {sims}: allowed 1 to {MAX_SIMS}")));
    }
    if batch * sims > MAX_NODES {
        return Err(Error::input(format!(
            "bench mcts --batch {batch} × --sims {sims}: allowed at most {MAX_NODES} simulations per search step"
        )));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut model =
        Timed { inner: MlpModel::random(units, units, actions, Support::new(10), &mut rng), secs: 0.0 };
    let cfg = SearchConfig { simulations: sims, gumbel, ..Default::default() };
    let mut search = Search::new(cfg, batch, units, actions);
    let obs: Vec<f32> = (0..batch * units).map(|_| rng.random_range(-1.0..1.0)).collect();
    let masks = vec![true; batch * actions];
    for _ in 0..2 {
        search.run(&mut model, &obs, &masks, true, 1.0, &mut rng);
    }
    model.secs = 0.0;
    let mut times = Vec::new();
    let t0 = Instant::now();
    while times.len() < 5 || (t0.elapsed().as_secs_f64() < 1.0 && times.len() < 1000) {
        let t = Instant::now();
        search.run(&mut model, &obs, &masks, true, 1.0, &mut rng);
        times.push(t.elapsed().as_secs_f64());
    }
    let total: f64 = times.iter().sum();
    let net_secs = model.secs;
    times.sort_by(f64::total_cmp);
    let (dense_recurrent_us, burn_recurrent_us) = recurrent_costs(batch, units, actions, seed)?;
    Ok(MctsBench {
        sims_per_s: (batch * sims * times.len()) as f64 / total,
        batch,
        sims,
        actions,
        net: net.to_string(),
        gumbel,
        threads: rayon::current_num_threads(),
        searches: times.len(),
        search_ms: times[times.len() / 2] * 1e3,
        network_share: net_secs / total,
        dense_recurrent_us,
        burn_recurrent_us,
    })
}

/// Median µs of one batched g + f call: dense path vs burn, same sizes.
fn recurrent_costs(batch: usize, units: usize, actions: usize, seed: u64) -> Result<(f64, f64)> {
    use crate::arch::{IoSpec, NetConfig};
    use crate::net::{MuZeroNet, tensor2};
    use burn::tensor::Device;
    let cfg =
        NetConfig { frames: 1, conv: vec![], latent: units, units, value_support: 10, reward_support: 10 };
    let io = IoSpec { channels: 1, height: 1, width: 1, actions };
    let device = Device::flex();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let net = MuZeroNet::new(&cfg, &io, &device, &mut rng)?;
    let mut heads = net.heads(&cfg, actions);
    let s: Vec<f32> = (0..batch * units).map(|_| rng.random_range(0.0..1.0)).collect();
    let acts: Vec<u8> = (0..batch).map(|i| (i % actions) as u8).collect();
    let mut onehot = vec![0.0f32; batch * actions];
    for (i, &a) in acts.iter().enumerate() {
        onehot[i * actions + a as usize] = 1.0;
    }
    let median = |mut f: Box<dyn FnMut() + '_>| {
        let mut t = Vec::new();
        for _ in 0..200 {
            let t0 = Instant::now();
            f();
            t.push(t0.elapsed().as_secs_f64() * 1e6);
        }
        t.sort_by(f64::total_cmp);
        t[t.len() / 2]
    };
    let mut out = crate::Inference::default();
    let dense = median(Box::new(|| heads.recurrent(&s, &acts, &mut out)));
    let burn = median(Box::new(|| {
        let (s2, r) = net.dynamics(
            tensor2(s.clone(), batch, units, &device),
            tensor2(onehot.clone(), batch, actions, &device),
        );
        let p = net.predict(s2.clone());
        // Read everything back and decode the categorical heads, as the search must.
        let (_s, r, _p, v) = (
            crate::net::to_vec(s2),
            crate::net::to_vec(r),
            crate::net::to_vec(p.policy),
            crate::net::to_vec(p.value),
        );
        let sup = crate::support::Support::new(10);
        let mut acc = 0.0f32;
        for i in 0..batch {
            acc += sup.decode_logits_f32(&r[i * 21..(i + 1) * 21])
                + sup.decode_logits_f32(&v[i * 21..(i + 1) * 21]);
        }
        std::hint::black_box(acc);
    }));
    Ok((dense, burn))
}

/// Times the model's calls.
struct Timed<M> {
    inner: M,
    secs: f64,
}

impl<M: crate::Model> crate::Model for Timed<M> {
    fn hidden_size(&self) -> usize {
        self.inner.hidden_size()
    }
    fn actions(&self) -> usize {
        self.inner.actions()
    }
    fn initial(&mut self, obs: &[f32], batch: usize, out: &mut crate::Inference) {
        let t = Instant::now();
        self.inner.initial(obs, batch, out);
        self.secs += t.elapsed().as_secs_f64();
    }
    fn recurrent(&mut self, hidden: &[f32], actions: &[u8], out: &mut crate::Inference) {
        let t = Instant::now();
        self.inner.recurrent(hidden, actions, out);
        self.secs += t.elapsed().as_secs_f64();
    }
}
