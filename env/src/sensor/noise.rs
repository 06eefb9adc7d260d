//! The range-noise mixture of thesis Table 3.1 (SPEC §2).

use crate::error::{Result, check_range};
use rand::RngExt;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

/// Per-point range noise: a mixture of a small Gaussian, an always-closer error growing with
/// range, and rare uniform outliers.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RangeNoise {
    /// σ of the main Gaussian component (m); its share is 1 − short_share − random_share.
    pub sigma: f32,
    /// Share of "short" returns: r = r₀ − |N(0, (short_rel_sigma·r₀)²)|.
    pub short_share: f32,
    /// σ of the short error relative to the exact range: σ = short_rel_sigma·r₀ (SPEC §2: 0.01).
    pub short_rel_sigma: f32,
    /// Share of outliers: r ~ U(r_min, r₀ + random_over).
    pub random_share: f32,
    /// How far past the exact range an outlier may land, metres (SPEC §2: 0.03).
    pub random_over: f32,
    /// `false` turns all noise off (exact ranges).
    pub enabled: bool,
}

impl Default for RangeNoise {
    fn default() -> Self {
        RangeNoise {
            sigma: 0.008,
            short_share: 0.039,
            short_rel_sigma: 0.01,
            random_share: 0.001,
            random_over: 0.03,
            enabled: true,
        }
    }
}

/// Which component of the mixture produced a sample.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Component {
    /// The main Gaussian, r₀ + N(0, σ²); also reported when noise is disabled (exact range).
    Gaussian,
    /// The always-closer error, r₀ − |N(0, (short_rel_sigma·r₀)²)|.
    Short,
    /// The uniform outlier, r ~ U(r_min, r₀ + random_over).
    Random,
}

impl RangeNoise {
    /// Check every field's range; the error names the file `f` and the key.
    pub fn validate(&self, f: &str) -> Result<()> {
        check_range(f, "range_noise.sigma", self.sigma, 0.0, 1.0)?;
        check_range(f, "range_noise.short_share", self.short_share, 0.0, 1.0)?;
        check_range(f, "range_noise.short_rel_sigma", self.short_rel_sigma, 0.0, 1.0)?;
        check_range(f, "range_noise.random_share", self.random_share, 0.0, 1.0 - self.short_share)?;
        check_range(f, "range_noise.random_over", self.random_over, 0.0, 10.0)?;
        Ok(())
    }

    /// Sample a noisy range for exact range `r0` (> r_min), and the component used.
    pub fn sample<R: rand::Rng + ?Sized>(&self, r0: f32, r_min: f32, rng: &mut R) -> (f32, Component) {
        if !self.enabled {
            return (r0, Component::Gaussian);
        }
        let u: f32 = rng.random();
        if u < self.random_share {
            (rng.random_range(r_min..=(r0 + self.random_over)), Component::Random)
        } else if u < self.random_share + self.short_share {
            let s = self.short_rel_sigma * r0;
            let e: f32 = if s > 0.0 { Normal::new(0.0, s).unwrap().sample(rng) } else { 0.0 };
            (r0 - e.abs(), Component::Short)
        } else {
            let e: f32 =
                if self.sigma > 0.0 { Normal::new(0.0, self.sigma).unwrap().sample(rng) } else { 0.0 };
            (r0 + e, Component::Gaussian)
        }
    }

    /// A noisy range for exact range `r0` (> `r_min`): `sample` without the component (SPEC §2).
    #[inline]
    pub fn apply<R: rand::Rng + ?Sized>(&self, r0: f32, r_min: f32, rng: &mut R) -> f32 {
        self.sample(r0, r_min, rng).0
    }
}
