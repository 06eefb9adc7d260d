//! The quality predictor's model (thesis §5.3, SPEC §8): a random forest regressor from
//! smartcore. 200 trees are grown as several smaller forests in parallel (each tree is grown
//! independently anyway), and predictions are the mean over every tree.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use smartcore::ensemble::random_forest_regressor::{RandomForestRegressor, RandomForestRegressorParameters};
use smartcore::linalg::basic::matrix::DenseMatrix;
use sylva_env::error::{Error, Result};

/// Forest hyper-parameters (thesis: 200 trees, max_features 3, min_samples_leaf 1, no depth
/// limit).
#[derive(Clone, Debug, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct ForestConfig {
    /// Trees in the forest, over all `parts` (thesis: 200).
    pub trees: usize,
    /// Features drawn as split candidates at each node (smartcore's `m`, at most the feature count;
    /// thesis: 3).
    pub max_features: usize,
    /// Fewest training samples a leaf may hold (thesis: 1).
    pub min_samples_leaf: usize,
    /// Trees are grown in this many independent forests at once.
    pub parts: usize,
    /// Share of the samples used for training (the rest is the test split).
    pub train_share: f64,
    /// At most this many samples per set (uniformly subsampled); 0 = all.
    pub max_samples: usize,
    /// Permutations per feature for the permutation importance.
    pub permutations: usize,
    /// Seed of the trees (part p grows with `seed · 1000 + p`); the viewpoint study also seeds its
    /// train/test shuffle and the permutation importance with it.
    pub seed: u64,
}

impl ForestConfig {
    /// Check every range; `features` is the input count (`max_features` is at most that).
    pub fn validate(&self, f: &str, features: usize) -> sylva_env::Result<()> {
        use sylva_env::error::check_range;
        check_range(f, "predictor.forest.trees", self.trees, 1, 10_000)?;
        check_range(f, "predictor.forest.max_features", self.max_features, 1, features)?;
        check_range(f, "predictor.forest.min_samples_leaf", self.min_samples_leaf, 1, 100_000)?;
        check_range(f, "predictor.forest.parts", self.parts, 1, self.trees.min(256))?;
        check_range(f, "predictor.forest.train_share", self.train_share, 0.05, 0.95)?;
        check_range(f, "predictor.forest.max_samples", self.max_samples, 0, 10_000_000)?;
        check_range(f, "predictor.forest.permutations", self.permutations, 1, 1000)
    }
}

impl Default for ForestConfig {
    fn default() -> Self {
        ForestConfig {
            trees: 200,
            max_features: 3,
            min_samples_leaf: 1,
            parts: 8,
            train_share: 0.9,
            max_samples: 0,
            permutations: 5,
            seed: 1,
        }
    }
}

type Rf = RandomForestRegressor<f64, f64, DenseMatrix<f64>, Vec<f64>>;

/// A fitted forest with the min–max normalization of its training inputs.
pub struct Forest {
    parts: Vec<Rf>,
    /// Per feature, the minimum over the training rows (normalized to 0).
    pub lo: Vec<f64>,
    /// Per feature, the maximum over the training rows (normalized to 1).
    pub hi: Vec<f64>,
}

fn fail(e: impl std::fmt::Display) -> Error {
    Error::input(format!("random forest: {e}"))
}

impl Forest {
    /// Fit on rows `x` (features) and targets `y`; normalization fitted on these rows.
    pub fn fit(x: &[Vec<f64>], y: &[f64], c: &ForestConfig) -> Result<Forest> {
        let d = x[0].len();
        let lo: Vec<f64> = (0..d).map(|k| x.iter().map(|r| r[k]).fold(f64::INFINITY, f64::min)).collect();
        let hi: Vec<f64> = (0..d).map(|k| x.iter().map(|r| r[k]).fold(f64::NEG_INFINITY, f64::max)).collect();
        let mut f = Forest { parts: Vec::new(), lo, hi };
        let xm = DenseMatrix::from_2d_vec(&x.iter().map(|r| f.normalize(r)).collect()).map_err(fail)?;
        let y = y.to_vec();
        let parts = c.parts.clamp(1, c.trees.max(1));
        f.parts = (0..parts)
            .into_par_iter()
            .map(|p| {
                let n = c.trees / parts + usize::from(p < c.trees % parts);
                let params = RandomForestRegressorParameters::default()
                    .with_n_trees(n.max(1))
                    .with_m(c.max_features.min(d))
                    .with_min_samples_leaf(c.min_samples_leaf)
                    .with_seed(c.seed.wrapping_mul(1000).wrapping_add(p as u64));
                RandomForestRegressor::fit(&xm, &y, params).map_err(fail)
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(f)
    }

    /// Min–max normalized features (clamped to [0, 1] outside the training range).
    pub fn normalize(&self, r: &[f64]) -> Vec<f64> {
        r.iter()
            .enumerate()
            .map(|(k, &v)| {
                if self.hi[k] > self.lo[k] {
                    ((v - self.lo[k]) / (self.hi[k] - self.lo[k])).clamp(0.0, 1.0)
                } else {
                    0.0
                }
            })
            .collect()
    }

    /// Predictions for rows `x` of raw features (normalized here): the mean over every tree of every
    /// part; an input error when smartcore rejects the rows.
    pub fn predict(&self, x: &[Vec<f64>]) -> Result<Vec<f64>> {
        let xm = DenseMatrix::from_2d_vec(&x.iter().map(|r| self.normalize(r)).collect()).map_err(fail)?;
        let preds: Vec<Vec<f64>> =
            self.parts.par_iter().map(|p| p.predict(&xm).map_err(fail)).collect::<Result<_>>()?;
        let n = preds.len() as f64;
        Ok((0..x.len()).map(|i| preds.iter().map(|p| p[i]).sum::<f64>() / n).collect())
    }
}

/// Coefficient of determination.
pub fn r2(y: &[f64], pred: &[f64]) -> f64 {
    let mean = y.iter().sum::<f64>() / y.len() as f64;
    let ss_res: f64 = y.iter().zip(pred).map(|(a, b)| (a - b).powi(2)).sum();
    let ss_tot: f64 = y.iter().map(|a| (a - mean).powi(2)).sum();
    1.0 - ss_res / ss_tot
}

/// Permutation importance on a test set: mean drop of R² when one feature is shuffled.
pub fn permutation_importance(
    f: &Forest,
    x: &[Vec<f64>],
    y: &[f64],
    repeats: usize,
    seed: u64,
) -> Result<Vec<f64>> {
    let base = r2(y, &f.predict(x)?);
    let d = x[0].len();
    let mut out = Vec::with_capacity(d);
    for k in 0..d {
        let mut drop = 0.0;
        for rep in 0..repeats.max(1) {
            let mut rng = ChaCha8Rng::seed_from_u64(seed ^ ((k * 131 + rep) as u64));
            let mut col: Vec<f64> = x.iter().map(|r| r[k]).collect();
            for i in (1..col.len()).rev() {
                col.swap(i, rng.random_range(0..=i));
            }
            let xp: Vec<Vec<f64>> = x
                .iter()
                .zip(&col)
                .map(|(r, &v)| {
                    let mut r = r.clone();
                    r[k] = v;
                    r
                })
                .collect();
            drop += base - r2(y, &f.predict(&xp)?);
        }
        out.push(drop / repeats.max(1) as f64);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn r2_and_importance_on_a_known_dependence() {
        // y = 3·x0 + noise-free nonlinearity in x1; x2 and x3 are irrelevant.
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let x: Vec<Vec<f64>> =
            (0..1500).map(|_| (0..4).map(|_| rng.random_range(0.0..1.0)).collect()).collect();
        let y: Vec<f64> = x.iter().map(|r| 3.0 * r[0] + (6.0 * r[1]).sin()).collect();
        assert_eq!(r2(&y, &y), 1.0);
        let mean = y.iter().sum::<f64>() / y.len() as f64;
        assert!(r2(&y, &vec![mean; y.len()]).abs() < 1e-12);
        let c = ForestConfig { trees: 40, parts: 4, ..Default::default() };
        let (train, test) = (1300, 200);
        let f = Forest::fit(&x[..train], &y[..train], &c).unwrap();
        let p = f.predict(&x[train..train + test]).unwrap();
        let score = r2(&y[train..], &p);
        assert!(score > 0.9, "test R² {score}");
        let imp = permutation_importance(&f, &x[train..], &y[train..], 3, 1).unwrap();
        assert!(imp[0] > 0.5 && imp[1] > 0.1, "{imp:?}");
        assert!(imp[2].abs() < 0.05 && imp[3].abs() < 0.05, "{imp:?}");
    }
}
