//! `sylva train`: a MuZero run (new or resumed) with a progress bar and its curves.

use indicatif::{ProgressBar, ProgressStyle};
use std::path::Path;
use sylva_env::config::Validate;
use sylva_env::error::{Error, Result};

/// Train (or with `resume`, continue) the run in `out`; prints metrics.csv's path.
pub(super) fn train(
    config: Option<String>,
    out: &Path,
    resume: bool,
    seed: Option<u64>,
    steps: Option<u64>,
) -> Result<()> {
    let config = match (config, resume) {
        (Some(c), _) => c,
        (None, true) => out.join("config.toml").display().to_string(),
        (None, false) => return Err(Error::input("--config is required (unless --resume)")),
    };
    if resume && !out.join("config.toml").is_file() {
        return Err(Error::input(format!(
            "--resume: {} is not a run folder (no config.toml)",
            out.display()
        )));
    }
    let (mut cfg, label) = sylva_train::load_config(&config)?;
    if let Some(s) = seed {
        cfg.seed = s;
    }
    if let Some(n) = steps {
        cfg.learner_steps = n;
    }
    cfg.validate(&label)?;
    let pb = ProgressBar::new(cfg.learner_steps);
    pb.set_style(
        ProgressStyle::with_template("train [{bar:30}] {pos}/{len} {elapsed}<{eta} {msg}")
            .unwrap()
            .progress_chars("=> "),
    );
    let show = |k: u64, _: u64, row: &sylva_train::Row| {
        pb.set_position(k);
        let v = &row.values;
        pb.set_message(format!("loss {:.3} return {:.2} env {:.0}/s", v[0], v[4], v[9]));
    };
    // A signal now stops the run cleanly (a checkpoint where it is) instead of ending it.
    sylva_core::stop::set_graceful(true);
    let dir = if resume {
        sylva_train::resume(
            &cfg,
            out,
            |n| {
                pb.set_position(n);
                // Also when stderr is not a terminal (a hidden bar prints nothing).
                pb.suspend(|| eprintln!("resumed from step {n}"));
            },
            |w| pb.suspend(|| eprintln!("{w}")),
            show,
        )?
    } else {
        sylva_train::train(&cfg, out, show)?
    };
    pb.finish_and_clear();
    sylva_core::stop::set_graceful(false);
    sylva_eval::training::curves(&dir.metrics())?;
    if let Some(n) = dir.stopped_at {
        eprintln!("stopped at step {n}; continue with --resume");
    }
    println!("{}", dir.metrics().display());
    Ok(())
}
