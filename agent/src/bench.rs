//! `sylva bench mcts`: search throughput on a random-weight all-dense MuZero network, so that
//! it compares with other MCTS libraries (mctx) on equal terms.

use crate::dense::MlpModel;
use crate::mcts::{Search, SearchConfig};
use crate::support::Support;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use std::time::Instant;
use sylva_env::error::{Error, Result};

#[derive(Debug, Serialize)]
pub struct MctsBench {
    /// Simulations per second over the whole batch (B × S per search).
    pub sims_per_s: f64,
    pub batch: usize,
    pub sims: usize,
    pub actions: usize,
    pub net: String,
    pub gumbel: bool,
    pub threads: usize,
    pub searches: usize,
    /// Median milliseconds of one batched search.
    pub search_ms: f64,
    /// Share of the search's time spent in network calls.
    pub network_share: f64,
}

/// Parse `mlpN` (N hidden units everywhere).
pub fn parse_net(net: &str) -> Result<usize> {
    net.strip_prefix("mlp")
        .and_then(|n| n.parse::<usize>().ok())
        .filter(|&n| (1..=4096).contains(&n))
        .ok_or_else(|| Error::input(format!("--net `{net}`: expected mlpN with N in 1..=4096 (e.g. mlp64)")))
}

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
    if batch == 0 || sims == 0 {
        return Err(Error::input("--batch and --sims must be at least 1"));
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
    })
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
