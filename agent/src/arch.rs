//! The network's architecture as numbers: its sizes (`[net]` of a training config) and the
//! observation/action shape it is built for. Shared by the burn networks (`net`), the ONNX files
//! (`onnx`) and the burn-free runtime (`conv`), so that it needs no burn.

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
