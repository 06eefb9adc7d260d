//! `sylva study …` and `sylva predictor …`: the thesis's studies and the predictor file they
//! distil.

use super::{bar, on_bar};
use std::path::Path;
use sylva_env::config;
use sylva_env::error::{Error, Result};
use sylva_env::predictor::Predictor;
use sylva_eval::{study_metrics, study_viewpoints};

/// `sylva study viewpoints`: chapter 5 end to end; prints the report's path.
pub(super) fn viewpoints(config: &str, out: &Path) -> Result<()> {
    let (cfg, label) = config::load::<study_viewpoints::StudyViewpointsConfig>("", config)?;
    let pb = bar(1, "study");
    let dest = study_viewpoints::run(&cfg, &label, out, on_bar(&pb))?;
    pb.finish_and_clear();
    println!("{}", dest.join("report.md").display());
    Ok(())
}

/// `sylva study metrics`: chapter 4 end to end; prints the report's path.
pub(super) fn metrics(config: &str, out: &Path) -> Result<()> {
    let (cfg, _) = config::load::<study_metrics::StudyMetricsConfig>("", config)?;
    let pb = bar(1, "study");
    let dest = study_metrics::run(&cfg, out, on_bar(&pb))?;
    pb.finish_and_clear();
    println!("{}", dest.join("report.md").display());
    Ok(())
}

/// `sylva predictor train`: run the viewpoints study in a scratch folder and keep only its
/// predictor file.
pub(super) fn predictor(config: &str, out: &Path) -> Result<()> {
    if out.exists() {
        return Err(Error::input(format!("--out {}: exists (give a new path)", out.display())));
    }
    let (cfg, label) = config::load::<study_viewpoints::StudyViewpointsConfig>("", config)?;
    let pb = bar(1, "train");
    let study = study_viewpoints::ViewpointStudy::compute(&cfg, &label, on_bar(&pb));
    pb.finish_and_clear();
    let p = study?.predictor().ok_or_else(|| {
        Error::input(format!("{label}: the study fitted no predictor (both sets need enough observed cuboids, and `predictor.with_z = false`)"))
    })?;
    p.save(out)?;
    println!("{} (R² test: occ {:.3}, empty {:.3})", out.display(), p.occ.r2_test, p.empty.r2_test);
    Ok(())
}

/// `sylva predictor inspect`: a predictor file's settings, tables and provenance.
pub(super) fn inspect(file: &Path) -> Result<()> {
    let p = Predictor::load(file)?;
    println!(
        "{} version {}: {}D, cuboid {} × {} m, features {}",
        p.format,
        p.version,
        p.dims,
        p.cuboid,
        p.res,
        p.features.join(", ")
    );
    for (set, t) in [("occ (AHD)", &p.occ), ("empty (L1)", &p.empty)] {
        let bins: Vec<String> = t.edges.iter().map(|e| (e.len() - 1).to_string()).collect();
        println!(
            "  {set:<11} table {} bins ({} cells); R² vs forest {:.3}, R² test {:.3}",
            bins.join("×"),
            t.values.len(),
            t.r2_vs_forest,
            t.r2_test
        );
    }
    let v = &p.provenance;
    println!(
        "  trained by {} from {} ({} experiments, {} occ / {} empty cuboids; forest R² test {:.3} / {:.3})",
        v.created_by,
        v.study_config,
        v.experiments,
        v.samples_occ,
        v.samples_empty,
        v.forest_r2_test_occ,
        v.forest_r2_test_empty
    );
    Ok(())
}
