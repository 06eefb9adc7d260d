//! Categorical value and reward supports (MuZero, Schrittwieser et al. 2020, appendix F): a
//! scalar x is squashed by h(x) = sign(x)(√(|x|+1) − 1) + εx and written as a two-hot
//! distribution over the integers −S..=S; the network predicts that distribution and a value
//! is read back as h⁻¹ of its mean.

use serde::{Deserialize, Serialize};

/// ε of the invertible transform (the paper's 0.001).
pub const EPS: f64 = 0.001;

/// h(x) = sign(x)(√(|x|+1) − 1) + εx.
pub fn h(x: f64) -> f64 {
    x.signum() * ((x.abs() + 1.0).sqrt() - 1.0) + EPS * x
}

/// The exact inverse of [`h`]: h⁻¹(y) = sign(y)(((√(1 + 4ε(|y| + 1 + ε)) − 1)/(2ε))² − 1).
pub fn h_inv(y: f64) -> f64 {
    let a = ((1.0 + 4.0 * EPS * (y.abs() + 1.0 + EPS)).sqrt() - 1.0) / (2.0 * EPS);
    y.signum() * (a * a - 1.0)
}

/// A support −size..=size on the h-transformed scale: 2·size + 1 bins.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Support {
    /// S: the support covers the integers −S..=S on the h scale.
    pub size: usize,
}

impl Support {
    /// The support −`size`..=`size`.
    pub fn new(size: usize) -> Self {
        Support { size }
    }

    /// Number of bins.
    pub fn bins(&self) -> usize {
        2 * self.size + 1
    }

    /// The two-hot encoding of h(x) (clamped to the support) into `out` (len = bins).
    pub fn encode_into(&self, x: f64, out: &mut [f32]) {
        debug_assert_eq!(out.len(), self.bins());
        out.fill(0.0);
        let s = self.size as f64;
        let y = h(x).clamp(-s, s);
        let lo = y.floor();
        let frac = y - lo;
        let i = (lo + s) as usize;
        out[i] = (1.0 - frac) as f32;
        if frac > 0.0 {
            out[i + 1] = frac as f32;
        }
    }

    /// The two-hot encoding of h(x) as a new vector of `bins()` probabilities.
    pub fn encode(&self, x: f64) -> Vec<f32> {
        let mut v = vec![0.0; self.bins()];
        self.encode_into(x, &mut v);
        v
    }

    /// h⁻¹ of the mean of a distribution over the bins (`probs` sums to 1).
    pub fn decode(&self, probs: &[f32]) -> f64 {
        debug_assert_eq!(probs.len(), self.bins());
        let s = self.size as f64;
        let mean: f64 = probs.iter().enumerate().map(|(i, &p)| p as f64 * (i as f64 - s)).sum();
        h_inv(mean)
    }

    /// [`Support::decode`] of softmax(`logits`).
    pub fn decode_logits(&self, logits: &[f32]) -> f64 {
        let m = logits.iter().cloned().fold(f32::NEG_INFINITY, f32::max);
        let mut z = 0.0f64;
        let mut mean = 0.0f64;
        let s = self.size as f64;
        for (i, &l) in logits.iter().enumerate() {
            let e = ((l - m) as f64).exp();
            z += e;
            mean += e * (i as f64 - s);
        }
        h_inv(mean / z)
    }

    /// [`Support::decode_logits`] in f32 (the search's hot path; h⁻¹ in f64).
    pub fn decode_logits_f32(&self, logits: &[f32]) -> f32 {
        let m = logits.iter().cloned().fold(f32::NEG_INFINITY, f32::max);
        let (mut z, mut mean) = (0.0f32, 0.0f32);
        let s = self.size as f32;
        for (i, &l) in logits.iter().enumerate() {
            let e = (l - m).exp();
            z += e;
            mean += e * (i as f32 - s);
        }
        h_inv((mean / z) as f64) as f32
    }
}
