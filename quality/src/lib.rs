//! sylva-quality: map quality per cuboid (SPEC §4–§5, thesis §3.1.2, §4.2.1, eq 4.1–4.12) and
//! the global quality Q (eq 6.5), without the simulator. The metric functions take two cuboid
//! views (`&[f32]` + shape) and nothing else; [`evaluate`] cuts two aligned dense arrays into
//! cuboids and applies them; [`degrade`] holds the six degradation models of the metric study.
//! One implementation for the CLI, the studies, the evaluator and the environment (which
//! re-exports this crate as `sylva_env::quality`).
//!
//! ```
//! use sylva_quality::{QualityConfig, evaluate_arrays};
//!
//! // A 4 × 4 ground truth with one occupied column, and a reconstruction that saw it (p = 0.9)
//! // and the free cells (p = 0.1): one cuboid of 4 × 4 voxels of 0.1 m, mapped perfectly.
//! let gt: Vec<f32> = (0..16).map(|i| if i % 4 == 1 { 1.0 } else { 0.0 }).collect();
//! let rec: Vec<f32> = gt.iter().map(|&g| if g > 0.5 { 0.9 } else { 0.1 }).collect();
//! let (cuboids, q) = evaluate_arrays(&[4, 4], gt, rec, 0.1, 4, &QualityConfig::default()).unwrap();
//! assert_eq!(cuboids.len(), 1);
//! assert_eq!(q.q, 1.0);
//! ```

// Stencils over array axes and the six-element metric tables read best with an index.
#![allow(clippy::needless_range_loop)]
#![warn(missing_docs)]

pub mod degrade;
pub mod edt;
pub mod wd;

pub use wd::SinkhornConfig;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use sylva_core::error::{Error, Result, check_range};

/// Metric constants (SPEC §5 defaults).
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct QualityConfig {
    /// Occupancy threshold p̂: U_rec = voxels with p > p̂.
    pub threshold: f32,
    /// Registration distance d_r, metres.
    pub reg_dist: f64,
    /// DKL clamping margin m.
    pub margin: f64,
    /// A cuboid is observed iff some voxel has |p − 0.5| ≥ this.
    pub observed_delta: f32,
    /// The Sinkhorn settings of WD_occ (SPEC §5, eq 4.11).
    pub sinkhorn: SinkhornConfig,
}

impl Default for QualityConfig {
    fn default() -> Self {
        QualityConfig {
            threshold: 0.8,
            reg_dist: 0.1,
            margin: 1e-12,
            observed_delta: 0.1,
            sinkhorn: SinkhornConfig::default(),
        }
    }
}

impl sylva_core::Validate for QualityConfig {
    fn validate(&self, f: &str) -> Result<()> {
        check_range(f, "threshold", self.threshold, 0.5, 0.999)?;
        check_range(f, "reg_dist", self.reg_dist, 0.0, 100.0)?;
        check_range(f, "margin", self.margin, 1e-300, 0.1)?;
        check_range(f, "observed_delta", self.observed_delta, 0.0, 0.5)?;
        check_range(f, "sinkhorn.alpha", self.sinkhorn.alpha, 1e-3, 1e6)?;
        check_range(f, "sinkhorn.max_iter", self.sinkhorn.max_iter, 1, 1_000_000)?;
        check_range(f, "sinkhorn.check_every", self.sinkhorn.check_every, 1, 1_000_000)?;
        Ok(())
    }
}

/// A cuboid's geometry: voxels per side per axis and the voxel size in metres.
#[derive(Clone, Copy, Debug)]
pub struct CuboidShape<'a> {
    /// Voxels per side, one entry per axis (2 or 3).
    pub shape: &'a [usize],
    /// Voxel size, metres.
    pub res: f64,
}

impl CuboidShape<'_> {
    /// Voxels in the cuboid (N of SPEC §5).
    pub fn len(&self) -> usize {
        self.shape.iter().product()
    }

    /// Whether the cuboid has no voxel.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// √D · RES: the worst AHD (the cuboid's diagonal for a cube).
    pub fn worst_ahd(&self) -> f64 {
        self.res * self.shape.iter().map(|&n| (n * n) as f64).sum::<f64>().sqrt()
    }
}

/// Whether a cuboid was observed: some voxel with |p − 0.5| ≥ δ (SPEC §4). Compared with a
/// 1e-6 tolerance: a single miss gives p = 0.4, which is 0.099999994 from 0.5 in f32.
pub fn is_observed(rec: &[f32], delta: f32) -> bool {
    let d = delta as f64 - 1e-6;
    rec.iter().any(|&p| (p as f64 - 0.5).abs() >= d)
}

/// Distances (metres) from every voxel of the cuboid to the nearest voxel of the set `mask`.
fn distances(mask: &[bool], c: CuboidShape) -> Vec<f64> {
    let mut d = Vec::with_capacity(mask.len());
    edt::squared_edt(mask, c.shape, &mut d);
    d.iter_mut().for_each(|x| *x = x.sqrt() * c.res);
    d
}

/// The surface sets: U_rec (p > p̂) and U_gt (gt > 0.5).
fn sets(rec: &[f32], gt: &[f32], p_hat: f32) -> (Vec<bool>, Vec<bool>) {
    (rec.iter().map(|&p| p > p_hat).collect(), gt.iter().map(|&g| g > 0.5).collect())
}

/// Surface coverage (eq 4.1–4.2): share of U_gt within d_r of U_rec; 0 if U_rec is empty.
pub fn cov(rec: &[f32], gt: &[f32], c: CuboidShape, cfg: &QualityConfig) -> f64 {
    let (ur, ug) = sets(rec, gt, cfg.threshold);
    if !ur.contains(&true) {
        return 0.0;
    }
    share_within(&ug, &distances(&ur, c), cfg.reg_dist)
}

/// Reconstruction accuracy (eq 4.3–4.4): share of U_rec within d_r of U_gt; 0 if U_rec is
/// empty (no reconstruction is the worst accuracy).
pub fn acc(rec: &[f32], gt: &[f32], c: CuboidShape, cfg: &QualityConfig) -> f64 {
    let (ur, ug) = sets(rec, gt, cfg.threshold);
    if !ur.contains(&true) || !ug.contains(&true) {
        return 0.0;
    }
    share_within(&ur, &distances(&ug, c), cfg.reg_dist)
}

fn share_within(from: &[bool], dist_to_other: &[f64], d_r: f64) -> f64 {
    let n = from.iter().filter(|&&f| f).count();
    if n == 0 {
        return 0.0;
    }
    // A relative hair of tolerance: d_r = 0.1 m must include neighbours 0.1 m away even when
    // the voxel size went through f32 (0.100000001 m).
    let lim = d_r * (1.0 + 1e-6);
    let k = from.iter().zip(dist_to_other).filter(|(f, d)| **f && **d <= lim).count();
    k as f64 / n as f64
}

/// Average Hausdorff distance (eq 4.5–4.7); √D·RES when U_rec (or U_gt) is empty.
pub fn ahd(rec: &[f32], gt: &[f32], c: CuboidShape, cfg: &QualityConfig) -> f64 {
    let (ur, ug) = sets(rec, gt, cfg.threshold);
    if !ur.contains(&true) || !ug.contains(&true) {
        return c.worst_ahd();
    }
    ahd_of(&ur, &ug, &distances(&ur, c), c)
}

/// AHD of two non-empty sets, given the distances to U_rec (what COV needs too).
fn ahd_of(ur: &[bool], ug: &[bool], to_rec: &[f64], c: CuboidShape) -> f64 {
    let mean_to = |from: &[bool], d: &[f64]| {
        let (s, n) =
            from.iter().zip(d).filter(|(f, _)| **f).fold((0.0, 0usize), |(s, n), (_, d)| (s + d, n + 1));
        s / n as f64
    };
    let d_ps = mean_to(ur, &distances(ug, c));
    let d_sp = mean_to(ug, to_rec);
    d_ps.max(d_sp)
}

/// COV and AHD of one cuboid whose ground truth has an occupied voxel, from one set split and
/// one distance transform to U_rec shared by both (the same values as `cov` and `ahd`).
fn cov_ahd(rec: &[f32], gt: &[f32], c: CuboidShape, cfg: &QualityConfig) -> (f64, f64) {
    let (ur, ug) = sets(rec, gt, cfg.threshold);
    if !ur.contains(&true) {
        return (0.0, c.worst_ahd());
    }
    let to_rec = distances(&ur, c);
    let cov = share_within(&ug, &to_rec, cfg.reg_dist);
    let ahd = if ug.contains(&true) { ahd_of(&ur, &ug, &to_rec, c) } else { c.worst_ahd() };
    (cov, ahd)
}

/// Cohen's kappa (eq 4.8–4.9) of C_rec binarized at p̂ against C_gt; when N = f_c, 1 if the
/// two agree everywhere else 0.
pub fn kap(rec: &[f32], gt: &[f32], cfg: &QualityConfig) -> f64 {
    let (mut tp, mut tn, mut fp, mut fnn) = (0u64, 0u64, 0u64, 0u64);
    for (&p, &g) in rec.iter().zip(gt) {
        match (p > cfg.threshold, g > 0.5) {
            (true, true) => tp += 1,
            (false, false) => tn += 1,
            (true, false) => fp += 1,
            (false, true) => fnn += 1,
        }
    }
    let n = rec.len() as f64;
    let (tp, tn, fp, fnn) = (tp as f64, tn as f64, fp as f64, fnn as f64);
    let fc = ((tn + fnn) * (tn + fp) + (fp + tp) * (fnn + tp)) / n;
    if n == fc {
        return if tp + tn == n { 1.0 } else { 0.0 };
    }
    (tp + tn - fc) / (n - fc)
}

/// Sum of the voxel-wise Kullback–Leibler divergences (eq 4.10), p and g clamped to [m, 1−m]:
/// Σ (1 − p) ln((1 − p)/(1 − g)) + p ln(p/g).
pub fn dkl(rec: &[f32], gt: &[f32], cfg: &QualityConfig) -> f64 {
    let m = cfg.margin;
    let clamp = |x: f32| (x as f64).clamp(m, 1.0 - m);
    let (g0, g1) = (clamp(0.0), clamp(1.0));
    // A non-short-circuiting fold, so that it vectorizes.
    if !gt.iter().fold(true, |b, &g| b & ((g == 0.0) | (g == 1.0))) {
        // Soft ground truth: no memo.
        return rec.iter().zip(gt).map(|(&p, &g)| dkl_term(clamp(p), clamp(g))).sum();
    }
    // Terms repeat: maps hold few distinct probabilities (unknown is exactly 0.5, log-odds move
    // in fixed steps) and the ground truth is 0 or 1. A small direct-mapped memo keyed by p
    // holds the term for g = 0 and g = 1 side by side, so a voxel costs a lookup, not four ln().
    const SLOTS: usize = 64;
    let mut key = [u32::MAX; SLOTS];
    let mut val = [0.0f64; 2 * SLOTS];
    let mut look = |p0: f32, g: f32| {
        let bits = p0.to_bits();
        // Multiplicative hashing: the top 6 bits of the product.
        let h = (bits.wrapping_mul(0x9E37_79B1) >> 26) as usize;
        if key[h] != bits {
            key[h] = bits;
            [val[2 * h], val[2 * h + 1]] = dkl_terms(clamp(p0), g0, g1);
        }
        // Bit 29 of 1.0f32 is set, of 0.0 clear.
        val[2 * h + ((g.to_bits() >> 29) & 1) as usize]
    };
    // Four partial sums: one accumulator would chain every voxel on the add latency.
    let (mut s0, mut s1, mut s2, mut s3) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    let (rc, gc) = (rec.chunks_exact(4), gt.chunks_exact(4));
    let (rr, gr) = (rc.remainder(), gc.remainder());
    for (r, g) in rc.zip(gc) {
        s0 += look(r[0], g[0]);
        s1 += look(r[1], g[1]);
        s2 += look(r[2], g[2]);
        s3 += look(r[3], g[3]);
    }
    for (&r, &g) in rr.iter().zip(gr) {
        s0 += look(r, g);
    }
    (s0 + s1) + (s2 + s3)
}

/// One voxel's term of DKL (eq 4.10), p and g already clamped.
fn dkl_term(p: f64, g: f64) -> f64 {
    (1.0 - p) * ((1.0 - p).ln() - (1.0 - g).ln()) + p * (p.ln() - g.ln())
}

/// DKL's voxel term for p against g0 and g1. Out of line and cold: the `ln` calls clobber every
/// vector register, and inlined they made the hot loop keep its sums on the stack.
#[cold]
#[inline(never)]
fn dkl_terms(p: f64, g0: f64, g1: f64) -> [f64; 2] {
    [dkl_term(p, g0), dkl_term(p, g1)]
}

/// WD_occ (eq 4.11): Sinkhorn distance between the occupancy histograms (rec → gt).
pub fn wd_occ(rec: &[f32], gt: &[f32], c: CuboidShape, cfg: &QualityConfig) -> f64 {
    let a = wd::occ_histogram(rec, cfg.sinkhorn.eps);
    let b = wd::occ_histogram(gt, cfg.sinkhorn.eps);
    wd::sinkhorn_separable(&a, &b, c.shape, &cfg.sinkhorn).0
}

/// `wd_occ` of many (rec, gt) pairs on one thread, batched over SIMD lanes (`wd::sinkhorn_many`);
/// each value bit-identical to a lone `wd_occ`.
pub fn wd_occ_many(pairs: &[(&[f32], &[f32])], c: CuboidShape, cfg: &QualityConfig) -> Vec<f64> {
    let hist: Vec<(Vec<f64>, Vec<f64>)> = pairs
        .iter()
        .map(|(r, g)| (wd::occ_histogram(r, cfg.sinkhorn.eps), wd::occ_histogram(g, cfg.sinkhorn.eps)))
        .collect();
    let refs: Vec<(&[f64], &[f64])> = hist.iter().map(|(a, b)| (a.as_slice(), b.as_slice())).collect();
    wd::sinkhorn_many(&refs, c.shape, &cfg.sinkhorn).into_iter().map(|(v, _)| v).collect()
}

/// L1 norm (eq 4.12): Σ p over the cuboid (for U_empty).
pub fn l1(rec: &[f32]) -> f64 {
    rec.iter().map(|&p| p as f64).sum()
}

/// Which set a cuboid belongs to (by its ground truth).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Set {
    /// U_occ: the ground truth holds at least one occupied voxel (SPEC §4).
    Occ,
    /// U_empty: the ground truth holds no occupied voxel (SPEC §4).
    Empty,
}

impl Set {
    /// `occ` or `empty`, as reports write the set.
    pub fn name(&self) -> &'static str {
        match self {
            Set::Occ => "occ",
            Set::Empty => "empty",
        }
    }
}

/// The metrics of one cuboid; those that do not apply to its set are `None`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Metrics {
    /// Surface coverage COV (eq 4.1–4.2) in [0, 1], U_occ only; higher is better.
    pub cov: Option<f64>,
    /// Reconstruction accuracy ACC (eq 4.3–4.4) in [0, 1], U_occ only; higher is better.
    pub acc: Option<f64>,
    /// Average Hausdorff distance AHD (eq 4.5–4.7), metres, U_occ only; lower is better.
    pub ahd: Option<f64>,
    /// Cohen's kappa KAP (eq 4.8–4.9) in [−1, 1], U_occ only; higher is better.
    pub kap: Option<f64>,
    /// Summed Kullback–Leibler divergence DKL (eq 4.10), U_occ only; lower is better.
    pub dkl: Option<f64>,
    /// Sinkhorn distance WD_occ (eq 4.11), squared voxel units, U_occ only; lower is better.
    pub wd_occ: Option<f64>,
    /// L1 norm Σ p (eq 4.12), U_empty only; lower is better.
    pub l1: Option<f64>,
}

impl Metrics {
    /// Column names of `values`, in report order.
    pub const NAMES: [&'static str; 7] = ["cov", "acc", "ahd", "kap", "dkl", "wd_occ", "l1"];

    /// The seven metrics in `NAMES` order.
    pub fn values(&self) -> [Option<f64>; 7] {
        [self.cov, self.acc, self.ahd, self.kap, self.dkl, self.wd_occ, self.l1]
    }
}

/// Per-voxel maximum of DKL with the SPEC's margin: ln((1 − m)/m) ≈ 27.631.
pub fn worst_dkl_per_voxel(m: f64) -> f64 {
    (1.0 - 2.0 * m) * ((1.0 - m) / m).ln()
}

/// All metrics of one cuboid pair (thesis Algorithm 1): U_occ → COV, ACC, AHD, KAP, DKL, WD_occ;
/// U_empty → L1; an unobserved cuboid takes the worst value of each (SPEC §5).
pub fn cuboid_metrics(rec: &[f32], gt: &[f32], c: CuboidShape, cfg: &QualityConfig) -> (Set, bool, Metrics) {
    let (set, observed, mut m) = metrics_but_wd(rec, gt, c, cfg);
    if set == Set::Occ {
        m.wd_occ = Some(wd_occ(wd_rec(rec, observed).as_ref(), gt, c, cfg));
    }
    (set, observed, m)
}

/// The reconstruction WD_occ compares: the cuboid itself, or for an unobserved one the uniform
/// 0.5 whose distance is the worst value.
fn wd_rec(rec: &[f32], observed: bool) -> std::borrow::Cow<'_, [f32]> {
    if observed { rec.into() } else { vec![0.5f32; rec.len()].into() }
}

/// `cuboid_metrics` without WD_occ (left `None`), which callers with many cuboids batch.
fn metrics_but_wd(rec: &[f32], gt: &[f32], c: CuboidShape, cfg: &QualityConfig) -> (Set, bool, Metrics) {
    metrics_of(rec, gt, c, cfg, false)
}

/// Only what Q, Q_AHD and Q_all need (eq 6.5): COV and AHD in U_occ, L1 in U_empty, with the
/// same worst values for unobserved cuboids; the other metrics `None`.
pub fn q_metrics(rec: &[f32], gt: &[f32], c: CuboidShape, cfg: &QualityConfig) -> (Set, bool, Metrics) {
    metrics_of(rec, gt, c, cfg, true)
}

fn metrics_of(
    rec: &[f32],
    gt: &[f32],
    c: CuboidShape,
    cfg: &QualityConfig,
    q_only: bool,
) -> (Set, bool, Metrics) {
    let set = if gt.iter().any(|&g| g > 0.5) { Set::Occ } else { Set::Empty };
    let observed = is_observed(rec, cfg.observed_delta);
    let n = rec.len() as f64;
    let unless_q = |f: &dyn Fn() -> f64| if q_only { None } else { Some(f()) };
    let m = match (set, observed) {
        (Set::Occ, true) => {
            let (cov, ahd) = cov_ahd(rec, gt, c, cfg);
            Metrics {
                cov: Some(cov),
                acc: unless_q(&|| acc(rec, gt, c, cfg)),
                ahd: Some(ahd),
                kap: unless_q(&|| kap(rec, gt, cfg)),
                dkl: unless_q(&|| dkl(rec, gt, cfg)),
                ..Default::default()
            }
        }
        (Set::Occ, false) => Metrics {
            cov: Some(0.0),
            acc: unless_q(&|| 0.0),
            ahd: Some(c.worst_ahd()),
            kap: unless_q(&|| -1.0),
            dkl: unless_q(&|| worst_dkl_per_voxel(cfg.margin) * n),
            ..Default::default()
        },
        (Set::Empty, true) => Metrics { l1: Some(l1(rec)), ..Default::default() },
        (Set::Empty, false) => Metrics { l1: Some(n), ..Default::default() },
    };
    (set, observed, m)
}

/// One cuboid of an evaluated map.
#[derive(Clone, Debug, Serialize)]
pub struct CuboidQuality {
    /// Cuboid indices (2 or 3 of them).
    pub index: Vec<usize>,
    /// U_occ or U_empty, decided by the ground truth.
    pub set: Set,
    /// Whether some voxel of the reconstruction has |p − 0.5| ≥ `observed_delta` (SPEC §4).
    pub observed: bool,
    /// The cuboid's metrics; an unobserved cuboid holds the worst values (SPEC §5).
    #[serde(flatten)]
    pub metrics: Metrics,
}

/// Q and its variants (eq 6.5; SPEC §5) over a set of cuboids.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Summary {
    /// (Σ_occ COV + Σ_empty (1 − L1/N)) / (n + m) over the observed cuboids.
    pub q: f64,
    /// The same with 1 − AHD/(√D·RES) in U_occ.
    pub q_ahd: f64,
    /// Q over every cuboid, unobserved ones at their worst values.
    pub q_all: f64,
    /// Cuboids summarized (the denominator of Q_all).
    pub cuboids: usize,
    /// Observed cuboids among them (the denominator n + m of Q and Q_AHD).
    pub observed: usize,
    /// Mean COV over the observed U_occ cuboids (Q's occupied part) and their number.
    pub q_occ: f64,
    /// Observed U_occ cuboids (n of eq 6.5).
    pub n_occ: usize,
    /// Mean 1 − L1/N over the observed U_empty cuboids (Q's empty part) and their number.
    pub q_empty: f64,
    /// Observed U_empty cuboids (m of eq 6.5).
    pub n_empty: usize,
    /// qroi (SPEC §10): the sum of the observed cuboids' Q terms over *every* cuboid of the
    /// set, an unobserved one counting 0, i.e. Q × observed / cuboids — how much good map there
    /// is, the ground-truth counterpart of the heatmap total.
    pub qroi: f64,
    /// qroi's U_occ part (SPEC §10): the observed U_occ cuboids' COV summed over every U_occ
    /// cuboid (by the ground truth) of the set, an unobserved one counting 0; 0 without U_occ.
    pub qocc: f64,
    /// qroi's U_empty part: the observed U_empty cuboids' 1 − L1/N summed over every U_empty
    /// cuboid of the set; 0 without U_empty.
    pub qempty: f64,
    /// Cuboids of the set in U_occ (observed or not): qocc's denominator.
    pub cuboids_occ: usize,
}

/// Q as the thesis writes eq 6.5: COV and L1 normalized by their minimum and maximum over the
/// observed cuboids of each set (not SPEC §5's fixed bounds, which keep Q comparable across
/// maps). A set whose values are all equal normalizes to 0 (COV) and 1 − 0 (L1). Reported
/// beside Q to study how the normalization changes policy comparisons.
pub fn q_minmax(cuboids: &[CuboidQuality]) -> f64 {
    let obs: Vec<&CuboidQuality> = cuboids.iter().filter(|c| c.observed).collect();
    let range = |set: Set, get: fn(&Metrics) -> Option<f64>| {
        obs.iter()
            .filter(|c| c.set == set)
            .filter_map(|c| get(&c.metrics))
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)))
    };
    let (c0, c1) = range(Set::Occ, |m| m.cov);
    let (l0, l1) = range(Set::Empty, |m| m.l1);
    let norm = |v: f64, lo: f64, hi: f64| if hi > lo { (v - lo) / (hi - lo) } else { 0.0 };
    let total: f64 = obs
        .iter()
        .map(|c| match c.set {
            Set::Occ => norm(c.metrics.cov.unwrap_or(0.0), c0, c1),
            Set::Empty => 1.0 - norm(c.metrics.l1.unwrap_or(0.0), l0, l1),
        })
        .sum();
    if obs.is_empty() { 0.0 } else { total / obs.len() as f64 }
}

/// A cuboid's term of Q (eq 6.5): COV in U_occ, 1 − L1/N in U_empty, N = `n_voxels` (a missing
/// metric at its worst value).
pub fn q_term(set: Set, m: &Metrics, n_voxels: f64) -> f64 {
    match set {
        Set::Occ => m.cov.unwrap_or(0.0),
        Set::Empty => 1.0 - m.l1.unwrap_or(n_voxels) / n_voxels,
    }
}

/// Q, Q_AHD, Q_all of `cuboids`, each of `n_voxels` voxels and worst AHD `worst_ahd`.
pub fn summarize(cuboids: &[CuboidQuality], n_voxels: usize, worst_ahd: f64) -> Summary {
    let term = |c: &CuboidQuality, use_ahd: bool| match c.set {
        Set::Occ if use_ahd => 1.0 - c.metrics.ahd.unwrap_or(worst_ahd) / worst_ahd,
        set => q_term(set, &c.metrics, n_voxels as f64),
    };
    let obs: Vec<&CuboidQuality> = cuboids.iter().filter(|c| c.observed).collect();
    let mean =
        |it: &mut dyn Iterator<Item = f64>, n: usize| if n == 0 { 0.0 } else { it.sum::<f64>() / n as f64 };
    let (occ, empty): (Vec<&CuboidQuality>, Vec<&CuboidQuality>) =
        obs.iter().partition(|c| c.set == Set::Occ);
    let all_occ = cuboids.iter().filter(|c| c.set == Set::Occ).count();
    Summary {
        q_occ: mean(&mut occ.iter().map(|c| term(c, false)), occ.len()),
        n_occ: occ.len(),
        q_empty: mean(&mut empty.iter().map(|c| term(c, false)), empty.len()),
        n_empty: empty.len(),
        q: mean(&mut obs.iter().map(|c| term(c, false)), obs.len()),
        q_ahd: mean(&mut obs.iter().map(|c| term(c, true)), obs.len()),
        q_all: mean(&mut cuboids.iter().map(|c| term(c, false)), cuboids.len()),
        qroi: mean(&mut obs.iter().map(|c| term(c, false)), cuboids.len()),
        qocc: mean(&mut occ.iter().map(|c| term(c, false)), all_occ),
        qempty: mean(&mut empty.iter().map(|c| term(c, false)), cuboids.len() - all_occ),
        cuboids_occ: all_occ,
        cuboids: cuboids.len(),
        observed: obs.len(),
    }
}

/// Evaluate every cuboid of aligned reconstruction and ground-truth arrays (C order, `shape`
/// voxels of `res` metres; each dimension a multiple of `n`), cuboids in C order, in
/// parallel. `keep(index)` selects the cuboids (e.g. a region of interest).
pub fn evaluate<const D: usize>(
    rec: &[f32],
    gt: &[f32],
    shape: [usize; D],
    res: f64,
    n: usize,
    cfg: &QualityConfig,
    keep: impl Fn(&[usize; D]) -> bool + Sync,
) -> Vec<CuboidQuality> {
    assert_eq!(rec.len(), gt.len(), "arrays must be aligned");
    assert_eq!(rec.len(), shape.iter().product::<usize>(), "the arrays hold `shape`'s voxels");
    assert!(shape.iter().all(|&s| s % n == 0), "dims must be multiples of the cuboid");
    let counts: [usize; D] = shape.map(|s| s / n);
    let side = [n; D];
    let c = CuboidShape { shape: &side, res };
    let at = |g: &[f32], idx: [usize; D]| {
        extract_rows(idx, n, |v, out| {
            let i = linear(&shape, v);
            out.extend_from_slice(&g[i..i + n])
        })
    };
    let mut cubs: Vec<CuboidQuality> = (0..counts.iter().product::<usize>())
        .into_par_iter()
        .filter_map(|ci| {
            let idx = unlinear(&counts, ci);
            if !keep(&idx) {
                return None;
            }
            let (r, g) = (at(rec, idx), at(gt, idx));
            let (set, observed, metrics) = metrics_but_wd(&r, &g, c, cfg);
            Some(CuboidQuality { index: idx.to_vec(), set, observed, metrics })
        })
        .collect();
    // WD_occ in batches (SIMD lanes, `wd_occ_many`); chunks long enough that lanes rarely idle
    // at a chunk's end.
    let mut occ: Vec<&mut CuboidQuality> = cubs.iter_mut().filter(|q| q.set == Set::Occ).collect();
    occ.par_chunks_mut(64).for_each(|chunk| {
        let data: Vec<(Vec<f32>, Vec<f32>)> = chunk
            .iter()
            .map(|q| {
                let idx: [usize; D] = std::array::from_fn(|a| q.index[a]);
                (wd_rec(&at(rec, idx), q.observed).into_owned(), at(gt, idx))
            })
            .collect();
        let pairs: Vec<(&[f32], &[f32])> = data.iter().map(|(r, g)| (r.as_slice(), g.as_slice())).collect();
        for (q, w) in chunk.iter_mut().zip(wd_occ_many(&pairs, c, cfg)) {
            q.metrics.wd_occ = Some(w);
        }
    });
    cubs
}

/// The C-order index of cell `c` of an array of `shape`.
fn linear<const D: usize>(shape: &[usize; D], c: [usize; D]) -> usize {
    (0..D).fold(0, |i, a| i * shape[a] + c[a])
}

/// The cell of C-order index `i` of an array of `shape`.
fn unlinear<const D: usize>(shape: &[usize; D], mut i: usize) -> [usize; D] {
    let mut c = [0; D];
    for a in (0..D).rev() {
        c[a] = i % shape[a];
        i /= shape[a];
    }
    c
}

/// The values of cuboid `idx` (n cells per side), C order, a row at a time: `row(first, out)`
/// appends the n values of the row along the last axis that starts at cell `first`. Why:
/// a row of a C-order array is one slice, and a map can read a row without a per-cell index.
pub fn extract_rows<const D: usize>(
    idx: [usize; D],
    n: usize,
    mut row: impl FnMut([usize; D], &mut Vec<f32>),
) -> Vec<f32> {
    let total = n.pow(D as u32);
    let mut out = Vec::with_capacity(total);
    let mut local = [0usize; D];
    for _ in 0..total / n.max(1) {
        row(std::array::from_fn(|a| idx[a] * n + local[a]), &mut out);
        for a in (0..D - 1).rev() {
            local[a] += 1;
            if local[a] < n {
                break;
            }
            local[a] = 0;
        }
    }
    out
}

/// Evaluate two aligned C-order arrays of `shape` (2D or 3D) with cuboids of `n` voxels per
/// side and voxels of `res` metres: every cuboid and the summary. Errors name what is wrong
/// (the caller adds the file names).
pub fn evaluate_arrays(
    shape: &[usize],
    gt: Vec<f32>,
    rec: Vec<f32>,
    res: f64,
    n: usize,
    cfg: &QualityConfig,
) -> Result<(Vec<CuboidQuality>, Summary)> {
    if n == 0 {
        return Err(Error::input("--cuboid must be at least 1"));
    }
    if let Some(d) = shape.iter().find(|&&d| d % n != 0) {
        return Err(Error::input(format!(
            "shape {shape:?}: dimension {d} is not a multiple of the cuboid side {n} (--cuboid)"
        )));
    }
    let side = vec![n; shape.len()];
    let worst = CuboidShape { shape: &side, res }.worst_ahd();
    let n_vox = side.iter().product();
    let cubs = match shape.len() {
        2 => evaluate(&rec, &gt, [shape[0], shape[1]], res, n, cfg, |_| true),
        3 => evaluate(&rec, &gt, [shape[0], shape[1], shape[2]], res, n, cfg, |_| true),
        d => return Err(Error::input(format!("{d}-dimensional arrays: expected 2D or 3D"))),
    };
    let summary = summarize(&cubs, n_vox, worst);
    Ok((cubs, summary))
}

/// A human-readable report: each cuboid when there are few, else the means per set, then Q.
pub fn table(cubs: &[CuboidQuality], s: &Summary) -> String {
    use std::fmt::Write;
    let mut out = String::new();
    let cells = |v: [Option<f64>; 7]| -> String {
        v.iter()
            .map(|x| x.map(|x| format!("{x:>9.4}")).unwrap_or_else(|| format!("{:>9}", "-")))
            .collect::<Vec<_>>()
            .join(" ")
    };
    let head: String =
        ["COV", "ACC", "AHD", "KAP", "DKL", "WD_occ", "L1"].map(|h| format!("{h:>9}")).join(" ");
    if cubs.len() <= 20 {
        let _ = writeln!(out, "{:<14} {:<6} {:<5} {head}", "cuboid", "set", "obs");
        for c in cubs {
            let obs = if c.observed { "yes" } else { "no" };
            let _ = writeln!(
                out,
                "{:<14} {:<6} {obs:<5} {}",
                format!("{:?}", c.index),
                c.set.name(),
                cells(c.metrics.values())
            );
        }
    } else {
        let _ = writeln!(out, "{:<22} {head}", "means over observed");
        for set in [Set::Occ, Set::Empty] {
            let seen: Vec<&CuboidQuality> = cubs.iter().filter(|c| c.set == set && c.observed).collect();
            let total = cubs.iter().filter(|c| c.set == set).count();
            let means: [Option<f64>; 7] = std::array::from_fn(|k| {
                let v: Vec<f64> = seen.iter().filter_map(|c| c.metrics.values()[k]).collect();
                (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
            });
            let label = format!("{} {}/{}", set.name(), seen.len(), total);
            let _ = writeln!(out, "{label:<22} {}", cells(means));
        }
    }
    let _ = writeln!(
        out,
        "Q {:.4}   Q_AHD {:.4}   Q_all {:.4}   ({} cuboids, {} observed)",
        s.q, s.q_ahd, s.q_all, s.cuboids, s.observed
    );
    out
}
