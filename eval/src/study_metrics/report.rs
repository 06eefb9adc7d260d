//! The metric study's figures and report.

use super::*;

impl MetricStudy {
    /// `curves_<type>.png`, `pr.png`, `hist_<type>.png`, `correlation.png`.
    pub fn plot(&self, dir: &OutDir) -> Result<()> {
        for (wi, wname) in &self.types {
            let mut panels = Vec::new();
            for (mi, (mname, _)) in METRICS.iter().enumerate() {
                for model in Model::ALL {
                    let (x, mid, lo, hi) = band(&self.records, Some(*wi), mi, model);
                    panels.push((
                        format!("{} / N_{}", mname.to_uppercase(), model.name()),
                        "iteration n".to_string(),
                        vec![Band { label: String::new(), x, mid, lo, hi, color: PALETTE[0] }],
                    ));
                }
            }
            plot::band_grid(
                &dir.path(&format!("curves_{wname}.png")),
                &format!("Metrics under degradation, {wname} worlds (median, 10–90 %)"),
                METRICS.len(),
                6,
                &panels,
            )?;
        }
        let groups = groups(&self.types);
        let pr_panels: Vec<(String, Vec<plot::Series>)> = METRICS
            .iter()
            .map(|(m, _)| {
                let series = groups
                    .iter()
                    .map(|(g, _)| {
                        let pts = self
                            .prs
                            .iter()
                            .filter(|p| p.metric == *m && &p.world == g)
                            .map(|p| (ratio(p.tp, p.fnn), ratio(p.tp, p.fp)))
                            .collect();
                        (g.clone(), pts)
                    })
                    .collect();
                (m.to_uppercase(), series)
            })
            .collect();
        plot::pr_grid(
            &dir.path("pr.png"),
            &format!(
                "Precision–recall, good = degradation ≤ {:.0} %",
                100.0 * self.cfg.degradation.good_level
            ),
            3,
            &pr_panels,
        )?;
        for t in &self.exp_types() {
            let panels: Vec<(String, Vec<plot::Sample>)> = METRICS
                .iter()
                .enumerate()
                .map(|(mi, (m, _))| {
                    let sel = |zero: bool| {
                        self.exp_rows
                            .iter()
                            .filter(|r| &r.0 == t && (r.3 == 0) == zero)
                            .map(|r| r.4[mi])
                            .collect()
                    };
                    (
                        m.to_uppercase(),
                        vec![("n_rec = 0".to_string(), sel(true)), ("n_rec > 0".to_string(), sel(false))],
                    )
                })
                .collect();
            plot::histogram_grid(
                &dir.path(&format!("hist_{t}.png")),
                &format!("Metric histograms, {t} worlds, RANDOM runs"),
                3,
                &panels,
                30,
            )?;
        }
        let upper = METRICS.map(|m| m.0.to_uppercase());
        let upper: Vec<&str> = upper.iter().map(|s| s.as_str()).collect();
        plot::matrix(
            &dir.path("correlation.png"),
            "Correlation of the metrics (Pearson, n_rec > 0)",
            &upper,
            &self.correlation,
        )
    }

    /// report.md: every figure and table, with the thesis's values beside sylva's.
    pub fn report(&self, dir: &OutDir, thesis: &Thesis) -> Result<()> {
        let (q, d, e, t) = (&self.cfg.metrics, &self.cfg.degradation, &self.cfg.experimental, &self.timing);
        let n = d.cuboid;
        let with_rec = self.exp_rows.iter().filter(|r| r.3 > 0).count();
        write_atomic(&dir.path("report.md"), |w| {
            writeln!(w, "# Metric study (thesis chapter 4)\n")?;
            writeln!(
                w,
                "Settings: p̂ = {}, d_r = {} m, cuboids of {n}³ voxels at {} m, {} U_occ cuboids ({} per world from {}), metrics recorded every {} iterations, good = degradation ≤ {:.0} %.\n",
                q.threshold,
                q.reg_dist,
                d.res,
                self.cuboids,
                d.cuboids_per_world,
                d.worlds.join(", "),
                d.record_every,
                100.0 * d.good_level
            )?;
            writeln!(w, "## Degradation curves (Fig 4.2)\n")?;
            for (_, t) in &self.types {
                writeln!(w, "![{t}](curves_{t}.png)\n")?;
            }
            writeln!(w, "Data: `curves.csv`.\n")?;
            writeln!(w, "## Sensitivity (Table 4.5)\n")?;
            writeln!(
                w,
                "Rule: for each (metric, model), the spread (max − min) of the median curve over all cuboids of all worlds, divided by the metric's 1–99 % range over every record of the study: below 0.05 `-` (flat, not sensitive), below 0.25 `?` (slight, inconclusive), else `x` (sensitive). Relative spread in brackets; the thesis's verdict after the slash.\n"
            )?;
            writeln!(w, "| metric | N_occ | N_free | N_unknown | N_random | N_shift | N_flip |")?;
            writeln!(w, "|---|---|---|---|---|---|---|")?;
            for (mi, (m, _)) in METRICS.iter().enumerate() {
                let th = thesis.metrics.sensitivity.get(*m);
                let cells: Vec<String> = self.sensitivity[mi]
                    .iter()
                    .enumerate()
                    .map(|(k, (v, rel))| {
                        format!("{v} ({rel:.2}) / {}", th.and_then(|t| t.get(k)).map_or("-", |s| s.as_str()))
                    })
                    .collect();
                writeln!(w, "| {} | {} |", m.to_uppercase(), cells.join(" | "))?;
            }
            writeln!(
                w,
                "\n## Precision–recall (Fig 4.3)\n\n![pr](pr.png)\n\nData: `pr.csv` (10 thresholds per metric, pooled and per world type).\n"
            )?;
            writeln!(w, "## Experimental comparison (Fig 4.4, 4.5)\n")?;
            writeln!(
                w,
                "RANDOM teleport runs ({} goals) in {} at noise levels {:?}: {} observed U_occ cuboids in the region of interest ({} with n_rec > 0).\n",
                e.goals,
                e.worlds.join(", "),
                e.noise,
                self.exp_rows.len(),
                with_rec
            )?;
            for t in &self.exp_types() {
                writeln!(w, "![{t}](hist_{t}.png)\n")?;
            }
            writeln!(w, "![correlation](correlation.png)\n\nData: `experimental.csv`, `correlation.csv`.\n")?;
            writeln!(w, "## Computation time (Table 4.7)\n")?;
            writeln!(
                w,
                "Per cuboid of {n}³ voxels, one thread, over {} observed U_occ cuboids of a simulated tree-world map (`sylva bench metrics`); thesis values beside.\n",
                t.cuboids
            )?;
            writeln!(w, "| metric | sylva (µs) | thesis (µs) |")?;
            writeln!(w, "|---|---|---|")?;
            for (name, ours) in [
                ("DKL", t.dkl_us),
                ("WD_occ", t.wd_occ_us),
                ("COV", t.cov_us),
                ("ACC", t.acc_us),
                ("AHD", t.ahd_us),
                ("KAP", t.kap_us),
                ("L1", t.l1_us),
            ] {
                writeln!(w, "| {name} | {ours:.1} | {} |", thesis.time_us(&name.to_lowercase()))?;
            }
            writeln!(
                w,
                "\nWhole-map evaluation (60 × 60 × 3 m at 0.1 m, every cuboid, all threads): {:.2} s. WD_occ needs {:.0} Sinkhorn iterations on average at the tolerance 1e-9.",
                t.map_eval_s, t.wd_iterations
            )
        })
    }
}
