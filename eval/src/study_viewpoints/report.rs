//! The viewpoint study's files: the dataset and test tables, the figures and the report.

use super::*;

/// Fig 5.2 (quality against each statistic: median and IQR over statistic bins), Fig 5.3
/// (quality by z layer), Fig 5.5 (importance), Fig 5.6 (Spearman), Fig 5.7 (confusion).
pub(super) fn figures(dir: &OutDir, rows: &[Row], sets: &[SetFit]) -> Result<()> {
    use crate::plot::{self, Band, PALETTE};
    let mut panels = Vec::new();
    for (set, occ) in [("U_occ: AHD", true), ("U_empty: L1", false)] {
        let sel: Vec<&Row> = rows.iter().filter(|r| r.observed && r.occ == occ).collect();
        for (si, (stat, _)) in STATISTICS.iter().enumerate() {
            let vals: Vec<f64> = sel.iter().map(|r| r.stats[si]).collect();
            // 12 bins at the statistic's quantiles (ties merge bins).
            let mut edges: Vec<f64> = (0..=12).map(|k| quantile(&vals, k as f64 / 12.0)).collect();
            edges.dedup();
            let (mut x, mut mid, mut lo, mut hi) = (vec![], vec![], vec![], vec![]);
            for w in edges.windows(2) {
                let last = w[1] == *edges.last().unwrap();
                let q: Vec<f64> = sel
                    .iter()
                    .filter(|r| r.stats[si] >= w[0] && (r.stats[si] < w[1] || last && r.stats[si] <= w[1]))
                    .map(|r| r.quality)
                    .collect();
                if q.is_empty() {
                    continue;
                }
                x.push(0.5 * (w[0] + w[1]));
                mid.push(quantile(&q, 0.5));
                lo.push(quantile(&q, 0.25));
                hi.push(quantile(&q, 0.75));
            }
            let band = Band { label: String::new(), x, mid, lo, hi, color: PALETTE[if occ { 0 } else { 1 }] };
            panels.push((format!("{set} vs {stat}"), stat.to_string(), vec![band]));
        }
    }
    plot::band_grid(
        &dir.path("quality_vs_statistics.png"),
        "Quality against the viewpoint statistics (median, IQR)",
        2,
        4,
        &panels,
    )?;
    let mut z_panels = Vec::new();
    for (set, occ) in [("U_occ: AHD", true), ("U_empty: L1", false)] {
        let mut layers: Vec<f64> = rows.iter().map(|r| r.z).collect();
        layers.sort_by(|a, b| a.total_cmp(b));
        layers.dedup();
        let groups = layers
            .iter()
            .map(|&z| {
                (
                    format!("z = {z} m"),
                    rows.iter()
                        .filter(|r| r.observed && r.occ == occ && r.z == z)
                        .map(|r| r.quality)
                        .collect(),
                )
            })
            .collect();
        z_panels.push((set.to_string(), groups));
    }
    plot::histogram_grid(&dir.path("z_layers.png"), "Quality per cuboid layer", 2, &z_panels, 30)?;
    let imp_groups: Vec<(String, Vec<(String, f64)>)> = sets
        .iter()
        .map(|s| (format!("U_{}", s.set), s.importance.iter().map(|(n, v)| (n.to_string(), *v)).collect()))
        .collect();
    plot::bars(&dir.path("importance.png"), "Permutation importance (test split, drop of R²)", &imp_groups)?;
    for fit in sets {
        let set = fit.set;
        // The values as spearman_<set>.csv holds them (4 decimals).
        let sp: Vec<Vec<f64>> = fit
            .spearman
            .iter()
            .map(|r| r.iter().map(|v| format!("{v:.4}").parse().unwrap_or(f64::NAN)).collect())
            .collect();
        let q = if set == "occ" { "AHD" } else { "L1" };
        plot::matrix(
            &dir.path(&format!("spearman_{set}.png")),
            &format!("Spearman, U_{set}"),
            &["n_obs", "r_min", "n_Ω", "σ_θ", q],
            &sp,
        )?;
        if let Some(conf) = &fit.confusion {
            // Each true class normalized to 1 so that the diagonal reads as recall per class.
            let norm: Vec<Vec<f64>> = conf
                .iter()
                .map(|r| {
                    let s = r.iter().sum::<usize>() as f64;
                    r.iter().map(|&v| if s > 0.0 { v as f64 / s } else { 0.0 }).collect()
                })
                .collect();
            let labels: Vec<String> = (0..10).map(|k| k.to_string()).collect();
            let labels: Vec<&str> = labels.iter().map(|s| s.as_str()).collect();
            plot::matrix(
                &dir.path(&format!("confusion_{set}.png")),
                &format!("Confusion, U_{set} (rows: true class, row-normalized)"),
                &labels,
                &norm,
            )?;
        }
    }
    Ok(())
}

impl ViewpointStudy {
    /// `dataset.csv`, `tests.csv`, `confusion_<set>.csv`, `spearman_<set>.csv`, `r2.json`,
    /// `importance.csv` and `predictor.json`.
    pub fn write_data(&self, dir: &OutDir) -> Result<()> {
        write_atomic(&dir.path("dataset.csv"), |f| {
            writeln!(
                f,
                "experiment,world,noise,i,j,k,z,set,observed,n_obs,r_min,n_omega,sigma_theta,ahd,l1"
            )?;
            for r in &self.rows {
                let (ahd, l1) = if r.occ {
                    (r.quality.to_string(), String::new())
                } else {
                    (String::new(), r.quality.to_string())
                };
                writeln!(
                    f,
                    "{},{},{},{},{},{},{},{},{},{},{},{},{},{ahd},{l1}",
                    r.experiment,
                    r.world,
                    r.noise,
                    r.index[0],
                    r.index[1],
                    r.index[2],
                    r.z,
                    if r.occ { "occ" } else { "empty" },
                    r.observed as u8,
                    r.stats[0],
                    r.stats[1],
                    r.stats[2],
                    r.stats[3]
                )?;
            }
            Ok(())
        })?;
        write_atomic(&dir.path("tests.csv"), |f| {
            writeln!(f, "experiment,set,statistic,n_a,n_b,u,p")?;
            for t in &self.tests {
                writeln!(
                    f,
                    "{},{},{},{},{},{},{}",
                    t.experiment,
                    if t.occ { "occ" } else { "empty" },
                    t.statistic,
                    t.n_a,
                    t.n_b,
                    t.u,
                    t.p
                )?;
            }
            Ok(())
        })?;
        let mut r2s = serde_json::Map::new();
        for s in &self.sets {
            let (train, test) = match s.r2 {
                Some((a, b)) => (serde_json::json!(a), serde_json::json!(b)),
                None => (serde_json::Value::Null, serde_json::Value::Null),
            };
            r2s.insert(
                s.set.into(),
                serde_json::json!({"train": train, "test": test, "samples": s.samples, "observed": s.observed}),
            );
            if let Some(conf) = &s.confusion {
                write_atomic(&dir.path(&format!("confusion_{}.csv", s.set)), |f| {
                    writeln!(
                        f,
                        "true_class,{}",
                        (0..10).map(|k| format!("pred_{k}")).collect::<Vec<_>>().join(",")
                    )?;
                    for (k, row) in conf.iter().enumerate() {
                        writeln!(
                            f,
                            "{k},{}",
                            row.iter().map(|v| v.to_string()).collect::<Vec<_>>().join(",")
                        )?;
                    }
                    Ok(())
                })?;
            }
            write_atomic(&dir.path(&format!("spearman_{}.csv", s.set)), |f| {
                let names =
                    ["n_obs", "r_min", "n_omega", "sigma_theta", if s.set == "occ" { "ahd" } else { "l1" }];
                writeln!(f, "variable,{}", names.join(","))?;
                for (name, row) in names.iter().zip(&s.spearman) {
                    let v: Vec<String> = row.iter().map(|x| format!("{x:.4}")).collect();
                    writeln!(f, "{name},{}", v.join(","))?;
                }
                Ok(())
            })?;
        }
        let mut by_world = serde_json::Map::new();
        for (kind, fits) in &self.by_world {
            let mut entry = serde_json::Map::new();
            for (set, (r2, samples)) in ["occ", "empty"].iter().zip(fits) {
                let v = match r2 {
                    Some((train, test)) => {
                        serde_json::json!({"train": train, "test": test, "samples": samples})
                    }
                    None => serde_json::json!({"train": null, "test": null, "samples": samples}),
                };
                entry.insert(set.to_string(), v);
            }
            by_world.insert(kind.to_string(), serde_json::Value::Object(entry));
        }
        r2s.insert("by_world".into(), serde_json::Value::Object(by_world));
        sylva_env::io::write_json(&dir.path("r2.json"), &serde_json::Value::Object(r2s))?;
        write_atomic(&dir.path("importance.csv"), |f| {
            writeln!(f, "set,feature,importance")?;
            for s in &self.sets {
                for (name, v) in &s.importance {
                    writeln!(f, "{},{name},{v}", s.set)?;
                }
            }
            Ok(())
        })?;
        if let Some(p) = self.predictor() {
            p.save(&dir.path("predictor.json"))?;
        }
        Ok(())
    }

    /// Table 5.3 as markdown: the share of experiments with p < 0.05 per set and statistic,
    /// WAYPOINTS and RANDOM, the thesis's WAYPOINTS share beside.
    fn table_5_3(&self, f: &mut dyn Write, thesis: &Thesis) -> std::io::Result<()> {
        let (waypoint_ids, random_ids) = (self.ids("waypoints"), self.ids("random"));
        let share = |occ: bool, stat: &str, ids: &[usize]| -> (usize, usize) {
            let ts: Vec<&Test> = self
                .tests
                .iter()
                .filter(|t| t.occ == occ && t.statistic == stat && ids.contains(&t.experiment))
                .collect();
            (ts.iter().filter(|t| t.p < 0.05).count(), ts.len())
        };
        writeln!(f, "| set | statistic | WAYPOINTS: p < 0.05 | thesis | RANDOM: p < 0.05 |")?;
        writeln!(f, "|---|---|---|---|---|")?;
        for set in ["occ", "empty"] {
            for (stat, _) in STATISTICS.iter() {
                let (k, n) = share(set == "occ", stat, &waypoint_ids);
                let (kr, nr) = share(set == "occ", stat, &random_ids);
                let frac = |k: usize, n: usize| {
                    if n == 0 { "-".to_string() } else { format!("{:.2} ({k}/{n})", k as f64 / n as f64) }
                };
                let th = thesis.viewpoints.indicates.get(set).and_then(|m| m.get(*stat));
                let th = th.map_or("-".to_string(), |v| format!("{v:.2}"));
                writeln!(f, "| U_{set} | {stat} | {} | {th} | {} |", frac(k, n), frac(kr, nr))?;
            }
        }
        Ok(())
    }

    /// table_5_3.md and report.md, with the thesis's values beside sylva's.
    pub fn report(&self, dir: &OutDir, thesis: &Thesis) -> Result<()> {
        let cfg = &self.cfg;
        write_atomic(&dir.path("table_5_3.md"), |f| {
            writeln!(f, "# Table 5.3: share of experiments where the statistic indicates the quality\n")?;
            writeln!(
                f,
                "One-sided Mann–Whitney U (normal approximation, tie and continuity corrections, as SciPy's `asymptotic`), median split, over the observed cuboids of each experiment; quality = AHD in U_occ, L1 in U_empty.\n"
            )?;
            self.table_5_3(f, thesis)
        })?;
        let fc = &cfg.predictor.forest;
        let feature_names = feature_names(cfg);
        write_atomic(&dir.path("report.md"), |f| {
            writeln!(f, "# Viewpoint statistics study (thesis chapter 5)\n")?;
            writeln!(
                f,
                "{} experiments ({} WAYPOINTS in husky mode along the route {:?} snapped to free space, {} RANDOM with {} teleport goals), {} cuboids in the region of interest, {} observed.\n",
                self.plan.len(),
                self.ids("waypoints").len(),
                cfg.waypoints.route,
                self.ids("random").len(),
                cfg.random.goals,
                self.rows.len(),
                self.rows.iter().filter(|r| r.observed).count()
            )?;
            writeln!(f, "## Table 5.3\n")?;
            self.table_5_3(f, thesis)?;
            writeln!(
                f,
                "\nData: `dataset.csv` (one row per cuboid per experiment), `tests.csv` (one row per experiment, set and statistic).\n"
            )?;
            writeln!(f, "## Predictor (thesis §5.3)\n")?;
            writeln!(
                f,
                "Random forest per set ({} trees, max_features {}, min_samples_leaf {}, unlimited depth), inputs {}, min–max normalization fitted on the {:.0} % training split{}.\n",
                fc.trees,
                fc.max_features,
                fc.min_samples_leaf,
                feature_names.join(", "),
                100.0 * fc.train_share,
                if fc.max_samples > 0 {
                    format!(", at most {} samples per set", fc.max_samples)
                } else {
                    String::new()
                }
            )?;
            writeln!(
                f,
                "| set | samples | R² train | R² test | thesis (train / test) | lookup table: R² vs forest / vs truth |"
            )?;
            writeln!(f, "|---|---|---|---|---|---|")?;
            let th_occ = thesis.viewpoints.predictor_occ_r2;
            for s in &self.sets {
                let th = if s.set == "occ" {
                    format!("{:.2} / {:.2}", th_occ.train, th_occ.test)
                } else {
                    "-".into()
                };
                let t = s
                    .table
                    .as_ref()
                    .map_or("-".into(), |t| format!("{:.3} / {:.3}", t.r2_vs_forest, t.r2_test));
                let v = |x: Option<f64>| x.map_or("-".into(), |x| format!("{x:.3}"));
                writeln!(
                    f,
                    "| U_{} | {} | {} | {} | {th} | {t} |",
                    s.set,
                    s.samples,
                    v(s.r2.map(|r| r.0)),
                    v(s.r2.map(|r| r.1))
                )?;
            }
            writeln!(
                f,
                "\nPer world type: `r2.json`. Permutation importance (test split): `importance.csv`. Spearman: `spearman_<set>.csv`. 10-class confusion: `confusion_<set>.csv`. The distilled predictor: `predictor.json` (`sylva predictor inspect`).\n"
            )?;
            writeln!(
                f,
                "![quality vs statistics](quality_vs_statistics.png)\n\n![z layers](z_layers.png)\n\n![importance](importance.png)\n"
            )?;
            writeln!(
                f,
                "![spearman occ](spearman_occ.png) ![spearman empty](spearman_empty.png)\n\n![confusion occ](confusion_occ.png) ![confusion empty](confusion_empty.png)"
            )
        })
    }
}
