//! `sylva export`: a checkpoint of a run as an inference-only policy folder (agent::exported).

use crate::{TrainConfig, checkpoint};
use std::path::{Path, PathBuf};
use sylva_agent::exported::{FORMAT_VERSION, PolicySpec, Provenance};
use sylva_env::error::{Error, Result};
use sylva_env::io::OutDir;

/// Export checkpoint `step` (default: the newest valid one) of run `run` into `out`.
pub fn export(run: &Path, step: Option<u64>, out: &Path) -> Result<PathBuf> {
    let cfg_path = run.join("config.toml");
    if !cfg_path.is_file() {
        return Err(Error::input(format!("{}: not a run folder (no config.toml)", run.display())));
    }
    let text = std::fs::read_to_string(&cfg_path).map_err(|e| Error::user_io(&cfg_path, e))?;
    let cfg: TrainConfig = sylva_env::config::parse(&text, &cfg_path.display().to_string())?;
    let task_path = run.join("task.toml");
    let task_config = std::fs::read_to_string(&task_path).map_err(|e| Error::user_io(&task_path, e))?;
    let all = checkpoint::list(run);
    let (dir, meta) = match step {
        Some(n) => {
            let (_, d) = all.iter().find(|c| c.0 == n).ok_or_else(|| {
                let have: Vec<String> = all.iter().map(|c| c.0.to_string()).collect();
                Error::input(format!(
                    "--step {n}: no such checkpoint in {} (have: {})",
                    run.display(),
                    have.join(", ")
                ))
            })?;
            let m = checkpoint::read_meta(d).map_err(|e| Error::input(format!("--step {n}: {e}")))?;
            (d.clone(), m)
        }
        None => all
            .iter()
            .find_map(|(_, d)| checkpoint::read_meta(d).ok().map(|m| (d.clone(), m)))
            .ok_or_else(|| Error::input(format!("{}: no valid checkpoint to export", run.display())))?,
    };
    let src = dir.join("model.bpk");
    write_policy(
        &cfg,
        task_config,
        (&meta.net, meta.io),
        run,
        (meta.step, meta.env_steps, meta.time_s),
        |p| std::fs::copy(&src, p).map(|_| ()).map_err(|e| Error::user_io(&src, e)),
        out,
    )
}

/// Write a policy folder to `out` (staged, renamed when complete): `policy.json` for run `run`
/// of `cfg` (its network `net` for observations `io`) at (learner steps, env steps, training seconds) `at`, and the weights that
/// `model(path)` writes.
pub fn write_policy(
    cfg: &TrainConfig,
    task_config: String,
    (net, io): (&sylva_agent::arch::NetConfig, sylva_agent::arch::IoSpec),
    run: &Path,
    at: (u64, u64, f64),
    model: impl FnOnce(&Path) -> Result<()>,
    out: &Path,
) -> Result<PathBuf> {
    let mut spec = PolicySpec {
        format: "sylva-policy".into(),
        version: FORMAT_VERSION,
        task: cfg.task.clone(),
        task_config,
        net: net.clone(),
        io,
        search: cfg.search.clone(),
        provenance: Provenance {
            commit: env!("SYLVA_COMMIT").into(),
            run: run_name(run),
            config: toml::to_string(cfg).unwrap_or_default(),
            learner_steps: at.0,
            env_steps: at.1,
            training_time_s: at.2,
            train_episodes: train_episodes(&run.join("metrics.csv"), at.0),
            eval: serde_json::Value::Null,
        },
        onnx: None,
    };
    let od = OutDir::create(out, false)?;
    model(&od.path("model.bpk"))?;
    // The networks as ONNX files beside the weights, recorded in policy.json.
    sylva_agent::exported::write_onnx(&od.tmp, &mut spec)?;
    sylva_agent::exported::write_spec(&od.tmp, &spec)?;
    od.commit()
}

/// A run folder's name as provenance records it: its last component (`runs/q3d` → `q3d`), the
/// path as given when it has none.
fn run_name(run: &Path) -> String {
    let path = std::path::absolute(run).unwrap_or_else(|_| run.to_path_buf());
    path.file_name().map_or_else(|| run.display().to_string(), |n| n.to_string_lossy().into_owned())
}

/// Means of the episode columns over the last 10 rows (up to `step`) that saw episodes.
fn train_episodes(metrics: &Path, step: u64) -> serde_json::Value {
    let Ok(text) = std::fs::read_to_string(metrics) else { return serde_json::Value::Null };
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name);
    let (Some(r), Some(c), Some(q), Some(n)) =
        (col("episode/return"), col("episode/coverage"), col("episode/q"), col("episode/count"))
    else {
        return serde_json::Value::Null;
    };
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse::<f64>().unwrap_or(f64::NAN)).collect::<Vec<f64>>())
        .filter(|v| v.first().is_some_and(|&s| s <= step as f64) && v.get(n).is_some_and(|&k| k >= 1.0))
        .collect();
    let last = &rows[rows.len().saturating_sub(10)..];
    let mean = |i: usize| {
        let v: Vec<f64> = last.iter().filter_map(|r| r.get(i).copied()).filter(|x| x.is_finite()).collect();
        if v.is_empty() {
            serde_json::Value::Null
        } else {
            serde_json::json!(v.iter().sum::<f64>() / v.len() as f64)
        }
    };
    serde_json::json!({"rows": last.len(), "return": mean(r), "coverage": mean(c), "q": mean(q)})
}
