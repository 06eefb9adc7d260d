//! The predictor study (thesis §5.3): forests, R², the distilled table, importance, Spearman,
//! confusion.

use super::*;

/// Distil a forest into a lookup table over `bins` quantile bins per feature (edges from the
/// training inputs), and score it on the test split against the forest and against the truth.
fn distill(
    forest: &crate::forest::Forest,
    xtrain: &[Vec<f64>],
    xt: &[Vec<f64>],
    yt: &[f64],
    forest_pred: &[f64],
    bins: usize,
) -> Result<Table> {
    let d = xtrain[0].len();
    let edges: Vec<Vec<f64>> = (0..d)
        .map(|f| {
            let v: Vec<f64> = xtrain.iter().map(|r| r[f]).collect();
            let mut e: Vec<f64> = (0..=bins).map(|k| quantile(&v, k as f64 / bins as f64)).collect();
            e.dedup();
            if e.len() < 2 {
                e.push(e[0] + 1.0);
            }
            e
        })
        .collect();
    let counts: Vec<usize> = edges.iter().map(|e| e.len() - 1).collect();
    let total: usize = counts.iter().product();
    let centres: Vec<Vec<f64>> = (0..total)
        .map(|mut lin| {
            let mut x = vec![0.0; d];
            for f in (0..d).rev() {
                let b = lin % counts[f];
                lin /= counts[f];
                x[f] = 0.5 * (edges[f][b] + edges[f][b + 1]);
            }
            x
        })
        .collect();
    // A cell holds the mean forest prediction over the training samples that fall in it (the
    // forest's average where the data are), else the prediction at its centre.
    let centre_pred = forest.predict(&centres)?;
    let mut t = Table {
        norm_min: forest.lo.clone(),
        norm_max: forest.hi.clone(),
        edges,
        values: vec![0.0; total],
        r2_vs_forest: 0.0,
        r2_test: 0.0,
    };
    let train_pred = forest.predict(xtrain)?;
    let (mut sum, mut cnt) = (vec![0.0f64; total], vec![0usize; total]);
    for (x, p) in xtrain.iter().zip(&train_pred) {
        let c = t.cell(x);
        sum[c] += p;
        cnt[c] += 1;
    }
    t.values =
        (0..total).map(|c| if cnt[c] > 0 { sum[c] / cnt[c] as f64 } else { centre_pred[c] } as f32).collect();
    let tp: Vec<f64> = xt.iter().map(|x| t.predict(x) as f64).collect();
    t.r2_vs_forest = crate::forest::r2(forest_pred, &tp);
    t.r2_test = crate::forest::r2(yt, &tp);
    Ok(t)
}

/// A fitted forest with its test split and R² on both splits.
struct Fitted {
    forest: crate::forest::Forest,
    /// The test split's inputs, targets and the forest's predictions.
    xt: Vec<Vec<f64>>,
    yt: Vec<f64>,
    pred: Vec<f64>,
    r2_train: f64,
    r2_test: f64,
}

/// What the predictor study found for one set (U_occ or U_empty).
pub struct SetFit {
    /// `occ` or `empty`.
    pub set: &'static str,
    /// Observed cuboids of the set.
    pub observed: usize,
    /// Cuboids the forest used (after `max_samples`).
    pub samples: usize,
    /// R² on the train and the test split; None when the set is too small to fit.
    pub r2: Option<(f64, f64)>,
    /// The distilled lookup table (not with `with_z`).
    pub table: Option<Table>,
    /// Permutation importance per feature on the test split.
    pub importance: Vec<(&'static str, f64)>,
    /// 10-class confusion counts on the test split (rows: true class).
    pub confusion: Option<Vec<Vec<usize>>>,
    /// Spearman correlation of the four statistics and the quality (5 × 5).
    pub spearman: Vec<Vec<f64>>,
}

/// R² of one world type's forest per set (`occ`, `empty`): (train, test) or None, and samples.
pub(super) type WorldFit = (&'static str, [(Option<(f64, f64)>, usize); 2]);

/// The predictor's inputs: the four statistics, and z with `with_z`.
pub(super) fn feature_names(cfg: &StudyViewpointsConfig) -> Vec<&'static str> {
    let mut names: Vec<&'static str> = STATISTICS.iter().map(|s| s.0).collect();
    if cfg.predictor.with_z {
        names.push("z");
    }
    names
}

/// The predictor study (thesis §5.3): per set, a forest on a shuffled train/test split, R²,
/// the distilled table, permutation importance, Spearman and the 10-class confusion; then a
/// forest per world type.
pub(super) fn predictor_study(
    cfg: &StudyViewpointsConfig,
    rows: &[Row],
) -> Result<(Vec<SetFit>, Vec<WorldFit>)> {
    let fc = &cfg.predictor.forest;
    let feature_names = feature_names(cfg);
    let features = |r: &Row| -> Vec<f64> {
        let mut v = r.stats.to_vec();
        if cfg.predictor.with_z {
            v.push(r.z);
        }
        v
    };
    let fit = |sel: &mut Vec<&Row>, salt: u64| -> Result<Option<Fitted>> {
        let mut rng = ChaCha8Rng::seed_from_u64(fc.seed ^ salt);
        for i in (1..sel.len()).rev() {
            sel.swap(i, rng.random_range(0..=i));
        }
        if fc.max_samples > 0 {
            sel.truncate(fc.max_samples);
        }
        let n_train = ((sel.len() as f64) * fc.train_share).round() as usize;
        if n_train < 10 || sel.len() - n_train < 5 {
            return Ok(None);
        }
        let x: Vec<Vec<f64>> = sel.iter().map(|r| features(r)).collect();
        let y: Vec<f64> = sel.iter().map(|r| r.quality).collect();
        let forest = crate::forest::Forest::fit(&x[..n_train], &y[..n_train], fc)?;
        let r2_train = crate::forest::r2(&y[..n_train], &forest.predict(&x[..n_train])?);
        let pred = forest.predict(&x[n_train..])?;
        let r2_test = crate::forest::r2(&y[n_train..], &pred);
        Ok(Some(Fitted {
            forest,
            xt: x[n_train..].to_vec(),
            yt: y[n_train..].to_vec(),
            pred,
            r2_train,
            r2_test,
        }))
    };
    let mut kinds: Vec<&'static str> = rows.iter().map(|r| r.world_type).collect();
    kinds.sort();
    kinds.dedup();
    let mut by_world: Vec<WorldFit> = kinds.iter().map(|&k| (k, [(None, 0), (None, 0)])).collect();
    let mut sets = Vec::new();
    for (si, (set, occ)) in [("occ", true), ("empty", false)].into_iter().enumerate() {
        let mut sel: Vec<&Row> = rows.iter().filter(|r| r.observed && r.occ == occ).collect();
        let observed = sel.len();
        let mut out = SetFit {
            set,
            observed,
            samples: 0,
            r2: None,
            table: None,
            importance: Vec::new(),
            confusion: None,
            spearman: Vec::new(),
        };
        if let Some(Fitted { forest, xt, yt, pred, r2_train: train, r2_test: test }) =
            fit(&mut sel, occ as u64)?
        {
            out.r2 = Some((train, test));
            if !cfg.predictor.with_z {
                let n_train = sel.len() - xt.len();
                let xtrain: Vec<Vec<f64>> = sel[..n_train].iter().map(|r| features(r)).collect();
                out.table = Some(distill(&forest, &xtrain, &xt, &yt, &pred, cfg.predictor.bins)?);
            }
            let imp = crate::forest::permutation_importance(&forest, &xt, &yt, fc.permutations, fc.seed)?;
            out.importance = feature_names.iter().copied().zip(imp).collect();
            // 10 equal-width classes over the test targets' range.
            let (lo, hi) = (quantile(&yt, 0.0), quantile(&yt, 1.0));
            let class = |v: f64| if hi > lo { (((v - lo) / (hi - lo) * 10.0) as usize).min(9) } else { 0 };
            let mut conf = vec![vec![0usize; 10]; 10];
            for (t, p) in yt.iter().zip(&pred) {
                conf[class(*t)][class(*p)] += 1;
            }
            out.confusion = Some(conf);
        }
        out.samples = sel.len();
        // Spearman correlation of the statistics and the quality over the set.
        let cols: Vec<Vec<f64>> = (0..5)
            .map(|k| {
                let v: Vec<f64> = sel.iter().map(|r| if k < 4 { r.stats[k] } else { r.quality }).collect();
                crate::stats::ranks(&v).0
            })
            .collect();
        out.spearman =
            (0..5).map(|a| (0..5).map(|b| crate::stats::pearson(&cols[a], &cols[b])).collect()).collect();
        for (kind, fits) in by_world.iter_mut() {
            let mut sub: Vec<&Row> =
                rows.iter().filter(|r| r.observed && r.occ == occ && r.world_type == *kind).collect();
            let r2 = fit(&mut sub, 17 + occ as u64)?.map(|f| (f.r2_train, f.r2_test));
            fits[si] = (r2, sub.len());
        }
        sets.push(out);
    }
    Ok((sets, by_world))
}
